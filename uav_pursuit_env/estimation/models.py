"""Process and measurement models of the continuous-discrete EKFs (Sections 3.2, 3.3, 4.3).

The Stone Soup / filterpy split: *models* say what the system is, the *generic filter*
(:mod:`.ekf`) says how to estimate it.

* Process models -- :class:`VehicleProcessModel` (the target of Eq. 3.16 = Eq. 2.6 with
  ``c1 = 1`` and known input, or a chaser of Eq. 2.1 / 4.19 with its own known command),
  :class:`UnknownInputTargetModel` (target input appended as random walks),
  :class:`ManeuveringTargetModel` (Eq. 2.6 in Cartesian velocity, the default target model),
  :class:`ColoredNoiseAugmentedModel` (Section 3.3 shaping-filter states appended),
  :class:`StackedProcessModel` (e.g. target and chaser estimated jointly).
* Measurement models -- :class:`SeekerMeasurementModel` (range, azimuth, elevation, Eq. 2.9,
  ground site or onboard seeker), :class:`GpsImuMeasurementModel` (Eq. 2.10, ``H = I6``),
  :class:`ColoredMeasurementModel` (Eqs. 3.22 / 3.31, ``h_a = h + Z``, ``H_a = [H, I]``),
  :class:`StackedMeasurementModel` (simultaneous measurements, e.g. seeker + GPS/IMU),
  :class:`ComponentSubset` (some components of another model's measurement).

Models that the compiled filter kernels implement say so through ``kernel_form`` (the process
models) and ``kernel_kind`` (the measurement models); for the others it is ``None`` and the
generic NumPy filter runs.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple, Protocol, Sequence

import numpy as np

from ..sim.dynamics import Model, VehicleModel, target_model
from ..sim.sensors import GPS_IMU_WHITE_VARIANCE, SEEKER_ANGLES, SEEKER_WHITE_VARIANCE, seeker_h, seeker_jacobian
from ..sim.state import CHI, GAMMA, STATE_DIM
from ..sim.target_estimate import TRACK_DIM, TRACK_INPUT, TRACK_POSITION, TRACK_VELOCITY

#: Thesis process-noise density on (v_g, gamma, chi), Section 3.2: Q_r = diag(1, (0.57 pi/180)^2 x 2).
THESIS_PROCESS_NOISE = (1.0, float(np.deg2rad(0.57)) ** 2, float(np.deg2rad(0.57)) ** 2)


def _positive_vector(name: str, value: Sequence[float] | np.ndarray, size: int, allow_zero: bool) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (size,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be {size} finite numbers, got {value!r}")
    if np.any(arr < 0) or (not allow_zero and np.any(arr == 0)):
        kind = "non-negative" if allow_zero else "positive"
        raise ValueError(f"{name} must be {kind}, got {value!r}")
    return arr


def _covariance_matrix(name: str, value: Sequence[float] | np.ndarray, size: int) -> np.ndarray:
    """A ``(size, size)`` covariance from a matrix or from the ``size`` variances of its diagonal."""
    arr = np.asarray(value, dtype=float)
    if arr.shape == (size,):
        arr = np.diag(_positive_vector(name, arr, size, allow_zero=False))
    if arr.shape != (size, size) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be {size} variances or a ({size}, {size}) matrix, got shape {arr.shape}")
    if not np.allclose(arr, arr.T):
        raise ValueError(f"{name} must be symmetric")
    return arr


class KernelForm(NamedTuple):
    """How the compiled filter kernels run a process model: the vehicle's packed parameters, the
    relative-course flag, whether the input is estimated (states 6:9), and the components whose
    sign the alias guard flips."""

    params: np.ndarray
    relative_course: bool
    unknown_input: bool
    flip: np.ndarray


class ProcessModel(Protocol):
    """Continuous-time process model ``xdot = f(x, u) + G w``, ``E[w w^T] = Q delta``."""

    @property
    def dim(self) -> int: ...

    @property
    def angle_states(self) -> tuple[int, ...]: ...

    @property
    def alias_groups(self) -> tuple[tuple[int, int, tuple[int, ...]], ...]:
        """One ``(gamma_index, chi_index, flip)`` per vehicle in the state, for :func:`alias_guard`."""
        ...

    def rhs(self, state: np.ndarray, command: np.ndarray | None) -> np.ndarray: ...

    def jacobian(self, state: np.ndarray, command: np.ndarray | None) -> np.ndarray: ...

    def noise(self, state: np.ndarray) -> np.ndarray:
        """``G Q G^T`` ``(..., n, n)`` (continuous-time density)."""
        ...


class MeasurementModel(Protocol):
    """Discrete measurement model ``z_k = h(x_k) + v_k``, ``v_k ~ N(0, R_k)``."""

    @property
    def dim(self) -> int: ...

    @property
    def angle_components(self) -> tuple[int, ...]: ...

    def predict(self, state: np.ndarray, **context) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(h(x), H(x), R)`` with shapes ``(..., m)``, ``(..., m, n)``, ``(..., m, m)``."""
        ...


