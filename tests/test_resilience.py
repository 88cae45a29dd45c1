"""Nothing lost, nothing silent: resume, signals, SIGKILL, refusals, blow-ups, bad files.

One coarse scene (lobovsky_03 at dx = 0.02 m to t = 0.2 s: 450 fluid particles, ~970 steps)
is run once straight through in this process (the reference: ``make_reference``, the session's
fixture ``reference`` of conftest.py); every other run is compared with it bit for bit, which
the CPU backend guarantees (see ``taichi_sph/run/loop.py``).
Subprocesses are used where the promise is about a real process (signals, SIGKILL, the CLI).
"""
from __future__ import annotations

import errno
import os
import random
import shlex
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from taichi_sph import simulate
from taichi_sph.host import cpu_ticks
from taichi_sph.run import RunSummary, checks, diagnosis, run
from taichi_sph.scene.config import ConfigError, load_scene
from taichi_sph.io.runfile import RunFile, RunFileError

REPO = Path(__file__).resolve().parents[1]
CONFIG = "configs/lobovsky_03.toml"
SETS = ["numerics.dx=0.02", "time.t_end=0.2", "output.flush_samples=8", "output.frame_interval=0.01",
        "output.checkpoint_interval=0.3", "output.progress=false"]
ENV = {**os.environ, "TI_SKIP_VERSION_CHECK": "ON", "PYTHONUNBUFFERED": "1"}
STOP_AT = 333         # where the resumed runs were stopped: between checks, flushes and frames
KILLS = 3             # SIGKILLs of a whole run (test_sigkill_at_random_moments_...)
# the seed of the random kill moments: TAICHI_SPH_TEST_SEED=... reruns a failure's moments
SEED = int(os.environ.get("TAICHI_SPH_TEST_SEED", "20261218"))


def with_sets(*extra):
    """SETS with the keys of ``extra`` replaced by its values (simulate refuses a key given twice)."""
    keys = {e.split("=")[0].strip() for e in extra if "=" in e}
    return [x for x in SETS if x.split("=")[0] not in keys] + list(extra)


def scene(extra=()):
    return load_scene(REPO / CONFIG, SETS + list(extra))


def cli(out, *extra, sets=SETS):
    args = [sys.executable, "-m", "taichi_sph.simulate", CONFIG, "--out", str(out), "--no-progress"]
    for s in sets:
        args += ["--set", s]
    return args + list(extra)


def contents(run_path: Path) -> dict:
    """Everything a run recorded, as numpy arrays (through the reader)."""
    with RunFile(run_path) as rf:
        s = rf.sensors()
        g = rf.gauges()
        frames = [rf.frame(k) for k in range(rf.n_frames)]
        n = int(rf.attrs["n_fluid"])

    def stack(key, tail):
        return np.array([f[key] for f in frames]) if frames else np.empty((0, n) + tail, np.float32)

    return {"time": s.time, "step": s.step, "pressure": s.pressure,
            "gauge_time": g.time if g is not None else np.empty(0),
            "level": g.level if g is not None else np.empty((0, 0), np.float32),
            "frame_step": np.array([f["step"] for f in frames], dtype=np.int64),
            "position": stack("position", (2,)), "velocity": stack("velocity", (2,)),
            "density": stack("density", ())}


def assert_prefix(got: dict, ref: dict, n_samples: int | None = None, n_frames: int | None = None):
    """``got`` holds the first samples and frames of ``ref``, bit for bit."""
    ns = len(got["time"]) if n_samples is None else n_samples
    nf = len(got["frame_step"]) if n_frames is None else n_frames
    assert len(got["time"]) == len(got["step"]) == len(got["pressure"]) == ns
    for k in ("time", "step", "pressure"):
        assert np.array_equal(got[k], ref[k][:ns]), k
    assert (len(got["level"]) > 0) == (len(ref["level"]) > 0)          # the gauges, where the run has them
    if len(ref["level"]):
        assert len(got["level"]) == len(got["gauge_time"]) == ns
        for k in ("gauge_time", "level"):
            assert np.array_equal(got[k], ref[k][:ns]), k
    for k in ("frame_step", "position", "velocity", "density"):
        assert len(got[k]) == nf
        assert np.array_equal(got[k], ref[k][:nf]), k


