"""MAPPO and IPPO on TorchRL (``train.py --algo mappo|ippo``, ``--backend torchrl``), on the
batched TorchRL-native env (:mod:`uav_pursuit_env.envs.torchrl`).

Both share one actor over the chasers (parameter sharing: a
:class:`~torchrl.modules.MultiAgentMLP` with ``share_params=True`` and a state-independent
log-std, squashed by a :class:`~torchrl.modules.TanhNormal` into the action box). The actor's
input is :func:`baselines.features.egocentric_features` of the env's float observations (an env
transform, :class:`EgocentricFeatures`, writes them to ``("chasers", "features")``), normalised
by running statistics (:class:`RunningNorm`, part of the network and saved with it). The critics:

* ``mappo`` -- centralised: one value per agent, a network shared over the agents, from an
  agent-specific global state (Yu et al. 2022): the agent's own features and one-hot index with,
  by ``critic_input``, every agent's features (``"team"``, the default, :class:`TeamCritic`, the
  concatenated observations of the reference implementation's particle tasks) or the env's global
  ``"state"`` (every vehicle's truth, :class:`StateCritic`);
* ``ippo`` -- decentralised: one value per agent from its own normalised features.

Training is TorchRL's: a :class:`~torchrl.collectors.Collector` over the env (auto-reset through
the ``"_reset"`` masks), :class:`~torchrl.objectives.value.GAE` on the per-agent rewards and done
flags, :class:`~torchrl.objectives.ClipPPOLoss`, minibatches from a replay buffer sampled without
replacement. As in the SB3 learner (:mod:`baselines.learners.sb3`), the learner's reward is the
env's plus training-only potential-based shaping (:mod:`baselines.shaping`, of the env's
per-agent ``distance_to_slot``), divided by a running standard deviation of the discounted
return; every reported return is the env's own. Its hyperparameters (``--hp``, e.g. ``--hp
shaping=none``) are :func:`default_hyperparameters`'.

In the pursuit-evasion game (a scenario whose target is an agent, ``pursuit_evasion``) both
groups of the two-group env train at once, as BenchMARL trains VMAS's teams: the target agent,
group ``"target"``, has an actor and critic of its own (its features
:func:`baselines.features.target_features`; the same algorithm and hyperparameters, a critic over
its one agent), its own optimiser and minibatches, and learns from the env's zero-sum reward
unshaped; the collector's policy runs both actors. The chasers are validated against the target
as it is at each point; every model file is written for both teams (``final_model.pt`` and
``final_target_model.pt``, the checkpoints likewise), and the final table flies every row against
the trained target. ``--timesteps`` counts the chasers' agent steps. ``--resume MODEL.pt`` starts
such a run from both teams' checkpoints of that point (the target's beside it, :func:`team_path`).

A checkpoint (``.pt``) holds the networks and a :class:`baselines.policy_config.PolicyConfig`
(algorithm, scenario and overrides, hyperparameters, observation layout, the normalisation
statistics, training settings) and the optimiser state: :func:`load_policy` rebuilds the
deterministic policy (:class:`TorchRLPolicy`) and refuses a checkpoint of another algorithm or
observation layout. :func:`train` checks every argument before anything runs (:func:`resolve`
creates nothing; :func:`train_run` creates the logdir and trains).

In ``train.py`` (:func:`prepare`, :func:`learn`), ``--timesteps`` is rounded up to whole
iterations (``n_envs x rollout_steps x chasers`` agent timesteps) and a rollout beyond the memory
bound of :func:`baselines.options.check_memory` is refused (:func:`rollout_bytes`); validations
and checkpoints fall at 1/10 and 1/4 of the run, every model file recorded in the run's manifest
with its sha256; Ctrl-C stops after the current iteration and saves ``final_model.pt``. Such a run does not continue in place (a bare ``--resume`` is refused);
``--resume MODEL.pt`` starts a new run from the model's networks, normalisers and optimiser (the
learning-rate schedule and the reward scale start afresh).
"""

from __future__ import annotations

import dataclasses
import json
import math
import platform
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

try:
    import tensordict
    import torch
    import torchrl
    from tensordict import TensorDict, TensorDictBase
    from tensordict.nn import AddStateIndependentNormalScale, TensorDictModule, TensorDictSequential
    from torch import nn
    from torchrl.collectors import Collector
    from torchrl.data import Composite, Unbounded
    from torchrl.data.replay_buffers import ReplayBuffer
    from torchrl.data.replay_buffers.samplers import SamplerWithoutReplacement
    from torchrl.data.replay_buffers.storages import LazyTensorStorage
    from torchrl.envs import Compose, ExplorationType, Transform, TransformedEnv, set_exploration_type
    from torchrl.modules import MLP, MultiAgentMLP, ProbabilisticActor, TanhNormal
    from torchrl.objectives import ClipPPOLoss, ValueEstimators
except ImportError as _error:  # the optional "torchrl" extra
    raise ImportError("baselines.learners.torchrl needs TorchRL: pip install 'uav-pursuit-env[torchrl]'") from _error

import uav_pursuit_env
from uav_pursuit_env.checks import atomic_path, output_dir, positive_int
from uav_pursuit_env.envs.torchrl import GROUP, TARGET_GROUP, PursuitTorchRLEnv, check_device
from uav_pursuit_env.scenarios import DEFAULT_SCENARIO
from uav_pursuit_env.sim.agents import TARGET_AGENT, agent_names
from uav_pursuit_env.sim.observations import ObservationLayout, ObsMode
from uav_pursuit_env.sim.targets import AgentTarget

from .. import rundir
from ..checks import choice
from ..devices import torch_device
from ..normalisation import CLIP, EPSILON, Statistics
from ..options import LR_SCHEDULES, check_memory, option, timesteps as checked_timesteps, whole_rollouts
from ..policy import BatchPolicy, one_torch_thread
from ..policy_config import PolicyConfig, check_layout
from ..shaping import SHAPINGS, potential, shaped_reward
from ..validation import VALIDATIONS, Validation
from . import Learner, Prepared, Request, SavedModel, Session, Trained

ALGORITHMS = ("mappo", "ippo")
#: Agent timesteps (each chaser's step counts once) of a default run (``train.py --algo mappo``):
#: 102 iterations of 32 x 256 env frames; its run time is measured in the README.
DEFAULT_TIMESTEPS = 2_500_000
#: Episodes stepped together: 96 agents per env step amortise the per-step cost of TorchRL's collector.
DEFAULT_N_ENVS = 32
#: The evaluation table's observation mode (as train.py's default): the policy sees the env-run EKFs.
DEFAULT_OVERRIDES = {"obs_mode": ObsMode.ESTIMATE.value}
CHECKPOINT_FORMAT = 1
CHECKPOINT_KIND = "uav_pursuit_env/torchrl-ppo"
#: What MAPPO's centralised critic reads beside the agent's own features (:func:`default_hyperparameters`).
CRITIC_INPUTS = ("state", "team")


def group_of(config: PolicyConfig) -> str:
    """The TorchRL env's agent group a policy of ``config`` plays: ``"chasers"`` or ``"target"``."""
    return TARGET_GROUP if config.team == "target" else GROUP


def n_agents(config: PolicyConfig) -> int:
    """The agents of the group ``config``'s team plays: its chasers, or the one target agent."""
    return 1 if config.team == "target" else int(config.layout["n_chasers"])


def features_key(group: str) -> tuple[str, str]:
    """Where :class:`EgocentricFeatures` writes ``group``'s network input."""
    return group, "features"


def train_reward_key(group: str) -> tuple[str, str]:
    """Where :class:`TrainingReward` writes ``group``'s learner reward (under ``"next"``)."""
    return group, "train_reward"


