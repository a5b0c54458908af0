"""static_mouth: publish a fixed, open mouth on /mouth_state.

    bite-transfer run bite_transfer_perception static_mouth [--ros-args --params-file config/static_mouth.yaml]
    python -m bite_transfer_perception.nodes.static_mouth --print-config   # the default parameters

The stand-in for the mouth tracker when a person's mouth pose is known (a fixture, a
calibration session, planner tests): like tf2's static_transform_publisher, but for
bite_transfer_msgs/MouthState.  Parameters: static_mouth_params.SCHEMA (frame_id, position
[m], orientation (x, y, z, w), width and height [m], rate [Hz], read-only), validated on start
and on change; a change shows in the next message.

QoS: reliable, depth 1, with a deadline of 2/rate offered so that subscribers that request
a deadline (the mouth stream's staleness matters) are compatible.
"""

from __future__ import annotations

from bite_transfer_core.ros import parameters as ros_params
from bite_transfer_core.ros.main import run_node
from bite_transfer_msgs.msg import MouthState
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

from bite_transfer_perception.static_mouth_params import NODE_NAME, SCHEMA, config_yaml


class StaticMouthPublisher(Node):
    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        rate = ros_params.declare(self, SCHEMA)["rate"]  # ValueError: the reason
        self.add_on_set_parameters_callback(ros_params.on_set_callback(self, SCHEMA))
        qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, deadline=Duration(seconds=2.0 / rate))
        self._pub = self.create_publisher(MouthState, "/mouth_state", qos)
        self._timer = self.create_timer(1.0 / rate, self._publish)

    def _publish(self) -> None:
        v = ros_params.current_values(self, SCHEMA)
        msg = MouthState()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = v["frame_id"]
        msg.detected = True
        msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(x) for x in v["position"])
        o = msg.pose.orientation
        o.x, o.y, o.z, o.w = (float(x) for x in v["orientation"])
        msg.width = float(v["width"])
        msg.height = float(v["height"])
        msg.is_open = True
        msg.confidence = 1.0
        self._pub.publish(msg)


def main(args=None) -> None:
    run_node(StaticMouthPublisher, NODE_NAME, config_yaml, args)


if __name__ == "__main__":
    main()
