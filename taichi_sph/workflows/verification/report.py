"""The verification report: ``REPORT.md`` and its figures (energy budget, standing wave, film, jet)."""
from __future__ import annotations

import datetime
import math
import platform
from pathlib import Path

import numpy as np

from ...provenance import code_version
from ...report import rel_to_repo
from ...report.figures import figure, save, style
from ...report.markdown import table
from .metrics import (AIM_DRIFT, AIM_JET, AIM_JET_LAYERS, AIM_PERIOD, CLING_WINDOWS, JET_SLAB_GAP, JET_SLAB_LAYERS, JET_SLAB_LENGTH, JET_WINDOW,
                      SENSITIVITY_IMPULSE_T, observed_order)


def _pct(x, nd=3) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{100 * x:+.{nd}f} %"


def _energy_section(energy: list[dict], split, out: Path, l06: list[dict] = ()) -> list[str]:
    if not energy:
        return []
    from ...render import figure_energy
    finest = min(energy, key=lambda r: r["dx"])
    save(figure_energy(finest["budget"]), out / "energy.png")
    with style():
        fig, ax = figure(7.0, 3.4)
        for r in sorted(energy, key=lambda r: -r["dx"]):
            b = r["budget"]
            ax.plot(b.T, 100 * b.relative_drift, lw=1.0, label=f"dx = {r['dx'] * 1000:g} mm")
        ax.axhline(0.0, color="0.6", lw=0.6)
        ax.set_xlabel(r"$T$ (1)")
        ax.set_ylabel("drift (% of initial potential energy)")
        ax.legend(frameon=False)
        save(fig, out / "energy_drift.png")
    rows = [(f"{r['dx'] * 1000:g}", r["n_fluid"], f"{r['T_end']:.2f}", _pct(r["drift_end"]), _pct(r["drift_max"]),
             f"{r['drift_max_T']:.2f}", f"{100 * r['viscous_end_J'] / r['potential0_J']:.2f} %",
             f"{100 * r['shepard_end_J'] / r['potential0_J']:.2f} %", f"{r['compressive_end_J']:.3g}",
             "yes" if r["drift_max_abs"] <= AIM_DRIFT else "no") for r in sorted(energy, key=lambda r: -r["dx"])]
    lines = ["## 1. The energy budget", "",
             "Every run records the fluid's kinetic, potential (m g y) and compressive energy (the elastic energy of "
             "the Tait equation (4), e(rho) = int p / rho^2 drho), the energy the artificial viscosity (5) takes "
             "(accumulated every step) and the Shepard passes (6) remove, and the gate's work "
             "(`/energy/*`, `core/energy.py`). Their sum should stay at its initial value; the drift is stated "
             f"as a share of the initial potential energy (aim: within {100 * AIM_DRIFT:g} % over a whole "
             "lobovsky_03 run).", ""]
    lines += table(("dx mm", "fluid particles", "T end", "drift at the end", "largest drift", "at T",
                    "viscous loss", "Shepard loss", "compressive at the end J/m", "within the aim"), rows)
    lines += ["![energy budget](energy.png)", "", "![drift](energy_drift.png)", ""]
    if split is not None:
        lines += [f"**Where the drift is** (lobovsky_03 at dx = {split.dx * 1000:g} mm to t = {split.t[-1]:.2f} s, "
                  "float64, every pair summed by brute force): the residual of the pressure terms, the power of "
                  "eq. (3)'s pressure part on the fluid plus the compressive energy rate of eq. (2), integrated "
                  f"in time, is {split.fluid_fluid[-1]:+.4f} J/m over the fluid-fluid pairs and "
                  f"{split.fluid_wall[-1]:+.4f} J/m over the fluid-wall pairs "
                  f"({100 * split.fluid_wall[-1] / split.potential0:+.3f} % of the initial potential energy). "
                  "Between fluid particles the pressure term of eq. (3) and the continuity equation (2) exchange "
                  "energy all but exactly; the drift is the dummy walls': the wall particle's pressure of eq. (7) "
                  "does work on the fluid that no compressive energy of its own balances.", ""]
    cl = [(f"{r['dx'] * 1000:g}",) + tuple(
        (f"{r['clinging'][w]['mean']:.2f} (max {r['clinging'][w]['max']}, {r['clinging'][w]['frames']} frames)"
         if w in r["clinging"] else "-") for w in CLING_WINDOWS)
          for r in [*sorted(energy, key=lambda r: -r["dx"]), *l06]]
    cl = [(f"lobovsky_03, {row[0]}" if i < len(energy) else f"lobovsky_06, {row[0]}",) + row[1:]
          for i, row in enumerate(cl)]
    if any(r["clinging"] for r in [*energy, *l06]):
        lines += ["**Particles clinging to the walls** (`analysis.clinging`: within 1.5 dx of a wall face, fewer "
                  "than 4 fluid neighbours within 3 h), per frame, in the same runs (and the validation's "
                  "lobovsky_06, where there is one):", ""]
        lines += table(("scene, dx mm",) + tuple(f"T = {a:g}-{b:g}" for a, b in CLING_WINDOWS), cl)
    return lines


