"""The validation's measurements of runs against Lobovsky et al. (2014): numpy and h5py only
(no Taichi, no matplotlib). The validation workflows (:mod:`taichi_sph.workflows.validation`,
:mod:`taichi_sph.workflows.validation3d`) and the tools measure with these:

* the hydrostatic tank: time-averaged sensor errors against rho0 g (H - y) (the paper's Fig. 3);
* onsets and peaks of the wall sensors P1-P4 in the first-impact window, filtered by eq. (15)
  and raw, for an SPH run (:class:`Signals`) and for Lobovsky's event-5 record
  (:class:`Experiment`) with the same code, so that both are measured alike;
* the tau rule (:func:`choose_tau`): the smoothing period that leaves
  :data:`~taichi_sph.analysis.filter.TAU_RULE_ATTENUATION` of the acoustic ringing after the
  impact, and whether it still gives :data:`~taichi_sph.analysis.filter.DEFAULT_TAU_T`;
* like with like (:func:`compare`): every experimental series filtered with the same tau in
  seconds as the SPH; the 100-repetition sensor-1 peak statistics brought onto the filtered
  scale by event 5's filtered-to-raw ratio; the sensor-2 percentile band filtered;
* the ringing spectrum and the sound-speed check (:func:`c0_check`);
* the pressure impulses (:func:`sensor_impulses`): the integral of the raw P over fixed windows
  of T from each sensor's raw onset, for SPH and the experiment alike;
* the water-level gauges H1-H4 (:mod:`taichi_sph.analysis.gauges`);
* the surge front at given T (:func:`front_at`), convergence, the validation's marks (:func:`marks`);
* the ensemble of realisations (:func:`load_ensemble`, :func:`write_ensemble_csv`; the CSV's
  columns and statistics in :mod:`taichi_sph.analysis.ensemble`).

Times are in T = t sqrt(g/y0), pressures in P = p/(rho g y0) (eq. 17) unless a name says s.
"""
from __future__ import annotations

import csv
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from ..io.runfile import RunFile
from .filter import DEFAULT_TAU_T, TAU_RULE_ATTENUATION, TAU_RULE_RTOL, gaussian_time_filter, tau_for_period, transfer
from .force import array_groups, wall_force
from .reference import LOBOVSKY_SENSOR1_PEAK, load_lobovsky_event5_record
from .results import Results, load_results
from .signals import Peak, onset, peak
from .ensemble import ENSEMBLE_COLUMNS, EnsembleMember, relative_path
from .impacts import impulse, phase_one

# ----------------------------------------------------------------------------- the marks
HYDRO_TOL = 0.03            # |error| of every sensor below the top tenth of the depth
HYDRO_TOP_FRACTION = 0.10   # the top tenth, left out of the mark (few particles above a sensor)
HYDRO_SETTLED_FROM = 0.5    # time-average over the second half of the record (settled)
FRONT_T = (0.5, 1.0, 1.5, 2.0)
FRONT_MARK_T = (1.0, 1.5, 2.0)
FRONT_TOL = 0.10
P1_ONSET_TOL = 0.15         # in T
PEAK_TOL = 0.25             # P2, P3 peaks against the measured repetition, filtered alike
CONV_TOL = 0.10             # P2-P4 peaks of the two finest resolutions

# ----------------------------------------------------------------------------- signal analysis
ONSET_THRESHOLD = 0.05      # P, Lobovsky's summary: onset = first sample with P > 0.05
#: First-impact window, relative to the arrival at sensor 1 (its raw onset): for H = 300 mm it
#: is about Lobovsky's 2.2 < T < 3.6 of the event-5 summary.
IMPACT_WINDOW = (-0.2, 1.2)
#: The later maximum (P4 has no first-impact peak in the experiment): up to this T, the end of
#: the event-5 record (7.15).
LATE_T_MAX = 7.1
#: The quasi-steady phase after the first impact in which the acoustic ringing of the sensors
#: is measured to choose tau (relative to the arrival; T ~ 3.0-4.0 for H = 300 mm).
RINGING_WINDOW = (0.6, 1.6)
RINGING_SENSORS = ("P1", "P2", "P3")
RINGING_PERIODS = (0.008, 0.2)  # periods searched (T); the high-pass below removes longer ones
RINGING_HIGHPASS_TAU_T = 0.1    # the slow part removed before the spectrum (eq. 15 filter)
RINGING_MIN_SAMPLES = 16
TAU_BOUNDS = (0.005, 0.05)      # the rule's result is kept within these (T)
TAU_ROUND = 3                   # the rule's result is rounded to 0.001
#: The smoothing periods, in ms, at which the report compares SPH and experiment.
TAU_COMPARE_MS = (2.0, 5.0, 10.0)
#: The scan of the P1 peak against tau (T; 0 = raw).
TAU_SCAN = (0.0, 0.0025, 0.005, 0.01, 0.015, 0.02, 0.03, 0.04, 0.06, 0.08)
SENSORS = ("P1", "P2", "P3", "P4")
#: The sensor of the event-5 summary (``load_lobovsky_event5``) for each SPH sensor.
EVENT5_KEY = {"P1": "1", "P2": "2", "P3": "3", "P4": "4"}
#: The column of the event-5 record (``load_lobovsky_event5_record``) for each sensor name.
RECORD_COLUMN = {"P1": "S1", "P2": "S2", "P2L": "S2L", "P3": "S3", "P4": "S4"}
#: The experiment's column height (m): its T and P are scaled with it (reference README).
EXPERIMENT_H = 0.3
EXPERIMENT_G = 9.81
#: The sensor-2 percentile band is given at coarse T; it is interpolated linearly onto this
#: step (T) before it is filtered.
BAND_RESAMPLE_DT = 0.001
#: The phase-one force of the ensemble and report: the sensor array on the downstream wall.
FORCE_GROUP = "wall"
#: The windows of the pressure impulse, in T from each sensor's raw onset (17.5, 35 and 87 ms for
#: y0 = 0.3 m): the spike, the spike and the rise after it, the whole first impact.
IMPULSE_WINDOWS_T = (0.1, 0.2, 0.5)


