"""
The sim node's run (maglev_sim_ros.ros.sim_run.SimRun) without ROS: a fake clock, real steps.

The run holds the state the node's parts share and decides what a step, a good step and a
fault mean; here it runs on a real core stepper (the default scenario) with a clock that
moves only when the test says so, and a log that keeps what it is given.
"""

import math
import subprocess
import sys

from maglev_sim_ros.core.sensing.sensed_loop import SensedLoop
from maglev_sim_ros.core.simulation import make_stepper
from maglev_sim_ros.core.step.stepper import (GapClosedError, NonFiniteStateError,
                                              StepInputError)
from maglev_sim_ros.ros.params import settings_from_values
from maglev_sim_ros.ros.sim_run import EXIT_FAULT, Fault, NO_GAPS, SimRun, STARTUP_TIMEOUT
import numpy as np
import pytest


class FakeClock:
    """Seconds that pass only when the test says so."""

    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


class KeptLog:
    """A logger that keeps its lines: ``warning`` and ``error``."""

    def __init__(self):
        self.lines = []

    def warning(self, text):
        self.lines.append(('warning', text))

    def error(self, text):
        self.lines.append(('error', text))


def _finite(out):
    """Whether every output is finite (what ``messages.outputs_finite`` says)."""
    return bool(np.isfinite(out.flat).all())


@pytest.fixture(scope='module')
def scenario_stepper():
    """One stepper of the default scenario, built once (each test resets it)."""
    return make_stepper(settings_from_values({}).scenario)


def _run(stepper, **values):
    """Return ``(run, loop, clock, log)``: a run of ``values`` on ``stepper`` at its start."""
    st = settings_from_values(values)
    stepper.reset()
    loop = SensedLoop(stepper)
    clock, log = FakeClock(), KeptLog()
    return SimRun(st, stepper, clock, log, loop.present_command, _finite), loop, clock, log


def test_the_run_object_needs_no_rclpy():
    code = ('import sys; import maglev_sim_ros.ros.sim_run; '
            'print(sorted(m for m in sys.modules if m.split(".")[0] == "rclpy"))')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == '[]'


def test_good_steps_are_counted_tracked_and_published_every_publish_every(scenario_stepper):
    run, loop, _, _ = _run(scenario_stepper, mode='fast', publish_rate=250.0)
    published = []
    for _ in range(8):
        out, gaps, fault = run.checked(loop.step, None, run.next_speed())
        assert fault is None
        assert gaps == (min(out.gap.tolist()), max(out.gap.tolist()))
        published.append(run.took(out, gaps))
    assert published == [False, False, False, True] * 2  # every 4th step of 1 ms
    assert run.steps_total == 8 and run.stats.min_gap == pytest.approx(0.0098, abs=1e-3)
    assert run.goes_on()
    # the same steps again from the start give the same digest
    digest = run.stats.digest
    again, loop, _, _ = _run(scenario_stepper, mode='fast', publish_rate=250.0)
    for _ in range(8):
        again.took(*again.checked(loop.step, None, again.next_speed())[:2])
    assert again.stats.digest == digest


def test_the_next_speed_follows_the_ramp_from_the_steppers_speed(scenario_stepper):
    run, loop, _, _ = _run(scenario_stepper, max_acceleration=2.0)
    v0 = scenario_stepper.V
    assert run.next_speed() is None  # at the target: the core keeps its speed
    assert run.parameter_refusal([('speed', v0 + 1.0)]) == ''
    run.apply_parameters([('speed', v0 + 1.0)])
    speeds = []
    for _ in range(3):
        speed = run.next_speed()
        speeds.append(speed)
        run.took(*run.checked(loop.step, None, speed)[:2])
    assert speeds == pytest.approx([v0 + 0.002, v0 + 0.004, v0 + 0.006])
    assert scenario_stepper.V == speeds[-1]
    # a new acceleration limit applies from the next step
    run.apply_parameters([('max_acceleration', 4.0)])
    assert run.settings.max_acceleration == 4.0
    assert run.next_speed() == pytest.approx(speeds[-1] + 0.004)


