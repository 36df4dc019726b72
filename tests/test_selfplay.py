"""Self-play in the pursuit-evasion game: ``train.py --team target`` trains the evader against frozen
chasers, ``--team chasers --opponent SAVED`` the chasers against a frozen evader; the target's
network input; a saved evader in ``baselines.evaluate --target`` and the evaluation matrix."""

from __future__ import annotations

import json
import pathlib
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import train  # noqa: E402
from baselines.evaluate import load_target  # noqa: E402
from baselines.evaluate import main as evaluate_main  # noqa: E402
from baselines.features import target_features  # noqa: E402
from baselines.learners import sb3  # noqa: E402
from uav_pursuit_env.scenarios import make_scenario  # noqa: E402
from uav_pursuit_env.sim.agents import TARGET_AGENT  # noqa: E402
from uav_pursuit_env.sim.targets import AgentTarget  # noqa: E402
from uav_pursuit_env.world import PursuitWorld  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[1]
TINY = ["--obs-mode", "truth", "--max-steps", "40", "--timesteps", "512", "--n-envs", "4", "--hp", "n_steps=64",
        "--hp", "batch_size=64", "--eval-episodes", "2", "--val-episodes", "2", "--no-progress-bar"]


@pytest.fixture(scope="module")
def evader(tmp_path_factory) -> pathlib.Path:
    """A tiny evader trained by train.py's --team target against the scripted chasers."""
    logdir = tmp_path_factory.mktemp("selfplay") / "evader"
    train.main(["--team", "target", "--logdir", str(logdir), *TINY])
    return logdir


def test_the_target_sees_the_chasers_in_its_heading_frame():
    """target_features: with a noise-free sensor each chaser's relative position is the true one,
    rotated into the target's heading frame, and the centre is their mean."""
    scenario = make_scenario("pursuit_evasion", target_program=AgentTarget(sensor_sigma=(0.0, 0.0, 0.0)))
    world = PursuitWorld(scenario, 3)
    world.seed(4)
    world.reset()
    features = target_features(world.observe_target(), world.target_layout)
    chi = world.target[:, 5]
    c, s = np.cos(chi)[:, None], np.sin(chi)[:, None]
    d = world.chasers[..., :3] - world.target[:, None, :3]
    body = np.stack((c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1], d[..., 2]), axis=-1)
    n = scenario.n_chasers
    start = 4 + n  # speed, sin/cos gamma, time, then the detection bits
    np.testing.assert_allclose(features[:, start : start + 3 * n].reshape(3, n, 3), body / 100.0, atol=1e-5)
    centre = features[:, -9:-6]
    np.testing.assert_allclose(centre, body.mean(axis=1) / 100.0, atol=1e-5)


def test_train_py_trains_the_evader_and_reports_it_against_the_references(evader):
    results = json.loads((evader / "results.json").read_text())
    names = [p["name"] for p in results["policies"]]
    assert names == ["scripted vs random target", "scripted vs evasive target", "scripted vs PPO evader"]
    assert set(results["last_quarter_distance_ratio"]) == {"random", "evasive"}
    assert all(np.isfinite(r) and r > 0 for r in results["last_quarter_distance_ratio"].values())
    config = sb3.read_config(evader / "final_model.zip")
    assert config.team == "target" and config.scenario == "pursuit_evasion" and config.train["opponent"] == "scripted"
    assert config.train["shaping"] == "none" and config.hyperparameters["use_sde"] is True
    curve = json.loads((evader / "evaluations.json").read_text())
    assert curve["timesteps"] and np.all(np.isfinite(curve["return"]["mean"]))
    manifest = json.loads((evader / "run.json").read_text())
    assert manifest["status"] == "completed"


def test_a_saved_evader_acts_for_the_target_agent(evader):
    policy = sb3.load_policy(evader / "final_model.zip", scenario=make_scenario("pursuit_evasion"))
    world = PursuitWorld(make_scenario("pursuit_evasion", max_steps=40), 2)
    world.seed(0)
    world.reset()
    obs = world.observe_target()
    actions = policy.act_batch(obs)
    assert actions.shape == (2, 3) and np.all(np.abs(actions) <= 1.0)
    np.testing.assert_allclose(policy.act({TARGET_AGENT: obs[1]})[TARGET_AGENT], actions[1], atol=1e-6)  # batch of one
    with pytest.raises(ValueError, match="obs must have shape"):
        policy.act_batch(obs[:, None])
    with pytest.raises(ValueError, match="target is an agent"):
        sb3.load_policy(evader / "final_model.zip", scenario=make_scenario("cooperative"))


