"""The run file: the one module that knows the HDF5 layout of ``run.h5``.

Layout (SI units; x = 0 at the inner face of the upstream wall, y = 0 at the bed):

root attributes
    format_version, config_toml (the resolved scene), name, dx, h, rho0, c0, g,
    column_width, column_height, wall_x, n_fluid, n_wall, arch, precision,
    taichi_version, steps, wall_time_s, t_end, dt, status ("running", "finished",
    "interrupted", "unstable"), and anything else the writer is given.
/sensors/time      (n,)    s      time of each sample
/sensors/step      (n,)    -      integration step of each sample
/sensors/pressure  (n, m)  Pa     raw (unfiltered) gauge pressure of each sensor, eq. (14)
/sensors/names     (m,)    str
/sensors/position  (m, 2)  m
/sensors/area      (m,)    m^2    sensor length x unit depth; 0 for point sensors
/sensors/group     (m,)    str    the point sensor's own name, or the name of its array
/sensors/wall      (m,)    str    "left", "right", "bottom" or "" for a free point
/frames/time       (k,)    s
/frames/step       (k,)    -
/frames/position   (k, n_fluid, 2) m
/frames/velocity   (k, n_fluid, 2) m/s
/frames/pressure   (k, n_fluid)    Pa
/frames/density    (k, n_fluid)    kg/m^3
/walls/position    (n_wall, 2) m   written once

The writer keeps the file in single-writer/multiple-reader (SWMR) mode while the run
goes on, so the file stays consistent if the process dies between flushes and can be
read while it is being written. Reading needs numpy and h5py only.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

FORMAT_VERSION = 1
SENSOR_CHUNK = 256  # samples per HDF5 chunk of the sensor series
STR = h5py.string_dtype("utf-8")


class RunFileError(Exception):
    """The file is not a readable taichi_sph run file (missing, foreign, truncated, too new)."""


# ----------------------------------------------------------------------------- writing
class RunWriter:
    """Append-only writer of one run file.

    ``RunWriter.create`` starts a new file; ``RunWriter.append`` reopens one (resume).
    Sensor samples and frames are appended in blocks; every ``append_*`` call ends with a
    flush, so what was appended survives a crash.
    """

    def __init__(self, f: h5py.File):
        self._f = f

    @classmethod
    def create(cls, path, attrs: dict, sensors: dict, wall_position: np.ndarray,
               n_fluid: int, frame_dtype=np.float32) -> "RunWriter":
        """``sensors`` holds the arrays names, position, area, group, wall (one entry each)."""
        path = Path(path)
        tmp = path.with_suffix(path.suffix + ".part")
        f = h5py.File(tmp, "w", libver="latest")
        f.attrs["format_version"] = FORMAT_VERSION
        f.attrs["status"] = "running"
        for key, value in attrs.items():
            f.attrs[key] = value
        m = len(sensors["names"])
        g = f.create_group("sensors")
        g.create_dataset("time", shape=(0,), maxshape=(None,), chunks=(SENSOR_CHUNK,), dtype="f8")
        g.create_dataset("step", shape=(0,), maxshape=(None,), chunks=(SENSOR_CHUNK,), dtype="i8")
        g.create_dataset("pressure", shape=(0, m), maxshape=(None, m),
                         chunks=(SENSOR_CHUNK, max(m, 1)), dtype="f4")
        g.create_dataset("names", data=np.asarray(sensors["names"], dtype=object), dtype=STR)
        g.create_dataset("position", data=np.asarray(sensors["position"], dtype="f8").reshape(m, 2))
        g.create_dataset("area", data=np.asarray(sensors["area"], dtype="f8").reshape(m))
        g.create_dataset("group", data=np.asarray(sensors["group"], dtype=object), dtype=STR)
        g.create_dataset("wall", data=np.asarray(sensors["wall"], dtype=object), dtype=STR)
        fr = f.create_group("frames")
        n = int(n_fluid)
        fr.create_dataset("time", shape=(0,), maxshape=(None,), chunks=(64,), dtype="f8")
        fr.create_dataset("step", shape=(0,), maxshape=(None,), chunks=(64,), dtype="i8")
        for name, tail in (("position", (2,)), ("velocity", (2,)), ("pressure", ()), ("density", ())):
            fr.create_dataset(name, shape=(0, n) + tail, maxshape=(None, n) + tail,
                              chunks=(1, n) + tail, dtype=frame_dtype)
        w = f.create_group("walls")
        w.create_dataset("position", data=np.asarray(wall_position, dtype="f8").reshape(-1, 2))
        f.flush()
        f.close()
        os.replace(tmp, path)  # the file appears under its name only once it is complete
        return cls.append(path)

    @classmethod
    def append(cls, path) -> "RunWriter":
        f = h5py.File(path, "r+", libver="latest")
        if int(f.attrs.get("format_version", -1)) != FORMAT_VERSION:
            f.close()
            raise RunFileError(f"{path}: cannot append to a run file of another format version")
        f.swmr_mode = True
        return cls(f)

    def append_sensors(self, time, step, pressure) -> None:
        time = np.asarray(time, dtype="f8")
        k = len(time)
        if k == 0:
            return
        g = self._f["sensors"]
        n0 = g["time"].shape[0]
        # The pressure goes first and the time last: a reader takes the time length as the
        # number of complete samples.
        for name, data in (("pressure", pressure), ("step", step), ("time", time)):
            ds = g[name]
            ds.resize(n0 + k, axis=0)
            ds[n0:] = data
            ds.flush()
        self._f.flush()

    def append_frame(self, time: float, step: int, position, velocity, pressure, density) -> None:
        fr = self._f["frames"]
        k = fr["time"].shape[0]
        for name, data in (("position", position), ("velocity", velocity),
                           ("pressure", pressure), ("density", density),
                           ("step", step), ("time", time)):
            ds = fr[name]
            ds.resize(k + 1, axis=0)
            ds[k] = data
            ds.flush()
        self._f.flush()

    def truncate(self, n_samples: int, n_frames: int) -> None:
        """Drop samples and frames past the given counts (used when a run resumes)."""
        for group, n in (("sensors", n_samples), ("frames", n_frames)):
            for ds in self._f[group].values():
                if ds.maxshape[0] is None and ds.shape[0] > n:
                    ds.resize(n, axis=0)
        self._f.flush()

    def counts(self) -> tuple[int, int]:
        return self._f["sensors/time"].shape[0], self._f["frames/time"].shape[0]

    def set_attrs(self, **attrs) -> None:
        for key, value in attrs.items():
            self._f.attrs[key] = value
        self._f.flush()

    def close(self) -> None:
        if self._f.id.valid:
            self._f.flush()
            self._f.close()


# ----------------------------------------------------------------------------- reading
@dataclass
class Sensors:
    time: np.ndarray        # (n,) s
    step: np.ndarray        # (n,)
    pressure: np.ndarray    # (n, m) Pa
    names: list[str]
    position: np.ndarray    # (m, 2) m
    area: np.ndarray        # (m,) m^2
    group: list[str]
    wall: list[str]

    def index(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"no sensor named {name!r}; the run has {', '.join(self.names[:8])}"
                           + (" ..." if len(self.names) > 8 else "")) from None

    def groups(self) -> dict[str, np.ndarray]:
        """Sensor indices of every group (each array, and each point sensor alone)."""
        out: dict[str, list[int]] = {}
        for i, g in enumerate(self.group):
            out.setdefault(g, []).append(i)
        return {g: np.asarray(ix) for g, ix in out.items()}


class RunFile:
    """Read access to a run file; frames are read lazily, one at a time.

    >>> with RunFile("runs/lobovsky_03/run.h5") as run:
    ...     s = run.sensors()
    ...     x = run.frame(10)["position"]
    """

    def __init__(self, path):
        self.path = Path(path)
        if not self.path.exists():
            raise RunFileError(f"{self.path}: no such file")
        try:
            self._f = h5py.File(self.path, "r", libver="latest", swmr=True)
        except OSError as exc:
            raise RunFileError(f"{self.path}: not an HDF5 file or truncated ({exc})") from None
        version = self._f.attrs.get("format_version")
        if version is None or "sensors" not in self._f:
            self._f.close()
            raise RunFileError(f"{self.path}: an HDF5 file, but not a taichi_sph run file")
        if int(version) > FORMAT_VERSION:
            self._f.close()
            raise RunFileError(f"{self.path}: run-file format version {int(version)} is newer than "
                               f"this taichi_sph reads ({FORMAT_VERSION}); upgrade taichi_sph")

    # context manager
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self) -> None:
        if self._f.id.valid:
            self._f.close()

    @property
    def attrs(self) -> dict:
        out = {}
        for k, v in self._f.attrs.items():
            out[k] = v.decode() if isinstance(v, bytes) else (v.item() if isinstance(v, np.generic) else v)
        return out

    @property
    def config_toml(self) -> str:
        return str(self.attrs.get("config_toml", ""))

    def sensors(self) -> Sensors:
        g = self._f["sensors"]
        n = g["time"].shape[0]  # written last: the count of complete samples

        def strings(name):
            return [s.decode() if isinstance(s, bytes) else str(s) for s in g[name][()]]

        return Sensors(time=g["time"][:n], step=g["step"][:n], pressure=g["pressure"][:n],
                       names=strings("names"), position=g["position"][()], area=g["area"][()],
                       group=strings("group"), wall=strings("wall"))

    @property
    def n_frames(self) -> int:
        return int(self._f["frames/time"].shape[0])

    @property
    def frame_times(self) -> np.ndarray:
        return self._f["frames/time"][: self.n_frames]

    def frame(self, k: int) -> dict[str, np.ndarray]:
        """Frame ``k`` (negative counts from the end) as a dict of numpy arrays."""
        n = self.n_frames
        if n == 0:
            raise RunFileError(f"{self.path}: the run holds no frames")
        if not -n <= k < n:
            raise IndexError(f"frame {k} out of range: the run has {n} frames")
        k %= n
        fr = self._f["frames"]
        return {"time": float(fr["time"][k]), "step": int(fr["step"][k]),
                "position": fr["position"][k], "velocity": fr["velocity"][k],
                "pressure": fr["pressure"][k], "density": fr["density"][k]}

    def wall_position(self) -> np.ndarray:
        return self._f["walls/position"][()]
