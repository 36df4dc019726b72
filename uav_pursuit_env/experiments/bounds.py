"""The posterior Cramér-Rao bound of a dissertation case's target estimate, from its true trajectories.

:func:`target_bound` evaluates :func:`~uav_pursuit_env.estimation.pcrb.posterior_crb` under the
case's own models (docs/dissertation.md#pcrb): the target's Eq. 2.6 with its input program and the
truth's process noise; the seeker's Eq. 2.9 with white, colored (three shaping states, Section 3.3)
or range-dependent noise (Section 3.4, with the information in the variance's dependence on the
range); for an onboard seeker the chaser estimated jointly (Eq. 2.1 and its GPS+IMU, Eq. 2.10), since
the seeker measures the target relative to it. Transitions and discrete process noise are Van
Loan's exact ones for the Jacobian frozen at the true state of each period.
"""

from __future__ import annotations

import numpy as np

from ..estimation.discrete import van_loan
from ..estimation.models import VehicleProcessModel
from ..estimation.pcrb import posterior_crb
from ..scenarios import EstimatorPrior
from ..scenarios.config import Scenario
from ..sim.sensors import NoiseKind, SeekerMode, seeker_jacobian
from ..sim.state import STATE_DIM
from ..sim.topology import TopologySchedule

#: White floor of purely colored seeker noise in the bound, relative to its variance: the truth has
#: no white part, which makes the measurement singular (the bound is insensitive to it below 1e-4).
COLORED_WHITE_FLOOR = 1e-6


def _layout(scenario: Scenario) -> tuple[int, int | None, int | None]:
    """State size and the offsets of the shaping states and of the chaser (None if absent)."""
    n, shaping, chaser = STATE_DIM, None, None
    if scenario.noise.seeker is NoiseKind.COLORED:
        shaping, n = n, n + 3
    if scenario.seeker is SeekerMode.ONBOARD:
        if scenario.n_chasers != 1 or scenario.noise.gps is not NoiseKind.WHITE:
            raise ValueError("the bound with an onboard seeker is implemented for one chaser with white GPS+IMU noise")
        chaser, n = n, n + STATE_DIM
    return n, shaping, chaser


def _dynamics(scenario: Scenario, target: np.ndarray, chasers: np.ndarray, t: np.ndarray,
              layout: tuple[int, int | None, int | None]) -> tuple[np.ndarray, np.ndarray]:
    """Jacobians ``(T, R, n, n)`` and continuous ``G Q G^T`` ``(T, R, n, n)`` at the true states."""
    sc = scenario
    n, shaping, chaser = layout
    R, T = target.shape[0], target.shape[1] - 1
    x = np.moveaxis(target[:, :T], 1, 0)  # (T, R, 6)
    width = sc.target_program.state_size(sc.max_steps * sc.dt)
    command = np.stack([sc.target_program.command(np.zeros((R, width)),
                                                   np.full(R, t[k]), x[k], np.moveaxis(chasers, 1, 0)[k])
                        for k in range(T)])
    q = np.asarray(sc.noise.process_variance)
    F = np.zeros((T, R, n, n))
    G = np.zeros((T, R, n, n))
    F[..., :STATE_DIM, :STATE_DIM] = sc.target.jacobian(x, command)
    G[..., 3:6, 3:6] = np.diag(q)
    if shaping is not None:
        b, var = np.asarray(sc.noise.seeker_bandwidth), np.asarray(sc.noise.seeker_variance)
        F[..., shaping:shaping + 3, shaping:shaping + 3] = np.diag(-b)
        G[..., shaping:shaping + 3, shaping:shaping + 3] = np.diag(2.0 * b * var)
    if chaser is not None:
        own = VehicleProcessModel(vehicle=sc.chaser, process_noise=tuple(q), relative_course=True)
        c = np.moveaxis(chasers[:, :T, 0], 1, 0)
        F[..., chaser:, chaser:] = own.jacobian(c, np.zeros(c.shape[:-1] + (3,)))
        G[..., chaser + 3:, chaser + 3:] = np.diag(q)
    return F, G


