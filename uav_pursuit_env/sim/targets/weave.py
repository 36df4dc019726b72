"""A weaving target: sinusoidal lateral acceleration (beyond the dissertation)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...checks import number
from ..dynamics import MAX_ACCELERATION, Model
from ..state import GAMMA
from ..streams import Draws
from .base import GAMMA_SOFT_LIMIT, ManeuverStatistics, TargetProgram, maneuver_time, soft_gamma_limit, speed


@dataclass(frozen=True)
class WeaveTarget(TargetProgram):
    """Eq. 2.6 commands ``[speed, amplitude sin(2 pi t / period + phase), 0]``: level flight at
    ``speed`` weaving left and right with lateral acceleration ``amplitude`` (m/s^2), the classic
    evasive maneuver against a pursuer's lag. The phase is drawn uniformly in ``[0, 2 pi)`` per
    episode (``random_phase``, default) or fixed at ``phase``; the vertical command stays 0, reversed
    beyond the soft flight-path limit like every random target's."""

    speed: float = 12.0
    amplitude: float = 2.0
    period: float = 8.0
    phase: float = 0.0
    random_phase: bool = True

    model = Model.ACCELERATION

    def __post_init__(self) -> None:
        object.__setattr__(self, "speed", speed("WeaveTarget.speed", self.speed))
        object.__setattr__(self, "amplitude", number("WeaveTarget.amplitude", self.amplitude, 0.0, MAX_ACCELERATION,
                                                     low_open=True))
        object.__setattr__(self, "period", maneuver_time("WeaveTarget.period", self.period))
        object.__setattr__(self, "phase", number("WeaveTarget.phase", self.phase))
        if not isinstance(self.random_phase, (bool, np.bool_)):
            raise TypeError(f"WeaveTarget.random_phase must be a bool, got {type(self.random_phase).__name__}")

    def state_size(self, horizon: float) -> int:
        return 1

    def maneuver_statistics(self) -> ManeuverStatistics:
        """The weave as a Gauss-Markov lateral acceleration with its variance ``amplitude^2 / 2``
        and time constant ``period / (2 pi)`` (a sinusoid's derivative has the rate ``2 pi / period``)."""
        return ManeuverStatistics(mean=(self.speed, 0.0, 0.0), variance=(1e-2, 0.5 * self.amplitude**2, 1e-2),
                                  time_constant=self.period / (2.0 * np.pi))

    def initial_state(self, rng: Draws, batch: int, horizon: float) -> np.ndarray:
        if self.random_phase:
            return rng.uniform(0.0, 2.0 * np.pi, (batch, 1))
        return np.full((batch, 1), float(self.phase))

    def command(self, state: np.ndarray, t: np.ndarray, target: np.ndarray, chasers: np.ndarray) -> np.ndarray:
        cmd = np.zeros(target.shape[:-1] + (3,))
        cmd[..., 0] = self.speed
        cmd[..., 1] = self.amplitude * np.sin(2.0 * np.pi * np.asarray(t) / self.period + state[..., 0])
        return soft_gamma_limit(cmd, target[..., GAMMA], GAMMA_SOFT_LIMIT)
