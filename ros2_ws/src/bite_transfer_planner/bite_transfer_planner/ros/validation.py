"""Validation of every field of a PlanBite request, with its physical bound.

One module, so that an absurd request is refused up front with INVALID_REQUEST and a message
naming the field (``food.mesh.triangles: ...``), never failing deep inside PyBullet or fcl.
Each check raises ValueError whose message starts with the field's path in the request.
The bounds are those of a bite-sized food held on a fork in front of a person's mouth:

=========================  ==========================================================
field                      bound
=========================  ==========================================================
food.mesh.triangles        4 .. MAX_MESH_FACES faces ("food.mesh.faces" in messages)
food.mesh.vertices         4 .. MAX_MESH_VERTICES, finite; bounding box MIN..MAX_FOOD_EXTENT
food.pose_on_fork          finite, unit quaternion, within MAX_FOOD_OFFSET of the tines
mouth.width, mouth.height  MOUTH_WIDTH_RANGE, MOUTH_HEIGHT_RANGE (open mouth, m)
mouth.pose                 finite, unit quaternion, within MAX_MOUTH_DISTANCE of the base
weights.*                  finite, 0 .. MAX_WEIGHT (all zero = Table II)
timeout                    finite, 0 .. MAX_TIMEOUT s (0 = default)
method                     one of pipeline.METHODS ("" = default)
start                      panda_joint1..7 once each, finite (limits: pipeline)
=========================  ==========================================================
"""

from __future__ import annotations

import math

import numpy as np
from bite_transfer_core.frames import ARM_JOINT_NAMES, FINGER_JOINT_PREFIX
from bite_transfer_core.transforms import validate_position, validate_quaternion

from bite_transfer_planner.pipeline import METHODS

MAX_MESH_FACES = 20_000          # a food mesh beyond this is a scan to decimate, not a bite
MAX_MESH_VERTICES = 20_000
MIN_FOOD_EXTENT = 0.002          # [m] smallest bounding-box side of a food item
MAX_FOOD_EXTENT = 0.15           # [m] largest bounding-box side (a bite-sized piece on a fork)
MAX_FOOD_OFFSET = 0.20           # [m] food centre from the fork tip (the fork is 0.235 m long)
MOUTH_WIDTH_RANGE = (0.01, 0.12)   # [m] open-mouth ellipse width d_m (adults: about 0.045-0.065)
MOUTH_HEIGHT_RANGE = (0.005, 0.10)  # [m] open-mouth ellipse height d_m (adults: about 0.035-0.055)
MAX_MOUTH_DISTANCE = 1.5         # [m] mouth from the robot base (the Panda reaches 0.855 m)
MAX_WEIGHT = 1000.0              # largest cost weight (Table II uses 1 and 10)
MAX_TIMEOUT = 300.0              # [s] largest planning budget


def check_method(method: str, default: str) -> str:
    """The method to plan with ("" = ``default``)."""
    method = method or default
    if method not in METHODS:
        raise ValueError(f"method: unknown '{method}', expected one of {', '.join(METHODS)}")
    return method


def check_timeout(timeout: float) -> float:
    """timeout [s], 0 = the default."""
    timeout = float(timeout)
    if not math.isfinite(timeout) or timeout < 0 or timeout > MAX_TIMEOUT:
        raise ValueError(f"timeout: must be a finite number of seconds in [0, {MAX_TIMEOUT:g}] (0 = default), "
                         f"got {timeout!r}")
    return timeout


def check_weights(values: dict) -> dict:
    """{name: value} of beta_e, beta_c, gamma_c: finite and in [0, MAX_WEIGHT]."""
    for name, v in values.items():
        if not math.isfinite(v) or v < 0 or v > MAX_WEIGHT:
            raise ValueError(f"weights.{name}: must be finite and in [0, {MAX_WEIGHT:g}], got {v!r}")
    return values


