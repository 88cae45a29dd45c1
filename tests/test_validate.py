"""The validation: its metrics on synthetic data (analysis.validation), like-with-like filtering
against analytic cases, marks that must pass and must miss, the ensemble CSV, the report from
synthetic run files, the command's options, and `--quick` end to end."""
import csv
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from taichi_sph import analysis
from taichi_sph.analysis import ensemble
from taichi_sph.workflows.validation import command as cmd
from taichi_sph.analysis import validation as V
from taichi_sph.workflows.validation import metrics
from taichi_sph.workflows.validation import plan as validation_plan
from taichi_sph.io.runfile import RunWriter
from taichi_sph.report import markdown
from taichi_sph.workflows.validation import report

REPO = Path(__file__).resolve().parents[1]
Y0, X0, G, RHO0 = 0.3, 0.6, 9.81, 1000.0
DT_SPH = 0.000884              # the SPH sensors' sample step in T at dx = 3 mm (every 5 steps)


def reference_or_skip():
    try:
        return analysis.load_lobovsky_event5_record()
    except FileNotFoundError as exc:
        pytest.skip(f"reference data not available: {exc}")


# ----------------------------------------------------------------------------- synthetic run files
def write_run(path: Path, T, P: dict, *, y0: float = Y0, wall_P=None, status: str = "finished",
              numerics: str = "", attrs: dict | None = None) -> Path:
    """A run file with point sensors P1-P4 (P in units of rho0 g y0 against T = t sqrt(g/y0))
    and a three-sensor array "wall" whose pressure is ``wall_P`` (P, default 0)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    T = np.asarray(T, dtype=float)
    names = ["P1", "P2", "P3", "P4", "wall_0", "wall_1", "wall_2"]
    ys = [0.003, 0.015, 0.03, 0.08, 0.05, 0.15, 0.25]
    sensors = dict(names=names, position=np.stack([np.full(7, 1.61), ys], 1),
                   area=[0, 0, 0, 0, y0 / 3, y0 / 3, y0 / 3], group=["P1", "P2", "P3", "P4", "wall", "wall", "wall"],
                   wall=["right"] * 7)
    toml = f'name = "synthetic"\n\n[numerics]\ndx = 0.003\n{numerics}\n'
    a = dict(name="synthetic", dx=0.003, h=0.003, rho0=RHO0, g=G, column_width=X0, column_height=y0,
             wall_x=1.61, c0=24.26, config_toml=toml, precision="f32", code_version="test", solver_digest="abc")
    a.update(attrs or {})
    w = RunWriter.create(path, a, sensors, np.zeros((1, 2)), 1)
    scale = RHO0 * G * y0
    cols = [np.asarray(P.get(n, np.zeros_like(T)), dtype=float) for n in ("P1", "P2", "P3", "P4")]
    wp = np.zeros_like(T) if wall_P is None else np.asarray(wall_P, dtype=float)
    p = np.stack(cols + [wp, wp, wp], axis=1) * scale
    t = T * math.sqrt(y0 / G)
    w.append_sensors(t, np.arange(T.size) * 5, p)
    w.set_attrs(status=status, steps=int(5 * T.size), wall_time_s=1.0, n_fluid=1, n_wall=1)
    w.close()
    return path


def experiment_as_run(path: Path, factors: dict | None = None, **kw) -> Path:
    """A run whose P1-P4 ARE Lobovsky's event-5 record, sampled at the SPH's rate (times factors)."""
    rec = reference_or_skip()
    T = np.arange(0.0, 7.1, DT_SPH)
    P = {n: np.interp(T, rec["T"], rec[V.RECORD_COLUMN[n]]) * (factors or {}).get(n, 1.0) for n in V.SENSORS}
    return write_run(path, T, P, **kw)


# ----------------------------------------------------------------------------- the filter's rule
def test_dominant_period_finds_the_ringing_under_a_slow_signal():
    rng = np.random.default_rng(1)
    T = np.arange(0, 6, 0.0009)
    slow = 0.6 + 0.4 * np.exp(-(T - 3) ** 2)                  # the flow
    ring = 0.2 * np.sin(2 * np.pi * T / 0.052)                 # the acoustic mode
    P = np.stack([slow + ring + 0.02 * rng.standard_normal(T.size), slow + 0.5 * ring], axis=1)
    period, rms = V.dominant_period(T, P, (3.0, 4.0))
    assert period == pytest.approx(0.052, rel=0.03)
    assert 0.08 < rms < 0.2
    assert math.isnan(V.dominant_period(T, P, (10.0, 11.0))[0])   # no samples there


def _ringing_series(period: float) -> V.SensorSeries:
    T = np.arange(0, 5, 0.0009)
    impact = np.where(T > 2.4, 1.0, 0.0)
    ring = np.where(T > 2.4, 0.3 * np.sin(2 * np.pi * (T - 2.4) / period), 0.0)
    return V.SensorSeries(T=T, P_raw={"P1": impact + ring, "P2": impact + 0.5 * ring, "P3": impact})


def test_the_rule_gives_the_default_for_the_documented_period_and_says_when_not():
    same = V.choose_tau(_ringing_series(analysis.TAU_RULE_PERIOD_T))
    assert same.tau_T == analysis.DEFAULT_TAU_T and not same.given
    assert same.period == pytest.approx(analysis.TAU_RULE_PERIOD_T, rel=0.02)
    assert same.rule_T == pytest.approx(analysis.DEFAULT_TAU_T, abs=1e-3)
    assert same.holds is True
    assert same.gain == pytest.approx(0.1, rel=0.15)
    other = V.choose_tau(_ringing_series(0.08))                 # a slower ringing: tau 0.039
    assert other.rule_T == pytest.approx(0.039, abs=1e-3) and other.holds is False
    assert other.tau_T == analysis.DEFAULT_TAU_T               # the report keeps the default ...
    given = V.choose_tau(_ringing_series(0.08), override=0.05)
    assert given.tau_T == 0.05 and given.given                 # ... unless told otherwise
    none = V.choose_tau(V.SensorSeries(T=np.arange(0, 1, 0.001), P_raw={"P1": np.zeros(1000)}))
    assert math.isnan(none.rule_T) and none.holds is None and none.tau_T == analysis.DEFAULT_TAU_T
    assert V.rule_tau(1.0)[0] == V.TAU_BOUNDS[1] and "clipped" in V.rule_tau(1.0)[1]


# ----------------------------------------------------------------------------- hydrostatic, front, signals
def test_settled_mean_and_hydrostatic_errors():
    t = np.linspace(0, 2, 201)
    p = np.where(t[:, None] < 1.0, 5.0, 1.0) * np.ones((1, 3))
    assert np.allclose(V.settled_mean(t, p), 1.0)
    rho, g, H = 1000.0, 9.81, 0.5
    y = (np.arange(50) + 0.5) * 0.01
    exact = rho * g * (H - y)
    h = V.hydrostatic_errors(y, exact, H, rho, g)
    assert np.allclose(h.err, 0) and h.max_err == 0
    assert h.below.sum() == 45                                   # the top tenth (5 sensors) is out
    low = exact.copy()
    low[0] *= 0.95                                               # the bed sensor 5 % low
    low[-1] *= 0.5                                               # the top sensor: not in the mark
    h = V.hydrostatic_errors(y, low, H, rho, g)
    assert h.max_err == pytest.approx(0.05)
    assert h.worst_y == pytest.approx(y[0])
    assert h.err_bed[0] == pytest.approx(-0.05 * (H - y[0]) / H)
    assert h.P(rho * g * H) == pytest.approx(1.0)


def test_lattice_sensor_offset_and_particle_fit():
    assert V.lattice_sensor_offset(10.0) == pytest.approx(0.0, abs=1e-9)   # far from the bed: symmetric
    near = V.lattice_sensor_offset(0.5)
    assert 0.2 < near < 0.4                                      # neighbours only above and beside
    assert V.lattice_sensor_offset(0.0) > near > V.lattice_sensor_offset(1.5) > 0
    rho, g, H = 1000.0, 9.81, 0.5
    y = (np.arange(50) + 0.5) * 0.01
    pos = np.stack([np.full_like(y, 0.3), y], axis=1)
    fit = V.particle_hydro_fit(pos, 1.01 * rho * g * (H - y), np.full_like(y, 1002.0), H, rho, g)
    assert fit["k"] == pytest.approx(1.01) and fit["surface"] == pytest.approx(H)
    assert fit["ratio"] == pytest.approx(1.01) and fit["rho_ratio"] == pytest.approx(1.002)


def test_front_at_interpolates_and_is_nan_outside():
    T = np.array([0.0, 0.5, 1.0, 1.5])
    X = np.array([0.0, 0.4, np.nan, 1.6])
    got = V.front_at(T, X, [0.25, 1.25, 2.0])
    assert got[0] == pytest.approx(0.2)
    assert got[1] == pytest.approx(0.4 + 0.75 * 1.2)           # across the NaN frame
    assert math.isnan(got[2])
    assert np.all(np.isnan(V.front_at(np.empty(0), np.empty(0), [1.0, 2.0])))   # no frames


def test_sensor_metrics_onset_and_peak_of_a_pulse():
    T = np.arange(0, 4, 0.001)
    P = np.where(T > 2.4, 3.0 * np.exp(-(T - 2.4) / 0.3), 0.0)
    m = V.sensor_metrics("P1", T, P, 0.0, (2.2, 3.6))
    assert m.onset_raw == pytest.approx(2.401, abs=1e-3)
    assert m.peak == pytest.approx(3.0, rel=1e-2) and m.peak_T == pytest.approx(2.401, abs=2e-3)
    mf = V.sensor_metrics("P1", T, P, 0.02, (2.2, 3.6))
    assert mf.peak < m.peak                                     # the filter lowers a sharp peak
    assert mf.onset < m.onset_raw                               # and spreads it earlier
    assert V.arrival(T, P) == pytest.approx(m.onset_raw)
    assert V.impact_window(2.4) == pytest.approx((2.2, 3.6))


def test_formatting_helpers():
    assert V.rel(1.1, 1.0) == pytest.approx(0.1)
    assert math.isnan(V.rel(1.0, 0.0)) and math.isnan(V.rel(None, 1.0))
    assert markdown.pct(0.123) == "+12.3 %" and markdown.pct(float("nan")) == "-"
    assert markdown.fmt(1.23456) == "1.235" and markdown.fmt(None) == "-" and markdown.fmt(float("inf")) == "-"
    assert markdown.mark(True) == "**pass**" and markdown.mark(False) == "**MISS**" and markdown.mark(None) == "n/a"
    assert markdown.over_under(0.5).startswith("over-predicts by +50") and markdown.over_under(-0.2).startswith("under")


# ----------------------------------------------------------------------------- like with like
def _gauss_record(T, amp, T0, s):
    P = amp * np.exp(-0.5 * ((T - T0) / s) ** 2)
    return {"T": T, "S1": P, "S2": 0.5 * P, "S2L": 0.5 * P, "S3": 0.4 * P, "S4": 0.1 * P}


def test_experiment_filtered_alike_matches_the_analytic_gaussian(tmp_path):
    """A Gaussian pulse of standard deviation s comes out of eq. (15) with sqrt(s^2 + tau^2 / 2),
    its peak lowered by s / sqrt(s^2 + tau^2 / 2); the experiment is filtered at the same tau in
    SECONDS as the SPH, whatever the SPH run's y0."""
    tau_s = 5e-3
    s_s = 4e-3                                                   # the pulse's width, s
    to_T = math.sqrt(V.EXPERIMENT_G / V.EXPERIMENT_H)
    T_exp = np.arange(0, 4, 5e-5 * to_T)                          # 20 kHz
    exp = V.Experiment.load(_gauss_record(T_exp, 3.0, 2.5, s_s * to_T))
    expected = 3.0 * s_s / math.sqrt(s_s ** 2 + tau_s ** 2 / 2)
    for y0 in (0.3, 0.6):                                        # the SPH's T differs, the seconds do not
        to_T_sph = math.sqrt(G / y0)
        T = np.arange(0, 4, 2e-4 * to_T_sph)
        P = 3.0 * np.exp(-0.5 * ((T - 2.5 * to_T_sph / to_T) / (s_s * to_T_sph)) ** 2)
        path = write_run(tmp_path / f"y{y0}" / "run.h5", T, {"P1": P, "P2": 0.5 * P, "P3": 0.4 * P, "P4": 0.1 * P}, y0=y0)
        sig = V.Signals.load(path)
        c = V.compare(sig, exp, tau_s)
        assert c.tau_T == pytest.approx(tau_s * to_T_sph)
        assert c.exp["P1"].peak == pytest.approx(expected, rel=1e-3)
        assert c.sph["P1"].peak == pytest.approx(expected, rel=2e-3)
        assert c.diff("P1") == pytest.approx(0.0, abs=3e-3)
        assert c.s1_ratio == pytest.approx(expected / 3.0, rel=1e-3)
        for k in ("median", "p2.5", "p97.5"):                     # the 100-run statistics, scaled
            assert c.s1[k] == pytest.approx(analysis.LOBOVSKY_SENSOR1_PEAK[k] * expected / 3.0, rel=1e-3)
    raw = V.compare(sig, exp, 0.0)
    assert raw.exp["P1"].peak == pytest.approx(3.0, rel=1e-4) and raw.s1_ratio == pytest.approx(1.0, rel=1e-4)


