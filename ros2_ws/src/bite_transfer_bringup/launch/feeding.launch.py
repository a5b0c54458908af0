"""The feeding graph for a native ROS 2 Jazzy install: ``ros2 launch bite_transfer_bringup feeding.launch.py``.

The same nodes, executables, parameter files, parameters, remappings and SCHED_FIFO priorities as
config/feeding_graph.yaml (what ``bite-transfer bringup`` starts), written out explicitly;
test/test_graph.py checks that the two agree.  The ``chrt -f <priority>`` prefixes need the
permission to set SCHED_FIFO (root, CAP_SYS_NICE, or an rtprio limit in
/etc/security/limits.conf); without it those nodes fail to start: use ``bite-transfer bringup``,
which falls back to the normal policy, or remove the prefixes.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch_ros.actions import Node


def generate_launch_description() -> LaunchDescription:
    control = get_package_share_directory("bite_transfer_control")
    perception = get_package_share_directory("bite_transfer_perception")
    planner = get_package_share_directory("bite_transfer_planner")
    bringup = get_package_share_directory("bite_transfer_bringup")
    return LaunchDescription([
        Node(package="bite_transfer_control", executable="fake_hardware", name="fake_hardware",
             parameters=[os.path.join(control, "config", "fake_hardware.yaml"),
                         {"camera_rate": 5.0, "camera_width": 320, "camera_height": 240, "camera_fx": 307.5,
                          "camera_fy": 307.5, "camera_cx": 159.5, "camera_cy": 119.5, "camera_priority": 44,
                          "head_motion_amplitude": [0.0, 0.01, 0.005], "head_motion_period": 20.0,
                          "command_timeout": 0.2}],
             prefix="chrt -f 45", output="screen"),
        Node(package="bite_transfer_control", executable="ft_compensator", name="ft_compensator",
             parameters=[os.path.join(control, "config", "ft_compensator.yaml")],
             prefix="chrt -f 35", output="screen"),
        Node(package="bite_transfer_control", executable="admittance_controller", name="admittance_controller",
             parameters=[os.path.join(control, "config", "admittance_controller.yaml"),
                         {"watchdog_timeout": 0.2}],
             prefix="chrt -f 35", output="screen"),
        Node(package="bite_transfer_control", executable="watchdog", name="watchdog",
             parameters=[os.path.join(control, "config", "watchdog.yaml"),
                         {"ft_timeout": 0.2, "mouth_timeout": 1.0}],
             prefix="chrt -f 40", output="screen"),
        Node(package="bite_transfer_control", executable="trajectory_follower", name="trajectory_follower",
             parameters=[os.path.join(control, "config", "trajectory_follower.yaml"),
                         {"watchdog_timeout": 0.2, "mouth_timeout": 1.0}],
             prefix="chrt -f 35", output="screen"),
        Node(package="bite_transfer_perception", executable="food_perception", name="food_perception",
             parameters=[os.path.join(perception, "config", "food_perception.yaml"), {"min_points": 80}],
             prefix="nice -n 5", output="screen"),
        Node(package="bite_transfer_perception", executable="mouth_tracker", name="mouth_tracker",
             parameters=[os.path.join(perception, "config", "mouth_tracker.yaml"),
                         {"camera_rate": 5.0, "frame_timeout": 1.0, "occlusion_bridge": 2.0,
                          "max_innovation": 0.012}],
             prefix="chrt -f 42", output="screen"),
        Node(package="bite_transfer_planner", executable="planner", name="planner",
             parameters=[os.path.join(planner, "config", "planner.yaml"), {"calm_slack": 0.3}],
             prefix="nice -n 10", output="screen"),
        Node(package="bite_transfer_control", executable="feeding_coordinator", name="feeding_coordinator",
             parameters=[os.path.join(control, "config", "feeding_coordinator.yaml")],
             output="screen"),
        Node(package="bite_transfer_bringup", executable="web_app", name="web_app",
             parameters=[os.path.join(bringup, "config", "web_app.yaml"), {"server_priority": 50}],
             prefix="nice -n -10", output="screen"),
    ])
