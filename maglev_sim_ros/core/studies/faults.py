"""
``study faults``: a catalogue of scripted faults, each judged by its KPIs.

Each case runs the scenario (by default the six-section Shanghai train,
``config/shanghai_train.yaml``, at 300 km/h on the smooth guideway) through the sensed loop
of :func:`faulted_loop` (:class:`~.sensed_loop.SensedLoop`: the built-in law on the
sensors' readings, a digital loop with one step of delay, and coils with the default 5 ms
current lag, ``actuator.model: current_loop``; with ideal coils the law's acceleration
feedback one step late is a limit cycle of up to 50 A, the coil's lag filters it: 25.5 A
at most on the healthy train) with one entry of :data:`CATALOGUE`, for :data:`DURATION` s,
the fault starting at :data:`FAULT_START` s. The magnets are named by their place in the
train: ``front`` (the first), ``middle`` (the first of the rear half) and ``rear`` (the
last), ``pair`` the two neighbours from the middle one on, ``front section`` the first
section's. The guideway faults are in place from the start, on the span whose downstream
end (the raised joint, the settled support) the front magnet reaches first at
:data:`FAULT_START` or after. A reference case runs the same loop with no fault.

Per case (:func:`fault_case`): the run's key figures (:func:`..simulation.scenario_kpis`: the
minimum gap, the time below the gap margin, contact, the largest current and those at a
limit, the peak car-body acceleration of any section against the comfort limit, ride
comfort per section) over the whole run, the error that ended it (contact, divergence)
and its time, and the verdict: ``pass`` when no magnet touched, no gap went below the gap
margin (``kpi.gap_margin``, 3 mm) and the peak car-body acceleration stayed within the
comfort limit (``kpi.comfort_limit``, 0.6 m/s^2); else ``fail`` with the first rule
broken.
"""

from __future__ import annotations

import math

import numpy as np

from .sweep import run_cases
from ..params import Scenario
from ..simulation import scenario_kpis

