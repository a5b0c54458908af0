"""Elliptical-tube mouth model (paper Section III-B "Sampling Food Objects with Projection",
Fig. 2 mouth mesh M_m with dims d_m; ARCHITECTURE.md "Frames and units").

Mouth frame: origin at the mouth centre on the face plane, +z out of the mouth toward the
robot (into the mouth is -z), +y up, +x = y cross z.  The cavity is a rigid elliptical
tube: full axes ``width`` along x and ``height`` along y (semi-axes width/2, height/2),
from the face plane z = 0 back to z = -depth, closed there.  Everything at z < 0 outside
the cavity is the person (face/head); everything at z >= 0 is free space.
Units: m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import trimesh

ELLIPSE_SEGMENTS = 128


@dataclass(frozen=True)
class MouthModel:
    """Mouth cavity: ``width``, ``height`` (full ellipse axes) and ``depth`` [m]."""

    width: float
    height: float
    depth: float

    def __post_init__(self):
        for name in ("width", "height", "depth"):
            v = getattr(self, name)
            try:
                fv = float(v)
            except (TypeError, ValueError):
                raise ValueError(f"mouth.{name}: must be a number, got {v!r}") from None
            if not math.isfinite(fv) or fv <= 0:
                raise ValueError(f"mouth.{name}: must be positive and finite, got {v!r}")
            object.__setattr__(self, name, fv)

    @classmethod
    def from_params(cls, params) -> MouthModel:
        """From a PlannerParams (mouth_width, mouth_height, mouth_depth)."""
        return cls(params.mouth_width, params.mouth_height, params.mouth_depth)

    @property
    def semi_axes(self) -> tuple[float, float]:
        """(a, b) = (width/2, height/2) [m]."""
        return self.width / 2.0, self.height / 2.0

    def inside_ellipse(self, xy, margin: float = 0.0) -> np.ndarray:
        """xy (..., 2) -> bool (...): inside the cross-section shrunk by ``margin`` [m]."""
        xy = np.asarray(xy, dtype=float)
        a, b = self.semi_axes
        a, b = a - margin, b - margin
        if a <= 0 or b <= 0:
            return np.zeros(xy.shape[:-1], dtype=bool)
        return (xy[..., 0] / a) ** 2 + (xy[..., 1] / b) ** 2 <= 1.0

    def inside_cavity(self, points, margin: float = 0.0) -> np.ndarray:
        """points (..., 3) -> bool (...): z <= 0, inside the ellipse and z >= -depth (+margin)."""
        p = np.asarray(points, dtype=float)
        z = p[..., 2]
        return (z <= 0.0) & (z >= -self.depth + margin) & self.inside_ellipse(p[..., :2], margin)

    def colliding_points(self, points) -> np.ndarray:
        """points (..., 3) -> bool (...): point lies in the person (z < 0, outside the cavity)."""
        p = np.asarray(points, dtype=float)
        return (p[..., 2] < 0.0) & ~self.inside_cavity(p)

    # ------------------------------------------------------------------------- meshes
    def _ellipse_polygon(self, segments: int) -> np.ndarray:
        """(segments, 2) polygon approximating the ellipse with equal area."""
        a, b = self.semi_axes
        ang = np.linspace(0.0, 2 * math.pi, segments, endpoint=False)
        # scale so the polygon has the ellipse's area (halves the max radial error)
        k = math.sqrt(math.pi / (segments / 2.0 * math.sin(2 * math.pi / segments)))
        return np.column_stack([k * a * np.cos(ang), k * b * np.sin(ang)])

    def tube_mesh(self, segments: int = 64) -> trimesh.Trimesh:
        """The cavity wall (open at z = 0, closed at z = -depth) for drawing; normals inward."""
        poly = self._ellipse_polygon(segments)
        n = len(poly)
        v = np.concatenate([np.column_stack([poly, np.zeros(n)]),
                            np.column_stack([poly, np.full(n, -self.depth)]),
                            [[0.0, 0.0, -self.depth]]])
        faces = []
        for k in range(n):
            k1 = (k + 1) % n
            faces += [[k, k1, n + k1], [k, n + k1, n + k]]
            faces += [[n + k, n + k1, 2 * n]]
        return trimesh.Trimesh(v, np.array(faces), process=False)

    def obstacle_mesh(self, extent: float = 0.5, thickness: float = 0.3,
                      segments: int = ELLIPSE_SEGMENTS) -> trimesh.Trimesh:
        """Watertight face slab (x, y in [-extent/2, extent/2], z in [-thickness, 0]) minus
        the cavity, by a manifold3d boolean difference.  Used by the exact (fcl) check."""
        import manifold3d

        if thickness <= self.depth:
            raise ValueError(f"thickness: must exceed the mouth depth {self.depth}")
        slab = manifold3d.Manifold.cube((extent, extent, thickness), center=True).translate(
            (0.0, 0.0, -thickness / 2.0))
        poly = self._ellipse_polygon(segments)
        cs = manifold3d.CrossSection([poly.astype(np.float64)])
        cut_h = self.depth + 0.01  # pokes through the face plane
        cavity = manifold3d.Manifold.extrude(cs, cut_h).translate((0.0, 0.0, -self.depth))
        solid = slab - cavity
        m = solid.to_mesh64()
        v = np.asarray(m.vert_properties, dtype=float)[:, :3]
        f = np.asarray(m.tri_verts, dtype=np.int64)
        mesh = trimesh.Trimesh(v, f, process=False)
        assert mesh.is_watertight, "mouth obstacle mesh is not watertight"
        return mesh
