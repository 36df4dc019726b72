"""The observation schema: one table of fields per block, from which every offset is derived.

Every agent's observation is one flat vector made of three kinds of block (the field tables
below say what each entry holds, its scale and which mask gates it):

``own``
    the agent's own navigation state (truth, GPS+IMU reading or EKF estimate, by mode); in
    ``estimate`` mode also the 1-sigma of its own filter; with sensor faults ``gps_valid``.
``target``
    a mask bit (1 while the agent is pinned, ``b_i > 0``, and so hears the target) then, by mode,
    the relative target state (``truth``), the seeker's reading (``measurement``) or the agent's
    target estimate with its 1-sigma (``estimate``); with sensor faults ``measured``. All zeros
    while unpinned.
``neighbor_k``
    one slot per other chaser (in index order, skipping the agent itself): a mask bit (1 while
    the graph in force links it, ``A[i, j] > 0``), relative position, velocity and formation
    offset, then the ``message_dim`` components that chaser broadcast with its last action; with
    link faults the slot shows the last packet received and ends with its ``age`` (s), and the
    mask means "a packet no older than ``max_age`` is held". All zeros while not linked. With
    ``neighbor_slots=K`` there are ``K`` slots whatever the team's size, holding the ``K`` nearest
    chasers the graph links (by the distance the slot shows, nearest first; ties in index order,
    :func:`nearest_slots`), the rest empty (all zeros).

The global state handed to centralised critics is a block of its own, ``state``
(:func:`state_fields`).

Scales: L = 100 m, V = 20 m/s, A = 5 m/s^2, ages in seconds; each field's table entry names its
scale (dimensionless entries -- flags, sines and cosines, fractions, graph weights, messages --
have scale 1 and are written as they are). Values are clipped to +-``OBS_BOUND`` (far beyond
anything a 100 km flight produces) so that they always lie in the observation space.

Nothing outside this module writes an observation offset or scale as a number: the kernels read
the module constants below (``OWN_*``, ``TARGET_*``, ``TRUTH_*``, ``NEIGHBOR_*``, offsets and
``*_SCALE`` s; numba freezes them at compile time), everything else the named slices of
:class:`Block` (``layout.own["offset"]``) and its :meth:`Block.encode` / :meth:`Block.decode`. To
add a field, add it to its table; ``tests/test_architecture.py`` checks that no literal offset is
left elsewhere.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import prange

from ..checks import Choice
from ..compiled import block, kernel
from .dynamics import VehicleModel, vehicle_rhs
from .state import CHI, GAMMA, V, acceleration, velocity


class ObsMode(Choice):
    """What an agent observes of itself and of the target (the ``own`` and ``target`` blocks).

    ``truth``: the true states; ``measurement``: the GPS+IMU and seeker readings; ``estimate``:
    the env-run filters' estimates with their 1-sigmas. Members equal and print as their values
    (:class:`~uav_pursuit_env.checks.Choice`).
    """

    TRUTH = "truth"
    MEASUREMENT = "measurement"
    ESTIMATE = "estimate"

    @property
    def takes_readings(self) -> bool:
        """Whether the chasers' GPS+IMU units and seekers take readings (every mode but ``truth``)."""
        return self is not ObsMode.TRUTH

    @property
    def runs_filters(self) -> bool:
        """Whether the env runs the own-state and target filters on the readings and the observation
        holds their estimates and 1-sigmas (``estimate``)."""
        return self is ObsMode.ESTIMATE

    @property
    def observes_readings(self) -> bool:
        """Whether the observation holds the readings themselves, which a policy filters on its own
        (``measurement``)."""
        return self.takes_readings and not self.runs_filters


#: The units observations are expressed in: L (m), V (m/s), A (m/s^2); each field's table entry
#: names the one it is divided by.
POSITION_SCALE = 100.0
SPEED_SCALE = 20.0
ACCEL_SCALE = 5.0
OBS_BOUND = 1000.0


