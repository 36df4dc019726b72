"""The interface every baseline policy shares with the scripted one: ``act_batch(obs (B, N, D)) ->
actions (B, N, A)`` for batched episodes, ``act(observations) -> actions`` for one PettingZoo
episode (dicts keyed by agent) and ``reset()``."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np


class BatchPolicy:
    """``act`` for a policy that defines ``agents`` (its chasers' names, in index order) and
    ``act_batch``: the episode's observations stacked as a batch of one."""

    agents: list[str]

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def act(self, observations: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Actions for a PettingZoo observation dict holding every agent of one episode."""
        missing = [a for a in self.agents if a not in observations]
        if missing:
            raise ValueError(f"observations must hold every agent {self.agents}; missing {missing}")
        actions = self.act_batch(np.stack([np.asarray(observations[a]) for a in self.agents])[None])[0]
        return {a: actions[i] for i, a in enumerate(self.agents)}
