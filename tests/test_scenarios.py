"""Presets: the existing ones still resolve, and every thesis preset carries the printed values.

The numbers below are typed from thesis.txt (Sections 3.1-3.4, 4.2-4.3), not from the presets,
so a preset that drifts from the text fails here. Documented choices (ERRATA, silent text) are
checked as the choices the preset docstrings state.
"""

import dataclasses
import tracemalloc

import gymnasium
import numpy as np
import pytest

import uav_pursuit_env

from uav_pursuit_env.control.config import controller_for
from uav_pursuit_env.control import config as control_config
from uav_pursuit_env import scenarios
from uav_pursuit_env.scenarios import tasks
from uav_pursuit_env.scenarios import thesis
from uav_pursuit_env.sim import topology as topo
from uav_pursuit_env.control import scripted
from uav_pursuit_env.control.backstepping import zoh_bandwidth
from uav_pursuit_env.sim.dynamics import Model
from uav_pursuit_env.sim.target_estimate import ESTIMATE_MESSAGE_DIM, TRACK_DIM
from uav_pursuit_env.sim.targets.inputs import AutopilotHold, ConstantInput

DEG = np.pi / 180.0
THESIS_NAMES = [f.__name__ for f in thesis.THESIS_CASES]


def state(x, y, z, v, gamma_deg, chi_deg):
    return (x, y, z, v, gamma_deg * DEG, chi_deg * DEG)


def test_existing_presets_unchanged_and_thesis_presets_registered():
    assert scenarios.DEFAULT_SCENARIO == "cooperative"
    assert scenarios.make_scenario().name == "cooperative"
    assert scenarios.make_scenario("pursuit").n_chasers == 1
    assert scenarios.make_scenario("cooperative", n_chasers=4).n_chasers == 4
    assert len(tasks.ring_offsets(3, 15.0)) == 3
    assert len(THESIS_NAMES) == 15
    for name in THESIS_NAMES:
        assert name in scenarios.PRESETS
        sc = scenarios.make_scenario(name)
        assert sc.name == name and sc.description
        assert sc.dt == 0.05  # 20 Hz, Sections 3.2 and 4.3


def test_unknown_preset_names_the_choices():
    with pytest.raises(ValueError, match="thesis_3_1_case1"):
        scenarios.make_scenario("thesis_9_9")


@pytest.mark.parametrize("make, where", [
    (lambda **kw: scenarios.make_scenario("cooperative", **kw), "make_scenario"),
    (lambda **kw: scenarios.make_scenario("cooperative").replace(**kw), "Scenario.replace"),
    (lambda **kw: uav_pursuit_env.parallel_env("cooperative", **kw), "make_scenario"),
    (lambda **kw: gymnasium.make(uav_pursuit_env.GYM_ID, **kw), "make_scenario"),
])
def test_unknown_keywords_are_refused_in_pythons_own_words(make, where):
    """TorchRL's GymEnv passes ``frameskip`` and retries without it only on Python's wording."""
    with pytest.raises(TypeError, match=rf"^{where}\(\) got an unexpected keyword argument 'frameskip' "
                                        r"\(and 'bogus'\); accepted: .*'max_steps'"):
        make(frameskip=4, bogus=1)


