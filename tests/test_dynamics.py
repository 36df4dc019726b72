"""Vehicle models (Eqs. 2.1, 2.6), their Jacobians, RK4 order and physical limits."""

import numpy as np
import pytest

from uav_pursuit_env.sim import state as st
from uav_pursuit_env.sim import dynamics as dyn
from uav_pursuit_env.sim import targets as maneuvers


def central_difference(f, x, eps=1e-6):
    """d f / d x by central differences, f: (6,) -> (m,)."""
    cols = []
    for k in range(x.size):
        dx = np.zeros_like(x)
        dx[k] = eps * max(1.0, abs(x[k]))
        cols.append((f(x + dx) - f(x - dx)) / (2 * dx[k]))
    return np.stack(cols, axis=-1)


def random_states(rng, n):
    states = np.column_stack(
        (
            rng.uniform(-200, 200, (n, 3)),
            rng.uniform(5, 20, n),
            rng.uniform(-1.2, 1.2, n),
            rng.uniform(-np.pi, np.pi, n),
        )
    )
    # angles near the wrap and gamma near +-80 deg
    states[0, st.CHI] = np.pi - 1e-3
    states[1, st.CHI] = -np.pi + 1e-3
    states[2, st.GAMMA] = np.deg2rad(80.0)
    states[3, st.GAMMA] = -np.deg2rad(80.0)
    return states


@pytest.mark.parametrize("model", list(dyn.Model))
def test_jacobian_matches_central_differences(model):
    rng = np.random.default_rng(0)
    vehicle = dyn.VehicleModel(model=model, gains=(3.0, 5.0, 7.0))
    states = random_states(rng, 12)
    commands = np.column_stack((rng.uniform(5, 20, 12), rng.uniform(-1, 1, 12), rng.uniform(-1, 1, 12)))
    for s, u in zip(states, commands):
        numeric = central_difference(lambda x: vehicle.rhs(x, u), s)
        analytic = vehicle.jacobian(s, u)
        scale = np.maximum(np.abs(numeric), 1.0)
        assert np.max(np.abs(analytic - numeric) / scale) < 1e-6


def test_batched_rhs_matches_loop():
    rng = np.random.default_rng(1)
    vehicle = dyn.VehicleModel(model="acceleration", gains=(2.0, 1.0, 1.0))
    states = random_states(rng, 8).reshape(2, 4, 6)
    commands = rng.uniform(1, 3, (2, 4, 3))
    batched = vehicle.rhs(states, commands)
    for b in range(2):
        for n in range(4):
            np.testing.assert_array_equal(batched[b, n], vehicle.rhs(states[b, n], commands[b, n]))
    assert vehicle.jacobian(states, commands).shape == (2, 4, 6, 6)


def turn_endpoint(dt, duration=10.0):
    """Coordinated level turn (a_h constant, gamma = 0) integrated with RK4 steps of size dt."""
    vehicle = dyn.VehicleModel(model="acceleration", gains=(1.0, 1.0, 1.0), substeps=1)
    state = np.array([0.0, 0.0, 0.0, 10.0, 0.0, 0.0])
    command = np.array([10.0, 2.0, 0.0])
    for _ in range(int(round(duration / dt))):
        state = vehicle.step(state, command, dt)
    return state


def test_rk4_fourth_order_on_coordinated_turn():
    # Analytic: circle of radius R = v^2 / a_h = 50 m, turn rate w = a_h / v = 0.2 rad/s.
    v, a_h, t = 10.0, 2.0, 10.0
    radius, w = v**2 / a_h, a_h / v
    exact = np.array([radius * np.sin(w * t), radius * (1 - np.cos(w * t)), 0.0])
    errors = []
    steps = [0.4, 0.2, 0.1, 0.05]
    for dt in steps:
        errors.append(np.linalg.norm(turn_endpoint(dt)[:3] - exact))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(orders > 3.8), orders
    assert errors[-1] < 1e-5


