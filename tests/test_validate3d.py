"""The 3D validation (tools/validate3d.py): its metrics (workflows.validation3d.metrics) on synthetic 3D run
files with known answers, marks that must pass and must miss, the plans, the command's options,
and `--quick` end to end."""
import csv
import math
import os
import subprocess
import sys
import types
from pathlib import Path

import numpy as np
import pytest

from taichi_sph import analysis
from taichi_sph.analysis import ensemble
from taichi_sph.analysis import validation as V
from taichi_sph.workflows.validation3d import command as command3d
from taichi_sph.workflows.validation3d import metrics as V3
from taichi_sph.workflows.validation3d import plan as plan3d
from taichi_sph.analysis.results import load_results
from taichi_sph.io.runfile import RunWriter
from taichi_sph.runs import RunRequest

REPO = Path(__file__).resolve().parents[1]
Y0, X0, G, RHO0 = 0.3, 0.6, 9.81, 1000.0
BREADTH = 0.15
DT_SPH = 0.002                  # sample step in T of the synthetic sensor series


# ----------------------------------------------------------------------------- synthetic 3D run files
def grid(rows: int, cols: int, height: float, breadth: float):
    """Cell centres (y, z) and areas of a rows x cols wall grid over height x breadth."""
    dy, dz = height / rows, breadth / cols
    y, z = np.meshgrid((np.arange(rows) + 0.5) * dy, (np.arange(cols) + 0.5) * dz, indexing="ij")
    return y.ravel(), z.ravel(), np.full(rows * cols, dy * dz)


def write_run3d(path: Path, T, P_points: dict, wall_P, *, rows=12, cols=6, height=0.6, breadth=BREADTH,
                dimensions=3, frames=(), points_z=None, y0=Y0, status="finished") -> Path:
    """A run file with point sensors (name -> P(T), heights of Lobovsky's sensors) and a
    rows x cols array "wall" on the downstream wall whose P is ``wall_P(T, y, z)`` (an (n, m)
    array of P). ``frames``: (T, positions) pairs. In 2D (dimensions = 2) the array has one
    column of unit depth."""
    path.parent.mkdir(parents=True, exist_ok=True)
    T = np.asarray(T, dtype=float)
    heights = {"P1": 0.003, "P2": 0.015, "P2L": 0.015, "P3": 0.03, "P4": 0.08}
    zs = dict(points_z or {})
    names = list(P_points)
    if dimensions == 3:
        y, z, area = grid(rows, cols, height, breadth)
    else:
        y, _, area = grid(rows, 1, height, 1.0)
        z = np.zeros_like(y)                                       # a 2D run has no z
    wall_names = [f"wall_{i:04d}" for i in range(y.size)]
    pts = [[1.61, heights.get(n, 0.05)] + ([zs.get(n, breadth / 2)] if dimensions == 3 else []) for n in names]
    arr = [[1.61, yy] + ([zz] if dimensions == 3 else []) for yy, zz in zip(y, z)]
    sensors = dict(names=names + wall_names, position=np.asarray(pts + arr, dtype=float),
                   area=np.concatenate([np.zeros(len(names)), area]),
                   group=names + ["wall"] * y.size, wall=["right"] * (len(names) + y.size))
    a = dict(name="synthetic3d", dx=0.01, h=0.01, rho0=RHO0, g=G, column_width=X0, column_height=y0, wall_x=1.61,
             c0=24.26, config_toml='name = "synthetic3d"\n', precision="f32", code_version="test",
             solver_digest="abc", dimensions=dimensions)
    if dimensions == 3:
        a.update(breadth=breadth, periodic_z=0)
    n_fluid = max([len(p) for _, p in frames] + [1])
    w = RunWriter.create(path, a, sensors, np.zeros((1, dimensions)), n_fluid)
    scale = RHO0 * G * y0
    cols_p = [np.asarray(P_points[n], dtype=float) for n in names]
    WP = np.asarray(wall_P(T, y, z), dtype=float)
    p = np.concatenate([np.stack(cols_p, axis=1) if cols_p else np.zeros((T.size, 0)), WP], axis=1) * scale
    t = T * math.sqrt(y0 / G)
    w.append_sensors(t, np.arange(T.size) * 5, p)
    for k, (Tf, pos) in enumerate(frames):
        full = np.full((n_fluid, dimensions), np.nan)
        full[: len(pos)] = pos
        w.append_frame(Tf * math.sqrt(y0 / G), k, full, np.zeros_like(full), np.zeros(n_fluid), np.full(n_fluid, RHO0))
    w.set_attrs(status=status, steps=int(5 * T.size), wall_time_s=1.0, n_fluid=n_fluid, n_wall=1)
    w.close()
    return path


