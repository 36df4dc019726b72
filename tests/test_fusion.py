"""Fusion of target estimates over the graph (estimation.fusion, docs/dissertation.md#fusion):
covariance intersection is never over-confident whatever the correlation, its weight maximises the
information, messages carry estimates exactly, and a chaser that never measures holds a consistent
estimate through its neighbours -- over perfect links and with 20 % packet loss."""

import numpy as np
import pytest

from uav_pursuit_env.control.scripted import MESSAGE_DIM, ScriptedPolicy
from uav_pursuit_env.estimation import fusion
from uav_pursuit_env.estimation.consistency import chi2_band
from uav_pursuit_env.scenarios import EstimationConfig, FaultConfig, LinkFaults, make_scenario
from uav_pursuit_env.sim import target_estimate
from uav_pursuit_env.sim import topology as topo
from uav_pursuit_env.world import PursuitWorld


def _random_joint(rng, n, k, rho):
    """A joint covariance of two estimates' errors (``n`` and ``k`` components) whose cross block
    is scaled to correlation strength ``rho`` (a valid covariance for |rho| <= 1)."""
    A = rng.normal(size=(n, n))
    B = rng.normal(size=(k, k))
    Pa, Pb = A @ A.T + 0.1 * np.eye(n), B @ B.T + 0.1 * np.eye(k)
    La, Lb = np.linalg.cholesky(Pa), np.linalg.cholesky(Pb)
    Q, _ = np.linalg.qr(rng.normal(size=(max(n, k), max(n, k))))
    X = rho * La @ Q[:n, :k] @ Lb.T
    return np.block([[Pa, X], [X.T, Pb]])


@pytest.mark.parametrize("n,k", [(6, 6), (9, 6), (9, 9)])
@pytest.mark.parametrize("rho", [0.0, 0.5, -0.9, 0.999])
def test_intersection_is_never_over_confident_under_unknown_correlation(n, k, rho):
    rng = np.random.default_rng(n * 10 + k)
    for _ in range(20):
        joint = _random_joint(rng, n, k, rho)
        Pa, Pb = joint[:n, :n], joint[n:, n:]
        _, P_f, G, ok = fusion.intersect(np.zeros(n), Pa, np.zeros(k), Pb)
        assert ok
        K = (np.eye(n) - G)[:, :k]  # e_f = G e_a + K e_b (G = I - K H, H the first k components)
        M = np.hstack((G, K))
        actual = M @ joint @ M.T
        assert np.linalg.eigvalsh(P_f - actual).min() >= -1e-9 * np.abs(actual).max()


@pytest.mark.parametrize("n, k, rho", [(6, 6, 0.3), (9, 6, 0.0), (15, 9, -0.5), (9, 9, 0.99), (4, 2, 0.9)])
def test_the_weight_maximises_the_fused_information(n, k, rho):
    rng = np.random.default_rng(n * 100 + k)
    grid = np.linspace(*fusion.WEIGHT_BOUNDS, 4001)
    H = np.eye(k, n)
    for _ in range(5):
        joint = _random_joint(rng, n, k, rho)
        Pa, Pb = joint[:n, :n], joint[n:, n:]
        Pb = Pb * rng.choice([1e-3, 1.0, 1e3])  # neighbours far better or far worse: weights at the ends
        info = lambda w: np.linalg.slogdet(w * np.linalg.inv(Pa) + (1 - w) * H.T @ np.linalg.inv(Pb) @ H)[1]
        w = fusion.intersection_weight(Pa, H, Pb)
        assert fusion.WEIGHT_BOUNDS[0] <= w <= fusion.WEIGHT_BOUNDS[1]
        assert info(w) >= max(info(g) for g in grid) - 1e-9


def test_the_weight_is_computed_per_batch_element():
    rng = np.random.default_rng(7)
    joints = np.stack([_random_joint(rng, 9, 6, 0.2) for _ in range(6)]).reshape(2, 3, 15, 15)
    Pa, Pb = joints[..., :9, :9], joints[..., 9:, 9:]
    w = fusion.intersection_weight(Pa, np.eye(6, 9), Pb)
    assert w.shape == (2, 3)
    for i in np.ndindex(2, 3):
        assert w[i] == fusion.intersection_weight(Pa[i], np.eye(6, 9), Pb[i])


