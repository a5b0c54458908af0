# A planned bite transfer (ARCHITECTURE.md "Interfaces").
std_msgs/Header header                  # header.frame_id: base
string method                           # "ce", "comfort", "efficiency", "distance" or "fixed"
geometry_msgs/Pose[] food_poses         # waypoints of the food frame in the mouth frame [m]
geometry_msgs/Pose[] fork_poses         # the same waypoints as fork_tip poses in the base frame [m]
trajectory_msgs/JointTrajectory joint_trajectory  # panda_joint1..7 [rad], time_from_start [s]
float64 comfort_cost                    # J_C at the goal (Eq. 13) [1]
float64 efficiency_cost                 # J_E at the goal (Eq. 9) [1]
float64 distance_cost                   # path length in the pose metric [m]
float64 total_cost                      # g over the path + goal terms of the method [1]
float64 sampling_time                   # [s]
float64 clustering_time                 # [s]
float64 planning_time                   # [s]
