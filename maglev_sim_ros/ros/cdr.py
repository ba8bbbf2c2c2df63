"""
The scene's ``visualization_msgs/MarkerArray`` written straight to its wire form (CDR).

One job: the bytes rclpy's ``serialize_message`` gives for a MarkerArray (plain CDR,
little-endian, the 4-byte encapsulation header ``00 01 00 00``), written from plain numbers
instead of message objects. Filling ~30 ``Marker`` objects and having rclpy convert them
took 2-3 ms per scene on this project's 2-core machine, at 30 scenes a second on the
realtime loop's thread; this takes about a tenth of that. ``test_scene.py`` holds the two
byte for byte equal.

CDR: each primitive aligned to its size (8 at most) from the start of the payload (after
the header); strings as a ``uint32`` length counting the terminating NUL, the bytes, the
NUL; sequences as a ``uint32`` count, then the elements. The field order is the installed
(Jazzy) ``Marker.msg``'s, texture and mesh fields included (written empty).
"""

from __future__ import annotations

import struct
from typing import NamedTuple

import numpy as np


class PlainMarker(NamedTuple):
    """
    What a scene marker carries that is not the same in every marker (SI units).

    ``ns``, ``mid`` (the marker's id), ``kind`` (a ``Marker`` type constant);
    ``position`` (3, m), ``orientation`` (quaternion x y z w), ``scale`` (3, m), ``color``
    (r g b a, 0-1), ``points`` (n x 3, m; may be empty), ``text``. Every marker also has
    the frame, the stamp, ``action`` ADD and the lifetime :func:`encode_marker_array` is
    given.
    """

    ns: str
    mid: int
    kind: int
    position: tuple
    orientation: tuple
    scale: tuple
    color: tuple
    points: np.ndarray
    text: str


_HEADER = b'\x00\x01\x00\x00'
_ZEROS = bytes(8)
_STAMP = struct.Struct('<iI')
_U32 = struct.Struct('<I')
_IDS = struct.Struct('<3i')  # id, type, action
_POSE_SCALE = struct.Struct('<10d')  # position, orientation, scale
_COLOR_LIFE = struct.Struct('<4fiI?')  # color, lifetime, frame_locked


def _string(s: str) -> bytes:
    """Return the CDR string ``s`` from a 4-byte aligned start: length with the NUL, bytes, NUL."""
    b = s.encode()
    return _U32.pack(len(b) + 1) + b + b'\x00'


class _Writer:
    """Append CDR fields to a bytearray, aligned from its start."""

    def __init__(self):
        """Start empty (its start is 4-byte aligned in the message)."""
        self.buf = bytearray()

    def align(self, n: int) -> None:
        """Pad to a multiple of ``n`` bytes from the start."""
        self.buf += _ZEROS[:-len(self.buf) % n]

    def u32(self, v: int) -> None:
        """Append a ``uint32`` (a length or a count)."""
        self.align(4)
        self.buf += _U32.pack(v)

    def string(self, s: str) -> None:
        """Append the CDR string ``s`` (:func:`_string`)."""
        self.align(4)
        self.buf += _string(s)


def _tail(text: str) -> bytes:
    """
    Return a marker's fields after ``points``, from a 4-byte aligned start.

    No colours, texture or uv coordinates; ``text``; no mesh. None of them is aligned to
    more than 4 bytes, so the bytes depend on ``text`` only.
    """
    w = _Writer()
    w.u32(0)  # colors
    w.string('')  # texture_resource
    w.align(4)
    w.buf += _STAMP.pack(0, 0)  # texture: header (stamp, frame_id), format, data
    w.string('')
    w.string('')
    w.u32(0)
    w.u32(0)  # uv_coordinates
    w.string(text)
    w.string('')  # mesh_resource
    w.string('')  # mesh_file: filename, data
    w.u32(0)
    w.buf += b'\x00'  # mesh_use_embedded_materials
    return bytes(w.buf)


_NO_TEXT_TAIL = _tail('')


def encode_marker_array(markers, frame_id: str, stamp_ns: int, lifetime_ns: int) -> bytes:
    """
    Return the serialized ``MarkerArray`` of the :class:`PlainMarker` s ``markers``.

    Each in frame ``frame_id``, stamped ``stamp_ns`` (ns), ``action`` ADD, living
    ``lifetime_ns`` (ns), not frame-locked, no per-point colours, texture or mesh. The
    fields of a marker are appended in a few runs (its alignment computed from the
    buffer's length), the parts every marker shares prepared once.
    """
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    life_sec, life_nsec = divmod(int(lifetime_ns), 1_000_000_000)
    header = _STAMP.pack(sec, nsec) + _string(frame_id)  # from a 4-byte aligned start
    names = {}
    buf = bytearray(_HEADER)
    buf += _U32.pack(len(markers))
    for mk in markers:
        buf += _ZEROS[:-(len(buf) - 4) % 4]
        buf += header
        ns = names.get(mk.ns)
        if ns is None:
            ns = names[mk.ns] = _string(mk.ns)
        buf += _ZEROS[:-(len(buf) - 4) % 4]
        buf += ns
        buf += _ZEROS[:-(len(buf) - 4) % 4]
        buf += _IDS.pack(mk.mid, mk.kind, 0)
        buf += _ZEROS[:-(len(buf) - 4) % 8]
        buf += _POSE_SCALE.pack(*mk.position, *mk.orientation, *mk.scale)
        buf += _COLOR_LIFE.pack(*mk.color, life_sec, life_nsec, False)
        buf += _ZEROS[:-(len(buf) - 4) % 4]
        pts = mk.points
        buf += _U32.pack(len(pts))
        if len(pts):
            buf += _ZEROS[:-(len(buf) - 4) % 8]
            buf += np.ascontiguousarray(pts, dtype='<f8').tobytes()
        buf += _NO_TEXT_TAIL if not mk.text else _tail(mk.text)
    return bytes(buf)
