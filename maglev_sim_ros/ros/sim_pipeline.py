"""
The sim node's core in a process of its own, one step ahead (parameter ``pipeline``).

One job: in fast mode, run the node's steps through a
:class:`~maglev_sim_ros.core.sensing.loop_process.LoopProcess`, so that the core computes step
``k + 1`` on one CPU while the node checks, records and publishes step ``k`` on the other:
:class:`PipelinedStepping`, the second implementation of the node's stepping interface
(:mod:`.stepping`; :func:`start_stepping` chooses between the two).
A step of the node is then the longer of the two instead of their sum (while the speed
changes about 0.10 ms against 0.14 ms on the 2-CPU development machine).

What stays the same: the published and recorded messages, bit for bit (the worker runs the
same code on the same inputs from the same start; ``test_ros_pipeline.py`` compares the
run's digest with one stepped in the node), the counters, the fault policy, pause, single
steps, reset and the scene.

What changes:

- A step's inputs are taken one step earlier: the speed from the step before (as in the
  node's own stepping), the coil currents as the node held them when the step before was
  collected; fast mode reads its command queues only every few milliseconds anyway.
- A step in flight when the node pauses is the next one collected (by ``step`` or after
  ``resume``); one in flight at a reset is dropped.
- The node's own stepper becomes a *mirror*: its outputs, time, position, speed and step
  count are the worker's after each step (what the node reads); the scene asks the worker
  for the vehicle's displacements and the guideway's deflection with the next step.
- If the worker process ends or stops answering, the step is a fault, a core error; the
  stepping is then ``gone``, and the node goes back to the static equilibrium (a reset)
  and steps in its own process from then on; the fault policy then applies as to any
  fault.

Where it applies (:func:`pipeline_use`): mode ``fast``, any sensors and coils (the worker
steps the same sensed loop and sends the sensed outputs and the coils' last command back), a
machine that can (:func:`~maglev_sim_ros.core.sensing.loop_process.available`: two CPUs or more),
and with ``pipeline: auto`` (the default) a run of :data:`MIN_DURATION` or more (or
unbounded: the worker takes about two seconds to start, beside the node's own start) and,
while recording, at least :data:`CPUS_WITH_RECORDING` CPUs: the node, the core and the
recording's writer process each want one (on two, a recorded fast run was slower
pipelined, real-time factor 6.0-7.0 against 7.2-7.4). ``always`` drops those two
conditions, ``never`` steps in the node's process.
"""

from __future__ import annotations

from types import SimpleNamespace

from .sim_run import Fault, NO_GAPS
from .stepping import LocalStepping
from ..core.sensing.loop_process import (available, CoreProcessError, LoopProcess, LoopSpec,
                                         usable_cpus)

#: s of sim time: shorter bounded runs step in the node's process
MIN_DURATION = 5.0
#: CPUs ``auto`` needs to pipeline a recorded run: the node, the core, the writer
CPUS_WITH_RECORDING = 3
LOG_THROTTLE = 1.0  # s: the fall-back is logged at most once per second


def pipeline_use(st, cpus: int | None = None) -> tuple[bool, str]:
    """
    Return ``(True, '')`` where the settings ``st`` pipeline, else ``(False, why)``.

    ``cpus``: the CPUs the node may use (default: this process's, :func:`usable_cpus`).
    """
    if st.pipeline == 'never':
        return False, 'pipeline never'
    if st.faults is not None:  # their events are the node's to publish
        return False, 'faults scheduled'
    if st.mode != 'fast':
        return False, f'mode {st.mode}'
    cpus = usable_cpus() if cpus is None else cpus
    if st.pipeline == 'auto':
        if 0.0 < st.duration < MIN_DURATION:
            return False, f'duration below {MIN_DURATION:g} s'
        if st.record and cpus < CPUS_WITH_RECORDING:
            return False, (f'recording on {cpus} CPUs: the writer needs one of its own '
                           f'({CPUS_WITH_RECORDING} or more pipeline a recorded run)')
    return available()


def start_stepping(st, travel, stepper, loop, run, log):
    """
    Return the node's stepping: a :class:`PipelinedStepping` where it applies, else local.

    ``st``: the settings; ``travel``: the route length (m) the stepper meshes, or None;
    ``stepper`` and ``loop``: the node's stepper and sensed loop (the pipeline's mirror);
    ``run``: the :class:`.SimRun` (its ``checked`` and ``goes_on`` rules); ``log``: the
    node's logger.
    """
    use, why = pipeline_use(st)
    if use:
        try:
            return PipelinedStepping(
                LoopSpec(st.scenario, travel, st.kernel, st.sensor, st.actuator),
                stepper, loop, run.checked, run.goes_on, log)
        except (CoreProcessError, OSError) as exc:
            why = f'could not start: {exc}'
            log.warning(f'pipeline: {why}; stepping in this process')
    return LocalStepping(loop, run.checked, why)