#: s: when every fault starts, and how long each case runs
FAULT_START = 0.5
DURATION = 2.0
QUICK_DURATION = 1.0
#: name -> (what fails, the fault's mapping without its magnets and start; ``magnets``: a
#: place in the train, or ``all``)
CATALOGUE = {
    'coil_open_front': ('coil open: no current, no force', 'front', {'kind': 'coil_open'}),
    'coil_open_middle': ('coil open: no current, no force', 'middle', {'kind': 'coil_open'}),
    'coil_open_rear': ('coil open: no current, no force', 'rear', {'kind': 'coil_open'}),
    'coil_open_pair': ('two neighbouring coils open', 'pair', {'kind': 'coil_open'}),
    'gap_bias_up_front': ('gap sensor reads 1 mm wide', 'front',
                          {'kind': 'bias_step', 'sensor': 'gap', 'value': 1.0e-3}),
    'gap_bias_up_middle': ('gap sensor reads 1 mm wide', 'middle',
                           {'kind': 'bias_step', 'sensor': 'gap', 'value': 1.0e-3}),
    'gap_bias_up_rear': ('gap sensor reads 1 mm wide', 'rear',
                         {'kind': 'bias_step', 'sensor': 'gap', 'value': 1.0e-3}),
    'gap_bias_down_front': ('gap sensor reads 1 mm narrow', 'front',
                            {'kind': 'bias_step', 'sensor': 'gap', 'value': -1.0e-3}),
    'gap_dropout_10ms': ('gap sensor drops out for 10 ms', 'front',
                         {'kind': 'dropout', 'sensor': 'gap', 'duration_s': 0.01}),
    'gap_dropout_50ms': ('gap sensor drops out for 50 ms', 'front',
                         {'kind': 'dropout', 'sensor': 'gap', 'duration_s': 0.05}),
    'gap_dropout_pair_20ms': ('two neighbouring gap sensors drop out for 20 ms', 'pair',
                              {'kind': 'dropout', 'sensor': 'gap', 'duration_s': 0.02}),
    'gap_stuck_20ms': ('gap sensor stuck at 10 mm for 20 ms', 'middle',
                       {'kind': 'stuck', 'sensor': 'gap', 'value': 0.010,
                        'duration_s': 0.02}),
    'gap_stuck_200ms': ('gap sensor stuck at 10 mm for 200 ms', 'middle',
                        {'kind': 'stuck', 'sensor': 'gap', 'value': 0.010,
                         'duration_s': 0.2}),
    'gap_noise_0.1mm': ('gap sensor noise 0.1 mm r.m.s. for 0.5 s', 'middle',
                        {'kind': 'noise_burst', 'sensor': 'gap', 'value': 1.0e-4,
                         'duration_s': 0.5}),
    'gap_noise_0.5mm': ('gap sensor noise 0.5 mm r.m.s. for 0.5 s', 'middle',
                        {'kind': 'noise_burst', 'sensor': 'gap', 'value': 5.0e-4,
                         'duration_s': 0.5}),
    'gap_latency_5ms_front': ('gap sensor 5 ms later than the others', 'front',
                              {'kind': 'latency_step', 'sensor': 'gap', 'value': 0.005}),
    'gap_latency_5ms_all': ('every gap sensor 5 ms late', 'all',
                            {'kind': 'latency_step', 'sensor': 'gap', 'value': 0.005}),
    'accel_stuck_front': ('accelerometer stuck', 'front',
                          {'kind': 'stuck', 'sensor': 'accelerometer'}),
    'accel_zero_front': ('accelerometer reads 0 (supply lost)', 'front',
                         {'kind': 'zero', 'sensor': 'accelerometer'}),
    'accel_bias_middle': ('accelerometer reads 1 m/s^2 high', 'middle',
                          {'kind': 'bias_step', 'sensor': 'accelerometer', 'value': 1.0}),
    'accel_zero_all': ('every accelerometer reads 0', 'all',
                       {'kind': 'zero', 'sensor': 'accelerometer'}),
    'current_stuck_front_0.5s': ('chopper stops switching for 0.5 s', 'front',
                                 {'kind': 'current_stuck', 'duration_s': 0.5}),
    'current_stuck_pair_50ms': ('two neighbouring choppers stop for 50 ms', 'pair',
                                {'kind': 'current_stuck', 'duration_s': 0.05}),
    'current_limit_30A_front': ('chopper limited to 30 A', 'front',
                                {'kind': 'current_limit', 'value': 30.0}),
    'current_limit_25.5A_middle': ('chopper limited to 25.5 A (2 % above nominal)',
                                   'middle', {'kind': 'current_limit', 'value': 25.5}),
    'current_limit_24A_rear': ('chopper limited to 24 A (4 % below nominal)', 'rear',
                               {'kind': 'current_limit', 'value': 24.0}),
    'current_limit_24A_pair': ('two neighbouring choppers limited to 24 A', 'pair',
                               {'kind': 'current_limit', 'value': 24.0}),
    'command_loss_section_50ms': ("a section's commands lost for 50 ms (held)",
                                  'front section',
                                  {'kind': 'command_loss', 'duration_s': 0.05}),
    'command_delay_5ms_all': ('every command 5 ms late', 'all',
                              {'kind': 'command_delay', 'value': 0.005}),
    'command_gain_0.5_all': ("every command's change halved (a gain error)", 'all',
                             {'kind': 'command_gain', 'value': 0.5}),
    'joint_up_2mm': ('a span end 2 mm high: a step at its joint', 'guideway',
                     {'kind': 'joint_step', 'value': 0.002}),
    'joint_down_2mm': ('a span end 2 mm low: a step at its joint', 'guideway',
                       {'kind': 'joint_step', 'value': -0.002}),
    'bearing_settled_5mm': ('a bearing settled by 5 mm', 'guideway',
                            {'kind': 'bearing_settlement', 'value': 0.005}),
    'bearing_settled_10mm': ('a bearing settled by 10 mm', 'guideway',
                             {'kind': 'bearing_settlement', 'value': 0.010}),
}
#: the cases ``--quick`` runs
QUICK = ('coil_open_middle', 'gap_bias_up_front', 'gap_dropout_50ms', 'accel_zero_front',
         'current_stuck_front_0.5s', 'current_limit_24A_rear', 'command_loss_section_50ms',
         'joint_up_2mm')


