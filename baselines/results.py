"""A training run's final evaluation: random, scripted and the trained policy on the same held-out
episodes, the table printed and written (``results.json``, ``results.md``) and the learning curve
drawn (``learning_curve.png``) into the run directory.

Its summary line: the **return gap closed**, ``(R_model - R_random) / (R_scripted - R_random)``
of the mean returns (0: no better than random, 1: as good as the scripted controller), and the
model's **last-quarter distance** to slot as a multiple of the scripted controller's (see
:mod:`baselines.episodes` for the metrics).
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from uav_pursuit_env.checks import atomic_write

from . import rundir
from .episodes import TEST_SEED, evaluate
from .evaluate import format_table, load, plot_learning_curves
from .validation import CURVE


def report(logdir: Path, label: str, backend: str, scenario: str, overrides: Mapping[str, Any], policy: Any,
           model: str, *, episodes: int, description: str, train_seconds: float,
           record: Mapping[str, Any]) -> dict[str, Any]:
    """Evaluate random, scripted and the trained ``policy`` (saved as ``model``, trained for
    ``overrides`` of ``scenario`` and those it carries) on ``episodes`` held-out episodes; write
    ``results.json`` (``record`` and the evaluations) and ``results.md`` into ``logdir``, draw the
    learning curve if the run has one; print the table. Returns the results."""
    started = time.time()
    evaluations = []
    for spec in ("random", "scripted"):
        name, reference, env_overrides = load(spec, scenario, **overrides)
        evaluations.append(evaluate(reference, scenario, episodes, TEST_SEED, name=name, **env_overrides))
    evaluations.append(evaluate(policy, scenario, episodes, TEST_SEED, name=label, **{**overrides, **policy.overrides}))
    random_ev, scripted_ev, model_ev = evaluations
    s_r, s_s, s_m = random_ev.summary(), scripted_ev.summary(), model_ev.summary()
    gap = (s_m["return"][0] - s_r["return"][0]) / (s_s["return"][0] - s_r["return"][0])
    lq_ratio = s_m["last_quarter_distance"][0] / s_s["last_quarter_distance"][0]
    table = format_table(evaluations)
    total_seconds = train_seconds + time.time() - started
    results = {
        "label": label, "backend": backend, **record, "train_seconds": round(train_seconds, 1),
        "total_seconds": round(total_seconds, 1), "eval": {"episodes": episodes, "seed": TEST_SEED},
        "return_gap_fraction": gap, "last_quarter_distance_ratio": lq_ratio, "table": table,
        "policies": [e.to_dict() for e in evaluations],
    }
    rundir.write_json(logdir / "results.json", results)
    heading = (f"{label}, {scenario} / {model_ev.settings['obs_mode']}, {description}, train {train_seconds / 60:.1f} "
               f"min (total {total_seconds / 60:.1f} min); evaluation: {episodes} episodes, seed {TEST_SEED}")
    summary = (f"return gap closed: {100 * gap:.1f} % of random -> scripted; "
               f"last-quarter distance: {lq_ratio:.2f} x scripted's")
    atomic_write(logdir / "results.md", f"{heading}\n\n{table}\n\n{summary}\n")
    if (logdir / CURVE).is_file():
        plot_learning_curves([logdir], logdir / "learning_curve.png", [random_ev, scripted_ev])
    print(f"\n{heading}\n{table}\n{summary}\nwrote {model}, {logdir / 'results.md'}", flush=True)
    return results
