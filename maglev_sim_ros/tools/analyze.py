"""
``analyze``: turn recordings into plots, one CSV per topic, a summary and a comparison.

::

    analyze FILE.mcap --out DIR
    analyze A.mcap B.mcap [...] --out DIR
    analyze FILE.mcap --recover FIXED.mcap [--out DIR]

One recording: ``DIR`` receives

- plotted against the log time (the sim time, going on across a reset):
  ``gaps.png``, ``currents.png``, ``magnet_accelerations.png`` (per magnet),
  ``car_body_acceleration.png`` (with the +-0.6 m/s^2 comfort limit drawn; a train's
  every section from ``car_bodies``),
  ``midspan_displacement.png``, ``speed_position.png`` (drawn by :mod:`.analyze_plots`);
- one CSV per topic (``/car_body/accel`` -> ``car_body_accel.csv``), one row per message, a
  header row; columns ``log_time_ns`` then the message flattened: joint names for
  ``JointState`` (``magnet_1`` ... when one of position/velocity/effort is filled, else
  ``magnet_1/position`` ...), the status fields and every key for ``DiagnosticArray``,
  ``data/0`` ... for arrays, dotted field paths otherwise; floats written exactly
  (shortest repr that reads back to the same double);
- ``summary.json`` (below).

Several recordings: the same plots with the runs overlaid (labels from the file names),
each run's CSVs and ``summary.json`` in ``DIR/<label>/``, and their summaries side by side
in ``comparison.csv`` and ``comparison.md`` (one row per key, one column per run).

``--recover FIXED.mcap`` first rewrites a recording cut short by a crash into a finalised
file (:func:`maglev_sim_ros.recording.reader.recover`); a cut-short file is also analysed
as it is, without recovering it (what it holds, and one line on stderr saying where it
ends).

summary.json
    Under the key names of the ``sim`` node's summary line, computed from the recorded
    messages with the node's own definitions (``ros.run_logic.RunStats``):

    - ``max_car_body_acceleration_m_s2``: the largest ``|car_body/accel linear.z|`` (the
      node tracks ``|car-body acceleration|``; the message's z is up, REP 103, the core's
      down, so the sign does not matter for the peak), starting from 0 and including the
      initial state the node publishes before its first step;
    - ``min_gap_m`` / ``max_gap_m``: over every gap of every ``magnet_states``;
    - ``digest``: the node's SHA-256 of its per-magnet outputs (gap, gap rate, magnet
      velocity, magnet acceleration, current, force, guideway deflection, irregularity, as
      float64, for the initial state, every step and every reset), rebuilt from
      ``magnet_states``, ``magnet_feedback`` and ``guideway_state``;
    - ``steps``: the clock messages whose stamp is later than the one before (each step
      publishes the clock once; the initial state and a reset publish it at time 0);
      ``sim_time_s = steps * dt`` with ``dt`` the clock's step;
    - ``wall_s``, ``real_time_factor`` (= ``sim_time_s / wall_s``), ``steps_per_s``: from
      the diagnostics' ``wall_s`` (the node publishes its loop's wall time in every
      diagnostics message and once more when the loop ends); 6 significant digits, as the
      diagnostics carry them; ``kernel_load_s`` (the kernels' loading before the loop)
      from the last diagnostics message, 6 significant digits;
    - ``mode``, ``controller``, ``fault``, ``max_lateness_ms``, ``max_command_wait_ms``,
      every counter (``commands_received`` ... ``resets``), ``record`` (the file as the
      node was given it), ``recording`` (its status) and ``pipeline`` (fast mode's core in
      a process of its own: ``on``, or ``off (<why>)``): from the last diagnostics message
      (the node's final one, published when the run ends);
    - ``recorded``: the messages per topic in the file; ``published``: the same for the
      topics the node publishes (all but ``commands`` and ``speed_command``);

    and more: ``duration_s`` (first to last log time), ``max_midspan_displacement_m``
    (largest ``|midspan_displacement|``), ``max_current_a``, ``min_current_a``,
    ``max_magnet_acceleration_m_s2``, ``max_section_acceleration_m_s2`` (a train's largest
    ``|car-body acceleration|`` of each section, by section name, from ``car_bodies``; null
    for one section), ``fault_events`` (each diagnostics message whose
    ``faults`` counter went up: time, fault text, level), ``commands_recorded`` and
    ``speed_commands_recorded`` (received commands in the file), ``state_every_step``,
    ``recording_file`` (how the file ends), ``scheduled_fault_events`` (each message of
    ``faults``: the log time and the node's text of a scheduled fault's start or end) and
    ``kpis`` (:meth:`Run.kpis`: the minimum gap,
    the time below the 3 mm gap margin, contact, currents at their limits, the peak
    car-body acceleration against 0.6 m/s^2 and per section the ISO 2631-1 weighted r.m.s.
    ``a_w_m_s2``, its ``mtvv_m_s2`` and Sperling's ``sperling_wz``; the node's summary has
    them too, of the true state since its last reset: the same for a run without a reset,
    of the default scenario, with ideal sensors).

    The peaks and the digest equal the node's only when the state was published every
    step (``publish_rate`` 0, the default): ``state_every_step`` says whether it was; if
    not, the peaks are those of the published samples and ``digest`` is null. Realtime's
    ``p99_lateness_ms`` and ``drift_ms`` and the writer's ``recording_writer_cpu_s`` are not
    in the recording, so not in the summary.

Errors: a missing file, a file that is not MCAP, an unknown message type or a bad option:
one line on stderr, exit 2.
"""

