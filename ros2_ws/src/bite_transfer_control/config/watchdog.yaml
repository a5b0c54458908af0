# Parameters of bite_transfer_control/watchdog: the defaults.
#   bite-transfer run bite_transfer_control watchdog --ros-args --params-file config/watchdog.yaml
# Generated from bite_transfer_control/watchdog_params.py (a test checks it matches); regenerate with
#   python -m bite_transfer_control.nodes.watchdog --print-config > config/watchdog.yaml
watchdog:
  ros__parameters:
    # /watchdog/status publish rate (the checks run at it; the offered QoS deadline is 2 / rate) [Hz]; in [100, 1000]; read-only (set at start)
    rate: 200.0
    # hard limit on the compensated force at the fork tips (without a fresh compensated wrench: on the raw force beyond its tare) [N]; in (0, 50]
    max_force: 3.0
    # hard limit on the compensated torque about the fork tips (without one: on the raw torque beyond its tare) [N m]; in (0, 5]
    max_torque: 0.5
    # WARN above this fraction of a force or torque limit; in (0, 1)
    warn_fraction: 0.6
    # no new F/T reading for this long is FT_STALE, unchanged raw values for this long FT_FROZEN; a compensated wrench older than this is not used [s]; in [0.004, 1]
    ft_timeout: 0.05
    # no /mouth_state for this long during a transfer is MOUTH_STALE [s]; in (0, 5]
    mouth_timeout: 0.5
    # a /cmd_twist faster than this is CMD_OVERSPEED [m/s]; in (0, 1]
    max_linear_speed: 0.1
    # a /cmd_twist turning faster than this is CMD_OVERSPEED [rad/s]; in (0, 5]
    max_angular_speed: 1.0
    # a /cmd_twist older than this is no longer checked [s]; in (0, 5]
    cmd_timeout: 0.5
