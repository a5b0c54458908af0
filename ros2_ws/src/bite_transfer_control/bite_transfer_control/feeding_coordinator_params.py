"""The feeding_coordinator node's parameters: one schema (bite_transfer_core.parameters), no rclpy.

The loop's settings (feeding.FeedConfig), how long each part of the graph may take, how the
bite is recognised (the pull on the fork along the mouth axis, or a BiteEvent on
``bite_event_topic``) and how the mouth must look before a plan.  Descriptors, on-set validation
and ``config/feeding_coordinator.yaml`` come from SCHEMA; :func:`build` makes the loop's
FeedConfig and the node's Settings.
"""

from __future__ import annotations

from dataclasses import dataclass

from bite_transfer_core.parameters import ParamDef, Range, unique, yaml_text

from bite_transfer_control.feeding import MAX_BITES, FeedConfig

NODE_NAME = "feeding_coordinator"
METHODS = ("ce", "comfort", "efficiency", "distance", "fixed")


def _positive(hi: float) -> Range:
    return Range(0.0, hi, "(]")


SCHEMA: tuple[ParamDef, ...] = unique((
    ParamDef("max_bites", "int", 5, "bites of a goal that asks for 0", range=Range(1, MAX_BITES)),
    ParamDef("method", "str", "ce", "planner method of a goal that names none", choices=METHODS),
    ParamDef("seed", "int", 0, "the planner's seed for bite i is seed + i", range=Range(0, 2**31 - 1)),
    ParamDef("min_volume", "float", 1e-6, "less food than this is gone", "m^3", range=Range(0.0, 1e-3)),
    ParamDef("calibrate", "str", "once", "F/T calibration: before the node's first goal, before every goal, or "
             "never (the compensator's saved calibration)", choices=("once", "every_goal", "never")),
    ParamDef("calibration_poses", "int", 0, "poses of the calibration (0 = the compensator's default)",
             range=Range(0, 50)),
    ParamDef("perception_views", "int", 0, "views of /perceive_food (0 = the perception node's default)",
             range=Range(0, 16)),
    ParamDef("bite_timeout", "float", 10.0, "no bite this long at the person: NO_BITE, the fork backs out", "s",
             range=_positive(120.0)),
    ParamDef("after_bite", "float", 0.5, "the fork stays this long after the bite", "s", range=Range(0.0, 10.0)),
    ParamDef("pull_force", "float", 0.8, "a compensated force into the mouth (along the mouth's -z) above this "
             "is the person's bite", "N", range=_positive(10.0)),
    ParamDef("contact_force", "float", 0.25, "above this compensated force the fork is in contact (the "
             "admittance's F_th)", "N", range=_positive(10.0)),
    ParamDef("bite_event_topic", "str", "/sim/bite", "BiteEvent topic of the person's bite (the fake hardware's "
             "person; a button or a voice node with real hardware); '' = the pull only", read_only=True),
    ParamDef("mouth_max_age", "float", 0.5, "a /mouth_state older than this (by arrival) is not used", "s",
             range=_positive(10.0)),
    ParamDef("mouth_timeout", "float", 5.0, "no fresh detected mouth this long ends the goal", "s",
             range=_positive(60.0)),
    ParamDef("server_timeout", "float", 5.0, "a service or action server must answer within this", "s",
             range=_positive(60.0)),
    ParamDef("calibrate_timeout", "float", 180.0, "the calibration at most this long", "s", range=_positive(600.0)),
    ParamDef("perceive_timeout", "float", 90.0, "one /perceive_food at most this long", "s", range=_positive(600.0)),
    ParamDef("plan_timeout", "float", 30.0, "the planner's budget per bite (PlanBite timeout)", "s",
             range=_positive(300.0)),
    ParamDef("plan_attempts", "int", 2, "tries of a bite's plan: a PLANNING_FAILED (h-BiRRT is randomised) is tried "
             "again with another seed; any other planner failure ends the goal", range=Range(1, 10)),
    ParamDef("execute_timeout", "float", 120.0, "one /execute_bite goal at most this long", "s",
             range=_positive(600.0)),
    ParamDef("max_linear_speed", "float", 0.0, "fork speed of the transfer and back-out (0 = the follower's)",
             "m/s", range=Range(0.0, 0.25)),
    ParamDef("hold_at_goal", "bool", True, "while the person bites, the follower keeps the fork at the goal relative "
             "to the moving mouth, compliant (false: the arm stands still in base and a moving head presses on it)"),
))


@dataclass(frozen=True)
class Settings:
    """What the node uses besides FeedConfig (units as in SCHEMA)."""

    calibration_poses: int
    perception_views: int
    pull_force: float
    contact_force: float
    bite_event_topic: str
    mouth_max_age: float
    mouth_timeout: float
    server_timeout: float
    calibrate_timeout: float
    perceive_timeout: float
    plan_timeout: float
    execute_timeout: float
    max_linear_speed: float
    hold_at_goal: bool
    bite_timeout: float
    after_bite: float


def build(values: dict) -> tuple[FeedConfig, Settings]:
    """The loop's configuration and the node's settings; ValueError with the reason."""
    config = FeedConfig(**{f: values[f] for f in FeedConfig.__dataclass_fields__})
    settings = Settings(**{f: values[f] for f in Settings.__dataclass_fields__})
    return config, settings


CONFIG_HEADER = """\
Parameters of bite_transfer_control/feeding_coordinator: the defaults.
  bite-transfer run bite_transfer_control feeding_coordinator --ros-args --params-file config/feeding_coordinator.yaml
Generated from bite_transfer_control/feeding_coordinator_params.py (a test checks it matches); regenerate with
  python -m bite_transfer_control.nodes.feeding_coordinator --print-config > config/feeding_coordinator.yaml
"""


def config_yaml() -> str:
    return yaml_text(SCHEMA, NODE_NAME, CONFIG_HEADER)