def _wave_section(waves: list[dict], out: Path) -> list[str]:
    if not waves:
        return []
    waves = sorted(waves, key=lambda r: -r["dx"])
    with style():
        fig, (ax, bx) = figure(7.0, 5.4, 2, 1, height_ratios=[1.6, 1.0])
        for r in waves:
            w = r["wave"]
            from ...io.runfile import RunFile
            with RunFile(r["path"]) as rf:
                g = rf.gauges()
            name = next(iter(w.fits))
            ax.plot(g.time, g.level[:, g.index(name)] - w.depth, lw=0.9, label=f"dx = {r['dx'] * 1000:g} mm")
        w = waves[-1]["wave"]
        t = np.linspace(0.0, float(g.time[-1]), 800)
        amp = next(iter(w.fits.values())).amplitude
        ax.plot(t, amp * np.exp(-w.decay_theory * t) * np.cos(w.omega_theory * t), "k--", lw=0.8,
                label=r"linear theory, decay $2\nu k^2$ (finest)")
        ax.set_xlabel("t (s)")
        ax.set_ylabel(f"surface at gauge '{name}' (m)")
        ax.legend(frameon=False, fontsize=7, ncol=2)
        dxs = [1000 * r["dx"] for r in waves]
        bx.plot(dxs, [100 * r["period_error"] for r in waves], "o-", label="period error (%)")
        bx.plot(dxs, [100 * (r["decay_ratio"] - 1) for r in waves], "s-", label=r"decay rate / $2\nu k^2$ - 1 (%)")
        bx.axhline(0.0, color="0.6", lw=0.6)
        bx.set_xscale("log")
        bx.set_xticks(dxs, [f"{d:g}" for d in dxs])
        bx.minorticks_off()
        bx.set_xlabel("dx (mm)")
        bx.legend(frameon=False, fontsize=7)
        save(fig, out / "standing_wave.png")
    rows = []
    for r in waves:
        gs = r["gauges"].values()
        rows.append((f"{r['dx'] * 1000:g}", r["n_fluid"], f"{r['period_theory']:.4f}",
                     " / ".join(f"{g['period']:.4f}" for g in gs), _pct(r["period_error"], 2),
                     f"{r['decay_theory']:.4f}", " / ".join(f"{g['decay']:.4f}" for g in gs), f"{r['decay_ratio']:.2f}",
                     "yes" if abs(r["period_error"]) <= AIM_PERIOD else "no"))
    order = observed_order([r["dx"] for r in waves], [abs(r["period_error"]) for r in waves])
    lines = ["## 2. A standing wave", "",
             "`configs/standing_wave.toml`: the first sloshing mode of a closed tank 0.5 m long, 0.25 m deep, released "
             "at rest from the surface d + a cos(pi x / L), a = 10 mm (k a = 0.063). Linear theory: omega^2 = g k "
             "tanh(k d); the artificial viscosity (5) acts as nu = alpha h c0 / 8 in 2D, which damps the amplitude as "
             "exp(-2 nu k^2 t). Each gauge near an antinode (x = 0.025 m and 0.475 m) is fitted with a damped cosine "
             f"(`analysis.waves`); aim: the period within {100 * AIM_PERIOD:g} %.", ""]
    lines += table(("dx mm", "fluid particles", "T theory s", "T SPH s (gauges)", "period error", "2 nu k^2 1/s",
                    "decay SPH 1/s", "ratio", "within the aim"), rows)
    if order:
        lines += ["Observed order of the period error between successive resolutions: "
                  + ", ".join("-" if not math.isfinite(p) else f"{p:.2f}" for p in order)
                  + " (c0 = 10 sqrt(2 g d) at every resolution: the weak compressibility's share of the error does "
                  "not shrink with dx).", ""]
    lines += ["![standing wave](standing_wave.png)", ""]
    return lines


