"""tools/compare_dualsphysics.py without DualSPHysics: the CPU accounting of a child process,
the ratios, the table, the parsers of the peer's output and the reuse of kept results."""
import importlib.util
import json
import math
import subprocess
import sys
import textwrap
import time

import pytest

from conftest import REPO

spec = importlib.util.spec_from_file_location("compare_dualsphysics", REPO / "tools" / "compare_dualsphysics.py")
cmp = importlib.util.module_from_spec(spec)
sys.modules[spec.name] = cmp
spec.loader.exec_module(cmp)

SLEEP_S = 0.3
BURN_S = 0.3          # CPU seconds each burner spends (its own process time, whatever the load)
TICK_SLACK_S = 0.05   # /proc/stat counts in clock ticks (10 ms), per core: a few ticks of round-off
# A child that sleeps, then burns BURN_S of CPU and prints the CPU time it spent itself.
BURNER = ("import time; time.sleep({s}); t0 = time.process_time()\n"
          "while time.process_time() - t0 < {b}: pass\n"
          "print(time.process_time())").format(s=SLEEP_S, b=BURN_S)


def _reported(log):
    return [float(x) for x in log.read_text().split()]


def test_child_cpu_time_is_the_childs_own(tmp_path):
    log = tmp_path / "burn.log"
    use = cmp.run_measured([sys.executable, "-c", BURNER], log=log)
    (own,) = _reported(log)
    assert use.returncode == 0
    assert use.wall_s >= SLEEP_S + BURN_S * 0.99
    assert use.cpu_s == pytest.approx(own, rel=0.1, abs=0.08)   # + the interpreter's start-up
    # the machine was busy at least while the child burned (/proc/stat counts in ticks)
    assert use.machine_busy_s >= use.cpu_s - TICK_SLACK_S
    assert math.isfinite(use.others_percent)
    assert 0.0 <= use.steal <= 1.0                  # the hypervisor's share meanwhile (Linux)


def test_the_machine_and_steal_counters_are_the_difference_over_the_childs_run(monkeypatch):
    """A fake /proc/stat pair: run_measured reports what the machine did between its two reads."""
    busy = iter([100.0, 103.5])
    ticks = iter([[10, 0, 10, 80, 0, 0, 0, 0], [20, 0, 20, 140, 0, 0, 0, 20]])   # 20 of 100 ticks stolen
    monkeypatch.setattr(cmp, "machine_busy_s", lambda: next(busy))
    monkeypatch.setattr(cmp, "cpu_ticks", lambda text=None: next(ticks))
    use = cmp.run_measured([sys.executable, "-c", "pass"])
    assert use.machine_busy_s == pytest.approx(3.5)
    assert use.steal == pytest.approx(0.2)


def test_grandchildren_count_and_this_process_does_not(tmp_path):
    t0 = time.process_time()
    while time.process_time() - t0 < BURN_S:     # this process burns too: it must not be counted
        pass
    log = tmp_path / "burn.log"
    script = tmp_path / "burn.py"
    script.write_text(BURNER)
    use = cmp.run_measured(["sh", "-c", f'"{sys.executable}" "{script}"; "{sys.executable}" "{script}"'], log=log)
    reported = _reported(log)
    assert len(reported) == 2
    assert use.cpu_s == pytest.approx(sum(reported), rel=0.1, abs=0.15)
    assert use.wall_s >= 2 * (SLEEP_S + BURN_S) * 0.99


def test_a_sleeping_child_uses_no_cpu_and_its_exit_code_comes_back():
    use = cmp.run_measured([sys.executable, "-c", "import sys, time; time.sleep(0.5); sys.exit(3)"])
    assert use.returncode == 3
    assert use.wall_s >= 0.5
    assert use.cpu_percent < 30      # the interpreter's start-up only


