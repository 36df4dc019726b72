"""Any team size: bounded neighbour slots (``Scenario.neighbor_slots``) and the swarm task at N
chasers (the policy that flies any N: tests/test_invariant_policy.py)."""

import numpy as np
import pytest
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test

import uav_pursuit_env
from uav_pursuit_env.control.scripted import ScriptedPolicy
from uav_pursuit_env.scenarios import EstimationConfig, FaultConfig, LinkFaults, make_scenario
from uav_pursuit_env.scenarios.tasks import SWARM_NEIGHBOR_SLOTS
from uav_pursuit_env.sim import topology as topo
from uav_pursuit_env.sim.observations import ObservationLayout
from uav_pursuit_env.world import PursuitWorld

SIZES = [1, 2, 5, 20]


def random_actions(env, rng):
    return {a: rng.uniform(-1, 1, env.action_space(a).shape).astype(np.float32) for a in env.agents}


def slots_of(world, agent=0, episode=0):
    """Agent ``agent``'s neighbour slots ``(K, M)`` in the world's latest observations."""
    return world.layout.split(world.observation[episode, agent])[2]


@pytest.mark.parametrize("n", SIZES)
def test_pettingzoo_tests_pass_at_every_team_size(n):
    parallel_api_test(uav_pursuit_env.parallel_env("swarm", n_chasers=n, max_steps=40), num_cycles=60)
    api_test(uav_pursuit_env.env("swarm", n_chasers=n, max_steps=20), num_cycles=40)
    parallel_seed_test(lambda: uav_pursuit_env.parallel_env("swarm", n_chasers=n, max_steps=20), num_cycles=20)


@pytest.mark.parametrize("mode", ["truth", "measurement", "estimate"])
def test_the_observation_has_the_same_layout_at_every_team_size(mode):
    sizes = {n: ObservationLayout.for_scenario(make_scenario("swarm", obs_mode=mode, n_chasers=n)).size for n in SIZES}
    assert len(set(sizes.values())) == 1, sizes
    env = uav_pursuit_env.parallel_env("swarm", obs_mode=mode, n_chasers=7)
    obs, _ = env.reset(seed=0)
    assert all(o.shape == (sizes[1],) for o in obs.values())


def test_slots_hold_the_nearest_linked_chasers_nearest_first_and_the_rest_empty():
    world = PursuitWorld(make_scenario("swarm", n_chasers=8, obs_mode="truth"), batch_size=3)
    world.seed(4)
    world.reset()
    N = world.layout.neighbor
    for b, i in np.ndindex(3, 8):
        slots = slots_of(world, i, b)
        distance = np.linalg.norm(N.decode(slots, "rel_position"), axis=-1)
        assert np.all(slots[:, N.start("mask")] == 1.0) and np.all(np.diff(distance) >= 0)
        others = np.delete(world.chasers[b, :, :3], i, axis=0) - world.chasers[b, i, :3]
        assert distance[-1] <= np.sort(np.linalg.norm(others, axis=-1))[SWARM_NEIGHBOR_SLOTS - 1] + 1e-9
    small = PursuitWorld(make_scenario("swarm", n_chasers=3, obs_mode="truth"), batch_size=1)
    small.seed(0)
    small.reset()
    slots = slots_of(small)
    assert np.all(slots[:2, N.start("mask")] == 1.0) and np.all(slots[2:] == 0.0)  # 2 others in 4 slots


def _hidden_chaser(n: int, mode: str):
    """Two worlds of the swarm task at ``n`` chasers with one slot each, alike but for a chaser agent 0
    does not hear (``n = 2``: a graph in which 0 hears nobody; else the farthest, moved farther
    still), and that chaser."""
    if n == 2:
        graph = topo.Topology(np.array([[0.0, 0.0], [1.0, 0.0]]), np.ones(2))
    else:
        graph = topo.complete(n, np.ones(n))
    sc = make_scenario("swarm", n_chasers=n, neighbor_slots=1, obs_mode=mode, topology=graph,
                       estimation=EstimationConfig(fusion="none"))  # fused estimates flow on: the next test
    worlds = [PursuitWorld(sc, 1) for _ in range(2)]
    for w in worlds:
        w.seed(3)
        w.reset()
    me = worlds[0].chasers[0, 0, :3]
    hidden = int(np.argmax(np.linalg.norm(worlds[0].chasers[0, :, :3] - me, axis=-1)))
    worlds[1].chasers[0, hidden, :3] += 3.0 * (worlds[1].chasers[0, hidden, :3] - me)
    return worlds, hidden


