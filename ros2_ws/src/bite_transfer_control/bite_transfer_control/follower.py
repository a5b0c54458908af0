"""Trajectory following with a bounded end-effector velocity (paper Appendix C, "Trajectory
Following" and "Facial Keypoint Visual Servoing"), node-free.

The planner's waypoints are fork_tip poses; the follower keeps them RELATIVE TO THE MOUTH
(``T_mouth_fork`` (L, 4, 4)) and maps them through the latest mouth pose at every tick, so the
path moves with the person's head ("Our trajectory waypoints are adjusted relative to this known
3D mouth position, but velocities are computed in the global frame").

* ``densify``: the waypoints interpolated (straight lines, slerp) so consecutive targets are
  at most ``spacing`` [m] apart in the pose metric (position + rotation_weight x angle): "an
  interpolated waypoint for each time step ... bounded by the max velocity norm".
* ``TrajectoryFollower.step(T_base_fork, T_base_mouth, dt)``: the target index advances while the
  fork is within ``follow_radius`` [m] and ``follow_angle`` [rad] of the current target ("We
  proceed to the next waypoint when the end effector comes within a 'follow' radius"); the
  twist is a proportional command toward the target ("a proportional (P) controller ... was
  sufficient"), scaled up to the constant speed ``max_linear_speed`` on the way ("we fix the
  velocity norm in end effector space along the trajectory") and proportional only for the
  last target, where it slows down to stop; linear speed <= max_linear_speed and angular
  speed <= max_angular_speed at every tick.  The bite is done when the fork is within
  ``goal_tolerance`` [m] and ``goal_angle_tolerance`` [rad] of the last waypoint.

Frames: twists are (vx, vy, vz, wx, wy, wz) of the fork_tip frame's origin, in base [m/s,
rad/s]; poses (4, 4) homogeneous transforms.  Bad input (non-finite, not a rigid transform)
raises ValueError.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation, Slerp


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

    def __post_init__(self):
        for name, v in self.__dict__.items():
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
                raise ValueError(f"{name}: must be a finite number > 0, got {v!r}")
        if self.goal_tolerance > self.follow_radius:
            raise ValueError(f"goal_tolerance ({self.goal_tolerance} m) must not exceed follow_radius "
                             f"({self.follow_radius} m)")


@dataclass(frozen=True)
class FollowerCommand:
    """One tick: twist (6,) [m/s, rad/s] in base; done; progress in [0, 1] (arc length of the
    mouth-relative path covered); distance_to_goal [m] from the fork to the last waypoint;
    target index into the densified path."""

    twist: np.ndarray
    done: bool
    progress: float
    distance_to_goal: float
    target: int


def _check_transforms(t, name: str) -> np.ndarray:
    a = np.asarray(t, dtype=float)
    single = a.ndim == 2
    a = a.reshape(-1, 4, 4) if a.size and a.shape[-2:] == (4, 4) else None
    if a is None or len(a) == 0:
        raise ValueError(f"{name}: need (4, 4) transforms, got shape {np.shape(t)}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: not finite")
    r = a[:, :3, :3]
    if (np.abs(np.einsum("nij,nkj->nik", r, r) - np.eye(3)).max() > 1e-6 or np.any(np.linalg.det(r) < 0)
            or np.abs(a[:, 3] - [0, 0, 0, 1]).max() > 1e-9):
        raise ValueError(f"{name}: not a rigid transform (rotation part not orthonormal or last row not 0 0 0 1)")
    return a[0] if single else a


def pose_distance(t_a: np.ndarray, t_b: np.ndarray, rotation_weight: float) -> float:
    """Position distance [m] + rotation_weight [m/rad] x rotation angle [rad] between two poses."""
    dp = float(np.linalg.norm(t_b[:3, 3] - t_a[:3, 3]))
    cos = np.clip((np.trace(t_a[:3, :3].T @ t_b[:3, :3]) - 1.0) / 2.0, -1.0, 1.0)
    return dp + rotation_weight * float(np.arccos(cos))


def densify(waypoints, spacing: float, rotation_weight: float = 0.05) -> np.ndarray:
    """(M, 4, 4) poses through every waypoint of (L, 4, 4), consecutive ones at most ``spacing``
    [m, pose metric] apart (positions linear, rotations slerped)."""
    w = _check_transforms(waypoints, "waypoints").reshape(-1, 4, 4)
    out = [w[0]]
    for a, b in zip(w[:-1], w[1:]):
        n = max(1, int(np.ceil(pose_distance(a, b, rotation_weight) / spacing)))
        s = np.arange(1, n + 1) / n
        rots = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([a[:3, :3], b[:3, :3]])))(s).as_matrix()
        seg = np.tile(np.eye(4), (n, 1, 1))
        seg[:, :3, :3] = rots
        seg[:, :3, 3] = a[:3, 3] + s[:, None] * (b[:3, 3] - a[:3, 3])
        out.extend(seg)
    return np.stack(out)


class TrajectoryFollower:
    """Follow mouth-relative fork_tip waypoints (L, 4, 4) with bounded velocity."""

    def __init__(self, T_mouth_fork, params: FollowerParams | None = None):
        self.params = params or FollowerParams()
        p = self.params
        self.path = densify(T_mouth_fork, p.spacing, p.rotation_weight)
        gaps = np.linalg.norm(np.diff(self.path[:, :3, 3], axis=0), axis=1)
        self._arc = np.concatenate([[0.0], np.cumsum(gaps)])  # [m] arc length at each target
        self.target = 0
        self._progress = 0.0

    @property
    def length(self) -> float:
        """Path length [m] (positions, mouth frame)."""
        return float(self._arc[-1])

    def step(self, T_base_fork, T_base_mouth, dt: float | None = None) -> FollowerCommand:
        """The command for the fork_tip pose ``T_base_fork`` with the mouth at ``T_base_mouth``
        (both (4, 4), base). ``dt`` [s] (optional): the tick, to avoid overshooting a target."""
        p = self.params
        t_fork = _check_transforms(T_base_fork, "T_base_fork")
        t_mouth = _check_transforms(T_base_mouth, "T_base_mouth")
        if dt is not None and not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"dt: must be a finite time step > 0 [s], got {dt!r}")
        last = len(self.path) - 1
        targets = t_mouth @ self.path
        while self.target < last:
            dp, ang = self._error(t_fork, targets[self.target])
            if np.linalg.norm(dp) > p.follow_radius or ang > p.follow_angle:
                break
            self.target += 1
        goal_dp, goal_ang = self._error(t_fork, targets[last])
        distance = float(np.linalg.norm(goal_dp))
        if self.target == last and distance <= p.goal_tolerance and goal_ang <= p.goal_angle_tolerance:
            return FollowerCommand(np.zeros(6), True, 1.0, distance, self.target)
        dp, rotvec = self._error(t_fork, targets[self.target], vector=True)
        v = p.kp_linear * dp
        w = p.kp_angular * rotvec
        speed = float(np.linalg.norm(v))
        if self.target < last and speed > 0:
            v *= p.max_linear_speed / speed  # constant speed along the path
        elif speed > p.max_linear_speed:
            v *= p.max_linear_speed / speed
        if dt is not None:  # do not overshoot the (last) target within one tick
            gap = float(np.linalg.norm(dp))
            if np.linalg.norm(v) * dt > gap and self.target == last:
                v *= gap / (np.linalg.norm(v) * dt)
        rate = float(np.linalg.norm(w))
        if rate > p.max_angular_speed:
            w *= p.max_angular_speed / rate
        covered = self._arc[self.target] - float(np.linalg.norm(dp))
        if self.length > 0:  # reported progress never goes back (the distance to a new target can jump)
            self._progress = max(self._progress, float(np.clip(covered / self.length, 0.0, 1.0)))
        return FollowerCommand(np.concatenate([v, w]), False, self._progress, distance, self.target)

    @staticmethod
    def _error(t_fork: np.ndarray, t_target: np.ndarray, vector: bool = False):
        dp = t_target[:3, 3] - t_fork[:3, 3]
        r = t_target[:3, :3] @ t_fork[:3, :3].T  # rotation still to go, in base
        if vector:
            return dp, Rotation.from_matrix(r).as_rotvec()
        cos = np.clip((np.trace(r) - 1.0) / 2.0, -1.0, 1.0)
        return dp, float(np.arccos(cos))
