"""Faults: lossy, delayed, range-limited links and failing radios; seeker dropouts,
field of view, range limit, glint, bias and GPS outages; evasive and Singer targets; and the
scripted policy's robustness to them (the acceptance figures of the issue)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

import uav_pursuit_env
from uav_pursuit_env.sim import topology as topo
from uav_pursuit_env.scenarios import FaultConfig, LinkFaults, SensorFaults
from uav_pursuit_env.sim.state import velocity
from uav_pursuit_env.sim.targets.evasive import EvasiveTarget
from uav_pursuit_env.sim.targets.singer import SingerTarget
from uav_pursuit_env.estimation.filter_bank import NavigationFilters
from uav_pursuit_env.sim.observations import POSITION_SCALE
from uav_pursuit_env.control.scripted import MESSAGE_DIM, ScriptedPolicy, avoidance_radius
from uav_pursuit_env.experiments.episodes import fly_batch
from uav_pursuit_env.scenarios import make_scenario
from uav_pursuit_env.sim.sensor_faults import SensorFaultProcess
from uav_pursuit_env.sim.sensors import Seeker, seeker_h
from uav_pursuit_env.world import PursuitWorld


def make_world(mode="truth", faults=None, batch=4, seed=0, **overrides):
    scenario = make_scenario("cooperative", obs_mode=mode, faults=faults, **overrides)
    world = PursuitWorld(scenario, batch)
    world.seed(seed)
    return world, world.reset()


def links(**kw):
    return FaultConfig(links=LinkFaults(**kw))


def sensors(**kw):
    return FaultConfig(sensors=SensorFaults(**kw))


def random_actions(world, rng):
    return rng.uniform(-1, 1, (world.batch_size, world.n, world.action_dim))


def draws_made(world):
    return world.episode_seeds.drawn


# -- the switch is really off ----------------------------------------------------------------
@pytest.mark.parametrize("mode", ["measurement", "estimate"])
def test_empty_fault_config_is_the_fault_free_scenario(mode):
    a, obs_a = make_world(mode, None, batch=2)
    b, obs_b = make_world(mode, FaultConfig(), batch=2)
    rng = np.random.default_rng(0)
    for _ in range(40):
        actions = random_actions(a, rng)
        obs_a, ra, *_ = a.step(actions)
        obs_b, rb, *_ = b.step(actions)
    np.testing.assert_array_equal(obs_a, obs_b)
    np.testing.assert_array_equal(ra, rb)
    assert draws_made(a) == draws_made(b)


@pytest.mark.parametrize("mode", ["truth", "measurement"])
def test_perfect_links_change_only_the_layout_and_draw_nothing(mode):
    """LinkFaults() (no loss, no delay): the neighbour slots are the fault-free ones plus age 0."""
    a, _ = make_world(mode, None, batch=2)
    b, _ = make_world(mode, links(), batch=2)
    lay = b.layout
    assert lay.size == a.layout.size + (a.n - 1) and lay.neighbor_ages
    rng = np.random.default_rng(1)
    for _ in range(30):
        actions = random_actions(a, rng)
        obs_a, *_ = a.step(actions)
        obs_b, *_, info = b.step(actions)
    _, _, nb = lay.split(obs_b)
    np.testing.assert_array_equal(nb[..., lay.age_index], 0.0)
    keep = np.ones(lay.size, dtype=bool)
    keep[[lay.neighbor_start(k) + lay.age_index for k in range(lay.n_neighbors)]] = False
    np.testing.assert_array_equal(obs_b[..., keep], obs_a)
    np.testing.assert_array_equal(info.delivered, info.adjacency > 0)
    assert draws_made(a) == draws_made(b)


# -- link faults ------------------------------------------------------------------------------
def delivery_series(world, steps, rng=None):
    """Delivered (T, B, N, N) and adjacency in force, zero or random actions."""
    delivered, adjacency = [], []
    for _ in range(steps):
        actions = np.zeros((world.batch_size, world.n, world.action_dim)) if rng is None else random_actions(world, rng)
        *_, info = world.step(actions)
        delivered.append(info.delivered)
        adjacency.append(info.adjacency > 0)
    return np.array(delivered), np.array(adjacency)


def test_iid_loss_delivers_the_complement_of_the_loss_rate():
    world, _ = make_world("truth", links(loss=0.3), batch=16, max_steps=200)
    delivered, linked = delivery_series(world, 150)
    assert not np.any(delivered & ~linked)  # only links of the graph in force deliver
    rate = delivered[linked].mean()
    assert abs(rate - 0.7) < 0.02, rate  # 9600 Bernoulli draws: 5 standard deviations


def loss_runs(lost: np.ndarray) -> np.ndarray:
    """Lengths of the runs of consecutive losses in each column of ``lost`` (T, K)."""
    runs = []
    for column in lost.T:
        edges = np.diff(np.concatenate(([0], column.astype(int), [0])))
        runs.extend(np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1))
    return np.array(runs)


def test_gilbert_elliott_losses_come_in_bursts():
    world, _ = make_world("truth", links(burst_start=0.05, burst_end=0.2), batch=16, max_steps=400)
    delivered, linked = delivery_series(world, 400)
    pairs = linked[0]  # topology 1 is fixed
    lost = ~delivered[:, pairs]  # (T, links)
    assert abs(lost.mean() - 0.05 / 0.25) < 0.03  # stationary bad fraction, loss 1 when bad
    mean_run = loss_runs(lost).mean()
    assert 4.0 < mean_run < 6.0, mean_run  # mean burst 1 / burst_end = 5 periods (i.i.d.: 1.25)


def test_delay_delivers_packets_k_periods_late():
    k = 3
    world, obs = make_world("truth", links(delay=k), batch=1, message_dim=1)
    lay = world.layout
    _, _, nb = lay.split(obs)
    assert not nb[..., 0].any()  # nothing has arrived at reset
    sent_positions, actions = [], np.zeros((1, 3, world.action_dim))
    for step in range(1, 12):
        actions[0, 0, 3] = step / 100.0  # chaser 0 stamps its message with the period
        obs, *_ = world.step(actions)
        sent_positions.append(world.chasers[0, 0, :3].copy())
        _, _, nb = lay.split(obs[0])
        slot = nb[1, 0]  # chaser 1 hears chaser 0 (topology 1); slot 0 is chaser 0
        if step < k:
            assert slot[0] == 0.0
            continue
        assert slot[0] == 1.0 and slot[10] == pytest.approx((step - k) / 100.0)
        assert slot[lay.age_index] == pytest.approx(k * world.scenario.dt)
        if step > k:  # the position is chaser 0's from k periods ago, relative to chaser 1 now
            np.testing.assert_allclose(world.chasers[0, 1, :3] + slot[1:4] * POSITION_SCALE,
                                       sent_positions[step - k - 1], atol=1e-9)


def test_range_limited_links_deliver_exactly_within_range():
    R = 45.0
    world, _ = make_world("truth", links(comm_range=R), batch=8, max_steps=100)
    rng = np.random.default_rng(3)
    for _ in range(60):
        *_, info = world.step(random_actions(world, rng))
        gaps = np.linalg.norm(world.chasers[:, :, None, :3] - world.chasers[:, None, :, :3], axis=-1)
        np.testing.assert_array_equal(info.delivered, (info.adjacency > 0) & (gaps <= R))


def test_failed_radio_neither_sends_nor_receives_and_its_packets_age_out():
    world, _ = make_world("truth", links(radio_failures=((1, 1.0),), max_age=0.5), batch=2)
    lay, dt = world.layout, world.scenario.dt
    for step in range(1, 61):
        obs, *_, info = world.step(np.zeros((2, 3, world.action_dim)))
        t = step * dt
        if t < 1.0 - 1e-9:
            np.testing.assert_array_equal(info.delivered, info.adjacency > 0)
            continue
        assert not info.delivered[:, 1, :].any() and not info.delivered[:, :, 1].any()
        _, _, nb = lay.split(obs)
        held = nb[:, 2, 1]  # chaser 2 hears chaser 1: slot 1 of chaser 2
        age = round(t - (1.0 - dt), 6)  # the last packet got through at t = 1 - dt
        if age <= 0.5:
            assert np.all(held[:, 0] == 1) and np.allclose(held[:, lay.age_index], age)
        else:
            np.testing.assert_array_equal(held, 0.0)


def test_random_radio_failures_strike_within_the_episode():
    world, _ = make_world("truth", links(radio_failure_probability=1.0), batch=4, max_steps=80)
    assert np.all(world.links.failure_time < 80 * world.scenario.dt)
    delivered, _ = delivery_series(world, 80)
    assert delivered[0].any() or delivered[1].any()
    assert not delivered[-1].any()  # every radio has failed by the end


def test_total_loss_leaves_every_neighbour_slot_empty_and_infos_say_so():
    env = uav_pursuit_env.parallel_env(obs_mode="truth", faults=links(loss=1.0))
    obs, _ = env.reset(seed=0)
    lay = env.layout
    for _ in range(5):
        obs, _, _, _, infos = env.step({a: np.zeros(env.action_space(a).shape) for a in env.agents})
    for a in env.agents:
        _, _, nb = lay.split(obs[a])
        np.testing.assert_array_equal(nb, 0.0)
        assert not infos[a]["delivered_adjacency"].any() and infos[a]["adjacency"].any()
    assert "delivered_adjacency" not in uav_pursuit_env.parallel_env().reset(seed=0)[1]["chaser_0"]


# -- sensor faults ----------------------------------------------------------------------------
def test_seeker_dropouts_are_flagged_and_zeroed():
    world, obs = make_world("measurement", sensors(dropout=0.3), batch=8, max_steps=200)
    lay = world.layout
    measured = []
    for _ in range(100):
        obs, *_, info = world.step(np.zeros((8, 3, world.action_dim)))
        measured.append(info.seeker_measured)
        _, tgt, _ = lay.split(obs[:, 0])  # chaser 0 is pinned
        assert np.all(tgt[:, 0] == 1.0)
        np.testing.assert_array_equal(tgt[:, lay.measured_index], info.seeker_measured[:, 0])
        missing = ~info.seeker_measured[:, 0]
        np.testing.assert_array_equal(tgt[missing, 1:4], 0.0)
        assert np.all(tgt[~missing, 1] > 0)  # a range is there
    assert abs(np.mean(measured) - 0.7) < 0.03


def fault_process(**kw):
    return SensorFaultProcess(SensorFaults(**kw), 1, 2, Seeker("onboard"), 0.05)


def test_field_of_view_and_range_limits():
    process = fault_process(field_of_view=float(np.deg2rad(60.0)), max_range=60.0)
    chasers = np.zeros((1, 2, 6))
    chasers[..., 3] = 10.0  # both fly along +x (gamma = chi = 0)
    chasers[0, 1, 0] = -80.0  # chaser 1 is 80 m behind chaser 0
    for target_x, seen in ((30.0, [True, False]), (-30.0, [False, True]), (70.0, [False, False])):
        target = np.array([[target_x, 5.0, 0.0, 10.0, 0.0, 0.0]])
        los = target[:, None, :3] - chasers[..., :3]
        clean = seeker_h(los)
        seeker, _ = process.apply(np.array([0]), np.random.default_rng(0), target, chasers, clean, chasers.copy())
        np.testing.assert_array_equal(process.seeker_valid[0], seen)
        np.testing.assert_array_equal(seeker[0, ~np.array(seen)], 0.0)
        np.testing.assert_array_equal(seeker[0, np.array(seen)], clean[0, np.array(seen)])


def test_glint_outliers_and_bias():
    m = 4000
    seeker = Seeker("onboard")
    target = np.zeros((m, 6))
    chasers = np.zeros((m, 2, 6))
    chasers[..., 0] = -30.0
    chasers[:, 1, 1] = 20.0
    clean = seeker_h(target[:, None, :3] - chasers[..., :3])
    bias = (1.0, 0.002, -0.003)
    rng = np.random.default_rng(5)
    biased = SensorFaultProcess(SensorFaults(bias=bias), m, 2, seeker, 0.05)
    z, _ = biased.apply(np.arange(m), rng, target, chasers, clean, chasers.copy())
    np.testing.assert_allclose(z - clean, np.broadcast_to(bias, z.shape), atol=1e-12)
    glinty = SensorFaultProcess(SensorFaults(outlier=0.1), m, 2, seeker, 0.05)
    z, _ = glinty.apply(np.arange(m), rng, target, chasers, clean, chasers.copy())
    sigma = np.sqrt(seeker.noise.marginal_variance())
    # a glint reading has some component beyond 5 sigma unless all three |t_2| < 0.25:
    # P = 1 - (0.25 / sqrt(2 + 0.25^2))^3 = 0.995, so 9.95 % of 8000 readings (sd 0.34 %)
    wild = np.any(np.abs(z - clean) > 5 * sigma, axis=-1)
    assert 0.088 < wild.mean() < 0.111, wild.mean()
    assert np.all(z[..., 0] >= 0) and np.all(np.abs(z[..., 1]) <= np.pi) and np.all(np.abs(z[..., 2]) <= np.pi / 2)


def test_seeker_latency_delivers_each_reading_k_periods_late():
    """The latency stage (a fault added as one file and its fields in SensorFaults): the same
    seeded episode with a 3-period latency sees the prompt episode's readings 3 periods late, and
    nothing before the first has arrived; nothing else changes (the stage draws nothing)."""
    k, steps = 3, 12
    runs = {}
    for latency in (0, k):
        faults = FaultConfig(sensors=SensorFaults(dropout=0.2, seeker_latency=latency))
        world = PursuitWorld(make_scenario("cooperative", obs_mode="measurement", faults=faults), batch_size=2)
        world.seed(4)
        world.reset()
        readings = [(world.sensors.seeker.copy(), world.sensor_faults.seeker_valid.copy())]
        for _ in range(steps):
            world.step(np.zeros((2, 3, world.action_dim)))
            readings.append((world.sensors.seeker.copy(), world.sensor_faults.seeker_valid.copy()))
        runs[latency] = (readings, world.episode_seeds.drawn, world.chasers.copy())
    prompt, late = runs[0][0], runs[k][0]
    for t in range(k):
        assert not late[t][1].any() and not late[t][0].any()  # nothing has arrived yet
    for t in range(k, steps + 1):
        np.testing.assert_array_equal(late[t][0], prompt[t - k][0])
        np.testing.assert_array_equal(late[t][1], prompt[t - k][1])
    assert runs[0][1] == runs[k][1]  # the same random draws
    np.testing.assert_array_equal(runs[0][2], runs[k][2])
    with pytest.raises(ValueError, match="seeker_latency"):
        SensorFaults(seeker_latency=-1)
    with pytest.raises(ValueError, match="seeker_latency"):
        SensorFaults(seeker_latency=1.5)


def test_gps_outages_coast_on_the_measured_velocity():
    process = SensorFaultProcess(SensorFaults(gps_outage_start=0.05, gps_outage_end=0.2), 64, 2, Seeker(), 0.05)
    rng = np.random.default_rng(2)
    truth = np.zeros((64, 2, 6))
    truth[..., 3] = 12.0
    readings = truth + rng.normal(0, 1, truth.shape)
    process.reset(np.arange(64), readings)
    out, previous = [], readings[..., :3].copy()
    for _ in range(300):
        truth[..., :3] += 0.05 * velocity(truth)
        readings = truth + rng.normal(0, 1, truth.shape)
        _, gps = process.apply(np.arange(64), rng, truth[:, 0], truth, np.zeros((64, 2, 3)), readings)
        fresh = process.gps_valid
        np.testing.assert_array_equal(gps[fresh], readings[fresh])
        coast = previous + 0.05 * velocity(readings)
        np.testing.assert_allclose(gps[~fresh][:, :3], coast[~fresh], atol=1e-12)
        np.testing.assert_array_equal(gps[..., 3:], readings[..., 3:])  # speed and attitude stay measured
        previous = gps[..., :3]
        out.append(~fresh)
    assert abs(np.mean(out) - 0.05 / 0.25) < 0.03


def test_filters_predict_through_missing_readings():
    scenario = make_scenario("cooperative", faults=sensors())
    world = PursuitWorld(scenario, 1)
    world.seed(0)
    world.reset()
    f = NavigationFilters(scenario, (1, 3))
    f.reset(np.array([0]), world.sensors.gps)
    f.start_target(np.array([[True, False, False]]), world.sensors.seeker)
    f.predict(np.broadcast_to(world.chasers[..., 3:], (1, 3, 3)), np.zeros(1))
    before = (f.target.state.copy(), f.own.covariance.copy())
    f.update(world.sensors.gps, world.sensors.seeker, np.array([[True, False, False]]),
             gps_valid=np.array([[False, True, True]]), seeker_valid=np.zeros((1, 3), dtype=bool))
    np.testing.assert_array_equal(f.target.state, before[0])  # no reading: the prediction stands
    P_before, P_after = before[1][0], f.own.covariance[0]
    assert np.all(np.diag(P_after[0])[3:6] < np.diag(P_before[0])[3:6])  # speed, attitude fused
    np.testing.assert_allclose(np.diag(P_after[0])[:3], np.diag(P_before[0])[:3], rtol=0.05)  # no fix
    assert np.all(np.diag(P_after[1])[:3] < 0.75 * np.diag(P_before[1])[:3])  # chaser 1 got its fix


def test_outlier_gate_rejects_wild_readings_and_restarts_a_lost_track():
    scenario = make_scenario("cooperative")
    world = PursuitWorld(scenario, 1)
    world.seed(0)
    world.reset()
    pinned = np.array([[True, False, False]])
    f = NavigationFilters(scenario, (1, 3), outlier_gate=0.999, max_rejections=3)
    f.reset(np.array([0]), world.sensors.gps)
    f.start_target(pinned, world.sensors.seeker)
    nominal = world.sensors.seeker
    f.update(world.sensors.gps, nominal, pinned)
    assert not f.rejected[0, 0]
    wild = nominal.copy()
    wild[0, 0, 0] += 60.0  # 60 sigma in range
    for reading in (wild, nominal):
        for k in range(1, 4):
            prior = f.target.state.copy()
            f.update(world.sensors.gps, reading, pinned)
            if k < 3:
                assert f.rejected[0, 0] and f.target_started[0, 0]
                np.testing.assert_array_equal(f.target.state, prior)
        # the third rejection in a row: the track is taken as lost and restarted from the reading
        assert f.target_started[0, 0]
        seen = np.linalg.norm(f.target_mean[0, 0, :3] - f.own_state[0, 0, :3])
        np.testing.assert_allclose(seen, reading[0, 0, 0], rtol=1e-9)
    f.update(world.sensors.gps, nominal, pinned)
    assert not f.rejected[0, 0]  # locked on again


def test_covariance_repair_restarts_broken_filters_and_counts_them():
    scenario = make_scenario("cooperative")
    world = PursuitWorld(scenario, 1)
    world.seed(0)
    world.reset()
    pinned = np.array([[True, False, False]])
    f = NavigationFilters(scenario, (1, 3), repair=True)
    f.reset(np.array([0]), world.sensors.gps)
    f.start_target(pinned, world.sensors.seeker)
    f.update(world.sensors.gps, world.sensors.seeker, pinned)
    assert f.repairs == 0
    f.target.covariance[0, 0, 0, 0] = np.nan
    f.own.covariance[0, 2, 1, 1] = -1.0
    f.update(world.sensors.gps, world.sensors.seeker, pinned)
    assert f.repairs == 2 and f.target_started[0, 0]  # repaired before fusing, restarted from the reading
    assert np.all(np.isfinite(f.target.covariance)) and np.all(np.linalg.eigvalsh(f.own.covariance) > 0)
    f.update(world.sensors.gps, world.sensors.seeker, pinned)
    assert f.repairs == 2


# -- targets ----------------------------------------------------------------------------------
def test_evasive_target_flees_within_its_limits():
    prog = EvasiveTarget()
    target = np.array([0.0, 0.0, 100.0, 12.0, 0.0, 0.0])  # flying +x
    chaser_right = np.array([[-10.0, -8.0, 100.0, 12.0, 0.0, 0.0]])  # behind, to the right (-y)
    v_c, a_h, a_v = prog.command(None, None, target, chaser_right)
    assert v_c == prog.dash_speed and a_h > 0 and abs(a_h) <= prog.max_a_h  # turns left, away
    far = chaser_right.copy()
    far[0, 0] = -500.0
    np.testing.assert_array_equal(prog.command(None, None, target, far), [prog.cruise_speed, 0.0, 0.0])
    low = target.copy()
    low[2] = 5.0
    assert prog.command(None, None, low, chaser_right)[2] == prog.max_a_v  # climbs above its floor
    rng = np.random.default_rng(0)
    many = rng.normal(0, 30, (500, 4, 6))
    cmds = prog.command(None, None, np.broadcast_to(target, (500, 6)), many)
    assert np.all(np.abs(cmds[:, 1]) <= prog.max_a_h) and np.all(np.abs(cmds[:, 2]) <= prog.max_a_v)


def test_singer_target_is_a_gauss_markov_process():
    prog = SingerTarget(tau=2.0, sigma=(1.0, 2.0, 0.5))
    rng = np.random.default_rng(0)
    state = prog.initial_state(rng, 400, 30.0)
    lag = int(round(2.0 / 0.05))
    history = [state]
    for _ in range(1200):
        state = prog.advance(rng, state, 0.05)
        history.append(state)
    h = np.array(history)  # (T, 400, 3)
    np.testing.assert_allclose(h.std(axis=(0, 1)), prog.sigma, rtol=0.05)
    corr = np.mean(h[lag:] * h[:-lag], axis=(0, 1)) / np.asarray(prog.sigma) ** 2
    np.testing.assert_allclose(corr, np.exp(-1.0), atol=0.06)


@pytest.mark.parametrize("program", [EvasiveTarget(), SingerTarget()])
def test_new_targets_fly_in_the_world_and_the_policy_tracks_them(program):
    scenario = make_scenario("cooperative", obs_mode="truth", target_program=program, max_steps=300,
                             message_dim=MESSAGE_DIM)
    world = PursuitWorld(scenario, 2)
    world.seed(4)
    policy = ScriptedPolicy(scenario)
    obs = world.reset()
    d = []
    for _ in range(300):
        obs, *_, info = world.step(policy.act_batch(obs))
        d.append(info.distance_to_slot)
        cmd = world._target_command()
        if isinstance(program, EvasiveTarget):
            assert np.all(np.abs(cmd[:, 1]) <= program.max_a_h) and np.all(np.abs(cmd[:, 2]) <= program.max_a_v)
    d = np.array(d)
    assert d[-75:].mean() < 1.0 and d[0].mean() > 20.0
    with pytest.raises(ValueError, match="acceleration-model"):
        make_scenario("cooperative", target_program=program, target=uav_pursuit_env.sim.dynamics.target_model("autopilot"))
    with pytest.raises(ValueError, match="known_target_input"):
        NavigationFilters(scenario, (1, 3), known_target_input=True)


# -- the scripted policy under faults (the acceptance figures) -----------------------
def last_quarter(scenario, seed=0, batch=4, **policy_kw):
    d, _ = fly_batch(scenario, batch, seed, ScriptedPolicy(scenario, **policy_kw))
    return d[3 * len(d) // 4 :].mean(), d[0].mean()


def test_twenty_percent_packet_loss_keeps_tracking_within_twice_the_loss_free_error():
    free, _ = last_quarter(make_scenario("cooperative", max_steps=400))
    lossy, start = last_quarter(make_scenario("cooperative", max_steps=400, faults=links(loss=0.2)))
    assert lossy < 2.0 * free, (lossy, free)
    assert start > 20 * lossy


def test_switching_graphs_with_a_spanning_tree_union_still_converge_under_loss():
    schedule = topo.ring_one_link_at_a_time()
    assert all(not topo.pinned_reachable(m.adjacency, m.pinning) for m in schedule.topologies)
    assert topo.has_spanning_tree(schedule.union().adjacency)
    free, _ = last_quarter(make_scenario("cooperative", max_steps=400, topology=schedule))
    lossy, start = last_quarter(make_scenario("cooperative", max_steps=400, topology=schedule, faults=links(loss=0.2)))
    assert lossy < 2.0 * free and start > 10 * lossy, (lossy, free, start)


def _acquisition(chasers, faults, starts_apart):
    """Fly the cooperative task from the nominal ``chasers`` with ``faults``: which chasers ``(B, N)``
    held a target estimate after the first step and after the last, and the mean distance to slot
    of the last 150 steps (``starts_apart(world)`` checks the start)."""
    base = make_scenario("cooperative")
    scenario = make_scenario("cooperative", initial=type(base.initial)(base.initial.target, chasers), faults=faults)
    world = PursuitWorld(scenario, 4)
    world.seed(3)
    policy = ScriptedPolicy(scenario)
    obs = world.reset()
    assert starts_apart(world)
    mask = policy.layout.target.start("mask")
    held, d = [], []
    for _ in range(scenario.max_steps):
        obs, _, terminated, _, info = world.step(policy.act_batch(obs))
        held.append(policy.layout.split(obs)[1][..., mask] > 0.5)
        d.append(info.distance_to_slot)
    assert not terminated.any()
    return held[0], held[-1], float(np.mean(d[-150:]))


def test_a_chaser_out_of_radio_range_of_everyone_rendezvouses_and_acquires():
    """Chaser 2 starts 80 m or more from both others with 60 m links: it hears no one and holds no
    estimate, flies to its slot about the mission's nominal target, comes into range, fuses the
    team's estimate and ends at its slot."""
    chasers = (*make_scenario("cooperative").initial.chasers[:2], (-40.0, -60.0, 160.0, 12.0, 0.0, 0.0))
    first, last, distance = _acquisition(chasers, links(comm_range=60.0), lambda w: np.linalg.norm(
        w.chasers[:, 2, None, :3] - w.chasers[:, :2, :3], axis=-1).min() > 60.0)
    assert not first[:, 2].any() and last.all() and distance < 1.0, distance


