"""A TorchRL-native batched env: one :class:`~uav_pursuit_env.world.PursuitWorld` of B episodes
as a :class:`torchrl.envs.EnvBase` with ``batch_size=[B]``, the path VMAS offers TorchRL users.

The chasers form one agent group, ``"chasers"`` (agents ``chaser_0 .. chaser_{N-1}`` in index
order, :func:`~uav_pursuit_env.sim.agents.agent_names`); every entry of the group has the leading
dimensions ``(B, N)``:

=============================================  ======================  ===========================
key                                            shape                   dtype
=============================================  ======================  ===========================
``("chasers", "observation")``                 ``(B, N, D)``           float32 (float64 on request)
``("chasers", "action")``                      ``(B, N, A)``           same, bounded to [-1, 1]
``("chasers", "reward")``                      ``(B, N, 1)``           same
``("chasers", "done" / "terminated" /          ``(B, N, 1)``           bool
"truncated")``
``("chasers", "info", name)``                  ``(B, N, 1)``           float or bool (:data:`INFO_FIELDS`)
``"done"`` / ``"terminated"`` / ``"truncated"``  ``(B, 1)``              bool
``"state"`` (unless ``state=False``)           ``(B, S)``              float (``PursuitWorld.state``)
=============================================  ======================  ===========================

An action is checked as in every other face (:func:`~uav_pursuit_env.sim.actions.check_actions`):
one that requires grad is refused with a ``TypeError`` (pass ``action.detach()``), a non-finite one
with a ``ValueError``, before anything moves.

An episode ends for all its agents together, so the per-agent flags repeat the episode's.
Finished episodes stay frozen until they are reset: TorchRL's collectors and
``rollout(..., break_when_any_done=False)`` reset them through :meth:`reset` with the ``"_reset"``
masks (root ``(B, 1)`` or per agent ``("chasers", "_reset")``), which start exactly the masked
episodes, the others untouched. ``set_seed(s)`` seeds episode ``k`` of the batch with ``s + k``
(Gymnasium's vector convention; docs/dissertation.md#seeding): it is then bit for bit the episode
``parallel_env(...).reset(seed=s + k)`` runs alone, and the episodes a ``"_reset"`` mask starts
continue their slot's own stream.

Where the target is an agent (the pursuit-evasion game, ``scenario="pursuit_evasion"``) the env
carries a second group, ``"target"`` (agent ``target_0``), as VMAS and BenchMARL carry two teams:
``("target", "observation")`` ``(B, 1, 12 + 7 N)`` (:mod:`uav_pursuit_env.sim.target_view`),
``("target", "action")`` ``(B, 1, 3)``, ``("target", "reward")`` ``(B, 1, 1)`` (minus the
chasers' mean) and its done flags ``(B, 1, 1)``; a step takes both groups' actions.

Importing this module needs TorchRL (the ``torchrl`` extra); ``import uav_pursuit_env`` does not
import it.
"""

from __future__ import annotations

from typing import Any

import numpy as np

try:
    import torch
    from tensordict import TensorDict, TensorDictBase
    from torchrl.data import Bounded, Categorical, Composite, Unbounded
    from torchrl.envs import EnvBase
except ImportError as _error:  # TorchRL is the optional "torchrl" extra
    raise ImportError("uav_pursuit_env.envs.torchrl needs TorchRL and tensordict: "
                      "pip install 'uav-pursuit-env[torchrl]'") from _error

from ..checks import positive_int
from ..scenarios import DEFAULT_SCENARIO, Scenario, make_scenario
from ..sim.actions import check_actions
from ..sim.observations import OBS_BOUND
from ..world import PursuitWorld, StepInfo
from ..sim.agents import TARGET_AGENT, agent_names
from ..sim.targets.agent import TARGET_ACTION_DIM, target_reward

#: The agent group of every chaser.
GROUP = "chasers"
#: The target's group where it is an agent (the pursuit-evasion game).
TARGET_GROUP = "target"
#: Per-agent diagnostics under ``("chasers", "info")``: name -> kind ("float" or "bool"), all (B, N, 1).
INFO_FIELDS: dict[str, str] = {
    "distance_to_slot": "float",
    "distance_to_target": "float",
    "effort": "float",
    "action_clipped": "bool",
    "command_saturated": "bool",
    "collided": "bool",
    "crashed": "bool",
    "pinned": "bool",
}
DONE_KEYS = ("done", "terminated", "truncated")
_DTYPES = {"float32": torch.float32, "float64": torch.float64}


def check_device(device: Any, name: str = "device") -> torch.device:
    """``device`` as a usable ``torch.device``, or a ``ValueError`` naming ``name``.

    An unknown device string, or a device this machine does not have (``"cuda"`` without CUDA),
    is refused here, before anything is built on it.
    """
    if not isinstance(device, (str, torch.device)):
        raise TypeError(f"{name} must be a torch device or its name (e.g. 'cpu'), got {type(device).__name__}")
    try:
        resolved = torch.device(device)
    except (RuntimeError, ValueError) as exc:
        raise ValueError(f"{name} {device!r} is not a torch device: {exc}") from None
    try:
        torch.empty(0, device=resolved)
    except (RuntimeError, AssertionError) as exc:
        raise ValueError(f"{name} {device!r} is not available on this machine: {exc}") from None
    return resolved


