# Parameters of the planner node (bite_transfer_planner/nodes/planner_node.py): the defaults.
#   bite-transfer run bite_transfer_planner planner --ros-args --params-file config/planner.yaml
# Units: m, rad, s. Every value is validated on start and on change (PlannerParams).
# Generated from planner_node.PARAMETERS (a test checks it matches); regenerate with
#   python -m bite_transfer_planner.nodes.planner_node --print-config > config/planner.yaml
planner:
  ros__parameters:
    n_samples: 150  # N: feasible goal samples collected before clustering (Table II: 150)
    n_clusters: 15  # K: k-medoids clusters = goal trees, at most n_samples (Table II: 15)
    efficiency_root: 3.0  # n in J_E = (V_f / V_i)^(1/n), Eq. 9 (Table II: 3)
    alpha: 1.0  # comfort steepness alpha, Eq. 12 (Table II: 1)
    r_up: 1.5  # comfort Sigma entry above the mouth (mouth y > 0), Eq. 12 (Table II: 1.5)
    r_down: 1.0  # comfort Sigma entry below the mouth (mouth y < 0), Eq. 12 (Table II: 1)
    r_side: 1.0  # comfort Sigma entry for lateral offsets (mouth x), Eq. 12 (Table II: 1)
    beta_e: 1.0  # beta_E, goal efficiency weight, Eqs. 11/15 (Table II: 1) [1]
    beta_c: 10.0  # beta_C, goal comfort weight, Eqs. 13/15 (Table II: 10) [1]
    gamma_c: 10.0  # gamma_C, edge comfort weight, Eqs. 12/14 (Table II: 10) [1]
    ray_grid_n: 16  # comfort rays along mouth x (N of the N x M grid)
    ray_grid_m: 16  # comfort rays along mouth y (M of the N x M grid)
    ray_grid_extent: 0.3  # side of the square ray grid on the face plane [m]
    ray_z_max: 0.6  # rays go from the face plane to z_max along the mouth axis [m]
    comfort_z_min: 0.005  # z is clamped to this in Eq. 12 (the cost is 0/0 at z = 0) [m]
    cap_half_angle: 1.3089969389957472  # D_g: fork axis within this cone about the into-mouth axis, (0, pi/2] [rad]
    offset_min: [-0.01, -0.01, -0.05]  # D_g: lower corner of the food-centre offset box in the mouth frame, x y z [m]
    offset_max: [0.01, 0.01, 0.01]  # D_g: upper corner of the food-centre offset box in the mouth frame, x y z [m]
    min_inside_fraction: 0.1  # C2: fraction of the food volume past the face plane at a goal, [0, 1)
    widen_with_bbox: true  # widen the D_g offset box by the food's bounding box (Appendix A)
    widen_fraction: 0.5  # fraction of the food half-extent added on each side of the offset box
    efficient_representatives: true  # methods that weigh efficiency take each cluster's most efficient member as its goal instead of the medoid (goals.cluster_representatives)
    batch_size: 512  # B: poses per projection batch (Algorithm 1)
    max_candidates: 200000  # candidate budget of the sampler
    sampling_timeout: 5.0  # time budget of the goal sampler [s]
    mouth_depth: 0.06  # depth of the elliptical mouth tube behind the face plane [m]
    rotation_weight: 0.05  # weight of the rotation angle in the pose metric [m/rad]
    rrt_step: 0.05  # h-BiRRT extension step between tree nodes [m, pose metric]
    rrt_knn: 5  # k nearest nodes among which the quality m_q (Eq. 16) picks
    rrt_quality_floor: 0.1  # lowest selection weight of a tree node (keeps exploring)
    rrt_max_iterations: 4000  # h-BiRRT iteration budget over all goal trees
    rrt_timeout: 5.0  # h-BiRRT time budget when a request gives no timeout (sampling and clustering excluded) [s]
    rrt_connect_steps: 60  # greedy connect: at most this many steps per attempt
    rrt_sample_margin: 0.08  # random samples in the start-goals box grown by this [m]
    edge_resolution: 0.005  # collision checks along an edge every [m, pose metric]
    max_joint_step: 0.6  # IK continuity: largest joint change on one edge [rad]
    rrt_goal_attempts: 40  # iterations spent on one goal tree before it counts as unreachable
    link_check_step: 0.1  # joint interpolation step of the link (C1) check [rad]
    shortcut_iterations: 12  # shortcut smoothing attempts per path
    smooth_best: 3  # smooth the cheapest this many paths (the rest are alternatives)
    max_linear_speed: 0.1  # trajectory timing: fork_tip speed bound [m/s]
    max_angular_speed: 0.5  # trajectory timing: fork_tip rotation speed bound [rad/s]
    max_joint_speed: 0.6  # trajectory timing: joint speed bound [rad/s]
    clearance: 0.001  # [m] the planner's projection checks shrink the ellipse and move the back wall by this
    sampler: projection  # goal check while sampling: projection (Algorithm 1) or learned (Appendix A MLP)
    learned_threshold: 0.8  # learned sampler: accept a goal above this predicted probability
    default_method: ce  # method when a request leaves it empty: ce, comfort, efficiency, distance, fixed
    default_timeout: 0.0  # total planning budget when a request leaves its timeout 0; 0 = the planner's own budgets (sampling_timeout, then rrt_timeout for the h-BiRRT) [s]
    mouth_max_age: 1.0  # a request without a mouth is refused when the latest /mouth_state is older than this (by its header.stamp, or since receipt when unstamped); 0 = no limit [s]
