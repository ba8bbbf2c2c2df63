"""
The paper's studies (Figs. 7-12) from the ``study`` command line, and the sweep engine.

One ``study paper --quick --jobs 2`` run in a real process (the session fixture
``paper_quick`` of ``conftest.py``) writes every study's JSON; each figure's test reads its
study's JSON back and checks the physics it shows, the report test the ``REPORT.md`` of that
run. ``cmd_paper`` runs each study through the function its own subcommand runs; a study
subcommand on its own (``coupling`` with ``--set``) runs here too, and every subcommand's
options are parsed in ``test_study_cli.py``. The sweep engine's runners (serial, local
processes, a Dask ``LocalCluster``) must give bit-identical results.
"""

import json
import math
import os

from maglev_sim_ros.core import params
from maglev_sim_ros.core.studies import paper as paper_studies
from maglev_sim_ros.core.studies.sweep import refine, run_cases, Runner
import numpy as np
import pytest
from test_study_cli import study


def read(out, name):
    with open(os.path.join(out, f'{name}.json'), encoding='utf-8') as fh:
        doc = json.load(fh)
    assert doc['study'] == name and set(doc) == {'study', 'parameters', 'results'}
    p = doc['parameters']
    assert p['package_version'] == '0.1.0' and p['wall_time_s'] > 0
    assert set(p['scenario']) == {'name', 'vehicle', 'magnet', 'guideway', 'irregularity',
                                  'simulation', 'kpi'}
    assert os.path.getsize(os.path.join(out, f'{name}.png')) > 5000
    return doc


def paper(out, name):
    """Return the JSON ``name`` of the ``paper_quick`` run, checked as :func:`read` does."""
    doc = read(str(out), name)
    assert doc['parameters']['quick'] is True
    return doc


def run_quick(tmp_path, name, *extra):
    proc = study(name, '--out', str(tmp_path), '--quick', '--jobs', '2', *extra)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ''  # no progress bar without a terminal
    return read(str(tmp_path), name)


# ---------------------------------------------------------------------------- the figures
def test_verify_tongji(paper_quick):
    """
    Fig. 7.

    The first mid-span ahead of the vehicle rises as the vehicle crosses its span and falls back;
    moving frame and land-fixed agree, peaks and the whole history (the moving frame's time
    integration is stable without stiffness-proportional damping).
    """
    doc = paper(paper_quick, 'verify')
    res = doc['results']
    assert doc['parameters']['scenario']['name'] == 'tongji_test_line'
    assert doc['parameters']['dt_s'] == 0.036
    fem = np.array(res['midspan_disp_fem_m'])
    assert abs(fem[0]) < 0.1 * res['peak_fem_m']  # the vehicle starts before the span
    # static deflection scale of the span under the vehicle's share: a few tenths of a mm
    assert 0.2e-3 < res['peak_fem_m'] < 0.8e-3
    assert res['peak_mem_m'] == pytest.approx(res['peak_fem_m'], rel=0.01)
    assert res['rel_err'] < 0.02  # max history difference / land-fixed peak
    assert set(res) >= {'time_s', 'midspan_disp_mem_m', 'midspan_disp_fem_m', 'peak_mem_m',
                        'peak_fem_m', 'rel_err'}


def test_speed_sweep_peaks_near_vc1_with_refinement(paper_quick):
    """
    Fig. 8.

    The peak lies within 5 km/h of V_c1 = omega_t1 L / 2 pi = 127 km/h, found by refining a 50 km/h
    grid (which does not contain 127); a minimum above it.
    """
    res = paper(paper_quick, 'speed-sweep')['results']
    assert res['critical_speed_kmh'] == pytest.approx(126.8, abs=0.2)
    assert abs(res['peak_speed_kmh'] - res['critical_speed_kmh']) <= 5.0
    assert res['peak_speed_kmh'] not in (100.0, 150.0)  # the refinement found it
    assert res['minimum_speed_kmh'] > res['peak_speed_kmh'] + 50
    assert res['peak_accel_m_s2'] > 1.8 * res['minimum_accel_m_s2']
    assert max(res['max_car_body_accel_m_s2']) < 0.6
    assert res['speed_kmh'] == sorted(res['speed_kmh'])


