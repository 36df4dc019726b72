"""Point-mass vehicle dynamics of the dissertation (Chapter 2), vectorised over leading axes.

States are :mod:`.state`'s ``[x, y, z, v_g, gamma, chi]``; every function accepts arrays with any
number of leading axes, e.g. ``(B, N, 6)`` for B episodes of N vehicles; commands are ``(..., 3)``.

Two models (both used for chasers and for the target):

* :attr:`Model.AUTOPILOT` -- Eq. 2.1, first-order autopilot, command ``[v_c, gamma_c, chi_c]``::

      xdot = v cos(gamma) cos(chi),  ydot = v cos(gamma) sin(chi),  zdot = v sin(gamma)
      vdot = c1 (v_c - v),  gammadot = c2 (gamma_c - gamma),  chidot = c3 (chi_c - chi)

  The course error ``chi_c - chi`` is wrapped to (-pi, pi] so that the vehicle turns the short
  way; this is the only reading under which a heading command near +-pi is meaningful.

* :attr:`Model.ACCELERATION` -- Eq. 2.6, command ``[v_c, a_h, a_v]``::

      vdot = c1 (v_c - v),  gammadot = a_v / v,  chidot = a_h / (v cos(gamma))

  The target of Eq. 2.7 is this model driven by a known input program (:mod:`.targets`);
  ``c1 = 1`` for the target (docs/dissertation.md#eq-3-16).

Integration (:data:`vehicle_step`, the kernel the world runs), with the command held constant over
the control period T (zero-order hold; docs/dissertation.md#exact-lag):

* Eq. 2.1 exactly: under a held command each autopilot channel is a first-order lag,
  ``v(t) = v_c + (v_0 - v_c) e^{-c1 t}``, ``gamma(t) = gamma_c + (gamma_0 - gamma_c) e^{-c2 t}``,
  ``chi(t) = chi_0 + wrap(chi_c - chi_0) (1 - e^{-c3 t})`` (the wrapped error only shrinks, so it
  never crosses +-pi), and the position is the integral of the velocity along that path, by
  Gauss-Legendre quadrature (:data:`LAG_NODES` nodes on each of ``ceil(c_max T / LAG_SPAN)``
  intervals). The model's ``substeps`` do not apply.
* Eq. 2.6 by classical RK4 (Section 2.7) in ``substeps`` steps per period, each followed by the
  projection onto the physical set.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum
from typing import Callable

import math

import numpy as np
from numba import prange

from ..checks import finite_tuple, float_array, number, shown
from ..compiled import block, helper, kernel
from .state import CHI, CONTROL_PERIOD, GAMMA, STATE_DIM, V, velocity, wrap, wrap_angle

#: Indices into a vehicle's packed parameter vector (:attr:`VehicleModel.kernel_params`).
P_ACCELERATION, P_C1, P_C2, P_C3, P_V_MIN, P_V_MAX, P_GAMMA_LIMIT, P_SUBSTEPS = range(8)

#: Speeds (m/s) a vehicle may be commanded to or held at: Mach 3, far beyond any UAV modelled here.
MAX_SPEED = 1_000.0
#: Ranges (m) a radio, a sensor or a target's threat detection may be given: Earth's diameter
#: (12,742 km) rounded up, beyond any link or sight between aircraft (and its square far from overflow).
MAX_RANGE = 1e7
#: Acceleration commands (m/s^2) of Eq. 2.6, about 100 g: beyond any airframe, and small enough
#: that a target filter's input prior (its square) and a turn's rate stay far from overflow.
MAX_ACCELERATION = 1_000.0
#: Bandwidths c1, c2, c3 (1/s) of Eq. 2.1 and the speed gain of Eq. 2.6: ten times the thesis's
#: fastest autopilot (c = 100 1/s, Section 3.2), a lag of a millisecond. A period's cost grows with
#: c dt -- the exact step's quadrature intervals (:data:`LAG_SPAN`), the own filters' Riccati
#: sub-steps -- so this also bounds the work of a step (2,000 intervals at a 1 s period).
MAX_GAIN = 1_000.0
#: RK4 sub-steps per control period (Eq. 2.6): at :data:`MAX_GAIN` and a 1 s period RK4 is stable
#: from 360 sub-steps on (:data:`RK4_STABILITY`); more only costs time.
MAX_SUBSTEPS = 1_000
#: RK4's stability limit on the negative real axis (``|R(-2.785)| = 1``): the speed lag of Eq. 2.6
#: (rate c1) integrates stably in sub-steps ``h`` with ``c1 h`` at most this, and diverges beyond.
RK4_STABILITY = 2.785


class Model(str, Enum):
    """Which of the dissertation's vehicle models a vehicle follows."""

    AUTOPILOT = "autopilot"  # Eq. 2.1
    ACCELERATION = "acceleration"  # Eq. 2.6