def make_reference(out: Path) -> dict:
    """The scene run once straight through into ``out``: what it recorded (``contents``), its
    directory and its seconds. The session's fixture ``reference`` (conftest.py), which
    test_multistep.py compares with too."""
    t = time.perf_counter()
    summary = run(scene(), out)
    assert summary.status == "finished"
    ref = contents(out / "run.h5")
    ref["dir"] = out
    ref["seconds"] = time.perf_counter() - t
    assert len(ref["time"]) > 100 and len(ref["frame_step"]) == 21
    assert ref["level"].shape == (len(ref["time"]), 4)           # lobovsky_03's gauges H1-H4
    assert abs(ref["level"][0, 0] - 0.3) < 0.02 and (ref["level"][0, 1:] == 0).all()   # H1 in the column; the rest dry
    return ref


def make_stopped(out: Path) -> Path:
    """The scene run into ``out`` and stopped after STOP_AT steps, one launch a step (its 450
    particles are too few for more by default): the session's fixture ``stopped`` (conftest.py),
    which test_resilience.py resumes, and test_multistep.py with several steps a launch, each
    from a copy of its own."""
    s = run(scene(), out, stop_after_steps=STOP_AT)
    assert s.status == "interrupted" and s.steps == STOP_AT
    with h5py.File(out / "run.h5", "r") as f:
        assert f.attrs["multistep"] == 0
    return out


def wait_for_samples(path: Path, n: int, proc, timeout=60.0) -> int:
    """Wait until a running subprocess has flushed at least n samples (reading the file
    while it is being written)."""
    t0 = time.time()
    while time.time() - t0 < timeout:
        assert proc.poll() is None, proc.communicate()
        if path.exists():
            try:
                with RunFile(path) as rf:
                    if rf.n_samples >= n:
                        return rf.n_samples
            except RunFileError:
                pass
        time.sleep(0.05)
    raise AssertionError("the run did not start")


# ----------------------------------------------------------------------------- resume
def test_resume_reproduces_the_uninterrupted_run_bit_for_bit(reference, stopped, tmp_path):
    """Stopped at a step that falls between checks, flushes and frames, resumed: the sensor
    signals and the frames equal the uninterrupted run's, bit for bit. (A resumed run stopped
    again and resumed: the signal test below.)"""
    out = tmp_path / "b"
    shutil.copytree(stopped, out)
    t = time.perf_counter()
    s3 = run(scene(), out, resume=True)
    assert s3.status == "finished"
    print(f"resume test: the resume in {time.perf_counter() - t:.1f} s "
          f"(reference {reference['seconds']:.1f} s)")
    assert_prefix(contents(out / "run.h5"), reference, len(reference["time"]), len(reference["frame_step"]))
    with h5py.File(out / "run.h5", "r") as f:     # a finished file holds exactly what it counts
        assert f["sensors/time"].shape[0] == f["sensors/count"][()] == len(reference["time"])
        assert f["frames/position"].shape[0] == f["frames/count"][()]
        assert f.attrs["status"] == "finished"
        steal = float(f.attrs["host_steal"])                 # this session's loop; -1: not known
    if cpu_ticks() is not None:                              # /proc/stat: the steal is known
        assert 0.0 <= steal <= 1.0 and s3.host_steal == pytest.approx(steal)
    else:
        assert steal == -1.0 and s3.host_steal is None


def test_a_finished_or_unstable_run_keeps_no_checkpoint(reference, tmp_path):
    """Nothing continues a finished run (or an unstable one, which would blow up again at the
    same step): the reference run leaves its run file and no checkpoint; an interrupted one
    keeps it for --resume."""
    assert (reference["dir"] / "run.h5").exists()
    assert not (reference["dir"] / "checkpoint.npz").exists()
    assert not (reference["dir"] / "checkpoint.npz.part").exists()


def test_the_summary_names_the_hosts_steal_when_it_matters(tmp_path):
    def line(steal):
        return RunSummary(name="t", out_dir=tmp_path, run_file=tmp_path / "run.h5", n_fluid=10, n_wall=5,
                                   steps=100, t_end=0.1, wall_time_s=2.0, compile_time_s=1.0, arch="x64",
                                   status="finished", cpu_time_s=3.0, host_steal=steal).text()
    assert "CPU use 150 % (the host took 8.8 % of the machine's CPU time)," in line(0.088)
    assert "CPU use 150 %, recording" in line(0.001) and "CPU use 150 %, recording" in line(None)


