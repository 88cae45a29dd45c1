"""The validation report: figures (matplotlib, Agg) and Markdown of what
:mod:`taichi_sph.analysis.validation` measured. No computation of metrics here, no Taichi.

:func:`write_report` takes the :class:`~taichi_sph.analysis.validation.ValidationData`, the run
records (``taichi_sph.runs.RunRecord``: code version, reused or computed) and writes
``REPORT.md`` with its PNG figures into a folder, replacing the PNGs there.
"""
from __future__ import annotations

import logging
import math
import time
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from ... import analysis
from ...analysis import validation as V
from ...analysis.validation import SENSORS
from .metrics import ValidationData
from ...analysis.ensemble import ENSEMBLE_RANGE
from ...analysis.gauges import (EXPERIMENT_GAUGES as GAUGE_NAMES, FIRST_PASS_T, RETURN_AFTER_T, RETURN_LEVEL,
                                experiment_series as gauge_series)
from ...report.figures import BAND_COLOR, COLORS, EXP_COLOR, LABELS, figure, legend_outside, save, style
from ...report.markdown import Markdown, dt_fmt, fmt, mark, over_under, pct
from ...report.runs import section_runs

logger = logging.getLogger(__name__)

#: What the ensemble section compares, per sensor (sensor-1: the 100-run peak statistics).
ENSEMBLE_SENSORS = ("P1", "P2", "P3", "P4")
#: The impulse window (T) of the summary table
IMPULSE_SUMMARY_W = 0.2


# ============================================================================ figures
def fig_hydrostatic(hc: V.Hydro, hu: V.Hydro, path: Path) -> Path:
    fig, (a, b) = figure(9, 4.2, 1, 2)
    Y = hc.y / hc.H
    a.plot(1 - np.linspace(0, 1, 50), np.linspace(0, 1, 50), "k-", lw=1, label="rho g (H - y)")
    a.plot(hc.P(hc.p), Y, "o", ms=3.5, mfc="none", color="tab:blue", label="sensors, corrected")
    a.plot(hu.P(hu.p), hu.y / hu.H, "x", ms=3.5, color="tab:red", label="sensors, eq. (14) uncorrected")
    a.set_xlabel("P = p / (rho g H)")
    a.set_ylabel("Y = y / H")
    a.set_title("hydrostatic pressure on the side wall")
    a.legend(loc="upper right")
    b.axvspan(-100 * V.HYDRO_TOL, 100 * V.HYDRO_TOL, color="tab:green", alpha=0.12,
              label=f"+-{100 * V.HYDRO_TOL:g} % mark")
    b.axhspan(1 - V.HYDRO_TOP_FRACTION, 1.0, color="0.5", alpha=0.15, label="top tenth (no mark)")
    b.plot(100 * hc.err, Y, "o-", ms=3, mfc="none", color="tab:blue", label="corrected")
    b.plot(100 * hu.err, hu.y / hu.H, "x-", ms=3, color="tab:red", label="uncorrected")
    b.axvline(0, color="k", lw=0.8)
    lim = max(8.0, 100 * float(np.nanmax(np.abs(hu.err[hu.below]))) * 1.2)
    b.set_xlim(-lim, lim)
    b.set_ylim(0, 1)
    b.set_xlabel("error (p - rho g (H - y)) / (rho g (H - y)), %")
    b.set_title("error per sensor")
    b.legend(loc="center left")
    return save(fig, path)


def fig_signals(runs: Sequence[V.Signals], labels: Sequence[str], tau_T: float, path: Path, title: str,
                T_range=(1.5, 8.0), exp: V.Experiment | None = None, cmp: V.Comparison | None = None,
                shift: Sequence[float] | None = None, raw_first: bool = False) -> Path:
    """P1-P4 against T, one panel per sensor, one line per run. With ``exp`` and ``cmp`` (the
    comparison at the same tau) the experiment is drawn filtered alike: event 5, the filtered
    sensor-2 band and the sensor-1 peak band on the filtered scale."""
    fig, axes = figure(10, 6.4, 2, 2, sharex=True)
    for ax, name in zip(axes.ravel(), SENSORS):
        hi = 0.5
        for k, (sig, lab) in enumerate(zip(runs, labels)):
            if name not in sig.P_raw:
                continue
            dT = 0.0 if shift is None else shift[k]
            if raw_first and k == len(runs) - 1:
                ax.plot(sig.T + dT, sig.P_raw[name], color="0.78", lw=0.5, label=f"{lab}, raw", zorder=0)
            P = sig.P(name, tau_T)
            ax.plot(sig.T + dT, P, color=COLORS.get(k), label=lab)
            hi = max(hi, float(np.nanmax(P)))
        if exp is not None and cmp is not None and name in exp.P_raw:
            tE = exp.tau_T_of_s(cmp.tau_s)
            Pe = exp.P(name, tE)
            ax.plot(exp.T, Pe, color=EXP_COLOR, lw=1.0, label="exp. event 5, filtered alike")
            hi = max(hi, float(np.nanmax(Pe)))
            if name == "P2" and cmp.band is not None:
                b = cmp.band
                ax.fill_between(b["T"], b["p2.5"], b["p97.5"], color=BAND_COLOR, alpha=0.25,
                                label="exp. 2.5-97.5 % band, filtered (approx.)")
                ax.plot(b["T"], b["median"], "--", color=BAND_COLOR, lw=1, label="exp. median, filtered")
            if name == "P1" and cmp.s1:
                s = cmp.s1
                tp = cmp.exp["P1"].peak_T
                ax.errorbar([tp - 0.04], [s["median"]], yerr=[[s["median"] - s["p2.5"]], [s["p97.5"] - s["median"]]],
                            fmt="o", color=BAND_COLOR, ms=5, capsize=4,
                            label=f"exp. 100-run peak x {cmp.s1_ratio:.2f} (filtered scale)")
                hi = max(hi, s["p97.5"])
        ax.set_title(name)
        ax.set_xlim(*T_range)
        ax.set_ylabel(LABELS["P"])
        ax.set_ylim(-0.3, 1.15 * hi)
    legend_outside(fig, axes.ravel(), ncol=3, fontsize=7)      # below the panels, off the signals
    for ax in axes[1]:
        ax.set_xlabel(LABELS["T"])
    fig.suptitle(title, fontsize=10)
    return save(fig, path)


def fig_front(fronts, labels: Sequence[str], X_wall: float, path: Path) -> Path:
    fig, ax = figure(6.5, 4.5)
    Tl = np.linspace(0, 2.6, 50)
    ax.plot(Tl, analysis.ritter_front_X(Tl), "k--", lw=1, label="Ritter X = 2T")
    for k, ((T, X), lab) in enumerate(zip(fronts, labels)):
        ax.plot(T, X, "-", color=COLORS.get(k), label=f"SPH {lab}")
    ax.plot(list(analysis.LOBOVSKY_TABLE1), list(analysis.LOBOVSKY_TABLE1.values()), "ks", ms=6,
            label="Lobovsky et al. (Table 1)")
    ax.plot(list(analysis.PAPER_TABLE1_SIM), list(analysis.PAPER_TABLE1_SIM.values()), "g^", ms=6, mfc="none",
            label="paper's SPH (Table 1)")
    ax.axhline(X_wall, color="0.5", lw=0.8, ls=":", label=f"downstream wall X = {X_wall:.2f}")
    ax.set_xlim(0, 2.6)
    ax.set_ylim(0, 1.15 * X_wall)
    ax.set_xlabel("T = t sqrt(g / y0)")
    ax.set_ylabel("X = (x_front - x0) / y0")
    ax.set_title("surge front (lobovsky_03, H = 300 mm)")
    ax.legend(loc="upper left")
    return save(fig, path)


def fig_gauges(d: ValidationData, path: Path) -> Path:
    """h/H at H1-H4 against T: every convergence run that has gauges (lines, unfiltered) and
    Lobovsky's series (markers); times not shifted."""
    fig, axes = figure(12, 3.4, 1, 4)
    T_max = max([float(g.T[-1]) for g in d.gauges if g is not None] or [1.0])
    lv = d.gauge_levels
    for ax, name in zip(axes, GAUGE_NAMES):
        for k, (g, sig) in enumerate(zip(d.gauges, d.conv)):
            if g is not None and name in g.names:
                ax.plot(g.T, g.H[:, g.index(name)], "-", lw=1, color=COLORS.get(k), label=f"SPH {sig.label}")
        if lv is not None:
            for c, v in gauge_series(lv, name).items():
                ax.plot(lv["T"], v, "o" if c[-1] != "b" else "s", ms=3.5, mfc="none", color=EXP_COLOR,
                        label=f"exp. {c}")
        x = analysis.LOBOVSKY_GAUGE_X.get(name)
        ax.set_title(f"{name}" + (f", x = {x:g} m" if x is not None else ""), fontsize=8)
        ax.set_xlim(0, min(T_max, float(lv["T"][-1]) if lv is not None else T_max))
        ax.set_ylim(bottom=0)
        ax.set_xlabel("T")
        ax.legend(fontsize=6)
    axes[0].set_ylabel("h / H")
    fig.suptitle("water level at the gauges: SPH unfiltered, the experiment as recorded (times not shifted)",
                 fontsize=9)
    return save(fig, path)


