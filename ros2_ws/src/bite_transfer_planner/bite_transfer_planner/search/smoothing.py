"""Shortcut smoothing of h-BiRRT paths under the method's cost g (Eqs. 5, 14), the joint-space
shortcut and the comfort refinement (our departures, issue 14)."""

from __future__ import annotations

import math
import time

import numpy as np
from bite_transfer_core.transforms import interpolate_poses, rotvec_to_matrix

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
             rng: np.random.Generator, step: float, costs: np.ndarray | None = None, keep: int = 0):
    """Shortcut smoothing: replace a stretch i..j by a straight, re-checked sub-path when it is
    valid and not more expensive under the method's g. Never raises the cost, never breaks a
    constraint (every new edge passes MotionChecker.edge; with the cost model's ``range_limit`` [rad]
    no joint's range over the path grows past it). ``costs``: the path's edge costs when known (computed if
    None). The last ``keep`` edges (a straight final approach) stay as they are. Returns (poses, joints, edge
    costs)."""
    poses, joints = list(poses), list(joints)
    costs = list(edge_costs(cost, comfort, np.array(poses), np.array(joints)) if costs is None else costs)
    for _ in range(iterations):
        if len(poses) - keep < 3:
            break
        i = int(rng.integers(0, len(poses) - keep - 2))
        j = int(rng.integers(i + 2, len(poses) - keep))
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
                   rng: np.random.Generator, tolerance: float, keep: int = 0):
    """Joint-space smoothing (our departure, for a calmer arm; issue 14): replace a stretch i..j by the
    straight joint-space motion q_i -> q_j when every new edge passes MotionChecker.edge (the food,
    fork and hand along the straight pose interpolation between the new waypoints, the links along
    the joints, the joint step), its joint travel sum |dq| is lower, and the whole path's cost under
    the method's g stays at most (1 + ``tolerance``) times what it was on entry.  The stretch's ends
    keep their poses and joints (the goal among them), so the plan's goal comfort and efficiency
    never change.  The whole path is tried first (on the evaluate trials it never passed: the hand
    sweeps behind the face plane part way), then ``iterations`` random stretches; the last ``keep`` edges
    stay as they are.  Returns (poses, joints, edge costs)."""
    poses, joints, costs = list(poses), list(joints), list(costs)
    p = scene.params
    budget = (1.0 + tolerance) * float(sum(costs))
    pairs = [(0, len(poses) - 1 - keep)] + [None] * iterations
    for pair in pairs:
        if len(poses) - keep < 3:
            break
        if pair is None:
            i = int(rng.integers(0, len(poses) - keep - 2))
            j = int(rng.integers(i + 2, len(poses) - keep))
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



def subdivide(check: MotionChecker, cost: CostModel, poses, joints, step: float):
    """The path with every edge longer than ``step`` (the pose metric) split into equal pieces, each new
    waypoint on the straight pose interpolation with its joints by MotionChecker.edge; an edge whose
    pieces do not all pass stays whole.  Returns (poses, joints) as lists."""
    out_t, out_q = [poses[0]], [joints[0]]
    for k in range(len(poses) - 1):
        n = max(1, int(math.ceil(cost.distance(poses[k], poses[k + 1]) / step - 1e-9)))
        if n > 1:
            mids = list(interpolate_poses(poses[k], poses[k + 1], np.arange(1, n) / n))
            t_prev, q_prev, qs = poses[k], joints[k], []
            for t in mids:
                ok, q = check.edge(t_prev, q_prev, t)
                if not ok:
                    break
                qs.append(q)
                t_prev, q_prev = t, q
            if len(qs) == len(mids) and check.edge(t_prev, q_prev, poses[k + 1], joints[k + 1])[0]:
                out_t.extend(mids)
                out_q.extend(qs)
        out_t.append(poses[k + 1])
        out_q.append(joints[k + 1])
    return out_t, out_q


def _joint_steps(joints) -> list[float]:
    """sum |dq| [rad] of each edge of a path's joints (L, 7)."""
    return np.abs(np.diff(np.asarray(joints, float), axis=0)).sum(axis=1).tolist()


