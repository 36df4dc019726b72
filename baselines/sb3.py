"""Parameter-shared Stable-Baselines3 PPO / SAC for the pursuit env: build, save, load, act.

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
:func:`egocentric_features`), optionally :class:`PotentialShaping` (training-only reward shaping;
native vector env only) and SB3's ``VecNormalize`` (running observation and reward normalisation).

A saved model is an SB3 ``.zip`` with one extra entry, ``uav_pursuit_config.json``: the
:class:`PolicyConfig` that made it -- algorithm, scenario and overrides, observation layout,
hyperparameters, training settings and the observation-normalisation statistics -- so that a
model file alone can be evaluated (:func:`load_policy`) or trained further, and a model trained
for another observation layout is refused with a clear error (:func:`check_layout`).

A model file is a pickle inside a zip (SB3's format): loading one runs code. Load only models you
trust. :func:`read_config` checks every entry of the archive against its CRC and
:func:`load_model` loads all of it, so a damaged file is refused with a ``ValueError`` naming it.
"""

from __future__ import annotations

import copy
import dataclasses
import inspect
import io
import json
import platform
import zipfile
import zlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
import stable_baselines3
import torch
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.vec_env import (
    VecEnv,
    VecEnvWrapper,
    VecMonitor,
    VecNormalize,
    unwrap_vec_normalize,
)

import uav_pursuit_env
from uav_pursuit_env.checks import number
from uav_pursuit_env.envs.wrappers import ResidualController, ResidualParallelEnv, ResidualVecEnv
from uav_pursuit_env.sim.observations import ObservationLayout
from uav_pursuit_env.scenarios import DEFAULT_SCENARIO, PRESETS, Scenario, make_scenario
from uav_pursuit_env.world import PursuitWorld
from uav_pursuit_env.sim.agents import agent_names

from .policy import BatchPolicy, one_torch_thread
from .rundir import atomic_write

ALGORITHMS: dict[str, type[BaseAlgorithm]] = {"ppo": PPO, "sac": SAC}
VEC_BACKENDS = ("native", "supersuit")
CONFIG_ENTRY = "uav_pursuit_config.json"
FORMAT = 2
#: Scenario fields a saved policy may override (JSON scalars; they define the MDP it was trained on).
OVERRIDABLE = ("obs_mode", "max_steps", "message_dim")
CLIP_OBS = 10.0


def check_choice(value: Any, choices: Any, name: str) -> str:
    """``value`` if it is one of ``choices``, else a ``ValueError`` naming ``name`` and the choices."""
    if value not in choices:
        raise ValueError(f"{name} must be one of {sorted(choices)}, got {value!r}")
    return value


# ---------------------------------------------------------------------------------------------
# configuration stored with every model
# ---------------------------------------------------------------------------------------------
def observation_layout(scenario: Scenario) -> ObservationLayout:
    """The observation layout of ``scenario``, as the env builds it."""
    return PursuitWorld(scenario, batch_size=1).layout


def layout_of(scenario: Scenario) -> dict[str, Any]:
    """What a policy's input and output look like in ``scenario``: the :class:`ObservationLayout`
    fields (chasers, observation mode, message width, ...) and the observation and action dimensions."""
    world = PursuitWorld(scenario, batch_size=1)
    return {**dataclasses.asdict(world.layout), "observation_dim": world.layout.size, "action_dim": world.action_dim}


def _describe(layout: Mapping[str, Any]) -> str:
    return (f"{layout['n_chasers']} chasers, obs_mode={str(layout['obs_mode'])!r}, message_dim={layout['message_dim']} "
            f"-> observation ({layout['observation_dim']},), action ({layout['action_dim']},)")


