"""Every chaser's filters as one batch: its own-state EKF (GPS+IMU), its target filter (seeker)
and the fusion of its neighbours' target estimates.

:class:`NavigationFilters` is shared by the env's ``estimate`` mode (the env runs the filters and
hands out estimates) and by the scripted policy in ``measurement`` mode (the policy runs them on
the readings it observes), so both estimate the same way (Sections 3.2-3.4, 4.3):

* own state -- :class:`~uav_pursuit_env.estimation.models.VehicleProcessModel` of the chaser (Eq. 2.1
  with its own command) and GPS+IMU ``H = I6`` (Eq. 2.10); with colored GPS noise the state is
  augmented with six shaping-filter states (Section 3.3, 12 states);
* target -- the filter of :data:`~.target_filters.TARGET_FILTERS` named ``target_filter``:
  ``"cartesian"`` (default), :class:`~.tracker.TargetTracker`, Eq. 2.6 in Cartesian velocity with
  converted seeker measurements and the own navigation error as consider states; ``"literal"``,
  the dissertation's EKF, :class:`~.literal.ThesisTargetFilter`;
* fusion -- :meth:`NavigationFilters.fuse` merges the target estimates a chaser hears from its
  neighbours by covariance intersection (:mod:`.fusion`), so unpinned chasers hold one too.

A target filter starts at the first reading its chaser takes (while pinned), or at the first
estimate it fuses.

Robustness options (beyond the thesis, for :class:`~uav_pursuit_env.scenarios.config.SensorFaults`; all off
by default, which leaves the filters exactly as above):

* missing measurements -- :meth:`NavigationFilters.update` takes ``seeker_valid`` (no reading: the
  target filter only predicts) and ``gps_valid`` (no position fix: the own filter fuses speed and
  attitude alone, the rows ``v, gamma, chi`` of Eq. 2.10);
* outlier gating (``outlier_gate``) -- a seeker reading whose normalised innovation squared
  ``y^T S^-1 y`` exceeds the chi-square quantile ``chi2.ppf(outlier_gate, 3)`` is rejected (the
  filter keeps its prediction); after ``max_rejections`` consecutive rejections the track is taken
  as lost and the filter restarts from the reading;
* covariance repair (``repair``) -- a filter whose state or covariance is no longer finite, or
  whose covariance is no longer positive definite, restarts (own: from the GPS reading with the
  prior covariance; target: from its next reading, this period's if it has one) and is counted in
  ``repairs``.
"""

from __future__ import annotations

import numpy as np

from ..scenarios.config import Scenario
from ..sim.dynamics import Model
from ..sim.state import CHI, GAMMA, STATE_DIM, V, velocity, wrap_angle
from ..sim.sensors import NoiseKind
from . import models as est
from .consistency import chi2_quantile
from .ekf import ContinuousDiscreteEKF, UpdateResult, unhealthy
from .target_filters import target_filter_kind
from .tracker import TargetTracker, cartesian_prior

#: Default continuous-time process-noise densities of the own filters on (v, gamma, chi) where the
#: truth has none: small, covering the relative-course command mismatch and integration error.
DEFAULT_CHASER_PROCESS_NOISE = (1e-2, 1e-4, 1e-4)
#: Chi-square probability of the target filters' outlier gate where sensor faults are configured
#: (the env's filters in estimate mode and the scripted policy's in measurement mode).
FAULT_OUTLIER_GATE = 0.999
#: Components of a GPS+IMU reading that remain during a GPS outage (speed, gamma, chi).
IMU_COMPONENTS = (3, 4, 5)


def _density(truth: tuple[float, ...], default: tuple[float, ...]) -> tuple[float, ...]:
    return tuple(max(t, d) for t, d in zip(truth, default))


