"""The network input of the learned policies: the observation re-expressed in the agent's heading frame.

``features="egocentric"`` policies (every learner's default) see :func:`egocentric_features` of
their observation -- a target agent's policy (the pursuit-evasion game) :func:`target_features`
of its own -- and ``features="raw"`` ones the observation itself. Nothing here depends on a
learner's library: the Stable-Baselines3 wrappers, the TorchRL transform and the saved policies'
:meth:`~baselines.policy_config.PolicyConfig.network_input` all call :func:`network_input`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uav_pursuit_env.sim.observations import POSITION_SCALE, ObservationLayout, ObsMode
from uav_pursuit_env.sim.sensors import seeker_h_inverse
from uav_pursuit_env.sim.target_view import TargetLayout

FEATURES = ("egocentric", "raw", "sets")


def _yaw_frame(vectors: np.ndarray, sin_chi: np.ndarray, cos_chi: np.ndarray) -> np.ndarray:
    """World-frame vectors ``(..., K, 3)`` in the agent's heading frame (x along its course)."""
    s, c = sin_chi[..., None], cos_chi[..., None]
    x, y = vectors[..., 0], vectors[..., 1]
    return np.stack((c * x + s * y, -s * x + c * y, vectors[..., 2]), axis=-1)


def _slog(metres: np.ndarray) -> np.ndarray:
    """Signed log compression ``sign(x) log(1 + |x| / 1 m)``: resolution at centimetres and hundreds of metres."""
    return np.sign(metres) * np.log1p(np.abs(metres))


def feature_size(layout: ObservationLayout) -> int:
    """The width of :func:`egocentric_features` (and of :func:`set_features`) for ``layout``."""
    return egocentric_features(np.zeros((1, layout.size)), layout).shape[-1]


@dataclass(frozen=True)
class SlotSets:
    """Where the neighbour slots lie in :func:`set_features`: ``head`` entries (the agent's own and
    its target's), then ``slots`` groups of ``width`` entries, one per neighbour slot, the first of
    each group the slot's link bit."""

    head: int
    slots: int
    width: int

    @classmethod
    def of(cls, layout: ObservationLayout) -> SlotSets:
        head, slots = _egocentric_parts(np.zeros((1, layout.size)), layout)
        width = sum(part.shape[-1] for part in slots) if slots else 0
        return cls(sum(part.shape[-1] for part in head), layout.n_neighbors, width)


def egocentric_features(obs: np.ndarray, layout: ObservationLayout) -> np.ndarray:
    """The network input of ``features="egocentric"`` policies: ``(..., D) -> (..., F)``.

    The observation re-expressed, nothing added that the agent does not observe: every relative
    vector (target position, velocity, acceleration; each neighbour's position, velocity, offset;
    the own offset) is rotated into the agent's heading frame, which makes the task's yaw symmetry
    explicit; the slot errors the observation implies -- ``target - own + offset`` where pinned
    and ``neighbour - own - (neighbour offset - own offset)`` per linked neighbour (the error that
    neighbour's own slot would imply) -- are added in metres, plain and signed-log compressed, so
    that both approach (hundreds of metres) and tracking (centimetres) are resolved after
    normalisation. The absolute position is dropped (meaningless under translation). In
    ``measurement`` mode the seeker's range/azimuth/elevation give the relative target position.
    The neighbours' entries are grouped by kind (every slot's link bit, then every slot's vectors, ...).
    """
    head, slots = _egocentric_parts(obs, layout)
    lead = np.shape(obs)[:-1]
    return np.concatenate(head + [part.reshape(lead + (-1,)) for part in slots], axis=-1).astype(np.float32)


def set_features(obs: np.ndarray, layout: ObservationLayout) -> np.ndarray:
    """The network input of ``features="sets"`` policies: :func:`egocentric_features`' entries with
    the neighbours' grouped by slot (``SlotSets.of(layout)`` says where), for a network that treats
    the slots as a set (:class:`~baselines.networks.NeighbourSet`)."""
    head, slots = _egocentric_parts(obs, layout)
    lead = np.shape(obs)[:-1]
    parts = head + ([np.concatenate(slots, axis=-1).reshape(lead + (-1,))] if slots else [])
    return np.concatenate(parts, axis=-1).astype(np.float32)


