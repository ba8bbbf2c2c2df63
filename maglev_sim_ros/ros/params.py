"""
ROS parameters of the ``maglev_sim`` node: declarations, rules, and the core scenario.

Pure logic (no rclpy import here, so it is tested with plain pytest): :data:`SIM_PARAMETERS`
lists every parameter with its default, description, whether it is read-only (structural:
fixed when the stepper is built) and a ``check`` rule; :func:`settings_from_values` turns the
declared values into a :class:`SimSettings` (the node's run options plus the validated core
:class:`~maglev_sim_ros.core.params.Scenario`), raising :class:`ParameterError` with the
message ``'<parameter>: <rule>'``; :func:`check_runtime_change` says why a change at run time
is refused (``None`` if accepted).

The node's values override the scenario file's ``simulation`` block (solver, speed, dt,
duration, controller) and the magnet current limits; everything else (vehicle, magnets,
guideway, irregularity) comes from the scenario file named by ``scenario``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import functools
import math
from typing import Any, Callable, Mapping

from ..core.params import load_scenario, ParameterError, Scenario
from ..core.sensing.actuator import ActuatorParams, MODELS as ACTUATOR_MODELS
from ..core.sensing.sensors import SensorModel, SensorParams
from ..core.vehicle.layout import MAX_SECTIONS

MODES = ('realtime', 'lockstep', 'fast')
CONTROLLERS = ('internal', 'external')
TIMEOUT_POLICIES = ('internal', 'hold', 'stop')
FAULT_POLICIES = ('', 'stop', 'reset', 'exit')
SOLVERS = ('mem', 'fem')
KERNELS = ('auto', 'numba', 'numpy')
PIPELINES = ('auto', 'always', 'never')
RECEIVE_PRIORITIES = ('idle', 'normal')

DEFAULT_SPEED = 300.0 / 3.6  # m/s, the Shanghai scenario's 300 km/h


def _number(name, v):
    """Check a finite number; return it as a float."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ParameterError(f'{name}: must be a number, got {v!r}')
    v = float(v)
    if not math.isfinite(v):
        raise ParameterError(f'{name}: must be finite, got {v!r}')
    return v


def _positive(name, v):
    """Check a finite number > 0."""
    v = _number(name, v)
    if not v > 0.0:
        raise ParameterError(f'{name}: must be > 0, got {v!r}')
    return v


def _non_negative(name, v):
    """Check a finite number >= 0."""
    v = _number(name, v)
    if not v >= 0.0:
        raise ParameterError(f'{name}: must be >= 0, got {v!r}')
    return v


def _choice(choices):
    """Return a rule accepting one of ``choices``."""
    def check(name, v):
        """Check that the value is one of the choices."""
        if v not in choices:
            raise ParameterError(f'{name}: must be one of {", ".join(choices)}, got {v!r}')
        return v
    return check


def _fault_choice(name, v):
    """Check an ``on_fault`` policy."""
    if v not in FAULT_POLICIES:
        raise ParameterError(f"{name}: must be one of stop, reset, exit or '' (exit if "
                             f'duration > 0, else stop), got {v!r}')
    return v


def _string(name, v):
    """Check a non-empty string."""
    if not isinstance(v, str) or not v:
        raise ParameterError(f'{name}: must be a non-empty string, got {v!r}')
    return v


def _path_or_empty(name, v):
    """Check a file path, or empty."""
    if not isinstance(v, str):
        raise ParameterError(f'{name}: must be a file path or empty, got {v!r}')
    return v


def _boolean(name, v):
    """Check true or false."""
    if not isinstance(v, bool):
        raise ParameterError(f'{name}: must be true or false, got {v!r}')
    return v


def _seed(name, v):
    """Check an integer >= 0 (a noise seed)."""
    if isinstance(v, bool) or not isinstance(v, int) or v < 0:
        raise ParameterError(f'{name}: must be an integer >= 0, got {v!r}')
    return v


def _sections(name, v):
    """Check a train's section count: 0 (the scenario's own) or 1-10."""
    if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= MAX_SECTIONS:
        raise ParameterError(f'{name}: must be an integer in 1-{MAX_SECTIONS} (0: the '
                             f"scenario's own), got {v!r}")
    return v


