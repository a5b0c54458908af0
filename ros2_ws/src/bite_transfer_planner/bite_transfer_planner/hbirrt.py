"""Heuristic-guided bidirectional RRT, h-BiRRT (Algorithm 2, Appendix B; costs Eqs. 5-15).

One start tree S rooted at the start food pose p_0 and one goal tree G_k per checked goal
(goals.py). Each iteration samples an unconnected goal tree with a probability that favours
a low predicted cost (d(p_0, p_G^k) plus the method's goal terms), grows the smaller of S and
G_k toward a random pose and greedily connects the other one to the new node (RRT-Connect).
The node that grows is chosen among the k nearest (pose metric, costs/distance.py) by the
Urmson-Simmons quality (Eq. 16)

    m_q = 1 - (c_i - c*) / (c_max - c*),     c_i = g_i + h_i,

with c* the root's (optimistic) total cost and c_max the tree's worst; S uses the method's
cost-so-far g and heuristic h, the goal trees the distance heuristic to p_0.

Every node is a food pose in the mouth frame with its joint angles. An edge is valid when
(i) the food, fork and hand pass the projection check (C0/C1) at ``edge_resolution`` along
it, (ii) the end pose has an IK solution within ``max_joint_step`` of its parent's joints
(IK continuity), and (iii) no other robot link crosses the face plane at the joint
interpolation between them (C1). Paths get shortcut smoothing that never raises their cost;
the cheapest path is the plan. Budgets: ``rrt_max_iterations`` and ``rrt_timeout``;
deterministic for a seed.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from bite_transfer_planner.costs.distance import pose_distance
from bite_transfer_planner.geometry.robot import HAND_LINK_NAMES, LINK_NAMES
from bite_transfer_planner.goals import ComfortCache, Goal, find_goals
from bite_transfer_planner.planner import (
    INVALID_REQUEST,
    NO_FEASIBLE_GOALS,
    PLANNING_FAILED,
    SUCCESS,
    TIMEOUT,
    Plan,
    PlanResult,
    Weights,
)
from bite_transfer_planner.scene import Scene
from bite_transfer_planner.transforms import (
    interpolate_poses,
    make_transform,
    matrix_to_quat,
    quat_slerp,
    quat_to_matrix,
)

COMFORT_METHODS = ("comfort", "ce")
EFFICIENCY_METHODS = ("efficiency", "ce")


# ----------------------------------------------------------------------------- costs
@dataclass
class CostModel:
    """The method's weights: g = sum d (1 + gamma_c J_C(mid)), goal terms beta_c J_C + beta_e J_E."""

    method: str
    beta_e: float
    beta_c: float
    gamma_c: float
    rotation_weight: float

    @classmethod
    def for_method(cls, method: str, params, weights: Weights | None = None) -> CostModel:
        w = weights or Weights()
        given = [w.beta_e, w.beta_c, w.gamma_c]
        if all(v is None or v == 0 for v in given):  # all zero = defaults (PlanBite)
            w = Weights()
        for name, v in zip(("beta_e", "beta_c", "gamma_c"), given):
            if v is not None and (not math.isfinite(v) or v < 0):
                raise ValueError(f"weights.{name}: must be finite and non-negative, got {v}")
        be = params.beta_e if w.beta_e is None else w.beta_e
        bc = params.beta_c if w.beta_c is None else w.beta_c
        gc = params.gamma_c if w.gamma_c is None else w.gamma_c
        return cls(method,
                   be if method in EFFICIENCY_METHODS else 0.0,
                   bc if method in COMFORT_METHODS else 0.0,
                   gc if method in COMFORT_METHODS else 0.0,
                   params.rotation_weight)

    @property
    def uses_edge_comfort(self) -> bool:
        return self.gamma_c > 0

    def goal_terms(self, goal: Goal) -> float:
        return self.beta_c * goal.comfort + self.beta_e * goal.efficiency

    def distance(self, t_a, t_b) -> float:
        return float(pose_distance(t_a, t_b, self.rotation_weight))

    def edge(self, comfort: ComfortCache | None, t_a, q_a, t_b, q_b) -> float:
        """Eq. 5 / Eq. 14: d (1 + gamma_C J_C at the edge midpoint)."""
        d = self.distance(t_a, t_b)
        if not self.uses_edge_comfort or comfort is None or d == 0.0:
            return d
        return d * (1.0 + self.gamma_c * comfort.evaluator.edge_cost(t_a, q_a, t_b, q_b))


