# Parameters of bite_transfer_control/feeding_coordinator: the defaults.
#   bite-transfer run bite_transfer_control feeding_coordinator --ros-args --params-file config/feeding_coordinator.yaml
# Generated from bite_transfer_control/feeding_coordinator_params.py (a test checks it matches); regenerate with
#   python -m bite_transfer_control.nodes.feeding_coordinator --print-config > config/feeding_coordinator.yaml
feeding_coordinator:
  ros__parameters:
    # bites of a goal that asks for 0; in [1, 50]
    max_bites: 5
    # planner method of a goal that names none; one of ce, comfort, efficiency, distance, fixed
    method: ce
    # the planner's seed for bite i is seed + i; in [0, 2147483647]
    seed: 0
    # less food than this is gone [m^3]; in [0, 0.001]
    min_volume: 1.0e-06
    # F/T calibration: before the node's first goal, before every goal, or never (the compensator's saved calibration); one of once, every_goal, never
    calibrate: once
    # poses of the calibration (0 = the compensator's default); in [0, 50]
    calibration_poses: 0
    # views of /perceive_food (0 = the perception node's default); in [0, 16]
    perception_views: 0
    # no bite this long at the person: NO_BITE, the fork backs out [s]; in (0, 120]
    bite_timeout: 10.0
    # the fork stays this long after the bite [s]; in [0, 10]
    after_bite: 0.5
    # a compensated force into the mouth (along the mouth's -z) above this is the person's bite [N]; in (0, 10]
    pull_force: 0.8
    # above this compensated force the fork is in contact (the admittance's F_th) [N]; in (0, 10]
    contact_force: 0.25
    # BiteEvent topic of the person's bite (the fake hardware's person; a button or a voice node with real hardware); '' = the pull only; read-only (set at start)
    bite_event_topic: "/sim/bite"
    # a /mouth_state older than this (by arrival) is not used [s]; in (0, 10]
    mouth_max_age: 0.5
    # no fresh detected mouth this long ends the goal [s]; in (0, 60]
    mouth_timeout: 5.0
    # a service or action server must answer within this [s]; in (0, 60]
    server_timeout: 5.0
    # the calibration at most this long [s]; in (0, 600]
    calibrate_timeout: 180.0
    # one /perceive_food at most this long [s]; in (0, 600]
    perceive_timeout: 90.0
    # the planner's budget per bite (PlanBite timeout) [s]; in (0, 300]
    plan_timeout: 30.0
    # tries of a bite's plan: a PLANNING_FAILED (h-BiRRT is randomised) is tried again with another seed; any other planner failure ends the goal; in [1, 10]
    plan_attempts: 2
    # one /execute_bite goal at most this long [s]; in (0, 600]
    execute_timeout: 120.0
    # fork speed of the transfer and back-out (0 = the follower's) [m/s]; in [0, 0.25]
    max_linear_speed: 0.0
    # while the person bites, the follower keeps the fork at the goal relative to the moving mouth, compliant (false: the arm stands still in base and a moving head presses on it)
    hold_at_goal: true
