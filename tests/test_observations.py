"""The observation schema's scales: what the kernels and the world write decodes, through the
field tables, back to the physical values it came from -- in every mode, with link faults, and in
the global state -- so a scale changed in a table cannot leave a writer dividing by the old one."""

import numpy as np
import pytest

from uav_pursuit_env.estimation.consistency import standard_deviations
from uav_pursuit_env.scenarios import FaultConfig, LinkFaults, make_scenario
from uav_pursuit_env.sim.observations import Block, Field, others_index
from uav_pursuit_env.sim.state import V, velocity
from uav_pursuit_env.world import PursuitWorld

B = 3


def flown(steps: int = 6, **overrides) -> PursuitWorld:
    """A world of B episodes after ``steps`` periods of random actions."""
    world = PursuitWorld(make_scenario("cooperative", max_steps=100, **overrides), batch_size=B)
    world.seed(7)
    world.reset()
    rng = np.random.default_rng(3)
    for _ in range(steps):
        world.step(rng.uniform(-1, 1, (B, world.n, world.action_dim)))
    return world


def close(decoded: np.ndarray, physical: np.ndarray) -> None:
    np.testing.assert_allclose(decoded, physical, rtol=1e-13, atol=1e-12)


@pytest.mark.parametrize("mode", ["truth", "measurement", "estimate"])
def test_own_block_and_neighbour_slots_decode_to_the_state_observed(mode):
    world = flown(obs_mode=mode)
    lay, nav = world.layout, world.navigation()
    own, _, nb = lay.split(world.observation)
    close(lay.own.decode(own, "position"), nav[..., :3])
    close(lay.own.decode(own, "velocity"), velocity(nav))
    close(lay.own.decode(own, "speed")[..., 0], nav[..., V])
    close(lay.own.decode(own, "offset"), np.broadcast_to(world.scenario.offsets, (B, world.n, 3)))
    others = others_index(world.n)
    A, _ = world.topology_at(world.time)
    linked = (np.take_along_axis(A, np.broadcast_to(others, (B,) + others.shape), axis=2) > 0)[..., None]
    close(lay.neighbor.decode(nb, "rel_position"), (nav[:, others, :3] - nav[:, :, None, :3]) * linked)
    close(lay.neighbor.decode(nb, "rel_velocity"), (velocity(nav)[:, others] - velocity(nav)[:, :, None]) * linked)
    offsets = np.asarray(world.scenario.offsets)
    close(lay.neighbor.decode(nb, "rel_offset"), (offsets[others] - offsets[:, None]) * linked)
    if mode == "estimate":
        close(lay.own.decode(own, "sigma"), standard_deviations(world.filters.own_covariance))


def test_truth_target_block_decodes_to_the_relative_target_state():
    world = flown(obs_mode="truth")
    lay, nav = world.layout, world.navigation()
    _, tgt, _ = lay.split(world.observation)
    _, b = world.topology_at(world.time)
    pinned = (b > 0)[..., None]
    T = lay.target
    close(T.decode(tgt, "rel_position"), (world.target[:, None, :3] - nav[..., :3]) * pinned)
    close(T.decode(tgt, "rel_velocity"), (velocity(world.target)[:, None] - velocity(nav)) * pinned)
    close(T.decode(tgt, "acceleration"), world.target_acceleration()[:, None] * pinned)


def test_measurement_target_block_decodes_to_the_seeker_readings():
    world = flown(obs_mode="measurement")
    _, tgt, _ = world.layout.split(world.observation)
    _, b = world.topology_at(world.time)
    readings = world.sensors.seeker * (b > 0)[..., None]
    for k, name in enumerate(("range", "azimuth", "elevation")):
        close(world.layout.target.decode(tgt, name)[..., 0], readings[..., k])


def test_estimate_target_block_decodes_to_the_target_estimate_and_its_sigma():
    world = flown(obs_mode="estimate")
    lay, f = world.layout, world.filters
    _, tgt, _ = lay.split(world.observation)
    held = f.target_started[..., None]
    assert held.any()
    position, _, _ = f.target_kinematics(world.time)
    close(lay.target.decode(tgt, "rel_position"), np.where(held, position - world.navigation()[..., :3], 0.0))
    close(lay.target.decode(tgt, "sigma"), np.where(held, standard_deviations(f.target_mean_covariance), 0.0))


def test_a_held_packets_age_decodes_to_seconds():
    world = flown(obs_mode="truth", faults=FaultConfig(links=LinkFaults(delay=3)))
    lay = world.layout
    _, _, nb = lay.split(world.observation)
    held = world.links.held_mask(world.steps)
    assert held.any()
    close(lay.neighbor.decode(nb, "age")[..., 0], world.links.ages(world.steps) * held)


def test_global_state_is_the_layouts_state_block():
    world = flown(obs_mode="truth")
    state, S, N = world.state(), world.layout.state, world.n
    assert state.shape == (B, world.state_dim) and world.state_dim == S.width
    vehicles = np.concatenate((world.target[:, None], world.chasers), axis=1)
    close(S.decode(state, "position").reshape(B, N + 1, 3), vehicles[..., :3])
    close(S.decode(state, "velocity").reshape(B, N + 1, 3), velocity(vehicles))
    A, b = world.topology_at(world.time)
    close(S.decode(state, "adjacency").reshape(B, N, N), A)
    close(S.decode(state, "pinning"), b)
    close(S.decode(state, "time")[:, 0], world.steps / world.scenario.max_steps)


def test_per_entry_scales_need_one_per_entry_and_no_single_scale():
    with pytest.raises(ValueError, match="scale must be one number or 2"):
        Field("sigma", 2, (1.0,), "", None, "")
    block = Block((Field("sigma", 2, (10.0, 2.0), "", None, ""),))
    np.testing.assert_array_equal(block.encode(np.array([10.0, 4.0]), "sigma"), [1.0, 2.0])
    with pytest.raises(ValueError, match="one scale per entry"):
        block.scale("sigma")