def test_resume_refuses_a_different_scene(reference, tmp_path):
    out = tmp_path / "b"
    run(scene(), out, stop_after_steps=60)
    before = sorted((p.name, p.stat().st_mtime_ns) for p in out.iterdir())
    with pytest.raises(ConfigError, match="differs.*numerics.alpha"):
        run(scene(["numerics.alpha=0.1"]), out, resume=True)
    assert sorted((p.name, p.stat().st_mtime_ns) for p in out.iterdir()) == before


def test_overwrite_replaces_the_run_and_its_checkpoint(reference, tmp_path):
    out = tmp_path / "again"
    run(scene(), out, stop_after_steps=20)
    with np.load(out / "checkpoint.npz") as z:
        old_id = str(z["run_id"])
    run(scene(), out, overwrite=True, stop_after_steps=40)
    with np.load(out / "checkpoint.npz") as z, h5py.File(out / "run.h5", "r") as f:
        assert str(z["run_id"]) == f.attrs["run_id"] != old_id and int(z["step_count"]) == 40
        assert f.attrs["status"] == "interrupted" and int(f["sensors/count"][()]) == 8


def test_a_checkpoint_is_replaced_atomically(tmp_path, monkeypatch):
    """A crash while a checkpoint is written leaves the previous one whole."""
    from types import SimpleNamespace
    from taichi_sph.io import checkpoint
    from taichi_sph.run import recorder
    sc = scene()
    solver = SimpleNamespace(scene=sc, step_count=10, n_sensors=0, prm=SimpleNamespace(dt=1e-3),
                             state_numpy=lambda: {"x": np.zeros((4, 2), np.float32)})
    writer = SimpleNamespace(counts=lambda: (0, 0), fsync=lambda: None, has_energy=False)
    rec = recorder.Recorder(solver, writer, tmp_path)
    rec.checkpoint(1.0)
    solver.step_count = 20

    def crash(fh, **arrays):
        fh.write(b"PK\x03\x04 half a zip file")
        raise OSError(errno.EIO, "the machine went down")

    monkeypatch.setattr(checkpoint.np, "savez", crash)
    with pytest.raises(OSError):
        rec.checkpoint(2.0)
    assert int(checkpoint.read_checkpoint(tmp_path)["step_count"]) == 10


# ----------------------------------------------------------------------------- signals
def _stop_with(proc, signum, out: Path, at_least: int):
    """Send ``signum`` once the run has flushed ``at_least`` samples; check the exit."""
    wait_for_samples(out / "run.h5", at_least, proc)
    proc.send_signal(signum)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr
    assert f"{signal.Signals(signum).name}: stopping after this step" in stderr, stderr
    assert "checkpoint is written at step" in stderr and "--resume" in stderr, stderr
    with h5py.File(out / "run.h5", "r") as f:              # flushed, marked, resumable
        assert f.attrs["status"] == "interrupted"
        n = int(f["sensors/count"][()])
    with np.load(out / "checkpoint.npz") as z:
        assert int(z["n_samples"]) == n                    # every sample up to the stop is in the file
    return stderr.strip().splitlines()[-1].strip(), n