def _check_noise(scenario: Scenario) -> None:
    """Filters need positive measurement variances (``R`` must be invertible)."""
    noise = scenario.noise
    if noise.seeker is not NoiseKind.RANGE and min(noise.seeker_variance) <= 0:
        raise ValueError(f"noise.seeker_variance must be positive for the filters (measurement and estimate modes), "
                         f"got {noise.seeker_variance!r}")
    if min(noise.gps_variance) <= 0:
        raise ValueError(f"noise.gps_variance must be positive for the filters (measurement and estimate modes), "
                         f"got {noise.gps_variance!r}")


class NavigationFilters:
    """Own-state and target filters of ``batch_shape = (B, N)`` chasers of ``scenario``.

    Parameters
    ----------
    scenario:
        The scenario (sensors, noise levels, vehicle models, control period).
    batch_shape:
        ``(B, N)``.
    target_filter:
        A name of :data:`~.target_filters.TARGET_FILTERS`: ``"cartesian"`` (default,
        :class:`~.tracker.TargetTracker`) or ``"literal"`` (the dissertation's EKF,
        :class:`~.literal.ThesisTargetFilter`).
    known_target_input:
        A filter that can (``"literal"``) uses the target's input program (the thesis's
        assumption, Eq. 3.16).
    outlier_gate:
        ``None`` (no gating) or the chi-square probability of the seeker-innovation gate, e.g.
        0.999 (see the module docstring).
    max_rejections:
        Consecutive gated readings after which a target track is restarted.
    repair:
        Restart filters whose covariance stops being finite and positive definite (counted in
        :attr:`repairs`).
    """

    def __init__(
        self,
        scenario: Scenario,
        batch_shape: tuple[int, int],
        target_filter: str = "cartesian",
        known_target_input: bool = False,
        outlier_gate: float | None = None,
        max_rejections: int = 20,
        repair: bool = False,
    ) -> None:
        if not isinstance(scenario, Scenario):
            raise TypeError(f"scenario must be a Scenario, got {type(scenario).__name__}")
        try:
            shape = tuple(batch_shape)
        except TypeError:
            shape = ()
        if len(shape) != 2 or not all(isinstance(k, (int, np.integer)) and not isinstance(k, bool) and k >= 1
                                      for k in shape) or shape[1] != scenario.n_chasers:
            raise ValueError(f"batch_shape must be (B, {scenario.n_chasers}) with B >= 1, got {batch_shape!r}")
        kind = target_filter_kind(target_filter, known_target_input)
        if outlier_gate is not None and not (isinstance(outlier_gate, (float, int)) and not isinstance(outlier_gate, bool)
                                             and 0.0 < outlier_gate < 1.0):
            raise ValueError(f"outlier_gate must be None or a probability in (0, 1), got {outlier_gate!r}")
        if isinstance(max_rejections, bool) or not isinstance(max_rejections, (int, np.integer)) or max_rejections < 1:
            raise ValueError(f"max_rejections must be a positive integer, got {max_rejections!r}")
        _check_noise(scenario)
        sc = scenario
        self.scenario = sc
        self.batch_shape = B, N = tuple(batch_shape)
        # the env's course action is relative to the current course (see VehicleProcessModel)
        self.relative_course = sc.chaser.model is Model.AUTOPILOT
        own_process, own_measure, own_prior, own_substeps = self._own_models()
        self.own = ContinuousDiscreteEKF(own_process, own_measure, np.zeros((B, N, own_process.dim)),
                                         np.broadcast_to(np.eye(own_process.dim), (B, N, own_process.dim, own_process.dim)),
                                         substeps=own_substeps)
        self._own_prior = np.diag(own_prior)
        self._own_imu = ContinuousDiscreteEKF(own_process, est.ComponentSubset(own_measure, IMU_COMPONENTS),
                                              self.own.state, self.own.covariance, substeps=own_substeps)
        self.target_filter = target_filter
        self.target = kind.build(sc, self.batch_shape, own_process.dim, known_target_input)
        self._fuses = kind.fuses
        self._consider = bool(getattr(self.target, "cross", None) is not None)
        self.outlier_gate = outlier_gate
        self._gate = None if outlier_gate is None else float(chi2_quantile(outlier_gate, 3))
        self.max_rejections = int(max_rejections)
        self.repair = bool(repair)
        #: Readings rejected by the gate in the last update ``(B, N)``, and consecutive rejections.
        self.rejected = np.zeros((B, N), dtype=bool)
        self._consecutive = np.zeros((B, N), dtype=np.int64)
        #: Number of filter restarts by the covariance repair.
        self.repairs = 0

    @property
    def skipped_fusions(self) -> int:
        """Covariance intersections skipped because they could not be computed (:meth:`fuse`)."""
        return getattr(self.target, "skipped_fusions", 0)

    def _own_models(self) -> tuple[est.ProcessModel, est.MeasurementModel, np.ndarray, int]:
        """Process and measurement model of the own-state filters, the prior variances and the
        RK4 substeps of their Riccati equation (docs/dissertation.md#substeps)."""
        sc, noise = self.scenario, self.scenario.noise
        q = _density(noise.process_variance, DEFAULT_CHASER_PROCESS_NOISE)
        process: est.ProcessModel = est.VehicleProcessModel(vehicle=sc.chaser, process_noise=q,
                                                            relative_course=self.relative_course)
        # RK4 on the Riccati equation needs c h well inside its stability region (c = 100: 10 steps)
        substeps = max(1, int(np.ceil(max(sc.chaser.gains) * sc.dt / 0.5)))
        measure: est.MeasurementModel = est.GpsImuMeasurementModel(noise.gps_variance)
        prior = np.array(noise.gps_variance)
        if noise.gps is NoiseKind.COLORED:
            # Section 3.3: six shaping-filter states; white part on top as the thesis's 0.75 sigma^2
            process = est.ColoredNoiseAugmentedModel(process, noise.gps_bandwidth, noise.gps_variance)
            measure = est.ColoredMeasurementModel(est.GpsImuMeasurementModel(0.75 * np.array(noise.gps_variance)))
            prior = np.concatenate((prior, noise.gps_variance))
        return process, measure, prior, substeps

    # -- views -------------------------------------------------------------------------------
    @property
    def own_state(self) -> np.ndarray:
        """Own vehicle estimates ``(B, N, 6)``."""
        return self.own.state[..., :STATE_DIM]

    @property
    def own_covariance(self) -> np.ndarray:
        return self.own.covariance[..., :STATE_DIM, :STATE_DIM]

    @property
    def target_started(self) -> np.ndarray:
        """Which chasers hold a target estimate ``(B, N)``."""
        return self.target.started

    @property
    def target_mean(self) -> np.ndarray:
        """Target ``[p, v]`` estimates ``(B, N, 6)`` (meaningful where :attr:`target_started`)."""
        return self.target.mean

    @property
    def target_mean_covariance(self) -> np.ndarray:
        """Covariances ``(B, N, 6, 6)`` of :attr:`target_mean`."""
        return self.target.mean_covariance

    def target_kinematics(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Estimated target position, velocity and acceleration, each ``(B, N, 3)`` (zeros where the
        target filter has not started); ``t`` (B,) the time (for a known target input)."""
        return self.target.kinematics(t)

    # -- filtering ---------------------------------------------------------------------------
    def reset(self, idx: np.ndarray, gps: np.ndarray, own_prior: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        """Restart the filters of episodes ``idx``: own filters from the GPS readings ``(m, N, 6)``
        (or ``own_prior = (means (m, N, 6), covariance (6, 6))``), target filters unstarted."""
        n_own = self.own.state.shape[-1]
        x = np.zeros((len(idx), self.batch_shape[1], n_own))
        P = np.broadcast_to(self._own_prior, x.shape + (n_own,)).copy()
        if own_prior is None:
            x[..., :STATE_DIM] = gps
        else:
            x[..., :STATE_DIM] = own_prior[0]
            P[..., :STATE_DIM, :STATE_DIM] = own_prior[1]
        self.own.state[idx] = x
        self.own.covariance[idx] = P
        self.target.reset(idx)
        self.rejected[idx] = False
        self._consecutive[idx] = 0

    def start_target(self, mask: np.ndarray, seeker: np.ndarray,
                     prior: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        """Start target filters where ``mask`` (B, N): from the seeker readings ``(B, N, 3)`` and the
        chasers' own estimates, or from ``prior = (mean (6|9,), covariance)`` of the target's vehicle
        state ``[p, v_g, gamma, chi (, u)]`` (the dissertation's stated estimates; the Cartesian
        filter takes its moments, :func:`~.tracker.cartesian_prior`)."""
        if prior is not None and isinstance(self.target, TargetTracker):
            speed = np.asarray(prior[0], dtype=float)[..., V]
            self.target.start(mask, seeker, self.own.state, self.own.covariance, velocity(self.own_state),
                              cartesian_prior(*prior), speed)
            return
        self.target.start(mask, seeker, self.own.state, self.own.covariance, velocity(self.own_state), prior)

    def believed_command(self, command: np.ndarray, course: np.ndarray) -> np.ndarray:
        """The command ``(B, N, 3)`` as the own filters must see it: the env issues the course part
        relative to the chaser's course ``course`` at the start of the period, so the filter gets
        ``chi_hat + wrap(chi_c - course)`` (:class:`~uav_pursuit_env.estimation.models.VehicleProcessModel`,
        ``relative_course``)."""
        if not self.relative_course:
            return command
        out = np.array(command, dtype=float, copy=True)
        out[..., 2] = wrap_angle(self.own_state[..., CHI] + wrap_angle(out[..., 2] - course))
        return out

    def predict(self, own_command: np.ndarray, t: np.ndarray) -> None:
        """Propagate every filter over one control period; ``own_command`` ``(B, N, 3)``,
        ``t`` (B,) the time at the start of the period."""
        phi = self.own.predict(own_command, self.scenario.dt, transition=self._consider)
        self.target.predict(t, phi)

    def update(self, gps: np.ndarray, seeker: np.ndarray, pinned: np.ndarray,
               episodes: np.ndarray | None = None,
               target_prior: tuple[np.ndarray, np.ndarray] | None = None,
               gps_valid: np.ndarray | None = None,
               seeker_valid: np.ndarray | None = None) -> None:
        """Fuse GPS+IMU readings ``(B, N, 6)`` into the own filters and seeker readings ``(B, N, 3)``
        into the target filters of pinned chasers ``(B, N)``, starting those not yet running.
        ``episodes`` (B,) restricts the update to some episodes (default: all). ``gps_valid``
        ``(B, N)``: where false there is no position fix (speed and attitude are fused alone);
        ``seeker_valid`` ``(B, N)``: where false there is no seeker reading (default: all valid)."""
        valid = np.ones(self.batch_shape, dtype=bool) if episodes is None else np.repeat(
            np.asarray(episodes, dtype=bool)[:, None], self.batch_shape[1], axis=1)
        if self.repair:
            self._repair(gps)  # before a broken covariance reaches a linear solve
        fix = valid if gps_valid is None else valid & gps_valid
        self._own_update(self.own, np.where(fix[..., None], gps, self.own_state), fix)
        imu_only = valid & ~fix
        if np.any(imu_only):
            imu = self._own_imu
            imu.state, imu.covariance = self.own.state, self.own.covariance
            rows = list(IMU_COMPONENTS)
            self._own_update(imu, np.where(imu_only[..., None], gps[..., rows], self.own_state[..., rows]), imu_only)
            self.own.state, self.own.covariance = imu.state, imu.covariance
        measuring = pinned & valid
        if seeker_valid is not None:
            measuring = measuring & seeker_valid
        _, reject = self.target.update(seeker, measuring, self.own.state, self.own.covariance, self._gate)
        self._count_rejections(measuring & self.target.started, reject)
        self.start_target(measuring & ~self.target.started, seeker, target_prior)
        if self.repair:
            self._repair(gps)

    def _own_update(self, f: ContinuousDiscreteEKF, z: np.ndarray, mask: np.ndarray) -> None:
        """One own-filter update; with an onboard Cartesian target filter, its cross-covariance
        moves with the own error's transition ``J (I - K H)`` (J: the alias guard's sign flip)."""
        prior = f.state.copy() if self._consider else None
        result = f.update(z, mask)
        if self._consider:
            self.target.own_updated(_error_transition(f, prior, result), mask)

    def _count_rejections(self, running: np.ndarray, reject: np.ndarray) -> None:
        """Consecutive gated readings; a track rejected :attr:`max_rejections` times in a row is lost
        (restarted from the reading, :meth:`start_target` runs next)."""
        self.rejected = reject
        self._consecutive = np.where(reject, self._consecutive + 1, np.where(running, 0, self._consecutive))
        lost = self._consecutive >= self.max_rejections
        if lost.any():
            self.target.started &= ~lost
            self._consecutive[lost] = 0

    def fuse(self, means: np.ndarray, covariances: np.ndarray, heard: np.ndarray) -> None:
        """Covariance-intersect the neighbours' target estimates ``[p, v]`` ``(B, N, K, 6)`` (covariances
        ``(B, N, K, 6, 6)``) where ``heard`` ``(B, N, K)`` into each chaser's (:mod:`.fusion`); a chaser
        without an estimate takes the first it hears."""
        if not self._fuses:
            raise ValueError(f"fusion needs a target filter that fuses, not target_filter={self.target_filter!r} "
                             "(the literal filter follows the thesis: pinned chasers only)")
        self.target.fuse(means, covariances, heard)
        if self.repair:
            self._restart_targets(self.target.started & unhealthy(self.target.state, self.target.covariance))

    def _repair(self, gps: np.ndarray) -> None:
        """Restart filters whose estimate is no longer finite and positive definite."""
        own_bad = unhealthy(self.own.state, self.own.covariance)
        target_bad = self.target.started & unhealthy(self.target.state, self.target.covariance)
        if own_bad.any():
            n_own = self.own.state.shape[-1]
            x = np.zeros(own_bad.shape + (n_own,))
            x[..., :STATE_DIM] = gps
            self.own.state = np.where(own_bad[..., None], x, self.own.state)
            self.own.covariance = np.where(own_bad[..., None, None], self._own_prior, self.own.covariance)
            self.target.own_restarted(own_bad)
        self.repairs += int(np.count_nonzero(own_bad))
        self._restart_targets(target_bad)

    def _restart_targets(self, bad: np.ndarray) -> None:
        """Target filters ``bad`` ``(B, N)`` restart from their next reading (or the next estimate
        heard); counted in :attr:`repairs`."""
        if not bad.any():
            return
        n_target = self.target.state.shape[-1]
        self.target.state = np.where(bad[..., None], 0.0, self.target.state)
        self.target.covariance = np.where(bad[..., None, None], np.eye(n_target), self.target.covariance)
        self.target.started &= ~bad
        self.repairs += int(np.count_nonzero(bad))


def _error_transition(f: ContinuousDiscreteEKF, prior_state: np.ndarray, result: UpdateResult) -> np.ndarray:
    """``J (I - K H)`` ``(..., n, n)`` of an own-filter update: ``H`` the measurement rows (GPS+IMU or its
    IMU subset, shaping columns for colored noise), ``J`` flipping gamma where the alias guard
    mapped the estimate to its principal branch."""
    n = f.state.shape[-1]
    H = f.measurement.predict(prior_state)[1]
    A = np.eye(n) - result.gain @ H
    unguarded = prior_state[..., GAMMA] + np.einsum("...j,...j->...", result.gain[..., GAMMA, :], result.innovation)
    flipped = np.abs(wrap_angle(unguarded)) > np.pi / 2
    A[..., GAMMA, :] = np.where(flipped[..., None], -A[..., GAMMA, :], A[..., GAMMA, :])
    return A