def _current_limits(name, v):
    """Check ``[i_min, i_max]`` (A); return them as floats."""
    try:
        vals = [float(x) for x in v]
    except (TypeError, ValueError):
        raise ParameterError(f'{name}: must be two numbers [i_min, i_max] in A, '
                             f'got {v!r}') from None
    if len(vals) != 2 or not all(math.isfinite(x) for x in vals):
        raise ParameterError(f'{name}: must be two finite numbers [i_min, i_max] in A, '
                             f'got {list(v)!r}')
    if not 0.0 <= vals[0] < vals[1]:
        raise ParameterError(f'{name}: must satisfy 0 <= i_min < i_max, got {vals!r}')
    return vals


@dataclass(frozen=True)
class ParameterSpec:
    """
    One ROS parameter: default, description, read-only flag, rule, optional range.

    ``to_settings(value, values)`` gives the :class:`SimSettings` fields the checked
    ``value`` sets (``values``: the other checked values, at least ``dt`` and
    ``duration``); ``None``: the field of the parameter's name, set to the value.
    """

    name: str
    default: Any
    description: str
    read_only: bool
    check: Callable[[str, Any], Any]
    value_range: tuple[float, float] | None = None  # descriptor floating_point_range (from, to)
    to_settings: Callable[[Any, Mapping], dict] | None = None

    def settings(self, value: Any, values: Mapping) -> dict:
        """Return the :class:`SimSettings` fields that ``value`` of this parameter sets."""
        if self.to_settings is None:
            return {self.name: value}
        return self.to_settings(value, values)


