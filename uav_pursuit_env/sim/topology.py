"""Communication topologies of the cooperative UAV team (Sections 4.1-4.3).

Convention (Eq. 4.2, and the Laplacians L1, L2 printed in Section 4.2)::

    A[i, j] > 0   <=>   agent i HEARS agent j   (row i lists whom i hears)
    b[i]    > 0   <=>   agent i receives the target (reference) information: the pinning gains,
                        the diagonal of the thesis's matrix B

so information flows from j to i when ``A[i, j] > 0``, the Laplacian is ``L = D - A`` with ``D`` the
diagonal of row sums (in-degrees), and the consensus error of Eq. 4.3 is
``e = -(L + B)(x - x_r 1)``.  The prose of Section 4.1 defines ``a_ij = 1`` for the edge
``(v_i, v_j)`` "along which v_j obtains information from v_i", i.e. with the indices transposed with
respect to its own neighbour set ``N_i = {v_j : (v_j, v_i) in E}`` and to Eq. 4.2; the row
convention above is the one the equations and the printed matrices use.

Agents are 0-indexed: the thesis's "UAV k" is agent ``k - 1``.

The consensus laws need every agent to be reachable from a pinned agent along the information flow;
then ``L + B`` is a nonsingular M-matrix (all eigenvalues in the open right half plane).  The thesis
calls it "positive definite" (Section 4.2), which it is not in general: it is not symmetric
(docs/dissertation.md#m-matrix).  For switching topologies (Section 4.2, "Switching Topology") only the union
of the graphs over the schedule needs this property.

:class:`Topology` (fixed) and :class:`SwitchingTopology` (piecewise constant in time) share
``n_agents``, ``at(t)`` and ``union()``, so callers treat both alike.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from dataclasses import dataclass, field
from functools import cached_property
from operator import index as as_index
from typing import Sequence

import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    "laplacian",
    "pinned_laplacian",
    "pinned_eigenvalues",
    "validate",
    "has_spanning_tree",
    "pinned_reachable",
    "Topology",
    "SwitchingTopology",
    "TopologySchedule",
    "chain",
    "ring",
    "complete",
    "star",
    "random_connected",
    "ring_one_link_at_a_time",
    "thesis_topology_1",
    "thesis_topology_2",
    "thesis_switching_3",
    "thesis_switching_4",
    "thesis_chain_3",
]


# -- array checks -------------------------------------------------------------------------------
def _real_array(value: ArrayLike, name: str) -> np.ndarray:
    """``value`` as a float copy; TypeError unless it is a real numeric (or boolean) array."""
    try:
        arr = np.asarray(value)
    except ValueError as exc:  # ragged nested sequences
        raise ValueError(f"{name} must be a rectangular numeric array: {exc}") from None
    if arr.dtype.kind not in "biuf":
        raise TypeError(f"{name} must be a real numeric array, got dtype {arr.dtype}")
    arr = np.asarray(arr, dtype=float) + 0.0  # a fresh copy; also turns -0.0 into 0.0 (hash)
    if not np.all(np.isfinite(arr)):
        bad = [tuple(int(k) for k in ix) for ix in np.argwhere(~np.isfinite(arr))]
        raise ValueError(f"{name} must be finite; non-finite entries at {bad}")
    return arr


def _check_adjacency(adjacency: ArrayLike) -> np.ndarray:
    """Structural checks: 2-D, square, non-empty, finite, non-negative, zero diagonal."""
    A = _real_array(adjacency, "adjacency")
    if A.ndim != 2:
        raise ValueError(f"adjacency must be a 2-D array, got shape {A.shape}")
    if A.shape[0] != A.shape[1]:
        raise ValueError(f"adjacency must be square, got shape {A.shape}")
    if A.shape[0] == 0:
        raise ValueError("adjacency must describe at least one agent, got shape (0, 0)")
    if np.any(A < 0):
        bad = [tuple(int(k) for k in ix) for ix in np.argwhere(A < 0)]
        raise ValueError(f"adjacency weights must be non-negative; negative entries at {bad}")
    loops = np.flatnonzero(np.diag(A))
    if loops.size:
        i = int(loops[0])
        raise ValueError(
            f"adjacency has a self-loop at agent {i} (A[{i}, {i}] = {A[i, i]:g}); "
            "the diagonal must be zero"
        )
    return A


def _check_pinning(pinning: ArrayLike, n_agents: int) -> np.ndarray:
    """Pinning gains: shape (n_agents,), finite, non-negative."""
    b = _real_array(pinning, "pinning")
    if b.shape != (n_agents,):
        raise ValueError(
            f"pinning must have shape ({n_agents},) (one gain per agent, the diagonal of B), "
            f"got shape {b.shape}"
        )
    if np.any(b < 0):
        i = int(np.flatnonzero(b < 0)[0])
        raise ValueError(f"pinning gains must be non-negative; agent {i} has gain {b[i]:g}")
    return b


def _reached(A: np.ndarray, sources: np.ndarray) -> np.ndarray:
    """Mask of agents that information from the ``sources`` mask reaches (sources included).

    Information flows from j to i when ``A[i, j] > 0``: one step adds every agent that hears an
    already reached agent.
    """
    heard = A > 0
    reached = sources.copy()
    while True:
        grown = reached | heard[:, reached].any(axis=1)
        if np.array_equal(grown, reached):
            return reached
        reached = grown


def _reachability_error(A: np.ndarray, b: np.ndarray) -> str | None:
    """Why the pinned agents fail to reach everyone, or ``None`` when they do."""
    pinned = b > 0
    if not pinned.any():
        return "no agent is pinned: at least one pinning gain must be > 0"
    missing = np.flatnonzero(~_reached(A, pinned)).tolist()
    if not missing:
        return None
    who = f"agent {missing[0]} is" if len(missing) == 1 else f"agents {missing} are"
    return f"{who} not reachable from any pinned agent (pinned: {np.flatnonzero(pinned).tolist()})"


# -- matrices and graph predicates ---------------------------------------------------------------
def laplacian(adjacency: ArrayLike) -> np.ndarray:
    """Graph Laplacian ``L = D - A``, ``D = diag(row sums of A)`` (Section 4.1, Eq. 4.3)."""
    A = _check_adjacency(adjacency)
    return np.diag(A.sum(axis=1)) - A


def pinned_laplacian(adjacency: ArrayLike, pinning: ArrayLike) -> np.ndarray:
    """``L + B`` with ``B = diag(pinning)`` (Eq. 4.3); no reachability requirement."""
    L = laplacian(adjacency)
    return L + np.diag(_check_pinning(pinning, L.shape[0]))


def pinned_eigenvalues(adjacency: ArrayLike, pinning: ArrayLike) -> np.ndarray:
    """Eigenvalues of ``L + B`` (complex, sorted by real part then imaginary part).

    All have positive real part iff every agent is reachable from a pinned agent.
    """
    return np.sort(np.linalg.eigvals(pinned_laplacian(adjacency, pinning)).astype(complex))


def validate(
    adjacency: ArrayLike, pinning: ArrayLike, *, require_reachable: bool = True
) -> tuple[np.ndarray, np.ndarray]:
    """Check a topology and return float copies ``(A, b)``.

    Raises TypeError for non-numeric input and ValueError naming the problem: adjacency not 2-D,
    not square, non-finite, negative weights, a self-loop (naming the agent); pinning of the wrong
    length, non-finite or negative; and, when ``require_reachable`` (default), no pinned agent or
    agents not reachable from any pinned agent (naming them).
    """
    A = _check_adjacency(adjacency)
    b = _check_pinning(pinning, A.shape[0])
    if require_reachable:
        problem = _reachability_error(A, b)
        if problem is not None:
            raise ValueError(problem)
    return A, b


def has_spanning_tree(adjacency: ArrayLike) -> bool:
    """True if some agent (a root/leader) reaches every agent along the information flow.

    Equivalent (Section 4.1) to L having a simple zero eigenvalue.
    """
    A = _check_adjacency(adjacency)
    n = A.shape[0]
    return any(_reached(A, np.arange(n) == root).all() for root in range(n))


def pinned_reachable(adjacency: ArrayLike, pinning: ArrayLike) -> bool:
    """True if at least one agent is pinned and every agent is reachable from a pinned one."""
    A = _check_adjacency(adjacency)
    return _reachability_error(A, _check_pinning(pinning, A.shape[0])) is None


def _read_only(arr: np.ndarray) -> np.ndarray:
    arr.setflags(write=False)
    return arr


# -- fixed topology -----------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Topology:
    """A fixed communication topology ``(A, b)``, validated on construction (see :func:`validate`).

    ``adjacency`` and ``pinning`` are stored as read-only float arrays.  ``require_reachable=False``
    skips the reachability check (and allows no pinned agent): meant for the members of a
    :class:`SwitchingTopology`, where only the union must reach everyone.
    """

    adjacency: np.ndarray
    pinning: np.ndarray
    require_reachable: bool = field(default=True, kw_only=True)

    def __post_init__(self) -> None:
        A, b = validate(self.adjacency, self.pinning, require_reachable=self.require_reachable)
        object.__setattr__(self, "adjacency", _read_only(A))
        object.__setattr__(self, "pinning", _read_only(b))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Topology):
            return NotImplemented
        return np.array_equal(self.adjacency, other.adjacency) and np.array_equal(
            self.pinning, other.pinning
        )

    def __hash__(self) -> int:
        return hash((self.adjacency.shape, self.adjacency.tobytes(), self.pinning.tobytes()))

    @property
    def n_agents(self) -> int:
        return self.adjacency.shape[0]

    @cached_property
    def laplacian(self) -> np.ndarray:
        """``L = D - A`` (read-only)."""
        return _read_only(np.diag(self.adjacency.sum(axis=1)) - self.adjacency)

    @cached_property
    def pinned_laplacian(self) -> np.ndarray:
        """``L + B`` (read-only)."""
        return _read_only(self.laplacian + np.diag(self.pinning))

    @cached_property
    def eigenvalues(self) -> np.ndarray:
        """Eigenvalues of ``L + B``, complex, sorted (read-only)."""
        return _read_only(np.sort(np.linalg.eigvals(self.pinned_laplacian).astype(complex)))

    @cached_property
    def is_pinned(self) -> np.ndarray:
        """Boolean mask of the agents that receive the target information (read-only)."""
        return _read_only(self.pinning > 0)

    def neighbors(self, i: int) -> tuple[int, ...]:
        """The agents that agent ``i`` hears (``j`` with ``A[i, j] > 0``), ascending."""
        i = as_index(i)
        if not 0 <= i < self.n_agents:
            raise ValueError(f"agent index must be in [0, {self.n_agents}), got {i}")
        return tuple(np.flatnonzero(self.adjacency[i] > 0).tolist())

    def at(self, t: float) -> Topology:
        """The topology in force at time ``t``: always this one."""
        return self

    def union(self) -> Topology:
        """The union graph over time: this one."""
        return self


# -- switching topology -------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class SwitchingTopology:
    """Piecewise-constant topology: ``topologies[k]`` holds on ``[switch_times[k], switch_times[k+1])``.

    ``switch_times`` starts at 0 and increases strictly; the last topology holds forever unless
    ``cyclic``, in which case the schedule repeats with ``period`` (> the last switch time), so
    ``at(t) == at(t % period)``.  Members may individually leave agents unreachable (built with
    ``Topology(..., require_reachable=False)``); the union (elementwise max of adjacencies and of
    pinnings) must have every agent reachable from a pinned agent -- the condition of the
    switching-topology theorem of Section 4.2.
    """

    topologies: tuple[Topology, ...]
    switch_times: tuple[float, ...]
    cyclic: bool = False
    period: float | None = None
    _union: Topology = field(init=False, repr=False)

    def __post_init__(self) -> None:
        tops = tuple(self.topologies)
        if not tops:
            raise ValueError("topologies must contain at least one Topology")
        for k, top in enumerate(tops):
            if not isinstance(top, Topology):
                raise TypeError(f"topologies[{k}] must be a Topology, got {type(top).__name__}")
            if top.n_agents != tops[0].n_agents:
                raise ValueError(
                    f"topologies[{k}] has {top.n_agents} agents, topologies[0] has {tops[0].n_agents}"
                )
        times = _real_array(self.switch_times, "switch_times")
        if times.shape != (len(tops),):
            raise ValueError(
                f"switch_times must have one entry per topology ({len(tops)}), got shape {times.shape}"
            )
        if times[0] != 0.0:
            raise ValueError(f"switch_times must start at 0, got {times[0]:g}")
        if np.any(np.diff(times) <= 0):
            raise ValueError(f"switch_times must be strictly increasing, got {times.tolist()}")
        if self.cyclic:
            if self.period is None or not (math.isfinite(self.period) and self.period > times[-1]):
                raise ValueError(
                    f"period must be finite and > the last switch time {times[-1]:g} when "
                    f"cyclic=True, got {self.period!r}"
                )
        elif self.period is not None:
            raise ValueError(f"period is only used with cyclic=True, got period={self.period!r}")
        A = np.max([top.adjacency for top in tops], axis=0)
        b = np.max([top.pinning for top in tops], axis=0)
        problem = _reachability_error(A, b)
        if problem is not None:
            raise ValueError(f"in the union of the {len(tops)} switching topologies, {problem}")
        object.__setattr__(self, "topologies", tops)
        object.__setattr__(self, "switch_times", tuple(times.tolist()))
        object.__setattr__(self, "period", None if self.period is None else float(self.period))
        object.__setattr__(self, "_union", Topology(A, b))

    @property
    def n_agents(self) -> int:
        return self.topologies[0].n_agents

    def index(self, t: float) -> int:
        """Index of the topology in force at time ``t >= 0``."""
        t = float(t)
        if not (math.isfinite(t) and t >= 0.0):
            raise ValueError(f"t must be a finite time >= 0, got {t!r}")
        if self.cyclic:
            t = math.fmod(t, self.period)
        return bisect_right(self.switch_times, t) - 1

    def at(self, t: float) -> Topology:
        """The topology in force at time ``t >= 0``."""
        return self.topologies[self.index(t)]

    def union(self) -> Topology:
        """Union graph: elementwise max of the members' adjacencies and pinnings."""
        return self._union