def test_machine_busy_time_and_what_others_used():
    busy, total = cmp.parse_proc_stat("cpu  100 20 30 400 50 6 7 8 0 0\ncpu0 1 2 3 4 5 6 7 8 0 0\n")
    assert (busy, total) == (100 + 20 + 30 + 6 + 7 + 8, 621)      # idle and iowait are not busy
    with pytest.raises(ValueError, match="cpu"):
        cmp.parse_proc_stat("intr 1 2 3\n")
    use = cmp.ChildUsage(returncode=0, wall_s=10.0, user_s=15.0, sys_s=1.0, machine_busy_s=18.0)
    assert use.others_percent == pytest.approx(20.0)
    assert math.isnan(cmp.ChildUsage(0, 10.0, 1.0, 0.0).others_percent)
    assert cmp.ChildUsage(0, 10.0, 15.0, 1.0, machine_busy_s=15.9).others_percent == 0.0   # tick round-off
    assert cmp.ChildUsage(0, wall_s=4.0, user_s=1.5, sys_s=0.5).cpu_percent == pytest.approx(50.0)
    assert math.isnan(cmp.ChildUsage(0, wall_s=0.0, user_s=1.0, sys_s=0.0).cpu_percent)
    b0, t0 = cmp.machine_busy_s(), time.process_time()
    while time.process_time() - t0 < BURN_S:     # a busy loop: the machine's busy time grows by as much
        pass
    assert cmp.machine_busy_s() - b0 >= BURN_S - TICK_SLACK_S


def _run(code, steps, loop, n_fluid=20000, window=0.6, dx=0.003, threads=2, fronts=(), others=1.0,
         steal=float("nan")):
    return cmp.CodeRun(code=code, version="v", threads=threads, window_s=window, dx=dx, n_fluid=n_fluid,
                       steps=steps, loop_wall_s=loop, process_wall_s=loop + 2.0, cpu_s=1.5 * (loop + 2.0),
                       started="2025-01-01 00:00:00 UTC", load_before=0.1, others_percent=others,
                       host_steal_percent=steal,
                       fronts=list(fronts))


def _cells(text, code):
    """The cells of ``code``'s row of the Markdown table, by column header."""
    lines = text.splitlines()
    head = next(ln for ln in lines if ln.startswith("| code |"))
    row = next(ln for ln in lines if ln.startswith(f"| {code} |"))
    return dict(zip([c.strip() for c in head.split("|")[1:-1]], [c.strip() for c in row.split("|")[1:-1]]))


# a measured side-by-side (renders/benchmark/REPORT.md): DualSPHysics 25 662 steps in 209 s, taichi_sph 19 409 steps in 125 s
DSPH = _run("DualSPHysics", 25662, 209.0)
TSPH = _run("taichi_sph", 19409, 125.0)


def test_ratios_of_issue_13():
    assert DSPH.fluid_particle_steps_per_s == pytest.approx(20000 * 25662 / 209.0)
    q = cmp.ratios(TSPH, DSPH)
    assert q["steps_rate"] == pytest.approx((19409 / 125.0) / (25662 / 209.0))   # 1.26
    assert q["wall_time"] == pytest.approx(209.0 / 125.0)                         # 1.67
    assert q["comparable"]
    assert TSPH.cpu_percent == pytest.approx(150.0)
    assert not cmp.ratios(TSPH, _run("DualSPHysics", 25662, 209.0, window=0.05))["comparable"]
    assert math.isnan(cmp.ratios(TSPH, None)["wall_time"])


