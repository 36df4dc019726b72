"""Discrete-time propagation of an estimate over one period: ``x' = x + int f``, ``P' = Phi P Phi^T + Q_d``.

The dissertation's filters integrate the Riccati equation between measurements (Eq. 3.19,
:func:`~.ekf.cd_ekf_predict`). The target tracker (:mod:`.tracker`) propagates in discrete time
instead (docs/dissertation.md#discrete-propagation): the transition ``Phi = exp(F T)`` as its
Taylor series ``sum_k (F T)^k / k!`` to :data:`SERIES_ORDER`, and the process noise accumulated over
the period, ``Q_d = int_0^T exp(F s) G Q G^T exp(F s)^T ds``, by Simpson's rule on that integrand
(with the series at ``T / 2`` and ``T``), both with ``F`` and ``G Q G^T`` at the estimate at the start
of the period. Simpson's ``Q_d`` is a sum of positive semi-definite terms -- a covariance whatever
``F`` is, also where a stiff or singular ``F`` makes a series of ``Q_d`` itself indefinite -- and
exact for white noise on the velocity of an integrator chain (its integrand is then a cubic in ``s``).
For the target model ``||F T||`` is about 0.05 at the control period. :func:`van_loan` is the exact
reference (the tests compare the two).
"""

from __future__ import annotations

from typing import Callable

import numpy as np
from scipy.linalg import expm

from ..sim.dynamics import rk4_step
from .linalg import symmetrize

#: Terms of the series for ``Phi`` and ``Q_d`` after the identity / ``G Q G^T T``.
SERIES_ORDER = 4


def _transition(F: np.ndarray, dt: float, order: int) -> np.ndarray:
    n = F.shape[-1]
    phi = np.broadcast_to(np.eye(n), F.shape).copy()
    term = phi.copy()
    for k in range(1, order + 1):
        term = term @ F * (dt / k)
        phi = phi + term
    return phi


def series_discretisation(F: np.ndarray, gqg: np.ndarray, dt: float,
                          order: int = SERIES_ORDER) -> tuple[np.ndarray, np.ndarray]:
    """``(Phi, Q_d)`` ``(..., n, n)`` of ``F`` and ``G Q G^T`` ``(..., n, n)`` over ``dt`` (module docs)."""
    F = np.asarray(F, dtype=float)
    M = np.broadcast_to(np.asarray(gqg, dtype=float), F.shape)
    half, phi = _transition(F, 0.5 * dt, order), _transition(F, dt, order)
    qd = dt / 6.0 * (M + 4.0 * half @ M @ np.swapaxes(half, -1, -2) + phi @ M @ np.swapaxes(phi, -1, -2))
    return phi, symmetrize(qd)


