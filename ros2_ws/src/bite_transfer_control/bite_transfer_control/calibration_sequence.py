"""The F/T calibration motion as a state machine (node-free): the fork visits static
orientations, the raw wrench is averaged at each, and ``ft_compensation.calibrate`` solves the
payload and the biases (paper Appendix C, Eqs. 17-18).

    seq = CalibrationSequence(config, T_base_fork, now)   # seq.outcome is INVALID for a bad set
    ... for every /ee_pose:        seq.update_pose(stamp, T_base_fork)
    ... for every /ft_sensor/raw:  seq.add_sample(stamp, force, torque)
    ... at 100 Hz or more:         step = seq.tick(now); publish step.twist
    ... until seq.outcome is not None (then step.twist is zero), or seq.cancel()

The targets are the start orientation composed with ``calibration_orientations(n, tilt)`` (the
start itself, then tilts about axes spread around the fork's own x-y plane).  The set is checked
before anything moves: at least ``MIN_POSES`` poses whose gravity directions (in the sensor
frame) span 3D as ``calibrate`` requires, else the outcome is INVALID with the reason.  For each
target the fork rotates in place about its tips: an angular P law on the rotation error from
the latest pose (``angular_gain`` [1/s], at most ``max_angular_speed``) and a P law holding the
tips where they started; within ``angle_tolerance`` the twist is zero for ``settle_time``, then
the raw samples stamped within the next ``averaging_window`` are averaged, with the sensor
orientation averaged over the poses stamped in the same window (R_base_sensor = the fork_tip
rotation: the sensor's axes are the fork's).  After the last pose the fork returns to its start
orientation and the fit is reported.  A pose not recorded within ``pose_timeout``, a NaN reading
or pose, too few samples in a window or a failed fit end it ABORTED; ``cancel()`` ends it
CANCELED at once.  Whatever the end, the twist from then on is zero.

Frames and units: poses T_base_fork (4, 4) [m]; twists (6,) fork_tip (linear [m/s] of the tips,
angular [rad/s]) in base; force [N], torque [N m] in the sensor frame; times [s] on one clock
(the stamps' clock).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np
from bite_transfer_core.frames import GRAVITY

from bite_transfer_control.ft_compensation import FTCalibration, calibrate, calibration_orientations

MIN_POSES = 6
MAX_POSES = 64
STALL_TIME = 1.0  # [s] a target not approached for this long, and near, counts as reached
ZERO_TWIST = np.zeros(6)


class Status(enum.IntEnum):
    """How a calibration ended (values = bite_transfer_msgs/action/CalibrateFT result constants)."""

    SUCCEEDED = 0
    ABORTED = 1
    CANCELED = 2
    INVALID = 3


class Phase(enum.Enum):
    MOVING = "moving"        # rotating to the next target
    SETTLING = "settling"    # at the target, still, waiting
    AVERAGING = "averaging"  # still, averaging the raw wrench
    RETURNING = "returning"  # back to the start orientation
    DONE = "done"


@dataclass(frozen=True)
class SequenceConfig:
    """The motion and the fit (units in the comments)."""

    num_poses: int = 8              # static orientations, >= MIN_POSES
    tilt: float = 0.6               # [rad] of each orientation from the start
    max_angular_speed: float = 0.5  # [rad/s]
    angular_gain: float = 4.0       # [1/s] angular P gain
    max_linear_speed: float = 0.02  # [m/s] the tips held in place
    linear_gain: float = 4.0        # [1/s]
    angle_tolerance: float = 0.01   # [rad] a target is reached within this
    settle_time: float = 0.2        # [s] still before averaging
    averaging_window: float = 0.4   # [s]
    pose_timeout: float = 10.0      # [s] to reach, settle and record one pose (or to return)
    com: tuple | None = None        # [m] a known centre of mass (sensor frame), else estimated
    min_spread: float = 0.2         # calibrate()'s bound on the gravity directions' spread
    min_samples: int = 20           # raw samples at least in a window
    pose_stale: float = 0.1         # [s] no pose this long: zero twist
    sample_grace: float = 0.2       # [s] a window closes this long after its end without later samples


@dataclass(frozen=True)
class Step:
    """One tick: the twist to command (6,), the phase, poses recorded of the total, the running
    RMS force residual [N] (0 until the recorded poses span 3D)."""

    twist: np.ndarray
    phase: Phase
    pose_index: int
    num_poses: int
    residual: float


@dataclass(frozen=True)
class Outcome:
    """How it ended: the status, a message, the calibration (SUCCEEDED only), the time taken [s],
    and the recorded poses: mean force (K, 3) [N], torque (K, 3) [N m], orientation (K, 3, 3)."""

    status: Status
    message: str
    calibration: FTCalibration | None = None
    duration: float = 0.0
    forces: np.ndarray | None = None
    torques: np.ndarray | None = None
    rotations: np.ndarray | None = None


def rotation_vector(r: np.ndarray) -> np.ndarray:
    """The axis-angle vector (3,) [rad] of a rotation matrix (3, 3) (log map; angle in [0, pi])."""
    c = max(-1.0, min(1.0, (float(np.trace(r)) - 1.0) / 2.0))
    angle = math.acos(c)
    w = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    if angle < 1e-7:
        return w / 2.0
    if math.pi - angle < 1e-4:  # near pi: the axis from the symmetric part
        m = (r + np.eye(3)) / 2.0
        axis = m[int(np.argmax(np.diag(m)))]
        axis = axis / np.linalg.norm(axis)
        if float(axis @ w) < 0:
            axis = -axis
        return axis * angle
    return w * (angle / (2.0 * math.sin(angle)))


def mean_rotation(rs: np.ndarray) -> np.ndarray:
    """The rotation (3, 3) nearest the mean of rotations (K, 3, 3) (SVD projection)."""
    u, _, vt = np.linalg.svd(np.mean(rs, axis=0))
    d = np.sign(np.linalg.det(u @ vt))
    return u @ np.diag([1.0, 1.0, d]) @ vt


def gravity_spread(rotations: np.ndarray) -> float:
    """The smallest singular value of the unit gravity directions in the sensor frame at the
    sensor orientations (N, 3, 3): ``calibrate`` needs at least min_spread * sqrt(N / 3)."""
    u = np.einsum("nji,j->ni", rotations, GRAVITY)
    u = u / np.linalg.norm(u, axis=1, keepdims=True)
    return float(np.linalg.svd(u, compute_uv=False)[-1])


def plan(r_start: np.ndarray, num_poses: int, tilt: float, min_spread: float = 0.2) -> tuple[np.ndarray | None, str]:
    """(target sensor orientations (n, 3, 3) in base, "") or (None, why the set cannot calibrate)."""
    if int(num_poses) < MIN_POSES:
        return None, (f"num_poses: {num_poses} is too few, at least {MIN_POSES} static poses are needed "
                      "(3 gravity directions, twice)")
    if int(num_poses) > MAX_POSES:
        return None, f"num_poses: {num_poses} is too many (at most {MAX_POSES})"
    if not (math.isfinite(tilt) and 0.0 < tilt < math.pi / 2):
        return None, f"tilt: {tilt!r} rad is outside (0, pi/2)"
    targets = np.asarray(r_start, dtype=float) @ calibration_orientations(int(num_poses), float(tilt))
    spread, need = gravity_spread(targets), min_spread * math.sqrt(len(targets) / 3.0)
    if spread < need:
        return None, (f"degenerate pose set: the gravity directions do not span 3D (smallest singular value "
                      f"{spread:.3f} < {need:.3f}); tilt {tilt:.3g} rad is too small")
    return targets, ""


def _clamp(v: np.ndarray, limit: float) -> np.ndarray:
    n = float(np.linalg.norm(v))
    return v * (limit / n) if n > limit else v


class CalibrationSequence:
    """One calibration run (see the module docstring); not thread-safe: one owner calls it."""

    def __init__(self, config: SequenceConfig, T_start: np.ndarray, now: float):
        self.config = c = config
        self.t_start = now
        self.outcome: Outcome | None = None
        self.num_poses = int(c.num_poses)
        self._forces: list[np.ndarray] = []
        self._torques: list[np.ndarray] = []
        self._rotations: list[np.ndarray] = []
        self._residual = 0.0
        self._pose: np.ndarray | None = None
        self._pose_stamp = -math.inf
        self._fit: FTCalibration | None = None
        self._fit_error = ""
        t = np.asarray(T_start, dtype=float)
        if t.shape != (4, 4) or not np.all(np.isfinite(t)):
            self._finish(Status.INVALID, "the start pose is not a finite (4, 4) transform", now)
            return
        self._p_start, self._r_start = t[:3, 3].copy(), t[:3, :3].copy()
        self._targets, reason = plan(self._r_start, c.num_poses, c.tilt, c.min_spread)
        if self._targets is None:
            self._finish(Status.INVALID, reason, now)
            return
        self._pose, self._pose_stamp = t, now
        self._enter(Phase.MOVING, now)

    # --- inputs -------------------------------------------------------------------------
    def update_pose(self, stamp: float, T_base_fork: np.ndarray) -> None:
        """A fork_tip pose (4, 4) in base measured at ``stamp`` [s]."""
        if self.outcome is not None:
            return
        if not np.all(np.isfinite(T_base_fork)):
            self._finish(Status.ABORTED, "NaN in /ee_pose", stamp)
            return
        if stamp >= self._pose_stamp:
            self._pose, self._pose_stamp = T_base_fork, stamp
        if self.phase is Phase.AVERAGING and self._window[0] <= stamp <= self._window[1]:
            self._win_r.append(np.asarray(T_base_fork, dtype=float)[:3, :3])

    def add_sample(self, stamp: float, force, torque) -> None:
        """A raw reading (force (3,) [N], torque (3,) [N m], sensor frame) measured at ``stamp`` [s]."""
        if self.outcome is not None:
            return
        f, t = np.asarray(force, dtype=float), np.asarray(torque, dtype=float)
        if not (np.all(np.isfinite(f)) and np.all(np.isfinite(t))):
            self._finish(Status.ABORTED, "NaN or infinite raw F/T reading", stamp)
            return
        if self.phase is Phase.AVERAGING:
            self._last_sample = max(self._last_sample, stamp)
            if self._window[0] <= stamp <= self._window[1]:
                self._win_f.append(f)
                self._win_t.append(t)

    def cancel(self, now: float, why: str = "canceled") -> None:
        """Stop at once: the outcome is CANCELED, the twist zero."""
        if self.outcome is None:
            self._finish(Status.CANCELED, f"{why} after {len(self._forces)} of {self.num_poses} poses", now)

    # --- the clock ----------------------------------------------------------------------
    def tick(self, now: float) -> Step:
        """Advance to ``now`` [s]; the twist to command until the next tick."""
        if self.outcome is None:
            twist = self._advance(now)
        else:
            twist = ZERO_TWIST
        if self.outcome is not None:
            twist = ZERO_TWIST
        return Step(twist.copy(), self.phase, len(self._forces), self.num_poses, self._residual)

    def _advance(self, now: float) -> np.ndarray:
        c = self.config
        if now - self._phase_t0 > c.pose_timeout:
            which = "the start orientation" if self.phase is Phase.RETURNING else \
                f"pose {len(self._forces) + 1} of {self.num_poses}"
            verb = "reached" if self.phase in (Phase.MOVING, Phase.RETURNING) else "recorded"
            self._finish(Status.ABORTED, f"{which} not {verb} within {c.pose_timeout:g} s (phase "
                         f"{self.phase.value}, {self._angle_to_target():.3f} rad from it)", now)
            return ZERO_TWIST
        if self.phase in (Phase.MOVING, Phase.RETURNING):
            if now - self._pose_stamp > c.pose_stale:
                return ZERO_TWIST  # no fresh pose: hold still (the timeout ends it if none comes)
            err = rotation_vector(self._target() @ self._pose[:3, :3].T)
            angle = float(np.linalg.norm(err))
            if angle < self._best_angle * 0.9:
                self._best_angle, self._best_t = angle, now
            # reached, or close (within 5 tolerances) and no longer getting closer (a joint at its
            # limit): the fit needs known orientations, not exact ones, and /ee_pose gives them
            stalled = angle < 5 * c.angle_tolerance and now - self._best_t > STALL_TIME
            if angle < c.angle_tolerance or stalled:
                self._best_angle, self._best_t = math.inf, now
                if self.phase is Phase.RETURNING:
                    self._complete(now)
                else:
                    self._enter(Phase.SETTLING, now, keep_t0=True)
                return ZERO_TWIST
            w = _clamp(c.angular_gain * err, c.max_angular_speed)
            v = _clamp(c.linear_gain * (self._p_start - self._pose[:3, 3]), c.max_linear_speed)
            return np.concatenate([v, w])
        if self.phase is Phase.SETTLING:
            if now - self._settle_t0 >= c.settle_time:
                self._enter(Phase.AVERAGING, now, keep_t0=True)
            return ZERO_TWIST
        # AVERAGING
        end = self._window[1]
        if now >= end and (self._last_sample >= end or now >= end + c.sample_grace):
            self._record(now)
        return ZERO_TWIST

    # --- transitions --------------------------------------------------------------------
    def _target(self) -> np.ndarray:
        return self._r_start if self.phase is Phase.RETURNING else self._targets[len(self._forces)]

    def _angle_to_target(self) -> float:
        if self._pose is None or self.phase is Phase.DONE:
            return float("nan")
        return float(np.linalg.norm(rotation_vector(self._target() @ self._pose[:3, :3].T)))

    _best_angle = math.inf  # [rad] the closest the fork came to the current target
    _best_t = 0.0           # [s] when it last came 10 % closer

    def _enter(self, phase: Phase, now: float, keep_t0: bool = False) -> None:
        self.phase = phase
        if not keep_t0:
            self._phase_t0 = now
        if phase is Phase.SETTLING:
            self._settle_t0 = now
        elif phase is Phase.AVERAGING:
            self._window = (now, now + self.config.averaging_window)
            self._win_f, self._win_t, self._win_r = [], [], []
            self._last_sample = -math.inf

    def _record(self, now: float) -> None:
        c = self.config
        n = len(self._win_f)
        if n < c.min_samples or not self._win_r:
            self._finish(Status.ABORTED, f"pose {len(self._forces) + 1}: {n} raw F/T samples and "
                         f"{len(self._win_r)} poses in the {c.averaging_window:g} s window (at least "
                         f"{c.min_samples} samples and one pose needed): are /ft_sensor/raw and /ee_pose running?",
                         now)
            return
        self._forces.append(np.mean(self._win_f, axis=0))
        self._torques.append(np.mean(self._win_t, axis=0))
        self._rotations.append(mean_rotation(np.array(self._win_r)))
        self._fit, self._fit_error = self._solve()
        if self._fit is not None:
            self._residual = self._fit.residual_force
        if len(self._forces) < self.num_poses:
            self._enter(Phase.MOVING, now)
        else:
            self._enter(Phase.RETURNING, now)

    def _solve(self) -> tuple[FTCalibration | None, str]:
        com = None if self.config.com is None else np.asarray(self.config.com, dtype=float)
        try:
            return calibrate(np.array(self._forces), np.array(self._torques), np.array(self._rotations), com=com,
                             min_spread=self.config.min_spread), ""
        except ValueError as exc:
            return None, str(exc)

    def _complete(self, now: float) -> None:
        if len(self._forces) < self.num_poses or self._fit is None:
            self._finish(Status.ABORTED, f"the fit failed: {self._fit_error or 'poses missing'}", now)
            return
        cal = self._fit
        self._finish(Status.SUCCEEDED, f"{cal.n_poses} poses in {now - self.t_start:.1f} s: mass "
                     f"{cal.mass * 1000:.1f} g, residual {cal.residual_force:.4f} N / {cal.residual_torque:.5f} N m",
                     now, cal)

    def _finish(self, status: Status, message: str, now: float, cal: FTCalibration | None = None) -> None:
        self.phase = Phase.DONE
        k = len(self._forces)
        self.outcome = Outcome(status, message, cal, now - self.t_start,
                               np.array(self._forces).reshape(k, 3), np.array(self._torques).reshape(k, 3),
                               np.array(self._rotations).reshape(k, 3, 3))