def _kinematics_jacobian(state: np.ndarray, jac: np.ndarray) -> None:
    """Fill d(position rates)/d(v, gamma, chi) into ``jac[..., :3, 3:]`` (F_rd1 of Eq. 3.16)."""
    v, g, c = state[..., V], state[..., GAMMA], state[..., CHI]
    cg, sg, cc, sc = np.cos(g), np.sin(g), np.cos(c), np.sin(c)
    jac[..., 0, 3] = cg * cc
    jac[..., 0, 4] = -v * sg * cc
    jac[..., 0, 5] = -v * cg * sc
    jac[..., 1, 3] = cg * sc
    jac[..., 1, 4] = -v * sg * sc
    jac[..., 1, 5] = v * cg * cc
    jac[..., 2, 3] = sg
    jac[..., 2, 4] = v * cg


def autopilot_rhs(state: np.ndarray, command: np.ndarray, gains: np.ndarray) -> np.ndarray:
    """Eq. 2.1: state derivative for command ``[v_c, gamma_c, chi_c]`` and ``gains = [c1, c2, c3]``."""
    out = np.empty(np.broadcast_shapes(state.shape, command.shape[:-1] + (STATE_DIM,)))
    out[..., :3] = velocity(state)
    out[..., V] = gains[..., 0] * (command[..., 0] - state[..., V])
    out[..., GAMMA] = gains[..., 1] * (command[..., 1] - state[..., GAMMA])
    out[..., CHI] = gains[..., 2] * wrap_angle(command[..., 2] - state[..., CHI])
    return out


def autopilot_jacobian(state: np.ndarray, command: np.ndarray, gains: np.ndarray) -> np.ndarray:
    """d(autopilot_rhs)/d(state), ``(..., 6, 6)``: [[0, F_d], [0, diag(-c1, -c2, -c3)]] (Sec. 3.2)."""
    shape = np.broadcast_shapes(state.shape, command.shape[:-1] + (STATE_DIM,))
    jac = np.zeros(shape + (STATE_DIM,))
    state = np.broadcast_to(state, shape)
    _kinematics_jacobian(state, jac)
    jac[..., V, V] = -gains[..., 0]
    jac[..., GAMMA, GAMMA] = -gains[..., 1]
    jac[..., CHI, CHI] = -gains[..., 2]
    return jac


def acceleration_rhs(state: np.ndarray, command: np.ndarray, gains: np.ndarray) -> np.ndarray:
    """Eq. 2.6: state derivative for command ``[v_c, a_h, a_v]``; only ``gains[..., 0] = c1`` is used."""
    out = np.empty(np.broadcast_shapes(state.shape, command.shape[:-1] + (STATE_DIM,)))
    v, g = state[..., V], state[..., GAMMA]
    out[..., :3] = velocity(state)
    out[..., V] = gains[..., 0] * (command[..., 0] - v)
    out[..., GAMMA] = command[..., 2] / v
    out[..., CHI] = command[..., 1] / (v * np.cos(g))
    return out


def acceleration_jacobian(state: np.ndarray, command: np.ndarray, gains: np.ndarray) -> np.ndarray:
    """d(acceleration_rhs)/d(state), ``(..., 6, 6)``, with every term (docs/dissertation.md#eq-3-16: F_rd2 drops some)."""
    shape = np.broadcast_shapes(state.shape, command.shape[:-1] + (STATE_DIM,))
    jac = np.zeros(shape + (STATE_DIM,))
    state = np.broadcast_to(state, shape)
    _kinematics_jacobian(state, jac)
    v, g = state[..., V], state[..., GAMMA]
    a_h, a_v = command[..., 1], command[..., 2]
    cg = np.cos(g)
    jac[..., V, V] = -gains[..., 0]
    jac[..., GAMMA, V] = -a_v / v**2
    jac[..., CHI, V] = -a_h / (v**2 * cg)
    jac[..., CHI, GAMMA] = a_h * np.sin(g) / (v * cg**2)
    return jac


