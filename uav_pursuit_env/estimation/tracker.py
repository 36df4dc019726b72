"""The package's default target estimator: a Cartesian target filter per chaser (docs/dissertation.md#cartesian-target).

:class:`TargetTracker` holds ``(B, N)`` filters of the target, each with the state ``[p, v, u]``
of :class:`~.models.ManeuveringTargetModel` (Eq. 2.6 in Cartesian velocity, the input ``u`` as
states with the prior of the program's :class:`~uav_pursuit_env.sim.targets.ManeuverStatistics`),
plus three shaping-filter states for colored seeker noise (Section 3.3). It replaces the
dissertation's filter (Eq. 3.16, kept as ``target_filter="literal"``) where that one is not
consistent (docs/results_thesis/results.md):

* **propagation in discrete time** (:func:`~.discrete.discrete_predict`); where the program
  redraws its input (``ManeuverStatistics.segment``), the input estimate restarts from its prior;
* **converted measurements** -- the seeker's ``(r, az, el)`` turned into the line of sight
  ``g(z) = r [cos el cos az, cos el sin az, sin el]`` with covariance ``J R J^T``, ``J = dg/dz`` at the
  reading (docs/dissertation.md#converted-measurement): a measurement linear in the target
  position, whose covariance stays right from a metre to hundreds (the angle rows of Eq. 2.9's
  Jacobian grow like 1/r; ``g`` has no such rows). ``R`` of the range-dependent seeker (Section 3.4)
  is taken at the predicted range;
* **the chaser's navigation error as consider states** (Schmidt-Kalman) -- an onboard seeker
  measures ``p_target - p_chaser``, and the chaser's position estimate errs slowly (its own filter's
  error, correlated over seconds). The tracker keeps the cross-covariance ``C = E[e_target
  e_own^T]`` with the own filter's whole error, moved by the own filter's transition ``Phi_own``
  (:meth:`predict`) and gain (:meth:`own_updated`): the seeker update then accounts for the own
  error exactly without changing the own filter (docs/dissertation.md#consider-states);
* **initialisation from the first reading** -- position ``p_sensor + g(z)`` with covariance
  ``J R J^T`` (+ the own position's), velocity the chaser's own with :data:`VELOCITY_PRIOR_STD`.

Everything is batched over ``(B, N)``; filters that have not started hold zeros.
"""

from __future__ import annotations

import numpy as np

from ..scenarios.config import Scenario
from ..sim.dynamics import Model
from ..sim.sensors import NoiseKind, RANGE, SeekerMode, seeker_h, seeker_h_inverse
from ..sim.state import kinematic_jacobian, velocity
from ..sim.target_estimate import TRACK_DIM, TRACK_INPUT, TRACK_POSITION, TRACK_VELOCITY
from .discrete import unscented_transition
from .fusion import intersect
from .kalman import kalman_update
from .linalg import symmetrize
from .models import ManeuveringTargetModel
from .track_kernels import model_params, track_propagate

#: Floors of the target model's process-noise densities on ``(v, gamma, chi)`` where the truth has
#: none (integration differences; docs/estimation.md#tuning: ten times larger left the default
#: task's tracker under-confident, median NEES 5.2 of 6).
TARGET_PROCESS_FLOOR = (1e-4, 1e-6, 1e-6)
#: Per-axis prior standard deviation (m/s) of a track's velocity started from one reading.
VELOCITY_PRIOR_STD = 8.0
#: White part of colored seeker noise the filter assumes, relative to the colored variance: the
#: truth's colored noise has none, but ``H_a = [H, J]`` needs ``R > 0`` (docs/dissertation.md#colored-noise).
COLORED_WHITE_FLOOR = 1e-4
#: An empty ``(0, 0, 0)`` array: no consider states for :func:`~.track_kernels.track_propagate`.
_NONE3 = np.zeros((0, 0, 0))


