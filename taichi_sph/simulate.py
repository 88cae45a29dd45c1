"""Run one scene: ``python -m taichi_sph.simulate CONFIG [--out DIR] [--arch ARCH] [--set KEY=VALUE ...]``.

The run, step by step:
  1. load and validate the scene (``config.load_scene``), check the output directory;
  2. start Taichi on the requested backend (``backend.init``);
  3. build the particles, walls, sensors and grid (``scene``, ``solver.Solver``);
  4. create the run file (``runfile``) and the recorder (``recorder``);
  5. step to t_end: sensors every few steps, frames every frame_interval, blow-up checks every
     check_interval steps, checkpoints every checkpoint_interval seconds of wall time;
  6. flush, write the final attributes and the XDMF sidecar, print the summary.

Exit codes: 0 finished, 2 bad input (nothing written), 3 the run went unstable (everything
recorded so far is kept), 130 interrupted by SIGINT/SIGTERM (a checkpoint is written; rerun
with --resume).
"""
from __future__ import annotations

import argparse
import math
import shutil
import signal
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import backend
from .config import ConfigError, Scene, load_scene, loads_scene

EXIT_OK, EXIT_INPUT, EXIT_UNSTABLE, EXIT_INTERRUPTED = 0, 2, 3, 130
RUN_NAME = "run.h5"
SPEED_FAR_ABOVE_SOUND = 1.0   # |v| > this x c0 means the weakly compressible model has broken down


class UnstableRun(RuntimeError):
    def __init__(self, message: str, step: int, time_s: float):
        super().__init__(message)
        self.step, self.time_s = step, time_s


class Interrupted(RuntimeError):
    pass


@dataclass
class RunSummary:
    name: str
    out_dir: Path
    run_file: Path
    n_fluid: int
    n_wall: int
    steps: int
    t_end: float
    wall_time_s: float
    compile_time_s: float
    arch: str
    status: str
    message: str = ""
    notes: list[str] = field(default_factory=list)

    @property
    def particle_steps_per_s(self) -> float:
        return (self.n_fluid + self.n_wall) * self.steps / max(self.wall_time_s, 1e-9)

    @property
    def fluid_steps_per_s(self) -> float:
        return self.n_fluid * self.steps / max(self.wall_time_s, 1e-9)

    def text(self) -> str:
        return (f"{self.name}: {self.status}; {self.n_fluid} fluid + {self.n_wall} wall particles, "
                f"{self.steps} steps to t = {self.t_end:.4g} s in {self.wall_time_s:.1f} s "
                f"(+{self.compile_time_s:.1f} s start-up) on {self.arch}: "
                f"{self.particle_steps_per_s / 1e6:.2f} M particle-steps/s "
                f"({self.fluid_steps_per_s / 1e6:.2f} M fluid)\n  run file: {self.run_file}")


# ----------------------------------------------------------------------------- checks before running
def planned_bytes(scene: Scene, n_fluid: int, n_sensors: int) -> int:
    """Disk the run file will need: frames of 6 float32 per particle, plus the sensor series."""
    d = scene.derived()
    fi = scene.output.frame_interval
    frames = int(scene.time.t_end / fi) + 1 if fi > 0 else 0
    samples = d.n_steps // scene.sensors.interval + 1
    return frames * n_fluid * 6 * 4 + samples * (n_sensors * 4 + 16) + (1 << 20)


def prepare_out_dir(out: Path, overwrite: bool, resume: bool) -> None:
    run = out / RUN_NAME
    if run.exists() and not (overwrite or resume):
        raise ConfigError(f"{out} already holds a run ({run.name}); pass --overwrite to replace it "
                          "or --resume to continue it")
    if resume and not run.exists():
        raise ConfigError(f"--resume: {out} holds no run to continue")
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".write_test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise ConfigError(f"cannot write to the output directory {out}: {exc.strerror or exc}") from None


def check_disk(out: Path, need: int) -> None:
    free = shutil.disk_usage(out).free
    if need > free:
        raise ConfigError(f"the run needs about {need / 2**20:.0f} MiB in {out} but only "
                          f"{free / 2**20:.0f} MiB are free; raise 'output.frame_interval' or free space")


