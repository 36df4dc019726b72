"""The pursuit-evasion game: the target as an agent (``target_0``) beside the chasers, its action
mapping, its observation, the zero-sum reward, the PettingZoo and Gymnasium contracts and the
clear errors of a target-agent scenario."""

from __future__ import annotations

import json
import pathlib
import subprocess
import sys

import gymnasium
import numpy as np
import pytest
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test

import uav_pursuit_env
from baselines.episodes import evaluate
from uav_pursuit_env.control.scripted import ScriptedPolicy
from uav_pursuit_env.envs.gym_env import EvaderEnv, PursuitEnv
from uav_pursuit_env.envs.vector import PursuitGymVectorEnv, PursuitVecEnv
from uav_pursuit_env.scenarios import make_scenario
from uav_pursuit_env.sim.agents import TARGET_AGENT
from uav_pursuit_env.sim.target_view import TargetLayout, line_of_sight
from uav_pursuit_env.sim.targets import AgentTarget, EvasiveTarget
from uav_pursuit_env.world import PursuitWorld

SHORT = {"max_steps": 40}
ROOT = pathlib.Path(__file__).resolve().parents[1]


class Hold:
    """A target policy: the same action every step."""

    def __init__(self, action=(0.0, 0.0, 0.0)) -> None:
        self.action = np.asarray(action, dtype=float)

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        return np.broadcast_to(self.action, (obs.shape[0], 3)).copy()


def test_pettingzoos_tests_pass_with_the_target_as_agent():
    env = uav_pursuit_env.parallel_env("pursuit_evasion", **SHORT)
    assert env.possible_agents == ["chaser_0", "chaser_1", "chaser_2", TARGET_AGENT]
    assert env.observation_space(TARGET_AGENT).shape == (TargetLayout(3).size,)
    assert env.action_space(TARGET_AGENT).shape == (3,)
    parallel_api_test(env, num_cycles=60)
    api_test(uav_pursuit_env.raw_env("pursuit_evasion", **SHORT), num_cycles=60)
    parallel_seed_test(lambda: uav_pursuit_env.parallel_env("pursuit_evasion", max_steps=20))


def test_the_action_maps_to_eq_2_6_within_the_targets_limits():
    program = AgentTarget()
    state = np.array([[-1.0, 0.0, 0.0], [1.0, 1.0, -1.0], [5.0, -3.0, 0.5]])  # the last one is clipped
    target = np.array([[0.0, 0.0, 150.0, 12.0, 0.0, 0.0]] * 3)
    command = program.command(state, np.zeros(3), target, np.zeros((3, 3, 6)))
    assert np.allclose(command, [[9.0, 0.0, 0.0], [14.0, 2.0, -0.5], [14.0, -2.0, 0.25]])
    low = target.copy()
    low[:, 2] = 10.0  # below the floor it climbs, whatever it asks
    assert np.all(program.command(state, np.zeros(3), low, np.zeros((3, 3, 6)))[:, 2] == 0.5)


def test_the_target_never_dives_into_the_ground():
    """Full dive commands for a whole episode: the floor's pull-out keeps it above 30 m."""
    world = PursuitWorld(make_scenario("pursuit_evasion", obs_mode="truth"), 4)
    world.seed(2)
    world.reset()
    lowest = np.inf
    for _ in range(world.scenario.max_steps):
        world.step(np.zeros((4, 3, 3)), target_actions=np.tile([1.0, 0.3, -1.0], (4, 1)))
        lowest = min(lowest, world.target[:, 2].min())
    assert AgentTarget().floor_altitude - 1.0 < lowest < 60.0  # it does come down, to the floor


def test_the_target_flies_its_actions_and_the_reward_is_zero_sum():
    world = PursuitWorld(make_scenario("pursuit_evasion", obs_mode="truth"), 2)
    world.seed(0)
    world.reset()
    for _ in range(200):  # 10 s: the speed lag settles
        _, rewards, *_ = world.step(np.zeros((2, 3, 3)), target_actions=np.array([[1.0, 0, 0], [-1.0, 0, 0]]))
    assert world.target[0, 3] == pytest.approx(14.0, abs=0.05) and world.target[1, 3] == pytest.approx(9.0, abs=0.05)
    env = uav_pursuit_env.parallel_env("pursuit_evasion", obs_mode="truth", **SHORT)
    env.reset(seed=1)
    _, reward, *_ = env.step({a: env.action_space(a).sample() for a in env.agents})
    assert reward[TARGET_AGENT] == pytest.approx(-np.mean([reward[a] for a in env.chasers]))


