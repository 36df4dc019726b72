"""Distributed target estimation: covariance intersection of the estimates chasers hear from each
other (docs/dissertation.md#fusion; beyond the thesis, whose unpinned agents hold no target estimate).

Two chasers' target estimates are correlated in ways neither knows: they share the target's past
motion, and after one round of fusion each carries the other's information. Adding them as if
independent (a Kalman update) double-counts it and turns over-confident after a few rounds around a
graph's cycle. Covariance intersection (Julier & Uhlmann 1997) is consistent for *any*
cross-correlation: with ``P_a >= cov(e_a)`` and ``R >= cov(e_b)``,

    P_f^-1 = w P_a^-1 + (1 - w) H^T R^-1 H,      x_f = P_f (w P_a^-1 x_a + (1 - w) H^T R^-1 z)

bounds the fused error's covariance for every ``w`` in [0, 1]. ``H`` selects the components the
neighbour sent (the leading ones: a track's ``[p, v, u]``, :mod:`~uav_pursuit_env.sim.target_estimate`),
so the rest of the state (shaping states) follows through its correlation with them. ``w``
maximises ``det(P_f^-1)`` (the information's volume, a concave function of ``w``). With
``lambda_i`` the eigenvalues of ``R^-1 H P H^T`` (the neighbour's precision measured in the own
covariance's units),

    log det(P_f^-1) = log det(P^-1) + (n - k) log w + sum_i log(w + (1 - w) lambda_i),

so one ``k x k`` eigendecomposition turns the search into a scalar root of the derivative
(bisection). The fused estimate is computed in the equivalent update form, a Kalman update
(:mod:`.kalman`) with the covariances scaled to ``P_a / w`` and ``R / (1 - w)``, so no covariance
is inverted. Information-weighted consensus would be less conservative, but assumes every chaser
runs the same synchronous iterations over a reliable graph; the env's links lose, delay and drop
packets.
"""

from __future__ import annotations

import numpy as np

from numba import prange

from ..compiled import block, helper, kernel
from .kalman import kalman_update
from .linalg import cholesky, lu_solve, matmul, symmetrize

#: Bisection steps on the weight's optimality condition (each halves the interval: 1e-12 after 40).
WEIGHT_ITERATIONS = 40
#: Interval the weight is searched in: a weight of exactly 0 would discard the own estimate's
#: information about the unsent components.
WEIGHT_BOUNDS = (1e-3, 1.0)


def _information_slope(w: np.ndarray, unsent: int, eigenvalues: np.ndarray) -> np.ndarray:
    """``d/dw log det(w P^-1 + (1 - w) H^T R^-1 H)`` ``(M,)`` at weights ``w`` ``(M,)``, decreasing in
    ``w``; summed over the eigenvalues in order, as the compiled :func:`_weight` does."""
    slope = unsent / w
    for i in range(eigenvalues.shape[-1]):
        slope = slope + (1.0 - eigenvalues[:, i]) / (w + (1.0 - w) * eigenvalues[:, i])
    return slope


def intersection_weight(P: np.ndarray, H: np.ndarray, R: np.ndarray) -> np.ndarray:
    """The weight ``w`` ``(...)`` maximising ``log det(w P^-1 + (1 - w) H^T R^-1 H)`` over
    :data:`WEIGHT_BOUNDS`: the root of its slope through the eigenvalues of ``R^-1 H P H^T``,
    bisected :data:`WEIGHT_ITERATIONS` times, or the end of the interval where the slope keeps its sign."""
    H = np.broadcast_to(H, P.shape[:-2] + H.shape[-2:])
    projected = H @ P @ np.swapaxes(H, -1, -2)
    whitening = np.linalg.inv(np.linalg.cholesky(R))
    eigenvalues = np.linalg.eigvalsh(whitening @ projected @ np.swapaxes(whitening, -1, -2))
    eigenvalues = eigenvalues.reshape(-1, H.shape[-2])
    unsent = P.shape[-1] - H.shape[-2]
    lo = np.full(eigenvalues.shape[0], WEIGHT_BOUNDS[0])
    hi = np.full(eigenvalues.shape[0], WEIGHT_BOUNDS[1])
    rising_at_lo = _information_slope(lo, unsent, eigenvalues) > 0
    rising_at_hi = _information_slope(hi, unsent, eigenvalues) > 0
    for _ in range(WEIGHT_ITERATIONS):
        mid = 0.5 * (lo + hi)
        rising = _information_slope(mid, unsent, eigenvalues) > 0
        lo = np.where(rising, mid, lo)
        hi = np.where(rising, hi, mid)
    w = np.where(rising_at_hi, WEIGHT_BOUNDS[1], np.where(rising_at_lo, 0.5 * (lo + hi), WEIGHT_BOUNDS[0]))
    return w.reshape(P.shape[:-2])


