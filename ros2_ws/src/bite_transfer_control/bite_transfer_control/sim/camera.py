"""The fake hardware's RGB-D camera: a pinhole model and its PyBullet (OpenGL) matrices.

Model.  A pinhole camera with intrinsics K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] [px] in the
OpenCV convention: pixel (col u, row v) has its centre at the integer coordinates (u, v), the
image spans u in [-0.5, W - 0.5], and a point (X, Y, Z) in the optical frame
(``camera_color_optical_frame``: +z forward along the optical axis, +x right, +y down) lands at
u = fx X / Z + cx, v = fy Y / Z + cy.  Depth is Z [m] (along the optical axis, not along the
ray), as a RealSense publishes it and as ``sensor_msgs/Image`` 32FC1 depth carries it.

PyBullet wants an OpenGL view matrix (the eye frame looks along -z with +y up: the optical
frame turned by pi about x) and a projection matrix, both flattened column-major (16 floats).
PyBullet's TinyRenderer samples each pixel at integer screen coordinates in a bottom-up frame:
column c at NDC x = -1 + 2 c / W and row r (from the top) at NDC y = 1 - 2 (r + 1) / H, i.e. at a
pixel corner, not its centre.  ``projection_matrix`` makes those samples fall exactly on the
pixel centres of the model, principal point included (a sphere's image centroid lies within
0.1 px of ``project`` of its centre, test_sim_camera.py):

    P_gl = [[2 fx / W, 0, (W - 2 cx) / W, 0],
            [0, 2 fy / H, (2 cy + 2 - H) / H, 0],
            [0, 0, -(f + n) / (f - n), -2 f n / (f - n)],
            [0, 0, -1, 0]]

(n = near, f = far [m]), so fx = P_gl[0, 0] W / 2 and fy = P_gl[1, 1] H / 2.  (A renderer that
samples pixel centres would need (W - 2 cx - 1) / W and (2 cy + 1 - H) / H.)  The depth buffer
value d in [0, 1] gives Z = f n / (f - (f - n) d) (``depth_from_buffer``); a pixel that sees
nothing reads d = 1, i.e. Z = far.

The default camera (``DEFAULT_CAMERA``) is a fixed external RGB-D camera like a RealSense D435's
colour stream (640x480, fx = fy = 615 px, principal point at the image centre (319.5, 239.5),
a 55 x 43 deg field of view), on a post beside and behind the robot at the person's left,
(0.10, -0.36, 0.60) m in ``base``, looking at (0.55, 0, 0.56) with no roll.  It sees the food on
the fork near the home pose (tips at about (0.50, 0, 0.62), 0.54 m away, pixel (283, 176)) and
the person's face (mouth at (0.60, 0, 0.50), 0.62 m away, pixel (350, 296), seen 37 deg off the
face's normal: 36 deg of yaw, 9 deg from above).  Why this low: the fork points at the mouth
from 10 cm in front of the face and 12 cm above the mouth, so from a camera higher up (at
(0.15, -0.30, 0.70)) the food's image lies on the temple by the eye and the landmark model's
mouth lands 3.0-4.4 mm from the truth (three head poses); from here the food's image lies on the
cap, above the brows, and the error is 1.1-2.5 mm (test_sim_camera.py).

Units: m, px.  Poses are (4, 4) homogeneous transforms; ``T_base_camera`` is the optical
frame in ``base``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from bite_transfer_core.frames import (
    CAMERA_FRAME,
    DEFAULT_CAMERA_POSITION,
    DEFAULT_CAMERA_TARGET,
    DEFAULT_T_BASE_CAMERA,
)
from bite_transfer_core.transforms import look_at

__all__ = ["CAMERA_FRAME", "DEFAULT_CAMERA", "DEFAULT_CAMERA_POSITION", "DEFAULT_CAMERA_TARGET", "CameraModel",
           "look_at"]

# the OpenGL eye frame (-z forward, +y up) in the optical frame (+z forward, +y down)
_T_OPTICAL_GL = np.diag([1.0, -1.0, -1.0, 1.0])

_MAX_PIXELS = 8192  # per side: far beyond any real colour stream


@dataclass(frozen=True, eq=False)
class CameraModel:
    """A pinhole RGB-D camera (colour and depth registered: one model for both).

    width, height [px]; fx, fy, cx, cy [px] (OpenCV convention, see the module docstring);
    near, far [m]: the clip planes of the renderer (depth beyond ``far`` reads ``far``);
    T_base_camera (4, 4): the optical frame (``frame_id``) in ``base``.
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    near: float
    far: float
    T_base_camera: np.ndarray = field(repr=False)
    frame_id: str = CAMERA_FRAME

    def __post_init__(self):
        for name in ("width", "height"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not 1 <= v <= _MAX_PIXELS:
                raise ValueError(f"CameraModel.{name}: need an integer in [1, {_MAX_PIXELS}] px, got {v!r}")
            object.__setattr__(self, name, int(v))
        for name in ("fx", "fy", "cx", "cy", "near", "far"):
            v = getattr(self, name)
            try:
                fv = float(v)
            except (TypeError, ValueError):
                raise ValueError(f"CameraModel.{name}: need a number, got {v!r}") from None
            if not np.isfinite(fv):
                raise ValueError(f"CameraModel.{name}: need a finite number, got {v!r}")
            object.__setattr__(self, name, fv)
        for name in ("fx", "fy"):
            if getattr(self, name) <= 0.0:
                raise ValueError(f"CameraModel.{name}: the focal length must be > 0 px, got {getattr(self, name)}")
        if not -0.5 <= self.cx <= self.width - 0.5:
            raise ValueError(f"CameraModel.cx: the principal point must lie in the image, [-0.5, {self.width - 0.5}] "
                             f"px, got {self.cx}")
        if not -0.5 <= self.cy <= self.height - 0.5:
            raise ValueError(f"CameraModel.cy: the principal point must lie in the image, [-0.5, {self.height - 0.5}] "
                             f"px, got {self.cy}")
        if not self.near > 0.0:
            raise ValueError(f"CameraModel.near: need a clip distance > 0 m, got {self.near}")
        if not self.far > self.near:
            raise ValueError(f"CameraModel.far: need far > near ({self.near} m), got {self.far}")
        if self.far / self.near > 1e5:
            raise ValueError(f"CameraModel: far / near = {self.far / self.near:.3g} exceeds 1e5: the depth buffer "
                             "would lose its precision; raise near or lower far")
        try:
            t = np.array(self.T_base_camera, dtype=float)
        except (TypeError, ValueError):
            raise ValueError("CameraModel.T_base_camera: need a (4, 4) transform") from None
        if t.shape != (4, 4) or not np.all(np.isfinite(t)):
            raise ValueError(f"CameraModel.T_base_camera: need a finite (4, 4) transform, got shape {t.shape}")
        r = t[:3, :3]
        if (not np.allclose(r.T @ r, np.eye(3), atol=1e-6) or abs(np.linalg.det(r) - 1.0) > 1e-6
                or not np.allclose(t[3], (0.0, 0.0, 0.0, 1.0))):
            raise ValueError("CameraModel.T_base_camera: the rotation must be orthonormal with det +1 and the last "
                             "row (0, 0, 0, 1)")
        t.setflags(write=False)
        object.__setattr__(self, "T_base_camera", t)
        if not isinstance(self.frame_id, str) or not self.frame_id:
            raise ValueError("CameraModel.frame_id: need a non-empty frame id")

    # --- matrices -------------------------------------------------------------------------
    @property
    def K(self) -> np.ndarray:
        """(3, 3) intrinsic matrix [px] (CameraInfo.k)."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def P(self) -> np.ndarray:
        """(3, 4) projection matrix K [I | 0] of a monocular camera [px] (CameraInfo.p)."""
        return np.hstack([self.K, np.zeros((3, 1))])

    @property
    def T_camera_base(self) -> np.ndarray:
        """(4, 4) base in the optical frame."""
        t = np.eye(4)
        r = self.T_base_camera[:3, :3]
        t[:3, :3] = r.T
        t[:3, 3] = -r.T @ self.T_base_camera[:3, 3]
        return t

    def view_matrix(self) -> list[float]:
        """PyBullet's view matrix: the OpenGL eye frame's inverse pose, 16 floats column-major."""
        t_gl_base = _T_OPTICAL_GL @ self.T_camera_base  # _T_OPTICAL_GL is its own inverse
        return [float(x) for x in t_gl_base.flatten(order="F")]

    def projection_matrix_gl(self) -> np.ndarray:
        """(4, 4) OpenGL projection matrix for TinyRenderer (row-major; see the module docstring)."""
        w, h, n, f = self.width, self.height, self.near, self.far
        return np.array([
            [2.0 * self.fx / w, 0.0, (w - 2.0 * self.cx) / w, 0.0],
            [0.0, 2.0 * self.fy / h, (2.0 * self.cy + 2.0 - h) / h, 0.0],
            [0.0, 0.0, -(f + n) / (f - n), -2.0 * f * n / (f - n)],
            [0.0, 0.0, -1.0, 0.0],
        ])

    def projection_matrix(self) -> list[float]:
        """PyBullet's projection matrix: ``projection_matrix_gl()`` as 16 floats column-major."""
        return [float(x) for x in self.projection_matrix_gl().flatten(order="F")]

    # --- images -----------------------------------------------------------------------------
    def depth_from_buffer(self, zbuf) -> np.ndarray:
        """Depth image (H, W) float32 [m] along the optical axis from the renderer's depth buffer
        ``zbuf`` (H, W) (or H*W values) in [0, 1]: Z = far near / (far - (far - near) d)."""
        d = np.asarray(zbuf, dtype=np.float64).reshape(self.height, self.width)
        n, f = self.near, self.far
        return (f * n / (f - (f - n) * d)).astype(np.float32)

    def deproject(self, u, v, depth) -> np.ndarray:
        """Points (..., 3) [m] in the optical frame seen at pixels (u, v) [px] with depth Z [m]
        (along the optical axis); u, v, depth broadcast against each other."""
        u = np.asarray(u, dtype=float)
        v = np.asarray(v, dtype=float)
        z = np.asarray(depth, dtype=float)
        u, v, z = np.broadcast_arrays(u, v, z)
        return np.stack([(u - self.cx) / self.fx * z, (v - self.cy) / self.fy * z, z], axis=-1)

    def deproject_image(self, depth) -> np.ndarray:
        """Point image (H, W, 3) [m] in the optical frame from a depth image (H, W) [m]."""
        depth = np.asarray(depth, dtype=float).reshape(self.height, self.width)
        v, u = np.mgrid[0:self.height, 0:self.width]
        return self.deproject(u, v, depth)

    def to_base(self, points_camera) -> np.ndarray:
        """Points (..., 3) [m] from the optical frame to ``base``."""
        pts = np.asarray(points_camera, dtype=float)
        return pts @ self.T_base_camera[:3, :3].T + self.T_base_camera[:3, 3]

    def to_camera(self, points_base) -> np.ndarray:
        """Points (..., 3) [m] from ``base`` to the optical frame."""
        pts = np.asarray(points_base, dtype=float)
        r = self.T_base_camera[:3, :3]
        return (pts - self.T_base_camera[:3, 3]) @ r

    def project(self, points_base) -> np.ndarray:
        """Pixels (..., 2) (u, v) [px] of points (..., 3) [m] in ``base``; NaN for points at or behind
        the camera (Z <= 0).  Points outside the image get coordinates outside [-0.5, W - 0.5]."""
        pc = self.to_camera(points_base)
        z = pc[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = np.stack([self.fx * pc[..., 0] / z + self.cx, self.fy * pc[..., 1] / z + self.cy], axis=-1)
        uv[z <= 0.0] = np.nan
        return uv

    def scaled(self, width: int, height: int) -> CameraModel:
        """The same camera at another resolution (same field of view and pose; pixel edges scale)."""
        sx, sy = width / self.width, height / self.height
        return CameraModel(width=width, height=height, fx=self.fx * sx, fy=self.fy * sy,
                           cx=(self.cx + 0.5) * sx - 0.5, cy=(self.cy + 0.5) * sy - 0.5,
                           near=self.near, far=self.far, T_base_camera=self.T_base_camera, frame_id=self.frame_id)


# --- the default camera ---------------------------------------------------------------------
DEFAULT_WIDTH = 640          # [px] RealSense D435 colour stream
DEFAULT_HEIGHT = 480         # [px]
DEFAULT_FOCAL = 615.0        # [px] fx = fy (D435 colour at 640x480): a 55 x 43 deg field of view
DEFAULT_NEAR = 0.05          # [m]
DEFAULT_FAR = 3.0            # [m]
# the pose (DEFAULT_CAMERA_POSITION, DEFAULT_CAMERA_TARGET, DEFAULT_T_BASE_CAMERA) lives in
# bite_transfer_core.frames: the perception nodes' default extrinsics are the same numbers

DEFAULT_CAMERA = CameraModel(
    width=DEFAULT_WIDTH, height=DEFAULT_HEIGHT, fx=DEFAULT_FOCAL, fy=DEFAULT_FOCAL,
    cx=(DEFAULT_WIDTH - 1) / 2.0, cy=(DEFAULT_HEIGHT - 1) / 2.0,
    near=DEFAULT_NEAR, far=DEFAULT_FAR, T_base_camera=DEFAULT_T_BASE_CAMERA,
)
