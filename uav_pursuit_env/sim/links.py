"""Faulty chaser-to-chaser radio links: packet loss (i.i.d. and Gilbert-Elliott bursts), delivery
delay, range limits and radio failures, for B episodes x N chasers as arrays.

The dissertation assumes perfect links (Chapter 5 lists lost links and delays as future work).
:class:`LinkChannel` is the channel of :class:`LinkFaults`: every control
period each chaser broadcasts a packet ``[position (3), velocity (3), message (M)]`` stamped with
the period its information was produced; each receiver keeps, per sender, the last packet
delivered to it. Everything is batched over ``(B, N, N-1)`` -- receiver ``i``'s slot ``k`` is
sender ``others[i, k]`` (the observation's neighbour order) -- and every random draw comes from
the world's generator, only for the fault processes that are switched on.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from ..checks import optional_positive, probability, shown
from .dynamics import MAX_RANGE
from .observations import others_index
from .streams import Draws

#: Longest delivery delay (control periods): the channel keeps ``delay + 1`` packets per sender
#: for every episode, so the delay bounds its memory.
MAX_DELAY = 200

#: A chaser's packet over the channel: its position and inertial velocity, then its message
#: (``message_dim`` components), then, where chasers fuse, its target estimate
#: (:data:`~uav_pursuit_env.sim.target_estimate.ESTIMATE_PACKET_DIM`).
PACKET_POSITION, PACKET_VELOCITY = slice(0, 3), slice(3, 6)
PACKET_MESSAGE_START = PACKET_VELOCITY.stop


@dataclass(frozen=True)
class LinkFaults:
    """Faults of the chaser-to-chaser radio links (beyond the thesis, which assumes perfect links).

    Every control period each chaser broadcasts a packet -- its navigation state as the observation
    mode exposes it (truth, GPS+IMU reading or own-EKF estimate) and its message -- and a receiver
    ``i`` gets the packet of ``j`` only if the graph in force links them (``A[i, j] > 0``) and:

    * ``loss``: it is not lost, i.i.d. per link and period with this probability;
    * ``burst_start``, ``burst_end``, ``burst_loss``: Gilbert-Elliott bursty loss -- each link is a
      two-state Markov chain, good -> bad with probability ``burst_start`` per period and bad ->
      good with ``burst_end``; a packet is lost with ``loss`` in the good and ``burst_loss`` in the
      bad state (mean burst ``1 / burst_end`` periods, stationary bad fraction
      ``burst_start / (burst_start + burst_end)``); off while ``burst_start = 0``;
    * ``delay``: it arrives ``delay`` control periods after it was sent (the packet of period k is
      the candidate for delivery at period k + delay; earlier there is nothing to deliver);
    * ``comm_range``: the chasers are at most this far apart (m, true positions, at most
      :data:`~uav_pursuit_env.sim.dynamics.MAX_RANGE`); ``None`` = no limit;
    * radios: neither chaser's radio has failed -- ``radio_failures`` lists ``(agent, time_s)``
      pairs (that chaser neither sends nor receives from ``time_s`` on), and each chaser's radio
      also fails with probability ``radio_failure_probability`` per episode, at a uniform random
      time within the episode.

    A receiver keeps the last packet it got from each chaser; observations show it with its
    **age** (seconds since the information in it was produced) for at most ``max_age`` seconds,
    after which the slot is empty (mask 0). Losses are decided at delivery time.
    """

    loss: float = 0.0
    burst_start: float = 0.0
    burst_end: float = 1.0
    burst_loss: float = 1.0
    delay: int = 0
    comm_range: float | None = None
    radio_failures: tuple[tuple[int, float], ...] = ()
    radio_failure_probability: float = 0.0
    max_age: float = 2.0

    def __post_init__(self) -> None:
        for name in ("loss", "burst_start", "burst_loss", "radio_failure_probability"):
            object.__setattr__(self, name, probability(f"faults.links.{name}", getattr(self, name)))
        end = probability("faults.links.burst_end", self.burst_end)
        if end == 0.0:
            raise ValueError("faults.links.burst_end must be > 0 (a burst that never ends), got 0")
        object.__setattr__(self, "burst_end", end)
        if isinstance(self.delay, bool) or not isinstance(self.delay, (int, np.integer)) or self.delay < 0:
            raise ValueError(f"faults.links.delay must be a non-negative integer number of control periods, got {self.delay!r}")
        if self.delay > MAX_DELAY:
            raise ValueError(f"faults.links.delay must be at most {MAX_DELAY} control periods (the channel holds "
                             f"delay + 1 packets per sender), got {self.delay:,}")
        object.__setattr__(self, "delay", int(self.delay))
        object.__setattr__(self, "comm_range", optional_positive("faults.links.comm_range", self.comm_range,
                                                                 MAX_RANGE))
        max_age = optional_positive("faults.links.max_age", self.max_age)
        if max_age is None:
            raise ValueError("faults.links.max_age must be a finite positive number of seconds, got None")
        object.__setattr__(self, "max_age", max_age)
        if isinstance(self.radio_failures, (str, bytes)) or not isinstance(self.radio_failures, Iterable):
            raise TypeError(f"faults.links.radio_failures must be a sequence of (agent, time_s) pairs, got "
                            f"{type(self.radio_failures).__name__}")
        failures = []
        for entry in self.radio_failures:
            try:
                agent, time = entry
            except (TypeError, ValueError):
                raise ValueError(f"faults.links.radio_failures entries must be (agent, time_s) pairs, got {entry!r}") from None
            if isinstance(agent, bool) or not isinstance(agent, (int, np.integer)) or agent < 0:
                raise ValueError(f"faults.links.radio_failures: agent must be a non-negative integer, got {agent!r}")
            if isinstance(time, bool) or not isinstance(time, (int, float, np.integer, np.floating)) \
                    or not (np.isfinite(time) and time >= 0):
                raise ValueError(f"faults.links.radio_failures: time must be a finite number of seconds >= 0, got {shown(time)}")
            failures.append((int(agent), float(time)))
        object.__setattr__(self, "radio_failures", tuple(failures))


#: Stamp of a slot that holds no packet.
NO_PACKET = -1


class LinkChannel:
    """The radio channel of ``batch`` episodes of ``n`` chasers under ``faults``.

    Parameters
    ----------
    faults:
        The link faults.
    batch, n:
        Episodes B and chasers N.
    packet_dim:
        Length P of a packet (6 + message_dim).
    dt:
        Control period, s.

    State (arrays, owned here): ``held`` ``(B, N, N-1, P)`` the last packet each receiver got
    from each sender and ``held_stamp`` ``(B, N, N-1)`` the period its information was produced
    (:data:`NO_PACKET` if none); ``delivered`` ``(B, N, N)`` the links that delivered in the last
    period (row i: whom i heard); ``bad`` ``(B, N, N-1)`` the Gilbert-Elliott states;
    ``failure_time`` ``(B, N)`` when each radio fails (inf: never).
    """

    def __init__(self, faults: LinkFaults, batch: int, n: int, packet_dim: int, dt: float) -> None:
        if not isinstance(faults, LinkFaults):
            raise TypeError(f"faults must be a LinkFaults, got {type(faults).__name__}")
        self.faults = faults
        self.n = n
        self.dt = float(dt)
        self._others = others_index(n)
        depth = faults.delay + 1
        self._history = np.zeros((batch, depth, n, packet_dim))  # ring buffer of sent packets
        self._history_stamp = np.full((batch, depth, n), NO_PACKET, dtype=np.int64)
        self.held = np.zeros((batch, n, n - 1, packet_dim))
        self.held_stamp = np.full((batch, n, n - 1), NO_PACKET, dtype=np.int64)
        self.delivered = np.zeros((batch, n, n), dtype=bool)
        self.bad = np.zeros((batch, n, n - 1), dtype=bool)
        self.failure_time = np.full((batch, n), np.inf)
        self._scheduled = np.full(n, np.inf)
        for agent, time in faults.radio_failures:
            self._scheduled[agent] = min(self._scheduled[agent], time)

    def reset(self, idx: np.ndarray, rng: Draws, horizon: float) -> None:
        """Empty the channel of episodes ``idx``; draw random radio failures within ``horizon`` s."""
        self._history_stamp[idx] = NO_PACKET
        self.held_stamp[idx] = NO_PACKET
        self.held[idx] = 0.0
        self.delivered[idx] = False
        self.bad[idx] = False
        failure = np.broadcast_to(self._scheduled, (len(idx), self.n)).copy()
        p = self.faults.radio_failure_probability
        if p > 0:
            fails = rng.random((len(idx), self.n)) < p
            when = rng.uniform(0.0, horizon, (len(idx), self.n))
            failure = np.where(fails, np.minimum(failure, when), failure)
        self.failure_time[idx] = failure

    def transmit(self, idx: np.ndarray, rng: Draws, steps: np.ndarray, packets: np.ndarray,
                 stamps: np.ndarray, adjacency: np.ndarray, positions: np.ndarray) -> None:
        """One period of episodes ``idx`` at periods ``steps`` ``(m,)``: every chaser sends
        ``packets`` ``(m, N, P)`` stamped ``stamps`` ``(m, N)`` (the period they were produced), and the packet of
        ``delay`` periods ago reaches each receiver whose link is up: linked by ``adjacency``
        ``(m, N, N)`` now, within range (true ``positions`` ``(m, N, 3)``), both radios working,
        and not lost."""
        m = len(idx)
        if m == 0:
            return
        f = self.faults
        depth = f.delay + 1
        rows = np.arange(m)
        self._history[idx, steps % depth] = packets
        self._history_stamp[idx, steps % depth] = stamps
        source = (steps - f.delay) % depth
        candidate = self._history[idx, source]  # (m, N, P): the packet sent delay periods ago
        candidate_stamp = self._history_stamp[idx, source]  # NO_PACKET before the first delay periods

        senders = self._others  # (N, N-1)
        up = np.take_along_axis(adjacency, np.broadcast_to(senders, (m,) + senders.shape), axis=2) > 0
        up &= candidate_stamp[:, senders] != NO_PACKET
        if f.comm_range is not None:
            gap = positions[:, senders] - positions[:, :, None, :]
            up &= np.sum(gap**2, axis=-1) <= f.comm_range**2
        radio = (steps * self.dt)[:, None] < self.failure_time[idx]  # (m, N)
        up &= radio[:, :, None] & radio[:, senders]
        if f.burst_start > 0:
            u = rng.random(up.shape)
            bad = self.bad[idx]
            self.bad[idx] = np.where(bad, u >= f.burst_end, u < f.burst_start)
        if f.loss > 0 or f.burst_start > 0:
            p_loss = np.where(self.bad[idx], f.burst_loss, f.loss)
            up &= rng.random(up.shape) >= p_loss

        held = self.held[idx]
        held_stamp = self.held_stamp[idx]
        held[up] = candidate[rows[:, None, None], senders[None]][up]
        held_stamp[up] = candidate_stamp[:, senders][up]
        self.held[idx] = held
        self.held_stamp[idx] = held_stamp
        delivered = np.zeros((m, self.n, self.n), dtype=bool)
        np.put_along_axis(delivered, np.broadcast_to(senders, (m,) + senders.shape), up, axis=2)
        self.delivered[idx] = delivered

    def ages(self, steps: np.ndarray) -> np.ndarray:
        """Age ``(B, N, N-1)`` in seconds of every held packet at periods ``steps`` ``(B,)``
        (meaningless where :meth:`held_mask` is false)."""
        return (steps[:, None, None] - self.held_stamp) * self.dt

    def held_mask(self, steps: np.ndarray) -> np.ndarray:
        """``(B, N, N-1)``: a packet is held and no older than ``max_age``."""
        return (self.held_stamp != NO_PACKET) & (self.ages(steps) <= self.faults.max_age + 1e-9)