class PipelinedStepping:
    """
    The node's steps through a loop process (module docstring): the stepping interface.

    ``stepper`` and ``loop`` are the node's, its mirror of the worker's; ``check`` is the
    run's :meth:`.SimRun.checked`, ``goes_on()`` says whether the run goes on after a step
    (a step is then submitted ahead), ``log`` is the node's logger.
    """

    pipelined = True
    status = 'on'  # the diagnostics' and the summary's pipeline

    def __init__(self, spec: LoopSpec, stepper, loop, check, goes_on, log):
        """Start the worker from ``spec`` (it builds its loop meanwhile)."""
        self.proc = LoopProcess(spec)
        self._stepper, self._loop = stepper, loop
        self._check, self._goes_on, self._log = check, goes_on, log
        self._currents = self._speed = None  # the step in flight's inputs (A, m/s)
        self._next = None  # the currents of the step to submit ahead
        self._speed_rule = None  # the run's speed rule of the step in progress
        self._want_scene = self._scene_asked = False
        self._snapshot = None  # the worker's last snapshot taken in
        self._scene = None  # the view of it, until scene_source gives it away
        self.gone = False  # the worker cannot be used any more
        self.note = ''  # why not (the summary's pipeline)

    def start(self) -> None:
        """Wait until the worker is ready (before step 0); else it is gone."""
        try:
            self.proc.wait_ready()
        except CoreProcessError as exc:
            self._drop(f'could not start: {exc}')

    def step(self, currents, speed):
        """
        Take the step in flight (submitting it first if none is): the stepping interface.

        The next step, on ``currents`` (A, or None) at ``speed()``, is submitted as soon as
        this one's state is known and before its outputs are handed back, unless the run
        does not go on (a single step, a pause, the end) or the step faulted in the core.
        If the worker is found gone, the step is a fault (a core error) and :attr:`gone`
        is set.
        """
        self._next, self._speed_rule = currents, speed
        if not self.proc.in_flight:
            self._submit(currents, speed())
        out, gaps, fault = self._check(self._collect, self._currents, self._speed)
        dead = self.proc.dead
        if dead:
            self._drop(f'fell back: {dead}')
            if fault is None:  # collected, but the next step could not be submitted
                return None, NO_GAPS, Fault('', f'core error: CoreProcessError: {dead}')
        return out, gaps, fault

    def reset(self):
        """Reset the worker's loop (a step in flight is dropped); the mirror's outputs."""
        self._want_scene = self._scene_asked = False
        try:
            return self.proc.reset(self._stepper.out, self._stepper, self._loop)
        except CoreProcessError as exc:
            self._drop(f'fell back: {exc}')
            return self._loop.reset()  # the node's own stepper, to the same start

    def scene_source(self):
        """
        Return the view of the worker's last snapshot for the scene, once; else None.

        None asks for a snapshot with the next step submitted: the scene is drawn when it
        comes.
        """
        view, self._scene = self._scene, None
        if view is None:
            self._want_scene = not self._scene_asked
        return view

    def close(self) -> None:
        """Stop the worker."""
        self.proc.close()

    # ------------------------------------------------------------------ plumbing
    def _submit(self, currents, speed) -> None:
        """Submit the next step: ``currents`` (A, or None) and ``speed`` (m/s, or None)."""
        self._currents, self._speed = currents, speed
        try:
            self.proc.submit(currents, speed, self._want_scene)
        except CoreProcessError:
            return  # the collect raises it as the step's fault
        self._scene_asked |= self._want_scene
        self._want_scene = False

    def _collect(self, currents, speed=None):
        """Collect the step in flight for ``checked`` (a refused command's retry: submit anew)."""
        proc = self.proc
        if not proc.in_flight:  # the retry with the built-in law
            proc.submit(currents, speed)
        out = proc.collect(self._stepper.out, self._stepper, self._submit_next, self._loop)
        snap = proc.snapshot
        if snap is not None and snap is not self._snapshot:  # a new one came with the step
            self._snapshot = snap
            self._scene = self._scene_view(*snap)
            self._scene_asked = False
        return out

    def _submit_next(self) -> None:
        """Submit the next step, if the run goes on, from the mirror's state (collect)."""
        if self._goes_on():
            self._submit(self._next, self._speed_rule())

    def _scene_view(self, q, field_x, field_w):
        """Return what :func:`.scene.snapshot` reads, from the worker's snapshot."""
        st = self._stepper
        return SimpleNamespace(out=st.out, vehicle=st.vehicle, scenario=st.scenario, h0=st.h0,
                               t=st.t, s=st.s, V=st.V, q=q,
                               deflection_field=lambda: (field_x, field_w))

    def _drop(self, note: str) -> None:
        """Stop using the worker (``note`` says why, in the summary); log it."""
        self.note = note
        self.gone = True
        self._log.error(f'pipeline: {note}; the core steps in this process from now on',
                        throttle_duration_sec=LOG_THROTTLE)
        self.proc.close()
