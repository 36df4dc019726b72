"""RLlib PPO with one policy shared by every chaser, on the PettingZoo env, locally or on a Ray cluster
(``train.py --backend rllib``).

``python train.py --backend rllib`` uses :func:`train_rllib`. The env reaches RLlib through its own
PettingZoo wrapper (``ray.rllib.env.wrappers.pettingzoo_env.ParallelPettingZooEnv``); every agent
maps to the module ``"shared"``, so this is parameter sharing as in the SB3 path. The module
learns from what the SB3 path's learners learn from (:class:`LearnerView`): the
:func:`~baselines.features.egocentric_features` of each observation and the env's reward plus the
training-only log-potential shaping (:mod:`baselines.shaping`), on networks of the SB3 path's
size. Two differences from SB3, both for RLlib's sake:

* no running observation normalisation: RLlib 2.60's ``MeanStdFilter`` connector merges the
  statistics of its remote env runners with a bias (fed N(5, 2) through one remote runner, the
  merged mean falls 4.9, 2.5, 1.9, ... 1.3 over six syncs), so it would feed the module a drifting
  transform. The features are of order one already (heading-frame vectors, signed-log distances);
* no reward normalisation (RLlib has none): the value loss is left unclipped (``vf_clip_param``),
  since the returns span three orders of magnitude between the approach and the tracking.

The returns RLlib logs per iteration (``history.json``) are the shaped ones; the evaluation table
is the env's own. Env runners are
Ray actors: ``address=None`` starts a local Ray instance, ``address="auto"`` joins the cluster of
``ray start --head`` (``ray start --address=HEAD:6379`` on the other machines).

:class:`RLlibPolicy` exposes a trained module with the ``act(observations) -> actions`` signature of
the scripted policy (deterministic: the mean of the Gaussian), so ``baselines.evaluate`` tables
it side by side with the others.

In ``train.py`` (:func:`prepare`, :func:`learn`), ``--timesteps`` counts agent timesteps (RLlib
samples env steps, each of N agent steps), ``--num-env-runners`` sampling actors spread over the
Ray cluster (``--address``; a local instance otherwise) and ``--checkpoint-freq`` (default: a
quarter of the run) put checkpoints into ``<logdir>/checkpoints``, the final one into
``<logdir>/checkpoint``; the run ends with the same evaluation table as the others. Such a run
neither continues in place nor starts from a model (``--resume`` is refused, saying why:
:data:`NOT_RESUMABLE`), and Ctrl-C interrupts it at once.
"""

from __future__ import annotations

import inspect
import json
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
from pettingzoo.utils import BaseParallelWrapper

import uav_pursuit_env
from uav_pursuit_env.checks import finite_positive, positive_int
from uav_pursuit_env.envs.wrappers import ResidualController, ResidualParallelEnv
from uav_pursuit_env.scenarios import Scenario, make_scenario
from uav_pursuit_env.sim.actions import COMMAND_DIM
from uav_pursuit_env.sim.agents import agent_names
from uav_pursuit_env.sim.observations import ObservationLayout

from .. import rundir
from ..features import egocentric_features, feature_size
from ..checks import chasers_task, choice
from ..options import count, option, timesteps as checked_timesteps
from ..policy import one_torch_thread
from ..residual import ResidualOptions
from ..rundir import write_json
from ..shaping import SHAPINGS, potential, shaped_reward
from . import Learner, Prepared, Request, SavedModel, Session, Trained

