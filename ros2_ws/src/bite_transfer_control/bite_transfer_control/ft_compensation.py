"""F/T sensor gravity and bias compensation (paper Appendix C, "Food Mass Gravity Compensation",
Eqs. 17-18), node-free.

At rest in pose i the sensor reads, in its own frame,

    f_i = m u_i + f_b                      u_i = R_i^T g      (gravity in the sensor frame)
    t_i = c x (m u_i) + t_b = -[u_i]x (m c) + t_b

with R_i (3, 3) the sensor orientation in the base frame, g = (0, 0, -9.81) m/s^2, the payload
(fork + food) mass m [kg] and centre of mass c [m] in the sensor frame, and the biases f_b [N],
t_b [N m]. Both equations are linear in their unknowns, so N >= 3 poses with different gravity
directions give least-squares estimates: (m, f_b) from the forces (4 unknowns) and
(m c, t_b) from the torques (6 unknowns).

The paper assumes the centre of mass on a known lever ("torque radius r ... in the +y
direction") and solves 7 unknowns; ``calibrate(..., com=...)`` does exactly that, while the
default estimates the full centre of mass (10 unknowns), which also holds when the food sits
off the fork's axis. Sign convention: the bias is what the sensor adds to the true wrench
(the paper writes the same with f_b on the other side).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from bite_transfer_core.frames import GRAVITY


@dataclass(frozen=True)
class FTCalibration:
    """mass [kg]; com (3,) [m] in the sensor frame; force_bias (3,) [N]; torque_bias (3,) [N m];
    RMS residuals of the fit [N], [N m]; the number of poses used."""

    mass: float
    com: np.ndarray
    force_bias: np.ndarray
    torque_bias: np.ndarray
    residual_force: float
    residual_torque: float
    n_poses: int

    def gravity_wrench(self, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(force (..., 3), torque (..., 3)) of the payload's weight in the sensor frame at
        sensor orientations R (..., 3, 3)."""
        u = _gravity_in_sensor(R)
        f = self.mass * u
        return f, np.cross(self.com, f)

    def compensate(self, force: np.ndarray, torque: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """External wrench (force [N], torque [N m], sensor frame) from raw readings (..., 3)
        at sensor orientations R (..., 3, 3): the raw reading minus the bias and the weight."""
        force, torque, R = _check_inputs(force, torque, R, allow_single=True)
        f_g, t_g = self.gravity_wrench(R)
        return force - self.force_bias - f_g, torque - self.torque_bias - t_g


def _skew(v: np.ndarray) -> np.ndarray:
    """[v]x (..., 3, 3) for vectors (..., 3)."""
    z = np.zeros(v.shape[:-1])
    x, y, w = v[..., 0], v[..., 1], v[..., 2]
    return np.stack([np.stack([z, -w, y], -1), np.stack([w, z, -x], -1), np.stack([-y, x, z], -1)], -2)


def _gravity_in_sensor(R: np.ndarray) -> np.ndarray:
    """u = R^T g (..., 3) for sensor orientations R (..., 3, 3) in the base frame."""
    return np.einsum("...ji,j->...i", np.asarray(R, float), GRAVITY)


def _check_inputs(force, torque, R, allow_single: bool = False):
    f = np.asarray(force, float)
    t = np.asarray(torque, float)
    r = np.asarray(R, float)
    if allow_single and f.shape == (3,):
        if t.shape != (3,) or r.shape != (3, 3):
            raise ValueError(f"torque/R: expected (3,) and (3, 3) with a single force, got {t.shape}, {r.shape}")
    elif f.ndim != 2 or f.shape[1] != 3 or t.shape != f.shape or r.shape != (len(f), 3, 3):
        raise ValueError(f"force/torque/R: expected (N, 3), (N, 3), (N, 3, 3), got {f.shape}, {t.shape}, {r.shape}")
    for name, a in (("force", f), ("torque", t), ("R", r)):
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{name}: contains NaN or infinite values")
    err = np.abs(np.swapaxes(r, -1, -2) @ r - np.eye(3)).max()
    if err > 1e-6:
        raise ValueError(f"R: not rotation matrices (orthonormality error {err:.2g})")
    return f, t, r


def calibrate(force: np.ndarray, torque: np.ndarray, R: np.ndarray, com: np.ndarray | None = None,
              min_spread: float = 0.2) -> FTCalibration:
    """Least-squares payload and bias estimate from N static readings.

    force (N, 3) [N], torque (N, 3) [N m]: raw readings in the sensor frame; R (N, 3, 3): the
    sensor orientation in the base frame at each reading. ``com`` (3,) [m]: a known centre of
    mass (the paper's lever r), else it is estimated. Raises ValueError when the poses do not
    span enough gravity directions (the smallest singular value of the stacked unit gravity
    directions below ``min_spread``) or inputs are malformed."""
    f, t, r = _check_inputs(force, torque, R)
    n = len(f)
    if n < 3:
        raise ValueError(f"poses: need at least 3 static poses, got {n}")
    u = _gravity_in_sensor(r)  # (N, 3)
    spread = np.linalg.svd(u / np.linalg.norm(u, axis=1, keepdims=True), compute_uv=False)
    if spread[-1] < min_spread * np.sqrt(n / 3.0):
        raise ValueError(f"poses: gravity directions do not span 3D (smallest singular value {spread[-1]:.3f}); "
                         "tilt the sensor about two different axes")
    eye = np.broadcast_to(np.eye(3), (n, 3, 3))
    if com is None:
        # forces: [u_i  I] (m, f_b) = f_i
        a_f = np.concatenate([u[:, :, None], eye], axis=2).reshape(3 * n, 4)
        x_f, *_ = np.linalg.lstsq(a_f, f.reshape(-1), rcond=None)
        mass, f_b = float(x_f[0]), x_f[1:]
        # torques: [-[u_i]x  I] (m c, t_b) = t_i
        a_t = np.concatenate([-_skew(u), eye], axis=2).reshape(3 * n, 6)
        x_t, *_ = np.linalg.lstsq(a_t, t.reshape(-1), rcond=None)
        mc, t_b = x_t[:3], x_t[3:]
        if abs(mass) < 1e-9:
            raise ValueError("mass: estimated as zero; the centre of mass is undefined")
        c = mc / mass
        res_f = a_f @ x_f - f.reshape(-1)
        res_t = a_t @ x_t - t.reshape(-1)
    else:
        c = np.asarray(com, float)
        if c.shape != (3,) or not np.all(np.isfinite(c)):
            raise ValueError(f"com: expected 3 finite values [m], got {np.asarray(com).tolist()}")
        # the paper's 7 unknowns (m, f_b, t_b), forces and torques together
        zeros = np.zeros((n, 3, 3))
        rows_f = np.concatenate([u[:, :, None], eye, zeros], axis=2)
        rows_t = np.concatenate([np.cross(c, u)[:, :, None], zeros, eye], axis=2)
        a = np.concatenate([rows_f, rows_t], axis=1).reshape(6 * n, 7)
        b = np.concatenate([f, t], axis=1).reshape(-1)
        x, *_ = np.linalg.lstsq(a, b, rcond=None)
        mass, f_b, t_b = float(x[0]), x[1:4], x[4:7]
        res = (a @ x - b).reshape(n, 6)
        res_f, res_t = res[:, :3], res[:, 3:]
    return FTCalibration(mass, c, f_b, t_b, float(np.sqrt(np.mean(np.square(res_f)))),
                         float(np.sqrt(np.mean(np.square(res_t)))), n)


def calibration_orientations(n: int = 8, tilt: float = 0.6) -> np.ndarray:
    """n sensor orientations (n, 3, 3) for a calibration sweep: the identity, then tilts by
    ``tilt`` [rad] about axes spread around the horizontal, which span all gravity directions."""
    if n < 3:
        raise ValueError(f"n: need at least 3 poses, got {n}")
    out = [np.eye(3)]
    for k in range(n - 1):
        ang = 2 * np.pi * k / (n - 1)
        axis = np.array([np.cos(ang), np.sin(ang), 0.0])
        kx = _skew(axis)
        out.append(np.eye(3) + np.sin(tilt) * kx + (1 - np.cos(tilt)) * kx @ kx)
    return np.array(out)
