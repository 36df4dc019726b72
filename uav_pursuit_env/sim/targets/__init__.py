"""Target programs: what drives the target's vehicle model (see :mod:`.base` for the protocol).

The dissertation's targets are input programs of ``(t, state)`` (:mod:`.inputs`: Section 3.1-4.3's
constant input, the straight, circular and helical paths, Case 2's autopilot hold). Beyond it
(its Chapter 5 lists "wild targets" as future work): random piecewise-constant maneuvers
(:class:`RandomTarget`, the RL tasks' default), a target that flees the chasers
(:class:`EvasiveTarget`), the Singer random-acceleration model (:class:`SingerTarget`) and a
weave of sinusoidal lateral acceleration (:class:`WeaveTarget`), and a target flown by a policy
(:class:`AgentTarget`, the pursuit-evasion game's evader).

:data:`TARGET_PROGRAMS` names every program class; ``make_scenario(target_program="evasive")``
takes a name from it (the program with its defaults). A new maneuver is a
:class:`TargetProgram` subclass in a file of its own plus one entry here.
"""

from .base import (
    CONSTANT_MANEUVERS,
    GAMMA_SOFT_LIMIT,
    GENERIC_MANEUVERS,
    FunctionProgram,
    InputProgram,
    ManeuverStatistics,
    TargetProgram,
    as_program,
    soft_gamma_limit,
)
from .agent import TARGET_ACTION_DIM, AgentTarget
from .evasive import EvasiveTarget
from .inputs import (
    THESIS_INPUT,
    AutopilotHold,
    ConstantInput,
    PiecewiseConstant,
    circle,
    helix,
    random_maneuver,
    random_schedule,
    straight,
)
from .random import RandomTarget
from .singer import SingerTarget
from .weave import WeaveTarget

#: Program classes by name (for ``make_scenario(target_program=<name>)`` and command lines).
TARGET_PROGRAMS: dict[str, type[TargetProgram]] = {
    "random": RandomTarget,
    "evasive": EvasiveTarget,
    "singer": SingerTarget,
    "weave": WeaveTarget,
    "agent": AgentTarget,
}

__all__ = [
    "TargetProgram", "InputProgram", "ManeuverStatistics", "GENERIC_MANEUVERS", "CONSTANT_MANEUVERS", "FunctionProgram", "as_program", "TARGET_PROGRAMS", "GAMMA_SOFT_LIMIT",
    "soft_gamma_limit", "ConstantInput", "THESIS_INPUT", "straight", "circle", "helix", "AutopilotHold",
    "PiecewiseConstant", "random_schedule", "random_maneuver", "RandomTarget", "EvasiveTarget", "SingerTarget",
    "WeaveTarget", "AgentTarget", "TARGET_ACTION_DIM",
]
