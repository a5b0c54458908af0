"""The ft_compensator node's parameters: one schema (bite_transfer_core.parameters), no rclpy.

Where the calibration lives, the compensation (the sensor's offset behind the fork tips, how
far in time a pose may be from a raw sample), and the calibration motion
(calibration_sequence.SequenceConfig).  The descriptors, the on-set validation and
``config/ft_compensator.yaml`` (:func:`config_yaml`) come from SCHEMA; :func:`build` turns a
full set of values into the configuration (and checks what ties them together).  The motion's
parameters may change at run time and apply to the next /calibrate_ft goal.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

from bite_transfer_core.parameters import ParamDef, Range, unique, yaml_text

from bite_transfer_control.calibration_sequence import MAX_POSES, MIN_POSES, SequenceConfig

NODE_NAME = "ft_compensator"
DEFAULT_CALIBRATION_FILE = "~/.ros/bite_transfer/ft_calibration.json"

SCHEMA: tuple[ParamDef, ...] = unique((
    # --- the calibration file and the stream
    ParamDef("calibration_file", "str", DEFAULT_CALIBRATION_FILE, "the calibration (JSON), loaded at start and "
             "written by /calibrate_ft; ~ is expanded", read_only=True),
    ParamDef("sensor_offset", "float", 0.16, "the sensor origin behind the fork tips along fork_tip -z (the "
             "compensated torque is about the tips)", "m", range=Range(0.0, 0.5), read_only=True),
    ParamDef("pose_history", "float", 0.5, "how long /ee_pose messages are kept to pair with raw samples", "s",
             range=Range(0.05, 5.0), read_only=True),
    ParamDef("pose_lookup_tolerance", "float", 0.03, "a raw sample without an /ee_pose stamped this near is "
             "skipped (and counted)", "s", range=Range(0.0, 5.0, "(]"), constraint="at most pose_history"),
    ParamDef("command_rate", "float", 200.0, "/cmd_twist rate while a calibration runs", "Hz",
             range=Range(100.0, 1000.0), read_only=True),
    # --- the calibration motion (applies to the next goal)
    ParamDef("num_poses", "int", 8, "static orientations of a calibration (a goal's num_poses 0 means this)",
             range=Range(MIN_POSES, MAX_POSES)),
    ParamDef("tilt", "float", 0.6, "each orientation tilted this far from the start, about axes spread around "
             "the fork's x-y plane (too small a tilt is refused: the gravity directions must span 3D)", "rad",
             range=Range(0.0, 1.2, "(]")),
    ParamDef("max_angular_speed", "float", 0.5, "fork rotation speed limit during calibration", "rad/s",
             range=Range(0.0, 2.0, "(]")),
    ParamDef("angular_gain", "float", 4.0, "P gain from the rotation error to the angular velocity", "1/s",
             range=Range(0.0, 50.0, "(]")),
    ParamDef("max_linear_speed", "float", 0.02, "speed limit of the P law that holds the fork tips in place", "m/s",
             range=Range(0.0, 0.1, "(]")),
    ParamDef("linear_gain", "float", 4.0, "P gain from the tips' drift to their velocity", "1/s",
             range=Range(0.0, 50.0)),
    ParamDef("angle_tolerance", "float", 0.01, "an orientation is reached within this angle", "rad",
             range=Range(0.0, 0.2, "(]")),
    ParamDef("settle_time", "float", 0.2, "still at each orientation this long before averaging", "s",
             range=Range(0.0, 5.0)),
    ParamDef("averaging_window", "float", 0.4, "the raw wrench is averaged over this long at each orientation", "s",
             range=Range(0.0, 10.0, "(]")),
    ParamDef("min_samples", "int", 20, "raw samples needed in an averaging window", range=Range(1, 100000)),
    ParamDef("pose_timeout", "float", 10.0, "one orientation reached, settled and recorded within this, or the "
             "calibration aborts", "s", range=Range(0.0, 120.0, "(]")),
    ParamDef("estimate_com", "bool", True, "estimate the payload's full centre of mass (10 unknowns); false: "
             "use known_com (the paper's 7 unknowns)"),
    ParamDef("known_com", "float_array", [0.0, 0.003, 0.089], "the payload's centre of mass in the sensor frame "
             "when estimate_com is false (default: the fake hardware's fork with the default carrot)", "m",
             range=Range(-0.5, 0.5), length=3),
))


@dataclass(frozen=True)
class Config:
    """Everything the node builds from its parameters."""

    calibration_file: str  # expanded
    sensor_offset: float
    pose_history: float
    pose_lookup_tolerance: float
    command_rate: float
    sequence: SequenceConfig


def sequence_config(v: dict, num_poses: int = 0) -> SequenceConfig:
    """The calibration motion from the parameter values; ``num_poses`` > 0 (a goal's) replaces the default."""
    return SequenceConfig(
        num_poses=int(num_poses) if num_poses > 0 else int(v["num_poses"]), tilt=float(v["tilt"]),
        max_angular_speed=float(v["max_angular_speed"]), angular_gain=float(v["angular_gain"]),
        max_linear_speed=float(v["max_linear_speed"]), linear_gain=float(v["linear_gain"]),
        angle_tolerance=float(v["angle_tolerance"]), settle_time=float(v["settle_time"]),
        averaging_window=float(v["averaging_window"]), pose_timeout=float(v["pose_timeout"]),
        com=None if v["estimate_com"] else tuple(float(x) for x in v["known_com"]),
        min_samples=int(v["min_samples"]))


def build(v: dict) -> Config:
    """The configuration from all parameter values; ValueError with the reason."""
    if v["pose_lookup_tolerance"] > v["pose_history"]:
        raise ValueError(f"pose_lookup_tolerance: {v['pose_lookup_tolerance']:g} s is longer than pose_history "
                         f"{v['pose_history']:g} s (no pose that old is kept)")
    if not str(v["calibration_file"]).strip():
        raise ValueError("calibration_file: must not be empty")
    return Config(os.path.abspath(os.path.expanduser(str(v["calibration_file"]))), float(v["sensor_offset"]),
                  float(v["pose_history"]), float(v["pose_lookup_tolerance"]), float(v["command_rate"]),
                  sequence_config(v))


CONFIG_HEADER = """\
Parameters of bite_transfer_control/ft_compensator: the defaults.
  bite-transfer run bite_transfer_control ft_compensator --ros-args --params-file config/ft_compensator.yaml
Generated from bite_transfer_control/ft_compensator_params.py (a test checks it matches); regenerate with
  python -m bite_transfer_control.nodes.ft_compensator --print-config > config/ft_compensator.yaml
"""


def config_yaml() -> str:
    """config/ft_compensator.yaml: every parameter at its default, with its description."""
    return yaml_text(SCHEMA, NODE_NAME, CONFIG_HEADER)
