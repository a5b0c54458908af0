# The feeding graph: every node of the stack as its own process (ARCHITECTURE.md "Node graph").
#
#   bite-transfer bringup [this file]          # starts them, waits until all are up, Ctrl-C stops all
#   ros2 launch bite_transfer_bringup feeding.launch.py    # the same graph on a native ROS 2 install
#
# Per node: package and executable (as `ros2 run` takes them), name (the ROS node name),
# parameter_files (`$(find-pkg-share <package>)` is the package's installed share folder; a
# relative path is relative to this file), parameters (set after the files, as -p name:=value),
# remappings (from: to), and realtime (a SCHED_FIFO priority where the user may set one: root or
# CAP_SYS_NICE; else the node runs under the normal policy).  A test checks that the launch file
# names the same executables, parameter files, parameters, remappings and priorities.
#
# The timeouts below are the ones that hold on a 2-core machine with the camera rendering and the
# perception nodes fitting and tracking next to the 500 Hz loops (bringup perception_bench.py):
# the watchdog's F/T timeout and the follower's and the admittance's watchdog timeouts 0.12 s (0.05 s on a graph
# without the camera), the camera at 5 Hz, the mouth (tracked per camera frame) allowed 0.6 s.
ready_timeout: 90.0   # [s] every node must be up (in the ROS graph) within this

nodes:
  - name: fake_hardware
    package: bite_transfer_control
    executable: fake_hardware
    parameter_files: ["$(find-pkg-share bite_transfer_control)/config/fake_hardware.yaml"]
    parameters: {camera_rate: 5.0, head_motion_amplitude: [0.0, 0.01, 0.005], head_motion_period: 20.0}
    realtime: 45

  - name: ft_compensator
    package: bite_transfer_control
    executable: ft_compensator
    parameter_files: ["$(find-pkg-share bite_transfer_control)/config/ft_compensator.yaml"]
    realtime: 35

  - name: admittance_controller
    package: bite_transfer_control
    executable: admittance_controller
    parameter_files: ["$(find-pkg-share bite_transfer_control)/config/admittance_controller.yaml"]
    parameters: {watchdog_timeout: 0.12}
    realtime: 35

  - name: watchdog
    package: bite_transfer_control
    executable: watchdog
    parameter_files: ["$(find-pkg-share bite_transfer_control)/config/watchdog.yaml"]
    parameters: {ft_timeout: 0.12, mouth_timeout: 0.6}
    realtime: 40

  - name: trajectory_follower
    package: bite_transfer_control
    executable: trajectory_follower
    parameter_files: ["$(find-pkg-share bite_transfer_control)/config/trajectory_follower.yaml"]
    parameters: {watchdog_timeout: 0.12, mouth_timeout: 0.6}
    realtime: 35

  - name: food_perception
    package: bite_transfer_perception
    executable: food_perception
    parameter_files: ["$(find-pkg-share bite_transfer_perception)/config/food_perception.yaml"]

  - name: mouth_tracker
    package: bite_transfer_perception
    executable: mouth_tracker
    parameter_files: ["$(find-pkg-share bite_transfer_perception)/config/mouth_tracker.yaml"]

  - name: planner
    package: bite_transfer_planner
    executable: planner
    parameter_files: ["$(find-pkg-share bite_transfer_planner)/config/planner.yaml"]

  - name: feeding_coordinator
    package: bite_transfer_control
    executable: feeding_coordinator
    parameter_files: ["$(find-pkg-share bite_transfer_control)/config/feeding_coordinator.yaml"]
