"""The interface every baseline policy shares with the scripted one: ``act_batch(obs (B, N, D)) ->
actions (B, N, A)`` for batched episodes, ``act(observations) -> actions`` for one PettingZoo
episode (dicts keyed by agent) and ``reset()``."""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Iterator, Mapping

import numpy as np

from uav_pursuit_env.sim.agents import TARGET_AGENT


@contextlib.contextmanager
def one_torch_thread() -> Iterator[None]:
    """Run a network's forward pass on one torch thread, whatever the process's setting.

    A float32 forward pass summed over another number of threads rounds differently, so a policy's
    actions -- and every table made from them -- would depend on where it runs (a training
    process, a test worker, an evaluation task). With one thread they do not.
    """
    torch = sys.modules.get("torch")
    if torch is None:
        yield
        return
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(threads)


class BatchPolicy:
    """``act`` for a policy that defines ``agents`` (its chasers' names, in index order) and
    ``act_batch``: the episode's observations stacked as a batch of one. A target agent's policy
    (``team == "target"``) acts on ``target_0``'s observation alone, ``act_batch(target_obs (B, D))
    -> (B, 3)``."""

    agents: list[str]
    team: str = "chasers"

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def act(self, observations: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Actions for a PettingZoo observation dict holding every agent of one episode (of this
        policy's team)."""
        if self.team == "target":
            if TARGET_AGENT not in observations:
                raise ValueError(f"observations must hold the target agent {TARGET_AGENT!r}")
            return {TARGET_AGENT: self.act_batch(np.asarray(observations[TARGET_AGENT])[None])[0]}
        missing = [a for a in self.agents if a not in observations]
        if missing:
            raise ValueError(f"observations must hold every agent {self.agents}; missing {missing}")
        actions = self.act_batch(np.stack([np.asarray(observations[a]) for a in self.agents])[None])[0]
        return {a: actions[i] for i, a in enumerate(self.agents)}
