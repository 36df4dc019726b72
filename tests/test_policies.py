"""The scripted reference policy: it acts on observations only and tracks."""

import dataclasses

import gymnasium
import numpy as np
import pytest

from uav_pursuit_env.control.config import controller_for, seeker_standoff
import uav_pursuit_env
from uav_pursuit_env.control import backstepping
from uav_pursuit_env.control import consensus
from uav_pursuit_env.sim.state import CHI, acceleration, velocity
from uav_pursuit_env.sim.targets.inputs import THESIS_INPUT
from uav_pursuit_env.control.scripted import MESSAGE_DIM, ScriptedPolicy
from uav_pursuit_env.experiments.episodes import fly_batch
from uav_pursuit_env.scenarios import EstimationConfig, make_scenario
from uav_pursuit_env.world import PursuitWorld


def run_batch(scenario, batch, seed):
    """Distances to slot (T, B, N) of the scripted policy over whole episodes of a batch."""
    return fly_batch(scenario, batch, seed)[0]


# Bound for measurement mode, from the noise levels: the distance to the slot is the norm of the
# own-position error (GPS+IMU, sigma 1 m per axis) plus the target-position error (seeker sigma_r
# = 1 m and 0.01 rad * 15 m = 0.15 m across, seen from the chaser's own uncertain position), each at
# most ~1 m per axis after filtering. The expected norm of a 3-D error of 1 m per axis is
# ~1.6 m; two independent ones ~2.2 m. So a mean last-quarter distance above 2.5 m would mean the
# controller or a filter is not doing its job; truth mode must be far below it.
MEASUREMENT_BOUND = 2.5


#: Truth mode's broadcast: the policy spreads the target's velocity and acceleration over it
#: (feedforward="estimate"); the env's default channel there is empty.
TRUTH_CHANNEL = dict(obs_mode="truth", message_dim=MESSAGE_DIM)


