"""Scene configuration: TOML parsed once into typed, validated, frozen objects.

``load_scene(path, overrides)`` merges a case file over ``defaults.toml`` (the one documented
table of every key), applies ``--set key=value`` overrides, checks types and geometry and
returns a :class:`Scene`. Every rejection is a :class:`ConfigError` whose message names the
key. Derived numbers (h, c0, dt, steps) are computed here, once, in :meth:`Scene.derived`.
"""
from __future__ import annotations

import json
import math
import struct
import tomllib
import warnings
from dataclasses import dataclass, asdict
from pathlib import Path

from .physics import KERNEL_RADIUS

DEFAULTS_PATH = Path(__file__).with_name("defaults.toml")
WALL_NAMES = ("left", "bottom", "right", "front", "back")   # front, back: z = 0 and z = breadth (3D)
SIDE_WALLS_Z = ("front", "back")
DIMENSIONS = (2, 3)
PRECISIONS = ("f32", "f64")
WALL_MASS_MODES = ("density", "rest")           # m_w = rho_w V (the paper) or rho0 V
DENSITY_DIFFUSION_MODES = ("none", "molteni", "fourtakas")
WALL_SLIP_MODES = ("free", "no_slip")          # free slip (the paper) or no slip (Adami et al. 2012)
GATE_WALL_ACCELERATION = ("normal", "full")     # how eq. (7) takes the accelerating gate's a_w
VISCOUS_DT_FACTOR = 0.125     # the laminar term's time step limit, dt <= 0.125 h^2 / nu (Morris et al. 1997)
MIN_PARTICLES_ACROSS = 4      # fewer particles across the column than this cannot resolve it
MIN_LAYER_PARTICLES = 1       # a column that starts moving (column.velocity_x) is a layer: one row may be the point
PERIODIC_MIN_CELLS = 8        # h: a periodic z narrower than the neighbour stencil (7 cells of 1.1 h) would
                              # meet itself
CFL_MAX = 0.3                 # the largest CFL number of eq. (13) with which every violent case of the scan
                              # finishes (renders/stability/REPORT.md; tests/test_stability.py)
CFL_MAX_WALL_OPTION = 0.35    # the same with a wall density floor or the wall pressure clamp (same report;
                              # at 0.4 one violent case stops with each)
WALL_FLOOR_FOR_CFL = 0.99     # the wall density floor of that scan
MAX_PARTICLES = 50_000_000    # beyond this the memory of one process is the problem, not the physics
MAX_GAMMA = 100.0             # the Tait exponent: 7 for water; (rho/rho0)^gamma overflows beyond this
MAX_INT = 2**31 - 1           # whole-number keys go to the device as 32-bit integers
MAX_FLUSH_SAMPLES = 1_000_000 # the sensor buffer lives on the device
MAX_SCENE_BYTES = 1 << 20     # a scene file is a few kB; refuse to read /dev/zero
H_OVER_DX_RANGE = (0.5, 2.0)  # numerics.h_over_dx: below, a particle has 8 neighbours within R h and the kernel
                              # sum over the lattice is 37 % off 1 (at 1: 28 neighbours, 1e-4 off); above, the
                              # support spans over 6 dx (over 110 neighbours in 2D, about 900 in 3D) and each
                              # wall needs over 6 layers


class ConfigError(ValueError):
    """Bad scene input; the message names the key. A message is never longer than
    :data:`MAX_MESSAGE` characters (its middle is cut): whatever a value or a key holds, the
    error names it, it does not echo a megabyte of it."""

    def __init__(self, message="", *args):
        message = str(message)
        if len(message) > MAX_MESSAGE:
            message = message[:MAX_MESSAGE - 300] + " [...] " + message[-290:]
        super().__init__(message, *args)


MAX_MESSAGE = 2000


# ----------------------------------------------------------------------------- typed scene
@dataclass(frozen=True)
class Tank:
    length: float
    height: float
    walls: tuple[str, ...]
    breadth: float = 0.0          # m, across (z), 3D only; the column spans it
    periodic_z: bool = False      # 3D: z periodic with period breadth (a slab), instead of front/back walls


@dataclass(frozen=True)
class Column:
    width: float
    height: float
    wave_amplitude: float = 0.0   # m: the top starts as height + wave_amplitude cos(wave_mode pi x / width)
    wave_mode: int = 1
    velocity_x: float = 0.0       # m/s: the whole column starts moving along x at this speed (a jet on a wall)


@dataclass(frozen=True)
class Fluid:
    rho0: float
    gamma: float
    gravity: float
    viscosity: float = 1.0e-6     # m^2/s, kinematic; the laminar term's (numerics.wall_slip = "no_slip" only)


@dataclass(frozen=True)
class Numerics:
    dimensions: int
    dx: float
    h_over_dx: float              # h / dx: the smoothing length of eq. (1) in lattice spacings (the paper: 1)
    sound_speed_factor: float
    c0: float
    cfl: float
    alpha: float
    alpha_wall_factor: float
    viscosity_epsilon: float
    shepard_interval: int
    wall_layers: int
    clamp_wall_pressure: bool
    wall_support_min: float
    wall_mass: str
    wall_density_floor: float
    density_diffusion: str
    density_diffusion_delta: float
    precision: str
    check_interval: int
    max_density_ratio: float
    jitter: float
    seed: int
    wall_slip: str = "free"       # "free": the paper; "no_slip": Adami's wall velocity with Morris's viscosity

    @property
    def h(self) -> float:
        """The smoothing length of eq. (1), h_over_dx dx (m)."""
        return self.h_over_dx * self.dx


@dataclass(frozen=True)
class Time:
    t_end: float
    dt: float


@dataclass(frozen=True)
class PointSensor:
    name: str
    wall: str            # "left", "right", "bottom" or "" for a free point
    height: float        # along a side wall (m above the bed)
    x: float             # along the bottom wall
    position: tuple[float, ...]  # free point (x, y[, z]); empty for wall sensors
    offset: float        # m, from the wall face into the fluid
    z: float = -1.0      # 3D: m across the tank; < 0 = the centre line (breadth / 2)
    support: float = 1.0  # the sensor's kernel smoothing length in eq. (14), as a fraction of h


@dataclass(frozen=True)
class SensorArray:
    name: str
    wall: str
    spacing: float       # m, 0 = dx
    start: float         # m along the wall
    end: float           # m along the wall, 0 = to the top (side walls) or the end (bottom)
    offset: float
    spacing_z: float = 0.0   # 3D: m across the tank between the columns of the array, 0 = spacing


@dataclass(frozen=True)
class Sensors:
    interval: int
    hydrostatic_correction: bool
    points: tuple[PointSensor, ...]
    arrays: tuple[SensorArray, ...]


