"""The Cartesian target tracker's propagation kernel (:mod:`.tracker`) beside its NumPy reference.

:data:`track_propagate` is one control period of tracks (docs/dissertation.md#discrete-propagation):
the input restarted where the program redrew it, the unscented RK4 step of
:class:`~.models.ManeuveringTargetModel` (:func:`~.discrete.unscented_transition`), Simpson's
``Q_d`` (:func:`~.discrete.series_discretisation`), the shaping states' exact step, and the
cross-covariance with the own filters ``C <- Phi C Phi_own^T``. The tracker's seeker update is
NumPy (:meth:`~.tracker.TargetTracker.update`).

The model is passed packed (:func:`model_params`): ``[c1, q_v, q_gamma, q_chi, input density (3),
input mean (3), tau (0: random walk)]``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import prange

from ..compiled import block, helper, kernel
from ..sim.target_estimate import TRACK_DIM, TRACK_INPUT, TRACK_VELOCITY
from .discrete import SERIES_ORDER, unscented_transition
from .linalg import cholesky, lu_solve, product, product_transposed, symmetrize
from .models import FRAME_HORIZONTAL_FLOOR, FRAME_SPEED_FLOOR, ManeuveringTargetModel

#: Kinematic states ``[p, v, u]`` of a track (shaping states follow).
K = TRACK_DIM
#: Packed-parameter indices (:func:`model_params`).
P_C1, P_Q, P_DENSITY, P_MEAN, P_TAU = 0, 1, 4, 7, 10


def model_params(model: ManeuveringTargetModel) -> np.ndarray:
    """``model`` packed for the kernels (module docs)."""
    tau = 0.0 if model.input_time_constant is None else float(model.input_time_constant)
    return np.array([model.c1, *model.process_noise, *model.input_noise, *model.input_mean, tau], dtype=float)


def params_model(params: np.ndarray) -> ManeuveringTargetModel:
    """Inverse of :func:`model_params` (for the references)."""
    tau = float(params[P_TAU])
    return ManeuveringTargetModel(c1=float(params[P_C1]), process_noise=tuple(params[P_Q : P_Q + 3]),
                                  input_noise=tuple(params[P_DENSITY : P_DENSITY + 3]),
                                  input_mean=tuple(params[P_MEAN : P_MEAN + 3]),
                                  input_time_constant=tau if tau > 0 else None)


# -- the model, one track at a time ----------------------------------------------------------------
@helper
def _frame(vx: float, vy: float, vz: float):
    V = max(math.sqrt(vx * vx + vy * vy + vz * vz), FRAME_SPEED_FLOOR)
    rho = max(math.sqrt(vx * vx + vy * vy), FRAME_HORIZONTAL_FLOOR * V)
    tx, ty, tz = vx / V, vy / V, vz / V
    nx, ny = -vy / rho, vx / rho
    ex, ey, ez = ty * 0.0 - tz * ny, tz * nx - tx * 0.0, tx * ny - ty * nx
    return V, rho, tx, ty, tz, nx, ny, ex, ey, ez


@helper
def _rhs(x: np.ndarray, p: np.ndarray, out: np.ndarray) -> None:
    """:meth:`~.models.ManeuveringTargetModel.rhs` of one state ``(9,)``."""
    V, rho, tx, ty, tz, nx, ny, ex, ey, ez = _frame(x[3], x[4], x[5])
    c1 = p[P_C1]
    out[0], out[1], out[2] = x[3], x[4], x[5]
    out[3] = c1 * (x[6] * tx - x[3]) + x[7] * nx + x[8] * ex
    out[4] = c1 * (x[6] * ty - x[4]) + x[7] * ny + x[8] * ey
    out[5] = c1 * (x[6] * tz - x[5]) + x[8] * ez
    tau = p[P_TAU]
    for j in range(3):
        out[6 + j] = -(x[6 + j] - p[P_MEAN + j]) / tau if tau > 0.0 else 0.0


@helper
def _jacobian_noise(x: np.ndarray, p: np.ndarray, F: np.ndarray, Q: np.ndarray, A: np.ndarray) -> None:
    """:meth:`~.models.ManeuveringTargetModel.jacobian` and ``noise`` of one state into ``F``, ``Q``
    ``(9, 9)`` (``A`` ``(4, 3, 3)`` scratch: dt/dv, dn/dv, de/dv, skew products)."""
    vx, vy, vz = x[3], x[4], x[5]
    V, rho, tx, ty, tz, nx, ny, ex, ey, ez = _frame(vx, vy, vz)
    t = (tx, ty, tz)
    n = (nx, ny, 0.0)
    h = (vx / rho, vy / rho, 0.0)
    turn = ((0.0, -1.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    for i in range(3):
        for j in range(3):
            A[0, i, j] = ((1.0 if i == j else 0.0) - t[i] * t[j]) / V  # dt/dv
            A[1, i, j] = (turn[i][j] - n[i] * h[j]) / rho  # dn/dv
    for j in range(3):  # de/dv = [t]x dn/dv - [n]x dt/dv
        A[2, 0, j] = (t[1] * A[1, 2, j] - t[2] * A[1, 1, j]) - (n[1] * A[0, 2, j] - n[2] * A[0, 1, j])
        A[2, 1, j] = (t[2] * A[1, 0, j] - t[0] * A[1, 2, j]) - (n[2] * A[0, 0, j] - n[0] * A[0, 2, j])
        A[2, 2, j] = (t[0] * A[1, 1, j] - t[1] * A[1, 0, j]) - (n[0] * A[0, 1, j] - n[1] * A[0, 0, j])
    c1 = p[P_C1]
    e = (ex, ey, ez)
    for i in range(K):
        for j in range(K):
            F[i, j] = 0.0
            Q[i, j] = 0.0
    for i in range(3):
        F[i, 3 + i] = 1.0
        for j in range(3):
            F[3 + i, 3 + j] = (c1 * (x[6] * A[0, i, j] - (1.0 if i == j else 0.0)) + x[7] * A[1, i, j]
                               + x[8] * A[2, i, j])
        F[3 + i, 6], F[3 + i, 7], F[3 + i, 8] = c1 * t[i], n[i], e[i]
    tau = p[P_TAU]
    q_v, q_g, q_c = p[P_Q], V * V * p[P_Q + 1], rho * rho * p[P_Q + 2]
    for i in range(3):
        if tau > 0.0:
            F[6 + i, 6 + i] = -1.0 / tau
        Q[6 + i, 6 + i] = p[P_DENSITY + i]
        for j in range(3):
            Q[3 + i, 3 + j] = q_v * t[i] * t[j] + q_g * e[i] * e[j] + q_c * n[i] * n[j]


@helper
def _rk4(x: np.ndarray, p: np.ndarray, dt: float, k1: np.ndarray, k2: np.ndarray, k3: np.ndarray,
         k4: np.ndarray, tmp: np.ndarray, out: np.ndarray) -> None:
    """One RK4 step of :func:`_rhs` from ``x`` into ``out`` (``dynamics.rk4_step``'s stages)."""
    _rhs(x, p, k1)
    for i in range(K):
        tmp[i] = x[i] + 0.5 * dt * k1[i]
    _rhs(tmp, p, k2)
    for i in range(K):
        tmp[i] = x[i] + 0.5 * dt * k2[i]
    _rhs(tmp, p, k3)
    for i in range(K):
        tmp[i] = x[i] + dt * k3[i]
    _rhs(tmp, p, k4)
    for i in range(K):
        out[i] = x[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@helper
def _series(F: np.ndarray, dt: float, out: np.ndarray, term: np.ndarray, tmp: np.ndarray) -> None:
    """``sum_{k <= SERIES_ORDER} (F dt)^k / k!`` of a ``(K, K)`` ``F`` into ``out``."""
    for i in range(K):
        for j in range(K):
            out[i, j] = term[i, j] = 1.0 if i == j else 0.0
    for k in range(1, SERIES_ORDER + 1):
        product(term, F, tmp)
        for i in range(K):
            for j in range(K):
                term[i, j] = tmp[i, j] * (dt / k)
                out[i, j] += term[i, j]


# -- propagation -----------------------------------------------------------------------------------
def _singular(P: np.ndarray) -> bool:
    """Whether LAPACK's LU of ``P`` meets an exactly zero pivot (``np.linalg.solve`` raises)."""
    try:
        np.linalg.solve(P, np.eye(P.shape[-1]))
    except np.linalg.LinAlgError:
        return True
    return False


def _track_propagate_reference(state: np.ndarray, covariance: np.ndarray, active: np.ndarray, redrawn: np.ndarray,
                               params: np.ndarray, prior_mean: np.ndarray, prior_var: np.ndarray,
                               shaping_phi: np.ndarray, shaping_q: np.ndarray, cross: np.ndarray,
                               own_phi: np.ndarray, dt: float) -> None:
    model = params_model(params)
    rows = np.flatnonzero(active)
    if rows.size == 0:
        return
    x, P = state[rows], covariance[rows]
    reset = redrawn[rows]
    if reset.any():
        mean = np.broadcast_to(prior_mean, (int(reset.sum()), 3)).copy()
        speed = np.linalg.norm(x[reset][:, TRACK_VELOCITY], axis=-1)
        mean[:, 0] = np.where(np.isnan(mean[:, 0]), speed, mean[:, 0])
        xr, Pr = x[reset], P[reset]
        xr[:, TRACK_INPUT] = mean
        Pr[:, TRACK_INPUT, :], Pr[:, :, TRACK_INPUT] = 0.0, 0.0
        Pr[:, TRACK_INPUT, TRACK_INPUT] = np.diag(prior_var)
        x[reset], P[reset] = xr, Pr
        if cross.shape[0]:
            C = cross[rows]
            C[reset, TRACK_INPUT, :] = 0.0
            cross[rows] = C
    state[rows], covariance[rows] = x, P
    try:
        x_k, P_k, phi_k = unscented_transition(x[:, :K], P[:, :K, :K], model.rhs, model.jacobian, model.noise, dt)
    except np.linalg.LinAlgError:  # as the kernel: singular tracks marked for a restart, the others propagated
        singular = rows[[_singular(Pk) for Pk in P[:, :K, :K]]]
        state[singular, 0] = np.nan
        rest = active.copy()
        rest[singular] = False
        _track_propagate_reference(state, covariance, rest, np.zeros_like(redrawn), params, prior_mean, prior_var,
                                   shaping_phi, shaping_q, cross, own_phi, dt)
        return
    phi = np.zeros(P.shape)
    phi[:, :K, :K] = phi_k
    x_new, P_new = x.copy(), np.empty(P.shape)
    x_new[:, :K] = x_k
    P_new[:, :K, :K] = P_k
    if shaping_phi.size:  # exact: first-order shaping filters (Section 3.3)
        phi[:, K:, K:] = np.diag(shaping_phi)
        x_new[:, K:] = x[:, K:] * shaping_phi
        P_new[:, K:, :] = (phi[:, K:, :] @ P) @ np.swapaxes(phi, -1, -2)
        P_new[:, :K, K:] = np.swapaxes(P_new[:, K:, :K], -1, -2)
        P_new[:, K:, K:] += np.diag(shaping_q)
    state[rows] = x_new
    covariance[rows] = symmetrize(P_new)
    if cross.shape[0] and own_phi.shape[0]:
        cross[rows] = phi @ cross[rows] @ np.swapaxes(own_phi[rows], -1, -2)


@helper
def _restart_input(x: np.ndarray, P: np.ndarray, n: int, prior_mean: np.ndarray, prior_var: np.ndarray,
                   C: np.ndarray, m_own: int) -> None:
    speed = math.sqrt(x[3] * x[3] + x[4] * x[4] + x[5] * x[5])
    for j in range(3):
        x[6 + j] = speed if (j == 0 and math.isnan(prior_mean[0])) else prior_mean[j]
        for i in range(n):
            P[6 + j, i] = 0.0
            P[i, 6 + j] = 0.0
        for i in range(m_own):
            C[6 + j, i] = 0.0
    for j in range(3):
        P[6 + j, 6 + j] = prior_var[j]


@helper
def _square_root(P: np.ndarray, L: np.ndarray, scratch: np.ndarray) -> None:
    """``L`` with ``L L^T`` the kinematic block of ``P`` (``discrete._square_root``): Cholesky, or
    the symmetric square root of its eigenvalues clipped at zero where rounding left it semi-definite."""
    if cholesky(P[:K, :K], L):
        return
    for i in range(K):
        for j in range(K):
            scratch[i, j] = P[i, j]
    w, V = np.linalg.eigh(scratch)
    for i in range(K):
        for j in range(K):
            L[i, j] = V[i, j] * math.sqrt(max(w[j], 0.0))


@helper
def _unscented(x: np.ndarray, P: np.ndarray, p: np.ndarray, dt: float, L: np.ndarray, sig: np.ndarray,
               moved: np.ndarray, k1: np.ndarray, k2: np.ndarray, k3: np.ndarray, k4: np.ndarray,
               tmp: np.ndarray, mean: np.ndarray, Pyy: np.ndarray, Pxy: np.ndarray, phi: np.ndarray,
               Pk: np.ndarray, LU: np.ndarray) -> bool:
    """:func:`~.discrete.unscented_transition` of the kinematic block (without ``Q_d``): the mean,
    ``P_yy`` and the statistically linearised ``phi = P_xy^T P^-1``. False if ``P`` is singular
    (where NumPy's solve raises)."""
    _square_root(P, L, Pk)
    scale = math.sqrt(K)
    for i in range(K):
        mean[i] = 0.0
        for j in range(K):
            Pyy[i, j] = Pxy[i, j] = 0.0
            Pk[i, j] = P[i, j]
    for s in range(2 * K):
        sign, col = (1.0 if s < K else -1.0), s % K
        for i in range(K):
            sig[i] = x[i] + sign * scale * L[i, col]
        _rk4(sig, p, dt, k1, k2, k3, k4, tmp, moved[s])
        for i in range(K):
            mean[i] += moved[s, i]
    for i in range(K):
        mean[i] /= 2 * K
    for s in range(2 * K):
        sign, col = (1.0 if s < K else -1.0), s % K
        for i in range(K):
            d_out = moved[s, i] - mean[i]
            for j in range(K):
                Pyy[j, i] += (moved[s, j] - mean[j]) * d_out
                Pxy[j, i] += sign * scale * L[j, col] * d_out
    for i in range(K):
        for j in range(K):
            Pyy[i, j] /= 2 * K
            Pxy[i, j] /= 2 * K
    if not lu_solve(Pk, Pxy, LU, phi):  # phi^T = P^-1 P_xy
        return False
    for i in range(K):
        for j in range(i + 1, K):
            phi[i, j], phi[j, i] = phi[j, i], phi[i, j]
    return True


@helper
def _simpson_noise(x: np.ndarray, p: np.ndarray, dt: float, F: np.ndarray, Qc: np.ndarray, A: np.ndarray,
                   half: np.ndarray, full: np.ndarray, term: np.ndarray, tmp: np.ndarray, Qd: np.ndarray) -> None:
    """:func:`~.discrete.series_discretisation`'s ``Q_d`` (Simpson on Van Loan's integral) at ``x``."""
    _jacobian_noise(x, p, F, Qc, A)
    _series(F, 0.5 * dt, half, term, tmp)
    _series(F, dt, full, term, tmp)
    for i in range(K):
        for j in range(K):
            Qd[i, j] = Qc[i, j]
    for weight, M in ((4.0, half), (1.0, full)):
        product(M, Qc, tmp)
        product_transposed(tmp, M, term)  # the series' scratch, free again
        for i in range(K):
            for j in range(K):
                Qd[i, j] += weight * term[i, j]
    for i in range(K):
        for j in range(i, K):
            a = 0.5 * dt / 6.0 * (Qd[i, j] + Qd[j, i])
            Qd[i, j] = Qd[j, i] = a


@kernel(_track_propagate_reference, min_rows=32)
def track_propagate(state: np.ndarray, covariance: np.ndarray, active: np.ndarray, redrawn: np.ndarray,
                    params: np.ndarray, prior_mean: np.ndarray, prior_var: np.ndarray, shaping_phi: np.ndarray,
                    shaping_q: np.ndarray, cross: np.ndarray, own_phi: np.ndarray, dt: float, chunks: int) -> None:
    """One period of the tracks ``(M, n)``, ``(M, n, n)`` where ``active``, in place (module docs):
    the input restarted from ``(prior_mean, prior_var)`` where ``redrawn`` (a NaN speed is the
    track's), the unscented step and Simpson's ``Q_d`` of the kinematic block, the shaping states
    (``shaping_phi``, ``shaping_q``, empty without colored noise) exactly, and ``cross`` ``(M, n,
    m)`` -> ``Phi cross own_phi^T`` (``own_phi`` ``(M, m, m)``; both empty without consider states).
    A kinematic covariance that rounding left semi-definite is factored through its eigenvalues
    clipped at zero; a singular one (no ``phi``) gets a NaN position, for the caller's health
    check to restart the track."""
    M, n = state.shape
    m_own = cross.shape[2] if cross.shape[0] else 0
    with_phi = own_phi.shape[0] > 0
    s_dim = n - K
    for chunk in prange(chunks):
        lo, hi = block(chunk, chunks, M)
        L, Pyy, Pxy, phi = np.zeros((K, K)), np.empty((K, K)), np.empty((K, K)), np.empty((K, K))
        Pk, LU = np.empty((K, K)), np.empty((K, K))
        F, Qc, Qd, half, full, term, T9 = (np.empty((K, K)), np.empty((K, K)), np.empty((K, K)), np.empty((K, K)),
                                           np.empty((K, K)), np.empty((K, K)), np.empty((K, K)))
        A = np.empty((3, 3, 3))
        sig, mean, k1, k2, k3, k4, tmp = (np.empty(K), np.empty(K), np.empty(K), np.empty(K), np.empty(K),
                                          np.empty(K), np.empty(K))
        moved = np.empty((2 * K, K))
        full_phi, W, P_new = np.empty((n, n)), np.empty((n, n)), np.empty((n, n))
        CW = np.empty((n, max(m_own, 1)))
        for r in range(lo, hi):
            if not active[r]:
                continue
            x, P = state[r], covariance[r]
            C = cross[r] if m_own else CW
            if redrawn[r]:
                _restart_input(x, P, n, prior_mean, prior_var, C, m_own)
            if not _unscented(x, P, params, dt, L, sig, moved, k1, k2, k3, k4, tmp, mean, Pyy, Pxy, phi, Pk, LU):
                x[0] = math.nan  # a singular covariance: the health check restarts the track
                continue
            _simpson_noise(x, params, dt, F, Qc, A, half, full, term, T9, Qd)
            for i in range(n):
                for j in range(n):
                    full_phi[i, j] = 0.0
            for i in range(K):
                for j in range(K):
                    full_phi[i, j] = phi[i, j]
            for i in range(s_dim):
                full_phi[K + i, K + i] = shaping_phi[i]
            product(full_phi, P, W)  # for the shaping and cross blocks
            for i in range(n):
                for j in range(n):
                    if i < K and j < K:
                        P_new[i, j] = Pyy[i, j] + Qd[i, j]
                    else:
                        a = 0.0
                        for q in range(n):
                            a += W[i, q] * full_phi[j, q]
                        P_new[i, j] = a + (shaping_q[i - K] if (i == j and i >= K) else 0.0)
            for i in range(n):
                for j in range(n):
                    P[i, j] = 0.5 * (P_new[i, j] + P_new[j, i])
            for i in range(K):
                x[i] = mean[i]
            for i in range(s_dim):
                x[K + i] *= shaping_phi[i]
            if m_own and with_phi:  # C <- full_phi C own_phi^T
                product(full_phi, C, CW)
                product_transposed(CW, own_phi[r], C)