def rel(a, b) -> float:
    """(a - b) / |b|; NaN when either is missing or b = 0."""
    try:
        a, b = float(a), float(b)
    except (TypeError, ValueError):
        return float("nan")
    if not (math.isfinite(a) and math.isfinite(b)) or b == 0:
        return float("nan")
    return (a - b) / abs(b)


def _within(x: float, tol: float):
    """|x| <= tol, or None when x is not a number."""
    return None if not math.isfinite(x) else bool(abs(x) <= tol)


# ============================================================================ ringing spectrum
def ringing_spectrum(T, P, window, highpass_tau: float = RINGING_HIGHPASS_TAU_T):
    """(periods, power, rms) of the fast part of ``P`` inside ``window`` (T units).

    The slow part is removed first (``P`` minus ``P`` filtered with ``highpass_tau``), the rest
    is Hann-windowed and zero-padded 8 times; the power spectra of the columns of a 2-D ``P``
    are summed. ``rms`` is that of the high-passed signal in the window. Empty arrays and NaN
    when the window holds fewer than 16 samples.
    """
    T = np.asarray(T, dtype=float)
    P2 = np.asarray(P, dtype=float).reshape(len(T), -1)
    m = (T >= window[0]) & (T <= window[1])
    if m.sum() < RINGING_MIN_SAMPLES:
        return np.empty(0), np.empty(0), float("nan")
    hp = P2 - gaussian_time_filter(T, P2, highpass_tau)
    x = hp[m]
    dT = float(np.median(np.diff(T[m])))
    x = x - x.mean(axis=0)
    rms = float(np.sqrt(np.mean(x ** 2)))
    n = x.shape[0]
    nfft = 8 * n
    power = (np.abs(np.fft.rfft(x * np.hanning(n)[:, None], n=nfft, axis=0)) ** 2).sum(axis=1)
    f = np.fft.rfftfreq(nfft, dT)
    return 1.0 / f[1:], power[1:], rms


def dominant_period(T, P, window, periods=RINGING_PERIODS,
                    highpass_tau: float = RINGING_HIGHPASS_TAU_T) -> tuple[float, float]:
    """(period, rms) of the strongest oscillation of ``P`` inside ``window`` (T units): the
    maximum of :func:`ringing_spectrum` among ``periods``. NaN period when there is none."""
    per, power, rms = ringing_spectrum(T, P, window, highpass_tau)
    sel = (per >= periods[0]) & (per <= periods[1])
    if not sel.any():
        return float("nan"), rms
    return float(per[sel][np.argmax(power[sel])]), rms


def spectral_peak_near(per, power, target: float, lo: float = 0.75, hi: float = 1.25) -> tuple[float, float]:
    """(period, power) of the strongest local maximum of a spectrum with ``lo target <= period
    <= hi target``; (NaN, 0) when there is none."""
    per = np.asarray(per, dtype=float)
    power = np.asarray(power, dtype=float)
    if per.size < 3 or not math.isfinite(target):
        return float("nan"), 0.0
    i = np.flatnonzero((power[1:-1] >= power[:-2]) & (power[1:-1] >= power[2:])) + 1
    i = i[(per[i] >= lo * target) & (per[i] <= hi * target)]
    if i.size == 0:
        return float("nan"), 0.0
    k = i[np.argmax(power[i])]
    return float(per[k]), float(power[k])


# ============================================================================ hydrostatic tank
def settled_mean(t, p, from_fraction: float = HYDRO_SETTLED_FROM) -> np.ndarray:
    """Time average of ``p`` (n,) or (n, m) over ``t >= t0 + from_fraction (t_end - t0)``."""
    t = np.asarray(t, dtype=float)
    m = t >= t[0] + from_fraction * (t[-1] - t[0])
    return np.asarray(p, dtype=float)[m].mean(axis=0)


@dataclass
class Hydro:
    y: np.ndarray          # sensor heights, m
    p: np.ndarray          # time-averaged reading, Pa
    p_ref: np.ndarray      # rho0 g (H - y)
    err: np.ndarray        # (p - p_ref) / p_ref, relative to the local pressure
    err_bed: np.ndarray    # (p - p_ref) / (rho0 g H)
    below: np.ndarray      # sensors below the top tenth
    H: float
    rho0: float
    g: float
    Phi: float             # time-averaged wall force of the array / (rho0 g H^2 / 2)

    @property
    def max_err(self) -> float:
        return float(np.max(np.abs(self.err[self.below])))

    @property
    def worst_y(self) -> float:
        return float(self.y[self.below][np.argmax(np.abs(self.err[self.below]))])

    def P(self, p) -> np.ndarray:
        """A pressure (Pa) in units of rho0 g H."""
        return np.asarray(p, dtype=float) / (self.rho0 * self.g * self.H)


