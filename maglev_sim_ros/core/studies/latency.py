"""
``study latency``: the paper's control law against sensor latency and a current lag.

Each case runs the coupled model (Shanghai preset, 300 km/h, the default moving frame) for
``duration`` s through :class:`~.sensed_loop.SensedLoop` with a gap sensor of latency ``L``
(0-10 ms, whole steps) and, for a current time constant ``tau`` > 0, the ``current_loop``
coil; ``L = 0`` with ``tau = 0`` is the paper's implicit law (the ideal loop), any other
case is the digital loop of :mod:`.sensed_loop` (a latency below one step acts as one step).
A sine irregularity (``A_z`` 0.5 mm, ``lambda_z`` 50 m, with a 50 m run-in) excites it.

Per case: the minimum gap (m), the peak car-body acceleration (m/s^2, after the run-in;
None for a run that ended during the run-in) and whether the loop is **unstable**: the run
faulted (contact, divergence), or its currents hit the limits (the current limit then
holds a limit cycle: a real gap control has failed there), or the gap oscillation still
grows (its largest deviation from the start state in the last quarter of the run is more
than twice that of the second quarter).
``critical_latency_s`` per ``tau``: the smallest effective latency (``max(L, dt)`` for
the digital loop) of the grid at which the loop is unstable (None if none is).
``critical_latency_linear_s``: the same from the linearised single magnet
(:mod:`.linear_magnet`) at the simulation's ``dt``, and at ``dt / 10`` (the continuous-time
limit) as ``critical_latency_linear_continuous_s``.
"""

from __future__ import annotations

import math

import numpy as np

from . import linear_magnet
from .sweep import run_cases
from ..params import Scenario
from ..sensing.actuator import ActuatorParams
from ..sensing.sensed_loop import SensedLoop
from ..sensing.sensors import SensorParams
from ..simulation import make_stepper
from ..step.stepper import SimulationError

LATENCIES_MS = (0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10)
TAUS_MS = (0.0, 1.0, 2.0, 5.0, 10.0)
QUICK_LATENCIES_MS = (0, 1, 2, 4, 6, 8)
QUICK_TAUS_MS = (0.0, 2.0)


def study_scenario(scenario: Scenario) -> Scenario:
    """Return the study's excitation: a 0.5 mm, 50 m sine with a 50 m run-in."""
    return scenario.with_values(**{'irregularity.kind': 'sine', 'irregularity.A_z': 5e-4,
                                   'irregularity.lambda_z': 50.0,
                                   'irregularity.run_in': 50.0})


