"""The whole planning pipeline behind one call (Sections III-IV, Algorithms 1-2, Appendix B).

    result = BitePlanner().plan(scene, method="ce", seed=0)

sample D_g -> k-medoids -> exact check of the medoids -> h-BiRRT from the start food pose
p_0 to every checked goal (hbirrt.py) -> shortcut smoothing -> the cheapest path is the
plan, the others are alternatives.  Methods (Section IV, Eqs. 5-15):

=============  ====================================  ======================================
method         g (cost so far, start tree)           h (heuristic to goal p_G)
=============  ====================================  ======================================
distance       sum d (Eq. 5)                         d(p, p_G) (Eq. 6)
efficiency     sum d (Eq. 10)                        d + beta_E J_E(p_G) (Eq. 11)
comfort        sum d (1 + gamma_C J_C(mid)) (12/14)  d + beta_C J_C(p_G) (Eq. 13)
ce             sum d (1 + gamma_C J_C(mid)) (Eq. 14)  d + beta_C J_C + beta_E J_E (Eq. 15)
fixed          distance-only planner to goals with the food type's fixed final orientation
=============  ====================================  ======================================

A BitePlanner keeps one pybullet client (the Panda) across calls, so repeated plans (the
planner node, the evaluation) do not pay for loading the robot.  Not thread-safe: use one
per thread or process.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from bite_transfer_planner.geometry.robot import PandaFork

METHODS = ("ce", "comfort", "efficiency", "distance", "fixed")

# Status names mirror bite_transfer_msgs/srv/PlanBite's constants.
SUCCESS = "SUCCESS"
INVALID_REQUEST = "INVALID_REQUEST"
NO_FEASIBLE_GOALS = "NO_FEASIBLE_GOALS"
PLANNING_FAILED = "PLANNING_FAILED"
TIMEOUT = "TIMEOUT"


@dataclass
class Weights:
    """Cost weights (Table II defaults); None fields take the PlannerParams values."""

    beta_e: float | None = None
    beta_c: float | None = None
    gamma_c: float | None = None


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
    """status (one of the names above), a human message, the plan (None unless SUCCESS),
    the alternatives (one per other reached goal, cheapest first) and timings [s]
    (sampling, clustering, checking, planning, total)."""

    status: str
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
        from bite_transfer_planner import hbirrt

        t0 = time.perf_counter()
        if method not in METHODS:
            return PlanResult(INVALID_REQUEST, f"method: unknown '{method}', expected one of "
                                               f"{', '.join(METHODS)}")
        scene.use_robot(self.robot)
        # Bad requests come back as INVALID_REQUEST (validated first); anything raised while
        # planning is a bug and propagates (the node reports it as PLANNING_FAILED).
        result = hbirrt.plan_bite(scene, method, weights or Weights(), seed, timeout, start_q)
        result.timings["total"] = time.perf_counter() - t0
        return result