def test_sigint_and_sigterm_finish_the_step_checkpoint_and_resume(reference, tmp_path):
    """SIGINT stops a run; the command its message gives resumes it; SIGTERM stops that
    one; a last resume finishes: the result equals the uninterrupted run, bit for bit."""
    out = tmp_path / "run"
    t = time.perf_counter()
    proc = subprocess.Popen(cli(out), cwd=REPO, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    command, n1 = _stop_with(proc, signal.SIGINT, out, 16)
    proc = subprocess.Popen(shlex.split(command), cwd=REPO, env=ENV, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    _, n2 = _stop_with(proc, signal.SIGTERM, out, n1 + 16)
    assert n1 < n2 < len(reference["time"])
    run(scene(), out, resume=True)
    print(f"signal test: {time.perf_counter() - t:.1f} s (stopped at {n1} and {n2} samples)")
    assert_prefix(contents(out / "run.h5"), reference, len(reference["time"]), len(reference["frame_step"]))


# ----------------------------------------------------------------------------- SIGKILL
def test_sigkill_at_random_moments_leaves_a_readable_complete_file(reference, tmp_path):
    """Three SIGKILLs at random moments (one during start-up, two during the run, wherever
    the writer happens to be; the writer alone is killed more often in the next test): the run
    file always opens with plain h5py and with RunFile, its series have one length, it holds
    every sample a reader saw just before the kill, and those samples are the reference's, bit
    for bit. The last killed run is then resumed to the end and equals the reference."""
    rng = random.Random(SEED)
    print(f"kill moments from seed {SEED} (TAICHI_SPH_TEST_SEED)")
    n_ref = len(reference["time"])
    t_all = time.perf_counter()
    report = []
    for i in range(KILLS):
        out = tmp_path / f"run{i}"
        # killed during start-up, a process may hold the lock of Taichi's offline cache of compiled
        # kernels, which would then stay locked for every later process (each compiling everything
        # again, and warning so): that one gets a cache of its own
        env = dict(ENV, TI_OFFLINE_CACHE_FILE_PATH=str(tmp_path / "ticache")) if i == 0 else ENV
        proc = subprocess.Popen(cli(out), cwd=REPO, env=env, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)
        seen = (0, 0)
        if i == 0:
            time.sleep(rng.uniform(0.2, 2.5))             # start-up: before or just after the file appears
        else:
            wait_for_samples(out / "run.h5", 1, proc)
            if i == KILLS - 1:                            # the last one is resumed: let it checkpoint
                while not (out / "checkpoint.npz").exists():
                    assert proc.poll() is None
                    time.sleep(0.05)
            time.sleep(rng.uniform(0.0, 0.8))
            with RunFile(out / "run.h5") as rf:           # what a reader sees just before the kill
                seen = (rf.n_samples, rf.n_frames)
        proc.kill()
        proc.wait(timeout=30)
        path = out / "run.h5"
        if not path.exists():
            assert i == 0
            report.append("killed before the run file existed")
            continue
        with h5py.File(path, "r") as f:                   # plain h5py: no SWMR, no h5clear
            ns, nf = int(f["sensors/count"][()]), int(f["frames/count"][()])
            assert f["sensors/time"].shape[0] >= ns and f["sensors/pressure"].shape[0] >= ns
            assert f["gauges/time"].shape[0] >= ns and f["gauges/level"].shape[0] >= ns
            assert f["frames/position"].shape[0] >= nf
        got = contents(path)
        assert len(got["time"]) == ns and len(got["frame_step"]) == nf
        assert ns >= seen[0] and nf >= seen[1]
        assert_prefix(got, reference)
        report.append(f"{ns}/{n_ref} samples, {nf} frames (a reader saw {seen[0]}, {seen[1]})")
    last = tmp_path / f"run{KILLS - 1}"                  # resume after the last SIGKILL
    run(scene(), last, resume=True)
    assert_prefix(contents(last / "run.h5"), reference, n_ref, len(reference["frame_step"]))
    print(f"kill test (seed {SEED}): {time.perf_counter() - t_all:.1f} s; " + "; ".join(report)
          + "; the last one resumed to the end")


WRITER_LOOP = """
import sys, numpy as np
from taichi_sph.io.runfile import RunWriter
sensors = dict(names=["a", "b"], position=np.zeros((2, 2)), area=np.zeros(2), group=["a", "b"], wall=["", ""])
w = RunWriter.create(sys.argv[1], {"config_toml": ""}, sensors, np.zeros((1, 2)), 100,
                     sample_capacity=10**5, frame_capacity=10**3,
                     gauges=dict(names=["g"], position=np.zeros((1, 2))))
print("ready", flush=True)
i = k = 0
while True:                       # nothing but appends: a kill lands inside one most of the time
    t = np.arange(i, i + 7, dtype=float)
    w.append_sensors(t, np.arange(i, i + 7), np.stack([t, -t], 1).astype("f4"), 2 * t[:, None].astype("f4"))
    i += 7
    if i % 49 == 0:
        x = np.full((100, 2), k, "f4")
        w.append_frame(float(k), k, x, x, x[:, 0], x[:, 0])
        k += 1
"""


def test_sigkill_inside_the_writer_never_breaks_the_file(tmp_path):
    """The writer alone, appending as fast as it can, killed five times at random: every
    file opens with plain h5py and holds exactly its counted rows, each one complete."""
    rng = random.Random(SEED)
    print(f"kill moments from seed {SEED} (TAICHI_SPH_TEST_SEED)")
    for i in range(5):
        path = tmp_path / f"w{i}.h5"
        proc = subprocess.Popen([sys.executable, "-c", WRITER_LOOP, str(path)], cwd=REPO, env=ENV,
                                stdout=subprocess.PIPE, text=True)
        assert proc.stdout.readline().strip() == "ready"
        time.sleep(rng.uniform(0.02, 0.4))
        proc.kill()
        proc.wait(timeout=30)
        with h5py.File(path, "r") as f:
            n, nf = int(f["sensors/count"][()]), int(f["frames/count"][()])
            assert np.array_equal(f["sensors/time"][:n], np.arange(n))
            assert np.array_equal(f["sensors/step"][:n], np.arange(n))
            assert np.array_equal(f["sensors/pressure"][:n, 1], -np.arange(n, dtype="f4"))
            assert np.array_equal(f["gauges/level"][:n, 0], 2 * np.arange(n, dtype="f4"))
            assert np.array_equal(f["gauges/time"][:n], np.arange(n))
            assert np.array_equal(f["frames/time"][:nf], np.arange(nf))
            for k in range(nf):
                assert (f["frames/position"][k] == k).all() and (f["frames/density"][k] == k).all()
        with RunFile(path) as rf:
            assert rf.n_samples == n and rf.n_frames == nf and len(rf.sensors().pressure) == n
            assert len(rf.gauges().level) == n


# ----------------------------------------------------------------------------- refusals
def _listing(path: Path):
    if not path.exists():
        return None
    return sorted((str(p.relative_to(path)), p.stat().st_size, p.stat().st_mtime_ns) for p in path.rglob("*"))


def test_cli_bad_input_exits_2_without_traceback_and_writes_nothing(reference, tmp_path, capsys):
    existing = tmp_path / "existing"
    shutil.copytree(reference["dir"], existing)
    a_file = tmp_path / "somefile"
    a_file.write_text("x")
    bad_toml = tmp_path / "bad.toml"
    bad_toml.write_text("[tank\nlength = 1")
    binary = tmp_path / "binary.toml"
    binary.write_bytes(b"\xff\xfe\x00garbage")
    fresh = tmp_path / "fresh"
    damaged = tmp_path / "damaged"
    shutil.copytree(reference["dir"], damaged)
    (damaged / "checkpoint.npz").write_bytes(b"PK\x03\x04 not really a zip")

    def scene_file(path):
        return [sys.executable, "-m", "taichi_sph.simulate", str(path), "--out", str(fresh)]

    real_process = [      # a real process: exit code 2, no traceback, nothing written
        (cli(existing), existing, "already holds a run"),
        (cli(existing, "--overwrite", "--resume"), existing, "not allowed with"),
        (cli(a_file / "sub"), a_file, "is a file"),
        (cli(fresh, sets=with_sets("numerics.dx=nan")), fresh, "'numerics.dx' must be"),
        (scene_file(bad_toml), fresh, "not valid TOML"),
        (scene_file(binary), fresh, "UTF-8"),
    ]
    in_process = [        # the same main(), cheaper
        (cli(Path("/proc/taichi_sph_test/sub")), None, "cannot write"),
        (cli(fresh, "--resume"), fresh, "holds no run"),
        (cli(damaged, "--resume"), damaged, "is damaged"),
        (cli(fresh, sets=with_sets("numerics.dx=1" + "0" * 400)), fresh, "'numerics.dx' must be"),
        (cli(fresh, sets=SETS + ["numerics.dx=0.03"]), fresh, "'numerics.dx' is given twice"),
        (cli(fresh, sets=SETS + ["tank.colour=1"]), fresh, "tank.colour"),
        (cli(fresh, sets=SETS + ["junk"]), fresh, "KEY=VALUE"),
        (cli(fresh, "--threads", "0"), fresh, "--threads"),
        (scene_file(tmp_path), fresh, "directory"),
        (scene_file(tmp_path / "nope.toml"), fresh, "no such scene file"),
    ]
    for args, watched, msg in real_process + in_process:
        before = _listing(watched) if watched is not None else None
        if (args, watched, msg) in real_process:
            p = subprocess.run(args, cwd=REPO, env=ENV, capture_output=True, text=True, timeout=60)
            code, err = p.returncode, p.stderr
        else:
            code, err = simulate.main(args[3:]), capsys.readouterr().err
        assert code == 2, (args, err)
        assert "Traceback" not in err and msg in err, (args, err)
        if watched is not None:
            assert _listing(watched) == before, args       # nothing written
    assert not Path("/proc/taichi_sph_test").exists()


def test_too_little_disk_is_refused_with_the_estimate(monkeypatch, tmp_path, capsys):
    import shutil as _shutil
    real = _shutil.disk_usage
    monkeypatch.setattr(checks.shutil, "disk_usage",
                        lambda p: real(p)._replace(free=100 * 1024))
    out = tmp_path / "a" / "b"
    argv = [str(REPO / CONFIG), "--out", str(out), "--no-progress"] + sum((["--set", s] for s in SETS), [])
    assert simulate.main(argv) == 2
    err = capsys.readouterr().err
    assert "needs about" in err and "MiB" in err and "21 frames of 450 particles" in err, err
    assert "output.frame_interval" in err
    assert not (tmp_path / "a").exists()


def test_a_second_run_on_a_locked_directory_is_refused(tmp_path, capsys):
    import fcntl
    out = tmp_path / "run"
    out.mkdir()
    with open(out / checks.LOCK_NAME, "w") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        argv = [str(REPO / CONFIG), "--out", str(out)] + sum((["--set", s] for s in SETS), [])
        assert simulate.main(argv) == 2
    assert "another run is writing" in capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == [checks.LOCK_NAME]


def test_a_full_disk_during_the_run_is_exit_4_and_keeps_the_file(reference, monkeypatch, tmp_path, capsys):
    from taichi_sph.io.runfile import RunWriter
    real, calls = RunWriter.append_frame, []

    def failing(self, *a, **k):
        calls.append(1)
        if len(calls) > 5:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(self, *a, **k)

    monkeypatch.setattr(RunWriter, "append_frame", failing)
    out = tmp_path / "run"
    argv = [str(REPO / CONFIG), "--out", str(out)] + sum((["--set", s] for s in SETS), [])
    assert simulate.main(argv) == 4
    err = capsys.readouterr().err
    assert "the disk is full" in err and "--resume" in err and "Traceback" not in err
    got = contents(out / "run.h5")
    assert len(got["frame_step"]) == 5
    assert_prefix(got, reference)


HDF5_FULL = ("Unable to synchronously flush file (file write failed: time = now, filename = 'run.h5', "
             "file descriptor = 4, errno = 28, error message = 'No space left on device')")


def _flush_fails_after(monkeypatch, n_ok: int):
    """h5py's flush raises as HDF5 does on a full disk (a RuntimeError) after ``n_ok`` calls."""
    real, calls = h5py.File.flush, []

    def flush(self):
        calls.append(1)
        if len(calls) > n_ok:
            raise RuntimeError(HDF5_FULL)
        return real(self)

    monkeypatch.setattr(h5py.File, "flush", flush)
    return calls


def test_a_failed_hdf5_write_leaves_the_writer_closed_and_writing_nothing(tmp_path, monkeypatch):
    """HDF5 reports a full disk at a flush as a RuntimeError: the writer raises it as
    OSError(ENOSPC), writes nothing after it, and its close closes the file (a file left open
    with caches HDF5 cannot write is what made the process crash at exit)."""
    from taichi_sph.io.runfile import RunWriter
    sensors = dict(names=["a"], position=np.zeros((1, 2)), area=np.zeros(1), group=["a"], wall=[""])
    w = RunWriter.create(tmp_path / "run.h5", {"config_toml": ""}, sensors, np.zeros((1, 2)), 3,
                         sample_capacity=100, frame_capacity=10)
    assert w._f.id.get_access_plist().get_cache()[2] == 0     # no chunk cache: a write fails in its call
    x = np.zeros((3, 2), "f4")
    w.append_frame(0.0, 0, x, x, x[:, 0], x[:, 0])
    _flush_fails_after(monkeypatch, 0)
    with pytest.raises(OSError) as e:
        w.append_frame(1.0, 1, x, x, x[:, 0], x[:, 0])
    assert e.value.errno == errno.ENOSPC and "run.h5" in str(e.value)
    with pytest.raises(OSError):
        w.set_attrs(status="failed")
    w.close()
    assert not w._f.id.valid and not h5py.h5f.get_obj_ids(types=h5py.h5f.OBJ_FILE)
    monkeypatch.undo()
    with RunFile(tmp_path / "run.h5") as rf:
        assert rf.n_frames == 1 and rf.attrs["status"] == "running"


def test_a_disk_that_fills_in_hdf5_is_exit_4_one_message_and_resumable(reference, monkeypatch, tmp_path, capsys):
    out = tmp_path / "run"
    argv = [str(REPO / CONFIG), "--out", str(out)] + sum((["--set", s] for s in SETS), [])
    _flush_fails_after(monkeypatch, 40)
    assert simulate.main(argv) == 4
    err = capsys.readouterr().err
    assert err.count("error:") == 1 and "the disk is full" in err and "Traceback" not in err, err
    assert "continue with" in err and "--resume" in err, err
    assert not h5py.h5f.get_obj_ids(types=h5py.h5f.OBJ_FILE)                          # the run file is closed
    monkeypatch.undo()
    got = contents(out / "run.h5")
    assert 0 < len(got["time"]) < len(reference["time"])
    assert_prefix(got, reference)
    run(scene(), out, resume=True)
    assert_prefix(contents(out / "run.h5"), reference, len(reference["time"]), len(reference["frame_step"]))


def _tmpfs(path: Path, size: str) -> bool:
    if not sys.platform.startswith("linux") or os.geteuid() != 0 or not shutil.which("mount"):
        return False
    path.mkdir(parents=True, exist_ok=True)
    return subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)],
                          capture_output=True).returncode == 0


