"""Rigid-transform helpers shared by every package (node-free, numpy only).

Conventions (ARCHITECTURE.md "Frames and units"): SI units, quaternions ordered
(x, y, z, w), homogeneous transforms ``T_a_b`` of shape (..., 4, 4) map points
expressed in frame ``b`` into frame ``a``.  All functions accept batches: the
leading dimensions are broadcast.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

UNIT_QUAT_TOL = 1e-3
ORTHONORMAL_TOL = 1e-6


def validate_position(p, field_name: str = "position") -> np.ndarray:
    """Return ``p`` as a float array of shape (3,); raise ValueError naming the field."""
    arr = np.asarray(p, dtype=float)
    if arr.shape != (3,):
        raise ValueError(f"{field_name}: expected 3 values, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{field_name}: contains NaN or infinite values: {arr.tolist()}")
    return arr


def validate_quaternion(q, field_name: str = "quaternion") -> np.ndarray:
    """Return ``q`` (x, y, z, w) as a float array of shape (4,).

    Raises ValueError naming ``field_name`` when it is not finite or not a unit
    quaternion (|q| differs from 1 by more than ``UNIT_QUAT_TOL``).
    """
    arr = np.asarray(q, dtype=float)
    if arr.shape != (4,):
        raise ValueError(f"{field_name}: expected 4 values (x, y, z, w), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{field_name}: contains NaN or infinite values: {arr.tolist()}")
    norm = float(np.linalg.norm(arr))
    if abs(norm - 1.0) > UNIT_QUAT_TOL:
        raise ValueError(f"{field_name}: not a unit quaternion (norm {norm:.6f})")
    return arr / norm


def validate_transforms(t, field_name: str = "transform", allow_empty: bool = True) -> np.ndarray:
    """Return ``t`` as float (..., 4, 4) rigid transforms; ValueError naming the field for
    bad shapes, NaN/inf, non-orthonormal rotations or a bad last row (and for an empty batch
    unless ``allow_empty``). The one transform validator of the project."""
    try:
        arr = np.asarray(t, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{field_name}: not a numeric array") from None
    if arr.shape == (4, 4) and _valid_single(arr):
        return arr  # the common case, checked in plain floats (a control loop's hot path)
    if arr.ndim < 2 or arr.shape[-2:] != (4, 4):
        raise ValueError(f"{field_name}: expected shape (..., 4, 4), got {arr.shape}")
    if arr.size == 0 and not allow_empty:
        raise ValueError(f"{field_name}: need at least one (4, 4) transform, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{field_name}: not finite (contains NaN or infinite values)")
    r = arr[..., :3, :3]
    err = np.abs(np.swapaxes(r, -1, -2) @ r - np.eye(3)).max() if arr.size else 0.0
    if err > ORTHONORMAL_TOL or (arr.size and np.any(np.linalg.det(r) < 0)):
        raise ValueError(f"{field_name}: not a rigid transform: rotation part is not a proper rotation "
                         f"(error {err:.2g})")
    if arr.size and np.abs(arr[..., 3, :] - np.array([0.0, 0.0, 0.0, 1.0])).max() > 1e-9:
        raise ValueError(f"{field_name}: not a rigid transform: last row must be [0, 0, 0, 1]")
    return arr


def _valid_single(arr: np.ndarray) -> bool:
    """One (4, 4): finite, a proper rotation within ORTHONORMAL_TOL, last row [0, 0, 0, 1]
    (False: let the general path name what is wrong)."""
    (a, b, c, p), (d, e, f, q), (g, h, i, r), last = arr.tolist()
    if not all(map(math.isfinite, (a, b, c, d, e, f, g, h, i, p, q, r))) or last != [0.0, 0.0, 0.0, 1.0]:
        return False
    tol = ORTHONORMAL_TOL
    if (abs(a * a + d * d + g * g - 1.0) > tol or abs(b * b + e * e + h * h - 1.0) > tol
            or abs(c * c + f * f + i * i - 1.0) > tol or abs(a * b + d * e + g * h) > tol
            or abs(a * c + d * f + g * i) > tol or abs(b * c + e * f + h * i) > tol):
        return False
    return a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g) > 0


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Quaternions (..., 4) as (x, y, z, w) -> rotation matrices (..., 3, 3)."""
    q = np.asarray(q, dtype=float)
    if q.shape == (4,):
        return _quat_to_matrix_single(q)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    m = np.empty(q.shape[:-1] + (3, 3))
    m[..., 0, 0] = 1 - 2 * (yy + zz)
    m[..., 0, 1] = 2 * (xy - wz)
    m[..., 0, 2] = 2 * (xz + wy)
    m[..., 1, 0] = 2 * (xy + wz)
    m[..., 1, 1] = 1 - 2 * (xx + zz)
    m[..., 1, 2] = 2 * (yz - wx)
    m[..., 2, 0] = 2 * (xz - wy)
    m[..., 2, 1] = 2 * (yz + wx)
    m[..., 2, 2] = 1 - 2 * (xx + yy)
    return m


