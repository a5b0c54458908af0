"""The planner node's parameters: one schema (bite_transfer_core.parameters), no rclpy.

Every PlannerParams field a user sets for planning (Table II, the comfort shape and ray grid,
the D_g bounds, the sampler, mouth depth, pose metric, h-BiRRT budgets and trajectory timing),
plus three of the node's own: ``default_method``, ``default_timeout`` and ``mouth_max_age``.
Defaults are PlannerParams' (params.py); ranges are the values each field can really take
(PlannerParams' own validation, the paper's definitions, the limits of what computes them).
The mouth's width and height come with every MouthState, and the multi-bite fields belong to
the feeding coordinator (NOT_PARAMETERS).  From this schema come the node's descriptors, its
on-set validation and ``config/planner.yaml`` (:func:`config_yaml`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from bite_transfer_core.parameters import NON_NEGATIVE, POSITIVE, ParamDef, Range, check_all, unique, yaml_text

from bite_transfer_planner.params import PlannerParams
from bite_transfer_planner.pipeline import METHODS

NODE_NAME = "planner"
_D = PlannerParams()

MAX_WEIGHT = 1000.0  # the bound of a request's weights too (ros/validation.MAX_WEIGHT)
MAX_BUDGET = 300.0  # [s] the bound of a request's timeout too (ros/validation.MAX_TIMEOUT)
MAX_RAYS = 16383  # pybullet's rayTestBatch returns at most this many results per call
UNIT = Range(0.0, 1.0, "[]")


def _p(name: str, description: str, unit: str = "", **kw) -> ParamDef:
    """A parameter for PlannerParams field ``name`` (its default and type from the dataclass)."""
    default = getattr(_D, name)
    if isinstance(default, bool):
        kind = "bool"
    elif isinstance(default, int):
        kind = "int"
    elif isinstance(default, float):
        kind = "float"
    elif isinstance(default, str):
        kind = "str"
    else:
        kind, default, kw = "float_array", [float(x) for x in default], {"length": len(default), **kw}
    return ParamDef(name, kind, default, description, unit, **kw)


def _count(hi: int) -> Range:
    return Range(1, hi, "[]")


PLANNER_PARAMETERS: tuple[ParamDef, ...] = (
    # Table II (Appendix B)
    _p("n_samples", "N: feasible goal samples collected before clustering (Table II: 150); k-medoids "
       "holds an N x N distance matrix (0.8 GB at the bound)", range=_count(10_000)),
    _p("n_clusters", "K: k-medoids clusters = goal trees (Table II: 15)", range=_count(10_000),
       constraint="at most n_samples"),
    _p("efficiency_root", "n in J_E = (V_f / V_i)^(1/n), Eq. 9 (Table II: 3)", range=POSITIVE),
    _p("alpha", "comfort steepness alpha, Eq. 12 (Table II: 1)", range=POSITIVE),
    _p("r_up", "comfort Sigma entry above the mouth (mouth y > 0), Eq. 12 (Table II: 1.5)", range=POSITIVE),
    _p("r_down", "comfort Sigma entry below the mouth (mouth y < 0), Eq. 12 (Table II: 1)", range=POSITIVE),
    _p("r_side", "comfort Sigma entry for lateral offsets (mouth x), Eq. 12 (Table II: 1)", range=POSITIVE),
    _p("beta_e", "beta_E, goal efficiency weight, Eqs. 11/15 (Table II: 1)", range=Range(0.0, MAX_WEIGHT)),
    _p("beta_c", "beta_C, goal comfort weight, Eqs. 13/15 (Table II: 10)", range=Range(0.0, MAX_WEIGHT)),
    _p("gamma_c", "gamma_C, edge comfort weight, Eqs. 12/14 (Table II: 10)", range=Range(0.0, MAX_WEIGHT)),
    # comfort ray grid (Eq. 13)
    _p("ray_grid_n", "comfort rays along mouth x (N of the N x M grid)", range=_count(MAX_RAYS),
       constraint=f"ray_grid_n * ray_grid_m at most {MAX_RAYS} (one pybullet ray batch)"),
    _p("ray_grid_m", "comfort rays along mouth y (M of the N x M grid)", range=_count(MAX_RAYS),
       constraint=f"ray_grid_n * ray_grid_m at most {MAX_RAYS} (one pybullet ray batch)"),
    _p("ray_grid_extent", "side of the square ray grid on the face plane", "m", range=POSITIVE),
    _p("ray_centre_n", "extra rays around the mouth axis: an n x n grid, n odd (the axis included), 0: the "
       "paper's N x M grid alone (it has no ray within half a cell of the axis)", range=Range(0, 15),
       constraint="0 or odd"),
    _p("ray_centre_pitch", "spacing of the extra rays around the mouth axis", "m", range=Range(0.0, 0.02, "(]")),
    _p("ray_z_max", "rays go from the face plane to z_max along the mouth axis", "m", range=POSITIVE),
    _p("comfort_z_min", "z is clamped to this in Eq. 12 (the cost is 0/0 at z = 0)", "m", range=POSITIVE),
    # goal distribution D_g (Section III-B, Appendix A)
    _p("cap_half_angle", "D_g: fork axis within this cone about the into-mouth axis; past pi/2 the "
       "fork would point back at the robot (Section III-B)", "rad", range=Range(0.0, math.pi / 2, "(]")),
    _p("roll_limit", "D_g: the roll about the fork axis within this of the start fork's (a calmer arm; "
       "pi: any roll, the paper's D_g)", "rad", range=Range(0.0, math.pi, "(]")),
    _p("offset_min", "D_g: lower corner of the food-centre offset box in the mouth frame, x y z", "m",
       constraint="offset_min <= offset_max"),
    _p("offset_max", "D_g: upper corner of the food-centre offset box in the mouth frame, x y z", "m",
       constraint="offset_min <= offset_max"),
    _p("min_inside_fraction", "C2 (Eq. 4): fraction of the food volume past the face plane at a goal",
       range=Range(0.0, 1.0, "[)")),
    _p("widen_with_bbox", "widen the D_g offset box by the food's bounding box (Appendix A)"),
    _p("widen_fraction", "multiple of the food's largest half-extent added on each side of the offset box",
       range=NON_NEGATIVE),
    _p("efficient_representatives", "methods that weigh efficiency take each cluster's most efficient "
       "member as its goal instead of the medoid (goals.cluster_representatives)"),
    # goal sampler (Algorithm 1, Appendix A)
    _p("sampler", "goal check while sampling: projection (Algorithm 1) or learned (the Appendix A MLP)",
       choices=("projection", "learned")),
    _p("learned_threshold", "learned sampler: accept a goal above this predicted probability",
       range=Range(0.0, 1.0, "()")),
    _p("learned_recheck", "learned sampler: cluster members rechecked in turn when a representative fails "
       "the projection recheck (1: the centre alone, the paper)", range=Range(1, 1000, "[]")),
    _p("batch_size", "B: poses per projection batch (Algorithm 1)", range=_count(100_000)),
    _p("learned_batch_size", "poses per batch of the learned sampler (its network is cheap per pose, "
       "a batch's calls are not)", range=_count(100_000)),
    _p("max_candidates", "candidate budget of the sampler", range=_count(1_000_000_000)),
    _p("sampling_timeout", "time budget of the goal sampler", "s", range=Range(0.0, MAX_BUDGET, "(]")),
    # mouth model and pose metric
    _p("mouth_depth", "depth of the elliptical mouth tube behind the face plane", "m", range=POSITIVE),
    _p("clearance", "the planner's projection checks shrink the mouth ellipse and move its back wall "
       "by this (the exact check uses a 128-gon of the ellipse)", "m", range=NON_NEGATIVE),
    _p("rotation_weight", "weight of the rotation angle in the pose metric", "m/rad", range=NON_NEGATIVE),
    # h-BiRRT (Algorithm 2, Appendix B) and trajectory timing
    _p("rrt_step", "h-BiRRT extension step between tree nodes (pose metric)", "m", range=POSITIVE),
    _p("rrt_knn", "k nearest nodes among which the quality m_q (Eq. 16) picks", range=_count(10_000)),
    _p("rrt_quality_floor", "lowest selection weight m_q of a tree node (above 0: every node can be "
       "picked, so the search keeps exploring)", range=Range(0.0, 1.0, "(]")),
    _p("rrt_max_iterations", "h-BiRRT iteration budget over all goal trees", range=_count(10_000_000)),
    _p("rrt_timeout", "h-BiRRT time budget when a request gives no timeout (sampling and clustering "
       "excluded)", "s", range=Range(0.0, MAX_BUDGET, "(]")),
    _p("rrt_connect_steps", "greedy connect: at most this many steps per attempt", range=_count(100_000)),
    _p("rrt_sample_margin", "random samples in the start-goals box grown by this", "m", range=NON_NEGATIVE),
    _p("edge_resolution", "collision checks along an edge every this much (pose metric)", "m", range=POSITIVE),
    _p("max_joint_step", "IK continuity: largest joint change on one edge", "rad", range=POSITIVE),
    _p("rrt_goal_attempts", "iterations spent on one goal tree before it counts as unreachable",
       range=_count(10_000_000)),
    _p("link_check_step", "joint interpolation step of the link (C1) check", "rad", range=POSITIVE),
    _p("shortcut_iterations", "shortcut smoothing attempts per path", range=Range(0, 100_000)),
    _p("smooth_best", "smooth the cheapest this many paths (the rest are alternatives)", range=Range(0, 10_000)),
    _p("rrt_goal_bound", "drop an open h-BiRRT goal tree once its lower bound (distance + goal terms) is above the "
       "cheapest path found, which it could not beat (false: the paper's search of every goal tree)"),
    _p("joint_travel_weight", "a calmer arm (0 = the paper): the weighted methods' edge cost adds this times "
       "the edge's joint travel sum |dq|", "1/rad", range=Range(0.0, 100.0, "[]")),
    _p("joint_range_limit", "a calmer arm (0 = off, the paper): in the weighted methods' plans no joint sweeps a range "
       "wider than this over the path (goals farther than this from the start joints are not searched)", "rad",
       range=Range(0.0, 2 * math.pi, "[]")),
    _p("calm_slack", "the calmer arm's roll_limit and joint_range_limit as a preference (0 = hard limits): the "
       "weighted methods also plan without them and take that plan when its total cost is more than this below "
       "the calm plan's (a second plan)", range=Range(0.0, 100.0, "[]")),
    _p("goal_ik_pull", "a calmer arm (0 = off, the paper): steps that move each goal's IK solution (weighted "
       "methods) along the arm's self-motion toward the start joints, the fork where it was", range=Range(0, 1000)),
    _p("joint_shortcut_iterations", "a calmer arm (0 = the paper): attempts to replace a stretch of a smoothed path "
       "(weighted methods) by the straight joint-space motion (the whole path first)", range=Range(0, 100_000)),
    _p("joint_shortcut_tolerance", "the joint-space shortcuts keep the path's cost g within (1 + this) times the "
       "shortcut path's", range=Range(0.0, 10.0, "[]")),
    _p("refine_iterations", "comfort shapes the path (0 = off, the paper): moves of the chosen plan's inner waypoints "
       "that lower g with the edge comfort weighed refine_comfort_gain times gamma_C (methods with gamma_C > 0; "
       "the start and the goal stay)", range=Range(0, 100_000)),
    _p("refine_comfort_gain", "the comfort refinement weighs the edge comfort this times gamma_C",
       range=Range(0.0, 1000.0, "[]")),
    _p("refine_step", "the comfort refinement first splits the path into edges of at most this (pose metric)", "m",
       range=Range(0.001, 1.0, "[]")),
    _p("refine_rotation", "sd of a comfort refinement move's rotation of the food poses", "rad",
       range=Range(0.0, 1.0, "[]")),
    _p("refine_translation", "sd of a comfort refinement move's offset", "m", range=Range(0.0, 0.05, "[]")),
    _p("refine_window", "a comfort refinement move takes up to this many waypoints on either side along",
       range=Range(0, 20)),
    _p("refine_tolerance", "the comfort refinement keeps the path's g within (1 + this) times the smoothed path's "
       "(and the plan the cheapest)", range=Range(0.0, 10.0, "[]")),
    _p("refine_joint_growth", "the comfort refinement keeps the path's joint travel sum |dq| within (1 + this) times "
       "the smoothed path's", range=Range(0.0, 10.0, "[]")),
    _p("approach_distance", "a straight final approach (0 = the paper): the weighted methods' goal trees start with "
       "the straight motion from the goal out along the mouth axis by this, the search grows from its outer end "
       "and the smoothing keeps it", "m", range=Range(0.0, 0.3, "[]")),
    _p("approach_step", "the straight final approach's edges are at most this long", "m",
       range=Range(0.001, 0.1, "[]")),
    _p("max_linear_speed", "trajectory timing: fork_tip speed bound", "m/s", range=POSITIVE),
    _p("max_angular_speed", "trajectory timing: fork_tip rotation speed bound", "rad/s", range=POSITIVE),
    _p("max_joint_speed", "trajectory timing: joint speed bound", "rad/s", range=POSITIVE),
)

NODE_ONLY_PARAMETERS: tuple[ParamDef, ...] = (
    ParamDef("default_method", "str", "ce", "method when a request leaves it empty", choices=METHODS),
    ParamDef("default_timeout", "float", 0.0, "total planning budget when a request leaves its timeout 0; "
             "0 = the planner's own budgets (sampling_timeout, then rrt_timeout for the h-BiRRT)", "s",
             range=Range(0.0, MAX_BUDGET)),
    ParamDef("mouth_max_age", "float", 1.0, "a request without a mouth is refused when the latest "
             "/mouth_state is older than this (by its header.stamp, or since receipt when unstamped); "
             "0 = no limit", "s", range=NON_NEGATIVE),
)

SCHEMA: tuple[ParamDef, ...] = unique(PLANNER_PARAMETERS + NODE_ONLY_PARAMETERS)
PLANNER_FIELDS = tuple(d.name for d in PLANNER_PARAMETERS)
# PlannerParams fields that are not node parameters (see the module docstring).
NOT_PARAMETERS = ("mouth_width", "mouth_height", "min_remaining_fraction", "max_bites", "extra")

CONFIG_HEADER = """\
Parameters of the planner node (bite_transfer_planner/nodes/planner_node.py): the defaults.
  bite-transfer run bite_transfer_planner planner --ros-args --params-file config/planner.yaml
