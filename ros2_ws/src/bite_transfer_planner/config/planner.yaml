# Parameters of the planner node (bite_transfer_planner/nodes/planner_node.py): the defaults.
#   bite-transfer run bite_transfer_planner planner --ros-args --params-file config/planner.yaml
# Every value is validated on start and on change; a change applies from the next request on.
# Generated from bite_transfer_planner/node_params.py (a test checks it matches); regenerate with
#   python -m bite_transfer_planner.nodes.planner_node --print-config > config/planner.yaml
planner:
  ros__parameters:
    # N: feasible goal samples collected before clustering (Table II: 150); k-medoids holds an N x N distance matrix (0.8 GB at the bound); in [1, 10000]
    n_samples: 150
    # K: k-medoids clusters = goal trees (Table II: 15); in [1, 10000]; at most n_samples
    n_clusters: 15
    # n in J_E = (V_f / V_i)^(1/n), Eq. 9 (Table II: 3); in (0, inf)
    efficiency_root: 3.0
    # comfort steepness alpha, Eq. 12 (Table II: 1); in (0, inf)
    alpha: 1.0
    # comfort Sigma entry above the mouth (mouth y > 0), Eq. 12 (Table II: 1.5); in (0, inf)
    r_up: 1.5
    # comfort Sigma entry below the mouth (mouth y < 0), Eq. 12 (Table II: 1); in (0, inf)
    r_down: 1.0
    # comfort Sigma entry for lateral offsets (mouth x), Eq. 12 (Table II: 1); in (0, inf)
    r_side: 1.0
    # beta_E, goal efficiency weight, Eqs. 11/15 (Table II: 1); in [0, 1000]
    beta_e: 1.0
    # beta_C, goal comfort weight, Eqs. 13/15 (Table II: 10); in [0, 1000]
    beta_c: 10.0
    # gamma_C, edge comfort weight, Eqs. 12/14 (Table II: 10); in [0, 1000]
    gamma_c: 10.0
    # comfort rays along mouth x (N of the N x M grid); in [1, 16383]; ray_grid_n * ray_grid_m at most 16383 (one pybullet ray batch)
    ray_grid_n: 16
    # comfort rays along mouth y (M of the N x M grid); in [1, 16383]; ray_grid_n * ray_grid_m at most 16383 (one pybullet ray batch)
    ray_grid_m: 16
    # side of the square ray grid on the face plane [m]; in (0, inf)
    ray_grid_extent: 0.3
    # extra rays around the mouth axis: an n x n grid, n odd (the axis included), 0: the paper's N x M grid alone (it has no ray within half a cell of the axis); in [0, 15]; 0 or odd
    ray_centre_n: 3
    # spacing of the extra rays around the mouth axis [m]; in (0, 0.02]
    ray_centre_pitch: 0.001
    # rays go from the face plane to z_max along the mouth axis [m]; in (0, inf)
    ray_z_max: 0.6
    # z is clamped to this in Eq. 12 (the cost is 0/0 at z = 0) [m]; in (0, inf)
    comfort_z_min: 0.005
    # D_g: fork axis within this cone about the into-mouth axis; past pi/2 the fork would point back at the robot (Section III-B) [rad]; in (0, 1.570796327]
    cap_half_angle: 1.3089969389957472
    # D_g: the roll about the fork axis within this of the start fork's (a calmer arm; pi: any roll, the paper's D_g) [rad]; in (0, 3.141592654]
    roll_limit: 1.2
    # D_g: lower corner of the food-centre offset box in the mouth frame, x y z [m]; 3 values; offset_min <= offset_max
    offset_min: [-0.01, -0.01, -0.05]
    # D_g: upper corner of the food-centre offset box in the mouth frame, x y z [m]; 3 values; offset_min <= offset_max
    offset_max: [0.01, 0.01, 0.01]
    # C2 (Eq. 4): fraction of the food volume past the face plane at a goal; in [0, 1)
    min_inside_fraction: 0.1
    # widen the D_g offset box by the food's bounding box (Appendix A)
    widen_with_bbox: true
    # multiple of the food's largest half-extent added on each side of the offset box; in [0, inf)
    widen_fraction: 0.5
    # methods that weigh efficiency take each cluster's most efficient member as its goal instead of the medoid (goals.cluster_representatives)
    efficient_representatives: true
    # goal check while sampling: projection (Algorithm 1) or learned (the Appendix A MLP); one of projection, learned
    sampler: projection
    # learned sampler: accept a goal above this predicted probability; in (0, 1)
    learned_threshold: 0.3
    # learned sampler: cluster members rechecked in turn when a representative fails the projection recheck (1: the centre alone, the paper); in [1, 1000]
    learned_recheck: 16
    # B: poses per projection batch (Algorithm 1); in [1, 100000]
    batch_size: 512
    # poses per batch of the learned sampler (its network is cheap per pose, a batch's calls are not); in [1, 100000]
    learned_batch_size: 1024
    # candidate budget of the sampler; in [1, 1000000000]
    max_candidates: 200000
    # time budget of the goal sampler [s]; in (0, 300]
    sampling_timeout: 5.0
    # depth of the elliptical mouth tube behind the face plane [m]; in (0, inf)
    mouth_depth: 0.06
    # the planner's projection checks shrink the mouth ellipse and move its back wall by this (the exact check uses a 128-gon of the ellipse) [m]; in [0, inf)
    clearance: 0.001
    # weight of the rotation angle in the pose metric [m/rad]; in [0, inf)
    rotation_weight: 0.05
    # h-BiRRT extension step between tree nodes (pose metric) [m]; in (0, inf)
    rrt_step: 0.05
    # k nearest nodes among which the quality m_q (Eq. 16) picks; in [1, 10000]
    rrt_knn: 5
    # lowest selection weight m_q of a tree node (above 0: every node can be picked, so the search keeps exploring); in (0, 1]
    rrt_quality_floor: 0.1
    # h-BiRRT iteration budget over all goal trees; in [1, 10000000]
    rrt_max_iterations: 4000
    # h-BiRRT time budget when a request gives no timeout (sampling and clustering excluded) [s]; in (0, 300]
    rrt_timeout: 5.0
    # greedy connect: at most this many steps per attempt; in [1, 100000]
    rrt_connect_steps: 60
    # random samples in the start-goals box grown by this [m]; in [0, inf)
    rrt_sample_margin: 0.08
    # collision checks along an edge every this much (pose metric) [m]; in (0, inf)
    edge_resolution: 0.005
    # IK continuity: largest joint change on one edge [rad]; in (0, inf)
    max_joint_step: 0.6
    # iterations spent on one goal tree before it counts as unreachable; in [1, 10000000]
    rrt_goal_attempts: 40
    # joint interpolation step of the link (C1) check [rad]; in (0, inf)
    link_check_step: 0.1
    # shortcut smoothing attempts per path; in [0, 100000]
    shortcut_iterations: 12
    # smooth the cheapest this many paths (the rest are alternatives); in [0, 10000]
    smooth_best: 3
    # drop an open h-BiRRT goal tree once its lower bound (distance + goal terms) is above the cheapest path found, which it could not beat (false: the paper's search of every goal tree)
    rrt_goal_bound: true
    # a calmer arm (0 = the paper): the weighted methods' edge cost adds this times the edge's joint travel sum |dq| [1/rad]; in [0, 100]
    joint_travel_weight: 0.02
    # a calmer arm (0 = off, the paper): in the weighted methods' plans no joint sweeps a range wider than this over the path (goals farther than this from the start joints are not searched) [rad]; in [0, 6.283185307]
    joint_range_limit: 1.5
    # the calmer arm's roll_limit and joint_range_limit as a preference (0 = hard limits): the weighted methods also plan without them and take that plan when its total cost is more than this below the calm plan's (a second plan); in [0, 100]
    calm_slack: 0.0
    # a calmer arm (0 = off, the paper): steps that move each goal's IK solution (weighted methods) along the arm's self-motion toward the start joints, the fork where it was; in [0, 1000]
    goal_ik_pull: 20
    # a calmer arm (0 = the paper): attempts to replace a stretch of a smoothed path (weighted methods) by the straight joint-space motion (the whole path first); in [0, 100000]
    joint_shortcut_iterations: 20
    # the joint-space shortcuts keep the path's cost g within (1 + this) times the shortcut path's; in [0, 10]
    joint_shortcut_tolerance: 0.1
    # comfort shapes the path (0 = off, the paper): moves of the chosen plan's inner waypoints that lower g with the edge comfort weighed refine_comfort_gain times gamma_C (methods with gamma_C > 0; the start and the goal stay); in [0, 100000]
    refine_iterations: 0
    # the comfort refinement weighs the edge comfort this times gamma_C; in [0, 1000]
    refine_comfort_gain: 30.0
    # the comfort refinement first splits the path into edges of at most this (pose metric) [m]; in [0.001, 1]
    refine_step: 0.025
    # sd of a comfort refinement move's rotation of the food poses [rad]; in [0, 1]
    refine_rotation: 0.08
    # sd of a comfort refinement move's offset [m]; in [0, 0.05]
    refine_translation: 0.004
    # a comfort refinement move takes up to this many waypoints on either side along; in [0, 20]
    refine_window: 10
    # the comfort refinement keeps the path's g within (1 + this) times the smoothed path's (and the plan the cheapest); in [0, 10]
    refine_tolerance: 0.1
    # the comfort refinement keeps the path's joint travel sum |dq| within (1 + this) times the smoothed path's; in [0, 10]
    refine_joint_growth: 0.1
    # a straight final approach (0 = the paper): the weighted methods' goal trees start with the straight motion from the goal out along the mouth axis by this, the search grows from its outer end and the smoothing keeps it [m]; in [0, 0.3]
    approach_distance: 0.0
    # the straight final approach's edges are at most this long [m]; in [0.001, 0.1]
    approach_step: 0.02
    # trajectory timing: fork_tip speed bound [m/s]; in (0, inf)
    max_linear_speed: 0.1
    # trajectory timing: fork_tip rotation speed bound [rad/s]; in (0, inf)
    max_angular_speed: 0.5
    # trajectory timing: joint speed bound [rad/s]; in (0, inf)
    max_joint_speed: 0.6
    # method when a request leaves it empty; one of ce, comfort, efficiency, distance, fixed
    default_method: ce
    # total planning budget when a request leaves its timeout 0; 0 = the planner's own budgets (sampling_timeout, then rrt_timeout for the h-BiRRT) [s]; in [0, 300]
    default_timeout: 0.0
    # a request without a mouth is refused when the latest /mouth_state is older than this (by its header.stamp, or since receipt when unstamped); 0 = no limit [s]; in [0, inf)
    mouth_max_age: 1.0
