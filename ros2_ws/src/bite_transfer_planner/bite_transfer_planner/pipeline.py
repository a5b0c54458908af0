"""The whole planning pipeline behind one call (Sections III-IV, Algorithms 1-2, Appendix B).

    result = BitePlanner().plan(scene, method="ce", seed=0)

sample D_g -> k-medoids -> exact check of the medoids -> h-BiRRT from the start food pose
p_0 to every checked goal (search/) -> shortcut smoothing -> the cheapest path is the
plan, the others are alternatives.  Methods (Section IV, Eqs. 5-15): ``distance``,
``efficiency``, ``comfort``, ``ce`` (their g and h: costs/model.py) and the ``fixed`` baseline
(a distance-only planner to goals with the food type's fixed final orientation, goals/fixed.py).

A BitePlanner keeps one pybullet client (the Panda) across calls, so repeated plans (the
planner node, the evaluation) do not pay for loading the robot.  Not thread-safe: use one
per thread or process.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import time
from dataclasses import dataclass, field

import numpy as np
from bite_transfer_core.geometry.robot import PandaFork

from bite_transfer_planner.costs.comfort import ComfortCache
from bite_transfer_planner.costs.model import WEIGHTED_METHODS, CostModel, Weights
from bite_transfer_planner.goals.fixed import fixed_distribution
from bite_transfer_planner.goals.representatives import Goal, find_goals
from bite_transfer_planner.scene import Scene
from bite_transfer_planner.search.smoothing import comfort_refine, edge_costs, joint_shortcut, shortcut
from bite_transfer_planner.search.timing import timing
from bite_transfer_planner.search.tree import HBiRRT

METHODS = ("ce", "comfort", "efficiency", "distance", "fixed")


class Status(enum.IntEnum):
    """Outcome of a plan; the values equal bite_transfer_msgs/srv/PlanBite's constants."""

    SUCCESS = 0
    INVALID_REQUEST = 1
    NO_FEASIBLE_GOALS = 2
    PLANNING_FAILED = 3
    TIMEOUT = 4
    BUSY = 5

    def __str__(self) -> str:  # the name in messages and logs, not the number
        return self.name

    def __format__(self, spec: str) -> str:
        return format(self.name, spec)


@dataclass
class Plan:
    """One path from the start to a goal.

    food_poses (L, 4, 4): T_mouth_food waypoints; fork_poses (L, 4, 4): T_base_forktip;
    joints (L, 7) [rad]; times (L,) [s] time_from_start at bounded velocity;
    comfort_cost J_C(p_G) (Eq. 13), efficiency_cost J_E(p_G) (Eq. 9), distance_cost sum d [m],
    path_cost g over the path, total_cost = g + the method's goal terms.
    """

    method: str
    food_poses: np.ndarray
    fork_poses: np.ndarray
    joints: np.ndarray
    times: np.ndarray
    comfort_cost: float
    efficiency_cost: float
    distance_cost: float
    path_cost: float
    total_cost: float
    goal_index: int = -1


@dataclass
class PlanResult:
    """status (a :class:`Status`), a human message, the plan (None unless SUCCESS),
    the alternatives (one per other reached goal, cheapest first) and timings [s]
    (sampling, clustering, checking, planning, total)."""

    status: Status
    message: str
    plan: Plan | None = None
    alternatives: list[Plan] = field(default_factory=list)
    timings: dict = field(default_factory=dict)
    goalset: object | None = None
    stats: dict = field(default_factory=dict)