@pytest.mark.parametrize("n", [2, 5, 20])
@pytest.mark.parametrize("mode", ["truth", "estimate"])
def test_a_chaser_an_agent_does_not_hear_leaves_its_observation_alone(mode, n):
    """The information-flow test with bounded slots: moving a chaser that agent 0 does not hear (not
    among its nearest, or not linked) leaves 0's observation bit-identical."""
    worlds, hidden = _hidden_chaser(n, mode)
    rng = np.random.default_rng(0)
    for _ in range(10):
        actions = rng.uniform(-1, 1, (1, n, worlds[0].action_dim))
        obs = [w.step(actions)[0] for w in worlds]
        assert hidden not in worlds[0].neighbour_slots()[0, 0]
    np.testing.assert_array_equal(obs[0][0, 0], obs[1][0, 0])
    assert not np.array_equal(obs[0][0, hidden], obs[1][0, hidden])  # the moved chaser itself did move


def test_estimate_mode_fuses_the_estimates_of_the_chasers_in_the_slots_only(monkeypatch):
    """Each chaser covariance-intersects the estimates of the chasers its slots hold, and no other."""
    world = PursuitWorld(make_scenario("swarm", n_chasers=9, obs_mode="estimate"), 2)
    world.seed(5)
    world.reset()
    calls, fuse = [], world.filters.fuse

    def spy(means, covs, heard):
        calls.append((means.copy(), heard.copy(), world.filters.target.shared[0].copy()))
        return fuse(means, covs, heard)

    monkeypatch.setattr(world.filters, "fuse", spy)
    for _ in range(5):
        world.step(np.zeros((2, 9, world.action_dim)))
        means, heard, shared = calls[-1]
        slots = world.neighbour_slots()  # the navigation states and the clock of the fusion
        assert heard.shape == slots.shape and heard.any() and not heard[slots < 0].any()
        for b, i, k in zip(*np.nonzero(heard)):
            np.testing.assert_array_equal(means[b, i, k], shared[b, slots[b, i, k]])


def test_infos_name_the_chasers_heard_instead_of_copying_the_graph():
    env = uav_pursuit_env.parallel_env("swarm", n_chasers=6)
    _, infos = env.reset(seed=2)
    for step in range(3):
        slots = env.world.neighbour_slots()[0]
        for i, agent in enumerate(env.agents):
            assert "adjacency" not in infos[agent]
            np.testing.assert_array_equal(infos[agent]["heard"], slots[i])
        _, _, _, _, infos = env.step(random_actions(env, np.random.default_rng(step)))
    infos["chaser_0"]["heard"][:] = 99  # each agent's own copy
    assert np.all(infos["chaser_1"]["heard"] < 6)


def test_a_lone_chaser_has_only_empty_slots():
    world = PursuitWorld(make_scenario("swarm", n_chasers=1), 2)
    world.seed(0)
    world.reset()
    slots = slots_of(world)
    assert slots.shape[0] == SWARM_NEIGHBOR_SLOTS and np.all(slots == 0.0)


@pytest.mark.parametrize("n", SIZES)
def test_the_scripted_policy_flies_the_swarm_task_at_every_size(n):
    sc = make_scenario("swarm", n_chasers=n, max_steps=60)
    world, policy = PursuitWorld(sc, 2), ScriptedPolicy(sc)
    world.seed(1)
    obs = world.reset()
    for _ in range(60):
        obs, reward, terminated, truncated, info = world.step(policy.act_batch(obs))
        assert np.all(np.isfinite(obs)) and np.all(np.isfinite(reward))
    assert not info.collided.any() and not info.crashed.any()