def hydrostatic_errors(y, p_mean, H: float, rho0: float, g: float,
                       top_fraction: float = HYDRO_TOP_FRACTION, Phi: float = float("nan")) -> Hydro:
    """Errors of a time-averaged sensor profile against p = rho0 g (H - y)."""
    y = np.asarray(y, dtype=float)
    p_mean = np.asarray(p_mean, dtype=float)
    p_ref = rho0 * g * (H - y)
    with np.errstate(divide="ignore", invalid="ignore"):
        err = (p_mean - p_ref) / p_ref
    return Hydro(y=y, p=p_mean, p_ref=p_ref, err=err, err_bed=(p_mean - p_ref) / (rho0 * g * H),
                 below=y < (1.0 - top_fraction) * H, H=H, rho0=rho0, g=g, Phi=Phi)


def hydrostatic_run(path) -> Hydro:
    """:func:`hydrostatic_errors` of a run's first sensor array, settled (:func:`settled_mean`)."""
    res = load_results(path, tau=0.0)
    groups = array_groups(res.group, res.area)
    if not groups:
        raise ValueError(f"{path}: no sensor array (a group of positive area) to compare with rho g (H - y)")
    idx = res.groups[groups[0]]
    p = settled_mean(res.t, res.p_raw[:, idx])
    Phi = float(res.scaling.Phi(wall_force(p, res.area[idx])))
    return hydrostatic_errors(res.position[idx, 1], p, res.scaling.y0, res.scaling.rho0, res.scaling.g, Phi=Phi)


def lattice_sensor_offset(y_s: float, support: float = 3.0, h: float = 1.0) -> float:
    """Kernel-weighted mean height, in dx, of the fluid particles above a wall sensor at height
    ``y_s`` (in dx) over a square lattice of fluid (centres at (i + 1/2) dx from the wall and the
    bed) with the truncated Gaussian of eq. (1), ``h`` in dx (1: the paper's h = dx) and cut at
    ``support`` h: the uncorrected eq. (14) reading is then low by rho g times this offset in a
    fluid at rest (the bias the correction removes)."""
    reach = support * h
    n = int(math.ceil(reach + abs(y_s))) + 2
    i, j = np.meshgrid(np.arange(n), np.arange(n + int(abs(y_s)) + 2), indexing="ij")
    x, y = (i + 0.5), (j + 0.5)
    r2 = x ** 2 + (y - y_s) ** 2
    w = np.where(r2 < reach ** 2, np.exp(-r2 / (h * h)), 0.0)
    return float((w * (y - y_s)).sum() / w.sum())


def particle_hydro_fit(position, pressure, density, H: float, rho0: float, g: float) -> dict:
    """How far the fluid particles themselves are from rho0 g (H - y): a least-squares line
    p = -k rho0 g (y - y_s) through the particles below 0.9 H (slope factor k, surface y_s), the
    mean density over rho0 and the mean ratio p / (rho0 g (H - y)) below 0.9 H."""
    y = np.asarray(position, dtype=float)[:, 1]
    p = np.asarray(pressure, dtype=float)
    m = y < 0.9 * H
    A = np.polyfit(y[m], p[m], 1)
    return {"k": float(-A[0] / (rho0 * g)), "surface": float(-A[1] / A[0]),
            "rho_ratio": float(np.mean(density) / rho0),
            "ratio": float(np.mean(p[m] / (rho0 * g * (H - y[m])))), "y_top": float(y.max())}


def last_frame_hydro_fit(path) -> dict | None:
    """:func:`particle_hydro_fit` of a run's last frame; None when it has no frame."""
    with RunFile(path) as run:
        if not run.n_frames:
            return None
        fr = run.frame(-1)
        a = run.attrs
    return particle_hydro_fit(fr["position"], fr["pressure"], fr["density"], float(a["column_height"]),
                              float(a["rho0"]), float(a["g"]))


# ============================================================================ front
def front_at(T_frames, X_frames, T_query) -> np.ndarray:
    """Surge front X at the query times, linear between frames (NaN outside the frames)."""
    T_frames = np.asarray(T_frames, dtype=float)
    X_frames = np.asarray(X_frames, dtype=float)
    ok = np.isfinite(X_frames)
    if not ok.any():
        return np.full(np.shape(T_query), np.nan)
    return np.interp(np.asarray(T_query, dtype=float), T_frames[ok], X_frames[ok],
                     left=np.nan, right=np.nan)


# ============================================================================ sensor signals
@dataclass
class SensorMetrics:
    name: str
    peak: float            # filtered peak in the first-impact window (P)
    peak_T: float
    onset: float           # first T with filtered P > 0.05
    onset_raw: float       # first T with raw P > 0.05
    peak_raw: float
    peak_raw_T: float


def arrival(T, P_raw_1, threshold: float = ONSET_THRESHOLD) -> float:
    """The first impact: the first T at which sensor 1's raw reading exceeds the threshold."""
    return onset(T, P_raw_1, threshold)


def impact_window(T_arrival: float) -> tuple[float | None, float | None]:
    if not math.isfinite(T_arrival):
        return (None, None)
    return (T_arrival + IMPACT_WINDOW[0], T_arrival + IMPACT_WINDOW[1])


def _peak_or_nan(T, P, window) -> Peak:
    try:
        return peak(T, P, window)
    except ValueError:
        return Peak(float("nan"), float("nan"), -1)


