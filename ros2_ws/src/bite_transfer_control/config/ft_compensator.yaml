# Parameters of bite_transfer_control/ft_compensator: the defaults.
#   bite-transfer run bite_transfer_control ft_compensator --ros-args --params-file config/ft_compensator.yaml
# Generated from bite_transfer_control/ft_compensator_params.py (a test checks it matches); regenerate with
#   python -m bite_transfer_control.nodes.ft_compensator --print-config > config/ft_compensator.yaml
ft_compensator:
  ros__parameters:
    # the calibration (JSON), loaded at start and written by /calibrate_ft; ~ is expanded; read-only (set at start)
    calibration_file: "~/.ros/bite_transfer/ft_calibration.json"
    # the sensor origin behind the fork tips along fork_tip -z (the compensated torque is about the tips) [m]; in [0, 0.5]; read-only (set at start)
    sensor_offset: 0.16
    # how long /ee_pose messages are kept to pair with raw samples [s]; in [0.05, 5]; read-only (set at start)
    pose_history: 0.5
    # a raw sample without an /ee_pose stamped this near is skipped (and counted) [s]; in (0, 5]; at most pose_history
    pose_lookup_tolerance: 0.03
    # /cmd_twist rate while a calibration runs [Hz]; in [100, 1000]; read-only (set at start)
    command_rate: 200.0
    # static orientations of a calibration (a goal's num_poses 0 means this); in [6, 64]
    num_poses: 8
    # each orientation tilted this far from the start, about axes spread around the fork's x-y plane (too small a tilt is refused: the gravity directions must span 3D) [rad]; in (0, 1.2]
    tilt: 0.6
    # fork rotation speed limit during calibration [rad/s]; in (0, 2]
    max_angular_speed: 0.5
    # P gain from the rotation error to the angular velocity [1/s]; in (0, 50]
    angular_gain: 4.0
    # speed limit of the P law that holds the fork tips in place [m/s]; in (0, 0.1]
    max_linear_speed: 0.02
    # P gain from the tips' drift to their velocity [1/s]; in [0, 50]
    linear_gain: 4.0
    # an orientation is reached within this angle [rad]; in (0, 0.2]
    angle_tolerance: 0.01
    # still at each orientation this long before averaging [s]; in [0, 5]
    settle_time: 0.2
    # the raw wrench is averaged over this long at each orientation [s]; in (0, 10]
    averaging_window: 0.4
    # raw samples needed in an averaging window; in [1, 100000]
    min_samples: 20
    # one orientation reached, settled and recorded within this, or the calibration aborts [s]; in (0, 120]
    pose_timeout: 10.0
    # estimate the payload's full centre of mass (10 unknowns); false: use known_com (the paper's 7 unknowns)
    estimate_com: true
    # the payload's centre of mass in the sensor frame when estimate_com is false (default: the fake hardware's fork with the default carrot) [m]; every value in [-0.5, 0.5]; 3 values
    known_com: [0.0, 0.003, 0.089]