def test_table_rows_ratios_and_caution():
    machine = {"cores": 2, "cpu_model": "Some CPU", "os": "Linux", "python": "3.11"}
    text = cmp.markdown(cmp.report({"DualSPHysics": DSPH, "taichi_sph": TSPH}, window_s=0.6,
                                   machine=machine, date="today"))
    assert cmp.CAUTION in text and "2 cores, Some CPU" in text and "today" in text
    rows = {line.split("|")[1].strip(): line for line in text.splitlines() if line.startswith("| ")}
    assert "25,662" in rows["DualSPHysics"] and "209.0 s" in rows["DualSPHysics"]
    assert "2.46 M" in rows["DualSPHysics"] and "3.11 M" in rows["taichi_sph"]
    assert "150 %" in rows["taichi_sph"]
    assert "**1.26**" in text and "**1.67**" in text
    assert "NOT comparable" not in text and "DISTURBED" not in text
    busy = cmp.markdown(cmp.report({"DualSPHysics": DSPH, "taichi_sph": _run("taichi_sph", 19409, 125.0, others=40)},
                                   window_s=0.6, machine=machine, date="today"))
    assert "DISTURBED" in busy and "run of taichi_sph" in busy and "| 40 % |" in busy
    assert "| host steal |" in text and _cells(text, "taichi_sph")["host steal"] == "n/a"    # steal unknown
    stolen = cmp.markdown(cmp.report({"DualSPHysics": DSPH,
                                      "taichi_sph": _run("taichi_sph", 19409, 125.0, steal=13.4)},
                                     window_s=0.6, machine=machine, date="today"))
    assert _cells(stolen, "taichi_sph")["host steal"] == "13.4 %"
    alone = cmp.markdown(cmp.report({"DualSPHysics": None, "taichi_sph": TSPH}, window_s=0.6,
                                    machine=machine, date="today"))
    assert "| DualSPHysics | not run |" in alone and "**n/a**" in alone


def test_fronts_at_the_output_times_nearest_to_the_compared_ones():
    frames = [[k * 0.01, 0.6 + k * 0.003, 0.6 + k * 0.0029] for k in range(61)]
    parts = [[k * 0.01 + 2e-5, 0.6 + k * 0.0031] for k in range(61)]     # PARTs come a step late
    rows = cmp.front_rows(_run("taichi_sph", 1, 1.0, fronts=frames), _run("DualSPHysics", 1, 1.0, fronts=parts),
                          window_s=0.6)
    # T = 0.5, 1, 1.5, 2 are t = 0.0875, 0.1749, 0.2624, 0.3499 s; then the window's end
    assert [r["t_s"] for r in rows] == pytest.approx([0.09, 0.17, 0.26, 0.35, 0.6])
    assert rows[1]["T"] == pytest.approx(0.17 / math.sqrt(cmp.COLUMN_HEIGHT / cmp.GRAVITY))
    first = rows[0]
    assert first["X_max_taichi_sph"] == pytest.approx(9 * 0.003 / cmp.COLUMN_HEIGHT)
    assert first["X_max_dualsphysics"] == pytest.approx(9 * 0.0031 / cmp.COLUMN_HEIGHT)
    assert first["X_front_taichi_sph"] == pytest.approx(9 * 0.0029 / cmp.COLUMN_HEIGHT)
    ended = cmp.front_rows(_run("taichi_sph", 1, 1.0, fronts=frames[:6]),      # outputs to 0.05 s only
                           _run("DualSPHysics", 1, 1.0, fronts=parts), window_s=0.6)
    assert len(ended) == 5 and all(r["X_max_taichi_sph"] is None for r in ended)
    short = cmp.front_rows(None, _run("DualSPHysics", 1, 1.0, fronts=parts[:6]), window_s=0.05)
    assert [r["t_s"] for r in short] == [0.05] and short[0]["X_max_taichi_sph"] is None


def test_parsers_of_the_peer_output():
    log = ("== solver exit code: 0\n"
           "SUMMARY dp=0.003 threads=2 TimeMax=0.6 steps=25662 particles=20938 excluded=0 "
           "solver_sim_runtime_s=208.4 wall_s=209.52 rc=0\n")
    s = cmp.parse_summary(log)
    assert s["steps"] == "25662" and s["solver_sim_runtime_s"] == "208.4" and s["particles"] == "20938"
    with pytest.raises(cmp.CompareError, match="SUMMARY"):
        cmp.parse_summary("no summary here")
    pi = ("#part time npok nfluid front_x max_fluid_z max_vel rho_fluid_min rho_fluid_max\n"
          "0000 0.000000 20938 20000 0.60000 0.30000 0.0000 1000.000 1002.950\n"
          "0001 0.010025 20938 20000 0.60120 0.30000 0.1000 999.900 1003.000\n")
    assert cmp.parse_partinfo(pi) == [[0.0, 0.6], [0.010025, 0.6012]]
    with pytest.raises(cmp.CompareError, match="partinfo"):
        cmp.parse_partinfo("0001 0.01 20938\n")


