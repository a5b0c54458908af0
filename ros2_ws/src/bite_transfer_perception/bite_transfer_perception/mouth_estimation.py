"""The mouth frame from facial landmarks and a registered depth image (paper Appendix C, facial
keypoint tracking).

What.  ``estimate_mouth(face, depth, K, mouth_width=..., mouth_height=...)`` turns one face's
FaceMesh landmarks (``face_landmarks.FaceLandmarks``, pixels) and the depth image registered to
the colour image (Z along the optical axis [m], as a RealSense publishes it) into the mouth frame
in the camera's optical frame, plus whether the mouth is open.  The paper's controller servos
the fork to this frame; the mouth's size (its d_m) is a per-user parameter passed through.

How (and why this way).
  1. Lip depth: the median of the valid depths in small patches around the OUTER lip ring's
     landmarks.  Not the mouth centre's own pixel: inside an open mouth the depth reads the
     mouth cavity, centimetres behind the lips.
  2. Face plane: the ``FACE_PLANE_LANDMARKS`` (forehead, brows, eye corners, cheeks, nose bridge,
     lips, chin; no nose tip, no jaw contour) back-projected with their own depths and fitted
     with a plane.  Robustly: landmarks with no valid depth or more than ``PLANE_GATE`` from
     their median depth are dropped first (a landmark on a cheek that the head hides reads the
     background); the plane through three of them that fits the others best is found, each
     landmark counting its squared residual up to ``PLANE_TOL`` (1 cm) and no more (MSAC over
     every triple: RANSAC without the randomness; a plain inlier count preferred a tilted plane
     through face and food points, within 1 cm of both, to the face's exact one), then
     refitted by least squares (SVD) on those, repeated without the landmarks whose residual
     exceeds ``PLANE_TOL``.  The consensus is what keeps the plane on the face when the fork and
     the food hide part of it: their depths, centimetres in front of the face, are outliers,
     where a least-squares start tilted the plane (a face "seen edge-on").  Mouth +z is the
     plane's normal, turned toward the camera.
  3. Mouth centre (the frame's origin): the midpoint of the inner-lip landmarks 13 and 14; its
     ray is intersected with the plane parallel to the face plane through the lips (the face
     plane shifted by the lips' median offset from it).  This uses the lip region's depth, as
     step 1, but is exact on a tilted face, where the median over the lip ring is not.  Only lip
     depths within ``LIP_BAND`` (15 mm) of the face plane count: a lip hidden by the food reads
     the food, in front of the face, and moved the mouth centimetres toward the camera.  When
     more than ``MAX_HIDDEN_LIPS`` of the lip ring's landmarks read something that far in front
     of the face, the mouth is hidden (by the fork, the food or the arm): the landmark model then
     guesses the lips, up to 2 cm off, so there is no estimate (``ok`` False, "mouth hidden").
  4. Mouth +y (up for the person): chin (152) to forehead (10), both put on the face plane by
     intersecting their rays with it (their own depths are not needed), projected onto the
     plane; +x = y cross z (toward the person's left, image right when facing the camera).
  5. Open mouth: the mean gap between three inner-lip pairs divided by the mouth-corner width
     (61-291), both measured on the lip plane, against ``open_ratio``.

Accuracy on the fake hardware's renders (a flat face, the camera 17-42 deg off its normal,
test_mouth_tracking.py): mouth centre 0.3-3.4 mm from the truth (the landmarks' 1-3 px), normal
within 0.2 deg, +y within 5 deg (the photo's chin-forehead line is not quite vertical).  On a
real face the plane is the front of the face (nose tip and jaw left out); the lips stand a few mm
in front of it, which the lip plane's offset (step 3) takes up.

Normal failures (no valid depth at the lips, a mouth outside the depth range, too few landmarks
on a plane, a face seen edge-on) are results with ``ok`` False and a ``reason``; bad input
(shapes, intrinsics, sizes) raises ValueError naming the field.

Frames: camera optical frame (+z forward, +x right, +y down); mouth frame (origin at the mouth
centre, +z out of the mouth toward the camera, +y up for the person, +x = y cross z).
Units: m, px.  No rclpy.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bite_transfer_perception.face_landmarks import (
    CHIN,
    FACE_PLANE_LANDMARKS,
    FOREHEAD,
    INNER_LIP_PAIRS,
    MOUTH_CORNERS,
    OUTER_LIP_RING,
    FaceLandmarks,
)
from bite_transfer_perception.intrinsics import check_intrinsics

DEFAULT_DEPTH_RANGE = (0.2, 1.5)  # [m] a RealSense D435's useful range for a face in front of the robot
DEFAULT_OPEN_RATIO = 0.15         # inner-lip gap / mouth-corner width above which the mouth is open
PATCH_RADIUS = 1                  # [px] depth patches are (2 r + 1)^2 around each landmark
PLANE_GATE = 0.15                 # [m] face-plane landmarks deeper or nearer than this from their median are dropped
LIP_BAND = 0.015                  # [m] lip depths farther than this from the face plane are not the lips (occluded)
MAX_HIDDEN_LIPS = 0.5             # fraction of the outer lip ring's landmarks in front of the face: beyond, hidden
PLANE_TOL = 0.01                  # [m] residual beyond which a landmark leaves the plane fit
MIN_PLANE_POINTS = 6              # landmarks the face plane needs
MIN_PLANE_SPREAD = 0.01           # [m] rms extent of the plane's landmarks in each in-plane direction
MAX_VIEW_ANGLE = 80.0             # [deg] between the face normal and the mouth ray: beyond, edge-on
RMS_SCALE = 0.004                 # [m] plane rms at which the confidence halves


@dataclass(frozen=True, eq=False)
class MouthEstimate:
    """The mouth in the camera's optical frame (one face, one image).

    ok: False when no estimate could be made (``reason`` says why; numbers are then NaN).
    reason: "" when ok.
    position: (3,) [m] the mouth centre in the camera optical frame.
    R: (3, 3) the mouth frame's axes (columns x, y, z) in the camera optical frame.
    is_open: the inner-lip gap / mouth-corner width exceeds ``open_ratio``.
    lip_gap: [m] mean inner-lip gap; mouth_corner_width: [m] corner to corner (61-291).
    width, height: [m] the user's mouth size passed in (the paper's d_m; not measured).
    confidence: in [0, 1]: landmark score x plane inlier fraction x 1 / (1 + (rms / 4 mm)^2).
    distance: [m] from the camera centre to ``position``.
    lip_depth: [m] median depth (Z) at the lips; mouth_px: (2,) [px] the mouth centre's pixel.
    plane_inliers: landmarks kept by the plane fit; plane_rms: [m] their rms residual.
    """

    ok: bool
    reason: str
    position: np.ndarray
    R: np.ndarray
    is_open: bool
    lip_gap: float
    mouth_corner_width: float
    width: float
    height: float
    confidence: float
    distance: float
    lip_depth: float
    mouth_px: np.ndarray
    plane_inliers: int = 0
    plane_rms: float = float("nan")

    @property
    def T(self) -> np.ndarray:
        """(4, 4) T_camera_mouth (NaN when not ok)."""
        t = np.eye(4)
        t[:3, :3] = self.R
        t[:3, 3] = self.position
        return t


# --- input checks ------------------------------------------------------------------------------
def _check_depth(depth, face: FaceLandmarks) -> np.ndarray:
    d = np.asarray(depth)
    if d.ndim != 2:
        raise ValueError(f"depth: need an (H, W) image [m], got shape {d.shape}")
    if not np.issubdtype(d.dtype, np.floating):
        raise ValueError(f"depth: need floating-point metres, got {d.dtype} (convert uint16 millimetres: depth * 1e-3)")
    w, h = face.image_size
    if d.shape != (h, w):
        raise ValueError(f"depth: shape {d.shape} does not match the landmarks' image size {w}x{h} (W x H): "
                         "the depth must be registered to the colour image")
    return d


def _check_face(face) -> FaceLandmarks:
    if not isinstance(face, FaceLandmarks):
        raise ValueError(f"face: need a FaceLandmarks, got {type(face).__name__}")
    return face


def _check_range(depth_range) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in depth_range)
    except (TypeError, ValueError):
        raise ValueError(f"depth_range: need (near, far) [m], got {depth_range!r}") from None
    if not (np.isfinite(lo) and np.isfinite(hi) and 0.0 < lo < hi):
        raise ValueError(f"depth_range: need 0 < near < far [m], got {depth_range!r}")
    return lo, hi


def _positive(name: str, v) -> float:
    try:
        f = float(v)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: need a number, got {v!r}") from None
    if not (np.isfinite(f) and f > 0.0):
        raise ValueError(f"{name}: need a finite number > 0, got {v!r}")
    return f


# --- geometry helpers ----------------------------------------------------------------------------
def sample_depth(depth: np.ndarray, uv: np.ndarray, radius: int = PATCH_RADIUS) -> np.ndarray:
    """Depth patches (N, (2 r + 1)^2) [m] around pixels uv (N, 2) [px]; NaN where a patch pixel is
    outside the image or its depth is not a finite positive number."""
    h, w = depth.shape
    off = np.arange(-radius, radius + 1)
    du, dv = np.meshgrid(off, off)
    centre = np.rint(np.asarray(uv, dtype=float)).astype(np.int64)            # (N, 2)
    cols = centre[:, 0, None] + du.ravel()[None]                               # (N, P)
    rows = centre[:, 1, None] + dv.ravel()[None]
    inside = (cols >= 0) & (cols < w) & (rows >= 0) & (rows < h)
    vals = depth[np.clip(rows, 0, h - 1), np.clip(cols, 0, w - 1)].astype(float)
    good = inside & np.isfinite(vals) & (vals > 0.0)
    return np.where(good, vals, np.nan)


def _rays(k: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Rays (N, 3) with unit Z through pixels uv (N, 2) [px]."""
    uv = np.atleast_2d(uv)
    fx, s, cx, fy, cy = k[0, 0], k[0, 1], k[0, 2], k[1, 1], k[1, 2]
    y = (uv[:, 1] - cy) / fy
    x = (uv[:, 0] - cx - s * y) / fx
    return np.stack([x, y, np.ones_like(x)], axis=-1)


