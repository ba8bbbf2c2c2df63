"""
``analyze``: its CSVs, plots and summary hold the recorded numbers.

On fixtures written with the ``mcap`` writer (:mod:`recording_fixtures`) the CSVs are
compared value by value with the decoded messages; on real ``sim`` runs recorded by the
node, ``summary.json`` is compared with the summary line the node printed for that run, and
two speeds are compared side by side.
"""

import csv
import json
import math
from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip('rclpy')

from geometry_msgs.msg import AccelStamped  # noqa: E402, I100 (after the skip)
from maglev_sim_ros.ros import messages as m  # noqa: E402
from maglev_sim_ros.tools import analyze as an  # noqa: E402
from rclpy.serialization import deserialize_message  # noqa: E402
from recording_fixtures import write_fixture  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from test_kpi import assert_kpis_equal  # noqa: E402

BIN = Path(sys.executable).parent
ANALYZE = BIN / 'analyze'
PNG = b'\x89PNG\r\n\x1a\n'
PLOTS = ('gaps.png', 'currents.png', 'magnet_accelerations.png', 'car_body_acceleration.png',
         'midspan_displacement.png', 'speed_position.png')


def read_csv(path):
    with open(path, newline='') as f:
        rows = list(csv.reader(f))
    return rows[0], rows[1:]


def run_analyze(*args):
    if not ANALYZE.exists():
        pytest.skip(f'{ANALYZE} not installed: run `make venv`')
    return subprocess.run([str(ANALYZE), *map(str, args)], capture_output=True, text=True,
                          timeout=300)


def test_csvs_hold_every_message_and_its_values(tmp_path):
    path = tmp_path / 'fixture.mcap'
    written = write_fixture(path, n_steps=150)
    out = tmp_path / 'out'
    proc = run_analyze(path, '--out', out)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert proc.stderr == ''
    # magnet_states: one row per message, joint names as columns, values exact
    header, rows = read_csv(out / 'magnet_states.csv')
    assert header[:2] == ['log_time_ns', 'stamp_ns']
    assert header[2:10] == [f'{n}/position' for n in m.MAGNET_NAMES]
    assert header[10] == 'magnet_1/velocity' and header[18] == 'magnet_1/effort'
    states = [(ts, deserialize_message(d, JointState)) for t, _, d, ts in written
              if t == '/magnet_states']
    assert len(rows) == len(states) == 150
    for row, (ts, msg) in zip(rows, states):
        assert int(row[0]) == ts == m.stamp_to_ns(msg.header.stamp) == int(row[1])
        assert [float(x) for x in row[2:10]] == list(msg.position)
        assert [float(x) for x in row[10:18]] == list(msg.velocity)
        assert [float(x) for x in row[18:26]] == list(msg.effort)
    # a message without joints: dotted field paths
    header, rows = read_csv(out / 'car_body_accel.csv')
    acc = [deserialize_message(d, AccelStamped) for t, _, d, _ in written
           if t == '/car_body/accel']
    k = header.index('accel.linear.z')
    assert len(rows) == 150 and [float(r[k]) for r in rows] == [a.accel.linear.z for a in acc]
    header, rows = read_csv(out / 'clock.csv')
    assert header == ['log_time_ns', 'clock.sec', 'clock.nanosec'] and len(rows) == 150
    # the summary from the same messages
    s = json.loads((out / 'summary.json').read_text())
    assert s['min_gap_m'] == min(min(x.position) for _, x in states)
    assert s['max_gap_m'] == max(max(x.position) for _, x in states)
    assert s['max_car_body_acceleration_m_s2'] == max(abs(a.accel.linear.z) for a in acc)
    assert s['steps'] == 149 and s['sim_time_s'] == 149 * 0.001
    assert s['recorded'] == {'/magnet_states': 150, '/clock': 150, '/car_body/accel': 150}
    assert s['digest'] is None  # no magnet_feedback/guideway_state: not the node's digest
    assert s['recording_file']['complete'] is True
    for name in PLOTS:
        assert (out / name).read_bytes()[:8] == PNG, name


