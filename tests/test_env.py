"""The PettingZoo ParallelEnv and the Gymnasium single-chaser env against their API contracts."""

import subprocess
import sys
import warnings

import gymnasium
import numpy as np
import pytest
from pettingzoo.test import api_test, max_cycles_test, parallel_api_test, parallel_seed_test, render_test, seed_test
from pettingzoo.test.state_test import test_state as pettingzoo_state_test

import uav_pursuit_env
from uav_pursuit_env.scenarios import EstimationConfig, make_scenario
from uav_pursuit_env.sim import topology as topo

MODES = ["truth", "measurement", "estimate"]


def random_actions(env, rng):
    return {a: rng.uniform(-1, 1, env.action_space(a).shape).astype(np.float32) for a in env.agents}


@pytest.mark.parametrize("mode", MODES)
def test_parallel_api(mode):
    learned = 2  # channels beyond the ones the mode's estimate flow needs
    env = uav_pursuit_env.parallel_env(obs_mode=mode, message_dim=make_scenario(obs_mode=mode).message_dim + learned)
    parallel_api_test(env, num_cycles=1000)


@pytest.mark.parametrize("mode", MODES)
def test_aec_api(mode):
    api_test(uav_pursuit_env.env(obs_mode=mode, max_steps=200), num_cycles=200)


@pytest.mark.parametrize("mode", MODES)
def test_pettingzoo_seed_tests(mode):
    seed_test(lambda: uav_pursuit_env.env(obs_mode=mode), num_cycles=100)
    parallel_seed_test(lambda: uav_pursuit_env.parallel_env(obs_mode=mode), num_cycles=100)


def test_max_cycles():
    max_cycles_test(uav_pursuit_env)


@pytest.mark.parametrize("mode", MODES)
def test_state(mode):
    pettingzoo_state_test(uav_pursuit_env.env(obs_mode=mode), num_cycles=100)


def test_render(monkeypatch):
    monkeypatch.setenv("MPLBACKEND", "Agg")
    render_test(lambda render_mode: uav_pursuit_env.env(render_mode=render_mode, max_steps=20))


def test_registries():
    import pettingzoo

    par = pettingzoo.make("parallel", "uav_pursuit_env/Cooperative-v0", obs_mode="truth")
    assert isinstance(par, uav_pursuit_env.PursuitParallelEnv)
    single = gymnasium.make("uav_pursuit_env/Pursuit-v0")
    assert single.observation_space.shape == single.reset(seed=0)[0].shape


def test_different_envs_have_different_ids():
    """PettingZoo's id makes the cooperative team, Gymnasium's the single chaser."""
    import pettingzoo

    assert uav_pursuit_env.PETTINGZOO_ID != uav_pursuit_env.GYM_ID
    par = pettingzoo.make("parallel", uav_pursuit_env.PETTINGZOO_ID)
    aec = pettingzoo.make("aec", uav_pursuit_env.PETTINGZOO_ID, max_steps=50)
    assert isinstance(par, uav_pursuit_env.PursuitParallelEnv) and par.scenario == uav_pursuit_env.make_scenario()
    assert aec.unwrapped.scenario == uav_pursuit_env.make_scenario(max_steps=50) and len(aec.possible_agents) == 3
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # Gymnasium's id is not deprecated
        assert gymnasium.make(uav_pursuit_env.GYM_ID).unwrapped.scenario.n_chasers == 1


@pytest.mark.parametrize("kind", ["parallel", "aec"])
def test_the_old_pettingzoo_id_still_works_and_names_the_new_one(kind):
    import pettingzoo

    with pytest.warns(DeprecationWarning, match="uav_pursuit_env/Cooperative-v0") as caught:
        old = pettingzoo.make(kind, "uav_pursuit_env/Pursuit-v0", obs_mode="truth")
    assert caught[0].filename == __file__  # the warning points at the caller's line
    new = pettingzoo.make(kind, uav_pursuit_env.PETTINGZOO_ID, obs_mode="truth")
    assert type(old) is type(new) and old.unwrapped.scenario == new.unwrapped.scenario


