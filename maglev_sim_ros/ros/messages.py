"""Pure conversions between the core's :class:`StepOutputs` and standard ROS messages.

No node, no publishers: :class:`StepMessages` owns one instance of every outgoing state
message and refills it from a step's outputs (all with the same stamp); the command helpers
parse and build the ``commands`` messages. The topic table is :data:`STATE_TOPICS` plus the
entries in ``sim_node``; docs/ros_interface.md is its prose.

Frames and signs
    The core's vertical quantities are positive **downward**. Messages keep the core's sign
    for the per-magnet and guideway values (their documentation says "down +"), except the
    car-body acceleration, which is a geometry message in the ``car_body`` frame and so
    follows REP 103 (x forward, y left, z up): ``linear.z = -car_body_acceleration`` and
    ``angular.y = car_body_pitch_acceleration`` (a nose-down pitch is a positive rotation about
    y-left).
"""

from __future__ import annotations

from array import array
import math
import struct

import numpy as np
from rclpy.serialization import deserialize_message, serialize_message

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import AccelStamped
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

N_MAGNETS = 8
MAGNET_NAMES = tuple(f'magnet_{k}' for k in range(1, N_MAGNETS + 1))
FEEDBACK_NAMES = (tuple(f'{m}/velocity' for m in MAGNET_NAMES)
                  + tuple(f'{m}/acceleration' for m in MAGNET_NAMES)
                  + tuple(f'{m}/current' for m in MAGNET_NAMES))
GUIDEWAY_NAMES = (tuple(f'{m}/guideway_deflection' for m in MAGNET_NAMES)
                  + tuple(f'{m}/irregularity' for m in MAGNET_NAMES)
                  + ('midspan_displacement',))
LINE_JOINT = 'line'
CAR_BODY_FRAME = 'car_body'

#: key -> (relative topic name, message type) of the per-step state messages, in publish order
STATE_TOPICS = {
    'magnet_states': ('magnet_states', JointState),
    'magnet_feedback': ('magnet_feedback', JointState),
    'clock': ('clock', Clock),
    'car_body_accel': ('car_body/accel', AccelStamped),
    'guideway_state': ('guideway_state', JointState),
    'vehicle_state': ('vehicle_state', JointState),
}

#: the order :meth:`StepMessages.fill` returns them: what a controller reads goes first
STATE_TOPICS_PUBLISH_ORDER = ('magnet_states', 'magnet_feedback', 'clock', 'car_body_accel',
                              'guideway_state', 'vehicle_state')

COMMAND_LABEL_PREFIX = 'stamp='


