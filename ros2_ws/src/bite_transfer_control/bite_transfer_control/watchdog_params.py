"""The watchdog node's parameters: one schema (bite_transfer_core.parameters), no rclpy.

The limits of :class:`bite_transfer_control.watchdog.WatchdogParams` (hard force and torque
limits, the stream timeouts, the command bounds) and the status rate.  The descriptors, the
on-set validation and ``config/watchdog.yaml`` (:func:`config_yaml`) come from SCHEMA;
:func:`build` turns a full set of values into the library's WatchdogParams.
"""

from __future__ import annotations

from bite_transfer_core.parameters import ParamDef, Range, unique, yaml_text

from bite_transfer_control.watchdog import WatchdogParams

NODE_NAME = "watchdog"
MIN_RATE = 100.0  # [Hz] issue 11: /watchdog/status at 100 Hz or more


def _positive(hi: float) -> Range:
    return Range(0.0, hi, "(]")


SCHEMA: tuple[ParamDef, ...] = unique((
    ParamDef("rate", "float", 200.0, "/watchdog/status publish rate (the checks run at it; the offered QoS "
             "deadline is 2 / rate)", "Hz", range=Range(MIN_RATE, 1000.0), read_only=True),
    ParamDef("max_force", "float", 3.0, "hard limit on the compensated force at the fork tips (without a "
             "fresh compensated wrench: on the raw force beyond its tare)", "N", range=_positive(50.0)),
    ParamDef("max_torque", "float", 0.5, "hard limit on the compensated torque about the fork tips (without "
             "one: on the raw torque beyond its tare)", "N m", range=_positive(5.0)),
    ParamDef("warn_fraction", "float", 0.6, "WARN above this fraction of a force or torque limit",
             range=Range(0.0, 1.0, "()")),
    ParamDef("ft_timeout", "float", 0.05, "no new F/T reading for this long is FT_STALE, unchanged raw values "
             "for this long FT_FROZEN; a compensated wrench older than this is not used", "s",
             range=Range(0.004, 1.0)),
    ParamDef("mouth_timeout", "float", 0.5, "no /mouth_state for this long during a transfer is MOUTH_STALE",
             "s", range=_positive(5.0)),
    ParamDef("max_linear_speed", "float", 0.1, "a /cmd_twist faster than this is CMD_OVERSPEED", "m/s",
             range=_positive(1.0)),
    ParamDef("max_angular_speed", "float", 1.0, "a /cmd_twist turning faster than this is CMD_OVERSPEED",
             "rad/s", range=_positive(5.0)),
    ParamDef("cmd_timeout", "float", 0.5, "a /cmd_twist older than this is no longer checked", "s",
             range=_positive(5.0)),
))

LIMIT_NAMES = tuple(d.name for d in SCHEMA if d.name != "rate")


def build(values: dict) -> WatchdogParams:
    """The library's limits from all parameter values (ValueError with the reason)."""
    return WatchdogParams(**{n: float(values[n]) for n in LIMIT_NAMES})


CONFIG_HEADER = """\
Parameters of bite_transfer_control/watchdog: the defaults.
  bite-transfer run bite_transfer_control watchdog --ros-args --params-file config/watchdog.yaml
Generated from bite_transfer_control/watchdog_params.py (a test checks it matches); regenerate with
  python -m bite_transfer_control.nodes.watchdog --print-config > config/watchdog.yaml
"""


def config_yaml() -> str:
    """config/watchdog.yaml: every parameter at its default, with its description."""
    return yaml_text(SCHEMA, NODE_NAME, CONFIG_HEADER)
