"""The single-agent Gymnasium envs: one chaser (Chapter 3's problem,
``gymnasium.make("uav_pursuit_env/Pursuit-v0")``), and the evader of the pursuit-evasion game
against a frozen team of chasers (``gymnasium.make("uav_pursuit_env/Evader-v0")``)."""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np

from .parallel import PursuitParallelEnv
from ..checks import batch_policy
from ..control.scripted import ScriptedPolicy
from ..scenarios.config import Scenario
from ..sim.agents import TARGET_AGENT


class PursuitEnv(gymnasium.Env):
    """One chaser UAV tracking a maneuvering target (Gymnasium ``Env``).

    The single-agent view of :class:`~uav_pursuit_env.envs.parallel.PursuitParallelEnv` with one chaser,
    which is pinned (it always hears the target). Spaces, reward, starting state and episode end
    are those of the ParallelEnv (see its docstring); the default scenario is ``"pursuit"``:
    Section 3.1's initial geometry, randomised, a target flying random piecewise-constant maneuvers,
    complete information (``obs_mode="truth"``), 20 s episodes.

    ## Arguments
    ``scenario`` (preset name or ``Scenario`` with one chaser), ``render_mode``, ``obs_dtype``
    (``"float32"``, default, or ``"float64"``), and any ``Scenario`` field as a keyword override
    (e.g. ``obs_mode="measurement"``, ``max_steps=800``).

    ## Registration
    ``gymnasium.make`` adds a ``TimeLimit`` of the registered ``max_episode_steps``, the default
    ``max_steps`` (400), so the two truncate on the same step; with ``max_steps=K`` pass
    ``max_episode_steps=K`` too. ``gymnasium.make_vec`` builds
    :class:`~uav_pursuit_env.envs.vector.PursuitGymVectorEnv` (:func:`~uav_pursuit_env.envs.vector.make_gym_vector_env`).
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 20}

    def __init__(self, scenario: str | Scenario = "pursuit", render_mode: str | None = None,
                 obs_dtype: str = "float32", **overrides: Any) -> None:
        self._env = PursuitParallelEnv(scenario, render_mode=render_mode, obs_dtype=obs_dtype, **overrides)
        if self._env.scenario.n_chasers != 1:
            raise ValueError(f"the Gymnasium env needs a one-chaser scenario, got {self._env.scenario.n_chasers} chasers")
        if self._env.world.target_agent:
            raise ValueError("the Gymnasium chaser env flies a target program; its scenario has the target as an agent "
                             "(AgentTarget): use the PettingZoo env, or EvaderEnv for the target's view")
        self._agent = self._env.possible_agents[0]
        self.render_mode = render_mode
        self.observation_space = self._env.observation_space(self._agent)
        self.action_space = self._env.action_space(self._agent)

    @property
    def scenario(self) -> Scenario:
        return self._env.scenario

    @property
    def layout(self):
        return self._env.layout

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        obs, infos = self._env.reset(seed=seed, options=options)
        return obs[self._agent], infos[self._agent]

    def step(self, action: np.ndarray):
        obs, rewards, terms, truncs, infos = self._env.step({self._agent: action})
        a = self._agent
        return obs[a], rewards[a], terms[a], truncs[a], infos[a]

    def action_from_command(self, command: np.ndarray, course: float | None = None) -> np.ndarray:
        """See :meth:`PursuitParallelEnv.action_from_command`."""
        return self._env.action_from_command(self._agent, command, course)

    def render(self):
        """The current frame; before ``reset()`` or after ``close()`` a ``RuntimeError`` (no scene to draw)."""
        return self._env.render()

    def close(self) -> None:
        self._env.close()


class EvaderEnv(gymnasium.Env):
    """The evader of the pursuit-evasion game (Gymnasium ``Env``): ``target_0`` of a scenario whose
    target is an agent (default ``"pursuit_evasion"``), the chasers flown by a frozen policy inside.

    Observation, action and reward are ``target_0``'s in :class:`PursuitParallelEnv`: the target's
    own state and the chasers its sensor detects (:mod:`uav_pursuit_env.sim.target_view`), its
    Eq. 2.6 command in ``[-1, 1]^3`` (:class:`~uav_pursuit_env.sim.targets.AgentTarget`), the
    negative of the chasers' mean reward. Episodes end as the ParallelEnv's do.

    ## Arguments
    ``scenario``, ``chasers`` (the chasers' policy: anything with ``act_batch(obs (B, N, D)) ->
    (B, N, A)`` and optionally ``reset()``; default the scripted policy,
    :class:`~uav_pursuit_env.control.scripted.ScriptedPolicy`), ``render_mode``, ``obs_dtype`` and
    any ``Scenario`` field as a keyword override.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 20}

    def __init__(self, scenario: str | Scenario = "pursuit_evasion", chasers: Any = None,
                 render_mode: str | None = None, obs_dtype: str = "float32", **overrides: Any) -> None:
        self._env = PursuitParallelEnv(scenario, render_mode=render_mode, obs_dtype=obs_dtype, **overrides)
        if not self._env.world.target_agent:
            raise ValueError(f"EvaderEnv needs a scenario whose target is an agent (target_program AgentTarget, e.g. "
                             f"'pursuit_evasion'); {self._env.scenario.name!r} flies "
                             f"{type(self._env.scenario.target_program).__name__}")
        self.chasers = (ScriptedPolicy(self._env.scenario) if chasers is None
                        else batch_policy("chasers", chasers, "(obs (B, N, D)) -> actions (B, N, A)"))
        self.render_mode = render_mode
        self.observation_space = self._env.observation_space(TARGET_AGENT)
        self.action_space = self._env.action_space(TARGET_AGENT)
        self._chaser_obs: np.ndarray | None = None

    @property
    def scenario(self) -> Scenario:
        return self._env.scenario

    def _hold(self, observations: dict[str, np.ndarray]) -> np.ndarray:
        """The target's observation; the chasers' policy acts on the world's float64 ones, as in
        the vector env's ``team="target"`` view."""
        self._chaser_obs = self._env.world.observation
        return observations[TARGET_AGENT]

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if callable(getattr(self.chasers, "reset", None)):
            self.chasers.reset()
        obs, infos = self._env.reset(seed=seed, options=options)
        return self._hold(obs), infos[TARGET_AGENT]

    def step(self, action: np.ndarray):
        if self._chaser_obs is None:
            raise RuntimeError("step() called before reset()")
        chaser_actions = np.asarray(self.chasers.act_batch(self._chaser_obs))[0]
        actions = {a: chaser_actions[i] for i, a in enumerate(self._env.chasers)}
        actions[TARGET_AGENT] = action
        obs, rewards, terms, truncs, infos = self._env.step(actions)
        return self._hold(obs), rewards[TARGET_AGENT], terms[TARGET_AGENT], truncs[TARGET_AGENT], infos[TARGET_AGENT]

    def render(self):
        return self._env.render()

    def close(self) -> None:
        self._env.close()
