"""The vehicle state every module shares: layout, angle wrapping, inertial velocity and acceleration.

State layout (SI units, radians)::

    [x, y, z, v_g, gamma, chi]      index constants X, Y, Z, V, GAMMA, CHI

``gamma`` is the flight-path angle, ``chi`` the course (ground-heading) angle, wrapped to
(-pi, pi]. Functions accept arrays with any number of leading axes, e.g. ``(B, N, 6)`` for B
episodes of N vehicles. :func:`wrap` is the scalar form of :func:`wrap_angle` for compiled
kernels (bit-identical, ``tests/test_kernels.py``).
"""

from __future__ import annotations

import math

import numpy as np

from ..compiled import helper

STATE_DIM = 6
X, Y, Z, V, GAMMA, CHI = range(STATE_DIM)

#: Control period of the dissertation (20 Hz), seconds.
CONTROL_PERIOD = 0.05

_PI = math.pi
_TWO_PI = 2.0 * math.pi


def wrap_angle(angle: np.ndarray | float) -> np.ndarray:
    """Wrap angles to the half-open interval (-pi, pi]."""
    return np.pi - np.mod(np.pi - np.asarray(angle, dtype=float), 2.0 * np.pi)


def velocity(state: np.ndarray) -> np.ndarray:
    """Inertial velocity ``(..., 3)`` of states ``(..., 6)`` (first three rows of Eq. 2.1)."""
    v, g, c = state[..., V], state[..., GAMMA], state[..., CHI]
    cg = np.cos(g)
    return np.stack((v * cg * np.cos(c), v * cg * np.sin(c), v * np.sin(g)), axis=-1)


def kinematic_jacobian(state: np.ndarray) -> np.ndarray:
    """``d [p, velocity] / d [p, v_g, gamma, chi]`` ``(..., 6, 6)`` at states ``(..., 6)``: how a
    covariance of the vehicle state maps onto position and inertial velocity (linearised)."""
    x = np.asarray(state, dtype=float)
    v, g, c = x[..., V], x[..., GAMMA], x[..., CHI]
    cg, sg, cc, sc = np.cos(g), np.sin(g), np.cos(c), np.sin(c)
    G = np.zeros(x.shape[:-1] + (6, 6))
    G[..., 0, 0] = G[..., 1, 1] = G[..., 2, 2] = 1.0
    G[..., 3, 3], G[..., 4, 3], G[..., 5, 3] = cg * cc, cg * sc, sg
    G[..., 3, 4], G[..., 4, 4], G[..., 5, 4] = -v * sg * cc, -v * sg * sc, v * cg
    G[..., 3, 5], G[..., 4, 5] = -v * cg * sc, v * cg * cc
    return G


def acceleration(state: np.ndarray, state_dot: np.ndarray) -> np.ndarray:
    """Inertial acceleration ``(..., 3)``: the time derivative of :func:`velocity`.

    ``state_dot`` is the state derivative (any model); only its v, gamma, chi rates are used.
    """
    v, g, c = state[..., V], state[..., GAMMA], state[..., CHI]
    vd, gd, cd = state_dot[..., V], state_dot[..., GAMMA], state_dot[..., CHI]
    cg, sg, cc, sc = np.cos(g), np.sin(g), np.cos(c), np.sin(c)
    ax = vd * cg * cc - v * gd * sg * cc - v * cd * cg * sc
    ay = vd * cg * sc - v * gd * sg * sc + v * cd * cg * cc
    az = vd * sg + v * gd * cg
    return np.stack((ax, ay, az), axis=-1)


@helper
def mod_2pi(a: float) -> float:
    """NumPy's floating ``np.mod(a, 2 pi)``: ``fmod`` shifted into [0, 2 pi).

    ``fmod(a, 2 pi)`` is exact and equals ``a`` for ``|a| < 2 pi``, so that case (every angle of a
    step) skips the libm call with the same result."""
    if 0.0 < a < _TWO_PI:
        return a
    if -_TWO_PI < a < 0.0:
        return a + _TWO_PI
    m = np.fmod(a, _TWO_PI)
    if m != 0.0:
        if m < 0.0:
            m += _TWO_PI
    else:
        m = 0.0
    return m


@helper
def wrap(angle: float) -> float:
    """:func:`wrap_angle` of one angle: ``pi - mod(pi - a, 2 pi)`` in (-pi, pi]."""
    return _PI - mod_2pi(_PI - angle)
