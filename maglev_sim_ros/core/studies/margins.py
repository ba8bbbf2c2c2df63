"""
``study margins``: how much extra command delay and gain error a levitation loop tolerates.

A loop is run (for ``duration`` s on :func:`study_scenario`: ``study latency``'s
excitation, a 0.5 mm, 50 m sine with a 50 m run-in, at the scenario's speed) with two
faults from the start on every magnet (:mod:`..sensing.faults`): ``command_delay`` of
``k`` whole steps and ``command_gain`` ``g`` (the factor on the command's change from the
static equilibrium's), and judged by :func:`judge` with ``study latency``'s rules:
**unstable** when the run faulted (contact, divergence), a current sat at a limit (a limit
cycle the limit holds) or the gap oscillation grows (its largest deviation from the start
in the last quarter of the run more than twice that of the second quarter).

- **Delay margin**: the extra delay ``k`` is doubled from 1 step until the loop is
  unstable, then bisected: ``delay_margin_steps`` is the largest stable ``k``,
  ``first_unstable_delay_steps`` the smallest unstable one (``k = 0`` unstable: margin
  ``-1``, no margin at all). The loop's own delay is one step (a digital command is known
  before its step: the built-in law on the reading of the step's start, or an external
  controller's answer to the state it was sent), so the loop is first unstable at a total
  delay of ``1 + first_unstable_delay_steps`` steps, which is what ``study latency`` calls
  the critical latency.
- **Gain margins**: ``g`` is bisected between 1 (stable, else no margins) and 0 for the
  lower edge, and between 1 and the first unstable of 2, 4, 8 ... (up to
  :data:`MAX_GAIN`) for the upper one, each to ``rel_tol`` of the edge:
  ``gain_margin_low`` and ``gain_margin_high`` are the unstable bounds (the loop is
  stable between them), each with ``runs``: every case that bounds it.

Where the loop comes from is the caller's: :func:`builtin_evaluator` runs the built-in law
in the core; ``tools/study_margins.py`` runs an external controller against the ``sim``
node in lockstep. The linearised single magnet (:mod:`.linear_magnet`) predicts both
margins: :func:`linear_prediction`.
"""

from __future__ import annotations

import math

import numpy as np

from . import linear_magnet
from .latency import growing, study_scenario
from ..params import Scenario

#: the largest gain factor tried for the upper margin
MAX_GAIN = 64.0
#: the largest extra delay tried, steps
MAX_DELAY_STEPS = 64

#: s of each run, full and ``--quick``; the relative precision of the gain margins
DURATION, QUICK_DURATION = 2.0, 1.0
REL_TOL, QUICK_REL_TOL = 0.02, 0.05


def fault_list(delay_steps: int, gain: float, dt: float) -> list:
    """Return the faults of one case: a command delay of whole steps and a gain, from 0 s."""
    faults = []
    if delay_steps:
        faults.append({'kind': 'command_delay', 'value': delay_steps * dt, 'start_s': 0.0})
    if gain != 1.0:
        faults.append({'kind': 'command_gain', 'value': float(gain), 'start_s': 0.0})
    return faults


def judge(gap, current, h_ref, i_limits, error: str | None = None) -> dict:
    """
    Judge one run (module docstring) from its histories.

    ``gap``, ``current``: ``(steps, magnets)`` (m, A) after the start; ``h_ref`` the start's
    gaps (m); ``i_limits`` ``(i_min, i_max)`` (A); ``error``: what ended the run early.
    Returns ``unstable``, ``reason``, ``min_gap_m``, ``max_current_a``, ``steps``.
    """
    gap = np.asarray(gap, dtype=float).reshape(-1, np.size(h_ref))
    current = np.asarray(current, dtype=float).reshape(gap.shape)
    reason = f'fault: {error}' if error else ''
    at_limit = int(np.count_nonzero((current <= i_limits[0]) | (current >= i_limits[1])))
    if not reason and at_limit:
        reason = f'currents at their limits ({at_limit} times)'
    if not reason and len(gap) >= 4:
        reason = growing(np.abs(gap - np.asarray(h_ref)).max(axis=1))
    return {'unstable': bool(reason), 'reason': reason,
            'min_gap_m': float(gap.min()) if gap.size else math.nan,
            'max_current_a': float(current.max()) if current.size else math.nan,
            'steps': len(gap)}


