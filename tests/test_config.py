"""Scene files: every shipped config loads; every validation rule names the bad key."""
import math

import pytest

from taichi_sph.scene.config import CFL_MAX, ConfigError, load_scene, loads_scene
from taichi_sph.scene.build import build_particles, build_sensors

BASE = '''
name = "t"
[tank]
length = 1.61
height = 1.0
[column]
width = 0.6
height = 0.3
[numerics]
dx = 0.012
[time]
t_end = 0.5
[[sensors.points]]
name = "P1"
wall = "right"
height = 0.003
[[sensors.arrays]]
name = "wall"
wall = "right"
'''


def test_every_shipped_config_loads(configs_dir):
    paths = sorted(configs_dir.glob("*.toml"))
    assert {p.stem for p in paths} >= {"lobovsky_03", "lobovsky_06", "hydrostatic"}
    for p in paths:
        scene = load_scene(p)
        assert loads_scene(scene.to_toml()).to_dict() == scene.to_dict()   # the resolved file round-trips


def test_lobovsky_03_is_the_papers_finest_case(configs_dir):
    s = load_scene(configs_dir / "lobovsky_03.toml")
    parts = build_particles(s)
    assert parts.n_fluid == 200 * 100
    assert s.tank.length == 1.61 and s.column.width == 0.6 and s.column.height == 0.3
    T_end = s.time.t_end / s.derived().time_scale
    assert T_end == pytest.approx(8.0, abs=2e-3)           # t_end given to 5 digits
    sens = build_sensors(s)
    heights = {n: y for n, (x, y) in zip(sens.names, sens.position) if n.startswith("P")}
    assert heights == pytest.approx({"P1": 0.003, "P2": 0.015, "P3": 0.030, "P4": 0.080})
    wall = [i for i, g in enumerate(sens.group) if g == "wall"]
    assert sum(sens.area[wall]) == pytest.approx(s.tank.height)          # the array tiles the wall
    assert all(sens.position[i][0] == pytest.approx(1.61) for i in wall)
    d = s.derived()
    assert d.c0 == pytest.approx(10 * math.sqrt(2 * 9.81 * 0.3))
    assert d.dt == pytest.approx(0.25 * 0.003 / d.c0)


def test_defaults_fill_in_and_overrides_apply():
    s = loads_scene(BASE, ["numerics.dx=0.02", "time.t_end=0.25", "numerics.precision=f64",
                           'tank.walls=["left", "bottom"]'])
    assert s.numerics.dx == 0.02 and s.time.t_end == 0.25 and s.numerics.precision == "f64"
    assert s.fluid.rho0 == 1000.0 and s.numerics.cfl == 0.25       # from defaults.toml
    assert s.tank.walls == ("left", "bottom")


def test_sensors_on_a_missing_wall_are_left_out_with_a_warning():
    with pytest.warns(UserWarning, match="P1"):
        s = loads_scene(BASE, ['tank.walls=["left", "bottom"]'])
    assert s.sensors.points == () and s.sensors.arrays == ()


@pytest.mark.parametrize("text, overrides, key", [
    (BASE + "\n[fluids]\nrho0 = 1.0\n", [], "fluids"),
    (BASE, ["numerics.dxx=0.1"], "numerics.dxx"),
    (BASE, ["numerics.dx=\"big\""], "numerics.dx"),
    (BASE, ["numerics.dx=-0.01"], "numerics.dx"),
    (BASE, ["time.t_end=0"], "time.t_end"),
    (BASE, ["time.t_end=-1"], "time.t_end"),
    (BASE, ["time.t_end=nan"], "time.t_end"),
    (BASE, ["column.width=2.0"], "column.width"),
    (BASE, ["column.height=1.5"], "column.height"),
    (BASE, ["numerics.dx=0.1"], "numerics.dx"),                 # 3 particles across the column
    (BASE, [f"numerics.cfl={CFL_MAX * 1.5}"], "numerics.cfl"),
    (BASE, ["time.dt=0.01"], "time.dt"),                        # breaks eq. (13)
    (BASE, ['tank.walls=["left", "top"]'], "tank.walls"),
    (BASE, ['tank.walls=["left", "right"]'], "tank.walls"),
    (BASE, ["numerics.precision=f16"], "numerics.precision"),
    (BASE, ["numerics.shepard_interval=2.5"], "numerics.shepard_interval"),
    (BASE, ["sensors.interval=0"], "sensors.interval"),
    (BASE, ["output.progress=3"], "output.progress"),
    (BASE.replace("height = 0.003", "height = 1.5"), [], "sensors.points[0].height"),
    (BASE.replace('wall = "right"\nheight = 0.003', 'position = [2.0, 0.1]'), [], "sensors.points[0].position"),
    (BASE.replace('height = 0.003', 'height = 0.003\ncolour = "red"'), [], "sensors.points[0].colour"),
    (BASE.replace('name = "wall"', 'name = "P1"'), [], "P1"),
    (BASE, ["numerics"], "numerics"),
    (BASE, ['column.velocity_x="fast"'], "column.velocity_x"),
    (BASE, ["column.velocity_x=inf"], "column.velocity_x"),
    ("name = \"t\"\n[tank\n", [], "TOML"),
])
def test_bad_input_is_rejected_with_the_key_named(text, overrides, key):
    with pytest.raises(ConfigError) as exc:
        loads_scene(text, overrides)
    assert key in str(exc.value)


