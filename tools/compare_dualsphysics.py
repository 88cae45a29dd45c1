"""taichi_sph beside DualSPHysics 5.4 (CPU) on the Lobovsky H = 300 mm tank, in 2D or 3D.

Runs both codes one after the other on this machine, over the same simulated window of the
``lobovsky_03`` dam break at the same particle spacing (default the first 0.6 s at 200 x 100
fluid particles, 2 threads each), and prints one table: steps, wall time, fluid
particle-steps per second, CPU use, peak memory, and the two ratios of the speed targets.
With ``--dimensions 3`` the tank is the experiment's in 3D (``lobovsky_03_3d``: 1.61 m long,
0.15 m broad, the 0.6 x 0.3 m column across the whole breadth, walls on five sides; default
spacing 10 mm, 60 x 30 x 15 fluid particles).

    python tools/compare_dualsphysics.py                       # the real comparison (about 6 min)
    python tools/compare_dualsphysics.py --window 0.05         # a smoke test
    python tools/compare_dualsphysics.py --skip-dualsphysics   # rerun taichi_sph only, reuse
                                                               # DualSPHysics's last result
    python tools/compare_dualsphysics.py --out cmp.md --out cmp.json
    python tools/compare_dualsphysics.py --dimensions 3 --dx 0.01 --window 0.3 --out cmp3d.json

DualSPHysics is not part of this repository. It is built from its public source by the peer
scripts in ``../shared/peers/dualsphysics/`` (``extract.sh``, ``build.sh``; see the README
there) into ``$DSPH_ROOT`` (default ``/tmp/dsph``). In 2D it is run here by the peer's
``run.sh``, which generates the same tank (``mkcase``, ``mkxml.py``) and runs the solver; in
3D by this repository's ``tools/dualsphysics/run3d.sh``, which does the same for the 3D tank
with ``mkcase3d`` (built by ``tools/dualsphysics/Makefile`` against the extracted sources in
``$DSPH_ROOT/src_tree``, before the measured run) and ``mkxml3d.py``. The 3D case's
parameters are those of DualSPHysics's 3D dam-break example with the 2D peer's Wendland
kernel and viscosity (see ``mkxml3d.py``); its side walls lie one spacing beyond the
round(B / dx) fluid rows across, so that both codes hold the same fluid particles (see
``mkcase3d.cpp``).

What is measured, per code (each the child process this tool starts):

* steps: the code's own count (taichi_sph: the run file's ``steps``; DualSPHysics: "Steps of
  simulation" in its log);
* loop wall time: the code's own timer of its time loop, start-up excluded (taichi_sph: the
  run file's ``wall_time_s``, Taichi's compilation excluded; DualSPHysics: its "Simulation
  Runtime"). The particle-steps per second and both ratios use it;
* process wall time: from the child's start to its end, everything included (for
  DualSPHysics the case generation by ``run.sh`` too, well under a second);
* CPU use: user + system CPU time of the child and all its descendants (``os.wait4``) over
  the process wall time, in % of one core (200 % = both cores of a 2-core machine busy);
* peak memory: the largest resident set size of the child or of any descendant it waited for
  (``os.wait4``'s ``ru_maxrss``), in MiB: the solver's own, the helpers' being far smaller;
* the surge front: the largest fluid x at a few times, from both codes' particle outputs
  (DualSPHysics's PART files read by the peer's ``partinfo``; taichi_sph's frames), beside
  taichi_sph's own front criterion (``analysis.front.surge_front``).

The ratios: fluid particle-steps/s of taichi_sph over DualSPHysics's (the target:
>= 2), and DualSPHysics's loop wall time over taichi_sph's for the same simulated time (>= 3).
Both codes write particle output at the same interval (0.01 s: DualSPHysics's TimeOut and
taichi_sph's ``output.frame_interval``, in 2D and 3D), so both pay for it.

Timings are comparable only when nothing else runs on the machine. To show whether it did, the
table gives, for each run, the CPU use of all other processes meanwhile ("others": the whole
machine's busy time from /proc/stat, less the child's), and flags a run where it exceeds 10 %
of a core as disturbed. On a virtual machine the hypervisor's steal counts among the others; the
column "host steal" gives it alone, as a share of the machine's CPU time (as the run summary of
``taichi_sph.simulate`` does). Each code's result is also kept as JSON in the work directory
(``--workdir``, by default ``$DSPH_ROOT/compare`` in 2D and ``$DSPH_ROOT/compare3d`` in 3D),
so that ``--skip-dualsphysics`` / ``--skip-taichi`` reuse the other one.
Reading the results needs numpy and h5py only; Taichi runs in the child process.
"""
from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import os
import platform
import re
import shlex
import subprocess
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
from taichi_sph.host import COUNTED, cpu_ticks, steal_share  # noqa: E402  (no Taichi in it)

