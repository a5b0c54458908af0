"""The fake_hardware node's parameters: one schema (bite_transfer_core.parameters), no rclpy.

Rates, limits, the sensor's noise and bias, the camera's pose and intrinsics, the person, the
first food item, and the faults to inject.  The descriptors, the on-set validation and
``config/fake_hardware.yaml`` (:func:`config_yaml`) come from SCHEMA; :func:`build` turns a
full set of values into the library's configuration (and checks what ties them together).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from bite_transfer_core.frames import DEFAULT_T_BASE_MOUTH, HOME_Q
from bite_transfer_core.geometry.foods import FOOD_TYPES
from bite_transfer_core.geometry.mouth import MouthModel
from bite_transfer_core.parameters import ParamDef, Range, unique, yaml_text
from bite_transfer_core.transforms import matrix_to_quat, quat_to_matrix

from bite_transfer_control.sim import camera as cam
from bite_transfer_control.sim.config import Faults, Person, Rates, WorldParams

NODE_NAME = "fake_hardware"
QUATERNION_TOLERANCE = 1e-3
MAX_MOUTH_AXIS = 0.2     # [m] an open mouth's ellipse axis is well below this
MAX_MOUTH_DEPTH = 0.12   # [m]
MAX_HEAD_MOTION = 0.1    # [m] per axis
MAX_FOOD_OFFSET = 0.05   # [m] the food's centroid this near the fork tips at most
FOOD_SCALE = Range(0.25, 4.0)  # per axis, of the built-in size
# The default carrot skewered across its middle (its long axis up-down), the tips 3 mm short of
# its far side: food z -> fork y, food y -> fork -z.
DEFAULT_FOOD_POSITION = [0.0, 0.0, -0.006]
DEFAULT_FOOD_ORIENTATION = [-math.sqrt(0.5), 0.0, 0.0, math.sqrt(0.5)]
DEFAULT_MOUTH_POSITION = DEFAULT_T_BASE_MOUTH[:3, 3].tolist()
DEFAULT_MOUTH_ORIENTATION = matrix_to_quat(DEFAULT_T_BASE_MOUTH[:3, :3]).tolist()
DEFAULT_CAMERA_POSITION = [round(float(x), 6) for x in cam.DEFAULT_CAMERA.T_base_camera[:3, 3]]
DEFAULT_CAMERA_ORIENTATION = [round(float(x), 9) for x in matrix_to_quat(cam.DEFAULT_CAMERA.T_base_camera[:3, :3])]


def _unit_quaternion(name: str):
    def check(value) -> str | None:
        norm = math.sqrt(sum(v * v for v in value))
        if abs(norm - 1.0) > QUATERNION_TOLERANCE:
            return f"{name}: must be a unit quaternion (x, y, z, w), norm is {norm:.4f}"
        return None
    return check


def _within(name: str, limit: float):
    def check(value) -> str | None:
        n = math.sqrt(sum(v * v for v in value))
        return None if n <= limit else f"{name}: must be within {limit:g} m of the fork tips, is {n:.3f} m away"
    return check


def _rate(name: str, default: float, what: str, lo: float = 0.0, read_only: bool = True) -> ParamDef:
    return ParamDef(name, "float", default, what, "Hz", range=Range(lo, 10000.0, "[]" if lo == 0 else "(]"),
                    read_only=read_only, constraint="divides physics_rate")


SCHEMA: tuple[ParamDef, ...] = unique((
    # --- clock and rates
    ParamDef("physics_rate", "float", 1000.0, "fixed physics step rate", "Hz", range=Range(100.0, 5000.0),
             read_only=True),
    ParamDef("real_time_factor", "float", 1.0, "sim seconds per wall second; 0 = as fast as possible "
             "(anything but 1 needs use_sim_time)", range=Range(0.0, 50.0), read_only=True),
    _rate("ft_rate", 500.0, "/ft_sensor/raw rate", lo=1.0),
    _rate("state_rate", 100.0, "/joint_states and /ee_pose rate", lo=1.0),
    _rate("mouth_rate", 50.0, "/sim/mouth_state rate", lo=1.0),
    _rate("camera_rate", 10.0, "camera rate (0 = no camera)"),
    ParamDef("camera_priority", "int", 0, "the camera process under SCHED_FIFO at this priority, as a camera "
             "driver's thread (below the physics and the control loops; 0: the normal policy)",
             range=Range(0, 44), read_only=True),
    _rate("clock_rate", 1000.0, "/clock rate under use_sim_time", lo=1.0),
    ParamDef("command_timeout", "float", 0.1, "the arm stops this long after the last /cmd_twist; a command "
             "stamped further from the clock is dropped", "s", range=Range(0.005, 1.0), read_only=True),
    ParamDef("seed", "int", 0, "seed of the sensor noise and the camera drops", range=Range(0, 2**31 - 1),
             read_only=True),
    # --- arm limits
    ParamDef("max_linear_speed", "float", 0.25, "fork_tip speed limit (/cmd_twist is clamped)", "m/s",
             range=Range(0.0, 1.0, "(]")),
    ParamDef("max_angular_speed", "float", 1.0, "fork_tip angular speed limit", "rad/s", range=Range(0.0, 3.0, "(]")),
    ParamDef("max_joint_speed", "float", 1.5, "joint speed limit", "rad/s", range=Range(0.0, 2.6, "(]")),
    ParamDef("home", "float_array", [float(x) for x in HOME_Q], "home joint angles panda_joint1..7 "
             "(start and /sim/reset)", "rad", length=7, read_only=True),
    # --- F/T sensor
    ParamDef("force_noise", "float", 0.02, "F/T force noise, standard deviation per axis", "N",
             range=Range(0.0, 5.0)),
    ParamDef("torque_noise", "float", 0.0005, "F/T torque noise, standard deviation per axis", "N m",
             range=Range(0.0, 0.5)),
    ParamDef("force_bias", "float_array", [0.35, -0.20, 0.55], "F/T force bias (sensor frame)", "N",
             range=Range(-20.0, 20.0), length=3),
    ParamDef("torque_bias", "float_array", [0.012, -0.008, 0.004], "F/T torque bias (sensor frame)", "N m",
             range=Range(-2.0, 2.0), length=3),
    ParamDef("fork_mass", "float", 0.05, "fork + mount beyond the sensor", "kg", range=Range(0.0, 1.0)),
    ParamDef("food_density", "float", 1000.0, "density of the food", "kg/m^3", range=Range(100.0, 3000.0)),
    ParamDef("contact_stiffness", "float", 400.0, "stiffness of the person's face, lips and mouth", "N/m",
             range=Range(1.0, 1e5)),
    # --- the person
    ParamDef("mouth_position", "float_array", DEFAULT_MOUTH_POSITION, "mouth frame origin at rest, in base", "m",
             range=Range(-1.5, 1.5), length=3),
    ParamDef("mouth_orientation", "float_array", DEFAULT_MOUTH_ORIENTATION, "mouth frame orientation in base "
             "(x, y, z, w): +z out of the mouth toward the robot, +y up", length=4,
             constraint=f"unit norm (within {QUATERNION_TOLERANCE:g})",
             validator=_unit_quaternion("mouth_orientation")),
    ParamDef("mouth_width", "float", 0.055, "open-mouth ellipse full axis along mouth x", "m",
             range=Range(0.0, MAX_MOUTH_AXIS, "(]")),
    ParamDef("mouth_height", "float", 0.045, "open-mouth ellipse full axis along mouth y", "m",
             range=Range(0.0, MAX_MOUTH_AXIS, "(]")),
    ParamDef("mouth_depth", "float", 0.06, "mouth tube depth behind the face plane", "m",
             range=Range(0.0, MAX_MOUTH_DEPTH, "(]")),
    ParamDef("head_motion_amplitude", "float_array", [0.0, 0.0, 0.0], "slow head motion amplitude along base "
             "x, y, z", "m", range=Range(-MAX_HEAD_MOTION, MAX_HEAD_MOTION), length=3),
    ParamDef("head_motion_period", "float", 0.0, "head motion period (0 = still)", "s", range=Range(0.0, 600.0)),
    ParamDef("bite_dwell", "float", 0.5, "the fork still this long with food in the mouth before the person "
             "bites", "s", range=Range(0.0, 10.0)),
    ParamDef("bite_depth", "float", 0.005, "food this far past the face plane, in the mouth opening, can be "
             "bitten", "m", range=Range(0.0, 0.05)),
    ParamDef("pull_force", "float", 1.5, "the bite's pull on the food, into the mouth", "N", range=Range(0.0, 20.0)),
    ParamDef("pull_duration", "float", 0.3, "how long the bite pulls", "s", range=Range(0.0, 2.0, "(]")),
    # --- the first food item (/sim/set_food changes it)
    ParamDef("food_type", "str", "carrot", "food on the fork at start", choices=FOOD_TYPES, read_only=True),
    ParamDef("food_scale", "float_array", [1.0, 1.0, 1.0], "scale of the built-in size along food x, y, z",
             range=FOOD_SCALE, length=3, read_only=True),
    ParamDef("food_position_on_fork", "float_array", DEFAULT_FOOD_POSITION, "food centroid in fork_tip", "m",
             length=3, read_only=True, constraint=f"within {MAX_FOOD_OFFSET:g} m of the tips",
             validator=_within("food_position_on_fork", MAX_FOOD_OFFSET)),
    ParamDef("food_orientation_on_fork", "float_array", DEFAULT_FOOD_ORIENTATION, "food frame in fork_tip "
             "(x, y, z, w)", length=4, read_only=True, constraint=f"unit norm (within {QUATERNION_TOLERANCE:g})",
             validator=_unit_quaternion("food_orientation_on_fork")),
    # --- the camera
    ParamDef("camera_width", "int", cam.DEFAULT_WIDTH, "image width", "px", range=Range(16, 1920), read_only=True),
    ParamDef("camera_height", "int", cam.DEFAULT_HEIGHT, "image height", "px", range=Range(16, 1080),
             read_only=True),
    ParamDef("camera_fx", "float", cam.DEFAULT_CAMERA.fx, "focal length along x", "px", range=Range(1.0, 10000.0),
             read_only=True),
    ParamDef("camera_fy", "float", cam.DEFAULT_CAMERA.fy, "focal length along y", "px", range=Range(1.0, 10000.0),
             read_only=True),
    ParamDef("camera_cx", "float", cam.DEFAULT_CAMERA.cx, "principal point x", "px", range=Range(0.0, 1920.0),
             read_only=True),
    ParamDef("camera_cy", "float", cam.DEFAULT_CAMERA.cy, "principal point y", "px", range=Range(0.0, 1080.0),
             read_only=True),
    ParamDef("camera_position", "float_array", DEFAULT_CAMERA_POSITION, "optical frame origin in base", "m",
             range=Range(-3.0, 3.0), length=3, read_only=True),
    ParamDef("camera_orientation", "float_array", DEFAULT_CAMERA_ORIENTATION, "optical frame in base (x, y, z, w): "
             "+z forward, +x right, +y down", length=4, read_only=True,
             constraint=f"unit norm (within {QUATERNION_TOLERANCE:g})",
             validator=_unit_quaternion("camera_orientation")),
    ParamDef("camera_near", "float", cam.DEFAULT_NEAR, "nearest depth the camera measures", "m",
             range=Range(0.01, 1.0), read_only=True),
    ParamDef("camera_far", "float", cam.DEFAULT_FAR, "farthest depth (beyond it the depth reads this)", "m",
             range=Range(0.5, 20.0), read_only=True),
    # --- faults (change them at run time)
    ParamDef("fault_ft_stop", "bool", False, "fault: no F/T messages"),
    ParamDef("fault_ft_freeze", "bool", False, "fault: the F/T values stop changing (stamps go on)"),
    ParamDef("fault_ft_spike", "float", 0.0, "fault: a change to a non-zero value adds one force spike of this "
             "size along sensor -z for fault_ft_spike_duration", "N", range=Range(-500.0, 500.0)),
    ParamDef("fault_ft_spike_duration", "float", 0.02, "fault: how long a spike lasts", "s",
             range=Range(0.0, 1.0, "(]")),
    ParamDef("fault_ft_nan", "bool", False, "fault: NaN wrenches"),
    ParamDef("fault_ft_delay", "float", 0.0, "fault: F/T messages leave this late (stamps keep the measurement "
             "time)", "s", range=Range(0.0, 2.0)),
    ParamDef("fault_camera_drop", "float", 0.0, "fault: probability that a camera frame is dropped",
             range=Range(0.0, 1.0)),
    ParamDef("fault_head_jerk", "float_array", [0.0, 0.0, 0.0], "fault: the head is moved by this offset "
             "(base)", "m", range=Range(-0.2, 0.2), length=3),
    ParamDef("fault_mouth_hidden", "bool", False, "fault: /sim/mouth_state reports the mouth not detected (the "
             "face hidden, as a tracker would report it)"),
))

FAULT_NAMES = tuple(d.name for d in SCHEMA if d.name.startswith("fault_"))
WORLD_NAMES = ("max_linear_speed", "max_angular_speed", "max_joint_speed", "force_noise", "torque_noise",
               "force_bias", "torque_bias", "fork_mass", "food_density", "contact_stiffness", "bite_dwell",
               "bite_depth", "pull_force", "pull_duration")
PERSON_NAMES = ("mouth_position", "mouth_orientation", "mouth_width", "mouth_height", "mouth_depth",
                "head_motion_amplitude", "head_motion_period")


@dataclass(frozen=True)
class Config:
    """Everything the node builds from its parameters."""

    rates: Rates
    world: WorldParams
    person: Person
    faults: Faults
    camera: cam.CameraModel
    home: np.ndarray
    seed: int


def pose_matrix(position, orientation) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = quat_to_matrix(np.asarray(orientation, dtype=float) / np.linalg.norm(orientation))
    t[:3, 3] = position
    return t


def world_params(v: dict) -> WorldParams:
    return WorldParams(**{n: (tuple(v[n]) if isinstance(v[n], (list, tuple)) or hasattr(v[n], "tolist")
                              else float(v[n])) for n in WORLD_NAMES})


def person(v: dict) -> Person:
    """ValueError naming the field when the mouth is malformed."""
    return Person(pose_matrix(v["mouth_position"], v["mouth_orientation"]),
                  MouthModel(v["mouth_width"], v["mouth_height"], v["mouth_depth"]),
                  np.asarray(v["head_motion_amplitude"], dtype=float), float(v["head_motion_period"]))


def faults(v: dict) -> Faults:
    return Faults(ft_stop=v["fault_ft_stop"], ft_freeze=v["fault_ft_freeze"], ft_spike=float(v["fault_ft_spike"]),
                  ft_spike_duration=float(v["fault_ft_spike_duration"]), ft_nan=v["fault_ft_nan"],
                  ft_delay=float(v["fault_ft_delay"]), camera_drop=float(v["fault_camera_drop"]),
                  head_jerk=tuple(float(x) for x in v["fault_head_jerk"]), mouth_hidden=v["fault_mouth_hidden"])


def build(v: dict, use_sim_time: bool) -> Config:
    """The configuration from all parameter values; ValueError with the reason (constraints
    between parameters: rates that divide the physics rate, real time without sim time)."""
    rates = Rates(physics=v["physics_rate"], ft=v["ft_rate"], state=v["state_rate"], mouth=v["mouth_rate"],
                  camera=v["camera_rate"], clock=v["clock_rate"], real_time_factor=v["real_time_factor"],
                  use_sim_time=bool(use_sim_time), command_timeout=v["command_timeout"])
    rates.check()
    camera = cam.CameraModel(width=v["camera_width"], height=v["camera_height"], fx=v["camera_fx"],
                             fy=v["camera_fy"], cx=v["camera_cx"], cy=v["camera_cy"],
                             near=v["camera_near"], far=v["camera_far"],
                             T_base_camera=pose_matrix(v["camera_position"], v["camera_orientation"]))
    return Config(rates, world_params(v), person(v), faults(v), camera, np.asarray(v["home"], dtype=float),
                  int(v["seed"]))


CONFIG_HEADER = """\
Parameters of bite_transfer_control/fake_hardware: the defaults.
  bite-transfer run bite_transfer_control fake_hardware --ros-args --params-file config/fake_hardware.yaml
Generated from bite_transfer_control/fake_hardware_params.py (a test checks it matches); regenerate with
  python -m bite_transfer_control.nodes.fake_hardware --print-config > config/fake_hardware.yaml
"""


def config_yaml() -> str:
    """config/fake_hardware.yaml: every parameter at its default, with its description."""
    return yaml_text(SCHEMA, NODE_NAME, CONFIG_HEADER)

