"""Backend selection: a GPU request runs on a GPU or falls back to the CPU with a warning
(never the segfault of ti.init(arch=ti.gpu) on a headless machine); bad names are input errors;
the backend that runs computes what numpy computes, at the precision and thread count asked for.

``backend.init`` with new arguments restarts Taichi, which would invalidate the fields of the
rest of the test session, so every check that needs other arguments than the session's
(cpu, f32) runs in a child process of its own."""
import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from taichi_sph.core import backend
from taichi_sph.io.runfile import RunFile

CPU_ARCHES = ("x64", "arm64")
GPU_ARCHES = ("cuda", "vulkan", "metal")
FALLBACK_WARNING = "running on the CPU"
PROBE_N = 1000
CHILD_TIMEOUT_S = 120

# Run in a child process: start the backend as asked, record the warnings, evaluate a small
# kernel, and report what Taichi itself says it runs (its compile config), as JSON on stdout.
CHILD = textwrap.dedent('''
    import json, sys, warnings
    import numpy as np
    from taichi_sph.core import backend

    arch, precision, threads = sys.argv[1], sys.argv[2], int(sys.argv[3]) or None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        info = backend.init(arch, precision, threads=threads)
    import taichi as ti

    @ti.kernel
    def probe(a: ti.types.ndarray(), out: ti.types.ndarray()):
        for i in range(a.shape[0]):
            out[i] = ti.sqrt(a[i]) * 3.0 + 1.0

    stored = ti.field(float, shape=())                              # the default float type

    @ti.kernel
    def store_one_plus(x: float):
        stored[None] = 1.0 + x

    real = np.float64 if precision == "f64" else np.float32
    a = np.linspace(0.0, 4.0, {n}).astype(real)
    out = np.zeros_like(a)
    probe(a, out)
    cfg = ti.lang.impl.current_cfg()
    store_one_plus(1e-10)
    epsilon = stored[None] - 1.0                                     # 0 in f32, 1e-10 in f64
    kept = ti.field(ti.f32, shape=())
    kept[None] = 2.5
    again = backend.init(arch, precision, threads=threads)          # same arguments: no restart
    report = dict(info={{k: v for k, v in info.items() if k != "key"}},
                  warnings=[str(w.message) for w in caught],
                  cfg_arch=str(cfg.arch).split(".")[-1], cfg_threads=cfg.cpu_max_num_threads,
                  cfg_fp=str(cfg.default_fp), error=float(np.abs(out - (np.sqrt(a) * 3.0 + 1.0)).max()),
                  epsilon=epsilon,
                  stored_dtype=str(stored.dtype), same_object=again is info, kept=float(kept[None]))
    if threads:                                                      # other arguments: restart
        other = backend.init(arch, precision, threads=threads + 1)
        report.update(restarted_threads=other["threads"],
                      restarted_cfg_threads=ti.lang.impl.current_cfg().cpu_max_num_threads)
    print("REPORT" + json.dumps(report))
''').format(n=PROBE_N)


def _child(tmp_path, arch, precision="f32", threads=0):
    script = tmp_path / "child.py"                   # a file: Taichi reads kernels' source
    script.write_text(CHILD)
    res = subprocess.run([sys.executable, str(script), arch, precision, str(threads)],
                         capture_output=True, text=True, timeout=CHILD_TIMEOUT_S)
    assert res.returncode == 0, res.stderr
    line = [ln for ln in res.stdout.splitlines() if ln.startswith("REPORT")]
    assert line, res.stdout + res.stderr
    return json.loads(line[-1][len("REPORT"):])


def test_cpu_loops_are_shared_out_in_tasks_not_in_one_share_per_thread(ti_cpu):
    """backend.init turns off Taichi's one share per thread, and the particle loops run in blocks,
    one block a task; the task size is not Taichi's default, so no kernel from the offline cache
    compiled with the shares (whose switch is not in the cache key) is reused."""
    import taichi as ti
    from taichi_sph.core import backend
    cfg = ti.lang.impl.current_cfg()
    assert cfg.make_cpu_multithreading_loop is backend.CPU_SHARES_PER_THREAD is False
    assert cfg.default_cpu_block_dim == backend.CPU_TASK_ITEMS != 32
    from taichi_sph.core import loops
    assert loops.loop_blocks() == loops.Blocks(loops.STREAM_BLOCK, loops.PAIR_BLOCK, 1)


