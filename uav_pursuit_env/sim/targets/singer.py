"""The Singer-model random maneuvering target (beyond the dissertation)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...checks import finite_array, finite_positive
from ..dynamics import MAX_ACCELERATION, MAX_SPEED, Model
from ..state import GAMMA
from ..streams import Draws
from .base import GAMMA_SOFT_LIMIT, ManeuverStatistics, TargetProgram, maneuver_time, soft_gamma_limit, speed


@dataclass(frozen=True)
class SingerTarget(TargetProgram):
    """Singer-model random maneuvering target (R. A. Singer, IEEE T-AES 6(4), 1970), acceleration model.

    Not in the dissertation. The speed deviation ``dv`` and the accelerations ``a_h, a_v`` of
    Eq. 2.6's input are independent first-order Gauss-Markov processes with maneuver time
    constant ``tau`` and stationary standard deviations ``sigma = (sigma_v, sigma_h, sigma_v)``:
    ``da/dt = -a / tau + w`` (autocorrelation ``sigma^2 exp(-|t| / tau)``), simulated exactly over
    a control period ``dt``::

        a_{k+1} = exp(-dt / tau) a_k + sigma sqrt(1 - exp(-2 dt / tau)) n_k,   n_k ~ N(0, 1)

    The command is ``[max(speed + dv, speed / 2), a_h, a_v]`` with the vertical command reversed
    beyond ``gamma_soft_limit`` (:func:`soft_gamma_limit`). The program state is ``[dv, a_h, a_v]``
    per episode, started from the stationary distribution.
    """

    model = Model.ACCELERATION
    evolves = True

    speed: float = 12.0
    tau: float = 5.0
    sigma: tuple[float, float, float] = (1.0, 1.0, 0.3)
    gamma_soft_limit: float = GAMMA_SOFT_LIMIT

    def __post_init__(self) -> None:
        object.__setattr__(self, "speed", speed("SingerTarget.speed", self.speed))
        object.__setattr__(self, "tau", maneuver_time("SingerTarget.tau", self.tau))
        object.__setattr__(self, "gamma_soft_limit", finite_positive("SingerTarget.gamma_soft_limit", self.gamma_soft_limit))
        sigma = finite_array(self.sigma, (3,), "SingerTarget.sigma")
        if np.any(sigma < 0) or sigma[0] > MAX_SPEED or np.any(sigma[1:] > MAX_ACCELERATION):
            raise ValueError(f"SingerTarget.sigma must be three non-negative numbers, the speed's at most "
                             f"{MAX_SPEED:g} m/s and the accelerations' at most {MAX_ACCELERATION:g} m/s^2, "
                             f"got {self.sigma!r}")
        object.__setattr__(self, "sigma", tuple(float(v) for v in sigma))

    def state_size(self, horizon: float) -> int:
        return 3

    def maneuver_statistics(self) -> ManeuverStatistics:
        """Exact: Gauss-Markov input of time constant ``tau`` and stationary ``sigma^2`` about
        ``[speed, 0, 0]`` (the speed floor and the soft flight-path reversal aside)."""
        return ManeuverStatistics(mean=(self.speed, 0.0, 0.0), variance=tuple(max(s * s, 1e-6) for s in self.sigma),
                                  time_constant=self.tau)

    def initial_state(self, rng: Draws, batch: int, horizon: float) -> np.ndarray:
        """Stationary draws ``(batch, 3)`` of ``[dv, a_h, a_v]``."""
        return rng.standard_normal((batch, 3)) * np.asarray(self.sigma)

    def advance(self, rng: Draws, state: np.ndarray, dt: float) -> np.ndarray:
        """The state one period ``dt`` later (a new array)."""
        phi = np.exp(-dt / self.tau)
        return phi * state + rng.standard_normal(state.shape) * (np.asarray(self.sigma) * np.sqrt(-np.expm1(-2.0 * dt / self.tau)))

    def command(self, state: np.ndarray, t: np.ndarray, target: np.ndarray, chasers: np.ndarray) -> np.ndarray:
        """Commands ``[v_c, a_h, a_v]`` ``(..., 3)`` from the process state and the target's ``(..., 6)``."""
        cmd = np.array(state, dtype=float, copy=True)
        cmd[..., 0] = np.maximum(self.speed + cmd[..., 0], 0.5 * self.speed)
        return soft_gamma_limit(cmd, target[..., GAMMA], self.gamma_soft_limit)
