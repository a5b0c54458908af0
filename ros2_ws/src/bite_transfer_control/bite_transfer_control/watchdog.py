"""Safety watchdog logic (node-free): what the watchdog node (ARCHITECTURE.md node graph:
/ft_sensor/raw, /ft_sensor/compensated, /mouth_state, /cmd_twist, /transfer_active ->
/watchdog/status, /watchdog/estop, /watchdog/reset; issue 11 item 4) decides, without ROS.

Feed it the streams with their arrival times (any monotonic clock, seconds) and ask
``check(now)``; it answers a :class:`WatchdogStatus` whose ``level`` is OK, WARN or FAULT and
whose ``faults`` name every cause (the FAULT_* codes below).  A FAULT latches: it stays until
``reset(now)`` is called AND no cause is present any more (a reset while the force is still too
high is refused with the reason).  ``estop()`` latches ESTOP the same way.  The node turns a
FAULT into a zero twist for the arm (the admittance controller and the follower stop), which
is the "safety faults stop the arm" rule.

Checks (all thresholds in :class:`WatchdogParams`):

* F/T stream (the RAW sensor, ``on_ft``): no reading for ``ft_timeout`` -> FT_STALE; readings
  that keep coming but whose six values have not changed for ``ft_timeout`` -> FT_FROZEN (the
  time the raw values last changed is tracked: a real sensor's noise changes them every sample,
  so a frozen driver is caught even while its stamps go on; a noiseless simulated sensor at rest
  would be reported frozen); a non-finite reading -> FT_INVALID.
* Force: the COMPENSATED wrench (``on_ft_compensated``: the external force at the fork tips
  [N], torque about them [N m]) with |F| > ``max_force`` or |T| > ``max_torque`` ->
  FT_OVERLOAD; a non-finite one -> FT_INVALID.  While no compensated wrench is fresh (none
  younger than ``ft_timeout``: the compensator is uncalibrated, not running or dead) the
  watchdog falls back to the raw sensor against a tare: |F_raw - F_tare| > ``max_force`` or
  |T_raw - T_tare| > ``max_torque`` (torque about the sensor) -> FT_OVERLOAD.  The tare is the
  first valid raw reading, or the one at ``tare()``; the payload's own weight then cancels, and
  a change of orientation shifts gravity by at most 2 m g (1.3 N for a 65 g fork and food),
  which the fallback's limits leave room for.  ``values["force_source"]`` says which check
  ran.  Above ``warn_fraction`` of a limit: WARN.
* Mouth (only during a transfer: ``on_transfer(True)``, or ``mouth_required``): no
  /mouth_state for ``mouth_timeout`` (or none at all) -> MOUTH_STALE; ``detected`` false ->
  MOUTH_LOST.
* Commands: a /cmd_twist faster than ``max_linear_speed``/``max_angular_speed`` ->
  CMD_OVERSPEED; non-finite -> CMD_INVALID (the latest command, while younger than
  ``cmd_timeout``).  (Bounds on what the controllers send, not on what the arm does: the arm's
  own limits are the driver's business.)
* ``estop()`` -> ESTOP.

"No F/T reading yet" (the node has just started) is a FAULT while it lasts but is not latched:
nothing has gone wrong that a person must acknowledge, and the first readings clear it.  Every
other cause latches.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

OK, WARN, FAULT = "OK", "WARN", "FAULT"
FAULT_FT_STALE = "FT_STALE"
FAULT_FT_FROZEN = "FT_FROZEN"
FAULT_FT_INVALID = "FT_INVALID"
FAULT_FT_OVERLOAD = "FT_OVERLOAD"
FAULT_MOUTH_STALE = "MOUTH_STALE"
FAULT_MOUTH_LOST = "MOUTH_LOST"
FAULT_CMD_OVERSPEED = "CMD_OVERSPEED"
FAULT_CMD_INVALID = "CMD_INVALID"
FAULT_ESTOP = "ESTOP"
FAULT_CODES = (FAULT_FT_STALE, FAULT_FT_FROZEN, FAULT_FT_INVALID, FAULT_FT_OVERLOAD, FAULT_MOUTH_STALE,
               FAULT_MOUTH_LOST, FAULT_CMD_OVERSPEED, FAULT_CMD_INVALID, FAULT_ESTOP)
SOURCE_COMPENSATED = "compensated"  # values["force_source"]: the overload check used the compensated wrench
SOURCE_RAW_TARE = "raw-tare"  # ... the raw reading minus the tare (no fresh compensated wrench)
_NO_READING_YET = "no F/T reading yet"


@dataclass(frozen=True)
class WatchdogParams:
    """Limits of the watchdog (units in the comments)."""

    max_force: float = 3.0  # [N] |F| (compensated, or raw - tare) above this is FT_OVERLOAD
    max_torque: float = 0.5  # [N m] |T| (compensated, or raw - tare) above this is FT_OVERLOAD
    warn_fraction: float = 0.6  # WARN above this fraction of a force/torque limit
    ft_timeout: float = 0.05  # [s] no new F/T value for this long is FT_STALE / FT_FROZEN
    mouth_timeout: float = 0.5  # [s] no /mouth_state for this long during a transfer is MOUTH_STALE
    max_linear_speed: float = 0.1  # [m/s] commanded fork speed above this is CMD_OVERSPEED
    max_angular_speed: float = 1.0  # [rad/s] commanded rotation rate above this is CMD_OVERSPEED
    cmd_timeout: float = 0.5  # [s] a command older than this is no longer checked (nothing commanded)

    def __post_init__(self):
        for name, v in self.__dict__.items():
            if isinstance(v, bool) or not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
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


def _six(x) -> np.ndarray:
    """(6,) float array; a malformed input becomes six NaNs (invalid, never an exception)."""
    try:
        a = np.asarray(x, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        return np.full(6, np.nan)
    return a if a.shape == (6,) else np.full(6, np.nan)


class Watchdog:
    """The watchdog's state: the latest of each stream, the tare and the latched faults."""

    def __init__(self, params: WatchdogParams | None = None):
        self.params = params or WatchdogParams()
        self._ft: tuple[np.ndarray, float] | None = None  # (raw wrench (6,), arrival time)
        self._ft_changed = 0.0  # [s] arrival time of the last raw reading whose values differed
        self._compensated: tuple[np.ndarray, float] | None = None  # (wrench (6,) at the tips, time)
        self._tare: np.ndarray | None = None
        self._mouth: tuple[bool, float] | None = None
        self._cmd: tuple[np.ndarray, float] | None = None
        self._latched: dict[str, str] = {}
        self.mouth_required = False

    # --- inputs -------------------------------------------------------------------------
    def on_ft(self, wrench, now: float) -> None:
        """A raw F/T reading (fx, fy, fz [N], tx, ty, tz [N m], sensor frame) at time now [s]."""
        w = _six(wrench)
        if self._ft is None or not np.array_equal(w, self._ft[0], equal_nan=True):
            self._ft_changed = float(now)
        self._ft = (w, float(now))
        if self._tare is None and np.all(np.isfinite(w)):
            self._tare = w.copy()

    def on_ft_compensated(self, wrench, now: float) -> None:
        """A compensated wrench (external force [N] at the fork tips, torque [N m] about them;
        fx, fy, fz, tx, ty, tz in any frame: only the norms count) at time now [s]."""
        self._compensated = (_six(wrench), float(now))

    def on_mouth(self, detected: bool, now: float) -> None:
        """A /mouth_state (its ``detected`` flag) at time now [s]."""
        self._mouth = (bool(detected), float(now))

    def on_transfer(self, active: bool) -> None:
        """/transfer_active: while true (a bite is executing) the mouth is required."""
        self.mouth_required = bool(active)

    def on_cmd(self, twist, now: float) -> None:
        """A commanded twist (vx, vy, vz [m/s], wx, wy, wz [rad/s]) at time now [s]."""
        self._cmd = (_six(twist), float(now))

    def tare(self) -> bool:
        """Take the latest valid raw F/T reading as the zero of the fallback overload check."""
        if self._ft is None or not np.all(np.isfinite(self._ft[0])):
            return False
        self._tare = self._ft[0].copy()
        return True

    def estop(self, reason: str = "e-stop requested") -> None:
        self._latched[FAULT_ESTOP] = reason

    @property
    def latched(self) -> tuple[str, ...]:
        """The codes latched now (sorted)."""
        return tuple(sorted(self._latched))

    # --- decisions ----------------------------------------------------------------------
    def _active(self, now: float) -> tuple[dict[str, str], list[str], dict]:
        """({code: why} of the causes present now, warnings, figures)."""
        faults, warns, values = {}, [], {}
        self._check_stream(now, faults, values)
        self._check_force(now, faults, warns, values)
        if self.mouth_required:
            self._check_mouth(now, faults, values)
        self._check_cmd(now, faults, values)
        return faults, warns, values

    def _check_stream(self, now: float, faults: dict, values: dict) -> None:
        p = self.params
        if self._ft is None:
            faults[FAULT_FT_STALE] = _NO_READING_YET
            return
        w, t = self._ft
        age, unchanged = now - t, now - self._ft_changed
        values["ft_age"], values["ft_unchanged"] = age, unchanged
        if age > p.ft_timeout:
            faults[FAULT_FT_STALE] = f"last F/T reading {age:.3f} s old (limit {p.ft_timeout:g} s)"
        elif not np.all(np.isfinite(w)):
            faults[FAULT_FT_INVALID] = "F/T reading is not 6 finite numbers"
        elif unchanged > p.ft_timeout:
            faults[FAULT_FT_FROZEN] = (f"F/T values unchanged for {unchanged:.3f} s while readings arrive "
                                       f"(limit {p.ft_timeout:g} s)")

    def _check_force(self, now: float, faults: dict, warns: list, values: dict) -> None:
        p = self.params
        if self._compensated is not None and now - self._compensated[1] <= p.ft_timeout:
            w, source, what = self._compensated[0], SOURCE_COMPENSATED, "at the fork tips"
            values["compensated_age"] = now - self._compensated[1]
            if not np.all(np.isfinite(w)):
                faults[FAULT_FT_INVALID] = "compensated wrench is not 6 finite numbers"
                return
        elif self._ft is not None and self._tare is not None and np.all(np.isfinite(self._ft[0])):
            w, source, what = self._ft[0] - self._tare, SOURCE_RAW_TARE, "raw, beyond the tare"
        else:
            return
        force, torque = float(np.linalg.norm(w[:3])), float(np.linalg.norm(w[3:]))
        values["force"], values["torque"], values["force_source"] = force, torque, source
        if force > p.max_force or torque > p.max_torque:
            faults[FAULT_FT_OVERLOAD] = (f"force {force:.2f} N (limit {p.max_force:g}), torque {torque:.3f} "
                                         f"N m (limit {p.max_torque:g}) {what}")
        elif force > p.warn_fraction * p.max_force or torque > p.warn_fraction * p.max_torque:
            warns.append(f"force {force:.2f} N, torque {torque:.3f} N m ({source}): above "
                         f"{100 * p.warn_fraction:.0f} % of a limit")

    def _check_mouth(self, now: float, faults: dict, values: dict) -> None:
        if self._mouth is None:
            faults[FAULT_MOUTH_STALE] = "no /mouth_state during a transfer"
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

    def _latch(self, faults: dict[str, str]) -> None:
        for code, why in faults.items():
            if why != _NO_READING_YET:
                self._latched.setdefault(code, why)

    def check(self, now: float) -> WatchdogStatus:
        """The status at time now [s]; active faults are latched."""
        faults, warns, values = self._active(now)
        self._latch(faults)
        causes = {**self._latched, **faults}
        if causes:
            lines = [f"{code}: {faults[code] if code in faults else why + ' (latched; reset to clear)'}"
                     for code, why in sorted(causes.items())]
            return WatchdogStatus(FAULT, tuple(sorted(causes)), "\n".join(lines), values)
        if warns:
            return WatchdogStatus(WARN, (), "\n".join(warns), values)
        return WatchdogStatus(OK, (), "ok", values)

    def reset(self, now: float) -> tuple[bool, str]:
        """Clear every latched fault, ESTOP included, if no cause is present now; otherwise
        keep them and say which causes remain.  A reset never re-tares: it cannot hide a
        force.  (success, message)."""
        faults, _, _ = self._active(now)
        if faults:
            self._latched.update({c: w for c, w in faults.items() if w != _NO_READING_YET})
            return False, "reset refused: " + "; ".join(f"{c}: {w}" for c, w in sorted(faults.items()))
        self._latched.clear()
        return True, "reset: no fault present"