def test_the_core_s_errors_are_faults_with_their_counters(scenario_stepper):
    run, loop, _, log = _run(scenario_stepper)
    calls = []

    def failing(error):
        def make(currents, speed=None):
            calls.append(currents)
            raise error
        return make

    contact = GapClosedError(0.5, 3, 0.0, np.zeros(8))
    for error, counter, start in ((contact, 'contact_events', 'contact: t = 0.500000 s'),
                                  (NonFiniteStateError(0.5, 'state'), 'divergence_events',
                                   'diverged: t = 0.500000 s: non-finite state'),
                                  (RuntimeError('oops'), '', 'core error: RuntimeError: oops')):
        out, gaps, fault = run.checked(failing(error), None, None)
        assert out is None and gaps == NO_GAPS
        assert fault.counter == counter and fault.text.startswith(start), fault
    # a speed the core refuses is a fault; a command it refuses is counted, and the step is
    # made on the built-in law instead
    assert run.checked(failing(StepInputError('speed')), None, 90.0)[2] == Fault(
        '', 'step input refused: speed')
    calls.clear()
    refused_once = [StepInputError('bad currents')]

    def refuse_then_step(currents, speed=None):
        calls.append(currents)
        if refused_once:
            raise refused_once.pop()
        return loop.step(currents, speed=speed)
    out, gaps, fault = run.checked(refuse_then_step, np.full(8, 25.0), None)
    assert fault is None and out is not None and calls[1] is None
    assert run.counters['commands_rejected'] == 1
    assert ('error', 'step input refused: bad currents') in log.lines
    # outputs that are not finite, or a gap above max_gap, are divergences
    _, _, fault = run.checked(lambda c, speed=None: _with_nan(loop.step(c, speed=speed)),
                              None, None)
    assert fault.counter == 'divergence_events' and 'non-finite output' in fault.text
    run.apply_parameters([('max_gap', 0.0099)])
    _, _, fault = run.checked(loop.step, None, None)
    assert fault.counter == 'divergence_events' and 'levitation lost' in fault.text


def _with_nan(out):
    out.flat[0] = math.nan
    return out


def test_the_fault_policies(scenario_stepper):
    fault = Fault('contact_events', 'contact: magnet 3')
    run, _, _, log = _run(scenario_stepper, on_fault='stop')
    assert run.fault(fault) == 'stop'
    assert run.control.paused and run.control.fault == 'contact: magnet 3'
    assert run.counters['faults'] == run.counters['contact_events'] == 1
    assert run.exit_code == 0 and not run.goes_on()
    assert run.control.request_resume()[0] is False  # reset first
    assert log.lines == [('error', 'contact: magnet 3')]
    run, _, _, _ = _run(scenario_stepper, on_fault='exit')
    assert run.fault(fault) == 'exit' and run.exit_code == EXIT_FAULT and not run.goes_on()
    run, _, _, _ = _run(scenario_stepper, on_fault='reset')
    assert run.fault(fault) == 'reset' and run.control.fault == '' and not run.control.paused
    # the default: exit in a bounded run, stop in an open-ended one
    assert _run(scenario_stepper, duration=1.0)[0].settings.on_fault == 'exit'
    assert _run(scenario_stepper)[0].settings.on_fault == 'stop'


def test_a_reset_takes_the_run_back_to_the_equilibrium(scenario_stepper):
    run, loop, clock, _ = _run(scenario_stepper, on_fault='stop', controller='external',
                               max_acceleration=2.0)
    v0 = scenario_stepper.V
    run.apply_parameters([('speed', v0 + 1.0)])
    for _ in range(5):
        run.took(*run.checked(loop.step, None, run.next_speed())[:2])
    run.fault(Fault('', 'core error: X'))
    run.policy.accept(np.full(8, 20.0))
    run.lockstep.published(5_000_000)
    run.lockstep.offer(5_000_000, 'answer')
    loop.reset()
    run.restarted()
    assert run.counters['resets'] == 1 and run.control.fault == ''
    assert run.ramp.target == v0 and run.next_speed() is None  # back at the start speed
    assert run.lockstep.answer is None and run.policy.last_time is None
    assert run.steps_total == 5  # good steps count across resets


