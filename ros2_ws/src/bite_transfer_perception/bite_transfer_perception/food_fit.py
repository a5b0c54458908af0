"""Fit the planner's food primitives to a stitched food point cloud (paper Appendix C, food perception).

Input: a cloud (N, 3) [m] in the ``fork_tip`` frame (masked depth of several views, the fork
rotated between them, outliers removed) and optionally the camera centres (M, 3) [m] of
those views.  Output (:func:`fit_food`): the best of the four food models of
:mod:`bite_transfer_core.geometry.foods` (type, make_food size, mesh, pose ``T_fork_food``,
volume and mass), chosen by fit quality ("pick by fit residual").

Choices:
    * Each food type has a parametric primitive with an analytic, vectorised signed distance
      in its *construction* frame (the frame foods.py builds the mesh in): carrot = capped
      cone about z (length, radius at -z, tip_radius at +z); cantaloupe = trapezoid in (x, z)
      (bottom edge at z = 0) extruded along y, a box when top_width == bottom_width;
      celery = half annulus (y >= 0) extruded along z; strawberry = the teardrop profile of
      foods._strawberry revolved about z, round end at z = 0, tip at z = length (profile
      sampled at 23 points, a superset of foods' 12, distance to the polyline in (r, z)).
    * Pose (rotation vector relative to an initial rotation, translation) and size are fitted
      with scipy.optimize.least_squares (trf, soft_l1 loss, f_scale 1 mm), in mm internally,
      with a batched forward-difference Jacobian (one vectorised call per Jacobian).
      Initial poses come from the minimal oriented box (open3d) and the symmetric variants
      that matter: which side the trapezoid's narrow top / the height axis is on (4), which
      side the half tube's opening faces (2), which end the teardrop's tip is (2); the cone
      needs one (radius and tip_radius are both free; the thin end is then put at food +z).
      Every start is fitted on 300 points (15 evaluations); those within COARSE_KEEP of the best
      cost are refined on ~1500 points (a fixed-seed subsample, 25 evaluations) and scored;
      near ties go to the smaller volume (see _fit_primitive).
    * A weak shrink residual SHRINK * sqrt(N) * size [mm] on the extent-like sizes (not the
      wall or the top/bottom ratio): where the data leave a size free (a box seen from above:
      its side faces just stop, the bottom is never seen) the fit takes the smallest size the
      data allow instead of drifting; where the data constrain it the bias is ~0.02 mm.
    * Selection score = RMS data->model distance [m] + MISSING_WEIGHT x missing fraction.
      The missing fraction (only with ``view_points``) is the share of the fitted model's
      surface samples that face a camera (normal . unit(view - p) > GRAZING_COS), are not
      hidden from it by the model itself (open3d ray casting) and lie farther than
      MISSING_DISTANCE from every data point (cKDTree).  It tells e.g. a half tube seen from
      its convex side from a cylinder, which the data->model residual alone cannot.
      MISSING_WEIGHT = 0.01 m: 10 % of the expected surface unobserved costs as much as 1 mm
      of RMS (about twice the depth noise); a correct fit misses a few % (fork occlusion,
      grazing views), a wrong closed primitive 15-30 %.  The fork itself is not modelled as
      an occluder (it hides a thin strip).
    * The food frame is exactly make_food's: ``T_fork_food = T_fork_construction @
      T_construction_food``, the latter from foods.food_from_mesh on foods' own builder.
    * Fitted sizes are physical when every extent and main size is in SIZE_LIMITS
      ([2, 150] mm); wall and tip_radius may be thinner.  No physical primitive -> ValueError.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import open3d as o3d
import trimesh
from bite_transfer_core.geometry import foods
from bite_transfer_core.geometry.foods import FOOD_TYPES, FoodModel, food_from_mesh, make_food
from scipy.optimize import least_squares
from scipy.spatial import ConvexHull, cKDTree

PRIMITIVES = {"carrot": "cylinder", "cantaloupe": "box", "celery": "half_tube", "strawberry": "teardrop"}
MIN_POINTS = 50
MAX_CLOUD_SPAN = 0.25  # [m] a food cloud wider than this is not one bite-sized item
SIZE_LIMITS = (0.002, 0.150)  # [m] physical range of each fitted extent / main size
N_FIT = 1500  # points used by the refinement
N_COARSE = 300  # points used to compare the initial orientations
F_SCALE_MM = 1.0  # soft_l1 scale [mm]
MISSING_DISTANCE = 0.002  # [m] a model sample farther than this from the data is unobserved
MISSING_WEIGHT = 0.01  # [m] score per unit missing fraction
GRAZING_COS = 0.3  # model samples viewed more obliquely than ~73 deg are not expected in the data
COARSE_KEEP = 1.5  # starts whose coarse cost is within this factor of the best are refined
COARSE_NFEV = 15  # function evaluations of a start on the coarse points
REFINE_NFEV = 25  # ... and of a refinement on N_FIT points
TIE_TOLERANCE = (0.05, 2e-5)  # (relative, [m]) scores this close to a primitive's best are ties
SHRINK = 0.01  # shrink residual per point and mm of size (a ~0.02 mm bias where the data constrain)
_FD_STEP = 1e-5  # forward-difference step (mm, rad)

_t = np.linspace(0.0, math.pi, 23)  # teardrop parameter, tip (t = 0) to round end (t = pi)
_TEAR_R = np.sin(_t) * np.sin(_t / 2.0) / (np.sin(np.linspace(0, math.pi, 12)) *
                                            np.sin(np.linspace(0, math.pi, 12) / 2.0)).max()
_TEAR_Z = (np.cos(_t) + 1.0) / 2.0  # normalised height: 1 at the tip, 0 at the round end
_TEAR_R[0] = _TEAR_R[-1] = 0.0


@dataclass(frozen=True)
class OrientedBox:
    """Oriented bounding box. T_frame_box (4, 4): box frame in the points' frame (origin at
    the box centre); extents (3,) [m] along box x, y, z with z >= x >= y (like the food frame);
    volume [m^3]."""

    T_frame_box: np.ndarray
    extents: np.ndarray
    volume: float


@dataclass(frozen=True)
class PrimitiveFit:
    """One primitive's fit. size: make_food size dict [m]; T_fork_food (4, 4) (None if the fit
    failed); rms: data->model RMS [m]; missing: unobserved model-surface fraction (None without
    view points); score = rms + MISSING_WEIGHT * missing (inf if rejected); reason: why rejected."""

    food_type: str
    primitive: str
    size: dict
    T_fork_food: np.ndarray | None
    rms: float
    missing: float | None
    score: float
    reason: str = ""


@dataclass(frozen=True)
class FoodFit:
    """The selected food geometry. size [m] (make_food keys); model: make_food(food_type, size);
    T_fork_food (4, 4): food frame in the points' frame; extents (3,) [m]; volume [m^3];
    mass [kg]; rms [m]; scores: primitive -> score [m]; candidates: primitive -> PrimitiveFit
    (rms, missing fraction, reason); obb: the cloud's OrientedBox; n_points: cloud size."""

    food_type: str
    primitive: str
    size: dict
    model: FoodModel
    T_fork_food: np.ndarray
    extents: np.ndarray
    volume: float
    mass: float
    rms: float
    scores: dict
    candidates: dict
    obb: OrientedBox
    n_points: int