# ---------------------------------------------------------------------------------------------
# hyperparameters and configuration
# ---------------------------------------------------------------------------------------------
def default_hyperparameters(algo: str = "mappo") -> dict[str, Any]:
    """Hyperparameters :func:`train` uses unless told otherwise (the same for both algorithms).

    ``rollout_steps`` env steps of every episode per iteration (``n_envs x rollout_steps`` env
    frames, each of N agents); ``epochs`` passes over them in minibatches of ``minibatch_frames``
    env frames; ``lr`` for Adam on actor and critic (``lr_schedule`` constant or linear decay to
    0); ``gamma`` / ``gae_lambda`` for GAE; the clipped objective's ``clip_epsilon``,
    ``entropy_coeff`` (0: no entropy term), ``critic_coeff`` of the squared value error and
    ``max_grad_norm``; hidden layers ``net_arch`` of actor and critic (tanh); the initial
    exploration ``log_std_init`` (flight path, course, messages) and ``speed_log_std`` (speed,
    wide: see :func:`baselines.learners.sb3.default_hyperparameters`); training-only reward ``shaping``
    (``"log"`` or ``"none"``) with ``shaping_scale``; ``normalize_reward`` (divide by the running
    std of the discounted return) and ``clip_obs`` (of the normalised inputs). MAPPO only:
    ``critic_input``, ``"team"`` (every agent's features, :class:`TeamCritic`; the default, measured
    in docs/baselines.md) or ``"state"`` (the env's global state, :class:`StateCritic`).

    They follow the tuned SB3 PPO (about 24k agent samples per iteration, 10 epochs, minibatches of
    about 1.5k agent samples, the same learning rate, clipping, GAE, network width, exploration
    and shaping), with the learning rate decaying linearly: the clipped fraction climbs to 0.3
    under a constant rate late in a run, and a quieter policy tracks its slot more closely.
    """
    choice("algo", algo, ALGORITHMS)
    centralised = {"critic_input": "team"} if algo == "mappo" else {}
    return {**centralised, "rollout_steps": 256, "epochs": 10, "minibatch_frames": 512, "lr": 5e-4,
            "lr_schedule": "linear", "gamma": 0.99, "gae_lambda": 0.95, "clip_epsilon": 0.2, "entropy_coeff": 0.0,
            "critic_coeff": 0.5, "max_grad_norm": 0.5, "net_arch": [128, 128], "log_std_init": -1.5, "speed_log_std": -0.5,
            "shaping": "log", "shaping_scale": 1.0, "normalize_reward": True, "clip_obs": CLIP}


def _number(hp: Mapping[str, Any], key: str, low: float, high: float = math.inf, *, closed_low: bool = False,
            integer: bool = False) -> None:
    value = hp[key]
    kind = (int, np.integer) if integer else (int, float, np.integer, np.floating)
    if isinstance(value, bool) or not isinstance(value, kind):
        raise TypeError(f"hyperparameter {key} must be {'an integer' if integer else 'a number'}, got {value!r}")
    above = value >= low if closed_low else value > low
    if not (math.isfinite(value) and above and value <= high):
        bound = f"{'[' if closed_low else '('}{low:g}, {high:g}]"
        raise ValueError(f"hyperparameter {key} must be in {bound}, got {value!r}")


def check_hyperparameters(algo: str, overrides: Mapping[str, Any] | None) -> dict[str, Any]:
    """The defaults updated with ``overrides``, every value checked (unknown keys, types, ranges)."""
    hp = default_hyperparameters(algo)
    overrides = dict(overrides or {})
    unknown = sorted(set(overrides) - set(hp))
    if unknown:
        raise ValueError(f"unknown hyperparameter(s) {unknown}; expected some of {sorted(hp)}")
    hp.update(overrides)
    for key in ("rollout_steps", "epochs", "minibatch_frames"):
        _number(hp, key, 0, integer=True)
    _number(hp, "lr", 0.0, 1.0)
    _number(hp, "gamma", 0.0, 1.0)
    _number(hp, "gae_lambda", 0.0, 1.0, closed_low=True)
    _number(hp, "clip_epsilon", 0.0, 1.0)
    for key in ("entropy_coeff", "critic_coeff"):
        _number(hp, key, 0.0, closed_low=True)
    for key in ("max_grad_norm", "shaping_scale", "clip_obs"):
        _number(hp, key, 0.0)
    for key in ("log_std_init", "speed_log_std"):
        _number(hp, key, -20.0, 2.0)
    arch = hp["net_arch"]
    if not (isinstance(arch, (list, tuple)) and arch and all(isinstance(n, int) and not isinstance(n, bool) and n > 0
                                                             for n in arch)):
        raise ValueError(f"hyperparameter net_arch must be a non-empty list of positive layer widths, got {arch!r}")
    hp["net_arch"] = list(arch)
    choice("hyperparameter shaping", hp["shaping"], SHAPINGS)
    choice("hyperparameter lr_schedule", hp["lr_schedule"], LR_SCHEDULES)
    if "critic_input" in hp:
        choice("hyperparameter critic_input", hp["critic_input"], CRITIC_INPUTS)
    if not isinstance(hp["normalize_reward"], bool):
        raise TypeError(f"hyperparameter normalize_reward must be True or False, got {hp['normalize_reward']!r}")
    return hp


def _versions() -> dict[str, str]:
    return {"uav_pursuit_env": uav_pursuit_env.__version__, "torch": torch.__version__,
            "torchrl": torchrl.__version__, "tensordict": tensordict.__version__, "python": platform.python_version()}


def make_config(algo: str = "mappo", scenario: str = DEFAULT_SCENARIO, overrides: Mapping[str, Any] | None = None,
                hyperparameters: Mapping[str, Any] | None = None,
                train: Mapping[str, Any] | None = None, team: str = "chasers") -> PolicyConfig:
    """A checked :class:`~baselines.policy_config.PolicyConfig` for ``algo`` (``"mappo"`` or ``"ippo"``)
    of ``team`` (``"target"``: the target agent of a pursuit-evasion game).

    ``scenario`` is a preset name; ``overrides`` may set
    :data:`baselines.policy_config.OVERRIDABLE` fields (default :data:`DEFAULT_OVERRIDES`); MAPPO
    needs a scenario whose world hands out a global state (:func:`check_state_available`).
    """
    choice("algo", algo, ALGORITHMS)
    overrides = DEFAULT_OVERRIDES if overrides is None else overrides
    config = PolicyConfig.create(algo, scenario, overrides, train=train, versions=_versions(), team=team)
    return dataclasses.replace(config, hyperparameters=check_hyperparameters(algo, hyperparameters))


def reads_state(algo: str, hyperparameters: Mapping[str, Any]) -> bool:
    """Whether ``algo``'s critic reads the env's global ``"state"`` (MAPPO with ``critic_input="state"``;
    a checkpoint saved before the option existed has no ``critic_input`` and a state critic)."""
    return algo == "mappo" and hyperparameters.get("critic_input", "state") == "state"


def check_state_available(algo: str, env: Any) -> None:
    """MAPPO's critic reads the env's global ``"state"``: a ``ValueError`` if ``env`` has none."""
    if algo == "mappo" and "state" not in env.observation_spec.keys():
        raise ValueError("algo 'mappo' needs the env's global state for its centralised critic, but this env "
                         "hands out none (PursuitTorchRLEnv(..., state=False)); use algo 'ippo' or an env with a state")