# ----------------------------------------------------------------------------- the run
def run(scene: Scene, out_dir: Path | None = None, arch: str = "cpu", threads: int | None = None,
        overwrite: bool = False, resume: bool = False, progress: bool | None = None,
        stop_after_steps: int | None = None, log=print) -> RunSummary:
    """Run a scene to its end; return the summary. Raises ConfigError on bad input and
    UnstableRun when the run blows up (after recording what it had)."""
    out = Path(out_dir) if out_dir is not None else Path("runs") / scene.name
    prepare_out_dir(out, overwrite, resume)
    t_start = time.perf_counter()
    info = backend.init(arch, scene.numerics.precision, threads=threads)
    from .recorder import Recorder, read_checkpoint
    from .runfile import RunWriter
    from .solver import Solver

    solver = Solver(scene, is_cpu=info["is_cpu"])
    check_disk(out, planned_bytes(scene, solver.n_fluid, solver.n_sensors))
    d = scene.derived()
    run_path = out / RUN_NAME
    attrs = {"config_toml": scene.to_toml(), "name": scene.name, "dx": scene.numerics.dx, "h": d.h,
             "rho0": scene.fluid.rho0, "c0": d.c0, "g": scene.fluid.gravity, "dt": d.dt,
             "column_width": scene.column.width, "column_height": scene.column.height,
             "wall_x": scene.tank.length, "tank_height": scene.tank.height,
             "walls": ",".join(scene.tank.walls), "n_fluid": solver.n_fluid, "n_wall": solver.n_wall,
             "arch": info["arch"], "precision": scene.numerics.precision,
             "taichi_version": info["taichi_version"], "steps": 0, "wall_time_s": 0.0,
             "t_end": scene.time.t_end, "sensor_interval": scene.sensors.interval,
             "hydrostatic_correction": int(scene.sensors.hydrostatic_correction),
             "sensor_reference": "gauge pressure (0 at the free surface), fluid particles only, eq. (14)"}
    wall_time_before = 0.0
    if resume:
        ck = read_checkpoint(out)
        if ck is None:
            raise ConfigError(f"--resume: {out} has no checkpoint to continue from")
        if str(ck["config_toml"]) != scene.to_toml():
            raise ConfigError(f"--resume: the scene differs from the one the run in {out} started with; "
                              "resume with the same CONFIG and --set options")
        writer = RunWriter.append(run_path)
        writer.truncate(int(ck["n_samples"]), int(ck["n_frames"]))
        solver.load_state(ck, int(ck["step_count"]))
        wall_time_before = float(ck["wall_time"])
        log(f"resuming {scene.name} at step {solver.step_count} (t = {solver.time:.4g} s)")
    else:
        (out / "scene.toml").write_text(scene.to_toml())
        writer = RunWriter.create(run_path, attrs, solver.sensor_layout.as_dict(), solver.wall_x0,
                                  solver.n_fluid)
    rec = Recorder(solver, writer, out)
    if resume:
        rec.next_frame = int(ck["next_frame"])

    stop = {"signal": None}

    def on_signal(signum, _frame):
        stop["signal"] = signum

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)} \
        if _main_thread() else {}
    if not solver.started:
        solver.start()
    compile_s = time.perf_counter() - t_start
    n_total = d.n_steps
    show = scene.output.progress if progress is None else progress
    bar = _Progress(n_total, solver.step_count, scene, enabled=show)
    t_loop = time.perf_counter()
    last_ck = t_loop
    last_good = None
    status, message = "finished", ""
    try:
        while solver.step_count < n_total:
            if rec.frame_due():
                rec.write_frame()
            solver.step(rec.sensor_slot())
            rec.after_step()
            if solver.step_count % scene.numerics.check_interval == 0 or solver.step_count == n_total:
                _check(solver, scene)
                last_good = solver.step_count
                bar.update(solver.step_count)
                ci = scene.output.checkpoint_interval
                if ci > 0 and time.perf_counter() - last_ck > ci:
                    rec.checkpoint(wall_time_before + time.perf_counter() - t_loop)
                    last_ck = time.perf_counter()
            if stop["signal"] is not None:
                raise Interrupted(f"stopped by signal {stop['signal']}")
            if stop_after_steps is not None and solver.step_count >= stop_after_steps:
                raise Interrupted("stopped after the requested number of steps")
        if rec.frame_due():
            rec.write_frame()
    except UnstableRun as exc:
        status, message = "unstable", str(exc)
    except Interrupted as exc:
        status, message = "interrupted", str(exc)
    finally:
        bar.close()
        for s, h in old.items():
            signal.signal(s, h)
    wall = wall_time_before + time.perf_counter() - t_loop
    if status == "unstable":
        rec.flush_sensors()
        try:
            rec.write_frame()           # the state that failed the check, for inspection
        except Exception:               # noqa: BLE001 - a broken state must not hide the message
            pass
    else:
        rec.checkpoint(wall)
    writer.set_attrs(steps=solver.step_count, wall_time_s=wall, status=status, message=message)
    writer.close()
    _write_sidecars(run_path)
    summary = RunSummary(name=scene.name, out_dir=out, run_file=run_path, n_fluid=solver.n_fluid,
                         n_wall=solver.n_wall, steps=solver.step_count, t_end=solver.time,
                         wall_time_s=wall, compile_time_s=compile_s, arch=info["arch"], status=status,
                         message=message)
    if status == "unstable":
        raise UnstableRun(message, solver.step_count, solver.time)
    return summary


def _main_thread() -> bool:
    import threading
    return threading.current_thread() is threading.main_thread()