def _case(evaluate, runs, delay_steps: int, gain: float) -> bool:
    """Evaluate one case, keep it in ``runs``; return whether it is stable."""
    case = dict(evaluate(delay_steps, gain), delay_steps=delay_steps, gain=gain)
    runs.append(case)
    return not case['unstable']


def _delay_margin(evaluate, runs) -> dict:
    mine = []
    if not _case(evaluate, mine, 0, 1.0):
        runs += mine
        return {'delay_margin_steps': -1, 'first_unstable_delay_steps': 0, 'runs': mine}
    good, bad = 0, 1
    while bad <= MAX_DELAY_STEPS and _case(evaluate, mine, bad, 1.0):
        good, bad = bad, 2 * bad
    if bad > MAX_DELAY_STEPS:
        runs += mine
        return {'delay_margin_steps': good, 'first_unstable_delay_steps': None, 'runs': mine}
    while bad - good > 1:
        mid = (good + bad) // 2
        good, bad = (mid, bad) if _case(evaluate, mine, mid, 1.0) else (good, mid)
    runs += mine
    bounds = [r for r in mine if r['delay_steps'] in (good, bad)]
    return {'delay_margin_steps': good, 'first_unstable_delay_steps': bad, 'runs': bounds}


def _gain_edge(evaluate, runs, low: bool, rel_tol: float) -> dict:
    mine = []
    good, bad = 1.0, 0.0
    if not low:
        bad = 2.0
        while bad <= MAX_GAIN and _case(evaluate, mine, 0, bad):
            good, bad = bad, 2.0 * bad
        if bad > MAX_GAIN:
            runs += mine
            return {'margin': None, 'stable_to': good, 'runs': mine}
    elif _case(evaluate, mine, 0, 0.0):
        runs += mine
        return {'margin': 0.0, 'stable_to': 0.0, 'runs': mine}
    for _ in range(40):  # to rel_tol of the edge (or 2^-40 of the bracket)
        if abs(bad - good) <= rel_tol * max(bad, good):
            break
        mid = 0.5 * (good + bad)
        good, bad = (mid, bad) if _case(evaluate, mine, 0, mid) else (good, mid)
    runs += mine
    bounds = [r for r in mine if r['gain'] in (good, bad)]
    return {'margin': bad, 'stable_to': good, 'runs': bounds}


def margins(evaluate, rel_tol: float = 0.02) -> dict:
    """
    Find the delay and gain margins of the loop ``evaluate`` runs (module docstring).

    ``evaluate(delay_steps, gain)`` runs one case and returns :func:`judge`'s dict.
    Returns ``delay_margin_steps``, ``first_unstable_delay_steps``, ``gain_margin_low``,
    ``gain_margin_high`` (None: stable up to :data:`MAX_GAIN`), their stable neighbours
    ``gain_stable_low`` and ``gain_stable_high``, ``bounds`` (per margin the cases that
    bound it) and ``runs`` (every case, in the order run).
    """
    runs = []
    delay = _delay_margin(evaluate, runs)
    if delay['delay_margin_steps'] < 0:  # unstable as it is: no gain margins either
        lo = hi = {'margin': None, 'stable_to': None, 'runs': []}
    else:
        lo = _gain_edge(evaluate, runs, True, rel_tol)
        hi = _gain_edge(evaluate, runs, False, rel_tol)
    return {'delay_margin_steps': delay['delay_margin_steps'],
            'first_unstable_delay_steps': delay['first_unstable_delay_steps'],
            'gain_margin_low': lo['margin'], 'gain_stable_low': lo['stable_to'],
            'gain_margin_high': hi['margin'], 'gain_stable_high': hi['stable_to'],
            'bounds': {'delay': delay['runs'], 'gain_low': lo['runs'],
                       'gain_high': hi['runs']},
            'runs': runs}


