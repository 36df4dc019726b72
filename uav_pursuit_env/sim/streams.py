"""Counter-based random numbers: one stream per episode, the same draws alone or in any batch.

Every random number of an episode is a function of the episode's seed and of *where* it is drawn
(docs/dissertation.md#seeding): Philox4x32-10 (Salmon et al., "Parallel random numbers: as easy as
1, 2, 3", SC 2011) keyed by the episode's 64-bit key, on the counter

    (block, stream, step, episode)

``stream`` names the part that draws (:class:`Stream`), ``step`` is the episode's period, and
``episode`` counts the episodes a batch slot has started since it was seeded; ``block`` numbers
the successive 128-bit outputs one part draws in one period. No generator state is carried from
one draw to the next and no row depends on another, so episode ``k`` of a batch seeded ``s``
draws exactly what ``parallel_env(...).reset(seed=s + k)`` draws alone, whatever the batch size,
the position in the batch and the thread count.

:class:`EpisodeDraws` is what the simulation's parts receive: a NumPy-``Generator``-like object
(``random``, ``uniform``, ``standard_normal``, ``normal``, ``standard_t``) whose leading axis is
the episodes it was made for; :class:`EpisodeSeeds` holds the keys and episode counters of a
batch. The draws themselves are one kernel (:func:`draw`), compiled beside its NumPy reference.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from enum import IntEnum
from typing import Protocol

import numpy as np
from numba import prange
from scipy.special import stdtrit

from ..compiled import block, helper, kernel

#: Philox4x32's multipliers and Weyl key increments (Salmon et al. 2011, Table 2).
PHILOX_M0, PHILOX_M1 = 0xD2511F53, 0xCD9E8D57
PHILOX_W0, PHILOX_W1 = 0x9E3779B9, 0xBB67AE85
PHILOX_ROUNDS = 10
_MASK32 = 0xFFFFFFFF
#: 2**-53 and 2**26: two 32-bit words make one double's 53-bit mantissa, as NumPy's ``random()`` does.
_TO_UNIT, _HIGH_SHIFT = 1.0 / 9007199254740992.0, 67108864.0


class Stream(IntEnum):
    """The parts of the simulation that draw, one counter stream each (the counter's second word)."""

    INITIAL_SPREAD = 1
    TARGET_START = 2
    SENSOR_START = 3
    SENSOR_NOISE = 4
    SENSOR_READING = 5
    SENSOR_FAULTS = 6
    LINK_START = 7
    LINK_TRANSMIT = 8
    PROCESS_NOISE = 9
    TARGET_PROGRAM = 10
    TARGET_SENSOR = 11


class Kind(IntEnum):
    """What :func:`draw` turns the Philox words into."""

    UNIFORM = 0  # [0, 1), 53 bits, as numpy.random.Generator.random
    OPEN_UNIFORM = 1  # (0, 1): the 53-bit value shifted by half a step, never 0 or 1
    NORMAL = 2  # standard normal, Box-Muller on two open uniforms


def philox4x32(counter: np.ndarray, key: np.ndarray) -> np.ndarray:
    """Philox4x32-10 of ``counter`` ``(..., 4)`` under ``key`` ``(..., 2)`` (uint32 words), ``(..., 4)``
    uint32 -- the NumPy reference of the compiled rounds (checked against Random123's
    known-answer vectors in tests/test_streams.py)."""
    c = [np.asarray(counter[..., i], dtype=np.uint64) for i in range(4)]
    k0, k1 = np.asarray(key[..., 0], dtype=np.uint64), np.asarray(key[..., 1], dtype=np.uint64)
    for r in range(PHILOX_ROUNDS):
        if r:
            k0, k1 = (k0 + np.uint64(PHILOX_W0)) & np.uint64(_MASK32), (k1 + np.uint64(PHILOX_W1)) & np.uint64(_MASK32)
        p0, p1 = np.uint64(PHILOX_M0) * c[0], np.uint64(PHILOX_M1) * c[2]
        c = [(p1 >> np.uint64(32)) ^ c[1] ^ k0, p1 & np.uint64(_MASK32),
             (p0 >> np.uint64(32)) ^ c[3] ^ k1, p0 & np.uint64(_MASK32)]
    return np.stack(c, axis=-1).astype(np.uint32)


def _draw_reference(keys: np.ndarray, words: np.ndarray, offset: int, kind: int, out: np.ndarray) -> None:
    m, n = out.shape
    blocks = (n + 1) // 2
    counter = np.zeros((m, blocks, 4), dtype=np.uint64)
    counter[..., 0] = offset + np.arange(blocks)
    counter[..., 1:] = words[:, None, :]
    x = philox4x32(counter, np.broadcast_to(keys[:, None, :], (m, blocks, 2))).astype(np.float64)
    a = (np.floor(x[..., 0] / 32.0) * _HIGH_SHIFT + np.floor(x[..., 1] / 64.0)) * _TO_UNIT
    b = (np.floor(x[..., 2] / 32.0) * _HIGH_SHIFT + np.floor(x[..., 3] / 64.0)) * _TO_UNIT
    if kind != Kind.UNIFORM:
        a, b = a + 0.5 * _TO_UNIT, b + 0.5 * _TO_UNIT
    if kind == Kind.NORMAL:
        radius, angle = np.sqrt(-2.0 * np.log(a)), 2.0 * np.pi * b
        a, b = radius * np.cos(angle), radius * np.sin(angle)
    out[...] = np.stack((a, b), axis=-1).reshape(m, 2 * blocks)[:, :n]


@helper
def _philox(c0, c1, c2, c3, k0, k1):
    """Philox4x32-10 on uint64 variables holding 32-bit words."""
    mask = np.uint64(_MASK32)
    for r in range(PHILOX_ROUNDS):
        if r:
            k0 = (k0 + np.uint64(PHILOX_W0)) & mask
            k1 = (k1 + np.uint64(PHILOX_W1)) & mask
        p0 = np.uint64(PHILOX_M0) * c0
        p1 = np.uint64(PHILOX_M1) * c2
        c0, c1, c2, c3 = (p1 >> np.uint64(32)) ^ c1 ^ k0, p1 & mask, (p0 >> np.uint64(32)) ^ c3 ^ k1, p0 & mask
    return c0, c1, c2, c3


@kernel(_draw_reference, min_rows=256)
def draw(keys: np.ndarray, words: np.ndarray, offset: int, kind: int, out: np.ndarray, chunks: int) -> None:
    """Fill ``out`` ``(m, n)``: row ``i`` from Philox blocks ``offset, offset + 1, ...`` on the
    counters ``(block, *words[i])`` under ``keys[i]`` (uint32 ``(m, 3)`` and ``(m, 2)``), two values per
    block, as :class:`Kind` ``kind`` says."""
    m, n = out.shape
    blocks = (n + 1) // 2
    for chunk in prange(chunks):
        lo, hi = block(chunk, chunks, m)
        for i in range(lo, hi):
            k0, k1 = np.uint64(keys[i, 0]), np.uint64(keys[i, 1])
            w1, w2, w3 = np.uint64(words[i, 0]), np.uint64(words[i, 1]), np.uint64(words[i, 2])
            for j in range(blocks):
                x0, x1, x2, x3 = _philox(np.uint64(offset + j), w1, w2, w3, k0, k1)
                a = (float(x0 >> np.uint64(5)) * _HIGH_SHIFT + float(x1 >> np.uint64(6))) * _TO_UNIT
                b = (float(x2 >> np.uint64(5)) * _HIGH_SHIFT + float(x3 >> np.uint64(6))) * _TO_UNIT
                if kind != 0:
                    a += 0.5 * _TO_UNIT
                    b += 0.5 * _TO_UNIT
                if kind == 2:
                    radius, angle = np.sqrt(-2.0 * np.log(a)), 2.0 * np.pi * b
                    a, b = radius * np.cos(angle), radius * np.sin(angle)
                out[i, 2 * j] = a
                if 2 * j + 1 < n:
                    out[i, 2 * j + 1] = b


class Draws(Protocol):
    """What a part of the simulation draws from: a ``numpy.random.Generator`` or an :class:`EpisodeDraws`."""

    def random(self, size: tuple[int, ...]) -> np.ndarray: ...

    def uniform(self, low: float | np.ndarray, high: float | np.ndarray, size: tuple[int, ...]) -> np.ndarray: ...

    def standard_normal(self, size: tuple[int, ...]) -> np.ndarray: ...

    def standard_t(self, df: float, size: tuple[int, ...]) -> np.ndarray: ...


class EpisodeDraws:
    """The draws of one part (``stream``) in one period for slots ``idx`` of ``owner``, at their
    periods ``steps`` ``(m,)``.

    Built by :meth:`EpisodeSeeds.draws`, for use within that period. Every method takes a ``size``
    whose first axis is the number of episodes ``m`` and fills row ``i`` from episode ``i``'s
    counters; successive calls take successive Philox blocks, so a part draws in a fixed order and
    never reuses a number. The counters are gathered at the first draw: a part that draws nothing
    this period (white noise has no state to advance) costs nothing.
    """

    def __init__(self, owner: EpisodeSeeds, idx: np.ndarray, stream: Stream, steps: np.ndarray) -> None:
        self.owner, self.idx, self.stream, self.steps = owner, idx, stream, steps
        self.offset = 0
        self._counters: tuple[np.ndarray, np.ndarray] | None = None

    def counters(self) -> tuple[np.ndarray, np.ndarray]:
        """The Philox keys ``(m, 2)`` and the counter words ``(m, 3)`` -- ``(stream, step, episode)``
        -- of the episodes, uint32."""
        if self._counters is None:
            words = np.empty((len(self.idx), 3), dtype=np.uint32)
            words[:, 0] = int(self.stream)
            words[:, 1] = self.steps
            words[:, 2] = self.owner.episode.take(self.idx)
            self._counters = self.owner.keys.take(self.idx, axis=0), words  # take: a new C-ordered array
        return self._counters

    def _fill(self, size: tuple[int, ...] | int, kind: Kind) -> np.ndarray:
        shape = (size,) if isinstance(size, (int, np.integer)) else tuple(size)
        m = len(self.idx)
        if not shape or shape[0] != m:
            raise ValueError(f"size must lead with the number of episodes drawn for ({m}), got {shape!r}")
        per_row = math.prod(shape[1:])
        out = np.empty((m, per_row))
        draw(*self.counters(), self.offset, int(kind), out)
        blocks = (per_row + 1) // 2
        self.offset += blocks
        self.owner.drawn += m * blocks
        return out.reshape(shape)

    def random(self, size: tuple[int, ...]) -> np.ndarray:
        """Uniform on [0, 1)."""
        return self._fill(size, Kind.UNIFORM)

    def uniform(self, low: float | np.ndarray = 0.0, high: float | np.ndarray = 1.0,
                size: tuple[int, ...] = ()) -> np.ndarray:
        """Uniform on [low, high) (``low + (high - low) * u``, as NumPy's)."""
        return low + (np.asarray(high) - low) * self._fill(size, Kind.UNIFORM)

    def standard_normal(self, size: tuple[int, ...]) -> np.ndarray:
        return self._fill(size, Kind.NORMAL)

    def normal(self, loc: float | np.ndarray = 0.0, scale: float | np.ndarray = 1.0,
               size: tuple[int, ...] = ()) -> np.ndarray:
        return loc + np.asarray(scale) * self._fill(size, Kind.NORMAL)

    def standard_t(self, df: float, size: tuple[int, ...]) -> np.ndarray:
        """Student's t with ``df`` degrees of freedom, by inversion of its CDF (one open uniform each)."""
        return stdtrit(df, self._fill(size, Kind.OPEN_UNIFORM))


def episode_key(seed: int) -> np.ndarray:
    """The Philox key ``(2,)`` uint32 of an episode seeded ``seed`` (any non-negative integer),
    folded by ``numpy.random.SeedSequence`` so that every bit of the seed counts."""
    return np.random.SeedSequence(int(seed)).generate_state(2, np.uint32)


def check_seed(name: str, seed: object) -> int:
    """``seed`` as a non-negative Python int, or a TypeError/ValueError naming ``name``."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise TypeError(f"{name} must be None or a non-negative integer, got {type(seed).__name__}")
    if seed < 0:
        raise ValueError(f"{name} must be None or a non-negative integer, got {seed!r}")
    return int(seed)


class EpisodeSeeds:
    """Keys and episode counters of a batch of ``batch`` slots.

    :meth:`seed` gives slot ``k`` the seed ``s + k`` (Gymnasium's ``SyncVectorEnv`` convention), or
    ``seeds[k]`` for a sequence, or fresh OS entropy (``None``); each :meth:`start` of a slot then
    begins its next episode on the same key -- the first after a seed is episode 0 -- so the
    auto-reset episodes of a slot continue that slot's own stream, as an env run alone continues
    its own on an unseeded ``reset()``.
    """

    def __init__(self, batch: int) -> None:
        self.batch = batch
        self.keys = np.zeros((batch, 2), dtype=np.uint32)
        self.episode = np.full(batch, -1, dtype=np.int64)
        #: The seed each slot was given (its key is derived from it).
        self.seeds: list[int] = [0] * batch
        #: Philox blocks drawn so far, all slots together: a count that tells whether a call drew.
        self.drawn = 0
        self.seed(None)

    def seed(self, seed: int | Sequence[int] | None) -> None:
        """Re-key every slot: ``s + k``, ``seeds[k]``, or OS entropy; the next start is episode 0."""
        if seed is None:
            base = int(np.random.SeedSequence().entropy)
            seeds = [base + k for k in range(self.batch)]
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            seeds = [check_seed("seed", seed) + k for k in range(self.batch)]
        elif isinstance(seed, Sequence) and not isinstance(seed, str):
            if len(seed) != self.batch:
                raise ValueError(f"seed must be an integer or a sequence of {self.batch} seeds (one per episode), "
                                 f"got {len(seed)}")
            seeds = [check_seed(f"seed[{k}]", s) for k, s in enumerate(seed)]
        else:
            raise TypeError(f"seed must be None, a non-negative integer or a sequence of them, got {type(seed).__name__}")
        self.seeds = seeds
        self.keys[:] = [episode_key(s) for s in seeds]
        self.episode[:] = -1

    def start(self, idx: np.ndarray) -> None:
        """Slots ``idx`` begin their next episode."""
        self.episode[idx] += 1
        if np.any(self.episode[idx] > _MASK32):
            raise OverflowError("a batch slot ran 2**32 episodes since it was seeded; seed it again")

    def draws(self, idx: np.ndarray, stream: Stream, steps: np.ndarray) -> EpisodeDraws:
        """The draws of ``stream`` for slots ``idx`` at their periods ``steps`` ``(m,)``."""
        return EpisodeDraws(self, idx, stream, steps)
