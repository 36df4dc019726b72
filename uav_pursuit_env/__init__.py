"""uav-pursuit-env: cooperative UAV target tracking, after the dissertation "Graph theoretic
framework based cooperative control and estimation of multiple UAVs for target tracking"
(docs/dissertation.md).

``parallel_env(...)`` is the PettingZoo ParallelEnv, ``env(...)`` / ``raw_env(...)`` its AEC
version (``pettingzoo.make("parallel" | "aec", "uav_pursuit_env/Cooperative-v0")``);
``gymnasium.make("uav_pursuit_env/Pursuit-v0")`` the single-chaser Gymnasium env and
``gymnasium.make("uav_pursuit_env/Evader-v0")`` the pursuit-evasion game's evader (``target_0``)
against the scripted chasers;
:class:`PursuitVecEnv` (Stable-Baselines3) and :class:`PursuitGymVectorEnv` (Gymnasium) the
batched vector envs; :class:`ScriptedPolicy` the dissertation's controller acting on observations.
The layers (``ARCHITECTURE.md``), from the bottom: ``sim`` (vehicles, targets, sensors, faults,
links, topology, observation schema), ``scenarios``, ``estimation``, ``world``, ``control``,
``envs``, ``experiments``.
"""

import warnings as _warnings
from collections.abc import Callable as _Callable
from typing import Any as _Any

import gymnasium as _gymnasium

from .control.scripted import ScriptedPolicy
from .envs.parallel import PursuitParallelEnv, env, parallel_env, raw_env
from .scenarios import PRESETS, Scenario, make_scenario

__version__ = "0.1.0"

__all__ = ["PursuitParallelEnv", "parallel_env", "env", "raw_env", "Scenario", "make_scenario", "PRESETS",
           "ScriptedPolicy", "PursuitVecEnv", "PursuitGymVectorEnv", "GYM_ID", "PETTINGZOO_ID", "EVADER_ID"]

def __getattr__(name: str):
    """The vector envs load on first use (their module imports Stable-Baselines3 where installed)."""
    if name in ("PursuitVecEnv", "PursuitGymVectorEnv"):
        from .envs import vector

        return getattr(vector, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


#: The single-chaser Gymnasium env (the ``pursuit`` task).
GYM_ID = "uav_pursuit_env/Pursuit-v0"
#: The cooperative PettingZoo envs, parallel and AEC (the default task).
PETTINGZOO_ID = "uav_pursuit_env/Cooperative-v0"
if GYM_ID not in _gymnasium.registry:
    _gymnasium.register(id=GYM_ID, entry_point="uav_pursuit_env.envs.gym_env:PursuitEnv",
                        vector_entry_point="uav_pursuit_env.envs.vector:make_gym_vector_env",
                        max_episode_steps=PRESETS["pursuit"]().max_steps)
#: The evader of the pursuit-evasion game against the scripted chasers (the ``pursuit_evasion`` task).
EVADER_ID = "uav_pursuit_env/Evader-v0"
if EVADER_ID not in _gymnasium.registry:
    _gymnasium.register(id=EVADER_ID, entry_point="uav_pursuit_env.envs.gym_env:EvaderEnv",
                        max_episode_steps=PRESETS["pursuit_evasion"]().max_steps)


def _deprecated_pettingzoo_id(make: _Callable[..., _Any]) -> _Callable[..., _Any]:
    """``make`` behind a ``DeprecationWarning``: PettingZoo's ``GYM_ID`` names the Gymnasium env's
    id, not the cooperative env's."""

    def build(**kwargs: _Any) -> _Any:
        _warnings.warn(f"the PettingZoo id {GYM_ID!r} is deprecated: Gymnasium's {GYM_ID!r} is the single-chaser "
                       f"env; make the cooperative env as {PETTINGZOO_ID!r}", DeprecationWarning, stacklevel=3)
        return make(**kwargs)

    return build


def _register_pettingzoo() -> None:
    """Register with PettingZoo's registry where the installed version has one (1.25+):
    :data:`PETTINGZOO_ID`, and ``GYM_ID`` deprecated."""
    try:
        from pettingzoo import parallel_registry, register
    except ImportError:  # older PettingZoo: no registry
        return
    if PETTINGZOO_ID in parallel_registry:
        return
    for kind, make in (("parallel", parallel_env), ("aec", raw_env)):
        register(kind, PETTINGZOO_ID, entry_point=make)
        register(kind, GYM_ID, entry_point=_deprecated_pettingzoo_id(make))


_register_pettingzoo()
