"""The speed-for-accuracy trade (taichi_sph.workflows.tradeoff): its experimental reference is the
experiment filtered as the SPH (like with like), its CSV keeps its columns, and ``--quick`` runs
end to end on two coarse runs."""
import csv
import math
import subprocess
import sys
from pathlib import Path

import pytest

from taichi_sph import analysis
from taichi_sph.analysis.validation import Experiment
from taichi_sph.workflows.tradeoff import metrics, report
from taichi_sph.workflows.tradeoff.plan import quick_plan

REPO = Path(__file__).resolve().parents[1]
Y0, G = 0.3, 9.81


def tau_s_of(tau_T: float, y0: float = Y0) -> float:
    return tau_T * math.sqrt(y0 / G)


@pytest.fixture(scope="module")
def exp():
    try:
        return Experiment.load()
    except FileNotFoundError as exc:
        pytest.skip(f"reference data not available: {exc}")


def test_the_experimental_reference_is_filtered_at_the_sph_tau(exp):
    ref = metrics.experiment(tau_s_of(0.027), exp)
    # the committed report's values, filtered alike at tau_T = 0.027 (tau = 4.7 ms)
    assert ref.values["P1"] == pytest.approx(2.37, abs=0.01)
    assert ref.values["P2"] == pytest.approx(1.89, abs=0.01)
    assert ref.values["P3"] == pytest.approx(1.52, abs=0.01)
    assert ref.tau_T == pytest.approx(0.027)                    # y0 = H = 0.3 m: the same T
    assert ref.values["P1"] < 3.11 - 0.5                         # not the raw median
    assert ref.raw["P1"] == pytest.approx(3.11)
    assert ref.raw["P2"] == pytest.approx(1.95, abs=0.01) and ref.raw["P3"] == pytest.approx(1.54, abs=0.01)
    assert ref.values["X(1.5)"] == ref.raw["X(1.5)"] == analysis.LOBOVSKY_TABLE1[1.5]   # positions: not filtered
    assert ref.s1_ratio == pytest.approx(ref.values["P1"] / 3.11)
    # a longer tau lowers the sharp sensor-1 spike further; no filter gives the raw values
    assert metrics.experiment(tau_s_of(0.05), exp).values["P1"] < ref.values["P1"]
    assert metrics.experiment(0.0, exp).values["P1"] == pytest.approx(3.11, rel=1e-6)


#: Two rows of the committed tradeoff.csv (the SPH's filtered peaks and front, tau_T = 0.027),
#: their error against the raw experiment as the CSV has it, and like with like as the committed
#: REPORT.md recomputed it.
ROWS = {
    "100 x 50, f32, CFL 0.25": ({"P1": 3.5041286612899176, "P2": 2.9936312868455928, "P3": 1.4119598769183808,
                                 "X(1)": 0.9077008961108196, "X(1.5)": 1.6775433257775412,
                                 "X(2)": 2.5281744189938378}, 0.1492185839885337, 0.214),
    "200 x 100, f32, CFL 0.25": ({"P1": 3.438341100537102, "P2": 1.918082221234498, "P3": 1.369180115122725,
                                  "X(1)": 0.9245704236065911, "X(1.5)": 1.6951677637060079,
                                  "X(2)": 2.5624384969243477}, 0.0712624266343432, 0.126),
}


@pytest.mark.parametrize("label", list(ROWS))
def test_the_error_against_the_experiment_is_the_reports_like_with_like(exp, label):
    sph, raw_err, alike_err = ROWS[label]
    ref = metrics.experiment(tau_s_of(0.027), exp)
    assert metrics.mean_abs_rel(sph, ref.raw, metrics.EXP_KEYS) == pytest.approx(raw_err, abs=2e-3)
    assert metrics.mean_abs_rel(sph, ref.values, metrics.EXP_KEYS) == pytest.approx(alike_err, abs=2e-3)


def test_the_csv_keeps_the_committed_columns():
    with open(REPO / "renders" / "tradeoff" / "tradeoff.csv", newline="") as fh:
        committed = next(csv.reader(fh))
    assert tuple(report.COLUMNS[:len(committed)]) == tuple(committed)
    assert report.COLUMNS[-3:] == ("code_version", "solver_digest", "reused")


def test_quick_end_to_end(tmp_path, exp):
    out = tmp_path / "out"
    cmd = [sys.executable, str(REPO / "tools" / "tradeoff.py"), "--quick", "--runs", str(tmp_path / "runs"),
           "--out", str(out), "--bench-steps", "0"]
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO, timeout=300)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    assert (out / "tradeoff.png").stat().st_size > 1000
    with open(out / "tradeoff.csv", newline="") as fh:
        rdr = csv.DictReader(fh)
        assert tuple(rdr.fieldnames) == report.COLUMNS
        rows = list(rdr)
    assert [r["label"] for r in rows] == [s.label for s in quick_plan()]
    assert rows[-1]["status"].startswith("refused:") and rows[-1]["P1"] == ""
    tau_T = analysis.DEFAULT_TAU_T
    ref = metrics.experiment(tau_s_of(tau_T), exp)
    for row in rows[:-1]:
        assert row["status"] == "finished"
        sph = {k: float(row[k]) for k in metrics.FINE_KEYS}
        assert all(math.isfinite(v) for v in sph.values()), row
        # the CSV's error is against the experiment filtered alike, not the raw one
        assert float(row["err_vs_experiment"]) == pytest.approx(metrics.mean_abs_rel(sph, ref.values, metrics.EXP_KEYS))
        assert float(row["err_vs_experiment"]) != pytest.approx(metrics.mean_abs_rel(sph, ref.raw, metrics.EXP_KEYS))
    assert float(rows[1]["err_vs_finest"]) == 0.0 and float(rows[0]["err_vs_finest"]) > 0
    md = (out / "REPORT.md").read_text()
    assert "smoke test" in md and f"tau_T = {tau_T:.3f}" in md
    assert f"P1 {ref.values['P1']:.2f} (the median peak of the 100 repetitions, 3.11 raw" in md
    assert md.count("| finished |") == 2 and "| refused:" in md
