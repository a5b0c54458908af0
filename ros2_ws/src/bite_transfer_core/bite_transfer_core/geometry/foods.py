"""Food geometry models: the mesh M of the paper (Sections III-A/B, Eq. 9, Appendix A).

The four food types of the user study ("carrot", "cantaloupe", "celery", "strawberry") are
built procedurally as small watertight triangle meshes; perceived meshes go through
:func:`food_from_mesh`.

Food frame convention (ARCHITECTURE.md "Frames and units", relied on by other modules):
    * origin at the volume centroid (centre of mass for uniform density);
    * axes along the principal axes of inertia, ordered by the mesh's extent along them:
      the LONGEST extent is along food +z, the second-longest along +x, the shortest
      along +y (right-handed).  E.g. the carrot's long axis is food z, its tip (the
      ``tip_radius`` end) at +z; see :func:`make_food` for each type.
    * Where principal moments are degenerate (bodies of revolution) the axes already
      aligned with the construction frame are kept, so the built-in foods have a
      deterministic frame.
Units: m, m^3.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import trimesh

FOOD_TYPES = ("carrot", "cantaloupe", "celery", "strawberry")

DEFAULT_SIZES = {
    "carrot": {"length": 0.06, "radius": 0.009, "tip_radius": None},  # None -> = radius
    "cantaloupe": {"bottom_width": 0.04, "top_width": 0.025, "height": 0.02, "thickness": 0.015},
    "celery": {"length": 0.06, "outer_radius": 0.009, "wall": 0.003},
    "strawberry": {"length": 0.035, "max_radius": 0.012},
}

_SEGMENTS = {"carrot": 16, "celery": 10, "strawberry": 14}


def validate_mesh(vertices, faces, field_name: str = "mesh") -> tuple[np.ndarray, np.ndarray]:
    """Check a triangle mesh; return (vertices (V,3) float, faces (F,3) int64).

    Raises ValueError naming ``field_name`` for: empty arrays, bad shapes, NaN/inf, face
    indices out of range, a mesh that is not watertight, or non-positive volume.
    """
    try:
        v = np.asarray(vertices, dtype=float)
        f = np.asarray(faces)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{field_name}: cannot convert to arrays ({exc})") from None
    if v.size == 0 or f.size == 0:
        raise ValueError(f"{field_name}: empty mesh ({v.size // 3 if v.ndim else 0} vertices, "
                         f"{f.size // 3 if f.ndim else 0} faces)")
    if v.ndim != 2 or v.shape[1] != 3:
        raise ValueError(f"{field_name}.vertices: expected shape (V, 3), got {v.shape}")
    if f.ndim != 2 or f.shape[1] != 3:
        raise ValueError(f"{field_name}.faces: expected shape (F, 3), got {f.shape}")
    if not np.all(np.isfinite(v)):
        raise ValueError(f"{field_name}.vertices: contains NaN or infinite values")
    if not np.issubdtype(f.dtype, np.integer):
        if not np.all(np.isfinite(f)) or np.any(f != np.round(f)):
            raise ValueError(f"{field_name}.faces: indices must be integers")
    f = f.astype(np.int64)
    if f.min() < 0 or f.max() >= len(v):
        raise ValueError(f"{field_name}.faces: index out of range [0, {len(v) - 1}] "
                         f"(min {f.min()}, max {f.max()})")
    mesh = trimesh.Trimesh(v, f, process=False)
    if not mesh.is_watertight:
        raise ValueError(f"{field_name}: mesh is not watertight")
    vol = float(mesh.volume)
    if not vol > 0.0:
        raise ValueError(f"{field_name}: mesh volume must be positive (got {vol:.3g} m^3; "
                         "inverted or degenerate mesh)")
    return v, f


@dataclass
class FoodModel:
    """A food item's watertight mesh in its food frame (see module docstring).

    vertices: (V, 3) float [m]; faces: (F, 3) int (outward, counter-clockwise).
    T_source_food: (4, 4) pose of the food frame in the frame the source mesh was given in
        (identity for meshes already in a food frame); lets callers re-express poses, e.g.
        after :func:`~bite_transfer_core.geometry.cut.bite`.
    """

    food_type: str
    vertices: np.ndarray
    faces: np.ndarray
    T_source_food: np.ndarray = field(default_factory=lambda: np.eye(4))

    def __post_init__(self):
        self.vertices, self.faces = validate_mesh(self.vertices, self.faces, f"{self.food_type}.mesh")

    @cached_property
    def mesh(self) -> trimesh.Trimesh:
        """The (cached) trimesh of the food in its frame."""
        return trimesh.Trimesh(self.vertices, self.faces, process=False)

    @cached_property
    def volume(self) -> float:
        """Volume V_i [m^3] (Eq. 9)."""
        return float(self.mesh.volume)

    @cached_property
    def extents(self) -> np.ndarray:
        """(3,) axis-aligned extents [m] in the food frame (z >= x >= y by convention)."""
        return self.vertices.max(axis=0) - self.vertices.min(axis=0)

    @cached_property
    def edges(self) -> np.ndarray:
        """(E, 2) unique edges (vertex index pairs), used by the projection check."""
        return np.asarray(self.mesh.edges_unique, dtype=np.int64)

    @cached_property
    def triangles(self) -> np.ndarray:
        """(F, 3, 3) triangle corner coordinates in the food frame [m]."""
        return self.vertices[self.faces]


# ----------------------------------------------------------------------------- framing
def _principal_frame(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centroid (3,) and rotation R (3,3) whose columns are the food x, y, z axes."""
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    centroid = np.asarray(mesh.center_mass, dtype=float)
    inertia = np.asarray(mesh.moment_inertia, dtype=float)  # about the centre of mass
    scale = max(np.abs(np.diag(inertia)).max(), 1e-300)
    off = inertia - np.diag(np.diag(inertia))
    if np.abs(off).max() <= 1e-9 * scale:
        axes = np.eye(3)  # already principal: keep the construction axes (deterministic)
    else:
        _, axes = np.linalg.eigh(inertia)
        # deterministic sign: the largest component of each axis positive
        for k in range(3):
            j = np.argmax(np.abs(axes[:, k]))
            if axes[j, k] < 0:
                axes[:, k] *= -1.0
    local = (vertices - centroid) @ axes
    ext = local.max(axis=0) - local.min(axis=0)
    # stable order, ties resolved by original axis order (z, x, y preference)
    pref = np.array([1, 2, 0])  # tie-break: prefer original z for "longest", then x
    order = sorted(range(3), key=lambda k: (-round(ext[k] / max(ext.max(), 1e-300), 9), pref[k]))
    z_ax, x_ax = axes[:, order[0]], axes[:, order[1]]
    y_ax = np.cross(z_ax, x_ax)
    r = np.stack([x_ax, y_ax, z_ax], axis=1)
    return centroid, r


