"""Words for a run that went unstable: what failed, where, and what to change.

:func:`explain` turns the blow-up check's finding (``guard.py``) and host copies of the fluid
into the message of :class:`~taichi_sph.run.errors.UnstableRun`; nothing here decides whether a
run goes on.
"""
from __future__ import annotations

import math

import numpy as np

from ..analysis.clinging import clinging
from ..scene.config import CFL_MAX, CFL_MAX_WALL_OPTION, WALL_FLOOR_FOR_CFL, Scene
from ..scene.physics import GONE, KERNEL_RADIUS
from .guard import failed_check


def diagnose(d, scene: Scene, c0: float) -> tuple[str, str] | None:
    """(kind, what went wrong) for the diagnostics ``d`` (``solver.Diagnostics``), or None."""
    kind = failed_check(d, scene, c0)
    return None if kind is None else (kind, what_failed(kind, d, scene, c0))


def what_failed(kind: str, d, scene: Scene, c0: float) -> str:
    """The failure ``kind`` of the diagnostics ``d`` in words."""
    r = scene.numerics.max_density_ratio
    if kind == "non-finite":
        return f"{d.non_finite} fluid particles have non-finite positions, velocities or densities"
    if kind == "density":
        return (f"the density ratio rho/rho0 reached [{d.rho_min:.3f}, {d.rho_max:.3f}], outside "
                f"[1/{r:g}, {r:g}] ('numerics.max_density_ratio')")
    if kind == "speed":
        return (f"a fluid particle moves at {d.v_max:.3g} m/s, faster than the sound speed "
                f"c0 = {c0:.3g} m/s")
    return f"{d.gone} fluid particles left the closed tank"


def explain(kind: str, what: str, step: int, time_s: float, now: dict | None, before: dict | None,
            scene: Scene) -> tuple[int, np.ndarray, str]:
    """(the worst particle's id, its position, the whole message) of a failure at ``step``;
    ``now``, ``before``: the fluid arrays now (None if they could not be read) and at the last
    good check (None if there is none)."""
    at_wall = False
    try:
        if now is None:
            raise ValueError("the state could not be read")
        pid, pos, where = locate(kind, now, before, scene)
        at_wall = lone_at_wall(pid, now, scene)
    except Exception as e:  # noqa: BLE001 - a broken state must not hide the diagnosis
        pid, pos, where = -1, np.full(scene.dim, np.nan), f"(could not be located: {e})"
    over_top = bool(pos[1] > scene.tank.height) if kind == "gone" and np.isfinite(pos[1]) else None
    T = time_s / scene.derived().time_scale
    message = (f"{what} at t = {time_s:.4g} s (T = {T:.3f}), step {step}; worst: {where}. "
               + (" It is a lone particle at a wall." if at_wall else "")
               + f" Likely causes: {likely_causes(kind, scene, at_wall, over_top)}.")
    return pid, pos, message


#: The wall support of eq. (7) that keeps a lone particle at a wall bounded
#: (renders/stability/REPORT.md).
RECOMMENDED_WALL_SUPPORT = 0.5
#: A fluid particle this close (in dx) to a wall face is seen by eq. (7) at h = dx: the first dummy
#: layer lies 0.5 dx behind the face and sums the fluid within R h = 3 dx (:func:`wall_reach_dx`).
WALL_REACH_DX = KERNEL_RADIUS - 0.5


def wall_reach_dx(scene: Scene) -> float:
    """How close (in dx) to a wall face a fluid particle is seen by eq. (7): within R h of the
    first dummy layer, 0.5 dx behind the face; ``WALL_REACH_DX`` at h = dx."""
    return KERNEL_RADIUS * scene.numerics.h_over_dx - 0.5


def lone_at_wall(i: int, now: dict, scene: Scene) -> bool:
    """Whether fluid particle ``i`` of the host arrays ``now`` is a lone particle at a wall, the
    case in which eq. (7) as written hands the wall the particle's own pressure."""
    attrs = {"dx": scene.numerics.dx, "h": scene.numerics.h, "walls": ",".join(scene.tank.walls),
             "wall_x": scene.tank.length}
    try:
        return i in set(clinging(now["position"], attrs, near_dx=wall_reach_dx(scene)).tolist())
    except Exception:  # noqa: BLE001 - a broken state: no such diagnosis
        return False


