"""The continuous-discrete extended Kalman filter of the dissertation (Sections 3.2, 3.3, 4.3).

* Generic filter -- :func:`cd_ekf_predict` integrates the state and the Riccati equation
  ``dP/dt = F P + P F^T + G Q G^T`` (Eq. 3.19; ``Q`` is a continuous-time *density*,
  docs/dissertation.md#process-noise) together by RK4 between measurements; :func:`cd_ekf_update`
  applies the Joseph-form update of :mod:`.kalman` with ``K = P H^T (H P H^T + R)^-1``
  (docs/dissertation.md#kalman-gain), wraps angle innovations and angle states, and returns the
  innovation and its covariance for NIS checks and gating. :func:`alias_guard` keeps the flight-path angle on its principal branch
  (docs/dissertation.md#angle-aliasing).
* :class:`ContinuousDiscreteEKF` holds a batch of estimates and ties a process model to a
  measurement model (:mod:`.models`). For the models the compiled kernels implement (the vehicle
  models and the seeker / GPS+IMU measurements), predict and update run :data:`ekf_predict` and
  :data:`ekf_update` -- one pass per filter -- whose NumPy references are these generic functions.
* :func:`unhealthy` -- which filters lost a finite, positive-definite covariance.

Every array may carry leading batch axes: states ``(..., n)``, covariances ``(..., n, n)``,
commands ``(..., 3)``, so B environments of N chasers run as one array operation
(``(B*N, n)`` or ``(B, N, n)``). Linear systems are solved, never inverted explicitly.
"""

from __future__ import annotations

import math
from typing import Callable, NamedTuple, Sequence

import numpy as np
from numba import prange

from ..compiled import block, helper, kernel
from ..sim.dynamics import P_ACCELERATION, P_C1, P_C2, P_C3, VehicleModel, rk4_step
from ..sim.sensors import SEEKER_ANGLES, seeker_h, seeker_jacobian
from ..sim.state import CHI, CONTROL_PERIOD, GAMMA, STATE_DIM, wrap, wrap_angle
from .kalman import joseph_update, kalman_update
from .linalg import cholesky, copy, fill, lu_solve, matmul, symmetrize
from .models import MeasurementModel, ProcessModel, UnknownInputTargetModel, VehicleProcessModel


