"""Threaded kernels (``compiled.kernel(..., min_rows=...)``): bit-identical to the serial build on
any number of blocks, the same error reports, serial in forked children and under concurrent calls."""

import multiprocessing as mp
import threading

import numba
import numpy as np
import pytest

from uav_pursuit_env import compiled
from uav_pursuit_env.estimation.consistency import quadratic_form
from uav_pursuit_env.estimation.ekf import cholesky_ok
from uav_pursuit_env.scenarios import make_scenario
from uav_pursuit_env.sim.dynamics import vehicle_step
from uav_pursuit_env.world import PursuitWorld

THREADED = {k.__name__: k.compiled for k in compiled.KERNELS if k.threaded}


def test_the_heavy_kernels_are_threaded():
    assert {"vehicle_step", "observe", "ekf_predict", "ekf_update", "cholesky_ok", "quadratic_form"} <= set(THREADED)


def test_the_two_builds_are_cached_under_different_names():
    # numba's disk cache keys on the qualified name, not on parallel=True: one shared name would
    # hand one build's machine code to the other (found when the threaded build ran serially)
    for k in THREADED.values():
        assert k.threaded.py_func.__qualname__ != k.serial.py_func.__qualname__
        assert k.threaded.py_func.__code__ is k.serial.py_func.__code__


@pytest.fixture
def threads_from_one_row(monkeypatch):
    """Every threaded kernel splits any batch of 2+ rows over the available threads."""
    for k in THREADED.values():
        monkeypatch.setattr(k, "min_rows", 1)


@pytest.fixture
def serial_only(monkeypatch):
    for k in THREADED.values():
        monkeypatch.setattr(k, "min_rows", 10**9)


def _episode(mode: str, steps: int = 25, B: int = 12) -> list[np.ndarray]:
    world = PursuitWorld(make_scenario("cooperative", obs_mode=mode), batch_size=B)
    world.seed(7)
    trace = [world.reset().copy()]
    rng = np.random.default_rng(3)
    for _ in range(steps):
        obs, reward, _, _, info = world.step(rng.uniform(-1, 1, (B, world.n, world.action_dim)))
        trace += [obs.copy(), reward.copy()]
        if world.filters is not None:
            f = world.filters
            trace += [f.own_state.copy(), f.own_covariance.copy(), f.target.state.copy(), f.target.covariance.copy(),
                      info.own_nees.copy(), info.target_nees.copy()]
    return trace


@pytest.mark.parametrize("mode", ["measurement", "estimate"])
def test_threaded_episodes_equal_serial_ones_bit_for_bit(mode, request):
    if numba.get_num_threads() < 2:
        pytest.skip("one numba thread: nothing to compare")
    request.getfixturevalue("serial_only")
    serial = _episode(mode)
    request.getfixturevalue("threads_from_one_row")
    threaded = _episode(mode)
    assert len(serial) == len(threaded)
    for a, b in zip(serial, threaded):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("chunks", [1, 2, 3, 7])
def test_any_block_count_gives_the_same_vehicle_step(chunks):
    rng = np.random.default_rng(0)
    B, K = 20, 3
    state = np.concatenate([rng.normal(0, 50, (B, K, 3)), rng.uniform(5, 20, (B, K, 1)),
                            rng.uniform(-0.5, 0.5, (B, K, 1)), rng.uniform(-3, 3, (B, K, 1))], axis=-1)
    command = np.stack([rng.uniform(5, 20, (B, K)), rng.uniform(-0.3, 0.3, (B, K)), rng.uniform(-3, 3, (B, K))], -1)
    params = make_scenario("cooperative").chaser.kernel_params
    live = rng.random(B) < 0.8
    normals = rng.standard_normal((B, K, 3))
    std = np.array([0.1, 0.01, 0.01])
    expected, got = state.copy(), state.copy()
    vehicle_step.compiled.serial(expected, command, params, 0.05, live, std, normals, 1)
    vehicle_step.compiled.threaded(got, command, params, 0.05, live, std, normals, chunks)
    np.testing.assert_array_equal(got, expected)


def _spd(rng: np.random.Generator, M: int, n: int) -> np.ndarray:
    A = rng.standard_normal((M, n, n))
    return A @ A.transpose(0, 2, 1) + n * np.eye(n)


