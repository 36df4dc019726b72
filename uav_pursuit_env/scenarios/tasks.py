"""The RL tasks: Chapter 4's cooperative problem and Chapter 3's pursuit, randomised."""

from __future__ import annotations

import numpy as np

from ..sim import topology as topo
from ..sim.targets import RandomTarget
from .config import InitialConditions, Scenario


def ring_offsets(n: int, radius: float, altitude: float = 0.0) -> tuple[tuple[float, float, float], ...]:
    """Formation slots evenly spaced on a horizontal circle of ``radius`` around the target."""
    angles = 2 * np.pi * np.arange(n) / n
    return tuple((radius * np.cos(a), radius * np.sin(a), altitude) for a in angles)


def cooperative() -> Scenario:
    """The default cooperative scenario: 3 autopilot chasers on the thesis's topology 1.

    Chapter 4's problem made into an RL task: topology 1 of Section 4.2 (A1 strongly connected,
    target pinned into UAV 1), onboard seekers with Table 3.2 noise, GPS+IMU with Table 3.3 noise,
    formation slots on a 15 m ring around the target (so the chasers neither collide nor fly into
    the seeker's range singularity, docs/dissertation.md#formation-offsets), a target flying seeded random piecewise-constant
    maneuvers, randomised initial states and 30 s episodes. Observations in ``estimate`` mode (the
    env's filters, fused over the links, ``estimation.fusion``), so an action is the three commands;
    in ``measurement`` mode the broadcast carries the policy's target estimate (``message_dim``).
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
        obs_mode="estimate",
        max_steps=600,
        collision_radius=1.0,
        ground_altitude=0.0,
    )


def pursuit() -> Scenario:
    """One chaser and one target (Chapter 3's problem) as a randomised RL task: the Gymnasium env."""
    return Scenario(
        name="pursuit",
        description=pursuit.__doc__.splitlines()[0],
        initial=InitialConditions(
            target=(100.0, 100.0, 100.0, 10.0, *np.deg2rad((12.0, 12.0))),
            chasers=((50.0, 50.0, 50.0, 8.0, *np.deg2rad((10.0, 10.0))),),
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