def _row_medians(vals: np.ndarray) -> np.ndarray:
    """Median of the finite values of each row of vals (N, P); NaN for a row with none."""
    out = np.full(len(vals), np.nan)
    good = np.isfinite(vals).any(axis=1)
    if good.any():
        out[good] = np.nanmedian(vals[good], axis=1)
    return out


def lip_depth(face: FaceLandmarks, depth) -> float:
    """Median valid depth Z [m] in patches around the outer lip ring; NaN when none is valid."""
    face = _check_face(face)
    d = _check_depth(depth, face)
    vals = sample_depth(d, face.points[list(OUTER_LIP_RING)])
    vals = vals[np.isfinite(vals)]
    return float(np.median(vals)) if vals.size else float("nan")


def fit_plane(points: np.ndarray, tol: float = PLANE_TOL, iterations: int = 4, start: np.ndarray | None = None):
    """Robust plane through points (N, 3) [m]: least squares (SVD), refitted without points whose
    residual exceeds ``tol`` [m]; ``start``: the points of the first fit (default all).  Returns
    (centroid (3,), unit normal (3,), inlier mask (N,), rms [m], in-plane spread [m] (the smaller
    rms extent)), or None with fewer than MIN_PLANE_POINTS inliers."""
    pts = np.asarray(points, dtype=float)
    mask = np.ones(len(pts), dtype=bool) if start is None else np.asarray(start, dtype=bool).copy()

    def plane(sel: np.ndarray):
        c = sel.mean(axis=0)
        _, sv, vt = np.linalg.svd(sel - c, full_matrices=False)
        return c, vt[2], sv

    for _ in range(iterations):
        if mask.sum() < MIN_PLANE_POINTS:
            return None
        c, n, _ = plane(pts[mask])
        new = np.abs((pts - c) @ n) <= tol
        if np.array_equal(new, mask):
            break
        mask = new
    if mask.sum() < MIN_PLANE_POINTS:
        return None
    sel = pts[mask]
    c, n, sv = plane(sel)
    rms = float(np.sqrt(np.mean(((sel - c) @ n) ** 2)))
    return c, n, mask, rms, float(sv[1] / np.sqrt(len(sel)))