def _vehicle_noise_block(q: np.ndarray, n: int) -> np.ndarray:
    """``G Q G^T`` with ``G = [0_3; I_3; 0]`` (Section 3.2): ``q`` on (v_g, gamma, chi)."""
    gqg = np.zeros((n, n))
    gqg[3:6, 3:6] = np.diag(q)
    return gqg


# --------------------------------------------------------------------------------------------
# process models
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class VehicleProcessModel:
    """A vehicle of :mod:`dynamics` with a known input: 6 states ``[x, y, z, v_g, gamma, chi]``.

    * Target (Section 3.2, Eq. 3.16): ``vehicle = target_model()`` -- Eq. 2.6 with ``c1 = 1``
      (docs/dissertation.md#eq-3-16: Eq. 3.16's 4th row ``v_gr - v_gr`` is ``c1 (v_gr^c - v_gr)``, ``F_rd2`` implies
      ``c1 = 1``), command ``u_r = [v_c, a_h, a_v]`` known (the thesis's assumption).
    * Chaser (Sections 3.2, 4.3, Eqs. 2.1 / 4.19): ``vehicle = VehicleModel("autopilot", gains)``,
      command = the chaser's own ``[v_c, gamma_c, chi_c]``.

    The Jacobian is :meth:`VehicleModel.jacobian`, which keeps every term (docs/dissertation.md#eq-3-16: ``F_rd2`` of
    Eq. 3.16 drops ``d(a_v/v)/dv`` etc.). ``process_noise`` is the continuous-time density
    ``Q = diag(q_v, q_gamma, q_chi)`` entering through ``G = [0_3; I_3]`` (Eq. 3.19).

    ``relative_course=True`` is for an autopilot chaser whose course command is issued *relative
    to its current course* (the env's action ``chi_c = chi + delta``, fixed over the period): then
    ``chi(t_k + T) = chi(t_k) + delta (1 - e^{-c3 T})`` whatever ``chi(t_k)`` is, so a course error
    does not decay through the autopilot. The filter is given ``chi_c = chi_hat + delta`` (the
    believed command: its mean prediction is then exact) and the Jacobian's ``d chidot / d chi``
    is 0 instead of ``-c3``; with ``-c3`` the covariance would shrink to ``q / (2 c3)`` and the
    filter would stop listening to its course measurements.
    """

    vehicle: VehicleModel = field(default_factory=target_model)
    process_noise: tuple[float, float, float] = THESIS_PROCESS_NOISE
    relative_course: bool = False
    _gqg: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.vehicle, VehicleModel):
            raise TypeError(f"vehicle must be a dynamics.VehicleModel, got {type(self.vehicle).__name__}")
        q = _positive_vector("process_noise", self.process_noise, 3, allow_zero=True)
        if self.relative_course and self.vehicle.model is not Model.AUTOPILOT:
            raise ValueError("relative_course applies to autopilot vehicles (Eq. 2.1) only")
        object.__setattr__(self, "_gqg", _vehicle_noise_block(q, STATE_DIM))

    dim = STATE_DIM
    angle_states = (GAMMA, CHI)
    alias_groups = ((GAMMA, CHI, ()),)

    @property
    def kernel_form(self) -> KernelForm:
        return KernelForm(self.vehicle.kernel_params, self.relative_course, False, np.zeros(0, dtype=np.int64))

    def rhs(self, state: np.ndarray, command: np.ndarray | None) -> np.ndarray:
        if command is None:
            raise ValueError("command must be given: this model's input is known")
        return self.vehicle.rhs(state, np.asarray(command, dtype=float))

    def jacobian(self, state: np.ndarray, command: np.ndarray | None) -> np.ndarray:
        if command is None:
            raise ValueError("command must be given: this model's input is known")
        jac = self.vehicle.jacobian(state, np.asarray(command, dtype=float))
        if self.relative_course:
            jac[..., CHI, CHI] = 0.0
        return jac

    def noise(self, state: np.ndarray) -> np.ndarray:
        return self._gqg


#: Index of the input components appended by :class:`UnknownInputTargetModel`.
INPUT_V, INPUT_AH, INPUT_AV = STATE_DIM, STATE_DIM + 1, STATE_DIM + 2


