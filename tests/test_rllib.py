"""RLlib on a local Ray instance: ``train.py --backend rllib`` runs one short PPO iteration, checkpoints,
and its policy restores, acts and enters the common evaluation table."""

import json

import numpy as np
import pytest

pytest.importorskip("ray.rllib", reason="the ray extra is not installed")
pytestmark = pytest.mark.usefixtures("training_threads")  # conftest: their results must not depend on the load

import train
import uav_pursuit_env
from baselines.episodes import TEST_SEED
from baselines.evaluate import evaluate_many, load
from baselines.features import egocentric_features, feature_size
from baselines.learners.rllib import CONFIG_FILE, LearnerView, RLlibPolicy
from baselines.shaping import potential
from pettingzoo.test import parallel_api_test
from uav_pursuit_env.scenarios import make_scenario
from uav_pursuit_env.sim.observations import ObservationLayout
from uav_pursuit_env.world import PursuitWorld

ENV = {"obs_mode": "measurement", "max_steps": 100}


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    import ray

    logdir = tmp_path_factory.mktemp("rllib")
    results = train.main(["--backend", "rllib", "--obs-mode", "measurement", "--max-steps", "100",
                          "--timesteps", "2400", "--checkpoint-freq", "600", "--num-env-runners", "1",
                          "--eval-episodes", "3", "--hp", "train_batch_size=400", "--hp", "minibatch_size=200",
                          "--hp", "num_epochs=1", "--logdir", str(logdir), "--no-progress-bar"])
    ray.shutdown()
    return logdir, results


def test_train_py_rllib_trains_checkpoints_and_evaluates(trained):
    logdir, results = trained
    history = json.loads((logdir / "history.json").read_text())["history"]
    assert history[-1]["env_steps"] >= 800 and len(history) == 2 and np.isfinite(history[-1]["episode_return_mean"])
    assert (logdir / "checkpoint").is_dir() and list((logdir / "checkpoints").glob("step_*"))
    assert [p["name"] for p in results["policies"]] == ["random", "scripted", "RLlib PPO"]
    assert results["backend"] == "rllib" and (logdir / "results.md").is_file()
    assert all(p["settings"]["max_steps"] == 100 and p["settings"]["episodes"] == 3 for p in results["policies"])


def test_restored_policy_acts_like_every_policy(trained):
    logdir, results = trained
    policy = RLlibPolicy.from_checkpoint(logdir / "checkpoint")
    assert policy.overrides == ENV
    env = uav_pursuit_env.parallel_env("cooperative", **ENV)
    obs, _ = env.reset(seed=TEST_SEED)
    total = 0.0
    while env.agents:
        actions = policy.act(obs)
        assert all(a.shape == env.action_space(k).shape and np.all(np.abs(a) <= 1) for k, a in actions.items())
        obs, rewards, *_ = env.step(actions)
        total += sum(rewards.values())
    assert np.isfinite(total)
    # deterministic, and act() is act_batch() of one episode
    batch = policy.act_batch(np.stack([obs[a] for a in policy.agents])[None])[0]
    assert all(np.array_equal(batch[i], policy.act(obs)[a]) for i, a in enumerate(policy.agents))
    # the evaluation table of the run is reproduced from the checkpoint alone
    again, = evaluate_many([str(logdir / "checkpoint")], "cooperative", 3, TEST_SEED)
    recorded = results["policies"][2]["summary"]
    assert again.summary()["return"][0] == pytest.approx(recorded["return"]["mean"], rel=1e-6)


def test_checkpoint_for_another_layout_is_refused(trained):
    logdir, _ = trained
    with pytest.raises(ValueError, match="observation layout"):
        load(str(logdir / "checkpoint"), "cooperative", n_chasers=4)


def test_not_a_checkpoint(tmp_path):
    with pytest.raises(ValueError, match="not a uav_pursuit_env RLlib checkpoint"):
        RLlibPolicy.from_checkpoint(tmp_path)


def test_the_learner_view_gives_the_sb3_paths_features_and_shaping():
    """What RLlib's module learns from: the egocentric features of the SB3 path, and the env's
    reward plus gamma Phi(d') - Phi(d) of the true distances (Phi(d') = 0 where terminated)."""
    env = uav_pursuit_env.parallel_env("cooperative", **ENV)
    layout = ObservationLayout.for_scenario(env.unwrapped.scenario)
    view = LearnerView(uav_pursuit_env.parallel_env("cooperative", **ENV), gamma=0.9, shaping_scale=2.0)
    raw, infos = env.reset(seed=3)
    seen, _ = view.reset(seed=3)
    assert view.observation_space("chaser_0").shape == (feature_size(layout),)
    assert np.allclose(seen["chaser_1"], egocentric_features(raw["chaser_1"][None], layout)[0], atol=1e-6)
    actions = {a: np.full(env.action_space(a).shape, 0.3, np.float32) for a in env.agents}
    _, rewards, terminated, _, after = env.step(actions)
    _, shaped, _, _, _ = view.step(actions)
    for a in rewards:
        phi, phi_next = (potential(i[a]["distance_to_slot"], 2.0) for i in (infos, after))
        assert shaped[a] == pytest.approx(rewards[a] + 0.9 * phi_next - phi, rel=1e-12)
    unshaped = LearnerView(uav_pursuit_env.parallel_env("cooperative", **ENV), shaping="none")
    unshaped.reset(seed=3)
    assert unshaped.step(actions)[1] == rewards
    parallel_api_test(LearnerView(uav_pursuit_env.parallel_env("cooperative", **ENV)), num_cycles=20)


def test_the_restored_policy_reads_what_training_fed_the_module(trained):
    """The policy's network input of the world's float64 observations is the LearnerView's of the
    ParallelEnv's float32 ones, bit for bit."""
    logdir, _ = trained
    policy = RLlibPolicy.from_checkpoint(logdir / "checkpoint")
    view = LearnerView(uav_pursuit_env.parallel_env("cooperative", **ENV))
    seen, _ = view.reset(seed=TEST_SEED)
    world = PursuitWorld(make_scenario("cooperative", **ENV), 1)
    world.seed(TEST_SEED)
    fed = policy.network_input(world.reset()[0])
    assert np.array_equal(fed, np.stack([seen[a] for a in policy.agents]))


def test_a_checkpoint_of_the_raw_observation_is_refused(trained, tmp_path):
    logdir, _ = trained
    saved = json.loads((logdir / "checkpoint" / CONFIG_FILE).read_text())
    del saved["network_input"]
    (tmp_path / CONFIG_FILE).write_text(json.dumps(saved))
    with pytest.raises(ValueError, match="raw observation"):
        RLlibPolicy.from_checkpoint(tmp_path)


def test_a_game_with_the_target_as_agent_is_refused_before_ray_starts():
    with pytest.raises(SystemExit):
        train.main(["--backend", "rllib", "--scenario", "pursuit_evasion", "--timesteps", "600", "--no-progress-bar"])
