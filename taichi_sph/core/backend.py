"""Choosing and starting the Taichi backend. Nothing here runs at import time.

``ti.init(arch=ti.gpu)`` segfaults on a headless machine without a GPU (its OpenGL probe),
so a GPU request is turned into an explicit list of GPU backends, which Taichi tries in
order and, when none works, falls back from to the CPU; we warn when that happens.
"""
from __future__ import annotations

import contextlib
import io
import os
import warnings

os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")  # no network access from `import taichi`

ARCHES = ("cpu", "gpu", "cuda", "vulkan", "metal")
# IEEE arithmetic, no fast-math reassociation or contraction: the compiler then cannot change
# the results when the code around a sum changes shape (a refactor stays bit for bit against the
# float64 reference, tests/test_device_reference.py), and on the 2-core machine it is also
# faster (renders/benchmark/REPORT.md).
FAST_MATH = False
# How the CPU threads share a parallel loop. Taichi 1.7.4's default (``make_cpu_multithreading_loop``)
# cuts every loop into one contiguous share per thread, each at least 512 items: a thread that
# starts late (woken late, or slowed by the host) leaves its share undone while the other waits,
# and a loop of fewer than 1024 items (the wet walls) runs on one thread. Turned off, the threads
# take tasks of CPU_TASK_ITEMS iterations until none are left; the particle loops take one block
# of particles a task (``loops.py``).
CPU_SHARES_PER_THREAD = False
CPU_TASK_ITEMS = 64
#: The CPU threads of a run that names none (``threads=None``, no ``--threads``): this variable if
#: set, else every core. Several runs side by side (a test suite's workers) set it to their share.
THREADS_ENV = "TAICHI_SPH_THREADS"
_started: dict | None = None


class BackendError(RuntimeError):
    pass


def _arch_list(ti, arch: str):
    table = {"cpu": [ti.cpu], "cuda": [ti.cuda], "vulkan": [ti.vulkan], "metal": [ti.metal],
             "gpu": [ti.cuda, ti.vulkan, ti.metal]}
    return table[arch]


def threads_from_env() -> int | None:
    """The thread count of :data:`THREADS_ENV` (None where it is unset or empty)."""
    value = os.environ.get(THREADS_ENV, "").strip()
    if not value:
        return None
    try:
        n = int(value)
    except ValueError:
        n = 0
    if n < 1:
        raise BackendError(f"{THREADS_ENV}={value!r}: give a whole number of CPU threads, at least 1")
    return n


def init(arch: str = "cpu", precision: str = "f32", threads: int | None = None,
         debug: bool = False, quiet: bool = True) -> dict:
    """Start Taichi once per process; return a dict describing what actually runs.

    ``threads`` None: :data:`THREADS_ENV`'s count, else every core. Calling it again with the
    same arguments is a no-op; with different ones it restarts Taichi (fields and kernels of the
    old runtime become invalid).
    """
    global _started
    if threads is None:
        threads = threads_from_env()
    if arch not in ARCHES:
        raise BackendError(f"unknown arch {arch!r}; choose one of {', '.join(ARCHES)}")
    if precision not in ("f32", "f64"):
        raise BackendError(f"unknown precision {precision!r}; choose f32 or f64")
    key = (arch, precision, threads, debug)
    if _started is not None and _started["key"] == key:
        return _started
    import taichi as ti

    from . import source_memo
    source_memo.install()                 # a new Solver's kernels are made faster; nothing else changes
    kwargs = dict(default_fp=ti.f64 if precision == "f64" else ti.f32, default_ip=ti.i32,
                  debug=debug, offline_cache=True, fast_math=FAST_MATH)
    if quiet:
        kwargs["log_level"] = ti.WARN
    if threads:
        kwargs["cpu_max_num_threads"] = int(threads)
    # (CPU only; also for a GPU request that falls back to the CPU. default_cpu_block_dim is in
    # Taichi's offline-cache key, make_cpu_multithreading_loop is not: CPU_TASK_ITEMS differs from
    # Taichi's 32, so no kernel cached with the shares is reused)
    kwargs.update(make_cpu_multithreading_loop=CPU_SHARES_PER_THREAD, default_cpu_block_dim=CPU_TASK_ITEMS)
    arches = _arch_list(ti, arch)
    with contextlib.redirect_stdout(io.StringIO()) if quiet else contextlib.nullcontext():
        ti.init(arch=arches if len(arches) > 1 or arch != "cpu" else arches[0], **kwargs)   # quiet: no banner
    actual = ti.lang.impl.current_cfg().arch
    name = str(actual).split(".")[-1]
    if arch != "cpu" and actual == ti.x64 or arch != "cpu" and actual == ti.arm64:
        warnings.warn(f"--arch {arch}: no such GPU backend works here; running on the CPU", stacklevel=2)
    if precision == "f64" and name in ("metal", "vulkan"):
        warnings.warn(f"{name} may not support f64 on this device", stacklevel=2)
    _started = {"key": key, "arch": name, "requested": arch, "precision": precision,
                "threads": threads or os.cpu_count(), "taichi_version": ti.__version__,
                "is_cpu": actual in (ti.x64, ti.arm64)}
    return _started


def default_arch() -> str:
    return "cpu"
