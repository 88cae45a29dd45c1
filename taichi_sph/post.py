"""Post-processing of run files: time filtering, wall forces, scaling, surge front.

numpy only (the run file is read through :mod:`taichi_sph.runfile`, i.e. h5py); Taichi is
never imported here. The method is that of Jancik & Hyhlik (2021), "Kinematic and dynamic
analysis of dam break flow impact on vertical walls using weakly compressible SPH",
Applied and Computational Mechanics 15, doi:10.24132/acm.2021.643:

* eq. (15)  zero-phase Gaussian filter of the sensor signals in time,
  :func:`gaussian_time_filter`;
* eq. (16)  wall force as the sum of the sensor pressures times their areas,
  :func:`wall_force`, :func:`group_force`;
* eq. (17)  non-dimensional variables, :class:`Scaling`;
* Table 1   surge-front position X(T) measured from the column's face,
  :func:`surge_front`, :func:`surge_front_series`, :func:`front_X`;
* section 5 reference numbers of Lobovsky et al. (2014) and of the paper,
  :data:`LOBOVSKY_TABLE1`, :data:`PAPER_TABLE1_SIM`, :data:`LOBOVSKY_SENSOR1_PEAK`,
  :func:`paper_force_fit` (eq. 19) and the CSV loaders ``load_lobovsky_*``.

Everything is SI inside (s, m, Pa, N per metre of depth); functions that return
non-dimensional values say so.
"""
from __future__ import annotations

import csv
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple, Sequence

import numpy as np

from .runfile import RunFile

# ----------------------------------------------------------------------------- defaults
#: Default smoothing period of the time filter, eq. (15), in NON-DIMENSIONAL time
#: T = t sqrt(g/y0); the physical tau is DEFAULT_TAU_T * sqrt(y0/g) (0.87 ms for y0 = 0.3 m,
#: 1.24 ms for y0 = 0.6 m). The paper does not state its tau; this value is chosen from the
#: time scales involved (y0 = 0.3 m, dx = h = 3 mm, c0 ~ 25-35 m/s, front speed ~ 2-3 m/s):
#:   - the kernel exp(-(dt/tau)^2) has the transfer function exp(-(pi f tau)^2): amplitude 1/2
#:     at f = 0.265/tau (~300 Hz here), 5e-4 at 1 kHz, and nil at the acoustic particle-scale
#:     noise (period ~ h/c0 ~ 0.1 ms, dT ~ 0.0006) and at the particle-passing noise of the
#:     impacting front (period ~ dx/v ~ 1 ms, dT ~ 0.006, attenuated to ~0.1 %);
#:   - it keeps the impact peaks: the first-impact rise at sensor 1 takes ~3 ms and the decay
#:     ~85 ms (dT ~ 0.017 and ~0.5 in Lobovsky's event 5; an SPH sensor cannot rise faster
#:     than ~ 3h/v either). Such a peak filtered with tau_T = 0.005 loses 1.6 % of its height
#:     and its maximum moves later by dT = 0.007 (tau_T = 0.01: 3 % and 0.013; 0.02: 6 % and
#:     0.026, i.e. the shift exceeds the measured onset-to-peak time 0.012); a sharper SPH
#:     spike (rise 0.01, decay 0.1) loses 6 % at 0.005 but 13 % at 0.01. The later phases
#:     (sensors 2-4 rise over dT ~ 0.2-0.3) are untouched.
#: To be revisited with real runs: for coarse runs (dx = 6 mm) the passing noise moves to
#: dT ~ 0.01 and tau_T = 0.005 damps it only to ~13 %; pass ``tau`` explicitly then (0.01
#: damps it to 3e-4). Acoustic modes of the whole column (period ~ 4 y0/c0 ~ 40 ms) are not
#: numerical noise a time filter can separate from the physics, at any tau.
DEFAULT_TAU_T = 0.005

#: The time kernel is truncated at R = |t_m - t_n| / tau <= 3, like the space kernel, eq. (1).
KERNEL_SUPPORT = 3.0

#: Default height (in particle spacings dx) below which a fluid particle counts as touching the
#: bed in :func:`surge_front` (the two lowest particle layers, centred at dx/2 and 3dx/2).
FRONT_CONTACT_DX = 2.0

