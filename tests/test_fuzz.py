"""Fuzz of every user-settable parameter (Hypothesis): the scenario's overrides, its nested
configurations (initial conditions, vehicle models, noise, reward, action limits, link and sensor
faults, estimation, topology) and the target programs with their parameters, in every observation
mode.

An example is a preset, an observation mode and one to three parameters set to values drawn from
their plausible range, from edge values (zero, -0.0, subnormals, 1e-12, 1e6, 1e9, 1e300, NaN,
+-inf) and from wrong types. Either building the env refuses it with a ``ValueError`` /
``TypeError`` whose message names one of the parameters set, or ``reset`` and a few ``step`` s run
with finite observations and rewards -- each of the two within :data:`SECONDS` and within
:data:`MEMORY` of address space beyond what the process held before (an allocation past it fails
as a ``MemoryError``). A callable target program is user code: its commands are checked when it
is called, so it may also be refused at ``reset`` or ``step``, naming the program.

The default run draws a few hundred examples; ``-m slow`` adds thousands. Both are derandomised
(CI must not flake); a failure prints the example that reproduces it.
"""

from __future__ import annotations

import dataclasses
import math
import os
import resource
import signal
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import uav_pursuit_env
from uav_pursuit_env.scenarios import OBS_MODES, make_scenario
from uav_pursuit_env.sim import topology as topo
from uav_pursuit_env.sim.actions import ActionLimits
from uav_pursuit_env.sim.dynamics import VehicleModel
from uav_pursuit_env.sim.links import LinkFaults
from uav_pursuit_env.sim.rewards import RewardConfig
from uav_pursuit_env.sim.sensor_faults import SensorFaults
from uav_pursuit_env.sim.sensors import NoiseConfig
from uav_pursuit_env.sim.targets import (AutopilotHold, ConstantInput, EvasiveTarget, PiecewiseConstant,
                                         RandomTarget, SingerTarget, WeaveTarget, circle, helix, random_maneuver,
                                         straight)
from uav_pursuit_env.scenarios.config import (MAX_CHASERS, MAX_EPISODE_MEMORY, EstimationConfig, FaultConfig,
                                              InitialConditions)

ERRORS = (ValueError, TypeError)
#: Wall-clock limit of building an env, and of its reset and steps (the machine is shared, and a
#: kernel met in a new shape may compile on first use).
SECONDS = 60.0
#: Address space an example may add to the process: twice the episode memory a scenario may
#: estimate (its arrays and their temporaries).
MEMORY = 2 * MAX_EPISODE_MEMORY
#: Control periods stepped after the reset.
STEPS = 10
#: Presets the examples start from: the RL tasks, an acceleration-model chaser chasing an
#: autopilot target, the fast (c = 100) autopilots, colored and range-dependent noise, switching graphs.
PRESETS = ("cooperative", "pursuit", "thesis_3_1_case2", "thesis_3_3_colored", "thesis_3_4_range",
           "thesis_4_2_switching3")

NAN, INF = float("nan"), float("inf")
EDGE_REALS = (0.0, -0.0, -1.0, 5e-324, 1e-300, 1e-12, 1e-3, 1e6, 1e9, 1e300, -1e300, NAN, INF, -INF)
EDGE_INTEGERS = (0, -1, 1, 1000, 10**6, 10**9, 10**18)
WRONG_TYPES = ("abc", None, True, (), 2.5j, RandomTarget)


# ---------------------------------------------------------------------------------------------
# values
# ---------------------------------------------------------------------------------------------
def reals(low: float, high: float) -> st.SearchStrategy:
    """A plausible value in ``[low, high]``, an edge value, or a wrong type."""
    return st.one_of(st.floats(low, high), st.sampled_from(EDGE_REALS), st.sampled_from(WRONG_TYPES))


def integers(low: int, high: int) -> st.SearchStrategy:
    return st.one_of(st.integers(low, high), st.sampled_from(EDGE_INTEGERS), st.sampled_from((2.5, "3", None, True)))


