"""The target as an agent: its Eq. 2.6 command is a policy's action (the pursuit-evasion game).

A scenario whose ``target_program`` is an :class:`AgentTarget` has the target as a player: the
world takes its action beside the chasers' every period, the PettingZoo env lists ``target_0``
beside them (its observation: :mod:`uav_pursuit_env.sim.target_view`), and its reward is the
negative of the chasers' mean reward (zero-sum). Not in the dissertation (its Chapter 5 names
"wild targets" as future work).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...checks import number
from ..dynamics import MAX_ACCELERATION, MAX_RANGE, Model
from ..state import GAMMA, Z
from .base import GAMMA_SOFT_LIMIT, ManeuverStatistics, TargetProgram, soft_gamma_limit, speed_range

#: Width of the target's action ``[speed, a_h, a_v]`` in [-1, 1] (Eq. 2.6's three inputs).
TARGET_ACTION_DIM = 3
#: The reward modes of a target agent: the negative of the chasers' mean team reward.
TARGET_REWARDS = ("zero_sum",)
#: Default detection range (m) of the target's sensor: the scale of the default task.
DETECTION_RANGE = 300.0


@dataclass(frozen=True)
class AgentTarget(TargetProgram):
    """A target flown by a policy, within the limits of today's random target (acceleration model, Eq. 2.6).

    The action ``a`` in ``[-1, 1]^3`` maps to the command ``[v_c, a_h, a_v]``: ``v_c`` linear over
    ``speed_range`` (``a_0 = -1`` the slowest, ``+1`` the fastest), ``a_h = max_a_h a_1`` and
    ``a_v = max_a_v a_2``, clipped to ``[-1, 1]`` first. Two guards keep the airframe flying as
    :class:`~uav_pursuit_env.sim.targets.RandomTarget` and
    :class:`~uav_pursuit_env.sim.targets.EvasiveTarget` do: the vertical command is reversed where
    it points beyond the soft flight-path limit (:func:`~.base.soft_gamma_limit`), and the target
    climbs at ``max_a_v`` wherever a pull-out begun now would bottom out below ``floor_altitude``
    (:meth:`pull_out_floor`), so it never dives into the ground.

    The target's sensor (:mod:`uav_pursuit_env.sim.target_view`) sees every chaser within
    ``detection_range`` (m); its white noise has the standard deviations ``sensor_sigma``
    (range m, azimuth rad, elevation rad), by default (``None``) the chasers' seeker's. ``reward``
    is ``"zero_sum"``, the only mode.

    The program state of an episode is its latest action (the world writes it every period).
    """

    model = Model.ACCELERATION

    speed_range: tuple[float, float] = (9.0, 14.0)
    max_a_h: float = 2.0
    max_a_v: float = 0.5
    floor_altitude: float = 30.0
    detection_range: float = DETECTION_RANGE
    sensor_sigma: tuple[float, float, float] | None = None
    reward: str = "zero_sum"

    def __post_init__(self) -> None:
        object.__setattr__(self, "speed_range", speed_range("AgentTarget.speed_range", self.speed_range))
        for name in ("max_a_h", "max_a_v"):
            object.__setattr__(self, name, number(f"AgentTarget.{name}", getattr(self, name), 0.0, MAX_ACCELERATION))
        object.__setattr__(self, "floor_altitude", number("AgentTarget.floor_altitude", self.floor_altitude))
        object.__setattr__(self, "detection_range", number("AgentTarget.detection_range", self.detection_range, 0.0,
                                                           MAX_RANGE, low_open=True, why="metres"))
        if self.sensor_sigma is not None:
            sigma = tuple(number(f"AgentTarget.sensor_sigma[{k}]", s, 0.0, why=what)
                          for k, (s, what) in enumerate(zip(_three(self.sensor_sigma),
                                                            ("range, m", "azimuth, rad", "elevation, rad"))))
            object.__setattr__(self, "sensor_sigma", sigma)
        if self.reward not in TARGET_REWARDS:
            raise ValueError(f"AgentTarget.reward must be one of {TARGET_REWARDS} (the negative of the chasers' mean "
                             f"reward), got {self.reward!r}")

    def state_size(self, horizon: float) -> int:
        return TARGET_ACTION_DIM

    def maneuver_statistics(self) -> ManeuverStatistics:
        """What the chasers' tracker may assume of a policy: any command within the limits, held
        for about a second and a half (a reactive player, as :class:`EvasiveTarget` is taken to be)."""
        lo, hi = self.speed_range
        return ManeuverStatistics(mean=(0.5 * (lo + hi), 0.0, 0.0),
                                  variance=((hi - lo) ** 2 / 12.0 + 1e-6, self.max_a_h**2 / 3.0 + 1e-6,
                                            self.max_a_v**2 / 3.0 + 1e-6),
                                  time_constant=MANEUVER_TIME)

    def command(self, state: np.ndarray, t: np.ndarray, target: np.ndarray, chasers: np.ndarray) -> np.ndarray:
        """Commands ``[v_c, a_h, a_v]`` ``(B, 3)`` of the latest actions ``state`` ``(B, 3)``."""
        action = np.clip(state[..., :TARGET_ACTION_DIM], -1.0, 1.0)
        lo, hi = self.speed_range
        cmd = np.empty(action.shape)
        cmd[..., 0] = 0.5 * (lo + hi) + 0.5 * (hi - lo) * action[..., 0]
        cmd[..., 1] = self.max_a_h * action[..., 1]
        cmd[..., 2] = self.max_a_v * action[..., 2]
        soft_gamma_limit(cmd, target[..., GAMMA], GAMMA_SOFT_LIMIT)
        cmd[..., 2] = np.where(self.pull_out_floor(target) < self.floor_altitude, self.max_a_v, cmd[..., 2])
        return cmd

    def pull_out_floor(self, target: np.ndarray) -> np.ndarray:
        """The lowest altitude ``(...,)`` a pull-out at ``max_a_v`` started now reaches: the
        altitude less ``v^2 (1 - cos gamma) / a_v`` when descending (a circular arc of radius
        ``v^2 / a_v``), the altitude itself otherwise."""
        v, gamma = target[..., 3], target[..., GAMMA]
        drop = np.where(gamma < 0, v**2 * (1.0 - np.cos(gamma)) / max(self.max_a_v, MIN_PULL_OUT), 0.0)
        return target[..., Z] - drop


def target_reward(chaser_rewards: np.ndarray) -> np.ndarray:
    """The target agent's reward ``(B,)`` of the chasers' rewards ``(B, N)``: the negative of their
    mean (``"zero_sum"``)."""
    return -np.mean(chaser_rewards, axis=-1)


#: The smallest vertical acceleration (m/s^2) a pull-out is computed with (``max_a_v`` may be 0).
MIN_PULL_OUT = 1e-3
#: The time constant (s) the tracker assumes of a target agent's command.
MANEUVER_TIME = 1.5


def _three(value: object) -> tuple[object, object, object]:
    try:
        a, b, c = value  # type: ignore[misc]
    except (TypeError, ValueError):
        raise ValueError(f"AgentTarget.sensor_sigma must be None or three standard deviations (range m, azimuth rad, "
                         f"elevation rad), got {value!r}") from None
    return a, b, c
