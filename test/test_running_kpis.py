"""
The running key figures (core/metrics/running.py) against run_kpis of the same samples.

On a real core run of a two-section train, sample by sample as the ``sim`` node feeds them:
the figures equal :func:`run_kpis`'s (comfort too while the history holds the whole run;
of the trailing samples once it no longer does), at any point of the run. On histories
whose answers are known, each term on its own: the time below the margin counted once
however many magnets are below it, the currents at either limit, every section's peak of
``|acceleration|``, contact, and a reset.
"""

from maglev_sim_ros.core.metrics import comfort
from maglev_sim_ros.core.metrics.kpi import run_kpis
from maglev_sim_ros.core.metrics.running import fast_length, history_samples, MAX_HISTORY
from maglev_sim_ros.core.params import load_scenario
from maglev_sim_ros.core.simulation import make_stepper, running_kpis, scenario_kpis
from maglev_sim_ros.core.step.outputs import StepOutputs
import numpy as np
import pytest
from test_kpi import assert_kpis_equal

DT = 1e-3
TRAIN = load_scenario('transrapid_shanghai').with_values(**{'vehicle.sections': 2})


@pytest.fixture(scope='module')
def train_run():
    """Return a 0.6 s run of the two-section train: every sample's outputs (copies)."""
    stepper = make_stepper(TRAIN)
    samples = [stepper.out.as_dict()]  # the initial state, as the node's first sample
    for _ in range(600):
        stepper.step()
        samples.append(stepper.out.as_dict())
    return samples


def _outputs(sample, layout):
    """Return a StepOutputs holding ``sample`` (``as_dict``'s values)."""
    out = StepOutputs(layout.n_magnets, layout.n_sections)
    for name in StepOutputs.PER_MAGNET + StepOutputs.PER_SECTION:
        getattr(out, name)[:] = sample[name]
    return out


def _histories(samples):
    return tuple(np.array([s[k] for s in samples])
                 for k in ('gap', 'current', 'section_acceleration'))


def test_a_real_runs_figures_are_run_kpis_at_every_point_of_the_run(train_run):
    lay = TRAIN.vehicle.layout
    tracker = running_kpis(TRAIN)
    out = StepOutputs(lay.n_magnets, lay.n_sections)  # one object, overwritten: as a stepper's
    for k, sample in enumerate(train_run):
        for name in StepOutputs.PER_MAGNET + StepOutputs.PER_SECTION:
            getattr(out, name)[:] = sample[name]
        tracker.add(out)
        if k + 1 in (1, 2, 300, 511, 512, 513):  # inside, at and after a block's end
            expect = scenario_kpis(TRAIN, DT, *_histories(train_run[:k + 1]))
            assert_kpis_equal(tracker.result(), expect)
    got, expect = tracker.result(), scenario_kpis(TRAIN, DT, *_histories(train_run))
    assert got['samples'] == expect['samples'] == 601
    assert_kpis_equal(got, expect)
    assert got['contact'] is False and got['currents_at_limit'] == 0
    assert [s['peak_accel_m_s2'] for s in got['sections']] == [
        s['peak_accel_m_s2'] for s in expect['sections']]
    assert got['sections'][0]['peak_accel_m_s2'] != got['sections'][1]['peak_accel_m_s2']
    assert all(s['a_w_m_s2'] > 0 and s['duration_s'] == pytest.approx(0.601)
               for s in got['sections'])
    assert tracker.result() is got  # evaluated once for the same samples


@pytest.mark.parametrize('block', [512, 48, 7])
def test_a_history_shorter_than_the_run_gives_the_comfort_of_its_trailing_samples(
        train_run, block):
    from maglev_sim_ros.core.metrics.running import RunningKpis
    lay, mag, kp = TRAIN.vehicle.layout, TRAIN.magnet, TRAIN.kpi
    tracker = RunningKpis(DT, StepOutputs.PER_MAGNET, lay.n_magnets, StepOutputs.PER_SECTION,
                          lay.n_sections, 200, kp.gap_margin, mag.h_contact, mag.i_min,
                          mag.i_max, kp.comfort_limit, block=block)
    gap, current, acc = _histories(train_run)
    for k, sample in enumerate(train_run):
        tracker.add(_outputs(sample, lay))
        if k % 97 == 0:  # the ring, wrapped or not, holds the trailing samples
            np.testing.assert_array_equal(tracker.comfort_history(), acc[max(0, k - 199):k + 1])
    got, whole = tracker.result(), scenario_kpis(TRAIN, DT, gap, current, acc)
    # everything but the comfort indices is still the whole run's
    assert {k: v for k, v in got.items() if k != 'sections'} == {
        k: v for k, v in whole.items() if k != 'sections'}
    np.testing.assert_array_equal(tracker.comfort_history(), acc[-200:])
    np.testing.assert_array_equal(tracker.comfort_history(30), acc[-30:])
    for j, section in enumerate(got['sections']):
        assert section['peak_accel_m_s2'] == whole['sections'][j]['peak_accel_m_s2']
        expect = comfort.ride_comfort(acc[-200:, j], DT)
        assert {k: section[k] for k in expect} == pytest.approx(expect, rel=1e-12)
        assert section['a_w_m_s2'] != pytest.approx(whole['sections'][j]['a_w_m_s2'])