def test_the_key_figures_are_of_the_good_steps_since_the_start_or_the_last_reset(
        scenario_stepper):
    from maglev_sim_ros.core.metrics.comfort import ride_comfort
    from maglev_sim_ros.core.simulation import scenario_kpis
    from test_kpi import assert_kpis_equal
    run, loop, _, _ = _run(scenario_stepper, mode='fast')
    sc, kpis = run.settings.scenario, run.kpis
    dt = sc.simulation.dt
    samples = [scenario_stepper.out.as_dict()]  # the initial state is the first
    for _ in range(60):
        out, gaps, fault = run.checked(loop.step, None, run.next_speed())
        run.took(out, gaps)
        samples.append(out.as_dict())
    gap, current, acc = (np.array([s[k] for s in samples])
                         for k in ('gap', 'current', 'section_acceleration'))
    expect = scenario_kpis(sc, dt, gap, current, acc)
    assert_kpis_equal(kpis.summary(), expect)
    # the diagnostics: the figures at once, every digit; the comfort of the trailing window
    # (here 20 steps) once housekeeping has evaluated it
    t = scenario_stepper.t
    first = kpis.diagnostics(t, 0.02)
    assert first['min_gap_m'] == repr(expect['min_gap_m']) and first['contact'] is False
    assert first['section_1/peak_accel_m_s2'] == repr(expect['peak_car_body_accel_m_s2'])
    assert first['section_1/a_w_m_s2'] == first['comfort_duration_s'] == 'nan'
    kpis.advance()
    later = kpis.diagnostics(t, 0.02)
    window = ride_comfort(acc[-20:, 0], dt)
    assert later['section_1/a_w_m_s2'] == later['max_a_w_m_s2'] == repr(window['a_w_m_s2'])
    assert later['section_1/sperling_wz'] == repr(window['sperling_wz'])
    assert later['comfort_duration_s'] == repr(20 * dt)
    assert later['comfort_window_end_s'] == repr(t)
    final = kpis.diagnostics(t, 0.02, final=True)  # the whole run's, as the summary
    assert final['section_1/mtvv_m_s2'] == repr(expect['sections'][0]['mtvv_m_s2'])
    assert final['comfort_duration_s'] == repr(61 * dt)
    # a contact is a fault, not a sample: the figures say it; a reset starts them anew
    run.fault(Fault('contact_events', 'contact: magnet 3'))
    assert kpis.summary()['contact'] is True and kpis.diagnostics(t, 0.02)['contact'] is True
    loop.reset()
    run.restarted()
    k = kpis.summary()
    assert k['samples'] == 1 and k['contact'] is False and k['min_gap_m'] == min(
        scenario_stepper.out.gap)


def test_the_documented_key_figures_are_the_diagnostics_keys(scenario_stepper):
    import re
    from pathlib import Path
    doc = (Path(__file__).resolve().parents[1] / 'docs' / 'ros_interface.md').read_text()
    part = doc[doc.index('### Key figures'):doc.index('## Modes')]
    documented = {name.replace('<section>', 'section_1')
                  for line in part.splitlines() if line.startswith('| `')
                  for name in re.findall(r'`([a-z_0-9<>/]+)`', line.split('|')[1])}
    run, _, _, _ = _run(scenario_stepper)
    assert set(run.kpis.diagnostics(0.0, 10.0)) == documented


def test_the_command_timeout_rules_with_a_fake_clock(scenario_stepper):
    run, loop, clock, log = _run(scenario_stepper, controller='external', mode='fast',
                                 command_timeout=0.1, on_command_timeout='internal')
    run.policy.start_now()
    assert run.currents_now() is None  # before the first command: the built-in law
    command = np.full(8, 21.0)
    run.policy.accept(command)
    clock.t += 0.05
    assert run.currents_now() is command
    clock.t += 0.2
    assert run.currents_now() is None and run.counters['command_timeouts'] == 1
    assert run.currents_now() is None and run.counters['command_timeouts'] == 1  # once
    assert log.lines == [('warning', 'no current command for 0.1 s: on_command_timeout = '
                                     'internal')]
    run.apply_parameters([('on_command_timeout', 'stop')])
    run.policy.accept(command)
    assert run.currents_now() is command  # fresh again: the timeout is over
    clock.t += 0.5
    run.currents_now()
    assert run.control.paused and run.control.pause_reason == 'command timeout'
    assert run.counters['command_timeouts'] == 2
    run, *_ = _run(scenario_stepper, mode='fast')  # internal controller: never a command
    assert run.currents_now() is None