def clip_observations(out: np.ndarray) -> np.ndarray:
    """``out`` clipped to +-:data:`OBS_BOUND` in place (NaN stays NaN). The method skips two of
    ``np.clip``'s three Python layers (it runs on every step); ``np.minimum`` then ``np.maximum``
    would skip all three but take two passes, 4x the time at B = 1024."""
    return out.clip(-OBS_BOUND, OBS_BOUND, out=out)


@dataclass(frozen=True)
class Field:
    """One entry group of an observation block: ``width`` entries, each the physical value divided
    by ``scale`` (one number, or one per entry; ``unit`` says it in words), zero unless
    ``masked_by`` holds (``None``: always)."""

    name: str
    width: int
    scale: float | tuple[float, ...]
    unit: str
    masked_by: str | None
    meaning: str

    def __post_init__(self) -> None:
        if isinstance(self.scale, tuple) and len(self.scale) != self.width:
            raise ValueError(f"field {self.name!r}: scale must be one number or {self.width}, got {self.scale!r}")


class Block:
    """An ordered table of :class:`Field` s with its offsets: ``block["name"]`` is the field's
    slice within the block, :meth:`start` its first index; :meth:`encode` and :meth:`decode` apply
    the field's scale."""

    def __init__(self, fields: tuple[Field, ...]) -> None:
        self.fields = fields
        self._fields = {f.name: f for f in fields}
        self._slices: dict[str, slice] = {}
        self._scales: dict[str, float | np.ndarray] = {}
        start = 0
        for f in fields:
            self._slices[f.name] = slice(start, start + f.width)
            self._scales[f.name] = np.array(f.scale) if isinstance(f.scale, tuple) else f.scale
            start += f.width
        self.width = start

    def __getitem__(self, name: str) -> slice:
        return self._slices[name]

    def __contains__(self, name: str) -> bool:
        return name in self._slices

    def start(self, name: str) -> int:
        return self._slices[name].start

    def field(self, name: str) -> Field:
        return self._fields[name]

    def scale(self, name: str) -> float:
        """The scale of field ``name``, which must be one number (the compiled kernels read these)."""
        scale = self._scales[name]
        if isinstance(scale, np.ndarray):
            raise ValueError(f"field {name!r} has one scale per entry, {self.field(name).scale!r}")
        return float(scale)

    def encode(self, physical: np.ndarray, name: str) -> np.ndarray:
        """Field ``name``'s entries ``(..., width)`` of its physical value: ``physical / scale``."""
        return physical / self._scales[name]

    def decode(self, values: np.ndarray, name: str) -> np.ndarray:
        """The physical value of field ``name`` from this block's entries ``values`` ``(..., width)``."""
        return values[..., self._slices[name]] * self._scales[name]


_L, _V, _A = POSITION_SCALE, SPEED_SCALE, ACCEL_SCALE
#: The own block of every mode, then the fields some modes or faults append.
OWN_FIELDS = (
    Field("position", 3, _L, "m / L", None, "own position"),
    Field("velocity", 3, _V, "m/s / V", None, "own inertial velocity"),
    Field("speed", 1, _V, "m/s / V", None, "own ground speed v_g"),
    Field("sin_gamma", 1, 1.0, "", None, "sin of the flight-path angle"),
    Field("cos_gamma", 1, 1.0, "", None, "cos of the flight-path angle"),
    Field("sin_chi", 1, 1.0, "", None, "sin of the course angle"),
    Field("cos_chi", 1, 1.0, "", None, "cos of the course angle"),
    Field("offset", 3, _L, "m / L", None, "own formation offset"),
    Field("time", 1, 1.0, "fraction", None, "elapsed fraction of max_steps"),
)
OWN_SIGMA = Field("sigma", 6, (_L, _L, _L, _V, 1.0, 1.0), "L, V, rad, rad", None,
                  "own EKF 1-sigma: position / L, speed / V, gamma, chi")
GPS_VALID = Field("gps_valid", 1, 1.0, "flag", None, "1 while the GPS fix is fresh, 0 during an outage")