def test_suspension_s_curves(paper_quick):
    """
    Fig. 9.

    S-shaped, rising with stiffness: flat at 1e2-1e4 N/m near 0.01 m/s², the secondary suspension's
    upper level several times the primary's.
    """
    res = paper(paper_quick, 'suspension')['results']
    for name in ('k_p', 'k_s'):
        acc = res[f'max_accel_vs_{name}_m_s2']
        assert acc[0] == pytest.approx(0.01, rel=0.2) and acc[-1] > 2.5 * acc[0]
        assert abs(acc[1] / acc[0] - 1) < 0.02  # the lower plateau
        assert all(b > 0.97 * a for a, b in zip(acc, acc[1:]))  # no dip along the way
    assert res['max_accel_vs_k_s_m_s2'][-1] > 4 * res['max_accel_vs_k_p_m_s2'][-1]


def test_coupling_curve_falls_with_k_c(paper_quick):
    """
    Fig. 10.

    Acceleration and mid-span displacement fall as k_c grows; about 24 % and 50 % lower for k_c >=
    1e11 than at 1e7 (paper: about 30 % and 50 %).
    """
    res = paper(paper_quick, 'coupling')['results']
    acc, mid = res['max_car_body_accel_m_s2'], res['max_midspan_disp_m']
    assert all(b <= a * 1.001 for a, b in zip(acc, acc[1:]))
    assert all(b <= a * 1.001 for a, b in zip(mid, mid[1:]))
    assert 0.18 < res['reduction_accel'] < 0.35
    assert 0.40 < res['reduction_midspan'] < 0.60


def test_wavelength_resonance_moves_with_speed(paper_quick):
    """
    Fig. 11.

    The resonant wavelength is 2 pi V / omega_t1 (within 2 m) at each speed, so it moves with
    speed; there the peak is about twice the smooth guideway's.
    """
    res = paper(paper_quick, 'wavelength')['results']
    omega = res['omega_t1_rad_s']
    found = {}
    for v in res['speeds_kmh']:
        e = res[f'{v:g}']
        assert e['predicted_wavelength_m'] == pytest.approx(2 * math.pi * v / 3.6 / omega)
        assert abs(e['resonant_wavelength_m'] - e['predicted_wavelength_m']) <= 2.0
        assert 1.7 < e['ratio_to_smooth'] < 2.4
        found[v] = e['resonant_wavelength_m']
    assert found[400.0] / found[300.0] == pytest.approx(400 / 300, rel=0.05)


def test_amplitude_linear(paper_quick):
    """
    Fig. 12: the peak acceleration is linear in A_z within 2 %.

    lambda_z = 50 m gives the largest and the steepest line; where it crosses 0.6 m/s² is
    reported.
    """
    res = paper(paper_quick, 'amplitude')['results']
    slopes = {}
    for lam in res['wavelengths_m']:
        e = res[f'{lam:g}']
        assert e['linearity_error'] < 0.02
        assert all(err is None for err in e['errors'])
        slopes[lam] = e['slope_m_s2_per_m']
    assert max(slopes, key=slopes.get) == 50.0
    e50 = res['50']
    # the line: a0 is the smooth guideway's few hundredths, a1 about 0.2 m/s² per mm
    assert 0.0 <= e50['intercept_m_s2'] < 0.04 and 100 < e50['slope_m_s2_per_m'] < 300
    assert e50['amplitude_at_limit_m'] == pytest.approx(
        (0.6 - e50['intercept_m_s2']) / e50['slope_m_s2_per_m'])


def test_paper_quick_writes_the_report(paper_quick):
    """
    ``study paper --quick``: every study's JSON and plot, then ``REPORT.md`` with each finding.

    The run of the ``paper_quick`` fixture (exit 0, nothing on standard error).
    """
    names = ('eigen', 'moving-force', 'compare', 'verify', 'speed-sweep', 'suspension',
             'coupling', 'wavelength', 'amplitude', 'window', 'explain')
    for name in names:
        read(str(paper_quick), name)
    text = (paper_quick / 'REPORT.md').read_text()
    for finding in ('omega_t1', 'V_c1', 'Fig. 8: minimum', '0.6 m/s² away', 'Fig. 9a',
                    'Fig. 9b', 'Fig. 10a', 'Fig. 10b', 'resonant wavelength at 300',
                    'against the smooth guideway', 'linear in A_z', 'A_z < 2 mm', 'Tongji'):
        assert finding in text, finding
    assert text.count('![') == 11
    doc = json.loads((paper_quick / 'paper.json').read_text())
    assert doc['parameters']['runner'] == {'runner': 'processes', 'jobs': 2}
    meta = doc['results']
    assert set(meta['walls_s']) == set(names)
    # the wall time is reported (a figure for the README), not held to a bound: speed is
    # measured by benchmarks, and this machine's load varies four-fold
    assert meta['total_s'] > 0 and len(meta['load_average']) == 2


