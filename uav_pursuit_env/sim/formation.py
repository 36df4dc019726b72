"""Formation slots: the offsets of ``Scenario.offsets`` in the frame ``Scenario.formation_frame``
(a :class:`FormationFrame`).

``"world"`` (the dissertation's, Section 4.2's ``d_i``): offsets fixed in the inertial frame.
``"heading"``: offsets in the target's horizontal heading frame -- x forward along the target's
horizontal velocity, y to its left, z up -- so a slot behind the target stays behind it when it turns
(docs/dissertation.md#formation-offsets). A slot then moves with the heading: its rate is
``omega x d`` with ``omega = chi' e_z`` the target's turn rate, which a tracking controller feeds
forward.
"""

from __future__ import annotations

import numpy as np

from ..checks import Choice


class FormationFrame(Choice):
    """The frame formation offsets are given in (see the module docstring): the world's, or the
    target's heading. Members equal and print as their values (:class:`~uav_pursuit_env.checks.Choice`)."""

    WORLD = "world"
    HEADING = "heading"


def heading_offsets(offsets: np.ndarray, heading: np.ndarray) -> np.ndarray:
    """Offsets ``(..., 3)`` in the heading frame turned into the world frame for the headings
    ``heading`` (rad, the target's course; broadcast against the offsets' leading axes)."""
    d = np.asarray(offsets, dtype=float)
    c, s = np.cos(heading), np.sin(heading)
    x, y = c * d[..., 0] - s * d[..., 1], s * d[..., 0] + c * d[..., 1]
    return np.stack(np.broadcast_arrays(x, y, d[..., 2]), axis=-1)


def turn_rate(velocity: np.ndarray, acceleration: np.ndarray) -> np.ndarray:
    """The horizontal turn rate ``chi' = (v_x a_y - v_y a_x) / (v_x^2 + v_y^2)`` ``(...)`` of inertial
    velocities and accelerations ``(..., 3)`` (0 without horizontal speed)."""
    v, a = np.asarray(velocity, dtype=float), np.asarray(acceleration, dtype=float)
    rho2 = v[..., 0] ** 2 + v[..., 1] ** 2
    return np.where(rho2 > 1e-12, (v[..., 0] * a[..., 1] - v[..., 1] * a[..., 0]) / np.maximum(rho2, 1e-12), 0.0)


def offset_rate(world_offsets: np.ndarray, rate: np.ndarray) -> np.ndarray:
    """``d/dt`` of heading-frame slots ``(..., 3)`` in the world frame turning at ``rate`` ``(...)``:
    ``rate e_z x d`` (the second derivative, ``-rate^2`` times the horizontal part, is that again)."""
    d = np.asarray(world_offsets, dtype=float)
    out = np.zeros(d.shape)
    out[..., 0] = -rate * d[..., 1]
    out[..., 1] = rate * d[..., 0]
    return out