def _check(solver, scene: Scene) -> None:
    """The cheap on-device blow-up check; raises UnstableRun with a diagnosis."""
    d = solver.check()
    t, n = solver.time, solver.step_count
    T = t / scene.derived().time_scale
    where = f"at t = {t:.4g} s (T = {T:.3f}), step {n}"
    hints = ("try a smaller 'numerics.cfl', a larger 'numerics.sound_speed_factor' or 'numerics.alpha', "
             "or a finer 'numerics.dx'")
    c0 = solver.prm.c0
    r = scene.numerics.max_density_ratio
    if d.non_finite:
        raise UnstableRun(f"{d.non_finite} fluid particles have non-finite values {where}; {hints}", n, t)
    if d.rho_max > r or d.rho_min < 1.0 / r:
        raise UnstableRun(f"density ratio rho/rho0 reached [{d.rho_min:.3f}, {d.rho_max:.3f}] {where}, "
                          f"outside [1/{r}, {r}] ('numerics.max_density_ratio'); {hints}", n, t)
    if d.v_max > SPEED_FAR_ABOVE_SOUND * c0:
        raise UnstableRun(f"a fluid particle moves at {d.v_max:.3g} m/s {where}, faster than the sound "
                          f"speed c0 = {c0:.3g} m/s; raise 'numerics.sound_speed_factor' or lower the cfl", n, t)
    if d.gone and scene.has_right_wall:
        raise UnstableRun(f"{d.gone} fluid particles left the domain {where} (above 'tank.height' = "
                          f"{scene.tank.height} m or through a wall); raise 'tank.height' if the jet "
                          f"overtops the walls, else {hints}", n, t)


def _write_sidecars(run_path: Path) -> None:
    try:
        from .xdmf import write_xdmf
    except ImportError:
        return
    try:
        write_xdmf(run_path)
    except Exception as exc:  # noqa: BLE001 - the run file itself is complete
        print(f"warning: could not write the XDMF sidecar: {exc}", file=sys.stderr)


class _Progress:
    """One progress line on stderr: step, simulated time, steps/s, ETA."""

    def __init__(self, total: int, done: int, scene: Scene, enabled: bool):
        self.total, self.t0, self.done0 = total, time.perf_counter(), done
        self.scale = scene.derived().time_scale
        self.dt = scene.derived().dt
        self.enabled = enabled and total > 0
        self.last = 0.0
        self.tty = sys.stderr.isatty()

    def update(self, done: int) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        if now - self.last < (0.5 if self.tty else 10.0) and done < self.total:
            return
        self.last = now
        rate = (done - self.done0) / max(now - self.t0, 1e-9)
        eta = (self.total - done) / rate if rate > 0 else math.inf
        line = (f"step {done}/{self.total}  t = {done * self.dt:.4f} s (T = {done * self.dt / self.scale:.3f})"
                f"  {rate:.0f} steps/s  ETA {eta:.0f} s")
        print(("\r" + line) if self.tty else line, end="" if self.tty else "\n", file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.enabled and self.tty:
            print(file=sys.stderr)


# ----------------------------------------------------------------------------- CLI
def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m taichi_sph.simulate",
                                description="Run a WCSPH dam-break scene and record its wall sensors.")
    p.add_argument("config", help="scene file (TOML), e.g. configs/lobovsky_03.toml")
    p.add_argument("--out", type=Path, help="output directory (default runs/<scene name>/)")
    p.add_argument("--arch", default=backend.default_arch(), choices=backend.ARCHES,
                   help="Taichi backend; a GPU choice falls back to the CPU with a warning")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scene key, e.g. --set numerics.dx=0.012 (repeatable)")
    p.add_argument("--threads", type=int, help="CPU threads (default: all cores)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing run in the output directory")
    p.add_argument("--resume", action="store_true", help="continue the run in the output directory "
                                                         "from its last checkpoint")
    p.add_argument("--no-progress", action="store_true", help="no progress line")
    p.add_argument("--check", action="store_true", help="validate the scene, print it resolved, and exit")
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        scene = load_scene(args.config, args.overrides)
        if args.threads is not None and args.threads < 1:
            raise ConfigError(f"--threads must be >= 1, got {args.threads}")
        if args.check:
            print(scene.to_toml(), end="")
            return EXIT_OK
        summary = run(scene, args.out, arch=args.arch, threads=args.threads, overwrite=args.overwrite,
                      resume=args.resume, progress=False if args.no_progress else None)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_INPUT
    except backend.BackendError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_INPUT
    except UnstableRun as exc:
        print(f"error: the run went unstable: {exc}\n  everything recorded up to then is in the run file",
              file=sys.stderr)
        return EXIT_UNSTABLE
    print(summary.text())
    if summary.status == "interrupted":
        print(f"interrupted ({summary.message}); continue with:\n  python -m taichi_sph.simulate "
              f"{args.config} --resume" + (f" --out {args.out}" if args.out else "")
              + "".join(f" --set {o}" for o in args.overrides), file=sys.stderr)
        return EXIT_INTERRUPTED
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
