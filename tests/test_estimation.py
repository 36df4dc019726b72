"""Continuous-discrete EKFs (Sections 3.2, 3.3, 4.3): Jacobians, update algebra, consistency.

The NEES checks are Monte Carlo runs vectorised over the batch axis: the truth is simulated
with noise whose covariance equals the filter's continuous-time density (exact
Ornstein-Uhlenbeck / Wiener increments per fine step, exact colored-noise discretisation),
initial estimate errors are drawn from P0, and the run-averaged NEES must lie in the two-sided
95 % chi-square band at >= 90 % of the update times.

The coverage of one seeded experiment is itself random, and widely so, because the NEES is
strongly correlated in time (the chaser's position gain is ~0.002 per update, i.e. a memory of
~25 s). Seed sweeps (100 runs each) gave a mean coverage of 0.93-0.95 for every filter here, with
5-25 % of seeds below 0.9 and a grand-mean NEES within 1-2 % of the dimension. So a failure at a new
seed is not by itself evidence of a bug; a grand-mean NEES that drifts from the dimension is.
"""

import numpy as np
import pytest
from scipy import linalg, stats

from uav_pursuit_env.estimation import consistency as cons
from uav_pursuit_env.estimation import derivative
from uav_pursuit_env.estimation import kinematics
from uav_pursuit_env.estimation import models
from uav_pursuit_env.estimation import ekf as est
from uav_pursuit_env.estimation import fusion
from uav_pursuit_env.estimation.kalman import kalman_update
from uav_pursuit_env.estimation.linalg import symmetrize
from uav_pursuit_env.estimation.filter_bank import NavigationFilters
from uav_pursuit_env.estimation.literal import ThesisTargetFilter
from uav_pursuit_env.estimation.target_filters import TARGET_FILTERS, target_filter_kind
from uav_pursuit_env.estimation.tracker import TargetTracker
from uav_pursuit_env.scenarios import EstimationConfig, make_scenario
from uav_pursuit_env.scenarios.config import TARGET_FILTER_NAMES
from uav_pursuit_env.sim.state import CHI, GAMMA, wrap_angle
from uav_pursuit_env.sim.dynamics import Model, VehicleModel, target_model
from uav_pursuit_env.sim.sensors import GPS_IMU_WHITE_VARIANCE, SEEKER_WHITE_VARIANCE, seeker_h

T = 0.05  # control / measurement period (Section 3.2: 20 Hz for 20 s)
STEPS = 400
DEG5 = np.deg2rad(5.0) ** 2
THESIS_TARGET_X0 = np.array([100.0, 100.0, 100.0, 10.0, np.deg2rad(12.0), np.deg2rad(12.0)])
THESIS_CHASER_X0 = np.array([50.0, 50.0, 50.0, 8.0, np.deg2rad(10.0), np.deg2rad(10.0)])
THESIS_TARGET_INPUT = np.array([12.0, 0.2, 0.2])
#: Section 3.2's initial estimate offsets (5 m, 1 m/s, 5 deg) read as one-sigma values.
TEXT_P0 = np.array([25.0, 25.0, 25.0, 1.0, DEG5, DEG5])


# ------------------------------------------------------------------------------------------
# helpers
# ------------------------------------------------------------------------------------------
def central_difference(f, x, eps=1e-6, angle_outputs=()):
    """d f / d x by central differences at one point; angle outputs differenced with wrapping."""
    cols = []
    for k in range(x.size):
        dx = np.zeros_like(x)
        dx[k] = eps * max(1.0, abs(x[k]))
        diff = f(x + dx) - f(x - dx)
        if angle_outputs:
            diff[list(angle_outputs)] = wrap_angle(diff[list(angle_outputs)])
        cols.append(diff / (2 * dx[k]))
    return np.stack(cols, axis=-1)


def relative_error(analytic, numeric):
    return np.linalg.norm(analytic - numeric) / max(np.linalg.norm(numeric), 1e-300)


def random_vehicle_states(rng, n):
    """Random states with chi near +-pi and gamma near +-80 deg among them."""
    states = np.column_stack(
        (
            rng.uniform(-200, 200, (n, 3)),
            rng.uniform(5, 20, n),
            rng.uniform(-1.2, 1.2, n),
            rng.uniform(-np.pi, np.pi, n),
        )
    )
    states[0, CHI] = np.pi - 1e-3
    states[1, CHI] = -np.pi + 1e-3
    states[2, GAMMA] = np.deg2rad(80.0)
    states[3, GAMMA] = -np.deg2rad(80.0)
    states[4, [GAMMA, CHI]] = np.deg2rad(80.0), np.pi - 1e-3
    return states


def chaser_vehicle(gain=100.0):
    """Section 3.2's chaser autopilot, c1 = c2 = c3 = 100."""
    return VehicleModel("autopilot", gains=(gain, gain, gain), substeps=1)


def noise_variance_per_step(vehicle, q, h):
    """Exact variance over ``h`` of the (v, gamma, chi) channels driven by white noise of density q.

    First-order channels (rate c) are Ornstein-Uhlenbeck: q (1 - exp(-2 c h)) / (2 c); Eq. 2.6's
    gamma and chi have no restoring term (Wiener): q h.
    """
    gains = np.asarray(vehicle.gains, dtype=float)
    rates = gains if vehicle.model is Model.AUTOPILOT else np.array([gains[0], 0.0, 0.0])
    safe = np.where(rates > 0, rates, 1.0)
    return np.where(rates > 0, q * -np.expm1(-2 * rates * h) / (2 * safe), q * h)


def propagate_truth(rng, vehicle, state, command, q, dt=T, fine=10):
    """Truth over ``dt``: RK4 steps of the model plus noise consistent with the density q."""
    h = dt / fine
    std = np.sqrt(noise_variance_per_step(vehicle, np.asarray(q, dtype=float), h))
    for _ in range(fine):
        state = vehicle.step(state, command, h)
        state[..., 3:] += rng.standard_normal(state.shape[:-1] + (3,)) * std
    state[..., CHI] = wrap_angle(state[..., CHI])
    return state


def state_error(truth, estimate):
    e = truth - estimate
    e[..., [GAMMA, CHI]] = wrap_angle(e[..., [GAMMA, CHI]])
    return e


def coverage(nees_runs, dof):
    """Fraction of update times whose run-averaged NEES lies in the 95 % band; nees_runs (K, runs)."""
    lo, hi = cons.chi2_band(dof, nees_runs.shape[1])
    mean = nees_runs.mean(axis=1)
    return float(np.mean((mean >= lo) & (mean <= hi))), mean


def chaser_command(t):
    """A slowly varying chaser command [v_c, gamma_c, chi_c] (known to the chaser's filter)."""
    return np.array([10.0 + 0.5 * np.sin(0.3 * t), np.deg2rad(10.0), np.deg2rad(10.0 + 20.0 * np.sin(0.2 * t))])


