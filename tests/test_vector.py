"""The vector envs: agents flattened into sub-envs, auto-reset, SB3 and Gymnasium contracts."""

import subprocess
import sys

import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

from uav_pursuit_env.envs.parallel import PursuitParallelEnv
from uav_pursuit_env.sim.observations import POSITION_SCALE
from uav_pursuit_env.envs.vector import PursuitGymVectorEnv, PursuitVecEnv

A = PursuitParallelEnv("cooperative").action_space("chaser_0").shape[0]  # the default task's: 3 commands
TIME = 14  # index of the elapsed-fraction entry of the observation (ObservationLayout's self block)
Z = 2  # altitude / L


@pytest.mark.parametrize("mode, ground", [("truth", None), ("measurement", None), ("measurement", 142.0)])
def test_one_episode_batch_matches_parallel_env_step_for_step(mode, ground):
    overrides = dict(obs_mode=mode, max_steps=7, ground_altitude=ground)
    par = PursuitParallelEnv("cooperative", **overrides)
    vec = PursuitVecEnv("cooperative", num_episodes=1, seed=11, **overrides)
    agents = par.possible_agents
    width = par.action_space(agents[0]).shape[0]  # measurement mode: the estimate message too
    par_obs, _ = par.reset(seed=11)
    vec_obs = vec.reset()
    rng = np.random.default_rng(0)
    endings = []
    for _ in range(30):
        np.testing.assert_array_equal(vec_obs, np.stack([par_obs[a] for a in agents]).astype(np.float32))
        actions = rng.uniform(-1.2, 1.2, (len(agents), width)).astype(np.float32)
        par_obs, rewards, terms, truncs, _ = par.step(dict(zip(agents, actions)))
        vec_obs, vec_rewards, dones, infos = vec.step(actions)
        np.testing.assert_array_equal(vec_rewards, np.array([rewards[a] for a in agents], dtype=np.float32))
        ended = terms[agents[0]] or truncs[agents[0]]
        np.testing.assert_array_equal(dones, [ended] * len(agents))
        if ended:
            endings.append("terminated" if terms[agents[0]] else "truncated")
            for i, a in enumerate(agents):
                np.testing.assert_array_equal(infos[i]["terminal_observation"], par_obs[a].astype(np.float32))
                assert infos[i]["TimeLimit.truncated"] == (truncs[a] and not terms[a])
            par_obs, _ = par.reset()  # no seed: the generator runs on, as in the vector env's auto-reset
        else:
            assert all("terminal_observation" not in info for info in infos)
    assert len(endings) >= 3  # crossed several auto-reset boundaries
    if ground is not None:
        assert "terminated" in endings  # some chaser started below 142 m or flew into it (3 episodes in 4 do)


def test_batch_of_64_auto_resets_exactly_the_finished_episodes():
    B, T = 64, 30
    venv = PursuitVecEnv("cooperative", num_episodes=B, seed=5, obs_mode="truth", max_steps=T,
                         ground_altitude=130.0, collision_radius=None)
    N = venv.n_agents
    assert venv.num_envs == B * N and venv.num_episodes == B
    D = venv.observation_space.shape[0]
    obs = venv.reset()
    assert obs.shape == (B * N, D) and obs.dtype == np.float32
    assert np.all(obs[:, TIME] == 0)
    rng = np.random.default_rng(1)
    length = np.zeros(B, dtype=int)
    ret = np.zeros(B * N)
    seen = {"terminated": 0, "truncated": 0}
    for _ in range(2 * T + 5):
        obs, rewards, dones, infos = venv.step(rng.uniform(-1, 1, (B * N, A)).astype(np.float32))
        assert obs.shape == (B * N, D) and obs.dtype == np.float32 and venv.observation_space.contains(obs[0])
        assert rewards.shape == (B * N,) and rewards.dtype == np.float32
        assert dones.shape == (B * N,) and dones.dtype == bool and len(infos) == B * N
        length += 1
        ret += rewards
        per_episode = dones.reshape(B, N)
        assert np.all(per_episode.all(axis=1) == per_episode.any(axis=1))  # agents of an episode end together
        has_terminal = np.array(["terminal_observation" in info for info in infos])
        np.testing.assert_array_equal(has_terminal, dones)
        for b in np.flatnonzero(per_episode[:, 0]):
            rows = range(b * N, (b + 1) * N)
            final = np.stack([infos[k]["terminal_observation"] for k in rows])
            crashed = bool(np.any(final[:, Z] * POSITION_SCALE < 130.0))
            seen["terminated" if crashed else "truncated"] += 1
            for k in rows:
                assert infos[k]["episode"]["l"] == length[b]
                assert infos[k]["TimeLimit.truncated"] == (not crashed)
                np.testing.assert_allclose(infos[k]["episode"]["r"], ret[k], rtol=1e-5)
            if not crashed:
                assert length[b] == T
            assert np.all(final[:, TIME] == np.float32(length[b] / T))
            assert np.all(obs[list(rows), TIME] == 0)  # the returned observation starts the new episode
            length[b] = 0
            ret[list(rows)] = 0.0
        assert np.all(obs[:, TIME] == (length / T).astype(np.float32).repeat(N))
    assert seen["terminated"] > 0 and seen["truncated"] > 0