def _egocentric_parts(obs: np.ndarray, layout: ObservationLayout) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """:func:`egocentric_features`' parts: the head's ``(..., w)`` and the neighbour slots' ``(..., K, w)``."""
    O, T, N = layout.own, layout.target, layout.neighbor
    own, tgt, nb = layout.split(np.asarray(obs, dtype=np.float64))
    lead = obs.shape[:-1]
    sin_chi, cos_chi = own[..., O.start("sin_chi")], own[..., O.start("cos_chi")]

    def rot(vectors: np.ndarray) -> np.ndarray:
        return _yaw_frame(vectors, sin_chi, cos_chi)

    offset = own[..., O["offset"]]
    pinned = tgt[..., T["mask"]]
    # speed and flight path, the elapsed time, then what the mode and faults append (1-sigma, flags)
    head = [own[..., O.start("speed") : O["cos_gamma"].stop], own[..., O["time"]], own[..., O["time"].stop :], pinned,
            rot(offset[..., None, :]).reshape(lead + (3,))]
    if ObsMode(layout.obs_mode) is ObsMode.MEASUREMENT:
        scaled = np.concatenate([T.decode(tgt, name) for name in ("range", "azimuth", "elevation")], axis=-1)
        rel_target = seeker_h_inverse(scaled) / POSITION_SCALE * pinned
        target_vectors = rel_target[..., None, :]
    else:
        rel_target = tgt[..., T["rel_position"]]
        target_vectors = tgt[..., T.start("rel_position") : T["acceleration"].stop].reshape(lead + (3, 3))
        head.append(tgt[..., T["acceleration"].stop :])  # estimate mode: the target filter's 1-sigma
    target_error = rot(((rel_target + offset) * pinned)[..., None, :]).reshape(lead + (3,)) * POSITION_SCALE
    head += [rot(target_vectors).reshape(lead + (-1,)), target_error / POSITION_SCALE, _slog(target_error)]
    if not layout.n_neighbors:
        return head, []
    linked = nb[..., N["mask"]]
    kinematics = nb[..., N.start("rel_position") : N["rel_offset"].stop]
    vectors = rot(kinematics.reshape(nb.shape[:-1] + (3, 3)).reshape(lead + (-1, 3)))
    implied = rot(nb[..., N["rel_position"]] - nb[..., N["rel_offset"]]) * POSITION_SCALE * linked
    slots = [linked, vectors.reshape(nb.shape[:-1] + (-1,)), implied / POSITION_SCALE, _slog(implied),
             nb[..., N["rel_offset"].stop :]]
    return head, slots


def network_input(obs: np.ndarray, features: str, layout: ObservationLayout | TargetLayout) -> np.ndarray:
    """The env's observations ``(..., D)`` as a policy's network sees them before normalisation.

    ``features="raw"``: the observation itself (float32). Otherwise, for a target agent's
    observations (``layout`` a :class:`TargetLayout`) :func:`target_features`, its one feature
    map; for a chaser's, :func:`egocentric_features` or, with ``"sets"``, :func:`set_features`.
    Every learner's input goes through here: at training (the vector envs' wrappers, the
    TorchRL transform) and when a saved policy acts (its config's ``network_input``)."""
    if features == "raw":
        return np.asarray(obs, dtype=np.float32)
    obs = np.asarray(obs, dtype=np.float64)
    if isinstance(layout, TargetLayout):
        return target_features(obs, layout)
    return (set_features if features == "sets" else egocentric_features)(obs, layout)


def target_features(obs: np.ndarray, layout: TargetLayout) -> np.ndarray:
    """The network input of a target agent's ``features="egocentric"`` policy: ``(..., D) -> (..., F)``.

    As :func:`egocentric_features` does for a chaser, and from what the target observes alone: its
    speed, flight path and the elapsed time; per chaser the detection bit, the sensed line of
    sight as a relative position (range, azimuth and elevation through
    :func:`~uav_pursuit_env.sim.sensors.seeker_h_inverse`) and the relative velocity, both in the
    target's heading frame (x along its course); and the mean of those over the detected chasers
    (the formation's centre, whose lag behind the target is what the chasers' distance to their
    slots is made of). Positions in units of ``POSITION_SCALE`` and in signed-log metres; the
    absolute position and course are dropped (the game is invariant under translation and yaw).
    """
    own, chasers = layout.split(np.asarray(obs, dtype=np.float64))
    O, C = layout.own, layout.chaser
    lead = own.shape[:-1]
    sin_chi, cos_chi = own[..., O.start("sin_chi")], own[..., O.start("cos_chi")]
    detected = chasers[..., C.start("detected")]
    sight = np.concatenate([C.decode(chasers, name) for name in ("range", "azimuth", "elevation")], axis=-1)
    position = _yaw_frame(seeker_h_inverse(sight), sin_chi, cos_chi) * detected[..., None]
    rel_velocity = _yaw_frame(chasers[..., C["rel_velocity"]], sin_chi, cos_chi)  # scaled: a rotation is linear
    count = np.maximum(detected.sum(axis=-1, keepdims=True), 1.0)
    centre, centre_velocity = position.sum(axis=-2) / count, rel_velocity.sum(axis=-2) / count
    parts = [own[..., O.start("speed") : O["cos_gamma"].stop], own[..., O["time"]], detected,
             position.reshape(lead + (-1,)) / POSITION_SCALE, _slog(position).reshape(lead + (-1,)),
             rel_velocity.reshape(lead + (-1,)), centre / POSITION_SCALE, _slog(centre), centre_velocity]
    return np.concatenate(parts, axis=-1).astype(np.float32)
