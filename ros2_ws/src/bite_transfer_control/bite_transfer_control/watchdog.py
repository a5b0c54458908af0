"""Safety watchdog logic (node-free): what the watchdog node (ARCHITECTURE.md node graph:
/ft_sensor/raw, /mouth_state, /cmd_twist -> /watchdog/status, /watchdog/estop, /watchdog/reset)
decides, without ROS.

Feed it the streams with their arrival times (any monotonic clock, seconds) and ask
``check(now)``; it answers a :class:`WatchdogStatus` whose ``level`` is OK, WARN or FAULT and
whose ``faults`` name every cause (the FAULT_* codes below).  A FAULT latches: it stays until
``reset(now)`` is called AND no cause is present any more (a reset while the force is still too
high is refused with the reason).  ``estop()`` latches ESTOP the same way.  The node turns a
FAULT into a zero twist for the arm (the admittance controller and the follower stop), which
is the "safety faults stop the arm" rule.

Checks (all thresholds in :class:`WatchdogParams`):

* F/T: a reading older than ``ft_timeout`` (or none yet) -> FT_STALE; a non-finite one ->
  FT_INVALID; |F - F_tare| > ``max_force`` or |T - T_tare| > ``max_torque`` -> FT_OVERLOAD.
  The watchdog reads the RAW sensor (it must not depend on the compensator's calibration), so
  it compares against a tare taken at ``reset``/``tare`` (the payload's own weight then
  cancels; a change of orientation shifts gravity by at most 2 m g, which the default limits
  leave room for).  Above ``warn_fraction`` of a limit: WARN.
* Mouth (only while ``mouth_required``, i.e. during a bite): no /mouth_state for
  ``mouth_timeout`` -> MOUTH_STALE; ``detected`` false -> MOUTH_LOST.
* Commands: a /cmd_twist faster than ``max_linear_speed``/``max_angular_speed`` ->
  CMD_OVERSPEED; non-finite -> CMD_INVALID (the latest command, while younger than
  ``cmd_timeout``).  (Bounds on what the controllers send, not on what
  the arm does: the arm's own limits are the driver's business.)
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

OK, WARN, FAULT = "OK", "WARN", "FAULT"
FAULT_FT_STALE = "FT_STALE"
FAULT_FT_INVALID = "FT_INVALID"
FAULT_FT_OVERLOAD = "FT_OVERLOAD"
FAULT_MOUTH_STALE = "MOUTH_STALE"
FAULT_MOUTH_LOST = "MOUTH_LOST"
FAULT_CMD_OVERSPEED = "CMD_OVERSPEED"
FAULT_CMD_INVALID = "CMD_INVALID"
FAULT_ESTOP = "ESTOP"


@dataclass(frozen=True)
class WatchdogParams:
    """Limits of the watchdog (units in the comments)."""

    max_force: float = 5.0  # [N] |F - F_tare| above this is FT_OVERLOAD
    max_torque: float = 0.5  # [N m] |T - T_tare| above this is FT_OVERLOAD
    warn_fraction: float = 0.6  # WARN above this fraction of a force/torque limit
    ft_timeout: float = 0.1  # [s] no F/T reading for this long is FT_STALE
    mouth_timeout: float = 0.5  # [s] no /mouth_state for this long during a bite is MOUTH_STALE
    max_linear_speed: float = 0.1  # [m/s] commanded fork speed above this is CMD_OVERSPEED
    max_angular_speed: float = 1.0  # [rad/s] commanded rotation rate above this is CMD_OVERSPEED
    cmd_timeout: float = 0.5  # [s] a command older than this is no longer checked (nothing commanded)

    def __post_init__(self):
        for name, v in self.__dict__.items():
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
                raise ValueError(f"{name}: must be a finite number > 0, got {v!r}")
        if self.warn_fraction >= 1.0:
            raise ValueError(f"warn_fraction: must be below 1, got {self.warn_fraction}")


@dataclass(frozen=True)
class WatchdogStatus:
    """level OK / WARN / FAULT; faults: the codes of every active or latched cause; message:
    one line per cause; values: the figures behind them (force [N], torque [N m], ages [s])."""

    level: str
    faults: tuple[str, ...]
    message: str
    values: dict = field(default_factory=dict)

    @property
    def stop(self) -> bool:
        """True when the arm must not move."""
        return self.level == FAULT


class Watchdog:
    """The watchdog's state: the latest of each stream, the tare and the latched faults."""

    def __init__(self, params: WatchdogParams | None = None):
        self.params = params or WatchdogParams()
        self._ft: tuple[np.ndarray, float] | None = None  # (wrench (6,), time)
        self._tare: np.ndarray | None = None
        self._mouth: tuple[bool, float] | None = None
        self._cmd: tuple[np.ndarray, float] | None = None
        self._latched: dict[str, str] = {}
        self.mouth_required = False

    # --- inputs -------------------------------------------------------------------------
    def on_ft(self, wrench, now: float) -> None:
        """A raw F/T reading (fx, fy, fz [N], tx, ty, tz [N m]) at time now [s]."""
        w = np.asarray(wrench, dtype=float).reshape(-1)
        if w.shape != (6,):
            w = np.full(6, np.nan)
        self._ft = (w, float(now))
        if self._tare is None and np.all(np.isfinite(w)):
            self._tare = w.copy()

    def on_mouth(self, detected: bool, now: float) -> None:
        """A /mouth_state (its ``detected`` flag) at time now [s]."""
        self._mouth = (bool(detected), float(now))

    def on_cmd(self, twist, now: float) -> None:
        """A commanded twist (vx, vy, vz [m/s], wx, wy, wz [rad/s]) at time now [s]."""
        t = np.asarray(twist, dtype=float).reshape(-1)
        self._cmd = (t if t.shape == (6,) else np.full(6, np.nan), float(now))

    def tare(self) -> bool:
        """Take the latest valid F/T reading as the zero of the overload check."""
        if self._ft is None or not np.all(np.isfinite(self._ft[0])):
            return False
        self._tare = self._ft[0].copy()
        return True

    def estop(self, reason: str = "e-stop requested") -> None:
        self._latched[FAULT_ESTOP] = reason

    # --- decisions ----------------------------------------------------------------------
    def _active(self, now: float) -> tuple[dict[str, str], list[str], dict]:
        """({code: why} of the causes present now, warnings, figures)."""
        faults, warns, values = {}, [], {}
        self._check_ft(now, faults, warns, values)
        if self.mouth_required:
            self._check_mouth(now, faults, values)
        self._check_cmd(now, faults, values)
        return faults, warns, values

    def _check_ft(self, now: float, faults: dict, warns: list, values: dict) -> None:
        p = self.params
        if self._ft is None:
            faults[FAULT_FT_STALE] = "no F/T reading yet"
            return
        w, t = self._ft
        values["ft_age"] = now - t
        if now - t > p.ft_timeout:
            faults[FAULT_FT_STALE] = f"last F/T reading {now - t:.3f} s old (limit {p.ft_timeout:g} s)"
        if not np.all(np.isfinite(w)):
            faults[FAULT_FT_INVALID] = "F/T reading is not 6 finite numbers"
            return
        if self._tare is None:
            return
        d = w - self._tare
        force, torque = float(np.linalg.norm(d[:3])), float(np.linalg.norm(d[3:]))
        values["force"], values["torque"] = force, torque
        if force > p.max_force or torque > p.max_torque:
            faults[FAULT_FT_OVERLOAD] = (f"force {force:.2f} N (limit {p.max_force:g}), torque {torque:.3f} "
                                         f"N m (limit {p.max_torque:g}) beyond the tare")
        elif force > p.warn_fraction * p.max_force or torque > p.warn_fraction * p.max_torque:
            warns.append(f"force {force:.2f} N, torque {torque:.3f} N m: above {100 * p.warn_fraction:.0f} % "
                         "of a limit")

    def _check_mouth(self, now: float, faults: dict, values: dict) -> None:
        if self._mouth is None:
            faults[FAULT_MOUTH_STALE] = "no /mouth_state during a bite"
            return
        detected, t = self._mouth
        values["mouth_age"] = now - t
        if now - t > self.params.mouth_timeout:
            faults[FAULT_MOUTH_STALE] = (f"last /mouth_state {now - t:.3f} s old "
                                         f"(limit {self.params.mouth_timeout:g} s)")
        elif not detected:
            faults[FAULT_MOUTH_LOST] = "the mouth is not detected"

    def _check_cmd(self, now: float, faults: dict, values: dict) -> None:
        p = self.params
        if self._cmd is None or now - self._cmd[1] > p.cmd_timeout:
            return
        c = self._cmd[0]
        if not np.all(np.isfinite(c)):
            faults[FAULT_CMD_INVALID] = "commanded twist is not 6 finite numbers"
            return
        v, w = float(np.linalg.norm(c[:3])), float(np.linalg.norm(c[3:]))
        values["cmd_speed"], values["cmd_rate"] = v, w
        if v > p.max_linear_speed * (1 + 1e-9) or w > p.max_angular_speed * (1 + 1e-9):
            faults[FAULT_CMD_OVERSPEED] = (f"commanded {v:.3f} m/s, {w:.3f} rad/s (limits "
                                           f"{p.max_linear_speed:g}, {p.max_angular_speed:g})")

    def check(self, now: float) -> WatchdogStatus:
        """The status at time now [s]; active faults are latched."""
        faults, warns, values = self._active(now)
        for code, why in faults.items():
            self._latched.setdefault(code, why)
        if self._latched:
            lines = [f"{code}: {faults.get(code, why + ' (latched; reset to clear)')}"
                     for code, why in sorted(self._latched.items())]
            return WatchdogStatus(FAULT, tuple(sorted(self._latched)), "; ".join(lines), values)
        if warns:
            return WatchdogStatus(WARN, (), "; ".join(warns), values)
        return WatchdogStatus(OK, (), "ok", values)

    def reset(self, now: float) -> tuple[bool, str]:
        """Clear every latched fault, ESTOP included, if no cause is present now; otherwise
        keep them and say which causes remain.  A reset never re-tares: it cannot hide a
        force.  (success, message)."""
        faults, _, _ = self._active(now)
        if faults:
            for code, why in faults.items():
                self._latched[code] = why
            return False, "reset refused: " + "; ".join(f"{c}: {w}" for c, w in sorted(faults.items()))
        self._latched.clear()
        return True, "reset: no fault present"
