"""
Ride comfort (core/metrics/comfort.py) against the standard's table and formulas by hand.

ISO 2631-1:1997 Table 3 lists W_k's weighting factors at the one-third-octave centres (x
1000 below); the filter of Annex A must meet them within 0.5 dB. Sperling's Wz of a pure
sine is worked out by hand below.
"""

import math

from maglev_sim_ros.core.metrics import comfort
import numpy as np
import pytest

#: one-third-octave centre (Hz, nominal) -> W_k factor x 1000, ISO 2631-1:1997 Table 3
TABLE_3_WK = {0.5: 418, 0.63: 459, 0.8: 477, 1.0: 482, 1.25: 484, 1.6: 494, 2.0: 531,
              2.5: 631, 3.15: 804, 4.0: 967, 5.0: 1039, 6.3: 1054, 8.0: 1036, 10.0: 988,
              12.5: 902, 16.0: 768, 20.0: 636, 25.0: 513, 31.5: 405, 40.0: 314, 50.0: 246,
              63.0: 186, 80.0: 132}


def test_wk_meets_the_standards_table_within_half_a_decibel():
    nominal = np.array(list(TABLE_3_WK))
    exact = 10.0 ** (np.round(10 * np.log10(nominal)) / 10)  # the bands' exact centres
    factors = np.array(list(TABLE_3_WK.values())) / 1000.0
    db = 20 * np.log10(np.abs(comfort.wk_response(exact)) / factors)
    assert np.max(np.abs(db)) < 0.5, dict(zip(nominal, db.round(3)))
    assert np.max(np.abs(db)) < 0.15  # measured 0.12 dB (80 Hz)
    # and it is a filter: no gain at DC (the 0.4 Hz high-pass), none far above 100 Hz
    assert abs(comfort.wk_response(0.0)) == 0.0 and abs(comfort.wk_response(1000.0)) < 0.01


def _sine(amplitude, f, dt=1e-3, seconds=10.0):
    t = np.arange(int(round(seconds / dt))) * dt
    return amplitude * np.sin(2 * np.pi * f * t)


@pytest.mark.parametrize('f', [1.0, 5.0, 12.5])
def test_a_sines_weighted_rms_is_its_rms_times_the_weighting(f):
    a = _sine(0.3, f)  # m/s^2, a whole number of periods in 10 s
    aw = comfort.weighted_acceleration(a, 1e-3)
    expect = 0.3 / math.sqrt(2) * abs(comfort.wk_response(f))
    assert np.sqrt(np.mean(aw ** 2)) == pytest.approx(expect, rel=1e-9)
    k = comfort.ride_comfort(a, 1e-3)
    assert k['a_w_m_s2'] == pytest.approx(expect, rel=1e-9)
    # stationary: the 1 s running r.m.s. is the r.m.s. once a whole second is in it
    assert k['mtvv_m_s2'] == pytest.approx(expect, rel=2e-3)


def test_a_burst_has_an_mtvv_above_its_weighted_rms():
    a = _sine(0.3, 5.0)
    a[:8000] = 0.0  # 2 s of vibration at the end of 10 s
    k = comfort.ride_comfort(a, 1e-3)
    burst = 0.3 / math.sqrt(2) * abs(comfort.wk_response(5.0))
    assert k['mtvv_m_s2'] == pytest.approx(burst, rel=0.01)
    assert k['a_w_m_s2'] == pytest.approx(burst * math.sqrt(0.2), rel=0.01)


@pytest.mark.parametrize('n, tau', [(2500, 1.0), (700, 1.0), (2500, 0.005), (50, 0.0004)])
def test_the_running_rms_is_over_the_tau_seconds_up_to_each_sample(n, tau):
    """
    By its definition, sample by sample: zero before the history, one sample at least.

    To the round-off of the running sum's differences (about n eps of the sum of squares).
    """
    x = np.random.default_rng(7).standard_normal(n)
    width = max(1, round(tau / 1e-3))
    direct = [math.sqrt(sum(v * v for v in x[max(0, k + 1 - width):k + 1]) / width)
              for k in range(n)]
    assert comfort.running_rms(x, 1e-3, tau) == pytest.approx(direct, rel=1e-9, abs=1e-9)
    # the weighting of a history of a length seen before is the same as at first
    once = comfort.weighted_acceleration(x, 1e-3)
    assert np.array_equal(comfort.weighted_acceleration(x, 1e-3), once)


def test_sperling_wz_of_a_pure_sine_by_hand():
    # A = 0.5 m/s^2 = 50 cm/s^2 at f = 2 Hz:
    # F(2) = 0.588 sqrt((1.911*4 + (0.25*4)^2) / ((1 - 0.277*4)^2 + (1.563*2 - 0.0368*8)^2))
    #      = 0.588 sqrt(8.644 / (0.011664 + 8.017959)) = 0.588 sqrt(1.076514) = 0.610080
    # Wz   = 0.896 (50^3 * 0.610080 / 2)^(1/10) = 0.896 * 38130.0^0.1 = 0.896 * 2.871618
    assert comfort.sperling_weighting(2.0) == pytest.approx(0.610080, rel=1e-5)
    wz = comfort.sperling_wz(_sine(0.5, 2.0), 1e-3)
    assert wz == pytest.approx(0.896 * 2.871618, rel=1e-5)  # 2.5730
    # two components add as the 10th root of the sum of 10th powers
    w1, w2 = (comfort.sperling_wz(_sine(amp, f), 1e-3) for amp, f in ((0.5, 2.0), (0.2, 6.0)))
    both = comfort.sperling_wz(_sine(0.5, 2.0) + _sine(0.2, 6.0), 1e-3)
    assert both == pytest.approx((w1 ** 10 + w2 ** 10) ** 0.1, rel=1e-9)
    assert comfort.sperling_wz(np.zeros(1000), 1e-3) == 0.0


@pytest.mark.parametrize('a, dt, words', [
    (np.zeros((3, 3)), 1e-3, 'one row'), (np.array([0.0, np.nan, 1.0]), 1e-3, 'finite'),
    (np.zeros(10), 0.0, 'dt'), (np.zeros(1), 1e-3, 'at least 2'),
])
def test_bad_histories_are_refused(a, dt, words):
    with pytest.raises(ValueError, match=words):
        comfort.ride_comfort(a, dt)
