# The feeding graph: every node of the stack as its own process (ARCHITECTURE.md "Node graph").
#
#   bite-transfer bringup [this file]          # starts them, waits until all are up, Ctrl-C stops all
#   ros2 launch bite_transfer_bringup feeding.launch.py    # the same graph on a native ROS 2 install
#
# Top level: ready_timeout [s] (default 60), stop_timeout [s] (SIGKILL that long after SIGINT;
# default 8), nodes.  Per node (any other key is an error; bite_transfer_bringup/graph.py checks):
#   name             the ROS node name (-r __node:=name), unique; a parameter file needs a section
#                    for it (`name:`, `/**:`)
#   package, executable   as `ros2 run` takes them (found through the ament index)
#   parameter_files  a list; `$(find-pkg-share <package>)` is the package's installed share folder,
#                    a relative path is relative to this file; each must exist
#   parameters       name: value, set after the files (-p name:=value); floats as 5.0, lists of one
#                    kind ([0.0, 0.01]), nested mappings as dotted names; `--set node.name:=value`
#                    overrides them from the command line
#   remappings       from: to (-r from:=to; `__ns: /x` puts the node in a namespace)
#   realtime         a SCHED_FIFO priority 1-99 where the user may set one (root or CAP_SYS_NICE;
#                    else the normal policy, said once); without it the normal policy, always
#   env              NAME: value, added to the node's environment (launch: additional_env)
#   enabled          false leaves the node out (default true; the launch file then omits it)
# A test (test/test_graph.py) checks that launch/feeding.launch.py names the same nodes,
# executables, parameter files, parameters, remappings, priorities and env.
#
# The timeouts below are the ones that hold on a 2-core machine with the camera rendering and the
# perception nodes fitting and tracking next to the 500 Hz loops (bringup perception_bench.py):
# the watchdog's F/T timeout and the follower's and the admittance's watchdog timeouts 0.2 s (0.05 s on a
# graph without the camera; at 0.12 s, two of five demo runs ended on one 123-124 ms gap of the F/T
# stream: the admittance controller still zeroes its twist after 20 ms without a compensated
# reading, and the arm stops 0.1 s after its last command), the camera at 5 Hz, the mouth (tracked
# per camera frame) allowed 1 s (the head moves a few mm/s), the tracker bridging 2 s of a face
# hidden by the fork and not taking a mouth 12 mm off its prediction (the tracker's fork_hold stays
# off here: in two runs with it, the transfer then did not reach its goal); at the goal the
# follower holds the fork relative to the mouth while the person bites (the coordinator's
# hold_at_goal); the planner and the food fit at a higher niceness than the camera and the tracker.
# [s] every node must be up (in the ROS graph) within this: all nine came up in 70 s on two cores with
# 12-27 % of the CPU time taken by the hypervisor (steal), food_perception (nice 5, importing open3d:
# 2.4 s alone) last behind the simulation's 500 Hz loop and camera at SCHED_FIFO; one start took over 90 s
ready_timeout: 180.0

