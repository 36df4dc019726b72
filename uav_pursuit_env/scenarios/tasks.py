"""The RL tasks: Chapter 4's cooperative problem and Chapter 3's pursuit, randomised, the
cooperative problem as a pursuit-evasion game and for any team size, and the recipe that sizes a
task's team."""

from __future__ import annotations

import dataclasses

import numpy as np

from ..sim import topology as topo
from ..sim.targets import AgentTarget, RandomTarget
from .config import InitialConditions, Scenario


def ring_offsets(n: int, radius: float, altitude: float = 0.0) -> tuple[tuple[float, float, float], ...]:
    """Formation slots evenly spaced on a horizontal circle of ``radius`` around the target."""
    angles = 2 * np.pi * np.arange(n) / n
    return tuple((radius * np.cos(a), radius * np.sin(a), altitude) for a in angles)


#: The neighbour slots of the task for any team size (:func:`swarm`).
SWARM_NEIGHBOR_SLOTS = 4
#: Every how many chasers one measures the target, in a team of any size (:func:`team_overrides`).
PIN_EVERY = 3
#: Where a chaser of a team of any size starts, relative to its slot (m): behind it, as the default
#: task's chasers start about 40 m behind the target; altitudes staggered by 10 m.
START_BEHIND_SLOT = (-40.0, 0.0, 0.0)
START_ALTITUDE_STEP = 10.0


def team_overrides(base: Scenario, n: int) -> dict:
    """The fields that make ``base`` a task for ``n`` chasers (``make_scenario(..., n_chasers=n)``).

    The recipe, the same for every ``n`` (docs/environment.md#any-team-size): formation slots on a
    horizontal ring of radius ``max(15, 3 n)`` m about the target (neighbours at least 18.8 m
    apart); every chaser able to hear every other (:func:`~uav_pursuit_env.sim.topology.complete`)
    with every :data:`PIN_EVERY`-th chaser (0, 3, 6, ...) measuring the target, so that with the
    slots ring-ordered every unpinned chaser has a pinned one beside it; each chaser's nominal
    start :data:`START_BEHIND_SLOT` from its slot about the target's nominal start, altitudes
    staggered by :data:`START_ALTITUDE_STEP` (-10, 0, +10 m), with the speed, flight path and
    course of ``base``'s first chaser and ``base``'s spreads.
    """
    offsets = ring_offsets(n, max(15.0, 3.0 * n)) if n > 1 else ((0.0, 0.0, 0.0),)
    target = np.asarray(base.initial.target)
    heading = np.asarray(base.initial.chasers[0])[3:]
    rows = [(*(target[:3] + np.asarray(slot) + START_BEHIND_SLOT + (0.0, 0.0, START_ALTITUDE_STEP * (i % 3 - 1))),
             *heading) for i, slot in enumerate(offsets)]
    pinning = (np.arange(n) % PIN_EVERY == 0).astype(float)
    return {"initial": dataclasses.replace(base.initial, chasers=tuple(rows)), "topology": topo.complete(n, pinning),
            "offsets": offsets if n > 1 else None}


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


def pursuit_evasion() -> Scenario:
    """The cooperative task as a two-team game: the target is an agent (``target_0``) that evades.

    The default cooperative scenario with the target flown by a policy
    (:class:`~uav_pursuit_env.sim.targets.AgentTarget`: Eq. 2.6 within the random target's own
    limits, 9-14 m/s, so that it cannot simply out-run the chasers), seeing every chaser within
    300 m with the chasers' seeker noise, rewarded with the negative of the chasers' mean reward.
    """
    return cooperative().replace(name="pursuit_evasion", description=pursuit_evasion.__doc__.splitlines()[0],
                                 target_program=AgentTarget())


def swarm() -> Scenario:
    """The cooperative task for any team size: the K = 4 nearest chasers heard, one layout for every N.

    The default cooperative scenario with its team built by :func:`team_overrides` (ring slots,
    every chaser able to hear every other, every third one pinned) and bounded neighbour slots
    (``neighbor_slots`` :data:`SWARM_NEIGHBOR_SLOTS`): each chaser hears its 4 nearest and its
    observation is the same size for every N, so one policy flies any team.
    ``make_scenario("swarm", n_chasers=N)`` is the task at N chasers.
    """
    base = cooperative()
    return base.replace(name="swarm", description=swarm.__doc__.splitlines()[0],
                        neighbor_slots=SWARM_NEIGHBOR_SLOTS, **team_overrides(base, base.n_chasers))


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
