"""Cooperative consensus backstepping (Section 4.2).

Cooperative UAVs (Section 4.2)
------------------------------
* :func:`consensus_autopilot` -- the per-agent law of Eqs. 4.2-4.13 for autopilot chasers: agent
  ``i`` uses its own state, what it hears from its neighbours and, if pinned, the reference.
* :func:`team_consensus_autopilot` -- builds the per-agent inputs of a whole team from an
  adjacency matrix and calls :func:`consensus_autopilot`, so the two cannot disagree
  (:func:`team_consensus_virtual_controls` likewise, for diagnostics).
* :func:`consensus_target_estimate` / :func:`team_target_estimate` -- beyond the thesis: a pinned
  consensus tracker that spreads the target's velocity and acceleration over the graph, so that
  unpinned chasers can feed them forward (docs/dissertation.md#eq-4-7).

Graph conventions: ``A[i, j] > 0`` means agent ``i`` hears agent ``j`` (weight ``a_ij``);
``b[i] > 0`` is the pinning gain of an agent that receives the reference (Eq. 4.2).
"""

from __future__ import annotations

import numpy as np

from ..checks import vectors
from ..sim.state import CHI, GAMMA, STATE_DIM, V, velocity, wrap_angle
from .backstepping import (
    DesiredMotion,
    Gains,
    bandwidths,
    bounded_feedback,
    desired_motion,
    nonnegative,
    prescribed_rates,
    reference_angles,
)


class ConsensusGains(Gains):
    """Cooperative consensus-backstepping gains (Section 4.2); frozen and validated.

    ``alpha = (alpha_x, alpha_y, alpha_z)`` of Eq. 4.7, ``lam = (lambda_vg, lambda_gamma,
    lambda_chi)`` of Eq. 4.10, ``epsilon`` the Eq.-3.10-style guard tolerance (docs/dissertation.md#guard).
    A scalar ``alpha`` or ``lam`` is used for all three channels.
    """


#: Section 4.3, the only cooperative gains in the text (docs/dissertation.md#cooperative-gains): alpha = 5, lambda = 5, c = 100.
COOPERATIVE_GAINS = ConsensusGains(alpha=5.0, lam=5.0)
COOPERATIVE_AUTOPILOT_GAINS = (100.0, 100.0, 100.0)


def _neighbourhood(name: str, neighbors: np.ndarray, dim: int, weights: np.ndarray) -> np.ndarray:
    arr = np.asarray(neighbors, dtype=float)
    if arr.ndim < 2 or arr.shape[-1] != dim or arr.shape[-2] != weights.shape[-1]:
        raise ValueError(
            f"{name} must have shape (..., K, {dim}) with K = weights.shape[-1] = "
            f"{weights.shape[-1] if weights.ndim else '?'}, got {arr.shape}"
        )
    return arr


def _pinned(pin: np.ndarray, value: np.ndarray) -> np.ndarray:
    """``pin * value`` that is exactly 0 where ``pin == 0``, whatever ``value`` holds there.

    Unpinned agents do not know the reference; callers may pass NaN or zeros for it.
    """
    pinned = pin[..., None] > 0
    return np.where(pinned, pin[..., None] * np.where(pinned, value, 0.0), 0.0)


