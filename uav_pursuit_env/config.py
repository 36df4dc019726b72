"""Scenario configuration: the frozen dataclasses that describe an episode family.

A :class:`Scenario` fully describes it: the vehicles, the target's input program, initial states
(and their randomisation at reset), the communication graph, the sensors and their noise, the
observation mode, the reward and the episode limits. Named presets live in :mod:`.scenarios`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Union

import numpy as np

from . import topology as topo
from .dynamics import CONTROL_PERIOD, Model, VehicleModel, target_model, wrap_angle
from .maneuvers import THESIS_INPUT, InputProgram
from .sensors import (
    GPS_IMU_WHITE_VARIANCE,
    SEEKER_WHITE_VARIANCE,
    ColoredNoise,
    GpsImu,
    NoiseProcess,
    RangeDependentVariance,
    Seeker,
    WhiteNoise,
)

OBS_MODES = ("truth", "measurement", "estimate")
SEEKER_MODES = ("onboard", "ground")
NOISE_KINDS = ("white", "colored", "range")

TopologyLike = Union[topo.Topology, topo.SwitchingTopology]



def _as_tuple(values, n: int, name: str) -> tuple[float, ...]:
    arr = np.asarray(values, dtype=float).reshape(-1)
    if arr.shape != (n,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be {n} finite numbers, got {values!r}")
    return tuple(float(a) for a in arr)


@dataclass(frozen=True)
class NoiseConfig:
    """Sensor and process noise.

    seeker: ``"white"`` (Sec. 3.2), ``"colored"`` (first-order shaping filter, Eq. 2.15, Sec. 3.3)
    or ``"range"`` (range-dependent variance, Eqs. 3.37-3.38, Sec. 3.4).
    seeker_variance: stationary variances of [range (m^2), azimuth, elevation (rad^2)].
    seeker_bandwidth: shaping-filter bandwidths B (1/s) for colored seeker noise.
    range_coefficients: ``(a0, a1, a2, alpha_phi, alpha_theta)`` of Eqs. 3.37-3.38.
    gps: ``"white"`` or ``"colored"``; gps_variance of [x, y, z, v, gamma, chi]; gps_bandwidth.
    process_variance: continuous-time densities on the truth's [v, gamma, chi] channels (Eq. 3.19's
    Q), applied to target and chasers; zeros for a deterministic truth.
    """

    seeker: str = "white"
    seeker_variance: tuple[float, float, float] = tuple(SEEKER_WHITE_VARIANCE)
    seeker_bandwidth: tuple[float, float, float] = (2.0, 2.0, 2.0)
    range_coefficients: tuple[float, float, float, float, float] = (1.0, 1.0, 0.0024, 1e-5, 1e-5)
    gps: str = "white"
    gps_variance: tuple[float, ...] = tuple(GPS_IMU_WHITE_VARIANCE)
    gps_bandwidth: tuple[float, ...] = (2.0,) * 6
    process_variance: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        for name in ("seeker", "gps"):
            kinds = NOISE_KINDS if name == "seeker" else NOISE_KINDS[:2]
            if getattr(self, name) not in kinds:
                raise ValueError(f"noise.{name} must be one of {kinds}, got {getattr(self, name)!r}")
        for name, n in (("seeker_variance", 3), ("seeker_bandwidth", 3), ("range_coefficients", 5),
                        ("gps_variance", 6), ("gps_bandwidth", 6), ("process_variance", 3)):
            values = _as_tuple(getattr(self, name), n, f"noise.{name}")
            if min(values) < 0 or (name.endswith("bandwidth") and min(values) <= 0):
                raise ValueError(f"noise.{name} must be {'positive' if 'band' in name else 'non-negative'}, got {values!r}")
            object.__setattr__(self, name, values)

    def seeker_noise(self, dt: float) -> NoiseProcess:
        """The seeker's noise process (Sections 3.2, 3.3, 3.4)."""
        if self.seeker == "colored":
            return ColoredNoise(self.seeker_bandwidth, self.seeker_variance, dt)
        if self.seeker == "range":
            return RangeDependentVariance(*self.range_coefficients)
        return WhiteNoise(self.seeker_variance)

    def gps_noise(self, dt: float) -> NoiseProcess:
        """The GPS+IMU noise process (Sections 3.2, 3.3)."""
        if self.gps == "colored":
            return ColoredNoise(self.gps_bandwidth, self.gps_variance, dt)
        return WhiteNoise(self.gps_variance)