def test_section_3_1_table_3_1_and_initial_states():
    target = state(100, 100, 100, 10, 8, 8)
    chaser = state(50, 50, 50, 8, 10, 10)
    c1 = scenarios.make_scenario("thesis_3_1_case1")
    np.testing.assert_allclose(c1.initial.target, target)
    np.testing.assert_allclose(c1.initial.chasers, [chaser])
    assert c1.chaser.model is Model.AUTOPILOT and c1.chaser.gains == (10.0, 10.0, 10.0)
    assert controller_for(c1).alpha == (1.0, 1.0, 1.0) and controller_for(c1).lam == (2.0, 2.0, 2.0)
    assert c1.target.model is Model.ACCELERATION and c1.target.gains[0] == 1.0  # ERRATA: c1r = 1
    np.testing.assert_allclose(c1.target_program(0.0, np.zeros(6)), [12.0, 0.2, 0.2])
    assert c1.obs_mode == "truth"

    c2 = scenarios.make_scenario("thesis_3_1_case2")
    assert c2.chaser.model is Model.ACCELERATION and c2.chaser.gains[0] == 10.0
    assert controller_for(c2).alpha == (2.0, 2.0, 2.0) and controller_for(c2).lam == (2.0, 2.0, 2.0)
    assert isinstance(c2.target_program, AutopilotHold) and c2.target.model is Model.AUTOPILOT
    np.testing.assert_allclose(c2.target_program(0.0, np.zeros(6)), [10.0, 0.0, 20 * DEG])
    np.testing.assert_allclose(c2.initial.target, target)


def test_section_3_1_trajectory_presets_are_straight_circle_helix():
    straight = scenarios.make_scenario("thesis_3_1_straight")
    circle = scenarios.make_scenario("thesis_3_1_circle")
    helix = scenarios.make_scenario("thesis_3_1_helix")
    np.testing.assert_allclose(straight.target_program(0.0, np.zeros(6)), [10.0, 0.0, 0.0])
    assert straight.initial.target[4] == 0.0  # constant altitude
    # level coordinated turn, radius 100 m at 10 m/s
    np.testing.assert_allclose(circle.target_program(0.0, np.zeros(6)), [10.0, 1.0, 0.0])
    u = helix.target_program(0.0, np.zeros(6))
    gamma = helix.initial.target[4]
    assert gamma == pytest.approx(5 * DEG) and u[2] == 0.0
    assert (10.0 * np.cos(gamma)) ** 2 / u[1] == pytest.approx(100.0)
    for sc in (straight, circle, helix):
        assert sc.chaser.gains == (10.0, 10.0, 10.0) and sc.initial.chasers[0] == pytest.approx(state(50, 50, 50, 8, 10, 10))


def test_section_3_2_parameters():
    sc = scenarios.make_scenario("thesis_3_2_white")
    np.testing.assert_allclose(sc.initial.target, state(100, 100, 100, 10, 12, 12))
    np.testing.assert_allclose(sc.initial.chasers, [state(50, 50, 50, 8, 10, 10)])
    assert sc.chaser.gains == (100.0, 100.0, 100.0)
    assert controller_for(sc).alpha == (1.0, 1.0, 1.0)
    # printed lambda = 50, applied as the ZOH-equivalent 50 * c_zoh / c (scenarios module docstring)
    assert control_config.THESIS_LAMBDA_PRINTED == 50.0
    np.testing.assert_allclose(controller_for(sc).lam, [50.0 * zoh_bandwidth(100.0, 0.05) / 100.0] * 3)
    assert controller_for(sc).lam[0] == pytest.approx(9.93, abs=0.01)
    assert sc.max_steps * sc.dt == pytest.approx(20.0)
    np.testing.assert_allclose(sc.target_program(0.0, np.zeros(6)), [12.0, 0.2, 0.2])
    # Tables 3.2 / 3.3 with sigma = 0.01 rad (ERRATA), Q = diag(1, (0.57 deg)^2, (0.57 deg)^2)
    np.testing.assert_allclose(sc.noise.seeker_variance, [1.0, 0.01**2, 0.01**2])
    np.testing.assert_allclose(sc.noise.gps_variance, [1, 1, 1, 1, 0.01**2, 0.01**2])
    np.testing.assert_allclose(sc.noise.process_variance, [1.0, (0.57 * DEG) ** 2, (0.57 * DEG) ** 2])
    assert sc.obs_mode == "measurement" and sc.seeker == "ground" and sc.seeker_site == (0.0, 0.0, 0.0)
    assert scenarios.make_scenario("thesis_3_2_white_onboard").seeker == "onboard"
    prior = thesis.THESIS_PRIORS["thesis_3_2_white"]
    np.testing.assert_allclose(prior.target_mean, state(105, 105, 105, 11, 17, 17))
    np.testing.assert_allclose(prior.own_means, [state(55, 55, 55, 9, 15, 15)])
    np.testing.assert_array_equal(prior.target_covariance, np.eye(6))
    np.testing.assert_array_equal(prior.own_covariance, np.eye(6))
    assert prior.known_target_input


