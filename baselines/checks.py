"""The argument checks the baselines add to :mod:`uav_pursuit_env.checks`: one of a set of names,
and a task whose target a learner can face."""

from __future__ import annotations

from collections.abc import Collection
from typing import Any

from uav_pursuit_env.scenarios import Scenario
from uav_pursuit_env.sim.targets import AgentTarget


def choice(name: str, value: Any, choices: Collection[Any]) -> Any:
    """``value`` if it is one of ``choices``, else a ``ValueError`` naming ``name`` and the choices."""
    if value not in choices:
        raise ValueError(f"{name} must be one of {sorted(choices)}, got {value!r}")
    return value


def chasers_task(scenario: Scenario, learner: str) -> Scenario:
    """``scenario`` if its target flies a program, else a ``ValueError`` saying that ``learner``
    trains the chasers only and cannot play a target agent (the pursuit-evasion game)."""
    if isinstance(scenario.target_program, AgentTarget):
        raise ValueError(f"{learner} trains the chasers against a target program; scenario {scenario.name!r} has the "
                         "target as an agent (AgentTarget), which it cannot play yet")
    return scenario
