"""``python -m uav_pursuit_env.compile``: the kernels compiled ahead of time, so that a later
process loads them from the cache and says nothing about compiling."""

import os
import subprocess
import sys

import pytest

from uav_pursuit_env.compiled import COMPILE_NOTICE

FIRST_STEP = ("import uav_pursuit_env; env = uav_pursuit_env.parallel_env('cooperative', obs_mode='truth', "
              "message_dim=6); env.reset(seed=0); env.step({a: env.action_space(a).sample() for a in env.agents})")


def _run(args: list[str], cache: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache)
    return subprocess.run([sys.executable, *args], env=env, capture_output=True, text=True, timeout=600)


def test_compiling_ahead_of_time_leaves_nothing_to_compile(tmp_path):
    cache = str(tmp_path / "numba")
    done = _run(["-m", "uav_pursuit_env.compile", "--modes", "truth"], cache)
    assert done.returncode == 0, done.stderr
    assert COMPILE_NOTICE in done.stderr and "[compile] done in" in done.stderr
    later = _run(["-c", FIRST_STEP], cache)
    assert later.returncode == 0, later.stderr
    assert COMPILE_NOTICE not in later.stderr


@pytest.mark.parametrize("modes", ["", "truth,sight"])
def test_unknown_modes_are_refused_naming_the_option(modes, tmp_path):
    refused = _run(["-m", "uav_pursuit_env.compile", "--modes", modes], str(tmp_path / "numba"))
    assert refused.returncode == 2 and "--modes must name some of" in refused.stderr