#: Default largest gap along x (in smoothing lengths h) between bed-contact particles that still
#: counts as connected in :func:`surge_front`: the kernel support 3h of eq. (1). Two particles
#: further apart than 3h do not interact, so a particle beyond such a gap is a detached droplet.
FRONT_GAP_H = 3.0

_UNIFORM_RTOL = 1e-6  # sampling counts as uniform when all dt agree to this relative tolerance


# ----------------------------------------------------------------------------- eq. (15)
def gaussian_time_filter(t, p, tau: float) -> np.ndarray:
    """Zero-phase Gaussian weighted average in time, eq. (15).

    ``p_m = sum_n p_n W_mn / sum_n W_mn`` with ``W_mn = exp(-((t_m - t_n)/tau)^2)`` for
    ``|t_m - t_n| <= 3 tau`` and 0 beyond: the truncated Gaussian kernel of eq. (1) with the
    time distance in place of the particle distance and the smoothing period ``tau`` (s) in
    place of the smoothing length ``h``. So ``tau`` is NOT the standard deviation: the weights
    have the standard deviation ``tau / sqrt(2)``, and a Gaussian pulse of standard deviation
    ``s`` comes out with ``sqrt(s^2 + tau^2 / 2)``. The kernel is symmetric, hence no phase
    shift.

    The sum runs over the samples that exist: near the ends of the record the weights are
    renormalised over the available samples (no zero padding), so a constant stays constant
    everywhere and a linear signal is exact wherever the full window +-3 tau is inside the
    record (at the ends it is biased towards the interior by the one-sided window mean).

    Parameters
    ----------
    t : (n,) strictly increasing sample times, s. Need not be uniform; uniform sampling
        (all steps equal to a relative 1e-6) takes a convolution path.
    p : (n,) or (n, m) samples; filtered along axis 0. Must be finite.
    tau : smoothing period, s. ``tau <= 0`` returns (a float copy of) ``p`` unchanged.

    Cost O(n * window * m) with window = the number of samples within +-3 tau.
    """
    t = np.asarray(t, dtype=float)
    p = np.asarray(p, dtype=float)
    if t.ndim != 1:
        raise ValueError(f"gaussian_time_filter: t must be 1-D, got shape {t.shape}")
    if p.ndim not in (1, 2):
        raise ValueError(f"gaussian_time_filter: p must have shape (n,) or (n, m), got {p.shape}")
    if p.shape[0] != t.shape[0]:
        raise ValueError(f"gaussian_time_filter: p has {p.shape[0]} samples along axis 0 "
                         f"but t has {t.shape[0]}")
    try:
        tau = float(tau)
    except (TypeError, ValueError):
        raise ValueError(f"gaussian_time_filter: tau must be a number, got {tau!r}") from None
    if not math.isfinite(tau):
        raise ValueError(f"gaussian_time_filter: tau must be finite, got {tau}")
    if not np.all(np.isfinite(t)):
        raise ValueError("gaussian_time_filter: t holds non-finite values")
    n = t.shape[0]
    if n > 1 and not np.all(np.diff(t) > 0):
        raise ValueError("gaussian_time_filter: t must be strictly increasing")
    if not np.all(np.isfinite(p)):
        raise ValueError("gaussian_time_filter: p holds non-finite values (NaN/inf); "
                         "replace them (e.g. empty sensors by 0) before filtering")
    if tau <= 0 or n <= 1:
        return p.copy()

    reach = KERNEL_SUPPORT * tau * (1 + 1e-12)  # R <= 3 inclusive, robust to round-off
    steps = np.diff(t)
    mean_step = (t[-1] - t[0]) / (n - 1)
    if np.ptp(steps) <= _UNIFORM_RTOL * mean_step:
        return _filter_uniform(p, mean_step, tau, reach)
    return _filter_nonuniform(t, p, tau, reach)