SIM_PARAMETERS = (
    ParameterSpec('scenario', 'transrapid_shanghai',
                  'scenario preset name (config/<name>.yaml) or a YAML path', True, _string,
                  to_settings=lambda value, values: {}),  # the loaded Scenario instead
    ParameterSpec('sections', 0, 'vehicle sections of the train, 1-10, each a vehicle of its '
                  "own on the one guideway; 0: the scenario's own (vehicle.sections; "
                  'transrapid_shanghai: 1)', True, _sections,
                  to_settings=lambda value, values: {}),
    ParameterSpec('solver', 'mem', "guideway solver: 'mem' moving frame (infinite line), "
                  "'fem' land-fixed (needs duration > 0)", True, _choice(SOLVERS)),
    ParameterSpec('kernel', 'auto', "the step's algebra: 'numba' compiled, 'numpy' the "
                  "reference path, 'auto' numba where installed", True, _choice(KERNELS)),
    ParameterSpec('pipeline', 'auto', "fast mode: 'auto' steps the core in a process of its "
                  'own, one step ahead, while the node publishes, in runs of 5 s or more (or '
                  'unbounded), recorded ones where there are 3 CPUs or more; '
                  "'always' in every fast run; 'never' in the node's process. Needs 2 CPUs "
                  'or more', True, _choice(PIPELINES)),
    ParameterSpec('receive_priority', 'idle', 'realtime: the threads that receive messages '
                  "(DDS's and the command intake's) at 'idle' priority, so that the step "
                  'loop preempts them when it wakes (a flood costs it no deadline), or '
                  "'normal' (ros/threads.py)", True, _choice(RECEIVE_PRIORITIES)),
    ParameterSpec('mode', 'realtime', "'realtime' paced to the wall clock, 'lockstep' one "
                  "step per external command, 'fast' as fast as possible", True,
                  _choice(MODES)),
    ParameterSpec('controller', 'internal', "'internal': the paper's control law; "
                  "'external': currents from the commands topic", False,
                  _choice(CONTROLLERS)),
    ParameterSpec('duration', 0.0, 'simulated seconds to run, then exit; 0 = until stopped',
                  True, _non_negative, (0.0, 1.0e9)),
    ParameterSpec('speed', DEFAULT_SPEED, 'initial speed, m/s; a change at run time is a new '
                  'target speed, approached at max_acceleration', False, _non_negative,
                  (0.0, 1000.0)),
    ParameterSpec('max_speed', 140.0, 'speed commands above this are refused, m/s; at run '
                  'time a value below the target speed is refused', False, _positive),
    ParameterSpec('max_acceleration', 1.0, 'limit on the rate of speed increases, m/s^2',
                  False, _positive),
    ParameterSpec('max_deceleration', 0.0, 'limit on the rate of speed decreases, m/s^2; '
                  '0 = max_acceleration', False, _non_negative),
    ParameterSpec('speed_profile', '', 'a trip to follow: CSV or YAML of (position_m or '
                  'time_s, speed_m_s) points, or a preset name (shanghai_trip); the start '
                  "speed is its first point's, a speed command or speed change ends it; "
                  'empty = none', True, _path_or_empty),
    ParameterSpec('faults', '', 'a YAML fault schedule (core/sensing/faults.py): sensor and '
                  'coil faults in the sensed loop, each start and end published on faults; '
                  'empty = none', True, _path_or_empty),
    ParameterSpec('dt', 0.001, 'physics time step, s', True, _positive, (0.0, 0.1)),
    ParameterSpec('publish_rate', 0.0, 'state topics rate, Hz; 0 = every step; must be '
                  '1/(k dt) for an integer k', False, _non_negative,
                  to_settings=lambda value, values: {
                      'publish_every': publish_every(value, values['dt'])}),
    ParameterSpec('command_timeout', 0.1, 'realtime/fast: wall-clock seconds without a valid '
                  'current command before on_command_timeout applies; lockstep: the wait '
                  'per step once a timeout has happened, until the controller answers again',
                  False, _positive),
    ParameterSpec('lockstep_timeout', 5.0, 'lockstep: wall-clock seconds to wait for the '
                  'answer to the pending step before on_command_timeout applies (longer than '
                  "Fast DDS's 3 s heartbeat, so a lost and resent sample delays the run "
                  'instead of changing it)', False, _positive),
    ParameterSpec('on_command_timeout', 'internal', "'internal': built-in law until commands "
                  "resume; 'hold': keep the last valid currents; 'stop': pause the "
                  'simulation', False, _choice(TIMEOUT_POLICIES)),
    ParameterSpec('current_limits', [0.0, 100.0], '[i_min, i_max] coil current limits, A; '
                  'commands outside are clamped', True, _current_limits,
                  to_settings=lambda value, values: {'current_limits': tuple(value)}),
    ParameterSpec('on_fault', '', "after contact or a diverging state: 'stop' pauses "
                  "until the reset service, 'reset' restarts from equilibrium, 'exit' ends "
                  "the run with exit code 3; '' (default): 'exit' if duration > 0, else "
                  "'stop'", False, _fault_choice,
                  to_settings=lambda value, values: {
                      'on_fault': fault_policy(value, values['duration'])}),
    ParameterSpec('max_gap', 0.05, 'a gap above this is a diverging state (levitation lost), '
                  'm', False, _positive),
    ParameterSpec('diagnostics_period', 1.0, 'wall-clock seconds between /diagnostics '
                  'messages', False, _positive),
    ParameterSpec('comfort_window', 10.0, 'the trailing sim seconds whose ride comfort '
                  '(ISO 2631-1 a_w and MTVV, Sperling Wz per section) the diagnostics carry '
                  'while the run goes on, s; at most comfort_history', False, _positive),
    ParameterSpec('comfort_history', 300.0, 'the sim seconds of car-body acceleration kept '
                  'for the ride comfort of the final diagnostics and the summary, s: the '
                  'whole run (since the last reset) while it is no longer, then its trailing '
                  'comfort_history s; 8 bytes a section and step, at most 600 000 steps',
                  True, _positive),
    ParameterSpec('record', '', 'MCAP file to record the run to, in the form rosbag2 writes '
                  '(every published and received message, stamped with sim time); empty = '
                  'no recording. A write error stops the recording, not the simulation',
                  True, _path_or_empty),
    ParameterSpec('record_overwrite', False, 'replace an existing record file; false: an '
                  'existing file is left alone and sim exits with code 2 at start-up', True,
                  _boolean),
)