@dataclass(frozen=True)
class PolicyConfig:
    """Everything needed to rebuild the MDP a policy was trained on and to feed it observations.

    ``scenario`` is a preset name and ``overrides`` the :data:`OVERRIDABLE` fields changed from it;
    ``residual_scale`` is ``None`` or the scale of a residual policy's correction of the scripted
    controller (:mod:`uav_pursuit_env.envs.wrappers`: what its actions mean);
    ``layout`` is :func:`layout_of` the resulting scenario; ``features`` the network input
    (:data:`FEATURES`: ``"egocentric"``, see :func:`egocentric_features`, or ``"raw"``); ``obs_norm`` the ``VecNormalize``
    observation statistics (``mean``, ``var``, ``epsilon``, ``clip``) or None; ``train`` free-form
    training settings (train.py records its arguments there).
    """

    algo: str
    scenario: str
    overrides: dict[str, Any]
    layout: dict[str, Any]
    hyperparameters: dict[str, Any] = field(default_factory=dict)
    train: dict[str, Any] = field(default_factory=dict)
    obs_norm: dict[str, Any] | None = None
    versions: dict[str, str] = field(default_factory=dict)
    features: str = "egocentric"
    residual_scale: float | None = None

    @classmethod
    def create(cls, algo: str, scenario: str = DEFAULT_SCENARIO, overrides: Mapping[str, Any] | None = None,
               hyperparameters: Mapping[str, Any] | None = None, train: Mapping[str, Any] | None = None,
               features: str = "egocentric", residual_scale: float | None = None) -> PolicyConfig:
        """A validated config; ``layout`` and ``versions`` are filled in."""
        check_choice(algo, ALGORITHMS, "algo")
        check_choice(features, FEATURES, "features")
        check_choice(scenario, PRESETS, "scenario")
        overrides = dict(overrides or {})
        unknown = sorted(set(overrides) - set(OVERRIDABLE))
        if unknown:
            raise ValueError(f"overrides may only set {list(OVERRIDABLE)}, got {unknown}")
        sc = make_scenario(scenario, **overrides)
        versions = {"uav_pursuit_env": uav_pursuit_env.__version__, "stable_baselines3": stable_baselines3.__version__,
                    "torch": torch.__version__, "python": platform.python_version()}
        if residual_scale is not None:
            residual_scale = ResidualController(sc, residual_scale).scale  # validated
        return cls(algo, scenario, overrides, layout_of(sc), dict(hyperparameters or {}), dict(train or {}),
                   None, versions, features, residual_scale)

    @property
    def observation_layout(self) -> ObservationLayout:
        # fields missing from an older config take the layout's defaults
        names = {f.name for f in dataclasses.fields(ObservationLayout)}
        return ObservationLayout(**{k: v for k, v in self.layout.items() if k in names})

    def network_input(self, obs: np.ndarray) -> np.ndarray:
        """The env's observations ``(..., D)`` as the network sees them before normalisation."""
        obs = np.asarray(obs, dtype=np.float64)
        if self.features == "egocentric":
            return egocentric_features(obs, self.observation_layout)
        return obs.astype(np.float32)

    def make_scenario(self) -> Scenario:
        return make_scenario(self.scenario, **self.overrides)

    def to_json(self) -> str:
        return json.dumps({"format": FORMAT, **dataclasses.asdict(self)}, indent=1, default=_jsonable)

    @classmethod
    def from_json(cls, text: str, source: str = "config") -> PolicyConfig:
        data = json.loads(text)
        if data.pop("format", None) != FORMAT:
            raise ValueError(f"{source}: unsupported policy config format (expected {FORMAT})")
        names = {f.name for f in dataclasses.fields(cls)}
        missing = sorted(n for n in ("algo", "scenario", "overrides", "layout") if n not in data)
        if missing:
            raise ValueError(f"{source}: policy config lacks {missing}")
        return cls(**{k: v for k, v in data.items() if k in names})


def _jsonable(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.integer, np.floating)):
        return value.item()
    if isinstance(value, type):
        return value.__name__
    return str(value)


def check_layout(config: PolicyConfig, scenario: Scenario, source: str = "the policy") -> None:
    """Raise ``ValueError`` unless ``config``'s observation/action layout is ``scenario``'s."""
    actual = layout_of(scenario)
    saved = {**dataclasses.asdict(config.observation_layout), "observation_dim": config.layout["observation_dim"],
             "action_dim": config.layout["action_dim"]}
    if saved != actual:
        differ = ", ".join(f"{k}: {saved.get(k)!r} vs {actual.get(k)!r}" for k in actual if saved.get(k) != actual.get(k))
        raise ValueError(
            f"{source} was trained for another observation layout: {_describe(saved)}; "
            f"the env ({scenario.name!r}) has {_describe(actual)} ({differ}). Use the scenario and --obs-mode "
            f"{str(saved['obs_mode'])!r} it was trained with."
        )