@pytest.mark.parametrize("mode, bound", [("measurement", MEASUREMENT_BOUND), ("estimate", MEASUREMENT_BOUND), ("truth", 0.25)])
def test_scripted_policy_tracks_on_default_scenario(mode, bound):
    scenario = make_scenario("cooperative", **(TRUTH_CHANNEL if mode == "truth" else dict(obs_mode=mode)))
    d = run_batch(scenario, batch=6, seed=2024)
    last_quarter = d[3 * len(d) // 4 :].mean(axis=0)  # (B, N)
    assert np.all(np.isfinite(last_quarter))
    assert last_quarter.max() < bound, last_quarter
    assert d[0].mean() > 10 * last_quarter.mean()  # it did have to close in


def test_truth_mode_matches_core_controller_trajectory():
    """The policy through the env reproduces the core law run on the true states directly."""
    scenario = make_scenario(
        "cooperative", **TRUTH_CHANNEL, target_program=THESIS_INPUT,
        initial=dataclasses.replace(make_scenario("cooperative").initial, position_spread=0.0,
                                    speed_spread=0.0, gamma_spread=0.0, chi_spread=0.0),
        max_steps=400,
    )
    env = uav_pursuit_env.parallel_env(scenario, obs_dtype="float64")  # to 1e-6 m: the world's precision
    policy = ScriptedPolicy(env)
    obs, _ = env.reset(seed=0)

    chasers = np.array(scenario.initial.chasers)
    target = np.array(scenario.initial.target)
    A, b = scenario.topology.adjacency, scenario.topology.pinning
    offsets = np.array(scenario.offsets)
    c = backstepping.zoh_bandwidth(np.array(scenario.chaser.gains), scenario.dt)
    ctrl = controller_for(scenario)
    gains = consensus.ConsensusGains(alpha=ctrl.alpha, lam=ctrl.lam, epsilon=ctrl.epsilon, closing_speed=ctrl.closing_speed)
    vel_hat = np.zeros((3, 3))
    acc_hat = np.zeros((3, 3))
    worst = 0.0
    for k in range(scenario.max_steps):
        t = k * scenario.dt
        u_r = THESIS_INPUT(t, target)
        ref_vel = velocity(target)
        ref_acc = acceleration(target, scenario.target.rhs(target, u_r))
        vel_hat, acc_hat = consensus.team_target_estimate(vel_hat, acc_hat, A, b, ref_vel, ref_acc, scenario.dt)
        command = consensus.team_consensus_autopilot(
            chasers, A, b, target[:3], ref_vel, ref_acc, offsets, gains, c,
            feedforward="estimate", ff_vel=vel_hat, ff_acc=acc_hat,
        )
        action = scenario.action_limits.action_from_command(scenario.chaser, command, chasers[:, CHI])
        applied = scenario.chaser.saturate(scenario.action_limits.command_from_action(scenario.chaser, action, chasers[:, CHI]))
        chasers = scenario.chaser.step(chasers, applied, scenario.dt)
        target = scenario.target.step(target, u_r, scenario.dt)

        obs, _, _, _, _ = env.step(policy.act(obs))
        worst = max(worst, np.abs(env.world.chasers[0] - chasers).max())
    assert worst < 1e-6, worst
    slots = target[:3] + offsets
    assert np.linalg.norm(chasers[:, :3] - slots, axis=1).max() < 0.1  # and the core law converged


def test_single_chaser_gym_env_tracks():
    env = gymnasium.make("uav_pursuit_env/Pursuit-v0")
    policy = ScriptedPolicy(env)
    for seed in (1, 2):
        obs, _ = env.reset(seed=seed)
        d = []
        done = False
        while not done:
            action = policy.act({"chaser_0": obs})["chaser_0"]
            obs, reward, term, trunc, info = env.step(action)
            d.append(info["distance_to_slot"])
            done = term or trunc
        assert np.mean(d[3 * len(d) // 4 :]) < 0.25, seed


def test_decentralised_agents_do_not_read_others_observations():
    """Agent i's action depends on agent i's observation only."""
    scenario = make_scenario("cooperative", **TRUTH_CHANNEL)
    world = PursuitWorld(scenario, 1)
    world.seed(0)
    obs = world.reset()
    base = ScriptedPolicy(scenario).act_batch(obs)
    perturbed = obs.copy()
    perturbed[0, 1] += 0.01  # change only what agent 1 sees
    moved = ScriptedPolicy(scenario).act_batch(perturbed)
    np.testing.assert_array_equal(base[0, [0, 2]], moved[0, [0, 2]])
    assert not np.array_equal(base[0, 1], moved[0, 1])


def test_scripted_policy_fuses_in_measurement_mode_with_no_argument():
    """The default broadcast of measurement mode carries the target estimates: unpinned chasers hold one."""
    env = uav_pursuit_env.parallel_env(obs_mode="measurement")
    policy = ScriptedPolicy(env)
    obs, _ = env.reset(seed=1)
    for _ in range(10):
        obs, *_ = env.step(policy.act(obs))
    assert env.scenario.topology.pinning.tolist() == [1, 0, 0]  # only chaser 0 measures the target
    assert policy.sends_estimates and policy.filters.target_started.all()


def test_policy_input_errors():
    with pytest.raises(ValueError, match="message_dim >= 54"):  # fusion sends target estimates
        ScriptedPolicy(make_scenario("cooperative", obs_mode="measurement", message_dim=0))
    with pytest.raises(ValueError, match="message_dim >= 6"):  # the thesis's flow shares velocity, acceleration
        ScriptedPolicy(make_scenario("cooperative", message_dim=0, estimation=EstimationConfig(fusion="none")))
    with pytest.raises(ValueError, match="message_dim >= 6.*feedforward='thesis'"):  # so does truth mode's
        ScriptedPolicy(make_scenario("cooperative", obs_mode="truth"))
    policy = ScriptedPolicy(make_scenario("cooperative"))
    with pytest.raises(ValueError, match="obs must have shape"):
        policy.act_batch(np.zeros((1, 3, 5)))
    with pytest.raises(ValueError, match="missing"):
        policy.act({"chaser_0": np.zeros(policy.layout.size)})
    with pytest.raises(TypeError, match="Scenario"):
        ScriptedPolicy(42)
    # the thesis's literal feedforward needs no channel
    ScriptedPolicy(make_scenario("cooperative", message_dim=0, estimation=EstimationConfig(fusion="none")),
                   controller=dataclasses.replace(controller_for(make_scenario("cooperative")), feedforward="thesis"))


def test_seeker_standoff_is_five_range_sigmas_at_the_range_itself():
    assert seeker_standoff(make_scenario("thesis_3_2_white_onboard")) == pytest.approx(5.0)  # sigma_r = 1 m
    sc = make_scenario("thesis_3_4_range")
    r = seeker_standoff(sc)
    assert r == pytest.approx(5.0 * np.sqrt(sc.make_seeker().noise.variance(r)[0]), rel=1e-9)
    assert seeker_standoff(sc, sigmas=10.0) > 2 * r
    with pytest.raises(ValueError, match="sigmas"):
        seeker_standoff(sc, sigmas=0.0)
    with pytest.raises(ValueError, match="grows as fast as the range"):
        seeker_standoff(sc, sigmas=40.0)  # 40 sqrt(a2) > 1: the noise outgrows the range


@pytest.mark.parametrize("standoff", [-1.0, float("nan"), "5"])
def test_a_bad_standoff_is_refused(standoff):
    with pytest.raises((ValueError, TypeError), match="standoff"):
        dataclasses.replace(controller_for(make_scenario("thesis_3_4_range")), standoff=standoff)


def test_the_standoff_keeps_the_onboard_seeker_off_its_own_estimate():
    """Section 3.2 onboard: without the standoff the chaser flies onto the target (well inside a
    range sigma); with it the chaser trails its estimate at the standoff, on the line of sight."""
    sc = make_scenario("thesis_3_2_white_onboard")
    ranges = {}
    for standoff in (0.0, 5.0):
        ctrl = dataclasses.replace(controller_for(sc), standoff=standoff)
        world = PursuitWorld(sc, 4)
        world.seed(0)
        policy = ScriptedPolicy(sc, controller=ctrl)
        obs = world.reset()
        r = []
        for _ in range(sc.max_steps):
            obs, *_ = world.step(policy.act_batch(obs))
            r.append(np.linalg.norm(world.target[:, :3] - world.chasers[:, 0, :3], axis=-1))
        ranges[standoff] = np.array(r)[-100:]
    assert ranges[0.0].mean() < 1.0
    assert np.abs(ranges[5.0] - 5.0).max() < 1.0, ranges[5.0].min()


def test_a_standoff_with_heading_frame_slots_is_refused():
    sc = make_scenario("cooperative", formation_frame="heading")
    with pytest.raises(ValueError, match="standoff"):
        ScriptedPolicy(sc, controller=dataclasses.replace(controller_for(sc), standoff=5.0))
