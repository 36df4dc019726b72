"""The reproduction harness: every thesis preset runs, writes its figures, and gives finite numbers;
the dissertation's claims the results table states hold (convergence, cooperative bounds), and the
literal-vs-improved comparisons are measured."""

import json

import numpy as np
import pytest

from uav_pursuit_env.experiments import reproduce as rp
from uav_pursuit_env.scenarios import THESIS_PRIORS, make_scenario

SHORT = 20  # control periods (1 s) for the smoke runs
SINGLE_TRUTH = ["thesis_3_1_case1", "thesis_3_1_case2", "thesis_3_1_straight", "thesis_3_1_circle", "thesis_3_1_helix"]
COOP_TRUTH = ["thesis_4_2_topology1", "thesis_4_2_topology2", "thesis_4_2_switching3", "thesis_4_2_switching4"]


def _finite_numbers(tree):
    """Every float in a nested dict / list (None allowed for 'not applicable')."""
    if isinstance(tree, dict):
        for v in tree.values():
            yield from _finite_numbers(v)
    elif isinstance(tree, list):
        for v in tree:
            yield from _finite_numbers(v)
    elif isinstance(tree, float):
        yield tree


@pytest.mark.parametrize("name", list(rp.CASES))
def test_every_preset_runs_writes_figures_and_finite_numbers(name, tmp_path):
    res = rp.run_case(name, runs=2, out=tmp_path, seed=1, steps=SHORT)
    expected = {"trajectory", "position_errors", "speed_angle_errors"}
    sc = rp.CASES[name].scenario
    if sc.obs_mode == "measurement":
        expected |= {"target_estimation", "own_estimation", "nees", "pcrb"}
        if sc.n_chasers == 1:
            expected.add("derivative")
    if sc.noise.seeker == "range" and sc.obs_mode != "truth":
        expected.add("measurement_variance")
    assert {f[len(name) + 1 : -4] for f in res["figures"]} == expected
    for fig in res["figures"]:
        data = (tmp_path / fig).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    assert set(res["variants"]) == set(rp.CASES[name].variants)
    for metrics in res["variants"].values():
        assert metrics["duration"] == pytest.approx(SHORT * sc.dt)
        assert metrics["error_5s"] is None  # beyond the short horizon
        numbers = list(_finite_numbers(metrics))
        assert numbers and all(np.isfinite(numbers))
        if sc.obs_mode == "measurement":
            assert metrics["monte_carlo"] and metrics["runs"] == 2
            assert 0.0 <= metrics["nees_target"]["coverage"] <= 1.0


@pytest.mark.parametrize("name", SINGLE_TRUTH)
def test_perfect_information_single_uav_converges_below_a_millimetre_by_20_s(name):
    trace = rp.simulate(make_scenario(name))
    pos, _ = rp.tracking_errors(trace)
    dist = np.linalg.norm(pos[0, :, 0], axis=-1)
    assert dist[0] > 50.0  # starts far away
    assert dist[int(round(20.0 / 0.05))] < 1e-3


def _steady_max(scenario, controller=None):
    trace = rp.simulate(scenario, controller=controller)
    pos, _ = rp.tracking_errors(trace)
    return np.linalg.norm(pos[0], axis=-1).max(axis=-1)[rp._window(trace.t)].max()


@pytest.mark.parametrize("name", COOP_TRUTH)
def test_cooperative_perfect_information_meets_the_stated_bound(name):
    assert _steady_max(make_scenario(name)) <= rp.CASES[name].bound


@pytest.mark.parametrize("name", ["thesis_4_2_topology1", "thesis_4_2_switching3"])
def test_improved_feedforward_removes_the_literal_laws_lag(name):
    sc = make_scenario(name)
    literal, improved = (_steady_max(sc, rp.variant_controller(sc, v)) for v in ("literal", "improved"))
    # Eq. 4.7 feeds the target velocity forward only at the pinned node: the others lag ~|v_r|/alpha
    assert literal > 20 * improved
    assert literal < 20.0  # ... but stay bounded (UUB)


@pytest.mark.parametrize("name", ["thesis_4_3_fixed", "thesis_4_3_switching"])
def test_cooperative_estimation_run_from_the_stated_estimates_meets_the_stated_bound(name):
    sc = make_scenario(name)
    trace = rp.simulate(sc, 1, rp.case_seed(0, name), THESIS_PRIORS[name])
    metrics = rp.case_metrics(trace, mc=False)
    assert metrics["run0_error_steady_max"] <= rp.CASES[name].bound
    assert metrics["target_est_pos_rms"] < 3.0  # the pinned UAV's target EKF converges