def read_config(path: str | Path) -> PolicyConfig:
    """The :class:`PolicyConfig` stored in a model saved by :func:`save_policy`."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"model file {str(path)!r} does not exist")
    try:
        with zipfile.ZipFile(path) as archive:
            if CONFIG_ENTRY not in archive.namelist():
                raise ValueError(f"{str(path)!r} holds no {CONFIG_ENTRY}: it was not saved by baselines.sb3.save_policy "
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


# ---------------------------------------------------------------------------------------------
# vector envs and models
# ---------------------------------------------------------------------------------------------
FEATURES = ("egocentric", "raw")


def _yaw_frame(vectors: np.ndarray, sin_chi: np.ndarray, cos_chi: np.ndarray) -> np.ndarray:
    """World-frame vectors ``(..., K, 3)`` in the agent's heading frame (x along its course)."""
    s, c = sin_chi[..., None], cos_chi[..., None]
    x, y = vectors[..., 0], vectors[..., 1]
    return np.stack((c * x + s * y, -s * x + c * y, vectors[..., 2]), axis=-1)


def _slog(metres: np.ndarray) -> np.ndarray:
    """Signed log compression ``sign(x) log(1 + |x| / 1 m)``: resolution at centimetres and hundreds of metres."""
    return np.sign(metres) * np.log1p(np.abs(metres))


def egocentric_features(obs: np.ndarray, layout: ObservationLayout) -> np.ndarray:
    """The network input of ``features="egocentric"`` policies: ``(..., D) -> (..., F)``.

    The observation re-expressed, nothing added that the agent does not observe: every relative
    vector (target position, velocity, acceleration; each neighbour's position, velocity, offset;
    the own offset) is rotated into the agent's heading frame, which makes the task's yaw symmetry
    explicit; the slot errors the observation implies -- ``target - own + offset`` where pinned
    and ``neighbour - own - (neighbour offset - own offset)`` per linked neighbour (the error that
    neighbour's own slot would imply) -- are added in metres, plain and signed-log compressed, so
    that both approach (hundreds of metres) and tracking (centimetres) are resolved after
    normalisation. The absolute position is dropped (meaningless under translation). In
    ``measurement`` mode the seeker's range/azimuth/elevation give the relative target position.
    """
    from uav_pursuit_env.sim.observations import POSITION_SCALE
    from uav_pursuit_env.sim.sensors import seeker_h_inverse

    O, T, N = layout.own, layout.target, layout.neighbor
    own, tgt, nb = layout.split(np.asarray(obs, dtype=np.float64))
    lead = obs.shape[:-1]
    sin_chi, cos_chi = own[..., O.start("sin_chi")], own[..., O.start("cos_chi")]

    def rot(vectors: np.ndarray) -> np.ndarray:
        return _yaw_frame(vectors, sin_chi, cos_chi)

    offset = own[..., O["offset"]]
    pinned = tgt[..., T["mask"]]
    # speed and flight path, the elapsed time, then what the mode and faults append (1-sigma, flags)
    parts = [own[..., O.start("speed") : O["cos_gamma"].stop], own[..., O["time"]], own[..., O["time"].stop :], pinned,
             rot(offset[..., None, :]).reshape(lead + (3,))]
    if layout.obs_mode.observes_readings:
        scaled = np.concatenate([T.decode(tgt, name) for name in ("range", "azimuth", "elevation")], axis=-1)
        rel_target = seeker_h_inverse(scaled) / POSITION_SCALE * pinned
        target_vectors = rel_target[..., None, :]
    else:
        rel_target = tgt[..., T["rel_position"]]
        target_vectors = tgt[..., T.start("rel_position") : T["acceleration"].stop].reshape(lead + (3, 3))
        parts.append(tgt[..., T["acceleration"].stop :])  # estimate mode: the target filter's 1-sigma
    target_error = rot(((rel_target + offset) * pinned)[..., None, :]).reshape(lead + (3,)) * POSITION_SCALE
    parts += [rot(target_vectors).reshape(lead + (-1,)), target_error / POSITION_SCALE, _slog(target_error)]
    if layout.n_neighbors:
        linked = nb[..., N["mask"]]
        kinematics = nb[..., N.start("rel_position") : N["rel_offset"].stop]
        vectors = rot(kinematics.reshape(nb.shape[:-1] + (3, 3)).reshape(lead + (-1, 3)))
        implied = rot(nb[..., N["rel_position"]] - nb[..., N["rel_offset"]]) * POSITION_SCALE * linked
        parts += [linked.reshape(lead + (-1,)), vectors.reshape(lead + (-1,)), (implied / POSITION_SCALE).reshape(lead + (-1,)),
                  _slog(implied).reshape(lead + (-1,)), nb[..., N["rel_offset"].stop :].reshape(lead + (-1,))]
    return np.concatenate(parts, axis=-1).astype(np.float32)


