"""The trajectory_follower node's parameters: one schema (bite_transfer_core.parameters), no rclpy.

The follower's speeds, radii and gains (follower.FollowerParams, paper Appendix C: 0.05 m/s
and 0.5 rad/s by default), what ends a bite early (bite_execution.ExecutionLimits) and the
control rate.  Descriptors, on-set validation and ``config/trajectory_follower.yaml`` come
from SCHEMA; :func:`build` makes the library's parameter objects (and checks their ties).
"""

from __future__ import annotations

from bite_transfer_core.parameters import ParamDef, Range, unique, yaml_text

from bite_transfer_control.bite_execution import ExecutionLimits
from bite_transfer_control.follower import FollowerParams

NODE_NAME = "trajectory_follower"
FOLLOWER_NAMES = tuple(FollowerParams.__dataclass_fields__)
LIMIT_NAMES = tuple(ExecutionLimits.__dataclass_fields__)

SCHEMA: tuple[ParamDef, ...] = unique((
    ParamDef("rate", "float", 1000.0, "highest control rate: a tick per compensated F/T sample (500 Hz), at most "
             "this often", "Hz", range=Range(10.0, 2000.0), read_only=True),
    ParamDef("feedback_rate", "float", 20.0, "ExecuteBite feedback rate", "Hz", range=Range(1.0, 100.0),
             read_only=True),
    ParamDef("max_linear_speed", "float", 0.05, "fork_tip speed along the path (a goal may ask for less)", "m/s",
             range=Range(0.0, 0.25, "(]")),
    ParamDef("max_angular_speed", "float", 0.5, "fork rotation speed bound", "rad/s", range=Range(0.0, 2.0, "(]")),
    ParamDef("follow_radius", "float", 0.01, "the reference moves on while the fork is this near it", "m",
             range=Range(0.0, 0.1, "(]"), constraint="at least goal_tolerance"),
    ParamDef("follow_angle", "float", 0.1, "... and within this angle of it", "rad", range=Range(0.0, 1.0, "(]")),
    ParamDef("kp_linear", "float", 2.0, "proportional gain on the position error", "1/s", range=Range(0.0, 50.0, "(]")),
    ParamDef("kp_angular", "float", 2.0, "proportional gain on the rotation error", "1/s",
             range=Range(0.0, 50.0, "(]")),
    ParamDef("goal_tolerance", "float", 0.002, "done within this distance of the last waypoint", "m",
             range=Range(0.0, 0.05, "(]")),
    ParamDef("goal_angle_tolerance", "float", 0.02, "... and within this angle of it", "rad",
             range=Range(0.0, 0.5, "(]")),
    ParamDef("settle_time", "float", 1.0, "done too when the fork has stayed within settle_radius and follow_angle "
             "of the goal this long after the reference reached it (the goal moves with the mouth estimate)", "s",
             range=Range(0.0, 30.0, "(]")),
    ParamDef("settle_radius", "float", 0.0025, "see settle_time (a fork held back a centimetre short still waits)",
             "m", range=Range(0.0, 0.05, "(]")),
    ParamDef("rotation_weight", "float", 0.05, "rotation in the pose metric of the densified path", "m/rad",
             range=Range(0.0, 1.0, "(]")),
    ParamDef("spacing", "float", 0.005, "largest gap between densified targets (pose metric)", "m",
             range=Range(0.0, 0.05, "(]")),
    ParamDef("max_force", "float", 3.0, "compensated force above this ends the bite ABORTED_FORCE", "N",
             range=Range(0.0, 50.0, "(]")),
    ParamDef("force_timeout", "float", 0.3, "no compensated force this long ends the bite ABORTED_FORCE", "s",
             range=Range(0.0, 2.0, "(]")),
    ParamDef("watchdog_timeout", "float", 0.05, "no /watchdog/status this long ends the bite ABORTED_WATCHDOG", "s",
             range=Range(0.0, 1.0, "(]")),
    ParamDef("mouth_timeout", "float", 0.3, "no /mouth_state this long ends the bite MOUTH_LOST (one that says "
             "not detected ends it at once)", "s", range=Range(0.0, 5.0, "(]")),
    ParamDef("max_mouth_jump", "float", 0.02, "the mouth moving this far between two messages ends the bite "
             "MOUTH_LOST", "m", range=Range(0.0, 0.5, "(]")),
    ParamDef("stall_timeout", "float", 10.0, "no progress this long while following or backing out (the reference "
             "stands still and the fork comes no 1 mm nearer the goal) ends the bite STALLED", "s",
             range=Range(0.0, 120.0, "(]")),
    ParamDef("blind_distance", "float", 0.03, "the final approach of a path to the mouth: from this near the goal a "
             "mouth not detected or silent (the food hides it) no longer ends the bite; the fork goes on relative to "
             "the last mouth seen and the watchdog is told the mouth is not required", "m",
             range=Range(0.0, 0.1, "(]")),
    ParamDef("contact_force", "float", 0.25, "in the final approach of a path to the mouth, a fork held back with "
             "this force for contact_time without progress has arrived (at the lips)", "N",
             range=Range(0.0, 10.0, "(]")),
    ParamDef("contact_time", "float", 3.0, "see contact_force (a fork creeping through the lips, under 1 mm a "
             "second, is still on its way)", "s", range=Range(0.0, 30.0, "(]")),
    ParamDef("start_tolerance", "float", 0.03, "the plan's first pose at most this far from the fork", "m",
             range=Range(0.0, 0.5, "(]")),
    ParamDef("start_angle_tolerance", "float", 0.3, "... and at most this angle from it", "rad",
             range=Range(0.0, 3.2, "(]")),
    ParamDef("retract_speed", "float", 0.05, "speed of the retreat along the mouth axis", "m/s",
             range=Range(0.0, 0.25, "(]")),
    ParamDef("pose_timeout", "float", 0.1, "a goal needs an /ee_pose younger than this", "s",
             range=Range(0.0, 2.0, "(]")),
))


def build(values: dict) -> tuple[FollowerParams, ExecutionLimits]:
    """The library's parameters from all values; ValueError with the reason."""
    follower = FollowerParams(**{n: float(values[n]) for n in FOLLOWER_NAMES})
    limits = ExecutionLimits(**{n: float(values[n]) for n in LIMIT_NAMES})
    return follower, limits


CONFIG_HEADER = """\
Parameters of bite_transfer_control/trajectory_follower: the defaults.
  bite-transfer run bite_transfer_control trajectory_follower --ros-args --params-file config/trajectory_follower.yaml
Generated from bite_transfer_control/trajectory_follower_params.py (a test checks it matches); regenerate with
  python -m bite_transfer_control.nodes.trajectory_follower --print-config > config/trajectory_follower.yaml
"""


def config_yaml() -> str:
    return yaml_text(SCHEMA, NODE_NAME, CONFIG_HEADER)
