"""The dissertation's simulated cases (Sections 3.1-3.4, 4.2-4.3) as :class:`Scenario` presets.

Every preset (``thesis_*``, listed in :data:`THESIS_CASES`) carries the parameters the text prints
for its case; where it is silent or garbled the docstring says what was chosen and why
(docs/dissertation.md). Two things every estimation case needs and a :class:`Scenario` has no
field for, being a policy's settings, live elsewhere: the EKFs' stated initial estimates and
covariances in :data:`THESIS_PRIORS` (:class:`EstimatorPrior`) and the controller gains in
:data:`uav_pursuit_env.control.config.CONTROLLER_PRESETS`. ``python -m uav_pursuit_env.reproduce``
runs them all.

Choices for the presets beyond the text:

* Chasers with c = 100 use 10 RK4 substeps (c h = 0.5; with the default 4, c h = 1.25 and RK4's
  step factor 0.307 is 7 % off exp(-1.25)).
* No action limits bind in the thesis's runs except at the first few steps of the estimation
  cases (the speed band 4-40 m/s of :class:`ActionLimits`); the harness reports the fraction of
  saturated actions.
"""
from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..sim import topology as topo
from ..sim.dynamics import Model, VehicleModel, target_model
from ..sim.sensors import GPS_IMU_COLORED_VARIANCE, SEEKER_COLORED_VARIANCE, NoiseConfig
from ..sim.targets import THESIS_INPUT, AutopilotHold, circle, helix, straight
from .config import InitialConditions, Scenario


def _deg(*values: float) -> tuple[float, ...]:
    return tuple(float(np.deg2rad(v)) for v in values)


_DEG2 = float(np.deg2rad(1.0)) ** 2  # 1 deg^2 in rad^2
#: Autopilot bandwidths c1 = c2 = c3 of Sections 3.2-4.3 (1/s).
THESIS_FAST_AUTOPILOT = (100.0, 100.0, 100.0)
#: RK4 substeps per control period for the c = 100 chasers (c h = 0.5).
FAST_SUBSTEPS = 10


@dataclass(frozen=True)
class EstimatorPrior:
    """The dissertation's stated EKF initialisation of an estimation case.

    ``target_mean`` ``(6,)`` the initial target estimate, ``own_means`` ``(N, 6)`` the chasers'
    initial estimates, ``target_variance`` / ``own_variance`` the diagonals of ``P_r0`` / ``P_0``
    over the six vehicle states, ``known_target_input`` whether the target EKF knows the target's
    input program (Eq. 3.16: it does in every simulated case).
    """

    target_mean: tuple[float, ...]
    own_means: tuple[tuple[float, ...], ...]
    target_variance: tuple[float, ...] = (1.0,) * 6
    own_variance: tuple[float, ...] = (1.0,) * 6
    known_target_input: bool = True

    def __post_init__(self) -> None:
        for name in ("target_mean", "target_variance", "own_variance"):
            arr = np.asarray(getattr(self, name), dtype=float)
            if arr.shape != (6,) or not np.all(np.isfinite(arr)):
                raise ValueError(f"{name} must be 6 finite numbers, got {getattr(self, name)!r}")
            if name.endswith("variance") and np.any(arr <= 0):
                raise ValueError(f"{name} must be positive, got {getattr(self, name)!r}")
            object.__setattr__(self, name, tuple(float(a) for a in arr))
        own = np.asarray(self.own_means, dtype=float)
        if own.ndim != 2 or own.shape[1] != 6 or not np.all(np.isfinite(own)):
            raise ValueError(f"own_means must be a finite (N, 6) array, got shape {own.shape}")
        object.__setattr__(self, "own_means", tuple(tuple(float(v) for v in row) for row in own))

    @property
    def target_covariance(self) -> np.ndarray:
        """``P_r0`` ``(6, 6)``."""
        return np.diag(self.target_variance)

    @property
    def own_covariance(self) -> np.ndarray:
        """``P_0`` ``(6, 6)`` (the same for every chaser, as in the text)."""
        return np.diag(self.own_variance)


def _single() -> topo.Topology:
    """One chaser that always sees the target (b = 1)."""
    return topo.Topology(np.zeros((1, 1)), np.ones(1))


#: Section 3.1's initial states: target (100, 100, 100) m, 10 m/s, gamma = chi = 8 deg; chaser
#: (50, 50, 50) m, 8 m/s, gamma = chi = 10 deg.
_S31_TARGET = (100.0, 100.0, 100.0, 10.0, *_deg(8.0, 8.0))
_S31_CHASER = (50.0, 50.0, 50.0, 8.0, *_deg(10.0, 10.0))