def consensus_virtual_controls(
    own: np.ndarray,
    neighbors: np.ndarray,
    weights: np.ndarray,
    pin: np.ndarray,
    ref_pos: np.ndarray,
    ref_vel: np.ndarray,
    ref_acc: np.ndarray,
    ff_vel: np.ndarray,
    ff_acc: np.ndarray,
    own_offset: np.ndarray,
    neighbor_offsets: np.ndarray,
    gains: ConsensusGains,
    offset_rates: tuple[np.ndarray, np.ndarray] | None = None,
) -> DesiredMotion:
    """Agent ``i``'s desired motion of Eqs. 4.2, 4.7, 4.8, 4.11, 4.12 (with formation offsets).

    ``own`` ``(..., 6)``, ``neighbors`` ``(..., K, 6)`` with ``weights`` ``(..., K)`` (``a_ij``;
    0 for agents not heard), ``pin`` ``(...)`` (``b_i``), offsets ``d`` ``(..., 3)`` /
    ``(..., K, 3)``. With ``q = p - d``::

        e_i  = sum_j a_ij (q_j - q_i) + b_i (p_r - q_i)                 (Eq. 4.2)
        u_i  = alpha e_i + ff_vel_i                                      (Eq. 4.7)
        u_i' = alpha e_i' + ff_acc_i,  e_i' from velocities v_j, v_i, dp_r/dt   (Eq. 4.12)

    with ``alpha e_i`` bounded by ``gains.closing_speed`` (:func:`~.backstepping.bounded_feedback`;
    unbounded by default, as in the text).

    The thesis's feedforward ``(L+B) xdot_r 1`` equals ``b_i xdot_r`` because ``L 1 = 0`` (docs/dissertation.md#eq-4-7,
    Eq. 4.7), i.e. ``ff_vel = b_i ref_vel``, ``ff_acc = b_i ref_acc``. The reference enters only
    where ``pin > 0`` (it may be NaN elsewhere). ``v^d, gamma^d, chi^d`` use atan2
    (docs/dissertation.md#eq-4-8) and are guarded when ``|u|`` or ``|u_xy| <= epsilon`` (docs/dissertation.md#guard).
    ``offset_rates = (d_i', d_j')`` ``((..., 3), (..., K, 3))``: offsets that move (slots in the
    target's heading frame, :mod:`uav_pursuit_env.sim.formation`): then ``q' = v - d'`` in ``e'``;
    the caller feeds ``d_i'`` forward in ``ff_vel``.
    """
    own = vectors("own", own, STATE_DIM)
    weights = nonnegative("weights", weights)
    pin = nonnegative("pin", pin)
    neighbors = _neighbourhood("neighbors", neighbors, STATE_DIM, weights)
    neighbor_offsets = _neighbourhood("neighbor_offsets", neighbor_offsets, 3, weights)
    own_offset = vectors("own_offset", own_offset, 3)
    ref_pos = vectors("ref_pos", ref_pos, 3)
    ref_vel = vectors("ref_vel", ref_vel, 3)
    ref_acc = vectors("ref_acc", ref_acc, 3)
    ff_vel = vectors("ff_vel", ff_vel, 3)
    ff_acc = vectors("ff_acc", ff_acc, 3)

    w = weights[..., None]
    q_i = own[..., :3] - own_offset
    q_j = neighbors[..., :3] - neighbor_offsets
    v_i = velocity(own)
    e = np.sum(w * (q_j - q_i[..., None, :]), axis=-2) + _pinned(pin, ref_pos - q_i)
    e_dot = np.sum(w * (velocity(neighbors) - v_i[..., None, :]), axis=-2) + _pinned(pin, ref_vel - v_i)
    if offset_rates is not None:
        own_rate, neighbor_rates = offset_rates
        e_dot = e_dot - np.sum(w * (neighbor_rates - own_rate[..., None, :]), axis=-2) + _pinned(pin, own_rate)
    alpha = np.asarray(gains.alpha)
    z, z_dot = bounded_feedback(alpha * e, alpha * e_dot, gains.closing_speed)
    return desired_motion(z + ff_vel, z_dot + ff_acc, own[..., V], gains.epsilon)


