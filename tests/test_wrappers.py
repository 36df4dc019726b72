"""Residual RL as wrappers: one composition (ResidualController) on the PettingZoo env, the SB3
vector env and the Gymnasium vector env, equal to composing on the world directly."""

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

import uav_pursuit_env
from uav_pursuit_env.control.scripted import ScriptedPolicy
from uav_pursuit_env.envs.vector import PursuitGymVectorEnv, PursuitVecEnv
from uav_pursuit_env.envs.wrappers import (
    ResidualController,
    ResidualGymVectorEnv,
    ResidualParallelEnv,
    ResidualVecEnv,
)
from uav_pursuit_env.scenarios import make_scenario
from uav_pursuit_env.world import PursuitWorld

SETTINGS = dict(obs_mode="measurement", max_steps=60)


def world_trace(residuals, B, seed):
    """Observations of a world whose actions are composed by a ResidualController."""
    sc = make_scenario("cooperative", **SETTINGS)
    world = PursuitWorld(sc, B)
    world.seed(seed)
    control = ResidualController(sc, 0.25)
    obs = world.reset()
    trace = [obs]
    for a in residuals:
        applied, _ = control.compose(obs, a)
        obs, *_ = world.step(applied)
        trace.append(obs)
    return trace


def test_zero_residual_flies_the_scripted_policy():
    env = ResidualParallelEnv(uav_pursuit_env.parallel_env(**SETTINGS))
    ref_env = uav_pursuit_env.parallel_env(**SETTINGS)
    policy = ScriptedPolicy(ref_env)
    obs, _ = env.reset(seed=2)
    ref_obs, _ = ref_env.reset(seed=2)
    for _ in range(30):
        obs, *_ = env.step({a: np.zeros(env.action_space(a).shape) for a in env.agents})
        ref_obs, *_ = ref_env.step(policy.act(ref_obs))
        for a in obs:
            np.testing.assert_allclose(obs[a], ref_obs[a], rtol=1e-6, atol=1e-6)  # the policy's float32 actions


def test_the_wrappers_equal_the_world_level_composition():
    rng = np.random.default_rng(0)
    B, steps = 2, 40
    A = make_scenario("cooperative", **SETTINGS).message_dim + 3
    residuals = rng.uniform(-1.2, 1.2, (steps, B, 3, A))
    expected = world_trace(residuals, B, seed=5)
    venv = ResidualVecEnv(PursuitVecEnv("cooperative", num_episodes=B, seed=5, **SETTINGS))
    got = [venv.reset()]
    for a in residuals:
        got.append(venv.step(a.reshape(B * 3, A))[0])
    for g, e in zip(got, expected):
        np.testing.assert_allclose(g, e.reshape(B * 3, -1).astype(np.float32), rtol=0, atol=0)
    genv = ResidualGymVectorEnv(PursuitGymVectorEnv("cooperative", num_episodes=B, **SETTINGS))
    got, _ = genv.reset(seed=5)
    np.testing.assert_array_equal(got, expected[0].reshape(B * 3, -1).astype(np.float32))
    for a, e in zip(residuals, expected[1:]):
        got, *_ = genv.step(a.reshape(B * 3, A))
        np.testing.assert_array_equal(got, e.reshape(B * 3, -1).astype(np.float32))


def test_action_clipped_refers_to_the_residual():
    env = ResidualParallelEnv(uav_pursuit_env.parallel_env(**SETTINGS))
    env.reset(seed=0)
    actions = {a: np.zeros(env.action_space(a).shape) for a in env.agents}
    actions["chaser_1"][0] = 3.0
    _, _, _, _, infos = env.step(actions)
    assert infos["chaser_1"]["action_clipped"] and not infos["chaser_0"]["action_clipped"]


def test_residual_parallel_env_passes_the_pettingzoo_api_test():
    parallel_api_test(ResidualParallelEnv(uav_pursuit_env.parallel_env(**SETTINGS)), num_cycles=100)


def test_bad_input():
    with pytest.raises(TypeError, match="PursuitParallelEnv"):
        ResidualParallelEnv(object())
    with pytest.raises(TypeError, match="PursuitVecEnv"):
        ResidualVecEnv(object())
    with pytest.raises(ValueError, match="residual scale"):
        ResidualController(make_scenario("cooperative"), scale=0.0)
    venv = ResidualVecEnv(PursuitVecEnv("cooperative", num_episodes=1))
    venv.reset()
    with pytest.raises(ValueError, match="actions must be finite"):
        venv.step(np.full((3, venv.action_space.shape[0]), np.nan))
    env = ResidualParallelEnv(uav_pursuit_env.parallel_env(**SETTINGS))
    env.reset(seed=0)
    with pytest.raises(ValueError, match="missing"):
        env.step({"chaser_0": np.zeros(env.action_space("chaser_0").shape)})