def test_a_message_carries_an_estimate_exactly_and_drops_what_it_cannot():
    rng = np.random.default_rng(0)
    A = rng.normal(size=(4, 9, 9))
    P = A @ np.swapaxes(A, -1, -2) * 0.01 + 1e-3 * np.eye(9)
    x = rng.normal(size=(4, 9)) * np.array([200.0] * 3 + [10.0] * 3 + [10.0, 1.0, 1.0])
    x[3, 0] = 2e4  # beyond the channel's range: saturates
    held = np.array([True, True, False, True])
    msg = target_estimate.encode_estimate(x, P, held)
    assert msg.shape == (4, target_estimate.ESTIMATE_MESSAGE_DIM) and np.all(np.abs(msg) <= 1.0)
    np.testing.assert_array_equal(msg[2], 0.0)
    mean, cov, ok = target_estimate.decode_estimate(msg)
    np.testing.assert_array_equal(ok, [True, True, False, False])
    np.testing.assert_allclose(mean[:2], x[:2], rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(cov[:2], P[:2], rtol=1e-6, atol=1e-12)


def _nees_coverage(scenario, episodes=20, seed=321, settle=100):
    world = PursuitWorld(scenario, episodes)
    world.seed(seed)
    obs, policy = world.reset(), ScriptedPolicy(scenario)
    nees, held = [], []
    for _ in range(scenario.max_steps):
        obs, *_, info = world.step(policy.act_batch(obs))
        nees.append(info.target_nees.copy())
        held.append(world.filters.target_started.copy())
    nees, held = np.array(nees)[settle:], np.array(held)[settle:]
    lo, hi = chi2_band(6, episodes)
    coverage = [float(np.mean(((a := np.nanmean(nees[:, :, i], axis=1)) >= lo) & (a <= hi)))
                for i in range(scenario.n_chasers)]
    return coverage, held.mean(axis=(0, 1))


def _default_task_block(block: int) -> dict:
    """benchmarks/target_estimation.py's seed block ``block`` of the default task (20 episodes)."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from benchmarks.target_estimation import CASES, SEED, measure

    _, links, window = CASES[0]  # fault-free
    return measure(20, links, window, SEED + 20 * block)


def _assert_consistent(result: dict) -> None:
    for i, chaser in enumerate(result["chasers"]):
        assert chaser["held"] == 1.0, i
        assert chaser["coverage"] >= 0.9, (i, chaser)
        assert chaser["median_nees"] == pytest.approx(6.0, rel=0.1), (i, chaser)  # neither over- nor under-confident


def test_the_default_task_keeps_every_chasers_estimate_consistent():
    """Estimate mode, the evaluation table's 20 episodes: the pinned chaser's onboard seeker (its
    navigation error as consider states) and the fused estimates of the two others; per chaser, NEES
    of [p, v] in the 95 % band at >= 90 % of the steps after 5 s, median within 10 % of the dof."""
    _assert_consistent(_default_task_block(0))


@pytest.mark.slow
@pytest.mark.parametrize("block", [1, 2])
def test_the_default_task_is_consistent_on_other_seed_blocks(block):
    _assert_consistent(_default_task_block(block))


@pytest.mark.parametrize("links", [None, LinkFaults(loss=0.2)])
def test_a_chaser_two_hops_from_the_pinned_one_holds_a_consistent_estimate(links):
    """Chain 0 -> 1 -> 2, only 0 pinned: chaser 2 hears only chaser 1, which never measures."""
    sc = make_scenario("cooperative", obs_mode="estimate", topology=topo.thesis_chain_3(), max_steps=300,
                       faults=None if links is None else FaultConfig(links=links))
    coverage, held = _nees_coverage(sc)
    assert np.all(held >= 0.9)
    assert min(coverage) >= (0.9 if links is None else 0.85), coverage


def test_without_fusion_the_unpinned_chasers_hold_no_estimate():
    sc = make_scenario("cooperative", obs_mode="estimate", max_steps=120, estimation=EstimationConfig(fusion="none"),
                       message_dim=MESSAGE_DIM)  # the scripted policy's consensus channel
    _, held = _nees_coverage(sc, episodes=4, settle=20)
    assert held[0] == 1.0 and held[1] == held[2] == 0.0


def test_fusion_options_are_checked():
    with pytest.raises(ValueError, match="estimation.fusion needs at least one pinned agent"):
        make_scenario("cooperative", obs_mode="estimate",
                      topology=topo.Topology(np.ones((3, 3)) - np.eye(3), np.zeros(3), require_reachable=False))
    with pytest.raises(ValueError, match="estimation.fusion needs target_filter='cartesian'"):
        EstimationConfig(target_filter="literal")
    with pytest.raises(ValueError, match="estimation.fusion must be one of"):
        EstimationConfig(fusion="average")
    with pytest.raises(ValueError, match="estimation.target_filter must be one of"):
        EstimationConfig(target_filter="ukf", fusion="none")
    # the thesis's flow needs no pinned agent to be checked
    make_scenario("cooperative", obs_mode="estimate", estimation=EstimationConfig(fusion="none"),
                  topology=topo.Topology(np.ones((3, 3)) - np.eye(3), np.zeros(3), require_reachable=False))


def test_a_fusion_that_cannot_be_computed_is_skipped_and_counted():
    """A neighbour's covariance that lost definiteness: that intersection is skipped for the period,
    the chaser keeps its estimate, the others fuse, and no exception escapes the step."""
    sc = make_scenario("cooperative", obs_mode="estimate", max_steps=60)
    world = PursuitWorld(sc, 2)
    world.seed(3)
    policy = ScriptedPolicy(sc)
    obs = world.reset()
    for _ in range(30):
        obs, *_ = world.step(policy.act_batch(obs))
    tracker = world.filters.target
    assert tracker.started.all() and tracker.skipped_fusions == 0
    mean, cov = tracker.shared
    heard = np.zeros((2, 3, 2), dtype=bool)
    heard[:, 1, 0] = True  # chaser 1 hears its first neighbour in both episodes
    means = np.broadcast_to(mean[:, None, :1], (2, 3, 2, mean.shape[-1])).copy()
    covs = np.broadcast_to(cov[:, None, :1], (2, 3, 2) + cov.shape[-2:]).copy()
    covs[0, 1, 0] = -np.eye(cov.shape[-1])  # episode 0's packet: not a covariance
    before = tracker.state[0, 1].copy(), tracker.covariance[0, 1].copy()
    fused_before = tracker.state[1, 1].copy()
    world.filters.fuse(means, covs, heard)
    assert tracker.skipped_fusions == 1 and world.filters.skipped_fusions == 1
    np.testing.assert_array_equal(tracker.state[0, 1], before[0])
    np.testing.assert_array_equal(tracker.covariance[0, 1], before[1])
    assert not np.array_equal(tracker.state[1, 1], fused_before)  # the healthy episode fused
