"""RL baselines: train.py end to end, saving and loading, the evaluation table, learning checks, bad input."""

import json
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
torch = pytest.importorskip("torch")
pytestmark = pytest.mark.usefixtures("training_threads")  # conftest: their results must not depend on the load
ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # train.py and baselines/ live at the repository root, not in the wheel
    sys.path.insert(0, str(ROOT))

import train
import uav_pursuit_env
from uav_pursuit_env.envs.wrappers import ResidualController
from baselines import rundir
from baselines.episodes import TEST_SEED, evaluate
from baselines.evaluate import RandomPolicy, format_table, ranking
from baselines.evaluate import main as evaluate_main
from baselines.features import egocentric_features
from baselines.learners import sb3
from uav_pursuit_env.sim.state import CHI
from uav_pursuit_env.control.config import ControllerConfig
from uav_pursuit_env.control.scripted import MESSAGE_DIM, ScriptedPolicy
from uav_pursuit_env.scenarios import make_scenario
from uav_pursuit_env.world import PursuitWorld
from uav_pursuit_env.sim.observations import ObservationLayout

FAST = ["--no-progress-bar", "--val-episodes", "2", "--eval-episodes", "4", "--hp", "n_steps=64", "--hp", "batch_size=192"]
TINY = {"obs_mode": "truth", "max_steps": 50}
SMALL_HP = {
    "ppo": {"n_steps": 64, "batch_size": 96, "n_epochs": 2},
    "sac": {"buffer_size": 2_000, "learning_starts": 100, "batch_size": 64, "gradient_steps": 1},
}


def observations(scenario, episodes=3, steps=20, seed=3):
    """Real observations (B, N, D) from a few steps of the scripted policy (on Eq. 4.7's feedforward,
    which needs no broadcast channel: the tiny models' task has none)."""
    world = PursuitWorld(scenario, episodes)
    world.seed(seed)
    obs = world.reset()
    policy = ScriptedPolicy(scenario, controller=ControllerConfig(feedforward="thesis"))
    for _ in range(steps):
        obs = world.step(policy.act_batch(obs))[0]
    return obs


def tiny_model(algo="ppo", overrides=TINY, timesteps=600):
    config = sb3.make_config(algo, "cooperative", overrides, SMALL_HP[algo])
    venv = sb3.normalize(sb3.make_vec_env("cooperative", 2, 0, **overrides), 0.99)
    model = sb3.build_model(algo, venv, SMALL_HP[algo], seed=0)
    model.learn(timesteps)
    return model, config, venv


@pytest.fixture(scope="module")
def truth_model(tmp_path_factory):
    model, config, _ = tiny_model()
    return sb3.save_policy(model, tmp_path_factory.mktemp("models") / "truth.zip", config)


