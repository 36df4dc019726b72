"""Target input programs: the command ``u_r(t)`` that drives the target's vehicle model.

An input program is called as ``program(t, state) -> command`` with ``state`` of shape
``(..., 6)`` and returns ``(..., 3)``: ``[v_c, a_h, a_v]`` for the acceleration model (Eq. 2.6,
the dissertation's target from Section 3.1 on) or ``[v_c, gamma_c, chi_c]`` for the autopilot
model (Eq. 2.1, Section 3.1 Case 2's target). Programs are pure functions of ``(t, state)``
after construction, so an episode is reproducible from its seed.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from .dynamics import GAMMA


class InputProgram(Protocol):
    """Anything that maps ``(t, state)`` to a target command."""

    def __call__(self, t: float, state: np.ndarray) -> np.ndarray: ...


def _broadcast(command: np.ndarray, state: np.ndarray) -> np.ndarray:
    return np.broadcast_to(command, state.shape[:-1] + (3,)).copy()


@dataclass(frozen=True)
class ConstantInput:
    """A constant command, e.g. the dissertation's ``v_c = 12 m/s, a_h = a_v = 0.2 m/s^2``."""

    command: tuple[float, float, float]

    def __post_init__(self) -> None:
        cmd = np.asarray(self.command, dtype=float)
        if cmd.shape != (3,) or not np.all(np.isfinite(cmd)):
            raise ValueError(f"command must be three finite numbers, got {self.command!r}")

    def __call__(self, t: float, state: np.ndarray) -> np.ndarray:
        return _broadcast(np.asarray(self.command, dtype=float), state)


#: Section 3.1-3.4 and 4.2-4.3 target inputs, acceleration model (Eq. 2.6).
THESIS_INPUT = ConstantInput((12.0, 0.2, 0.2))


def straight(speed: float) -> ConstantInput:
    """Straight flight at constant speed (acceleration model, Fig. 3.12)."""
    return ConstantInput((float(speed), 0.0, 0.0))


def circle(speed: float, radius: float) -> ConstantInput:
    """Level coordinated turn of the given radius: ``a_h = v^2 / R`` (Fig. 3.13; start with gamma = 0)."""
    if radius <= 0:
        raise ValueError(f"radius must be positive, got {radius!r}")
    return ConstantInput((float(speed), float(speed) ** 2 / float(radius), 0.0))


def helix(speed: float, radius: float, climb_angle: float) -> ConstantInput:
    """Helix of horizontal radius ``R`` at constant flight-path angle (Fig. 3.14).

    With ``a_v = 0`` gamma stays at its initial value ``climb_angle`` (start the target there); the
    horizontal speed is ``v cos(gamma)`` and the turn rate ``a_h / (v cos(gamma))``, so the radius
    is ``v^2 cos^2(gamma) / a_h``.
    """
    if radius <= 0:
        raise ValueError(f"radius must be positive, got {radius!r}")
    a_h = (float(speed) * np.cos(climb_angle)) ** 2 / float(radius)
    return ConstantInput((float(speed), a_h, 0.0))


@dataclass(frozen=True)
class AutopilotHold:
    """Section 3.1 Case 2's target: autopilot model holding ``v_c``, ``gamma_c``, ``chi_c``."""

    speed: float
    gamma: float
    chi: float

    def __call__(self, t: float, state: np.ndarray) -> np.ndarray:
        return _broadcast(np.array([self.speed, self.gamma, self.chi], dtype=float), state)


@dataclass(frozen=True)
class RandomManeuver:
    """Seeded piecewise-constant random maneuvers (acceleration model).

    Every ``segment`` seconds a new command is drawn: speed uniform in ``speed_range``, ``a_h``
    uniform in ``[-max_a_h, max_a_h]``, ``a_v`` uniform in ``[-max_a_v, max_a_v]``. The vertical
    command is reversed while ``|gamma|`` exceeds ``gamma_soft_limit`` and still pointing outwards,
    so the target never climbs or dives into the flight-path limit. The schedule is drawn once at
    construction from ``seed`` (``horizon`` seconds), so calls are pure functions of ``(t, state)``.
    """

    seed: int
    segment: float = 4.0
    speed_range: tuple[float, float] = (9.0, 14.0)
    max_a_h: float = 2.0
    max_a_v: float = 0.5
    gamma_soft_limit: float = float(np.deg2rad(25.0))
    horizon: float = 600.0
    _schedule: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.segment <= 0 or self.horizon <= 0:
            raise ValueError(f"segment and horizon must be positive, got {self.segment!r}, {self.horizon!r}")
        lo, hi = self.speed_range
        if not 0 < lo <= hi:
            raise ValueError(f"speed_range must satisfy 0 < low <= high, got {self.speed_range!r}")
        rng = np.random.default_rng(self.seed)
        n = int(np.ceil(self.horizon / self.segment)) + 1
        schedule = np.column_stack(
            (
                rng.uniform(lo, hi, n),
                rng.uniform(-self.max_a_h, self.max_a_h, n),
                rng.uniform(-self.max_a_v, self.max_a_v, n),
            )
        )
        object.__setattr__(self, "_schedule", schedule)

    def __call__(self, t: float, state: np.ndarray) -> np.ndarray:
        k = min(int(t // self.segment), len(self._schedule) - 1)
        cmd = _broadcast(self._schedule[k], state)
        gamma = state[..., GAMMA]
        outward = (np.abs(gamma) > self.gamma_soft_limit) & (np.sign(cmd[..., 2]) == np.sign(gamma))
        cmd[..., 2] = np.where(outward, -cmd[..., 2], cmd[..., 2])
        return cmd


__all__ = [
    "InputProgram",
    "ConstantInput",
    "THESIS_INPUT",
    "straight",
    "circle",
    "helix",
    "AutopilotHold",
    "RandomManeuver",
]
