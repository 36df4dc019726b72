"""A target estimate as chasers hold and share it: the state a track carries, and the two forms it
travels in between chasers (docs/dissertation.md#estimate-message, docs/dissertation.md#fusion).

**The state** -- the Cartesian kinematic state ``[p, v, u]`` of a target track
(docs/dissertation.md#cartesian-target): position :data:`TRACK_POSITION`, inertial velocity
:data:`TRACK_VELOCITY` and Eq. 2.6's input ``u = (v_c, a_h, a_v)`` :data:`TRACK_INPUT`,
:data:`TRACK_DIM` states. It is the state of
:class:`~uav_pursuit_env.estimation.models.ManeuveringTargetModel` and the leading part of every
:class:`~uav_pursuit_env.estimation.tracker.TargetTracker` track (shaping states follow), and what
a chaser shares: the mean and covariance of these states.

**Over a policy's message channel** (``measurement`` mode: the scripted policy broadcasts its
estimate in its action's message components) -- :data:`ESTIMATE_MESSAGE_DIM` numbers in [-1, 1]
(:func:`encode_estimate`, :func:`decode_estimate`): :data:`MESSAGE_MEAN`, the mean divided by
:data:`MESSAGE_MEAN_SCALE`; then :data:`MESSAGE_FACTOR`, the lower triangle of the covariance's
Cholesky factor row by row, each row divided by its state's :data:`MESSAGE_SPREAD_SCALE`. A factor
rather than the covariance: any factor with a positive diagonal decodes to a covariance. Absolute,
not relative to the sender: a neighbour slot's position is a later reading than the message's. A
message that does not fit the channel's range is dropped by the receiver.

**In the world's link packets** (``estimate`` mode with link faults, where the env itself sends the
filters' estimates) -- :data:`ESTIMATE_PACKET_DIM` numbers at full precision
(:func:`pack_estimates`, :func:`unpack_estimates`): :data:`PACKET_HELD` (1 where the sender holds
an estimate), :data:`PACKET_MEAN`, and :data:`PACKET_COVARIANCE` row-major. The channel carries
floats, not a policy's bounded action, so nothing is scaled, clipped or factored.

The layout lives in ``sim/`` because the scenarios' presets size their message channels by it
(``scenarios`` sits below ``estimation``).
"""

from __future__ import annotations

import numpy as np

from .observations import ACCEL_SCALE, POSITION_SCALE, SPEED_SCALE

#: The track's states ``[p, v, u]`` (module docs), and how many.
TRACK_POSITION, TRACK_VELOCITY, TRACK_INPUT = slice(0, 3), slice(3, 6), slice(6, 9)
TRACK_DIM = TRACK_INPUT.stop