def sensor_metrics(name: str, T, P_raw, tau_T: float, window) -> SensorMetrics:
    """Peak (filtered and raw) in the window and onsets (filtered and raw) of one sensor."""
    P = gaussian_time_filter(T, P_raw, tau_T)
    pk, pr = _peak_or_nan(T, P, window), _peak_or_nan(T, P_raw, window)
    return SensorMetrics(name, pk.value, pk.time, onset(T, P, ONSET_THRESHOLD),
                         onset(T, P_raw, ONSET_THRESHOLD), pr.value, pr.time)


@dataclass
class Impulses:
    """One sensor's pressure impulses: the integral of its raw P over T from its raw onset."""
    name: str
    onset: float                       # the first T at which the raw P exceeds 0.05
    values: dict[float, float]         # window (T) -> integral of P dT

    def __getitem__(self, window: float) -> float:
        return self.values.get(window, float("nan"))


def sensor_impulses(name: str, T, P_raw, windows=IMPULSE_WINDOWS_T, search_from: float | None = None) -> Impulses:
    """The impulses of one sensor over ``windows`` (T) from its raw onset (the first raw P >
    0.05 from ``search_from`` on). Raw, not filtered: the filter would move part of the spike to
    before the onset, and over these windows it hardly changes the integral otherwise; an SPH
    run and the experiment are measured alike."""
    on = onset(T, P_raw, ONSET_THRESHOLD, (search_from, None))
    return Impulses(name, on, {float(w): impulse(T, P_raw, on, w) for w in windows})


@dataclass
class SensorSeries:
    """Point-sensor records P(T), raw, with the first-impact analysis: an SPH run's
    (:class:`Signals`) or the experiment's (:class:`Experiment`), measured by the same code."""
    T: np.ndarray
    P_raw: dict[str, np.ndarray]
    T_arrival: float = float("nan")
    label: str = ""

    def __post_init__(self):
        if "P1" in self.P_raw and not math.isfinite(self.T_arrival):
            self.T_arrival = arrival(self.T, self.P_raw["P1"])

    @property
    def window(self):
        return impact_window(self.T_arrival)

    def metrics(self, tau_T: float) -> dict[str, SensorMetrics]:
        """:func:`sensor_metrics` of every sensor, filtered with ``tau_T`` (in this record's T)."""
        return {n: sensor_metrics(n, self.T, p, tau_T, self.window) for n, p in self.P_raw.items()}

    def P(self, name: str, tau_T: float) -> np.ndarray:
        return gaussian_time_filter(self.T, self.P_raw[name], tau_T)

    def impulses(self, windows=IMPULSE_WINDOWS_T) -> dict[str, Impulses]:
        """:func:`sensor_impulses` of every sensor, the onsets sought from the start of the
        first-impact window (so that nothing before the arrival at sensor 1 counts)."""
        start = self.window[0]
        return {n: sensor_impulses(n, self.T, p, windows, start) for n, p in self.P_raw.items()}

    def late_peak(self, name: str, tau_T: float, T_max: float = LATE_T_MAX) -> Peak:
        """The largest filtered P of a sensor from the arrival up to ``T_max`` (the later waves)."""
        if name not in self.P_raw or not math.isfinite(self.T_arrival):
            return Peak(float("nan"), float("nan"), -1)
        return _peak_or_nan(self.T, self.P(name, tau_T), (self.T_arrival, T_max))

    def _ringing_input(self):
        names = [n for n in RINGING_SENSORS if n in self.P_raw]
        if not names or not math.isfinite(self.T_arrival):
            return None
        P = np.stack([self.P_raw[n] for n in names], axis=1)
        return P, (self.T_arrival + RINGING_WINDOW[0], self.T_arrival + RINGING_WINDOW[1])

    def ringing(self) -> tuple[float, float]:
        """(period, rms) of the dominant oscillation of P1-P3 after the first impact."""
        x = self._ringing_input()
        return (float("nan"), float("nan")) if x is None else dominant_period(self.T, *x)

    def ringing_spectrum(self):
        x = self._ringing_input()
        return (np.empty(0), np.empty(0), float("nan")) if x is None else ringing_spectrum(self.T, *x)


