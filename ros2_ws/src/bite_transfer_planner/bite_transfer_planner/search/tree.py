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
deterministic for a seed.  With ``rrt_goal_bound`` (our departure, on by default) an open goal
tree is dropped once its lower bound d(p_0, p_G) + goal terms is above the cheapest raw path's
total (an edge costs at least its d): it could not be chosen over that path.  With ``approach_distance``
(our departure, 0 by default; the weighted methods) each goal tree starts as the straight motion from its
goal out along the mouth axis and grows from that motion's outer end (the staging pose) only.
"""

from __future__ import annotations

import math
import time

import numpy as np
from bite_transfer_core.transforms import (
    interpolate_pose,
    matrix_to_quat,
    quat_angle,
    quat_slerp,
    quat_to_matrix,
)

from bite_transfer_planner.costs.comfort import ComfortCache
from bite_transfer_planner.costs.model import CostModel
from bite_transfer_planner.goals.representatives import Goal
from bite_transfer_planner.scene import Scene
from bite_transfer_planner.search.motion import MotionChecker, range_ok
from bite_transfer_planner.search.smoothing import edge_costs


class Tree:
    """Nodes: T (N, 4, 4) food poses, q (N, 7), parent (N,), g (N,) cost so far, c (N,) the
    cost of the edge from the parent (0 at the root)."""

    def __init__(self, t_root: np.ndarray, q_root: np.ndarray, cap: int = 512):
        self.T = np.zeros((cap, 4, 4))
        self.pos = np.zeros((cap, 3))
        self.quat = np.zeros((cap, 4))
        self.q = np.zeros((cap, 7))
        self.parent = np.full(cap, -1, dtype=int)
        self.g = np.zeros(cap)
        self.c = np.zeros(cap)
        self.n = 0
        self.add(t_root, q_root, -1, 0.0)

    def add(self, t, q, parent: int, g: float, c: float = 0.0) -> int:
        if self.n == len(self.g):
            for name in ("T", "pos", "quat", "q", "parent", "g", "c"):
                arr = getattr(self, name)
                setattr(self, name, np.concatenate([arr, np.zeros_like(arr)]))
        i = self.n
        self.T[i], self.q[i], self.parent[i], self.g[i], self.c[i] = t, q, parent, g, c
        self.pos[i] = t[:3, 3]
        self.quat[i] = matrix_to_quat(t[:3, :3])
        self.n += 1
        return i

    def distances(self, t: np.ndarray, w: float) -> np.ndarray:
        """Pose-metric distance (N,) of every node to pose t (4, 4)."""
        return self.distances_of(self.pos[:self.n], self.quat[:self.n], t, w)

    @staticmethod
    def distances_of(pos: np.ndarray, quat: np.ndarray, t: np.ndarray, w: float) -> np.ndarray:
        """Pose-metric distance (N,) of nodes (positions (N, 3), quaternions (N, 4)) to pose t (4, 4)."""
        dp = np.linalg.norm(pos - t[:3, 3], axis=1)
        return dp + w * quat_angle(quat, matrix_to_quat(t[:3, :3]))

    def path_to_root(self, i: int) -> list[int]:
        out = []
        while i >= 0:
            out.append(i)
            i = int(self.parent[i])
        return out



class HBiRRT:
    """Algorithm 2 for one scene, start and goal set."""

    def __init__(self, scene: Scene, goals: list[Goal], t_start, q_start, cost: CostModel,
                 comfort: ComfortCache | None, rng: np.random.Generator, deadline: float,
                 bound: float = math.inf):
        self.scene = scene
        self.bound = float(bound)  # goals whose lower bound is above this are not searched (a plan to beat)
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
        # approach[k]: the edges of goal tree k's straight final approach (approach_distance, our departure;
        # 0 = none, the paper): its nodes 0..approach[k] - 1 never grow, the staging pose approach[k] does
        self.approach = [self._add_approach(t) if cost.weighted and self.params.approach_distance > 0 else 0
                         for t in self.goal_trees]
        # each goal's lower bound on its path's total: d(p_0, p_G) + goal terms (+ the joint term's
        # straight-line part with joint_travel_weight: sum |dq| >= |q_G - q_0|_1)
        self.goal_cost = np.array([cost.distance(t_start, g.T_mouth_food) + cost.goal_terms(g)
                                   + cost.joint_bound(q_start, g.q) for g in goals])
        self.connections: dict[int, tuple[int, int]] = {}
        self.abandoned: list[int] = []
        self.iterations = 0
        self.timed_out = False
        self.first_connection: float | None = None  # [perf_counter s] when the first goal tree connected
        self.raw_costs: dict[int, np.ndarray] = {}  # per connected goal: the method's cost of each path edge
        self.best_total = math.inf  # the cheapest raw path's total (edges + goal terms)
        self.bounded: list[int] = []  # goal trees dropped by the bound (rrt_goal_bound)
        self.too_far: list[int] = []  # goals beyond joint_range_limit from the start joints (not searched)
        self.range_refused = 0  # connections refused by joint_range_limit
        self._h: dict[tuple[int, int], np.ndarray] = {}  # _heuristic's values per (tree, goal)
        self._q_start = matrix_to_quat(self.t_start[:3, :3])
        self._q_goals = [matrix_to_quat(g.T_mouth_food[:3, :3]) for g in goals]
        pts = np.array([t_start[:3, 3]] + [g.T_mouth_food[:3, 3] for g in goals])
        m = self.params.rrt_sample_margin
        self.box = (pts.min(axis=0) - m, pts.max(axis=0) + m)

    def _add_approach(self, tree: Tree) -> int:
        """Grow ``tree`` (only its root, the goal) by the straight motion out of the mouth along its axis
        (+z of the mouth frame, the food's orientation kept) by approach_distance in equal edges of at most
        approach_step, each by MotionChecker.edge; the number of edges, or 0 (and the tree as it was) when
        one of them fails."""
        p = self.params
        n = max(1, int(math.ceil(p.approach_distance / p.approach_step - 1e-9)))
        for m in range(1, n + 1):
            t = tree.T[0].copy()
            t[2, 3] += p.approach_distance * m / n
            ok, q = self.check.edge(tree.T[m - 1], tree.q[m - 1], t)
            if not ok:
                tree.n = 1
                return 0
            c = self.cost.distance(tree.T[m - 1], t)
            tree.add(t, q, m - 1, tree.g[m - 1] + c, c)
        return n

    def _locked(self, tree: Tree, k: int) -> int:
        """How many of ``tree``'s first nodes never grow: goal tree k's approach but its staging pose."""
        return 0 if tree is self.start else self.approach[k]

    # --- sampling ------------------------------------------------------------------------
    def random_pose(self, k: int) -> np.ndarray:
        """A random food pose: uniform in the start-goals box; rotation between the start's and
        goal k's, perturbed by up to 0.3 rad."""
        pos = self.rng.uniform(*self.box)
        quat = quat_slerp(self._q_start, self._q_goals[k], self.rng.uniform())
        axis = self.rng.normal(size=3)
        ang = self.rng.uniform(0.0, 0.3)
        half = 0.5 * ang
        ax, ay, az = axis.tolist()
        k_sin = math.sin(half) / math.sqrt(ax * ax + ay * ay + az * az)
        # the perturbation composed with the slerped rotation as quaternions (dq * quat), one matrix
        x1, y1, z1, w1 = ax * k_sin, ay * k_sin, az * k_sin, math.cos(half)
        x2, y2, z2, w2 = quat.tolist()
        q = np.array([w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2, w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                      w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2, w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2])
        t = np.eye(4)
        t[:3, :3] = quat_to_matrix(q)
        t[:3, 3] = pos
        return t

    def _choice(self, weights: np.ndarray) -> int:
        """``rng.choice(len(weights), p=weights / weights.sum())`` without its checks of p: the
        same draw from the same stream (numpy's Generator.choice: the cdf, one random(), a
        right-sided search)."""
        cdf = weights.cumsum()
        cdf /= cdf[-1]
        return int(cdf.searchsorted(self.rng.random(), side="right"))

    def pick_goal_tree(self, open_goals: list[int]) -> int:
        c = self.goal_cost[open_goals]
        lo = c.min()
        tau = 0.5 * (c.max() - lo) + 1e-6
        return open_goals[self._choice(np.exp(-(c - lo) / tau))]

    # --- growth --------------------------------------------------------------------------
    def _heuristic(self, tree: Tree, k: int) -> np.ndarray:
        """h (N,) of every node of ``tree`` toward its target (start tree -> goal k, goal tree -> p_0).
        A node's h never changes: it is computed for the nodes added since the last call only."""
        key = (id(tree), k if tree is self.start else -1)
        h = self._h.get(key)
        if h is None or len(h) < tree.n:
            w = self.cost.rotation_weight
            done = 0 if h is None else len(h)
            part = Tree.distances_of(tree.pos[done:tree.n], tree.quat[done:tree.n],
                                     self.goals[k].T_mouth_food if tree is self.start else self.t_start, w)
            if tree is self.start:
                part = part + self.cost.goal_terms(self.goals[k]) + self.cost.joint_bound(tree.q[done:tree.n],
                                                                                          self.goals[k].q)
            h = part if h is None else np.concatenate([h, part])
            self._h[key] = h
        return h

    def _select(self, tree: Tree, k: int, target: np.ndarray) -> int:
        """Among the k nearest nodes to target, pick by the quality m_q (Eq. 16)."""
        d = tree.distances(target, self.cost.rotation_weight)
        lock = self._locked(tree, k)
        d[:lock] = np.inf
        kn = min(self.params.rrt_knn, tree.n - lock)
        near = np.argpartition(d, kn - 1)[:kn] if tree.n - lock > kn else np.arange(lock, tree.n)
        c = tree.g[:tree.n] + self._heuristic(tree, k)
        c_star, c_max = c[0], c.max()
        if c_max - c_star <= 1e-12:
            return int(near[np.argmin(d[near])])
        mq = np.clip(1.0 - (c[near] - c_star) / (c_max - c_star), self.params.rrt_quality_floor, 1.0)
        return int(near[self._choice(mq)])

    def _steer(self, t_from: np.ndarray, t_to: np.ndarray) -> tuple[np.ndarray, bool]:
        d = self.cost.distance(t_from, t_to)
        if d <= self.params.rrt_step:
            return t_to, True
        return interpolate_pose(t_from, t_to, self.params.rrt_step / d), False

    def _add_edge(self, tree: Tree, i: int, t_new, q_new=None) -> int | None:
        ok, q = self.check.edge(tree.T[i], tree.q[i], t_new, q_new)
        if not ok:
            return None
        if tree is self.start:
            c = self.cost.edge(self.comfort, tree.T[i], tree.q[i], t_new, q)
        else:
            c = self.cost.distance(tree.T[i], t_new)
        return tree.add(t_new, q, i, tree.g[i] + c, c)

    def extend(self, tree: Tree, k: int, target: np.ndarray) -> int | None:
        i = self._select(tree, k, target)
        t_new, _ = self._steer(tree.T[i], target)
        return self._add_edge(tree, i, t_new)

    def connect(self, tree: Tree, t_target: np.ndarray, q_target: np.ndarray, lock: int = 0) -> int | None:
        """Greedy RRT-Connect: grow ``tree`` toward t_target from its nearest node but the first ``lock``;
        the index of the node from which the final edge onto the target (with its joints q_target) is
        valid, or None."""
        w = self.cost.rotation_weight
        d = tree.distances(t_target, w)
        d[:lock] = np.inf
        i = int(np.argmin(d))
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
        if self.cost.range_limit:
            self.too_far = [k for k in open_goals if not self.range_ok(np.array([self.start.q[0], self.goals[k].q]))]
            open_goals = [k for k in open_goals if k not in self.too_far]
        if math.isfinite(self.bound):  # only goals that could give a path cheaper than the bound
            self.bounded += [k for k in open_goals if self.goal_cost[k] > self.bound]
            open_goals = [k for k in open_goals if self.goal_cost[k] <= self.bound]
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
            target = self.random_pose(k) if self.rng.uniform() > 0.1 else tb.T[self._locked(tb, k)]
            a = self.extend(ta, k, target)
            if a is None:
                continue
            b = self.connect(tb, ta.T[a], ta.q[a], self._locked(tb, k))
            if b is None:
                continue
            self.connections[k] = (a, b) if ta is self.start else (b, a)
            poses, joints = self.path(k)
            if not self.range_ok(joints):
                del self.connections[k]  # a joint would sweep too wide: keep searching this goal
                self.range_refused += 1
                continue
            if self.first_connection is None:
                self.first_connection = time.perf_counter()
            open_goals.remove(k)
            # the joining edge and the goal tree's (costed by distance while searching) costed now
            self.raw_costs[k] = edge_costs(self.cost, self.comfort, poses, joints, self.path_costs(k))
            self.best_total = min(self.best_total, float(self.raw_costs[k].sum()) + self.cost.goal_terms(self.goals[k]))
            if self.params.rrt_goal_bound:  # (the bound only tightens here: the goals' lower bounds are fixed)
                self.bounded += [j for j in open_goals if self.goal_cost[j] > self.best_total]  # cannot beat it
                open_goals = [j for j in open_goals if self.goal_cost[j] <= self.best_total]

    def range_ok(self, joints: np.ndarray) -> bool:
        """True when no joint's range over ``joints`` (L, 7) exceeds the method's joint_range_limit (0: none)."""
        return range_ok(joints, self.cost.range_limit)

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

    def path_costs(self, k: int) -> np.ndarray:
        """The method's cost (L-1,) of each edge of ``path(k)`` known from the search: the start
        tree's edges (costed as they were added, in the path's direction); NaN for the edge that
        joins the trees and the goal tree's (costed by distance only while searching)."""
        s_path = self.start.path_to_root(self.connections[k][0])[::-1]
        g_len = len(self.goal_trees[k].path_to_root(self.connections[k][1]))
        out = np.full(len(s_path) + g_len - 1, np.nan)
        out[:len(s_path) - 1] = self.start.c[s_path[1:]]
        return out