def test_session_backend_computes_what_numpy_does_in_single_precision(ti_cpu):
    """The tests' backend (cpu, f32) runs what it reports, in f32, and its results match numpy."""
    import taichi as ti
    cfg = ti.lang.impl.current_cfg()
    assert ti_cpu["arch"] == str(cfg.arch).split(".")[-1] and ti_cpu["arch"] in CPU_ARCHES
    assert ti_cpu["precision"] == "f32" and cfg.default_fp == ti.f32 and ti_cpu["is_cpu"]

    @ti.kernel
    def weighted_sum(a: ti.types.ndarray(), b: ti.types.ndarray()) -> float:
        total = 0.0
        for i in range(a.shape[0]):
            total += a[i] * b[i]
        return total

    stored = ti.field(float, shape=())                              # the default float type

    @ti.kernel
    def store_one_plus(x: float):
        stored[None] = 1.0 + x

    rng = np.random.default_rng(0)
    a, b = rng.uniform(0.0, 1.0, (2, PROBE_N)).astype(np.float32)
    assert weighted_sum(a, b) == pytest.approx(float(np.dot(a.astype(float), b.astype(float))), rel=1e-5)
    assert stored.dtype == ti.f32
    store_one_plus(1e-10)
    assert stored[None] == 1.0                         # 1 + 1e-10 rounds to 1 in single precision
    store_one_plus(1e-6)
    assert stored[None] - 1.0 == pytest.approx(1e-6, rel=0.1)


def test_double_precision_and_thread_count_are_applied(tmp_path):
    """cpu, f64, 1 thread: Taichi's own config says so, results agree with numpy to f64
    round-off; the same arguments again do not restart (a field made before stays valid), and
    other arguments do."""
    r = _child(tmp_path, "cpu", "f64", threads=1)
    assert r["info"]["arch"] in CPU_ARCHES and r["cfg_arch"] == r["info"]["arch"] and r["info"]["is_cpu"]
    assert r["info"]["precision"] == "f64" and r["cfg_fp"].endswith("f64")
    assert r["info"]["threads"] == 1 and r["cfg_threads"] == 1
    assert r["stored_dtype"] == "f64" and r["epsilon"] == pytest.approx(1e-10, rel=1e-5)
    assert r["error"] < 1e-14
    assert r["same_object"] and r["kept"] == 2.5
    assert r["restarted_threads"] == 2 and r["restarted_cfg_threads"] == 2
    assert not [w for w in r["warnings"] if FALLBACK_WARNING in w]


@pytest.mark.skipif(sys.platform == "darwin", reason="Metal exists on macOS: no fallback to test there")
def test_unavailable_gpu_backend_falls_back_to_the_cpu_with_a_warning(tmp_path):
    """--arch metal off macOS cannot work: Taichi falls back to the CPU, init warns and reports
    the CPU (not the backend asked for), and the CPU computes what numpy does."""
    r = _child(tmp_path, "metal")
    assert r["info"]["requested"] == "metal"
    assert r["info"]["arch"] in CPU_ARCHES and r["cfg_arch"] == r["info"]["arch"] and r["info"]["is_cpu"]
    assert [w for w in r["warnings"] if "--arch metal" in w and FALLBACK_WARNING in w]
    assert r["error"] < 1e-5 and r["cfg_fp"].endswith("f32")


def test_gpu_request_runs_on_a_gpu_or_warns(tmp_path):
    """--arch gpu: either a GPU backend without the fallback warning, or the CPU with it; the
    result matches numpy either way (f32 round-off)."""
    r = _child(tmp_path, "gpu")
    fell_back = bool([w for w in r["warnings"] if FALLBACK_WARNING in w])
    assert r["cfg_arch"] == r["info"]["arch"]
    if r["info"]["arch"] in CPU_ARCHES:
        assert fell_back and r["info"]["is_cpu"]
    else:
        assert r["info"]["arch"] in GPU_ARCHES and not fell_back and not r["info"]["is_cpu"]
    assert r["error"] < 1e-5