def test_a_team_whose_only_seeker_starts_out_of_range_flies_to_the_mission_target_and_acquires():
    """Chaser 0, the only one that measures, starts 80 m from the target with a 60 m seeker: nobody
    holds an estimate, so the team flies to its slots about the mission's nominal target until the
    seeker sees it, then tracks."""
    chasers = ((-80.0, 0.0, 150.0, 12.0, 0.0, 0.0), *make_scenario("cooperative").initial.chasers[1:])
    first, last, distance = _acquisition(chasers, sensors(max_range=60.0), lambda w: np.all(np.linalg.norm(
        w.chasers[:, 0, :3] - w.target[:, :3], axis=-1) > 60.0))
    assert not first.any() and last.all() and distance < 1.0, distance


def target_rms(scenario, seed=1, batch=4, **policy_kw):
    world = PursuitWorld(scenario, batch)
    world.seed(seed)
    policy = ScriptedPolicy(scenario, **policy_kw)
    obs = world.reset()
    errors = []
    for k in range(scenario.max_steps):
        obs, *_ = world.step(policy.act_batch(obs))
        if k >= 100:  # after the approach
            f = policy.filters
            errors.append(np.linalg.norm(f.target_mean[:, 0, :3] - world.target[:, :3], axis=-1))
    return float(np.sqrt(np.mean(np.square(errors))))