def _section_3_1(name: str, doc: str | None, target_program, target: VehicleModel | None = None,
                 chaser: VehicleModel | None = None, target_state: tuple[float, ...] = _S31_TARGET) -> Scenario:
    return Scenario(
        name=name,
        description=(doc or "").strip().splitlines()[0],
        initial=InitialConditions(target=target_state, chasers=(_S31_CHASER,)),
        topology=_single(),
        chaser=chaser or VehicleModel(Model.AUTOPILOT, gains=(10.0, 10.0, 10.0)),
        target=target or target_model(),
        target_program=target_program,
        obs_mode="truth",
        max_steps=400,
    )


def thesis_3_1_case1() -> Scenario:
    """Section 3.1 Case 1: autopilot chaser (Eq. 2.1) tracks the Eq. 2.6 target, truth, Table 3.1.

    Target (100, 100, 100) m, 10 m/s, gamma = chi = 8 deg, input v_c = 12 m/s, a_h = a_v = 0.2
    m/s^2 (c1 = 1, docs/dissertation.md#eq-3-16); chaser (50, 50, 50) m, 8 m/s, 10 deg, 10 deg, c = 10;
    alpha = 1, lambda = 2 (Table 3.1). The run length is not stated: 20 s.
    """
    return _section_3_1("thesis_3_1_case1", thesis_3_1_case1.__doc__, THESIS_INPUT)


def thesis_3_1_case2() -> Scenario:
    """Section 3.1 Case 2: acceleration chaser (Eq. 2.6) tracks an autopilot target, truth, Table 3.1.

    Chaser Eq. 2.6 with c1 = 10, alpha = 2, lambda = 2 (Table 3.1). Target inputs "v_gr^c = 10 m/s,
    gamma_r^c = 0 deg/s, chi_r^c = 20 deg/s": gamma^c and chi^c are the *commands* of Eq. 2.1, so
    the target is the autopilot model holding v_c = 10 m/s, gamma_c = 0, chi_c = 20 deg (the
    "deg/s" taken as a unit slip). Its bandwidths are not given: c = 1 1/s (as the Eq. 2.6 target's
    c1 = 1, docs/dissertation.md#eq-3-16). Initial states as Case 1; 20 s.
    """
    return _section_3_1(
        "thesis_3_1_case2", thesis_3_1_case2.__doc__, AutopilotHold(10.0, 0.0, float(np.deg2rad(20.0))),
        target=target_model(Model.AUTOPILOT), chaser=VehicleModel(Model.ACCELERATION, gains=(10.0, 10.0, 10.0)),
    )


def thesis_3_1_straight() -> Scenario:
    """Section 3.1, Fig. 3.12: a straight target path at constant altitude, truth, Case 1 chaser.

    The text gives no parameters for Figs. 3.12-3.14 ("tuning of the gains are required
    accordingly"). Chosen: target 10 m/s level (gamma = 0), chi = 8 deg, from (100, 100, 100) m,
    a_h = a_v = 0 (Eq. 2.6 with constant input: the same path as Eq. 2.1 holding its commands);
    Case 1 chaser and gains (alpha = 1, lambda = 2); 20 s.
    """
    return _section_3_1("thesis_3_1_straight", thesis_3_1_straight.__doc__, straight(10.0),
                        target_state=(100.0, 100.0, 100.0, 10.0, 0.0, float(np.deg2rad(8.0))))


#: Figs. 3.13-3.14 (no parameters printed): radius 100 m at 10 m/s, helix climbing at 5 deg.
CIRCLE_RADIUS = 100.0
HELIX_CLIMB = float(np.deg2rad(5.0))


def thesis_3_1_circle() -> Scenario:
    """Section 3.1, Fig. 3.13: a level circular target path, truth, Case 1 chaser, retuned gains.

    Chosen (the text prints none): target 10 m/s, gamma = 0, chi = 8 deg from (100, 100, 100) m,
    a coordinated turn of radius 100 m (a_h = 1 m/s^2); chaser as Case 1 with alpha = 3,
    lambda = 10 (``control.config.TURN_GAINS``; "tuning of the gains are required accordingly"); 20 s.
    """
    return _section_3_1("thesis_3_1_circle", thesis_3_1_circle.__doc__, circle(10.0, CIRCLE_RADIUS),
                        target_state=(100.0, 100.0, 100.0, 10.0, 0.0, float(np.deg2rad(8.0))))


