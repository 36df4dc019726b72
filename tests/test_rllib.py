"""RLlib on a local Ray instance: one short PPO iteration trains, checkpoints, restores and acts."""

import numpy as np
import pytest

pytest.importorskip("ray.rllib", reason="the ray extra is not installed")

import uav_pursuit_env  # noqa: E402
from baselines.rllib import RLlibPolicy, train_rllib  # noqa: E402


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    import ray

    out = tmp_path_factory.mktemp("rllib")
    summary = train_rllib("cooperative", {"obs_mode": "measurement", "max_steps": 100}, timesteps=400, logdir=out,
                          num_cpus=2, progress=False, train_batch_size=400, minibatch_size=200, num_epochs=1)
    ray.shutdown()
    return summary


def test_one_iteration_trains_and_checkpoints(trained):
    assert trained["history"][-1]["env_steps"] >= 400
    assert np.isfinite(trained["history"][-1]["episode_return_mean"])


def test_restored_policy_acts_like_every_policy(trained):
    policy = RLlibPolicy.from_checkpoint(trained["checkpoint"])
    env = uav_pursuit_env.parallel_env("cooperative", obs_mode="measurement", max_steps=100)
    obs, _ = env.reset(seed=10_000)
    total = 0.0
    while env.agents:
        actions = policy.act(obs)
        assert all(a.shape == env.action_space(k).shape and np.all(np.abs(a) <= 1) for k, a in actions.items())
        obs, rewards, *_ = env.step(actions)
        total += sum(rewards.values())
    assert np.isfinite(total)
    # deterministic: the same observations give the same actions
    again = policy.act(obs)
    assert all(np.array_equal(again[k], policy.act(obs)[k]) for k in again)


def test_not_a_checkpoint(tmp_path):
    with pytest.raises(ValueError, match="not a uav_pursuit_env RLlib checkpoint"):
        RLlibPolicy.from_checkpoint(tmp_path)
