"""The external wrench at the fork tips, in base, from raw F/T samples (node-free): the
ft_compensator's hot path, one call per raw sample (500 Hz).

* :class:`PoseHistory`: the fork's recent orientations (R_base_fork (3, 3) by stamp), and the
  one nearest in time to a raw sample's stamp (None when none is within a tolerance).
* :func:`tip_wrench`: raw reading minus bias and payload weight (``FTCalibration``'s model),
  the torque moved from the sensor origin to the tips (tau_tip = tau_sensor - r x f, with the
  tips at r = (0, 0, sensor_offset) in the sensor frame), both rotated to base.  The sensor's
  axes are the fork_tip axes, so R_base_sensor = R_base_fork.

Units: N, N m, m, s.  Plain floats and 3-vectors: np.cross and the calibration's input checks
cost more than the whole sample budget.
"""

from __future__ import annotations

import bisect
import math

import numpy as np
from bite_transfer_core.frames import GRAVITY

from bite_transfer_control.fake_arm import cross3
from bite_transfer_control.ft_compensation import FTCalibration

_G = tuple(float(g) for g in GRAVITY)


class PoseHistory:
    """Orientations (3, 3) by stamp [s], the last ``horizon`` seconds of them."""

    def __init__(self, horizon: float = 0.5):
        self.horizon = float(horizon)
        self._stamps: list[float] = []
        self._rotations: list[np.ndarray] = []

    def __len__(self) -> int:
        return len(self._stamps)

    def add(self, stamp: float, rotation: np.ndarray) -> None:
        """Keep R_base_fork (3, 3) measured at ``stamp`` (out of order is fine; non-finite is not kept)."""
        if not (math.isfinite(stamp) and np.all(np.isfinite(rotation))):
            return
        if not self._stamps or stamp >= self._stamps[-1]:
            self._stamps.append(stamp)
            self._rotations.append(rotation)
        else:
            i = bisect.bisect_right(self._stamps, stamp)
            self._stamps.insert(i, stamp)
            self._rotations.insert(i, rotation)
        cut = bisect.bisect_left(self._stamps, self._stamps[-1] - self.horizon)
        if cut > 16:  # trim in batches
            del self._stamps[:cut], self._rotations[:cut]

    def nearest(self, stamp: float, tolerance: float) -> np.ndarray | None:
        """The orientation stamped nearest ``stamp`` [s], if within ``tolerance`` [s] of it."""
        s = self._stamps
        if not s:
            return None
        i = bisect.bisect_left(s, stamp)
        best = None
        for j in (i - 1, i):
            if 0 <= j < len(s) and (best is None or abs(s[j] - stamp) < abs(s[best] - stamp)):
                best = j
        if abs(s[best] - stamp) > tolerance or s[best] < s[-1] - self.horizon:
            return None
        return self._rotations[best]

    def latest_stamp(self) -> float:
        return self._stamps[-1] if self._stamps else -math.inf


def tip_wrench(cal: FTCalibration, force: np.ndarray, torque: np.ndarray, r_base_sensor: np.ndarray,
               sensor_offset: float) -> tuple[np.ndarray, np.ndarray]:
    """(force (3,) [N], torque about the fork tips (3,) [N m]) in base: the external wrench on the
    fork from a raw reading (force (3,), torque (3,), sensor frame) at orientation R_base_sensor."""
    r = r_base_sensor
    u = r[0] * _G[0] + r[1] * _G[1] + r[2] * _G[2]  # R^T g: gravity in the sensor frame
    f_g = cal.mass * u
    f = force - cal.force_bias - f_g
    t = torque - cal.torque_bias - cross3(cal.com, f_g)
    # the tips at (0, 0, d): r x f = (-d f_y, d f_x, 0)
    t = t - np.array([-sensor_offset * f[1], sensor_offset * f[0], 0.0])
    return r @ f, r @ t