# ---------------------------------------------------------------------------------------------
# end to end, save / load
# ---------------------------------------------------------------------------------------------
def test_train_py_trains_saves_reloads_and_evaluates(tmp_path):
    logdir = tmp_path / "run"
    results = train.main(["--timesteps", "3000", "--n-envs", "2", "--max-steps", "100", "--message-dim", "0",
                          "--logdir", str(logdir), *FAST])
    final = logdir / "final_model.zip"
    assert final.is_file() and (logdir / "best_model.zip").is_file()
    assert len(list((logdir / "checkpoints").glob("model_*_steps.zip"))) == rundir.CHECKPOINTS
    assert list((logdir / "tb").rglob("events.out.tfevents.*"))
    for name in ("results.json", "results.md", "learning_curve.png", "evaluations.json"):
        assert (logdir / name).is_file(), name
    config = sb3.read_config(final)
    assert config.algo == "ppo" and config.overrides == {"obs_mode": "estimate", "max_steps": 100, "message_dim": 0}
    assert config.make_scenario().message_dim == 0 and config.layout["message_dim"] == 0
    # 3000 requested: PPO trains whole rollouts of n_steps 64 x 6 sub-envs = 384, so 8 of them
    assert config.train["timesteps"] == 3072 and config.train["requested_timesteps"] == 3000
    assert config.obs_norm is not None
    history = json.loads((logdir / "evaluations.json").read_text())
    assert history["timesteps"][0] == 0 and history["timesteps"][-1] == 3072 and len(history["return"]["mean"]) >= 3
    # the reloaded model flies the held-out episodes exactly as in the run's own final evaluation
    policy = sb3.load_policy(final, config.make_scenario())
    again = evaluate(policy, "cooperative", 4, TEST_SEED, **config.overrides).summary()
    recorded = {p["name"]: p["summary"] for p in results["policies"]}
    assert set(recorded) == {"random", "scripted", "PPO"}
    assert again["return"][0] == pytest.approx(recorded["PPO"]["return"]["mean"], rel=1e-9)
    assert again["last_quarter_distance"][0] == pytest.approx(recorded["PPO"]["last_quarter_distance"]["mean"], rel=1e-9)


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_saved_policy_acts_like_the_trained_one(tmp_path, algo):
    model, config, venv = tiny_model(algo)
    live = sb3.SB3Policy(model, config, obs_rms=venv.obs_rms)
    path = sb3.save_policy(model, tmp_path / "model.zip", config)
    loaded = sb3.load_policy(path, make_scenario("cooperative", **TINY))
    assert loaded.config.algo == algo and loaded.config.obs_norm["mean"] == pytest.approx(venv.obs_rms.mean.tolist())
    obs = observations(make_scenario("cooperative", **TINY))
    batch = loaded.act_batch(obs)
    np.testing.assert_allclose(batch, live.act_batch(obs), atol=1e-6)
    assert batch.shape == (3, 3, 3 + make_scenario("cooperative", **TINY).message_dim) and np.all(np.abs(batch) <= 1)
    actions = loaded.act({f"chaser_{i}": obs[1, i] for i in range(3)})  # the scripted policy's signature
    np.testing.assert_allclose(np.stack([actions[f"chaser_{i}"] for i in range(3)]), batch[1], atol=1e-6)


def test_supersuit_parameter_sharing_path_trains(tmp_path):
    venv = sb3.make_vec_env("cooperative", 2, 3, vec="supersuit", features="raw", **TINY)
    assert venv.num_envs == 6  # 2 episodes x 3 chasers, one shared policy
    first = venv.reset()
    par_obs, _ = uav_pursuit_env.parallel_env("cooperative", **TINY).reset(seed=4)  # copy i is seeded with seed + i
    np.testing.assert_allclose(first[3:], np.stack([par_obs[f"chaser_{i}"] for i in range(3)]), rtol=1e-6)
    venv.seed(3)
    np.testing.assert_array_equal(venv.reset(), first)
    results = train.main(["--vec", "supersuit", "--timesteps", "600", "--n-envs", "2", "--obs-mode", "truth",
                          "--max-steps", "50", "--logdir", str(tmp_path), *FAST])
    assert results["timesteps"] >= 600 and (tmp_path / "final_model.zip").is_file()
    assert sb3.read_config(tmp_path / "final_model.zip").train["vec"] == "supersuit"


# ---------------------------------------------------------------------------------------------
# evaluation
# ---------------------------------------------------------------------------------------------
def test_table_ranks_scripted_above_random_on_fixed_seeds():
    sc = make_scenario("cooperative", obs_mode="truth", max_steps=200, message_dim=MESSAGE_DIM)
    evs = [evaluate(RandomPolicy(sc), sc, 6, name="random"), evaluate(ScriptedPolicy(sc), sc, 6, name="scripted")]
    for metric in ("return", "mean_distance", "last_quarter_distance", "capture"):
        assert ranking(evs, metric) == ["scripted", "random"], metric
    s, r = evs[1].summary(), evs[0].summary()
    assert s["return"][0] - r["return"][0] > 3 * (s["return"][1] + r["return"][1])  # far outside the spread
    table = format_table(evs).splitlines()
    assert len(table) == 4 and table[2].startswith("| random |") and "±" in table[3]
    repeat = evaluate(RandomPolicy(sc), sc, 6, name="random")
    for key, values in evs[0].metrics.items():  # fixed seeds: the same numbers every time
        np.testing.assert_array_equal(repeat.metrics[key], values, err_msg=key)