class FeatureObservations(VecEnvWrapper):
    """Feed the policy :func:`egocentric_features` of the env's observations (``terminal_observation`` too)."""

    def __init__(self, venv: VecEnv, layout: ObservationLayout) -> None:
        self.layout = layout
        size = egocentric_features(np.zeros((1, layout.size)), layout).shape[-1]
        space = gymnasium.spaces.Box(-np.inf, np.inf, (size,), np.float32)
        super().__init__(venv, observation_space=space)

    def reset(self) -> np.ndarray:
        return egocentric_features(self.venv.reset(), self.layout)

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        for info in infos:
            if "terminal_observation" in info:
                info["terminal_observation"] = egocentric_features(np.asarray(info["terminal_observation"]), self.layout)
        return egocentric_features(obs, self.layout), rewards, dones, infos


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


SHAPINGS = ("log", "none")


class PotentialShaping(VecEnvWrapper):
    """Potential-based reward shaping (Ng, Harada & Russell 1999) for training only.

    Adds ``F = gamma * Phi(s') - Phi(s)`` to every agent's reward, with ``Phi(s) = -scale * log(1 +
    d / 1 m)`` of its true distance to slot ``d`` (``Phi = 0`` at a termination; a time-limit
    truncation keeps ``Phi(s')``, as SB3 bootstraps there). Shaping of this form leaves the optimal
    policies of the env's reward unchanged; it only changes how the learning signal is spread:
    the env's ``-d / 100`` per step gives the same signal for a metre gained at 200 m as at 2 m, so
    the approach phase drowns the tracking phase in PPO's normalised advantages, while ``Phi`` pays
    ``scale * log((1 + d) / (1 + d'))``, large where precision is won. Needs the native vector env
    (:class:`~uav_pursuit_env.envs.vector.PursuitVecEnv`), whose world gives the true distances; the
    evaluation always reports the env's own reward.
    """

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
        return -self.scale * np.log1p(distance.reshape(-1))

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
        shaped = rewards + np.where(terminal, 0.0, self.gamma * phi_next) - self._phi
        self._phi = self._potential(self._distances_now())  # the new episodes' start where reset
        return obs, shaped.astype(rewards.dtype), dones, infos


def make_vec_env(scenario: str = DEFAULT_SCENARIO, n_envs: int = 8, seed: int | None = 0, vec: str = "native",
                 features: str = "egocentric", residual_scale: float | None = None, **overrides: Any) -> VecEnv:
    """An SB3 ``VecEnv`` of ``n_envs`` episodes x N chasers (one sub-env per chaser), unnormalised.

    ``vec`` is ``"native"`` (:class:`~uav_pursuit_env.envs.vector.PursuitVecEnv`) or ``"supersuit"``
    (ParallelEnv -> ``pettingzoo_env_to_vec_env_v1`` -> ``concat_vec_envs_v1``, with ``VecMonitor``
    for episode statistics); with ``residual_scale`` the actions are residuals of the scripted
    controller's (:mod:`uav_pursuit_env.envs.wrappers`). Wrapped, for ``features="egocentric"``, in
    :class:`FeatureObservations`.
    """
    check_choice(vec, VEC_BACKENDS, "vec")
    check_choice(features, FEATURES, "features")
    if isinstance(n_envs, bool) or not isinstance(n_envs, (int, np.integer)) or n_envs < 1:
        raise ValueError(f"n_envs (episodes stepped together) must be a positive integer, got {n_envs!r}")
    if vec == "native":
        from uav_pursuit_env.envs.vector import PursuitVecEnv

        venv: VecEnv = PursuitVecEnv(scenario, num_episodes=int(n_envs), seed=seed, **overrides)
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
    if features == "egocentric":
        venv = FeatureObservations(venv, observation_layout(make_scenario(scenario, **overrides)))
    return venv


