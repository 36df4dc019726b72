"""Distributed target estimation: covariance intersection of the estimates chasers hear from each
other (docs/dissertation.md#fusion; beyond the thesis, whose unpinned agents hold no target estimate).

Two chasers' target estimates are correlated in ways neither knows: they share the target's past
motion, and after one round of fusion each carries the other's information. Adding them as if
independent (a Kalman update) double-counts it and turns over-confident after a few rounds around a
graph's cycle. Covariance intersection (Julier & Uhlmann 1997) is consistent for *any*
cross-correlation: with ``P_a >= cov(e_a)`` and ``R >= cov(e_b)``,

    P_f^-1 = w P_a^-1 + (1 - w) H^T R^-1 H,      x_f = P_f (w P_a^-1 x_a + (1 - w) H^T R^-1 z)

bounds the fused error's covariance for every ``w`` in [0, 1]. ``H`` selects the components the
neighbour sent (``[p, v, u]`` inside the env, ``[p, v]`` over a policy's message channel), so the
rest of the state follows through its correlation with them. ``w`` maximises ``det(P_f^-1)`` (the
information's volume, a concave function of ``w``). With ``lambda_i`` the eigenvalues of
``R^-1 H P H^T`` (the neighbour's precision measured in the own covariance's units),

    log det(P_f^-1) = log det(P^-1) + (n - k) log w + sum_i log(w + (1 - w) lambda_i),

so one ``k x k`` eigendecomposition turns the search into a scalar root of the derivative
(bisection). The fused estimate is computed in the
equivalent update form, a Kalman update with the covariances scaled to ``P_a / w`` and ``R / (1 - w)``,
so no covariance is inverted. Information-weighted consensus would be less conservative, but
assumes every chaser runs the same synchronous iterations over a reliable graph; the env's links
lose, delay and drop packets.
"""

from __future__ import annotations

import numpy as np

from ..compiled import inline, kernel
from ..scenarios.config import ESTIMATE_MESSAGE_DIM
from ..sim.observations import ACCEL_SCALE, POSITION_SCALE, SPEED_SCALE

#: Bisection steps on the weight's optimality condition (each halves the interval: 1e-12 after 40).
WEIGHT_ITERATIONS = 40
#: Interval the weight is searched in: a weight of exactly 0 would discard the own estimate's
#: information about the unsent components.
WEIGHT_BOUNDS = (1e-3, 1.0)


def _information_slope(w: np.ndarray, unsent: int, eigenvalues: np.ndarray) -> np.ndarray:
    """``d/dw log det(w P^-1 + (1 - w) H^T R^-1 H)`` ``(M,)`` at weights ``w`` ``(M,)``, decreasing in
    ``w``; summed over the eigenvalues in order, as the compiled body does."""
    slope = unsent / w
    for i in range(eigenvalues.shape[-1]):
        slope = slope + (1.0 - eigenvalues[:, i]) / (w + (1.0 - w) * eigenvalues[:, i])
    return slope


def _weights_reference(eigenvalues: np.ndarray, unsent: int, out: np.ndarray) -> None:
    lo = np.full(out.shape, WEIGHT_BOUNDS[0])
    hi = np.full(out.shape, WEIGHT_BOUNDS[1])
    rising_at_lo = _information_slope(lo, unsent, eigenvalues) > 0
    rising_at_hi = _information_slope(hi, unsent, eigenvalues) > 0
    for _ in range(WEIGHT_ITERATIONS):
        mid = 0.5 * (lo + hi)
        rising = _information_slope(mid, unsent, eigenvalues) > 0
        lo = np.where(rising, mid, lo)
        hi = np.where(rising, hi, mid)
    out[:] = np.where(rising_at_hi, WEIGHT_BOUNDS[1], np.where(rising_at_lo, 0.5 * (lo + hi), WEIGHT_BOUNDS[0]))


@inline
def _slope(w: float, unsent: int, eigenvalues: np.ndarray) -> float:
    slope = unsent / w
    for i in range(eigenvalues.shape[0]):
        slope += (1.0 - eigenvalues[i]) / (w + (1.0 - w) * eigenvalues[i])
    return slope


@kernel(_weights_reference)
def weights(eigenvalues: np.ndarray, unsent: int, out: np.ndarray) -> None:
    """Intersection weights ``out`` ``(M,)`` from the eigenvalues ``(M, k)`` of ``R^-1 H P H^T`` and the
    number of components the neighbour did not send (module docs): the root of the information's
    slope, bisected :data:`WEIGHT_ITERATIONS` times in :data:`WEIGHT_BOUNDS`, or the end of the
    interval where the slope keeps its sign."""
    w_lo, w_hi = WEIGHT_BOUNDS
    for m in range(out.shape[0]):
        lam = eigenvalues[m]
        if _slope(w_hi, unsent, lam) > 0:
            out[m] = w_hi
        elif _slope(w_lo, unsent, lam) <= 0:
            out[m] = w_lo
        else:
            lo, hi = w_lo, w_hi
            for _ in range(WEIGHT_ITERATIONS):
                mid = 0.5 * (lo + hi)
                if _slope(mid, unsent, lam) > 0:
                    lo = mid
                else:
                    hi = mid
            out[m] = 0.5 * (lo + hi)