class BitePlanner:
    """Holds the robot model across plans; ``plan()`` runs the pipeline for a scene."""

    def __init__(self):
        self.robot = PandaFork()

    def close(self) -> None:
        self.robot.close()

    def __enter__(self) -> BitePlanner:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def plan(self, scene, method: str = "ce", weights: Weights | None = None, seed: int = 0,
             timeout: float | None = None, start_q: np.ndarray | None = None) -> PlanResult:
        """Plan one bite for ``scene`` (its ``robot`` is replaced by this planner's)."""
        t0 = time.perf_counter()
        if method not in METHODS:
            return PlanResult(Status.INVALID_REQUEST, f"method: unknown '{method}', expected one of "
                                               f"{', '.join(METHODS)}")
        scene.use_robot(self.robot)
        # Bad requests come back as INVALID_REQUEST (validated first); anything raised while
        # planning is a bug and propagates (the node reports it as PLANNING_FAILED).
        weights = weights or Weights()
        result = plan_bite(scene, method, weights, seed, timeout, start_q)
        p = scene.params
        limited = p.roll_limit < math.pi or p.joint_range_limit > 0
        left = None if not timeout else timeout - (time.perf_counter() - t0)
        if (p.calm_slack > 0 and limited and method in WEIGHTED_METHODS and (left is None or left > 0)
                and result.status in (Status.SUCCESS, Status.PLANNING_FAILED, Status.NO_FEASIBLE_GOALS)):
            result = self._calm_or_free(scene, result, method, weights, seed, left, start_q)
        result.timings["total"] = time.perf_counter() - t0
        return result

    def _calm_or_free(self, scene, calm: PlanResult, method, weights, seed, timeout, start_q) -> PlanResult:
        """``calm_slack``: the plan without the calmer arm's limits (roll_limit pi, no joint_range_limit)
        when it costs more than calm_slack less than the calm plan (or the calm search found none)."""
        p = scene.params
        free_scene = dataclasses.replace(scene, params=p.with_(roll_limit=math.pi, joint_range_limit=0.0))
        free_scene.use_robot(self.robot)
        bound = calm.plan.total_cost - p.calm_slack if calm.status is Status.SUCCESS else math.inf
        free = plan_bite(free_scene, method, weights, seed, timeout, start_q, bound=bound)
        calm.stats["calm_relaxed"] = False
        if free.status is not Status.SUCCESS:
            return calm
        if calm.status is Status.SUCCESS and free.plan.total_cost + p.calm_slack >= calm.plan.total_cost:
            return calm
        was = f"cost {calm.plan.total_cost:.3f}" if calm.status is Status.SUCCESS else f"failed ({calm.status.name})"
        free.message += (f"; without the calmer arm's limits (roll_limit {p.roll_limit:g}, joint_range_limit "
                         f"{p.joint_range_limit:g} rad): the calm plan {was}, this one {free.plan.total_cost:.3f} "
                         f"(calm_slack {p.calm_slack:g})")
        free.stats["calm_relaxed"] = True
        return free


def make_plan(scene: Scene, method: str, cost: CostModel, comfort, goal: Goal, goal_index: int,
              poses: np.ndarray, joints: np.ndarray, costs: np.ndarray | None = None) -> Plan:
    """A Plan from waypoints; ``costs`` (L-1,) are the known edge costs (computed if None)."""
    costs = edge_costs(cost, comfort, poses, joints) if costs is None else costs
    g = float(np.sum(costs))
    dist = float(sum(cost.distance(poses[i], poses[i + 1]) for i in range(len(poses) - 1)))
    return Plan(method, poses, scene.base_forktip(poses), joints, timing(scene, poses, joints),
                goal.comfort, goal.efficiency, dist, g, g + cost.goal_terms(goal), goal_index)


def evaluate_plan(plan: Plan, cost: CostModel, comfort: ComfortCache) -> float:
    """Total cost of an existing plan under another method's cost model (e.g. fixed vs ce)."""
    g = float(np.sum(edge_costs(cost, comfort, plan.food_poses, plan.joints)))
    return g + cost.beta_c * plan.comfort_cost + cost.beta_e * plan.efficiency_cost


def validate_request(scene: Scene, method: str, weights: Weights | None, timeout: float | None,
                     start_q: np.ndarray | None) -> tuple[CostModel, np.ndarray, float]:
    """(cost model, start joints, time budget [s]); ValueError naming the field if invalid."""
    params = scene.params
    if timeout is not None and (not math.isfinite(timeout) or timeout < 0):
        raise ValueError(f"timeout: must be non-negative, got {timeout}")
    budget = params.rrt_timeout if not timeout else timeout
    cost = CostModel.for_method("distance" if method == "fixed" else method, params, weights)
    robot = scene.robot
    q0 = robot.home.copy() if start_q is None else np.asarray(start_q, float)
    if q0.shape != (7,) or not np.all(np.isfinite(q0)):
        raise ValueError(f"start: need 7 finite joint positions, got {q0.tolist()}")
    outside = np.flatnonzero((q0 < robot.lower - 1e-6) | (q0 > robot.upper + 1e-6))
    if outside.size:
        raise ValueError(f"start: {robot.joint_names[outside[0]]} = {q0[outside[0]]:.3f} rad is outside "
                         f"[{robot.lower[outside[0]]:.3f}, {robot.upper[outside[0]]:.3f}]")
    return cost, q0, budget