def test_a_real_full_disk_is_exit_4_one_message_and_resumable(reference, tmp_path):
    """A small tmpfs (root only) filled once the run has its first checkpoint: exit 4 (not a
    crash), one message, no traceback; after freeing space, --resume finishes the run."""
    disk = tmp_path / "disk"
    if not _tmpfs(disk, "3m"):
        pytest.skip("needs root and mount to make a small tmpfs")
    try:
        out = disk / "run"
        sets = SETS[:3] + ["output.frame_interval=0.002", "output.checkpoint_interval=0", "output.progress=false"]
        proc = subprocess.Popen(cli(out, sets=sets), cwd=REPO, env=ENV, stdout=subprocess.DEVNULL,
                                stderr=subprocess.PIPE, text=True)
        deadline = time.time() + 60                    # a guard against a hung run, not a timing
        while not (out / "checkpoint.npz").exists():
            if proc.poll() is not None or time.time() > deadline:
                pytest.fail(f"the run ended, or wrote no checkpoint in 60 s: {proc.communicate()}")
            time.sleep(0.005)
        with open(disk / "fill", "wb") as fh:           # the disk fills while the run writes frames
            try:
                while True:
                    fh.write(b"\0" * 65536)
            except OSError:
                pass
        _, err = proc.communicate(timeout=60)
        assert proc.returncode == 4, err
        assert err.count("error:") == 1 and "the disk is full" in err and "Traceback" not in err, err
        (disk / "fill").unlink()
        p = subprocess.run(cli(out, "--resume", sets=sets), cwd=REPO, env=ENV, capture_output=True, text=True,
                           timeout=120)
        assert p.returncode == 0, p.stderr
        with RunFile(out / "run.h5") as rf:
            assert rf.attrs["status"] == "finished" and rf.n_samples == len(reference["time"])
    finally:
        subprocess.run(["umount", "-l", str(disk)], capture_output=True)


