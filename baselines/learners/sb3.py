"""Parameter-shared Stable-Baselines3 PPO and SAC (``train.py --algo ppo|sac``, ``--backend sb3``):
build, train, save, load, act.

Parameter sharing: every chaser of every episode is one sub-env of a single SB3 ``VecEnv``, so one
policy network acts for all agents (each sees only its own observation, which tells it its role:
pinned bit, formation offset, neighbour slots). Two vector envs give that view:

* ``vec="native"`` (default): :class:`uav_pursuit_env.envs.vector.PursuitVecEnv`, B episodes stepped as
  one batch of arrays (sub-env ``b * N + i``);
* ``vec="supersuit"``: the PettingZoo ParallelEnv through SuperSuit's
  ``pettingzoo_env_to_vec_env_v1`` + ``concat_vec_envs_v1`` (one Python env per episode: the same
  MDP, several times slower; SuperSuit does not mark time-limit truncations, so SB3 treats them as
  terminations there).

The training stack, inside out: the vector env, :class:`FeatureObservations` (the network input,
:func:`baselines.features.egocentric_features`), optionally :class:`PotentialShaping`
(training-only reward shaping, :mod:`baselines.shaping`; native vector env only) and SB3's
``VecNormalize`` (running observation and reward normalisation). Exploration is wide on the speed
command and narrow on the others (:func:`default_hyperparameters`).

A run (:func:`prepare`, :func:`learn`) trains in whole rollouts (PPO: ``n_steps`` per sub-env;
SAC: ``train_freq`` steps), so ``--timesteps`` is rounded up to whole rollouts and the header says
so; checkpoints and validations fall on rollout boundaries too (at most one each per rollout;
by default every quarter and every tenth of the run; ``--checkpoint-freq``, ``--eval-freq``). The
callback (:class:`Progress`) validates on held-out seeds (``evaluations.json``, ``best_model.zip``),
checkpoints into ``checkpoints/`` and stops training at the next step once Ctrl-C asked. An
interrupted or crashed run continues in place (a bare ``--resume``: from the most trained of its
final model and its checkpoints); ``--resume MODEL.zip`` starts a new run from a model. Either way
the model brings its observation and reward normalisation statistics, and a SAC model the replay
buffer its run saved beside it (``replay_buffer.pkl``, rewritten with every checkpoint and the final
model and recorded in the manifest with its sha256 and timesteps; one that is missing, of other
timesteps or not the file its run wrote is not loaded, and the run says it starts with an empty
buffer). A run is refused before any work when its rollout or replay buffer would not fit in the
bound of :func:`baselines.options.check_memory` (:func:`buffer_bytes`).

A saved model is an SB3 ``.zip`` with one extra entry, ``uav_pursuit_config.json``: the
:class:`~baselines.policy_config.PolicyConfig` that made it -- algorithm, scenario and overrides,
observation layout, hyperparameters, training settings and the observation-normalisation
statistics -- so that a model file alone can be evaluated (:func:`load_policy`) or trained
further, and a model trained for another observation layout is refused with a clear error.

A model file is a pickle inside a zip (SB3's format): loading one runs code. Load only models you
trust. :func:`read_config` checks every entry of the archive against its CRC and
:func:`load_model` loads all of it, so a damaged file is refused with a ``ValueError`` naming it;
a file that no ``run.json`` beside it records with its sha256 (:func:`baselines.rundir.unrecorded`)
is loaded with a warning.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import inspect
import io
import json
import platform
import time
import warnings
import zipfile
import zlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
import stable_baselines3
import torch
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.common.vec_env import (
    VecEnv,
    VecEnvWrapper,
    VecMonitor,
    VecNormalize,
    unwrap_vec_normalize,
)

import uav_pursuit_env
from uav_pursuit_env.checks import atomic_path, atomic_write, number, positive_int
from uav_pursuit_env.envs.wrappers import ResidualController, ResidualParallelEnv, ResidualVecEnv
from uav_pursuit_env.scenarios import DEFAULT_SCENARIO, Scenario, make_scenario
from uav_pursuit_env.sim.agents import TARGET_AGENT, TEAMS, agent_names
from uav_pursuit_env.sim.observations import ObservationLayout
from uav_pursuit_env.sim.target_view import TargetLayout
from uav_pursuit_env.sim.targets import AgentTarget

from .. import rundir
from ..checks import choice
from ..devices import torch_device
from ..features import FEATURES, SlotSets, network_input
from ..networks import NeighbourSet
from ..normalisation import CLIP, Statistics, pool_slot_statistics
from ..options import LR_SCHEDULES, check_memory, count, option, timesteps, whole_rollouts
from ..policy import BatchPolicy, one_torch_thread
from ..policy_config import PolicyConfig, check_layout, check_target_agent
from ..residual import ResidualOptions
from ..shaping import SHAPINGS, potential, shaped_reward
from ..validation import VALIDATIONS, Validation
from . import Learner, Prepared, Request, SavedModel, Session, Trained, load_opponent

ALGORITHMS: dict[str, type[BaseAlgorithm]] = {"ppo": stable_baselines3.PPO, "sac": stable_baselines3.SAC}
VEC_BACKENDS = ("native", "supersuit")
CONFIG_ENTRY = "uav_pursuit_config.json"
#: The zip entry of the reward-normalisation statistics a model was trained with (a training state, for resuming).
REWARD_STATISTICS_ENTRY = "uav_pursuit_reward_statistics.json"
#: Agent timesteps per algorithm (each chaser's step counts once); their run times: measured in the README.
DEFAULT_TIMESTEPS = {"ppo": 3_000_000, "sac": 400_000}
#: The target agent's (``--team target``: target steps).
TARGET_TIMESTEPS = {"ppo": 1_130_000, "sac": 400_000}
DEFAULT_N_ENVS = {"ppo": 16, "sac": 8}
#: The target agent's PPO hyperparameters (``--team target``; :func:`default_hyperparameters`).
TARGET_PPO: dict[str, Any] = {"n_steps": 256, "batch_size": 1024, "n_epochs": 10, "gamma": 0.99, "gae_lambda": 0.95,
                              "learning_rate": 3e-4, "lr_schedule": "constant", "clip_range": 0.2, "ent_coef": 0.0,
                              "max_grad_norm": 0.5, "use_sde": True, "policy_kwargs": {"net_arch": [128, 128]}}


def make_config(algo: str, scenario: str = DEFAULT_SCENARIO, overrides: Mapping[str, Any] | None = None,
                hyperparameters: Mapping[str, Any] | None = None, train: Mapping[str, Any] | None = None,
                features: str = "egocentric", residual_scale: float | None = None, team: str = "chasers") -> PolicyConfig:
    """A validated :class:`~baselines.policy_config.PolicyConfig` of an SB3 ``algo`` (``"ppo"`` or
    ``"sac"``) of ``team``, with the package versions that train it."""
    choice("algo", algo, ALGORITHMS)
    versions = {"uav_pursuit_env": uav_pursuit_env.__version__, "stable_baselines3": stable_baselines3.__version__,
                "torch": torch.__version__, "python": platform.python_version()}
    return PolicyConfig.create(algo, scenario, overrides, hyperparameters, train, features, residual_scale, versions, team)


def read_config(path: str | Path) -> PolicyConfig:
    """The :class:`PolicyConfig` stored in a model saved by :func:`save_policy`."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"model file {str(path)!r} does not exist")
    try:
        with zipfile.ZipFile(path) as archive:
            if CONFIG_ENTRY not in archive.namelist():
                raise ValueError(f"{str(path)!r} holds no {CONFIG_ENTRY}: it was not saved by baselines.learners.sb3.save_policy "
                                 "(train.py), so its env settings are unknown")
            damaged = archive.testzip()  # every entry against its CRC
            if damaged is not None:
                raise ValueError(f"model file {str(path)!r} is damaged: its entry {damaged!r} fails its CRC check")
            text = archive.read(CONFIG_ENTRY).decode()
    except zipfile.BadZipFile:
        raise ValueError(f"{str(path)!r} is not a Stable-Baselines3 model (.zip) file") from None
    except (zipfile.LargeZipFile, zlib.error, EOFError, OSError, UnicodeDecodeError, RuntimeError) as exc:  # truncation
        raise ValueError(f"model file {str(path)!r} is damaged: {type(exc).__name__}: {exc}") from None
    try:
        return PolicyConfig.from_json(text, str(path))
    except (json.JSONDecodeError, TypeError) as exc:
        raise ValueError(f"model file {str(path)!r} is damaged: its {CONFIG_ENTRY} does not parse ({exc})") from None


