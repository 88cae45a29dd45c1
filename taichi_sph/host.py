"""What the host machine did to a run: the hypervisor's steal, from Linux's /proc/stat; and,
on request, virtual CPUs kept awake between the solver's launches.

On a shared virtual machine the hypervisor runs others on our virtual CPUs; that time (steal)
slows a run and caps its CPU use, and varies from one run to the next. Benchmarks and runs report
it beside their timings, so that a slow figure can be told from a slow code.
"""
from __future__ import annotations

import os
import subprocess
import sys
from contextlib import contextmanager
from pathlib import Path

STEAL = 7          # the counter's place on the "cpu" line: user nice system idle iowait irq softirq steal
COUNTED = 8        # guest time (after steal) is already counted in user time


def cpu_ticks(stat: str | None = None) -> list[int] | None:
    """The machine's CPU time counters from the first line of /proc/stat (or of ``stat``); None
    where there is none (not Linux)."""
    try:
        text = stat if stat is not None else Path("/proc/stat").read_text()
        fields = text.splitlines()[0].split()
        return [int(v) for v in fields[1:]] if fields[0] == "cpu" and len(fields) > COUNTED else None
    except (OSError, IndexError, ValueError):
        return None


def steal_share(before: list[int] | None, after: list[int] | None) -> float | None:
    """The share of all the machine's CPU time that the hypervisor gave to others between two
    :func:`cpu_ticks`; None if either is missing or no time passed."""
    if not before or not after:
        return None
    total = sum(after[:COUNTED]) - sum(before[:COUNTED])
    return (after[STEAL] - before[STEAL]) / total if total > 0 else None


# A spinner: at SCHED_IDLE it runs only on a CPU that has nothing else to run, so it yields at once
# to the solver's threads, and it keeps that virtual CPU from halting between two launches (a
# halted vCPU gives its physical core back to the host, and waits for it again at the next launch:
# measured as steal). It exits by itself when its parent is gone, whatever killed the parent,
# and at once where the idle class is refused.
_SPINNER = """
import os, sys
parent = int(sys.argv[1])
try:
    os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
except OSError:          # never spin at a normal priority, against the solver's own threads
    sys.exit(0)
while os.getppid() == parent:
    for _ in range(100000):
        pass
"""


def usable_cpus() -> int:
    """The CPUs this process may run on (its affinity where Linux tells it, else all)."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def can_keep_awake() -> bool:
    """Whether :func:`cpus_kept_awake` can work here (Linux's SCHED_IDLE)."""
    return hasattr(os, "SCHED_IDLE") and hasattr(os, "sched_setscheduler")


@contextmanager
def cpus_kept_awake(n: int):
    """Within the block, ``n`` spinner processes at the lowest scheduling class (SCHED_IDLE) keep
    the machine's virtual CPUs from halting between the solver's parallel launches. They use only
    CPU time nothing else wants, and are not counted in a run's own CPU use; they do draw power,
    and count as busy for the host. Yields the processes ([] where n < 1 or not Linux)."""
    if n < 1 or not can_keep_awake():
        yield []
        return
    procs = [subprocess.Popen([sys.executable, "-c", _SPINNER, str(os.getpid())], stdin=subprocess.DEVNULL,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL) for _ in range(n)]
    try:
        yield procs
    finally:
        for proc in procs:
            proc.kill()
        for proc in procs:
            proc.wait()