@pytest.mark.parametrize("gains, substeps", [((10.0, 10.0, 10.0), 4), ((2.0, 5.0, 1.0), 4), ((100.0, 100.0, 100.0), 10)])
def test_exact_lag_integration_beats_rk4_over_a_maneuvering_episode(gains, substeps):
    """Eq. 2.1 integrated exactly (the kernel) against RK4 at dt / 64 over 30 s of commands that
    change every period (speed, climb and a course that keeps turning through +-pi): its position
    error is no worse than RK4 in the model's substeps, the integrator it replaces."""
    vehicle = dyn.VehicleModel(gains=gains, substeps=substeps, speed_limits=(5.0, 40.0))
    dt, periods = st.CONTROL_PERIOD, 600
    t = np.arange(periods) * dt
    commands = np.stack((20.0 + 8.0 * np.sin(0.7 * t), 0.3 * np.sin(0.45 * t + 0.3),
                         st.wrap_angle(0.6 * t + 1.5 * np.sin(1.3 * t))), axis=-1)
    exact = fine = rk4 = np.array([0.0, 0.0, 100.0, 18.0, 0.0, 0.5])
    worst, flown = {"exact": 0.0, "rk4": 0.0}, 0.0
    for u in commands:
        exact, before = vehicle.step(exact, u, dt), fine
        for _ in range(64):
            fine = vehicle.project(dyn.rk4_step(lambda s: vehicle.rhs(s, u), fine, dt / 64))
        for _ in range(substeps):
            rk4 = vehicle.project(dyn.rk4_step(lambda s: vehicle.rhs(s, u), rk4, dt / substeps))
        worst["exact"] = max(worst["exact"], np.linalg.norm(exact[:3] - fine[:3]))
        worst["rk4"] = max(worst["rk4"], np.linalg.norm(rk4[:3] - fine[:3]))
        flown += np.linalg.norm(fine[:3] - before[:3])
    assert flown > 500.0
    assert worst["exact"] <= worst["rk4"], worst


def test_thesis_target_is_smooth_and_climbing():
    target = dyn.target_model()
    state = np.array([100.0, 100.0, 100.0, 10.0, np.deg2rad(12), np.deg2rad(12)])
    for k in range(400):
        state = target.step(state, maneuvers.THESIS_INPUT(0.05 * k, state))
    # speed relaxes towards v_c = 12 with c1 = 1: v(20) = 12 - 2 e^-20
    assert state[st.V] == pytest.approx(12.0 - 2.0 * np.exp(-20.0), abs=1e-6)
    assert state[st.Z] > 100.0 + 20.0


def test_acceleration_is_derivative_of_velocity():
    rng = np.random.default_rng(2)
    vehicle = dyn.VehicleModel(model="autopilot", gains=(4.0, 4.0, 4.0), substeps=8)
    state = random_states(rng, 5)[4]
    command = np.array([15.0, 0.3, state[st.CHI] + 0.5])
    h = 1e-4
    ahead = vehicle.step(state, command, h)
    behind_rhs = vehicle.rhs(state, command)
    numeric = (st.velocity(ahead) - st.velocity(state)) / h
    np.testing.assert_allclose(st.acceleration(state, behind_rhs), numeric, rtol=1e-3, atol=1e-3)


def test_wrap_angle_half_open_interval():
    a = np.array([np.pi, -np.pi, 3 * np.pi, 0.5, -0.5 - 2 * np.pi])
    np.testing.assert_allclose(st.wrap_angle(a), [np.pi, np.pi, np.pi, 0.5, -0.5])


def test_autopilot_turns_the_short_way():
    vehicle = dyn.VehicleModel(model="autopilot")
    state = np.array([0, 0, 0, 10.0, 0.0, np.pi - 0.1])
    rate = vehicle.rhs(state, np.array([10.0, 0.0, -np.pi + 0.1]))[st.CHI]
    assert rate > 0  # +0.2 rad across the wrap, not -6.08 rad


def test_limits_saturate_and_project():
    vehicle = dyn.VehicleModel(model="autopilot", speed_limits=(5.0, 20.0), gamma_limit=0.5,
                               command_low=(6.0, -0.3, -1.0), command_high=(18.0, 0.3, 1.0))
    cmd = vehicle.saturate(np.array([50.0, 1.0, 3.0]))
    np.testing.assert_allclose(cmd, [18.0, 0.3, 3.0])  # course command is an angle: not saturated
    state = vehicle.step(np.array([0, 0, 0, 19.9, 0.49, 0.0]), np.array([40.0, 1.4, 0.0]), 1.0)
    assert state[st.V] <= 20.0 and abs(state[st.GAMMA]) <= 0.5


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"model": "jet"}, "model must be one of"),
        ({"gains": (1.0, -1.0, 1.0)}, "gains"),
        ({"gains": (1.0, 1.0)}, "gains"),
        ({"speed_limits": (10.0, 5.0)}, "speed_limits"),
        ({"gamma_limit": 2.0}, "gamma_limit"),
        ({"substeps": 0}, "substeps"),
        ({"command_low": (1.0,)}, "command_low"),
    ],
)
def test_bad_vehicle_parameters_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        dyn.VehicleModel(**kwargs)