class FeatureObservations(VecEnvWrapper):
    """Feed the policy the network input ``features(obs)`` of the env's observations
    (``terminal_observation`` too): :func:`egocentric_features` for the chasers,
    :func:`target_features` for a target agent (:func:`network_features`)."""

    def __init__(self, venv: VecEnv, features: Callable[[np.ndarray], np.ndarray]) -> None:
        self.features = features
        size = features(np.zeros((1, venv.observation_space.shape[0]))).shape[-1]
        space = gymnasium.spaces.Box(-np.inf, np.inf, (size,), np.float32)
        super().__init__(venv, observation_space=space)

    def reset(self) -> np.ndarray:
        return self.features(self.venv.reset())

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        for info in infos:
            if "terminal_observation" in info:
                info["terminal_observation"] = self.features(np.asarray(info["terminal_observation"])[None])[0]
        return self.features(obs), rewards, dones, infos


def network_features(scenario: Scenario, team: str = "chasers", features: str = "egocentric") -> Callable[[np.ndarray], np.ndarray]:
    """The network input of ``team``'s observations in ``scenario``
    (:func:`baselines.features.network_input`)."""
    layout = TargetLayout(scenario.n_chasers) if team == "target" else ObservationLayout.for_scenario(scenario)
    return functools.partial(network_input, features=features, layout=layout)


class PooledSlotStatistics(RunningMeanStd):
    """``VecNormalize``'s running observation statistics with the neighbour slots' tied after every
    update (:func:`~baselines.normalisation.pool_slot_statistics`): ``features="sets"``."""

    def __init__(self, shape: tuple[int, ...], sets: SlotSets) -> None:
        super().__init__(shape=shape)
        self.sets = sets
        pool_slot_statistics(self.mean, self.var, sets)

    def update(self, arr: np.ndarray) -> None:
        super().update(arr)
        pool_slot_statistics(self.mean, self.var, self.sets)


class NeighbourSetExtractor(BaseFeaturesExtractor):
    """SB3's features extractor of ``features="sets"`` policies: :class:`~baselines.networks.NeighbourSet`
    (PPO's policy and value networks share it, SAC's actor and critics each have one; their own
    layers follow)."""

    def __init__(self, observation_space: gymnasium.spaces.Box, head: int, slots: int, width: int,
                 hidden: int = 64) -> None:
        net = NeighbourSet(head, slots, width, hidden)
        super().__init__(observation_space, features_dim=net.output_size)
        self.net = net

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        return self.net(observations)


class _SuperSuitSeeding(VecEnvWrapper):
    """SB3-style seeding for SuperSuit's SB3 wrapper, whose ``seed()`` fails (its ``ConcatVecEnv`` has
    none): ``seed(s)`` takes effect at the next reset, which seeds episode copy ``i`` with ``s + i``."""

    def __init__(self, venv: VecEnv) -> None:
        super().__init__(venv)
        self._next_seed: int | None = None

    def seed(self, seed: int | None = None) -> list[int | None]:
        self._next_seed = seed
        return [seed] * self.num_envs

    def reset(self) -> np.ndarray:
        if self._next_seed is None:
            return self.venv.reset()
        obs, self.venv.reset_infos = self.venv.venv.reset(seed=self._next_seed)
        self._next_seed = None
        return obs

    def step_wait(self):
        return self.venv.step_wait()



class PotentialShaping(VecEnvWrapper):
    """Training-only potential-based reward shaping (:mod:`baselines.shaping`) of every sub-env's
    reward. Needs the native vector env (:class:`~uav_pursuit_env.envs.vector.PursuitVecEnv`), whose
    world gives the true distances to slot; time-limit truncations keep ``Phi(s')`` (SB3 bootstraps
    there)."""

    def __init__(self, venv: VecEnv, gamma: float, scale: float = 1.0) -> None:
        super().__init__(venv)
        from uav_pursuit_env.envs.vector import PursuitVecEnv

        base = venv
        while not isinstance(base, PursuitVecEnv):
            base = getattr(base, "venv", None)
            if base is None:
                raise ValueError("potential shaping needs the native vector env (vec='native'): "
                                 "it reads the true distances to slot from its world")
        self.base = base
        self.gamma = float(gamma)
        self.scale = float(scale)
        self._phi = np.zeros(self.num_envs)

    def _potential(self, distance: np.ndarray) -> np.ndarray:
        return potential(distance.reshape(-1), self.scale)

    def _distances_now(self) -> np.ndarray:
        world = self.base.world
        return np.linalg.norm(world.chasers[..., :3] - world.slots(), axis=-1)

    def reset(self) -> np.ndarray:
        obs = self.venv.reset()
        self._phi = self._potential(self._distances_now())
        return obs

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        phi_next = self._potential(self.base.last_info.distance_to_slot)  # before any auto-reset
        terminal = dones & ~np.array([info.get("TimeLimit.truncated", False) for info in infos])
        shaped = shaped_reward(rewards, self._phi, phi_next, terminal, self.gamma)
        self._phi = self._potential(self._distances_now())  # the new episodes' start where reset
        return obs, shaped.astype(rewards.dtype), dones, infos


def make_vec_env(scenario: str = DEFAULT_SCENARIO, n_envs: int = 8, seed: int | None = 0, vec: str = "native",
                 features: str = "egocentric", residual_scale: float | None = None, team: str = "chasers",
                 opponent: Any = None, **overrides: Any) -> VecEnv:
    """An SB3 ``VecEnv`` of ``n_envs`` episodes x N chasers (one sub-env per chaser), unnormalised;
    in a pursuit-evasion game, of ``team``'s agents (``"target"``: one sub-env per episode), the
    other team flown by the frozen ``opponent`` (native vector env only).

    ``vec`` is ``"native"`` (:class:`~uav_pursuit_env.envs.vector.PursuitVecEnv`) or ``"supersuit"``
    (ParallelEnv -> ``pettingzoo_env_to_vec_env_v1`` -> ``concat_vec_envs_v1``, with ``VecMonitor``
    for episode statistics); with ``residual_scale`` the actions are residuals of the scripted
    controller's (:mod:`uav_pursuit_env.envs.wrappers`). Wrapped, for ``features="egocentric"``, in
    :class:`FeatureObservations`.
    """
    choice("vec", vec, VEC_BACKENDS)
    choice("features", features, FEATURES)
    positive_int("n_envs (episodes stepped together)", n_envs)
    if opponent is not None and vec != "native":
        raise ValueError("a pursuit-evasion game's opponent plays inside the native vector env: use vec='native'")
    if vec == "native":
        from uav_pursuit_env.envs.vector import PursuitVecEnv

        venv: VecEnv = PursuitVecEnv(scenario, num_episodes=int(n_envs), seed=seed, opponent=opponent, team=team,
                                     **overrides)
        if residual_scale is not None:
            venv = ResidualVecEnv(venv, residual_scale)
    else:
        import supersuit as ss

        env = uav_pursuit_env.parallel_env(scenario, **overrides)
        if residual_scale is not None:
            env = ResidualParallelEnv(env, residual_scale)
        markov = ss.pettingzoo_env_to_vec_env_v1(env)
        venv = VecMonitor(_SuperSuitSeeding(ss.concat_vec_envs_v1(markov, int(n_envs), num_cpus=0,
                                                                  base_class="stable_baselines3")))
        if seed is not None:
            venv.seed(seed)
    if features != "raw":
        venv = FeatureObservations(venv, network_features(make_scenario(scenario, **overrides), team, features))
    return venv