def choices(*values: Any) -> st.SearchStrategy:
    """One of the valid ``values``, or something that is none of them."""
    return st.sampled_from(values + ("bogus", None, 3))


def optional(strategy: st.SearchStrategy) -> st.SearchStrategy:
    return st.none() | strategy


@st.composite
def vectors(draw, n: int, low: float, high: float) -> Any:
    """``n`` plausible numbers in ``[low, high]`` with at most one of them an edge value or a wrong
    type; or a vector of the wrong length or type."""
    values = [draw(st.floats(low, high)) for _ in range(n)]
    kind = draw(st.sampled_from(("plausible", "one", "length", "type")))
    if kind == "one":
        values[draw(st.integers(0, n - 1))] = draw(st.sampled_from(EDGE_REALS + WRONG_TYPES[:3]))
    elif kind == "length":
        values = values + [1.0] if draw(st.booleans()) else values[:-1]
    elif kind == "type":
        return draw(st.sampled_from(WRONG_TYPES))
    return tuple(values)


def pairs(low: float, high: float) -> st.SearchStrategy:
    """An ordered pair in ``[low, high]`` (or not)."""
    return vectors(2, low, high).map(lambda v: tuple(sorted(v)) if _numbers(v) else v)


def _numbers(values: Any) -> bool:
    return isinstance(values, tuple) and all(isinstance(v, float) and math.isfinite(v) for v in values)


# ---------------------------------------------------------------------------------------------
# parameters
# ---------------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Parameter:
    """A user-settable parameter: its configuration (``section``), its field and the values to try.

    ``per_chaser``: the value is one chaser's row, repeated for every chaser of the scenario."""

    section: str
    field: str
    values: st.SearchStrategy
    per_chaser: bool = False

    @property
    def names(self) -> tuple[str, ...]:
        """What a refusal may name: the field or its configuration (a graph: its parts)."""
        graph = ("topology", "adjacency", "pinning", "reachable") if "topology" in self.field else ()
        return (self.field, self.section) + graph


def _section(section: str, fields: dict[str, st.SearchStrategy], per_chaser: tuple[str, ...] = ()) -> list[Parameter]:
    return [Parameter(section, name, values, name in per_chaser) for name, values in fields.items()]


def vehicle_fields() -> dict[str, st.SearchStrategy]:
    return {"model": choices("autopilot", "acceleration"), "gains": vectors(3, 0.5, 200.0),
            "speed_limits": pairs(0.5, 100.0), "gamma_limit": reals(0.1, 1.5),
            "command_low": optional(vectors(3, -50.0, 0.0)), "command_high": optional(vectors(3, 0.0, 50.0)),
            "substeps": integers(1, 20)}