# ----------------------------------------------------------------------------- blow-up
def test_blow_up_exits_3_with_when_what_where_causes_and_the_last_good_frame(tmp_path, capsys):
    """A sound speed of 0.6 x the front speed (Mach > 1 within a few dozen steps)."""
    from taichi_sph.core import backend
    backend.init("cpu", "f32")
    bad = ["numerics.sound_speed_factor=0.6", "numerics.check_interval=10", "time.t_end=1.0"]
    out = tmp_path / "u"
    argv = [str(REPO / CONFIG), "--out", str(out)] + sum((["--set", s] for s in with_sets(*bad)), [])
    assert simulate.main(argv) == 3
    err = capsys.readouterr().err
    assert "Traceback" not in err
    for piece in ("unstable", "t = ", "step ", "faster than the sound speed", "worst: particle #", "(x = ",
                  "Likely causes", "numerics.sound_speed_factor", "numerics.cfl", "last good check"):
        assert piece in err, (piece, err)
    with h5py.File(out / "run.h5", "r") as f:
        a = dict(f.attrs)
    assert a["status"] == "unstable" and a["failure_kind"] == "speed"
    assert not (out / "checkpoint.npz").exists()          # nothing continues it: it would blow up again
    good, fail = int(a["last_good_step"]), int(a["failure_step"])
    assert 0 < good < fail and good % 10 == 0 and fail - good <= 10
    with RunFile(out / "run.h5") as rf:
        assert rf.n_frames - 1 == int(a["last_good_frame"])
        last = rf.frame(-1)
        assert last["step"] == good
        assert np.isfinite(last["position"]).all() and np.isfinite(last["velocity"]).all()
        assert rf.sensors().step.max() <= good          # nothing unvouched for is kept
    # the last good frame is the state at that step: a run stopped there has the same state
    stop = tmp_path / "s"
    run(scene(bad), stop, stop_after_steps=good)
    from taichi_sph.io.checkpoint import read_checkpoint
    ck = read_checkpoint(stop)
    n_fluid = len(last["position"])
    x = np.empty((n_fluid, 2), np.float32)
    fluid = ck["pid"] < n_fluid
    x[ck["pid"][fluid]] = ck["x"][fluid]
    assert np.array_equal(x, last["position"])


