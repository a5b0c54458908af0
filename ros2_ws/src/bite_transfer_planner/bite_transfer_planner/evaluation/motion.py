"""How much the arm moves for a plan (issue 14, "a calmer arm"): joint travel, the largest
single-joint excursion and the peak speed of the robot's surface near the face.

``plan_motion(scene, plan)`` -> dict of floats:
  joint_travel [rad]: sum over the path and the 7 joints of |dq|;
  max_joint_excursion [rad]: the largest range (max - min) of one joint along the path;
  fork_path [m]: length of the fork_tip's path (straight between the waypoints);
  peak_link_speed_near_face [m/s]: the fastest of the robot's surface points (each link's mesh,
  ``POINTS_PER_LINK`` of its vertices, fork and hand included) while within ``FACE_RADIUS`` of the
  mouth centre, along the plan's timing (``plan.times``; joints linear between the waypoints, as
  the follower interpolates them), sampled every ``DT``; 0 when no point comes that near.

No rclpy.  Units: m, rad, s.
"""

from __future__ import annotations

import numpy as np
from bite_transfer_core.geometry.robot import LINK_NAMES

FACE_RADIUS = 0.15   # [m] "near the face": within this of the mouth centre
POINTS_PER_LINK = 24  # surface points per link mesh (farthest-point subset of its vertices)
DT = 0.02            # [s] sampling step of the timed path


def _farthest(v: np.ndarray, k: int) -> np.ndarray:
    """k of the points v (N, 3), greedily farthest from each other (deterministic: starts at v[0])."""
    if len(v) <= k:
        return v
    idx = [0]
    d = np.linalg.norm(v - v[0], axis=1)
    for _ in range(k - 1):
        idx.append(int(np.argmax(d)))
        d = np.minimum(d, np.linalg.norm(v - v[idx[-1]], axis=1))
    return v[idx]


class MotionMeter:
    """Holds the link surface points of a scene's robot; ``measure(plan)`` gives the dict above."""

    def __init__(self, scene):
        self.scene = scene
        meshes = scene._link_tris()
        self.points = [_farthest(np.asarray(meshes[name][0], float), POINTS_PER_LINK) for name in LINK_NAMES]
        fork = np.asarray(scene.fork_tri[0], float)
        self.fork_points = _farthest(fork, POINTS_PER_LINK)

    def _surface(self, q: np.ndarray) -> np.ndarray:
        """(P, 3) [m, base] the robot's surface points at joints q."""
        links = self.scene.robot.fk_links_array(q)
        out = [pts @ t[:3, :3].T + t[:3, 3] for pts, t in zip(self.points, links)]
        t_fork = self.scene.robot.fk(q)
        out.append(self.fork_points @ t_fork[:3, :3].T + t_fork[:3, 3])
        return np.concatenate(out)

    def measure(self, plan) -> dict:
        q = np.asarray(plan.joints, float)
        times = np.asarray(plan.times, float)
        dq = np.abs(np.diff(q, axis=0))
        fork = np.asarray(plan.fork_poses, float)[:, :3, 3]
        out = {"joint_travel": float(dq.sum()),
               "max_joint_excursion": float((q.max(axis=0) - q.min(axis=0)).max()),
               "fork_path": float(np.linalg.norm(np.diff(fork, axis=0), axis=1).sum())}
        mouth = self.scene.T_base_mouth[:3, 3]
        if len(q) < 2 or times[-1] <= times[0]:
            out["peak_link_speed_near_face"] = 0.0
            return out
        ts = np.arange(times[0], times[-1] + 0.5 * DT, DT)
        qs = np.stack([np.interp(ts, times, q[:, j]) for j in range(q.shape[1])], axis=1)
        prev = self._surface(qs[0])
        peak = 0.0
        for k in range(1, len(ts)):
            cur = self._surface(qs[k])
            near = (np.linalg.norm(cur - mouth, axis=1) < FACE_RADIUS) | (np.linalg.norm(prev - mouth, axis=1)
                                                                            < FACE_RADIUS)
            if near.any():
                speed = np.linalg.norm(cur[near] - prev[near], axis=1) / (ts[k] - ts[k - 1])
                peak = max(peak, float(speed.max()))
            prev = cur
        out["peak_link_speed_near_face"] = peak
        return out


def plan_motion(scene, plan) -> dict:
    """``MotionMeter(scene).measure(plan)`` (see the module docstring)."""
    return MotionMeter(scene).measure(plan)