def test_section_3_3_parameters():
    sc = scenarios.make_scenario("thesis_3_3_colored")
    a = (0.65 * DEG) ** 2
    assert sc.noise.seeker == "colored" and sc.noise.gps == "colored"
    np.testing.assert_allclose(sc.noise.seeker_variance, [4.0, a, a])  # Table 3.4 z_rr, z_phi, z_theta
    np.testing.assert_allclose(sc.noise.gps_variance, [2, 2, 2, 1, a, a])  # Table 3.5 z_x .. z_chi
    np.testing.assert_allclose(sc.noise.process_variance, 2 * np.array([1.0, a, a]))  # Q_r = 2 diag(Table 3.4)
    assert controller_for(sc).alpha == (1.0, 1.0, 1.0) and sc.chaser.gains == (100.0, 100.0, 100.0)
    prior = thesis.THESIS_PRIORS["thesis_3_3_colored"]
    np.testing.assert_array_equal(prior.target_covariance, 10 * np.eye(6))  # P_r0 = 10 I
    np.testing.assert_array_equal(prior.own_covariance, 10 * np.eye(6))  # P_0 = 10 I


def test_section_3_4_parameters():
    sc = scenarios.make_scenario("thesis_3_4_range")
    assert sc.noise.seeker == "range" and sc.seeker == "onboard"
    np.testing.assert_allclose(sc.noise.range_coefficients, [1.0, 1.0, 0.0024, 1e-5, 1e-5])
    np.testing.assert_allclose(sc.initial.target[:3], [100, 100, 100])
    np.testing.assert_allclose(sc.initial.chasers[0][:3], [50, 50, 50])
    assert sc.max_steps * sc.dt == pytest.approx(30.0)
    np.testing.assert_allclose(sc.noise.process_variance, [1.0, 3.28 * DEG**2, 3.28 * DEG**2])
    # the printed initial range and its standard deviations (sigma_r = 4.34 m, 0.79 deg)
    r0 = np.linalg.norm(np.subtract(sc.initial.target[:3], sc.initial.chasers[0][:3]))
    var = sc.make_seeker().noise.variance(r0)
    assert r0 == pytest.approx(86.6, abs=0.05)
    assert np.sqrt(var[0]) == pytest.approx(4.34, abs=0.05)
    assert np.degrees(np.sqrt(var[1])) == pytest.approx(0.79, abs=0.02)


