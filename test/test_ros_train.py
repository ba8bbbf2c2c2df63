"""
A train in the ``sim`` node: every magnet on the state topics, every car body on its own.

Real processes over Fast DDS: ``sim -p sections:=3`` in lockstep with ``gap_controller``
(which learns the 24 magnets from the states it receives), recorded and read back with
``rosbags`` from the file's own schemas; a one-section command array sent to the train is
refused and counted; ``sections:=1`` is the single vehicle bit for bit; a section count out
of range ends the node with exit code 2 and one line naming the rule.
"""

import subprocess

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')

from maglev_sim_ros.ros import messages as m  # noqa: E402, I100
from maglev_sim_ros.tools.analyze import Run  # noqa: E402
from maglev_sim_ros.tools.analyze_plots import plot_runs  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402
from test_kpi import assert_kpis_equal  # noqa: E402
from test_ros_record import _read_rosbags  # noqa: E402
from test_ros_sim import _lockstep_run, SIM, summary_of  # noqa: E402

pytestmark = pytest.mark.ros


def test_a_three_section_train_in_lockstep_with_gap_controller_records_every_section(
        peer, tmp_path):
    path = tmp_path / 'train.mcap'
    s = _lockstep_run(peer, 0.3, sim_args=('-p', 'sections:=3', '-p', f'record:={path}'))
    assert s['steps'] == 300 and s['command_timeouts'] == 0, s
    assert s['commands_received'] == 300 and s['commands_rejected'] == 0, s
    assert s['fault'] == '' and 0.009 < s['min_gap_m'] < 0.0101, s
    counts, last = _read_rosbags(path)
    for topic in ('/magnet_states', '/magnet_feedback', '/guideway_state', '/car_bodies'):
        assert counts[topic] == 301, (topic, counts)  # the start's state and 300 steps'
    assert counts['/commands'] == 300, counts
    states = last['/magnet_states'][1]
    assert list(states.name[:2]) == ['section_1/magnet_1', 'section_1/magnet_2']
    assert len(states.name) == 24 and states.name[-1] == 'section_3/magnet_8'
    assert np.all((states.position > 0.009) & (states.position < 0.011))  # gaps, m
    bodies = last['/car_bodies'][1]
    quantities = ('acceleration', 'pitch_acceleration')
    assert list(bodies.name) == [f'section_{j}/{q}' for q in quantities for j in (1, 2, 3)]
    acc = np.asarray(bodies.position[:3])
    assert np.all(np.isfinite(acc)) and np.any(acc != acc[0])  # each car body its own
    feedback = last['/magnet_feedback'][1]
    assert len(feedback.name) == 72 and feedback.name[24] == 'section_1/magnet_1/acceleration'
    assert len(last['/commands'][1].data) == 24  # the controller answered every magnet
    run = Run(path)  # analyze: per-section series and summary, the node's digest
    assert run.magnets == tuple(states.name) and run.sections == ('section_1', 'section_2',
                                                                  'section_3')
    t, sec = run.section_accelerations()
    assert sec.shape == (301, 3) and np.array_equal(sec[-1], acc)
    summary = run.summary()
    assert summary['digest'] == s['digest'], (summary['digest'], s['digest'])
    peaks = summary['max_section_acceleration_m_s2']
    assert list(peaks) == list(run.sections)
    assert [peaks[k] for k in run.sections] == list(np.abs(sec).max(axis=0))
    # the leading section's car body is the one car_body/accel carries (z up there)
    assert summary['max_car_body_acceleration_m_s2'] == pytest.approx(peaks['section_1'],
                                                                      rel=1e-12)
    assert 'car_body_acceleration.png' in plot_runs([run], tmp_path)
    # the node's key figures of the lockstep run, every section's: analyze's of the file,
    # and its last diagnostics carry them, section by section
    assert_kpis_equal(s['kpis'], summary['kpis'])
    sections = s['kpis']['sections']
    assert [sec['peak_accel_m_s2'] for sec in sections] == [peaks[k] for k in run.sections]
    last = run.diagnostics[-1][2]
    for name, sec in zip(run.sections, sections):
        for key in ('peak_accel_m_s2', 'a_w_m_s2', 'mtvv_m_s2', 'sperling_wz'):
            assert float(last[f'{name}/{key}']) == sec[key], (name, key)
    assert float(last['max_a_w_m_s2']) == max(sec['a_w_m_s2'] for sec in sections)
    assert float(last['peak_car_body_accel_m_s2']) == max(peaks.values())


def test_a_one_section_command_to_a_train_is_refused_and_counted(peer):
    got = peer.record('magnet_states', JointState)
    # long enough for discovery on a loaded machine; ended by SIGINT once the commands are in
    p = peer.sim('-p', 'sections:=2', mode='realtime', controller='external', duration=120.0,
                 command_timeout=200.0)
    pub = peer.node.create_publisher(Float64MultiArray, 'commands', 10)
    peer.spin_until(lambda: len(got) > 0, 60, "the train's first state")
    assert len(got[-1].name) == 16
    for _ in range(20):
        pub.publish(m.make_command([25.0] * 8))
        peer.spin_for(0.02)
    peer.spin_for(0.5)
    rc, out, err = peer.stop(p, timeout=60)  # SIGINT: the run ends with its summary
    assert rc == 0, err[-2000:]
    s = summary_of(out)
    assert s['commands_rejected'] >= 10 and s['commands_received'] >= s['commands_rejected'], s
    assert s['fault'] == '' and s['steps'] > 0, s


def test_sections_1_is_the_single_vehicle_bit_for_bit(peer):
    runs = []
    for extra in ((), ('-p', 'sections:=1')):
        p = peer.sim(*extra, mode='fast', duration=0.5)
        out, err = p.communicate(timeout=120)
        assert p.returncode == 0, err[-2000:]
        runs.append(summary_of(out))
    assert runs[0]['digest'] == runs[1]['digest'] and runs[0]['steps'] == 500, runs


@pytest.mark.parametrize('value, rule', [
    ('11', 'sections: must be an integer in 1-10'),
    ('-1', 'sections: must be an integer in 1-10'),
])
def test_a_section_count_out_of_range_ends_the_node_naming_the_rule(peer, value, rule):
    proc = subprocess.run([str(SIM), '--ros-args', '-p', f'sections:={value}'], env=peer.env,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert rule in proc.stdout + proc.stderr
