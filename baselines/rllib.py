"""RLlib PPO with one policy shared by every chaser, on the PettingZoo env, locally or on a Ray cluster.

``python train.py --backend rllib`` uses :func:`train_rllib`. The env reaches RLlib through its own
PettingZoo wrapper (``ray.rllib.env.wrappers.pettingzoo_env.ParallelPettingZooEnv``); every agent
maps to the module ``"shared"``, so this is parameter sharing as in the SB3 path. Env runners are
Ray actors: ``address=None`` starts a local Ray instance, ``address="auto"`` joins the cluster of
``ray start --head`` (``ray start --address=HEAD:6379`` on the other machines).

:class:`RLlibPolicy` exposes a trained module with the ``act(observations) -> actions`` signature of
the scripted policy (deterministic: the mean of the Gaussian), so ``baselines.evaluate`` tables
it side by side with the others.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np

import uav_pursuit_env
from uav_pursuit_env.scenarios import make_scenario

MODULE_ID = "shared"
ENV_NAME = "uav_pursuit_env"
CONFIG_FILE = "uav_pursuit_rllib.json"


def _ray():
    try:
        import ray
        from ray.rllib.algorithms.ppo import PPOConfig
    except ImportError as err:  # pragma: no cover - depends on the installed extras
        raise ImportError("the rllib backend needs Ray RLlib: pip install 'uav-pursuit-env[ray]'") from err
    return ray, PPOConfig


def make_env(env_config: dict[str, Any]):
    """The PettingZoo ParallelEnv of ``env_config`` (``scenario`` + Scenario overrides) for RLlib."""
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

    config = dict(env_config)
    scenario = config.pop("scenario", "cooperative")
    return ParallelPettingZooEnv(uav_pursuit_env.parallel_env(scenario, **config))


def build_config(env_config: dict[str, Any], num_env_runners: int = 1, seed: int = 0,
                 train_batch_size: int = 4000, minibatch_size: int = 500, num_epochs: int = 5,
                 lr: float = 3e-4, gamma: float = 0.99):
    """A PPO config with one module shared by all agents."""
    _, PPOConfig = _ray()
    from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec

    return (
        PPOConfig()
        .environment(ENV_NAME, env_config=env_config)
        .env_runners(num_env_runners=num_env_runners, num_envs_per_env_runner=1)
        .multi_agent(policies={MODULE_ID}, policy_mapping_fn=lambda agent_id, *args, **kwargs: MODULE_ID)
        .rl_module(rl_module_spec=MultiRLModuleSpec(rl_module_specs={MODULE_ID: RLModuleSpec()}))
        .training(train_batch_size_per_learner=train_batch_size, minibatch_size=minibatch_size,
                  num_epochs=num_epochs, lr=lr, gamma=gamma)
        .debugging(seed=seed)
    )


def train_rllib(scenario: str = "cooperative", overrides: dict[str, Any] | None = None, timesteps: int = 20_000,
                logdir: str | Path = "runs/rllib", seed: int = 0, num_env_runners: int = 1,
                address: str | None = None, num_cpus: int | None = None, progress: bool = True,
                **ppo: Any) -> dict[str, Any]:
    """Train until ``timesteps`` env steps are sampled; checkpoint into ``logdir``; return a summary.

    ``ppo`` goes to :func:`build_config` (``train_batch_size``, ``minibatch_size``, ``num_epochs``,
    ``lr``, ``gamma``). The summary holds the checkpoint path, the per-iteration sampled steps and
    mean episode returns, and the wall-clock.
    """
    ray, _ = _ray()
    from ray.tune.registry import register_env

    env_config = {"scenario": scenario, **(overrides or {})}
    make_scenario(scenario, **(overrides or {}))  # clear errors before any Ray start-up
    logdir = Path(logdir)
    logdir.mkdir(parents=True, exist_ok=True)
    if not ray.is_initialized():
        # ship this repo-only package to the workers (uav_pursuit_env itself is pip-installed there)
        runtime_env = {"py_modules": [str(Path(__file__).resolve().parent)]}
        if address is None:
            ray.init(num_cpus=num_cpus, include_dashboard=False, log_to_driver=False, runtime_env=runtime_env)
        else:
            ray.init(address=address, log_to_driver=False, runtime_env=runtime_env)
    register_env(ENV_NAME, make_env)
    algo = build_config(env_config, num_env_runners=num_env_runners, seed=seed, **ppo).build_algo()
    start = time.perf_counter()
    history = []
    sampled = 0
    try:
        while sampled < timesteps:
            result = algo.train()
            runners = result.get("env_runners", {})
            sampled = int(runners.get("num_env_steps_sampled_lifetime", sampled))
            mean_return = runners.get("episode_return_mean")
            history.append({"iteration": int(result["training_iteration"]), "env_steps": sampled,
                            "episode_return_mean": None if mean_return is None else float(mean_return)})
            if progress:
                print(f"[rllib] iteration {history[-1]['iteration']}: {sampled} env steps, "
                      f"mean episode return {history[-1]['episode_return_mean']}")
        checkpoint = algo.save(str((logdir / "checkpoint").resolve())).checkpoint.path
    finally:
        algo.stop()
    summary = {"checkpoint": checkpoint, "env_config": env_config, "seed": seed, "history": history,
               "wall_time_s": time.perf_counter() - start}
    (Path(checkpoint) / CONFIG_FILE).write_text(json.dumps(summary, indent=1, default=str))
    return summary


class RLlibPolicy:
    """A trained shared RLlib module as ``act(observations) -> actions`` (the mean action)."""

    def __init__(self, module, action_dim: int, agents: list[str]) -> None:
        self.module = module
        self.action_dim = action_dim
        self.agents = agents

    @classmethod
    def from_checkpoint(cls, checkpoint: str | Path) -> "RLlibPolicy":
        """Load the shared module of an :func:`train_rllib` checkpoint."""
        from ray.rllib.core.rl_module.rl_module import RLModule

        checkpoint = Path(checkpoint)
        config_path = checkpoint / CONFIG_FILE
        if not config_path.is_file():
            raise ValueError(f"{checkpoint} is not a uav_pursuit_env RLlib checkpoint (no {CONFIG_FILE})")
        summary = json.loads(config_path.read_text())
        env_config = dict(summary["env_config"])
        sc = make_scenario(env_config.pop("scenario"), **env_config)
        module = RLModule.from_checkpoint(str(checkpoint / "learner_group" / "learner" / "rl_module" / MODULE_ID))
        policy = cls(module, 3 + sc.message_dim, [f"chaser_{i}" for i in range(sc.n_chasers)])
        policy.env_config = summary["env_config"]
        return policy

    def reset(self) -> None:
        """Stateless (kept for the common policy interface)."""

    def act(self, observations: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        import torch
        from ray.rllib.core import Columns

        agents = [a for a in self.agents if a in observations]
        obs = torch.as_tensor(np.stack([observations[a] for a in agents]), dtype=torch.float32)
        with torch.no_grad():
            out = self.module.forward_inference({Columns.OBS: obs})
        mean = out[Columns.ACTION_DIST_INPUTS][:, : self.action_dim].numpy()
        return {a: np.clip(mean[i], -1.0, 1.0).astype(np.float32) for i, a in enumerate(agents)}