def builtin_evaluator(scenario: Scenario, actuator, duration: float):
    """
    Return ``evaluate(delay_steps, gain)`` for the built-in law in the core.

    Each case is a :class:`~..sensing.sensed_loop.SensedLoop` of ``scenario`` (already the
    study's, :func:`study_scenario`) with ``actuator``
    (:class:`~..sensing.actuator.ActuatorParams`) and the case's faults (:func:`fault_list`),
    run for ``duration`` s.
    """
    from ..sensing.faults import FaultSchedule
    from ..sensing.sensed_loop import SensedLoop
    from ..simulation import make_stepper
    from ..step.stepper import SimulationError
    dt = scenario.simulation.dt
    names = scenario.vehicle.layout.magnet_names
    limits = (scenario.magnet.i_min, scenario.magnet.i_max)

    def evaluate(delay_steps: int, gain: float) -> dict:
        sched = FaultSchedule.from_list(fault_list(delay_steps, gain, dt), names)
        loop = SensedLoop(make_stepper(scenario), actuator=actuator, faults=sched)
        h_ref = loop.true_out.gap.copy()
        gaps, currents, error = [], [], None
        for _ in range(int(round(duration / dt))):
            try:
                out = loop.step()
            except SimulationError as exc:
                error = f'{type(exc).__name__} at {exc.t:.3f} s'
                break
            gaps.append(out.gap.copy())
            currents.append(out.current.copy())
        return judge(gaps, currents, h_ref, limits, error)
    return evaluate


def linear_prediction(scenario: Scenario, dt: float, tau: float) -> dict:
    """
    Return the linearised single magnet's margins (:mod:`.linear_magnet`), one step of delay.

    ``first_unstable_delay_steps`` (None: stable to :data:`MAX_DELAY_STEPS`),
    ``delay_margin_steps``, ``gain_margin_low``, ``gain_margin_high`` (None: no edge), for a
    coil time constant ``tau`` (s, 0: ideal coil).
    """
    crit = linear_magnet.critical_latency(scenario, dt, tau, (MAX_DELAY_STEPS + 1) * dt)
    first = None if math.isinf(crit) else int(round(crit / dt)) - 1
    lo, hi = linear_magnet.gain_margins(scenario, dt, 1, tau, top=MAX_GAIN)
    return {'first_unstable_delay_steps': first,
            'delay_margin_steps': None if first is None else first - 1,
            'gain_margin_low': None if math.isnan(lo) else lo,
            'gain_margin_high': None if math.isnan(hi) or math.isinf(hi) else hi}


def margins_study(scenario: Scenario, actuator, quick: bool = False, evaluate=None,
                  tau: float = 0.0) -> tuple:
    """
    Find the margins on :func:`study_scenario` of ``scenario``; ``(results, parameters)``.

    ``evaluate``: the loop to judge (None: :func:`builtin_evaluator` with ``actuator``);
    ``tau`` (s): the coil's time constant for the linear prediction (0: ideal coil).
    ``results``: :func:`margins` and ``linear`` (:func:`linear_prediction`).
    """
    sc = study_scenario(scenario)
    duration = QUICK_DURATION if quick else DURATION
    if evaluate is None:
        evaluate = builtin_evaluator(sc, actuator, duration)
    results = margins(evaluate, QUICK_REL_TOL if quick else REL_TOL)
    results['linear'] = linear_prediction(sc, sc.simulation.dt, tau)
    parameters = {'duration_s': duration, 'dt_s': sc.simulation.dt,
                  'speed_m_s': sc.simulation.speed, 'irregularity': sc.irregularity.to_dict(),
                  'rel_tol': QUICK_REL_TOL if quick else REL_TOL}
    return results, parameters