def test_the_target_sees_the_chasers_in_range_with_its_sensors_noise():
    sigma = (2.0, 0.01, 0.02)
    program = AgentTarget(detection_range=60.0, sensor_sigma=sigma)
    world = PursuitWorld(make_scenario("pursuit_evasion", obs_mode="truth", target_program=program), 200)
    world.seed(5)
    world.reset()
    obs = world.observe_target()
    layout = world.target_layout
    own, slots = layout.split(obs)
    C = layout.chaser
    sight = line_of_sight(world.target, world.chasers)
    detected = sight[..., 0] <= 60.0
    assert 0 < detected.mean() < 1  # both cases occur among the 200 starts
    assert np.array_equal(slots[..., C["detected"]][..., 0], detected.astype(float))
    assert np.all(slots[~detected] == 0)  # nothing of an undetected chaser
    error = (C.decode(slots, "range")[..., 0] - sight[..., 0])[detected]
    assert np.std(error) == pytest.approx(2.0, rel=0.15) and abs(np.mean(error)) < 0.3
    az = (C.decode(slots, "azimuth")[..., 0] - sight[..., 1])[detected]
    assert np.std(np.angle(np.exp(1j * az))) == pytest.approx(0.01, rel=0.15)
    assert np.allclose(layout.own.decode(own, "position"), world.target[:, :3])
    assert np.array_equal(world.observe_target(), obs)  # a function of the seed and the period


def test_the_evader_env_passes_gymnasiums_checker_and_plays_against_the_scripted_chasers():
    from gymnasium.utils.env_checker import check_env

    env = gymnasium.make(uav_pursuit_env.EVADER_ID, max_steps=30, max_episode_steps=30)
    check_env(env.unwrapped)
    obs, _ = env.reset(seed=3)
    total, steps = 0.0, 0
    while True:
        obs, reward, terminated, truncated, _ = env.step(env.action_space.sample())
        total, steps = total + reward, steps + 1
        if terminated or truncated:
            break
    assert steps == 30 and np.isfinite(total) and total > 0  # the chasers are far from their slots: the target gains


def test_episodes_are_the_same_across_processes():
    code = ("import numpy as np, uav_pursuit_env\n"
            "env = uav_pursuit_env.parallel_env('pursuit_evasion', max_steps=30)\n"
            "obs, _ = env.reset(seed=11)\n"
            "rows = []\n"
            "for t in range(30):\n"
            "    obs, r, *_ = env.step({a: np.full(env.action_space(a).shape, np.sin(t + k), np.float32)"
            " for k, a in enumerate(env.agents)})\n"
            "    rows.append(np.concatenate([obs[a] for a in sorted(obs)] + [[r[a] for a in sorted(r)]]))\n"
            "print(np.array(rows).tobytes().hex())\n")
    runs = [subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
            for _ in range(2)]
    assert runs[0] == runs[1] and len(runs[0]) > 1000


def test_the_vector_env_takes_the_other_team_as_a_frozen_opponent():
    venv = PursuitVecEnv("pursuit_evasion", num_episodes=2, opponent=Hold((1.0, 0.0, 0.0)), obs_mode="truth", **SHORT)
    venv.reset()
    for _ in range(39):
        venv.step(np.zeros((6, 3), np.float32))
    assert np.all(venv.world.program_state[:, 0] == 1.0)  # the opponent's action flies the target
    gym_venv = PursuitGymVectorEnv("pursuit_evasion", num_episodes=2, opponent=Hold((-1.0, 0.0, 0.0)), obs_mode="truth",
                                   **SHORT)
    gym_venv.reset(seed=0)
    _, rewards, *_ = gym_venv.step(np.zeros((6, 3), np.float32))
    assert rewards.shape == (6,) and np.all(gym_venv.world.program_state[:, 0] == -1.0)