# ---------------------------------------------------------------------------- --set
@pytest.mark.parametrize('setting, words', [
    ('guideway.k_x=1', 'unknown parameter guideway.k_x'),
    ('nothing=1', "unknown parameter 'nothing'"),
    ('guideway.k_c=stiff', 'GuidewayParams.k_c: must be a number'),
    ('vehicle.k_p=-1', 'VehicleParams.k_p: must be > 0'),
    ('guideway.k_c', 'expected NAME=VALUE'),
])
def test_bad_set_exits_2_with_one_line(tmp_path, setting, words):
    proc = study('coupling', '--out', str(tmp_path), '--quick', '--set', setting)
    assert proc.returncode == 2
    assert words in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


def test_set_changes_the_scenario(tmp_path, paper_quick):
    """
    --set reaches the scenario every case starts from and is recorded with it.

    The coupling study as its own subcommand, at 500 km/h with dt = 2 ms (the quick speed
    sweep's step, which the moving frame takes up to 540 km/h): a run a third as long as at
    300 km/h and 1 ms. Every case ran, and each peak differs from that of the 300 km/h run of
    ``paper_quick``.
    """
    doc = run_quick(tmp_path, 'coupling', '--set', 'simulation.speed=138.9',
                    '--set', 'simulation.dt=0.002', '--set', 'irregularity.run_in=10')
    p = doc['parameters']
    assert (p['scenario']['simulation']['speed'], p['scenario']['simulation']['dt']) == (
        138.9, 0.002)
    assert p['set'] == {'simulation.speed': 138.9, 'simulation.dt': 0.002,
                        'irregularity.run_in': 10}
    assert p['speed_kmh'] == pytest.approx(500.04)
    res = doc['results']
    ref = paper(paper_quick, 'coupling')['results']
    assert res['k_c_N_m_rad'] == ref['k_c_N_m_rad']
    assert all(e is None for e in res['errors'])
    for name in ('max_car_body_accel_m_s2', 'max_midspan_disp_m'):
        assert all(a != b for a, b in zip(res[name], ref[name]))


# ---------------------------------------------------------------------------- sweep engine
def _cases():
    sc = params.load_scenario('transrapid_shanghai')
    return [paper_studies.window_case(sc.with_values(**{
        'simulation.speed': v / 3.6, 'irregularity.kind': 'sine', 'irregularity.A_z': 1e-3,
        'irregularity.lambda_z': lam}), 0.5, 1.0) for v, lam in
        ((300, 25.0), (400, 50.0), (350, 5.0), (500, 60.0))]


def test_dask_and_processes_bit_identical_to_serial():
    """
    The same cases serially, on processes and on Dask: the same results.

    The same cases on one core, on two local processes and on a Dask LocalCluster of two
    worker processes: the same results, bit for bit, in case order.
    """
    from distributed import LocalCluster
    cases = _cases()
    serial = run_cases(paper_studies.peak_of_case, cases, Runner(jobs=1))
    assert all(r['error'] is None for r in serial)
    assert len({r['max_car_body_accel_m_s2'] for r in serial}) == len(cases)
    pool = run_cases(paper_studies.peak_of_case, cases, Runner(jobs=2))
    env = dict(os.environ)
    try:
        with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                          dashboard_address=None) as cluster:
            dask = run_cases(paper_studies.peak_of_case, cases,
                             Runner(scheduler=cluster.scheduler_address))
    finally:
        # LocalCluster puts its workers' environment into this process's and leaves it there
        # (MALLOC_TRIM_THRESHOLD_=65536, *_NUM_THREADS=1): every process the suite started
        # afterwards inherited it, and glibc's 64 KiB trim threshold made `study energy`
        # 1.6 times slower (system time 0.2 -> 2.7 s of 5 s, paired runs).
        os.environ.clear()
        os.environ.update(env)
    assert pool == serial  # dicts of floats: == is bit-for-bit equality
    assert dask == serial


def test_unreachable_scheduler_is_a_clear_error(tmp_path):
    proc = study('coupling', '--out', str(tmp_path), '--quick', '--scheduler',
                 'tcp://127.0.0.1:9')
    assert proc.returncode == 2
    assert 'tcp://127.0.0.1:9' in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