def _film_section(films: list, out: Path) -> list[str]:
    if not films:
        return []
    from .metrics import film_metrics
    with style():
        fig, axes = figure(7.0, 3.2 * len(films), len(films), 1, squeeze=False)
        for ax, f in zip(axes[:, 0], films):
            for g in f.groups:
                s = slice(g.first, g.first + g.count)
                ax.plot(f.t[1:], np.median(f.ratio[1:, s], axis=1), lw=1.1, label=f"{g.name} (median)")
                ax.fill_between(f.t[1:], f.ratio[1:, s].min(axis=1), f.ratio[1:, s].max(axis=1), alpha=0.15)
            ax.axhline(1.0, color="k", lw=0.6)
            ax.set_ylabel("fall / (g t^2 / 2)")
            ax.set_title(f.label, fontsize=9)
            ax.legend(frameon=False, fontsize=7, ncol=2)
        axes[-1, 0].set_xlabel("t (s)")
        save(fig, out / "film.png")
    lines = ["## 3. A film on a dry wall", "",
             "Films 1, 2 and 3 dx thick (10 dx tall) and two droplets (one particle, 2 x 2) released at rest against "
             "the dry vertical walls of a tank (free-slip, dx = 10 mm), for 0.15 s (11 dx of free fall); each "
             "particle's fall over g t^2 / 2. With eq. (7) as written a lone particle at a wall is lifted by the "
             "hydrostatic term of its dummy particles, g (1/2) erfc(1/2) = 0.240 g by estimate (the share of the "
             "kernel's second moment behind the wall face); the shipped wall support fix leaves about 0.1 g.", ""]
    for f in films:
        rows = [(m["name"], m["particles"], f"{m['min']:.3f}", f"{m['median']:.3f}", f"{m['max']:.3f}",
                 f"{m['min_over_run']:.3f}", f"{m['across_dx']:.2f}") for m in film_metrics(f)]
        lines += [f"**{f.label}**", ""] + table(("group", "particles", "least", "median", "largest",
                                                  "least over the run", "moved across (dx)"), rows)
    lines += ["![film](film.png)", ""]
    return lines


#: s, the Gaussian time filter (15) of the jet's curves: averages out the impact's acoustic ringing (c0 = 10 U)
JET_TAU = 0.01