@dataclass
class Signals(SensorSeries):
    """One run's sensor data in non-dimensional form (raw), plus the run's facts."""
    key: str = ""
    path: Path | None = None
    attrs: dict = field(default_factory=dict)
    res: Results | None = None                 # loaded unfiltered (tau = 0)

    @classmethod
    def load(cls, path, key: str = "", label: str = "") -> "Signals":
        res = load_results(path, tau=0.0)
        P_raw = {n: res.P_raw[:, res.index(n)] for n in SENSORS if n in res.names}
        return cls(T=res.T, P_raw=P_raw, label=label or key, key=key, path=Path(path),
                   attrs=dict(res.attrs), res=res)

    @property
    def scaling(self):
        return self.res.scaling

    def tau_T_of_s(self, tau_s: float) -> float:
        """A smoothing period in seconds in this run's T units."""
        return float(self.scaling.T(tau_s))

    def force_group(self) -> str:
        """The sensor array whose force is analysed: :data:`FORCE_GROUP` if the run has it,
        else its first array."""
        groups = array_groups(self.res.group, self.res.area)
        if not groups:
            raise ValueError(f"{self.path}: no sensor array to compute the wall force from")
        return FORCE_GROUP if FORCE_GROUP in groups else groups[0]

    def Phi(self, tau_T: float) -> np.ndarray:
        """The wall force of eq. (16) of the downstream array, filtered, as Phi of eq. (17)."""
        idx = self.res.groups[self.force_group()]
        p = gaussian_time_filter(self.T, self.res.p_raw[:, idx], tau_T)
        return self.scaling.Phi(wall_force(p, self.res.area[idx]))

    def front(self) -> tuple[np.ndarray, np.ndarray]:
        return self.res.surge_front_X()

    @property
    def X_wall(self) -> float:
        """The downstream wall's distance from the column face over y0 (the paper's X)."""
        return (float(self.attrs["wall_x"]) - self.scaling.x0) / self.scaling.y0

    # run facts
    @property
    def dx(self) -> float:
        return float(self.attrs["dx"])

    @property
    def n_fluid(self) -> int:
        return int(self.attrs.get("n_fluid", 0))

    @property
    def n_wall(self) -> int:
        return int(self.attrs.get("n_wall", 0))

    @property
    def steps(self) -> int:
        return int(self.attrs.get("steps", 0))

    @property
    def wall_time(self) -> float:
        return float(self.attrs.get("wall_time_s", float("nan")))

    @property
    def particle_steps_per_s(self) -> float:
        w = self.wall_time
        return (self.n_fluid + self.n_wall) * self.steps / w if w > 0 else float("nan")

    @property
    def fluid_steps_per_s(self) -> float:
        w = self.wall_time
        return self.n_fluid * self.steps / w if w > 0 else float("nan")


#: The event-5 record's T is printed with 6 significant digits: it is sampled uniformly at 20 kHz
#: but its T deviate from the uniform grid by up to this (rounding, not timing).
EXPERIMENT_T_ROUNDING = 1e-5


def uniform_times(T: np.ndarray, rounding: float = EXPERIMENT_T_ROUNDING) -> np.ndarray:
    """``T`` replaced by the uniform grid through its ends when every sample lies within
    ``rounding`` of it (a uniformly sampled record whose times were printed rounded), so that
    the filter takes its convolution path; ``T`` unchanged otherwise."""
    if T.size < 3:
        return T
    grid = np.linspace(T[0], T[-1], T.size)
    return grid if float(np.max(np.abs(T - grid))) <= rounding else T


@dataclass
class Experiment(SensorSeries):
    """Lobovsky's event-5 record (20 kHz), the sensors named as the SPH ones (P1, P2, P2L, P3,
    P4). T and P are scaled with :data:`EXPERIMENT_H`."""
    @classmethod
    def load(cls, record: dict | None = None) -> "Experiment":
        rec = load_lobovsky_event5_record() if record is None else record
        missing = [c for c in ("T", *RECORD_COLUMN.values()) if c not in rec]
        if missing:
            raise ValueError(f"event-5 record lacks the columns {', '.join(missing)}")
        T = uniform_times(np.asarray(rec["T"], dtype=float))
        return cls(T=T, P_raw={n: np.asarray(rec[c], dtype=float) for n, c in RECORD_COLUMN.items()},
                   label="Lobovsky et al. (2014), event 5")

    @staticmethod
    def tau_T_of_s(tau_s: float) -> float:
        return float(tau_s) * math.sqrt(EXPERIMENT_G / EXPERIMENT_H)


# ============================================================================ the tau rule
@dataclass(frozen=True)
class TauChoice:
    """The report's smoothing period and what the rule gives on the run it is measured on."""
    tau_T: float           # used by the report: DEFAULT_TAU_T unless given
    rule_T: float          # the rule on this run (NaN without a ringing window)
    period: float          # the dominant ringing period it measured (T)
    rms: float             # the ringing's rms (P)
    how: str
    given: bool = False    # tau_T was given (--tau), not the default

    @property
    def default(self) -> float:
        return DEFAULT_TAU_T

    @property
    def holds(self):
        """Does the rule still give DEFAULT_TAU_T (within TAU_RULE_RTOL)? None if unmeasured."""
        return _within(rel(self.rule_T, DEFAULT_TAU_T), TAU_RULE_RTOL)

    @property
    def gain(self) -> float:
        """The fraction of the measured ringing that the report's tau leaves."""
        return float(transfer(self.period, self.tau_T)) if math.isfinite(self.period) else float("nan")


def rule_tau(period: float) -> tuple[float, str]:
    """(tau_T, how) of the rule for a ringing period (T): tau leaves TAU_RULE_ATTENUATION of it,
    rounded to 0.001 and kept within TAU_BOUNDS."""
    if not math.isfinite(period):
        return float("nan"), "no ringing window in the record"
    tau = round(tau_for_period(period, TAU_RULE_ATTENUATION), TAU_ROUND)
    how = f"{TAU_RULE_ATTENUATION:g} of the ringing of period {period:.4f}"
    lo, hi = TAU_BOUNDS
    if not lo <= tau <= hi:
        how += f" gives {tau:.3f}, clipped to [{lo}, {hi}]"
        tau = min(max(tau, lo), hi)
    return tau, how


def choose_tau(sig: SensorSeries, override: float | None = None) -> TauChoice:
    """The report's tau: ``override`` if given, else the documented DEFAULT_TAU_T; and the
    rule measured on ``sig`` (the finest H = 300 mm run) beside it."""
    period, rms = sig.ringing()
    rule, how = rule_tau(period)
    if override is None:
        return TauChoice(DEFAULT_TAU_T, rule, period, rms, how)
    return TauChoice(float(override), rule, period, rms, how, given=True)


