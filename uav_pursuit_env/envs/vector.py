"""Vector envs for RL throughput: B episodes of one :class:`~uav_pursuit_env.world.PursuitWorld`,
with every chaser flattened into its own sub-env so that one policy is shared by all agents.

Sub-env ``k = b * N + i`` is chaser ``i`` of episode ``b``, so ``num_envs = B * N``; observations are
``(B * N, D)`` float32 (``obs_dtype="float64"``: float64) and actions ``(B * N, A)``. An episode
ends for all its N agents together, and finished episodes are reset automatically
(:meth:`_FlatWorld.step`, shared by both views):

* :class:`PursuitVecEnv` -- a Stable-Baselines3 ``VecEnv`` (SB3's same-step autoreset: the returned
  observation is the new episode's first one, the last one is in ``infos[k]["terminal_observation"]``).
* :class:`PursuitGymVectorEnv` -- a Gymnasium 1.x ``VectorEnv`` with ``AutoresetMode.NEXT_STEP``
  (Gymnasium's default, which its observation wrappers require) or ``SAME_STEP``.

Importing this module needs Stable-Baselines3 only for :class:`PursuitVecEnv`; ``import
uav_pursuit_env`` does not import this module.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium
import numpy as np
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from ..checks import batch_policy, observation_dtype, positive_int
from ..scenarios import DEFAULT_SCENARIO, Scenario, make_scenario
from ..sim.actions import check_actions
from ..sim.agents import TEAMS
from ..sim.observations import OBS_BOUND, ObservationLayout
from ..sim.streams import check_seed
from ..sim.targets.agent import TARGET_ACTION_DIM, target_reward
from ..world import PursuitWorld, StepInfo

try:
    from stable_baselines3.common.vec_env.base_vec_env import VecEnv as _SB3VecEnv
    from stable_baselines3.common.vec_env.base_vec_env import VecEnvWrapper as _SB3VecEnvWrapper
except ImportError as _sb3_error:  # SB3 is the optional "rl" extra
    _SB3_IMPORT_ERROR = _sb3_error  # the except clause unbinds _sb3_error

    class _SB3VecEnv:  # type: ignore[no-redef]
        """Stand-in base so that the Gymnasium view works without Stable-Baselines3."""

        def __init__(self, *args: Any, **kwargs: Any) -> None:
            raise ImportError(
                "PursuitVecEnv needs stable-baselines3: pip install 'uav-pursuit-env[rl]'"
            ) from _SB3_IMPORT_ERROR

    _SB3VecEnvWrapper = _SB3VecEnv


VEC_AXES = "(num_envs, action_dim)"


@dataclass
class Transition:
    """One step of all ``B * N`` sub-envs, after any auto-reset.

    ``obs`` (B*N, D) in the view's ``obs_dtype``; ``rewards`` (B*N,) float64; ``terminated`` / ``truncated`` (B*N,) bool;
    ``finished`` (B,) episodes that ended at this step. When any did, ``episode_return`` (B*N,) and
    ``episode_length`` (B,) hold the returns and lengths so far (those of the finished episodes are
    their final statistics) and, in same-step mode, ``final_obs`` (M*N, D) the last
    observations of the M finished episodes' agents, in sub-env order; otherwise these are None.
    ``info`` is the world's :class:`StepInfo` of this step.
    """

    obs: np.ndarray
    rewards: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    finished: np.ndarray
    final_obs: np.ndarray | None
    episode_return: np.ndarray | None
    episode_length: np.ndarray | None
    info: StepInfo


def checked_opponent(opponent: Any, world: PursuitWorld, team: str) -> Any:
    """The frozen policy of the other team of a vector env whose sub-envs are ``team``: for the
    chasers, the target agent's (``act_batch(target_obs (B, D)) -> (B, 3)``), required where the
    target is an agent and refused elsewhere; for the target, the chasers'
    (``act_batch(obs (B, N, D)) -> (B, N, A)``, e.g. the scripted policy), always required. Either
    may have ``reset()``. A ``ValueError`` / ``TypeError`` naming ``team`` or ``opponent`` otherwise."""
    if team not in TEAMS:
        raise ValueError(f"team must be one of {TEAMS}, got {team!r}")
    if team == "target" and not world.target_agent:
        raise ValueError(f"team='target' trains the target agent; scenario {world.scenario.name!r} flies "
                         f"{type(world.scenario.target_program).__name__} (a target agent is an AgentTarget, "
                         "e.g. scenario 'pursuit_evasion')")
    needed = world.target_agent
    if needed and opponent is None:
        other = ("the target's policy (act_batch(target_obs (B, D)) -> (B, 3))" if team == "chasers"
                 else "the chasers' policy (act_batch(obs (B, N, D)) -> (B, N, A)), e.g. ScriptedPolicy(scenario)")
        raise ValueError(f"scenario {world.scenario.name!r} has the target as an agent (AgentTarget): a vector env of "
                         f"the {team} needs opponent=, {other}")
    if not needed and opponent is not None:
        raise ValueError(f"opponent= plays the other team of a pursuit-evasion game; scenario "
                         f"{world.scenario.name!r} flies {type(world.scenario.target_program).__name__}, no target agent")
    return None if opponent is None else batch_policy("opponent", opponent, "(observations) -> actions")


class _FlatWorld:
    """A :class:`PursuitWorld` of ``num_episodes`` episodes seen as ``B * n`` agent sub-envs: the
    chasers' (``n = N``) or, in a pursuit-evasion game with ``team="target"``, the targets'
    (``n = 1``), the other team played by ``opponent``.

    The one stepping / auto-reset routine of both vector views. ``same_step`` selects the
    autoreset rule: True resets episodes in the step that ends them (SB3, Gymnasium SAME_STEP);
    False resets them in the following step, which the world leaves them frozen for (reward 0,
    not done), and returns their first observation then (Gymnasium NEXT_STEP).
    """

    def __init__(self, scenario: str | Scenario, num_episodes: int, same_step: bool, obs_dtype: str,
                 overrides: dict, opponent: Any = None, team: str = "chasers") -> None:
        num_episodes = positive_int("num_episodes", num_episodes)
        self.obs_dtype = observation_dtype(obs_dtype)
        self.scenario = make_scenario(scenario, **overrides)
        self.world = PursuitWorld(self.scenario, batch_size=num_episodes)
        self.opponent = checked_opponent(opponent, self.world, team)
        self.team = team
        self.num_episodes = B = self.world.batch_size
        self.n_agents = N = self.world.n if team == "chasers" else 1
        self.num_envs = B * N
        self.same_step = same_step
        self.obs_dim = self.world.layout.size if team == "chasers" else self.world.target_layout.size
        action_dim = self.world.action_dim if team == "chasers" else TARGET_ACTION_DIM
        self.action_shape = (self.num_envs, action_dim)
        self.observation_space = gymnasium.spaces.Box(-OBS_BOUND, OBS_BOUND, (self.obs_dim,), self.obs_dtype)
        self.action_space = gymnasium.spaces.Box(-1.0, 1.0, (action_dim,), np.float32)
        self.returns = np.zeros((B, N))
        self.pending = np.zeros(B, dtype=bool)  # next-step mode: episodes to reset at the next step
        self.last_info: StepInfo | None = None

    def _flat(self, chaser_obs: np.ndarray) -> np.ndarray:
        """The team's observations ``(B*n, D)`` now: the chasers' ``chaser_obs`` ``(B, N, D)``, or the
        target agent's (:meth:`~PursuitWorld.observe_target`)."""
        obs = chaser_obs if self.team == "chasers" else self.world.observe_target()
        return obs.reshape(-1, self.obs_dim).astype(self.obs_dtype)

    def reset(self) -> np.ndarray:
        """Start all B episodes; observations ``(B*n, D)`` in ``obs_dtype``."""
        self.returns[:] = 0.0
        self.pending[:] = False
        self.last_info = None
        if callable(getattr(self.opponent, "reset", None)):
            self.opponent.reset()
        return self._flat(self.world.reset())

    def _actions(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """The chasers' ``(B, N, A)`` and the target agent's ``(B, 3)`` (or None) actions of a step:
        the team's ``actions`` ``(B*n, A)``, the other team's from ``opponent``."""
        B, world = self.num_episodes, self.world
        if self.team == "target":
            chasers = check_actions(self.opponent.act_batch(world.observation), (B, world.n, world.action_dim),
                                    "(B, N, action_dim)", "the opponent's actions")
            return chasers, actions.reshape(B, TARGET_ACTION_DIM)
        if self.opponent is None:
            return actions.reshape(B, world.n, -1), None
        target = check_actions(self.opponent.act_batch(world.observe_target()), (B, TARGET_ACTION_DIM), "(B, 3)",
                               "the opponent's actions")
        return actions.reshape(B, world.n, -1), target

    def step(self, actions: np.ndarray) -> Transition:
        """Step every episode under checked ``actions`` ``(B*n, A)`` and auto-reset (see class doc)."""
        N = self.n_agents
        chasers, target = self._actions(actions)
        obs, rewards, terminated, truncated, info = self.world.step(chasers, target_actions=target, validated=True)
        if self.team == "target":
            rewards = target_reward(rewards)[:, None]
        self.last_info = info
        self.returns += rewards
        finished = terminated | truncated
        final_obs = episode_return = episode_length = None
        if finished.any():
            episode_return = self.returns.reshape(-1).copy()
            episode_length = self.world.steps.copy()
            if self.same_step:
                final_obs = self._flat(obs).reshape(self.num_episodes, -1, self.obs_dim)[finished].reshape(-1, self.obs_dim)
        if self.same_step:
            to_reset = finished
        else:
            to_reset, self.pending = self.pending, finished
        if to_reset.any():
            obs = self.world.reset(to_reset)
            self.returns[to_reset] = 0.0
        return Transition(
            obs=self._flat(obs), rewards=rewards.reshape(-1), terminated=np.repeat(terminated, N),
            truncated=np.repeat(truncated, N), finished=finished, final_obs=final_obs,
            episode_return=episode_return, episode_length=episode_length, info=info,
        )


class _Views:
    """What every sub-env of a vector view shares: the world, its scenario and the batch sizes."""

    _core: _FlatWorld

    @property
    def world(self) -> PursuitWorld:
        return self._core.world

    @property
    def scenario(self) -> Scenario:
        return self._core.scenario

    @property
    def layout(self) -> ObservationLayout:
        return self._core.world.layout

    @property
    def num_episodes(self) -> int:
        """B, the number of episodes stepped together (``num_envs = num_episodes * n_agents``)."""
        return self._core.num_episodes

    @property
    def n_agents(self) -> int:
        return self._core.n_agents

    @property
    def last_info(self) -> StepInfo | None:
        """The world's per-step diagnostics ``(B, N, ...)`` of the last step (None after reset)."""
        return self._core.last_info


_NO_SEED = object()


class PursuitVecEnv(_Views, _SB3VecEnv):
    """Stable-Baselines3 ``VecEnv`` over B episodes with agents flattened into sub-envs (parameter sharing).

    ``PursuitVecEnv(scenario, num_episodes=B, seed=None, obs_dtype="float32", **overrides)``: ``scenario``
    is a preset name or a :class:`Scenario`, ``obs_dtype`` ``"float32"`` or ``"float64"``, ``overrides``
    any ``Scenario`` field (plus ``n_chasers``), as for the ParallelEnv. **``num_episodes`` is the number of episodes B; the VecEnv's ``num_envs`` is
    ``B * N``** (one sub-env per chaser, sub-env ``k = b * N + i``). Observations ``(B*N, D)``
    (``obs_dtype``), actions ``(B*N, A)`` in ``Box(-1, 1)``, rewards float32, dones bool.

    Finished episodes are reset in the same step (SB3 semantics): all N agents of an episode are
    done together, ``infos[k]["terminal_observation"]`` is the agent's last observation,
    ``infos[k]["TimeLimit.truncated"]`` is ``truncated and not terminated`` and ``infos[k]["episode"]
    = {"r": return, "l": length}``, so SB3 logs episode statistics without a Monitor; wrapping in
    ``VecMonitor`` (which overwrites ``"episode"`` with its own, timed version) and ``VecNormalize``
    works too. Infos carry nothing else; the per-step diagnostics are :attr:`last_info`.

    Where the target is an agent (``scenario="pursuit_evasion"``, an ``AgentTarget``) the sub-envs
    are one team and ``opponent=`` plays the other, frozen (its ``reset()``, if any, is called at
    :meth:`reset`): with ``team="chasers"`` (default) the opponent's ``act_batch(target_obs (B, D))``
    gives the target's actions ``(B, 3)``; with ``team="target"`` the B targets are the sub-envs
    (rewards: minus the chasers' mean) and the opponent's ``act_batch(obs (B, N, D))`` gives the
    chasers' actions (``ScriptedPolicy(scenario)``, or a trained team). Without an opponent such a
    scenario is refused, and with a target program an ``opponent`` is.

    Seeding: ``seed(s)`` (or ``seed=s`` here) seeds episode ``b`` of the batch with ``s + b`` at the
    next :meth:`reset` (SB3 convention): it is then bit for bit the episode
    ``parallel_env(...).reset(seed=s + b)`` runs alone, and the episodes an auto-reset starts
    continue slot ``b``'s own stream (docs/dissertation.md#seeding). ``get_attr``/``set_attr``/``env_method``
    act on this one object (every sub-env sees the same value); ``set_attr``/``env_method`` take all
    indices only, as the sub-envs cannot differ.
    """

    def __init__(self, scenario: str | Scenario = DEFAULT_SCENARIO, num_episodes: int = 1, seed: int | None = None,
                 obs_dtype: str = "float32", opponent: Any = None, team: str = "chasers", **overrides: Any) -> None:
        self._core = _FlatWorld(scenario, num_episodes, same_step=True, obs_dtype=obs_dtype, overrides=overrides,
                                opponent=opponent, team=team)
        self.render_mode = None  # read by VecEnv.__init__ through get_attr
        self._next_seed: Any = _NO_SEED if seed is None else seed
        self._actions: np.ndarray | None = None
        super().__init__(self._core.num_envs, self._core.observation_space, self._core.action_space)

    def reset(self) -> np.ndarray:
        if self._next_seed is not _NO_SEED:
            self.world.seed(self._next_seed)
            self._next_seed = _NO_SEED
        self._actions = None
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return self._core.reset()

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = check_actions(actions, self._core.action_shape, VEC_AXES)

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        if self._actions is None:
            raise RuntimeError("step_wait() called without step_async(actions)")
        actions, self._actions = self._actions, None
        tr = self._core.step(actions)
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if tr.final_obs is not None:
            N = self.n_agents
            rows = np.flatnonzero(np.repeat(tr.finished, N)).tolist()
            time_limit = (tr.truncated & ~tr.terminated).tolist()
            for k, final in zip(rows, tr.final_obs):
                infos[k]["terminal_observation"] = final
                infos[k]["TimeLimit.truncated"] = time_limit[k]
                infos[k]["episode"] = {"r": float(tr.episode_return[k]), "l": int(tr.episode_length[k // N])}
        return tr.obs, tr.rewards.astype(np.float32), tr.terminated | tr.truncated, infos

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Seed episode ``b`` with ``seed + b`` at the next :meth:`reset` (``None``: OS entropy);
        returns each sub-env's episode seed (sub-env ``k = b * N + i``: ``seed + b``)."""
        if seed is not None:
            check_seed("seed", seed)
        self._next_seed = seed
        if seed is None:
            return [None] * self.num_envs
        return [seed + b for b in range(self._core.num_episodes) for _ in range(self.n_agents)]

    def close(self) -> None:
        self._actions = None

    def _count_all(self, indices: Any, what: str) -> int:
        idx = list(self._get_indices(indices))
        if sorted(idx) != list(range(self.num_envs)):
            raise ValueError(f"{what} acts on all sub-envs at once (they share one world); "
                             f"indices must be None or all of range({self.num_envs}), got {indices!r}")
        return len(idx)

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        return [getattr(self, attr_name)] * len(list(self._get_indices(indices)))

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        self._count_all(indices, "set_attr")
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *method_args: Any, indices: Any = None, **method_kwargs: Any) -> list[Any]:
        n = self._count_all(indices, "env_method")
        return [getattr(self, method_name)(*method_args, **method_kwargs)] * n

    def env_is_wrapped(self, wrapper_class: type[gymnasium.Wrapper], indices: Any = None) -> list[bool]:
        return [False] * len(list(self._get_indices(indices)))


class PursuitGymVectorEnv(_Views, gymnasium.vector.VectorEnv):
    """Gymnasium 1.x ``VectorEnv`` over B episodes with agents flattened into sub-envs.

    ``PursuitGymVectorEnv(scenario, num_episodes=B, autoreset_mode=AutoresetMode.NEXT_STEP, obs_dtype="float32",
    **overrides)``:
    as for :class:`PursuitVecEnv`, ``num_episodes`` is the number of episodes B and the attribute
    ``num_envs`` is ``B * N`` (sub-env ``k = b * N + i``); ``single_observation_space`` is
    ``Box(-1000, 1000, (D,), float32)`` (``obs_dtype="float64"``: float64), ``single_action_space`` ``Box(-1, 1, (A,), float32)``.
    ``step`` returns ``(obs (B*N, D), rewards (B*N,) float64, terminations, truncations, infos)``.

    Autoreset (``metadata["autoreset_mode"]``): ``NEXT_STEP`` (default; Gymnasium's observation
    wrappers require it) -- the step after an episode ends returns its first observation with
    reward 0 and both flags False, ignoring its actions; ``SAME_STEP`` -- the ending step already
    returns the new observation and puts the last one in ``infos["final_obs"]`` (object array,
    mask ``infos["_final_obs"]``). Infos carry nothing else (wrap in
    ``gymnasium.wrappers.vector.RecordEpisodeStatistics`` for episode statistics); diagnostics are
    in :attr:`last_info`. A pursuit-evasion game takes ``team=`` and ``opponent=`` as :class:`PursuitVecEnv` does.
    ``reset(seed=s)`` seeds episode ``b`` with ``s + b``, as :class:`PursuitVecEnv` does;
    ``reset(seed=[s_0, ..., s_{B-1}])`` seeds episode ``b`` with ``s_b``.
    """

    def __init__(self, scenario: str | Scenario = DEFAULT_SCENARIO, num_episodes: int = 1,
                 autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP, obs_dtype: str = "float32",
                 opponent: Any = None, team: str = "chasers", **overrides: Any) -> None:
        modes = (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP)
        mode = next((m for m in modes if autoreset_mode in (m, m.value)), None)
        if mode is None:
            raise ValueError(f"autoreset_mode must be one of {modes} (or their values), got {autoreset_mode!r}")
        self._core = _FlatWorld(scenario, num_episodes, same_step=mode is AutoresetMode.SAME_STEP, obs_dtype=obs_dtype,
                                overrides=overrides, opponent=opponent, team=team)
        self.metadata = {"autoreset_mode": mode, "render_modes": []}
        self.num_envs = self._core.num_envs
        self.single_observation_space = self._core.observation_space
        self.single_action_space = self._core.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._started = False

    def reset(self, *, seed: int | Sequence[int] | None = None, options: dict[str, Any] | None = None):
        """Start every episode; ``seed`` an integer ``s`` (episode ``b`` seeded ``s + b``) or, as
        Gymnasium's vector envs take it, a sequence of seeds -- one per episode (``num_episodes``
        of them: the N sub-envs of an episode are its chasers and share its seed)."""
        if options:
            raise ValueError(f"options are not supported (all episodes reset together), got {options!r}")
        if isinstance(seed, np.ndarray) and seed.ndim == 1:
            seed = seed.tolist()
        if isinstance(seed, Sequence) and not isinstance(seed, str):
            if len(seed) != self.num_episodes:
                raise ValueError(f"seed must be an integer or a sequence of {self.num_episodes} seeds, one per episode "
                                 f"(its {self.n_agents} sub-envs share it), got {len(seed)}")
            super().reset(seed=None)
        else:
            super().reset(seed=seed)
        if seed is not None:
            self.world.seed(seed)
        self._started = True
        return self._core.reset(), {}

    def step(self, actions: np.ndarray):
        if not self._started:
            raise RuntimeError("step() called before reset()")
        tr = self._core.step(check_actions(actions, self._core.action_shape, VEC_AXES))
        infos: dict[str, Any] = {}
        if tr.final_obs is not None:
            mask = np.repeat(tr.finished, self.n_agents)
            final = np.full(self.num_envs, None, dtype=object)
            for k, row in zip(np.flatnonzero(mask).tolist(), tr.final_obs):
                final[k] = row
            infos["final_obs"], infos["_final_obs"] = final, mask
        return tr.obs, tr.rewards, tr.terminated, tr.truncated, infos


def make_gym_vector_env(num_envs: int = 1, scenario: str | Scenario = "pursuit", max_episode_steps: int | None = None,
                        **kwargs: Any) -> PursuitGymVectorEnv:
    """The ``vector_entry_point`` of ``"uav_pursuit_env/Pursuit-v0"``:
    ``gymnasium.make_vec(GYM_ID, num_envs=n, vectorization_mode="vector_entry_point", **kwargs)``.

    ``num_envs`` counts sub-envs as Gymnasium does, one per chaser: ``num_envs / n_chasers`` episodes
    (``num_envs`` must be a multiple of the team size; the registered scenario, ``"pursuit"``, has
    one chaser). ``max_episode_steps`` (Gymnasium's name, which ``make_vec`` passes from the spec)
    is the scenario's ``max_steps``: the vector env truncates its episodes itself. ``kwargs`` are
    :class:`PursuitGymVectorEnv`'s (``autoreset_mode``, ``obs_dtype``, ``Scenario`` fields).
    """
    if max_episode_steps is not None:
        if kwargs.get("max_steps", max_episode_steps) != max_episode_steps:
            raise ValueError(f"max_episode_steps ({max_episode_steps!r}) and max_steps ({kwargs['max_steps']!r}) "
                             "name the same episode length: give one")
        kwargs["max_steps"] = max_episode_steps
    n = make_scenario(scenario, **{k: v for k, v in kwargs.items() if k == "n_chasers"}).n_chasers
    if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1 or num_envs % n:
        raise ValueError(f"num_envs must be a positive multiple of the scenario's {n} chaser(s) (one sub-env per "
                         f"chaser), got {num_envs!r}")
    return PursuitGymVectorEnv(scenario, num_episodes=int(num_envs) // n, **kwargs)
