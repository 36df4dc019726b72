"""An analytic count of the target tracker's floating-point work per chaser-step (estimate mode).

``benchmarks/throughput.py`` sets it beside the measured estimate-mode rate and one core's DGEMM rate,
so the distance of the step from its arithmetic floor is printed in the same run. The count follows
the compiled kernels' loops and the NumPy update's products, in Golub and Van Loan's convention (one
flop per floating-point operation: a ``(a x b)(b x c)`` product is ``2abc``, a Cholesky factor
``n^3 / 3``, an LU factor ``2 n^3 / 3``, a triangular solve with ``r`` right-hand sides ``n^2 r``,
symmetric eigenvalues ``4 n^3 / 3``); a square root or a division is one flop. It leaves out the
rare branches (the input's restart at a redraw, the eigenvalue square root of a semi-definite
covariance) and the NumPy glue's copies, masks and indexing, which move data but do no arithmetic.

Per track of ``n`` states (``K = 9`` kinematic ones and the shaping states) and per period:

- **predict** (:func:`~uav_pursuit_env.estimation.track_kernels.track_propagate`): the unscented
  step of the kinematic block (a Cholesky factor, ``2K`` sigma points through one RK4 step each,
  their mean and covariances, ``phi`` by an LU solve), Simpson's ``Q_d`` (two ``SERIES_ORDER``-term
  series of ``F dt`` and two ``M Q M^T``), ``phi P phi^T`` for the shaping block and, onboard,
  the cross-covariance ``phi C Phi_own^T``;
- **update** (:meth:`~uav_pursuit_env.estimation.tracker.TargetTracker.update`), for a chaser that
  took a reading: the converted measurement's covariance, ``S``, the Joseph form and, onboard, the
  consider states' terms;
- **fusion** (:func:`~uav_pursuit_env.estimation.fusion.intersect_rows`), per estimate heard: the
  intersection's whitening, the eigenvalues its weight is found from, the gain by an LU solve and
  the explicit Joseph form, then (onboard) ``G C``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from uav_pursuit_env.estimation.discrete import SERIES_ORDER
from uav_pursuit_env.estimation.fusion import WEIGHT_ITERATIONS
from uav_pursuit_env.sim.target_estimate import TRACK_DIM

#: Flops of one evaluation of the tracker's right-hand side (``track_kernels._rhs``): the flight frame
#: (speed, horizontal speed, the three unit vectors: 24) and the acceleration and input rates (28).
RHS_FLOPS = 52
#: Flops of ``track_kernels._jacobian_noise`` (the frame, dt/dv, dn/dv, de/dv, ``F`` and ``Q``), about.
JACOBIAN_NOISE_FLOPS = 300
#: Flops of the converted measurement's covariance (``J R J^T`` and its leak term) and the reading's
#: conversion to a line of sight, about.
CONVERTED_READING_FLOPS = 200


def matmul(a: int, b: int, c: int) -> int:
    """Flops of an ``(a x b)`` by ``(b x c)`` product."""
    return 2 * a * b * c


def predict_flops(n: int, own: int) -> int:
    """One track's period (``n`` states, ``own`` consider states: 0 without the cross-covariance)."""
    K, s = TRACK_DIM, n - TRACK_DIM
    rk4 = 4 * RHS_FLOPS + 16 * K  # four stages, their intermediate states and the weighted sum
    unscented = (K**3 // 3 + 4 * K * K + 2 * K * rk4 + 2 * K * K + K  # factor, sigma points, RK4, mean
                 + 2 * K * K * (1 + 7 * K) + 2 * K * K  # P_yy and P_xy, normalised
                 + 2 * K**3 // 3 + 2 * K**3)  # phi^T = P^-1 P_xy (LU, then two triangular solves)
    series = SERIES_ORDER * (matmul(K, K, K) + 3 * K * K)
    simpson = JACOBIAN_NOISE_FLOPS + 2 * series + 2 * (2 * matmul(K, K, K) + 2 * K * K) + 2 * K * K
    covariance = matmul(n, n, n) + (n * n - K * K) * (2 * n + 1) + 2 * n * n + n + s
    cross = matmul(n, n, own) + matmul(n, own, own) if own else 0
    return unscented + simpson + covariance + cross


def update_flops(n: int, own: int) -> int:
    """One track's converted-measurement update (a 3-vector reading), Schmidt-Kalman where ``own``."""
    m = 3
    innovation = matmul(m, n, n) + matmul(m, n, m) + m * m
    if own:
        innovation += (matmul(m, n, own) + matmul(m, m, m) + 3 * m * m + 2 * matmul(m, m, m)
                       + matmul(m, m, n) + m * n)
    solve = 2 * m**3 // 3 + 2 * m * m  # the NIS: S^-1 y
    gain = 2 * m**3 // 3 + 2 * m * m * n + matmul(n, m, 1) + n  # K = M^T S^-1, x + K y
    joseph = (matmul(n, m, n) + n * n + 2 * matmul(n, n, n)  # A = I - K H, A P A^T
              + matmul(n, m, m) + matmul(n, m, n) + n * n)  # + K R K^T
    consider = 0
    if own:
        consider = (matmul(n, m, m) + matmul(n, n, m) + matmul(n, m, n)  # K Hp, A C_p (K Hp)^T
                    + matmul(n, m, m) + matmul(n, m, n) + 3 * n * n  # K Hp Po (K Hp)^T, the sums
                    + matmul(m, m, own) + m * own + matmul(n, m, own) + n * own)  # C - K (H C - Hp Po)
    return CONVERTED_READING_FLOPS + innovation + 2 * m * m + solve + gain + joseph + consider + 2 * n * n


def fusion_flops(n: int, k: int, own: int) -> int:
    """One covariance intersection of a track (``n`` states) with a heard estimate of ``k`` of them."""
    whiten = k**3 // 3 + k**3 + k * k + 2 * matmul(k, k, k)  # Cholesky, its inverse, W P W^T
    weight = 4 * k**3 // 3 + (2 + WEIGHT_ITERATIONS) * (6 * k + 1)  # eigenvalues, bisection on the slope
    gain = n * n + 2 * k * k + 2 * k**3 // 3 + 2 * k * k * n + n * (2 * k + 1) + n * n
    joseph = matmul(n, n, n) + n * (n + 1) // 2 * (2 * n + 4 * k * k)  # G Pa, then G Pa G^T + K R K^T by entry
    return whiten + weight + gain + joseph + (matmul(n, n, own) if own else 0)


@dataclass(frozen=True)
class TrackerFlops:
    """The analytic count for one scenario: per track (``predict``, ``update``, ``fusion`` per heard
    estimate) and per chaser-step on average over the team (``per_chaser_step``)."""

    predict: int
    update: int
    fusion: int
    measuring: float  # share of the chasers that take a seeker reading each period
    heard: float  # estimates a chaser fuses per period, on average
    per_chaser_step: float


def tracker_flops(world: Any) -> TrackerFlops:
    """The count for an estimate-mode :class:`~uav_pursuit_env.world.pursuit_world.PursuitWorld`, from its
    tracker's dimensions and the graph in force at the start (who measures: the pinned chasers; who
    fuses what: the heard links)."""
    tracker = world.filters.target
    n = tracker.dim
    own = 0 if tracker.cross is None else tracker.cross.shape[-1]
    k = tracker.shared[0].shape[-1]
    adjacency, pinning = world.topology_at(world.time)
    measuring = float(np.mean(pinning[0] > 0))
    heard = float(np.mean(np.sum(adjacency[0] > 0, axis=-1))) if world.fusing else 0.0
    parts = predict_flops(n, own), update_flops(n, own), fusion_flops(n, k, own)
    per_step = parts[0] + measuring * parts[1] + heard * parts[2]
    return TrackerFlops(*parts, measuring=measuring, heard=heard, per_chaser_step=per_step)
