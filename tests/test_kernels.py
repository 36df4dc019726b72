"""Every compiled kernel against its NumPy reference (``uav_pursuit_env.compiled``), and the
references against the library functions and formulas they stand for."""

import copy
import os
import subprocess
import sys

import numpy as np
import pytest

from uav_pursuit_env import compiled
from uav_pursuit_env.estimation import consistency, ekf, fusion, kalman, kinematics, linalg, models, track_kernels
from uav_pursuit_env.estimation.literal import ThesisTargetFilter
from uav_pursuit_env.scenarios import ActionLimits, FaultConfig, LinkFaults, RewardConfig, SensorFaults, make_scenario
from uav_pursuit_env.sim import actions, rewards, sensors, streams
from uav_pursuit_env.sim import observations as obs_schema
from uav_pursuit_env.sim import dynamics as dyn
from uav_pursuit_env.sim import state as st
from uav_pursuit_env.sim.observations import ObservationLayout
from uav_pursuit_env.sim.targets import THESIS_INPUT, PiecewiseConstant, random_schedule
from uav_pursuit_env.sim.targets.random import scheduled_command
from uav_pursuit_env.world import PursuitWorld

NO_NOISE = np.zeros(0)
NO_NORMALS = np.zeros((1, 1, 3))


def both(kernel, *args):
    """``kernel``'s compiled body and its reference on copies of ``args``: ``((return, args),
    (return, args))``, so that outputs written in place can be compared."""
    results = []
    for fn in (kernel.compiled, kernel.reference):
        a = copy.deepcopy(args)
        results.append((fn(*a), a))
    return results


def assert_same(kernel, *args, rtol=0.0, atol=0.0):
    """The compiled body and the reference agree on the return value and every array argument
    (exactly by default)."""
    (r1, a1), (r2, a2) = both(kernel, *args)
    assert r1 == r2 or (r1 is None and r2 is None)
    for x, y in zip(a1, a2):
        if isinstance(x, np.ndarray):
            np.testing.assert_allclose(x, y, rtol=rtol, atol=atol)
    return a1


def test_every_kernel_has_a_reference_and_is_tested_here():
    source = open(__file__).read()
    for k in compiled.KERNELS:
        assert callable(k.reference) and k.reference is not k.compiled
        assert k.__name__ in source, f"kernel {k.__name__} has no test in this file"


def test_the_switch_sends_calls_to_the_reference():
    calls = []
    k = compiled.Kernel(lambda x: x, lambda x: calls.append(x) or x)
    compiled.KERNELS.remove(k)
    with compiled.using("reference"):
        assert compiled.current() == "reference"
        k(3)
    assert calls == [3] and compiled.current() == "compiled"
    k(4)
    assert calls == [3]
    with pytest.raises(ValueError, match="path must be one of"):
        compiled.use("fast")


def random_vehicles(rng, B, K):
    """States ``(B, K, 6)`` with chi near the wrap, gamma near +-80 deg and speeds near the limits."""
    x = np.empty((B, K, 6))
    x[..., :3] = rng.uniform(-300, 300, (B, K, 3))
    x[..., st.V] = rng.uniform(2.0, 30.0, (B, K))
    x[..., st.GAMMA] = rng.uniform(-1.3, 1.3, (B, K))
    x[..., st.CHI] = rng.uniform(-np.pi, np.pi, (B, K))
    flat = x.reshape(-1, 6)
    edge = [(st.CHI, np.pi - 1e-9), (st.CHI, -np.pi + 1e-9), (st.CHI, np.pi), (st.GAMMA, np.deg2rad(84.9)),
            (st.V, 0.51)]
    for row, (col, value) in enumerate(edge[: len(flat)]):
        flat[row, col] = value
    return x


def random_commands(rng, vehicle, B, K):
    u = np.empty((B, K, 3))
    u[..., 0] = rng.uniform(0.0, 45.0, (B, K))
    if vehicle.model is dyn.Model.AUTOPILOT:
        u[..., 1] = rng.uniform(-1.6, 1.6, (B, K))
        u[..., 2] = rng.uniform(-4.0, 4.0, (B, K))  # beyond +-pi: the course error is wrapped
    else:
        u[..., 1:] = rng.uniform(-3.0, 3.0, (B, K, 2))
    return vehicle.saturate(u)


VEHICLES = {
    "autopilot": dyn.VehicleModel(),
    "fast_autopilot": dyn.VehicleModel(gains=(100.0, 100.0, 100.0), substeps=10, speed_limits=(4.0, 40.0)),
    "target": dyn.target_model(),
    "acceleration_chaser": dyn.VehicleModel(dyn.Model.ACCELERATION, gains=(2.0, 1.0, 1.0), substeps=3),
}




@pytest.mark.parametrize("name", sorted(VEHICLES))
@pytest.mark.parametrize("B,K", [(1, 1), (1, 3), (7, 1), (64, 4)])
def test_vehicle_step_compiled_matches_reference(name, B, K):
    vehicle = VEHICLES[name]
    rng = np.random.default_rng(B * 10 + K)
    x = random_vehicles(rng, B, K)
    u = random_commands(rng, vehicle, B, K)
    got = assert_same(dyn.vehicle_step, x, u, vehicle.kernel_params, 0.05, np.ones(B, dtype=bool), NO_NOISE,
                      NO_NORMALS, rtol=1e-13, atol=1e-13)[0]
    assert np.all(np.abs(got[..., st.CHI]) <= np.pi)
    np.testing.assert_array_equal(vehicle.step(x, u, 0.05), got)  # VehicleModel.step is this kernel


def test_vehicle_step_reference_is_rk4_with_projection_for_the_acceleration_model():
    vehicle = VEHICLES["acceleration_chaser"]
    rng = np.random.default_rng(0)
    x = random_vehicles(rng, 3, 2)
    u = random_commands(rng, vehicle, 3, 2)
    h = 0.05 / vehicle.substeps
    expected = x.copy()
    for _ in range(vehicle.substeps):
        expected = vehicle.project(dyn.rk4_step(lambda s: vehicle.rhs(s, u), expected, h))
    got = x.copy()
    dyn.vehicle_step.reference(got, u, vehicle.kernel_params, 0.05, np.ones(3, dtype=bool), NO_NOISE, NO_NORMALS)
    np.testing.assert_array_equal(got, expected)