#: Units of the mean over a message channel, per state: 10 km, 100 m/s, and the input's 100 m/s,
#: 10 m/s^2, 10 m/s^2.
MESSAGE_MEAN_SCALE = np.array([1e4] * 3 + [100.0] * 3 + [100.0, 10.0, 10.0])
#: Units of the Cholesky factor's rows over a message channel, per state (the observations' scales).
MESSAGE_SPREAD_SCALE = np.array([POSITION_SCALE] * 3 + [SPEED_SCALE] * 3 + [SPEED_SCALE, ACCEL_SCALE, ACCEL_SCALE])
#: Where in a message the scaled mean and the factor's lower triangle lie.
MESSAGE_MEAN = slice(0, TRACK_DIM)
MESSAGE_FACTOR = slice(TRACK_DIM, TRACK_DIM + TRACK_DIM * (TRACK_DIM + 1) // 2)
#: Components of the message: what fusion in ``measurement`` mode needs of ``Scenario.message_dim``.
ESTIMATE_MESSAGE_DIM = MESSAGE_FACTOR.stop

#: Where in a link packet's estimate part the held flag, the mean and the covariance lie.
PACKET_HELD = 0
PACKET_MEAN = slice(PACKET_HELD + 1, PACKET_HELD + 1 + TRACK_DIM)
PACKET_COVARIANCE = slice(PACKET_MEAN.stop, PACKET_MEAN.stop + TRACK_DIM * TRACK_DIM)
#: Components of a link packet's estimate part.
ESTIMATE_PACKET_DIM = PACKET_COVARIANCE.stop

_LOWER = np.tril_indices(TRACK_DIM)
_FACTOR_DIAGONAL = np.flatnonzero(_LOWER[0] == _LOWER[1])


def encode_estimate(mean: np.ndarray, covariance: np.ndarray, held: np.ndarray) -> np.ndarray:
    """Messages ``(..., ESTIMATE_MESSAGE_DIM)`` of track estimates ``(..., TRACK_DIM)`` with
    covariances ``(..., TRACK_DIM, TRACK_DIM)``; all zeros where not ``held`` ``(...)``."""
    P = np.asarray(covariance, dtype=float)
    # a hair of extra variance (conservative) so that rounding never denies a definite covariance its factor
    P = 0.5 * (P + np.swapaxes(P, -1, -2)) + 1e-9 * np.mean(np.abs(np.diagonal(P, axis1=-2, axis2=-1)), axis=-1)[
        ..., None, None] * np.eye(TRACK_DIM)
    held = held & (np.linalg.eigvalsh(P)[..., 0] > 0)
    L = np.linalg.cholesky(np.where(held[..., None, None], P, np.eye(TRACK_DIM))) / MESSAGE_SPREAD_SCALE[:, None]
    out = np.concatenate((np.asarray(mean, dtype=float) / MESSAGE_MEAN_SCALE, L[..., _LOWER[0], _LOWER[1]]), axis=-1)
    return np.where(held[..., None], np.clip(out, -1.0, 1.0), 0.0)


def decode_estimate(message: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Inverse of :func:`encode_estimate` on messages ``(..., >= ESTIMATE_MESSAGE_DIM)``: means
    ``(..., TRACK_DIM)``, covariances ``(..., TRACK_DIM, TRACK_DIM)`` and which messages hold an
    estimate (a positive-definite factor; a message that saturated the channel's [-1, 1] range is
    dropped, its value no longer being what was sent)."""
    msg = np.asarray(message, dtype=float)[..., :ESTIMATE_MESSAGE_DIM]
    factor = msg[..., MESSAGE_FACTOR]
    held = np.all(np.abs(msg) < 1.0, axis=-1) & np.all(factor[..., _FACTOR_DIAGONAL] > 0, axis=-1)
    L = np.zeros(msg.shape[:-1] + (TRACK_DIM, TRACK_DIM))
    L[..., _LOWER[0], _LOWER[1]] = factor
    L = L * MESSAGE_SPREAD_SCALE[:, None]
    cov = np.where(held[..., None, None], L @ np.swapaxes(L, -1, -2), np.eye(TRACK_DIM))
    return msg[..., MESSAGE_MEAN] * MESSAGE_MEAN_SCALE, cov, held


def pack_estimates(held: np.ndarray, mean: np.ndarray, covariance: np.ndarray) -> np.ndarray:
    """Link-packet parts ``(..., ESTIMATE_PACKET_DIM)`` of estimates ``(..., TRACK_DIM)``,
    ``(..., TRACK_DIM, TRACK_DIM)`` and whether the sender holds them ``held`` ``(...)``."""
    flag = np.asarray(held)[..., None].astype(float)
    return np.concatenate((flag, mean, covariance.reshape(covariance.shape[:-2] + (-1,))), axis=-1)


def unpack_estimates(packets: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Inverse of :func:`pack_estimates` on packet parts ``(..., ESTIMATE_PACKET_DIM)``: which hold an
    estimate ``(...)``, the means ``(..., TRACK_DIM)`` and covariances ``(..., TRACK_DIM, TRACK_DIM)``
    (views into ``packets``)."""
    covariance = packets[..., PACKET_COVARIANCE].reshape(packets.shape[:-1] + (TRACK_DIM, TRACK_DIM))
    return packets[..., PACKET_HELD] > 0.5, packets[..., PACKET_MEAN], covariance
