"""
``sim``: the maglev simulator node (node name ``maglev_sim``).

The ROS glue around the run: parameters become a core scenario once (:mod:`.params`,
:mod:`.sim_setup`); the run's state and rules are one object without rclpy
(:class:`.sim_run.SimRun`: counters, speed ramp, statistics, pause/step/reset, lockstep
bookkeeping, command policy, what a good step and a fault mean); the core steps through
one stepping interface (:mod:`.stepping`), in this process or, in fast mode, in a process
of its own one step ahead (:mod:`.sim_pipeline`); :mod:`.messages` converts its outputs,
:class:`.sim_publishing.Publishing` sends them, :mod:`.sim_recording` records. The node
owns the ROS side: the topics, the services and parameter callbacks, the loop, the
diagnostics and the summary, and what a reset and a fault do on that side; :mod:`.intake`
takes the messages, :mod:`.sim_pacing` says when a step runs. The interface (topics, QoS,
lockstep protocol) is written down in docs/ros_interface.md.

One step (:meth:`MaglevSimNode._run`): the pacing gives the currents (the run's command
policy, or lockstep's answer, from the messages the intake took); the stepping makes the
step at the run's next speed and hands back ``(outputs, gaps, fault)``; a fault goes to
the run's fault policy (:meth:`MaglevSimNode._faulted`), a good step to :meth:`.SimRun.took`,
which says whether its state is published (all state topics) or only ``clock``.

All topic names are relative (``clock`` and ``diagnostics`` too), so ``-r __ns:=/train2``
runs a second simulator beside the first; in the root namespace they are ``/clock`` and
``/diagnostics``.

Loop and wait strategy
    The node runs its own loop (:meth:`MaglevSimNode.run_loop`) instead of ``rclpy.spin``:
    the hot path waits on the two command subscriptions only, with one reusable wait set
    (:class:`.fast_wait.SubscriptionWaiter`), and every outgoing message goes through
    :meth:`.sim_publishing.Publishing.emit`. Services and parameter changes are served
    between steps, at most every ``HOUSEKEEPING_PERIOD`` seconds of wall time
    (:class:`.sim_pacing.Housekeeping`), by direct takes (:class:`.fast_wait.ServicePoller`),
    and an ordinary executor once a second.

Intake
    The command subscriptions are taken serialized and read by :mod:`.intake` in
    bounded time per step, whatever other processes send (a flood, huge or malformed
    arrays).

Recording (parameter ``record``)
    Every message the node publishes and every message it takes from ``commands`` and
    ``speed_command`` goes to a :class:`~maglev_sim_ros.recording.recorder.Recorder` as the
    CDR bytes that are published or were received, stamped with the sim time of the step.
    The recorder writes in another process; the loop pays a copy per message. See
    docs/ros_interface.md.

Key figures (:mod:`.kpi_report`)
    The run's KPIs since the start or the last reset (a reset starts them anew): the
    smallest gap, the time below the gap margin, contact, the largest current and the
    currents at a limit, the peak car-body acceleration against the comfort limit and per
    section the ride comfort (ISO 2631-1 ``a_w`` and MTVV, Sperling's Wz), fed by every good
    step whatever steps the core; in every diagnostics message (the comfort of the trailing
    ``comfort_window`` s while running, of the whole ``comfort_history`` in the last one)
    and as the summary's ``kpis``.

Stop (:mod:`.shutdown`)
    SIGINT and SIGTERM only ask for the stop; housekeeping sees the request (within
    ``HOUSEKEEPING_PERIOD``), the loop ends after the step in progress and publishes the last
    diagnostics, and :func:`main` finishes the recording, prints the summary, destroys the
    node and shuts the context down: exit code 0, whenever the signal comes.
"""

from __future__ import annotations

import collections
import json
import math
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from std_msgs.msg import Float64, Float64MultiArray, String
from std_srvs.srv import Trigger

from . import messages as m
from . import shutdown
from .fast_wait import ServicePoller, SubscriptionWaiter
from .fault_injection import FaultInjection
from .intake import Intake
from .params import settings_from_values
from .qos import CLOCK_QOS, command_qos, RELIABLE, SPEED_COMMAND_QOS, STATE_QOS
from .run_logic import ThrottledLog
from .sensing_topics import SensingTopics
from .sim_pacing import Housekeeping, Pacing, SKIP
from .sim_pipeline import start_stepping
from .sim_publishing import Publishing
from .sim_recording import NodeRecording
from .sim_run import SimRun
from .sim_setup import (build_stepper, declare_parameters, freeze_start_up_objects,
                        load_core_kernels, NODE_NAME, recording_metadata, stepper_travel)
