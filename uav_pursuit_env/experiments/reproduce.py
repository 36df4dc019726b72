"""Reproduce the dissertation's simulated cases: figures and a results table.

Usage::

    python -m uav_pursuit_env.reproduce --all [--runs K] [--out DIR [--overwrite]] [--jobs J] [--seed S]
                                        [--backend ray [--address A]]
    python -m uav_pursuit_env.reproduce --case thesis_3_2_white --case thesis_4_3_fixed

``--out`` (default ``reproduce_out``) receives the figures (``<case>_<figure>.png``),
``results.json`` and ``results.md``, each written whole or not at all (a temporary file renamed
over it). An ``--out`` that holds such outputs of an earlier run is refused before any work,
unless ``--overwrite`` (they are removed first; other files stay).

Every case is a preset of :mod:`uav_pursuit_env.scenarios` (``THESIS_CASES``), run end to end
through the package's own machinery: a :class:`~uav_pursuit_env.world.PursuitWorld` of B
episodes and the :class:`~uav_pursuit_env.control.scripted.ScriptedPolicy` acting on the observations
of the preset's mode (``truth`` for complete target information, ``measurement`` for the
estimation cases, with ``known_target_input=True`` as in Eq. 3.16 and the stated initial
estimates of ``THESIS_PRIORS``). The harness reads the truth from the world and the estimates
from the policy's filters (``policy.filters``: ``NavigationFilters``) to compute errors and NEES.

Monte Carlo (estimation cases): B = K + 1 episodes in one batched world. Episode 0 starts its
filters from the dissertation's stated initial estimates (the figures and the single-run
numbers); episodes 1..K draw theirs from ``N(truth, P0)`` -- the only consistent start for a
NEES test -- and give the run-averaged NEES and its two-sided 95 % chi-square band
(``estimation.chi2_band``). Cases run in parallel over ``--jobs`` processes; each case draws from
its own generator seeded from ``(seed, case)``, so results do not depend on the scheduling.

Literal vs improved -- measured, not claimed:

* cooperative cases run three controller variants: ``literal`` (Eq. 4.7's feedforward
  ``(L+B) xdot_r 1`` and Eq. 4.4's ``b_i v_gr`` bias inside the brackets), ``eq47`` (Eq. 4.7's
  feedforward with the prescribed dynamics of Eq. 4.10) and ``improved`` (the package default:
  the distributed target-velocity/acceleration estimate as every agent's feedforward);
* single-UAV estimation cases compare, on the same estimated target trajectory, the thesis's
  "dirty derivative" ``H(s) = (0.1 s + 55) / (s + 50)``, a true differentiator ``s / (tau s + 1)``
  and the model evaluated at the estimate (what the policy uses), against the true target
  velocity and acceleration.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import shlex
import sys
import time
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..checks import atomic_path, atomic_write, output_dir, positive_int
from ..control.config import STANDOFF_SIGMAS, ControllerConfig, controller_for, seeker_standoff
from ..control.scripted import ScriptedPolicy
from ..estimation.consistency import chi2_band, nees, standard_deviations
from ..estimation.derivative import DerivativeFilter
from ..estimation.pcrb import position_root_trace
from .bounds import target_bound
from ..scenarios import THESIS_CASES, THESIS_PRIORS, EstimatorPrior, make_scenario
from ..scenarios.config import Scenario
from ..sim.sensors import NoiseKind
from ..sim.state import CHI, GAMMA, STATE_DIM, V, velocity, wrap_angle
from ..world import PursuitWorld
from .backends import BACKENDS, run_tasks

__all__ = ["CaseInfo", "CASES", "Trace", "simulate", "run_case", "write_tables", "main"]

#: Times (s) at which the results table reports the tracking error.
REPORT_TIMES = (5.0, 10.0, 20.0)
#: Width (s) of the final window the steady-state figures average over.
STEADY_WINDOW = 5.0
#: Transient (s) excluded from the derivative comparison (filters settling).
DERIVATIVE_SETTLE = 2.0
#: Time constant (s) of the true differentiator s / (tau s + 1) of the derivative comparison.
DIFFERENTIATOR_TAU = 0.2
CONFIDENCE = 0.95


# ---------------------------------------------------------------------------------------------
# case table
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class CaseInfo:
    """How the harness runs and reports one preset.

    ``bound``: the steady-state position-error bound (m) the results table states for the
    improved variant (largest error over the last ``STEADY_WINDOW``; for Monte Carlo cases in run 0,
    the run from the dissertation's stated estimates), checked by the tests. The thesis states no
    numbers (only UUB): the perfect-information bounds follow from the measured sampled-data
    floor, the estimation ones (20 m) are set after measuring and are loose.
    ``variants``: controller variants to run. ``preset``: the scenario preset (default: ``name``);
    ``standoff_sigmas``: fly the preset with the controller's onboard standoff at that many range
    sigmas (:func:`~uav_pursuit_env.control.config.seeker_standoff`), a case beside the literal one.
    """

    name: str
    section: str
    title: str
    variants: tuple[str, ...] = ("improved",)
    bound: float | None = None
    preset: str | None = None
    standoff_sigmas: float | None = None

    @property
    def preset_name(self) -> str:
        return self.preset or self.name

    @property
    def scenario(self) -> Scenario:
        return make_scenario(self.preset_name)

    @property
    def estimation(self) -> bool:
        return self.scenario.obs_mode.observes_readings

    @property
    def monte_carlo(self) -> bool:
        return self.preset_name in THESIS_PRIORS

    def controller(self, variant: str) -> ControllerConfig:
        """The controller of ``variant`` (:func:`variant_controller`), with the case's standoff."""
        scenario = self.scenario
        ctrl = variant_controller(scenario, variant)
        if self.standoff_sigmas is None:
            return ctrl
        return dataclasses.replace(ctrl, standoff=seeker_standoff(scenario, self.standoff_sigmas))


_COOP = ("literal", "eq47", "improved")
CASES: dict[str, CaseInfo] = {c.name: c for c in (
    CaseInfo("thesis_3_1_case1", "3.1", "Case 1: autopilot chaser, curved target", bound=1e-3),
    CaseInfo("thesis_3_1_case2", "3.1", "Case 2: acceleration chaser, autopilot target", bound=1e-3),
    CaseInfo("thesis_3_1_straight", "3.1", "Straight level target (Fig. 3.12)", bound=1e-3),
    CaseInfo("thesis_3_1_circle", "3.1", "Circular target (Fig. 3.13)", bound=1e-3),
    CaseInfo("thesis_3_1_helix", "3.1", "Helical target (Fig. 3.14)", bound=1e-3),
    CaseInfo("thesis_3_2_white", "3.2", "EKF-based tracking, white noise, ground seeker"),
    CaseInfo("thesis_3_2_white_onboard", "3.2", "EKF-based tracking, white noise, onboard seeker"),
    CaseInfo("thesis_3_2_white_onboard_standoff", "3.2", "onboard seeker, chaser at a 5-sigma range standoff",
             preset="thesis_3_2_white_onboard", standoff_sigmas=STANDOFF_SIGMAS),
    CaseInfo("thesis_3_3_colored", "3.3", "EKF-based tracking, colored noise"),
    CaseInfo("thesis_3_4_range", "3.4", "EKF-based tracking, range-dependent seeker variance"),
    CaseInfo("thesis_3_4_range_standoff", "3.4", "range-dependent variance, chaser at a 5-sigma range standoff",
             preset="thesis_3_4_range", standoff_sigmas=STANDOFF_SIGMAS),
    CaseInfo("thesis_4_2_topology1", "4.2", "Topology 1, 3 UAVs", _COOP, bound=0.05),
    CaseInfo("thesis_4_2_topology2", "4.2", "Topology 2, 4 UAVs", _COOP, bound=0.05),
    CaseInfo("thesis_4_2_switching3", "4.2", "Switching topology, 3 UAVs", _COOP, bound=0.05),
    CaseInfo("thesis_4_2_switching4", "4.2", "Switching topology, 4 UAVs", _COOP, bound=0.05),
    CaseInfo("thesis_4_3_fixed", "4.3", "EKF-based cooperative tracking, fixed topology", _COOP, bound=20.0),
    CaseInfo("thesis_4_3_switching", "4.3", "EKF-based cooperative tracking, switching topology", _COOP, bound=20.0),
)}
assert {c.preset_name for c in CASES.values()} == {f.__name__ for f in THESIS_CASES}, "every thesis preset needs a CaseInfo"

VARIANT_LABELS = {
    "improved": "improved (distributed target estimate)",
    "eq47": "Eq. 4.7 feedforward, Eq. 4.10 dynamics",
    "literal": "literal (Eq. 4.7 feedforward + Eq. 4.4 bias)",
}


def variant_controller(scenario: Scenario, variant: str) -> ControllerConfig:
    """The preset's controller (:func:`~uav_pursuit_env.control.config.controller_for`) in
    ``variant`` (``improved`` = the preset's own)."""
    ctrl = controller_for(scenario)
    if variant == "improved":
        return ctrl
    if variant == "eq47":
        return dataclasses.replace(ctrl, feedforward="thesis", literal_bias=False)
    if variant == "literal":
        return dataclasses.replace(ctrl, feedforward="thesis", literal_bias=True)
    raise ValueError(f"variant must be one of {sorted(VARIANT_LABELS)}, got {variant!r}")


# ---------------------------------------------------------------------------------------------
# simulation
# ---------------------------------------------------------------------------------------------
@dataclass
class Trace:
    """Everything recorded of B episodes over ``T + 1`` samples (``t = k dt``, k = 0..T).

    Truth: ``target`` ``(B, T+1, 6)``, ``chasers`` ``(B, T+1, N, 6)``, ``target_acc`` ``(B, T+1, 3)``.
    Estimates (measurement mode, else ``None``), per chaser ``(B, T+1, N, ...)``: target and own
    states, 1-sigma, NEES (target ones NaN where the chaser runs no target filter), the target's
    model velocity and acceleration at the estimate. ``saturated`` is the fraction of action
    components at the +-1 limit.
    """

    t: np.ndarray
    target: np.ndarray
    chasers: np.ndarray
    target_acc: np.ndarray
    offsets: np.ndarray
    saturated: float
    target_est: np.ndarray | None = None
    target_sigma: np.ndarray | None = None
    target_nees: np.ndarray | None = None
    target_vel_est: np.ndarray | None = None
    target_acc_est: np.ndarray | None = None
    own_est: np.ndarray | None = None
    own_sigma: np.ndarray | None = None
    own_nees: np.ndarray | None = None


def _kinematic_state(vehicle: np.ndarray) -> np.ndarray:
    """``[p, v]`` ``(..., 6)`` (inertial velocity) of vehicle states ``(..., 6)``: what target estimates are
    compared with (either filter's)."""
    return np.concatenate((vehicle[..., :3], velocity(vehicle)), axis=-1)


def _state_error(truth: np.ndarray, estimate: np.ndarray) -> np.ndarray:
    err = truth - estimate
    err[..., GAMMA:] = wrap_angle(err[..., GAMMA:])
    return err


def initial_estimates(prior: EstimatorPrior, scenario: Scenario, batch: int,
                      rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Per-episode initial estimates ``(B, N, 6)`` of the target and of the chasers.

    Episode 0: the dissertation's stated estimates; episodes 1..B-1: draws from
    ``N(truth, P0)`` (chi wrapped), the start a NEES test assumes.
    """
    n = scenario.n_chasers
    target0 = np.asarray(scenario.initial.target)
    chasers0 = np.asarray(scenario.initial.chasers)
    tgt = np.broadcast_to(np.asarray(prior.target_mean), (batch, n, STATE_DIM)).copy()
    own = np.broadcast_to(np.asarray(prior.own_means), (batch, n, STATE_DIM)).copy()
    if batch > 1:
        m = batch - 1
        # one target draw per episode, shared by its chasers (they start from the same prior)
        tgt[1:] = (target0 + rng.standard_normal((m, 1, STATE_DIM)) * np.sqrt(prior.target_variance))
        own[1:] = chasers0 + rng.standard_normal((m, n, STATE_DIM)) * np.sqrt(prior.own_variance)
        tgt[..., CHI] = wrap_angle(tgt[..., CHI])
        own[..., CHI] = wrap_angle(own[..., CHI])
    return tgt, own


def simulate(scenario: Scenario, batch: int = 1, seed: int = 0, prior: EstimatorPrior | None = None,
             steps: int | None = None, controller: ControllerConfig | None = None,
             target_filter: str = "cartesian") -> Trace:
    """Run ``batch`` episodes of ``scenario`` with the scripted policy; see :class:`Trace`.

    ``prior``: the estimation cases' stated EKF initialisation (see :func:`initial_estimates`);
    ``steps``: control periods to run (default and at most ``scenario.max_steps``); ``controller``:
    the scripted policy's (default: the preset's); ``target_filter``: ``"cartesian"`` (the
    package's) or ``"literal"`` (the dissertation's, knowing the target's input as Eq. 3.16 does).
    """
    positive_int("batch", batch)
    T = scenario.max_steps if steps is None else min(int(steps), scenario.max_steps)
    if T < 1:
        raise ValueError(f"steps must be a positive integer, got {steps!r}")
    estimating = scenario.obs_mode.observes_readings
    rng = np.random.default_rng(seed)
    kwargs: dict[str, Any] = {}
    if estimating:
        if prior is None:
            raise ValueError(f"scenario {scenario.name!r} estimates (measurement mode): prior is required")
        tgt0, own0 = initial_estimates(prior, scenario, batch, rng)
        kwargs = dict(target_filter=target_filter, target_prior=(tgt0, prior.target_covariance),
                      own_prior=(own0, prior.own_covariance),
                      known_target_input=target_filter == "literal" and prior.known_target_input)
    policy = ScriptedPolicy(scenario, controller=controller, **kwargs)
    world = PursuitWorld(scenario, batch)
    world.seed(int(rng.integers(2**63)))
    obs = world.reset()
    B, N = batch, scenario.n_chasers
    shape = (B, T + 1)
    rec: dict[str, np.ndarray] = {
        "target": np.zeros(shape + (STATE_DIM,)), "chasers": np.zeros(shape + (N, STATE_DIM)),
        "target_acc": np.zeros(shape + (3,)),
    }
    if estimating:
        for key, width in (("target_est", 6), ("target_sigma", 6), ("target_vel_est", 3), ("target_acc_est", 3),
                           ("own_est", 6), ("own_sigma", 6)):
            rec[key] = np.full(shape + (N, width), np.nan)
        rec["target_nees"] = np.full(shape + (N,), np.nan)
        rec["own_nees"] = np.zeros(shape + (N,))
    saturated = 0
    for k in range(T + 1):
        actions = policy.act_batch(obs)
        rec["target"][:, k] = world.target
        rec["chasers"][:, k] = world.chasers
        rec["target_acc"][:, k] = world.target_acceleration()
        if estimating:
            _record_estimates(rec, k, policy, world)
        if k < T:
            saturated += int(np.count_nonzero(np.abs(actions[..., :3]) >= 1.0 - 1e-9))
            obs, _, _, _, _ = world.step(actions)
    return Trace(t=np.arange(T + 1) * scenario.dt, offsets=np.asarray(scenario.offsets),
                 saturated=saturated / (B * N * 3 * T), **rec)


def _record_estimates(rec: dict[str, np.ndarray], k: int, policy: ScriptedPolicy, world: PursuitWorld) -> None:
    f = policy.filters
    P_own = f.own_covariance
    rec["own_est"][:, k] = f.own_state
    rec["own_sigma"][:, k] = standard_deviations(P_own)
    rec["own_nees"][:, k] = nees(_state_error(world.chasers, f.own_state), P_own)
    started = f.target_started
    if np.any(started):
        P = f.target_mean_covariance[started]
        est = f.target_mean[started]
        truth = np.broadcast_to(_kinematic_state(world.target)[:, None, :], started.shape + (6,))[started]
        _, vel, acc = f.target_kinematics(world.time)
        for key, value in (("target_est", est), ("target_sigma", standard_deviations(P)),
                           ("target_nees", nees(truth - est, P)),
                           ("target_vel_est", vel[started]), ("target_acc_est", acc[started])):
            view = rec[key][:, k]
            view[started] = value


# ---------------------------------------------------------------------------------------------
# metrics
# ---------------------------------------------------------------------------------------------
def tracking_errors(trace: Trace) -> tuple[np.ndarray, np.ndarray]:
    """True tracking errors: position ``(B, T+1, N, 3)`` (chaser - (target + offset)) and
    ``(B, T+1, N, 3)`` of ``[v - v_r, gamma - gamma_r, chi - chi_r]`` (angles wrapped)."""
    pos = trace.chasers[..., :3] - (trace.target[:, :, None, :3] + trace.offsets)
    kin = trace.chasers[..., V:] - trace.target[:, :, None, V:]
    kin[..., 1:] = wrap_angle(kin[..., 1:])
    return pos, kin


def _window(t: np.ndarray) -> np.ndarray:
    return t >= t[-1] - STEADY_WINDOW - 1e-9


def _nees_stats(values: np.ndarray, t: np.ndarray, dof: int = STATE_DIM) -> dict[str, Any]:
    """Run-averaged NEES ``(T+1,)`` of ``values`` ``(K, T+1, N)`` (NaN = no filter) and its band coverage."""
    flat = np.moveaxis(values, 1, 0).reshape(len(t), -1)  # (T+1, K*N)
    count = np.sum(np.isfinite(flat), axis=1)
    mean = np.where(count > 0, np.nansum(flat, axis=1) / np.maximum(count, 1), np.nan)
    lo = np.full(len(t), np.nan)
    hi = np.full(len(t), np.nan)
    for c in np.unique(count[count > 0]):
        lo[count == c], hi[count == c] = chi2_band(dof, int(c), CONFIDENCE)
    valid = (count > 0) & (t > 0)
    inside = (mean >= lo) & (mean <= hi)
    above = mean > hi
    return {
        "samples": int(count.max()) if count.size else 0,
        # a NEES below zero means an indefinite covariance: the filter has diverged
        "negative_fraction": float(np.mean(flat[np.isfinite(flat)] < 0)) if np.any(np.isfinite(flat)) else None,
        "band": [float(np.nanmin(lo[valid])), float(np.nanmax(hi[valid]))] if np.any(valid) else None,
        "coverage": float(np.mean(inside[valid])) if np.any(valid) else None,
        "fraction_above": float(np.mean(above[valid])) if np.any(valid) else None,
        "median_nees": float(np.nanmedian(mean[valid])) if np.any(valid) else None,
        "mean_nees_steady": float(np.nanmean(mean[valid & _window(t)])) if np.any(valid) else None,
        "series": mean, "lo": lo, "hi": hi,
    }


def _per_chaser_nees(values: np.ndarray, t: np.ndarray) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """:func:`_nees_stats` of each chaser's target NEES apart (``values`` ``(K, T+1, N)``), and the
    headline: the chaser with the lowest coverage among those that hold an estimate. Never pooled:
    fused chasers share the pinned chaser's information, so their errors are strongly correlated and
    pooling them as independent samples would narrow the band (docs/estimation.md#consistency)."""
    chasers = [_nees_stats(values[..., i:i + 1], t) for i in range(values.shape[-1])]
    held = [c for c in chasers if c["coverage"] is not None]
    worst = min(held, key=lambda c: c["coverage"]) if held else chasers[0]
    return worst, chasers


def _derivative_comparison(trace: Trace, dt: float) -> dict[str, dict[str, float]]:
    """RMS errors (t >= DERIVATIVE_SETTLE) of the target velocity and acceleration obtained from
    the chaser-0 target estimate by the thesis's filter, a true differentiator and the model."""
    keep = trace.t >= min(DERIVATIVE_SETTLE, trace.t[-1] / 2)
    est_pos = trace.target_est[:, :, 0, :3]
    truths = {"velocity": velocity(trace.target), "acceleration": trace.target_acc}
    inputs = {"velocity": est_pos, "acceleration": trace.target_vel_est[:, :, 0]}
    model = {"velocity": trace.target_vel_est[:, :, 0], "acceleration": trace.target_acc_est[:, :, 0]}
    out: dict[str, dict[str, float]] = {}
    for quantity, signal in inputs.items():
        rows = {}
        for label, filt in (("thesis H(s)", DerivativeFilter.thesis(dt)),
                            (f"differentiator tau={DIFFERENTIATOR_TAU:g}s", DerivativeFilter.differentiator(DIFFERENTIATOR_TAU, dt))):
            series = np.stack([filt(signal[:, k]) for k in range(signal.shape[1])], axis=1)
            rows[label] = series
        rows["model at estimate"] = model[quantity]
        out[quantity] = {label: float(np.sqrt(np.mean(np.sum((s - truths[quantity])[:, keep] ** 2, axis=-1))))
                         for label, s in rows.items()}
        out[quantity + "_series"] = {label: np.linalg.norm(s - truths[quantity], axis=-1)[0] for label, s in rows.items()}
    return out


def case_metrics(trace: Trace, mc: bool) -> dict[str, Any]:
    """Key figures of one variant's :class:`Trace` (run 0 alone where not Monte Carlo)."""
    t = trace.t
    pos, kin = tracking_errors(trace)
    dist = np.linalg.norm(pos, axis=-1).max(axis=-1)  # (B, T+1): worst chaser
    win = _window(t)
    mc = mc and trace.target.shape[0] > 1
    runs = slice(1, None) if mc else slice(0, 1)
    out: dict[str, Any] = {"duration": float(t[-1]), "monte_carlo": mc, "runs": int(dist[runs].shape[0]),
                           "saturated": trace.saturated}
    for ts in REPORT_TIMES:
        k = int(round(ts / (t[1] - t[0])))
        out[f"error_{ts:g}s"] = float(np.mean(dist[runs, k])) if k < len(t) else None
    out["error_steady"] = float(np.mean(dist[runs][:, win]))
    out["error_steady_max"] = float(np.max(dist[runs][:, win]))
    out["error_rms"] = float(np.sqrt(np.mean(dist[runs] ** 2)))
    ss = kin[runs][:, win]
    out["speed_error_steady_rms"] = float(np.sqrt(np.mean(ss[..., 0] ** 2)))
    out["gamma_error_steady_rms_deg"] = float(np.degrees(np.sqrt(np.mean(ss[..., 1] ** 2))))
    out["chi_error_steady_rms_deg"] = float(np.degrees(np.sqrt(np.mean(ss[..., 2] ** 2))))
    out["run0_error_steady"] = float(np.mean(dist[0, win]))
    out["run0_error_steady_max"] = float(np.max(dist[0, win]))
    if trace.target_est is not None:
        t_err = _kinematic_state(trace.target)[:, :, None, :] - trace.target_est
        o_err = _state_error(trace.chasers, trace.own_est)
        out["target_est_pos_rms"] = float(np.sqrt(np.nanmean(np.sum(t_err[runs][..., :3] ** 2, axis=-1))))
        out["own_est_pos_rms"] = float(np.sqrt(np.mean(np.sum(o_err[runs][..., :3] ** 2, axis=-1))))
        out["nees_target"], out["nees_target_chasers"] = _per_chaser_nees(trace.target_nees[runs], t)
        out["nees_own"] = _nees_stats(trace.own_nees[runs], t)
        out["nees_target_run0"], _ = _per_chaser_nees(trace.target_nees[:1], t)
        out["nees_own_run0"] = _nees_stats(trace.own_nees[:1], t)
    return out


# ---------------------------------------------------------------------------------------------
# figures
# ---------------------------------------------------------------------------------------------
STYLES = {"improved": "-", "eq47": ":", "literal": "--"}
COLORS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd", "#8c564b")
TARGET_COLOR = "#d62728"
DPI = 90


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> str:
    fig.tight_layout()
    with atomic_path(path) as temp:
        fig.savefig(temp, dpi=DPI)
    _pyplot().close(fig)
    return path.name


def fig_trajectory(trace: Trace, info: CaseInfo, path: Path) -> str:
    """3D paths of the target and the chasers (episode 0); estimated target dotted."""
    plt = _pyplot()
    fig = plt.figure(figsize=(6.4, 5.2))
    ax = fig.add_subplot(projection="3d")
    target_path = trace.target[0]
    ax.plot(target_path[:, 0], target_path[:, 1], target_path[:, 2], color=TARGET_COLOR, lw=2, label="target (true)")
    if trace.target_est is not None:
        i = int(np.argmax(np.isfinite(trace.target_est[0, -1, :, 0])))
        est = trace.target_est[0, :, i]
        ax.plot(est[:, 0], est[:, 1], est[:, 2], ":", color="k", lw=1.2, label=f"target (estimated by UAV {i + 1})")
    for i in range(trace.chasers.shape[2]):
        c = trace.chasers[0, :, i]
        ax.plot(c[:, 0], c[:, 1], c[:, 2], color=COLORS[i % len(COLORS)], label=f"UAV {i + 1} (true)")
        ax.scatter(*c[0, :3], color=COLORS[i % len(COLORS)], marker="o", s=18)
    ax.scatter(*target_path[0, :3], color=TARGET_COLOR, marker="^", s=30)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title(f"{info.section} {info.title}\n3D trajectories (markers: start)", fontsize=10)
    ax.legend(fontsize=7, loc="upper left")
    return _save(fig, path)


def fig_errors(traces: dict[str, Trace], info: CaseInfo, path: Path, kind: str) -> str:
    """Tracking errors vs time (episode 0), one row per component (position: plus |error| on a log
    scale), one colour per chaser, a line style per controller variant."""
    plt = _pyplot()
    if kind == "position":
        labels, scale = ("x error (m)", "y error (m)", "z error (m)", "|error| (m)"), (1.0, 1.0, 1.0)
    else:
        labels, scale = ("speed error (m/s)", "flight-path error (deg)", "course error (deg)"), (1.0, 180 / np.pi, 180 / np.pi)
    fig, axes = plt.subplots(len(labels), 1, figsize=(7.0, 1.9 * len(labels) + 0.8), sharex=True)
    for variant, trace in traces.items():
        pos, kin = tracking_errors(trace)
        err = pos if kind == "position" else kin
        for i in range(err.shape[2]):
            color = COLORS[i % len(COLORS)]
            label = f"UAV {i + 1}" + (f", {variant}" if len(traces) > 1 else "")
            for j in range(3):
                axes[j].plot(trace.t, err[0, :, i, j] * scale[j], STYLES[variant], color=color, lw=1.1,
                             label=label if j == 0 else None)
            if kind == "position":
                axes[3].semilogy(trace.t, np.maximum(np.linalg.norm(err[0, :, i], axis=-1), 1e-12), STYLES[variant],
                                 color=color, lw=1.1)
    for ax, label in zip(axes, labels):
        ax.set_ylabel(label)
        ax.grid(alpha=0.3, which="both")
    axes[-1].set_xlabel("time (s)")
    what = "Position" if kind == "position" else "Speed, flight-path and course"
    axes[0].set_title(f"{info.section} {info.title}\n{what} tracking errors (true chaser - true target), run 0", fontsize=10)
    axes[0].legend(fontsize=7, ncol=3, loc="upper right")
    return _save(fig, path)


def fig_estimation(trace: Trace, info: CaseInfo, path: Path, which: str) -> str:
    """Estimation errors (true - estimated) of episode 0 with +-3 sigma, one column per filter."""
    plt = _pyplot()
    if which == "target":
        err = (_kinematic_state(trace.target)[:, :, None, :] - trace.target_est)[0]
        sig = trace.target_sigma[0]
        agents = [i for i in range(err.shape[1]) if np.any(np.isfinite(err[:, i, 0]))]
        names = ("x (m)", "y (m)", "z (m)", "v_x (m/s)", "v_y (m/s)", "v_z (m/s)")
        scale = (1,) * 6
    else:
        err = _state_error(trace.chasers, trace.own_est)[0]
        sig = trace.own_sigma[0]
        agents = list(range(err.shape[1]))
        names = ("x (m)", "y (m)", "z (m)", "speed (m/s)", "flight path (deg)", "course (deg)")
        scale = (1, 1, 1, 1, 180 / np.pi, 180 / np.pi)
    fig, axes = plt.subplots(6, len(agents), figsize=(3.6 * len(agents) + 1.2, 8.4), sharex=True, squeeze=False)
    for col, i in enumerate(agents):
        for j in range(6):
            ax = axes[j, col]
            ax.plot(trace.t, err[:, i, j] * scale[j], color=COLORS[i % len(COLORS)], lw=1.0, label="error")
            ax.plot(trace.t, 3 * sig[:, i, j] * scale[j], "k--", lw=0.8, label="+-3 sigma")
            ax.plot(trace.t, -3 * sig[:, i, j] * scale[j], "k--", lw=0.8)
            ax.grid(alpha=0.3)
            if col == 0:
                ax.set_ylabel(names[j], fontsize=8)
            ax.tick_params(labelsize=7)
            bound = np.nanmax(np.abs(3 * sig[len(trace.t) // 10 :, i, j] * scale[j]))
            peak = np.nanmax(np.abs(err[len(trace.t) // 10 :, i, j] * scale[j]))
            lim = 1.3 * max(bound, peak)
            if np.isfinite(lim) and lim > 0:
                ax.set_ylim(-lim, lim)
        subject = "target, by UAV" if which == "target" else "UAV"
        axes[0, col].set_title(f"{subject} {i + 1}", fontsize=9)
        axes[-1, col].set_xlabel("time (s)")
    axes[0, 0].legend(fontsize=7, loc="upper right")
    what = "Target" if which == "target" else "Own-state"
    fig.suptitle(f"{info.section} {info.title}\n{what} estimation errors (true - estimated), run 0, with +-3 sigma",
                 fontsize=10)
    return _save(fig, path)


def fig_bound(bound: dict[str, Any], t: np.ndarray, info: CaseInfo, path: Path) -> str:
    """Target position RMSE of both filters against the posterior Cramér-Rao bound (log scale)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7.0, 3.8))
    for key, label, style in (("cartesian", "RMSE, Cartesian filter (package)", "-"),
                              ("literal", "RMSE, literal filter (Eq. 3.16)", "--"),
                              ("trajectory", "PCRB along the true trajectories", "-"),
                              ("pooled", "pooled over the runs (Tichavsky; not attainable)", ":")):
        color = "k" if key in ("trajectory", "pooled") else None
        ax.semilogy(t, bound[f"{key}_series"], style, color=color, lw=1.1, label=label)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("target position (m)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)
    ax.set_title(f"{info.section} {info.title}\nPosition RMSE vs the posterior Cramer-Rao bound (root trace); steady "
                 f"ratio {bound['cartesian_ratio_trajectory']:.2f} (Cartesian), {bound['literal_ratio_trajectory']:.2f} "
                 "(literal)", fontsize=9)
    return _save(fig, path)


def fig_nees(metrics: dict[str, Any], t: np.ndarray, info: CaseInfo, path: Path) -> str:
    """Run-averaged NEES of the target and own-state filters with the 95 % chi-square band."""
    plt = _pyplot()
    fig, axes = plt.subplots(2, 1, figsize=(7.0, 5.6), sharex=True)
    for ax, key, label in ((axes[0], "nees_target", "target EKF"), (axes[1], "nees_own", "own-state EKFs")):
        st = metrics[key]
        ax.semilogy(t, st["series"], color="#1f77b4", lw=1.1, label=f"run-averaged NEES ({st['samples']} filters)")
        ax.fill_between(t, st["lo"], st["hi"], color="#2ca02c", alpha=0.25, label="95 % chi-square band")
        ax.axhline(STATE_DIM, color="k", lw=0.6, ls=":", label="6 (dof)")
        cov = st["coverage"]
        ax.set_title(f"{label}: {100 * cov:.0f} % of samples inside the band" if cov is not None else label, fontsize=9)
        ax.set_ylabel("NEES (-)")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7, loc="upper right")
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(f"{info.section} {info.title}\nMonte Carlo NEES ({metrics['runs']} runs, initial estimates drawn from P0)",
                 fontsize=10)
    return _save(fig, path)


def fig_variance(trace: Trace, scenario: Scenario, info: CaseInfo, path: Path) -> str:
    """Section 3.4: the seeker's noise variances (Eqs. 3.37-3.38) along episode 0's true range."""
    plt = _pyplot()
    noise = scenario.make_seeker().noise
    rng_true = np.linalg.norm(trace.target[0, :, :3] - trace.chasers[0, :, 0, :3], axis=-1)
    var = noise.variance(rng_true)
    fig, axes = plt.subplots(3, 1, figsize=(7.0, 6.0), sharex=True)
    axes[0].plot(trace.t, var[:, 0], color="#1f77b4")
    axes[0].set_ylabel(r"$\sigma_r^2$ (m$^2$)")
    axes[1].plot(trace.t, np.degrees(np.degrees(var[:, 1])), color="#ff7f0e")
    axes[1].set_ylabel(r"$\sigma_\phi^2$ (deg$^2$)")
    axes[2].plot(trace.t, np.degrees(np.degrees(var[:, 2])), color="#2ca02c")
    axes[2].set_ylabel(r"$\sigma_\theta^2$ (deg$^2$)")
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time (s)")
    axes[0].set_title(f"{info.section} {info.title}\nSeeker noise variances along the true range ({rng_true[0]:.1f} m "
                      f"-> {rng_true[-1]:.2f} m)\nat the end: {var[-1, 0]:.2f} m$^2$, "
                      f"{np.degrees(np.degrees(var[-1, 1])):.3f} deg$^2$", fontsize=10)
    return _save(fig, path)


def fig_derivative(series: dict[str, np.ndarray], t: np.ndarray, info: CaseInfo, path: Path) -> str:
    """Target acceleration error (episode 0) of the three derivative methods."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7.0, 3.6))
    for label, s in series.items():
        ax.semilogy(t, np.maximum(s, 1e-6), lw=1.0, label=label)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("|acceleration error| (m/s^2)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    ax.set_title(f"{info.section} {info.title}\nTarget acceleration from the estimate: dirty derivative vs "
                 f"differentiator vs model (run 0)", fontsize=10)
    return _save(fig, path)


# ---------------------------------------------------------------------------------------------
# one case
# ---------------------------------------------------------------------------------------------
def case_seed(seed: int, name: str) -> int:
    """Stable per-case seed (independent of the order cases run in)."""
    return (int(seed) * 1_000_003 + zlib.crc32(name.encode())) % 2**63


def run_case(name: str, runs: int, out: str | os.PathLike, seed: int = 0, steps: int | None = None) -> dict[str, Any]:
    """Simulate every variant of case ``name``, write its figures into ``out``, return its metrics.

    ``runs`` Monte Carlo runs for estimation cases (plus episode 0 with the stated estimates);
    ``steps`` shortens the horizon (tests).
    """
    info = CASES[name]
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    base = info.scenario
    prior = THESIS_PRIORS.get(info.preset_name)
    batch = runs + 1 if info.monte_carlo else 1
    case = case_seed(seed, info.preset_name)  # a variant case flies its preset's episodes
    traces = {v: simulate(base, batch, case, prior, steps, info.controller(v)) for v in info.variants}
    main_trace = traces["improved"]
    result: dict[str, Any] = {"section": info.section, "title": info.title, "description": base.description,
                              "bound": info.bound, "variants": {}, "figures": []}
    for v, tr in traces.items():
        result["variants"][v] = case_metrics(tr, info.monte_carlo)
    figs = result["figures"]
    figs.append(fig_trajectory(main_trace, info, out / f"{name}_trajectory.png"))
    figs.append(fig_errors(traces, info, out / f"{name}_position_errors.png", "position"))
    figs.append(fig_errors(traces, info, out / f"{name}_speed_angle_errors.png", "kinematics"))
    if main_trace.target_est is not None:
        figs.append(fig_estimation(main_trace, info, out / f"{name}_target_estimation.png", "target"))
        figs.append(fig_estimation(main_trace, info, out / f"{name}_own_estimation.png", "own"))
        if info.monte_carlo and batch > 1:
            figs.append(fig_nees(result["variants"]["improved"], main_trace.t, info, out / f"{name}_nees.png"))
        if base.n_chasers == 1:
            comp = _derivative_comparison(main_trace, base.dt)
            result["derivative"] = {k: v for k, v in comp.items() if not k.endswith("_series")}
            figs.append(fig_derivative(comp["acceleration_series"], main_trace.t, info, out / f"{name}_derivative.png"))
    if base.noise.seeker is NoiseKind.RANGE and base.obs_mode.takes_readings:
        figs.append(fig_variance(main_trace, base, info, out / f"{name}_measurement_variance.png"))
    if main_trace.target_est is not None and prior is not None:
        literal = simulate(base, batch, case, prior, steps, info.controller("improved"), target_filter="literal")
        result["filters"] = {"cartesian": result["variants"]["improved"], "literal": case_metrics(literal, info.monte_carlo)}
        result["pcrb"] = _bound_metrics(base, prior, {"cartesian": main_trace, "literal": literal}, info.monte_carlo)
        figs.append(fig_bound(result["pcrb"], main_trace.t, info, out / f"{name}_pcrb.png"))
    improved = result["variants"]["improved"]
    checked = improved["run0_error_steady_max"] if info.monte_carlo else improved["error_steady_max"]
    result["bound_met"] = None if info.bound is None else bool(checked <= info.bound)
    def figures_only(stats: dict[str, Any]) -> dict[str, Any]:
        return {k: v for k, v in stats.items() if k not in ("series", "lo", "hi")}

    for metrics in [*result["variants"].values(), *result.get("filters", {}).values()]:
        for key in [k for k in metrics if k.startswith("nees_")]:
            value = metrics[key]
            metrics[key] = [figures_only(v) for v in value] if isinstance(value, list) else figures_only(value)
    if "pcrb" in result:
        result["pcrb"] = {k: v for k, v in result["pcrb"].items() if not k.endswith("_series")}
    return result


def _position_rmse(trace: Trace, runs: slice) -> np.ndarray:
    """Target position RMSE ``(T + 1,)`` over the runs and every chaser holding an estimate."""
    err = trace.target_est[runs][..., :3] - trace.target[runs][:, :, None, :3]
    return np.sqrt(np.nanmean(np.sum(err**2, axis=-1), axis=(0, 2)))


def _bound_metrics(scenario: Scenario, prior: EstimatorPrior, traces: dict[str, Trace], mc: bool) -> dict[str, Any]:
    """The posterior Cramér-Rao bound on the target position along the Monte Carlo runs' true
    trajectories (:func:`~uav_pursuit_env.experiments.bounds.target_bound`, per trajectory and pooled)
    and each filter's position RMSE against it: series and the steady-state ratio (last
    ``STEADY_WINDOW`` seconds, ratio of the RMS values)."""
    main = next(iter(traces.values()))
    runs = slice(1, None) if mc and main.target.shape[0] > 1 else slice(0, 1)
    truth_target, truth_chasers = main.target[runs], main.chasers[runs]
    out: dict[str, Any] = {}
    for kind, pooled in (("trajectory", False), ("pooled", True)):
        bound = position_root_trace(target_bound(scenario, truth_target, truth_chasers, prior, pooled=pooled))
        out[f"{kind}_series"] = bound
        out[f"{kind}_steady"] = float(np.sqrt(np.mean(bound[_window(main.t)] ** 2)))
    for name, trace in traces.items():
        rmse = _position_rmse(trace, runs)
        out[f"{name}_series"] = rmse
        out[f"{name}_steady"] = float(np.sqrt(np.nanmean(rmse[_window(main.t)] ** 2)))
        for kind in ("trajectory", "pooled"):
            out[f"{name}_ratio_{kind}"] = out[f"{name}_steady"] / out[f"{kind}_steady"]
    return out


# ---------------------------------------------------------------------------------------------
# tables
# ---------------------------------------------------------------------------------------------
def _fmt(x: Any, digits: int = 3) -> str:
    if x is None:
        return "-"
    if isinstance(x, bool):
        return "yes" if x else "NO"
    if not np.isfinite(x):
        return "nan"
    if x != 0 and (abs(x) < 1e-2 or abs(x) >= 1e4):
        return f"{x:.2e}"
    return f"{x:.{digits}g}"


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:.0f} %"


def _estimation_line(name: str, filt: str, m: dict[str, Any], bound: dict[str, Any]) -> str:
    """One row of results.md's estimation table: ``filt``'s figures ``m`` on case ``name``."""
    nt, no = m["nees_target"], m["nees_own"]
    others = [c["coverage"] for c in m.get("nees_target_chasers", []) if c["coverage"] is not None]
    per_chaser = f" ({' / '.join(_pct(c) for c in others)})" if len(others) > 1 else ""
    return (f"| {name} | {filt} | {_fmt(bound[f'{filt}_steady'])} | {_fmt(bound['trajectory_steady'])} | "
            f"{_fmt(bound[f'{filt}_ratio_trajectory'])} | "
            f"{_pct(nt['coverage'])}{per_chaser} / {_pct(nt['fraction_above'])} / {_fmt(nt['median_nees'])} | "
            f"{_pct(no['coverage'])} / {_pct(no['fraction_above'])} / {_fmt(no['median_nees'])} |")


def write_tables(results: dict[str, Any], out: str | os.PathLike) -> tuple[Path, Path]:
    """Write ``results.json`` and ``results.md`` (see the README section) into ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    json_path = atomic_write(out / "results.json", json.dumps(results, indent=1, sort_keys=False))
    meta = results["meta"]
    lines = [
        "# Dissertation cases: results",
        "",
        f"Generated by `python -m uav_pursuit_env.reproduce {meta['command']}` "
        f"({meta['runs']} Monte Carlo runs, seed {meta['seed']}, {meta['wall_time_s']:.0f} s on {meta['jobs']} processes).",
        "",
        "Tracking error = distance of the worst chaser to the target (true states), in m; for Monte Carlo",
        "cases the mean over the runs whose initial estimates are drawn from P0, and separately run 0, started",
        f"from the dissertation's stated estimates. Steady state = last {STEADY_WINDOW:g} s (mean; max in brackets).",
        "Speed (m/s), flight-path and course errors (deg): steady-state RMS. Bound: on the steady-state max",
        "(run 0 for Monte Carlo cases); the thesis states none (only UUB).",
        "",
        "## Tracking",
        "",
        "| case | section | controller | e(5 s) | e(10 s) | e(20 s) | e steady (max) | run 0: e steady (max) | e RMS | speed / gamma / chi steady | bound | met |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, res in results["cases"].items():
        for v, m in res["variants"].items():
            bound = res["bound"] if v == "improved" else None
            met = res["bound_met"] if v == "improved" else None
            lines.append(
                f"| {name} | {res['section']} | {v} | {_fmt(m['error_5s'])} | {_fmt(m['error_10s'])} | "
                f"{_fmt(m['error_20s'])} | {_fmt(m['error_steady'])} ({_fmt(m['error_steady_max'])}) | "
                f"{_fmt(m['run0_error_steady']) + ' (' + _fmt(m['run0_error_steady_max']) + ')' if m['monte_carlo'] else '-'} | "
                f"{_fmt(m['error_rms'])} | {_fmt(m['speed_error_steady_rms'])} / {_fmt(m['gamma_error_steady_rms_deg'])} / "
                f"{_fmt(m['chi_error_steady_rms_deg'])} | {_fmt(bound)} | {_fmt(met)} |")
    lines += [
        "",
        "## Estimation, NEES and the Cramér-Rao bound",
        "",
        "Target filter: `cartesian` (the package's, docs/dissertation.md#cartesian-target) or `literal` (the",
        "dissertation's EKF of Eq. 3.16, knowing the target's input); both with the improved controller. NEES of",
        "the target's position and velocity (6 dof) and of the own state (6 dof); coverage = share of samples",
        f"(t > 0) at which the run-averaged NEES lies inside the two-sided {100 * CONFIDENCE:.0f} % chi-square band; 'above' =",
        "share above it (over-confident). The target NEES is each chaser's apart and the row gives the worst",
        "chaser's (the others' coverages follow in brackets): fused chasers' errors are correlated, never pooled.",
        "Steady RMSE: target position over the runs and every chaser holding an estimate, last",
        f"{STEADY_WINDOW:g} s; PCRB: the posterior Cramér-Rao recursion's position root trace evaluated along each true",
        "trajectory and averaged over the runs -- the covariance of a filter linearised about the truth, a benchmark",
        "rather than a strict lower bound (docs/dissertation.md#pcrb). The recursion with expectations pooled over",
        "the runs (Tichavsky et al.) counts the spread of the runs' Jacobians as information and is not attainable:",
        "it is in results.json (`ratio_pooled`) and the figures, not in this table.",
        "",
        "| case | filter | steady RMSE (m) | PCRB (m) | RMSE / PCRB | target NEES: coverage / above / median | own NEES: coverage / above / median |",
        "|---|---|---|---|---|---|---|",
    ]
    lines += [_estimation_line(name, filt, m, res["pcrb"])
              for name, res in results["cases"].items() for filt, m in res.get("filters", {}).items()]
    derivative = {n: r["derivative"] for n, r in results["cases"].items() if "derivative" in r}
    if derivative:
        labels = list(next(iter(derivative.values()))["acceleration"])
        lines += [
            "",
            "## Target derivatives: dirty derivative vs differentiator vs model",
            "",
            f"RMS error (t >= {DERIVATIVE_SETTLE:g} s, all runs) of the target velocity (from the estimated position) and",
            "acceleration (from the estimated velocity) obtained with each method.",
            "",
            "| case | quantity | " + " | ".join(labels) + " |",
            "|---|---|" + "---|" * len(labels),
        ]
        for name, d in derivative.items():
            for quantity, unit in (("velocity", "m/s"), ("acceleration", "m/s^2")):
                lines.append(f"| {name} | {quantity} ({unit}) | " + " | ".join(_fmt(d[quantity][lb]) for lb in labels) + " |")
    md_path = atomic_write(out / "results.md", "\n".join(lines) + "\n")
    return json_path, md_path


# ---------------------------------------------------------------------------------------------
# CLI
# ---------------------------------------------------------------------------------------------
def _progress(total: int, enabled: bool):
    if not enabled:
        return None
    try:
        from tqdm import tqdm
    except ImportError:  # tqdm is in the viz extra; fall back to a plain counter
        return None
    return tqdm(total=total, unit="case", desc="reproduce", file=sys.stderr)


def _cost(name: str, runs: int) -> float:
    info = CASES[name]
    sc = info.scenario
    return sc.max_steps * sc.n_chasers * len(info.variants) * ((runs + 1) if info.monte_carlo else 1)


def reproduce(names: list[str], runs: int, out: str | os.PathLike, seed: int = 0, jobs: int = 1,
              progress: bool = True, command: str = "", steps: int | None = None,
              backend: str = "local", address: str | None = None) -> dict[str, Any]:
    """Run ``names`` (largest first, over ``jobs`` workers of ``backend``), write figures and tables;
    return the results.

    ``steps`` shortens every case's horizon (tests); default: the preset's ``max_steps``. Each case
    is seeded from ``seed`` and its name alone, so every backend gives the same numbers
    (:func:`uav_pursuit_env.experiments.backends.run_tasks`; ``backend="ray"`` with ``address`` joins a cluster).
    """
    unknown = sorted(set(names) - set(CASES))
    if unknown:
        raise ValueError(f"unknown case(s) {unknown}; available: {list(CASES)}")
    start = time.perf_counter()
    order = sorted(names, key=lambda n: -_cost(n, runs))
    bar = _progress(len(order), progress)
    done: dict[str, Any] = {}

    def finished(name: str, res: dict[str, Any]) -> None:
        done[name] = res
        if bar is not None:
            bar.set_postfix_str(name)
            bar.update()
        elif progress:
            print(f"[{len(done)}/{len(order)}] {name}", file=sys.stderr)

    run_tasks(run_case, [(n, runs, out, seed, steps) for n in order], backend, jobs, address,
              on_result=lambda i, res: finished(order[i], res))
    if bar is not None:
        bar.close()
    results = {
        "meta": {"runs": runs, "seed": seed, "jobs": jobs, "backend": backend, "wall_time_s": time.perf_counter() - start,
                 "command": command, "confidence": CONFIDENCE, "steady_window_s": STEADY_WINDOW},
        "cases": {n: done[n] for n in names},
    }
    write_tables(results, out)
    return results


def previous_outputs(out: str | os.PathLike) -> list[Path]:
    """The files in ``out`` that a run writes (its tables, the figures of every case), sorted."""
    out = Path(out)
    if not out.is_dir():
        return []
    names = {"results.json", "results.md"}
    return sorted(p for p in out.iterdir() if p.is_file() and (p.name in names or (
        p.suffix == ".png" and any(p.name.startswith(f"{case}_") for case in CASES))))


def clear_out(out: str | os.PathLike, overwrite: bool) -> None:
    """Refuse an ``--out`` holding an earlier run's outputs (:func:`previous_outputs`) -- or, with
    ``overwrite``, remove them -- before any work; a ``ValueError`` names them."""
    previous = previous_outputs(out)
    if previous and not overwrite:
        names = [p.name for p in previous]
        shown = ", ".join(names[:3]) + (f" and {len(names) - 3} more" if len(names) > 3 else "")
        raise ValueError(f"--out {str(out)!r} already holds the outputs of a reproduce run ({shown}); pass --overwrite "
                         f"to replace them (they are removed first), or another --out")
    for path in previous:
        path.unlink()


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m uav_pursuit_env.reproduce", description=__doc__.splitlines()[0])
    which = p.add_mutually_exclusive_group(required=True)
    which.add_argument("--case", action="append", choices=sorted(CASES), metavar="NAME",
                       help="a thesis preset to run (repeatable); one of: " + ", ".join(CASES))
    which.add_argument("--all", action="store_true", help="run every thesis preset")
    p.add_argument("--runs", type=int, default=50, help="Monte Carlo runs of the estimation cases (default 50)")
    p.add_argument("--out", default="reproduce_out", help="output directory (default ./reproduce_out)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace the outputs of an earlier run in --out (they are removed first)")
    p.add_argument("--seed", type=int, default=0, help="base seed (default 0)")
    p.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1), help="worker processes (default min(2, cores))")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--backend", choices=BACKENDS, default="local",
                   help="local processes (default) or Ray tasks (needs the ray extra)")
    p.add_argument("--address", default=None,
                   help="with --backend ray: join this Ray cluster ('auto', 'ray://host:10001'); default: a local instance")
    return p


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if args.runs < 1:
        raise SystemExit("--runs must be a positive integer")
    if args.jobs < 1:
        raise SystemExit("--jobs must be a positive integer")
    try:
        output_dir("--out", args.out)  # before any task: a worker would fail late and raw
        clear_out(args.out, args.overwrite)
    except (TypeError, ValueError) as exc:
        raise SystemExit(str(exc)) from None
    names = list(CASES) if args.all else list(dict.fromkeys(args.case))
    argv_text = shlex.join(sys.argv[1:] if argv is None else argv)
    results = reproduce(names, args.runs, args.out, args.seed, args.jobs, not args.no_progress, argv_text,
                        backend=args.backend, address=args.address)
    print(f"wrote {len(names)} case(s) to {Path(args.out).resolve()} in {results['meta']['wall_time_s']:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
