"""The learner registry: a learner added in one file and one registry line trains through train.py
and is loaded by the evaluation; options only some learners take are refused for the others."""

import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # train.py and baselines/ live at the repository root, not in the wheel
    sys.path.insert(0, str(ROOT))

import train  # noqa: E402
from baselines import learners  # noqa: E402
from baselines.evaluate import load  # noqa: E402
from baselines.evaluate import main as evaluate_main  # noqa: E402

#: A whole learner in one file: it "learns" a constant command (``--speed``) and saves it as JSON.
TOY_LEARNER = '''
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from baselines import rundir
from baselines.learners import Learner, Prepared, SavedModel, Trained
from baselines.options import option
from baselines.policy import BatchPolicy
from uav_pursuit_env.scenarios import make_scenario
from uav_pursuit_env.sim.actions import COMMAND_DIM
from uav_pursuit_env.sim.agents import agent_names


@dataclass(frozen=True)
class ToyOptions:
    speed: float = option(0.0, "toy: the speed command it flies", type=float)

    def __post_init__(self):
        if not -1.0 <= self.speed <= 1.0:
            raise ValueError(f"--speed must lie in [-1, 1], got {self.speed}")


class ConstantPolicy(BatchPolicy):
    name = "toy"

    def __init__(self, saved):
        self.overrides = saved["overrides"]
        scenario = make_scenario(saved["scenario"], **self.overrides)
        self.agents = agent_names(scenario.n_chasers)
        self.command = np.zeros(COMMAND_DIM + scenario.message_dim, dtype=np.float32)
        self.command[0] = saved["speed"]

    def reset(self):
        pass

    def act_batch(self, obs):
        return np.broadcast_to(self.command, obs.shape[:2] + self.command.shape).copy()


def prepare(request, options):
    _, plan = request.plan(f"toy-{request.scenario}-s{request.seed}")
    saved = {"algo": "toy", "scenario": request.scenario, "overrides": request.overrides, "speed": options.speed}
    steps = request.timesteps or 1
    return Prepared(plan, "TOY", request.scenario, request.overrides, saved, request.seed, {}, steps, 0, steps, saved)


def learn(job, session):
    path = rundir.write_json(session.run.path / "final_model.toy", job)
    session.run.progress(1)
    return Trained(str(path), 1, "one constant command", 0.0, {"timesteps": 1})


def load_policy(path, scenario=None, device="cpu"):
    return ConstantPolicy(json.loads(Path(path).read_text()))


def inspect(path):
    saved = json.loads(Path(path).read_text())
    return SavedModel(saved["algo"], make_scenario(saved["scenario"], **saved["overrides"]))


TOY = Learner("toy", "toy", "Toy", ToyOptions, prepare, learn, load_policy, lambda path: path.suffix == ".toy",
              inspect, "toy model (.toy)", "final_model.toy")
'''


@pytest.fixture
def toy(tmp_path, monkeypatch):
    """The toy learner in its own file, registered with one line."""
    (tmp_path / "toy_learner.py").write_text(TOY_LEARNER)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setitem(learners.REGISTRY, ("toy", "toy"), "toy_learner:TOY")


def test_a_learner_of_one_file_and_one_line_trains_and_is_evaluated(toy, tmp_path, capsys):
    help_text = train.build_parser().format_help()
    assert "'toy']" in help_text and "--speed" in help_text  # listed among the algorithms, its option declared
    logdir = tmp_path / "run"
    results = train.main(["--algo", "toy", "--speed", "0.5", "--obs-mode", "truth", "--max-steps", "20",
                          "--eval-episodes", "2", "--logdir", str(logdir), "--no-progress-bar"])
    assert capsys.readouterr().out.splitlines()[0] == f"[train] new run in {logdir}"
    manifest = json.loads((logdir / "run.json").read_text())
    assert manifest["status"] == "completed" and manifest["backend"] == "toy" and manifest["config"]["speed"] == 0.5
    assert [p["name"] for p in results["policies"]] == ["random", "scripted", "TOY"]
    assert (logdir / "results.md").is_file() and not (logdir / "learning_curve.png").exists()  # no validation curve
    # the evaluation finds the learner by what it saves and flies the model in the env it was trained in
    model = str(logdir / "final_model.toy")
    name, policy, env_overrides = load(model, "cooperative", obs_mode="truth")
    assert name == "toy" and env_overrides == {"obs_mode": "truth", "max_steps": 20}
    table = evaluate_main(["--policy", model, "--episodes", "2"])[0]
    assert table.settings["max_steps"] == 20 and "obs_mode 'truth'" in capsys.readouterr().out
    assert table.summary()["return"][0] == results["policies"][2]["summary"]["return"]["mean"]


def test_a_saved_model_is_evaluated_with_the_broadcast_it_was_trained_with(toy, tmp_path):
    """A model trained with --message-dim 54 observes its neighbours' 54 channels: evaluated
    without naming the width, it flies with it (its observation layout), not the default task's 0."""
    logdir = tmp_path / "run"
    train.main(["--algo", "toy", "--message-dim", "54", "--max-steps", "20", "--eval-episodes", "1",
                "--logdir", str(logdir), "--no-progress-bar"])
    model = str(logdir / "final_model.toy")
    _, _, env_overrides = load(model, "cooperative")
    assert env_overrides == {"obs_mode": "estimate", "message_dim": 54, "max_steps": 20}
    table = evaluate_main(["--policy", model, "--episodes", "1"])[0]
    assert table.settings["message_dim"] == 54


def test_a_learners_own_options_are_refused_for_the_others(toy, tmp_path, capsys):
    for argv, message in ((["--speed", "0.5"], "--speed does not apply to --algo ppo (--backend sb3): --speed only "
                                               "applies to --backend toy"),
                          (["--algo", "toy", "--speed", "2"], "--speed must lie in [-1, 1], got 2.0"),
                          (["--algo", "toy", "--vec", "native"], "--vec only applies to --backend sb3"),
                          (["--backend", "toy", "--algo", "ppo"], "--backend toy does not train --algo ppo: ppo and "
                                                                  "sac train on --backend sb3")):
        with pytest.raises(SystemExit) as exc:
            train.main([*argv, "--logdir", str(tmp_path / "run")])
        assert exc.value.code == 2 and message in capsys.readouterr().err, argv
    assert not (tmp_path / "run").exists()


def test_a_saved_model_no_learner_reads_is_refused_naming_what_they_save(tmp_path):
    with pytest.raises(ValueError, match="is not a saved model: expected") as exc:
        load(str(tmp_path / "model.onnx"))
    assert all(learner.saves in str(exc.value) for learner in learners.available())
