"""
A fault schedule in the ``sim`` node: its events on ``faults``, the sensed state beside the truth.

Real processes over Fast DDS: ``sim -p faults:=FILE`` records a run with a gap sensor
reading 1 mm wide on magnet 1 for 0.2 s; the recording holds the fault's start and end on
``faults`` and, at every step of the window and only then, the sensed gap 1 mm above the
true one on ``truth/magnet_states``. A schedule that cannot be read or meant ends the node
with exit code 2 and one line naming the rule.
"""

import subprocess

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')

from maglev_sim_ros.recording.reader import open_recording  # noqa: E402, I100
from maglev_sim_ros.ros import messages as m  # noqa: E402
from rclpy.serialization import deserialize_message  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import String  # noqa: E402
from test_ros_record import _read_rosbags  # noqa: E402
from test_ros_sim import SIM, summary_of  # noqa: E402

pytestmark = pytest.mark.ros

SCHEDULE = ('faults:\n  - {kind: bias_step, sensor: gap, value: 0.001, magnets: [1],'
            ' start_s: 0.3, duration_s: 0.2}\n')


def _series(path, topic):
    rec = open_recording(path)
    return [deserialize_message(r.data, JointState) for r in rec.messages([topic])]


def test_a_scheduled_fault_is_published_recorded_and_seen_only_by_the_sensors(peer, tmp_path):
    faults, path = tmp_path / 'faults.yaml', tmp_path / 'run.mcap'
    faults.write_text(SCHEDULE)
    p = peer.sim(mode='fast', duration=1.0, faults=str(faults), record=str(path))
    out, err = p.communicate(timeout=120)
    assert p.returncode == 0, err[-2000:]
    s = summary_of(out)
    assert s['pipeline'] == 'off (faults scheduled)' and s['steps'] == 1000, s
    assert s['published']['/faults'] == 2 and s['fault'] == '', s
    counts, last = _read_rosbags(path)  # an independent reader, the file's own schemas
    assert counts['/faults'] == 2
    rec = open_recording(path)
    events = [deserialize_message(r.data, String).data for r in rec.messages(['/faults'])]
    assert events == ['0.300000 s start: gap bias_step = 0.001 on magnet_1',
                      '0.500000 s end: gap bias_step = 0.001 on magnet_1']
    sensed, truth = _series(path, '/magnet_states'), _series(path, '/truth/magnet_states')
    assert len(sensed) == len(truth) == 1001
    for a, b in zip(sensed, truth):
        t = m.stamp_to_ns(a.header.stamp) * 1e-9
        assert m.stamp_to_ns(b.header.stamp) == m.stamp_to_ns(a.header.stamp)
        d = np.asarray(a.position) - np.asarray(b.position)
        if 0.3 - 1e-9 < t < 0.5 - 1e-9:
            assert d[0] == pytest.approx(1e-3, abs=1e-15) and not np.any(d[1:]), t
        else:
            assert not np.any(d), t
        assert list(a.effort) == list(b.effort)  # the forces are the true ones
    assert isinstance(last['/faults'][1].data, str)
    from maglev_sim_ros.tools.analyze import Run
    from maglev_sim_ros.tools.analyze_plots import plot_runs
    run = Run(path)  # analyze marks them
    assert [text for _, text in run.fault_marks] == events
    marks = run.summary()['scheduled_fault_events']
    assert [e['event'] for e in marks] == events and marks[0]['t_s'] < marks[1]['t_s']
    assert 'gaps.png' in plot_runs([run], tmp_path)


