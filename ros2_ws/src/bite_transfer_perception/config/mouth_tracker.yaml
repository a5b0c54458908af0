# Parameters of bite_transfer_perception/mouth_tracker: the defaults.
#   bite-transfer run bite_transfer_perception mouth_tracker --ros-args --params-file config/mouth_tracker.yaml
# Generated from bite_transfer_perception/mouth_tracker_params.py (a test checks it matches); regenerate with
#   python -m bite_transfer_perception.nodes.mouth_tracker --print-config > config/mouth_tracker.yaml
mouth_tracker:
  ros__parameters:
    # the camera's optical frame origin in base [m]; every value in [-5, 5]; 3 values
    camera_position: [0.1, -0.36, 0.6]
    # the camera's optical frame (+z forward, +y down) in base, quaternion (x, y, z, w); 4 values; unit norm (within 0.001)
    camera_orientation: [-0.659013536, 0.31673828, -0.295515377, 0.614856636]
    # the user's open mouth: ellipse full axis along mouth x (d_m) [m]; in (0, 0.2]
    mouth_width: 0.05
    # the user's open mouth: ellipse full axis along mouth y (d_m) [m]; in (0, 0.2]
    mouth_height: 0.04
    # a mouth nearer the camera than this is not accepted [m]; in [0.05, 5]
    min_depth: 0.2
    # a mouth farther from the camera than this is not accepted [m]; in [0.05, 10]; greater than min_depth
    max_depth: 1.5
    # inner-lip gap / mouth-corner width above which the mouth is open; in (0, 1)
    open_ratio: 0.15
    # a frame without the face or the mouth (the fork in front of it) this soon after a good one is bridged by the filter's prediction (held after 2 camera periods; 0: never) [s]; in [0, 2]
    occlusion_bridge: 0.0
    # a mouth measured farther than this from the filter's prediction is not taken (a frame without the mouth: see occlusion_bridge); 0: every measurement is taken [m]; in [0, 0.5]
    max_innovation: 0.0
    # while the fork or the food (/ee_pose, /food_geometry) is in front of the mouth in the image, the mouth is held (not measured) for at most this long after the last good frame (0: off) [s]; in [0, 60]
    fork_hold: 0.0
    # the mouth's image region for the fork check: its ellipse grown by this [m]; in [0, 0.2]
    occlusion_margin: 0.03
    # fork points at most this much nearer the camera than the mouth count for the fork check [m]; in [0, 1]
    occlusion_depth: 0.15
    # a frame stamped longer ago than this is stale (detected = false) [s]; in [0.01, 10]
    frame_timeout: 0.5
    # the camera's frame rate: a frame is overdue after 1.5 periods (one is bridged by the filter); the offered QoS deadline is 2 periods [Hz]; in [0.5, 120]; read-only (set at start)
    camera_rate: 10.0
    # faces looked for (the nearest is the user); in [1, 10]; read-only (set at start)
    max_faces: 3
    # the constant-velocity filter's pose gain per frame (1: no smoothing); in (0, 1]
    filter_alpha: 0.7
    # the filter's velocity gain per frame (below 2: stable for any filter_alpha in (0, 1], as an alpha-beta filter needs beta < 4 - 2 alpha); in [0, 2)
    filter_beta: 0.4
