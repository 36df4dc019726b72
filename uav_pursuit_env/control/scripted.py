"""Reference policies every user gets: the dissertation's controller and a random baseline.

:class:`ScriptedPolicy` is the EKFs + backstepping-consensus controller of Chapters 3-4 acting
on observations only, decentralised: agent i's action is computed from agent i's observation
alone (which holds what its neighbours broadcast). It is batched: :meth:`ScriptedPolicy.act_batch`
takes observations ``(B, N, D)`` from a vector env, :meth:`ScriptedPolicy.act` a PettingZoo dict.

Per agent and step:

1. decode its own navigation state, the target block (if pinned) and its neighbour slots;
2. ``measurement`` mode: run its own EKFs (:class:`~uav_pursuit_env.estimation.filter_bank.NavigationFilters`)
   on the GPS+IMU and seeker readings; ``truth``/``estimate`` modes use the observed values;
3. update its distributed estimate of the target's velocity and acceleration from its own target
   information (if pinned) and its neighbours' broadcasts (:func:`~.consensus.consensus_target_estimate`),
   and broadcast it (``message_dim >= 6``: ``[v_hat / 40, a_hat / 10]``);
4. command: one chaser -> Section 3.1's backstepping (Case 1 for autopilot chasers, Case 2 for
   acceleration chasers); a team -> the consensus backstepping of Section 4.2 with formation offsets,
   feeding forward its estimate (``controller.feedforward="estimate"``) or Eq. 4.7 literally
   (``"thesis"``); the controller's autopilot bandwidths are the zero-order-hold equivalents of the
   chaser's (:func:`~.backstepping.zoh_bandwidth`); the gains are a :class:`~.config.ControllerConfig`, by default
   the dissertation's for its presets (:func:`~.config.controller_for`);
5. convert the physical command to a normalised action relative to its own course estimate.

Graph weights are not observed (only the mask bits): the policy uses unit weights ``a_ij = b_i = 1``,
which are the thesis's.

Under faults (beyond the thesis; :class:`~uav_pursuit_env.scenarios.config.FaultConfig`) the same law runs on
what is left:

* stale neighbours -- with link faults a slot holds the last packet received and its age ``tau``:
  the neighbour's position is extrapolated to now, ``p_j + v_j tau``, and its broadcast target
  estimate likewise, ``v_hat_j + tau a_hat_j``, before the consensus step, and weighted
  ``a_ij = exp(-(tau / STALE_AGE)^2)`` (an extrapolation's error grows like ``tau^2``; a slot
  empty for longer than ``max_age`` has weight 0); an unpinned agent that holds no packet at all
  lets its acceleration estimate decay (time constant :data:`BLIND_DECAY`) instead of integrating it;
* missing and wild readings -- with sensor faults the EKFs predict through periods without a seeker
  reading or GPS fix (the ``measured`` / ``gps_valid`` flags) and gate outliers by a chi-square test
  on the innovation (``outlier_gate``, by default :data:`~uav_pursuit_env.estimation.filter_bank.FAULT_OUTLIER_GATE` when the scenario has sensor faults, off
  otherwise); an agent without a target estimate acts as unpinned, and a pinned agent whose
  seeker has seen nothing for :data:`REACQUIRE_AFTER` seconds (field of view, range) flies at its
  target estimate instead of its slot until it measures again;
* acquisition -- an agent that has not held a target estimate since its episode began (with
  fusion nobody in its reach has one: the measuring chaser starts beyond its seeker's range, or the
  agent out of radio range of everyone, ``LinkFaults.comm_range``; without fusion, where unpinned
  agents follow their neighbours, only while it hears nobody either) has nothing to track: it flies
  to its slot about the mission's target, the scenario's nominal initial target state
  dead-reckoned at constant velocity (the briefing a real team would fly on), which brings the
  seeker towards the target and the agent towards the team; from its first estimate (or packet,
  without fusion) on it flies the law above;
* collision avoidance (``collision_avoidance = R``) -- a repulsive velocity
  ``k (R - d_ij) (p_i - p_j) / d_ij`` from every heard neighbour closer than ``R`` is added to the
  position loop's feedforward (Eq. 4.7's ``u_i``), ``k = avoidance_gain`` (by default the position
  loop's largest ``alpha``, so repulsion and attraction balance at the same gap whatever the gains).
  By default (``"auto"``, :func:`avoidance_radius`) it is on where the scenario ends an episode on a
  collision: ``R`` is three quarters of the smallest distance between two formation slots, so
  chasers in their slots never repel each other and two that pass closer on the approach are
  pushed apart (docs/dissertation.md#collision-avoidance). The
  dissertation's cases count no collisions and fly without it, as the text has them.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from ..checks import finite_positive
from ..estimation.filter_bank import FAULT_OUTLIER_GATE, NavigationFilters
from ..estimation.target_filters import target_filter_kind
from ..scenarios import make_scenario
from ..scenarios.config import Scenario
from ..sim.actions import COMMAND_DIM
from ..sim.agents import agent_names
from ..sim.dynamics import Model
from ..sim.formation import FormationFrame, heading_offsets, offset_rate, turn_rate
from ..sim.topology import TopologySchedule
from ..sim.observations import ObservationLayout
from ..sim.state import CHI, GAMMA, STATE_DIM, V, velocity
from ..sim.target_estimate import ESTIMATE_MESSAGE_DIM, decode_estimate, encode_estimate
from .backstepping import BacksteppingGains, backstepping_acceleration, backstepping_autopilot, zoh_bandwidth
from .config import ControllerConfig, controller_for
from .consensus import ConsensusGains, consensus_autopilot, consensus_target_estimate

#: Components of the broadcast the policy shares its target estimate over: ``[v_hat / 40, a_hat / 10]``.
MESSAGE_DIM = 6
MESSAGE_SPEED_SCALE = 40.0
MESSAGE_ACCEL_SCALE = 10.0
#: Time constant (s) with which an agent that hears nobody forgets its target-acceleration estimate.
BLIND_DECAY = 1.0
#: Age (s) at which a neighbour's packet weighs exp(-1) in the consensus sums.
STALE_AGE = 0.5
#: Seconds without a seeker reading after which a pinned agent flies at its target estimate.
REACQUIRE_AFTER = 0.5


def _scenario_of(source: Any) -> Scenario:
    if isinstance(source, Scenario):
        return source
    if isinstance(source, str):
        return make_scenario(source)
    scenario = getattr(getattr(source, "unwrapped", source), "scenario", None)
    if isinstance(scenario, Scenario):
        return scenario
    raise TypeError(f"expected a Scenario, a preset name or an env with a .scenario, got {type(source).__name__}")


#: The ``"auto"`` collision-avoidance radius as a share of the smallest slot spacing: below one, so
#: a formation in its slots feels no push, with a quarter of the spacing left for tracking errors.
AVOIDANCE_SHARE = 0.75


def avoidance_radius(scenario: Scenario) -> float | None:
    """The ``"auto"`` collision-avoidance radius of ``scenario``: :data:`AVOIDANCE_SHARE` of the
    smallest distance between two of its formation slots where it ends episodes on a collision
    (``collision_radius``) and that share exceeds the collision radius; ``None`` (off) otherwise --
    a single chaser, slots too close to keep apart, or a scenario that counts no collisions."""
    if scenario.collision_radius is None or scenario.n_chasers < 2:
        return None
    slots = np.asarray(scenario.offsets)
    gaps = np.linalg.norm(slots[:, None] - slots[None], axis=-1)[np.triu_indices(len(slots), 1)]
    radius = AVOIDANCE_SHARE * float(gaps.min())
    return radius if radius > scenario.collision_radius else None


def _positive(name: str, value: Any) -> float:
    """A finite positive number, or a ``ValueError`` naming ``name``."""
    try:
        return finite_positive(name, value)
    except TypeError as exc:
        raise ValueError(str(exc)) from None


def _check_prior(name: str, prior: Any, sizes: tuple[int, ...]) -> Any:
    """``None`` or a finite ``(mean (..., k), covariance (..., k, k))`` pair with ``k`` in ``sizes``
    (leading axes broadcast over episodes and agents); else a clear error naming ``name``."""
    if prior is None:
        return None
    try:
        mean, cov = (np.asarray(p, dtype=float) for p in prior)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be None or a (mean, covariance) pair of finite arrays, got {prior!r}") from None
    k = mean.shape[-1] if mean.ndim else -1
    if k not in sizes or cov.shape[-2:] != (k, k) or not (np.all(np.isfinite(mean)) and np.all(np.isfinite(cov))):
        raise ValueError(f"{name} must be a finite (mean (..., k), covariance (..., k, k)) pair with k in {sizes}, "
                         f"got shapes {mean.shape}, {cov.shape}")
    return prior


def state_from_kinematics(position: np.ndarray, vel: np.ndarray) -> np.ndarray:
    """Vehicle states ``(..., 6)`` from positions and inertial velocities (inverse of ``velocity``)."""
    speed = np.linalg.norm(vel, axis=-1)
    safe = np.where(speed > 0, speed, 1.0)
    out = np.empty(position.shape[:-1] + (STATE_DIM,))
    out[..., :3] = position
    out[..., V] = speed
    out[..., GAMMA] = np.arcsin(np.clip(vel[..., 2] / safe, -1.0, 1.0))
    out[..., CHI] = np.arctan2(vel[..., 1], vel[..., 0])
    return out


class _Reading(NamedTuple):
    """What one batch of observations tells the policy, decoded (``(B, N, ...)`` unless noted)."""

    t: np.ndarray  # (B,) time of the episodes, s
    fresh: np.ndarray  # (B,) first observation of an episode
    own: np.ndarray  # the agents' own navigation states as observed
    own_block: np.ndarray  # the raw own blocks
    pinned: np.ndarray  # the target block's mask
    measured: np.ndarray | None  # sensor faults: the seeker took a reading
    gps_fresh: np.ndarray | None  # sensor faults: the GPS fix is fresh
    target: np.ndarray  # the raw target blocks
    neighbors: np.ndarray  # the raw neighbour slots (B, N, N-1, M)


def information_flow(sc: Scenario, ctrl: ControllerConfig, target_filter: str) -> tuple[bool, bool, bool]:
    """``(fuses, sends_estimates, shares)`` of the scripted policy on ``sc``: with fusion
    (``estimation.fusion``; ``estimate`` mode, or ``measurement`` mode with the Cartesian filter)
    every agent holding a target estimate acts on it, and in ``measurement`` mode broadcasts it
    (:func:`~uav_pursuit_env.sim.target_estimate.encode_estimate`, the width the scenario sizes
    itself by, ``Scenario.estimate_message_dim``); otherwise, with ``feedforward="estimate"``, the
    team shares the target's velocity and acceleration by consensus over :data:`MESSAGE_DIM`
    channels (``[v_hat / 40, a_hat / 10]``) -- the thesis's flow."""
    cooperative = sc.n_chasers > 1
    fuses = (cooperative and sc.obs_mode.takes_readings and sc.estimation.fuses
             and (sc.obs_mode.runs_filters or target_filter == "cartesian"))
    sends = fuses and sc.obs_mode.observes_readings
    shares = cooperative and ctrl.feedforward == "estimate" and not fuses
    return fuses, sends, shares