def fig_tau(d: ValidationData, path: Path) -> Path:
    """Left: the P1 peak against tau, SPH runs and the experiment filtered alike, with the
    100-run band on the filtered scale. Right: P1 at the impact, SPH and experiment."""
    fig, (a, b) = figure(10, 4.2, 1, 2)
    tau_T = d.tau.tau_T
    taus = sorted(next(iter(d.scan.values())))
    xs = [max(t, 1e-3) for t in taus]
    for k, (lab, by_tau) in enumerate(d.scan.items()):
        a.plot(xs, [by_tau[t]["P1"].peak for t in taus], "o-", ms=3.5, color=COLORS.get(k), label=f"SPH {lab}")
    if d.scan_exp:
        pe = [d.scan_exp[t]["P1"].peak for t in taus]
        ratio = [p / d.scan_exp[taus[0]]["P1"].peak_raw for p in pe]
        s1 = analysis.LOBOVSKY_SENSOR1_PEAK
        a.fill_between(xs, [r * s1["p2.5"] for r in ratio], [r * s1["p97.5"] for r in ratio], color=BAND_COLOR,
                       alpha=0.15, label="exp. 100-run band x event-5 ratio")
        a.plot(xs, [r * s1["median"] for r in ratio], "--", color=BAND_COLOR, lw=1, label="exp. median x ratio")
        a.plot(xs, pe, "s-", ms=3.5, color=EXP_COLOR, label="exp. event 5, filtered alike")
    a.axvline(tau_T, color="k", ls=":", lw=1, label=f"report's tau_T = {tau_T:g}")
    a.set_xscale("log")
    a.set_yscale("log")
    from matplotlib.ticker import ScalarFormatter
    for axis in (a.xaxis, a.yaxis):
        axis.set_major_formatter(ScalarFormatter())
    a.yaxis.set_minor_formatter(ScalarFormatter())
    a.set_xlabel("tau_T (tau sqrt(g / y0)); the leftmost point is the raw signal")
    a.set_ylabel("P1 peak")
    a.set_title("P1 peak against the smoothing period")
    a.legend(fontsize=7)
    sig = d.fine
    ta = sig.T_arrival if math.isfinite(sig.T_arrival) else 2.4
    m = (sig.T >= ta - 0.05) & (sig.T <= ta + 0.45)
    b.plot(sig.T[m], sig.P_raw["P1"][m], color="0.75", lw=0.6, label="SPH raw")
    b.plot(sig.T[m], sig.P("P1", tau_T)[m], color="tab:blue", lw=1.3, label=f"SPH, tau_T = {tau_T:g}")
    if d.exp is not None:
        e = d.exp
        sh = ta - e.T_arrival
        me = (e.T >= e.T_arrival - 0.05) & (e.T <= e.T_arrival + 0.45)
        b.plot(e.T[me] + sh, e.P_raw["P1"][me], color="0.45", lw=0.6, label="exp. raw (aligned on the arrival)")
        b.plot(e.T[me] + sh, e.P("P1", e.tau_T_of_s(sig.scaling.t_from_T(tau_T)))[me], color=EXP_COLOR, lw=1.3,
               label="exp., filtered alike")
    hi = 1.1 * max(float(np.max(sig.P("P1", tau_T)[m])) if m.any() else 1.0, 4.0)
    b.set_ylim(-0.3, hi)
    b.set_xlabel("T")
    b.set_ylabel("P1")
    b.set_title(f"P1 at the impact, {sig.label} (raw clipped)")
    b.legend(fontsize=7)
    return save(fig, path)


def fig_like(d: ValidationData, path: Path) -> Path:
    """Peaks of P1-P4 against tau (ms), SPH and experiment filtered alike (P4: the later
    maximum); the sensor-1 band on the filtered scale and the filtered sensor-2 band maxima."""
    fig, axes = figure(12, 3.4, 1, 4)
    cs = d.comparisons
    ms = [1e3 * c.tau_s for c in cs]
    for ax, n in zip(axes, SENSORS):
        ax.plot(ms, [c.peak("sph", n) for c in cs], "o-", color="tab:blue", label=f"SPH {d.fine.label}")
        ax.plot(ms, [c.peak("exp", n) for c in cs], "s-", color=EXP_COLOR, label="exp. event 5")
        if n == "P1":
            ax.fill_between(ms, [c.s1["p2.5"] for c in cs], [c.s1["p97.5"] for c in cs], color=BAND_COLOR,
                            alpha=0.15, label="100-run band x ratio")
        if n == "P2" and cs and cs[0].band_max:
            ax.fill_between(ms, [c.band_max["p2.5"] for c in cs], [c.band_max["p97.5"] for c in cs],
                            color=BAND_COLOR, alpha=0.25, label="band maxima, filtered")
        ax.axvline(1e3 * d.cmp.tau_s, color="k", ls=":", lw=1)
        ax.set_title(n + (" (later maximum, T <= %g)" % V.LATE_T_MAX if n == "P4" else " first-impact peak"),
                     fontsize=8)
        ax.set_xlabel("tau, ms")
        ax.set_ylim(bottom=0)
        ax.legend(fontsize=6)
    axes[0].set_ylabel("P")
    fig.suptitle("like with like: both sides filtered with eq. (15) at the same tau (dotted: the report's)",
                 fontsize=9)
    return save(fig, path)


def fig_c0(a_sig: V.Signals, b_sig: V.Signals, tau_T: float, path: Path) -> Path:
    """The same resolution with c0 and 2 c0: P1 raw at the impact, P1 filtered, and the
    spectrum of the ringing of P1-P3 after the impact."""
    fig, axes = figure(12, 3.8, 1, 3)
    ref = None
    for sig, c in ((a_sig, "tab:blue"), (b_sig, "tab:red")):
        lab = f"c0 = {float(sig.attrs.get('c0', np.nan)):.1f} m/s"
        T = sig.T
        ta = sig.T_arrival if math.isfinite(sig.T_arrival) else 2.4
        m = (T >= ta - 0.05) & (T <= ta + 0.3)
        axes[0].plot(T[m], sig.P_raw["P1"][m], color=c, lw=0.7, label=lab)
        axes[1].plot(T, sig.P("P1", tau_T), color=c, label=lab)
        per, power, _ = sig.ringing_spectrum()
        if per.size:
            sel = (per >= V.RINGING_PERIODS[0]) & (per <= V.RINGING_PERIODS[1])
            ref = power[sel].max() if ref is None else ref
            axes[2].plot(per[sel], power[sel] / ref, color=c, label=lab)
            axes[2].axvline(sig.ringing()[0], color=c, ls=":", lw=1)
    axes[0].set_title("P1 raw at the impact")
    axes[1].set_title(f"P1 filtered, tau_T = {tau_T:g}")
    axes[1].set_xlim(2.0, 5.0)
    axes[2].set_title("spectrum of P1-P3 after the impact (fast part)")
    axes[2].set_xscale("log")
    axes[2].set_xlabel("period in T")
    axes[2].set_ylabel("power / max of the c0 run")
    for ax in axes[:2]:
        ax.set_xlabel("T")
    for ax in axes:
        ax.legend(fontsize=7)
    fig.suptitle(f"{a_sig.label}: the numerical sound speed c0 and twice it", fontsize=10)
    return save(fig, path)


def fig_force(sigs: Sequence[V.Signals], labels: Sequence[str], phase1: Sequence, tau_T: float, path: Path) -> Path:
    fig, ax = figure(7, 4)
    for k, (sig, lab, p1) in enumerate(zip(sigs, labels, phase1)):
        X = sig.X_wall
        ax.plot(sig.T, sig.Phi(tau_T), color=COLORS.get(k), label=f"{lab} (X = {X:.2f})")
        ax.axhline(float(analysis.paper_force_fit(X)), color=COLORS.get(k), ls="--", lw=0.9,
                   label=f"paper eq. (19), X = {X:.2f}")
        if math.isfinite(getattr(p1, "value", float("nan"))):
            ax.plot([p1.T], [p1.value], "o", mfc="none", ms=7, color=COLORS.get(k),
                    label=f"phase one ({p1.kind}): {p1.value:.3f}")
    ax.set_xlabel("T")
    ax.set_ylabel("Phi = 2 F / (rho g y0^2)")
    ax.set_xlim(0, 8)
    ax.set_title(f"wall force, eq. (16), tau_T = {tau_T:g}")
    ax.legend(fontsize=7)
    return save(fig, path)


def fig_ensemble(d: ValidationData, path: Path) -> Path:
    """Each realisation's filtered peaks (dots), mean +- sd, beside the experiment filtered alike."""
    fig, axes = figure(12, 3.6, 1, len(ENSEMBLE_SENSORS) + 1)
    cmp = d.cmp
    for ax, n in zip(axes, (*ENSEMBLE_SENSORS, "phi1")):
        vals = np.array([float(m[n]) for m in d.ensemble], dtype=float)
        prec = [str(m["precision"]) for m in d.ensemble]
        for k, p in enumerate(sorted(set(prec))):
            sel = np.array([q == p for q in prec])
            ax.plot(np.full(sel.sum(), 0.0) + 0.08 * (k - 0.5), vals[sel], "o", ms=4, mfc="none",
                    color=COLORS.get(k), label=f"SPH {p}")
        st = d.ensemble_stats.get(n)
        if st is not None and st.n:
            ax.errorbar([0.3], [st.mean], yerr=[[st.std if st.n > 1 else 0]], fmt="D", color="tab:blue",
                        capsize=4, label="mean +- sd")
        if cmp is not None and n in SENSORS:
            ax.plot([1.0], [cmp.peak("exp", n) if n != "P4" else cmp.exp["P4"].peak], "k*", ms=9,
                    label="exp. event 5, filtered alike")
            if n == "P1":
                s = cmp.s1
                ax.errorbar([1.3], [s["median"]], yerr=[[s["median"] - s["p2.5"]], [s["p97.5"] - s["median"]]],
                            fmt="o", color=BAND_COLOR, capsize=4, label="100-run median, band x ratio")
            if n == "P2" and cmp.band_max:
                b = cmp.band_max
                ax.errorbar([1.3], [b["median"]], yerr=[[b["median"] - b["p2.5"]], [b["p97.5"] - b["median"]]],
                            fmt="s", color=BAND_COLOR, capsize=4, label="band maxima, filtered")
        if n == "phi1" and d.ensemble:
            ax.axhline(float(analysis.paper_force_fit(d.fine.X_wall)), color="g", ls="--", lw=1,
                       label="paper eq. (19)")
        ax.set_xlim(-0.5, 1.8)
        ax.set_xticks([0, 1.15])
        ax.set_xticklabels(["SPH", "exp."])
        ax.set_title(n if n != "phi1" else "phase-one Phi", fontsize=9)
        ax.legend(fontsize=6)
    fig.suptitle(f"ensemble of {len(d.ensemble)} realisations, tau_T = {d.tau.tau_T:g}, like with like", fontsize=9)
    return save(fig, path)


