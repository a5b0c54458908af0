"""Frames, joint names and fixed constants of the stack (ARCHITECTURE.md "Frames and units").

SI units everywhere (m, rad, s, N, N*m, kg); quaternions (x, y, z, w).

* ``base``: the robot base (panda_link0); gravity is -z.
* ``fork_tip``: at the tine tips, +z along the tines, fixed to the Panda hand.
* ``food``: the food item's own frame (centroid, principal axes).
* ``mouth``: origin at the mouth centre on the face plane, +z out of the mouth toward the
  robot, +y up for the person, +x = y cross z.
* ``ft_sensor``: the F/T sensor's own frame (wrenches on /ft_sensor/raw).
"""

from __future__ import annotations

import numpy as np

from bite_transfer_core.transforms import look_at as _look_at

BASE_FRAME = "base"
BASE_FRAMES = ("", BASE_FRAME, "panda_link0")  # frame ids accepted as the robot base ("" = base)
FORK_FRAME = "fork_tip"
FOOD_FRAME = "food"
MOUTH_FRAME = "mouth"
FT_FRAME = "ft_sensor"
CAMERA_FRAME = "camera_color_optical_frame"  # the RGB-D camera's colour optical frame (+z forward, +y down)

ARM_JOINT_NAMES = tuple(f"panda_joint{i}" for i in range(1, 8))
"""The Panda's arm joints, in the order of every joint vector (7,) [rad]."""
FINGER_JOINT_PREFIX = "panda_finger_joint"  # finger joints may appear in a JointState; they are ignored

GRAVITY = np.array([0.0, 0.0, -9.81])  # [m/s^2] in the base frame

# The default mouth frame in base (4, 4): 0.6 m in front of the robot, 0.5 m up, facing it
# (mouth +z along base -x, mouth +y up).
DEFAULT_T_BASE_MOUTH = np.array([
    [0.0, 0.0, -1.0, 0.60],
    [-1.0, 0.0, 0.0, 0.00],
    [0.0, 1.0, 0.0, 0.50],
    [0.0, 0.0, 0.0, 1.00],
])

# A comfortable configuration (every joint within the middle 40 % of its range, the arm in the
# x-z plane) with the fork pointing at the mouth from in front and above: tips at about
# (0.50, 0, 0.62) m in base, fork +z ~50 deg below base +x, tines horizontal.  Found with ik()
# over a grid of seeds and rounded.
HOME_Q = np.array([0.0, -0.66, 0.0, -1.93, 0.0, 1.96, -0.785])

# The default RGB-D camera's optical frame in base: a fixed camera on a post beside and behind the
# robot, at the person's left, looking between the fork at home and the mouth (the fake hardware's
# camera, and the perception nodes' default extrinsics; why there: bite_transfer_control sim/camera.py).
DEFAULT_CAMERA_POSITION = (0.10, -0.36, 0.60)  # [m] in base
DEFAULT_CAMERA_TARGET = (0.55, 0.0, 0.56)      # [m] in base
DEFAULT_T_BASE_CAMERA = _look_at(DEFAULT_CAMERA_POSITION, DEFAULT_CAMERA_TARGET)
DEFAULT_T_BASE_CAMERA.setflags(write=False)