@dataclass(frozen=True)
class Gate:
    """The gate that holds the column at t < 0 (Lobovsky et al.: lifted in about 0.07-0.1 s): a
    plate of dummy particles against the column's face, lifted from t = 0 by ``travel`` and
    stopped there. With ``acceleration`` = 0 it rises at ``speed`` from t = 0; with an
    acceleration it starts from rest, speeds up at that acceleration to ``speed`` and goes on at
    ``speed`` (``scene.build.gate_motion``). speed = 0: no gate, the column is released at once
    (the paper)."""
    speed: float = 0.0        # m/s
    travel: float = 0.0       # m; 0 = the plate's own height (column height + the wall layers)
    acceleration: float = 0.0  # m/s^2; 0 = at full speed from t = 0
    wall_acceleration: str = "normal"   # eq. (7) at the gate: a_w's component normal to the plate (0), or "full"


@dataclass(frozen=True)
class Gauge:
    """A water-level gauge: the free-surface height at x (in 3D at x, z), sampled with the
    sensors (``core/sensors.py`` says how the level is found)."""
    name: str
    x: float             # m along the tank
    z: float = -1.0      # 3D: m across the tank; < 0 = the centre line (breadth / 2)


@dataclass(frozen=True)
class Output:
    frame_interval: float
    checkpoint_interval: float
    flush_samples: int
    progress: bool


@dataclass(frozen=True)
class Derived:
    """Numbers that follow from the scene; computed in one place."""
    h: float              # smoothing length of eq. (1), h_over_dx dx (the paper: h = dx)
    support: float        # kernel support radius, R h
    c0: float             # sound speed, m/s
    dt: float             # time step, s (eq. 13)
    n_steps: int          # steps to reach t_end
    particle_volume: float  # dx^d: dx^2 per unit depth in 2D, dx^3 in 3D
    time_scale: float     # sqrt(y0 / g): t = T * time_scale
    front_speed: float    # sqrt(2 g y0), the Ritter dam-break front speed


@dataclass(frozen=True)
class Scene:
    name: str
    description: str
    tank: Tank
    column: Column
    fluid: Fluid
    numerics: Numerics
    time: Time
    sensors: Sensors
    output: Output
    source: str = ""      # the file it came from
    gate: Gate = Gate()
    gauges: tuple[Gauge, ...] = ()

    @property
    def has_right_wall(self) -> bool:
        return "right" in self.tank.walls

    @property
    def dim(self) -> int:
        return self.numerics.dimensions

    def derived(self) -> Derived:
        n, f, c = self.numerics, self.fluid, self.column
        h = n.h
        front = math.sqrt(2.0 * f.gravity * c.height)
        c0 = n.c0 if n.c0 > 0 else n.sound_speed_factor * flow_speed(f, c)
        dt = self.time.dt if self.time.dt > 0 else n.cfl * h / c0
        return Derived(h=h, support=KERNEL_RADIUS * h, c0=c0, dt=dt,
                       n_steps=int(math.ceil(self.time.t_end / dt - 1e-9)),
                       particle_volume=n.dx ** n.dimensions,
                       time_scale=math.sqrt(c.height / f.gravity), front_speed=front)

    def to_dict(self) -> dict:
        d = asdict(self)
        d.pop("source")
        d["tank"]["walls"] = list(self.tank.walls)
        d["sensors"]["points"] = [_sensor_dict(p) for p in self.sensors.points]
        d["sensors"]["arrays"] = [_sensor_dict(a) for a in self.sensors.arrays]
        d.pop("gauges")
        if self.gauges:                  # a scene without gauges resolves without the key
            d["gauges"] = [{k: v for k, v in asdict(g).items() if not (k == "z" and v < 0)} for g in self.gauges]
        if not self.column.wave_amplitude:     # a flat column resolves without the wave's keys
            d["column"].pop("wave_amplitude")
            d["column"].pop("wave_mode")
        if not self.column.velocity_x:         # a column at rest resolves without its velocity
            d["column"].pop("velocity_x")
        return d

    def to_toml(self) -> str:
        """The resolved scene (all defaults filled in) as TOML; ``loads_scene`` reads it back."""
        return dump_toml(self.to_dict())


def _sensor_dict(s) -> dict:
    """A sensor entry as a case file writes it (only the keys that apply to it)."""
    d = asdict(s)
    if isinstance(s, PointSensor):
        if s.position:
            out = {"name": s.name, "position": list(s.position)}
            return out if s.support == 1.0 else {**out, "support": s.support}
        d.pop("position")
        d.pop("height" if s.wall == "bottom" else "x")
        if s.z < 0:                      # the centre line (the only choice in 2D)
            d.pop("z")
        if s.support == 1.0:
            d.pop("support")
    elif not s.spacing_z:
        d.pop("spacing_z")
    return d


# ----------------------------------------------------------------------------- loading
def load_defaults() -> dict:
    with open(DEFAULTS_PATH, "rb") as fh:
        return tomllib.load(fh)


def load_scene(path, overrides: list[str] | tuple[str, ...] = ()) -> Scene:
    """Read a case file, merge it over the defaults, apply ``KEY=VALUE`` overrides, validate."""
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            raw = fh.read(MAX_SCENE_BYTES + 1)
        if len(raw) > MAX_SCENE_BYTES:
            raise ConfigError(f"{path}: more than {MAX_SCENE_BYTES >> 10} KiB; not a scene file")
        text = raw.decode("utf-8-sig")          # a byte-order mark (some editors write one) is dropped
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such scene file") from None
    except IsADirectoryError:
        raise ConfigError(f"{path}: a directory, not a scene file") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: not a text (UTF-8) file ({exc.reason} at byte {exc.start})") from None
    except (OSError, ValueError) as exc:
        raise ConfigError(f"{path}: cannot read the scene file ({exc})") from None
    if not _toml(text, str(path)):
        raise ConfigError(f"{path}: the scene file is empty (it sets no key); a scene file gives at least "
                          "the tank and the column, e.g. configs/lobovsky_03.toml (every key: "
                          "taichi_sph/scene/defaults.toml)")
    return loads_scene(text, overrides, source=str(path), default_name=path.stem)


def _toml(text: str, source: str) -> dict:
    try:
        return tomllib.loads(text)
    except (ValueError, RecursionError) as exc:   # TOMLDecodeError, or a number of over 4300 digits
        raise ConfigError(f"{source}: not valid TOML ({exc})") from None


def repeated_override(overrides, where: str = "--set") -> None:
    """Refuse a key given twice in ``overrides`` (``KEY=VALUE`` strings): which one was meant?"""
    seen: dict[str, str] = {}
    for item in overrides:
        key = parse_override(item, where)[0]
        if key in seen:
            raise ConfigError(f"{where}: '{_cut(key)}' is given twice ({_cut(seen[key])} and {_cut(item)}); "
                              "give it once")
        seen[key] = item


