"""The counter-based generator (``uav_pursuit_env.sim.streams``): Philox4x32-10 as published,
values with the distributions they claim, and draws that depend on an episode's counters only."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from uav_pursuit_env.sim import streams
from uav_pursuit_env.sim.streams import EpisodeDraws, EpisodeSeeds, Kind, Stream

#: Random123's known-answer vectors of philox4x32_10 (kat_vectors): counter, key, output.
KAT = [
    ((0, 0, 0, 0), (0, 0), (0x6627E8D5, 0xE169C58D, 0xBC57AC4C, 0x9B00DBD8)),
    ((0xFFFFFFFF,) * 4, (0xFFFFFFFF,) * 2, (0x408F276D, 0x41C83B0E, 0xA20BC7C6, 0x6D5451FD)),
    ((0x243F6A88, 0x85A308D3, 0x13198A2E, 0x03707344), (0xA4093822, 0x299F31D0),
     (0xD16CFE09, 0x94FDCCEB, 0x5001E420, 0x24126EA1)),
]


@pytest.mark.parametrize("counter, key, expected", KAT)
def test_philox_matches_random123_known_answers(counter, key, expected):
    got = streams.philox4x32(np.array(counter, dtype=np.uint32), np.array(key, dtype=np.uint32))
    assert tuple(int(v) for v in got) == expected


def test_the_compiled_rounds_are_the_reference_rounds():
    """The kernel's uniforms rebuilt from the reference's 32-bit words (the first KAT's counter)."""
    keys, words = np.zeros((1, 2), dtype=np.uint32), np.zeros((1, 3), dtype=np.uint32)
    out = np.empty((1, 2))
    streams.draw.compiled(keys, words, 0, int(Kind.UNIFORM), out)
    x = [int(v) for v in KAT[0][2]]
    expected = [((x[0] >> 5) * 2**26 + (x[1] >> 6)) / 2**53, ((x[2] >> 5) * 2**26 + (x[3] >> 6)) / 2**53]
    assert out[0].tolist() == expected


def draws(seed=0, m=4, stream=Stream.SENSOR_READING, step=3):
    seeds = EpisodeSeeds(m)
    seeds.seed(seed)
    seeds.start(np.arange(m))
    return seeds.draws(np.arange(m), stream, np.full(m, step))


def test_values_have_their_distributions():
    d = draws(m=200)
    u, o, z = d.random((200, 500)), d._fill((200, 500), Kind.OPEN_UNIFORM), d.standard_normal((200, 500))
    assert u.min() >= 0.0 and u.max() < 1.0 and o.min() > 0.0 and o.max() < 1.0
    for sample, dist in ((u, stats.uniform), (o, stats.uniform), (z, stats.norm)):
        assert stats.kstest(sample.ravel(), dist.cdf).pvalue > 1e-4
    t = d.standard_t(2.0, (200, 500))
    assert stats.kstest(t.ravel(), stats.t(2.0).cdf).pvalue > 1e-4
    low, high = np.array([1.0, -2.0]), np.array([3.0, 0.0])
    x = d.uniform(low, high, (200, 1000, 2))
    assert np.all((x >= low) & (x < high))
    # successive calls take successive blocks: no value is drawn twice
    assert len(np.unique(np.concatenate([u.ravel(), o.ravel()]))) == u.size + o.size


def test_neighbouring_words_give_uncorrelated_values():
    """Adjacent seeds, streams, steps and episodes: correlation of their normals at noise level."""
    base = draws(seed=5).standard_normal((4, 4000)).ravel()
    for other in (draws(seed=6), draws(stream=Stream.PROCESS_NOISE), draws(step=4)):
        assert abs(np.corrcoef(base, other.standard_normal((4, 4000)).ravel())[0, 1]) < 0.03
    rows = draws(m=2).standard_normal((2, 4000))
    assert abs(np.corrcoef(rows)[0, 1]) < 0.05


def test_a_row_depends_on_its_own_counters_only():
    """Row i of any subset of a batch draws what that episode draws alone."""
    seeds = EpisodeSeeds(9)
    seeds.seed(40)
    seeds.start(np.arange(9))
    steps = np.arange(9) * 3
    full = seeds.draws(np.arange(9), Stream.LINK_TRANSMIT, steps)
    whole = [full.standard_normal((9, 5)), full.random((9, 2, 3))]
    subset = np.array([7, 2])
    part = seeds.draws(subset, Stream.LINK_TRANSMIT, steps[subset])
    np.testing.assert_array_equal(part.standard_normal((2, 5)), whole[0][subset])
    np.testing.assert_array_equal(part.random((2, 2, 3)), whole[1][subset])
    alone = EpisodeSeeds(1)
    alone.seed(40 + 7)
    alone.start(np.arange(1))
    one = alone.draws(np.arange(1), Stream.LINK_TRANSMIT, steps[[7]])
    np.testing.assert_array_equal(one.standard_normal((1, 5))[0], whole[0][7])


def test_each_start_moves_a_slot_to_its_next_episode():
    seeds = EpisodeSeeds(3)
    seeds.seed(1)
    seeds.start(np.arange(3))
    first = seeds.draws(np.arange(3), Stream.INITIAL_SPREAD, np.zeros(3, int)).random((3, 4))
    seeds.start(np.array([1]))
    again = seeds.draws(np.arange(3), Stream.INITIAL_SPREAD, np.zeros(3, int)).random((3, 4))
    np.testing.assert_array_equal(again[[0, 2]], first[[0, 2]])
    assert not np.any(again[1] == first[1])
    np.testing.assert_array_equal(seeds.episode, [0, 1, 0])


def test_seeds_are_checked():
    seeds = EpisodeSeeds(2)
    seeds.seed([3, 2**80])  # any non-negative integer, folded to a 64-bit key
    assert seeds.seeds == [3, 2**80]
    for bad, error in ((-1, ValueError), (1.5, TypeError), (True, TypeError), ("7", TypeError), ([1], ValueError),
                       ([1, -2], ValueError)):
        with pytest.raises(error, match="seed"):
            seeds.seed(bad)
    with pytest.raises(ValueError, match="size must lead with the number of episodes"):
        draws(m=4).random((3, 2))


def test_draws_are_counted():
    seeds = EpisodeSeeds(4)
    seeds.start(np.arange(4))
    d = seeds.draws(np.arange(4), Stream.PROCESS_NOISE, np.zeros(4, int))
    d.standard_normal((4, 3))
    d.random((4, 1))
    assert seeds.drawn == 4 * (2 + 1)
    assert isinstance(d, EpisodeDraws) and d.offset == 3