def consensus_plane(points: np.ndarray, tol: float = PLANE_TOL):
    """The plane of points (N, 3) [m] with the least truncated squared residual (sum over the points
    of min(r^2, tol^2): MSAC), found over every triple of points (up to 2048 of them, a fixed sample
    beyond), refitted by ``fit_plane`` on its inliers (residual <= tol).  Same result as
    ``fit_plane``; None when no triple spans a plane or too few agree."""
    pts = np.asarray(points, dtype=float)
    n = len(pts)
    if n < MIN_PLANE_POINTS:
        return None
    tri = np.array(np.triu_indices(n, 1)).T                           # pairs, then triples below
    triples = np.array([(i, j, k) for i, j in tri for k in range(j + 1, n)])
    if len(triples) > 2048:
        triples = triples[np.random.default_rng(0).choice(len(triples), 2048, replace=False)]
    a, b, c = pts[triples[:, 0]], pts[triples[:, 1]], pts[triples[:, 2]]
    normal = np.cross(b - a, c - a)
    norm = np.linalg.norm(normal, axis=1)
    keep = norm > 1e-6                                                # [m^2]: not collinear
    if not keep.any():
        return None
    normal, a = normal[keep] / norm[keep, None], a[keep]
    resid = np.abs(np.einsum("tj,tnj->tn", normal, pts[None] - a[:, None]))   # (T, N)
    loss = np.minimum(resid, tol) ** 2
    mask = resid[np.argmin(loss.sum(axis=1))] <= tol
    if mask.sum() < MIN_PLANE_POINTS:
        return None
    fit = fit_plane(pts[mask], tol)
    if fit is None:
        return None
    c0, n0, _, _, _ = fit
    return fit_plane(pts, tol, start=np.abs((pts - c0) @ n0) <= tol)


