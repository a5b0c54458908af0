"""The pose metric on SE(3) food poses (Eqs. 5-6: ||p_{j+1} - p_j||).

The paper writes ||p_a - p_b|| for food poses without fixing the metric; we use

    d(p_a, p_b) = ||t_a - t_b||_2 + w * angle(R_a, R_b)

with the geodesic rotation angle in [0, pi] rad (``transforms.rotation_angle``) and ``w`` the
planner's ``rotation_weight`` [m/rad]. It is a true metric (sum of two metrics), so k-medoids and nearest-neighbour
queries in the h-BiRRT behave. Vectorised over any batch of poses.
"""

from __future__ import annotations

import math

import numpy as np

from bite_transfer_core.transforms import _matrix_to_quat_single, matrix_to_quat, quat_angle


def pose_distance(t_a: np.ndarray, t_b: np.ndarray, rotation_weight: float) -> np.ndarray:
    """d between transforms (..., 4, 4) and (..., 4, 4) (broadcast) -> (...) [m]."""
    t_a = np.asarray(t_a, float)
    t_b = np.asarray(t_b, float)
    if t_a.shape == (4, 4) and t_b.shape == (4, 4):  # one pair, in plain floats (the planner's hot path)
        qa, qb = _matrix_to_quat_single(t_a[:3, :3]).tolist(), _matrix_to_quat_single(t_b[:3, :3]).tolist()
        dot = abs(sum(a * b for a, b in zip(qa, qb)))
        dp = math.dist(t_a[:3, 3].tolist(), t_b[:3, 3].tolist())
        return np.float64(dp + rotation_weight * 2.0 * math.acos(min(dot, 1.0)))
    dp = np.linalg.norm(t_a[..., :3, 3] - t_b[..., :3, 3], axis=-1)
    ang = quat_angle(matrix_to_quat(t_a[..., :3, :3]), matrix_to_quat(t_b[..., :3, :3]))
    return dp + rotation_weight * ang


def pairwise_pose_distance(transforms: np.ndarray, rotation_weight: float,
                           others: np.ndarray | None = None) -> np.ndarray:
    """Distance matrix (A, B) between transforms (A, 4, 4) and ``others`` (B, 4, 4) (default: itself)."""
    a = np.asarray(transforms, float)
    b = a if others is None else np.asarray(others, float)
    pa, pb = a[:, :3, 3], b[:, :3, 3]
    dp = np.linalg.norm(pa[:, None, :] - pb[None, :, :], axis=-1)
    qa, qb = matrix_to_quat(a[:, :3, :3]), matrix_to_quat(b[:, :3, :3])
    return dp + rotation_weight * quat_angle(qa[:, None, :], qb[None, :, :])
