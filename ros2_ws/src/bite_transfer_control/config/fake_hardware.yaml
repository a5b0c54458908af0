# Parameters of bite_transfer_control/fake_hardware: the defaults.
#   bite-transfer run bite_transfer_control fake_hardware --ros-args --params-file config/fake_hardware.yaml
# Generated from bite_transfer_control/fake_hardware_params.py (a test checks it matches); regenerate with
#   python -m bite_transfer_control.nodes.fake_hardware --print-config > config/fake_hardware.yaml
fake_hardware:
  ros__parameters:
    # fixed physics step rate [Hz]; in [100, 5000]; read-only (set at start)
    physics_rate: 1000.0
    # sim seconds per wall second; 0 = as fast as possible (anything but 1 needs use_sim_time); in [0, 50]; read-only (set at start)
    real_time_factor: 1.0
    # /ft_sensor/raw rate [Hz]; in (1, 10000]; divides physics_rate; read-only (set at start)
    ft_rate: 500.0
    # /joint_states and /ee_pose rate [Hz]; in (1, 10000]; divides physics_rate; read-only (set at start)
    state_rate: 100.0
    # /sim/mouth_state rate [Hz]; in (1, 10000]; divides physics_rate; read-only (set at start)
    mouth_rate: 50.0
    # camera rate (0 = no camera) [Hz]; in [0, 10000]; divides physics_rate; read-only (set at start)
    camera_rate: 10.0
    # the camera process under SCHED_FIFO at this priority, as a camera driver's thread (below the physics and the control loops; 0: the normal policy); in [0, 44]; read-only (set at start)
    camera_priority: 0
    # /clock rate under use_sim_time [Hz]; in (1, 10000]; divides physics_rate; read-only (set at start)
    clock_rate: 1000.0
    # the arm stops this long after the last /cmd_twist; a command stamped further from the clock is dropped [s]; in [0.005, 1]; read-only (set at start)
    command_timeout: 0.1
    # seed of the sensor noise and the camera drops; in [0, 2147483647]; read-only (set at start)
    seed: 0
    # fork_tip speed limit (/cmd_twist is clamped) [m/s]; in (0, 1]
    max_linear_speed: 0.25
    # fork_tip angular speed limit [rad/s]; in (0, 3]
    max_angular_speed: 1.0
    # joint speed limit [rad/s]; in (0, 2.6]
    max_joint_speed: 1.5
    # home joint angles panda_joint1..7 (start and /sim/reset) [rad]; 7 values; read-only (set at start)
    home: [0.0, -0.66, 0.0, -1.93, 0.0, 1.96, -0.785]
    # F/T force noise, standard deviation per axis [N]; in [0, 5]
    force_noise: 0.02
    # F/T torque noise, standard deviation per axis [N m]; in [0, 0.5]
    torque_noise: 0.0005
    # F/T force bias (sensor frame) [N]; every value in [-20, 20]; 3 values
    force_bias: [0.35, -0.2, 0.55]
    # F/T torque bias (sensor frame) [N m]; every value in [-2, 2]; 3 values
    torque_bias: [0.012, -0.008, 0.004]
    # fork + mount beyond the sensor [kg]; in [0, 1]
    fork_mass: 0.05
    # density of the food [kg/m^3]; in [100, 3000]
    food_density: 1000.0
    # stiffness of the person's face, lips and mouth [N/m]; in [1, 100000]
    contact_stiffness: 400.0
    # mouth frame origin at rest, in base [m]; every value in [-1.5, 1.5]; 3 values
    mouth_position: [0.6, 0.0, 0.5]
    # mouth frame orientation in base (x, y, z, w): +z out of the mouth toward the robot, +y up; 4 values; unit norm (within 0.001)
    mouth_orientation: [0.5, -0.5, -0.5, 0.5]
    # open-mouth ellipse full axis along mouth x [m]; in (0, 0.2]
    mouth_width: 0.055
    # open-mouth ellipse full axis along mouth y [m]; in (0, 0.2]
    mouth_height: 0.045
    # mouth tube depth behind the face plane [m]; in (0, 0.12]
    mouth_depth: 0.06
    # slow head motion amplitude along base x, y, z [m]; every value in [-0.1, 0.1]; 3 values
    head_motion_amplitude: [0.0, 0.0, 0.0]
    # head motion period (0 = still) [s]; in [0, 600]
    head_motion_period: 0.0
    # the fork still this long with food in the mouth before the person bites [s]; in [0, 10]
    bite_dwell: 0.5
    # food this far past the face plane, in the mouth opening, can be bitten [m]; in [0, 0.05]
    bite_depth: 0.005
    # the bite's pull on the food, into the mouth [N]; in [0, 20]
    pull_force: 1.5
    # how long the bite pulls [s]; in (0, 2]
    pull_duration: 0.3
    # food on the fork at start; one of carrot, cantaloupe, celery, strawberry; read-only (set at start)
    food_type: carrot
    # scale of the built-in size along food x, y, z; every value in [0.25, 4]; 3 values; read-only (set at start)
    food_scale: [1.0, 1.0, 1.0]
    # food centroid in fork_tip [m]; 3 values; within 0.05 m of the tips; read-only (set at start)
    food_position_on_fork: [0.0, 0.0, -0.006]
    # food frame in fork_tip (x, y, z, w); 4 values; unit norm (within 0.001); read-only (set at start)
    food_orientation_on_fork: [-0.7071067811865476, 0.0, 0.0, 0.7071067811865476]
    # image width [px]; in [16, 1920]; read-only (set at start)
    camera_width: 640
    # image height [px]; in [16, 1080]; read-only (set at start)
    camera_height: 480
    # focal length along x [px]; in [1, 10000]; read-only (set at start)
    camera_fx: 615.0
    # focal length along y [px]; in [1, 10000]; read-only (set at start)
    camera_fy: 615.0
    # principal point x [px]; in [0, 1920]; read-only (set at start)
    camera_cx: 319.5
    # principal point y [px]; in [0, 1080]; read-only (set at start)
    camera_cy: 239.5
    # optical frame origin in base [m]; every value in [-3, 3]; 3 values; read-only (set at start)
    camera_position: [0.1, -0.36, 0.6]
    # optical frame in base (x, y, z, w): +z forward, +x right, +y down; 4 values; unit norm (within 0.001); read-only (set at start)
    camera_orientation: [-0.659013536, 0.31673828, -0.295515377, 0.614856636]
    # nearest depth the camera measures [m]; in [0.01, 1]; read-only (set at start)
    camera_near: 0.05
    # farthest depth (beyond it the depth reads this) [m]; in [0.5, 20]; read-only (set at start)
    camera_far: 3.0
    # fault: no F/T messages
    fault_ft_stop: false
    # fault: the F/T values stop changing (stamps go on)
    fault_ft_freeze: false
    # fault: a change to a non-zero value adds one force spike of this size along sensor -z for fault_ft_spike_duration [N]; in [-500, 500]
    fault_ft_spike: 0.0
    # fault: how long a spike lasts [s]; in (0, 1]
    fault_ft_spike_duration: 0.02
    # fault: NaN wrenches
    fault_ft_nan: false
    # fault: F/T messages leave this late (stamps keep the measurement time) [s]; in [0, 2]
    fault_ft_delay: 0.0
    # fault: probability that a camera frame is dropped; in [0, 1]
    fault_camera_drop: 0.0
    # fault: the head is moved by this offset (base) [m]; every value in [-0.2, 0.2]; 3 values
    fault_head_jerk: [0.0, 0.0, 0.0]
    # fault: /sim/mouth_state reports the mouth not detected (the face hidden, as a tracker would report it)
    fault_mouth_hidden: false
