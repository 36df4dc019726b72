"""Backstepping (Section 3.1) and consensus backstepping (Section 4.2) in closed loop.

Closed loops run the chasers with ``VehicleModel.step`` (T = 0.05 s, RK4 sub-steps) against the
target of ``dynamics.target_model()`` driven by ``maneuvers``. Initial states are the text's.

Scenario choices (documented here, the text leaves them open):
* Section 3.1 Case 2's target is the autopilot model holding ``v_c = 10 m/s, gamma_c = 0,
  chi_c = 20 deg``: the text's "20 deg/s" is read as a 20 deg course command.
* Section 4.2's target gamma_r(0) is not stated: 0 is used.
* The cooperative gains are Section 4.3's (alpha = 5, lambda = 5, c = 100), the only ones given.

Prescribed dynamics are checked at the sampling instants: from a state of the closed loop, the
command is held for a short probe time ``h`` and the right-derivative of the off-manifold error
is measured by a Richardson-extrapolated forward difference (error O(h^2)). The laws prescribe
exactly this derivative, so the tolerance only covers the finite difference.
"""

import numpy as np
import pytest

from uav_pursuit_env.sim import state as st
from uav_pursuit_env.control import backstepping
from uav_pursuit_env.control import consensus
from uav_pursuit_env.sim import dynamics as dyn
from uav_pursuit_env.sim import targets as maneuvers

T = st.CONTROL_PERIOD
DEG = np.pi / 180.0

TARGET_31 = np.array([100.0, 100.0, 100.0, 10.0, 8 * DEG, 8 * DEG])
CHASER_31 = np.array([50.0, 50.0, 50.0, 8.0, 10 * DEG, 10 * DEG])
CASE2_TARGET_INPUT = maneuvers.AutopilotHold(speed=10.0, gamma=0.0, chi=20 * DEG)

TARGET_42 = np.array([100.0, 100.0, 100.0, 15.0, 0.0, 12 * DEG])
CHASERS_42 = np.array(
    [
        [40.0, 60.0, 70.0, 8.0, 8 * DEG, 8 * DEG],
        [50.0, 80.0, 90.0, 10.0, 13 * DEG, 13 * DEG],
        [60.0, 100.0, 110.0, 12.0, 18 * DEG, 18 * DEG],
    ]
)
A1 = np.array([[0, 0, 1], [1, 0, 0], [1, 1, 0]], dtype=float)
B1 = np.array([1.0, 0.0, 0.0])
A2 = np.array([[0, 0, 1, 0], [1, 0, 0, 0], [0, 1, 0, 1], [1, 0, 0, 0]], dtype=float)
B2 = np.array([1.0, 0.0, 0.0, 0.0])
FORMATION = np.array([[0.0, 0.0, 0.0], [-15.0, 15.0, 0.0], [-15.0, -15.0, 5.0]])


def chain(n):
    """Agent 0 pinned, agent i hears agent i - 1."""
    a = np.zeros((n, n))
    a[np.arange(1, n), np.arange(n - 1)] = 1.0
    b = np.zeros(n)
    b[0] = 1.0
    return a, b


def reference(target_model, target, u_r):
    """Truth-mode reference kinematics of a target state."""
    return (
        target[..., :3],
        st.velocity(target),
        st.acceleration(target, target_model.rhs(target, u_r)),
    )


def richardson_rate(error_at, h=1e-4):
    """d/dt of error_at(t) at t = 0+ with O(h^2) error."""
    e0 = error_at(0.0)
    d_h = (error_at(h) - e0) / h
    d_h2 = (error_at(h / 2) - e0) / (h / 2)
    return e0, 2.0 * d_h2 - d_h


# ---------------------------------------------------------------------------------------------
# Single-UAV closed loops
# ---------------------------------------------------------------------------------------------
def run_case1(c_controller, seconds=20.0):
    target_model = dyn.target_model()
    chaser = dyn.VehicleModel("autopilot", gains=backstepping.CASE1_AUTOPILOT_GAINS)
    x, tgt = CHASER_31.copy(), TARGET_31.copy()
    xs, tgts, errors = [], [], {}
    for k in range(int(round(seconds / T)) + 1):
        t = k * T
        errors[round(t, 6)] = np.linalg.norm(x[:3] - tgt[:3])
        xs.append(x)
        tgts.append(tgt)
        u_r = maneuvers.THESIS_INPUT(t, tgt)
        cmd = backstepping.backstepping_autopilot(x, *reference(target_model, tgt, u_r), backstepping.CASE1_GAINS, c_controller)
        x = chaser.step(x, chaser.saturate(cmd), T)
        tgt = target_model.step(tgt, u_r, T)
    return np.array(xs), np.array(tgts), errors


