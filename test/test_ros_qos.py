"""
The QoS ``sim`` offers (ros/qos.py) over Fast DDS between real processes.

Every topic matches reliable subscribers (RViz's MarkerArray display, a plain
``create_subscription(..., 10)``) as well as best-effort ones, and no subscriber, however
slow, stops the step loop: a reliable reader that is stopped dead (SIGSTOP, so that not
even its DDS threads acknowledge) leaves the run as it is.
"""

import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402, I100
from geometry_msgs.msg import AccelStamped  # noqa: E402
from maglev_sim_ros.ros import messages as m  # noqa: E402
from rclpy.qos import QoSProfile  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from test_ros_sim import _env, summary_of  # noqa: E402
from visualization_msgs.msg import MarkerArray  # noqa: E402

pytestmark = pytest.mark.ros

#: what a plain ``create_subscription(type, topic, callback, 10)`` asks for
DEFAULT_10 = QoSProfile(depth=10)
TOPICS = {'magnet_states': JointState, 'magnet_feedback': JointState,
          'car_body/accel': AccelStamped, 'guideway_state': JointState,
          'vehicle_state': JointState, 'scene': MarkerArray, 'diagnostics': DiagnosticArray}


def test_reliable_subscribers_receive_every_topic_and_the_scene_at_its_rate(peer):
    got = {t: peer.record(t, mtype, DEFAULT_10) for t, mtype in TOPICS.items()}
    p = peer.sim(mode='realtime', duration=3.0, scene_rate=20.0, publish_rate=100.0)
    peer.spin_until(lambda: p.poll() is not None, 120, 'the end of the run')
    out, err = p.communicate(timeout=10)
    assert p.returncode == 0, err[-2000:]
    s = summary_of(out)
    peer.spin_for(0.5)
    assert all(got.values()), {t: len(v) for t, v in got.items()}
    # a scene is built only while someone subscribes, 50-60 ms of sim time apart (20 Hz of
    # wall time, checked at each state published at 100 Hz), from when discovery had
    # matched it. The scene's keep-last 1 (what RViz matches) overwrites a scene a reader
    # held off the CPU has not acknowledged: on a loaded machine some go missing (a run
    # beside two other jobs received 43 of 51), never out of order
    n = s['published']['/scene']
    assert n >= 5 and 0.75 * n <= len(got['scene']) <= n, (len(got['scene']), n)
    stamps = [m.stamp_to_ns(a.markers[0].header.stamp) for a in got['scene']]
    gaps = np.diff(stamps)
    assert np.all(gaps > 0) and 50e6 <= np.median(gaps) <= 60e6, gaps
    # and the states at 100 Hz, in order, up to the last of the run (3 s). This peer's one
    # executor takes every topic, and the writer's keep-last 10 overwrites what a reader
    # held off the CPU longer than 0.1 s has not acknowledged: whole steps go missing then
    # (how many depends on how long a loaded machine deschedules the reader, which is no
    # property of the node; runs here lost none to 26 in a row), never a partial one
    stamps = [m.stamp_to_ns(x.header.stamp) for x in got['magnet_states']]
    diffs = np.diff(stamps)
    assert stamps[-1] == 3_000_000_000 and np.median(diffs) == 10_000_000, diffs
    assert np.all(diffs > 0) and not np.any(diffs % 10_000_000), diffs
    assert len(stamps) >= 0.8 * ((stamps[-1] - stamps[0]) / 10_000_000 + 1)


STOPPED_READER = textwrap.dedent("""\
    import sys, time
    import rclpy
    from rclpy.qos import QoSProfile
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import AccelStamped
    from sensor_msgs.msg import JointState
    from visualization_msgs.msg import MarkerArray
    topics = {'magnet_states': JointState, 'magnet_feedback': JointState,
              'car_body/accel': AccelStamped, 'guideway_state': JointState,
              'vehicle_state': JointState, 'scene': MarkerArray,
              'diagnostics': DiagnosticArray}
    rclpy.init()
    node = rclpy.create_node('stopped_reader')
    seen = set()
    for t, mtype in topics.items():
        node.create_subscription(mtype, t, lambda m, t=t: seen.add(t), QoSProfile(depth=1))
    while len(seen) < len(topics):
        rclpy.spin_once(node, timeout_sec=0.05)
    print('matched', flush=True)
    while True:
        time.sleep(1.0)
""")


def test_a_stopped_reliable_reader_does_not_stall_the_node(peer):
    """
    The run goes on publishing every message with a reader frozen, and ends when asked.

    Fast mode for up to 60 s of sim (10 s of wall time or more: the reader matches it well
    before its end); 4 s of wall time after the reader froze, SIGINT. A publish that waited
    for the frozen reader's acknowledgements would stall the steps after its keep-last 10
    and the stop; every state topic has one message a step.
    """
    env = _env(peer.domain)
    reader = subprocess.Popen([sys.executable, '-c', STOPPED_READER], env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        p = peer.sim(mode='fast', duration=60.0, scene_rate=30.0, pipeline='never')
        assert reader.stdout.readline().strip() == 'matched', reader.stderr.read()[-2000:]
        os.kill(reader.pid, signal.SIGSTOP)  # no reads, no acknowledgements from here on
        time.sleep(4.0)
        rc, out, err = peer.stop(p, timeout=60)  # a publish that waited would not end here
        assert rc == 0, err[-2000:]
        s = summary_of(out)
        assert s['steps'] >= 3000 and s['faults'] == 0, s  # 300 times the writer's history
        for topic in ('/magnet_states', '/car_body/accel', '/vehicle_state'):
            assert s['published'][topic] == s['steps'] + 1, topic
        assert s['published']['/scene'] > 10
    finally:
        os.kill(reader.pid, signal.SIGCONT)
        reader.kill()
        reader.communicate()