def _known(sections=3, n=40):
    """Histories of ``n`` samples whose figures are known: 10 mm, 25 A, small accelerations."""
    lay = load_scenario('transrapid_shanghai').with_values(
        **{'vehicle.sections': sections}).vehicle.layout
    gap = np.full((n, lay.n_magnets), 0.010)
    current = np.full((n, lay.n_magnets), 25.0)
    acc = np.tile(0.01 * np.arange(1, sections + 1), (n, 1))
    return lay, gap, current, acc


def _tracked(lay, gap, current, acc, block=4, **judge):
    from maglev_sim_ros.core.metrics.running import RunningKpis
    tracker = RunningKpis(DT, StepOutputs.PER_MAGNET, lay.n_magnets, StepOutputs.PER_SECTION,
                          lay.n_sections, 64, block=block, **judge)
    out = StepOutputs(lay.n_magnets, lay.n_sections)
    for g, c, a in zip(gap, current, acc):
        out.gap[:], out.current[:], out.section_acceleration[:] = g, c, a
        tracker.add(out)
    return tracker


def test_each_figure_counts_what_it_says_with_its_sign():
    lay, gap, current, acc = _known()
    gap[3:8, 1] = 0.0025  # 5 samples of one magnet below 3 mm, across blocks of 4
    gap[5:10, -1] = 0.0029  # 5 of another, overlapping: samples 3-9 below, 7 in all
    gap[20, 2] = 0.003  # at the margin is not below it
    current[10:14, 0] = 100.0  # at i_max: 4
    current[12:15, 3] = 0.0  # at i_min: 3 (one sample with both)
    current[30, 4] = 99.999  # below i_max: none
    acc[17, 1] = -0.5  # section 2's peak is of |acceleration|: a negative one
    acc[25, 0] = 0.2
    judge = {'i_min': 0.0, 'i_max': 100.0}
    k = _tracked(lay, gap, current, acc, **judge).figures()
    assert k['time_below_gap_margin_s'] == pytest.approx(7 * DT, rel=1e-12)
    assert k['min_gap_m'] == 0.0025 and k['contact'] is False
    assert k['currents_at_limit'] == 7 and k['max_current_a'] == 100.0
    assert [s['peak_accel_m_s2'] for s in k['sections']] == [0.2, 0.5, 0.03]
    assert k['peak_car_body_accel_m_s2'] == 0.5 and k['comfort_limit_exceeded'] is False
    assert_kpis_equal(_tracked(lay, gap, current, acc, **judge).result(),
                      run_kpis(DT, gap, current, acc, **judge))
    # a limit not given counts nothing; the margin and the comfort limit are the judge's
    assert _tracked(lay, gap, current, acc, i_max=100.0).figures()['currents_at_limit'] == 4
    assert _tracked(lay, gap, current, acc).figures()['currents_at_limit'] == 0
    assert _tracked(lay, gap, current, acc, gap_margin=0.0028).figures()[
        'time_below_gap_margin_s'] == pytest.approx(5 * DT, rel=1e-12)
    assert _tracked(lay, gap, current, acc, comfort_limit=0.45).figures()[
        'comfort_limit_exceeded'] is True


def test_contact_a_reset_and_a_single_section():
    lay, gap, current, acc = _known(sections=1)
    gap[6, 0] = 0.0
    tracker = _tracked(lay, gap, current, acc)
    assert tracker.figures()['contact'] is True  # a gap at the contact gap
    lay, gap, current, acc = _known(sections=1)
    gap[:, 0] = 0.001
    tracker = _tracked(lay, gap, current, acc, block=7)
    assert tracker.figures()['contact'] is False and tracker.result()['contact'] is False
    tracker.mark_contact()  # a step that closed a gap is a fault, never a sample
    assert tracker.figures()['contact'] is True and tracker.result()['contact'] is True
    assert tracker.figures()['time_below_gap_margin_s'] == pytest.approx(40 * DT)
    tracker.reset()  # forgets every sample, and the contact
    with pytest.raises(ValueError, match='no samples'):
        tracker.figures()
    out = StepOutputs(lay.n_magnets, lay.n_sections)
    out.gap[:], out.current[:] = 0.01, 25.0
    tracker.add(out)
    k = tracker.result()
    assert k['samples'] == 1 and k['contact'] is False and k['time_below_gap_margin_s'] == 0
    assert k['sections'] == [{'peak_accel_m_s2': 0.0}]  # one sample: no comfort indices
    assert len(tracker.comfort_history()) == 1


def test_the_comfort_history_is_bounded_and_its_fast_lengths_are_smooth():
    assert history_samples(300.0, 1e-3) == 300_000
    assert history_samples(1e-6, 1e-3) == 2
    assert history_samples(300.0, 1e-5) == MAX_HISTORY
    with pytest.raises(ValueError):
        history_samples(0.0, 1e-3)

    def smooth(v):
        for p in (2, 3, 5, 7):
            while v % p == 0:
                v //= p
        return v == 1

    for n in list(range(1, 300)) + [9973, 10_000, 10_001, 599_999]:
        m = fast_length(n)
        assert m <= n and smooth(m), (n, m)
        if n < 300:  # the largest such count: none between it and n
            assert not any(smooth(v) for v in range(m + 1, n + 1)), n
    assert fast_length(9973) == 9800 and fast_length(10_000) == 10_000