def test_outlier_gating_keeps_the_target_ekf_accurate_under_glint():
    clean = target_rms(make_scenario("cooperative", obs_mode="measurement", max_steps=400))
    glint = make_scenario("cooperative", obs_mode="measurement", max_steps=400, faults=sensors(outlier=0.05))
    gated = target_rms(glint)
    ungated = target_rms(glint, outlier_gate=None)
    assert gated < 1.5 * clean, (gated, clean)
    assert ungated > 3.0 * gated, (ungated, gated)


def test_collision_avoidance_keeps_chasers_apart():
    """All three chasers are sent to the same slot: without avoidance they collide."""
    scenario = make_scenario("cooperative", obs_mode="truth", offsets=((0.0, 0.0, 0.0),) * 3, max_steps=300,
                             message_dim=MESSAGE_DIM)
    results = {}
    for radius in (None, 5.0):
        world = PursuitWorld(scenario, 4)
        world.seed(0)
        policy = ScriptedPolicy(scenario, collision_avoidance=radius)
        obs = world.reset()
        ended, gaps, d = np.zeros(4, dtype=bool), [], []
        for _ in range(300):
            obs, _, terminated, _, info = world.step(policy.act_batch(obs))
            ended |= terminated
            pair = np.linalg.norm(world.chasers[:, :, None, :3] - world.chasers[:, None, :, :3], axis=-1)
            gaps.append(pair[:, [0, 0, 1], [1, 2, 2]].min())
            d.append(info.distance_to_slot)
        results[radius] = (ended, min(gaps), np.array(d)[-75:].mean())
    assert results[None][0].all()  # every episode ended in a collision
    ended, closest, distance = results[5.0]
    assert not ended.any() and closest > 1.0 and distance < 5.0, results[5.0]