from __future__ import annotations

import collections
import csv
import hashlib
import json
import math
from pathlib import Path
import sys

import numpy as np

from .analyze_plots import plot_runs
from .analyze_tables import cell, csv_name, flatten, LEVEL_NAMES, level_of
from .cli import BadOption, OneLineParser
from ..core.step.outputs import StepOutputs
from ..recording.reader import open_recording, RecordingError, recover
from ..ros import layouts, run_logic

EXIT_BAD_INPUT = 2
#: the per-magnet state messages a run's magnets are read from (their joint names)
PER_MAGNET_KEYS = ('magnet_states', 'magnet_feedback', 'guideway_state')
#: (state message, field) -> the series :class:`Run` keeps of it, one row a message
SERIES = {('magnet_states', 'position'): 'gap', ('magnet_states', 'velocity'): 'gap_rate',
          ('magnet_states', 'effort'): 'force', ('magnet_feedback', 'position'): 'feedback',
          ('car_bodies', 'position'): 'car_bodies',
          ('guideway_state', 'position'): 'guideway'}
#: the channels of ``magnet_feedback`` in :meth:`Run.feedback`'s order
FEEDBACK = ('magnet_velocity', 'magnet_acceleration', 'current')
#: the node's summary keys taken from its last diagnostics message, as ints
COUNTERS = run_logic.COUNTERS
#: the topics the node receives (recorded when taken), by their last name component
RECEIVED = ('commands', 'speed_command', 'inject_fault')


