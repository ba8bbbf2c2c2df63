"""The node's run-time bookkeeping (maglev_sim_ros.ros.run_logic) as plain classes."""

import math
import tracemalloc

import numpy as np
import pytest

from maglev_sim_ros.ros.run_logic import (CommandPolicy, LatenessStats, RunStats,
                                          SpeedRamp)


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


class FakeClock:
    """Seconds that pass only when the test says so."""

    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def test_speed_ramp_reaches_the_target_at_the_acceleration_limit():
    ramp = SpeedRamp(80.0)
    v, dt, a = 83.0, 0.001, 2.0
    speeds = []
    while (nxt := ramp.next_speed(v, a, dt)) is not None:
        speeds.append(nxt)
        v = nxt
    # 3 m/s at 2 m/s^2: 1.5 s of 1 ms steps (one more for the rounding of the last one)
    assert speeds[-1] == 80.0 and 1500 <= len(speeds) <= 1501
    assert np.allclose(np.diff([83.0] + speeds)[:1499], -a * dt, rtol=0, atol=1e-9)
    assert np.all(np.diff([83.0] + speeds) < 0)
    assert ramp.next_speed(80.0, a, dt) is None
    ramp.target = 80.0005  # within one increment: straight to the target
    assert ramp.next_speed(80.0, a, dt) == 80.0005


def test_command_policy_holds_a_fresh_command_then_applies_the_timeout_policy():
    clock = FakeClock()
    pol = CommandPolicy(clock)
    present = lambda: 'present currents'  # noqa: E731
    clock.t += 0.05
    assert pol.currents(0.1, 'internal', present) == (None, False)  # built-in law at start
    clock.t += 0.06  # 0.11 s without any command: timed out once
    assert pol.currents(0.1, 'hold', present) == ('present currents', True)
    assert pol.currents(0.1, 'hold', present) == ('present currents', False)
    assert pol.timed_out
    pol.accept('A')
    clock.t += 0.1  # exactly the timeout: still fresh
    assert pol.currents(0.1, 'internal', present) == ('A', False) and not pol.timed_out
    clock.t += 0.001
    assert pol.currents(0.1, 'internal', present) == (None, True)
    assert pol.currents(0.1, 'hold', present) == ('A', False)  # the last command held
    pol.restart()  # reset: as at the start, the last currents kept for hold
    assert pol.currents(0.1, 'stop', present) == (None, False) and not pol.timed_out
    clock.t += 0.2
    assert pol.currents(0.1, 'stop', present) == (None, True)
    assert pol.answered() == clock.t and not pol.timed_out


def test_run_stats_keep_the_peaks_and_a_digest_of_every_output():
    from types import SimpleNamespace
    steps = [SimpleNamespace(car_body_acceleration=a, gap=np.array(g), per_magnet=np.array(p))
             for a, g, p in ((0.1, [0.010, 0.011], [1.0, 2.0]),
                             (-0.4, [0.0095, 0.0102], [1.5, 2.5]),
                             (0.2, [0.0101, 0.0121], [1.0, 2.0]))]
    stats = RunStats()
    for out in steps:
        stats.track(out)
    assert stats.peak_acc == 0.4  # the largest magnitude, either sign
    assert (stats.min_gap, stats.max_gap) == (0.0095, 0.0121)
    again = RunStats()
    for out in steps:
        again.track(out, gmax=float(out.gap.max()))
    assert again.digest == stats.digest and len(stats.digest) == 16
    steps[1].per_magnet[0] = np.nextafter(1.5, 2.0)  # one bit of one output differs
    other = RunStats()
    for out in steps:
        other.track(out)
    assert other.digest != stats.digest