def run_case2(c1_controller, seconds=20.0):
    target_model = dyn.target_model("autopilot")
    chaser = dyn.VehicleModel("acceleration", gains=(backstepping.CASE2_SPEED_GAIN,) * 3)
    x, tgt = CHASER_31.copy(), TARGET_31.copy()
    xs, tgts, errors = [], [], {}
    for k in range(int(round(seconds / T)) + 1):
        t = k * T
        errors[round(t, 6)] = np.linalg.norm(x[:3] - tgt[:3])
        xs.append(x)
        tgts.append(tgt)
        u_r = CASE2_TARGET_INPUT(t, tgt)
        cmd = backstepping.backstepping_acceleration(x, *reference(target_model, tgt, u_r), backstepping.CASE2_GAINS, c1_controller)
        x = chaser.step(x, chaser.saturate(cmd), T)
        tgt = target_model.step(tgt, u_r, T)
    return np.array(xs), np.array(tgts), errors


@pytest.fixture(scope="module")
def case1_zoh():
    return run_case1(backstepping.zoh_bandwidth(backstepping.CASE1_AUTOPILOT_GAINS, T))


def test_gains_are_validated_and_presets_match_table_3_1():
    assert backstepping.CASE1_GAINS.alpha == (1.0, 1.0, 1.0) and backstepping.CASE1_GAINS.lam == (2.0, 2.0, 2.0)
    assert backstepping.CASE2_GAINS.alpha == (2.0, 2.0, 2.0) and backstepping.CASE2_GAINS.lam == (2.0, 2.0, 2.0)
    assert backstepping.CASE1_AUTOPILOT_GAINS == (10.0, 10.0, 10.0) and backstepping.CASE2_SPEED_GAIN == 10.0
    assert consensus.COOPERATIVE_GAINS.alpha == (5.0,) * 3 and consensus.COOPERATIVE_GAINS.lam == (5.0,) * 3
    assert consensus.COOPERATIVE_AUTOPILOT_GAINS == (100.0,) * 3
    assert backstepping.BacksteppingGains(alpha=(1, 2, 3), lam=4).alpha == (1.0, 2.0, 3.0)
    with pytest.raises(ValueError, match="alpha"):
        backstepping.BacksteppingGains(alpha=(1, -2, 3), lam=1)
    with pytest.raises(ValueError, match="lam"):
        consensus.ConsensusGains(alpha=1, lam=(1, 2))
    with pytest.raises(ValueError, match="epsilon"):
        consensus.ConsensusGains(alpha=1, lam=1, epsilon=0.0)
    with pytest.raises(AttributeError):
        backstepping.CASE1_GAINS.alpha = (3.0, 3.0, 3.0)  # frozen


def test_bounded_feedback_is_bounded_with_its_exact_rate():
    rng = np.random.default_rng(3)
    z0, z1 = rng.normal(scale=10.0, size=(200, 3)), rng.normal(scale=10.0, size=(200, 3))
    limit, h = 8.0, 1e-6
    z, z_dot = backstepping.bounded_feedback(z0, z1, limit)
    assert np.all(np.linalg.norm(z, axis=-1) <= limit * (1 + 1e-12))
    inside = np.linalg.norm(z0, axis=-1) <= limit
    assert inside.any() and (~inside).any()
    np.testing.assert_array_equal(z[inside], z0[inside])
    plus, _ = backstepping.bounded_feedback(z0 + h * z1, z1, limit)
    minus, _ = backstepping.bounded_feedback(z0 - h * z1, z1, limit)
    np.testing.assert_allclose(z_dot, (plus - minus) / (2 * h), rtol=1e-5, atol=1e-6)
    same, same_dot = backstepping.bounded_feedback(z0, z1, float("inf"))
    assert same is z0 and same_dot is z1  # the text's law, untouched
    with pytest.raises(ValueError, match="closing_speed"):
        consensus.ConsensusGains(alpha=1, lam=1, closing_speed=0.0)


def test_the_text_s_laws_and_the_defaults_leave_the_feedback_unbounded():
    from uav_pursuit_env.control.config import CONTROLLER_PRESETS, ControllerConfig

    assert ControllerConfig().closing_speed == float("inf")
    assert all(preset.closing_speed == float("inf") for preset in CONTROLLER_PRESETS.values())


def test_a_bounded_feedback_steadies_high_gains_on_the_cooperative_task():
    """Unbounded, lambda = 10 turns a chaser away in the 50 m transient (docs/dissertation.md#bounded-feedback);
    bounded at 5 m/s, the same gains settle every chaser on its slot."""
    from uav_pursuit_env.control.config import ControllerConfig
    from uav_pursuit_env.control.scripted import ScriptedPolicy
    from uav_pursuit_env.scenarios import make_scenario
    from uav_pursuit_env.world import PursuitWorld

    scenario = make_scenario("cooperative")
    worst = {}
    for closing in (float("inf"), 5.0):
        world = PursuitWorld(scenario, 20)
        world.seed(10040)
        obs = world.reset()
        policy = ScriptedPolicy(scenario, controller=ControllerConfig(alpha=(3.0,) * 3, lam=(10.0,) * 3, closing_speed=closing))
        for _ in range(scenario.max_steps):
            obs, *_, info = world.step(policy.act_batch(obs))
        worst[closing] = float(info.distance_to_slot.max())
    assert worst[float("inf")] > 10.0 and worst[5.0] < 1.0, worst


