"""The posterior Cramér-Rao bound: what no estimator of the target can beat (docs/dissertation.md#pcrb).

For ``x_{k+1} = f(x_k) + w_k``, ``w_k ~ N(0, Q_k)``, and measurements ``z_k ~ N(h(x_k), R(x_k))``,
every estimator's error covariance is bounded below by ``J_k^-1``, where the Fisher information
follows the recursion of Tichavský, Muravchik & Nehorai (IEEE T-SP 46(5), 1998):

    J_{k+1} = D22_k - D21_k (J_k + D11_k)^-1 D12_k
    D11_k = E[F_k^T Q_k^-1 F_k],   D12_k = -E[F_k^T] Q_k^-1 = D21_k^T,   D22_k = Q_k^-1 + E[I_{k+1}]

with ``F_k = df/dx`` and ``I_k`` the measurement's Fisher information at the true state
(``H^T R^-1 H``, plus ``(1/2) tr(R^-1 dR/dx_i R^-1 dR/dx_j)`` when ``R`` depends on the state). The
expectations run over the true trajectories: :func:`posterior_crb` takes them as Monte Carlo samples
(one per run) and averages, which is the standard way to evaluate the bound for nonlinear models.
``Q_k`` is the discrete process noise of the period (full rank even when the continuous noise
drives only some states: it reaches the positions through the kinematics within the period).
For a linear-Gaussian model the bound is the Kalman filter's covariance (tests/test_pcrb.py).
"""

from __future__ import annotations

import numpy as np

from .linalg import symmetrize


def _check(name: str, value: np.ndarray, shape: tuple[int | None, ...]) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim != len(shape) or any(s is not None and a != s for a, s in zip(arr.shape, shape)):
        want = "(" + ", ".join("*" if s is None else str(s) for s in shape) + ")"
        raise ValueError(f"{name} must have shape {want}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite")
    return arr


def posterior_crb(transitions: np.ndarray, process_noise: np.ndarray, information: np.ndarray,
                  prior_information: np.ndarray, pooled: bool = True) -> np.ndarray:
    """Bounds ``J_k^-1`` ``(T + 1, n, n)`` for ``k = 0..T``.

    ``transitions`` ``(T, R, n, n)``: ``F_k`` of each of ``R`` true trajectories; ``process_noise``
    ``(T, R, n, n)`` or ``(T, n, n)``: ``Q_k`` (positive definite); ``information`` ``(T + 1, R, n, n)``:
    the measurement Fisher information ``I_k`` (zero where nothing was measured);
    ``prior_information`` ``(n, n)``: ``J`` of the prior, ``P_0^-1``. ``T`` is the horizon in
    steps and must be positive.

    ``pooled=True``: the D terms are expectations over all ``R`` trajectories (the unconditional
    bound of Tichavský et al.). ``pooled=False``: each trajectory's recursion on its own, the
    bounds ``J^-1`` averaged -- the bound along the true trajectories. With nearly deterministic
    kinematics (tiny ``Q`` on the positions) the pooled bound counts the spread of the Jacobians
    between trajectories as information and can lie far below what any filter attains
    (docs/dissertation.md#pcrb); the per-trajectory one does not.
    """
    J0 = np.asarray(prior_information, dtype=float)
    if J0.ndim != 2 or J0.shape[0] != J0.shape[1]:
        raise ValueError(f"prior_information must be a square (n, n) matrix, got shape {J0.shape}")
    n = J0.shape[0]
    F = np.asarray(transitions, dtype=float)
    if F.ndim != 4 or F.shape[0] < 1:
        raise ValueError(f"the horizon must be a positive number of steps: transitions must have shape "
                         f"(T >= 1, R, {n}, {n}), got {F.shape}")
    T, R = F.shape[:2]
    F = _check("transitions", F, (T, R, n, n))
    Q = np.asarray(process_noise, dtype=float)
    Q = _check("process_noise", Q[:, None] if Q.ndim == 3 else Q, (T, None, n, n))
    info = _check("information", information, (T + 1, R, n, n))
    average = (lambda a: a.mean(axis=0, keepdims=True)) if pooled else (lambda a: a)
    J = J0 + average(info[0])
    bounds = np.empty((T + 1, n, n))
    bounds[0] = np.linalg.inv(J).mean(axis=0)
    for k in range(T):
        Qinv = np.broadcast_to(np.linalg.inv(Q[k]), (R, n, n))
        Ft = np.swapaxes(F[k], -1, -2)
        D11 = average(Ft @ Qinv @ F[k])
        D12 = average(-(Ft @ Qinv))
        D22 = average(Qinv) + average(info[k + 1])
        J = D22 - np.swapaxes(D12, -1, -2) @ np.linalg.solve(J + D11, D12)
        J = symmetrize(J)
        bounds[k + 1] = np.linalg.inv(J).mean(axis=0)
    return symmetrize(bounds)


def position_root_trace(bounds: np.ndarray, position: slice = slice(0, 3)) -> np.ndarray:
    """``sqrt(tr(J^-1)_pp)`` ``(T + 1,)``: the bound on the position RMSE."""
    return np.sqrt(np.trace(bounds[:, position, position], axis1=-2, axis2=-1))