class ZeroResidual:
    """No correction: the residual composition lets the scripted controller fly alone."""

    residual_scale = 0.25

    def __init__(self, scenario):
        self.residual = ResidualController(scenario, self.residual_scale)

    def reset(self):
        self.residual.reset()

    def act_batch(self, obs):
        return self.residual.compose(obs, np.zeros(obs.shape[:2] + (3 + self.residual.policy.scenario.message_dim,)))[0]


def test_zero_residual_reproduces_the_scripted_policy():
    sc = {"obs_mode": "estimate", "max_steps": 150}
    scripted = evaluate(ScriptedPolicy(make_scenario("cooperative", **sc)), "cooperative", 3, **sc)
    residual = evaluate(ZeroResidual(make_scenario("cooperative", **sc)), "cooperative", 3, **sc)
    for key in ("return", "last_quarter_distance", "effort"):
        np.testing.assert_allclose(residual.metrics[key], scripted.metrics[key], rtol=1e-9, err_msg=key)
    assert residual.settings["residual"] and not scripted.settings["residual"]


def test_egocentric_features_hold_the_true_slot_error_in_the_heading_frame():
    sc = make_scenario("cooperative", obs_mode="truth")
    world = PursuitWorld(sc, 4)
    world.seed(8)
    obs = world.reset()
    feats = egocentric_features(obs, world.layout)
    error = world.slots()[:, 0] - world.chasers[:, 0, :3]  # agent 0 is the pinned one
    chi = world.chasers[:, 0, CHI]
    body = np.stack((np.cos(chi) * error[:, 0] + np.sin(chi) * error[:, 1],
                     -np.sin(chi) * error[:, 0] + np.cos(chi) * error[:, 1], error[:, 2]), axis=-1)
    slog = np.sign(body) * np.log1p(np.abs(body))
    found = [np.flatnonzero(np.isclose(feats[0, 0], v, atol=1e-4)) for v in slog[0]]
    assert all(len(f) for f in found), "signed-log slot error not among the features"
    k = found[0][0]
    np.testing.assert_allclose(feats[:, 0, k:k + 3], slog, atol=1e-4)
    np.testing.assert_allclose(feats[:, 1:, k:k + 3], 0.0)  # unpinned agents hear no target
    raw = sb3.make_vec_env("cooperative", 1, 0, features="raw", obs_mode="truth")
    assert feats.shape[-1] == sb3.FeatureObservations(raw, sb3.network_features(world.scenario)).observation_space.shape[0]


@pytest.mark.parametrize("scenario, team, features", [
    ("cooperative", "chasers", "egocentric"), ("cooperative", "chasers", "raw"),
    ("swarm", "chasers", "sets"), ("pursuit_evasion", "target", "egocentric"), ("pursuit_evasion", "target", "raw")])
def test_training_and_saved_policies_feed_the_network_alike(scenario, team, features):
    """The vector envs' feature map (training) and a saved config's network_input (acting) give the
    same input, bit for bit, for every team and features choice a config accepts."""
    sc = make_scenario(scenario)
    world = PursuitWorld(sc, batch_size=2)
    world.seed(3)
    world.reset()
    rng = np.random.default_rng(0)
    target = rng.uniform(-1, 1, (2, 3)) if world.target_agent else None
    world.step(rng.uniform(-1, 1, (2, sc.n_chasers, world.action_dim)), target_actions=target)
    obs = world.observe_target() if team == "target" else world.observe()
    config = sb3.make_config("ppo", scenario, features=features, team=team)
    fed = config.network_input(obs)
    trained = sb3.network_features(sc, team, features)(obs)
    assert fed.dtype == trained.dtype == np.float32
    np.testing.assert_array_equal(fed, trained)
    assert (fed.shape[-1] == obs.shape[-1]) == (features == "raw")