def _information(scenario: Scenario, target: np.ndarray, chasers: np.ndarray, t: np.ndarray,
                 layout: tuple[int, int | None, int | None]) -> np.ndarray:
    """Measurement Fisher information ``(T + 1, R, n, n)`` at the true states."""
    sc = scenario
    n, shaping, chaser = layout
    R, K = target.shape[:2]
    schedule = TopologySchedule(sc.topology, R)
    pinned = np.stack([schedule.at(np.full(R, tk))[1] > 0 for tk in t]).sum(axis=-1)  # (K, R) readings
    x = np.moveaxis(target, 1, 0)
    sensor = np.moveaxis(chasers[:, :, 0, :3], 1, 0) if chaser is not None else np.asarray(sc.seeker_site)
    los = x[..., :3] - sensor
    Hp = seeker_jacobian(los)
    H = np.zeros((K, R, 3, n))
    H[..., :3] = Hp
    if chaser is not None:
        H[..., chaser:chaser + 3] = -Hp
    noise = sc.noise
    extra = np.zeros((K, R, n, n))
    if noise.seeker is NoiseKind.RANGE:
        rng = np.linalg.norm(los, axis=-1)
        variance = sc.make_seeker().noise.variance(rng)
        a0, a1, a2 = noise.range_coefficients[:3]
        s2 = a2 * (rng - a1) ** 2 + a0
        # every component's variance is proportional to s2(r): (1/2) sum_i (d var_i / var_i)^2 = (3/2) (s2'/s2)^2
        grad = np.zeros((K, R, n))
        grad[..., :3] = los / np.maximum(rng, 1e-9)[..., None]
        if chaser is not None:
            grad[..., chaser:chaser + 3] = -grad[..., :3]
        weight = 1.5 * (2.0 * a2 * (rng - a1) / s2) ** 2
        extra = weight[..., None, None] * grad[..., :, None] * grad[..., None, :]
    elif noise.seeker is NoiseKind.COLORED:
        variance = np.broadcast_to(COLORED_WHITE_FLOOR * np.asarray(noise.seeker_variance), (K, R, 3))
        H[..., shaping:shaping + 3] = np.eye(3)
    else:
        variance = np.broadcast_to(np.asarray(noise.seeker_variance), (K, R, 3))
    info = (np.swapaxes(H, -1, -2) / variance[..., None, :]) @ H + extra
    info = info * pinned[..., None, None]
    if chaser is not None:  # GPS+IMU on the chaser, every period
        info[..., chaser:, chaser:] += np.diag(1.0 / np.asarray(noise.gps_variance))
    return info


def target_bound(scenario: Scenario, target: np.ndarray, chasers: np.ndarray, prior: EstimatorPrior,
                 pooled: bool = False) -> np.ndarray:
    """The bound on the target's vehicle state ``(T + 1, 6, 6)`` (``[p, v_g, gamma, chi]``) from the
    true trajectories ``target`` ``(R, T + 1, 6)`` and ``chasers`` ``(R, T + 1, N, 6)`` of ``R`` Monte
    Carlo runs of ``scenario``, whose filters start from ``prior``; ``pooled`` as in
    :func:`~uav_pursuit_env.estimation.pcrb.posterior_crb` (default: along each true trajectory)."""
    target, chasers = np.asarray(target, dtype=float), np.asarray(chasers, dtype=float)
    if target.ndim != 3 or target.shape[1] < 2:
        raise ValueError(f"target must be (R, T + 1, 6) with a horizon T >= 1, got shape {target.shape}")
    layout = _layout(scenario)
    n, shaping, chaser = layout
    t = np.arange(target.shape[1]) * scenario.dt
    F, G = _dynamics(scenario, target, chasers, t, layout)
    phi, qd = van_loan(F, G, scenario.dt)
    J0 = np.zeros((n, n))
    J0[:STATE_DIM, :STATE_DIM] = np.linalg.inv(prior.target_covariance)
    if shaping is not None:
        J0[shaping:shaping + 3, shaping:shaping + 3] = np.diag(1.0 / np.asarray(scenario.noise.seeker_variance))
    if chaser is not None:
        J0[chaser:, chaser:] = np.linalg.inv(prior.own_covariance)
    bounds = posterior_crb(phi, qd, _information(scenario, target, chasers, t, layout), J0, pooled)
    return bounds[:, :STATE_DIM, :STATE_DIM]