def stamp_to_ns(stamp) -> int:
    """A ``builtin_interfaces/Time`` as integer nanoseconds."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def ns_to_stamp(ns: int, stamp: Time | None = None) -> Time:
    """Integer nanoseconds as a ``builtin_interfaces/Time`` (filled in place if given)."""
    stamp = Time() if stamp is None else stamp
    stamp.sec, stamp.nanosec = divmod(int(ns), 1_000_000_000)
    return stamp


def serialize_exact(msg) -> bytes:
    """``serialize_message(msg)`` cut to the end of its last field.

    rmw_fastrtps_cpp (Jazzy) sizes the serialized message by its estimate, which counts the
    alignment of element types even for empty sequences: a ``JointState`` with empty
    ``velocity`` and ``effort`` comes out 8 bytes longer than its CDR, and those bytes are
    whatever the buffer held. DDS readers ignore them; strict CDR readers (rosbags) refuse
    the message. The shortest prefix that deserializes to an equal message is the CDR.
    """
    data = serialize_message(msg)
    lo, hi = 4, len(data)  # the 4-byte encapsulation header is always there

    def complete(n):
        try:
            return deserialize_message(data[:n], type(msg)) == msg
        except Exception:  # rclpy raises RMWError for a short buffer
            return False
    if not complete(hi - 1):  # the common case: nothing to cut, one look
        return data
    hi -= 1
    while lo < hi:  # shortest n with complete(n); longer prefixes are complete too
        mid = (lo + hi) // 2
        if complete(mid):
            hi = mid
        else:
            lo = mid + 1
    return data[:hi]


def _doubles(values) -> array:
    """A float64 ``array`` (what rclpy stores for ``float64[]`` without checking each item)."""
    return array('d', values)


class StepMessages:
    """The state messages of one step, reused from step to step (publish copies them)."""

    def __init__(self):
        self.stamp = Time()
        self.clock = Clock()
        self.magnet_states = JointState()
        self.magnet_states.header.frame_id = CAR_BODY_FRAME
        self.magnet_states.name = list(MAGNET_NAMES)
        self.magnet_feedback = JointState()
        self.magnet_feedback.header.frame_id = CAR_BODY_FRAME
        self.magnet_feedback.name = list(FEEDBACK_NAMES)
        self.car_body_accel = AccelStamped()
        self.car_body_accel.header.frame_id = CAR_BODY_FRAME
        self.guideway_state = JointState()
        self.guideway_state.header.frame_id = 'guideway'
        self.guideway_state.name = list(GUIDEWAY_NAMES)
        self.vehicle_state = JointState()
        self.vehicle_state.header.frame_id = 'guideway'
        self.vehicle_state.name = [LINE_JOINT]

    def fill_clock(self, stamp_ns: int) -> Clock:
        """Only the ``clock`` message, at ``stamp_ns``."""
        self.clock.clock = ns_to_stamp(stamp_ns, self.stamp)
        return self.clock

    def fill(self, out, stamp_ns: int):
        """Refill every state message from ``out`` (a ``StepOutputs``) at ``stamp_ns``.

        Returns ``[(key, message), ...]`` in :data:`STATE_TOPICS` order; all share the stamp.
        """
        st = ns_to_stamp(stamp_ns, self.stamp)
        self.clock.clock = st
        ms = self.magnet_states
        ms.header.stamp = st
        ms.position = _doubles(out.gap)
        ms.velocity = _doubles(out.gap_rate)
        ms.effort = _doubles(out.force)
        fb = self.magnet_feedback
        fb.header.stamp = st
        v = _doubles(out.magnet_velocity)
        v.extend(out.magnet_acceleration)
        v.extend(out.current)
        fb.position = v
        acc = self.car_body_accel
        acc.header.stamp = st
        lin, ang = acc.accel.linear, acc.accel.angular
        lin.x = float(out.longitudinal_acceleration)
        lin.z = -float(out.car_body_acceleration)
        ang.y = float(out.car_body_pitch_acceleration)
        gw = self.guideway_state
        gw.header.stamp = st
        g = _doubles(out.guideway_deflection)
        g.extend(out.irregularity)
        g.append(float(out.midspan_displacement))
        gw.position = g
        vs = self.vehicle_state
        vs.header.stamp = st
        vs.position = _doubles((float(out.position),))
        vs.velocity = _doubles((float(out.speed),))
        # what a controller reads goes first, so that it works while the rest is sent
        return [('magnet_states', ms), ('magnet_feedback', fb), ('clock', self.clock),
                ('car_body_accel', acc), ('guideway_state', gw), ('vehicle_state', vs)]


class SerializedStepMessages:
    """The same state messages as :class:`StepMessages`, kept serialized (CDR) and refilled.

    The hot path of ``sim``: converting a message object to its wire form costs more than
    the DDS write itself (the ``name`` strings and ``frame_id`` are converted on every
    publish), yet only the stamp and the values change from step to step. So each message
    is serialized once, at construction, from a :class:`StepMessages` template whose
    values are distinct sentinels; the byte offsets of the stamp and of every value are
    found from the sentinels, and each step writes the new values into those places
    (float64 views into the buffer) and hands the buffer to the publisher's
    ``publish_raw``, which publishes serialized messages as they are. A subscriber
    receives exactly what :meth:`StepMessages.fill` would have sent (the unit tests
    deserialize and compare).
    """

    _STAMP = struct.Struct('<iI')

    def __init__(self):
        tmpl = StepMessages()
        count = [0]

        def sentinels(n):  # distinct doubles that cannot occur by chance in the template
            k0 = count[0]
            count[0] += n
            return [math.pi * 1e200 * (1.0 + k * 1e-9) for k in range(k0 + 1, k0 + n + 1)]

        stamp_sentinel = (0x5A5A5A5A, 0x3C3C3C3C)
        st = tmpl.stamp
        st.sec, st.nanosec = stamp_sentinel
        tmpl.clock.clock = st
        ms = tmpl.magnet_states
        ms.header.stamp = st
        ms_p, ms_v, ms_e = sentinels(N_MAGNETS), sentinels(N_MAGNETS), sentinels(N_MAGNETS)
        ms.position, ms.velocity, ms.effort = _doubles(ms_p), _doubles(ms_v), _doubles(ms_e)
        fb = tmpl.magnet_feedback
        fb.header.stamp = st
        fb_p = sentinels(3 * N_MAGNETS)
        fb.position = _doubles(fb_p)
        acc = tmpl.car_body_accel
        acc.header.stamp = st
        a_lin, a_ang = sentinels(3), sentinels(3)
        acc.accel.linear.x, acc.accel.linear.y, acc.accel.linear.z = a_lin
        acc.accel.angular.x, acc.accel.angular.y, acc.accel.angular.z = a_ang
        gw = tmpl.guideway_state
        gw.header.stamp = st
        gw_p = sentinels(2 * N_MAGNETS + 1)
        gw.position = _doubles(gw_p)
        vs = tmpl.vehicle_state
        vs.header.stamp = st
        vs_p, vs_v = sentinels(1), sentinels(1)
        vs.position, vs.velocity = _doubles(vs_p), _doubles(vs_v)
        stamp_bytes = self._STAMP.pack(*stamp_sentinel)

        self._bufs = {}
        self._stamp_at = {}  # key -> byte offset of its stamp

        def template(key, msg):
            buf = bytearray(serialize_exact(msg))
            at = buf.find(stamp_bytes)
            if at < 0 or buf.find(stamp_bytes, at + 1) >= 0:
                raise RuntimeError(f'{key}: stamp not found once in the serialized template')
            self._bufs[key] = buf
            self._stamp_at[key] = at
            return buf

        def view(buf, values):
            at = buf.find(struct.pack('<d', values[0]))
            if at < 0 or at + 8 * len(values) > len(buf):
                raise RuntimeError('values not found in the serialized template')
            v = np.frombuffer(buf, dtype='<f8', count=len(values), offset=at)
            if list(v) != list(values):
                raise RuntimeError('values not found contiguously in the serialized template')
            return v

        b = template('magnet_states', ms)
        self._gap, self._gap_rate, self._force = view(b, ms_p), view(b, ms_v), view(b, ms_e)
        b = template('magnet_feedback', fb)
        fbv = view(b, fb_p)
        n = N_MAGNETS
        self._mvel, self._macc, self._cur = fbv[:n], fbv[n:2 * n], fbv[2 * n:]
        template('clock', tmpl.clock)
        b = template('car_body_accel', acc)
        self._acc_lin, self._acc_ang = view(b, a_lin), view(b, a_ang)
        b = template('guideway_state', gw)
        gwv = view(b, gw_p)
        self._defl, self._irr, self._mid = gwv[:n], gwv[n:2 * n], gwv[2 * n:]
        b = template('vehicle_state', vs)
        self._pos, self._speed = view(b, vs_p), view(b, vs_v)
        # zero the sentinels: the templates now hold the constant parts only
        for v in (self._gap, self._gap_rate, self._force, fbv, self._acc_lin, self._acc_ang,
                  gwv, self._pos, self._speed):
            v[:] = 0.0
        self._clock_buf, self._clock_at = self._bufs['clock'], self._stamp_at['clock']
        self._stamps = [(self._bufs[k], at) for k, at in self._stamp_at.items()]
        self._order = [(k, self._bufs[k]) for k in STATE_TOPICS_PUBLISH_ORDER]

    def _set_stamp(self, stamp_ns: int) -> None:
        sec, nsec = divmod(stamp_ns, 1_000_000_000)
        pack = self._STAMP.pack_into
        for buf, at in self._stamps:
            pack(buf, at, sec, nsec)

    def fill_clock(self, stamp_ns: int) -> bytearray:
        """Only the serialized ``clock`` message, at ``stamp_ns`` (refilled by the next call)."""
        sec, nsec = divmod(stamp_ns, 1_000_000_000)
        self._STAMP.pack_into(self._clock_buf, self._clock_at, sec, nsec)
        return self._clock_buf

    def fill(self, out, stamp_ns: int):
        """Like :meth:`StepMessages.fill`, but ``[(key, serialized bytearray), ...]``: the
        same list and buffers every call, refilled in place (copy what you keep)."""
        self._set_stamp(stamp_ns)
        self._gap[:] = out.gap
        self._gap_rate[:] = out.gap_rate
        self._force[:] = out.force
        self._mvel[:] = out.magnet_velocity
        self._macc[:] = out.magnet_acceleration
        self._cur[:] = out.current
        lin = self._acc_lin
        lin[0] = out.longitudinal_acceleration
        lin[2] = -float(out.car_body_acceleration)
        self._acc_ang[1] = out.car_body_pitch_acceleration
        self._defl[:] = out.guideway_deflection
        self._irr[:] = out.irregularity
        self._mid[0] = out.midspan_displacement
        self._pos[0] = out.position
        self._speed[0] = out.speed
        return self._order


def outputs_finite(out) -> bool:
    """True if every value a state message would carry is finite (``out``: the core's
    :class:`~maglev_sim_ros.core.stepper.StepOutputs`).

    One sum over everything (the per-magnet arrays are one array, ``per_magnet``): NaN or
    infinity anywhere makes it non-finite (so would values near 1e308, which are a
    diverged state anyway).
    """
    total = (out.t + out.position + out.speed + out.longitudinal_acceleration
             + out.car_body_acceleration + out.car_body_pitch_acceleration
             + out.midspan_displacement)
    return math.isfinite(_add_reduce(out.per_magnet, None) + total)


_add_reduce = np.add.reduce  # ndarray.sum without its Python-level wrapper


# ---------------------------------------------------------------------------- commands
def command_label(stamp_ns: int) -> str:
    """The dimension label that ties a lockstep command to the state stamped ``stamp_ns``."""
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    return f'{COMMAND_LABEL_PREFIX}{sec}.{nsec:09d}'


def make_command(currents, answers_stamp_ns: int | None = None,
                 msg: Float64MultiArray | None = None) -> Float64MultiArray:
    """A ``commands`` message: eight currents (A), optionally answering a state's stamp."""
    msg = Float64MultiArray() if msg is None else msg
    label = 'magnet' if answers_stamp_ns is None else command_label(answers_stamp_ns)
    if not msg.layout.dim:
        msg.layout.dim = [MultiArrayDimension(label=label, size=N_MAGNETS, stride=N_MAGNETS)]
    else:
        msg.layout.dim[0].label = label
    msg.layout.data_offset = 0
    msg.data = _doubles(currents)
    return msg


