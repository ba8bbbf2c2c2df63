"""
The pacing of the ``sim`` node's steps: realtime deadlines, fast, lockstep answers.

One job: when the next step of the node's loop runs, and what it waits for.
:class:`Pacing` gives, for each step, the currents to step with (None: the built-in law) or
:data:`SKIP` (no step now): realtime sleeps to the step's absolute deadline and measures its
lateness, fast reads the command queues at most every :data:`FAST_DRAIN_PERIOD`, lockstep
waits for the answer to the last published state. Which currents a step uses is the run's
rule (:class:`.sim_run.SimRun`: the command policy, the lockstep bookkeeping); the messages
come through the intake (:class:`.intake.Intake`), the waits on the node's wait set, and
housekeeping (:class:`Housekeeping`) runs when it is due, also inside a long wait. Before
step 0 (:meth:`Pacing.start`): lockstep's wait for a controller, the realtime warm-up.
"""

from __future__ import annotations

import time

from .run_logic import LatenessStats
from .threads import idle_receive_threads

SKIP = object()  # a pacing function's "no step now"
HOUSEKEEPING_PERIOD = 0.05  # s of wall time between service/parameter processing
FAST_DRAIN_PERIOD = 0.001  # s of wall time between reads of the command queues, mode fast
SPIN_MARGIN = 0.0002  # s: realtime sleeps until this long before a deadline, then spins
WARM_UP_WALL = 3.0  # s: realtime's longest warm-up of the core's per-span operator cache


def sleep_until(t: float) -> None:
    """
    Sleep until ``time.perf_counter() >= t``.

    ``time.sleep`` to ``SPIN_MARGIN`` before it (its wake-up is ~0.1 ms late), then a
    short spin.
    """
    r = t - time.perf_counter()
    if r > SPIN_MARGIN:
        time.sleep(r - SPIN_MARGIN)
    while time.perf_counter() < t:
        pass


class Housekeeping:
    """
    When the node's housekeeping is next due, and the work: ``work(now)``.

    :attr:`due` is the ``time.perf_counter()`` at which it is; :meth:`run` does the work
    and makes the next visit due :data:`HOUSEKEEPING_PERIOD` later.
    """

    def __init__(self, work, period: float = HOUSEKEEPING_PERIOD):
        """Do ``work(now)`` every ``period`` s of wall time, from the first call on."""
        self._work = work
        self._period = float(period)
        self.due = 0.0

    def run(self, now: float) -> None:
        """Do the work now (``now``: ``time.perf_counter()``)."""
        self._work(now)
        self.due = now + self._period


class _Paused(Exception):
    """Raised inside the lockstep wait when the run is paused, reset or stopped meanwhile."""


