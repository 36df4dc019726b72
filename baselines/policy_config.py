"""What a saved policy carries to rebuild the MDP it was trained on and to feed it observations.

Every learner that saves a model file (the Stable-Baselines3 ``.zip``, the TorchRL ``.pt``) stores
a :class:`PolicyConfig` in it as JSON: algorithm, scenario and overrides, observation layout,
hyperparameters, training settings, the observation-normalisation statistics and the package
versions. A model file alone can then be evaluated or trained further, and a model trained for
another observation layout is refused with a clear error (:func:`check_layout`).
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from uav_pursuit_env.scenarios import DEFAULT_SCENARIO, PRESETS, Scenario, make_scenario
from uav_pursuit_env.sim.actions import COMMAND_DIM
from uav_pursuit_env.sim.agents import TEAMS
from uav_pursuit_env.sim.observations import ObservationLayout, ObsMode
from uav_pursuit_env.sim.target_view import TargetLayout
from uav_pursuit_env.sim.targets import AgentTarget
from uav_pursuit_env.sim.targets.agent import TARGET_ACTION_DIM

from .checks import choice
from .features import FEATURES, network_input

FORMAT = 2
#: Scenario fields a saved policy may override (JSON scalars; they define the MDP it was trained on).
OVERRIDABLE = ("obs_mode", "max_steps", "message_dim", "n_chasers")


def layout_of(scenario: Scenario, team: str = "chasers") -> dict[str, Any]:
    """What a policy of ``team`` looks like in ``scenario``: for the chasers the
    :class:`ObservationLayout` fields (chasers, observation mode, message width, ...), for a target
    agent the number of chasers it faces (:class:`~uav_pursuit_env.sim.target_view.TargetLayout`),
    and the observation and action dimensions."""
    if team == "target":
        return {"n_chasers": scenario.n_chasers, "observation_dim": TargetLayout(scenario.n_chasers).size,
                "action_dim": TARGET_ACTION_DIM}
    layout = ObservationLayout.for_scenario(scenario)
    return {**_fields(layout), "observation_dim": layout.size, "action_dim": COMMAND_DIM + scenario.message_dim}


def _fields(layout: ObservationLayout) -> dict[str, Any]:
    """The fields of ``layout`` as JSON values (the observation mode as its name)."""
    return {**dataclasses.asdict(layout), "obs_mode": ObsMode(layout.obs_mode).value}


def _describe(layout: Mapping[str, Any]) -> str:
    return (f"{layout['n_chasers']} chasers, obs_mode={str(layout['obs_mode'])!r}, message_dim={layout['message_dim']} "
            f"-> observation ({layout['observation_dim']},), action ({layout['action_dim']},)")


@dataclass(frozen=True)
class PolicyConfig:
    """Everything needed to rebuild the MDP a policy was trained on and to feed it observations.

    ``scenario`` is a preset name and ``overrides`` the :data:`OVERRIDABLE` fields changed from it;
    ``team`` the team the policy flies (``"chasers"``, or ``"target"``: the target agent of a
    pursuit-evasion game); ``residual_scale`` is ``None`` or the scale of a residual policy's correction of the scripted
    controller (:mod:`uav_pursuit_env.envs.wrappers`: what its actions mean);
    ``layout`` is :func:`layout_of` the resulting scenario; ``features`` the network input
    (:data:`~baselines.features.FEATURES`: ``"egocentric"``, see
    :func:`~baselines.features.egocentric_features`, or ``"raw"``); ``obs_norm`` the observation
    statistics (:class:`~baselines.normalisation.Statistics` as a dict) or None; ``train``
    free-form training settings (train.py records its arguments there); ``versions`` the packages
    that trained it.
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
    team: str = "chasers"

    @classmethod
    def create(cls, algo: str, scenario: str = DEFAULT_SCENARIO, overrides: Mapping[str, Any] | None = None,
               hyperparameters: Mapping[str, Any] | None = None, train: Mapping[str, Any] | None = None,
               features: str = "egocentric", residual_scale: float | None = None,
               versions: Mapping[str, str] | None = None, team: str = "chasers") -> PolicyConfig:
        """A validated config (scenario, overrides, features, residual scale, team); ``layout`` is
        filled in. The learner checks ``algo`` and ``hyperparameters``."""
        choice("features", features, FEATURES)
        choice("scenario", scenario, PRESETS)
        choice("team", team, TEAMS)
        overrides = dict(overrides or {})
        unknown = sorted(set(overrides) - set(OVERRIDABLE))
        if unknown:
            raise ValueError(f"overrides may only set {list(OVERRIDABLE)}, got {unknown}")
        sc = make_scenario(scenario, **overrides)
        if features == "sets" and (team == "target" or ObservationLayout.for_scenario(sc).n_neighbors == 0):
            raise ValueError("features 'sets' reads the chasers' neighbour slots; a target agent's policy, or a "
                             f"scenario without neighbour slots ({scenario!r} has {sc.n_chasers} chaser(s) and no "
                             "neighbor_slots), takes 'egocentric' or 'raw'")
        if team == "target":
            check_target_agent(sc, "team 'target'")
            if residual_scale is not None:
                raise ValueError("a residual policy corrects the scripted chasers; the target has no scripted controller")
        if residual_scale is not None:
            from uav_pursuit_env.envs.wrappers import ResidualController  # imports the vector envs: only when asked

            residual_scale = ResidualController(sc, residual_scale).scale  # validated
        return cls(algo, scenario, overrides, layout_of(sc, team), dict(hyperparameters or {}), dict(train or {}),
                   None, dict(versions or {}), features, residual_scale, team)

    @property
    def observation_layout(self) -> ObservationLayout:
        """The chasers' observation layout of a chasers' policy."""
        if self.team != "chasers":
            raise ValueError(f"a {self.team} policy's observations have no chasers' ObservationLayout")
        # fields missing from an older config take the layout's defaults
        names = {f.name for f in dataclasses.fields(ObservationLayout)}
        return ObservationLayout(**{k: v for k, v in self.layout.items() if k in names})

    def network_input(self, obs: np.ndarray) -> np.ndarray:
        """The env's observations ``(..., D)`` as the network sees them before normalisation
        (:func:`baselines.features.network_input`)."""
        layout = TargetLayout(int(self.layout["n_chasers"])) if self.team == "target" else self.observation_layout
        return network_input(obs, self.features, layout)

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


