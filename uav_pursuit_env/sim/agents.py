"""Agent names: the chasers are ``chaser_0 .. chaser_{N-1}`` in every env, in index order; a
target that is an agent (:class:`~uav_pursuit_env.sim.targets.agent.AgentTarget`) is ``target_0``."""

from __future__ import annotations

AGENT_PREFIX = "chaser_"
#: The target's name where it is an agent (PettingZoo lists it after the chasers).
TARGET_AGENT = "target_0"
#: The teams of a pursuit-evasion game, as a learner trains one of them: the chasers or the target.
TEAMS = ("chasers", "target")


def agent_names(n: int) -> list[str]:
    """The names of ``n`` chasers, in index order."""
    return [f"{AGENT_PREFIX}{i}" for i in range(n)]