PARAMETERS: list[Parameter] = [
    *_section("scenario", {
        "n_chasers": integers(1, 6), "max_steps": integers(1, 600), "dt": reals(1e-3, 1.0),
        "message_dim": integers(0, 64), "collision_radius": optional(reals(0.1, 10.0)),
        "ground_altitude": optional(reals(-100.0, 200.0)), "offsets": vectors(3, -50.0, 50.0),
        "seeker_site": vectors(3, -500.0, 500.0), "seeker": choices("onboard", "ground"),
        "formation_frame": choices("world", "heading"), "obs_mode": choices(*OBS_MODES),
        "topology": st.sampled_from(("chain", "ring", "complete", "star", "switching", "unpinned", "chain(4)")),
        "topology_weight": reals(0.1, 10.0), "name": st.sampled_from(("fuzzed", 3, None)),
    }, per_chaser=("offsets",)),
    *_section("initial", {
        "target": vectors(6, -100.0, 200.0), "chasers": vectors(6, -100.0, 200.0),
        "position_spread": reals(0.0, 50.0), "speed_spread": reals(0.0, 5.0), "gamma_spread": reals(0.0, 0.5),
        "chi_spread": reals(0.0, 3.0),
    }, per_chaser=("chasers",)),
    *_section("chaser", vehicle_fields()),
    *_section("target", vehicle_fields()),
    *_section("noise", {
        "seeker": choices("white", "colored", "range"), "seeker_variance": vectors(3, 1e-6, 10.0),
        "seeker_bandwidth": vectors(3, 0.1, 10.0), "range_coefficients": vectors(5, 1e-6, 2.0),
        "gps": choices("white", "colored"), "gps_variance": vectors(6, 1e-6, 10.0),
        "gps_bandwidth": vectors(6, 0.1, 10.0), "process_variance": vectors(3, 0.0, 1.0),
    }),
    *_section("reward", {
        "reference": choices("slot", "target"), "distance_weight": reals(0.0, 10.0), "distance_scale": reals(1.0, 1e3),
        "effort_weight": reals(0.0, 1.0), "collision_penalty": reals(0.0, 100.0), "ground_penalty": reals(0.0, 100.0),
        "team_weight": reals(0.0, 1.0), "terminal_charge": choices(True, False),
    }),
    *_section("action_limits", {
        "speed": pairs(1.0, 60.0), "gamma": reals(0.1, 1.5), "course_change": reals(0.1, 3.0),
        "a_h": reals(0.1, 50.0), "a_v": reals(0.1, 50.0),
    }),
    *_section("links", {
        "loss": reals(0.0, 1.0), "burst_start": reals(0.0, 1.0), "burst_end": reals(0.01, 1.0),
        "burst_loss": reals(0.0, 1.0), "delay": integers(0, 10), "comm_range": optional(reals(1.0, 500.0)),
        "radio_failures": st.one_of(st.lists(st.tuples(integers(0, 3), reals(0.0, 30.0)), max_size=2).map(tuple),
                                    st.sampled_from(WRONG_TYPES)),
        "radio_failure_probability": reals(0.0, 1.0), "max_age": reals(0.05, 5.0),
    }),
    *_section("sensors", {
        "dropout": reals(0.0, 1.0), "field_of_view": optional(reals(0.1, 3.0)), "max_range": optional(reals(1.0, 500.0)),
        "outlier": reals(0.0, 1.0), "outlier_scale": reals(1.0, 100.0), "bias": vectors(3, -1.0, 1.0),
        "gps_outage_start": reals(0.0, 1.0), "gps_outage_end": reals(0.01, 1.0), "seeker_latency": integers(0, 10),
    }),
    *_section("estimation", {"target_filter": choices("cartesian", "literal"),
                             "fusion": choices("covariance_intersection", "none")}),
]

#: Target-program classes and the values of their parameters (the class's defaults otherwise).
PROGRAM_FIELDS: dict[type, dict[str, st.SearchStrategy]] = {
    RandomTarget: {"segment": reals(0.05, 10.0), "speed_range": pairs(1.0, 30.0), "max_a_h": reals(0.0, 5.0),
                   "max_a_v": reals(0.0, 2.0)},
    EvasiveTarget: {"cruise_speed": reals(1.0, 30.0), "dash_speed": reals(1.0, 40.0), "threat_range": reals(1.0, 200.0),
                    "max_a_h": reals(0.1, 5.0), "max_a_v": reals(0.1, 2.0), "turn_gain": reals(0.1, 5.0),
                    "climb_limit": reals(0.05, 1.5), "floor_altitude": reals(-100.0, 200.0)},
    SingerTarget: {"speed": reals(1.0, 30.0), "tau": reals(0.1, 30.0), "sigma": vectors(3, 0.0, 3.0),
                   "gamma_soft_limit": reals(0.05, 1.5)},
    WeaveTarget: {"speed": reals(1.0, 30.0), "amplitude": reals(0.1, 5.0), "period": reals(0.5, 30.0),
                  "phase": reals(-3.0, 3.0), "random_phase": choices(True, False)},
    ConstantInput: {"value": vectors(3, -1.0, 20.0)},
    AutopilotHold: {"speed": reals(1.0, 30.0), "gamma": reals(-0.5, 0.5), "chi": reals(-3.0, 3.0)},
    PiecewiseConstant: {"commands": vectors(3, -1.0, 20.0), "segment": reals(0.05, 10.0),
                        "gamma_soft_limit": reals(0.05, 1.5)},
}
#: Builders of input programs and the values of their arguments.
PROGRAM_BUILDERS: dict[Callable, dict[str, st.SearchStrategy]] = {
    straight: {"speed": reals(1.0, 30.0)},
    circle: {"speed": reals(1.0, 30.0), "radius": reals(10.0, 500.0)},
    helix: {"speed": reals(1.0, 30.0), "radius": reals(10.0, 500.0), "climb_angle": reals(-0.5, 0.5)},
    random_maneuver: {"seed": integers(0, 100), "horizon": reals(1.0, 600.0), "segment": reals(0.05, 10.0)},
}
#: The arguments a program class or builder has no default for.
REQUIRED: dict[Callable, tuple[str, ...]] = {
    ConstantInput: ("value",), AutopilotHold: ("speed", "gamma", "chi"), PiecewiseConstant: ("commands",),
    straight: ("speed",), circle: ("speed", "radius"), helix: ("speed", "radius", "climb_angle"),
    random_maneuver: ("seed",),
}


