"""The PettingZoo ParallelEnv: N chaser UAVs tracking a maneuvering target over a communication graph."""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from pettingzoo import ParallelEnv
from pettingzoo.utils.conversions import parallel_to_aec_wrapper
from pettingzoo.utils.wrappers import OrderEnforcingWrapper

from ..checks import observation_dtype
from ..scenarios import DEFAULT_SCENARIO, Scenario, make_scenario
from ..sim.actions import check_actions
from ..sim.observations import OBS_BOUND
from ..sim.state import CHI
from ..world import PursuitWorld, StepInfo
from ..sim.agents import TARGET_AGENT, agent_names
from ..sim.targets.agent import TARGET_ACTION_DIM, target_reward


def check_agent_action(action: Any, agent: str, dim: int) -> np.ndarray:
    """``agent``'s action as a float64 ``(dim,)`` array, or the error of
    :func:`~uav_pursuit_env.sim.actions.check_actions` naming the agent."""
    return check_actions(action, (dim,), "(action_dim,)", name=f"action for {agent}")


def stack_actions(actions: dict[str, Any], agents: list[str], dim: int) -> np.ndarray:
    """The agents' actions as one float64 ``(len(agents), dim)`` array, validated once.

    Real NumPy ``(dim,)`` arrays take one vectorised check; anything else, or a non-finite batch,
    goes through :func:`check_agent_action` agent by agent (whose error names the agent)."""
    arrays = [actions[a] for a in agents]
    for x in arrays:
        if type(x) is not np.ndarray or x.shape != (dim,) or x.dtype.kind not in "fiu":
            break
    else:
        batch = np.array(arrays, dtype=np.float64)
        if np.logical_and.reduce(np.isfinite(batch), axis=None):  # ndarray.all() without its Python layer
            return batch
    return np.stack([check_agent_action(x, a, dim) for a, x in zip(agents, arrays)])


