"""The ParallelEnv's step at B = 1 stays a few dozen Python calls around its compiled kernels.

A count, not a time (timing belongs to ``benchmarks/throughput.py``): the number of Python functions
one ``step`` enters, by ``sys.setprofile``, is the same on every machine. The budgets sit a little
above today's counts (truth 47, measurement 80, of which NumPy's own Python wrappers are 4 and 6), so
a change that puts Python work back on the per-step path fails here and says how much.
"""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks.throughput import python_calls
from uav_pursuit_env import parallel_env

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