def _failed(reason: str, width: float, height: float, mouth_px: np.ndarray, lip_z: float = float("nan"),
            inliers: int = 0) -> MouthEstimate:
    nan = float("nan")
    return MouthEstimate(ok=False, reason=reason, position=np.full(3, nan), R=np.full((3, 3), nan), is_open=False,
                         lip_gap=nan, mouth_corner_width=nan, width=width, height=height, confidence=0.0,
                         distance=nan, lip_depth=lip_z, mouth_px=mouth_px, plane_inliers=inliers)


# --- the estimate ----------------------------------------------------------------------------------
def estimate_mouth(face: FaceLandmarks, depth, K, *, mouth_width: float, mouth_height: float,
                   depth_range=DEFAULT_DEPTH_RANGE, open_ratio: float = DEFAULT_OPEN_RATIO) -> MouthEstimate:
    """The mouth frame of ``face`` in the camera optical frame (see the module docstring).

    face: landmarks from ``FaceLandmarker.detect``; depth: (H, W) float [m], Z along the optical
    axis, registered to the colour image the landmarks came from (NaN / 0 = no reading);
    K: (3, 3) [px] intrinsics; mouth_width, mouth_height: [m] the user's mouth size (passed
    through); depth_range: (near, far) [m] accepted lip depths; open_ratio: see ``is_open``.
    """
    face = _check_face(face)
    d = _check_depth(depth, face)
    k = check_intrinsics(K)
    lo, hi = _check_range(depth_range)
    width = _positive("mouth_width", mouth_width)
    height = _positive("mouth_height", mouth_height)
    ratio = _positive("open_ratio", open_ratio)
    pts = face.points
    mouth_px = face.mouth_px.copy()
    mouth_px.setflags(write=False)

    # 1. the lips' depth
    lip_idx = list(OUTER_LIP_RING)
    lip_vals = sample_depth(d, pts[lip_idx])                        # (20, P)
    if not np.any(np.isfinite(lip_vals)):
        return _failed("no valid depth at the lips", width, height, mouth_px)
    z_lip = float(np.nanmedian(lip_vals))
    if not lo <= z_lip <= hi:
        return _failed(f"mouth at {z_lip:.2f} m outside the depth range [{lo:g}, {hi:g}] m", width, height, mouth_px,
                       z_lip)

    # 2. the face plane
    plane_idx = list(FACE_PLANE_LANDMARKS)
    z_plane = _row_medians(sample_depth(d, pts[plane_idx]))
    z_face = float(np.nanmedian(z_plane)) if np.any(np.isfinite(z_plane)) else z_lip
    gate = np.isfinite(z_plane) & (np.abs(z_plane - z_face) <= PLANE_GATE)
    if gate.sum() < MIN_PLANE_POINTS:
        return _failed(f"too few face landmarks with valid depth for the face plane ({gate.sum()} of "
                       f"{len(plane_idx)}, need {MIN_PLANE_POINTS})", width, height, mouth_px, z_lip, int(gate.sum()))
    p3 = _rays(k, pts[plane_idx][gate]) * z_plane[gate, None]
    fit = consensus_plane(p3)
    if fit is None:
        return _failed(f"the face landmarks do not lie on a plane (fewer than {MIN_PLANE_POINTS} within "
                       f"{PLANE_TOL * 100:g} cm of a plane fit)", width, height, mouth_px, z_lip)
    c, n, inl, rms, spread = fit
    n_in = int(inl.sum())
    if spread < MIN_PLANE_SPREAD:
        return _failed(f"the face-plane landmarks are nearly collinear (spread {spread * 1e3:.1f} mm)", width, height,
                       mouth_px, z_lip, n_in)
    if n @ c > 0.0:       # the normal must point from the face toward the camera (at the origin)
        n = -n

    # 3. the mouth centre on the lip plane (the face plane through the lips)
    lip_rays = _rays(k, pts[lip_idx])
    lip_pts = lip_rays[:, None, :] * lip_vals[:, :, None]          # (20, P, 3), NaN where invalid
    lip_off = (_row_medians(lip_vals)[:, None] * lip_rays - c) @ n     # (20,) each landmark's median
    hidden = int(np.sum(~np.isfinite(lip_off) | (lip_off > LIP_BAND)))
    if hidden > MAX_HIDDEN_LIPS * len(lip_idx):
        return _failed(f"mouth hidden: {hidden} of {len(lip_idx)} lip landmarks read something in front of the "
                       f"face (by more than {LIP_BAND * 1e3:g} mm) or no depth", width, height, mouth_px, z_lip, n_in)
    offs = (lip_pts.reshape(-1, 3) - c) @ n
    offs = offs[np.isfinite(offs) & (np.abs(offs) <= LIP_BAND)]     # the rest: not the lips (hidden)
    offset = float(np.median(offs)) if offs.size else 0.0
    plane_d = float(n @ c) + offset                               # the lip plane: n . X = plane_d
    ray_c = _rays(k, mouth_px[None])[0]
    cos_view = abs(n @ ray_c) / np.linalg.norm(ray_c)
    if cos_view < np.cos(np.radians(MAX_VIEW_ANGLE)):
        return _failed(f"face seen edge-on ({np.degrees(np.arccos(cos_view)):.0f} deg from its normal, limit "
                       f"{MAX_VIEW_ANGLE:g} deg)", width, height, mouth_px, z_lip, n_in)

    def on_plane(uv: np.ndarray) -> np.ndarray:
        r = _rays(k, uv)
        return r * (plane_d / (r @ n))[:, None]

    position = on_plane(mouth_px[None])[0]

    # 4. +y from chin to forehead, in the plane
    chin, forehead = on_plane(pts[[CHIN, FOREHEAD]])
    up = forehead - chin
    up = up - (up @ n) * n
    if np.linalg.norm(up) < 1e-6:
        return _failed("chin and forehead coincide on the face plane", width, height, mouth_px, z_lip, n_in)
    y = up / np.linalg.norm(up)
    x = np.cross(y, n)
    R = np.stack([x, y, n], axis=1)

    # 5. open or closed
    upper = on_plane(pts[[a for a, _ in INNER_LIP_PAIRS]])
    lower = on_plane(pts[[b for _, b in INNER_LIP_PAIRS]])
    gap = float(np.mean(np.linalg.norm(upper - lower, axis=1)))
    corners = on_plane(pts[list(MOUTH_CORNERS)])
    corner_w = float(np.linalg.norm(corners[1] - corners[0]))
    is_open = bool(corner_w > 0.0 and gap / corner_w > ratio)

    conf = float(np.clip(face.score, 0.0, 1.0) * n_in / len(plane_idx) / (1.0 + (rms / RMS_SCALE) ** 2))
    position.setflags(write=False)
    R.setflags(write=False)
    return MouthEstimate(ok=True, reason="", position=position, R=R, is_open=is_open, lip_gap=gap,
                         mouth_corner_width=corner_w, width=width, height=height, confidence=conf,
                         distance=float(np.linalg.norm(position)), lip_depth=z_lip, mouth_px=mouth_px,
                         plane_inliers=n_in, plane_rms=rms)