@pytest.mark.slow
def test_gpu_request_runs_or_falls_back_with_a_warning(configs_dir, tmp_path):
    out = tmp_path / "gpu"
    res = subprocess.run([sys.executable, "-m", "taichi_sph.simulate", str(configs_dir / "lobovsky_03.toml"),
                          "--set", "numerics.dx=0.03", "--set", "time.t_end=0.01", "--arch", "gpu",
                          "--out", str(out), "--no-progress"], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    with RunFile(out / "run.h5") as run:
        arch = run.attrs["arch"]
    if arch in CPU_ARCHES:
        assert FALLBACK_WARNING in res.stderr
    else:
        assert arch in GPU_ARCHES


def test_unknown_arch_and_precision_are_refused():
    with pytest.raises(backend.BackendError, match="unknown arch"):
        backend.init("tpu")
    with pytest.raises(backend.BackendError, match="precision"):
        backend.init("cpu", "f16")


@pytest.mark.slow
def test_double_precision_run(configs_dir, tmp_path):
    out = tmp_path / "f64"
    res = subprocess.run([sys.executable, "-m", "taichi_sph.simulate", str(configs_dir / "lobovsky_03.toml"),
                          "--set", "numerics.dx=0.03", "--set", "time.t_end=0.05",
                          "--set", "numerics.precision=f64", "--out", str(out), "--no-progress"],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    with RunFile(out / "run.h5") as run:
        assert run.attrs["precision"] == "f64"
        s = run.sensors()
    assert s.pressure.shape[0] > 10 and np.isfinite(s.pressure).all()


def _kernel_with_a_bad_name():
    import taichi as ti

    @ti.kernel
    def bad() -> ti.f32:
        return undefined_name_in_a_kernel + 1.0  # noqa: F821

    return bad


def test_the_source_memo_reuses_taichis_texts_and_keeps_its_error_messages(ti_cpu):
    """A kernel made again from the same source (as for every new Solver) reads its source lines
    and node positions from the memo (source_memo.py), and Taichi's error message, with the
    file, line and caret, is the same text both times."""
    import taichi as ti
    from taichi_sph.core import source_memo
    assert source_memo.install()
    messages = []
    for _ in range(2):
        with pytest.raises(ti.TaichiCompilationError) as err:
            _kernel_with_a_bad_name()()
        messages.append(str(err.value))
    assert messages[0] == messages[1]
    assert "undefined_name_in_a_kernel" in messages[0] and "test_backend.py" in messages[0]
    assert "^" in messages[0]                                       # the caret under the bad node
    from taichi.lang import kernel_impl
    assert kernel_impl.getsourcelines(_kernel_with_a_bad_name)[0][0].startswith("def _kernel_with_a_bad_name")


def test_the_thread_count_of_a_run_that_names_none_comes_from_the_environment(ti_cpu, monkeypatch):
    """TAICHI_SPH_THREADS: unset or empty, every core; a whole number >= 1, that many (as the
    suite's workers run: each its share of the cores); anything else, an error naming it."""
    from taichi_sph.core import backend
    expected = backend.threads_from_env()
    assert ti_cpu["threads"] == (expected or os.cpu_count())
    for value, threads in (("", None), (" 3 ", 3), ("1", 1)):
        monkeypatch.setenv(backend.THREADS_ENV, value)
        assert backend.threads_from_env() == threads
    monkeypatch.delenv(backend.THREADS_ENV)
    assert backend.threads_from_env() is None
    for bad in ("0", "-2", "two", "1.5"):
        monkeypatch.setenv(backend.THREADS_ENV, bad)
        with pytest.raises(backend.BackendError, match=backend.THREADS_ENV):
            backend.threads_from_env()
