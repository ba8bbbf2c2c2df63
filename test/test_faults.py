"""
Sensor and coil faults (core/sensing/faults.py) in the sensed loop.

Each fault changes exactly what it names, from its start to its end: with otherwise ideal
sensors the sensed signals equal the truth everywhere else, bit for bit; before a fault
starts the run is the fault-free loop's, bit for bit; the schedule reads YAML and refuses
what it cannot mean, naming the rule.
"""

from maglev_sim_ros.core.params import load_scenario
from maglev_sim_ros.core.sensing.actuator import ActuatorParams
from maglev_sim_ros.core.sensing.faults import FaultSchedule
from maglev_sim_ros.core.sensing.sensed_loop import SensedLoop
from maglev_sim_ros.core.sensing.sensors import SensorParams
from maglev_sim_ros.core.simulation import make_stepper
import numpy as np
import pytest

SC = load_scenario('transrapid_shanghai')
NAMES = SC.vehicle.layout.magnet_names
START, DURATION, STEPS = 0.1, 0.02, 200  # s, s, steps of 1 ms (a gap sensor stuck for
# 0.1 s brings a magnet into contact: the loop then has no gap feedback)


def _loop(*faults, actuator=None):
    sched = FaultSchedule.from_list(list(faults), NAMES, seed=3) if faults else None
    return SensedLoop(make_stepper(SC), SensorParams(), actuator or ActuatorParams(), sched)


def _history(loop):
    """Per step: (t, true rows, sensed rows, currents)."""
    rows = []
    for _ in range(STEPS):
        out = loop.step()
        rows.append((out.t, out.per_magnet[:4].copy(), loop.sensed_out.per_magnet[:4].copy(),
                     out.current.copy()))
    return rows


def _window(t):
    return START - 1e-9 < t < START + DURATION - 1e-9


@pytest.mark.parametrize('fault, rows, check', [
    ({'kind': 'bias_step', 'sensor': 'gap', 'value': 5e-4}, (0,),
     lambda s, tr, held: np.allclose(s - tr, 5e-4, rtol=0, atol=1e-15)),
    ({'kind': 'stuck', 'sensor': 'gap', 'value': 0.0100}, (0, 1),  # 12 mm: contact in 32 ms
     lambda s, tr, held: np.all(s[0] == 0.0100) and np.all(s[1] == 0.0)),
    ({'kind': 'dropout', 'sensor': 'gap'}, (0, 1),
     lambda s, tr, held: np.all(s[0] == held[0]) and np.all(s[1] == 0.0)),
    ({'kind': 'zero', 'sensor': 'accelerometer'}, (3,), lambda s, tr, held: np.all(s == 0.0)),
    ({'kind': 'bias_step', 'sensor': 'accelerometer', 'value': 0.5}, (3,),
     lambda s, tr, held: np.allclose(s - tr, 0.5, rtol=0, atol=1e-12)),
    ({'kind': 'stuck', 'sensor': 'accelerometer'}, (3,),
     lambda s, tr, held: np.all(s == held[3])),
])
def test_a_sensor_fault_changes_what_it_names_from_its_start_to_its_end(fault, rows, check):
    magnets = [2, 7]  # magnets 2 and 7 (numbers from 1)
    loop = _loop(dict(fault, magnets=magnets, start_s=START, duration_s=DURATION))
    m = [k - 1 for k in magnets]
    others = np.ones((4, len(NAMES)), dtype=bool)
    others[np.ix_(rows, m)] = False
    held, seen, prev = None, 0, None
    for t, true, sensed, _ in _history(loop):
        assert np.array_equal(sensed[others], true[others]), t  # the rest untouched
        if _window(t):
            if held is None:
                held = prev[:, m]  # what the sensors took the step before the first
            assert check(sensed[np.ix_(range(4), m)][list(rows)],
                         true[np.ix_(range(4), m)][list(rows)],
                         held), (t, fault)
            seen += 1
        else:
            assert np.array_equal(sensed, true), t  # before and after: the truth
        prev = sensed
    assert seen == round(DURATION / 1e-3)
    starts = [e for e in loop.faults.events if e[1] == 'start']
    ends = [e for e in loop.faults.events if e[1] == 'end']
    assert starts[0][0] == pytest.approx(START) and ends[0][0] == pytest.approx(START + DURATION)


