"""tools/benchmark.py end to end on a coarse scene (its figures, never its timings)."""
import json
import subprocess
import sys

import pytest

from conftest import CONFIGS, REPO

SCENE = ["--set", "numerics.dx=0.03", "--set", "time.t_end=0.06", "--set", "output.frame_interval=0.02"]


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench") / "run"
    res = subprocess.run([sys.executable, "-m", "taichi_sph.simulate", str(CONFIGS / "lobovsky_03.toml"),
                          "--out", str(out), "--no-progress", *SCENE],
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stderr[-2000:]
    return out / "run.h5"


def _bench(*args):
    res = subprocess.run([sys.executable, str(REPO / "tools" / "benchmark.py"), "--config",
                          str(CONFIGS / "lobovsky_03.toml"), "--steps", "20", "--json", "/dev/stdout",
                          *SCENE, *args], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr[-2000:]
    out = res.stdout
    return json.loads(out[out.index("{"):out.rindex("}") + 1])


def test_benchmark_reports_every_figure_from_a_frame_in_motion(small_run):
    r = _bench("--from-run", str(small_run), "--at", "0.04")
    assert r["start_time_s"] == pytest.approx(0.04, abs=0.011)
    assert r["n_fluid"] > 0 and r["n_wall"] > 0 and r["mean_neighbours"] > 15
    assert r["stable"] and r["graphs"] and r["threads"] == 2      # the benchmark's documented default
    assert not r["multistep"] and r["steps_per_launch"] == 1       # too small to share a launch
    assert r["blocks"] == {"stream": 2048, "pairs": 512}           # loops.loop_blocks on the CPU
    assert r["steps"] == 20 and len(r["chunk_step_ms"]) == 5
    assert sum(r["kernel_share"].values()) == pytest.approx(1.0)
    assert set(r["kernel_share"]) >= {"neighbour grid", "wall extrapolation", "rates", "integrator",
                                      "sensors", "shepard"}
    assert 0 <= r["sorts"] <= 20
    assert r["fluid_particle_steps_per_s"] == pytest.approx(r["n_fluid"] / (r["step_ms"] / 1e3))
    assert r["host_steal"] is None or 0.0 <= r["host_steal"] <= 1.0


def test_the_hosts_steal_is_its_share_of_the_machines_cpu_time():
    from taichi_sph.host import cpu_ticks, steal_share
    before = cpu_ticks("cpu  100 0 20 800 0 0 0 80 0 0\ncpu0 50 0 10 400 0 0 0 40 0 0\n")
    after = cpu_ticks("cpu  400 0 40 1300 0 0 0 260 0 0\n")
    assert before == [100, 0, 20, 800, 0, 0, 0, 80, 0, 0]
    assert steal_share(before, after) == pytest.approx(180 / 1000)   # 300 + 20 + 500 + 180 ticks
    assert cpu_ticks("intr 1 2 3\n") is None and steal_share(None, after) is None


def test_benchmark_without_skin_sorts_every_step_in_the_blocks_asked_for():
    r = _bench("--skin", "0", "--no-graphs", "--blocks", "5/3", "--one-step-launches")
    assert r["sorts"] == 20 and not r["graphs"] and r["skin_h"] == 0 and not r["multistep"]
    assert r["blocks"] == {"stream": 5, "pairs": 3} and r["stable"]


@pytest.mark.slow
def test_stability_tool_quick_writes_its_report(tmp_path):
    """tools/stability.py --quick: every item's runs, paper and fix, and the report's tables."""
    res = subprocess.run([sys.executable, str(REPO / "tools" / "stability.py"), "--quick", "--only", "cling", "cfl",
                          "--runs", str(tmp_path / "runs"), "--out", str(tmp_path / "out")],
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stderr[-2000:]
    report = (tmp_path / "out" / "REPORT.md").read_text()
    assert "## clinging" in report and "clinging particles per frame over T = 2-4" in report
    assert "## The largest stable CFL number" in report and "every violent case finishes up to CFL" in report
    rows = (tmp_path / "out" / "stability.csv").read_text().splitlines()
    assert rows[0].startswith("item,case,scheme,status") and len(rows) == 1 + 2 + 2 * 2


def test_bench_table_rows_and_repeat_ranges(tmp_path):
    """tools/bench_table.py: one row per label, the range over a label's repeats, CPU use from CPU over wall."""
    def result(step_ms, cpu_ms, name):
        r = {"n_fluid": 20000, "n_wall": 4029, "mean_neighbours": 25.0, "step_ms": step_ms,
             "mean_step_ms": step_ms, "cpu_ms_per_step": cpu_ms,
             "fluid_particle_steps_per_s": 20000 / (step_ms * 1e-3),
             "pair_interactions_per_s": 25 * 20000 / (step_ms * 1e-3)}
        (tmp_path / name).write_text(json.dumps(r))
        return f"{tmp_path / name}"
    a1, a2, b = result(4.0, 8.0, "a1.json"), result(5.0, 9.0, "a2.json"), result(2.0, 3.8, "b.json")
    res = subprocess.run([sys.executable, str(REPO / "tools" / "bench_table.py"), f"old={a1}", f"old={a2}",
                          f"new={b}", "--out", str(tmp_path / "t.md")], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    rows = (tmp_path / "t.md").read_text().splitlines()
    assert len(rows) == 4
    assert rows[2].startswith("| old (2 repeats) | 20000 + 4029 | 25.0 | 4.00-5.00 | 8.00-9.00 | 180-200 % | 4.00-5.00 M")
    assert rows[3].startswith("| new | 20000 + 4029 | 25.0 | 2.00 | 3.80 | 190 % | 10.00 M | 250 M |")