def likely_causes(kind: str, scene: Scene, at_wall: bool = False, over_top: bool | None = None) -> str:
    """What to change after a blow-up of this kind, the likeliest first. ``at_wall``: the worst
    particle is a lone particle at a wall (:func:`lone_at_wall`). ``over_top`` (kind "gone"):
    the particle that left is above the walls (True) or left through a wall (False)."""
    n, d, c = scene.numerics, scene.derived(), scene.column
    if scene.time.dt > 0:
        step = f"the time step: 'time.dt' = {scene.time.dt:g} s is given; set it to 0 (eq. (13)) or lower it"
    else:
        step = f"the time step: lower 'numerics.cfl' (now {n.cfl:g}, dt = {d.dt:.3g} s)"
    how_c0 = f"'numerics.c0' = {n.c0:g} m/s" if n.c0 > 0 else \
        f"'numerics.sound_speed_factor' = {n.sound_speed_factor:g}, c0 = {d.c0:.3g} m/s"
    sound = f"the sound speed: raise it ({how_c0})"
    across = min(c.width, c.height) / n.dx
    res = f"the resolution: lower 'numerics.dx' (now {n.dx:g} m, {across:.0f} particles across the column)"
    damping = f"too little damping: raise 'numerics.alpha' (now {n.alpha:g})"
    causes = {
        "non-finite": [step, sound, res, damping],
        "density": [sound + "; the density varies like the Mach number squared", step, res],
        "speed": [sound, step, damping],
        "gone": [f"the jet overtops the walls: raise 'tank.height' (now {scene.tank.height:g} m)",
                 f"particles broke through a wall: raise 'numerics.wall_layers' (now {n.wall_layers}) "
                 f"or lower 'numerics.cfl' (now {n.cfl:g})", res],
    }
    found = causes.get(kind, [step, sound, res])
    if kind == "gone" and over_top is not None:      # where it left says which cause it is
        found = found[:1] if over_top else found[1:]
    if at_wall and kind in ("density", "non-finite", "speed"):
        if n.wall_support_min < RECOMMENDED_WALL_SUPPORT:
            wall = (f"a lone fluid particle at a wall, which eq. (7) hands its own pressure: raise "
                    f"'numerics.wall_support_min' (now {n.wall_support_min:g}; {RECOMMENDED_WALL_SUPPORT:g} kept "
                    "every case of the paper stable, renders/stability/REPORT.md)")
        else:
            wall = (f"a lone fluid particle at a wall: lower 'numerics.cfl' (now {n.cfl:g}; every violent case "
                    f"finished at {CFL_MAX:g}) or set 'numerics.wall_density_floor' (now "
                    f"{n.wall_density_floor:g}) to {WALL_FLOOR_FOR_CFL:g} or 'numerics.clamp_wall_pressure' = "
                    f"true (with either, every violent case finished at {CFL_MAX_WALL_OPTION:g}; "
                    "renders/stability/REPORT.md)")
        found = [wall] + [x for x in found if x != sound + "; the density varies like the Mach number squared"]
    return "; ".join(found)


def describe_place(x: float, y: float, scene: Scene, z: float | None = None) -> str:
    """Where a point is in the tank, in words; ``z`` across the breadth in 3D."""
    t = scene.tank
    if not (math.isfinite(x) and math.isfinite(y) and (z is None or math.isfinite(z))):
        return "at a non-finite position"
    xy = f"x = {x:.4g} m, y = {y:.4g} m" + (f", z = {z:.4g} m" if z is not None else "")
    if z is not None and not t.periodic_z and not 0.0 <= z <= t.breadth:    # beside the tank comes first:
        side, wall = ("front", "front") if z < 0 else ("back", "back")      # its y may say "below the bed"
        return (f"({xy}: behind the {wall} wall)" if wall in t.walls
                else f"({xy}: off the {side} side of the tank, which has no {wall} wall)")
    if y > t.height:
        return f"({xy}: above the top of the walls, tank.height = {t.height:g} m)"
    if y < 0:
        return f"({xy}: below the bed)"
    if x < 0:
        return f"({xy}: behind the left wall)" if "left" in t.walls else f"({xy}: left of the tank)"
    if x > t.length:
        return f"({xy}: behind the right wall)" if "right" in t.walls else f"({xy}: past the end of the floor)"
    near = {"the bed": y}
    if "left" in t.walls:
        near["the left wall"] = x
    if "right" in t.walls:
        near["the right wall"] = t.length - x
    name, dist = min(near.items(), key=lambda kv: kv[1])
    return f"({xy}: {dist * 1000:.0f} mm from {name})"


def locate(kind: str, now: dict, before: dict | None, scene: Scene) -> tuple[int, np.ndarray, str]:
    """The worst fluid particle of a failure: (id, position, words), from host copies of the
    fluid arrays now and (optionally) at the last good check."""
    x, v, rho = (np.asarray(now[k], dtype=np.float64) for k in ("position", "velocity", "density"))
    rho0 = scene.fluid.rho0
    finite = np.isfinite(x).all(axis=1) & np.isfinite(v).all(axis=1) & np.isfinite(rho)
    with np.errstate(all="ignore"):
        if kind == "non-finite" and (~finite).any():
            i = int(np.nonzero(~finite)[0][0])
            label = f"particle #{i} (one of {int((~finite).sum())} with non-finite values)"
        elif kind == "density" and finite.any():
            ratio = np.where(finite, rho / rho0, 1.0)
            dev = np.where(ratio > 0, np.abs(np.log(np.abs(ratio) + 1e-300)), np.inf)
            i = int(np.argmax(dev))
            label = f"particle #{i} (rho/rho0 = {ratio[i]:.3f})"
        elif kind == "speed" and finite.any():
            speed = np.where(finite, np.linalg.norm(v, axis=1), -1.0)
            i = int(np.argmax(speed))
            label = f"particle #{i} (|v| = {speed[i]:.3g} m/s)"
        elif kind == "gone" and (np.asarray(now["kind"]) == GONE).any():
            gone = np.nonzero(np.asarray(now["kind"]) == GONE)[0]
            i = int(gone[0])
            label = f"particle #{i} (one of {len(gone)} that left)"
        else:
            i, label = 0, "particle #0"
    pos = x[i]

    def place(p):
        return describe_place(p[0], p[1], scene, p[2] if len(p) > 2 else None)

    if not np.isfinite(pos).all() and before is not None:
        pos = np.asarray(before["position"][i], dtype=np.float64)
        return i, pos, f"{label}, last seen {place(pos)} at the last good check"
    return i, pos, f"{label} {place(pos)}"
