"""Fly a policy on a fixed, seeded batch of episodes and measure it: what validation during training
and the evaluation table (:mod:`baselines.evaluate`) both run.

Every policy flies the same batch of episodes: one :class:`~uav_pursuit_env.world.PursuitWorld`
of ``episodes`` episodes seeded with ``seed``, so initial states, target maneuvers and -- while
no episode ends early -- sensor noise are identical for all policies. Per episode (means over
the chasers):

``return``
    the episode's summed reward per agent (what the learners maximise);
``mean_distance``, ``last_quarter_distance``, ``final_distance``
    distance to the formation slot (m): over the whole episode, over its last quarter (the tracking
    quality once the approach is over -- return is dominated by the approach), at its last step;
``capture``
    fraction of agent-steps within ``capture_radius`` of the slot;
``effort``
    mean squared norm of the applied normalised command ``a[:3]``;
``collisions``, ``crashes``
    whether the episode ended in a chaser-chaser collision / a ground impact (0 or 1);
``length``
    steps flown.

A policy is anything with ``act_batch(obs (B, N, D)) -> actions (B, N, A)`` and, optionally,
``reset()``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from uav_pursuit_env.checks import batch_policy, positive_int
from uav_pursuit_env.scenarios import DEFAULT_SCENARIO, Scenario, make_scenario
from uav_pursuit_env.sim.observations import ObsMode
from uav_pursuit_env.world import PursuitWorld

#: Seed of the final evaluation episodes (training uses small seeds; validation uses VALIDATION_SEED).
TEST_SEED = 10_000
#: Seed of the episodes validation during training flies (model selection), distinct from TEST_SEED.
VALIDATION_SEED = 20_000
CAPTURE_RADIUS = 2.0


@dataclass
class Evaluation:
    """One policy's results: per-episode ``metrics`` (each ``(episodes,)``) and the distance-to-slot
    curve ``distance`` ``(episodes, max_steps)`` (mean over chasers; NaN after an episode ended)."""

    name: str
    metrics: dict[str, np.ndarray]
    distance: np.ndarray
    settings: dict[str, Any] = field(default_factory=dict)

    def summary(self) -> dict[str, tuple[float, float]]:
        """``{metric: (mean, std)}`` over the episodes."""
        return {k: (float(np.mean(v)), float(np.std(v))) for k, v in self.metrics.items()}

    @classmethod
    def concatenate(cls, parts: Sequence[Evaluation], name: str) -> Evaluation:
        """One evaluation of the episodes of ``parts`` (chunks of the same policy and scenario), in order."""
        settings = dict(parts[0].settings)
        settings.update(episodes=sum(p.settings["episodes"] for p in parts),
                        chunks=[(p.settings["seed"], p.settings["episodes"]) for p in parts])
        metrics = {k: np.concatenate([p.metrics[k] for p in parts]) for k in parts[0].metrics}
        return cls(name, metrics, np.concatenate([p.distance for p in parts]), settings)

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "settings": self.settings,
                "summary": {k: {"mean": m, "std": s} for k, (m, s) in self.summary().items()},
                "episodes": {k: v.tolist() for k, v in self.metrics.items()}}


def _metrics(length: np.ndarray, returns: np.ndarray, distance: np.ndarray, inside: np.ndarray, effort: np.ndarray,
             collided: np.ndarray, crashed: np.ndarray) -> dict[str, np.ndarray]:
    """The per-episode metrics (module docstring) of episodes of ``length`` steps ``(B,)`` from
    their sums and their distance curves ``(B, T)``."""
    B = len(length)
    last_quarter = np.array([np.mean(distance[b, int(length[b]) - max(1, int(length[b]) // 4): int(length[b])])
                             for b in range(B)])
    return {
        "return": returns,
        "mean_distance": np.nanmean(distance, axis=1),
        "last_quarter_distance": last_quarter,
        "final_distance": distance[np.arange(B), length.astype(int) - 1],
        "capture": inside / length,
        "effort": effort / length,
        "collisions": collided.astype(float),
        "crashes": crashed.astype(float),
        "length": length,
    }


def _check_target(world: PursuitWorld, target: Any) -> None:
    """``target`` is a target policy where ``world``'s target is an agent and None elsewhere."""
    sc = world.scenario
    if world.target_agent != (target is not None):
        raise ValueError(f"target= plays a target agent: scenario {sc.name!r} "
                         + ("has one (AgentTarget), so it needs a target policy" if world.target_agent
                            else f"flies {type(sc.target_program).__name__}, no target agent"))
    if target is not None:
        batch_policy("target", target, "(target_obs (B, D)) -> actions (B, 3)")


