"""Trajectory following with a bounded end-effector velocity (paper Appendix C, "Trajectory
Following" and "Facial Keypoint Visual Servoing"), node-free.

The planner's waypoints are fork_tip poses; the follower keeps them RELATIVE TO THE MOUTH
(``T_mouth_fork`` (L, 4, 4)) and maps them through the latest mouth pose at every tick, so the
path moves with the person's head ("Our trajectory waypoints are adjusted relative to this known
3D mouth position, but velocities are computed in the global frame").

* ``densify``: the waypoints interpolated (straight lines, slerp) so consecutive targets are
  at most ``spacing`` [m] apart in the pose metric (position + rotation_weight x angle): "an
  interpolated waypoint for each time step ... bounded by the max velocity norm".
* ``TrajectoryFollower``: a timing law over the densified path (each segment takes the longer
  of its translation at ``max_linear_speed`` and its rotation at ``max_angular_speed``: "we fix
  the velocity norm in end effector space along the trajectory", slower only where the
  rotation bounds it); a reference pose runs along it while the fork is within
  ``follow_radius`` [m] and ``follow_angle`` [rad] of it ("We proceed to the next waypoint when
  the end effector comes within a 'follow' radius"), and waits otherwise.  ``step(T_base_fork,
  T_base_mouth, dt)`` returns the reference's velocity plus a proportional correction toward
  it ("a proportional (P) controller ... was sufficient"), clamped so that linear speed <=
  max_linear_speed and angular speed <= max_angular_speed at every tick.  The bite is done
  when the reference has reached the end and the fork is within ``goal_tolerance`` [m] and
  ``goal_angle_tolerance`` [rad] of the last waypoint, or has stayed within ``settle_radius``
  and ``follow_angle`` of it for ``settle_time`` [s] (the goal moves with the mouth estimate's
  jitter, a few mm and degrees, and a fork chasing it within goal_tolerance may never arrive).

Frames: twists are (vx, vy, vz, wx, wy, wz) of the fork_tip frame's origin, in base [m/s,
rad/s]; poses (4, 4) homogeneous transforms.  Bad input (non-finite, not a rigid transform)
raises ValueError.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from bite_transfer_core.metric import pose_distance
from bite_transfer_core.transforms import (
    interpolate_poses,
    matrix_to_rotvec,
    rotation_angle,
    rotvec_to_matrix,
    validate_transforms,
)
from scipy.spatial.transform import Rotation

__all__ = ["FollowerCommand", "FollowerParams", "TrajectoryFollower", "densify", "pose_distance"]


@dataclass(frozen=True)
class FollowerParams:
    """Speeds, radii and gains of the follower (units in the comments)."""

    max_linear_speed: float = 0.05  # [m/s] the fixed end-effector speed along the path
    max_angular_speed: float = 0.5  # [rad/s] bound on the fork's rotation speed
    follow_radius: float = 0.01  # [m] move on to the next target within this distance
    follow_angle: float = 0.1  # [rad] ... and within this angle of it
    kp_linear: float = 2.0  # [1/s] proportional gain on the position error
    kp_angular: float = 2.0  # [1/s] proportional gain on the rotation error
    goal_tolerance: float = 0.002  # [m] done within this distance of the last waypoint
    goal_angle_tolerance: float = 0.02  # [rad] ... and within this angle of it
    rotation_weight: float = 0.05  # [m/rad] rotation in the pose metric of densify
    spacing: float = 0.005  # [m, pose metric] densify: largest gap between targets
    # [s] done too when the fork has stayed within settle_radius / follow_angle of the last waypoint
    # this long after the reference reached it: a visually servoed goal jitters with the mouth
    # estimate (its +y by degrees), and a fork chasing it within goal_tolerance never arrives
    settle_time: float = 1.0
    settle_radius: float = 0.0025  # [m] (a fork held back at the lips, a centimetre short, still waits)

    def __post_init__(self):
        for name, v in self.__dict__.items():
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
                raise ValueError(f"{name}: must be a finite number > 0, got {v!r}")
        if self.goal_tolerance > self.follow_radius:
            raise ValueError(f"goal_tolerance ({self.goal_tolerance} m) must not exceed follow_radius "
                             f"({self.follow_radius} m)")


@dataclass(frozen=True)
class FollowerCommand:
    """One tick: twist (6,) [m/s, rad/s] in base; done; progress in [0, 1] (the reference's share
    of the path's duration, never decreasing); distance_to_goal [m] from the fork to the last
    waypoint; target: index of the densified pose the reference has passed."""

    twist: np.ndarray
    done: bool
    progress: float
    distance_to_goal: float
    target: int


def densify(waypoints, spacing: float, rotation_weight: float = 0.05) -> np.ndarray:
    """(M, 4, 4) poses through every waypoint of (L, 4, 4), consecutive ones at most ``spacing``
    [m, pose metric] apart (positions linear, rotations slerped)."""
    w = validate_transforms(waypoints, "waypoints", allow_empty=False).reshape(-1, 4, 4)
    out = [w[:1]]
    for a, b in zip(w[:-1], w[1:]):
        n = max(1, int(np.ceil(float(pose_distance(a, b, rotation_weight)) / spacing)))
        out.append(interpolate_poses(a, b, np.arange(1, n + 1) / n))
    return np.concatenate(out)


class TrajectoryFollower:
    """Follow mouth-relative fork_tip waypoints (L, 4, 4) with bounded velocity.

    The densified path gets a timing law: each segment takes max(|dp| / max_linear_speed,
    angle / max_angular_speed), so the fork moves at the fixed speed where it translates and
    slower only where the rotation limits it.  A reference pose runs along the path in that
    time, but only while the fork is within ``follow_radius`` and ``follow_angle`` of it (the
    paper's follow radius: a fork held back, e.g. by the admittance filter, is waited for).
    The command is the reference's own velocity (feed-forward) plus a proportional correction
    toward the reference, clamped to the speed bounds."""

    def __init__(self, T_mouth_fork, params: FollowerParams | None = None):
        self.params = params or FollowerParams()
        p = self.params
        self.path = densify(T_mouth_fork, p.spacing, p.rotation_weight)
        dpos = np.diff(self.path[:, :3, 3], axis=0)  # (M-1, 3) mouth frame
        rel = np.einsum("nji,njk->nik", self.path[:-1, :3, :3], self.path[1:, :3, :3])  # R_k^T R_k+1
        self._body_rotvec = Rotation.from_matrix(rel).as_rotvec() if len(rel) else np.zeros((0, 3))
        gaps = np.linalg.norm(dpos, axis=1)
        angles = np.linalg.norm(self._body_rotvec, axis=1)
        self._durations = np.maximum(np.maximum(gaps / p.max_linear_speed, angles / p.max_angular_speed), 1e-9)
        self._dpos = dpos
        self._times = np.concatenate([[0.0], np.cumsum(self._durations)])  # [s] reference time at each pose
        self._arc = np.concatenate([[0.0], np.cumsum(gaps)])
        self.s = 0.0  # [s] reference time along the path
        self.target = 0
        self.settled = 0.0  # [s] the fork near the goal since the reference reached it

    @property
    def length(self) -> float:
        """Path length [m] (positions, mouth frame)."""
        return float(self._arc[-1])

    @property
    def duration(self) -> float:
        """Time the timing law needs for the whole path at the bounds [s]."""
        return float(self._times[-1])

    def reference(self, s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(pose (4, 4), linear velocity (3,) [m/s], angular velocity (3,) [rad/s]) of the
        reference at time s [s], all in the MOUTH frame (velocities 0 at the end)."""
        if len(self._durations) == 0 or s >= self._times[-1]:
            return self.path[-1].copy(), np.zeros(3), np.zeros(3)
        k = int(np.clip(np.searchsorted(self._times, s, side="right") - 1, 0, len(self._durations) - 1))
        u = (s - self._times[k]) / self._durations[k]
        t = np.eye(4)
        r_k = self.path[k, :3, :3]
        t[:3, :3] = r_k @ rotvec_to_matrix(u * self._body_rotvec[k])
        t[:3, 3] = self.path[k, :3, 3] + u * self._dpos[k]
        return t, self._dpos[k] / self._durations[k], r_k @ self._body_rotvec[k] / self._durations[k]

    def step(self, T_base_fork, T_base_mouth, dt: float) -> FollowerCommand:
        """The command for the fork_tip pose ``T_base_fork`` with the mouth at ``T_base_mouth``
        (both (4, 4), base), for a control tick of dt [s]."""
        p = self.params
        t_fork = validate_transforms(T_base_fork, "T_base_fork")
        t_mouth = validate_transforms(T_base_mouth, "T_base_mouth")
        if not (isinstance(dt, (int, float)) and np.isfinite(dt) and dt > 0):
            raise ValueError(f"dt: must be a finite time step > 0 [s], got {dt!r}")
        end = self.duration
        ref, v_ref, w_ref = self.reference(self.s)
        dp, ang = self._error(t_fork, t_mouth @ ref)
        if np.linalg.norm(dp) <= p.follow_radius and ang <= p.follow_angle and self.s < end:
            self.s = min(end, self.s + dt)  # the fork keeps up: the reference moves on
            ref, v_ref, w_ref = self.reference(self.s)
        else:  # the reference waits for the fork: no feed-forward, only the correction
            v_ref, w_ref = np.zeros(3), np.zeros(3)
        self.target = int(np.searchsorted(self._times, self.s, side="right") - 1)
        goal_dp, goal_ang = self._error(t_fork, t_mouth @ self.path[-1])
        distance = float(np.linalg.norm(goal_dp))
        progress = self.s / end if end > 0 else 1.0
        if self.s >= end and distance <= p.goal_tolerance and goal_ang <= p.goal_angle_tolerance:
            return FollowerCommand(np.zeros(6), True, 1.0, distance, len(self.path) - 1)
        near = self.s >= end and distance <= p.settle_radius and goal_ang <= p.follow_angle
        self.settled = self.settled + dt if near else 0.0
        if self.settled >= p.settle_time:
            return FollowerCommand(np.zeros(6), True, 1.0, distance, len(self.path) - 1)
        target = t_mouth @ ref
        dp, rotvec = self._error(t_fork, target, vector=True)
        r_mouth = t_mouth[:3, :3]
        v = r_mouth @ v_ref + p.kp_linear * dp
        w = r_mouth @ w_ref + p.kp_angular * rotvec
        speed = float(np.linalg.norm(v))
        if speed > p.max_linear_speed:
            v *= p.max_linear_speed / speed
        if self.s >= end:  # final approach: do not overshoot the goal within one tick
            gap = float(np.linalg.norm(dp))
            if np.linalg.norm(v) * dt > gap:
                v *= gap / (np.linalg.norm(v) * dt)
        rate = float(np.linalg.norm(w))
        if rate > p.max_angular_speed:
            w *= p.max_angular_speed / rate
        return FollowerCommand(np.concatenate([v, w]), False, float(progress), distance, self.target)

    @staticmethod
    def _error(t_fork: np.ndarray, t_target: np.ndarray, vector: bool = False):
        dp = t_target[:3, 3] - t_fork[:3, 3]
        r = t_target[:3, :3] @ t_fork[:3, :3].T  # rotation still to go, in base
        if vector:
            return dp, matrix_to_rotvec(r)
        return dp, float(rotation_angle(t_fork[:3, :3], t_target[:3, :3]))