MODULE_ID = "shared"
ENV_NAME = "uav_pursuit_env"
CONFIG_FILE = "uav_pursuit_rllib.json"
#: Agent timesteps of a run (PPO sampling the ParallelEnv, one episode per env runner).
DEFAULT_TIMESTEPS = 400_000
#: The env-config keys of the :class:`LearnerView` (beside the scenario and its overrides).
VIEW_SETTINGS = ("shaping", "shaping_scale", "gamma")
#: What a checkpoint's module reads (written beside it; a checkpoint of the raw observation is refused).
NETWORK_INPUT = "egocentric"
#: PPO's value-loss clip: off in effect (RLlib's default of 10 assumes rewards of order one).
VF_CLIP = 1e6
#: Why ``--resume`` is refused for an RLlib run.
NOT_RESUMABLE = ("train_rllib builds a new RLlib Algorithm for every run and restores no checkpoint into it (the "
                 "module's weights alone would not do: its optimiser, the env runners' state and the sampled-steps "
                 "count come back only through RLlib's Algorithm.restore, which this learner does not use); start a "
                 "new run")


def _ppo_config():
    try:
        from ray.rllib.algorithms.ppo import PPOConfig
    except ImportError as err:  # pragma: no cover - depends on the installed extras
        raise ImportError("the rllib backend needs Ray RLlib: pip install 'uav-pursuit-env[ray]'") from err
    return PPOConfig


