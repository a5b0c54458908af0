"""The fake hardware's physics (node-free): a velocity-controlled Franka Panda holding the fork
(the planner's PyBullet model, ``bite_transfer_core.geometry.robot.PandaFork``) and an ATI
Mini45-like F/T sensor between the hand and the fork.

* ``FakeArm.step(twist, dt)``: the commanded fork_tip twist (base frame) becomes joint
  velocities by damped least squares on the fork_tip Jacobian (``PandaFork.jacobian``),
  scaled down to ``max_joint_speed``; a joint that would pass its limit is locked there and
  the twist solved again with the others (the clamping of redundant-arm velocity IK: a 7-joint
  arm with one joint at its limit still follows most twists; with the joint merely stopped, a
  demo transfer stood 12 mm short of its goal for 10 s); the joints integrate.
* ``FakeArm.ft_raw(external_force)``: what the sensor reads, in its own frame (axes of
  fork_tip, origin ``sensor_offset`` m behind the tips along -z): the payload's weight and
  torque (mass, centre of mass), the bias, Gaussian noise, and an external force [N, base]
  acting at the fork tips (e.g. the mouth pushing back). This is the model of
  ``ft_compensation`` (Eqs. 17-18), so calibration can be checked against the truth.
* ``MouthWall``: a contact model for tests and demos: a plane across the mouth axis at depth
  ``z_wall`` in the mouth frame that pushes the fork tip back out with ``stiffness`` N/m.

Units: m, rad, s, N, N m, kg.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from bite_transfer_core.frames import GRAVITY


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b for two (3,) vectors (np.cross costs ~60 us a call; this ~2)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


LOCK_PASSES = 4  # joints locked at their limits one pass at a time (then clipped)


@dataclass(frozen=True)
class FakeArmParams:
    """The simulated arm and sensor (units in the comments)."""

    payload_mass: float = 0.06  # [kg] fork + mount + food beyond the sensor
    payload_com: tuple = (0.0, 0.004, 0.09)  # [m] its centre of mass in the sensor frame
    force_bias: tuple = (0.35, -0.20, 0.55)  # [N] sensor bias
    torque_bias: tuple = (0.012, -0.008, 0.004)  # [N m]
    force_noise: float = 0.02  # [N] standard deviation per axis
    torque_noise: float = 0.0005  # [N m] standard deviation per axis
    sensor_offset: float = 0.16  # [m] sensor origin behind the fork tips along fork_tip -z
    damping: float = 0.02  # damped least squares: lambda [m]
    max_joint_speed: float = 1.5  # [rad/s] largest joint speed
    # [1/s] while the fork moves, the joints' self-motion (the Jacobian's null space: the fork does not
    # move) is pulled toward the home posture at this rate, as a Cartesian impedance controller's
    # null-space stiffness does on the real arm; 0: plain damped least squares, whose self-motion
    # drifts from bite to bite (a demo's wrist ended 1.6-1.9 rad from every goal by the third bite)
    posture_gain: float = 0.5

    def __post_init__(self):
        for name in ("payload_mass", "force_noise", "torque_noise", "sensor_offset", "damping", "max_joint_speed",
                     "posture_gain"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"{name}: must be a finite number >= 0, got {v!r}")
        for name in ("payload_com", "force_bias", "torque_bias"):
            if np.shape(getattr(self, name)) != (3,) or not np.all(np.isfinite(getattr(self, name))):
                raise ValueError(f"{name}: need 3 finite numbers")


@dataclass(frozen=True)
class MouthWall:
    """A plane across the mouth axis at z = z_wall [m] (mouth frame; into the mouth is -z):
    a fork tip deeper than it is pushed back along +z_mouth with stiffness [N/m] x depth."""

    T_base_mouth: np.ndarray
    z_wall: float = -0.01
    stiffness: float = 300.0

    def force(self, T_base_fork: np.ndarray) -> np.ndarray:
        """(3,) [N, base] on the fork tips."""
        tip_in_mouth = np.linalg.inv(self.T_base_mouth) @ np.append(T_base_fork[:3, 3], 1.0)
        depth = self.z_wall - tip_in_mouth[2]
        return self.T_base_mouth[:3, 2] * self.stiffness * max(0.0, depth)


def _row_space_part(j: np.ndarray, jjt: np.ndarray, v: np.ndarray) -> np.ndarray:
    """J^+ J v, the part of v (7,) that moves the fork (J (6, 7), jjt = J J^T): J^T (J J^T)^-1 J v at
    full rank, a tenth of pinv's cost on the 1 kHz step; pinv where J J^T is singular or ill-conditioned
    (an orthogonal projection never lengthens v, so a longer result means the solve went wrong)."""
    try:
        out = j.T @ np.linalg.solve(jjt, j @ v)
        if np.all(np.isfinite(out)) and np.linalg.norm(out) <= np.linalg.norm(v) * (1.0 + 1e-6) + 1e-12:
            return out
    except np.linalg.LinAlgError:
        pass
    return np.linalg.pinv(j) @ (j @ v)


class FakeArm:
    """Joint state, twist integration and F/T readings of the simulated Panda + fork + sensor."""

    def __init__(self, robot, q0=None, params: FakeArmParams | None = None, seed: int = 0):
        self.robot = robot  # a bite_transfer_core PandaFork (not thread-safe: one owner)
        self.params = params or FakeArmParams()
        self.q = np.array(robot.home if q0 is None else q0, dtype=float)
        if self.q.shape != (7,) or not np.all(np.isfinite(self.q)):
            raise ValueError("q0: need 7 finite joint angles [rad]")
        self.q = np.clip(self.q, robot.lower, robot.upper)
        self.qd = np.zeros(7)
        self.payload_mass = float(self.params.payload_mass)  # [kg] may change (food eaten, new food)
        self.payload_com = np.asarray(self.params.payload_com, dtype=float)  # [m] sensor frame
        self._rng = np.random.default_rng(seed)
        self.t_sensor_forktip = np.eye(4)
        self.t_sensor_forktip[2, 3] = self.params.sensor_offset
        self._t_forktip_sensor = np.linalg.inv(self.t_sensor_forktip)

    # --- kinematics ---------------------------------------------------------------------
    def fork_pose(self, q=None) -> np.ndarray:
        """T_base_forktip (4, 4) at q (default: the current joints)."""
        return self.robot.fk(self.q if q is None else q)

    def sensor_pose(self, q=None) -> np.ndarray:
        """T_base_sensor (4, 4)."""
        return self.fork_pose(q) @ self._t_forktip_sensor

    def jacobian(self, q=None) -> np.ndarray:
        """(6, 7) fork_tip Jacobian: linear [m/rad] over angular [rad/rad], base frame."""
        return self.robot.jacobian(self.q if q is None else q)

    def step(self, twist, dt: float) -> np.ndarray:
        """Apply the fork_tip twist (6,) [m/s, rad/s, base] for dt [s]; returns the joint
        velocities used (7,) [rad/s]. A non-finite twist is refused (ValueError), the arm holds."""
        tw = np.asarray(twist, dtype=float).reshape(-1)
        if tw.shape != (6,) or not np.all(np.isfinite(tw)):
            self.qd = np.zeros(7)
            raise ValueError(f"twist: need 6 finite numbers, got {np.asarray(twist).tolist()!r}")
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"dt: must be a finite time step > 0 [s], got {dt!r}")
        p = self.params
        jac = self.jac = self.jacobian()
        lam2 = p.damping ** 2
        locked = np.zeros(7, dtype=bool)
        for _ in range(LOCK_PASSES):
            j = np.where(locked, 0.0, 1.0) * jac   # the locked joints' columns out
            jjt = j @ j.T
            qd = j.T @ np.linalg.solve(jjt + lam2 * np.eye(6), tw)
            if p.posture_gain > 0 and np.any(tw != 0.0):
                # while the fork moves, the self-motion toward home: (I - J^+ J) k (q_home - q) on the free
                # joints (a zero twist, a stop among them, stands every joint still)
                pull = np.where(locked, 0.0, p.posture_gain * (self.robot.home - self.q))
                qd = qd + pull - _row_space_part(j, jjt, pull)
            fastest = float(np.max(np.abs(qd))) if qd.size else 0.0
            if fastest > p.max_joint_speed:
                qd *= p.max_joint_speed / fastest
            q_try = self.q + qd * dt
            passing = ~locked & ((q_try < self.robot.lower) | (q_try > self.robot.upper))
            if not passing.any():
                break
            locked |= passing
        q_next = np.clip(self.q + qd * dt, self.robot.lower, self.robot.upper)
        self.qd = (q_next - self.q) / dt
        self.q = q_next
        return self.qd.copy()

    def tip_twist(self) -> np.ndarray:
        """(6,) the fork_tip twist of the last step [m/s, rad/s, base] (J qd at its start)."""
        jac = getattr(self, "jac", None)
        return np.zeros(6) if jac is None else jac @ self.qd

    # --- F/T ----------------------------------------------------------------------------
    def set_payload(self, mass: float, com) -> None:
        """The payload beyond the sensor now: mass [kg] >= 0, centre of mass (3,) [m] in the sensor frame."""
        com = np.asarray(com, dtype=float)
        if not (np.isfinite(mass) and mass >= 0) or com.shape != (3,) or not np.all(np.isfinite(com)):
            raise ValueError("payload: need a finite mass >= 0 [kg] and 3 finite com values [m], "
                             f"got {mass!r}, {com!r}")
        self.payload_mass, self.payload_com = float(mass), com

    def ft_true(self, external_force=None, q=None, external_torque=None) -> tuple[np.ndarray, np.ndarray]:
        """Noise-free reading (force (3,) [N], torque (3,) [N m], sensor frame) with an external
        force (3,) [N, base] and torque (3,) [N m, base] about the fork tips."""
        p = self.params
        r = self.sensor_pose(q)[:3, :3]
        f_ext = np.zeros(3) if external_force is None else np.asarray(external_force, dtype=float)
        weight = self.payload_mass * (r.T @ GRAVITY)
        f_tip = r.T @ f_ext  # the external force in the sensor frame, acting at the tips
        tip = self.t_sensor_forktip[:3, 3]
        force = weight + f_tip + np.asarray(p.force_bias)
        torque = cross3(self.payload_com, weight) + cross3(tip, f_tip) + np.asarray(p.torque_bias)
        if external_torque is not None:
            torque = torque + r.T @ np.asarray(external_torque, dtype=float)
        return force, torque

    def ft_raw(self, external_force=None, q=None, external_torque=None) -> tuple[np.ndarray, np.ndarray]:
        """A reading as the sensor gives it: ``ft_true`` plus Gaussian noise."""
        f, t = self.ft_true(external_force, q, external_torque)
        p = self.params
        return f + self._rng.normal(0.0, p.force_noise, 3), t + self._rng.normal(0.0, p.torque_noise, 3)