def test_every_failure_kind_is_diagnosed():
    from taichi_sph.core.solver import Diagnostics
    sc = scene()
    c0 = sc.derived().c0
    ok = dict(non_finite=0, rho_min=0.99, rho_max=1.05, v_max=1.0, gone=0)
    assert diagnosis.diagnose(Diagnostics(**ok), sc, c0) is None
    for change, kind in ((dict(non_finite=3), "non-finite"), (dict(rho_max=1.7), "density"),
                         (dict(rho_min=0.5), "density"), (dict(v_max=2 * c0), "speed"), (dict(gone=2), "gone")):
        found = diagnosis.diagnose(Diagnostics(**{**ok, **change}), sc, c0)
        assert found is not None and found[0] == kind
        causes = diagnosis.likely_causes(kind, sc)
        assert "'numerics." in causes or "'tank." in causes
    assert "right wall" in diagnosis.describe_place(1.60, 0.3, sc)
    assert "bed" in diagnosis.describe_place(0.8, 0.001, sc)
    assert "above the top" in diagnosis.describe_place(0.8, 5.0, sc)


def test_an_initial_state_that_fails_is_refused_before_running():
    with pytest.raises(ConfigError, match="numerics.sound_speed_factor.*max_density_ratio"):
        scene(["numerics.sound_speed_factor=0.3"])