@pytest.mark.parametrize('text, rule', [
    (None, 'cannot read'),
    ('faults: [{kind: melt, start_s: 0}]\n', 'kind must be one of'),
    ('faults: [{kind: zero, sensor: gap, start_s: 0, magnets: [99]}]\n', 'no magnet 99'),
    ('faults: [{kind: latency_step, sensor: gap, value: 0.0025, start_s: 0}]\n',
     'whole number of time steps'),
])
def test_a_bad_schedule_is_refused_with_exit_2_and_one_line(tmp_path, text, rule):
    from test_ros_sim import _domain_id, _env
    f = tmp_path / 'faults.yaml'
    if text is not None:
        f.write_text(text)
    proc = subprocess.run([str(SIM), '--ros-args', '-p', f'faults:={f}'],
                          env=_env(_domain_id()), capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert lines[-1].startswith('maglev_sim: bad parameter: faults: ') and rule in lines[-1]


def test_inject_fault_adds_one_fault_at_run_time_and_refuses_what_it_cannot_mean(
        peer, tmp_path):
    faults = tmp_path / 'none.yaml'
    faults.write_text('faults: []\n')
    got = peer.record('faults', String)
    states = peer.record('magnet_states', JointState)
    # long enough for discovery on a loaded machine; ended by SIGINT once all is in
    p = peer.sim(mode='realtime', duration=120.0, faults=str(faults))
    pub = peer.node.create_publisher(String, 'inject_fault', 10)
    peer.spin_until(lambda: len(states) > 0, 60, 'the first state')
    for text in ('{kind: bias_step, sensor: gap, value: 0.001, magnets: [2], start_s: 0,'
                 ' duration_s: 0.5}', 'faults: [yaml', '{kind: melt, start_s: 0}', '[1, 2]',
                 '{kind: zero, sensor: gap, start_s: 0, magnets: [9]}'):
        pub.publish(String(data=text))
        peer.spin_for(0.05)
    peer.spin_until(lambda: len(got) >= 2, 60, "the fault's end")
    rc, out, err = peer.stop(p, timeout=60)  # SIGINT: the run ends with its summary
    assert rc == 0, err[-2000:]
    s = summary_of(out)
    assert s['faults_injected'] == 1 and s['faults_refused'] == 4, s
    assert s['fault'] == '' and s['published']['/faults'] == 2, s
    peer.spin_for(0.5)
    texts = [g.data for g in got]
    assert [t.split(' ', 2)[2] for t in texts] == [
        'start: gap bias_step = 0.001 on magnet_2', 'end: gap bias_step = 0.001 on magnet_2']
    start, end = (float(t.split(' ')[0]) for t in texts)
    assert end - start == pytest.approx(0.5, abs=1.5e-3) and start > 0.0
    assert err.count('inject_fault refused') >= 1  # one line each, at most one a second
    assert 'kind must be one of' in err or 'not YAML' in err


def test_without_a_schedule_every_injected_fault_is_refused_and_counted(peer):
    states = peer.record('magnet_states', JointState)
    p = peer.sim(mode='realtime', duration=120.0)
    pub = peer.node.create_publisher(String, 'inject_fault', 10)
    peer.spin_until(lambda: len(states) > 0, 60, 'the first state')
    for _ in range(3):
        pub.publish(String(data='{kind: coil_open, magnets: [1], start_s: 0}'))
        peer.spin_for(0.05)
    peer.spin_for(0.5)
    rc, out, err = peer.stop(p, timeout=60)  # SIGINT: the run ends with its summary
    assert rc == 0, err[-2000:]
    s = summary_of(out)
    assert s['faults_injected'] == 0 and s['faults_refused'] == 3, s
    assert 'no fault schedule' in err and s['fault'] == ''


def test_analyze_keeps_the_truth_apart_from_the_sensed_state(peer, tmp_path):
    """A run with truth topics: one row a step in analyze's series, its key figures kept."""
    from maglev_sim_ros.tools.analyze import Run
    faults, path = tmp_path / 'faults.yaml', tmp_path / 'run.mcap'
    faults.write_text(SCHEDULE)
    p = peer.sim(mode='fast', duration=0.5, faults=str(faults), record=str(path))
    out, err = p.communicate(timeout=120)
    assert p.returncode == 0, err[-2000:]
    run = Run(path)
    s = run.summary()
    assert s['state_every_step'] is True and s['kpis']['samples'] == 501, s['kpis']
    assert s['recorded']['/truth/magnet_states'] == 501
    # the key figures are the true gaps': the sensor reading 1 mm wide makes the law pull
    # magnet 1 closer than its sensor says (true 7.73 mm, sensed 8.14 mm at least)
    true_min = min(min(g.position) for g in _series(path, '/truth/magnet_states'))
    assert s['kpis']['min_gap_m'] == true_min
    assert true_min < float(np.min(run.series['gap'])) - 3e-4
    # the node's key figures are of the true state, step by step, as analyze's are
    from geometry_msgs.msg import AccelStamped
    from maglev_sim_ros.core.simulation import scenario_kpis
    from maglev_sim_ros.ros.params import settings_from_values
    from test_kpi import assert_kpis_equal
    node = summary_of(out)['kpis']
    gap = np.array([x.position for x in _series(path, '/truth/magnet_states')])
    feedback = _series(path, '/truth/magnet_feedback')
    current = [j for j, name in enumerate(feedback[0].name) if name.endswith('/current')]
    rec = open_recording(path)
    acc = [deserialize_message(r.data, AccelStamped).accel.linear.z
           for r in rec.messages(['/car_body/accel'])]
    expect = scenario_kpis(settings_from_values({}).scenario, 1e-3, gap,
                           np.array([x.position for x in feedback])[:, current], acc)
    assert_kpis_equal(node, expect)
    assert node['min_gap_m'] == s['kpis']['min_gap_m'] == true_min