def test_scripted_policy_avoids_the_overtaking_collision_by_default():
    """Seed 30 001 of the default task starts chaser 0 13 m behind chaser 2, faster: without the
    avoidance it runs into it in 0.7 s; the default ("auto", 3/4 of the slot spacing) keeps them apart."""
    scenario = make_scenario("cooperative")
    assert avoidance_radius(scenario) == pytest.approx(0.75 * 15.0 * np.sqrt(3.0))  # of the 26 m slot spacing
    assert avoidance_radius(make_scenario("thesis_4_3_fixed")) is None  # the text's cases count no collisions
    assert avoidance_radius(make_scenario("cooperative", offsets=((0.0, 0.0, 0.0),) * 3)) is None
    closest = {}
    for radius in (None, "auto"):
        world = PursuitWorld(scenario, 1)
        world.seed(30_001)
        policy = ScriptedPolicy(scenario, collision_avoidance=radius)
        obs, gaps = world.reset(), []
        for _ in range(40):
            obs, *_ = world.step(policy.act_batch(obs))
            gaps.append(np.linalg.norm(world.chasers[0, 0, :3] - world.chasers[0, 2, :3]))
            if world.done[0]:
                break
        closest[radius] = (bool(world.done[0]), min(gaps))
    assert closest[None][0] and closest[None][1] < scenario.collision_radius, closest
    assert not closest["auto"][0] and closest["auto"][1] > 3 * scenario.collision_radius, closest


