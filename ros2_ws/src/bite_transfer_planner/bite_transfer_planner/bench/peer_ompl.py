"""OMPL as the planner's peer (issue 15): the same bite problems, the same checks, solved by OMPL 2.0.

    python -m bite_transfer_planner.bench.plan --peer ompl [--seeds 3] [--ompl-planner bitstar]

Space: the 7 joint angles (R^7 within the Panda's limits), not food-pose space. OMPL's planners take
a state to describe the system, and a food pose does not: the 7-joint arm reaches it through a
family of configurations, and our h-BiRRT carries the joints along each food-pose edge for IK
continuity, which an OMPL motion validator (two states, no history) cannot. In joint space the
checks are the planner's own, applied to FK(q):

* a state is valid when the food, fork and hand at FK(q) pass the planner's projection check
  (C0/C1, ``Scene.motion_batch_check``) and no other link is behind the face plane
  (``MotionChecker.links_ok``);
* an edge (joint-linear) is valid when the food poses along it, at most ``edge_resolution`` apart
  (the planner's, by the FK'd endpoints' pose distance, 4 steps at least), pass the same
  projection check as one batch, and the links pass ``links_ok`` along the joint interpolation.

The problem: the planner (the pipeline, full budget) picks the goal; the peer plans from the same
start joints to that goal's joints (one goal; the pipeline searches up to K = 15).

* RRT-Connect: the time to its first solution;
* an asymptotically optimal planner (RRT* or BIT*) minimising the ce cost of the same goal: an OMPL
  optimisation objective whose motion cost is ``CostModel.edge`` (Eq. 14, the edge's food poses
  by FK), plus the goal's terms (Eq. 15) added to the path cost it reports; at each time budget a
  fresh solve of that length.

``PeerResult`` holds what the benchmark prints (bench/plan.py ``--peer ompl``); every peer path
is also checked by ``verify_plan`` after densifying it to ``VERIFY_STEP`` rad.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np
from bite_transfer_core.metric import pose_distance

from bite_transfer_planner.costs.comfort import ComfortCache
from bite_transfer_planner.costs.model import CostModel
from bite_transfer_planner.scene import Scene
from bite_transfer_planner.search.motion import MotionChecker
from bite_transfer_planner.search.verify import verify_plan

PLANNERS = ("rrtstar", "bitstar")
VERIFY_STEP = 0.02  # [rad] a peer path densified to this largest joint step for verify_plan
RANGE = 0.3  # [rad] the OMPL planners' largest edge (L2 over the joints; OMPL's default is 20 % of the extent)


SEED = 2022  # OMPL's one random generator per process: seeded once, before its first use


def _ompl():
    """ompl.base, ompl.geometric (imported here: a bench/test dependency only), logging quiet,
    the generator seeded (deterministic sequences per process, not per solve)."""
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    if not getattr(_ompl, "ready", False):
        ou.setLogLevel(ou.LOG_ERROR)
        ou.RNG.setSeed(SEED)
        _ompl.ready = True
    return ob, og


@dataclass
class PeerResult:
    """One problem: the peer's time to a first solution [s] (nan: none), and per budget [s] the
    ce total of its best path (nan: none); paths that pass verify_plan, of those returned."""

    first_solution: float = math.nan
    costs: dict = field(default_factory=dict)
    verified: int = 0
    paths: int = 0


class JointSpaceProblem:
    """The OMPL problem of one scene: start q0 -> goal q_goal (7,) in joint space, the planner's checks."""

    def __init__(self, scene: Scene, cost: CostModel, comfort: ComfortCache | None, q0, q_goal, goal_terms: float):
        ob, _ = _ompl()
        self.ob = ob
        self.scene, self.cost, self.comfort = scene, cost, comfort
        self.goal_terms = float(goal_terms)
        self.check = MotionChecker(scene, scene.params)
        robot = scene.robot
        self.space = ob.RealVectorStateSpace(7)
        bounds = ob.RealVectorBounds(7)
        for i in range(7):
            bounds.setLow(i, float(robot.lower[i]))
            bounds.setHigh(i, float(robot.upper[i]))
        self.space.setBounds(bounds)
        self.si = ob.SpaceInformation(self.space)
        self.si.setStateValidityChecker(self._state_ok)
        self._validator = _make_validator(ob, self)(self.si)
        self.si.setMotionValidator(self._validator)
        self.si.setup()
        self.q0, self.q_goal = np.asarray(q0, float), np.asarray(q_goal, float)

    # --- the planner's checks on FK(q) ---------------------------------------------------
    @staticmethod
    def q_of(state) -> np.ndarray:
        return np.array([state[i] for i in range(7)])

    def _state_ok(self, state) -> bool:
        q = self.q_of(state)
        return self.check.rigid_ok(self.scene.food_pose_at(q)[None]) and self.check.links_ok(q, q)

    def motion_ok(self, q_a: np.ndarray, q_b: np.ndarray) -> bool:
        """The joint-linear edge: food poses at most edge_resolution apart, one batch; then the links."""
        p = self.scene.params
        t_a, t_b = self.scene.food_pose_at(q_a), self.scene.food_pose_at(q_b)
        n = max(4, int(math.ceil(pose_distance(t_a, t_b, p.rotation_weight) / p.edge_resolution)))
        poses = np.array([self.scene.food_pose_at(q_a + s * (q_b - q_a)) for s in np.arange(1, n + 1) / n])
        return self.check.rigid_ok(poses) and self.check.links_ok(q_a, q_b)

    # --- problems ------------------------------------------------------------------------
    def _problem(self, objective: bool):
        ob = self.ob
        start, goal = self.space.allocState(), self.space.allocState()
        for i in range(7):
            start[i], goal[i] = float(self.q0[i]), float(self.q_goal[i])
        pdef = ob.ProblemDefinition(self.si)
        pdef.setStartAndGoalStates(start, goal, 1e-3)
        if objective:
            obj = _make_objective(ob, self)(self.si)
            obj.setCostThreshold(ob.Cost(0.0))  # never satisfied: optimise for the whole budget
            pdef.setOptimizationObjective(obj)
            self._objective = obj  # (kept alive with the problem)
        return pdef

    def solve(self, planner: str, budget: float) -> tuple[float, np.ndarray | None]:
        """(wall time of the solve [s], joint path (L, 7) or None): ``planner`` rrtconnect (stops at
        its first solution), rrtstar or bitstar (optimise the ce cost for ``budget`` [s])."""
        _, og = _ompl()
        pdef = self._problem(objective=planner != "rrtconnect")
        p = {"rrtconnect": og.RRTConnect, "rrtstar": og.RRTstar, "bitstar": og.BITstar}[planner](self.si)
        if hasattr(p, "setRange"):
            p.setRange(RANGE)
        p.setProblemDefinition(pdef)
        p.setup()
        t0 = time.perf_counter()
        status = p.solve(float(budget))
        wall = time.perf_counter() - t0
        if not status or not pdef.hasExactSolution():
            return wall, None
        path = pdef.getSolutionPath()
        return wall, np.array([self.q_of(path.getState(i)) for i in range(path.getStateCount())])

    def ce_total(self, joints: np.ndarray) -> float:
        """The path's ce total: sum of CostModel.edge over its edges (food poses by FK) + the goal's terms."""
        poses = [self.scene.food_pose_at(q) for q in joints]
        g = sum(self.cost.edge(self.comfort, poses[i], joints[i], poses[i + 1], joints[i + 1])
                for i in range(len(joints) - 1))
        return float(g) + self.goal_terms

    def verified(self, joints: np.ndarray) -> bool:
        """verify_plan of the path densified to VERIFY_STEP rad (the food poses by FK)."""
        dense = [joints[0]]
        for a, b in zip(joints[:-1], joints[1:]):
            n = max(1, int(math.ceil(np.max(np.abs(b - a)) / VERIFY_STEP)))
            dense += [a + s * (b - a) for s in np.arange(1, n + 1) / n]
        dense = np.array(dense)
        plan = SimpleNamespace(food_poses=np.array([self.scene.food_pose_at(q) for q in dense]), joints=dense)
        ok, _ = verify_plan(self.scene, plan)
        return bool(ok)