def matrix_to_quat(m: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) -> unit quaternions (..., 4) (x, y, z, w), w >= 0."""
    m = np.asarray(m, dtype=float)
    if m.shape == (3, 3):
        return _matrix_to_quat_single(m)
    batch = m.shape[:-2]
    m = m.reshape(-1, 3, 3)
    q = np.empty((m.shape[0], 4))
    tr = m[:, 0, 0] + m[:, 1, 1] + m[:, 2, 2]
    # Four branches (Shepperd's method), chosen per element for numerical stability.
    cand = np.stack([tr, m[:, 0, 0], m[:, 1, 1], m[:, 2, 2]], axis=1)
    branch = np.argmax(cand, axis=1)
    for b in range(4):
        idx = branch == b
        if not np.any(idx):
            continue
        r = m[idx]
        if b == 0:
            s = np.sqrt(1.0 + tr[idx]) * 2
            q[idx] = np.stack([(r[:, 2, 1] - r[:, 1, 2]) / s, (r[:, 0, 2] - r[:, 2, 0]) / s,
                               (r[:, 1, 0] - r[:, 0, 1]) / s, 0.25 * s], axis=1)
        elif b == 1:
            s = np.sqrt(1.0 + r[:, 0, 0] - r[:, 1, 1] - r[:, 2, 2]) * 2
            q[idx] = np.stack([0.25 * s, (r[:, 0, 1] + r[:, 1, 0]) / s,
                               (r[:, 0, 2] + r[:, 2, 0]) / s, (r[:, 2, 1] - r[:, 1, 2]) / s], axis=1)
        elif b == 2:
            s = np.sqrt(1.0 + r[:, 1, 1] - r[:, 0, 0] - r[:, 2, 2]) * 2
            q[idx] = np.stack([(r[:, 0, 1] + r[:, 1, 0]) / s, 0.25 * s,
                               (r[:, 1, 2] + r[:, 2, 1]) / s, (r[:, 0, 2] - r[:, 2, 0]) / s], axis=1)
        else:
            s = np.sqrt(1.0 + r[:, 2, 2] - r[:, 0, 0] - r[:, 1, 1]) * 2
            q[idx] = np.stack([(r[:, 0, 2] + r[:, 2, 0]) / s, (r[:, 1, 2] + r[:, 2, 1]) / s,
                               0.25 * s, (r[:, 1, 0] - r[:, 0, 1]) / s], axis=1)
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[q[:, 3] < 0] *= -1.0
    return q.reshape(batch + (4,))


def _quat_to_matrix_single(q: np.ndarray) -> np.ndarray:
    """quat_to_matrix for one quaternion in plain floats (the planner's hot path)."""
    x, y, z, w = q.tolist()
    n = math.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def _matrix_to_quat_single(m: np.ndarray) -> np.ndarray:
    """matrix_to_quat for one (3, 3) matrix in plain floats (the planner's hot path)."""
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = m.tolist()
    tr = m00 + m11 + m22
    if tr >= m00 and tr >= m11 and tr >= m22:
        s = math.sqrt(1.0 + tr) * 2
        q = ((m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s, 0.25 * s)
    elif m00 >= m11 and m00 >= m22:
        s = math.sqrt(1.0 + m00 - m11 - m22) * 2
        q = (0.25 * s, (m01 + m10) / s, (m02 + m20) / s, (m21 - m12) / s)
    elif m11 >= m22:
        s = math.sqrt(1.0 + m11 - m00 - m22) * 2
        q = ((m01 + m10) / s, 0.25 * s, (m12 + m21) / s, (m02 - m20) / s)
    else:
        s = math.sqrt(1.0 + m22 - m00 - m11) * 2
        q = ((m02 + m20) / s, (m12 + m21) / s, 0.25 * s, (m10 - m01) / s)
    n = math.sqrt(sum(v * v for v in q))
    sign = -1.0 if q[3] < 0 else 1.0
    return np.array([sign * v / n for v in q])


def rotvec_to_matrix(v) -> np.ndarray:
    """One rotation vector (3,) [rad] -> (3, 3), Rodrigues in plain floats (a control loop's hot
    path: scipy's Rotation takes about 18 us a call here, this about 3)."""
    x, y, z = (float(a) for a in v)
    angle = math.sqrt(x * x + y * y + z * z)
    if angle < 1e-12:
        return np.array([[1.0, -z, y], [z, 1.0, -x], [-y, x, 1.0]])
    s, c = math.sin(angle), math.cos(angle)
    x, y, z = x / angle, y / angle, z / angle
    t = 1.0 - c
    return np.array([[c + x * x * t, x * y * t - z * s, x * z * t + y * s],
                     [y * x * t + z * s, c + y * y * t, y * z * t - x * s],
                     [z * x * t - y * s, z * y * t + x * s, c + z * z * t]])


def matrix_to_rotvec(m) -> np.ndarray:
    """One rotation matrix (3, 3) -> rotation vector (3,) [rad], angle in [0, pi], through the
    unit quaternion (stable near 0 and pi; scipy's Rotation takes about 85 us a call here)."""
    x, y, z, w = _matrix_to_quat_single(np.asarray(m, dtype=float)).tolist()
    s = math.sqrt(x * x + y * y + z * z)
    if s < 1e-12:
        return np.array([2.0 * x, 2.0 * y, 2.0 * z])
    k = 2.0 * math.atan2(s, w) / s
    return np.array([k * x, k * y, k * z])


def axis_angle_to_matrix(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rodrigues: axes (..., 3) (normalised here) and angles (...) [rad] -> (..., 3, 3)."""
    axis = np.asarray(axis, dtype=float)
    axis = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
    angle = np.asarray(angle, dtype=float)
    k = np.zeros(axis.shape[:-1] + (3, 3))
    k[..., 0, 1], k[..., 0, 2] = -axis[..., 2], axis[..., 1]
    k[..., 1, 0], k[..., 1, 2] = axis[..., 2], -axis[..., 0]
    k[..., 2, 0], k[..., 2, 1] = -axis[..., 1], axis[..., 0]
    s = np.sin(angle)[..., None, None]
    c = np.cos(angle)[..., None, None]
    eye = np.broadcast_to(np.eye(3), k.shape)
    return eye + s * k + (1 - c) * (k @ k)


def quat_angle(q_a: np.ndarray, q_b: np.ndarray) -> np.ndarray:
    """Geodesic angle [rad] in [0, pi] between unit quaternions (..., 4) (sign-invariant); broadcasts."""
    dot = np.abs(np.sum(np.asarray(q_a, float) * np.asarray(q_b, float), axis=-1))
    return 2.0 * np.arccos(np.clip(dot, 0.0, 1.0))


def rotation_angle(r_a: np.ndarray, r_b: np.ndarray) -> np.ndarray:
    """Geodesic angle [rad] in [0, pi] between rotation matrices (..., 3, 3); broadcasts.

    The one rotation-angle function of the project (with its quaternion form
    :func:`quat_angle`): the pose metric, the follower and the timing law all use it."""
    rel = np.swapaxes(np.asarray(r_a, float), -1, -2) @ np.asarray(r_b, float)
    tr = np.trace(rel, axis1=-2, axis2=-1)
    return np.arccos(np.clip((tr - 1.0) / 2.0, -1.0, 1.0))


def make_transform(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    """Rotations (..., 3, 3) and translations (..., 3) -> homogeneous transforms (..., 4, 4)."""
    rotation = np.asarray(rotation, dtype=float)
    translation = np.asarray(translation, dtype=float)
    batch = np.broadcast_shapes(rotation.shape[:-2], translation.shape[:-1])
    t = np.zeros(batch + (4, 4))
    t[..., :3, :3] = rotation
    t[..., :3, 3] = translation
    t[..., 3, 3] = 1.0
    return t


def pose_to_matrix(position: np.ndarray, quaternion: np.ndarray) -> np.ndarray:
    """Positions (..., 3) [m] and quaternions (..., 4) (x, y, z, w) -> (..., 4, 4)."""
    return make_transform(quat_to_matrix(quaternion), position)


def matrix_to_pose(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Transforms (..., 4, 4) -> (positions (..., 3), quaternions (..., 4))."""
    t = np.asarray(t, dtype=float)
    return t[..., :3, 3].copy(), matrix_to_quat(t[..., :3, :3])


def invert_transform(t: np.ndarray) -> np.ndarray:
    """Inverse of rigid transforms (..., 4, 4)."""
    t = np.asarray(t, dtype=float)
    r_t = np.swapaxes(t[..., :3, :3], -1, -2)
    out = np.zeros_like(t)
    out[..., :3, :3] = r_t
    out[..., :3, 3] = -(r_t @ t[..., :3, 3, None])[..., 0]
    out[..., 3, 3] = 1.0
    return out


def transform_points(t: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply transforms (B..., 4, 4) to points (V, 3) -> (B..., V, 3)."""
    t = np.asarray(t, dtype=float)
    points = np.asarray(points, dtype=float)
    return points @ np.swapaxes(t[..., :3, :3], -1, -2) + t[..., None, :3, 3]


def quat_slerp(q0: np.ndarray, q1: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Spherical interpolation of unit quaternions (..., 4) at fractions s (...)."""
    q0 = np.asarray(q0, dtype=float)
    q1 = np.asarray(q1, dtype=float)
    if q0.shape == (4,) and q1.shape == (4,) and np.ndim(s) == 0:
        return _slerp_single(q0, q1, float(s))
    s = np.asarray(s, dtype=float)[..., None]
    dot = np.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = np.where(dot < 0, -q1, q1)
    dot = np.abs(dot)
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    sin_t = np.sin(theta)
    small = sin_t < 1e-6
    safe = np.where(small, 1.0, sin_t)
    w0 = np.where(small, 1.0 - s, np.sin((1.0 - s) * theta) / safe)
    w1 = np.where(small, s, np.sin(s * theta) / safe)
    q = w0 * q0 + w1 * q1
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def _slerp_weights(qa: list[float], qb: list[float]) -> tuple[list[float], float, float]:
    """(qb on qa's side, theta, sin theta) of two unit quaternions (plain floats)."""
    dot = sum(a * b for a, b in zip(qa, qb))
    if dot < 0:
        qb, dot = [-b for b in qb], -dot
    theta = math.acos(min(dot, 1.0))
    return qb, theta, math.sin(theta)


def _slerp_single(q0: np.ndarray, q1: np.ndarray, s: float) -> np.ndarray:
    """quat_slerp of two quaternions (4,) at one fraction, in plain floats (the planner's hot path)."""
    qa = q0.tolist()
    qb, theta, sin_t = _slerp_weights(qa, q1.tolist())
    if sin_t < 1e-6:
        w0, w1 = 1.0 - s, s
    else:
        w0, w1 = math.sin((1.0 - s) * theta) / sin_t, math.sin(s * theta) / sin_t
    q = [w0 * a + w1 * b for a, b in zip(qa, qb)]
    n = math.sqrt(sum(v * v for v in q))
    return np.array([v / n for v in q])


def interpolate_poses(t_a: np.ndarray, t_b: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Poses (len(s), 4, 4) between t_a and t_b: positions linear, rotations slerp."""
    s = np.atleast_1d(np.asarray(s, float))
    t_a, t_b = np.asarray(t_a, float), np.asarray(t_b, float)
    qa = _matrix_to_quat_single(t_a[:3, :3]).tolist()
    qb, theta, sin_t = _slerp_weights(qa, _matrix_to_quat_single(t_b[:3, :3]).tolist())
    if sin_t < 1e-6:
        w0, w1 = 1.0 - s, s
    else:
        w0, w1 = np.sin((1.0 - s) * theta) / sin_t, np.sin(s * theta) / sin_t
    out = np.zeros((len(s), 4, 4))
    out[:, :3, :3] = quat_to_matrix(w0[:, None] * np.array(qa) + w1[:, None] * np.array(qb))
    out[:, :3, 3] = t_a[:3, 3] + s[:, None] * (t_b[:3, 3] - t_a[:3, 3])
    out[:, 3, 3] = 1.0
    return out


def interpolate_pose(t_a: np.ndarray, t_b: np.ndarray, s: float) -> np.ndarray:
    """One pose (4, 4) at fraction ``s`` between t_a and t_b (``interpolate_poses`` for a single
    fraction, in plain floats: the planner's steering)."""
    t_a, t_b = np.asarray(t_a, float), np.asarray(t_b, float)
    out = np.eye(4)
    out[:3, :3] = _quat_to_matrix_single(_slerp_single(_matrix_to_quat_single(t_a[:3, :3]),
                                                       _matrix_to_quat_single(t_b[:3, :3]), s))
    out[:3, 3] = t_a[:3, 3] + s * (t_b[:3, 3] - t_a[:3, 3])
    return out


@dataclass
class Pose:
    """A rigid pose: ``position`` (3,) [m] and ``quaternion`` (4,) (x, y, z, w)."""

    position: np.ndarray = field(default_factory=lambda: np.zeros(3))
    quaternion: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 0.0, 1.0]))

    def __post_init__(self):
        self.position = validate_position(self.position, "position")
        self.quaternion = validate_quaternion(self.quaternion, "quaternion")

    def matrix(self) -> np.ndarray:
        """The (4, 4) homogeneous transform."""
        return pose_to_matrix(self.position, self.quaternion)

    @classmethod
    def from_matrix(cls, t: np.ndarray) -> Pose:
        p, q = matrix_to_pose(np.asarray(t)[:4, :4])
        return cls(p, q)

    def to_dict(self) -> dict:
        """JSON form used by the CLIs: ``{"position": [x,y,z], "quaternion": [x,y,z,w]}``."""
        return {"position": [float(v) for v in self.position],
                "quaternion": [float(v) for v in self.quaternion]}

    @classmethod
    def from_dict(cls, d: dict, field_name: str = "pose") -> Pose:
        try:
            return cls(np.asarray(d["position"], float), np.asarray(d["quaternion"], float))
        except KeyError as exc:
            raise ValueError(f"{field_name}: missing key {exc}") from None
        except ValueError as exc:
            raise ValueError(f"{field_name}.{exc}") from None


def look_at(position, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """T_base_camera (4, 4) of an optical frame at ``position`` (3,) [m] whose +z points at
    ``target`` (3,) [m], with image "up" (-y) as close to ``up`` (3,) as possible (no roll).

    Raises ValueError when position == target or the viewing direction is parallel to ``up``.
    """
    pos = np.asarray(position, dtype=float).reshape(3)
    tgt = np.asarray(target, dtype=float).reshape(3)
    up_v = np.asarray(up, dtype=float).reshape(3)
    if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(tgt)) and np.all(np.isfinite(up_v))):
        raise ValueError("look_at: position, target and up must be finite")
    z = tgt - pos
    if np.linalg.norm(z) < 1e-9:
        raise ValueError("look_at: position and target coincide")
    z /= np.linalg.norm(z)
    x = np.cross(z, up_v)
    if np.linalg.norm(x) < 1e-9:
        raise ValueError("look_at: the viewing direction is parallel to up; choose another up")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    t = np.eye(4)
    t[:3, 0], t[:3, 1], t[:3, 2], t[:3, 3] = x, y, z, pos
    return t
