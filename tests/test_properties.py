"""Property tests (hypothesis): random valid scenarios, topologies, fault settings and seeds run
2000 steps without corrupting an episode.

Every step: observations finite and inside their space, rewards finite, diagnostics finite (the
NaN-by-design target errors exactly where no target estimate exists), angles wrapped (vehicles,
seeker readings, filter states), delivered links a subset of the graph in force; every 25 steps
and at the end: every running filter's covariance symmetric positive definite. Under the scripted
policy no filter may need a covariance repair (ground seeker sites are drawn away from the
target's start: right below it the thesis's EKFs can diverge at the azimuth singularity of
Eq. 2.9). Under random actions repairs are allowed (and the covariances must still be positive
definite after them): a saturated course action (a course change of exactly +-pi) leaves the turn
direction to the sign of a rounding-level difference, which the env-run own EKF, whose course
estimate differs from the truth, often gets wrong -- a known limit of the action mapping. Examples are bounded and derandomised (CI must not flake); episodes
are short so that 2000 steps cross many resets.
"""

from __future__ import annotations

import numpy as np

from uav_pursuit_env.sim.target_estimate import ESTIMATE_MESSAGE_DIM
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

import uav_pursuit_env
from uav_pursuit_env.sim import topology as topo
from uav_pursuit_env.scenarios import FaultConfig, LinkFaults, NoiseConfig, SensorFaults
from uav_pursuit_env.sim.state import CHI, GAMMA
from uav_pursuit_env.sim.targets.evasive import EvasiveTarget
from uav_pursuit_env.sim.targets.singer import SingerTarget
from uav_pursuit_env.sim.observations import OBS_BOUND
from uav_pursuit_env.control.scripted import ScriptedPolicy
from uav_pursuit_env.scenarios import make_scenario, ring_offsets
from uav_pursuit_env.world import PursuitWorld