def test_zoh_bandwidth_makes_the_held_command_produce_the_commanded_rate():
    c = np.array([10.0, 100.0, 3.0])
    c_zoh = backstepping.zoh_bandwidth(c, T)
    np.testing.assert_allclose(backstepping.zoh_bandwidth(c, 1e-9), c, rtol=1e-6)
    vehicle = dyn.VehicleModel("autopilot", gains=tuple(c), substeps=64)  # RK4 ~ exact
    x = np.array([0.0, 0.0, 0.0, 10.0, 0.1, 0.2])
    rates = np.array([0.7, -0.3, 0.5])
    x_next = vehicle.step(x, x[3:] + rates / c_zoh, T)
    np.testing.assert_allclose(x_next[3:] - x[3:], rates * T, rtol=1e-6)
    with pytest.raises(ValueError, match="dt"):
        backstepping.zoh_bandwidth(c, 0.0)


def test_case1_prescribed_off_manifold_dynamics(case1_zoh):
    """Along the closed loop, d(v1~)/dt = -l1 v1~, d(v2~)/dt = -l2 v2~, d(chi~)/dt = -l3 chi~."""
    xs, tgts, _ = case1_zoh
    target_model = dyn.target_model()
    chaser = dyn.VehicleModel("autopilot", gains=backstepping.CASE1_AUTOPILOT_GAINS)
    u_r = maneuvers.THESIS_INPUT(0.0, tgts)
    ref = reference(target_model, tgts, u_r)
    cmd = backstepping.backstepping_autopilot(xs, *ref, backstepping.CASE1_GAINS, backstepping.CASE1_AUTOPILOT_GAINS)

    def off_manifold(h):
        x = chaser.step(xs, cmd, h) if h else xs
        tgt = target_model.step(tgts, u_r, h) if h else tgts
        d = backstepping.autopilot_virtual_controls(x, *reference(target_model, tgt, u_r), backstepping.CASE1_GAINS)
        v, g = x[:, st.V], x[:, st.GAMMA]
        return np.stack((v * np.cos(g) - d.v1, v * np.sin(g) - d.v2, st.wrap_angle(x[:, st.CHI] - d.chi)), -1)

    e0, rate = richardson_rate(off_manifold)
    assert np.abs(e0).max() > 1.0  # the check is not vacuous: large off-manifold errors early on
    np.testing.assert_allclose(rate, -np.array(backstepping.CASE1_GAINS.lam) * e0, rtol=1e-5, atol=1e-5)


def test_case2_prescribed_off_manifold_dynamics():
    xs, tgts, _ = run_case2(backstepping.CASE2_SPEED_GAIN, seconds=6.0)
    target_model = dyn.target_model("autopilot")
    chaser = dyn.VehicleModel("acceleration", gains=(backstepping.CASE2_SPEED_GAIN,) * 3)
    u_r = CASE2_TARGET_INPUT(0.0, tgts)
    cmd = backstepping.backstepping_acceleration(xs, *reference(target_model, tgts, u_r), backstepping.CASE2_GAINS, backstepping.CASE2_SPEED_GAIN)

    def off_manifold(h):
        x = chaser.step(xs, cmd, h) if h else xs
        tgt = target_model.step(tgts, u_r, h) if h else tgts
        d = backstepping.acceleration_virtual_controls(x, *reference(target_model, tgt, u_r), backstepping.CASE2_GAINS)
        return np.stack(
            (x[:, st.V] - d.speed, x[:, st.GAMMA] - d.gamma, st.wrap_angle(x[:, st.CHI] - d.chi)), -1
        )

    e0, rate = richardson_rate(off_manifold)
    assert np.abs(e0).max() > 1.0
    np.testing.assert_allclose(rate, -np.array(backstepping.CASE2_GAINS.lam) * e0, rtol=1e-5, atol=1e-5)


def test_case1_converges_with_table_3_1_gains(case1_zoh):
    """Case 1, ZOH-equivalent controller bandwidths: < 1e-3 m at 20 s (measured 8.7e-4 m)."""
    errors = case1_zoh[2]
    assert errors[5.0] < 2.0 and errors[10.0] < 0.02
    assert errors[20.0] < 1e-3