def test_a_cut_file_is_analysed_to_where_it_ends(tmp_path):
    path = tmp_path / 'fixture.mcap'
    write_fixture(path, n_steps=300)
    data = path.read_bytes()
    short = tmp_path / 'short.mcap'
    short.write_bytes(data[:len(data) // 2])
    from maglev_sim_ros.recording.reader import open_recording
    rec = open_recording(short)
    n_states = rec.message_counts['/magnet_states']
    proc = run_analyze(short, '--out', tmp_path / 'out')
    assert proc.returncode == 0, proc.stdout + proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('analyze: short.mcap: cut short'), lines
    s = json.loads((tmp_path / 'out' / 'summary.json').read_text())
    assert s['recording_file']['complete'] is False
    assert s['recorded']['/magnet_states'] == n_states
    _, rows = read_csv(tmp_path / 'out' / 'magnet_states.csv')
    assert 0 < len(rows) == n_states < 300
    # --recover: the same messages in a finalised file
    fixed = tmp_path / 'fixed.mcap'
    proc = run_analyze(short, '--recover', fixed, '--out', tmp_path / 'out2')
    assert proc.returncode == 0, proc.stderr
    assert open_recording(fixed).finalised
    _, rows2 = read_csv(tmp_path / 'out2' / 'magnet_states.csv')
    assert rows2 == rows


def test_bad_input_is_one_line_and_exit_2(tmp_path):
    text = tmp_path / 'notes.mcap'
    text.write_text('not a recording\n')
    for args, words in [([tmp_path / 'missing.mcap', '--out', tmp_path], 'no such file'),
                        ([text, '--out', tmp_path], 'not an MCAP file'),
                        ([text], '--out DIR is required'),
                        ([], 'bad option'), ([text, '--bogus'], 'bad option')]:
        proc = run_analyze(*args)
        lines = proc.stderr.strip().splitlines()
        assert proc.returncode == 2 and len(lines) == 1, (args, proc.stderr)
        assert lines[0].startswith('analyze: ') and words in lines[0], (args, lines)


def test_foxglove_layout_names_topics_and_fields_the_node_publishes():
    from maglev_sim_ros.ros import scene
    layout = Path(__file__).resolve().parents[1] / 'config' / 'foxglove_layout.json'
    data = json.loads(layout.read_text())
    assert set(data) >= {'configById', 'layout'}
    topics = {'/' + name: mtype for name, mtype in m.STATE_TOPICS.values()}
    from diagnostic_msgs.msg import DiagnosticArray
    topics['/diagnostics'] = DiagnosticArray
    lengths = {('/magnet_states', 'position'): 8, ('/magnet_states', 'velocity'): 8,
               ('/magnet_states', 'effort'): 8,
               ('/magnet_feedback', 'position'): len(m.FEEDBACK_NAMES),
               ('/guideway_state', 'position'): len(m.GUIDEWAY_NAMES),
               ('/vehicle_state', 'position'): 1, ('/vehicle_state', 'velocity'): 1}
    kinds = set()
    paths = []
    for panel_id, config in data['configById'].items():
        kind = panel_id.split('!')[0]
        kinds.add(kind)
        if kind == 'Plot':
            paths += [p['value'] for p in config['paths']]
        elif kind == 'RawMessages':
            assert config['topicPath'] == '/diagnostics'
        elif kind == '3D':  # the scene markers in their own frame (ros/scene.py)
            assert set(config['topics']) == {'/scene'}
            assert config['followTf'] == scene.FRAME
    assert {'Plot', 'RawMessages', '3D'} <= kinds

    def leaves(node):
        if isinstance(node, str):
            return [node]
        assert node['direction'] in ('row', 'column')
        return leaves(node['first']) + leaves(node['second'])
    assert sorted(leaves(data['layout'])) == sorted(data['configById'])
    plotted = set()
    for path in paths:
        # '/topic.field.sub[index]': the longest topic prefix the node publishes
        topic = max((t for t in topics if path.startswith(t + '.')), key=len, default=None)
        assert topic is not None, path
        fields = path[len(topic) + 1:]
        msg = topics[topic]()
        obj = msg
        for part in fields.split('.'):
            name, _, index = part.partition('[')
            assert name in obj.get_fields_and_field_types(), path
            if index:
                k = int(index.rstrip(']'))
                assert 0 <= k < lengths[(topic, name)], path
                break
            obj = getattr(obj, name)
        plotted.add(topic)
    assert {'/magnet_states', '/magnet_feedback', '/car_body/accel',
            '/vehicle_state'} <= plotted
    assert '/magnet_states.position[7]' in paths  # every magnet's gap
    assert f'/magnet_feedback.position[{m.FEEDBACK_NAMES.index("magnet_8/current")}]' in paths


def test_comparison_rows_keep_every_run_apart():
    a = {'min_gap_m': 0.0098, 'digest': 'aa', 'fault_events': [], 'recording_file': {
        'complete': True}, 'recorded': {'/x': 1}}
    b = {'min_gap_m': 0.0097, 'digest': 'bb', 'fault_events': [{}], 'recording_file': {
        'complete': False}, 'recorded': {'/x': 2}}
    rows = {r[0]: r[1:] for r in an.comparison_rows(['a', 'b'], [a, b])}
    assert rows['min_gap_m'] == [0.0098, 0.0097] and rows['digest'] == ['aa', 'bb']
    assert rows['fault_events'] == [0, 1] and rows['recording_complete'] == [True, False]
    assert 'recorded' not in rows  # not a scalar
    assert math.isfinite(rows['min_gap_m'][0])


# ---------------------------------------------------------------------------- real runs
SIM = BIN / 'sim'
#: what the node prints that the recording does not hold (realtime's lateness statistics)
NOT_RECORDED = {'p99_lateness_ms', 'drift_ms', 'recording_writer_cpu_s'}
#: carried by the diagnostics with 6 significant digits
SIX_DIGITS = {'max_lateness_ms', 'max_command_wait_ms', 'kernel_load_s'}


def record_sim(path, **params):
    """Run ``sim`` with recording to ``path``; return the summary it printed."""
    from test_ros_sim import _domain_id, _env, summary_of
    if not SIM.exists():
        pytest.skip(f'{SIM} not installed: run `make venv`')
    args = [str(SIM), '--ros-args', '-p', f'record:={path}']
    for k, v in params.items():
        args += ['-p', f'{k}:={v}']
    proc = subprocess.run(args, env=_env(_domain_id()), capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return summary_of(proc.stdout)


def assert_summary_equal(node, s):
    """
    Assert that analyze's summary of a recording is the node's of the run.

    The key figures too, to round-off (the same samples through the same functions), when
    the run had no reset: the node's are of the samples since the last reset, analyze's of
    the whole file.
    """
    why = json.dumps({'node': node, 'analyze': s})
    for key, value in node.items():
        if key in NOT_RECORDED or (key == 'kpis' and node['resets']):
            continue
        assert key in s, (key, why)
        if key == 'kpis':
            assert_kpis_equal(value, s[key])
        elif key in SIX_DIGITS:
            assert s[key] == pytest.approx(value, rel=1e-5, abs=1e-9), (key, why)
        else:
            assert s[key] == value, (key, why)


@pytest.mark.ros
def test_summary_json_equals_the_summary_the_node_printed(tmp_path):
    path = tmp_path / 'run.mcap'
    node = record_sim(path, mode='fast', duration=0.5, diagnostics_period=0.1)
    out = tmp_path / 'out'
    proc = run_analyze(path, '--out', out)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    s = json.loads((out / 'summary.json').read_text())
    assert s['state_every_step'] is True and s['recording_file']['complete'] is True
    # every key of the printed summary, the digest of every per-magnet output included
    assert_summary_equal(node, s)
    assert node['steps'] == 500 and s['digest'] == node['digest']
    # the CSVs: a row per recorded message, joint names as columns, the file's values
    from maglev_sim_ros.recording.reader import open_recording
    rec = open_recording(path)
    for topic, n in rec.message_counts.items():
        _, rows = read_csv(out / an.csv_name(topic))
        assert len(rows) == n == s['recorded'][topic], topic
    assert s['recorded']['/magnet_states'] == 501  # the initial state and 500 steps
    header, rows = read_csv(out / 'magnet_feedback.csv')
    assert header[2:] == list(m.FEEDBACK_NAMES)
    last = deserialize_message(list(rec.messages(['/magnet_feedback']))[-1].data, JointState)
    assert [float(x) for x in rows[-1][2:]] == list(last.position)
    k = header.index('magnet_1/current')
    assert header[k + 7] == 'magnet_8/current'
    assert s['max_current_a'] == max(float(r[j]) for r in rows for j in range(k, k + 8))
    header, rows = read_csv(out / 'guideway_state.csv')
    mid = [float(r[header.index('midspan_displacement')]) for r in rows]
    assert s['max_midspan_displacement_m'] == max(abs(x) for x in mid) > 0.0
    header, rows = read_csv(out / 'diagnostics.csv')
    assert rows[-1][header.index('wall_s')] == repr(node['wall_s'])
    # the last diagnostics carry the key figures, every digit: the summary's, analyze's
    last = dict(zip(header, rows[-1]))
    kpis = s['kpis']
    for key in ('min_gap_m', 'time_below_gap_margin_s', 'max_current_a',
                'peak_car_body_accel_m_s2'):
        assert float(last[key]) == pytest.approx(kpis[key], rel=1e-12, abs=1e-15), key
    assert last['contact'] == last['comfort_limit_exceeded'] == 'false'
    assert int(last['currents_at_limit']) == kpis['currents_at_limit']
    (section,) = kpis['sections']
    for key in ('peak_accel_m_s2', 'a_w_m_s2', 'mtvv_m_s2', 'sperling_wz'):
        assert float(last[f'section_1/{key}']) == pytest.approx(section[key], rel=1e-9), key
    assert float(last['max_a_w_m_s2']) == float(last['section_1/a_w_m_s2']) > 0.0
    assert float(last['comfort_duration_s']) == pytest.approx(0.501)  # the whole run
    # the messages before it: the figures then (the smallest gap only ever falls)
    before = [float(dict(zip(header, r))['min_gap_m']) for r in rows[:-1]]
    assert before == sorted(before, reverse=True) and before[-1] >= kpis['min_gap_m']
    for name in PLOTS:
        assert (out / name).stat().st_size > 10_000, name


@pytest.mark.ros
@pytest.mark.slow
def test_two_speeds_side_by_side(tmp_path):
    runs = {}
    for kmh in (300, 350):
        path = tmp_path / f'v{kmh}.mcap'
        runs[kmh] = record_sim(path, mode='fast', duration=0.4, speed=kmh / 3.6)
    out = tmp_path / 'cmp'
    proc = run_analyze(tmp_path / 'v300.mcap', tmp_path / 'v350.mcap', '--out', out)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    header, rows = read_csv(out / 'comparison.csv')
    assert header == ['key', 'v300', 'v350']
    table = {r[0]: r[1:] for r in rows}
    for kmh, col in ((300, 0), (350, 1)):
        node = runs[kmh]
        s = json.loads((out / f'v{kmh}' / 'summary.json').read_text())
        assert_summary_equal(node, s)
        assert float(table['min_gap_m'][col]) == node['min_gap_m']
        assert float(table['max_car_body_acceleration_m_s2'][col]) == \
            node['max_car_body_acceleration_m_s2']
        assert table['digest'][col] == node['digest']
    # the faster run is another run: its numbers differ
    assert table['digest'][0] != table['digest'][1]
    assert table['max_car_body_acceleration_m_s2'][0] != table['max_car_body_acceleration_m_s2'][1]
    assert table['min_gap_m'][0] != table['min_gap_m'][1]
    md = (out / 'comparison.md').read_text().splitlines()
    assert md[0] == '| key | v300 | v350 |'
    assert any(line.startswith('| min_gap_m | ') for line in md)
    for name in PLOTS:  # overlaid: one figure per quantity, not per run
        assert (out / name).read_bytes()[:8] == PNG


@pytest.mark.ros
def test_a_real_recording_cut_short_is_analysed_to_its_last_chunk(tmp_path):
    path = tmp_path / 'run.mcap'
    record_sim(path, mode='fast', duration=1.2)
    data = path.read_bytes()
    short = tmp_path / 'cut.mcap'
    short.write_bytes(data[:int(len(data) * 0.6)])
    from maglev_sim_ros.recording.reader import open_recording
    full = open_recording(path)
    rec = open_recording(short)
    assert rec.cut_short and 0 < rec.end.messages < full.end.messages
    proc = run_analyze(short, '--out', tmp_path / 'out')
    assert proc.returncode == 0, proc.stdout + proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and 'cut short' in lines[0] and 'the last at log time' in lines[0]
    s = json.loads((tmp_path / 'out' / 'summary.json').read_text())
    assert s['recording_file']['complete'] is False
    assert s['recording_file']['last_log_time_s'] == rec.end.last_log_time_ns * 1e-9
    assert {t: n for t, n in s['recorded'].items() if n} == rec.message_counts


@pytest.mark.ros
def test_a_closed_loop_run_summary_counts_the_commands_it_recorded(tmp_path):
    from test_ros_sim import _domain_id, GAP_CONTROLLER, Peer
    peer = Peer(_domain_id())
    try:
        path = tmp_path / 'loop.mcap'
        ctl = peer.start(GAP_CONTROLLER, '-p', 'lockstep:=true')
        p = peer.sim(mode='lockstep', controller='external', duration=0.3, record=str(path))
        out, err = p.communicate(timeout=120)
        assert p.returncode == 0, out + err
        peer.stop(ctl)
    finally:
        peer.close()
    from test_ros_sim import summary_of
    node = summary_of(out)
    proc = run_analyze(path, '--out', tmp_path / 'out')
    assert proc.returncode == 0, proc.stdout + proc.stderr
    s = json.loads((tmp_path / 'out' / 'summary.json').read_text())
    assert_summary_equal(node, s)
    assert s['commands_recorded'] == s['commands_received'] == node['commands_received'] == 300
    header, rows = read_csv(tmp_path / 'out' / 'commands.csv')
    assert header[:3] == ['log_time_ns', 'label', 'data_offset'] and len(rows) == 300
    # each command is labelled with the state it answers, recorded at that stamp
    assert all(r[1] == m.command_label(int(r[0])) for r in rows)


@pytest.mark.ros
def test_a_run_with_a_reset_gives_the_node_summary(tmp_path):
    """
    After a reset the stamps restart at 0 (the log time goes on).

    Steps, peaks and the digest still follow the node's definitions (the reset's initial
    state counts).
    """
    from rosgraph_msgs.msg import Clock
    from rclpy.qos import qos_profile_sensor_data
    from test_ros_sim import _domain_id, Peer, summary_of
    path = tmp_path / 'reset.mcap'
    peer = Peer(_domain_id())
    try:
        clock = peer.record('clock', Clock, qos_profile_sensor_data)
        # realtime, long enough that discovery on a busy machine is over well before the end
        p = peer.sim(record=str(path), duration=6.0, diagnostics_period=0.1)
        peer.spin_until(lambda: clock and m.stamp_to_ns(clock[-1].clock) > 300_000_000, 60,
                        'a third of the run')
        assert peer.call('reset').success
        out, err = p.communicate(timeout=60)
        assert p.returncode == 0, out + err
    finally:
        peer.close()
    node = summary_of(out)
    assert node['resets'] == 1 and node['steps'] > 6000
    proc = run_analyze(path, '--out', tmp_path / 'out')
    assert proc.returncode == 0, proc.stdout + proc.stderr
    s = json.loads((tmp_path / 'out' / 'summary.json').read_text())
    assert_summary_equal(node, s)
    assert s['duration_s'] > 6.0  # the log time went on across the reset
    # the node's key figures are of the samples since the reset (its initial state on),
    # read from analyze's CSVs (every value exact)
    from maglev_sim_ros.core.simulation import scenario_kpis
    from maglev_sim_ros.ros.params import settings_from_values
    columns = {}
    for name, ends in (('magnet_states', '/position'), ('magnet_feedback', '/current'),
                       ('car_body_accel', 'accel.linear.z')):
        header, rows = read_csv(tmp_path / 'out' / f'{name}.csv')
        keep = [j for j, h in enumerate(header) if h.endswith(ends)]
        columns[name] = np.array([[float(r[j]) for j in keep] for r in rows])
        if name == 'magnet_states':
            stamps = [r[header.index('stamp_ns')] for r in rows]  # 0 at a reset
    start = len(stamps) - 1 - stamps[::-1].index('0')
    assert start > 300 and len(stamps) == node['steps'] + 2  # two initial states
    expect = scenario_kpis(settings_from_values({}).scenario, 1e-3,
                           *(a[start:] for a in columns.values()))
    assert node['kpis']['samples'] == expect['samples'] == node['steps'] + 2 - start
    assert_kpis_equal(node['kpis'], expect)
    assert s['kpis']['samples'] == node['steps'] + 2  # analyze's: the whole file


@pytest.mark.ros
def test_a_run_publishing_every_tenth_step_is_summarised_from_its_samples(tmp_path):
    path = tmp_path / 'sampled.mcap'
    node = record_sim(path, mode='fast', duration=0.3, publish_rate=100.0)
    proc = run_analyze(path, '--out', tmp_path / 'out')
    assert proc.returncode == 0, proc.stdout + proc.stderr
    s = json.loads((tmp_path / 'out' / 'summary.json').read_text())
    assert s['state_every_step'] is False and s['digest'] is None
    assert s['steps'] == node['steps'] == 300  # the clock goes every step
    assert s['sim_time_s'] == node['sim_time_s']
    assert s['recorded']['/magnet_states'] == 31  # the initial state and every 10th step
    # peaks of the samples: never beyond the node's, which saw every step
    assert node['min_gap_m'] <= s['min_gap_m'] <= s['max_gap_m'] <= node['max_gap_m']
    assert s['max_car_body_acceleration_m_s2'] <= node['max_car_body_acceleration_m_s2']
    for key in ('commands_received', 'faults', 'late_steps', 'wall_s', 'real_time_factor'):
        assert s[key] == node[key], key


@pytest.mark.ros
def test_the_key_figures_of_a_recording_are_the_core_runs(tmp_path):
    """
    ``summary.json``'s ``kpis`` from the file equal those of the same run in the core.

    The node's fast run is the core's step for step (same digest), so the gap margin, the
    currents and the comfort indices computed from the recorded messages (z up on
    ``car_body/accel``) equal :func:`core.simulation.kpis` of ``run()`` to round-off.
    """
    from maglev_sim_ros.core.params import load_scenario
    from maglev_sim_ros.core.simulation import kpis, run
    path = tmp_path / 'run.mcap'
    record_sim(path, mode='fast', duration=2.0)
    s = an.Run(path).summary()
    got = s['kpis']
    sc = load_scenario('transrapid_shanghai').with_values(**{'simulation.duration': 2.0})
    ref = kpis(sc, run(sc))
    assert got['samples'] == ref['samples'] == 2001
    for key in ('min_gap_m', 'max_current_a', 'peak_car_body_accel_m_s2'):
        assert got[key] == pytest.approx(ref[key], rel=1e-12), key
    for key in ('time_below_gap_margin_s', 'contact', 'currents_at_limit',
                'comfort_limit_exceeded'):
        assert got[key] == ref[key], key
    (a,), (b,) = got['sections'], ref['sections']
    for key in ('a_w_m_s2', 'mtvv_m_s2', 'sperling_wz'):
        assert a[key] == pytest.approx(b[key], rel=1e-9), key
        assert a[key] > 0.0, key
    assert 0.0 < b['a_w_m_s2'] < b['mtvv_m_s2'] < b['peak_accel_m_s2']