def nearest_face(faces, depth, K) -> int | None:
    """Index of the face in ``faces`` (a sequence of FaceLandmarks) whose mouth centre, placed at its
    median lip depth, is nearest the camera; None when no face has a valid lip depth."""
    k = check_intrinsics(K)
    best, best_dist = None, np.inf
    for i, face in enumerate(faces):
        z = lip_depth(face, depth)
        if not np.isfinite(z):
            continue
        dist = float(np.linalg.norm(_rays(k, face.mouth_px[None])[0] * z))
        if dist < best_dist:
            best, best_dist = i, dist
    return best


def to_base(estimate: MouthEstimate, T_base_camera) -> np.ndarray:
    """T_base_mouth (4, 4) from an ok ``estimate`` and T_base_camera (4, 4) (the optical frame in
    base).  ValueError when the estimate is not ok or T_base_camera is not a rigid transform."""
    if not isinstance(estimate, MouthEstimate):
        raise ValueError(f"estimate: need a MouthEstimate, got {type(estimate).__name__}")
    if not estimate.ok:
        raise ValueError(f"estimate: not ok ({estimate.reason}); there is no mouth pose to transform")
    try:
        t = np.array(T_base_camera, dtype=float)
    except (TypeError, ValueError):
        raise ValueError("T_base_camera: need a (4, 4) transform") from None
    if t.shape != (4, 4) or not np.all(np.isfinite(t)):
        raise ValueError(f"T_base_camera: need a finite (4, 4) transform, got shape {t.shape}")
    r = t[:3, :3]
    if not np.allclose(r.T @ r, np.eye(3), atol=1e-6) or abs(np.linalg.det(r) - 1.0) > 1e-6 \
            or not np.allclose(t[3], (0.0, 0.0, 0.0, 1.0)):
        raise ValueError("T_base_camera: the rotation must be orthonormal with det +1 and the last row (0, 0, 0, 1)")
    return t @ estimate.T
