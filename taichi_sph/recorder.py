"""The recorder: sensor samples, particle frames and checkpoints of a running solver.

Sensors are sampled every ``sensors.interval`` steps into a buffer on the device; the buffer
goes to the run file in blocks of ``output.flush_samples``. Frames are written every
``output.frame_interval`` seconds of simulated time. A checkpoint holds everything needed to
continue (the particle state in its cell order, including the leapfrog half-step values, the
step, which fixes time and the Shepard phase, and the recorder's position); it is written
beside its final name and renamed, so a crash never leaves half a checkpoint.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .runfile import RunWriter

CHECKPOINT_NAME = "checkpoint.npz"


class Recorder:
    def __init__(self, solver, writer: RunWriter, out_dir: Path):
        self.solver = solver
        self.writer = writer
        self.out_dir = Path(out_dir)
        sc = solver.scene
        self.interval = sc.sensors.interval
        self.capacity = sc.output.flush_samples
        self.frame_interval = sc.output.frame_interval
        self.slot = 0                     # samples in the device buffer
        self.slot_steps: list[int] = []
        self.next_frame = 0               # index of the next frame to write
        self.n_samples, self.n_frames = writer.counts()

    # ----------------------------------------------------------------- per step
    def sensor_slot(self) -> int:
        """The buffer slot for this step's sample, or -1 when this step is not sampled."""
        if self.solver.n_sensors == 0 or self.solver.step_count % self.interval:
            return -1
        self.slot_steps.append(self.solver.step_count)
        self.slot += 1
        return self.slot - 1

    def after_step(self) -> None:
        if self.slot >= self.capacity:
            self.flush_sensors()

    def frame_due(self) -> bool:
        if self.frame_interval <= 0:
            return False
        return self.solver.time >= self.next_frame * self.frame_interval - 0.5 * self.solver.prm.dt

    def write_frame(self, arrays: dict | None = None) -> None:
        a = arrays if arrays is not None else self.solver.fluid_arrays()
        self.writer.append_frame(self.solver.time, self.solver.step_count, a["position"], a["velocity"],
                                 a["pressure"], a["density"])
        self.n_frames += 1
        self.next_frame += 1

    def flush_sensors(self) -> None:
        if self.slot == 0:
            return
        dt = self.solver.prm.dt
        steps = np.asarray(self.slot_steps, dtype=np.int64)
        self.writer.append_sensors(steps * dt, steps, self.solver.read_sensor_buffer(self.slot))
        self.n_samples += self.slot
        self.slot = 0
        self.slot_steps = []

    # ----------------------------------------------------------------- checkpoints
    def checkpoint(self, wall_time: float) -> Path:
        """Flush the sensors, then write the full state atomically."""
        self.flush_sensors()
        path = self.out_dir / CHECKPOINT_NAME
        tmp = self.out_dir / (CHECKPOINT_NAME + ".part")
        state = self.solver.state_numpy()
        with open(tmp, "wb") as fh:
            np.savez(fh, step_count=self.solver.step_count, n_samples=self.n_samples,
                     n_frames=self.n_frames, next_frame=self.next_frame, wall_time=wall_time,
                     config_toml=self.solver.scene.to_toml(), **state)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
        return path


def read_checkpoint(out_dir: Path) -> dict | None:
    path = Path(out_dir) / CHECKPOINT_NAME
    if not path.exists():
        return None
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}
