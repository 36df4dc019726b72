"""The reward and the episode ends of a control period: :class:`RewardConfig`, and the kernel
:data:`rewards` beside its NumPy reference."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..checks import number, real, shown
from ..compiled import kernel


@dataclass(frozen=True)
class RewardConfig:
    """Per-agent reward (see the env docstring for the formula).

    ``r_i = -distance_weight * |p_i - slot_i| / distance_scale - effort_weight * |a_i|^2
    - collision_penalty * collided_i - ground_penalty * crashed_i``, then mixed with the team mean
    ``(1 - team_weight) r_i + team_weight mean_j r_j``. ``reference`` is ``"slot"`` (target plus
    the formation offset) or ``"target"``.

    ``terminal_charge``: on the step that terminates an episode (a crash or a collision), each
    agent is also charged its distance term for every step the episode had left, ``(max_steps -
    steps) * distance_weight * |p_i - slot_i| / distance_scale``, as if it had stayed where the
    episode ended (before the team mixing). Ending an episode early then never costs less than
    flying on at the same distance. ``False`` charges the one-off penalties only, which lets a
    learner far from its slot crash on purpose: with the default penalty of 10, a crash is cheaper
    than flying on at 20 m for 50 steps (SAC found this, README "RL baselines").
    """

    reference: str = "slot"
    distance_weight: float = 1.0
    distance_scale: float = 100.0
    effort_weight: float = 0.0
    collision_penalty: float = 10.0
    ground_penalty: float = 10.0
    team_weight: float = 0.0
    terminal_charge: bool = True

    def __post_init__(self) -> None:
        if self.reference not in ("slot", "target"):
            raise ValueError(f"reward.reference must be 'slot' or 'target', got {self.reference!r}")
        for name in ("distance_weight", "effort_weight", "collision_penalty", "ground_penalty"):
            value = real(f"reward.{name}", getattr(self, name))
            if not np.isfinite(value) or value < 0:
                raise ValueError(f"reward.{name} must be finite and non-negative, got {shown(value)}")
        if not (np.isfinite(real("reward.distance_scale", self.distance_scale)) and self.distance_scale > 0):
            raise ValueError(f"reward.distance_scale must be finite and positive, got {shown(self.distance_scale)}")
        number("reward.team_weight", self.team_weight, 0.0, 1.0)
        if not isinstance(self.terminal_charge, (bool, np.bool_)):
            raise TypeError(f"reward.terminal_charge must be a bool, got {type(self.terminal_charge).__name__}")

    def kernel_params(self, ground_altitude: float | None, collision_radius: float | None, max_steps: int) -> np.ndarray:
        """This reward and the episode-end settings packed for :data:`rewards` (indices ``R_*``;
        NaN switches a check off)."""
        ground = np.nan if ground_altitude is None else ground_altitude
        radius = np.nan if collision_radius is None else collision_radius
        return np.array([self.distance_weight, self.distance_scale, self.effort_weight, self.collision_penalty,
                         self.ground_penalty, self.team_weight, ground, radius, max_steps, self.terminal_charge],
                        dtype=float)


#: Indices into the packed reward parameters (:meth:`RewardConfig.kernel_params`); NaN switches a check off.
(R_DISTANCE_WEIGHT, R_DISTANCE_SCALE, R_EFFORT_WEIGHT, R_COLLISION_PENALTY, R_GROUND_PENALTY, R_TEAM_WEIGHT,
 R_GROUND_ALTITUDE, R_COLLISION_RADIUS, R_MAX_STEPS, R_TERMINAL_CHARGE) = range(10)


def _rewards_reference(chasers: np.ndarray, target: np.ndarray, offsets: np.ndarray, actions: np.ndarray,
                       live: np.ndarray, steps: np.ndarray, params: np.ndarray, slot_error: np.ndarray,
                       distance: np.ndarray, distance_to_target: np.ndarray, crashed: np.ndarray, collided: np.ndarray,
                       effort: np.ndarray, reward: np.ndarray, terminated: np.ndarray, truncated: np.ndarray) -> None:
    B, N = chasers.shape[:2]
    ground, radius = params[R_GROUND_ALTITUDE], params[R_COLLISION_RADIUS]
    slot_error[...] = chasers[..., :3] - (target[:, None, :3] + offsets)
    distance[...] = np.sqrt(np.sum(slot_error * slot_error, axis=-1))
    gap = chasers[..., :3] - target[:, None, :3]
    distance_to_target[...] = np.sqrt(np.sum(gap * gap, axis=-1))
    crashed[...] = (chasers[..., 2] < ground) if not np.isnan(ground) else False
    if not np.isnan(radius) and N > 1:
        d = chasers[:, :, None, :3] - chasers[:, None, :, :3]
        close = np.sqrt(np.sum(d * d, axis=-1)) < radius
        close[:, np.arange(N), np.arange(N)] = False
        collided[...] = close.any(axis=-1)
    else:
        collided[...] = False
    a = actions[..., :3]
    effort[...] = a[..., 0] * a[..., 0] + a[..., 1] * a[..., 1] + a[..., 2] * a[..., 2]
    distance_term = params[R_DISTANCE_WEIGHT] * distance / params[R_DISTANCE_SCALE]
    reward[...] = (-params[R_DISTANCE_WEIGHT] * distance / params[R_DISTANCE_SCALE] - params[R_EFFORT_WEIGHT] * effort
                   - params[R_COLLISION_PENALTY] * collided - params[R_GROUND_PENALTY] * crashed)
    ended = (collided | crashed).any(axis=-1)
    if params[R_TERMINAL_CHARGE] != 0.0:
        remaining = np.maximum(params[R_MAX_STEPS] - steps, 0.0)
        reward[...] = np.where(ended[:, None], reward - remaining[:, None] * distance_term, reward)
    tw = params[R_TEAM_WEIGHT]
    if tw != 0.0:
        reward[...] = (1 - tw) * reward + tw * (np.sum(reward, axis=-1) / N)[:, None]
    terminated[...] = ended & live
    truncated[...] = (steps >= params[R_MAX_STEPS]) & live & ~terminated
    reward[~live] = 0.0


@kernel(_rewards_reference)
def rewards(chasers: np.ndarray, target: np.ndarray, offsets: np.ndarray, actions: np.ndarray, live: np.ndarray,
            steps: np.ndarray, params: np.ndarray, slot_error: np.ndarray, distance: np.ndarray,
            distance_to_target: np.ndarray, crashed: np.ndarray, collided: np.ndarray, effort: np.ndarray,
            reward: np.ndarray, terminated: np.ndarray, truncated: np.ndarray) -> None:
    """Rewards and episode ends of a control period (the env docs' "Rewards"):

    slot error ``p_i - (p_target + offset_i)`` (``offsets`` ``(B, N, 3)``, in the world frame) and its norm, distance to the target, crash
    (``z < ground_altitude``), collision (another chaser within ``collision_radius``), effort
    ``|a_i[:3]|^2``, reward ``-w_d d / s_d - w_e effort - p_c [collided] - p_g [crashed]``, on a
    terminating step plus ``(max_steps - steps)`` times the distance term if ``terminal_charge``
    (``RewardConfig``), mixed with the team mean by ``team_weight`` (0 for live episodes' frozen
    counterparts), terminated (any crash or collision) and truncated (``steps >= max_steps``) for
    live episodes only.
    """
    B, N = chasers.shape[0], chasers.shape[1]
    ground, radius = params[R_GROUND_ALTITUDE], params[R_COLLISION_RADIUS]
    check_ground, check_collisions = not math.isnan(ground), not math.isnan(radius) and N > 1
    tw = params[R_TEAM_WEIGHT]
    for b in range(B):
        ended = False
        for i in range(N):
            e0 = chasers[b, i, 0] - (target[b, 0] + offsets[b, i, 0])
            e1 = chasers[b, i, 1] - (target[b, 1] + offsets[b, i, 1])
            e2 = chasers[b, i, 2] - (target[b, 2] + offsets[b, i, 2])
            slot_error[b, i, 0], slot_error[b, i, 1], slot_error[b, i, 2] = e0, e1, e2
            distance[b, i] = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
            t0 = chasers[b, i, 0] - target[b, 0]
            t1 = chasers[b, i, 1] - target[b, 1]
            t2 = chasers[b, i, 2] - target[b, 2]
            distance_to_target[b, i] = math.sqrt(t0 * t0 + t1 * t1 + t2 * t2)
            crashed[b, i] = check_ground and chasers[b, i, 2] < ground
            hit = False
            if check_collisions:
                for j in range(N):
                    if j != i:
                        g0 = chasers[b, i, 0] - chasers[b, j, 0]
                        g1 = chasers[b, i, 1] - chasers[b, j, 1]
                        g2 = chasers[b, i, 2] - chasers[b, j, 2]
                        hit = hit or math.sqrt(g0 * g0 + g1 * g1 + g2 * g2) < radius
            collided[b, i] = hit
            a0, a1, a2 = actions[b, i, 0], actions[b, i, 1], actions[b, i, 2]
            effort[b, i] = a0 * a0 + a1 * a1 + a2 * a2
            reward[b, i] = (-params[R_DISTANCE_WEIGHT] * distance[b, i] / params[R_DISTANCE_SCALE]
                            - params[R_EFFORT_WEIGHT] * effort[b, i]
                            - params[R_COLLISION_PENALTY] * (1.0 if hit else 0.0)
                            - params[R_GROUND_PENALTY] * (1.0 if crashed[b, i] else 0.0))
            ended = ended or hit or crashed[b, i]
        if ended and params[R_TERMINAL_CHARGE] != 0.0:
            remaining = max(params[R_MAX_STEPS] - steps[b], 0.0)
            for i in range(N):
                reward[b, i] -= remaining * (params[R_DISTANCE_WEIGHT] * distance[b, i] / params[R_DISTANCE_SCALE])
        if tw != 0.0:
            mean = 0.0
            for i in range(N):
                mean += reward[b, i]
            mean /= N
            for i in range(N):
                reward[b, i] = (1 - tw) * reward[b, i] + tw * mean
        terminated[b] = ended and live[b]
        truncated[b] = steps[b] >= params[R_MAX_STEPS] and live[b] and not terminated[b]
        if not live[b]:
            for i in range(N):
                reward[b, i] = 0.0
