"""Actions: the normalised action of a chaser, its check, and its map onto physical commands.

A chaser's action is ``[a_0, a_1, a_2, message...]`` in ``[-1, 1]``. :class:`ActionLimits` maps
the first three affinely onto the command of its vehicle model:

* autopilot chasers (Eq. 2.1): ``[v_c, gamma_c, chi_c - chi]`` -- the course command is relative
  to the chaser's current course, so that the action is continuous across the +-pi wrap;
* acceleration chasers (Eq. 2.6): ``[v_c, a_h, a_v]``.

The command is then saturated by the vehicle's own limits (:meth:`VehicleModel.saturate`).
:func:`check_actions` is the one validator of every environment; :data:`commands` the kernel
the world runs (beside its reference).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..checks import float_array, number, shown
from ..compiled import kernel
from .dynamics import MAX_ACCELERATION, Model, VehicleModel
from .state import wrap, wrap_angle

#: Physical command components of an action (the rest of an action is its message).
COMMAND_DIM = 3


@dataclass(frozen=True)
class ActionLimits:
    """Physical range that the normalised action ``[-1, 1]^3`` maps onto.

    Autopilot chasers (Eq. 2.1): ``[v_c, gamma_c, chi_c - chi]`` -- speed in ``speed``, flight-path
    command in ``[-gamma, gamma]``, course change relative to the current course in
    ``[-course_change, course_change]`` (a relative course keeps the action continuous across the
    +-pi wrap). ``course_change`` lies below pi: a change of exactly +-pi names no turn direction
    (``wrap`` of the command error would pick one by a rounding-level sign, and a filter predicting
    the turn could pick the other). Acceleration chasers (Eq. 2.6): ``[v_c, a_h, a_v]`` with ``|a_h| <= a_h``,
    ``|a_v| <= a_v`` (each at most :data:`~uav_pursuit_env.sim.dynamics.MAX_ACCELERATION`).
    """

    speed: tuple[float, float] = (4.0, 40.0)
    gamma: float = float(np.deg2rad(60.0))
    course_change: float = float(0.9 * np.pi)
    a_h: float = 20.0
    a_v: float = 20.0

    def __post_init__(self) -> None:
        speed = float_array(self.speed, "action_limits.speed", "two numbers (low, high)")
        if speed.shape != (2,) or not np.all(np.isfinite(speed)):
            given = shown(self.speed) if speed.shape == (2,) else repr(self.speed)
            raise ValueError(f"action_limits.speed must be two finite numbers (low, high), got {given}")
        lo, hi = self.speed
        if not 0 < lo < hi:
            raise ValueError(f"action_limits.speed must satisfy 0 < low < high, got {self.speed!r}")
        object.__setattr__(self, "gamma", number("action_limits.gamma", self.gamma, 0.0, np.pi / 2,
                                                 low_open=True, high_open=True))
        object.__setattr__(self, "course_change", number("action_limits.course_change", self.course_change, 0.0, np.pi,
                                                         low_open=True, high_open=True,
                                                         why="a change of +-pi has no turn direction"))
        for name in ("a_h", "a_v"):
            object.__setattr__(self, name, number(f"action_limits.{name}", getattr(self, name), 0.0, MAX_ACCELERATION,
                                                  low_open=True))

    def command_from_action(self, chaser: VehicleModel, action: np.ndarray, course: np.ndarray) -> np.ndarray:
        """Physical commands ``(..., 3)`` of normalised actions ``(..., >=3)`` for ``chaser``;
        autopilot course commands are ``course + a_2 * course_change``."""
        lo, hi = self.speed
        a = np.asarray(action, dtype=float)[..., :COMMAND_DIM]
        cmd = np.empty(a.shape)
        cmd[..., 0] = lo + 0.5 * (a[..., 0] + 1.0) * (hi - lo)
        if chaser.model is Model.AUTOPILOT:
            cmd[..., 1] = a[..., 1] * self.gamma
            cmd[..., 2] = wrap_angle(course + a[..., 2] * self.course_change)
        else:
            cmd[..., 1] = a[..., 1] * self.a_h
            cmd[..., 2] = a[..., 2] * self.a_v
        return cmd

    def action_from_command(self, chaser: VehicleModel, command: np.ndarray, course: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`command_from_action`, clipped to [-1, 1]; ``(..., 3)``. ``course`` is
        the course an autopilot action is relative to: a policy passes its own estimate of it."""
        lo, hi = self.speed
        command = np.asarray(command, dtype=float)
        a = np.empty(command.shape[:-1] + (COMMAND_DIM,))
        a[..., 0] = 2.0 * (command[..., 0] - lo) / (hi - lo) - 1.0
        if chaser.model is Model.AUTOPILOT:
            a[..., 1] = command[..., 1] / self.gamma
            a[..., 2] = wrap_angle(command[..., 2] - course) / self.course_change
        else:
            a[..., 1] = command[..., 1] / self.a_h
            a[..., 2] = command[..., 2] / self.a_v
        return np.clip(a, -1.0, 1.0)

    def kernel_params(self, chaser: VehicleModel) -> np.ndarray:
        """This map and ``chaser``'s saturation packed for :data:`commands` (indices ``C_*``)."""
        autopilot = chaser.model is Model.AUTOPILOT
        low = np.full(3, -np.inf) if chaser.command_low is None else np.asarray(chaser.command_low, dtype=float)
        high = np.full(3, np.inf) if chaser.command_high is None else np.asarray(chaser.command_high, dtype=float)
        scales = (self.gamma, self.course_change) if autopilot else (self.a_h, self.a_v)
        return np.array([autopilot, *self.speed, *scales, *chaser.speed_limits, chaser.gamma_limit, *low, *high],
                        dtype=float)


