"""The pinhole camera's intrinsics check, shared by the food clouds and the mouth estimate.

K = [[fx, s, cx], [0, fy, cy], [0, 0, 1]] [px] (sensor_msgs/CameraInfo.k, row by row).
"""

from __future__ import annotations

import numpy as np


def check_intrinsics(K, field: str = "K") -> np.ndarray:
    """K (3, 3) [px] (or its 9 values row by row, as CameraInfo.k) as floats; ValueError naming
    ``field`` when it is not a pinhole intrinsic matrix (a camera_info of zeros is what a driver sends
    before it is calibrated)."""
    try:
        k = np.array(K, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{field}: need a (3, 3) intrinsic matrix, got {K!r}") from None
    if k.size == 9:
        k = k.reshape(3, 3)
    if k.shape != (3, 3):
        raise ValueError(f"{field}: need a (3, 3) intrinsic matrix, got shape {k.shape}")
    if not np.all(np.isfinite(k)):
        raise ValueError(f"{field}: every entry must be finite (NaN or inf intrinsics)")
    if not (k[0, 0] > 0.0 and k[1, 1] > 0.0):
        raise ValueError(f"{field}: the focal lengths must be > 0 px, got fx = {k[0, 0]}, fy = {k[1, 1]}")
    if not np.allclose(k[2], (0.0, 0.0, 1.0)) or k[1, 0] != 0.0:
        raise ValueError(f"{field}: need the form [[fx, s, cx], [0, fy, cy], [0, 0, 1]], got {k.tolist()}")
    return k