@pytest.mark.parametrize("make, match", [
    (lambda: make_scenario("pursuit_evasion", target=make_scenario("thesis_3_1_case2").target), "acceleration-model"),
    (lambda: AgentTarget(detection_range=0.0), "detection_range"),
    (lambda: AgentTarget(detection_range=float("inf")), "detection_range"),
    (lambda: AgentTarget(detection_range=float("nan")), "detection_range"),
    (lambda: AgentTarget(reward="general_sum"), "reward"),
    (lambda: AgentTarget(sensor_sigma=(1.0, -0.1, 0.1)), r"sensor_sigma\[1\]"),
    (lambda: AgentTarget(sensor_sigma=2.0), "sensor_sigma"),
    (lambda: PursuitVecEnv("pursuit_evasion", num_episodes=2), "opponent="),
    (lambda: PursuitGymVectorEnv("pursuit_evasion", num_episodes=2), "opponent="),
    (lambda: PursuitVecEnv("cooperative", num_episodes=2, opponent=Hold()), "opponent="),
    (lambda: PursuitVecEnv("pursuit_evasion", num_episodes=2, opponent=object()), "act_batch"),
    (lambda: EvaderEnv("cooperative"), "AgentTarget"),
    (lambda: PursuitEnv(make_scenario("pursuit_evasion", n_chasers=1)), "EvaderEnv"),
])
def test_bad_input_of_a_target_agent_scenario_is_refused_naming_it(make, match):
    with pytest.raises((ValueError, TypeError), match=match):
        make()


def test_the_world_refuses_a_missing_or_a_stray_target_action():
    world = PursuitWorld(make_scenario("pursuit_evasion", obs_mode="truth"), 1)
    world.reset()
    with pytest.raises(ValueError, match="needs target_actions"):
        world.step(np.zeros((1, 3, 3)))
    with pytest.raises(ValueError, match="target_actions"):
        world.step(np.zeros((1, 3, 3)), target_actions=np.full((1, 3), np.nan))
    plain = PursuitWorld(make_scenario("cooperative", obs_mode="truth"), 1)
    plain.reset()
    with pytest.raises(ValueError, match="apply only where the target is an agent"):
        plain.step(np.zeros((1, 3, 3)), target_actions=np.zeros((1, 3)))
    with pytest.raises(ValueError, match="no target agent"):
        plain.observe_target()
    env = uav_pursuit_env.parallel_env("pursuit_evasion", **SHORT)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="target_0"):
        env.step({a: env.action_space(a).sample() for a in env.chasers})


def test_the_evasive_heuristic_and_the_scripted_chasers_still_fly_the_default_task():
    """The target program of today's tasks is untouched: no target agent, no target action."""
    env = uav_pursuit_env.parallel_env("cooperative", target_program=EvasiveTarget(), **SHORT)
    obs, _ = env.reset(seed=0)
    assert TARGET_AGENT not in env.possible_agents and TARGET_AGENT not in obs


def test_the_vector_env_of_the_target_team_has_one_sub_env_per_episode():
    """team='target': the B targets are the sub-envs, the scripted chasers the frozen opponent, the
    reward minus the chasers' mean; an auto-reset hands back the new episode's first observation."""
    scenario = make_scenario("pursuit_evasion", max_steps=20)
    venv = PursuitVecEnv(scenario, num_episodes=3, seed=4, team="target", opponent=ScriptedPolicy(scenario))
    assert venv.num_envs == 3 and venv.observation_space.shape == (TargetLayout(3).size,)
    obs = venv.reset()
    assert obs.shape == (3, TargetLayout(3).size)
    total = np.zeros(3)
    for t in range(20):
        obs, rewards, dones, infos = venv.step(np.tile([1.0, 0.5, 0.0], (3, 1)).astype(np.float32))
        total += rewards
    assert dones.all() and all("terminal_observation" in i for i in infos)
    assert np.allclose([i["episode"]["r"] for i in infos], total, rtol=1e-5) and np.all(total > 0)
    layout = TargetLayout(3)
    assert np.all(venv.world.steps == 0) and np.all(obs[:, layout.own["time"]] == 0.0)  # the new episodes' first
    assert not np.array_equal(infos[0]["terminal_observation"], obs[0])
    with pytest.raises(ValueError, match="team='target' trains the target agent"):
        PursuitVecEnv("cooperative", num_episodes=2, team="target", opponent=Hold())
    with pytest.raises(ValueError, match="team must be one of"):
        PursuitVecEnv("pursuit_evasion", num_episodes=2, team="evader", opponent=Hold())
    with pytest.raises(ValueError, match="the chasers' policy"):
        PursuitVecEnv("pursuit_evasion", num_episodes=2, team="target")