def _make_validator(ob, problem: JointSpaceProblem):
    class Validator(ob.MotionValidator):
        def checkMotion(self, a, b, *last):  # noqa: N802 (OMPL's name)
            return problem.motion_ok(problem.q_of(a), problem.q_of(b))
    return Validator


def _make_objective(ob, problem: JointSpaceProblem):
    class CeObjective(ob.OptimizationObjective):
        """Eq. 14's edge cost between two joint states (the food poses by FK); no state cost."""

        def stateCost(self, s):  # noqa: N802
            return ob.Cost(0.0)

        def motionCost(self, a, b):  # noqa: N802
            qa, qb = problem.q_of(a), problem.q_of(b)
            sc = problem.scene
            return ob.Cost(problem.cost.edge(problem.comfort, sc.food_pose_at(qa), qa, sc.food_pose_at(qb), qb))
    return CeObjective


def run_peer(problem: JointSpaceProblem, budgets, planner: str) -> PeerResult:
    """RRT-Connect's first solution (budget: the largest of ``budgets`` x 5), then ``planner`` at each budget."""
    if planner not in PLANNERS:
        raise ValueError(f"planner: one of {', '.join(PLANNERS)}, got {planner!r}")
    out = PeerResult()
    wall, joints = problem.solve("rrtconnect", 5.0 * max(budgets))
    if joints is not None:
        out.first_solution = wall
        out.paths += 1
        out.verified += problem.verified(joints)
    for b in budgets:
        _, joints = problem.solve(planner, b)
        out.costs[b] = problem.ce_total(joints) if joints is not None else math.nan
        if joints is not None:
            out.paths += 1
            out.verified += problem.verified(joints)
    return out