# ============================================================================ the report's sections
def section_header(R: Markdown, d: ValidationData, *, quick: bool, command: str, commit: str) -> None:
    sc, sc6 = d.fine.scaling, d.l06.scaling
    t = d.tau
    mode = "QUICK (coarse, short runs: a smoke test of the tool, not a validation)" if quick else "full"
    R("# Validation report: taichi_sph against Lobovsky et al. (2014) and Jancik & Hyhlik (2021)", "",
      f"Generated by `{command or 'python tools/validate.py'}` on {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, "
      f"commit {commit}; mode: **{mode}**. Every figure is in the non-dimensional variables of "
      "the paper's eq. (17): T = t sqrt(g/y0), X = x/y0, P = p/(rho g y0), Phi = 2F/(rho g y0^2). "
      f"Filtered signals use the zero-phase Gaussian filter of eq. (15) with **tau_T = {t.tau_T:g}** "
      f"(tau = {1e3 * sc.t_from_T(t.tau_T):.2f} ms for y0 = 0.3 m, {1e3 * sc6.t_from_T(t.tau_T):.2f} ms for "
      f"y0 = 0.6 m)" + (", given with `--tau`" if t.given else
                        ": the project's one documented default `analysis.DEFAULT_TAU_T`, also used by "
                        "`export`, `render` and the study") + ". "
      "**Like with like: every experimental series is filtered with the same filter and the same tau in "
      "seconds before a peak, onset or curve is compared**; comparisons of raw signals are labelled raw.", "")
    R(f"**Does the rule still give the default?** The rule (tau leaves {analysis.TAU_RULE_ATTENUATION:g} of the "
      f"dominant acoustic ringing after the impact, [the filter](#the-time-filter-eq-15-the-rule-and-the-default)) "
      f"measures the period {fmt(t.period, 4)} on {d.fine.label} and gives tau_T = {fmt(t.rule_T)}; "
      + ({True: f"the default {analysis.DEFAULT_TAU_T:g} still follows from it (within "
                f"{100 * analysis.TAU_RULE_RTOL:g} %; the default leaves {fmt(t.gain, 2)} of this run's ringing).",
          False: f"**the default {analysis.DEFAULT_TAU_T:g} no longer follows from it** (more than "
                 f"{100 * analysis.TAU_RULE_RTOL:g} % off; it leaves {fmt(t.gain, 2)} of this run's ringing): "
                 "update `TAU_RULE_PERIOD_T` and `DEFAULT_TAU_T` in `taichi_sph/analysis/filter.py` or justify "
                 "the difference.",
          None: "no ringing could be measured in this record, so the rule could not be checked."}[t.holds]), "")
    if d.reference_error:
        R(f"**The reference data were not found ({d.reference_error}): the experimental columns are empty and "
          "the pressure marks are n/a.**", "")
    R("Experimental data: Lobovsky, L., Botia-Vera, E., Castellana, F., Mas-Soler, J., Souto-Iglesias, A. "
      "(2014), J. Fluids Struct. 48, 407-434, doi:10.1016/j.jfluidstructs.2014.03.009, as shipped in "
      "`taichi_sph/data/reference/` (its README names the sources): the whole 20 kHz record of one repetition (event 5) with its summary, the "
      "sensor-2 percentile band over 100 repetitions (see the header of each CSV for the repository and "
      "commit it was read from), and the numbers the paper quotes (Table 1; the sensor-1 peak over the "
      "repetitions: median 3.11, 2.5-97.5 % band 2.55-4.45, raw peaks).", "")


def overprediction_lines(d: ValidationData) -> list[str]:
    """Plain sentences: where SPH over-predicts the experiment filtered alike, and by how much."""
    cs = [c for c in d.comparisons if not c.label.startswith("the rule")]
    if not cs:
        return ["No experimental record: nothing can be said about over-prediction."]
    cmp = d.cmp
    out = []
    for n in SENSORS:
        diffs = [c.diff(n) for c in cs]
        fin = [x for x in diffs if math.isfinite(x)]
        if not fin:
            continue
        what = "first-impact peak" if n != "P4" else f"later maximum (up to T = {V.LATE_T_MAX:g})"
        out.append(f"- **{n}** {what}: SPH {over_under(cmp.diff(n))} at the report's tau "
                   f"({fmt(cmp.peak('sph', n), 2)} against {fmt(cmp.peak('exp', n), 2)}); over tau = "
                   f"{', '.join(f'{1e3 * c.tau_s:.3g}' for c in cs)} ms the difference is {pct(min(fin), 0)} to "
                   f"{pct(max(fin), 0)}.")
    out.append(f"- **P1 against the 100 repetitions** (median and band on the filtered scale, x "
               f"{fmt(cmp.s1_ratio, 3)}): SPH {fmt(cmp.sph['P1'].peak, 2)} against the median "
               f"{fmt(cmp.s1['median'], 2)} ({pct(cmp.p1_vs_median, 0)}), band {fmt(cmp.s1['p2.5'], 2)}-"
               f"{fmt(cmp.s1['p97.5'], 2)}.")
    if d.raw is not None:
        out.append(f"- Raw against raw (no filter on either side; labelled so because the SPH sensor's raw "
                   f"spike is the artificial sound speed's): P1 {fmt(d.raw.sph['P1'].peak_raw, 1)} against "
                   f"{fmt(d.raw.exp['P1'].peak_raw, 2)} ({pct(rel_raw(d, 'P1'), 0)}).")
    return out


def rel_raw(d: ValidationData, n: str) -> float:
    return V.rel(d.raw.sph[n].peak_raw, d.raw.exp[n].peak_raw) if d.raw is not None and n in d.raw.sph else float("nan")


def section_summary(R: Markdown, d: ValidationData) -> None:
    mk, cmp = d.marks, d.cmp
    fine, m = d.fine, d.m_conv[-1]
    hc, hu = d.hyd_c, d.hyd_u
    R("## Summary: every figure beside the experiment and the paper", "")
    R(f"Measured at the finest resolution ({fine.label} particles for H = 300 mm) unless stated, at the report's "
      f"tau (tau_T = {d.tau.tau_T:g}). \"% vs exp.\" and \"% vs paper\" are (ours - theirs) / theirs. "
      "\"Filtered alike\": the experiment is filtered with the same tau in seconds. Times are not shifted (T = 0 "
      "at the instantaneous release in SPH, at the gate's first motion in the experiment).", "")
    R("**Where SPH over-predicts** (the experiment filtered alike):", "", *overprediction_lines(d), "")
    rows = [["hydrostatic: max abs error below the top tenth, corrected sensors", pct(hc.max_err, 2, False),
             "0 (rho g (H - y))", "about 5 % near the bed", "-", "-", f"<= {100 * V.HYDRO_TOL:g} %", mark(mk["hydro"])],
            ["hydrostatic: bed sensor error, uncorrected eq. (14)",
             f"{pct(hu.err[0], 2)} ({pct(hu.err[0] - hc.err[0], 2)} against the corrected reading)",
             "0", "about 5 % (low)", "-", "-", "(shows the bias)", "-"],
            ["hydrostatic: wall force Phi (time mean), corrected", fmt(hc.Phi, 4), "1", "-",
             pct(V.rel(hc.Phi, 1.0), 2), "-", "-", "-"]]
    for T, x in zip(V.FRONT_T, d.X_fine):
        rows.append([f"surge front X at T = {T}", fmt(x), fmt(analysis.LOBOVSKY_TABLE1[T]),
                     fmt(analysis.PAPER_TABLE1_SIM[T]), pct(d.front_rel[T]), pct(d.front_rel_paper[T]),
                     f"within {100 * V.FRONT_TOL:g} %" if T in V.FRONT_MARK_T else "(no mark)",
                     mark(mk.get(f"front{T}")) if T in V.FRONT_MARK_T else "-"])
    if cmp is not None:
        e1, p1 = cmp.exp["P1"], cmp.sph["P1"]
        s = cmp.s1
        rows.append(["P1 peak, filtered alike", fmt(p1.peak),
                     f"event 5: {fmt(e1.peak)}; 100 runs on the filtered scale (x {fmt(cmp.s1_ratio, 3)}): median "
                     f"{fmt(s['median'], 2)}, band {fmt(s['p2.5'], 2)}-{fmt(s['p97.5'], 2)}; % vs that median",
                     "over-predicted (Fig. 5)", pct(cmp.p1_vs_median), "-",
                     f"in {fmt(s['p2.5'], 2)}-{fmt(s['p97.5'], 2)}", mark(mk["p1peak"])])
        rows.append(["P1 peak, raw against raw (labelled: no filter on either side)", fmt(p1.peak_raw, 2),
                     f"event 5: {fmt(e1.peak_raw)}; 100 runs: median {analysis.LOBOVSKY_SENSOR1_PEAK['median']}, band "
                     f"{analysis.LOBOVSKY_SENSOR1_PEAK['p2.5']}-{analysis.LOBOVSKY_SENSOR1_PEAK['p97.5']}; % vs that median",
                     "-", pct(V.rel(p1.peak_raw, analysis.LOBOVSKY_SENSOR1_PEAK["median"])), "-", "(no mark)", "-"])
        rows.append(["P1 onset T, filtered alike (raw; raw)", f"{fmt(p1.onset)} ({fmt(p1.onset_raw)})",
                     f"{fmt(e1.onset)} ({fmt(e1.onset_raw)})", "captured well (Fig. 5)",
                     f"{dt_fmt(p1.onset, e1.onset)} (in T)", "-", f"within {V.P1_ONSET_TOL:g}", mark(mk["p1onset"])])
        rows.append(["P1 peak T, filtered alike", fmt(p1.peak_T), fmt(e1.peak_T), "-",
                     f"{dt_fmt(p1.peak_T, e1.peak_T)} (in T)", "-", "-", "-"])
        for n in ("P2", "P3", "P4"):
            ms, me = cmp.sph[n], cmp.exp[n]
            extra = ""
            if n == "P2" and cmp.band_max:
                b = cmp.band_max
                extra = (f"; 100-run band maxima, filtered (approx.): {fmt(b['p2.5'], 2)}-{fmt(b['p97.5'], 2)}, "
                         f"median {fmt(b['median'], 2)}")
            marked = n in ("P2", "P3")
            rows.append([f"{n} first-impact peak, filtered alike", fmt(ms.peak), f"event 5: {fmt(me.peak)}{extra}",
                         "good agreement (Fig. 5)" if n == "P2" else "slightly low (Fig. 5)",
                         pct(cmp.diff(n)) if n != "P4" else pct(V.rel(ms.peak, me.peak)), "-",
                         f"within {100 * V.PEAK_TOL:g} %" if marked else "(no mark: no first-impact peak in the experiment)",
                         mark(mk.get(n)) if marked else "-"])
            rows.append([f"{n} onset T / peak T, filtered alike", f"{fmt(ms.onset)} / {fmt(ms.peak_T)}",
                         f"{fmt(me.onset)} / {fmt(me.peak_T)}", "-",
                         f"{dt_fmt(ms.onset, me.onset)} / {dt_fmt(ms.peak_T, me.peak_T)} (in T)", "-", "-", "-"])
        rows.append([f"P4 later maximum (T <= {V.LATE_T_MAX:g}), filtered alike", fmt(cmp.sph_late['P4'].value),
                     f"event 5: {fmt(cmp.exp_late['P4'].value)} at T = {fmt(cmp.exp_late['P4'].time, 2)}", "-",
                     pct(cmp.diff("P4")), "-", "(no mark)", "-"])
    for n in SENSORS:
        a, b = d.imp_fine.get(n), d.imp_exp.get(n)
        w = IMPULSE_SUMMARY_W
        if a is not None and b is not None:
            rows.append([f"{n} impulse I_{w:g} (P over {w:g} in T from the raw onset), raw against raw", fmt(a[w]),
                         fmt(b[w]), "-", pct(V.rel(a[w], b[w])), "-", "(no mark)", "-"])
    for name, c in d.gauge_cmp.items():
        rows.append([f"water level {name}: rms of h/H SPH - exp. (unfiltered), first pass T <= {FIRST_PASS_T:g} / "
                     f"0 <= T <= {fmt(c.T[-1] if c.T.size else np.nan, 1)}",
                     f"{pct(c.rms_until(FIRST_PASS_T), 1, False)} / {pct(c.rms, 1, False)}",
                     f"exp. series' own rms half-difference {pct(c.spread, 1, False)}", "-",
                     "-", "-", f"(no mark; aim {100 * GAUGE_AIM:g} % of H)", "-"])
    for n in ("P2", "P3", "P4"):
        if f"conv{n}" in mk:
            rows.append([f"convergence: {n} peak, {d.conv[-2].label} vs {d.conv[-1].label}",
                         f"{fmt(d.m_conv[-2][n].peak)} vs {fmt(m[n].peak)}", "-", "\"very similar\" (Fig. 2)",
                         "-", "-", f"{pct(d.conv_rel[n])} (within {100 * V.CONV_TOL:g} %)", mark(mk[f'conv{n}'])])
    for lab, sig, p1 in ((f"H = 300 mm ({fine.label})", fine, d.phase1_fine), (f"H = 600 mm ({d.l06.label})", d.l06, d.phase1_l06)):
        ref = analysis.paper_force_fit(sig.X_wall)
        rows.append([f"phase-one force Phi ({p1.kind}), {lab}", fmt(p1.value), "-", f"eq. (19): {fmt(ref)}", "-",
                     pct(V.rel(p1.value, ref)), "(no mark)", "-"])
    if d.ensemble:
        st = d.ensemble_stats
        for n in ("P1", "P2", "P3"):
            s = st[n]
            ref = (cmp.s1["median"] if n == "P1" else cmp.exp[n].peak) if cmp is not None else float("nan")
            rows.append([f"{n} peak over the ensemble ({s.n} realisations): mean +- sd", f"{fmt(s.mean, 2)} +- {fmt(s.std, 2)}",
                         (f"100-run median x ratio: {fmt(ref, 2)}" if n == "P1" else f"event 5: {fmt(ref, 2)}"),
                         "-", pct(V.rel(s.mean, ref)), "-", "(no mark)", "-"])
    R.table(["quantity", "ours", "experiment", "paper", "% vs exp.", "% vs paper", "mark", "pass/miss"], rows)
    n_pass = sum(1 for v in mk.values() if v is True)
    n_miss = sum(1 for v in mk.values() if v is False)
    R(f"Marks: **{n_pass} passed, {n_miss} missed** of {len(mk)}"
      + (f" ({', '.join(V.MARK_NAMES.get(k, k) for k, v in mk.items() if v is False)} missed)" if n_miss else "")
      + ". The pressure marks compare like with like (both sides filtered at the report's tau); the causes "
        "of every miss are in [Causes](#causes-of-the-misses-and-caveats-of-the-passes).", "")