def test_the_evaluation_plays_a_target_policy_against_the_chasers():
    """baselines.episodes.evaluate with target=: a target that flees at full speed and turns hard
    keeps the scripted chasers farther from their slots than one that holds the slowest speed."""
    scenario = make_scenario("pursuit_evasion", max_steps=120)
    slow = evaluate(ScriptedPolicy(scenario), scenario, 2, 10_000, target=Hold((-1.0, 0.0, 0.0)))
    weaving = evaluate(ScriptedPolicy(scenario), scenario, 2, 10_000, target=Hold((1.0, 1.0, 0.0)))
    assert slow.settings["target"] == "Hold" and np.all(np.isfinite(slow.metrics["last_quarter_distance"]))
    assert not np.array_equal(slow.metrics["return"], weaving.metrics["return"])
    with pytest.raises(ValueError, match="needs a target policy"):
        evaluate(ScriptedPolicy(scenario), scenario, 2, 10_000)
    with pytest.raises(ValueError, match="no target agent"):
        evaluate(ScriptedPolicy(make_scenario("cooperative")), "cooperative", 2, 10_000, target=Hold())


def test_the_evaluation_matrix_runs_every_column_quick(tmp_path):
    """benchmarks/evaluation_matrix.py --quick: a row per chaser policy, a column per target."""
    out = tmp_path / "matrix.json"
    subprocess.run([sys.executable, "benchmarks/evaluation_matrix.py", "--quick", "--evader", "hold", "weave",
                    "--json", str(out)], cwd=ROOT, check=True, capture_output=True)
    results = json.loads(out.read_text())
    assert results["columns"] == ["thesis constant input", "random schedule", "heuristic evasive",
                                  "target agent: hold", "target agent: weave"]
    (cells,) = results["rows"].values()
    assert len(cells) == 5 and all(np.isfinite(c["last_quarter_distance"][0]) for c in cells)
    assert len({round(c["last_quarter_distance"][0], 6) for c in cells}) == 5  # each target flies its own episodes


def test_the_torchrl_env_carries_the_target_as_a_second_group():
    """As VMAS and BenchMARL carry two teams: a group map, each group its own specs and flags."""
    pytest.importorskip("torchrl")
    from torchrl.envs.utils import check_env_specs

    from uav_pursuit_env.envs.torchrl import TARGET_GROUP, PursuitTorchRLEnv

    env = PursuitTorchRLEnv("pursuit_evasion", num_envs=3, seed=0, max_steps=20)
    assert env.group_map == {"chasers": ["chaser_0", "chaser_1", "chaser_2"], TARGET_GROUP: [TARGET_AGENT]}
    check_env_specs(env)
    env.set_seed(0)  # check_env_specs started episodes of its own
    td = env.rollout(20, break_when_any_done=False)
    assert td[TARGET_GROUP, "observation"].shape == (3, 20, 1, TargetLayout(3).size)
    chasers = td["next", "chasers", "reward"][..., 0].mean(-1)
    assert torch_allclose(td["next", TARGET_GROUP, "reward"][..., 0, 0], -chasers)
    assert td["next", TARGET_GROUP, "done"][:, -1].all()
    world = PursuitWorld(make_scenario("pursuit_evasion", max_steps=20), 3)  # the same episodes as the world's
    world.seed(0)
    world.reset()
    assert np.allclose(td[TARGET_GROUP, "observation"][:, 0, 0].numpy(), world.observe_target(), atol=1e-5)


