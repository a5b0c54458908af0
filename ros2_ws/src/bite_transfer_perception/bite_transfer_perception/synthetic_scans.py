"""Synthetic food scans for tests and benchmarks (no ROS, no renderer): the visible surface of a
posed mesh ray cast (open3d) from camera centres about the fork, with depth noise, the tines'
strip removed; foods posed across the fork as the fake hardware skewers them.  Units: m.
"""

from __future__ import annotations

import math

import numpy as np
import open3d as o3d
from bite_transfer_core.geometry.foods import make_food
from scipy.spatial.transform import Rotation

ACROSS = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])  # food z along fork y, food y = fork -z


def cameras(azimuths_deg, elevation_deg=30.0, dist=0.5) -> np.ndarray:
    """Camera centres (M, 3) [m] about fork z (the fork rotated between views)."""
    az, el = np.radians(azimuths_deg), math.radians(elevation_deg)
    return dist * np.column_stack([math.cos(el) * np.cos(az), math.cos(el) * np.sin(az),
                                   np.full(len(az), math.sin(el))])


def scan(vertices, faces, views, seed=0, spacing=0.9e-3, noise=0.5e-3) -> np.ndarray:
    """Visible surface points (N, 3) [m] of a posed mesh seen from the camera centres."""
    rng = np.random.default_rng(seed)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(np.asarray(vertices, np.float32)),
                        o3d.core.Tensor(np.asarray(faces, np.uint32)))
    centre = vertices.mean(axis=0)
    half = np.linalg.norm(vertices - centre, axis=1).max() + 0.003
    g = np.arange(-half, half, spacing)
    gu, gv = (a.ravel() for a in np.meshgrid(g, g))
    out = []
    for cam in views:
        fwd = (centre - cam) / np.linalg.norm(centre - cam)
        u = np.cross(fwd, [0.0, 0.0, 1.0] if abs(fwd[2]) < 0.9 else [1.0, 0.0, 0.0])
        u /= np.linalg.norm(u)
        v = np.cross(fwd, u)
        d = centre + gu[:, None] * u + gv[:, None] * v - cam
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        rays = np.hstack([np.broadcast_to(cam, d.shape), d]).astype(np.float32)
        t = scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy().astype(float)
        ok = np.isfinite(t)
        out.append(cam + d[ok] * (t[ok] + rng.normal(0.0, noise, ok.sum()))[:, None])
    p = np.concatenate(out)
    tines = (np.abs(p[:, 0]) < 0.008) & (np.abs(p[:, 1]) < 0.001) & (p[:, 2] > -0.020) & (p[:, 2] < 0.0)
    return p[~tines]


def posed_food(food_type, size, rot=ACROSS, seed=0):
    """(model, T_fork_food (4, 4)): the food across the fork, tines 3 mm short of its far face,
    plus a small random offset (+-2 mm) and rotation (about 3 deg)."""
    rng = np.random.default_rng(seed)
    model = make_food(food_type, size)
    t = np.eye(4)
    t[:3, :3] = Rotation.from_rotvec(rng.normal(size=3) / math.sqrt(3) * math.radians(3.0)).as_matrix() @ rot
    t[:3, 3] = np.array([0.0, 0.0, -model.extents[1] / 2 + 0.003]) + rng.uniform(-0.002, 0.002, 3)
    return model, t


VIEWS4 = cameras([20.0, 110.0, 200.0, 290.0])  # four views about the fork, 30 deg up