def test_case1_plain_bandwidths_leave_a_sampled_data_lag():
    """With the plant's c = 10 as the controller's c, the law under-acts by (1 - e^-cT)/(cT) = 0.79
    against the maneuvering target: a bounded steady error (measured 0.037 m), 40x the ZOH one."""
    _, _, errors = run_case1(backstepping.CASE1_AUTOPILOT_GAINS)
    assert errors[20.0] < 0.05
    assert abs(errors[20.0] - errors[15.0]) < 0.005  # steady, not growing


def test_case2_converges_with_table_3_1_gains():
    """Case 2 (acceleration chaser, autopilot target) with the plain c1 = 10: measured 1.3e-10 m at 20 s."""
    _, _, errors = run_case2(backstepping.CASE2_SPEED_GAIN)
    assert errors[5.0] < 0.1 and errors[10.0] < 1e-4
    assert errors[20.0] < 1e-3


def test_single_uav_laws_are_vectorised():
    rng = np.random.default_rng(3)
    states = np.column_stack(
        (rng.uniform(-50, 50, (7, 3)), rng.uniform(5, 15, 7), rng.uniform(-0.5, 0.5, 7), rng.uniform(-3, 3, 7))
    )
    ref = rng.normal(size=(3, 7, 3)) * np.array([[[30.0]], [[10.0]], [[1.0]]])
    c = np.array(backstepping.CASE1_AUTOPILOT_GAINS)
    batch1 = backstepping.backstepping_autopilot(states, *ref, backstepping.CASE1_GAINS, c)
    batch2 = backstepping.backstepping_acceleration(states, *ref, backstepping.CASE2_GAINS, 10.0)
    for k in range(7):
        np.testing.assert_allclose(batch1[k], backstepping.backstepping_autopilot(states[k], *ref[:, k], backstepping.CASE1_GAINS, c))
        single2 = backstepping.backstepping_acceleration(states[k], *ref[:, k], backstepping.CASE2_GAINS, 10.0)
        np.testing.assert_allclose(batch2[k], single2)
    assert batch1.shape == batch2.shape == (7, 3)


# ---------------------------------------------------------------------------------------------
# Guards (Eqs. 3.10-3.11 and ERRATA's last bullet)
# ---------------------------------------------------------------------------------------------
def test_course_rate_guard_switches_at_epsilon():
    """chi^d rate = bracket / v1^d above epsilon and bracket / v_g (Eq. 3.10's chi_m) at or below."""
    gains = backstepping.BacksteppingGains(alpha=1.0, lam=2.0, epsilon=1e-3)
    state = np.array([0.0, 0.0, 0.0, 8.0, 0.3, 0.4])
    ref_acc = np.array([0.3, -0.2, 0.1])
    for v1d, denominator in ((2e-3, 2e-3), (5e-4, 8.0), (0.0, 8.0)):
        ref_pos = np.array([v1d, 0.0, 0.0])  # A = -alpha e_x = v1d, B = 0 with ref_vel = 0
        d = backstepping.autopilot_virtual_controls(state, ref_pos, np.zeros(3), ref_acc, gains)
        assert d.v1 == pytest.approx(v1d)
        # bracket cos(chi^d) B' - sin(chi^d) A' with chi^d = 0: B' = -alpha v1 sin(chi) + ydd_r
        bracket = -8.0 * np.cos(0.3) * np.sin(0.4) + ref_acc[1]
        assert d.chi_dot == pytest.approx(bracket / denominator)


def test_reference_straight_along_z_gives_finite_commands_in_closed_loop():
    """Target climbing vertically above the chasers: v1^d -> 0 and Q -> 0; no NaN, bounded errors."""
    target_model = dyn.target_model(gamma_limit=89.9 * DEG)
    u_r = np.array([10.0, 0.0, 0.0])
    target0 = np.array([0.0, 0.0, 100.0, 10.0, 89.9 * DEG, 0.3])
    c_zoh = backstepping.zoh_bandwidth((10.0,) * 3, T)
    for model, law in (
        ("autopilot", lambda x, r: backstepping.backstepping_autopilot(x, *r, backstepping.CASE1_GAINS, c_zoh)),
        ("acceleration", lambda x, r: backstepping.backstepping_acceleration(x, *r, backstepping.CASE2_GAINS, 10.0)),
    ):
        chaser = dyn.VehicleModel(model, gains=(10.0, 10.0, 10.0))
        x, tgt = np.array([0.0, 0.0, 50.0, 8.0, 60 * DEG, 0.1]), target0.copy()
        for _ in range(300):
            cmd = law(x, reference(target_model, tgt, u_r))
            assert np.all(np.isfinite(cmd))
            x = chaser.step(x, chaser.saturate(cmd), T)
            tgt = target_model.step(tgt, u_r, T)
        # the chaser's |gamma| <= 85 deg cannot follow a 89.9 deg climb exactly: bounded error
        assert np.linalg.norm(x[:3] - tgt[:3]) < 1.0


