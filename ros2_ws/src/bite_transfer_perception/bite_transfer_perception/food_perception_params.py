"""The food_perception node's parameters: one schema (bite_transfer_core.parameters), no rclpy.

The camera's extrinsics (``camera_extrinsics``), the colour file, the views (active: the fork
turned by the trajectory follower; passive: the frames that arrive within a window), the
segmentation window and the fit's inputs.  ``build`` turns the values into the library's
configuration; ``config/food_perception.yaml`` is :func:`config_yaml`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from bite_transfer_core.parameters import ParamDef, Range, unique, yaml_text

from bite_transfer_perception.camera_extrinsics import EXTRINSICS, t_base_camera
from bite_transfer_perception.food_perception import MAX_VIEWS, PerceptionConfig
from bite_transfer_perception.food_segmentation import DEFAULT_FOOD_COLOURS, load_food_colours

NODE_NAME = "food_perception"

SCHEMA: tuple[ParamDef, ...] = unique((
    *EXTRINSICS,
    ParamDef("food_colours_file", "str", "", "YAML of the per-food-type HSV ranges (config/food_colours.yaml); "
             "'' = the built-in defaults (that file's contents)", read_only=True),
    ParamDef("active", "bool", True, "turn the fork through the views with the trajectory follower "
             "(/execute_bite); false: fuse the frames that arrive within passive_window, the fork where it is"),
    ParamDef("num_views", "int", 4, "views of a request that asks for 0", range=Range(1, MAX_VIEWS)),
    ParamDef("view_span", "float", math.radians(120.0), "the fork's turn about its tines across the active views",
             "rad", range=Range(0.0, 2.0 * math.pi)),
    ParamDef("view_angular_speed", "float", 0.5, "the fork's turn rate between views", "rad/s",
             range=Range(0.05, 1.0)),
    ParamDef("settle_time", "float", 0.3, "after a turn, the fork still this long before a frame counts", "s",
             range=Range(0.0, 5.0)),
    ParamDef("move_timeout", "float", 20.0, "one turn (a goal of /execute_bite) at most this long", "s",
             range=Range(1.0, 120.0)),
    ParamDef("passive_window", "float", 1.0, "passive: the frames that arrive within this window are fused", "s",
             range=Range(0.05, 30.0)),
    ParamDef("frame_timeout", "float", 1.0, "no camera frame (colour + depth + info) this long: SENSOR_TIMEOUT", "s",
             range=Range(0.05, 30.0)),
    ParamDef("pose_tolerance", "float", 0.05, "a frame's /ee_pose must be bracketed within this time of its stamp",
             "s", range=Range(0.001, 1.0)),
    ParamDef("depth_before", "float", 0.06, "depth window: nearer than the fork tip by at most", "m",
             range=Range(0.0, 0.5)),
    ParamDef("depth_after", "float", 0.06, "depth window: farther than the fork tip by at most", "m",
             range=Range(0.0, 0.5, "(]")),
    ParamDef("reach", "float", 0.07, "the food lies within this distance of the fork tips", "m",
             range=Range(0.01, 0.2)),
    ParamDef("min_points", "int", 150, "fewer food points after cleaning: NO_FOOD_DETECTED", range=Range(50, 100000)),
    ParamDef("voxel", "float", 0.0008, "grid of the fused cloud (0: none)", "m", range=Range(0.0, 0.005)),
    ParamDef("cut_prior", "bool", True, "after a bite the food left is the last one perceived cut by a plane: "
             "fit that too and keep it unless a fresh fit explains the cloud better (food_cut_fit); false: a "
             "fresh fit every time"),
    ParamDef("food_density", "float", 1000.0, "the food's density (mass = density x volume)", "kg/m^3",
             range=Range(100.0, 3000.0)),
))


@dataclass(frozen=True)
class Settings:
    """What the node uses besides the library's PerceptionConfig (units as in SCHEMA)."""

    active: bool
    num_views: int
    view_span: float
    view_angular_speed: float
    settle_time: float
    move_timeout: float
    passive_window: float
    frame_timeout: float
    pose_tolerance: float
    cut_prior: bool


def build(values: dict) -> tuple[PerceptionConfig, Settings]:
    """The library configuration and the node's settings; ValueError with the reason."""
    path = values["food_colours_file"]
    colours = load_food_colours(path) if path else DEFAULT_FOOD_COLOURS
    config = PerceptionConfig(T_base_camera=t_base_camera(values), colours=colours,
                              depth_before=values["depth_before"], depth_after=values["depth_after"],
                              reach=values["reach"], min_points=values["min_points"], voxel=values["voxel"],
                              density=values["food_density"])
    settings = Settings(**{f: values[f] for f in Settings.__dataclass_fields__})
    return config, settings


CONFIG_HEADER = """\
Parameters of bite_transfer_perception/food_perception: the defaults.
  bite-transfer run bite_transfer_perception food_perception --ros-args --params-file config/food_perception.yaml
Generated from bite_transfer_perception/food_perception_params.py (a test checks it matches); regenerate with
  python -m bite_transfer_perception.nodes.food_perception --print-config > config/food_perception.yaml
"""


def config_yaml() -> str:
    """config/food_perception.yaml: every parameter at its default, with its description."""
    return yaml_text(SCHEMA, NODE_NAME, CONFIG_HEADER)