# ----------------------------------------------------------------------------- geometry
class Tree:
    """Nodes: T (N, 4, 4) food poses, q (N, 7), parent (N,), g (N,) cost so far."""

    def __init__(self, t_root: np.ndarray, q_root: np.ndarray, cap: int = 512):
        self.T = np.zeros((cap, 4, 4))
        self.pos = np.zeros((cap, 3))
        self.quat = np.zeros((cap, 4))
        self.q = np.zeros((cap, 7))
        self.parent = np.full(cap, -1, dtype=int)
        self.g = np.zeros(cap)
        self.n = 0
        self.add(t_root, q_root, -1, 0.0)

    def add(self, t, q, parent: int, g: float) -> int:
        if self.n == len(self.g):
            for name in ("T", "pos", "quat", "q", "parent", "g"):
                arr = getattr(self, name)
                setattr(self, name, np.concatenate([arr, np.zeros_like(arr)]))
        i = self.n
        self.T[i], self.q[i], self.parent[i], self.g[i] = t, q, parent, g
        self.pos[i] = t[:3, 3]
        self.quat[i] = matrix_to_quat(t[:3, :3])
        self.n += 1
        return i

    def distances(self, t: np.ndarray, w: float) -> np.ndarray:
        """Pose-metric distance (N,) of every node to pose t (4, 4)."""
        dp = np.linalg.norm(self.pos[:self.n] - t[:3, 3], axis=1)
        dot = np.abs(self.quat[:self.n] @ matrix_to_quat(t[:3, :3]))
        return dp + w * 2.0 * np.arccos(np.clip(dot, 0.0, 1.0))

    def path_to_root(self, i: int) -> list[int]:
        out = []
        while i >= 0:
            out.append(i)
            i = int(self.parent[i])
        return out


class MotionChecker:
    """Edge validity: projection check of the rigid food+fork+hand along the edge, IK
    continuity, and the other links in front of the face plane (C1)."""

    def __init__(self, scene: Scene, params):
        self.scene = scene
        self.params = params
        meshes = scene._link_tris()
        verts, ids = [], []
        for k, name in enumerate(LINK_NAMES):
            if name in HAND_LINK_NAMES:
                continue  # rigid with the food: checked by the projection with the fork
            v = meshes[name][0]
            verts.append(v)
            ids.append(np.full(len(v), k))
        self.link_vertices = np.concatenate(verts)
        self.link_ids = np.concatenate(ids)
        # per-link bounding spheres (centre in the link frame, radius): most configurations
        # keep every link sphere in front of the face and need no vertex test
        self.sphere_links = np.array(sorted(set(self.link_ids.tolist())))
        self.sphere_centres = np.array([0.5 * (self.link_vertices[self.link_ids == k].min(0)
                                               + self.link_vertices[self.link_ids == k].max(0))
                                        for k in self.sphere_links])
        self.sphere_radii = np.array([np.linalg.norm(self.link_vertices[self.link_ids == k] - c, axis=1).max()
                                      for k, c in zip(self.sphere_links, self.sphere_centres)])
        self.n_ik = 0
        self.n_edges = 0
        self.failures = {"rigid": 0, "ik": 0, "joint_step": 0, "links": 0}

    def rigid_ok(self, poses: np.ndarray) -> bool:
        """Food, fork and hand at poses (B, 4, 4): C0 and C1 by projection, all must pass."""
        return bool(np.all(self.scene.motion_batch_check(poses)))

    def links_ok(self, q_a: np.ndarray, q_b: np.ndarray) -> bool:
        """No non-hand link vertex behind the face plane along the joint interpolation."""
        n = max(1, int(math.ceil(np.max(np.abs(q_b - q_a)) / self.params.link_check_step)))
        robot = self.scene.robot
        t_mb = self.scene.T_mouth_base
        for s in np.linspace(1.0 / n, 1.0, n):
            links = t_mb @ robot.fk_links_array(q_a + s * (q_b - q_a))
            sl = links[self.sphere_links]
            zc = np.einsum("nj,nj->n", sl[:, 2, :3], self.sphere_centres) + sl[:, 2, 3]
            if np.all(zc - self.sphere_radii > 0.0):
                continue
            r = links[self.link_ids, 2, :3]
            z = np.einsum("nj,nj->n", r, self.link_vertices) + links[self.link_ids, 2, 3]
            if z.min() <= 0.0:
                return False
        return True

    def edge(self, t_a, q_a, t_b, q_b=None):
        """(ok, q_b): validity of the motion from (t_a, q_a) to t_b; IK for q_b if not given."""
        self.n_edges += 1
        d = pose_distance(t_a, t_b, self.params.rotation_weight)
        n = max(1, int(math.ceil(d / self.params.edge_resolution)))
        if not self.rigid_ok(interpolate_poses(t_a, t_b, np.arange(1, n + 1) / n)):
            self.failures["rigid"] += 1
            return False, None
        if q_b is None:
            self.n_ik += 1
            res = self.scene.ik(t_b, q_a, local=True)
            if not res.success:
                self.failures["ik"] += 1
                return False, None
            q_b = res.q
        if np.max(np.abs(q_b - q_a)) > self.params.max_joint_step:
            self.failures["joint_step"] += 1
            return False, None
        if not self.links_ok(q_a, q_b):
            self.failures["links"] += 1
            return False, None
        return True, q_b


