"""static_mouth: publish a fixed, open mouth on /mouth_state.

The stand-in for the mouth tracker when a person's mouth pose is known (a fixture, a
calibration session, planner tests): like tf2's static_transform_publisher, but for
bite_transfer_msgs/MouthState. Parameters (all validated, see ``PARAMS``):

  frame_id (string, base)   position [x, y, z] (m)   orientation [x, y, z, w]
  width, height (m)         rate (Hz)

QoS: reliable, depth 1, with a deadline of 2/rate offered so that subscribers that request
a deadline (the mouth stream's staleness matters) are compatible.
"""

from __future__ import annotations

import math

import rclpy
import rclpy.exceptions
from bite_transfer_msgs.msg import MouthState
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, SetParametersResult
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

DEFAULT_POSITION = [0.60, 0.0, 0.50]
# mouth +z toward the robot (base -x), +y up (base +z): see ARCHITECTURE.md "Frames".
DEFAULT_ORIENTATION = [0.5, -0.5, -0.5, 0.5]


def _check(name: str, value) -> str | None:
    """Reason why ``value`` is not valid for parameter ``name``, or None."""
    if name in ("width", "height"):
        if not (isinstance(value, float) and math.isfinite(value) and 0.0 < value <= 0.2):
            return f"{name} must be in (0, 0.2] m, got {value!r}"
    elif name == "rate":
        if not (isinstance(value, float) and math.isfinite(value) and 0.1 <= value <= 1000.0):
            return f"rate must be in [0.1, 1000] Hz, got {value!r}"
    elif name == "position":
        if len(value) != 3 or not all(math.isfinite(v) for v in value):
            return f"position must be 3 finite values [m], got {list(value)!r}"
    elif name == "orientation":
        if len(value) != 4 or not all(math.isfinite(v) for v in value):
            return f"orientation must be 4 finite values (x, y, z, w), got {list(value)!r}"
        norm = math.sqrt(sum(v * v for v in value))
        if abs(norm - 1.0) > 1e-3:
            return f"orientation must be a unit quaternion, norm is {norm:.4f}"
    elif name == "frame_id":
        if not value:
            return "frame_id must not be empty"
    return None


class StaticMouthPublisher(Node):
    def __init__(self):
        super().__init__("static_mouth")
        self.declare_parameter("frame_id", "base", ParameterDescriptor(
            description="frame of the published mouth pose"))
        self.declare_parameter("position", DEFAULT_POSITION, ParameterDescriptor(
            description="mouth origin in frame_id [m]"))
        self.declare_parameter("orientation", DEFAULT_ORIENTATION, ParameterDescriptor(
            description="mouth frame orientation in frame_id, quaternion (x, y, z, w)"))
        self.declare_parameter("width", 0.055, ParameterDescriptor(
            description="open-mouth ellipse full axis along mouth x [m]",
            floating_point_range=[FloatingPointRange(from_value=0.001, to_value=0.2)]))
        self.declare_parameter("height", 0.045, ParameterDescriptor(
            description="open-mouth ellipse full axis along mouth y [m]",
            floating_point_range=[FloatingPointRange(from_value=0.001, to_value=0.2)]))
        self.declare_parameter("rate", 30.0, ParameterDescriptor(
            description="publish rate [Hz]", read_only=True,
            floating_point_range=[FloatingPointRange(from_value=0.1, to_value=1000.0)]))
        for name in ("frame_id", "position", "orientation", "width", "height", "rate"):
            reason = _check(name, self.get_parameter(name).value)
            if reason:
                raise ValueError(f"static_mouth: invalid parameter: {reason}")
        self.add_on_set_parameters_callback(self._on_set)
        rate = self.get_parameter("rate").value
        qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         deadline=Duration(seconds=2.0 / rate))
        self._pub = self.create_publisher(MouthState, "/mouth_state", qos)
        self._timer = self.create_timer(1.0 / rate, self._publish)

    def _on_set(self, params) -> SetParametersResult:
        for p in params:
            reason = _check(p.name, p.value)
            if reason:
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _publish(self) -> None:
        msg = MouthState()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = self.get_parameter("frame_id").value
        msg.detected = True
        p = self.get_parameter("position").value
        q = self.get_parameter("orientation").value
        msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in p)
        (msg.pose.orientation.x, msg.pose.orientation.y,
         msg.pose.orientation.z, msg.pose.orientation.w) = (float(v) for v in q)
        msg.width = self.get_parameter("width").value
        msg.height = self.get_parameter("height").value
        msg.is_open = True
        msg.confidence = 1.0
        self._pub.publish(msg)


def main(args=None) -> None:
    rclpy.init(args=args)
    node = None
    try:
        node = StaticMouthPublisher()
        rclpy.spin(node)
    except KeyboardInterrupt:
        pass
    except (ValueError, rclpy.exceptions.InvalidParameterValueException) as exc:
        print(f"static_mouth: {exc}", flush=True)
        raise SystemExit(2) from None
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
