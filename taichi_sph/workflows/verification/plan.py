"""The verification's runs: the energy budget of lobovsky_03 at several resolutions, the standing
wave at three, the film on a dry wall (a test scene of its own, run here in this process) and the
planar jet on a wall at four thicknesses, with and without the wall support fix.

Runs from a scene file are made or reused through :mod:`taichi_sph.runs` (the same scene and the
same solver code); ``quick``: tiny versions of each (for the tests).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ...report import REPO
from ...runs import Reuse, RunRequest, ensure_run

L03 = REPO / "configs" / "lobovsky_03.toml"
STANDING_WAVE = REPO / "configs" / "standing_wave.toml"
#: lobovsky_03 to T = 8 at these spacings (the shipped 3 mm last: about 15 minutes on 2 cores)
ENERGY_DX = (0.02, 0.01, 0.006, 0.003)
WAVE_DX = (0.02, 0.01, 0.005)
QUICK_ENERGY = ["numerics.dx=0.02", "time.t_end=0.4", "output.frame_interval=0.1"]
QUICK_WAVE = ["numerics.dx=0.02", "time.t_end=1.8", "output.frame_interval=0.5"]
JET = REPO / "configs" / "jet_on_wall.toml"
#: the jet's thickness in particles, and the wall support fix's threshold: shipped, and eq. (7) as written
JET_LAYERS = (1, 2, 4, 10)
JET_SUPPORT = (("shipped", None), ("eq7", "numerics.wall_support_min=0"))
QUICK_JET = ["numerics.dx=0.01", "output.frame_interval=0.02", "time.t_end=0.21"]   # to the window's end


def _mm(dx: float) -> str:
    return f"{dx * 1000:g}mm"


def _validation_run(dx: float, *extra: str) -> list[Path]:
    """Where the validation keeps its lobovsky_03 run at ``dx`` (runs/validation), the shipped scene's
    own run (runs/lobovsky_03): the same scene there is reused, not computed twice."""
    name = f"lobovsky_03_dx{dx * 1000:g}" + "".join(extra)
    return [REPO / "runs" / "validation" / name, REPO / "runs" / "lobovsky_03"]


def energy_runs(runs: Path, quick: bool, reuse: Reuse, log, dxs=ENERGY_DX) -> list:
    """lobovsky_03 to T = 8 at each spacing (the validation's runs where it has them), or the coarse
    case to t = 0.4 s."""
    reqs = ([RunRequest("energy_l03_quick", L03, tuple(QUICK_ENERGY))] if quick else
            [RunRequest(f"energy_l03_{_mm(dx)}", L03, (f"numerics.dx={dx}",)) for dx in dxs])
    dxs = [0.02] if quick else list(dxs)
    return [ensure_run(r, runs, reuse=reuse, log=log, search=_validation_run(dx)) for r, dx in zip(reqs, dxs)]


# ------------------------------------------------------------------------------ orders of convergence
HYDRO = REPO / "configs" / "hydrostatic.toml"
#: the hydrostatic tank's spacings at h = dx (its shipped 10 mm among them)
HYDRO_DX = (0.02, 0.01, 0.005)
#: h / dx at a fixed dx (the hydrostatic tank and lobovsky_03 at ORDER_H_DX), 1 being the runs above
H_OVER_DX = (1.3, 1.6)
ORDER_H_DX = 0.01
QUICK_HYDRO = ["time.t_end=0.3", "numerics.dx=0.05"]


def _h_over(r: float) -> tuple[str, ...]:
    """The overrides of h = r dx with the wall layers that cover its support."""
    from ...scene.config import wall_layers_needed
    return (f"numerics.h_over_dx={r:g}", f"numerics.wall_layers={wall_layers_needed(r)}")


def hydro_runs(runs: Path, quick: bool, reuse: Reuse, log, dxs=HYDRO_DX, ratios=H_OVER_DX) -> tuple[list, list]:
    """The hydrostatic tank at each spacing (h = dx), and at ORDER_H_DX with each h / dx; quick: one
    coarse, short run with h = 1.3 dx."""
    if quick:                             # the h / dx path only (one run cannot give an order in dx)
        at_dx = []
        at_h = [RunRequest("hydro_quick_h1.3", HYDRO, (*QUICK_HYDRO, *_h_over(1.3)))]
    else:
        at_dx = [RunRequest(f"hydro_{_mm(dx)}", HYDRO, (f"numerics.dx={dx}",)) for dx in dxs]
        at_h = [RunRequest(f"hydro_{_mm(ORDER_H_DX)}_h{r:g}", HYDRO, (f"numerics.dx={ORDER_H_DX}", *_h_over(r)))
                for r in ratios]
    search = [REPO / "runs" / "validation" / "hydrostatic", REPO / "runs" / "hydrostatic"]
    return ([ensure_run(r, runs, reuse=reuse, log=log, search=search) for r in at_dx],
            [ensure_run(r, runs, reuse=reuse, log=log) for r in at_h])


def h_runs(runs: Path, quick: bool, reuse: Reuse, log, ratios=H_OVER_DX) -> list:
    """lobovsky_03 at ORDER_H_DX to T = 8 with each h / dx (h = dx is the energy run); quick: none
    (the hydrostatic tank's quick run covers h / dx)."""
    if quick:
        return []
    reqs = [RunRequest(f"l03_{_mm(ORDER_H_DX)}_h{r:g}", L03, (f"numerics.dx={ORDER_H_DX}", *_h_over(r)))
            for r in ratios]
    return [ensure_run(r, runs, reuse=reuse, log=log) for r in reqs]


# ------------------------------------------------------------------------------ sensitivities
#: lobovsky_03 at this spacing (the paper's coarsest, 100 x 50) to T = 8, one parameter changed at a time
SENSITIVITY_DX = 0.006
SENSITIVITY = (("sound speed", "numerics.sound_speed_factor", (20, 30)),
               ("artificial viscosity alpha", "numerics.alpha", (0.02, 0.1)),
               ("Shepard interval", "numerics.shepard_interval", (10, 50)))


def sensitivity_runs(runs: Path, quick: bool, reuse: Reuse, log) -> list[tuple[str, str, object]]:
    """(parameter, value, record) of lobovsky_03 at SENSITIVITY_DX as shipped (parameter "") and with
    each value of SENSITIVITY; quick: the coarse case with twice the sound speed."""
    from ...scene.config import load_scene
    dx = 0.02 if quick else SENSITIVITY_DX
    base = tuple(QUICK_ENERGY) if quick else (f"numerics.dx={dx}",)
    shipped = load_scene(L03).numerics
    out = [("", "", ensure_run(RunRequest("energy_l03_quick" if quick else f"energy_l03_{_mm(dx)}", L03, base),
                               runs, reuse=reuse, log=log, search=_validation_run(dx)))]
    cases = [("sound speed", "numerics.sound_speed_factor", (20,))] if quick else SENSITIVITY
    for label, key, values in cases:
        for v in values:
            search = _validation_run(dx, f"_c{v:g}") if key.endswith("sound_speed_factor") else []
            name = f"sens_{_mm(dx)}_{key.split('.')[-1]}{v:g}"
            rec = ensure_run(RunRequest(name, L03, (*base, f"{key}={v}")), runs, reuse=reuse, log=log, search=search)
            out.append((label, f"{v:g} (shipped {getattr(shipped, key.split('.')[-1]):g})", rec))
    return out


def wave_runs(runs: Path, quick: bool, reuse: Reuse, log, dxs=WAVE_DX) -> list:
    reqs = ([RunRequest("wave_quick", STANDING_WAVE, tuple(QUICK_WAVE))] if quick else
            [RunRequest(f"wave_{_mm(dx)}", STANDING_WAVE, (f"numerics.dx={dx}",)) for dx in dxs])
    return [ensure_run(r, runs, reuse=reuse, log=log) for r in reqs]


def jet_runs(runs: Path, quick: bool, reuse: Reuse, log, layers=JET_LAYERS) -> list:
    """``configs/jet_on_wall.toml`` with the layer ``n`` particles thick (column.height = n dx),
    as shipped and with eq. (7) as written (no wall support fix); quick: 4 particles at dx = 10 mm,
    as shipped."""
    from ...scene.config import load_scene
    dx = load_scene(JET).numerics.dx
    if quick:
        dx = 0.01
        cases = [("jet_quick", (*QUICK_JET, f"column.height={4 * dx:g}"))]
    else:
        cases = [(f"jet_{n}dx_{tag}", (f"column.height={n * dx:g}",) + ((extra,) if extra else ()))
                 for n in layers for tag, extra in JET_SUPPORT]
    return [ensure_run(RunRequest(name, JET, over), runs, reuse=reuse, log=log) for name, over in cases]


# ------------------------------------------------------------------------------ the film on a wall
FILM_DX = 0.01
FILM_T = 0.15                # s: the films fall 11 cm, 11 dx, and stay clear of the bed
FILM_TOML = """
name = "film_on_a_wall"
description = "films 1-3 dx thick and droplets released at rest against dry vertical walls"
[tank]
length = 0.3
height = 0.8
walls = ["left", "bottom", "right"]
[column]                      # sets c0 and the tank's walls only: the fluid is the films below
width = 0.3
height = 0.1
[numerics]
dx = {dx}
[time]
t_end = {t_end}
"""


@dataclass
class FilmGroup:
    """A film or droplet of the scene: its particles' indices and where it starts."""
    name: str
    first: int
    count: int
    wall: str          # "left" or "right"
    thickness: int     # particles across (0: a droplet)


def film_layout(dx: float = FILM_DX, length: float = 0.3):
    """The films and droplets against the walls, apart by more than the kernel's reach: a film 1 dx
    thick (10 dx tall) on the left wall and one 3 dx thick on the right, high up; below them a film
    2 dx thick on the left, a lone droplet and one of 2 x 2 particles on the right. Returns
    (positions (n, 2), groups)."""
    parts, groups = [], []

    def add(name, wall, thickness, nx, ny, y0):
        xs = (np.arange(nx) + 0.5) * dx
        if wall == "right":
            xs = length - xs
        X, Y = np.meshgrid(xs, y0 + (np.arange(ny) + 0.5) * dx)
        groups.append(FilmGroup(name, sum(len(p) for p in parts), X.size, wall, thickness))
        parts.append(np.stack([X.ravel(), Y.ravel()], axis=1))

    add("film 1 dx, left", "left", 1, 1, 10, 0.60)
    add("film 3 dx, right", "right", 3, 3, 10, 0.60)
    add("film 2 dx, left", "left", 2, 2, 10, 0.35)
    add("droplet 1 particle, right", "right", 0, 1, 1, 0.45 - 0.5 * dx)
    add("droplet 2 x 2, right", "right", 0, 2, 2, 0.35)
    return np.concatenate(parts), groups


def film_scene(dx: float = FILM_DX, t_end: float = FILM_T, overrides=()):
    """The film scene (its tank and numerics) and its particles: the films at rest, at rho0 (no
    pressure: a free film has none), the walls of the tank."""
    from ...scene.build import Particles, build_particles
    from ...scene.config import loads_scene

    scene = loads_scene(FILM_TOML.format(dx=dx, t_end=t_end), list(overrides))
    x, groups = film_layout(dx, scene.tank.length)
    rho0 = scene.fluid.rho0
    walls = build_particles(scene)
    n = len(x)
    parts = Particles(fluid_x=x, fluid_rho=np.full(n, rho0), fluid_mass=np.full(n, rho0 * dx * dx),
                      wall_x=walls.wall_x, wall_side=walls.wall_side)
    return scene, parts, groups


@dataclass
class FilmRun:
    """The film scene's fall: at each sampled time, each particle's fall over the free fall."""
    t: np.ndarray              # (k,) s
    fall: np.ndarray           # (k, n) m, y(0) - y(t)
    free_fall: np.ndarray      # (k,) m, g t^2 / 2
    x: np.ndarray              # (k, n) m
    groups: list
    dx: float
    label: str = ""

    @property
    def ratio(self) -> np.ndarray:
        """(k, n) fall / free fall (NaN at t = 0)."""
        with np.errstate(invalid="ignore", divide="ignore"):
            return self.fall / self.free_fall[:, None]


def run_film(dx: float = FILM_DX, t_end: float = FILM_T, overrides=(), samples: int = 30, label: str = "",
             threads: int | None = None) -> FilmRun:
    """The film scene run in this process, on the CPU (``backend.init``: a no-op where Taichi runs
    so already)."""
    from ...core import backend
    scene, parts, groups = film_scene(dx, t_end, overrides)
    backend.init("cpu", scene.numerics.precision, threads=threads)
    from ...core.solver import Solver

    solver = Solver(scene, particles=parts)
    try:
        solver.start()
        y0 = parts.fluid_x[:, 1].copy()
        n_steps = scene.derived().n_steps
        marks = set(np.linspace(0, n_steps, samples + 1).round().astype(int).tolist())
        t, fall, x = [], [], []
        while True:
            if solver.step_count in marks:
                a = solver.fluid_arrays()
                t.append(solver.time)
                fall.append(y0 - a["position"][:, 1].astype(float))
                x.append(a["position"][:, 0].astype(float))
            if solver.step_count >= n_steps:
                break
            solver.step()
    finally:
        solver.close()
    t = np.asarray(t)
    return FilmRun(t=t, fall=np.asarray(fall), free_fall=0.5 * scene.fluid.gravity * t * t, x=np.asarray(x),
                   groups=groups, dx=dx, label=label)


# ------------------------------------------------------------------------------ where the drift is
@dataclass
class WorkSplit:
    """The pressure terms' energy residual, integrated over a run: per pair kind, the power of the
    pressure part of eq. (3) on the fluid plus the compressive energy rate of eq. (2)."""
    t: np.ndarray              # (k,) s
    fluid_fluid: np.ndarray    # (k,) J, integrated from t = 0
    fluid_wall: np.ndarray
    potential0: float
    dx: float


def pressure_work_split(dx: float = 0.02, t_end: float = 0.4, every: int = 10, threads: int | None = None) -> WorkSplit:
    """lobovsky_03 at ``dx`` to ``t_end`` in float64 in this process; every ``every`` steps the
    residual rates m_i v_i . a_i^p + m_i (p_i / rho_i^2) (Drho_i/Dt) of the pressure pairs, summed
    over all pairs in float64 (brute force: keep dx coarse), split by the neighbour's kind, and
    integrated in time with the rectangle rule."""
    from ...core import backend
    from ...scene.config import load_scene
    from ...scene.physics import FLUID, WALL, kernel_w_np

    scene = load_scene(L03, [f"numerics.dx={dx}", f"time.t_end={t_end}", "numerics.precision=f64"])
    backend.init("cpu", "f64", threads=threads)
    from ...core import schedule
    from ...core.solver import Solver

    solver = Solver(scene)
    h, rr = solver.prm.h, solver.prm.support2
    ts, ff, fw = [0.0], [0.0], [0.0]
    pe0 = None
    try:
        solver.start()
        n_steps = scene.derived().n_steps
        for n in range(n_steps + 1):
            if n % every == 0:
                solver.run_phase(schedule.WALLS)          # the walls the rates of step n see
                st = solver.state_numpy()
                kind = st["kind"]
                f = kind == FLUID
                x, v, rho, p, m = (st[k].astype(float) for k in ("x", "v", "rho", "p", "mass"))
                if pe0 is None:
                    pe0 = float(np.sum(m[f] * scene.fluid.gravity * x[f, 1]))
                rates = []
                for other in (FLUID, WALL):
                    j = kind == other
                    xij = x[f][:, None, :] - x[j][None, :, :]
                    r2 = np.sum(xij * xij, axis=-1)
                    w = np.where(r2 < rr, kernel_w_np(np.sqrt(r2), h, 2), 0.0)
                    dw = (-2.0 * w / (h * h))[..., None] * xij
                    vi_dw = np.sum(v[f][:, None, :] * dw, axis=-1)
                    vij_dw = np.sum((v[f][:, None, :] - v[j][None, :, :]) * dw, axis=-1)
                    pi, pj = p[f] / rho[f] ** 2, p[j] / rho[j] ** 2
                    kinetic = -np.sum(m[f][:, None] * m[j][None, :] * (pi[:, None] + pj[None, :]) * vi_dw)
                    compressive = np.sum(m[f] * p[f] / rho[f] * np.sum((m[j] / rho[j])[None, :] * vij_dw, axis=1))
                    rates.append(kinetic + compressive)
                if n > 0:
                    ts.append(n * solver.prm.dt)
                    ff.append(ff[-1] + every * solver.prm.dt * last[0])
                    fw.append(fw[-1] + every * solver.prm.dt * last[1])
                last = rates
            if n < n_steps:
                solver.step()
    finally:
        solver.close()
    return WorkSplit(t=np.asarray(ts), fluid_fluid=np.asarray(ff), fluid_wall=np.asarray(fw),
                     potential0=float(pe0), dx=dx)
