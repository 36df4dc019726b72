"""One seed per episode (docs/dissertation.md#seeding): episode ``k`` of a batch seeded ``s`` is,
bit for bit, the episode ``parallel_env(...).reset(seed=s + k)`` runs alone -- for any batch size,
position and thread count, in every observation mode, auto-resets included."""

from __future__ import annotations

import numba
import numpy as np
import pytest

import uav_pursuit_env
from uav_pursuit_env.envs.vector import PursuitGymVectorEnv, PursuitVecEnv
from uav_pursuit_env.scenarios import FaultConfig, LinkFaults, NoiseConfig, SensorFaults, make_scenario
from uav_pursuit_env.sim.targets import RandomTarget
from uav_pursuit_env.world import PursuitWorld

MAX_STEPS, STEPS, SEED = 8, 20, 1000  # 20 steps: two auto-resets of every episode
#: Every observation mode, and one task in which every part draws (faults, colored and process
#: noise, initial spreads, a random target).
TASKS = {
    "truth": dict(obs_mode="truth"),
    "estimate": dict(obs_mode="estimate"),
    "measurement": dict(obs_mode="measurement"),
    "every_draw": dict(obs_mode="estimate", target_program=RandomTarget(),
                       noise=NoiseConfig(seeker="colored", gps="colored", process_variance=(0.01, 1e-5, 1e-5)),
                       faults=FaultConfig(links=LinkFaults(loss=0.2, burst_start=0.1, burst_end=0.5,
                                                           radio_failure_probability=0.3),
                                          sensors=SensorFaults(dropout=0.1, outlier=0.05, gps_outage_start=0.05,
                                                               gps_outage_end=0.3))),
}


def action(seed: int, t: int, shape: tuple[int, int]) -> np.ndarray:
    """The actions an episode seeded ``seed`` takes at step ``t``, the same alone or in a batch."""
    return np.random.default_rng([seed, t]).uniform(-1.1, 1.1, shape)


def alone(task: str, seed: int) -> list[np.ndarray]:
    """Observations and rewards of ``parallel_env`` reset with ``seed`` and then without one."""
    env = uav_pursuit_env.parallel_env("cooperative", max_steps=MAX_STEPS, obs_dtype="float64", **TASKS[task])
    obs, _ = env.reset(seed=seed)
    agents = env.possible_agents
    width = env.action_space(agents[0]).shape[0]
    trace = [np.stack([obs[a] for a in agents])]
    for t in range(STEPS):
        obs, rewards, terms, truncs, _ = env.step(dict(zip(agents, action(seed, t, (len(agents), width)))))
        trace += [np.stack([obs[a] for a in agents]), np.array([rewards[a] for a in agents])]
        if terms[agents[0]] or truncs[agents[0]]:
            obs, _ = env.reset()
            trace.append(np.stack([obs[a] for a in agents]))
    return trace


def batched(task: str, batch: int, seed: int, threads: int) -> list[list[np.ndarray]]:
    """Every slot's trace of a world of ``batch`` episodes seeded ``seed``, auto-reset as the vector envs do."""
    world = PursuitWorld(make_scenario("cooperative", max_steps=MAX_STEPS, **TASKS[task]), batch)
    world.seed(seed)
    before = numba.get_num_threads()
    numba.set_num_threads(threads)
    try:
        obs = world.reset()
        traces = [[obs[k].copy()] for k in range(batch)]
        for t in range(STEPS):
            acts = np.stack([action(seed + k, t, (world.n, world.action_dim)) for k in range(batch)])
            obs, rewards, terminated, truncated, _ = world.step(acts)
            done = terminated | truncated
            for k in range(batch):
                traces[k] += [obs[k].copy(), rewards[k].copy()]
            if done.any():
                obs = world.reset(done)
                for k in np.flatnonzero(done):
                    traces[k].append(obs[k].copy())
    finally:
        numba.set_num_threads(before)
    return traces


def assert_same_trace(a: list[np.ndarray], b: list[np.ndarray]) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)


@pytest.mark.parametrize("task", list(TASKS))
@pytest.mark.parametrize("batch", [1, 7, 64])
def test_an_episode_of_a_batch_is_the_episode_alone(task, batch):
    runs = {threads: batched(task, batch, SEED, threads) for threads in (1, min(2, numba.config.NUMBA_NUM_THREADS))}
    for k in sorted({0, batch // 2, batch - 1}):  # first, middle, last
        expected = alone(task, SEED + k)
        for threads, traces in runs.items():
            assert_same_trace(traces[k], expected)


@pytest.mark.parametrize("task", ["measurement", "every_draw"])
def test_the_threaded_kernels_draw_as_a_lone_episode(task):
    """A batch large enough for every threaded kernel (min_rows up to 256) on 2 threads."""
    batch = 520
    traces = batched(task, batch, SEED, min(2, numba.config.NUMBA_NUM_THREADS))
    for k in (0, 301, batch - 1):
        assert_same_trace(traces[k], alone(task, SEED + k))


def test_batched_resets_with_one_seed_agree_and_the_next_seed_shifts_by_one_slot():
    first, again = batched("every_draw", 5, SEED, 1), batched("every_draw", 5, SEED, 1)
    shifted = batched("every_draw", 5, SEED + 1, 1)
    for k in range(5):
        assert_same_trace(first[k], again[k])
    for k in range(4):
        assert_same_trace(shifted[k], first[k + 1])
    assert not np.array_equal(first[0][0], first[1][0])  # different seeds, different episodes


def test_a_reseeded_world_replays_and_other_slots_resets_leave_a_slot_alone():
    world = PursuitWorld(make_scenario("cooperative", max_steps=MAX_STEPS, **TASKS["every_draw"]), 3)
    runs = []
    for extra_resets in (False, True):
        world.seed(SEED)
        trace = [world.reset()[1].copy()]
        for t in range(6):
            acts = np.stack([action(SEED + k, t, (world.n, world.action_dim)) for k in range(3)])
            trace.append(world.step(acts)[0][1].copy())
            if extra_resets:  # slots 0 and 2 start new episodes every step; slot 1 flies on
                world.reset(np.array([True, False, True]))
        runs.append(trace)
    assert_same_trace(runs[0], runs[1])


def test_the_vector_envs_seed_episode_b_with_s_plus_b():
    N, seed = 3, 77
    gym = PursuitGymVectorEnv("cooperative", num_episodes=2, obs_dtype="float64", max_steps=MAX_STEPS)
    sb3 = PursuitVecEnv("cooperative", num_episodes=2, seed=seed, obs_dtype="float64", max_steps=MAX_STEPS)
    assert sb3.seed(seed) == [seed] * N + [seed + 1] * N
    first = [gym.reset(seed=seed)[0], sb3.reset()]
    for b in range(2):
        lone, _ = uav_pursuit_env.parallel_env("cooperative", max_steps=MAX_STEPS, obs_dtype="float64").reset(
            seed=seed + b)
        for obs in first:
            np.testing.assert_array_equal(obs[b * N:(b + 1) * N], np.stack(list(lone.values())))
