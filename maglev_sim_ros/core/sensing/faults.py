"""
Faults of the loop's sensors, coils, commands and guideway, scheduled in time or position.

A :class:`Fault` has a ``kind``, its targets (``magnets``: magnet numbers from 1, front
first over the whole train, or their names such as ``magnet_3`` or ``section_2/magnet_5``;
``sections``: section numbers from 1, front first, for all their magnets; neither given:
every magnet; a guideway fault's ``span``, from 1 at the line's origin), a start
(``start_s``, s of sim time, or ``start_m``, m of the train's position along the line), a
``duration_s`` (s; None: permanent) and a ``value`` where its kind takes one.
:class:`FaultSchedule` holds a run's faults, reads them from YAML
(:meth:`FaultSchedule.from_yaml`, :meth:`FaultSchedule.from_file`: a list under
``faults:``), and applies the active ones to a :class:`~.sensed_loop.SensedLoop`'s step
(:meth:`FaultSchedule.command` on the command, :meth:`FaultSchedule.drive` on the coils'
currents before the mechanics, :meth:`FaultSchedule.sense` on the true signals before the
sensors take them), logging every start and end in :attr:`events`.

Kinds (:data:`KINDS`)
    Sensors, at the sensor head (before its noise, sampling and latency, so a fault is seen
    as late as the sensor's readings are); ``sensor`` names which: ``gap`` (the gap and its
    rate) or ``accelerometer`` (the magnet's acceleration):

    - ``dropout``: the sensor's signals hold their values of the step before the fault
      (the last good sample; the gap rate then reads 0);
    - ``stuck``: the signal holds ``value`` (m, or m/s^2) when given, else as ``dropout``;
    - ``bias_step``: ``value`` (m, or m/s^2) is added to the signal;
    - ``noise_burst``: white Gaussian noise of standard deviation ``value`` (m, or m/s^2)
      is added, seeded (``seed`` of the schedule), one draw per step and magnet;
    - ``zero``: the signal reads 0 (an accelerometer whose supply failed);
    - ``latency_step``: the signal arrives ``value`` s later than the sensor's own latency
      (a whole number of steps: what the sensor head measured that many steps before).

    Coils, on the current the mechanics receive (and the coil keeps):

    - ``coil_open``: the coil carries no current and its magnet pulls with no force, under
      either force law (the stepper's ``magnet_alive`` is 0 for it: the linear law would
      otherwise give ``F_e0 - C_i i0``, a push, at zero current); its sensors still read;
    - ``current_stuck``: the current holds its value of the step before the fault (a
      chopper that no longer switches);
    - ``current_limit``: the current is limited to at most ``value`` (A; a chopper fault).

    Commands, on what the coils are commanded (an external controller's, or the built-in
    law's), before the coil; applied in this order:

    - ``command_delay``: the command arrives ``value`` s late (whole steps; the commands
      are kept from the first step, the equilibrium's before it);
    - ``command_loss``: no command arrives; the coil keeps the last one (the node's
      ``hold`` policy);
    - ``command_gain``: the command's change from the static equilibrium's is multiplied by
      ``value`` (>= 0; 1: no change), a controller's gain error (``study margins``);
    - ``voltage_sag``: the coil's supply falls to ``value`` (0-1) of its voltage, so the
      command (V) is limited to ``+-value * voltage_limit``; only with
      ``actuator.model: voltage``.

    Guideway (:mod:`..guideway.defects`: the girders displaced as rigid bodies), on span
    ``span``: ``joint_step`` (its downstream end raised by ``value`` m; negative: lowered)
    and ``bearing_settlement`` (the support at its downstream end lowered by ``value`` m).
    They name no magnets; they shape the irregularity every magnet crosses.

A fault is active at a step when its start is reached by the end of the step and its
duration has not elapsed (``start_s <= t < start_s + duration_s``; by position the start
is the time the train's position first reaches ``start_m``). The schedule's state (held
values, the noise generator, which faults are active) restarts with :meth:`reset`.
"""

from __future__ import annotations

