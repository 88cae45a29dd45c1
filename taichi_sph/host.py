"""What the host machine did to a run: the hypervisor's steal, from Linux's /proc/stat.

On a shared virtual machine the hypervisor runs others on our virtual CPUs; that time (steal)
slows a run and caps its CPU use, and varies from one run to the next. Benchmarks and runs report
it beside their timings, so that a slow figure can be told from a slow code.
"""
from __future__ import annotations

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