@dataclass(frozen=True)
class UnknownInputTargetModel:
    """Target whose input program is unknown: 9 states ``[x, y, z, v_g, gamma, chi, v_c, a_h, a_v]``.

    The Eq. 2.6 input ``u = [v_c, a_h, a_v]`` is appended to the state and modelled as a random
    walk, ``du/dt = w_u`` with density ``input_noise``: this is what a policy that only sees
    seeker measurements faces. The target's velocity and acceleration then follow from the model
    at the estimate (:func:`~.kinematics.target_kinematics`), which replaces the "dirty
    derivative" (docs/dissertation.md#dirty-derivative). The Jacobian is ``[[F_x, F_u], [0, 0]]`` with ``F_x`` from
    :meth:`VehicleModel.jacobian` and ``F_u`` = d(Eq. 2.6)/du (diagonal entries ``c1``,
    ``1/(v cos gamma)`` for ``a_h`` -> chi, ``1/v`` for ``a_v`` -> gamma).
    """

    vehicle: VehicleModel = field(default_factory=target_model)
    process_noise: tuple[float, float, float] = THESIS_PROCESS_NOISE
    input_noise: tuple[float, float, float] = (0.1, 0.1, 0.1)
    _gqg: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.vehicle, VehicleModel):
            raise TypeError(f"vehicle must be a dynamics.VehicleModel, got {type(self.vehicle).__name__}")
        if self.vehicle.model is not Model.ACCELERATION:
            raise ValueError(f"vehicle must use the acceleration model (Eq. 2.6), got {self.vehicle.model.value!r}")
        q = _positive_vector("process_noise", self.process_noise, 3, allow_zero=True)
        qu = _positive_vector("input_noise", self.input_noise, 3, allow_zero=True)
        gqg = _vehicle_noise_block(q, self.dim)
        gqg[STATE_DIM:, STATE_DIM:] = np.diag(qu)
        object.__setattr__(self, "_gqg", gqg)

    dim = STATE_DIM + 3
    angle_states = (GAMMA, CHI)
    alias_groups = ((GAMMA, CHI, (INPUT_AH, INPUT_AV)),)

    @property
    def kernel_form(self) -> KernelForm:
        return KernelForm(self.vehicle.kernel_params, False, True, np.array([INPUT_AH, INPUT_AV], dtype=np.int64))

    def rhs(self, state: np.ndarray, command: np.ndarray | None = None) -> np.ndarray:
        """``[f(X, u), 0]``; ``command`` is ignored (the input is part of the state)."""
        out = np.zeros(np.shape(state))
        out[..., :STATE_DIM] = self.vehicle.rhs(state[..., :STATE_DIM], state[..., STATE_DIM:])
        return out

    def jacobian(self, state: np.ndarray, command: np.ndarray | None = None) -> np.ndarray:
        x, u = state[..., :STATE_DIM], state[..., STATE_DIM:]
        jac = np.zeros(np.shape(state) + (self.dim,))
        jac[..., :STATE_DIM, :STATE_DIM] = self.vehicle.jacobian(x, u)
        v, g = x[..., 3], x[..., GAMMA]
        jac[..., 3, INPUT_V] = self.vehicle.gains[0]
        jac[..., CHI, INPUT_AH] = 1.0 / (v * np.cos(g))
        jac[..., GAMMA, INPUT_AV] = 1.0 / v
        return jac

    def noise(self, state: np.ndarray) -> np.ndarray:
        return self._gqg


#: Speed (m/s) below which :class:`ManeuveringTargetModel`'s flight frame is taken at this speed
#: (the frame of a hovering target is undefined).
FRAME_SPEED_FLOOR = 1e-3
#: Least horizontal share of the speed the flight frame assumes (|gamma| <= 87 deg): at vertical
#: flight the course, and with it Eq. 2.6's ``a_h`` direction, is undefined (``chi' = a_h / (v cos
#: gamma)``); above it the frame's Jacobian holds the floor constant.
FRAME_HORIZONTAL_FLOOR = 0.05


def flight_frame(velocity: np.ndarray) -> tuple[np.ndarray, ...]:
    """Speed ``V``, horizontal speed ``rho`` and the unit vectors of Eq. 2.6's input directions at the
    inertial ``velocity`` ``(..., 3)``: ``t = v / V`` (the speed channel), ``n = (-v_y, v_x, 0) / rho``
    (horizontal normal: ``a_h`` turns the course, ``chi' = a_h / (V cos gamma)``) and ``e = t x n``
    (``a_v`` turns the flight path, ``gamma' = a_v / V``). ``V`` is floored at :data:`FRAME_SPEED_FLOOR`,
    ``rho`` at :data:`FRAME_HORIZONTAL_FLOOR` ``V``."""
    v = np.asarray(velocity, dtype=float)
    V = np.maximum(np.linalg.norm(v, axis=-1), FRAME_SPEED_FLOOR)
    rho = np.maximum(np.hypot(v[..., 0], v[..., 1]), FRAME_HORIZONTAL_FLOOR * V)
    t = v / V[..., None]
    n = np.stack((-v[..., 1] / rho, v[..., 0] / rho, np.zeros_like(rho)), axis=-1)
    return V, rho, t, n, np.cross(t, n)