class Pacing:
    """
    When the next step of the run ``run`` (a :class:`.sim_run.SimRun`) is made, and how.

    ``intake``: the node's :class:`.intake.Intake`; ``waiter``: its wait on the command
    subscriptions (``wait(timeout_s)``); ``housekeeping``: its :class:`Housekeeping`;
    ``log``: its logger.
    """

    def __init__(self, run, intake, waiter, housekeeping, log):
        """Pace ``run`` in its settings' mode (realtime, fast or lockstep)."""
        mode = run.settings.mode
        self._run, self._intake, self._waiter, self._log = run, intake, waiter, log
        self._housekeeping = housekeeping
        self._dt = run.settings.dt
        self.currents = {'lockstep': self._lockstep_currents, 'fast': self._fast_currents,
                         'realtime': self._realtime_currents}[mode]
        self.max_lateness = 0.0  # s
        # realtime: lateness of each step (s) in a fixed histogram (bounded memory)
        self.lateness = LatenessStats() if mode == 'realtime' else None
        self._anchor_wall, self._anchor_step = 0.0, 0  # realtime: deadline of step 0
        self._next_drain = 0.0

    def lateness_summary(self) -> dict:
        """
        Return realtime's lateness for the summary: ``p99_lateness_ms``, ``drift_ms``.

        Empty in the other modes, or before a step.
        """
        lat = self.lateness
        if lat is None or not lat.count:
            return {}
        return {'p99_lateness_ms': lat.percentile(99.0) * 1e3, 'drift_ms': lat.last * 1e3}

    def reanchor(self) -> None:
        """Restart realtime's deadline sequence from now (after start, pause or reset)."""
        self._anchor_wall = time.perf_counter()
        self._anchor_step = self._run.steps_total

    def start(self, stepper, peers_ready, spin_once, stop_requested) -> None:
        """
        Before step 0, by mode: lockstep waits for a controller, realtime warms up.

        Lockstep waits until ``peers_ready()`` (a controller is connected both ways) or
        ``stop_requested()``, serving the node by ``spin_once(timeout_s)`` meanwhile;
        realtime warms ``stepper`` up (:meth:`_warm_up`) and, with ``receive_priority:
        idle``, puts the DDS receive threads at idle priority.
        """
        st = self._run.settings
        if st.mode == 'lockstep':
            while not stop_requested():
                if peers_ready():
                    return
                self._log.info('lockstep: waiting for a controller on commands and '
                               'magnet_states', throttle_duration_sec=5.0)
                spin_once(0.05)
        elif st.mode == 'realtime':
            self._warm_up(stepper)
            if st.receive_priority == 'idle':
                n = idle_receive_threads()
                self._log.info(f'{n} DDS receive threads at idle priority')

    def _warm_up(self, stepper) -> None:
        """
        Realtime: fill the core's per-span operator cache before the first deadline.

        At constant speed the moving-frame guideway repeats every span and the core keeps
        the operator of each phase; until one span has been stepped, each step also builds
        its operator (about three times a cached step), so a cold start falls ~0.1 s behind
        its deadlines and needs seconds to catch up. See ``CoupledStepper.warm_up``.
        """
        try:
            stepper.warm_up(WARM_UP_WALL)
        except Exception as exc:  # a failed warm-up only leaves the cache cold
            self._log.warning(f'realtime warm-up skipped: {exc}')

    def _await_lockstep_command(self):
        """
        Lockstep: return the currents answering the pending step, or the timeout policy's.

        Each step waits up to ``lockstep_timeout`` for its answer; after a timeout, only
        ``command_timeout`` per step until an answer arrives again (:class:`.Lockstep`).
        """
        run, hk = self._run, self._housekeeping
        ls, ctl = run.lockstep, run.control
        timeout = run.lockstep_wait()
        deadline = time.perf_counter() + timeout
        while not ls.ready():
            now = time.perf_counter()
            if now >= hk.due:
                hk.run(now)
                if ctl.interrupted:
                    raise _Paused()
            elif not self._intake.take_one():
                if now >= deadline:
                    paused, currents = run.lockstep_timed_out(timeout)
                    if paused:
                        raise _Paused()
                    return currents
                self._waiter.wait(min(deadline, hk.due) - now)
        return run.lockstep_answer()

    def _lockstep_currents(self, now: float, once: bool):
        """Lockstep: return the answer to the last published state, or the held currents."""
        ls = self._run.lockstep
        if ls.answer_due:
            try:
                self._await_lockstep_command()
            except _Paused:
                if once:
                    self._run.control.requeue_step()
                return SKIP
        # unpublished steps (publish_rate below the step rate) hold the currents
        return ls.held

    def _realtime_currents(self, now: float, once: bool):
        """Realtime: sleep until the step's deadline, take the commands, measure lateness."""
        run = self._run
        dt = self._dt
        due = self._housekeeping.due
        deadline = self._anchor_wall + (run.steps_total - self._anchor_step + 1) * dt
        if deadline > due:
            sleep_until(due)
            return SKIP  # housekeeping is due before this step's deadline
        # Commands are only read at the step's start (zero-order hold), so the idle time is
        # a plain sleep, not a wait set (an rcl wait costs ~0.1 ms of CPU even when nothing
        # is ready), and one drain just before the step.
        sleep_until(deadline)
        self._intake.take_newest()
        lateness = time.perf_counter() - deadline
        self.lateness.add(lateness)
        self.max_lateness = max(self.max_lateness, lateness)
        if lateness > dt:
            run.counters['late_steps'] += 1
        currents = run.currents_now()
        return SKIP if run.control.paused and not once else currents

    def _fast_currents(self, now: float, once: bool):
        """Fast: return the held command; the queues are read every ``FAST_DRAIN_PERIOD``."""
        # two empty takes cost ~5 us, 5 % of a fast step; commands are held anyway
        if now >= self._next_drain:
            self._intake.take_newest()
            self._next_drain = now + FAST_DRAIN_PERIOD
        run = self._run
        currents = run.currents_now()
        return SKIP if run.control.paused and not once else currents