# ------------------------------------------------------------------------------------------
# Jacobians
# ------------------------------------------------------------------------------------------
def process_cases():
    target = models.VehicleProcessModel()
    unknown = models.UnknownInputTargetModel()
    chaser = models.VehicleProcessModel(vehicle=chaser_vehicle(7.0), process_noise=(1.0, 1e-4, 1e-4))
    return {
        "target_known_input": (target, 6, "input"),
        "target_unknown_input": (unknown, 9, None),
        "chaser": (chaser, 6, "chaser"),
        "target_colored_9": (models.ColoredNoiseAugmentedModel(target, (0.5, 1.0, 2.0), (4.0, 1e-4, 1e-4)), 9, "input"),
        "chaser_colored_12": (
            models.ColoredNoiseAugmentedModel(chaser, (2.0,) * 6, (2, 2, 2, 1, 1e-4, 1e-4)),
            12,
            "chaser",
        ),
        "unknown_colored_12": (models.ColoredNoiseAugmentedModel(unknown, (1.0, 2.0, 3.0), (4.0, 1e-4, 1e-4)), 12, None),
        "joint_target_chaser": (models.StackedProcessModel((target, chaser)), 12, "joint"),
    }


@pytest.mark.parametrize("name", list(process_cases()))
def test_process_jacobian_matches_central_differences(name):
    model, n, kind = process_cases()[name]
    assert model.dim == n
    rng = np.random.default_rng(0)
    vehicles = random_vehicle_states(rng, 10)
    for k, vs in enumerate(vehicles):
        x = np.concatenate((vs, rng.uniform(-1, 1, n - 6)))
        if name.startswith("target_unknown") or name.startswith("unknown"):
            x[6:9] = rng.uniform(5, 15), rng.uniform(-1, 1), rng.uniform(-1, 1)
        if kind == "input":
            command = np.array([rng.uniform(5, 15), rng.uniform(-1, 1), rng.uniform(-1, 1)])
        elif kind == "chaser":  # course command close to chi: no wrap discontinuity inside the FD step
            command = np.array([rng.uniform(5, 15), rng.uniform(-0.5, 0.5), vs[CHI] + 0.3])
        elif kind == "joint":
            x[6:12] = random_vehicle_states(rng, 10)[(k + 3) % 10]
            command = (np.array([12.0, 0.3, -0.2]), np.array([11.0, 0.1, x[6 + CHI] - 0.2]))
        else:
            command = None
        numeric = central_difference(lambda s: model.rhs(s, command), x)
        analytic = model.jacobian(x, command)
        assert analytic.shape == (n, n)
        assert relative_error(analytic, numeric) < 1e-6, (name, k)


def test_unknown_input_jacobian_has_input_columns():
    """The input columns are what distinguish the 9-state model; check them explicitly."""
    model = models.UnknownInputTargetModel(vehicle=target_model(gains=(2.0, 1.0, 1.0)))
    x = np.array([0.0, 0.0, 0.0, 10.0, 0.3, 1.0, 12.0, 0.2, 0.1])
    jac = model.jacobian(x)
    assert jac[3, models.INPUT_V] == 2.0
    assert jac[CHI, models.INPUT_AH] == pytest.approx(1.0 / (10.0 * np.cos(0.3)))
    assert jac[GAMMA, models.INPUT_AV] == pytest.approx(0.1)
    assert np.all(jac[6:] == 0.0)


def seeker_states(rng, sensor):
    """Target states whose line of sight from ``sensor`` includes azimuth near +-pi."""
    states = random_vehicle_states(rng, 8)
    states[0, :3] = sensor + np.array([-150.0, 1e-3, 20.0])  # azimuth just below pi
    states[1, :3] = sensor + np.array([-150.0, -1e-3, -20.0])  # just above -pi
    states[2, :3] = sensor + np.array([30.0, 40.0, 150.0])  # steep elevation
    return states


@pytest.mark.parametrize("sensor", [np.zeros(3), np.array([40.0, -25.0, 60.0])], ids=["ground", "onboard"])
def test_seeker_jacobian_matches_central_differences(sensor):
    rng = np.random.default_rng(1)
    model = models.SeekerMeasurementModel()
    for x in seeker_states(rng, sensor):
        h = lambda s: model.predict(s, sensor_position=sensor)[0]  # noqa: E731
        numeric = central_difference(h, x, angle_outputs=(1, 2))
        z, H, R = model.predict(x, sensor_position=sensor)
        assert H.shape == (3, 6) and R.shape == (3, 3)
        assert relative_error(H, numeric) < 1e-6
        # dependence on the sensor position: d h / d p_sensor = -H_p
        h_of_sensor = lambda p: model.predict(x, sensor_position=p)[0]  # noqa: E731
        numeric_sensor = central_difference(h_of_sensor, sensor.copy(), angle_outputs=(1, 2))
        assert relative_error(-H[:, :3], numeric_sensor) < 1e-6


def test_onboard_seeker_adds_sensor_covariance_to_r():
    model = models.SeekerMeasurementModel()
    x = np.array([100.0, 50.0, 30.0, 10.0, 0.1, 0.2])
    sensor = np.array([10.0, 20.0, 5.0])
    Ps = np.array([[2.0, 0.3, 0.0], [0.3, 1.0, 0.1], [0.0, 0.1, 0.5]])
    _, H, R0 = model.predict(x, sensor_position=sensor)
    _, _, R1 = model.predict(x, sensor_position=sensor, sensor_covariance=Ps)
    Hs = -H[:, :3]
    np.testing.assert_allclose(R1, R0 + Hs @ Ps @ Hs.T, rtol=1e-12)


def test_joint_seeker_jacobian_includes_sensor_state_columns():
    rng = np.random.default_rng(2)
    model = models.StackedMeasurementModel(
        (models.SeekerMeasurementModel(sensor_state_index=6), models.GpsImuMeasurementModel(state_offset=6))
    )
    assert model.angle_components == (1, 2, 7, 8)
    for k in range(6):
        chaser = random_vehicle_states(rng, 6)[k]
        target = seeker_states(rng, chaser[:3])[k]
        x = np.concatenate((target, chaser))
        numeric = central_difference(lambda s: model.predict(s)[0], x, angle_outputs=(1, 2, 7, 8))
        z, H, R = model.predict(x)
        assert H.shape == (9, 12) and R.shape == (9, 9)
        assert relative_error(H, numeric) < 1e-6


@pytest.mark.parametrize("base", ["seeker", "gps"])
def test_colored_measurement_jacobian(base):
    rng = np.random.default_rng(3)
    model = models.ColoredMeasurementModel(
        models.SeekerMeasurementModel() if base == "seeker" else models.GpsImuMeasurementModel()
    )
    m = model.dim
    for vs in seeker_states(rng, np.zeros(3)):
        x = np.concatenate((vs, rng.normal(0, 0.5, m)))
        angles = model.angle_components
        numeric = central_difference(lambda s: model.predict(s)[0], x, angle_outputs=angles)
        z, H, _ = model.predict(x)
        assert H.shape == (m, 6 + m)
        assert relative_error(H, numeric) < 1e-6
        np.testing.assert_array_equal(H[:, 6:], np.eye(m))


# ------------------------------------------------------------------------------------------
# update and predict algebra
# ------------------------------------------------------------------------------------------
def random_spd(rng, shape, n, scale=1.0):
    A = rng.normal(size=shape + (n, n))
    return scale * (A @ np.swapaxes(A, -1, -2) + n * np.eye(n))