# ----------------------------------------------------------------------------- the planner
class HBiRRT:
    """Algorithm 2 for one scene, start and goal set."""

    def __init__(self, scene: Scene, goals: list[Goal], t_start, q_start, cost: CostModel,
                 comfort: ComfortCache | None, rng: np.random.Generator, deadline: float):
        self.scene = scene
        self.params = scene.params
        self.goals = goals
        self.cost = cost
        self.comfort = comfort if cost.uses_edge_comfort else None
        self.rng = rng
        self.deadline = deadline
        self.check = MotionChecker(scene, self.params)
        self.start = Tree(t_start, q_start)
        self.goal_trees = [Tree(g.T_mouth_food, g.q) for g in goals]
        self.t_start = np.asarray(t_start, float)
        self.goal_cost = np.array([cost.distance(t_start, g.T_mouth_food) + cost.goal_terms(g) for g in goals])
        self.connections: dict[int, tuple[int, int]] = {}
        self.abandoned: list[int] = []
        self.iterations = 0
        self.timed_out = False
        self._q_start = matrix_to_quat(self.t_start[:3, :3])
        self._q_goals = [matrix_to_quat(g.T_mouth_food[:3, :3]) for g in goals]
        pts = np.array([t_start[:3, 3]] + [g.T_mouth_food[:3, 3] for g in goals])
        m = self.params.rrt_sample_margin
        self.box = (pts.min(axis=0) - m, pts.max(axis=0) + m)

    # --- sampling ------------------------------------------------------------------------
    def random_pose(self, k: int) -> np.ndarray:
        """A random food pose: uniform in the start-goals box; rotation between the start's and
        goal k's, perturbed by up to 0.3 rad."""
        pos = self.rng.uniform(*self.box)
        quat = quat_slerp(self._q_start, self._q_goals[k], self.rng.uniform())
        axis = self.rng.normal(size=3)
        ang = self.rng.uniform(0.0, 0.3)
        half = 0.5 * ang
        dq = np.concatenate([axis / np.linalg.norm(axis) * math.sin(half), [math.cos(half)]])
        r = quat_to_matrix(dq) @ quat_to_matrix(quat)
        return make_transform(r, pos)

    def pick_goal_tree(self, open_goals: list[int]) -> int:
        c = self.goal_cost[open_goals]
        tau = 0.5 * (c.max() - c.min()) + 1e-6
        p = np.exp(-(c - c.min()) / tau)
        return open_goals[int(self.rng.choice(len(open_goals), p=p / p.sum()))]

    # --- growth --------------------------------------------------------------------------
    def _heuristic(self, tree: Tree, k: int) -> np.ndarray:
        """h (N,) of every node of ``tree`` toward its target (start tree -> goal k, goal tree -> p_0)."""
        w = self.cost.rotation_weight
        if tree is self.start:
            return tree.distances(self.goals[k].T_mouth_food, w) + self.cost.goal_terms(self.goals[k])
        return tree.distances(self.t_start, w)

    def _select(self, tree: Tree, k: int, target: np.ndarray) -> int:
        """Among the k nearest nodes to target, pick by the quality m_q (Eq. 16)."""
        d = tree.distances(target, self.cost.rotation_weight)
        kn = min(self.params.rrt_knn, tree.n)
        near = np.argpartition(d, kn - 1)[:kn] if tree.n > kn else np.arange(tree.n)
        c = tree.g[:tree.n] + self._heuristic(tree, k)
        c_star, c_max = c[0], c.max()
        if c_max - c_star <= 1e-12:
            return int(near[np.argmin(d[near])])
        mq = np.clip(1.0 - (c[near] - c_star) / (c_max - c_star), self.params.rrt_quality_floor, 1.0)
        return int(near[self.rng.choice(len(near), p=mq / mq.sum())])

    def _steer(self, t_from: np.ndarray, t_to: np.ndarray) -> tuple[np.ndarray, bool]:
        d = self.cost.distance(t_from, t_to)
        if d <= self.params.rrt_step:
            return t_to, True
        return interpolate_poses(t_from, t_to, [self.params.rrt_step / d])[0], False

    def _add_edge(self, tree: Tree, i: int, t_new, q_new=None) -> int | None:
        ok, q = self.check.edge(tree.T[i], tree.q[i], t_new, q_new)
        if not ok:
            return None
        if tree is self.start:
            g = tree.g[i] + self.cost.edge(self.comfort, tree.T[i], tree.q[i], t_new, q)
        else:
            g = tree.g[i] + self.cost.distance(tree.T[i], t_new)
        return tree.add(t_new, q, i, g)

    def extend(self, tree: Tree, k: int, target: np.ndarray) -> int | None:
        i = self._select(tree, k, target)
        t_new, _ = self._steer(tree.T[i], target)
        return self._add_edge(tree, i, t_new)

    def connect(self, tree: Tree, t_target: np.ndarray, q_target: np.ndarray) -> int | None:
        """Greedy RRT-Connect: grow ``tree`` toward t_target; the index of the node from which
        the final edge onto the target (with its joints q_target) is valid, or None."""
        w = self.cost.rotation_weight
        i = int(np.argmin(tree.distances(t_target, w)))
        for _ in range(self.params.rrt_connect_steps):
            t_new, reached = self._steer(tree.T[i], t_target)
            if reached:
                ok, _ = self.check.edge(tree.T[i], tree.q[i], t_target, q_target)
                return i if ok else None
            j = self._add_edge(tree, i, t_new)
            if j is None:
                return None
            i = j
        return None

    def run(self) -> None:
        open_goals = list(range(len(self.goals)))
        attempts = np.zeros(len(self.goals), dtype=int)
        while open_goals and self.iterations < self.params.rrt_max_iterations:
            if time.perf_counter() > self.deadline:
                self.timed_out = True
                break
            self.iterations += 1
            k = self.pick_goal_tree(open_goals)
            attempts[k] += 1
            if attempts[k] > self.params.rrt_goal_attempts:
                open_goals.remove(k)  # unreachable within its share of the budget
                self.abandoned.append(k)
                continue
            gt = self.goal_trees[k]
            ta, tb = (self.start, gt) if self.start.n <= gt.n else (gt, self.start)
            target = self.random_pose(k) if self.rng.uniform() > 0.1 else tb.T[0]
            a = self.extend(ta, k, target)
            if a is None:
                continue
            b = self.connect(tb, ta.T[a], ta.q[a])
            if b is None:
                continue
            self.connections[k] = (a, b) if ta is self.start else (b, a)
            open_goals.remove(k)

    # --- paths ---------------------------------------------------------------------------
    def path(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Waypoints (L, 4, 4) and joints (L, 7) from p_0 to goal k (connected)."""
        s_idx, g_idx = self.connections[k]
        s_path = self.start.path_to_root(s_idx)[::-1]
        g_path = self.goal_trees[k].path_to_root(g_idx)
        gt = self.goal_trees[k]
        t = np.concatenate([self.start.T[s_path], gt.T[g_path]])
        q = np.concatenate([self.start.q[s_path], gt.q[g_path]])
        return t, q


def edge_costs(cost: CostModel, comfort: ComfortCache | None, poses: np.ndarray, joints: np.ndarray) -> np.ndarray:
    """Per-edge g (L-1,) (Eq. 5 / Eq. 14) for waypoints (L, 4, 4) and joints (L, 7)."""
    return np.array([cost.edge(comfort, poses[i], joints[i], poses[i + 1], joints[i + 1])
                     for i in range(len(poses) - 1)])


def shortcut(check: MotionChecker, cost: CostModel, comfort, poses, joints, iterations: int,
             rng: np.random.Generator, step: float):
    """Shortcut smoothing: replace a stretch i..j by a straight, re-checked sub-path when it is
    valid and not more expensive under the method's g. Never raises the cost, never breaks a
    constraint (every new edge passes MotionChecker.edge). Returns (poses, joints, edge costs)."""
    poses, joints = list(poses), list(joints)
    costs = list(edge_costs(cost, comfort, np.array(poses), np.array(joints)))
    for _ in range(iterations):
        if len(poses) < 3:
            break
        i = int(rng.integers(0, len(poses) - 2))
        j = int(rng.integers(i + 2, len(poses)))
        d = cost.distance(poses[i], poses[j])
        n = max(1, int(math.ceil(d / step)))
        if n >= j - i:
            continue  # no fewer waypoints: not a shortcut
        new_t = list(interpolate_poses(poses[i], poses[j], np.arange(1, n + 1) / n))
        new_q = []
        q_prev = joints[i]
        ok = True
        for m, t in enumerate(new_t):
            last = m == len(new_t) - 1
            good, q = check.edge(poses[i] if m == 0 else new_t[m - 1], q_prev, t, joints[j] if last else None)
            if not good:
                ok = False
                break
            new_q.append(q)
            q_prev = q
        if not ok:
            continue
        cand_t = [poses[i]] + new_t
        cand_q = [joints[i]] + new_q
        cand_c = list(edge_costs(cost, comfort, np.array(cand_t), np.array(cand_q)))
        if sum(cand_c) <= sum(costs[i:j]):
            poses[i:j + 1] = cand_t
            joints[i:j + 1] = cand_q
            costs[i:j] = cand_c
    return np.array(poses), np.array(joints), np.array(costs)


def timing(scene: Scene, poses: np.ndarray, joints: np.ndarray) -> np.ndarray:
    """time_from_start (L,) [s] at the fork_tip linear/angular and joint speed bounds."""
    p = scene.params
    fork = scene.base_forktip(poses)
    t = np.zeros(len(poses))
    for i in range(1, len(poses)):
        lin = np.linalg.norm(fork[i, :3, 3] - fork[i - 1, :3, 3]) / p.max_linear_speed
        rel = fork[i - 1, :3, :3].T @ fork[i, :3, :3]
        ang = math.acos(max(-1.0, min(1.0, (np.trace(rel) - 1.0) / 2.0))) / p.max_angular_speed
        jnt = np.max(np.abs(joints[i] - joints[i - 1])) / p.max_joint_speed
        t[i] = t[i - 1] + max(lin, ang, jnt, 1e-3)
    return t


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


def plan_bite(scene: Scene, method: str, weights: Weights, seed: int = 0, timeout: float | None = None,
              start_q: np.ndarray | None = None, comfort: ComfortCache | None = None) -> PlanResult:
    """The pipeline: goals (goals.py; fixed-orientation goals for ``fixed``), h-BiRRT to every
    goal, smoothing, pick. See planner.BitePlanner.plan for the public entry point."""
    t0 = time.perf_counter()
    params = scene.params
    try:
        cost, q0, budget = validate_request(scene, method, weights, timeout, start_q)
    except ValueError as exc:
        return PlanResult(INVALID_REQUEST, str(exc))
    t_start = scene.food_pose_at(q0)
    start_check = scene.exact_state_check(t_start, q0)
    if not start_check.ok:
        return PlanResult(PLANNING_FAILED, f"start pose in collision with the face/mouth: {start_check.reason}")
    own = comfort is None
    comfort = comfort or ComfortCache(scene)
    try:
        distribution = fixed_distribution(scene) if method == "fixed" else None
        check = None
        if params.sampler == "learned":
            from bite_transfer_planner.learned import make_learned_check

            check = make_learned_check(scene, params.learned_threshold)
        goalset = find_goals(scene, seed, comfort, q_seed=q0, distribution=distribution,
                             prefer_efficient=params.efficient_representatives and cost.beta_e > 0, check=check)
        timings = {"sampling": goalset.timings["sampling"], "clustering": goalset.timings["clustering"],
                   "checking": goalset.timings["checking"] + goalset.timings["costs"]}
        if not goalset.goals:
            return PlanResult(NO_FEASIBLE_GOALS, goalset.reason, timings=timings, goalset=goalset)
        t_plan = time.perf_counter()
        deadline = t_plan + max(0.0, budget - (t_plan - t0) if timeout else budget)
        rng = np.random.default_rng(seed)
        rrt = HBiRRT(scene, goalset.goals, t_start, q0, cost, comfort, rng, deadline)
        rrt.run()
        # Raw paths for every reached goal; the cheapest few are smoothed (smoothing never
        # raises a cost, so a smoothed path can only overtake raw ones), then all are ranked.
        plans = [make_plan(scene, method, cost, rrt.comfort, goalset.goals[k], k, *rrt.path(k))
                 for k in sorted(rrt.connections)]
        plans.sort(key=lambda p: p.total_cost)
        for n, raw in enumerate(plans[:params.smooth_best]):
            poses, joints, costs = shortcut(rrt.check, cost, rrt.comfort, raw.food_poses, raw.joints,
                                            params.shortcut_iterations, rng, params.rrt_step)
            plans[n] = make_plan(scene, method, cost, rrt.comfort, goalset.goals[raw.goal_index],
                                 raw.goal_index, poses, joints, costs)
        plans.sort(key=lambda p: p.total_cost)
        timings["planning"] = time.perf_counter() - t_plan
        stats = {"iterations": rrt.iterations, "start_nodes": rrt.start.n,
                 "goal_nodes": int(sum(t.n for t in rrt.goal_trees)), "edges_checked": rrt.check.n_edges,
                 "ik_calls": rrt.check.n_ik, "goals": len(goalset.goals), "reached": len(plans),
                 "edge_failures": dict(rrt.check.failures), "unreached": sorted(set(range(len(goalset.goals)))
                                                                               - set(rrt.connections))}
        if not plans:
            status = TIMEOUT if rrt.timed_out else PLANNING_FAILED
            why = "time budget" if rrt.timed_out else "iteration budget"
            return PlanResult(status, f"h-BiRRT reached none of {len(goalset.goals)} goals within the {why}",
                              timings=timings, goalset=goalset, stats=stats)
        msg = f"reached {len(plans)} of {len(goalset.goals)} goals"
        return PlanResult(SUCCESS, msg, plans[0], plans[1:], timings, goalset, stats)
    finally:
        if own:
            comfort.close()


# ----------------------------------------------------------------------------- fixed pose
FIXED_TILT_DEG = {"carrot": 45.0, "celery": 45.0, "cantaloupe": 45.0, "strawberry": 30.0}


def fixed_food_rotation(food_type: str) -> np.ndarray:
    """The fixed final food orientation of the baseline (Section V-A, "Fixed Pose"), per food
    type and independent of the pose on the fork and the size (hard-coded like the paper's,
    after the tilted-angled transfer of the food manipulation taxonomy): the food's long axis
    (food +z; the strawberry's tip) points into the mouth, tilted FIXED_TILT_DEG from the
    mouth axis toward mouth +x, in the mouth's horizontal plane.

    Straight end-on (0 deg) is not used: with the food skewered across the tines, the fork and
    the Panda hand would then lie in the face plane. The roll about the food's own axis is left
    to the sampler (FixedOrientationDistribution): it does not change how a carrot, a celery
    stick or a strawberry looks."""
    tilt = math.radians(FIXED_TILT_DEG.get(food_type, 45.0))
    s, c = math.sin(tilt), math.cos(tilt)
    z = np.array([s, 0.0, -c])
    x = np.array([0.0, 1.0, 0.0])
    return np.column_stack([x, np.cross(z, x), z])


@dataclass
class FixedOrientationDistribution:
    """Goals of the fixed-pose baseline: the fixed food rotation with a free roll about the
    food's long axis, food centre offsets from D_g."""

    rotation: np.ndarray
    base: object

    def sample(self, n: int, rng: np.random.Generator, T_fork_food) -> np.ndarray:
        from bite_transfer_planner.transforms import axis_angle_to_matrix

        offsets = self.base.sample_offsets(n, rng)
        roll = axis_angle_to_matrix(np.array([0.0, 0.0, 1.0]), rng.uniform(-math.pi, math.pi, n))
        return make_transform(self.rotation @ roll, offsets)


def fixed_distribution(scene: Scene) -> FixedOrientationDistribution:
    from bite_transfer_planner.sampling import GoalDistribution

    base = GoalDistribution.from_params(scene.params, scene.food.extents)
    return FixedOrientationDistribution(fixed_food_rotation(scene.food.food_type), base)


__all__ = ["CostModel", "HBiRRT", "MotionChecker", "Tree", "edge_costs", "evaluate_plan", "fixed_food_rotation",
           "interpolate_poses", "plan_bite", "shortcut", "validate_request", "verify_plan"]


def verify_plan(scene: Scene, plan: Plan, resolution: float = 0.005) -> tuple[bool, str]:
    """Independent exact check of a plan (python-fcl, scene.exact_state_check): every waypoint,
    and along every edge at ``resolution`` [m, pose metric] with the food pose interpolated as
    the planner does and the joints interpolated linearly; also the joints are continuous
    (no step above ``max_joint_step``) and reach each waypoint's food pose by FK.
    Returns (ok, reason)."""
    p = scene.params
    for i, (t, q) in enumerate(zip(plan.food_poses, plan.joints)):
        err = np.linalg.norm(scene.food_pose_at(q)[:3, 3] - t[:3, 3])
        if err > 2e-3:
            return False, f"waypoint {i}: joints do not reach the food pose ({err * 1e3:.1f} mm)"
        chk = scene.exact_state_check(t, q)
        if not chk.ok:
            return False, f"waypoint {i}: {chk.reason}"
    for i in range(len(plan.food_poses) - 1):
        ta, tb = plan.food_poses[i], plan.food_poses[i + 1]
        qa, qb = plan.joints[i], plan.joints[i + 1]
        if np.max(np.abs(qb - qa)) > p.max_joint_step + 1e-9:
            return False, f"edge {i}: joint step {np.max(np.abs(qb - qa)):.2f} rad"
        n = max(1, int(math.ceil(pose_distance(ta, tb, p.rotation_weight) / resolution)))
        for s, t in zip(np.arange(1, n) / n, interpolate_poses(ta, tb, np.arange(1, n) / n)):
            chk = scene.exact_state_check(t, qa + s * (qb - qa))
            if not chk.ok:
                return False, f"edge {i} at {s:.2f}: {chk.reason}"
    return True, "ok"
