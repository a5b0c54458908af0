"""The F/T calibration on disk (node-free): an :class:`~bite_transfer_control.ft_compensation.FTCalibration`
as a small JSON file, written atomically, read back with every field checked.

    save(path, calibration)                  # OSError when the folder cannot be written
    calibration, reason = load(path)         # (None, why) for anything but a sound file

The file holds the payload's mass [kg] and centre of mass (3,) [m, sensor frame], the force
bias (3,) [N] and torque bias (3,) [N m], the fit's RMS residuals [N], [N m], the number of
poses, when it was made (``created``, seconds since the epoch, and the same in ISO 8601) and a
format version.  It is written to a temporary file in the same folder, flushed to disk and
renamed over the old one, so a reader sees the old calibration or the new one, never half.

``load`` never raises: a missing, unreadable, malformed or non-finite file, another format
version, or values no fork can have (mass outside [0, 2] kg, the centre of mass more than
0.5 m from the sensor, a force bias over 50 N or a torque bias over 5 N m on an axis) give
``None`` and the reason, which the node reports as "uncalibrated: <reason>".
"""

from __future__ import annotations

import json
import math
import os
import tempfile
import time
from dataclasses import dataclass

import numpy as np

from bite_transfer_control.ft_compensation import FTCalibration

FORMAT = "bite_transfer/ft_calibration"
VERSION = 1
MAX_MASS = 2.0          # [kg]
MAX_COM = 0.5           # [m] distance of the centre of mass from the sensor origin
MAX_FORCE_BIAS = 50.0   # [N] per axis
MAX_TORQUE_BIAS = 5.0   # [N m] per axis
MAX_FILE_SIZE = 1 << 16  # [bytes] a calibration is a few hundred


@dataclass(frozen=True)
class Stored:
    """A loaded calibration and when it was made (seconds since the epoch)."""

    calibration: FTCalibration
    created: float


def to_dict(cal: FTCalibration, created: float | None = None) -> dict:
    """The JSON object of ``cal`` (``created`` [s since the epoch], default now)."""
    created = time.time() if created is None else float(created)
    return {
        "format": FORMAT,
        "version": VERSION,
        "created": created,
        "created_iso": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(created)),
        "mass": float(cal.mass),
        "com": [float(x) for x in cal.com],
        "force_bias": [float(x) for x in cal.force_bias],
        "torque_bias": [float(x) for x in cal.torque_bias],
        "residual_force": float(cal.residual_force),
        "residual_torque": float(cal.residual_torque),
        "n_poses": int(cal.n_poses),
    }


def check(cal: FTCalibration) -> str | None:
    """Why ``cal`` is not a calibration of a fork on this sensor, or None."""
    values = [cal.mass, cal.residual_force, cal.residual_torque, *cal.com, *cal.force_bias, *cal.torque_bias]
    if not all(math.isfinite(float(v)) for v in values):
        return "a value is NaN or infinite"
    if not 0.0 <= cal.mass <= MAX_MASS:
        return f"mass {cal.mass:.4g} kg is outside [0, {MAX_MASS:g}] kg"
    if float(np.linalg.norm(cal.com)) > MAX_COM:
        return f"centre of mass {float(np.linalg.norm(cal.com)):.3g} m from the sensor (more than {MAX_COM:g} m)"
    if float(np.max(np.abs(cal.force_bias))) > MAX_FORCE_BIAS:
        return f"force bias {np.round(cal.force_bias, 3).tolist()} N exceeds {MAX_FORCE_BIAS:g} N"
    if float(np.max(np.abs(cal.torque_bias))) > MAX_TORQUE_BIAS:
        return f"torque bias {np.round(cal.torque_bias, 4).tolist()} N m exceeds {MAX_TORQUE_BIAS:g} N m"
    if cal.residual_force < 0 or cal.residual_torque < 0:
        return "negative residual"
    if cal.n_poses < 3:
        return f"n_poses {cal.n_poses} (at least 3 poses make a calibration)"
    return None


def from_dict(d) -> tuple[Stored | None, str]:
    """(the stored calibration, "") from a JSON object, or (None, why not)."""
    if not isinstance(d, dict):
        return None, "not a JSON object"
    if d.get("format") != FORMAT:
        return None, f"not an F/T calibration (format {d.get('format')!r}, expected {FORMAT!r})"
    if d.get("version") != VERSION:
        return None, f"format version {d.get('version')!r}, this node reads version {VERSION}"

    def number(key):
        v = d.get(key)
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ValueError(f"{key}: expected a number, got {v!r}")
        return float(v)

    def vector(key):
        v = d.get(key)
        if not isinstance(v, list) or len(v) != 3 or any(isinstance(x, bool) or not isinstance(x, (int, float))
                                                         for x in v):
            raise ValueError(f"{key}: expected 3 numbers, got {v!r}")
        return np.array(v, dtype=float)

    try:
        n = d.get("n_poses")
        if isinstance(n, bool) or not isinstance(n, int):
            raise ValueError(f"n_poses: expected an integer, got {n!r}")
        cal = FTCalibration(number("mass"), vector("com"), vector("force_bias"), vector("torque_bias"),
                            number("residual_force"), number("residual_torque"), n)
        created = number("created")
        if not math.isfinite(created):
            raise ValueError(f"created: expected a time [s since the epoch], got {created!r}")
    except ValueError as exc:
        return None, str(exc)
    reason = check(cal)
    if reason:
        return None, reason
    return Stored(cal, created), ""


def save(path: str, cal: FTCalibration, created: float | None = None) -> None:
    """Write ``cal`` to ``path`` atomically (the folder is created).  ValueError for a calibration
    that :func:`load` would refuse; OSError when the file cannot be written."""
    reason = check(cal)
    if reason:
        raise ValueError(f"calibration: {reason}")
    path = os.path.abspath(os.path.expanduser(path))
    folder = os.path.dirname(path)
    os.makedirs(folder, exist_ok=True)
    text = json.dumps(to_dict(cal, created), indent=2) + "\n"
    fd, tmp = tempfile.mkstemp(prefix="." + os.path.basename(path) + ".", suffix=".tmp", dir=folder)
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def load_stored(path: str) -> tuple[Stored | None, str]:
    """(what ``path`` holds, "") or (None, the reason it is not a usable calibration); never raises."""
    path = os.path.expanduser(path)
    try:
        if not os.path.exists(path):
            return None, f"no calibration file {path}"
        if os.path.getsize(path) > MAX_FILE_SIZE:
            return None, f"{path}: too large for a calibration ({os.path.getsize(path)} bytes)"
        with open(path, encoding="utf-8") as f:
            text = f.read()
    except (OSError, UnicodeDecodeError) as exc:
        return None, f"{path}: unreadable ({exc})"
    try:
        d = json.loads(text, parse_constant=lambda c: float(c))  # NaN / Infinity: refused by check()
    except (ValueError, RecursionError) as exc:
        return None, f"{path}: not valid JSON ({exc})"
    stored, reason = from_dict(d)
    return (stored, "") if stored is not None else (None, f"{path}: {reason}")


def load(path: str) -> tuple[FTCalibration | None, str]:
    """(calibration, "loaded <path>") or (None, the reason it is missing or refused); never raises."""
    stored, reason = load_stored(path)
    if stored is None:
        return None, reason
    try:
        made = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(stored.created))
    except (OverflowError, OSError, ValueError):
        made = "an unknown time"
    return stored.calibration, f"loaded {os.path.expanduser(path)} (made {made})"