def section_like(R: Markdown, d: ValidationData) -> None:
    R("## Like with like: the experiment filtered as the SPH", "")
    if not d.comparisons:
        R("No experimental record was found: this section is empty.", "")
        return
    R("![peaks against tau, both sides filtered alike](like_with_like.png)", "")
    cmp = d.cmp
    R("How: Lobovsky's event-5 record (20 kHz, sensors 1-4 and 2L) is filtered with the Gaussian of eq. (15) at "
      "the same smoothing period **in seconds** as the SPH signal, and its onsets and peaks are measured by the "
      "same code (`analysis.validation.sensor_metrics`, the same first-impact window relative to its own "
      "arrival at sensor 1). P4 has no first-impact peak in the experiment, so P4 is compared by its later "
      f"maximum (up to T = {V.LATE_T_MAX:g}, the record's end). The 100-repetition sensor-1 statistics exist only "
      "as raw peaks: they are brought onto the filtered scale by multiplying them by event 5's filtered-to-raw "
      "sensor-1 peak ratio at the same tau. The sensor-2 percentile band is interpolated linearly onto a step "
      f"of {V.BAND_RESAMPLE_DT:g} in T and each percentile curve is filtered.", "")
    rows = []
    for c in [*d.comparisons, *([d.raw] if d.raw is not None else [])]:
        is_raw = c.label == "raw"
        tau = "raw against raw (no filter)" if is_raw else f"{1e3 * c.tau_s:.2f} ms (tau_T {c.tau_T:.4f}), {c.label}"
        if c.label.startswith("report"):
            tau = f"**{tau}**"
        cells = [tau]
        for n in SENSORS:
            cells.append(f"{fmt(c.peak('sph', n), 2)} / {fmt(c.peak('exp', n), 2)} ({pct(c.diff(n), 0)})")
        cells.append(f"{fmt(c.sph['P1'].onset)} / {fmt(c.exp['P1'].onset)}")
        cells.append(fmt(c.s1_ratio, 3))
        cells.append(f"{fmt(c.s1['median'], 2)} ({fmt(c.s1['p2.5'], 2)}-{fmt(c.s1['p97.5'], 2)}); "
                     f"SPH {pct(c.p1_vs_median, 0)}")
        b = c.band_max
        cells.append(f"{fmt(b.get('p2.5'), 2)} / {fmt(b.get('median'), 2)} / {fmt(b.get('p97.5'), 2)}" if b else "-")
        rows.append(cells)
    R.table(["tau", "P1 SPH / exp. (diff)", "P2", "P3", f"P4 later max (T <= {V.LATE_T_MAX:g})",
             "P1 onset SPH / exp.", "event-5 P1 filtered / raw", "100-run P1 median (band) x ratio",
             "sensor-2 band maxima 2.5 / 50 / 97.5 %"], rows)
    R("**Where SPH over-predicts, and by how much:**", "", *overprediction_lines(d), "")
    R("**The limits of this comparison**, plainly:", "",
      f"- *The 100-run sensor-1 statistics on the filtered scale are an estimate.* Multiplying the raw median "
      f"and band by event 5's ratio ({fmt(cmp.s1_ratio, 3)} at the report's tau) assumes that every repetition's "
      "spike has event 5's shape. Spikes sharper than event 5's (rise 2.9 ms) lose more to the filter, broader "
      "ones less, and the highest raw peaks are likely the sharpest: the scaled band's upper end is probably too "
      "high, its width uncertain. Only the repetitions' records, filtered one by one, would give the filtered "
      "statistics.",
      "- *The filtered sensor-2 band is an approximation.* A filtered percentile curve is not the percentile of "
      "the filtered runs (the runs' peaks fall at different times, so filtering each run and taking percentiles "
      "differs from filtering the percentile curves), and the band is known only at its samples (every 0.05 in "
      "T near the peak, sparser later), interpolated linearly before filtering.",
      "- *Event 5 is one repetition.* The P2-P4 comparisons stand on it alone; the sensor-2 band shows the scatter "
      f"of sensor 2 (its filtered maxima span {fmt(cmp.band_max.get('p2.5'), 2)}-{fmt(cmp.band_max.get('p97.5'), 2)}).",
      "- *Sensors differ.* The experiment's sensing face is about 4.2 mm across, sampled at 20 kHz; an SPH sensor "
      f"averages over the kernel support (3 h = {fmt(3e3 * d.fine.dx, 0)} mm radius) and is sampled every few "
      "steps. Filtering removes most of what the sampling rate decides; the support's size is not filtered away.",
      "- *Raw against raw* is shown for completeness: the raw SPH spike is set by the artificial sound speed "
      "(see [the sound-speed check](#the-sound-speed-check)) and is not a prediction of the measured spike.", "")