@pytest.mark.slow
@pytest.mark.parametrize("n", [1, 5, 20])
def test_the_scripted_swarm_converges_on_its_slots(n):
    """A whole 30 s episode: the scripted chasers hold their slots within a metre over the last quarter."""
    sc = make_scenario("swarm", n_chasers=n)
    world, policy = PursuitWorld(sc, 2), ScriptedPolicy(sc)
    world.seed(2)
    obs = world.reset()
    distances = []
    for _ in range(sc.max_steps):
        obs, *_, info = world.step(policy.act_batch(obs))
        distances.append(info.distance_to_slot)
    assert np.mean(distances[-sc.max_steps // 4 :]) < 1.0


def test_a_short_swarm_episode_at_five_gets_close():
    """The small version of the convergence check, for CI: 10 s at N = 5, the slots within 5 m."""
    sc = make_scenario("swarm", n_chasers=5, max_steps=200)
    world, policy = PursuitWorld(sc, 1), ScriptedPolicy(sc)
    world.seed(2)
    obs = world.reset()
    for _ in range(200):
        obs, *_, info = world.step(policy.act_batch(obs))
    assert np.mean(info.distance_to_slot) < 5.0


def test_the_team_recipe_pins_every_third_chaser_on_a_ring():
    sc = make_scenario("cooperative", n_chasers=7)
    assert sc.topology.pinning.tolist() == [1, 0, 0, 1, 0, 0, 1]
    assert np.all(sc.topology.adjacency == 1 - np.eye(7))
    offsets = np.asarray(sc.offsets)
    assert np.allclose(np.linalg.norm(offsets, axis=-1), 21.0) and sc.neighbor_slots is None
    starts = np.asarray(sc.initial.chasers)[:, :3] - np.asarray(sc.initial.target)[:3]
    np.testing.assert_allclose((starts - offsets)[:, 0], -40.0)


@pytest.mark.parametrize("bad", [0, -1, 2.5, True, "4", np.nan])
def test_bad_neighbour_slots_are_refused(bad):
    with pytest.raises(ValueError, match="neighbor_slots must be None .* or an integer from 1"):
        make_scenario("swarm", neighbor_slots=bad)


def test_neighbour_slots_with_link_faults_are_refused():
    with pytest.raises(ValueError, match="neighbor_slots cannot be combined with faults.links"):
        make_scenario("swarm", faults=FaultConfig(links=LinkFaults(loss=0.1)))


def test_a_graph_that_leaves_a_chaser_unpinned_and_unheard_is_refused():
    lonely = np.ones((4, 4)) - np.eye(4)
    lonely[3, :] = 0.0  # chaser 3 hears nobody and is not pinned
    with pytest.raises(ValueError, match="agent 3 is not reachable from any pinned agent"):
        make_scenario("swarm", n_chasers=4, topology=topo.Topology(lonely, [1, 0, 0, 0]))
    with pytest.raises(ValueError, match="no agent is pinned"):
        make_scenario("swarm", n_chasers=4, topology=topo.complete(4, np.zeros(4)),
                      estimation=EstimationConfig(fusion="none"))


def test_the_scene_draws_the_links_heard():
    from uav_pursuit_env.envs.render import SceneRenderer

    sc = make_scenario("swarm", n_chasers=8)
    world = PursuitWorld(sc, 1)
    world.seed(0)
    world.reset()
    renderer = SceneRenderer(sc, width=64, height=48)
    renderer.record(world)
    _, drawn, _ = renderer._latest
    heard = np.zeros((8, 8))
    for i, slots in enumerate(world.neighbour_slots()[0]):
        heard[i, slots[slots >= 0]] = 1.0
    np.testing.assert_array_equal(drawn, heard)
    assert drawn.sum() == 8 * SWARM_NEIGHBOR_SLOTS  # of the 56 links the graph allows
