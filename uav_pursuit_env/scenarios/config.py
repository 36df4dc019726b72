"""Scenario configuration: the frozen dataclasses that describe an episode family.

A :class:`Scenario` fully describes the environment: the vehicles, the target's program, initial
states (and their randomisation at reset), the communication graph, the sensors and their noise,
faults, the observation mode, the reward and the episode limits. It holds nothing of any policy
(the scripted controller's gains are :class:`~uav_pursuit_env.control.config.ControllerConfig`;
residual RL is a wrapper, :mod:`uav_pursuit_env.envs.wrappers`). The configurations of the
simulation's parts live beside the parts (:class:`~uav_pursuit_env.sim.sensors.NoiseConfig`,
:class:`~uav_pursuit_env.sim.rewards.RewardConfig`, :class:`~uav_pursuit_env.sim.actions.ActionLimits`,
:class:`~uav_pursuit_env.sim.links.LinkFaults`, :class:`~uav_pursuit_env.sim.sensor_faults.SensorFaults`);
named presets live in :mod:`.tasks` and :mod:`.thesis`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Union

import numpy as np

from ..checks import check_keywords, finite_array, finite_tuple, positive_int, real, shown
from ..sim import topology as topo
from ..sim.actions import ActionLimits
from ..sim.dynamics import MAX_SPEED, RK4_STABILITY, Model, VehicleModel, target_model
from ..sim.formation import FormationFrame
from ..sim.links import PACKET_MESSAGE_START, LinkFaults
from ..sim.observations import ObservationLayout, ObsMode
from ..sim.rewards import RewardConfig
from ..sim.sensor_faults import SensorFaults
from ..sim.sensors import GpsImu, NoiseConfig, Seeker, SeekerMode
from ..sim.state import CONTROL_PERIOD
from ..sim.target_estimate import ESTIMATE_MESSAGE_DIM, ESTIMATE_PACKET_DIM, TRACK_DIM
from ..sim.targets import TARGET_PROGRAMS, THESIS_INPUT, TargetProgram, as_program

#: The observation modes' values (command-line choices): :class:`~uav_pursuit_env.sim.observations.ObsMode`.
OBS_MODES = tuple(mode.value for mode in ObsMode)
#: Names of the target filters (the filters: :data:`uav_pursuit_env.estimation.target_filters.TARGET_FILTERS`):
#: the package's (docs/dissertation.md#cartesian-target) and the dissertation's.
TARGET_FILTER_NAMES = ("cartesian", "literal")
#: How chasers share target estimates: covariance intersection over the links, or the thesis's
#: pinning-only flow (only pinned chasers hold an estimate).
FUSION_RULES = ("covariance_intersection", "none")

#: Bounds beyond physical sense, refused at construction (a finite value past them cannot work:
#: episode arrays too large to allocate, overflowing rewards, an unstable integration).
#: The control period ``dt`` (s): RK4 with the autopilot's bandwidths is unstable well before 1 s.
DT_RANGE = (1e-3, 1.0)
#: Steps of an episode (the world allocates per-step arrays: 1e6 steps are 14 h at 20 Hz).
MAX_STEPS = 1_000_000
#: Length of a chaser's broadcast message (the observation holds one per neighbour).
MAX_MESSAGE_DIM = 256
#: Distance (m) from the origin of the initial positions and the seeker's ground site, and from
#: the target of a formation slot.
MAX_POSITION = 1e6
#: Distance (m) up to which a step's reward, terminal charge included, must stay finite.
REWARD_DISTANCE = 1e7
#: Chasers in a team: every observation holds a slot per other chaser and fusion a covariance per
#: pair, so a team's arrays and a step's work grow with the square of its size.
MAX_CHASERS = 256
#: Memory (bytes) one episode's arrays may take, estimated before they are allocated
#: (:meth:`Scenario.episode_memory`): 1 GiB, beyond which a batch of a few episodes no longer fits a
#: laptop's memory (a batch of B episodes holds B times as much).
MAX_EPISODE_MEMORY = 2**30

#: How often :meth:`Scenario.episode_memory` counts each large array: the observation (world, kernel
#: output, the env's copy in its dtype and its per-agent rows), the per-agent infos (each holds the
#: graph; the reset's and a step's), the link channel's packets per pair (held, a step's candidates
#: and the copy it edits), the fused covariances per pair (gathered, propagated over their age) and
#: the target program's state (drawn, stacked, stored, and a margin).
OBSERVATION_COPIES, INFO_COPIES, LINK_COPIES, FUSION_COPIES, PROGRAM_COPIES = 4, 2, 3, 3, 4
#: Bytes of an episode's small arrays and objects, whatever its parameters (a margin over the 30 kB
#: a 3-chaser episode holds).
EPISODE_OVERHEAD = 2**20

TopologyLike = Union[topo.Topology, topo.SwitchingTopology]


def team_size(name: str, n: object) -> int:
    """A number of chasers, from 1 to :data:`MAX_CHASERS`, or an error naming ``name``."""
    n = positive_int(name, n)
    if n > MAX_CHASERS:
        raise ValueError(f"{name} must be at most {MAX_CHASERS} (observations and fusion grow with the square of "
                         f"the team), got {n:,}")
    return n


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
        object.__setattr__(self, "target", finite_tuple(self.target, 6, "initial.target"))
        chasers = finite_array(self.chasers, (None, 6), "initial.chasers")
        object.__setattr__(self, "chasers", tuple(tuple(float(v) for v in row) for row in chasers))
        for name in ("position_spread", "speed_spread", "gamma_spread", "chi_spread"):
            value = getattr(self, name)
            if not (np.isfinite(real(f"initial.{name}", value)) and value >= 0):
                raise ValueError(f"initial.{name} must be finite and non-negative, got {shown(value)}")
        states = np.vstack([self.target, chasers])
        reach = np.abs(states[:, :3]).max() + self.position_spread
        if reach > MAX_POSITION:
            raise ValueError(f"initial positions (plus position_spread) must lie within {MAX_POSITION:g} m of the "
                             f"origin, got {reach:g} m")
        fastest = np.abs(states[:, 3]).max() + self.speed_spread
        if fastest > MAX_SPEED:
            raise ValueError(f"initial speeds (plus speed_spread) must be at most {MAX_SPEED:g} m/s, got {fastest:g} m/s")


@dataclass(frozen=True)
class FaultConfig:
    """Communication and sensor faults of a scenario; ``None`` parts are fault-free.

    With ``links`` set, every neighbour slot of the observation gains an ``age`` entry; with
    ``sensors`` set, the self block gains ``gps_valid`` and the target block ``measured``. A
    ``FaultConfig()`` with both parts ``None`` is the fault-free scenario exactly (same layout,
    same random draws).
    """

    links: LinkFaults | None = None
    sensors: SensorFaults | None = None

    def __post_init__(self) -> None:
        if self.links is not None and not isinstance(self.links, LinkFaults):
            raise TypeError(f"faults.links must be a LinkFaults or None, got {type(self.links).__name__}")
        if self.sensors is not None and not isinstance(self.sensors, SensorFaults):
            raise TypeError(f"faults.sensors must be a SensorFaults or None, got {type(self.sensors).__name__}")


def check_target_filter(name: str, argument: str) -> str:
    """``name`` if it names a target filter (:data:`TARGET_FILTER_NAMES`), else a ``ValueError``
    naming ``argument``."""
    if not isinstance(name, str) or name not in TARGET_FILTER_NAMES:
        raise ValueError(f"{argument} must be one of {TARGET_FILTER_NAMES}, got {name!r}")
    return name


@dataclass(frozen=True)
class EstimationConfig:
    """How the filters of ``estimate`` mode (and, by default, the scripted policy's in
    ``measurement`` mode) estimate the target.

    ``target_filter``: ``"cartesian"`` (the package's, :class:`~uav_pursuit_env.estimation.tracker.TargetTracker`)
    or ``"literal"`` (the dissertation's EKF of Eq. 3.16). ``fusion``: ``"covariance_intersection"``
    (every chaser fuses the target estimates it hears, so unpinned chasers hold one too,
    :mod:`uav_pursuit_env.estimation.fusion`) or ``"none"`` (the thesis's flow: only pinned chasers
    hold a target estimate). Fusion needs the Cartesian filter and at least one pinned agent.
    """

    target_filter: str = "cartesian"
    fusion: str = "covariance_intersection"

    def __post_init__(self) -> None:
        check_target_filter(self.target_filter, "estimation.target_filter")
        if self.fusion not in FUSION_RULES:
            raise ValueError(f"estimation.fusion must be one of {FUSION_RULES}, got {self.fusion!r}")
        if self.fusion != "none" and self.target_filter == "literal":
            raise ValueError("estimation.fusion needs target_filter='cartesian': the literal filter follows the "
                             "thesis (pinned chasers only); use fusion='none'")

    @property
    def fuses(self) -> bool:
        return self.fusion != "none"


@dataclass(frozen=True)
class Scenario:
    """Everything that defines an episode family. See the module docstring.

    ``message_dim`` is the length of the broadcast each chaser's action carries after its three
    commands. ``None`` (the default) sizes it to the scenario's own estimate flow
    (:meth:`estimate_message_dim`): :data:`~uav_pursuit_env.sim.target_estimate.ESTIMATE_MESSAGE_DIM`
    in ``measurement`` mode with fusion and more than one chaser, zero otherwise. An integer sets
    any width; in ``measurement`` mode with fusion a team needs at least the estimate message. A
    width sized by default is sized again by :meth:`replace`, from the replaced fields.

    ``neighbor_slots`` bounds what a chaser hears: ``None`` (the default) gives one neighbour slot
    per other chaser, in index order, each masked by the graph's link; an integer ``K >= 1`` gives
    ``K`` slots holding the ``K`` nearest chasers the graph links to the agent, nearest first, the
    rest masked empty -- the same layout for every team size (docs/environment.md#any-team-size).
    Only the chasers in its slots are heard: their estimates are the ones fused, their states the
    ones the consensus reads.
    """

    name: str
    initial: InitialConditions
    topology: TopologyLike
    description: str = ""
    chaser: VehicleModel = field(default_factory=lambda: VehicleModel(Model.AUTOPILOT, gains=(10.0, 10.0, 10.0)))
    target: VehicleModel = field(default_factory=target_model)
    target_program: TargetProgram | str = THESIS_INPUT
    offsets: tuple[tuple[float, float, float], ...] | None = None
    obs_mode: ObsMode = ObsMode.TRUTH
    seeker: SeekerMode = SeekerMode.ONBOARD
    seeker_site: tuple[float, float, float] = (0.0, 0.0, 0.0)
    noise: NoiseConfig = field(default_factory=NoiseConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    action_limits: ActionLimits = field(default_factory=ActionLimits)
    dt: float = CONTROL_PERIOD
    max_steps: int = 400
    collision_radius: float | None = None
    ground_altitude: float | None = None
    message_dim: int | None = None
    faults: FaultConfig | None = None
    estimation: EstimationConfig = field(default_factory=EstimationConfig)
    formation_frame: FormationFrame = FormationFrame.WORLD
    neighbor_slots: int | None = None

    def __post_init__(self) -> None:
        for name in ("name", "description"):
            if not isinstance(getattr(self, name), str):
                raise TypeError(f"{name} must be a str, got {type(getattr(self, name)).__name__}")
        for name, kind in (("noise", NoiseConfig), ("reward", RewardConfig), ("action_limits", ActionLimits),
                           ("estimation", EstimationConfig)):
            if not isinstance(getattr(self, name), kind):
                raise TypeError(f"{name} must be a {kind.__name__}, got {type(getattr(self, name)).__name__}")
        if not isinstance(self.initial, InitialConditions):
            raise TypeError(f"initial must be an InitialConditions, got {type(self.initial).__name__}")
        if not isinstance(self.topology, (topo.Topology, topo.SwitchingTopology)):
            raise TypeError(
                f"topology must be a Topology or SwitchingTopology, got {type(self.topology).__name__}"
            )
        n = team_size("initial.chasers (the number of chasers)", len(self.initial.chasers))
        if self.topology.n_agents != n:
            raise ValueError(f"topology has {self.topology.n_agents} agents but initial.chasers has {n}")
        offsets = np.zeros((n, 3)) if self.offsets is None else finite_array(self.offsets, (n, 3), "offsets")
        object.__setattr__(self, "offsets", tuple(tuple(float(v) for v in row) for row in offsets))
        object.__setattr__(self, "obs_mode", ObsMode.parse("obs_mode", self.obs_mode))
        object.__setattr__(self, "seeker", SeekerMode.parse("seeker", self.seeker))
        object.__setattr__(self, "seeker_site", finite_tuple(self.seeker_site, 3, "seeker_site"))
        self._check_reach(offsets)
        if isinstance(self.dt, bool) or not (isinstance(self.dt, (int, float)) and np.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f"dt must be a finite positive number of seconds, got {shown(self.dt)}")
        if not DT_RANGE[0] <= self.dt <= DT_RANGE[1]:
            raise ValueError(f"dt must lie in [{DT_RANGE[0]:g}, {DT_RANGE[1]:g}] s (the control period), got {self.dt!r}")
        positive_int("max_steps", self.max_steps)
        if self.max_steps > MAX_STEPS:
            raise ValueError(f"max_steps must be at most {MAX_STEPS:,} (episode memory grows with every step), "
                             f"got {self.max_steps:,}")
        if self.collision_radius is not None and not (np.isfinite(real("collision_radius", self.collision_radius))
                                                      and self.collision_radius > 0):
            raise ValueError(f"collision_radius must be None or a finite positive number, got {shown(self.collision_radius)}")
        if self.ground_altitude is not None and not np.isfinite(real("ground_altitude", self.ground_altitude)):
            raise ValueError(f"ground_altitude must be None or finite, got {shown(self.ground_altitude)}")
        self._size_message()
        if not isinstance(self.chaser, VehicleModel) or not isinstance(self.target, VehicleModel):
            raise TypeError("chaser and target must be VehicleModel instances")
        program = self.target_program
        if isinstance(program, str):
            if program not in TARGET_PROGRAMS:
                raise ValueError(f"target_program must be a TargetProgram or one of {sorted(TARGET_PROGRAMS)}, "
                                 f"got {program!r}")
            program = TARGET_PROGRAMS[program]()
        program = as_program(program)
        object.__setattr__(self, "target_program", program)
        if program.model is not None and self.target.model is not program.model:
            what = "[v_c, a_h, a_v]: the target must be an acceleration-model vehicle (Eq. 2.6)" \
                if program.model is Model.ACCELERATION else "[v_c, gamma_c, chi_c]: the target must be an autopilot vehicle (Eq. 2.1)"
            raise ValueError(f"target_program {type(program).__name__} commands {what}, got target.model "
                             f"{self.target.model.value!r}")
        self._check_integration()
        self._check_target_filter()
        self._check_speed()
        self._check_reward()
        self._check_faults(n)
        object.__setattr__(self, "formation_frame", FormationFrame.parse("formation_frame", self.formation_frame))
        self._check_neighbor_slots()
        if self.estimation.fuses and self.obs_mode.takes_readings and not np.any(self.topology.union().pinning > 0):
            raise ValueError("estimation.fusion needs at least one pinned agent (a chaser that measures the target); "
                             "the topology pins none: pin one, or use fusion='none'")
        self._check_memory()

    def _check_neighbor_slots(self) -> None:
        """``neighbor_slots`` is ``None`` or an integer from 1 to :data:`MAX_CHASERS`, and not combined
        with link faults (a faulty link's slots hold the packets of fixed senders)."""
        k = self.neighbor_slots
        if k is None:
            return
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not 1 <= k <= MAX_CHASERS:
            raise ValueError(f"neighbor_slots must be None (one slot per other chaser) or an integer from 1 to "
                             f"{MAX_CHASERS} (the nearest neighbours heard), got {k!r}")
        object.__setattr__(self, "neighbor_slots", int(k))
        if self.link_faults is not None:
            raise ValueError("neighbor_slots cannot be combined with faults.links: a faulty link's slots hold the "
                             "last packet of each sender; use neighbor_slots=None with link faults")

    def _check_reach(self, offsets: np.ndarray) -> None:
        """The formation slots ``offsets`` ``(N, 3)`` and the ground site lie within :data:`MAX_POSITION`."""
        farthest = np.abs(offsets).max()
        if farthest > MAX_POSITION:
            raise ValueError(f"offsets must lie within {MAX_POSITION:g} m of the target, got {farthest:g} m")
        if max(map(abs, self.seeker_site)) > MAX_POSITION:
            raise ValueError(f"seeker_site must lie within {MAX_POSITION:g} m of the origin, got {self.seeker_site!r}")

    def _check_integration(self) -> None:
        """RK4 integrates an acceleration-model vehicle's speed lag (Eq. 2.6) stably:
        ``c1 dt / substeps`` within :data:`~uav_pursuit_env.sim.dynamics.RK4_STABILITY`."""
        for name in ("chaser", "target"):
            vehicle = getattr(self, name)
            if vehicle.model is Model.ACCELERATION and vehicle.gains[0] * self.dt / vehicle.substeps > RK4_STABILITY:
                raise ValueError(
                    f"{name}.gains[0] * dt / {name}.substeps must be at most {RK4_STABILITY:g} (RK4 is unstable on "
                    f"Eq. 2.6's speed lag beyond it), got {vehicle.gains[0]:g} * {self.dt:g} / {vehicle.substeps}: "
                    f"raise {name}.substeps")

    def _check_target_filter(self) -> None:
        """In ``estimate`` mode the Cartesian target filter moves its model (the target's speed lag
        ``c1``, the program's input time constant) by one RK4 step a period: both rates times ``dt``
        within :data:`~uav_pursuit_env.sim.dynamics.RK4_STABILITY`."""
        if not (self.obs_mode.runs_filters and self.estimation.target_filter == "cartesian"):
            return
        fix = "use a shorter dt, or estimation.target_filter='literal'"
        if self.target.model is Model.ACCELERATION and self.target.gains[0] * self.dt > RK4_STABILITY:
            raise ValueError(f"target.gains[0] * dt must be at most {RK4_STABILITY:g} in estimate mode (the cartesian "
                             f"target filter moves the target one RK4 step a period), got {self.target.gains[0]:g} * "
                             f"{self.dt:g}: {fix}")
        tau = self.target_program.maneuver_statistics().time_constant
        if tau is not None and self.dt / tau > RK4_STABILITY:
            raise ValueError(f"target_program {type(self.target_program).__name__} maneuvers on a time constant of "
                             f"{tau:g} s; dt / time constant must be at most {RK4_STABILITY:g} in estimate mode (the "
                             f"cartesian target filter moves its input one RK4 step a period), got {self.dt / tau:g}: "
                             f"{fix}")

    def episode_memory(self) -> int:
        """An upper estimate of the bytes one episode's arrays take in the world and the envs, before
        any is allocated: the sum of :meth:`memory_parts`."""
        return sum(self.memory_parts().values())

    def memory_parts(self) -> dict[str, int]:
        """Bytes of the large parts of an episode, each named with the parameters that size it: the
        observations (one row of the layout per chaser), the graphs' tables and the per-agent infos
        (each holds the adjacency), the link channel's packets (one per pair and per period of
        delay), the fused estimates (a track's covariance per pair), the seeker's latency buffer and
        the target program's state -- each counted with its copies and temporaries within a step."""
        n, program = self.n_chasers, self.target_program
        horizon = self.max_steps * self.dt
        members = len(getattr(self.topology, "topologies", (self.topology,)))
        floats = {
            f"observations (n_chasers {n}, message_dim {self.message_dim})":
                OBSERVATION_COPIES * n * ObservationLayout.for_scenario(self).size,
            f"graphs and per-agent infos (n_chasers {n})": 2 * (members + 1) * n * n + INFO_COPIES * n**3,
            f"target_program state ({type(program).__name__} over max_steps * dt = {horizon:g} s)":
                PROGRAM_COPIES * program.state_size(horizon),
        }
        fusing = self.obs_mode.runs_filters and self.estimation.fuses and n > 1
        links = self.link_faults
        if links is not None and n > 1:
            packet = PACKET_MESSAGE_START + self.message_dim + (ESTIMATE_PACKET_DIM if fusing else 0)
            part = f"link packets (n_chasers {n}, message_dim {self.message_dim}, faults.links.delay {links.delay})"
            floats[part] = ((links.delay + 1) * n + LINK_COPIES * n * (n - 1)) * packet
        if fusing:
            heard = n - 1 if self.neighbor_slots is None else self.neighbor_slots  # the slots, empty ones too
            floats[f"fused estimates (n_chasers {n}, neighbor_slots {self.neighbor_slots}, estimation.fusion)"] = \
                FUSION_COPIES * n * heard * TRACK_DIM * (TRACK_DIM + 1)
        if self.sensor_faults is not None:
            latency = self.sensor_faults.seeker_latency
            floats[f"seeker readings in flight (faults.sensors.seeker_latency {latency})"] = (latency + 1) * n * 4
        return {"small arrays and objects": EPISODE_OVERHEAD, **{part: 8 * int(k) for part, k in floats.items()}}

    def _check_memory(self) -> None:
        """One episode's arrays fit in :data:`MAX_EPISODE_MEMORY` (:meth:`episode_memory`)."""
        parts = self.memory_parts()
        need = sum(parts.values())
        if need > MAX_EPISODE_MEMORY:
            largest = [(part, size) for part, size in sorted(parts.items(), key=lambda item: -item[1])
                       if size >= need / 10]
            raise ValueError(
                f"one episode of this scenario needs about {need / 2**20:,.0f} MiB, more than the "
                f"{MAX_EPISODE_MEMORY / 2**20:,.0f} MiB an episode may take: "
                + ", ".join(f"{part} {size / 2**20:,.0f} MiB" for part, size in largest))

    def _size_message(self) -> None:
        """``message_dim`` as given, or :meth:`estimate_message_dim` for ``None``; refused past
        :data:`MAX_MESSAGE_DIM`, or narrower than the estimate message where the estimates flow over
        the broadcast."""
        derived = self.message_dim is None
        object.__setattr__(self, "_message_dim_derived", derived)
        if derived:
            object.__setattr__(self, "message_dim", self.estimate_message_dim())
            return
        if isinstance(self.message_dim, bool) or not isinstance(self.message_dim, (int, np.integer)) or self.message_dim < 0:
            raise ValueError(f"message_dim must be a non-negative integer, got {self.message_dim!r}")
        if self.message_dim > MAX_MESSAGE_DIM:
            raise ValueError(f"message_dim must be at most {MAX_MESSAGE_DIM} (every observation holds one message per "
                             f"neighbour), got {self.message_dim:,}")
        need = self.estimate_message_dim()
        if self.message_dim < need:
            raise ValueError(f"estimation.fusion with obs_mode='measurement' sends each chaser's target estimate over its "
                             f"broadcast: the scenario needs message_dim >= {need} (None, the default, sizes it so), "
                             f"got {self.message_dim}; or use estimation=EstimationConfig(fusion='none')")

    def estimate_message_dim(self) -> int:
        """The broadcast the scenario's own estimate flow needs (the default ``message_dim``).

        :data:`~uav_pursuit_env.sim.target_estimate.ESTIMATE_MESSAGE_DIM` in ``measurement`` mode
        with fusion and more than one chaser: each chaser's policy sends its target estimate to the
        chasers that hear it (docs/dissertation.md#estimate-message). Zero otherwise: ``estimate``
        mode's env carries its filters' estimates over its links itself; ``truth`` mode and
        ``fusion="none"`` have no target estimate to send (a policy that spreads one of its own
        sets its channel: the scripted policy's consensus feedforward needs
        :data:`uav_pursuit_env.control.scripted.MESSAGE_DIM`); one chaser has nobody to tell, unless
        ``neighbor_slots`` bounds the slots (the layout is then the same for every team size).
        """
        team = self.n_chasers > 1 or self.neighbor_slots is not None
        sends = self.obs_mode.observes_readings and self.estimation.fuses and team
        return ESTIMATE_MESSAGE_DIM if sends else 0

    def _check_speed(self) -> None:
        """The fastest speed command of the action map, after the chaser's own saturation, is physical."""
        fastest = min(self.action_limits.speed[1], self.chaser.speed_limits[1])
        if fastest > MAX_SPEED:
            raise ValueError(f"the fastest speed command, min(action_limits.speed[1], chaser.speed_limits[1]), must "
                             f"be at most {MAX_SPEED:g} m/s, got {fastest:g} m/s")

    def _check_reward(self) -> None:
        """A step's reward stays finite up to :data:`REWARD_DISTANCE` from the slot, terminal charge included."""
        r = self.reward
        steps = (1 + self.max_steps) if r.terminal_charge else 1
        with np.errstate(over="ignore", divide="ignore"):
            per_metre = np.float64(r.distance_weight) / np.float64(r.distance_scale)
            worst = (per_metre * REWARD_DISTANCE * steps + r.effort_weight * (3 + self.message_dim)
                     + r.collision_penalty + r.ground_penalty)
        if not np.isfinite(worst):
            raise ValueError(
                f"the reward is non-finite: reward.distance_weight / reward.distance_scale = {per_metre:g} per metre "
                f"(distance_scale {r.distance_scale!r}), and a step's reward must stay finite up to "
                f"{REWARD_DISTANCE:g} m over max_steps {self.max_steps:,} steps; raise reward.distance_scale or lower "
                f"the weights")

    def _check_faults(self, n: int) -> None:
        faults = self.faults
        if faults is None:
            return
        if not isinstance(faults, FaultConfig):
            raise TypeError(f"faults must be a FaultConfig or None, got {type(faults).__name__}")
        if faults.links is not None:
            bad = [agent for agent, _ in faults.links.radio_failures if agent >= n]
            if bad:
                raise ValueError(f"faults.links.radio_failures names agents {bad}, but the scenario has {n} chasers")
        if faults.sensors is not None:
            if not self.obs_mode.takes_readings:
                raise ValueError("faults.sensors needs obs_mode 'measurement' or 'estimate' "
                                 "(truth mode has perfect sensors)")
            if faults.sensors.field_of_view is not None and self.seeker is not SeekerMode.ONBOARD:
                raise ValueError("faults.sensors.field_of_view needs an onboard seeker (seeker='onboard'); "
                                 "a ground site has no body axis")

    @property
    def link_faults(self) -> LinkFaults | None:
        """The link faults in force, or ``None``."""
        return None if self.faults is None else self.faults.links

    @property
    def sensor_faults(self) -> SensorFaults | None:
        """The sensor faults in force, or ``None``."""
        return None if self.faults is None else self.faults.sensors

    @property
    def n_chasers(self) -> int:
        return len(self.initial.chasers)

    def make_seeker(self) -> Seeker:
        """The seeker every pinned chaser measures the target with."""
        return Seeker(self.seeker, self.seeker_site, self.noise.seeker_noise(self.dt))

    def make_gps(self) -> GpsImu:
        """Each chaser's GPS+IMU unit."""
        return GpsImu(self.noise.gps_noise(self.dt))

    def replace(self, **overrides) -> Scenario:
        """A copy with fields replaced; an unknown field name raises Python's ``TypeError`` ("got an
        unexpected keyword argument"), naming it. A ``message_dim`` sized by default is sized again
        for the copy unless ``overrides`` set it."""
        check_keywords("Scenario.replace", overrides, scenario_fields())
        if self._message_dim_derived:
            overrides.setdefault("message_dim", None)
        return dataclasses.replace(self, **overrides)


def scenario_fields() -> frozenset[str]:
    """The names of the :class:`Scenario` fields."""
    return frozenset(f.name for f in dataclasses.fields(Scenario))