# ---------------------------------------------------------------------------------------------
# networks
# ---------------------------------------------------------------------------------------------
class RunningNorm(nn.Module):
    """``clip((x - mean) / sqrt(var + epsilon))`` with running statistics over everything seen.

    The statistics are buffers (saved in the ``state_dict``) and change only in :meth:`update`,
    never in ``forward``, so that a batch is scored with the statistics it was collected with.
    """

    def __init__(self, size: int, clip: float = CLIP, epsilon: float = EPSILON) -> None:
        super().__init__()
        self.register_buffer("mean", torch.zeros(size, dtype=torch.float64))
        self.register_buffer("var", torch.ones(size, dtype=torch.float64))
        self.register_buffer("count", torch.tensor(1e-4, dtype=torch.float64))
        self.clip, self.epsilon = float(clip), float(epsilon)

    @torch.no_grad()
    def update(self, x: torch.Tensor) -> None:
        """Merge the statistics of ``x`` ``(..., size)`` (parallel-variance update)."""
        x = x.detach().reshape(-1, self.mean.shape[0]).to(torch.float64)
        n = x.shape[0]
        if n == 0:
            return
        mean, var = x.mean(0), x.var(0, unbiased=False)
        total = self.count + n
        delta = mean - self.mean
        self.var.copy_((self.var * self.count + var * n + delta**2 * self.count * n / total) / total)
        self.mean.add_(delta * n / total)
        self.count.copy_(total)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        scale = torch.sqrt(self.var + self.epsilon).to(x.dtype)
        return ((x - self.mean.to(x.dtype)) / scale).clamp(-self.clip, self.clip)

    def statistics(self) -> dict[str, Any]:
        """The statistics as a saved model keeps them (:class:`baselines.normalisation.Statistics`)."""
        return Statistics(self.mean.cpu().numpy(), self.var.cpu().numpy(), float(self.count), self.epsilon, self.clip).to_dict()


class EgocentricFeatures(Transform):
    """Writes ``config.network_input`` (:func:`baselines.features.egocentric_features`; a target's
    :func:`~baselines.features.target_features`) of the float observations ``(group, "observation")``
    to ``(group, "features")`` at reset and step, ``group`` the one ``config``'s team plays."""

    def __init__(self, config: PolicyConfig) -> None:
        self.group = group_of(config)
        super().__init__(in_keys=[(self.group, "observation")], out_keys=[features_key(self.group)])
        self.config = config
        self.size = int(config.network_input(np.zeros((1, config.layout["observation_dim"]))).shape[-1])

    def _apply_transform(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.from_numpy(self.config.network_input(obs.detach().cpu().numpy())).to(obs.device)

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        return self._call(tensordict_reset)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        obs = observation_spec[self.group, "observation"]
        observation_spec[features_key(self.group)] = Unbounded(shape=(*obs.shape[:-1], self.size), dtype=torch.float32,
                                                   device=obs.device)
        return observation_spec


class StateCritic(nn.Module):
    """MAPPO's centralised critic, agent-specific: ``V_i = MLP(norm(state), norm(features_i), onehot(i))``,
    one network for all agents. The global state (every vehicle's truth) centralises it; the agent's
    own features tell it which slot error agent i is paid on (the agent-specific global state of
    Yu et al., "The Surprising Effectiveness of PPO in Cooperative Multi-Agent Games", 2022)."""

    def __init__(self, state_dim: int, n_features: int, n_agents: int, net_arch: Sequence[int], clip: float) -> None:
        super().__init__()
        self.n_agents = n_agents
        self.norm = RunningNorm(state_dim, clip)
        self.features_norm = RunningNorm(n_features, clip)
        self.mlp = orthogonal_init(MLP(in_features=state_dim + n_features + n_agents, out_features=1,
                                       num_cells=list(net_arch), activation_class=nn.Tanh), 1.0)
        self.register_buffer("ids", torch.eye(n_agents))

    def forward(self, state: torch.Tensor, features: torch.Tensor) -> torch.Tensor:
        lead = state.shape[:-1]
        s = self.norm(state.to(torch.float32)).unsqueeze(-2).expand(*lead, self.n_agents, state.shape[-1])
        ids = self.ids.expand(*lead, self.n_agents, self.n_agents)
        return self.mlp(torch.cat((s, self.features_norm(features), ids), dim=-1))


class TeamCritic(nn.Module):
    """MAPPO's centralised critic on the team's observations: ``V_i = MLP(norm(features_i),
    norm(features_1), ..., norm(features_N), onehot(i))``, one network for all agents. Every agent's
    egocentric features (its slot error, its neighbours, its estimate of the target) in the same
    normalised units the actors read, where the env's state holds absolute positions in which a slot
    error of centimetres is a difference of two numbers of hundreds of metres."""

    def __init__(self, n_features: int, n_agents: int, net_arch: Sequence[int], clip: float) -> None:
        super().__init__()
        self.n_agents = n_agents
        self.features_norm = RunningNorm(n_features, clip)
        self.mlp = orthogonal_init(MLP(in_features=(n_agents + 1) * n_features + n_agents, out_features=1,
                                       num_cells=list(net_arch), activation_class=nn.Tanh), 1.0)
        self.register_buffer("ids", torch.eye(n_agents))

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        own = self.features_norm(features)
        lead = own.shape[:-2]
        team = own.reshape(*lead, 1, -1).expand(*lead, self.n_agents, own.shape[-2] * own.shape[-1])
        return self.mlp(torch.cat((own, team, self.ids.expand(*lead, self.n_agents, self.n_agents)), dim=-1))


@torch.no_grad()
def orthogonal_init(net: nn.Module, output_gain: float) -> nn.Module:
    """Orthogonal weights (gain sqrt 2 on the hidden layers, ``output_gain`` on the last), zero biases:
    with a small ``output_gain`` the actor starts near the neutral command, as SB3's PPO does."""
    weights = [p for name, p in net.named_parameters() if name.endswith("weight") and p.ndim == 2]
    for i, weight in enumerate(weights):
        nn.init.orthogonal_(weight, gain=output_gain if i == len(weights) - 1 else math.sqrt(2.0))
    for name, p in net.named_parameters():
        if name.endswith("bias"):
            p.zero_()
    return net


@dataclass
class Modules:
    """The networks of one agent group's learner: ``actor_net`` (features -> loc, scale) inside the
    probabilistic ``actor``, ``critic_net`` inside the ``critic`` (writes ``(group,
    "state_value")``), and the normalisers :func:`update_normalisers` feeds."""

    actor_net: nn.Sequential
    actor: ProbabilisticActor
    critic_net: nn.Module
    critic: TensorDictModule
    algo: str
    group: str = GROUP

    @property
    def feature_norms(self) -> list[RunningNorm]:
        return [self.actor_net[0], self.critic_net[0] if self.algo == "ippo" else self.critic_net.features_norm]

    @property
    def reads_state(self) -> bool:
        """The critic reads the env's global state (:class:`StateCritic`)."""
        return isinstance(self.critic_net, StateCritic)

    def update_normalisers(self, data: TensorDictBase) -> None:
        for norm in self.feature_norms:
            norm.update(data.get(features_key(self.group)))
        if self.reads_state:
            self.critic_net.norm.update(data.get("state"))

    def obs_norm(self) -> dict[str, Any]:
        state = self.critic_net.norm.statistics() if self.reads_state else None
        return {"features": self.actor_net[0].statistics(), "state": state}


def build_modules(config: PolicyConfig, n_features: int, state_dim: int | None) -> Modules:
    """Actor and critic for ``config`` (``state_dim``: the env's state width, None if it has none),
    of the agent group its team plays: the chasers, or the target agent (a group of one)."""
    g = group_of(config)
    hp, n = config.hyperparameters, n_agents(config)
    features = features_key(g)
    action_dim = int(config.layout["action_dim"])
    arch = hp["net_arch"]

    def agents_mlp(outputs: int, gain: float) -> MultiAgentMLP:
        return orthogonal_init(MultiAgentMLP(n_agent_inputs=n_features, n_agent_outputs=outputs, n_agents=n,
                                             centralised=False, share_params=True, depth=len(arch), num_cells=arch,
                                             activation_class=nn.Tanh), gain)

    log_std = torch.full((action_dim,), float(hp["log_std_init"]))
    log_std[0] = float(hp["speed_log_std"])
    scale = AddStateIndependentNormalScale(action_dim, init_value=0.0)
    with torch.no_grad():
        scale.state_independent_scale.copy_(log_std)
    actor_net = nn.Sequential(RunningNorm(n_features, hp["clip_obs"]), agents_mlp(action_dim, 0.01), scale)
    actor = ProbabilisticActor(
        TensorDictModule(actor_net, in_keys=[features], out_keys=[(g, "loc"), (g, "scale")]),
        in_keys=[(g, "loc"), (g, "scale")], out_keys=[(g, "action")], distribution_class=TanhNormal,
        distribution_kwargs={"low": -1.0, "high": 1.0}, return_log_prob=True,
        log_prob_keys=[(g, "action_log_prob")])
    if reads_state(config.algo, hp):
        if state_dim is None:
            raise ValueError("algo 'mappo' needs the env's global state for its centralised critic")
        critic_net: nn.Module = StateCritic(state_dim, n_features, n, arch, hp["clip_obs"])
        critic_in = ["state", features]
    elif config.algo == "mappo":
        critic_net = TeamCritic(n_features, n, arch, hp["clip_obs"])
        critic_in = [features]
    else:
        critic_net = nn.Sequential(RunningNorm(n_features, hp["clip_obs"]), agents_mlp(1, 1.0))
        critic_in = [features]
    critic = TensorDictModule(critic_net, in_keys=critic_in, out_keys=[(g, "state_value")])
    return Modules(actor_net, actor, critic_net, critic, config.algo, g)


def make_env(config: PolicyConfig, n_envs: int, seed: int | None = None, device: Any = "cpu",
             target: PolicyConfig | None = None) -> TransformedEnv:
    """The training env: :class:`PursuitTorchRLEnv` (with the global state where MAPPO's critic
    reads it) plus :class:`EgocentricFeatures` of the chasers, and of the target agent with its
    ``target`` config (the pursuit-evasion game, both groups trained)."""
    state = reads_state(config.algo, config.hyperparameters)
    env = PursuitTorchRLEnv(config.scenario, n_envs, device=device, seed=seed, state=state, **config.overrides)
    if state:
        check_state_available(config.algo, env)
    features = [EgocentricFeatures(c) for c in (config, target) if c is not None]
    return TransformedEnv(env, features[0] if len(features) == 1 else Compose(*features))


# ---------------------------------------------------------------------------------------------
# the policy, checkpoints
# ---------------------------------------------------------------------------------------------
class TorchRLPolicy(BatchPolicy):
    """A trained actor with the scripted policy's interface: ``act_batch(obs (B, N, D)) -> (B, N, A)``
    (deterministic: the squashed mean), ``act(observations dict)``, ``reset()`` (stateless); a
    target agent's (``team == "target"``) ``act_batch(target_obs (B, D)) -> (B, 3)``, as
    :class:`~baselines.learners.sb3.SB3Policy`'s.

    Observations go through the training path: cast to float32 as the env hands them out, then
    ``config.network_input`` (egocentric features) and the actor's own normalisation. ``overrides``
    are the scenario overrides it was trained with.
    """

    def __init__(self, actor: ProbabilisticActor, config: PolicyConfig, name: str | None = None) -> None:
        self.actor = actor
        self.config = config
        self.overrides = dict(config.overrides)
        self.team = config.team
        self.group = group_of(config)
        self.name = name or config.algo.upper() + (" evader" if self.team == "target" else "")
        self.residual_scale = None
        self.n = n_agents(config)
        self.obs_dim = int(config.layout["observation_dim"])
        self.action_dim = int(config.layout["action_dim"])
        self.agents = [TARGET_AGENT] if self.team == "target" else agent_names(self.n)
        self.device = next(actor.parameters()).device

    def reset(self) -> None:
        """Stateless: nothing to forget between episodes."""

    @torch.no_grad()
    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs)
        shape = (self.obs_dim,) if self.team == "target" else (self.n, self.obs_dim)
        if obs.ndim != 1 + len(shape) or obs.shape[1:] != shape:
            raise ValueError(f"obs must have shape (B, {', '.join(map(str, shape))}), got {obs.shape}")
        agents = obs.reshape(obs.shape[0], self.n, self.obs_dim)
        features = torch.from_numpy(self.config.network_input(agents.astype(np.float32))).to(self.device)
        td = TensorDict({self.group: TensorDict({"features": features}, batch_size=agents.shape[:2])},
                        batch_size=agents.shape[:1], device=self.device)
        with set_exploration_type(ExplorationType.DETERMINISTIC), one_torch_thread():
            action = self.actor(td).get((self.group, "action"))
        return action.cpu().numpy().astype(np.float32).reshape(obs.shape[:-1] + (self.action_dim,))