class LearnerView(BaseParallelWrapper):
    """The chasers' ParallelEnv as the learners see it: each observation as its
    :func:`~baselines.features.egocentric_features`, and, with ``shaping="log"``, each reward plus
    the potential-based shaping ``gamma Phi(s') - Phi(s)`` of the agent's true distance to its slot
    (:mod:`baselines.shaping`; the env's infos carry the distance)."""

    def __init__(self, env: Any, shaping: str = "log", shaping_scale: float = 1.0, gamma: float = 0.99) -> None:
        super().__init__(env)
        self.layout = ObservationLayout.for_scenario(env.unwrapped.scenario)
        self.shaping, self.shaping_scale, self.gamma = shaping, shaping_scale, gamma
        space = gymnasium.spaces.Box(-np.inf, np.inf, (feature_size(self.layout),), np.float32)
        self.observation_spaces = dict.fromkeys(env.possible_agents, space)
        self._phi: dict[str, float] = {}

    def observation_space(self, agent: str) -> gymnasium.spaces.Box:
        return self.observation_spaces[agent]

    def _features(self, observations: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        agents = list(observations)
        features = egocentric_features(np.stack([observations[a] for a in agents]), self.layout).astype(np.float32)
        return dict(zip(agents, features))

    def _potentials(self, infos: dict[str, dict[str, Any]]) -> dict[str, float]:
        return {a: float(potential(info["distance_to_slot"], self.shaping_scale)) for a, info in infos.items()}

    def reset(self, seed: int | None = None, options: dict | None = None):
        observations, infos = self.env.reset(seed=seed, options=options)
        self._phi = self._potentials(infos)
        return self._features(observations), infos

    def step(self, actions: dict[str, Any]):
        observations, rewards, terminations, truncations, infos = self.env.step(actions)
        if self.shaping == "log":
            phi = self._potentials(infos)
            rewards = {a: float(shaped_reward(r, self._phi[a], phi[a], terminations[a], self.gamma))
                       for a, r in rewards.items()}
            self._phi = phi
        return self._features(observations), rewards, terminations, truncations, infos


def chasers_scenario(scenario: str, overrides: dict[str, Any]) -> Scenario:
    """The scenario an RLlib run trains the chasers on; ``ValueError`` for one whose target is an
    agent (the pursuit-evasion game: this learner has no opponent for it)."""
    return chasers_task(make_scenario(scenario, **overrides), "the rllib backend")


def make_env(env_config: dict[str, Any]):
    """The PettingZoo ParallelEnv of ``env_config`` (``scenario``, optionally ``residual_scale``,
    the :class:`LearnerView` settings ``shaping``, ``shaping_scale`` and ``gamma``, and Scenario
    overrides) for RLlib."""
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

    config = dict(env_config)
    scenario = config.pop("scenario", "cooperative")
    residual_scale = config.pop("residual_scale", None)
    view = {k: config.pop(k) for k in VIEW_SETTINGS if k in config}
    env = uav_pursuit_env.parallel_env(scenario, **config)
    if residual_scale is not None:
        env = ResidualParallelEnv(env, residual_scale)
    return ParallelPettingZooEnv(LearnerView(env, **view))


def build_config(env_config: dict[str, Any], num_env_runners: int = 1, seed: int = 0,
                 train_batch_size: int = 4000, minibatch_size: int = 500, num_epochs: int = 5,
                 lr: float = 3e-4, gamma: float = 0.99, shaping: str = "log", shaping_scale: float = 1.0,
                 vf_clip_param: float = VF_CLIP):
    """A PPO config with one module shared by all agents, on the :class:`LearnerView` of the env
    (``shaping``, ``shaping_scale``)."""
    PPOConfig = _ppo_config()
    from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec

    # the SB3 path's networks: separate policy and value MLPs of 128 x 128 (RLlib's PPO default: 256 x 256)
    model_config = {"fcnet_hiddens": [128, 128], "fcnet_activation": "tanh", "vf_share_layers": False}
    choice("shaping", shaping, SHAPINGS)
    view = dict(zip(VIEW_SETTINGS, (shaping, finite_positive("shaping_scale", shaping_scale), gamma)))
    return (
        PPOConfig()
        .environment(ENV_NAME, env_config={**env_config, **view})
        # no sample timeout: RLlib drops the samples of an env runner slower than it, so a loaded machine
        # would train on fewer steps per iteration and the run would depend on the load
        .env_runners(num_env_runners=num_env_runners, num_envs_per_env_runner=1, sample_timeout_s=None)
        .multi_agent(policies={MODULE_ID}, policy_mapping_fn=lambda agent_id, *args, **kwargs: MODULE_ID)
        .rl_module(rl_module_spec=MultiRLModuleSpec(rl_module_specs={MODULE_ID: RLModuleSpec(model_config=model_config)}))
        .training(train_batch_size_per_learner=train_batch_size, minibatch_size=minibatch_size,
                  num_epochs=num_epochs, lr=lr, gamma=gamma, vf_clip_param=vf_clip_param)
        .debugging(seed=seed)
    )


def read_saved(checkpoint: str | Path) -> dict[str, Any]:
    """What :func:`train_rllib` wrote beside a checkpoint: ``env_config`` (``{"scenario": name,
    **overrides}`` and the :class:`LearnerView` settings) and ``network_input``; ``ValueError``
    if ``checkpoint`` is not such a checkpoint directory, or one saved before the learner saw features."""
    config_path = Path(checkpoint) / CONFIG_FILE
    if not config_path.is_file():
        raise ValueError(f"{str(checkpoint)!r} is not a uav_pursuit_env RLlib checkpoint (no {CONFIG_FILE})")
    saved = json.loads(config_path.read_text())
    if saved.get("network_input") != NETWORK_INPUT:
        raise ValueError(f"{str(checkpoint)!r} is an RLlib checkpoint of the raw observation, from before the learner "
                         "saw egocentric features; train it again")
    return saved


def read_env_config(checkpoint: str | Path) -> dict[str, Any]:
    """``{"scenario": name, **overrides}`` a :func:`train_rllib` checkpoint was trained on (the
    :class:`LearnerView` settings left out); ``ValueError`` as :func:`read_saved`."""
    config = dict(read_saved(checkpoint)["env_config"])
    for key in VIEW_SETTINGS:
        config.pop(key, None)
    return config


def _save(algo, path: Path, summary: dict[str, Any]) -> str:
    """Checkpoint ``algo`` into ``path`` with the env config and the network input beside it (what
    :class:`RLlibPolicy` reads)."""
    checkpoint = algo.save(str(path.resolve())).checkpoint.path
    write_json(Path(checkpoint) / CONFIG_FILE, {**summary, "network_input": NETWORK_INPUT})
    return checkpoint


def train_rllib(scenario: str = "cooperative", overrides: dict[str, Any] | None = None, timesteps: int = 20_000,
                logdir: str | Path = "runs/rllib", seed: int = 0, num_env_runners: int = 1,
                address: str | None = None, num_cpus: int | None = None, progress: bool = True,
                checkpoint_freq: int | None = None, residual_scale: float | None = None, **ppo: Any) -> dict[str, Any]:
    """Train until ``timesteps`` env steps are sampled; checkpoint into ``logdir``; return a summary.

    ``ppo`` goes to :func:`build_config` (``train_batch_size``, ``minibatch_size``, ``num_epochs``,
    ``lr``, ``gamma``); ``residual_scale`` trains a residual of the scripted controller
    (:mod:`uav_pursuit_env.envs.wrappers`). Every ``checkpoint_freq`` sampled env steps (default: only at the end) a
    checkpoint goes to ``logdir/checkpoints/step_<n>``; the final one is ``logdir/checkpoint``. The
    summary holds the final checkpoint's path, the per-iteration sampled steps and mean episode
    returns, and the wall-clock; ``logdir/history.json`` keeps it too.
    """
    _ppo_config()
    from ray.tune.registry import register_env

    from uav_pursuit_env.experiments.backends import init_ray

    env_config = {"scenario": scenario, **(overrides or {})}
    if residual_scale is not None:
        env_config["residual_scale"] = residual_scale
    chasers_scenario(scenario, overrides or {})  # clear errors before any Ray start-up
    build_config(env_config, num_env_runners=num_env_runners, seed=seed, **ppo)  # bad PPO settings, too
    logdir = Path(logdir)
    logdir.mkdir(parents=True, exist_ok=True)
    # ship this repo-only package to the workers (uav_pursuit_env itself is pip-installed there)
    init_ray(address, num_cpus=num_cpus, py_modules=[Path(__file__).resolve().parents[1]])
    register_env(ENV_NAME, make_env)
    algo = build_config(env_config, num_env_runners=num_env_runners, seed=seed, **ppo).build_algo()
    start = time.perf_counter()
    summary: dict[str, Any] = {"env_config": env_config, "seed": seed, "num_env_runners": num_env_runners,
                               "ppo": ppo, "history": []}
    sampled = 0
    try:
        while sampled < timesteps:
            result = algo.train()
            runners = result.get("env_runners", {})
            before, sampled = sampled, int(runners.get("num_env_steps_sampled_lifetime", sampled))
            mean_return = runners.get("episode_return_mean")
            summary["history"].append({
                "iteration": int(result["training_iteration"]), "env_steps": sampled,
                "wall_clock": round(time.perf_counter() - start, 1),
                "episode_return_mean": None if mean_return is None else float(mean_return)})
            if progress:
                print(f"[rllib] iteration {summary['history'][-1]['iteration']}: {sampled} env steps, "
                      f"mean episode return (shaped, summed over agents) "
                      f"{summary['history'][-1]['episode_return_mean']}", flush=True)
            if checkpoint_freq and sampled // checkpoint_freq > before // checkpoint_freq and sampled < timesteps:
                _save(algo, logdir / "checkpoints" / f"step_{sampled}", summary)
        summary["wall_time_s"] = time.perf_counter() - start
        summary["checkpoint"] = _save(algo, logdir / "checkpoint", summary)
    finally:
        algo.stop()
    write_json(logdir / "history.json", summary)
    return summary


class RLlibPolicy:
    """A trained shared RLlib module as ``act(observations) -> actions`` (the mean action), or
    ``act_batch(obs (B, N, D)) -> (B, N, A)`` over many episodes at once; ``overrides`` are the
    scenario overrides it was trained with."""

    name = "RLlib PPO"

    def __init__(self, module, scenario, overrides: dict[str, Any], residual_scale: float | None = None) -> None:
        self.module = module
        self.scenario = scenario
        self.overrides = overrides  # the env settings it was trained with
        self.residual_scale = residual_scale
        self._residual = None if residual_scale is None else ResidualController(scenario, residual_scale)
        self.action_dim = COMMAND_DIM + scenario.message_dim
        self.agents = agent_names(scenario.n_chasers)
        self.layout = ObservationLayout.for_scenario(scenario)

    @classmethod
    def from_checkpoint(cls, checkpoint: str | Path) -> RLlibPolicy:
        """Load the shared module of a :func:`train_rllib` checkpoint."""
        from ray.rllib.core.rl_module.rl_module import RLModule

        overrides = read_env_config(checkpoint)
        residual_scale = overrides.pop("residual_scale", None)
        sc = make_scenario(overrides.pop("scenario"), **overrides)
        module = RLModule.from_checkpoint(str(Path(checkpoint) / "learner_group" / "learner" / "rl_module" / MODULE_ID))
        return cls(module, sc, overrides, residual_scale)

    def network_input(self, obs: np.ndarray) -> np.ndarray:
        """Observations ``(..., D)`` as the module saw them in training: the features of the
        ParallelEnv's float32 observations (:class:`LearnerView`)."""
        return egocentric_features(np.asarray(obs, dtype=np.float32), self.layout).astype(np.float32)

    def reset(self) -> None:
        """A residual policy forgets its scripted controller's state; a plain one is stateless."""
        if self._residual is not None:
            self._residual.reset()

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        import torch
        from ray.rllib.core import Columns

        obs = np.asarray(obs)
        network_input = self.network_input(obs)
        flat = torch.as_tensor(network_input.reshape(-1, network_input.shape[-1]))
        with torch.no_grad(), one_torch_thread():
            out = self.module.forward_inference({Columns.OBS: flat})
        mean = out[Columns.ACTION_DIST_INPUTS][:, : self.action_dim].numpy()
        actions = np.clip(mean, -1.0, 1.0).astype(np.float32).reshape(*obs.shape[:-1], self.action_dim)
        if self._residual is not None and obs.ndim == 3:
            return self._residual.compose(np.asarray(obs, dtype=np.float64), actions.astype(np.float64))[0]
        return actions

    def act(self, observations: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        agents = [a for a in self.agents if a in observations]
        actions = self.act_batch(np.stack([observations[a] for a in agents])[None])[0]
        return {a: actions[i] for i, a in enumerate(agents)}


def load_policy(path: str | Path, scenario: Scenario | None = None, device: str = "cpu") -> RLlibPolicy:
    """The :class:`RLlibPolicy` of a :func:`train_rllib` checkpoint directory (on the CPU); with
    ``scenario``, a checkpoint trained for another observation layout is refused."""
    policy = RLlibPolicy.from_checkpoint(path)
    if scenario is not None:
        trained, wanted = ObservationLayout.for_scenario(policy.scenario), ObservationLayout.for_scenario(scenario)
        if trained != wanted:
            raise ValueError(f"RLlib checkpoint {str(path)!r} was trained on {policy.scenario.name!r} with observation "
                             f"layout {trained}, which differs from the evaluated scenario's {wanted}")
    return policy


def _inspect(path: Path) -> SavedModel:
    overrides = read_env_config(path)
    overrides.pop("residual_scale", None)
    return SavedModel("ppo", make_scenario(overrides.pop("scenario"), **overrides))


# ---------------------------------------------------------------------------------------------
# a train.py run
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RLlibOptions(ResidualOptions):
    """The options of ``train.py --backend rllib`` besides the common ones."""

    checkpoint_freq: int | None = option(None, f"timesteps between checkpoints (default: 1/{rundir.CHECKPOINTS} of "
                                               f"the run)", type=count)
    address: str | None = option(None, "rllib: join this Ray cluster ('auto' after `ray start --head`, or "
                                       "ray://host:10001); default: start a local instance")
    num_env_runners: int = option(2, "rllib: sampling actors (Ray workers) (default: 2)", type=int)

    def __post_init__(self) -> None:
        super().__post_init__()
        positive_int("--num-env-runners", self.num_env_runners)
        if self.checkpoint_freq is not None:
            checked_timesteps("--checkpoint-freq", self.checkpoint_freq)


@dataclass(frozen=True)
class RLlibJob:
    """A prepared RLlib run: the keywords of :func:`train_rllib`, the chasers per episode, the
    torch threads of the driver and the policy's label."""

    settings: dict[str, Any]
    n_chasers: int
    threads: int
    label: str


def prepare(request: Request, options: RLlibOptions) -> Prepared:
    """Check every argument of an RLlib run (its PPO settings too, before Ray starts); nothing is written."""
    if request.device != "cpu":
        raise ValueError(f"--backend rllib trains on the CPU here, got --device {request.device!r}")
    ppo = dict(request.hyperparameters)
    allowed = [p for p in inspect.signature(build_config).parameters if p not in ("env_config", "num_env_runners", "seed")]
    unknown = sorted(set(ppo) - set(allowed))
    if unknown:
        raise ValueError(f"--hp {unknown} are not RLlib PPO settings here; expected some of {allowed}")
    residual_scale = options.scale
    try:
        build_config({"scenario": request.scenario, "residual_scale": residual_scale, **request.overrides},
                     options.num_env_runners, request.seed, **ppo)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"--hp: {exc}") from None
    n_chasers = chasers_scenario(request.scenario, request.overrides).n_chasers
    # RLlib counts env steps; every chaser takes one agent step in each
    total = checked_timesteps("--timesteps", DEFAULT_TIMESTEPS if request.timesteps is None else request.timesteps)
    checkpoint_freq = options.checkpoint_freq or max(1, total // rundir.CHECKPOINTS)
    env_steps, checkpoint_freq = -(-total // n_chasers), -(-checkpoint_freq // n_chasers)
    residual = "-residual" if options.residual else ""
    logdir, plan = request.plan(f"rllib-ppo{residual}-{request.scenario}-{request.overrides['obs_mode']}-s{request.seed}")
    settings = {"scenario": request.scenario, "overrides": request.overrides, "residual_scale": residual_scale,
                "timesteps": env_steps, "logdir": logdir, "seed": request.seed, "num_env_runners": options.num_env_runners,
                "address": options.address, "num_cpus": None if options.address is not None else os.cpu_count(),
                "checkpoint_freq": checkpoint_freq, **ppo}
    label = f"RLlib PPO{' residual' if options.residual else ''}"
    target = env_steps * n_chasers
    return Prepared(plan, label, request.scenario, request.overrides, settings, request.seed, {}, target, 0, target,
                    RLlibJob(settings, n_chasers, request.threads, label))


def learn(job: RLlibJob, session: Session) -> Trained:
    """Train a prepared run (:func:`train_rllib`) into ``session``'s run directory."""
    import torch

    torch.set_num_threads(job.threads)
    tr, t0 = job.settings, time.time()
    print(f"[train] {job.label} on {tr['scenario']!r} ({tr['overrides']}), {tr['timesteps']:,} env steps, "
          f"{tr['num_env_runners']} env runners ({'Ray at ' + tr['address'] if tr['address'] else 'local Ray'}), "
          f"logdir {tr['logdir']}", flush=True)
    summary = train_rllib(progress=session.progress_bar, **tr)
    steps, n = summary["history"][-1]["env_steps"], job.n_chasers
    session.run.progress(steps * n)
    line = f"{steps:,} env steps ({steps * n:,} agent timesteps), {tr['num_env_runners']} env runners, seed {tr['seed']}"
    return Trained(summary["checkpoint"], steps * n, line, time.time() - t0,
                   {"rllib": {k: v for k, v in summary.items() if k != "env_config"}, "timesteps": steps * n})


PPO = Learner("ppo", "rllib", "RLlib", RLlibOptions, prepare, learn, load_policy,
              lambda path: (path / CONFIG_FILE).is_file(), _inspect, "RLlib checkpoint directory",
              not_resumable=NOT_RESUMABLE, stops_on_request=False)