def _skew(a: np.ndarray) -> np.ndarray:
    """``[a]x`` ``(..., 3, 3)``: ``[a]x b = a x b``."""
    out = np.zeros(a.shape + (3,))
    out[..., 0, 1], out[..., 0, 2], out[..., 1, 2] = -a[..., 2], a[..., 1], -a[..., 0]
    out[..., 1, 0], out[..., 2, 0], out[..., 2, 1] = a[..., 2], -a[..., 1], a[..., 0]
    return out


@dataclass(frozen=True)
class ManeuveringTargetModel:
    """Eq. 2.6's target in Cartesian velocity: the track states ``[p (3), v (3), u = (v_c, a_h, a_v)]``
    (:mod:`~uav_pursuit_env.sim.target_estimate`).

    The package's default target model (docs/dissertation.md#cartesian-target). The same physics as
    :class:`UnknownInputTargetModel` written without angles::

        p' = v
        v' = c1 (v_c - |v|) t + a_h n + a_v e          (Eq. 2.6 with t, n, e of :func:`flight_frame`)
        u' = -(u - u_mean) / tau + w_u                  (tau = None: u' = w_u, a random walk)

    so it has no mirror branch (no alias guard), no angle wrapping and no ``1 / cos(gamma)``: its
    only singularity is a target at rest, where the frame is floored. ``process_noise`` are the
    densities ``(q_v, q_gamma, q_chi)`` of the truth's channels (Eq. 3.19's Q), which put
    ``q_v t t^T + V^2 q_gamma e e^T + rho^2 q_chi n n^T`` on the velocity; ``input_noise`` the
    densities of ``w_u``; ``input_mean``, ``input_time_constant`` the Gauss-Markov input of a
    :class:`~uav_pursuit_env.sim.targets.ManeuverStatistics` (``tau = None``: random walk).
    """

    c1: float = 1.0
    process_noise: tuple[float, float, float] = (0.0, 0.0, 0.0)
    input_noise: tuple[float, float, float] = (1.0, 1.0, 0.1)
    input_mean: tuple[float, float, float] = (0.0, 0.0, 0.0)
    input_time_constant: float | None = None

    kernel_form = None
    dim = TRACK_DIM
    angle_states = ()
    alias_groups = ()

    def __post_init__(self) -> None:
        if not (np.isfinite(self.c1) and self.c1 > 0):
            raise ValueError(f"c1 must be a finite positive bandwidth, got {self.c1!r}")
        _positive_vector("process_noise", self.process_noise, 3, allow_zero=True)
        _positive_vector("input_noise", self.input_noise, 3, allow_zero=True)
        if np.shape(self.input_mean) != (3,) or not np.all(np.isfinite(self.input_mean)):
            raise ValueError(f"input_mean must be 3 finite numbers, got {self.input_mean!r}")
        tau = self.input_time_constant
        if tau is not None and not (np.isfinite(tau) and tau > 0):
            raise ValueError(f"input_time_constant must be None or a finite positive time, got {tau!r}")

    def acceleration(self, state: np.ndarray) -> np.ndarray:
        """The inertial acceleration ``v'`` ``(..., 3)`` at ``state``."""
        x = np.asarray(state, dtype=float)
        v, u = x[..., TRACK_VELOCITY], x[..., TRACK_INPUT]
        _, _, t, n, e = flight_frame(v)
        return self.c1 * (u[..., 0:1] * t - v) + u[..., 1:2] * n + u[..., 2:3] * e

    def rhs(self, state: np.ndarray, command: np.ndarray | None = None) -> np.ndarray:
        """``[v, v', u']``; ``command`` is ignored (the input is part of the state)."""
        x = np.asarray(state, dtype=float)
        out = np.zeros(x.shape)
        out[..., TRACK_POSITION] = x[..., TRACK_VELOCITY]
        out[..., TRACK_VELOCITY] = self.acceleration(x)
        if self.input_time_constant is not None:
            out[..., TRACK_INPUT] = -(x[..., TRACK_INPUT] - np.asarray(self.input_mean)) / self.input_time_constant
        return out

    def jacobian(self, state: np.ndarray, command: np.ndarray | None = None) -> np.ndarray:
        """``[[0, I, 0], [0, dv'/dv, dv'/du], [0, 0, -I / tau]]`` (analytic, checked against finite
        differences in tests/test_tracker.py)."""
        x = np.asarray(state, dtype=float)
        v, u = x[..., TRACK_VELOCITY], x[..., TRACK_INPUT]
        V, rho, t, n, e = flight_frame(v)
        eye = np.eye(3)
        dt_dv = (eye - t[..., :, None] * t[..., None, :]) / V[..., None, None]
        horizontal = np.stack((v[..., 0] / rho, v[..., 1] / rho, np.zeros_like(rho)), axis=-1)
        turn = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
        dn_dv = (turn - n[..., :, None] * horizontal[..., None, :]) / rho[..., None, None]
        de_dv = _skew(t) @ dn_dv - _skew(n) @ dt_dv
        jac = np.zeros(x.shape + (self.dim,))
        jac[..., TRACK_POSITION, TRACK_VELOCITY] = eye
        jac[..., TRACK_VELOCITY, TRACK_VELOCITY] = (self.c1 * (u[..., 0, None, None] * dt_dv - eye)
                                              + u[..., 1, None, None] * dn_dv + u[..., 2, None, None] * de_dv)
        jac[..., TRACK_VELOCITY, TRACK_INPUT] = np.stack((self.c1 * t, n, e), axis=-1)
        if self.input_time_constant is not None:
            jac[..., TRACK_INPUT, TRACK_INPUT] = -eye / self.input_time_constant
        return jac

    def noise(self, state: np.ndarray) -> np.ndarray:
        """``G Q G^T`` ``(..., 9, 9)`` at ``state`` (the velocity block turns with the flight frame)."""
        x = np.asarray(state, dtype=float)
        V, rho, t, n, e = flight_frame(x[..., TRACK_VELOCITY])
        q_v, q_gamma, q_chi = self.process_noise
        outer = lambda a, w: w[..., None, None] * a[..., :, None] * a[..., None, :]  # noqa: E731
        out = np.zeros(x.shape + (self.dim,))
        out[..., TRACK_VELOCITY, TRACK_VELOCITY] = (outer(t, np.full(V.shape, q_v)) + outer(e, V**2 * q_gamma)
                                              + outer(n, rho**2 * q_chi))
        out[..., TRACK_INPUT, TRACK_INPUT] = np.diag(self.input_noise)
        return out