def _filter_uniform(p: np.ndarray, step: float, tau: float, reach: float) -> np.ndarray:
    """Uniform sampling: numerator and denominator of eq. (15) as discrete convolutions."""
    n = p.shape[0]
    half = min(int(math.floor(reach / step)), n - 1)
    k = np.arange(-half, half + 1)
    w = np.exp(-((k * step) / tau) ** 2)
    # 'full' then the centred slice: correct also when the kernel is longer than the signal
    den = np.convolve(np.ones(n), w, mode="full")[half:half + n]
    cols = p.reshape(n, -1)
    out = np.empty_like(cols)
    for j in range(cols.shape[1]):
        out[:, j] = np.convolve(cols[:, j], w, mode="full")[half:half + n]
    out /= den[:, None]
    return out.reshape(p.shape)


def _filter_nonuniform(t: np.ndarray, p: np.ndarray, tau: float, reach: float) -> np.ndarray:
    """Non-uniform sampling: loop over sample offsets, vectorised over the samples."""
    n = t.shape[0]
    lo = np.searchsorted(t, t - reach, side="left")
    hi = np.searchsorted(t, t + reach, side="right")  # exclusive
    idx = np.arange(n)
    k_lo = int((lo - idx).min())
    k_hi = int((hi - 1 - idx).max())
    cols = p.reshape(n, -1)
    num = np.zeros_like(cols)
    den = np.zeros(n)
    for k in range(k_lo, k_hi + 1):
        a, b = max(0, -k), min(n, n - k)  # rows m with 0 <= m + k < n
        if a >= b:
            continue
        d = t[a + k:b + k] - t[a:b]
        w = np.where(np.abs(d) <= reach, np.exp(-(d / tau) ** 2), 0.0)
        num[a:b] += w[:, None] * cols[a + k:b + k]
        den[a:b] += w
    return (num / den[:, None]).reshape(p.shape)


# ----------------------------------------------------------------------------- eq. (16)
def wall_force(pressure, area) -> np.ndarray:
    """Total force on a wall, eq. (16): ``F_n = sum_S p_Sn A_S``.

    ``pressure``: (n, m) gauge pressures, Pa (or (m,) for one instant); ``area``: (m,)
    sensor areas, m^2, i.e. sensor length x unit depth. Returns (n,) (or a scalar) force in
    N per metre of depth (2-D, z0 = 1 m), the signed component normal to the wall, positive
    for positive gauge pressure. NaN readings propagate.
    """
    pressure = np.asarray(pressure, dtype=float)
    area = np.asarray(area, dtype=float)
    if area.ndim != 1:
        raise ValueError(f"wall_force: area must be 1-D (m,), got shape {area.shape}")
    if pressure.ndim not in (1, 2) or pressure.shape[-1] != area.shape[0]:
        raise ValueError(f"wall_force: pressure must have shape (n, {area.shape[0]}) or "
                         f"({area.shape[0]},) to match area, got {pressure.shape}")
    return pressure @ area


def array_groups(group: Sequence[str], area) -> list[str]:
    """Names of the sensor arrays: the groups whose total area is positive (point sensors,
    with area 0, are left out), in the order of their first sensor."""
    area = np.asarray(area, dtype=float)
    out: list[str] = []
    for g in dict.fromkeys(group):
        if area[[i for i, gi in enumerate(group) if gi == g]].sum() > 0:
            out.append(g)
    return out


def group_force(pressure, area, group: Sequence[str], name: str) -> np.ndarray:
    """Force of one named sensor array, eq. (16) over the sensors whose group is ``name``.

    ``group`` lists each sensor's group (as ``Sensors.group``). Raises KeyError for an
    unknown group and ValueError for a group of zero total area (a point sensor).
    """
    area = np.asarray(area, dtype=float)
    group = list(group)
    if len(group) != area.shape[0]:
        raise ValueError(f"group_force: {len(group)} group names for {area.shape[0]} areas")
    sel = np.array([g == name for g in group])
    if not sel.any():
        raise KeyError(f"no sensor group named {name!r}; groups: {', '.join(dict.fromkeys(group))}")
    if area[sel].sum() <= 0:
        raise ValueError(f"sensor group {name!r} has zero area (a point sensor): it has no force")
    pressure = np.asarray(pressure, dtype=float)
    return wall_force(pressure[..., sel], area[sel])