class PursuitParallelEnv(ParallelEnv):
    """Cooperative UAV pursuit (PettingZoo ``ParallelEnv``).

    N chasers (``chaser_0 .. chaser_{N-1}``) with the dissertation's point-mass dynamics track a
    maneuvering target. Who hears whom is decided by the communication graph (adjacency ``A``,
    row i lists whom agent i hears) and who hears the target by the pinning gains ``b``; both may
    switch in time. Observations contain only what an agent could know.

    ## Action space
    ``Box(-1, 1, (3 + message_dim,), float32)``; ``message_dim`` is by default what the scenario's
    estimate flow needs (:class:`~uav_pursuit_env.scenarios.config.Scenario`): 0 on the default
    task (``estimate`` mode) and in ``truth`` mode, the target-estimate message in ``measurement``
    mode with fusion. For autopilot chasers (Eq. 2.1):

    | index | meaning | physical range (default) |
    |---|---|---|
    | 0 | speed command v_c | ``action_limits.speed`` (4 - 40 m/s), affine |
    | 1 | flight-path command gamma_c | ``+-action_limits.gamma`` (60 deg) |
    | 2 | course change chi_c - chi | ``+-action_limits.course_change`` (0.9 pi) |
    | 3.. | message broadcast to the agents that hear this one | delivered in their next observation |

    For acceleration chasers (Eq. 2.6) indices 1, 2 are ``a_h``, ``a_v`` in ``+-action_limits.a_h/a_v``.
    Finite actions outside [-1, 1] are clipped and flagged in ``infos["action_clipped"]``; NaN/inf,
    wrong shape or dtype raise, and so does a tensor that requires grad (``TypeError``: pass
    ``tensor.detach()``). ``action_from_command(agent, command)`` converts physical commands.

    ## Observation space
    ``Box(-1000, 1000, (D,), float32)`` (``obs_dtype="float64"``: float64), laid out by the schema of :mod:`uav_pursuit_env.sim.observations`
    (``env.layout.describe()`` lists every slice): own navigation state, the target block (masked
    unless pinned), and one slot per other chaser (masked unless linked). Modes: ``truth``
    (complete information), ``measurement`` (GPS+IMU and seeker readings), ``estimate`` (env-run
    EKFs; the default task's).

    ## Rewards
    Per agent: ``-distance_weight |p_i - slot_i| / distance_scale - effort_weight |a_i|^2
    - collision_penalty [collided] - ground_penalty [crashed]``, optionally mixed with the team mean;
    a terminating step also charges each agent its distance term for every step left
    (``RewardConfig.terminal_charge``), so ending an episode early never pays.

    ## Starting state
    The scenario's nominal initial states plus uniform perturbations (``InitialConditions``).

    ## Episode end
    Terminated for all agents when a chaser hits the ground (``ground_altitude``) or two chasers
    come closer than ``collision_radius`` (each when enabled); truncated at ``max_steps``.

    ## Faults
    ``faults=FaultConfig(links=LinkFaults(...), sensors=SensorFaults(...))`` (see
    :mod:`uav_pursuit_env.scenarios.config`): lossy, delayed, range-limited links and failing radios add an
    ``age`` entry to every neighbour slot and ``infos["delivered_adjacency"]`` (the links that
    delivered this period); seeker dropouts, field-of-view and range limits, glint outliers, bias
    and GPS outages add the ``gps_valid`` / ``measured`` flags and ``infos["seeker_measured"]``,
    ``infos["gps_valid"]`` (estimate mode: ``infos["seeker_rejected"]``, the env's outlier gate).

    ## Arguments
    ``scenario`` (preset name or ``Scenario``), ``render_mode`` (``"human"``: ``reset()`` and ``step()``
    update a window; ``"rgb_array"``: ``render()`` returns the frame; ``render()`` before the first
    ``reset()`` or after ``close()`` raises a ``RuntimeError``),
    ``max_cycles`` (alias of ``max_steps``), ``obs_dtype`` (``"float32"``, default, or ``"float64"``:
    the dtype of observations, ``state()`` and their spaces; the world computes in float64 either
    way, so the episodes are the same), and any ``Scenario`` field as a keyword override, plus
    ``n_chasers``.
    """

    metadata = {
        "name": "uav_pursuit_v0",
        "render_modes": ["human", "rgb_array"],
        "render_fps": 20,
        "is_parallelizable": True,
    }

    def __init__(
        self,
        scenario: str | Scenario = DEFAULT_SCENARIO,
        *,
        render_mode: str | None = None,
        max_cycles: int | None = None,
        obs_dtype: str = "float32",
        **overrides: Any,
    ) -> None:
        self.obs_dtype = observation_dtype(obs_dtype)
        if max_cycles is not None:
            if "max_steps" in overrides and overrides["max_steps"] != max_cycles:
                raise ValueError("give max_steps or its alias max_cycles, not both")
            overrides["max_steps"] = max_cycles
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.scenario = make_scenario(scenario, **overrides)
        self.render_mode = render_mode
        self.world = PursuitWorld(self.scenario, batch_size=1)
        self.layout = self.world.layout
        n = self.scenario.n_chasers
        #: The chasers' names; with the target as an agent, ``possible_agents`` ends with :data:`TARGET_AGENT`.
        self.chasers = agent_names(n)
        self.possible_agents = self.chasers + ([TARGET_AGENT] if self.world.target_agent else [])
        self.agents: list[str] = []
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        obs_space = gymnasium.spaces.Box(-OBS_BOUND, OBS_BOUND, (self.layout.size,), self.obs_dtype)
        act_space = gymnasium.spaces.Box(-1.0, 1.0, (self.world.action_dim,), np.float32)
        # one object per agent, returned by identity (PettingZoo's API test checks this)
        self.observation_spaces = {a: obs_space for a in self.chasers}
        self.action_spaces = {a: act_space for a in self.chasers}
        if self.world.target_agent:
            self.observation_spaces[TARGET_AGENT] = gymnasium.spaces.Box(
                -OBS_BOUND, OBS_BOUND, (self.world.target_layout.size,), self.obs_dtype)
            self.action_spaces[TARGET_AGENT] = gymnasium.spaces.Box(-1.0, 1.0, (TARGET_ACTION_DIM,), np.float32)
        self.state_space = gymnasium.spaces.Box(-OBS_BOUND, OBS_BOUND, (self.world.state_dim,), self.obs_dtype)
        self._seeded = False
        self._renderer = None
        self._closed = False

    # -- PettingZoo API ----------------------------------------------------------------------
    def observation_space(self, agent: str) -> gymnasium.spaces.Box:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> gymnasium.spaces.Box:
        return self.action_spaces[agent]

    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None or not self._seeded:
            self.world.seed(seed)
            self._seeded = True
        obs = self.world.reset()[0].astype(self.obs_dtype)
        self.agents = self.possible_agents[:]
        self._closed = False
        if self._renderer is not None:
            self._renderer.reset()
        infos = self._infos(self.world.info())
        self._record_frame()
        observations = dict(zip(self.chasers, obs))
        if self.world.target_agent:
            observations[TARGET_AGENT] = self.world.observe_target()[0].astype(self.obs_dtype)
        return observations, infos

    def step(self, actions: dict[str, Any]):
        if not self.agents:
            raise RuntimeError("step() called on an episode that has ended (or never started): call reset() first")
        if not isinstance(actions, dict):
            raise TypeError(f"actions must be a dict mapping agent names to actions, got {type(actions).__name__}")
        if actions.keys() != set(self.agents):
            missing = [a for a in self.agents if a not in actions]
            extra = [a for a in actions if a not in self.agents]
            raise ValueError(f"actions must have exactly one entry per live agent {self.agents}; "
                             f"missing {missing}, unexpected {extra}")
        batch = stack_actions(actions, self.chasers, self.world.action_dim)
        target = stack_actions(actions, [TARGET_AGENT], TARGET_ACTION_DIM) if self.world.target_agent else None
        obs, rewards, terminated, truncated, info = self.world.step(batch[None], target_actions=target, validated=True)
        agents = self.agents
        observations = dict(zip(self.chasers, obs[0].astype(self.obs_dtype)))
        reward = dict(zip(self.chasers, rewards[0].tolist()))
        if target is not None:
            observations[TARGET_AGENT] = self.world.observe_target()[0].astype(self.obs_dtype)
            reward[TARGET_AGENT] = float(target_reward(rewards)[0])
        terminations = dict.fromkeys(agents, bool(terminated[0]))
        truncations = dict.fromkeys(agents, bool(truncated[0]))
        infos = self._infos(info)
        if terminated[0] or truncated[0]:
            self.agents = []
        self._record_frame()
        return observations, reward, terminations, truncations, infos

    def _infos(self, info: StepInfo) -> dict[str, dict[str, Any]]:
        """Per-agent infos of episode 0's diagnostics; every array is the agent's own copy. With bounded
        neighbour slots an agent's ``heard`` (the chasers in its slots) stands in for the graph's
        ``adjacency``, whose copy per agent would make a step's infos grow as N^3."""
        adjacency = info.adjacency[0]
        heard = self.world.observed_slots[0] if self.world.scenario.neighbor_slots is not None else None
        delivered = None if info.delivered is None else info.delivered[0]
        out = {}
        # one conversion per field (Python floats and bools), not one per agent and field
        rows = zip(info.distance_to_slot[0].tolist(), info.distance_to_target[0].tolist(),
                   info.action_clipped[0].tolist(), info.command_saturated[0].tolist(), info.collided[0].tolist(),
                   info.crashed[0].tolist(), (info.pinning[0] > 0).tolist(), info.effort[0].tolist())
        if self.world.target_agent:
            out[TARGET_AGENT] = {"distance_to_chasers": info.distance_to_target[0].copy()}
        for i, (a, (d_slot, d_target, clipped, saturated, collided, crashed, pinned, effort)) in enumerate(
                zip(self.chasers, rows)):
            out[a] = {
                "distance_to_slot": d_slot,
                "distance_to_target": d_target,
                "slot_error": info.slot_error[0, i].copy(),
                "action_clipped": clipped,
                "command_saturated": saturated,
                "collided": collided,
                "crashed": crashed,
                "pinned": pinned,
                **({"adjacency": adjacency.copy()} if heard is None else {"heard": heard[i].copy()}),
                "effort": effort,
            }
            if info.own_nees is not None:
                out[a]["own_estimation_error"] = info.own_error[0, i].copy()
                out[a]["own_nees"] = float(info.own_nees[0, i])
                if np.isfinite(info.target_nees[0, i]):  # only agents holding a target estimate
                    out[a]["target_estimation_error"] = info.target_error[0, i].copy()
                    out[a]["target_nees"] = float(info.target_nees[0, i])
            if delivered is not None:  # link faults: the links that delivered this period
                out[a]["delivered_adjacency"] = delivered.copy()
            if info.seeker_measured is not None:  # sensor faults
                out[a]["seeker_measured"] = bool(info.seeker_measured[0, i])
                out[a]["gps_valid"] = bool(info.gps_valid[0, i])
                if info.seeker_rejected is not None:
                    out[a]["seeker_rejected"] = bool(info.seeker_rejected[0, i])
        return out

    def state(self) -> np.ndarray:
        return self.world.state()[0].astype(self.obs_dtype)

    # -- helpers -------------------------------------------------------------------------------
    def action_from_command(self, agent: str, command: np.ndarray, course: float | None = None) -> np.ndarray:
        """The normalised action that makes ``agent`` fly the physical ``command`` (clipped to [-1, 1]).

        For autopilot chasers the course part is relative to the course ``course`` (default: the
        agent's current true course; a policy passes its own estimate).
        """
        if agent not in self.chasers:
            raise ValueError(f"agent must be one of the chasers {self.chasers}, got {agent!r} (the target's action is "
                             "its Eq. 2.6 command scaled to [-1, 1]: AgentTarget)")
        i = self._index[agent]
        chi = self.world.chasers[0, i, CHI] if course is None else course
        return self.world.action_from_command(np.asarray(command, float), chi).astype(np.float32)

    # -- rendering -----------------------------------------------------------------------------
    def _record_frame(self) -> None:
        """Record the scene for rendering; in ``human`` mode also draw it into the window (Gymnasium's
        convention: ``reset()`` and ``step()`` render, no ``render()`` call needed)."""
        if self.render_mode is None:
            return
        if self._renderer is None:
            from .render import SceneRenderer

            self._renderer = SceneRenderer(self.scenario)
        self._renderer.record(self.world)
        if self.render_mode == "human":
            self._renderer.show(self._renderer.draw())

    def render(self):
        """The current frame (``rgb_array``) or a window update (``human``, which ``reset()`` and
        ``step()`` already do); ``None`` without a render mode. Before the first ``reset()``, or after ``close()`` until the next ``reset()``,
        there is no scene to draw: a ``RuntimeError`` says so."""
        if self.render_mode is None:
            gymnasium.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        if self._renderer is None:
            when = "after close()" if self._closed else "before reset()"
            raise RuntimeError(f"render() called {when}: there is no episode to draw; call reset() first")
        frame = self._renderer.draw()
        if self.render_mode == "rgb_array":
            return frame
        self._renderer.show(frame)
        return None

    def close(self) -> None:
        """Close the renderer (and its window); ``render()`` then needs a new ``reset()``."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        self._closed = True


def parallel_env(scenario: str | Scenario = DEFAULT_SCENARIO, **kwargs: Any) -> PursuitParallelEnv:
    """The PettingZoo ParallelEnv (see :class:`PursuitParallelEnv`)."""
    return PursuitParallelEnv(scenario, **kwargs)


class PursuitAECEnv(parallel_to_aec_wrapper):
    """The AEC view of :class:`PursuitParallelEnv` (PettingZoo's conversion: the agents act in
    turn, the parallel env steps when the last one has), checking each agent's action when it is
    given: a rejected action raises at once, in the parallel env's words
    (:func:`check_agent_action`), and is not kept, so the agent is still the one to act."""

    def step(self, action: Any) -> None:
        agent = self.agent_selection
        if not (self.terminations[agent] or self.truncations[agent]):
            action = check_agent_action(action, agent, self.env.action_space(agent).shape[0])
        super().step(action)


def raw_env(scenario: str | Scenario = DEFAULT_SCENARIO, **kwargs: Any) -> OrderEnforcingWrapper:
    """The AEC env, PettingZoo style: :class:`PursuitAECEnv` of ``parallel_env(...)`` in
    PettingZoo's ``OrderEnforcingWrapper`` (what ``parallel_to_aec`` builds)."""
    return OrderEnforcingWrapper(PursuitAECEnv(PursuitParallelEnv(scenario, **kwargs)))


env = raw_env
