"""Seeded random piecewise-constant maneuvers, drawn afresh at every reset (beyond the dissertation)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...checks import number
from ...compiled import kernel
from ..dynamics import MAX_ACCELERATION, Model
from ..state import GAMMA
from ..streams import Draws
from .base import GAMMA_SOFT_LIMIT, ManeuverStatistics, TargetProgram, maneuver_time, speed_range
from .inputs import PiecewiseConstant, random_schedule


@dataclass(frozen=True)
class RandomTarget(TargetProgram):
    """Random piecewise-constant Eq. 2.6 commands ``[v_c, a_h, a_v]``, a new schedule per episode.

    Every ``segment`` seconds the command jumps to a fresh draw (:func:`random_schedule`: speed
    uniform in ``speed_range``, ``a_h`` in ``+-max_a_h``, ``a_v`` in ``+-max_a_v``), the vertical
    command reversed beyond :data:`GAMMA_SOFT_LIMIT` (:func:`soft_gamma_limit`). The program
    state is the episode's whole schedule, flattened.
    """

    segment: float = 4.0
    speed_range: tuple[float, float] = (9.0, 14.0)
    max_a_h: float = 2.0
    max_a_v: float = 0.5

    model = Model.ACCELERATION

    def __post_init__(self) -> None:
        object.__setattr__(self, "segment", maneuver_time("RandomTarget.segment", self.segment))
        object.__setattr__(self, "speed_range", speed_range("RandomTarget.speed_range", self.speed_range))
        for name in ("max_a_h", "max_a_v"):
            object.__setattr__(self, name, number(f"RandomTarget.{name}", getattr(self, name), 0.0, MAX_ACCELERATION))

    def maneuver_statistics(self) -> ManeuverStatistics:
        """Exact: every ``segment`` seconds a fresh draw, uniform (mean, variance of each
        component), held in between (a small density covers the soft flight-path reversals)."""
        lo, hi = self.speed_range
        return ManeuverStatistics(mean=(0.5 * (lo + hi), 0.0, 0.0),
                                  variance=((hi - lo) ** 2 / 12.0 + 1e-6, self.max_a_h**2 / 3.0 + 1e-6,
                                            self.max_a_v**2 / 3.0 + 1e-6),
                                  density=(1e-4, 1e-4, 1e-4), segment=self.segment)

    def segments(self, horizon: float) -> int:
        """Segments of a schedule that covers ``horizon`` seconds (one spare)."""
        return int(np.ceil(horizon / self.segment)) + 1

    def state_size(self, horizon: float) -> int:
        return 3 * self.segments(horizon)

    def initial_state(self, rng: Draws, batch: int, horizon: float) -> np.ndarray:
        schedule = random_schedule(rng, self.segments(horizon), self.speed_range, self.max_a_h, self.max_a_v,
                                   batch=(batch,))
        return schedule.reshape(batch, -1)

    def command(self, state: np.ndarray, t: np.ndarray, target: np.ndarray, chasers: np.ndarray) -> np.ndarray:
        B = state.shape[0]
        out = np.empty((B, 3))
        scheduled_command(np.ascontiguousarray(state).reshape(B, -1, 3), np.ascontiguousarray(t, dtype=float),
                          self.segment, GAMMA_SOFT_LIMIT, np.ascontiguousarray(target), out)
        return out


def _scheduled_command_reference(schedule: np.ndarray, t: np.ndarray, segment: float, soft_limit: float,
                                 target: np.ndarray, out: np.ndarray) -> None:
    out[...] = PiecewiseConstant(schedule, segment, soft_limit)(t, target)


@kernel(_scheduled_command_reference)
def scheduled_command(schedule: np.ndarray, t: np.ndarray, segment: float, soft_limit: float,
                      target: np.ndarray, out: np.ndarray) -> None:
    """:class:`PiecewiseConstant` of per-episode schedules ``(B, K, 3)`` at times ``t`` (B,):
    ``schedule[b, min(t // segment, K - 1)]``, ``a_v`` reversed where the target's ``|gamma| >
    soft_limit`` and ``a_v`` points outwards, into ``out`` ``(B, 3)``."""
    B, K = schedule.shape[0], schedule.shape[1]
    for b in range(B):
        k = min(int(np.floor_divide(t[b], segment)), K - 1)
        out[b, 0], out[b, 1], a_v = schedule[b, k, 0], schedule[b, k, 1], schedule[b, k, 2]
        g = target[b, GAMMA]
        if abs(g) > soft_limit and np.sign(a_v) == np.sign(g):
            a_v = -a_v
        out[b, 2] = a_v
