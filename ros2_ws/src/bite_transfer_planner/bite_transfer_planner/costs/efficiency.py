"""Bite-efficiency cost, paper Eq. 9: J_E(p_g) = (V_f / V_i)^(1/n)  (Section IV-A, Fig. 9).

V_i is the food volume; V_f the volume left OUTSIDE the mouth after a bite that slices the
food in the face plane, i.e. the part on the +z side (z >= 0) of the mouth frame at the goal
pose (ARCHITECTURE.md "Frames and units").  n = ``PlannerParams.efficiency_root`` (3).

:func:`volume_outside` computes V_f exactly for a closed, outward-oriented triangle mesh,
vectorised over poses and triangles.  Each triangle is clipped to the half-space z >= 0
(giving 0, 1 or 2 triangles) and the signed volumes of the tetrahedra joining every
clipped triangle to an apex O on the plane z = 0 (the mouth-frame origin) are summed.
By the divergence theorem the volume of the clipped solid is the sum over ITS boundary,
which is the clipped surface plus the planar cap where the solid meets z = 0; the cap's
tetrahedra with apex O are flat (O lies in the cap's plane), so they contribute zero and
the cap never has to be built.
The multi-bite loop's cut, the same slicing model as a mesh boolean, is
``bite_transfer_core.geometry.cut.bite`` (re-exported here).
"""

from __future__ import annotations

import numpy as np
from bite_transfer_core.geometry.cut import bite  # noqa: F401  (the multi-bite cut, re-exported)
from bite_transfer_core.geometry.foods import FoodModel


def _triangles_in_mouth(triangles: np.ndarray, T_mouth_food: np.ndarray) -> np.ndarray:
    """(F,3,3) food-frame triangles and (B,4,4) poses -> (B,F,3,3) mouth-frame triangles."""
    t = T_mouth_food
    p = np.matmul(triangles.reshape(-1, 3), t[:, :3, :3].transpose(0, 2, 1))  # (B, 3F, 3)
    p += t[:, None, :3, 3]
    return p.reshape(t.shape[0], -1, 3, 3)


def volume_outside_triangles(triangles, T_mouth_food) -> np.ndarray:
    """V_f for pre-gathered triangles: triangles (F,3,3) [m] food frame, T (B,4,4) -> (B,) [m^3].

    Per triangle (p0, p1, p2) with n+ corners at z >= 0: n+ = 3 -> det(p0, p1, p2); n+ = 0
    -> 0; otherwise, with the "lone" corner rolled to p0 (cyclic, keeps the orientation) and
    q1, q2 the crossings of the edges p0-p1, p0-p2 with z = 0:
    n+ = 1 -> det(p0, q1, q2) (the triangle p0 q1 q2);
    n+ = 2 -> det(q1, p1, p2) + det(q1, p2, q2) (the quad q1 p1 p2 q2);
    V_f = sum / 6 (tetrahedra with apex at the origin, which lies on the cut plane).
    Because q1_z = q2_z = 0 the determinants reduce to the short closed forms used below.
    """
    t = np.asarray(T_mouth_food, dtype=float)
    single = t.ndim == 2
    if single:
        t = t[None]
    tri = _triangles_in_mouth(np.asarray(triangles, dtype=float), t)  # (B,F,3,3)
    x, y, z = tri[..., 0], tri[..., 1], tri[..., 2]  # (B,F,3) each, corners on the last axis
    pos = z >= 0.0
    npos = pos.sum(axis=-1)  # (B,F)
    one_pos = npos == 1
    two_pos = npos == 2
    # all corners outside: det(p0, p1, p2)
    x0, x1, x2 = x[..., 0], x[..., 1], x[..., 2]
    y0, y1, y2 = y[..., 0], y[..., 1], y[..., 2]
    z0, z1, z2 = z[..., 0], z[..., 1], z[..., 2]
    full = x0 * (y1 * z2 - z1 * y2) + y0 * (z1 * x2 - x1 * z2) + z0 * (x1 * y2 - y1 * x2)
    vol6 = np.where(npos == 3, full, 0.0)
    # the triangles that the plane cuts, gathered by index (a batch's few): each gets its one term,
    # in place, so the sum over the triangles is the one the full (B, F) form made
    b_idx, f_idx = np.nonzero(one_pos | two_pos)
    if b_idx.size:
        xs, ys, zs, ps = x[b_idx, f_idx], y[b_idx, f_idx], z[b_idx, f_idx], pos[b_idx, f_idx]  # (N, 3)
        lone_out = one_pos[b_idx, f_idx]
        for i in range(3):
            j, k = (i + 1) % 3, (i + 2) % 3
            m1 = lone_out & ps[:, i]        # lone corner i is the only one outside
            m2 = ~lone_out & ~ps[:, i]      # lone corner i is the only one inside
            sel = np.flatnonzero(m1 | m2)
            if not sel.size:
                continue
            ax, ay, az = xs[sel, i], ys[sel, i], zs[sel, i]
            bx, by, bz = xs[sel, j], ys[sel, j], zs[sel, j]
            cx, cy, cz = xs[sel, k], ys[sel, k], zs[sel, k]
            s1 = az / (az - bz)  # the lone corner and the other two lie on opposite sides: no 0
            s2 = az / (az - cz)
            q1x, q1y = ax + s1 * (bx - ax), ay + s1 * (by - ay)
            q2x, q2y = ax + s2 * (cx - ax), ay + s2 * (cy - ay)
            cross_q = q1x * q2y - q1y * q2x
            one = az * cross_q                                            # det(p0, q1, q2)
            two = (q1x * (by * cz - bz * cy) + q1y * (bz * cx - bx * cz)  # det(q1, p1, p2)
                   - cz * cross_q)                                        # + det(q1, p2, q2)
            vol6[b_idx[sel], f_idx[sel]] = np.where(m1[sel], one, two)
    v = vol6.sum(axis=-1) / 6.0
    return v[0] if single else v


def volume_outside(vertices, faces, T_mouth_food) -> np.ndarray:
    """Exact volume [m^3] of the food on the +z side of the face plane (Eq. 9's V_f).

    vertices (V,3) [m] and faces (F,3) of a closed outward mesh in the food frame;
    T_mouth_food (B,4,4) (or (4,4) -> scalar).  Returns (B,).
    """
    v = np.asarray(vertices, dtype=float)
    f = np.asarray(faces, dtype=np.int64)
    return volume_outside_triangles(v[f], T_mouth_food)


def efficiency_cost(food: FoodModel, T_mouth_food, n: float = 3.0) -> np.ndarray:
    """Eq. 9: J_E = (V_f / V_i)^(1/n) for goal poses T_mouth_food (B,4,4) -> (B,) in [0, 1]
    (0 = the whole food inside the mouth, 1 = none of it).  (4,4) gives a scalar."""
    vf = volume_outside_triangles(food.triangles, T_mouth_food)
    ratio = np.clip(vf / food.volume, 0.0, 1.0)
    return ratio ** (1.0 / n)
