"""What the world asks of a target program, and the programs that are functions of ``(t, state)``.

A target program gives the command ``u_r`` that drives the target's vehicle model each control
period: ``[v_c, a_h, a_v]`` for the acceleration model (Eq. 2.6, the dissertation's target from
Section 3.1 on) or ``[v_c, gamma_c, chi_c]`` for the autopilot model (Eq. 2.1, Section 3.1 Case
2's target). Every program follows :class:`TargetProgram`: the world keeps one state row per
episode (``state_size`` entries, none for most programs), draws it at reset with
:meth:`~TargetProgram.initial_state`, asks for the command with :meth:`~TargetProgram.command`
and moves it on with :meth:`~TargetProgram.advance` after each period, all with its own
generator, so an episode is reproducible from its seed.

:class:`InputProgram` is the common kind, a pure function of ``(t, state)`` after construction
(what a target filter that knows the input, Eq. 3.16, can evaluate at its estimate). A plain
callable ``program(t, state)`` is wrapped as one by :func:`as_program`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ...checks import finite_array, finite_positive, finite_tuple, float_array, number, shown
from ..dynamics import MAX_ACCELERATION, MAX_SPEED, Model
from ..streams import Draws

#: Default soft flight-path limit of the random targets: beyond it the vertical command is
#: reversed when it points outwards, so the target never climbs or dives into its hard limit.
GAMMA_SOFT_LIMIT = float(np.deg2rad(25.0))


@dataclass(frozen=True)
class ManeuverStatistics:
    """What a target estimator may assume about a program's Eq. 2.6 input ``u = [v_c, a_h, a_v]``.

    The filter of :mod:`uav_pursuit_env.estimation.tracker` carries ``u`` as states; this is its
    prior (the Singer-style "maneuver model" a tracker is designed with, R. A. Singer 1970):

    * ``mean``, ``variance`` -- of ``u`` when an episode starts and whenever it is redrawn;
      ``mean[0]`` NaN means "the target's estimated speed when the track starts";
    * ``time_constant`` -- ``None``: between redraws ``u`` is a random walk of ``density``;
      ``tau``: ``u`` is Gauss-Markov towards ``mean`` with time constant ``tau`` and stationary
      ``variance`` (its density is then ``2 variance / tau`` and ``density`` is ignored);
    * ``segment`` -- ``None``, or the period (s) at whose multiples the program redraws ``u``
      independently of its past (piecewise-constant maneuvers): the filter then forgets its input
      estimate there and restarts it from ``(mean, variance)``.
    """

    mean: tuple[float, float, float] = (float("nan"), 0.0, 0.0)
    variance: tuple[float, float, float] = (25.0, 4.0, 1.0)
    density: tuple[float, float, float] = (1.0, 1.0, 0.1)
    time_constant: float | None = None
    segment: float | None = None

    def __post_init__(self) -> None:
        mean = np.asarray(self.mean, dtype=float)
        if mean.shape != (3,) or not np.all(np.isfinite(mean[1:])) or np.isinf(mean[0]):
            raise ValueError(f"ManeuverStatistics.mean must be 3 numbers, finite but for a NaN speed, got {self.mean!r}")
        object.__setattr__(self, "mean", tuple(float(m) for m in mean))
        for name, positive in (("variance", True), ("density", False)):
            values = finite_tuple(getattr(self, name), 3, f"ManeuverStatistics.{name}")
            if min(values) < 0 or (positive and min(values) <= 0):
                raise ValueError(f"ManeuverStatistics.{name} must be {'positive' if positive else 'non-negative'}, "
                                 f"got {values!r}")
            object.__setattr__(self, name, values)
        for name in ("time_constant", "segment"):
            if getattr(self, name) is not None:
                object.__setattr__(self, name, finite_positive(f"ManeuverStatistics.{name}", getattr(self, name)))
        if self.time_constant is not None and np.isnan(self.mean[0]):
            raise ValueError("ManeuverStatistics.mean needs a finite speed with a time_constant (the input "
                             "reverts to its mean)")

    @property
    def input_density(self) -> np.ndarray:
        """Density ``(3,)`` of the white noise driving ``u`` between redraws."""
        if self.time_constant is None:
            return np.asarray(self.density)
        return 2.0 * np.asarray(self.variance) / self.time_constant

    def redrawn(self, t: np.ndarray, dt: float) -> np.ndarray:
        """Whether the period starting at ``t`` ``(B,)`` flies a freshly drawn input (its segment
        differs from the previous period's, with the programs' own ``t // segment``)."""
        t = np.asarray(t, dtype=float)
        if self.segment is None:
            return np.zeros(t.shape, dtype=bool)
        return (t >= dt) & (np.floor_divide(t, self.segment) != np.floor_divide(t - dt, self.segment))


#: What an estimator assumes of a program that says nothing: speed changes of a few m/s and
#: accelerations of a few m/s^2 over seconds, as random walks.
GENERIC_MANEUVERS = ManeuverStatistics()
#: What it assumes of a program whose input is a known constant type but unknown value.
CONSTANT_MANEUVERS = ManeuverStatistics(variance=(25.0, 1.0, 1.0), density=(1e-4, 1e-4, 1e-4))


class TargetProgram:
    """The protocol every target program follows (defaults: a stateless program).

    ``model``: the vehicle model whose command the program gives, or ``None`` if it suits both
    (the scenario checks it against the target's model).
    """

    model: Model | None = None
    #: Whether :meth:`advance` changes the state (the world calls it only then).
    evolves: bool = False

    def state_size(self, horizon: float) -> int:
        """Entries of the per-episode program state for episodes of ``horizon`` seconds (0: stateless)."""
        return 0

    def initial_state(self, rng: Draws, batch: int, horizon: float) -> np.ndarray:
        """The program state ``(batch, state_size(horizon))`` of episodes starting now (``horizon``:
        their length, s). Draws from ``rng`` only if the program is random."""
        return np.zeros((batch, self.state_size(horizon)))

    def command(self, state: np.ndarray, t: np.ndarray, target: np.ndarray, chasers: np.ndarray) -> np.ndarray:
        """Commands ``(B, 3)`` of ``B`` episodes at times ``t`` ``(B,)``, from the program state
        ``(B, state_size)``, the true target ``(B, 6)`` and the chasers ``(B, N, 6)``."""
        raise NotImplementedError

    def advance(self, rng: Draws, state: np.ndarray, dt: float) -> np.ndarray:
        """The program state one control period ``dt`` later (a new array)."""
        return state

    def maneuver_statistics(self) -> ManeuverStatistics:
        """The prior a target estimator is designed with (:class:`ManeuverStatistics`); programs
        that know their own maneuvers override it."""
        return GENERIC_MANEUVERS


class InputProgram(TargetProgram):
    """A program that is a function of ``(t, state)`` alone: ``program(t, state) -> command``
    with ``state`` ``(..., 6)`` and the command ``(..., 3)``."""

    def __call__(self, t: float | np.ndarray, state: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def command(self, state: np.ndarray, t: np.ndarray, target: np.ndarray, chasers: np.ndarray) -> np.ndarray:
        return self(t, target)


class FunctionProgram(InputProgram):
    """A plain callable ``function(t, state) -> command`` as an :class:`InputProgram`.

    Its commands are user code's, so every call checks them (one pass over the ``(..., 3)``
    result): real numbers that broadcast to one command per state, finite, speeds within
    :data:`~uav_pursuit_env.sim.dynamics.MAX_SPEED`; else a ``TypeError`` / ``ValueError`` naming
    the program."""

    def __init__(self, function: Callable[[float | np.ndarray, np.ndarray], np.ndarray]) -> None:
        if not callable(function):
            raise TypeError(f"function must be callable as function(t, state), got {type(function).__name__}")
        self.function = function

    def __call__(self, t: float | np.ndarray, state: np.ndarray) -> np.ndarray:
        return self._checked(self.function(t, state), np.shape(state)[:-1] + (3,))

    def _checked(self, command: object, shape: tuple[int, ...]) -> np.ndarray:
        """``command`` as an array, if it is a valid command of ``shape``."""
        name = f"target_program {self.function!r}"
        try:
            arr = np.asarray(command)
        except ValueError:  # ragged nested sequences
            raise ValueError(f"{name} must return commands of shape {shape}, got {command!r}") from None
        if arr.dtype.kind not in "biuf":
            raise TypeError(f"{name} must return real commands of shape {shape}, got {type(command).__name__} "
                            f"of dtype {arr.dtype}")
        try:
            fits = np.broadcast_shapes(arr.shape, shape) == shape
        except ValueError:
            fits = False
        if not fits:
            raise ValueError(f"{name} must return commands of shape {shape}, got shape {arr.shape}")
        if not np.isfinite(arr).all():
            raise ValueError(f"{name} returned non-finite commands {arr.tolist()!r}")
        speed = np.abs(np.broadcast_to(arr, shape)[..., 0])
        if speed.size and speed.max() > MAX_SPEED:
            raise ValueError(f"{name} returned a speed command of {speed.max():g} m/s; speeds must be at most "
                             f"{MAX_SPEED:g} m/s")
        return arr

    def __repr__(self) -> str:
        return f"FunctionProgram({self.function!r})"


def as_program(program: TargetProgram | Callable) -> TargetProgram:
    """``program`` as a :class:`TargetProgram` (a plain callable of ``(t, state)`` is wrapped),
    or a ``TypeError``."""
    if isinstance(program, TargetProgram):
        return program
    if isinstance(program, type):
        raise TypeError(f"target_program must be a TargetProgram instance or a callable program(t, state) -> "
                        f"command, got the class {program.__name__} itself: pass {program.__name__}(...)")
    if callable(program):
        return FunctionProgram(program)
    raise TypeError("target_program must be a TargetProgram (see uav_pursuit_env.sim.targets) or a callable "
                    f"program(t, state) -> command, got {type(program).__name__}")


#: The shortest time scale (s) of a program's maneuvers -- a piecewise-constant segment, a weave's
#: period, a Singer time constant: a millisecond, quicker than any airframe changes its maneuver.
#: (A count ``t // segment`` or a phase ``t / period`` then stays far inside its range.)
MIN_MANEUVER_TIME = 1e-3


def maneuver_time(name: str, value: object) -> float:
    """A finite time scale of at least :data:`MIN_MANEUVER_TIME` s, or an error naming ``name``."""
    return number(name, value, MIN_MANEUVER_TIME, why="seconds: the shortest maneuver time scale")


def speed(name: str, value: object) -> float:
    """A program's speed in ``(0, MAX_SPEED]`` m/s, or an error naming ``name``."""
    return number(name, value, 0.0, MAX_SPEED, low_open=True)


def speed_range(name: str, value: object) -> tuple[float, float]:
    """Speeds ``(low, high)`` with ``0 < low <= high <= MAX_SPEED`` m/s, or an error naming ``name``."""
    speeds = float_array(value, name, "two speeds (low, high)")
    if speeds.shape != (2,) or not (np.all(np.isfinite(speeds)) and 0 < speeds[0] <= speeds[1] <= MAX_SPEED):
        raise ValueError(f"{name} must be two finite speeds with 0 < low <= high <= {MAX_SPEED:g} m/s, "
                         f"got {shown(value) if speeds.shape == (2,) else repr(value)}")
    return float(speeds[0]), float(speeds[1])


def input_commands(name: str, value: object, shape: tuple[int | None, ...]) -> np.ndarray:
    """Eq. 2.6 commands ``[v_c, a_h, a_v]`` of ``shape`` (``None``: any length on that axis; the
    last axis 3): finite, ``|v_c| <= MAX_SPEED``, ``|a_h|, |a_v| <= MAX_ACCELERATION`` (an autopilot
    program's ``[v_c, gamma_c, chi_c]`` takes the same bounds), or an error naming ``name``."""
    commands = finite_array(value, shape, name)
    if np.abs(commands[..., 0]).max(initial=0.0) > MAX_SPEED:
        raise ValueError(f"{name}: speed commands must be at most {MAX_SPEED:g} m/s, got {commands[..., 0].tolist()}")
    if np.abs(commands[..., 1:]).max(initial=0.0) > MAX_ACCELERATION:
        raise ValueError(f"{name}: commands [.., a_h, a_v] must be at most {MAX_ACCELERATION:g} m/s^2 in magnitude, "
                         f"got {commands[..., 1:].tolist()}")
    return commands


def broadcast(command: np.ndarray, state: np.ndarray) -> np.ndarray:
    """``command`` ``(3,)`` or ``(..., 3)`` broadcast to one row per state of ``state`` ``(..., 6)`` (a copy)."""
    return np.broadcast_to(command, state.shape[:-1] + (3,)).copy()


def soft_gamma_limit(command: np.ndarray, gamma: np.ndarray, limit: float = GAMMA_SOFT_LIMIT) -> np.ndarray:
    """Reverse the vertical command ``a_v`` (``command[..., 2]``, in place) where ``|gamma| > limit``
    and ``a_v`` points outwards; returns ``command``."""
    outward = (np.abs(gamma) > limit) & (np.sign(command[..., 2]) == np.sign(gamma))
    command[..., 2] = np.where(outward, -command[..., 2], command[..., 2])
    return command