def comfort_refine(check: MotionChecker, cost: CostModel, comfort, poses, joints, rng: np.random.Generator,
                   iterations: int, gain: float, step: float, rotation: float, translation: float, window: int,
                   budget: float = math.inf, deadline: float = math.inf, keep: int = 0,
                   joint_growth: float = math.inf):
    """Comfort refinement (our departure, issue 14 item 2; ``refine_iterations`` 0 = the paper): a local search
    that moves a smoothed path's inner waypoints to lower its cost g with the edge comfort weighed ``gain``
    times gamma_C, sum d (1 + gain gamma_C J_C(mid)) (+ the joint term).  The path is first split into edges of
    at most ``step`` (the pose metric; the path as given when that split costs more than ``budget``, turns a
    joint past ``range_limit`` or moves the joints more than ``joint_growth`` allows); each iteration draws an
    inner waypoint and a stretch of up to ``window`` waypoints on either side, turns their food poses by one
    random rotation (normal, sd ``rotation`` [rad]) and moves them by one random offset (sd ``translation`` [m],
    in the mouth frame), both tapering off toward the stretch's ends, and re-solves their joints along the path
    by IK within the joint step (MotionChecker.solve).  The move is kept when no joint's range over the path
    grows past the cost model's ``range_limit``, the path's joint travel sum |dq| stays within (1 +
    ``joint_growth``) of the given path's, the stretch's cost falls, the path's g under ``cost`` itself (gain 1)
    stays at most ``budget`` (the caller's: the plan stays the cheapest), and then every edge of the stretch
    passes the whole edge check (MotionChecker.edge: the rigid bodies' projection check and the links' C1
    check; done last, for the moves that pay only: the same moves are kept as when each edge is checked first,
    in less time).  The start and the goal never move (the goal comfort and efficiency stay what they were);
    stops at ``deadline`` (perf_counter), and the last ``keep`` edges (a straight final approach) stay as they
    are.  Why: the search and the shortcut keep a path near the first one found, and with the paper's weights
    the comfort part of g is about a third of it, so ce's links sweep past the face more than distance only's
    (J_C along the motion 0.0440 against 0.0427 on 500 evaluate trials).  Measured: docs/results/README.md.
    Returns (poses, joints) as arrays; their edge costs under ``cost`` are the caller's."""
    given = list(poses), list(joints)
    cut = len(given[0]) - keep
    poses, joints = subdivide(check, cost, given[0][:cut], given[1][:cut], step)
    poses, joints = poses + given[0][cut:], joints + given[1][cut:]

    def both(t_a, q_a, t_b, q_b) -> tuple[float, float]:  # (g under cost, g with the gain): one ray cast
        d, j, extra = cost.edge_terms(comfort, t_a, q_a, t_b, q_b)
        return d * (1.0 + cost.gamma_c * j) + extra, d * (1.0 + gain * cost.gamma_c * j) + extra

    pairs = [both(poses[m], joints[m], poses[m + 1], joints[m + 1]) for m in range(len(poses) - 1)]
    plain, costs = [c for c, _ in pairs], [c for _, c in pairs]
    total = float(sum(plain))
    travel_cap = float(sum(_joint_steps(given[1]))) * (1.0 + joint_growth)  # [rad] the refined path's at most
    if (total > budget or (cost.range_limit and not range_ok(joints, cost.range_limit))
            or float(sum(_joint_steps(joints))) > travel_cap):
        # (the split path's midpoints cost more than the budget allows, or its new waypoints' IK turns a joint
        # past range_limit or moves the joints more than joint_growth allows: the path as given)
        poses, joints = given
        pairs = [both(poses[m], joints[m], poses[m + 1], joints[m + 1]) for m in range(len(poses) - 1)]
        plain, costs = [c for c, _ in pairs], [c for _, c in pairs]
        total = float(sum(plain))
    n = len(poses)
    steps = _joint_steps(joints)  # [rad] sum |dq| of each edge
    travel = float(sum(steps))
    for _ in range(iterations):
        if n - keep < 3 or time.perf_counter() > deadline:
            break
        i = int(rng.integers(1, n - keep - 1))
        w = int(rng.integers(0, window + 1))
        lo, hi = max(1, i - w), min(n - keep - 2, i + w)
        turn, shift = rng.normal(0.0, rotation, 3), rng.normal(0.0, translation, 3)
        new_t, new_q = [], []
        for k in range(lo, hi + 1):
            f = 1.0 - abs(k - i) / (w + 1)
            t = np.array(poses[k], float)
            t[:3, :3] = rotvec_to_matrix(turn * f) @ t[:3, :3]
            t[:3, 3] = t[:3, 3] + shift * f
            q = check.solve(new_q[-1] if new_q else joints[lo - 1], t)  # (IK and the joint step only, first)
            if q is None:
                break
            new_t.append(t)
            new_q.append(q)
        if len(new_t) < hi - lo + 1 or not check.step_ok(new_q[-1], joints[hi + 1]):
            continue
        if cost.range_limit and not range_ok(joints[:lo] + new_q + joints[hi + 1:], cost.range_limit):
            continue
        ct, cq = [poses[lo - 1]] + new_t + [poses[hi + 1]], [joints[lo - 1]] + new_q + [joints[hi + 1]]
        moved = _joint_steps(cq)
        if travel - sum(steps[lo - 1:hi + 1]) + sum(moved) > travel_cap:
            continue
        cand = [both(ct[m], cq[m], ct[m + 1], cq[m + 1]) for m in range(len(ct) - 1)]
        after = total - sum(plain[lo - 1:hi + 1]) + sum(c for c, _ in cand)
        if not (sum(c for _, c in cand) < sum(costs[lo - 1:hi + 1]) and after <= budget):
            continue
        # a move that pays: only now the whole edge check (the rigid bodies' projection check, the links' C1 check)
        if not all(check.edge(ct[m], cq[m], ct[m + 1], cq[m + 1])[0] for m in range(len(ct) - 1)):
            continue
        poses[lo:hi + 1], joints[lo:hi + 1] = new_t, new_q
        plain[lo - 1:hi + 1], costs[lo - 1:hi + 1] = [c for c, _ in cand], [c for _, c in cand]
        steps[lo - 1:hi + 1] = moved
        travel = float(sum(steps))
        total = after
    return np.array(poses), np.array(joints)