import collections
from dataclasses import dataclass, field
import math

import numpy as np

from .sensors import whole_steps
from ..guideway.defects import GuidewayDefects

#: kind -> (what it acts on: 'sensor' or 'coil', whether it needs a ``value``)
KINDS = {'dropout': ('sensor', False), 'stuck': ('sensor', False),
         'bias_step': ('sensor', True), 'noise_burst': ('sensor', True),
         'zero': ('sensor', False), 'current_stuck': ('coil', False),
         'current_limit': ('coil', True), 'coil_open': ('coil', False),
         'latency_step': ('sensor', True), 'command_delay': ('command', True),
         'command_loss': ('command', False), 'command_gain': ('command', True),
         'voltage_sag': ('command', True), 'joint_step': ('guideway', True),
         'bearing_settlement': ('guideway', True)}
#: the order the command faults act in (module docstring)
COMMAND_ORDER = ('command_delay', 'command_loss', 'command_gain', 'voltage_sag')
#: sensor name -> the rows of the sensed signals it gives (:data:`.sensors.SIGNALS` order:
#: gap, gap rate, magnet velocity, magnet acceleration)
SENSOR_ROWS = {'gap': (0, 1), 'accelerometer': (3,)}


@dataclass(frozen=True)
class Fault:
    """One scheduled fault (module docstring); ``magnets`` 0-based after :meth:`resolve`."""

    kind: str
    magnets: tuple = ()
    sensor: str | None = None
    start_s: float | None = None
    start_m: float | None = None
    duration_s: float | None = None
    value: float | None = None
    span: int | None = None

    @classmethod
    def from_dict(cls, data, magnet_names) -> 'Fault':
        """Build and check a fault from its YAML mapping; magnets resolved to 0-based."""
        if not isinstance(data, dict):
            raise ValueError(f'a fault must be a mapping, got {data!r}')
        known = {'kind', 'magnets', 'sections', 'sensor', 'start_s', 'start_m',
                 'duration_s', 'value', 'span'}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f'fault: unknown key(s) {", ".join(unknown)}; known: '
                             f'{", ".join(sorted(known))}')
        kind = data.get('kind')
        if kind not in KINDS:
            raise ValueError(f'fault: kind must be one of {", ".join(KINDS)}, got {kind!r}')
        layer, needs_value = KINDS[kind]
        sensor = data.get('sensor')
        if layer == 'sensor' and sensor not in SENSOR_ROWS:
            raise ValueError(f'fault {kind}: sensor must be one of {", ".join(SENSOR_ROWS)}, '
                             f'got {sensor!r}')
        if layer != 'sensor' and sensor is not None:
            raise ValueError(f'fault {kind}: a {layer} fault names no sensor')
        span = data.get('span')
        if layer == 'guideway':
            if isinstance(span, bool) or not isinstance(span, int) or span < 1:
                raise ValueError(f'fault {kind}: span must be a span number >= 1 (from the '
                                 f"line's origin), got {span!r}")
            if 'magnets' in data or 'sections' in data:
                raise ValueError(f'fault {kind}: a guideway fault names a span, not magnets')
        elif span is not None:
            raise ValueError(f'fault {kind}: only a guideway fault names a span')
        nums = {k: _number(kind, k, data.get(k)) for k in
                ('start_s', 'start_m', 'duration_s', 'value')}
        if (nums['start_s'] is None) == (nums['start_m'] is None):
            raise ValueError(f'fault {kind}: give one of start_s (s) or start_m (m)')
        if nums['start_s'] is not None and nums['start_s'] < 0:
            raise ValueError(f'fault {kind}: start_s must be >= 0 s')
        if nums['duration_s'] is not None and not nums['duration_s'] > 0:
            raise ValueError(f'fault {kind}: duration_s must be > 0 s (or absent: permanent)')
        if needs_value and nums['value'] is None:
            raise ValueError(f'fault {kind}: needs a value')
        if kind in ('noise_burst', 'current_limit', 'latency_step', 'command_delay',
                    'command_gain') and nums['value'] < 0:
            raise ValueError(f'fault {kind}: value must be >= 0')
        if kind == 'voltage_sag' and not 0.0 <= nums['value'] <= 1.0:
            raise ValueError(f'fault {kind}: value must be the fraction of the supply '
                             f'voltage left, 0-1')
        magnets = () if layer == 'guideway' else _targets(kind, data, magnet_names)
        return cls(kind, magnets, sensor, span=span, **nums)

    def describe(self, magnet_names) -> str:
        """Return a one-line description: kind, sensor, magnets and value."""
        what = f'{self.sensor} ' if self.sensor else ''
        if self.span is not None:
            return f'{self.kind} = {self.value:g} m on span {self.span}'
        who = ', '.join(magnet_names[k] for k in self.magnets)
        value = '' if self.value is None else f' = {self.value:g}'
        return f'{what}{self.kind}{value} on {who}'


