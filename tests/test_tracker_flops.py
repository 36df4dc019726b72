"""The tracker's analytic flop count (``benchmarks/tracker_flops.py``) and the floor line the
throughput benchmark prints from it."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # benchmarks/ lives at the repository root, not in the wheel
    sys.path.insert(0, str(ROOT))

from benchmarks import throughput  # noqa: E402
from benchmarks.tracker_flops import fusion_flops, matmul, predict_flops, tracker_flops, update_flops  # noqa: E402
from uav_pursuit_env.scenarios import EstimationConfig, make_scenario  # noqa: E402
from uav_pursuit_env.world import PursuitWorld  # noqa: E402


def estimate_world(**overrides) -> PursuitWorld:
    world = PursuitWorld(make_scenario("cooperative", obs_mode="estimate", **overrides), batch_size=1)
    world.seed(0)
    world.reset()
    return world


def test_a_product_counts_a_multiply_and_an_add_per_term():
    assert matmul(2, 3, 4) == 2 * 2 * 3 * 4


def test_the_default_task_averages_its_graph_over_the_team():
    count = tracker_flops(estimate_world())
    # the cooperative graph: chaser 0 pinned; chasers 0 and 1 hear one chaser, chaser 2 hears two
    assert count.measuring == pytest.approx(1 / 3) and count.heard == pytest.approx(4 / 3)
    assert count.per_chaser_step == pytest.approx(count.predict + count.update / 3 + 4 * count.fusion / 3)
    # the onboard seeker's consider states: a 9 x 6 cross-covariance carried through every part
    assert (count.predict, count.update, count.fusion) == (predict_flops(9, 6), update_flops(9, 6), fusion_flops(9, 9, 6))


def test_the_consider_states_cost_exactly_their_products():
    assert predict_flops(9, 6) - predict_flops(9, 0) == matmul(9, 9, 6) + matmul(9, 6, 6)
    assert fusion_flops(9, 9, 6) - fusion_flops(9, 9, 0) == matmul(9, 9, 6)
    assert update_flops(9, 6) > update_flops(9, 0)


def test_a_wider_shared_estimate_costs_more_to_intersect():
    assert fusion_flops(9, 6, 0) < fusion_flops(9, 9, 0)


def test_without_fusion_nothing_is_intersected():
    count = tracker_flops(estimate_world(estimation=EstimationConfig(fusion="none")))
    assert count.heard == 0 and count.per_chaser_step == pytest.approx(count.predict + count.update / 3)


def test_the_floor_charges_the_whole_step_to_the_trackers_flops(monkeypatch):
    monkeypatch.setattr(throughput, "one_core_gflops", lambda: 40.0)
    step = throughput.Result("batched", "uav PursuitWorld", "estimate", 1024, 3, cpu_env_steps_per_s=10_000.0)
    floor = throughput.tracker_floor([step])
    achieved = floor["per_chaser_step"] * 10_000.0 * 3 / 1e9
    assert floor["gflops_per_cpu_second"] == pytest.approx(achieved)
    assert floor["fraction_of_core"] == pytest.approx(achieved / 40.0)
    assert throughput.tracker_floor([]) is None  # no estimate-mode world case in the run


def test_one_cores_dgemm_rate_is_measured():
    assert 0.1 < throughput.one_core_gflops() < 1e4
