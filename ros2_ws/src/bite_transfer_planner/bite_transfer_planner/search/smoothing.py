"""Shortcut smoothing of h-BiRRT paths under the method's cost g (Eqs. 5, 14)."""

from __future__ import annotations

import math

import numpy as np
from bite_transfer_core.transforms import interpolate_poses

from bite_transfer_planner.costs.comfort import ComfortCache
from bite_transfer_planner.costs.model import CostModel
from bite_transfer_planner.search.motion import MotionChecker, range_ok


def edge_costs(cost: CostModel, comfort: ComfortCache | None, poses: np.ndarray, joints: np.ndarray,
               known: np.ndarray | None = None) -> np.ndarray:
    """Per-edge g (L-1,) (Eq. 5 / Eq. 14) for waypoints (L, 4, 4) and joints (L, 7); ``known``
    (L-1,): costs already computed (the search's), NaN where an edge is still to be costed."""
    if known is None:
        known = np.full(len(poses) - 1, np.nan)
    return np.array([cost.edge(comfort, poses[i], joints[i], poses[i + 1], joints[i + 1])
                     if np.isnan(known[i]) else float(known[i]) for i in range(len(poses) - 1)])


def shortcut(check: MotionChecker, cost: CostModel, comfort, poses, joints, iterations: int,
             rng: np.random.Generator, step: float, costs: np.ndarray | None = None):
    """Shortcut smoothing: replace a stretch i..j by a straight, re-checked sub-path when it is
    valid and not more expensive under the method's g. Never raises the cost, never breaks a
    constraint (every new edge passes MotionChecker.edge; with the cost model's ``range_limit`` [rad]
    no joint's range over the path grows past it). ``costs``: the path's edge costs when known (computed if
    None). Returns (poses, joints, edge costs)."""
    poses, joints = list(poses), list(joints)
    costs = list(edge_costs(cost, comfort, np.array(poses), np.array(joints)) if costs is None else costs)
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
        if cost.range_limit and not range_ok(joints[:i] + cand_q + joints[j:], cost.range_limit):
            continue
        cand_c = list(edge_costs(cost, comfort, np.array(cand_t), np.array(cand_q)))
        if sum(cand_c) <= sum(costs[i:j]):
            poses[i:j + 1] = cand_t
            joints[i:j + 1] = cand_q
            costs[i:j] = cand_c
    return np.array(poses), np.array(joints), np.array(costs)


def joint_line(scene, q_a: np.ndarray, q_b: np.ndarray, step: float, joint_step: float, distance):
    """The straight joint-space motion q_a -> q_b as waypoints: joints (n + 1, 7) and food poses
    (n + 1, 4, 4) (forward kinematics), n so that no joint moves more than ``joint_step`` [rad] and no
    pose more than ``step`` (by ``distance(t_a, t_b)``, the cost model's pose metric) between two
    waypoints (the second by a first pass at the joint step, refined once)."""
    q_a, q_b = np.asarray(q_a, float), np.asarray(q_b, float)
    n = max(1, int(math.ceil(np.max(np.abs(q_b - q_a)) / joint_step)))
    for _ in range(2):
        s = np.linspace(0.0, 1.0, n + 1)
        qs = q_a + s[:, None] * (q_b - q_a)
        poses = np.array([scene.food_pose_at(q) for q in qs])
        longest = max(distance(poses[k], poses[k + 1]) for k in range(n))
        if longest <= step:
            break
        n = int(math.ceil(n * longest / step))
    return qs, poses


def joint_shortcut(scene, check: MotionChecker, cost: CostModel, comfort, poses, joints, costs, iterations: int,
                   rng: np.random.Generator, tolerance: float):
    """Joint-space smoothing (our departure, for a calmer arm; issue 14): replace a stretch i..j by the
    straight joint-space motion q_i -> q_j when every new edge passes MotionChecker.edge (the food,
    fork and hand along the straight pose interpolation between the new waypoints, the links along
    the joints, the joint step), its joint travel sum |dq| is lower, and the whole path's cost under
    the method's g stays at most (1 + ``tolerance``) times what it was on entry.  The stretch's ends
    keep their poses and joints (the goal among them), so the plan's goal comfort and efficiency
    never change.  The whole path is tried first (on the evaluate trials it never passed: the hand
    sweeps behind the face plane part way), then ``iterations`` random stretches.  Returns (poses,
    joints, edge costs)."""
    poses, joints, costs = list(poses), list(joints), list(costs)
    p = scene.params
    budget = (1.0 + tolerance) * float(sum(costs))
    pairs = [(0, len(poses) - 1)] + [None] * iterations
    for pair in pairs:
        if len(poses) < 3:
            break
        if pair is None:
            i = int(rng.integers(0, len(poses) - 2))
            j = int(rng.integers(i + 2, len(poses)))
        else:
            i, j = pair
        travel = float(np.abs(np.diff(np.array(joints[i:j + 1]), axis=0)).sum())
        direct = float(np.abs(np.asarray(joints[j]) - np.asarray(joints[i])).sum())
        if direct >= travel - 1e-3:
            continue  # already about straight in joint space
        qs, ts = joint_line(scene, joints[i], joints[j], p.rrt_step, min(p.max_joint_step, p.link_check_step * 2),
                            cost.distance)
        ts[0], ts[-1] = poses[i], poses[j]  # (the same poses within the IK's tolerance)
        if not all(check.edge(ts[k], qs[k], ts[k + 1], qs[k + 1])[0] for k in range(len(ts) - 1)):
            continue
        cand_c = list(edge_costs(cost, comfort, ts, qs))
        if sum(costs) - sum(costs[i:j]) + sum(cand_c) <= budget:
            poses[i:j + 1] = list(ts)
            joints[i:j + 1] = list(qs)
            costs[i:j] = cand_c
    return np.array(poses), np.array(joints), np.array(costs)