def check_actions(actions: Any, shape: tuple[int, ...], axes: str, name: str = "actions") -> np.ndarray:
    """``actions`` as a float64 array of ``shape`` (whose axes ``axes`` names, e.g.
    ``"(B, N, action_dim)"``), or a ``TypeError`` / ``ValueError`` naming ``name``, what was
    expected and, for NaN/inf, which rows hold them. Booleans are not actions (``TypeError``).

    A tensor that requires grad (torch) is refused with a ``TypeError`` rather than detached: an
    action is data, and a policy that hands the env a node of its graph has a bug to fix
    (``tensor.detach()``). Other array-likes that cannot become a NumPy array (a GPU tensor) raise
    a ``TypeError`` too."""
    if isinstance(actions, (str, bytes)) or actions is None:
        raise TypeError(f"{name} must be a numeric array of shape {shape}, got {type(actions).__name__}")
    if getattr(actions, "requires_grad", False) is True:
        raise TypeError(f"{name} is a {type(actions).__name__} that requires grad; pass the action as data, "
                        f"e.g. tensor.detach().cpu().numpy()")
    try:
        arr = np.asarray(actions)
    except ValueError as exc:  # ragged nested sequences
        raise ValueError(f"{name} must be a numeric array of shape {shape}: {exc}") from None
    except (TypeError, RuntimeError) as exc:  # e.g. a tensor on a GPU, or inside a sequence that requires grad
        raise TypeError(f"{name} must be a numeric array of shape {shape}, got a {type(actions).__name__} that "
                        f"does not convert to one ({exc})") from None
    if arr.dtype.kind not in "iuf":
        raise TypeError(f"{name} must be a real numeric array of shape {shape}, got dtype {arr.dtype}")
    if arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape} {axes}, got {arr.shape}")
    arr = arr.astype(np.float64)
    finite = np.isfinite(arr).all(axis=-1)
    if arr.ndim == 1 and not finite:
        raise ValueError(f"{name} must be finite (NaN/inf actions are rejected), got non-finite {arr.tolist()}")
    if not finite.all():
        rows = [tuple(r) if len(r) > 1 else r[0] for r in np.argwhere(~finite).tolist()]
        raise ValueError(f"{name} must be finite (NaN/inf actions are rejected), got non-finite rows {rows} "
                         f"of an array of shape {shape}")
    return arr


# ---------------------------------------------------------------------------------------------
# kernels: clipping and the action -> command map
# ---------------------------------------------------------------------------------------------
#: Indices into the packed action-to-command parameters (:meth:`ActionLimits.kernel_params`).
(C_AUTOPILOT, C_SPEED_LOW, C_SPEED_HIGH, C_SCALE_1, C_SCALE_2, C_V_MIN, C_V_MAX, C_GAMMA_LIMIT,
 C_LOW, C_HIGH) = (0, 1, 2, 3, 4, 5, 6, 7, 8, 11)


def _clip_actions_reference(actions: np.ndarray, clipped: np.ndarray, flags: np.ndarray) -> None:
    np.clip(actions, -1.0, 1.0, out=clipped)
    flags[...] = np.any(clipped != actions, axis=-1)