def intersection_weight(P: np.ndarray, H: np.ndarray, R: np.ndarray) -> np.ndarray:
    """The weight ``w`` ``(...)`` maximising ``log det(w P^-1 + (1 - w) H^T R^-1 H)`` over
    :data:`WEIGHT_BOUNDS` (:func:`weights` of the eigenvalues of ``R^-1 H P H^T``)."""
    H = np.broadcast_to(H, P.shape[:-2] + H.shape[-2:])
    projected = H @ P @ np.swapaxes(H, -1, -2)
    whitening = np.linalg.inv(np.linalg.cholesky(R))
    eigenvalues = np.linalg.eigvalsh(whitening @ projected @ np.swapaxes(whitening, -1, -2))
    out = np.empty(P.shape[:-2])
    weights(np.ascontiguousarray(eigenvalues.reshape(-1, H.shape[-2])), P.shape[-1] - H.shape[-2], out.reshape(-1))
    return out


def intersect(state: np.ndarray, covariance: np.ndarray, estimate: np.ndarray,
              estimate_covariance: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Covariance intersection of ``(x, P)`` ``(..., n)``, ``(..., n, n)`` with a neighbour's estimate
    ``z`` ``(..., k)`` of the first ``k`` components (covariance ``R`` ``(..., k, k)``). Returns
    ``(x_f, P_f, G)``, with ``G = I - K H`` ``(..., n, n)`` the map of the own error into the fused one
    (for the states kept alongside, e.g. the tracker's cross-covariances)."""
    x = np.asarray(state, dtype=float)
    P = np.asarray(covariance, dtype=float)
    z = np.asarray(estimate, dtype=float)
    R = np.asarray(estimate_covariance, dtype=float)
    n, k = x.shape[-1], z.shape[-1]
    H = np.eye(k, n)
    w = intersection_weight(P, H, R)[..., None, None]
    Pa, Rb = P / w, R / np.maximum(1.0 - w, 1e-12)
    S = Pa[..., :k, :k] + Rb
    K = np.swapaxes(np.linalg.solve(S, Pa[..., :k, :]), -1, -2)  # Pa H^T S^-1
    x_f = x + np.einsum("...ij,...j->...i", K, z - x[..., :k])
    G = np.eye(n) - K @ H
    # Joseph form: a covariance even when a weight near 0 or 1 scales one side by 1e3 or more
    P_f = G @ Pa @ np.swapaxes(G, -1, -2) + K @ Rb @ np.swapaxes(K, -1, -2)
    return x_f, 0.5 * (P_f + np.swapaxes(P_f, -1, -2)), G


#: A target estimate over a policy's message channel (``measurement`` mode), ESTIMATE_MESSAGE_DIM
#: components: the track's ``[p, v, u]`` (9, scaled by :data:`MESSAGE_MEAN_SCALE`) and the Cholesky
#: factor of its covariance (45, row by row, each row scaled by its state's unit,
#: :data:`MESSAGE_SPREAD_SCALE`). Absolute, not relative to the sender: a neighbour slot's position
#: is a later reading than the message's.
MESSAGE_MEAN_SCALE = np.array([1e4] * 3 + [100.0] * 3 + [100.0, 10.0, 10.0])
MESSAGE_SPREAD_SCALE = np.array([POSITION_SCALE] * 3 + [SPEED_SCALE] * 3 + [SPEED_SCALE, ACCEL_SCALE, ACCEL_SCALE])
_LOWER = np.tril_indices(9)
_FACTOR_DIAGONAL = np.flatnonzero(_LOWER[0] == _LOWER[1])


def encode_estimate(mean: np.ndarray, covariance: np.ndarray, held: np.ndarray) -> np.ndarray:
    """Messages ``(..., ESTIMATE_MESSAGE_DIM)`` of track estimates ``[p, v, u]`` ``(..., 9)`` with
    covariances ``(..., 9, 9)``; all zeros where not ``held``."""
    P = np.asarray(covariance, dtype=float)
    # a hair of extra variance (conservative) so that rounding never denies a definite covariance its factor
    P = 0.5 * (P + np.swapaxes(P, -1, -2)) + 1e-9 * np.mean(np.abs(np.diagonal(P, axis1=-2, axis2=-1)), axis=-1)[
        ..., None, None] * np.eye(9)
    held = held & (np.linalg.eigvalsh(P)[..., 0] > 0)
    L = np.linalg.cholesky(np.where(held[..., None, None], P, np.eye(9))) / MESSAGE_SPREAD_SCALE[:, None]
    out = np.concatenate((np.asarray(mean, dtype=float) / MESSAGE_MEAN_SCALE, L[..., _LOWER[0], _LOWER[1]]), axis=-1)
    return np.where(held[..., None], np.clip(out, -1.0, 1.0), 0.0)


def decode_estimate(message: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Inverse of :func:`encode_estimate`: means ``(..., 9)``, covariances ``(..., 9, 9)`` and which
    messages hold an estimate (a positive-definite factor; a message that saturated the channel's
    [-1, 1] range is dropped, its value no longer being what was sent)."""
    msg = np.asarray(message, dtype=float)[..., :ESTIMATE_MESSAGE_DIM]
    factor = msg[..., 9:]
    held = np.all(np.abs(msg) < 1.0, axis=-1) & np.all(factor[..., _FACTOR_DIAGONAL] > 0, axis=-1)
    L = np.zeros(msg.shape[:-1] + (9, 9))
    L[..., _LOWER[0], _LOWER[1]] = factor
    L = L * MESSAGE_SPREAD_SCALE[:, None]
    cov = np.where(held[..., None, None], L @ np.swapaxes(L, -1, -2), np.eye(9))
    return msg[..., :9] * MESSAGE_MEAN_SCALE, cov, held