# ----------------------------------------------------------------------------- input checks
def check_points(points, field: str = "points", min_points: int = MIN_POINTS) -> np.ndarray:
    try:
        p = np.asarray(points, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{field}: cannot convert to a float array ({exc})") from None
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"{field}: expected shape (N, 3), got {p.shape}")
    if len(p) < min_points:
        raise ValueError(f"{field}: need at least {min_points} points, got {len(p)}")
    if not np.all(np.isfinite(p)):
        raise ValueError(f"{field}: contains NaN or infinite values")
    return p


def _diameter(p: np.ndarray) -> float:
    """Largest distance between two points [m] (exact via the convex hull when it matters)."""
    diag = float(np.linalg.norm(p.max(axis=0) - p.min(axis=0)))
    if diag <= MAX_CLOUD_SPAN:
        return diag
    try:
        h = p[ConvexHull(p, qhull_options="QJ").vertices]
    except Exception:  # noqa: BLE001  qhull failure on degenerate input: the AABB bound
        return diag
    return float(np.sqrt(((h[:, None] - h[None]) ** 2).sum(-1).max()))


# ----------------------------------------------------------------------------- oriented box
def _open3d_box(obb) -> tuple:
    """(R (3, 3), extents (3,), centre (3,)) of an open3d OrientedBoundingBox, or Nones if degenerate."""
    r, ext, c = np.asarray(obb.R, float), np.asarray(obb.extent, float), np.asarray(obb.center, float)
    ok = (np.all(np.isfinite(r)) and np.all(np.isfinite(ext)) and np.all(np.isfinite(c)) and np.all(ext > 1e-6)
          and np.allclose(r.T @ r, np.eye(3), atol=1e-6))
    return (r, ext, c) if ok else (None, None, None)