#: sensors, coils and the 3-D view (core/sensing/sensors.py, core/sensing/actuator.py,
#: ros/scene.py); the defaults are ideal sensors and coils, so every result of the ideal model
#: holds
_A = ActuatorParams()
SENSING_PARAMETERS = (
    ParameterSpec('sensor.gap_noise_std', 0.0, 'gap sensor white noise standard deviation, '
                  'm', True, _non_negative),
    ParameterSpec('sensor.gap_bias', 0.0, 'gap sensor offset, m', True, _number),
    ParameterSpec('sensor.gap_resolution', 0.0, 'gap sensor quantisation step, m (0: none)',
                  True, _non_negative),
    ParameterSpec('sensor.sample_rate', 0.0, 'sensor sample-and-hold rate, Hz (0: every '
                  'step; else 1/(k dt))', True, _non_negative),
    ParameterSpec('sensor.latency', 0.0, 'delay of every sensor reading, s (a whole number '
                  'of steps dt)', True, _non_negative),
    ParameterSpec('sensor.velocity_noise_std', 0.0, 'white noise on gap rate and magnet '
                  'velocity, m/s', True, _non_negative),
    ParameterSpec('sensor.accel_noise_std', 0.0, 'white noise on the magnet acceleration, '
                  'm/s^2', True, _non_negative),
    ParameterSpec('sensor.seed', 0, 'seed of the sensor noise (same seed, same run)', True,
                  _seed),
    ParameterSpec('actuator.model', 'ideal', "coils: 'ideal' (current = command), "
                  "'current_loop' (first-order lag), 'voltage' (commands are volts on "
                  'voltage_commands; u = R i + d(L(h) i)/dt)', True, _choice(ACTUATOR_MODELS)),
    ParameterSpec('actuator.current_time_constant', _A.current_time_constant,
                  'current_loop: time constant of the current lag, s', True, _positive),
    ParameterSpec('actuator.coil_resistance', _A.coil_resistance, 'voltage: coil '
                  'resistance, ohm', True, _positive),
    ParameterSpec('actuator.leakage_inductance', _A.leakage_inductance, 'voltage: leakage '
                  'inductance added to 2 K0 / h, H', True, _non_negative),
    ParameterSpec('actuator.voltage_limit', _A.voltage_limit, 'voltage: largest coil '
                  'voltage magnitude, V', True, _positive),
    ParameterSpec('actuator.inner_time_constant', _A.inner_time_constant, 'voltage, built-in '
                  "controller: the inner current loop's time constant, s", True, _positive),
    ParameterSpec('scene_rate', 30.0, 'rate of the scene markers, Hz of wall time (0: off)',
                  True, _non_negative),
    ParameterSpec('scene_exaggeration', 1000.0, 'scene: factor on guideway deflections and '
                  'magnet gap changes drawn', True, _positive),
)


def _in_group(value, values):
    """
    Set no field: the ``sensor.*`` and ``actuator.*`` values go in together.

    :func:`sensing_from_values` makes one ``SensorParams`` and one ``ActuatorParams``
    of them.
    """
    return {}


SENSING_PARAMETERS = tuple(
    replace(p, to_settings=_in_group) if p.name.startswith(('sensor.', 'actuator.')) else p
    for p in SENSING_PARAMETERS)
SIM_PARAMETERS = SIM_PARAMETERS + SENSING_PARAMETERS

SPECS = {p.name: p for p in SIM_PARAMETERS}

# core field named in a ParameterError -> the ROS parameter that sets it
_CORE_TO_ROS = {
    'SimulationParams.solver': 'solver', 'SimulationParams.speed': 'speed',
    'SimulationParams.dt': 'dt', 'SimulationParams.duration': 'duration',
    'SimulationParams.controller': 'controller', 'MagnetParams.i_min': 'current_limits',
    'MagnetParams.i_max': 'current_limits', 'MagnetParams.i0': 'current_limits',
    'VehicleParams.sections': 'sections',
}