# ----------------------------------------------------------------------------- eq. (17)
@dataclass(frozen=True)
class Scaling:
    """Non-dimensional variables of eq. (17).

    ``rho0`` kg/m^3, ``g`` = |g| m/s^2, ``y0`` initial column height m, ``x0`` initial column
    width m, ``z0`` transversal size m (1 in 2-D). All maps are linear (signs kept), so each
    has an exact inverse.
    """
    rho0: float
    g: float
    y0: float
    x0: float
    z0: float = 1.0

    def __post_init__(self):
        for name in ("rho0", "g", "y0", "x0", "z0"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float, np.floating, np.integer)) and math.isfinite(v) and v > 0):
                raise ValueError(f"Scaling: {name} must be a positive number, got {v!r}")

    @classmethod
    def from_attrs(cls, attrs: dict) -> "Scaling":
        """From a run file's root attributes (rho0, g, column_height, column_width)."""
        missing = [k for k in ("rho0", "g", "column_height", "column_width") if k not in attrs]
        if missing:
            raise KeyError(f"run attributes lack {', '.join(missing)} needed for the scaling")
        return cls(rho0=float(attrs["rho0"]), g=float(attrs["g"]),
                   y0=float(attrs["column_height"]), x0=float(attrs["column_width"]))

    # scales
    @property
    def t_scale(self) -> float:
        """sqrt(y0/g), s."""
        return math.sqrt(self.y0 / self.g)

    @property
    def p_scale(self) -> float:
        """rho0 g y0, Pa."""
        return self.rho0 * self.g * self.y0

    @property
    def F_scale(self) -> float:
        """rho0 g y0^2 z0 / 2, N (N/m when z0 = 1 m): the hydrostatic force of the column."""
        return 0.5 * self.rho0 * self.g * self.y0 ** 2 * self.z0

    @property
    def v_scale(self) -> float:
        """sqrt(g y0), m/s."""
        return math.sqrt(self.g * self.y0)

    @property
    def A(self) -> float:
        """Column aspect ratio A = y0 / x0, eq. (17)."""
        return self.y0 / self.x0

    # forward maps, eq. (17)
    def T(self, t):
        """T = t sqrt(|g| / y0)."""
        return np.asarray(t, dtype=float) / self.t_scale

    def X(self, x):
        """X = x / y0 (x from the upstream wall; see :func:`front_X` for Table 1's X)."""
        return np.asarray(x, dtype=float) / self.y0

    def Y(self, y):
        """Y = y / y0 (y from the bed)."""
        return np.asarray(y, dtype=float) / self.y0

    def P(self, p):
        """P = p / (rho |g| y0)."""
        return np.asarray(p, dtype=float) / self.p_scale

    def Phi(self, F):
        """Phi = 2 F / (rho |g| y0^2 z0); eq. (17) writes |F|, here the sign of the normal
        force is kept (suction shows as Phi < 0). Phi = 1 is the hydrostatic column."""
        return np.asarray(F, dtype=float) / self.F_scale

    def V(self, v):
        """V = v / sqrt(|g| y0); pass a speed |v| for eq. (17)'s V (a component works too)."""
        return np.asarray(v, dtype=float) / self.v_scale

    # inverses
    def t_from_T(self, T):
        return np.asarray(T, dtype=float) * self.t_scale

    def x_from_X(self, X):
        return np.asarray(X, dtype=float) * self.y0

    def y_from_Y(self, Y):
        return np.asarray(Y, dtype=float) * self.y0

    def p_from_P(self, P):
        return np.asarray(P, dtype=float) * self.p_scale

    def F_from_Phi(self, Phi):
        return np.asarray(Phi, dtype=float) * self.F_scale

    def v_from_V(self, V):
        return np.asarray(V, dtype=float) * self.v_scale