def normalize(venv: VecEnv, gamma: float, obs_norm: Mapping[str, Any] | None = None,
              reward_norm: Mapping[str, Any] | None = None, sets: SlotSets | None = None) -> VecNormalize:
    """``VecNormalize`` (observations and rewards) around ``venv``; ``obs_norm`` and ``reward_norm``
    restore saved statistics (:class:`~baselines.normalisation.Statistics` as dicts); with ``sets``
    (``features="sets"``) the neighbour slots' statistics are pooled (:class:`PooledSlotStatistics`)."""
    norm = VecNormalize(venv, norm_obs=True, norm_reward=True, gamma=gamma, clip_obs=CLIP)
    if sets is not None:
        norm.obs_rms = PooledSlotStatistics(norm.obs_rms.mean.shape, sets)
    for what, saved, rms in (("observation", obs_norm, norm.obs_rms), ("reward", reward_norm, norm.ret_rms)):
        if saved is not None:
            statistics = Statistics.from_dict(saved)
            if statistics.mean.shape != rms.mean.shape:
                raise ValueError(f"saved {what} statistics have shape {statistics.mean.shape}, the env's "
                                 f"{rms.mean.shape}")
            rms.mean, rms.var, rms.count = statistics.mean, statistics.var, statistics.count
    return norm


def read_reward_statistics(path: str | Path) -> dict[str, Any] | None:
    """The reward-normalisation statistics a model saved by :func:`save_policy` was trained with
    (None for a model saved without them)."""
    with zipfile.ZipFile(path) as archive:
        if REWARD_STATISTICS_ENTRY not in archive.namelist():
            return None
        return json.loads(archive.read(REWARD_STATISTICS_ENTRY))



def default_hyperparameters(algo: str, residual: bool = False, team: str = "chasers") -> dict[str, Any]:
    """Hyperparameters train.py uses unless told otherwise (tuned on the cooperative scenario; the
    target's, ``team="target"``, on the pursuit-evasion game).

    Besides SB3's own keys: ``speed_log_std`` (PPO) sets the initial exploration of the speed
    command apart from ``policy_kwargs["log_std_init"]`` of the others, and ``lr_schedule``
    (``"constant"`` or ``"linear"`` decay to 0) shapes ``learning_rate``. Exploration starts narrow
    on the course and flight-path commands: the course command is relative to the current course
    over +-pi, so unit-std noise there throws the chasers about. It starts wide on the speed
    command: a speed change shows in the distance only after many steps, and with narrow noise
    PPO never learns to slow down to the target's speed -- the chasers keep the mid-range 22 m/s
    and orbit their slots. Residual policies start narrower still, so that early corrections do
    not wreck the scripted controller they correct.

    The target explores with generalised state-dependent noise (``use_sde``, Raffin et al. 2022):
    what it learns is to swing its speed and course over seconds, and independent noise every
    20 Hz step averages out before the chasers feel it.
    """
    choice("algo", algo, ALGORITHMS)
    if algo == "ppo" and team == "target":
        return {**TARGET_PPO, "policy_kwargs": dict(TARGET_PPO["policy_kwargs"])}
    if algo == "ppo":
        return {"n_steps": 512, "batch_size": 2048, "n_epochs": 10, "gamma": 0.99, "gae_lambda": 0.95,
                "learning_rate": 5e-4, "lr_schedule": "constant", "clip_range": 0.2, "ent_coef": 0.0,
                "max_grad_norm": 0.5, "speed_log_std": -2.5 if residual else -0.5,
                "policy_kwargs": {"net_arch": [128, 128], "log_std_init": -2.5 if residual else -1.5}}
    return {"buffer_size": 300_000, "learning_starts": 10_000, "batch_size": 256, "gamma": 0.99, "tau": 0.005,
            "train_freq": 1, "gradient_steps": 4, "learning_rate": 3e-4, "lr_schedule": "constant",
            "policy_kwargs": {"net_arch": [256, 256]}}


# ---------------------------------------------------------------------------------------------
# hyperparameters: every key checked against the algorithm's signature and its range
# ---------------------------------------------------------------------------------------------
Check = Callable[[str, Any], Any]


def _integer(low: float, high: float = np.inf) -> Check:
    return lambda name, value: number(name, value, low, high, integer=True)


def _real(low: float = -np.inf, high: float = np.inf, low_open: bool = False) -> Check:
    return lambda name, value: number(name, value, low, high, low_open=low_open)


def _optional(check: Check) -> Check:
    return lambda name, value: None if value is None else check(name, value)


def _flag(name: str, value: Any) -> bool:
    if not isinstance(value, bool):
        raise TypeError(f"{name} must be true or false, got {type(value).__name__} {value!r}")
    return value


def _keywords(name: str, value: Any) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise TypeError(f"{name} must be a JSON object of keyword arguments, got {type(value).__name__} {value!r}")
    return value


def _train_freq(name: str, value: Any) -> Any:
    """SB3's ``train_freq``: a number of steps, or ``[n, "step" | "episode"]``."""
    if isinstance(value, (list, tuple)):
        if len(value) != 2:
            raise ValueError(f"{name} must be a number of steps or [n, 'step' | 'episode'], got {value!r}")
        return [number(name, value[0], 1, integer=True), choice(f"{name} unit", value[1], ("step", "episode"))]
    return number(name, value, 1, integer=True)


def _gradient_steps(name: str, value: Any) -> int:
    """A number of gradient steps >= 1, or -1 (as many as environment steps were collected)."""
    if value == -1 and not isinstance(value, bool):
        return -1
    return number(name, value, 1, integer=True)


def _sac_ent_coef(name: str, value: Any) -> Any:
    """A coefficient >= 0, ``"auto"`` or ``"auto_<initial value>"``."""
    if isinstance(value, str):
        head, _, initial = value.partition("_")
        if head != "auto" or (initial and not _is_positive(initial)):
            raise ValueError(f"{name} must be a number >= 0, 'auto' or 'auto_<positive initial value>', got {value!r}")
        return value
    return number(name, value, 0.0)


def _is_positive(text: str) -> bool:
    try:
        return bool(np.isfinite(float(text)) and float(text) > 0)
    except ValueError:
        return False


def _target_entropy(name: str, value: Any) -> Any:
    return value if value == "auto" else number(name, value)