def magnets_at(place: str, n: int) -> list | None:
    """Return the magnet numbers (from 1) of a place in a train of ``n`` magnets."""
    middle = n // 2 + 1
    return {'front': [1], 'middle': [middle], 'rear': [n], 'pair': [middle, middle + 1],
            'all': None}[place]


def verdict(k: dict, error) -> str:
    """Return ``pass``, or ``fail: <the first rule broken>`` (module docstring)."""
    if k['contact'] or (error and 'contact' in error):
        return 'fail: contact'
    if error:
        return f'fail: {error.split(":")[0]}'
    if k['min_gap_m'] < k['gap_margin_m']:
        return f"fail: gap below the {k['gap_margin_m'] * 1e3:g} mm margin"
    if k['comfort_limit_exceeded']:
        return 'fail: car-body acceleration above the comfort limit'
    return 'pass'


def faulted_loop(stepper, schedule):
    """Return the sensed loop the faults act in (module docstring) around ``stepper``."""
    from ..sensing.actuator import ActuatorParams
    from ..sensing.sensed_loop import SensedLoop
    return SensedLoop(stepper, actuator=ActuatorParams(model='current_loop'),
                      faults=schedule)


def span_ahead(stepper, lead_s: float) -> int:
    """Return the span (from 1) whose downstream end the front magnet reaches at ``lead_s`` s."""
    front = stepper.s + float(np.max(stepper.offsets))
    L = stepper.scenario.guideway.L
    return int(math.ceil((front + stepper.V * lead_s) / L))


def fault_case(case: dict) -> dict:
    """
    Run one case (``scenario``, ``name``, ``faults``: a list of fault mappings, ``duration``).

    Returns ``name``, ``what``, ``place``, ``kpis``, ``error`` (None, or what ended the
    run), ``ended_s`` (its time), ``verdict`` and ``events`` (every start and end).
    """
    from ..sensing.faults import FaultSchedule
    from ..simulation import make_stepper
    from ..step.stepper import SimulationError
    sc = case['scenario']
    dt = sc.simulation.dt
    st = make_stepper(sc)
    faults = [dict(f, span=span_ahead(st, FAULT_START)) if f.get('span') == 'ahead' else f
              for f in case['faults']]
    schedule = FaultSchedule.from_list(faults, sc.vehicle.layout.magnet_names)
    loop = faulted_loop(st, schedule)
    n = int(round(case['duration'] / dt))
    gaps, currents, accs = [st.out.gap.copy()], [st.out.current.copy()], \
        [st.out.section_acceleration.copy()]
    error, ended = None, None
    for _ in range(n):
        try:
            out = loop.step()
        except SimulationError as exc:
            error, ended = f'{type(exc).__name__}: {exc}', float(exc.t)
            break
        gaps.append(out.gap.copy())
        currents.append(out.current.copy())
        accs.append(out.section_acceleration.copy())
    k = scenario_kpis(sc, dt, np.array(gaps), np.array(currents), np.array(accs))
    if error and 'GapClosed' in error:
        k['contact'] = True
    return {'name': case['name'], 'what': case['what'], 'place': case['place'], 'kpis': k,
            'error': error, 'ended_s': ended, 'verdict': verdict(k, error),
            'events': [{'t_s': t, 'event': e, 'fault': d} for t, e, _, d in schedule.events]}