# ----------------------------------------------------------------------------- surge front
def surge_front(position, *, dx: float, h: float | None = None, y_contact: float | None = None,
                gap: float | None = None, y_bed: float = 0.0,
                x_anchor: float | None = None) -> float:
    """Surge-front position x_front (m, from the upstream wall) in one frame.

    Criterion: take the fluid particles in contact with the bed, i.e. with centre height
    ``y - y_bed < y_contact`` (default ``2 dx``: the two lowest particle layers, centred at
    dx/2 and 3dx/2; splash particles higher up are ignored). Sort them by x and split them into
    clusters wherever two x-consecutive ones are more than ``gap`` apart (default ``3 h``, the
    kernel support of eq. (1), ``h`` defaulting to ``dx``: particles further apart do not
    interact, so what lies beyond such a gap is a detached droplet). The main body is the
    cluster holding the contact particle nearest to ``x_anchor`` (default: the most upstream
    contact particle, i.e. the column at the upstream wall). x_front is the largest particle
    centre x of that cluster (no half-spacing added). NaN when no particle touches the bed.

    ``position``: (N, 2) particle centres, m.
    """
    pos = np.asarray(position, dtype=float)
    if pos.ndim != 2 or pos.shape[1] != 2:
        raise ValueError(f"surge_front: position must have shape (N, 2), got {pos.shape}")
    if not (dx > 0):
        raise ValueError(f"surge_front: dx must be positive, got {dx!r}")
    h = dx if h is None else h
    y_contact = FRONT_CONTACT_DX * dx if y_contact is None else y_contact
    gap = FRONT_GAP_H * h if gap is None else gap
    if not (gap > 0 and y_contact > 0):
        raise ValueError(f"surge_front: gap and y_contact must be positive, got {gap!r}, {y_contact!r}")
    ok = np.all(np.isfinite(pos), axis=1)
    contact = ok & (pos[:, 1] - y_bed < y_contact)
    x = np.sort(pos[contact, 0])
    if x.size == 0:
        return float("nan")
    breaks = np.flatnonzero(np.diff(x) > gap)       # cluster c ends at index breaks[c]
    ends = np.append(breaks, x.size - 1)
    i0 = 0 if x_anchor is None else int(np.argmin(np.abs(x - x_anchor)))
    return float(x[ends[np.searchsorted(ends, i0)]])


def surge_front_series(run, *, frames: Sequence[int] | None = None,
                       **kwargs) -> tuple[np.ndarray, np.ndarray]:
    """x_front (m) of every frame (or of the given frame indices) of a run.

    ``run``: a :class:`~taichi_sph.runfile.RunFile` or a path. dx and h come from the run's
    attributes; ``kwargs`` go to :func:`surge_front` (y_contact, gap, y_bed, x_anchor).
    Returns (frame times s, x_front m). Frames are read one at a time.
    """
    own = not isinstance(run, RunFile)
    rf = RunFile(run) if own else run
    try:
        attrs = rf.attrs
        dx = float(attrs["dx"])
        kwargs.setdefault("h", float(attrs.get("h", dx)))
        ks = range(rf.n_frames) if frames is None else list(frames)
        t = np.empty(len(ks))
        xf = np.empty(len(ks))
        for i, k in enumerate(ks):
            fr = rf.frame(k)
            t[i] = fr["time"]
            xf[i] = surge_front(fr["position"], dx=dx, **kwargs)
        return t, xf
    finally:
        if own:
            rf.close()


def front_X(x_front, column_width: float, y0: float):
    """Non-dimensional front position of Table 1: X = (x_front - x0) / y0, from the column's
    initial face at x0 = column_width."""
    return (np.asarray(x_front, dtype=float) - column_width) / y0


def ritter_front_X(T):
    """Ritter's dry-bed front, X = 2T from the gate (non-dimensional): an upper bound."""
    return 2.0 * np.asarray(T, dtype=float)


# ----------------------------------------------------------------------------- signals
class Peak(NamedTuple):
    value: float   # max of the signal
    time: float    # its time
    index: int     # its sample index


def _window_mask(t: np.ndarray, window) -> np.ndarray:
    if window is None:
        return np.ones(t.shape, dtype=bool)
    t0, t1 = window
    t0 = -np.inf if t0 is None else t0
    t1 = np.inf if t1 is None else t1
    if t1 < t0:
        raise ValueError(f"window {window!r}: end before start")
    return (t >= t0) & (t <= t1)