def hydrostatic_P(T, y, z):
    """P = (H - y) / H of water at rest H = y0 deep, constant in time."""
    return np.broadcast_to(np.clip(Y0 - y, 0, None) / Y0, (np.size(T), y.size))


# ============================================================================ force per unit breadth
def test_force_per_unit_breadth_of_a_hydrostatic_wall_is_one_and_the_strips_follow_z(tmp_path):
    T = np.arange(0, 1, DT_SPH)
    path = write_run3d(tmp_path / "h" / "run.h5", T, {}, hydrostatic_P, rows=300, cols=5)
    wf = V3.wall_force3d(load_results(path, tau=0.0), 0.0)
    assert wf.breadth == BREADTH
    assert np.allclose(wf.Phi, 1.0, atol=1e-4)                  # rho g H^2 / 2 per metre of breadth
    assert np.allclose(wf.Phi_strips, 1.0, atol=1e-4) and wf.Phi_strips.shape == (T.size, 5)
    assert np.allclose(wf.z, (np.arange(5) + 0.5) * BREADTH / 5)

    def wedge(T, y, z):                                            # twice as much at the back wall
        return hydrostatic_P(T, y, z) * (1 + z / BREADTH)
    wf = V3.wall_force3d(load_results(write_run3d(tmp_path / "w" / "run.h5", T, {}, wedge, rows=300, cols=5),
                                      tau=0.0), 0.0)
    assert np.allclose(wf.Phi_strips[0], 1 + wf.z / BREADTH, atol=1e-4)
    assert wf.Phi[0] == pytest.approx(1.5, abs=1e-4)               # the mean across the breadth
    # a 2D run: per metre of depth as before
    path2 = write_run3d(tmp_path / "d2" / "run.h5", T, {}, hydrostatic_P, rows=300, dimensions=2)
    wf2 = V3.wall_force3d(load_results(path2, tau=0.0), 0.0)
    assert wf2.breadth == 1.0 and np.allclose(wf2.Phi, 1.0, atol=1e-4)


def test_strip_widths_share_the_breadth():
    z = np.repeat([0.01, 0.03, 0.05], 4)
    area = np.repeat([1.0, 1.0, 2.0], 4)
    zs, w = V3.strip_widths(z, area, 0.08)
    assert list(zs) == [0.01, 0.03, 0.05] and np.allclose(w, [0.02, 0.02, 0.04]) and w.sum() == pytest.approx(0.08)


# ============================================================================ hydrostatic tank
def test_hydrostatic_profile_finds_the_worst_sensor_and_column():
    y, z, area = grid(40, 6, 0.5, 0.1)
    H = 0.5
    p = RHO0 * G * (H - y)
    h = V3.hydrostatic_profile(y, z, p, H, RHO0, G, 0.1, area=area)
    assert h.max_err == pytest.approx(0.0, abs=1e-12) and h.Phi == pytest.approx(1.0, rel=1e-9)
    bad = p.copy()
    i = int(np.flatnonzero((z < 0.01) & (np.abs(y - 0.2) < 0.007))[0])   # the column next to the front wall
    bad[i] *= 1.05
    top = int(np.flatnonzero((z > 0.09) & (y > 0.46))[0])                 # in the top tenth: not in the mark
    bad[top] *= 1.5
    h = V3.hydrostatic_profile(y, z, bad, H, RHO0, G, 0.1, area=area)
    assert h.max_err == pytest.approx(0.05, rel=1e-6)
    assert h.worst_z == pytest.approx(z[i]) and h.all.worst_y == pytest.approx(y[i])
    assert h.centre.max_err == pytest.approx(0.0, abs=1e-12)             # the centre column is untouched
    assert np.count_nonzero(h.col_max_err > 0.01) == 1


