"""Scene geometry: fluid lattice, dummy-wall layers and sensor positions, as numpy arrays.

Pure and Taichi-free, so it can be tested and inspected on its own. Coordinates: x = 0 at
the inner face of the upstream (left) wall, y = 0 at the bed; the downstream wall's inner
face is at x = tank.length.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import Scene
from .physics import KERNEL_RADIUS, kernel_w_np, tait_density_np


@dataclass
class Particles:
    """Initial state. Fluid first (ids 0..n_fluid-1), then the dummy wall particles."""
    fluid_x: np.ndarray      # (nf, 2) m
    fluid_rho: np.ndarray    # (nf,) kg/m^3, hydrostatic through the inverse of eq. (4)
    fluid_mass: np.ndarray   # (nf,) kg per unit depth
    wall_x: np.ndarray       # (nw, 2) m
    wall_side: np.ndarray    # (nw,) 0 left, 1 bottom, 2 right (for drawing and checks)
    fluid_v: np.ndarray | None = None   # (nf, d) m/s initial velocities; None: at rest
    wall_v: np.ndarray | None = None    # (nw, d) m/s dummy-particle velocities (the gate's lift); None: fixed.
    #   With no gate in the scene (gate.speed = 0) a wall particle keeps its position and velocity: a wall that
    #   slides in its own plane (a test's Couette wall)

    @property
    def gate(self) -> np.ndarray:
        """Mask of the dummy particles that form the gate."""
        return np.asarray(self.wall_side) == WALL_SIDES["gate"]

    @property
    def n_fluid(self) -> int:
        return len(self.fluid_x)

    @property
    def n_wall(self) -> int:
        return len(self.wall_x)


@dataclass
class SensorLayout:
    names: list[str]
    position: np.ndarray     # (m, 2) m
    area: np.ndarray         # (m,) m^2 per unit depth; 0 for point sensors
    group: list[str]
    wall: list[str]
    support: np.ndarray | None = None   # (m,) each sensor's kernel smoothing length / h (1: the kernel's)

    def as_dict(self) -> dict:
        return {"names": self.names, "position": self.position, "area": self.area,
                "group": self.group, "wall": self.wall}


@dataclass
class GaugeLayout:
    names: list[str]
    position: np.ndarray     # (g, d) m: each gauge's foot on the bed, (x, 0[, z])

    def as_dict(self) -> dict:
        return {"names": self.names, "position": self.position}


@dataclass
class Domain:
    """The box that particles may occupy, per axis (x, y[, z]); fluid outside it has left the
    computation. ``period_z`` > 0: z is periodic with that period (then lo[2] = 0)."""
    lo: tuple[float, ...]
    hi: tuple[float, ...]
    period_z: float = 0.0

    @property
    def dim(self) -> int:
        return len(self.lo)


def _lattice_count(length: float, dx: float) -> int:
    return max(int(round(length / dx)), 1)


def breadth_spacing(scene: Scene) -> float:
    """The fluid's lattice spacing across the breadth (3D): dx where the breadth holds a whole
    number of dx, else the breadth over the lattice count, so that the lattice tiles the breadth
    exactly. A lattice of spacing dx would overrun a breadth of 7.5 dx by half a dx and put the
    last layer of fluid on the back wall's face, half a dx from its first dummy layer (squeezed,
    it is pushed through the wall), or half a dx from its periodic image."""
    b, dx = scene.tank.breadth, scene.numerics.dx
    k = _lattice_count(b, dx)
    return dx if abs(k * dx - b) <= 1e-9 * b else b / k


def fluid_lattice(scene: Scene) -> list[int]:
    """Fluid particles per axis (x, y[, z]) of the column's lattice at spacing dx; it spans the
    tank's breadth in 3D."""
    c, dx = scene.column, scene.numerics.dx
    counts = [_lattice_count(c.width, dx), _lattice_count(c.height, dx)]
    if scene.dim == 3:
        counts.append(_lattice_count(scene.tank.breadth, dx))
    return counts