def test_filter_band_keeps_a_constant_and_lowers_a_triangle_as_the_analytic_case():
    """A band sample triangle (linear between samples) of half-width w, filtered by the Gaussian
    of eq. (15) (standard deviation tau / sqrt 2), peaks at h [(2 Phi(w/s) - 1) - (2 s / w)
    (1 - exp(-w^2 / 2 s^2)) / sqrt(2 pi)], s = tau / sqrt 2."""
    T = np.array([2.4, 2.5, 2.6, 2.7, 3.0])
    band = {"T": T, "p2.5": np.full(5, 0.5), "median": np.array([0, 0, 2.0, 0, 0]),
            "p97.5": np.array([0, 0, 3.0, 0, 0])}
    tau, w = 0.028, 0.1
    out = V.filter_band(band, tau)
    np.testing.assert_allclose(out["p2.5"], 0.5, rtol=1e-12)
    assert out["T"][0] == pytest.approx(2.4) and out["T"][-1] == pytest.approx(3.0)
    s = tau / math.sqrt(2)
    gain = (math.erf(w / s / math.sqrt(2)) - (2 * s / w) * (1 - math.exp(-w * w / (2 * s * s))) / math.sqrt(2 * math.pi))
    mx = V.band_maxima(out)
    assert mx["p2.5"] == pytest.approx(0.5)
    assert mx["median"] == pytest.approx(2.0 * gain, rel=2e-3)
    assert mx["p97.5"] == pytest.approx(3.0 * gain, rel=2e-3)
    assert gain < 0.9                                           # the test sees the filter
    with pytest.raises(ValueError, match="increasing"):
        V.filter_band({"T": np.array([1.0, 1.0])}, 0.01)


