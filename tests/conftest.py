"""Fixtures every test module shares."""

from __future__ import annotations

import sys

import pytest


@pytest.fixture(autouse=True)
def one_torch_thread_per_test():
    """Every test starts with torch on one thread and leaves it so.

    A training result depends on torch's thread count (a float32 sum rounds differently over
    another number of threads), and the test workers share two cores: pinned here, no test's
    numbers depend on the machine's load or on which test ran before it in the same worker.
    """
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_num_threads(1)
    yield
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_num_threads(1)


@pytest.fixture(scope="module")
def training_threads():
    """For tests that train: torch and numba on one thread each (numba's kernels give the same
    bits on any thread count; one thread only keeps two workers on two cores from contending). Use it
    as ``pytestmark = pytest.mark.usefixtures("training_threads")``."""
    import numba

    before = numba.get_num_threads()
    numba.set_num_threads(1)
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_num_threads(1)
    yield
    numba.set_num_threads(before)