Rhs = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]

_RHS: dict[Model, tuple[Rhs, Rhs]] = {
    Model.AUTOPILOT: (autopilot_rhs, autopilot_jacobian),
    Model.ACCELERATION: (acceleration_rhs, acceleration_jacobian),
}


def rk4_step(f: Callable[[np.ndarray], np.ndarray], x: np.ndarray, h: float) -> np.ndarray:
    """One classical 4th-order Runge-Kutta step of the autonomous ODE ``xdot = f(x)`` (Sec. 2.7)."""
    k1 = f(x)
    k2 = f(x + 0.5 * h * k1)
    k3 = f(x + 0.5 * h * k2)
    k4 = f(x + h * k3)
    return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


@dataclass(frozen=True)
class VehicleModel:
    """A vehicle model with its gains and (optional) physical limits.

    Parameters
    ----------
    model:
        :class:`Model` (or its string value): ``"autopilot"`` (Eq. 2.1) or ``"acceleration"`` (Eq. 2.6).
    gains:
        ``(c1, c2, c3)``, the autopilot bandwidths in 1/s (Eq. 2.1), each in ``(0, MAX_GAIN]``; the
        acceleration model uses c1 only.
    speed_limits:
        ``(v_min, v_max)`` in m/s, ``v_min`` at most :data:`MAX_SPEED`. The speed command is saturated
        to this band and the integrated speed projected onto it. Default ``(0.5, inf)``: permissive,
        only keeping Eq. 2.6's 1/v finite.
    gamma_limit:
        Largest ``|gamma|`` in radians; the flight-path command (autopilot) is saturated to it and
        the state projected. Default 85 deg, keeping Eq. 2.6's 1/cos(gamma) finite.
    command_low, command_high:
        Optional saturation of the whole command vector (length-3 sequences, ``None`` = no limit,
        ``+-inf`` none on a component). For the autopilot model the course command is an angle and
        is never saturated.
    substeps:
        RK4 steps per control period of the acceleration model (Eq. 2.6), at most
        :data:`MAX_SUBSTEPS`; the autopilot model (Eq. 2.1) is integrated exactly (module docs).
    """

    model: Model = Model.AUTOPILOT
    gains: tuple[float, float, float] = (10.0, 10.0, 10.0)
    speed_limits: tuple[float, float] = (0.5, float("inf"))
    gamma_limit: float = float(np.deg2rad(85.0))
    command_low: tuple[float, float, float] | None = None
    command_high: tuple[float, float, float] | None = None
    substeps: int = 4
    _gains: np.ndarray = field(init=False, repr=False, compare=False)
    _kernel_params: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        try:
            object.__setattr__(self, "model", Model(self.model))
        except (TypeError, ValueError):
            raise ValueError(
                f"model must be one of {[m.value for m in Model]}, got {self.model!r}"
            ) from None
        gains = finite_tuple(self.gains, 3, "gains")
        if not all(0.0 < c <= MAX_GAIN for c in gains):
            raise ValueError(f"gains must be three finite positive numbers (c1, c2, c3) of at most {MAX_GAIN:g} 1/s, "
                             f"got {self.gains!r}")
        object.__setattr__(self, "gains", gains)
        limits = float_array(self.speed_limits, "speed_limits", "two speeds (v_min, v_max)")
        if limits.shape != (2,) or np.isnan(limits).any():
            shown_limits = shown(self.speed_limits) if limits.shape == (2,) else repr(self.speed_limits)
            raise ValueError(f"speed_limits must be two speeds (v_min, v_max), got {shown_limits}")
        v_min = number("speed_limits: v_min", limits[0], 0.0, MAX_SPEED, low_open=True)
        v_max = float(limits[1])
        if not v_min < v_max:
            raise ValueError(f"speed_limits must satisfy 0 < v_min < v_max, got {self.speed_limits!r}")
        object.__setattr__(self, "speed_limits", (v_min, v_max))
        object.__setattr__(self, "gamma_limit", number("gamma_limit", self.gamma_limit, 0.0, np.pi / 2,
                                                       low_open=True, high_open=True))
        for name in ("command_low", "command_high"):
            object.__setattr__(self, name, _command_limit(name, getattr(self, name)))
        low, high = self.command_low, self.command_high
        if low is not None and high is not None and any(lo > hi for lo, hi in zip(low, high)):
            raise ValueError(f"command_low must not exceed command_high, got {low!r} and {high!r}")
        if low is not None and low[0] > MAX_SPEED:
            raise ValueError(f"command_low[0], the floor of the speed command, must be at most {MAX_SPEED:g} m/s, "
                             f"got {low[0]:g}")
        object.__setattr__(self, "substeps", number("substeps", self.substeps, 1, MAX_SUBSTEPS, integer=True))
        object.__setattr__(self, "_gains", np.asarray(gains))
        params = np.array([self.model is Model.ACCELERATION, *gains, v_min, v_max, self.gamma_limit, self.substeps],
                          dtype=float)
        object.__setattr__(self, "_kernel_params", params)

    @classmethod
    def from_kernel_params(cls, params: np.ndarray) -> VehicleModel:
        """The model that :attr:`kernel_params` packed (without the optional command limits,
        which the packed form does not carry)."""
        model = Model.ACCELERATION if params[P_ACCELERATION] != 0.0 else Model.AUTOPILOT
        return cls(model, gains=tuple(float(c) for c in params[P_C1 : P_C3 + 1]),
                   speed_limits=(float(params[P_V_MIN]), float(params[P_V_MAX])),
                   gamma_limit=float(params[P_GAMMA_LIMIT]), substeps=int(params[P_SUBSTEPS]))

    @property
    def kernel_params(self) -> np.ndarray:
        """The model packed for the kernels (indices ``P_*``):
        ``[is_acceleration, c1, c2, c3, v_min, v_max, gamma_limit, substeps]``."""
        return self._kernel_params

    # -- model functions -------------------------------------------------------------------
    def rhs(self, state: np.ndarray, command: np.ndarray) -> np.ndarray:
        """State derivative ``f(state, command)``."""
        return _RHS[self.model][0](state, command, self._gains)

    def jacobian(self, state: np.ndarray, command: np.ndarray) -> np.ndarray:
        """``df/dstate`` as ``(..., 6, 6)``."""
        return _RHS[self.model][1](state, command, self._gains)

    def saturate(self, command: np.ndarray) -> np.ndarray:
        """Apply the speed band, the flight-path limit and the optional command limits."""
        cmd = np.array(command, dtype=float, copy=True)
        v_min, v_max = self.speed_limits
        cmd[..., 0] = np.clip(cmd[..., 0], v_min, v_max)
        if self.model is Model.AUTOPILOT:
            cmd[..., 1] = np.clip(cmd[..., 1], -self.gamma_limit, self.gamma_limit)
            cmd[..., 2] = wrap_angle(cmd[..., 2])
        if self.command_low is not None or self.command_high is not None:
            lo = np.full(3, -np.inf) if self.command_low is None else np.asarray(self.command_low, float)
            hi = np.full(3, np.inf) if self.command_high is None else np.asarray(self.command_high, float)
            if self.model is Model.AUTOPILOT:
                lo, hi = lo.copy(), hi.copy()
                lo[2], hi[2] = -np.inf, np.inf
            cmd = np.clip(cmd, lo, hi)
        return cmd

    def project(self, state: np.ndarray) -> np.ndarray:
        """Project states onto the physical set: speed band, |gamma| limit, chi wrapped (in place)."""
        return _project_states(state, self._kernel_params)

    def step(self, state: np.ndarray, command: np.ndarray, dt: float = CONTROL_PERIOD) -> np.ndarray:
        """Advance states ``(..., 6)`` by ``dt`` under zero-order-held, saturated commands ``(..., 3)``
        (:data:`vehicle_step`). The command is used as given: call :meth:`saturate` first where
        limits should apply. Returns a new array; ``state`` is not modified."""
        shape = np.broadcast_shapes(np.shape(state)[:-1], np.shape(command)[:-1])
        x = np.array(np.broadcast_to(state, shape + (STATE_DIM,)), dtype=float, order="C")
        u = np.array(np.broadcast_to(command, shape + (3,)), dtype=float, order="C")
        vehicle_step(x.reshape(1, -1, STATE_DIM), u.reshape(1, -1, 3), self._kernel_params, float(dt),
                     np.ones(1, dtype=bool), NO_NOISE, NO_NORMALS)
        return x