def test_the_event5_record_filtered_at_5ms_is_what_the_reference_readme_says():
    rec = reference_or_skip()
    exp = V.Experiment.load(rec)
    assert exp.T_arrival == pytest.approx(2.443, abs=1e-3)      # the summary's sensor-1 onset
    m = exp.metrics(exp.tau_T_of_s(5e-3))
    assert m["P1"].peak_raw == pytest.approx(3.044, abs=1e-3)   # the summary's raw peak
    assert m["P1"].peak == pytest.approx(2.30, abs=0.01)        # the reference README: 3.04 -> about 2.3 at 5 ms
    assert m["P2"].peak == pytest.approx(1.89, abs=0.01)
    assert m["P3"].peak == pytest.approx(1.52, abs=0.01)
    assert exp.late_peak("P4", exp.tau_T_of_s(5e-3)).value == pytest.approx(0.78, abs=0.01)


# ----------------------------------------------------------------------------- marks: pass and miss
def _marks_of(path):
    sig = V.Signals.load(path)
    exp = V.Experiment.load()
    tau = V.choose_tau(sig)
    cmp = V.report_comparison(V.compare_at_taus(sig, exp, tau, analysis.load_lobovsky_sensor2_band()))
    return V.marks(None, {}, cmp, {}), cmp