CONFIG = REPO / "configs" / "lobovsky_03.toml"
CONFIG_3D = REPO / "configs" / "lobovsky_03_3d.toml"
RUN_3D = REPO / "tools" / "dualsphysics" / "run3d.sh"    # 3D: generates Lob3D (mkcase3d) and runs it
PEER_DIR = Path(os.environ.get("DSPH_PEER", REPO.parent / "shared" / "peers" / "dualsphysics"))
DSPH_ROOT = Path(os.environ.get("DSPH_ROOT", "/tmp/dsph"))
DSPH_EXE = "DualSPHysics5.4CPU_linux64"
DSPH_NAME = "Lob2D"                 # the case name run.sh gives mkcase
DSPH_NAME_3D = "Lob3D"              # the case name run3d.sh gives mkcase3d
SCENE_NAME = {2: "lobovsky_03", 3: "lobovsky_03_3d"}

DEFAULT_WINDOW_S = 0.6              # s simulated: the collapse and the first impact
DEFAULT_DX = 0.003                  # m: 200 x 100 fluid particles in the 600 x 300 mm column
DEFAULT_DX_3D = 0.01                # m: 60 x 30 x 15 fluid particles (lobovsky_03_3d's own)
DEFAULT_THREADS = 2
OUTPUT_INTERVAL_S = 0.01            # s between particle outputs, both codes (DualSPHysics's
                                    # official example and taichi_sph's default)
COLUMN_WIDTH = 0.6                  # m, lobovsky_03 (and mkcase's default -column:0.6:0.3)
COLUMN_HEIGHT = 0.3                 # m: y0, the time and length scale of eq. (17)
GRAVITY = 9.81                      # m/s^2, both codes
FRONT_T = (0.5, 1.0, 1.5, 2.0)      # T = t sqrt(g / y0) at which the fronts are compared
TARGET_STEPS_RATIO = 2.0            # the target: >= 2 x DualSPHysics's fluid particle-steps/s
TARGET_WALL_RATIO = 3.0             # the target: >= 3 x less wall time for the same window
RESULT_FILES = {"DualSPHysics": "dualsphysics.json", "taichi_sph": "taichi_sph.json"}
OTHER_CPU_WARN_PERCENT = 10.0      # other processes' CPU use during a run above which its
                                    # timing is flagged as disturbed (% of one core)
CAUTION = ("Timings are comparable only when nothing else runs on the machine: the column "
           "'others' is the CPU use of all other processes during each run (% of one core), the "
           "hypervisor's steal included; 'host steal' is that steal alone (% of the machine's CPU time).")


class CompareError(RuntimeError):
    """A run failed or its output could not be read; the message names what and where."""


# ----------------------------------------------------------------------------- measuring a child
def parse_proc_stat(text: str) -> tuple[float, float]:
    """(busy, total) CPU time in clock ticks, all cores, from the ``cpu`` line of
    ``/proc/stat`` (``taichi_sph.host.cpu_ticks``). Idle and iowait are not busy; steal (time
    the hypervisor gave to others) is, since it disturbs a timing too."""
    ticks = cpu_ticks(text)
    if ticks is None:
        raise ValueError("/proc/stat: no 'cpu' line with the eight counters")
    v = ticks[:COUNTED]
    return float(sum(v) - v[3] - v[4]), float(sum(v))


def machine_busy_s() -> float:
    """CPU seconds spent so far by the whole machine (all processes, all cores); NaN where
    /proc/stat cannot be read."""
    try:
        busy, _ = parse_proc_stat(Path("/proc/stat").read_text())
        return busy / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError):
        return float("nan")