def _command_limit(name: str, bound: object) -> tuple[float, float, float] | None:
    """``None``, or three limits of a command vector (``+-inf``: none on that component; not NaN)."""
    if bound is None:
        return None
    limits = float_array(bound, name, "None or three command limits")
    if limits.shape != (3,) or np.isnan(limits).any():
        given = shown(bound) if limits.shape == (3,) else repr(bound)
        raise ValueError(f"{name} must be None or a length-3 sequence of limits (+-inf for none), got {given}")
    return tuple(float(b) for b in limits)


def target_model(model: Model | str = Model.ACCELERATION, **kwargs) -> VehicleModel:
    """The target's vehicle model; defaults to Eq. 2.6 with ``c1 = 1`` (docs/dissertation.md#eq-3-16)."""
    kwargs.setdefault("gains", (1.0, 1.0, 1.0))
    return VehicleModel(model=Model(model), **kwargs)


# ---------------------------------------------------------------------------------------------
# the integration kernel: NumPy reference and compiled body
# ---------------------------------------------------------------------------------------------
#: Stand-ins for :data:`vehicle_step`'s process noise when the truth has none.
NO_NOISE = np.zeros(0)
NO_NORMALS = np.zeros((1, 1, 3))


def _project_states(state: np.ndarray, params: np.ndarray) -> np.ndarray:
    """Project states ``(..., 6)`` in place onto the set of the packed vehicle ``params``."""
    np.clip(state[..., V], params[P_V_MIN], params[P_V_MAX], out=state[..., V])
    np.clip(state[..., GAMMA], -params[P_GAMMA_LIMIT], params[P_GAMMA_LIMIT], out=state[..., GAMMA])
    state[..., CHI] = wrap_angle(state[..., CHI])
    return state