def _signal(t, p, fn):
    t = np.asarray(t, dtype=float)
    p = np.asarray(p, dtype=float)
    if t.ndim != 1 or p.ndim != 1 or t.shape != p.shape:
        raise ValueError(f"{fn}: t and p must be 1-D of the same length, got {t.shape}, {p.shape}")
    return t, p


def peak(t, p, window: tuple[float | None, float | None] | None = None) -> Peak:
    """Maximum of ``p`` and its time, over the samples with ``window[0] <= t <= window[1]``
    (the whole record if None; either end may be None). NaNs are ignored. The first sample
    wins a tie."""
    t, p = _signal(t, p, "peak")
    mask = _window_mask(t, window) & np.isfinite(p)
    if not mask.any():
        raise ValueError(f"peak: no finite sample inside the window {window!r}")
    idx = np.flatnonzero(mask)
    i = int(idx[np.argmax(p[idx])])
    return Peak(float(p[i]), float(t[i]), i)


def onset(t, p, threshold: float,
          window: tuple[float | None, float | None] | None = None) -> float:
    """Time of the first sample (inside the optional window) with ``p > threshold``; NaN if
    the signal never exceeds it. (Lobovsky's summary uses P > 0.05 in this sense.)"""
    t, p = _signal(t, p, "onset")
    mask = _window_mask(t, window) & (p > threshold)
    idx = np.flatnonzero(mask)
    return float(t[idx[0]]) if idx.size else float("nan")


# ----------------------------------------------------------------------------- run results
@dataclass
class Results:
    """Post-processed sensor data of one run (see :func:`load_results`).

    Pressures are Pa, forces N/m (per metre of depth), times s; ``P``, ``Phi``, ``T`` are
    the non-dimensional versions of eq. (17). ``force`` and ``Phi`` hold one entry per sensor
    array (group of positive area). Frames are not loaded: ``frame(k)`` and
    ``surge_front()`` reopen the file.
    """
    path: Path
    attrs: dict
    scaling: Scaling
    names: list[str]
    position: np.ndarray        # (m, 2) m
    area: np.ndarray            # (m,) m^2
    group: list[str]
    wall: list[str]
    t: np.ndarray               # (n,) s
    p_raw: np.ndarray           # (n, m) Pa, eq. (14) as recorded (non-finite -> 0)
    p: np.ndarray               # (n, m) Pa, filtered with eq. (15)
    tau: float                  # s, smoothing period used (0: unfiltered)
    force_raw: dict[str, np.ndarray]
    force: dict[str, np.ndarray]
    frame_times: np.ndarray     # (k,) s
    n_nonfinite: int = 0        # raw readings that were NaN/inf (sensor with no fluid) set to 0
    _front: dict = field(default_factory=dict, repr=False)

    # non-dimensional views
    @property
    def T(self) -> np.ndarray:
        return self.scaling.T(self.t)

    @property
    def tau_T(self) -> float:
        return float(self.scaling.T(self.tau))

    @property
    def P_raw(self) -> np.ndarray:
        return self.scaling.P(self.p_raw)

    @property
    def P(self) -> np.ndarray:
        return self.scaling.P(self.p)

    @property
    def Phi_raw(self) -> dict[str, np.ndarray]:
        return {g: self.scaling.Phi(F) for g, F in self.force_raw.items()}

    @property
    def Phi(self) -> dict[str, np.ndarray]:
        return {g: self.scaling.Phi(F) for g, F in self.force.items()}

    @property
    def frame_T(self) -> np.ndarray:
        return self.scaling.T(self.frame_times)

    @property
    def groups(self) -> dict[str, np.ndarray]:
        """Sensor indices of every group (arrays and point sensors)."""
        out: dict[str, list[int]] = {}
        for i, g in enumerate(self.group):
            out.setdefault(g, []).append(i)
        return {g: np.asarray(ix) for g, ix in out.items()}

    def index(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"no sensor named {name!r}") from None

    def pressure(self, name: str, filtered: bool = True) -> np.ndarray:
        """(n,) pressure of one sensor, Pa."""
        return (self.p if filtered else self.p_raw)[:, self.index(name)]

    # lazily read data
    def frame(self, k: int) -> dict:
        with RunFile(self.path) as run:
            return run.frame(k)

    def surge_front(self, **kwargs) -> tuple[np.ndarray, np.ndarray]:
        """(frame times s, x_front m) of all frames, computed on first call and cached per
        set of :func:`surge_front` options."""
        key = tuple(sorted(kwargs.items()))
        if key not in self._front:
            if self.frame_times.size == 0:
                self._front[key] = (np.empty(0), np.empty(0))
            else:
                self._front[key] = surge_front_series(self.path, **kwargs)
        return self._front[key]

    def surge_front_X(self, **kwargs) -> tuple[np.ndarray, np.ndarray]:
        """(T, X) of the surge front, X from the column's face as in Table 1."""
        t, xf = self.surge_front(**kwargs)
        return self.scaling.T(t), front_X(xf, self.scaling.x0, self.scaling.y0)