@dataclass(frozen=True)
class RewardConfig:
    """Per-agent reward (see the env docstring for the formula).

    ``r_i = -distance_weight * |p_i - slot_i| / distance_scale - effort_weight * |a_i|^2
    - collision_penalty * collided_i - ground_penalty * crashed_i``, then mixed with the team mean
    ``(1 - team_weight) r_i + team_weight mean_j r_j``. ``reference`` is ``"slot"`` (target plus
    the formation offset) or ``"target"``.
    """

    reference: str = "slot"
    distance_weight: float = 1.0
    distance_scale: float = 100.0
    effort_weight: float = 0.0
    collision_penalty: float = 10.0
    ground_penalty: float = 10.0
    team_weight: float = 0.0

    def __post_init__(self) -> None:
        if self.reference not in ("slot", "target"):
            raise ValueError(f"reward.reference must be 'slot' or 'target', got {self.reference!r}")
        for name in ("distance_weight", "effort_weight", "collision_penalty", "ground_penalty"):
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0:
                raise ValueError(f"reward.{name} must be finite and non-negative, got {value!r}")
        if not (np.isfinite(self.distance_scale) and self.distance_scale > 0):
            raise ValueError(f"reward.distance_scale must be positive, got {self.distance_scale!r}")
        if not 0 <= self.team_weight <= 1:
            raise ValueError(f"reward.team_weight must lie in [0, 1], got {self.team_weight!r}")


@dataclass(frozen=True)
class ActionLimits:
    """Physical range that the normalised action ``[-1, 1]^3`` maps onto.

    Autopilot chasers (Eq. 2.1): ``[v_c, gamma_c, chi_c - chi]`` -- speed in ``speed``, flight-path
    command in ``[-gamma, gamma]``, course change relative to the current course in
    ``[-course_change, course_change]`` (a relative course keeps the action continuous across the
    +-pi wrap). Acceleration chasers (Eq. 2.6): ``[v_c, a_h, a_v]`` with ``|a_h| <= a_h``,
    ``|a_v| <= a_v``.
    """

    speed: tuple[float, float] = (4.0, 40.0)
    gamma: float = float(np.deg2rad(60.0))
    course_change: float = float(np.pi)
    a_h: float = 20.0
    a_v: float = 20.0

    def __post_init__(self) -> None:
        lo, hi = self.speed
        if not 0 < lo < hi:
            raise ValueError(f"action_limits.speed must satisfy 0 < low < high, got {self.speed!r}")
        if not 0 < self.gamma < np.pi / 2:
            raise ValueError(f"action_limits.gamma must lie in (0, pi/2), got {self.gamma!r}")
        if not 0 < self.course_change <= np.pi:
            raise ValueError(f"action_limits.course_change must lie in (0, pi], got {self.course_change!r}")
        if not (self.a_h > 0 and self.a_v > 0):
            raise ValueError("action_limits.a_h and a_v must be positive")


@dataclass(frozen=True)
class ControllerConfig:
    """Gains of the reference (scripted) controller, Table 3.1 / Section 4.3 notation.

    ``alpha`` position-loop gains (Eq. 4.7), ``lam`` off-manifold gains (Eq. 4.10), ``epsilon`` the
    guard of Eq. 3.10. ``feedforward`` is ``"estimate"`` (the distributed target-velocity estimate,
    this package's default) or ``"thesis"`` (Eq. 4.7 literally: only pinned agents feed the target
    velocity forward). ``literal_bias`` adds Eq. 4.4's ``b_i v_gr`` terms.
    """

    alpha: tuple[float, float, float] = (2.0, 2.0, 2.0)
    lam: tuple[float, float, float] = (5.0, 5.0, 5.0)
    epsilon: float = 1e-3
    feedforward: str = "estimate"
    literal_bias: bool = False

    def __post_init__(self) -> None:
        for name in ("alpha", "lam"):
            values = _as_tuple(getattr(self, name), 3, f"controller.{name}")
            if min(values) <= 0:
                raise ValueError(f"controller.{name} must be positive, got {values!r}")
            object.__setattr__(self, name, values)
        if self.feedforward not in ("estimate", "thesis"):
            raise ValueError(f"controller.feedforward must be 'estimate' or 'thesis', got {self.feedforward!r}")


