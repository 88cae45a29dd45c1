"""Shared fixtures. Taichi is started here (never at import) on the CPU backend."""
import os
from pathlib import Path

import pytest

os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")
os.environ.setdefault("MPLBACKEND", "Agg")
# Taichi's offline cache of compiled kernels (~/.cache/taichi) keeps 100 MB by default, less than
# one run of the suite compiles (each Solver's kernels are compiled for its own fields), so a run
# would evict what the next one needs and compile it all again; 1 GiB keeps a run's kernels. The
# subprocesses of the tests inherit it. Set the variable to choose another size.
os.environ.setdefault("TI_OFFLINE_CACHE_MAX_SIZE_OF_FILES", str(1 << 30))
# Under pytest-xdist each worker runs its Taichi on its share of the cores (a run that names no
# thread count, in this process or in a subprocess): two workers of two threads each on two cores
# would make every parallel loop wait for a thread the other worker's run holds.
_workers = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1") or 1)
if _workers > 1:
    os.environ.setdefault("TAICHI_SPH_THREADS", str(max(1, (os.cpu_count() or 1) // _workers)))

REPO = Path(__file__).resolve().parents[1]
CONFIGS = REPO / "configs"


@pytest.fixture(scope="session")
def ti_cpu():
    """Taichi on the CPU in single precision, once per test session."""
    from taichi_sph.core import backend
    return backend.init("cpu", "f32")


@pytest.fixture(scope="session")
def configs_dir():
    return CONFIGS


@pytest.fixture(scope="session")
def reference(ti_cpu, tmp_path_factory):
    """The coarse run of test_resilience.py straight through, once per session: every resumed,
    killed or stopped run of that scene is compared with it bit for bit (test_resilience.py,
    test_multistep.py)."""
    from test_resilience import make_reference
    return make_reference(tmp_path_factory.mktemp("reference"))


@pytest.fixture(scope="session")
def stopped(ti_cpu, tmp_path_factory):
    """That scene stopped at test_resilience.STOP_AT, once per session: the directory, which a
    test copies before it resumes the run."""
    from test_resilience import make_stopped
    return make_stopped(tmp_path_factory.mktemp("stopped") / "run")