def check_pose(position, quaternion, field: str, max_distance: float) -> tuple[np.ndarray, np.ndarray]:
    """A pose's position [m] (finite, |p| <= max_distance) and unit quaternion (x, y, z, w)."""
    p = validate_position(position, f"{field}.position")
    q = validate_quaternion(quaternion, f"{field}.orientation")
    dist = float(np.linalg.norm(p))
    if dist > max_distance:
        raise ValueError(f"{field}.position: {dist:.3f} m from the origin of its frame, more than "
                         f"{max_distance:g} m")
    return p, q


def check_mesh_size(vertices: np.ndarray, faces: np.ndarray, field: str = "food.mesh") -> None:
    """Counts and bounding box of a food mesh [m]; NaNs, indices and watertightness are checked
    when the food model is built (geometry.foods.validate_mesh)."""
    nv, nf = len(vertices), len(faces)
    if nv == 0 or nf == 0:
        raise ValueError(f"{field}: empty mesh ({nv} vertices, {nf} faces)")
    if nv < 4 or nv > MAX_MESH_VERTICES:
        raise ValueError(f"{field}.vertices: {nv} vertices, expected 4 .. {MAX_MESH_VERTICES}")
    if nf < 4 or nf > MAX_MESH_FACES:
        raise ValueError(f"{field}.faces: {nf} faces, expected 4 .. {MAX_MESH_FACES}")
    if not np.all(np.isfinite(vertices)):
        return
    ext = vertices.max(axis=0) - vertices.min(axis=0)
    if ext.max() > MAX_FOOD_EXTENT:
        raise ValueError(f"{field}.vertices: bounding box {np.round(ext, 4).tolist()} m, a side exceeds "
                         f"{MAX_FOOD_EXTENT:g} m (units must be metres)")
    if ext.min() < MIN_FOOD_EXTENT:
        raise ValueError(f"{field}.vertices: bounding box {np.round(ext, 4).tolist()} m, a side is below "
                         f"{MIN_FOOD_EXTENT:g} m")


def check_mouth_size(width: float, height: float, field: str = "mouth") -> None:
    """Open-mouth ellipse axes d_m [m]."""
    for name, v, (lo, hi) in (("width", width, MOUTH_WIDTH_RANGE), ("height", height, MOUTH_HEIGHT_RANGE)):
        if not math.isfinite(v) or not lo <= v <= hi:
            raise ValueError(f"{field}.{name}: {v!r} m is outside [{lo:g}, {hi:g}] m")


def check_start(names: list[str], positions: list[float]) -> np.ndarray | None:
    """JointState name/position -> q (7,) [rad] in panda_joint1..7 order, or None when empty.

    Must name every panda_joint1..7 exactly once, in any order; finger joints
    (panda_finger_joint*) may be present and are ignored; one finite position per name.
    """
    if not names and not positions:
        return None
    if len(positions) != len(names):
        raise ValueError(f"start.position: {len(positions)} values for {len(names)} names in start.name")
    seen = {}
    for name, value in zip(names, positions):
        if name in seen:
            raise ValueError(f"start.name: joint '{name}' appears twice")
        seen[name] = value
    unexpected = [n for n in names if n not in ARM_JOINT_NAMES and not n.startswith(FINGER_JOINT_PREFIX)]
    if unexpected:
        raise ValueError(f"start.name: unexpected joint '{unexpected[0]}' (expected panda_joint1..7, "
                         "optionally finger joints)")
    missing = [n for n in ARM_JOINT_NAMES if n not in seen]
    if missing:
        raise ValueError(f"start.name: missing {', '.join(missing)} (need panda_joint1..7)")
    q = np.array([seen[n] for n in ARM_JOINT_NAMES], dtype=float)
    bad = [n for n, v in zip(ARM_JOINT_NAMES, q) if not math.isfinite(v)]
    if bad:
        raise ValueError(f"start.position: {bad[0]} is not finite")
    return q