# ---------------------------------------------------------------------------- one run
class Run:
    """One recording, read and decoded once: per-topic tables, time series, summary."""

    def __init__(self, path, label: str | None = None):
        self.path = Path(path)
        self.label = label or self.path.stem
        self.rec = open_recording(self.path)
        self.rec.check_types()
        self.tables = collections.OrderedDict()  # topic -> ({column: index}, rows)
        #: the vehicle's magnets, front first, as the first per-magnet state message names
        #: them (:func:`..ros.layouts.magnet_names_of`); empty if none does
        self.magnets = ()
        #: a train's sections, front first, as its first ``car_bodies`` message names them
        #: (:func:`..ros.layouts.section_names_of`); empty for one section
        self.sections = ()
        #: ``(log time s, text)`` of every scheduled fault's start and end (``faults``)
        self.fault_marks = []
        self._collect()

    def _collect(self) -> None:
        tabs = collections.OrderedDict()  # topic -> ({column: index}, [(log time, [values])])
        self.first_ns = self.last_ns = None
        series = collections.defaultdict(list)
        diags = []
        for rec, msg in self.rec.decoded():
            t = rec.log_time_ns
            if self.first_ns is None:
                self.first_ns = t
            self.last_ns = t
            index, rows = tabs.setdefault(rec.topic, ({}, []))
            row = [''] * len(index)
            for name, value in flatten(rec.msg_type, msg):
                k = index.get(name)
                if k is None:  # a column first seen in this message
                    k = index[name] = len(index)
                    row.append('')
                row[k] = value
            rows.append((t, row))
            self._take(rec.topic, msg, t, series, diags)
        self.tables = tabs
        self.series = {}
        for k, v in series.items():
            try:
                self.series[k] = np.asarray(v, dtype=float)
            except ValueError:  # arrays of differing lengths: not the node's; not plotted
                pass
        self.diagnostics = diags

    def _take(self, topic, msg, t, s, diags) -> None:
        """Keep what the plots and the summary need (topic names as the node publishes)."""
        name = topic.rsplit('/', 1)[-1]
        if 'truth/' in topic:  # the true state beside the sensed one: not mixed into it
            if name == 'magnet_states':  # but the key figures are the true gaps'
                s['true_gap'].append(list(msg.position))
            return
        x = t * 1e-9  # plotted against the log time: it goes on across a reset
        if not self.magnets and name in PER_MAGNET_KEYS:
            try:
                self.magnets = layouts.magnet_names_of(name, msg.name)
            except ValueError:  # not the node's layout: its magnets stay unknown
                pass
        if name == 'faults' and hasattr(msg, 'data'):
            self.fault_marks.append((x, str(msg.data)))
        elif name == 'car_bodies':
            if not self.sections:
                try:
                    self.sections = layouts.section_names_of(msg.name)
                except ValueError:  # not the node's layout: no per-section series
                    pass
            s['cb_t'].append(x)
            s['car_bodies'].append(list(msg.position))
        elif topic.endswith('car_body/accel'):
            s['acc_t'].append(x)
            s['acc_z'].append(msg.accel.linear.z)
        elif name == 'magnet_states':
            s['ms_t'].append(x)
            s['ms_stamp_ns'].append(msg.header.stamp.sec * 1_000_000_000
                                    + msg.header.stamp.nanosec)
            s['gap'].append(list(msg.position))
            s['gap_rate'].append(list(msg.velocity))
            s['force'].append(list(msg.effort))
        elif name == 'magnet_feedback':
            s['fb_t'].append(x)
            s['feedback'].append(list(msg.position))
        elif name == 'guideway_state':
            s['gw_t'].append(x)
            s['guideway'].append(list(msg.position))
        elif name == 'vehicle_state':
            s['vs_t'].append(x)
            s['position'].append(msg.position[0] if len(msg.position) else math.nan)
            s['speed'].append(msg.velocity[0] if len(msg.velocity) else math.nan)
        elif name == 'clock':
            s['clock_ns'].append(msg.clock.sec * 1_000_000_000 + msg.clock.nanosec)
        elif name == 'commands':
            s['cmd_t'].append(t)
        elif name == 'speed_command':
            s['speed_cmd_t'].append(t)
        elif name == 'diagnostics' and msg.status:
            diags.append((t, level_of(msg.status[0].level),
                          {kv.key: kv.value for kv in msg.status[0].values}))

    # -------------------------------------------------------------- series
    def feedback(self, k: int):
        """
        Return the times (s) and the ``k``-th block of ``magnet_feedback``, one column a magnet.

        ``k`` 0: absolute velocity (m/s), 1: acceleration (m/s^2), 2: current (A); vertical
        down +. ``(None, None)`` when the run holds no feedback of the node's layout.
        """
        values = self.channels().get(FEEDBACK[k])
        return (None, None) if values is None else (self.series['fb_t'], values)

    def midspan(self):
        """
        Return the times (s) and the mid-span displacement under the car body (m, down +).

        ``(None, None)`` when the run holds no ``guideway_state`` of the node's layout.
        """
        values = self.channels().get('midspan_displacement')
        return (None, None) if values is None else (self.series['gw_t'], values[:, 0])

    def section_accelerations(self):
        """
        Return the times (s) and every section's car-body vertical acceleration (m/s^2, down +).

        One column a section, front first (:attr:`sections`); ``(None, None)`` for a run of
        one section or one without ``car_bodies``.
        """
        values = self.channels().get('section_acceleration')
        return (None, None) if values is None else (self.series['cb_t'], values)

    def kpis(self, dt: float, scenario=None):
        """
        Return the run's key figures (:func:`..core.metrics.kpi.run_kpis`), or None.

        From every true gap (``truth/magnet_states`` where the run has it: imperfect sensors
        or faults; else ``magnet_states``), ``magnet_feedback`` current and car-body
        acceleration (a train's ``car_bodies``, else ``car_body/accel``; the comfort
        indices do not depend on the sign), sampled every ``dt`` s (the clock's step: the
        state must have been published every step for the comfort indices to mean the
        run's). ``scenario`` gives the gap margin, comfort limit, contact gap and current
        limits (default: the default scenario's). None when the run holds none of them.
        """
        from ..core.params import Scenario
        from ..core.simulation import scenario_kpis
        gap = self.series.get('gap')
        true_gap = self.series.get('true_gap')
        if true_gap is not None and gap is not None and true_gap.shape == gap.shape:
            gap = true_gap
        _, current = self.feedback(2)
        _, acc = self.section_accelerations()
        if acc is None and 'acc_z' in self.series:
            acc = self.series['acc_z']
        if not dt > 0 or gap is None or current is None or acc is None \
                or not len(gap) == len(current) == len(acc) or len(gap) < 2:
            return None
        return scenario_kpis(scenario or Scenario(), dt, gap, current, acc)

    def channels(self) -> dict:
        """
        Return the recorded values of every channel of the state layouts, by its source.

        ``{StepOutputs attribute: (messages, values) array}`` as the node's layouts for the
        run's magnets lay them out (:func:`..ros.layouts.state_layouts`); a channel the
        run did not record in that layout is left out.
        """
        out = {}
        if not self.magnets:
            return out
        for key, lay in layouts.state_layouts(self.magnets, self.sections).items():
            for field in lay.fields:
                values = self.series.get(SERIES.get((key, field.path)))
                at = 0
                for ch in field.channels:
                    if values is not None and values.ndim == 2 \
                            and values.shape[1] >= at + ch.size:
                        out[ch.source] = values[:, at:at + ch.size]
                    at += ch.size
        return out

    # -------------------------------------------------------------- summary
    def summary(self) -> dict:
        """Compute the run's summary from the recorded messages (keys: module docstring)."""
        s = self.series
        out = collections.OrderedDict()
        last = self.diagnostics[-1][2] if self.diagnostics else {}
        out['mode'] = last.get('mode', '')
        out['controller'] = last.get('controller', '')
        clock = s.get('clock_ns', np.zeros(0)).astype(np.int64)
        if len(clock) == 0 and 'ms_stamp_ns' in s:  # no clock recorded: the state stamps
            clock = s['ms_stamp_ns'].astype(np.int64)
        diffs = np.diff(clock)
        steps = int(np.count_nonzero(diffs > 0))
        pos = diffs[diffs > 0]
        dt = 0.0
        if len(pos):  # the most frequent clock increment (ns) is the step
            values, counts = np.unique(pos, return_counts=True)
            dt = int(values[counts.argmax()]) / 1e9
        out['steps'] = steps
        out['sim_time_s'] = steps * dt
        wall = _float(last.get('wall_s'))
        out['wall_s'] = wall
        out['kernel_load_s'] = _float(last.get('kernel_load_s'))
        out['real_time_factor'] = out['sim_time_s'] / wall if wall > 0 else 0.0
        out['steps_per_s'] = steps / wall if wall else 0.0
        acc = np.abs(s['acc_z']) if 'acc_z' in s else np.zeros(0)
        out['max_car_body_acceleration_m_s2'] = float(max(0.0, acc.max())) if len(acc) else 0.0
        gap = s.get('gap', np.zeros((0, len(self.magnets))))
        out['min_gap_m'] = float(gap.min()) if gap.size else math.inf
        out['max_gap_m'] = float(gap.max()) if gap.size else -math.inf
        out['max_lateness_ms'] = _float(last.get('max_lateness_ms'))
        out['max_command_wait_ms'] = _float(last.get('max_command_wait_ms'))
        out['fault'] = last.get('fault', '')
        every_step = len(gap) > 0 and len(gap) == len(clock)
        out['digest'] = self._digest() if every_step else None
        for k in COUNTERS:
            out[k] = int(last[k]) if k in last else None
        counts = self.rec.message_counts
        every = {ch.topic: counts.get(ch.topic, 0) for ch in self.rec.channels.values()}
        out['published'] = {t: n for t, n in every.items()
                            if t.rsplit('/', 1)[-1] not in RECEIVED}
        out['record'] = last.get('record', '')
        out['recording'] = last.get('recording', '')
        out['pipeline'] = last.get('pipeline', '')
        out['recorded'] = every
        # beyond the node's summary line
        out['duration_s'] = ((self.last_ns - self.first_ns) * 1e-9
                             if self.first_ns is not None else 0.0)
        _, mid = self.midspan()
        out['max_midspan_displacement_m'] = _peak(mid)
        _, cur = self.feedback(2)
        out['max_current_a'] = float(cur.max()) if _filled(cur) else None
        out['min_current_a'] = float(cur.min()) if _filled(cur) else None
        out['max_magnet_acceleration_m_s2'] = _peak(self.feedback(1)[1])
        _, sec = self.section_accelerations()
        out['max_section_acceleration_m_s2'] = (
            None if sec is None else collections.OrderedDict(
                (name, _peak(sec[:, j])) for j, name in enumerate(self.sections)))
        out['fault_events'] = self._fault_events()
        out['commands_recorded'] = len(s.get('cmd_t', ()))
        out['speed_commands_recorded'] = len(s.get('speed_cmd_t', ()))
        out['state_every_step'] = bool(every_step)
        out['kpis'] = self.kpis(dt)
        out['scheduled_fault_events'] = [{'t_s': t, 'event': text}
                                         for t, text in self.fault_marks]
        end = self.rec.end
        out['recording_file'] = collections.OrderedDict(
            file=self.path.name, complete=end.complete, finalised=self.rec.finalised,
            ends=end.describe(self.path),
            last_log_time_s=(end.last_log_time_ns * 1e-9
                             if end.last_log_time_ns is not None else None),
            skipped_chunks=end.skipped_chunks)
        return out

    def _digest(self) -> str:
        """
        Rebuild the node's digest: SHA-256 of every state's per-magnet rows.

        The rows of :attr:`.StepOutputs.PER_MAGNET` (the node hashes ``flat``), each read
        from the message channel that carries it.
        """
        rows = self.channels()
        if not all(name in rows and len(rows[name]) == len(self.series['gap'])
                   for name in StepOutputs.PER_MAGNET):
            return None
        # (states, rows, magnets): state after state, as the node feeds its hash
        blocks = np.stack([rows[name] for name in StepOutputs.PER_MAGNET], axis=1)
        return hashlib.sha256(np.ascontiguousarray(blocks, dtype=float)).hexdigest()[:16]

    def _fault_events(self) -> list:
        events = []
        before = 0
        for t, level, values in self.diagnostics:
            n = int(values.get('faults', before) or 0)
            if n > before:
                events.append(collections.OrderedDict(
                    t_s=t * 1e-9, faults=n, level=LEVEL_NAMES.get(level, str(level)),
                    fault=values.get('fault', ''),
                    contact_events=int(values.get('contact_events', 0)),
                    divergence_events=int(values.get('divergence_events', 0))))
            before = n
        return events

    # -------------------------------------------------------------- files
    def write_csvs(self, out: Path) -> dict:
        """One CSV per topic into ``out``; returns topic -> file name."""
        names = {}
        for topic, (index, rows) in self.tables.items():
            name = csv_name(topic)
            n = len(index)
            with open(out / name, 'w', newline='') as f:
                w = csv.writer(f)
                w.writerow(['log_time_ns'] + list(index))
                for t, row in rows:
                    w.writerow([t] + [cell(v) for v in row] + [''] * (n - len(row)))
            names[topic] = name
        return names


