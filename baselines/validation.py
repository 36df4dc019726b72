"""Validation during training: the policy so far on fixed held-out episodes, the learning curve
``evaluations.json`` and the best model.

A learner calls :meth:`Validation.__call__` at its validation points with its current policy;
each call flies ``episodes`` episodes seeded :data:`~baselines.episodes.VALIDATION_SEED`
(:func:`baselines.episodes.evaluate`), appends every metric's mean and spread to the curve
(written atomically after every point) and saves the model through the learner's callback when
its mean return is the best so far.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from .episodes import VALIDATION_SEED, evaluate
from .rundir import write_json

CURVE = "evaluations.json"
#: Validation points on a run's learning curve by default (one every tenth of it).
VALIDATIONS = 10


class Validation:
    """Validations of one run in ``logdir``: ``label`` names its curve; ``scenario`` and ``overrides``
    the episodes (those the policy trains on); ``t0`` the clock origin of the curve's wall-clock
    times. With ``resume``, the curve already in ``logdir`` is continued, its best return kept.

    In a pursuit-evasion game the policy flies ``team`` against the frozen ``opponent``: a target's
    curve has its own return (the negative of the chasers', the zero-sum reward) and the chasers'
    distances."""

    def __init__(self, logdir: Path, label: str, scenario: str, overrides: Mapping[str, Any], episodes: int,
                 t0: float, resume: bool = False, team: str = "chasers", opponent: Any = None) -> None:
        self.path = Path(logdir) / CURVE
        self.scenario, self.overrides, self.episodes, self.t0 = scenario, dict(overrides), episodes, t0
        self.team, self.opponent = team, opponent
        self.history: dict[str, Any] = json.loads(self.path.read_text()) if resume and self.path.is_file() else \
            {"label": label, "timesteps": [], "wall_clock": []}
        self.best = max(self.history.get("return", {}).get("mean", []), default=-math.inf)

    @staticmethod
    def elapsed(logdir: Path) -> float:
        """The wall-clock seconds of the curve in ``logdir`` so far (0 without one)."""
        path = Path(logdir) / CURVE
        return json.loads(path.read_text())["wall_clock"][-1] if path.is_file() else 0.0

    @property
    def last(self) -> int | None:
        """The timesteps of the latest validation, None before the first."""
        return self.history["timesteps"][-1] if self.history["timesteps"] else None

    def __call__(self, policy: Any, timesteps: int, save_best: Callable[[], Any]) -> dict[str, tuple[float, float]]:
        """Validate ``policy`` trained for ``timesteps``; ``save_best()`` saves the model when its mean
        return is the best yet. Returns the summary (``{metric: (mean, std)}``)."""
        chasers, target = (self.opponent, policy) if self.team == "target" else (policy, self.opponent)
        summary = evaluate(chasers, self.scenario, self.episodes, VALIDATION_SEED, target=target, **self.overrides).summary()
        if self.team == "target":
            mean, std = summary["return"]
            summary["return"] = (-mean, std)
        self.history["timesteps"].append(int(timesteps))
        self.history["wall_clock"].append(round(time.time() - self.t0, 1))
        for key, (mean, std) in summary.items():
            self.history.setdefault(key, {"mean": [], "std": []})
            self.history[key]["mean"].append(mean)
            self.history[key]["std"].append(std)
        write_json(self.path, self.history)
        if summary["return"][0] > self.best:
            self.best = summary["return"][0]
            save_best()
        return summary