@dataclasses.dataclass(frozen=True)
class ProgramChoice:
    """A target program as the user gives it: ``make()`` builds it (construction may refuse it), and
    a refusal names one of ``names``. ``user_code``: a callable, whose commands are checked when called."""

    make: Callable[[], Any]
    names: tuple[str, ...]
    description: str
    user_code: bool = False

    def __repr__(self) -> str:
        return self.description


def _callable_program(command: Any) -> Callable:
    """A program ``(t, state) -> command``: ``command`` for every state, or ``command`` as it is if it
    is not three numbers."""
    def program(t, state):
        if _numbers(command) and len(command) == 3:
            return np.broadcast_to(np.asarray(command, dtype=float), np.shape(state)[:-1] + (3,))
        return command
    return program


@st.composite
def programs(draw) -> ProgramChoice:
    kind = draw(st.sampled_from(("instance", "builder", "name", "class", "callable")))
    if kind in ("instance", "builder"):
        table = PROGRAM_FIELDS if kind == "instance" else PROGRAM_BUILDERS
        factory = draw(st.sampled_from(sorted(table, key=lambda f: f.__name__)))
        fields = table[factory]
        chosen = set(REQUIRED.get(factory, ())) | set(draw(st.lists(st.sampled_from(sorted(fields)), max_size=2)))
        kwargs = {name: draw(fields[name]) for name in sorted(chosen)}
        if factory is PiecewiseConstant and isinstance(kwargs["commands"], tuple):
            kwargs["commands"] = (kwargs["commands"],) * draw(st.integers(1, 3))
        return ProgramChoice(lambda: factory(**kwargs), (factory.__name__, "target_program", *kwargs),
                             f"{factory.__name__}(**{kwargs!r})")
    if kind == "name":
        name = draw(st.sampled_from(("random", "evasive", "singer", "weave", "psychic")))
        return ProgramChoice(lambda: name, ("target_program",), repr(name))
    if kind == "class":
        cls = draw(st.sampled_from(sorted(PROGRAM_FIELDS, key=lambda c: c.__name__)))
        return ProgramChoice(lambda: cls, ("target_program", cls.__name__), cls.__name__)
    command = draw(vectors(3, -1.0, 20.0))
    return ProgramChoice(lambda: _callable_program(command), ("target_program",), f"callable -> {command!r}",
                         user_code=True)


def _topology(kind: str, n: int, weight: Any) -> Any:
    """The scenario's topology ``kind`` for ``n`` chasers, its links weighted ``weight``."""
    if kind == "chain(4)":  # a graph of the wrong size (unless n == 4)
        return topo.chain(4)
    if kind == "switching":
        return topo.ring_one_link_at_a_time(n) if n > 1 else topo.chain(1)
    if kind == "unpinned":
        return topo.Topology(topo.chain(n).adjacency, np.zeros(n))
    builder = {"chain": topo.chain, "ring": topo.ring, "complete": topo.complete, "star": topo.star}[kind]
    graph = builder(max(n, 2)) if kind == "ring" else builder(n)
    if weight is None:
        return graph
    weighted = [[weight if linked else 0.0 for linked in row] for row in graph.adjacency > 0]
    return topo.Topology(weighted, graph.pinning)