def save_checkpoint(path: str | Path, modules: Modules, config: PolicyConfig,
                    optimizer: torch.optim.Optimizer | None = None, timesteps: int = 0) -> Path:
    """Write the networks, the config (with the normalisation statistics) and the optimiser state."""
    path = Path(path)
    if path.suffix != ".pt":
        raise ValueError(f"checkpoint path must end with .pt, got {str(path)!r}")
    path.parent.mkdir(parents=True, exist_ok=True)
    config = dataclasses.replace(config, obs_norm=modules.obs_norm())
    payload = {"kind": CHECKPOINT_KIND, "format": CHECKPOINT_FORMAT, "config": config.to_json(),
               "timesteps": int(timesteps), "actor": modules.actor_net.state_dict(),
               "critic": modules.critic_net.state_dict(),
               "optimizer": optimizer.state_dict() if optimizer is not None else None}
    with atomic_path(path) as temp:  # a reader never sees half a checkpoint
        torch.save(payload, temp)
    return path


def read_checkpoint(path: str | Path, algo: str | None = None) -> tuple[dict[str, Any], PolicyConfig]:
    """``(payload, config)`` of a checkpoint written by :func:`save_checkpoint`; with ``algo``, a
    checkpoint of another algorithm is refused."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint {str(path)!r} does not exist")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many kinds (pickle, zip, EOF) for a file that is not a checkpoint
        raise ValueError(f"{str(path)!r} is not a TorchRL MAPPO/IPPO checkpoint (baselines.learners.torchrl); "
                         f"an SB3 model (.zip) loads with baselines.learners.sb3.load_policy ({type(exc).__name__})") from None
    if not isinstance(payload, dict) or payload.get("kind") != CHECKPOINT_KIND:
        raise ValueError(f"{str(path)!r} is not a TorchRL MAPPO/IPPO checkpoint (baselines.learners.torchrl)")
    if payload.get("format") != CHECKPOINT_FORMAT:
        raise ValueError(f"{str(path)!r}: unsupported checkpoint format {payload.get('format')!r} "
                         f"(expected {CHECKPOINT_FORMAT})")
    config = PolicyConfig.from_json(payload["config"], str(path))
    choice(f"{path}: algo", config.algo, ALGORITHMS)
    if algo is not None and config.algo != choice("algo", algo, ALGORITHMS):
        raise ValueError(f"{str(path)!r} is a {config.algo} checkpoint, not {algo}: its critic is "
                         f"{'centralised' if config.algo == 'mappo' else 'decentralised (own features)'}")
    return payload, config


def restore_modules(payload: Mapping[str, Any], config: PolicyConfig) -> Modules:
    """The networks of a checkpoint's ``payload`` (read by :func:`read_checkpoint`)."""
    n_features = EgocentricFeatures(config).size
    state_dim = None
    if reads_state(config.algo, config.hyperparameters):
        state_dim = int(payload["critic"]["norm.mean"].shape[0])
    modules = build_modules(config, n_features, state_dim)
    modules.actor_net.load_state_dict(payload["actor"])
    modules.critic_net.load_state_dict(payload["critic"])
    return modules


