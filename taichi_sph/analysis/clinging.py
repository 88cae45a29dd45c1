"""Fluid particles clinging to a wall: the visible symptom of eq. (7)'s lone-particle suction.

A fluid particle **clings** when its centre is within ``near`` (default 1.5 dx) of a wall's inner
face and it has fewer than ``min_neighbours`` (default 4) other fluid particles within ``radius``
(default 3 h, the kernel support R h; h from the run's attribute ``h``, dx where it has none): a
particle held at the wall by the dummy particles rather than by the flow around it (in lobovsky_03
after T = 6.3 they sit well above the water, on the downstream wall). numpy only.
"""
from __future__ import annotations

import numpy as np

NEAR_DX = 1.5            # within this many dx of a wall face
RADIUS_H = 3.0           # neighbours counted within the kernel support, R h
MIN_NEIGHBOURS = 4       # fewer fluid neighbours than this: not held by the flow


def wall_distance(position, attrs: dict) -> np.ndarray:
    """Distance (m) of each particle centre to the nearest inner face of the walls the run has
    (the bed y = 0, the left wall x = 0, the right wall x = wall_x)."""
    pos = np.asarray(position, dtype=float)
    walls = str(attrs.get("walls", "left,bottom,right")).split(",")
    d = [pos[:, 1]] if "bottom" in walls else []
    if "left" in walls:
        d.append(pos[:, 0])
    if "right" in walls:
        d.append(float(attrs["wall_x"]) - pos[:, 0])
    return np.min(np.abs(np.stack(d)), axis=0)


def clinging(position, attrs: dict, *, near_dx: float = NEAR_DX, radius_h: float = RADIUS_H,
             min_neighbours: int = MIN_NEIGHBOURS) -> np.ndarray:
    """Indices of the fluid particles of one frame that cling to a wall (module docstring)."""
    pos = np.asarray(position, dtype=float)
    dx = float(attrs["dx"])
    h = float(attrs.get("h", dx))
    ok = np.all(np.isfinite(pos), axis=1)
    cand = np.flatnonzero(ok & (wall_distance(np.where(ok[:, None], pos, 0.0), attrs) < near_dx * dx))
    if cand.size == 0:
        return cand
    r2 = (radius_h * h) ** 2
    out = []
    for lo in range(0, cand.size, 256):
        c = cand[lo:lo + 256]
        d2 = np.sum((pos[c, None, :] - pos[None, ok, :]) ** 2, axis=-1)
        n = np.sum(d2 < r2, axis=1) - 1                     # the particle itself is not a neighbour
        out.append(c[n < min_neighbours])
    return np.concatenate(out)


def clinging_counts(run, T_windows) -> dict:
    """Per window (T0, T1) of non-dimensional time: the frames' clinging counts (mean, max and
    the number of frames). ``run``: a :class:`taichi_sph.io.runfile.RunFile`."""
    from .scaling import Scaling
    attrs = run.attrs
    T = Scaling.from_attrs(attrs).T(run.frame_times)
    out = {}
    for lo, hi in T_windows:
        ks = np.flatnonzero((T >= lo) & (T <= hi))
        counts = [len(clinging(run.frame(int(k))["position"], attrs)) for k in ks]
        out[(lo, hi)] = {"frames": len(counts), "mean": float(np.mean(counts)) if counts else float("nan"),
                         "max": int(max(counts)) if counts else 0}
    return out
