"""The node's run-time bookkeeping (maglev_sim_ros.ros.run_logic) as plain classes."""

import math
import tracemalloc

import numpy as np
import pytest

from maglev_sim_ros.ros.run_logic import LatenessStats


def test_lateness_percentile_is_within_one_bin_of_numpy():
    rng = np.random.default_rng(7)
    lat = rng.exponential(0.2e-3, 50_000)  # s: a typical realtime run, mean 0.2 ms
    stats = LatenessStats()
    for x in lat:
        stats.add(float(x))
    for q in (50.0, 99.0, 99.9):
        exact = np.percentile(lat, q, method='inverted_cdf')
        got = stats.percentile(q)
        assert exact <= got <= exact + stats.bin_width, (q, exact, got)
    assert stats.count == lat.size
    assert stats.last == lat[-1]
    assert stats.max == lat.max()


def test_lateness_beyond_the_histogram_and_early_steps():
    stats = LatenessStats(bin_width=1e-5, n_bins=10_000)  # 0.01 ms bins to 100 ms
    assert math.isnan(stats.percentile(99.0))
    for _ in range(98):
        stats.add(-1e-6)  # early: counted as 0
    stats.add(0.5)
    stats.add(0.25)  # overflow bin: the percentile there is the maximum seen
    assert stats.percentile(50.0) == 0.0
    assert stats.percentile(100.0) == 0.5
    assert stats.percentile(99.0) == 0.5
    assert stats.last == 0.25
    with pytest.raises(ValueError, match='q must be in'):
        stats.percentile(101.0)


def test_lateness_memory_does_not_grow_with_the_run():
    stats = LatenessStats()
    for _ in range(1000):
        stats.add(1e-4)
    tracemalloc.start()
    before = tracemalloc.get_traced_memory()[0]
    for _ in range(100_000):  # 100 s at 1 kHz
        stats.add(3e-4)
    grown = tracemalloc.get_traced_memory()[0] - before
    tracemalloc.stop()
    assert grown < 10_000, grown  # bytes; a list of the values would hold ~800 kB more
    assert stats.percentile(99.0) == 3e-4  # the bin's upper edge, capped at the maximum