def test_the_chasers_train_against_a_saved_evader(evader, tmp_path):
    logdir = tmp_path / "chasers"
    train.main(["--scenario", "pursuit_evasion", "--opponent", str(evader / "final_model.zip"), "--logdir",
                str(logdir), *TINY])
    results = json.loads((logdir / "results.json").read_text())
    assert [p["name"] for p in results["policies"]] == ["random", "scripted", "PPO"]
    assert all(p["settings"]["scenario"] == "pursuit_evasion" for p in results["policies"])
    config = sb3.read_config(logdir / "final_model.zip")
    assert config.team == "chasers" and config.train["opponent"] == str(evader / "final_model.zip")


@pytest.mark.parametrize("argv, match", [
    (["--team", "target", "--scenario", "cooperative"], "--team target needs a scenario whose target is an agent"),
    (["--scenario", "pursuit_evasion"], "--opponent SAVED_TARGET_MODEL"),
    (["--opponent", "scripted"], "--opponent plays the other team of a pursuit-evasion game"),
    (["--team", "target", "--residual"], "--team target has no scripted controller"),
    (["--team", "target", "--shaping", "log"], "--shaping none"),
    (["--team", "evader"], "--team must be one of"),
    (["--team", "target", "--vec", "supersuit"], "--opponent plays inside the native vector env"),
    (["--algo", "mappo", "--team", "target"], "--team only applies to --backend sb3"),
])
def test_bad_self_play_arguments_are_refused_before_any_work(argv, match, tmp_path, capsys):
    logdir = tmp_path / "run"
    with pytest.raises(SystemExit):
        train.main([*argv, "--logdir", str(logdir)])
    assert match in capsys.readouterr().err
    assert not logdir.exists()


def test_an_opponent_of_the_wrong_team_is_refused(evader, tmp_path, capsys):
    with pytest.raises(SystemExit):
        train.main(["--team", "target", "--opponent", str(evader / "final_model.zip"), "--logdir", str(tmp_path / "r")])
    assert "flies the target; --team target trains against the chasers" in capsys.readouterr().err


def test_the_evaluation_cli_and_the_matrix_take_a_saved_evader(evader, tmp_path):
    model = str(evader / "final_model.zip")
    (scripted,) = evaluate_main(["--policy", "scripted", "--target", model, "--episodes", "2"])
    assert scripted.settings["scenario"] == "pursuit_evasion" and scripted.metrics["length"][0] == 40  # its episodes
    assert load_target(model).team == "target"
    with pytest.raises(ValueError, match="is a chasers' policy"):
        chasers = tmp_path / "chasers"
        train.main(["--scenario", "pursuit_evasion", "--opponent", model, "--logdir", str(chasers), *TINY])
        load_target(str(chasers / "final_model.zip"))
    out = tmp_path / "matrix.json"
    shown = subprocess.run([sys.executable, "benchmarks/evaluation_matrix.py", "--quick", "--chasers", "scripted",
                            str(chasers / "final_model.zip"), "--evader", model, "--json", str(out)],
                           cwd=ROOT, check=True, capture_output=True, text=True).stdout
    assert json.loads(out.read_text())["columns"][-1] == "learned evader (evader)"
    assert "| scripted |" in shown and "| ppo (chasers) |" in shown  # a saved model's row names its run


def test_self_play_alternates_the_teams_and_reuses_completed_rounds(tmp_path, capsys):
    """--self-play 1: the evader against the scripted chasers, then the chasers against that evader;
    run again, the completed rounds are reused, not retrained."""
    logdir = tmp_path / "game"
    train.main(["--self-play", "1", "--logdir", str(logdir), *TINY])
    target, chasers = sb3.read_config(logdir / "round1-target" / "final_model.zip"), \
        sb3.read_config(logdir / "round1-chasers" / "final_model.zip")
    assert (target.team, target.train["opponent"]) == ("target", "scripted")
    assert (chasers.team, chasers.train["opponent"]) == ("chasers", str(logdir / "round1-target" / "final_model.zip"))
    capsys.readouterr()
    result = train.main(["--self-play", "1", "--logdir", str(logdir), *TINY])
    assert capsys.readouterr().out.count("completed, reused") == 2
    assert set(result["runs"]) == {"round1-target", "round1-chasers"}
    with pytest.raises(SystemExit):
        train.main(["--self-play", "1", "--team", "target", "--logdir", str(tmp_path / "other")])
    assert "--team cannot be given" in capsys.readouterr().err


def test_self_play_gives_residual_to_the_chasers_rounds_only():
    argv = ["--self-play", "2", "--residual", "--residual-scale=0.3", "--logdir", "game", "--seed", "1"]
    chasers = train._without(argv, ("--self-play", "--logdir"))
    assert chasers == ["--residual", "--residual-scale=0.3", "--seed", "1"]
    assert train._without(chasers, ("--residual-scale",), ("--residual",)) == ["--seed", "1"]
    assert train._without(["--residual-scale", "0.3", "--seed", "1"], ("--residual-scale",)) == ["--seed", "1"]