@dataclass(frozen=True)
class ColoredNoiseAugmentedModel:
    """Section 3.3: ``base`` state augmented with first-order shaping-filter states ``Z``.

    ``dZ/dt = -b Z + sqrt(b) w_f`` (Eqs. 2.15, 3.21, 3.30) with ``E[w_f w_f^T] = A delta``; the
    stationary variance of ``Z`` is ``A / 2`` (Section 2.6: ``R_xx(tau) = A/2 e^{-b|tau|}``), so
    with ``stationary_variance = sigma^2`` the white intensity is ``A = 2 sigma^2`` (as the
    thesis's ``Q_rf = 2 diag(sigma^2)`` for the target; Table 3.5's chaser ``Q_f = diag(sigma^2)``
    drops the 2) and the ``G Q G^T`` block of ``Z`` is ``diag(b * 2 sigma^2)``.
    ``F_a = blockdiag(F_base, -diag(b))`` (Eqs. 3.29, 3.36). Target: ``base`` 6 (or 9) states,
    3 shaping states -> 9 (12); chaser: 6 + 6 = 12. ``Z`` is stored after the base state.
    """

    base: ProcessModel
    bandwidth: Sequence[float]
    stationary_variance: Sequence[float]
    _b: np.ndarray = field(init=False, repr=False, compare=False)
    _shaping_noise: np.ndarray = field(init=False, repr=False, compare=False)

    kernel_form = None

    def __post_init__(self) -> None:
        m = np.size(self.bandwidth)
        b = _positive_vector("bandwidth", self.bandwidth, m, allow_zero=False)
        s2 = _positive_vector("stationary_variance", self.stationary_variance, m, allow_zero=True)
        object.__setattr__(self, "_b", b)
        object.__setattr__(self, "_shaping_noise", np.diag(2.0 * b * s2))

    @property
    def dim(self) -> int:
        return self.base.dim + self._b.size

    @property
    def angle_states(self) -> tuple[int, ...]:
        return self.base.angle_states

    @property
    def alias_groups(self) -> tuple[tuple[int, int, tuple[int, ...]], ...]:
        return self.base.alias_groups

    def rhs(self, state: np.ndarray, command: np.ndarray | None) -> np.ndarray:
        nb = self.base.dim
        return np.concatenate((self.base.rhs(state[..., :nb], command), -self._b * state[..., nb:]), axis=-1)

    def jacobian(self, state: np.ndarray, command: np.ndarray | None) -> np.ndarray:
        nb = self.base.dim
        jac = np.zeros(np.shape(state) + (self.dim,))
        jac[..., :nb, :nb] = self.base.jacobian(state[..., :nb], command)
        jac[..., nb:, nb:] = np.diag(-self._b)
        return jac

    def noise(self, state: np.ndarray) -> np.ndarray:
        """``blockdiag(G Q G^T of base, diag(2 b sigma^2))``."""
        nb = self.base.dim
        base = np.asarray(self.base.noise(np.asarray(state)[..., :nb]), dtype=float)
        out = np.zeros(base.shape[:-2] + (self.dim, self.dim))
        out[..., :nb, :nb] = base
        out[..., nb:, nb:] = self._shaping_noise
        return out