def test_a_run_that_is_the_experiment_passes_the_pressure_marks(tmp_path):
    path = experiment_as_run(tmp_path / "same" / "run.h5")
    mk, cmp = _marks_of(path)
    assert mk["p1peak"] is True and mk["p1onset"] is True and mk["P2"] is True and mk["P3"] is True
    assert abs(cmp.diff("P2")) < 0.02 and abs(cmp.diff("P1")) < 0.05
    assert mk["hydro"] is None and mk["front1.0"] is None       # not measured here


def test_a_run_with_peaks_too_high_misses_those_marks(tmp_path):
    path = experiment_as_run(tmp_path / "high" / "run.h5", factors={"P1": 2.0, "P2": 1.5})
    mk, cmp = _marks_of(path)
    assert mk["p1peak"] is False                                # 4.6 against the scaled band's top 3.4
    assert mk["P2"] is False and cmp.diff("P2") == pytest.approx(0.5, abs=0.02)
    assert mk["P3"] is True and mk["p1onset"] is True           # untouched sensors still pass
    late = experiment_as_run(tmp_path / "late" / "run.h5")
    sig = V.Signals.load(late)
    sig.T = sig.T + 0.3                                         # arrives 0.3 later than the experiment
    sig.T_arrival += 0.3
    cmp = V.compare(sig, V.Experiment.load(), 4.9e-3)
    assert V.marks(None, {}, cmp, {})["p1onset"] is False