# ============================================================================ like with like
def filter_band(band: dict, tau_T: float, step: float = BAND_RESAMPLE_DT) -> dict[str, np.ndarray]:
    """The sensor-2 percentile band (keys T, p2.5, median, p97.5) interpolated linearly onto a
    uniform T step and filtered with eq. (15) at ``tau_T`` (experiment's T), curve by curve.

    An approximation: the percentile across runs of filtered records is not the filtered
    percentile curve (the runs' peaks fall at different times, so filtering the percentile
    curves differs from filtering each run); and the band is only known at its coarse samples.
    """
    T = np.asarray(band["T"], dtype=float)
    if T.size < 2 or not np.all(np.diff(T) > 0):
        raise ValueError("filter_band: the band's T must have >= 2 increasing samples")
    Tf = np.arange(T[0], T[-1] + 0.5 * step, step)
    out = {"T": Tf}
    for k in ("p2.5", "median", "p97.5"):
        out[k] = gaussian_time_filter(Tf, np.interp(Tf, T, np.asarray(band[k], dtype=float)), tau_T)
    return out


def band_maxima(band: dict) -> dict[str, float]:
    """The largest value of each percentile curve (p2.5, median, p97.5)."""
    return {k: float(np.nanmax(band[k])) for k in ("p2.5", "median", "p97.5")}


def scale_s1_stats(ratio: float, stats: dict = LOBOVSKY_SENSOR1_PEAK) -> dict[str, float]:
    """The 100-repetition sensor-1 peak statistics (raw peaks only) on the filtered scale: each
    multiplied by event 5's filtered-to-raw peak ratio at the same tau. Assumes every
    repetition's spike has event 5's shape (see :class:`Comparison`)."""
    return {k: float(v) * ratio for k, v in stats.items()}


@dataclass
class Comparison:
    """SPH and experiment at one smoothing period, both filtered with the same tau in seconds.

    ``s1_ratio`` is event 5's filtered-to-raw sensor-1 peak ratio; ``s1`` the 100-repetition
    statistics times that ratio. Its limits: it assumes every repetition's spike has event 5's
    shape; spikes sharper than event 5's lose more to the filter, broader ones less, so the
    scaled band is a guide, not a measurement. ``band`` is the filtered sensor-2 percentile band
    (:func:`filter_band`, itself an approximation) and ``band_max`` its maxima.
    """
    label: str
    tau_s: float
    tau_T: float                          # in the SPH run's T
    sph: dict[str, SensorMetrics]
    exp: dict[str, SensorMetrics]
    sph_late: dict[str, Peak]
    exp_late: dict[str, Peak]
    s1_ratio: float
    s1: dict[str, float]
    band: dict[str, np.ndarray] | None
    band_max: dict[str, float]

    def peak(self, side: str, name: str) -> float:
        """The compared peak: first-impact peak for P1-P3, the later maximum for P4 (the
        experiment has no first-impact peak at sensor 4)."""
        if name == "P4":
            pk = (self.sph_late if side == "sph" else self.exp_late).get(name)
            return pk.value if pk is not None else float("nan")
        m = (self.sph if side == "sph" else self.exp).get(name)
        return m.peak if m is not None else float("nan")

    def diff(self, name: str) -> float:
        """(SPH - experiment) / experiment of the compared peak."""
        return rel(self.peak("sph", name), self.peak("exp", name))

    @property
    def p1_vs_median(self) -> float:
        return rel(self.sph["P1"].peak, self.s1["median"]) if "P1" in self.sph else float("nan")


def compare(sig: Signals, exp: Experiment, tau_s: float, label: str = "", band: dict | None = None,
            s1_stats: dict = LOBOVSKY_SENSOR1_PEAK) -> Comparison:
    """SPH and experiment filtered with the same smoothing period ``tau_s`` (seconds)."""
    tT, tE = sig.tau_T_of_s(tau_s), exp.tau_T_of_s(tau_s)
    sph, ex = sig.metrics(tT), exp.metrics(tE)
    e1 = ex.get("P1")
    ratio = e1.peak / e1.peak_raw if e1 is not None and e1.peak_raw > 0 else float("nan")
    fb = filter_band(band, tE) if band is not None else None
    return Comparison(label=label or f"{1e3 * tau_s:g} ms", tau_s=float(tau_s), tau_T=tT, sph=sph, exp=ex,
                      sph_late={n: sig.late_peak(n, tT) for n in SENSORS},
                      exp_late={n: exp.late_peak(n, tE) for n in SENSORS},
                      s1_ratio=ratio, s1=scale_s1_stats(ratio, s1_stats), band=fb,
                      band_max=band_maxima(fb) if fb is not None else {})


def compare_at_taus(sig: Signals, exp: Experiment, tau: TauChoice, band: dict | None = None) -> list[Comparison]:
    """The comparisons at TAU_COMPARE_MS, at the report's tau and (if it differs) at what the
    rule gives on this run; the last but one (or last) is the report's. Sorted by tau."""
    sc = sig.scaling
    items = [(ms / 1e3, f"{ms:g} ms") for ms in TAU_COMPARE_MS]
    items.append((float(sc.t_from_T(tau.tau_T)), "report" + (" (--tau)" if tau.given else " (DEFAULT_TAU_T)")))
    if math.isfinite(tau.rule_T) and abs(tau.rule_T - tau.tau_T) > 1e-12:
        items.append((float(sc.t_from_T(tau.rule_T)), "the rule on this run"))
    items.sort(key=lambda x: x[0])
    return [compare(sig, exp, s, lab, band) for s, lab in items]