def thesis_3_1_helix() -> Scenario:
    """Section 3.1, Fig. 3.14: a helical target path, truth, Case 1 chaser, retuned gains.

    Chosen: target 10 m/s climbing at a constant 5 deg (a_v = 0), chi = 8 deg, horizontal radius
    100 m, from (100, 100, 100) m; alpha = 3, lambda = 10 (``control.config.TURN_GAINS``); 20 s.
    """
    return _section_3_1("thesis_3_1_helix", thesis_3_1_helix.__doc__, helix(10.0, CIRCLE_RADIUS, HELIX_CLIMB),
                        target_state=(100.0, 100.0, 100.0, 10.0, HELIX_CLIMB, float(np.deg2rad(8.0))))


def _fast_chaser() -> VehicleModel:
    return VehicleModel(Model.AUTOPILOT, gains=THESIS_FAST_AUTOPILOT, substeps=FAST_SUBSTEPS)


#: Section 3.2's truth initial states: target (100, 100, 100) m, 10 m/s, 12 deg, 12 deg;
#: chaser (50, 50, 50) m, 8 m/s, 10 deg, 10 deg.
_S32_TARGET = (100.0, 100.0, 100.0, 10.0, *_deg(12.0, 12.0))
_S32_CHASER = (50.0, 50.0, 50.0, 8.0, *_deg(10.0, 10.0))
#: Section 3.2's process-noise density Q_r = Q = diag(1 (m/s)^2, (0.57 deg)^2, (0.57 deg)^2).
_S32_PROCESS = (1.0, 0.57**2 * _DEG2, 0.57**2 * _DEG2)


def _single_estimation(name: str, doc: str | None, noise: NoiseConfig, seeker: str, max_steps: int = 400) -> Scenario:
    return Scenario(
        name=name,
        description=(doc or "").strip().splitlines()[0],
        initial=InitialConditions(target=_S32_TARGET, chasers=(_S32_CHASER,)),
        topology=_single(),
        chaser=_fast_chaser(),
        target_program=THESIS_INPUT,
        obs_mode="measurement",
        seeker=seeker,
        noise=noise,
        max_steps=max_steps,
    )


#: Section 3.2's noise: Table 3.2 seeker (1 m^2, sigma = 0.01 rad: docs/dissertation.md#table-3-2, 1e-4 rad^2,
#: which matches the text's R_rk = (0.57 pi/180)^2 to 1 %), Table 3.3 GPS+IMU, Q of Section 3.2.
_S32_NOISE = NoiseConfig(seeker="white", seeker_variance=(1.0, 1e-4, 1e-4), gps="white",
                         gps_variance=(1.0, 1.0, 1.0, 1.0, 1e-4, 1e-4), process_variance=_S32_PROCESS)


def thesis_3_2_white() -> Scenario:
    """Section 3.2: single-UAV estimation-based tracking, white noise, seeker at the origin (Eq. 3.14).

    c = 100, alpha = 1, lambda = 50 printed (flown as ``control.config.thesis_lambda()`` = 9.93);
    20 s at T = 0.05 s; truth as printed (target 10 m/s, 12 deg, 12 deg; chaser 8 m/s, 10 deg,
    10 deg); Tables 3.2-3.3 noise with sigma = 0.01 rad (docs/dissertation.md#table-3-2); Q_r = Q =
    diag(1, (0.57 deg)^2, (0.57 deg)^2) as the truth's process-noise density too. Eq. 3.14 measures
    sqrt(x_r^2 + y_r^2 + z_r^2), the target's absolute position: a ground sensor at the origin
    (docs/dissertation.md#measurement-geometry); :func:`thesis_3_2_white_onboard` is the other reading.
    Initial estimates and P0 = I in :data:`THESIS_PRIORS`.
    """
    return _single_estimation("thesis_3_2_white", thesis_3_2_white.__doc__, _S32_NOISE, "ground")


def thesis_3_2_white_onboard() -> Scenario:
    """Section 3.2 with the other reading of Eq. 3.14: an onboard seeker (line of sight target - chaser).

    Everything as :func:`thesis_3_2_white` but the seeker measures p_target - p_chaser. The
    controller drives that line of sight to zero, so the angles become ill-conditioned as the
    range shrinks (docs/dissertation.md#measurement-geometry): this preset exists to measure that failure.
    """
    return _single_estimation("thesis_3_2_white_onboard", thesis_3_2_white_onboard.__doc__, _S32_NOISE, "onboard")


