"""Backstepping guidance of one chaser (Section 3.1), and the pieces the cooperative law shares.

Every law works on *reference kinematics* -- the target's position, inertial velocity and
inertial acceleration ``ref_pos, ref_vel, ref_acc`` ``(..., 3)`` -- not on a target state, so the
same code serves truth (``dynamics.velocity(target)``,
``dynamics.acceleration(target, target_model.rhs(target, u_r))``), estimates and learned policies.
All functions are vectorised over leading batch axes and return physical commands (unsaturated:
call ``VehicleModel.saturate`` before ``VehicleModel.step`` where limits apply).

Single UAV (complete target information, Section 3.1)
-----------------------------------------------------
* :func:`backstepping_autopilot` -- Case 1, chaser of Eq. 2.1, Eqs. 3.6-3.11.
* :func:`backstepping_acceleration` -- Case 2, chaser of Eq. 2.6, Eqs. 3.12-3.13.

Both prescribe exponentially stable position errors ``de/dt = -alpha e`` (virtual controls) and
off-manifold errors ``d(tilde)/dt = -lambda tilde`` (commands).

Sampled-data note
-----------------
The laws are continuous-time: a command ``v_c = v + r / c1`` produces the rate ``dv/dt = r`` of
Eq. 2.1 only at the instant it is computed. Held for a control period ``T`` it produces the mean
rate ``r (1 - exp(-c1 T)) / (c1 T)``: 0.79 r for the Table 3.1 gains (c = 10) and only 0.2 r for
Section 4.3's c = 100 at T = 0.05 s. That under-action leaves a steady tracking error against a
maneuvering target (Case 1: 0.037 m instead of 8.7e-4 m) and, with c = 100, makes the
cooperative cascade of Section 4.2 diverge at T = 0.05 s (the same law is stable at T = 5 ms).
Passing :func:`zoh_bandwidth` ``(c, T)`` as the controller's ``c`` (the plant
keeps its true ``c``) makes the commanded rate the mean rate over the period. This is an
implementation choice beyond the thesis, which does not discuss sampling.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..checks import real, vectors
from ..sim.state import CHI, GAMMA, STATE_DIM, V, velocity, wrap_angle


def _positive_triple(name: str, value: float | tuple[float, float, float]) -> tuple[float, float, float]:
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(3, float(arr))
    if arr.shape != (3,) or not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise ValueError(f"{name} must be a positive number or three positive finite numbers, got {value!r}")
    return tuple(float(a) for a in arr)  # type: ignore[return-value]


def closing_speed(name: str, value: float) -> float:
    """A bound of :func:`bounded_feedback`: a positive speed (m/s) or inf, else an error naming ``name``."""
    closing = real(name, value)
    if np.isnan(closing) or closing <= 0:
        raise ValueError(f"{name} must be a positive speed (m/s) or inf, got {value!r}")
    return closing


@dataclass(frozen=True)
class Gains:
    alpha: tuple[float, float, float]
    lam: tuple[float, float, float]
    epsilon: float = 1e-3
    closing_speed: float = float("inf")

    def __post_init__(self) -> None:
        object.__setattr__(self, "alpha", _positive_triple("alpha", self.alpha))
        object.__setattr__(self, "lam", _positive_triple("lam", self.lam))
        eps = float(self.epsilon)
        if not np.isfinite(eps) or eps <= 0:
            raise ValueError(f"epsilon must be a finite positive number, got {self.epsilon!r}")
        object.__setattr__(self, "epsilon", eps)
        object.__setattr__(self, "closing_speed", closing_speed("closing_speed", self.closing_speed))


class BacksteppingGains(Gains):
    """Single-UAV backstepping gains (Section 3.1, Table 3.1); frozen and validated.

    ``alpha = (alpha_1, alpha_2, alpha_3)``: position-error rates in x, y, z (``de/dt = -alpha e``).
    ``lam``: off-manifold rates -- Case 1 (Eq. 3.6-3.8): ``(lambda_1, lambda_2, lambda_3)`` for
    ``(v1~, v2~, chi~)``; Case 2 (Eq. 3.12): ``(lambda_vg, lambda_gamma, lambda_chi)``.
    ``epsilon``: the tolerance of the singularity guard of Eqs. 3.10-3.11.
    ``closing_speed``: the bound on the position feedback's speed (:func:`bounded_feedback`; inf,
    the default, is the text's unbounded law).
    A scalar ``alpha`` or ``lam`` is used for all three channels.
    """


#: Table 3.1, Case 1 (autopilot chaser): alpha = 1, lambda = 2, with c = 10.
CASE1_GAINS = BacksteppingGains(alpha=1.0, lam=2.0)
CASE1_AUTOPILOT_GAINS = (10.0, 10.0, 10.0)
#: Table 3.1, Case 2 (acceleration chaser): alpha = 2, lambda = 2, with c1 = 10.
CASE2_GAINS = BacksteppingGains(alpha=2.0, lam=2.0)
CASE2_SPEED_GAIN = 10.0


def zoh_bandwidth(c: float | np.ndarray, dt: float) -> np.ndarray:
    """Zero-order-hold equivalent bandwidth ``(1 - exp(-c dt)) / dt`` of a first-order channel.

    A command ``x + r / c_zoh`` held for ``dt`` on ``dx/dt = c (x_c - x)`` moves ``x`` by exactly
    ``r dt``. Use it as the controller's ``c`` (see the module's sampled-data note); it tends to
    ``c`` as ``dt -> 0``.
    """
    c = np.asarray(c, dtype=float)
    if not np.all(np.isfinite(c)) or np.any(c <= 0):
        raise ValueError(f"c must be finite positive bandwidths, got {c!r}")
    dt = float(dt)
    if not np.isfinite(dt) or dt <= 0:
        raise ValueError(f"dt must be a finite positive number, got {dt!r}")
    return -np.expm1(-c * dt) / dt


def bandwidths(name: str, value: float | np.ndarray, dim: int | None) -> np.ndarray:
    """Autopilot bandwidths: ``(..., 3)`` for Eq. 2.1 (``dim = 3``) or ``(...)`` for c1 alone."""
    arr = np.asarray(value, dtype=float)
    if dim is not None and (arr.ndim < 1 or arr.shape[-1] != dim):
        raise ValueError(f"{name} must have shape (..., {dim}) (c1, c2, c3), got {arr.shape}")
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise ValueError(f"{name} must be finite positive bandwidths, got {value!r}")
    return arr


def nonnegative(name: str, value: np.ndarray) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if np.any(arr < 0) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite and non-negative, got {value!r}")
    return arr


class DesiredMotion(NamedTuple):
    """Virtual controls ``v_g^d, gamma^d, chi^d`` and their time derivatives (Eqs. 3.13, 4.8, 4.11)."""

    speed: np.ndarray
    gamma: np.ndarray
    chi: np.ndarray
    speed_dot: np.ndarray
    gamma_dot: np.ndarray
    chi_dot: np.ndarray


def _horizontal(w: np.ndarray, w_dot: np.ndarray, v_g: np.ndarray, eps: float):
    """Horizontal speed ``h = |w_xy|``, course ``atan2(w_y, w_x)`` and their rates.

    ``dh/dt = (w_x w_x' + w_y w_y') / h`` is written ``cos(chi) w_x' + sin(chi) w_y'`` (bounded).
    ``dchi/dt = (cos(chi) w_y' - sin(chi) w_x') / h`` (Eqs. 3.9, 4.11); where ``h <= eps`` the
    denominator is replaced by the vehicle's own ground speed ``v_g``: the guard of Eq. 3.10-3.11
    (``dchi^d/dt = dchi_m^d/dt``), which bounds the desired course rate.
    """
    h = np.hypot(w[..., 0], w[..., 1])
    chi = np.arctan2(w[..., 1], w[..., 0])
    cc, sc = np.cos(chi), np.sin(chi)
    h_dot = cc * w_dot[..., 0] + sc * w_dot[..., 1]
    chi_dot = (cc * w_dot[..., 1] - sc * w_dot[..., 0]) / np.where(h > eps, h, v_g)
    return h, chi, h_dot, chi_dot


def desired_motion(w: np.ndarray, w_dot: np.ndarray, v_g: np.ndarray, eps: float) -> DesiredMotion:
    """``DesiredMotion`` of a desired inertial velocity ``w`` with rate ``w_dot`` (Eqs. 3.13, 4.8, 4.11).

    ``v^d = |w|``, ``gamma^d = atan2(w_z, |w_xy|)``, ``chi^d = atan2(w_y, w_x)`` (docs/dissertation.md#eq-4-8:
    not asin(u_y/u_x)). ``dgamma^d/dt = (P' Q - P Q') / (P^2 + Q^2)`` with ``P = w_z``,
    ``Q = |w_xy|`` (garbled "PQ - PQ" in the text) is written ``(cos(gamma^d) P' - sin(gamma^d) Q')
    / v^d``; where ``v^d <= eps`` the denominator is ``v_g`` (docs/dissertation.md#guard).
    ``dv^d/dt = w . w' / |w|`` is written with the unit vector of ``(gamma^d, chi^d)`` (bounded).
    """
    h, chi, h_dot, chi_dot = _horizontal(w, w_dot, v_g, eps)
    wz, wz_dot = w[..., 2], w_dot[..., 2]
    speed = np.hypot(h, wz)
    gamma = np.arctan2(wz, h)
    cg, sg = np.cos(gamma), np.sin(gamma)
    speed_dot = cg * h_dot + sg * wz_dot
    gamma_dot = (cg * wz_dot - sg * h_dot) / np.where(speed > eps, speed, v_g)
    return DesiredMotion(speed, gamma, chi, speed_dot, gamma_dot, chi_dot)


def reference_angles(ref_vel: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(v_gr, gamma_r, chi_r)`` of a reference inertial velocity ``(..., 3)`` (inverse of Eq. 2.7)."""
    ref_vel = vectors("ref_vel", ref_vel, 3)
    h = np.hypot(ref_vel[..., 0], ref_vel[..., 1])
    return (
        np.linalg.norm(ref_vel, axis=-1),
        np.arctan2(ref_vel[..., 2], h),
        np.arctan2(ref_vel[..., 1], ref_vel[..., 0]),
    )


def bounded_feedback(z: np.ndarray, z_dot: np.ndarray, limit: float) -> tuple[np.ndarray, np.ndarray]:
    """The position feedback ``z = alpha e`` ``(..., 3)`` bounded in norm by ``limit`` (m/s), with its
    exact time derivative: ``z`` where ``|z| <= limit``, else ``limit z / |z|`` with rate
    ``limit / |z| (I - z z^T / |z|^2) z'`` (docs/dissertation.md#bounded-feedback). ``limit = inf``
    returns ``z, z_dot`` unchanged: the text's law (Eqs. 3.13, 4.7)."""
    if not np.isfinite(limit):
        return z, z_dot
    norm = np.linalg.norm(z, axis=-1, keepdims=True)
    over = norm > limit
    scale = limit / np.where(over, norm, 1.0)
    unit = z / np.where(over, norm, 1.0)
    radial = np.sum(unit * z_dot, axis=-1, keepdims=True) * unit
    return np.where(over, scale * z, z), np.where(over, scale * (z_dot - radial), z_dot)


def _tracking_velocity(state, ref_pos, ref_vel, ref_acc, gains: Gains):
    """``w = -alpha e + ref_vel`` and ``w' = -alpha (v - ref_vel) + ref_acc``, ``e = p - p_r`` (Sec. 3.1),
    the feedback bounded by ``gains.closing_speed`` (:func:`bounded_feedback`)."""
    state = vectors("state", state, STATE_DIM)
    ref_pos = vectors("ref_pos", ref_pos, 3)
    ref_vel = vectors("ref_vel", ref_vel, 3)
    ref_acc = vectors("ref_acc", ref_acc, 3)
    alpha = np.asarray(gains.alpha)
    z, z_dot = bounded_feedback(-alpha * (state[..., :3] - ref_pos), -alpha * (velocity(state) - ref_vel),
                                gains.closing_speed)
    return state, z + ref_vel, z_dot + ref_acc


class AutopilotVirtualControls(NamedTuple):
    """Case-1 virtual controls ``v1^d, v2^d, chi^d`` and their time derivatives (Eqs. 3.6-3.10)."""

    v1: np.ndarray
    v2: np.ndarray
    chi: np.ndarray
    v1_dot: np.ndarray
    v2_dot: np.ndarray
    chi_dot: np.ndarray


def autopilot_virtual_controls(
    state: np.ndarray,
    ref_pos: np.ndarray,
    ref_vel: np.ndarray,
    ref_acc: np.ndarray,
    gains: BacksteppingGains,
) -> AutopilotVirtualControls:
    """Virtual controls of Case 1 (Section 3.1) for chaser ``state`` ``(..., 6)``.

    With ``A = -alpha_1 e_x + dx_r/dt``, ``B = -alpha_2 e_y + dy_r/dt``:
    ``v1^d = sqrt(A^2 + B^2)``, ``v2^d = -alpha_3 e_z + dz_r/dt``, ``chi^d = atan2(B, A)``.
    Derivatives (Eq. 3.9) use the chaser's actual velocity, e.g.
    ``A' = -alpha_1 v1 cos(chi) + alpha_1 dx_r/dt + d2x_r/dt2``, and
    ``dv1^d/dt = (A A' + B B') / v1^d`` -- Eq. 3.9 drops the ``1/v1^d`` (docs/dissertation.md#eq-3-9).
    ``dchi^d/dt`` is guarded as in Eqs. 3.10-3.11: where ``v1^d <= epsilon`` it is
    ``dchi_m^d/dt`` (the same bracket divided by ``v_g`` instead of ``v1^d``).
    """
    state, w, w_dot = _tracking_velocity(state, ref_pos, ref_vel, ref_acc, gains)
    v1, chi, v1_dot, chi_dot = _horizontal(w, w_dot, state[..., V], gains.epsilon)
    return AutopilotVirtualControls(v1, w[..., 2], chi, v1_dot, w_dot[..., 2], chi_dot)


def backstepping_autopilot(
    state: np.ndarray,
    ref_pos: np.ndarray,
    ref_vel: np.ndarray,
    ref_acc: np.ndarray,
    gains: BacksteppingGains,
    c: np.ndarray | tuple[float, float, float],
) -> np.ndarray:
    """Case-1 command ``[v_c, gamma_c, chi_c]`` ``(..., 3)`` for the autopilot chaser of Eq. 2.1.

    With ``v1 = v cos(gamma)``, ``v2 = v sin(gamma)``, ``v1~ = v1 - v1^d``, ``v2~ = v2 - v2^d``,
    ``chi~ = wrap(chi - chi^d)`` and ``r_k = -dv_k^d/dt + lambda_k v_k~``::

        v_c     = v     - [ cos(gamma) r_1 + sin(gamma) r_2] / c1                (Eq. 3.6)
        gamma_c = gamma - [-sin(gamma) r_1 + cos(gamma) r_2] / (c2 v)            (Eq. 3.7)
        chi_c   = chi   - (-dchi^d/dt + lambda_3 chi~) / c3                      (Eqs. 3.8, 3.11)

    which give the prescribed off-manifold dynamics ``dv_k~/dt = -lambda_k v_k~``,
    ``dchi~/dt = -lambda_3 chi~`` (Eq. 3.5). The theorem statement Eq. 3.1 has the
    brackets of ``v_g^c`` and ``gamma^c`` with the wrong sign; Eqs. 3.6-3.7 are used.
    ``c = (c1, c2, c3)`` are the controller's autopilot bandwidths (see :func:`zoh_bandwidth`).
    ``chi_c`` is returned wrapped to (-pi, pi].
    """
    c = bandwidths("c", c, 3)
    d = autopilot_virtual_controls(state, ref_pos, ref_vel, ref_acc, gains)
    state = np.asarray(state, dtype=float)
    v, g, chi = state[..., V], state[..., GAMMA], state[..., CHI]
    cg, sg = np.cos(g), np.sin(g)
    lam1, lam2, lam3 = gains.lam
    r1 = -d.v1_dot + lam1 * (v * cg - d.v1)
    r2 = -d.v2_dot + lam2 * (v * sg - d.v2)
    rate_chi = d.chi_dot - lam3 * wrap_angle(chi - d.chi)
    v_c = v - (cg * r1 + sg * r2) / c[..., 0]
    gamma_c = g - (-sg * r1 + cg * r2) / (c[..., 1] * v)
    chi_c = wrap_angle(chi + rate_chi / c[..., 2])
    return np.stack(np.broadcast_arrays(v_c, gamma_c, chi_c), axis=-1)


def acceleration_virtual_controls(
    state: np.ndarray,
    ref_pos: np.ndarray,
    ref_vel: np.ndarray,
    ref_acc: np.ndarray,
    gains: BacksteppingGains,
) -> DesiredMotion:
    """Virtual controls ``v_g^d, chi^d, gamma^d`` of Case 2 (Eq. 3.13) and their derivatives.

    ``v_g^d = |w|``, ``chi^d = atan2(B, A)``, ``gamma^d = atan2(P, Q)`` of
    ``w = (A, B, P) = -alpha e + dp_r/dt``, ``Q = sqrt(A^2 + B^2)``. The derivatives follow the
    text (``dgamma^d/dt = (P' Q - P Q') / (P^2 + Q^2)``, garbled as "PQ - PQ"); near ``Q -> 0``
    (``dchi^d/dt``) and ``v_g^d -> 0`` (``dgamma^d/dt``) the denominator is replaced by ``v_g``,
    the guard of Eq. 3.10.
    """
    state, w, w_dot = _tracking_velocity(state, ref_pos, ref_vel, ref_acc, gains)
    return desired_motion(w, w_dot, state[..., V], gains.epsilon)


def prescribed_rates(state: np.ndarray, d: DesiredMotion, lam: tuple[float, float, float]):
    """Rates of ``v, gamma, chi`` that give ``de/dt = -lambda e`` for the errors to ``d`` (Eqs. 3.12, 4.10)."""
    lam_v, lam_g, lam_chi = lam
    rate_v = d.speed_dot - lam_v * (state[..., V] - d.speed)
    rate_g = d.gamma_dot - lam_g * (state[..., GAMMA] - d.gamma)
    rate_chi = d.chi_dot - lam_chi * wrap_angle(state[..., CHI] - d.chi)
    return rate_v, rate_g, rate_chi


def backstepping_acceleration(
    state: np.ndarray,
    ref_pos: np.ndarray,
    ref_vel: np.ndarray,
    ref_acc: np.ndarray,
    gains: BacksteppingGains,
    c1: float | np.ndarray,
) -> np.ndarray:
    """Case-2 command ``[v_c, a_h, a_v]`` ``(..., 3)`` for the acceleration chaser of Eq. 2.6 (Eq. 3.12).

    ``v_c = v - (-dv^d/dt + lambda_vg v~) / c1``, ``a_h = v cos(gamma) (-lambda_chi chi~ +
    dchi^d/dt)``, ``a_v = v (-lambda_gamma gamma~ + dgamma^d/dt)`` with ``chi~`` wrapped;
    ``gains.lam = (lambda_vg, lambda_gamma, lambda_chi)``. ``c1`` is the controller's speed
    bandwidth (scalar or ``(...)``).
    """
    c1 = bandwidths("c1", c1, None)
    d = acceleration_virtual_controls(state, ref_pos, ref_vel, ref_acc, gains)
    state = np.asarray(state, dtype=float)
    rate_v, rate_g, rate_chi = prescribed_rates(state, d, gains.lam)
    v, g = state[..., V], state[..., GAMMA]
    v_c = v + rate_v / c1
    a_h = v * np.cos(g) * rate_chi
    a_v = v * rate_g
    return np.stack(np.broadcast_arrays(v_c, a_h, a_v), axis=-1)