@dataclass
class ChildUsage:
    """One finished child process: exit code, wall time (s), user and system CPU time (s) of
    the child and all the descendants it waited for, the CPU time (s) the whole machine
    spent meanwhile, the share of the machine's CPU time the hypervisor took meanwhile
    (``steal``; NaN where unknown), and the largest resident set size (KiB, Linux's unit of
    ``ru_maxrss``) of the child or any descendant it waited for."""
    returncode: int
    wall_s: float
    user_s: float
    sys_s: float
    machine_busy_s: float = float("nan")
    steal: float = float("nan")
    max_rss_kib: float = float("nan")    # ru_maxrss: the largest RSS of the child or a descendant

    @property
    def peak_rss_mib(self) -> float:
        return self.max_rss_kib / 1024.0

    @property
    def cpu_s(self) -> float:
        return self.user_s + self.sys_s

    @property
    def cpu_percent(self) -> float:
        """CPU use in % of one core over the child's wall time."""
        return 100.0 * self.cpu_s / self.wall_s if self.wall_s > 0 else float("nan")

    @property
    def others_percent(self) -> float:
        """CPU use of every other process while the child ran, in % of one core."""
        if not self.wall_s > 0 or math.isnan(self.machine_busy_s):
            return float("nan")
        return 100.0 * max(self.machine_busy_s - self.cpu_s, 0.0) / self.wall_s


def run_measured(cmd, *, log: Path | None = None, env=None, cwd=None) -> ChildUsage:
    """Runs ``cmd`` as a child process (stdout and stderr to ``log``, else discarded) and
    returns its :class:`ChildUsage`, from ``os.wait4`` on that one child: its own CPU time
    and peak memory and those of the descendants it reaped, and nothing of this process or of
    other children."""
    out = open(log, "w") if log is not None else subprocess.DEVNULL
    try:
        busy0, ticks0 = machine_busy_s(), cpu_ticks()
        t0 = time.perf_counter()
        proc = subprocess.Popen([str(c) for c in cmd], stdout=out, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, env=env, cwd=cwd)
        try:
            _, status, ru = os.wait4(proc.pid, 0)
        except BaseException:
            proc.kill()
            proc.wait()
            raise
        wall = time.perf_counter() - t0
        busy = machine_busy_s() - busy0
        steal = steal_share(ticks0, cpu_ticks())
        proc.returncode = os.waitstatus_to_exitcode(status)   # so Popen does not wait again
    finally:
        if log is not None:
            out.close()
    return ChildUsage(returncode=proc.returncode, wall_s=wall, user_s=ru.ru_utime, sys_s=ru.ru_stime,
                      machine_busy_s=busy, steal=float("nan") if steal is None else steal,
                      max_rss_kib=float(ru.ru_maxrss))


# ----------------------------------------------------------------------------- one code's result
@dataclass
class CodeRun:
    """One code's run over the window, as measured here (also kept as JSON in the work dir)."""
    code: str
    version: str
    threads: int
    window_s: float
    dx: float
    n_fluid: int
    steps: int
    loop_wall_s: float
    process_wall_s: float
    cpu_s: float
    started: str                      # ISO date and time (UTC) of the run's start
    load_before: float                # 1-minute load average just before the run
    others_percent: float = float("nan")   # other processes' CPU use during the run, % of a core
    host_steal_percent: float = float("nan")   # the hypervisor's steal during it, % of the machine
    fronts: list = field(default_factory=list)   # [t s, largest fluid x m, own front x m or None]
    notes: list = field(default_factory=list)
    dimensions: int = 2
    peak_rss_mib: float = float("nan")    # the largest RSS of the child or a descendant, MiB

    @property
    def fluid_particle_steps_per_s(self) -> float:
        return self.n_fluid * self.steps / self.loop_wall_s if self.loop_wall_s > 0 else float("nan")

    @property
    def cpu_percent(self) -> float:
        return 100.0 * self.cpu_s / self.process_wall_s if self.process_wall_s > 0 else float("nan")

    def to_json(self) -> dict:
        d = asdict(self)
        d["fluid_particle_steps_per_s"] = self.fluid_particle_steps_per_s
        d["cpu_percent"] = self.cpu_percent
        return d

    @classmethod
    def from_json(cls, d: dict) -> "CodeRun":
        names = cls.__dataclass_fields__
        return cls(**{k: v for k, v in d.items() if k in names})


def ratios(taichi: CodeRun | None, dsph: CodeRun | None) -> dict:
    """The two ratios of the speed targets: taichi_sph's fluid particle-steps/s over DualSPHysics's
    (``steps_rate``), and DualSPHysics's loop wall time over taichi_sph's (``wall_time``).
    NaN where a run is missing; ``comparable`` is False unless both ran the same window at the
    same spacing and thread count in as many dimensions."""
    if taichi is None or dsph is None:
        return {"steps_rate": float("nan"), "wall_time": float("nan"), "comparable": False}
    same = (math.isclose(taichi.window_s, dsph.window_s) and math.isclose(taichi.dx, dsph.dx)
            and taichi.threads == dsph.threads and taichi.dimensions == dsph.dimensions)
    return {"steps_rate": taichi.fluid_particle_steps_per_s / dsph.fluid_particle_steps_per_s,
            "wall_time": dsph.loop_wall_s / taichi.loop_wall_s, "comparable": same}


