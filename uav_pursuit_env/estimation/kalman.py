"""The Kalman measurement update (docs/dissertation.md#kalman-gain), written once for every filter:
the own-state EKF (:mod:`.ekf`), the Cartesian target tracker (:mod:`.tracker`) and covariance
intersection (:mod:`.fusion`, a Kalman update with scaled covariances).

Given the innovation ``y``, its covariance ``S`` and ``M = cov(x, y)^T`` (``H P`` for a plain
update), the gain is ``K = M^T S^-1`` from a solve (no inverse), the state ``x + K y`` and the
covariance the Joseph form ``(I - K H) P (I - K H)^T + K R K^T`` -- symmetric and positive
definite for any gain, equal to ``(I - K H) P`` for the optimal one, and still a covariance where
``R`` is tiny or, in the intersection, one side is scaled by a weight near 0 or 1.

* :func:`kalman_update` -- NumPy, any leading batch axes: the filters' NumPy paths and the
  compiled kernels' references.
* :func:`joseph_update` -- the covariance part for one filter inside a compiled kernel (the EKF's
  :data:`~.ekf.ekf_update`), in an exactly equal factored form.

Each caller forms ``S`` and ``M`` itself: the EKF from ``H``, the tracker with its consider states
(docs/dissertation.md#consider-states), the intersection by slicing its ``P / w``; the order in which
they are formed is part of each filter's rounding, which the regression traces pin.

The intersection's kernel (:data:`~.fusion.intersect_rows`) keeps its own compiled Joseph loop, the
explicit ``G (P / w) G^T + K (R / (1 - w)) K^T``: :func:`joseph_update`'s factored form is the
same matrix but rounds differently, and the compiled fusion's last bits are pinned by the traces.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from ..compiled import OPTIONS
from .linalg import minus_product


class KalmanStep(NamedTuple):
    """What :func:`kalman_update` returns."""

    state: np.ndarray  # (..., n)  x + K y
    joseph: np.ndarray  # (..., n, n)  (I - K H) P (I - K H)^T + K R K^T, not yet symmetrised
    gain: np.ndarray  # (..., n, m)  K = M^T S^-1
    transition: np.ndarray  # (..., n, n)  I - K H: the prior error's map into the posterior's


def kalman_update(state: np.ndarray, covariance: np.ndarray, innovation: np.ndarray, H: np.ndarray,
                  R: np.ndarray, S: np.ndarray, M: np.ndarray) -> KalmanStep:
    """One Joseph-form update of estimates ``state`` ``(..., n)``, ``covariance`` ``(..., n, n)`` with
    the innovation ``(..., m)``, measurement rows ``H`` ``(..., m, n)``, noise ``R`` ``(..., m, m)``,
    innovation covariance ``S`` ``(..., m, m)`` (symmetric) and ``M = cov(x, y)^T`` ``(..., m, n)``.

    The Joseph covariance comes back unsymmetrised: a filter with consider states adds their terms
    first (:meth:`~.tracker.TargetTracker.update`); the others apply :func:`~.linalg.symmetrize`."""
    K = np.swapaxes(np.linalg.solve(S, M), -1, -2)  # M^T S^-1 (S symmetric)
    x_new = state + np.einsum("...ij,...j->...i", K, innovation)
    A = np.eye(state.shape[-1]) - K @ H
    joseph = A @ covariance @ np.swapaxes(A, -1, -2) + K @ R @ np.swapaxes(K, -1, -2)
    return KalmanStep(x_new, joseph, K, A)


@njit(fastmath={"contract"}, **OPTIONS)
def joseph_update(P: np.ndarray, K: np.ndarray, K_t: np.ndarray, H: np.ndarray, HP: np.ndarray, R: np.ndarray,
                  GP: np.ndarray, W: np.ndarray, out: np.ndarray) -> None:
    """The Joseph-form covariance of :func:`kalman_update` for one filter in a compiled kernel,
    ``out = sym((I - K H) P (I - K H)^T + K R K^T)``, for any gain ``K`` ``(n, m)`` (not only the
    optimal one), given ``K_t = K^T`` and ``HP = H P``.

    Evaluated in the exactly equal factored form ``G P - (G P H^T - K R) K^T`` with ``G P = P - K (H P)``
    (``R`` symmetric), which never forms ``I - K H`` and skips the zeros of ``H``: three products of
    ``n x n x m`` or less instead of NumPy's four ``n x n x n`` ones. The result differs from NumPy's
    only by rounding (within 1e-12, ``tests/test_kernels.py``)."""
    n, m = K.shape
    minus_product(P, K, HP, GP)
    for i in range(n):
        for q in range(m):
            acc = 0.0
            for j in range(n):
                h = H[q, j]
                if h != 0.0:
                    acc += GP[i, j] * h
            for l in range(m):
                acc -= K[i, l] * R[l, q]
            W[i, q] = acc
    minus_product(GP, W, K_t, out)
    for i in range(n):
        for j in range(i + 1, n):
            a = 0.5 * (out[i, j] + out[j, i])
            out[i, j] = a
            out[j, i] = a
