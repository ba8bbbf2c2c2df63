"""
The ``sim`` node's run: its state and its rules, in one object without rclpy.

One job: know what the run is and decide what happens next, whatever steps the core and
whatever carries the messages. :class:`SimRun` owns

- the settings in force (:class:`.params.SimSettings`; run-time parameter changes replace
  them here, :meth:`SimRun.apply_parameters`),
- the counters (:data:`.run_logic.COUNTERS`; the node's parts raise the counters of their
  own events in this one table: the intake its inputs', the pacing ``late_steps``),
- the speed ramp, the run statistics (peaks, digest), the run control (pause, single steps,
  reset and stop requests, the fault), the lockstep bookkeeping and the command policy
  (:mod:`.run_logic`),
- the run's key figures (:class:`.kpi_report.KpiReport`: fed the true outputs of the initial
  state and of every good step, started anew by a reset),
- the count of good steps (``steps_total``, across resets), the exit code and the step
  loop's wall time.

Its rules: what a step is (:meth:`SimRun.checked`: a good step, a command the core refuses,
or a fault and its counter), what a good step means (:meth:`SimRun.took`: counted, tracked,
published or not) and what a fault means (:meth:`SimRun.fault`: the ``on_fault`` policy),
the speed of the next step (:meth:`SimRun.next_speed`) and whether the run goes on after a
step (:meth:`SimRun.goes_on`: a step may be made ahead), the currents a step uses by the
command-timeout rules (:meth:`SimRun.currents_now`, and lockstep's
:meth:`SimRun.lockstep_timed_out`), what a reset and a resume do to the run, which run-time
parameter changes are refused, and the real-time factor of the diagnostics.

The core's own state (time, position, speed, step count, outputs) is the stepper's, and is
read there, never copied: in fast mode's pipeline the stepper is the mirror that
:mod:`.sim_pipeline` keeps. The speed the next step starts from is the stepper's ``V``.

Tested with a fake clock and fake steps (``test_sim_run.py``); the node
(:mod:`.sim_node`) is the ROS glue around it.
"""

from __future__ import annotations

import collections
import dataclasses
from typing import NamedTuple

from .kpi_report import KpiReport
from .params import check_runtime_change, runtime_settings
from .run_logic import (CommandPolicy, COUNTERS, Lockstep, RunControl, RunStats, SpeedRamp,
                        ThrottledLog)
from ..core.step.speed_profile import SpeedFollower
from ..core.step.stepper import GapClosedError, SimulationError, StepInputError

EXIT_FAULT = 3  # on_fault = exit: the run ended at a fault (the summary names it)
STARTUP_TIMEOUT = 5.0  # s: lockstep's first command may take this long (discovery)
LOG_THROTTLE = 1.0  # s: each kind of bad input or fault is logged at most once per second
NO_GAPS = (0.0, 0.0)  # the gap extremes of a step that faulted


class Fault(NamedTuple):
    """A step that failed: the counter it raises beside ``faults`` ('' for none), its text."""

    counter: str
    text: str


def speed_ramp(st, position: float) -> SpeedRamp:
    """Return the run's speed ramp: to ``st.speed``, or along its trip from ``position`` (m)."""
    trip = None if st.speed_profile is None else SpeedFollower(
        st.speed_profile, st.max_acceleration, st.deceleration, st.dt)
    return SpeedRamp(st.speed, trip, position)