def test_rerun_with_both_skipped_reuses_the_kept_results(tmp_path, capsys):
    work = tmp_path / "work"
    work.mkdir()
    (work / "dualsphysics.json").write_text(json.dumps(DSPH.to_json()))
    (work / "taichi_sph.json").write_text(json.dumps(TSPH.to_json()))
    md, js = tmp_path / "cmp.md", tmp_path / "cmp.json"
    rc = cmp.main(["--skip-dualsphysics", "--skip-taichi", "--workdir", str(work),
                   "--out", str(md), "--out", str(js)])
    assert rc == 0
    printed = capsys.readouterr().out
    assert md.read_text() == printed and "**1.67**" in printed and "reused from" in printed
    rep = json.loads(js.read_text())
    assert rep["ratios"]["wall_time"] == pytest.approx(209.0 / 125.0)
    assert rep["runs"]["taichi_sph"]["steps"] == 19409


def test_bad_options_are_refused():
    for argv in (["--out", "table.txt"], ["--window", "0"], ["--threads", "-1"], ["--dx", "x"]):
        with pytest.raises(SystemExit):
            cmp.parse_args(argv)


# ----------------------------------------------------------------------------- peak memory
# A child that holds about 200 MiB (written, so resident) and exits.
HOG_MIB = 200
HOG = f"import time; b = b'x' * ({HOG_MIB} << 20); time.sleep(0.05)"