def test_nees_statistics_cover_a_consistent_filter():
    rng = np.random.default_rng(3)
    t = np.arange(201) * 0.05
    samples = rng.chisquare(6, size=(40, len(t), 1))  # 40 consistent runs of a 6-state filter
    st = rp._nees_stats(samples, t)
    assert st["samples"] == 40
    assert 0.9 <= st["coverage"] <= 1.0
    assert st["median_nees"] == pytest.approx(6.0, rel=0.1)
    st_bad = rp._nees_stats(4 * samples, t)  # a filter 4x overconfident
    assert st_bad["coverage"] < 0.05 and st_bad["fraction_above"] > 0.95


def test_onboard_reading_breaks_the_literal_filter_and_the_cartesian_one_stays_nearer_consistent():
    """The dissertation's filter with an onboard seeker (R inflated by the chaser's covariance, Eq. 2.9's
    Jacobian near the chaser) is far over-confident; the package's filter much less so (it still
    falls short below a metre, docs/dissertation.md#converted-measurement). Compared by the median
    NEES: the literal filter's covariance can turn indefinite, and one negative quadratic form of
    -1e4 would swamp a mean."""
    median = {}
    for name in ("thesis_3_2_white", "thesis_3_2_white_onboard"):
        for filt in ("literal", "cartesian"):
            trace = rp.simulate(make_scenario(name), 7, 5, THESIS_PRIORS[name], steps=200, target_filter=filt)
            nees = rp.case_metrics(trace, mc=True)["nees_target"]
            median[name, filt] = nees["median_nees"]
            if filt == "cartesian":
                assert nees["negative_fraction"] == 0.0
    assert median["thesis_3_2_white", "cartesian"] < 12.0
    assert median["thesis_3_2_white_onboard", "literal"] > 3 * median["thesis_3_2_white", "cartesian"]
    assert median["thesis_3_2_white_onboard", "cartesian"] < 0.6 * median["thesis_3_2_white_onboard", "literal"]


def test_dirty_derivative_is_not_a_differentiator_and_the_model_is_best():
    sc = make_scenario("thesis_3_2_white")
    trace = rp.simulate(sc, 3, 2, THESIS_PRIORS["thesis_3_2_white"], steps=200)
    comp = rp._derivative_comparison(trace, sc.dt)
    vel, acc = comp["velocity"], comp["acceleration"]
    thesis, diff, model = (next(v for k, v in vel.items() if k.startswith(p)) for p in ("thesis", "diff", "model"))
    # H(s) = (0.1 s + 55)/(s + 50) has DC gain 1.1: applied to a position it returns ~1.1 x position
    assert thesis > 100 * model
    assert model < diff < thesis
    assert acc["model at estimate"] < acc["thesis H(s)"]


def test_initial_estimates_keep_run_0_and_draw_the_rest_from_p0():
    name = "thesis_4_3_fixed"
    sc = make_scenario(name)
    prior = THESIS_PRIORS[name]
    tgt, own = rp.initial_estimates(prior, sc, 2001, np.random.default_rng(0))
    np.testing.assert_allclose(tgt[0], np.broadcast_to(prior.target_mean, (3, 6)))
    np.testing.assert_allclose(own[0], prior.own_means)
    err = own[1:, :, :5] - np.asarray(sc.initial.chasers)[:, :5]
    np.testing.assert_allclose(err.std(axis=0), 1.0, atol=0.06)  # P0 = I
    np.testing.assert_allclose(tgt[1:, 0], tgt[1:, 2])  # one target draw per run, shared by its chasers


