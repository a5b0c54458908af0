# One bite of a Feed goal (feeding_coordinator): what it planned, what happened, how long each stage took.
uint8 BITTEN=0                  # the person bit (the pull on the fork or the person's bite event)
uint8 NO_BITE=1                 # no bite within the coordinator's bite_timeout; the fork backed out all the same
uint8 outcome
uint32 index                    # the bite of this goal, from 1 [1]
float64 volume_before           # [m^3] the food perceived before the bite
float64 volume_after            # [m^3] the food perceived after it (0: no food detected any more)
bite_transfer_msgs/FoodGeometry food  # the food perceived before the bite (what the planner got)
bite_transfer_msgs/MouthState mouth   # the mouth the plan was made for (what the planner got; base)
bite_transfer_msgs/BitePlan plan  # the plan executed (fork and food poses, costs, sampling/clustering/planning times)
float64 planning_time           # [s] the /plan_bite call as the coordinator saw it (wall clock)
float64 peak_force              # [N] largest compensated force magnitude from the transfer to the end of the back-out
float64 mean_force              # [N] mean compensated force magnitude while in contact (above contact_force)
float64 contact_time            # [s] time in contact (compensated force above contact_force)
float64 perceive_duration       # [s] the /perceive_food call before this bite
float64 plan_duration           # [s] reading the mouth and the /plan_bite call
float64 execute_duration        # [s] the transfer (/execute_bite to the goal)
float64 bite_duration           # [s] waiting for the bite
float64 back_out_duration       # [s] the way back out (/execute_bite along the plan reversed)
