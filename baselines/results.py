"""A training run's final evaluation: random, scripted and the trained policy on the same held-out
episodes, the table printed and written (``results.json``, ``results.md``) and the learning curve
drawn (``learning_curve.png``) into the run directory.

Its summary line: the **return gap closed**, ``(R_model - R_random) / (R_scripted - R_random)``
of the mean returns (0: no better than random, 1: as good as the scripted controller), and the
model's **last-quarter distance** to slot as a multiple of the scripted controller's (see
:mod:`baselines.episodes` for the metrics). A trained target agent (the pursuit-evasion game's
evader, :func:`report_target`) is measured by the distance it forces on the chasers it trained
against, as a multiple of what the random target and the heuristic ``EvasiveTarget`` force.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from uav_pursuit_env.checks import atomic_write

from . import rundir
from .episodes import TEST_SEED, Evaluation, evaluate
from .evaluate import format_table, load, plot_learning_curves
from .validation import CURVE


def report(logdir: Path, label: str, backend: str, scenario: str, overrides: Mapping[str, Any], policy: Any,
           model: str, *, episodes: int, description: str, train_seconds: float,
           record: Mapping[str, Any], target: Any = None) -> dict[str, Any]:
    """Evaluate random, scripted and the trained ``policy`` (saved as ``model``, trained for
    ``overrides`` of ``scenario`` and those it carries) on ``episodes`` held-out episodes (in a
    pursuit-evasion game, against the frozen ``target`` it trained against); write
    ``results.json`` (``record`` and the evaluations) and ``results.md`` into ``logdir``, draw the
    learning curve if the run has one; print the table. Returns the results."""
    started = time.time()
    evaluations = []
    for spec in ("random", "scripted"):
        name, reference, env_overrides = load(spec, scenario, **overrides)
        evaluations.append(evaluate(reference, scenario, episodes, TEST_SEED, name=name, target=target, **env_overrides))
    evaluations.append(evaluate(policy, scenario, episodes, TEST_SEED, name=label, target=target,
                                **{**overrides, **policy.overrides}))
    random_ev, scripted_ev, model_ev = evaluations
    s_r, s_s, s_m = random_ev.summary(), scripted_ev.summary(), model_ev.summary()
    gap = (s_m["return"][0] - s_r["return"][0]) / (s_s["return"][0] - s_r["return"][0])
    lq_ratio = s_m["last_quarter_distance"][0] / s_s["last_quarter_distance"][0]
    summary = (f"return gap closed: {100 * gap:.1f} % of random -> scripted; "
               f"last-quarter distance: {lq_ratio:.2f} x scripted's")
    figures = {"return_gap_fraction": gap, "last_quarter_distance_ratio": lq_ratio}
    return _write(logdir, label, backend, scenario, model, evaluations, figures, summary, [random_ev, scripted_ev],
                  episodes=episodes, description=description, train_seconds=train_seconds, started=started,
                  record=record)


#: The target programs a learned evader is compared with (``target_program`` names): today's
#: random schedule and the heuristic evader.
TARGET_REFERENCES = ("random", "evasive")


def report_target(logdir: Path, label: str, backend: str, scenario: str, overrides: Mapping[str, Any], policy: Any,
                  model: str, *, chasers: str, episodes: int, description: str, train_seconds: float,
                  record: Mapping[str, Any]) -> dict[str, Any]:
    """The final evaluation of a trained target agent ``policy``: the ``chasers`` it trained against
    (a :func:`~baselines.evaluate.load` spec) on ``episodes`` held-out episodes against each of
    :data:`TARGET_REFERENCES` and against ``policy``; the headline is the chasers' last-quarter
    distance against ``policy`` as a multiple of theirs against the heuristic ``EvasiveTarget``.
    Written and printed as :func:`report` does; the table's return is the chasers'."""
    started = time.time()
    evaluations = []
    for program in TARGET_REFERENCES:
        _, reference, env_overrides = load(chasers, scenario, **overrides, target_program=program)
        evaluations.append(evaluate(reference, scenario, episodes, TEST_SEED, name=f"{chasers} vs {program} target",
                                    **env_overrides))
    _, reference, env_overrides = load(chasers, scenario, **overrides)
    evaluations.append(evaluate(reference, scenario, episodes, TEST_SEED, name=f"{chasers} vs {label}", target=policy,
                                **env_overrides))
    lq = [e.summary()["last_quarter_distance"][0] for e in evaluations]
    ratios = {program: lq[-1] / value for program, value in zip(TARGET_REFERENCES, lq)}
    summary = (f"the chasers' last-quarter distance against {label}: {lq[-1]:.3g} m, "
               + ", ".join(f"{ratio:.2f} x against the {program} target's" for program, ratio in ratios.items())
               + f"; {label}'s return (zero-sum): {-evaluations[-1].summary()['return'][0]:.1f}")
    figures = {"last_quarter_distance_ratio": ratios}
    return _write(logdir, label, backend, scenario, model, evaluations, figures, summary, [], episodes=episodes,
                  description=description, train_seconds=train_seconds, started=started, record=record)


def _write(logdir: Path, label: str, backend: str, scenario: str, model: str, evaluations: list[Evaluation],
           figures: Mapping[str, Any], summary: str, references: list[Evaluation], *, episodes: int, description: str,
           train_seconds: float, started: float, record: Mapping[str, Any]) -> dict[str, Any]:
    """Write ``results.json`` and ``results.md``, draw the learning curve (with ``references``), print."""
    table = format_table(evaluations)
    total_seconds = train_seconds + time.time() - started
    results = {
        "label": label, "backend": backend, **record, "train_seconds": round(train_seconds, 1),
        "total_seconds": round(total_seconds, 1), "eval": {"episodes": episodes, "seed": TEST_SEED},
        **figures, "table": table, "policies": [e.to_dict() for e in evaluations],
    }
    rundir.write_json(logdir / "results.json", results)
    heading = (f"{label}, {scenario} / {evaluations[-1].settings['obs_mode']}, {description}, train "
               f"{train_seconds / 60:.1f} min (total {total_seconds / 60:.1f} min); evaluation: {episodes} episodes, "
               f"seed {TEST_SEED}")
    atomic_write(logdir / "results.md", f"{heading}\n\n{table}\n\n{summary}\n")
    if (logdir / CURVE).is_file():
        plot_learning_curves([logdir], logdir / "learning_curve.png", references)
    print(f"\n{heading}\n{table}\n{summary}\nwrote {model}, {logdir / 'results.md'}", flush=True)
    return results