def test_a_noise_burst_adds_seeded_noise_of_its_size_only_while_it_lasts():
    fault = {'kind': 'noise_burst', 'sensor': 'gap', 'value': 2e-5, 'magnets': [1],
             'start_s': START, 'duration_s': DURATION}
    runs = [_history(_loop(fault)) for _ in range(2)]
    err = np.array([s[0, 0] - tr[0, 0] for t, tr, s, _ in runs[0] if _window(t)])
    assert len(err) == 20 and 1.2e-5 < err.std() < 2.8e-5 and abs(err.mean()) < 1.2e-5
    assert all(np.array_equal(a[2], b[2]) for a, b in zip(*runs))  # the same seed, same run
    assert all(np.array_equal(s, tr) for t, tr, s, _ in runs[0] if not _window(t)
               and t < START)


def test_coil_faults_hold_or_limit_the_current_and_nothing_before_their_start():
    free = _history(_loop(actuator=ActuatorParams(model='current_loop')))
    limit = _history(_loop({'kind': 'current_limit', 'value': 25.3, 'magnets': [4],
                            'start_s': START}, actuator=ActuatorParams(model='current_loop')))
    stuck = _history(_loop({'kind': 'current_stuck', 'magnets': [5], 'start_s': START,
                            'duration_s': DURATION},
                           actuator=ActuatorParams(model='current_loop')))
    for (t, *a), (_, *b), (_, *c) in zip(free, limit, stuck):
        if t < START - 1e-9:  # the fault-free loop's, bit for bit
            assert all(np.array_equal(x, y) for x, y in zip(a, b))
            assert all(np.array_equal(x, y) for x, y in zip(a, c))
            before = c[2][4]
        else:
            assert b[2][3] <= 25.3  # permanent: limited to the end
            if _window(t):
                assert c[2][4] == before  # held at its value of the step before
    assert max(r[3][3] for r in free if r[0] >= START) > 25.3  # the limit did bind
    assert any(r[3][4] != before for r in stuck if r[0] > START + DURATION)  # and let go


def test_a_schedule_by_position_starts_where_the_train_is():
    s0 = make_stepper(SC).s
    loop = _loop({'kind': 'zero', 'sensor': 'accelerometer', 'start_m': s0 + 10.0})
    _history(loop)
    (t, kind, k, what), = loop.faults.events
    assert kind == 'start' and t == pytest.approx(10.0 / SC.simulation.speed, abs=1.5e-3)
    assert what == 'accelerometer zero on ' + ', '.join(NAMES)


def test_a_schedule_reads_yaml_and_a_loop_given_one_is_the_digital_one(tmp_path):
    f = tmp_path / 'faults.yaml'
    f.write_text('seed: 4\nfaults:\n  - {kind: current_limit, value: 30, magnets: [magnet_2, 3],'
                 ' start_s: 0.5, duration_s: 1.0}\n')
    sched = FaultSchedule.from_file(str(f), NAMES)
    (fault,) = sched.faults
    assert fault.magnets == (1, 2) and fault.value == 30.0 and sched.seed == 4
    assert SensedLoop(make_stepper(SC)).ideal
    assert not SensedLoop(make_stepper(SC), faults=FaultSchedule((), NAMES)).ideal


@pytest.mark.parametrize('item, words', [
    ({'kind': 'melt', 'start_s': 0}, 'kind must be one of'),
    ({'kind': 'bias_step', 'sensor': 'gap', 'start_s': 0}, 'needs a value'),
    ({'kind': 'stuck', 'sensor': 'lidar', 'start_s': 0}, 'sensor must be one of'),
    ({'kind': 'zero', 'sensor': 'gap'}, 'one of start_s'),
    ({'kind': 'zero', 'sensor': 'gap', 'start_s': 1, 'start_m': 2}, 'one of start_s'),
    ({'kind': 'zero', 'sensor': 'gap', 'start_s': 0, 'magnets': [9]}, 'no magnet 9'),
    ({'kind': 'zero', 'sensor': 'gap', 'start_s': 0, 'duration_s': 0}, 'duration_s'),
    ({'kind': 'current_limit', 'value': float('nan'), 'start_s': 0}, 'finite'),
    ({'kind': 'zero', 'sensor': 'gap', 'start_s': 0, 'when': 3}, 'unknown key'),
])
def test_bad_faults_are_refused_naming_the_rule(item, words):
    with pytest.raises(ValueError, match=words):
        FaultSchedule.from_list([item], NAMES)


