"""Goal sampling: the goal distribution D_g and the mouth-collision checks (paper Section
III-B "Sampling Food Objects with Projection", Appendix A, Algorithm 1).

* :class:`GoalDistribution` is D_g: fork orientations whose +z axis (the tines, fork_tip
  frame) lies in a spherical cap of half-angle ``cap_half_angle`` around the into-mouth
  axis (-z of the mouth frame), uniform on the cap, with a free roll about the fork axis;
  food-centre offsets uniform in a box in the mouth frame, optionally widened by the food's
  size (the Appendix A remark on large foods / small mouths).  A sample is a FOOD pose in
  the mouth frame, T_mouth_food = [R_fork @ R_fork_food | offset]; the fork pose follows as
  T_mouth_fork = T_mouth_food @ inv(T_fork_food).
* :func:`projection_check` is Algorithm 1 lines 5-8 (SliceIfInside, Projection, inside-mouth
  test), vectorised over the batch: vertices at z < 0 and the points where mesh edges cross
  the face plane z = 0 must all lie inside the ellipse and in front of the back wall.  The
  cavity is convex, so for a closed mesh this test is exact for the elliptical tube (every
  clipped triangle is the convex hull of those points).
* :func:`exact_check` / :func:`exact_check_batch` are the reference 3D check (python-fcl BVH
  against the face slab minus the cavity, plus an analytic containment test).
* :func:`sample_feasible_goals` is the Algorithm 1 loop (until N accepted, the candidate
  budget, or the timeout).
Units: m, rad, s.  Shapes in docstrings: B poses, V vertices, E edges, F faces.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .geometry.mouth import MouthModel
from .transforms import (
    axis_angle_to_matrix,
    invert_transform,
    pose_to_matrix,
    validate_position,
    validate_quaternion,
)

ORTHONORMAL_TOL = 1e-6


# ----------------------------------------------------------------------------- validation
def validate_transforms(t, field_name: str = "transform") -> np.ndarray:
    """Return ``t`` as float (..., 4, 4) rigid transforms; ValueError naming the field for
    bad shapes, NaN/inf, non-orthonormal rotations or a bad last row."""
    try:
        arr = np.asarray(t, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{field_name}: not a numeric array") from None
    if arr.ndim < 2 or arr.shape[-2:] != (4, 4):
        raise ValueError(f"{field_name}: expected shape (..., 4, 4), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{field_name}: contains NaN or infinite values")
    r = arr[..., :3, :3]
    err = np.abs(np.swapaxes(r, -1, -2) @ r - np.eye(3)).max() if arr.size else 0.0
    if err > ORTHONORMAL_TOL or (arr.size and np.any(np.linalg.det(r) < 0)):
        raise ValueError(f"{field_name}: rotation part is not a proper rotation (error {err:.2g})")
    if arr.size and np.abs(arr[..., 3, :] - np.array([0.0, 0.0, 0.0, 1.0])).max() > 1e-9:
        raise ValueError(f"{field_name}: last row must be [0, 0, 0, 1]")
    return arr


def transform_from_pose(position, quaternion, field_name: str = "pose") -> np.ndarray:
    """(3,) position [m] and (4,) quaternion (x, y, z, w) -> (4, 4); ValueError naming
    ``field_name.position`` / ``field_name.quaternion`` for NaN or a non-unit quaternion."""
    p = validate_position(position, f"{field_name}.position")
    q = validate_quaternion(quaternion, f"{field_name}.quaternion")
    return pose_to_matrix(p, q)


# ----------------------------------------------------------------------------- D_g
@dataclass
class GoalDistribution:
    """D_g (Section III-B): fork-axis cap about -z_mouth and a food-centre offset box.

    cap_half_angle [rad]; offset_min, offset_max (3,) [m] in the mouth frame.
    """

    cap_half_angle: float
    offset_min: np.ndarray
    offset_max: np.ndarray

    def __post_init__(self):
        self.offset_min = np.asarray(self.offset_min, dtype=float).reshape(3)
        self.offset_max = np.asarray(self.offset_max, dtype=float).reshape(3)
        if not (math.isfinite(self.cap_half_angle) and 0.0 < self.cap_half_angle <= math.pi):
            raise ValueError(f"cap_half_angle: must be in (0, pi], got {self.cap_half_angle!r}")
        if not (np.all(np.isfinite(self.offset_min)) and np.all(np.isfinite(self.offset_max))):
            raise ValueError("offset_min/offset_max: must be finite")
        if np.any(self.offset_min > self.offset_max):
            raise ValueError("offset_min/offset_max: need offset_min <= offset_max")

    @classmethod
    def from_params(cls, params, food_extents=None) -> GoalDistribution:
        """From PlannerParams; with ``params.widen_with_bbox`` and ``food_extents`` (3,) [m]
        the offset box grows by ``widen_fraction * max(food_extents) / 2`` on every side
        (the food's orientation in the mouth frame is not known in advance, so the largest
        half-extent is used on all axes; Appendix A)."""
        lo = np.asarray(params.offset_min, dtype=float)
        hi = np.asarray(params.offset_max, dtype=float)
        if params.widen_with_bbox and food_extents is not None:
            ext = np.asarray(food_extents, dtype=float).reshape(3)
            w = params.widen_fraction * float(ext.max()) / 2.0
            lo, hi = lo - w, hi + w
        return cls(params.cap_half_angle, lo, hi)

    def sample_fork_rotations(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """(n, 3, 3) fork_tip orientations in the mouth frame: fork +z uniform on the cap
        about -z_mouth, roll about the fork axis uniform in [-pi, pi)."""
        u = rng.random((n, 3))
        cos_t = 1.0 - u[:, 0] * (1.0 - math.cos(self.cap_half_angle))  # uniform area on the cap
        theta = np.arccos(np.clip(cos_t, -1.0, 1.0))
        phi = 2.0 * math.pi * u[:, 1]
        psi = -math.pi + 2.0 * math.pi * u[:, 2]
        # R = R_tilt(theta about (sin phi, -cos phi, 0)) @ R_base @ Rz(psi), R_base = diag(1,-1,-1)
        axis = np.column_stack([np.sin(phi), -np.cos(phi), np.zeros(n)])
        r_tilt = axis_angle_to_matrix(axis, theta)
        c, s = np.cos(psi), np.sin(psi)
        r_roll = np.zeros((n, 3, 3))
        r_roll[:, 0, 0], r_roll[:, 0, 1] = c, -s
        r_roll[:, 1, 0], r_roll[:, 1, 1] = -s, -c
        r_roll[:, 2, 2] = -1.0
        return r_tilt @ r_roll

    def sample_offsets(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """(n, 3) food-centre positions [m] in the mouth frame, uniform in the box."""
        return self.offset_min + rng.random((n, 3)) * (self.offset_max - self.offset_min)

    def sample(self, n: int, rng: np.random.Generator, T_fork_food) -> np.ndarray:
        """(n, 4, 4) goal food poses T_mouth_food ~ D_g for the food held at T_fork_food (4,4)."""
        t_ff = np.asarray(T_fork_food, dtype=float)
        r_fork = self.sample_fork_rotations(n, rng)
        pos = self.sample_offsets(n, rng)
        out = np.zeros((n, 4, 4))
        out[:, :3, :3] = r_fork @ t_ff[:3, :3]
        out[:, :3, 3] = pos
        out[:, 3, 3] = 1.0
        return out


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
    e0, e1 = edges[:, 0], edges[:, 1]
    za, zb = z[:, e0], z[:, e1]
    cross = neg[:, e0] != neg[:, e1]
    with np.errstate(invalid="ignore", divide="ignore"):
        s = za / (za - zb)
    s = np.where(cross, s, 0.0)
    xc = x[:, e0] + s * (x[:, e1] - x[:, e0])
    yc = y[:, e0] + s * (y[:, e1] - y[:, e0])
    bad_c = cross & (xc * xc + yc * yc > 1.0)
    return bad_v.sum(axis=1), bad_c.sum(axis=1)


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


def projection_report(mouth: MouthModel, food_vertices, food_edges, T_mouth_food, attached=None,
                      margin: float = 0.0) -> list[str]:
    """Per-pose human-readable reasons ("ok" or the violation counts), length B."""
    v, e = combine_bodies(food_vertices, food_edges, attached)
    bad_v, bad_c = projection_counts(mouth, v, e, T_mouth_food, margin)
    out = []
    for nv, nc in zip(bad_v.tolist(), bad_c.tolist(), strict=True):
        if nv == 0 and nc == 0:
            out.append("ok")
        else:
            out.append(f"{nv} vertices inside the face/behind the cavity, "
                       f"{nc} face-plane crossings outside the mouth ellipse")
    return out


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


def make_exact_sampling_check(food, attached_meshes=()):
    """A ``check`` for :func:`sample_feasible_goals` that runs the exact 3D test instead of
    the projection (slow; for validation).  food: FoodModel; attached_meshes: rigid bodies
    in the food frame as [(verts (W,3), faces (F',3))].  The vertices/edges the sampler
    passes are ignored; each body is checked with its own faces at T_mouth_food."""
    bodies = [(food.vertices, food.faces)] + [(np.asarray(v, float), np.asarray(f, np.int64))
                                              for v, f in attached_meshes]

    def check(mouth, vertices, edges, T_mouth_food):
        ok = None
        for v, f in bodies:
            r = exact_check_batch(mouth, v, f, T_mouth_food)
            ok = r if ok is None else ok & r
        return ok

    return check


# ----------------------------------------------------------------------------- Algorithm 1
@dataclass
class SamplingResult:
    """Output of :func:`sample_feasible_goals`.

    goals: (n, 4, 4) accepted goal food poses T_mouth_food (n <= N);
    n_candidates: poses drawn from D_g; n_batches; elapsed [s];
    reason: "ok", "candidate budget exhausted" or "timeout";
    n_accepted: candidates that passed the check (>= len(goals): the last batch may
    overshoot N and the surplus is dropped).
    """

    goals: np.ndarray
    n_candidates: int
    n_batches: int
    elapsed: float
    reason: str
    n_accepted: int = 0

    @property
    def n_goals(self) -> int:
        return int(len(self.goals))

    @property
    def accepted_fraction(self) -> float:
        """Accepted / drawn candidates (counting the surplus of the last batch)."""
        return max(self.n_accepted, self.n_goals) / self.n_candidates if self.n_candidates else 0.0


def sample_feasible_goals(mouth: MouthModel, food, T_fork_food, params, rng: np.random.Generator,
                          attached=None, check=projection_check, distribution=None) -> SamplingResult:
    """Algorithm 1: draw batches of ``params.batch_size`` goals from D_g and keep the
    collision-free ones until ``params.n_samples`` are found, ``params.max_candidates`` were
    drawn ("candidate budget exhausted") or ``params.sampling_timeout`` passed ("timeout").

    food: FoodModel; T_fork_food (4,4) p_f; attached: rigid bodies in the food frame
    [(verts, edges or faces)]; check(mouth, vertices, edges, T (B,4,4)) -> bool (B,);
    distribution: a GoalDistribution (default: from params and the food's extents).
    Never loops forever; a food that cannot fit returns zero goals with the reason.
    """
    t0 = time.perf_counter()
    t_ff = validate_transforms(T_fork_food, "T_fork_food")
    if t_ff.shape != (4, 4):
        raise ValueError(f"T_fork_food: expected shape (4, 4), got {t_ff.shape}")
    dist = distribution or GoalDistribution.from_params(params, food.extents)
    verts, edges = combine_bodies(food.vertices, food.edges, attached)
    need = int(params.n_samples)
    accepted: list[np.ndarray] = []
    n_acc = n_cand = n_batches = 0
    reason = "ok"
    while n_acc < need:
        if n_cand >= params.max_candidates:
            reason = "candidate budget exhausted"
            break
        if time.perf_counter() - t0 > params.sampling_timeout:
            reason = "timeout"
            break
        b = int(min(params.batch_size, params.max_candidates - n_cand))
        cand = dist.sample(b, rng, t_ff)
        ok = check(mouth, verts, edges, cand)
        n_cand += b
        n_batches += 1
        if np.any(ok):
            good = cand[ok]
            accepted.append(good)
            n_acc += len(good)
    goals = np.concatenate(accepted)[:need] if accepted else np.zeros((0, 4, 4))
    return SamplingResult(goals, n_cand, n_batches, time.perf_counter() - t0, reason, n_acc)