def test_same_seed_same_batch_bit_for_bit():
    def rollout(seed, reseed=None):
        venv = PursuitVecEnv("cooperative", num_episodes=8, seed=seed, max_steps=12)
        if reseed is not None:
            venv.reset()
            venv.step(np.zeros((venv.num_envs, A)))
            assert venv.seed(reseed) == [reseed + k // venv.n_agents for k in range(venv.num_envs)]
        out = [venv.reset()]
        rng = np.random.default_rng(2)
        for _ in range(30):  # two auto-resets of every episode
            obs, rewards, _, infos = venv.step(rng.uniform(-1, 1, (venv.num_envs, A)))
            out += [obs, rewards] + [info["terminal_observation"] for info in infos if info]
        return out

    first, again, reseeded, other = rollout(3), rollout(3), rollout(None, reseed=3), rollout(4)
    for a, b, c in zip(first, again, reseeded):
        np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(a, c)
    assert not np.array_equal(first[0], other[0])


def test_sb3_wrappers_and_attribute_api():
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    base = PursuitVecEnv("cooperative", num_episodes=4, seed=0, max_steps=10)
    assert base.get_attr("render_mode") == [None] * base.num_envs and base.has_attr("scenario")
    assert base.get_attr("num_episodes", indices=[0, 5]) == [4, 4]
    assert base.env_is_wrapped(VecMonitor) == [False] * base.num_envs
    venv = VecMonitor(VecNormalize(base))
    obs = venv.reset()
    assert obs.shape == (base.num_envs, base.observation_space.shape[0])
    for _ in range(10):
        obs, rewards, dones, infos = venv.step(np.zeros((base.num_envs, A), dtype=np.float32))
    assert dones.all() and all(info["episode"]["l"] == 10 for info in infos)
    raw = base.world.observe().reshape(base.num_envs, -1)
    assert not np.allclose(obs, raw)  # VecNormalize normalised the observations
    with pytest.raises(ValueError, match="all sub-envs"):
        base.set_attr("render_mode", None, indices=[0])
    with pytest.raises(RuntimeError, match="step_async"):
        base.step_wait()


def test_ppo_learns_for_a_thousand_steps():
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    torch.set_num_threads(1)
    venv = VecNormalize(PursuitVecEnv("cooperative", num_episodes=2, seed=0, max_steps=50))
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(1000)
    assert model.num_timesteps >= 1000
    # the env's own "episode" infos feed SB3's statistics without a Monitor
    assert len(model.ep_info_buffer) > 0 and all(ep["l"] == 50 for ep in model.ep_info_buffer)


def test_gymnasium_next_step_autoreset():
    from gymnasium.wrappers.vector import NormalizeObservation, RecordEpisodeStatistics

    T = 5
    env = PursuitGymVectorEnv("cooperative", num_episodes=3, max_steps=T)
    assert env.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
    n, D = env.num_envs, env.single_observation_space.shape[0]
    assert n == 3 * env.n_agents and env.observation_space.shape == (n, D) and env.action_space.shape == (n, A)
    obs, infos = env.reset(seed=0)
    assert obs.shape == (n, D) and obs.dtype == np.float32 and infos == {}
    assert env.observation_space.contains(obs)
    for step in range(1, T + 1):
        obs, rewards, terms, truncs, infos = env.step(env.action_space.sample())
        assert rewards.shape == (n,) and terms.dtype == bool and truncs.dtype == bool
        assert truncs.all() == (step == T) and not terms.any()
    assert np.all(obs[:, TIME] == 1.0)  # the last observation of the ending episodes
    obs, rewards, terms, truncs, _ = env.step(np.full((n, A), np.float32(0.3)))  # the reset step
    assert np.all(obs[:, TIME] == 0) and np.all(rewards == 0) and not terms.any() and not truncs.any()
    obs, rewards, *_ = env.step(np.zeros((n, A)))
    assert np.all(obs[:, TIME] == np.float32(1 / T)) and np.all(rewards < 0)

    wrapped = RecordEpisodeStatistics(NormalizeObservation(PursuitGymVectorEnv("cooperative", num_episodes=2, max_steps=T)))
    wrapped.reset(seed=1)
    for _ in range(T):
        *_, infos = wrapped.step(np.zeros((wrapped.num_envs, A)))
    assert infos["_episode"].all() and np.all(infos["episode"]["l"] == T)


def test_gymnasium_reset_takes_one_seed_per_episode_as_gymnasiums_vector_envs_do():
    """``reset(seed=[...])`` seeds each episode with its own entry; ``seed=s`` is ``[s, s + 1, ...]``."""
    listed = PursuitGymVectorEnv("cooperative", num_episodes=3, obs_mode="truth").reset(seed=[7, 8, 9])[0]
    counted = PursuitGymVectorEnv("cooperative", num_episodes=3, obs_mode="truth").reset(seed=7)[0]
    alone = PursuitGymVectorEnv("cooperative", num_episodes=1, obs_mode="truth").reset(seed=9)[0]
    assert np.array_equal(listed, counted) and np.array_equal(listed[6:], alone)
    as_array = PursuitGymVectorEnv("cooperative", num_episodes=3, obs_mode="truth").reset(seed=np.array([7, 8, 9]))[0]
    assert np.array_equal(as_array, listed)
    with pytest.raises(ValueError, match="one per episode"):  # one per sub-env is not one per episode
        PursuitGymVectorEnv("cooperative", num_episodes=3, obs_mode="truth").reset(seed=list(range(9)))


def test_gymnasium_same_step_matches_the_sb3_view():
    T = 6
    gym_env = PursuitGymVectorEnv("cooperative", num_episodes=4, autoreset_mode="SameStep", max_steps=T)
    sb3_env = PursuitVecEnv("cooperative", num_episodes=4, seed=9, max_steps=T)
    assert gym_env.metadata["autoreset_mode"] is AutoresetMode.SAME_STEP
    obs, _ = gym_env.reset(seed=9)
    np.testing.assert_array_equal(obs, sb3_env.reset())
    rng = np.random.default_rng(3)
    for step in range(1, 2 * T + 1):
        actions = rng.uniform(-1, 1, (gym_env.num_envs, A))
        obs, rewards, terms, truncs, infos = gym_env.step(actions)
        sb3_obs, sb3_rewards, dones, sb3_infos = sb3_env.step(actions)
        np.testing.assert_array_equal(obs, sb3_obs)
        np.testing.assert_array_equal(rewards.astype(np.float32), sb3_rewards)
        np.testing.assert_array_equal(terms | truncs, dones)
        if step % T == 0:
            assert infos["_final_obs"].all() and np.all(obs[:, TIME] == 0)
            for k in range(gym_env.num_envs):
                np.testing.assert_array_equal(infos["final_obs"][k], sb3_infos[k]["terminal_observation"])
        else:
            assert "final_obs" not in infos


@pytest.mark.parametrize("make", [lambda: PursuitVecEnv(num_episodes=2), lambda: PursuitGymVectorEnv(num_episodes=2)])
def test_bad_actions_raise(make):
    env = make()
    env.reset()
    n = env.num_envs
    step = env.step
    with pytest.raises(ValueError, match=rf"actions must have shape \(6, {A}\).*got \(6, 4\)"):
        step(np.zeros((n, 4)))
    with pytest.raises(ValueError, match=rf"actions must have shape \(6, {A}\).*got \({6 * A},\)"):
        step(np.zeros(n * A))
    bad = np.zeros((n, A))
    bad[4, 1] = np.nan
    with pytest.raises(ValueError, match=rf"actions must be finite.*\[4\].*\(6, {A}\)"):
        step(bad)
    bad[4, 1] = np.inf
    with pytest.raises(ValueError, match="actions must be finite"):
        step(bad)
    with pytest.raises(TypeError, match="actions"):
        step("go")
    with pytest.raises(ValueError, match="actions"):
        step([[0.0, 0.0, 0.0], [0.0]])


@pytest.mark.parametrize("num_episodes", [0, -2, 1.5, True, "4"])
@pytest.mark.parametrize("cls", [PursuitVecEnv, PursuitGymVectorEnv])
def test_bad_num_episodes_raise(cls, num_episodes):
    with pytest.raises(ValueError, match="num_episodes"):
        cls("cooperative", num_episodes=num_episodes)


def test_bad_constructor_arguments_raise():
    with pytest.raises(ValueError, match="autoreset_mode"):
        PursuitGymVectorEnv(autoreset_mode=AutoresetMode.DISABLED)
    with pytest.raises(TypeError, match="got an unexpected keyword argument 'max_stpes'"):
        PursuitVecEnv(num_episodes=2, max_stpes=3)
    env = PursuitGymVectorEnv()
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros((env.num_envs, A)))
    with pytest.raises(ValueError, match="options"):
        env.reset(options={"reset_mask": np.ones(env.num_envs, bool)})


def test_package_imports_without_sb3_and_gym_view_works_without_it():
    code = """
import sys
import uav_pursuit_env
assert "stable_baselines3" not in sys.modules and "uav_pursuit_env.envs.vector" not in sys.modules
sys.modules["stable_baselines3"] = None  # as if not installed
from uav_pursuit_env.envs.vector import PursuitGymVectorEnv, PursuitVecEnv
env = PursuitGymVectorEnv(num_episodes=2)
env.reset(seed=0)
env.step(env.action_space.sample())
try:
    PursuitVecEnv(num_episodes=2)
except ImportError as exc:
    assert "stable-baselines3" in str(exc)
else:
    raise AssertionError("PursuitVecEnv built without SB3")
"""
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)
