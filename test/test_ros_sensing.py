"""Sensors, coils and the scene in the real node over Fast DDS, and in its recording."""

from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')

from maglev_sim_ros.ros import messages as m  # noqa: E402, I100
from rclpy.qos import qos_profile_sensor_data  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from test_ros_record import _read_rosbags  # noqa: E402
from test_ros_sim import _lockstep_run, summary_of  # noqa: E402
from visualization_msgs.msg import MarkerArray  # noqa: E402

pytestmark = pytest.mark.ros


def test_truth_and_scene_are_published_and_recorded(peer, tmp_path):
    rec = tmp_path / 'run.mcap'
    sensed = peer.record('magnet_states', JointState, qos_profile_sensor_data)
    truth = peer.record('truth/magnet_states', JointState, qos_profile_sensor_data)
    peer.record('truth/magnet_feedback', JointState, qos_profile_sensor_data)
    scene = peer.record('scene', MarkerArray, qos_profile_sensor_data)
    proc = peer.sim('-p', 'sensor.gap_noise_std:=2.0e-5', '-p', 'sensor.latency:=0.002',
                    '-p', 'actuator.model:=current_loop', '-p', 'scene_rate:=20.0',
                    duration=4.0, record=str(rec), publish_rate=100.0)

    def paired():
        t = {m.stamp_to_ns(x.header.stamp) for x in truth}
        return [x for x in sensed if m.stamp_to_ns(x.header.stamp) in t] and scene
    peer.spin_until(paired, 60, 'sensed and true states of one step, and a scene')
    by_stamp = {m.stamp_to_ns(x.header.stamp): x for x in truth}
    diffs = [np.subtract(x.position, by_stamp[m.stamp_to_ns(x.header.stamp)].position)
             for x in sensed if m.stamp_to_ns(x.header.stamp) in by_stamp]
    assert 0.0 < np.abs(diffs[-1]).max() < 1e-3  # noise and latency: near, not equal
    arr = scene[-1]
    assert {mk.ns for mk in arr.markers} >= {'spans', 'magnets', 'car_body', 'text'}
    assert all(mk.header.frame_id == 'maglev_scene' for mk in arr.markers)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    summary = summary_of(out)
    counts, last = _read_rosbags(rec)
    for topic in ('/truth/magnet_states', '/truth/magnet_feedback', '/scene'):
        assert counts.get(topic) and topic in last, (topic, sorted(counts))
    assert summary['recorded']['/truth/magnet_states'] == counts['/truth/magnet_states']
    assert counts['/truth/magnet_states'] == counts['/magnet_states']
    assert Path(rec).stat().st_size > 0


def test_cascaded_gap_controller_drives_the_voltage_coils_in_lockstep(peer):
    """
    Check gap_controller's cascaded mode answers every step with volts on voltage_commands.

    The voltage-driven coils hold the train near the nominal gap at 300 km/h.
    """
    s = _lockstep_run(peer, 0.3, '-p', 'cascaded:=true',
                      sim_args=('-p', 'actuator.model:=voltage'))
    assert s['steps'] == 300 and s['command_timeouts'] == 0, s
    assert s['commands_received'] >= 300 and s['commands_rejected'] == 0, s
    assert 0.009 < s['min_gap_m'] < s['max_gap_m'] < 0.011, s
    assert s['published']['/truth/magnet_states'] == s['published']['/magnet_states']