# ----------------------------------------------------------------------------- the report
def _num(x: float, fmt: str) -> str:
    return "n/a" if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, fmt)


def _pct(x: float, fmt: str = ".1f") -> str:
    """A percentage for the table, "n/a" where unknown (an older kept result, or not Linux)."""
    s = _num(x, fmt)
    return s if s == "n/a" else s + " %"


def _mib(x: float) -> str:
    """A peak memory for the table, "n/a" where unknown (an older kept result)."""
    s = _num(x, ",.0f")
    return s if s == "n/a" else s + " MiB"


def front_rows(taichi: CodeRun | None, dsph: CodeRun | None, *, window_s: float) -> list[dict]:
    """The surge fronts at the output times nearest to those of :data:`FRONT_T` inside the
    window, and at the window's last output, for each code that has an output within a
    quarter of an output interval of that time (both write every :data:`OUTPUT_INTERVAL_S`)."""
    t_scale = math.sqrt(COLUMN_HEIGHT / GRAVITY)
    grid = OUTPUT_INTERVAL_S
    last = math.floor(window_s / grid + 1e-6) * grid
    times = sorted({round(round(T * t_scale / grid) * grid, 9) for T in FRONT_T} | {round(last, 9)})
    times = [t for t in times if t <= last + 1e-9]

    def at(run, t):
        if run is None or not run.fronts:
            return None
        best = min(run.fronts, key=lambda f: abs(f[0] - t))
        return best if abs(best[0] - t) <= grid / 4 else None

    def X(x):
        return None if x is None else (x - COLUMN_WIDTH) / COLUMN_HEIGHT

    rows = []
    for t in times:
        a, b = at(dsph, t), at(taichi, t)
        if a is None and b is None:
            continue
        rows.append({"t_s": t, "T": t / t_scale,
                     "X_max_dualsphysics": X(a[1]) if a else None,
                     "X_max_taichi_sph": X(b[1]) if b else None,
                     "X_front_taichi_sph": X(b[2]) if b and len(b) > 2 else None})
    return rows


def report(runs: dict, *, window_s: float, machine: dict, date: str, dimensions: int = 2) -> dict:
    """Everything the table shows, as one JSON-able dict."""
    t, d = runs.get("taichi_sph"), runs.get("DualSPHysics")
    return {"date": date, "window_s": window_s, "dimensions": dimensions, "scene": SCENE_NAME[dimensions],
            "machine": machine,
            "runs": {k: v.to_json() for k, v in runs.items() if v is not None},
            "ratios": ratios(t, d), "fronts": front_rows(t, d, window_s=window_s),
            "targets": {"steps_rate": TARGET_STEPS_RATIO, "wall_time": TARGET_WALL_RATIO},
            "caution": CAUTION}