def test_vector_env_runs_with_faults():
    from uav_pursuit_env.envs.vector import PursuitVecEnv

    venv = PursuitVecEnv("cooperative", num_episodes=3, seed=0, max_steps=10,
                         faults=FaultConfig(links=LinkFaults(loss=0.3, delay=2), sensors=SensorFaults(dropout=0.2)))
    obs = venv.reset()
    assert obs.shape == (9, venv.layout.size)
    for _ in range(25):  # crosses two auto-resets
        obs, rewards, dones, infos = venv.step(np.zeros((9, venv.world.action_dim), np.float32))
        assert np.all(np.isfinite(obs)) and np.all(np.isfinite(rewards))


# -- determinism with faults on ---------------------------------------------------------------
FAULTY = dict(obs_mode="estimate", max_steps=120, target_program=SingerTarget(), faults=FaultConfig(
    links=LinkFaults(loss=0.2, burst_start=0.02, burst_end=0.2, delay=2, comm_range=80.0, radio_failure_probability=0.3),
    sensors=SensorFaults(dropout=0.1, outlier=0.05, bias=(0.5, 0.001, 0.0), gps_outage_start=0.01)))


def faulty_rollout(seed: int, steps: int = 300) -> np.ndarray:
    env = uav_pursuit_env.parallel_env(**FAULTY)
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed + 1)
    trace = []
    for _ in range(steps):
        if not env.agents:
            obs, _ = env.reset()
        obs, rewards, _, _, infos = env.step({a: rng.uniform(-1, 1, env.action_space(a).shape) for a in env.agents})
        trace.append(np.concatenate([obs[a] for a in obs] + [list(rewards.values())]
                                    + [infos[a]["delivered_adjacency"].ravel() for a in infos]))
    return np.concatenate(trace)


def test_same_seed_same_faulty_episode_across_processes(tmp_path):
    out = tmp_path / "faulty.npy"
    code = (f"import sys, numpy as np; sys.path.insert(0, {str(__import__('pathlib').Path(__file__).parent)!r}); "
            "from test_faults import faulty_rollout; np.save(sys.argv[1], faulty_rollout(7))")
    subprocess.run([sys.executable, "-c", code, str(out)], check=True, timeout=300)
    here = faulty_rollout(7)
    np.testing.assert_array_equal(np.load(out), here)
    assert not np.array_equal(here, faulty_rollout(8))