_COMMON: dict[str, Check] = {
    "learning_rate": _real(0.0, low_open=True), "gamma": _real(0.0, 1.0), "batch_size": _integer(1),
    "use_sde": _flag, "sde_sample_freq": _integer(-1), "stats_window_size": _integer(1), "policy_kwargs": _keywords,
    "lr_schedule": lambda name, value: choice(name, value, LR_SCHEDULES),
}
#: Per algorithm, every hyperparameter ``--hp`` may set and its check; build_model's own keys
#: (``speed_log_std``, ``lr_schedule``) besides SB3's constructor arguments.
HYPERPARAMETERS: dict[str, dict[str, Check]] = {
    "ppo": {**_COMMON, "n_steps": _integer(1), "batch_size": _integer(2), "n_epochs": _integer(1),
            "gae_lambda": _real(0.0, 1.0), "clip_range": _real(0.0, low_open=True),
            "clip_range_vf": _optional(_real(0.0, low_open=True)), "normalize_advantage": _flag,
            "ent_coef": _real(0.0), "vf_coef": _real(0.0), "max_grad_norm": _real(0.0, low_open=True),
            "target_kl": _optional(_real(0.0, low_open=True)), "rollout_buffer_kwargs": _optional(_keywords),
            "speed_log_std": _real(-20.0, 2.0)},
    "sac": {**_COMMON, "buffer_size": _integer(1), "learning_starts": _integer(0), "tau": _real(0.0, 1.0, low_open=True),
            "train_freq": _train_freq, "gradient_steps": _gradient_steps, "optimize_memory_usage": _flag,
            "n_steps": _integer(1), "ent_coef": _sac_ent_coef, "target_update_interval": _integer(1),
            "target_entropy": _target_entropy, "use_sde_at_warmup": _flag, "replay_buffer_kwargs": _optional(_keywords)},
}
#: Constructor arguments that build_model sets itself.
MANAGED = ("self", "policy", "env", "seed", "device", "tensorboard_log", "verbose", "_init_setup_model")


def check_hyperparameters(algo: str, hyperparameters: Mapping[str, Any], sub_envs: int,
                          source: str = "--hp") -> dict[str, Any]:
    """``hyperparameters`` checked key by key against ``algo``'s constructor signature and the
    ranges of :data:`HYPERPARAMETERS`, for a vector env of ``sub_envs`` sub-envs; a
    ``ValueError`` / ``TypeError`` names the key (``source`` prefixes it). Returns a copy."""
    cls = ALGORITHMS[choice("algo", algo, ALGORITHMS)]
    table = HYPERPARAMETERS[algo]
    signature = [k for k in inspect.signature(cls.__init__).parameters if k not in MANAGED]
    out = {}
    for key, value in hyperparameters.items():
        if key not in table:
            if key in signature:
                raise ValueError(f"{source} {key} takes a Python object, not a JSON value: it cannot be set here")
            raise ValueError(f"{source} {key} is not a {algo.upper()} hyperparameter; expected one of {sorted(table)}")
        out[key] = table[key](f"{source} {key}", value)
    if algo == "ppo" and out.get("n_steps", 2) * sub_envs < 2:
        raise ValueError(f"{source} n_steps x sub-envs must be at least 2 (PPO's advantages need two samples), got "
                         f"{out.get('n_steps')} x {sub_envs}")
    if "speed_log_std" in out and out.get("use_sde"):
        raise ValueError(f"{source} speed_log_std needs a state-independent exploration std: not with use_sde")
    return out


def rollout_timesteps(algo: str, hyperparameters: Mapping[str, Any], sub_envs: int) -> int:
    """Agent timesteps SB3 collects between two updates, the unit it trains in: PPO ``n_steps``
    per sub-env; SAC ``train_freq`` steps per sub-env (one step if it counts episodes)."""
    if algo == "ppo":
        return int(hyperparameters.get("n_steps", 2048)) * sub_envs
    freq = hyperparameters.get("train_freq", 1)
    steps = freq if isinstance(freq, int) else (freq[0] if freq[1] == "step" else 1)
    return int(steps) * sub_envs


