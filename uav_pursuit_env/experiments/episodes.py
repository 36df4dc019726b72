"""Episode runners: whole batches of episodes flown by a policy, for the harness, benchmarks and tests."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..control.scripted import ScriptedPolicy
from ..scenarios.config import Scenario
from ..world import PursuitWorld


def fly_batch(scenario: Scenario, batch: int, seed: int, policy: Any = None) -> tuple[np.ndarray, int]:
    """Fly whole episodes of a :class:`~uav_pursuit_env.world.PursuitWorld` of ``batch`` episodes
    seeded ``seed`` with ``policy`` (anything with ``act_batch``; default: a fresh
    :class:`~uav_pursuit_env.control.scripted.ScriptedPolicy`). Returns the distances to slot ``(max_steps, batch, N)`` (episodes that
    ended early stay frozen at their last state) and the number of episodes that terminated."""
    world = PursuitWorld(scenario, batch)
    world.seed(seed)
    policy = ScriptedPolicy(scenario) if policy is None else policy
    obs = world.reset()
    distances, ended = [], 0
    for _ in range(scenario.max_steps):
        obs, _, terminated, _, info = world.step(policy.act_batch(obs))
        ended += int(np.count_nonzero(terminated))
        distances.append(info.distance_to_slot)
    return np.array(distances), ended
