"""A prepared run's life in its run directory: open it, train through its learner, evaluate, finish.

:func:`train` creates (or clears, or reopens) the logdir as the run's plan says and writes its
manifest, hands the learner a :class:`~baselines.learners.Session`, then evaluates the final model
(:mod:`baselines.results`) and marks the run ``completed``. Ctrl-C: the first asks a learner that
polls for it to stop at its next step -- the final model and the curve so far are kept, the run
is marked ``interrupted`` and what to do next is printed (exit status 130) -- and a second exits at
once (``aborted``); a learner that does not poll is interrupted at once. An error marks it ``failed``.
The run holds its logdir's lock (:class:`baselines.rundir.Lock`) from opening it to its end, however
it ends.
"""

from __future__ import annotations

import contextlib
import shlex
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from uav_pursuit_env.scenarios import make_scenario

from . import learners, rundir
from .evaluate import plot_learning_curves
from .results import report, report_target
from .validation import CURVE


def train(learner: learners.Learner, prepared: learners.Prepared, argv: Sequence[str], eval_episodes: int = 20,
          progress_bar: bool = True) -> dict[str, Any]:
    """Open the logdir (recording the command line ``argv``), train, evaluate on ``eval_episodes``
    held-out episodes; returns the results."""
    run = _open(learner, prepared, argv)
    with _finishing(run, learner):
        stopping = rundir.Interrupts(on_abort=lambda: run.finish("aborted")) if learner.stops_on_request else \
            contextlib.nullcontext()
        with stopping as stop:
            session = learners.Session(run, lambda: stop is not None and stop.requested, progress_bar)
            trained = learner.learn(prepared.job, session)
            if trained.interrupted:
                _stop_interrupted(run, learner)
        scenario = make_scenario(prepared.scenario, **prepared.overrides)
        policy = learner.load_policy(Path(trained.model), scenario=scenario, device="cpu")
        settings = {"episodes": eval_episodes, "description": trained.description,
                    "train_seconds": trained.train_seconds, "record": trained.record}
        if prepared.team == "target":
            results = report_target(run.path, prepared.label, learner.backend, prepared.scenario, prepared.overrides,
                                    policy, trained.model, chasers=prepared.opponent, **settings)
        else:
            target = None if prepared.opponent is None else learners.load_opponent(prepared.opponent, scenario, "chasers")
            results = report(run.path, prepared.label, learner.backend, prepared.scenario, prepared.overrides, policy,
                             trained.model, target=target, **settings)
        run.finish("completed")
        return results


def _open(learner: learners.Learner, prepared: learners.Prepared, argv: Sequence[str]) -> rundir.RunDirectory:
    """Take the logdir's lock, create the logdir as the plan says, write the manifest (status
    ``running``), print the headline; :class:`baselines.rundir.Refused` if another run holds the
    logdir or wrote into it since the plan was made."""
    import uav_pursuit_env

    versions = {"uav_pursuit_env": uav_pursuit_env.__version__, **prepared.versions}
    timesteps = {"requested": prepared.requested, "target": prepared.target, "done": prepared.start}
    run = rundir.RunDirectory.open(prepared.plan, argv, learner.backend, prepared.config, prepared.seed, versions,
                                   timesteps)
    print(run.headline(), flush=True)
    for note in prepared.notes:
        print(f"[train] {note}", flush=True)
    return run


@contextlib.contextmanager
def _finishing(run: rundir.RunDirectory, learner: learners.Learner) -> Iterator[None]:
    """Mark the run ``interrupted`` on a Ctrl-C outside training, ``failed`` on an error."""
    try:
        yield
    except KeyboardInterrupt:
        run.finish("interrupted")
        _interrupted(run, learner)
    except SystemExit:
        raise
    except BaseException as exc:
        run.finish("failed", error=f"{type(exc).__name__}: {exc}")
        raise


def _interrupted(run: rundir.RunDirectory, learner: learners.Learner) -> None:
    """Say what an interrupted run kept and how to go on from it, and exit with status 130."""
    t = run.manifest["timesteps"]
    if learner.final_model is None:
        print(f"[train] interrupted; {learner.family} runs do not resume (checkpoints: {run.path / 'checkpoints'})",
              flush=True)
        raise SystemExit(rundir.INTERRUPTED_EXIT)
    kept = [str(path) for path in (run.path / learner.final_model, run.path / CURVE) if path.is_file()]
    print(f"[train] interrupted at {t['done']:,} of {t['target']:,} agent timesteps; kept "
          f"{', '.join(kept) or 'no model yet'}. ", end="", flush=True)
    if learner.continue_from is None:
        print(f"{learner.family} runs do not continue in place; train on from the model with:", flush=True)
    else:
        print("Resume with:", flush=True)
    print(f"    {next_command(run, learner)}", flush=True)
    raise SystemExit(rundir.INTERRUPTED_EXIT)


def next_command(run: rundir.RunDirectory, learner: learners.Learner) -> str:
    """The shell command (quoted: any logdir round-trips) that goes on from the interrupted ``run``:
    a bare ``--resume`` of it, or, for a learner whose runs do not continue in place, the run's own
    command line starting a new run from its final model with the timesteps left."""
    if learner.continue_from is not None:
        return shlex.join(["python", "train.py", "--logdir", str(run.path), "--resume"])
    t = run.manifest["timesteps"]
    return " ".join([run.manifest["command"], shlex.join(["--resume", str(run.path / learner.final_model), "--logdir",
                                                          "NEW_DIR", "--timesteps", str(t["target"] - t["done"])])])


def _stop_interrupted(run: rundir.RunDirectory, learner: learners.Learner) -> None:
    """After a Ctrl-C saved the final model: plot the curve so far, mark the run, exit (130)."""
    if (run.path / CURVE).is_file():
        plot_learning_curves([run.path], run.path / "learning_curve.png")
    run.finish("interrupted")
    _interrupted(run, learner)