def _float(v) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return 0.0


def _filled(a) -> bool:
    """Return whether ``a`` is an array with at least one value."""
    return a is not None and a.size > 0


def _peak(a):
    """Return the largest ``|value|`` of ``a`` as a float, None if it holds none."""
    return float(np.abs(a).max()) if _filled(a) else None


def _json_safe(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, dict):
        return {k: _json_safe(x) for k, x in v.items()}
    if isinstance(v, list):
        return [_json_safe(x) for x in v]
    return v


# ---------------------------------------------------------------------------- comparison
def comparison_rows(labels, summaries) -> list:
    """``[[key, value per run ...]]`` of the summaries' scalar entries (None: absent)."""
    keys = []
    for s in summaries:
        for k, v in s.items():
            if k not in keys and (v is None or isinstance(v, (int, float, str, bool))):
                keys.append(k)
    rows = []
    for k in keys:
        rows.append([k] + [s.get(k) for s in summaries])
    rows.append(['fault_events'] + [len(s.get('fault_events', ())) for s in summaries])
    rows.append(['recording_complete'] + [s['recording_file']['complete'] for s in summaries])
    return rows


def write_comparison(out: Path, labels, summaries) -> None:
    """``comparison.csv`` and ``comparison.md``: one row per key, one column per run."""
    rows = comparison_rows(labels, summaries)
    with open(out / 'comparison.csv', 'w', newline='') as f:
        w = csv.writer(f)
        w.writerow(['key'] + list(labels))
        for row in rows:
            w.writerow([row[0]] + ['' if v is None else cell(v) for v in row[1:]])

    def md(v):
        if v is None:
            return ''
        if isinstance(v, float):
            return f'{v:.6g}'
        return str(v).replace('|', '\\|')
    lines = ['| key | ' + ' | '.join(labels) + ' |',
             '|---|' + '---|' * len(labels)]
    lines += ['| ' + row[0] + ' | ' + ' | '.join(md(v) for v in row[1:]) + ' |'
              for row in rows]
    (out / 'comparison.md').write_text('\n'.join(lines) + '\n')