# ----------------------------------------------------------------------------- bad run files
def test_reader_rejects_foreign_truncated_and_newer_files(reference, tmp_path):
    from taichi_sph import analysis, render
    src = reference["dir"] / "run.h5"
    text = tmp_path / "text.h5"
    text.write_text("not a run file\n")
    empty = tmp_path / "empty.h5"
    empty.write_bytes(b"")
    foreign = tmp_path / "foreign.h5"
    with h5py.File(foreign, "w") as f:
        f["x"] = np.arange(3)
    newer = tmp_path / "newer.h5"
    shutil.copy(src, newer)
    with h5py.File(newer, "r+") as f:
        f.attrs["format_version"] = 99
    cases = [(text, "not an HDF5 file"), (empty, "not an HDF5 file"), (foreign, "not a taichi_sph run file"),
             (newer, "newer than this taichi_sph reads"), (tmp_path, "directory"), (tmp_path / "no.h5", "no such file")]
    size = src.stat().st_size
    for frac in (0.02, 0.3, 0.6, 0.95):
        cut = tmp_path / f"cut{frac}.h5"
        cut.write_bytes(src.read_bytes()[: int(size * frac)])
        cases.append((cut, "truncated"))
    for path, msg in cases:
        with pytest.raises(RunFileError, match=msg):
            with RunFile(path) as rf:                       # opening, or reading everything
                rf.sensors()
                [rf.frame(k) for k in range(rf.n_frames)]
        with pytest.raises(RunFileError):
            analysis.load_results(path)
    for path, msg in cases[2:5]:
        assert render.main([str(path), "--out", str(tmp_path / "png")]) == 2


def test_an_old_format_1_file_is_still_read(reference, tmp_path):
    """A file of format 1 (no counts; the length is that of /sensors/time)."""
    old = tmp_path / "v1.h5"
    shutil.copy(reference["dir"] / "run.h5", old)
    with h5py.File(old, "r+") as f:
        f.attrs["format_version"] = 1
        del f["sensors/count"], f["frames/count"]
    assert_prefix(contents(old), reference, len(reference["time"]), len(reference["frame_step"]))
