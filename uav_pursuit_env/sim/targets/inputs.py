"""Input programs of ``(t, state)``: the dissertation's constant inputs and paths, and
piecewise-constant maneuver schedules."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...checks import finite_positive, float_array, number
from ..dynamics import MAX_ACCELERATION, MAX_SPEED, Model
from ..state import GAMMA
from ..streams import Draws
from .base import (CONSTANT_MANEUVERS, GAMMA_SOFT_LIMIT, InputProgram, ManeuverStatistics, broadcast, input_commands,
                   maneuver_time, soft_gamma_limit)

#: Segments of a schedule :func:`random_maneuver` draws (24 MB of commands): more than the control
#: periods of the longest episodes at 20 Hz (14 h), so no flown schedule needs more.
MAX_SEGMENTS = 1_000_000


@dataclass(frozen=True)
class ConstantInput(InputProgram):
    """A constant command, e.g. the dissertation's ``v_c = 12 m/s, a_h = a_v = 0.2 m/s^2``."""

    value: tuple[float, float, float]

    def __post_init__(self) -> None:
        value = input_commands("ConstantInput.value (the constant command)", self.value, (3,))
        object.__setattr__(self, "value", tuple(value.tolist()))

    def __call__(self, t: float, state: np.ndarray) -> np.ndarray:
        return broadcast(np.asarray(self.value, dtype=float), state)

    def maneuver_statistics(self) -> ManeuverStatistics:
        """A constant of unknown value (what a filter that does not know the input may assume)."""
        return CONSTANT_MANEUVERS


#: Section 3.1-3.4 and 4.2-4.3 target inputs, acceleration model (Eq. 2.6).
THESIS_INPUT = ConstantInput((12.0, 0.2, 0.2))


def straight(speed: float) -> ConstantInput:
    """Straight flight at constant speed (acceleration model, Fig. 3.12)."""
    return ConstantInput((number("straight: speed", speed, -MAX_SPEED, MAX_SPEED), 0.0, 0.0))


def circle(speed: float, radius: float) -> ConstantInput:
    """Level coordinated turn of the given radius: ``a_h = v^2 / R`` (Fig. 3.13; start with gamma = 0)."""
    return _turn("circle", speed, radius, 0.0)


def helix(speed: float, radius: float, climb_angle: float) -> ConstantInput:
    """Helix of horizontal radius ``R`` at constant flight-path angle (Fig. 3.14).

    With ``a_v = 0`` gamma stays at its initial value ``climb_angle`` (start the target there); the
    horizontal speed is ``v cos(gamma)`` and the turn rate ``a_h / (v cos(gamma))``, so the radius
    is ``v^2 cos^2(gamma) / a_h``.
    """
    return _turn("helix", speed, radius, number("helix: climb_angle", climb_angle))


def _turn(name: str, speed: float, radius: float, climb_angle: float) -> ConstantInput:
    """The constant input of a turn of horizontal ``radius`` at ``speed`` and ``climb_angle``:
    ``a_h = (v cos(gamma))^2 / R``, at most :data:`~uav_pursuit_env.sim.dynamics.MAX_ACCELERATION`."""
    speed = number(f"{name}: speed", speed, -MAX_SPEED, MAX_SPEED)
    radius = finite_positive(f"{name}: radius", radius)
    squared = (speed * np.cos(climb_angle)) ** 2
    if squared > MAX_ACCELERATION * radius:  # a_h > MAX_ACCELERATION, without dividing by a tiny radius
        raise ValueError(f"{name}: the turn's acceleration (speed cos(climb_angle))^2 / radius must be at most "
                         f"{MAX_ACCELERATION:g} m/s^2, got {squared:g} m^2/s^2 over {radius:g} m: a larger radius")
    return ConstantInput((speed, squared / radius, 0.0))


@dataclass(frozen=True)
class AutopilotHold(InputProgram):
    """Section 3.1 Case 2's target: autopilot model holding ``v_c``, ``gamma_c``, ``chi_c``."""

    model = Model.AUTOPILOT

    speed: float
    gamma: float
    chi: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "speed", number("AutopilotHold.speed", self.speed, -MAX_SPEED, MAX_SPEED))
        for name in ("gamma", "chi"):
            object.__setattr__(self, name, number(f"AutopilotHold.{name}", getattr(self, name)))

    def __call__(self, t: float, state: np.ndarray) -> np.ndarray:
        return broadcast(np.array([self.speed, self.gamma, self.chi], dtype=float), state)