@dataclass(frozen=True)
class InitialConditions:
    """Nominal initial states and their randomisation at every reset.

    ``target`` (6,) and ``chasers`` (N, 6) are nominal states. At reset, positions get a uniform
    perturbation in ``[-position_spread, position_spread]`` per axis, speeds in ``[-speed_spread,
    speed_spread]``, gamma in ``[-gamma_spread, gamma_spread]``, and chi in ``[-chi_spread,
    chi_spread]`` -- all zero for the dissertation's deterministic cases.
    """

    target: tuple[float, ...]
    chasers: tuple[tuple[float, ...], ...]
    position_spread: float = 0.0
    speed_spread: float = 0.0
    gamma_spread: float = 0.0
    chi_spread: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "target", _as_tuple(self.target, 6, "initial.target"))
        chasers = np.asarray(self.chasers, dtype=float)
        if chasers.ndim != 2 or chasers.shape[1] != 6 or not np.all(np.isfinite(chasers)):
            raise ValueError(f"initial.chasers must be a finite (N, 6) array, got shape {chasers.shape}")
        object.__setattr__(self, "chasers", tuple(tuple(float(v) for v in row) for row in chasers))
        for name in ("position_spread", "speed_spread", "gamma_spread", "chi_spread"):
            if not (np.isfinite(getattr(self, name)) and getattr(self, name) >= 0):
                raise ValueError(f"initial.{name} must be finite and non-negative")


@dataclass(frozen=True)
class RandomTarget:
    """Seeded random piecewise-constant target maneuvers, drawn afresh at every reset."""

    segment: float = 4.0
    speed_range: tuple[float, float] = (9.0, 14.0)
    max_a_h: float = 2.0
    max_a_v: float = 0.5


TargetProgram = Union[InputProgram, RandomTarget]