def test_marks_of_hydro_front_and_convergence():
    y = (np.arange(30) + 0.5) * 0.01
    good = V.hydrostatic_errors(y, 1000 * 9.81 * (0.3 - y) * 1.02, 0.3, 1000, 9.81)
    bad = V.hydrostatic_errors(y, 1000 * 9.81 * (0.3 - y) * 1.05, 0.3, 1000, 9.81)
    mk = V.marks(good, {1.0: 0.05, 1.5: -0.12, 2.0: float("nan")}, None, {"P2": 0.05, "P3": -0.2, "P4": 0.0})
    assert mk["hydro"] is True and V.marks(bad, {}, None, {})["hydro"] is False
    assert (mk["front1.0"], mk["front1.5"], mk["front2.0"]) == (True, False, None)
    assert (mk["convP2"], mk["convP3"], mk["convP4"]) == (True, False, True)
    assert mk["p1peak"] is None and mk["P2"] is None           # no experiment: not judged
    assert set(mk) == set(V.MARK_NAMES) and len(mk) == 11


# ----------------------------------------------------------------------------- the ensemble
def _ensemble(tmp_path, amps=(2.0, 2.5, 3.0, 3.5)):
    T = np.arange(0, 6, 0.001)
    s = 0.3
    for k, a in enumerate(amps):
        pulse = np.exp(-0.5 * ((T - 2.8) / 0.02) ** 2)
        P = {"P1": a * pulse + (T > 2.4) * 0.1, "P2": 0.5 * a * pulse, "P3": 0.4 * a * pulse, "P4": 0.1 * a * pulse}
        wall = 0.5 * a * np.exp(-0.5 * ((T - 3.0) / s) ** 2)   # Phi = 2 F / (rho g y0^2) = 2 wall_P (area y0)
        write_run(tmp_path / "ens" / f"seed_{k}" / "run.h5", T, P, wall_P=wall,
                  numerics=f"seed = {k}\njitter = 0.05\nprecision = \"{'f64' if k == 3 else 'f32'}\"",
                  attrs={"precision": "f64" if k == 3 else "f32"})
    write_run(tmp_path / "ens" / "broken" / "run.h5", T, P, status="unstable")
    return tmp_path / "ens", np.asarray(amps)