def markdown(rep: dict) -> str:
    """The report as Markdown (also what is printed)."""
    m = rep["machine"]
    scene = rep.get("scene", SCENE_NAME[2])
    lines = [f"# taichi_sph beside DualSPHysics: the first {rep['window_s']:g} s of {scene}",
             "",
             f"Date: {rep['date']}. Machine: {m['cores']} cores, {m['cpu_model']}, {m['os']}.",
             "", CAUTION, "",
             "| code | version | threads | steps | loop wall time | process wall time "
             "| fluid particle-steps/s | CPU use | others | host steal | peak memory |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for name in ("DualSPHysics", "taichi_sph"):
        r = rep["runs"].get(name)
        if r is None:
            lines.append(f"| {name} | not run | | | | | | | | | |")
            continue
        lines.append(f"| {name} | {r['version']} | {r['threads']} | {r['steps']:,} "
                     f"| {r['loop_wall_s']:.1f} s | {r['process_wall_s']:.1f} s "
                     f"| {_num(r['fluid_particle_steps_per_s'] / 1e6, '.2f')} M "
                     f"| {_num(r['cpu_percent'], '.0f')} % | {_num(r['others_percent'], '.0f')} % "
                     f"| {_pct(r.get('host_steal_percent', float('nan')))} "
                     f"| {_mib(r.get('peak_rss_mib', float('nan')))} |")
    q = rep["ratios"]
    lines += ["",
              f"- fluid particle-steps/s, taichi_sph / DualSPHysics: **{_num(q['steps_rate'], '.2f')}** "
              f"(target >= {rep['targets']['steps_rate']:g})",
              f"- wall time for the same simulated time, DualSPHysics / taichi_sph: "
              f"**{_num(q['wall_time'], '.2f')}** (target >= {rep['targets']['wall_time']:g})"]
    if not q["comparable"] and not math.isnan(q["steps_rate"]):
        lines.append("- NOT comparable: the two runs differ in window, spacing, threads or dimensions")
    busy = [n for n, r in rep["runs"].items() if not r["others_percent"] <= OTHER_CPU_WARN_PERCENT]
    if busy:
        lines.append(f"- DISTURBED: other processes or the host used more than {OTHER_CPU_WARN_PERCENT:g} % of a core "
                     f"(or it is unknown) during the run of {' and '.join(busy)}: not a timing to quote")
    for name in ("DualSPHysics", "taichi_sph"):
        r = rep["runs"].get(name)
        if r is not None:
            lines.append(f"- {name}: started {r['started']}, {r['n_fluid']:,} fluid particles "
                         f"in {r.get('dimensions', 2)}D, dx {r['dx'] * 1e3:g} mm, {r['window_s']:g} s simulated, "
                         f"load average {r['load_before']:.2f} before")
            lines += [f"  - {n}" for n in r["notes"]]
    lines += ["", "Loop wall time: each code's own timer of its time loop (start-up and Taichi's "
              "compilation excluded); particle-steps/s and both ratios use it. Process wall time "
              "and CPU use (user + system CPU time over process wall time, % of one core) are "
              "those of the child process and its descendants; peak memory is the largest "
              "resident set size among them."]
    if rep["fronts"]:
        lines += ["", "Surge front X = (x - W) / y0: the largest fluid x in each code's particle "
                  "output, and taichi_sph's own front criterion (bed contact, no detached "
                  "droplets). The codes' lattices differ by half a spacing (DualSPHysics's fluid "
                  "centres at dp..W, taichi_sph's at dx/2..W - dx/2).", "",
                  "| t (s) | T | X max, DualSPHysics | X max, taichi_sph | X front, taichi_sph |",
                  "|---|---|---|---|---|"]
        for f in rep["fronts"]:
            lines.append(f"| {f['t_s']:.3f} | {f['T']:.2f} | {_num(f['X_max_dualsphysics'], '.3f')} "
                         f"| {_num(f['X_max_taichi_sph'], '.3f')} | {_num(f['X_front_taichi_sph'], '.3f')} |")
    return "\n".join(lines) + "\n"


# ----------------------------------------------------------------------------- the machine
def machine_info() -> dict:
    model = platform.processor() or "unknown CPU"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cores": os.cpu_count(), "cpu_model": model,
            "os": f"{platform.system()} {platform.release()}", "python": platform.python_version()}


def load_average() -> float:
    try:
        return os.getloadavg()[0]
    except OSError:
        return float("nan")


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M:%S UTC")


def git_describe(path: Path) -> str:
    try:
        out = subprocess.run(["git", "-C", str(path), "describe", "--always", "--dirty"],
                             capture_output=True, text=True, timeout=10)
        return out.stdout.strip() if out.returncode == 0 else "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


# ----------------------------------------------------------------------------- DualSPHysics
SUMMARY_RE = re.compile(r"^SUMMARY (.*)$", re.M)


def parse_summary(text: str) -> dict:
    """The ``key=value`` fields of run.sh's last ``SUMMARY`` line (values as strings)."""
    found = SUMMARY_RE.findall(text)
    if not found:
        raise CompareError("run.sh printed no SUMMARY line")
    return dict(kv.split("=", 1) for kv in found[-1].split() if "=" in kv)


def parse_partinfo(text: str) -> list[list[float]]:
    """[time s, front x m] of each line of ``partinfo``'s output (columns: part time npok
    nfluid front_x ...; '#' lines are the header)."""
    rows = []
    for line in text.splitlines():
        cols = line.split()
        if not cols or cols[0].startswith("#"):
            continue
        if len(cols) < 5:
            raise CompareError(f"partinfo: unexpected line {line!r}")
        rows.append([float(cols[1]), float(cols[4])])
    return rows


def dsph_version(log_text: str) -> str:
    """DualSPHysics's version as its log states it (e.g. ``v5.4.355 (...)``)."""
    m = re.search(r"DualSPHysics\S*\s+(v\d+(?:\.\d+)+[^\n]*)", log_text)
    return m.group(1).strip() if m else "unknown version"