@dataclass(frozen=True)
class SimSettings:
    """The node's run options (SI units) and the core scenario they were applied to."""

    scenario: Scenario
    mode: str
    controller: str
    solver: str
    kernel: str
    duration: float
    speed: float
    max_speed: float
    max_acceleration: float
    dt: float
    publish_every: int
    command_timeout: float
    lockstep_timeout: float
    on_command_timeout: str
    current_limits: tuple[float, float]
    on_fault: str
    max_gap: float
    diagnostics_period: float
    record: str = ''
    record_overwrite: bool = False
    sensor: SensorParams = SensorParams()
    actuator: ActuatorParams = ActuatorParams()
    scene_rate: float = 30.0
    scene_exaggeration: float = 1000.0
    max_deceleration: float = 0.0
    speed_profile: Any = None  # a core.speed_profile.SpeedProfile, or None
    faults: Any = None  # a core.sensing.faults.FaultSchedule, or None
    pipeline: str = 'auto'
    receive_priority: str = 'idle'
    comfort_window: float = 10.0
    comfort_history: float = 300.0

    @property
    def deceleration(self) -> float:
        """Return the limit on speed decreases in force, m/s^2 (``max_acceleration`` for 0)."""
        return self.max_deceleration or self.max_acceleration

    @functools.cached_property  # read for every step's stamp
    def dt_ns(self) -> int:
        """Return the time step in integer nanoseconds."""
        return int(round(self.dt * 1e9))

    @property
    def n_steps(self) -> int:
        """Return the number of steps to run (0: until stopped)."""
        return int(round(self.duration / self.dt)) if self.duration > 0 else 0


def publish_every(publish_rate: float, dt: float, name: str = 'publish_rate') -> int:
    """Return the steps between publications for ``publish_rate`` Hz (0: every step)."""
    if publish_rate == 0.0:
        return 1
    step_rate = 1.0 / dt
    k = int(round(step_rate / publish_rate))
    if k < 1 or abs(k * publish_rate - step_rate) > 1e-6 * step_rate:
        raise ParameterError(f'{name}: must be 0 or the step rate 1/dt = {step_rate:g} Hz '
                             f'divided by an integer, got {publish_rate!r}')
    return k


def fault_policy(on_fault: str, duration: float) -> str:
    """
    Return the fault policy in force.

    ``on_fault``, or for '' (the default) 'exit' in a bounded run (``duration`` > 0 s: a
    batch run must end) and 'stop' in an open-ended one.
    """
    if on_fault:
        return on_fault
    return 'exit' if duration > 0.0 else 'stop'


def settings_from_values(values: dict) -> SimSettings:
    """Validate the parameter ``values`` (name -> value) and build the core scenario."""
    v = {}
    for spec in SIM_PARAMETERS:
        raw = values.get(spec.name, spec.default)
        v[spec.name] = spec.check(spec.name, raw)
    if v['mode'] == 'lockstep' and v['controller'] != 'external':
        raise ParameterError("controller: must be 'external' in mode lockstep "
                             '(each step waits for an external command)')
    if v['kernel'] == 'numba':
        from ..core.kernels import compiled
        if not compiled.AVAILABLE:
            raise ParameterError("kernel: 'numba' needs the numba package (python3-numba); "
                                 "use 'auto' or 'numpy'")
    if v['solver'] == 'fem' and v['duration'] <= 0.0:
        raise ParameterError('duration: must be > 0 with solver fem (the land-fixed model '
                             'meshes a finite route)')
    profile = None
    if v['speed_profile']:
        from ..core.step.speed_profile import load_speed_profile
        try:
            profile = load_speed_profile(v['speed_profile'])
        except ParameterError as exc:
            raise ParameterError(f'speed_profile: {exc}') from None
        if profile.max_speed > v['max_speed']:
            raise ParameterError(f'speed_profile: its top speed {profile.max_speed:g} m/s '
                                 f'exceeds max_speed = {v["max_speed"]!r}')
        v['speed'] = float(profile.speed[0])
    if v['speed'] > v['max_speed']:
        raise ParameterError(f'speed: must be <= max_speed = {v["max_speed"]!r}, '
                             f'got {v["speed"]!r}')
    publish_every(v['publish_rate'], v['dt'])  # refused before the scenario is loaded
    try:
        scenario = load_scenario(v['scenario'])
    except ParameterError as exc:
        raise ParameterError(f'scenario: {exc}') from None
    except Exception as exc:  # unreadable YAML and the like
        raise ParameterError(f'scenario: cannot be loaded ({exc})') from None
    i_min, i_max = v['current_limits']
    train = {'vehicle.sections': v['sections']} if v['sections'] else {}
    try:
        scenario = scenario.with_values(**{
            'simulation.solver': v['solver'], 'simulation.speed': v['speed'],
            'simulation.dt': v['dt'], 'simulation.duration': v['duration'],
            'simulation.controller': v['controller'],
            'magnet.i_min': i_min, 'magnet.i_max': i_max, **train})
    except ParameterError as exc:
        msg = str(exc)
        field = msg.split(':', 1)[0]
        ros_name = _CORE_TO_ROS.get(field)
        raise ParameterError(f'{ros_name}: {msg}' if ros_name else msg) from None
    if not v['max_gap'] > scenario.magnet.h0:
        raise ParameterError(f'max_gap: must be > the nominal gap h0 = {scenario.magnet.h0!r} '
                             f'm, got {v["max_gap"]!r}')
    fields = {}
    for spec in SIM_PARAMETERS:
        fields.update(spec.settings(v[spec.name], v))
    fields['sensor'], fields['actuator'] = sensing_from_values(v)
    fields['speed_profile'] = profile  # the loaded profile, not its file name
    fields['faults'] = None
    if v['faults']:
        from ..core.sensing.faults import FaultSchedule
        try:
            fields['faults'] = FaultSchedule.from_file(v['faults'],
                                                       scenario.vehicle.layout.magnet_names)
            fields['faults'].bind(v['dt'], fields['actuator'].model == 'voltage')
        except ValueError as exc:  # a schedule's own errors but a fault's name the file
            msg = str(exc)
            raise ParameterError(msg if msg.startswith('faults:') else f'faults: {msg}') \
                from None
    return SimSettings(scenario=scenario, **fields)