def test_gymnasium_and_sb3_env_checkers():
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)  # no checker warning may pass silently
        check_env(gymnasium.make("uav_pursuit_env/Pursuit-v0").unwrapped)
    sb3_check_env(gymnasium.make("uav_pursuit_env/Pursuit-v0").unwrapped, warn=True)


def rollout(seed, steps, mode):
    env = uav_pursuit_env.parallel_env(obs_mode=mode)
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed + 1)
    trace = [np.concatenate([obs[a] for a in env.possible_agents])]
    for _ in range(steps):
        if not env.agents:
            obs, _ = env.reset()
        obs, rew, term, trunc, info = env.step(random_actions(env, rng))
        trace.append(np.concatenate([obs[a] for a in obs] + [np.array(list(rew.values()))]
                                    + [np.array([info[a]["distance_to_slot"] for a in info])]))
    return np.concatenate(trace)


DETERMINISM_SNIPPET = """
import sys, numpy as np
sys.path.insert(0, {path!r})
from test_env import rollout
np.save(sys.argv[1], rollout(7, 500, {mode!r}))
"""


@pytest.mark.parametrize("mode", MODES)
def test_same_seed_same_episode_across_processes(tmp_path, mode):
    import os

    here = os.path.dirname(__file__)
    files = []
    for k in range(2):
        out = tmp_path / f"run{k}.npy"
        subprocess.run([sys.executable, "-c", DETERMINISM_SNIPPET.format(path=here, mode=mode), str(out)], check=True)
        files.append(np.load(out))
    np.testing.assert_array_equal(files[0], files[1])
    assert not np.array_equal(files[0], rollout(8, 500, mode))


def test_unlinked_chaser_does_not_leak_into_observation():
    # chain 0 -> 1 -> 2: agent 0 hears nobody, agent 1 hears 0, agent 2 hears 1.
    env = uav_pursuit_env.parallel_env(topology=topo.thesis_chain_3(), obs_mode="truth")
    env.reset(seed=3)
    before = env.world.observe()[0].copy()
    env.world.chasers[0, 2, :3] += 25.0  # agent 2 is heard by nobody
    env.world.target[0, :3] += 40.0  # only agent 0 is pinned
    after = env.world.observe()[0]
    np.testing.assert_array_equal(before[1], after[1])  # agent 1 hears only agent 0
    assert not np.array_equal(before[0], after[0])  # agent 0 sees the target move
    assert not np.array_equal(before[2], after[2])  # agent 2 sees itself move


@pytest.mark.parametrize("mode", MODES)
def test_information_flow_under_noise(mode):
    """Perturbing what agent i may not know leaves its observation bit-identical, in every mode (the
    thesis's flow: with fusion, agent 1 learns the target through agent 0, the next test)."""
    none = EstimationConfig(fusion="none")
    env = uav_pursuit_env.parallel_env(topology=topo.thesis_chain_3(), obs_mode=mode, estimation=none)
    env2 = uav_pursuit_env.parallel_env(topology=topo.thesis_chain_3(), obs_mode=mode, estimation=none)
    for e in (env, env2):
        e.reset(seed=11)
    env2.world.chasers[0, 2, :3] += 30.0
    env2.world.target[0, :3] += 50.0
    rng = np.random.default_rng(0)
    for _ in range(20):
        actions = random_actions(env, rng)
        o1, *_ = env.step(actions)
        o2, *_ = env2.step(actions)
    np.testing.assert_array_equal(o1["chaser_1"], o2["chaser_1"])


def test_fused_target_estimates_flow_along_the_graph_only():
    """Estimate mode with fusion: agent 1 (hears agent 0, pinned) holds a target estimate that moves with
    the target; agent 2's position, which nobody hears, still reaches no one."""
    env = uav_pursuit_env.parallel_env(topology=topo.thesis_chain_3(), obs_mode="estimate")
    env2 = uav_pursuit_env.parallel_env(topology=topo.thesis_chain_3(), obs_mode="estimate")
    env3 = uav_pursuit_env.parallel_env(topology=topo.thesis_chain_3(), obs_mode="estimate")
    for e in (env, env2, env3):
        e.reset(seed=11)
    env2.world.target[0, :3] += 50.0
    env3.world.chasers[0, 2, :3] += 30.0
    rng = np.random.default_rng(0)
    for _ in range(20):
        actions = random_actions(env, rng)
        o1, *_ = env.step(actions)
        o2, *_ = env2.step(actions)
        o3, *_ = env3.step(actions)
    T = env.world.layout.target
    block = slice(env.world.layout.target_start + T.start("mask"), env.world.layout.target_start + T.start("mask") + 1)
    assert o1["chaser_1"][block] == 1.0  # it holds a (fused) target estimate
    assert not np.array_equal(o1["chaser_1"], o2["chaser_1"])
    np.testing.assert_array_equal(o1["chaser_1"], o3["chaser_1"])


