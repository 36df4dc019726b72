"""What a sensor-fault stage is: it edits one period's readings of some episodes in place."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..sensors import Seeker
from ..streams import Draws


@dataclass
class FaultFrame:
    """One period's readings of episodes ``idx`` under faults, as the stages see them: the truth
    (``target`` ``(m, 6)``, ``chasers`` ``(m, N, 6)``), the readings (``seeker`` ``(m, N, 3)``,
    ``gps`` ``(m, N, 6)``) and their validity (``seeker_valid``, ``gps_valid`` ``(m, N)``; the GPS
    flags start from the last period's), all edited in place; ``rng`` the draws of this period (:mod:`..streams`)."""

    idx: np.ndarray
    rng: Draws
    target: np.ndarray
    chasers: np.ndarray
    seeker: np.ndarray
    gps: np.ndarray
    seeker_valid: np.ndarray
    gps_valid: np.ndarray


class SensorFaultStage:
    """A stage of the sensor-fault pipeline (defaults: stateless)."""

    @classmethod
    def from_config(cls, faults: Any, batch: int, n: int, seeker: Seeker, dt: float) -> SensorFaultStage | None:
        """The stage for ``faults`` (the :class:`~uav_pursuit_env.sim.sensor_faults.SensorFaults`
        configuration), or ``None`` if its parameters leave it inactive."""
        raise NotImplementedError

    def reset(self, idx: np.ndarray, gps: np.ndarray) -> None:
        """Episodes ``idx`` start, at the GPS readings ``gps`` ``(m, N, 6)``."""

    def apply(self, frame: FaultFrame) -> None:
        """Edit ``frame`` in place."""
        raise NotImplementedError
