"""Target input programs: geometry of circle/helix, determinism of random maneuvers."""

import numpy as np
import pytest

from uav_pursuit_env.sim import state as st
from uav_pursuit_env.sim import dynamics as dyn
from uav_pursuit_env.sim import targets as maneuvers


def fly(program, state, seconds, dt=0.05):
    target = dyn.target_model()
    states = [state]
    for k in range(int(round(seconds / dt))):
        state = target.step(state, program(k * dt, state), dt)
        states.append(state)
    return np.array(states)


def test_circle_has_requested_radius():
    track = fly(maneuvers.circle(speed=10.0, radius=80.0), np.array([0, 0, 50, 10.0, 0, 0]), 60.0)
    centre = np.array([0.0, 80.0])
    radii = np.linalg.norm(track[:, :2] - centre, axis=1)
    np.testing.assert_allclose(radii, 80.0, rtol=1e-6)
    np.testing.assert_allclose(track[:, st.Z], 50.0)


def test_helix_radius_and_climb():
    gamma = np.deg2rad(10.0)
    track = fly(maneuvers.helix(speed=12.0, radius=60.0, climb_angle=gamma), np.array([0, 0, 0, 12.0, gamma, 0]), 40.0)
    centre = np.array([0.0, 60.0])
    np.testing.assert_allclose(np.linalg.norm(track[:, :2] - centre, axis=1), 60.0, rtol=1e-6)
    assert track[-1, st.Z] == pytest.approx(12.0 * np.sin(gamma) * 40.0, rel=1e-9)


def test_random_maneuver_is_seeded_and_bounded():
    a, b, c = (maneuvers.random_maneuver(seed=s) for s in (3, 3, 4))
    state = np.array([0, 0, 100, 10.0, 0, 0])
    ta, tb, tc = (fly(p, state, 60.0) for p in (a, b, c))
    np.testing.assert_array_equal(ta, tb)
    assert not np.array_equal(ta, tc)
    assert np.all(np.abs(ta[:, st.GAMMA]) < np.deg2rad(40.0))


def test_bad_program_parameters_raise():
    with pytest.raises(ValueError, match="radius"):
        maneuvers.circle(10.0, 0.0)
    with pytest.raises(ValueError, match="command"):
        maneuvers.ConstantInput((1.0, np.nan, 0.0))
    with pytest.raises(ValueError, match="speed_range"):
        maneuvers.random_maneuver(seed=0, speed_range=(5.0, 1.0))


def test_batched_schedule_matches_single_schedules():
    rng = np.random.default_rng(5)
    commands = maneuvers.random_schedule(rng, 6, batch=(3,))
    batched = maneuvers.PiecewiseConstant(commands, segment=2.0)
    states = np.tile(np.array([0, 0, 0, 10.0, 0.0, 0.0]), (3, 1))
    times = np.array([0.0, 3.0, 100.0])
    out = batched(times, states)
    for b in range(3):
        single = maneuvers.PiecewiseConstant(commands[b], segment=2.0)
        np.testing.assert_array_equal(out[b], single(times[b], states[b]))
    np.testing.assert_array_equal(out[2], commands[2, -1])


# -- the weave: a maneuver added as one file and a registry entry ------------------------------------
def test_weave_commands_a_sinusoidal_lateral_acceleration():
    prog = maneuvers.WeaveTarget(speed=11.0, amplitude=2.5, period=6.0, random_phase=False, phase=0.3)
    t = np.linspace(0.0, 12.0, 49)
    level = np.zeros((len(t), 6))
    cmd = prog.command(prog.initial_state(np.random.default_rng(0), len(t), 30.0), t, level, None)
    np.testing.assert_allclose(cmd[:, 0], 11.0)
    np.testing.assert_allclose(cmd[:, 1], 2.5 * np.sin(2 * np.pi * t / 6.0 + 0.3))
    np.testing.assert_array_equal(cmd[:, 2], 0.0)


def test_weave_flies_in_the_world_by_name_with_a_seeded_random_phase():
    from uav_pursuit_env.scenarios import make_scenario
    from uav_pursuit_env.world import PursuitWorld

    sc = make_scenario("pursuit", target_program="weave", max_steps=200)
    assert isinstance(sc.target_program, maneuvers.WeaveTarget)
    runs = []
    for _ in range(2):
        world = PursuitWorld(sc, batch_size=4)
        world.seed(3)
        world.reset()
        phases = world.program_state[:, 0].copy()
        course = []
        for _ in range(200):
            world.step(np.zeros((4, 1, world.action_dim)))
            course.append(world.target[:, st.CHI].copy())
        runs.append((phases, np.unwrap(np.array(course), axis=0)))
    np.testing.assert_array_equal(runs[0][0], runs[1][0])  # seeded
    assert len(set(np.round(runs[0][0], 6))) == 4  # a phase per episode
    course = runs[0][1]
    # the course swings back and forth (a weave), it does not keep turning one way (an orbit)
    swing = course.max(axis=0) - course.min(axis=0)
    assert np.all(swing > 0.3) and np.all(np.abs(course[-1] - course[0]) < swing)


def test_weave_parameters_are_checked():
    with pytest.raises(ValueError, match="WeaveTarget.period"):
        maneuvers.WeaveTarget(period=0.0)
    with pytest.raises(TypeError, match="WeaveTarget.amplitude"):
        maneuvers.WeaveTarget(amplitude="2")
    with pytest.raises(ValueError, match="acceleration-model"):
        from uav_pursuit_env.scenarios import make_scenario
        from uav_pursuit_env.sim.dynamics import Model, target_model

        make_scenario("pursuit", target_program="weave", target=target_model(Model.AUTOPILOT))