def _number(kind, name, v):
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ValueError(f'fault {kind}: {name} must be a finite number, got {v!r}')
    return float(v)


def _targets(kind, data, names) -> tuple:
    """Return the 0-based magnets of ``data``'s ``magnets`` or ``sections`` (neither: all)."""
    if 'sections' not in data:
        return _magnets(kind, data.get('magnets'), names)
    if 'magnets' in data:
        raise ValueError(f'fault {kind}: give magnets or sections, not both')
    given = data['sections']
    if not isinstance(given, (list, tuple)) or not given:
        raise ValueError(f'fault {kind}: sections must be a non-empty list, got {given!r}')
    out = []
    for j in given:
        of = [k for k, n in enumerate(names)
              if n.startswith(f'section_{j}/') or (j == 1 and '/' not in n)]
        if isinstance(j, bool) or not isinstance(j, int) or not of:
            raise ValueError(f'fault {kind}: no section {j!r} (sections from 1)')
        out += of
    return tuple(sorted(set(out)))


def _magnets(kind, given, names) -> tuple:
    """Return the 0-based magnets ``given`` names (numbers from 1 or names; None: all)."""
    if given is None:
        return tuple(range(len(names)))
    if not isinstance(given, (list, tuple)) or not given:
        raise ValueError(f'fault {kind}: magnets must be a non-empty list, got {given!r}')
    out = []
    for m in given:
        if isinstance(m, int) and not isinstance(m, bool) and 1 <= m <= len(names):
            out.append(m - 1)
        elif isinstance(m, str) and m in names:
            out.append(names.index(m))
        else:
            raise ValueError(f'fault {kind}: no magnet {m!r} (1-{len(names)}, or a name such '
                             f'as {names[0]})')
    return tuple(sorted(set(out)))


@dataclass
class _Live:
    """What a fault keeps while it runs: when it started, its held values."""

    start: float | None = None  # s, when it became active (None: not yet)
    ended: bool = False
    held: np.ndarray | None = None


