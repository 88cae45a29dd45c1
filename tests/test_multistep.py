"""Several steps in one launch on the CPU (core/multistep.py): bit for bit the steps one launch
each, whatever the launches' lengths, the threads that come, or the scene (Shepard, sensors,
sorts within, a gate); and the same run files from ``simulate``, across a resume."""
import numpy as np

from taichi_sph.scene.config import loads_scene

# a sensor in the column, so that every sample is a new reading
SENSOR = '\n[[sensors.points]]\nname = "in"\nwall = "left"\nheight = 0.05\n'
LENGTHS = (32, 7, 1, 13, 5)          # what advance() is asked for, in turn


def _by_steps(solver, n):
    """n steps one launch each, the sensors every interval steps into rows 0, 1, ..."""
    interval, slot = solver.scene.sensors.interval, 0
    for _ in range(n):
        take = solver.step_count % interval == 0
        solver.step(slot if take else -1)
        slot += take
    return slot


def _by_launches(solver, n):
    """n steps through advance(), asked for LENGTHS in turn; the rows and the calls it took, each
    call as (first step, steps asked for, step reached)."""
    interval, slot, calls, end = solver.scene.sensors.interval, 0, [], solver.step_count + n
    while solver.step_count < end:
        first, asked = solver.step_count, min(LENGTHS[len(calls) % len(LENGTHS)], end - solver.step_count)
        solver.advance(asked, slot)
        slot += sum(1 for m in range(first, solver.step_count) if m % interval == 0)
        calls.append((first, asked, solver.step_count))
    return slot, calls


def _assert_same(a, b, rows):
    sa, sb = a.state_numpy(), b.state_numpy()
    for key in sa:
        np.testing.assert_array_equal(sa[key], sb[key], err_msg=key)
    if a.n_sensors:
        np.testing.assert_array_equal(a.read_sensor_buffer(rows), b.read_sensor_buffer(rows))
    if a.n_gauges:
        np.testing.assert_array_equal(a.read_gauge_buffer(rows), b.read_gauge_buffer(rows))
    assert a.n_sorts == b.n_sorts and a.step_count == b.step_count


def test_steps_in_one_launch_are_bit_for_bit_the_steps_one_by_one(ti_cpu):
    """600 steps of a coarse dam break behind a lifted gate: sorts fall due inside launches
    (which end there), Shepard runs every 30 steps, the sensors every 5, and the gate's dummy
    particles move inside the launches, which end at the step the gate stops. With more tasks
    than the pool has threads: those start only when a thread is free and find the phases before
    them done, so the launch neither hangs nor changes a bit. (The pool's own tasks, without a
    gate, resumed from a stop: the test after this one.)"""
    from taichi_sph.core.solver import Solver
    scene = loads_scene('name = "gate"\n[numerics]\ndx = 0.02\n[time]\nt_end = 0.2\n[gate]\nspeed = 3.0\n'
                        + SENSOR)
    a, b = Solver(scene, multistep=False), Solver(scene, multistep=True)
    threads, b.pool_threads = b.pool_threads, 5          # before run_steps compiles for this solver
    assert not a.multistep and b.multistep and threads < 5
    rows = _by_steps(a, 600)
    got, calls = _by_launches(b, 600)
    assert got == rows and len(calls) < 600 / 2         # several steps a launch
    _assert_same(a, b, rows)
    assert a.n_sorts > 10 and a.has_gate and 0 < a.gate_stop_step < 600
    stop = a.gate_stop_step                             # a launch asked to go past the gate's stop ends there
    assert [end for first, asked, end in calls if first < stop < first + asked][-1] == stop, calls
    assert b.waits_given_up == b.launch_state.gave_up[None]    # every thread that gave up, counted
    shown = a.read_sensor_buffer(rows)
    assert (shown[1:] != shown[:-1]).any(axis=1).all()  # each sample went to its own row


def test_simulate_writes_the_same_run_whether_steps_share_a_launch(reference, stopped, tmp_path, monkeypatch):
    """The whole loop (frames, sensor flushes, checks, a resume) with several steps a launch gives
    the run file of one launch a step: test_resilience.py's run stopped at step 333 one launch a
    step, resumed with several steps a launch, is its reference bit for bit."""
    import shutil

    import h5py
    from test_resilience import STOP_AT, assert_prefix, contents, scene

    from taichi_sph.run import run
    from taichi_sph.core import solver as solver_mod
    made = []

    class Kept(solver_mod.Solver):                                          # the run's solvers, kept
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            made.append(self)

    from taichi_sph.run import loop
    monkeypatch.setattr(loop, "Solver", Kept)
    monkeypatch.setattr(solver_mod, "MULTISTEP_MIN_BLOCKS", 0)              # always
    out = tmp_path / "several"
    shutil.copytree(stopped, out)
    run(scene(), out, resume=True)
    got = contents(out / "run.h5")
    assert len(reference["time"]) > 100 and len(reference["frame_step"]) == 21
    assert len(got["time"]) == len(reference["time"]) and len(got["frame_step"]) == len(reference["frame_step"])
    assert_prefix(got, reference)
    with h5py.File(reference["dir"] / "run.h5", "r") as one, h5py.File(out / "run.h5", "r") as two:
        assert one.attrs["multistep"] == 0 and one.attrs["launches"] == one.attrs["steps"]
        assert two.attrs["multistep"] == 1 and two.attrs["steps"] == one.attrs["steps"]
        # the threads that gave up waiting in the resumed session, as the device counted them
        assert two.attrs["waits_given_up"] == made[-1].launch_state.gave_up[None]
        assert two.attrs["launches"] < (two.attrs["steps"] - STOP_AT) / 2  # the resumed session's


def test_small_scenes_and_more_threads_than_cores_keep_one_launch_a_step(ti_cpu, configs_dir, monkeypatch):
    """By default several steps share a launch only where each thread has blocks enough to do and
    a CPU of its own: a waiting thread spins, and would take the CPU of the thread it waits for."""
    from taichi_sph.core import solver as solver_mod
    small = loads_scene((configs_dir / "lobovsky_03.toml").read_text(), ["numerics.dx=0.02"])
    s = solver_mod.Solver(small)
    assert s.n_fluid < solver_mod.MULTISTEP_MIN_BLOCKS * s.blocks.pairs * s.pool_threads and not s.multistep
    assert s.advance(10) == 1                           # one step a call
    monkeypatch.setattr(solver_mod, "MULTISTEP_MIN_BLOCKS", 0)
    assert solver_mod.Solver(small).multistep
    monkeypatch.setattr(solver_mod, "usable_cpus", lambda: s.pool_threads - 1)     # more threads than CPUs
    assert not solver_mod.Solver(small).multistep