#: Gauss-Legendre nodes per quadrature interval of the exact autopilot step (exact for polynomials
#: of degree 2 * LAG_NODES - 1).
LAG_NODES = 5
#: Largest ``c_max h`` of one quadrature interval: at 0.5 the position's error over a period is
#: below 1e-8 m at tens of m/s even as the course swings by a radian, a thousandth of RK4's in 4
#: substeps (tests/test_kernels.py and tests/test_dynamics.py hold it to RK4 at dt / 640).
LAG_SPAN = 0.5
_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(LAG_NODES)


@helper
def lag_intervals(params: np.ndarray, dt: float) -> int:
    """Quadrature intervals of the exact autopilot step: ``c_max dt / LAG_SPAN`` rounded up."""
    return max(1, int(math.ceil(max(params[P_C1], params[P_C2], params[P_C3]) * dt / LAG_SPAN)))


@helper
def lag_table(params: np.ndarray, dt: float, decay: np.ndarray, weights: np.ndarray) -> int:
    """The exact autopilot step's shared factors (:func:`lag_intervals` intervals of
    :data:`LAG_NODES` Gauss-Legendre nodes): ``decay[j] = e^{-c_i t_j}`` ``(nodes + 1, 3)`` at every
    node time ``t_j`` and, last, at ``dt``; ``weights[j]`` the node's weight times half its
    interval. Returns the number of nodes."""
    intervals = lag_intervals(params, dt)
    half = 0.5 * dt / intervals
    j = 0
    for interval in range(intervals):
        mid = (2 * interval + 1) * half
        for q in range(LAG_NODES):
            t = mid + half * _GL_NODES[q]
            for i in range(3):
                decay[j, i] = math.exp(-params[P_C1 + i] * t)
            weights[j] = half * _GL_WEIGHTS[q]
            j += 1
    for i in range(3):
        decay[j, i] = math.exp(-params[P_C1 + i] * dt)
    return j