def thesis_3_3_colored() -> Scenario:
    """Section 3.3: single-UAV estimation-based tracking with colored seeker and GPS+IMU noise.

    Gains as Section 3.2 (alpha = 1, lambda = 50 -> 9.93, c = 100). Seeker shaping filters with
    stationary variances (4 m^2, (0.65 deg)^2, (0.65 deg)^2) (Q_rf = 2 diag(Table 3.4)); chaser
    shaping filters Table 3.5 (2, 2, 2 m^2, 1 (m/s)^2, (0.65 deg)^2 x 2). The shaping bandwidths b
    are not given ("positive constants"): B = 2 1/s, Section 2.7's only stated value. Process
    noise: the target's Q_r = 2 diag(1, (0.65 deg)^2, (0.65 deg)^2); the chaser's printed Q lacks
    the factor 2, but the truth model has one process-noise density for all vehicles, so the
    target's is used for both. Seeker at the origin (Eq. 3.22 uses h_r of Eq. 3.14). Truth initial
    states, run length (20 s) and initial estimates are not restated: Section 3.2's; P0 = 10 I.
    """
    q = (2.0, 2.0 * 0.65**2 * _DEG2, 2.0 * 0.65**2 * _DEG2)
    noise = NoiseConfig(seeker="colored", seeker_variance=tuple(SEEKER_COLORED_VARIANCE), seeker_bandwidth=(2.0,) * 3,
                        gps="colored", gps_variance=tuple(GPS_IMU_COLORED_VARIANCE), gps_bandwidth=(2.0,) * 6,
                        process_variance=q)
    return _single_estimation("thesis_3_3_colored", thesis_3_3_colored.__doc__, noise, "ground")


#: Section 3.4's simulation parameters of Eqs. 3.37-3.38: a0 = 1 m^2, a1 = 1 m, a2 = 0.0024,
#: alpha_phi = alpha_theta = 1e-5 rad^2/m^2.
RANGE_COEFFICIENTS = (1.0, 1.0, 0.0024, 1e-5, 1e-5)


def thesis_3_4_range() -> Scenario:
    """Section 3.4: single-UAV tracking with range-dependent seeker variance (Eqs. 3.37-3.38), 30 s.

    a0 = 1, a1 = 1, a2 = 0.0024, alpha_phi = alpha_theta = 1e-5; "r is the distance between the
    target and chaser" and the initial range vector is [50, 50, 50] m, so the seeker is onboard.
    White GPS+IMU (Table 3.3). Q_r = diag(1 (m/s)^2, 3.28 deg^2, 3.28 deg^2) for the truth and the
    filters; the chaser's printed Q = diag(1e-3, 3.28, 3.28) cannot be given separately (one
    process-noise density for all vehicles). Speeds, angles and initial estimates as Section 3.2.
    """
    q = (1.0, 3.28 * _DEG2, 3.28 * _DEG2)
    noise = NoiseConfig(seeker="range", range_coefficients=RANGE_COEFFICIENTS, gps="white",
                        gps_variance=(1.0, 1.0, 1.0, 1.0, 1e-4, 1e-4), process_variance=q)
    return _single_estimation("thesis_3_4_range", thesis_3_4_range.__doc__, noise, "onboard", max_steps=600)


#: Section 4.2's truth initial states of UAVs 1-3; UAV 4 (topology 2) is not given: chosen by
#: continuing the printed pattern (+10, +20, +20 m, +2 m/s, +5 deg, +5 deg).
_S42_CHASERS = (
    (40.0, 60.0, 70.0, 8.0, *_deg(8.0, 8.0)),
    (50.0, 80.0, 90.0, 10.0, *_deg(13.0, 13.0)),
    (60.0, 100.0, 110.0, 12.0, *_deg(18.0, 18.0)),
    (70.0, 120.0, 130.0, 14.0, *_deg(23.0, 23.0)),
)
#: Section 4.2's target: (100, 100, 100) m, 15 m/s, chi = 12 deg; gamma_r(0) is not stated
#: (docs/dissertation.md#initial-states): 10 deg, the value Section 4.3 pairs with chi_r(0) = 12 deg.
_S42_TARGET = (100.0, 100.0, 100.0, 15.0, *_deg(10.0, 12.0))


