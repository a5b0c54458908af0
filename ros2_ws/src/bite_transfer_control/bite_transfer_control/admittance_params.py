"""The admittance_controller node's parameters: one schema (bite_transfer_core.parameters), no rclpy.

The gains, band and limits of Eqs. 19-20 (:class:`bite_transfer_control.admittance.
AdmittanceParams`) and the freshness the node requires of its inputs.  The descriptors, the
on-set validation and ``config/admittance_controller.yaml`` (:func:`config_yaml`) come from
SCHEMA; :func:`build` turns a full set of values into the node's :class:`Config`.
"""

from __future__ import annotations

from dataclasses import dataclass

from bite_transfer_core.parameters import ParamDef, Range, unique, yaml_text

from bite_transfer_control.admittance import AdmittanceParams

NODE_NAME = "admittance_controller"

SCHEMA: tuple[ParamDef, ...] = unique((
    # --- Eqs. 19-20
    ParamDef("kp", "float", 0.05, "proportional gain K_p of Eq. 19 (force beyond the band -> fork speed)",
             "m/s/N", range=Range(0.0, 1.0), constraint="kp, ki, kd: at least one > 0"),
    ParamDef("ki", "float", 0.0, "integral gain K_i of Eq. 19", "m/s/(N s)", range=Range(0.0, 10.0)),
    ParamDef("kd", "float", 0.0, "derivative gain K_d of Eq. 19", "m/N", range=Range(0.0, 0.1)),
    ParamDef("force_threshold", "float", 0.25, "F_th: half-width of the dead band of Eq. 20 (inside it the "
             "nominal twist passes unchanged)", "N", range=Range(0.0, 5.0)),
    ParamDef("max_speed", "float", 0.05, "bound on the force command's speed", "m/s", range=Range(0.0, 0.25, "(]")),
    ParamDef("integral_limit", "float", 5.0, "anti-windup clamp of each integral component", "N s",
             range=Range(0.0, 100.0)),
    ParamDef("derivative_tau", "float", 0.02, "time constant of the derivative's low-pass filter", "s",
             range=Range(0.0, 1.0)),
    # --- freshness of the inputs
    ParamDef("nominal_timeout", "float", 0.05, "a /cmd_twist_nominal older than this is no command: "
             "nothing is published", "s", range=Range(0.0, 1.0, "(]")),
    ParamDef("watchdog_timeout", "float", 0.05, "a /watchdog/status older than this (or none) means FAULT: "
             "zero twists", "s", range=Range(0.0, 1.0, "(]")),
    ParamDef("force_timeout", "float", 0.02, "no /ft_sensor/compensated for this long while a nominal is "
             "fresh (compensator dead): each nominal is answered with a zero twist", "s",
             range=Range(0.0, 1.0, "(]")),
    ParamDef("max_dt", "float", 0.05, "a gap between compensated samples' stamps longer than this (or not "
             "positive) restarts the filter instead of integrating over it", "s", range=Range(0.0, 1.0, "(]")),
))

FILTER_NAMES = ("kp", "ki", "kd", "force_threshold", "max_speed", "integral_limit", "derivative_tau")


@dataclass(frozen=True)
class Config:
    """Everything the node builds from its parameters."""

    filter: AdmittanceParams
    nominal_timeout: float  # [s]
    watchdog_timeout: float  # [s]
    force_timeout: float  # [s]
    max_dt: float  # [s]


def build(values: dict) -> Config:
    """The node's configuration from all parameter values (ValueError with the reason: all gains zero)."""
    return Config(AdmittanceParams(**{n: float(values[n]) for n in FILTER_NAMES}),
                  float(values["nominal_timeout"]), float(values["watchdog_timeout"]),
                  float(values["force_timeout"]), float(values["max_dt"]))


CONFIG_HEADER = """\
Parameters of bite_transfer_control/admittance_controller: the defaults.
  bite-transfer run bite_transfer_control admittance_controller --ros-args \\
      --params-file config/admittance_controller.yaml
Generated from bite_transfer_control/admittance_params.py (a test checks it matches); regenerate with
  python -m bite_transfer_control.nodes.admittance_controller --print-config > config/admittance_controller.yaml
"""


def config_yaml() -> str:
    """config/admittance_controller.yaml: every parameter at its default, with its description."""
    return yaml_text(SCHEMA, NODE_NAME, CONFIG_HEADER)