def converted_measurement(seeker: np.ndarray, angle_range: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Line of sight ``g(z)`` ``(..., 3)`` of seeker readings ``z = (r, az, el)`` ``(..., 3)`` and
    ``J = dg/dz`` ``(..., 3, 3)`` at the readings (docs/dissertation.md#converted-measurement).

    The angle columns of ``J`` are ``r`` times the direction's derivatives; ``angle_range`` ``(...)``
    replaces the measured ``r`` there (default: the reading's): at close range the reading's range
    can be far from the true one (``sigma_r`` of a metre at a metre), and the cross-range noise is
    ``r_true sigma_angle``, not ``r_measured sigma_angle``."""
    z = np.asarray(seeker, dtype=float)
    az, el = z[..., 1], z[..., 2]
    r = z[..., 0] if angle_range is None else np.asarray(angle_range, dtype=float)
    ce, se, ca, sa = np.cos(el), np.sin(el), np.cos(az), np.sin(az)
    J = np.zeros(z.shape[:-1] + (3, 3))
    J[..., 0, 0], J[..., 0, 1], J[..., 0, 2] = ce * ca, -r * ce * sa, -r * se * ca
    J[..., 1, 0], J[..., 1, 1], J[..., 1, 2] = ce * sa, r * ce * ca, -r * se * sa
    J[..., 2, 0], J[..., 2, 2] = se, r * ce
    return seeker_h_inverse(z), J


def _angle_moments(mean: np.ndarray, var: np.ndarray) -> tuple[np.ndarray, ...]:
    """``E[cos], E[sin], E[cos^2], E[sin^2], E[sin cos]`` of Gaussian angles."""
    d1, d2 = np.exp(-0.5 * var), np.exp(-2.0 * var)
    c2 = np.cos(2.0 * mean) * d2
    return np.cos(mean) * d1, np.sin(mean) * d1, 0.5 * (1 + c2), 0.5 * (1 - c2), 0.5 * np.sin(2.0 * mean) * d2


def cartesian_prior(mean: np.ndarray, covariance: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The ``[p, v]`` mean ``(..., 6)`` and covariance ``(..., 6, 6)`` of a Gaussian prior on the
    vehicle state ``[p, v_g, gamma, chi]`` (``mean (..., 6|9)``, ``covariance (6|9, 6|9)``; an input
    part is dropped): the exact moments of ``v = v_g [cos gamma cos chi, cos gamma sin chi,
    sin gamma]`` for independent ``v_g, gamma, chi`` (docs/dissertation.md#cartesian-target), as
    the dissertation's stated priors are diagonal. A prior with correlations is linearised instead."""
    m = np.asarray(mean, dtype=float)[..., :6]
    P = np.asarray(covariance, dtype=float)[..., :6, :6]
    var = np.broadcast_to(np.diagonal(P, axis1=-2, axis2=-1), m.shape)
    if np.any(P - var[..., :, None] * np.eye(6) != 0.0):
        G = kinematic_jacobian(m)
        return np.concatenate((m[..., :3], velocity(m)), axis=-1), G @ P @ np.swapaxes(G, -1, -2)
    speed, speed2 = m[..., 3], m[..., 3] ** 2 + var[..., 3]
    cg, sg, cg2, sg2, sgcg = _angle_moments(m[..., 4], var[..., 4])
    cc, sc, cc2, sc2, sccc = _angle_moments(m[..., 5], var[..., 5])
    ev = np.stack((speed * cg * cc, speed * cg * sc, speed * sg), axis=-1)
    second = np.empty(m.shape[:-1] + (3, 3))
    second[..., 0, 0], second[..., 1, 1], second[..., 2, 2] = speed2 * cg2 * cc2, speed2 * cg2 * sc2, speed2 * sg2
    second[..., 0, 1] = second[..., 1, 0] = speed2 * cg2 * sccc
    second[..., 0, 2] = second[..., 2, 0] = speed2 * sgcg * cc
    second[..., 1, 2] = second[..., 2, 1] = speed2 * sgcg * sc
    cov = np.zeros(m.shape[:-1] + (6, 6))
    cov[..., 0, 0], cov[..., 1, 1], cov[..., 2, 2] = var[..., 0], var[..., 1], var[..., 2]
    cov[..., 3:, 3:] = second - ev[..., :, None] * ev[..., None, :]
    return np.concatenate((m[..., :3], ev), axis=-1), cov


class TargetTracker:
    """Cartesian target filters of ``batch_shape = (B, N)`` chasers of ``scenario`` (module docs).

    ``own_dim``: the own filter's state dimension, whose error the tracker considers when the
    seeker is onboard (ignored for a ground seeker, whose position is known).
    """

    def __init__(self, scenario: Scenario, batch_shape: tuple[int, int], own_dim: int) -> None:
        sc = scenario
        self.scenario = sc
        self.batch_shape = B, N = tuple(batch_shape)
        self.statistics = stats = sc.target_program.maneuver_statistics()
        self.model = self._motion_model()
        self.onboard = sc.seeker is SeekerMode.ONBOARD
        noise = sc.noise
        self.colored = noise.seeker is NoiseKind.COLORED
        self._range_noise = sc.make_seeker().noise if noise.seeker is NoiseKind.RANGE else None
        if self.colored:
            b, var = np.asarray(noise.seeker_bandwidth), np.asarray(noise.seeker_variance)
            self._shaping_phi = np.exp(-b * sc.dt)
            self._shaping_q = var * -np.expm1(-2.0 * b * sc.dt)
            self._shaping_var = var
            self._R = np.diag(COLORED_WHITE_FLOOR * var)
        else:
            self._shaping_phi = self._shaping_q = np.zeros(0)
            self._R = np.diag(noise.seeker_variance)
        self.dim = n = TRACK_DIM + (3 if self.colored else 0)
        self.own_dim = own_dim
        self.state = np.zeros((B, N, n))
        self.covariance = np.broadcast_to(np.eye(n), (B, N, n, n)).copy()
        self.cross = np.zeros((B, N, n, own_dim)) if self.onboard else None
        self.started = np.zeros((B, N), dtype=bool)
        #: Intersections skipped because they could not be computed (:meth:`fuse`), all chasers together.
        self.skipped_fusions = 0
        self._site = np.asarray(sc.seeker_site, dtype=float)
        self._input_var = np.diag(stats.variance)
        self._model_params = model_params(self.model)
        self._prior_mean = np.asarray(stats.mean, dtype=float)
        self._prior_var = np.asarray(stats.variance, dtype=float)

    def _motion_model(self) -> ManeuveringTargetModel:
        sc, stats = self.scenario, self.statistics
        truth = sc.noise.process_variance
        q = tuple(max(t, f) for t, f in zip(truth, TARGET_PROCESS_FLOOR))
        c1 = float(sc.target.gains[0]) if sc.target.model is Model.ACCELERATION else 1.0
        mean = np.nan_to_num(np.asarray(stats.mean), nan=0.0)
        return ManeuveringTargetModel(c1=c1, process_noise=q, input_noise=tuple(stats.input_density),
                                      input_mean=tuple(mean), input_time_constant=stats.time_constant)

    # -- views -------------------------------------------------------------------------------
    def kinematics(self, t: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Estimated target position, velocity and acceleration ``(B, N, 3)`` each (zeros where not
        started); ``t`` is not needed (the input is estimated)."""
        x = self.state
        on = self.started[..., None]
        acc = self.model.acceleration(x[..., :TRACK_DIM])
        return (np.where(on, x[..., TRACK_POSITION], 0.0), np.where(on, x[..., TRACK_VELOCITY], 0.0),
                np.where(on, acc, 0.0))

    @property
    def mean(self) -> np.ndarray:
        """``[p, v]`` ``(B, N, 6)``."""
        return self.state[..., :6]

    @property
    def mean_covariance(self) -> np.ndarray:
        """Covariance ``(B, N, 6, 6)`` of :attr:`mean`."""
        return self.covariance[..., :6, :6]

    def sensor_position(self, own_position: np.ndarray) -> np.ndarray:
        """Where each chaser's seeker sits ``(B, N, 3)``: its estimated position, or the ground site."""
        return own_position if self.onboard else np.broadcast_to(self._site, own_position.shape)

    def _seeker_covariance(self, seeker: np.ndarray, predicted_range: np.ndarray | None) -> np.ndarray:
        """``R`` ``(B, N, 3, 3)`` of the readings: constant, or Section 3.4's at the predicted range."""
        if self._range_noise is None:
            return np.broadcast_to(self._R, seeker.shape[:-1] + (3, 3))
        r = np.abs(seeker[..., RANGE]) if predicted_range is None else predicted_range
        return self._range_noise.variance(r)[..., :, None] * np.eye(3)

    @staticmethod
    def _converted_covariance(R: np.ndarray, predicted: np.ndarray, S_prior: np.ndarray) -> np.ndarray:
        """``J R J^T`` of the converted measurement (docs/dissertation.md#converted-measurement), conditioned
        on the prediction, not on the reading: a covariance oriented along the reading's own line of
        sight correlates with the reading's angle error (the cross-range innovation times the
        covariance's along-range coupling has a sign that never changes) and biases the range short,
        by a fifth of a range sigma at five sigmas of range (Section 3.4's case). So the orientation is
        the predicted line of sight ``u``, and its uncertainty -- the prediction's angular variance
        ``s^2`` per axis -- is averaged in: the range noise leaks across the line of sight as
        ``(sigma_r^2 - r^2 sigma_angle^2) s^2 (I - u u^T)``. The angle columns scale with the range
        the reading's angles are multiplied by, ``r_measured``, whose mean square given the
        prediction is ``r^2 = |predicted|^2 + tr S_prior + sigma_r^2``: the reading's own range would
        correlate the cross-range variance with the reading's range error."""
        range_var, angle_var = R[..., 0, 0], 0.5 * (R[..., 1, 1] + R[..., 2, 2])
        r_pred = np.linalg.norm(predicted, axis=-1)
        u = predicted / np.maximum(r_pred, 1e-9)[..., None]
        total = np.trace(S_prior, axis1=-2, axis2=-1)
        along = np.einsum("...i,...ij,...j->...", u, S_prior, u)
        spread = np.maximum(total - along, 0.0) / (2.0 * np.maximum(r_pred, 1e-9) ** 2)
        r_eff = np.sqrt(r_pred**2 + total + range_var)
        _, J = converted_measurement(np.concatenate((r_eff[..., None], seeker_h(u)[..., 1:]), axis=-1))
        leak = np.maximum(range_var - r_eff**2 * angle_var, 0.0) * spread
        return J @ R @ np.swapaxes(J, -1, -2) + leak[..., None, None] * (np.eye(3) - u[..., :, None] * u[..., None, :])

    # -- lifecycle ---------------------------------------------------------------------------
    def reset(self, idx: np.ndarray) -> None:
        """Forget the tracks of episodes ``idx``."""
        self.started[idx] = False

    def start(self, mask: np.ndarray, seeker: np.ndarray, own_state: np.ndarray, own_covariance: np.ndarray,
              own_velocity: np.ndarray, prior: tuple[np.ndarray, np.ndarray] | None = None,
              speed: np.ndarray | None = None) -> None:
        """Start tracks where ``mask`` ``(B, N)``: from the readings ``(B, N, 3)`` and the chasers' own
        estimates (``own_state`` / ``own_covariance`` of the own filter, ``own_velocity`` ``(B, N, 3)``),
        or from ``prior = (mean (..., 6), covariance (..., 6, 6))`` of ``[p, v]``. ``speed``: the
        prior's speed, where the maneuver statistics leave the speed command to the track (default:
        the speed of the velocity estimate)."""
        if not np.any(mask):
            return
        n = self.dim
        x = np.zeros(self.batch_shape + (n,))
        P = np.zeros(self.batch_shape + (n, n))
        C = None if self.cross is None else np.zeros(self.cross.shape)
        if prior is not None:
            mean, cov = (np.asarray(p, dtype=float) for p in prior)
            x[..., :6] = mean
            P[..., :6, :6] = cov
        else:
            R = self._seeker_covariance(seeker, None)
            los, J = converted_measurement(seeker, np.sqrt(seeker[..., RANGE] ** 2 + R[..., 0, 0]))
            sensor = self.sensor_position(own_state[..., :3])
            x[..., TRACK_POSITION] = sensor + los
            P[..., TRACK_POSITION, TRACK_POSITION] = J @ R @ np.swapaxes(J, -1, -2)
            if self.colored:  # the reading carries the colored noise: p = sensor + g(h + zeta)
                shaping = np.diag(self._shaping_var)
                P[..., TRACK_POSITION, TRACK_POSITION] += J @ shaping @ np.swapaxes(J, -1, -2)
                P[..., TRACK_POSITION, TRACK_DIM:] = -J @ shaping
                P[..., TRACK_DIM:, TRACK_POSITION] = np.swapaxes(P[..., TRACK_POSITION, TRACK_DIM:], -1, -2)
            if self.onboard:  # the position inherits the chaser's navigation error
                P[..., TRACK_POSITION, TRACK_POSITION] += own_covariance[..., :3, :3]
                C[..., TRACK_POSITION, :] = own_covariance[..., :3, :]
            x[..., TRACK_VELOCITY] = own_velocity
            P[..., TRACK_VELOCITY, TRACK_VELOCITY] = VELOCITY_PRIOR_STD**2 * np.eye(3)
        x[..., TRACK_INPUT] = self._input_prior_mean(x[..., TRACK_VELOCITY], speed)
        P[..., TRACK_INPUT, TRACK_INPUT] = self._input_var
        if self.colored:
            P[..., TRACK_DIM:, TRACK_DIM:] = np.diag(self._shaping_var)
        self.state[mask], self.covariance[mask] = x[mask], symmetrize(P)[mask]
        if C is not None:
            self.cross[mask] = C[mask]
        self.started |= mask

    def _input_prior_mean(self, velocity: np.ndarray, speed: np.ndarray | None = None) -> np.ndarray:
        """The input's prior mean ``(..., 3)``; a NaN speed command is the track's speed (or ``speed``)."""
        mean = np.broadcast_to(np.asarray(self.statistics.mean), velocity.shape).copy()
        speed = np.linalg.norm(velocity, axis=-1) if speed is None else np.broadcast_to(speed, mean.shape[:-1])
        mean[..., 0] = np.where(np.isnan(mean[..., 0]), speed, mean[..., 0])
        return mean

    # -- filtering ---------------------------------------------------------------------------
    def predict(self, t: np.ndarray, own_transition: np.ndarray | None) -> None:
        """Propagate the running tracks over the period starting at ``t`` ``(B,)``; ``own_transition``
        ``(B, N, n_own, n_own)``: the own filters' ``Phi`` over the same period (onboard seeker)."""
        active = self.started
        if not active.any():
            return
        dt = self.scenario.dt
        redrawn = active & self.statistics.redrawn(t, dt)[:, None]
        n, rows = self.dim, active.size
        consider = self.cross is not None
        track_propagate(self.state.reshape(rows, n), self.covariance.reshape(rows, n, n), active.reshape(rows),
                        redrawn.reshape(rows), self._model_params, self._prior_mean, self._prior_var,
                        self._shaping_phi, self._shaping_q,
                        self.cross.reshape(rows, n, self.own_dim) if consider else _NONE3,
                        np.ascontiguousarray(own_transition).reshape(rows, self.own_dim, self.own_dim)
                        if consider and own_transition is not None else _NONE3, dt)

    def own_updated(self, gain_transition: np.ndarray, mask: np.ndarray) -> None:
        """The own filters took a measurement with error transition ``A = I - K H`` ``(B, N, n_own,
        n_own)`` where ``mask``: the cross-covariance becomes ``C A^T``."""
        if self.cross is None:
            return
        rows = mask & self.started
        if rows.any():
            self.cross[rows] = self.cross[rows] @ np.swapaxes(gain_transition[rows], -1, -2)

    def own_restarted(self, mask: np.ndarray) -> None:
        """The own filters restarted where ``mask``: their new error is independent of the tracks'."""
        if self.cross is not None:
            self.cross[mask] = 0.0

    def update(self, seeker: np.ndarray, valid: np.ndarray, own_state: np.ndarray, own_covariance: np.ndarray,
               gate: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Fuse the readings ``(B, N, 3)`` where ``valid`` into the running tracks (Schmidt-Kalman with
        the own error as consider states, onboard). ``gate``: reject readings whose normalised
        innovation squared exceeds it. Returns the NIS ``(B, N)`` (NaN where no update) and the
        rejected mask."""
        rows = valid & self.started
        nis = np.full(self.batch_shape, np.nan)
        rejected = np.zeros(self.batch_shape, dtype=bool)
        if not rows.any():
            return nis, rejected
        x, P, z = self.state[rows], self.covariance[rows], seeker[rows]
        C = None if self.cross is None else self.cross[rows]
        Po = None if self.cross is None else own_covariance[rows]
        sensor = self.sensor_position(own_state[rows][..., :3])
        x_new, P_new, C_new, score = self._converted_update(x, P, C, Po, z, sensor)
        accept = np.ones(score.shape, dtype=bool) if gate is None else score <= gate
        keep = ~accept
        x_new[keep], P_new[keep] = x[keep], P[keep]
        self.state[rows], self.covariance[rows] = x_new, P_new
        if C is not None:
            C_new[keep] = C[keep]
            self.cross[rows] = C_new
        nis[rows] = score
        rejected[rows] = keep
        return nis, rejected

    def _linear_update(self, x, P, C, Po, y, H, Rm):
        """Schmidt-Kalman update with innovation ``y``, rows ``H`` on the track and ``-H[:, :3]`` on the
        own position (onboard), measurement noise ``Rm``."""
        M = H @ P
        S = M @ np.swapaxes(H, -1, -2) + Rm
        Hp = H[..., :, :3]
        if C is not None:  # the own position error enters the innovation as -Hp e_own[:3]
            HC = H @ C
            HCp = HC[..., :, :3] @ np.swapaxes(Hp, -1, -2)
            S = S - HCp - np.swapaxes(HCp, -1, -2) + Hp @ Po[..., :3, :3] @ np.swapaxes(Hp, -1, -2)
            M = M - Hp @ np.swapaxes(C[..., :, :3], -1, -2)
        S = symmetrize(S)
        score = np.einsum("...i,...i->...", y, np.linalg.solve(S, y[..., None])[..., 0])
        step = kalman_update(x, P, y, H, Rm, S, M)
        K, P_new, C_new = step.gain, step.joseph, None
        if C is not None:  # the consider states' terms of the Joseph form
            KHp = K @ Hp
            AC = step.transition @ C[..., :, :3] @ np.swapaxes(KHp, -1, -2)
            P_new = P_new + KHp @ Po[..., :3, :3] @ np.swapaxes(KHp, -1, -2) + AC + np.swapaxes(AC, -1, -2)
            C_new = C - K @ (HC - Hp @ Po[..., :3, :])
        return step.state, symmetrize(P_new), C_new, score

    def _converted_update(self, x, P, C, Po, z, sensor):
        relative = x[..., TRACK_POSITION] - sensor
        R = self._seeker_covariance(z, np.linalg.norm(relative, axis=-1))
        k = TRACK_DIM
        H = np.zeros(x.shape[:-1] + (3, self.dim))
        H[..., :, TRACK_POSITION] = np.eye(3)
        if self.colored:  # the reading is h + zeta exactly: linearise at the prediction
            _, J = converted_measurement(seeker_h(relative))
            H[..., :, k:] = J
            y = seeker_h_inverse(z) - (relative + np.einsum("...ij,...j->...i", J, x[..., k:]))
            return self._linear_update(x, P, C, Po, y, H, J @ R @ np.swapaxes(J, -1, -2))
        Rm = self._converted_covariance(R, relative, self._relative_covariance(P, C, Po))
        return self._linear_update(x, P, C, Po, seeker_h_inverse(z) - relative, H, Rm)

    @staticmethod
    def _relative_covariance(P: np.ndarray, C: np.ndarray | None, Po: np.ndarray | None) -> np.ndarray:
        """Covariance ``(.., 3, 3)`` of the predicted line of sight ``p_target - p_sensor``."""
        S = P[..., :3, :3]
        if C is None:
            return S
        return S - C[..., :3, :3] - np.swapaxes(C[..., :3, :3], -1, -2) + Po[..., :3, :3]

    # -- fusion ------------------------------------------------------------------------------
    @property
    def shared(self) -> tuple[np.ndarray, np.ndarray]:
        """What a chaser sends its neighbours: ``[p, v, u]`` ``(B, N, TRACK_DIM)`` and its covariance."""
        k = TRACK_DIM
        return self.state[..., :k], self.covariance[..., :k, :k]

    def ahead(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The shared estimates ``[p, v, u]`` ``(B, N, TRACK_DIM)`` and covariances propagated over the
        period starting at ``t`` ``(B,)``: what a message sent now will mean when the receiver reads it."""
        mean, cov = self.shared
        B, N = self.batch_shape
        x, P = self.extrapolate(mean.reshape(B * N, -1), cov.reshape(B * N, TRACK_DIM, TRACK_DIM),
                                np.ones(B * N, dtype=np.int64), np.repeat(np.asarray(t, dtype=float), N) + self.scenario.dt)
        return x.reshape(mean.shape), P.reshape(cov.shape)

    def extrapolate(self, means: np.ndarray, covariances: np.ndarray, periods: np.ndarray,
                    now: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Shared estimates ``(M, TRACK_DIM)``, ``(M, TRACK_DIM, TRACK_DIM)`` produced ``periods`` ``(M,)``
        control periods before the times ``now`` ``(M,)``, propagated to ``now`` by the motion model --
        their input estimate restarted where the program redrew its input in between
        (``ManeuverStatistics.segment``) -- one unscented step per period, as the filter's own
        prediction (docs/dissertation.md#discrete-propagation): after a redraw the input is uncertain,
        and a linearised step would drop the second-order drift it causes along the flight path."""
        x, P = np.array(means, dtype=float), np.array(covariances, dtype=float)
        model, dt = self.model, self.scenario.dt
        periods, now = np.asarray(periods), np.asarray(now, dtype=float)
        for step in range(int(periods.max(initial=0))):
            rows = periods > step
            start = now[rows] - (periods[rows] - step) * dt  # the period this step covers starts here
            redrawn = self.statistics.redrawn(start, dt)
            if redrawn.any():
                xr, Pr = x[rows], P[rows]
                xr[redrawn], Pr[redrawn] = self.with_input_prior(xr[redrawn], Pr[redrawn])
                x[rows], P[rows] = xr, Pr
            x[rows], P[rows], _ = unscented_transition(x[rows], P[rows], model.rhs, model.jacobian, model.noise, dt)
        return x, P

    def with_input_prior(self, mean: np.ndarray, covariance: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``[p, v]`` estimates ``(M, TRACK_DIM)`` (``[:6]`` filled) completed with the input's prior: what a
        track knows of a neighbour's estimate received without its input."""
        x, P = np.array(mean, dtype=float), np.array(covariance, dtype=float)
        x[..., TRACK_INPUT] = self._input_prior_mean(x[..., TRACK_VELOCITY])
        P[..., TRACK_INPUT, :], P[..., :, TRACK_INPUT] = 0.0, 0.0
        P[..., TRACK_INPUT, TRACK_INPUT] = self._input_var
        return x, P

    def fuse(self, means: np.ndarray, covariances: np.ndarray, heard: np.ndarray) -> None:
        """Fuse neighbours' estimates of the first ``k`` states (``[p, v]``: 6, ``[p, v, u]``: 9) --
        ``means`` ``(B, N, K, k)``, ``covariances`` ``(B, N, K, k, k)`` where ``heard`` ``(B, N, K)`` -- by
        covariance intersection (:func:`~.fusion.intersect`), one neighbour after the other in slot
        order. A chaser without a track adopts the first estimate it hears. An intersection that
        cannot be computed (a covariance that lost definiteness, a singular innovation) is skipped
        for that period and counted in :attr:`skipped_fusions`."""
        for slot in range(heard.shape[-1]):
            rows = heard[..., slot]
            if not rows.any():
                continue
            mean, cov = means[..., slot, :], covariances[..., slot, :, :]
            join = rows & self.started
            adopt = rows & ~self.started
            if join.any():
                x, P, G, ok = intersect(self.state[join], self.covariance[join], mean[join], cov[join])
                self.skipped_fusions += int(np.count_nonzero(~ok))  # those keep their own estimate
                self.state[join], self.covariance[join] = x, P
                if self.cross is not None:
                    self.cross[join] = G @ self.cross[join]
            if adopt.any():
                self._adopt(adopt, mean, cov)

    def _adopt(self, mask: np.ndarray, mean: np.ndarray, cov: np.ndarray) -> None:
        """Start tracks where ``mask`` from a neighbour's estimate of the first ``k`` states; the
        rest from the prior (the input from the program's statistics, shaping states stationary)."""
        k, n = mean.shape[-1], self.dim
        x = np.zeros(self.batch_shape + (n,))
        P = np.zeros(self.batch_shape + (n, n))
        x[..., :k], P[..., :k, :k] = mean, cov
        if k < TRACK_DIM:
            x[..., TRACK_INPUT] = self._input_prior_mean(mean[..., TRACK_VELOCITY])
            P[..., TRACK_INPUT, TRACK_INPUT] = self._input_var
        if self.colored:
            P[..., TRACK_DIM:, TRACK_DIM:] = np.diag(self._shaping_var)
        self.state[mask], self.covariance[mask] = x[mask], P[mask]
        if self.cross is not None:
            self.cross[mask] = 0.0
        self.started |= mask
