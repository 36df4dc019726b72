"""The dissertation's target filter, ``target_filter="literal"`` (Sections 3.2-3.4, 4.3).

:class:`ThesisTargetFilter` is the continuous-discrete EKF of Eq. 3.16 on the target's vehicle
state ``[p, v_g, gamma, chi]``: with the target's input program known (the thesis's assumption)
or, without it, the input appended as random walks (:class:`~.models.UnknownInputTargetModel`);
the seeker's range/azimuth/elevation (Eq. 2.9) with the Jacobian of docs/dissertation.md#seeker-jacobian;
an onboard seeker's line of sight from the chaser's estimated position, whose covariance is added
to ``R`` (docs/dissertation.md#measurement-geometry); three shaping states for colored seeker noise
with the thesis's white ``0.75 sigma^2`` on top (Section 3.3); Section 3.4's range-dependent
``R`` at the measured range. It is kept so the reproduce harness can show the text's filter
beside the package's default, :class:`~.tracker.TargetTracker`; it exposes the same interface.

A filter starts at the first reading its chaser takes: position from the inverted measurement,
speed and course the chaser's own, with the wide prior :data:`TARGET_PRIOR_STD`.
"""

from __future__ import annotations

import numpy as np

from ..scenarios.config import Scenario
from ..sim.dynamics import Model, target_model
from ..sim.sensors import NoiseKind, SeekerMode, seeker_h_inverse
from ..sim.state import CHI, STATE_DIM, V, kinematic_jacobian, velocity
from ..sim.targets import InputProgram
from . import models as est
from .consistency import nis
from .ekf import ContinuousDiscreteEKF, c_array, c_mask
from .kinematics import model_kinematics

#: Process-noise density floors on (v, gamma, chi) where the truth has none.
DEFAULT_TARGET_PROCESS_NOISE = (1e-2, 1e-4, 1e-4)
#: Random-walk densities of the unknown target input (v_c, a_h, a_v), sized for the random
#: piecewise-constant maneuvers (jumps of a few m/s and m/s^2 every few seconds).
DEFAULT_INPUT_NOISE = (1.0, 1.0, 0.1)
#: Prior standard deviations of a filter started from one measurement: speed (m/s), gamma, chi
#: (rad), input v_c (m/s), a_h, a_v (m/s^2).
TARGET_PRIOR_STD = (5.0, 0.3, 1.0, 5.0, 2.0, 1.0)