def test_missing_file_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="no such scene file"):
        load_scene(tmp_path / "nope.toml")


def test_jitter_and_seed_give_reproducible_realisations():
    """numerics.jitter displaces the initial fluid lattice by up to that fraction of dx, drawn
    from numerics.seed: the same seed gives the same particles, another seed others."""
    import numpy as np
    base = 'name = "j"\n[numerics]\ndx = 0.02\n'
    still = build_particles(loads_scene(base))
    a, b, c = (build_particles(loads_scene(base, ["numerics.jitter=0.1", f"numerics.seed={s}"])) for s in (3, 3, 4))
    np.testing.assert_array_equal(a.fluid_x, b.fluid_x)
    moved = np.abs(a.fluid_x - still.fluid_x)
    assert 0.05 * 0.02 < moved.max() <= 0.1 * 0.02 + 1e-12
    assert not np.array_equal(a.fluid_x, c.fluid_x)
    np.testing.assert_array_equal(build_particles(loads_scene(base, ["numerics.seed=9"])).fluid_x, still.fluid_x)
    with pytest.raises(ConfigError, match="numerics.jitter"):
        loads_scene(base, ["numerics.jitter=0.3"])
    with pytest.raises(ConfigError, match="numerics.seed"):
        loads_scene(base, ["numerics.seed=1.5"])


def test_a_moving_column_starts_at_its_speed_and_sets_the_sound_speed():
    """column.velocity_x: every fluid particle starts at that speed along x; c0 is
    sound_speed_factor times the larger of the front speed sqrt(2 g y0) and that speed; a column
    at rest resolves without the key (earlier run files keep their scene)."""
    import numpy as np
    base = 'name = "j"\n[numerics]\ndx = 0.02\n'
    rest = loads_scene(base)
    assert build_particles(rest).fluid_v is None and "velocity_x" not in rest.to_toml()
    slow, fast = (loads_scene(base, [f"column.velocity_x={u}"]) for u in (0.5, 30.0))
    front = math.sqrt(2 * 9.81 * rest.column.height)
    assert slow.derived().c0 == pytest.approx(rest.derived().c0) == pytest.approx(10 * front)
    assert fast.derived().c0 == pytest.approx(10 * 30.0)
    v = build_particles(fast).fluid_v
    np.testing.assert_array_equal(v, np.tile([30.0, 0.0], (len(v), 1)))
    assert loads_scene(fast.to_toml()).column.velocity_x == 30.0
    # a moving layer may be one particle deep; a column at rest needs 4 across
    assert loads_scene(base, ["column.velocity_x=2", "column.height=0.02"]).column.height == 0.02
    with pytest.raises(ConfigError, match="column.height"):
        loads_scene(base, ["column.height=0.02"])


# ----------------------------------------------------------------------------- hostile input
def test_an_empty_scene_file_is_refused_and_a_byte_order_mark_is_read(tmp_path):
    empty = tmp_path / "empty.toml"
    for text in ("", "\n\n", "# only a comment\n"):
        empty.write_text(text)
        with pytest.raises(ConfigError, match="empty.toml: the scene file is empty"):
            load_scene(empty)
    bom = tmp_path / "bom.toml"
    bom.write_bytes(b"\xef\xbb\xbf" + BASE.encode())
    assert load_scene(bom).to_dict() == loads_scene(BASE).to_dict()
    assert loads_scene("\ufeff" + BASE).name == "t"


@pytest.mark.parametrize("text, overrides, key", [
    (BASE.replace('height = 1.0', 'height = 1.0\nwalls = [' + '"left", ' * 100_000 + '"bottom"]'), [],
     "'tank.walls' names the wall 'left' more than once"),
    ('name = "' + "n" * 900_000 + '"\n', [], "'name' must be a plain file name"),
    (BASE.replace("[tank]", "[tank]\n" + "k" * 100_000 + " = 1"), [], "unknown key 'tank.kkkk"),
    (BASE, ["numerics." + "k" * 100_000 + "=1"], "--set: unknown key 'numerics.kkk"),
    (BASE, ["numerics.dx=" + "1" * 5000], "--set 'numerics.dx': cannot read the value"),
    (BASE.replace("dx = 0.012", "dx = " + "9" * 5000), [], "not valid TOML"),
], ids=["list", "name", "key", "set-key", "set-digits", "digits"])
def test_a_huge_value_or_key_is_named_not_echoed(text, overrides, key):
    with pytest.raises(ConfigError) as e:
        loads_scene(text, overrides)
    assert key in str(e.value) and len(str(e.value)) < 600, str(e.value)[:300]