@pytest.mark.parametrize("name", ["autopilot", "fast_autopilot"])
def test_vehicle_step_reference_is_the_exact_lag_and_the_flown_path(name):
    vehicle = VEHICLES[name]
    rng = np.random.default_rng(1)
    x = random_vehicles(rng, 3, 2)
    u = random_commands(rng, vehicle, 3, 2)
    x[..., st.V] = np.clip(x[..., st.V], *vehicle.speed_limits)
    x[..., st.GAMMA] = np.clip(x[..., st.GAMMA], -vehicle.gamma_limit, vehicle.gamma_limit)
    got = x.copy()
    dyn.vehicle_step.reference(got, u, vehicle.kernel_params, 0.05, np.ones(3, dtype=bool), NO_NOISE, NO_NORMALS)
    c1, c2, c3 = vehicle.gains
    np.testing.assert_allclose(got[..., st.V], u[..., 0] + (x[..., st.V] - u[..., 0]) * np.exp(-c1 * 0.05), rtol=1e-14)
    np.testing.assert_allclose(got[..., st.GAMMA], u[..., 1] + (x[..., st.GAMMA] - u[..., 1]) * np.exp(-c2 * 0.05),
                               rtol=1e-14, atol=1e-15)
    course = x[..., st.CHI] + st.wrap_angle(u[..., 2] - x[..., st.CHI]) * -np.expm1(-c3 * 0.05)
    np.testing.assert_allclose(np.cos(got[..., st.CHI] - course), 1.0, atol=1e-14)
    fine, rk4 = x.copy(), x.copy()  # the flown path: RK4 at dt / 640; and RK4 in the model's substeps
    for _ in range(640):
        fine = vehicle.project(dyn.rk4_step(lambda s: vehicle.rhs(s, u), fine, 0.05 / 640))
    for _ in range(vehicle.substeps):
        rk4 = vehicle.project(dyn.rk4_step(lambda s: vehicle.rhs(s, u), rk4, 0.05 / vehicle.substeps))
    error = np.abs(got[..., :3] - fine[..., :3]).max()
    assert error < 1e-8 and error < 1e-3 * np.abs(rk4[..., :3] - fine[..., :3]).max()


def test_vehicle_step_freezes_done_episodes_and_adds_projected_process_noise():
    vehicle = VEHICLES["autopilot"]
    rng = np.random.default_rng(5)
    B, K = 6, 3
    x = random_vehicles(rng, B, K)
    u = random_commands(rng, vehicle, B, K)
    live = np.array([True, False, True, True, False, True])
    std = np.array([0.3, 0.05, 0.2])
    normals = rng.standard_normal((B, K, 3)) * 10.0  # large, so that the projection binds
    expected = vehicle.step(x, u, 0.05)
    expected[..., 3:] += normals * std
    vehicle.project(expected)
    expected[~live] = x[~live]
    got = assert_same(dyn.vehicle_step, x, u, vehicle.kernel_params, 0.05, live, std, normals, rtol=1e-13, atol=1e-13)[0]
    np.testing.assert_allclose(got, expected, rtol=1e-13, atol=1e-13)
    np.testing.assert_array_equal(got[~live], x[~live])


def test_from_kernel_params_inverts_kernel_params():
    for vehicle in VEHICLES.values():
        again = dyn.VehicleModel.from_kernel_params(vehicle.kernel_params)
        np.testing.assert_array_equal(again.kernel_params, vehicle.kernel_params)


@pytest.mark.parametrize("angle", [0.0, -0.0, np.pi, -np.pi, 3 * np.pi, -3 * np.pi, 1e-17, -1e-17, 7.5, -7.5, 1e6, -2e5,
                                   np.nextafter(np.pi, 4.0), np.nextafter(-np.pi, -4.0), 3 * np.pi - 1e-15,
                                   np.nextafter(-np.pi, 0.0), -np.pi + 2 * np.pi * (1 - 2**-52)])
def test_wrap_matches_wrap_angle_exactly(angle):
    assert st.wrap(angle) == st.wrap_angle(angle)
    assert np.signbit(st.wrap(angle)) == np.signbit(st.wrap_angle(angle))


def test_wrap_matches_wrap_angle_on_many_angles():
    angles = np.random.default_rng(0).uniform(-20.0, 20.0, 20000)
    np.testing.assert_array_equal([st.wrap(a) for a in angles], st.wrap_angle(angles))


# -- sensors --------------------------------------------------------------------------------------
SEEKER_NOISES = {
    "white": sensors.WhiteNoise(sensors.SEEKER_WHITE_VARIANCE),
    "colored": sensors.ColoredNoise(2.0, sensors.SEEKER_COLORED_VARIANCE),
    "range": sensors.RangeDependentVariance(),
}


