"""numerics.h_over_dx on the device: a tank at rest with h = 1.3 dx (and the 4 wall layers that
cover its support R h = 3.9 dx) holds rho g (H - y) at its wall sensors."""
import numpy as np
import pytest

from taichi_sph.io.runfile import RunFile
from taichi_sph.scene.config import loads_scene

H_OVER_DX = 1.3
TANK = f'''
name = "hydrostatic_h13"
[tank]
length = 0.4
height = 0.3
[column]
width = 0.4          # the water fills the tank's length
height = 0.2
[numerics]
dx = 0.0125          # 16 particles across the depth
h_over_dx = {H_OVER_DX}
wall_layers = 4
[time]
t_end = 0.2
[output]
frame_interval = 0.0
[[sensors.arrays]]
name = "side"
wall = "right"
start = 0.0
end = 0.2
'''


def test_a_tank_at_rest_with_h_13_dx_holds_the_hydrostatic_pressure(ti_cpu, tmp_path):
    """The run's h and dt are 1.3 times those at h = dx (eq. (13)); the device's kernel reaches
    R h = 3.9 dx (a fluid particle has more neighbours than the 28 that R = 3 dx holds on the
    lattice); and over the run the wall sensors below the top tenth read rho g (H - y) within
    2 % (0.6 % measured)."""
    from taichi_sph.run import loop, run
    scene = loads_scene(TANK)
    made = []

    class Kept(loop.Solver):                                  # the run's solver, kept to count neighbours
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            made.append(self)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(loop, "Solver", Kept)
        run(scene, tmp_path / "run", progress=False)
    d = scene.derived()
    dx = scene.numerics.dx
    with RunFile(tmp_path / "run" / "run.h5") as rf:
        s, a = rf.sensors(), rf.attrs
    assert float(a["h"]) == pytest.approx(H_OVER_DX * dx, rel=1e-12)
    assert float(a["dt"]) == pytest.approx(scene.numerics.cfl * H_OVER_DX * dx / d.c0, rel=1e-12)
    solver = made[-1]
    assert solver.prm.support2 == pytest.approx((3.0 * H_OVER_DX * dx) ** 2)
    assert solver.mean_neighbours() > 32
    H = scene.column.height
    y = s.position[:, 1]
    exact = scene.fluid.rho0 * scene.fluid.gravity * (H - y)
    below = y < 0.9 * H
    err = np.abs(s.pressure.mean(axis=0)[below] - exact[below]) / exact[below]
    assert below.sum() >= 14 and s.time[-1] > 0.19 and err.max() < 0.02, err


def test_the_wall_reach_and_the_clinging_radius_follow_h():
    """A fluid particle is seen by eq. (7) within R h - dx / 2 of a wall face (the first dummy
    layer lies dx / 2 behind it): 2.5 dx at h = dx, 3.4 dx at h = 1.3 dx; a clinging particle's
    neighbours are counted within R h."""
    from taichi_sph.analysis.clinging import clinging
    from taichi_sph.run import diagnosis
    one = loads_scene(TANK, ["numerics.h_over_dx=1.0", "numerics.wall_layers=3"])
    wide = loads_scene(TANK)
    dx, L = one.numerics.dx, one.tank.length
    now = {"position": np.array([[L - 3 * dx, 0.1]])}        # 3 dx off the right wall, alone
    assert not diagnosis.lone_at_wall(0, now, one) and diagnosis.lone_at_wall(0, now, wide)
    # a particle at the wall with 4 others at 3.5 dx: outside R h at h = dx, inside at h = 1.3 dx
    x = np.array([[L - 0.5 * dx, 0.1]] + [[L - 0.5 * dx - 3.5 * dx * np.cos(a), 0.1 + 3.5 * dx * np.sin(a)]
                                           for a in (0.1, 0.6, 1.1, 1.5)])
    attrs = {"dx": dx, "walls": "left,bottom,right", "wall_x": L}
    assert 0 in clinging(x, {**attrs, "h": dx}) and 0 not in clinging(x, {**attrs, "h": wide.derived().h})
    assert 0 in clinging(x, attrs)                            # a run file without h: h = dx
