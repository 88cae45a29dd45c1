"""What the verification measures of its runs: the energy budget's drift, the standing wave's
period and decay against theory, the film's fall against free fall, the particles clinging to
the walls, the jet's force and stagnation pressure against the momentum balance, the observed
orders of convergence. numpy only (the runs are read through :mod:`taichi_sph.analysis`)."""
from __future__ import annotations

import math

import numpy as np

from ...analysis.clinging import clinging_counts
from ...analysis.energy import load_energy
from ...analysis.force import group_force
from ...analysis.waves import standing_wave
from ...io.runfile import RunFile

CLING_WINDOWS = ((2.0, 4.0), (6.0, 8.0))
#: The issue's aims
AIM_DRIFT = 0.01             # of the initial potential energy, over a whole lobovsky_03 run
AIM_PERIOD = 0.02            # the standing wave's period against linear theory
AIM_JET = 0.05               # the jet's force against the momentum balance, from AIM_JET_LAYERS thick
AIM_JET_LAYERS = 4
#: The jet's steady window: the middle of the time the layer feeds the wall (fractions of width / U
#: after the impact), clear of the impact's transient and of the layer's thinning rear
JET_WINDOW = (0.2, 0.6)
#: Where the jet's incoming momentum flux is measured: a slab JET_SLAB_LENGTH long that starts
#: JET_SLAB_LAYERS layer thicknesses (at least JET_SLAB_GAP) upstream of the wall, clear of the
#: stagnation region, over the particles below twice the layer's thickness (not the splash)
JET_SLAB_LAYERS = 3.0
JET_SLAB_GAP = 0.05           # m
JET_SLAB_LENGTH = 0.10        # m


def energy_metrics(path) -> dict:
    """One run's energy budget (``EnergyBudget.summary``), its particles and spacing, and the
    clinging counts over CLING_WINDOWS where it has frames there."""
    e = load_energy(path)
    with RunFile(path) as rf:
        a = rf.attrs
        counts = clinging_counts(rf, CLING_WINDOWS) if rf.n_frames else {}
    out = {"dx": float(a["dx"]), "n_fluid": int(a["n_fluid"]), "status": str(a.get("status", "")),
           "wall_s": float(a.get("wall_time_s", math.nan)), "budget": e, **(e.summary() if e else {})}
    out["clinging"] = {w: c for w, c in counts.items() if c["frames"]}
    return out


def wave_metrics(path) -> dict:
    """The standing wave of one run: theory, and per gauge the fitted period and decay."""
    w = standing_wave(path)
    with RunFile(path) as rf:
        a = rf.attrs
    gauges = {n: {"period": f.period, "period_error": w.period_error(n), "decay": f.decay,
                  "decay_ratio": w.decay_ratio(n), "amplitude": f.amplitude, "rms": f.rms}
              for n, f in w.fits.items()}
    return {"dx": w.dx, "n_fluid": int(a["n_fluid"]), "depth": w.depth, "period_theory": w.period_theory,
            "nu": w.nu, "decay_theory": w.decay_theory, "gauges": gauges, "wave": w,
            "period_error": float(np.mean([g["period_error"] for g in gauges.values()])),
            "decay_ratio": float(np.mean([g["decay_ratio"] for g in gauges.values()])),
            "wall_s": float(a.get("wall_time_s", math.nan)), "path": path}


def observed_order(h, err) -> list[float]:
    """log(e_i / e_{i+1}) / log(h_i / h_{i+1}) between successive resolutions (NaN where an error
    changes sign or vanishes)."""
    out = []
    for (h0, e0), (h1, e1) in zip(zip(h, err), zip(h[1:], err[1:])):
        ok = e0 * e1 > 0 and h0 != h1
        out.append(math.log(e0 / e1) / math.log(h0 / h1) if ok else math.nan)
    return out


def film_metrics(film) -> list[dict]:
    """Per film or droplet: its particles' fall over the free fall at the end (least, median,
    largest), the least over the run, and how far any moved across."""
    r = film.ratio
    out = []
    for g in film.groups:
        s = slice(g.first, g.first + g.count)
        end = r[-1, s]
        out.append({"name": g.name, "particles": g.count, "min": float(end.min()), "median": float(np.median(end)),
                    "max": float(end.max()), "min_over_run": float(np.nanmin(r[1:, s])),
                    "across_dx": float(np.max(np.abs(film.x[-1, s] - film.x[0, s])) / film.dx)})
    return out