def _check_state_covariance(state: np.ndarray, covariance: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    x = np.asarray(state, dtype=float)
    P = np.asarray(covariance, dtype=float)
    if x.ndim < 1:
        raise ValueError("state must have shape (..., n), got a scalar")
    n = x.shape[-1]
    if P.shape[-2:] != (n, n):
        raise ValueError(f"covariance must have shape (..., {n}, {n}) to match state, got {P.shape}")
    return x, P


class UpdateResult(NamedTuple):
    """What :func:`cd_ekf_update` returns; ``innovation`` angles are wrapped to (-pi, pi]."""

    state: np.ndarray  # (..., n) posterior
    covariance: np.ndarray  # (..., n, n) posterior
    innovation: np.ndarray  # (..., m)  y = z - h(x^-)
    innovation_covariance: np.ndarray  # (..., m, m)  S = H P^- H^T + R
    gain: np.ndarray  # (..., n, m)  K = P^- H^T S^-1


def cd_ekf_predict(
    state: np.ndarray,
    covariance: np.ndarray,
    rhs: Callable[[np.ndarray], np.ndarray],
    jacobian: Callable[[np.ndarray], np.ndarray],
    process_noise: np.ndarray | Callable[[np.ndarray], np.ndarray],
    dt: float,
    substeps: int = 1,
    angle_states: Sequence[int] = (),
    transition: bool = False,
) -> tuple[np.ndarray, ...]:
    """Propagate estimate and covariance over ``dt`` with no measurement (Eq. 3.19 / 3.29 / 4.24).

    The pair ``xdot = f(x)``, ``Pdot = F(x) P + P F(x)^T + G Q G^T`` is integrated as *one*
    coupled ODE (packed vector, :func:`dynamics.rk4_step`) with ``substeps`` RK4 steps, so the
    Jacobian is always evaluated at the current estimate inside each RK4 stage. ``Q`` is the
    continuous-time density (docs/dissertation.md#process-noise); ``process_noise`` is the ``G Q G^T`` matrix ``(..., n, n)``
    or a function of the state returning it. Inputs (commands) are held constant over ``dt``:
    close over them in ``rhs`` / ``jacobian``. ``angle_states`` are wrapped at the end.
    Calling this several times without an update is how a missing measurement is handled.
    ``transition=True`` also integrates the variational equation ``dPhi/dt = F Phi``, ``Phi(0) = I``,
    in the same RK4 stages and returns ``(x, P, Phi)``: the error transition over the period (what a
    filter that keeps a cross-covariance with this one needs, :mod:`.tracker`).
    """
    x, P = _check_state_covariance(state, covariance)
    if not np.isfinite(dt) or dt < 0:
        raise ValueError(f"dt must be a finite non-negative number, got {dt!r}")
    if not isinstance(substeps, (int, np.integer)) or substeps < 1:
        raise ValueError(f"substeps must be a positive integer, got {substeps!r}")
    n = x.shape[-1]
    shape = np.broadcast_shapes(x.shape[:-1], P.shape[:-2])
    x = np.broadcast_to(x, shape + (n,))
    P = np.broadcast_to(P, shape + (n, n))
    if callable(process_noise):
        noise = process_noise
    else:
        gqg = np.asarray(process_noise, dtype=float)
        noise = lambda _x: gqg  # noqa: E731 -- constant G Q G^T

    nn = n * n

    def packed_rhs(s: np.ndarray) -> np.ndarray:
        xs = s[..., :n]
        Ps = s[..., n : n + nn].reshape(shape + (n, n))
        F = jacobian(xs)
        FP = F @ Ps
        Pdot = FP + np.swapaxes(FP, -1, -2) + noise(xs)
        parts = [rhs(xs), Pdot.reshape(shape + (nn,))]
        if transition:
            parts.append((F @ s[..., n + nn :].reshape(shape + (n, n))).reshape(shape + (nn,)))
        return np.concatenate(parts, axis=-1)

    parts = [x, P.reshape(shape + (nn,))]
    if transition:
        parts.append(np.broadcast_to(np.eye(n).reshape(nn), shape + (nn,)))
    s = np.concatenate(parts, axis=-1)
    h = float(dt) / substeps
    if h > 0:
        for _ in range(substeps):
            s = rk4_step(packed_rhs, s, h)
    x_new = s[..., :n].copy()
    P_new = symmetrize(s[..., n : n + nn].reshape(shape + (n, n)))
    angles = list(angle_states)
    if angles:
        x_new[..., angles] = wrap_angle(x_new[..., angles])
    if transition:
        return x_new, P_new, s[..., n + nn :].reshape(shape + (n, n)).copy()
    return x_new, P_new


def cd_ekf_update(
    state: np.ndarray,
    covariance: np.ndarray,
    measurement: np.ndarray,
    predicted_measurement: np.ndarray,
    measurement_jacobian: np.ndarray,
    measurement_covariance: np.ndarray,
    angle_measurements: Sequence[int] = (),
    angle_states: Sequence[int] = (),
    valid: np.ndarray | None = None,
) -> UpdateResult:
    """Joseph-form EKF measurement update (Eqs. 3.17-3.18 with docs/dissertation.md#kalman-gain).

    ``K = P H^T S^-1`` with ``S = H P H^T + R`` (obtained by ``solve(S, H P)``, no inverse);
    ``x+ = x + K y`` with ``y = z - h(x^-)`` whose ``angle_measurements`` components are wrapped
    to (-pi, pi]; ``P+ = (I - K H) P (I - K H)^T + K R K^T`` (Joseph form: symmetric positive
    definite for any gain, equal to ``(I - K H) P`` for the optimal one), then symmetrised;
    ``angle_states`` of ``x+`` are wrapped. ``valid`` (boolean, batch shape) marks which
    filters actually received a measurement; the others keep their prior (their ``z`` may be
    NaN). Shapes: ``z, h(x^-)`` ``(..., m)``, ``H`` ``(..., m, n)``, ``R`` ``(..., m, m)``.
    """
    x, P = _check_state_covariance(state, covariance)
    z = np.asarray(measurement, dtype=float)
    z_pred = np.asarray(predicted_measurement, dtype=float)
    H = np.asarray(measurement_jacobian, dtype=float)
    R = np.asarray(measurement_covariance, dtype=float)
    n = x.shape[-1]
    m = z_pred.shape[-1]
    if z.shape[-1:] != (m,):
        raise ValueError(f"measurement must have shape (..., {m}) like predicted_measurement, got {z.shape}")
    if H.shape[-2:] != (m, n):
        raise ValueError(f"measurement_jacobian must have shape (..., {m}, {n}), got {H.shape}")
    if R.shape[-2:] != (m, m):
        raise ValueError(f"measurement_covariance must have shape (..., {m}, {m}), got {R.shape}")

    y = z - z_pred
    angles = list(angle_measurements)
    if angles:
        y[..., angles] = wrap_angle(y[..., angles])
    HP = H @ P  # (..., m, n)
    S = symmetrize(HP @ np.swapaxes(H, -1, -2) + R)
    step = kalman_update(x, P, y, H, R, S, HP)
    x_new, P_new, K = step.state, symmetrize(step.joseph), step.gain
    state_angles = list(angle_states)
    if state_angles:
        x_new[..., state_angles] = wrap_angle(x_new[..., state_angles])
    if valid is not None:
        ok = np.asarray(valid, dtype=bool)
        x_new = np.where(ok[..., None], x_new, x)
        P_new = np.where(ok[..., None, None], P_new, P)
    return UpdateResult(x_new, P_new, y, S, K)


def alias_guard(
    state: np.ndarray,
    covariance: np.ndarray,
    gamma_index: int = GAMMA,
    chi_index: int = CHI,
    flip: Sequence[int] = (),
) -> tuple[np.ndarray, np.ndarray]:
    """Map estimates with ``|gamma| > pi/2`` to the principal branch (docs/dissertation.md#angle-aliasing).

    ``(gamma, chi)`` and ``(+-pi - gamma, chi + pi)`` give the same velocity vector
    (``cos`` of both angles changes sign, ``sin(gamma)`` does not), so an EKF started with large
    angle uncertainty can settle on the mirror solution, on which Eq. 2.6 / 2.1 then predict the
    wrong motion. The map is applied where ``|gamma| > pi/2`` (``gamma`` wrapped first):
    ``gamma' = sign(gamma) pi - gamma``, ``chi' = wrap(chi + pi)``, and the components listed
    in ``flip`` change sign -- for the unknown-input target the body-frame accelerations
    ``a_h, a_v`` do, because the mirror state with ``(-a_h, -a_v)`` has the same inertial
    acceleration. The map is affine with Jacobian ``J = diag(s)``, ``s = -1`` on ``gamma`` and
    ``flip``, ``+1`` elsewhere, so the covariance becomes ``J P J^T`` exactly (no linearisation).
    """
    x, P = _check_state_covariance(state, covariance)
    n = x.shape[-1]
    x = x.copy()
    gamma = wrap_angle(x[..., gamma_index])
    out = np.abs(gamma) > np.pi / 2
    if not out.any() and x.shape[:-1] == P.shape[:-2]:
        return x, P.copy()  # nothing on the mirror branch: J = I
    x[..., gamma_index] = np.where(out, np.sign(gamma) * np.pi - gamma, x[..., gamma_index])
    x[..., chi_index] = np.where(out, wrap_angle(x[..., chi_index] + np.pi), x[..., chi_index])
    signs = np.ones(n)
    signs[[gamma_index, *flip]] = -1.0
    s = np.where(out[..., None], signs, 1.0)
    flip_idx = list(flip)
    if flip_idx:
        x[..., flip_idx] = s[..., flip_idx] * x[..., flip_idx]
    return x, P * s[..., :, None] * s[..., None, :]


class ContinuousDiscreteEKF:
    """A batch of continuous-discrete EKFs sharing one process and one measurement model.

    ``state`` ``(..., n)`` and ``covariance`` ``(..., n, n)``: any leading batch shape, e.g.
    ``(B*N, n)`` for B environments of N chasers, all filtered in one array operation.
    :meth:`predict` propagates over a period (repeat it while measurements are missing);
    :meth:`update` fuses a measurement, wraps angles, applies :func:`alias_guard` to every
    vehicle of the process model (``guard_alias``), and returns the :class:`UpdateResult` (for
    NIS / gating; the filter's own ``state``/``covariance`` are already updated).
    """

    def __init__(
        self,
        process: ProcessModel,
        measurement: MeasurementModel,
        state: np.ndarray,
        covariance: np.ndarray,
        substeps: int = 1,
        guard_alias: bool = True,
    ) -> None:
        x, P = _check_state_covariance(state, covariance)
        if x.shape[-1] != process.dim:
            raise ValueError(f"state must have {process.dim} components for this process model, got {x.shape}")
        if isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer)) or substeps < 1:
            raise ValueError(f"substeps must be a positive integer, got {substeps!r}")
        shape = np.broadcast_shapes(x.shape[:-1], P.shape[:-2])
        self.process = process
        self.measurement = measurement
        self.substeps = int(substeps)
        self.guard_alias = bool(guard_alias)
        self.state = np.array(np.broadcast_to(x, shape + x.shape[-1:]), dtype=float)
        self.covariance = np.array(np.broadcast_to(P, shape + P.shape[-2:]), dtype=float)

    def predict(self, command: np.ndarray | Sequence[np.ndarray | None] | None, dt: float = CONTROL_PERIOD,
                active: np.ndarray | None = None, transition: bool = False) -> np.ndarray | None:
        """Propagate over ``dt`` with ``command`` held constant (zero-order hold); only the filters
        where ``active`` (batch shape; default all) move.

        ``command`` is what the process model's ``rhs`` takes: ``(..., 3)`` for a vehicle,
        ``None`` for an unknown-input target, one entry per part for a stacked model.
        ``transition=True`` returns the error transitions ``Phi`` ``(..., n, n)`` over the period
        (:func:`cd_ekf_predict`; the identity where not ``active``), else ``None``.
        """
        form = self.process.kernel_form
        if form is not None:
            return self._predict_kernel(form, command, dt, active, transition)
        process, substeps = self.process, self.substeps
        if active is None:
            x, P, cmd = self.state, self.covariance, command
        else:
            x, P = self.state[active], self.covariance[active]
            cmd = None if command is None else np.asarray(command)[active]
        out = cd_ekf_predict(x, P, lambda s: process.rhs(s, cmd), lambda s: process.jacobian(s, cmd),
                             process.noise, dt, substeps, process.angle_states, transition)
        phi = None
        if transition:
            phi = np.broadcast_to(np.eye(self.process.dim), self.covariance.shape).copy()
            if active is None:
                phi = out[2]
            else:
                phi[active] = out[2]
        if active is None:
            self.state, self.covariance = out[0], out[1]
        else:
            self.state[active], self.covariance[active] = out[0], out[1]
        return phi

    def _predict_kernel(self, form, command, dt: float, active: np.ndarray | None,
                        transition: bool) -> np.ndarray | None:
        n = self.process.dim
        state = np.array(self.state, dtype=float, order="C")
        covariance = np.array(self.covariance, dtype=float, order="C")
        batch = state.shape[:-1]
        # writable C-contiguous float64 / bool arrays throughout: one compiled signature
        cmd = np.zeros(batch + (3,)) if form.unknown_input or command is None else c_array(command, batch + (3,))
        mask = np.ones(batch, dtype=bool) if active is None else np.array(active, dtype=bool, order="C")
        phi = (np.broadcast_to(np.eye(n), batch + (n, n)).copy() if transition else np.zeros((0, n, n)))
        ekf_predict(state.reshape(-1, n), covariance.reshape(-1, n, n), cmd.reshape(-1, 3), form.params,
                    form.relative_course, form.unknown_input, np.ascontiguousarray(self.process.noise(state)),
                    float(dt), self.substeps, mask.reshape(-1), phi.reshape(-1, n, n))
        self.state, self.covariance = state, covariance
        return phi if transition else None

    def update(self, measurement: np.ndarray, valid: np.ndarray | None = None, **context) -> UpdateResult:
        """Fuse ``measurement`` ``(..., m)``; ``context`` goes to the measurement model's ``predict``
        (``sensor_position``, ``sensor_covariance``, ``covariance`` for the seeker)."""
        kind = self.measurement.kernel_kind
        if self.process.kernel_form is not None and kind is not None and self.guard_alias:
            return self._update_kernel(kind, measurement, valid, **context)
        z_pred, H, R = self.measurement.predict(self.state, **context)
        result = cd_ekf_update(self.state, self.covariance, measurement, z_pred, H, R,
                               self.measurement.angle_components, self.process.angle_states, valid)
        x, P = result.state, result.covariance
        if self.guard_alias:
            for gamma_index, chi_index, flip in self.process.alias_groups:
                x, P = alias_guard(x, P, gamma_index, chi_index, flip)
        self.state, self.covariance = x, P
        return result._replace(state=x, covariance=P)

    def _update_kernel(self, kind: str, measurement: np.ndarray, valid: np.ndarray | None,
                       sensor_position: np.ndarray | None = None, sensor_covariance: np.ndarray | None = None,
                       covariance: np.ndarray | None = None) -> UpdateResult:
        model = self.measurement
        x, P = self.state, self.covariance
        batch, n, m = x.shape[:-1], self.process.dim, model.dim
        M = x.size // n
        seeker = kind == "seeker"
        if seeker:
            p_s = np.asarray(model.site if sensor_position is None else sensor_position, dtype=float)
            z_pred = seeker_h(x[..., :3] - p_s)
            sensor = c_array(p_s, batch + (3,)).reshape(M, 3)
        else:
            z_pred = x[..., :STATE_DIM]
            sensor = _NO_SENSOR
        # the model's constant R is passed once, (1, m, m): the kernel reads R[0] for every filter
        R = (np.ascontiguousarray(model.noise_matrix, dtype=float)[None] if covariance is None
             else c_array(covariance, batch + (m, m)).reshape(M, m, m))
        Ps = (_NO_SENSOR_COVARIANCE if sensor_covariance is None
              else c_array(sensor_covariance, batch + (3, 3)).reshape(M, 3, 3))
        ok = np.ones(batch, dtype=bool) if valid is None else c_mask(valid, batch)
        x_new, P_new = np.empty((M, n)), np.empty((M, n, n))
        y, S, K = np.empty((M, m)), np.empty((M, m, m)), np.empty((M, n, m))
        singular = ekf_update(
            np.ascontiguousarray(x, dtype=float).reshape(M, n), np.ascontiguousarray(P, dtype=float).reshape(M, n, n),
            np.ascontiguousarray(measurement, dtype=float).reshape(M, m), np.ascontiguousarray(z_pred).reshape(M, m),
            seeker, sensor, Ps, R, ok.reshape(M), self.process.kernel_form.flip, x_new, P_new, y, S, K)
        if singular >= 0:
            raise np.linalg.LinAlgError(f"Singular matrix: innovation covariance of filter {singular} (flattened batch)")
        self.state, self.covariance = x_new.reshape(batch + (n,)), P_new.reshape(batch + (n, n))
        return UpdateResult(self.state, self.covariance, y.reshape(batch + (m,)), S.reshape(batch + (m, m)),
                            K.reshape(batch + (n, m)))