@pytest.mark.parametrize("path", compiled.PATHS)
@pytest.mark.parametrize("noise", sorted(SEEKER_NOISES))
@pytest.mark.parametrize("mode", ["onboard", "ground"])
@pytest.mark.parametrize("B,N", [(1, 1), (5, 3)])
def test_sensor_suite_matches_seeker_and_gps_measure_with_the_same_draws(path, noise, mode, B, N):
    seeker = sensors.Seeker(mode, site=(10.0, -20.0, 0.0), noise=SEEKER_NOISES[noise])
    gps_sensor = sensors.GpsImu(sensors.ColoredNoise(2.0, sensors.GPS_IMU_COLORED_VARIANCE) if noise == "colored"
                                else None)
    rng = np.random.default_rng(B + N)
    target = random_vehicles(rng, B, 1)[:, 0]
    chasers = random_vehicles(rng, B, N)
    chasers[0, 0, :3] = target[0, :3] + [0.0, 0.0, 5.0]  # straight below the target: elevation pi/2
    suite = sensors.SensorSuite(seeker, gps_sensor, B, N)
    suite.reset(np.arange(B), rng)
    seed = 7
    gps_ref = gps_sensor.measure(chasers, np.random.default_rng(seed), suite.gps_noise)
    ref_rng = np.random.default_rng(seed)
    gps_sensor.noise.draw(ref_rng, suite.gps_noise)  # the GPS draws come first
    seeker_ref = seeker.measure(target[:, None, :], chasers, ref_rng, suite.seeker_noise)
    with compiled.using(path):
        suite.measure(np.arange(B), np.random.default_rng(seed), target, chasers)
    np.testing.assert_array_equal(suite.gps, gps_ref)
    np.testing.assert_array_equal(suite.seeker, np.broadcast_to(seeker_ref, suite.seeker.shape))
    assert np.all(np.abs(suite.seeker[..., 2]) <= np.pi / 2) and np.all(np.abs(suite.seeker[..., 1]) <= np.pi)


def test_seeker_geometry_and_measure_compiled_match_references():
    rng = np.random.default_rng(2)
    B, N = 4, 3
    target, chasers = random_vehicles(rng, B, 1)[:, 0], random_vehicles(rng, B, N)
    for onboard in (True, False):
        geometry = assert_same(sensors.seeker_geometry, target, chasers, np.array([1.0, 2.0, 3.0]), onboard,
                               np.empty((B, N, 4)))[-1]
    values, scale = rng.standard_normal((B, N, 6)), np.full(6, 0.3)
    seeker_values = rng.standard_normal((B, N, 3)) * 3.0  # large: the angles wrap and fold
    assert_same(sensors.measure, chasers, values, scale, np.ascontiguousarray(geometry[..., 0]),
                np.arctan2(geometry[..., 1], geometry[..., 2]), np.arcsin(geometry[..., 3]), seeker_values,
                np.array([1.0, 1.0, 1.0]), np.empty((B, N, 6)), np.empty((B, N, 3)))


@pytest.mark.parametrize("el", [0.3, np.pi / 2 + 0.2, -np.pi / 2 - 0.2, 1.5 * np.pi + 0.1, -7.0, np.pi / 2])
def test_fold_matches_fold_elevation(el):
    assert sensors._fold(el) == sensors.fold_elevation(el)


# -- actions, commands, target input ---------------------------------------------------------------
@pytest.mark.parametrize("chaser", [dyn.VehicleModel(),
                                    dyn.VehicleModel(speed_limits=(6.0, 30.0), gamma_limit=0.5,
                                                     command_low=(8.0, -0.2, -5.0), command_high=(25.0, 0.3, 5.0)),
                                    dyn.VehicleModel(dyn.Model.ACCELERATION, command_low=(5.0, -3.0, -2.0),
                                                     command_high=(30.0, 3.0, 2.0))])
@pytest.mark.parametrize("B,N", [(1, 1), (4, 3)])
def test_commands_match_command_from_action_and_saturate(chaser, B, N):
    limits = ActionLimits(speed=(2.0, 45.0), a_h=5.0, a_v=4.0)
    rng = np.random.default_rng(3)
    raw = rng.uniform(-1.6, 1.6, (B, N, 5))
    clipped, flags = assert_same(actions.clip_actions, raw, np.empty_like(raw), np.empty((B, N), dtype=bool))[1:]
    np.testing.assert_array_equal(clipped, np.clip(raw, -1, 1))
    np.testing.assert_array_equal(flags, np.any(np.clip(raw, -1, 1) != raw, axis=-1))
    course = rng.uniform(-np.pi, np.pi, (B, N))
    course[0, 0] = np.pi
    command, saturated, sat_flags = assert_same(actions.commands, clipped, course, limits.kernel_params(chaser),
                                                np.empty((B, N, 3)), np.empty((B, N, 3)),
                                                np.empty((B, N), dtype=bool))[3:]
    ref = limits.command_from_action(chaser, clipped, course)
    ref_sat = chaser.saturate(ref)
    np.testing.assert_array_equal(command, ref)
    np.testing.assert_array_equal(saturated, ref_sat)
    np.testing.assert_array_equal(sat_flags, np.any(np.abs(ref_sat - ref) > 1e-12, axis=-1))


@pytest.mark.parametrize("B", [1, 6])
def test_scheduled_command_matches_piecewise_constant(B):
    rng = np.random.default_rng(B)
    schedule = random_schedule(rng, 5, (8.0, 16.0), 1.0, 1.0, batch=(B,))
    target = random_vehicles(rng, B, 1)[:, 0]
    target[0, st.GAMMA] = 0.6  # beyond the soft limit
    t = rng.uniform(0.0, 30.0, B)  # past the schedule's end too
    t[0] = 8.0  # on a segment boundary
    out = assert_same(scheduled_command, schedule, t, 4.0, PiecewiseConstant(schedule).gamma_soft_limit, target,
                      np.empty((B, 3)))[-1]
    np.testing.assert_array_equal(out, PiecewiseConstant(schedule, 4.0)(t, target))