def build_particles(scene: Scene) -> Particles:
    n, f = scene.numerics, scene.fluid
    dx = n.dx
    c0 = scene.derived().c0
    # fluid: a square (cubic) lattice at spacing dx, cell-centred in the column
    counts = fluid_lattice(scene)
    spacing = [dx, dx] + ([breadth_spacing(scene)] if scene.dim == 3 else [])
    idx = np.meshgrid(*[np.arange(k) for k in counts], indexing="xy")
    fx = np.stack([(i.ravel() + 0.5) * a for i, a in zip(idx, spacing)], axis=1)
    if scene.dim == 3:       # x fastest, then y, then z: the 2D order within each z slice
        fx = fx[np.lexsort((fx[:, 0], fx[:, 1], fx[:, 2]))]
    if n.jitter > 0:          # one realisation of an ensemble: positions displaced, reproducibly
        rng = np.random.default_rng(n.seed)
        fx = fx + rng.uniform(-n.jitter, n.jitter, fx.shape) * dx
    surface = counts[1] * dx
    stretch = 1.0
    if scene.column.wave_amplitude:       # a standing wave's surface: each lattice column stretched to it
        stretch = wave_surface(scene, fx[:, 0]) / surface
        fx[:, 1] *= stretch
    p_hydro = f.rho0 * f.gravity * (surface * stretch - fx[:, 1])   # rests in equilibrium at t = 0
    rho = tait_density_np(p_hydro, f.rho0, c0, f.gamma)
    mass = rho * float(np.prod(spacing)) * stretch             # each particle fills its lattice cell (dx^d)
    wall_x, sides = (_walls_2d if scene.dim == 2 else _walls_3d)(scene)
    wall_v = None
    if scene.gate.speed > 0:
        gx = _gate(scene)
        wall_x = np.concatenate([wall_x, gx])
        sides = np.concatenate([sides, np.full(len(gx), WALL_SIDES["gate"])])
        wall_v = np.zeros_like(wall_x)
        wall_v[-len(gx):, 1] = gate_motion(scene, 0.0)[1]          # 0 for a gate that starts from rest
    fluid_v = None
    if scene.column.velocity_x:
        fluid_v = np.zeros_like(fx)
        fluid_v[:, 0] = scene.column.velocity_x
    return Particles(fluid_x=fx, fluid_rho=rho, fluid_mass=mass, wall_x=wall_x, wall_side=sides, wall_v=wall_v,
                     fluid_v=fluid_v)


def wave_surface(scene: Scene, x) -> np.ndarray:
    """The column's initial top at x (m): the lattice's top (``column.height`` to a whole number of
    dx) plus ``column.wave_amplitude`` cos(``column.wave_mode`` pi x / ``column.width``)."""
    c = scene.column
    top = _lattice_count(c.height, scene.numerics.dx) * scene.numerics.dx
    return top + c.wave_amplitude * np.cos(c.wave_mode * np.pi * np.asarray(x, dtype=float) / c.width)


#: wall_side codes of the dummy particles (for drawing and checks)
WALL_SIDES = {"left": 0, "bottom": 1, "right": 2, "front": 3, "back": 4, "gate": 5}


def _gate(scene: Scene) -> np.ndarray:
    """The gate: wall_layers layers of dummy particles against the column's face (x from the
    column's width), from the bed to the column's top plus the layers, across the breadth in 3D."""
    n, c = scene.numerics, scene.column
    dx, layers = n.dx, n.wall_layers
    xs = c.width + (np.arange(layers) + 0.5) * dx
    ys = (np.arange(_lattice_count(c.height, dx) + layers) + 0.5) * dx
    axes = [xs, ys] + ([(np.arange(_lattice_count(scene.tank.breadth, dx)) + 0.5) * breadth_spacing(scene)]
                       if scene.dim == 3 else [])
    grid = np.meshgrid(*axes, indexing="ij")
    pos = np.stack([g.ravel() for g in grid], axis=1)
    return pos[np.lexsort(tuple(pos[:, a] for a in range(scene.dim)))]


def gate_travel(scene: Scene) -> float:
    """How far the gate rises before it stops (m): ``gate.travel``, or its own height."""
    n, c = scene.numerics, scene.column
    return scene.gate.travel if scene.gate.travel > 0 else (_lattice_count(c.height, n.dx) + n.wall_layers) * n.dx


def gate_motion(scene: Scene, t: float) -> tuple[float, float, float]:
    """The gate's law of motion while it rises: its lift (m above where it starts), upward speed
    (m/s) and acceleration (m/s^2) at time t >= 0 (the caller stops it after ``gate_travel``).

    With ``gate.acceleration`` a = 0 it rises at V = ``gate.speed`` from t = 0: lift V t. With
    a > 0 it starts from rest: lift a t^2 / 2 and speed a t until t_V = V / a, then
    V t - V^2 / (2 a) at V; its acceleration is a before t_V and 0 from t_V on."""
    g = scene.gate
    v, a = g.speed, g.acceleration
    if a <= 0:
        return v * t, v, 0.0
    t_v = v / a
    if t < t_v:
        return 0.5 * a * t * t, a * t, a
    return v * t - 0.5 * v * v / a, v, 0.0


def gate_lift_time(scene: Scene) -> float:
    """The time (s) the gate of :func:`gate_motion` takes to rise ``gate_travel`` (inf: no gate)."""
    g, travel = scene.gate, gate_travel(scene)
    v, a = g.speed, g.acceleration
    if v <= 0:
        return float("inf")
    if a <= 0:
        return travel / v
    if travel <= 0.5 * v * v / a:
        return float(np.sqrt(2.0 * travel / a))
    return travel / v + 0.5 * v / a