def _intersect_reference(state: np.ndarray, covariance: np.ndarray, estimate: np.ndarray,
                         estimate_covariance: np.ndarray, x_f: np.ndarray, P_f: np.ndarray, G: np.ndarray,
                         ok: np.ndarray) -> None:
    x, P, z, R = state, covariance, estimate, estimate_covariance
    n, k = x.shape[-1], z.shape[-1]
    H = np.eye(k, n)
    try:
        w = intersection_weight(P, H, R)[..., None, None]
        Pa, Rb = P / w, R / np.maximum(1.0 - w, 1e-12)
        # a Kalman update with P / w and R / (1 - w): H Pa H^T and H Pa by slicing
        step = kalman_update(x, Pa, z - x[..., :k], H, Rb, Pa[..., :k, :k] + Rb, Pa[..., :k, :])
    except np.linalg.LinAlgError:  # as the kernel: the rows that cannot be intersected keep their estimate
        if x.shape[0] == 1:
            x_f[:], P_f[:], G[:], ok[:] = x, P, np.eye(n), False
            return
        for m in range(x.shape[0]):
            rows = slice(m, m + 1)
            _intersect_reference(x[rows], P[rows], z[rows], R[rows], x_f[rows], P_f[rows], G[rows], ok[rows])
        return
    x_f[:], G[:], P_f[:] = step.state, step.transition, symmetrize(step.joseph)
    ok[:] = True


@helper
def _slope(w: float, unsent: int, eigenvalues: np.ndarray) -> float:
    slope = unsent / w
    for i in range(eigenvalues.shape[0]):
        slope += (1.0 - eigenvalues[i]) / (w + (1.0 - w) * eigenvalues[i])
    return slope


@helper
def _weight(eigenvalues: np.ndarray, unsent: int) -> float:
    """:func:`intersection_weight` from the eigenvalues ``(k,)`` of ``R^-1 H P H^T``."""
    w_lo, w_hi = WEIGHT_BOUNDS
    if _slope(w_hi, unsent, eigenvalues) > 0:
        return w_hi
    if _slope(w_lo, unsent, eigenvalues) <= 0:
        return w_lo
    lo, hi = w_lo, w_hi
    for _ in range(WEIGHT_ITERATIONS):
        mid = 0.5 * (lo + hi)
        if _slope(mid, unsent, eigenvalues) > 0:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