@pytest.mark.parametrize("algo", ["mappo", "ippo"])
def test_mappo_and_ippo_train_both_teams_of_the_game_at_once(tmp_path, algo, capsys):
    """On the two-group TorchRL env both groups learn in one run: a model file per team, each
    recorded in the manifest, each updated by its own optimiser, each flying its own team."""
    pytest.importorskip("torchrl")
    import train
    from baselines.episodes import TEST_SEED
    from baselines.learners import load_opponent
    from baselines.learners.torchrl import load_policy, read_checkpoint

    logdir = tmp_path / "run"
    tiny = ["--timesteps", "768", "--n-envs", "4", "--hp", "rollout_steps=64", "--hp", "minibatch_frames=128",
            "--val-episodes", "1", "--eval-episodes", "1", "--no-progress-bar"]
    train.main(["--algo", algo, "--scenario", "pursuit_evasion", "--logdir", str(logdir), *tiny])
    assert "every row against the target trained beside them (final_target_model.pt)" in capsys.readouterr().out
    models = json.loads((logdir / "run.json").read_text())["models"]
    for name in ("final_model.pt", "final_target_model.pt", "best_model.pt", "best_target_model.pt"):
        assert len(models[name]["sha256"]) == 64
    for name, team in (("final_model.pt", "chasers"), ("final_target_model.pt", "target")):
        payload, config = read_checkpoint(logdir / name, algo)
        assert config.team == team and payload["optimizer"]["state"], f"{name}: its optimiser took no step"
    sc = make_scenario("pursuit_evasion")
    chasers, target = load_policy(logdir / "final_model.pt"), load_opponent(str(logdir / "final_target_model.pt"), sc,
                                                                            "chasers")
    assert (chasers.team, target.team, target.agents) == ("chasers", "target", [TARGET_AGENT])
    world = PursuitWorld(sc, 2)
    world.seed(0)
    world.reset()
    actions = target.act_batch(world.observe_target())
    assert actions.shape == (2, 3) and np.all(np.abs(actions) <= 1)
    # one episode's act equals its row of act_batch (to float32 rounding: a batch of one multiplies apart)
    np.testing.assert_allclose(target.act({TARGET_AGENT: world.observe_target()[0]})[TARGET_AGENT], actions[0],
                               rtol=1e-5, atol=1e-7)
    assert evaluate(chasers, sc, 1, TEST_SEED, target=target).summary()["length"][0] == sc.max_steps
    if algo == "ippo":
        return
    # a new run from the pair's checkpoints (the command an interrupted run prints), and --overwrite of the run
    again = tmp_path / "again"
    train.main(["--algo", algo, "--scenario", "pursuit_evasion", "--logdir", str(again),
                "--resume", str(logdir / "checkpoints" / "model_768_steps.pt"), *tiny])
    for name in ("final_model.pt", "final_target_model.pt"):
        assert read_checkpoint(again / name, algo)[0]["timesteps"] == 2 * 768
    train.main(["--algo", algo, "--scenario", "pursuit_evasion", "--logdir", str(logdir), "--overwrite", *tiny])
    (logdir / "final_target_model.pt").unlink()
    with pytest.raises(SystemExit):  # one team's checkpoint cannot start a run that trains both
        train.main(["--algo", algo, "--scenario", "pursuit_evasion", "--logdir", str(tmp_path / "third"),
                    "--resume", str(logdir / "final_model.pt"), *tiny])
    assert "final_target_model.pt' must lie beside" in capsys.readouterr().err


def torch_allclose(a, b) -> bool:
    import torch

    return bool(torch.allclose(a, b, atol=1e-5))


def test_the_evaluation_cli_puts_the_chasers_against_a_named_target_program(tmp_path):
    from baselines.evaluate import main as evaluate_main

    out = tmp_path / "evasive.json"
    (fled,) = evaluate_main(["--policy", "scripted", "--target", "evasive", "--obs-mode", "truth", "--episodes", "2",
                             "--json", str(out)])
    (plain,) = evaluate_main(["--policy", "scripted", "--obs-mode", "truth", "--episodes", "2"])
    assert fled.settings["target"] == "EvasiveTarget" and plain.settings["target"] == "RandomTarget"
    assert json.loads(out.read_text())[0]["settings"]["target"] == "EvasiveTarget"
    assert not np.array_equal(fled.metrics["return"], plain.metrics["return"])
    with pytest.raises(SystemExit):  # a target agent needs a policy, not a name
        evaluate_main(["--policy", "scripted", "--target", "agent", "--episodes", "1"])
