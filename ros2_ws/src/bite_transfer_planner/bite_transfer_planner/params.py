"""All planner parameters in one dataclass, defaults from the paper's Table II.

Table II (Appendix B, "Key Parameter Choices"):
    N = 150 feasible goal samples, K = 15 clusters, n = 3 (efficiency root, Eq. 9),
    alpha = 1.0, r_up = 1.5, r_down = r_side = 1.0 (comfort shape, Eq. 12),
    beta_E = 1 (goal efficiency, Eq. 11/15), beta_C = 10 (goal comfort, Eq. 13/15),
    gamma_C = 10 (edge comfort, Eq. 12/14).

Values that the paper does not give (D_g bounds, ray grid extent, budgets) are
our choices and documented per field.  Units: m, rad, s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

import numpy as np


@dataclass(frozen=True)
class PlannerParams:
    # --- Table II -----------------------------------------------------------------
    n_samples: int = 150          # N: feasible goals to collect before clustering
    n_clusters: int = 15          # K: k-medoids clusters (goal trees)
    efficiency_root: float = 3.0  # n in J_E = (V_f / V_i)^(1/n)  (Eq. 9)
    alpha: float = 1.0            # comfort steepness (Eq. 12)
    r_up: float = 1.5             # Sigma entry for offsets above the mouth (y > 0)
    r_down: float = 1.0           # Sigma entry for offsets below the mouth (y < 0)
    r_side: float = 1.0           # Sigma entry for lateral offsets (x)
    beta_e: float = 1.0           # goal efficiency weight (Eq. 11, 15)
    beta_c: float = 10.0          # goal comfort weight (Eq. 13, 15)
    gamma_c: float = 10.0         # edge comfort weight (Eq. 12, 14)

    # --- comfort ray grid (Eq. 13) -------------------------------------------------
    ray_grid_n: int = 16          # rays along mouth x
    ray_grid_m: int = 16          # rays along mouth y
    ray_grid_extent: float = 0.30  # [m] side length of the square grid on the face plane
    ray_z_max: float = 0.60       # [m] rays go from z = 0 to z = z_max along +z (mouth axis)
    comfort_z_min: float = 0.005  # [m] z is clamped to this in Eq. 12 (the cost is 0/0 at z = 0)
    # Our departure: the cell-centred N x M grid has no ray within 9 mm of the mouth axis (16 x 16
    # over 0.30 m), so a fork or food on the axis, where it ends, is invisible.  An odd n x n grid
    # of extra rays at ray_centre_pitch around the axis (the axis itself included) sees it; the
    # mean of Eq. 13 is then over N M + n^2 rays.  0: the paper's grid alone.
    ray_centre_n: int = 3
    ray_centre_pitch: float = 0.001  # [m] (a 3 mm tine on the axis is hit by the 8 rays around it)

    # --- goal distribution D_g (Section III-B, Appendix A) -------------------------
    # [rad] fork axis within this cone about -z_mouth. 90 deg = tines parallel to the face; past
    # that the fork points back at the robot, which the paper excludes as unsafe (Section III-B).
    cap_half_angle: float = math.radians(75.0)
    # [rad] our departure (a calmer arm): the roll about the fork axis within this of the start's
    # (goals.sampling.GoalDistribution); pi = any roll, the paper's D_g.  Half a turn of roll shows
    # a food the same cross-section, and with a free roll the median ce plan turned the joints
    # 5.4 rad (joint 7 up to 2.45 rad) for 0.2 m of fork travel.  1.2 rad (was pi/2) with
    # joint_range_limit: at pi/2 half the goals needed a joint to turn more than 1.5 rad and were
    # lost to the limit (500 evaluate trials: ce J_E 0.501 at pi/2, 0.485 at 1.2, 0.492 at 0.9).
    roll_limit: float = 1.2
    offset_min: tuple = (-0.01, -0.01, -0.05)   # [m] food centre offset from mouth centre (mouth frame)
    offset_max: tuple = (0.01, 0.01, 0.01)      # [m]
    # C2 (Eq. 4), "near the mouth opening": at least this fraction of the food volume must be
    # past the face plane at a goal, so that a bite is possible at all.
    min_inside_fraction: float = 0.1
    widen_with_bbox: bool = True                # widen offsets by the food's bounding box (App. A)
    widen_fraction: float = 0.5                 # fraction of the half-extent added on each side

    # Our refinement: methods that weigh efficiency take each cluster's most efficient member
    # as its goal instead of the medoid (goals.cluster_representatives).
    efficient_representatives: bool = True

    # The exact fcl check uses a 128-gon of the ellipse, ~15 um off it: plans keep a clearance.
    clearance: float = 0.001  # [m] the planner's projection checks shrink the ellipse and move the back wall by this

    sampler: str = "projection"  # goal check while sampling: projection (Algorithm 1) or learned (Appendix A MLP)
    # Learned sampler: accept a goal above this predicted probability.  Low on purpose: the network's
    # misses lie at the constraint boundary, where the deep (efficient) goals are, and the recheck
    # below removes its false positives.  Table I (100 trials, seeds 0 and 1): 0.3 -> J_E 0.025-0.026
    # above projection's, 60 % of accepted goals feasible; 0.8 -> 0.047-0.063 above, 82 % feasible.
    learned_threshold: float = 0.3
    # Learned sampler, our refinement of Appendix A's recheck of the cluster centres: when a
    # cluster's representative fails the projection recheck, its next members (nearest the
    # medoid, or most efficient first) are rechecked in turn, up to this many in all; 1 = the
    # paper (the centre alone; its cluster is then lost).  16 covers a cluster of 150 / 15 goals.
    learned_recheck: int = 16
    # Learned sampler: poses per batch.  A candidate costs the network ~0.5 us here, a batch's numpy
    # calls ~0.2 ms whatever its size, so larger batches than projection's B pay (our choice; the
    # paper gives no B): 1024 measured 3.4 ms against 4.0 ms at 512 for 150 goals (20 trials).
    learned_batch_size: int = 1024

    # --- sampler budgets ------------------------------------------------------------
    batch_size: int = 512         # B: poses per projection batch (Algorithm 1)
    max_candidates: int = 200_000  # candidate budget; stop with a reason when exceeded
    sampling_timeout: float = 5.0  # [s] time budget for sampling

    # --- mouth model (elliptical tube) ---------------------------------------------
    mouth_width: float = 0.055    # [m] d_m along mouth x (full axis)
    mouth_height: float = 0.045   # [m] d_m along mouth y (full axis)
    mouth_depth: float = 0.06     # [m] tube depth behind the face plane

    # --- pose metric ------------------------------------------------------------------
    rotation_weight: float = 0.05  # [m/rad] weight of the rotation angle in the pose metric

    # --- h-BiRRT (Algorithm 2, Appendix B) --------------------------------------------------
    rrt_step: float = 0.05          # [m, pose metric] extension step between tree nodes
    rrt_knn: int = 5                # k nearest nodes among which the quality m_q (Eq. 16) picks
    rrt_quality_floor: float = 0.1  # lowest selection weight of a node (keeps exploring)
    rrt_max_iterations: int = 4000  # iteration budget over all goal trees
    rrt_timeout: float = 5.0        # [s] planning time budget (sampling and clustering excluded)
    rrt_connect_steps: int = 60     # greedy connect: at most this many steps per attempt
    rrt_sample_margin: float = 0.08  # [m] random samples in the start-goals box grown by this
    edge_resolution: float = 0.005  # [m, pose metric] collision checks along an edge
    max_joint_step: float = 0.6     # [rad] IK continuity: largest joint change on one edge
    rrt_goal_attempts: int = 40    # iterations spent on one goal tree before it counts as unreachable
    link_check_step: float = 0.1    # [rad] joint interpolation step of the link (C1) check
    shortcut_iterations: int = 12   # shortcut smoothing attempts per path
    # A calmer arm (issue 14 item 3): four departures, on by default for the weighted methods (ce,
    # comfort, efficiency; the baselines distance and fixed plan as in the paper).  On 500 evaluate
    # trials they took the ce median joint travel from 5.54 to 2.99 rad and its largest single-joint
    # range from 2.46 to 1.50 rad at most, for goal J_C 0.075 -> 0.081 and J_E 0.470 -> 0.485
    # (docs/results/README.md).  All four at 0 are the paper's planner.
    # [1/rad] the edge cost g adds this times the joint travel sum |dq| of the edge
    # (costs.model.CostModel.edge); the search's goal bound and heuristic add it times |q_G - q|_1
    joint_travel_weight: float = 0.02
    # [rad] no joint sweeps a range (max - min over the path) wider than this.  Goals whose joints are
    # farther than this from the start's are not searched, a goal tree's connection that would break
    # it is refused, and the shortcut keeps it.  0: no limit.
    joint_range_limit: float = 1.5
    # [iterations] each goal's IK solution is moved along the arm's self-motion toward the start
    # joints, the fork where it was (PandaFork.pull_toward); the exact check runs on the pulled joints
    # (on the first solution if those fail it).  0: the goal's first IK solution.
    goal_ik_pull: int = 20
    # [cost] the calmer arm's roll_limit and joint_range_limit as a preference (0 = hard limits): the weighted
    # methods also plan without them (the paper's free roll, no range limit) and take that plan when its
    # total cost is more than this below the calm plan's (BitePlanner.plan).  Costs a second plan.  Off
    # here (Table III and item 3's limits hold as measured); the feeding graph sets 0.3: from a start where
    # the efficient goals need the wrist to roll 2.1-2.4 rad (the demo's cut carrot), J_E 0.91 -> 0.56.
    calm_slack: float = 0.0
    smooth_best: int = 3            # smooth the cheapest this many paths (the rest are alternatives)
    # The calmer arm's fourth (0 = off, the paper): after the shortcut, this many attempts to
    # replace a stretch of a smoothed path by the straight joint-space motion (the whole path first),
    # kept when valid and with less joint travel while the path's cost g stays within (1 +
    # joint_shortcut_tolerance) of the shortcut path's (search/smoothing.joint_shortcut; the goal and its
    # costs never change)
    joint_shortcut_iterations: int = 20
    joint_shortcut_tolerance: float = 0.1
    # Comfort that shapes the path (issue 14 item 2; our departure, 0 iterations = the paper, and off): the
    # chosen plan's inner waypoints are moved by a local search that lowers g with the edge comfort weighed
    # refine_comfort_gain times gamma_C (search/smoothing.comfort_refine), for the methods with gamma_C > 0.
    # The start and the goal stay, so the goal comfort and efficiency do not change.  Off by default for its
    # plan time; refine_iterations=400 with the defaults below is the setting measured on 500 evaluate trials
    # (docs/results/table3_refined_500_trials.md, docs/results/README.md).
    refine_iterations: int = 0
    refine_comfort_gain: float = 30.0
    refine_step: float = 0.025       # [m, pose metric] the path is split into edges of at most this first
    refine_rotation: float = 0.08    # [rad] sd of a move's rotation of the food poses
    refine_translation: float = 0.004  # [m] sd of a move's offset
    refine_window: int = 10          # a move takes up to this many waypoints on either side along
    # the refined path's g (the method's own, gain 1) stays within (1 + this) of the smoothed path's, and below
    # the next plan's total less the goal terms (the plan stays the cheapest)
    refine_tolerance: float = 0.1
    # the refined path's joint travel sum |dq| stays within (1 + this) of the smoothed path's (a calmer arm:
    # without it 200 iterations took ce's median joint travel from 2.99 to 3.57 rad on 500 trials)
    refine_joint_growth: float = 0.1
    # A straight final approach along the mouth axis (issue 14 item 2; our departure, 0 = the paper): for the
    # weighted methods each goal tree starts with the straight motion from the goal out of the mouth along its
    # axis (+z of the mouth frame, the food's orientation kept) by approach_distance, in edges of at most
    # approach_step; the tree grows from its outer end (the staging pose) only, and the smoothing keeps those
    # edges, so the arm turns and travels sideways away from the face and comes in straight (search/tree.py).
    # A goal whose straight approach does not pass the checks is searched as in the paper.  Off: on 500 evaluate
    # trials 0.10 m took ce's J_C along the motion (length-weighted) from 0.0440 to 0.0411 (lower than distance
    # only's 0.0427 on 55 % of the trials, p 0.004) only by adding travel where J_C is low: the exposure (J_C
    # integrated over fork travel) rose from 0.0084 to 0.0097 m, and the median joint travel from 2.99 to 3.65 rad
    # (docs/results/README.md).
    approach_distance: float = 0.0  # [m]
    approach_step: float = 0.02     # [m]
    # Our departure (speed; False = the paper's search, every goal tree grown until connected or
    # abandoned): drop an open goal tree once its lower bound d(p_0, p_G) + goal terms (an edge costs
    # at least its d) is above the cheapest raw path found: it could not be chosen over that path.
    # The iterations go to the goals that still can; the alternatives are the goals reached.
    rrt_goal_bound: bool = True
    max_linear_speed: float = 0.10  # [m/s] trajectory timing: fork_tip speed bound
    max_angular_speed: float = 0.5  # [rad/s] trajectory timing: fork_tip rotation speed bound
    max_joint_speed: float = 0.6    # [rad/s] trajectory timing: joint speed bound

    # --- multi-bite / fixed pose ---------------------------------------------------------
    min_remaining_fraction: float = 0.1  # stop multi-bite when V_left / V_0 below this
    max_bites: int = 5

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            vals = v if isinstance(v, tuple) else (v,)
            for x in vals:
                if isinstance(x, (int, float)) and not isinstance(x, bool) and not math.isfinite(x):
                    raise ValueError(f"{f.name}: must be finite, got {v!r}")
        positive = ["n_samples", "n_clusters", "efficiency_root", "alpha", "r_up", "r_down", "r_side",
                    "ray_grid_n", "ray_grid_m", "ray_grid_extent", "ray_z_max", "comfort_z_min",
                    "batch_size", "learned_batch_size", "max_candidates", "sampling_timeout", "mouth_width",
                    "mouth_height", "mouth_depth", "max_bites", "rrt_step", "rrt_knn",
                    "rrt_max_iterations", "rrt_goal_attempts", "rrt_timeout", "rrt_connect_steps", "edge_resolution",
                    "max_joint_step", "link_check_step", "max_linear_speed", "max_angular_speed",
                    "max_joint_speed", "ray_centre_pitch", "refine_step", "approach_step"]
        for name in positive:
            if getattr(self, name) <= 0:
                raise ValueError(f"{name}: must be positive, got {getattr(self, name)!r}")
        for name in ["beta_e", "beta_c", "gamma_c", "rotation_weight", "widen_fraction",
                     "min_remaining_fraction", "min_inside_fraction", "rrt_quality_floor",
                     "rrt_sample_margin", "shortcut_iterations", "smooth_best", "clearance",
                     "joint_travel_weight", "joint_range_limit", "calm_slack", "goal_ik_pull",
                     "joint_shortcut_iterations", "joint_shortcut_tolerance", "refine_iterations",
                     "refine_comfort_gain", "refine_rotation", "refine_translation", "refine_window",
                     "refine_tolerance", "refine_joint_growth", "approach_distance"]:
            if getattr(self, name) < 0:
                raise ValueError(f"{name}: must be non-negative, got {getattr(self, name)!r}")
        if not 0.0 < self.cap_half_angle <= math.pi / 2:
            raise ValueError(f"cap_half_angle: must be in (0, pi/2], got {self.cap_half_angle!r}")
        if self.ray_centre_n < 0 or (self.ray_centre_n and self.ray_centre_n % 2 == 0):
            raise ValueError(f"ray_centre_n: must be 0 or odd (a grid centred on the mouth axis), "
                             f"got {self.ray_centre_n!r}")
        if self.approach_distance > 0.3 or self.approach_step > 0.1:
            raise ValueError(f"approach_distance/approach_step: at most 0.3 and 0.1 m (the start is about 0.15 m "
                             f"from the mouth), got {self.approach_distance!r}, {self.approach_step!r}")
        if not 0.0 < self.roll_limit <= math.pi:
            raise ValueError(f"roll_limit: must be in (0, pi], got {self.roll_limit!r}")
        if self.sampler not in ("projection", "learned"):
            raise ValueError(f"sampler: must be 'projection' or 'learned', got {self.sampler!r}")
        if int(self.learned_recheck) != self.learned_recheck or not 1 <= self.learned_recheck <= 1000:
            raise ValueError(f"learned_recheck: must be an integer in [1, 1000], got {self.learned_recheck!r}")
        if not 0.0 < self.learned_threshold < 1.0:
            raise ValueError(f"learned_threshold: must be in (0, 1), got {self.learned_threshold!r}")
        if self.min_inside_fraction >= 1.0:
            raise ValueError(f"min_inside_fraction: must be below 1, got {self.min_inside_fraction!r}")
        lo, hi = np.asarray(self.offset_min, float), np.asarray(self.offset_max, float)
        if lo.shape != (3,) or hi.shape != (3,) or np.any(lo > hi):
            raise ValueError("offset_min/offset_max: need 3 values each with offset_min <= offset_max")
        if self.n_clusters > self.n_samples:
            raise ValueError(f"n_clusters: {self.n_clusters} exceeds n_samples {self.n_samples}")

    def with_(self, **changes) -> PlannerParams:
        """A copy with ``changes`` applied (validated)."""
        return replace(self, **changes)


def parse_overrides(items: list[str]) -> PlannerParams | None:
    """PlannerParams with NAME=VALUE overrides (VALUE: a number, true/false, a word, or comma-separated
    numbers for a tuple; the command lines' ``--param``); None without any.  ValueError naming the parameter
    on a bad one."""
    if not items:
        return None
    names = {f.name for f in fields(PlannerParams)}
    defaults = PlannerParams()
    changes = {}
    for item in items:
        name, sep, text = str(item).partition("=")
        name = name.strip()
        if not sep or name not in names:
            raise ValueError(f"param: need NAME=VALUE with NAME a planner parameter, got {item!r}")
        default = getattr(defaults, name)
        try:
            if isinstance(default, bool):
                if text.lower() not in ("true", "false"):
                    raise ValueError
                value = text.lower() == "true"
            elif isinstance(default, int):
                value = int(text)
            elif isinstance(default, float):
                value = float(text)
            elif isinstance(default, tuple):
                value = tuple(float(x) for x in text.split(","))
            else:
                value = text
        except ValueError:
            raise ValueError(f"param {name}: cannot read {text!r} as a {type(default).__name__}") from None
        changes[name] = value
    return defaults.with_(**changes)