def oriented_box(points) -> OrientedBox:
    """Minimal oriented bounding box (open3d) of points (N, 3) [m], axes ordered z >= x >= y."""
    p = check_points(points)
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(p))
    r, ext, centre = _open3d_box(cloud.get_minimal_oriented_bounding_box(robust=True))
    if r is None:  # open3d's minimal box is now and then degenerate (zero extents, "Invalid oriented
        # bounding box"): its PCA box, then a numpy PCA box
        r, ext, centre = _open3d_box(cloud.get_oriented_bounding_box(robust=True))
    if r is None:
        centre = p.mean(axis=0)
        r = np.linalg.svd(p - centre, full_matrices=False)[2].T
        local = (p - centre) @ r
        centre = centre + r @ (0.5 * (local.max(axis=0) + local.min(axis=0)))
        ext = local.max(axis=0) - local.min(axis=0)
    order = np.argsort(-ext)  # longest, second, shortest
    z_ax = r[:, order[0]] / np.linalg.norm(r[:, order[0]])
    x_ax = r[:, order[1]] - (r[:, order[1]] @ z_ax) * z_ax
    x_ax /= np.linalg.norm(x_ax)
    t = np.eye(4)
    t[:3, :3] = np.column_stack([x_ax, np.cross(z_ax, x_ax), z_ax])
    t[:3, 3] = centre
    e = ext[[order[1], order[2], order[0]]]
    return OrientedBox(t, e, float(np.prod(e)))


# ----------------------------------------------------------------------------- signed distances
def _expmap(w: np.ndarray) -> np.ndarray:
    """Rotation matrices (B, 3, 3) of rotation vectors w (B, 3) [rad] (Rodrigues)."""
    th = np.linalg.norm(w, axis=1)[:, None, None]
    k = np.zeros((len(w), 3, 3))
    k[:, 0, 1], k[:, 0, 2], k[:, 1, 2] = -w[:, 2], w[:, 1], -w[:, 0]
    k = k - k.transpose(0, 2, 1)
    safe = np.where(th < 1e-12, 1.0, th)
    a = np.where(th < 1e-12, 1.0, np.sin(safe) / safe)
    b = np.where(th < 1e-12, 0.5, (1.0 - np.cos(safe)) / safe**2)
    return np.eye(3) + a * k + b * (k @ k)


def _polyline_dist(px: np.ndarray, py: np.ndarray, vx: np.ndarray, vy: np.ndarray) -> np.ndarray:
    """Distance (B, N) from 2-D points (px, py) (B, N) to open polylines (vx, vy) (B, K)."""
    ax, ay = vx[:, None, :-1], vy[:, None, :-1]
    ex, ey = vx[:, None, 1:] - ax, vy[:, None, 1:] - ay
    wx, wy = px[..., None] - ax, py[..., None] - ay
    t = np.clip((wx * ex + wy * ey) / np.maximum(ex * ex + ey * ey, 1e-30), 0.0, 1.0)
    dx, dy = wx - t * ex, wy - t * ey
    return np.sqrt((dx * dx + dy * dy).min(-1))


def _extrude(d2: np.ndarray, d_axis: np.ndarray) -> np.ndarray:
    """SDF of a 2-D region (SDF d2) extruded along an axis (d_axis = |u| - half length)."""
    return np.hypot(np.maximum(d2, 0.0), np.maximum(d_axis, 0.0)) + np.minimum(np.maximum(d2, d_axis), 0.0)


