# Parameters of bite_transfer_control/admittance_controller: the defaults.
#   bite-transfer run bite_transfer_control admittance_controller --ros-args \
#       --params-file config/admittance_controller.yaml
# Generated from bite_transfer_control/admittance_params.py (a test checks it matches); regenerate with
#   python -m bite_transfer_control.nodes.admittance_controller --print-config > config/admittance_controller.yaml
admittance_controller:
  ros__parameters:
    # proportional gain K_p of Eq. 19 (force beyond the band -> fork speed) [m/s/N]; in [0, 1]; kp, ki, kd: at least one > 0
    kp: 0.05
    # integral gain K_i of Eq. 19 [m/s/(N s)]; in [0, 10]
    ki: 0.0
    # derivative gain K_d of Eq. 19 [m/N]; in [0, 0.1]
    kd: 0.0
    # F_th: half-width of the dead band of Eq. 20 (inside it the nominal twist passes unchanged) [N]; in [0, 5]
    force_threshold: 0.25
    # bound on the force command's speed [m/s]; in (0, 0.25]
    max_speed: 0.05
    # anti-windup clamp of each integral component [N s]; in [0, 100]
    integral_limit: 5.0
    # time constant of the derivative's low-pass filter [s]; in [0, 1]
    derivative_tau: 0.02
    # a /cmd_twist_nominal older than this is no command: nothing is published [s]; in (0, 1]
    nominal_timeout: 0.05
    # a /watchdog/status older than this (or none) means FAULT: zero twists [s]; in (0, 1]
    watchdog_timeout: 0.05
    # no /ft_sensor/compensated for this long while a nominal is fresh (compensator dead): each nominal is answered with a zero twist [s]; in (0, 1]
    force_timeout: 0.02
    # a gap between compensated samples' stamps longer than this (or not positive) restarts the filter instead of integrating over it [s]; in (0, 1]
    max_dt: 0.05