def consensus_autopilot(
    own: np.ndarray,
    neighbors: np.ndarray,
    weights: np.ndarray,
    pin: np.ndarray,
    ref_pos: np.ndarray,
    ref_vel: np.ndarray,
    ref_acc: np.ndarray,
    ff_vel: np.ndarray,
    ff_acc: np.ndarray,
    own_offset: np.ndarray,
    neighbor_offsets: np.ndarray,
    gains: ConsensusGains,
    c: np.ndarray | tuple[float, float, float],
    literal_bias: bool = False,
    offset_rates: tuple[np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """Agent ``i``'s command ``[v_c, gamma_c, chi_c]`` ``(..., 3)`` (Eqs. 4.2-4.13, autopilot chaser).

    Inputs as in :func:`consensus_virtual_controls`; ``c = (c1, c2, c3)`` the controller's
    autopilot bandwidths (``(..., 3)``, may differ per agent as in Eq. 4.1). The default
    prescribes the off-manifold dynamics of Eq. 4.10, ``de/dt = -lambda e``::

        v_c     = v     + (dv^d/dt     - lambda_vg    e_vg)  / c1
        gamma_c = gamma + (dgamma^d/dt - lambda_gamma e_gamma) / c2
        chi_c   = chi   + (dchi^d/dt   - lambda_chi  wrap(chi - chi^d)) / c3

    ``literal_bias=True`` adds the bias of Eqs. 4.4/4.13, ``+ b_i v_gr``, ``+ b_i gamma_r``,
    ``+ b_i chi_r`` inside the brackets (``v_gr, gamma_r, chi_r`` from ``ref_vel``). With
    ``L 1 = 0`` that is a constant forcing term leaving a steady offset ``b v_r / lambda``; it is
    offered for reproducing the text only. Eq. 4.14 (the final laws) is missing from the text.
    """
    c = bandwidths("c", c, 3)
    d = consensus_virtual_controls(
        own, neighbors, weights, pin, ref_pos, ref_vel, ref_acc, ff_vel, ff_acc,
        own_offset, neighbor_offsets, gains, offset_rates,
    )
    own = np.asarray(own, dtype=float)
    rate_v, rate_g, rate_chi = prescribed_rates(own, d, gains.lam)
    if literal_bias:
        pin = np.asarray(pin, dtype=float)
        bias = _pinned(pin, np.stack(reference_angles(ref_vel), axis=-1))
        rate_v, rate_g, rate_chi = rate_v + bias[..., 0], rate_g + bias[..., 1], rate_chi + bias[..., 2]
    v_c = own[..., V] + rate_v / c[..., 0]
    gamma_c = own[..., GAMMA] + rate_g / c[..., 1]
    chi_c = wrap_angle(own[..., CHI] + rate_chi / c[..., 2])
    return np.stack(np.broadcast_arrays(v_c, gamma_c, chi_c), axis=-1)


def _team_graph(adjacency: np.ndarray, pinning: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    adjacency = nonnegative("A", adjacency)
    if adjacency.ndim < 2 or adjacency.shape[-2:] != (n, n):
        raise ValueError(f"A must have shape (..., {n}, {n}) for {n} agents, got {adjacency.shape}")
    pinning = nonnegative("b", pinning)
    if pinning.ndim < 1 or pinning.shape[-1] != n:
        raise ValueError(f"b must have shape (..., {n}) for {n} agents, got {pinning.shape}")
    return adjacency, pinning


def _everyone(values: np.ndarray) -> np.ndarray:
    """``(..., N, D)`` -> ``(..., N, N, D)``: row ``i`` lists all agents (weighted by ``A[i]``)."""
    n = values.shape[-2]
    return np.broadcast_to(values[..., None, :, :], values.shape[:-2] + (n, n, values.shape[-1]))


def _team_values(name: str, value: np.ndarray, dim: int, n: int | None = None) -> np.ndarray:
    """Per-agent values ``(..., N, dim)``; ``n=None`` takes ``N`` from the array."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim >= 2 and n is None:
        n = arr.shape[-2]
    if arr.ndim < 2 or arr.shape[-2:] != (n, dim):
        raise ValueError(f"{name} must have shape (..., {'N' if n is None else n}, {dim}), got {arr.shape}")
    return arr


def _team_consensus_inputs(states, A, b, ref_pos, ref_vel, ref_acc, offsets, feedforward, ff_vel, ff_acc):
    """The per-agent inputs of :func:`consensus_virtual_controls` for a whole team."""
    states = _team_values("states", states, STATE_DIM)
    n = states.shape[-2]
    A, b = _team_graph(A, b, n)
    offsets = _team_values("offsets", offsets, 3, n)
    ref_pos = vectors("ref_pos", ref_pos, 3)[..., None, :]
    ref_vel = vectors("ref_vel", ref_vel, 3)[..., None, :]
    ref_acc = vectors("ref_acc", ref_acc, 3)[..., None, :]
    if feedforward == "thesis":
        if ff_vel is not None or ff_acc is not None:
            raise ValueError('ff_vel and ff_acc must be None with feedforward="thesis"')
        ff_vel = _pinned(b, ref_vel)
        ff_acc = _pinned(b, ref_acc)
    elif feedforward == "estimate":
        if ff_vel is None or ff_acc is None:
            raise ValueError('feedforward="estimate" needs ff_vel and ff_acc of shape (..., N, 3)')
        ff_vel = _team_values("ff_vel", ff_vel, 3, n)
        ff_acc = _team_values("ff_acc", ff_acc, 3, n)
    else:
        raise ValueError(f'feedforward must be "thesis" or "estimate", got {feedforward!r}')
    return (
        states, _everyone(states), A, b, ref_pos, ref_vel, ref_acc, ff_vel, ff_acc,
        offsets, _everyone(offsets),
    )


def team_consensus_virtual_controls(
    states: np.ndarray,
    A: np.ndarray,
    b: np.ndarray,
    ref_pos: np.ndarray,
    ref_vel: np.ndarray,
    ref_acc: np.ndarray,
    offsets: np.ndarray,
    gains: ConsensusGains,
    feedforward: str = "thesis",
    ff_vel: np.ndarray | None = None,
    ff_acc: np.ndarray | None = None,
) -> DesiredMotion:
    """:func:`consensus_virtual_controls` of every agent (fields ``(..., N)``), arguments as
    :func:`team_consensus_autopilot`; e.g. for the off-manifold errors ``v - v^d`` in diagnostics."""
    inputs = _team_consensus_inputs(states, A, b, ref_pos, ref_vel, ref_acc, offsets, feedforward, ff_vel, ff_acc)
    return consensus_virtual_controls(*inputs, gains)


def team_consensus_autopilot(
    states: np.ndarray,
    A: np.ndarray,
    b: np.ndarray,
    ref_pos: np.ndarray,
    ref_vel: np.ndarray,
    ref_acc: np.ndarray,
    offsets: np.ndarray,
    gains: ConsensusGains,
    c: np.ndarray | tuple[float, float, float],
    feedforward: str = "thesis",
    ff_vel: np.ndarray | None = None,
    ff_acc: np.ndarray | None = None,
    literal_bias: bool = False,
) -> np.ndarray:
    """Commands ``(..., N, 3)`` of a team ``states`` ``(..., N, 6)`` via :func:`consensus_autopilot`.

    ``A`` ``(N, N)`` or ``(..., N, N)`` (``A[i, j] > 0``: ``i`` hears ``j``), ``b`` ``(N,)`` or
    ``(..., N)`` pinning gains, reference kinematics ``(..., 3)``, formation ``offsets``
    ``(N, 3)`` or ``(..., N, 3)`` (agent ``i``'s slot is ``p_r + d_i``), ``c`` ``(3,)`` or
    ``(..., N, 3)``. Agent ``i``'s neighbours are all ``N`` agents with weights ``A[..., i, :]``.

    ``feedforward="thesis"``: ``ff_vel = b_i ref_vel``, ``ff_acc = b_i ref_acc`` (Eq. 4.7;
    unpinned agents lag, docs/dissertation.md#eq-4-7). ``feedforward="estimate"``: ``ff_vel``, ``ff_acc`` ``(..., N, 3)``
    are given, e.g. the agents' :func:`team_target_estimate`.
    """
    inputs = _team_consensus_inputs(states, A, b, ref_pos, ref_vel, ref_acc, offsets, feedforward, ff_vel, ff_acc)
    return consensus_autopilot(*inputs, gains, c, literal_bias)


def consensus_target_estimate(
    own_vel_hat: np.ndarray,
    own_acc_hat: np.ndarray,
    neighbor_vel_hat: np.ndarray,
    neighbor_acc_hat: np.ndarray,
    weights: np.ndarray,
    pin: np.ndarray,
    ref_vel: np.ndarray,
    ref_acc: np.ndarray,
    dt: float,
) -> tuple[np.ndarray, np.ndarray]:
    """One step of a pinned consensus tracker of the target's velocity and acceleration (per agent).

    Not in the thesis: it removes the steady lag ~``|v_r| / alpha`` of unpinned chasers under
    Eq. 4.7 (docs/dissertation.md#eq-4-7) by giving every agent a feedforward ``(v_hat_i, a_hat_i)``::

        v_hat_i <- (b_i v_r + sum_j a_ij (v_hat_j + dt a_hat_j)) / (b_i + sum_j a_ij)
        a_hat_i <- (b_i a_r + sum_j a_ij a_hat_j)              / (b_i + sum_j a_ij)

    ``neighbor_*`` ``(..., K, 3)`` are what the neighbours broadcast one period ``dt`` ago
    (hence the propagation by ``dt a_hat_j``); ``ref_vel``, ``ref_acc`` ``(..., 3)`` the current
    reference, used only where ``pin > 0``. An agent that hears nobody and is unpinned propagates
    its own estimate (``v_hat += dt a_hat``). This is a Jacobi iteration on
    ``(L+B) v_hat = B 1 v_r``: its fixed point is ``1 v_r`` (exact for constant ``a_r``) and it
    converges iff ``L+B`` is a nonsingular M-matrix, i.e. every agent is reachable from a pinned
    one. Returns ``(vel_hat, acc_hat)`` ``(..., 3)``, which the agent broadcasts next.
    """
    own_vel_hat = vectors("own_vel_hat", own_vel_hat, 3)
    own_acc_hat = vectors("own_acc_hat", own_acc_hat, 3)
    weights = nonnegative("weights", weights)
    pin = nonnegative("pin", pin)
    neighbor_vel_hat = _neighbourhood("neighbor_vel_hat", neighbor_vel_hat, 3, weights)
    neighbor_acc_hat = _neighbourhood("neighbor_acc_hat", neighbor_acc_hat, 3, weights)
    ref_vel = vectors("ref_vel", ref_vel, 3)
    ref_acc = vectors("ref_acc", ref_acc, 3)
    dt = float(dt)
    if not np.isfinite(dt) or dt <= 0:
        raise ValueError(f"dt must be a finite positive number, got {dt!r}")

    w = weights[..., None]
    total = (pin + np.sum(weights, axis=-1))[..., None]
    heard = total > 0
    denom = np.where(heard, total, 1.0)
    vel = (_pinned(pin, ref_vel) + np.sum(w * (neighbor_vel_hat + dt * neighbor_acc_hat), axis=-2)) / denom
    acc = (_pinned(pin, ref_acc) + np.sum(w * neighbor_acc_hat, axis=-2)) / denom
    return (
        np.where(heard, vel, own_vel_hat + dt * own_acc_hat),
        np.where(heard, acc, own_acc_hat),
    )


def team_target_estimate(
    vel_hat: np.ndarray,
    acc_hat: np.ndarray,
    A: np.ndarray,
    b: np.ndarray,
    ref_vel: np.ndarray,
    ref_acc: np.ndarray,
    dt: float,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`consensus_target_estimate` for a whole team: ``vel_hat``, ``acc_hat`` ``(..., N, 3)``.

    ``A`` ``(N, N)`` or ``(..., N, N)``, ``b`` ``(N,)`` or ``(..., N)``; ``ref_vel``, ``ref_acc``
    ``(..., 3)`` (seen only by pinned agents). Returns the next ``(vel_hat, acc_hat)``.
    """
    vel_hat = _team_values("vel_hat", vel_hat, 3)
    n = vel_hat.shape[-2]
    acc_hat = _team_values("acc_hat", acc_hat, 3, n)
    A, b = _team_graph(A, b, n)
    return consensus_target_estimate(
        vel_hat, acc_hat, _everyone(vel_hat), _everyone(acc_hat), A, b,
        vectors("ref_vel", ref_vel, 3)[..., None, :], vectors("ref_acc", ref_acc, 3)[..., None, :], dt,
    )