_KINEMATICS = (
    Field("mask", 1, 1.0, "flag", None, "1 while the agent knows the target: pinned (b_i > 0) in truth "
          "mode, holding a target estimate (measured or fused) in estimate mode"),
    Field("rel_position", 3, _L, "m / L", "mask", "target - own position"),
    Field("rel_velocity", 3, _V, "m/s / V", "mask", "target - own velocity"),
    Field("acceleration", 3, _A, "m/s^2 / A", "mask", "target acceleration"),
)
#: The target block of each observation mode.
TARGET_FIELDS = {
    ObsMode.TRUTH: _KINEMATICS,
    ObsMode.MEASUREMENT: (
        Field("mask", 1, 1.0, "flag", None, "1 while pinned and measured"),
        Field("range", 1, _L, "m / L", "mask", "seeker range"),
        Field("azimuth", 1, np.pi, "rad / pi", "mask", "seeker azimuth"),
        Field("elevation", 1, np.pi / 2, "rad / (pi/2)", "mask", "seeker elevation"),
    ),
    ObsMode.ESTIMATE: _KINEMATICS + (
        Field("sigma", 6, (_L, _L, _L, _V, _V, _V), "L, V", "mask",
              "target estimate's 1-sigma: position / L, velocity / V"),
    ),
}
MEASURED = Field("measured", 1, 1.0, "flag", "mask", "1 when the seeker took a reading this period")

NEIGHBOR_FIELDS = (
    Field("mask", 1, 1.0, "flag", None, "1 while the graph links this chaser"),
    Field("rel_position", 3, _L, "m / L", "mask", "neighbour - own position"),
    Field("rel_velocity", 3, _V, "m/s / V", "mask", "neighbour - own velocity"),
    Field("rel_offset", 3, _L, "m / L", "mask", "neighbour - own formation offset"),
)
AGE = Field("age", 1, 1.0, "s", "mask", "age of the held packet")


def state_fields(n_chasers: int) -> tuple[Field, ...]:
    """The global state's table for ``n_chasers`` chasers (centralised critics): the vehicles
    listed target first, then the chasers in index order."""
    n = n_chasers
    return (
        Field("position", 3 * (n + 1), _L, "m / L", None, "every vehicle's position"),
        Field("velocity", 3 * (n + 1), _V, "m/s / V", None, "every vehicle's inertial velocity"),
        Field("time", 1, 1.0, "fraction", None, "elapsed fraction of max_steps"),
        Field("adjacency", n * n, 1.0, "", None, "the adjacency A in force, row by row"),
        Field("pinning", n, 1.0, "", None, "the pinning gains b in force"),
    )