def default_tau(scaling: Scaling) -> float:
    """Physical smoothing period (s) of :data:`DEFAULT_TAU_T` for this scaling."""
    return float(scaling.t_from_T(DEFAULT_TAU_T))


def load_results(path, tau: float | None = None, *, front: bool = False) -> Results:
    """Read a run file and post-process its sensors.

    ``tau``: smoothing period of eq. (15) in seconds; None takes :data:`DEFAULT_TAU_T` in
    non-dimensional time (see its comment), 0 leaves the signals unfiltered. Non-finite raw
    readings (a sensor with no fluid in its support has no eq. (14) value) are set to the
    free-surface pressure 0 and counted in ``n_nonfinite``. Forces (eq. 16) are given per
    sensor array. ``front=True`` computes the surge-front series now instead of on demand.
    """
    with RunFile(path) as run:
        attrs = run.attrs
        s = run.sensors()
        frame_times = np.asarray(run.frame_times, dtype=float)
    scaling = Scaling.from_attrs(attrs)
    tau = default_tau(scaling) if tau is None else float(tau)
    p_raw = np.asarray(s.pressure, dtype=float).reshape(len(s.time), len(s.names))
    bad = ~np.isfinite(p_raw)
    n_bad = int(bad.sum())
    if n_bad:
        p_raw = np.where(bad, 0.0, p_raw)
    t = np.asarray(s.time, dtype=float)
    p = gaussian_time_filter(t, p_raw, tau)
    area = np.asarray(s.area, dtype=float)
    arrays = array_groups(s.group, area)
    res = Results(path=Path(path), attrs=attrs, scaling=scaling, names=list(s.names),
                  position=np.asarray(s.position, dtype=float), area=area, group=list(s.group),
                  wall=list(s.wall), t=t, p_raw=p_raw, p=p, tau=tau,
                  force_raw={g: group_force(p_raw, area, s.group, g) for g in arrays},
                  force={g: group_force(p, area, s.group, g) for g in arrays},
                  frame_times=frame_times, n_nonfinite=n_bad)
    if front:
        res.surge_front()
    return res


# ----------------------------------------------------------------------------- reference data
#: Table 1 of the paper: Lobovsky et al. (2014) surge front X (from the column face) at T.
LOBOVSKY_TABLE1 = {0.5: 0.397, 1.0: 0.894, 1.5: 1.580, 2.0: 2.361}
#: Table 1 of the paper: its SPH simulation (y0 = 0.3 m, A = 0.5), X at T.
PAPER_TABLE1_SIM = {0.5: 0.291, 1.0: 0.914, 1.5: 1.691, 2.0: 2.558}
#: Section 5 of the paper: Lobovsky's sensor-1 (3 mm) peak P over the repetitions, y0 = 0.3 m.
LOBOVSKY_SENSOR1_PEAK = {"median": 3.11, "p2.5": 2.55, "p97.5": 4.45}
#: Wave-gauge x positions (m from the upstream wall) of the water-level file's header.
LOBOVSKY_GAUGE_X = {"H1": 0.300, "H2": 0.865, "H3": 1.114, "H4": 1.3625}