# -- rewards ----------------------------------------------------------------------------------------
def reference_rewards(chasers, target, offsets, actions, live, steps, reward, ground, radius, max_steps):
    """The NumPy formulas of PursuitWorld.step's reward section."""
    slot_error = chasers[..., :3] - (target[:, None, :3] + offsets)
    distance = np.linalg.norm(slot_error, axis=-1)
    crashed = np.zeros_like(distance, dtype=bool) if ground is None else chasers[..., 2] < ground
    collided = np.zeros_like(crashed)
    if radius is not None and chasers.shape[1] > 1:
        gaps = np.linalg.norm(chasers[:, :, None, :3] - chasers[:, None, :, :3], axis=-1)
        n = chasers.shape[1]
        gaps[:, np.arange(n), np.arange(n)] = np.inf
        collided = np.any(gaps < radius, axis=-1)
    effort = np.sum(actions[..., :3] ** 2, axis=-1)
    r = (-reward.distance_weight * distance / reward.distance_scale - reward.effort_weight * effort
         - reward.collision_penalty * collided - reward.ground_penalty * crashed)
    ended = np.any(crashed | collided, axis=1)
    if reward.terminal_charge:
        remaining = np.maximum(max_steps - steps, 0)[:, None]
        r = r - np.where(ended[:, None], remaining * (reward.distance_weight * distance / reward.distance_scale), 0.0)
    if reward.team_weight:
        r = (1 - reward.team_weight) * r + reward.team_weight * r.mean(axis=1, keepdims=True)
    terminated = ended & live
    truncated = (steps >= max_steps) & live & ~terminated
    return slot_error, distance, crashed, collided, effort, np.where(live[:, None], r, 0.0), terminated, truncated




@pytest.mark.parametrize("terminal_charge", [True, False])
@pytest.mark.parametrize("team_weight", [0.0, 0.4])
@pytest.mark.parametrize("checks", [(None, None), (0.0, 60.0)])
@pytest.mark.parametrize("B,N", [(1, 1), (6, 3)])
def test_rewards_match_numpy_formulas(terminal_charge, team_weight, checks, B, N):
    ground, radius = checks
    rng = np.random.default_rng(N)
    chasers = random_vehicles(rng, B, N)
    target = random_vehicles(rng, B, 1)[:, 0]
    if N > 1:
        chasers[0, 1, :3] = chasers[0, 0, :3] + 1.0  # a collision
    offsets = rng.normal(0.0, 10.0, (B, N, 3))  # per episode: heading-frame slots turn with the target
    acts = rng.uniform(-1, 1, (B, N, 9))
    live = rng.random(B) < 0.7
    live[0] = True
    steps = rng.integers(0, 12, B)
    reward = RewardConfig(effort_weight=0.3, team_weight=team_weight, terminal_charge=terminal_charge)
    params = reward.kernel_params(ground, radius, 10)
    outs = [np.empty((B, N, 3)), np.empty((B, N)), np.empty((B, N)), np.empty((B, N), bool), np.empty((B, N), bool),
            np.empty((B, N)), np.empty((B, N)), np.empty(B, bool), np.empty(B, bool)]
    got = assert_same(rewards.rewards, chasers, target, offsets, acts, live, steps, params, *outs, rtol=1e-15)[7:]
    slot_error, distance, distance_to_target, crashed, collided, effort, r, terminated, truncated = got
    ref = reference_rewards(chasers, target, offsets, acts, live, steps, reward, ground, radius, 10)
    for g, expected in zip((slot_error, distance, crashed, collided, effort, r, terminated, truncated), ref):
        np.testing.assert_allclose(g, expected, rtol=1e-15, atol=0)
    np.testing.assert_array_equal(distance_to_target, np.linalg.norm(chasers[..., :3] - target[:, None, :3], axis=-1))
    if ground is not None and B > 1:
        assert crashed.any() and collided.any()  # the checks were exercised


# -- observations -----------------------------------------------------------------------------------
def reference_observation(world):
    """Measurement-mode observations from the layout and dynamics.velocity (fault-free)."""
    lay, sc = world.layout, world.scenario
    nav = world.sensors.gps
    vel = st.velocity(nav)
    A, b = world.topology_at(world.time)
    out = np.zeros((world.batch_size, world.n, lay.size))
    s, t, nb = lay.split(out)
    s[..., 0:3], s[..., 3:6], s[..., 6] = nav[..., :3] / 100.0, vel / 20.0, nav[..., st.V] / 20.0
    g, c = nav[..., st.GAMMA], nav[..., st.CHI]
    s[..., 7], s[..., 8], s[..., 9], s[..., 10] = np.sin(g), np.cos(g), np.sin(c), np.cos(c)
    s[..., 11:14] = np.asarray(sc.offsets) / 100.0
    s[..., 14] = (world.steps / sc.max_steps)[:, None]
    pinned = (b > 0)[..., None]
    t[..., 0:1] = pinned
    t[..., 1] = world.sensors.seeker[..., 0] / 100.0
    t[..., 2] = world.sensors.seeker[..., 1] / np.pi
    t[..., 3] = world.sensors.seeker[..., 2] / (np.pi / 2)
    t *= pinned
    slots = world.neighbour_slots()
    for e, i, k in np.ndindex(slots.shape):
        j = slots[e, i, k]
        if j < 0:
            continue
        m = float(A[e, i, j] > 0)
        nb[e, i, k, 0] = m
        nb[e, i, k, 1:4] = (nav[e, j, :3] - nav[e, i, :3]) / 100.0 * m
        nb[e, i, k, 4:7] = (vel[e, j] - vel[e, i]) / 20.0 * m
        nb[e, i, k, 7:10] = (np.asarray(sc.offsets)[j] - np.asarray(sc.offsets)[i]) / 100.0 * m
        nb[e, i, k, 10:] = world.messages[e, j] * m
    return np.clip(out, -1000.0, 1000.0)


@pytest.mark.parametrize("path", compiled.PATHS)
@pytest.mark.parametrize("n_chasers,B,slots", [(1, 1, None), (3, 1, None), (4, 5, None), (1, 2, 3), (5, 3, 2), (6, 4, 8)])
def test_observe_matches_the_layout(path, n_chasers, B, slots):
    sc = make_scenario("cooperative", obs_mode="measurement", n_chasers=n_chasers, neighbor_slots=slots)
    with compiled.using(path):
        world = PursuitWorld(sc, batch_size=B)
        world.seed(0)
        world.reset()
        rng = np.random.default_rng(0)
        for _ in range(3):
            obs, *_ = world.step(rng.uniform(-1, 1, (B, n_chasers, world.action_dim)))
    np.testing.assert_allclose(obs, reference_observation(world), rtol=1e-15, atol=1e-15)
    assert ObservationLayout.for_scenario(sc).size == obs.shape[-1]