# Offsets and scales the compiled kernels read (module constants: numba freezes them at compile time).
_OWN = Block(OWN_FIELDS)
OWN_POSITION, OWN_VELOCITY, OWN_SPEED = _OWN.start("position"), _OWN.start("velocity"), _OWN.start("speed")
OWN_SIN_GAMMA, OWN_COS_GAMMA = _OWN.start("sin_gamma"), _OWN.start("cos_gamma")
OWN_SIN_CHI, OWN_COS_CHI = _OWN.start("sin_chi"), _OWN.start("cos_chi")
OWN_OFFSET, OWN_TIME = _OWN.start("offset"), _OWN.start("time")
OWN_POSITION_SCALE, OWN_VELOCITY_SCALE = _OWN.scale("position"), _OWN.scale("velocity")
OWN_SPEED_SCALE = _OWN.scale("speed")
_MEASURED_TARGET = Block(TARGET_FIELDS[ObsMode.MEASUREMENT])
TARGET_MASK = _MEASURED_TARGET.start("mask")
TARGET_RANGE, TARGET_AZIMUTH = _MEASURED_TARGET.start("range"), _MEASURED_TARGET.start("azimuth")
TARGET_ELEVATION = _MEASURED_TARGET.start("elevation")
TARGET_RANGE_SCALE, TARGET_AZIMUTH_SCALE = _MEASURED_TARGET.scale("range"), _MEASURED_TARGET.scale("azimuth")
TARGET_ELEVATION_SCALE = _MEASURED_TARGET.scale("elevation")
_TRUTH_TARGET = Block(TARGET_FIELDS[ObsMode.TRUTH])
TRUTH_MASK, TRUTH_REL_POSITION = _TRUTH_TARGET.start("mask"), _TRUTH_TARGET.start("rel_position")
TRUTH_REL_VELOCITY, TRUTH_ACCELERATION = _TRUTH_TARGET.start("rel_velocity"), _TRUTH_TARGET.start("acceleration")
TRUTH_REL_POSITION_SCALE = _TRUTH_TARGET.scale("rel_position")
TRUTH_REL_VELOCITY_SCALE = _TRUTH_TARGET.scale("rel_velocity")
TRUTH_ACCELERATION_SCALE = _TRUTH_TARGET.scale("acceleration")
_NEIGHBOR = Block(NEIGHBOR_FIELDS)
NEIGHBOR_MASK, NEIGHBOR_REL_POSITION = _NEIGHBOR.start("mask"), _NEIGHBOR.start("rel_position")
NEIGHBOR_REL_VELOCITY, NEIGHBOR_REL_OFFSET = _NEIGHBOR.start("rel_velocity"), _NEIGHBOR.start("rel_offset")
NEIGHBOR_MESSAGE = _NEIGHBOR.width
NEIGHBOR_REL_POSITION_SCALE = _NEIGHBOR.scale("rel_position")
NEIGHBOR_REL_VELOCITY_SCALE = _NEIGHBOR.scale("rel_velocity")


