# Parameters of bite_transfer_control/trajectory_follower: the defaults.
#   bite-transfer run bite_transfer_control trajectory_follower --ros-args --params-file config/trajectory_follower.yaml
# Generated from bite_transfer_control/trajectory_follower_params.py (a test checks it matches); regenerate with
#   python -m bite_transfer_control.nodes.trajectory_follower --print-config > config/trajectory_follower.yaml
trajectory_follower:
  ros__parameters:
    # highest control rate: a tick per compensated F/T sample (500 Hz), at most this often [Hz]; in [10, 2000]; read-only (set at start)
    rate: 1000.0
    # ExecuteBite feedback rate [Hz]; in [1, 100]; read-only (set at start)
    feedback_rate: 20.0
    # fork_tip speed along the path (a goal may ask for less) [m/s]; in (0, 0.25]
    max_linear_speed: 0.05
    # fork rotation speed bound [rad/s]; in (0, 2]
    max_angular_speed: 0.5
    # the reference moves on while the fork is this near it [m]; in (0, 0.1]; at least goal_tolerance
    follow_radius: 0.01
    # ... and within this angle of it [rad]; in (0, 1]
    follow_angle: 0.1
    # proportional gain on the position error [1/s]; in (0, 50]
    kp_linear: 2.0
    # proportional gain on the rotation error [1/s]; in (0, 50]
    kp_angular: 2.0
    # done within this distance of the last waypoint [m]; in (0, 0.05]
    goal_tolerance: 0.002
    # ... and within this angle of it [rad]; in (0, 0.5]
    goal_angle_tolerance: 0.02
    # done too when the fork has stayed within settle_radius and follow_angle of the goal this long after the reference reached it (the goal moves with the mouth estimate) [s]; in (0, 30]
    settle_time: 1.0
    # see settle_time (a fork held back a centimetre short still waits) [m]; in (0, 0.05]
    settle_radius: 0.0025
    # rotation in the pose metric of the densified path [m/rad]; in (0, 1]
    rotation_weight: 0.05
    # largest gap between densified targets (pose metric) [m]; in (0, 0.05]
    spacing: 0.005
    # compensated force above this ends the bite ABORTED_FORCE [N]; in (0, 50]
    max_force: 3.0
    # no compensated force this long ends the bite ABORTED_FORCE [s]; in (0, 2]
    force_timeout: 0.3
    # no /watchdog/status this long ends the bite ABORTED_WATCHDOG [s]; in (0, 1]
    watchdog_timeout: 0.05
    # no /mouth_state this long ends the bite MOUTH_LOST (one that says not detected ends it at once) [s]; in (0, 5]
    mouth_timeout: 0.3
    # the mouth moving this far between two messages ends the bite MOUTH_LOST [m]; in (0, 0.5]
    max_mouth_jump: 0.02
    # no progress this long while following or backing out (the reference stands still and the fork comes no 1 mm nearer the goal) ends the bite STALLED [s]; in (0, 120]
    stall_timeout: 10.0
    # the final approach of a path to the mouth: from this near the goal a mouth not detected or silent (the food hides it) no longer ends the bite; the fork goes on relative to the last mouth seen and the watchdog is told the mouth is not required [m]; in (0, 0.1]
    blind_distance: 0.03
    # in the final approach of a path to the mouth, a fork held back with this force for contact_time without progress has arrived (at the lips) [N]; in (0, 10]
    contact_force: 0.25
    # see contact_force (a fork creeping through the lips, under 1 mm a second, is still on its way) [s]; in (0, 30]
    contact_time: 3.0
    # the plan's first pose at most this far from the fork [m]; in (0, 0.5]
    start_tolerance: 0.03
    # ... and at most this angle from it [rad]; in (0, 3.2]
    start_angle_tolerance: 0.3
    # speed of the retreat along the mouth axis [m/s]; in (0, 0.25]
    retract_speed: 0.05
    # a goal needs an /ee_pose younger than this [s]; in (0, 2]
    pose_timeout: 0.1