def test_threaded_reports_name_the_first_bad_filter_of_the_whole_batch():
    rng = np.random.default_rng(1)
    M, n = 40, 4
    P = _spd(rng, M, n)
    e = rng.standard_normal((M, n))
    active = np.ones(M, dtype=bool)
    P[29] = 0.0  # singular, in the third of four blocks
    P[33] = 0.0
    out = np.empty(M)
    assert quadratic_form.compiled.threaded(e, P, active, out, 4) == 29
    assert quadratic_form.compiled.serial(e, P, active, np.empty(M), 1) == 29
    # indefinite covariance in the last block only: the batch is not factorised
    P = _spd(rng, M, n)
    P[38, 0, 0] = -1.0
    finite = np.empty(M, dtype=bool)
    assert not cholesky_ok.compiled.threaded(np.zeros((M, n)), P, finite, 4)
    assert finite.all()
    assert cholesky_ok.compiled.threaded(np.zeros((M, n)), _spd(rng, M, n), finite, 4)


def test_a_call_during_another_threaded_call_runs_serially(monkeypatch):
    calls = []
    kernel = quadratic_form.compiled
    monkeypatch.setattr(kernel, "min_rows", 1)
    monkeypatch.setattr(kernel, "threaded", lambda *args: calls.append(args[-1]) or -1)
    e, P, active = np.ones((8, 2)), np.broadcast_to(np.eye(2), (8, 2, 2)).copy(), np.ones(8, dtype=bool)
    out = np.empty(8)
    assert kernel(e, P, active, out) == -1
    assert calls == ([min(numba.get_num_threads(), 8)] if numba.get_num_threads() > 1 else [])
    calls.clear()
    with compiled._launch_lock:  # as if another thread were inside a threaded kernel
        assert kernel(e, P, active, out) == -1
    assert calls == []
    np.testing.assert_array_equal(out, np.full(8, 2.0))


def _child_episode(queue, mode):
    queue.put((compiled._threads_allowed, _episode(mode, steps=5, B=300)[-3:]))


def test_a_forked_child_runs_serially_and_gets_the_same_episode():
    parent = _episode("estimate", steps=5, B=300)[-3:]  # B = 300 rows: threaded in the parent
    ctx = mp.get_context("fork")
    queue = ctx.Queue()
    child = ctx.Process(target=_child_episode, args=(queue, "estimate"))
    child.start()
    allowed, trace = queue.get(timeout=120)
    child.join(timeout=60)
    assert child.exitcode == 0
    assert allowed is False and compiled._threads_allowed is True
    for a, b in zip(parent, trace):
        np.testing.assert_array_equal(a, b)


def test_kernels_work_from_several_threads_at_once():
    results, errors = {}, []

    def run(k):
        try:
            results[k] = _episode("estimate", steps=5, B=300)[-1]
        except Exception as err:  # pragma: no cover - reported below
            errors.append(err)

    workers = [threading.Thread(target=run, args=(k,)) for k in range(3)]
    for w in workers:
        w.start()
    for w in workers:
        w.join()
    assert not errors
    for k in range(1, 3):
        np.testing.assert_array_equal(results[k], results[0])


@pytest.mark.parametrize("preset, expected", [(None, "PASSIVE"), ("ACTIVE", "ACTIVE")])
def test_idle_openmp_threads_sleep_unless_the_environment_says_otherwise(preset, expected):
    """Spinning OpenMP threads took 2.3x the serial step beside a busy core (docs/throughput.md#threads)."""
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
    if preset is not None:
        env["OMP_WAIT_POLICY"] = preset
    out = subprocess.run([sys.executable, "-c", "import os, uav_pursuit_env; print(os.environ['OMP_WAIT_POLICY'])"],
                         env=env, capture_output=True, text=True, check=True).stdout.strip()
    assert out == expected


@pytest.mark.skipif(numba.get_num_threads() < 2, reason="the contention benchmark compares one thread with several")
def test_the_contention_benchmark_compares_both_builds_and_reaps_its_competitor(monkeypatch):
    """benchmarks/throughput.py's contention section (a structure check; its times are the benchmark's):
    both modes timed, the ratio threaded / serial, the thread count and the process table as before."""
    import os
    import pathlib
    import subprocess
    import sys

    sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))
    from benchmarks import throughput

    spawned = []
    popen = subprocess.Popen
    monkeypatch.setattr(throughput.subprocess, "Popen", lambda *a, **k: spawned.append(popen(*a, **k)) or spawned[-1])
    threads = numba.get_num_threads()
    out = throughput.contention(budget=0.01, reps=1)
    assert numba.get_num_threads() == threads
    assert set(out["modes"]) == {"measurement", "estimate"} and out["target"] == throughput.CONTENTION_TARGET
    for m in out["modes"].values():
        assert m["serial_ms"] > 0 and m["threaded_ms"] > 0
        assert m["ratio"] == m["threaded_ms"] / m["serial_ms"] and m["met"] == (m["ratio"] <= 1.2)
    assert len(spawned) == 2 and all(p.returncode is not None for p in spawned)  # killed and waited for
    assert out["omp_wait_policy"] == os.environ.get("OMP_WAIT_POLICY")