def evaluate(policy: Any, scenario: str | Scenario = DEFAULT_SCENARIO, episodes: int = 20, seed: int = TEST_SEED,
             capture_radius: float = CAPTURE_RADIUS, name: str | None = None, target: Any = None,
             **overrides: Any) -> Evaluation:
    """Run ``policy`` on ``episodes`` episodes of ``scenario`` (plus ``overrides``) seeded with ``seed``.

    See the module docstring for the metrics. ``policy`` needs ``act_batch`` (and optionally
    ``reset``). Where the target is an agent (the pursuit-evasion game) ``target`` plays it:
    ``act_batch(target_obs (B, D)) -> (B, 3)``, optionally ``reset()``; it is refused elsewhere.
    """
    episodes = positive_int("episodes", episodes)
    if not (isinstance(capture_radius, (int, float)) and math.isfinite(capture_radius) and capture_radius > 0):
        raise ValueError(f"capture_radius must be a positive number of metres, got {capture_radius!r}")
    batch_policy("policy", policy, "(obs (B, N, D)) -> actions (B, N, A)")
    sc = make_scenario(scenario, **overrides)
    world = PursuitWorld(sc, batch_size=episodes)
    _check_target(world, target)
    world.seed(seed)
    for player in (policy, target):
        if callable(getattr(player, "reset", None)):
            player.reset()
    obs = world.reset()
    B, N, T = episodes, sc.n_chasers, sc.max_steps
    returns = np.zeros(B)
    distance = np.full((B, T), np.nan)
    inside = np.zeros(B)
    effort = np.zeros(B)
    collided = np.zeros(B, dtype=bool)
    crashed = np.zeros(B, dtype=bool)
    for t in range(T):
        live = ~world.done
        if not live.any():
            break
        actions = np.asarray(policy.act_batch(obs), dtype=np.float64)
        if actions.shape != (B, N, world.action_dim) or not np.all(np.isfinite(actions)):
            raise ValueError(f"policy returned actions of shape {actions.shape} (finite: {np.all(np.isfinite(actions))}); "
                             f"expected finite actions of shape {(B, N, world.action_dim)}")
        target_actions = None if target is None else target.act_batch(world.observe_target())
        obs, rewards, _, _, info = world.step(actions, target_actions=target_actions)
        returns[live] += rewards[live].mean(axis=1)
        d = info.distance_to_slot[live]
        distance[live, t] = d.mean(axis=1)
        inside[live] += (d < capture_radius).mean(axis=1)
        effort[live] += info.effort[live].mean(axis=1)
        collided[live] |= info.collided[live].any(axis=1)
        crashed[live] |= info.crashed[live].any(axis=1)
    metrics = _metrics(world.steps.astype(float), returns, distance, inside, effort, collided, crashed)
    settings = {"scenario": sc.name, "obs_mode": ObsMode(sc.obs_mode).value, "message_dim": sc.message_dim,
                "residual": getattr(policy, "residual_scale", None) is not None, "episodes": episodes,
                "seed": seed, "capture_radius": capture_radius, "max_steps": T,
                "target": type(sc.target_program).__name__ if target is None
                else getattr(target, "name", type(target).__name__)}
    return Evaluation(name or type(policy).__name__, metrics, distance, settings)
