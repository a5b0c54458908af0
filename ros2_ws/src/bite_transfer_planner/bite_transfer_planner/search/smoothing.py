"""Shortcut smoothing of h-BiRRT paths under the method's cost g (Eqs. 5, 14)."""

from __future__ import annotations

import math

import numpy as np
from bite_transfer_core.transforms import interpolate_poses

from bite_transfer_planner.costs.comfort import ComfortCache
from bite_transfer_planner.costs.model import CostModel
from bite_transfer_planner.search.motion import MotionChecker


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
    constraint (every new edge passes MotionChecker.edge). ``costs``: the path's edge costs when
    known (computed if None). Returns (poses, joints, edge costs)."""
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
        cand_c = list(edge_costs(cost, comfort, np.array(cand_t), np.array(cand_q)))
        if sum(cand_c) <= sum(costs[i:j]):
            poses[i:j + 1] = cand_t
            joints[i:j + 1] = cand_q
            costs[i:j] = cand_c
    return np.array(poses), np.array(joints), np.array(costs)