def test_a_key_given_twice_with_set_is_refused(tmp_path, capsys):
    from taichi_sph import simulate
    (tmp_path / "s.toml").write_text(BASE)
    argv = [str(tmp_path / "s.toml"), "--check", "--set", "numerics.dx=0.02", "--set", "numerics.dx = 0.03"]
    assert simulate.main(argv) == 2
    err = capsys.readouterr().err
    assert "'numerics.dx' is given twice (numerics.dx=0.02 and numerics.dx = 0.03)" in err
    assert simulate.main(argv[:4]) == 0


# ----------------------------------------------------------------------------- numerics.h_over_dx
def test_h_over_dx_defaults_to_the_papers_h_equals_dx():
    s = loads_scene(BASE)
    d = s.derived()
    assert s.numerics.h_over_dx == 1.0
    assert d.h == s.numerics.dx == 0.012 and d.support == 3.0 * 0.012
    assert d.dt == 0.25 * 0.012 / d.c0                    # eq. (13) at h = dx, bit for bit
    assert "h_over_dx = 1.0" in s.to_toml()


def test_h_and_the_time_step_follow_h_over_dx():
    """h = h_over_dx dx; the kernel's support R h and eq. (13)'s dt = cfl h / c0 follow it; the
    lattice, the particle volume and the masses stay at dx."""
    one = loads_scene(BASE)
    s = loads_scene(BASE, ["numerics.h_over_dx=1.3", "numerics.wall_layers=4"])
    d, d1 = s.derived(), one.derived()
    assert d.h == pytest.approx(1.3 * 0.012, rel=1e-15) and d.support == pytest.approx(3.0 * 1.3 * 0.012)
    assert d.dt == pytest.approx(0.25 * 1.3 * 0.012 / d.c0, rel=1e-15) and d.dt == pytest.approx(1.3 * d1.dt)
    assert d.c0 == d1.c0 and d.particle_volume == d1.particle_volume
    assert d.n_steps < d1.n_steps
    a, b = build_particles(one), build_particles(s)
    assert a.n_fluid == b.n_fluid
    assert (a.fluid_x == b.fluid_x).all() and (a.fluid_mass == b.fluid_mass).all()
    assert loads_scene(s.to_toml()).to_dict() == s.to_dict()           # the resolved scene keeps it
    given = f"time.dt={1.08 * d1.dt}"        # within eq. (13)'s 0.3 h / c0 = 1.2 dt at h = dx, not at h = dx / 2
    assert loads_scene(BASE, [given]).derived().dt == 1.08 * d1.dt
    with pytest.raises(ConfigError, match="breaks eq. \\(13\\)"):
        loads_scene(BASE, ["numerics.h_over_dx=0.5", given])


@pytest.mark.parametrize("value", ["0", "-1.3", "0.4", "2.5", "nan", "inf", '"big"', "true"])
def test_a_bad_h_over_dx_is_rejected_with_the_key_named(value):
    with pytest.raises(ConfigError) as exc:
        loads_scene(BASE, [f"numerics.h_over_dx={value}", "numerics.wall_layers=8"])
    assert "'numerics.h_over_dx'" in str(exc.value)


def test_h_over_dx_at_the_ends_of_its_range():
    for value, layers in ((0.5, 3), (2.0, 6)):
        assert loads_scene(BASE, [f"numerics.h_over_dx={value}", f"numerics.wall_layers={layers}"]).derived().h \
            == pytest.approx(value * 0.012)


@pytest.mark.parametrize("h_over_dx, need", [(1.3, 4), (1.6, 5), (2.0, 6)])
def test_the_walls_must_cover_the_kernels_support(h_over_dx, need):
    """wall_layers dx >= R h where h > dx: too few layers is an error that names both keys and the
    layers needed; at h = dx the layers stay the scene's choice."""
    assert loads_scene(BASE, ["numerics.wall_layers=2"]).numerics.wall_layers == 2
    ok = loads_scene(BASE, [f"numerics.h_over_dx={h_over_dx}", f"numerics.wall_layers={need}"])
    assert ok.numerics.wall_layers * ok.numerics.dx >= 3.0 * ok.derived().h * (1 - 1e-12)
    with pytest.raises(ConfigError) as exc:
        loads_scene(BASE, [f"numerics.h_over_dx={h_over_dx}", f"numerics.wall_layers={need - 1}"])
    msg = str(exc.value)
    assert "'numerics.wall_layers'" in msg and "'numerics.h_over_dx'" in msg and f"= {need} (or more)" in msg


def test_a_periodic_slab_is_measured_in_h():
    """The neighbour stencil across a periodic z is 7 cells of 1.1 h: the slab's least width,
    8 h, grows with h_over_dx."""
    slab = ["numerics.dimensions=3", "tank.periodic_z=true", "tank.breadth=0.096", "time.t_end=0.01"]  # 8 dx
    loads_scene(BASE, slab)
    with pytest.raises(ConfigError, match="'tank.breadth'.*8 h"):
        loads_scene(BASE, slab + ["numerics.h_over_dx=1.3", "numerics.wall_layers=4"])