def load_policy(path: str | Path, algo: str | None = None, scenario: Any = None, device: Any = "cpu") -> TorchRLPolicy:
    """The deterministic :class:`TorchRLPolicy` of a checkpoint; ``algo`` (``"mappo"``/``"ippo"``)
    refuses a checkpoint of the other algorithm, ``scenario`` one of another observation layout."""
    device = check_device(device)
    payload, config = read_checkpoint(path, algo)
    if scenario is not None:
        check_layout(config, uav_pursuit_env.make_scenario(scenario) if isinstance(scenario, str) else scenario,
                         f"checkpoint {str(path)!r}")
    modules = restore_modules(payload, config)
    modules.actor.to(device)
    return TorchRLPolicy(modules.actor, config)


# ---------------------------------------------------------------------------------------------
# training
# ---------------------------------------------------------------------------------------------
class TrainingReward:
    """The learner's reward ``("next", group, "train_reward")`` of a collected batch ``[B, T]``:
    the env's per-agent reward plus the potential-based shaping of :mod:`baselines.shaping`
    (a truncation keeps ``Phi(s')``, as GAE bootstraps there), then divided by the
    running standard deviation of each agent's discounted return (clipped to +-10). The shaping is
    of the chasers' distance to their slots: a target agent's config has none
    (:func:`game_target_config`)."""

    def __init__(self, hyperparameters: Mapping[str, Any], n_envs: int, n_agents: int, group: str = GROUP) -> None:
        self.group = group
        self.gamma = float(hyperparameters["gamma"])
        self.shaping = hyperparameters["shaping"] != "none"
        self.scale = float(hyperparameters["shaping_scale"])
        self.normalize = bool(hyperparameters["normalize_reward"])
        self.returns = torch.zeros(n_envs, n_agents, 1, dtype=torch.float64)
        self.rms = RunningNorm(1)

    @torch.no_grad()
    def __call__(self, data: TensorDictBase) -> torch.Tensor:
        reward = data.get(("next", self.group, "reward")).to(torch.float64)
        if self.shaping:
            info, nxt = data.get((GROUP, "info")), data.get(("next", GROUP))
            terminated = nxt.get("terminated")
            phi = potential(info.get("distance_to_slot").to(torch.float64), self.scale)
            phi_next = potential(nxt.get(("info", "distance_to_slot")).to(torch.float64), self.scale)
            reward = shaped_reward(reward, phi, phi_next, terminated, self.gamma)
        if self.normalize:
            done = data.get(("next", self.group, "done"))
            discounted = torch.empty_like(reward)
            for t in range(reward.shape[1]):
                self.returns = self.returns * self.gamma + reward[:, t]
                discounted[:, t] = self.returns
                self.returns = torch.where(done[:, t], 0.0, self.returns)
            self.rms.update(discounted)
            reward = (reward / torch.sqrt(self.rms.var + 1e-8)).clamp(-10.0, 10.0)
        data.set(("next", *train_reward_key(self.group)), reward.to(torch.float32))
        return reward


class EpisodeReturns:
    """Per-agent returns of ``group``'s episodes that ended in collected batches (the env's own reward)."""

    def __init__(self, n_envs: int, n_agents: int, group: str = GROUP) -> None:
        self.group = group
        self.running = torch.zeros(n_envs, n_agents, dtype=torch.float64)

    def __call__(self, data: TensorDictBase) -> list[float]:
        reward = data.get(("next", self.group, "reward"))[..., 0].to(torch.float64)
        done = data.get(("next", "done"))[..., 0]
        finished = []
        for t in range(reward.shape[1]):
            self.running += reward[:, t]
            ended = done[:, t]
            finished += self.running[ended].mean(-1).tolist()
            self.running[ended] = 0.0
        return finished


@dataclass
class TrainingRun:
    """What :func:`train` runs, every part checked (see :func:`resolve`)."""

    config: PolicyConfig
    logdir: Path
    device: torch.device
    timesteps: int
    n_envs: int
    seed: int
    val_episodes: int
    threads: int
    resume: Path | None
    start: int = 0  # agent timesteps the resume checkpoint was trained for
    #: The target agent's config where the scenario has one (the pursuit-evasion game): both groups train.
    target_config: PolicyConfig | None = None

    @property
    def configs(self) -> list[PolicyConfig]:
        """The config of every group trained: the chasers', then the target's if it trains."""
        return [self.config] + ([] if self.target_config is None else [self.target_config])


def resolve(algo: str = "mappo", scenario: str = DEFAULT_SCENARIO, overrides: Mapping[str, Any] | None = None,
            timesteps: int | None = None, n_envs: int | None = None, seed: int = 0, device: Any = "cpu",
            logdir: str | Path | None = None, hyperparameters: Mapping[str, Any] | None = None,
            val_episodes: int = 8, resume: str | Path | None = None, threads: int = 1) -> TrainingRun:
    """Check every argument of :func:`train`: nothing is created, written or trained (``logdir``
    must exist and take new files, or be creatable)."""
    config = make_config(algo, scenario, overrides, hyperparameters)
    target_config = game_target_config(config)
    timesteps = positive_int("timesteps", DEFAULT_TIMESTEPS if timesteps is None else timesteps)
    n_envs = positive_int("n_envs", DEFAULT_N_ENVS if n_envs is None else n_envs)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    device = check_device(device)
    val_episodes = positive_int("val_episodes", val_episodes)
    threads = positive_int("threads", threads)
    hp = config.hyperparameters
    frames = n_envs * hp["rollout_steps"]
    if hp["minibatch_frames"] > frames:
        raise ValueError(f"hyperparameter minibatch_frames ({hp['minibatch_frames']}) exceeds the frames of one "
                         f"iteration (n_envs x rollout_steps = {frames})")
    start = 0
    if resume is not None:
        resume = Path(resume)
        start = _resumable(resume, config)
        if target_config is not None:  # the game: the target's checkpoint of the same point, beside it
            target = team_path(resume, target_config)
            if not target.is_file():
                raise ValueError(f"--resume: a {algo} run of the pursuit-evasion game trains both teams; the target's "
                                 f"checkpoint {str(target)!r} must lie beside {str(resume)!r}")
            _resumable(target, target_config)
    name = f"{algo}-{scenario}-{ObsMode(config.make_scenario().obs_mode).value}-s{seed}"
    logdir = Path(logdir) if logdir is not None else Path("runs") / name
    output_dir("logdir", logdir)
    train_settings = {"timesteps": timesteps, "n_envs": n_envs, "seed": int(seed), "device": str(device),
                      "threads": threads, "val_episodes": val_episodes,
                      "resume": None if resume is None else str(resume)}
    config = dataclasses.replace(config, train=train_settings)
    if target_config is not None:
        target_config = dataclasses.replace(target_config, train=train_settings)
    return TrainingRun(config, logdir, device, timesteps, n_envs, int(seed), val_episodes, threads, resume, start,
                       target_config)


