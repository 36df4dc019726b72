"""The single-chaser Gymnasium env (Chapter 3's problem): ``gymnasium.make("uav_pursuit_env/Pursuit-v0")``."""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np

from .parallel import PursuitParallelEnv
from ..scenarios.config import Scenario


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