def _sdf_cylinder(q, s):
    """Capped cone: s = (length, radius at -z, tip_radius at +z) (B, 3) [mm]."""
    ln, r0, r1 = s[:, 0:1], s[:, 1:2], s[:, 2:3]
    rad, z, h = np.hypot(q[..., 0], q[..., 1]), q[..., 2], ln / 2.0
    zero = np.zeros_like(h)
    d = _polyline_dist(rad, z, np.hstack([zero, r0, r1, zero]), np.hstack([-h, -h, h, h]))
    inside = (np.abs(z) < h) & (rad < r0 + (r1 - r0) * (z + h) / ln)
    return np.where(inside, -d, d)


def _sdf_box(q, s):
    """Trapezoidal prism: s = (bottom_width, top/bottom ratio, height, thickness) (B, 4) [mm]."""
    bw, ratio, hgt, th = s[:, 0:1] / 2.0, s[:, 1:2], s[:, 2:3], s[:, 3:4] / 2.0
    tw = bw * ratio
    ax, z = np.abs(q[..., 0]), q[..., 2]
    zero = np.zeros_like(bw)
    d = _polyline_dist(ax, z, np.hstack([zero, bw, tw, zero]), np.hstack([zero, zero, hgt, hgt]))
    inside = (z > 0) & (z < hgt) & (ax < bw + (tw - bw) * z / hgt)
    return _extrude(np.where(inside, -d, d), np.abs(q[..., 1]) - th)


def _sdf_half_tube(q, s):
    """Half annulus (y >= 0) extruded along z: s = (length, outer_radius, wall/outer_radius)."""
    ln, ro, frac = s[:, 0:1], s[:, 1:2], s[:, 2:3]
    x, y = q[..., 0], q[..., 1]
    rc, hw = ro * (1.0 - frac / 2.0), ro * frac / 2.0  # mid radius, half wall
    d_top = np.maximum(np.abs(np.hypot(x, y) - rc) - hw, -y)
    d_bot = np.hypot(y, np.maximum(np.abs(np.abs(x) - rc) - hw, 0.0))
    return _extrude(np.where(y >= 0.0, d_top, d_bot), np.abs(q[..., 2]) - ln / 2.0)


def _sdf_teardrop(q, s):
    """foods._strawberry's teardrop: s = (length, max_radius) (B, 2) [mm], round end at z = 0."""
    ln, rm = s[:, 0:1], s[:, 1:2]
    rad, z = np.hypot(q[..., 0], q[..., 1]), q[..., 2]
    d = _polyline_dist(rad, z, _TEAR_R[None] * rm, _TEAR_Z[None] * ln)
    zn = z / ln
    inside = (zn > 0) & (zn < 1) & (rad < rm * np.interp(zn, _TEAR_Z[::-1], _TEAR_R[::-1]))
    return np.where(inside, -d, d)


# ----------------------------------------------------------------------------- primitive specs
def _frame(z_ax, y_ax):
    """Rotation (3, 3) with columns x, y, z from z and y axes."""
    return np.column_stack([np.cross(y_ax, z_ax), y_ax, z_ax])


def _inits(food_type: str, c: np.ndarray, r: np.ndarray, e: np.ndarray) -> list:
    """Initial (R0 (3,3), origin (3,) [mm], sizes) of the construction frame from the oriented
    box (centre c [mm], axes r columns x, y, z, extents e [mm])."""
    bx, by, bz = r[:, 0], r[:, 1], r[:, 2]
    out = []
    if food_type == "carrot":
        out.append((r, c, [e[2], e[0] / 2, e[0] / 2]))
    elif food_type == "cantaloupe":  # widths along box z; height along box x or y, either sign
        for h_ax, t_ext, h_ext in ((bx, e[1], e[0]), (by, e[0], e[1])):
            for sg in (1.0, -1.0):
                zc = sg * h_ax
                out.append((np.column_stack([bz, np.cross(zc, bz), zc]), c - zc * h_ext / 2,
                            [e[2], 0.8, h_ext, t_ext]))
    elif food_type == "celery":  # tube axis along box z; closed (convex) side towards +-box y
        for sg in (1.0, -1.0):
            ro = max(e[0] / 2, e[1])
            out.append((_frame(bz, sg * by), c - sg * by * e[1] / 2, [e[2], ro, 0.35]))
    else:  # teardrop: tip towards +-box z
        for sg in (1.0, -1.0):
            out.append((_frame(sg * bz, by), c - sg * bz * e[2] / 2, [e[2], e[0] / 2]))
    return out