def test_ensemble_csv_columns_and_statistics(tmp_path):
    d, amps = _ensemble(tmp_path)
    members, skipped = V.load_ensemble(d, 0.028)
    assert [p.parent.name for p in skipped] == ["broken"]       # unfinished: left out, named
    assert [m["seed"] for m in members] == [0, 1, 2, 3]
    assert [m["precision"] for m in members] == ["f32", "f32", "f32", "f64"]
    assert {m["dx_m"] for m in members} == {0.003}
    path = V.write_ensemble_csv(members, tmp_path / "out" / "ensemble.csv")
    with open(path) as f:
        rows = list(csv.DictReader(line for line in f if not line.startswith("#")))
    assert {"seed", "precision", "P1", "P2", "P3", "P4", "phi1"} <= set(rows[0])
    assert tuple(rows[0]) == V.ENSEMBLE_COLUMNS and len(rows) == 4
    # the filtered pulse of std 0.02 at tau 0.028: peak a * s / sqrt(s^2 + tau^2 / 2) (+ the 0.1 step)
    gain = 0.02 / math.sqrt(0.02 ** 2 + 0.028 ** 2 / 2)
    P1 = np.array([float(r["P1"]) for r in rows])
    np.testing.assert_allclose(P1, amps * gain + 0.1, rtol=2e-3)
    np.testing.assert_allclose([float(r["P2"]) for r in rows], 0.5 * amps * gain, rtol=2e-3)
    # phase one: the wall force, filtered at tau then smoothed at 0.1 by the detector
    phi_gain = 0.3 / math.sqrt(0.3 ** 2 + (0.028 ** 2 + 0.1 ** 2) / 2)
    np.testing.assert_allclose([float(r["phi1"]) for r in rows], amps * phi_gain, rtol=5e-3)
    st = ensemble.ensemble_stats(ensemble.read_ensemble_csv(path))
    assert st["P1"].n == 4
    assert st["P1"].mean == pytest.approx(P1.mean(), rel=1e-5)
    assert st["P1"].std == pytest.approx(P1.std(ddof=1), rel=1e-4)
    assert st["P1"].lo == pytest.approx(np.percentile(P1, 2.5), rel=1e-4)
    assert st["P1"].hi == pytest.approx(np.percentile(P1, 97.5), rel=1e-4)
    assert st["P1"].min <= st["P1"].lo < st["P1"].hi <= st["P1"].max
    empty = ensemble.stats([float("nan")])
    assert empty.n == 0 and math.isnan(empty.mean)
    with pytest.raises(FileNotFoundError):
        V.find_run_files(tmp_path / "none")


def test_relative_path_inside_beside_and_elsewhere(tmp_path, monkeypatch):
    repo = tmp_path / "checkout"
    assert ensemble.relative_path(repo / "runs" / "a" / "run.h5", repo) == "runs/a/run.h5"
    assert ensemble.relative_path(tmp_path / "runs" / "ens" / "run.h5", repo) == "../runs/ens/run.h5"
    elsewhere = Path(tmp_path.anchor, "not-beside-the-checkout", "run.h5")
    assert ensemble.relative_path(elsewhere, tmp_path / "a" / "checkout") == str(elsewhere)
    monkeypatch.chdir(repo.parent)                      # a relative path is taken from the working folder
    assert ensemble.relative_path(Path("runs") / "x.h5", repo) == "../runs/x.h5"


def test_the_ensemble_csv_names_its_runs_relative_to_the_repository(tmp_path, monkeypatch):
    d, _ = _ensemble(tmp_path)
    members, _ = V.load_ensemble(d, 0.028)
    assert all(Path(m["path"]).is_absolute() for m in members)
    monkeypatch.setattr(cmd, "REPO", tmp_path / "checkout")    # the runs lie beside the checkout
    path = cmd.write_ensemble(members, tmp_path / "out")
    assert path == tmp_path / "out" / cmd.ENSEMBLE_CSV
    rows = ensemble.read_ensemble_csv(path)
    assert [r["path"] for r in rows] == [f"../ens/seed_{k}/run.h5" for k in range(4)]
    assert str(tmp_path) not in path.read_text()                # no absolute path anywhere in it
    monkeypatch.setattr(cmd, "REPO", tmp_path)                   # ... inside it
    rows = ensemble.read_ensemble_csv(cmd.write_ensemble(members, tmp_path / "out"))
    assert [r["path"] for r in rows] == [f"ens/seed_{k}/run.h5" for k in range(4)]


