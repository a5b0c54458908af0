"""The comfort of the motion a plan makes, not only of its waypoints (issue 14, item 1).

``path_comfort(plan, comfort)`` densifies the plan (the food pose interpolated in SE(3) and the
joints linearly between waypoints, as the planner's edges are; every ``FORK_STEP`` of fork_tip
travel and every ``JOINT_STEP`` of the largest joint change, whichever needs more samples) and
evaluates J_C (Eq. 13: the ray grid against the food, the fork and every link of the robot) at
every sample.  It returns:

  comfort_length: the mean of J_C over the fork_tip's path length (trapezoids in arc length);
  comfort_time:   the mean of J_C over the plan's time (its bounded-velocity timing);
  comfort_exposure: J_C integrated over the fork_tip's path length [m], not divided by it: a longer motion
                  near the face counts more (a mean can fall by adding travel where J_C is low);
  comfort_samples: how many poses were evaluated.

A plan that does not move (one waypoint) has both means equal to J_C at that pose.  The
waypoint mean (``comfort_path`` of the evaluate records) weighs each waypoint alike, however far
apart they are; the Eq. 14 edge cost the planner optimises looks at one midpoint per edge.
No rclpy.  Units: m, rad, s.
"""

from __future__ import annotations

import math

import numpy as np
from bite_transfer_core.transforms import interpolate_poses

FORK_STEP = 0.01    # [m] at most this much fork_tip travel between two evaluated poses
JOINT_STEP = 0.05   # [rad] at most this much change of any joint between two evaluated poses


def densify(plan, fork_step: float = FORK_STEP, joint_step: float = JOINT_STEP):
    """(food poses (S, 4, 4) in the mouth frame, joints (S, 7), fork_tip positions (S, 3) in the
    base frame, times (S,)) along ``plan``, the waypoints included."""
    if not (fork_step > 0 and joint_step > 0):
        raise ValueError(f"fork_step/joint_step: must be positive, got {fork_step}, {joint_step}")
    food = np.asarray(plan.food_poses, float)
    q = np.asarray(plan.joints, float)
    fork = np.asarray(plan.fork_poses, float)
    times = np.asarray(plan.times, float)
    out_t, out_q, out_p, out_s = [food[:1]], [q[:1]], [fork[:1, :3, 3]], [times[:1]]
    for i in range(len(q) - 1):
        travel = float(np.linalg.norm(fork[i + 1, :3, 3] - fork[i, :3, 3]))
        turn = float(np.abs(q[i + 1] - q[i]).max())
        n = max(1, math.ceil(travel / fork_step - 1e-9), math.ceil(turn / joint_step - 1e-9))
        s = np.arange(1, n + 1) / n
        out_t.append(interpolate_poses(food[i], food[i + 1], s))
        out_q.append(q[i] + s[:, None] * (q[i + 1] - q[i]))
        # the fork_tip between waypoints: the same SE(3) interpolation, in the base frame
        out_p.append(interpolate_poses(fork[i], fork[i + 1], s)[:, :3, 3])
        out_s.append(times[i] + s * (times[i + 1] - times[i]))
    return np.concatenate(out_t), np.concatenate(out_q), np.concatenate(out_p), np.concatenate(out_s)


def _weighted_mean(values: np.ndarray, x: np.ndarray) -> float | None:
    """The trapezoid mean of values over the coordinate x (None when x does not advance)."""
    dx = np.diff(x)
    total = float(dx.sum())
    if not total > 0:
        return None
    return float(np.sum(0.5 * (values[1:] + values[:-1]) * dx) / total)


def samples(plan, comfort, fork_step: float = FORK_STEP, joint_step: float = JOINT_STEP):
    """(J_C (S,), fork_tip positions (S, 3) in the base frame, times (S,)) at the poses of :func:`densify`;
    ``comfort`` a ComfortCache of the plan's scene."""
    poses, joints, fork, times = densify(plan, fork_step, joint_step)
    return np.array([comfort.cost(t, qq) for t, qq in zip(poses, joints)]), fork, times


def path_comfort(plan, comfort, fork_step: float = FORK_STEP, joint_step: float = JOINT_STEP) -> dict:
    """The dict of the module docstring; ``comfort`` a ComfortCache of the plan's scene."""
    j, fork, times = samples(plan, comfort, fork_step, joint_step)
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(fork, axis=0), axis=1))])
    length = _weighted_mean(j, arc)
    timed = _weighted_mean(j, times)
    exposure = 0.0 if length is None else length * float(arc[-1])
    return {"comfort_length": float(j[0]) if length is None else length, "comfort_exposure": exposure,
            "comfort_time": float(j[0]) if timed is None else timed,
            "comfort_samples": int(len(j))}