@dataclass(frozen=True)
class Scenario:
    """Everything that defines an episode family. See the module docstring."""

    name: str
    initial: InitialConditions
    topology: TopologyLike
    description: str = ""
    chaser: VehicleModel = field(default_factory=lambda: VehicleModel(Model.AUTOPILOT, gains=(10.0, 10.0, 10.0)))
    target: VehicleModel = field(default_factory=target_model)
    target_program: TargetProgram = THESIS_INPUT
    offsets: tuple[tuple[float, float, float], ...] | None = None
    obs_mode: str = "truth"
    seeker: str = "onboard"
    seeker_site: tuple[float, float, float] = (0.0, 0.0, 0.0)
    noise: NoiseConfig = field(default_factory=NoiseConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    action_limits: ActionLimits = field(default_factory=ActionLimits)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    dt: float = CONTROL_PERIOD
    max_steps: int = 400
    collision_radius: float | None = None
    ground_altitude: float | None = None
    message_dim: int = 0
    residual: bool = False
    residual_scale: float = 0.25

    def __post_init__(self) -> None:
        if not isinstance(self.initial, InitialConditions):
            raise TypeError(f"initial must be an InitialConditions, got {type(self.initial).__name__}")
        if not isinstance(self.topology, (topo.Topology, topo.SwitchingTopology)):
            raise TypeError(
                f"topology must be a Topology or SwitchingTopology, got {type(self.topology).__name__}"
            )
        n = len(self.initial.chasers)
        if self.topology.n_agents != n:
            raise ValueError(f"topology has {self.topology.n_agents} agents but initial.chasers has {n}")
        offsets = np.zeros((n, 3)) if self.offsets is None else np.asarray(self.offsets, dtype=float)
        if offsets.shape != (n, 3) or not np.all(np.isfinite(offsets)):
            raise ValueError(f"offsets must be a finite ({n}, 3) array, got shape {offsets.shape}")
        object.__setattr__(self, "offsets", tuple(tuple(float(v) for v in row) for row in offsets))
        if self.obs_mode not in OBS_MODES:
            raise ValueError(f"obs_mode must be one of {OBS_MODES}, got {self.obs_mode!r}")
        if self.seeker not in SEEKER_MODES:
            raise ValueError(f"seeker must be one of {SEEKER_MODES}, got {self.seeker!r}")
        object.__setattr__(self, "seeker_site", _as_tuple(self.seeker_site, 3, "seeker_site"))
        if not (isinstance(self.dt, (int, float)) and np.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f"dt must be a finite positive number of seconds, got {self.dt!r}")
        if isinstance(self.max_steps, bool) or not isinstance(self.max_steps, (int, np.integer)) or self.max_steps < 1:
            raise ValueError(f"max_steps must be a positive integer, got {self.max_steps!r}")
        for name in ("collision_radius",):
            value = getattr(self, name)
            if value is not None and not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be None or a positive number, got {value!r}")
        if self.ground_altitude is not None and not np.isfinite(self.ground_altitude):
            raise ValueError(f"ground_altitude must be None or finite, got {self.ground_altitude!r}")
        if isinstance(self.message_dim, bool) or not isinstance(self.message_dim, (int, np.integer)) or self.message_dim < 0:
            raise ValueError(f"message_dim must be a non-negative integer, got {self.message_dim!r}")
        if not (np.isfinite(self.residual_scale) and self.residual_scale > 0):
            raise ValueError(f"residual_scale must be positive, got {self.residual_scale!r}")
        if not isinstance(self.chaser, VehicleModel) or not isinstance(self.target, VehicleModel):
            raise TypeError("chaser and target must be VehicleModel instances")
        if not (isinstance(self.target_program, RandomTarget) or callable(self.target_program)):
            raise TypeError("target_program must be an input program (callable) or a RandomTarget")

    @property
    def n_chasers(self) -> int:
        return len(self.initial.chasers)

    def command_from_action(self, action: np.ndarray, course: np.ndarray) -> np.ndarray:
        """Physical commands ``(..., 3)`` for normalised actions ``(..., >=3)`` in [-1, 1].

        Mapping of :class:`ActionLimits`; for autopilot chasers the course command is
        ``course + a_2 * course_change`` with ``course`` the chaser's current course.
        """
        lim = self.action_limits
        lo, hi = lim.speed
        a = np.asarray(action, dtype=float)[..., :3]
        cmd = np.empty(a.shape)
        cmd[..., 0] = lo + 0.5 * (a[..., 0] + 1.0) * (hi - lo)
        if self.chaser.model is Model.AUTOPILOT:
            cmd[..., 1] = a[..., 1] * lim.gamma
            cmd[..., 2] = wrap_angle(course + a[..., 2] * lim.course_change)
        else:
            cmd[..., 1] = a[..., 1] * lim.a_h
            cmd[..., 2] = a[..., 2] * lim.a_v
        return cmd

    def action_from_command(self, command: np.ndarray, course: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`command_from_action`, clipped to [-1, 1]; ``(..., 3)``.

        ``course`` is the course the autopilot action is relative to: a policy passes its own
        knowledge (estimate) of its current course.
        """
        lim = self.action_limits
        lo, hi = lim.speed
        command = np.asarray(command, dtype=float)
        a = np.empty(command.shape[:-1] + (3,))
        a[..., 0] = 2.0 * (command[..., 0] - lo) / (hi - lo) - 1.0
        if self.chaser.model is Model.AUTOPILOT:
            a[..., 1] = command[..., 1] / lim.gamma
            a[..., 2] = wrap_angle(command[..., 2] - course) / lim.course_change
        else:
            a[..., 1] = command[..., 1] / lim.a_h
            a[..., 2] = command[..., 2] / lim.a_v
        return np.clip(a, -1.0, 1.0)

    def make_seeker(self) -> Seeker:
        """The seeker every pinned chaser measures the target with."""
        return Seeker(self.seeker, self.seeker_site, self.noise.seeker_noise(self.dt))

    def make_gps(self) -> GpsImu:
        """Each chaser's GPS+IMU unit."""
        return GpsImu(self.noise.gps_noise(self.dt))

    def replace(self, **overrides) -> "Scenario":
        """A copy with fields replaced; unknown field names raise ``TypeError`` naming them."""
        names = {f.name for f in dataclasses.fields(self)}
        unknown = sorted(set(overrides) - names)
        if unknown:
            raise TypeError(f"unknown scenario field(s) {unknown}; valid fields: {sorted(names)}")
        return dataclasses.replace(self, **overrides)
