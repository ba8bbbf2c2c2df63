"""
``sim`` in fast mode with its core in a process of its own (``ros/sim_pipeline.py``).

Real processes over Fast DDS, real MCAP files read back with the ``mcap`` library: the
pipelined run must publish and record, every field of every message, what the node
stepping the core itself does, and a core process that dies must be a counted fault, not
the node's end.
"""

import collections
import os
from pathlib import Path
import signal

from mcap.reader import make_reader
import pytest

pytest.importorskip('rclpy')

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402, I100
from rclpy.serialization import deserialize_message  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from test_ros_sim import summary_of  # noqa: E402

from maglev_sim_ros.core.sensing.loop_process import available  # noqa: E402, I100
from maglev_sim_ros.ros import messages as m  # noqa: E402
from maglev_sim_ros.ros.qos import RELIABLE  # noqa: E402

pytestmark = [pytest.mark.ros,
              pytest.mark.skipif(not available()[0], reason=available()[1])]

#: the state topics (absolute names, as recorded) and their message types
STATE_TOPICS = {'/' + name: mtype for name, mtype in m.STATE_TOPICS.values()}


def _messages(path):
    """Return topic -> the data of its messages in log-time order."""
    out = collections.defaultdict(list)
    with open(path, 'rb') as f:
        for _, channel, message in make_reader(f).iter_messages(log_time_order=True):
            out[channel.topic].append(bytes(message.data))
    return out


def _workers_of(pid):
    """Return the pids of ``pid``'s children that run the loop process."""
    found = []
    for d in Path('/proc').iterdir():
        if not d.name.isdigit():
            continue
        try:
            ppid = int((d / 'stat').read_text().rsplit(')', 1)[1].split()[1])
            cmd = (d / 'cmdline').read_bytes()
        except (OSError, IndexError, ValueError):
            continue
        if ppid == pid and b'maglev_sim_ros.core.sensing.loop_worker' in cmd:
            found.append(int(d.name))
    return found


def test_a_pipelined_ramp_publishes_and_records_what_the_node_steps_itself(peer, tmp_path):
    profile = tmp_path / 'ramp.csv'
    profile.write_text(f'time_s,speed_m_s\n0,{300 / 3.6!r}\n5,{310 / 3.6!r}\n')
    runs = {}
    for pipeline in ('always', 'never'):
        rec = tmp_path / f'{pipeline}.mcap'
        # scenes at 200 Hz of wall time: several in the 0.3-1 s the run takes, loaded or not
        p = peer.sim(mode='fast', duration=5.0, speed_profile=str(profile),
                     max_acceleration=2.0, record=str(rec), pipeline=pipeline,
                     scene_rate=200.0)
        out, err = p.communicate(timeout=180)
        assert p.returncode == 0, err[-2000:]
        runs[pipeline] = (summary_of(out), _messages(rec))
    (on, rec_on), (off, rec_off) = runs['always'], runs['never']
    assert on['pipeline'] == 'on' and off['pipeline'] == 'off (pipeline never)'
    assert on['steps'] == off['steps'] == 5000 and on['faults'] == off['faults'] == 0
    for key in ('digest', 'min_gap_m', 'max_car_body_acceleration_m_s2', 'published', 'kpis'):
        if key == 'published':  # diagnostics and scenes go by wall time
            on[key] = {k: v for k, v in on[key].items() if k in STATE_TOPICS}
            off[key] = {k: v for k, v in off[key].items() if k in STATE_TOPICS}
        assert on[key] == off[key], key
    # the key figures saw every step the worker made: the run statistics' extremes
    assert on['kpis']['samples'] == 5001 and on['kpis']['min_gap_m'] == on['min_gap_m']
    assert on['kpis']['peak_car_body_accel_m_s2'] == on['max_car_body_acceleration_m_s2']
    for topic, mtype in STATE_TOPICS.items():
        assert len(rec_on[topic]) == len(rec_off[topic]) == 5001, topic
        # every field of every message (the CDR padding bytes are not part of a message)
        for a, b in zip(rec_on[topic], rec_off[topic]):
            assert deserialize_message(a, mtype) == deserialize_message(b, mtype), topic
    # the scene, drawn from the worker's snapshots while recording
    assert len(rec_on['/scene']) >= 2
    assert len(set(rec_on['/scene'])) == len(rec_on['/scene'])


def test_a_pipelined_sensed_loop_with_voltage_coils_steps_as_the_node_itself(peer, tmp_path):
    """Noise, latency and voltage-driven coils: the sensed and the true state, bit for bit."""
    runs = {}
    sensing = {'sensor.gap_noise_std': 1e-5, 'sensor.latency': 0.001,
               'actuator.model': 'voltage'}
    for pipeline in ('always', 'never'):
        rec = tmp_path / f'{pipeline}.mcap'
        p = peer.sim(mode='fast', duration=2.0, record=str(rec), pipeline=pipeline,
                     **sensing)
        out, err = p.communicate(timeout=180)
        assert p.returncode == 0, err[-2000:]
        runs[pipeline] = (summary_of(out), _messages(rec))
    (on, rec_on), (off, rec_off) = runs['always'], runs['never']
    assert on['pipeline'] == 'on' and on['steps'] == off['steps'] == 2000
    assert on['digest'] == off['digest'] and on['faults'] == off['faults'] == 0
    assert on['kpis'] == off['kpis'] and on['kpis']['samples'] == 2001  # the true outputs'
    topics = {**STATE_TOPICS, '/truth/magnet_states': m.JointState,
              '/truth/magnet_feedback': m.JointState}
    for topic, mtype in topics.items():
        assert len(rec_on[topic]) == len(rec_off[topic]) == 2001, topic
        for a, b in zip(rec_on[topic], rec_off[topic]):
            assert deserialize_message(a, mtype) == deserialize_message(b, mtype), topic
    # what the controller sees is the sensed gap, not the true one
    sensed = deserialize_message(rec_on['/magnet_states'][-1], m.JointState)
    true = deserialize_message(rec_on['/truth/magnet_states'][-1], m.JointState)
    assert list(sensed.position) != list(true.position)