def buffer_bytes(algo: str, hyperparameters: Mapping[str, Any], sub_envs: int, input_dim: int, action_dim: int) -> int:
    """Bytes of the buffer SB3 allocates whole when it builds the model (float32 throughout): PPO's
    rollout buffer, ``n_steps`` x sub-envs of the network input, the action and six numbers
    (reward, return, episode start, value, log-probability, advantage); SAC's replay buffer,
    ``buffer_size`` transitions (in whole rows of sub-envs) of the input twice (next observations
    too, unless ``optimize_memory_usage``), the action and three numbers (reward, done, timeout)."""
    if algo == "ppo":
        return int(hyperparameters.get("n_steps", 2048)) * sub_envs * 4 * (input_dim + action_dim + 6)
    rows = max(int(hyperparameters.get("buffer_size", 1_000_000)) // sub_envs, 1)
    observations = 1 if hyperparameters.get("optimize_memory_usage") else 2
    return rows * sub_envs * 4 * (observations * input_dim + action_dim + 3)


def _check_buffer_memory(config: PolicyConfig, sub_envs: int, n_envs: int) -> None:
    """Refuse, naming the key, a rollout or replay buffer beyond :func:`~baselines.options.check_memory`'s bound."""
    hyper, layout = config.hyperparameters, config.layout
    input_dim = config.network_input(np.zeros((1, layout["observation_dim"]))).shape[-1]
    estimate = buffer_bytes(config.algo, hyper, sub_envs, input_dim, layout["action_dim"])
    if config.algo == "ppo":
        agents = f"{layout['n_chasers']} chasers" if config.team == "chasers" else "1 target"
        source = f"--hp n_steps={hyper.get('n_steps', 2048)} x {sub_envs} sub-envs (--n-envs {n_envs} x {agents})"
        what = f"PPO's rollout buffer ({input_dim} inputs, {layout['action_dim']} actions, 6 numbers a step, float32)"
    else:
        source = f"--hp buffer_size={hyper.get('buffer_size', 1_000_000)}"
        what = (f"SAC's replay buffer ({input_dim} inputs twice, {layout['action_dim']} actions, 3 numbers a "
                f"transition, float32)")
    check_memory(source, what, estimate)


def build_model(algo: str, venv: VecEnv, hyperparameters: Mapping[str, Any], seed: int | None = 0,
                device: str = "cpu", tensorboard_log: str | None = None, sets: SlotSets | None = None) -> BaseAlgorithm:
    """A fresh SB3 model (``"MlpPolicy"``) on ``venv`` (see :func:`default_hyperparameters` for the
    extra keys); with ``sets`` (``features="sets"``) its input passes :class:`NeighbourSetExtractor` first."""
    cls = ALGORITHMS[choice("algo", algo, ALGORITHMS)]
    hyper = copy.deepcopy(dict(hyperparameters))  # SB3 writes into policy_kwargs
    if sets is not None:
        hyper["policy_kwargs"] = {**hyper.get("policy_kwargs", {}), "features_extractor_class": NeighbourSetExtractor,
                                  "features_extractor_kwargs": dataclasses.asdict(sets)}
    speed_log_std = hyper.pop("speed_log_std", None)
    schedule = choice("lr_schedule", hyper.pop("lr_schedule", "constant"), LR_SCHEDULES)
    if schedule == "linear":
        initial = float(hyper["learning_rate"])
        hyper["learning_rate"] = lambda progress_remaining: progress_remaining * initial
    model = cls("MlpPolicy", venv, seed=seed, device=device, tensorboard_log=tensorboard_log, verbose=0, **hyper)
    if speed_log_std is not None:
        if not hasattr(model.policy, "log_std") or not isinstance(model.policy.log_std, torch.nn.Parameter):
            raise ValueError(f"speed_log_std needs a state-independent exploration std (PPO without gSDE), not {algo}")
        with torch.no_grad():
            model.policy.log_std[0] = float(speed_log_std)
    return model



def _statistics_of(model: BaseAlgorithm) -> tuple[dict[str, Any] | None, dict[str, Any] | None]:
    """The observation and reward statistics of the ``VecNormalize`` ``model`` trains on (None: not normalised)."""
    norm = unwrap_vec_normalize(model.get_env()) if model.get_env() is not None else None
    if norm is None:
        return None, None
    obs = Statistics(norm.obs_rms.mean, norm.obs_rms.var, norm.obs_rms.count, norm.epsilon, norm.clip_obs)
    reward = Statistics(norm.ret_rms.mean, norm.ret_rms.var, norm.ret_rms.count, norm.epsilon, norm.clip_reward)
    return obs.to_dict() if norm.norm_obs else None, reward.to_dict() if norm.norm_reward else None


def save_policy(model: BaseAlgorithm, path: str | Path, config: PolicyConfig) -> Path:
    """Save ``model`` to ``path`` (``.zip``) with ``config`` and the observation statistics of the
    ``VecNormalize`` it trains on (if any) embedded, and its reward statistics (for resuming);
    returns the path written. The file is written atomically: an earlier file at ``path`` stays
    whole until the new one replaces it."""
    path = Path(path)
    if path.suffix != ".zip":
        raise ValueError(f"path must end with .zip, got {str(path)!r}")
    path.parent.mkdir(parents=True, exist_ok=True)
    buffer = io.BytesIO()
    model.save(buffer)
    obs_norm, reward_norm = _statistics_of(model)
    config = dataclasses.replace(config, obs_norm=obs_norm)
    with zipfile.ZipFile(buffer, "a") as archive:
        archive.writestr(CONFIG_ENTRY, config.to_json())
        if reward_norm is not None:
            archive.writestr(REWARD_STATISTICS_ENTRY, json.dumps(reward_norm))
    return atomic_write(path, buffer.getvalue())


def load_model(path: str | Path, device: str = "cpu", env: VecEnv | None = None) -> tuple[BaseAlgorithm, PolicyConfig]:
    """``(model, config)`` of a model saved by :func:`save_policy` (``env`` attaches one to train on).

    The whole model is loaded: a damaged file (an entry that fails its CRC, a policy that does not
    deserialise) raises a ``ValueError`` naming it. Loading runs the pickles in the file: load only
    what you trust; a file no ``run.json`` beside it records with its sha256 is loaded with a
    ``UserWarning`` (:func:`baselines.rundir.unrecorded`)."""
    config = read_config(path)
    unrecorded = rundir.unrecorded(path)
    if unrecorded is not None:
        warnings.warn(f"model file {str(path)!r}: {unrecorded}, so it may have been swapped or edited since its run; "
                      f"loading it runs the code pickled in it", UserWarning)  # said once per file and process
    cls = ALGORITHMS[choice(f"{path}: algo", config.algo, ALGORITHMS)]
    try:
        return cls.load(path, device=device, env=env), config
    except Exception as exc:  # whatever a damaged archive makes SB3, torch or pickle raise
        if env is not None and _loads(cls, path, device):
            raise  # the file is sound: it is the env that does not fit it
        first = str(exc).splitlines()[0] if str(exc) else ""
        raise ValueError(f"model file {str(path)!r} is damaged and cannot be loaded: {type(exc).__name__}: {first}") from None


def _loads(cls: type[BaseAlgorithm], path: str | Path, device: str) -> bool:
    try:
        cls.load(path, device=device)
    except Exception:
        return False
    return True


# ---------------------------------------------------------------------------------------------
# the policy wrapper
# ---------------------------------------------------------------------------------------------
class SB3Policy(BatchPolicy):
    """A trained SB3 model with the scripted policy's interface.

    ``act(observations: dict[agent, obs]) -> dict[agent, action]`` for one PettingZoo episode and
    ``act_batch(obs (B, N, D)) -> (B, N, A)``; a target agent's policy (``team == "target"``)
    ``act_batch(target_obs (B, D)) -> (B, 3)`` and ``act`` of ``target_0``'s observation;
    deterministic (the distribution's mode) by default.
    Observations are normalised with the training statistics
    (:class:`~baselines.normalisation.Statistics`): ``obs_rms`` is a live ``RunningMeanStd`` (a
    model being trained) or None, else ``config.obs_norm`` is used. ``overrides`` are the scenario
    overrides it was trained with.
    """

    def __init__(self, model: BaseAlgorithm, config: PolicyConfig, deterministic: bool = True,
                 obs_rms: RunningMeanStd | None = None, name: str | None = None, n_chasers: int | None = None) -> None:
        self.model = model
        self.config = config
        self.team = config.team
        self.overrides = dict(config.overrides)
        if n_chasers is not None and n_chasers != config.layout["n_chasers"]:  # a layout of bounded slots (check_layout)
            self.overrides["n_chasers"] = n_chasers
        self.deterministic = deterministic
        self.name = name or (config.algo + (" residual" if config.residual_scale is not None else "")
                             + (" evader" if config.team == "target" else ""))
        self.residual_scale = config.residual_scale
        self._residual = (None if config.residual_scale is None
                          else ResidualController(make_scenario(config.scenario, **self.overrides), config.residual_scale))
        self.n = int(self.overrides.get("n_chasers", config.layout["n_chasers"])) if self.team == "chasers" else 1
        self.obs_dim = int(config.layout["observation_dim"])
        self.input_dim = int(model.observation_space.shape[0])
        self.action_dim = int(config.layout["action_dim"])
        self.agents = agent_names(self.n) if self.team == "chasers" else [TARGET_AGENT]
        self._live = obs_rms
        self._saved = None if config.obs_norm is None else Statistics.from_dict(config.obs_norm)
        expected = config.network_input(np.zeros((1, self.obs_dim))).shape[1:]
        if model.observation_space.shape != expected:
            raise ValueError(f"model input space {model.observation_space.shape} does not match its config "
                             f"(layout {self.obs_dim}, features {config.features!r} -> {expected})")

    def _statistics(self) -> Statistics | None:
        """The statistics the inputs are normalised with now (a live model's current ones)."""
        if self._live is None:
            return self._saved
        saved = self._saved or Statistics(self._live.mean, self._live.var, self._live.count)
        return Statistics(self._live.mean, self._live.var, self._live.count, saved.epsilon, saved.clip)

    def reset(self) -> None:
        """A residual policy forgets its scripted controller's state; a plain one is stateless."""
        if self._residual is not None:
            self._residual.reset()

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float64)
        shape = (self.n, self.obs_dim) if self.team == "chasers" else (self.obs_dim,)
        if obs.ndim != 1 + len(shape) or obs.shape[1:] != shape:
            raise ValueError(f"obs must have shape (B, {', '.join(map(str, shape))}), got {obs.shape}")
        flat = self.config.network_input(obs.reshape(-1, self.obs_dim)).astype(np.float64)
        statistics = self._statistics()
        if statistics is not None:
            flat = statistics.normalise(flat)
        with one_torch_thread():
            actions, _ = self.model.predict(flat.astype(np.float32), deterministic=self.deterministic)
        actions = np.asarray(actions, dtype=np.float32).reshape(obs.shape[:-1] + (self.action_dim,))
        if self._residual is not None:  # the network's action corrects the scripted controller's
            return self._residual.compose(obs, actions.astype(np.float64))[0]
        return actions