def test_study_sim_runs_a_fault_schedule_and_reports_its_events_and_key_figures(
        tmp_path, capsys):
    import json
    from maglev_sim_ros.tools import study
    f = tmp_path / 'faults.yaml'
    f.write_text('faults:\n'
                 '  - {kind: bias_step, sensor: gap, value: 0.0005, magnets: [1, 2],'
                 ' start_s: 0.1, duration_s: 0.1}\n')
    assert study.main(['sim', '--faults', str(f), '--duration', '0.3', '--settle', '0']) == 0
    s = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert [(e['event'], round(e['t_s'], 6)) for e in s['fault_events']] == [
        ('start', 0.1), ('end', 0.2)]
    assert s['fault_events'][0]['fault'] == 'gap bias_step = 0.0005 on magnet_1, magnet_2'
    # a gap read 0.5 mm too wide: the law pulls magnets 1 and 2 closer, past the bias in the
    # transient (measured 8.92 mm)
    assert 0.0085 < s['kpis']['min_gap_m'] < 0.0095 and s['kpis']['contact'] is False
    # a gap sensor stuck at 12 mm for 0.2 s: contact, one line, exit code 3
    f.write_text('faults: [{kind: stuck, sensor: gap, value: 0.012, magnets: [2],'
                 ' start_s: 0.1, duration_s: 0.2}]\n')
    assert study.main(['sim', '--faults', str(f), '--duration', '0.3']) == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and 'faulted' in err[0] and 'contact' in err[0], err
    f.write_text('faults: [{kind: stuck, sensor: sonar, start_s: 0}]\n')
    assert study.main(['sim', '--faults', str(f)]) == 2
    assert 'sensor must be one of' in capsys.readouterr().err


