"""Bad inputs: every public constructor and step argument given a wrong type, shape, NaN/inf, a
zero or negative period or an out-of-range probability raises a ValueError/TypeError whose
message names the argument -- and a rejected step leaves the episode exactly as it was. Finite
values beyond physical sense are refused at construction with the bound named, and a message
about a NaN or an infinity says "non-finite"."""

from __future__ import annotations

import copy
import json
import math

import numpy as np
import pytest

import uav_pursuit_env
from uav_pursuit_env.sim import topology as topo
from uav_pursuit_env.sim.dynamics import VehicleModel
from uav_pursuit_env.scenarios import ActionLimits, FaultConfig, InitialConditions, LinkFaults, NoiseConfig, RandomTarget, RewardConfig, SensorFaults
from uav_pursuit_env.control.config import ControllerConfig
from uav_pursuit_env.sim.targets.evasive import EvasiveTarget
from uav_pursuit_env.sim.targets.singer import SingerTarget
from uav_pursuit_env.estimation.filter_bank import NavigationFilters
from uav_pursuit_env.control.scripted import ScriptedPolicy
from uav_pursuit_env.scenarios import make_scenario
from uav_pursuit_env.world import PursuitWorld

NAN, INF = float("nan"), float("inf")
ERRORS = (ValueError, TypeError)

#: Scenario field -> bad values (through make_scenario overrides, i.e. dataclasses.replace).
SCENARIO_FIELDS = {
    "dt": [0.0, -0.05, NAN, INF, "0.05", True],
    "max_steps": [0, -1, 2.5, "10", True],
    "message_dim": [-1, 1.5, True],
    "collision_radius": [0.0, -1.0, NAN, "x"],
    "ground_altitude": [NAN, INF, "x"],
    "residual_scale": [0.0, NAN, "x"],
    "residual": ["yes"],
    "obs_mode": ["psychic", 3],
    "seeker": ["eye", None],
    "seeker_site": [(1.0, 2.0), (NAN, 0.0, 0.0), "abc"],
    "offsets": [((0.0, 0.0),) * 3, ((NAN, 0.0, 0.0),) * 3, "abc"],
    "topology": ["ring", topo.chain(4)],
    "noise": ["white"],
    "reward": [3],
    "action_limits": [None],
    "controller": [{}],
    "target_program": [3],
    "faults": ["lossy", LinkFaults()],
    "name": [3],
}


@pytest.mark.parametrize("field, value", [(f, v) for f, values in SCENARIO_FIELDS.items() for v in values],
                         ids=lambda x: repr(x)[:24])
def test_bad_scenario_fields_raise_naming_the_field(field, value):
    with pytest.raises(ERRORS, match=field if field != "topology" else "topology|agents"):
        make_scenario("cooperative", **{field: value})