# ---------------------------------------------------------------------------------------------
# learning
# ---------------------------------------------------------------------------------------------
def _ppo_beats_random(timesteps, seeds, max_steps, episodes):
    """Train PPO as train.py does (features, shaping, hyperparameters but the rollout size) for each seed;
    return (PPO's validation return per seed, random's Evaluation on the same episodes)."""
    overrides = {"obs_mode": "estimate", "max_steps": max_steps}
    hp = sb3.default_hyperparameters("ppo")
    hp.update(n_steps=256, batch_size=1536)
    returns = []
    for seed in seeds:
        config = sb3.make_config("ppo", "cooperative", overrides, hp)
        venv = sb3.make_vec_env("cooperative", 8, seed, **overrides)
        venv = sb3.normalize(sb3.PotentialShaping(venv, hp["gamma"]), hp["gamma"])
        model = sb3.build_model("ppo", venv, hp, seed=seed)
        model.learn(timesteps)
        policy = sb3.SB3Policy(model, config, obs_rms=venv.obs_rms)
        returns.append(evaluate(policy, "cooperative", episodes, **overrides).summary()["return"][0])
    sc = make_scenario("cooperative", **overrides)
    return np.array(returns), evaluate(RandomPolicy(sc), sc, episodes)


def test_ppo_beats_random_after_a_small_budget():
    ppo, rand = _ppo_beats_random(timesteps=60_000, seeds=[0], max_steps=200, episodes=10)
    mean, std = rand.summary()["return"]
    # measured on these episodes: training seeds 0, 1, 2 reach 3.3, 3.5 and 3.3 episode-spreads of
    # random above random's mean (-72, -65, -74 against -201 +- 39), and 90k steps no more (3.5)
    assert ppo[0] > mean + 3 * std, (ppo, mean, std)


@pytest.mark.slow
def test_ppo_learning_check_across_seeds():
    ppo, rand = _ppo_beats_random(timesteps=400_000, seeds=[0, 1, 2], max_steps=600, episodes=10)
    mean, std = rand.summary()["return"]
    # every seed's PPO beats random by more than 5 episode-spreads of random, and the seed-to-seed
    # spread of PPO is small against the margin
    assert ppo.min() > mean + 5 * std, (ppo, mean, std)
    assert ppo.mean() - mean > 5 * ppo.std(), ppo


# ---------------------------------------------------------------------------------------------
# bad input: clear errors before any training starts
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("args, message", [
    (["--algo", "dqn"], "--algo must be one of ['ippo', 'mappo', 'ppo', 'sac'], got 'dqn'"),
    (["--scenario", "dogfight"], "got 'dogfight'"),
    (["--obs-mode", "oracle"], "--obs-mode must be one of"),
    (["--vec", "ray"], "--vec must be one of ['native', 'supersuit']"),
    (["--timesteps", "0"], "--timesteps must be a positive integer"),
    (["--message-dim", "-1"], "message_dim must be a non-negative integer, got -1"),
    (["--residual-scale", "0.5"], "--residual-scale needs --residual"),
    (["--backend", "tune"], "--backend must be one of ['rllib', 'sb3', 'torchrl'], got 'tune'"),
    (["--backend", "torchrl", "--algo", "ppo"], "--backend torchrl does not train --algo ppo"),
    (["--backend", "sb3", "--algo", "mappo"], "--backend sb3 does not train --algo mappo: mappo and ippo train on"),
    (["--address", "auto"], "--address only applies to --backend rllib"),
    (["--backend", "rllib", "--algo", "sac"], "--backend rllib does not train --algo sac"),
    (["--backend", "rllib", "--vec", "supersuit", "--shaping", "none"], "--vec, --shaping only apply to --backend sb3"),
    (["--backend", "rllib", "--device", "cuda"], "--backend rllib trains on the CPU here"),
    (["--backend", "rllib", "--hp", "n_steps=64"], "--hp ['n_steps'] are not RLlib PPO settings here"),
])
def test_bad_arguments_fail_before_training(tmp_path, capsys, args, message):
    with pytest.raises(SystemExit) as exc:
        train.main([*args, "--logdir", str(tmp_path / "run")])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert message in err
    if args[0] == "--scenario":
        assert "--scenario must be one of ['cooperative'," in err
    assert not (tmp_path / "run" / "tb").exists()


