"""
One step of the levitation loop through sensors and coils: controller -> coil -> stepper.

:class:`SensedLoop` wraps a :class:`~.stepper.CoupledStepper` with a
:class:`~.sensors.SensorModel` and an :class:`~.actuator.Actuator`. With ideal sensors and
the ideal actuator (the defaults) :meth:`SensedLoop.step` is exactly ``stepper.step`` (the
paper's implicit law, or the given currents): every figure of the ideal model holds bit for
bit. Otherwise one step ``n -> n+1`` is:

1. the command: the external controller's (A, or V for ``voltage``), or the built-in law
   ``i_ref = i0 + k_h (h - h0) + k_v v_m + k_a a_m`` evaluated on the sensor reading *for
   the end of the step* (``SensorModel.reading_ahead``: the true state of ``t_{n+1} - L``,
   so the loop's delay is exactly the latency ``L``; with ``L`` below one step the reading
   of ``t_n``, since a command must be known before the step), for ``voltage`` turned into
   volts by the inner current loop :func:`~.actuator.cascaded_voltage` (with the coils'
   present current, measured without delay);
2. the coil: :meth:`~.actuator.Actuator.advance` gives the current at ``t_{n+1}``;
3. the mechanics: ``stepper.step(currents=...)``; then the coil state is committed and the
   sensors take the new true state (:meth:`~.sensors.SensorModel.measure`).

``true_out`` is the stepper's outputs (the truth), ``sensed_out`` a copy with the four
sensed rows (gap, gap rate, magnet velocity, acceleration) replaced by the readings; what
a controller is given. With ideal sensors and actuator they are the same object.

Faults (``faults``, a :class:`~.faults.FaultSchedule`): each step starts and ends the
scheduled faults for the step's end time, applies the command faults to the command
before the coil (the law's command then computed by the NumPy path, not the compiled
one), the coil faults to the currents before the mechanics and the sensor faults to the
true signals before the sensors take them (so latency and noise act on a faulty reading as
on a good one); the guideway faults switch defects of the stepper's irregularity
(:class:`~..guideway.defects.GuidewayDefects`, installed for any schedule). A loop with
faults is never the ideal one.
"""

from __future__ import annotations

import numpy as np

from .actuator import Actuator, ActuatorParams, cascaded_voltage
from .faults import FaultSchedule
from .sensors import N_SIGNALS, SensorModel, SensorParams
from ..guideway.defects import GuidewayDefects
from ..kernels import coil as coil_kernel
from ..step.stepper import StepInputError, StepOutputs

_SCALARS = StepOutputs.SCALARS + ('currents_clipped', 'newton_iterations')