#: (constructor, kwargs, the name the message must mention)
CONSTRUCTORS = [
    *[(LinkFaults, {"loss": v}, "loss") for v in (-0.1, 1.1, NAN, "0.2", True, None)],
    *[(LinkFaults, {"burst_start": v}, "burst_start") for v in (2.0, -1.0)],
    (LinkFaults, {"burst_end": 0.0}, "burst_end"),
    (LinkFaults, {"burst_loss": -1.0}, "burst_loss"),
    *[(LinkFaults, {"delay": v}, "delay") for v in (-1, 1.5, "2", True)],
    *[(LinkFaults, {"comm_range": v}, "comm_range") for v in (0.0, -5.0, NAN, INF, "x")],
    *[(LinkFaults, {"radio_failures": v}, "radio_failures") for v in (((0, -1.0),), ((0, NAN),), (("a", 1.0),), (1,), ((-1, 0.0),))],
    (LinkFaults, {"radio_failure_probability": 1.5}, "radio_failure_probability"),
    *[(LinkFaults, {"max_age": v}, "max_age") for v in (0.0, NAN, None, -1.0)],
    *[(SensorFaults, {"dropout": v}, "dropout") for v in (1.5, -0.1, NAN, "x")],
    *[(SensorFaults, {"field_of_view": v}, "field_of_view") for v in (0.0, 4.0, NAN, "x")],
    *[(SensorFaults, {"max_range": v}, "max_range") for v in (0.0, -1.0, INF)],
    (SensorFaults, {"outlier": -0.1}, "outlier"),
    *[(SensorFaults, {"outlier_scale": v}, "outlier_scale") for v in (0.0, NAN, None)],
    *[(SensorFaults, {"bias": v}, "bias") for v in ((1.0, 2.0), (NAN, 0.0, 0.0), "abc", None)],
    (SensorFaults, {"gps_outage_start": 2.0}, "gps_outage_start"),
    (SensorFaults, {"gps_outage_end": 0.0}, "gps_outage_end"),
    (FaultConfig, {"links": "x"}, "links"),
    (FaultConfig, {"sensors": LinkFaults()}, "sensors"),
    (NoiseConfig, {"seeker": "pink"}, "seeker"),
    (NoiseConfig, {"seeker_variance": (-1.0, 1.0, 1.0)}, "seeker_variance"),
    (NoiseConfig, {"seeker_variance": (NAN, 1.0, 1.0)}, "seeker_variance"),
    (NoiseConfig, {"gps_bandwidth": (0.0,) * 6}, "gps_bandwidth"),
    (NoiseConfig, {"process_variance": "abc"}, "process_variance"),
    (RewardConfig, {"reference": "x"}, "reference"),
    (RewardConfig, {"distance_scale": 0.0}, "distance_scale"),
    (RewardConfig, {"team_weight": 2.0}, "team_weight"),
    (RewardConfig, {"distance_weight": "a"}, "distance_weight"),
    (RewardConfig, {"effort_weight": NAN}, "effort_weight"),
    (RewardConfig, {"terminal_charge": "yes"}, "terminal_charge"),
    (ActionLimits, {"speed": (10.0, 5.0)}, "speed"),
    (ActionLimits, {"speed": "ab"}, "speed"),
    (ActionLimits, {"gamma": 2.0}, "gamma"),
    (ActionLimits, {"course_change": 0.0}, "course_change"),
    (ActionLimits, {"course_change": float(np.pi)}, "course_change"),
    (ActionLimits, {"a_h": NAN}, "a_h"),
    (ControllerConfig, {"alpha": (0.0, 1.0, 1.0)}, "alpha"),
    (ControllerConfig, {"lam": (NAN, 1.0, 1.0)}, "lam"),
    (ControllerConfig, {"feedforward": "x"}, "feedforward"),
    (ControllerConfig, {"epsilon": 0.0}, "epsilon"),
    (ControllerConfig, {"literal_bias": "no"}, "literal_bias"),
    *[(ControllerConfig, {"closing_speed": v}, "closing_speed") for v in (0.0, -1.0, NAN, "x")],
    (InitialConditions, {"target": (0.0,) * 5, "chasers": ((0.0,) * 6,)}, "target"),
    (InitialConditions, {"target": (0.0,) * 6, "chasers": ((0.0,) * 5,) * 3}, "chasers"),
    (InitialConditions, {"target": (0.0,) * 6, "chasers": "abc"}, "chasers"),
    (InitialConditions, {"target": (0.0,) * 6, "chasers": ((0.0,) * 6,), "position_spread": -1.0}, "position_spread"),
    (InitialConditions, {"target": (0.0,) * 6, "chasers": ((0.0,) * 6,), "chi_spread": NAN}, "chi_spread"),
    (RandomTarget, {"segment": 0.0}, "segment"),
    (RandomTarget, {"speed_range": (0.0, 5.0)}, "speed_range"),
    (RandomTarget, {"max_a_h": -1.0}, "max_a_h"),
    *[(EvasiveTarget, {name: v}, name) for name in ("dash_speed", "threat_range", "max_a_h", "turn_gain")
      for v in (0.0, -1.0, NAN, "x")],
    (EvasiveTarget, {"climb_limit": 2.0}, "climb_limit"),
    *[(EvasiveTarget, {"floor_altitude": v}, "floor_altitude") for v in (INF, "x")],
    *[(SingerTarget, {"tau": v}, "tau") for v in (0.0, -1.0, NAN, "5")],
    *[(SingerTarget, {"sigma": v}, "sigma") for v in ((1.0, 2.0), (-1.0, 1.0, 1.0), (NAN, 1.0, 1.0))],
    (SingerTarget, {"speed": 0.0}, "speed"),
]


