"""CDR bytes of the 500 Hz control streams, without rclpy's Python message objects.

geometry_msgs/WrenchStamped and geometry_msgs/TwistStamped have one layout: a std_msgs/Header
(int32 sec, uint32 nanosec, string frame_id) and six float64.  rclpy takes about 25 us to turn
such a message into a Python object (the generated ``__init__`` imports its field types on every
call) and 6 us to build one; with a subscription created ``raw=True`` (or a polled one) the node
gets the serialized bytes, and ``Publisher.publish`` accepts bytes, so the F/T and command loops
decode and encode them here in about 1.5 us.  The format is what rmw_fastrtps writes: an
encapsulation header (CDR, little endian) and XCDR1 alignment relative to the body; the tests
check it against ``rclpy.serialization`` both ways.
"""

from __future__ import annotations

import struct

ENCAPSULATION = b"\x00\x01\x00\x00"  # CDR_LE, options 0
_HEAD = struct.Struct("<iII")  # sec, nanosec, frame_id length (with its NUL)
_SIX = struct.Struct("<6d")


def encode_stamped6(sec: int, nanosec: int, frame_id: str, values) -> bytes:
    """A WrenchStamped (force, torque) or TwistStamped (linear, angular) message's bytes."""
    frame = frame_id.encode() + b"\x00"
    body = 12 + len(frame)
    pad = b"\x00" * (-body % 8)
    return ENCAPSULATION + _HEAD.pack(sec, nanosec, len(frame)) + frame + pad + _SIX.pack(*values)


def decode_stamped6(data: bytes) -> tuple[int, int, str, tuple[float, ...]]:
    """(sec, nanosec, frame_id, the six values) of a WrenchStamped or TwistStamped message's
    bytes; ValueError for bytes of another layout."""
    if len(data) < 16 or data[:2] != ENCAPSULATION[:2]:
        raise ValueError("not a little-endian CDR message")
    sec, nanosec, n = _HEAD.unpack_from(data, 4)
    body = 12 + n
    offset = 4 + body + (-body % 8)
    if n < 1 or len(data) < offset + 48:
        raise ValueError(f"not a stamped six-float message ({len(data)} bytes, frame_id of {n})")
    frame = data[16:16 + n - 1].decode(errors="replace")
    return sec, nanosec, frame, _SIX.unpack_from(data, offset)