def normalize(venv: VecEnv, gamma: float, obs_norm: Mapping[str, Any] | None = None) -> VecNormalize:
    """``VecNormalize`` (observations and rewards) around ``venv``; ``obs_norm`` restores saved statistics."""
    norm = VecNormalize(venv, norm_obs=True, norm_reward=True, gamma=gamma, clip_obs=CLIP_OBS)
    if obs_norm is not None:
        rms = norm.obs_rms
        rms.mean = np.asarray(obs_norm["mean"], dtype=np.float64)
        rms.var = np.asarray(obs_norm["var"], dtype=np.float64)
        rms.count = float(obs_norm.get("count", 1e4))
        if rms.mean.shape != venv.observation_space.shape:
            raise ValueError(f"saved observation statistics have shape {rms.mean.shape}, the env's "
                             f"observations {venv.observation_space.shape}")
    return norm


def default_hyperparameters(algo: str, residual: bool = False) -> dict[str, Any]:
    """Hyperparameters train.py uses unless told otherwise (tuned on the cooperative scenario).

    Besides SB3's own keys: ``speed_log_std`` (PPO) sets the initial exploration of the speed
    command apart from ``policy_kwargs["log_std_init"]`` of the others, and ``lr_schedule``
    (``"constant"`` or ``"linear"`` decay to 0) shapes ``learning_rate``. Exploration starts narrow
    on the course and flight-path commands: the course command is relative to the current course
    over +-pi, so unit-std noise there throws the chasers about. It starts wide on the speed
    command: a speed change shows in the distance only after many steps, and with narrow noise
    PPO never learns to slow down to the target's speed -- the chasers keep the mid-range 22 m/s
    and orbit their slots. Residual policies start narrower still, so that early corrections do
    not wreck the scripted controller they correct.
    """
    check_choice(algo, ALGORITHMS, "algo")
    if algo == "ppo":
        return {"n_steps": 512, "batch_size": 2048, "n_epochs": 10, "gamma": 0.99, "gae_lambda": 0.95,
                "learning_rate": 5e-4, "lr_schedule": "constant", "clip_range": 0.2, "ent_coef": 0.0,
                "max_grad_norm": 0.5, "speed_log_std": -2.5 if residual else -0.5,
                "policy_kwargs": {"net_arch": [128, 128], "log_std_init": -2.5 if residual else -1.5}}
    return {"buffer_size": 300_000, "learning_starts": 10_000, "batch_size": 256, "gamma": 0.99, "tau": 0.005,
            "train_freq": 1, "gradient_steps": 4, "learning_rate": 3e-4, "lr_schedule": "constant",
            "policy_kwargs": {"net_arch": [256, 256]}}


LR_SCHEDULES = ("constant", "linear")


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
        return [number(name, value[0], 1, integer=True), check_choice(value[1], ("step", "episode"), f"{name} unit")]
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
    "lr_schedule": lambda name, value: check_choice(value, LR_SCHEDULES, name),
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
    cls = ALGORITHMS[check_choice(algo, ALGORITHMS, "algo")]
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


def build_model(algo: str, venv: VecEnv, hyperparameters: Mapping[str, Any], seed: int | None = 0,
                device: str = "cpu", tensorboard_log: str | None = None) -> BaseAlgorithm:
    """A fresh SB3 model (``"MlpPolicy"``) on ``venv`` (see :func:`default_hyperparameters` for the extra keys)."""
    cls = ALGORITHMS[check_choice(algo, ALGORITHMS, "algo")]
    hyper = copy.deepcopy(dict(hyperparameters))  # SB3 writes into policy_kwargs
    speed_log_std = hyper.pop("speed_log_std", None)
    schedule = check_choice(hyper.pop("lr_schedule", "constant"), LR_SCHEDULES, "lr_schedule")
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


def _obs_norm_of(model: BaseAlgorithm) -> dict[str, Any] | None:
    norm = unwrap_vec_normalize(model.get_env()) if model.get_env() is not None else None
    if norm is None or not norm.norm_obs:
        return None
    return {"mean": norm.obs_rms.mean.tolist(), "var": norm.obs_rms.var.tolist(), "count": float(norm.obs_rms.count),
            "epsilon": norm.epsilon, "clip": norm.clip_obs}