def load_policy(path: str | Path, scenario: Scenario | None = None, device: str = "cpu",
                deterministic: bool = True) -> SB3Policy:
    """An :class:`SB3Policy` from a model file; with ``scenario``, its layout is checked first."""
    config = read_config(path)
    if scenario is not None:
        check_layout(config, scenario, f"model {str(path)!r}", any_team_size=True)
    model, config = load_model(path, device=device)
    return SB3Policy(model, config, deterministic=deterministic, n_chasers=None if scenario is None else scenario.n_chasers)

# ---------------------------------------------------------------------------------------------
# a train.py run
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SB3Options(ResidualOptions):
    """The options of ``train.py --backend sb3`` besides the common ones (see train.py's docstring)."""

    n_envs: int | None = option(None, f"episodes stepped together; sub-envs = n_envs x chasers "
                                      f"(sb3 default: {DEFAULT_N_ENVS})", type=int)
    val_episodes: int = option(8, "episodes per validation during training (default: 8)", type=int)
    vec: str = option("native", "sb3: native (PursuitVecEnv) or supersuit (ParallelEnv via SuperSuit) "
                                "(default: native)")
    features: str = option("egocentric", "sb3: network input: egocentric (heading-frame relative vectors and slot "
                                         "errors), sets (the same through a network over the neighbour slots that "
                                         "ignores their order and count: any team size with the swarm task) or raw "
                                         "(default: egocentric)")
    shaping: str | None = option(None, "sb3: training-only potential-based reward shaping: log or none (default: "
                                       "log with --vec native, none with supersuit, which cannot see the true distances)")
    shaping_scale: float = option(1.0, "sb3: scale of the shaping potential (default: 1)", type=float)
    eval_freq: int | None = option(None, f"sb3: timesteps between validations, whole rollouts (default: 1/{VALIDATIONS}"
                                         f" of the run)", type=count)
    checkpoint_freq: int | None = option(None, f"timesteps between checkpoints, whole rollouts (default: "
                                               f"1/{rundir.CHECKPOINTS} of the run)", type=count)
    resume: Path | None = option(None, "a model saved by train.py (.zip) to start a new run from", type=Path)
    team: str = option("chasers", "sb3: the team trained in a pursuit-evasion game: chasers or target (the "
                                  "evader; its --scenario defaults to pursuit_evasion) (default: chasers)")
    opponent: str | None = option(None, "sb3: the other team of a pursuit-evasion game, frozen: scripted (the "
                                        "chasers; --team target's default) or a model train.py saved of the other "
                                        "team (--team chasers needs one: a --team target run's final_model.zip)")

    def __post_init__(self) -> None:
        super().__post_init__()
        choice("--vec", self.vec, VEC_BACKENDS)
        choice("--features", self.features, FEATURES)
        choice("--team", self.team, TEAMS)
        if self.team == "target" and self.residual:
            raise ValueError("--residual corrects the scripted chasers' command; --team target has no scripted "
                             "controller to correct")
        if self.team == "target" and self.shaping_kind != "none":
            raise ValueError(f"--shaping {self.shaping_kind} shapes the chasers' distance to slot; --team target "
                             "trains on its zero-sum reward alone (--shaping none)")
        if (self.opponent is not None or self.team == "target") and self.vec != "native":
            raise ValueError("--opponent plays inside the native vector env (the other team of a pursuit-evasion "
                             "game): use --vec native")
        choice("--shaping", self.shaping_kind, SHAPINGS)
        if self.shaping_kind != "none" and self.vec != "native":
            raise ValueError(f"--shaping {self.shaping_kind} needs --vec native (it reads the true distances from the "
                             "batched world); use --shaping none with --vec supersuit")
        if not (np.isfinite(self.shaping_scale) and self.shaping_scale > 0):
            raise ValueError(f"--shaping-scale must be a positive number, got {self.shaping_scale!r}")
        if self.n_envs is not None:
            positive_int("--n-envs", self.n_envs)
        positive_int("--val-episodes", self.val_episodes)
        for name in ("eval_freq", "checkpoint_freq"):
            if getattr(self, name) is not None:
                timesteps(f"--{name.replace('_', '-')}", getattr(self, name))

    @property
    def shaping_kind(self) -> str:
        """``--shaping``, by default ``log`` for the chasers with the native vector env (it sees the
        true distances), none for the target."""
        return self.shaping or ("log" if self.vec == "native" and self.team == "chasers" else "none")

    @property
    def default_scenario(self) -> str:
        """The scenario of a run that names none: the pursuit-evasion game for the target."""
        return "pursuit_evasion" if self.team == "target" else DEFAULT_SCENARIO


@dataclass(frozen=True)
class SB3Job:
    """A prepared SB3 run: its config (``train`` holds the run's settings), the normalised vector
    env and the model built on it, the policy's label and the agent timesteps it starts from."""

    config: PolicyConfig
    venv: VecNormalize
    model: BaseAlgorithm
    label: str
    start: int


def prepare(request: Request, options: SB3Options) -> Prepared:
    """Check every argument of an SB3 run and build its env and model (anything SB3 refuses at
    construction is a ``ValueError`` here); nothing is written."""
    algo, team = request.algo, options.team
    default = (TARGET_TIMESTEPS if team == "target" else DEFAULT_TIMESTEPS)[algo]
    requested = timesteps("--timesteps", default if request.timesteps is None else request.timesteps)
    n_envs = DEFAULT_N_ENVS[algo] if options.n_envs is None else options.n_envs
    device = torch_device(request.device)
    overrides, broadcast = _opponents_broadcast(options, request.scenario, request.overrides)
    scenario = make_scenario(request.scenario, **overrides)
    opponent = opponent_of(options, scenario)
    sub_envs = n_envs * (scenario.n_chasers if team == "chasers" else 1)
    hyper = default_hyperparameters(algo, options.residual, team)
    hyper.update(request.hyperparameters)
    hyper = check_hyperparameters(algo, hyper, sub_envs)
    start = _check_resume_model(options, scenario) if options.resume is not None else 0
    rollout = rollout_timesteps(algo, hyper, sub_envs)
    schedule = _schedule(algo, options, hyper, requested, rollout, start, request.continuing)
    residual = "-residual" if options.residual else "-target" if team == "target" else ""
    logdir, plan = request.plan(f"{algo}{residual}-{request.scenario}-{overrides['obs_mode']}-s{request.seed}")
    train = {"timesteps": schedule["timesteps"], "requested_timesteps": requested, "n_envs": n_envs,
             "seed": request.seed, "vec": options.vec, "device": device, "threads": request.threads,
             "shaping": options.shaping_kind, "shaping_scale": options.shaping_scale,
             "resume": None if options.resume is None else str(options.resume), "eval_freq": schedule["eval_freq"],
             "checkpoint_freq": schedule["checkpoint_freq"], "val_episodes": options.val_episodes,
             "opponent": opponent}
    config = make_config(algo, request.scenario, overrides, hyper, train, options.features, options.scale, team)
    _check_buffer_memory(config, sub_envs, n_envs)
    label = f"{algo.upper()}{' residual' if options.residual else ' evader' if team == 'target' else ''}"
    venv, model = _build(config)
    notes = [*broadcast, *schedule["notes"], *_restore_replay_buffer(model, config.train["resume"])]
    return Prepared(plan, label, config.scenario, config.overrides, json.loads(config.to_json()), request.seed,
                    config.versions, requested, start, start + schedule["timesteps"], SB3Job(config, venv, model, label, start),
                    tuple(notes), team, opponent)