def _cooperative(name: str, doc: str | None, topology, target: tuple[float, ...], chasers, max_steps: int,
                 **fields) -> Scenario:
    return Scenario(
        name=name,
        description=(doc or "").strip().splitlines()[0],
        initial=InitialConditions(target=target, chasers=chasers),
        topology=topology,
        chaser=_fast_chaser(),
        target_program=THESIS_INPUT,
        max_steps=max_steps,
        **fields,
    )


#: Section 4.2's broadcast: the scripted controller's distributed estimate of the target's velocity
#: and acceleration, three components each (``control.scripted.MESSAGE_DIM``), which its default
#: feedforward (``controller.feedforward="estimate"``) spreads to the unpinned UAVs in truth mode.
S42_MESSAGE_DIM = 6


def _section_4_2(name: str, doc: str | None, topology, chasers, max_steps: int) -> Scenario:
    return _cooperative(name, doc, topology, _S42_TARGET, chasers, max_steps, obs_mode="truth",
                        message_dim=S42_MESSAGE_DIM)


def thesis_4_2_topology1() -> Scenario:
    """Section 4.2 Case 1, topology 1: 3 UAVs, A1 strongly connected, target pinned to UAV 1, truth.

    Target (100, 100, 100) m, 15 m/s, chi = 12 deg, gamma = 10 deg (not stated, docs/dissertation.md#initial-states), input
    12 m/s, 0.2, 0.2 m/s^2; UAVs as printed. Gains c = 100, alpha = 5, lambda = 5 (Section 4.3's,
    the only cooperative ones printed, docs/dissertation.md#cooperative-gains). No formation offsets (the thesis tracks the
    target itself; collisions are not modelled). Default controller: the distributed target
    estimate as feedforward (over :data:`S42_MESSAGE_DIM` channels); the literal law (Eq. 4.7 feedforward, Eq. 4.4 bias)
    is ``controller.feedforward="thesis", literal_bias=True``. Run length not stated: 20 s.
    """
    return _section_4_2("thesis_4_2_topology1", thesis_4_2_topology1.__doc__, topo.thesis_topology_1(),
                        _S42_CHASERS[:3], 400)


def thesis_4_2_topology2() -> Scenario:
    """Section 4.2 Case 1, topology 2: 4 UAVs on A2, target pinned to UAV 1, truth.

    As :func:`thesis_4_2_topology1`; UAV 4's initial state is not given: (70, 120, 130) m,
    14 m/s, 23 deg, 23 deg, continuing UAVs 1-3's pattern (docs/dissertation.md#initial-states). 20 s.
    """
    return _section_4_2("thesis_4_2_topology2", thesis_4_2_topology2.__doc__, topo.thesis_topology_2(),
                        _S42_CHASERS, 400)


def thesis_4_2_switching3() -> Scenario:
    """Section 4.2 Case 2: 3 UAVs, G1 -> G2 -> G3 every 5 s, pinned to UAV 1, truth, 15 s.

    Initial states are not restated: topology 1's. The printed run is one pass of 15 s.
    """
    return _section_4_2("thesis_4_2_switching3", thesis_4_2_switching3.__doc__,
                        topo.thesis_switching_3(cyclic=False), _S42_CHASERS[:3], 300)


def thesis_4_2_switching4() -> Scenario:
    """Section 4.2 Case 2: 4 UAVs, the three printed graphs every 5 s, pinned to UAV 1, truth, 15 s.

    Initial states as :func:`thesis_4_2_topology2` (not restated).
    """
    return _section_4_2("thesis_4_2_switching4", thesis_4_2_switching4.__doc__,
                        topo.thesis_switching_4(cyclic=False), _S42_CHASERS, 300)


#: Section 4.3's truth: target (100, 100, 100) m, 10 m/s, gamma 10 deg, chi 12 deg; chasers as printed.
_S43_TARGET = (100.0, 100.0, 100.0, 10.0, *_deg(10.0, 12.0))
_S43_CHASERS = (
    (90.0, 90.0, 90.0, 11.0, *_deg(12.0, 12.0)),
    (50.0, 50.0, 50.0, 11.0, *_deg(10.0, 10.0)),
    (60.0, 30.0, 30.0, 12.0, *_deg(12.0, 12.0)),
)
#: Section 4.3's covariances, taken literally: "0.65 deg^2" (not (0.65 deg)^2) on the angles.
_S43_ANGLE = 0.65 * _DEG2
_S43_NOISE = NoiseConfig(seeker="white", seeker_variance=(1.0, _S43_ANGLE, _S43_ANGLE), gps="white",
                         gps_variance=(1.0, 1.0, 1.0, 1.0, _S43_ANGLE, _S43_ANGLE),
                         process_variance=(1.0, _S43_ANGLE, _S43_ANGLE))