def test_bad_inputs_raise_clear_errors():
    env = uav_pursuit_env.parallel_env()
    env.reset(seed=0)
    dim = env.action_space("chaser_0").shape[0]
    good = {a: np.zeros(dim, np.float32) for a in env.agents}
    with pytest.raises(ValueError, match="missing \\['chaser_2'\\]"):
        env.step({a: good[a] for a in ["chaser_0", "chaser_1"]})
    with pytest.raises(ValueError, match="unexpected \\['chaser_9'\\]"):
        env.step({**good, "chaser_9": np.zeros(dim)})
    with pytest.raises(ValueError, match=f"shape \\({dim},\\)"):
        env.step({**good, "chaser_0": np.zeros(dim + 1)})
    with pytest.raises(TypeError, match="numeric"):
        env.step({**good, "chaser_0": np.array(["a", "b", "c"])})
    for bad in (np.nan, np.inf, -np.inf):
        with pytest.raises(ValueError, match="finite"):
            env.step({**good, "chaser_1": np.r_[0.0, bad, np.zeros(dim - 2)]})
    with pytest.raises(TypeError, match="dict"):
        env.step([np.zeros(dim)] * 3)
    state_before = env.state().copy()
    obs, *_ = env.step(good)  # still usable after rejected steps; nothing was advanced
    assert env.world.steps[0] == 1
    assert not np.array_equal(state_before, env.state())
    with pytest.raises(ValueError, match="unknown scenario"):
        uav_pursuit_env.parallel_env("nope")
    with pytest.raises(ValueError, match="obs_mode"):
        uav_pursuit_env.parallel_env(obs_mode="psychic")
    with pytest.raises(ValueError, match="agent 2 is not reachable"):
        uav_pursuit_env.parallel_env(topology=topo.Topology(np.array([[0, 0, 0], [1, 0, 0], [0, 0, 0]]), np.array([1, 0, 0])))
    with pytest.raises(TypeError, match="got an unexpected keyword argument .not_a_field."):
        uav_pursuit_env.parallel_env(not_a_field=1)


def test_rejected_step_leaves_state_unchanged():
    env = uav_pursuit_env.parallel_env(obs_mode="measurement")
    A = env.action_space("chaser_0").shape[0]
    env.reset(seed=0)
    snapshot = (env.world.chasers.copy(), env.world.target.copy(), env.world.steps.copy(), env.state().copy())
    drawn = env.world.episode_seeds.drawn
    with pytest.raises(ValueError):
        env.step({"chaser_0": np.zeros(A), "chaser_1": np.zeros(A), "chaser_2": np.r_[0, np.nan, np.zeros(A - 2)]})
    np.testing.assert_array_equal(snapshot[0], env.world.chasers)
    np.testing.assert_array_equal(snapshot[1], env.world.target)
    np.testing.assert_array_equal(snapshot[2], env.world.steps)
    assert env.world.episode_seeds.drawn == drawn


def test_out_of_range_actions_are_clipped_and_flagged():
    env = uav_pursuit_env.parallel_env()
    A = env.action_space("chaser_0").shape[0]
    env.reset(seed=0)
    _, _, _, _, info = env.step({"chaser_0": np.r_[2.0, np.zeros(A - 1)], "chaser_1": np.zeros(A), "chaser_2": np.zeros(A)})
    assert info["chaser_0"]["action_clipped"] and not info["chaser_1"]["action_clipped"]


