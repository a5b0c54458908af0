"""Trajectory timing at the fork_tip and joint speed bounds."""

from __future__ import annotations

import numpy as np
from bite_transfer_core.transforms import rotation_angle

from bite_transfer_planner.scene import Scene


def timing(scene: Scene, poses: np.ndarray, joints: np.ndarray) -> np.ndarray:
    """time_from_start (L,) [s] at the fork_tip linear/angular and joint speed bounds."""
    p = scene.params
    fork = scene.base_forktip(poses)
    t = np.zeros(len(poses))
    for i in range(1, len(poses)):
        lin = np.linalg.norm(fork[i, :3, 3] - fork[i - 1, :3, 3]) / p.max_linear_speed
        ang = float(rotation_angle(fork[i - 1, :3, :3], fork[i, :3, :3])) / p.max_angular_speed
        jnt = np.max(np.abs(joints[i] - joints[i - 1])) / p.max_joint_speed
        t[i] = t[i - 1] + max(lin, ang, jnt, 1e-3)
    return t