def jet_metrics(path) -> dict:
    """The jet on a wall (``configs/jet_on_wall.toml``) over its steady window: the wall force of
    eq. (16) and the corner sensor's pressure, time-averaged, against the steady momentum balance
    F = rho U^2 b + rho g b^2 / 2 and Bernoulli's p = rho U^2 / 2 + rho g b at the corner (b the
    layer's thickness, U its speed), and the force against the momentum flux that actually arrives:
    sum m u^2 over the particles of a slab upstream (JET_SLAB_*), per its length, in the frames of
    the window (the layer slows on its way: the artificial viscosity with the bed's dummy particles)."""
    from ...scene.config import loads_scene
    with RunFile(path) as rf:
        scene = loads_scene(rf.config_toml)
        s = rf.sensors()
        a = rf.attrs
        c, f, n = scene.column, scene.fluid, scene.numerics
        u, b = c.velocity_x, c.height
        t_hit = (scene.tank.length - c.width) / u
        feed = c.width / u
        t0, t1 = t_hit + JET_WINDOW[0] * feed, t_hit + JET_WINDOW[1] * feed
        x1 = scene.tank.length - max(JET_SLAB_LAYERS * b, JET_SLAB_GAP)
        x0 = x1 - JET_SLAB_LENGTH
        flux, speed = [], []
        for k in np.flatnonzero((rf.frame_times >= t0) & (rf.frame_times <= t1)) if rf.n_frames else []:
            fr = rf.frame(int(k))
            sel = (fr["position"][:, 0] > x0) & (fr["position"][:, 0] < x1) & (fr["position"][:, 1] < 2 * b)
            ux = fr["velocity"][sel, 0].astype(float)
            flux.append(f.rho0 * n.dx ** 2 * float((ux * ux).sum()) / (x1 - x0))
            speed.append(float(ux.mean()) if ux.size else math.nan)
    m = (s.time >= t0) & (s.time <= t1)
    force = group_force(s.pressure, s.area, s.group, "wall")
    corner = s.pressure[:, s.index("corner")].astype(float)
    hydro = 0.5 * f.rho0 * f.gravity * b * b
    f_theory = f.rho0 * u * u * b + hydro
    p_theory = 0.5 * f.rho0 * u * u + f.rho0 * f.gravity * b
    f_mean = float(force[m].mean())
    arriving = float(np.mean(flux)) + hydro if flux else math.nan
    return {"path": path, "dx": n.dx, "layers": int(round(b / n.dx)), "b": b, "U": u,
            "support_min": n.wall_support_min, "status": str(a.get("status", "")),
            "window": (t0, t1), "slab": (x0, x1), "samples": int(m.sum()), "F_theory": f_theory, "p_theory": p_theory,
            "F_ratio": f_mean / f_theory, "F_sd_ratio": float(force[m].std() / f_theory),
            "F_arriving_ratio": f_mean / arriving, "speed_ratio": float(np.nanmean(speed)) / u if speed else math.nan,
            "p_ratio": float(corner[m].mean() / p_theory), "time": s.time, "force": force, "corner": corner,
            "wall_s": float(a.get("wall_time_s", math.nan))}


# ------------------------------------------------------------------------------ orders of convergence
#: the exponents tried by :func:`fit_order`
ORDER_P = np.linspace(0.1, 4.0, 391)


def fit_order(h, f, exact: float | None = None) -> dict:
    """The observed order of a quantity over resolutions: f(h) = f0 + C h^p fitted by least squares.

    With ``exact`` (the answer the quantity must reach, e.g. 0 for an error) f0 is that value and
    log |f - f0| = log |C| + p log h is fitted (all values on one side of it); without, f0 is fitted
    too (for each p of ORDER_P, f0 and C linear; the p of the least residual; with three values the
    fit is exact where such a p exists). ``converges``: p > 0 lies inside ORDER_P's range (a p at its
    ends says the values do not follow the law there). Returns p, f0, C, the rms residual, each
    value's distance from f0 (NaN throughout with fewer than three finite values, or with ``exact``
    where the values lie on both sides of it)."""
    h, f = np.asarray(h, float), np.asarray(f, float)
    ok = np.isfinite(h) & np.isfinite(f) & (h > 0)
    nan = {"p": math.nan, "f0": math.nan if exact is None else float(exact), "C": math.nan, "rms": math.nan,
           "err": [math.nan] * len(f), "converges": False}
    if ok.sum() < (2 if exact is not None else 3):
        return nan
    hs, fs = h[ok], f[ok]
    if exact is not None:
        d = fs - exact
        if not (np.all(d > 0) or np.all(d < 0)):
            return nan
        A = np.stack([np.ones_like(hs), np.log(hs)], axis=1)
        (logc, p), *_ = np.linalg.lstsq(A, np.log(np.abs(d)), rcond=None)
        C = float(np.sign(d[0]) * np.exp(logc))
        rms = float(np.sqrt(np.mean((exact + C * hs ** p - fs) ** 2)))
        return {"p": float(p), "f0": float(exact), "C": C, "rms": rms, "err": [float(x - exact) for x in f],
                "converges": bool(p > 0)}
    best = None
    for p in ORDER_P:
        A = np.stack([np.ones_like(hs), hs ** p], axis=1)
        coef, *_ = np.linalg.lstsq(A, fs, rcond=None)
        rms = float(np.sqrt(np.mean((A @ coef - fs) ** 2)))
        if best is None or rms < best[0]:
            best = (rms, float(p), float(coef[0]), float(coef[1]))
    rms, p, f0, C = best
    inside = ORDER_P[0] < p < ORDER_P[-1]
    return {"p": p, "f0": f0, "C": C, "rms": rms, "err": [float(x - f0) for x in f], "converges": bool(inside)}