def _jet_section(jets: list[dict], out: Path) -> list[str]:
    if not jets:
        return []
    from ...analysis.filter import gaussian_time_filter
    jets = sorted(jets, key=lambda r: (r["layers"], -r["support_min"]))
    with style():
        fig, (ax, bx) = figure(7.0, 5.6, 2, 1)
        for r in jets:
            ls = "-" if r["support_min"] > 0 else ":"
            lab = f"b = {r['layers']} dx" + ("" if r["support_min"] > 0 else ", eq. (7) as written")
            force = gaussian_time_filter(r["time"], r["force"], JET_TAU) / r["F_theory"]
            line, = ax.plot(r["time"], force, ls, lw=1.0, label=lab)
            bx.plot(r["time"], gaussian_time_filter(r["time"], r["corner"], JET_TAU) / r["p_theory"], ls, lw=1.0,
                    color=line.get_color())
        for a, name in ((ax, r"$F / (\rho U^2 b + \rho g b^2/2)$"), (bx, r"$p_{corner} / (\rho U^2/2 + \rho g b)$")):
            a.axhline(1.0, color="k", lw=0.6)
            a.axvspan(*jets[0]["window"], color="0.9", zorder=0)
            a.set_ylabel(name)
            a.set_ylim(0.0, 2.0)
        bx.set_xlabel("t (s)")
        ax.legend(frameon=False, fontsize=7, ncol=2)
        save(fig, out / "jet.png")
    rows = [(r["layers"], "shipped" if r["support_min"] > 0 else "eq. (7) as written", f"{r['F_ratio']:.3f}",
             f"{r['F_sd_ratio']:.2f}", f"{r['speed_ratio']:.3f}", f"{r['F_arriving_ratio']:.3f}", f"{r['p_ratio']:.3f}",
             r["status"]) for r in jets]
    j = jets[0]
    return ["## 4. A planar jet on a wall", "",
            f"`configs/jet_on_wall.toml`: a layer b thick ({', '.join(str(n) for n in sorted({r['layers'] for r in jets}))} "
            f"particles, dx = {j['dx'] * 1000:g} mm) "
            "running "
            f"at U = {j['U']:g} m/s along the free-slip bed into the downstream wall, c0 = 10 U. Once the flow has "
            "turned up the wall the steady momentum balance gives the force per unit breadth F = rho U^2 b + "
            "rho g b^2 / 2, and Bernoulli along the bed the corner's stagnation pressure rho U^2 / 2 + rho g b. "
            f"Time means over the window {j['window'][0]:.3f}-{j['window'][1]:.3f} s (the fractions "
            f"{JET_WINDOW[0]:g}-{JET_WINDOW[1]:g} of the time the layer feeds the wall, after the impact); 'arriving' "
            f"is the momentum flux that reaches a slab {100 * JET_SLAB_LENGTH:g} cm long, {JET_SLAB_LAYERS:g} b "
            "(at least "
            f"{100 * JET_SLAB_GAP:g} cm) upstream of the wall, in the same window (sum m u^2 over its length, the "
            "particles below 2 b, from the frames), plus rho g b^2 / 2: the layer slows "
            "on its way, since the artificial viscosity (5) acts between it and the bed's dummy particles. The "
            "corner sensor sits in the layer's lowest row, eq. (14). 'sd' is the standard deviation of the "
            "unfiltered force in the window (the impact's acoustic ringing). The shipped wall support fix "
            "(`numerics.wall_support_min` = 0.5) against eq. (7) as written (0): the fix scales the dummy particles' "
            "pressure where they see less than half a wetted wall's fluid support, which a layer one or two "
            "particles deep can be.", ""] + table(
        ("b (dx)", "wall", "F / theory", "sd / theory", "arriving speed / U", "F / arriving", "corner p / theory",
         "status"), rows) + _jet_aim(jets) + ["![jet on a wall](jet.png)", ""]


def _jet_aim(jets: list[dict]) -> list[str]:
    """The aim, the force within AIM_JET of the momentum balance from AIM_JET_LAYERS thick, per
    layer as shipped: against the nominal rho U^2 b and against the flux that arrives."""
    thick = [r for r in jets if r["layers"] >= AIM_JET_LAYERS and r["support_min"] > 0]
    if not thick:
        return []
    ok = lambda x: "within" if abs(x - 1.0) <= AIM_JET else "outside"  # noqa: E731
    parts = [f"{r['layers']} dx: {_pct(r['F_ratio'] - 1.0, 1)} against rho U^2 b + rho g b^2 / 2 ({ok(r['F_ratio'])}), "
             f"{_pct(r['F_arriving_ratio'] - 1.0, 1)} against the arriving flux ({ok(r['F_arriving_ratio'])})"
             for r in thick]
    return [f"**Aim: the force within {100 * AIM_JET:g} % from {AIM_JET_LAYERS} dx thick** (as shipped): "
            + "; ".join(parts) + ".", ""]


def _fmt(x, spec=".3f") -> str:
    return "-" if x is None or not math.isfinite(x) else format(x, spec)


def _order_row(name: str, hs, values, fit: dict, spec=".4f") -> tuple:
    p = _fmt(fit["p"], ".2f") if fit["converges"] else f"none ({_fmt(fit['p'], '.2f')})"
    return (name, " / ".join(_fmt(v, spec) for v in values), p, _fmt(fit["f0"], spec),
            " / ".join(_fmt(e, "+.2e") for e in fit["err"]))