def test_peak_memory_is_the_childs_largest_resident_set_grandchildren_included(tmp_path):
    """Measured from a small process, as the tool runs (a child's resident set counts what it
    shared with its parent before exec, so a test worker with Taichi loaded would inflate it)."""
    script = tmp_path / "hog.py"
    script.write_text(HOG)
    probe = tmp_path / "probe.py"
    probe.write_text(textwrap.dedent(f"""
        import json, sys
        sys.path.insert(0, {str(REPO / "tools")!r})
        import compare_dualsphysics as cmp
        runs = [[sys.executable, "-c", "pass"], [sys.executable, {str(script)!r}],
                ["sh", "-c", '"{{}}" "{{}}"'.format(sys.executable, {str(script)!r})]]
        print(json.dumps([cmp.run_measured(c).peak_rss_mib for c in runs]))
    """))
    res = subprocess.run([sys.executable, str(probe)], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    small, big, nested = json.loads(res.stdout.strip().splitlines()[-1])
    assert 1 < small < 100                                 # an interpreter's start-up
    assert HOG_MIB <= big < HOG_MIB + 100
    assert HOG_MIB <= nested < HOG_MIB + 100               # the shell stays small; its child counts


def test_peak_memory_in_the_table_and_unknown_for_an_older_kept_result():
    machine = {"cores": 2, "cpu_model": "Some CPU", "os": "Linux", "python": "3.11"}
    heavy = _run("taichi_sph", 19409, 125.0)
    heavy.peak_rss_mib = 1536.4
    old = {k: v for k, v in DSPH.to_json().items() if k not in ("peak_rss_mib", "dimensions")}
    kept = cmp.CodeRun.from_json(old)
    assert math.isnan(kept.peak_rss_mib) and kept.dimensions == 2
    text = cmp.markdown(cmp.report({"DualSPHysics": kept, "taichi_sph": heavy}, window_s=0.6,
                                   machine=machine, date="today"))
    assert _cells(text, "taichi_sph")["peak memory"] == "1,536 MiB"
    assert _cells(text, "DualSPHysics")["peak memory"] == "n/a"


# ----------------------------------------------------------------------------- --dimensions
def test_dimensions_choose_the_scene_the_spacing_and_the_work_directory():
    two = cmp.parse_args([])
    assert (two.dimensions, two.dx, two.config, two.workdir) == (2, 0.003, cmp.CONFIG, cmp.DSPH_ROOT / "compare")
    three = cmp.parse_args(["--dimensions", "3"])
    assert three.dimensions == 3 and three.dx == 0.01
    assert three.config == cmp.REPO / "configs" / "lobovsky_03_3d.toml" and three.config.exists()
    assert three.workdir == cmp.DSPH_ROOT / "compare3d"
    given = cmp.parse_args(["--dimensions", "3", "--dx", "0.03", "--config", "x.toml", "--workdir", "w"])
    assert (given.dx, str(given.config), str(given.workdir)) == (0.03, "x.toml", "w")
    assert cmp.parse_args(["--dx", "0.005"]).dx == 0.005
    for argv in (["--dimensions", "1"], ["--dimensions", "4"], ["--dimensions", "three"]):
        with pytest.raises(SystemExit):
            cmp.parse_args(argv)


def test_both_codes_write_output_at_the_same_interval_in_3d(tmp_path):
    args = cmp.parse_args(["--dimensions", "3", "--dx", "0.02", "--window", "0.3", "--threads", "2"])
    d = [str(c) for c in cmp.dsph_command(args, tmp_path / "d")]
    assert d[:2] == ["bash", str(cmp.RUN_3D)] and cmp.RUN_3D.exists()
    assert [float(v) for v in d[2:4]] == [0.02, 0.3] and d[4] == "2" and d[5] == str(tmp_path / "d")
    t = [str(c) for c in cmp.taichi_command(args, tmp_path / "t")]
    sets = dict(t[k + 1].split("=", 1) for k, c in enumerate(t) if c == "--set")
    assert t[3] == str(cmp.CONFIG_3D)
    assert float(sets["numerics.dx"]) == 0.02 and float(sets["time.t_end"]) == 0.3
    assert float(sets["output.frame_interval"]) == float(d[6]) == cmp.OUTPUT_INTERVAL_S   # TOUT
    two = cmp.parse_args([])
    assert str(cmp.dsph_command(two, tmp_path)[1]) == str(two.peer / "run.sh")


def test_runs_in_different_dimensions_are_not_comparable():
    three = _run("DualSPHysics", 25662, 209.0)
    three.dimensions = 3
    assert not cmp.ratios(TSPH, three)["comparable"]
    assert cmp.ratios(TSPH, DSPH)["comparable"]


def test_the_json_of_a_3d_comparison(tmp_path, monkeypatch, capsys):
    """``--dimensions 3 --dx 0.01 --window 0.3 --out FILE.json``: both codes run (here fakes that
    check what they are asked), and FILE.json has the shape outside scripts read."""
    seen = {}

    def fake(code, steps, loop, n_fluid):
        def run(args, workdir):
            seen[code] = (args.dimensions, args.dx, args.window, args.threads, args.config)
            r = _run(code, steps, loop, n_fluid=n_fluid, window=args.window, dx=args.dx,
                     fronts=[[0.0, 0.6], [0.01, 0.6003]])
            r.dimensions, r.peak_rss_mib = args.dimensions, 321.0
            return r
        return run

    monkeypatch.setattr(cmp, "run_dualsphysics", fake("DualSPHysics", 5000, 60.0, 27000))
    monkeypatch.setattr(cmp, "run_taichi", fake("taichi_sph", 4000, 40.0, 27000))
    out = tmp_path / "cmp3d.json"
    rc = cmp.main(["--dimensions", "3", "--dx", "0.01", "--window", "0.3", "--out", str(out),
                   "--workdir", str(tmp_path / "work")])
    assert rc == 0
    assert seen == {c: (3, 0.01, 0.3, 2, cmp.CONFIG_3D) for c in ("DualSPHysics", "taichi_sph")}
    rep = json.loads(out.read_text())
    assert rep["dimensions"] == 3 and rep["scene"] == "lobovsky_03_3d" and rep["window_s"] == 0.3
    assert set(rep["runs"]) == {"DualSPHysics", "taichi_sph"}
    for code, steps in (("DualSPHysics", 5000), ("taichi_sph", 4000)):
        r = rep["runs"][code]
        assert {"n_fluid", "steps", "loop_wall_s", "cpu_s", "fronts", "peak_rss_mib", "dimensions"} <= set(r)
        assert (r["n_fluid"], r["steps"], r["peak_rss_mib"], r["dimensions"]) == (27000, steps, 321.0, 3)
        assert r["fronts"][1] == [0.01, 0.6003]
    assert rep["ratios"]["comparable"] and rep["ratios"]["wall_time"] == pytest.approx(60.0 / 40.0)
    printed = capsys.readouterr().out
    assert "of lobovsky_03_3d" in printed and "27,000 fluid particles in 3D" in printed
    kept = json.loads((tmp_path / "work" / "taichi_sph.json").read_text())
    assert kept["dimensions"] == 3 and kept["peak_rss_mib"] == 321.0


# ----------------------------------------------------------------------------- the 3D case
spec3 = importlib.util.spec_from_file_location("mkxml3d", REPO / "tools" / "dualsphysics" / "mkxml3d.py")
mkxml3d = importlib.util.module_from_spec(spec3)
spec3.loader.exec_module(mkxml3d)


def _boundary_nodes_by_enumeration(dp, sides):
    """The 3D tank's wall nodes counted from the geometry alone: every node of the box lattice
    (x = 0, dp, ... below the downstream wall less dp/2, and that wall's x = 1.61; the rows
    across; z = 0..0.6) that lies on one of the five walls."""
    xr, nz = 1.61, round(0.6 / dp)
    xs = [i * dp for i in range(10 ** 4) if i * dp <= xr - dp / 2 + 1e-12] + [xr]
    if sides == "column":
        ny = round(0.15 / dp)
        ys = [0.075 + (j - (ny + 1) / 2) * dp for j in range(ny + 2)]
    else:
        ys = [j * dp for j in range(10 ** 4) if j * dp <= 0.15 - dp / 2 + 1e-12] + [0.15]
    return sum(1 for x in xs for y in ys for k in range(nz + 1)
               if x in (0.0, xr) or y in (ys[0], ys[-1]) or k == 0)


def test_the_3d_lattice_counts_are_what_the_geometry_gives():
    c = mkxml3d.lattice_counts(0.03)
    assert (c["nfluid_x"], c["nfluid_z"], c["nfluid_y"]) == (20, 10, 5)   # 0.6 x 0.3 x 0.15 m at 30 mm
    assert c["nfluid"] == 1000 and c["nb"] == 2785 and c["np"] == 3785
    assert c["nb"] == _boundary_nodes_by_enumeration(0.03, "column")
    c = mkxml3d.lattice_counts(0.01)
    assert c["nfluid"] == 27000                       # configs/lobovsky_03_3d.toml: 60 x 30 x 15
    assert c["nb"] == _boundary_nodes_by_enumeration(0.01, "column") == 23994
    tank = mkxml3d.lattice_counts(0.03, sides="tank")  # side walls at y = 0 and 0.15: one row less
    assert tank["nfluid_y"] == 4 and tank["nfluid"] == 800
    assert tank["nb"] == _boundary_nodes_by_enumeration(0.03, "tank")
    with pytest.raises(ValueError):
        mkxml3d.lattice_counts(0.03, sides="lid")


@pytest.mark.parametrize("dx", [0.03, 0.02, 0.015, 0.01, 0.0075, 0.006, 0.005, 0.004])
def test_dualsphysics_holds_the_fluid_particles_of_taichi_sph(dx):
    from taichi_sph.scene.build import fluid_lattice
    from taichi_sph.scene.config import load_scene

    nx, ny_vertical, nz_across = fluid_lattice(load_scene(cmp.CONFIG_3D, [f"numerics.dx={dx}"]))
    c = mkxml3d.lattice_counts(dx)
    assert (c["nfluid_x"], c["nfluid_z"], c["nfluid_y"]) == (nx, ny_vertical, nz_across)


def _case_info(dp):
    """CASE_case.txt as mkcase3d writes it for spacing dp (default tank and constants)."""
    c0 = 20 * math.sqrt(9.81 * 0.3)
    info = {"dp": dp, "tank_length": 1.61, "tank_height": 0.6, "tank_breadth": 0.15, "column_width": 0.6,
            "column_height": 0.3, "side_walls_mode": "column", "right_wall_mode": "exact",
            "gravity_z": -9.81, "rhop0": 1000, "gamma": 7, "coefsound": 20, "hswl": 0.3, "coefh": 1.0,
            "speedsound": c0, "h": math.sqrt(3) * dp, "b": c0 * c0 * 1000 / 7,
            "massfluid": 1000 * dp ** 3, "massbound": 1000 * dp ** 3}
    counts = mkxml3d.lattice_counts(dp)
    info.update(counts, nbf=counts["nb"])
    return {k: str(v) for k, v in info.items()}


def test_mkxml3d_refuses_a_case_that_is_not_the_3d_lattice_or_its_constants():
    tpl = {"gravity z": "-9.81", "rhop0": "1000", "gamma": "7", "coefsound": "20", "coefh": "1.0"}
    assert mkxml3d.check_case(_case_info(0.03), tpl) == []
    for key, value in (("nfluid", "999"), ("nb", "2784"), ("h", str(math.sqrt(2) * 0.03)),
                       ("massfluid", str(1000 * 0.03 ** 2)), ("coefsound", "10")):
        info = _case_info(0.03)
        info[key] = value
        assert any(m.startswith(key) for m in mkxml3d.check_case(info, tpl)), key


MKCASE3D = cmp.DSPH_ROOT / "bin" / "mkcase3d"


@pytest.mark.skipif(not MKCASE3D.exists(), reason=f"{MKCASE3D} not built (make -C tools/dualsphysics)")
def test_mkcase3d_writes_the_counts_of_the_lattice_and_mkxml3d_a_3d_case(tmp_path):
    import subprocess
    import xml.etree.ElementTree as ET

    run = subprocess.run([str(MKCASE3D), "-dp:0.03", f"-dir:{tmp_path}", "-name:Lob3D"],
                         capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    info = mkxml3d.read_case_txt(tmp_path / "Lob3D_case.txt")
    for k, v in mkxml3d.lattice_counts(0.03).items():
        assert int(info[k]) == v, k
    assert (tmp_path / "Lob3D.bi4").stat().st_size > 3785 * 12
    template = cmp.DSPH_ROOT / "src_tree" / "examples" / "main" / "01_DamBreak" / "CaseDambreak_Def.xml"
    mkxml3d.main(["--case", str(tmp_path / "Lob3D"), "--tmax", "0.02", "--tout", "0.01", "--template", str(template)])
    ex = ET.parse(tmp_path / "Lob3D.xml").getroot().find("execution")
    params = {p.get("key"): p.get("value") for p in ex.find("parameters").findall("parameter")}
    assert (params["Kernel"], params["Visco"], params["TimeOut"]) == ("2", "0.02", "0.01")
    assert ex.find("constants/data2d").get("value") == "false"
    assert float(ex.find("constants/h").get("value")) == pytest.approx(math.sqrt(3) * 0.03)
    assert ex.find("particles").get("np") == "3785"