_SPECS = {  # sdf, size bounds (lower, upper) [mm or ratio], sizes under the shrink residual
    "carrot": (_sdf_cylinder, ([1.0, 0.5, 0.0], [200.0, 100.0, 100.0]), [1, 1, 1]),
    "cantaloupe": (_sdf_box, ([1.0, 0.1, 1.0, 1.0], [200.0, 1.0, 200.0, 200.0]), [1, 0, 1, 1]),
    "celery": (_sdf_half_tube, ([1.0, 1.0, 0.05], [200.0, 100.0, 0.95]), [1, 1, 0]),
    "strawberry": (_sdf_teardrop, ([1.0, 0.5], [200.0, 100.0]), [1, 1]),
}


def _size_dict(food_type: str, s: np.ndarray) -> dict:
    """make_food size dict [m] from fitted sizes s [mm / ratio]."""
    s = np.asarray(s, float)
    if food_type == "carrot":
        return {"length": s[0] / 1e3, "radius": s[1] / 1e3, "tip_radius": s[2] / 1e3}
    if food_type == "cantaloupe":
        return {"bottom_width": s[0] / 1e3, "top_width": s[0] * min(s[1], 1.0) / 1e3,
                "height": s[2] / 1e3, "thickness": s[3] / 1e3}
    if food_type == "celery":
        return {"length": s[0] / 1e3, "outer_radius": s[1] / 1e3, "wall": s[1] * s[2] / 1e3}
    return {"length": s[0] / 1e3, "max_radius": s[1] / 1e3}


def construction_to_food(food_type: str, size: dict) -> np.ndarray:
    """T_construction_food (4, 4): make_food's food frame in the frame foods.py builds the
    primitive in (the frame of the signed distances here)."""
    builder = {"carrot": foods._carrot, "cantaloupe": foods._cantaloupe, "celery": foods._celery,
               "strawberry": foods._strawberry}[food_type]
    args = [size[k] for k in foods.DEFAULT_SIZES[food_type]]
    if food_type == "carrot" and args[2] is None:
        args[2] = args[1]
    mesh = builder(*args)
    return food_from_mesh(mesh.vertices, mesh.faces, food_type).T_source_food