def faults_study(scenario: Scenario, runner=None, quick: bool = False) -> tuple:
    """
    Run the catalogue (module docstring); return ``(results, parameters)``.

    ``results``: ``reference`` (the fault-free loop) and ``cases`` (in catalogue order),
    each :func:`fault_case`'s; ``passed`` and ``failed``: their names.
    """
    names = QUICK if quick else tuple(CATALOGUE)
    duration = QUICK_DURATION if quick else DURATION
    n = scenario.vehicle.n_magnets
    cases = [{'scenario': scenario, 'name': 'reference', 'what': 'no fault', 'place': '',
              'faults': [], 'duration': duration}]
    for name in names:
        what, place, fault = CATALOGUE[name]
        f = dict(fault, start_s=FAULT_START)
        if place == 'guideway':  # in place from the start, reached at FAULT_START
            f.update(start_s=0.0, span='ahead')
        elif place == 'front section':
            f['sections'] = [1]
        elif magnets_at(place, n) is not None:
            f['magnets'] = magnets_at(place, n)
        cases.append({'scenario': scenario, 'name': name, 'what': what, 'place': place,
                      'faults': [f], 'duration': duration})
    done = run_cases(fault_case, cases, runner, desc='faults')
    results = {'reference': done[0], 'cases': done[1:],
               'passed': [c['name'] for c in done[1:] if c['verdict'] == 'pass'],
               'failed': [c['name'] for c in done[1:] if c['verdict'] != 'pass']}
    parameters = {'faults': list(names), 'duration_s': duration, 'fault_start_s': FAULT_START,
                  'speed_kmh': scenario.simulation.speed * 3.6,
                  'gap_margin_m': scenario.kpi.gap_margin,
                  'comfort_limit_m_s2': scenario.kpi.comfort_limit}
    return results, parameters


def _open_coils(c: dict) -> str:
    """Return the sentence of a ``coil_open`` case: levitated or not, from its run."""
    k = c['kpis']
    if k['contact']:
        return (f"- {c['what']} ({c['place']}): the law does not keep the train levitated; "
                f"a magnet touches at {c['ended_s']:.3f} s.")
    return (f"- {c['what']} ({c['place']}): the law keeps the train levitated (minimum gap "
            f"{_mm(k['min_gap_m'])} mm, largest current {k['max_current_a']:.1f} A, peak "
            f"car-body acceleration {k['peak_car_body_accel_m_s2']:.2f} m/s^2).")


def _mm(v) -> str:
    return '' if v is None or (isinstance(v, float) and math.isnan(v)) else f'{v * 1e3:.2f}'


def faults_markdown(results: dict, parameters: dict, scenario_name: str) -> str:
    """Return ``FAULTS.md``: one row per fault, what failed, what the train did, verdict."""
    lines = [f"# Faults: {scenario_name} at {parameters['speed_kmh']:.0f} km/h", '',
             f"Every fault starts at {parameters['fault_start_s']:g} s of a "
             f"{parameters['duration_s']:g} s run (a guideway defect is there from the start, "
             'on the span whose end the front magnet reaches then) through the sensed loop '
             '(the built-in '
             'law on the readings, one step late; coils with a 5 ms current lag); `pass`: '
             'no contact, every gap above the '
             f"{parameters['gap_margin_m'] * 1e3:g} mm margin, the car bodies within "
             f"{parameters['comfort_limit_m_s2']:g} m/s^2. Generated by `study faults`.", '',
             '| fault | what failed | where | levitated | min gap (mm) | time below margin (s) | '
             'peak car-body acc. (m/s^2) | max current (A) | ended | verdict |',
             '|---|---|---|---|---|---|---|---|---|---|']
    for c in [results['reference']] + results['cases']:
        k = c['kpis']
        ended = '' if c['ended_s'] is None else f"{c['ended_s']:.3f} s: " \
            f"{c['error'].split(':')[0]}"
        levitated = 'no' if k['contact'] else 'yes'
        lines.append(f"| {c['name']} | {c['what']} | {c['place']} | {levitated} | "
                     f"{_mm(k['min_gap_m'])} | "
                     f"{k['time_below_gap_margin_s']:.3f} | "
                     f"{k['peak_car_body_accel_m_s2']:.4f} | {k['max_current_a']:.1f} | "
                     f"{ended} | {c['verdict']} |")
    lines += ['', f"Passed {len(results['passed'])} of {len(results['cases'])}; failed: "
              f"{', '.join(results['failed']) or 'none'}.", '']
    lines += [_open_coils(c) for c in results['cases'] if c['name'].startswith('coil_open')]
    lines.append('')
    return '\n'.join(lines)
