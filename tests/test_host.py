"""taichi_sph.host: virtual CPUs kept awake by lowest-priority spinners (Linux only)."""
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from taichi_sph import host
from taichi_sph.simulate import build_parser, resume_command

pytestmark = pytest.mark.skipif(not host.can_keep_awake(), reason="needs Linux's SCHED_IDLE")


def _gone(pid: int) -> bool:
    """Whether process ``pid`` has exited (a zombie that nobody reaps counts as exited)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return True
    return state == "Z"


def _wait_for(cond, timeout_s=10.0):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.05)
    return False


def test_spinners_run_at_the_idle_class_and_stop_with_the_block():
    with host.cpus_kept_awake(2) as procs:
        assert len(procs) == 2
        assert _wait_for(lambda: all(os.sched_getscheduler(p.pid) == os.SCHED_IDLE for p in procs))
        assert all(p.poll() is None for p in procs)
    assert all(p.poll() is not None for p in procs)
    with host.cpus_kept_awake(0) as none:
        assert none == []


def test_a_spinner_outlives_no_killed_parent():
    """A parent killed with SIGKILL runs no cleanup; its spinner must notice and exit by itself."""
    code = ("import sys, time\nfrom taichi_sph import host\n"
            "with host.cpus_kept_awake(1) as p:\n    print(p[0].pid, flush=True)\n    time.sleep(60)\n")
    parent = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        pid = int(parent.stdout.readline())
        assert not _gone(pid)
    finally:
        parent.kill()
        parent.wait()
    assert _wait_for(lambda: _gone(pid)), f"spinner {pid} still runs after its parent was killed"


def test_the_resume_command_keeps_the_flag():
    args = build_parser().parse_args(["configs/lobovsky_03.toml", "--keep-cpus-awake", "--threads", "2"])
    assert args.keep_cpus_awake and "--keep-cpus-awake" in resume_command(args)
    assert "--keep-cpus-awake" not in resume_command(build_parser().parse_args(["configs/lobovsky_03.toml"]))