def test_a_failed_case_is_data():
    sc = params.load_scenario('transrapid_shanghai').with_values(**{
        'irregularity.kind': 'sine', 'irregularity.A_z': 3.5e-3, 'irregularity.lambda_z': 25.0,
        'magnet.i_max': 25.1})
    (r,) = run_cases(paper_studies.peak_of_case, [paper_studies.window_case(sc, 0.1, 0.1)])
    assert r['max_car_body_accel_m_s2'] is None
    assert r['error'].startswith('StaticEquilibriumError: static equilibrium: magnet 8')


def test_refine_locates_an_extremum_off_the_grid():
    """
    Bisection rounds around the sampled maximum of a smooth curve.

    4 rounds on a 25-wide grid find the peak to 25 / 2**4.
    """
    calls = []

    def evaluate(points):
        calls.append(len(points))
        return [-(x - 127.3) ** 2 for _, x in points]

    def pick(xs, ys):
        return int(np.argmax(ys))

    done = refine(evaluate, {'v': list(np.arange(100.0, 601.0, 25.0))}, {'v': [pick]},
                  lambda y: y, rounds=4)
    xs = sorted(done['v'])
    best = max(xs, key=lambda x: done['v'][x])
    assert abs(best - 127.3) <= 25 / 2 ** 4
    assert calls[0] == 21 and all(n <= 2 for n in calls[1:]) and len(calls) == 5


def test_explain_runs_the_candidate_causes_and_the_report_gives_each_a_verdict(paper_quick):
    """
    ``study explain --quick`` (part of ``study paper``): the runs behind the open differences.

    What holds even in the quick windows (2 + 4 spans): the car body's ends see the pitch
    too, several times the centre's level on the smooth guideway (so they cannot be Fig. 9's
    0.01 m/s² plateau) and a lower Fig. 12 limit; magnets in one phase add more of the
    resonant sine than magnets spread over 21.7 m; a profile whose second harmonic is at the
    resonant wavelength peaks there, a sine at half of it (Eq. 13's n = 2) does not stand out.
    """
    from maglev_sim_ros.core.studies.explain import InPhaseIrregularity
    from maglev_sim_ros.core.guideway.irregularity import SineIrregularity
    doc = paper(paper_quick, 'explain')
    res, d = doc['results'], doc['results']['derived']
    assert all(r['error'] is None for g, rs in res.items() if g != 'derived'
               for r in rs.values())
    low = d['plateaus']['10000']
    assert low['ends'] > 2.5 * low['centre'] and 0.008 < low['centre'] < 0.013
    assert d['limit_ends_m'] < 0.6 * d['limit_centre_m']
    assert d['ratio_in_phase']['300'] > d['ratio_centre']['300'] + 0.1
    h = d['harmonics_ratio']
    two = [v for n, v in h.items() if n.startswith('two')]
    assert two[1] > max(two[0], two[2])
    sines = [v for n, v in h.items() if n.startswith('sine')]
    assert sines[1] < 1.2 * max(sines[0], sines[2])
    assert set(d['minimum_kmh']) == {'as it is', 'span at 9.3 Hz', 'dt = 0.25 m / V',
                                     'Rayleigh in rad/s'}
    # every end point is one of the ends' peaks
    for r in res['ends'].values():
        assert r['ends_m_s2'] == max(r['end_points_m_s2'].values())
    # the in-phase profile: every magnet at the centre's value
    base, offsets = SineIrregularity(1e-3, 50.0), np.array([10.85, 3.1, -3.1, -10.85])
    z = InPhaseIrregularity(base, offsets).z(100.0 + offsets)
    assert np.all(z == base.z(np.array([100.0]))[0])
    text = (paper_quick / 'REPORT.md').read_text()
    table = text[text.index('## Open differences'):text.index('## Figures')]
    rows = [r for r in table.splitlines() if r.startswith('| ') and 'candidate' not in r]
    assert len(rows) == 6
    for r in rows:
        verdict = r.rstrip(' |').rsplit('|', 1)[1].strip()
        assert verdict.split(':')[0] in ('confirmed', 'refuted', 'not diagnostic') or \
            verdict.startswith('confirmed for'), r
    for finding in ('Eq. 13 for n >= 2', 'slopes of the 1, 5 and 25 m', 'V_c1 peak against',
                    'k_p S-curve rises'):
        assert finding in text, finding