@pytest.mark.parametrize("factory, kwargs, name", CONSTRUCTORS, ids=lambda x: repr(x)[:30])
def test_bad_config_arguments_raise_naming_the_argument(factory, kwargs, name):
    with pytest.raises(ERRORS, match=name):
        factory(**kwargs)


def test_scenario_level_fault_checks():
    with pytest.raises(ValueError, match="radio_failures names agents \\[5\\]"):
        make_scenario("cooperative", faults=FaultConfig(links=LinkFaults(radio_failures=((5, 1.0),))))
    with pytest.raises(ValueError, match="faults.sensors needs obs_mode"):
        make_scenario("cooperative", obs_mode="truth", faults=FaultConfig(sensors=SensorFaults()))
    with pytest.raises(ValueError, match="field_of_view needs an onboard seeker"):
        make_scenario("cooperative", seeker="ground", faults=FaultConfig(sensors=SensorFaults(field_of_view=1.0)))


SCENARIO = make_scenario("cooperative")
OTHER_CALLS = [
    (lambda: PursuitWorld("cooperative"), "scenario"),
    *[(lambda v=v: PursuitWorld(SCENARIO, v), "batch_size") for v in (0, -1, 1.5, True, "2")],
    (lambda: uav_pursuit_env.parallel_env(render_mode="x"), "render_mode"),
    (lambda: uav_pursuit_env.parallel_env(max_cycles=5, max_steps=6), "max_cycles"),
    (lambda: uav_pursuit_env.parallel_env(max_cycles=0), "max_steps"),
    (lambda: uav_pursuit_env.parallel_env(faults=FaultConfig(links=LinkFaults(loss=2.0))), "loss"),
    (lambda: ScriptedPolicy(42), "Scenario"),
    *[(lambda v=v: ScriptedPolicy(SCENARIO, outlier_gate=v), "outlier_gate") for v in (1.5, 0.0, "always", True)],
    *[(lambda v=v: ScriptedPolicy(SCENARIO, collision_avoidance=v), "collision_avoidance") for v in (0.0, -1.0, NAN, "x")],
    (lambda: ScriptedPolicy(SCENARIO, avoidance_gain=0.0), "avoidance_gain"),
    (lambda: ScriptedPolicy(SCENARIO, known_target_input="yes"), "known_target_input"),
    (lambda: ScriptedPolicy(SCENARIO, target_prior=((1.0, 2.0), (3.0,))), "target_prior"),
    (lambda: ScriptedPolicy(SCENARIO, own_prior=(np.zeros((3, 6)), np.full((6, 6), NAN))), "own_prior"),
    (lambda: NavigationFilters("cooperative", (1, 3)), "scenario"),
    *[(lambda v=v: NavigationFilters(SCENARIO, v), "batch_shape") for v in ((2,), (2, 5), (0, 3), 3, (1.5, 3))],
    (lambda: NavigationFilters(SCENARIO, (1, 3), outlier_gate=1.0), "outlier_gate"),
    (lambda: NavigationFilters(SCENARIO, (1, 3), max_rejections=0), "max_rejections"),
    (lambda: NavigationFilters(SCENARIO, (1, 3), target_filter="ukf"), "target_filter"),
    (lambda: NavigationFilters(SCENARIO, (1, 3), known_target_input=True), "known_target_input"),
    (lambda: ScriptedPolicy(SCENARIO, target_filter="ukf"), "target_filter"),
    # inconsistent noise: the filters of measurement and estimate modes cannot use a zero variance
    (lambda: PursuitWorld(SCENARIO.replace(obs_mode="estimate", noise=NoiseConfig(seeker_variance=(1.0, 0.0, 1e-4)))),
     "noise.seeker_variance"),
    (lambda: PursuitWorld(SCENARIO.replace(obs_mode="estimate", noise=NoiseConfig(gps_variance=(0.0,) * 6))),
     "noise.gps_variance"),
]


@pytest.mark.parametrize("call, name", OTHER_CALLS, ids=lambda x: getattr(x, "__name__", repr(x))[:20])
def test_bad_world_env_policy_and_filter_arguments(call, name):
    with pytest.raises(ERRORS, match=name):
        call()


