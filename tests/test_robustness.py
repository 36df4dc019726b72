"""The tools around the env, used carelessly: run directories that never lose data (one run at a
time in a logdir, Ctrl-C and resuming, shell-quoted commands, SAC's replay buffer, the models' hashes),
damaged checkpoints, every check before any work (hyperparameters, their memory, output paths,
timesteps, the device), outputs that are never half-written or silently replaced (videos,
``reproduce --out``), and the env's edge cases (render outside an episode, actions that are
tensors, config values beyond physical sense, messages that say "non-finite")."""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import io
import json
import os
import shlex
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
torch = pytest.importorskip("torch")
pytestmark = pytest.mark.usefixtures("training_threads")  # conftest: their results must not depend on the load
ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # train.py and baselines/ live at the repository root, not in the wheel
    sys.path.insert(0, str(ROOT))

import gymnasium

import train
import uav_pursuit_env
from baselines import evaluate as evaluate_mod
from baselines import learners, options, rundir, training
from baselines.learners import sb3
from uav_pursuit_env.checks import TEMP_PREFIX
from uav_pursuit_env.envs.gym_env import PursuitEnv
from uav_pursuit_env.experiments import reproduce as rp
from uav_pursuit_env.scenarios import make_scenario
from uav_pursuit_env.world import PursuitWorld

#: A run of one PPO rollout: n_steps 512 x (2 episodes x 3 chasers) = 3072 agent timesteps.
ROLLOUT = 512 * 6
SMALL = ["--n-envs", "2", "--max-steps", "50", "--obs-mode", "truth", "--hp", "n_steps=512", "--hp", "batch_size=1536",
         "--hp", "n_epochs=1", "--val-episodes", "2", "--eval-episodes", "2", "--no-progress-bar"]
#: A run of many short rollouts (384 agent timesteps each), for interrupting.
LONG = ["--timesteps", "7680", "--n-envs", "2", "--max-steps", "50", "--obs-mode", "truth", "--hp", "n_steps=64",
        "--hp", "batch_size=192", "--hp", "n_epochs=1", "--checkpoint-freq", "384", "--eval-freq", "3840",
        "--val-episodes", "2", "--eval-episodes", "2", "--no-progress-bar"]


def tree_digest(path: Path) -> str:
    """Every name, size, modification time and content under ``path``."""
    h = hashlib.sha256()
    for p in sorted(path.rglob("*")):
        st = p.stat()
        h.update(f"{p.relative_to(path)}|{p.is_dir()}|{st.st_size}|{st.st_mtime_ns}".encode())
        if p.is_file():
            h.update(p.read_bytes())
    return h.hexdigest()


def usage_error(capsys, argv, main=train.main) -> str:
    """``main(argv)`` must exit with argparse's status 2; returns its stderr."""
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2, exc.value.code
    return capsys.readouterr().err


@pytest.fixture
def read_only_dir(tmp_path) -> Path:
    """A directory no file can be created in: mode 0555, or /sys where that does not stop the
    user (root), whose files only the kernel creates."""
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        (ro / "probe").touch()
    except OSError:
        yield ro
    else:  # root ignores the mode bits
        (ro / "probe").unlink()
        yield Path("/sys")
    ro.chmod(0o755)


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    """A finished ``train.py --timesteps 2000`` run (one PPO rollout), its stdout and results."""
    logdir = tmp_path_factory.mktemp("runs") / "small"
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        results = train.main(["--timesteps", "2000", "--logdir", str(logdir), *SMALL])
    return logdir, out.getvalue(), results


# ---------------------------------------------------------------------------------------------
# train.py --logdir D where D already holds a run
# ---------------------------------------------------------------------------------------------
def test_a_second_run_into_the_same_logdir_is_refused_and_changes_no_file(small_run, capsys):
    logdir, _, _ = small_run
    manifest = json.loads((logdir / "run.json").read_text())
    assert manifest["status"] == "completed" and manifest["seed"] == 0 and manifest["config"]["algo"] == "ppo"
    assert manifest["command"].startswith("python train.py --timesteps 2000") and manifest["ended"]
    assert manifest["package_version"] == uav_pursuit_env.__version__
    before = tree_digest(logdir)
    err = usage_error(capsys, ["--timesteps", "2000", "--logdir", str(logdir), *SMALL])
    assert "already holds a run (completed" in err and "--resume" in err and "--overwrite" in err
    err = usage_error(capsys, ["--logdir", str(logdir), "--resume"])
    assert "is complete" in err and "final_model.zip" in err
    assert tree_digest(logdir) == before