STEPS = 2000
# no shrinking: one example is 2000 steps, and the printed falsifying example reproduces as it is
def property_settings(examples: int) -> settings:
    return settings(max_examples=examples, deadline=None, derandomize=True, database=None,
                    phases=[Phase.explicit, Phase.generate], print_blob=True,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

probability = st.floats(0.0, 1.0)


@st.composite
def topologies(draw, n: int):
    """A fixed random graph reachable from agent 0, or a switching schedule whose members may each
    leave agents unreachable while their union reaches everyone."""
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    if n == 1 or draw(st.booleans()):
        return topo.random_connected(n, rng, p=draw(st.floats(0.0, 1.0)))
    k = draw(st.integers(2, 3))
    union = topo.random_connected(n, rng, p=0.3).adjacency
    owner = rng.integers(k, size=union.shape)  # each link of the union goes to one member
    members = [topo.Topology(np.where(owner == m, union, 0.0), np.eye(n)[0], require_reachable=False) for m in range(k)]
    dwell = draw(st.floats(0.2, 3.0))
    return topo.SwitchingTopology(members, [m * dwell for m in range(k)], cyclic=True, period=k * dwell)


@st.composite
def link_faults(draw, n: int):
    failures = tuple((a, draw(st.floats(0.0, 20.0))) for a in range(n) if draw(st.booleans()) and draw(st.booleans()))
    return LinkFaults(
        loss=draw(probability), burst_start=draw(st.sampled_from([0.0, 0.01, 0.2])), burst_end=draw(st.floats(0.01, 1.0)),
        burst_loss=draw(probability), delay=draw(st.integers(0, 6)),
        comm_range=draw(st.none() | st.floats(5.0, 200.0)), radio_failures=failures,
        radio_failure_probability=draw(st.sampled_from([0.0, 0.5])), max_age=draw(st.floats(0.05, 3.0)),
    )


@st.composite
def sensor_faults(draw, onboard: bool):
    return SensorFaults(
        dropout=draw(probability), field_of_view=draw(st.none() | st.floats(0.1, np.pi)) if onboard else None,
        max_range=draw(st.none() | st.floats(5.0, 200.0)), outlier=draw(st.floats(0.0, 0.3)),
        outlier_scale=draw(st.floats(1.0, 100.0)),
        bias=(draw(st.floats(-5.0, 5.0)), draw(st.floats(-0.05, 0.05)), draw(st.floats(-0.05, 0.05))),
        gps_outage_start=draw(st.floats(0.0, 0.2)), gps_outage_end=draw(st.floats(0.01, 1.0)),
    )


@st.composite
def scenarios(draw):
    n = draw(st.integers(1, 4))
    mode = draw(st.sampled_from(["truth", "measurement", "estimate"]))
    seeker = draw(st.sampled_from(["onboard", "ground"]))
    links = draw(st.none() | link_faults(n)) if n > 1 else None
    sensors = None if mode == "truth" else draw(st.none() | sensor_faults(seeker == "onboard"))
    program = draw(st.sampled_from(["random", "evasive", "singer"]))
    program = {"random": make_scenario("cooperative").target_program, "evasive": EvasiveTarget(),
               "singer": SingerTarget(sigma=(draw(st.floats(0, 3)), draw(st.floats(0, 3)), draw(st.floats(0, 1))))}[program]
    noise = NoiseConfig(seeker=draw(st.sampled_from(["white", "colored", "range"])),
                        gps=draw(st.sampled_from(["white", "colored"])),
                        process_variance=draw(st.sampled_from([(0.0, 0.0, 0.0), (0.05, 1e-4, 1e-4)])))
    # a ground site away from the target's start: right below it the azimuth of Eq. 2.9 is
    # singular and the thesis's EKFs may diverge (then repaired, but that is not a fault model)
    bearing, distance = draw(st.floats(-np.pi, np.pi)), draw(st.floats(80.0, 300.0))
    return make_scenario(
        "cooperative", n_chasers=n, topology=draw(topologies(n)), obs_mode=mode, seeker=seeker, noise=noise,
        seeker_site=(distance * np.cos(bearing), distance * np.sin(bearing), 0.0),
        offsets=ring_offsets(n, draw(st.floats(0.0, 30.0))), target_program=program,
        max_steps=draw(st.integers(20, 400)), message_dim=ESTIMATE_MESSAGE_DIM,
        faults=None if links is None and sensors is None else FaultConfig(links=links, sensors=sensors),
    )


def assert_wrapped(states: np.ndarray, gamma_bound: float, what: str) -> None:
    chi, gamma = states[..., CHI], states[..., GAMMA]
    assert np.all((chi > -np.pi) & (chi <= np.pi)), f"{what}: course not wrapped"
    assert np.all(np.abs(gamma) <= gamma_bound + 1e-12), f"{what}: flight path out of range"


def running_filters(world: PursuitWorld, policy: ScriptedPolicy | None):
    return [f for f in (world.filters, getattr(policy, "_filters", None)) if f is not None]


def assert_filters_healthy(filters, repairs_allowed: bool) -> None:
    for f in filters:
        assert repairs_allowed or f.repairs == 0, "a filter needed a covariance repair"
        for P, live in ((f.own.covariance, np.ones(f.batch_shape, dtype=bool)), (f.target.covariance, f.target_started)):
            P = P[live]
            assert np.all(np.isfinite(P))
            np.testing.assert_allclose(P, np.swapaxes(P, -1, -2), rtol=0, atol=1e-9 * max(1.0, np.abs(P).max(initial=0)))
            assert np.all(np.linalg.eigvalsh(P) > 0), "covariance not positive definite"
        assert_wrapped(f.own.state[..., :6], np.pi / 2, "own filter")
        if f.target_filter == "literal":  # the Cartesian filter has no angles to wrap
            assert_wrapped(f.target.state[f.target_started][..., :6], np.pi / 2, "target filter")
        assert np.all(np.isfinite(f.target.state[f.target_started]))


def check_step(world, obs, rewards, info, filters) -> None:
    assert obs.dtype == np.float64 and np.all(np.isfinite(obs)) and np.all(np.abs(obs) <= OBS_BOUND)
    assert np.all(np.isfinite(rewards))
    for name, value in vars(info).items():
        if value is None:
            continue
        if name in ("target_error", "target_nees"):
            has_estimate = world.filters.target_started
            assert np.all(np.isfinite(value[has_estimate])) and np.all(np.isnan(value[~has_estimate]))
        else:
            assert np.all(np.isfinite(value)), name
    if info.delivered is not None:
        assert not np.any(info.delivered & ~(info.adjacency > 0))
    sc = world.scenario
    assert_wrapped(world.chasers, sc.chaser.gamma_limit, "chasers")
    assert_wrapped(world.target, sc.target.gamma_limit, "target")
    if sc.obs_mode != "truth":
        z = world.sensors.seeker
        assert np.all(np.abs(z[..., 1]) <= np.pi) and np.all(np.abs(z[..., 2]) <= np.pi / 2)
        assert np.all(np.isfinite(world.sensors.gps))


def run_property(scenario, seed: int, scripted: bool) -> None:
    world = PursuitWorld(scenario, 2)
    world.seed(seed)
    policy = ScriptedPolicy(scenario) if scripted else None
    rng = np.random.default_rng(seed)
    obs = world.reset()
    filters = running_filters(world, policy)
    resets = 0
    for k in range(STEPS):
        if policy is not None:
            actions = policy.act_batch(obs)
        else:
            actions = rng.uniform(-1.5, 1.5, (2, world.n, world.action_dim))
        obs, rewards, terminated, truncated, info = world.step(actions)
        check_step(world, obs, rewards, info, filters)
        if k % 25 == 0:
            assert_filters_healthy(filters, repairs_allowed=not scripted)
        done = terminated | truncated
        if np.any(done):
            resets += int(done.sum())
            obs = world.reset(done)
            assert np.all(np.isfinite(obs)) and np.all(obs[done, :, 14] == 0)
    assert_filters_healthy(filters, repairs_allowed=not scripted)
    assert resets >= 2 * (STEPS // scenario.max_steps)  # each episode ends at least every max_steps


@property_settings(5)
@given(scenario=scenarios(), seed=st.integers(0, 2**32 - 1))
def test_random_actions_never_corrupt_an_episode(scenario, seed):
    run_property(scenario, seed, scripted=False)


@property_settings(4)
@given(scenario=scenarios(), seed=st.integers(0, 2**32 - 1))
def test_scripted_policy_never_corrupts_an_episode(scenario, seed):
    run_property(scenario, seed, scripted=True)


@property_settings(4)
@given(scenario=scenarios(), seed=st.integers(0, 2**32 - 1))
def test_env_infos_stay_finite_and_observations_in_their_space(scenario, seed):
    env = uav_pursuit_env.parallel_env(scenario)
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    for _ in range(300):
        if not env.agents:
            obs, _ = env.reset()
        for a in env.agents:
            assert env.observation_space(a).contains(obs[a])
        obs, rewards, _, _, infos = env.step({a: rng.uniform(-1, 1, env.action_space(a).shape) for a in env.agents})
        for a, info in infos.items():
            assert np.isfinite(rewards[a])
            for key, value in info.items():
                assert np.all(np.isfinite(np.asarray(value, dtype=float))), key
