"""Behaviour is pinned: seeded episodes of the default scenarios replay as recorded.

``tests/data/fault_free_traces.npz`` holds episodes written by :func:`record` (``python
tests/test_regression.py --record``): observations, rewards, diagnostics, the number of random
blocks drawn and every slot's episode count (compared exactly, so that a part which draws while
switched off -- a fault, a noise process -- fails here). The traces are re-recorded only for an intended change of behaviour, once
per change, named in the commit (git log tests/data).

Two promises, tested apart:

- **Bit for bit on one install.** The same seed gives the same episode across processes and
  numba thread counts: :func:`test_one_install_replays_bit_for_bit` records every case in a fresh
  process on one thread and compares it with this process's run with ``np.array_equal``. Where
  the install is the one that recorded the pinned traces (the same versions of Python, NumPy,
  SciPy and numba, stored in the file as ``versions``), the pinned floats must match bit for bit
  too.
- **The same behaviour on any allowed install.** Another NumPy/SciPy/numba (and their BLAS/LAPACK
  and LLVM) rounds the filters' linear algebra differently in the last bits: 2,880 NEES values
  of one case moved by up to 6e-12 between two installs that ``pip`` resolved months apart. So
  across installs the pinned floats are compared to :data:`RTOL` relative (plus :data:`ATOL`
  absolute for values near zero; observations are scaled to order one), the number of random
  draws exactly. The dependency ranges stay open; the tolerance is what absorbs them.
"""

from __future__ import annotations

import json
import os
import pathlib
import platform
import subprocess
import sys

import numpy as np
import pytest

import uav_pursuit_env
from uav_pursuit_env.sim import topology as topo
from uav_pursuit_env.control.scripted import ScriptedPolicy
from uav_pursuit_env.envs.wrappers import ResidualController
from uav_pursuit_env.scenarios import NoiseConfig, make_scenario
from uav_pursuit_env.world import PursuitWorld

DATA = pathlib.Path(__file__).resolve().parent / "data" / "fault_free_traces.npz"
STEPS = 240
STRIDE = 8
#: Cross-install tolerances of the pinned floats (module docstring): 1e-9 relative, 1e-12 absolute.
RTOL, ATOL = 1e-9, 1e-12
FLOATS = ("obs", "rewards", "distances", "nees")

#: name -> (scenario overrides, policy: "scripted", "random" or "residual" (random residuals of
#: the scripted policy, residual_scale 0.25), batch size)
CASES = {
    "measurement_scripted": (dict(obs_mode="measurement"), "scripted", 2),
    "estimate_scripted": (dict(obs_mode="estimate"), "scripted", 2),
    "truth_random_switching": (dict(obs_mode="truth", topology=topo.thesis_switching_3(dwell=2.0)), "random", 2),
    "colored_process_scripted": (dict(obs_mode="measurement", noise=NoiseConfig(
        seeker="colored", gps="colored", process_variance=(0.01, 1e-5, 1e-5))), "scripted", 1),
    "range_noise_estimate_random": (dict(obs_mode="estimate", noise=NoiseConfig(seeker="range")), "random", 1),
    "residual_measurement": (dict(obs_mode="measurement"), "residual", 1),
    "pursuit_scripted": (dict(), "scripted", 2),
}


def _scenario(name: str):
    overrides, _, _ = CASES[name]
    base = "pursuit" if name.startswith("pursuit") else "cooperative"
    return make_scenario(base, max_steps=100, **overrides)  # max_steps 100: auto-resets inside the trace


def trace(name: str) -> dict[str, np.ndarray]:
    """Observations (every STRIDE-th step), rewards, distances and the final generator state."""
    _, kind, batch = CASES[name]
    scenario = _scenario(name)
    world = PursuitWorld(scenario, batch)
    world.seed(1234)
    policy = ScriptedPolicy(scenario) if kind == "scripted" else None
    residual = ResidualController(scenario, 0.25) if kind == "residual" else None
    action_rng = np.random.default_rng(99)
    obs = world.reset()
    observations, rewards, distances, nees = [obs.copy()], [], [], []
    for k in range(STEPS):
        if policy is not None:
            actions = policy.act_batch(obs)
        else:
            actions = action_rng.uniform(-1.1, 1.1, (batch, world.n, world.action_dim))
        if residual is not None:
            actions, _ = residual.compose(obs, actions)
        obs, reward, terminated, truncated, info = world.step(actions)
        rewards.append(reward)
        distances.append(info.distance_to_slot)
        if info.own_nees is not None:
            nees.append(np.concatenate((info.own_nees, np.nan_to_num(info.target_nees, nan=-1.0)), axis=-1))
        if (k + 1) % STRIDE == 0:
            observations.append(obs.copy())
        done = terminated | truncated
        if np.any(done):
            obs = world.reset(done)
    out = {
        "obs": np.array(observations), "rewards": np.array(rewards), "distances": np.array(distances),
        "draws": np.array([world.episode_seeds.drawn, *world.episode_seeds.episode]),
    }
    if nees:
        out["nees"] = np.array(nees)
    return out