@dataclass
class FaultSchedule:
    """A run's faults and their state (module docstring)."""

    faults: tuple
    magnet_names: tuple
    seed: int = 0
    #: ``(t (s), 'start' | 'end', index, description)`` of every start and end so far
    events: list = field(default_factory=list)

    def __post_init__(self):
        self.faults = tuple(self.faults)
        self.dt = None  # s, the loop's step (:meth:`bind`)
        self.voltage = False  # whether the coils take voltages (:meth:`bind`)
        self._depth = 0  # the true signals kept for latency faults (steps, 0: none)
        self._command_depth = 0  # the commands kept for command delays (steps, 0: none)
        #: the guideway's defects (:meth:`bind`), switched by the guideway faults
        self.defects = None
        self.reset()

    @classmethod
    def from_list(cls, items, magnet_names, seed: int = 0) -> 'FaultSchedule':
        """Build a schedule from a list of fault mappings (module docstring)."""
        if not isinstance(items, (list, tuple)):
            raise ValueError(f'faults: must be a list of faults, got {items!r}')
        names = tuple(magnet_names)
        return cls(tuple(Fault.from_dict(d, names) for d in items), names, seed)

    @classmethod
    def from_file(cls, path, magnet_names) -> 'FaultSchedule':
        """Read a schedule from the YAML file ``path`` (:meth:`from_yaml`)."""
        try:
            with open(path, encoding='utf-8') as fh:
                text = fh.read()
        except OSError as exc:
            raise ValueError(f'faults: cannot read {str(path)!r} ({exc.strerror})') from None
        return cls.from_yaml(text, magnet_names)

    @classmethod
    def from_yaml(cls, text: str, magnet_names) -> 'FaultSchedule':
        """Read a schedule from YAML text: a ``faults:`` list (and a ``seed:``)."""
        import yaml
        try:
            doc = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            raise ValueError(f'faults: not YAML: {exc}') from None
        if not isinstance(doc, dict) or 'faults' not in doc:
            raise ValueError('faults: expected a mapping with a `faults:` list')
        return cls.from_list(doc['faults'], magnet_names, int(doc.get('seed', 0)))

    def bind(self, dt: float, voltage: bool = False, defects: GuidewayDefects | None = None):
        """
        Take the loop's step ``dt`` (s), its coil model and its guideway's defects.

        ``voltage``: whether the coils take voltages (``voltage_sag`` needs them);
        ``defects``: what the guideway faults switch (a :class:`~.sensed_loop.SensedLoop`
        gives its own). ValueError for a delay not of whole steps or a fault the loop cannot
        have.
        """
        self.dt, self.voltage, self.defects = dt, voltage, defects
        for f in self.faults:
            self._check(f)

    def _check(self, f: Fault) -> None:
        """Check a fault against the loop (once bound) and keep the history it needs."""
        if self.dt is None:
            return
        if f.kind in ('latency_step', 'command_delay'):
            k = whole_steps(f'fault {f.kind}: value', f.value, self.dt)
            if f.kind == 'latency_step':
                self._depth = max(self._depth, k + 1)
            else:
                self._command_depth = max(self._command_depth, k + 1)
        if f.kind == 'voltage_sag' and not self.voltage:
            raise ValueError('fault voltage_sag: needs coils driven by voltage '
                             '(actuator.model: voltage)')

    def add(self, fault: Fault) -> None:
        """Add ``fault`` (resolved, :meth:`Fault.from_dict`) to the schedule, not yet started."""
        self._check(fault)
        self.faults = self.faults + (fault,)
        self._live.append(_Live())

    def reset(self) -> None:
        """Forget every fault's state and the events; re-seed the noise."""
        self._live = [_Live() for _ in self.faults]
        self._rng = np.random.default_rng(self.seed)
        self.events = []
        self._past = collections.deque()  # the true signals of the last steps, newest last
        self._commands = collections.deque()  # the commands of the last steps, newest last
        if self.defects is not None:
            self.defects.clear()

    def start_commands(self, reference) -> None:
        """Take the static equilibrium's command (A or V): the commands before the first."""
        self._commands = collections.deque(np.array(reference, dtype=float)
                                           for _ in range(self._command_depth))

    def update(self, t: float, s: float) -> None:
        """Start and end the faults for the step ending at ``t`` (s), the train at ``s`` (m)."""
        for k, (f, live) in enumerate(zip(self.faults, self._live)):
            if live.ended:
                continue
            if live.start is None:
                due = t >= f.start_s - 1e-12 if f.start_s is not None else s >= f.start_m
                if due:
                    live.start = t
                    self.events.append((t, 'start', k, f.describe(self.magnet_names)))
                    self._switch(k, f, True)
            elif f.duration_s is not None and t >= live.start + f.duration_s - 1e-12:
                live.ended, live.held = True, None
                self.events.append((t, 'end', k, f.describe(self.magnet_names)))
                self._switch(k, f, False)

    def _switch(self, k: int, f: Fault, on: bool) -> None:
        if KINDS[f.kind][0] == 'guideway':
            self.defects.switch(k, f.kind, f.span, f.value, on)

    @property
    def shapes_commands(self) -> bool:
        """Return whether a command fault is active at this step (after :meth:`update`)."""
        return any(True for _ in self._active('command'))

    def _active(self, layer):
        for f, live in zip(self.faults, self._live):
            if live.start is not None and not live.ended and KINDS[f.kind][0] == layer:
                yield f, live

    def sense(self, true_signals, previous) -> np.ndarray:
        """
        Return the signals the sensors take: ``true_signals`` with the active faults.

        ``true_signals``: the rows of :data:`.sensors.SIGNALS` (4, magnets) of this step;
        ``previous``: those the sensors took the step before (what ``dropout`` and
        ``stuck`` hold). A copy when a fault is active, else ``true_signals`` itself.
        """
        if self._depth:  # kept from the first step on, so a delay starts with its history
            self._past.append(np.array(true_signals))
            if len(self._past) > self._depth:
                self._past.popleft()
        out = None
        for f, live in self._active('sensor'):
            out = np.array(true_signals) if out is None else out
            rows, m = SENSOR_ROWS[f.sensor], list(f.magnets)
            for r in rows:
                if f.kind in ('dropout', 'stuck'):
                    if live.held is None:
                        live.held = np.array(previous)[:, m]
                        if f.kind == 'stuck' and f.value is not None:
                            live.held[rows[0]] = f.value
                        if f.sensor == 'gap':
                            live.held[1] = 0.0  # a held gap does not move
                    out[r, m] = live.held[r]
                elif f.kind == 'bias_step' and r == rows[0]:
                    out[r, m] += f.value
                elif f.kind == 'noise_burst' and r == rows[0]:
                    out[r, m] += f.value * self._rng.standard_normal(len(m))
                elif f.kind == 'zero':
                    out[r, m] = 0.0
                elif f.kind == 'latency_step':
                    k = round(f.value / self.dt)
                    out[r, m] = self._past[max(0, len(self._past) - 1 - k)][r, m]
        return true_signals if out is None else out

    def drive(self, currents, previous, alive) -> None:
        """
        Apply the active coil faults to ``currents`` (A) and ``alive`` in place.

        ``previous``: the currents of the step before (what ``current_stuck`` holds);
        ``alive``: the stepper's ``magnet_alive``, 1.0 everywhere but on open coils.
        """
        alive[:] = 1.0
        for f, live in self._active('coil'):
            m = list(f.magnets)
            if f.kind == 'coil_open':
                alive[m] = 0.0
                currents[m] = 0.0
            elif f.kind == 'current_stuck':
                if live.held is None:
                    live.held = np.array(previous, dtype=float)[m]
                currents[m] = live.held
            else:  # current_limit
                currents[m] = np.minimum(currents[m], f.value)

    def command(self, raw, previous, reference, voltage_limit: float = 0.0) -> np.ndarray:
        """
        Return what the coils are commanded: ``raw`` with the active command faults.

        ``raw``: this step's command (A, or V), kept for the delays; ``previous``: the
        command the coils had the step before (what a loss holds); ``reference``: the static
        equilibrium's (what a gain scales from); ``voltage_limit`` (V) the supply's. A copy
        when a fault is active, else ``raw`` itself.
        """
        if self._command_depth:
            self._commands.append(np.array(raw, dtype=float))
            while len(self._commands) > self._command_depth:
                self._commands.popleft()
        out = None
        active = sorted(self._active('command'), key=lambda fl: COMMAND_ORDER.index(fl[0].kind))
        for f, _ in active:
            out = np.array(raw, dtype=float) if out is None else out
            m = list(f.magnets)
            if f.kind == 'command_delay':
                k = round(f.value / self.dt)
                out[m] = self._commands[max(0, len(self._commands) - 1 - k)][m]
            elif f.kind == 'command_loss':
                out[m] = np.asarray(previous)[m]
            elif f.kind == 'command_gain':
                ref = np.asarray(reference)[m]
                out[m] = ref + f.value * (out[m] - ref)
            else:  # voltage_sag
                lim = f.value * voltage_limit
                out[m] = np.clip(out[m], -lim, lim)
        return raw if out is None else out