def test_checkpoint_for_another_layout_is_refused(tmp_path, capsys, truth_model):
    with pytest.raises(SystemExit):
        train.main(["--resume", str(truth_model), "--obs-mode", "estimate", "--logdir", str(tmp_path / "run")])
    err = capsys.readouterr().err
    assert "trained for another observation layout" in err and "obs_mode='truth'" in err and "(57,)" in err
    assert not (tmp_path / "run" / "tb").exists()
    with pytest.raises(SystemExit):
        evaluate_main(["--policy", str(truth_model), "scripted", "--obs-mode", "measurement", "--episodes", "1"])
    assert "trained for another observation layout" in capsys.readouterr().err
    with pytest.raises(ValueError, match="another observation layout"):
        sb3.load_policy(truth_model, make_scenario("cooperative", obs_mode="truth", n_chasers=4))


def test_unwritable_logdir_is_refused(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    with pytest.raises(SystemExit):
        train.main(["--logdir", str(blocker / "run")])
    assert "is not writable" in capsys.readouterr().err


def test_files_that_are_not_saved_policies_are_refused(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        sb3.read_config(tmp_path / "missing.zip")
    (tmp_path / "junk.zip").write_text("junk")
    with pytest.raises(ValueError, match="not a Stable-Baselines3 model"):
        sb3.read_config(tmp_path / "junk.zip")
    model, _, _ = tiny_model(timesteps=64)
    model.save(tmp_path / "plain.zip")  # saved by SB3 alone: no config
    with pytest.raises(ValueError, match="was not saved by baselines.learners.sb3.save_policy"):
        sb3.read_config(tmp_path / "plain.zip")


def test_chunked_evaluation_is_one_batch_per_chunk_on_any_backend():
    from baselines.evaluate import chunks, evaluate_many

    assert chunks(7, None) == [7] and chunks(7, 3) == [3, 3, 1]
    with pytest.raises(ValueError, match="chunk_size must be a positive integer"):
        chunks(7, 0)
    one, = evaluate_many(["scripted"], "cooperative", 3, TEST_SEED, obs_mode="truth", max_steps=30)
    # in truth mode the scripted reference flies with the broadcast its consensus needs
    wide = {"obs_mode": "truth", "max_steps": 30, "message_dim": MESSAGE_DIM}
    direct = evaluate(ScriptedPolicy(make_scenario("cooperative", **wide)), "cooperative", 3, TEST_SEED, **wide)
    np.testing.assert_array_equal(one.metrics["return"], direct.metrics["return"])  # one chunk: plain evaluate()
    # the chunk that starts at episode j is seeded seed + j, whether run here or over worker processes
    serial = evaluate_many(["scripted", "random"], "cooperative", 5, TEST_SEED, chunk_size=2, obs_mode="truth", max_steps=30)
    pooled = evaluate_many(["scripted", "random"], "cooperative", 5, TEST_SEED, chunk_size=2, jobs=2,
                           obs_mode="truth", max_steps=30)
    second = evaluate(ScriptedPolicy(make_scenario("cooperative", **wide)), "cooperative", 2, TEST_SEED + 2, **wide)
    for a, b in zip(serial, pooled):
        assert a.name == b.name and a.settings == b.settings
        for key in a.metrics:
            np.testing.assert_array_equal(a.metrics[key], b.metrics[key])
    np.testing.assert_array_equal(serial[0].metrics["return"][2:4], second.metrics["return"])
    # episode j is the same episode however the episodes are split: the scripted policy's numbers do not move
    whole = evaluate(ScriptedPolicy(make_scenario("cooperative", **wide)), "cooperative", 5, TEST_SEED, **wide)
    np.testing.assert_array_equal(serial[0].metrics["return"], whole.metrics["return"])
    assert serial[0].metrics["return"].shape == (5,) and serial[0].distance.shape == (5, 30)
    assert ranking(serial) == ["scripted", "random"]


def test_a_policy_acting_on_one_episode_needs_every_agent():
    sc = make_scenario("cooperative", obs_mode="truth")
    policy = RandomPolicy(sc)
    obs = {a: np.zeros(ObservationLayout.for_scenario(sc).size, dtype=np.float32) for a in policy.agents}
    assert sorted(policy.act(obs)) == policy.agents
    del obs["chaser_1"]
    with pytest.raises(ValueError, match=r"missing \['chaser_1'\]"):
        policy.act(obs)