def loads_scene(text: str, overrides=(), source: str = "<string>", default_name: str = "scene") -> Scene:
    if not isinstance(text, str):
        raise ConfigError(f"{source}: the scene must be TOML text, got {_tname(text)}")
    case = _toml(text.removeprefix("\ufeff"), source)
    defaults = load_defaults()
    if "name" not in case:
        case["name"] = default_name
    merged = _merge(defaults, case, "")
    for item in overrides:
        _apply_override(merged, defaults, item)
    return _build(merged, source)


def _merge(defaults: dict, case: dict, prefix: str) -> dict:
    out = dict(defaults)
    for key, value in case.items():
        dotted = f"{prefix}{key}"
        if key not in defaults:
            raise ConfigError(f"unknown key '{_cut(dotted)}'" + _suggest(key, defaults))
        if isinstance(defaults[key], dict):
            if not isinstance(value, dict):
                raise ConfigError(f"'{dotted}' must be a table, got {_tname(value)}")
            out[key] = _merge(defaults[key], value, dotted + ".")
        else:
            out[key] = value
    return out


def _suggest(key: str, table: dict) -> str:
    import difflib
    close = difflib.get_close_matches(key, list(table), n=1)
    return f" (did you mean '{close[0]}'?)" if close else f"; known keys: {', '.join(sorted(table))}"


def parse_override(item: str, where: str = "--set") -> tuple[str, object]:
    """``"numerics.dx=0.012"`` -> ``("numerics.dx", 0.012)``: the key and its value read as
    TOML (a bare word is taken as a string: ``numerics.precision=f64``). ``where`` names the
    option in the error message."""
    if not isinstance(item, str):
        raise ConfigError(f"{where} {item!r}: expected a KEY=VALUE string")
    if "=" not in item:
        raise ConfigError(f"{where} {item!r}: expected KEY=VALUE, e.g. numerics.dx=0.012")
    key, raw = (s.strip() for s in item.split("=", 1))
    try:
        return key, tomllib.loads(f"v = {raw}")["v"]
    except (tomllib.TOMLDecodeError, RecursionError, KeyError):
        return key, raw
    except ValueError as exc:              # a number of more than 4300 digits
        raise ConfigError(f"{where} '{_cut(key)}': cannot read the value ({exc})") from None


def _apply_override(merged: dict, defaults: dict, item: str) -> None:
    key, value = parse_override(item)
    parts = key.split(".")
    node, dnode = merged, defaults
    for i, part in enumerate(parts):
        if not isinstance(dnode, dict) or part not in dnode:
            where = ".".join(parts[:i + 1])
            raise ConfigError(f"--set: unknown key '{_cut(where)}'"
                              + (_suggest(part, dnode) if isinstance(dnode, dict) else ""))
        if i < len(parts) - 1:
            node, dnode = node[part], dnode[part]
    if isinstance(dnode[parts[-1]], dict):
        raise ConfigError(f"--set: '{key}' is a table; set one of its keys")
    node[parts[-1]] = value


# ----------------------------------------------------------------------------- validation
def _tname(v) -> str:
    return type(v).__name__


def _short(v) -> str:
    """repr of a value, cut to a readable length (a 400-digit integer, a long string)."""
    r = repr(v)
    return r if len(r) <= 40 else r[:30] + "..." + r[-6:]


def _cut(text: str, n: int = 80) -> str:
    """A key or an option as given, cut to ``n`` characters."""
    return text if len(text) <= n else text[:n - 10] + "..." + text[-6:]