def test_a_non_empty_directory_is_refused_and_overwrite_replaces_only_a_run(small_run, tmp_path, capsys):
    logdir, _, _ = small_run
    busy = tmp_path / "busy"
    busy.mkdir()
    (busy / "notes.txt").write_text("mine")
    assert "is not empty" in usage_error(capsys, ["--logdir", str(busy), *SMALL])
    assert "did not write ['notes.txt']" in usage_error(capsys, ["--logdir", str(busy), "--overwrite", *SMALL])
    assert (busy / "notes.txt").read_text() == "mine"
    copy = tmp_path / "copy"
    shutil.copytree(logdir, copy)
    (copy / "checkpoints" / "model_999_steps.zip").write_text("an old run's file")
    assert "--resume continues a run with the arguments it was started with" in usage_error(
        capsys, ["--logdir", str(copy), "--overwrite", "--resume"])
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        train.main(["--timesteps", "2000", "--logdir", str(copy), "--overwrite", *SMALL])
    assert out.getvalue().splitlines()[0].startswith(f"[train] replacing the run in {copy}")
    assert not (copy / "checkpoints" / "model_999_steps.zip").exists()  # the old run's outputs went first
    assert json.loads((copy / "run.json").read_text())["status"] == "completed"


# ---------------------------------------------------------------------------------------------
# two runs started into one empty logdir at the same moment
# ---------------------------------------------------------------------------------------------
def open_run(logdir: Path) -> rundir.RunDirectory:
    """A run directory opened as train.py opens one (a manifest of nothing in particular)."""
    return rundir.RunDirectory.open(rundir.plan(logdir), [], "sb3", {}, 0, {}, {"requested": 1, "target": 1, "done": 0})


def test_two_runs_started_into_one_empty_logdir_at_once_the_second_is_refused(tmp_path):
    logdir = tmp_path / "run"
    argv = ["--timesteps", "2000", "--logdir", str(logdir), *SMALL]
    learner, first, recorded, episodes = train.prepare(argv)
    _, second, _, _ = train.prepare(argv)
    assert first.plan.mode == second.plan.mode == "new"  # both found the logdir empty
    refusals = []

    def learn_while_the_second_starts(job, session):
        with pytest.raises(rundir.Refused) as exc:
            training.train(learner, second, recorded, episodes, progress_bar=False)
        refusals.append(str(exc.value))
        return learner.learn(job, session)

    training.train(dataclasses.replace(learner, learn=learn_while_the_second_starts), first, recorded, episodes,
                   progress_bar=False)
    assert refusals[0].startswith(f"logdir {str(logdir)!r} is in use by another run (pid {os.getpid()} on host "
                                  f"{socket.gethostname()!r}, since ")
    assert json.loads((logdir / "run.json").read_text())["status"] == "completed"
    before = tree_digest(logdir)
    with pytest.raises(rundir.Refused, match=r"already holds a run \(completed"):  # it checked before the first wrote
        training.train(learner, second, recorded, episodes, progress_bar=False)
    assert tree_digest(logdir) == before and not (logdir / rundir.LOCK).exists()
    second.job.venv.close()


def test_a_logdir_in_use_is_refused_before_any_work_and_its_lock_goes_when_the_run_ends(tmp_path, capsys):
    logdir = tmp_path / "run"
    run = open_run(logdir)
    assert json.loads((logdir / rundir.LOCK).read_text())["pid"] == os.getpid()
    (logdir / "run.json").unlink()  # the moment after the lock is taken, before the manifest is written
    err = usage_error(capsys, ["--logdir", str(logdir), *SMALL])
    assert f"is in use by another run (pid {os.getpid()}" in err and str(logdir / rundir.LOCK) in err
    run.finish("aborted")  # a second Ctrl-C
    assert not (logdir / rundir.LOCK).exists()
    crashing = tmp_path / "crash"
    learner, prepared, recorded, episodes = train.prepare(["--timesteps", "2000", "--logdir", str(crashing), *SMALL])

    def crash(job, session):
        raise RuntimeError("out of disk")

    with pytest.raises(RuntimeError, match="out of disk"):
        training.train(dataclasses.replace(learner, learn=crash), prepared, recorded, episodes, progress_bar=False)
    assert json.loads((crashing / "run.json").read_text())["status"] == "failed"
    assert not (crashing / rundir.LOCK).exists()
    prepared.job.venv.close()


def test_the_stale_lock_of_a_dead_process_is_taken_over_and_one_from_another_host_is_not(tmp_path, capsys):
    finished = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    dead = int(finished.stdout)
    logdir = tmp_path / "run"
    logdir.mkdir()
    stale = {"pid": dead, "host": socket.gethostname(), "started": "2020-01-01T00:00:00+00:00"}
    (logdir / rundir.LOCK).write_text(json.dumps(stale))
    assert rundir.plan(logdir).mode == "new"  # a directory holding only a stale lock is empty
    run = open_run(logdir)
    err = capsys.readouterr().err
    assert f"taking over the lock of pid {dead} on host {socket.gethostname()!r}" in err and "no longer runs" in err
    assert json.loads((logdir / rundir.LOCK).read_text())["pid"] == os.getpid()
    run.finish("completed")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (elsewhere / rundir.LOCK).write_text(json.dumps({**stale, "pid": 1, "host": "another-machine"}))
    with pytest.raises(rundir.Refused, match="pid 1 on host 'another-machine'.*remove it"):
        open_run(elsewhere)
    assert json.loads((elsewhere / rundir.LOCK).read_text())["host"] == "another-machine"