def command_stamp_ns(msg: Float64MultiArray) -> int | None:
    """The state stamp (ns) a command answers, from its first dimension's label; else None.

    Raises ``ValueError`` if the label starts with ``stamp=`` but is malformed.
    """
    dims = msg.layout.dim
    if not dims:
        return None
    label = dims[0].label
    if not label.startswith(COMMAND_LABEL_PREFIX):
        return None
    body = label[len(COMMAND_LABEL_PREFIX):]
    sec, _, nsec = body.partition('.')
    if not (sec.isdigit() and nsec.isdigit() and len(nsec) == 9):
        raise ValueError(f'malformed command label {label!r} (expected stamp=<sec>.<9-digit '
                         f'nanosec>)')
    return int(sec) * 1_000_000_000 + int(nsec)


def command_values(msg: Float64MultiArray):
    """The command's values, honouring ``layout.data_offset``."""
    off = msg.layout.data_offset
    data = msg.data
    return data[off:] if off else data


# ---------------------------------------------------------------------------- diagnostics
LEVELS = {'OK': DiagnosticStatus.OK, 'WARN': DiagnosticStatus.WARN,
          'ERROR': DiagnosticStatus.ERROR, 'STALE': DiagnosticStatus.STALE}


def diagnostics_message(stamp_ns: int, level: str, message: str, values: dict,
                        name: str = 'maglev_sim: simulation',
                        hardware_id: str = 'maglev_sim') -> DiagnosticArray:
    """One ``DiagnosticArray`` with a single status; ``values`` become key/value strings."""
    arr = DiagnosticArray()
    arr.header.stamp = ns_to_stamp(stamp_ns)
    st = DiagnosticStatus()
    st.level = LEVELS[level]
    st.name = name
    st.message = message
    st.hardware_id = hardware_id
    st.values = [KeyValue(key=str(k), value=_fmt(v)) for k, v in values.items()]
    arr.status = [st]
    return arr


def _fmt(v) -> str:
    if isinstance(v, bool):
        return 'true' if v else 'false'
    if isinstance(v, float):
        return f'{v:.6g}'
    return str(v)


def diagnostics_values(msg: DiagnosticArray) -> dict:
    """The key/value pairs of the first status, as a dict of strings (for tests and tools)."""
    return {kv.key: kv.value for kv in msg.status[0].values} if msg.status else {}