def test_joseph_update_equals_standard_update_for_optimal_gain():
    rng = np.random.default_rng(4)
    B, n, m = 64, 9, 3
    P = random_spd(rng, (B,), n, 10.0)
    H = rng.normal(size=(B, m, n))
    R = random_spd(rng, (B,), m, 0.1)
    x = rng.normal(size=(B, n))
    z = rng.normal(size=(B, m))
    z_pred = rng.normal(size=(B, m))
    res = est.cd_ekf_update(x, P, z, z_pred, H, R)
    # reference: textbook K with an explicit inverse and the short form (I - K H) P
    S = H @ P @ np.swapaxes(H, -1, -2) + R
    K = P @ np.swapaxes(H, -1, -2) @ np.linalg.inv(S)
    P_std = (np.eye(n) - K @ H) @ P
    scale = np.max(np.abs(P))
    assert np.max(np.abs(res.covariance - P_std)) / scale < 1e-10
    np.testing.assert_allclose(res.state, x + np.einsum("bij,bj->bi", K, z - z_pred), rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(res.innovation_covariance, S, rtol=1e-12)
    np.testing.assert_array_equal(res.covariance, np.swapaxes(res.covariance, -1, -2))
    assert np.all(np.linalg.eigvalsh(res.covariance) > 0)


def test_joseph_update_stays_positive_definite_with_tiny_r():
    """Near-perfect measurements: the short form loses definiteness in floating point, Joseph does not."""
    rng = np.random.default_rng(5)
    n = 6
    P = random_spd(rng, (200,), n, 1e4)
    H = np.broadcast_to(np.eye(n), (200, n, n))
    R = np.broadcast_to(1e-10 * np.eye(n), (200, n, n))
    res = est.cd_ekf_update(np.zeros((200, n)), P, np.zeros((200, n)), np.zeros((200, n)), H, R)
    assert np.all(np.linalg.eigvalsh(res.covariance) > 0)
    np.testing.assert_array_equal(res.covariance, np.swapaxes(res.covariance, -1, -2))


def test_the_ekf_and_the_intersection_are_the_one_kalman_update():
    """cd_ekf_update and the intersection's reference are kalman_update bit for bit; its Joseph
    form holds for any gain and its transition is I - K H."""
    rng = np.random.default_rng(6)
    B, n, m = 16, 9, 6
    P = random_spd(rng, (B,), n, 10.0)
    H = rng.normal(size=(B, m, n))
    R = random_spd(rng, (B,), m, 0.1)
    x, y = rng.normal(size=(B, n)), rng.normal(size=(B, m))
    HP = H @ P
    S = symmetrize(HP @ np.swapaxes(H, -1, -2) + R)
    step = kalman_update(x, P, y, H, R, S, HP)
    res = est.cd_ekf_update(x, P, y, np.zeros((B, m)), H, R)
    np.testing.assert_array_equal(res.state, step.state)
    np.testing.assert_array_equal(res.covariance, symmetrize(step.joseph))
    np.testing.assert_array_equal(res.gain, step.gain)
    np.testing.assert_array_equal(step.transition, np.eye(n) - step.gain @ H)
    K = rng.normal(size=(B, n, m))  # any gain: the Joseph form is a covariance
    A = np.eye(n) - K @ H
    np.testing.assert_allclose(A @ P @ np.swapaxes(A, -1, -2) + K @ R @ np.swapaxes(K, -1, -2),
                               symmetrize(step.joseph) + (K - step.gain) @ S @ np.swapaxes(K - step.gain, -1, -2),
                               rtol=1e-9, atol=1e-9 * np.abs(P).max())

    k = 6
    z, Rz = rng.normal(size=(B, k)), random_spd(rng, (B,), k)
    x_f, P_f, G, ok = np.empty((B, n)), np.empty((B, n, n)), np.empty((B, n, n)), np.empty(B, dtype=bool)
    fusion.intersect_rows.reference(x, P, z, Rz, x_f, P_f, G, ok)
    assert ok.all()
    w = fusion.intersection_weight(P, np.eye(k, n), Rz)[:, None, None]
    Pa, Rb = P / w, Rz / np.maximum(1.0 - w, 1e-12)
    fused = kalman_update(x, Pa, z - x[:, :k], np.eye(k, n), Rb, Pa[:, :k, :k] + Rb, Pa[:, :k, :])
    np.testing.assert_array_equal(x_f, fused.state)
    np.testing.assert_array_equal(P_f, symmetrize(fused.joseph))
    np.testing.assert_array_equal(G, fused.transition)


def test_azimuth_innovation_is_wrapped():
    az_pred = -np.pi + 0.01
    x = np.array([100.0 * np.cos(az_pred), 100.0 * np.sin(az_pred), 0.0, 10.0, 0.0, 0.0])
    ekf = est.ContinuousDiscreteEKF(models.VehicleProcessModel(), models.SeekerMeasurementModel(), x, np.eye(6))
    res = ekf.update(np.array([100.0, np.pi - 0.01, 0.0]))
    assert res.innovation[1] == pytest.approx(-0.02, abs=1e-12)
    # the state moved the short way: a tiny azimuth change, not a 2 pi swing
    assert abs(wrap_angle(np.arctan2(ekf.state[1], ekf.state[0]) - az_pred)) < 0.02


def test_course_state_is_wrapped_after_update():
    x = np.array([0.0, 0.0, 0.0, 10.0, 0.0, np.pi - 0.01])
    ekf = est.ContinuousDiscreteEKF(
        models.VehicleProcessModel(vehicle=chaser_vehicle()), models.GpsImuMeasurementModel(), x, np.eye(6)
    )
    ekf.update(np.array([0.0, 0.0, 0.0, 10.0, 0.0, -np.pi + 0.03]))  # 0.04 rad further on, across pi
    assert -np.pi < ekf.state[CHI] <= np.pi
    assert wrap_angle(ekf.state[CHI] - (np.pi - 0.01)) == pytest.approx(0.04, abs=1e-3)


def test_alias_guard_maps_to_principal_branch_with_same_velocity():
    from uav_pursuit_env.sim.state import velocity

    rng = np.random.default_rng(6)
    x = np.column_stack(
        (np.zeros((6, 3)), np.full(6, 10.0), np.deg2rad([100, 170, -95, -179, 30, -89]), rng.uniform(-3, 3, 6))
    )
    P = random_spd(rng, (6,), 6)
    x2, P2 = est.alias_guard(x, P)
    assert np.all(np.abs(x2[:, GAMMA]) <= np.pi / 2)
    np.testing.assert_allclose(velocity(x2), velocity(x), atol=1e-12)
    moved = np.abs(x[:, GAMMA]) > np.pi / 2
    np.testing.assert_array_equal(x2[~moved], x[~moved])
    J = np.diag([1, 1, 1, 1, -1, 1.0])
    np.testing.assert_allclose(P2[moved], J @ P[moved] @ J.T, rtol=1e-14)
    np.testing.assert_array_equal(P2[~moved], P[~moved])


def test_alias_guard_unknown_input_keeps_inertial_acceleration():
    x = np.array([0.0, 0.0, 0.0, 10.0, np.deg2rad(110.0), 0.4, 12.0, 0.3, -0.2])
    P = np.eye(9)
    x2, P2 = est.alias_guard(x, P, flip=(models.INPUT_AH, models.INPUT_AV))
    assert abs(x2[GAMMA]) <= np.pi / 2
    for a, b in zip(kinematics.target_kinematics(x), kinematics.target_kinematics(x2)):
        np.testing.assert_allclose(a, b, atol=1e-12)
    np.testing.assert_array_equal(np.diag(P2), np.ones(9))


def test_filter_update_keeps_gamma_in_principal_range():
    x = np.array([0.0, 0.0, 0.0, 10.0, np.deg2rad(85.0), 0.5])
    ekf = est.ContinuousDiscreteEKF(
        models.VehicleProcessModel(vehicle=chaser_vehicle()), models.GpsImuMeasurementModel(), x, np.eye(6)
    )
    # a gamma measurement beyond 90 deg (mirror branch) pulls the estimate past pi/2
    ekf.update(np.array([0.0, 0.0, 0.0, 10.0, np.deg2rad(100.0), 0.5]))
    assert np.abs(ekf.state[GAMMA]) <= np.pi / 2
    assert ekf.state[GAMMA] == pytest.approx(np.pi - np.deg2rad(100.0), abs=np.deg2rad(0.5))
    assert wrap_angle(ekf.state[CHI] - (0.5 + np.pi)) == pytest.approx(0.0, abs=1e-6)
    assert np.all(np.linalg.eigvalsh(ekf.covariance) > 0)


def test_predict_through_missing_measurements_and_valid_mask():
    model = models.VehicleProcessModel()
    x0 = np.tile(THESIS_TARGET_X0, (3, 1))
    ekf = est.ContinuousDiscreteEKF(model, models.SeekerMeasurementModel(), x0, np.diag(TEXT_P0), substeps=2)
    traces = [np.trace(ekf.covariance[0, :3, :3])]
    for _ in range(4):  # 0.2 s without measurements
        ekf.predict(THESIS_TARGET_INPUT, T)
        traces.append(np.trace(ekf.covariance[0, :3, :3]))
    assert np.all(np.diff(traces) > 0)
    # one predict over 4 T matches four predicts over T (the RK4 error is tiny here)
    once = est.ContinuousDiscreteEKF(model, models.SeekerMeasurementModel(), x0, np.diag(TEXT_P0), substeps=8)
    once.predict(THESIS_TARGET_INPUT, 4 * T)
    np.testing.assert_allclose(once.state, ekf.state, rtol=1e-9)
    np.testing.assert_allclose(once.covariance, ekf.covariance, rtol=1e-7, atol=1e-9)
    # only filter 1 receives a measurement; the others keep their prior (their z is NaN)
    prior_x, prior_P = ekf.state.copy(), ekf.covariance.copy()
    z = np.full((3, 3), np.nan)
    z[1] = seeker_h(prior_x[1, :3]) + np.array([1.0, 0.01, -0.01])
    ekf.update(z, valid=np.array([False, True, False]))
    np.testing.assert_array_equal(ekf.state[[0, 2]], prior_x[[0, 2]])
    np.testing.assert_array_equal(ekf.covariance[[0, 2]], prior_P[[0, 2]])
    assert np.trace(ekf.covariance[1]) < np.trace(prior_P[1])


def test_riccati_propagation_matches_exact_discretisation():
    """Linear model: the coupled RK4 must reproduce P(dt) = Phi P Phi^T + Qd (Van Loan), Q a density."""
    rng = np.random.default_rng(7)
    n = 4
    F = rng.normal(size=(n, n)) - 2 * np.eye(n)
    GQG = random_spd(rng, (), n, 0.3)
    P0 = random_spd(rng, (), n)
    x0 = rng.normal(size=n)
    dt = 0.2
    phi = linalg.expm(F * dt)
    van_loan = linalg.expm(np.block([[-F, GQG], [np.zeros((n, n)), F.T]]) * dt)
    Qd = van_loan[n:, n:].T @ van_loan[:n, n:]
    P_exact = phi @ P0 @ phi.T + Qd
    errors = []
    for substeps in (20, 40):
        x1, P1 = est.cd_ekf_predict(x0, P0, lambda x: x @ F.T, lambda x: F, GQG, dt, substeps=substeps)
        np.testing.assert_allclose(x1, phi @ x0, rtol=1e-8)
        errors.append(relative_error(P1, P_exact))
    assert errors[1] < 1e-8
    assert errors[0] / errors[1] > 12.0  # fourth order: halving the step divides the error by ~16


def test_batched_filter_matches_single_filters():
    rng = np.random.default_rng(8)
    B = 5
    x0 = THESIS_TARGET_X0 + rng.normal(size=(B, 6)) * np.sqrt(TEXT_P0)
    P0 = random_spd(rng, (B,), 6, 0.5)
    u = THESIS_TARGET_INPUT + rng.normal(size=(B, 3)) * 0.1
    z = seeker_h(x0[:, :3]) + rng.normal(size=(B, 3)) * 0.01
    batch = est.ContinuousDiscreteEKF(models.VehicleProcessModel(), models.SeekerMeasurementModel(), x0, P0)
    batch.predict(u, T)
    batch_res = batch.update(z)
    for b in range(B):
        single = est.ContinuousDiscreteEKF(models.VehicleProcessModel(), models.SeekerMeasurementModel(), x0[b], P0[b])
        single.predict(u[b], T)
        res = single.update(z[b])
        np.testing.assert_allclose(single.state, batch.state[b], rtol=1e-12)
        np.testing.assert_allclose(single.covariance, batch.covariance[b], rtol=1e-10, atol=1e-14)
        np.testing.assert_allclose(res.innovation, batch_res.innovation[b], rtol=1e-10, atol=1e-14)


def test_bad_inputs_raise_with_argument_names():
    with pytest.raises(ValueError, match="covariance"):
        est.cd_ekf_update(np.zeros(6), np.eye(5), np.zeros(3), np.zeros(3), np.zeros((3, 6)), np.eye(3))
    with pytest.raises(ValueError, match="measurement_jacobian"):
        est.cd_ekf_update(np.zeros(6), np.eye(6), np.zeros(3), np.zeros(3), np.zeros((3, 5)), np.eye(3))
    with pytest.raises(ValueError, match="substeps"):
        est.cd_ekf_predict(np.zeros(2), np.eye(2), lambda x: x, lambda x: np.eye(2), np.eye(2), 0.1, substeps=0)
    with pytest.raises(ValueError, match="process_noise"):
        models.VehicleProcessModel(process_noise=(1.0, -1.0, 1.0))
    with pytest.raises(ValueError, match="acceleration model"):
        models.UnknownInputTargetModel(vehicle=VehicleModel("autopilot"))
    with pytest.raises(ValueError, match="state must have 6"):
        est.ContinuousDiscreteEKF(models.VehicleProcessModel(), models.SeekerMeasurementModel(), np.zeros(9), np.eye(9))
    with pytest.raises(ValueError, match="command"):
        models.VehicleProcessModel().rhs(THESIS_TARGET_X0, None)
    with pytest.raises(ValueError, match="noise_covariance"):
        models.SeekerMeasurementModel(noise_covariance=(1.0, 1e-4))


# ------------------------------------------------------------------------------------------
# derivatives and kinematics
# ------------------------------------------------------------------------------------------
def test_differentiator_recovers_ramp_slope_and_thesis_filter_does_not():
    dt = T
    t = np.arange(200) * dt
    slopes = np.array([[1.5, -2.0], [0.3, 4.0]])  # batch (2, 2) of ramps
    signal = 7.0 + slopes[None] * t[:, None, None]
    diff = derivative.DerivativeFilter.differentiator(tau=0.1, dt=dt)
    thesis = derivative.DerivativeFilter.thesis(dt=dt)
    out_diff = np.array([diff(s) for s in signal])
    out_thesis = np.array([thesis(s) for s in signal])
    np.testing.assert_allclose(out_diff[-1], slopes, rtol=1e-9)  # bilinear: exact at steady state
    assert np.max(np.abs(out_diff[0])) == 0.0  # started at the steady state of the first sample
    # ERRATA: (0.1 s + 55)/(s + 50) has DC gain 1.1 -- its output tracks 1.1 x signal, not the slope
    assert thesis.dc_gain == pytest.approx(1.1)
    assert np.all(np.abs(out_thesis[-1] - slopes) > 5.0)


def test_thesis_filter_steady_state_on_ramp():
    """H(s) = (q s + r)/(s + p) on a ramp u = a + b t: y -> (r/p) u + (q/p - r/p^2) b (final-value theorem)."""
    q, r, p = 0.1, 55.0, 50.0
    f = derivative.DerivativeFilter.thesis(dt=T)
    t = np.arange(400) * T
    u = 3.0 + 2.0 * t
    y = np.array([f(np.array([v])) for v in u])[:, 0]
    np.testing.assert_allclose(y[-1], (r / p) * u[-1] + (q / p - r / p**2) * 2.0, rtol=1e-9)
    assert abs(y[-1] - 2.0) > 40.0  # nowhere near the derivative 2.0


def test_differentiator_on_sine_and_bad_arguments():
    f = derivative.DerivativeFilter.differentiator(tau=0.05, dt=0.01)
    w = 1.0
    t = np.arange(3000) * 0.01
    y = np.array([f(np.sin(w * tk)) for tk in t])
    # |H(jw)| = w / sqrt(1 + (w tau)^2) for the continuous filter; the bilinear map warps little here
    amplitude = np.max(np.abs(y[-700:]))
    assert amplitude == pytest.approx(w / np.sqrt(1 + (w * 0.05) ** 2), rel=2e-3)
    with pytest.raises(ValueError, match="tau"):
        derivative.DerivativeFilter.differentiator(tau=0.0)
    with pytest.raises(ValueError, match="signal"):
        f(np.zeros(2))


def test_target_kinematics_matches_trajectory_derivatives():
    vehicle = target_model(substeps=1)
    x = np.array([10.0, -20.0, 30.0, 11.0, 0.3, 2.5])
    u = np.array([12.0, 0.5, -0.3])
    h = 1e-4
    pos, vel, acc = kinematics.target_kinematics(x, u)
    fwd, bwd = vehicle.step(x, u, h), vehicle.step(x, u, -h)
    np.testing.assert_array_equal(pos, x[:3])
    np.testing.assert_allclose(vel, (fwd[:3] - bwd[:3]) / (2 * h), rtol=1e-7)
    np.testing.assert_allclose(acc, (fwd[:3] - 2 * x[:3] + bwd[:3]) / h**2, rtol=1e-4)
    # the 9-state estimate carries its own input
    for a, b in zip(kinematics.target_kinematics(np.concatenate((x, u))), (pos, vel, acc)):
        np.testing.assert_allclose(a, b, rtol=1e-14)


# ------------------------------------------------------------------------------------------
# NEES / NIS helpers
# ------------------------------------------------------------------------------------------
def test_nees_nis_and_chi2_band():
    rng = np.random.default_rng(9)
    P = random_spd(rng, (20,), 6)
    e = rng.normal(size=(20, 6))
    expected = np.einsum("bi,bij,bj->b", e, np.linalg.inv(P), e)
    np.testing.assert_allclose(cons.nees(e, P), expected, rtol=1e-10)
    np.testing.assert_allclose(cons.nis(e[:, :3], P[:, :3, :3]), np.einsum(
        "bi,bij,bj->b", e[:, :3], np.linalg.inv(P[:, :3, :3]), e[:, :3]), rtol=1e-10)
    lo, hi = cons.chi2_band(6, 50)
    assert lo == pytest.approx(stats.chi2.ppf(0.025, 300) / 50)
    assert hi == pytest.approx(stats.chi2.ppf(0.975, 300) / 50)
    assert lo < 6 < hi
    # a consistent sample: the run-averaged NEES of true N(0, P) draws falls in the band ~95 % of the time
    L = np.linalg.cholesky(P[0])
    draws = np.einsum("ij,tkj->tki", L, rng.normal(size=(2000, 50, 6)))
    averaged = cons.nees(draws, P[0]).mean(axis=1)
    assert np.mean((averaged >= lo) & (averaged <= hi)) == pytest.approx(0.95, abs=0.015)
    with pytest.raises(ValueError, match="confidence"):
        cons.chi2_band(6, 50, confidence=1.5)
    # the quantile without scipy.stats is scipy.stats's own (the outlier gate's threshold too)
    for dof in (1, 3, 6, 9, 300, 600):
        q = np.array([0.0005, 0.025, 0.5, 0.975, 0.99, 0.9995])
        np.testing.assert_allclose(cons.chi2_quantile(q, dof), stats.chi2.ppf(q, dof), rtol=1e-14)


# ------------------------------------------------------------------------------------------
# Monte Carlo consistency (Section 3.2 single-UAV case)
# ------------------------------------------------------------------------------------------
def run_target_ground_site(runs, seed, P0_diag, steps=STEPS):
    """Section 3.2: target Eq. 2.6 (c1 = 1, thesis inputs), literal ground site at the origin (Eq. 2.9)."""
    rng = np.random.default_rng(seed)
    vehicle = target_model(substeps=1)
    q = np.array(models.THESIS_PROCESS_NOISE)
    r_std = np.sqrt(SEEKER_WHITE_VARIANCE)
    truth = np.tile(THESIS_TARGET_X0, (runs, 1))
    x0 = truth + rng.standard_normal((runs, 6)) * np.sqrt(P0_diag)
    ekf = est.ContinuousDiscreteEKF(models.VehicleProcessModel(), models.SeekerMeasurementModel(), x0, np.diag(P0_diag))
    nees_runs, nis_runs = [], []
    for _ in range(steps):
        truth = propagate_truth(rng, vehicle, truth, THESIS_TARGET_INPUT, q)
        ekf.predict(THESIS_TARGET_INPUT, T)
        z = seeker_h(truth[:, :3]) + rng.standard_normal((runs, 3)) * r_std
        z[:, 1] = wrap_angle(z[:, 1])
        res = ekf.update(z)
        nees_runs.append(cons.nees(state_error(truth, ekf.state), ekf.covariance))
        nis_runs.append(cons.nis(res.innovation, res.innovation_covariance))
    return np.array(nees_runs), np.array(nis_runs)


def test_target_ekf_nees_consistency_ground_site():
    """P0 = diag(5 m, 5 m, 5 m, 1 m/s, 5 deg, 5 deg)^2: the text's initial offsets read as 1-sigma.

    The thesis's P0 = I is not used: with 1 rad angle uncertainty some draws start near
    gamma = +-90 deg (Eq. 2.6's 1/cos singularity) or on the mirror branch and diverge, and the
    EKF's linearisation is over-confident for the first ~4 s (P0 = I: coverage 0.0-0.76 over 20
    seeds, mean 0.35).
    """
    nees_runs, nis_runs = run_target_ground_site(100, seed=1, P0_diag=TEXT_P0)
    cov, mean = coverage(nees_runs, 6)
    print(f"target ground-site NEES coverage {cov:.3f}, mean NEES {mean.mean():.2f}")
    assert cov >= 0.9
    nis_cov, _ = coverage(nis_runs, 3)
    assert nis_cov >= 0.9


def run_chaser(runs, seed, P0_diag, steps=STEPS):
    """Sections 3.2 / 4.3: chaser autopilot (Eq. 2.1, c = 100) with its own known command, GPS+IMU."""
    rng = np.random.default_rng(seed)
    vehicle = chaser_vehicle()
    q = np.array(models.THESIS_PROCESS_NOISE)
    r_std = np.sqrt(GPS_IMU_WHITE_VARIANCE)
    truth = np.tile(THESIS_CHASER_X0, (runs, 1))
    x0 = truth + rng.standard_normal((runs, 6)) * np.sqrt(P0_diag)
    ekf = est.ContinuousDiscreteEKF(
        models.VehicleProcessModel(vehicle=vehicle), models.GpsImuMeasurementModel(), x0, np.diag(P0_diag), substeps=10
    )
    nees_runs = []
    for k in range(steps):
        u = chaser_command(k * T)
        truth = propagate_truth(rng, vehicle, truth, u, q)
        ekf.predict(u, T)
        z = truth + rng.standard_normal((runs, 6)) * r_std
        z[:, CHI] = wrap_angle(z[:, CHI])
        ekf.update(z)
        nees_runs.append(cons.nees(state_error(truth, ekf.state), ekf.covariance))
    return np.array(nees_runs)


def test_chaser_ekf_nees_consistency():
    """The thesis's P0 = I works here: GPS+IMU measures every state directly."""
    nees_runs = run_chaser(100, seed=1, P0_diag=np.ones(6))
    cov, mean = coverage(nees_runs, 6)
    print(f"chaser NEES coverage {cov:.3f}, mean NEES {mean.mean():.2f}")
    assert cov >= 0.9


def run_unknown_input_target(runs, seed):
    """9-state target whose input is a random walk in the truth too (density = the filter's)."""
    rng = np.random.default_rng(seed)
    # a_v walks slowly: a faster walk drives some truths to the 85 deg flight-path limit (where the
    # truth is clamped, i.e. leaves the model, and Eq. 2.6 has its 1/cos(gamma) singularity)
    model = models.UnknownInputTargetModel(input_noise=(0.05, 0.01, 0.001))
    vehicle = target_model(substeps=1)
    q = np.array(models.THESIS_PROCESS_NOISE)
    qu = np.array(model.input_noise)
    r_std = np.sqrt(SEEKER_WHITE_VARIANCE)
    P0 = np.concatenate((TEXT_P0, [1.0, 0.1**2, 0.1**2]))
    truth = np.tile(THESIS_TARGET_X0, (runs, 1))
    u = np.tile(THESIS_TARGET_INPUT, (runs, 1))
    x0 = np.concatenate((truth, u), axis=1) + rng.standard_normal((runs, 9)) * np.sqrt(P0)
    ekf = est.ContinuousDiscreteEKF(model, models.SeekerMeasurementModel(), x0, np.diag(P0))
    fine = 10
    nees_runs = []
    for _ in range(STEPS):
        for _ in range(fine):  # input random walk held over each fine step (h = T / fine)
            truth = propagate_truth(rng, vehicle, truth, u, q, dt=T / fine, fine=1)
            u = u + rng.standard_normal((runs, 3)) * np.sqrt(qu * T / fine)
        ekf.predict(None, T)
        z = seeker_h(truth[:, :3]) + rng.standard_normal((runs, 3)) * r_std
        z[:, 1] = wrap_angle(z[:, 1])
        ekf.update(z)
        error = np.concatenate((state_error(truth, ekf.state[:, :6]), u - ekf.state[:, 6:]), axis=1)
        nees_runs.append(cons.nees(error, ekf.covariance))
    return np.array(nees_runs)


def test_unknown_input_target_nees_consistency():
    cov, mean = coverage(run_unknown_input_target(100, seed=11), 9)
    print(f"unknown-input target NEES coverage {cov:.3f}, mean NEES {mean.mean():.2f}")
    assert cov >= 0.9


def run_colored_chaser(runs, seed):
    """Section 3.3 chaser: 12 states [X, Z], GPS+IMU corrupted by first-order colored noise (b = 2)."""
    rng = np.random.default_rng(seed)
    b = np.full(6, 2.0)  # the thesis gives no b; Section 2.6's example uses B = 2
    sigma2 = np.array([2.0, 2.0, 2.0, 1.0, np.deg2rad(0.65) ** 2, np.deg2rad(0.65) ** 2])  # Table 3.5
    r_white = 0.75 * sigma2  # Section 3.3: R_k = 0.75 diag(2, 2, 2, 1, (0.65 deg)^2 x 2)
    vehicle = chaser_vehicle()
    q = np.array(models.THESIS_PROCESS_NOISE)
    model = models.ColoredNoiseAugmentedModel(models.VehicleProcessModel(vehicle=vehicle), b, sigma2)
    meas = models.ColoredMeasurementModel(models.GpsImuMeasurementModel(noise_covariance=r_white))
    P0 = np.concatenate((np.ones(6), sigma2))
    truth = np.tile(THESIS_CHASER_X0, (runs, 1))
    colored = rng.standard_normal((runs, 6)) * np.sqrt(sigma2)  # stationary start
    x0 = np.concatenate((truth + rng.standard_normal((runs, 6)), np.zeros((runs, 6))), axis=1)
    ekf = est.ContinuousDiscreteEKF(model, meas, x0, np.diag(P0), substeps=10)
    decay = np.exp(-b * T)
    nees_runs = []
    for k in range(STEPS):
        u = chaser_command(k * T)
        truth = propagate_truth(rng, vehicle, truth, u, q)
        colored = decay * colored + rng.standard_normal((runs, 6)) * np.sqrt(sigma2 * -np.expm1(-2 * b * T))
        ekf.predict(u, T)
        z = truth + colored + rng.standard_normal((runs, 6)) * np.sqrt(r_white)
        z[:, CHI] = wrap_angle(z[:, CHI])
        ekf.update(z)
        error = np.concatenate((state_error(truth, ekf.state[:, :6]), colored - ekf.state[:, 6:]), axis=1)
        nees_runs.append(cons.nees(error, ekf.covariance))
    return np.array(nees_runs)


def test_colored_noise_chaser_nees_consistency():
    cov, mean = coverage(run_colored_chaser(100, seed=12), 12)
    print(f"colored chaser NEES coverage {cov:.3f}, mean NEES {mean.mean():.2f}")
    assert cov >= 0.9


def run_colored_target(runs, seed):
    """Section 3.3 target: 9 states [X_r, Z_r], seeker corrupted by colored noise (Table 3.4)."""
    rng = np.random.default_rng(seed)
    b = np.full(3, 2.0)
    d065 = np.deg2rad(0.65) ** 2
    sigma2 = np.array([4.0, d065, d065])  # Table 3.4
    r_white = 0.75 * sigma2  # Section 3.3: R_rk = 0.75 diag(4, (0.65 deg)^2 x 2)
    q = 2.0 * np.array([1.0, d065, d065])  # Section 3.3: Q_r = 2 diag(sigma_vgr^2, ...)
    vehicle = target_model(substeps=1)
    model = models.ColoredNoiseAugmentedModel(models.VehicleProcessModel(process_noise=tuple(q)), b, sigma2)
    meas = models.ColoredMeasurementModel(models.SeekerMeasurementModel(noise_covariance=r_white))
    P0 = np.concatenate((TEXT_P0, sigma2))
    truth = np.tile(THESIS_TARGET_X0, (runs, 1))
    colored = rng.standard_normal((runs, 3)) * np.sqrt(sigma2)
    x0 = np.concatenate((truth + rng.standard_normal((runs, 6)) * np.sqrt(TEXT_P0), np.zeros((runs, 3))), axis=1)
    ekf = est.ContinuousDiscreteEKF(model, meas, x0, np.diag(P0))
    decay = np.exp(-b * T)
    nees_runs = []
    for _ in range(STEPS):
        truth = propagate_truth(rng, vehicle, truth, THESIS_TARGET_INPUT, q)
        colored = decay * colored + rng.standard_normal((runs, 3)) * np.sqrt(sigma2 * -np.expm1(-2 * b * T))
        ekf.predict(THESIS_TARGET_INPUT, T)
        z = seeker_h(truth[:, :3]) + colored + rng.standard_normal((runs, 3)) * np.sqrt(r_white)
        z[:, 1] = wrap_angle(z[:, 1])
        ekf.update(z)
        error = np.concatenate((state_error(truth, ekf.state[:, :6]), colored - ekf.state[:, 6:]), axis=1)
        nees_runs.append(cons.nees(error, ekf.covariance))
    return np.array(nees_runs)


def test_colored_noise_target_nees_consistency():
    cov, mean = coverage(run_colored_target(100, seed=13), 9)
    print(f"colored target NEES coverage {cov:.3f}, mean NEES {mean.mean():.2f}")
    assert cov >= 0.9


# ------------------------------------------------------------------------------------------
# onboard seeker: the chaser closes on the target
# ------------------------------------------------------------------------------------------
RANGE_BINS = (0.0, 2.0, 5.0, 10.0, 20.0, 50.0, np.inf)


def run_onboard(runs, seed, steps, joint, closing_speed=16.0):
    """Onboard seeker on a chaser flying pure pursuit of the *estimated* target (Sections 3.2, 4.3).

    ``joint=False``: separate target and chaser filters, the chaser's position covariance added
    to the seeker's R; ``joint=True``: one 12-state filter [target, chaser] with the seeker's
    dependence on the chaser position in H. Returns the target NEES ``(steps, runs)`` and the
    true range ``(steps, runs)``.
    """
    rng = np.random.default_rng(seed)
    q = np.array(models.THESIS_PROCESS_NOISE)
    t_vehicle, c_vehicle = target_model(substeps=1), chaser_vehicle()
    t_model, c_model = models.VehicleProcessModel(), models.VehicleProcessModel(vehicle=c_vehicle)
    P0_c = np.ones(6)
    xt, xc = np.tile(THESIS_TARGET_X0, (runs, 1)), np.tile(THESIS_CHASER_X0, (runs, 1))
    xt_hat = xt + rng.standard_normal((runs, 6)) * np.sqrt(TEXT_P0)
    xc_hat = xc + rng.standard_normal((runs, 6)) * np.sqrt(P0_c)
    if joint:
        ekf = est.ContinuousDiscreteEKF(
            models.StackedProcessModel((t_model, c_model)),
            models.StackedMeasurementModel(
                (models.SeekerMeasurementModel(sensor_state_index=6), models.GpsImuMeasurementModel(state_offset=6))
            ),
            np.concatenate((xt_hat, xc_hat), axis=1),
            np.diag(np.concatenate((TEXT_P0, P0_c))),
            substeps=10,
        )
    else:
        target_ekf = est.ContinuousDiscreteEKF(t_model, models.SeekerMeasurementModel(), xt_hat, np.diag(TEXT_P0))
        chaser_ekf = est.ContinuousDiscreteEKF(
            c_model, models.GpsImuMeasurementModel(), xc_hat, np.diag(P0_c), substeps=10
        )
    r_seeker = np.sqrt(SEEKER_WHITE_VARIANCE)
    r_gps = np.sqrt(GPS_IMU_WHITE_VARIANCE)
    nees_runs, ranges = [], []
    for _ in range(steps):
        target_hat = ekf.state[:, :6] if joint else target_ekf.state
        chaser_hat = ekf.state[:, 6:] if joint else chaser_ekf.state
        aim = seeker_h(target_hat[:, :3] - chaser_hat[:, :3])
        u_c = c_vehicle.saturate(np.column_stack((np.full(runs, closing_speed), aim[:, 2], aim[:, 1])))
        xt = propagate_truth(rng, t_vehicle, xt, THESIS_TARGET_INPUT, q)
        xc = propagate_truth(rng, c_vehicle, xc, u_c, q)
        z_gps = xc + rng.standard_normal((runs, 6)) * r_gps
        z_gps[:, CHI] = wrap_angle(z_gps[:, CHI])
        z_seeker = seeker_h(xt[:, :3] - xc[:, :3]) + rng.standard_normal((runs, 3)) * r_seeker
        z_seeker[:, 1] = wrap_angle(z_seeker[:, 1])
        if joint:
            ekf.predict((THESIS_TARGET_INPUT, u_c), T)
            ekf.update(np.concatenate((z_seeker, z_gps), axis=1))
            target_hat, P_target = ekf.state[:, :6], ekf.covariance[:, :6, :6]
        else:
            target_ekf.predict(THESIS_TARGET_INPUT, T)
            chaser_ekf.predict(u_c, T)
            chaser_ekf.update(z_gps)
            target_ekf.update(
                z_seeker,
                sensor_position=chaser_ekf.state[:, :3],
                sensor_covariance=chaser_ekf.covariance[:, :3, :3],
            )
            target_hat, P_target = target_ekf.state, target_ekf.covariance
        nees_runs.append(cons.nees(state_error(xt, target_hat), P_target))
        ranges.append(np.linalg.norm(xt[:, :3] - xc[:, :3], axis=1))
    return np.array(nees_runs), np.array(ranges)


def test_onboard_seeker_joint_filter_consistent_during_approach():
    """Joint [target, chaser] EKF with the onboard seeker: consistent while the range is large.

    20 s of pure pursuit at 14 m/s closes the range from 87 m to about 38 m (never below 20 m).
    """
    nees_runs, ranges = run_onboard(100, seed=1, steps=STEPS, joint=True, closing_speed=14.0)
    assert ranges.min() > 20.0
    cov, mean = coverage(nees_runs, 6)
    print(f"onboard joint NEES coverage (range {ranges.min():.0f}-{ranges.max():.0f} m) {cov:.3f}")
    assert cov >= 0.9


@pytest.mark.slow
def test_onboard_seeker_breakdown_as_range_goes_to_zero():
    """Pursuit at 16 m/s to contact (30 s). Prints, per true-range bin and over each run's
    approach (up to its closest pass), the mean and median target NEES and the fraction of samples
    above the chi2(6) 99 % point (1 % for a consistent filter).

    Asserted: the joint filter is consistent while every run is beyond 15 m (coverage >= 0.9),
    and it does break down at short range (the documented limitation, ERRATA: the angle rows of
    H grow like 1/r, and once the relative-position uncertainty is not small against the range
    the linearisation fails). The R-inflation filter is over-confident at every range (the
    chaser's navigation error is time-correlated, not white).
    """
    q99 = stats.chi2.ppf(0.99, 6)
    for joint in (True, False):
        nees_runs, ranges = run_onboard(100, seed=22, steps=600, joint=joint)
        far = np.all(ranges > 15.0, axis=1)
        cov, _ = coverage(nees_runs[far], 6)
        approach = np.arange(len(ranges))[:, None] <= np.argmin(ranges, axis=0)[None, :]
        label = "joint" if joint else "R-inflation"
        print(f"\n{label}: coverage while all ranges > 15 m ({far.sum()} steps): {cov:.3f}")
        for lo, hi in zip(RANGE_BINS[:-1], RANGE_BINS[1:]):
            sel = approach & (ranges >= lo) & (ranges < hi)
            if sel.any():
                vals = nees_runs[sel]
                print(
                    f"  range {lo:4.0f}-{hi:4.0f} m: n={sel.sum():6d} mean NEES {vals.mean():10.2f} "
                    f"median {np.median(vals):8.2f} frac>q99 {np.mean(vals > q99):.3f}"
                )
        if joint:
            assert cov >= 0.9
            near = approach & (ranges < 5.0)
            assert np.mean(nees_runs[near] > q99) > 0.1


def run_relative_course_chaser(runs, seed, relative_course, steps=STEPS):
    """A chaser flying the env's relative course command chi_c = chi + delta (held over the period)."""
    rng = np.random.default_rng(seed)
    vehicle = VehicleModel("autopilot", gains=(10.0, 10.0, 10.0), substeps=1)
    q = np.array([models.THESIS_PROCESS_NOISE[0], models.THESIS_PROCESS_NOISE[1], 0.0])  # no course noise in the truth
    P0 = np.array([1.0, 1.0, 1.0, 1.0, 1e-2, 1e-2])
    truth = np.tile(THESIS_CHASER_X0, (runs, 1))
    x0 = truth + rng.standard_normal((runs, 6)) * np.sqrt(P0)
    model = models.VehicleProcessModel(vehicle=vehicle, process_noise=(q[0], q[1], 1e-8), relative_course=relative_course)
    ekf = est.ContinuousDiscreteEKF(model, models.GpsImuMeasurementModel(), x0, np.diag(P0), substeps=4)
    r_std = np.sqrt(GPS_IMU_WHITE_VARIANCE)
    nees_runs = []
    for k in range(steps):
        delta = 0.3 * np.sin(0.2 * k * T)
        u_true = np.column_stack((np.full(runs, 11.0), np.full(runs, 0.1), truth[:, CHI] + delta))
        u_believed = np.column_stack((u_true[:, :2], ekf.state[:, CHI] + delta))
        truth = propagate_truth(rng, vehicle, truth, u_true, q)
        ekf.predict(u_believed, T)
        z = truth + rng.standard_normal((runs, 6)) * r_std
        z[:, CHI] = wrap_angle(z[:, CHI])
        ekf.update(z)
        nees_runs.append(cons.nees(state_error(truth, ekf.state), ekf.covariance))
    return np.array(nees_runs)


def test_relative_course_command_needs_its_own_jacobian():
    """With the env's relative course command a course error does not decay through the autopilot:
    the filter that models it so is consistent, the one with d chidot/d chi = -c3 is not."""
    right = coverage(run_relative_course_chaser(100, seed=3, relative_course=True), 6)[0]
    wrong, wrong_mean = coverage(run_relative_course_chaser(100, seed=3, relative_course=False), 6)
    print(f"relative-course chaser NEES coverage {right:.3f}; with the absolute-command Jacobian {wrong:.3f}")
    assert right >= 0.9
    assert wrong < 0.5 and wrong_mean[-1] > 2 * 6
    with pytest.raises(ValueError, match="relative_course"):
        models.VehicleProcessModel(vehicle=target_model(), relative_course=True)


# ------------------------------------------------------------------------------------------
# the target filters' registry
# ------------------------------------------------------------------------------------------
def test_every_target_filter_name_is_a_registered_filter_the_bank_builds():
    assert set(TARGET_FILTERS) == set(TARGET_FILTER_NAMES)
    sc = make_scenario("cooperative", obs_mode="estimate")
    classes = {"cartesian": TargetTracker, "literal": ThesisTargetFilter}
    for name, kind in TARGET_FILTERS.items():
        bank = NavigationFilters(sc, (2, sc.n_chasers), target_filter=name)
        assert type(bank.target) is classes[name] and bank.target.started.shape == (2, sc.n_chasers)
        # the scenario's rule and the registry agree on which filters fuse
        if kind.fuses:
            EstimationConfig(target_filter=name)
        else:
            with pytest.raises(ValueError, match="estimation.fusion needs"):
                EstimationConfig(target_filter=name)
            with pytest.raises(ValueError, match="fusion needs a target filter that fuses"):
                bank.fuse(np.zeros((2, 3, 2, 9)), np.broadcast_to(np.eye(9), (2, 3, 2, 9, 9)), np.ones((2, 3, 2), bool))


def test_a_target_filter_is_checked_once_by_name_and_option():
    with pytest.raises(ValueError, match=r"target_filter must be one of \('cartesian', 'literal'\), got 'ukf'"):
        target_filter_kind("ukf")
    with pytest.raises(ValueError, match="known_target_input .* target_filter='cartesian' cannot use it"):
        target_filter_kind("cartesian", known_target_input=True)
    assert target_filter_kind("literal", known_target_input=True) is TARGET_FILTERS["literal"]