# ---------------------------------------------------------------------------------------------
# Ctrl-C during model.learn
# ---------------------------------------------------------------------------------------------
def start_training(logdir: Path) -> subprocess.Popen:
    env = {**os.environ, "MPLBACKEND": "Agg", "PYTHONUNBUFFERED": "1"}
    return subprocess.Popen([sys.executable, str(ROOT / "train.py"), *LONG, "--logdir", str(logdir)], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def wait_for_checkpoint(process: subprocess.Popen, logdir: Path, timeout: float = 120.0) -> None:
    deadline = time.monotonic() + timeout
    while not list((logdir / "checkpoints").glob("model_*_steps.zip")):
        assert process.poll() is None, process.communicate()
        assert time.monotonic() < deadline, "no checkpoint"
        time.sleep(0.01)


def test_ctrl_c_saves_the_model_and_the_curve_and_the_run_resumes(tmp_path, capsys):
    logdir = tmp_path / "run"
    process = start_training(logdir)
    wait_for_checkpoint(process, logdir)
    process.send_signal(signal.SIGINT)
    out, err = process.communicate(timeout=120)
    assert process.returncode == rundir.INTERRUPTED_EXIT, err
    assert "Traceback" not in err and "Ctrl-C" in err
    assert f"python train.py --logdir {logdir} --resume" in out
    manifest = json.loads((logdir / "run.json").read_text())
    done = manifest["timesteps"]["done"]
    assert manifest["status"] == "interrupted" and manifest["ended"] and 384 <= done < 7680 and done % 384 == 0
    model, _ = sb3.load_model(logdir / "final_model.zip")
    assert model.num_timesteps == done  # counts what it was trained on: whole rollouts
    curve = json.loads((logdir / "evaluations.json").read_text())
    assert curve["timesteps"][0] == 0 and curve["timesteps"][-1] <= done
    results = train.main(["--logdir", str(logdir), "--resume", "--no-progress-bar"])
    assert capsys.readouterr().out.splitlines()[0] == (f"[train] resuming the interrupted run in {logdir} at {done:,} "
                                                       f"of 7,680 agent timesteps")
    manifest = json.loads((logdir / "run.json").read_text())
    assert manifest["status"] == "completed" and manifest["timesteps"]["done"] == 7680 == results["timesteps"]
    assert [s["status"] for s in manifest["sessions"]] == ["interrupted", "completed"]
    assert manifest["sessions"][1]["from_timesteps"] == done
    curve = json.loads((logdir / "evaluations.json").read_text())
    assert curve["timesteps"][-1] == 7680 and curve["timesteps"] == sorted(set(curve["timesteps"]))
    assert (logdir / "results.md").is_file() and not list(logdir.glob(TEMP_PREFIX + "*"))


def test_a_second_ctrl_c_exits_at_once(tmp_path):
    logdir = tmp_path / "run"
    process = start_training(logdir)
    wait_for_checkpoint(process, logdir)
    process.send_signal(signal.SIGINT)
    time.sleep(0.05)
    process.send_signal(signal.SIGINT)
    out, err = process.communicate(timeout=60)
    assert process.returncode == rundir.INTERRUPTED_EXIT and "second Ctrl-C" in err
    assert json.loads((logdir / "run.json").read_text())["status"] == "aborted"
    assert not (logdir / rundir.LOCK).exists()  # released on the way out


def press_ctrl_c_at(monkeypatch, timesteps: int) -> None:
    """Send this process a SIGINT (a user's Ctrl-C) at the first rollout that starts at or after
    ``timesteps``, while ``monkeypatch`` holds."""
    if threading.current_thread() is not threading.main_thread():
        pytest.skip("Ctrl-C is handled in the main thread only")
    rollout_start = sb3.Progress._on_rollout_start

    def pressing(progress):
        rollout_start(progress)
        if progress.num_timesteps >= timesteps and not progress.stop():
            os.kill(os.getpid(), signal.SIGINT)

    monkeypatch.setattr(sb3.Progress, "_on_rollout_start", pressing)


def exit_raising(status: int) -> None:
    """``os._exit`` as an exception pytest can catch."""
    raise SystemExit(status)


def test_a_bare_resume_after_a_second_ctrl_c_once_the_final_model_was_saved_continues_from_it(tmp_path,
                                                                                            monkeypatch):
    logdir = tmp_path / "run"
    with monkeypatch.context() as patch:
        press_ctrl_c_at(patch, 768)
        # the second Ctrl-C while the interrupted run plots its curve: its final model is saved
        patch.setattr(training, "plot_learning_curves", lambda *args: os.kill(os.getpid(), signal.SIGINT))
        patch.setattr(os, "_exit", exit_raising)
        with pytest.raises(SystemExit) as exc:
            train.main([*LONG, "--checkpoint-freq", "7680", "--logdir", str(logdir)])
    assert exc.value.code == rundir.INTERRUPTED_EXIT
    final = logdir / "final_model.zip"
    done = sb3.load_model(final)[0].num_timesteps
    assert json.loads((logdir / "run.json").read_text())["status"] == "aborted"
    assert done == 768 and not list(logdir.glob("checkpoints/*"))  # only the final model holds the training
    _, prepared, _, _ = train.prepare(["--logdir", str(logdir), "--resume", "--no-progress-bar"])
    assert prepared.job.config.train["resume"] == str(final) and prepared.start == done
    prepared.job.venv.close()


def test_the_printed_resume_command_is_shell_quoted_and_resumes_the_run(tmp_path, monkeypatch, capsys):
    logdir = tmp_path / "Bob's run dir"
    argv = [*LONG, "--timesteps", "1536", "--logdir", str(logdir)]
    with monkeypatch.context() as patch:
        press_ctrl_c_at(patch, 768)
        with pytest.raises(SystemExit) as exc:
            train.main(argv)
    assert exc.value.code == rundir.INTERRUPTED_EXIT
    command = capsys.readouterr().out.strip().splitlines()[-1].strip()
    assert shlex.split(command) == ["python", "train.py", "--logdir", str(logdir), "--resume"], command
    assert shlex.split(json.loads((logdir / "run.json").read_text())["command"]) == ["python", "train.py", *argv]
    results = train.main([*shlex.split(command)[2:], "--no-progress-bar"])
    assert results["timesteps"] == 1536 and json.loads((logdir / "run.json").read_text())["status"] == "completed"


def test_the_command_that_trains_on_from_a_model_is_shell_quoted(tmp_path):
    logdir = tmp_path / "Bob's \"run\""
    started = ["python", "train.py", "--algo", "mappo", "--logdir", str(logdir)]
    run = rundir.RunDirectory(rundir.Plan(logdir, "new"), {"command": shlex.join(started),
                                                           "timesteps": {"done": 768, "target": 3072}})
    torchrl_like = dataclasses.replace(learners.find("ppo"), final_model="final_model.pt", continue_from=None)
    assert shlex.split(training.next_command(run, torchrl_like)) == [
        *started, "--resume", str(logdir / "final_model.pt"), "--logdir", "NEW_DIR", "--timesteps", "2304"]
    assert shlex.split(training.next_command(run, learners.find("ppo"))) == [
        "python", "train.py", "--logdir", str(logdir), "--resume"]


# ---------------------------------------------------------------------------------------------
# --resume X.zip whose config is intact but whose model is damaged
# ---------------------------------------------------------------------------------------------
def rewrite_entry(source: Path, target: Path, entry: str, data: bytes) -> Path:
    """``source`` with ``entry`` replaced by ``data`` (a sound zip holding a damaged model)."""
    with zipfile.ZipFile(source) as old, zipfile.ZipFile(target, "w") as new:
        for item in old.infolist():
            new.writestr(item, data if item.filename == entry else old.read(item.filename))
    return target


def flip_bytes(source: Path, target: Path, entry: str) -> Path:
    """``source`` with bytes inside ``entry``'s stored data overwritten: its CRC no longer matches."""
    raw = bytearray(source.read_bytes())
    with zipfile.ZipFile(source) as archive:
        offset = archive.getinfo(entry).header_offset
    name_length, extra_length = (int.from_bytes(raw[offset + k: offset + k + 2], "little") for k in (26, 28))
    start = offset + 30 + name_length + extra_length  # the entry's data, after its local header
    raw[start + 100: start + 110] = bytes(b ^ 0xFF for b in raw[start + 100: start + 110])
    target.write_bytes(bytes(raw))
    return target


def test_a_damaged_checkpoint_is_refused_before_the_logdir_exists(small_run, tmp_path, capsys):
    final = small_run[0] / "final_model.zip"
    damaged = [rewrite_entry(final, tmp_path / "policy.zip", "policy.pth", b"not a torch file"),
               rewrite_entry(final, tmp_path / "data.zip", "data", b"{not json"),
               flip_bytes(final, tmp_path / "crc.zip", "policy.pth")]
    for path in damaged[:2]:  # a sound archive, an intact config entry: only loading finds the damage
        assert sb3.read_config(path).algo == "ppo"
    with pytest.raises(ValueError, match="'policy.pth' fails its CRC check"):
        sb3.read_config(damaged[2])
    for path in damaged:
        new = tmp_path / f"new-{path.stem}"
        err = usage_error(capsys, ["--resume", str(path), "--logdir", str(new), *SMALL])
        assert f"model file {str(path)!r} is damaged" in err, err
        assert not new.exists()
        err = usage_error(capsys, ["--policy", str(path), "--episodes", "1"], evaluate_mod.main)
        assert "is damaged" in err, err


# ---------------------------------------------------------------------------------------------
# a resumed SAC run, a resumed RLlib run
# ---------------------------------------------------------------------------------------------
#: SAC on 3 sub-envs (one episode of 3 chasers), a small network and buffer: 3 agent timesteps a rollout.
SAC_TINY = ["--algo", "sac", "--n-envs", "1", "--max-steps", "50", "--obs-mode", "truth", "--timesteps", "1500",
            "--hp", "learning_starts=60", "--hp", "batch_size=32", "--hp", "gradient_steps=1",
            "--hp", "buffer_size=3000", "--hp", 'policy_kwargs={"net_arch":[32,32]}', "--checkpoint-freq", "300",
            "--eval-freq", "1500", "--val-episodes", "1", "--eval-episodes", "1", "--no-progress-bar"]


def test_a_resumed_sac_run_keeps_its_replay_buffer_and_its_reward_statistics(tmp_path, monkeypatch):
    logdir = tmp_path / "sac"
    kept = {}
    save_policy = sb3.save_policy

    def saving(model, path, config):
        kept.update(buffer=model.replay_buffer.size(), rewards=model.get_env().ret_rms.count)
        return save_policy(model, path, config)

    with monkeypatch.context() as patch:
        press_ctrl_c_at(patch, 600)
        patch.setattr(sb3, "save_policy", saving)
        with pytest.raises(SystemExit):
            train.main([*SAC_TINY, "--logdir", str(logdir)])
    manifest = json.loads((logdir / "run.json").read_text())
    record = manifest["replay_buffer"]
    assert record["timesteps"] == manifest["timesteps"]["done"] >= 600 and kept["buffer"] > 0
    assert record["sha256"] == hashlib.sha256((logdir / record["path"]).read_bytes()).hexdigest()
    _, prepared, _, _ = train.prepare(["--logdir", str(logdir), "--resume"])
    model, venv = prepared.job.model, prepared.job.venv
    assert model.replay_buffer.size() == kept["buffer"] and venv.ret_rms.count == kept["rewards"] > 1
    venv.close()
    (logdir / record["path"]).write_bytes(b"edited")  # a buffer that is not the one the run saved is not unpickled
    _, prepared, _, _ = train.prepare(["--logdir", str(logdir), "--resume"])
    assert prepared.job.model.replay_buffer.size() == 0
    assert any("starts with an empty replay buffer" in note and "sha256" in note for note in prepared.notes)
    prepared.job.venv.close()


def test_rllib_runs_refuse_resume_with_the_reason(tmp_path, capsys):
    with pytest.raises(ValueError, match="RLlib runs cannot be resumed: "):
        train.prepare(["--backend", "rllib", "--resume", str(tmp_path / "checkpoint"), "--logdir", str(tmp_path / "b")])
    logdir = tmp_path / "a"
    logdir.mkdir()
    manifest = {"status": "interrupted", "argv": ["--backend", "rllib", "--logdir", str(logdir)],
                "timesteps": {"requested": 1, "target": 1, "done": 0}}
    (logdir / "run.json").write_text(json.dumps(manifest))
    assert "RLlib runs cannot be resumed: " in usage_error(capsys, ["--logdir", str(logdir), "--resume"])
    assert not (tmp_path / "b").exists()


# ---------------------------------------------------------------------------------------------
# a model file swapped or edited after its run
# ---------------------------------------------------------------------------------------------
def test_the_manifest_records_every_model_with_its_sha256_and_an_unrecorded_model_warns(small_run, tmp_path):
    logdir = small_run[0]
    models = json.loads((logdir / "run.json").read_text())["models"]
    written = [logdir / "final_model.zip", logdir / "best_model.zip", *(logdir / "checkpoints").glob("*.zip")]
    assert sorted(models) == sorted(str(path.relative_to(logdir)) for path in written)
    for name, record in models.items():
        assert record["sha256"] == hashlib.sha256((logdir / name).read_bytes()).hexdigest()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a model its run records loads without a word
        for path in written:
            sb3.load_model(path)
    copy = tmp_path / "elsewhere" / "final_model.zip"
    copy.parent.mkdir()
    shutil.copy(logdir / "final_model.zip", copy)
    with pytest.warns(UserWarning, match=r"no run\.json beside it records its sha256") as caught:
        sb3.load_model(copy)
    assert len(caught) == 1 and "\n" not in str(caught[0].message)
    edited = tmp_path / "edited"
    shutil.copytree(logdir, edited)
    with zipfile.ZipFile(edited / "checkpoints" / f"model_{ROLLOUT}_steps.zip", "a") as archive:
        archive.comment = b"edited after the run"
    with pytest.warns(UserWarning, match="not the file its run wrote"):
        sb3.load_model(edited / "checkpoints" / f"model_{ROLLOUT}_steps.zip")


# ---------------------------------------------------------------------------------------------
# --hp learning_rate=abc, --hp foo=1, --hp n_steps=0
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("hp, message", [
    ("learning_rate=abc", "--hp learning_rate must be a real number, got str 'abc'"),
    ("foo=1", "--hp foo is not a PPO hyperparameter; expected one of ["),
    ("n_steps=0", "--hp n_steps must lie in [1, inf], got 0"),
    ("gamma=1.5", "--hp gamma must lie in [0, 1], got 1.5"),
    ("batch_size=1", "--hp batch_size must lie in [2, inf], got 1"),
    ("rollout_buffer_class=1", "--hp rollout_buffer_class takes a Python object"),
    ("policy_kwargs=3", "--hp policy_kwargs must be a JSON object"),
    ("policy_kwargs={\"net_arch\":\"wide\"}", "Stable-Baselines3 refused the hyperparameters"),
])
def test_bad_hyperparameters_are_refused_before_the_logdir_exists(tmp_path, capsys, hp, message):
    logdir = tmp_path / "run"
    err = usage_error(capsys, ["--hp", hp, "--timesteps", "2000", "--logdir", str(logdir), *SMALL[:6]])
    assert message in err, err
    assert not logdir.exists()


@pytest.mark.parametrize("argv, key", [
    (["--hp", "n_steps=1000000000"], "--hp n_steps"),
    (["--algo", "sac", "--hp", "buffer_size=1000000000000"], "--hp buffer_size"),
    (["--algo", "mappo", "--hp", "rollout_steps=1000000000"], "--hp rollout_steps"),
])
def test_a_buffer_larger_than_the_memory_bound_is_refused_before_the_logdir_exists(tmp_path, argv, key):
    if "mappo" in argv:
        pytest.importorskip("torchrl")
    logdir = tmp_path / "run"
    with pytest.raises(ValueError) as exc:
        train.prepare([*argv, "--logdir", str(logdir)])
    message = str(exc.value)
    assert message.startswith(key) and "more than the bound of" in message and "of this machine's" in message, message
    assert not logdir.exists()


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_the_memory_estimate_is_what_stable_baselines3_allocates(tmp_path, algo):
    _, prepared, _, _ = train.prepare(["--algo", algo, "--timesteps", "200000", "--logdir", str(tmp_path / "run"),
                                       *SMALL[:6]])
    model = prepared.job.model
    buffer = model.rollout_buffer if algo == "ppo" else model.replay_buffer
    allocated = sum(value.nbytes for value in vars(buffer).values() if isinstance(value, np.ndarray))
    assert sb3.buffer_bytes(algo, prepared.job.config.hyperparameters, model.get_env().num_envs,
                            model.observation_space.shape[0], model.action_space.shape[0]) == allocated
    prepared.job.venv.close()


def test_sac_hyperparameters_and_its_learning_start_are_checked(tmp_path, capsys):
    base = ["--algo", "sac", "--logdir", str(tmp_path / "run"), *SMALL[:6]]
    assert "--hp train_freq must lie in [1, inf], got 0" in usage_error(capsys, [*base, "--hp", "train_freq=0"])
    assert "'auto_<positive initial value>'" in usage_error(capsys, [*base, "--hp", "ent_coef=auto_x"])
    assert "no gradient step would be taken" in usage_error(capsys, [*base, "--timesteps", "5000"])
    assert not (tmp_path / "run").exists()


# ---------------------------------------------------------------------------------------------
# baselines.evaluate --video / --json into a read-only or missing directory
# ---------------------------------------------------------------------------------------------
@pytest.fixture
def no_episodes(monkeypatch):
    """Fail the test if an evaluation starts."""
    def refuse(*args, **kwargs):
        raise AssertionError("an evaluation ran before the output paths were checked")
    monkeypatch.setattr(evaluate_mod, "evaluate_many", refuse)


def test_evaluate_checks_its_output_paths_before_the_first_episode(read_only_dir, tmp_path, capsys, no_episodes):
    base = ["--policy", "scripted", "--episodes", "1"]
    for flag, name in (("--video", "v.gif"), ("--json", "r.json"), ("--markdown", "t.md"), ("--plot", "d.png")):
        err = usage_error(capsys, [*base, flag, str(read_only_dir / name)], evaluate_mod.main)
        assert f"{flag} {str(read_only_dir / name)!r} is not writable" in err, err
    missing = tmp_path / "nonexistent"
    err = usage_error(capsys, [*base, "--video", str(missing / "v.gif")], evaluate_mod.main)
    assert f"directory {str(missing)!r} does not exist" in err
    assert not missing.exists()
    assert "must end with .gif or .mp4" in usage_error(capsys, [*base, "--video", str(tmp_path / "v.avi")],
                                                       evaluate_mod.main)
    assert "holds no evaluations.json" in usage_error(capsys, [*base, "--curves", str(tmp_path)], evaluate_mod.main)


def test_record_episode_checks_its_path_before_the_episode(tmp_path):
    from uav_pursuit_env.envs.render import record_episode

    env = uav_pursuit_env.parallel_env(render_mode="rgb_array", max_steps=3)
    calls = []

    def policy(observations):
        calls.append(observations)
        return {a: np.zeros(env.action_space(a).shape, np.float32) for a in observations}

    with pytest.raises(ValueError, match="does not exist"):
        record_episode(env, policy, tmp_path / "missing" / "e.gif")
    assert not calls and not (tmp_path / "missing").exists()


def test_a_failed_video_rewrite_leaves_the_previous_video_whole(tmp_path, monkeypatch):
    iio = pytest.importorskip("imageio.v3")
    from uav_pursuit_env.envs.render import save_episode

    frames = [np.full((24, 32, 3), 60 * k, np.uint8) for k in range(4)]
    path = save_episode(frames, tmp_path / "episode.gif")
    before = path.read_bytes()

    def disk_full(target, *args, **kwargs):
        Path(target).write_bytes(before[:10])  # the first bytes, then the disk fills up
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(iio, "imwrite", disk_full)
    with pytest.raises(OSError, match="No space left"):
        save_episode(frames[::-1], path)
    assert path.read_bytes() == before and [p.name for p in tmp_path.iterdir()] == ["episode.gif"]


# ---------------------------------------------------------------------------------------------
# reproduce --out into a read-only directory or onto a file
# ---------------------------------------------------------------------------------------------
def test_reproduce_checks_out_before_any_task(read_only_dir, tmp_path, monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("a task ran before --out was checked")
    monkeypatch.setattr(rp, "run_tasks", refuse)
    blocker = tmp_path / "existing_file"
    blocker.write_text("x")
    for out, message in ((read_only_dir / "sub", "is not writable"), (blocker, "exists and is not a directory"),
                         (blocker / "sub", "is not a directory")):
        with pytest.raises(SystemExit) as exc:
            rp.main(["--case", "thesis_3_1_case1", "--runs", "1", "--out", str(out), "--no-progress", "--jobs", "1"])
        assert f"--out {str(out)!r}" in str(exc.value) and message in str(exc.value)


def test_reproduce_refuses_to_replace_a_previous_run_unless_overwrite(tmp_path, monkeypatch):
    out = tmp_path / "out"
    out.mkdir()
    (out / "results.md").write_text("# the table, edited by hand\n")
    (out / "thesis_4_2_topology1_trajectory.png").write_bytes(b"a figure of an earlier run")
    (out / "notes.txt").write_text("mine")
    argv = ["--case", "thesis_3_1_case1", "--runs", "1", "--out", str(out), "--no-progress", "--jobs", "1"]
    with monkeypatch.context() as patch:
        patch.setattr(rp, "run_tasks", lambda *args, **kwargs: pytest.fail("a task ran before --out was checked"))
        with pytest.raises(SystemExit) as exc:
            rp.main(argv)
    message = str(exc.value)
    assert message.startswith(f"--out {str(out)!r} already holds the outputs of a reproduce run (results.md, "
                              f"thesis_4_2_topology1_trajectory.png)") and "pass --overwrite" in message, message
    assert (out / "results.md").read_text() == "# the table, edited by hand\n"
    assert rp.main([*argv, "--overwrite"]) == 0
    assert "| thesis_3_1_case1 | 3.1 | improved |" in (out / "results.md").read_text()
    assert not (out / "thesis_4_2_topology1_trajectory.png").exists()  # the earlier run's outputs went first
    assert (out / "notes.txt").read_text() == "mine" and (out / "thesis_3_1_case1_trajectory.png").is_file()


# ---------------------------------------------------------------------------------------------
# env.render() before reset() or after close()
# ---------------------------------------------------------------------------------------------
def test_render_outside_an_episode_is_a_clear_error():
    env = uav_pursuit_env.parallel_env(render_mode="rgb_array", max_steps=3)
    with pytest.raises(RuntimeError, match=r"render\(\) called before reset\(\)"):
        env.render()
    env.reset(seed=0)
    assert env.render().shape == (480, 640, 3)
    env.close()
    with pytest.raises(RuntimeError, match=r"render\(\) called after close\(\)"):
        env.render()
    env.reset(seed=0)  # a new episode can be drawn again
    assert env.render().shape == (480, 640, 3)
    env.close()
    single = PursuitEnv(render_mode="rgb_array")
    with pytest.raises(RuntimeError, match="before reset"):
        single.render()


# ---------------------------------------------------------------------------------------------
# rows: --timesteps 2000 (rounded to whole rollouts, checkpoints per rollout); --timesteps 1e22
# ---------------------------------------------------------------------------------------------
def test_timesteps_are_rounded_to_whole_rollouts_and_said_so(small_run):
    logdir, out, results = small_run
    lines = out.splitlines()
    assert lines[0] == f"[train] new run in {logdir}"
    assert lines[1] == f"[train] --timesteps 2,000 -> {ROLLOUT:,}: PPO trains in whole rollouts of {ROLLOUT:,} agent timesteps"
    assert f"{ROLLOUT:,} agent timesteps from 0" in lines[2]
    assert results["timesteps"] == ROLLOUT
    assert [p.name for p in (logdir / "checkpoints").iterdir()] == [f"model_{ROLLOUT}_steps.zip"]  # one per rollout at most
    manifest = json.loads((logdir / "run.json").read_text())
    assert manifest["timesteps"] == {"requested": 2000, "target": ROLLOUT, "done": ROLLOUT}


@pytest.mark.parametrize("args, message", [
    (["--timesteps", "1e22"], "--timesteps must be at most 10,000,000,000 agent timesteps"),
    (["--timesteps", str(10**22)], "--timesteps must be at most 10,000,000,000 agent timesteps"),
    (["--checkpoint-freq", "1e22"], "--checkpoint-freq must be at most 10,000,000,000"),
    (["--timesteps", "2.5"], "expected a whole number"),
    (["--backend", "rllib", "--timesteps", "1e22"], "--timesteps must be at most"),
])
def test_timesteps_that_cannot_finish_are_refused(tmp_path, capsys, args, message):
    logdir = tmp_path / "run"
    assert message in usage_error(capsys, [*args, "--logdir", str(logdir)])
    assert not logdir.exists()


def test_timesteps_take_scientific_notation():
    assert options.count("3e6") == 3_000_000 and options.count("7680") == 7680


# ---------------------------------------------------------------------------------------------
# an action as a torch tensor with requires_grad=True
# ---------------------------------------------------------------------------------------------
def test_tensors_that_require_grad_are_refused_with_a_type_error():
    env = uav_pursuit_env.parallel_env(max_steps=5)
    env.reset(seed=0)
    dim = env.action_space("chaser_0").shape[0]
    before = env.world.chasers.copy()
    grad = {a: torch.zeros(dim, requires_grad=True) for a in env.agents}
    with pytest.raises(TypeError, match="action for chaser_0 is a Tensor that requires grad.*detach"):
        env.step(grad)
    np.testing.assert_array_equal(env.world.chasers, before)
    _, rewards, *_ = env.step({a: torch.zeros(dim) for a in env.agents})  # plain CPU tensors are data
    world = PursuitWorld(make_scenario("cooperative"), 2)
    world.seed(0)
    world.reset()
    with pytest.raises(TypeError, match="actions is a Tensor that requires grad"):
        world.step(torch.zeros((2, 3, world.action_dim), requires_grad=True))
    single = gymnasium.make("uav_pursuit_env/Pursuit-v0")
    single.reset(seed=0)
    with pytest.raises(TypeError, match="requires grad"):
        single.step(torch.zeros(single.action_space.shape, requires_grad=True))


# ---------------------------------------------------------------------------------------------
# --device cuda on a machine without CUDA
# ---------------------------------------------------------------------------------------------
def test_cuda_without_cuda_is_refused(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    logdir = tmp_path / "run"
    for device in ("cuda", "cuda:1"):
        err = usage_error(capsys, ["--device", device, "--logdir", str(logdir), *SMALL])
        assert f"--device {device!r}: CUDA is not available on this machine" in err
    assert "--device must be one of cpu, cuda, cuda:N, mps or auto" in usage_error(
        capsys, ["--device", "meta", "--logdir", str(logdir)])
    assert not logdir.exists()
    _, prepared, _, _ = train.prepare(["--device", "auto", "--timesteps", "2000", "--logdir", str(logdir), *SMALL])
    assert prepared.job.config.train["device"] == "cpu"  # auto: what it resolves to is recorded
