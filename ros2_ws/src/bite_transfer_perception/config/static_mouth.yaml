# Parameters of bite_transfer_perception/static_mouth (see the node's docstring).
# bite-transfer run bite_transfer_perception static_mouth --ros-args --params-file <this file>
static_mouth:
  ros__parameters:
    frame_id: base
    position: [0.60, 0.0, 0.50]          # [m]
    orientation: [0.5, -0.5, -0.5, 0.5]  # mouth +z toward the robot, +y up (x, y, z, w)
    width: 0.055                         # [m]
    height: 0.045                        # [m]
    rate: 30.0                           # [Hz]