class SensedLoop:
    """A stepper seen through sensors and driven through coils (module docstring)."""

    def __init__(self, stepper, sensor: SensorParams | None = None,
                 actuator: ActuatorParams | None = None, faults: FaultSchedule | None = None):
        self.stepper = stepper
        #: the scheduled sensor and coil faults (:mod:`.faults`), None for none; a loop given
        #: a schedule is the digital one even before (or without) a fault, so that a run
        #: is the same up to a fault's start whatever the schedule holds
        self.faults = faults
        self.sensor_params = sensor or SensorParams()
        self.actuator_params = actuator or ActuatorParams()
        if faults is not None:
            defects = GuidewayDefects(stepper.irregularity, stepper.scenario.guideway.L)
            stepper.irregularity = defects
            faults.bind(stepper.dt, self.actuator_params.model == 'voltage', defects)
        mg = stepper.magnets
        mp = stepper.scenario.magnet
        n = self.n_magnets = mg.n_magnets
        self.sensors = SensorModel(self.sensor_params, stepper.dt, n)
        self.actuator = Actuator(self.actuator_params, stepper.dt, mg.K0,
                                 (mp.i_min, mp.i_max), mg.h_floor, n)
        self.ideal = (self.sensor_params.ideal and self.actuator_params.model == 'ideal'
                      and self.faults is None)
        self.voltage = self.actuator_params.model == 'voltage'
        #: the topic the external commands arrive on, and their unit
        self.command_topic = 'voltage_commands' if self.voltage else 'commands'
        self.command_unit = 'V' if self.voltage else 'A'
        self._command = np.zeros(n)
        self._reference = np.zeros(n)  # the static equilibrium's command (A, or V)
        self._law_clipped = 0
        #: the command and coil step compiled (:mod:`.coil`) with the compiled kernel
        self.compiled = stepper.kernel == 'numba' and coil_kernel.AVAILABLE
        g = mg.gains
        self._law = (g.h0, g.i0, g.k_h, g.k_v, g.k_a, g.i_min, g.i_max)
        self._next_command = np.zeros(n)
        self._no_reading = np.zeros((N_SIGNALS, n))  # the compiled call's, given a command
        self.sensed_out = (stepper.out if self.ideal else
                           StepOutputs(n, stepper.vehicle.layout.n_sections))
        self._taken = np.zeros((N_SIGNALS, n))  # the signals the sensors took last
        self.reset(restart_stepper=False)

    @property
    def true_out(self) -> StepOutputs:
        """Return the stepper's outputs: the true state."""
        return self.stepper.out

    def reset(self, restart_stepper: bool = True, **kwargs) -> StepOutputs:
        """
        Go back to the static equilibrium, coils and sensors with it; return the true outputs.

        The stepper goes back by ``stepper.reset(**kwargs)``.
        """
        if self.faults is not None:  # first: no defect or open coil in the equilibrium
            self.faults.reset()
            self.stepper.magnet_alive[:] = 1.0
        out = self.stepper.reset(**kwargs) if restart_stepper else self.stepper.out
        self.actuator.start(out.current, out.gap, out.gap_rate)
        self._command[:] = (self.actuator.equilibrium_voltage(out.current) if self.voltage
                            else out.current)
        self._reference[:] = self._command
        if not self.ideal:
            self._taken[:] = out.per_magnet[:N_SIGNALS]
            self._sense(out, self.sensors.reset(self._taken))
        if self.faults is not None:
            self.faults.start_commands(self._reference)
        return out

    def validate_command(self, values):
        """
        Check an external command (one finite number per magnet): ``(array, n_clipped)``.

        Currents are clipped to the magnets' limits, voltages to ``+-voltage_limit``.
        """
        if not self.voltage:
            return self.stepper.magnets.validate_currents(values)
        try:
            arr = np.array(values, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ValueError(f'coil voltages must be numbers, got {values!r}: {exc}') from None
        if arr.shape != self._command.shape:
            raise ValueError(f'coil voltages must have shape {self._command.shape}, got shape '
                             f'{arr.shape}')
        if not np.isfinite(arr).all():
            raise ValueError(f'coil voltages must be finite, got {arr.tolist()}')
        lim = self.actuator_params.voltage_limit
        n = int(np.count_nonzero(np.abs(arr) > lim))
        return np.clip(arr, -lim, lim), n

    def command_state(self) -> np.ndarray:
        """Return the command of the last step (A, or V for ``voltage``), not a copy."""
        return self._command

    def mirror(self, sensed_flat, command) -> None:
        """
        Take the sensed outputs and the last command of this loop stepped elsewhere.

        For a loop whose stepper's outputs were written by another process stepping the
        same loop (:mod:`.loop_process`): ``sensed_flat`` is that loop's
        ``sensed_out.flat``, ``command`` its :meth:`command_state`. The scalars of
        :attr:`sensed_out` are those of the stepper's outputs, as after a step here.
        """
        self._command[:] = command
        if not self.ideal:
            self.sensed_out.flat[:] = sensed_flat
            out, s = self.stepper.out, self.sensed_out
            for name in _SCALARS:
                setattr(s, name, getattr(out, name))
            s.per_section[:] = out.per_section

    def present_command(self) -> np.ndarray:
        """
        Return what the 'hold' policy keeps.

        With the ideal coil the present currents (A), as before coils were modelled; else
        the command of the last step (A, or V for ``voltage``).
        """
        if self.actuator_params.model == 'ideal':
            return np.array(self.stepper.out.current)
        return self._command.copy()

    def builtin_command(self) -> np.ndarray:
        """
        Return the built-in controller's command for the coming step (A, or V for ``voltage``).

        It is computed from the sensor reading for the end of the step (module docstring).
        """
        r = self.sensors.reading_ahead()
        mg = self.stepper.magnets
        i_ref, clipped = mg.control_current(r[0] - mg.h0, r[2], r[3])
        self._law_clipped = int(np.count_nonzero(clipped))
        if not self.voltage:
            return i_ref
        return cascaded_voltage(i_ref, self.actuator.current, r[0], r[1], mg.K0,
                                self.actuator_params, mg.h_floor)

    def step(self, command=None, speed: float | None = None) -> StepOutputs:
        """
        Make one step with ``command`` (None: the built-in controller).

        Returns the true outputs (the stepper's, reused). Raises what ``stepper.step``
        raises.
        """
        if self.ideal:
            return self.stepper.step(currents=command, speed=speed)
        self._law_clipped = 0
        if command is not None and self.voltage:
            try:
                command, _ = self.validate_command(command)
            except ValueError as exc:
                raise StepInputError(str(exc)) from None
        faults, st = self.faults, self.stepper
        if faults is not None:
            faults.update(st.t + st.dt, st.s)
        shaped = faults is not None and faults.shapes_commands
        if self.compiled and not shaped:
            currents = self._compiled_command_and_coil(command)
            command = self._next_command
            if faults is not None:
                faults.command(command, self._command, self._reference)  # kept for delays
        else:
            if command is None:
                command = self.builtin_command()
            if faults is not None:
                command = faults.command(command, self._command, self._reference,
                                         self.actuator_params.voltage_limit)
            currents = self.actuator.advance(command)  # within the limits: no second check
        if faults is not None:
            faults.drive(currents, st.out.current, st.magnet_alive)
        out = self.stepper.step(currents=currents, speed=speed, checked=True)
        self._command[:] = command
        # clipped by the law or the coil: counted as the stepper counts its own
        n_clip = self.actuator.n_clipped + self._law_clipped
        if n_clip:
            out.currents_clipped += n_clip
            self.stepper.n_currents_clipped += n_clip
        self.actuator.commit(out.gap, out.gap_rate)
        signals = out.per_magnet[:N_SIGNALS]
        if self.faults is not None:  # a faulty sensor head: what the sensors take
            signals = self.faults.sense(signals, self._taken)
            self._taken[:] = signals
        self._sense(out, self.sensors.measure(signals))
        return out

    def _compiled_command_and_coil(self, command):
        """Return the step's currents (A) from ``command`` (None: the law), compiled."""
        if command is None:
            reading, given = self.sensors.reading_ahead(), self._next_command
        else:
            given = np.asarray(command, dtype=float)
            if given.shape != self._command.shape:
                raise StepInputError(f'a command must have shape {self._command.shape}, got '
                                     f'{given.shape}')
            reading = self._no_reading
        self._law_clipped = self.actuator.advance_compiled(
            command is None, reading, given, self._law, self._next_command)
        return self.actuator.next_current

    def _sense(self, out: StepOutputs, reading) -> None:
        s = self.sensed_out
        s.per_magnet[:] = out.per_magnet
        s.per_magnet[:N_SIGNALS] = reading
        for name in _SCALARS:
            setattr(s, name, getattr(out, name))
        s.per_section[:] = out.per_section