def test_section_4_2_topologies_states_and_gains():
    A1 = [[0, 0, 1], [1, 0, 0], [1, 1, 0]]
    A2 = [[0, 0, 1, 0], [1, 0, 0, 0], [0, 1, 0, 1], [1, 0, 0, 0]]
    L1 = [[1, 0, -1], [-1, 1, 0], [-1, -1, 2]]
    t1 = scenarios.make_scenario("thesis_4_2_topology1")
    t2 = scenarios.make_scenario("thesis_4_2_topology2")
    np.testing.assert_array_equal(t1.topology.adjacency, A1)
    np.testing.assert_array_equal(t1.topology.laplacian, L1)
    np.testing.assert_array_equal(t1.topology.pinning, [1, 0, 0])
    np.testing.assert_array_equal(t2.topology.adjacency, A2)
    np.testing.assert_array_equal(t2.topology.pinning, [1, 0, 0, 0])
    uavs = [state(40, 60, 70, 8, 8, 8), state(50, 80, 90, 10, 13, 13), state(60, 100, 110, 12, 18, 18)]
    np.testing.assert_allclose(t1.initial.chasers, uavs)
    np.testing.assert_allclose(t2.initial.chasers[:3], uavs)
    target = t1.initial.target
    np.testing.assert_allclose([*target[:4], target[5]], [100, 100, 100, 15, 12 * DEG])
    assert target[4] == pytest.approx(10 * DEG)  # not printed: 4.3's pairing (ERRATA)
    s3 = scenarios.make_scenario("thesis_4_2_switching3")
    s4 = scenarios.make_scenario("thesis_4_2_switching4")
    np.testing.assert_array_equal(
        [m.adjacency for m in s3.topology.topologies],
        [A1, [[0, 1, 1], [1, 0, 0], [1, 0, 0]], [[0, 0, 1], [1, 0, 0], [0, 1, 0]]])
    np.testing.assert_array_equal(
        [m.adjacency for m in s4.topology.topologies],
        [[[0, 0, 0, 0], [1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0]],
         [[0, 0, 0, 0], [0, 0, 0, 1], [0, 1, 0, 0], [1, 0, 0, 0]],
         [[0, 0, 0, 0], [1, 0, 0, 0], [0, 1, 0, 1], [0, 1, 0, 0]]])
    for sc in (s3, s4):
        assert tuple(sc.topology.switch_times) == (0.0, 5.0, 10.0)  # every 5 s
        assert sc.max_steps * sc.dt == pytest.approx(15.0)
        assert all(np.array_equal(m.pinning, np.eye(sc.n_chasers)[0]) for m in sc.topology.topologies)
    for sc in (t1, t2, s3, s4):
        assert controller_for(sc).alpha == (5.0,) * 3 and controller_for(sc).lam == (5.0,) * 3
        assert sc.chaser.gains == (100.0,) * 3 and sc.obs_mode == "truth"
        np.testing.assert_allclose(sc.target_program(0.0, np.zeros(6)), [12.0, 0.2, 0.2])


def test_section_4_3_parameters():
    fixed = scenarios.make_scenario("thesis_4_3_fixed")
    switching = scenarios.make_scenario("thesis_4_3_switching")
    np.testing.assert_array_equal(fixed.topology.adjacency, [[0, 0, 0], [1, 0, 0], [0, 1, 0]])
    np.testing.assert_array_equal(fixed.topology.pinning, [1, 0, 0])
    assert isinstance(switching.topology, topo.SwitchingTopology)
    np.testing.assert_allclose(fixed.initial.target, state(100, 100, 100, 10, 10, 12))
    np.testing.assert_allclose(fixed.initial.chasers, [state(90, 90, 90, 11, 12, 12), state(50, 50, 50, 11, 10, 10),
                                                      state(60, 30, 30, 12, 12, 12)])
    a = 0.65 * DEG**2  # "0.65 deg^2", taken literally
    for sc in (fixed, switching):
        assert controller_for(sc).alpha == (5.0,) * 3 and controller_for(sc).lam == (5.0,) * 3
        assert sc.chaser.gains == (100.0,) * 3 and sc.max_steps * sc.dt == pytest.approx(20.0)
        np.testing.assert_allclose(sc.noise.process_variance, [1.0, a, a])
        np.testing.assert_allclose(sc.noise.seeker_variance, [1.0, a, a])
        np.testing.assert_allclose(sc.noise.gps_variance, [1, 1, 1, 1, a, a])
        assert sc.obs_mode == "measurement" and sc.seeker == "ground"
    prior = thesis.THESIS_PRIORS["thesis_4_3_fixed"]
    np.testing.assert_allclose(prior.target_mean, state(102, 102, 102, 11, 35, 5))
    # UAV 1: printed 102 m read as 92 m (truth + 2 m like the others, see THESIS_PRIORS)
    np.testing.assert_allclose(prior.own_means, [state(92, 92, 92, 12, 17, 17), state(52, 52, 52, 12, 15, 15),
                                                 state(62, 32, 32, 13, 17, 17)])
    np.testing.assert_array_equal(prior.own_covariance, np.eye(6))
    assert thesis.THESIS_PRIORS["thesis_4_3_switching"] == prior


