"""The compiled kernels (uav_pursuit_env.kernels) against the NumPy library functions they stand in for."""

import numpy as np
import pytest

from uav_pursuit_env import dynamics as dyn
from uav_pursuit_env import kernels

NO_NOISE = np.zeros(0)
NO_NORMALS = np.zeros((1, 1, 3))


def random_vehicles(rng, B, K):
    """States ``(B, K, 6)`` with chi near the wrap, gamma near +-80 deg and speeds near the limits."""
    x = np.empty((B, K, 6))
    x[..., :3] = rng.uniform(-300, 300, (B, K, 3))
    x[..., dyn.V] = rng.uniform(2.0, 30.0, (B, K))
    x[..., dyn.GAMMA] = rng.uniform(-1.3, 1.3, (B, K))
    x[..., dyn.CHI] = rng.uniform(-np.pi, np.pi, (B, K))
    flat = x.reshape(-1, 6)
    edge = [(dyn.CHI, np.pi - 1e-9), (dyn.CHI, -np.pi + 1e-9), (dyn.CHI, np.pi), (dyn.GAMMA, np.deg2rad(84.9)),
            (dyn.V, 0.51)]
    for row, (col, value) in enumerate(edge[: len(flat)]):
        flat[row, col] = value
    return x


def random_commands(rng, vehicle, B, K):
    u = np.empty((B, K, 3))
    u[..., 0] = rng.uniform(0.0, 45.0, (B, K))
    if vehicle.model is dyn.Model.AUTOPILOT:
        u[..., 1] = rng.uniform(-1.6, 1.6, (B, K))
        u[..., 2] = rng.uniform(-4.0, 4.0, (B, K))  # beyond +-pi: the course error is wrapped
    else:
        u[..., 1:] = rng.uniform(-3.0, 3.0, (B, K, 2))
    return vehicle.saturate(u)


VEHICLES = {
    "autopilot": dyn.VehicleModel(),
    "fast_autopilot": dyn.VehicleModel(gains=(100.0, 100.0, 100.0), substeps=10, speed_limits=(4.0, 40.0)),
    "target": dyn.target_model(),
    "acceleration_chaser": dyn.VehicleModel(dyn.Model.ACCELERATION, gains=(2.0, 1.0, 1.0), substeps=3),
}


@pytest.mark.parametrize("name", sorted(VEHICLES))
@pytest.mark.parametrize("B,K", [(1, 1), (1, 3), (7, 1), (64, 4)])
def test_vehicle_step_matches_vehicle_model_step(name, B, K):
    vehicle = VEHICLES[name]
    rng = np.random.default_rng(B * 10 + K)
    x = random_vehicles(rng, B, K)
    u = random_commands(rng, vehicle, B, K)
    expected = vehicle.step(x, u, 0.05)
    got = x.copy()
    kernels.vehicle_step(got, u, vehicle.kernel_params, 0.05, np.ones(B, dtype=bool), NO_NOISE, NO_NORMALS)
    np.testing.assert_allclose(got, expected, rtol=1e-13, atol=1e-13)
    assert np.all(np.abs(got[..., dyn.CHI]) <= np.pi)


def test_vehicle_step_freezes_done_episodes_and_adds_projected_process_noise():
    vehicle = VEHICLES["autopilot"]
    rng = np.random.default_rng(5)
    B, K = 6, 3
    x = random_vehicles(rng, B, K)
    u = random_commands(rng, vehicle, B, K)
    live = np.array([True, False, True, True, False, True])
    std = np.array([0.3, 0.05, 0.2])
    normals = rng.standard_normal((B, K, 3)) * 10.0  # large, so that the projection binds
    expected = vehicle.step(x, u, 0.05)
    expected[..., 3:] += normals * std
    vehicle.project(expected)
    expected[~live] = x[~live]
    got = x.copy()
    kernels.vehicle_step(got, u, vehicle.kernel_params, 0.05, live, std, normals)
    np.testing.assert_allclose(got, expected, rtol=1e-13, atol=1e-13)
    np.testing.assert_array_equal(got[~live], x[~live])


@pytest.mark.parametrize("angle", [0.0, np.pi, -np.pi, 3 * np.pi, -3 * np.pi, 1e-17, -1e-17, 7.5, -7.5, 1e6, -2e5,
                                   np.nextafter(np.pi, 4.0), np.nextafter(-np.pi, -4.0)])
def test_wrap_matches_wrap_angle_exactly(angle):
    assert kernels.wrap(angle) == dyn.wrap_angle(angle)
