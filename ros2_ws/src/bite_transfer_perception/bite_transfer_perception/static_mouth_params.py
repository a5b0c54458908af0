"""The static_mouth node's parameters: one schema (bite_transfer_core.parameters), no rclpy.

A fixed, open mouth: its frame, pose and ellipse axes, and the publish rate.  The descriptors,
the on-set validation and ``config/static_mouth.yaml`` (:func:`config_yaml`) come from SCHEMA.
"""

from __future__ import annotations

import math

from bite_transfer_core.parameters import ParamDef, Range, unique, yaml_text

NODE_NAME = "static_mouth"
DEFAULT_POSITION = [0.60, 0.0, 0.50]
# mouth +z toward the robot (base -x), +y up (base +z): see ARCHITECTURE.md "Frames".
DEFAULT_ORIENTATION = [0.5, -0.5, -0.5, 0.5]
QUATERNION_TOLERANCE = 1e-3  # |norm - 1| accepted for a unit quaternion
MAX_MOUTH_AXIS = 0.2  # [m] an open mouth's ellipse axis is well below this


def _not_empty(value: str) -> str | None:
    return None if value else "frame_id: must not be empty"


def _unit_quaternion(value) -> str | None:
    norm = math.sqrt(sum(v * v for v in value))
    if abs(norm - 1.0) > QUATERNION_TOLERANCE:
        return f"orientation: must be a unit quaternion (x, y, z, w), norm is {norm:.4f}"
    return None


SCHEMA: tuple[ParamDef, ...] = unique((
    ParamDef("frame_id", "str", "base", "frame of the published mouth pose", constraint="not empty",
             validator=_not_empty),
    ParamDef("position", "float_array", DEFAULT_POSITION, "mouth origin in frame_id", "m", length=3),
    ParamDef("orientation", "float_array", DEFAULT_ORIENTATION,
             "mouth frame orientation in frame_id, quaternion (x, y, z, w); mouth +z toward the robot, +y up",
             length=4, constraint=f"unit norm (within {QUATERNION_TOLERANCE:g})", validator=_unit_quaternion),
    ParamDef("width", "float", 0.055, "open-mouth ellipse full axis along mouth x", "m",
             range=Range(0.0, MAX_MOUTH_AXIS, "(]")),
    ParamDef("height", "float", 0.045, "open-mouth ellipse full axis along mouth y", "m",
             range=Range(0.0, MAX_MOUTH_AXIS, "(]")),
    ParamDef("rate", "float", 30.0, "publish rate (the offered QoS deadline is 2 / rate)", "Hz",
             range=Range(0.1, 1000.0), read_only=True),
))

CONFIG_HEADER = """\
Parameters of bite_transfer_perception/static_mouth: the defaults.
  bite-transfer run bite_transfer_perception static_mouth --ros-args --params-file config/static_mouth.yaml
Generated from bite_transfer_perception/static_mouth_params.py (a test checks it matches); regenerate with
  python -m bite_transfer_perception.nodes.static_mouth --print-config > config/static_mouth.yaml
"""


def config_yaml() -> str:
    """config/static_mouth.yaml: every parameter at its default, with its description."""
    return yaml_text(SCHEMA, NODE_NAME, CONFIG_HEADER)