def _lag_step_reference(x: np.ndarray, command: np.ndarray, params: np.ndarray, dt: float) -> np.ndarray:
    """Eq. 2.1's exact step of states ``(..., 6)`` under held ``command`` (module docs)."""
    nodes = lag_intervals.py_func(params, dt) * LAG_NODES
    decay, weights = np.empty((nodes + 1, 3)), np.empty(nodes)
    lag_table.py_func(params, dt, decay, weights)
    v0, g0, c0 = x[..., V], x[..., GAMMA], x[..., CHI]
    dv, dg = v0 - command[..., 0], g0 - command[..., 1]
    dc = wrap_angle(command[..., 2] - c0)
    out = x.copy()
    acc = np.zeros(x.shape[:-1] + (3,))
    for j in range(nodes):
        v = command[..., 0] + dv * decay[j, 0]
        g = command[..., 1] + dg * decay[j, 1]
        c = c0 + dc * (1.0 - decay[j, 2])
        vcg = v * np.cos(g)
        acc[..., 0] += weights[j] * (vcg * np.cos(c))
        acc[..., 1] += weights[j] * (vcg * np.sin(c))
        acc[..., 2] += weights[j] * (v * np.sin(g))
    out[..., :3] = x[..., :3] + acc
    out[..., V] = command[..., 0] + dv * decay[nodes, 0]
    out[..., GAMMA] = command[..., 1] + dg * decay[nodes, 1]
    out[..., CHI] = c0 + dc * (1.0 - decay[nodes, 2])
    return _project_states(out, params)


def _vehicle_step_reference(state: np.ndarray, command: np.ndarray, params: np.ndarray, dt: float,
                            live: np.ndarray, std: np.ndarray, normals: np.ndarray) -> None:
    """NumPy reference of :data:`vehicle_step` (same arguments)."""
    if params[P_ACCELERATION] != 0.0:
        gains = params[P_C1 : P_C3 + 1]
        substeps = int(params[P_SUBSTEPS])
        h = dt / substeps
        x = state.copy()
        for _ in range(substeps):
            x = _project_states(rk4_step(lambda s: acceleration_rhs(s, command, gains), x, h), params)
    else:
        x = _lag_step_reference(state, command, params, dt)
    if std.shape[0] > 0:
        x[..., V:] = x[..., V:] + normals * std
        _project_states(x, params)
    state[live] = x[live]


@helper
def vehicle_rhs(v, g, c, u0, u1, u2, p):
    """Eq. 2.1 (autopilot) or Eq. 2.6 (acceleration) at one state: the scalar form of
    :func:`autopilot_rhs` / :func:`acceleration_rhs`."""
    cg = math.cos(g)
    vcg = v * cg
    d0 = vcg * math.cos(c)
    d1 = vcg * math.sin(c)
    d2 = v * math.sin(g)
    d3 = p[P_C1] * (u0 - v)
    if p[P_ACCELERATION] != 0.0:
        d4 = u2 / v
        d5 = u1 / (v * cg)
    else:
        d4 = p[P_C2] * (u1 - g)
        d5 = p[P_C3] * wrap(u2 - c)
    return d0, d1, d2, d3, d4, d5


@helper
def _project(v, g, c, p):
    """:func:`_project_states` of one state's (v, gamma, chi)."""
    if v < p[P_V_MIN]:
        v = p[P_V_MIN]
    elif v > p[P_V_MAX]:
        v = p[P_V_MAX]
    lim = p[P_GAMMA_LIMIT]
    if g < -lim:
        g = -lim
    elif g > lim:
        g = lim
    return v, g, wrap(c)


@helper
def _rk4(x0, x1, x2, x3, x4, x5, u0, u1, u2, p, h):
    """One RK4 step of :func:`vehicle_rhs` (``rk4_step``'s operation order), then :func:`_project`."""
    hh, h6 = 0.5 * h, h / 6.0
    a0, a1, a2, a3, a4, a5 = vehicle_rhs(x3, x4, x5, u0, u1, u2, p)
    b0, b1, b2, b3, b4, b5 = vehicle_rhs(x3 + hh * a3, x4 + hh * a4, x5 + hh * a5, u0, u1, u2, p)
    c0, c1, c2, c3, c4, c5 = vehicle_rhs(x3 + hh * b3, x4 + hh * b4, x5 + hh * b5, u0, u1, u2, p)
    d0, d1, d2, d3, d4, d5 = vehicle_rhs(x3 + h * c3, x4 + h * c4, x5 + h * c5, u0, u1, u2, p)
    x0 = x0 + h6 * (a0 + 2.0 * b0 + 2.0 * c0 + d0)
    x1 = x1 + h6 * (a1 + 2.0 * b1 + 2.0 * c1 + d1)
    x2 = x2 + h6 * (a2 + 2.0 * b2 + 2.0 * c2 + d2)
    x3, x4, x5 = _project(x3 + h6 * (a3 + 2.0 * b3 + 2.0 * c3 + d3), x4 + h6 * (a4 + 2.0 * b4 + 2.0 * c4 + d4),
                          x5 + h6 * (a5 + 2.0 * b5 + 2.0 * c5 + d5), p)
    return x0, x1, x2, x3, x4, x5