def test_hydrostatic3d_of_a_run_file(tmp_path):
    T = np.arange(0, 1, DT_SPH)
    path = write_run3d(tmp_path / "r" / "run.h5", T, {}, hydrostatic_P, rows=30, cols=4)
    h = V3.hydrostatic3d(path)
    assert h.max_err < 1e-5 and h.z.size == 4 and h.all.y.size == 120      # f32 storage


# ============================================================================ the round-off band
def test_readme_band_and_band_from_an_ensemble_csv(tmp_path):
    b = V3.readme_band()
    assert b.rel_width("P2") == pytest.approx((2.15 - 1.91) / 2.03) and b.rel_width("P1") != b.rel_width("P1")
    rows = [dict(name=f"s{i}", seed=i, status="finished", dx_m=0.003, tau_T=0.028, P2=v2, P3=v3, P4=v4)
            for i, (v2, v3, v4) in enumerate([(2.0, 1.3, 0.35), (2.2, 1.4, 0.36), (1.9, 1.2, 0.34), (2.1, 1.3, 0.35)])]
    rows.append(dict(name="bad", seed=9, status="unstable", dx_m=0.003, tau_T=0.028, P2=9.0, P3=9.0, P4=9.0))
    path = tmp_path / "ensemble.csv"
    with open(path, "w", newline="") as f:
        f.write("# a comment line\n")
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    e = V3.band_from_ensemble(path)
    x = np.array([2.0, 2.2, 1.9, 2.1])
    lo, hi = np.percentile(x, ensemble.ENSEMBLE_RANGE)
    assert e.n == 4 and e.dx_m == 0.003 and e.tau_T == 0.028               # the unstable one left out
    assert e.values["P2"][0] == pytest.approx(x.mean()) and e.values["P2"][1] == pytest.approx(x.std(ddof=1))
    assert e.rel_width("P2") == pytest.approx((hi - lo) / x.mean())
    assert V3.roundoff_band(path).source.startswith(str(path))
    assert V3.roundoff_band(tmp_path / "missing.csv").source.startswith("README")


# ============================================================================ slab against 2D
def pulse(T, T0, A, w=0.08):
    return A * np.exp(-((T - T0) / w) ** 2)


def impact_run(path: Path, *, factors=None, dimensions=3, shift=0.0, frames=()) -> Path:
    """A run with a first impact at T = 2.5: P1-P4 pulses and a wall force bump."""
    f = factors or {}
    T = np.arange(0, 6, DT_SPH)
    P = {n: pulse(T, 2.5 + shift + 0.02 * k, a * f.get(n, 1.0))
         for k, (n, a) in enumerate((("P1", 3.0), ("P2", 2.0), ("P3", 1.4), ("P4", 0.4)))}

    def wallp(T, y, z):
        return np.outer(pulse(T, 2.6 + shift, 1.0, 0.2), np.clip(0.2 - y, 0, None) / Y0 * 10)
    return write_run3d(path, T, P, wallp, dimensions=dimensions, frames=frames)


def frames_at(X_of_T, dimensions=3):
    """FrameSeries of a front that is X_of_T(T) (front X from the column face)."""
    T = np.arange(0, 2.6, 0.05)
    X = X_of_T(T)
    return V3.FrameSeries(T, X, X, X, np.ones_like(T))