def check_target_agent(scenario: Scenario, what: str) -> None:
    """Raise ``ValueError`` unless ``scenario``'s target is an agent (what ``what`` needs)."""
    if not isinstance(scenario.target_program, AgentTarget):
        raise ValueError(f"{what} needs a scenario whose target is an agent (AgentTarget, e.g. 'pursuit_evasion'); "
                         f"{scenario.name!r} flies the target program {type(scenario.target_program).__name__}")


def check_layout(config: PolicyConfig, scenario: Scenario, source: str = "the policy",
                 any_team_size: bool = False) -> None:
    """Raise ``ValueError`` unless ``config``'s observation/action layout is ``scenario``'s (for a
    target's policy: the scenario's target is an agent facing as many chasers). ``any_team_size``:
    the policy acts on each chaser's observation alone (SB3's), so with bounded neighbour slots on
    both sides the team size may differ."""
    if config.team == "target":
        check_target_agent(scenario, f"{source} (a target agent's policy)")
        if layout_of(scenario, "target") != config.layout:
            raise ValueError(f"{source} was trained as the target facing {config.layout['n_chasers']} chasers; "
                             f"scenario {scenario.name!r} has {scenario.n_chasers}")
        return
    actual = layout_of(scenario)
    saved = {**_fields(config.observation_layout), "observation_dim": config.layout["observation_dim"],
             "action_dim": config.layout["action_dim"]}
    if any_team_size and saved.get("neighbor_slots") is not None and saved["neighbor_slots"] == actual["neighbor_slots"]:
        actual = {**actual, "n_chasers": saved["n_chasers"]}  # bounded slots: the same layout for every team size
    if saved != actual:
        differ = ", ".join(f"{k}: {saved.get(k)!r} vs {actual.get(k)!r}" for k in actual if saved.get(k) != actual.get(k))
        raise ValueError(
            f"{source} was trained for another observation layout: {_describe(saved)}; "
            f"the env ({scenario.name!r}) has {_describe(actual)} ({differ}). Use the scenario, --obs-mode "
            f"{str(saved['obs_mode'])!r} and --n-chasers {saved['n_chasers']} it was trained with."
        )