Every value is validated on start and on change; a change applies from the next request on.
Generated from bite_transfer_planner/node_params.py (a test checks it matches); regenerate with
  python -m bite_transfer_planner.nodes.planner_node --print-config > config/planner.yaml
"""


@dataclass(frozen=True)
class NodeConfig:
    """What the node plans with: the PlannerParams, the method for a request without one,
    the budget for a request without a timeout [s] (0: the planner's own) and the largest
    age of the latest /mouth_state [s] (0: no limit)."""

    params: PlannerParams
    default_method: str = "ce"
    default_timeout: float = 0.0
    mouth_max_age: float = 1.0


def planner_params(values: dict) -> PlannerParams:
    """PlannerParams from parameter values {name: value} (names of PLANNER_FIELDS; missing
    ones keep their default); ValueError with the reason when a value or a combination is invalid."""
    given = {k: v for k, v in values.items() if k in PLANNER_FIELDS}
    reason = check_all(PLANNER_PARAMETERS, given)
    if reason:
        raise ValueError(reason)
    changes = {k: tuple(float(x) for x in v) if k in ("offset_min", "offset_max") else v for k, v in given.items()}
    params = PlannerParams(**changes)  # its ValueError names the field (n_clusters <= n_samples, ...)
    if params.ray_grid_n * params.ray_grid_m + params.ray_centre_n ** 2 > MAX_RAYS:
        raise ValueError(f"ray_grid_n * ray_grid_m: at most {MAX_RAYS} rays (one pybullet ray batch), "
                         f"got {params.ray_grid_n} x {params.ray_grid_m} (and {params.ray_centre_n ** 2} centre rays)")
    return params


def node_config(values: dict) -> NodeConfig:
    """NodeConfig from the values of every parameter of SCHEMA (missing ones: defaults);
    ValueError with the reason."""
    own = {d.name: values.get(d.name, d.default) for d in NODE_ONLY_PARAMETERS}
    reason = check_all(NODE_ONLY_PARAMETERS, own)
    if reason:
        raise ValueError(reason)
    return NodeConfig(planner_params(values), own["default_method"], float(own["default_timeout"]),
                      float(own["mouth_max_age"]))


def config_yaml() -> str:
    """config/planner.yaml: every parameter at its default, with its description."""
    return yaml_text(SCHEMA, NODE_NAME, CONFIG_HEADER)

