"""The simulation core shared by every environment: B episodes of one scenario stepped as arrays.

:class:`PursuitWorld` composes the simulation's parts from a :class:`Scenario` and runs them in
the order of one control period (``ARCHITECTURE.md``, "A step"):

1. actions -> commands (:mod:`~uav_pursuit_env.sim.actions`: clipped, mapped, saturated);
2. vehicles: the chasers' and the target's truth integrated over the period (:mod:`~uav_pursuit_env.sim.dynamics`,
   the target driven by its program, :mod:`~uav_pursuit_env.sim.targets`), with process noise;
3. sensors and their noise (:mod:`~uav_pursuit_env.sim.sensors`), then sensor faults (:mod:`~uav_pursuit_env.sim.sensor_faults`);
4. filters (``estimate`` mode, :mod:`uav_pursuit_env.estimation.filter_bank`): predict, update;
5. links: every chaser's broadcast through the faulty channel (:mod:`~uav_pursuit_env.sim.links`, with link faults);
6. the target program's own state moves on; the task: rewards and episode ends
   (:mod:`~uav_pursuit_env.sim.rewards`), infos, observations (:mod:`~uav_pursuit_env.sim.observations`).

Observations ``(B, N, D)``, rewards ``(B, N)`` and termination flags ``(B,)`` come back; the
PettingZoo env is this world with ``B = 1``, the vector envs use larger B. Every random number is
drawn per episode from a counter-based stream (:mod:`~uav_pursuit_env.sim.streams`) keyed by the
episode's seed, the part that draws and the period: :meth:`seed` with ``s`` gives slot ``k`` the
seed ``s + k``, and episode ``k`` of the batch is then bit for bit the episode a world of one
slot seeded ``s + k`` runs, in any batch size, position and thread count; a slot's later episodes
(auto-resets) continue its own stream. A part a scenario does not configure (a fault, colored
noise) neither exists nor draws.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..checks import positive_int
from ..estimation.consistency import nees, standard_deviations
from ..estimation.filter_bank import FAULT_OUTLIER_GATE, NavigationFilters
from ..scenarios.config import Scenario
from ..sim.actions import COMMAND_DIM, check_actions, clip_actions, commands
from ..sim.dynamics import NO_NOISE, NO_NORMALS, Model, VehicleModel, vehicle_step
from ..sim.formation import FormationFrame, heading_offsets
from ..sim.links import PACKET_MESSAGE_START, PACKET_POSITION, PACKET_VELOCITY, LinkChannel
from ..sim.observations import ObservationLayout, clip_observations, nearest_slots, observe, others_index
from ..sim.rewards import rewards
from ..sim.sensor_faults import SensorFaultProcess
from ..sim.sensors import SensorSuite
from ..sim.state import CHI, GAMMA, STATE_DIM, acceleration, velocity, wrap_angle
from ..sim.streams import EpisodeDraws, EpisodeSeeds, Stream
from ..sim.target_estimate import ESTIMATE_PACKET_DIM, TRACK_DIM, pack_estimates, unpack_estimates
from ..sim.target_view import TargetLayout, observe_chasers
from ..sim.targets.agent import TARGET_ACTION_DIM, AgentTarget
from ..sim.topology import TopologySchedule

#: Stand-in for the seeker readings passed to :data:`~uav_pursuit_env.sim.observations.observe` outside measurement mode.
_NO_READINGS = np.zeros((0, 0, 3))
_NO_TARGET, _NO_COMMAND = np.zeros((0, STATE_DIM)), np.zeros((0, 3))


def _decay_rates(vehicle: VehicleModel, relative_course: bool) -> np.ndarray:
    """Relaxation rates of a vehicle's (v, gamma, chi) channels between control updates.

    Eq. 2.1 relaxes every channel to its command (rates c1, c2, c3) -- except the course of a
    chaser, whose command is re-issued relative to the current course every period, so a course
    perturbation persists (rate 0). Eq. 2.6 relaxes only the speed (c1); gamma and chi integrate.
    """
    c = np.asarray(vehicle.gains, dtype=float)
    if vehicle.model is Model.ACCELERATION:
        return np.array([c[0], 0.0, 0.0])
    return np.array([c[0], c[1], 0.0 if relative_course else c[2]])


def _period_variance(q: np.ndarray, rate: np.ndarray, dt: float) -> np.ndarray:
    """Variance after one period of a channel ``dx = -rate x dt + dW`` (density ``q``) started at 0:
    ``q (1 - exp(-2 rate dt)) / (2 rate)`` (Ornstein-Uhlenbeck), ``q dt`` where ``rate = 0``
    (docs/dissertation.md#process-noise)."""
    safe = np.where(rate > 0, rate, 1.0)
    return np.where(rate > 0, q * -np.expm1(-2.0 * safe * dt) / (2.0 * safe), q * dt)


@dataclass
class StepInfo:
    """Per-step diagnostics as arrays; the envs turn them into per-agent ``infos`` dicts."""

    distance_to_slot: np.ndarray  # (B, N) metres
    distance_to_target: np.ndarray  # (B, N)
    slot_error: np.ndarray  # (B, N, 3)
    action_clipped: np.ndarray  # (B, N) bool
    command_saturated: np.ndarray  # (B, N) bool
    collided: np.ndarray  # (B, N) bool
    crashed: np.ndarray  # (B, N) bool
    adjacency: np.ndarray  # (B, N, N)
    pinning: np.ndarray  # (B, N)
    effort: np.ndarray  # (B, N)
    # estimate mode only (None otherwise): errors true - estimate and their NEES
    own_error: np.ndarray | None = None  # (B, N, 6), angles wrapped
    own_nees: np.ndarray | None = None  # (B, N)
    target_error: np.ndarray | None = None  # (B, N, 6), NaN where the agent has no target estimate
    target_nees: np.ndarray | None = None  # (B, N), NaN likewise
    # link faults only: the links that delivered a packet this period (row i: whom i heard)
    delivered: np.ndarray | None = None  # (B, N, N) bool
    # sensor faults only: which readings exist, and (estimate mode) which the env's gate rejected
    seeker_measured: np.ndarray | None = None  # (B, N) bool
    gps_valid: np.ndarray | None = None  # (B, N) bool
    seeker_rejected: np.ndarray | None = None  # (B, N) bool


class PursuitWorld:
    """B simultaneous episodes of ``scenario``.

    Parameters
    ----------
    scenario:
        A validated :class:`~uav_pursuit_env.scenarios.config.Scenario`.
    batch_size:
        Number of episodes B stepped together.
    """

    def __init__(self, scenario: Scenario, batch_size: int = 1) -> None:
        if not isinstance(scenario, Scenario):
            raise TypeError(f"scenario must be a Scenario, got {type(scenario).__name__}")
        sc = scenario
        self.scenario = sc
        self.batch_size = B = positive_int("batch_size", batch_size)
        self.n = N = sc.n_chasers
        self.layout = ObservationLayout.for_scenario(sc)
        self.action_dim = COMMAND_DIM + sc.message_dim
        #: The slots' keys and episode counters (:mod:`~uav_pursuit_env.sim.streams`).
        self.episode_seeds = EpisodeSeeds(B)
        self._every_episode = np.arange(B)
        self.topology = TopologySchedule(sc.topology, B)
        self._command_params = sc.action_limits.kernel_params(sc.chaser)
        self._reward_params = sc.reward.kernel_params(sc.ground_altitude, sc.collision_radius, sc.max_steps)
        #: Which chaser each neighbour slot holds (B, N, K), -1 where empty (:meth:`neighbour_slots`).
        self._slots = np.ascontiguousarray(np.broadcast_to(others_index(N), (B, N, N - 1)))
        offsets = np.asarray(sc.offsets, dtype=float)  # (N, 3)
        self._scaled_offsets = self.layout.own.encode(offsets, "offset")
        self._rel_offsets = self.layout.neighbor.encode(offsets[None, :, :] - offsets[:, None, :], "rel_offset")
        # the reward's reference points relative to the target: the formation slots, or the target
        self._formation = offsets.copy() if sc.reward.reference == "slot" else np.zeros((N, 3))
        self._slot_offsets = np.ascontiguousarray(np.broadcast_to(self._formation, (B, N, 3)))
        lay = self.layout
        #: The observation's width and where the observe kernel writes its blocks, looked up once.
        self._observe_columns = (lay.size, lay.target_start, lay.neighbor_start(0), lay.neighbor_dim)
        self._chaser_params, self._target_params = sc.chaser.kernel_params, sc.target.kernel_params
        # episode state
        self.steps = np.zeros(B, dtype=np.int64)
        self.target = np.zeros((B, STATE_DIM))
        self.chasers = np.zeros((B, N, STATE_DIM))
        self.program_state = np.zeros((B, sc.target_program.state_size(sc.max_steps * sc.dt)))
        self.messages = np.zeros((B, N, sc.message_dim))
        self.last_action = np.zeros((B, N, self.action_dim))
        self.done = np.zeros(B, dtype=bool)
        #: The latest observations (B, N, D), as :meth:`observe` last returned them.
        self.observation = np.zeros((B, N, self.layout.size))
        #: Which chaser each neighbour slot of the latest observations holds (B, N, K), -1 where empty.
        self.observed_slots = (self._slots if sc.neighbor_slots is None
                               else np.full((B, N, sc.neighbor_slots), -1, dtype=np.int64))
        #: Whether the target is an agent (:class:`~uav_pursuit_env.sim.targets.agent.AgentTarget`):
        #: :meth:`step` then takes its actions and :meth:`observe_target` gives its observations.
        self.target_agent = isinstance(sc.target_program, AgentTarget)
        if self.target_agent:
            program = sc.target_program
            self.target_layout = TargetLayout(N)
            sigma = program.sensor_sigma if program.sensor_sigma is not None else np.sqrt(sc.noise.seeker_variance)
            self._target_sensor_sigma = np.asarray(sigma, dtype=float)
        self._build_parts()

    def _build_parts(self) -> None:
        """The sensors, faults, links, filters and process noise the scenario configures."""
        sc, B, N = self.scenario, self.batch_size, self.n
        self.sensing = sc.obs_mode.takes_readings
        self._observes_readings = sc.obs_mode.observes_readings
        seeker = sc.make_seeker()
        self.sensors = SensorSuite(seeker, sc.make_gps(), B, N)
        link_faults, sensor_faults = sc.link_faults, sc.sensor_faults
        #: estimate mode with fusion: chasers share their target estimates (estimation.fusion)
        self.fusing = sc.obs_mode.runs_filters and sc.estimation.fuses and N > 1
        self._estimate_packet = ESTIMATE_PACKET_DIM if self.fusing else 0
        self.links = (LinkChannel(link_faults, B, N, PACKET_MESSAGE_START + sc.message_dim + self._estimate_packet, sc.dt)
                      if link_faults is not None and N > 1 else None)
        self.sensor_faults = (SensorFaultProcess(sensor_faults, B, N, seeker, sc.dt)
                              if sensor_faults is not None else None)
        q = np.asarray(sc.noise.process_variance)
        self._process_std = None if not np.any(q > 0) else (
            np.sqrt(_period_variance(q, _decay_rates(sc.target, relative_course=False), sc.dt)),
            np.sqrt(_period_variance(q, _decay_rates(sc.chaser, relative_course=True), sc.dt)),
        )
        if sc.obs_mode.runs_filters:
            # repair: a filter whose covariance lost definiteness (possible in hard geometries,
            # e.g. a ground seeker right below the target) would put NaN 1-sigmas into the
            # observations; it restarts instead (a no-op for every healthy filter)
            gate = FAULT_OUTLIER_GATE if sensor_faults is not None else None
            self.filters: NavigationFilters | None = NavigationFilters(
                sc, (B, N), target_filter=sc.estimation.target_filter, outlier_gate=gate, repair=True)
        else:
            self.filters = None

    @property
    def time(self) -> np.ndarray:
        """Elapsed time of every episode, ``(B,)`` seconds (``steps * dt``)."""
        return self.steps * self.scenario.dt

    def topology_at(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Adjacency ``(B, N, N)`` and pinning ``(B, N)`` in force at per-episode times ``t`` (B,)."""
        return self.topology.at(t)

    def action_from_command(self, command: np.ndarray, course: np.ndarray) -> np.ndarray:
        """Normalised actions of physical commands (:meth:`~uav_pursuit_env.sim.actions.ActionLimits.action_from_command`)."""
        return self.scenario.action_limits.action_from_command(self.scenario.chaser, command, course)

    # ------------------------------------------------------------------------------------------
    # reset
    # ------------------------------------------------------------------------------------------
    def seed(self, seed: int | Sequence[int] | None) -> None:
        """Seed slot ``k`` with ``seed + k`` (a sequence: ``seed[k]``; ``None``: fresh OS entropy);
        each slot's next :meth:`reset` starts its episode 0."""
        self.episode_seeds.seed(seed)

    def _draws(self, idx: np.ndarray, stream: Stream) -> EpisodeDraws:
        """The draws of ``stream`` for episodes ``idx`` in their current periods."""
        return self.episode_seeds.draws(idx, stream, self.steps[idx])

    def reset(self, mask: np.ndarray | None = None) -> np.ndarray:
        """Start new episodes where ``mask`` (B,) is true (all by default); returns all observations."""
        B = self.batch_size
        if mask is None:
            mask = np.ones(B, dtype=bool)
        else:
            mask = np.asarray(mask)
            if mask.shape != (B,) or mask.dtype.kind not in "biu":
                raise ValueError(f"mask must be a boolean array of shape ({B},), got {mask.dtype} {mask.shape}")
            mask = mask.astype(bool)
        idx = np.flatnonzero(mask)
        if len(idx):
            self.episode_seeds.start(idx)
            self._start_vehicles(idx)
            self._start_parts(idx)
        return self.observe()

    def _start_vehicles(self, idx: np.ndarray) -> None:
        """Initial truth of episodes ``idx``: nominal states plus the uniform spreads, projected,
        and the target program's state."""
        sc, m, N = self.scenario, len(idx), self.n
        self.steps[idx] = 0
        init = sc.initial
        target = np.broadcast_to(np.asarray(init.target), (m, STATE_DIM)).copy()
        chasers = np.broadcast_to(np.asarray(init.chasers), (m, N, STATE_DIM)).copy()
        spreads = np.array([init.position_spread] * 3 + [init.speed_spread, init.gamma_spread, init.chi_spread])
        if np.any(spreads > 0):
            rng = self._draws(idx, Stream.INITIAL_SPREAD)
            target += rng.uniform(-1.0, 1.0, (m, STATE_DIM)) * spreads
            chasers += rng.uniform(-1.0, 1.0, (m, N, STATE_DIM)) * spreads
        sc.target.project(target)
        sc.chaser.project(chasers)
        self.target[idx] = target
        self.chasers[idx] = chasers
        self.program_state[idx] = sc.target_program.initial_state(self._draws(idx, Stream.TARGET_START), m,
                                                                  sc.max_steps * sc.dt)
        self.messages[idx] = 0.0
        self.last_action[idx] = 0.0
        self.done[idx] = False

    def _start_parts(self, idx: np.ndarray) -> None:
        """Sensors, faults, filters and links of episodes ``idx`` at their first period."""
        sc, B, N = self.scenario, self.batch_size, self.n
        if self.sensing:
            self.sensors.reset(idx, self._draws(idx, Stream.SENSOR_START))
            self.sensors.measure(idx, self._draws(idx, Stream.SENSOR_READING), self.target[idx], self.chasers[idx])
        if self.sensor_faults is not None:
            self.sensor_faults.reset(idx, self.sensors.gps[idx])
            self._apply_sensor_faults(idx)
        if self.filters is not None:
            self.filters.reset(idx, self.sensors.gps[idx])
            _, b = self.topology_at(self.time)
            started = np.zeros((B, N), dtype=bool)
            started[idx] = b[idx] > 0
            if self.sensor_faults is not None:
                started &= self.sensor_faults.seeker_valid
            self.filters.start_target(started, self.sensors.seeker)
        if self.links is not None:
            self.links.reset(idx, self._draws(idx, Stream.LINK_START), sc.max_steps * sc.dt)
            self._transmit(idx)
        if self.fusing:
            live = np.zeros(B, dtype=bool)
            live[idx] = True
            self._fuse(live)

    # ------------------------------------------------------------------------------------------
    # step: one control period
    # ------------------------------------------------------------------------------------------
    def step(self, actions: np.ndarray, *, target_actions: np.ndarray | None = None, validated: bool = False
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, StepInfo]:
        """Advance every episode by one control period under ``actions`` ``(B, N, action_dim)`` (and,
        where the target is an agent, its ``target_actions`` ``(B, 3)``, required there and refused
        elsewhere).

        Actions are checked for type, shape and finiteness unless ``validated`` (the envs check
        them once themselves); values outside [-1, 1] are clipped (the chasers' are flagged).
        Returns ``(obs, rewards, terminated, truncated, info)``; episodes that are done stay frozen
        until :meth:`reset`.
        """
        B, N = self.batch_size, self.n
        if not validated:
            actions = check_actions(actions, (B, N, self.action_dim), "(B, N, action_dim)")
        if self.target_agent:
            if target_actions is None:
                raise ValueError(f"scenario {self.scenario.name!r} has the target as an agent (AgentTarget): step() "
                                 f"needs target_actions of shape ({B}, {TARGET_ACTION_DIM})")
            if not validated:
                target_actions = check_actions(target_actions, (B, TARGET_ACTION_DIM), "(B, 3)", "target_actions")
            np.copyto(self.program_state, np.clip(target_actions, -1.0, 1.0), where=~self.done[:, None])
        elif target_actions is not None:
            raise ValueError(f"target_actions apply only where the target is an agent (target_program AgentTarget); "
                             f"scenario {self.scenario.name!r} flies {type(self.scenario.target_program).__name__}")
        actions = np.ascontiguousarray(actions, dtype=float)
        applied, action_clipped = np.empty_like(actions), np.empty((B, N), dtype=bool)
        clip_actions(actions, applied, action_clipped)
        course_before = np.ascontiguousarray(self.chasers[..., CHI])
        command, saturated = np.empty((B, N, 3)), np.empty((B, N, 3))
        command_saturated = np.empty((B, N), dtype=bool)
        commands(applied, course_before, self._command_params, command, saturated, command_saturated)
        live = ~self.done
        self._advance_truth(saturated, applied, live)
        live_idx = live.nonzero()[0]
        if self.sensing:
            self.sensors.advance(live_idx, self._draws(live_idx, Stream.SENSOR_NOISE))
            every = len(live_idx) == B  # every episode live: the truth as it is, no gather
            self.sensors.measure(live_idx, self._draws(live_idx, Stream.SENSOR_READING),
                                 self.target if every else self.target[live_idx],
                                 self.chasers if every else self.chasers[live_idx])
        if self.sensor_faults is not None:
            self._apply_sensor_faults(live_idx)
        if self.filters is not None:
            self._filter(saturated, course_before, live)
        if self.links is not None:
            self._transmit(live_idx)
        if self.fusing:
            self._fuse(live)
        program = self.scenario.target_program
        if program.evolves:
            self.program_state[live_idx] = program.advance(self._draws(live_idx, Stream.TARGET_PROGRAM),
                                                           self.program_state[live_idx], self.scenario.dt)
        rewards_, terminated, truncated, info = self._score(applied, live, action_clipped, command_saturated)
        return self.observe(), rewards_, terminated, truncated, info

    def _advance_truth(self, saturated: np.ndarray, applied: np.ndarray, live: np.ndarray) -> None:
        """Integrate the chasers under their saturated commands and the target under its program
        over one period (live episodes only), with the truth's process noise; record the
        broadcasts and actions; advance the clocks."""
        sc, B, N = self.scenario, self.batch_size, self.n
        target_command = self._target_command()
        if self._process_std is None:
            target_std = chaser_std = NO_NOISE
            target_normals = chaser_normals = NO_NORMALS
        else:
            # exact per-period increments of white noise of density Q on each channel
            target_std, chaser_std = self._process_std
            draws = self._draws(self._every_episode, Stream.PROCESS_NOISE)
            target_normals = draws.standard_normal((B, 1, 3))
            chaser_normals = draws.standard_normal((B, N, 3))
        vehicle_step(self.chasers, saturated, self._chaser_params, sc.dt, live, chaser_std, chaser_normals)
        vehicle_step(self.target.reshape(B, 1, STATE_DIM), target_command.reshape(B, 1, 3),
                     self._target_params, sc.dt, live, target_std, target_normals)
        if sc.message_dim:
            np.copyto(self.messages, applied[..., COMMAND_DIM:], where=live[:, None, None])
        np.copyto(self.last_action, applied, where=live[:, None, None])
        self.steps += live

    def _target_command(self) -> np.ndarray:
        """The target's command ``(B, 3)`` now (C-contiguous float64)."""
        command = np.asarray(self.scenario.target_program.command(self.program_state, self.time, self.target,
                                                                  self.chasers), dtype=float)
        if command.shape != (self.batch_size, 3):
            command = np.broadcast_to(command, (self.batch_size, 3))
        return np.array(command, order="C")  # the world's own copy

    def target_acceleration(self) -> np.ndarray:
        """True target acceleration ``(B, 3)`` under the current input."""
        rhs = self.scenario.target.rhs(self.target, self._target_command())
        return acceleration(self.target, rhs)

    def _apply_sensor_faults(self, idx: np.ndarray) -> None:
        """Sensor faults on this period's readings of episodes ``idx``."""
        if len(idx) == 0:
            return
        s = self.sensors
        s.seeker[idx], s.gps[idx] = self.sensor_faults.apply(
            idx, self._draws(idx, Stream.SENSOR_FAULTS), self.target[idx], self.chasers[idx], s.seeker[idx], s.gps[idx])

    def _filter(self, saturated: np.ndarray, course_before: np.ndarray, live: np.ndarray) -> None:
        """The env's filters over the period that just ended: predict with the commands flown,
        update with this period's readings (estimate mode)."""
        f, dt = self.filters, self.scenario.dt
        _, b = self.topology_at(self.time)
        f.predict(f.believed_command(saturated, course_before), self.time - dt)
        faults = self.sensor_faults
        if faults is None:
            f.update(self.sensors.gps, self.sensors.seeker, b > 0, episodes=live)
        else:
            f.update(self.sensors.gps, self.sensors.seeker, b > 0, episodes=live,
                     gps_valid=faults.gps_valid, seeker_valid=faults.seeker_valid)

    def _transmit(self, idx: np.ndarray) -> None:
        """Every chaser of episodes ``idx`` broadcasts its navigation state and message (link faults),
        and, fusing, its target estimate."""
        if len(idx) == 0:
            return
        nav = self.navigation()[idx]
        parts = [nav[..., :3], velocity(nav), self.messages[idx]]
        if self.fusing:
            mean, cov = self.filters.target.shared
            parts.append(pack_estimates(self.filters.target_started[idx], mean[idx], cov[idx]))
        packets = np.concatenate(parts, axis=-1)
        steps = self.steps[idx]
        stamps = np.broadcast_to(steps[:, None], (len(idx), self.n))
        A, _ = self.topology_at(self.time[idx])
        self.links.transmit(idx, self._draws(idx, Stream.LINK_TRANSMIT), steps, packets, stamps, A, self.chasers[idx, :, :3])

    def _fuse(self, live: np.ndarray) -> None:
        """Estimate mode with fusion: every chaser covariance-intersects the target estimates it
        hears (:meth:`~uav_pursuit_env.estimation.filter_bank.NavigationFilters.fuse`) -- over perfect
        links its neighbours' current ones; with link faults the packets delivered this period,
        propagated over their age."""
        f = self.filters
        B = self.batch_size
        if self.links is None:
            slots = self.neighbour_slots()
            A, _ = self.topology_at(self.time)
            mean, cov = f.target.shared
            episode, j = np.arange(B)[:, None, None], np.maximum(slots, 0)
            heard = (np.take_along_axis(A, j, axis=2) > 0) & (slots >= 0)
            heard &= f.target_started[episode, j] & live[:, None, None]
            if heard.any():
                f.fuse(mean[episode, j], cov[episode, j], heard)
            return
        sent, sent_means, sent_covs = unpack_estimates(self.links.held[..., PACKET_MESSAGE_START + self.scenario.message_dim :])
        delivered = np.take_along_axis(self.links.delivered, self._slots, axis=2)
        heard = delivered & sent & live[:, None, None]
        if not heard.any():
            return
        k = TRACK_DIM
        ages = self.steps[:, None, None] - self.links.held_stamp
        now = np.broadcast_to(self.time[:, None, None], heard.shape)[heard]
        mean, cov = f.target.extrapolate(sent_means[heard], sent_covs[heard], ages[heard], now)
        means, covs = np.zeros(heard.shape + (k,)), np.broadcast_to(np.eye(k), heard.shape + (k, k)).copy()
        means[heard], covs[heard] = mean, cov
        f.fuse(means, covs, heard)

    def _score(self, applied: np.ndarray, live: np.ndarray, action_clipped: np.ndarray,
               command_saturated: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, StepInfo]:
        """Rewards, episode ends and the step's diagnostics (:data:`.rewards.rewards`)."""
        reward, terminated, truncated, info = self._diagnose(applied, live, action_clipped, command_saturated)
        self.done |= terminated | truncated
        return reward, terminated, truncated, info

    def info(self) -> StepInfo:
        """The diagnostics of the current state (the envs' reset infos): what a step ending here
        reports, for an action of zero effort that was neither clipped nor saturated. Draws
        nothing and changes nothing."""
        B, N = self.batch_size, self.n
        unflagged = np.zeros((B, N), dtype=bool)
        *_, info = self._diagnose(np.zeros((B, N, self.action_dim)), ~self.done, unflagged, unflagged.copy())
        return info

    def _diagnose(self, applied: np.ndarray, live: np.ndarray, action_clipped: np.ndarray,
                  command_saturated: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, StepInfo]:
        """Rewards, episode ends and diagnostics of the current state after ``applied`` actions."""
        B, N = self.batch_size, self.n
        slot_error, distance_to_target = np.empty((B, N, 3)), np.empty((B, N))
        distance, effort, reward = np.empty((B, N)), np.empty((B, N)), np.empty((B, N))
        crashed, collided = np.empty((B, N), dtype=bool), np.empty((B, N), dtype=bool)
        terminated, truncated = np.empty(B, dtype=bool), np.empty(B, dtype=bool)
        offsets = self._slot_offsets
        if self.scenario.formation_frame is FormationFrame.HEADING:
            offsets = np.ascontiguousarray(heading_offsets(self._formation, self.target[:, None, CHI]))
        rewards(self.chasers, self.target, offsets, applied, live, self.steps, self._reward_params,
                slot_error, distance, distance_to_target, crashed, collided, effort, reward, terminated, truncated)
        A, b = self.topology_at(self.time)
        info = StepInfo(distance_to_slot=distance, distance_to_target=distance_to_target, slot_error=slot_error,
                        action_clipped=action_clipped, command_saturated=command_saturated, collided=collided,
                        crashed=crashed,
                        adjacency=A, pinning=b, effort=effort)
        if self.filters is not None:
            self._estimation_info(info)
        if self.links is not None:
            info.delivered = self.links.delivered.copy()
        faults = self.sensor_faults
        if faults is not None:
            info.seeker_measured = faults.seeker_valid.copy()
            info.gps_valid = faults.gps_valid.copy()
            if self.filters is not None:
                info.seeker_rejected = self.filters.rejected.copy()
        return reward, terminated, truncated, info

    def _estimation_info(self, info: StepInfo) -> None:
        """Errors (truth - estimate) and NEES of the env-run filters (estimate mode)."""
        f = self.filters
        own_err = self.chasers - f.own_state
        own_err[..., GAMMA:] = wrap_angle(own_err[..., GAMMA:])
        info.own_error = own_err
        info.own_nees = nees(own_err, f.own_covariance)
        truth = np.concatenate((self.target[:, :3], velocity(self.target)), axis=-1)
        tgt_err = truth[:, None, :] - f.target_mean
        started = f.target_started
        info.target_error = np.where(started[..., None], tgt_err, np.nan)
        info.target_nees = nees(tgt_err, f.target_mean_covariance, where=started)  # NaN where not started

    # ------------------------------------------------------------------------------------------
    # observations and state
    # ------------------------------------------------------------------------------------------
    def navigation(self) -> np.ndarray:
        """Each agent's own navigation state (B, N, 6) as the observation mode exposes it."""
        if self.filters is not None:  # estimate mode
            return self.filters.own_state
        if self.sensing:
            return self.sensors.gps
        return self.chasers

    def observe(self) -> np.ndarray:
        """Observations ``(B, N, D)`` of every agent, built from what each agent may know."""
        sc, lay = self.scenario, self.layout
        size, target_start, neighbor_start, neighbor_dim = self._observe_columns
        out = np.zeros((self.batch_size, self.n, size))
        nav = np.ascontiguousarray(self.navigation())
        readings, truth = self._observes_readings, not self.sensing
        # own block, fault-free neighbour slots and the measurement- and truth-mode target blocks
        self.observed_slots = self.neighbour_slots(nav)
        observe(nav, self._scaled_offsets, self._rel_offsets, self.observed_slots, self.steps / sc.max_steps,
                self.topology.index(self.time), self.topology.adjacency, self.topology.pinning, self.messages,
                self.links is None, self.sensors.seeker if readings else _NO_READINGS,
                self.target if truth else _NO_TARGET, self._target_command() if truth else _NO_COMMAND,
                self._target_params, target_start, neighbor_start, neighbor_dim, out)
        faults = self.sensor_faults
        if faults is not None:
            out[..., lay.gps_valid_index] = faults.gps_valid
        if self.filters is not None or faults is not None:
            self._observe_target(nav, out)
        if self.n > 1 and self.links is not None:
            self._observe_links(nav, out)
        clip_observations(out)
        self.observation = out
        return out

    def neighbour_slots(self, nav: np.ndarray | None = None) -> np.ndarray:
        """Which chaser each agent's neighbour slots hold ``(B, N, K)``, ``-1`` where empty: the others
        in index order, or with ``Scenario.neighbor_slots`` the nearest the graph in force links
        (:func:`~uav_pursuit_env.sim.observations.nearest_slots`, by the navigation states ``nav``,
        by default :meth:`navigation`'s)."""
        if self.scenario.neighbor_slots is None:
            return self._slots
        nav = np.ascontiguousarray(self.navigation()) if nav is None else nav
        out = np.empty((self.batch_size, self.n, self.scenario.neighbor_slots), dtype=np.int64)
        nearest_slots(nav, self.topology.index(self.time), self.topology.adjacency, out)
        return out

    def _observe_target(self, nav: np.ndarray, out: np.ndarray) -> None:
        """The target block of the estimate mode (and its ``measured`` flag under sensor faults), and
        the estimate-mode own 1-sigma: what the kernel leaves to NumPy."""
        lay = self.layout
        T = lay.target
        _, b = self.topology_at(self.time)
        pinned = b > 0  # (B, N)
        tgt = out[..., lay.target_start : lay.target_start + lay.target_dim]
        if self.filters is not None:  # estimate mode
            f = self.filters
            pinned = f.target_started  # every chaser that holds a target estimate (measured or fused)
            t_pos, t_vel, t_acc = f.target_kinematics(self.time)
            pos, vel = nav[..., :3], velocity(nav)
            tgt[..., T["mask"]] = pinned[..., None]
            tgt[..., T["rel_position"]] = T.encode(t_pos - pos, "rel_position")
            tgt[..., T["rel_velocity"]] = T.encode(t_vel - vel, "rel_velocity")
            tgt[..., T["acceleration"]] = T.encode(t_acc, "acceleration")
            tgt[..., T["sigma"]] = T.encode(standard_deviations(f.target_mean_covariance), "sigma")
            out[..., lay.own["sigma"]] = lay.own.encode(standard_deviations(f.own_covariance), "sigma")
        if self.sensor_faults is not None:
            tgt[..., T["measured"]] = self.sensor_faults.seeker_valid[..., None]
        tgt *= pinned[..., None]  # (measurement mode: the kernel's entries are already masked, x * 1 * 1 = x)
        np.copyto(tgt, 0.0, where=~pinned[..., None])  # an unstarted filter's garbage (NaN * 0) goes too

    def _observe_links(self, nav: np.ndarray, out: np.ndarray) -> None:
        """Neighbour slots under link faults: the last packet delivered from each chaser, relative
        to the agent's state now, with its age."""
        lay, B, N = self.layout, self.batch_size, self.n
        S = lay.neighbor
        nb = out[..., lay.neighbor_start(0) :].reshape(B, N, N - 1, lay.neighbor_dim)
        held = self.links.held
        linked = self.links.held_mask(self.steps)
        pos, vel = nav[..., :3], velocity(nav)
        nb[..., S["mask"]] = linked[..., None]
        nb[..., S["rel_position"]] = S.encode(held[..., PACKET_POSITION] - pos[:, :, None, :], "rel_position")
        nb[..., S["rel_velocity"]] = S.encode(held[..., PACKET_VELOCITY] - vel[:, :, None, :], "rel_velocity")
        nb[..., S["rel_offset"]] = self._rel_offsets[np.arange(N)[:, None], self._slots[0]]
        if self.scenario.message_dim:
            nb[..., S["message"]] = held[..., PACKET_MESSAGE_START : PACKET_MESSAGE_START + self.scenario.message_dim]
        nb[..., S["age"]] = S.encode(self.links.ages(self.steps), "age")[..., None]
        nb *= linked[..., None]

    def observe_target(self) -> np.ndarray:
        """The target agent's observations ``(B, size)`` (:mod:`~uav_pursuit_env.sim.target_view`),
        where the target is an agent; the sensor's noise is this period's draw of each episode."""
        if not self.target_agent:
            raise ValueError(f"scenario {self.scenario.name!r} has no target agent (target_program AgentTarget)")
        program = self.scenario.target_program
        return observe_chasers(self.target_layout, self.target, self.chasers, self.steps / self.scenario.max_steps,
                               program.detection_range, self._target_sensor_sigma,
                               self._draws(self._every_episode, Stream.TARGET_SENSOR))

    def state(self) -> np.ndarray:
        """Global state ``(B, state_dim)`` for centralised critics (the layout's ``state`` block):
        every vehicle's position / L and velocity / V (target first), the elapsed fraction, the
        adjacency and pinning in force."""
        B, S = self.batch_size, self.layout.state
        vehicles = np.concatenate((self.target[:, None], self.chasers), axis=1)
        A, b = self.topology_at(self.time)
        out = np.empty((B, S.width))
        out[:, S["position"]] = S.encode(vehicles[..., :3], "position").reshape(B, -1)
        out[:, S["velocity"]] = S.encode(velocity(vehicles), "velocity").reshape(B, -1)
        out[:, S["time"]] = (self.steps / self.scenario.max_steps)[:, None]
        out[:, S["adjacency"]] = A.reshape(B, -1)
        out[:, S["pinning"]] = b
        return clip_observations(out)

    @property
    def state_dim(self) -> int:
        return self.layout.state.width

    def slots(self) -> np.ndarray:
        """Formation slot positions ``(B, N, 3)``: target position plus offsets (reward reference)."""
        if self.scenario.reward.reference == "target":
            return np.broadcast_to(self.target[:, None, :3], (self.batch_size, self.n, 3))
        if self.scenario.formation_frame is FormationFrame.HEADING:
            return self.target[:, None, :3] + heading_offsets(self._formation, self.target[:, None, CHI])
        return self.target[:, None, :3] + self._formation
