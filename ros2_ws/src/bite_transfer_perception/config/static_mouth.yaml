# Parameters of bite_transfer_perception/static_mouth: the defaults.
#   bite-transfer run bite_transfer_perception static_mouth --ros-args --params-file config/static_mouth.yaml
# Generated from bite_transfer_perception/static_mouth_params.py (a test checks it matches); regenerate with
#   python -m bite_transfer_perception.nodes.static_mouth --print-config > config/static_mouth.yaml
static_mouth:
  ros__parameters:
    # frame of the published mouth pose; not empty
    frame_id: base
    # mouth origin in frame_id [m]; 3 values
    position: [0.6, 0.0, 0.5]
    # mouth frame orientation in frame_id, quaternion (x, y, z, w); mouth +z toward the robot, +y up; 4 values; unit norm (within 0.001)
    orientation: [0.5, -0.5, -0.5, 0.5]
    # open-mouth ellipse full axis along mouth x [m]; in (0, 0.2]
    width: 0.055
    # open-mouth ellipse full axis along mouth y [m]; in (0, 0.2]
    height: 0.045
    # publish rate (the offered QoS deadline is 2 / rate) [Hz]; in [0.1, 1000]; read-only (set at start)
    rate: 30.0