@kernel(_intersect_reference, min_rows=64)
def intersect_rows(state: np.ndarray, covariance: np.ndarray, estimate: np.ndarray, estimate_covariance: np.ndarray,
                   x_f: np.ndarray, P_f: np.ndarray, G: np.ndarray, ok: np.ndarray, chunks: int) -> None:
    """:func:`intersect` of rows ``(M, n)``, ``(M, n, n)`` with estimates ``(M, k)``, ``(M, k, k)`` into
    ``x_f``, ``P_f``, ``G``; ``ok[m]`` false where row ``m`` cannot be intersected (the estimate's
    covariance is not positive definite or the innovation covariance is singular): there the row
    keeps its own estimate (``x_f = x``, ``P_f = P``, ``G = I``)."""
    M, n = state.shape
    k = estimate.shape[1]
    for chunk in prange(chunks):
        lo, hi = block(chunk, chunks, M)
        Lr, W, T, proj = np.zeros((k, k)), np.zeros((k, k)), np.empty((k, k)), np.empty((k, k))
        S, LU, X = np.empty((k, k)), np.empty((k, k)), np.empty((k, n))
        Pa, Kg, GP = np.empty((n, n)), np.empty((n, k)), np.empty((n, n))
        for m in range(lo, hi):
            P, R = covariance[m], estimate_covariance[m]
            ok[m] = False
            for i in range(n):  # what a row that cannot be intersected keeps
                x_f[m, i] = state[m, i]
                for j in range(n):
                    P_f[m, i, j] = P[i, j]
                    G[m, i, j] = 1.0 if i == j else 0.0
            if not cholesky(R, Lr):
                continue
            for j in range(k):  # W = Lr^-1, column by column
                for i in range(k):
                    a = 1.0 if i == j else 0.0
                    for q in range(i):
                        a -= Lr[i, q] * W[q, j]
                    W[i, j] = a / Lr[i, i]
            matmul(W, P[:k, :k], T)
            for i in range(k):  # proj = W P_kk W^T
                for j in range(k):
                    a = 0.0
                    for q in range(k):
                        a += T[i, q] * W[j, q]
                    proj[i, j] = a
            w = _weight(np.linalg.eigvalsh(proj), n - k)
            rb = 1.0 / max(1.0 - w, 1e-12)
            for i in range(n):
                for j in range(n):
                    Pa[i, j] = P[i, j] / w
            for i in range(k):
                for j in range(k):
                    S[i, j] = Pa[i, j] + R[i, j] * rb
            if not lu_solve(S, Pa[:k, :], LU, X):  # X = S^-1 H Pa, the gain's transpose
                continue
            for i in range(n):
                a = state[m, i]
                for j in range(k):
                    Kg[i, j] = X[j, i]
                    a += X[j, i] * (estimate[m, j] - state[m, j])
                x_f[m, i] = a
                for j in range(n):
                    G[m, i, j] = (1.0 if i == j else 0.0) - (X[j, i] if j < k else 0.0)
            matmul(G[m], Pa, GP)
            for i in range(n):  # the Joseph form explicitly (kalman.py says why not joseph_update)
                for j in range(i + 1):
                    a = 0.0
                    for q in range(n):
                        a += GP[i, q] * G[m, j, q]
                    for p in range(k):
                        for q in range(k):
                            a += Kg[i, p] * R[p, q] * rb * Kg[j, q]
                    P_f[m, i, j] = P_f[m, j, i] = a  # symmetric by construction
            ok[m] = True


def intersect(state: np.ndarray, covariance: np.ndarray, estimate: np.ndarray,
              estimate_covariance: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Covariance intersection of ``(x, P)`` ``(..., n)``, ``(..., n, n)`` with a neighbour's estimate
    ``z`` ``(..., k)`` of the first ``k`` components (covariance ``R`` ``(..., k, k)``). Returns
    ``(x_f, P_f, G, ok)``, with ``G = I - K H`` ``(..., n, n)`` the map of the own error into the fused
    one (for the states kept alongside, e.g. the tracker's cross-covariances) and ``ok`` ``(...)``
    false where the intersection cannot be computed (a covariance not positive definite, a singular
    innovation): there the own estimate is returned unchanged, never an exception."""
    x = np.asarray(state, dtype=float)
    P = np.asarray(covariance, dtype=float)
    z = np.asarray(estimate, dtype=float)
    R = np.asarray(estimate_covariance, dtype=float)
    n, k = x.shape[-1], z.shape[-1]
    batch = x.shape[:-1]
    rows = int(np.prod(batch))
    x_f, P_f, G = np.empty(batch + (n,)), np.empty(batch + (n, n)), np.empty(batch + (n, n))
    ok = np.empty(batch, dtype=bool)
    intersect_rows(np.ascontiguousarray(x).reshape(rows, n), np.ascontiguousarray(P).reshape(rows, n, n),
                   np.ascontiguousarray(np.broadcast_to(z, batch + (k,))).reshape(rows, k),
                   np.ascontiguousarray(np.broadcast_to(R, batch + (k, k))).reshape(rows, k, k),
                   x_f.reshape(rows, n), P_f.reshape(rows, n, n), G.reshape(rows, n, n), ok.reshape(rows))
    return x_f, P_f, G, ok