def game_target_config(config: PolicyConfig) -> PolicyConfig | None:
    """The target agent's config beside the chasers' ``config`` where its scenario has a target
    agent (both teams train), else None: the same algorithm, scenario and hyperparameters, but no
    shaping (the target learns from its zero-sum reward, as ``train.py --team target`` does)."""
    if not isinstance(config.make_scenario().target_program, AgentTarget):
        return None
    return make_config(config.algo, config.scenario, config.overrides, {**config.hyperparameters, "shaping": "none"},
                       dict(config.train), team="target")


def _resumable(path: Path, config: PolicyConfig) -> int:
    """The agent timesteps the checkpoint ``path`` was trained for, once checked against ``config``:
    its algorithm, its team, its observation layout and the networks it fits."""
    source = f"resume checkpoint {str(path)!r}"
    payload, saved = read_checkpoint(path, config.algo)
    if saved.team != config.team:
        raise ValueError(f"{source} flies the {saved.team}; this run trains the {config.team} from it")
    check_layout(saved, config.make_scenario(), source)
    try:
        restore_modules(payload, config)
    except (RuntimeError, KeyError) as exc:  # load_state_dict on networks of another shape
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ValueError(f"{source} does not fit the networks of these hyperparameters (net_arch "
                         f"{config.hyperparameters['net_arch']}; it was trained with "
                         f"{saved.hyperparameters.get('net_arch')}): {first}") from None
    return int(payload.get("timesteps", 0))


def _ppo_loss(modules: Modules, hp: Mapping[str, Any]) -> ClipPPOLoss:
    loss = ClipPPOLoss(actor_network=modules.actor, critic_network=modules.critic, clip_epsilon=hp["clip_epsilon"],
                       entropy_bonus=hp["entropy_coeff"] > 0, entropy_coeff=hp["entropy_coeff"] or None,
                       critic_coeff=hp["critic_coeff"], loss_critic_type="l2", normalize_advantage=True,
                       normalize_advantage_exclude_dims=(-2,))  # per agent: the pinned one earns differently
    g = modules.group
    loss.set_keys(reward=train_reward_key(g), action=(g, "action"), value=(g, "state_value"),
                  sample_log_prob=(g, "action_log_prob"), done=(g, "done"), terminated=(g, "terminated"),
                  advantage=(g, "advantage"), value_target=(g, "value_target"))  # each group's own
    loss.make_value_estimator(ValueEstimators.GAE, gamma=hp["gamma"], lmbda=hp["gae_lambda"])
    return loss