def _reframe(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Vertices expressed in the canonical food frame, and T_source_food (4,4)."""
    c, r = _principal_frame(vertices, faces)
    t = np.eye(4)
    t[:3, :3] = r
    t[:3, 3] = c
    return (vertices - c) @ r, t


# ----------------------------------------------------------------------------- builders
def _revolve(radius_height: np.ndarray, sections: int) -> trimesh.Trimesh:
    """Surface of revolution about z of a profile (n,2) of (radius, z), poles at r = 0."""
    mesh = trimesh.creation.revolve(radius_height, sections=sections)
    return mesh


def _carrot(length, radius, tip_radius) -> trimesh.Trimesh:
    h = length / 2.0
    if tip_radius > 0:
        prof = np.array([[0.0, -h], [radius, -h], [tip_radius, h], [0.0, h]])
    else:
        prof = np.array([[0.0, -h], [radius, -h], [0.0, h]])
    return _revolve(prof, _SEGMENTS["carrot"])


def _cantaloupe(bottom_width, top_width, height, thickness) -> trimesh.Trimesh:
    # trapezoid in the (x, z) plane: bottom edge along x at z = 0, extruded along y
    bw, tw, t = bottom_width / 2.0, top_width / 2.0, thickness / 2.0
    xz = np.array([[-bw, 0.0], [bw, 0.0], [tw, height], [-tw, height]])
    v = np.concatenate([np.column_stack([xz[:, 0], np.full(4, -t), xz[:, 1]]),
                        np.column_stack([xz[:, 0], np.full(4, t), xz[:, 1]])])
    f = np.array([[0, 1, 2], [0, 2, 3],           # y = -t cap
                  [4, 6, 5], [4, 7, 6],           # y = +t cap
                  [0, 4, 5], [0, 5, 1], [1, 5, 6], [1, 6, 2],
                  [2, 6, 7], [2, 7, 3], [3, 7, 4], [3, 4, 0]])
    mesh = trimesh.Trimesh(v, f, process=False)
    mesh.fix_normals()
    return mesh


def _celery(length, outer_radius, wall) -> trimesh.Trimesh:
    # half annulus in the (x, y) plane (y >= 0), extruded along z
    n = _SEGMENTS["celery"]
    ang = np.linspace(0.0, math.pi, n + 1)
    ri = outer_radius - wall
    outer = np.column_stack([outer_radius * np.cos(ang), outer_radius * np.sin(ang)])
    inner = np.column_stack([ri * np.cos(ang), ri * np.sin(ang)])
    ring = np.concatenate([outer, inner])  # indices: outer 0..n, inner n+1..2n+1
    m = len(ring)
    h = length / 2.0
    v = np.concatenate([np.column_stack([ring, np.full(m, -h)]), np.column_stack([ring, np.full(m, h)])])
    faces = []
    for k in range(n):
        o0, o1, i0, i1 = k, k + 1, n + 1 + k, n + 2 + k
        faces += [[o0, i1, o1], [o0, i0, i1]]                              # bottom cap (z = -h)
        faces += [[o0 + m, o1 + m, i1 + m], [o0 + m, i1 + m, i0 + m]]      # top cap (z = +h)
        faces += [[o0, o1, o1 + m], [o0, o1 + m, o0 + m]]                  # outer wall
        faces += [[i0, i1 + m, i1], [i0, i0 + m, i1 + m]]                  # inner wall
    # the two flat strips at angle 0 and pi
    for o, i in ((0, n + 1), (n, 2 * n + 1)):
        faces += [[o, i, i + m], [o, i + m, o + m]]
    mesh = trimesh.Trimesh(v, np.array(faces), process=False)
    mesh.fix_normals()
    return mesh


def _strawberry(length, max_radius) -> trimesh.Trimesh:
    # teardrop r = sin t * sin(t/2), z = cos t (t in [0, pi]): pointed at t = 0 (+z), round at -z
    t = np.linspace(0.0, math.pi, 12)
    r = np.sin(t) * np.sin(t / 2.0)
    z = np.cos(t)
    r = r / r.max() * max_radius
    z = (z - z.min()) / (z.max() - z.min()) * length
    r[0] = r[-1] = 0.0
    prof = np.column_stack([r, z])[::-1]  # from the round end (z = 0) to the tip (z = length)
    return _revolve(prof, _SEGMENTS["strawberry"])


def _size_value(size: dict, key: str, default):
    v = size.get(key, default)
    if v is None:
        return None
    try:
        v = float(v)
    except (TypeError, ValueError):
        raise ValueError(f"size.{key}: must be a number, got {v!r}") from None
    if not math.isfinite(v) or v <= 0:
        raise ValueError(f"size.{key}: must be positive and finite, got {v!r}")
    return v


def make_food(food_type: str, size: dict | None = None, scale=(1.0, 1.0, 1.0)) -> FoodModel:
    """Build one of the paper's food types as a watertight mesh in the food frame.

    food_type: one of ``FOOD_TYPES``.
    size: overrides of ``DEFAULT_SIZES[food_type]`` [m]:
        carrot: length (along z), radius (at -z end), tip_radius (at +z end; default = radius,
            i.e. a plain cylinder; 0 gives a cone);
        cantaloupe: bottom_width (food z), top_width, height (food x), thickness (food y):
            a trapezoidal prism (melon slice);
        celery: length (z), outer_radius, wall: half a cylindrical tube; the half-annulus
            spans food x, its cut (open) side faces food -y;
        strawberry: length (z), max_radius: teardrop of revolution, pointed tip at +z.
    scale: (3,) per-axis factors applied in the (canonical) food frame; the result is
        re-centred and re-aligned (so the longest axis is again z).
    Raises ValueError naming the field for unknown types, unknown keys, non-positive sizes.
    """
    if food_type not in FOOD_TYPES:
        raise ValueError(f"food_type: unknown food type {food_type!r}; expected one of {FOOD_TYPES}")
    size = {} if size is None else dict(size)
    defaults = DEFAULT_SIZES[food_type]
    unknown = set(size) - set(defaults)
    if unknown:
        raise ValueError(f"size.{sorted(unknown)[0]}: unknown size key for {food_type} "
                         f"(expected {sorted(defaults)})")
    s = np.asarray(scale, dtype=float).reshape(-1)
    if s.shape != (3,):
        raise ValueError(f"scale: expected 3 values, got shape {s.shape}")
    if not np.all(np.isfinite(s)) or np.any(s <= 0):
        raise ValueError(f"scale: must be positive and finite, got {s.tolist()}")
    tip_in = size.pop("tip_radius", None) if food_type == "carrot" else None
    vals = {k: _size_value(size, k, d) for k, d in defaults.items() if k != "tip_radius"}
    if food_type == "carrot":
        tip = vals["radius"]
        if tip_in is not None:
            try:
                tip = float(tip_in)
            except (TypeError, ValueError):
                raise ValueError(f"size.tip_radius: must be a number, got {tip_in!r}") from None
            if not math.isfinite(tip) or tip < 0:
                raise ValueError(f"size.tip_radius: must be non-negative and finite, got {tip_in!r}")
        mesh = _carrot(vals["length"], vals["radius"], tip)
    elif food_type == "cantaloupe":
        if vals["top_width"] > vals["bottom_width"]:
            raise ValueError("size.top_width: must not exceed bottom_width")
        mesh = _cantaloupe(vals["bottom_width"], vals["top_width"], vals["height"], vals["thickness"])
        # construction: widths along x, height along z -> canonical frame permutes them
    elif food_type == "celery":
        if vals["wall"] >= vals["outer_radius"]:
            raise ValueError("size.wall: must be smaller than outer_radius")
        mesh = _celery(vals["length"], vals["outer_radius"], vals["wall"])
    else:
        mesh = _strawberry(vals["length"], vals["max_radius"])
    v, f = np.asarray(mesh.vertices, float), np.asarray(mesh.faces, np.int64)
    v, _ = _reframe(v, f)
    if not np.allclose(s, 1.0):
        v = v * s
        v, _ = _reframe(v, f)
    food = FoodModel(food_type, v, f)
    assert food.mesh.is_watertight and food.volume > 0
    return food


def food_from_mesh(vertices, faces, food_type: str = "custom") -> FoodModel:
    """Validate an arbitrary (e.g. perceived) mesh and re-express it in the food frame.

    vertices (V,3) [m], faces (F,3) in any source frame.  The returned model's
    ``T_source_food`` (4,4) is the food frame's pose in that source frame, so a pose on
    the fork given for the source frame becomes ``T_fork_food = T_fork_source @ T_source_food``.
    """
    v, f = validate_mesh(vertices, faces, "mesh")
    # trimesh's volume sign depends on winding: validate_mesh rejected inverted meshes
    v_food, t = _reframe(v, f)
    return FoodModel(str(food_type), v_food, f, T_source_food=t)


# ----------------------------------------------------------------------------- manifold glue
def to_manifold(vertices: np.ndarray, faces: np.ndarray):
    """A manifold3d.Manifold from a watertight mesh (float64)."""
    import manifold3d

    mesh = manifold3d.Mesh64(vert_properties=np.ascontiguousarray(vertices, dtype=np.float64),
                             tri_verts=np.ascontiguousarray(faces, dtype=np.uint64))
    return manifold3d.Manifold(mesh)


def from_manifold(man) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (V,3) float, faces (F,3) int64) of a manifold3d.Manifold."""
    m = man.to_mesh64()
    v = np.asarray(m.vert_properties, dtype=float)[:, :3]
    f = np.asarray(m.tri_verts, dtype=np.int64)
    return v, f
