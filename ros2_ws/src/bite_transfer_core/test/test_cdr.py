"""The CDR codec of the 500 Hz streams against rclpy's own serialization, both ways."""

import math

import numpy as np
import pytest
from bite_transfer_core.ros.cdr import decode_stamped6, encode_stamped6
from geometry_msgs.msg import TwistStamped, WrenchStamped
from rclpy.serialization import deserialize_message, serialize_message


def _fill(msg, values, sec, nanosec, frame):
    msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id = sec, nanosec, frame
    a, b = (msg.wrench.force, msg.wrench.torque) if isinstance(msg, WrenchStamped) else \
        (msg.twist.linear, msg.twist.angular)
    a.x, a.y, a.z = values[:3]
    b.x, b.y, b.z = values[3:]
    return msg


@pytest.mark.parametrize("msg_type", [WrenchStamped, TwistStamped])
@pytest.mark.parametrize("frame", ["", "b", "base", "fork_tip", "a_frame_of_some_length_17"])
def test_the_bytes_are_rclpys_both_ways(msg_type, frame):
    rng = np.random.default_rng(len(frame))
    values = tuple(float(v) for v in rng.normal(size=6))
    sec, nanosec = 1797420000, 123456789
    ours = encode_stamped6(sec, nanosec, frame, values)
    theirs = serialize_message(_fill(msg_type(), values, sec, nanosec, frame))
    back = deserialize_message(ours, msg_type)
    assert back == _fill(msg_type(), values, sec, nanosec, frame)  # rclpy reads what we write
    assert decode_stamped6(theirs) == (sec, nanosec, frame, values)  # and we read what rclpy writes
    assert len(ours) == len(theirs)


def test_nan_and_inf_pass_through_and_bad_bytes_are_refused():
    _, _, _, v = decode_stamped6(encode_stamped6(1, 2, "base", (math.nan, math.inf, 0, 0, 0, -math.inf)))
    assert math.isnan(v[0]) and v[1] == math.inf and v[5] == -math.inf
    with pytest.raises(ValueError):
        decode_stamped6(b"\x00\x01\x00\x00\x01")
    with pytest.raises(ValueError):
        decode_stamped6(encode_stamped6(1, 2, "base", (0.0,) * 6)[:40])