def check_dtype(dtype: Any) -> torch.dtype:
    """``torch.float32`` or ``torch.float64`` (or their names), else a clear error naming ``dtype``."""
    if isinstance(dtype, str) and dtype in _DTYPES:
        return _DTYPES[dtype]
    if dtype in _DTYPES.values():
        return dtype
    raise ValueError(f"dtype must be torch.float32 or torch.float64 (or 'float32' / 'float64'), got {dtype!r}")


class PursuitTorchRLEnv(EnvBase):
    """B episodes of one scenario as a TorchRL env (see the module docstring for the keys).

    Parameters
    ----------
    scenario:
        A preset name or a :class:`~uav_pursuit_env.scenarios.Scenario`.
    num_envs:
        B, the episodes stepped together (the env's ``batch_size`` is ``[B]``).
    device:
        Where the tensors live (``"cpu"`` by default); the world always steps on the CPU.
    dtype:
        Floating dtype of observations, actions, rewards, state and float infos: ``torch.float32``
        (default) or ``torch.float64`` (the world's own precision).
    seed:
        Seeds the batch now (episode ``k``: ``seed + k``; ``set_seed`` later); ``None`` draws OS entropy.
    state:
        Whether to hand out the world's global state under ``"state"`` (for centralised critics;
        building it is work every step, which decentralised learners can save).
    **overrides:
        ``Scenario`` fields (plus ``n_chasers``), as for the other envs.
    """

    def __init__(self, scenario: str | Scenario = DEFAULT_SCENARIO, num_envs: int = 1, *, device: Any = "cpu",
                 dtype: Any = torch.float32, seed: int | None = None, state: bool = True,
                 **overrides: Any) -> None:
        num_envs = positive_int("num_envs", num_envs)
        if not isinstance(state, bool):
            raise TypeError(f"state must be True or False, got {type(state).__name__}")
        self.has_state = state
        resolved = check_device(device)
        self._dtype = check_dtype(dtype)
        self.scenario = make_scenario(scenario, **overrides)
        self.world = PursuitWorld(self.scenario, batch_size=num_envs)
        super().__init__(device=resolved, batch_size=torch.Size([num_envs]))
        self.n_agents = self.world.n
        self.agent_names = agent_names(self.n_agents)
        self.group_map = {GROUP: list(self.agent_names)}
        if self.world.target_agent:
            self.group_map[TARGET_GROUP] = [TARGET_AGENT]
        self._terminated = np.zeros(num_envs, dtype=bool)
        self._truncated = np.zeros(num_envs, dtype=bool)
        self._make_specs()
        if seed is not None:
            self.set_seed(seed)

    @property
    def layout(self):
        """The observation layout (:class:`~uav_pursuit_env.sim.observations.ObservationLayout`)."""
        return self.world.layout

    @property
    def num_envs(self) -> int:
        return self.world.batch_size

    @property
    def dtype(self) -> torch.dtype:
        return self._dtype

    # ------------------------------------------------------------------------------------------
    # specs
    # ------------------------------------------------------------------------------------------
    def _make_specs(self) -> None:
        B, N, dev, dt = self.num_envs, self.n_agents, self.device, self._dtype
        agents = (B, N)

        def flags(shape: tuple[int, ...]) -> Categorical:
            return Categorical(n=2, shape=torch.Size(shape), dtype=torch.bool, device=dev)

        info = Composite({name: Unbounded(shape=(*agents, 1), dtype=dt, device=dev) if kind == "float"
                          else flags((*agents, 1)) for name, kind in INFO_FIELDS.items()}, shape=agents, device=dev)
        group_obs = Composite({
            "observation": Bounded(-OBS_BOUND, OBS_BOUND, shape=(*agents, self.layout.size), dtype=dt, device=dev),
            "info": info,
        }, shape=agents, device=dev)
        observations: dict[str, Any] = {GROUP: group_obs}
        if self.has_state:
            observations["state"] = Bounded(-OBS_BOUND, OBS_BOUND, shape=(B, self.world.state_dim), dtype=dt, device=dev)
        self.observation_spec = Composite(observations, shape=(B,), device=dev)
        self.action_spec = Composite({GROUP: Composite({
            "action": Bounded(-1.0, 1.0, shape=(*agents, self.world.action_dim), dtype=dt, device=dev),
        }, shape=agents, device=dev)}, shape=(B,), device=dev)
        self.reward_spec = Composite({GROUP: Composite({
            "reward": Unbounded(shape=(*agents, 1), dtype=dt, device=dev),
        }, shape=agents, device=dev)}, shape=(B,), device=dev)
        self.done_spec = Composite({
            **{key: flags((B, 1)) for key in DONE_KEYS},
            GROUP: Composite({key: flags((*agents, 1)) for key in DONE_KEYS}, shape=agents, device=dev),
        }, shape=(B,), device=dev)
        if self.world.target_agent:
            one = (B, 1)
            self.observation_spec[TARGET_GROUP] = Composite({"observation": Bounded(
                -OBS_BOUND, OBS_BOUND, shape=(*one, self.world.target_layout.size), dtype=dt, device=dev)},
                shape=one, device=dev)
            self.action_spec[TARGET_GROUP] = Composite({"action": Bounded(
                -1.0, 1.0, shape=(*one, TARGET_ACTION_DIM), dtype=dt, device=dev)}, shape=one, device=dev)
            self.reward_spec[TARGET_GROUP] = Composite({"reward": Unbounded(shape=(*one, 1), dtype=dt, device=dev)},
                                                       shape=one, device=dev)
            self.done_spec[TARGET_GROUP] = Composite({key: flags((*one, 1)) for key in DONE_KEYS}, shape=one, device=dev)

    # ------------------------------------------------------------------------------------------
    # reset, step, seed
    # ------------------------------------------------------------------------------------------
    def _set_seed(self, seed: int | None) -> None:
        self.world.seed(seed)

    def _reset_mask(self, tensordict: TensorDictBase | None) -> np.ndarray | None:
        """Episodes to start ``(B,)`` from the ``"_reset"`` entries (None: all of them)."""
        if tensordict is None:
            return None
        root = tensordict.get("_reset", None)
        groups = [tensordict.get((g, "_reset"), None) for g in self.group_map]
        if root is None and all(g is None for g in groups):
            return None
        mask = np.zeros(self.num_envs, dtype=bool)
        if root is not None:
            mask |= root.reshape(self.num_envs).cpu().numpy()
        for group in groups:
            if group is not None:
                mask |= group.reshape(self.num_envs, -1).any(-1).cpu().numpy()
        return mask

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs: Any) -> TensorDictBase:
        mask = self._reset_mask(tensordict)
        obs = self.world.reset(mask)
        started = slice(None) if mask is None else mask
        self._terminated[started] = False
        self._truncated[started] = False
        return self._output(obs, None, self._step_info(self.world.info()))

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        """One period of every episode; an action that requires grad, or is not finite, is refused
        (:func:`~uav_pursuit_env.sim.actions.check_actions`) before anything moves."""
        world = self.world
        action = check_actions(tensordict.get((GROUP, "action")).cpu(), (self.num_envs, self.n_agents, world.action_dim),
                               "(B, N, action_dim)", name=f"({GROUP!r}, 'action')")
        target = None
        if world.target_agent:
            target = check_actions(tensordict.get((TARGET_GROUP, "action")).cpu().reshape(self.num_envs, -1),
                                   (self.num_envs, TARGET_ACTION_DIM), "(B, 1, 3)", name=f"({TARGET_GROUP!r}, 'action')")
        obs, rewards, terminated, truncated, step_info = world.step(action, target_actions=target, validated=True)
        self._terminated |= terminated
        self._truncated |= truncated
        return self._output(obs, rewards, self._step_info(step_info))

    @staticmethod
    def _step_info(info: StepInfo) -> dict[str, np.ndarray]:
        values = {name: getattr(info, name) for name in INFO_FIELDS if name != "pinned"}
        values["pinned"] = info.pinning > 0
        return values

    def _tensor(self, array: np.ndarray, dtype: torch.dtype | None = None) -> torch.Tensor:
        """A copy of ``array`` (never a view of the world's own arrays) on the env's device."""
        return torch.as_tensor(array).to(device=self.device, dtype=dtype or self._dtype, copy=True)

    def _output(self, obs: np.ndarray, rewards: np.ndarray | None, info: dict[str, np.ndarray]) -> TensorDictBase:
        """The env's tensordict of observations, state, infos, flags (and rewards after a step)."""
        B, N = self.num_envs, self.n_agents
        flags = {"terminated": self._terminated, "truncated": self._truncated,
                 "done": self._terminated | self._truncated}
        env_flags = {k: self._tensor(v[:, None], torch.bool) for k, v in flags.items()}
        group: dict[str, Any] = {k: v[:, None, :].expand(B, N, 1).clone() for k, v in env_flags.items()}
        group["observation"] = self._tensor(obs)
        group["info"] = TensorDict({
            name: self._tensor(info[name][..., None], torch.bool if kind == "bool" else None)
            for name, kind in INFO_FIELDS.items()}, batch_size=(B, N), device=self.device)
        if rewards is not None:
            group["reward"] = self._tensor(rewards[..., None])
        out = {GROUP: TensorDict(group, batch_size=(B, N), device=self.device), **env_flags}
        if self.world.target_agent:
            target = {k: v[:, None, :].clone() for k, v in env_flags.items()}
            target["observation"] = self._tensor(self.world.observe_target()[:, None])
            if rewards is not None:
                target["reward"] = self._tensor(target_reward(rewards)[:, None, None])
            out[TARGET_GROUP] = TensorDict(target, batch_size=(B, 1), device=self.device)
        if self.has_state:
            out["state"] = self._tensor(self.world.state())
        return TensorDict(out, batch_size=(B,), device=self.device)