def test_lockstep_waits_and_timeouts(scenario_stepper):
    run, loop, clock, log = _run(scenario_stepper, mode='lockstep', controller='external',
                                 lockstep_timeout=0.5, command_timeout=0.1,
                                 on_command_timeout='hold')
    run.lockstep.published(0)
    assert run.lockstep_wait() == STARTUP_TIMEOUT  # step 0 also waits for discovery
    paused, held = run.lockstep_timed_out(STARTUP_TIMEOUT)
    assert not paused and np.array_equal(held, loop.present_command())  # hold, before any
    assert run.counters['command_timeouts'] == 1 and run.policy.timed_out
    run.took(*run.checked(loop.step, held, None)[:2])
    run.lockstep.published(1_000_000)
    assert run.lockstep_wait() == 0.1  # the controller is presumed gone
    run.lockstep.offer(1_000_000, 'the answer')
    clock.t += 0.003
    assert run.lockstep.ready() and run.lockstep_answer() == 'the answer'
    assert not run.policy.timed_out and run.lockstep.max_wait == pytest.approx(0.003)
    assert run.lockstep_wait() == 0.5  # the full wait again
    run.apply_parameters([('on_command_timeout', 'stop')])
    assert run.lockstep_timed_out(0.5) == (True, None) and run.control.paused
    run.resumed()
    assert not run.policy.timed_out


def test_run_time_parameters_are_refused_with_a_reason(scenario_stepper):
    run, *_ = _run(scenario_stepper)
    target = run.ramp.target
    assert 'max_speed' in run.parameter_refusal([('max_speed', target - 1.0)])
    # a lower speed set in the same call is the target the limit is checked against
    assert run.parameter_refusal([('speed', target - 2.0), ('max_speed', target - 1.0)]) == ''
    limit = scenario_stepper.guideway_speed_limit
    assert run.parameter_refusal([('max_speed', limit + 1.0)]) == (
        f'max_speed: must be <= {limit:g} m/s, the fastest the solver steps at this dt')
    run.apply_parameters([('publish_rate', 500.0), ('controller', 'external')])
    assert run.settings.publish_every == 2 and run.settings.controller == 'external'


def test_wall_time_and_the_real_time_factor_with_a_fake_clock(scenario_stepper):
    run, loop, clock, _ = _run(scenario_stepper, diagnostics_period=1.0)
    assert run.wall_elapsed(clock()) == 0.0
    run.loop_started()
    for _ in range(4):
        run.took(*run.checked(loop.step, None, None)[:2])
    clock.t += 0.002
    assert not run.diagnostics_due(clock.t) and run.wall_elapsed(clock.t) == pytest.approx(0.002)
    assert run.rate_since_last(clock.t) == pytest.approx(4 * 0.001 / 0.002)
    clock.t += 1.0
    assert run.diagnostics_due(clock.t) and run.rate_since_last(clock.t) == 0.0
    run.loop_ended()
    clock.t += 5.0
    assert run.wall_s == pytest.approx(1.002) and run.wall_elapsed(clock.t) == run.wall_s


def test_a_single_step_or_the_end_stops_the_steps_made_ahead(scenario_stepper):
    run, loop, _, _ = _run(scenario_stepper, duration=0.003, mode='fast')
    assert run.goes_on()
    run.control.request_pause()
    assert not run.goes_on()  # a single step while paused: none made ahead of it
    run.control.request_resume()
    for _ in range(3):
        run.took(*run.checked(loop.step, None, None)[:2])
    assert scenario_stepper.n_steps == 3 and not run.goes_on()  # the end