def _update(loss: ClipPPOLoss, optimizer: torch.optim.Optimizer, buffer: ReplayBuffer, data: TensorDictBase,
            hp: Mapping[str, Any], group: str = GROUP) -> dict[str, float]:
    """GAE on ``data``, then ``epochs`` passes of clipped-PPO minibatch steps of ``group``'s
    learner; mean loss terms."""
    with torch.no_grad():
        loss.value_estimator(data, params=loss.critic_network_params, target_params=loss.target_critic_network_params)
    keys = [features_key(group), "state", (group, "action"), (group, "action_log_prob"), (group, "state_value"),
            loss.tensor_keys.advantage, loss.tensor_keys.value_target]
    flat = data.select(*keys, strict=False).reshape(-1)  # what the loss reads once the advantages are in
    buffer.empty()
    buffer.extend(flat)
    params = [p for group in optimizer.param_groups for p in group["params"]]
    logs: dict[str, list[float]] = {}
    for _ in range(hp["epochs"]):
        for _ in range(max(1, flat.shape[0] // hp["minibatch_frames"])):
            out = loss(buffer.sample())
            total = out["loss_objective"] + out["loss_critic"]
            if "loss_entropy" in out.keys():
                total = total + out["loss_entropy"]
            optimizer.zero_grad()
            total.backward()
            logs.setdefault("grad_norm", []).append(float(nn.utils.clip_grad_norm_(params, hp["max_grad_norm"])))
            optimizer.step()
            for key in ("loss_objective", "loss_critic", "clip_fraction", "kl_approx", "explained_variance"):
                if key in out.keys():
                    logs.setdefault(key, []).append(float(out[key].detach().mean()))
    return {k: float(np.mean(v)) for k, v in logs.items()}


def team_path(path: Path, config: PolicyConfig) -> Path:
    """Where a model file of ``config``'s team goes when both teams train: the chasers' at ``path``
    (``final_model.pt``), the target's beside it (``final_target_model.pt``, ``checkpoints/
    target_model_<steps>_steps.pt``)."""
    return path if config.team == "chasers" else path.with_name(path.name.replace("model", "target_model", 1))


@dataclass
class _Team:
    """One agent group's learner in a training session: its config, networks, optimiser, loss and
    minibatch buffer, its learner reward and its episode returns."""

    config: PolicyConfig
    modules: Modules
    optimizer: torch.optim.Optimizer
    loss: ClipPPOLoss
    buffer: ReplayBuffer
    rewards: TrainingReward
    returns: EpisodeReturns


class _Monitor:
    """Validation on fixed seeds (:class:`baselines.validation.Validation`: ``evaluations.json``, the
    best model; TensorBoard) and checkpoints, at 1/10 and 1/4 of the run. Where both teams train,
    the chasers are validated against the target as it is at that point, and every model file is
    saved for both (:func:`team_path`)."""

    def __init__(self, run: TrainingRun, teams: Sequence[_Team], writer: Any, label: str, t0: float,
                 on_checkpoint: Callable[[int], None] | None = None,
                 on_save: Callable[[Path, int], None] | None = None) -> None:
        self.run, self.teams, self.writer = run, list(teams), writer
        self.on_checkpoint, self.on_save = on_checkpoint, on_save
        target = next((TorchRLPolicy(t.modules.actor, t.config) for t in teams if t.config.team == "target"), None)
        self.validation = Validation(run.logdir, label, run.config.scenario, run.config.overrides, run.val_episodes, t0,
                                     opponent=target)
        self.eval_freq = max(1, run.timesteps // VALIDATIONS)
        self.checkpoint_freq = max(1, run.timesteps // rundir.CHECKPOINTS)

    def due(self, before: int, now: int, every: int) -> bool:
        return now // every > before // every

    def validate(self, timesteps: int) -> dict[str, tuple[float, float]]:
        run, chasers = self.run, self.teams[0]
        best = run.logdir / "best_model.pt"
        summary = self.validation(TorchRLPolicy(chasers.modules.actor, run.config), timesteps,
                                  lambda: self.save(best, timesteps))
        for key, (mean, _) in summary.items():
            self.writer.add_scalar(f"eval/{key}", mean, timesteps)
        return summary

    def after(self, before: int, now: int) -> None:
        if self.due(before, now, self.eval_freq):
            self.validate(now)
        if self.due(before, now, self.checkpoint_freq):
            self.save(self.run.logdir / "checkpoints" / f"model_{now}_steps.pt", now)
            if self.on_checkpoint is not None:
                self.on_checkpoint(now)

    def save(self, path: Path, timesteps: int) -> Path:
        """Write the checkpoint ``path`` of the chasers' networks trained for ``timesteps`` (and the
        target's beside it where it trains), then tell ``on_save`` of each file."""
        for team in self.teams:
            written = save_checkpoint(team_path(path, team.config), team.modules, team.config, team.optimizer, timesteps)
            if self.on_save is not None:
                self.on_save(written, timesteps)
        return path


def _start(run: TrainingRun) -> tuple[TransformedEnv, list[tuple[Modules, torch.optim.Optimizer]], int]:
    """Seeded env and every trained group's networks (the chasers' from the resume checkpoint if
    any) with their optimisers, and the agent timesteps done."""
    torch.manual_seed(run.seed)
    env = make_env(run.config, run.n_envs, run.seed, run.device, run.target_config)
    state_dim = env.observation_spec["state"].shape[-1] if "state" in env.observation_spec.keys() else None
    done, payloads = 0, []
    if run.resume is not None:  # every team from its checkpoint of that point (team_path)
        payloads = [read_checkpoint(team_path(run.resume, c), c.algo)[0] for c in run.configs]
        built = [restore_modules(p, c) for p, c in zip(payloads, run.configs)]
        done = int(payloads[0].get("timesteps", 0))
    else:
        built = [build_modules(c, env.observation_spec[features_key(group_of(c))].shape[-1], state_dim)
                 for c in run.configs]
    first = env.reset() if run.resume is None else None  # first statistics from the episodes' first observations
    learners = []
    for modules in built:
        modules.actor.to(run.device)
        modules.critic.to(run.device)
        if first is not None:
            modules.update_normalisers(first)
        params = list(modules.actor_net.parameters()) + list(modules.critic_net.parameters())
        learners.append((modules, torch.optim.Adam(params, lr=run.config.hyperparameters["lr"])))
    for (_, optimizer), payload in zip(learners, payloads):
        if payload.get("optimizer") is not None:
            optimizer.load_state_dict(payload["optimizer"])
    return env, learners, done


def _log_iteration(writer: Any, timesteps: int, logs: Mapping[str, float], returns: Sequence[float],
                   modules: Modules, fps: float | None, prefix: str = "train/") -> None:
    """One iteration's TensorBoard scalars of a group's learner (the target's under ``target/``)."""
    for key, value in logs.items():
        writer.add_scalar(f"{prefix}{key}", value, timesteps)
    if returns:
        writer.add_scalar(f"{prefix}episode_return", float(np.mean(returns)), timesteps)
    std = modules.actor_net[2].state_independent_scale.detach().exp()
    writer.add_scalar(f"{prefix}std_speed", float(std[0]), timesteps)
    writer.add_scalar(f"{prefix}std_others", float(std[1:].mean()), timesteps)
    if fps is not None:
        writer.add_scalar("time/agent_steps_per_s", fps, timesteps)


def train(algo: str = "mappo", scenario: str = DEFAULT_SCENARIO, overrides: Mapping[str, Any] | None = None,
          timesteps: int | None = None, n_envs: int | None = None, seed: int = 0, device: Any = "cpu",
          logdir: str | Path | None = None, hyperparameters: Mapping[str, Any] | None = None, progress: bool = True,
          *, val_episodes: int = 8, resume: str | Path | None = None, threads: int = 1) -> dict[str, Any]:
    """Train MAPPO or IPPO; returns the run's summary (``checkpoint``: the final model's path,
    ``policy``: the trained :class:`TorchRLPolicy`, ``history``: the validation curve).

    ``timesteps`` are agent timesteps (rounded up to whole iterations of ``n_envs x rollout_steps``
    env frames of N agents each), ``n_envs`` the episodes stepped together, ``overrides`` the
    scenario overrides (default :data:`DEFAULT_OVERRIDES`), ``hyperparameters`` changes to
    :func:`default_hyperparameters`; ``resume`` continues from a checkpoint of the same algorithm
    and layout. Writes to ``logdir`` (default ``runs/<algo>-<scenario>-<obs_mode>-s<seed>``):
    TensorBoard logs (``tb/``), ``checkpoints/``, ``evaluations.json`` (validation on held-out
    seeds), ``best_model.pt`` and ``final_model.pt``. Every argument is checked first
    (:func:`resolve`), before ``logdir`` is created.
    """
    run = resolve(algo, scenario, overrides, timesteps, n_envs, seed, device, logdir, hyperparameters, val_episodes,
                  resume, threads)
    return train_run(run, progress)


def rollout_bytes(config: PolicyConfig, n_envs: int) -> int:
    """About the bytes an iteration's rollout takes (float32): the collector's batch of ``n_envs x
    rollout_steps`` env frames -- per agent the observation and the features of this step and the
    next, the action with the distribution's location and scale, and a few numbers (reward, log-
    probability, value, done flags, step diagnostics); MAPPO's global state of both steps too --
    three times over (the batch, the replay buffer's copy of it, the value targets and minibatches
    of the update)."""
    layout = config.layout
    per_agent = 2 * (layout["observation_dim"] + EgocentricFeatures(config).size) + 3 * layout["action_dim"] + 8
    state = (2 * ObservationLayout.for_scenario(config.make_scenario()).state.width
             if reads_state(config.algo, config.hyperparameters) else 0)
    frames = int(n_envs) * int(config.hyperparameters["rollout_steps"])
    return 3 * frames * 4 * (n_agents(config) * per_agent + state)  # MAPPO's state: once per team, erring high


def iteration_timesteps(config: PolicyConfig, n_envs: int) -> int:
    """Agent timesteps of one training iteration: ``n_envs x rollout_steps`` env frames of N agents."""
    return int(n_envs) * int(config.hyperparameters["rollout_steps"]) * int(config.layout["n_chasers"])


@dataclass
class _Training:
    """The parts of one training session, built in a fixed order (the torch seed is drawn from in it):
    one :class:`_Team` per trained group, the chasers first."""

    env: TransformedEnv
    teams: list[_Team]
    done: int
    collector: Collector
    frames_per_batch: int
    iterations: int


def _setup(run: TrainingRun) -> _Training:
    hp = run.config.hyperparameters
    env, learners, done = _start(run)
    frames_per_batch = run.n_envs * hp["rollout_steps"]
    iterations = math.ceil(run.timesteps / iteration_timesteps(run.config, run.n_envs))
    teams = []
    for config, (modules, optimizer) in zip(run.configs, learners):
        n = n_agents(config)
        buffer = ReplayBuffer(storage=LazyTensorStorage(frames_per_batch, device=run.device),
                              sampler=SamplerWithoutReplacement(), batch_size=hp["minibatch_frames"])
        teams.append(_Team(config, modules, optimizer, _ppo_loss(modules, hp), buffer,
                           TrainingReward(config.hyperparameters, run.n_envs, n, modules.group),
                           EpisodeReturns(run.n_envs, n, modules.group)))
    policy = teams[0].modules.actor if len(teams) == 1 else TensorDictSequential(*(t.modules.actor for t in teams))
    collector = Collector(env, policy, frames_per_batch=frames_per_batch,
                          total_frames=iterations * frames_per_batch, device=run.device, storing_device=run.device,
                          auto_register_policy_transforms=False)
    return _Training(env, teams, done, collector, frames_per_batch, iterations)


def _iterate(run: TrainingRun, parts: _Training, monitor: _Monitor, writer: Any, bar: Any,
             stop: Callable[[], bool] | None) -> tuple[int, bool]:
    """Collect and update every group until the frames are done or ``stop()``; the agent timesteps
    trained (the chasers') and whether ``stop`` ended it."""
    hp, chasers = run.config.hyperparameters, parts.teams[0]
    agent_steps = parts.frames_per_batch * n_agents(chasers.config)
    steps = parts.done
    monitor.validate(steps)
    for k, data in enumerate(parts.collector):
        t_iter = time.time()
        finished = []
        for team in parts.teams:
            if hp["lr_schedule"] == "linear":
                for param_group in team.optimizer.param_groups:
                    param_group["lr"] = hp["lr"] * (1.0 - k / parts.iterations)
            team.rewards(data)
            returns = team.returns(data)
            logs = _update(team.loss, team.optimizer, team.buffer, data, hp, team.modules.group)
            team.modules.update_normalisers(data)
            if team is chasers:
                finished, chaser_logs = returns, logs
            else:
                _log_iteration(writer, steps + agent_steps, logs, returns, team.modules, None, prefix="target/")
        parts.collector.update_policy_weights_()
        before, steps = steps, steps + agent_steps
        _log_iteration(writer, steps, chaser_logs, finished, chasers.modules, agent_steps / max(time.time() - t_iter, 1e-9))
        bar.update(agent_steps)
        if finished:
            bar.set_postfix(episode_return=f"{np.mean(finished):.1f}", refresh=False)
        monitor.after(before, steps)
        if stop is not None and stop():
            return steps, True
    if monitor.validation.last != steps:
        monitor.validate(steps)
    return steps, False


def train_run(run: TrainingRun, progress: bool = True, *, stop: Callable[[], bool] | None = None,
              on_checkpoint: Callable[[int], None] | None = None,
              on_save: Callable[[Path, int], None] | None = None) -> dict[str, Any]:
    """Train a resolved ``run`` (:func:`resolve`), creating its logdir; returns what :func:`train` does
    (and, where both teams train, ``target_checkpoint`` and ``target_policy``).

    ``stop`` is asked after every iteration: when it says True, training ends there (the networks
    have trained on every timestep counted), ``final_model.pt`` is saved without a last validation
    and the summary says ``interrupted``. ``on_checkpoint(timesteps)`` runs after each checkpoint,
    ``on_save(path, timesteps)`` after every model file is written (checkpoints, the best and the
    final model).
    """
    from torch.utils.tensorboard import SummaryWriter
    from tqdm.auto import tqdm

    threads = torch.get_num_threads()
    torch.set_num_threads(run.threads)
    t0 = time.time()
    run.logdir.mkdir(parents=True, exist_ok=True)
    parts = _setup(run)
    writer = SummaryWriter(str(run.logdir / "tb"))
    monitor = _Monitor(run, parts.teams, writer, run.config.algo.upper(), t0, on_checkpoint, on_save)
    bar = tqdm(total=parts.iterations * parts.frames_per_batch * n_agents(run.config),
               disable=not progress, unit="agent steps", desc=f"{run.config.algo} {run.config.scenario}")
    try:
        steps, interrupted = _iterate(run, parts, monitor, writer, bar, stop)
        final = monitor.save(run.logdir / "final_model.pt", steps)
    finally:
        bar.close()
        parts.collector.shutdown()
        writer.close()
        torch.set_num_threads(threads)
    trained = [(t, dataclasses.replace(t.config, obs_norm=t.modules.obs_norm())) for t in parts.teams]
    (chasers, config), *target = trained
    summary = {"checkpoint": str(final), "best": str(run.logdir / "best_model.pt"), "timesteps": steps,
               "interrupted": interrupted,
               "train_seconds": round(time.time() - t0, 1), "history": monitor.validation.history,
               "config": json.loads(config.to_json()), "policy": TorchRLPolicy(chasers.modules.actor, config)}
    for team, target_config in target:
        summary["target_checkpoint"] = str(team_path(final, target_config))
        summary["target_policy"] = TorchRLPolicy(team.modules.actor, target_config)
    return summary


# ---------------------------------------------------------------------------------------------
# a train.py run
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class TorchRLOptions:
    """The options of ``train.py --backend torchrl`` besides the common ones."""

    n_envs: int | None = option(None, f"episodes stepped together (torchrl default: {DEFAULT_N_ENVS})", type=int)
    val_episodes: int = option(8, "episodes per validation during training (default: 8)", type=int)
    resume: Path | None = option(None, "a checkpoint saved by train.py (.pt) to start a new run from", type=Path)

    def __post_init__(self) -> None:
        if self.n_envs is not None:
            positive_int("--n-envs", self.n_envs)
        positive_int("--val-episodes", self.val_episodes)


def prepare(request: Request, options: TorchRLOptions) -> Prepared:
    """Check every argument of a MAPPO / IPPO run (:func:`resolve`); nothing is written."""
    algo = request.algo
    requested = checked_timesteps("--timesteps", DEFAULT_TIMESTEPS if request.timesteps is None else request.timesteps)
    n_envs = DEFAULT_N_ENVS if options.n_envs is None else options.n_envs
    device = torch_device(request.device)
    try:
        hyper = check_hyperparameters(algo, request.hyperparameters)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"--hp: {exc}") from None
    config = make_config(algo, request.scenario, request.overrides, hyper)
    rollout = iteration_timesteps(config, n_envs)
    total = whole_rollouts(requested, rollout)
    notes = () if total == requested else (
        f"--timesteps {requested:,} -> {total:,}: {algo.upper()} trains in whole iterations of {rollout:,} agent "
        f"timesteps ({n_envs} episodes x {hyper['rollout_steps']} steps x {config.layout['n_chasers']} chasers)",)
    logdir, plan = request.plan(f"{algo}-{request.scenario}-{request.overrides['obs_mode']}-s{request.seed}")
    run = resolve(algo, request.scenario, request.overrides, total, n_envs, request.seed, device, logdir, hyper,
                  options.val_episodes, options.resume, request.threads)
    check_memory(f"--hp rollout_steps={hyper['rollout_steps']} x {n_envs} episodes (--n-envs)",
                 f"{algo.upper()}'s rollout ({sum(n_agents(c) for c in run.configs)} agents a frame, and its copies "
                 "in an update)", sum(rollout_bytes(c, n_envs) for c in run.configs))
    # in the game both teams train: the chasers are evaluated against the target trained beside them
    target = None if run.target_config is None else str(team_path(Path(logdir) / "final_model.pt", run.target_config))
    return Prepared(plan, algo.upper(), run.config.scenario, run.config.overrides, json.loads(run.config.to_json()),
                    request.seed, run.config.versions, requested, run.start, run.start + total, run, notes,
                    opponent=target)


def learn(run: TrainingRun, session: Session) -> Trained:
    """Train a prepared run (:func:`train_run`) in ``session``'s run directory; Ctrl-C stops it after
    the current iteration (the final model is saved)."""
    config = run.config
    n = config.layout["n_chasers"]
    both = " and the target (both teams train)" if run.target_config is not None else ""
    print(f"[train] {config.algo.upper()} on {config.scenario!r} ({config.overrides}), {run.timesteps:,} agent "
          f"timesteps from {run.start:,}, {run.n_envs} episodes x {n} chasers{both} (TorchRL), device {run.device}, "
          f"logdir {session.run.path}", flush=True)
    summary = train_run(run, session.progress_bar, stop=session.stop, on_checkpoint=session.run.progress,
                        on_save=session.run.record_model)
    session.run.progress(summary["timesteps"])
    line = f"{summary['timesteps']:,} agent timesteps, {run.n_envs} episodes x {n} chasers, seed {run.seed}"
    if run.target_config is not None:
        line += f", every row against the target trained beside them ({Path(summary['target_checkpoint']).name})"
    return Trained(summary["checkpoint"], summary["timesteps"], line, summary["train_seconds"],
                   {"config": summary["config"], "timesteps": summary["timesteps"]}, summary["interrupted"])


def _inspect(path: Path) -> SavedModel:
    config = read_checkpoint(path)[1]
    return SavedModel(config.algo, config.make_scenario())


MAPPO = Learner("mappo", "torchrl", "TorchRL", TorchRLOptions, prepare, learn, load_policy,
                lambda path: path.suffix == ".pt", _inspect, "TorchRL checkpoint (.pt)", "final_model.pt",
                note=f"its reward shaping is --hp shaping=..., its validations and checkpoints fall at "
                     f"1/{VALIDATIONS} and 1/{rundir.CHECKPOINTS} of the run")
IPPO = dataclasses.replace(MAPPO, algo="ippo")
