"""Named scenarios: the RL tasks (:mod:`.tasks`) and the dissertation's simulated cases
(:mod:`.thesis`), as :class:`Scenario` presets, and the configuration classes a scenario is made of.

Environments take a preset name or a :class:`Scenario`, plus keyword overrides
(``dataclasses.replace`` semantics); :func:`make_scenario` resolves them.
"""

from __future__ import annotations

from collections.abc import Callable

from ..checks import check_keywords
from ..sim.actions import ActionLimits
from ..sim.links import LinkFaults
from ..sim.rewards import RewardConfig
from ..sim.sensor_faults import SensorFaults
from ..sim.sensors import NoiseConfig
from ..sim.targets import RandomTarget
from .config import OBS_MODES, EstimationConfig, FaultConfig, InitialConditions, Scenario, scenario_fields, team_size
from .tasks import cooperative, pursuit, pursuit_evasion, ring_offsets, swarm, team_overrides
from .thesis import THESIS_CASES, THESIS_PRIORS, EstimatorPrior

__all__ = ["PRESETS", "DEFAULT_SCENARIO", "make_scenario", "ring_offsets", "Scenario", "ActionLimits",
           "InitialConditions", "NoiseConfig", "RandomTarget", "RewardConfig", "FaultConfig", "LinkFaults",
           "SensorFaults", "EstimationConfig", "OBS_MODES", "THESIS_CASES", "THESIS_PRIORS", "EstimatorPrior"]

PRESETS: dict[str, Callable[[], Scenario]] = {
    "cooperative": cooperative,
    "pursuit": pursuit,
    "pursuit_evasion": pursuit_evasion,
    "swarm": swarm,
    **{factory.__name__: factory for factory in THESIS_CASES},
}

DEFAULT_SCENARIO = "cooperative"


def make_scenario(scenario: str | Scenario = DEFAULT_SCENARIO, **overrides) -> Scenario:
    """A preset by name (or a given :class:`Scenario`) with keyword overrides applied.

    Besides the :class:`Scenario` fields, ``n_chasers=N`` rebuilds the team for N chasers by
    :func:`~.tasks.team_overrides` (ring slots, every chaser able to hear every other, every third
    pinned, each starting behind its slot), keeping whichever of ``initial``, ``topology`` and
    ``offsets`` are overridden too. Any other name raises
    Python's ``TypeError`` (``make_scenario() got an unexpected keyword argument 'x'``), so the env
    constructors, which pass their keyword overrides here, refuse them in the same words.
    """
    check_keywords("make_scenario", overrides, scenario_fields() | {"n_chasers"})
    if isinstance(scenario, str):
        try:
            base = PRESETS[scenario]()
        except KeyError:
            raise ValueError(f"unknown scenario {scenario!r}; available: {sorted(PRESETS)}") from None
    elif isinstance(scenario, Scenario):
        base = scenario
    else:
        raise TypeError(f"scenario must be a preset name or a Scenario, got {type(scenario).__name__}")
    n = overrides.pop("n_chasers", None)
    if n is not None:
        n = team_size("n_chasers", n)
        if n != base.n_chasers:
            overrides = {**team_overrides(base, n), **overrides}
    return base.replace(**overrides) if overrides else base