class TopologySchedule:
    """A topology (fixed or switching) looked up for ``batch`` episode clocks at once.

    The members' adjacencies and pinnings are stacked into tables ``(K, N, N)`` and ``(K, N)`` so
    that the graphs in force in B episodes are one fancy index (:meth:`index`, :meth:`at`)."""

    def __init__(self, topology: Topology | SwitchingTopology, batch: int) -> None:
        members = topology.topologies if isinstance(topology, SwitchingTopology) else (topology,)
        self.adjacency = np.stack([m.adjacency for m in members])  # (K, N, N)
        self.pinning = np.stack([m.pinning for m in members])  # (K, N)
        self._switch_times = np.asarray(getattr(topology, "switch_times", (0.0,)), dtype=float)
        self._period = topology.period if isinstance(topology, SwitchingTopology) and topology.cyclic else None
        self.batch = batch
        n = topology.n_agents
        # a fixed topology, as at() returns it for all B episodes (read-only views)
        self._fixed = (np.broadcast_to(self.adjacency[0], (batch, n, n)), np.broadcast_to(self.pinning[0], (batch, n)))
        self._fixed_index = np.zeros(batch, dtype=np.int64)
        #: Whether the graph ever switches (a fixed one is looked up without the clock).
        self.switching = len(self._switch_times) > 1

    def index(self, t: np.ndarray) -> np.ndarray:
        """Index ``(B,)`` into the tables of the topology in force at times ``t`` ``(B,)``."""
        if not self.switching:
            return self._fixed_index if len(t) == self.batch else np.zeros(len(t), dtype=np.int64)
        # 1e-9 s guards the k*dt clock against landing a rounding error short of a switch time
        tt = np.asarray(t, dtype=float) + 1e-9
        if self._period is not None:
            tt = np.fmod(tt, self._period)
        return np.searchsorted(self._switch_times, tt, side="right") - 1

    def at(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Adjacency ``(B, N, N)`` and pinning ``(B, N)`` in force at per-episode times ``t`` (B,)."""
        if not self.switching:
            if len(t) == self.batch:
                return self._fixed
            n = self.pinning.shape[1]
            return np.broadcast_to(self.adjacency[0], (len(t), n, n)), np.broadcast_to(self.pinning[0], (len(t), n))
        k = self.index(t)
        return self.adjacency[k], self.pinning[k]


# -- generic builders ---------------------------------------------------------------------------
def _check_count(n: int, minimum: int = 1) -> int:
    n = as_index(n)
    if n < minimum:
        raise ValueError(f"n must be an integer >= {minimum}, got {n}")
    return n


def _built(A: np.ndarray, pinning: ArrayLike | None, undirected: bool) -> Topology:
    if undirected:
        A = np.maximum(A, A.T)
    b = np.eye(A.shape[0])[0] if pinning is None else pinning
    return Topology(A, b)


def chain(n: int, pinning: ArrayLike | None = None, *, undirected: bool = False) -> Topology:
    """Leader-follower chain: agent i hears agent i-1 (Section 4.3's A for n = 3).

    ``pinning`` defaults to unit gain on agent 0; ``undirected`` adds the reverse links.
    """
    return _built(np.eye(_check_count(n), k=-1), pinning, undirected)


def ring(n: int, pinning: ArrayLike | None = None, *, undirected: bool = False) -> Topology:
    """Directed ring: agent i hears agent (i - 1) mod n; n >= 2."""
    return _built(np.roll(np.eye(_check_count(n, 2)), -1, axis=1), pinning, undirected)


def complete(n: int, pinning: ArrayLike | None = None) -> Topology:
    """Every agent hears every other agent."""
    n = _check_count(n)
    return _built(np.ones((n, n)) - np.eye(n), pinning, False)


def star(n: int, pinning: ArrayLike | None = None, *, undirected: bool = False) -> Topology:
    """Every other agent hears hub agent 0; ``undirected`` makes the hub hear them too."""
    A = np.zeros((_check_count(n), n))
    A[1:, 0] = 1.0
    return _built(A, pinning, undirected)


def random_connected(n: int, rng: np.random.Generator, p: float = 0.3) -> Topology:
    """Random directed unit-weight graph, pinned at agent 0, in which 0 reaches every agent.

    A random spanning tree rooted at 0 (each agent, in random order, hears a uniformly chosen agent
    placed before it) guarantees reachability; every other off-diagonal link is added with
    probability ``p``.
    """
    n = _check_count(n)
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    if not 0.0 <= p <= 1.0:
        raise ValueError(f"p must lie in [0, 1], got {p!r}")
    A = (rng.random((n, n)) < p).astype(float)
    np.fill_diagonal(A, 0.0)
    order = np.concatenate(([0], 1 + rng.permutation(n - 1)))
    for k in range(1, n):
        A[order[k], order[rng.integers(k)]] = 1.0
    return Topology(A, np.eye(n)[0])


# -- thesis presets (Section 4.2 / 4.3; target pinned into UAV 1 = agent 0, B = diag(1, 0, ...)) --
_THESIS_DWELL = 5.0  # "switches to a new topology at every 5 seconds" (Section 4.2, Case 2)


def _pin_first(n: int) -> np.ndarray:
    return np.eye(n)[0]


def thesis_topology_1() -> Topology:
    """Section 4.2, Case 1, Topology 1: 3 UAVs, A1 = [[0,0,1],[1,0,0],[1,1,0]], B = diag(1,0,0)."""
    return Topology(np.array([[0, 0, 1], [1, 0, 0], [1, 1, 0]]), _pin_first(3))


def thesis_topology_2() -> Topology:
    """Section 4.2, Case 1, Topology 2: 4 UAVs, A2 as printed, pinned to UAV 1."""
    A = np.array([[0, 0, 1, 0], [1, 0, 0, 0], [0, 1, 0, 1], [1, 0, 0, 0]])
    return Topology(A, _pin_first(4))


def _thesis_switching(adjacencies: Sequence[np.ndarray], dwell: float, cyclic: bool) -> SwitchingTopology:
    if not (math.isfinite(dwell) and dwell > 0):
        raise ValueError(f"dwell must be a finite positive time, got {dwell!r}")
    n = len(adjacencies)
    members = [Topology(A, _pin_first(A.shape[0])) for A in adjacencies]
    return SwitchingTopology(
        members, [k * dwell for k in range(n)], cyclic=cyclic, period=n * dwell if cyclic else None
    )


def ring_one_link_at_a_time(n: int = 3, dwell: float = 1.0) -> SwitchingTopology:
    """A hard switching schedule: member k holds the single ring link "agent k+1 (mod n) hears
    agent k", each for ``dwell`` seconds, cyclically, pinned at agent 0. No member reaches every
    agent alone, but their union is the directed ring, which has a spanning tree (the case
    Section 4.2's union-graph condition admits)."""
    n = _check_count(n, 2)
    if not (np.isfinite(dwell) and dwell > 0):
        raise ValueError(f"dwell must be a positive number of seconds, got {dwell!r}")
    members = []
    for k in range(n):
        A = np.zeros((n, n))
        A[(k + 1) % n, k] = 1.0
        members.append(Topology(A, _pin_first(n), require_reachable=False))
    return SwitchingTopology(members, [k * dwell for k in range(n)], cyclic=True, period=n * dwell)


def thesis_switching_3(dwell: float = _THESIS_DWELL, cyclic: bool = True) -> SwitchingTopology:
    """Section 4.2, Case 2: 3 UAVs, G1 -> G2 -> G3 every ``dwell`` = 5 s, pinned to UAV 1.

    The thesis runs 15 s (one pass); ``cyclic=True`` (default) repeats G1 -> G2 -> G3 after that,
    ``cyclic=False`` keeps G3.  Each member already has every agent reachable from UAV 1.
    """
    return _thesis_switching(
        [
            np.array([[0, 0, 1], [1, 0, 0], [1, 1, 0]]),
            np.array([[0, 1, 1], [1, 0, 0], [1, 0, 0]]),
            np.array([[0, 0, 1], [1, 0, 0], [0, 1, 0]]),
        ],
        dwell,
        cyclic,
    )


def thesis_switching_4(dwell: float = _THESIS_DWELL, cyclic: bool = True) -> SwitchingTopology:
    """Section 4.2, Case 2: 4 UAVs, the three printed A's every ``dwell`` = 5 s, pinned to UAV 1.

    The text says "as shown in Fig. 4.14" but means Fig. 4.15 (the 4-UAV graphs).
    """
    return _thesis_switching(
        [
            np.array([[0, 0, 0, 0], [1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0]]),
            np.array([[0, 0, 0, 0], [0, 0, 0, 1], [0, 1, 0, 0], [1, 0, 0, 0]]),
            np.array([[0, 0, 0, 0], [1, 0, 0, 0], [0, 1, 0, 1], [0, 1, 0, 0]]),
        ],
        dwell,
        cyclic,
    )


def thesis_chain_3() -> Topology:
    """Section 4.3 (partial target information): 3 UAVs, A = [[0,0,0],[1,0,0],[0,1,0]], pinned UAV 1."""
    return chain(3)