def _as_float(v) -> float | None:
    """A TOML number as a float, or None when it is not a number or too large for one."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return None
    try:
        return float(v)
    except OverflowError:
        return math.inf if v > 0 else -math.inf


def _subnormal(v) -> bool:
    """A float below the normal range (e.g. 5e-324), tested on its bits. Once Taichi has
    started on the CPU it has set flush-to-zero for the process: "5e-324" then parses as 0.0
    (and a given time.dt as "derive it"), in a fresh process as 5e-324, so the same file would
    mean two scenes. Refusing such numbers keeps the meaning of a file fixed."""
    if not isinstance(v, float):
        return False
    bits = struct.unpack("<Q", struct.pack("<d", v))[0]
    return (bits >> 52) & 0x7FF == 0 and bits & ((1 << 52) - 1) != 0


def _num(d: dict, key: str, path: str, *, positive=False, nonneg=False, integer=False) -> float:
    v = d[key]
    dotted = f"{path}.{key}" if path else key
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ConfigError(f"'{dotted}' must be a number, got {_tname(v)} {_short(v)}")
    if integer:
        if isinstance(v, float):
            if not math.isfinite(v):
                raise ConfigError(f"'{dotted}' must be finite, got {v!r}")
            if not v.is_integer():
                raise ConfigError(f"'{dotted}' must be a whole number, got {v!r}")
            v = int(v)
        if abs(v) > MAX_INT:
            raise ConfigError(f"'{dotted}' = {_short(v)} is too large (at most {MAX_INT})")
    if not math.isfinite(_as_float(v)):
        raise ConfigError(f"'{dotted}' must be finite, got {_short(v)}")
    if _subnormal(v):
        raise ConfigError(f"'{dotted}' = {v!r} is too small to compute with; use 0 or a normal number")
    if positive and not v > 0:
        raise ConfigError(f"'{dotted}' must be > 0, got {v!r}")
    if nonneg and v < 0:
        raise ConfigError(f"'{dotted}' must be >= 0, got {v!r}")
    return int(v) if integer else float(v)


def _str(d: dict, key: str, path: str, choices=None) -> str:
    v = d[key]
    dotted = f"{path}.{key}" if path else key
    if not isinstance(v, str):
        raise ConfigError(f"'{dotted}' must be a string, got {_tname(v)} {_short(v)}")
    if choices is not None and v not in choices:
        raise ConfigError(f"'{dotted}' must be one of {', '.join(map(repr, choices))}, got {_short(v)}")
    _check_text(v, dotted)
    return v


def _check_text(v: str, dotted: str) -> None:
    """Text that the run file (UTF-8) and the resolved TOML can hold: no lone surrogates, no
    control characters other than newline and tab."""
    try:
        v.encode("utf-8")
    except UnicodeEncodeError:
        raise ConfigError(f"'{dotted}' is not valid Unicode text") from None
    bad = [c for c in v if (ord(c) < 0x20 and c not in "\n\t") or 0x7F <= ord(c) < 0xA0]
    if bad:
        raise ConfigError(f"'{dotted}' contains the control character {bad[0]!r}")


def _bool(d: dict, key: str, path: str) -> bool:
    v = d[key]
    if not isinstance(v, bool):
        raise ConfigError(f"'{path}.{key}' must be true or false, got {_tname(v)} {_short(v)}")
    return v


SENSOR_POINT_KEYS = {"name": "", "wall": "right", "height": None, "x": None, "position": None, "offset": 0.0,
                     "z": None, "support": 1.0}
SENSOR_ARRAY_KEYS = {"name": "", "wall": "right", "spacing": 0.0, "start": 0.0, "end": 0.0, "offset": 0.0,
                     "spacing_z": 0.0}


def _entries(value, path: str, allowed: dict) -> list[dict]:
    if not isinstance(value, list):
        raise ConfigError(f"'{path}' must be an array of tables ([[{path}]]), got {_tname(value)}")
    out = []
    for i, entry in enumerate(value):
        where = f"{path}[{i}]"
        if not isinstance(entry, dict):
            raise ConfigError(f"'{where}' must be a table, got {_tname(entry)}")
        for key in entry:
            if key not in allowed:
                raise ConfigError(f"unknown key '{where}.{_cut(key)}'" + _suggest(key, allowed))
        e = {**allowed, **entry}
        if not isinstance(e["name"], str) or not e["name"].strip():
            raise ConfigError(f"'{where}.name' must be a non-empty string")
        if len(e["name"]) > 64 or not e["name"].isprintable():
            raise ConfigError(f"'{where}.name' must be at most 64 printable characters")
        _check_text(e["name"], f"{where}.name")
        out.append(e)
    return out


def _build(d: dict, source: str) -> Scene:
    name = _str(d, "name", "")
    if not name or len(name) > 100 or any(c in name for c in '/\\\0') or not name.isprintable() \
            or name in (".", ".."):
        raise ConfigError(f"'name' must be a plain file name (no slashes, at most 100 characters), "
                          f"got {_short(name)}")
    description = _str(d, "description", "")

    t = d["tank"]
    walls = t["walls"]
    if not isinstance(walls, list) or not all(isinstance(w, str) for w in walls):
        raise ConfigError(f"'tank.walls' must be a list of strings from {list(WALL_NAMES)}, got {_short(walls)}")
    for w in walls:
        if w not in WALL_NAMES:
            raise ConfigError(f"'tank.walls': unknown wall {_short(w)}; walls are {', '.join(WALL_NAMES)}")
    if len(set(walls)) != len(walls):
        import collections
        twice = next(w for w, k in collections.Counter(walls).items() if k > 1)
        raise ConfigError(f"'tank.walls' names the wall {twice!r} more than once ({len(walls)} entries)")
    if "bottom" not in walls:
        raise ConfigError("'tank.walls' must contain \"bottom\": the fluid needs a bed")
    tank = Tank(length=_num(t, "length", "tank", positive=True),
                height=_num(t, "height", "tank", positive=True),
                walls=tuple(w for w in WALL_NAMES if w in walls),
                breadth=_num(t, "breadth", "tank", nonneg=True),
                periodic_z=_bool(t, "periodic_z", "tank"))

    c = d["column"]
    column = Column(width=_num(c, "width", "column", positive=True),
                    height=_num(c, "height", "column", positive=True),
                    wave_amplitude=_num(c, "wave_amplitude", "column"),
                    wave_mode=_num(c, "wave_mode", "column", positive=True, integer=True),
                    velocity_x=_num(c, "velocity_x", "column"))
    f = d["fluid"]
    fluid = Fluid(rho0=_num(f, "rho0", "fluid", positive=True),
                  gamma=_num(f, "gamma", "fluid", positive=True),
                  gravity=_num(f, "gravity", "fluid", positive=True),
                  viscosity=_num(f, "viscosity", "fluid", nonneg=True))
    n = d["numerics"]
    numerics = Numerics(
        dimensions=_dimensions(n),
        dx=_num(n, "dx", "numerics", positive=True),
        h_over_dx=_h_over_dx(n),
        sound_speed_factor=_num(n, "sound_speed_factor", "numerics", positive=True),
        c0=_num(n, "c0", "numerics", nonneg=True),
        cfl=_num(n, "cfl", "numerics", positive=True),
        alpha=_num(n, "alpha", "numerics", nonneg=True),
        alpha_wall_factor=_num(n, "alpha_wall_factor", "numerics", nonneg=True),
        viscosity_epsilon=_num(n, "viscosity_epsilon", "numerics", positive=True),
        shepard_interval=_num(n, "shepard_interval", "numerics", nonneg=True, integer=True),
        wall_layers=_num(n, "wall_layers", "numerics", positive=True, integer=True),
        clamp_wall_pressure=_bool(n, "clamp_wall_pressure", "numerics"),
        wall_support_min=_num(n, "wall_support_min", "numerics", nonneg=True),
        wall_mass=_str(n, "wall_mass", "numerics", WALL_MASS_MODES),
        wall_density_floor=_num(n, "wall_density_floor", "numerics", nonneg=True),
        density_diffusion=_str(n, "density_diffusion", "numerics", DENSITY_DIFFUSION_MODES),
        density_diffusion_delta=_num(n, "density_diffusion_delta", "numerics", nonneg=True),
        precision=_str(n, "precision", "numerics", PRECISIONS),
        check_interval=_num(n, "check_interval", "numerics", positive=True, integer=True),
        max_density_ratio=_num(n, "max_density_ratio", "numerics", positive=True),
        jitter=_jitter(n),
        seed=_num(n, "seed", "numerics", nonneg=True, integer=True),
        wall_slip=_str(n, "wall_slip", "numerics", WALL_SLIP_MODES),
    )
    tm = d["time"]
    time = Time(t_end=_num(tm, "t_end", "time", positive=True), dt=_num(tm, "dt", "time", nonneg=True))
    s = d["sensors"]
    points = []
    for i, e in enumerate(_entries(s["points"], "sensors.points", SENSOR_POINT_KEYS)):
        where = f"sensors.points[{i}]"
        pos = e["position"]
        dim = numerics.dimensions
        if e["z"] is not None and dim == 2:
            raise ConfigError(f"'{where}.z' applies only to a 3D scene ('numerics.dimensions' = 3)")
        if pos is not None:
            if (not isinstance(pos, list) or len(pos) != dim
                    or not all(_as_float(v) is not None and math.isfinite(_as_float(v)) and not _subnormal(v)
                               for v in pos)):
                raise ConfigError(f"'{where}.position' must be [x, y{', z' * (dim == 3)}] in m, got {_short(pos)}")
            if e["height"] is not None or e["x"] is not None or e["z"] is not None:
                raise ConfigError(f"'{where}': give either position or wall with height/x (and z), not both")
            points.append(PointSensor(name=e["name"], wall="", height=0.0, x=0.0,
                                      position=tuple(float(v) for v in pos), offset=0.0,
                                      support=_support(e, where)))
            continue
        wall = _str(e, "wall", where, WALL_NAMES)
        if wall in SIDE_WALLS_Z:
            raise ConfigError(f"'{where}.wall' = {wall!r}: sensors go on the left, right or bottom wall "
                              "(at a height or x, and across at z)")
        along = "x" if wall == "bottom" else "height"
        other = "height" if wall == "bottom" else "x"
        if e[along] is None:
            raise ConfigError(f"'{where}': a sensor on the {wall} wall needs '{along}' (m)")
        if e[other] is not None:
            raise ConfigError(f"'{where}.{other}' does not apply to a sensor on the {wall} wall; use '{along}'")
        points.append(PointSensor(name=e["name"], wall=wall,
                                  height=_num(e, "height", where, nonneg=True) if along == "height" else 0.0,
                                  x=_num(e, "x", where, nonneg=True) if along == "x" else 0.0,
                                  position=(), offset=_num(e, "offset", where, nonneg=True),
                                  z=_num(e, "z", where, nonneg=True) if e["z"] is not None else -1.0,
                                  support=_support(e, where)))
    arrays = []
    for i, e in enumerate(_entries(s["arrays"], "sensors.arrays", SENSOR_ARRAY_KEYS)):
        where = f"sensors.arrays[{i}]"
        wall = _str(e, "wall", where, WALL_NAMES)
        if wall in SIDE_WALLS_Z:
            raise ConfigError(f"'{where}.wall' = {wall!r}: sensor arrays go on the left, right or bottom wall")
        if e["spacing_z"] and numerics.dimensions == 2:
            raise ConfigError(f"'{where}.spacing_z' applies only to a 3D scene ('numerics.dimensions' = 3)")
        arrays.append(SensorArray(name=e["name"], wall=wall,
                                  spacing=_num(e, "spacing", where, nonneg=True),
                                  start=_num(e, "start", where, nonneg=True),
                                  end=_num(e, "end", where, nonneg=True),
                                  offset=_num(e, "offset", where, nonneg=True),
                                  spacing_z=_num(e, "spacing_z", where, nonneg=True)))
    sensors = Sensors(interval=_num(s, "interval", "sensors", positive=True, integer=True),
                      hydrostatic_correction=_bool(s, "hydrostatic_correction", "sensors"),
                      points=tuple(points), arrays=tuple(arrays))
    o = d["output"]
    output = Output(frame_interval=_num(o, "frame_interval", "output", nonneg=True),
                    checkpoint_interval=_num(o, "checkpoint_interval", "output", nonneg=True),
                    flush_samples=_flush_samples(o),
                    progress=_bool(o, "progress", "output"))
    gt = d["gate"]
    gate = Gate(speed=_num(gt, "speed", "gate", nonneg=True), travel=_num(gt, "travel", "gate", nonneg=True),
                acceleration=_num(gt, "acceleration", "gate", nonneg=True),
                wall_acceleration=_str(gt, "wall_acceleration", "gate", GATE_WALL_ACCELERATION))
    gauges = _gauges(d["gauges"], numerics.dimensions)
    scene = Scene(name=name, description=description, tank=tank, column=column, fluid=fluid,
                  numerics=numerics, time=time, sensors=sensors, output=output, source=source, gate=gate,
                  gauges=gauges)
    _check_consistency(scene)
    scene = _drop_gauges_beyond_the_tank(_drop_missing_wall_sensors(scene))
    if scene.gauges and not (scene.sensors.points or scene.sensors.arrays):
        raise ConfigError("'gauges' are sampled at the sensors' instants (every 'sensors.interval' steps): give "
                          "at least one sensor ([[sensors.points]] or [[sensors.arrays]]) on a wall the tank has")
    return scene


GAUGE_KEYS = {"name": "", "x": None, "z": None}


def _gauges(value, dim: int) -> tuple[Gauge, ...]:
    """The [[gauges]] entries: a name and x (m), in 3D also z (m; default the centre line)."""
    out = []
    for i, e in enumerate(_entries(value, "gauges", GAUGE_KEYS)):
        where = f"gauges[{i}]"
        if e["x"] is None:
            raise ConfigError(f"'{where}.x' must be given: the gauge's distance from the upstream wall (m)")
        if e["z"] is not None and dim == 2:
            raise ConfigError(f"'{where}.z' applies only to a 3D scene ('numerics.dimensions' = 3)")
        out.append(Gauge(name=e["name"], x=_num(e, "x", where),
                         z=_num(e, "z", where, nonneg=True) if e["z"] is not None else -1.0))
    return tuple(out)


def _check_gauges(s: Scene) -> None:
    """Gauges stand inside the tank (x > 0, in 3D 0 < z < breadth), each name once. One at or
    beyond the downstream end is left out with a warning (:func:`_drop_gauges_beyond_the_tank`):
    scenes made from a case file by a shorter ``tank.length`` (a study's wall distance) keep the
    gauges that their tank still holds."""
    t = s.tank
    names = [g.name for g in s.gauges]
    dup = sorted({x for x in names if names.count(x) > 1})
    if dup:
        raise ConfigError(f"'gauges': the name {dup[0]!r} is used twice")
    for i, g in enumerate(s.gauges):
        if not g.x > 0.0:
            raise ConfigError(f"'gauges[{i}].x' = {g.x} m is not inside the tank (0 < x < 'tank.length' = "
                              f"{t.length} m, from the upstream wall's inner face)")
        if s.dim == 3 and g.z >= 0 and not 0.0 < g.z < t.breadth:
            raise ConfigError(f"'gauges[{i}].z' = {g.z} m is not inside the tank (0 < z < 'tank.breadth' = "
                              f"{t.breadth} m)")


def _h_over_dx(n: dict) -> float:
    r = _num(n, "h_over_dx", "numerics", positive=True)
    lo, hi = H_OVER_DX_RANGE
    if not lo <= r <= hi:
        raise ConfigError(f"'numerics.h_over_dx' = {r} is outside [{lo:g}, {hi:g}]: below {lo:g} a particle has 8 "
                          f"neighbours within the kernel's support R h and their kernel sum is 37 % off 1 (at 1: 28 "
                          f"neighbours, 1e-4 off); above {hi:g} the support spans over {KERNEL_RADIUS * hi:g} dx "
                          f"(over 110 neighbours in 2D, about 900 in 3D) and each wall needs over "
                          f"{KERNEL_RADIUS * hi:g} layers")
    return r


def wall_layers_needed(h_over_dx: float) -> int:
    """The fewest dummy layers whose thickness, layers x dx, covers the kernel's support R h: 3 at
    the paper's h = dx, 4 at h = 1.3 dx, 6 at h = 2 dx."""
    return max(int(math.ceil(KERNEL_RADIUS * h_over_dx - 1e-9)), 1)


def _check_wall_layers(n: Numerics) -> None:
    """With a smoothing length larger than the paper's (h_over_dx > 1) the walls are at least as
    thick as the kernel's support, so that a fluid particle at a wall sees dummy particles over the
    whole of its support (a thinner wall leaves a hole in it). At h <= dx the layers stay the
    scene's choice (the paper's 3 cover the support exactly; fewer cut off only the kernel's tail)."""
    need = wall_layers_needed(n.h_over_dx)
    if n.h_over_dx > 1.0 and n.wall_layers < need:
        raise ConfigError(f"'numerics.wall_layers' = {n.wall_layers} with 'numerics.h_over_dx' = {n.h_over_dx}: the "
                          f"walls ({n.wall_layers} dx thick) must cover the kernel's support R h = "
                          f"{KERNEL_RADIUS * n.h_over_dx:g} dx; set 'numerics.wall_layers' = {need} (or more)")


MAX_JITTER = 0.25             # of dx: beyond this two neighbours could swap or nearly coincide


def _jitter(n: dict) -> float:
    j = _num(n, "jitter", "numerics", nonneg=True)
    if j > MAX_JITTER:
        raise ConfigError(f"'numerics.jitter' = {j} is too large: at most {MAX_JITTER} (of dx), so that no two "
                          "particles of the initial lattice come closer than half a spacing")
    return j


def _support(e: dict, where: str) -> float:
    f = _num(e, "support", where, positive=True)
    if f > 1.0:
        raise ConfigError(f"'{where}.support' = {f} must be at most 1: the sensor's kernel cannot reach beyond "
                          "the neighbour search (R h)")
    return f


def _dimensions(n: dict) -> int:
    d = n["dimensions"]
    if isinstance(d, bool) or d not in DIMENSIONS:
        raise ConfigError(f"'numerics.dimensions' must be 2 or 3, got {_short(d)}")
    return int(d)


def _flush_samples(o: dict) -> int:
    n = _num(o, "flush_samples", "output", positive=True, integer=True)
    if n > MAX_FLUSH_SAMPLES:
        raise ConfigError(f"'output.flush_samples' = {n} is too large (at most {MAX_FLUSH_SAMPLES}; "
                          "the buffer lives on the device)")
    return n


def cfl_limit(n: Numerics) -> float:
    """The largest CFL number of eq. (13) the scene check accepts for these numerics: ``CFL_MAX``,
    or ``CFL_MAX_WALL_OPTION`` with a wall density floor of at least ``WALL_FLOOR_FOR_CFL`` or the
    wall pressure clamp (each measured on the violent cases: renders/stability/REPORT.md)."""
    option = n.clamp_wall_pressure or n.wall_density_floor >= WALL_FLOOR_FOR_CFL
    return CFL_MAX_WALL_OPTION if option else CFL_MAX


def flow_speed(f: Fluid, c: Column) -> float:
    """The speed scale that ``numerics.sound_speed_factor`` multiplies into c0: the dam-break front
    speed sqrt(2 g y0), or the column's own speed where it starts faster."""
    return max(math.sqrt(2.0 * f.gravity * c.height), abs(c.velocity_x))


def _check_numbers(s: Scene) -> None:
    """The derived numbers (c0, dt, steps, the hydrostatic compression) are finite and make
    sense, so that ``Scene.derived`` and the solver never overflow or divide by zero."""
    n, f, c, tm = s.numerics, s.fluid, s.column, s.time
    front = flow_speed(f, c)
    if n.c0 > 0:
        c0, c0_key = n.c0, "numerics.c0"
    else:
        c0, c0_key = n.sound_speed_factor * front, "numerics.sound_speed_factor"
    if not (math.isfinite(c0) and c0 > 0 and math.isfinite(front)):
        raise ConfigError(f"'{c0_key}' with 'fluid.gravity' = {f.gravity} and 'column.height' = {c.height} "
                          f"gives the sound speed c0 = {c0!r} m/s; it must be finite and > 0")
    # the column's own weight compresses the bed layer to rho/rho0 = (1 + gamma g y0 / c0^2)^(1/gamma)
    if f.gamma > MAX_GAMMA:
        raise ConfigError(f"'fluid.gamma' = {f.gamma} is far beyond the Tait exponents of liquids (7 for "
                          f"water); at most {MAX_GAMMA}")
    log_ratio = math.log1p(f.gamma * f.gravity * c.height / c0 / c0) / f.gamma
    if not log_ratio < math.log(n.max_density_ratio):
        ratio = math.exp(min(log_ratio, 700.0))
        raise ConfigError(f"'{c0_key}' gives c0 = {c0:.3g} m/s, so low that the column's weight alone "
                          f"compresses the water at the bed to rho/rho0 = (1 + 'fluid.gamma' g y0 / c0^2)"
                          f"^(1/gamma) = {ratio:.3g}, beyond 'numerics.max_density_ratio' = "
                          f"{n.max_density_ratio}; raise the sound speed")
    dt = tm.dt if tm.dt > 0 else n.cfl * n.h / c0
    c0_from = ("'numerics.c0'" if n.c0 > 0 else
               "'numerics.sound_speed_factor' x sqrt(2 'fluid.gravity' 'column.height') (or x "
               "|'column.velocity_x'| where larger)")
    dt_from = ("'time.dt'" if tm.dt > 0 else
               f"'numerics.cfl' x h / c0 (h = 'numerics.h_over_dx' x 'numerics.dx'), with c0 = {c0:.3g} m/s "
               f"from {c0_from}")
    if not (math.isfinite(dt) and dt > 0):
        raise ConfigError(f"the time step dt = {dt!r} s (from {dt_from}) must be finite and > 0")
    steps = tm.t_end / dt
    if not steps <= 2_000_000_000:
        raise ConfigError(f"'time.t_end' = {tm.t_end} s needs {steps:.3g} steps of dt = {dt:.3g} s "
                          f"(from {dt_from}); too many")
    if math.ceil(steps - 1e-9) < 1:
        raise ConfigError(f"'time.t_end' = {tm.t_end} s is shorter than one time step: dt = {dt:.3g} s "
                          f"(from {dt_from})")
    big = 1e30 if n.precision == "f32" else 1e300
    for key, value, what in (("fluid.rho0", f.rho0 * c0 * c0 / f.gamma, "the Tait constant B = rho0 c0^2 / gamma"),
                             ("fluid.rho0", f.rho0 * n.dx * n.dx, "the particle mass rho0 dx^2"),
                             ("fluid.gravity", f.rho0 * f.gravity * c.height, "the pressure rho0 g y0")):
        if not 1.0 / big < value < big:
            raise ConfigError(f"'{key}': {what} = {value:.3g} is beyond what '{n.precision}' precision "
                              "holds; give the scene in SI units")


def _check_dimensions(s: Scene) -> None:
    """The keys of the third dimension: breadth, front/back walls, periodic z."""
    t, n = s.tank, s.numerics
    zwalls = [w for w in t.walls if w in SIDE_WALLS_Z]
    if n.dimensions == 2:
        if zwalls:
            raise ConfigError(f"'tank.walls': {zwalls[0]!r} is a wall at z = 0 or z = breadth, only in a 3D "
                              "scene ('numerics.dimensions' = 3)")
        if t.periodic_z:
            raise ConfigError("'tank.periodic_z' applies only to a 3D scene ('numerics.dimensions' = 3)")
        if t.breadth:
            raise ConfigError("'tank.breadth' applies only to a 3D scene ('numerics.dimensions' = 3); "
                              "a 2D scene is per metre of breadth")
        return
    if not t.breadth > 0:
        raise ConfigError("'tank.breadth' (m) must be given and > 0 in a 3D scene")
    if t.periodic_z and zwalls:
        raise ConfigError(f"'tank.periodic_z' = true makes z periodic: drop {zwalls} from 'tank.walls'")
    open_sides = [w for w in SIDE_WALLS_Z if w not in t.walls]
    if not t.periodic_z and open_sides:
        raise ConfigError(f"'tank.walls' has no {' and no '.join(repr(w) for w in open_sides)} wall and "
                          "'tank.periodic_z' is false: the column spans the breadth, so the water would spill "
                          f"off the open {'sides' if len(open_sides) > 1 else 'side'} at once; add "
                          f"{' and '.join(repr(w) for w in open_sides)} to 'tank.walls', or set "
                          "'tank.periodic_z' = true for a slab")
    if t.breadth / n.dx < MIN_PARTICLES_ACROSS - 1e-9:
        raise ConfigError(f"'numerics.dx' = {n.dx} m gives {t.breadth / n.dx:.1f} particles across "
                          f"'tank.breadth' = {t.breadth} m; at least {MIN_PARTICLES_ACROSS} are needed")
    h = n.h
    if t.periodic_z and t.breadth < PERIODIC_MIN_CELLS * h:
        raise ConfigError(f"'tank.breadth' = {t.breadth} m with 'tank.periodic_z': a periodic slab must be at "
                          f"least {PERIODIC_MIN_CELLS} h = {PERIODIC_MIN_CELLS * h:g} m wide (h = 'numerics.h_over_dx' "
                          "x 'numerics.dx'; the neighbour stencil may not wrap onto itself)")
    for i, p in enumerate(s.sensors.points):
        if not p.position and p.z > t.breadth:
            raise ConfigError(f"'sensors.points[{i}].z' = {p.z} m is beyond 'tank.breadth' = {t.breadth} m")


def _check_gate(s: Scene) -> None:
    g, t, c, n = s.gate, s.tank, s.column, s.numerics
    if g.wall_acceleration != "normal" and not g.acceleration > 0:
        raise ConfigError(f"'gate.wall_acceleration' = {g.wall_acceleration!r} applies to a gate that speeds up from "
                          "rest ('gate.acceleration' > 0)")
    if g.speed <= 0:
        if g.travel:
            raise ConfigError("'gate.travel' is given but 'gate.speed' = 0 (no gate)")
        if g.acceleration:
            raise ConfigError("'gate.acceleration' is given but 'gate.speed' = 0 (no gate): the gate speeds up "
                              "from rest at 'gate.acceleration' to 'gate.speed'")
        return
    if c.width + n.wall_layers * n.dx >= t.length:
        raise ConfigError(f"'gate.speed' > 0: the gate's {n.wall_layers} layers at the column's face "
                          f"('column.width' = {c.width} m) do not fit before the end of the tank "
                          f"('tank.length' = {t.length} m)")
    if c.height + n.wall_layers * n.dx > t.height:
        raise ConfigError(f"'gate.speed' > 0: the gate plate ('column.height' + {n.wall_layers} dx) is taller "
                          f"than the tank ('tank.height' = {t.height} m)")


def _check_wall_slip(s: Scene) -> None:
    """The no-slip wall's laminar viscosity: given, and resolved by the time step (Morris et al.
    1997: dt <= 0.125 h^2 / nu)."""
    n, f = s.numerics, s.fluid
    if n.wall_slip != "no_slip":
        return
    if not f.viscosity > 0:
        raise ConfigError("'numerics.wall_slip' = \"no_slip\" needs the laminar viscosity 'fluid.viscosity' > 0 "
                          "(m^2/s, kinematic; water 1e-6)")
    d = s.derived()
    limit = VISCOUS_DT_FACTOR * d.h ** 2 / f.viscosity
    if d.dt > limit:
        raise ConfigError(f"'fluid.viscosity' = {f.viscosity} m^2/s with 'numerics.wall_slip' = \"no_slip\" needs "
                          f"dt <= {VISCOUS_DT_FACTOR} h^2 / nu = {limit:.3g} s (Morris et al. 1997), but dt = "
                          f"{d.dt:.3g} s; lower the viscosity, 'numerics.cfl' or 'time.dt'")


def _check_consistency(s: Scene) -> None:
    _check_wall_layers(s.numerics)
    _check_dimensions(s)
    _check_gate(s)
    _check_gauges(s)
    t, c, n = s.tank, s.column, s.numerics
    if c.width > t.length + 1e-12:
        raise ConfigError(f"'column.width' = {c.width} m is wider than the tank ('tank.length' = {t.length} m)")
    if c.height >= t.height:
        raise ConfigError(f"'column.height' = {c.height} m must be below the top of the walls "
                          f"('tank.height' = {t.height} m)")
    if abs(c.wave_amplitude) > 0.5 * c.height or c.height + abs(c.wave_amplitude) >= t.height:
        raise ConfigError(f"'column.wave_amplitude' = {c.wave_amplitude} m: the surface must stay within half the "
                          f"column's height ('column.height' = {c.height} m) of it and below the top of the walls "
                          f"('tank.height' = {t.height} m)")
    for key, size in (("column.width", c.width), ("column.height", c.height)):
        least = MIN_LAYER_PARTICLES if key == "column.height" and c.velocity_x else MIN_PARTICLES_ACROSS
        if size / n.dx < least - 1e-9:
            raise ConfigError(f"'numerics.dx' = {n.dx} m gives {size / n.dx:.1f} particles across "
                              f"'{key}' = {size} m; at least {least} are needed")
    cfl_max = cfl_limit(n)
    if n.cfl > cfl_max:
        more = "" if cfl_max >= CFL_MAX_WALL_OPTION else (
            f"; up to {CFL_MAX_WALL_OPTION} with 'numerics.wall_density_floor' = {WALL_FLOOR_FOR_CFL} or "
            "'numerics.clamp_wall_pressure' = true (not in the paper: both rectify the impact's ringing)")
        raise ConfigError(f"'numerics.cfl' = {n.cfl} is above {cfl_max}, the largest value of eq. (13) "
                          f"with which every violent case finished (renders/stability/REPORT.md){more}")
    if n.max_density_ratio <= 1.0:
        raise ConfigError(f"'numerics.max_density_ratio' must be > 1, got {n.max_density_ratio}")
    cells = (t.length / n.dx + 2 * n.wall_layers) * (t.height / n.dx + n.wall_layers)
    if n.dimensions == 3:
        cells *= t.breadth / n.dx + 2 * n.wall_layers
    if not cells <= MAX_PARTICLES:
        raise ConfigError(f"'numerics.dx' = {n.dx} m makes about {cells:.3g} lattice sites in the tank, "
                          f"more than {MAX_PARTICLES:.0e}; use a larger dx")
    _check_numbers(s)
    _check_wall_slip(s)
    d = s.derived()
    if s.time.dt > 0:
        limit = cfl_max * d.h / d.c0
        if s.time.dt > limit:
            raise ConfigError(f"'time.dt' = {s.time.dt} s breaks eq. (13): dt <= {cfl_max} h / c0 = {limit:.3g} s")
    if d.n_steps > 2_000_000_000:
        raise ConfigError(f"'time.t_end' = {s.time.t_end} s needs {d.n_steps:.3g} steps; too many")
    names = [p.name for p in s.sensors.points] + [a.name for a in s.sensors.arrays]
    dup = {x for x in names if names.count(x) > 1}
    if dup:
        raise ConfigError(f"'sensors': the name {sorted(dup)[0]!r} is used twice")
    for i, p in enumerate(s.sensors.points):
        where = f"sensors.points[{i}]"
        if p.position:
            x, y = p.position
            if not (0.0 <= x <= t.length and 0.0 <= y <= t.height):
                raise ConfigError(f"'{where}.position' = [{x}, {y}] is outside the tank "
                                  f"(0 <= x <= {t.length}, 0 <= y <= {t.height})")
        elif p.wall == "bottom":
            if p.x > t.length:
                raise ConfigError(f"'{where}.x' = {p.x} m is beyond the tank ('tank.length' = {t.length} m)")
        elif p.height > t.height:
            raise ConfigError(f"'{where}.height' = {p.height} m is above the wall ('tank.height' = {t.height} m)")
        if p.offset >= d.h * KERNEL_RADIUS * 10:
            raise ConfigError(f"'{where}.offset' = {p.offset} m is far from the wall; use position = [x, y]")
    for i, a in enumerate(s.sensors.arrays):
        where = f"sensors.arrays[{i}]"
        top = t.length if a.wall == "bottom" else t.height
        end = a.end if a.end > 0 else top
        if end > top + 1e-12:
            raise ConfigError(f"'{where}.end' = {a.end} m is beyond the wall (length {top} m)")
        if a.start >= end:
            raise ConfigError(f"'{where}': start = {a.start} m must be below end = {end} m")


def _drop_missing_wall_sensors(s: Scene) -> Scene:
    keep_p = tuple(p for p in s.sensors.points if not p.wall or p.wall in s.tank.walls)
    keep_a = tuple(a for a in s.sensors.arrays if a.wall in s.tank.walls)
    dropped = [p.name for p in s.sensors.points if p not in keep_p] + \
              [a.name for a in s.sensors.arrays if a not in keep_a]
    if not dropped:
        return s
    warnings.warn(f"scene {s.name!r}: sensors on walls the tank does not have are left out: "
                  f"{', '.join(dropped)}", stacklevel=3)
    from dataclasses import replace
    return replace(s, sensors=replace(s.sensors, points=keep_p, arrays=keep_a))


def _drop_gauges_beyond_the_tank(s: Scene) -> Scene:
    beyond = [(i, g) for i, g in enumerate(s.gauges) if g.x >= s.tank.length]
    if not beyond:
        return s
    warnings.warn(f"scene {s.name!r}: gauges at or beyond the tank's end ('tank.length' = {s.tank.length} m) are "
                  "left out: " + ", ".join(f"{g.name} ('gauges[{i}].x' = {g.x} m)" for i, g in beyond), stacklevel=3)
    from dataclasses import replace
    return replace(s, gauges=tuple(g for g in s.gauges if g.x < s.tank.length))


# ----------------------------------------------------------------------------- TOML writing
def toml_value(v) -> str:
    """A scalar or list as a TOML literal (a JSON string is a TOML basic string)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def dump_toml(d: dict) -> str:
    """Write the scene dict (scalars, tables, arrays of tables of scalars) as TOML."""
    def table_array(v) -> bool:
        return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)

    lines = [f"{k} = {toml_value(v)}" for k, v in d.items() if not isinstance(v, dict) and not table_array(v)]
    for k, v in d.items():
        if not isinstance(v, dict):
            continue
        lines.append(f"\n[{k}]")
        tables = []
        for kk, vv in v.items():
            if isinstance(vv, list) and vv and all(isinstance(x, dict) for x in vv):
                tables.append((kk, vv))
            elif isinstance(vv, list) and not vv and kk in ("points", "arrays"):
                lines.append(f"{kk} = []")
            else:
                lines.append(f"{kk} = {toml_value(vv)}")
        for kk, entries in tables:
            for e in entries:
                lines.append(f"\n[[{k}.{kk}]]")
                lines.extend(f"{a} = {toml_value(b)}" for a, b in e.items() if b is not None)
    for k, v in d.items():               # top-level arrays of tables ([[gauges]]) after every table
        if table_array(v):
            for e in v:
                lines.append(f"\n[[{k}]]")
                lines.extend(f"{a} = {toml_value(b)}" for a, b in e.items() if b is not None)
    return "\n".join(lines) + "\n"


def same_scene(config_toml: str, scene: "Scene") -> bool:
    """True when a stored resolved scene (a run file's ``config_toml``) describes ``scene``.

    The text is parsed with today's defaults, so a key added to defaults.toml after the run
    was made counts as its default rather than as a difference."""
    try:
        return loads_scene(config_toml, default_name=scene.name).to_dict() == scene.to_dict()
    except ConfigError:
        return False


def scene_fields() -> list[str]:
    """Dotted names of every scalar scene key (for documentation and fuzzing)."""
    out = []
    for k, v in load_defaults().items():
        if isinstance(v, dict):
            out.extend(f"{k}.{kk}" for kk in v)
        else:
            out.append(k)
    return out
