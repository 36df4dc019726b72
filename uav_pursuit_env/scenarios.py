"""Named scenarios: the dissertation's simulated cases and the RL tasks, as :class:`Scenario` presets.

Environments take a preset name or a :class:`~uav_pursuit_env.config.Scenario`, plus keyword
overrides (``dataclasses.replace`` semantics); :func:`make_scenario` resolves them.
"""

from __future__ import annotations

import dataclasses
from typing import Callable

import numpy as np

from . import topology as topo
from .config import (
    ActionLimits,
    ControllerConfig,
    InitialConditions,
    NoiseConfig,
    RandomTarget,
    RewardConfig,
    Scenario,
)

__all__ = ["PRESETS", "DEFAULT_SCENARIO", "make_scenario", "ring_offsets", "Scenario", "ActionLimits",
           "ControllerConfig", "InitialConditions", "NoiseConfig", "RandomTarget", "RewardConfig"]


def ring_offsets(n: int, radius: float, altitude: float = 0.0) -> tuple[tuple[float, float, float], ...]:
    """Formation slots evenly spaced on a horizontal circle of ``radius`` around the target."""
    angles = 2 * np.pi * np.arange(n) / n
    return tuple((radius * np.cos(a), radius * np.sin(a), altitude) for a in angles)


def _deg(*values: float) -> tuple[float, ...]:
    return tuple(float(np.deg2rad(v)) for v in values)


# ---------------------------------------------------------------------------------------------
# Presets. Each factory returns a fresh Scenario; PRESETS maps names to factories.
# ---------------------------------------------------------------------------------------------
def cooperative() -> Scenario:
    """The default cooperative scenario: 3 autopilot chasers on the thesis's topology 1.

    Chapter 4's problem made into an RL task: topology 1 of Section 4.2 (A1 strongly connected,
    target pinned into UAV 1), onboard seekers with Table 3.2 noise, GPS+IMU with Table 3.3 noise,
    formation slots on a 15 m ring around the target (so the chasers neither collide nor fly into
    the seeker's range singularity, ERRATA), a target flying seeded random piecewise-constant
    maneuvers, randomised initial states, 30 s episodes, and a 6-component broadcast channel
    (the scripted policy shares its target velocity/acceleration estimate over it).
    """
    return Scenario(
        name="cooperative",
        description=cooperative.__doc__.splitlines()[0],
        initial=InitialConditions(
            target=(0.0, 0.0, 150.0, 12.0, 0.0, 0.0),
            chasers=((-40.0, 0.0, 140.0, 12.0, 0.0, 0.0), (-40.0, 30.0, 150.0, 12.0, 0.0, 0.0),
                     (-40.0, -30.0, 160.0, 12.0, 0.0, 0.0)),
            position_spread=20.0, speed_spread=2.0, gamma_spread=float(np.deg2rad(5.0)),
            chi_spread=float(np.deg2rad(30.0)),
        ),
        topology=topo.thesis_topology_1(),
        target_program=RandomTarget(),
        offsets=ring_offsets(3, 15.0),
        obs_mode="measurement",
        max_steps=600,
        collision_radius=1.0,
        ground_altitude=0.0,
        message_dim=6,
    )


def pursuit() -> Scenario:
    """One chaser and one target (Chapter 3's problem) as a randomised RL task: the Gymnasium env."""
    return Scenario(
        name="pursuit",
        description=pursuit.__doc__.splitlines()[0],
        initial=InitialConditions(
            target=(100.0, 100.0, 100.0, 10.0, *_deg(12.0, 12.0)),
            chasers=((50.0, 50.0, 50.0, 8.0, *_deg(10.0, 10.0)),),
            position_spread=20.0, speed_spread=2.0, gamma_spread=float(np.deg2rad(5.0)),
            chi_spread=float(np.deg2rad(30.0)),
        ),
        topology=topo.Topology(np.zeros((1, 1)), np.ones(1)),
        target_program=RandomTarget(),
        offsets=((-10.0, 0.0, 0.0),),
        obs_mode="truth",
        max_steps=400,
        ground_altitude=0.0,
    )


PRESETS: dict[str, Callable[[], Scenario]] = {
    "cooperative": cooperative,
    "pursuit": pursuit,
}

DEFAULT_SCENARIO = "cooperative"


def make_scenario(scenario: str | Scenario = DEFAULT_SCENARIO, **overrides) -> Scenario:
    """A preset by name (or a given :class:`Scenario`) with keyword overrides applied.

    Besides the :class:`Scenario` fields, ``n_chasers=N`` rebuilds the team for N chasers
    (chain topology pinned at agent 0, nominal initial states repeated with 20 m spacing,
    ring offsets) unless ``topology``/``initial`` are overridden too.
    """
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
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ValueError(f"n_chasers must be a positive integer, got {n!r}")
        n = int(n)
        if n != base.n_chasers:
            overrides = _resize_team(base, n, overrides)
    return base.replace(**overrides) if overrides else base


def _resize_team(base: Scenario, n: int, overrides: dict) -> dict:
    overrides = dict(overrides)
    if "initial" not in overrides:
        nominal = np.asarray(base.initial.chasers)
        rows = [nominal[i % len(nominal)] + np.array([0.0, 20.0 * (i // len(nominal)), 0, 0, 0, 0]) for i in range(n)]
        overrides["initial"] = dataclasses.replace(base.initial, chasers=tuple(map(tuple, rows)))
    if "topology" not in overrides:
        overrides["topology"] = topo.chain(n)
    if "offsets" not in overrides:
        radius = max(15.0, 3.0 * n)
        overrides["offsets"] = ring_offsets(n, radius) if n > 1 else None
    return overrides