def thesis_4_3_fixed() -> Scenario:
    """Section 4.3: estimation-based cooperative tracking, 3 UAVs on the chain A (Fig. 4.22), 20 s.

    c = 100, alpha = lambda = 5; truth and noise as printed (Q_r = Q_i, R_rk, R_ik with
    "0.65 deg^2" taken literally, sigma = 0.81 deg). Only UAV 1 is pinned and measures the target,
    with a ground seeker at the origin (Eq. 2.9; the chasers converge onto the target, where an
    onboard seeker is singular, docs/dissertation.md#measurement-geometry). No formation offsets. Initial estimates in
    :data:`THESIS_PRIORS` (UAV 1's printed x_e1 = z_e1 = 102 m read as 92 m, see there).
    """
    return _cooperative("thesis_4_3_fixed", thesis_4_3_fixed.__doc__, topo.thesis_chain_3(), _S43_TARGET,
                        _S43_CHASERS, 400, obs_mode="measurement", seeker="ground", noise=_S43_NOISE)


def thesis_4_3_switching() -> Scenario:
    """Section 4.3, switching topology: Section 4.3's case on Section 4.2's three 3-UAV graphs.

    "The same scenario as ... for 3 cooperative UAVs ... for switching topology case": G1 -> G2 -> G3
    every 5 s, pinned to UAV 1, with Section 4.3's truth, noise, gains and estimates; 20 s (4.3's
    run length), so the schedule repeats (cyclic) from 15 s.
    """
    return _cooperative("thesis_4_3_switching", thesis_4_3_switching.__doc__, topo.thesis_switching_3(cyclic=True),
                        _S43_TARGET, _S43_CHASERS, 400, obs_mode="measurement", seeker="ground", noise=_S43_NOISE)


_S32_PRIOR = EstimatorPrior(
    target_mean=(105.0, 105.0, 105.0, 11.0, *_deg(17.0, 17.0)),
    own_means=((55.0, 55.0, 55.0, 9.0, *_deg(15.0, 15.0)),),
)

#: Stated EKF initialisations (Sections 3.2-3.4, 4.3). Section 3.3 restates only P_r0 = 10 I and
#: P_0 = 10 I: its means are Section 3.2's. Section 3.4 restates nothing: Section 3.2's. Section 4.3
#: prints x_e1(0) = y_e1(0) = 102 m (and "y_e1(0) = 12 m/s") for UAV 1, whose truth is 90 m: every
#: other printed estimate is truth + 2 m, + 1 m/s, + 5 deg, and 102 m is the target estimate's
#: value, so UAV 1's is read as (92, 92, 92) m, 12 m/s, 17 deg, 17 deg.
THESIS_PRIORS: dict[str, EstimatorPrior] = {
    "thesis_3_2_white": _S32_PRIOR,
    "thesis_3_2_white_onboard": _S32_PRIOR,
    "thesis_3_3_colored": dataclasses.replace(_S32_PRIOR, target_variance=(10.0,) * 6, own_variance=(10.0,) * 6),
    "thesis_3_4_range": _S32_PRIOR,
    "thesis_4_3_fixed": EstimatorPrior(
        target_mean=(102.0, 102.0, 102.0, 11.0, *_deg(35.0, 5.0)),
        own_means=((92.0, 92.0, 92.0, 12.0, *_deg(17.0, 17.0)), (52.0, 52.0, 52.0, 12.0, *_deg(15.0, 15.0)),
                   (62.0, 32.0, 32.0, 13.0, *_deg(17.0, 17.0))),
    ),
}
THESIS_PRIORS["thesis_4_3_switching"] = THESIS_PRIORS["thesis_4_3_fixed"]

#: The dissertation's simulated cases, in the order of the text.
THESIS_CASES: tuple[Callable[[], Scenario], ...] = (
    thesis_3_1_case1, thesis_3_1_case2, thesis_3_1_straight, thesis_3_1_circle, thesis_3_1_helix,
    thesis_3_2_white, thesis_3_2_white_onboard, thesis_3_3_colored, thesis_3_4_range,
    thesis_4_2_topology1, thesis_4_2_topology2, thesis_4_2_switching3, thesis_4_2_switching4,
    thesis_4_3_fixed, thesis_4_3_switching,
)
