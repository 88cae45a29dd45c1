"""Scene configuration: TOML parsed once into typed, validated, frozen objects.

``load_scene(path, overrides)`` merges a case file over ``defaults.toml`` (the one documented
table of every key), applies ``--set key=value`` overrides, checks types and geometry and
returns a :class:`Scene`. Every rejection is a :class:`ConfigError` whose message names the
key. Derived numbers (h, c0, dt, steps) are computed here, once, in :meth:`Scene.derived`.
"""
from __future__ import annotations

import math
import tomllib
import warnings
from dataclasses import dataclass, field, fields, asdict
from pathlib import Path

DEFAULTS_PATH = Path(__file__).with_name("defaults.toml")
WALL_NAMES = ("left", "bottom", "right")
PRECISIONS = ("f32", "f64")
MIN_PARTICLES_ACROSS = 4      # fewer particles across the column than this cannot resolve it
CFL_MAX = 0.4                 # the largest CFL number of eq. (13) that stays stable (tests/test_stability.py)
KERNEL_RADIUS = 3.0           # truncation radius R of the Gaussian kernel, eq. (1)
MAX_PARTICLES = 50_000_000    # beyond this the memory of one process is the problem, not the physics


class ConfigError(ValueError):
    """Bad scene input; the message names the key."""


# ----------------------------------------------------------------------------- typed scene
@dataclass(frozen=True)
class Tank:
    length: float
    height: float
    walls: tuple[str, ...]


@dataclass(frozen=True)
class Column:
    width: float
    height: float


@dataclass(frozen=True)
class Fluid:
    rho0: float
    gamma: float
    gravity: float


@dataclass(frozen=True)
class Numerics:
    dx: float
    sound_speed_factor: float
    c0: float
    cfl: float
    alpha: float
    alpha_wall_factor: float
    viscosity_epsilon: float
    shepard_interval: int
    wall_layers: int
    precision: str
    check_interval: int
    max_density_ratio: float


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
    position: tuple[float, ...]  # free point (x, y); empty for wall sensors
    offset: float        # m, from the wall face into the fluid


@dataclass(frozen=True)
class SensorArray:
    name: str
    wall: str
    spacing: float       # m, 0 = dx
    start: float         # m along the wall
    end: float           # m along the wall, 0 = to the top (side walls) or the end (bottom)
    offset: float


@dataclass(frozen=True)
class Sensors:
    interval: int
    hydrostatic_correction: bool
    points: tuple[PointSensor, ...]
    arrays: tuple[SensorArray, ...]


@dataclass(frozen=True)
class Output:
    frame_interval: float
    checkpoint_interval: float
    flush_samples: int
    progress: bool


@dataclass(frozen=True)
class Derived:
    """Numbers that follow from the scene; computed in one place."""
    h: float              # smoothing length, = dx (eq. 1)
    support: float        # kernel support radius, R h
    c0: float             # sound speed, m/s
    dt: float             # time step, s (eq. 13)
    n_steps: int          # steps to reach t_end
    particle_volume: float  # dx^2 (unit depth)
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

    @property
    def has_right_wall(self) -> bool:
        return "right" in self.tank.walls

    def derived(self) -> Derived:
        n, f, c = self.numerics, self.fluid, self.column
        h = n.dx
        front = math.sqrt(2.0 * f.gravity * c.height)
        c0 = n.c0 if n.c0 > 0 else n.sound_speed_factor * front
        dt = self.time.dt if self.time.dt > 0 else n.cfl * h / c0
        return Derived(h=h, support=KERNEL_RADIUS * h, c0=c0, dt=dt,
                       n_steps=int(math.ceil(self.time.t_end / dt - 1e-9)),
                       particle_volume=n.dx * n.dx,
                       time_scale=math.sqrt(c.height / f.gravity), front_speed=front)

    def to_dict(self) -> dict:
        d = asdict(self)
        d.pop("source")
        d["tank"]["walls"] = list(self.tank.walls)
        d["sensors"]["points"] = [_sensor_dict(p) for p in self.sensors.points]
        d["sensors"]["arrays"] = [_sensor_dict(a) for a in self.sensors.arrays]
        return d

    def to_toml(self) -> str:
        """The resolved scene (all defaults filled in) as TOML; ``loads_scene`` reads it back."""
        return dump_toml(self.to_dict())


