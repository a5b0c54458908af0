"""The camera's extrinsics as node parameters (shared by food_perception and mouth_tracker).

There is no tf2 here: the fixed RGB-D camera's optical frame in ``base`` is two parameters,
``camera_position`` [m] and ``camera_orientation`` (x, y, z, w), defaulting to the default
camera of the stack (``bite_transfer_core.frames.DEFAULT_T_BASE_CAMERA``, where the fake hardware's
camera is).  Calibrate them for a real camera (a hand-eye calibration) and set them in the
params file.
"""

from __future__ import annotations

import math

import numpy as np
from bite_transfer_core.frames import DEFAULT_T_BASE_CAMERA
from bite_transfer_core.parameters import ParamDef, Range
from bite_transfer_core.transforms import matrix_to_quat, pose_to_matrix

QUATERNION_TOLERANCE = 1e-3
MAX_CAMERA_DISTANCE = 5.0  # [m] from the robot base: a camera of this stack is within reach of the scene

DEFAULT_POSITION = [round(float(x), 6) for x in DEFAULT_T_BASE_CAMERA[:3, 3]]
DEFAULT_ORIENTATION = [round(float(x), 9) for x in matrix_to_quat(DEFAULT_T_BASE_CAMERA[:3, :3])]


def _unit_quaternion(value) -> str | None:
    norm = math.sqrt(sum(v * v for v in value))
    if abs(norm - 1.0) > QUATERNION_TOLERANCE:
        return f"camera_orientation: must be a unit quaternion (x, y, z, w), norm is {norm:.4f}"
    return None


EXTRINSICS: tuple[ParamDef, ...] = (
    ParamDef("camera_position", "float_array", DEFAULT_POSITION, "the camera's optical frame origin in base", "m",
             length=3, range=Range(-MAX_CAMERA_DISTANCE, MAX_CAMERA_DISTANCE)),
    ParamDef("camera_orientation", "float_array", DEFAULT_ORIENTATION,
             "the camera's optical frame (+z forward, +y down) in base, quaternion (x, y, z, w)", length=4,
             constraint=f"unit norm (within {QUATERNION_TOLERANCE:g})", validator=_unit_quaternion),
)


def t_base_camera(values: dict) -> np.ndarray:
    """T_base_camera (4, 4) from the parameter values (the quaternion normalised)."""
    q = np.asarray(values["camera_orientation"], dtype=float)
    return pose_to_matrix(np.asarray(values["camera_position"], dtype=float), q / np.linalg.norm(q))
