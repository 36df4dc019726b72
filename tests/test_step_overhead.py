"""The ParallelEnv's step at B = 1 stays a few dozen Python calls around its compiled kernels.

A count, not a time (timing belongs to ``benchmarks/throughput.py``): the number of Python functions
one ``step`` enters, by ``sys.setprofile``, does not depend on the machine or its load (it may on
the Python version: 3.12 inlines comprehensions). The budgets sit a little above the counts on
Python 3.11 (truth 47, measurement 79, of which NumPy's own Python wrappers are 3 and 4), so a
change that puts Python work back on the per-step path fails here and says how much.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # benchmarks/ lives at the repository root, not in the wheel
    sys.path.insert(0, str(ROOT))

from benchmarks.throughput import python_calls  # noqa: E402
from uav_pursuit_env import parallel_env  # noqa: E402

BUDGETS = {"truth": 50, "measurement": 85}


@pytest.mark.parametrize("mode", list(BUDGETS))
def test_a_step_enters_at_most_its_budget_of_python_functions(mode):
    env = parallel_env("cooperative", obs_mode=mode)
    env.reset(seed=0)
    actions = {a: np.zeros(env.action_space(a).shape, dtype=np.float32) for a in env.agents}
    env.step(actions)  # the first step may compile or cache
    calls = python_calls(lambda: env.step(actions))
    assert 10 < calls <= BUDGETS[mode], f"one {mode}-mode step entered {calls} Python functions"


def test_the_count_sees_every_python_function_a_call_enters():
    def leaf():
        return 1

    def two_leaves():
        return leaf() + leaf()

    assert python_calls(two_leaves) == 2  # its two leaves; the function called is not counted
    assert python_calls(lambda: two_leaves()) == 3


def test_the_count_leaves_a_profiler_and_the_collector_as_it_found_them():
    import gc

    def outer(frame, event, arg):
        return None

    sys.setprofile(outer)
    try:
        python_calls(lambda: None)
        assert sys.getprofile() is outer
    finally:
        sys.setprofile(None)
    assert gc.isenabled()