def runtime_settings(changed: Mapping, settings: SimSettings) -> dict:
    """
    Return the :class:`SimSettings` fields that accepted run-time changes set.

    ``changed``: parameter name -> new value (checked by :func:`check_runtime_change`);
    names that are not ours or read-only are left out, and so is ``speed``, which at run
    time is a new target speed (the node's ramp), not the initial speed.
    """
    values = {**changed, 'dt': settings.dt, 'duration': settings.duration}  # fixed at start
    fields = {}
    for name, value in changed.items():
        spec = SPECS.get(name)
        if spec is not None and not spec.read_only and name != 'speed':
            fields.update(spec.settings(value, values))
    return fields


def sensing_from_values(v: dict) -> tuple[SensorParams, ActuatorParams]:
    """
    Return the core's sensor and coil parameters from the checked values ``v``.

    ``ParameterError`` naming the parameter if the core refuses them.
    """
    try:
        sensor = SensorParams(**{k[7:]: v[k] for k in v if k.startswith('sensor.')})
        SensorModel(sensor, v['dt'])  # latency and sample rate whole steps
        actuator = ActuatorParams(**{k[9:]: v[k] for k in v if k.startswith('actuator.')})
    except ValueError as exc:
        raise ParameterError(str(exc)) from None
    return sensor, actuator


def check_runtime_change(name: str, value: Any, settings: SimSettings,
                         target_speed: float | None = None) -> str | None:
    """
    Why setting ``name`` to ``value`` while running is refused, or ``None`` if it is fine.

    Read-only parameters are refused by rclpy itself (their descriptors say so).
    ``target_speed`` (m/s) is the speed the train is driving to now (the ``speed`` parameter
    or the last ``speed_command``; default ``settings.speed``): ``max_speed`` below it is
    refused (lower the speed first), so that the target never exceeds the limit.
    """
    spec = SPECS.get(name)
    if spec is None:
        return None  # not ours (e.g. use_sim_time): let rclpy decide
    if spec.read_only:
        return f'{name}: read-only (structural; fixed when the simulation is built)'
    try:
        value = spec.check(name, value)
        if name == 'controller' and settings.mode == 'lockstep' and value != 'external':
            return "controller: must stay 'external' in mode lockstep"
        if name == 'speed' and value > settings.max_speed:
            return f'speed: must be <= max_speed = {settings.max_speed!r}, got {value!r}'
        target = settings.speed if target_speed is None else target_speed
        if name == 'max_speed' and value < target:
            return (f'max_speed: must be >= the target speed {target!r} m/s (lower the speed '
                    f'first), got {value!r}')
        if name == 'publish_rate':
            publish_every(value, settings.dt)
        if name == 'max_gap' and not value > settings.scenario.magnet.h0:
            return f'max_gap: must be > h0 = {settings.scenario.magnet.h0!r} m'
    except ParameterError as exc:
        return str(exc)
    return None