def test_exactly_vertical_reference_with_zero_horizontal_error():
    state = np.array([0.0, 0.0, 0.0, 10.0, 85 * DEG, 0.0])
    ref = (np.array([0.0, 0.0, 5.0]), np.array([0.0, 0.0, 10.0]), np.zeros(3))
    for cmd in (
        backstepping.backstepping_autopilot(state, *ref, backstepping.CASE1_GAINS, (10.0, 10.0, 10.0)),
        backstepping.backstepping_acceleration(state, *ref, backstepping.CASE2_GAINS, 10.0),
    ):
        assert np.all(np.isfinite(cmd))


def test_coincident_chasers_hearing_only_each_other_give_finite_commands():
    """u -> 0: two unpinned chasers at the same point (ERRATA, last bullet)."""
    a = np.array([[0.0, 1.0], [1.0, 0.0]])
    b = np.zeros(2)
    nan_ref = np.full(3, np.nan)  # unpinned agents know nothing of the target
    for spread in (0.0, 1e-9, 1e-5):
        states = np.array([[10.0, 20.0, 30.0, 5.0, 0.1, 0.2], [10.0 + spread, 20.0, 30.0, 5.0, 0.1, 0.2]])
        d = consensus.team_consensus_virtual_controls(
            states, a, b, nan_ref, nan_ref, nan_ref, np.zeros((2, 3)), consensus.COOPERATIVE_GAINS
        )
        assert np.all(np.isfinite(np.stack(d)))
        for literal in (False, True):
            cmd = consensus.team_consensus_autopilot(
                states, a, b, nan_ref, nan_ref, nan_ref, np.zeros((2, 3)), consensus.COOPERATIVE_GAINS,
                consensus.COOPERATIVE_AUTOPILOT_GAINS, literal_bias=literal,
            )
            assert np.all(np.isfinite(cmd))
            assert np.all(np.abs(cmd[:, 0] - states[:, st.V]) < 1.0)  # bounded speed command


def test_cooperative_closed_loop_with_vertical_reference_is_finite():
    target_model = dyn.target_model(gamma_limit=89.9 * DEG)
    chaser = dyn.VehicleModel("autopilot", gains=consensus.COOPERATIVE_AUTOPILOT_GAINS)
    c = backstepping.zoh_bandwidth(consensus.COOPERATIVE_AUTOPILOT_GAINS, T)
    u_r = np.array([10.0, 0.0, 0.0])
    tgt = np.array([0.0, 0.0, 100.0, 10.0, 89.9 * DEG, 0.0])
    states = np.array([[0.0, 0.0, 50.0, 8.0, 60 * DEG, 0.0]] * 3)
    for _ in range(100):
        cmd = consensus.team_consensus_autopilot(states, A1, B1, *reference(target_model, tgt, u_r), np.zeros((3, 3)),
                                           consensus.COOPERATIVE_GAINS, c)
        assert np.all(np.isfinite(cmd))
        states = chaser.step(states, chaser.saturate(cmd), T)
        tgt = target_model.step(tgt, u_r, T)


# ---------------------------------------------------------------------------------------------
# Cooperative law (Section 4.2)
# ---------------------------------------------------------------------------------------------
def run_topology(a, b, chasers, c_controller, mode="thesis", literal_bias=False, offsets=None, seconds=20.0):
    """Section 4.2 closed loop; mode "thesis" (Eq. 4.7 feedforward) or "estimate"."""
    n = len(chasers)
    offsets = np.zeros((n, 3)) if offsets is None else offsets
    target_model = dyn.target_model()
    chaser = dyn.VehicleModel("autopilot", gains=consensus.COOPERATIVE_AUTOPILOT_GAINS)
    states, tgt = chasers.copy(), TARGET_42.copy()
    vel_hat, acc_hat = np.zeros((n, 3)), np.zeros((n, 3))
    traj, errors = [], {}
    for k in range(int(round(seconds / T)) + 1):
        t = k * T
        errors[round(t, 6)] = np.linalg.norm(states[:, :3] - offsets - tgt[:3], axis=-1)
        traj.append((states, tgt))
        u_r = maneuvers.THESIS_INPUT(t, tgt)
        ref = reference(target_model, tgt, u_r)
        if mode == "estimate":
            vel_hat, acc_hat = consensus.team_target_estimate(vel_hat, acc_hat, a, b, ref[1], ref[2], T)
            cmd = consensus.team_consensus_autopilot(states, a, b, *ref, offsets, consensus.COOPERATIVE_GAINS, c_controller,
                                               "estimate", vel_hat, acc_hat)
        else:
            cmd = consensus.team_consensus_autopilot(states, a, b, *ref, offsets, consensus.COOPERATIVE_GAINS, c_controller,
                                               literal_bias=literal_bias)
        states = chaser.step(states, chaser.saturate(cmd), T)
        tgt = target_model.step(tgt, u_r, T)
    return traj, errors