FAULTY = FaultConfig(links=LinkFaults(loss=0.3, burst_start=0.05, burst_end=0.3, delay=2),
                     sensors=SensorFaults(dropout=0.2, outlier=0.1, gps_outage_start=0.05))


def snapshot(world: PursuitWorld) -> dict:
    """Everything a step could change, copied: truth, clocks, buffers, fault processes, filters, generator."""
    state = {k: copy.deepcopy(v) for k, v in vars(world).items() if isinstance(v, np.ndarray)}
    for part in ("links", "sensor_faults", "filters"):
        obj = getattr(world, part)
        if obj is not None:
            state[part] = {k: copy.deepcopy(v) for k, v in vars(obj).items() if isinstance(v, (np.ndarray, int))}
            if part == "filters":
                state[part].update(own=(obj.own.state.copy(), obj.own.covariance.copy()),
                                   target=(obj.target.state.copy(), obj.target.covariance.copy()))
    state["draws"] = json.dumps([world.episode_seeds.drawn, world.episode_seeds.episode.tolist()])
    return state


def assert_same(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for key in a:
        if isinstance(a[key], dict):
            assert_same(a[key], b[key])
        elif isinstance(a[key], tuple):
            for x, y in zip(a[key], b[key]):
                np.testing.assert_array_equal(x, y)
        else:
            np.testing.assert_array_equal(a[key], b[key], err_msg=key)


@pytest.mark.parametrize("mode", ["measurement", "estimate"])
def test_rejected_world_steps_leave_a_faulty_episode_unchanged(mode):
    world = PursuitWorld(make_scenario("cooperative", obs_mode=mode, faults=FAULTY), 2)
    world.seed(0)
    world.reset()
    for _ in range(5):
        world.step(np.zeros((2, 3, world.action_dim)))
    before = snapshot(world)
    good = np.zeros((2, 3, world.action_dim))
    nan, inf = good.copy(), good.copy()
    nan[1, 2, 0] = NAN
    inf[0, 0, -1] = -INF
    bad_actions = [nan, inf, good[:, :2], good[None], good.astype(str), "go", None, [[0.0], [0.0, 0.0]],
                   np.array([[[object()] * world.action_dim] * 3] * 2)]
    for bad in bad_actions:
        with pytest.raises(ERRORS, match="actions"):
            world.step(bad)
        assert_same(before, snapshot(world))
    for bad_mask in (np.ones(3, bool), np.array(["a", "b"]), np.ones((2, 1), bool)):
        with pytest.raises(ValueError, match="mask"):
            world.reset(bad_mask)
        assert_same(before, snapshot(world))
    for bad_seed, kind in (("a", TypeError), (-1, ValueError), (1.5, TypeError)):
        with pytest.raises(kind, match="seed"):
            world.seed(bad_seed)
    assert_same(before, snapshot(world))
    obs, *_ = world.step(good)  # still usable: the valid step advances the episode
    assert np.all(world.steps == before["steps"] + 1) and np.all(np.isfinite(obs))


def test_rejected_env_steps_leave_a_faulty_episode_unchanged():
    env = uav_pursuit_env.parallel_env(faults=FAULTY)
    env.reset(seed=3)
    dim = env.action_space("chaser_0").shape[0]
    good = {a: np.zeros(dim) for a in env.agents}
    env.step(good)
    before = snapshot(env.world)
    for bad in ({**good, "chaser_1": np.full(dim, NAN)}, {**good, "chaser_0": np.zeros(dim + 1)},
                {**good, "chaser_2": "fly"}, {"chaser_0": good["chaser_0"]}, [np.zeros(dim)] * 3):
        with pytest.raises(ERRORS):
            env.step(bad)
        assert_same(before, snapshot(env.world))
    with pytest.raises(TypeError, match="seed"):
        env.reset(seed="x")
    obs, rewards, *_ = env.step(good)
    assert env.world.steps[0] == before["steps"][0] + 1 and all(np.isfinite(list(rewards.values())))


def test_policy_rejects_bad_observations():
    policy = ScriptedPolicy(make_scenario("cooperative", faults=FAULTY))
    D = policy.layout.size
    with pytest.raises(ValueError, match="obs must have shape"):
        policy.act_batch(np.zeros((1, 3, D - 1)))
    bad = np.zeros((1, 3, D))
    bad[0, 1, 5] = NAN
    with pytest.raises(ValueError, match="obs must be finite"):
        policy.act_batch(bad)
    with pytest.raises(ValueError, match="missing"):
        policy.act({"chaser_0": np.zeros(D)})


# ---------------------------------------------------------------------------------------------
# huge finite config values
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("build, message", [
    (lambda: make_scenario("cooperative", max_steps=10**18), "max_steps must be at most 1,000,000"),
    (lambda: make_scenario("cooperative", message_dim=2**40), "message_dim must be at most 256"),
    (lambda: make_scenario("cooperative", dt=1e300), r"dt must lie in \[0.001, 1\] s"),
    (lambda: make_scenario("cooperative", dt=1e-300), r"dt must lie in \[0.001, 1\] s"),
    (lambda: make_scenario("cooperative", reward=RewardConfig(distance_scale=1e-320)),
     r"the reward is non-finite.*up to 1e\+07 m"),
    (lambda: make_scenario("cooperative", action_limits=ActionLimits(speed=(4.0, 1e200))), "must be at most 1000 m/s"),
    (lambda: LinkFaults(delay=10**12), "delay must be at most 200 control periods"),
    (lambda: InitialConditions((1e300, 0.0, 0.0, 10.0, 0.0, 0.0), ((0.0,) * 6,)), "within 1e\\+06 m of the origin"),
    (lambda: InitialConditions((0.0,) * 6, ((0.0, 0.0, 0.0, 1e200, 0.0, 0.0),)), "initial speeds .* at most 1000 m/s"),
], ids=["max_steps", "message_dim", "dt_huge", "dt_tiny", "distance_scale", "speed", "link_delay", "position",
        "initial_speed"])
def test_config_values_beyond_physical_sense_are_refused_at_construction(build, message):
    with pytest.raises(ValueError, match=message):
        build()


def test_the_bounds_leave_every_preset_alone():
    from uav_pursuit_env.scenarios import PRESETS

    for name in PRESETS:
        make_scenario(name)


# ---------------------------------------------------------------------------------------------
# offsets containing NaN (every non-finite value's message says "non-finite")
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("overrides, message", [
    ({"offsets": ((np.nan, 0.0, 0.0),) * 3}, r"offsets must be a finite \(3, 3\) array, got non-finite entries at \[\(0, 0\), \(1, 0\), \(2, 0\)\]"),
    ({"seeker_site": (np.inf, 0.0, 0.0)}, "seeker_site must be 3 finite numbers, got non-finite"),
    ({"dt": np.nan}, "dt must be a finite positive number of seconds, got non-finite nan"),
    ({"collision_radius": np.inf}, "collision_radius must be None or a finite positive number, got non-finite inf"),
    ({"ground_altitude": np.nan}, "ground_altitude must be None or finite, got non-finite nan"),
])
def test_non_finite_config_values_are_named_non_finite(overrides, message):
    with pytest.raises(ValueError, match=message):
        make_scenario("cooperative", **overrides)


@pytest.mark.parametrize("factory, kwargs", [
    (LinkFaults, {"comm_range": INF}), (LinkFaults, {"loss": NAN}), (LinkFaults, {"radio_failures": ((0, NAN),)}),
    (InitialConditions, {"target": (0.0,) * 6, "chasers": ((0.0, 0.0, NAN, 0.0, 0.0, 0.0),)}),
    (InitialConditions, {"target": (0.0,) * 6, "chasers": ((0.0,) * 6,), "speed_spread": INF}),
], ids=repr)
def test_non_finite_constructor_values_are_named_non_finite(factory, kwargs):
    with pytest.raises(ValueError, match="non-finite"):
        factory(**kwargs)


# ---------------------------------------------------------------------------------------------
# every user-settable parameter: bounds, types and the checks of user code (tests/test_fuzz.py
# draws them at random; these are the cases that broke reset or step, or raised raw text)
# ---------------------------------------------------------------------------------------------
LINKED = FaultConfig(links=LinkFaults(delay=200))


@pytest.mark.parametrize("build, message", [
    (lambda: RandomTarget(segment=1e-12), r"RandomTarget.segment must lie in \[0.001, inf\]"),
    (lambda: make_scenario("cooperative", target_program=RandomTarget(segment=1e-3), max_steps=10**6, dt=1.0),
     r"needs about [0-9,]+ MiB, more than the 1,024 MiB an episode may take: target_program state \(RandomTarget"),
    (lambda: RandomTarget(speed_range=(9.0, 1e300)), r"speed_range .* <= 1000 m/s"),
    (lambda: EvasiveTarget(dash_speed=1e300), r"EvasiveTarget.dash_speed must lie in \(0, 1000\]"),
    (lambda: SingerTarget(speed=1e300), r"SingerTarget.speed must lie in \(0, 1000\]"),
    (lambda: RandomTarget(max_a_h=1e300), r"RandomTarget.max_a_h must lie in \[0, 1000\]"),
    (lambda: uav_pursuit_env.sim.targets.ConstantInput((1e300, 0.0, 0.0)), "speed commands must be at most 1000 m/s"),
    (lambda: VehicleModel(gains=(1e6, 10.0, 10.0)), r"gains must be .* at most 1000 1/s"),
    (lambda: VehicleModel(gains=(1e300,) * 3), r"gains must be .* at most 1000 1/s"),
    (lambda: VehicleModel(substeps=10**9), r"substeps must lie in \[1, 1000\]"),
    (lambda: VehicleModel(speed_limits=(1e300, INF)), r"v_min must lie in \(0, 1000\]"),
    (lambda: make_scenario("cooperative", chaser=VehicleModel("acceleration", gains=(200.0,) * 3, substeps=1)),
     r"chaser.gains\[0\] \* dt / chaser.substeps must be at most 2.785"),
    (lambda: make_scenario("cooperative", n_chasers=10**9), "n_chasers must be at most 256"),
    (lambda: make_scenario("cooperative", n_chasers=1000), "n_chasers must be at most 256"),
    (lambda: make_scenario("cooperative", n_chasers=250, message_dim=256, faults=LINKED),
     r"needs about [0-9,]+ MiB, .*observations \(n_chasers 250, message_dim 256\)"),
    (lambda: make_scenario("cooperative", offsets=((1e300, 0.0, 0.0),) * 3), "offsets must lie within 1e\\+06 m"),
    (lambda: make_scenario("cooperative", seeker_site=(1e300, 0.0, 0.0)), "seeker_site must lie within 1e\\+06 m"),
    (lambda: LinkFaults(comm_range=1e300), r"comm_range must be None or a finite positive number and at most 1e\+07"),
    (lambda: EvasiveTarget(threat_range=1e300), r"threat_range must lie in \(0, 1e\+07\]"),
    (lambda: NoiseConfig(process_variance=(1e300, 0.0, 0.0)), r"process_variance must be at most \(1000000.0, 9.8"),
    (lambda: NoiseConfig(gps_variance=(1e300,) + (1.0,) * 5), r"gps_variance must be at most \(1000000000000.0"),
    (lambda: NoiseConfig(seeker_variance=(1.0, 1e-4, 1e16)), r"seeker_variance must be at most"),
    (lambda: SensorFaults(seeker_latency=10**9), "seeker_latency must be at most 200 control periods"),
    (lambda: make_scenario("cooperative", obs_mode="estimate", target_program=SingerTarget(tau=0.01)),
     "dt / time constant must be at most 2.785 in estimate mode"),
    (lambda: make_scenario("cooperative", obs_mode="estimate", dt=0.5,
                           target=VehicleModel("acceleration", gains=(100.0, 1.0, 1.0), substeps=100)),
     r"target.gains\[0\] \* dt must be at most 2.785 in estimate mode"),
    (lambda: uav_pursuit_env.sim.targets.WeaveTarget(period=5e-324), r"WeaveTarget.period must lie in \[0.001, inf\]"),
    (lambda: EvasiveTarget(turn_gain=5e-324), r"EvasiveTarget.turn_gain must lie in \[1e-06, 1000\]"),
    (lambda: uav_pursuit_env.sim.targets.circle(1000.0, 1e-300), "circle: the turn's acceleration"),
], ids=lambda x: repr(x)[:24] if isinstance(x, str) else None)
def test_every_value_beyond_its_bound_is_refused_at_construction_naming_the_bound(build, message):
    with pytest.raises(ValueError, match=message):
        build()


@pytest.mark.parametrize("build, name, error", [
    (lambda: VehicleModel(gains="abc"), "gains", TypeError),
    (lambda: VehicleModel(speed_limits=None), "speed_limits", TypeError),
    (lambda: VehicleModel(speed_limits=(74.2,)), "speed_limits", ValueError),
    (lambda: VehicleModel(gamma_limit="x"), "gamma_limit", TypeError),
    (lambda: VehicleModel(command_low=(NAN, 0.0, 0.0)), "command_low must be .* non-finite", ValueError),
    (lambda: VehicleModel(command_low=(5.0, 0.0, 0.0), command_high=(1.0, 1.0, 1.0)), "command_low must not exceed",
     ValueError),
    (lambda: VehicleModel(substeps=2.5), "substeps", TypeError),
    (lambda: SingerTarget(sigma="abc"), "SingerTarget.sigma", TypeError),
    (lambda: LinkFaults(radio_failures=None), "radio_failures", TypeError),
    (lambda: uav_pursuit_env.sim.targets.AutopilotHold("fast", 0.0, 0.0), "AutopilotHold.speed", TypeError),
    (lambda: uav_pursuit_env.sim.targets.AutopilotHold(10.0, NAN, 0.0), "AutopilotHold.gamma .* non-finite",
     ValueError),
    (lambda: uav_pursuit_env.sim.targets.PiecewiseConstant(((12.0, 0.0, 0.0),), gamma_soft_limit="abc"),
     "PiecewiseConstant.gamma_soft_limit", TypeError),
    (lambda: uav_pursuit_env.sim.targets.circle("abc", 10.0), "circle: speed", TypeError),
    (lambda: uav_pursuit_env.sim.targets.random_maneuver(seed=2.5), "random_maneuver: seed", TypeError),
    (lambda: uav_pursuit_env.sim.targets.random_maneuver(seed=0, segment=1e-3, horizon=1e9),
     "random_maneuver: horizon / segment must be at most 1,000,000 segments", ValueError),
    (lambda: NoiseConfig(range_coefficients=(0.0, 1.0, 0.0024, 1e-5, 1e-5)), "range_coefficients", ValueError),
    (lambda: make_scenario("cooperative", target_program=RandomTarget), "class RandomTarget itself", TypeError),
    (lambda: make_scenario("thesis_3_1_case2", target_program="evasive"), "target_program EvasiveTarget commands",
     ValueError),
    (lambda: RewardConfig(team_weight=NAN), "team_weight must be finite, got non-finite", ValueError),
    (lambda: ActionLimits(a_h=NAN), "a_h must be finite, got non-finite", ValueError),
], ids=lambda x: x if isinstance(x, str) else None)
def test_wrong_types_and_non_finite_values_name_the_parameter(build, name, error):
    with pytest.raises(error, match=name):
        build()


def test_negative_zero_is_zero():
    env = uav_pursuit_env.parallel_env(target_program=RandomTarget(max_a_v=-0.0))
    assert math.copysign(1.0, env.scenario.target_program.max_a_v) == 1.0
    env.reset(seed=0)
    _, rewards, *_ = env.step({a: np.zeros(env.action_space(a).shape) for a in env.agents})
    assert all(np.isfinite(list(rewards.values())))


@pytest.mark.parametrize("bad, message", [
    (np.array([NAN, 0.0, 0.0]), "returned non-finite commands"),
    (np.array([1e300, 0.0, 0.0]), "returned a speed command of 1e\\+300 m/s"),
    ("fly", "must return real commands"),
    (np.zeros(2), r"must return commands of shape \(1, 3\)"),
], ids=["nan", "fast", "str", "shape"])
def test_a_callable_programs_commands_are_checked_at_every_call(bad, message):
    def program(t, state):  # a good command at the start, a bad one after the first period
        good = np.broadcast_to([12.0, 0.0, 0.0], np.shape(state)[:-1] + (3,))
        return bad if np.max(t) > 0.0 else good

    env = uav_pursuit_env.parallel_env(target_program=program, obs_mode="truth")
    env.reset(seed=0)
    with pytest.raises((ValueError, TypeError), match="target_program <function .*program.* " + message):
        env.step({a: np.zeros(env.action_space(a).shape) for a in env.agents})