def test_every_estimation_preset_has_a_prior_sized_to_its_team():
    for name in THESIS_NAMES:
        sc = scenarios.make_scenario(name)
        if sc.obs_mode == "truth":
            assert name not in thesis.THESIS_PRIORS
        else:
            assert len(thesis.THESIS_PRIORS[name].own_means) == sc.n_chasers


def test_fast_chasers_integrate_with_small_rk4_steps():
    for name in THESIS_NAMES:
        sc = scenarios.make_scenario(name)
        assert max(sc.chaser.gains) * sc.dt / sc.chaser.substeps <= 0.5


def test_estimator_prior_validates():
    with pytest.raises(ValueError, match="target_mean"):
        thesis.EstimatorPrior(target_mean=(1, 2, 3), own_means=((0,) * 6,))
    with pytest.raises(ValueError, match="own_variance"):
        thesis.EstimatorPrior(target_mean=(0,) * 6, own_means=((0,) * 6,), own_variance=(1, 1, 1, 1, 1, 0))
    with pytest.raises(ValueError, match="own_means"):
        thesis.EstimatorPrior(target_mean=(0,) * 6, own_means=(0,) * 6)
    prior = thesis.EstimatorPrior(target_mean=(0,) * 6, own_means=((0,) * 6,))
    assert dataclasses.replace(prior, own_variance=(2,) * 6).own_covariance[0, 0] == 2.0


def test_thesis_lambda_matches_the_thesis_law_per_period():
    # the thesis realises (1 - exp(-cT)) / (cT) of a commanded rate; the ZOH-exact law with the
    # converted gain applies the same feedback per period
    c, T = 100.0, 0.05
    fraction = -np.expm1(-c * T) / (c * T)
    assert control_config.thesis_lambda() == pytest.approx(50.0 * fraction)
    assert isinstance(scenarios.make_scenario("thesis_3_1_case1").target_program, ConstantInput)


# -- the broadcast's width: what the scenario's own estimate flow needs ---------------------------------
def test_the_default_task_observes_estimates_and_its_action_is_the_three_commands():
    sc = scenarios.make_scenario()
    assert sc.obs_mode == "estimate" and sc.message_dim == 0
    assert scenarios.make_scenario("cooperative", obs_mode="truth").message_dim == 0


@pytest.mark.parametrize("overrides, width", [
    (dict(obs_mode="measurement"), ESTIMATE_MESSAGE_DIM),  # each chaser's policy sends its target estimate
    (dict(obs_mode="estimate"), 0),  # the env carries its filters' estimates over its links
    (dict(obs_mode="truth"), 0),
    (dict(obs_mode="measurement", estimation=scenarios.EstimationConfig(fusion="none")), 0),
    (dict(obs_mode="measurement", n_chasers=1), 0),  # nobody to tell
    (dict(obs_mode="measurement", n_chasers=5), ESTIMATE_MESSAGE_DIM),
], ids=["measurement", "estimate", "truth", "no-fusion", "one-chaser", "five-chasers"])
def test_message_dim_defaults_to_the_estimate_flow(overrides, width):
    assert scenarios.make_scenario("cooperative", **overrides).message_dim == width


def test_the_estimate_message_width_is_the_trackers_state_size():
    n = TRACK_DIM
    assert ESTIMATE_MESSAGE_DIM == n + n * (n + 1) // 2 == 54  # the mean, then a Cholesky factor's lower triangle