def message_dim_for(sc: Scenario, controller: ControllerConfig | None = None, target_filter: str | None = None) -> int:
    """The broadcast width the scripted policy needs on ``sc``: the scenario's own, or
    :data:`MESSAGE_DIM` where its consensus shares the target's velocity and acceleration
    (``truth`` mode, ``fusion="none"``: the scenario itself sends nothing there). Evaluations run
    the scripted reference on ``sc.replace(message_dim=message_dim_for(sc))``: the same physics,
    reward and episodes, with the channels its flow needs."""
    ctrl = controller_for(sc) if controller is None else controller
    _, _, shares = information_flow(sc, ctrl, sc.estimation.target_filter if target_filter is None else target_filter)
    return max(sc.message_dim, MESSAGE_DIM) if shares else sc.message_dim


class ScriptedPolicy:
    """The dissertation's controller as a decentralised policy on observations (see module docs).

    Parameters
    ----------
    source:
        The env (or its :class:`Scenario`, or a preset name) the policy will act in.
    controller:
        The gains and feedforward (:class:`~.config.ControllerConfig`); default: the
        dissertation's for its presets, else the defaults (:func:`~.config.controller_for`).
    target_filter:
        ``measurement`` mode: ``"cartesian"`` or ``"literal"`` (the dissertation's EKF); default:
        the scenario's ``estimation.target_filter``.
    known_target_input:
        ``measurement`` mode with the literal filter: let it use the target's input program (the
        thesis's assumption, Eq. 3.16) instead of estimating it.
    target_prior, own_prior:
        Optional filter initialisations for ``measurement`` mode, ``(mean, covariance)`` of the
        target (used by every agent when it starts its target filter) and ``(means (N, 6),
        covariance (6, 6))`` of the chasers (the dissertation's stated initial estimates);
        by default the filters start from the first readings.
    outlier_gate:
        ``measurement`` mode: chi-square probability of the target EKF's innovation gate, ``None``
        for no gating, or ``"auto"`` (default): :data:`FAULT_OUTLIER_GATE` when the scenario has
        sensor faults, else none (so fault-free runs are the dissertation's filters exactly).
    collision_avoidance:
        The radius ``R`` (m) inside which heard neighbours repel (module docs), ``None`` (off), or
        ``"auto"`` (default): :func:`avoidance_radius` of the scenario.
    avoidance_gain:
        ``k`` (1/s) of the repulsion; ``None`` (default): the controller's largest ``alpha``.
    """

    def __init__(
        self,
        source: Any,
        controller: ControllerConfig | None = None,
        target_filter: str | None = None,
        known_target_input: bool = False,
        target_prior: tuple[np.ndarray, np.ndarray] | None = None,
        own_prior: tuple[np.ndarray, np.ndarray] | None = None,
        outlier_gate: float | str | None = "auto",
        collision_avoidance: float | str | None = "auto",
        avoidance_gain: float | None = None,
    ) -> None:
        sc = _scenario_of(source)
        self.scenario = sc
        self.n = sc.n_chasers
        self.layout = ObservationLayout.for_scenario(sc)
        if controller is not None and not isinstance(controller, ControllerConfig):
            raise TypeError(f"controller must be a ControllerConfig or None, got {type(controller).__name__}")
        self.controller = ctrl = controller_for(sc) if controller is None else controller
        if ctrl.standoff > 0 and sc.formation_frame is FormationFrame.HEADING:
            raise ValueError("controller.standoff moves world-frame slots; the scenario's formation_frame is "
                             "'heading': use standoff=0 or formation_frame='world'")
        if isinstance(outlier_gate, str):
            if outlier_gate != "auto":
                raise ValueError(f"outlier_gate must be 'auto', None or a probability in (0, 1), got {outlier_gate!r}")
            outlier_gate = FAULT_OUTLIER_GATE if sc.sensor_faults is not None else None
        elif outlier_gate is not None and (isinstance(outlier_gate, bool) or not isinstance(outlier_gate, (int, float))
                                           or not 0.0 < outlier_gate < 1.0):
            raise ValueError(f"outlier_gate must be 'auto', None or a probability in (0, 1), got {outlier_gate!r}")
        self.outlier_gate = outlier_gate
        if isinstance(collision_avoidance, str):
            if collision_avoidance != "auto":
                raise ValueError(f"collision_avoidance must be 'auto', None or a positive radius in metres, "
                                 f"got {collision_avoidance!r}")
            collision_avoidance = avoidance_radius(sc)
        elif collision_avoidance is not None:
            collision_avoidance = _positive("collision_avoidance", collision_avoidance)
        self.collision_avoidance = collision_avoidance
        self.avoidance_gain = max(ctrl.alpha) if avoidance_gain is None else _positive("avoidance_gain", avoidance_gain)
        self.agents = agent_names(self.n)
        self.cooperative = self.n > 1
        if self.cooperative and sc.chaser.model is not Model.AUTOPILOT:
            raise ValueError("the cooperative law (Section 4.2) is defined for autopilot chasers (Eq. 2.1) only")
        self._c = zoh_bandwidth(np.asarray(sc.chaser.gains), sc.dt)
        gains = ConsensusGains if self.cooperative else BacksteppingGains
        self._gains = gains(alpha=ctrl.alpha, lam=ctrl.lam, epsilon=ctrl.epsilon, closing_speed=ctrl.closing_speed)
        if not isinstance(known_target_input, (bool, np.bool_)):
            raise TypeError(f"known_target_input must be a bool, got {type(known_target_input).__name__}")
        self.known_target_input = known_target_input
        self.target_filter = sc.estimation.target_filter if target_filter is None else target_filter
        target_filter_kind(self.target_filter, known_target_input)
        self._configure_information(sc, ctrl)
        self.target_prior = _check_prior("target_prior", target_prior, (STATE_DIM, STATE_DIM + 3))
        self.own_prior = _check_prior("own_prior", own_prior, (STATE_DIM,))
        self._batch: int | None = None
        self._filters: NavigationFilters | None = None

    def _configure_information(self, sc: Scenario, ctrl: ControllerConfig) -> None:
        """Who knows the target and what the broadcast carries (:func:`information_flow`)."""
        self.fuses, self.sends_estimates, self.shares = information_flow(sc, ctrl, self.target_filter)
        if self.shares and sc.message_dim < MESSAGE_DIM:
            raise ValueError(f"feedforward='estimate' shares the target's velocity and acceleration over the broadcast "
                             f"channel: the scenario needs message_dim >= {MESSAGE_DIM}, got {sc.message_dim}; or fly "
                             f"Eq. 4.7's feedforward, ControllerConfig(feedforward='thesis')")

    # -- public API --------------------------------------------------------------------------
    def reset(self) -> None:
        """Forget all internal state (filters, estimates); episodes restarting are also detected
        automatically from the observation's time entry."""
        self._batch = None

    def act(self, observations: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Actions for a PettingZoo observation dict (all agents of one episode)."""
        missing = [a for a in self.agents if a not in observations]
        if missing:
            raise ValueError(f"observations must hold every agent {self.agents}; missing {missing}")
        obs = np.stack([np.asarray(observations[a], dtype=float) for a in self.agents])[None]
        actions = self.act_batch(obs)[0]
        return {a: actions[i].astype(np.float32) for i, a in enumerate(self.agents)}

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        """Actions ``(B, N, 3 + message_dim)`` for observations ``(B, N, D)``."""
        obs = np.asarray(obs, dtype=float)
        if obs.ndim != 3 or obs.shape[1:] != (self.n, self.layout.size):
            raise ValueError(f"obs must have shape (B, {self.n}, {self.layout.size}), got {obs.shape}")
        if not np.all(np.isfinite(obs)):
            raise ValueError("obs must be finite (observations never hold NaN/inf)")
        if self._batch != obs.shape[0]:
            self._allocate(obs.shape[0])
        r = self._read(obs)
        own, ref_pos, ref_vel, ref_acc, pinned = self._reference(r)
        lost = self._lost(r, pinned)
        if lost.any():  # the mission's nominal target, dead-reckoned, stands in for an estimate
            prior = self._mission_target(r.t)
            ref_pos, ref_vel, ref_acc = (np.where(lost[..., None], p[:, None, :], ref)
                                         for p, ref in zip(prior, (ref_pos, ref_vel, ref_acc)))
        offset = self._offset(r, pinned)
        if self.controller.standoff > 0:
            offset = self._standoff(own, pinned | lost, ref_pos, offset)
        if self.cooperative:
            command = self._cooperative_command(r, own, pinned, lost, offset, ref_pos, ref_vel, ref_acc)
        else:
            pinned = pinned | lost
            heading, rate = self._target_heading(own, pinned, ref_vel, ref_acc)
            if heading is not None:
                offset = heading_offsets(offset, heading)
                speed = offset_rate(offset, rate)
                ref_vel, ref_acc = ref_vel + speed, ref_acc + offset_rate(speed, rate)
            command = self._single_command(own, pinned, offset, ref_pos, ref_vel, ref_acc)
        sc = self.scenario
        actions = np.zeros(own.shape[:2] + (COMMAND_DIM + sc.message_dim,))
        actions[..., :COMMAND_DIM] = sc.action_limits.action_from_command(sc.chaser, command, own[..., CHI])
        if self.sends_estimates:  # the estimate one period ahead: when the neighbours will read it
            f = self._filters
            actions[..., COMMAND_DIM : COMMAND_DIM + ESTIMATE_MESSAGE_DIM] = encode_estimate(
                *f.target.ahead(r.t), f.target_started)
        if self.shares:
            half = COMMAND_DIM + MESSAGE_DIM // 2
            actions[..., COMMAND_DIM:half] = np.clip(self._vel_hat / MESSAGE_SPEED_SCALE, -1, 1)
            actions[..., half : COMMAND_DIM + MESSAGE_DIM] = np.clip(self._acc_hat / MESSAGE_ACCEL_SCALE, -1, 1)
        self._course = own[..., CHI]
        self.applied(actions)
        return actions

    def applied(self, actions: np.ndarray) -> None:
        """Tell the policy which actions ``(B, N, A)`` were actually sent after its last
        :meth:`act_batch` (residual RL corrects them), so its own-state EKF predicts with them."""
        sc = self.scenario
        self._last_command = sc.chaser.saturate(sc.action_limits.command_from_action(sc.chaser, actions, self._course))

    @property
    def filters(self) -> NavigationFilters | None:
        """The policy's own EKFs in measurement mode, from its first ``act_batch`` on (None in the
        other modes): the estimates and covariances it acts on, e.g. for NEES studies."""
        return self._filters

    # -- one step, in parts ------------------------------------------------------------------
    def _read(self, obs: np.ndarray) -> _Reading:
        lay, sc = self.layout, self.scenario
        own_obs, tgt, nb = lay.split(obs)
        frac = own_obs[:, 0, lay.own.start("time")]
        own = np.empty(own_obs.shape[:-1] + (STATE_DIM,))
        own[..., :3] = lay.own.decode(own_obs, "position")
        own[..., V] = lay.own.decode(own_obs, "speed")[..., 0]
        own[..., GAMMA] = np.arctan2(own_obs[..., lay.own.start("sin_gamma")], own_obs[..., lay.own.start("cos_gamma")])
        own[..., CHI] = np.arctan2(own_obs[..., lay.own.start("sin_chi")], own_obs[..., lay.own.start("cos_chi")])
        measured = tgt[..., lay.measured_index] > 0.5 if lay.sensor_flags else None
        gps_fresh = own_obs[..., lay.gps_valid_index] > 0.5 if lay.sensor_flags else None
        return _Reading(frac * sc.max_steps * sc.dt, frac == 0.0, own, own_obs,
                        tgt[..., lay.target.start("mask")] > 0.5, measured, gps_fresh, tgt, nb)

    def _reference(self, r: _Reading):
        """Own state and the target's position, velocity, acceleration as the agent knows them;
        ``measurement`` mode runs the policy's own EKFs (an agent without a target estimate acts
        as unpinned)."""
        if self.scenario.obs_mode.observes_readings:
            own, ref_pos, ref_vel, ref_acc = self._filter(r)
            holds = self._filters.target_started
            return own, ref_pos, ref_vel, ref_acc, holds if self.fuses else r.pinned & holds
        T = self.layout.target
        own = r.own
        ref_pos = own[..., :3] + T.decode(r.target, "rel_position")
        ref_vel = velocity(own) + T.decode(r.target, "rel_velocity")
        return own, ref_pos, ref_vel, T.decode(r.target, "acceleration"), r.pinned

    def _offset(self, r: _Reading, pinned: np.ndarray) -> np.ndarray:
        """The agents' formation offsets; under sensor faults a pinned agent whose seeker has not
        seen the target for :data:`REACQUIRE_AFTER` seconds flies at its target estimate (offset
        0), which brings the target into its seeker's view."""
        offset = self.layout.own.decode(r.own_block, "offset")
        if r.measured is not None:
            self._unseen = np.where(r.fresh[:, None] | r.measured, 0.0, self._unseen + self.scenario.dt)
            measures = self._pinning.at(r.t)[1] > 0  # agents whose seeker the graph uses
            blindfolded = pinned & measures & (self._unseen > REACQUIRE_AFTER)
            offset = np.where(blindfolded[..., None], 0.0, offset)
        return offset

    def _standoff(self, own: np.ndarray, known: np.ndarray, ref_pos: np.ndarray, offset: np.ndarray) -> np.ndarray:
        """Slots nearer the target estimate than ``controller.standoff`` moved out to that distance on
        the line of sight from the estimate to the agent, for the agents that know the target (``known``)."""
        standoff = self.controller.standoff
        sight = own[..., :3] - ref_pos
        distance = np.linalg.norm(sight, axis=-1, keepdims=True)
        near = known[..., None] & (np.linalg.norm(offset, axis=-1, keepdims=True) < standoff) & (distance > 0)
        return np.where(near, standoff * sight / np.where(distance > 0, distance, 1.0), offset)

    def _target_heading(self, own, pinned, ref_vel, ref_acc):
        """Heading-frame slots (``formation_frame="heading"``): each agent's estimate of the target's
        course and turn rate ``(B, N)`` -- from its target estimate, or, not knowing the target, the
        velocity the consensus spreads (if shared) else its own course with no turn; ``(None, None)``
        for world-frame slots."""
        if self.scenario.formation_frame is not FormationFrame.HEADING:
            return None, None
        vel = ref_vel if not self.shares else np.where(pinned[..., None], ref_vel, self._vel_hat)
        acc = ref_acc if not self.shares else np.where(pinned[..., None], ref_acc, self._acc_hat)
        known = pinned | (self.shares & (np.linalg.norm(vel[..., :2], axis=-1) > 0))
        heading = np.where(known, np.arctan2(vel[..., 1], vel[..., 0]), own[..., CHI])
        return heading, np.where(known, turn_rate(vel, acc), 0.0)

    def _lost(self, r: _Reading, pinned: np.ndarray) -> np.ndarray:
        """Agents ``(B, N)`` that have not held a target estimate since their episode began -- with
        fusion, whoever holds one shares it, so nobody in reach has -- and, in the thesis's flow
        (no fusion: unpinned agents never hold one and follow their neighbours), have heard no
        neighbour either: they fly to their slot about :meth:`_mission_target` until then."""
        self._acquired = np.where(r.fresh[:, None], False, self._acquired) | pinned
        if not self.fuses:
            self._acquired |= np.any(r.neighbors[..., self.layout.neighbor.start("mask")] > 0.5, axis=-1)
        return ~self._acquired

    def _mission_target(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The target as the mission plans it: the scenario's nominal initial target state
        dead-reckoned at constant velocity to times ``t`` (B,); ``(position, velocity,
        acceleration)``, each ``(B, 3)``."""
        nominal = np.asarray(self.scenario.initial.target)
        vel = velocity(nominal)
        return nominal[:3] + t[:, None] * vel, np.broadcast_to(vel, t.shape + (3,)), np.zeros(t.shape + (3,))

    def _cooperative_command(self, r: _Reading, own, pinned, lost, offset, ref_pos, ref_vel, ref_acc) -> np.ndarray:
        """Section 4.2's consensus backstepping on what the neighbour slots hold (stale packets
        extrapolated and down-weighted), feeding forward the distributed target estimate; a
        ``lost`` agent (:meth:`_lost`) is pinned to the mission's nominal target instead."""
        N = self.layout.neighbor
        nb = r.neighbors
        pin = pinned.astype(float)
        linked = nb[..., N.start("mask")] > 0.5
        # neighbour slots are relative to the observing agent's own *reading*
        nb_pos = r.own[..., None, :3] + N.decode(nb, "rel_position")
        nb_vel = velocity(r.own)[..., None, :] + N.decode(nb, "rel_velocity")
        age = N.decode(nb, "age")[..., 0] if "age" in N else None
        if age is not None:
            nb_pos = nb_pos + age[..., None] * nb_vel  # a stale packet, extrapolated to now
        neighbors = state_from_kinematics(nb_pos, nb_vel)
        neighbor_offsets = offset[..., None, :] + N.decode(nb, "rel_offset")
        heading, rate = self._target_heading(own, pinned | lost, ref_vel, ref_acc)
        rates = None
        if heading is not None:  # slots in the target's heading frame, as each agent estimates it
            offset = heading_offsets(offset, heading)
            neighbor_offsets = heading_offsets(neighbor_offsets, heading[..., None])
            rates = (offset_rate(offset, rate), offset_rate(neighbor_offsets, rate[..., None]))
        weights = linked.astype(float)
        if age is not None:
            weights = weights * np.exp(-((age / STALE_AGE) ** 2))  # trust fades with the packet's age
        if self.shares:
            ff_vel, ff_acc = self._share_estimate(r, nb, linked, weights, pin, age, ref_vel, ref_acc)
        else:
            ff_vel, ff_acc = pin[..., None] * ref_vel, pin[..., None] * ref_acc
        if lost.any():  # nobody heard: nothing to agree with, track the mission's target
            pin = np.where(lost, 1.0, pin)
            ff_vel, ff_acc = (np.where(lost[..., None], ref, ff) for ref, ff in ((ref_vel, ff_vel), (ref_acc, ff_acc)))
        if rates is not None:
            ff_vel, ff_acc = ff_vel + rates[0], ff_acc + offset_rate(rates[0], rate)
        if self.collision_avoidance is not None:
            ff_vel = ff_vel + self._repulsion(own[..., :3], nb_pos, linked)
        return consensus_autopilot(own, neighbors, weights, pin, ref_pos, ref_vel, ref_acc, ff_vel, ff_acc, offset,
                                   neighbor_offsets, self._gains, self._c, literal_bias=self.controller.literal_bias,
                                   offset_rates=rates)

    def _share_estimate(self, r: _Reading, nb, linked, weights, pin, age, ref_vel, ref_acc):
        """One step of the distributed target-velocity/acceleration estimate from the neighbours'
        broadcasts (:func:`~.consensus.consensus_target_estimate`); returns the feedforward."""
        sc = self.scenario
        msg = nb[..., self.layout.neighbor["message"]][..., :MESSAGE_DIM]
        msg_vel = msg[..., : MESSAGE_DIM // 2] * MESSAGE_SPEED_SCALE
        msg_acc = msg[..., MESSAGE_DIM // 2 : MESSAGE_DIM] * MESSAGE_ACCEL_SCALE
        if age is not None:
            msg_vel = msg_vel + age[..., None] * msg_acc
        self._vel_hat[r.fresh] = 0.0
        self._acc_hat[r.fresh] = 0.0
        vel_hat, acc_hat = consensus_target_estimate(self._vel_hat, self._acc_hat, msg_vel, msg_acc, weights, pin,
                                                     ref_vel, ref_acc, sc.dt)
        if age is not None:
            # an agent cut off from everyone (radio failure, out of range) dead-reckons its
            # estimate with a decaying acceleration rather than integrating a stale one
            blind = (pin == 0) & ~np.any(linked, axis=-1)
            acc_hat = np.where(blind[..., None], acc_hat * np.exp(-sc.dt / BLIND_DECAY), acc_hat)
        self._vel_hat, self._acc_hat = vel_hat, acc_hat
        return vel_hat, acc_hat

    def _single_command(self, own, pinned, offset, ref_pos, ref_vel, ref_acc) -> np.ndarray:
        """Section 3.1's backstepping (Case 1 or 2) towards the slot; an unpinned single chaser has
        no reference and holds speed and course."""
        sc = self.scenario
        args = (own, ref_pos + offset, ref_vel, ref_acc, self._gains)
        if sc.chaser.model is Model.AUTOPILOT:
            command = backstepping_autopilot(*args, self._c)
        else:
            command = backstepping_acceleration(*args, self._c[..., 0])
        hold = np.stack((own[..., V], np.zeros_like(own[..., V]), own[..., CHI]), axis=-1)
        if sc.chaser.model is Model.ACCELERATION:
            hold[..., 1:] = 0.0
        return np.where(pinned[..., None], command, hold)

    def _repulsion(self, position: np.ndarray, neighbor_positions: np.ndarray, linked: np.ndarray) -> np.ndarray:
        """Collision-avoidance velocity ``(..., 3)``: ``k (R - d) (p_i - p_j) / d`` summed over the
        heard neighbours closer than ``R`` (bounded by ``k R`` each, also as ``d -> 0``)."""
        gap = position[..., None, :] - neighbor_positions
        d = np.linalg.norm(gap, axis=-1)
        radius = self.collision_avoidance
        push = np.where(linked & (d < radius), self.avoidance_gain * (radius - d) / np.maximum(d, 1e-6), 0.0)
        return np.sum(push[..., None] * gap, axis=-2)

    # -- internals ---------------------------------------------------------------------------
    def _allocate(self, B: int) -> None:
        self._batch = B
        self._vel_hat = np.zeros((B, self.n, 3))
        self._acc_hat = np.zeros((B, self.n, 3))
        self._last_command = np.zeros((B, self.n, 3))
        sc = self.scenario
        faulty = sc.link_faults is not None or sc.sensor_faults is not None
        self._filters = (NavigationFilters(sc, (B, self.n), self.target_filter, self.known_target_input,
                                           outlier_gate=self.outlier_gate, repair=faulty)
                         if sc.obs_mode.observes_readings else None)
        self._started = np.zeros(B, dtype=bool)
        self._unseen = np.zeros((B, self.n))  # seconds since each agent's seeker last measured
        self._acquired = np.zeros((B, self.n), dtype=bool)  # has held an estimate (without fusion: or heard someone)
        self._pinning = TopologySchedule(sc.topology, B)
        self._slot_age = np.full((B, self.n, self.layout.n_neighbors), np.inf)  # the neighbour slots' ages a step ago

    def _filter(self, r: _Reading):
        """Measurement mode: own and target EKFs on the observed readings (``measured``,
        ``gps_fresh``: which readings exist, under sensor faults)."""
        f, T = self._filters, self.layout.target
        seeker = np.stack([T.decode(r.target, name)[..., 0] for name in ("range", "azimuth", "elevation")], axis=-1)
        restart = r.fresh | ~self._started
        if not np.all(restart):
            f.predict(self._last_command, r.t - self.scenario.dt)  # the period that just ended
            f.update(r.own, seeker, r.pinned, episodes=~restart, target_prior=self.target_prior,
                     gps_valid=r.gps_fresh, seeker_valid=r.measured)
        idx = np.flatnonzero(restart)
        if len(idx):
            prior = None
            if self.own_prior is not None:
                prior = (np.broadcast_to(self.own_prior[0], (len(idx), self.n, STATE_DIM)), self.own_prior[1])
            f.reset(idx, r.own[idx], prior)
            start = r.pinned & restart[:, None]
            if r.measured is not None:
                start &= r.measured
            f.start_target(start, seeker, self.target_prior)
            self._started[idx] = True
        if self.sends_estimates:
            self._fuse_messages(r, restart)
        return (f.own_state, *f.target_kinematics(r.t))

    def _fuse_messages(self, r: _Reading, restart: np.ndarray) -> None:
        """Covariance-intersect the target estimates the neighbour slots carry (predicted by their
        senders to the period after they were sent), each once: with link faults a slot keeps its last
        packet, which is fused when it arrives (its age did not grow), extrapolated over its age."""
        N, f, dt = self.layout.neighbor, self._filters, self.scenario.dt
        nb = r.neighbors
        means, covs, held = decode_estimate(nb[..., N["message"]])
        heard = held & (nb[..., N.start("mask")] > 0.5) & ~restart[:, None, None]
        age = N.decode(nb, "age")[..., 0] if "age" in N else np.zeros(heard.shape)
        if "age" in N:
            fresh = restart[:, None, None] | ~(age > self._slot_age + 0.5 * dt)
            self._slot_age = np.where(heard, age, np.inf)
            heard &= fresh
        if not heard.any():
            return
        periods = np.rint(age[heard] / dt).astype(np.int64)
        x, P = f.target.extrapolate(means[heard], covs[heard], periods,
                                    np.broadcast_to(r.t[:, None, None], heard.shape)[heard])
        means[heard], covs[heard] = x, P
        f.fuse(means, covs, heard)