class SimRun:
    """
    The run's state and rules (module docstring).

    ``settings``: the run's :class:`.params.SimSettings`; ``stepper``: the core stepper (or
    its mirror), read for time ``t`` (s), position ``s`` (m), speed ``V`` (m/s),
    ``n_steps``, ``out`` and ``guideway_speed_limit``; ``clock``: seconds, monotonic
    (``time.perf_counter`` in the node, a fake one in tests); ``log``: an object with
    ``warning(text)`` and ``error(text)`` (the node's logger), each kind of message at most
    once per :data:`LOG_THROTTLE` s; ``present()``: the coil command in use, what ``hold``
    keeps before any command; ``finite(out)``: whether a step's outputs are all finite
    (:func:`.messages.outputs_finite`).
    """

    def __init__(self, settings, stepper, clock, log, present, finite):
        """Start the run at the stepper's present state (step 0)."""
        self.settings = settings
        self.stepper = stepper
        self.clock = clock
        self._present = present
        self._finite = finite
        # a call site each: rclpy's logger refuses two severities from one line
        self._warn = ThrottledLog(lambda text: log.warning(text), LOG_THROTTLE, clock).warn
        self._error = ThrottledLog(lambda text: log.error(text), LOG_THROTTLE, clock).warn
        self._n_end = settings.n_steps  # the run's length in steps (0: open-ended)
        self.counters = collections.OrderedDict((k, 0) for k in COUNTERS)
        self.ramp = speed_ramp(settings, stepper.s)  # the target speed, or a trip
        self.stats = RunStats()  # peaks and digest of the run's outputs
        self.kpis = KpiReport(settings)  # the key figures since the start or the last reset
        self._track_kpis = self.kpis.tracker.add
        self.control = RunControl()  # pause, single steps, reset and stop, the fault
        self.lockstep = Lockstep(clock, STARTUP_TIMEOUT)
        self.policy = CommandPolicy(clock)  # external currents, timeouts
        self.steps_total = 0  # good steps since the start, across resets
        self.exit_code = 0  # EXIT_FAULT once a fault ends the run (on_fault = exit)
        self.wall_s = 0.0  # s of wall time the step loop ran, once it has ended
        self._t_start = None  # clock() when the step loop started
        self._last_rate = (clock(), 0)  # (clock, steps_total) of the last diagnostics
        self.stats.track(stepper.out)
        self._track_kpis(stepper.out)

    # ------------------------------------------------------------------ a step
    def next_speed(self):
        """Return the speed (m/s; None: keep it) at the end of the next step, by the ramp."""
        st, stepper = self.settings, self.stepper
        v = stepper.V
        self.ramp.follow(stepper.t, stepper.s, v)
        return self.ramp.next_speed(v, st.max_acceleration, st.dt, st.deceleration)

    def goes_on(self) -> bool:
        """
        Say whether the run goes on after the step just made: no pause, no exit, not the end.

        A single step is made while paused: none follows it.
        """
        n_end = self._n_end
        return not (self.control.paused or self.exit_code
                    or (n_end and self.stepper.n_steps >= n_end))

    def checked(self, make, currents, speed):
        """
        Make one step by ``make(currents, speed=speed)``: ``(outputs, gap extremes, fault)``.

        ``currents``: the coil command (A, or V; None: the built-in law); ``speed``: m/s, or
        None. A good step gives its true outputs, their smallest and largest gap (m) and
        fault None; a fault gives ``(None, NO_GAPS, Fault)``: contact (a gap closed),
        diverged (the core's divergence, a non-finite output, a gap above ``max_gap``), a
        speed the core refuses, or any other error of the core. A command the core refuses
        is counted (``commands_rejected``) and the step made on the built-in law instead.
        """
        try:
            out = make(currents, speed=speed)
        except StepInputError as exc:  # checked before; keep running on the built-in law
            if currents is None:  # not the currents: a speed the core refuses is a fault
                return None, NO_GAPS, Fault('', f'step input refused: {exc}')
            self.counters['commands_rejected'] += 1
            self._error('refused', f'step input refused: {exc}')
            return self.checked(make, None, speed)
        except GapClosedError as exc:
            return None, NO_GAPS, Fault('contact_events', f'contact: {exc}')
        except SimulationError as exc:
            return None, NO_GAPS, Fault('divergence_events', f'diverged: {exc}')
        except Exception as exc:  # anything else the core raises must not end the node
            return None, NO_GAPS, Fault('', f'core error: {type(exc).__name__}: {exc}')
        if not self._finite(out):
            return None, NO_GAPS, Fault('divergence_events',
                                        f'diverged: non-finite output at t = {out.t:.6f} s')
        gaps = out.gap.tolist()  # Python floats: min and max a third of NumPy's reduce
        gmax = max(gaps)
        if gmax > self.settings.max_gap:
            return None, NO_GAPS, Fault('divergence_events', (
                f'diverged: gap {gmax * 1e3:.3f} mm > max_gap at t = {out.t:.6f} s '
                f'(levitation lost)'))
        return out, (min(gaps), gmax), None

    def took(self, out, gaps) -> bool:
        """
        Count and track a good step's outputs ``out`` (gap extremes ``gaps``, m).

        The run statistics and the key figures take it in. Returns whether the step's state
        is published (every ``publish_every``-th step; the others publish only ``clock``).
        """
        self.steps_total += 1
        if out.currents_clipped:
            self.counters['currents_clipped'] += out.currents_clipped
        self.stats.track(out, gaps)
        self._track_kpis(out)
        return self.stepper.n_steps % self.settings.publish_every == 0

    def fault(self, fault: Fault) -> str:
        """
        Count and log ``fault``, apply the fault policy; return it: reset, exit or stop.

        ``exit`` sets the exit code (the loop ends before the next step), ``stop`` pauses
        the run until a reset; ``reset`` is the caller's to do (:meth:`restarted`).
        """
        if fault.counter:
            self.counters[fault.counter] += 1
        if fault.counter == 'contact_events':  # the key figures' contact (no sample shows it)
            self.kpis.contact()
        self.counters['faults'] += 1
        self._error('fault', fault.text)
        policy = self.settings.on_fault
        if policy != 'reset':
            self.control.faulted(fault.text, pause=policy != 'exit')
            if policy == 'exit':
                self.exit_code = EXIT_FAULT
        return policy

    def restarted(self) -> None:
        """Take the run back to the static equilibrium the stepper was reset to (new figures)."""
        out = self.stepper.out
        self.counters['resets'] += 1
        self.control.restarted()
        self.ramp.hold(out.speed)
        self.lockstep.reset()
        self.policy.restart()
        self.stats.track(out)
        self.kpis.restart(out)

    # ------------------------------------------------------------------ commands
    def currents_now(self):
        """
        Realtime and fast: return the currents of a step now (None: the built-in law).

        The external command held, by the timeout rules (:class:`.run_logic.CommandPolicy`);
        a new timeout is counted and logged, and with ``on_command_timeout: stop`` pauses
        the run.
        """
        st = self.settings
        if st.controller != 'external':
            return None
        currents, newly_timed_out = self.policy.currents(
            st.command_timeout, st.on_command_timeout, self._present)
        if newly_timed_out:
            self.counters['command_timeouts'] += 1
            self._warn('timeout', lambda: (
                f'no current command for {st.command_timeout} s: on_command_timeout = '
                f'{st.on_command_timeout}'))
            if st.on_command_timeout == 'stop':
                self.control.pause('command timeout')
        return currents

    def lockstep_wait(self) -> float:
        """Lockstep: start the wait for the pending answer; return its length (s)."""
        st = self.settings
        return self.lockstep.wait_timeout(self.policy.timed_out, st.command_timeout,
                                          st.lockstep_timeout, self.steps_total == 0)

    def lockstep_answer(self):
        """Lockstep: take the answer that ended the wait (its currents, A)."""
        self.policy.answered()
        return self.lockstep.take()

    def lockstep_timed_out(self, timeout: float):
        """
        Lockstep: count a wait of ``timeout`` s that had no answer; ``(paused, currents)``.

        ``on_command_timeout: stop`` pauses the run (no step); otherwise the policy's
        currents are held until the next answer.
        """
        st = self.settings
        self.counters['command_timeouts'] += 1
        self.policy.time_out()
        self._warn('lockstep timeout', lambda: (
            f'lockstep: no command for stamp {self.lockstep.pending_ns} ns within '
            f'{timeout} s: on_command_timeout = {st.on_command_timeout}'))
        if st.on_command_timeout == 'stop':
            self.control.pause('command timeout')
            return True, None
        currents = self.policy.timeout_currents(st.on_command_timeout, self._present)
        self.lockstep.hold(currents)
        return False, currents

    def resumed(self) -> None:
        """After ``resume`` or ``step``: the next answer gets the full wait."""
        self.policy.clear_timeout()

    # ------------------------------------------------------------------ parameters
    def parameter_refusal(self, changes) -> str:
        """
        Return why run-time parameter ``changes`` are refused ('' if they are accepted).

        ``changes``: ``(name, value)`` pairs, set together; a ``speed`` among them is the
        target the others are checked against.
        """
        target = self.ramp.target
        for name, value in changes:
            if name == 'speed' and isinstance(value, float):
                target = value
        limit = self.stepper.guideway_speed_limit
        for name, value in changes:
            reason = check_runtime_change(name, value, self.settings, target)
            if not reason and name == 'max_speed' and value > limit:
                reason = (f'max_speed: must be <= {limit:g} m/s, the fastest the solver '
                          f'steps at this dt')
            if reason:
                return reason
        return ''

    def apply_parameters(self, changes) -> None:
        """Apply accepted ``(name, value)`` changes: a new target speed, new run options."""
        for name, value in changes:
            if name == 'speed':
                self.ramp.command(value)  # a new speed ends a trip
        new = runtime_settings(dict(changes), self.settings)
        if new:
            self.settings = st = dataclasses.replace(self.settings, **new)
            self.ramp.set_limits(st.max_acceleration, st.deceleration)

    # ------------------------------------------------------------------ wall time
    def loop_started(self) -> None:
        """Note that the step loop starts now: its wall time counts from here."""
        self._t_start = self.clock()

    def loop_ended(self) -> None:
        """Note that the step loop has ended: its wall time is final (:attr:`wall_s`)."""
        self.wall_s = self.clock() - (self._t_start or 0.0)

    def wall_elapsed(self, now: float) -> float:
        """
        Return the wall time (s) the step loop has run at ``now``: the summary's ``wall_s``.

        Published in the diagnostics (``wall_s``, with every digit), so that a recording
        gives the run's real-time factor exactly (``analyze``).
        """
        if self.wall_s > 0.0:
            return self.wall_s
        return now - self._t_start if self._t_start is not None else 0.0

    def diagnostics_due(self, now: float) -> bool:
        """Say whether ``diagnostics_period`` s have passed since the last diagnostics."""
        return now - self._last_rate[0] >= self.settings.diagnostics_period

    def rate_since_last(self, now: float) -> float:
        """Return the real-time factor since the last call (diagnostics), and start anew."""
        wall0, steps0 = self._last_rate
        rtf = ((self.steps_total - steps0) * self.settings.dt / (now - wall0)
               if now > wall0 else 0.0)
        self._last_rate = (now, self.steps_total)
        return rtf