def run_case(scenario: Scenario, latency_s: float, tau_s: float, duration: float) -> dict:
    """
    Run one case (module docstring).

    Returns ``min_gap_m``, ``peak_car_body_acceleration_m_s2``, ``unstable`` and why
    (``reason``), ``steps``.
    """
    sensor = SensorParams(latency=latency_s)
    actuator = ActuatorParams(model='current_loop', current_time_constant=tau_s) \
        if tau_s > 0.0 else ActuatorParams()
    loop = SensedLoop(make_stepper(scenario), sensor, actuator)
    dt = scenario.simulation.dt
    n = int(round(duration / dt))
    settle = min(n // 2, int(round(50.0 / max(scenario.simulation.speed, 1.0) / dt)))
    dev = np.zeros(n)
    gap_min, acc = math.inf, 0.0
    reason = ''
    h_ref = loop.true_out.gap.copy()
    k = 0
    try:
        for k in range(n):
            out = loop.step()
            gap_min = min(gap_min, float(out.gap.min()))
            if k >= settle:
                acc = max(acc, abs(out.car_body_acceleration))
            dev[k] = float(np.abs(out.gap - h_ref).max())
        if loop.stepper.n_currents_clipped:
            reason = f'currents at their limits ({loop.stepper.n_currents_clipped} times)'
    except SimulationError as exc:
        reason = f'fault: {exc}'
        if k < settle:
            acc = None  # ended during the run-in: no peak to report
    if not reason:
        reason = growing(dev)
    # the digital loop acts at least one step late (module docstring)
    effective = latency_s if loop.ideal else max(latency_s, dt)
    return {'latency_s': latency_s, 'effective_latency_s': effective, 'tau_s': tau_s,
            'min_gap_m': gap_min,
            'peak_car_body_acceleration_m_s2': acc, 'unstable': bool(reason),
            'reason': reason, 'steps': k + 1}


def growing(dev) -> str:
    """
    Return why the gap oscillation grows, '' if it does not (module docstring).

    ``dev``: per step the largest gap deviation from the start (m), at least 4 steps.
    """
    q = len(dev) // 4
    early, late = np.max(dev[q:2 * q]), np.max(dev[3 * q:])
    if late > 2.0 * early:
        return f'growing: gap deviation {early * 1e3:.3g} -> {late * 1e3:.3g} mm'
    return ''


def _case(case: dict) -> dict:
    """
    Return :func:`run_case` of one case of the grid.

    A module-level function: a sweep runner's worker processes or cluster evaluate it.
    """
    return run_case(case['scenario'], case['latency_s'], case['tau_s'], case['duration'])


def latency_study(scenario: Scenario, quick: bool = False, runner=None) -> tuple[dict, dict]:
    """
    Run every case of the grid and find the critical latencies; ``(results, parameters)``.

    ``runner``: a :class:`~.sweep.Runner` (default serial).
    """
    sc = study_scenario(scenario)
    dt = sc.simulation.dt
    lats = QUICK_LATENCIES_MS if quick else LATENCIES_MS
    taus = QUICK_TAUS_MS if quick else TAUS_MS
    duration = 1.0 if quick else 2.0
    cases = run_cases(_case, [{'scenario': sc, 'latency_s': 1e-3 * lat, 'tau_s': 1e-3 * tau,
                               'duration': duration} for tau in taus for lat in lats],
                      runner, desc='latency')
    crit, lin, lin_c, agree = [], [], [], []
    for tau in taus:
        bad = [c['effective_latency_s'] for c in cases
               if c['tau_s'] == 1e-3 * tau and c['unstable']]
        crit.append(min(bad) if bad else None)
        lin.append(_finite(linear_magnet.critical_latency(sc, dt, 1e-3 * tau)))
        lin_c.append(_finite(linear_magnet.critical_latency(sc, dt / 10, 1e-3 * tau)))
        stable = [c['effective_latency_s'] for c in cases
                  if c['tau_s'] == 1e-3 * tau and not c['unstable']
                  and (crit[-1] is None or c['effective_latency_s'] < crit[-1])]
        agree.append(_agreement(crit[-1], lin[-1], max(lats) * 1e-3,
                                max(stable) if stable else 0.0))
    results = {'latency_ms': list(lats), 'tau_ms': list(taus), 'cases': cases,
               'critical_latency_s': crit, 'critical_latency_linear_s': lin,
               'critical_latency_linear_continuous_s': lin_c, 'agreement': agree}
    parameters = {'duration_s': duration, 'dt_s': dt, 'speed_m_s': sc.simulation.speed,
                  'irregularity': sc.irregularity.to_dict()}
    return results, parameters


def _finite(x: float):
    return None if not math.isfinite(x) else x


def _agreement(sim, lin, top: float, below: float) -> str:
    """
    Say how the simulation's critical latency compares with the linear model's.

    ``sim`` (s) is the simulation's critical latency (the largest stable latency of the
    grid below it is ``below``), ``lin`` (s) the linear model's.
    """
    if sim is None and (lin is None or lin > top):
        return f'both stable up to {top * 1e3:g} ms'
    if sim is None or lin is None:
        return f'disagree: simulation {sim}, linear {lin}'
    rel = abs(sim - lin) / lin
    text = f'{sim * 1e3:g} ms against {lin * 1e3:g} ms'
    if rel <= 0.2:
        return f'agree within {100 * rel:.0f} % ({text})'
    # the grid brackets the simulation's threshold: (largest stable, smallest unstable]
    if below < lin <= sim * (1 + 1e-9):
        return f'agree to the grid ({text}; the linear one in ({below * 1e3:g}, ' \
               f'{sim * 1e3:g}] ms)'
    return f'differ by {100 * rel:.0f} % ({text})'