from .stepping import LocalStepping
from ..core.params import ParameterError
from ..core.sensing.sensed_loop import SensedLoop

EXIT_BAD_PARAMETER = 2


class MaglevSimNode(Node):
    """The simulator: one run of the core, its topics, services and diagnostics."""

    def __init__(self, **kwargs):
        """Declare the parameters, build the stepper and the run, the topics and services."""
        super().__init__(NODE_NAME, **kwargs)
        values = declare_parameters(self, kwargs.get('parameter_overrides'))
        st = settings_from_values(values)  # ParameterError -> exit code 2
        log = self.get_logger()
        self.stepper = build_stepper(st)
        # sensors and coils around the stepper (core/sensing/sensed_loop.py; ideal: the stepper)
        self.loop = SensedLoop(self.stepper, st.sensor, st.actuator, st.faults)
        self.run = run = SimRun(st, self.stepper, time.perf_counter, log,
                                self.loop.present_command, m.outputs_finite)
        # fast mode: the core in a process of its own (ros/sim_pipeline.py)
        self.stepping = start_stepping(st, stepper_travel(st), self.stepper, self.loop, run,
                                       log)
        self._dt_ns = st.dt_ns
        self.recording = NodeRecording(st.record, st.record_overwrite, log.error)
        lay = self.stepper.vehicle.layout
        self.publishing = pub = Publishing(self.recording, lay.magnet_names, lay.section_names)
        for key, (name, mtype) in pub.state_topics.items():
            pub.add(key, self.create_publisher(
                mtype, name, CLOCK_QOS if key == 'clock' else STATE_QOS))
        self.sensing = SensingTopics(  # truth/*, scene
            st, self.loop.ideal, self.stepper.q.copy(), STATE_QOS, pub.emit,
            lambda: self.stepping.scene_source(), self._scene_wanted,
            self.stepper.vehicle.magnet_names)
        for key, (name, mtype, qos) in self.sensing.topics.items():
            pub.add(key, self.create_publisher(mtype, name, qos))
        pub.add('diagnostics', self.create_publisher(DiagnosticArray, 'diagnostics', RELIABLE))
        if st.faults is not None:  # each scheduled fault's start and end
            pub.add('faults', self.create_publisher(String, 'faults', RELIABLE))
        self.injection = FaultInjection(  # inject_fault: one more fault a message
            self, st.faults, lay.magnet_names, run.counters,
            ThrottledLog(log.warning, 1.0, time.perf_counter).warn,
            self._record_input if st.record and st.faults is not None else None)
        # taken serialized: read in bounded time whatever arrives (ros/intake.py)
        subs = self.command_subscription, self.speed_subscription = tuple(
            self.create_subscription(mtype, topic,
                                     lambda data, k=key: self.intake.take_given(k, data),
                                     qos, raw=True)
            for key, mtype, topic, qos in (
                ('commands', Float64MultiArray, self.loop.command_topic, command_qos(st.mode)),
                ('speed_command', Float64, 'speed_command', SPEED_COMMAND_QOS)))
        self.intake = Intake(run, subs, self.context, self.loop, log.warning,
                             self._record_input if st.record else None,
                             idle=st.receive_priority == 'idle')
        ctl = run.control
        for name, request, after in (('reset', ctl.request_reset, None),
                                     ('pause', ctl.request_pause, None),
                                     ('resume', ctl.request_resume, self._resumed),
                                     ('step', ctl.request_step, self._resumed)):
            self.create_service(Trigger, name, _trigger(request, after))
        self.add_on_set_parameters_callback(self._check_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        self.waiter = SubscriptionWaiter(self, subs)
        self.housekeeping = Housekeeping(self._housekeep)
        self.pacing = Pacing(run, self.intake, self.waiter, self.housekeeping, log)
        self.kernel_load_s = 0.0  # s of wall time loading the kernels before the loop
        if st.record:
            self.recording.start(recording_metadata(st, values, self.get_fully_qualified_name()),
                                 {**pub.publishers, 'commands': self.command_subscription,
                                  'speed_command': self.speed_subscription,
                                  **({} if st.faults is None else
                                     {'inject_fault': self.injection.subscription})},
                                 pub.wire.fill(self.stepper.out, 0))

    @property
    def exit_code(self) -> int:
        """Return the run's exit code: 0, or 3 once a fault ended it (on_fault = exit)."""
        return self.run.exit_code

    # ------------------------------------------------------------------ publishing
    def stamp_ns(self) -> int:
        """Return the sim time of the current step (ns): every message's stamp."""
        return self.stepper.n_steps * self._dt_ns

    def _publish_state(self, out) -> None:
        """Publish (and record) the state messages of ``out``; their answer is now due."""
        stamp_ns = self.stepper.n_steps * self._dt_ns
        self.publishing.state(self.loop.sensed_out, stamp_ns)  # what controllers see
        self.sensing.after_state(out, stamp_ns)
        if self.loop.faults is not None:
            self.publishing.fault_events(self.loop.faults.events, stamp_ns)
        self.run.lockstep.published(stamp_ns)

    def _publish_clock(self) -> None:
        """Publish only ``clock`` (an unpublished step: no answer is due)."""
        self.publishing.clock(self.stepper.n_steps * self._dt_ns)
        self.run.lockstep.unpublished()

    def _record_input(self, key: str, data) -> None:
        """Record a message taken from ``key`` at the current sim time (the intake's)."""
        self.recording.write(key, data, self.stamp_ns())

    def _scene_wanted(self) -> bool:
        """Say whether a scene would be seen: recorded, or subscribed to."""
        return self.recording.recorder is not None or self.publishing.subscribers('scene') > 0

    def _publish_diagnostics(self, final: bool = False) -> None:
        """Publish the diagnostics (``final``: the run's last): status, rates, KPIs, counters."""
        run = self.run
        now = time.perf_counter()
        rtf = run.rate_since_last(now)
        level, text = run.control.status(run.counters, self.recording.status)
        values = self._diagnostics_values(rtf, final)
        values['wall_s'] = repr(run.wall_elapsed(now))  # every digit: analyze's RTF
        values.update(run.counters)
        stamp_ns = self.stamp_ns()
        # serialized once: what is published is what is recorded
        self.publishing.emit('diagnostics', m.serialize_exact(
            m.diagnostics_message(stamp_ns, level, text, values)), stamp_ns)

    def _diagnostics_values(self, real_time_factor: float, final: bool = False) -> dict:
        """Return the diagnostics values now (the state, the KPIs), before ``wall_s``, counters."""
        run, stepper = self.run, self.stepper
        st, ctl = run.settings, run.control
        values = collections.OrderedDict(
            mode=st.mode, controller=st.controller, sim_time=stepper.t,
            steps=stepper.n_steps, real_time_factor=real_time_factor,
            max_lateness_ms=self.pacing.max_lateness * 1e3,
            max_command_wait_ms=run.lockstep.max_wait * 1e3,
            kernel_load_s=self.kernel_load_s, speed=stepper.V,
            target_speed=run.ramp.target, paused=ctl.paused, fault=ctl.fault,
            recording=self.recording.status, record=st.record, pipeline=self.stepping.status)
        values.update(run.kpis.diagnostics(stepper.t, st.comfort_window, final))
        return values

    # ------------------------------------------------------------------ services, params
    def _resumed(self) -> None:
        """After ``resume`` or ``step``: the next lockstep answer gets the full wait."""
        self.run.resumed()
        if not self.run.control.paused:  # resumed: the deadlines restart from now
            self.pacing.reanchor()

    def _check_parameters(self, params) -> SetParametersResult:
        """Accept or refuse run-time parameter changes (on-set callback), with a reason."""
        reason = self.run.parameter_refusal([(p.name, p.value) for p in params])
        return SetParametersResult(successful=not reason, reason=reason)

    def _apply_parameters(self, params) -> None:
        """Apply accepted changes: a new target speed, new run options."""
        self.run.apply_parameters([(p.name, p.value) for p in params])

    # ------------------------------------------------------------------ faults, resets
    def _faulted(self, fault) -> None:
        """
        Apply the run's fault policy to ``fault``; publish the diagnostics.

        If the core's process is gone, the node first steps in its own from the static
        equilibrium (a reset).
        """
        if self.stepping.gone:
            self._keep_stepping()
            self._reset()
        if self.run.fault(fault) == 'reset':
            self._reset()
        self._publish_diagnostics()

    def _keep_stepping(self) -> None:
        """Step in this process from now on if the core's process is gone (and stopped)."""
        if self.stepping.gone:
            self.stepping = LocalStepping(self.loop, self.run.checked, self.stepping.note)

    def _reset(self) -> None:
        """Reset the run to the static equilibrium: sim time restarts at 0."""
        # the recording's log time goes on, so that the file stays in time order
        self.recording.restart_time(self.stamp_ns() + self._dt_ns)
        self.stepping.reset()
        self._keep_stepping()
        self.run.restarted()
        self._publish_state(self.stepper.out)
        self.pacing.reanchor()

    # ------------------------------------------------------------------ loop
    def _housekeep(self, now: float) -> None:
        """Serve the services and parameters, a reset, the recorder, diagnostics; see a stop."""
        run = self.run
        ctl = run.control
        if shutdown.requested(self.context):
            ctl.request_stop()
        # a few us; the executor once a second, in realtime only while paused
        self.service_poller.serve(now, run.settings.mode != 'realtime' or ctl.paused)
        self.injection.serve()
        run.kpis.advance()  # one section of the diagnostics' comfort window
        if ctl.take_reset():
            self._reset()
        if self.recording.recorder is not None:
            self.recording.check()
        if run.diagnostics_due(now):
            self._publish_diagnostics()

    def run_loop(self) -> None:
        """Step until the duration is reached, a fault ends the run or a stop is requested."""
        try:
            self._run()
        except Exception:
            if self.context.ok():
                raise
            # the context shut down by someone else mid-step (a signal only asks for the
            # stop, and the context stays valid until the loop has ended): rclpy refuses
            # further publishing; the run ends here
            self.run.loop_ended()

    def _start_run(self) -> None:
        """Set up the executor, load the kernels, connect or warm up by mode, publish step 0."""
        self._executor = SingleThreadedExecutor(context=self.context)
        self._executor.add_node(self)
        self.service_poller = ServicePoller(self, self._executor)
        log = self.get_logger()
        self.kernel_load_s = load_core_kernels(self.stepper, log)
        self.pacing.start(self.stepper, self._peers_ready, self.executor_spin_once,
                          lambda: shutdown.requested(self.context))
        frozen = freeze_start_up_objects()
        log.info(f'{frozen} start-up objects frozen out of the garbage collector')
        self.stepping.start()
        self._keep_stepping()
        self._publish_state(self.stepper.out)
        self._publish_diagnostics()
        self.run.policy.start_now()  # the first command's timeout counts from now
        self.pacing.reanchor()

    def _peers_ready(self) -> bool:
        """Lockstep: say whether a controller is connected both ways (commands, states)."""
        pub = self.publishing
        return (self.command_subscription.get_publisher_count() > 0
                and pub.subscribers('magnet_states') > 0
                and pub.subscribers('magnet_feedback') > 0)

    def _run(self) -> None:
        """Run the step loop: housekeeping, pause and single steps, pacing, one step a turn."""
        self._start_run()
        run, stepper, hk, waiter = self.run, self.stepper, self.housekeeping, self.waiter
        pace, next_speed, took = self.pacing.currents, run.next_speed, run.took
        n_end, ctl = run.settings.n_steps, run.control
        run.loop_started()
        while True:  # ends at the duration, a fault's exit, or a stop housekeeping saw
            now = time.perf_counter()
            if now >= hk.due:
                hk.run(now)
            if (n_end and stepper.n_steps >= n_end) or run.exit_code or ctl.stopping:
                break
            once = False
            if ctl.paused:
                if not ctl.take_single_step():
                    self.intake.take_newest()
                    waiter.wait(max(0.0, hk.due - time.perf_counter()))
                    continue
                once = True
            currents = pace(now, once)
            if currents is not SKIP:
                out, gaps, fault = self.stepping.step(currents, next_speed)
                if fault:
                    self._faulted(fault)
                elif took(out, gaps):
                    self._publish_state(out)
                else:  # /clock every step, the state topics every publish_every-th
                    self._publish_clock()
        run.loop_ended()
        if self.context.ok():
            self._publish_diagnostics(final=True)

    def executor_spin_once(self, timeout_s: float) -> None:
        """Serve at most one service or parameter callback, waiting up to ``timeout_s``."""
        self._executor.spin_once(timeout_sec=timeout_s)

    def close_recording(self) -> None:
        """Finish the recording file (summary, indexes, statistics); idempotent."""
        self.recording.close()

    def destroy_node(self) -> None:
        """Stop the core's process and the intake thread, if any, then destroy the node."""
        self.stepping.close()
        self.intake.close()
        super().destroy_node()

    def summary(self) -> dict:
        """Return what the run did: counters, real-time factor, peaks, ``kpis`` (SI units)."""
        run, pace = self.run, self.pacing
        st, wall, steps, stats = run.settings, run.wall_s, run.steps_total, run.stats
        sim_time = steps * st.dt
        out = collections.OrderedDict(
            mode=st.mode, controller=st.controller, steps=steps, sim_time_s=sim_time,
            wall_s=wall, kernel_load_s=self.kernel_load_s,
            real_time_factor=sim_time / wall if wall > 0 else 0.0,
            steps_per_s=steps / wall if wall else 0.0,
            max_car_body_acceleration_m_s2=stats.peak_acc, min_gap_m=stats.min_gap,
            max_gap_m=stats.max_gap, max_lateness_ms=pace.max_lateness * 1e3,
            max_command_wait_ms=run.lockstep.max_wait * 1e3, fault=run.control.fault,
            digest=stats.digest, pipeline=self.stepping.status, kpis=run.kpis.summary())
        out.update(run.counters)
        out['published'] = self.publishing.published()
        out.update(self.recording.summary())
        out.update(pace.lateness_summary())
        return out


def _trigger(request, after=None):
    """
    Return a ``std_srvs/Trigger`` callback answering ``request()``'s (success, message).

    ``after()`` runs when the request succeeded.
    """
    def serve(_request, response):
        """Answer one ``Trigger`` request."""
        response.success, response.message = request()
        if response.success and after is not None:
            after()
        return response
    return serve


def bad_parameter(text: str) -> int:
    """Print the one line of a bad start-up parameter; return exit code 2."""
    print(f'{NODE_NAME}: bad parameter: {text}', file=sys.stderr, flush=True)
    return EXIT_BAD_PARAMETER


def print_summary(summary: dict) -> None:
    """Print the summary lines of a run: the headline, the recording, the JSON."""
    print(f"{NODE_NAME}: {summary['mode']}, {summary['sim_time_s']:.3f} s simulated at "
          f"real-time factor {summary['real_time_factor']:.2f}; peak car-body "
          f"acceleration {summary['max_car_body_acceleration_m_s2']:.4f} m/s^2, "
          f"min gap {summary['min_gap_m'] * 1e3:.3f} mm", flush=True)
    k = summary['kpis']
    worst = [max((s[key] for s in k['sections'] if key in s), default=math.nan)
             for key in ('a_w_m_s2', 'mtvv_m_s2', 'sperling_wz')]
    print(f"{NODE_NAME}: key figures: {k['time_below_gap_margin_s']:.3f} s below the "
          f"{k['gap_margin_m'] * 1e3:g} mm gap margin, "
          f"{'contact' if k['contact'] else 'no contact'}, max current "
          f"{k['max_current_a']:.2f} A ({k['currents_at_limit']} at a limit); ride comfort of "
          f'the worst section: a_w {worst[0]:.4f} m/s^2, MTVV {worst[1]:.4f} m/s^2, Wz '
          f'{worst[2]:.2f}', flush=True)
    if summary['record']:
        n = sum(summary['recorded'].values())
        print(f"{NODE_NAME}: recording {summary['recording']}: {n} messages in "
              f"{summary['record']}", flush=True)
    print(f'{NODE_NAME}: summary {json.dumps(summary)}', flush=True)


def main(args=None) -> int:
    """Run ``sim`` (``ros2 run maglev_sim_ros sim``) and return its exit code."""
    shutdown.init(args)  # SIGINT and SIGTERM only ask for the stop
    node = None
    code = 0
    try:
        try:
            node = MaglevSimNode()
        except ParameterError as exc:
            return bad_parameter(str(exc))
        except ParameterException as exc:  # rclpy: wrong type, out of the declared range
            return bad_parameter(str(exc).replace('\n', ' '))
        try:
            node.run_loop()
        except ExternalShutdownException:  # the context shut down by someone else
            pass
        # the loop has ended (the context is still valid after a signal): the recording is
        # finished before the summary counts it
        node.close_recording()
        summary = node.summary()
        print_summary(summary)
        if node.exit_code:
            code = node.exit_code
            print(f'{NODE_NAME}: ended by a fault (on_fault = exit, exit code {code}): '
                  f"{summary['fault']}", file=sys.stderr, flush=True)
    finally:
        if node is not None:
            node.close_recording()
            node.destroy_node()
        shutdown.finish()
    return code


if __name__ == '__main__':
    sys.exit(main())
