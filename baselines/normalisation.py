"""Observation normalisation with running statistics, as every learner saves and applies it.

A network sees ``clip((x - mean) / sqrt(var + epsilon), -clip, clip)`` of its input ``x``, with
the mean and variance of everything it saw in training. The learners keep the statistics their
own way while training (Stable-Baselines3's ``VecNormalize``, the TorchRL learner's
``RunningNorm`` modules); a saved model stores them in one form, :class:`Statistics` as a dict
(``mean``, ``var``, ``count``, ``epsilon``, ``clip``), from which a loaded policy normalises.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .features import SlotSets

#: Bound of a normalised input.
CLIP = 10.0
#: Added to the variance before its square root.
EPSILON = 1e-8


@dataclass(frozen=True)
class Statistics:
    """Running statistics of a network's inputs: ``mean`` and ``var`` per input, the ``count`` of
    samples they summarise, and the ``epsilon`` and ``clip`` of :meth:`normalise`."""

    mean: np.ndarray | Sequence[float]
    var: np.ndarray | Sequence[float]
    count: float
    epsilon: float = EPSILON
    clip: float = CLIP

    @classmethod
    def from_dict(cls, saved: Mapping[str, Any], count: float = 1e4) -> Statistics:
        """The statistics a model saved (:meth:`to_dict`); ``count`` if it holds none."""
        return cls(np.asarray(saved["mean"], dtype=np.float64), np.asarray(saved["var"], dtype=np.float64),
                   float(saved.get("count", count)), float(saved.get("epsilon", EPSILON)),
                   float(saved.get("clip", CLIP)))

    def to_dict(self) -> dict[str, Any]:
        return {"mean": np.asarray(self.mean).tolist(), "var": np.asarray(self.var).tolist(), "count": float(self.count),
                "epsilon": self.epsilon, "clip": self.clip}

    def normalise(self, x: np.ndarray) -> np.ndarray:
        """``clip((x - mean) / sqrt(var + epsilon), -clip, clip)``."""
        return np.clip((x - self.mean) / np.sqrt(self.var + self.epsilon), -self.clip, self.clip)


def pool_slot_statistics(mean: np.ndarray, var: np.ndarray, sets: SlotSets) -> None:
    """Tie, in place, the running statistics of the neighbour slots of ``features="sets"`` inputs
    (``sets.head`` entries, then ``sets.slots`` groups of ``sets.width``):
    every slot gets the statistics of all slots pooled -- the mean of their means, and the mean of
    their variances plus the variance of their means (a mixture of equal-count groups) -- so that
    the slots stay interchangeable and a slot that was empty in training is normalised as a filled
    one is. Each group's first entry, its link bit, keeps mean 0 and variance 1 (it passes
    unnormalised: the network reads from it which slots are filled)."""
    head, slots, width = sets.head, sets.slots, sets.width
    if slots == 0:
        return
    m = mean[head : head + slots * width].reshape(slots, width)
    v = var[head : head + slots * width].reshape(slots, width)
    pooled_mean = m.mean(axis=0)
    pooled_var = v.mean(axis=0) + m.var(axis=0)
    pooled_mean[0], pooled_var[0] = 0.0, 1.0
    m[...], v[...] = pooled_mean, pooled_var