def _orders_section(orders: dict, out: Path) -> list[str]:
    """The observed orders: each quantity over dx at h = dx, and over h / dx at a fixed dx."""
    from .metrics import fit_order
    if not orders:
        return []
    hyd, hyd_h = orders.get("hydro", []), orders.get("hydro_h", [])
    waves, l03, l03_h = orders.get("waves", []), orders.get("l03", []), orders.get("l03_h", [])
    lines = ["## 5. Observed orders of convergence", "",
             "Each quantity q at several resolutions, fitted by q(s) = q0 + C s^p (least squares over p; with three "
             "values the fit is exact where such a p exists): p is the observed order, q0 the extrapolation to s = 0, "
             "and 'q - q0' each value's distance from it ('none': the values do not follow such a law over "
             "these resolutions; the fitted p in brackets). s is dx at h = dx (the paper's kernel), or h / dx at a "
             "fixed dx (the kernel widened over the same particles, `numerics.h_over_dx`, with the wall layers that "
             "cover its support). The front and the force have no exact value, so their q0 is the fit's; the "
             "hydrostatic errors and the period error are errors against exact answers, so q0 = 0 and p is the "
             "order of the error itself (log |q| against log dx).", ""]
    rows, series = [], []

    def add(name, runs, key, value, spec=".4f", exact=None):
        runs = sorted(runs, key=lambda r: -r[key])
        if len(runs) < 2:
            return
        hs, vs = [r[key] for r in runs], [value(r) for r in runs]
        fit = fit_order(hs, vs, exact)
        rows.append(_order_row(name, hs, vs, fit, spec))
        series.append((name, hs, vs, fit))

    dx_of = lambda rs: " / ".join(f"{1000 * r['dx']:g}" for r in sorted(rs, key=lambda r: -r["dx"]))  # noqa: E731
    if hyd:
        add(f"hydrostatic: mean abs sensor error (dx = {dx_of(hyd)} mm)", hyd, "dx", lambda r: r["mean_err"], exact=0.0)
        add("hydrostatic: wall force Phi - 1", hyd, "dx", lambda r: r["Phi"] - 1.0, exact=0.0)
    if waves:
        add(f"standing wave: period error (dx = {dx_of(waves)} mm)", waves, "dx", lambda r: r["period_error"],
            exact=0.0)
    if l03:
        for i, T in enumerate(l03[0]["front_T"]):
            add(f"lobovsky_03: front X at T = {T:g} (dx = {dx_of(l03)} mm)", l03, "dx", lambda r, i=i: r["X"][i])
        add("lobovsky_03: phase-one force Phi", l03, "dx", lambda r: r["phase_one"])
    if rows:
        lines += ["**Over dx at h = dx**", ""] + table(("quantity", "values, coarse to fine", "order p", "q0",
                                                          "q - q0"), rows)
    rows_h = []
    at_T = lambda r, T: r["X"][list(r["front_T"]).index(T)]  # noqa: E731
    for name, runs, value in (("hydrostatic: mean abs sensor error", hyd_h, lambda r: r["mean_err"]),
                              ("lobovsky_03: front X at T = 1", l03_h, lambda r: at_T(r, 1.0)),
                              ("lobovsky_03: front X at T = 2", l03_h, lambda r: at_T(r, 2.0)),
                              ("lobovsky_03: phase-one force Phi", l03_h, lambda r: r["phase_one"])):
        runs = sorted(runs, key=lambda r: r["h"] / r["dx"])
        if runs:
            rows_h.append((name, f"{1000 * runs[0]['dx']:g}",
                           " / ".join(f"{r['h'] / r['dx']:.2g}: {_fmt(value(r), '.4f')}" for r in runs)))
    if rows_h:
        lines += ["**Over h / dx at a fixed dx**", ""] + table(("quantity", "dx mm", "h/dx: value"), rows_h)
    if series:
        with style():
            fig, ax = figure(7.0, 3.8)
            for name, hs, vs, fit in series:
                err = np.abs(np.asarray(fit["err"], float))
                if np.all(np.isfinite(err)) and np.all(err > 0):
                    ax.loglog(np.asarray(hs) * 1000, err, "o-", lw=1.0,
                              label=f"{name.split(' (')[0]}: p = {_fmt(fit['p'], '.2f')}")
            ax.set_xlabel("dx (mm)")
            ax.set_ylabel("|q - q0|")
            ax.legend(frameon=False, fontsize=6)
            save(fig, out / "orders.png")
        lines += ["![orders](orders.png)", ""]
    return lines