def dsph_commit(git_dir: str | None) -> str:
    if not git_dir:
        return ""
    try:
        out = subprocess.run(["git", "--git-dir", git_dir, "log", "-1", "--format=%h"],
                             capture_output=True, text=True, timeout=10)
        return out.stdout.strip() if out.returncode == 0 else ""
    except (OSError, subprocess.SubprocessError):
        return ""


def dsph_script(args) -> Path:
    """The script that generates the case and runs DualSPHysics: the peer's run.sh in 2D, this
    repository's tools/dualsphysics/run3d.sh in 3D (both take DP TMAX THREADS OUTDIR TOUT and
    print the same SUMMARY line)."""
    return args.peer / "run.sh" if args.dimensions == 2 else RUN_3D


def dsph_command(args, out: Path) -> list:
    """The measured command of DualSPHysics's run: the case at ``args.dx`` over the window, PART
    files every :data:`OUTPUT_INTERVAL_S`, into ``out``."""
    return ["bash", dsph_script(args), repr(args.dx), repr(args.window), args.threads, out,
            repr(OUTPUT_INTERVAL_S)]


def build_mkcase3d(args) -> None:
    """Builds (or finds up to date) mkcase3d in ``$DSPH_ROOT/bin`` before the measured run, so
    that no compilation counts in DualSPHysics's process wall time."""
    mk = subprocess.run(["make", "-s", "-C", str(RUN_3D.parent), f"DSPH_ROOT={args.dsph_root}"],
                        capture_output=True, text=True)
    if mk.returncode != 0:
        raise CompareError("DualSPHysics: building mkcase3d with tools/dualsphysics/Makefile failed "
                           f"(DualSPHysics's sources extracted in {args.dsph_root / 'src_tree'}?):\n"
                           + (mk.stderr or mk.stdout).strip())


def run_dualsphysics(args, workdir: Path) -> CodeRun:
    script = dsph_script(args)
    exe = args.dsph_root / "bin" / DSPH_EXE
    if not script.exists():
        raise CompareError(f"DualSPHysics: the peer scripts are not in {args.peer} (no run.sh); "
                           "pass --peer DIR or set DSPH_PEER, or pass --skip-dualsphysics")
    for f, how in ((exe, "build.sh"), (args.dsph_root / "bin" / "partinfo", "build.sh gen")):
        if not f.exists():
            raise CompareError(f"DualSPHysics: {f} not found; build it with {args.peer / how} (see the README "
                               "there; --dsph-root names another build), or pass --skip-dualsphysics")
    if args.dimensions == 3:
        build_mkcase3d(args)
    name = DSPH_NAME if args.dimensions == 2 else DSPH_NAME_3D
    out = workdir / "dualsphysics"
    env = dict(os.environ, DSPH_ROOT=str(args.dsph_root))
    log = workdir / "dualsphysics.log"
    started, load = _now(), load_average()
    print(f"DualSPHysics: {args.window:g} s at dp = {args.dx:g} m in {args.dimensions}D on {args.threads} "
          f"threads (log: {log}) ...", file=sys.stderr, flush=True)
    use = run_measured(dsph_command(args, out), log=log, env=env)
    text = log.read_text(errors="replace")
    if use.returncode != 0:
        raise CompareError(f"DualSPHysics: {script.name} exited with {use.returncode}; see {log}:\n"
                           + "\n".join(text.splitlines()[-15:]))
    s = parse_summary(text)
    solver_log = out / "out" / "Run.out"
    solver_text = solver_log.read_text(errors="replace") if solver_log.exists() else text
    case = dict(line.split("=", 1) for line in (out / f"{name}_case.txt").read_text().splitlines()
                if "=" in line and not line.startswith("#"))
    try:
        steps = int(s["steps"])
        loop = float(s["solver_sim_runtime_s"])
        n_fluid = int(case["nfluid"])
    except (KeyError, ValueError) as exc:
        raise CompareError(f"DualSPHysics: could not read steps, runtime or fluid count ({exc}) "
                           f"from {log} and {out / (name + '_case.txt')}") from None
    pi = subprocess.run([str(args.dsph_root / "bin" / "partinfo"), str(out / "out" / "data")],
                        capture_output=True, text=True)
    if pi.returncode != 0:
        raise CompareError(f"partinfo failed on {out / 'out' / 'data'}: {pi.stderr.strip()}")
    fronts = parse_partinfo(pi.stdout)
    version = dsph_version(solver_text)
    commit = dsph_commit(args.dsph_git)
    notes = [f"command: {shlex.join([script.name, repr(args.dx), repr(args.window), str(args.threads), str(out)])}",
             f"{int(s.get('particles', 0)) - n_fluid if s.get('particles', '').isdigit() else '?'} "
             f"boundary particles, {s.get('excluded', '?')} fluid particles excluded during the run"]
    return CodeRun(code="DualSPHysics", version=f"{version}{' at ' + commit if commit else ''} CPU",
                   threads=args.threads, window_s=args.window, dx=args.dx, n_fluid=n_fluid, steps=steps,
                   loop_wall_s=loop, process_wall_s=use.wall_s, cpu_s=use.cpu_s, started=started,
                   load_before=load, others_percent=use.others_percent,
                   host_steal_percent=100.0 * use.steal, fronts=fronts, notes=notes,
                   dimensions=args.dimensions, peak_rss_mib=use.peak_rss_mib)