def test_simulation_is_deterministic_per_seed():
    sc = make_scenario("thesis_3_3_colored")
    prior = THESIS_PRIORS["thesis_3_3_colored"]
    a, b, c = (rp.simulate(sc, 3, seed, prior, steps=15) for seed in (4, 4, 5))
    for field in ("chasers", "target", "own_est", "target_nees"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
    assert not np.array_equal(a.own_est, c.own_est)
    assert rp.case_seed(0, "a") != rp.case_seed(0, "b") and rp.case_seed(0, "a") == rp.case_seed(0, "a")


def test_parallel_run_equals_serial_run(tmp_path):
    names = ["thesis_3_1_case2", "thesis_3_2_white"]
    serial = rp.reproduce(names, 1, tmp_path / "s", seed=7, jobs=1, progress=False, steps=5)
    parallel = rp.reproduce(names, 1, tmp_path / "p", seed=7, jobs=2, progress=False, steps=5)
    assert list(parallel["cases"]) == names
    for n in names:
        assert parallel["cases"][n]["variants"] == serial["cases"][n]["variants"]


def test_cli_writes_results_table(tmp_path, capsys):
    assert rp.main(["--case", "thesis_3_1_case1", "--runs", "1", "--out", str(tmp_path), "--no-progress", "--jobs", "1"]) == 0
    results = json.loads((tmp_path / "results.json").read_text())
    case = results["cases"]["thesis_3_1_case1"]
    assert case["bound_met"] is True
    assert case["variants"]["improved"]["error_20s"] < 1e-3
    md = (tmp_path / "results.md").read_text()
    assert "| thesis_3_1_case1 | 3.1 | improved |" in md
    assert "wrote 1 case(s)" in capsys.readouterr().out


def test_cli_rejects_bad_arguments(tmp_path):
    with pytest.raises(SystemExit):
        rp.main(["--case", "no_such_case", "--out", str(tmp_path)])
    with pytest.raises(SystemExit):
        rp.main(["--all", "--runs", "0", "--out", str(tmp_path)])
    with pytest.raises(ValueError, match="unknown case"):
        rp.reproduce(["nope"], 1, tmp_path)
    with pytest.raises(ValueError, match="variant"):
        rp.variant_controller(make_scenario("thesis_4_2_topology1"), "best")
    with pytest.raises(ValueError, match="prior is required"):
        rp.simulate(make_scenario("thesis_3_2_white"))


def test_the_default_filter_is_consistent_over_monte_carlo_runs():
    """The small version of the acceptance (the full 50-run one is marked slow): Section 3.2's case,
    20 runs, target and own NEES inside the two-sided 95 % band."""
    name = "thesis_3_2_white"
    trace = rp.simulate(make_scenario(name), 21, 11, THESIS_PRIORS[name])
    metrics = rp.case_metrics(trace, mc=True)
    assert metrics["nees_target"]["coverage"] >= 0.85 and metrics["nees_own"]["coverage"] >= 0.85


#: The Monte Carlo cases the default filter meets the acceptance on (>= 90 % NEES coverage, RMSE
#: <= 1.5 x the bound), and the reasons the others fall short (docs/dissertation.md#converted-measurement,
#: docs/results_thesis/results.md); a strict xfail, so an improvement shows up.
CONSISTENT = {"thesis_3_2_white": None,
              "thesis_3_2_white_onboard": "the chaser flies within a metre of the target, below the range noise",
              "thesis_3_2_white_onboard_standoff": None,
              "thesis_3_3_colored": "slightly over-confident with purely colored seeker noise (median NEES 6.05-6.39 over three blocks)",
              "thesis_3_4_range": "the chaser flies within a metre of the target, below the range noise",
              "thesis_3_4_range_standoff": "over-confident across the line of sight with Section 3.4's precise angles "
                                           "and large process noise (75 % on this block, median NEES 6.66)",
              "thesis_4_3_fixed": "per chaser 87-89 %: the run-averaged NEES swings with the geometry all runs share",
              "thesis_4_3_switching": "per chaser 89 %: the run-averaged NEES swings with the geometry all runs "
                                      "share"}
WITHIN_BOUND = {"thesis_3_2_white_onboard": "below the range noise the filter errs 2.5x the bound",
                "thesis_3_4_range": "below the range noise the filter errs 3x the bound"}
#: Cases whose own-state filters fall short of 90 % on this seed block (seed 0), with the figures of
#: seed blocks 0, 1 and 2 (issue 24: the own filters hold >= 90 % on two blocks of three).
OWN_SHORT = {"thesis_3_2_white": "own-state NEES coverage 89 % on this block (99.5 %, 98.5 % on blocks 1, 2)",
             "thesis_4_3_fixed": "own-state NEES coverage 86 % on this block (98 %, 77 % on blocks 1, 2)"}


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(CONSISTENT))
def test_monte_carlo_acceptance_of_the_default_filter(name, tmp_path, request):
    res = rp.run_case(name, runs=50, out=tmp_path, seed=0)
    cartesian, bound = res["filters"]["cartesian"], res["pcrb"]
    assert bound["cartesian_ratio_trajectory"] <= 1.5 or name in WITHIN_BOUND
    reasons = [r for r in (CONSISTENT[name], OWN_SHORT.get(name)) if r is not None]
    if reasons:
        request.applymarker(pytest.mark.xfail(strict=True, reason="; ".join(reasons)))
    assert cartesian["nees_target"]["coverage"] >= 0.9  # the worst chaser's
    assert cartesian["nees_own"]["coverage"] >= 0.9