def _sensitivity_section(sens: list[dict]) -> list[str]:
    if not sens:
        return []
    base = sens[0]
    rows = []
    for r in sens:
        rows.append((r["parameter"] or "as shipped", r["value"] or "-",
                     *(_pct(r["P"][n], 0) for n in ("P1", "P2", "P3", "P4")),
                     *(_pct(r["I"].get(n, math.nan), 0) for n in ("P1", "P2", "P3")),
                     *(_pct(r["front_rel"].get(T, math.nan), 1) for T in (1.0, 1.5, 2.0)),
                     _fmt(r["phase_one"], ".3f"), _pct(r["drift_end"], 2),
                     _fmt(r["clinging"].get(CLING_WINDOWS[-1], {}).get("mean", math.nan), ".2f"), r["status"]))
    return ["## 6. Sensitivities", "",
            f"lobovsky_03 at dx = {1000 * base['dx']:g} mm ({round(0.6 / base['dx'])} x {round(0.3 / base['dx'])} "
            f"particles) to T = {base['T_end']:.3g}, one parameter "
            "changed at a time from the shipped scene. P1-P4: the first-impact peaks (P4: its later maximum) "
            "against Lobovsky's event 5, both filtered at 5 ms, as in the configurations' report; "
            f"I{SENSITIVITY_IMPULSE_T:g}: the impulses of P1-P3 over {SENSITIVITY_IMPULSE_T:g} in T from each sensor's "
            "raw onset against the experiment's, raw on both sides (the validation report's); the front against "
            "the experiment's Table 1; the phase-one wall force Phi (the study's detector, tau_T = 0.028); the "
            "energy drift at the end (of the initial potential energy); the particles clinging to the walls per frame "
            f"at T = {CLING_WINDOWS[-1][0]:g}-{CLING_WINDOWS[-1][1]:g}.", ""] + table(
        ("parameter", "value", "P1", "P2", "P3", "P4", f"I{SENSITIVITY_IMPULSE_T:g} P1", "P2", "P3", "front T = 1",
         "T = 1.5", "T = 2", "Phi phase one",
         "drift", "clinging", "status"), rows) + [""] + [
        f"- {r['parameter']} = {r['value'].split(' ')[0]} stopped: {r['message'].split(';')[0]}; its values are those "
        f"up to then (P4's later maximum, the drift and the clinging over the run it has)." for r in sens
        if r["status"] != "finished" and r["message"]] + [""]


def write_report(out: Path, energy: list[dict], split, waves: list[dict], films: list, quick: bool,
                 jets: list[dict] = (), orders: dict | None = None, sens: list[dict] = (),
                 l06: list[dict] | None = None) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    lines = ["# Verification: energy, a standing wave, a film and a jet on a wall, orders of convergence, "
             "sensitivities", "",
             f"Written by `python tools/verify.py{' --quick' if quick else ''}` on {datetime.date.today()} at code "
             f"{code_version()}, on {platform.node()} ({platform.processor() or platform.machine()}). The runs: "
             + ", ".join(sorted({rel_to_repo(Path(r["path"] if "path" in r else r["budget"].path).parent)
                                 for r in [*waves, *jets, *sens, *(l06 or []), *energy,
                                           *sum((orders or {}).values(), [])] if "path" in r or r.get("budget")}))
             + ".", ""]
    lines += (_energy_section(energy, split, out, l06 or []) + _wave_section(waves, out) + _film_section(films, out)
              + _jet_section(list(jets), out) + _orders_section(orders or {}, out)
              + _sensitivity_section(list(sens)))
    path = out / "REPORT.md"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path