@pytest.mark.parametrize("K", [1, 3, 7])
def test_nearest_slots_list_the_linked_chasers_nearest_first(K):
    """Both paths against a sort: each row the K nearest linked others, ties to the lower index."""
    rng = np.random.default_rng(K)
    B, N = 7, 6
    nav = rng.normal(0, 50, (B, N, 6))
    nav[0, 2, :3] = nav[0, 4, :3] = nav[0, 0, :3] + 10.0  # a tie: chasers 2 and 4 equally far from 0
    adjacency = (rng.uniform(size=(2, N, N)) < 0.7).astype(float)
    topology = rng.integers(0, 2, B)
    got = {}
    for path in compiled.PATHS:
        out = np.zeros((B, N, K), dtype=np.int64)
        with compiled.using(path):
            obs_schema.nearest_slots(nav, topology, adjacency, out)
        got[path] = out
    np.testing.assert_array_equal(got["compiled"], got["reference"])
    for b, i in np.ndindex(B, N):
        linked = [j for j in range(N) if j != i and adjacency[topology[b], i, j] > 0]
        expected = sorted(linked, key=lambda j: (np.sum((nav[b, j, :3] - nav[b, i, :3]) ** 2), j))[:K]
        assert got["compiled"][b, i].tolist() == expected + [-1] * (K - len(expected))


# -- whole episodes on both paths -------------------------------------------------------------------
EPISODES = {
    "measurement": dict(obs_mode="measurement"),
    "estimate": dict(obs_mode="estimate"),
    "estimate_faults": dict(obs_mode="estimate", faults=FaultConfig(
        links=LinkFaults(loss=0.2, delay=2), sensors=SensorFaults(dropout=0.1, outlier=0.05, gps_outage_start=0.02))),
    "truth_pursuit": dict(obs_mode="truth"),
}


@pytest.mark.parametrize("name", sorted(EPISODES))
def test_an_episode_on_the_reference_path_equals_the_compiled_one(name):
    """The one switch changes only the implementation: the same seeded episode, to rounding."""
    base = "pursuit" if name.endswith("pursuit") else "cooperative"
    sc = make_scenario(base, max_steps=40, **EPISODES[name])
    runs = []
    for path in compiled.PATHS:
        with compiled.using(path):
            world = PursuitWorld(sc, batch_size=3)
            world.seed(11)
            trace = [world.reset()]
            rng = np.random.default_rng(2)
            for _ in range(40):
                obs, reward, *_ = world.step(rng.uniform(-1.05, 1.05, (3, world.n, world.action_dim)))
                trace += [obs, reward]
            runs.append((trace, world.episode_seeds.drawn))
    (compiled_trace, state_c), (reference_trace, state_r) = runs
    assert state_c == state_r  # the same random draws
    for a, b in zip(compiled_trace, reference_trace):
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-9)


# -- estimation -------------------------------------------------------------------------------------
PROCESS_MODELS = {
    "own_relative_course": models.VehicleProcessModel(VEHICLES["fast_autopilot"], (0.1, 0.01, 0.02), relative_course=True),
    "own_autopilot": models.VehicleProcessModel(VEHICLES["autopilot"], (0.1, 0.01, 0.02)),
    "known_input_target": models.VehicleProcessModel(),
    "unknown_input_target": models.UnknownInputTargetModel(),
}


def random_filters(rng, process, B, N):
    x = np.zeros((B, N, process.dim))
    x[..., :6] = random_vehicles(rng, B, N)
    x[..., 3] = rng.uniform(5.0, 20.0, (B, N))
    if process.dim == 9:
        x[..., 6:] = rng.normal([12.0, 0.0, 0.0], [2.0, 1.0, 1.0], (B, N, 3))
    L = rng.normal(0.0, 0.5, (B, N, process.dim, process.dim))
    P = L @ np.swapaxes(L, -1, -2) + 0.1 * np.eye(process.dim)
    return x, P




