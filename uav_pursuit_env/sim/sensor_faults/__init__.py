"""Faulty sensors (beyond the dissertation, whose sensors are Gaussian and always available;
its Chapter 5 lists non-Gaussian noise as future work), for B episodes x N chasers as arrays.

:class:`SensorFaults` configures them; :class:`SensorFaultProcess` applies them each period to
the readings the world's sensors (:class:`~uav_pursuit_env.sim.sensors.SensorSuite`) produce, as a
pipeline of stages (:data:`STAGES`, in order; each stage in a file of its own):

* :class:`~.coverage.SeekerCoverage` -- dropouts, field of view and maximum range decide which
  seeker readings exist (``seeker_valid``);
* :class:`~.glint.Glint` -- heavy-tailed glint outliers and a constant bias on the readings;
* :class:`~.latency.SeekerLatency` -- the seeker's readings arrive late;
* :class:`~.gps_outage.GpsOutage` -- GPS outages as a two-state Markov chain; during one the
  receiver coasts (``gps_valid`` false).

After the stages a missing seeker reading is set to zeros. Random draws come from the world's
generator, in stage order, only for the stages a configuration switches on (a stage whose
parameters leave it inactive is not built). A new fault is a stage class in its own file (its
``from_config`` reads its fields of :class:`SensorFaults`) plus its fields here and one entry in
:data:`STAGES`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...checks import finite_tuple, optional_positive, probability
from ..sensors import Seeker
from ..streams import Draws
from .base import FaultFrame, SensorFaultStage
from .coverage import SeekerCoverage
from .glint import GLINT_DOF, Glint
from .gps_outage import GpsOutage
from .latency import SeekerLatency


#: Longest seeker latency (control periods): the latency stage keeps ``seeker_latency + 1`` readings
#: per chaser for every episode, so the latency bounds its memory.
MAX_SEEKER_LATENCY = 200


@dataclass(frozen=True)
class SensorFaults:
    """Faults of the seekers and GPS receivers (beyond the thesis's Gaussian sensors).

    Seeker (range, azimuth, elevation of the target):

    * ``dropout``: the reading is missing, i.i.d. per chaser and period with this probability;
    * ``field_of_view``: half-angle (rad) of the onboard seeker's cone about the chaser's velocity
      (its body axis); a target outside it is not measured. ``None`` = all-round;
    * ``max_range``: a target farther than this (m) is not measured. ``None`` = no limit;
    * ``outlier``, ``outlier_scale``: glint -- with probability ``outlier`` a reading carries extra
      heavy-tailed noise, ``outlier_scale`` times the nominal 1-sigma times a Student-t variate
      with :data:`GLINT_DOF` degrees of freedom (infinite variance);
    * ``bias``: constant bias added to [range (m), azimuth, elevation (rad)];
    * ``seeker_latency``: every reading arrives this many control periods after it was taken
      (none at all before the first has arrived), at most :data:`MAX_SEEKER_LATENCY`.

    A missing reading is all zeros in ``measurement`` observations and flagged by
    ``target.measured = 0``.

    GPS: outages as a two-state Markov chain per chaser -- an outage starts with probability
    ``gps_outage_start`` per period and ends with ``gps_outage_end`` (mean ``1 / gps_outage_end``
    periods). During an outage the position fix is missing (``self.gps_valid = 0``): the receiver
    coasts, its position dead-reckoned from the last fix with the measured velocity, while speed
    and attitude (air data, IMU) are still measured.
    """

    dropout: float = 0.0
    field_of_view: float | None = None
    max_range: float | None = None
    outlier: float = 0.0
    outlier_scale: float = 20.0
    bias: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gps_outage_start: float = 0.0
    gps_outage_end: float = 0.05
    seeker_latency: int = 0

    def __post_init__(self) -> None:
        for name in ("dropout", "outlier", "gps_outage_start"):
            object.__setattr__(self, name, probability(f"faults.sensors.{name}", getattr(self, name)))
        end = probability("faults.sensors.gps_outage_end", self.gps_outage_end)
        if end == 0.0:
            raise ValueError("faults.sensors.gps_outage_end must be > 0 (an outage that never ends), got 0")
        object.__setattr__(self, "gps_outage_end", end)
        object.__setattr__(self, "field_of_view", optional_positive("faults.sensors.field_of_view", self.field_of_view, np.pi))
        object.__setattr__(self, "max_range", optional_positive("faults.sensors.max_range", self.max_range))
        scale = optional_positive("faults.sensors.outlier_scale", self.outlier_scale)
        if scale is None:
            raise ValueError("faults.sensors.outlier_scale must be a finite positive number, got None")
        object.__setattr__(self, "outlier_scale", scale)
        object.__setattr__(self, "bias", finite_tuple(self.bias, 3, "faults.sensors.bias"))
        latency = self.seeker_latency
        if isinstance(latency, bool) or not isinstance(latency, (int, np.integer)) or latency < 0:
            raise ValueError(f"faults.sensors.seeker_latency must be a non-negative integer number of control "
                             f"periods, got {latency!r}")
        if latency > MAX_SEEKER_LATENCY:
            raise ValueError(f"faults.sensors.seeker_latency must be at most {MAX_SEEKER_LATENCY} control periods (the "
                             f"stage holds seeker_latency + 1 readings per chaser), got {latency:,}")
        object.__setattr__(self, "seeker_latency", int(latency))


#: The stage classes, in the order they apply (and draw random numbers).
STAGES: tuple[type[SensorFaultStage], ...] = (SeekerCoverage, Glint, SeekerLatency, GpsOutage)


class SensorFaultProcess:
    """The sensor faults of ``batch`` episodes of ``n`` chasers measuring with ``seeker``.

    ``seeker_valid`` ``(B, N)``: the seeker took a reading this period (a missing one is all
    zeros); ``gps_valid`` ``(B, N)``: the position fix is fresh (else the receiver coasts and a
    filter must not fuse the position as a fix)."""

    def __init__(self, faults: SensorFaults, batch: int, n: int, seeker: Seeker, dt: float) -> None:
        if not isinstance(faults, SensorFaults):
            raise TypeError(f"faults must be a SensorFaults, got {type(faults).__name__}")
        self.faults = faults
        self.seeker_valid = np.ones((batch, n), dtype=bool)
        self.gps_valid = np.ones((batch, n), dtype=bool)
        built = (stage.from_config(faults, batch, n, seeker, float(dt)) for stage in STAGES)
        self.stages: tuple[SensorFaultStage, ...] = tuple(s for s in built if s is not None)

    def reset(self, idx: np.ndarray, gps: np.ndarray) -> None:
        """Episodes ``idx`` start with every sensor working, at the GPS readings ``gps`` ``(m, N, 6)``."""
        self.gps_valid[idx] = True
        self.seeker_valid[idx] = True
        for stage in self.stages:
            stage.reset(idx, gps)

    def apply(self, idx: np.ndarray, rng: Draws, target: np.ndarray,
              chasers: np.ndarray, seeker: np.ndarray, gps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Fault this period's readings of episodes ``idx``: true ``target`` ``(m, 6)`` and
        ``chasers`` ``(m, N, 6)``; ``seeker`` ``(m, N, 3)`` and ``gps`` ``(m, N, 6)`` readings.
        Returns the faulted ``(seeker, gps)`` (new arrays)."""
        m, n = chasers.shape[:2]
        frame = FaultFrame(idx, rng, target, chasers, np.array(seeker, dtype=float, copy=True),
                           np.array(gps, dtype=float, copy=True), np.ones((m, n), dtype=bool),
                           self.gps_valid[idx])
        for stage in self.stages:
            stage.apply(frame)
        frame.seeker[~frame.seeker_valid] = 0.0
        self.seeker_valid[idx] = frame.seeker_valid
        self.gps_valid[idx] = frame.gps_valid
        return frame.seeker, frame.gps


__all__ = ["SensorFaults", "SensorFaultProcess", "SensorFaultStage", "FaultFrame", "STAGES", "GLINT_DOF",
           "SeekerCoverage", "Glint", "SeekerLatency", "GpsOutage"]
