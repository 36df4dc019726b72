"""A target that steers away from the nearest chasers (beyond the dissertation)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...checks import number
from ..dynamics import MAX_ACCELERATION, MAX_GAIN, MAX_RANGE, Model
from ..state import CHI, GAMMA, V, Z, wrap_angle
from .base import GAMMA_SOFT_LIMIT, ManeuverStatistics, TargetProgram, speed


#: The slowest heading loop (1/s): its time constant, a million seconds, outlasts the longest episode.
MIN_TURN_GAIN = 1e-6


#: Smallest acceleration limit, m/s^2: its square, the maneuver variance the tracker assumes, stays positive.
MIN_EVASIVE_ACCELERATION = 1e-6


@dataclass(frozen=True)
class EvasiveTarget(TargetProgram):
    """A target that steers away from the nearest chasers within its own limits (acceleration model, Eq. 2.6).

    Not in the dissertation (Chapter 5: "wild targets"). With chasers within ``threat_range`` the
    target flees at ``dash_speed`` along ``w = sum_j (p_r - p_j) / d_j^2`` (nearer chasers push
    harder): desired course ``chi_d = atan2(w_y, w_x)`` and flight path ``gamma_d = atan2(w_z,
    |w_xy|)`` clipped to ``+-climb_limit`` (``+climb_limit`` below ``floor_altitude``), flown with
    first-order heading loops of rate ``turn_gain`` -- by Eq. 2.6 (``chi' = a_h / (v cos gamma)``,
    ``gamma' = a_v / v``)::

        a_h = clip(turn_gain v cos(gamma) wrap(chi_d - chi), +-max_a_h)
        a_v = clip(turn_gain v (gamma_d - gamma),           +-max_a_v)

    With no chaser in range (or a balanced threat, ``|w|`` below 1e-9) it cruises at
    ``cruise_speed``, levelling its flight path. Stateless: the command is a function of the
    target's and the chasers' true states.
    """

    model = Model.ACCELERATION

    cruise_speed: float = 12.0
    dash_speed: float = 16.0
    threat_range: float = 60.0
    max_a_h: float = 3.0
    max_a_v: float = 1.0
    turn_gain: float = 1.0
    climb_limit: float = GAMMA_SOFT_LIMIT
    floor_altitude: float = 30.0

    def __post_init__(self) -> None:
        for name in ("cruise_speed", "dash_speed"):
            object.__setattr__(self, name, speed(f"EvasiveTarget.{name}", getattr(self, name)))
        for name in ("max_a_h", "max_a_v"):
            object.__setattr__(self, name, number(f"EvasiveTarget.{name}", getattr(self, name), MIN_EVASIVE_ACCELERATION,
                                                  MAX_ACCELERATION, why="its square is the tracker's maneuver variance"))
        object.__setattr__(self, "threat_range", number("EvasiveTarget.threat_range", self.threat_range, 0.0,
                                                        MAX_RANGE, low_open=True, why="metres"))
        object.__setattr__(self, "turn_gain", number("EvasiveTarget.turn_gain", self.turn_gain, MIN_TURN_GAIN, MAX_GAIN,
                                                     why="a heading loop's rate, 1/s"))
        object.__setattr__(self, "climb_limit", number("EvasiveTarget.climb_limit", self.climb_limit, 0.0, np.pi / 2,
                                                       low_open=True, high_open=True))
        object.__setattr__(self, "floor_altitude", number("EvasiveTarget.floor_altitude", self.floor_altitude))

    def maneuver_statistics(self) -> ManeuverStatistics:
        """Reactive, so no exact model: accelerations within its limits that revert to level cruise
        within about the time its heading loops take (``2 / turn_gain``)."""
        return ManeuverStatistics(mean=(self.cruise_speed, 0.0, 0.0),
                                  variance=((self.dash_speed - self.cruise_speed) ** 2 + 1.0, self.max_a_h**2,
                                            self.max_a_v**2),
                                  time_constant=2.0 / self.turn_gain)

    def command(self, state: np.ndarray, t: np.ndarray, target: np.ndarray, chasers: np.ndarray) -> np.ndarray:
        """Commands ``[v_c, a_h, a_v]`` ``(..., 3)`` for targets ``(..., 6)`` and chasers ``(..., N, 6)``."""
        away = target[..., None, :3] - chasers[..., :3]
        d2 = np.sum(away**2, axis=-1)
        near = d2 < self.threat_range**2
        w = np.sum(np.where(near[..., None], away / np.maximum(d2, 1e-6)[..., None], 0.0), axis=-2)
        threatened = np.linalg.norm(w, axis=-1) > 1e-9
        v, gamma, chi = target[..., V], target[..., GAMMA], target[..., CHI]
        chi_d = np.where(threatened, np.arctan2(w[..., 1], w[..., 0]), chi)
        gamma_d = np.where(threatened, np.arctan2(w[..., 2], np.hypot(w[..., 0], w[..., 1])), 0.0)
        gamma_d = np.clip(gamma_d, -self.climb_limit, self.climb_limit)
        gamma_d = np.where(target[..., Z] < self.floor_altitude, self.climb_limit, gamma_d)
        cmd = np.empty(target.shape[:-1] + (3,))
        cmd[..., 0] = np.where(threatened, self.dash_speed, self.cruise_speed)
        cmd[..., 1] = np.clip(self.turn_gain * v * np.cos(gamma) * wrap_angle(chi_d - chi), -self.max_a_h, self.max_a_h)
        cmd[..., 2] = np.clip(self.turn_gain * v * (gamma_d - gamma), -self.max_a_v, self.max_a_v)
        return cmd
