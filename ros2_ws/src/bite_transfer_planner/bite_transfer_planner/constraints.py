"""The mouth constraints C0-C2 (Section III-A, Eqs. 1-4) as checks on food poses.

* :func:`projection_check` is Algorithm 1 lines 5-8 (SliceIfInside, Projection, inside-mouth
  test), vectorised over the batch: vertices at z < 0 and the points where mesh edges cross
  the face plane z = 0 must all lie inside the ellipse and in front of the back wall.  The
  cavity is convex, so for a closed mesh this test is exact for the elliptical tube (every
  clipped triangle is the convex hull of those points).
* :func:`exact_check` / :func:`exact_check_batch` are the reference 3D check (python-fcl BVH
  against the face slab minus the cavity, plus an analytic containment test).
Units: m.  Shapes in docstrings: B poses, V vertices, E edges, F faces.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from bite_transfer_core.geometry.mouth import MouthModel
from bite_transfer_core.transforms import invert_transform


def fork_poses(T_mouth_food, T_fork_food) -> np.ndarray:
    """(B, 4, 4) T_mouth_fork = T_mouth_food @ inv(T_fork_food)."""
    return np.asarray(T_mouth_food, float) @ invert_transform(np.asarray(T_fork_food, float))


# ----------------------------------------------------------------------------- projection
def _edges_of(elements: np.ndarray) -> np.ndarray:
    """(E, 2) unique undirected edges from (E, 2) edges or (F, 3) faces."""
    el = np.asarray(elements, dtype=np.int64)
    if el.ndim == 2 and el.shape[1] == 2:
        return el
    if el.ndim == 2 and el.shape[1] == 3:
        e = np.concatenate([el[:, [0, 1]], el[:, [1, 2]], el[:, [2, 0]]])
        e = np.sort(e, axis=1)
        return np.unique(e, axis=0)
    raise ValueError(f"edges: expected shape (E, 2) or faces (F, 3), got {el.shape}")


def combine_bodies(vertices, edges, attached=None) -> tuple[np.ndarray, np.ndarray]:
    """Stack the food's (V,3) vertices / (E,2) edges with attached rigid bodies given in the
    food frame as (verts (W,3), edges (E',2) or faces (F',3)) -> one (V',3), (E'',2)."""
    verts = [np.asarray(vertices, dtype=float)]
    eds = [_edges_of(edges)]
    n = len(verts[0])
    for k, (w, el) in enumerate(attached or []):
        w = np.asarray(w, dtype=float)
        if w.ndim != 2 or w.shape[1] != 3 or not np.all(np.isfinite(w)):
            raise ValueError(f"attached[{k}].vertices: expected finite (W, 3) array")
        verts.append(w)
        eds.append(_edges_of(el) + n)
        n += len(w)
    return np.concatenate(verts), np.concatenate(eds)


def projection_counts(mouth: MouthModel, vertices, edges, T_mouth_food, margin: float = 0.0):
    """Per-pose violation counts of Algorithm 1 (no attached bodies; see combine_bodies).

    vertices (V,3), edges (E,2) in the food frame; T_mouth_food (B,4,4).
    Returns (bad_vertices (B,) int, bad_crossings (B,) int): vertices at z < 0 outside the
    cavity (outside the ellipse or behind z = -depth), and edge/face-plane crossings
    outside the ellipse.
    """
    t = np.asarray(T_mouth_food, dtype=float)
    if t.ndim == 2:
        t = t[None]
    a, b = mouth.semi_axes
    a, b = a - margin, b - margin
    if a <= 0 or b <= 0:
        raise ValueError(f"margin: {margin} leaves no mouth opening")
    ia, ib = 1.0 / a, 1.0 / b
    # scale x, y by the semi-axes inside the transform: one matmul for the whole batch
    scl = np.array([ia, ib, 1.0])
    rot = t[:, :3, :3] * scl[None, :, None]
    p = np.matmul(vertices, rot.transpose(0, 2, 1))  # (B, V, 3)
    p += (t[:, :3, 3] * scl)[:, None, :]
    x, y, z = p[..., 0], p[..., 1], p[..., 2]
    q = x * x + y * y  # normalised ellipse radius^2
    neg = z < 0.0
    bad_v = neg & ((q > 1.0) | (z < -mouth.depth + margin))
    # only the (few) edges that cross the face plane are intersected with it: gathered by index,
    # so a batch costs in proportion to its crossings, not to B x E
    b_idx, e_idx = np.nonzero(neg[:, edges[:, 0]] != neg[:, edges[:, 1]])
    bad_c = np.zeros(len(t), dtype=np.int64)
    if b_idx.size:
        a0, a1 = edges[e_idx, 0], edges[e_idx, 1]
        za, zb = z[b_idx, a0], z[b_idx, a1]
        s = za / (za - zb)  # one end below the plane, one not: za != zb
        xa, ya = x[b_idx, a0], y[b_idx, a0]
        xc = xa + s * (x[b_idx, a1] - xa)
        yc = ya + s * (y[b_idx, a1] - ya)
        bad_c = np.bincount(b_idx[xc * xc + yc * yc > 1.0], minlength=len(t))
    return np.count_nonzero(bad_v, axis=1), bad_c


def projection_check(mouth: MouthModel, food_vertices, food_edges, T_mouth_food, attached=None,
                     margin: float = 0.0) -> np.ndarray:
    """Algorithm 1 (lines 5-8) for a batch: True where the pose is collision-free.

    food_vertices (V,3), food_edges (E,2) (or faces (F,3)) in the food frame; T_mouth_food
    (B,4,4) or (4,4); attached: rigid bodies (fork, Panda hand; constraint C1) in the food
    frame as [(verts (W,3), edges (E',2) or faces (F',3))], checked the same way.
    ``margin`` [m] shrinks the ellipse and moves the back wall forward.  Returns bool (B,).
    """
    v, e = combine_bodies(food_vertices, food_edges, attached) if attached else \
        (np.asarray(food_vertices, float), _edges_of(food_edges))
    bad_v, bad_c = projection_counts(mouth, v, e, T_mouth_food, margin)
    return (bad_v == 0) & (bad_c == 0)


# ----------------------------------------------------------------------------- exact check
@lru_cache(maxsize=16)
def _obstacle_object(mouth: MouthModel):
    import fcl

    mesh = mouth.obstacle_mesh()
    return fcl.CollisionObject(_bvh(mesh.vertices, mesh.faces), fcl.Transform())


_BVH_CACHE: dict = {}
_BVH_CACHE_SIZE = 64


def _bvh(vertices, faces):
    """fcl BVH of a mesh, cached by content (robot links and foods are checked over and over)."""
    v = np.ascontiguousarray(vertices, dtype=np.float64)
    f = np.ascontiguousarray(faces, dtype=np.int64)
    key = (v.shape, f.shape, hash(v.tobytes()), hash(f.tobytes()))
    model = _BVH_CACHE.get(key)
    if model is None:
        if len(_BVH_CACHE) >= _BVH_CACHE_SIZE:
            _BVH_CACHE.pop(next(iter(_BVH_CACHE)))
        model = _BVH_CACHE[key] = _build_bvh(v, f)
    return model


def _build_bvh(vertices, faces):
    import fcl

    m = fcl.BVHModel()
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    m.beginModel(len(v), len(f))
    m.addSubModel(v, f)
    m.endModel()
    return m


def _fcl_collides(obj, obstacle, t: np.ndarray) -> bool:
    import fcl

    obj.setTransform(fcl.Transform(t[:3, :3], t[:3, 3]))
    req = fcl.CollisionRequest()
    res = fcl.CollisionResult()
    return fcl.collide(obj, obstacle, req, res) > 0


def exact_check(mouth: MouthModel, bodies) -> bool:
    """Reference 3D check; True = collision-free.

    bodies: [(vertices (V,3), faces (F,3), T_mouth_body (4,4))].  A body collides if any of
    its vertices with z < 0 lies outside the cavity (catches bodies buried in the face slab
    without touching its surface) or its BVH intersects the face-slab-minus-cavity mesh.
    """
    import fcl

    obstacle = _obstacle_object(mouth)
    for v, f, t in bodies:
        t = np.asarray(t, dtype=float)
        pts = np.asarray(v, float) @ t[:3, :3].T + t[:3, 3]
        if pts[:, 2].min() > 0.0:  # wholly in front of the face: the obstacle lies in z <= 0
            continue
        if np.any(mouth.colliding_points(pts)):
            return False
        if _fcl_collides(fcl.CollisionObject(_bvh(v, f)), obstacle, t):
            return False
    return True


def exact_check_batch(mouth: MouthModel, vertices, faces, T_mouth_body) -> np.ndarray:
    """exact_check for one body at many poses: T_mouth_body (B,4,4) -> bool (B,)."""
    import fcl

    t = np.asarray(T_mouth_body, dtype=float)
    if t.ndim == 2:
        t = t[None]
    v = np.asarray(vertices, float)
    pts = np.matmul(v, t[:, :3, :3].transpose(0, 2, 1)) + t[:, None, :3, 3]
    ok = ~np.any(mouth.colliding_points(pts), axis=1)
    obstacle = _obstacle_object(mouth)
    obj = fcl.CollisionObject(_bvh(v, faces))
    behind = pts[..., 2].min(axis=1) <= 0.0  # others are wholly in front of the face
    for i in np.flatnonzero(ok & behind):
        if _fcl_collides(obj, obstacle, t[i]):
            ok[i] = False
    return ok