# ----------------------------------------------------------------------------- the report from synthetic runs
class _Rec:
    """What the report reads of a taichi_sph.runs.RunRecord."""
    def __init__(self, name, path, reused):
        from taichi_sph.io.runfile import RunFile
        from taichi_sph.runs import RunRequest
        self.request = RunRequest(name, REPO / "configs" / "lobovsky_03.toml", ())
        self.path = path
        with RunFile(path) as rf:
            self.attrs = rf.attrs
        self.status, self.code_version, self.solver_digest = self.attrs["status"], "v1", "abc"
        self.reused, self.message, self.same_code = reused, "", reused


def _hydro_run(path, factor=1.0):
    T = np.arange(0, 2, 0.01)
    y = np.array([0.05, 0.15, 0.25])
    P = np.ones((T.size, 1)) * (Y0 - y)[None, :] / Y0 * factor
    write_run(path, T, {}, attrs={"column_height": Y0})
    from taichi_sph.io.runfile import RunFile  # rewrite the array with the hydrostatic profile
    import h5py
    with h5py.File(path, "r+") as f:
        f["sensors/pressure"][:, 4:7] = (P * RHO0 * G * Y0).astype("f4")
    with RunFile(path) as rf:
        assert rf.n_samples == T.size
    return path


def test_the_report_from_synthetic_runs_states_code_reuse_and_like_with_like(tmp_path):
    fine = experiment_as_run(tmp_path / "fine" / "run.h5")
    coarse = experiment_as_run(tmp_path / "coarse" / "run.h5", factors={"P2": 1.05, "P3": 1.3, "P4": 1.0})
    hyd = _hydro_run(tmp_path / "hyd" / "run.h5")
    hyd_u = _hydro_run(tmp_path / "hydu" / "run.h5", 0.97)
    ens, _ = _ensemble(tmp_path)
    inp = lambda k, p: V.RunInput(k, k, p)   # noqa: E731
    d = metrics.analyse(hyd, hyd_u, [inp("coarse", coarse), inp("fine", fine)], inp("l06", fine), inp("c0", coarse),
                  "coarse", ensemble_dir=ens, log=lambda *a: None)
    assert d.marks["p1peak"] and d.marks["P2"] and d.marks["convP2"] and d.marks["convP3"] is False
    assert d.marks["hydro"] is True
    recs = [_Rec(k, p, reused=(k != "fine")) for k, p in
            (("hyd", hyd), ("hydu", hyd_u), ("coarse", coarse), ("fine", fine), ("c0", coarse), ("l06", fine))]
    out = tmp_path / "report"
    out.mkdir()
    (out / "configurations.png").write_bytes(b"another report's figure")    # kept: not this report's
    (out / "gauges.png").write_bytes(b"a stale figure of this report's")      # removed: no gauges this time
    path = report.write_report(d, recs, out, quick=True, command="test", commit="x", ensemble_dir=ens,
                               ensemble_csv=out / "ensemble.csv", log=lambda *a: None)
    text = path.read_text()
    for heading in ("## Summary", "## The runs", "## Like with like", "## The time filter", "## 5. The ensemble",
                    "**Where SPH over-predicts**", "raw against raw", "The limits of this comparison"):
        assert heading in text, heading
    assert "reused" in text and "computed now" in text and "v1; digest abc" in text
    assert "**not today's**" in text                              # the computed-now one reads as other code
    assert "P3 convergence" in text and "1 missed" in text       # the one deliberate miss, named
    summary = text.split("## The runs")[0]
    assert summary.count("**pass**") + summary.count("**MISS**") == sum(v is not None for v in d.marks.values())
    for png in ("like_with_like.png", "ensemble.png", "pressures_h300.png", "tau_sensitivity.png"):
        assert (out / png).is_file() and f"]({png})" in text
    assert (out / "configurations.png").read_bytes() == b"another report's figure"
    assert not (out / "gauges.png").exists() and "(gauges.png)" not in text