def random_schedule(
    rng: Draws,
    n_segments: int,
    speed_range: tuple[float, float] = (9.0, 14.0),
    max_a_h: float = 2.0,
    max_a_v: float = 0.5,
    batch: tuple[int, ...] = (),
) -> np.ndarray:
    """Draw ``batch + (n_segments, 3)`` random acceleration-model commands ``[v_c, a_h, a_v]``.

    Speed uniform in ``speed_range``, ``a_h`` uniform in ``[-max_a_h, max_a_h]``, ``a_v`` uniform in
    ``[-max_a_v, max_a_v]``.
    """
    lo, hi = speed_range
    if not 0 < lo <= hi:
        raise ValueError(f"speed_range must satisfy 0 < low <= high, got {speed_range!r}")
    if max_a_h < 0 or max_a_v < 0:
        raise ValueError(f"max_a_h and max_a_v must be non-negative, got {max_a_h!r}, {max_a_v!r}")
    shape = tuple(batch) + (int(n_segments),)
    return np.stack(
        (rng.uniform(lo, hi, shape), rng.uniform(-max_a_h, max_a_h, shape), rng.uniform(-max_a_v, max_a_v, shape)),
        axis=-1,
    )


@dataclass(frozen=True, eq=False)
class PiecewiseConstant(InputProgram):
    """Piecewise-constant acceleration-model commands: ``commands[..., k, :]`` holds on
    ``[k segment, (k+1) segment)``, the last one for ever after.

    ``commands`` is ``(K, 3)`` for one schedule or ``(B, K, 3)`` for one per environment (then ``t``
    may be a ``(B,)`` array of per-environment times). The vertical command is reversed while
    ``|gamma|`` exceeds ``gamma_soft_limit`` and points outwards, so a random target never climbs or
    dives into the flight-path limit.
    """

    commands: np.ndarray
    segment: float = 4.0
    gamma_soft_limit: float = GAMMA_SOFT_LIMIT

    def __post_init__(self) -> None:
        name = "PiecewiseConstant.commands"
        cmd = float_array(self.commands, name, "a finite (..., K, 3) array")
        if cmd.ndim < 2 or cmd.shape[-2] < 1:
            raise ValueError(f"{name} must be a finite (..., K, 3) array, got shape {cmd.shape}")
        object.__setattr__(self, "commands", input_commands(name, cmd, (None,) * (cmd.ndim - 1) + (3,)))
        object.__setattr__(self, "segment", maneuver_time("PiecewiseConstant.segment", self.segment))
        object.__setattr__(self, "gamma_soft_limit", finite_positive("PiecewiseConstant.gamma_soft_limit",
                                                                     self.gamma_soft_limit))

    def maneuver_statistics(self) -> ManeuverStatistics:
        """Redrawn every ``segment`` seconds, with the spread of the schedule's own commands."""
        flat = self.commands.reshape(-1, 3)
        return ManeuverStatistics(mean=tuple(flat.mean(axis=0)), variance=tuple(flat.var(axis=0) + 1e-2),
                                  density=(1e-3, 1e-3, 1e-3), segment=self.segment)

    def __call__(self, t: float | np.ndarray, state: np.ndarray) -> np.ndarray:
        n_seg = self.commands.shape[-2]
        k = np.minimum((np.asarray(t) // self.segment).astype(int), n_seg - 1)
        if self.commands.ndim == 2:
            cmd = broadcast(self.commands[k], state)
        else:
            cmd = np.take_along_axis(self.commands, np.broadcast_to(k, self.commands.shape[:-2])[..., None, None], -2)[..., 0, :]
            cmd = broadcast(cmd, state)
        return soft_gamma_limit(cmd, state[..., GAMMA], self.gamma_soft_limit)


def random_maneuver(seed: int, horizon: float = 600.0, segment: float = 4.0, **limits) -> PiecewiseConstant:
    """Seeded random piecewise-constant maneuvers over ``horizon`` seconds (see :func:`random_schedule`),
    at most :data:`MAX_SEGMENTS` segments."""
    seed = number("random_maneuver: seed", seed, 0, integer=True)
    horizon = finite_positive("random_maneuver: horizon", horizon)
    segment = maneuver_time("random_maneuver: segment", segment)
    n = int(np.ceil(horizon / segment)) + 1
    if n > MAX_SEGMENTS:
        raise ValueError(f"random_maneuver: horizon / segment must be at most {MAX_SEGMENTS:,} segments, got "
                         f"{horizon:g} s / {segment:g} s = {n:,}")
    return PiecewiseConstant(random_schedule(np.random.default_rng(seed), n, **limits), segment=segment)
