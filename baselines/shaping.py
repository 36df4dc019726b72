"""Training-only potential-based reward shaping (Ng, Harada & Russell 1999), as every learner adds it.

The learner's reward is the env's plus ``F = gamma * Phi(s') - Phi(s)`` with the potential
``Phi(s) = -scale * log(1 + d / 1 m)`` of the agent's true distance to its slot ``d``; ``Phi(s') = 0``
where the episode terminated (a time-limit truncation keeps it: the learners bootstrap there).
Shaping of this form leaves the optimal policies of the env's reward unchanged; it only changes
how the learning signal is spread: the env's ``-d / 100`` per step gives the same signal for a
metre gained at 200 m as at 2 m, so the approach phase drowns the tracking phase in the normalised
advantages, while ``Phi`` pays ``scale * log((1 + d) / (1 + d'))``, large where precision is won.
Every reported return is the env's own.

The functions take NumPy arrays or torch tensors alike and compute in the library of their input,
so that each learner's arithmetic stays its own.
"""

from __future__ import annotations

import sys
from typing import Any

import numpy as np

#: ``--shaping`` / the ``shaping`` hyperparameter: the log potential above, or no shaping.
SHAPINGS = ("log", "none")


def _library(x: Any) -> Any:
    """torch for a torch tensor, else NumPy."""
    torch = sys.modules.get("torch")
    return torch if torch is not None and isinstance(x, torch.Tensor) else np


def potential(distance: Any, scale: float) -> Any:
    """``Phi = -scale * log(1 + d / 1 m)`` of distances to slot ``d`` (m)."""
    return -scale * _library(distance).log1p(distance)


def shaped_reward(reward: Any, phi: Any, phi_next: Any, terminated: Any, gamma: float) -> Any:
    """``reward + gamma * Phi(s') - Phi(s)``, with ``Phi(s') = 0`` where ``terminated``."""
    return reward + gamma * _library(phi_next).where(terminated, 0.0, phi_next) - phi