def _block_diagonal(blocks: Sequence[np.ndarray]) -> np.ndarray:
    """Block-diagonal ``(..., sum n_i, sum n_i)`` of ``(..., n_i, n_i)`` blocks (leading axes broadcast)."""
    lead = np.broadcast_shapes(*(np.shape(b)[:-2] for b in blocks))
    n = sum(np.shape(b)[-1] for b in blocks)
    out = np.zeros(lead + (n, n))
    i = 0
    for b in blocks:
        k = np.shape(b)[-1]
        out[..., i : i + k, i : i + k] = b
        i += k
    return out


@dataclass(frozen=True)
class StackedProcessModel:
    """Independent process models side by side in one state (block-diagonal ``F`` and ``G Q G^T``).

    The use case is the onboard seeker done properly: ``StackedProcessModel((target, chaser))``
    estimates target and chaser jointly, with :class:`SeekerMeasurementModel`
    (``sensor_state_index=6``) and :class:`GpsImuMeasurementModel` (``state_offset=6``)
    stacked by :class:`StackedMeasurementModel`. The cross-covariance then carries the chaser's
    time-correlated navigation error, which adding it to ``R`` (the ``sensor_covariance``
    shortcut) treats as white. ``command`` is a sequence with one entry per part (``None`` for
    unknown-input parts) or ``None``.
    """

    parts: tuple[ProcessModel, ...]
    _offsets: tuple[int, ...] = field(init=False, repr=False, compare=False)

    kernel_form = None

    def __post_init__(self) -> None:
        if len(self.parts) < 1:
            raise ValueError("parts must hold at least one process model")
        offsets = np.cumsum([0] + [m.dim for m in self.parts])
        object.__setattr__(self, "parts", tuple(self.parts))
        object.__setattr__(self, "_offsets", tuple(int(o) for o in offsets))

    @property
    def dim(self) -> int:
        return self._offsets[-1]

    @property
    def angle_states(self) -> tuple[int, ...]:
        return tuple(o + i for o, m in zip(self._offsets, self.parts) for i in m.angle_states)

    @property
    def alias_groups(self) -> tuple[tuple[int, int, tuple[int, ...]], ...]:
        return tuple(
            (o + g, o + c, tuple(o + f for f in flip))
            for o, m in zip(self._offsets, self.parts)
            for g, c, flip in m.alias_groups
        )

    def _split(self, state: np.ndarray, command) -> list[tuple[ProcessModel, np.ndarray, object]]:
        commands = (None,) * len(self.parts) if command is None else tuple(command)
        if len(commands) != len(self.parts):
            raise ValueError(f"command must hold {len(self.parts)} entries (one per part), got {len(commands)}")
        o = self._offsets
        return [(m, state[..., o[k] : o[k + 1]], commands[k]) for k, m in enumerate(self.parts)]

    def rhs(self, state: np.ndarray, command: Sequence[np.ndarray | None] | None) -> np.ndarray:
        return np.concatenate([m.rhs(x, u) for m, x, u in self._split(state, command)], axis=-1)

    def jacobian(self, state: np.ndarray, command: Sequence[np.ndarray | None] | None) -> np.ndarray:
        return _block_diagonal([m.jacobian(x, u) for m, x, u in self._split(state, command)])

    def noise(self, state: np.ndarray) -> np.ndarray:
        return _block_diagonal([m.noise(x) for m, x, _ in self._split(state, None)])