def van_loan(F: np.ndarray, gqg: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact ``(Phi, Q_d)`` ``(..., n, n)`` of linear time-invariant systems ``F``, ``G Q G^T``
    ``(..., n, n)`` over ``dt`` by Van Loan's matrix exponential (C. F. Van Loan, IEEE T-AC 23(3), 1978)."""
    F = np.asarray(F, dtype=float)
    M = np.broadcast_to(np.asarray(gqg, dtype=float), F.shape)
    n = F.shape[-1]
    block = np.zeros(F.shape[:-2] + (2 * n, 2 * n))
    block[..., :n, :n] = -F
    block[..., :n, n:] = M
    block[..., n:, n:] = np.swapaxes(F, -1, -2)
    E = expm(block * dt)
    phi = np.swapaxes(E[..., n:, n:], -1, -2)
    q = phi @ E[..., :n, n:]
    return phi, symmetrize(q)


def discrete_transition(state: np.ndarray, rhs: Callable[[np.ndarray], np.ndarray],
                        jacobian: Callable[[np.ndarray], np.ndarray], noise: Callable[[np.ndarray], np.ndarray],
                        dt: float, substeps: int = 1) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One period from ``x`` ``(..., n)``: the mean ``x'`` by ``substeps`` RK4 steps of ``rhs``, and
    ``(Phi, Q_d)`` by :func:`series_discretisation` at ``x``. Returns ``(x', Phi, Q_d)``."""
    x = np.asarray(state, dtype=float)
    phi, qd = series_discretisation(jacobian(x), noise(x), dt)
    h = dt / substeps
    x_new = x
    for _ in range(substeps):
        x_new = rk4_step(rhs, x_new, h)
    return x_new, phi, qd


def discrete_predict(state: np.ndarray, covariance: np.ndarray, rhs: Callable[[np.ndarray], np.ndarray],
                     jacobian: Callable[[np.ndarray], np.ndarray], noise: Callable[[np.ndarray], np.ndarray],
                     dt: float, substeps: int = 1) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Propagate ``(x, P)`` ``(..., n)``, ``(..., n, n)`` over ``dt``: :func:`discrete_transition`
    and ``P' = Phi P Phi^T + Q_d``. Returns ``(x', P', Phi)``."""
    x_new, phi, qd = discrete_transition(state, rhs, jacobian, noise, dt, substeps)
    P_new = phi @ np.asarray(covariance, dtype=float) @ np.swapaxes(phi, -1, -2) + qd
    return x_new, symmetrize(P_new), phi


def _square_root(P: np.ndarray) -> np.ndarray:
    """``L`` with ``L L^T = P`` ``(..., n, n)``: Cholesky, or for a covariance that rounding left
    semi-definite, the symmetric square root of its eigenvalues clipped at zero -- decided per
    matrix, so that one such covariance leaves the factors of the rest of a batch as they were."""
    try:
        return np.linalg.cholesky(P)
    except np.linalg.LinAlgError:
        flat = P.reshape((-1,) + P.shape[-2:])
        out = np.empty(flat.shape)
        for i, Pi in enumerate(flat):
            try:
                out[i] = np.linalg.cholesky(Pi)
            except np.linalg.LinAlgError:
                w, V = np.linalg.eigh(Pi)
                out[i] = V * np.sqrt(np.maximum(w, 0.0))
        return out.reshape(P.shape)


def unscented_transition(state: np.ndarray, covariance: np.ndarray, rhs: Callable[[np.ndarray], np.ndarray],
                         jacobian: Callable[[np.ndarray], np.ndarray], noise: Callable[[np.ndarray], np.ndarray],
                         dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One period by the unscented transform (Julier & Uhlmann 1997): the ``2n`` points
    ``x +- sqrt(n) L e_i`` (``P = L L^T``, equal weights) each moved by one RK4 step of ``rhs``; their
    mean and covariance, plus ``Q_d`` of :func:`series_discretisation` at ``x``. Returns ``(x', P',
    Phi)`` with ``Phi = cov(x', x) P^-1`` the statistically linearised transition (what a
    cross-covariance kept with the state moves with). Unlike :func:`discrete_predict` it keeps the
    second-order terms of ``f``, which matter while ``P`` is wide."""
    x = np.asarray(state, dtype=float)
    P = np.asarray(covariance, dtype=float)
    n = x.shape[-1]
    L = _square_root(P)
    spread = np.sqrt(n) * np.swapaxes(L, -1, -2)  # rows: sqrt(n) L e_i
    deviations = np.concatenate((spread, -spread), axis=-2)  # (..., 2n, n)
    moved = rk4_step(rhs, x[..., None, :] + deviations, dt)
    mean = moved.mean(axis=-2)
    out = moved - mean[..., None, :]
    P_yy = np.swapaxes(out, -1, -2) @ out / (2 * n)
    P_xy = np.swapaxes(deviations, -1, -2) @ out / (2 * n)
    phi = np.swapaxes(np.linalg.solve(P, P_xy), -1, -2)
    _, qd = series_discretisation(jacobian(x), noise(x), dt)
    P_new = P_yy + qd
    return mean, symmetrize(P_new), phi