# ----------------------------------------------------------------------------- taichi_sph
def taichi_fronts(run_file: Path) -> list[list[float]]:
    """[time s, largest fluid x m, surge_front x m] of every frame of a run (numpy and h5py)."""
    import numpy as np

    from taichi_sph.analysis.front import surge_front
    from taichi_sph.io.runfile import RunFile

    rows = []
    with RunFile(run_file) as rf:
        dx = float(rf.attrs["dx"])
        h = float(rf.attrs.get("h", dx))
        for k in range(rf.n_frames):
            fr = rf.frame(k)
            pos = np.asarray(fr["position"], dtype=float)
            rows.append([fr["time"], float(np.nanmax(pos[:, 0])), surge_front(pos, dx=dx, h=h)])
    return rows


def taichi_command(args, out: Path) -> list:
    """The measured command of taichi_sph's run: ``args.config`` at ``args.dx`` to the window's
    end, frames every :data:`OUTPUT_INTERVAL_S` (DualSPHysics's TimeOut), into ``out``."""
    return [sys.executable, "-m", "taichi_sph.simulate", str(args.config), "--set", f"time.t_end={args.window!r}",
            "--set", f"numerics.dx={args.dx!r}", "--set", f"output.frame_interval={OUTPUT_INTERVAL_S!r}",
            "--out", str(out), "--threads", str(args.threads), "--overwrite", "--no-progress"]


def run_taichi(args, workdir: Path) -> CodeRun:
    out = workdir / "taichi_sph"
    log = workdir / "taichi_sph.log"
    cmd = taichi_command(args, out)
    started, load = _now(), load_average()
    print(f"taichi_sph: {args.window:g} s at dx = {args.dx:g} m in {args.dimensions}D on {args.threads} "
          f"threads (log: {log}) ...", file=sys.stderr, flush=True)
    use = run_measured(cmd, log=log, cwd=REPO)
    if use.returncode != 0:
        tail = "\n".join(log.read_text(errors="replace").splitlines()[-15:])
        raise CompareError(f"taichi_sph: simulate exited with {use.returncode}; see {log}:\n{tail}")
    from taichi_sph.io.runfile import RunFile

    run_file = out / "run.h5"
    with RunFile(run_file) as rf:
        a = rf.attrs
    if int(a.get("dimensions", 2)) != args.dimensions:
        raise CompareError(f"taichi_sph: {args.config} is a {int(a.get('dimensions', 2))}D scene, "
                           f"not {args.dimensions}D (--dimensions {args.dimensions}); pass --config")
    tv = a.get("taichi_version", "?")
    tv = tv if isinstance(tv, str) else ".".join(str(int(v)) for v in tv)     # stored as [1, 7, 4]
    notes = [f"command: {shlex.join(['python'] + [str(c) for c in cmd[1:]])}",
             f"{a.get('n_wall', '?')} wall particles, {a.get('precision', '?')}, arch {a.get('arch', '?')}, "
             f"Taichi {tv}, status {a.get('status', '?')}"]
    return CodeRun(code="taichi_sph", version=str(a.get("code_version", git_describe(REPO))),
                   threads=args.threads, window_s=args.window, dx=args.dx, n_fluid=int(a["n_fluid"]),
                   steps=int(a["steps"]), loop_wall_s=float(a["wall_time_s"]), process_wall_s=use.wall_s,
                   cpu_s=use.cpu_s, started=started, load_before=load, others_percent=use.others_percent,
                   host_steal_percent=100.0 * use.steal, fronts=taichi_fronts(run_file),
                   notes=notes, dimensions=args.dimensions, peak_rss_mib=use.peak_rss_mib)