def section_tau(R: Markdown, d: ValidationData) -> None:
    t, cc, fine = d.tau, d.cc, d.fine
    sc = fine.scaling
    e1 = d.ev5.get("1", {})
    R("## The time filter (eq. 15): the rule and the default", "")
    R("![P1 peak against tau](tau_sensitivity.png)", "")
    R(f"The paper does not give its smoothing period. Ours is set by a rule that uses only the SPH signals of the "
      f"finest H = 300 mm run (their own noise), not the experiment: **tau leaves {analysis.TAU_RULE_ATTENUATION:g} "
      "of the amplitude of the dominant oscillation of the raw sensors P1-P3 in the quasi-steady phase after the "
      f"first impact** (T_arrival {V.RINGING_WINDOW[0]:+g} to {V.RINGING_WINDOW[1]:+g}, i.e. T = "
      f"{fine.T_arrival + V.RINGING_WINDOW[0]:.2f}-{fine.T_arrival + V.RINGING_WINDOW[1]:.2f}, after removing the "
      f"slow part with tau_T = {V.RINGING_HIGHPASS_TAU_T:g}). The filter's gain for a period Tp is "
      "exp(-(pi tau / Tp)^2), so tau = Tp sqrt(ln 10) / pi = 0.483 Tp. The documented default "
      f"`analysis.DEFAULT_TAU_T` = {analysis.DEFAULT_TAU_T:g} is this rule applied to the period "
      f"{analysis.TAU_RULE_PERIOD_T:g} measured on the validation's run (`taichi_sph/analysis/filter.py`). "
      f"On this report's run: dominant period **Tp = {fmt(t.period, 4)}** (rms {fmt(t.rms)} in P), hence "
      f"tau_T = {fmt(t.rule_T)} by the rule ({t.how}); the report uses tau_T = {t.tau_T:g}, which leaves "
      f"{fmt(t.gain, 3)} of that ringing.", "")
    R(f"Is that oscillation numerical? The sound speed of the weakly compressible model is the artificial "
      f"c0 = 10 sqrt(2 g y0) (14.1 in units of sqrt(g y0)); an acoustic mode of the fluid has a period "
      f"proportional to 1/c0. At {d.c_a.label} the dominant period is {fmt(cc.period_a, 4)}; with twice c0 "
      f"(same resolution, [the sound-speed check](#the-sound-speed-check)) the spectrum's strongest peak near half "
      f"that period is at {fmt(cc.period_b_half, 4)} with {fmt(cc.power_b_half, 2)} of the c0 run's peak power, "
      f"while near the old period only {fmt(cc.power_b_same, 2)} is left. "
      + ("So the oscillation is an acoustic mode of the artificially compressible fluid: in water it would ring "
         "about 60 times faster, far beyond what the sensors resolve. " if cc.acoustic else
         "**So this check does not show the oscillation to be acoustic.** ")
      + f"The physical signals are slower, but the sensor-1 spike is not: it rises in {fmt(e1.get('rise_ms'), 1)} ms "
      f"(dT = {fmt(sc.T(1e-3 * (e1.get('rise_ms') or np.nan)), 3)}), and filtering event 5 at the report's tau "
      + (f"takes {pct(1 - d.cmp.s1_ratio, 0, False)} off its peak ({fmt(d.cmp.exp['P1'].peak_raw, 2)} -> "
         f"{fmt(d.cmp.exp['P1'].peak, 2)}), while sensors 2-3 (rises of 40-60 ms) lose "
         f"{pct(1 - d.cmp.exp['P2'].peak / d.cmp.exp['P2'].peak_raw, 0, False)} and "
         f"{pct(1 - d.cmp.exp['P3'].peak / d.cmp.exp['P3'].peak_raw, 0, False)}. "
         if d.cmp is not None else "cannot be measured here (no record). ")
      + "That is why every experimental series is filtered alike before it is compared.", "")
    hdr = (["tau_T", "tau ms (y0 = 0.3 m)"] + [f"P1 peak SPH {lab}" for lab in d.scan]
           + ["P1 peak exp. (event 5) filtered alike", f"P2 / P3 SPH {fine.label}", "P2 / P3 exp. filtered alike",
              "marks P1 band / P2 / P3 (like with like)", f"gain at Tp = {fmt(t.period, 3)}"])
    rows = []
    s1 = analysis.LOBOVSKY_SENSOR1_PEAK
    for tt in sorted(next(iter(d.scan.values()))):
        mf = d.scan[fine.label][tt]
        me = d.scan_exp.get(tt)
        if me is not None:
            ratio = me["P1"].peak / me["P1"].peak_raw if me["P1"].peak_raw > 0 else float("nan")
            ok1 = ratio * s1["p2.5"] <= mf["P1"].peak <= ratio * s1["p97.5"]
            ok2 = abs(V.rel(mf["P2"].peak, me["P2"].peak)) <= V.PEAK_TOL
            ok3 = abs(V.rel(mf["P3"].peak, me["P3"].peak)) <= V.PEAK_TOL
            marks_txt = " / ".join("pass" if ok else "miss" for ok in (ok1, ok2, ok3))
            exp_p1 = fmt(me["P1"].peak, 2)
            exp_23 = f"{fmt(me['P2'].peak, 2)} / {fmt(me['P3'].peak, 2)}"
        else:
            marks_txt, exp_p1, exp_23 = "-", "-", "-"
        label = ("0 (raw)" if tt == 0 else f"{tt:g}") + (" (report)" if tt == t.tau_T else "")
        rows.append([f"**{label}**" if tt == t.tau_T else label, fmt(1e3 * sc.t_from_T(tt), 2)]
                    + [fmt(d.scan[lab][tt]["P1"].peak, 2) for lab in d.scan]
                    + [exp_p1, f"{fmt(mf['P2'].peak, 2)} / {fmt(mf['P3'].peak, 2)}", exp_23, marks_txt,
                       fmt(float(analysis.transfer(t.period, tt)) if math.isfinite(t.period) and tt > 0 else
                           (1.0 if tt == 0 else np.nan), 3)])
    R.table(hdr, rows)
    taus = sorted(next(iter(d.scan.values())))

    def spread(by_tau, n):     # (largest - smallest) / smallest of a peak over the scan
        v = [by_tau[tt][n].peak for tt in taus if tt in by_tau and n in by_tau[tt]]
        v = [x for x in v if math.isfinite(x)]
        return (max(v) - min(v)) / min(v) if v and min(v) > 0 else float("nan")
    R(f"Over this scan (raw to tau_T = {taus[-1]:g}) the SPH peaks change by "
      + ", ".join(f"{n} {pct(spread(d.scan[fine.label], n), 0, False)}" for n in ("P1", "P2", "P3"))
      + (", the experiment's by " + ", ".join(f"{n} {pct(spread(d.scan_exp, n), 0, False)}" for n in ("P1", "P2", "P3"))
         if d.scan_exp else "")
      + ": the SPH's raw spikes are a few sensor samples wide (an acoustic artefact), the measured ones are not. "
        "The marks of each row compare like with like at that tau.", "")


