"""The mouth_tracker node's parameters: one schema (bite_transfer_core.parameters), no rclpy.

The camera's extrinsics (``camera_extrinsics``), the user's open mouth (the paper's d_m: width
and height, measured once per user), what counts as a mouth (depth range, open ratio), the
staleness bound, the expected camera rate and the filter's gains.  ``build`` gives the library's
TrackerConfig; ``config/mouth_tracker.yaml`` is :func:`config_yaml`.
"""

from __future__ import annotations

from bite_transfer_core.parameters import ParamDef, Range, unique, yaml_text

from bite_transfer_perception.camera_extrinsics import EXTRINSICS, t_base_camera
from bite_transfer_perception.mouth_tracking import MAX_MOUTH_AXIS, TrackerConfig

NODE_NAME = "mouth_tracker"

SCHEMA: tuple[ParamDef, ...] = unique((
    *EXTRINSICS,
    ParamDef("mouth_width", "float", 0.05, "the user's open mouth: ellipse full axis along mouth x (d_m)", "m",
             range=Range(0.0, MAX_MOUTH_AXIS, "(]")),
    ParamDef("mouth_height", "float", 0.04, "the user's open mouth: ellipse full axis along mouth y (d_m)", "m",
             range=Range(0.0, MAX_MOUTH_AXIS, "(]")),
    ParamDef("min_depth", "float", 0.2, "a mouth nearer the camera than this is not accepted", "m",
             range=Range(0.05, 5.0)),
    ParamDef("max_depth", "float", 1.5, "a mouth farther from the camera than this is not accepted", "m",
             range=Range(0.05, 10.0), constraint="greater than min_depth"),
    ParamDef("open_ratio", "float", 0.15, "inner-lip gap / mouth-corner width above which the mouth is open",
             range=Range(0.0, 1.0, "()")),
    ParamDef("occlusion_bridge", "float", 0.0, "a frame without the face or the mouth (the fork in front of it) "
             "this soon after a good one is bridged by the filter's prediction (held after 2 camera periods; "
             "0: never)", "s", range=Range(0.0, 2.0)),
    ParamDef("max_innovation", "float", 0.0, "a mouth measured farther than this from the filter's prediction "
             "is not taken (a frame without the mouth: see occlusion_bridge); 0: every measurement is taken", "m",
             range=Range(0.0, 0.5)),
    ParamDef("fork_hold", "float", 0.0, "while the fork or the food (/ee_pose, /food_geometry) is in front of the "
             "mouth in the image, the mouth is held (not measured) for at most this long after the last good "
             "frame (0: off)", "s", range=Range(0.0, 60.0)),
    ParamDef("occlusion_margin", "float", 0.03, "the mouth's image region for the fork check: its ellipse grown by "
             "this", "m", range=Range(0.0, 0.2)),
    ParamDef("occlusion_depth", "float", 0.15, "fork points at most this much nearer the camera than the mouth "
             "count for the fork check", "m", range=Range(0.0, 1.0)),
    ParamDef("frame_timeout", "float", 0.5, "a frame stamped longer ago than this is stale (detected = false)", "s",
             range=Range(0.01, 10.0)),
    ParamDef("camera_rate", "float", 10.0, "the camera's frame rate: a frame is overdue after 1.5 periods (one is "
             "bridged by the filter); the offered QoS deadline is 2 periods", "Hz", range=Range(0.5, 120.0),
             read_only=True),
    ParamDef("max_faces", "int", 3, "faces looked for (the nearest is the user)", range=Range(1, 10), read_only=True),
    ParamDef("filter_alpha", "float", 0.7, "the constant-velocity filter's pose gain per frame (1: no smoothing)",
             range=Range(0.0, 1.0, "(]")),
    ParamDef("filter_beta", "float", 0.4, "the filter's velocity gain per frame (below 2: stable for any "
             "filter_alpha in (0, 1], as an alpha-beta filter needs beta < 4 - 2 alpha)", range=Range(0.0, 2.0, "[)")),
))


def build(values: dict) -> TrackerConfig:
    """The library configuration; ValueError with the reason (constraints between parameters)."""
    if not values["max_depth"] > values["min_depth"]:
        raise ValueError(f"max_depth: must be greater than min_depth ({values['min_depth']:g} m), "
                         f"got {values['max_depth']:g} m")
    return TrackerConfig(T_base_camera=t_base_camera(values), mouth_width=values["mouth_width"],
                         mouth_height=values["mouth_height"], depth_range=(values["min_depth"], values["max_depth"]),
                         open_ratio=values["open_ratio"], frame_timeout=values["frame_timeout"],
                         occlusion_bridge=values["occlusion_bridge"], max_innovation=values["max_innovation"],
                         fork_hold=values["fork_hold"], occlusion_margin=values["occlusion_margin"],
                         occlusion_depth=values["occlusion_depth"],
                         camera_rate=values["camera_rate"], max_faces=values["max_faces"],
                         alpha=values["filter_alpha"], beta=values["filter_beta"])


CONFIG_HEADER = """\
Parameters of bite_transfer_perception/mouth_tracker: the defaults.
  bite-transfer run bite_transfer_perception mouth_tracker --ros-args --params-file config/mouth_tracker.yaml
Generated from bite_transfer_perception/mouth_tracker_params.py (a test checks it matches); regenerate with
  python -m bite_transfer_perception.nodes.mouth_tracker --print-config > config/mouth_tracker.yaml
"""


def config_yaml() -> str:
    """config/mouth_tracker.yaml: every parameter at its default, with its description."""
    return yaml_text(SCHEMA, NODE_NAME, CONFIG_HEADER)
