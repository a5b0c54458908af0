"""Food point clouds in the fork_tip frame (paper Appendix C, food perception).

A masked depth image is back-projected with the camera's intrinsics K (``camera_info``), moved
into ``base`` with the camera's extrinsics (T_base_camera, a parameter: a fixed camera) and into
``fork_tip`` with the /ee_pose nearest the frame's stamp (:class:`PoseHistory`, which
interpolates between the two poses around the stamp and refuses a stamp it cannot bracket
closely enough).  In ``fork_tip`` the food does not move while the fork turns, so the views
stitch by concatenation (:func:`fuse_views`); open3d's statistical outlier removal and a voxel
grid then clean and thin the cloud.

Units: m, s, px.  Points (N, 3); poses (4, 4) homogeneous transforms.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np
from bite_transfer_core.transforms import interpolate_poses, invert_transform, rotation_angle, validate_transforms

from bite_transfer_perception.intrinsics import check_intrinsics

MAX_POINTS_PER_VIEW = 200_000


def backproject(mask, depth, K) -> np.ndarray:
    """Points (N, 3) [m] in the optical frame of the pixels where ``mask`` (H, W) is true and the
    depth (H, W) [m, along the optical axis] is finite and positive."""
    k = check_intrinsics(K, "camera_info.k")
    depth = np.asarray(depth, dtype=np.float32)
    mask = np.asarray(mask, dtype=bool)
    if mask.shape != depth.shape:
        raise ValueError(f"mask: shape {mask.shape} differs from the depth image's {depth.shape}")
    with np.errstate(invalid="ignore"):
        sel = mask & np.isfinite(depth) & (depth > 0.0)
    v, u = np.nonzero(sel)
    if u.size > MAX_POINTS_PER_VIEW:
        raise ValueError(f"mask: {u.size} pixels exceed {MAX_POINTS_PER_VIEW} (a food fills far less of a frame)")
    z = depth[v, u].astype(float)
    return np.column_stack([(u - k[0, 2]) / k[0, 0] * z, (v - k[1, 2]) / k[1, 1] * z, z])


def view_cloud(mask, depth, K, T_base_camera, T_base_fork) -> np.ndarray:
    """The masked pixels' points (N, 3) [m] in ``fork_tip``: T_fork_camera = T_base_fork^-1 T_base_camera."""
    t_bc = validate_transforms(np.asarray(T_base_camera, dtype=float), "T_base_camera")
    t_bf = validate_transforms(np.asarray(T_base_fork, dtype=float), "T_base_fork")
    t_fc = invert_transform(t_bf) @ t_bc
    pts = backproject(mask, depth, K)
    return pts @ t_fc[:3, :3].T + t_fc[:3, 3]


def camera_in_fork(T_base_camera, T_base_fork) -> np.ndarray:
    """The camera's centre (3,) [m] in ``fork_tip`` (a view point for the fit's completeness term)."""
    return (invert_transform(np.asarray(T_base_fork, dtype=float)) @ np.asarray(T_base_camera, dtype=float))[:3, 3]


def crop_near_tips(points, radius: float) -> np.ndarray:
    """The points (N, 3) within ``radius`` [m] of the fork tips (fork_tip origin): the food's reach."""
    pts = np.asarray(points, dtype=float)
    return pts[np.einsum("ij,ij->i", pts, pts) <= radius * radius]


@dataclass(frozen=True)
class FusedCloud:
    """The stitched, cleaned cloud (N, 3) [m] in fork_tip; points before cleaning; outliers removed."""

    points: np.ndarray
    raw_points: int
    outliers: int