def test_a_core_process_that_dies_is_a_fault_and_the_node_goes_on_stepping_itself(peer):
    peer.record('diagnostics', DiagnosticArray, RELIABLE)
    p = peer.sim(mode='fast', publish_rate=100.0, diagnostics_period=0.2, on_fault='reset')
    d = peer.wait_diag(lambda d: int(d['steps']) > 500, 60, 'running')
    workers = _workers_of(p.pid)
    assert len(workers) == 1, workers
    os.kill(workers[0], signal.SIGKILL)
    d = peer.wait_diag(lambda d: int(d['faults']) >= 1 and int(d['resets']) >= 1, 30,
                       'the fault and the reset')
    steps = int(d['steps'])
    peer.wait_diag(lambda d: int(d['steps']) > steps + 500, 30, 'stepping again')
    assert p.poll() is None and _workers_of(p.pid) == []
    rc, out, err = peer.stop(p, timeout=20.0)
    assert rc == 0
    # the fault named as the core's error, and the fall-back, in the node's log
    assert 'core error: CoreProcessError: the core process ended during the step' in err, err
    assert 'pipeline: fell back: the core process ended' in err, err
    s = summary_of(out)
    assert s['pipeline'].startswith('off (fell back: the core process ended')
    assert s['faults'] == 1 and s['resets'] >= 1


def test_pause_single_steps_resume_and_reset_take_whole_steps_from_the_pipeline(peer):
    clock = peer.record('clock', Clock)
    peer.record('diagnostics', DiagnosticArray, RELIABLE)
    p = peer.sim(mode='fast', publish_rate=100.0, diagnostics_period=0.1)
    peer.wait_diag(lambda d: int(d['steps']) > 2000, 60, 'running')
    assert peer.call('pause').success
    d = peer.wait_diag(lambda d: d['paused'] == 'true', 10, 'paused')
    steps = int(d['steps'])
    d = peer.more_diagnostics(3)
    assert int(d['steps']) == steps, 'stepped while paused'
    for _ in range(10):
        assert peer.call('step').success
    peer.spin_until(lambda: m.stamp_to_ns(clock[-1].clock) == (steps + 10) * 1_000_000, 10,
                    'ten single steps on /clock')
    d = peer.more_diagnostics(2)
    assert int(d['steps']) == steps + 10 and d['paused'] == 'true'
    assert peer.call('resume').success
    peer.wait_diag(lambda d: int(d['steps']) > steps + 1000, 30, 'running again')
    before = m.stamp_to_ns(clock[-1].clock)
    n = len(clock)
    assert peer.call('reset').success
    peer.wait_diag(lambda d: d['resets'] == '1', 10, 'the reset')
    assert min(m.stamp_to_ns(c.clock) for c in clock[n:]) < before
    rc, out, _ = peer.stop(p, timeout=20.0)
    s = summary_of(out)
    assert rc == 0 and s['pipeline'] == 'on' and s['faults'] == 0


def test_the_pipeline_applies_to_long_fast_runs_and_recorded_ones_on_three_cpus():
    from maglev_sim_ros.ros.params import settings_from_values
    from maglev_sim_ros.ros.sim_pipeline import pipeline_use

    def use(cpus=2, **values):
        return pipeline_use(settings_from_values({'mode': 'fast', **values}), cpus)

    assert use() == (True, '') and use(duration=5.0) == (True, '')
    assert use(duration=4.9) == (False, 'duration below 5 s')
    # recording: the writer process wants a CPU of its own beside the node and the core
    why = 'recording on 2 CPUs: the writer needs one of its own (3 or more pipeline a ' \
          'recorded run)'
    assert use(record='/tmp/x.mcap') == (False, why)
    assert use(3, record='/tmp/x.mcap') == use(16, record='/tmp/x.mcap') == (True, '')
    assert use(duration=1.0, record='/tmp/x.mcap', pipeline='always') == (True, '')
    assert use(pipeline='never') == (False, 'pipeline never')
    assert use(mode='realtime') == (False, 'mode realtime')
    assert use(mode='lockstep', controller='external', pipeline='always') == (
        False, 'mode lockstep')
    # sensors and coils go through the core's process as well
    assert use(**{'sensor.gap_noise_std': 1e-5, 'actuator.model': 'voltage'}) == (True, '')
    assert use(**{'actuator.model': 'current_loop'}) == (True, '')