def test_a_default_width_is_sized_again_by_replace_and_an_explicit_one_is_kept():
    sc = scenarios.make_scenario("cooperative")
    assert sc.replace(obs_mode="measurement").message_dim == ESTIMATE_MESSAGE_DIM
    assert sc.replace(obs_mode="measurement").replace(obs_mode="truth").message_dim == 0
    explicit = scenarios.make_scenario("cooperative", message_dim=7)
    assert explicit.replace(obs_mode="truth").message_dim == 7
    assert explicit.replace(obs_mode="measurement", message_dim=60).replace(obs_mode="truth").message_dim == 60
    assert explicit.replace(message_dim=None).message_dim == 0
    for width in (0, 3, ESTIMATE_MESSAGE_DIM, ESTIMATE_MESSAGE_DIM + 10):  # any width where no estimate flows over it
        assert scenarios.make_scenario("cooperative", obs_mode="truth", message_dim=width).message_dim == width


@pytest.mark.parametrize("width", [0, 6, ESTIMATE_MESSAGE_DIM - 1])
def test_fusion_over_too_few_channels_is_refused_naming_the_width(width):
    with pytest.raises(ValueError, match=rf"needs message_dim >= {ESTIMATE_MESSAGE_DIM}.*got {width}"):
        scenarios.make_scenario("cooperative", obs_mode="measurement", message_dim=width)
    with pytest.raises(ValueError, match=rf"needs message_dim >= {ESTIMATE_MESSAGE_DIM}"):
        scenarios.make_scenario("cooperative", message_dim=width).replace(obs_mode="measurement")
    fusion_off = scenarios.EstimationConfig(fusion="none")
    assert scenarios.make_scenario("cooperative", obs_mode="measurement", message_dim=width,
                                   estimation=fusion_off).message_dim == width


def test_the_presets_take_the_default_width_but_section_4_2_s_consensus_channel():
    assert scenarios.make_scenario("thesis_4_3_fixed").message_dim == ESTIMATE_MESSAGE_DIM
    assert scenarios.make_scenario("thesis_4_3_switching").message_dim == ESTIMATE_MESSAGE_DIM
    for name in ("thesis_4_2_topology1", "thesis_4_2_topology2", "thesis_4_2_switching3", "thesis_4_2_switching4"):
        # truth mode: the scripted controller spreads the target's velocity and acceleration itself
        assert scenarios.make_scenario(name).message_dim == thesis.S42_MESSAGE_DIM == scripted.MESSAGE_DIM
    for name in THESIS_NAMES:
        if not name.startswith("thesis_4_2"):
            sc = scenarios.make_scenario(name)
            assert sc.message_dim == sc.estimate_message_dim(), name


@pytest.mark.parametrize("overrides", [
    {"n_chasers": 120, "message_dim": 0},
    {"n_chasers": 60, "message_dim": 256, "faults": scenarios.FaultConfig(links=scenarios.LinkFaults(delay=50))},
    {"n_chasers": 60, "obs_mode": "estimate"},
    {"target_program": scenarios.RandomTarget(segment=1e-3), "max_steps": 20_000},
    {"n_chasers": 20, "faults": scenarios.FaultConfig(sensors=scenarios.SensorFaults(seeker_latency=200))},
], ids=["infos", "link_packets", "fusion", "program_state", "seeker_latency"])
def test_the_episode_memory_estimate_bounds_what_an_episode_allocates(overrides):
    """Building the env, a reset and two steps allocate (NumPy's arrays are traced) no more than the
    scenario's estimate, and the estimate is within a few times of it."""
    # compile the kernels this scenario's step takes first (a small team, the same parts): numba's
    # first compile allocates tens of MiB that are no episode's
    small = uav_pursuit_env.parallel_env("cooperative", **{**overrides, "n_chasers": 2})
    small.reset(seed=0)
    small.step({a: np.zeros(small.action_space(a).shape) for a in small.agents})
    tracemalloc.start()
    try:
        env = uav_pursuit_env.parallel_env("cooperative", **overrides)
        env.reset(seed=0)
        for _ in range(2):
            env.step({a: np.zeros(env.action_space(a).shape) for a in env.agents})
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    estimate = env.scenario.episode_memory()
    assert peak <= estimate <= 4 * peak + 2**20, (peak, env.scenario.memory_parts())