def _walls_2d(scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    t, n = scene.tank, scene.numerics
    dx, layers = n.dx, n.wall_layers
    walls, sides = [], []
    layer = (np.arange(layers) + 0.5) * dx                     # centre offsets outside a face
    has_left, has_right = "left" in t.walls, "right" in t.walls
    # bottom: the bed between the faces, plus the corner blocks under the side walls
    nb = _lattice_count(t.length, dx)
    xs = [(np.arange(nb) + 0.5) * (t.length / nb)]
    if has_left:
        xs.insert(0, -layer[::-1])
    if has_right:
        xs.append(t.length + layer)
    bx = np.concatenate(xs)
    for d in layer:
        walls.append(np.stack([bx, np.full_like(bx, -d)], axis=1))
        sides.append(np.full(len(bx), 1))
    nh = _lattice_count(t.height, dx)
    ys = (np.arange(nh) + 0.5) * (t.height / nh)
    for present, x_of, side in ((has_left, lambda d: -d, 0), (has_right, lambda d: t.length + d, 2)):
        if present:
            for d in layer:
                walls.append(np.stack([np.full_like(ys, x_of(d)), ys], axis=1))
                sides.append(np.full(len(ys), side))
    return np.concatenate(walls), np.concatenate(sides)


def _axis(extent: float, dx: float, layers: int, below: bool, above: bool):
    """Lattice coordinates along one axis: the inside (cell-centred, stretched to tile the
    extent exactly) and the wall layers outside each end that has a wall; with a flag each:
    -1 below the inside, 0 inside, +1 above."""
    k = _lattice_count(extent, dx)
    inside = (np.arange(k) + 0.5) * (extent / k)
    layer = (np.arange(layers) + 0.5) * dx
    parts, where = [inside], [np.zeros(k, dtype=int)]
    if below:
        parts.insert(0, -layer[::-1])
        where.insert(0, -np.ones(layers, dtype=int))
    if above:
        parts.append(extent + layer)
        where.append(np.ones(layers, dtype=int))
    return np.concatenate(parts), np.concatenate(where)


def _walls_3d(scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    """Three layers of dummy particles behind every wall that exists, edges and corners filled:
    the lattice points of the box (tank plus wall layers, open top) that are outside the tank."""
    t, n = scene.tank, scene.numerics
    w = set(t.walls)
    ax = [_axis(t.length, n.dx, n.wall_layers, "left" in w, "right" in w),
          _axis(t.height, n.dx, n.wall_layers, True, False),
          _axis(t.breadth, n.dx, n.wall_layers, "front" in w, "back" in w)]
    gx, gy, gz = np.meshgrid(*[a[0] for a in ax], indexing="ij")
    fx, fy, fz = np.meshgrid(*[a[1] for a in ax], indexing="ij")
    outside = (fx != 0) | (fy != 0) | (fz != 0)
    pos = np.stack([gx[outside], gy[outside], gz[outside]], axis=1)
    fx, fy, fz = fx[outside], fy[outside], fz[outside]
    side = np.where(fy < 0, WALL_SIDES["bottom"],
                    np.where(fx < 0, WALL_SIDES["left"], np.where(fx > 0, WALL_SIDES["right"],
                             np.where(fz < 0, WALL_SIDES["front"], WALL_SIDES["back"]))))
    order = np.lexsort((pos[:, 0], pos[:, 1], pos[:, 2]))
    return pos[order], side[order]


def wall_reference_support(scene: Scene, wall_x: np.ndarray, wall_side=None) -> np.ndarray:
    """Each wall particle's fluid support sum_f V W_wf (eq. 1, V a cell of the fluid's lattice)
    when the whole inside of the tank, 0 <= x <= tank.length and 0 <= y <= tank.height, is
    filled with fluid on the initial lattice: the support of a wetted wall. ``numerics.wall_support_min`` compares the support a
    wall particle actually sees with this one (corners and deep layers see less when wetted).
    The gate's particles (``wall_side``) are wetted from the column's side only."""
    dx = scene.numerics.dx
    h = scene.derived().h
    d = wall_x.shape[1]
    spacing = np.array([dx, dx] + ([breadth_spacing(scene)] if d == 3 else []))   # the fluid's lattice
    reach = int(np.ceil(KERNEL_RADIUS * h / spacing.min())) + 1
    offsets = np.stack(np.meshgrid(*[np.arange(-reach, reach + 1)] * d, indexing="ij"), axis=-1).reshape(-1, d)
    hi = np.array([scene.tank.length, scene.tank.height, scene.tank.breadth][:d])
    n_cells = np.round(hi / dx).astype(int)
    periodic = d == 3 and scene.tank.periodic_z
    out = np.zeros(len(wall_x))
    for lo in range(0, len(wall_x), 4096):                     # chunks bound the memory
        w = wall_x[lo:lo + 4096]
        base = np.floor(w / spacing).astype(int)
        idx = base[:, None, :] + offsets[None, :, :]             # lattice cells around each wall particle
        inside = (idx >= 0) & (idx < n_cells)
        if periodic:                                             # the slab repeats in z: every z is inside
            inside[..., 2] = True
        inside = np.all(inside, axis=-1)
        if wall_side is not None:
            gate = (np.asarray(wall_side)[lo:lo + 4096] == WALL_SIDES["gate"])[:, None]
            upstream = (idx[..., 0] + 0.5) * dx < scene.column.width
            inside &= ~gate | upstream
        r = np.linalg.norm(w[:, None, :] - (idx + 0.5) * spacing, axis=-1)
        out[lo:lo + 4096] = np.sum(np.where(inside, kernel_w_np(r, h, d), 0.0), axis=1) * float(np.prod(spacing))
    return out


def wall_point(scene: Scene, wall: str, along: float, offset: float, z: float | None = None) -> tuple:
    """A point on the inner face of a wall, ``offset`` into the fluid; in 3D at ``z`` across
    (default: the centre line)."""
    if wall == "left":
        xy = (offset, along)
    elif wall == "right":
        xy = (scene.tank.length - offset, along)
    else:
        xy = (along, offset)
    if scene.dim == 2:
        return xy
    return xy + (scene.tank.breadth / 2 if z is None or z < 0 else z,)


def build_sensors(scene: Scene) -> SensorLayout:
    """Point sensors first (in scene order), then each array bottom-up / upstream-down; in 3D an
    array is a grid over the wall, rows along it and ``spacing_z`` columns across the breadth
    (names ``<array>_<row:04d>_<column:03d>``, areas row x column spacing), so that eq. (16) sums
    the whole wall."""
    names, pos, area, group, wall, support = [], [], [], [], [], []
    dx = scene.numerics.dx
    for p in scene.sensors.points:
        if p.position:
            xy = p.position
        else:
            xy = wall_point(scene, p.wall, p.x if p.wall == "bottom" else p.height, p.offset, p.z)
        names.append(p.name)
        pos.append(xy)
        area.append(0.0)
        group.append(p.name)
        wall.append(p.wall)
        support.append(p.support)
    for a in scene.sensors.arrays:
        top = scene.tank.length if a.wall == "bottom" else scene.tank.height
        end = a.end if a.end > 0 else top
        spacing = a.spacing if a.spacing > 0 else dx
        k = max(int(round((end - a.start) / spacing)), 1)
        seg = (end - a.start) / k                               # segments tile [start, end] exactly
        across = [(None, 1.0)]                                  # 2D: unit depth (z0 = 1 m)
        if scene.dim == 3:
            b = scene.tank.breadth
            kz = max(int(round(b / (a.spacing_z if a.spacing_z > 0 else spacing))), 1)
            across = [((j + 0.5) * b / kz, b / kz) for j in range(kz)]
        for i in range(k):
            for j, (z, seg_z) in enumerate(across):
                names.append(f"{a.name}_{i:04d}" + (f"_{j:03d}" if z is not None else ""))
                pos.append(wall_point(scene, a.wall, a.start + (i + 0.5) * seg, a.offset, z))
                area.append(seg * seg_z)
                group.append(a.name)
                wall.append(a.wall)
                support.append(1.0)
    return SensorLayout(names=names, position=np.asarray(pos, dtype=float).reshape(-1, scene.dim),
                        area=np.asarray(area, dtype=float), group=group, wall=wall,
                        support=np.asarray(support, dtype=float))


def build_gauges(scene: Scene) -> GaugeLayout:
    """The water-level gauges in scene order, each at its foot on the bed (in 3D at z, default the
    centre line)."""
    pos = []
    for g in scene.gauges:
        p = (g.x, 0.0)
        if scene.dim == 3:
            p += (scene.tank.breadth / 2 if g.z < 0 else g.z,)
        pos.append(p)
    return GaugeLayout(names=[g.name for g in scene.gauges],
                       position=np.asarray(pos, dtype=float).reshape(-1, scene.dim))


def build_domain(scene: Scene) -> Domain:
    """The tank's inside plus its wall layers; open sides end where the floor ends."""
    t, n = scene.tank, scene.numerics
    thick = n.wall_layers * n.dx
    if scene.dim == 2:
        return Domain(lo=(-thick, -thick), hi=(t.length + thick, t.height))
    if t.periodic_z:
        return Domain(lo=(-thick, -thick, 0.0), hi=(t.length + thick, t.height, t.breadth), period_z=t.breadth)
    return Domain(lo=(-thick, -thick, -thick), hi=(t.length + thick, t.height, t.breadth + thick))