# ---------------------------------------------------------------------------------------------
# one example
# ---------------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Example:
    preset: str
    obs_mode: str
    settings: tuple[tuple[Parameter, Any], ...]
    program: ProgramChoice | None
    seed: int

    def __repr__(self) -> str:
        given = [repr(self.preset), f"obs_mode={self.obs_mode!r}"]
        given += [f"{p.section}.{p.field}={v!r}" for p, v in self.settings]
        given += [f"target_program={self.program!r}"] if self.program else []
        return f"Example({', '.join(given)}, seed={self.seed})"

    @property
    def names(self) -> tuple[str, ...]:
        """What a refusal may name."""
        names = ["obs_mode"] + [n for p, _ in self.settings for n in p.names]
        return tuple(names) + (self.program.names if self.program else ())


@st.composite
def examples(draw) -> Example:
    chosen = draw(st.lists(st.sampled_from(PARAMETERS), min_size=0, max_size=3,
                           unique_by=lambda p: (p.section, p.field)))
    program = draw(st.none() | programs()) if chosen else draw(programs())
    return Example(draw(st.sampled_from(PRESETS)), draw(st.sampled_from(OBS_MODES)),
                   tuple((p, draw(p.values)) for p in chosen), program, draw(st.integers(0, 2**31 - 1)))


CONFIGS: dict[str, Callable[..., Any]] = {
    "noise": NoiseConfig, "reward": RewardConfig, "action_limits": ActionLimits,
    "links": LinkFaults, "sensors": SensorFaults, "estimation": EstimationConfig,
}


def build(example: Example) -> uav_pursuit_env.PursuitParallelEnv:
    """The env of ``example``: its nested configurations built first, then the scenario."""
    base = make_scenario(example.preset)
    fields: dict[str, dict[str, Any]] = {}
    for parameter, value in example.settings:
        fields.setdefault(parameter.section, {})[parameter.field] = value
    overrides: dict[str, Any] = {"obs_mode": example.obs_mode, **fields.pop("scenario", {})}
    n = overrides.get("n_chasers")  # the team the per-chaser rows are built for (a bad n_chasers is refused anyway)
    n = n if type(n) is int and 1 <= n <= MAX_CHASERS else base.n_chasers
    if "topology" in overrides or "topology_weight" in overrides:
        overrides["topology"] = _topology(overrides.pop("topology", "chain"), n, overrides.pop("topology_weight", None))
    if "offsets" in overrides:
        overrides["offsets"] = (overrides["offsets"],) * n
    if "initial" in fields:
        initial = fields.pop("initial")
        if "chasers" in initial:
            initial["chasers"] = (initial["chasers"],) * n
        nominal = dataclasses.asdict(base.initial)
        if "chasers" not in initial and n != base.n_chasers:
            nominal["chasers"] = (base.initial.chasers[0],) * n
        overrides["initial"] = InitialConditions(**{**nominal, **initial})
    for vehicle in ("chaser", "target"):
        if vehicle in fields:
            overrides[vehicle] = dataclasses.replace(getattr(base, vehicle), **fields.pop(vehicle))
    if example.program is not None:
        overrides["target_program"] = example.program.make()
        if isinstance(overrides["target_program"], (EvasiveTarget, RandomTarget, SingerTarget, WeaveTarget)) \
                and base.target.model.value != "acceleration" and "target" not in overrides:
            overrides["target"] = VehicleModel("acceleration", gains=(1.0, 1.0, 1.0))
    links, sensors = fields.pop("links", None), fields.pop("sensors", None)
    if links is not None or sensors is not None:
        overrides["faults"] = FaultConfig(links=None if links is None else LinkFaults(**links),
                                          sensors=None if sensors is None else SensorFaults(**sensors))
    for section, kwargs in fields.items():
        overrides[section] = CONFIGS[section](**kwargs)
    return uav_pursuit_env.parallel_env(example.preset, **overrides)