REFERENCE_ENV = "TAICHI_SPH_REFERENCE"
EVENT5_FILE = "lobovsky2014_H300_event5_supplementary_summary.csv"
SENSOR2_BAND_FILE = "lobovsky2014_H300_sensor2_percentile_band_sampled.csv"
WATERLEVELS_FILE = "lobovsky2014_H300_waterlevels_sampled.csv"


def paper_force_fit(X):
    """The paper's fit of the first-phase force maxima, eq. (19): Phi = 0.805^(1.05 X),
    X the wall's distance from the column face over y0 (Phi = 1 at X = 0, hydrostatic)."""
    return 0.805 ** (1.05 * np.asarray(X, dtype=float))


def reference_dir() -> Path:
    """The reference-data folder: $TAICHI_SPH_REFERENCE, else ``<repo>/../shared/reference``
    with ``<repo>`` the parent of the ``taichi_sph`` package. FileNotFoundError if missing."""
    env = os.environ.get(REFERENCE_ENV)
    d = Path(env) if env else Path(__file__).resolve().parent.parent.parent / "shared" / "reference"
    if not d.is_dir():
        how = f"${REFERENCE_ENV}={env}" if env else f"the default {d} (set ${REFERENCE_ENV} to override)"
        raise FileNotFoundError(f"reference data folder not found: {how}")
    return d


def _read_csv(name: str) -> tuple[list[str], list[list[str]], list[str]]:
    """(header, rows, comment lines) of one reference CSV; '#' lines are comments."""
    path = reference_dir() / name
    if not path.is_file():
        raise FileNotFoundError(f"reference file missing: {path}")
    comments, lines = [], []
    with open(path, newline="", encoding="utf-8") as f:
        for line in f:
            if line.lstrip().startswith("#"):
                comments.append(line.rstrip("\n"))
            elif line.strip():
                lines.append(line)
    rows = list(csv.reader(lines))
    if not rows:
        raise ValueError(f"{path}: no header line")
    header = [c.strip() for c in rows[0]]
    for r in rows[1:]:
        if len(r) != len(header):
            raise ValueError(f"{path}: a row has {len(r)} fields, the header {len(header)}")
    return header, [[c.strip() for c in r] for r in rows[1:]], comments


def reference_source(name: str) -> str:
    """The '#' comment block (source and provenance) of a reference CSV, for citation."""
    return "\n".join(_read_csv(name)[2])


def _number(s: str):
    if s == "":
        return None
    try:
        return float(s)
    except ValueError:
        return s


def _columns(name: str) -> dict[str, np.ndarray]:
    header, rows, _ = _read_csv(name)
    data = np.array([[float(c) if c else np.nan for c in r] for r in rows], dtype=float)
    out = {h: data[:, j] for j, h in enumerate(header)}
    out["T"] = out["t_star"]
    return out


def load_lobovsky_event5() -> dict[str, dict]:
    """Lobovsky et al. (2014), H = 300 mm, one repetition ("peak event 5"): per sensor ("1",
    "2", "2L", "3", "4") a dict of the CSV's columns (onset_tstar, peak_tstar, peak_pstar, ...;
    numbers as float, empty fields as None). Times are T, pressures P of eq. (17)."""
    header, rows, _ = _read_csv(EVENT5_FILE)
    out = {}
    for r in rows:
        rec = {h: (v if h in ("sensor", "source_file") else _number(v)) for h, v in zip(header, r)}
        out[rec["sensor"]] = rec
    return out


def load_lobovsky_sensor2_band() -> dict[str, np.ndarray]:
    """Lobovsky et al. (2014), H = 300 mm, sensor 2 (15 mm): pointwise 2.5 %, 50 %, 97.5 %
    percentiles of P across the repetitions versus T. Keys: the CSV columns (t_star, p2.5,
    median, p97.5) and "T" (= t_star)."""
    return _columns(SENSOR2_BAND_FILE)


def load_lobovsky_waterlevels() -> dict[str, np.ndarray]:
    """Lobovsky et al. (2014), H = 300 mm: water height h/H at the gauges (H1, H2a, H2b, H3a,
    H3b, H4a, H4b; x in :data:`LOBOVSKY_GAUGE_X`) versus T. Keys: the CSV columns and "T"."""
    return _columns(WATERLEVELS_FILE)