def fuse_views(clouds, voxel: float = 0.0008, nb_neighbors: int = 20, std_ratio: float = 2.0) -> FusedCloud:
    """Concatenate the views' clouds (each (Ni, 3), fork_tip), thin them on a ``voxel`` [m] grid
    (0: none) and drop statistical outliers (open3d: a point whose mean distance to its
    ``nb_neighbors`` nearest is more than ``std_ratio`` deviations above the mean)."""
    import open3d as o3d

    parts = [np.asarray(c, dtype=float).reshape(-1, 3) for c in clouds]
    pts = np.concatenate(parts) if parts else np.zeros((0, 3))
    if not np.all(np.isfinite(pts)):
        raise ValueError("clouds: contain NaN or infinite points")
    raw = len(pts)
    if raw == 0:
        return FusedCloud(pts, 0, 0)
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    if voxel > 0:
        pc = pc.voxel_down_sample(voxel)
    n_before = len(pc.points)
    if n_before > nb_neighbors:
        pc, _ = pc.remove_statistical_outlier(nb_neighbors=nb_neighbors, std_ratio=std_ratio)
    out = np.asarray(pc.points, dtype=float)
    return FusedCloud(out, raw, n_before - len(out))


class PoseHistory:
    """Recent stamped poses (a bounded, time-ordered buffer of /ee_pose) and the pose at a stamp.

    ``at(t)`` interpolates (SLERP) between the poses just before and after ``t``, if they are at
    most ``max_gap`` [s] apart or the fork did not move between them (within ``still_distance``
    [m] and ``still_angle`` [rad]: a stream that paused while the fork stood still still knows
    where it was); a stamp beyond the newest pose is answered with the newest when within
    ``max_extrapolation`` [s] (the fork is still during a view); otherwise None."""

    def __init__(self, horizon: float = 5.0, max_gap: float = 0.1, max_extrapolation: float = 0.05,
                 still_distance: float = 5e-4, still_angle: float = 0.005):
        if not (horizon > 0 and max_gap > 0 and max_extrapolation >= 0):
            raise ValueError("PoseHistory: horizon and max_gap must be > 0, max_extrapolation >= 0")
        self.horizon, self.max_gap, self.max_extrapolation = horizon, max_gap, max_extrapolation
        self.still_distance, self.still_angle = still_distance, still_angle
        self._t: list[float] = []
        self._T: list[np.ndarray] = []

    def __len__(self) -> int:
        return len(self._t)

    @property
    def newest(self) -> float:
        return self._t[-1] if self._t else -math.inf

    @property
    def oldest(self) -> float:
        return self._t[0] if self._t else math.inf

    def add(self, t: float, T) -> bool:
        """Add the pose T (4, 4) stamped t [s]; False (ignored) for a non-finite pose or an old stamp."""
        T = np.asarray(T, dtype=float)
        if not (math.isfinite(t) and T.shape == (4, 4) and np.all(np.isfinite(T))):
            return False
        if self._t and t <= self._t[-1]:
            return False
        self._t.append(float(t))
        self._T.append(T)
        cut = bisect.bisect_left(self._t, t - self.horizon)
        if cut:
            del self._t[:cut], self._T[:cut]
        return True

    def _still(self, a: np.ndarray, b: np.ndarray) -> bool:
        return (float(np.linalg.norm(a[:3, 3] - b[:3, 3])) <= self.still_distance
                and float(rotation_angle(a[:3, :3], b[:3, :3])) <= self.still_angle)

    def at(self, t: float) -> np.ndarray | None:
        if not self._t or not math.isfinite(t):
            return None
        i = bisect.bisect_left(self._t, t)
        if i == len(self._t):
            return self._T[-1].copy() if t - self._t[-1] <= self.max_extrapolation else None
        if self._t[i] == t:
            return self._T[i].copy()
        if i == 0:
            return self._T[0].copy() if self._t[0] - t <= self.max_extrapolation else None
        t0, t1 = self._t[i - 1], self._t[i]
        if t1 - t0 > self.max_gap and not self._still(self._T[i - 1], self._T[i]):
            return None
        return interpolate_poses(self._T[i - 1], self._T[i], np.array([(t - t0) / (t1 - t0)]))[0]
