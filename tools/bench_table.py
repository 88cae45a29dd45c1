"""One Markdown table from several ``tools/benchmark.py --json`` files (numpy-free, Taichi-free).

    python tools/bench_table.py LABEL=FILE.json [LABEL=FILE.json ...] [--out TABLE.md]

Each argument is a label and the JSON file one benchmark wrote; a label given more than once
(repeats of the same code, run one after the other) shows the range of its repeats. The columns:
particles, mean neighbours, the median ms per step, CPU ms per step over all threads, the CPU
use (CPU time over wall time, in % of one core), fluid particle-steps/s and pair interactions/s.
Timings compare only when the files were written one right after the other on an idle machine.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

COLUMNS = ("code", "particles (fluid + wall)", "neighbours", "ms/step", "CPU ms/step", "CPU use",
           "fluid particle-steps/s", "pair interactions/s")


def _load(path: Path) -> dict:
    r = json.loads(Path(path).read_text())
    return r[0] if isinstance(r, list) else r


def _span(values, fmt: str) -> str:
    lo, hi = min(values), max(values)
    return format(lo, fmt) if format(lo, fmt) == format(hi, fmt) else f"{lo:{fmt}}-{hi:{fmt}}"


def table(entries: list[tuple[str, dict]]) -> str:
    """The Markdown table of the labelled benchmark results, one row per label (in order)."""
    by: dict[str, list[dict]] = {}
    for label, r in entries:
        by.setdefault(label, []).append(r)
    lines = ["| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    for label, rs in by.items():
        r0 = rs[0]
        cpu_use = [100.0 * r["cpu_ms_per_step"] / r["mean_step_ms"] for r in rs]
        lines.append("| " + " | ".join([
            label + (f" ({len(rs)} repeats)" if len(rs) > 1 else ""),
            f"{r0['n_fluid']} + {r0['n_wall']}",
            f"{r0['mean_neighbours']:.1f}",
            _span([r["step_ms"] for r in rs], ".2f"),
            _span([r["cpu_ms_per_step"] for r in rs], ".2f"),
            _span(cpu_use, ".0f") + " %",
            _span([r["fluid_particle_steps_per_s"] / 1e6 for r in rs], ".2f") + " M",
            _span([r["pair_interactions_per_s"] / 1e6 for r in rs], ".0f") + " M",
        ]) + " |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("entries", nargs="+", metavar="LABEL=FILE.json")
    p.add_argument("--out", type=Path)
    a = p.parse_args(argv)
    entries = []
    for e in a.entries:
        label, sep, path = e.partition("=")
        if not sep:
            p.error(f"{e!r}: expected LABEL=FILE.json")
        entries.append((label, _load(Path(path))))
    text = table(entries)
    if a.out:
        a.out.write_text(text)
    print(text, end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