def test_slab_check_passes_a_copy_and_misses_a_peak_outside_the_band(tmp_path):
    two = V3.load_signals(impact_run(tmp_path / "2d" / "run.h5", dimensions=2), "2d")
    same = V3.load_signals(impact_run(tmp_path / "s" / "run.h5"), "slab")
    band = V3.readme_band()
    fr = frames_at(lambda T: 1.2 * T)
    sc = V3.slab_check(same, two, band, analysis.DEFAULT_TAU_T, fr, fr)
    assert all(sc.peak_ok.values()) and all(sc.front_ok.values())
    assert max(abs(r) for r in sc.peak_rel.values()) < 1e-5
    assert sc.phi1_slab == pytest.approx(sc.phi1_2d, rel=1e-5)
    high = V3.load_signals(impact_run(tmp_path / "h" / "run.h5", factors={"P3": 1.12, "P2": 1.1}), "slab")
    fast = frames_at(lambda T: 1.2 * T * 1.03)
    sc = V3.slab_check(high, two, band, analysis.DEFAULT_TAU_T, fast, fr)
    assert sc.peak_ok["P3"] is False and sc.peak_rel["P3"] == pytest.approx(0.12, abs=2e-3)   # band 9.1 %
    assert sc.peak_ok["P2"] is True                                                           # band 11.8 %
    assert sc.peak_ok["P4"] is True
    assert all(ok is False for ok in sc.front_ok.values())                                    # 3 % > 2 %
    assert set(sc.front_ok) == set(V3.FRONT_MARK_T)


def test_the_band_csv_of_the_slab_realisations_gives_their_spread(tmp_path):
    plan = plan3d.make_plan(quick=True, band_realisations=3)
    f2 = (1.0, 1.1, 0.9)
    records = {q.name: types.SimpleNamespace(path=impact_run(tmp_path / q.name / "run.h5", dimensions=2,
                                                             factors={"P2": f}))
               for q, f in zip(plan.band, f2)}
    path = command3d.write_band_csv(plan, records, tmp_path / "report", None)
    assert path == tmp_path / "report" / command3d.BAND_CSV
    rows = ensemble.read_ensemble_csv(path)
    assert [r["name"] for r in rows] == [q.name for q in plan.band]
    b = V3.band_from_ensemble(path)
    x = np.array([V3.load_signals(records[q.name].path, "x").metrics(analysis.DEFAULT_TAU_T)["P2"].peak
                  for q in plan.band])
    lo, hi = np.percentile(x, ensemble.ENSEMBLE_RANGE)
    assert b.n == 3 and b.rel_width("P2") == pytest.approx((hi - lo) / x.mean(), rel=1e-4)
    assert b.rel_width("P2") > 0.15 and b.rel_width("P3") < 1e-4       # only P2 was made to differ


def test_the_band_csv_names_its_runs_relative_to_the_repository(tmp_path, monkeypatch):
    plan = plan3d.make_plan(quick=True, band_realisations=2)
    records = {q.name: types.SimpleNamespace(path=impact_run(tmp_path / "runs" / q.name / "run.h5", dimensions=2))
               for q in plan.band}
    monkeypatch.setattr(command3d, "REPO", tmp_path / "checkout")   # ../runs beside the checkout
    rows = ensemble.read_ensemble_csv(command3d.write_band_csv(plan, records, tmp_path / "report", None))
    assert [r["path"] for r in rows] == [f"../runs/{q.name}/run.h5" for q in plan.band]
    monkeypatch.setattr(command3d, "REPO", tmp_path)                # runs/ inside it
    path = command3d.write_band_csv(plan, records, tmp_path / "report", None)
    assert [r["path"] for r in ensemble.read_ensemble_csv(path)] == [f"runs/{q.name}/run.h5" for q in plan.band]
    assert str(tmp_path) not in path.read_text()


