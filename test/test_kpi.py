"""A run's key figures (core/metrics/kpi.py) on histories whose answers are known."""

from maglev_sim_ros.core.metrics import comfort
from maglev_sim_ros.core.metrics.kpi import run_kpis
import numpy as np
import pytest

DT = 1e-3


def assert_kpis_equal(got, expect, rel=1e-9):
    """
    Assert that two dicts of key figures (``run_kpis``'s) are the same figures.

    Counts, flags and keys exactly; floats to ``rel`` (the comfort indices of the same
    samples by the same functions, the extremes of the same values: round-off at most).
    """
    def same(a, b, where):
        if isinstance(b, dict):
            assert isinstance(a, dict) and set(a) == set(b), (where, a, b)
            for key in b:
                same(a[key], b[key], f'{where}.{key}')
        elif isinstance(b, list):
            assert isinstance(a, list) and len(a) == len(b), (where, a, b)
            for j, (x, y) in enumerate(zip(a, b)):
                same(x, y, f'{where}[{j}]')
        elif isinstance(b, float):
            assert a == pytest.approx(b, rel=rel, abs=1e-15), (where, a, b)
        else:
            assert a == b and type(a) is type(b), (where, a, b)
    same(got, expect, 'kpis')


def _run(n=2000, magnets=16, sections=2):
    gap = np.full((n, magnets), 0.010)
    current = np.full((n, magnets), 25.0)
    t = np.arange(n) * DT
    acc = np.column_stack([0.1 * np.sin(2 * np.pi * 2.0 * t),
                           0.3 * np.sin(2 * np.pi * 5.0 * t)][:sections])
    return gap, current, acc


def test_the_gap_margin_counts_the_time_any_magnet_is_below_it():
    gap, current, acc = _run()
    gap[100:105, 3] = 0.0025  # 5 samples of magnet 4 below 3 mm
    gap[100:110, 9] = 0.0029  # 10 of magnet 10, overlapping: 10 samples in all
    k = run_kpis(DT, gap, current, acc)
    assert k['time_below_gap_margin_s'] == pytest.approx(10 * DT)
    assert k['min_gap_m'] == 0.0025 and k['contact'] is False
    assert run_kpis(DT, gap, current, acc, gap_margin=0.0028)['time_below_gap_margin_s'] \
        == pytest.approx(5 * DT)
    gap[500, 0] = 0.0
    assert run_kpis(DT, gap, current, acc)['contact'] is True


def test_currents_at_their_limits_are_counted():
    gap, current, acc = _run()
    current[10:20, 0] = 100.0
    current[30:33, 5] = 0.0
    k = run_kpis(DT, gap, current, acc, i_min=0.0, i_max=100.0)
    assert k['currents_at_limit'] == 13 and k['max_current_a'] == 100.0
    assert run_kpis(DT, gap, current, acc)['currents_at_limit'] == 0  # no limits given


def test_every_section_gets_its_peak_and_its_comfort_indices():
    gap, current, acc = _run()
    k = run_kpis(DT, gap, current, acc)
    assert len(k['sections']) == 2
    assert k['peak_car_body_accel_m_s2'] == pytest.approx(0.3, rel=1e-6)
    assert k['comfort_limit_exceeded'] is False
    for j, sec in enumerate(k['sections']):
        assert sec['peak_accel_m_s2'] == pytest.approx(np.max(np.abs(acc[:, j])))
        expect = comfort.ride_comfort(acc[:, j], DT)
        assert {key: sec[key] for key in expect} == expect
    assert run_kpis(DT, gap, current, 0.7 * acc / 0.3)['comfort_limit_exceeded'] is True


@pytest.mark.parametrize('change, words', [
    (lambda g, c, a: (g, c[:-1], a), 'current'), (lambda g, c, a: (g, c, a[:-1]), 'section'),
    (lambda g, c, a: (g[None], c, a), 'gap'),
])
def test_histories_of_other_lengths_are_refused(change, words):
    with pytest.raises(ValueError, match=words):
        run_kpis(DT, *change(*_run()))