def env_info_keys() -> list[str]:
    """The per-agent info keys of the default env, every observation mode."""
    keys = []
    for mode in ("truth", "measurement", "estimate"):
        env = uav_pursuit_env.parallel_env(obs_mode=mode)
        env.reset(seed=0)
        _, _, _, _, infos = env.step({a: np.zeros(env.action_space(a).shape) for a in env.agents})
        keys.append(f"{mode}:" + ",".join(sorted(infos["chaser_0"])))
    return keys


def install_versions() -> str:
    """The versions that decide the floats' last bits: Python, NumPy, SciPy, numba, llvmlite."""
    import llvmlite
    import numba
    import scipy

    return json.dumps({"python": platform.python_version(), "numpy": np.__version__, "scipy": scipy.__version__,
                       "numba": numba.__version__, "llvmlite": llvmlite.__version__,
                       "machine": platform.machine()}, sort_keys=True)


def traces() -> dict[str, np.ndarray]:
    """Every case's trace, keyed ``case/array``."""
    return {f"{name}/{key}": value for name in CASES for key, value in trace(name).items()}


def record(path: pathlib.Path = DATA, with_info_keys: bool = True) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays = traces()
    if with_info_keys:
        arrays["info_keys"] = np.array(env_info_keys())
        arrays["versions"] = np.array(install_versions())
    np.savez_compressed(path, **arrays)


@pytest.fixture(scope="module")
def pinned():
    with np.load(DATA) as data:
        return {k: data[k] for k in data.files}


@pytest.fixture(scope="module")
def replayed():
    """This process's traces (numba's default thread count)."""
    return traces()


def recording_install(pinned) -> bool:
    return "versions" in pinned and str(pinned["versions"]) == install_versions()


@pytest.mark.parametrize("name", list(CASES))
def test_fault_free_episode_replays_pinned_trace(pinned, replayed, name):
    now = {k.split("/", 1)[1]: v for k, v in replayed.items() if k.startswith(name + "/")}
    assert set(now) == {k.split("/", 1)[1] for k in pinned if k.startswith(name + "/")}
    assert np.array_equal(now["draws"], pinned[f"{name}/draws"]), "a different number of random draws or episodes"
    for key in FLOATS:
        if key in now:
            if recording_install(pinned):
                assert np.array_equal(now[key], pinned[f"{name}/{key}"]), f"{key}: not bit for bit on the recording install"
            np.testing.assert_allclose(now[key], pinned[f"{name}/{key}"], rtol=RTOL, atol=ATOL, err_msg=key)


def test_one_install_replays_bit_for_bit(replayed, tmp_path):
    """The traces of a fresh process on one numba thread equal this process's, bit for bit."""
    path = tmp_path / "traces.npz"
    code = (f"import sys; sys.path.insert(0, {str(pathlib.Path(__file__).parent)!r}); import pathlib, test_regression; "
            f"test_regression.record(pathlib.Path({str(path)!r}), with_info_keys=False)")
    env = {**os.environ, "NUMBA_NUM_THREADS": "1"}
    subprocess.run([sys.executable, "-c", code], check=True, env=env, timeout=600)
    with np.load(path) as other:
        assert set(other.files) == set(replayed)
        unequal = [k for k in other.files if not np.array_equal(other[k], replayed[k], equal_nan=True)]
    assert not unequal, f"not bit for bit across processes and thread counts: {unequal}"


def test_default_info_keys_are_kept(pinned):
    """New info keys may be added; none of the old ones may go."""
    for before, now in zip(pinned["info_keys"], env_info_keys()):
        mode, keys = str(before).split(":")
        now_mode, now_keys = now.split(":")
        assert mode == now_mode
        assert set(keys.split(",")) <= set(now_keys.split(",")), mode


if __name__ == "__main__":
    if "--record" not in sys.argv:
        raise SystemExit("usage: python tests/test_regression.py --record  (only for an intended change of behaviour)")
    record()
