"""The food on the fork: extra rotations about the tine tips and skewering (the tips moved
along the tines until they are inside the food).  Used by the evaluation trials
(evaluation/trials.py) and the learned sampler's training scenes (goals/learned.py).
Units: m, rad (``extra_rotation`` takes degrees).
"""

from __future__ import annotations

import math

import numpy as np


def extra_rotation(extra_deg) -> np.ndarray:
    """(3, 3) rotation Rz(yaw) @ Ry(tilt_y) @ Rx(tilt_x) in the fork_tip frame."""
    from bite_transfer_core.transforms import axis_angle_to_matrix

    ax, ay, az = (math.radians(a) for a in extra_deg)
    rx = axis_angle_to_matrix(np.array([1.0, 0.0, 0.0]), ax)
    ry = axis_angle_to_matrix(np.array([0.0, 1.0, 0.0]), ay)
    rz = axis_angle_to_matrix(np.array([0.0, 0.0, 1.0]), az)
    return rz @ ry @ rx


def line_mesh_hits(vertices: np.ndarray, faces: np.ndarray, origin, direction) -> np.ndarray:
    """Sorted parameters t of the crossings of the line origin + t * direction with the triangle
    mesh (vertices (V, 3), faces (F, 3)); Moller-Trumbore over all triangles (numpy)."""
    tri = np.asarray(vertices, float)[np.asarray(faces)]
    d = np.asarray(direction, float)
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    h = np.cross(d, e2)
    a = np.einsum("ij,ij->i", e1, h)
    ok = np.abs(a) > 1e-14
    f = np.where(ok, 1.0 / np.where(ok, a, 1.0), 0.0)
    s = np.asarray(origin, float) - tri[:, 0]
    u = f * np.einsum("ij,ij->i", s, h)
    q = np.cross(s, e1)
    v = f * (q @ d)
    t = f * np.einsum("ij,ij->i", e2, q)
    hit = ok & (u >= -1e-12) & (v >= -1e-12) & (u + v <= 1 + 1e-12)
    return np.unique(np.round(t[hit], 12))


SKEWER_MARGIN = 0.003  # [m] the tine tips stop this far short of the food's far side (as the presets)


def skewer(food, T_fork_food: np.ndarray, margin: float = SKEWER_MARGIN) -> np.ndarray:
    """T_fork_food moved along the tines (fork z) so that the tine tips (the fork_tip origin)
    lie inside the food, ``margin`` short of where the tine line leaves it (or at the middle of
    the pierced stretch when that is shorter than 2 margins).  Needed after scaling and extra
    rotations: the presets set the depth from one extent only."""
    t = np.array(T_fork_food, float)
    r = t[:3, :3]
    tip = r.T @ (-t[:3, 3])  # the tips in the food frame
    axis = r.T[:, 2]         # the tine direction (fork +z) in the food frame
    hits = line_mesh_hits(food.vertices, food.faces, tip, axis)
    if len(hits) < 2:
        return t
    pairs = [(hits[i], hits[i + 1]) for i in range(0, len(hits) - 1, 2)]  # inside stretches
    enter, leave = min(pairs, key=lambda p: 0.0 if p[0] <= 0.0 <= p[1] else min(abs(p[0]), abs(p[1])))
    target = leave - margin if leave - enter > 2 * margin else 0.5 * (enter + leave)
    t[2, 3] -= target  # the food moved by -target along fork z: the tips at tip + target * axis
    return t