def save_policy(model: BaseAlgorithm, path: str | Path, config: PolicyConfig) -> Path:
    """Save ``model`` to ``path`` (``.zip``) with ``config`` and the observation statistics of the
    ``VecNormalize`` it trains on (if any) embedded; returns the path written. The file is written
    atomically: an earlier file at ``path`` stays whole until the new one replaces it."""
    path = Path(path)
    if path.suffix != ".zip":
        raise ValueError(f"path must end with .zip, got {str(path)!r}")
    path.parent.mkdir(parents=True, exist_ok=True)
    buffer = io.BytesIO()
    model.save(buffer)
    config = dataclasses.replace(config, obs_norm=_obs_norm_of(model))
    with zipfile.ZipFile(buffer, "a") as archive:
        archive.writestr(CONFIG_ENTRY, config.to_json())
    return atomic_write(path, buffer.getvalue())


def load_model(path: str | Path, device: str = "cpu", env: VecEnv | None = None) -> tuple[BaseAlgorithm, PolicyConfig]:
    """``(model, config)`` of a model saved by :func:`save_policy` (``env`` attaches one to train on).

    The whole model is loaded: a damaged file (an entry that fails its CRC, a policy that does not
    deserialise) raises a ``ValueError`` naming it. Loading runs the pickles in the file: load only
    what you trust."""
    config = read_config(path)
    cls = ALGORITHMS[check_choice(config.algo, ALGORITHMS, f"{path}: algo")]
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
    ``act_batch(obs (B, N, D)) -> (B, N, A)``; deterministic (the distribution's mode) by default.
    Observations are normalised with the training statistics: ``obs_rms`` is a live
    ``RunningMeanStd`` (a model being trained) or None, else ``config.obs_norm`` is used.
    """

    def __init__(self, model: BaseAlgorithm, config: PolicyConfig, deterministic: bool = True,
                 obs_rms: RunningMeanStd | None = None, name: str | None = None) -> None:
        self.model = model
        self.config = config
        self.deterministic = deterministic
        self.name = name or (config.algo + (" residual" if config.residual_scale is not None else ""))
        self.residual_scale = config.residual_scale
        self._residual = (None if config.residual_scale is None
                          else ResidualController(config.make_scenario(), config.residual_scale))
        self.n = int(config.layout["n_chasers"])
        self.obs_dim = int(config.layout["observation_dim"])
        self.input_dim = int(model.observation_space.shape[0])
        self.action_dim = int(config.layout["action_dim"])
        self.agents = agent_names(self.n)
        self._rms = obs_rms
        norm = config.obs_norm
        if obs_rms is None and norm is not None:
            self._rms = RunningMeanStd(shape=(self.input_dim,))
            self._rms.mean = np.asarray(norm["mean"], dtype=np.float64)
            self._rms.var = np.asarray(norm["var"], dtype=np.float64)
        self._epsilon = float(norm["epsilon"]) if norm else 1e-8
        self._clip = float(norm["clip"]) if norm else CLIP_OBS
        expected = config.network_input(np.zeros((1, self.obs_dim))).shape[1:]
        if model.observation_space.shape != expected:
            raise ValueError(f"model input space {model.observation_space.shape} does not match its config "
                             f"(layout {self.obs_dim}, features {config.features!r} -> {expected})")

    def reset(self) -> None:
        """A residual policy forgets its scripted controller's state; a plain one is stateless."""
        if self._residual is not None:
            self._residual.reset()

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float64)
        if obs.ndim != 3 or obs.shape[1:] != (self.n, self.obs_dim):
            raise ValueError(f"obs must have shape (B, {self.n}, {self.obs_dim}), got {obs.shape}")
        flat = self.config.network_input(obs.reshape(-1, self.obs_dim)).astype(np.float64)
        if self._rms is not None:
            flat = np.clip((flat - self._rms.mean) / np.sqrt(self._rms.var + self._epsilon), -self._clip, self._clip)
        with one_torch_thread():
            actions, _ = self.model.predict(flat.astype(np.float32), deterministic=self.deterministic)
        actions = np.asarray(actions, dtype=np.float32).reshape(obs.shape[0], self.n, self.action_dim)
        if self._residual is not None:  # the network's action corrects the scripted controller's
            return self._residual.compose(obs, actions.astype(np.float64))[0]
        return actions


def load_policy(path: str | Path, scenario: Scenario | None = None, device: str = "cpu",
                deterministic: bool = True) -> SB3Policy:
    """An :class:`SB3Policy` from a model file; with ``scenario``, its layout is checked first."""
    config = read_config(path)
    if scenario is not None:
        check_layout(config, scenario, f"model {str(path)!r}")
    model, config = load_model(path, device=device)
    return SB3Policy(model, config, deterministic=deterministic)