nodes:
  - name: fake_hardware
    package: bite_transfer_control
    executable: fake_hardware
    parameter_files: ["$(find-pkg-share bite_transfer_control)/config/fake_hardware.yaml"]
    # command_timeout 0.2 s, as the graph's other stream timeouts (watchdog, follower): at fake_hardware.yaml's
    # 0.1 s, a fresh clone's `make demo` stalled in bite 2 (the arm not obeying: /cmd_twist dropped 103-189 ms old,
    # F/T -> compensator -> admittance -> fake_hardware on two loaded cores); at 0.2 s three demos of three went
    # past that (one ended MOUTH_LOST on a 23 mm jump of the mouth estimate; two ate the carrot in 5 bites)
    # the camera at 320x240 (the D435 model's intrinsics halved) and 5 Hz on two cores (640x480 is 4x the render, the transport and the
    # tracker's and the fit's work: frames then reached the tracker 1-1.5 s late while the planner ran)
    parameters: {camera_rate: 5.0, camera_width: 320, camera_height: 240, camera_fx: 307.5, camera_fy: 307.5,
                 camera_cx: 159.5, camera_cy: 119.5, camera_priority: 44, head_motion_amplitude: [0.0, 0.01, 0.005], head_motion_period: 20.0,
                 command_timeout: 0.2}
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
    parameters: {watchdog_timeout: 0.2}
    realtime: 35

  - name: watchdog
    package: bite_transfer_control
    executable: watchdog
    parameter_files: ["$(find-pkg-share bite_transfer_control)/config/watchdog.yaml"]
    parameters: {ft_timeout: 0.2, mouth_timeout: 1.0}
    realtime: 40

  - name: trajectory_follower
    package: bite_transfer_control
    executable: trajectory_follower
    parameter_files: ["$(find-pkg-share bite_transfer_control)/config/trajectory_follower.yaml"]
    parameters: {watchdog_timeout: 0.2, mouth_timeout: 1.0}
    realtime: 35

  - name: food_perception
    package: bite_transfer_perception
    executable: food_perception
    parameter_files: ["$(find-pkg-share bite_transfer_perception)/config/food_perception.yaml"]
    parameters: {min_points: 80}   # the food is about 35 px across at 320x240
    nice: 5    # the fit is background work: the camera, the tracker and the loops come first

  - name: mouth_tracker
    package: bite_transfer_perception
    executable: mouth_tracker
    parameter_files: ["$(find-pkg-share bite_transfer_perception)/config/mouth_tracker.yaml"]
    parameters: {camera_rate: 5.0, frame_timeout: 1.0, occlusion_bridge: 2.0, max_innovation: 0.012}
    # the mouth is a safety stream (the follower and the watchdog stop on its silence), so the tracker (5 ms a
    # frame) and the camera's render (camera_priority above) run above the 500 Hz loops, below the physics: at
    # 30, under the loops (which take 1.6 of the two cores with the browser open), the camera went silent for
    # a second at a time and three of three bites from the web page ended MOUTH_LOST or MOUTH_STALE; at 44/42
    # the first bite went through and the page got 5.1 states and 1.6 frames a second (2.7 and 0.8 before)
    realtime: 42

  - name: planner
    package: bite_transfer_planner
    executable: planner
    parameter_files: ["$(find-pkg-share bite_transfer_planner)/config/planner.yaml"]
    # the calmer arm's limits as a preference here: between bites the efficient goals for what is left on
    # the fork can need the wrist to roll past roll_limit (the demo's cut carrot: J_E 0.91 with the limits,
    # 0.56 with calm_slack 0.3, 4 seeds); it costs a second plan (evaluate's plans stay as measured)
    parameters: {calm_slack: 0.3}
    nice: 10   # seconds of search at 100 % of a core: after everything that watches the person

  - name: feeding_coordinator
    package: bite_transfer_control
    executable: feeding_coordinator
    parameter_files: ["$(find-pkg-share bite_transfer_control)/config/feeding_coordinator.yaml"]

  # the page for the person and their caregiver: http://127.0.0.1:8080/ (web_app.yaml: host, port, token);
  # the demo, the replay tests and the feeding graph's tests leave it out (exclude: web_app)
  - name: web_app
    package: bite_transfer_bringup
    executable: web_app
    parameter_files: ["$(find-pkg-share bite_transfer_bringup)/config/web_app.yaml"]
    # STOP is a safety command: first among the normal-policy processes, outside the real-time budget (the
    # kernel's throttle of the SCHED_FIFO loops is what silences the streams on two cores). From the click in a
    # Chromium on the same two cores to the server (tests/test_web_app.py): at nice 0 138 and 391 ms (2 runs), at
    # FIFO 10 1, 5, 249 and 260 ms, at nice -10 6, 8 and 698 ms: the browser beside the graph is most of it; the
    # server to the watchdog took 2-100 ms. (At nice 5 the page got 4 updates and under one frame a second.)
    # The server's thread alone (server_priority) under SCHED_FIFO 50, above the sensors and the loops: a command
    # sent over the socket during a feed was read by the server in a median 4 ms, p90 33 ms, max 0.74 s (a Python
    # client, 130 commands), against 13 ms, 212 ms and 1.1 s with the thread at the process's nice -10.
    parameters: {server_priority: 50}
    nice: -10