def _labels(paths) -> list:
    labels, seen = [], collections.Counter()
    for p in paths:
        stem = Path(p).stem
        seen[stem] += 1
        labels.append(stem if seen[stem] == 1 else f'{stem}_{seen[stem]}')
    return labels


def analyze(paths, out, notes=None) -> list:
    """
    Analyse ``paths`` into the folder ``out`` (module docstring); return the summaries.

    ``notes``: a list that receives one line per recording that was cut short.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    labels = _labels(paths)
    runs = [Run(p, label) for p, label in zip(paths, labels)]
    summaries = []
    for run in runs:
        if (run.rec.cut_short or run.rec.end.skipped_chunks) and notes is not None:
            notes.append(run.rec.end.describe(run.path))
        where = out if len(runs) == 1 else out / run.label
        where.mkdir(parents=True, exist_ok=True)
        run.write_csvs(where)
        s = run.summary()
        (where / 'summary.json').write_text(json.dumps(_json_safe(s), indent=2) + '\n')
        summaries.append(s)
    plot_runs(runs, out)
    if len(runs) > 1:
        write_comparison(out, labels, summaries)
    return summaries


def main(args=None) -> int:
    """Entry point of ``analyze``."""
    argv = list(sys.argv[1:] if args is None else args)
    p = OneLineParser(prog='analyze', description='Plots, CSVs and a summary of recordings.')
    p.add_argument('files', nargs='+', help='recordings (.mcap)')
    p.add_argument('--out', help='output folder (created)')
    p.add_argument('--recover', metavar='FIXED', help='first rewrite a recording cut short '
                   'into the finalised file FIXED (one input file only)')
    try:
        opts = p.parse_args(argv)
        if opts.out is None and opts.recover is None:
            raise BadOption('--out DIR is required (or --recover FIXED)')
        if opts.recover is not None and len(opts.files) != 1:
            raise BadOption('--recover takes exactly one recording')
    except BadOption as exc:
        print(f'analyze: bad option: {exc}', file=sys.stderr, flush=True)
        return EXIT_BAD_INPUT
    files = opts.files
    try:
        if opts.recover is not None:
            end = recover(files[0], opts.recover)
            print(f'analyze: recovered {end.messages} messages into {opts.recover}',
                  flush=True)
            files = [opts.recover]
            if end.complete is False:
                print(f'analyze: {end.describe(opts.files[0])}', file=sys.stderr, flush=True)
        if opts.out is None:
            return 0
        notes = []
        summaries = analyze(files, opts.out, notes)
    except RecordingError as exc:
        print(f'analyze: {exc}', file=sys.stderr, flush=True)
        return EXIT_BAD_INPUT
    for note in notes:
        print(f'analyze: {note}', file=sys.stderr, flush=True)
    for f, s in zip(files, summaries):
        print(f"analyze: {Path(f).name}: {s['steps']} steps, {s['sim_time_s']:.3f} s; peak "
              f"car-body acceleration {s['max_car_body_acceleration_m_s2']:.4f} m/s^2, min "
              f"gap {s['min_gap_m'] * 1e3:.3f} mm -> {opts.out}", flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