def _widest_turn(scene: Scene, goals: list[Goal], which: list[int], q0: np.ndarray) -> str:
    """', the nearest needs panda_jointN to turn X rad': among goals ``which``, the one whose largest
    single-joint turn from q0 is the smallest, with that turn."""
    if not which:
        return ""
    turns = np.abs(np.array([goals[k].q for k in which]) - q0)  # (n, 7)
    k = int(np.argmin(turns.max(axis=1)))
    j = int(np.argmax(turns[k]))
    return f", the nearest needs {scene.robot.joint_names[j]} to turn {turns[k, j]:.2f} rad"


def plan_bite(scene: Scene, method: str, weights: Weights, seed: int = 0, timeout: float | None = None,
              start_q: np.ndarray | None = None, comfort: ComfortCache | None = None,
              bound: float = math.inf) -> PlanResult:
    """The pipeline: goals (goals.py; fixed-orientation goals for ``fixed``), h-BiRRT to every
    goal, smoothing, pick. See planner.BitePlanner.plan for the public entry point.  ``bound``: only
    goals whose lower bound on the total is at most this are searched (a plan it must beat)."""
    t0 = time.perf_counter()
    params = scene.params
    try:
        cost, q0, budget = validate_request(scene, method, weights, timeout, start_q)
    except ValueError as exc:
        return PlanResult(Status.INVALID_REQUEST, str(exc))
    t_start = scene.food_pose_at(q0)
    start_check = scene.exact_state_check(t_start, q0)
    if not start_check.ok:
        return PlanResult(Status.PLANNING_FAILED, f"start pose in collision with the face/mouth: {start_check.reason}")
    own = comfort is None
    comfort = comfort or ComfortCache(scene)
    try:
        distribution = fixed_distribution(scene) if method == "fixed" else None
        check = None
        if params.sampler == "learned":
            from bite_transfer_planner.goals.learned import make_learned_check

            check = make_learned_check(scene, params.learned_threshold)
        goalset = find_goals(scene, seed, comfort, q_seed=q0, distribution=distribution,
                             prefer_efficient=params.efficient_representatives and cost.beta_e > 0, check=check,
                             pull=cost.weighted)
        timings = {"sampling": goalset.timings["sampling"], "clustering": goalset.timings["clustering"],
                   "checking": goalset.timings["checking"] + goalset.timings["costs"]}
        if not goalset.goals:
            return PlanResult(Status.NO_FEASIBLE_GOALS, goalset.reason, timings=timings, goalset=goalset)
        t_plan = time.perf_counter()
        deadline = t_plan + max(0.0, budget - (t_plan - t0) if timeout else budget)
        rng = np.random.default_rng(seed)
        rrt = HBiRRT(scene, goalset.goals, t_start, q0, cost, comfort, rng, deadline, bound)
        rrt.run()
        relaxed = ""
        if not rrt.connections and (rrt.too_far or rrt.range_refused) and not rrt.timed_out:
            # no path within joint_range_limit from this start (an arm far from home, e.g. between
            # bites): the limit is a preference, so the search runs again without it and says so
            relaxed = (f"; no path within joint_range_limit {cost.range_limit:.2f} rad ({len(rrt.too_far)} goals "
                       f"beyond it{_widest_turn(scene, goalset.goals, rrt.too_far, q0)}): planned without the limit")
            cost = dataclasses.replace(cost, range_limit=0.0)
            rrt = HBiRRT(scene, goalset.goals, t_start, q0, cost, comfort, rng, deadline, bound)
            rrt.run()
        # Raw paths for every reached goal; the cheapest few are smoothed (smoothing never
        # raises a cost, so a smoothed path can only overtake raw ones), then all are ranked.
        # (edge costs as the search computed them when each goal tree connected)
        plans = [make_plan(scene, method, cost, rrt.comfort, goalset.goals[k], k, *rrt.path(k), rrt.raw_costs[k])
                 for k in sorted(rrt.connections)]
        plans.sort(key=lambda p: p.total_cost)
        for n, raw in enumerate(plans[:params.smooth_best]):
            # each path's smoothing draws from a stream of its own (seed, goal): a path smooths the
            # same whatever else the search reached
            keep = rrt.approach[raw.goal_index]  # (a straight final approach stays as it is)
            poses, joints, costs = shortcut(rrt.check, cost, rrt.comfort, raw.food_poses, raw.joints,
                                            params.shortcut_iterations, np.random.default_rng((seed, raw.goal_index)),
                                            params.rrt_step, rrt.raw_costs[raw.goal_index], keep)
            if params.joint_shortcut_iterations and cost.weighted:
                poses, joints, costs = joint_shortcut(scene, rrt.check, cost, rrt.comfort, poses, joints, costs,
                                                      params.joint_shortcut_iterations,
                                                      np.random.default_rng((seed, raw.goal_index, 1)),
                                                      params.joint_shortcut_tolerance, keep)
            plans[n] = make_plan(scene, method, cost, rrt.comfort, goalset.goals[raw.goal_index],
                                 raw.goal_index, poses, joints, costs)
        plans.sort(key=lambda p: p.total_cost)
        if plans and params.refine_iterations and cost.uses_edge_comfort:  # (our departure: comfort shapes the path)
            # (its g may grow by refine_tolerance, while its total stays below the next plan's and below the
            # lower bound d(p_0, p_G) + goal terms of every goal the search dropped: the plan stays the cheapest)
            best = plans[0]
            cap = [p.total_cost for p in plans[1:2]] + [cost.distance(t_start, goalset.goals[k].T_mouth_food)
                                                         + cost.goal_terms(goalset.goals[k]) for k in rrt.bounded]
            budget = min([best.path_cost * (1.0 + params.refine_tolerance)]
                         + [c - cost.goal_terms(goalset.goals[best.goal_index]) for c in cap])
            poses, joints = comfort_refine(rrt.check, cost, rrt.comfort, best.food_poses, best.joints,
                                           np.random.default_rng((seed, best.goal_index, 2)), params.refine_iterations,
                                           params.refine_comfort_gain, params.refine_step, params.refine_rotation,
                                           params.refine_translation, params.refine_window, budget, deadline,
                                           rrt.approach[best.goal_index], params.refine_joint_growth)
            plans[0] = make_plan(scene, method, cost, rrt.comfort, goalset.goals[best.goal_index], best.goal_index,
                                 poses, joints)
        timings["planning"] = time.perf_counter() - t_plan
        stats = {"iterations": rrt.iterations, "start_nodes": rrt.start.n,
                 # [s] from the request to the first raw path (the first goal tree connected), and from
                 # the h-BiRRT's start; None without one (the stats go into JSON: no NaN)
                 "first_solution": None if rrt.first_connection is None else rrt.first_connection - t0,
                 "first_solution_search": None if rrt.first_connection is None else rrt.first_connection - t_plan,
                 "goal_nodes": int(sum(t.n for t in rrt.goal_trees)), "edges_checked": rrt.check.n_edges,
                 "ik_calls": rrt.check.n_ik, "goals": len(goalset.goals), "reached": len(plans),
                 "bounded": sorted(rrt.bounded), "approached": [k for k, n in enumerate(rrt.approach) if n],
                 "too_far": sorted(rrt.too_far), "range_refused": rrt.range_refused,
                 "range_relaxed": bool(relaxed),
                 "edge_failures": dict(rrt.check.failures), "unreached": sorted(set(range(len(goalset.goals)))
                                                                               - set(rrt.connections))}
        far = (f"; {len(rrt.too_far)} need a joint to turn more than joint_range_limit "
               f"{cost.range_limit:.2f} rad (not searched{_widest_turn(scene, goalset.goals, rrt.too_far, q0)})"
               if rrt.too_far else "")
        if not plans:
            status = Status.TIMEOUT if rrt.timed_out else Status.PLANNING_FAILED
            why = "time budget" if rrt.timed_out else "iteration budget"
            return PlanResult(status, f"h-BiRRT reached none of {len(goalset.goals)} goals within the "
                                      f"{why}{far}{relaxed}",
                              timings=timings, goalset=goalset, stats=stats)
        msg = f"reached {len(plans)} of {len(goalset.goals)} goals"
        if rrt.bounded:
            msg += f" ({len(rrt.bounded)} could not beat the plan: not searched further)"
        msg += far + relaxed
        return PlanResult(Status.SUCCESS, msg, plans[0], plans[1:], timings, goalset, stats)
    finally:
        if own:
            comfort.close()