def report_comparison(comparisons: Sequence[Comparison]) -> Comparison:
    return next(c for c in comparisons if c.label.startswith("report"))


# ============================================================================ phase one, marks
def phase_one_force(sig: Signals, tau_T: float):
    """The phase-one force (the study's detector, ``phase_one``) of a run's downstream array,
    with the pressures filtered at ``tau_T``: a PhaseOne (value, T, kind ...)."""
    return phase_one(sig.T, sig.Phi(tau_T))


MARK_NAMES = {"hydro": "hydrostatic error", "front1.0": "surge front at T = 1.0",
              "front1.5": "surge front at T = 1.5", "front2.0": "surge front at T = 2.0",
              "p1peak": "P1 peak (filtered alike)", "p1onset": "P1 onset (filtered alike)",
              "P2": "P2 peak (filtered alike)", "P3": "P3 peak (filtered alike)",
              "convP2": "P2 convergence", "convP3": "P3 convergence", "convP4": "P4 convergence"}


def front_errors(X: Sequence[float], ref: dict) -> dict[float, float]:
    """(X - reference) / reference at FRONT_T."""
    return {T: rel(x, ref[T]) for T, x in zip(FRONT_T, X)}


def convergence_errors(coarser: dict[str, SensorMetrics], finer: dict[str, SensorMetrics]) -> dict[str, float]:
    """P2-P4 peaks of the second-finest against the finest run."""
    return {n: rel(coarser[n].peak, finer[n].peak) if n in coarser and n in finer else float("nan")
            for n in ("P2", "P3", "P4")}


def marks(hydro: Hydro | None, front_rel: dict[float, float], cmp: Comparison | None,
          conv_rel: dict[str, float]) -> dict[str, bool | None]:
    """The validation's 11 marks, True (pass), False (miss) or None (not measurable). Pressures are
    judged like with like: the SPH peaks and onset against the experiment filtered alike
    (``cmp``, the report's tau); P1 against the scaled sensor-1 band."""
    mk: dict[str, bool | None] = {}
    mk["hydro"] = None if hydro is None else bool(hydro.max_err <= HYDRO_TOL)
    for T in FRONT_MARK_T:
        mk[f"front{T}"] = _within(front_rel.get(T, float("nan")), FRONT_TOL)
    if cmp is None:                    # no experimental record: the pressure marks cannot be judged
        mk.update(p1peak=None, p1onset=None, P2=None, P3=None)
        for n, r in conv_rel.items():
            mk[f"conv{n}"] = _within(r, CONV_TOL)
        return mk
    p1 = cmp.sph.get("P1")
    lo, hi = cmp.s1.get("p2.5", float("nan")), cmp.s1.get("p97.5", float("nan"))
    mk["p1peak"] = (bool(lo <= p1.peak <= hi) if p1 is not None and all(map(math.isfinite, (p1.peak, lo, hi)))
                    else None)
    e1 = cmp.exp.get("P1")
    mk["p1onset"] = _within(p1.onset - e1.onset, P1_ONSET_TOL) if p1 is not None and e1 is not None else None
    for n in ("P2", "P3"):
        mk[n] = _within(cmp.diff(n), PEAK_TOL)
    for n, r in conv_rel.items():
        mk[f"conv{n}"] = _within(r, CONV_TOL)
    return mk


# ============================================================================ the sound-speed check
@dataclass
class C0Check:
    """Does the ringing of the c0 run move to half its period with twice c0 (an acoustic mode)?"""
    period_a: float        # dominant period at c0
    power_a: float         # its power (the reference, 1)
    rms_a: float
    period_b_half: float   # strongest peak of the 2 c0 run near period_a / 2
    power_b_half: float    # its power / power_a
    power_b_same: float    # strongest power of the 2 c0 run near period_a, / power_a
    period_b_dom: float    # dominant period of the 2 c0 run
    rms_b: float
    power_a_at_b_dom: float = float("nan")  # the c0 run's power near period_b_dom, / power_a
    power_b_dom: float = float("nan")       # the 2 c0 run's power at its dominant period, / power_a

    @property
    def acoustic(self) -> bool:
        """The 2 c0 run rings near half the period more strongly than at the old period."""
        return math.isfinite(self.period_b_half) and self.power_b_half > self.power_b_same


def c0_check(a: SensorSeries, b: SensorSeries) -> C0Check:
    pa, wa, rms_a = a.ringing_spectrum()
    pb, wb, rms_b = b.ringing_spectrum()
    Ta, _ = a.ringing()
    Tb, _ = b.ringing()
    if not (pa.size and pb.size and math.isfinite(Ta)):
        nan = float("nan")
        return C0Check(Ta, nan, rms_a, nan, nan, nan, Tb, rms_b)
    ref = spectral_peak_near(pa, wa, Ta, 0.99, 1.01)[1] or float(np.max(wa))
    ph, wh = spectral_peak_near(pb, wb, Ta / 2)
    _, ws = spectral_peak_near(pb, wb, Ta, 0.85, 1.15)
    _, wab = spectral_peak_near(pa, wa, Tb, 0.85, 1.15)
    _, wbb = spectral_peak_near(pb, wb, Tb, 0.99, 1.01)
    return C0Check(Ta, ref, rms_a, ph, wh / ref, ws / ref, Tb, rms_b, wab / ref, wbb / ref)


