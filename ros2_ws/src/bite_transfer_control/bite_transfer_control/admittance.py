"""Force-reactive admittance filter (paper Appendix C, "Force-Reactive Controller", Eqs. 19-20),
node-free.

The compensated force on the fork F(t) (3,) [N] (``ft_compensation.compensate``, rotated into
the base frame) is turned into a linear end-effector velocity by a PID on the force outside a
dead band of half-width F_th:

    e(t) = min(F(t) + F_th, max(F(t) - F_th, 0))                       (Eq. 20, per axis)
    v(t) = K_p e(t) + K_i int_0^t e dtau + K_d de/dt                   (Eq. 19)

While every component of F lies inside the band [-F_th, F_th] the trajectory follower's nominal
twist passes unchanged; as soon as one leaves it, the nominal command is ignored and the
force command is returned instead (linear only, angular zero: "In practice, we used only linear
velocity commands from the force readings"). The paper sets F_th "around 0.25 N".

Choices the paper leaves open (documented here, tested in test/test_admittance.py):

* Sign: F is the external force acting ON the fork (what ``compensate`` returns), so a
  positive gain moves the fork along the force: the robot yields to a push from the mouth.
* The integral and the derivative restart from zero whenever the force re-enters the band
  (the PID only acts outside it, and an integral kept from an earlier contact would make the
  next contact start with a jump); the integral is clamped to ``integral_limit`` [N s]
  (anti-windup) and the derivative is of e, low-pass filtered with time constant
  ``derivative_tau`` [s].
* The force command's speed is clamped to ``max_speed`` [m/s]; the nominal twist is passed
  as given (the follower bounds it).
* A non-finite force, twist or time step raises ValueError: the node must stop the arm, not
  guess.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

PASS_THROUGH = "nominal"  # the follower's twist, unchanged
FORCE = "force"  # the force command replaced it


@dataclass(frozen=True)
class AdmittanceParams:
    """Gains and limits of Eqs. 19-20 (units in the comments)."""

    kp: float = 0.05  # [m/s per N] proportional gain
    ki: float = 0.0  # [m/s per N s] integral gain
    kd: float = 0.0  # [m per N] derivative gain
    force_threshold: float = 0.25  # [N] F_th, half-width of the dead band (paper: about 0.25 N)
    max_speed: float = 0.05  # [m/s] bound on the force command's speed
    integral_limit: float = 5.0  # [N s] anti-windup clamp of each integral component
    derivative_tau: float = 0.02  # [s] time constant of the derivative's low-pass filter

    def __post_init__(self):
        for name in ("kp", "ki", "kd", "force_threshold", "max_speed", "integral_limit", "derivative_tau"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v >= 0):
                raise ValueError(f"{name}: must be a finite number >= 0, got {v!r}")
        if self.kp == self.ki == self.kd == 0:
            raise ValueError("kp, ki, kd: at least one gain must be positive")


def deadband(force, threshold: float) -> np.ndarray:
    """Eq. 20 for (..., 3) forces [N]: 0 inside [-threshold, threshold], else the excess."""
    f = np.asarray(force, dtype=float)
    return np.minimum(f + threshold, np.maximum(f - threshold, 0.0))


def _vector(x, n: int, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=float).reshape(-1)
    if a.shape != (n,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: need {n} finite numbers, got {np.asarray(x).tolist()!r}")
    return a


class AdmittanceFilter:
    """Eqs. 19-20 as a stateful filter: ``step(force, nominal_twist, dt)`` once per control tick."""

    def __init__(self, params: AdmittanceParams | None = None):
        self.params = params or AdmittanceParams()
        self.reset()

    def reset(self) -> None:
        """Forget the integral and the derivative (no contact)."""
        self._integral = np.zeros(3)
        self._last_error: np.ndarray | None = None
        self._derivative = np.zeros(3)

    def step(self, force, nominal_twist, dt: float) -> tuple[np.ndarray, str]:
        """(twist (6,) = linear [m/s] + angular [rad/s] in base, mode PASS_THROUGH or FORCE) for
        the external force on the fork ``force`` (3,) [N, base] and the follower's twist (6,)."""
        p = self.params
        f = _vector(force, 3, "force")
        nominal = _vector(nominal_twist, 6, "nominal_twist")
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"dt: must be a finite time step > 0 [s], got {dt!r}")
        e = deadband(f, p.force_threshold)
        if not np.any(e):
            self.reset()
            return nominal.copy(), PASS_THROUGH
        self._integral = np.clip(self._integral + e * dt, -p.integral_limit, p.integral_limit)
        if self._last_error is not None:
            raw = (e - self._last_error) / dt
            a = dt / (p.derivative_tau + dt)
            self._derivative = self._derivative + a * (raw - self._derivative)
        self._last_error = e
        v = p.kp * e + p.ki * self._integral + p.kd * self._derivative
        speed = float(np.linalg.norm(v))
        if speed > p.max_speed:
            v = v * (p.max_speed / speed)
        return np.concatenate([v, np.zeros(3)]), FORCE