@pytest.mark.parametrize("name", sorted(PROCESS_MODELS))
@pytest.mark.parametrize("B,N,substeps", [(1, 1, 1), (4, 3, 3)])
@pytest.mark.parametrize("transition", [False, True])
def test_ekf_predict_matches_cd_ekf_predict(name, B, N, substeps, transition):
    process = PROCESS_MODELS[name]
    rng = np.random.default_rng(substeps)
    x, P = random_filters(rng, process, B, N)
    command = random_commands(rng, process.vehicle, B, N)
    active = rng.random((B, N)) < 0.7
    active[0, 0] = True
    form, M, n = process.kernel_form, B * N, process.dim
    phi = np.broadcast_to(np.eye(n), (M, n, n)).copy() if transition else np.zeros((0, n, n))
    assert_same(ekf.ekf_predict, x.reshape(M, n), P.reshape(M, n, n), command.reshape(M, 3), form.params,
                form.relative_course, form.unknown_input, np.ascontiguousarray(process.noise(x)), 0.05, substeps,
                active.reshape(M), phi, rtol=1e-13, atol=1e-13)
    f = ekf.ContinuousDiscreteEKF(process, models.GpsImuMeasurementModel(), x, P, substeps=substeps)
    got_phi = f.predict(command, 0.05, active=active, transition=transition)
    cmd = None if process.dim == 9 else command
    ref = ekf.cd_ekf_predict(x, P, lambda s: process.rhs(s, cmd), lambda s: process.jacobian(s, cmd),
                             process.noise, 0.05, substeps, process.angle_states, transition)
    np.testing.assert_allclose(f.state, np.where(active[..., None], ref[0], x), rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(f.covariance, np.where(active[..., None, None], ref[1], P), rtol=1e-13, atol=1e-13)
    np.testing.assert_array_equal(f.covariance, np.swapaxes(f.covariance, -1, -2))
    if transition:
        np.testing.assert_allclose(got_phi, np.where(active[..., None, None], ref[2], np.eye(n)), rtol=1e-13, atol=1e-13)
    else:
        assert got_phi is None


@pytest.mark.parametrize("name", ["own_relative_course", "known_input_target"])
def test_transition_is_the_derivative_of_the_predicted_mean(name):
    """Phi of the variational equation = d x(t + T) / d x(t) by central differences (the error
    transition the target tracker's cross-covariance with the own filter moves with). A relative
    course command moves with the course (VehicleProcessModel), so its perturbation shifts it too."""
    process = PROCESS_MODELS[name]
    rng = np.random.default_rng(3)
    x, P = random_filters(rng, process, 1, 1)
    command = random_commands(rng, process.vehicle, 1, 1)
    f = ekf.ContinuousDiscreteEKF(process, models.GpsImuMeasurementModel(), x, P, substeps=4)
    phi = f.predict(command, 0.05, transition=True)[0, 0]
    numeric = np.empty_like(phi)
    for j in range(process.dim):
        ends = []
        for sign in (1.0, -1.0):
            g = ekf.ContinuousDiscreteEKF(process, models.GpsImuMeasurementModel(), x + sign * 1e-6 * np.eye(process.dim)[j], P,
                                          substeps=4)
            shifted = command.copy()
            if process.relative_course and j == st.CHI:
                shifted[..., 2] += sign * 1e-6
            g.predict(shifted, 0.05)
            ends.append(g.state[0, 0])
        numeric[:, j] = (ends[0] - ends[1]) / 2e-6
    np.testing.assert_allclose(phi, numeric, atol=1e-6)


def test_matmul_matches_numpy():
    rng = np.random.default_rng(0)
    for shape in [(6, 6, 6), (9, 9, 9), (3, 6, 9)]:
        a, b = rng.normal(size=shape[:2]), rng.normal(size=shape[1:])
        out = np.empty(shape[::2])
        linalg.matmul(a, b, out)
        np.testing.assert_allclose(out, a @ b, rtol=1e-14, atol=1e-14)


def test_unhealthy_flags_non_finite_and_indefinite_filters():
    rng = np.random.default_rng(1)
    x, P = random_filters(rng, PROCESS_MODELS["unknown_input_target"], 2, 3)
    x[0, 1, 2] = np.nan
    P[1, 0, 4, 4] = np.inf
    P[1, 2] = np.diag([1.0, 1.0, -1e-3, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0])  # finite, indefinite
    expected = np.zeros((2, 3), dtype=bool)
    expected[0, 1] = expected[1, 0] = expected[1, 2] = True
    for path in compiled.PATHS:
        with compiled.using(path):
            np.testing.assert_array_equal(ekf.unhealthy(x, P), expected)
    finite = np.empty(6, dtype=bool)
    assert assert_same(ekf.cholesky_ok, x[1:].reshape(3, 9), P[:1].reshape(3, 9, 9), finite[:3]) is not None
    assert ekf.cholesky_ok(x[1:].reshape(3, 9), P[:1].reshape(3, 9, 9), finite[:3])  # a healthy batch factorises
    assert not ekf.cholesky_ok(x.reshape(6, 9), P.reshape(6, 9, 9), finite)
    np.testing.assert_array_equal(finite, [True, False, True, False, True, True])


@pytest.mark.parametrize("sensor", ["gps", "onboard_seeker", "ground_seeker", "range_covariance"])
@pytest.mark.parametrize("B,N", [(1, 1), (6, 3)])
def test_update_matches_continuous_discrete_ekf_update(sensor, B, N):
    rng = np.random.default_rng(B * N)
    if sensor == "gps":
        process, model = PROCESS_MODELS["own_relative_course"], models.GpsImuMeasurementModel()
    else:
        process, model = PROCESS_MODELS["unknown_input_target"], models.SeekerMeasurementModel(site=(5.0, -3.0, 0.0))
    x, P = random_filters(rng, process, B, N)
    x[0, 0, st.GAMMA] = 1.5  # the update can push it past pi/2: the alias guard's branch
    context = {}
    if sensor == "gps":
        z = x[..., :6] + rng.normal(0.0, 0.5, (B, N, 6))
        z[0, 0, st.GAMMA] = 2.2
    else:
        p_s = np.asarray(model.site)
        if sensor != "ground_seeker":
            p_s = x[..., :3] + rng.normal(0.0, 30.0, (B, N, 3))
            L = rng.normal(0.0, 1.0, (B, N, 3, 3))
            context = {"sensor_position": p_s, "sensor_covariance": L @ np.swapaxes(L, -1, -2)}
        if sensor == "range_covariance":
            context["covariance"] = rng.uniform(0.5, 2.0, (B, N, 3))[..., :, None] * np.eye(3)
        z = sensors.seeker_h(x[..., :3] - p_s) + rng.normal(0.0, 0.02, (B, N, 3))
    valid = rng.random((B, N)) < 0.8
    valid[0, 0] = True
    # the generic NumPy filter: the same model seen through a subset of all its components
    generic = ekf.ContinuousDiscreteEKF(process, models.ComponentSubset(model, tuple(range(model.dim))), x, P)
    expected = generic.update(z, valid=valid, **context)
    results = {}
    for path in compiled.PATHS:
        with compiled.using(path):
            f = ekf.ContinuousDiscreteEKF(process, model, x, P)
            results[path] = (f.update(z, valid=valid, **context), f)
    for got, f in results.values():
        for name in expected._fields:
            np.testing.assert_allclose(getattr(got, name), getattr(expected, name), rtol=1e-13, atol=1e-13,
                                       err_msg=name)
        np.testing.assert_allclose(f.state, generic.state, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(f.covariance, generic.covariance, rtol=1e-13, atol=1e-13)


def test_lu_solve_matches_numpy_solve_and_flags_singular_systems():
    rng = np.random.default_rng(3)
    for m, p in [(3, 9), (6, 6), (6, 1)]:
        for _ in range(20):
            S = rng.normal(size=(m, m))
            S[0, 0] = 0.0  # needs a row exchange
            rhs = rng.normal(size=(m, p))
            LU, out = np.empty((m, m)), np.empty((m, p))
            assert linalg.lu_solve(S, rhs, LU, out)
            np.testing.assert_allclose(out, np.linalg.solve(S, rhs), rtol=1e-12, atol=1e-12)
    singular = np.array([[1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [0.0, 1.0, 1.0]])
    assert not linalg.lu_solve(singular, np.ones((3, 2)), np.empty((3, 3)), np.empty((3, 2)))


@pytest.mark.parametrize("n", [6, 9])
def test_nees_quadratic_form_matches_numpy(n):
    rng = np.random.default_rng(n)
    L = rng.normal(size=(4, 3, n, n))
    P = L @ np.swapaxes(L, -1, -2) + 0.1 * np.eye(n)
    e = rng.normal(size=(4, 3, n))
    expected = np.einsum("...i,...i->...", e, np.linalg.solve(P, e[..., None])[..., 0])
    where = rng.random((4, 3)) < 0.5
    assert_same(consistency.quadratic_form, e.reshape(12, n), P.reshape(12, n, n), where.reshape(12), np.empty(12),
                rtol=1e-12)
    for path in compiled.PATHS:
        with compiled.using(path):
            np.testing.assert_allclose(consistency.nees(e, P), expected, rtol=1e-12, atol=0)
            np.testing.assert_allclose(consistency.nees(e[0, 0], P[0, 0]), expected[0, 0], rtol=1e-12, atol=0)
            np.testing.assert_allclose(consistency.nees(e, P, where=where), np.where(where, expected, np.nan),
                                       rtol=1e-12, atol=0)
            e0 = np.broadcast_to(e[0], e.shape)  # batch axes broadcast
            expected0 = np.einsum("...i,...i->...", e0, np.linalg.solve(P, e0[..., None])[..., 0])
            np.testing.assert_allclose(consistency.nees(e[0], P), expected0, rtol=1e-12)
            with pytest.raises(ValueError, match="covariance must have shape"):
                consistency.nees(e, P[..., :-1, :-1])
            with pytest.raises(ValueError, match="where must have shape"):
                consistency.nees(e, P, where=where[0])
            singular = P.copy()
            singular[1, 2] = 0.0
            with pytest.raises(np.linalg.LinAlgError, match="covariance 5"):
                consistency.nees(e, singular)


def _tracks(rng, M, n):
    """Track states ``[p, v, u, shaping]`` and covariances of a target flying at about 10-30 m/s."""
    x = np.concatenate((rng.normal(scale=200.0, size=(M, 3)), rng.normal(scale=15.0, size=(M, 3)),
                        rng.normal(scale=[3.0, 1.0, 0.3], size=(M, 3)), rng.normal(size=(M, n - 9))), axis=-1)
    A = rng.normal(size=(M, n, n)) * np.concatenate(([10.0] * 3, [2.0] * 3, [0.5] * 3, [1.0] * (n - 9)))[:, None]
    return x, A @ np.swapaxes(A, -1, -2) / n + 1e-3 * np.eye(n)


@pytest.mark.parametrize("colored, consider", [(False, False), (True, False), (False, True), (True, True)])
def test_track_propagate_matches_the_reference(colored, consider):
    rng = np.random.default_rng(3 + 2 * colored + consider)
    n, M, m = 12 if colored else 9, 80, 6
    model = models.ManeuveringTargetModel(c1=0.8, process_noise=(0.01, 1e-5, 1e-5), input_noise=(0.5, 0.5, 0.05),
                                          input_mean=(20.0, 0.0, 0.0), input_time_constant=None if colored else 8.0)
    x, P = _tracks(rng, M, n)
    active, redrawn = rng.random(M) < 0.8, rng.random(M) < 0.3
    shaping_phi, shaping_q = (np.array([0.9, 0.8, 0.95]), np.array([1e-4, 2e-4, 1e-4])) if colored else (
        np.zeros(0), np.zeros(0))
    cross = rng.normal(size=(M, n, m)) if consider else np.zeros((0, 0, 0))
    own_phi = np.eye(m) + 0.01 * rng.normal(size=(M, m, m)) if consider else np.zeros((0, 0, 0))
    prior_mean = np.array([np.nan, 0.0, 0.0])
    args = (x, P, active, redrawn, track_kernels.model_params(model), prior_mean, np.array([4.0, 1.0, 0.1]),
            shaping_phi, shaping_q, cross, own_phi, 0.05)
    out = assert_same(track_kernels.track_propagate, *args, rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(out[0][~active], x[~active])  # only running tracks move
    assert np.all(np.isfinite(out[0])) and not np.allclose(out[0][active], x[active])
    assert np.all(np.linalg.eigvalsh(out[1][active]) > 0)
    # a covariance that rounding left semi-definite has no Cholesky factor: its own row falls back to
    # the eigenvalue square root, the rest of the batch is propagated as before
    w, V = np.linalg.eigh(P[5, :9, :9])
    P[5, :9, :9] = (V * np.where(np.arange(9) == 0, -1e-12 * w[-1], w)) @ V.T
    active[5] = True
    for kernel in (track_kernels.track_propagate.compiled, track_kernels.track_propagate.reference):
        a = copy.deepcopy(args)
        kernel(*a)
        others = np.arange(M) != 5
        np.testing.assert_allclose(a[0][others], out[0][others], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(a[1][others], out[1][others], rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("n, k", [(9, 9), (12, 9), (9, 6)])
def test_intersect_rows_matches_the_reference(n, k):
    rng = np.random.default_rng(n + k)
    M = 60
    x, P = _tracks(rng, M, max(n, 9))
    x, P = x[:, :n], P[:, :n, :n]
    z, R = _tracks(rng, M, 9)
    z, R = x[:, :k] + z[:, :k] / 10.0, R[:, :k, :k] * np.exp(rng.normal(scale=3.0, size=(M, 1, 1)))  # any weight
    out = assert_same(fusion.intersect_rows, x, P, z, R, np.empty((M, n)), np.empty((M, n, n)), np.empty((M, n, n)),
                      np.empty(M, dtype=bool), rtol=1e-9, atol=1e-9)
    w = fusion.intersection_weight(P, np.eye(k, n), R)
    assert np.any(w == fusion.WEIGHT_BOUNDS[1]) and np.any(w < 0.5)
    assert np.all(np.linalg.eigvalsh(out[5]) > 0) and np.all(out[7])
    R[7, 0, 0] = -1.0  # not positive definite: row 7 cannot be intersected, and keeps its own estimate
    results = []
    for path in compiled.PATHS:
        with compiled.using(path):
            results.append(fusion.intersect(x, P, z, R))
    for x_f, P_f, G, ok in results:
        assert not ok[7] and np.all(np.delete(ok, 7))
        np.testing.assert_array_equal(x_f[7], x[7])
        np.testing.assert_array_equal(P_f[7], P[7])
        np.testing.assert_array_equal(G[7], np.eye(n))
        np.testing.assert_allclose(np.delete(x_f, 7, axis=0), np.delete(out[4], 7, axis=0), rtol=1e-9, atol=1e-9)


def test_update_with_a_singular_innovation_covariance_raises():
    process, model = PROCESS_MODELS["unknown_input_target"], models.SeekerMeasurementModel(site=(5.0, -3.0, 0.0))
    x, P = random_filters(np.random.default_rng(4), process, 2, 3)
    P[1, 1] = 0.0
    z = sensors.seeker_h(x[..., :3] - np.asarray(model.site))
    for path in compiled.PATHS:
        with compiled.using(path):
            f = ekf.ContinuousDiscreteEKF(process, model, x, P)
            with pytest.raises(np.linalg.LinAlgError, match="filter 4"):
                f.update(z, np.ones((2, 3), dtype=bool), covariance=np.zeros((2, 3, 3, 3)))


@pytest.mark.parametrize("n,m", [(9, 3), (6, 6)])
def test_joseph_matches_the_explicit_form_for_any_gain(n, m):
    rng = np.random.default_rng(n)
    L = rng.normal(size=(n, n))
    P = L @ L.T + 0.1 * np.eye(n)
    H = np.zeros((m, n))
    H[:, :m] = rng.normal(size=(m, m))
    R = np.diag(rng.uniform(0.5, 2.0, m))
    K = rng.normal(size=(n, m))  # not the optimal gain: the Joseph form holds for any K
    out = np.empty((n, n))
    kalman.joseph_update(P, K, np.ascontiguousarray(K.T), H, H @ P, R, np.empty((n, n)), np.empty((n, m)), out)
    G = np.eye(n) - K @ H
    expected = G @ P @ G.T + K @ R @ K.T
    np.testing.assert_allclose(out, 0.5 * (expected + expected.T), rtol=1e-12, atol=1e-12 * np.abs(expected).max())
    np.testing.assert_array_equal(out, out.T)


@pytest.mark.parametrize("known_input", [False, True])
def test_model_kinematics_matches_target_kinematics(known_input):
    """The literal filter's kinematics kernel (the Cartesian filter's are its state and model)."""
    sc = make_scenario("cooperative", target_program=THESIS_INPUT) if known_input else make_scenario("cooperative")
    f = ThesisTargetFilter(sc, (5, sc.n_chasers), known_target_input=known_input)
    rng = np.random.default_rng(5)
    n = f.state.shape[-1]
    x, _ = random_filters(rng, PROCESS_MODELS["unknown_input_target"], 5, sc.n_chasers)
    f.state = np.ascontiguousarray(x[..., :n])
    f.started = rng.random((5, sc.n_chasers)) < 0.6
    t = rng.uniform(0.0, 30.0, 5)
    u = f.target_input(t)
    expected = kinematics.target_kinematics(f.vehicle_state, u, f.vehicle)
    M = 5 * sc.n_chasers
    out = [np.empty((M, 3)) for _ in range(3)]
    assert_same(kinematics.model_kinematics, np.ascontiguousarray(f.state).reshape(M, n), u.reshape(M, 3),
                f.vehicle.kernel_params, f.started.reshape(M), *out, rtol=1e-13, atol=1e-13)
    got = f.kinematics(t)
    for g, e in zip(got, expected):
        np.testing.assert_allclose(g, np.where(f.started[..., None], e, 0.0), rtol=1e-12, atol=0)


def test_a_first_compile_says_so_once_and_a_cached_run_is_silent(tmp_path):
    probe = ("import numpy as np\n"
             "from uav_pursuit_env.estimation import consistency, ekf\n"
             "ekf.cholesky_ok(np.ones((2, 3)), np.broadcast_to(np.eye(3), (2, 3, 3)).copy(), np.ones(2, bool))\n"
             "consistency.quadratic_form(np.ones((2, 3)), np.broadcast_to(np.eye(3), (2, 3, 3)).copy(),"
             " np.ones(2, bool), np.empty(2))\n")
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path))
    runs = [subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True, text=True, check=True)
            for _ in range(2)]
    assert [r.stderr.count(compiled.COMPILE_NOTICE) for r in runs] == [1, 0]


# -- random numbers -------------------------------------------------------------------------------

@pytest.mark.parametrize("kind", list(streams.Kind))
@pytest.mark.parametrize("m, n", [(1, 1), (3, 7), (600, 4)])  # 600 rows: the threaded build
def test_draw_compiled_matches_reference(kind, m, n):
    rng = np.random.default_rng(m * n)
    keys = rng.integers(0, 2**32, (m, 2), dtype=np.uint32)
    words = rng.integers(0, 2**32, (m, 3), dtype=np.uint32)
    out = assert_same(streams.draw, keys, words, 5, int(kind), np.empty((m, n)),
                      rtol=1e-15 if kind is streams.Kind.NORMAL else 0.0)[-1]
    assert np.all(np.isfinite(out))
