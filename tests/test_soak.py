"""A small soak (benchmarks/soak.py): the hardest case -- estimate mode, every link and sensor fault
on, bang-bang actions or the scripted policy -- runs without an exception or a non-finite value."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from benchmarks.soak import soak_round  # noqa: E402


@pytest.mark.parametrize("scripted", [False, True], ids=["bang-bang", "scripted"])
def test_every_fault_at_once_never_raises_nor_goes_non_finite(scripted):
    rng = np.random.default_rng(11)
    for _ in range(2):
        counts = soak_round(rng, batch=8, steps=300, scripted=scripted, every_fault=True)
        assert counts["nan"] == 0, counts
        assert counts["agent_steps"] == 8 * 3 * 300
        assert counts["skipped_fusions"] >= 0 and counts["repairs"] >= 0