def _sensor_dict(s) -> dict:
    """A sensor entry as a case file writes it (only the keys that apply to it)."""
    d = asdict(s)
    if isinstance(s, PointSensor):
        if s.position:
            return {"name": s.name, "position": list(s.position)}
        d.pop("position")
        d.pop("height" if s.wall == "bottom" else "x")
    return d


# ----------------------------------------------------------------------------- loading
def load_defaults() -> dict:
    with open(DEFAULTS_PATH, "rb") as fh:
        return tomllib.load(fh)


def load_scene(path, overrides: list[str] | tuple[str, ...] = ()) -> Scene:
    """Read a case file, merge it over the defaults, apply ``KEY=VALUE`` overrides, validate."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such scene file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read the scene file ({exc})") from None
    return loads_scene(text, overrides, source=str(path), default_name=path.stem)


def loads_scene(text: str, overrides=(), source: str = "<string>", default_name: str = "scene") -> Scene:
    try:
        case = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: not valid TOML ({exc})") from None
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
            raise ConfigError(f"unknown key '{dotted}'" + _suggest(key, defaults))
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


def _apply_override(merged: dict, defaults: dict, item: str) -> None:
    if "=" not in item:
        raise ConfigError(f"--set {item!r}: expected KEY=VALUE, e.g. numerics.dx=0.012")
    key, raw = item.split("=", 1)
    key, raw = key.strip(), raw.strip()
    parts = key.split(".")
    node, dnode = merged, defaults
    for i, part in enumerate(parts):
        if not isinstance(dnode, dict) or part not in dnode:
            where = ".".join(parts[:i + 1])
            raise ConfigError(f"--set: unknown key '{where}'"
                              + (_suggest(part, dnode) if isinstance(dnode, dict) else ""))
        if i < len(parts) - 1:
            node, dnode = node[part], dnode[part]
    if isinstance(dnode[parts[-1]], dict):
        raise ConfigError(f"--set: '{key}' is a table; set one of its keys")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw  # a bare word is taken as a string: --set numerics.precision=f64
    node[parts[-1]] = value


# ----------------------------------------------------------------------------- validation
def _tname(v) -> str:
    return type(v).__name__


def _num(d: dict, key: str, path: str, *, positive=False, nonneg=False, integer=False) -> float:
    v = d[key]
    dotted = f"{path}.{key}" if path else key
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ConfigError(f"'{dotted}' must be a number, got {_tname(v)} {v!r}")
    if integer:
        if isinstance(v, float):
            if not v.is_integer():
                raise ConfigError(f"'{dotted}' must be a whole number, got {v!r}")
            v = int(v)
    if not math.isfinite(v):
        raise ConfigError(f"'{dotted}' must be finite, got {v!r}")
    if positive and not v > 0:
        raise ConfigError(f"'{dotted}' must be > 0, got {v!r}")
    if nonneg and v < 0:
        raise ConfigError(f"'{dotted}' must be >= 0, got {v!r}")
    return int(v) if integer else float(v)


def _str(d: dict, key: str, path: str, choices=None) -> str:
    v = d[key]
    dotted = f"{path}.{key}" if path else key
    if not isinstance(v, str):
        raise ConfigError(f"'{dotted}' must be a string, got {_tname(v)} {v!r}")
    if choices is not None and v not in choices:
        raise ConfigError(f"'{dotted}' must be one of {', '.join(map(repr, choices))}, got {v!r}")
    return v


def _bool(d: dict, key: str, path: str) -> bool:
    v = d[key]
    if not isinstance(v, bool):
        raise ConfigError(f"'{path}.{key}' must be true or false, got {_tname(v)} {v!r}")
    return v


SENSOR_POINT_KEYS = {"name": "", "wall": "right", "height": None, "x": None, "position": None, "offset": 0.0}
SENSOR_ARRAY_KEYS = {"name": "", "wall": "right", "spacing": 0.0, "start": 0.0, "end": 0.0, "offset": 0.0}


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
                raise ConfigError(f"unknown key '{where}.{key}'" + _suggest(key, allowed))
        e = {**allowed, **entry}
        if not isinstance(e["name"], str) or not e["name"].strip():
            raise ConfigError(f"'{where}.name' must be a non-empty string")
        if len(e["name"]) > 64 or not e["name"].isprintable():
            raise ConfigError(f"'{where}.name' must be at most 64 printable characters")
        out.append(e)
    return out


def _build(d: dict, source: str) -> Scene:
    name = _str(d, "name", "")
    if not name or len(name) > 100 or any(c in name for c in '/\\\0') or not name.isprintable() \
            or name in (".", ".."):
        raise ConfigError(f"'name' must be a plain file name (no slashes), got {name!r}")
    description = _str(d, "description", "")

    t = d["tank"]
    walls = t["walls"]
    if not isinstance(walls, list) or not all(isinstance(w, str) for w in walls):
        raise ConfigError(f"'tank.walls' must be a list of strings from {list(WALL_NAMES)}, got {walls!r}")
    for w in walls:
        if w not in WALL_NAMES:
            raise ConfigError(f"'tank.walls': unknown wall {w!r}; walls are {', '.join(WALL_NAMES)}")
    if len(set(walls)) != len(walls):
        raise ConfigError(f"'tank.walls' names a wall twice: {walls!r}")
    if "bottom" not in walls:
        raise ConfigError("'tank.walls' must contain \"bottom\": the fluid needs a bed")
    tank = Tank(length=_num(t, "length", "tank", positive=True),
                height=_num(t, "height", "tank", positive=True),
                walls=tuple(w for w in WALL_NAMES if w in walls))

    c = d["column"]
    column = Column(width=_num(c, "width", "column", positive=True),
                    height=_num(c, "height", "column", positive=True))
    f = d["fluid"]
    fluid = Fluid(rho0=_num(f, "rho0", "fluid", positive=True),
                  gamma=_num(f, "gamma", "fluid", positive=True),
                  gravity=_num(f, "gravity", "fluid", positive=True))
    n = d["numerics"]
    numerics = Numerics(
        dx=_num(n, "dx", "numerics", positive=True),
        sound_speed_factor=_num(n, "sound_speed_factor", "numerics", positive=True),
        c0=_num(n, "c0", "numerics", nonneg=True),
        cfl=_num(n, "cfl", "numerics", positive=True),
        alpha=_num(n, "alpha", "numerics", nonneg=True),
        alpha_wall_factor=_num(n, "alpha_wall_factor", "numerics", nonneg=True),
        viscosity_epsilon=_num(n, "viscosity_epsilon", "numerics", positive=True),
        shepard_interval=_num(n, "shepard_interval", "numerics", nonneg=True, integer=True),
        wall_layers=_num(n, "wall_layers", "numerics", positive=True, integer=True),
        precision=_str(n, "precision", "numerics", PRECISIONS),
        check_interval=_num(n, "check_interval", "numerics", positive=True, integer=True),
        max_density_ratio=_num(n, "max_density_ratio", "numerics", positive=True),
    )
    tm = d["time"]
    time = Time(t_end=_num(tm, "t_end", "time", positive=True), dt=_num(tm, "dt", "time", nonneg=True))
    s = d["sensors"]
    points = []
    for i, e in enumerate(_entries(s["points"], "sensors.points", SENSOR_POINT_KEYS)):
        where = f"sensors.points[{i}]"
        pos = e["position"]
        if pos is not None:
            if (not isinstance(pos, list) or len(pos) != 2
                    or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                               for v in pos)):
                raise ConfigError(f"'{where}.position' must be [x, y] in m, got {pos!r}")
            if e["height"] is not None or e["x"] is not None:
                raise ConfigError(f"'{where}': give either position or wall with height/x, not both")
            points.append(PointSensor(name=e["name"], wall="", height=0.0, x=0.0,
                                      position=(float(pos[0]), float(pos[1])), offset=0.0))
            continue
        wall = _str(e, "wall", where, WALL_NAMES)
        along = "x" if wall == "bottom" else "height"
        other = "height" if wall == "bottom" else "x"
        if e[along] is None:
            raise ConfigError(f"'{where}': a sensor on the {wall} wall needs '{along}' (m)")
        if e[other] is not None:
            raise ConfigError(f"'{where}.{other}' does not apply to a sensor on the {wall} wall; use '{along}'")
        points.append(PointSensor(name=e["name"], wall=wall,
                                  height=_num(e, "height", where, nonneg=True) if along == "height" else 0.0,
                                  x=_num(e, "x", where, nonneg=True) if along == "x" else 0.0,
                                  position=(), offset=_num(e, "offset", where, nonneg=True)))
    arrays = []
    for i, e in enumerate(_entries(s["arrays"], "sensors.arrays", SENSOR_ARRAY_KEYS)):
        where = f"sensors.arrays[{i}]"
        arrays.append(SensorArray(name=e["name"], wall=_str(e, "wall", where, WALL_NAMES),
                                  spacing=_num(e, "spacing", where, nonneg=True),
                                  start=_num(e, "start", where, nonneg=True),
                                  end=_num(e, "end", where, nonneg=True),
                                  offset=_num(e, "offset", where, nonneg=True)))
    sensors = Sensors(interval=_num(s, "interval", "sensors", positive=True, integer=True),
                      hydrostatic_correction=_bool(s, "hydrostatic_correction", "sensors"),
                      points=tuple(points), arrays=tuple(arrays))
    o = d["output"]
    output = Output(frame_interval=_num(o, "frame_interval", "output", nonneg=True),
                    checkpoint_interval=_num(o, "checkpoint_interval", "output", nonneg=True),
                    flush_samples=_num(o, "flush_samples", "output", positive=True, integer=True),
                    progress=_bool(o, "progress", "output"))
    scene = Scene(name=name, description=description, tank=tank, column=column, fluid=fluid,
                  numerics=numerics, time=time, sensors=sensors, output=output, source=source)
    _check_consistency(scene)
    return _drop_missing_wall_sensors(scene)


def _check_consistency(s: Scene) -> None:
    t, c, n = s.tank, s.column, s.numerics
    if c.width > t.length + 1e-12:
        raise ConfigError(f"'column.width' = {c.width} m is wider than the tank ('tank.length' = {t.length} m)")
    if c.height >= t.height:
        raise ConfigError(f"'column.height' = {c.height} m must be below the top of the walls "
                          f"('tank.height' = {t.height} m)")
    for key, size in (("column.width", c.width), ("column.height", c.height)):
        if size / n.dx < MIN_PARTICLES_ACROSS - 1e-9:
            raise ConfigError(f"'numerics.dx' = {n.dx} m gives {size / n.dx:.1f} particles across "
                              f"'{key}' = {size} m; at least {MIN_PARTICLES_ACROSS} are needed")
    if n.cfl > CFL_MAX:
        raise ConfigError(f"'numerics.cfl' = {n.cfl} is above {CFL_MAX}, the largest value of eq. (13) "
                          "with which the scheme was found stable")
    if n.max_density_ratio <= 1.0:
        raise ConfigError(f"'numerics.max_density_ratio' must be > 1, got {n.max_density_ratio}")
    cells = (t.length + 2 * n.wall_layers * n.dx) * (t.height + n.wall_layers * n.dx) / n.dx ** 2
    if cells > MAX_PARTICLES:
        raise ConfigError(f"'numerics.dx' = {n.dx} m makes about {cells:.3g} lattice sites in the tank, "
                          f"more than {MAX_PARTICLES:.0e}; use a larger dx")
    d = s.derived()
    if s.time.dt > 0:
        limit = CFL_MAX * d.h / d.c0
        if s.time.dt > limit:
            raise ConfigError(f"'time.dt' = {s.time.dt} s breaks eq. (13): dt <= {CFL_MAX} h / c0 = {limit:.3g} s")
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
        if p.offset >= s.numerics.dx * KERNEL_RADIUS * 10:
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


# ----------------------------------------------------------------------------- TOML writing
def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") \
            .replace("\t", "\\t").replace("\r", "\\r") + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def dump_toml(d: dict) -> str:
    """Write the scene dict (scalars, tables, arrays of tables of scalars) as TOML."""
    lines = [f"{k} = {_toml_value(v)}" for k, v in d.items() if not isinstance(v, dict)]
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
                lines.append(f"{kk} = {_toml_value(vv)}")
        for kk, entries in tables:
            for e in entries:
                lines.append(f"\n[[{k}.{kk}]]")
                lines.extend(f"{a} = {_toml_value(b)}" for a, b in e.items() if b is not None)
    return "\n".join(lines) + "\n"


def scene_fields() -> list[str]:
    """Dotted names of every scalar scene key (for documentation and fuzzing)."""
    out = []
    for k, v in load_defaults().items():
        if isinstance(v, dict):
            out.extend(f"{k}.{kk}" for kk in v)
        else:
            out.append(k)
    return out