# ============================================================================ the ensemble
def _scene_numerics(config_toml: str) -> dict:
    try:
        return dict(tomllib.loads(config_toml or "").get("numerics", {}))
    except tomllib.TOMLDecodeError:
        return {}


def ensemble_member(path, tau_T: float = DEFAULT_TAU_T, name: str = "") -> EnsembleMember:
    """Analyse one realisation's run file at the smoothing period ``tau_T``."""
    path = Path(path)
    sig = Signals.load(path, key=name or path.parent.name)
    a = sig.attrs
    num = _scene_numerics(str(a.get("config_toml", "")))
    m = sig.metrics(tau_T)
    try:
        p1 = phase_one_force(sig, tau_T)
        phi1, phi1_T = float(p1.value), float(p1.T)
    except ValueError:
        phi1 = phi1_T = float("nan")
    nan = float("nan")
    v = {"name": name or path.parent.name, "seed": num.get("seed", a.get("seed", "")),
         "jitter": num.get("jitter", a.get("jitter", "")),
         "precision": str(a.get("precision", num.get("precision", ""))),
         "threads": a.get("threads", ""), "status": str(a.get("status", "")),
         "code_version": str(a.get("code_version", "")), "solver_digest": str(a.get("solver_digest", "") or ""),
         "dx_m": sig.dx, "tau_T": float(tau_T), "phi1": phi1, "phi1_T": phi1_T, "arrival_T": sig.T_arrival, "path": str(path),
         "P4_late": sig.late_peak("P4", tau_T).value}
    for n in SENSORS:
        v[n] = m[n].peak if n in m else nan
        v[f"{n}_raw"] = m[n].peak_raw if n in m else nan
    return EnsembleMember(v)


def find_run_files(directory) -> list[Path]:
    """Every ``run.h5`` under ``directory`` (a sweep's ``DIR/<case>/run.h5``), sorted."""
    d = Path(directory)
    if not d.is_dir():
        raise FileNotFoundError(f"ensemble directory not found: {d}")
    return sorted(d.rglob("run.h5"))


ENSEMBLE_STATUS = ("finished",)


def load_ensemble(directory, tau_T: float = DEFAULT_TAU_T,
                  statuses: Iterable[str] = ENSEMBLE_STATUS) -> tuple[list[EnsembleMember], list[Path]]:
    """(members, left out): the realisations under ``directory`` whose status is one of
    ``statuses`` (default: finished), analysed at ``tau_T``; the other run files are left out
    and returned so that the report can name them."""
    statuses = tuple(statuses)
    members, skipped = [], []
    for path in find_run_files(directory):
        with RunFile(path) as run:
            status = str(run.attrs.get("status", ""))
        if status not in statuses:
            skipped.append(path)
            continue
        members.append(ensemble_member(path, tau_T, name=str(path.parent.relative_to(directory)) or path.parent.name))
    return members, skipped


def _csv_value(v) -> str:
    if isinstance(v, float):
        return "" if not math.isfinite(v) else f"{v:.6g}"
    return str(v)


def write_ensemble_csv(members: Sequence[EnsembleMember], path, relative_to: Path | None = None) -> Path:
    """``ensemble.csv``: '#' lines saying what the columns are, a header of
    :data:`ENSEMBLE_COLUMNS`, one row per realisation (empty field: not measured). With
    ``relative_to`` (the repository) the ``path`` column is relative to it where the run file
    lies inside it or beside it (:func:`~taichi_sph.analysis.ensemble.relative_path`), so that
    a committed CSV names no machine's folders."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tau = sorted({float(m["tau_T"]) for m in members})
    lines = ["# taichi_sph: the ensemble of realisations of lobovsky_03 (python tools/validate.py --ensemble DIR)",
             f"# P1-P4: filtered (eq. 15, tau_T = {', '.join(f'{t:g}' for t in tau) or '-'}) peaks of the point "
             f"sensors in the first-impact window (arrival {IMPACT_WINDOW[0]:+g} to {IMPACT_WINDOW[1]:+g} in T); "
             f"P4_late: P4's largest filtered value up to T = {LATE_T_MAX:g}; *_raw: the raw peaks",
             "# phi1: the phase-one force maximum (the study's detector) of the downstream sensor array, "
             "Phi = 2F/(rho g y0^2); arrival_T: the first raw P1 > 0.05; T = t sqrt(g/y0), P = p/(rho g y0)",
             "# path: the run file" + (", relative to the repository where it lies inside it or beside it (../runs/...)"
                                       if relative_to is not None else "")]
    with open(path, "w", newline="", encoding="utf-8") as f:
        f.write("\n".join(lines) + "\n")
        w = csv.writer(f, lineterminator="\n")
        w.writerow(ENSEMBLE_COLUMNS)
        for m in members:
            v = dict(m.values)
            if relative_to is not None and v.get("path"):
                v["path"] = relative_path(v["path"], relative_to)
            w.writerow([_csv_value(v.get(c, "")) for c in ENSEMBLE_COLUMNS])
    return path


@dataclass(frozen=True)
class RunInput:
    """One analysed run: its key (directory name), label (for tables and legends) and run file."""
    key: str
    label: str
    path: Path