# ----------------------------------------------------------------------------- command line
def _positive(kind):
    def parse(s):
        v = kind(s)
        if not v > 0:
            raise argparse.ArgumentTypeError(f"must be positive, got {s}")
        return v
    return parse


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--dimensions", type=int, choices=(2, 3), default=2,
                   help="2: the 2D tank (lobovsky_03, DualSPHysics by the peer's run.sh; the default); "
                        "3: the 3D tank (lobovsky_03_3d, DualSPHysics by tools/dualsphysics/run3d.sh)")
    p.add_argument("--window", type=_positive(float), default=DEFAULT_WINDOW_S,
                   help=f"simulated time, s (default {DEFAULT_WINDOW_S})")
    p.add_argument("--dx", "--dp", dest="dx", type=_positive(float), default=None,
                   help=f"particle spacing of both codes, m (default {DEFAULT_DX} in 2D: 200 x 100 fluid "
                        f"particles; {DEFAULT_DX_3D} in 3D: 60 x 30 x 15)")
    p.add_argument("--threads", type=_positive(int), default=DEFAULT_THREADS,
                   help=f"CPU threads of each code (default {DEFAULT_THREADS})")
    p.add_argument("--skip-dualsphysics", action="store_true",
                   help="do not run DualSPHysics; reuse its last result in the work directory, if any")
    p.add_argument("--skip-taichi", action="store_true",
                   help="do not run taichi_sph; reuse its last result in the work directory, if any")
    p.add_argument("--out", type=Path, action="append", default=[], metavar="FILE",
                   help="also write the table to FILE: .json (everything) or .md (Markdown); repeatable")
    p.add_argument("--workdir", type=Path, default=None,
                   help="where both runs and their results go (default $DSPH_ROOT/compare in 2D, "
                        "$DSPH_ROOT/compare3d in 3D, outside the repo)")
    p.add_argument("--config", type=Path, default=None,
                   help="taichi_sph's scene (default lobovsky_03 in 2D, lobovsky_03_3d in 3D)")
    p.add_argument("--peer", type=Path, default=PEER_DIR,
                   help="the DualSPHysics peer scripts (default $DSPH_PEER or ../shared/peers/dualsphysics)")
    p.add_argument("--dsph-root", type=Path, default=DSPH_ROOT,
                   help="DualSPHysics's build root with bin/ and src_tree/ (default $DSPH_ROOT or /tmp/dsph)")
    p.add_argument("--dsph-git", default=os.environ.get("DSPH_GIT"),
                   help="the git directory DualSPHysics was extracted from, for its commit (default $DSPH_GIT)")
    args = p.parse_args(argv)
    three = args.dimensions == 3
    if args.dx is None:
        args.dx = DEFAULT_DX_3D if three else DEFAULT_DX
    if args.config is None:
        args.config = CONFIG_3D if three else CONFIG
    if args.workdir is None:
        args.workdir = DSPH_ROOT / ("compare3d" if three else "compare")
    for f in args.out:
        if f.suffix not in (".json", ".md"):
            p.error(f"--out {f}: the file name must end in .json or .md")
    return args


def main(argv=None) -> int:
    args = parse_args(argv)
    args.workdir.mkdir(parents=True, exist_ok=True)
    runs: dict[str, CodeRun | None] = {}
    jobs = (("DualSPHysics", args.skip_dualsphysics, run_dualsphysics),
            ("taichi_sph", args.skip_taichi, run_taichi))
    try:
        for name, skip, fn in jobs:
            keep = args.workdir / RESULT_FILES[name]
            if skip:
                runs[name] = CodeRun.from_json(json.loads(keep.read_text())) if keep.exists() else None
                if runs[name] is not None:
                    runs[name].notes.append(f"reused from {keep} (--skip-{name.split('_')[0].lower()})")
                continue
            runs[name] = fn(args, args.workdir)
            keep.write_text(json.dumps(runs[name].to_json(), indent=1) + "\n")
    except CompareError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    rep = report(runs, window_s=args.window, machine=machine_info(), date=_now(), dimensions=args.dimensions)
    text = markdown(rep)
    print(text, end="")
    for f in args.out:
        f.write_text(json.dumps(rep, indent=1) + "\n" if f.suffix == ".json" else text)
        print(f"written: {f}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