def c_mask(mask: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """``mask`` as a C-contiguous bool array of ``shape`` (no copy if it already is one)."""
    if isinstance(mask, np.ndarray) and mask.dtype == bool and mask.shape == shape and mask.flags.c_contiguous:
        return mask
    return np.array(np.broadcast_to(mask, shape), dtype=bool, order="C")


def c_array(value: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """``value`` broadcast to ``shape`` as a new writable C-contiguous float64 array (the one type
    the kernels are compiled for)."""
    return np.array(np.broadcast_to(value, shape), dtype=float, order="C")


_NO_SENSOR = np.zeros((1, 3))
_NO_SENSOR_COVARIANCE = np.zeros((0, 3, 3))


def unhealthy(state: np.ndarray, covariance: np.ndarray) -> np.ndarray:
    """Batch mask of filters whose state or covariance is not finite or not positive definite."""
    n = state.shape[-1]
    finite = np.empty(state.shape[:-1], dtype=bool)
    # the cheap test (compiled: finiteness and Cholesky); only a failure needs the eigenvalues
    if cholesky_ok(np.ascontiguousarray(state).reshape(-1, n), np.ascontiguousarray(covariance).reshape(-1, n, n),
                   finite.reshape(-1)):
        return ~finite
    safe = np.where(finite[..., None, None], covariance, np.eye(n))
    return ~finite | (np.linalg.eigvalsh(safe)[..., 0] <= 0)


# ---------------------------------------------------------------------------------------------
# kernels: prediction, update and health of the vehicle-model filters
# ---------------------------------------------------------------------------------------------
def _process_model(params: np.ndarray, relative_course: bool, unknown_input: bool, gqg: np.ndarray) -> ProcessModel:
    """The process model that the kernels' packed arguments describe (for the references)."""
    vehicle = VehicleModel.from_kernel_params(params)
    q = np.diagonal(gqg)
    if unknown_input:
        return UnknownInputTargetModel(vehicle, process_noise=q[3:6], input_noise=q[6:9])
    return VehicleProcessModel(vehicle, process_noise=q[3:6], relative_course=relative_course)


def _ekf_predict_reference(state: np.ndarray, covariance: np.ndarray, command: np.ndarray, params: np.ndarray,
                           relative_course: bool, unknown_input: bool, gqg: np.ndarray, dt: float, substeps: int,
                           active: np.ndarray, transition: np.ndarray) -> None:
    process = _process_model(params, relative_course, unknown_input, gqg)
    cmd = command[active]
    out = cd_ekf_predict(state[active], covariance[active], lambda s: process.rhs(s, cmd),
                         lambda s: process.jacobian(s, cmd), process.noise, dt, substeps, process.angle_states,
                         transition.shape[0] > 0)
    state[active], covariance[active] = out[0], out[1]
    if transition.shape[0] > 0:
        transition[active] = out[2]


@helper
def _vehicle_model(x: np.ndarray, u0: float, u1: float, u2: float, p: np.ndarray, relative_course: bool,
                   unknown_input: bool, f: np.ndarray, F: np.ndarray) -> None:
    """State derivative ``f`` and its Jacobian ``F`` (zeroed by the caller) of the compiled filter
    process models at ``x``: :class:`~.models.VehicleProcessModel` -- Eq. 2.1 or 2.6 of the vehicle
    ``p`` with the known command ``u`` (``dynamics.autopilot_rhs`` / ``autopilot_jacobian``, the
    course rate's own derivative 0 for a ``relative_course``), or, if ``unknown_input``,
    :class:`~.models.UnknownInputTargetModel` -- Eq. 2.6 driven by the states ``x[6:9] = [v_c, a_h,
    a_v]`` (random walks: zero rates), with the full Jacobian (docs/dissertation.md#eq-3-16)."""
    if unknown_input:
        u0, u1, u2 = x[6], x[7], x[8]
    v, g, c = x[3], x[4], x[5]
    cg, sg, cc, sc = math.cos(g), math.sin(g), math.cos(c), math.sin(c)
    f[0] = v * cg * cc
    f[1] = v * cg * sc
    f[2] = v * sg
    f[3] = p[P_C1] * (u0 - v)
    # kinematics rows (F_rd1 of Eq. 3.16): dynamics._kinematics_jacobian
    F[0, 3], F[0, 4], F[0, 5] = cg * cc, -v * sg * cc, -v * cg * sc
    F[1, 3], F[1, 4], F[1, 5] = cg * sc, -v * sg * sc, v * cg * cc
    F[2, 3], F[2, 4] = sg, v * cg
    F[3, 3] = -p[P_C1]
    if p[P_ACCELERATION] != 0.0:
        f[4] = u2 / v
        f[5] = u1 / (v * math.cos(g))
        F[4, 3] = -u2 / (v * v)
        F[5, 3] = -u1 / (v * v * cg)
        F[5, 4] = u1 * sg / (v * (cg * cg))
        if unknown_input:
            f[6] = f[7] = f[8] = 0.0
            F[3, 6] = p[P_C1]
            F[5, 7] = 1.0 / (v * math.cos(g))
            F[4, 8] = 1.0 / v
    else:
        f[4] = p[P_C2] * (u1 - g)
        f[5] = p[P_C3] * wrap(u2 - c)
        F[4, 4] = -p[P_C2]
        F[5, 5] = 0.0 if relative_course else -p[P_C3]


@helper
def _riccati_rhs(s: np.ndarray, n: int, u0: float, u1: float, u2: float, p: np.ndarray, relative_course: bool,
                 unknown_input: bool, gqg: np.ndarray, F: np.ndarray, FP: np.ndarray, out: np.ndarray) -> None:
    """The packed ODE of :func:`cd_ekf_predict`: ``[f(x), F P + (F P)^T + G Q G^T]`` and, if ``s``
    carries it, the variational equation ``F Phi`` of the transition."""
    fill(F, 0.0)
    _vehicle_model(s[:n], u0, u1, u2, p, relative_course, unknown_input, out[:n], F)
    nn = n * n
    matmul(F, s[n : n + nn].reshape((n, n)), FP)
    for i in range(n):
        for j in range(n):
            out[n + i * n + j] = FP[i, j] + FP[j, i] + gqg[i, j]
    if s.shape[0] > n + nn:
        matmul(F, s[n + nn :].reshape((n, n)), FP)
        for i in range(n):
            for j in range(n):
                out[n + nn + i * n + j] = FP[i, j]


@kernel(_ekf_predict_reference, min_rows=64)
def ekf_predict(state: np.ndarray, covariance: np.ndarray, command: np.ndarray, params: np.ndarray,
                relative_course: bool, unknown_input: bool, gqg: np.ndarray, dt: float, substeps: int,
                active: np.ndarray, transition: np.ndarray, chunks: int) -> None:
    """:func:`cd_ekf_predict` (Eqs. 3.19 / 3.29 / 4.24) of the vehicle-model filters, in place:
    states ``(M, n)`` and covariances ``(M, n, n)`` of the filters with ``active[k]`` propagated over
    ``dt`` by ``substeps`` RK4 steps of the packed state-and-Riccati ODE (:func:`_riccati_rhs`, the
    Jacobian re-evaluated in every stage) under the held ``command`` ``(M, 3)`` (ignored for the
    unknown-input target, ``n = 9``; ``n = 6`` otherwise), then ``P`` symmetrised and gamma, chi
    wrapped. ``gqg`` ``(n, n)`` is the constant ``G Q G^T``. A non-empty ``transition`` ``(M, n, n)``
    receives the transition ``Phi`` of each active filter (the variational equation in the same
    stages).
    """
    M, n = state.shape
    with_phi = transition.shape[0] > 0
    size = n + 2 * n * n if with_phi else n + n * n
    h = dt / substeps
    hh = 0.5 * h
    h6 = h / 6.0
    for chunk in prange(chunks):
        lo, hi = block(chunk, chunks, M)
        s, tmp = np.empty(size), np.empty(size)
        k1, k2, k3, k4 = np.empty(size), np.empty(size), np.empty(size), np.empty(size)
        F, FP = np.empty((n, n)), np.empty((n, n))
        for m in range(lo, hi):
            if not active[m]:
                continue
            u0, u1, u2 = command[m, 0], command[m, 1], command[m, 2]
            for i in range(n):
                s[i] = state[m, i]
                for j in range(n):
                    s[n + i * n + j] = covariance[m, i, j]
                    if with_phi:
                        s[n + n * n + i * n + j] = 1.0 if i == j else 0.0
            if h > 0:
                for _ in range(substeps):
                    _riccati_rhs(s, n, u0, u1, u2, params, relative_course, unknown_input, gqg, F, FP, k1)
                    for i in range(size):
                        tmp[i] = s[i] + hh * k1[i]
                    _riccati_rhs(tmp, n, u0, u1, u2, params, relative_course, unknown_input, gqg, F, FP, k2)
                    for i in range(size):
                        tmp[i] = s[i] + hh * k2[i]
                    _riccati_rhs(tmp, n, u0, u1, u2, params, relative_course, unknown_input, gqg, F, FP, k3)
                    for i in range(size):
                        tmp[i] = s[i] + h * k3[i]
                    _riccati_rhs(tmp, n, u0, u1, u2, params, relative_course, unknown_input, gqg, F, FP, k4)
                    for i in range(size):
                        s[i] = s[i] + h6 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
            for i in range(n):
                state[m, i] = s[i]
            state[m, 4], state[m, 5] = wrap(state[m, 4]), wrap(state[m, 5])
            for i in range(n):
                for j in range(n):
                    covariance[m, i, j] = 0.5 * (s[n + i * n + j] + s[n + j * n + i])
                    if with_phi:
                        transition[m, i, j] = s[n + n * n + i * n + j]


def _cholesky_ok_reference(state: np.ndarray, covariance: np.ndarray, finite: np.ndarray) -> bool:
    finite[...] = np.isfinite(state).all(axis=-1) & np.isfinite(covariance).all(axis=(-2, -1))
    try:
        np.linalg.cholesky(covariance[finite])
    except np.linalg.LinAlgError:
        return False
    return True


@kernel(_cholesky_ok_reference, min_rows=256)
def cholesky_ok(state: np.ndarray, covariance: np.ndarray, finite: np.ndarray, chunks: int) -> bool:
    """The cheap test of :func:`unhealthy` for filters ``(M, n)``, ``(M, n, n)``: ``finite[m]``
    -- every entry finite; returns whether every finite covariance passed a Cholesky factorisation
    (all pivots positive, as LAPACK's ``potrf``). Only if not does the caller need eigenvalues."""
    M, n = state.shape
    factorised = np.ones(chunks, dtype=np.bool_)
    for chunk in prange(chunks):
        lo, hi = block(chunk, chunks, M)
        L = np.empty((n, n))
        for m in range(lo, hi):
            ok = True
            for i in range(n):
                ok = ok and math.isfinite(state[m, i])
                for j in range(n):
                    ok = ok and math.isfinite(covariance[m, i, j])
            finite[m] = ok
            if not ok or not factorised[chunk]:
                continue
            if not cholesky(covariance[m], L):
                factorised[chunk] = False
    return factorised.all()


def _ekf_update_reference(state: np.ndarray, covariance: np.ndarray, z: np.ndarray, z_pred: np.ndarray, seeker: bool,
                          sensor: np.ndarray, sensor_covariance: np.ndarray, R: np.ndarray, valid: np.ndarray,
                          flip: np.ndarray, state_out: np.ndarray, covariance_out: np.ndarray, y: np.ndarray,
                          S: np.ndarray, gain: np.ndarray) -> int:
    M, n = state.shape
    m = z.shape[1]
    H = np.zeros((M, m, n))
    R_eff = np.broadcast_to(R, (M, m, m))
    if seeker:
        Hp = seeker_jacobian(state[:, :3] - sensor)
        H[..., :3] = Hp
        if sensor_covariance.shape[0] > 0:
            R_eff = R_eff + Hp @ sensor_covariance @ np.swapaxes(Hp, -1, -2)
        angles = SEEKER_ANGLES
    else:
        H[:, :, :STATE_DIM] = np.eye(STATE_DIM)
        angles = (GAMMA, CHI)
    y[...] = z - z_pred
    y[:, list(angles)] = wrap_angle(y[:, list(angles)])
    HPHt = H @ covariance @ np.swapaxes(H, -1, -2)
    S[...] = symmetrize(HPHt + R_eff)
    singular = np.flatnonzero(valid & (np.linalg.det(S) == 0.0))
    if singular.size:
        return int(singular[0])
    state_out[...], covariance_out[...] = state, covariance
    solvable = np.linalg.det(S) != 0.0
    gain[...] = 0.0
    gain[solvable] = np.swapaxes(np.linalg.solve(S[solvable], (H @ covariance)[solvable]), -1, -2)
    if valid.any():
        result = cd_ekf_update(state[valid], covariance[valid], z[valid], z_pred[valid], H[valid], R_eff[valid],
                               angles, (GAMMA, CHI))
        state_out[valid], covariance_out[valid] = alias_guard(result.state, result.covariance, GAMMA, CHI, tuple(flip))
        gain[valid] = result.gain
    return -1


@helper
def _measurement_rows(state: np.ndarray, sensor: np.ndarray, sensor_covariance: np.ndarray, R: np.ndarray, k: int,
                      seeker: bool, H: np.ndarray, R_eff: np.ndarray, Hp: np.ndarray, HpT: np.ndarray,
                      T: np.ndarray, U: np.ndarray) -> None:
    """``H`` and ``R_eff`` of filter ``k``: the seeker's ``[H_p, 0]`` (:func:`seeker_jacobian` of
    ``state[k, :3] - sensor[k]``, docs/dissertation.md#seeker-jacobian) with ``R + H_p P_s H_p^T``
    if ``sensor_covariance`` is non-empty, else GPS+IMU's ``[I_6, 0]`` with ``R``."""
    fill(H, 0.0)
    if seeker:
        px, py, pz = state[k, 0] - sensor[k, 0], state[k, 1] - sensor[k, 1], state[k, 2] - sensor[k, 2]
        rho2 = px * px + py * py
        rho = math.sqrt(rho2)
        r2 = rho2 + pz * pz
        r = math.sqrt(r2)
        H[0, 0], H[0, 1], H[0, 2] = px / r, py / r, pz / r
        H[1, 0], H[1, 1] = -py / rho2, px / rho2
        H[2, 0] = -px * pz / (r2 * rho)
        H[2, 1] = -py * pz / (r2 * rho)
        H[2, 2] = rho / r2
        if sensor_covariance.shape[0] > 0:
            copy(H, Hp, False)
            matmul(Hp, sensor_covariance[k], T)
            copy(H, HpT, True)
            matmul(T, HpT, U)
            for i in range(3):
                for j in range(3):
                    R_eff[i, j] = R[i, j] + U[i, j]
            return
    else:
        for i in range(STATE_DIM):
            H[i, i] = 1.0
    copy(R, R_eff, False)


@helper
def _alias_guard(x: np.ndarray, P: np.ndarray, flip: np.ndarray, sign: np.ndarray) -> None:
    """:func:`alias_guard` of one filter in place: ``(gamma, chi) -> (sign(gamma) pi - gamma, chi + pi)``
    where ``|gamma| > pi/2``, the components ``flip`` negated, ``P -> J P J^T``."""
    gamma = wrap(x[4])
    if abs(gamma) <= np.pi / 2:
        return
    n = x.shape[0]
    x[4] = np.sign(gamma) * np.pi - gamma
    x[5] = wrap(x[5] + np.pi)
    for i in range(n):
        sign[i] = 1.0
    sign[4] = -1.0
    for q in flip:
        sign[q] = -1.0
    for q in flip:
        x[q] = sign[q] * x[q]
    for i in range(n):
        for j in range(n):
            P[i, j] = P[i, j] * sign[i] * sign[j]


@kernel(_ekf_update_reference, min_rows=64)
def ekf_update(state: np.ndarray, covariance: np.ndarray, z: np.ndarray, z_pred: np.ndarray, seeker: bool,
               sensor: np.ndarray, sensor_covariance: np.ndarray, R: np.ndarray, valid: np.ndarray, flip: np.ndarray,
               state_out: np.ndarray, covariance_out: np.ndarray, y: np.ndarray, S: np.ndarray, gain: np.ndarray,
               chunks: int) -> int:
    """:func:`cd_ekf_update` (Eqs. 3.17-3.18) and :func:`alias_guard` for filters ``(M, n)``,
    ``(M, n, n)``, written into ``state_out``, ``covariance_out``, with the innovation ``y``
    ``(M, m)``, its covariance ``S`` ``(M, m, m)`` and the gain ``K`` ``(M, n, m)`` (written for
    every filter, valid or not).

    Innovation ``y = z - h(x^-)`` (angles wrapped; ``z_pred`` ``(M, m)`` is ``h(x^-)``, computed by
    the caller with NumPy's ``arctan2``/``arcsin``), ``S = sym(H P H^T + R_eff)``, gain from ``S K^T
    = H P`` (:func:`~.linalg.lu_solve`, in place of ``np.linalg.solve``), ``x+ = x + K y``, Joseph
    form ``P+ = (I - K H) P (I - K H)^T + K R_eff K^T`` symmetrised, gamma and chi wrapped, the prior
    kept where not ``valid``; then the alias guard with the sign-flipped components ``flip``.
    ``seeker`` selects the measurement (:func:`_measurement_rows`). ``R`` is ``(M, m, m)``, or
    ``(1, m, m)`` for one ``R`` shared by every filter.

    Returns the index of the first valid filter whose ``S`` is singular (the outputs are then
    incomplete), or -1.
    """
    M, n = state.shape
    m = z.shape[1]
    per_filter_R = R.shape[0] > 1
    singular = np.full(chunks, -1)
    for chunk in prange(chunks):
        lo, hi = block(chunk, chunks, M)
        H, Ht, R_eff = np.empty((m, n)), np.empty((n, m)), np.empty((m, m))
        HP, gain_t, LU = np.empty((m, n)), np.empty((m, n)), np.empty((m, m))
        Hp, HpT, T, U = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3))
        K, W, GP = np.empty((n, m)), np.empty((n, m)), np.empty((n, n))
        sign = np.empty(n)
        for k in range(lo, hi):
            _measurement_rows(state, sensor, sensor_covariance, R[k if per_filter_R else 0], k, seeker, H, R_eff, Hp,
                              HpT, T, U)
            for i in range(m):
                y[k, i] = z[k, i] - z_pred[k, i]
            if seeker:
                y[k, 1], y[k, 2] = wrap(y[k, 1]), wrap(y[k, 2])
            else:
                y[k, 4], y[k, 5] = wrap(y[k, 4]), wrap(y[k, 5])
            matmul(H, covariance[k], HP)
            copy(H, Ht, True)
            matmul(HP, Ht, S[k])
            for i in range(m):
                for j in range(i, m):
                    a = S[k, i, j] + R_eff[i, j]
                    b = S[k, j, i] + R_eff[j, i]
                    S[k, i, j] = 0.5 * (a + b)
                    S[k, j, i] = 0.5 * (b + a)
            x, P = state_out[k], covariance_out[k]
            if not lu_solve(S[k], HP, LU, gain_t):
                if valid[k]:
                    singular[chunk] = k
                    break
                fill(gain_t, 0.0)
            copy(gain_t, K, True)
            copy(gain_t, gain[k], True)
            if valid[k]:
                joseph_update(covariance[k], K, gain_t, H, HP, R_eff, GP, W, P)
                for i in range(n):
                    a = 0.0
                    for j in range(m):
                        a += K[i, j] * y[k, j]
                    x[i] = state[k, i] + a
                x[4], x[5] = wrap(x[4]), wrap(x[5])
            else:
                for i in range(n):
                    x[i] = state[k, i]
                copy(covariance[k], P, False)
            _alias_guard(x, P, flip, sign)
    for chunk in range(chunks):
        if singular[chunk] >= 0:
            return singular[chunk]
    return -1
