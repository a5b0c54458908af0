"""A constant-velocity (alpha-beta) filter for the tracked mouth pose.

What.  The mouth tracker (paper Appendix C, facial keypoint tracking) measures the mouth frame
once per camera frame; the measurements carry landmark noise (1-3 px, i.e. 1-3 mm at 0.6 m)
and sometimes a frame has no face.  ``ConstantVelocityFilter`` smooths the pose and, with its
velocity, predicts it to a time without a measurement, so that the tracker can bridge ONE
dropped frame instead of publishing a gap (``predict`` to the missing frame's stamp).

Model.  Position p and orientation R move with constant linear velocity v and angular velocity
w (in the pose's parent frame).  At each measurement (t, T_meas):

    predict:   p- = p + v dt,                       R- = exp(w dt) R
    residual:  r_p = p_meas - p-,                   r_R = log(R_meas R-^T)   (a rotation vector)
    correct:   p = p- + alpha r_p,                  R = exp(alpha r_R) R-
               v = v + (beta / dt) r_p,             w = w + (beta / dt) r_R

the classic alpha-beta tracker, on R^3 and on so(3) (the orientation residual is small between
frames, so the rotation vector adds like a vector; no SLERP weights to derive).  It follows a
constant velocity without a steady-state lag; its gains are per update, so they suit a steady
frame rate (the defaults, alpha = 0.5, beta = 0.15, pass ~0.64x the white measurement noise's
std in position at any rate and settle within ~10 updates).  The velocity starts from the first two
measurements' difference.

Resets and stamps.  The filter restarts from the measurement (velocity zero) when the gap since
the last measurement exceeds ``max_gap`` or the measurement jumps farther than
``jump_distance`` / ``jump_angle`` from the prediction (another face, a re-detection on the wrong
person: better to follow the new measurement than to drag the old state toward it).  A stamp
that is not after the last one (out of order, repeated) is ignored: ``update`` returns the
current estimate unchanged and ``last_event`` says so.  ``predict(t)`` returns None before the
first measurement or more than ``max_age`` after the last.

Units: s, m, rad.  Poses are (4, 4) homogeneous transforms.  No rclpy.
"""

from __future__ import annotations

import math

import numpy as np
from bite_transfer_core.transforms import matrix_to_rotvec, rotvec_to_matrix

DEFAULT_ALPHA = 0.5
DEFAULT_BETA = 0.15
DEFAULT_MAX_GAP = 0.5           # [s] a longer gap restarts the filter
DEFAULT_MAX_AGE = 0.25          # [s] predict() gives up this long after the last measurement
DEFAULT_JUMP_DISTANCE = 0.05    # [m] a farther measurement (from the prediction) restarts the filter
DEFAULT_JUMP_ANGLE = math.radians(30.0)  # [rad] likewise for the orientation