# --------------------------------------------------------------------------------------------
# measurement models
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SeekerMeasurementModel:
    """Range, azimuth, elevation of the line of sight ``p_target - p_sensor`` (Eqs. 2.8-2.9).

    The target position is ``state[..., :3]``; ``H = [H_p, 0]`` with ``H_p`` from
    :func:`sensors.seeker_jacobian` (docs/dissertation.md#seeker-jacobian), zero-padded to the state size.

    ``site`` is the default sensor position: the origin reproduces the thesis's literal Eq. 2.9
    (a ground station measuring absolute position). An onboard seeker has two readings:

    * separate filters: pass ``sensor_position`` = the chaser's estimated position to
      :meth:`predict`, and ``sensor_covariance`` = its ``(..., 3, 3)`` covariance, which is added
      to ``R`` as ``H_s P_s H_s^T`` with ``H_s = d h / d p_sensor = -H_p``. That treats the
      chaser's navigation error as white and uncorrelated with the target's error; it is
      neither (it is another filter's slowly varying output), so the target filter ends up
      over-confident (NEES about 1.3-1.7 times its dimension in our tests, at any range);
    * joint filter: ``sensor_state_index = i`` takes the sensor position from
      ``state[..., i:i+3]`` and puts ``-H_p`` in those columns (with
      :class:`StackedProcessModel`); consistent while the range is not small. As the range goes to 0 the angle rows
    of ``H_p`` grow like ``1/r`` and the EKF's linearisation breaks down (docs/dissertation.md#measurement-geometry): keep a standoff.
    ``covariance`` overrides ``R`` per call (e.g. Section 3.4's range-dependent variance).
    """

    noise_covariance: Sequence[float] | np.ndarray = tuple(SEEKER_WHITE_VARIANCE)
    site: tuple[float, float, float] = (0.0, 0.0, 0.0)
    sensor_state_index: int | None = None
    _R: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_R", _covariance_matrix("noise_covariance", self.noise_covariance, 3))
        if np.shape(self.site) != (3,):
            raise ValueError(f"site must be a length-3 position, got {self.site!r}")
        i = self.sensor_state_index
        if i is not None and (not isinstance(i, (int, np.integer)) or i < 3):
            raise ValueError(
                f"sensor_state_index must be None or an integer >= 3 (after the target position), got {i!r}"
            )

    dim = 3
    angle_components = SEEKER_ANGLES

    @property
    def kernel_kind(self) -> str | None:
        """``"seeker"`` (the compiled update implements this model) unless the sensor is a state."""
        return "seeker" if self.sensor_state_index is None else None

    @property
    def noise_matrix(self) -> np.ndarray:
        """The measurement covariance ``R`` the model was built with."""
        return self._R

    def predict(
        self,
        state: np.ndarray,
        sensor_position: np.ndarray | None = None,
        sensor_covariance: np.ndarray | None = None,
        covariance: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        x = np.asarray(state, dtype=float)
        i = self.sensor_state_index
        if i is not None:
            if sensor_position is not None or sensor_covariance is not None:
                raise ValueError("sensor_position/sensor_covariance must be None: sensor_state_index is set")
            if x.shape[-1] < i + 3:
                raise ValueError(f"state must hold the sensor position at [..., {i}:{i + 3}], got shape {x.shape}")
            p_s = x[..., i : i + 3]
        else:
            p_s = np.asarray(self.site if sensor_position is None else sensor_position, dtype=float)
        if p_s.shape[-1:] != (3,):
            raise ValueError(f"sensor_position must have shape (..., 3), got {p_s.shape}")
        los = x[..., :3] - p_s
        Hp = seeker_jacobian(los)
        H = np.zeros(los.shape[:-1] + (3, x.shape[-1]))
        H[..., :, :3] = Hp
        if i is not None:
            H[..., :, i : i + 3] = -Hp
        R = self._R if covariance is None else np.asarray(covariance, dtype=float)
        if sensor_covariance is not None:
            Ps = np.asarray(sensor_covariance, dtype=float)
            if Ps.shape[-2:] != (3, 3):
                raise ValueError(f"sensor_covariance must have shape (..., 3, 3), got {Ps.shape}")
            R = R + Hp @ Ps @ np.swapaxes(Hp, -1, -2)
        return seeker_h(los), H, np.broadcast_to(R, los.shape[:-1] + (3, 3))


@dataclass(frozen=True)
class GpsImuMeasurementModel:
    """GPS + IMU + air-speed unit: ``h(X) = X`` for the 6 vehicle states (Eq. 2.10, ``H = I6``).

    The vehicle state sits at ``state[..., state_offset:state_offset+6]`` (0 for a chaser's own
    filter, 6 for the chaser part of a joint target+chaser state); ``gamma`` and ``chi``
    innovations are wrapped. Other states (e.g. shaping-filter states) get zero columns in ``H``.
    """

    noise_covariance: Sequence[float] | np.ndarray = tuple(GPS_IMU_WHITE_VARIANCE)
    state_offset: int = 0
    _R: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_R", _covariance_matrix("noise_covariance", self.noise_covariance, STATE_DIM))
        if not isinstance(self.state_offset, (int, np.integer)) or self.state_offset < 0:
            raise ValueError(f"state_offset must be a non-negative integer, got {self.state_offset!r}")

    dim = STATE_DIM
    angle_components = (GAMMA, CHI)

    @property
    def kernel_kind(self) -> str | None:
        """``"gps"`` (the compiled update implements this model) for a chaser's own filter."""
        return "gps" if self.state_offset == 0 else None

    @property
    def noise_matrix(self) -> np.ndarray:
        """The measurement covariance ``R`` the model was built with."""
        return self._R

    def predict(
        self, state: np.ndarray, covariance: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        x = np.asarray(state, dtype=float)
        o = self.state_offset
        if x.shape[-1] < o + STATE_DIM:
            raise ValueError(f"state must hold the vehicle state at [..., {o}:{o + STATE_DIM}], got shape {x.shape}")
        H = np.zeros(x.shape[:-1] + (STATE_DIM, x.shape[-1]))
        H[..., :, o : o + STATE_DIM] = np.eye(STATE_DIM)
        R = self._R if covariance is None else np.asarray(covariance, dtype=float)
        return x[..., o : o + STATE_DIM].copy(), H, np.broadcast_to(R, x.shape[:-1] + (STATE_DIM, STATE_DIM))


@dataclass(frozen=True)
class ColoredMeasurementModel:
    """Colored measurement noise (Eqs. 3.22 / 3.31): ``h_a(X_a) = h(X) + Z``, ``H_a = [H, I]``.

    ``Z`` are the last ``base.dim`` components of the state (the shaping-filter states of
    :class:`ColoredNoiseAugmentedModel`). ``base``'s ``R`` plays the thesis's white
    ``nu_rfk ~ N(0, R_rfk)`` on top of the colored part (Eqs. 3.21, 3.24); it must be positive
    definite (with ``R = 0`` and ``H_a = [H, I]`` the update is singular whenever ``P`` is).
    """

    kernel_kind = None

    base: MeasurementModel

    @property
    def dim(self) -> int:
        return self.base.dim

    @property
    def angle_components(self) -> tuple[int, ...]:
        return self.base.angle_components

    def predict(self, state: np.ndarray, **context) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        x = np.asarray(state, dtype=float)
        m = self.base.dim
        if x.shape[-1] <= m:
            raise ValueError(f"state must carry {m} shaping-filter states after the vehicle state, got {x.shape}")
        z, H, R = self.base.predict(x, **context)
        H = H.copy()
        H[..., :, -m:] += np.eye(m)
        return z + x[..., -m:], H, R


@dataclass(frozen=True)
class StackedMeasurementModel:
    """Measurements taken at the same time stacked into one: ``z = [z_1, z_2, ...]``.

    ``H`` rows are stacked and ``R`` is block diagonal (independent sensors); angle components
    keep their wrapping. Each part is evaluated with its defaults (no per-call context).
    """

    kernel_kind = None

    parts: tuple[MeasurementModel, ...]

    def __post_init__(self) -> None:
        if len(self.parts) < 1:
            raise ValueError("parts must hold at least one measurement model")
        object.__setattr__(self, "parts", tuple(self.parts))

    @property
    def dim(self) -> int:
        return sum(m.dim for m in self.parts)

    @property
    def angle_components(self) -> tuple[int, ...]:
        offsets = np.cumsum([0] + [m.dim for m in self.parts])
        return tuple(int(o) + i for o, m in zip(offsets, self.parts) for i in m.angle_components)

    def predict(self, state: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        zs, Hs, Rs = zip(*(m.predict(state) for m in self.parts))
        return np.concatenate(zs, axis=-1), np.concatenate(Hs, axis=-2), _block_diagonal(Rs)


@dataclass(frozen=True)
class ComponentSubset:
    """The measurement model of some components of ``base``'s measurement (rows of ``z, H`` and
    the block of ``R``), e.g. GPS+IMU without the position fix."""

    base: MeasurementModel
    components: tuple[int, ...]

    kernel_kind = None

    @property
    def dim(self) -> int:
        return len(self.components)

    @property
    def angle_components(self) -> tuple[int, ...]:
        return tuple(k for k, c in enumerate(self.components) if c in self.base.angle_components)

    def predict(self, state: np.ndarray, **context) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        z, H, R = self.base.predict(state, **context)
        rows = list(self.components)
        return z[..., rows], H[..., rows, :], R[..., rows, :][..., :, rows]