# ----------------------------------------------------------------------------- fitting
def _residuals(sdf, pts: np.ndarray, r0: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Signed distances (B, N) [mm] of pts (N, 3) [mm] for parameter rows x (B, 6 + k)."""
    rot = r0 @ _expmap(x[:, :3])
    local = (pts[None] - x[:, None, 3:6]) @ rot
    return sdf(local, x[:, 6:])


def _solve(sdf, bounds, shrink, pts, r0, x0, max_nfev):
    """least_squares of the signed distances plus the shrink residuals SHRINK * sqrt(N) * size
    [mm] on the sizes flagged in ``shrink`` (they only decide directions the data leave free)."""
    n = len(x0)
    lo = np.r_[np.full(6, -np.inf), bounds[0]]
    hi = np.r_[np.full(6, np.inf), bounds[1]]
    x0 = np.clip(x0, lo + 1e-9, hi - 1e-9)
    steps = np.eye(n) * _FD_STEP
    idx = 6 + np.flatnonzero(shrink)
    w = SHRINK * math.sqrt(len(pts))
    j_reg = np.zeros((len(idx), n))
    j_reg[np.arange(len(idx)), idx] = w

    def fun(x):
        return np.r_[_residuals(sdf, pts, r0, x[None])[0], w * x[idx]]

    def jac(x):
        f = _residuals(sdf, pts, r0, np.vstack([x, x + steps]))
        return np.vstack([((f[1:] - f[0]) / _FD_STEP).T, j_reg])

    res = least_squares(fun, x0, jac=jac, bounds=(lo, hi), loss="soft_l1", f_scale=F_SCALE_MM,
                        max_nfev=max_nfev, x_scale=1.0)
    res.fun = res.fun[: len(pts)]
    return res


def missing_fraction(mesh: trimesh.Trimesh, tree: cKDTree, views: np.ndarray) -> float:
    """Share of the posed model's surface that faces a camera, is not self-occluded, and has
    no data point within MISSING_DISTANCE (see module docstring)."""
    n = int(np.clip(mesh.area / 2e-6, 500, 3000))  # ~1 sample per 2 mm^2
    p, fi = trimesh.sample.sample_surface(mesh, n, seed=0)
    nrm = mesh.face_normals[fi]
    to_v = views[None, :, :] - p[:, None, :]  # (S, M, 3)
    dist = np.linalg.norm(to_v, axis=-1)
    u = to_v / dist[..., None]
    facing = np.einsum("smk,sk->sm", u, nrm) > GRAZING_COS
    si, mi = np.nonzero(facing)
    if len(si) == 0:
        return 0.0
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(np.asarray(mesh.vertices, np.float32)),
                        o3d.core.Tensor(np.asarray(mesh.faces, np.uint32)))
    rays = np.hstack([p[si] + 1e-4 * nrm[si], u[si, mi]]).astype(np.float32)
    hit = scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()
    seen = np.zeros(len(p), bool)
    seen[si[~(hit < dist[si, mi])]] = True
    if not seen.any():
        return 0.0
    d, _ = tree.query(p[seen], distance_upper_bound=MISSING_DISTANCE)
    return float(np.mean(~np.isfinite(d)))


def _evaluate(food_type, res, r0, centre, tree, views) -> tuple[PrimitiveFit, float]:
    """PrimitiveFit of a solved parameter vector, and its model volume [m^3] (inf if rejected)."""
    prim, x = PRIMITIVES[food_type], res.x
    rot = r0 @ _expmap(x[None, :3])[0]
    s = x[6:].copy()
    if food_type == "carrot" and s[2] > s[1]:  # thin end at +z (food frame convention)
        s[1], s[2] = s[2], s[1]
        rot = rot @ np.diag([1.0, -1.0, -1.0])
    rms = float(np.sqrt(np.mean(res.fun**2))) / 1e3
    size = _size_dict(food_type, s)
    t_con = np.eye(4)
    t_con[:3, :3], t_con[:3, 3] = rot, x[3:6] / 1e3 + centre
    try:
        model = make_food(food_type, size)
        t_food = t_con @ construction_to_food(food_type, size)
    except ValueError as exc:
        return PrimitiveFit(food_type, prim, size, None, rms, None, math.inf, f"make_food: {exc}"), math.inf
    main = {k: v for k, v in size.items() if k not in ("wall", "tip_radius")}
    dims = {**main, **{f"extent_{a}": float(v) for a, v in zip("xyz", model.extents)}}
    bad = [f"{k} = {1e3 * v:.1f} mm" for k, v in dims.items() if not SIZE_LIMITS[0] <= v <= SIZE_LIMITS[1]]
    if bad:
        why = f"outside [{1e3 * SIZE_LIMITS[0]:g}, {1e3 * SIZE_LIMITS[1]:g}] mm: {', '.join(bad)}"
        return PrimitiveFit(food_type, prim, size, t_food, rms, None, math.inf, why), math.inf
    missing = None
    if views is not None:
        posed = trimesh.Trimesh(model.vertices @ t_food[:3, :3].T + t_food[:3, 3], model.faces, process=False)
        missing = missing_fraction(posed, tree, views)
    score = rms + (MISSING_WEIGHT * missing if missing is not None else 0.0)
    return PrimitiveFit(food_type, prim, size, t_food, rms, missing, score), model.volume


def _fit_primitive(food_type, pts_mm, coarse_mm, box_mm, centre, tree, views) -> PrimitiveFit:
    """Fit every initial orientation (coarse, then refined) and keep the best by score; among
    near ties (within TIE_TOLERANCE) the smallest volume: a surface the data do not show
    (the hidden side of a box) is not extended into unobserved space."""
    sdf, bounds, shrink = _SPECS[food_type]
    c, r, e = box_mm
    starts = [(r0, _solve(sdf, bounds, shrink, coarse_mm, r0, np.r_[np.zeros(3), o0, s0], COARSE_NFEV))
              for r0, o0, s0 in _inits(food_type, c, r, e)]
    cut = COARSE_KEEP * min(res.cost for _, res in starts)
    fits = [_evaluate(food_type, _solve(sdf, bounds, shrink, pts_mm, r0, res.x, REFINE_NFEV), r0, centre, tree, views)
            for r0, res in starts if res.cost <= cut]
    best = min(f.score for f, _ in fits)
    tol = TIE_TOLERANCE[0] * best + TIE_TOLERANCE[1]
    return min(fits, key=lambda fv: (fv[0].score > best + tol, fv[1], fv[0].score))[0]


def fit_food(points, view_points=None, food_types=FOOD_TYPES, density: float = 1000.0) -> FoodFit:
    """Fit the food primitives to a cloud and return the best one.

    points: (N, 3) [m] food surface points in the fork_tip frame, N >= 50, < 0.25 m across.
    view_points: optional (M, 3) [m] camera centres in the same frame (enables the
        completeness term of the score, see the module docstring).
    food_types: candidate food types (default all of FOOD_TYPES; a single name is accepted).
    density: [kg/m^3] for the mass.
    Raises ValueError naming the field for bad input, and "fit: ..." when no primitive gives a
    physical size.
    """
    p = check_points(points)
    span = _diameter(p)
    if span > MAX_CLOUD_SPAN:
        raise ValueError(f"points: cloud is {span:.3f} m across, more than {MAX_CLOUD_SPAN} m (not one food item)")
    views = None
    if view_points is not None:
        views = check_points(view_points, "view_points", 1)
    types = (food_types,) if isinstance(food_types, str) else tuple(food_types)
    if not types:
        raise ValueError("food_types: at least one food type is needed")
    for ft in types:
        if ft not in PRIMITIVES:
            raise ValueError(f"food_types: unknown food type {ft!r}; expected some of {FOOD_TYPES}")
    try:
        density = float(density)
    except (TypeError, ValueError):
        raise ValueError(f"density: must be a number, got {density!r}") from None
    if not math.isfinite(density) or density <= 0:
        raise ValueError(f"density: must be positive and finite, got {density!r}")

    rng = np.random.default_rng(0)
    sub = p[rng.choice(len(p), N_FIT, replace=False)] if len(p) > N_FIT else p
    obb = oriented_box(sub)
    centre = obb.T_frame_box[:3, 3].copy()
    pts_mm = (sub - centre) * 1e3
    coarse = pts_mm[rng.choice(len(pts_mm), N_COARSE, replace=False)] if len(pts_mm) > N_COARSE else pts_mm
    box_mm = (np.zeros(3), obb.T_frame_box[:3, :3], obb.extents * 1e3)
    tree = cKDTree(p) if views is not None else None
    cands = {}
    for ft in types:
        try:
            cands[PRIMITIVES[ft]] = _fit_primitive(ft, pts_mm, coarse, box_mm, centre, tree, views)
        except (ValueError, np.linalg.LinAlgError) as exc:
            cands[PRIMITIVES[ft]] = PrimitiveFit(ft, PRIMITIVES[ft], {}, None, math.inf, None, math.inf, str(exc))
    best = min(cands.values(), key=lambda f: f.score)
    if not math.isfinite(best.score):
        why = "; ".join(f"{f.primitive}: {f.reason}" for f in cands.values())
        raise ValueError(f"fit: no primitive gives a physical result ({why})")
    model = make_food(best.food_type, best.size)
    return FoodFit(best.food_type, best.primitive, dict(best.size), model, best.T_fork_food,
                   model.extents.copy(), model.volume, density * model.volume, best.rms,
                   {k: f.score for k, f in cands.items()}, cands, obb, len(p))


if __name__ == "__main__":  # benchmark: python -m bite_transfer_perception.food_fit
    rng = np.random.default_rng(1)
    for ft in FOOD_TYPES:
        m = make_food(ft)
        pts, fi = trimesh.sample.sample_surface(m.mesh, 6000, seed=1)
        keep = m.mesh.face_normals[fi] @ np.array([0.3, 0.9, 0.3]) > -0.3  # a partial view
        cloud = pts[keep][:2500] + rng.normal(0, 5e-4, (min(2500, keep.sum()), 3))
        t0 = time.perf_counter()
        fit = fit_food(cloud)
        print(f"{ft:11s} -> {fit.food_type:11s} {len(cloud)} pts {time.perf_counter() - t0:.2f} s "
              f"extents {np.round(fit.extents * 1e3, 1)} mm (true {np.round(m.extents * 1e3, 1)}), "
              f"rms {fit.rms * 1e3:.2f} mm")