# ============================================================================ frames
def test_frame_series_pools_z_and_keeps_the_side_bands_apart(tmp_path):
    dx = 0.01
    xs = np.arange(0.005, 1.2, dx)
    zs = np.arange(0.005, BREADTH, dx)
    X, Z = np.meshgrid(xs, zs, indexing="ij")
    pos = np.stack([X.ravel(), np.full(X.size, 0.005), Z.ravel()], axis=1)
    side = (pos[:, 2] < BREADTH / 3) | (pos[:, 2] > 2 * BREADTH / 3)
    lag = pos[~(side & (pos[:, 0] > 1.0))]                       # the fluid along the side walls ends at 1.0
    T = np.arange(0, 1, DT_SPH)
    path = write_run3d(tmp_path / "f" / "run.h5", T, {}, hydrostatic_P, frames=[(1.0, lag)])
    fs = V3.frame_series(path)
    assert fs.T[0] == pytest.approx(1.0)
    assert fs.X[0] == pytest.approx((xs.max() - X0) / Y0, abs=1e-6)
    assert fs.X_centre[0] == pytest.approx(fs.X[0], abs=1e-6)
    assert fs.X_sides[0] == pytest.approx((xs[xs <= 1.0].max() - X0) / Y0, abs=1e-6)
    assert fs.Y_top[0] == pytest.approx(0.005 / Y0, rel=1e-5)


# ============================================================================ wall map, the row at 15 mm
def test_wall_map_and_row_profile_return_the_pressure_where_it_was_put(tmp_path):
    T = np.arange(0, 3, DT_SPH)

    def field(T, y, z):
        return np.outer(np.where(T > 1.0, 1.0, 0.0), 1.0 + 10 * y + 100 * z)
    path = write_run3d(tmp_path / "m" / "run.h5", T, {}, field, rows=8, cols=5)
    res = load_results(path, tau=0.0)
    m = V3.wall_map(res, 2.0, 0.0)
    assert m.P.shape == (8, 5) and m.T == pytest.approx(2.0, abs=DT_SPH)
    assert np.allclose(m.P, 1 + 10 * m.y[:, None] + 100 * m.z[None, :], atol=1e-5)
    z, peaks, yr = V3.row_profile(res, 0.015, 0.0, (0.0, 3.0))
    assert yr == pytest.approx(0.6 / 16) and np.allclose(peaks, 1 + 10 * yr + 100 * z, atol=1e-5)
    assert np.all(np.diff(z) > 0)
    two = write_run3d(tmp_path / "m2" / "run.h5", T, {}, field, dimensions=2)
    with pytest.raises(ValueError, match="3D"):
        V3.wall_map(load_results(two, tau=0.0), 2.0, 0.0)


# ============================================================================ the three phases
def test_phase_windows_follow_the_onset_and_stop_at_the_record():
    w = V3.phase_windows(2.5, 8.0)
    assert [k for k, *_ in w] == ["one", "two", "three"]
    assert w[0][2:] == (2.5, 3.5, True) and w[1][2:] == (3.5, 5.5, True) and w[2][2:] == (5.5, 8.0, True)
    w = V3.phase_windows(2.5, 4.0)
    assert [k for k, *_ in w] == ["one", "two"] and w[1][2:] == (3.5, 4.0, False)


def test_phase_metrics_put_each_maximum_in_its_phase(tmp_path):
    T = np.arange(0, 9, DT_SPH)
    def f(T):                                      # the first impact, a weaker phase two, the second impact
        return pulse(T, 2.8, 0.6, 0.15) + pulse(T, 4.3, 0.3, 0.3) + pulse(T, 6.3, 1.2, 0.2)

    def wallp(T, y, z):
        return np.outer(np.where(T > 2.4, f(T) + 0.01, 0.0), np.clip(Y0 - y, 0, None) / Y0 * 2)
    ph = V3.phase_metrics(V3.load_signals(write_run3d(tmp_path / "p" / "run.h5", T, {"P1": pulse(T, 2.5, 3.0)},
                                                      wallp, rows=60), "x"), None, 0.0)
    assert ph.T_onset == pytest.approx(2.4, abs=0.01)
    one, two, three = (ph.phases[k] for k in ("one", "two", "three"))
    assert one.T_Phi_max == pytest.approx(2.8, abs=0.05) and two.T_Phi_max == pytest.approx(4.3, abs=0.1)
    assert three.T_Phi_max == pytest.approx(6.3, abs=0.05)
    assert three.Phi_max > one.Phi_max > two.Phi_max
    assert one.strip_spread == pytest.approx(0.0, abs=1e-5)               # uniform across z
    assert one.P_max["P1"] == pytest.approx(3.0, rel=1e-3)