C_ZOH_COOP = backstepping.zoh_bandwidth(consensus.COOPERATIVE_AUTOPILOT_GAINS, T)


@pytest.mark.parametrize("literal_bias", [False, True])
def test_consensus_prescribed_off_manifold_dynamics(literal_bias):
    """de/dt = -lambda e (Eq. 4.10), or -lambda e + b_i (v_gr, gamma_r, chi_r) (Eqs. 4.4/4.13)."""
    traj, _ = run_topology(A1, B1, CHASERS_42, C_ZOH_COOP, literal_bias=literal_bias, seconds=3.0)
    states = np.array([s for s, _ in traj])  # (K, 3, 6)
    tgts = np.array([t for _, t in traj])
    target_model = dyn.target_model()
    chaser = dyn.VehicleModel("autopilot", gains=consensus.COOPERATIVE_AUTOPILOT_GAINS)
    u_r = maneuvers.THESIS_INPUT(0.0, tgts)
    zeros = np.zeros((3, 3))
    ref = reference(target_model, tgts, u_r)
    cmd = consensus.team_consensus_autopilot(states, A1, B1, *ref, zeros, consensus.COOPERATIVE_GAINS,
                                       consensus.COOPERATIVE_AUTOPILOT_GAINS, literal_bias=literal_bias)

    def off_manifold(h):
        x = chaser.step(states, cmd, h) if h else states
        tgt = target_model.step(tgts, u_r, h) if h else tgts
        ref_h = reference(target_model, tgt, u_r)
        d = consensus.team_consensus_virtual_controls(x, A1, B1, *ref_h, zeros, consensus.COOPERATIVE_GAINS)
        course = st.wrap_angle(x[..., st.CHI] - d.chi)
        return np.stack((x[..., st.V] - d.speed, x[..., st.GAMMA] - d.gamma, course), -1)

    e0, rate = richardson_rate(off_manifold, h=2e-5)
    assert np.abs(e0).max() > 1.0
    expected = -np.array(consensus.COOPERATIVE_GAINS.lam) * e0
    if literal_bias:
        expected = expected + B1[:, None] * np.stack(backstepping.reference_angles(st.velocity(tgts)), -1)[:, None, :]
    np.testing.assert_allclose(rate, expected, rtol=1e-5, atol=1e-4)


def test_topology1_literal_law_stays_bounded():
    """Thesis feedforward + Eq. 4.4 bias: bounded, not zero (ERRATA). Measured at 20 s: 1.92 m (UAV1),
    4.31 m (UAV2, UAV3); the same as a T = 5 ms run, i.e. the law's own steady error."""
    _, errors = run_topology(A1, B1, CHASERS_42, C_ZOH_COOP, literal_bias=True)
    late = np.array([e for t, e in errors.items() if t >= 10.0])
    assert late.max() < 5.0
    assert np.all(np.abs(errors[20.0] - errors[10.0]) < 0.05)  # steady offset, not growing


def test_topology1_thesis_feedforward_lags_by_v_over_alpha():
    """Eq. 4.7 without the bias: the pinned chaser lags by |v_r| / alpha = 12 / 5 = 2.4 m (ERRATA)."""
    _, errors = run_topology(A1, B1, CHASERS_42, C_ZOH_COOP)
    assert errors[20.0][0] == pytest.approx(12.0 / 5.0, rel=0.01)
    assert np.all(errors[20.0] < 5.0)


@pytest.mark.parametrize("offsets", [None, FORMATION], ids=["rendezvous", "formation"])
def test_topology1_distributed_estimate_tracks_the_slots(offsets):
    """With the shared target-velocity estimate every chaser is within 0.1 m of its slot at 20 s
    (measured 2.6e-3, 3.4e-3, 3.4e-3 m)."""
    _, errors = run_topology(A1, B1, CHASERS_42, C_ZOH_COOP, mode="estimate", offsets=offsets)
    assert np.all(errors[20.0] < 0.1)
    assert np.all(errors[5.0] < 0.1)


def test_section_4_3_gains_need_the_zoh_bandwidth_at_T():
    """c = 100 at T = 0.05 s (c T = 5): the plain law realises only 20 % of the commanded rates and the
    cascade diverges; with zoh_bandwidth the same plant tracks."""
    _, plain = run_topology(A1, B1, CHASERS_42, consensus.COOPERATIVE_AUTOPILOT_GAINS, mode="estimate", seconds=3.0)
    _, zoh = run_topology(A1, B1, CHASERS_42, C_ZOH_COOP, mode="estimate", seconds=3.0)
    assert plain[3.0].max() > 100.0
    assert zoh[3.0].max() < 1.0