@dataclass(frozen=True)
class ObservationLayout:
    """The blocks of the observation vector for ``n_chasers`` agents in ``obs_mode`` (an
    :class:`ObsMode` or its value).

    ``neighbor_ages`` adds the neighbour slots' ``age`` entry, ``sensor_flags`` the ``gps_valid`` and
    ``measured`` flags, ``neighbor_slots`` bounds the slots to the nearest ``K`` (see the module
    docstring); :meth:`for_scenario` sets them from a scenario.
    ``own``, ``target`` and ``neighbor`` are the blocks (named slices within each block), ``state``
    the global state's (:func:`state_fields`).
    """

    n_chasers: int
    obs_mode: ObsMode
    message_dim: int = 0
    neighbor_ages: bool = False
    sensor_flags: bool = False
    neighbor_slots: int | None = None

    def __post_init__(self) -> None:
        mode = ObsMode.parse("obs_mode", self.obs_mode)
        object.__setattr__(self, "obs_mode", mode)
        own = OWN_FIELDS + ((OWN_SIGMA,) if mode.runs_filters else ()) + ((GPS_VALID,) if self.sensor_flags else ())
        target = TARGET_FIELDS[mode] + ((MEASURED,) if self.sensor_flags else ())
        neighbor = list(NEIGHBOR_FIELDS)
        if self.neighbor_ages:
            neighbor[0] = Field("mask", 1, 1.0, "flag", None, "1 while a packet from this chaser (at most max_age old) is held")
        if self.message_dim:
            neighbor.append(Field("message", self.message_dim, 1.0, "", "mask", "the neighbour's last broadcast"))
        if self.neighbor_ages:
            neighbor.append(AGE)
        object.__setattr__(self, "own", Block(own))
        object.__setattr__(self, "target", Block(target))
        object.__setattr__(self, "neighbor", Block(tuple(neighbor)))
        object.__setattr__(self, "state", Block(state_fields(self.n_chasers)))

    @classmethod
    def for_scenario(cls, scenario: Any) -> "ObservationLayout":
        """The layout of a :class:`~uav_pursuit_env.scenarios.config.Scenario`'s observations."""
        return cls(scenario.n_chasers, scenario.obs_mode, scenario.message_dim,
                   neighbor_ages=scenario.link_faults is not None, sensor_flags=scenario.sensor_faults is not None,
                   neighbor_slots=scenario.neighbor_slots)

    @property
    def self_dim(self) -> int:
        return self.own.width

    @property
    def target_dim(self) -> int:
        return self.target.width

    @property
    def neighbor_dim(self) -> int:
        return self.neighbor.width

    @property
    def gps_valid_index(self) -> int:
        """Index of ``own.gps_valid`` (with ``sensor_flags``)."""
        return self.own.start("gps_valid")

    @property
    def measured_index(self) -> int:
        """Index of ``target.measured`` within the target block (with ``sensor_flags``)."""
        return self.target.start("measured")

    @property
    def age_index(self) -> int:
        """Index of ``age`` within a neighbour slot (with ``neighbor_ages``)."""
        return self.neighbor.start("age")

    @property
    def n_neighbors(self) -> int:
        """The neighbour slots: ``neighbor_slots`` where bounded, else one per other chaser."""
        return self.n_chasers - 1 if self.neighbor_slots is None else self.neighbor_slots

    @property
    def size(self) -> int:
        return self.self_dim + self.target_dim + self.n_neighbors * self.neighbor_dim

    @property
    def target_start(self) -> int:
        return self.self_dim

    def neighbor_start(self, k: int) -> int:
        return self.self_dim + self.target_dim + k * self.neighbor_dim

    def split(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Views ``(own (..., S), target (..., T), neighbors (..., N-1, M))`` of observations ``(..., size)``."""
        s, t = self.self_dim, self.target_dim
        neighbors = obs[..., s + t :].reshape(obs.shape[:-1] + (self.n_neighbors, self.neighbor_dim))
        return obs[..., :s], obs[..., s : s + t], neighbors

    def describe(self) -> list[tuple[str, int, int, str]]:
        """Rows ``(name, start, stop, meaning)`` for documentation tables."""
        rows = []
        start = 0
        blocks = [("self", self.own), ("target", self.target)]
        blocks += [(f"neighbor_{k}", self.neighbor) for k in range(self.n_neighbors)]
        for prefix, blk in blocks:
            for f in blk.fields:
                unit = f" ({f.unit})" if f.unit and f.unit not in ("flag", "fraction") else ""
                rows.append((f"{prefix}.{f.name}", start, start + f.width, f.meaning + unit))
                start += f.width
        assert start == self.size
        return rows


def others_index(n: int) -> np.ndarray:
    """``(n, n-1)`` indices: row i lists the other agents in increasing order (neighbour slots)."""
    idx = np.arange(n)
    return np.array([np.delete(idx, i) for i in range(n)], dtype=int).reshape(n, max(n - 1, 0))


# ---------------------------------------------------------------------------------------------
# the kernel: own block, fault-free neighbour slots, measurement-mode target block
# ---------------------------------------------------------------------------------------------
def _observe_reference(nav: np.ndarray, offsets: np.ndarray, rel_offsets: np.ndarray, slots: np.ndarray,
                       frac: np.ndarray, topology: np.ndarray, adjacency: np.ndarray, pinning: np.ndarray,
                       messages: np.ndarray, neighbours: bool, seeker: np.ndarray, target: np.ndarray,
                       target_command: np.ndarray, target_params: np.ndarray, target_start: int,
                       neighbor_start: int, neighbor_dim: int, out: np.ndarray) -> None:
    B, N = nav.shape[:2]
    vel = velocity(nav)
    out[..., OWN_POSITION : OWN_POSITION + 3] = nav[..., :3] / OWN_POSITION_SCALE
    out[..., OWN_VELOCITY : OWN_VELOCITY + 3] = vel / OWN_VELOCITY_SCALE
    out[..., OWN_SPEED] = nav[..., V] / OWN_SPEED_SCALE
    out[..., OWN_SIN_GAMMA], out[..., OWN_COS_GAMMA] = np.sin(nav[..., GAMMA]), np.cos(nav[..., GAMMA])
    out[..., OWN_SIN_CHI], out[..., OWN_COS_CHI] = np.sin(nav[..., CHI]), np.cos(nav[..., CHI])
    out[..., OWN_OFFSET : OWN_OFFSET + 3] = offsets
    out[..., OWN_TIME] = frac[:, None]
    if seeker.shape[0] > 0:
        m = (pinning[topology] > 0).astype(float)
        t0 = target_start
        out[..., t0 + TARGET_MASK] = m
        out[..., t0 + TARGET_RANGE] = seeker[..., 0] / TARGET_RANGE_SCALE * m
        out[..., t0 + TARGET_AZIMUTH] = seeker[..., 1] / TARGET_AZIMUTH_SCALE * m
        out[..., t0 + TARGET_ELEVATION] = seeker[..., 2] / TARGET_ELEVATION_SCALE * m
    if target.shape[0] > 0:
        m = (pinning[topology] > 0).astype(float)[..., None]
        t0 = target_start
        rates = VehicleModel.from_kernel_params(target_params).rhs(target, target_command)
        out[..., t0 + TRUTH_MASK] = m[..., 0]
        out[..., t0 + TRUTH_REL_POSITION : t0 + TRUTH_REL_POSITION + 3] = (
            (target[:, None, :3] - nav[..., :3]) / TRUTH_REL_POSITION_SCALE * m)
        out[..., t0 + TRUTH_REL_VELOCITY : t0 + TRUTH_REL_VELOCITY + 3] = (
            (velocity(target)[:, None, :] - vel) / TRUTH_REL_VELOCITY_SCALE * m)
        out[..., t0 + TRUTH_ACCELERATION : t0 + TRUTH_ACCELERATION + 3] = (
            acceleration(target, rates)[:, None, :] / TRUTH_ACCELERATION_SCALE * m)
    K = slots.shape[2]
    if not neighbours or K == 0:
        return
    j = np.maximum(slots, 0)  # an empty slot (-1) reads chaser 0, masked out below
    episode, agent = np.arange(B)[:, None, None], np.arange(N)[None, :, None]
    linked = ((adjacency[topology][episode, agent, j] > 0) & (slots >= 0)).astype(float)
    nb = out[..., neighbor_start:].reshape(B, N, K, neighbor_dim)
    m = linked[..., None]
    nb[..., NEIGHBOR_MASK] = linked
    nb[..., NEIGHBOR_REL_POSITION : NEIGHBOR_REL_POSITION + 3] = (
        (nav[episode, j, :3] - nav[:, :, None, :3]) / NEIGHBOR_REL_POSITION_SCALE * m)
    nb[..., NEIGHBOR_REL_VELOCITY : NEIGHBOR_REL_VELOCITY + 3] = (
        (vel[episode, j] - vel[:, :, None]) / NEIGHBOR_REL_VELOCITY_SCALE * m)
    nb[..., NEIGHBOR_REL_OFFSET : NEIGHBOR_REL_OFFSET + 3] = rel_offsets[agent, j] * m
    nb[..., NEIGHBOR_MESSAGE : NEIGHBOR_MESSAGE + messages.shape[2]] = messages[episode, j] * m
    np.copyto(nb, 0.0, where=slots[..., None] < 0)  # an empty slot stays +0.0, as the kernel leaves it


@kernel(_observe_reference, min_rows=256)
def observe(nav: np.ndarray, offsets: np.ndarray, rel_offsets: np.ndarray, slots: np.ndarray, frac: np.ndarray,
            topology: np.ndarray, adjacency: np.ndarray, pinning: np.ndarray, messages: np.ndarray,
            neighbours: bool, seeker: np.ndarray, target: np.ndarray, target_command: np.ndarray,
            target_params: np.ndarray, target_start: int, neighbor_start: int, neighbor_dim: int,
            out: np.ndarray, chunks: int) -> None:
    """The blocks of the observation that need no NumPy glue, written into ``out`` ``(B, N, D)``
    (zeros elsewhere), unclipped:

    * own block of every agent from its navigation state ``nav`` ``(B, N, 6)``: position / L,
      velocity (Eq. 2.1's first rows) / V, speed / V, sin/cos gamma and chi, its formation offset
      ``offsets`` ``(N, 3)`` (already / L), the elapsed fraction ``frac`` ``(B,)``;
    * if ``neighbours``: slot ``k`` of agent ``i`` for chaser ``j = slots[b, i, k]`` (``(B, N, K)``, -1
      empty: left zero): the link bit ``adjacency[topology[b], i, j] > 0``, relative position / L,
      velocity / V, ``rel_offsets[i, j]`` (``(N, N, 3)``, / L), ``messages[b, j]``, times the bit;
    * if ``seeker`` ``(B, N, 3)`` is non-empty (measurement mode): the target block -- the pinning
      bit ``pinning[topology[b], i] > 0``, range / L, azimuth / pi, elevation / (pi/2), times the bit;
    * if ``target`` ``(B, 6)`` is non-empty (truth mode): the target block -- the pinning bit, the
      target's position and velocity relative to the agent's / L, / V and its acceleration (Eq. 2.1
      or 2.6 of ``target_params`` under ``target_command`` ``(B, 3)``) / A, times the bit."""
    B, N, M = nav.shape[0], nav.shape[1], messages.shape[2]
    measured = seeker.shape[0] > 0
    truth = target.shape[0] > 0
    for chunk in prange(chunks):
        lo, hi = block(chunk, chunks, B)
        vel, t_vel, t_acc = np.empty((N, 3)), np.zeros(3), np.zeros(3)
        for b in range(lo, hi):
            if truth:
                tv, tg, tc = target[b, 3], target[b, 4], target[b, 5]
                _, _, _, vd, gd, cd = vehicle_rhs(tv, tg, tc, target_command[b, 0], target_command[b, 1],
                                                  target_command[b, 2], target_params)
                cg, sg, cc, sc = math.cos(tg), math.sin(tg), math.cos(tc), math.sin(tc)
                t_vel[0], t_vel[1], t_vel[2] = tv * cg * cc, tv * cg * sc, tv * sg
                t_acc[0] = vd * cg * cc - tv * gd * sg * cc - tv * cd * cg * sc
                t_acc[1] = vd * cg * sc - tv * gd * sg * sc + tv * cd * cg * cc
                t_acc[2] = vd * sg + tv * gd * cg
            for i in range(N):
                v, g, c = nav[b, i, 3], nav[b, i, 4], nav[b, i, 5]
                cg, sg, cc, sc = math.cos(g), math.sin(g), math.cos(c), math.sin(c)
                vcg = v * cg
                vel[i, 0], vel[i, 1], vel[i, 2] = vcg * cc, vcg * sc, v * sg
                o = out[b, i]
                for j in range(3):
                    o[OWN_POSITION + j] = nav[b, i, j] / OWN_POSITION_SCALE
                    o[OWN_VELOCITY + j] = vel[i, j] / OWN_VELOCITY_SCALE
                    o[OWN_OFFSET + j] = offsets[i, j]
                o[OWN_SPEED] = v / OWN_SPEED_SCALE
                o[OWN_SIN_GAMMA], o[OWN_COS_GAMMA], o[OWN_SIN_CHI], o[OWN_COS_CHI] = sg, cg, sc, cc
                o[OWN_TIME] = frac[b]
                if measured:
                    m = 1.0 if pinning[topology[b], i] > 0 else 0.0
                    o[target_start + TARGET_MASK] = m
                    o[target_start + TARGET_RANGE] = seeker[b, i, 0] / TARGET_RANGE_SCALE * m
                    o[target_start + TARGET_AZIMUTH] = seeker[b, i, 1] / TARGET_AZIMUTH_SCALE * m
                    o[target_start + TARGET_ELEVATION] = seeker[b, i, 2] / TARGET_ELEVATION_SCALE * m
                if truth:
                    m = 1.0 if pinning[topology[b], i] > 0 else 0.0
                    o[target_start + TRUTH_MASK] = m
                    for j in range(3):
                        o[target_start + TRUTH_REL_POSITION + j] = (target[b, j] - nav[b, i, j]) / TRUTH_REL_POSITION_SCALE * m
                        o[target_start + TRUTH_REL_VELOCITY + j] = (t_vel[j] - vel[i, j]) / TRUTH_REL_VELOCITY_SCALE * m
                        o[target_start + TRUTH_ACCELERATION + j] = t_acc[j] / TRUTH_ACCELERATION_SCALE * m
            if not neighbours:
                continue
            A = adjacency[topology[b]]
            for i in range(N):
                o = out[b, i]
                for k in range(slots.shape[2]):
                    j = slots[b, i, k]
                    if j < 0:
                        continue  # an empty slot stays zero
                    m = 1.0 if A[i, j] > 0 else 0.0
                    s = neighbor_start + k * neighbor_dim
                    o[s + NEIGHBOR_MASK] = m
                    for d in range(3):
                        o[s + NEIGHBOR_REL_POSITION + d] = (nav[b, j, d] - nav[b, i, d]) / NEIGHBOR_REL_POSITION_SCALE * m
                        o[s + NEIGHBOR_REL_VELOCITY + d] = (vel[j, d] - vel[i, d]) / NEIGHBOR_REL_VELOCITY_SCALE * m
                        o[s + NEIGHBOR_REL_OFFSET + d] = rel_offsets[i, j, d] * m
                    for d in range(M):
                        o[s + NEIGHBOR_MESSAGE + d] = messages[b, j, d] * m



# ---------------------------------------------------------------------------------------------
# bounded neighbour slots: the nearest chasers each agent's graph links
# ---------------------------------------------------------------------------------------------
def _nearest_slots_reference(nav: np.ndarray, topology: np.ndarray, adjacency: np.ndarray, out: np.ndarray) -> None:
    B, N, K = out.shape
    gap = nav[:, None, :, :3] - nav[:, :, None, :3]  # (B, i, j, 3): chaser j relative to agent i
    d2 = gap[..., 0] * gap[..., 0] + gap[..., 1] * gap[..., 1] + gap[..., 2] * gap[..., 2]
    heard = adjacency[topology] > 0
    heard[:, np.arange(N), np.arange(N)] = False
    d2 = np.where(heard, d2, np.inf)
    order = np.argsort(d2, axis=-1, kind="stable")[..., :K]
    found = np.take_along_axis(d2, order, axis=-1) < np.inf
    out[...] = -1
    out[..., : order.shape[-1]] = np.where(found, order, -1)


@kernel(_nearest_slots_reference, min_rows=64)
def nearest_slots(nav: np.ndarray, topology: np.ndarray, adjacency: np.ndarray, out: np.ndarray, chunks: int) -> None:
    """The bounded neighbour slots (``Scenario.neighbor_slots``), written into ``out`` ``(B, N, K)``:
    row ``out[b, i]`` lists the chasers ``j`` that the graph in force links to agent ``i``
    (``adjacency[topology[b], i, j] > 0``), nearest first by the distance between the navigation
    states ``nav`` ``(B, N, 6)`` (ties in index order), ``-1`` past the last. One pass over the
    ``N - 1`` others per agent, each kept in a sorted list of ``K``: ``O(N K)`` an agent."""
    B, N, K = out.shape
    for chunk in prange(chunks):
        lo, hi = block(chunk, chunks, B)
        best = np.empty(K)
        for b in range(lo, hi):
            A = adjacency[topology[b]]
            for i in range(N):
                row = out[b, i]
                for k in range(K):
                    row[k], best[k] = -1, np.inf
                for j in range(N):
                    if j == i or not A[i, j] > 0:
                        continue
                    dx, dy, dz = nav[b, j, 0] - nav[b, i, 0], nav[b, j, 1] - nav[b, i, 1], nav[b, j, 2] - nav[b, i, 2]
                    d2 = dx * dx + dy * dy + dz * dz
                    if not d2 < best[K - 1]:
                        continue
                    k = K - 1
                    while k > 0 and d2 < best[k - 1]:
                        best[k], row[k] = best[k - 1], row[k - 1]
                        k -= 1
                    best[k], row[k] = d2, j