def hydro_metrics(path) -> dict:
    """The hydrostatic tank: its sensors' time-mean error against rho g (H - y) below the top tenth
    (mean and largest of |error|, relative to the local pressure) and its wall force over rho g H^2 / 2."""
    from ...analysis.validation import hydrostatic_run
    hy = hydrostatic_run(path)
    with RunFile(path) as rf:
        a = rf.attrs
    return {"path": path, "dx": float(a["dx"]), "h": float(a.get("h", a["dx"])), "n_fluid": int(a["n_fluid"]),
            "mean_err": float(np.mean(np.abs(hy.err[hy.below]))), "max_err": hy.max_err, "Phi": hy.Phi,
            "wall_s": float(a.get("wall_time_s", math.nan))}


def dam_break_metrics(path, energy: dict | None = None) -> dict:
    """A lobovsky_03 run: the surge front X at the validation's FRONT_T, the phase-one wall force
    (filtered at the default tau), the energy drift at the end and the clinging particles (from
    ``energy``, its :func:`energy_metrics` where the caller has them)."""
    from ...analysis.filter import DEFAULT_TAU_T
    from ...analysis.validation import FRONT_T, Signals, front_at, phase_one_force
    sig = Signals.load(path)
    e = energy if energy is not None else energy_metrics(path)
    ph = phase_one_force(sig, DEFAULT_TAU_T)
    return {"path": path, "dx": sig.dx, "h": float(sig.attrs.get("h", sig.dx)), "n_fluid": sig.n_fluid,
            "front_T": tuple(FRONT_T), "X": [float(x) for x in front_at(*sig.front(), FRONT_T)],
            "T_end": float(sig.T[-1]), "phase_one": float(ph.value), "phase_one_kind": ph.kind,
            "drift_end": e.get("drift_end", math.nan), "message": str(sig.attrs.get("message", "")),
            "clinging": e["clinging"], "wall_s": sig.wall_time}


#: the impulse window (in T from each sensor's raw onset) of the sensitivities' table
SENSITIVITY_IMPULSE_T = 0.2


def sensitivity_metrics(runs, energy_of=energy_metrics) -> list[dict]:
    """(parameter, value, record) of :func:`plan.sensitivity_runs`, each measured as the validation
    measures a configuration (the peaks filtered alike with Lobovsky's record at 5 ms, the raw
    impulses over SENSITIVITY_IMPULSE_T, the front against Table 1) and as :func:`dam_break_metrics`."""
    from ...analysis.reference import load_lobovsky_waterlevels
    from ...analysis.validation import Experiment, rel
    from ..validation.metrics import configuration_run
    exp, levels = Experiment.load(), load_lobovsky_waterlevels()
    exp_imp = exp.impulses()
    out = []
    for label, value, rec in runs:
        c = configuration_run(rec.path, rec.request.name, exp, levels)
        out.append({"parameter": label, "value": value, "name": rec.request.name, "status": rec.status,
                    "P": {n: c.diff(n) for n in ("P1", "P2", "P3", "P4")}, "front_rel": c.front_rel,
                    "I": {n: rel(c.impulses[n][SENSITIVITY_IMPULSE_T], exp_imp[n][SENSITIVITY_IMPULSE_T])
                          for n in ("P1", "P2", "P3") if n in c.impulses and n in exp_imp},
                    **dam_break_metrics(rec.path, energy_of(rec.path))})
    return out