# ----------------------------------------------------------------------------- the command
def test_plans_resolve_and_the_full_plan_reuses_the_default_run():
    full = validation_plan.full_plan()
    assert [q.name for q in full.requests][-1] == "lobovsky_06"          # the dearest run last
    assert full.conv[-1].overrides == ()                                 # -> also runs/lobovsky_03/
    dx = [q.scene().numerics.dx for q in full.conv]
    assert dx == [0.006, 0.004, 0.003]
    assert [full.labels[q.name] for q in full.conv] == ["100 x 50", "150 x 75", "200 x 100"]
    assert full.hydro_raw.scene().sensors.hydrostatic_correction is False
    assert full.c0x2.scene().numerics.sound_speed_factor == 2 * full.conv[0].scene().numerics.sound_speed_factor
    assert validation_plan.full_plan(0.004).l06.scene().numerics.dx == 0.004
    quick = validation_plan.quick_plan()
    for q in quick.requests:
        q.scene()                                                        # every override is valid
        assert q.name in quick.labels
    assert len({q.name for q in quick.requests}) == len(quick.requests)


def test_options_defaults_write_nothing_into_renders(tmp_path, capsys):
    a = cmd.build_parser().parse_args([])
    assert a.out is None and a.rerun_unstable is True and a.reuse == "same-code" and a.ensemble is None
    assert cmd.build_parser().parse_args(["--no-rerun-unstable"]).rerun_unstable is False
    assert cmd.build_parser().parse_args(["--rerun-unstable"]).rerun_unstable is True   # the old flag still works
    renders = REPO / "renders" / "validation" / "REPORT.md"
    before = renders.stat().st_mtime if renders.exists() else None
    assert cmd.main(["--quick", "--report-only", "--runs", str(tmp_path / "runs")]) == 2   # nothing there
    assert "no usable run" in capsys.readouterr().err
    assert cmd.main(["--quick", "--ensemble", str(tmp_path / "nope")]) == 2
    assert cmd.main(["--quick", "--tau", "-1"]) == 2
    assert (renders.stat().st_mtime if renders.exists() else None) == before
    assert not (tmp_path / "runs" / "report").exists()


# ----------------------------------------------------------------------------- end to end
@pytest.mark.slow
def test_validate_quick_end_to_end(tmp_path):
    runs = tmp_path / "runs"
    env = dict(os.environ, MPLBACKEND="Agg", TI_SKIP_VERSION_CHECK="ON")
    base = [sys.executable, str(REPO / "tools" / "validate.py"), "--quick", "--arch", "cpu",
            "--runs", str(runs)]
    r = subprocess.run(base, cwd=REPO, env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    out = runs / cmd.REPORT_SUBDIR                                # the default: under the runs, not renders/
    report_md = (out / "REPORT.md").read_text()
    for heading in ("## Summary", "## The runs", "## Like with like", "## The time filter", "## 1. Hydrostatic",
                    "## 2. Convergence", "## 3. Surge front", "## 4. Wall pressures", "## 5. The ensemble",
                    "## The sound-speed check", "## Causes of the misses", "QUICK"):
        assert heading in report_md, heading
    pngs = sorted(p.name for p in out.glob("*.png"))
    assert pngs == sorted(["hydrostatic.png", "convergence.png", "surge_front.png", "pressures_h300.png",
                           "pressures_h600.png", "tau_sensitivity.png", "like_with_like.png", "sound_speed.png",
                           "wall_force.png", "gauges.png"])
    for p in out.glob("*.png"):
        assert 2_000 < p.stat().st_size < 150_000, p
        assert f"]({p.name})" in report_md
    summary = report_md.split("## The runs")[0]
    assert summary.count("**pass**") + summary.count("**MISS**") == 11
    assert report_md.count("computed now") == len(validation_plan.quick_plan().requests)
    # a second call reuses every run (same scenes, same solver_digest) and only redraws the report
    out2 = tmp_path / "again"
    r2 = subprocess.run(base + ["--out", str(out2)], cwd=REPO, env=env, capture_output=True, text=True, timeout=300)
    assert r2.returncode == 0, r2.stderr[-3000:]
    assert r2.stderr.count("reusing") == len(validation_plan.quick_plan().requests)    # the notes: on stderr
    assert "computing" not in r2.stderr
    assert (out2 / "REPORT.md").read_text().count("| reused |") == len(validation_plan.quick_plan().requests)