def test_team_law_equals_per_agent_law_with_real_neighbour_lists():
    rng = np.random.default_rng(7)
    states = CHASERS_42 + rng.normal(scale=0.5, size=CHASERS_42.shape)
    ref = (TARGET_42[:3], st.velocity(TARGET_42), np.array([0.1, -0.2, 0.05]))
    ff_vel, ff_acc = rng.normal(size=(3, 3)), rng.normal(size=(3, 3))
    c = np.array([[100.0, 90.0, 80.0], [50.0, 60.0, 70.0], [20.0, 30.0, 40.0]])  # per agent (Eq. 4.1)
    for literal in (False, True):
        team = consensus.team_consensus_autopilot(states, A1, B1, *ref, FORMATION, consensus.COOPERATIVE_GAINS, c,
                                            literal_bias=literal)
        team_est = consensus.team_consensus_autopilot(states, A1, B1, *ref, FORMATION, consensus.COOPERATIVE_GAINS, c,
                                                "estimate", ff_vel, ff_acc, literal_bias=literal)
        for i in range(3):
            nbr = np.flatnonzero(A1[i])
            ref_i = ref if B1[i] > 0 else (np.full(3, np.nan),) * 3  # unpinned agents never see it
            args = (states[i], states[nbr], A1[i, nbr], B1[i], *ref_i)
            common = (FORMATION[i], FORMATION[nbr], consensus.COOPERATIVE_GAINS, c[i], literal)
            thesis_ff = (B1[i] * ref[1], B1[i] * ref[2])
            np.testing.assert_allclose(team[i], consensus.consensus_autopilot(*args, *thesis_ff, *common), rtol=1e-12)
            np.testing.assert_allclose(team_est[i], consensus.consensus_autopilot(*args, ff_vel[i], ff_acc[i], *common),
                                       rtol=1e-12)


def test_team_law_is_vectorised_over_environments():
    rng = np.random.default_rng(11)
    states = CHASERS_42 + rng.normal(scale=2.0, size=(5, 3, 6))
    ref_pos, ref_vel, ref_acc = rng.normal(size=(3, 5, 3)) * np.array([[[50.0]], [[10.0]], [[1.0]]])
    a = np.broadcast_to(A1, (5, 3, 3)).copy()
    a[2] = A2[:3, :3]  # a different graph in one environment
    batch = consensus.team_consensus_autopilot(states, a, B1, ref_pos, ref_vel, ref_acc, FORMATION,
                                         consensus.COOPERATIVE_GAINS, consensus.COOPERATIVE_AUTOPILOT_GAINS)
    for k in range(5):
        single = consensus.team_consensus_autopilot(states[k], a[k], B1, ref_pos[k], ref_vel[k], ref_acc[k], FORMATION,
                                              consensus.COOPERATIVE_GAINS, consensus.COOPERATIVE_AUTOPILOT_GAINS)
        np.testing.assert_allclose(batch[k], single, rtol=1e-12)


def test_invalid_inputs_name_the_argument():
    ref = (np.zeros(3), np.ones(3), np.zeros(3))
    with pytest.raises(ValueError, match="state"):
        backstepping.backstepping_autopilot(np.zeros(5), *ref, backstepping.CASE1_GAINS, (10, 10, 10))
    with pytest.raises(ValueError, match="c "):
        backstepping.backstepping_autopilot(CHASER_31, *ref, backstepping.CASE1_GAINS, (10, 10))
    with pytest.raises(ValueError, match="c1"):
        backstepping.backstepping_acceleration(CHASER_31, *ref, backstepping.CASE2_GAINS, -1.0)
    with pytest.raises(ValueError, match="A "):
        consensus.team_consensus_autopilot(CHASERS_42, A2, B1, *ref, np.zeros((3, 3)), consensus.COOPERATIVE_GAINS, (1, 1, 1))
    with pytest.raises(ValueError, match="A must be finite and non-negative"):
        consensus.team_consensus_autopilot(CHASERS_42, -A1, B1, *ref, np.zeros((3, 3)), consensus.COOPERATIVE_GAINS, (1, 1, 1))
    with pytest.raises(ValueError, match="feedforward"):
        consensus.team_consensus_autopilot(CHASERS_42, A1, B1, *ref, np.zeros((3, 3)), consensus.COOPERATIVE_GAINS, (1, 1, 1),
                                     feedforward="oracle")
    with pytest.raises(ValueError, match="ff_vel"):
        consensus.team_consensus_autopilot(CHASERS_42, A1, B1, *ref, np.zeros((3, 3)), consensus.COOPERATIVE_GAINS, (1, 1, 1),
                                     feedforward="estimate")
    with pytest.raises(ValueError, match="neighbors"):
        consensus.consensus_autopilot(CHASERS_42[0], CHASERS_42, np.ones(2), 1.0, *ref, *ref[1:], np.zeros(3),
                                np.zeros((3, 3)), consensus.COOPERATIVE_GAINS, (1, 1, 1))