# ============================================================================ walled tank vs experiment
def reference_or_skip():
    try:
        return analysis.load_lobovsky_event5_record()
    except FileNotFoundError as exc:
        pytest.skip(f"reference data not available: {exc}")


def experiment_as_3d_run(path: Path, factors=None) -> Path:
    """A 3D run whose P1-P4 and P2L ARE Lobovsky's event-5 record (times factors)."""
    rec = reference_or_skip()
    T = np.arange(0.0, 7.1, 0.000884)
    P = {n: np.interp(T, rec["T"], rec[V.RECORD_COLUMN[n]]) * (factors or {}).get(n, 1.0) for n in V3.WALLED_SENSORS}
    return write_run3d(path, T, P, lambda T, y, z: np.zeros((T.size, y.size)), rows=4, cols=2,
                       points_z={"P2L": 0.0375})


def test_walled_check_of_the_experiment_itself_and_of_a_high_2L(tmp_path):
    exp = V.Experiment.load(reference_or_skip())
    band = analysis.load_lobovsky_sensor2_band()
    fr = V3.FrameSeries(np.array(list(analysis.LOBOVSKY_TABLE1)), np.array(list(analysis.LOBOVSKY_TABLE1.values())),
                        *(np.full(4, np.nan) for _ in range(2)), np.ones(4))
    sig = V3.load_signals(experiment_as_3d_run(tmp_path / "same" / "run.h5"), "same")
    assert "P2L" in sig.P_raw
    w = V3.walled_check(sig, exp, V.choose_tau(sig), band, fr)
    assert all(w.marks[k] is True for k in V3.WALLED_MARKS), w.marks
    assert w.ratio_2L_sph == pytest.approx(w.ratio_2L_exp, rel=1e-3)
    assert w.onset_2L_sph == pytest.approx(w.onset_2L_exp, abs=2e-3)     # the SPH's coarser sampling
    assert abs(w.cmp.diff("P2L")) < 0.01
    hi = V3.load_signals(experiment_as_3d_run(tmp_path / "hi" / "run.h5", {"P2L": 1.3, "P3": 1.4}), "hi")
    w = V3.walled_check(hi, exp, V.choose_tau(hi), band, frames_at(lambda T: 0.8 * np.interp(
        T, list(analysis.LOBOVSKY_TABLE1), list(analysis.LOBOVSKY_TABLE1.values()))))
    assert w.ratio_2L_sph / w.ratio_2L_exp == pytest.approx(1.3, rel=0.01)
    assert w.marks["P3"] is False and w.marks["P2"] is True
    assert w.marks["front1.5"] is False                                  # 20 % behind the experiment