def test_study_faults_quick_judges_each_fault_by_its_key_figures(tmp_path):
    """
    The quick catalogue on the six-section train: what holds and what does not.

    Measured: the fault-free loop's minimum gap 9.77 mm over 1 s; a front gap sensor reading
    1 mm wide, a 50 ms gap-sensor dropout and a dead accelerometer keep the train levitated;
    so does an open coil (8.0 mm; its neighbours' currents rise to 48 A, the car body's
    acceleration to 1.8 m/s^2);
    a chopper stuck for 0.5 s or limited to 24 A (below the 25 A its magnet needs) lets the
    magnet touch the guideway within 0.11 s (at 0.607 and 0.575 s). A section's commands
    lost for 50 ms (its coils held) let its gaps sag to 4.98 mm and come back; a span end
    2 mm high closes the gaps by 1.7 mm at its joint (7.95 mm): levitated, within the
    limits.
    """
    import json
    import subprocess
    import sys
    proc = subprocess.run([sys.executable, '-m', 'maglev_sim_ros.tools.study', 'faults',
                           '--quick', '--jobs', '2', '--out', str(tmp_path)],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    doc = json.loads((tmp_path / 'faults.json').read_text())
    res = doc['results']
    assert doc['parameters']['scenario']['vehicle']['sections'] == 6
    ref = res['reference']
    assert ref['verdict'] == 'pass' and ref['kpis']['min_gap_m'] > 0.0095
    assert ref['kpis']['max_current_a'] < 26.5 and ref['events'] == []
    by = {c['name']: c for c in res['cases']}
    assert set(res['passed']) == {'gap_bias_up_front', 'gap_dropout_50ms', 'accel_zero_front',
                                  'command_loss_section_50ms', 'joint_up_2mm'}
    # one open coil: levitated (the others pull up to 48 A), but the sudden loss jolts the
    # car body past the comfort limit
    c = by['coil_open_middle']
    assert c['kpis']['contact'] is False and c['kpis']['min_gap_m'] > 0.0075
    assert c['verdict'] == 'fail: car-body acceleration above the comfort limit'
    for name in ('current_stuck_front_0.5s', 'current_limit_24A_rear'):
        c = by[name]
        assert c['verdict'] == 'fail: contact' and 0.5 < c['ended_s'] < 0.65, c
    assert by['gap_bias_up_front']['kpis']['min_gap_m'] < ref['kpis']['min_gap_m'] - 5e-4
    lost = by['command_loss_section_50ms']['kpis']
    assert 0.004 < lost['min_gap_m'] < ref['kpis']['min_gap_m'] - 3e-3
    joint = by['joint_up_2mm']['kpis']  # the gap closes by most of the step at the joint
    assert ref['kpis']['min_gap_m'] - 2.0e-3 < joint['min_gap_m'] \
        < ref['kpis']['min_gap_m'] - 1.5e-3
    for c in res['cases']:
        start = 0.001 if c['place'] == 'guideway' else 0.5  # a defect: there from the start
        assert c['events'][0]['event'] == 'start'
        assert c['events'][0]['t_s'] == pytest.approx(start)
        assert len(c['kpis']['sections']) == 6
    table = (tmp_path / 'FAULTS.md').read_text().splitlines()
    rows = [r for r in table if r.startswith('| ') and not r.startswith('| fault')]
    assert len(rows) == 1 + len(res['cases'])
    assert (tmp_path / 'faults.png').stat().st_size > 5000


def test_an_open_coil_pulls_nothing_and_the_others_carry_the_weight_in_closed_form():
    """
    Magnet 3's coil opens at 0.1 s, the vehicle standing on a rigid guideway.

    From the fault's step on its current and force are zero; after 10 s the vehicle rests
    in the static equilibrium of the seven other magnets, each a spring k_eq about F_e0
    (the linear law plus the control law): ``(K + k_eq sum e_k e_k^T) q = g - F_e0 sum e_k``
    over the live magnets, forces ``F_e0 + k_eq y_k``.
    """
    from maglev_sim_ros.core.vehicle.model import VehicleModel
    sc = SC.with_values(**{'simulation.speed': 0.0, 'guideway.EI': 8.58e16,
                           'guideway.k_b': 3.2e16, 'simulation.duration': 11.0})
    sched = FaultSchedule.from_list([{'kind': 'coil_open', 'magnets': [3], 'start_s': 0.1}],
                                    NAMES)
    loop = SensedLoop(make_stepper(sc), actuator=ActuatorParams(model='current_loop'),
                      faults=sched)
    for _ in range(10_000):
        out = loop.step()
        if out.t >= 0.1 - 1e-9:
            assert out.force[2] == 0.0 and out.current[2] == 0.0, out.t
        else:
            assert out.force[2] > 6e4
    vm, mg = VehicleModel(sc.vehicle), loop.stepper.magnets
    live = [k for k in range(8) if k != 2]
    K = vm.K.copy()
    rhs = vm.gravity_force.copy()
    for k in live:
        i = vm.magnet_dofs[k]
        K[i, i] += mg.k_eq
        rhs[i] -= mg.F_e0
    q = np.linalg.solve(K, rhs)
    expect = np.zeros(8)
    expect[live] = mg.F_e0 + mg.k_eq * q[vm.magnet_dofs[live]]
    assert expect.sum() == pytest.approx(sc.vehicle.total_mass * sc.vehicle.g, rel=1e-9)
    err = np.max(np.abs(out.force - expect)) / mg.F_e0
    print(f'open coil: largest force error {err:.2e} F_e0')
    assert err < 5e-5, (out.force, expect)  # measured 3.4e-6 after 9.9 s
    assert out.force[1] > 1.1 * mg.F_e0 and out.force[3] > 1.1 * mg.F_e0  # its neighbours


def test_a_latency_step_delays_what_it_names_by_whole_steps_for_its_duration():
    loop = _loop({'kind': 'latency_step', 'sensor': 'gap', 'value': 0.003, 'magnets': [1],
                  'start_s': START, 'duration_s': DURATION})
    rows = _history(loop)
    seen = 0
    for n, (t, true, sensed, _) in enumerate(rows):
        if _window(t):  # magnet 1's gap and rate as measured 3 steps before
            assert np.array_equal(sensed[:2, 0], rows[n - 3][1][:2, 0]), t
            assert np.array_equal(sensed[:, 1:], true[:, 1:]) and sensed[2, 0] == true[2, 0]
            seen += 1
        else:
            assert np.array_equal(sensed, true), t
    assert seen == 20
    with pytest.raises(ValueError, match='whole number of time steps'):
        _loop({'kind': 'latency_step', 'sensor': 'gap', 'value': 0.0025, 'start_s': 0})