# ---------------------------------------------------------------------------------------------
# Distributed target-velocity estimate (beyond the thesis)
# ---------------------------------------------------------------------------------------------
def iterate_estimate(a, b, ref_vel0, ref_acc, steps):
    """Run the team estimator from zero against a constant-acceleration reference."""
    n = len(b)
    vel_hat, acc_hat = np.zeros((n, 3)), np.zeros((n, 3))
    errors = []
    for k in range(steps):
        ref_vel = ref_vel0 + k * T * ref_acc
        vel_hat, acc_hat = consensus.team_target_estimate(vel_hat, acc_hat, a, b, ref_vel, ref_acc, T)
        errors.append(max(np.abs(vel_hat - ref_vel).max(), np.abs(acc_hat - ref_acc).max()))
    return np.array(errors)


@pytest.mark.parametrize("graph", ["topology1", "topology2"])
def test_estimate_converges_at_the_jacobi_rate(graph):
    a, b = {"topology1": (A1, B1), "topology2": (A2, B2)}[graph]
    rho = np.abs(np.linalg.eigvals(a / (a.sum(1) + b)[:, None])).max()  # Jacobi iteration matrix
    assert rho < 1.0  # every node reachable from the pinned one (measured 0.76 and 0.79)
    errors = iterate_estimate(a, b, np.array([12.0, 3.0, -1.0]), np.array([0.2, -0.1, 0.05]), 120)
    assert errors[-1] < 1e-9
    k = np.arange(1, len(errors) + 1)
    assert np.all(errors <= 50.0 * rho**k + 1e-12)
    # "within a few steps": below 1 % of the first step's error after (measured) 18 / 21 steps
    assert np.argmax(errors < 0.01 * errors[0]) + 1 <= 25


def test_estimate_on_a_chain_is_exact_after_n_steps():
    a, b = chain(5)
    errors = iterate_estimate(a, b, np.array([12.0, 3.0, -1.0]), np.array([0.2, -0.1, 0.05]), 8)
    assert errors[3] > 1.0  # the last agent has not heard yet
    assert np.all(errors[4:] < 1e-12)


def test_estimate_tracks_the_maneuvering_thesis_target():
    """Time-varying acceleration: the fixed point lags slightly (measured < 2e-3 m/s after 5 s)."""
    target_model = dyn.target_model()
    tgt = TARGET_42.copy()
    vel_hat, acc_hat = np.zeros((4, 3)), np.zeros((4, 3))
    worst = 0.0
    for k in range(400):
        _, ref_vel, ref_acc = reference(target_model, tgt, maneuvers.THESIS_INPUT(k * T, tgt))
        vel_hat, acc_hat = consensus.team_target_estimate(vel_hat, acc_hat, A2, B2, ref_vel, ref_acc, T)
        if k * T >= 5.0:
            worst = max(worst, np.abs(vel_hat - ref_vel).max())
        tgt = target_model.step(tgt, maneuvers.THESIS_INPUT(k * T, tgt), T)
    assert worst < 2e-3


def test_team_estimate_equals_per_agent_estimate_and_isolated_agents_propagate():
    rng = np.random.default_rng(5)
    a = A2.copy()
    a[3] = 0.0  # agent 3 hears nobody and is unpinned
    vel_hat, acc_hat = rng.normal(size=(4, 3)), rng.normal(size=(4, 3))
    ref_vel, ref_acc = rng.normal(size=3), rng.normal(size=3)
    team_v, team_a = consensus.team_target_estimate(vel_hat, acc_hat, a, B2, ref_vel, ref_acc, T)
    for i in range(4):
        nbr = np.flatnonzero(a[i])
        ref_i = (ref_vel, ref_acc) if B2[i] > 0 else (np.full(3, np.nan),) * 2
        v, acc = consensus.consensus_target_estimate(vel_hat[i], acc_hat[i], vel_hat[nbr], acc_hat[nbr], a[i, nbr], B2[i],
                                               *ref_i, T)
        np.testing.assert_allclose(team_v[i], v, rtol=1e-12)
        np.testing.assert_allclose(team_a[i], acc, rtol=1e-12)
    np.testing.assert_allclose(team_v[3], vel_hat[3] + T * acc_hat[3])
    np.testing.assert_allclose(team_a[3], acc_hat[3])
    with pytest.raises(ValueError, match="dt"):
        consensus.team_target_estimate(vel_hat, acc_hat, a, B2, ref_vel, ref_acc, -T)


def test_a_pinned_agent_with_a_nan_reference_fails_loudly():
    """Only unpinned agents may pass NaN for the reference; a pinned one must not be silently zeroed."""
    nan_ref = (np.full(3, np.nan),) * 3
    cmd = consensus.team_consensus_autopilot(CHASERS_42, A1, B1, *nan_ref, np.zeros((3, 3)), consensus.COOPERATIVE_GAINS,
                                       consensus.COOPERATIVE_AUTOPILOT_GAINS)
    assert np.all(np.isnan(cmd[0]))