# ============================================================================ the plans and the command
def test_plans_resolve_and_share_the_2d_run_at_one_dx():
    for quick in (True, False):
        plan = plan3d.make_plan(quick=quick)
        names = [q.name for q in plan.requests]
        assert len(plan.band) == (0 if quick else plan3d.BAND_REALISATIONS)
        assert len(names) == len(set(names)) == 4 + len(plan.band)     # the slab's 2D run is the walled one's
        for q in plan.requests:
            q.scene()                                                       # every override is valid
            assert q.name in plan.labels
        slab = plan.slab.scene()
        assert slab.numerics.dimensions == 3 and slab.tank.periodic_z
        assert slab.tank.breadth == pytest.approx(plan3d.SLAB_CELLS * slab.numerics.dx)
        assert slab.numerics.dx == plan.walled.scene().numerics.dx == plan.walled2d.scene().numerics.dx
        assert plan.walled2d.scene().numerics.dimensions == 2
    full = plan3d.make_plan()
    assert full.walled.overrides == () and full.hydro.overrides == ()       # the configs as shipped
    band = [q.scene() for q in full.band]                               # the slab's band: 2D at its dx, jittered
    assert [b.numerics.seed for b in band] == list(range(1, plan3d.BAND_REALISATIONS + 1))
    assert all(b.dim == 2 and b.numerics.jitter == plan3d.BAND_JITTER and b.numerics.dx == full.slab.scene().numerics.dx
               for b in band)
    assert plan3d.make_plan(band_realisations=0).band == () and len(plan3d.make_plan(quick=True, band_realisations=3).band) == 3
    fine = plan3d.make_plan(slab_dx=0.003, band_realisations=0)
    assert len(fine.requests) == 5 and fine.slab.scene().numerics.dx == 0.003
    # the slab's 2D run at 3 mm is the shipped lobovsky_03 scene: `simulate configs/lobovsky_03.toml` makes it
    shipped = RunRequest("x", REPO / "configs" / "lobovsky_03.toml").scene()
    assert fine.slab2d.scene().to_toml() == shipped.to_toml()
    assert REPO / "runs" / "lobovsky_03" in plan3d.search_dirs(fine.slab2d)


def test_options_write_nothing_into_renders(tmp_path, capsys):
    a = command3d.build_parser().parse_args([])
    assert a.out is None and a.reuse == "same-code" and a.slab_dx is None
    renders = REPO / "renders" / "validation3d" / "REPORT.md"
    before = renders.stat().st_mtime if renders.exists() else None
    assert command3d.main(["--quick", "--report-only", "--runs", str(tmp_path / "runs")]) == 2
    assert "no usable run" in capsys.readouterr().err
    assert command3d.main(["--quick", "--tau", "-1"]) == 2
    assert command3d.main(["--quick", "--slab-dx", "0"]) == 2
    assert command3d.main(["--quick", "--band-realisations", "1"]) == 2      # one realisation has no spread
    assert (renders.stat().st_mtime if renders.exists() else None) == before
    assert not (tmp_path / "runs" / "report").exists()


# ----------------------------------------------------------------------------- end to end
@pytest.mark.slow
def test_validate3d_quick_end_to_end(tmp_path):
    runs = tmp_path / "runs"
    env = dict(os.environ, MPLBACKEND="Agg", TI_SKIP_VERSION_CHECK="ON")
    base = [sys.executable, str(REPO / "tools" / "validate3d.py"), "--quick", "--runs", str(runs)]
    r = subprocess.run(base, cwd=REPO, env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    report_md = (runs / "report" / "REPORT.md").read_text()
    for heading in ("## Summary", "## The runs", "## 1. The 3D hydrostatic tank", "## 2. The periodic slab",
                    "## 3. The walled 3D tank", "### 3a. Sensor 2L", "## 4. What 3D changes", "### Phase one",
                    "## 5. Cost", "QUICK"):
        assert heading in report_md, heading
    pngs = sorted(p.name for p in (runs / "report").glob("*.png"))
    assert pngs == sorted(["hydrostatic3d.png", "slab_vs_2d.png", "walled_vs_experiment.png", "phases.png",
                           "wall_map.png", "row_15mm.png"])
    for p in (runs / "report").glob("*.png"):
        assert 2_000 < p.stat().st_size < 150_000 and f"]({p.name})" in report_md
    summary = report_md.split("## The runs")[0]
    assert summary.count("**pass**") + summary.count("**MISS**") == 14
    assert report_md.count("computed now") == 4
    r2 = subprocess.run(base + ["--out", str(tmp_path / "again"), "--report-only"], cwd=REPO, env=env,
                        capture_output=True, text=True, timeout=300)
    assert r2.returncode == 0, r2.stderr[-3000:]
    assert r2.stderr.count("reusing") == 4 and "computing" not in r2.stderr     # the notes: logging, on stderr
