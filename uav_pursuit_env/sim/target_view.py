"""What a target agent observes (:class:`~uav_pursuit_env.sim.targets.agent.AgentTarget`): its own
state and the chasers its sensor detects, nothing of their messages or estimates.

The observation is one flat vector of two kinds of block (the field tables say what each entry
holds and its scale; the units are those of :mod:`.observations`):

``own``
    the target's own true state -- position, velocity, speed, sin/cos of its flight-path and
    course angles -- and the elapsed fraction of the episode.
``chaser_k``
    one slot per chaser, in index order: a detection bit (1 while chaser ``k`` is within the
    sensor's ``detection_range``), then its range, azimuth and elevation as the target's sensor
    reads them (the true line of sight plus white noise of standard deviations ``sensor_sigma``:
    by default the chasers' seeker's, Table 3.2) and its velocity relative to the target's. All
    zeros while not detected.

The velocities are exact: the sensor is taken to track what it detects (a radar's Doppler and
line-of-sight rates), and its uncertainty is left in the position, as the chasers' seekers have it.
The noise is drawn from the episode's own stream (:class:`~.streams.Stream` ``TARGET_SENSOR``) at
the period's counter, so an observation is a function of the seed and the period alone.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .observations import OWN_FIELDS, POSITION_SCALE, SPEED_SCALE, Block, Field, clip_observations
from .state import CHI, GAMMA, V, velocity, wrap_angle
from .streams import Draws

_L, _V = POSITION_SCALE, SPEED_SCALE
#: The target's own block: the chasers' own fields but the formation offset it does not have.
TARGET_OWN_FIELDS = tuple(f for f in OWN_FIELDS if f.name != "offset")
#: One chaser's slot.
DETECTION_FIELDS = (
    Field("detected", 1, 1.0, "flag", None, "1 while this chaser is within detection_range"),
    Field("range", 1, _L, "m / L", "detected", "sensor range to the chaser"),
    Field("azimuth", 1, np.pi, "rad / pi", "detected", "sensor azimuth of the chaser (world frame)"),
    Field("elevation", 1, np.pi / 2, "rad / (pi/2)", "detected", "sensor elevation of the chaser"),
    Field("rel_velocity", 3, _V, "m/s / V", "detected", "chaser - own velocity"),
)


@dataclass(frozen=True)
class TargetLayout:
    """The blocks of a target agent's observation facing ``n_chasers`` chasers."""

    n_chasers: int

    def __post_init__(self) -> None:
        object.__setattr__(self, "own", Block(TARGET_OWN_FIELDS))
        object.__setattr__(self, "chaser", Block(DETECTION_FIELDS))

    @property
    def size(self) -> int:
        return self.own.width + self.n_chasers * self.chaser.width

    def split(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Views ``(own (..., S), chasers (..., N, C))`` of observations ``(..., size)``."""
        s = self.own.width
        return obs[..., :s], obs[..., s:].reshape(obs.shape[:-1] + (self.n_chasers, self.chaser.width))

    def describe(self) -> list[tuple[str, int, int, str]]:
        """Rows ``(name, start, stop, meaning)`` for documentation tables."""
        rows, start = [], 0
        for prefix, blk in [("self", self.own)] + [(f"chaser_{k}", self.chaser) for k in range(self.n_chasers)]:
            for f in blk.fields:
                unit = f" ({f.unit})" if f.unit and f.unit not in ("flag", "fraction") else ""
                rows.append((f"{prefix}.{f.name}", start, start + f.width, f.meaning + unit))
                start += f.width
        return rows


def line_of_sight(target: np.ndarray, chasers: np.ndarray) -> np.ndarray:
    """True range, azimuth and elevation ``(B, N, 3)`` of each chaser ``(B, N, 6)`` from the target ``(B, 6)``."""
    d = chasers[..., :3] - target[:, None, :3]
    horizontal = np.hypot(d[..., 0], d[..., 1])
    return np.stack((np.linalg.norm(d, axis=-1), np.arctan2(d[..., 1], d[..., 0]),
                     np.arctan2(d[..., 2], horizontal)), axis=-1)


def observe_chasers(layout: TargetLayout, target: np.ndarray, chasers: np.ndarray, frac: np.ndarray,
                    detection_range: float, sensor_sigma: np.ndarray, rng: Draws) -> np.ndarray:
    """The target agent's observations ``(B, size)`` of true ``target`` ``(B, 6)`` and ``chasers``
    ``(B, N, 6)`` at elapsed fractions ``frac`` ``(B,)``; ``rng`` gives the sensor's standard
    normals (one ``(B, N, 3)`` draw, whether or not a chaser is detected, so that the draws do not
    depend on the geometry)."""
    B, N = chasers.shape[:2]
    o, c = layout.own, layout.chaser
    own, slots = np.zeros((B, o.width)), np.zeros((B, N, c.width))
    v_target = velocity(target)
    own[:, o["position"]] = o.encode(target[:, :3], "position")
    own[:, o["velocity"]] = o.encode(v_target, "velocity")
    own[:, o["speed"]] = o.encode(target[:, V : V + 1], "speed")
    own[:, o["sin_gamma"]], own[:, o["cos_gamma"]] = np.sin(target[:, GAMMA : GAMMA + 1]), np.cos(target[:, GAMMA : GAMMA + 1])
    own[:, o["sin_chi"]], own[:, o["cos_chi"]] = np.sin(target[:, CHI : CHI + 1]), np.cos(target[:, CHI : CHI + 1])
    own[:, o["time"]] = frac[:, None]
    sight = line_of_sight(target, chasers)
    reading = sight + rng.standard_normal((B, N, 3)) * sensor_sigma
    reading[..., 0] = np.abs(reading[..., 0])
    reading[..., 1] = wrap_angle(reading[..., 1])
    reading[..., 2] = np.clip(reading[..., 2], -np.pi / 2, np.pi / 2)
    detected = (sight[..., 0] <= detection_range).astype(float)
    m = detected[..., None]
    slots[..., c["detected"]] = m
    slots[..., c["range"]] = c.encode(reading[..., 0:1], "range") * m
    slots[..., c["azimuth"]] = c.encode(reading[..., 1:2], "azimuth") * m
    slots[..., c["elevation"]] = c.encode(reading[..., 2:3], "elevation") * m
    slots[..., c["rel_velocity"]] = c.encode(velocity(chasers) - v_target[:, None], "rel_velocity") * m
    return clip_observations(np.concatenate((own, slots.reshape(B, N * c.width)), axis=1))