def _opponents_broadcast(options: SB3Options, scenario: str, overrides: Mapping[str, Any]) -> tuple[dict[str, Any], list[str]]:
    """The scenario overrides of a target trained against the scripted chasers, with the broadcast
    width their consensus needs where the scenario has none (``truth`` mode: the target observes no
    message, so its MDP is the same); the note saying so."""
    overrides = dict(overrides)
    if options.team != "target" or options.opponent not in (None, "scripted") or "message_dim" in overrides:
        return overrides, []
    from uav_pursuit_env.control.scripted import message_dim_for

    game = make_scenario(scenario, **overrides)
    needed = message_dim_for(game)
    if needed == game.message_dim:
        return overrides, []
    return {**overrides, "message_dim": needed}, [f"--message-dim {needed}: the scripted chasers' consensus broadcasts "
                                                  f"on {needed} channels in {overrides['obs_mode']!r} mode"]


def opponent_of(options: SB3Options, scenario: Scenario) -> str | None:
    """The ``--opponent`` of a run of ``options.team`` in ``scenario``, checked by loading it once:
    ``"scripted"`` chasers by default for the target, required (a saved target) for the chasers
    of a pursuit-evasion game, refused where the target is a program."""
    game = isinstance(scenario.target_program, AgentTarget)
    if options.team == "target":
        check_target_agent(scenario, "--team target")
    spec = options.opponent or ("scripted" if options.team == "target" else None)
    if not game and spec is not None:
        raise ValueError(f"--opponent plays the other team of a pursuit-evasion game; --scenario {scenario.name!r} "
                         f"flies its target as the program {type(scenario.target_program).__name__}")
    if game and spec is None:
        raise ValueError(f"--scenario {scenario.name!r} is a pursuit-evasion game: --team chasers trains against a "
                         "frozen target, --opponent SAVED_TARGET_MODEL (a `train.py --team target` run's "
                         "final_model.zip)")
    if spec is not None:
        load_opponent(spec, scenario, options.team)
    return spec


def _check_resume_model(options: SB3Options, scenario: Scenario) -> int:
    """Check the ``--resume`` model against the run's arguments and load it whole (a damaged file
    is refused here, before the logdir exists); returns the agent timesteps it was trained for."""
    source = f"--resume {str(options.resume)!r}"
    saved = read_config(options.resume)
    check_layout(saved, scenario, source, any_team_size=True)
    if saved.features != options.features:
        raise ValueError(f"{source} takes {saved.features!r} features, but --features is {options.features!r}")
    if saved.residual_scale != options.scale:
        trained = "no residual" if saved.residual_scale is None else f"residual scale {saved.residual_scale}"
        raise ValueError(f"{source} was trained with {trained}; pass the same --residual/--residual-scale")
    model, _ = load_model(options.resume, device="cpu")
    return int(model.num_timesteps)