def section_hydro(R: Markdown, d: ValidationData) -> None:
    hc, hu, a = d.hyd_c, d.hyd_u, d.hydro_attrs
    R("## 1. Hydrostatic tank (the paper's Fig. 3)", "")
    R("![hydrostatic](hydrostatic.png)", "")
    R(f"`configs/hydrostatic.toml`: {a.get('n_fluid')} fluid particles, dx = {1e3 * float(a['dx']):g} mm "
      f"({int(round(hc.H / float(a['dx'])))} across the depth H = {hc.H:g} m), {len(hc.y)} sensors on the "
      f"right wall at the particle-layer heights, run to t = {fmt(a.get('t_end'), 2)} s; the readings are "
      f"time-averaged over the second half of the record (settled). Reference rho0 g (H - y).", "")
    R("**The hydrostatic correction.** Eq. (14) averages the pressures of the fluid particles within the "
      "kernel support of the sensor. A sensor near the bed has fluid only above and beside it, so its "
      "neighbours are on average shallower than the sensor and it reads low: the bias of the paper's Fig. 3 "
      "(about 5 % there). With `sensors.hydrostatic_correction = true` (the default) each particle's pressure is "
      "first carried to the sensor's height with the hydrostatic gradient, p_j + rho_j g (y_j - y_S), as eq. (7) "
      "does for the dummy wall particles. The uncorrected reading is shown beside it.", "")
    n_y = len(hc.y)
    rows = []
    for i in sorted({*range(min(5, n_y)), n_y // 4, n_y // 2, (3 * n_y) // 4, *range(max(n_y - 5, 0), n_y)}):
        rows.append([fmt(hc.y[i] / hc.H, 3), fmt(hc.P(hc.p_ref[i]), 4), fmt(hc.P(hc.p[i]), 4), pct(hc.err[i], 2),
                     fmt(hu.P(hu.p[i]), 4), pct(hu.err[i], 2), "" if hc.below[i] else "top tenth"])
    R.table(["Y = y/H", "P theory", "P corrected", "error", "P uncorrected", "error", ""], rows)
    R(f"Corrected: max |error| below the top tenth **{pct(hc.max_err, 2, False)}** (at Y = {hc.worst_y / hc.H:.3f}); "
      f"mark <= {100 * V.HYDRO_TOL:g} %: {mark(d.marks['hydro'])}. Uncorrected: bed sensor {pct(hu.err[0], 2)}, max "
      f"|error| below the top tenth {pct(float(np.max(np.abs(hu.err[hu.below]))), 2, False)} (the paper: about 5 %). "
      f"Wall force of the array, eq. (16): Phi = {fmt(hc.Phi, 4)} corrected, {fmt(hu.Phi, 4)} uncorrected.", "")
    dx_h = float(a["dx"])
    h_dx = float(a.get("h", dx_h)) / dx_h
    off, off_bed = V.lattice_sensor_offset(hc.y[0] / dx_h, h=h_dx), V.lattice_sensor_offset(0.0, h=h_dx)
    R(f"**The size of the bed bias.** Uncorrected, the bed sensor reads {pct(hu.err[0] - hc.err[0], 2)} against the "
      f"corrected one. For a fluid at rest on a square lattice the bias is rho g times the kernel-weighted mean "
      f"height of the neighbours above the sensor (`analysis.validation.lattice_sensor_offset`): {off:.2f} dx for "
      f"our bed sensor at y = {hc.y[0] / dx_h:.1f} dx, i.e. {pct(-off * dx_h / (hc.H - hc.y[0]), 2)}. A sensor on "
      f"the bed itself (y = 0) would see {off_bed:.2f} dx "
      f"({pct(-off_bed * dx_h / hc.H, 2)}); the paper's 5 % needs a coarser support or a sensor "
      "further from the fluid. Either way the correction removes it.", "")
    if d.hfit is not None:
        f = d.hfit
        R(f"The small uniform over-reading of the interior sensors is the fluid's, not the sensors': in the last "
          f"frame the fluid particles' pressures below 0.9 H are on average {pct(f['ratio'] - 1, 2)} off "
          f"rho0 g (H - y); a straight line through them has the slope {fmt(f['k'], 4)} rho0 g and meets p = 0 at "
          f"y = {fmt(f['surface'], 4)} m (H = {hc.H:g} m); mean density {fmt(f['rho_ratio'], 4)} rho0 (weak "
          f"compressibility, c0 = {fmt(a.get('c0'), 1)} m/s).", "")


def section_convergence(R: Markdown, d: ValidationData) -> None:
    R("## 2. Convergence (the paper's Fig. 2)", "")
    R("![convergence](convergence.png)", "")
    rows = []
    for c, m in zip(d.conv, d.m_conv):
        rows.append([c.label, fmt(1e3 * c.dx, 0), c.n_fluid, c.n_wall, c.steps, fmt(c.wall_time, 0),
                     fmt(c.particle_steps_per_s / 1e6, 3), fmt(c.fluid_steps_per_s / 1e6, 3)]
                    + [f"{fmt(m[n].peak, 2)} @ {fmt(m[n].peak_T)}" for n in SENSORS])
    R.table(["particles", "dx mm", "fluid", "wall", "steps", "wall time s", "M particle-steps/s (all)",
             "M fluid-steps/s"] + [f"{n} peak @ T" for n in SENSORS], rows)
    R(f"Peaks are the maxima of the filtered signals (tau_T = {d.tau.tau_T:g}) in the first-impact window "
      f"T_arrival {V.IMPACT_WINDOW[0]:+g} to {V.IMPACT_WINDOW[1]:+g} (T_arrival = the first raw P1 > "
      f"{V.ONSET_THRESHOLD}). Halving dx costs 2^3 = 8 times (4 times the particles, twice the steps).", "")
    if d.conv_rel:
        R(f"P2-P4 of {d.conv[-2].label} against {d.conv[-1].label}: "
          + ", ".join(f"{n} {pct(r)} ({mark(d.marks['conv' + n])})" for n, r in d.conv_rel.items()) + ".", "")


def section_front(R: Markdown, d: ValidationData) -> None:
    R("## 3. Surge front (the paper's Fig. 4 and Table 1)", "")
    R("![surge front](surge_front.png)", "")
    T_fr = d.fronts[-1][0]
    R(f"X = (x_front - x0) / y0 from the column's initial face (`analysis.surge_front`: the fluid particles less "
      f"than {analysis.FRONT_CONTACT_DX:g} dx above the bed, split into clusters at gaps over "
      f"{analysis.FRONT_GAP_H:g} h; the front is the largest x of the cluster that holds the column). Between frames "
      f"(every {fmt(float(np.median(np.diff(T_fr))) if len(T_fr) > 1 else np.nan, 3)} in T) X is interpolated "
      "linearly. Times are not shifted for the gate.", "")
    rows = []
    for T in V.FRONT_T:
        rows.append([fmt(T, 1)] + [fmt(V.front_at(*f, [T])[0]) for f in d.fronts]
                    + [fmt(analysis.LOBOVSKY_TABLE1[T]), fmt(analysis.PAPER_TABLE1_SIM[T]), fmt(2 * T, 1),
                       pct(d.front_rel[T]), pct(d.front_rel_paper[T]),
                       mark(d.marks.get(f"front{T}")) if T in V.FRONT_MARK_T else "-"])
    R.table(["T"] + [f"X {c.label}" for c in d.conv]
            + ["X Lobovsky", "X paper", "Ritter 2T", "% vs Lobovsky", "% vs paper", f"mark ({100 * V.FRONT_TOL:g} %)"], rows)


#: The instants (T) of the gauge table
GAUGE_TABLE_T = (1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0)
#: The aim for the gauges, "within 5 %", read as the rms difference in h/H
GAUGE_AIM = 0.05


def section_gauges(R: Markdown, d: ValidationData) -> None:
    R("## Water levels at Lobovsky's gauges H1-H4", "")
    fine = d.fine
    if d.gauge_levels is None:
        R(f"Lobovsky's water-level record is not at hand ({d.gauge_error}): nothing to compare.", "")
        return
    if not d.gauge_cmp:
        R(f"The run {fine.label} has no gauges H1-H4 (a run file made before `[[gauges]]` existed, or a scene "
          "without them): rerun it to fill this section.", "")
        return
    R("![water levels](gauges.png)", "")
    R("How: each gauge reads the free-surface height at its x (the highest y at which the fluid's kernel sum, the "
      "bed's dummy particles included, crosses 1/2; `core/sensors.py`), sampled with the sensors. Both sides are "
      "compared **unfiltered** at the experiment's instants (every 0.5 in T, which the record's authors "
      "interpolated from 300 Hz), the SPH series interpolated linearly in time, as h/H with H = y0 = 0.3 m. "
      "Where the record has two series (H2-H4: 'ETSIN 01' and '02', not explained in its header) the "
      "experiment is their mean and their half-difference is shown as its own scatter. Times are not shifted: "
      "the experiment's T = 0 is the gate's first motion, the SPH's the release.", "")
    rows = []
    for name, c in d.gauge_cmp.items():
        cells = [f"{name} (x = {c.x_sph:g} m" + (f"; exp. {c.x_exp:g} m)" if abs(c.x_sph - c.x_exp) > 5e-4 else ")")]
        for T in GAUGE_TABLE_T:
            a, b = c.at(T)
            cells.append(f"{fmt(a, 3)} / {fmt(b, 3)}")
        ts, te = c.returns()
        first = c.rms_until(FIRST_PASS_T)
        cells += [pct(first, 1, False), pct(c.rms, 1, False), pct(c.max_abs, 1, False), pct(c.spread, 1, False),
                  f"{fmt(ts, 2)} / {fmt(te, 2)}",
                  f"{'yes' if first <= GAUGE_AIM else 'no'} / {'yes' if c.rms <= GAUGE_AIM else 'no'}"]
        rows.append(cells)
    T_last = max(float(c.T[-1]) for c in d.gauge_cmp.values() if c.T.size) if any(
        c.T.size for c in d.gauge_cmp.values()) else float("nan")
    R.table(["gauge"] + [f"T = {T:g} SPH / exp." for T in GAUGE_TABLE_T]
            + [f"rms diff (of H), first pass T <= {FIRST_PASS_T:g}", f"rms diff, 0 <= T <= {fmt(T_last, 1)}",
               "max abs diff", "exp. series' own rms half-difference",
               f"returning wave: T of h/H = {RETURN_LEVEL:g} after T = {RETURN_AFTER_T:g}, SPH / exp.",
               f"rms within {100 * GAUGE_AIM:g} % of H: first pass / all"], rows)
    R("The first pass is the surge before the wave reflected at the downstream wall comes back (the record's H4 "
      "sees it between T = 5.5 and 6); the returning wave's arrival is read alike on both sides, from their "
      "values at the instants, linear between them. A returning wave that arrives early (or late) shows as a "
      "large difference of levels over a short time: compare its arrival before reading the rms of the whole "
      "record.", "")


def _impulse_cells(d: ValidationData, n: str) -> list[str]:
    a, b = d.imp_fine.get(n), d.imp_exp.get(n)
    cells = [f"{fmt(a.onset if a else np.nan)} / {fmt(b.onset if b else np.nan)}"]
    for w in V.IMPULSE_WINDOWS_T:
        x, y = (a[w] if a else np.nan), (b[w] if b else np.nan)
        cells.append(f"{fmt(x, 3)} / {fmt(y, 3)} ({pct(V.rel(x, y), 0)})")
    return cells


def section_impulses(R: Markdown, d: ValidationData) -> None:
    R("## Pressure impulses beside the peaks", "")
    cmp, fine = d.cmp, d.fine
    ws = V.IMPULSE_WINDOWS_T
    ms = ", ".join(f"{fmt(1e3 * fine.scaling.t_from_T(w), 1)}" for w in ws)
    R(f"The impulse I_w = integral of P dT from a sensor's onset (its first **raw** P > {V.ONSET_THRESHOLD:g}, "
      f"sought from the start of the first-impact window) over w = {', '.join(f'{w:g}' for w in ws)} in T "
      f"({ms} ms for y0 = 0.3 m), of the **raw** signal on both sides (`analysis.validation.sensor_impulses`; "
      "the trapezoidal rule, the window's ends interpolated). Raw, because the filter would move part of the "
      "spike to before the onset; over these windows it changes little else. The peaks beside them are the "
      "report's, filtered alike (P4: the first-impact peak here).", "")
    rows = []
    for n in SENSORS:
        peak = (f"{fmt(cmp.sph[n].peak, 2)} / {fmt(cmp.exp[n].peak, 2)} ({pct(V.rel(cmp.sph[n].peak, cmp.exp[n].peak), 0)})"
                if cmp is not None and n in cmp.sph and n in cmp.exp else "-")
        rows.append([n] + _impulse_cells(d, n) + [peak])
    R.table(["sensor", "onset T SPH / exp. (raw)"] + [f"I_{w:g} SPH / exp. (diff)" for w in ws]
            + ["filtered peak SPH / exp. (diff)"], rows)
    e1 = d.ev5.get("1", {}) if d.ev5 else {}
    if e1.get("impulse_mbar_s") and "P1" in d.imp_exp:
        to_PT = 100.0 * math.sqrt(V.EXPERIMENT_G / V.EXPERIMENT_H) / (997.0 * V.EXPERIMENT_G * V.EXPERIMENT_H)
        R(f"For scale: event 5's summary gives sensor 1 an impulse of {e1['impulse_mbar_s']:g} mbar s = "
          f"{fmt(e1['impulse_mbar_s'] * to_PT, 3)} in P T (its window is not stated in the summary); I_0.5 of the "
          f"same record is {fmt(d.imp_exp['P1'][0.5], 3)}.", "")
    c_a, c_b = d.c_a, d.c_b
    R(f"**With twice the sound speed** ({c_a.label} against {c_b.label}; c0 = {fmt(c_a.attrs.get('c0'), 1)} and "
      f"{fmt(c_b.attrs.get('c0'), 1)} m/s): the ratio 2 c0 / c0 of each impulse beside that of the peaks. An impulse "
      "that keeps its value while the peak grows is carried by the flow, not by the artificial compressibility.", "")
    rows = []
    for n in SENSORS:
        ia, ib = d.imp_ca.get(n), d.imp_cb.get(n)
        cells = [n]
        for w in ws:
            x, y = (ia[w] if ia else np.nan), (ib[w] if ib else np.nan)
            cells.append(f"{fmt(x, 3)} / {fmt(y, 3)} (x {fmt(V.rel(y, x) + 1, 2)})")
        pa, pb = d.m_ca.get(n), d.m_cb.get(n)
        cells.append(f"x {fmt(V.rel(pb.peak, pa.peak) + 1, 2)}" if pa and pb else "-")
        cells.append(f"x {fmt(V.rel(pb.peak_raw, pa.peak_raw) + 1, 2)}" if pa and pb else "-")
        rows.append(cells)
    R.table(["sensor"] + [f"I_{w:g} c0 / 2 c0 (ratio)" for w in ws]
            + [f"filtered peak ratio (tau_T {d.tau.tau_T:g})", "raw peak ratio"], rows)


def section_pressures(R: Markdown, d: ValidationData, quick: bool) -> None:
    fine, cmp = d.fine, d.cmp
    R("## 4. Wall pressures (the paper's Figs. 5 and 6)", "")
    R("![pressures H = 300 mm](pressures_h300.png)", "")
    R(f"**Time alignment.** In the experiment T = 0 is the gate's first motion (the gate takes about 0.07 s, "
      f"dT = {fine.scaling.T(0.07):.2f}, to lift); in SPH the column is released at once. The tables are not "
      f"shifted. In the figure the SPH traces are shifted by dT = {d.dT_align:+.3f} so that the SPH arrival at "
      "sensor 1 (first raw P > 0.05) falls on the measured one. Black: event 5 filtered alike; green: the "
      "sensor-2 band filtered (an approximation, see above) and the sensor-1 100-run peak band on the filtered "
      "scale; grey: the raw SPH signal (clipped).", "")
    if cmp is not None:
        rows = []
        for n in SENSORS:
            s, e = cmp.sph[n], cmp.exp[n]
            rows.append([n, fmt(s.peak), fmt(e.peak), pct(V.rel(s.peak, e.peak)), fmt(s.peak_T), fmt(e.peak_T),
                         fmt(s.onset), fmt(e.onset), f"{fmt(s.peak_raw, 2)} / {fmt(e.peak_raw, 2)}"])
        R.table(["sensor", "SPH peak", "event 5 peak, filtered alike", "diff", "SPH peak T", "exp. peak T",
                 "SPH onset", "exp. onset (filtered alike)", "raw peaks SPH / exp. (raw against raw)"], rows)
    R("![pressures H = 600 mm](pressures_h600.png)", "")
    m6 = [f"{n} {fmt(d.m_l06[n].peak, 2)} @ T = {fmt(d.m_l06[n].peak_T)} (onset {fmt(d.m_l06[n].onset)})"
          for n in SENSORS if n in d.m_l06]
    X06 = d.l06.X_wall
    R(f"H = 600 mm (`lobovsky_06`, X = {X06:.2f}, A = 1.0), {d.l06.label} particles"
      + (f" (dx = {1e3 * d.l06.dx:g} mm)" if abs(d.l06.dx - 0.003) > 1e-9 else "")
      + f": {'; '.join(m6)}. The reference data hold no H = 600 mm record, so this figure has no experiment.", "")
    R("![wall force](wall_force.png)", "")
    p1, p6 = d.phase1_fine, d.phase1_l06
    R(f"Wall force of the `{fine.force_group()}` sensor array, eq. (16), pressures filtered at tau_T = "
      f"{d.tau.tau_T:g}. The phase-one force is found by the study's detector (`phase_one`: the first distinct "
      f"maximum of Phi smoothed at T = 0.1, else the plateau): Phi = {fmt(p1.value)} ({p1.kind}) at T = "
      f"{fmt(p1.T, 2)} for H = 300 mm (eq. (19): {fmt(analysis.paper_force_fit(fine.X_wall))}) and {fmt(p6.value)} "
      f"({p6.kind}) at T = {fmt(p6.T, 2)} for H = 600 mm ({fmt(analysis.paper_force_fit(X06))}).", "")


def section_ensemble(R: Markdown, d: ValidationData, ensemble_dir: Path | None, csv_path: Path | None) -> None:
    R("## 5. The ensemble of realisations", "")
    if ensemble_dir is None:
        R("No ensemble was given (`--ensemble DIR`: a directory of lobovsky_03 realisations, e.g. a sweep over "
          "`numerics.seed`, `numerics.jitter`, `numerics.precision` and thread counts). The ensemble of the "
          "recommended configuration, the gate from rest in ten realisations, is in the side by side of the "
          "configurations ([configurations.md](configurations.md), `--configurations DIR`).", "")
        return
    if not d.ensemble:
        R(f"`{ensemble_dir}` holds no finished run.", "")
        return
    R("![ensemble](ensemble.png)", "")
    st, cmp = d.ensemble_stats, d.cmp
    prec = sorted({str(m['precision']) for m in d.ensemble})
    R(f"{len(d.ensemble)} finished realisations from `{ensemble_dir}` ({', '.join(prec)}), every one analysed at "
      f"tau_T = {d.tau.tau_T:g}; one row each in `{csv_path.name if csv_path else 'ensemble.csv'}`. "
      + (f"Left out (not finished): {', '.join(p.parent.name for p in d.ensemble_skipped)}. " if d.ensemble_skipped else "")
      + f"The range is the {ENSEMBLE_RANGE[0]:g}-{ENSEMBLE_RANGE[1]:g} % percentiles interpolated between "
        "the realisations: with fewer than 40 it lies inside min-max and is no better known than they are.", "")
    dxs = sorted({round(1e3 * float(m["dx_m"]), 6) for m in d.ensemble})
    if len(dxs) > 1:
        R(f"**These realisations do not share one resolution** (dx = {', '.join(f'{x:g}' for x in dxs)} mm): "
          "their spread is not round-off alone, and the statistics below mix resolutions.", "")
    rows = []
    for n in ("P1", "P2", "P3", "P4", "P4_late", "phi1", "P1_raw"):
        s = st[n]
        if cmp is None:
            exp = "-"
        elif n == "P1":
            exp = (f"100 runs x {fmt(cmp.s1_ratio, 3)}: median {fmt(cmp.s1['median'], 2)}, band "
                   f"{fmt(cmp.s1['p2.5'], 2)}-{fmt(cmp.s1['p97.5'], 2)}; event 5 {fmt(cmp.exp['P1'].peak, 2)}")
        elif n == "P2":
            b = cmp.band_max
            exp = (f"event 5 {fmt(cmp.exp['P2'].peak, 2)}; band maxima (filtered, approx.) "
                   f"{fmt(b.get('p2.5'), 2)} / {fmt(b.get('median'), 2)} / {fmt(b.get('p97.5'), 2)}")
        elif n in ("P3", "P4"):
            exp = f"event 5 {fmt(cmp.exp[n].peak, 2)}" + (" (no first-impact peak)" if n == "P4" else "")
        elif n == "P4_late":
            exp = f"event 5 {fmt(cmp.exp_late['P4'].value, 2)}"
        elif n == "P1_raw":
            s1 = analysis.LOBOVSKY_SENSOR1_PEAK
            exp = f"raw against raw: 100 runs median {s1['median']}, band {s1['p2.5']}-{s1['p97.5']}"
        else:
            exp = f"eq. (19): {fmt(analysis.paper_force_fit(d.fine.X_wall))} (the paper's fit)"
        ref = {"P1": cmp.s1["median"] if cmp else np.nan, "P1_raw": analysis.LOBOVSKY_SENSOR1_PEAK["median"],
               "P4_late": cmp.exp_late["P4"].value if cmp else np.nan,
               "phi1": float(analysis.paper_force_fit(d.fine.X_wall))}.get(
            n, cmp.exp[n].peak if cmp is not None and n in cmp.exp else np.nan)
        rows.append([n, s.n, fmt(s.mean, 3), fmt(s.std, 3), pct(s.cv, 1, False), f"{fmt(s.lo, 2)}-{fmt(s.hi, 2)}",
                     f"{fmt(s.min, 2)}-{fmt(s.max, 2)}", exp, pct(V.rel(s.mean, ref), 0)])
    R.table(["quantity", "N", "mean", "sd", "sd / mean", f"{ENSEMBLE_RANGE[0]:g}-{ENSEMBLE_RANGE[1]:g} %",
             "min-max", "experiment, like with like", "mean vs exp."], rows)
    if cmp is not None:
        s = st["P1"]
        inside = sum(1 for m in d.ensemble if cmp.s1["p2.5"] <= float(m["P1"]) <= cmp.s1["p97.5"])
        R(f"P1: {inside} of {s.n} realisations lie inside the experiment's band on the filtered scale; the "
          f"ensemble's mean is {pct(V.rel(s.mean, cmp.s1['median']), 0)} on its median. The experiment's band is "
          "the scatter of the physical repetitions; the ensemble's spread is the model's sensitivity to round-off "
          "and the initial jitter: the two measure different things, and only their centres are compared.", "")


def section_c0(R: Markdown, d: ValidationData) -> None:
    cc, c_a, c_b = d.cc, d.c_a, d.c_b
    R("## The sound-speed check", "")
    R("![sound speed](sound_speed.png)", "")
    R("The same resolution with twice the numerical sound speed (and half the time step). A feature that scales "
      "with c0 belongs to the artificial compressibility of the model, not to the flow: an acoustic mode's period "
      "scales as 1/c0 and a water-hammer pressure rho c0 v as c0.", "")
    rows = []
    for sig, mm, ring in ((c_a, d.m_ca, d.ring_a), (c_b, d.m_cb, d.ring_b)):
        rows.append([f"{sig.label}, c0 = {fmt(sig.attrs.get('c0'), 1)} m/s", fmt(mm["P1"].peak_raw, 2),
                     fmt(mm["P1"].peak, 2), fmt(mm["P2"].peak, 2), fmt(mm["P3"].peak, 2), fmt(mm["P1"].onset_raw),
                     fmt(V.front_at(*sig.front(), [2.0])[0]), fmt(ring[0], 4), fmt(ring[1], 3)])
    R.table(["run", "P1 raw peak", f"P1 peak (tau_T {d.tau.tau_T:g})", "P2 peak", "P3 peak", "P1 onset (raw)",
             "front X at T = 2", "dominant ringing period", "ringing rms"], rows)
    R(f"Spectrum (right panel, both normalised by the c0 run's peak): the c0 run's peak at {fmt(cc.period_a, 4)}; "
      f"the 2 c0 run's strongest peak near half of it at {fmt(cc.period_b_half, 4)} (power {fmt(cc.power_b_half, 2)}), "
      f"near the old period {fmt(cc.power_b_same, 2)}. Verdict: "
      + ("**acoustic** (the ringing moves to half its period)." if cc.acoustic else "**not shown to be acoustic**."),
      "")


def c0_scaling_words(ratio: float) -> str:
    """How a quantity that changed by ``ratio`` when c0 doubled scales with c0."""
    if not math.isfinite(ratio):
        return "could not be measured"
    if 1.6 <= ratio <= 2.4:
        return f"scales with c0 (factor {ratio:.2f}; a water-hammer pressure rho c0 v gives 2)"
    if 0.85 <= ratio <= 1.18:
        return f"hardly depends on c0 (factor {ratio:.2f})"
    return f"changes by a factor {ratio:.2f}: neither proportional to c0 nor independent of it"


def section_causes(R: Markdown, d: ValidationData, quick: bool) -> None:
    mk, cmp = d.marks, d.cmp
    R("## Causes of the misses, and caveats of the passes", "")
    misses = [V.MARK_NAMES.get(k, k) for k, v in mk.items() if v is False]
    R("Every mark passed; the caveats below say what each pass rests on." if not misses else
      f"Missed: {', '.join(misses)}. Causes first, then the caveats of the passes.", "")
    raw_ratio = V.rel(d.m_cb["P1"].peak_raw, d.m_ca["P1"].peak_raw) + 1
    filt_ratio = V.rel(d.m_cb["P1"].peak, d.m_ca["P1"].peak) + 1
    out = []
    if mk.get("hydro") is False:
        out.append(f"- **Hydrostatic (miss)**: max |error| {pct(d.hyd_c.max_err, 2, False)} with the correction on: "
                   "the fluid's own state (not yet at rest, or compressed), see section 1.")
    for T in V.FRONT_MARK_T:
        if mk.get(f"front{T}") is False:
            out.append(f"- **Surge front at T = {T} (miss)**: {pct(d.front_rel[T])} against Lobovsky; the paper's own "
                       f"SPH is {pct(V.rel(analysis.PAPER_TABLE1_SIM[T], analysis.LOBOVSKY_TABLE1[T]))} there. "
                       + ("Ahead: an inviscid fluid on a free-slip bed (no boundary layer) runs ahead of the "
                          "experiment." if d.front_rel[T] > 0 else
                          "Behind: a front a few particles thick is seen late at a coarse dx."))
    if mk.get("p1peak") is False and cmp is not None:
        out.append(f"- **P1 peak (miss)**: filtered alike, SPH {fmt(cmp.sph['P1'].peak, 2)} against event 5's "
                   f"{fmt(cmp.exp['P1'].peak, 2)} ({pct(cmp.diff('P1'), 0)}) and the 100-run band on the filtered scale "
                   f"{fmt(cmp.s1['p2.5'], 2)}-{fmt(cmp.s1['p97.5'], 2)}. The SPH over-predicts the first impact at "
                   "sensor 1 at every tau of the like-with-like table, as the paper's SPH does (its Fig. 5). With twice "
                   f"the sound speed the raw P1 peak {c0_scaling_words(raw_ratio)}, the filtered one "
                   f"{c0_scaling_words(filt_ratio)}: part of the filtered peak is still the artificial "
                   "compressibility's. Not tuned: tau is the documented default.")
    for n in ("P2", "P3"):
        if mk.get(n) is False and cmp is not None:
            out.append(f"- **{n} peak (miss)**: {fmt(cmp.sph[n].peak, 2)} against event 5 filtered alike "
                       f"{fmt(cmp.exp[n].peak, 2)} ({pct(cmp.diff(n), 0)}; raw {fmt(cmp.sph[n].peak_raw, 1)}). One "
                       "repetition is one sample of a scattered experiment (see the sensor-2 band).")
    if mk.get("p1onset") is False and cmp is not None:
        out.append(f"- **P1 onset (miss)**: {fmt(cmp.sph['P1'].onset)} against {fmt(cmp.exp['P1'].onset)} (both "
                   "filtered alike): the front arrives at another time; compare with the surge-front table.")
    bad = [n for n in ("P2", "P3", "P4") if mk.get(f"conv{n}") is False]
    if bad:
        out.append(f"- **Convergence of {', '.join(bad)} (miss)**: "
                   + ", ".join(f"{n} {fmt(d.m_conv[-2][n].peak, 2)} ({d.conv[-2].label}) against "
                               f"{fmt(d.m_conv[-1][n].peak, 2)} ({d.conv[-1].label})" for n in bad)
                   + ". These peaks are the first impact of the surge's tip, a few particle layers thick at any of "
                     "these resolutions; one run's impact peaks also vary by several per cent between realisations "
                     "(the ensemble section), which is about this mark's tolerance.")
    R(*out)
    R("", "Caveats of the passes:", "")
    cav = []
    if mk.get("p1peak") is True and cmp is not None:
        cav.append(f"- **The P1 pass stands on the scaled band.** The 100-run band on the filtered scale "
                   f"({fmt(cmp.s1['p2.5'], 2)}-{fmt(cmp.s1['p97.5'], 2)}) is event 5's filtered-to-raw ratio times the "
                   f"raw band, an estimate (see Like with like); against event 5 itself SPH is {pct(cmp.diff('P1'), 0)}.")
    if all(mk.get(f"front{T}") for T in V.FRONT_MARK_T):
        cav.append(f"- **The surge front** is ahead of Lobovsky's by {pct(d.front_rel[1.0])}, {pct(d.front_rel[1.5])}, "
                   f"{pct(d.front_rel[2.0])} at T = 1, 1.5, 2 (like the paper's SPH), and behind at T = 0.5 "
                   f"({pct(d.front_rel[0.5])}): the experiment's gate is lifted in about 0.07 s rather than removed at "
                   "once (a plausible cause, not tested here).")
    if all(mk.get(f"conv{n}") for n in ("P2", "P3", "P4")) and d.conv_rel:
        cav.append(f"- **Convergence passes for the filtered peaks**; the raw peaks differ much more between "
                   f"{d.conv[-2].label} and {d.conv[-1].label}: "
                   + ", ".join(f"{n} raw {fmt(d.m_conv[-2][n].peak_raw, 1)} vs {fmt(d.m_conv[-1][n].peak_raw, 1)}"
                               for n in ("P2", "P3", "P4")) + ".")
    if mk.get("P2") and mk.get("P3"):
        cav.append("- **P2 and P3** are compared with one repetition (event 5), filtered alike; the scatter between "
                   "repetitions is of the order of the 25 % mark.")
    if d.cc is not None and math.isfinite(d.cc.period_a):
        cav.append("- **The filter's rule assumes the ringing is numerical**: with twice c0 it "
                   + ("moves to half its period (acoustic), which supports it." if d.cc.acoustic else
                      "does **not** move to half its period, so this check does not support it."))
    if quick:
        cav.append("")
        cav.append("*Quick mode: the runs are coarse and short; the marks and causes above are not meaningful.*")
    R(*(cav or ["- none"]), "")


def section_reproduce(R: Markdown) -> None:
    R("## Reproduce", "")
    R("```", "python tools/validate.py --out renders/validation     # the full report into the committed folder",
      "python tools/validate.py --quick                        # coarse smoke test (runs/validation_quick)",
      "python tools/validate.py --out DIR --ensemble ENSDIR    # with the ensemble section and ensemble.csv",
      "```", "",
      "Without `--out` the report goes to `runs/validation/report/` (quick: `runs/validation_quick/report/`), never "
      "into `renders/`. Options: `--arch`, `--threads` (of the runs it computes), `--runs DIR`, `--reuse "
      "same-code|any|never`, `--no-rerun-unstable`, `--tau TAU_T` (instead of the default; the report says so), "
      "`--l06-dx`, `--report-only` (compute nothing).", "")
    R("Dated notes of earlier runs, which this report does not recompute (the ensemble of the paper's set-up, the "
      "round-off band of a single run), are kept beside it in `NOTES.md` where the folder has one.", "")


# ============================================================================ the report
#: Every figure :func:`draw_figures` may draw (those it does not draw this time are removed)
REPORT_FIGURES = ("hydrostatic.png", "tau_sensitivity.png", "like_with_like.png", "convergence.png", "surge_front.png",
                  "gauges.png", "pressures_h300.png", "pressures_h600.png", "sound_speed.png", "wall_force.png",
                  "ensemble.png")


def draw_figures(d: ValidationData, out_dir: Path) -> dict:
    """Every figure of the report into ``out_dir``, in the reports' style; their paths by key."""
    with style():
        tau_T, fine = d.tau.tau_T, d.fine
        fig = {}
        fig["hydro"] = fig_hydrostatic(d.hyd_c, d.hyd_u, out_dir / "hydrostatic.png")
        fig["tau"] = fig_tau(d, out_dir / "tau_sensitivity.png")
        if d.comparisons:
            fig["like"] = fig_like(d, out_dir / "like_with_like.png")
        fig["conv"] = fig_signals(d.conv, [c.label for c in d.conv], tau_T, out_dir / "convergence.png",
                                  f"convergence (Fig. 2): lobovsky_03 at {len(d.conv)} resolutions, tau_T = {tau_T:g}")
        fig["front"] = fig_front(d.fronts, [c.label for c in d.conv], fine.X_wall, out_dir / "surge_front.png")
        if d.gauge_cmp:
            fig["gauges"] = fig_gauges(d, out_dir / "gauges.png")
        fig["p03"] = fig_signals([fine], [f"SPH {fine.label}, shifted by {d.dT_align:+.3f}"], tau_T,
                                 out_dir / "pressures_h300.png",
                                 f"H = 300 mm (Fig. 5): SPH {fine.label} and Lobovsky et al. (2014), both filtered "
                                 f"with tau_T = {tau_T:g}, aligned on the P1 arrival",
                                 exp=d.exp, cmp=d.cmp, shift=[d.dT_align], raw_first=True)
        fig["p06"] = fig_signals([d.l06], [f"SPH {d.l06.label}"], tau_T, out_dir / "pressures_h600.png",
                                 f"H = 600 mm (Fig. 6): SPH {d.l06.label} filtered (tau_T = {tau_T:g}); no experimental "
                                 "record for H = 600 mm in the reference data", T_range=(0.5, 8.0), raw_first=True)
        fig["c0"] = fig_c0(d.c_a, d.c_b, tau_T, out_dir / "sound_speed.png")
        fig["force"] = fig_force([fine, d.l06], [f"H = 300 mm, {fine.label}", f"H = 600 mm, {d.l06.label}"],
                                 [d.phase1_fine, d.phase1_l06], tau_T, out_dir / "wall_force.png")
        if d.ensemble:
            fig["ens"] = fig_ensemble(d, out_dir / "ensemble.png")
        return fig


def write_report(d: ValidationData, records: Sequence, out_dir: Path, *, labels: dict[str, str] | None = None,
                 quick: bool = False, command: str = "", commit: str = "unknown", repo: Path | None = None,
                 ensemble_dir: Path | None = None, ensemble_csv: Path | None = None,
                 log: Callable[[str], None] = logger.info) -> Path:
    """Draw the figures and write ``out_dir/REPORT.md``; return its path."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    for name in REPORT_FIGURES:           # this report's figures only: the folder keeps the others'
        (out_dir / name).unlink(missing_ok=True)
    fig = draw_figures(d, out_dir)

    R = Markdown()
    section_header(R, d, quick=quick, command=command, commit=commit)
    section_summary(R, d)
    section_runs(R, records, labels or {}, repo)
    section_like(R, d)
    section_tau(R, d)
    section_hydro(R, d)
    section_convergence(R, d)
    section_front(R, d)
    section_gauges(R, d)
    section_pressures(R, d, quick)
    section_impulses(R, d)
    section_ensemble(R, d, ensemble_dir, ensemble_csv)
    section_c0(R, d)
    section_causes(R, d, quick)
    section_reproduce(R)
    path = out_dir / "REPORT.md"
    path.write_text(R.text(), encoding="utf-8")
    log(f"[validate] wrote {path} and {len(fig)} figures")
    return path