@kernel(_clip_actions_reference)
def clip_actions(actions: np.ndarray, clipped: np.ndarray, flags: np.ndarray) -> None:
    """``clipped = clip(actions, -1, 1)`` for actions ``(B, N, A)``; ``flags`` ``(B, N)``: any entry clipped."""
    B, N, A = actions.shape
    for b in range(B):
        for i in range(N):
            hit = False
            for j in range(A):
                a = actions[b, i, j]
                c = -1.0 if a < -1.0 else (1.0 if a > 1.0 else a)
                clipped[b, i, j] = c
                hit = hit or c != a
            flags[b, i] = hit


def _commands_reference(actions: np.ndarray, course: np.ndarray, params: np.ndarray, command: np.ndarray,
                        saturated: np.ndarray, flags: np.ndarray) -> None:
    autopilot = params[C_AUTOPILOT] != 0.0
    lo, hi = params[C_SPEED_LOW], params[C_SPEED_HIGH]
    command[..., 0] = lo + 0.5 * (actions[..., 0] + 1.0) * (hi - lo)
    command[..., 1] = actions[..., 1] * params[C_SCALE_1]
    if autopilot:
        command[..., 2] = wrap_angle(course + actions[..., 2] * params[C_SCALE_2])
    else:
        command[..., 2] = actions[..., 2] * params[C_SCALE_2]
    low, high = params[C_LOW : C_LOW + 3], params[C_HIGH : C_HIGH + 3]
    saturated[...] = command
    saturated[..., 0] = np.minimum(np.maximum(command[..., 0], params[C_V_MIN]), params[C_V_MAX])
    if autopilot:
        saturated[..., 1] = np.minimum(np.maximum(command[..., 1], -params[C_GAMMA_LIMIT]), params[C_GAMMA_LIMIT])
        saturated[..., 2] = wrap_angle(command[..., 2])
    bounded = 2 if autopilot else 3  # an autopilot course command is an angle: never bounded
    saturated[..., :bounded] = np.minimum(np.maximum(saturated[..., :bounded], low[:bounded]), high[:bounded])
    flags[...] = np.any(np.abs(saturated - command) > 1e-12, axis=-1)


@kernel(_commands_reference)
def commands(actions: np.ndarray, course: np.ndarray, params: np.ndarray, command: np.ndarray,
             saturated: np.ndarray, flags: np.ndarray) -> None:
    """Physical commands of normalised actions ``(B, N, >=3)`` in [-1, 1] and their saturation.

    ``command`` ``(B, N, 3)`` is :meth:`ActionLimits.command_from_action` (for autopilot chasers
    the course command ``wrap(course + a_2 course_change)`` relative to the current course
    ``(B, N)``); ``saturated`` is :meth:`VehicleModel.saturate` of it (speed band, flight-path
    limit, course wrapped, optional command limits -- never on an autopilot course); ``flags``
    ``(B, N)``: saturation moved the command by more than 1e-12.
    """
    B, N = command.shape[0], command.shape[1]
    autopilot = params[C_AUTOPILOT] != 0.0
    lo, hi = params[C_SPEED_LOW], params[C_SPEED_HIGH]
    for b in range(B):
        for i in range(N):
            u0 = lo + 0.5 * (actions[b, i, 0] + 1.0) * (hi - lo)
            if autopilot:
                u1 = actions[b, i, 1] * params[C_SCALE_1]
                u2 = wrap(course[b, i] + actions[b, i, 2] * params[C_SCALE_2])
            else:
                u1 = actions[b, i, 1] * params[C_SCALE_1]
                u2 = actions[b, i, 2] * params[C_SCALE_2]
            s0 = min(max(u0, params[C_V_MIN]), params[C_V_MAX])
            s1, s2 = u1, u2
            if autopilot:
                s1 = min(max(u1, -params[C_GAMMA_LIMIT]), params[C_GAMMA_LIMIT])
                s2 = wrap(u2)
            s0 = min(max(s0, params[C_LOW]), params[C_HIGH])
            s1 = min(max(s1, params[C_LOW + 1]), params[C_HIGH + 1])
            if not autopilot:
                s2 = min(max(s2, params[C_LOW + 2]), params[C_HIGH + 2])
            command[b, i, 0], command[b, i, 1], command[b, i, 2] = u0, u1, u2
            saturated[b, i, 0], saturated[b, i, 1], saturated[b, i, 2] = s0, s1, s2
            flags[b, i] = abs(s0 - u0) > 1e-12 or abs(s1 - u1) > 1e-12 or abs(s2 - u2) > 1e-12