def _schedule(algo: str, options: SB3Options, hyper: Mapping[str, Any], requested: int, rollout: int, start: int,
              continuing: rundir.Plan | None) -> dict[str, Any]:
    """Timesteps to train in this session and the checkpoint and validation frequencies, in whole
    rollouts of ``rollout`` agent timesteps (what SB3 trains in); ``notes`` say what was rounded."""
    unit = f"{algo.upper()} trains in whole rollouts of {rollout:,} agent timesteps"
    total = whole_rollouts(requested, rollout)
    notes = [] if total == requested else [f"--timesteps {requested:,} -> {total:,}: {unit}"]
    if algo == "sac" and start == 0 and total <= hyper.get("learning_starts", 100):
        raise ValueError(f"--timesteps {requested:,} is not more than SAC's learning_starts "
                         f"({hyper.get('learning_starts', 100):,}): no gradient step would be taken; "
                         f"pass more --timesteps or a smaller --hp learning_starts")
    freqs = {}
    for key, flag, parts in (("eval_freq", "--eval-freq", VALIDATIONS),
                             ("checkpoint_freq", "--checkpoint-freq", rundir.CHECKPOINTS)):
        given = getattr(options, key)
        freqs[key] = whole_rollouts(given if given is not None else -(-total // parts), rollout)
        if given is not None and freqs[key] != given:
            notes.append(f"{flag} {given:,} -> {freqs[key]:,}: {unit}")
    if continuing is not None:  # the rest of the run being resumed
        total = max(0, continuing.manifest["timesteps"]["target"] - start)
        notes = []
    return {"timesteps": total, "notes": notes, **freqs}


def _build(config: PolicyConfig) -> tuple[VecNormalize, BaseAlgorithm]:
    """The normalised (and shaped) vector env of ``config`` and the model on it, new or from the
    ``--resume`` model; what SB3 and torch refuse of the hyperparameters is a ``ValueError``."""
    tr = config.train
    torch.set_num_threads(tr["threads"])
    opponent = None if tr.get("opponent") is None else load_opponent(tr["opponent"], config.make_scenario(), config.team)
    venv = make_vec_env(config.scenario, tr["n_envs"], tr["seed"], tr["vec"], config.features, config.residual_scale,
                        config.team, opponent, **config.overrides)
    gamma = config.hyperparameters.get("gamma", 0.99)
    if tr["shaping"] != "none":
        venv = PotentialShaping(venv, gamma, tr["shaping_scale"])
    sets = SlotSets.of(config.observation_layout) if config.features == "sets" else None
    try:
        if tr["resume"] is not None:
            venv = normalize(venv, gamma, read_config(tr["resume"]).obs_norm, read_reward_statistics(tr["resume"]), sets)
            model, _ = load_model(tr["resume"], device=tr["device"], env=venv)
        else:
            venv = normalize(venv, gamma, sets=sets)
            model = build_model(config.algo, venv, config.hyperparameters, tr["seed"], tr["device"], None, sets)
    except (AssertionError, TypeError, ValueError, RuntimeError, KeyError) as exc:  # SB3 and torch on what --hp set
        venv.close()
        if tr["resume"] is not None and isinstance(exc, ValueError):
            raise
        raise ValueError(f"--hp: Stable-Baselines3 refused the hyperparameters: {type(exc).__name__}: {exc}") from None
    return venv, model


def _restore_replay_buffer(model: BaseAlgorithm, source: str | None) -> list[str]:
    """Load into an off-policy ``model`` built from the model file ``source`` the replay buffer its
    run saved beside it; the note to print when there is none to load (the model then starts with
    an empty buffer)."""
    if source is None or not isinstance(model, OffPolicyAlgorithm):
        return []
    path, reason = _replay_buffer_of(Path(source), int(model.num_timesteps))
    if path is not None:
        fresh = model.replay_buffer
        model.load_replay_buffer(path)
        loaded = model.replay_buffer
        if (loaded.n_envs, loaded.obs_shape) == (fresh.n_envs, fresh.obs_shape):
            return []
        model.replay_buffer = fresh
        reason = f"{str(path)!r} holds transitions of {loaded.n_envs} sub-envs, this run steps {fresh.n_envs}"
    return [f"{type(model).__name__} starts with an empty replay buffer: {reason}"]


def _replay_buffer_of(model: Path, timesteps: int) -> tuple[Path | None, str]:
    """The replay buffer the run of the model file ``model`` saved with it (trained for
    ``timesteps``), verified against its manifest record; else None and why not."""
    found = rundir.run_of(model)
    record = None if found is None else found[1].get("replay_buffer")
    if record is None:
        return None, f"no run.json beside {str(model)!r} records a replay buffer"
    if record["timesteps"] != timesteps:
        return None, (f"the replay buffer its run recorded is of {record['timesteps']:,} agent timesteps, the model of "
                      f"{timesteps:,}")
    path = found[0] / record["path"]
    if not path.is_file() or rundir.sha256(path) != record["sha256"]:
        return None, (f"{str(path)!r} is not the replay buffer its run saved (missing, or its sha256 differs from the "
                      f"one run.json records), so it is not unpickled")
    return path, ""


def _save_resumable(model: BaseAlgorithm, path: Path, config: PolicyConfig, run: rundir.RunDirectory,
                    timesteps: int) -> Path:
    """Save a model its run may continue from (a checkpoint, the final model): the file, recorded
    in the manifest with its sha256, the timesteps done, and an off-policy model's replay buffer
    beside it (one per run, of its latest such model)."""
    save_policy(model, path, config)
    run.record_model(path, timesteps)
    run.progress(timesteps)
    if isinstance(model, OffPolicyAlgorithm):
        buffer = run.path / rundir.REPLAY_BUFFER
        with atomic_path(buffer) as temp:
            model.save_replay_buffer(temp)
        run.record_replay_buffer(buffer, timesteps)
    return path


class Progress(BaseCallback):
    """The run's callback: at every rollout boundary (the model trained on every timestep counted),
    a checkpoint every ``checkpoint_freq`` and a validation every ``eval_freq`` timesteps; between
    steps, it stops training once ``stop()`` says Ctrl-C asked for it (``boundary`` is then the
    last rollout boundary, the timesteps the model was trained on)."""

    def __init__(self, config: PolicyConfig, run: rundir.RunDirectory, validation: Validation,
                 stop: Callable[[], bool]) -> None:
        super().__init__()
        self.config, self.run, self.validation, self.stop = config, run, validation, stop
        self.boundary = self.last = 0

    def _on_training_start(self) -> None:
        self.boundary = self.last = int(self.num_timesteps)
        if self.validation.last != self.boundary:
            self._validate()

    def _on_rollout_start(self) -> None:
        self._reached(int(self.num_timesteps))

    def _on_step(self) -> bool:
        return not self.stop()

    def _on_training_end(self) -> None:
        if not self.stop():
            self._reached(int(self.num_timesteps), final=True)

    def _reached(self, timesteps: int, final: bool = False) -> None:
        self.boundary = timesteps
        every_checkpoint, every_validation = self.config.train["checkpoint_freq"], self.config.train["eval_freq"]
        if timesteps // every_checkpoint > self.last // every_checkpoint:
            _save_resumable(self.model, self.run.path / "checkpoints" / f"model_{timesteps}_steps.zip", self.config,
                            self.run, timesteps)
        if timesteps // every_validation > self.last // every_validation or (final and self.validation.last != timesteps):
            self._validate()
        self.last = timesteps

    def _validate(self) -> None:
        norm = unwrap_vec_normalize(self.training_env)
        policy = SB3Policy(self.model, self.config, obs_rms=norm.obs_rms if norm is not None else None)
        summary = self.validation(policy, self.boundary, self._save_best)
        for key, (mean, _) in summary.items():
            self.logger.record(f"eval/{key}", mean)
        self.logger.dump(self.boundary)

    def _save_best(self) -> None:
        best = save_policy(self.model, self.run.path / "best_model.zip", self.config)
        self.run.record_model(best, self.boundary)


def learn(job: SB3Job, session: Session) -> Trained:
    """Train a prepared run in ``session``'s run directory: TensorBoard logs (``tb/``), checkpoints,
    validations, ``final_model.zip``; Ctrl-C stops it at the next step (the model is saved)."""
    config, venv, model = job.config, job.venv, job.model
    tr, logdir = config.train, session.run.path
    t0 = time.time() - Validation.elapsed(logdir)
    model.tensorboard_log = str(logdir / "tb")
    agents = f"{config.layout['n_chasers']} chasers" if config.team == "chasers" else "1 target"
    against = "" if tr.get("opponent") is None else f" against {tr['opponent']}"
    print(f"[train] {job.label} on {config.scenario!r} ({config.overrides}){against}, {tr['timesteps']:,} agent "
          f"timesteps from {job.start:,}, {venv.num_envs} sub-envs ({tr['n_envs']} episodes x {agents}, {tr['vec']}), "
          f"device {tr['device']}, logdir {logdir}", flush=True)
    # validation flies its own instance: a scripted opponent holds the training episodes' filter states
    opponent = None if tr.get("opponent") is None else load_opponent(tr["opponent"], config.make_scenario(), config.team)
    validation = Validation(logdir, job.label, config.scenario, config.overrides, tr["val_episodes"], t0, resume=True,
                            team=config.team, opponent=opponent)
    progress = Progress(config, session.run, validation, session.stop)
    if tr["timesteps"] > 0:
        model.learn(tr["timesteps"], callback=progress, progress_bar=session.progress_bar, tb_log_name=config.algo,
                    reset_num_timesteps=tr["resume"] is None)
    if session.stop():
        model.num_timesteps = progress.boundary  # the partial rollout was not trained on
    done = int(model.num_timesteps)
    final = _save_resumable(model, logdir / "final_model.zip", config, session.run, done)
    venv.close()
    line = f"{done:,} agent timesteps, {tr['n_envs']} episodes x {agents}, seed {tr['seed']}"
    return Trained(str(final), done, line, time.time() - t0, {"config": json.loads(config.to_json()), "timesteps": done},
                   interrupted=session.stop())


def continue_from(plan: rundir.Plan) -> Path:
    """The model an unfinished run continues from: the most trained of its final model and its
    checkpoints (the final model of equal timesteps), whatever ended the run -- a Ctrl-C, a second
    one after the final model was saved, a crash after or before it."""
    checkpoints = (plan.logdir / "checkpoints").glob("model_*_steps.zip")
    saved = [(int(path.stem.split("_")[1]), 0, path) for path in checkpoints]
    final = plan.logdir / "final_model.zip"
    if final.is_file():
        saved.append((_trained_timesteps(final), 1, final))
    if not saved:
        raise ValueError(f"--resume: the run in {str(plan.logdir)!r} ({plan.manifest['status']}) has no saved "
                         f"model to continue from (no final_model.zip, no checkpoints)")
    return max(saved)[2]


def _trained_timesteps(path: Path) -> int:
    """The agent timesteps the SB3 model file ``path`` was trained for (-1 if it does not say)."""
    try:
        with zipfile.ZipFile(path) as archive:
            return int(json.loads(archive.read("data"))["num_timesteps"])
    except (OSError, KeyError, ValueError, TypeError, zipfile.BadZipFile):
        return -1


def _inspect(path: Path) -> SavedModel:
    config = read_config(path)
    return SavedModel(config.algo, config.make_scenario())


PPO = Learner("ppo", "sb3", "SB3", SB3Options, prepare, learn, load_policy, lambda path: path.suffix == ".zip",
              _inspect, "Stable-Baselines3 model (.zip)", "final_model.zip", continue_from)
SAC = dataclasses.replace(PPO, algo="sac")
