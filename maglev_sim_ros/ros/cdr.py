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
_I32x3 = struct.Struct('<3i')
_F64x10 = struct.Struct('<10d')
_F32x4 = struct.Struct('<4f')
_STAMP = struct.Struct('<iI')
_U32 = struct.Struct('<I')


class _Writer:
    """Append CDR fields to a bytearray, aligned from the end of the encapsulation header."""

    def __init__(self):
        """Start with the encapsulation header (plain CDR, little-endian)."""
        self.buf = bytearray(_HEADER)

    def align(self, n: int) -> None:
        """Pad to a multiple of ``n`` bytes from the payload's start."""
        pad = -(len(self.buf) - 4) % n
        if pad:
            self.buf += b'\x00' * pad

    def put(self, st: struct.Struct, alignment: int, *values) -> None:
        """Append ``values`` packed by ``st``, aligned to ``alignment`` bytes."""
        self.align(alignment)
        self.buf += st.pack(*values)

    def u32(self, v: int) -> None:
        """Append a ``uint32`` (a length or a count)."""
        self.align(4)
        self.buf += _U32.pack(v)

    def string(self, s: bytes) -> None:
        """Append ``s``: its length with the terminating NUL, its bytes, the NUL."""
        self.u32(len(s) + 1)
        self.buf += s
        self.buf += b'\x00'

    def boolean(self, v: bool) -> None:
        """Append a bool (one byte)."""
        self.buf += b'\x01' if v else b'\x00'


def encode_marker_array(markers, frame_id: str, stamp_ns: int, lifetime_ns: int) -> bytes:
    """
    Return the serialized ``MarkerArray`` of the :class:`PlainMarker` s ``markers``.

    Each in frame ``frame_id``, stamped ``stamp_ns`` (ns), ``action`` ADD, living
    ``lifetime_ns`` (ns), not frame-locked, no per-point colours, texture or mesh.
    """
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    life_sec, life_nsec = divmod(int(lifetime_ns), 1_000_000_000)
    frame = frame_id.encode()
    w = _Writer()
    w.u32(len(markers))
    for mk in markers:
        w.put(_STAMP, 4, sec, nsec)  # header
        w.string(frame)
        w.string(mk.ns.encode())
        w.put(_I32x3, 4, mk.mid, mk.kind, 0)  # id, type, action ADD
        w.put(_F64x10, 8, *mk.position, *mk.orientation, *mk.scale)  # pose, scale
        w.put(_F32x4, 4, *mk.color)
        w.put(_STAMP, 4, life_sec, life_nsec)  # lifetime
        w.boolean(False)  # frame_locked
        pts = mk.points
        w.u32(len(pts))
        if len(pts):
            w.align(8)
            w.buf += np.ascontiguousarray(pts, dtype='<f8').tobytes()
        w.u32(0)  # colors
        w.string(b'')  # texture_resource
        w.put(_STAMP, 4, 0, 0)  # texture: header (stamp, frame_id), format, data
        w.string(b'')
        w.string(b'')
        w.u32(0)
        w.u32(0)  # uv_coordinates
        w.string(mk.text.encode())
        w.string(b'')  # mesh_resource
        w.string(b'')  # mesh_file: filename, data
        w.u32(0)
        w.boolean(False)  # mesh_use_embedded_materials
    return bytes(w.buf)