class ThesisTargetFilter:
    """The dissertation's target EKF for ``batch_shape = (B, N)`` chasers of ``scenario``.

    ``known_target_input``: use the target's input program (Eq. 3.16; needs an
    :class:`~uav_pursuit_env.sim.targets.InputProgram`); else estimate the input with the random-walk
    densities ``input_noise``.
    """

    def __init__(self, scenario: Scenario, batch_shape: tuple[int, int], known_target_input: bool = False,
                 input_noise: tuple[float, float, float] = DEFAULT_INPUT_NOISE) -> None:
        self.scenario = sc = scenario
        self.batch_shape = B, N = tuple(batch_shape)
        self.known_target_input = bool(known_target_input)
        process, measure = self._models(input_noise)
        self.ekf = ContinuousDiscreteEKF(process, measure, np.zeros((B, N, process.dim)),
                                         np.broadcast_to(np.eye(process.dim), (B, N, process.dim, process.dim)))
        self.started = np.zeros((B, N), dtype=bool)
        self._prior_var = np.array(TARGET_PRIOR_STD) ** 2
        self._shaping_prior = np.array(sc.noise.seeker_variance) if sc.noise.seeker is NoiseKind.COLORED else np.zeros(0)

    def _models(self, input_noise: tuple[float, float, float]) -> tuple[est.ProcessModel, est.MeasurementModel]:
        sc, noise = self.scenario, self.scenario.noise
        q = tuple(max(t, d) for t, d in zip(noise.process_variance, DEFAULT_TARGET_PROCESS_NOISE))
        if self.known_target_input:
            if not isinstance(sc.target_program, InputProgram):
                raise ValueError("known_target_input needs a deterministic input program of (t, state), "
                                 f"not a {type(sc.target_program).__name__}")
            self._program: InputProgram | None = sc.target_program
            process: est.ProcessModel = est.VehicleProcessModel(vehicle=sc.target, process_noise=q)
        else:
            self._program = None
            vehicle = sc.target if sc.target.model is Model.ACCELERATION else target_model()
            process = est.UnknownInputTargetModel(vehicle=vehicle, process_noise=q, input_noise=input_noise)
        self.vehicle = process.vehicle
        site = sc.seeker_site if sc.seeker is SeekerMode.GROUND else (0.0, 0.0, 0.0)
        seeker_var = np.array(noise.seeker_variance)
        measure: est.MeasurementModel = est.SeekerMeasurementModel(seeker_var, site=site)
        if noise.seeker is NoiseKind.COLORED:
            process = est.ColoredNoiseAugmentedModel(process, noise.seeker_bandwidth, noise.seeker_variance)
            measure = est.ColoredMeasurementModel(est.SeekerMeasurementModel(0.75 * seeker_var, site=site))
        self._range_noise = sc.make_seeker().noise if noise.seeker is NoiseKind.RANGE else None
        return process, measure

    # -- views -------------------------------------------------------------------------------
    @property
    def state(self) -> np.ndarray:
        return self.ekf.state

    @state.setter
    def state(self, value: np.ndarray) -> None:
        self.ekf.state = value

    @property
    def covariance(self) -> np.ndarray:
        return self.ekf.covariance

    @covariance.setter
    def covariance(self, value: np.ndarray) -> None:
        self.ekf.covariance = value

    @property
    def vehicle_state(self) -> np.ndarray:
        """Target vehicle estimates ``[p, v_g, gamma, chi]`` ``(B, N, 6)``."""
        return self.ekf.state[..., :STATE_DIM]

    @property
    def vehicle_covariance(self) -> np.ndarray:
        return self.ekf.covariance[..., :STATE_DIM, :STATE_DIM]

    @property
    def mean(self) -> np.ndarray:
        """``[p, v]`` ``(B, N, 6)`` of the estimate (``v`` the inertial velocity)."""
        x = self.vehicle_state
        return np.concatenate((x[..., :3], velocity(x)), axis=-1)

    @property
    def mean_covariance(self) -> np.ndarray:
        """Covariance ``(B, N, 6, 6)`` of :attr:`mean`, linearised: ``G P G^T``."""
        G = kinematic_jacobian(self.vehicle_state)
        return G @ self.vehicle_covariance @ np.swapaxes(G, -1, -2)

    def target_input(self, t: np.ndarray) -> np.ndarray:
        """The target input ``(B, N, 3)`` the filter uses at times ``t`` (B,)."""
        if self._program is not None:
            return np.asarray(self._program(t[:, None], self.vehicle_state), dtype=float)
        return self.ekf.state[..., STATE_DIM : STATE_DIM + 3]

    def kinematics(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Estimated target position, velocity and acceleration ``(B, N, 3)`` each (zeros where not
        started): ``estimation.target_kinematics`` by :data:`~.kinematics.model_kinematics`."""
        out = [np.empty(self.batch_shape + (3,)) for _ in range(3)]
        x = self.ekf.state
        M = x.size // x.shape[-1]
        u = c_array(self.target_input(t), self.batch_shape + (3,))
        model_kinematics(np.ascontiguousarray(x).reshape(M, x.shape[-1]), u.reshape(M, 3), self.vehicle.kernel_params,
                         c_mask(self.started, self.batch_shape).reshape(M), *(o.reshape(M, 3) for o in out))
        return tuple(out)

    # -- lifecycle ---------------------------------------------------------------------------
    def reset(self, idx: np.ndarray) -> None:
        self.started[idx] = False

    def start(self, mask: np.ndarray, seeker: np.ndarray, own_state: np.ndarray, own_covariance: np.ndarray,
              own_velocity: np.ndarray, prior: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        """Start filters where ``mask`` ``(B, N)``: from the readings ``(B, N, 3)`` and the chasers' own
        estimates, or from ``prior = (mean (6|9,), covariance)`` if given."""
        if not np.any(mask):
            return
        n = self.ekf.state.shape[-1]
        x = np.zeros(self.batch_shape + (n,))
        P = np.zeros(self.batch_shape + (n, n))
        prior_var = self._prior_var if self._program is None else self._prior_var[:3]
        for j, var_j in enumerate(prior_var):
            P[..., 3 + j, 3 + j] = var_j
        if prior is not None:
            mean, cov = (np.asarray(p, dtype=float) for p in prior)
            k = mean.shape[-1]
            x[..., :k] = mean
            P[..., :k, :k] = cov
        else:
            sc = self.scenario
            sensor = own_state[..., :3] if sc.seeker is SeekerMode.ONBOARD else np.asarray(sc.seeker_site)
            x[..., :3] = sensor + seeker_h_inverse(seeker)
            x[..., V] = own_state[..., V]
            x[..., CHI] = own_state[..., CHI]
            if self._program is None:
                x[..., STATE_DIM] = own_state[..., V]  # input speed command
            var = sc.noise.seeker_variance
            r = np.maximum(seeker[..., 0], 1.0)
            pos_var = var[0] + r**2 * max(var[1], var[2])
            if sc.seeker is SeekerMode.ONBOARD:
                pos_var = pos_var + np.trace(own_covariance[..., :3, :3], axis1=-2, axis2=-1)
            for j in range(3):
                P[..., j, j] = pos_var
        if self._shaping_prior.size:
            m = self._shaping_prior.size
            P[..., n - m :, n - m :] = np.diag(self._shaping_prior)
        self.ekf.state[mask] = x[mask]
        self.ekf.covariance[mask] = P[mask]
        self.started |= mask

    # -- filtering ---------------------------------------------------------------------------
    def predict(self, t: np.ndarray, own_transition: np.ndarray | None = None) -> None:
        """Propagate the running filters over the period starting at ``t`` ``(B,)`` (Eq. 3.19)."""
        if self.started.any():
            command = self.target_input(t) if self._program is not None else None
            self.ekf.predict(command, self.scenario.dt, active=self.started)

    def own_updated(self, gain_transition: np.ndarray, mask: np.ndarray) -> None:
        """The thesis's filter keeps no cross-covariance with the own filter."""

    def own_restarted(self, mask: np.ndarray) -> None:
        """The thesis's filter keeps no cross-covariance with the own filter."""

    def update(self, seeker: np.ndarray, valid: np.ndarray, own_state: np.ndarray, own_covariance: np.ndarray,
               gate: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Fuse the readings where ``valid`` into the running filters (onboard: the chaser's position
        covariance added to ``R``); ``gate`` rejects readings whose NIS exceeds it (the prediction is
        kept). Returns the NIS ``(B, N)`` (NaN where no update) and the rejected mask."""
        running = valid & self.started
        score = np.full(self.batch_shape, np.nan)
        if not running.any():
            return score, np.zeros(self.batch_shape, dtype=bool)
        context = {}
        if self.scenario.seeker is SeekerMode.ONBOARD:
            context["sensor_position"] = own_state[..., :3]
            context["sensor_covariance"] = own_covariance[..., :3, :3]
        if self._range_noise is not None:
            variance = self._range_noise.variance(np.abs(seeker[..., 0]))
            context["covariance"] = variance[..., :, None] * np.eye(3)
        f = self.ekf
        prior_state, prior_cov = f.state.copy(), f.covariance.copy()
        result = f.update(np.where(running[..., None], seeker, 0.0), running, **context)
        score = np.where(running, nis(result.innovation, result.innovation_covariance, where=running), np.nan)
        reject = running & ~(score <= gate) if gate is not None else np.zeros(self.batch_shape, dtype=bool)
        if reject.any():  # a non-finite NIS is rejected too
            f.state = np.where(reject[..., None], prior_state, f.state)
            f.covariance = np.where(reject[..., None, None], prior_cov, f.covariance)
        return score, reject