@helper
def _lag_step(x0, x1, x2, x3, x4, x5, u0, u1, u2, p, decay, weights, nodes):
    """Eq. 2.1's exact step of one state (:func:`_lag_step_reference`), then :func:`_project`."""
    dv, dg, dc = x3 - u0, x4 - u1, wrap(u2 - x5)
    a0 = a1 = a2 = 0.0
    for j in range(nodes):
        v = u0 + dv * decay[j, 0]
        g = u1 + dg * decay[j, 1]
        c = x5 + dc * (1.0 - decay[j, 2])
        vcg = v * math.cos(g)
        a0 += weights[j] * (vcg * math.cos(c))
        a1 += weights[j] * (vcg * math.sin(c))
        a2 += weights[j] * (v * math.sin(g))
    v, g, c = _project(u0 + dv * decay[nodes, 0], u1 + dg * decay[nodes, 1], x5 + dc * (1.0 - decay[nodes, 2]), p)
    return x0 + a0, x1 + a1, x2 + a2, v, g, c


@kernel(_vehicle_step_reference, min_rows=128)
def vehicle_step(state: np.ndarray, command: np.ndarray, params: np.ndarray, dt: float,
                 live: np.ndarray, std: np.ndarray, normals: np.ndarray, chunks: int) -> None:
    """Advance vehicles ``state`` ``(B, K, 6)`` in place by one control period ``dt``.

    The zero-order-held ``command`` ``(B, K, 3)`` (already saturated) drives Eq. 2.1 or Eq. 2.6
    (``params``, :attr:`VehicleModel.kernel_params`); integration is classical RK4 (Sec. 2.7) in
    ``params[P_SUBSTEPS]`` sub-steps, each followed by the projection onto the physical set. Then,
    if ``std`` ``(3,)`` is non-empty, the truth process noise ``std * normals`` ``(B, K, 3)`` is
    added to (v, gamma, chi) and the state projected again (docs/dissertation.md#process-noise).
    Only episodes with ``live[b]`` are advanced; the others stay frozen.
    """
    B, K = state.shape[0], state.shape[1]
    exact = params[P_ACCELERATION] == 0.0
    n_sub = int(params[P_SUBSTEPS])
    h = dt / n_sub
    noisy = std.shape[0] > 0
    decay = np.empty((lag_intervals(params, dt) * LAG_NODES + 1, 3))
    weights = np.empty(decay.shape[0] - 1)
    nodes = lag_table(params, dt, decay, weights) if exact else 0
    for chunk in prange(chunks):
        lo, hi = block(chunk, chunks, B)
        for b in range(lo, hi):
            if not live[b]:
                continue
            for k in range(K):
                u0, u1, u2 = command[b, k, 0], command[b, k, 1], command[b, k, 2]
                x0, x1, x2, x3, x4, x5 = (state[b, k, 0], state[b, k, 1], state[b, k, 2],
                                          state[b, k, 3], state[b, k, 4], state[b, k, 5])
                if exact:
                    x0, x1, x2, x3, x4, x5 = _lag_step(x0, x1, x2, x3, x4, x5, u0, u1, u2, params, decay,
                                                       weights, nodes)
                else:
                    for _ in range(n_sub):
                        x0, x1, x2, x3, x4, x5 = _rk4(x0, x1, x2, x3, x4, x5, u0, u1, u2, params, h)
                if noisy:
                    x3, x4, x5 = _project(x3 + normals[b, k, 0] * std[0], x4 + normals[b, k, 1] * std[1],
                                          x5 + normals[b, k, 2] * std[2], params)
                state[b, k, 0], state[b, k, 1], state[b, k, 2] = x0, x1, x2
                state[b, k, 3], state[b, k, 4], state[b, k, 5] = x3, x4, x5