def _check_pose(T, name: str = "T") -> np.ndarray:
    try:
        t = np.array(T, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: need a (4, 4) transform, got {T!r}") from None
    if t.shape != (4, 4) or not np.all(np.isfinite(t)):
        raise ValueError(f"{name}: need a finite (4, 4) transform, got shape {t.shape}")
    r = t[:3, :3]
    if not np.allclose(r.T @ r, np.eye(3), atol=1e-5) or abs(np.linalg.det(r) - 1.0) > 1e-5 \
            or not np.allclose(t[3], (0.0, 0.0, 0.0, 1.0)):
        raise ValueError(f"{name}: the rotation must be orthonormal with det +1 and the last row (0, 0, 0, 1)")
    return t


def _check_stamp(t, name: str = "t") -> float:
    try:
        f = float(t)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: need a time stamp [s], got {t!r}") from None
    if not math.isfinite(f):
        raise ValueError(f"{name}: need a finite time stamp [s], got {t!r}")
    return f


def _orthonormal(r: np.ndarray) -> np.ndarray:
    """The rotation nearest r (3, 3) (keeps rounding from accumulating)."""
    u, _, vt = np.linalg.svd(r)
    m = u @ vt
    if np.linalg.det(m) < 0:
        u[:, -1] = -u[:, -1]
        m = u @ vt
    return m


class ConstantVelocityFilter:
    """Alpha-beta filter of a pose over time (see the module docstring).

    alpha in (0, 1]: position / orientation correction gain per update (1: no smoothing).
    beta in [0, 4 - 2 alpha) (stability): velocity gain per update (0: no velocity correction);
    beta = alpha^2 / (2 - alpha) is Benedict and Bordner's choice (0.167 for alpha = 0.5; the
    default 0.15 is a little more damped).
    max_gap [s], max_age [s], jump_distance [m], jump_angle [rad]: see the module docstring.
    """

    def __init__(self, alpha: float = DEFAULT_ALPHA, beta: float = DEFAULT_BETA, max_gap: float = DEFAULT_MAX_GAP,
                 max_age: float = DEFAULT_MAX_AGE, jump_distance: float = DEFAULT_JUMP_DISTANCE,
                 jump_angle: float = DEFAULT_JUMP_ANGLE):
        vals = {}
        for name, v in (("alpha", alpha), ("beta", beta), ("max_gap", max_gap), ("max_age", max_age),
                        ("jump_distance", jump_distance), ("jump_angle", jump_angle)):
            try:
                vals[name] = float(v)
            except (TypeError, ValueError):
                raise ValueError(f"ConstantVelocityFilter.{name}: need a number, got {v!r}") from None
            if not math.isfinite(vals[name]):
                raise ValueError(f"ConstantVelocityFilter.{name}: need a finite number, got {v!r}")
        if not 0.0 < vals["alpha"] <= 1.0:
            raise ValueError(f"ConstantVelocityFilter.alpha: need 0 < alpha <= 1, got {alpha}")
        if not 0.0 <= vals["beta"] < 4.0 - 2.0 * vals["alpha"]:
            raise ValueError(f"ConstantVelocityFilter.beta: need 0 <= beta < 4 - 2 alpha = "
                             f"{4.0 - 2.0 * vals['alpha']:g} (stability), got {beta}")
        for name in ("max_gap", "max_age", "jump_distance", "jump_angle"):
            if vals[name] <= 0.0:
                raise ValueError(f"ConstantVelocityFilter.{name}: need a value > 0, got {vals[name]}")
        self.alpha = vals["alpha"]
        self.beta = vals["beta"]
        self.max_gap = vals["max_gap"]
        self.max_age = vals["max_age"]
        self.jump_distance = vals["jump_distance"]
        self.jump_angle = vals["jump_angle"]
        self.reset()

    def reset(self) -> None:
        """Forget the state (the next update starts afresh)."""
        self._t: float | None = None
        self._p = np.zeros(3)
        self._R = np.eye(3)
        self._v = np.zeros(3)
        self._w = np.zeros(3)
        self._n = 0               # measurements since the last (re)start
        self.last_event = "empty"
        self.resets = 0           # restarts after the first measurement (gap or jump)

    # --- state ---------------------------------------------------------------------------------
    @property
    def initialized(self) -> bool:
        return self._t is not None

    @property
    def stamp(self) -> float | None:
        """[s] the last accepted measurement's time, None before the first."""
        return self._t

    @property
    def velocity(self) -> tuple[np.ndarray, np.ndarray]:
        """(linear (3,) [m/s], angular (3,) [rad/s]) in the pose's parent frame."""
        return self._v.copy(), self._w.copy()

    def _pose(self, p: np.ndarray, r: np.ndarray) -> np.ndarray:
        t = np.eye(4)
        t[:3, :3] = r
        t[:3, 3] = p
        return t

    @property
    def pose(self) -> np.ndarray | None:
        """(4, 4) the smoothed pose at ``stamp``; None before the first measurement."""
        return None if self._t is None else self._pose(self._p, self._R)

    # --- filtering -----------------------------------------------------------------------------
    def _start(self, t: float, T: np.ndarray, event: str) -> np.ndarray:
        self._t = t
        self._p = T[:3, 3].copy()
        self._R = T[:3, :3].copy()
        self._v = np.zeros(3)
        self._w = np.zeros(3)
        self._n = 1
        self.last_event = event
        return self._pose(self._p, self._R)

    def update(self, t, T) -> np.ndarray:
        """Add the measurement T (4, 4) at time t [s]; returns the smoothed pose (4, 4) at t (or, for an
        ignored stamp, the current estimate at ``stamp``; ``last_event`` says which)."""
        t = _check_stamp(t)
        T = _check_pose(T)
        if self._t is None:
            return self._start(t, T, "start")
        dt = t - self._t
        if dt <= 0.0:
            self.last_event = (f"ignored: stamp {t:.6f} s is not after the last one ({self._t:.6f} s)"
                               if dt < 0.0 else f"ignored: repeated stamp {t:.6f} s")
            return self._pose(self._p, self._R)
        if dt > self.max_gap:
            self.resets += 1
            return self._start(t, T, f"reset: {dt:.3f} s since the last measurement > max_gap {self.max_gap:g} s")
        p_pred = self._p + self._v * dt
        r_pred = rotvec_to_matrix(self._w * dt) @ self._R
        r_p = T[:3, 3] - p_pred
        r_r = matrix_to_rotvec(T[:3, :3] @ r_pred.T)
        dist, ang = float(np.linalg.norm(r_p)), float(np.linalg.norm(r_r))
        if dist > self.jump_distance or ang > self.jump_angle:
            self.resets += 1
            return self._start(t, T, f"reset: jump of {dist * 1e3:.0f} mm / {math.degrees(ang):.0f} deg from the "
                                     f"prediction (limits {self.jump_distance * 1e3:g} mm / "
                                     f"{math.degrees(self.jump_angle):g} deg)")
        if self._n == 1:   # second measurement: velocity from the difference, pose from the measurement
            self._v = (T[:3, 3] - self._p) / dt
            self._w = matrix_to_rotvec(T[:3, :3] @ self._R.T) / dt
            self._p = T[:3, 3].copy()
            self._R = T[:3, :3].copy()
        else:
            self._p = p_pred + self.alpha * r_p
            self._R = _orthonormal(rotvec_to_matrix(self.alpha * r_r) @ r_pred)
            self._v = self._v + (self.beta / dt) * r_p
            self._w = self._w + (self.beta / dt) * r_r
        self._t = t
        self._n += 1
        self.last_event = "update"
        return self._pose(self._p, self._R)

    def predict(self, t) -> np.ndarray | None:
        """The pose (4, 4) extrapolated with the velocity to time t [s]; None before the first
        measurement or when t is more than ``max_age`` after the last one."""
        t = _check_stamp(t)
        if self._t is None:
            return None
        dt = t - self._t
        if dt > self.max_age:
            return None
        return self._pose(self._p + self._v * dt, rotvec_to_matrix(self._w * dt) @ self._R)