def test_huge_finite_actions_are_clipped_without_a_warning():
    env = uav_pursuit_env.parallel_env()
    A = env.action_space("chaser_0").shape[0]
    env.reset(seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # e.g. an overflow in checking them
        _, _, _, _, info = env.step({a: np.full(A, 1e308) for a in env.agents})
    assert all(i["action_clipped"] for i in info.values())


def test_step_after_episode_end_raises():
    env = uav_pursuit_env.parallel_env(max_steps=3)
    A = env.action_space("chaser_0").shape[0]
    env.reset(seed=0)
    for _ in range(3):
        _, _, _, trunc, _ = env.step({a: np.zeros(A) for a in env.agents})
    assert all(trunc.values()) and env.agents == []
    with pytest.raises(RuntimeError, match="reset"):
        env.step({a: np.zeros(A) for a in env.possible_agents})


def test_messages_travel_along_links_only():
    env = uav_pursuit_env.parallel_env(topology=topo.thesis_chain_3(), message_dim=2, obs_mode="truth")
    env.reset(seed=0)
    lay = env.layout
    actions = {a: np.zeros(5, np.float32) for a in env.agents}
    actions["chaser_0"][3:] = [0.5, -0.25]
    actions["chaser_2"][3:] = [0.9, 0.9]
    obs, *_ = env.step(actions)
    _, _, nb1 = lay.split(obs["chaser_1"])
    np.testing.assert_allclose(nb1[0, 10:], [0.5, -0.25])  # agent 1 hears agent 0 (slot 0)
    np.testing.assert_array_equal(nb1[1], 0.0)  # agent 1 does not hear agent 2
    _, _, nb0 = lay.split(obs["chaser_0"])
    np.testing.assert_array_equal(nb0, 0.0)  # agent 0 hears nobody


def test_switching_topology_changes_masks_in_time():
    env = uav_pursuit_env.parallel_env(topology=topo.thesis_switching_3(), obs_mode="truth", max_steps=400)
    A = env.action_space("chaser_0").shape[0]
    env.reset(seed=0)
    masks = []
    for k in range(320):
        obs, _, _, _, info = env.step({a: np.zeros(A) for a in env.agents})
        masks.append(info["chaser_1"]["adjacency"].copy())
    # G1 for t < 5 s, G2 on [5, 10), G3 on [10, 15): the adjacency in infos follows the schedule
    np.testing.assert_array_equal(masks[50], topo.thesis_switching_3().at(2.55).adjacency)
    np.testing.assert_array_equal(masks[150], topo.thesis_switching_3().at(7.55).adjacency)
    np.testing.assert_array_equal(masks[250], topo.thesis_switching_3().at(12.55).adjacency)


@pytest.mark.parametrize("terminal_charge", [True, False])
def test_a_crash_is_charged_the_remaining_steps_at_its_distance(terminal_charge):
    from uav_pursuit_env.scenarios import RewardConfig
    from uav_pursuit_env.sim.state import GAMMA, Z
    from uav_pursuit_env.scenarios import make_scenario
    from uav_pursuit_env.world import PursuitWorld

    sc = make_scenario("cooperative", obs_mode="truth", reward=RewardConfig(terminal_charge=terminal_charge))
    world = PursuitWorld(sc, batch_size=2)
    world.seed(0)
    world.reset()
    world.chasers[0, 1, Z], world.chasers[0, 1, GAMMA] = 0.05, -0.5  # diving, 5 cm above the ground
    actions = np.zeros((2, world.n, world.action_dim))
    actions[:, :, 1] = -1.0  # full dive
    _, reward, terminated, truncated, info = world.step(actions)
    assert terminated.tolist() == [True, False] and info.crashed[0, 1]
    remaining = sc.max_steps - 1
    d = info.distance_to_slot / sc.reward.distance_scale
    charge = remaining * d[0] if terminal_charge else 0.0
    np.testing.assert_allclose(reward[0], -d[0] - charge - sc.reward.ground_penalty * info.crashed[0], rtol=1e-12)
    np.testing.assert_allclose(reward[1], -d[1], rtol=1e-12)  # the other episode flies on, uncharged
    if terminal_charge:  # crashing now never costs less than flying the rest of the episode at this distance
        assert reward[0, 1] <= -(remaining + 1) * d[0, 1]
