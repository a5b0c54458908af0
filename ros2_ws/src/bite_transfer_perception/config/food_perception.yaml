# Parameters of bite_transfer_perception/food_perception: the defaults.
#   bite-transfer run bite_transfer_perception food_perception --ros-args --params-file config/food_perception.yaml
# Generated from bite_transfer_perception/food_perception_params.py (a test checks it matches); regenerate with
#   python -m bite_transfer_perception.nodes.food_perception --print-config > config/food_perception.yaml
food_perception:
  ros__parameters:
    # the camera's optical frame origin in base [m]; every value in [-5, 5]; 3 values
    camera_position: [0.1, -0.36, 0.6]
    # the camera's optical frame (+z forward, +y down) in base, quaternion (x, y, z, w); 4 values; unit norm (within 0.001)
    camera_orientation: [-0.659013536, 0.31673828, -0.295515377, 0.614856636]
    # YAML of the per-food-type HSV ranges (config/food_colours.yaml); '' = the built-in defaults (that file's contents); read-only (set at start)
    food_colours_file: ""
    # turn the fork through the views with the trajectory follower (/execute_bite); false: fuse the frames that arrive within passive_window, the fork where it is
    active: true
    # views of a request that asks for 0; in [1, 12]
    num_views: 4
    # the fork's turn about its tines across the active views [rad]; in [0, 6.283185307]
    view_span: 2.0943951023931953
    # the fork's turn rate between views [rad/s]; in [0.05, 1]
    view_angular_speed: 0.5
    # after a turn, the fork still this long before a frame counts [s]; in [0, 5]
    settle_time: 0.3
    # one turn (a goal of /execute_bite) at most this long [s]; in [1, 120]
    move_timeout: 20.0
    # passive: the frames that arrive within this window are fused [s]; in [0.05, 30]
    passive_window: 1.0
    # no camera frame (colour + depth + info) this long: SENSOR_TIMEOUT [s]; in [0.05, 30]
    frame_timeout: 1.0
    # a frame's /ee_pose must be bracketed within this time of its stamp [s]; in [0.001, 1]
    pose_tolerance: 0.05
    # depth window: nearer than the fork tip by at most [m]; in [0, 0.5]
    depth_before: 0.06
    # depth window: farther than the fork tip by at most [m]; in (0, 0.5]
    depth_after: 0.06
    # the food lies within this distance of the fork tips [m]; in [0.01, 0.2]
    reach: 0.07
    # fewer food points after cleaning: NO_FOOD_DETECTED; in [50, 100000]
    min_points: 150
    # grid of the fused cloud (0: none) [m]; in [0, 0.005]
    voxel: 0.0008
    # after a bite the food left is the last one perceived cut by a plane: fit that too and keep it unless a fresh fit explains the cloud better (food_cut_fit); false: a fresh fit every time
    cut_prior: true
    # the food's density (mass = density x volume) [kg/m^3]; in [100, 3000]
    food_density: 1000.0