class Hang(Exception):
    """An example ran past :data:`SECONDS`."""


def _address_space() -> int:
    with open("/proc/self/statm") as statm:
        return int(statm.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")


@contextmanager
def bounded(seconds: float = SECONDS, memory: int = MEMORY) -> Iterator[None]:
    """Within the block: :class:`Hang` after ``seconds`` (main thread only), and a ``MemoryError``
    for an allocation that takes the address space ``memory`` past its size on entry (Linux)."""
    limits = resource.getrlimit(resource.RLIMIT_AS) if os.path.exists("/proc/self/statm") else None
    timed = threading.current_thread() is threading.main_thread()
    if limits is not None:
        ceiling = _address_space() + memory
        resource.setrlimit(resource.RLIMIT_AS, (ceiling if limits[1] == resource.RLIM_INFINITY
                                                else min(ceiling, limits[1]), limits[1]))
    if timed:
        def hang(signum, frame):
            raise Hang(f"over {seconds:g} s")
        previous = signal.signal(signal.SIGALRM, hang)
        signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        if timed:
            signal.setitimer(signal.ITIMER_REAL, 0.0)
            signal.signal(signal.SIGALRM, previous)
        if limits is not None:
            resource.setrlimit(resource.RLIMIT_AS, limits)


def run(example: Example) -> str:
    """What ``example`` does: ``"refused"`` (at construction, naming a parameter it sets),
    ``"ran"`` (finite observations and rewards), or ``"refused at run"`` (a callable program's
    bad command, naming it). Anything else raises ``AssertionError`` (or the error itself)."""
    try:
        with bounded():
            env = build(example)
    except ERRORS as exc:
        assert any(name in str(exc) for name in example.names), \
            f"refused with a message that names none of {example.names}: {type(exc).__name__}: {exc}"
        return "refused"
    try:
        with bounded():
            rng = np.random.default_rng(example.seed)
            observations, _ = env.reset(seed=example.seed)
            finite(observations, {}, "reset")
            for step in range(STEPS):
                if not env.agents:
                    break
                actions = {a: rng.uniform(-1.0, 1.0, env.action_space(a).shape) for a in env.agents}
                observations, rewards, *_ = env.step(actions)
                finite(observations, rewards, f"step {step}")
    except ERRORS as exc:
        if example.program is not None and example.program.user_code and "target_program" in str(exc):
            return "refused at run"
        raise
    return "ran"


def finite(observations: dict, rewards: dict, when: str) -> None:
    for agent, obs in observations.items():
        assert np.all(np.isfinite(obs)), f"{when}: non-finite observation of {agent}"
    for agent, reward in rewards.items():
        assert np.isfinite(reward), f"{when}: non-finite reward of {agent}: {reward!r}"


def fuzz_settings(examples: int) -> settings:
    return settings(max_examples=examples, deadline=None, derandomize=True, database=None, print_blob=True,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                           HealthCheck.filter_too_much])


@pytest.fixture(scope="module", autouse=True)
def warm_kernels():
    """Every observation mode once before the examples, so that loading the kernels is not timed."""
    for mode in OBS_MODES:
        env = uav_pursuit_env.parallel_env(obs_mode=mode)
        env.reset(seed=0)
        env.step({a: np.zeros(env.action_space(a).shape) for a in env.agents})


@fuzz_settings(500)
@given(example=examples())
def test_every_parameter_is_refused_at_construction_or_runs(example):
    run(example)


@pytest.mark.slow
@fuzz_settings(5000)
@given(example=examples())
def test_every_parameter_is_refused_at_construction_or_runs_thoroughly(example):
    run(example)


def spin() -> None:
    while True:
        pass


@pytest.mark.parametrize("seconds, body, error", [(0.2, spin, Hang), (30.0, lambda: np.ones(MEMORY), MemoryError)],
                         ids=["hang", "allocation"])
def test_the_bounds_catch_a_hang_and_an_allocation(seconds, body, error):
    with pytest.raises(error):
        with bounded(seconds):
            body()
