"""bite_transfer_msgs <-> planner library types (no Node here; used by the planner node, the
``--service`` CLI client, the benchmark and the tests).

Requests (srv/PlanBite) become a :class:`PlanProblem` (a :class:`~bite_transfer_planner.scene.Scene`
plus method, weights, seed, timeout, start joints); every bad field raises ValueError whose
message starts with the field's path in the request ("food.mesh: ...",
"mouth.pose.orientation: ...", "start.name: ..."), so the node answers INVALID_REQUEST naming it.

Frames (ARCHITECTURE.md "Frames and units"):

* ``FoodGeometry.mesh`` is given in the message's food frame ("source" frame);
  :func:`~bite_transfer_planner.geometry.foods.food_from_mesh` re-expresses it in the
  library's canonical food frame (centroid, principal axes) and returns ``T_source_food``, so
  p_f = ``T_fork_food = pose_on_fork @ T_source_food``.  Food poses going back out
  (``BitePlan.food_poses``) are again poses of the MESSAGE's food frame:
  ``T_mouth_source = T_mouth_food @ inv(T_source_food)`` — a consumer holding the message's
  mesh can use them as they are.
* ``MouthState.pose`` is the mouth frame in ``header.frame_id``, which must be the robot base
  ("base", "panda_link0" or "" for base); it is ``T_base_mouth``.  The tube depth is the
  planner parameter ``mouth_depth``.
* ``BitePlan.fork_poses`` are fork_tip poses in base; the joint trajectory names
  panda_joint1..7 [rad] with ``time_from_start`` from ``Plan.times`` [s].

Empty parts of a request: a food without mesh vertices or a mouth with width == height == 0
(a default-constructed message) mean "use the latest /food_geometry or /mouth_state"
(``latest_food``/``latest_mouth`` arguments); an empty ``start`` is the planner's home
configuration; ``method == ""`` and ``timeout == 0`` are the node's defaults; all-zero
weights are the PlannerParams (Table II) values.
"""

from __future__ import annotations

import array
import math
import os
import threading
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
from bite_transfer_msgs.msg import BitePlan, CostWeights, FoodGeometry, MouthState
from bite_transfer_msgs.srv import PlanBite
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import Point, Pose, Vector3
from geometry_msgs.msg import Quaternion as _Quaternion
from sensor_msgs.msg import JointState
from shape_msgs.msg import Mesh, MeshTriangle
from std_msgs.msg import ColorRGBA, Header
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from visualization_msgs.msg import Marker, MarkerArray

from bite_transfer_planner.geometry.foods import FoodModel, food_from_mesh
from bite_transfer_planner.geometry.mouth import MouthModel
from bite_transfer_planner.params import PlannerParams
from bite_transfer_planner.planner import (
    INVALID_REQUEST,
    METHODS,
    NO_FEASIBLE_GOALS,
    PLANNING_FAILED,
    SUCCESS,
    TIMEOUT,
    Plan,
    PlanResult,
    Weights,
)
from bite_transfer_planner.scene import Scene
from bite_transfer_planner.transforms import (
    invert_transform,
    make_transform,
    matrix_to_pose,
    pose_to_matrix,
    validate_position,
    validate_quaternion,
)

ARM_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
IGNORED_JOINT_PREFIX = "panda_finger_joint"  # finger joints may be present in a start state
BASE_FRAMES = ("", "base", "panda_link0")
BASE_FRAME = "base"
FORK_FRAME = "fork_tip"

BUSY = "BUSY"
STATUS_CODES = {
    SUCCESS: PlanBite.Response.SUCCESS,
    INVALID_REQUEST: PlanBite.Response.INVALID_REQUEST,
    NO_FEASIBLE_GOALS: PlanBite.Response.NO_FEASIBLE_GOALS,
    PLANNING_FAILED: PlanBite.Response.PLANNING_FAILED,
    TIMEOUT: PlanBite.Response.TIMEOUT,
    BUSY: PlanBite.Response.BUSY,
}
STATUS_NAMES = {code: name for name, code in STATUS_CODES.items()}


def status_name(code: int) -> str:
    """PlanBite status code -> its constant's name ("SUCCESS", ...; "UNKNOWN(n)" otherwise)."""
    return STATUS_NAMES.get(int(code), f"UNKNOWN({int(code)})")


# ----------------------------------------------------------------------------- poses
def pose_msg_to_matrix(pose: Pose, field_name: str) -> np.ndarray:
    """geometry_msgs/Pose -> (4, 4); ValueError naming ``field_name``.position/.orientation for
    NaN/inf or a quaternion whose norm differs from 1 by more than 1e-3."""
    p = validate_position([pose.position.x, pose.position.y, pose.position.z], f"{field_name}.position")
    o = pose.orientation
    q = validate_quaternion([o.x, o.y, o.z, o.w], f"{field_name}.orientation")
    return pose_to_matrix(p, q)


def _pose_msgs_plain(pos: list, quat: list) -> list[Pose]:
    """Pose messages from positions [[x, y, z], ...] and quaternions [[x, y, z, w], ...]."""
    out = []
    for (px, py, pz), (qx, qy, qz, qw) in zip(pos, quat):
        p = Pose()
        a = p.position
        a.x, a.y, a.z = px, py, pz
        o = p.orientation
        o.x, o.y, o.z, o.w = qx, qy, qz, qw
        out.append(p)
    return out


def _traj_points_plain(joints: list, times: list) -> list[JointTrajectoryPoint]:
    """JointTrajectoryPoints from positions [[q1..q7], ...] [rad] and times [s]."""
    out = []
    for q, t in zip(joints, times):
        pt = JointTrajectoryPoint()
        pt.positions = q
        pt.time_from_start = _duration(t)
        out.append(pt)
    return out


# Fast builders for the hot path (a plan and its alternatives: hundreds of poses per answer).
# rosidl's generated __init__ builds default sub-messages that are thrown away and goes
# through the property setters; filling the __slots__ directly is about 10x cheaper.  They are
# used only when they give messages equal to the plain ones (checked once at import) and
# field checking (ROS_PYTHON_CHECK_FIELDS=1) is off.
def _pose_msgs_fast(pos: list, quat: list) -> list[Pose]:
    new_pose, new_point, new_quat = Pose.__new__, Point.__new__, _Quaternion.__new__
    out = []
    for (px, py, pz), (qx, qy, qz, qw) in zip(pos, quat):
        a = new_point(Point)
        a._check_fields = False
        a._x, a._y, a._z = px, py, pz
        o = new_quat(_Quaternion)
        o._check_fields = False
        o._x, o._y, o._z, o._w = qx, qy, qz, qw
        p = new_pose(Pose)
        p._check_fields = False
        p._position, p._orientation = a, o
        out.append(p)
    return out


def _traj_points_fast(joints: list, times: list) -> list[JointTrajectoryPoint]:
    new_point, new_duration = JointTrajectoryPoint.__new__, Duration.__new__
    out = []
    for q, t in zip(joints, times):
        sec = math.floor(t)
        nsec = int(round((t - sec) * 1e9))
        if nsec >= 1_000_000_000:
            sec, nsec = sec + 1, nsec - 1_000_000_000
        d = new_duration(Duration)
        d._check_fields = False
        d._sec, d._nanosec = int(sec), nsec
        pt = new_point(JointTrajectoryPoint)
        pt._check_fields = False
        pt._positions = array.array("d", q)
        pt._velocities = array.array("d")
        pt._accelerations = array.array("d")
        pt._effort = array.array("d")
        pt._time_from_start = d
        out.append(pt)
    return out


def _bite_plan_plain(method: str, food_poses: list, fork_poses: list, points: list, values: tuple,
                     stamp=None) -> BitePlan:
    """BitePlan shell (header and trajectory in base, panda_joint1..7) around built parts;
    ``values``: comfort, efficiency, distance and total cost, sampling, clustering and
    planning time."""
    msg = BitePlan()
    msg.header.frame_id = BASE_FRAME
    if stamp is not None:
        msg.header.stamp = stamp
    msg.method = method
    msg.food_poses, msg.fork_poses = food_poses, fork_poses
    traj = msg.joint_trajectory
    traj.header.frame_id = BASE_FRAME
    traj.joint_names = list(ARM_JOINTS)
    traj.points = points
    (msg.comfort_cost, msg.efficiency_cost, msg.distance_cost, msg.total_cost,
     msg.sampling_time, msg.clustering_time, msg.planning_time) = values
    return msg


def _header_fast(stamp) -> Header:
    t = Time.__new__(Time)
    t._check_fields = False
    t._sec, t._nanosec = (0, 0) if stamp is None else (stamp.sec, stamp.nanosec)
    h = Header.__new__(Header)
    h._check_fields = False
    h._stamp, h._frame_id = t, BASE_FRAME
    return h


def _bite_plan_fast(method: str, food_poses: list, fork_poses: list, points: list, values: tuple,
                    stamp=None) -> BitePlan:
    traj = JointTrajectory.__new__(JointTrajectory)
    traj._check_fields = False
    traj._header = _header_fast(None)
    traj._joint_names, traj._points = list(ARM_JOINTS), points
    msg = BitePlan.__new__(BitePlan)
    msg._check_fields = False
    msg._header, msg._method = _header_fast(stamp), method
    msg._food_poses, msg._fork_poses, msg._joint_trajectory = food_poses, fork_poses, traj
    (msg._comfort_cost, msg._efficiency_cost, msg._distance_cost, msg._total_cost,
     msg._sampling_time, msg._clustering_time, msg._planning_time) = (float(v) for v in values)
    return msg


def _fast_builders_work() -> bool:
    if os.environ.get("ROS_PYTHON_CHECK_FIELDS", "") == "1":
        return False
    try:
        from rclpy.serialization import deserialize_message, serialize_message

        pos, quat = [[0.1, -0.2, 0.3]], [[0.0, 0.6, 0.0, 0.8]]
        q, t = [[0.1 * i for i in range(7)]], [1.25]
        fast_p, plain_p = _pose_msgs_fast(pos, quat)[0], _pose_msgs_plain(pos, quat)[0]
        fast_t, plain_t = _traj_points_fast(q, t)[0], _traj_points_plain(q, t)[0]
        values = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7)
        fast_b = _bite_plan_fast("ce", [fast_p], [fast_p], [fast_t], values, Time(sec=3, nanosec=4))
        plain_b = _bite_plan_plain("ce", [plain_p], [plain_p], [plain_t], values, Time(sec=3, nanosec=4))
        # (compare decoded messages: CDR padding bytes are not initialised, so bytes may differ)
        return (fast_p == plain_p and fast_t == plain_t and fast_b == plain_b
                and deserialize_message(serialize_message(fast_p), Pose) == plain_p
                and deserialize_message(serialize_message(fast_t), JointTrajectoryPoint) == plain_t
                and deserialize_message(serialize_message(fast_b), BitePlan) == plain_b)
    except Exception:  # any change in the generated classes: use the plain builders
        return False


def matrices_to_pose_msgs(t: np.ndarray) -> list[Pose]:
    """(L, 4, 4) or (4, 4) transforms -> list of geometry_msgs/Pose (quaternions x, y, z, w)."""
    t = np.asarray(t, float)
    if t.ndim == 2:
        t = t[None]
    if len(t) == 0:
        return []
    pos, quat = matrix_to_pose(t)
    return _pose_msgs(pos.tolist(), quat.tolist())


def matrix_to_pose_msg(t: np.ndarray) -> Pose:
    """(4, 4) -> geometry_msgs/Pose."""
    return matrices_to_pose_msgs(t)[0]


def pose_msgs_to_matrices(poses) -> np.ndarray:
    """list of geometry_msgs/Pose -> (L, 4, 4) (no validation: for outputs of the planner)."""
    if len(poses) == 0:
        return np.zeros((0, 4, 4))
    pos = np.array([[p.position.x, p.position.y, p.position.z] for p in poses])
    quat = np.array([[p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w] for p in poses])
    return pose_to_matrix(pos, quat)


# ----------------------------------------------------------------------------- food
def food_is_empty(msg: FoodGeometry) -> bool:
    """A request food without mesh vertices means "use the latest /food_geometry"."""
    return len(msg.mesh.vertices) == 0


def mesh_msg_to_arrays(mesh: Mesh, field_name: str = "food.mesh") -> tuple[np.ndarray, np.ndarray]:
    """shape_msgs/Mesh -> vertices (V, 3) float [m], faces (F, 3) int64 (not yet validated)."""
    v = np.array([(p.x, p.y, p.z) for p in mesh.vertices], dtype=float).reshape(-1, 3)
    if len(mesh.triangles):
        f = np.array([t.vertex_indices for t in mesh.triangles], dtype=np.int64).reshape(-1, 3)
    else:
        f = np.zeros((0, 3), dtype=np.int64)
    return v, f


def arrays_to_mesh_msg(vertices: np.ndarray, faces: np.ndarray) -> Mesh:
    """vertices (V, 3) [m], faces (F, 3) -> shape_msgs/Mesh."""
    msg = Mesh()
    msg.vertices = [Point(x=x, y=y, z=z) for x, y, z in np.asarray(vertices, float).tolist()]
    msg.triangles = [MeshTriangle(vertex_indices=np.asarray(tri, dtype=np.uint32))
                     for tri in np.asarray(faces, np.int64)]
    return msg


# Validated, re-framed foods by mesh content: a re-plan for the same food (the usual case: the
# coordinator plans every bite of one item) skips the watertightness and inertia computations.
# FoodModels are never modified after construction, so sharing one between scenes is safe.
FOOD_CACHE_SIZE = 8
_FOOD_CACHE: OrderedDict = OrderedDict()
_FOOD_CACHE_LOCK = threading.Lock()


def food_from_msg(msg: FoodGeometry, prefix: str = "food") -> tuple[FoodModel, np.ndarray]:
    """FoodGeometry -> (FoodModel in the canonical food frame, T_fork_food (4, 4)).

    Raises ValueError naming the field ("food.mesh: mesh is not watertight",
    "food.pose_on_fork.orientation: not a unit quaternion ...").
    """
    v, f = mesh_msg_to_arrays(msg.mesh)
    food_type = msg.food_type or "custom"
    key = (food_type, v.tobytes(), f.tobytes())
    with _FOOD_CACHE_LOCK:
        food = _FOOD_CACHE.get(key)
        if food is not None:
            _FOOD_CACHE.move_to_end(key)
    if food is None:
        try:
            food = food_from_mesh(v, f, food_type)
        except ValueError as exc:
            text = str(exc)
            raise ValueError(f"{prefix}.{text}" if text.startswith("mesh") else f"{prefix}.mesh: {text}") from None
        with _FOOD_CACHE_LOCK:
            _FOOD_CACHE[key] = food
            while len(_FOOD_CACHE) > FOOD_CACHE_SIZE:
                _FOOD_CACHE.popitem(last=False)
    t_fork_src = pose_msg_to_matrix(msg.pose_on_fork, f"{prefix}.pose_on_fork")
    return food, t_fork_src @ food.T_source_food


def food_to_msg(food: FoodModel, T_fork_food: np.ndarray, stamp=None) -> FoodGeometry:
    """FoodModel (mesh in its food frame) and p_f = T_fork_food (4, 4) -> FoodGeometry."""
    msg = FoodGeometry()
    msg.header.frame_id = FORK_FRAME
    if stamp is not None:
        msg.header.stamp = stamp
    msg.food_type = food.food_type
    msg.mesh = arrays_to_mesh_msg(food.vertices, food.faces)
    msg.pose_on_fork = matrix_to_pose_msg(T_fork_food)
    ext = [float(x) for x in food.extents]
    msg.extents = Vector3(x=ext[0], y=ext[1], z=ext[2])
    msg.volume = float(food.volume)
    return msg


# ----------------------------------------------------------------------------- mouth
def mouth_is_empty(msg: MouthState) -> bool:
    """A request mouth with width == height == 0 means "use the latest /mouth_state"."""
    return msg.width == 0.0 and msg.height == 0.0


def message_age(stamp, now_ns: int, received: float, now: float) -> tuple[float, str]:
    """(age [s], what it is measured by) of a received message: by its header ``stamp``
    (builtin_interfaces/Time) against ``now_ns`` [ns] of the same clock when the stamp is set,
    else by ``now - received`` [s, monotonic].  Negative: stamped in the future."""
    if stamp.sec or stamp.nanosec:
        return (int(now_ns) - (int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec))) * 1e-9, "header.stamp"
    return float(now) - float(received), "time since it was received"


def mouth_age_error(stamp, now_ns: int, received: float, now: float, max_age: float) -> str | None:
    """Why the latest /mouth_state is too old (or stamped too far in the future) to plan
    with, or None; ``max_age`` [s], 0 = no limit."""
    if max_age <= 0:
        return None
    age, basis = message_age(stamp, now_ns, received, now)
    if age > max_age:
        return (f"mouth (latest /mouth_state): {age:.2f} s old by its {basis}, more than mouth_max_age "
                f"{max_age:g} s (is the mouth tracker running?)")
    if -age > max_age:
        return (f"mouth (latest /mouth_state): header.stamp {-age:.2f} s in the future, more than "
                f"mouth_max_age {max_age:g} s (clocks out of step?)")
    return None


def mouth_from_msg(msg: MouthState, depth: float, prefix: str = "mouth",
                   require_detected: bool = False) -> tuple[MouthModel, np.ndarray]:
    """MouthState -> (MouthModel(width, height, depth), T_base_mouth (4, 4)).

    ``header.frame_id`` must be the base ("", "base", "panda_link0"): there is no tf here.
    ``require_detected``: reject a message whose ``detected`` is false (used for the latest
    /mouth_state; a mouth given in the request is taken as it is).
    """
    frame = msg.header.frame_id
    if frame not in BASE_FRAMES:
        raise ValueError(f"{prefix}.header.frame_id: '{frame}' is not the robot base; the planner "
                         f"needs the mouth pose in 'base' (no tf lookup)")
    if require_detected and not msg.detected:
        raise ValueError(f"{prefix}.detected: false (no mouth visible)")
    t = pose_msg_to_matrix(msg.pose, f"{prefix}.pose")
    try:
        mouth = MouthModel(msg.width, msg.height, depth)
    except ValueError as exc:
        text = str(exc)
        raise ValueError(f"{prefix}.{text[len('mouth.'):]}" if text.startswith("mouth.") else text) from None
    return mouth, t


def mouth_to_msg(mouth: MouthModel, T_base_mouth: np.ndarray, stamp=None) -> MouthState:
    """MouthModel and T_base_mouth (4, 4) -> an open, detected MouthState in base."""
    msg = MouthState()
    msg.header.frame_id = BASE_FRAME
    if stamp is not None:
        msg.header.stamp = stamp
    msg.detected = True
    msg.pose = matrix_to_pose_msg(T_base_mouth)
    msg.width = float(mouth.width)
    msg.height = float(mouth.height)
    msg.is_open = True
    msg.confidence = 1.0
    return msg


# ----------------------------------------------------------------------------- joints, weights
def start_from_msg(msg: JointState) -> np.ndarray | None:
    """JointState -> q (7,) [rad] in panda_joint1..7 order, or None when empty (home).

    Must name every panda_joint1..7 exactly once, in any order; finger joints
    (panda_finger_joint*) may be present and are ignored; one finite position per name.
    """
    names = list(msg.name)
    pos = list(msg.position)
    if not names and not pos:
        return None
    if len(pos) != len(names):
        raise ValueError(f"start.position: {len(pos)} values for {len(names)} names in start.name")
    seen = {}
    for name, value in zip(names, pos):
        if name in seen:
            raise ValueError(f"start.name: joint '{name}' appears twice")
        seen[name] = value
    unexpected = [n for n in names if n not in ARM_JOINTS and not n.startswith(IGNORED_JOINT_PREFIX)]
    if unexpected:
        raise ValueError(f"start.name: unexpected joint '{unexpected[0]}' (expected panda_joint1..7, "
                         "optionally finger joints)")
    missing = [n for n in ARM_JOINTS if n not in seen]
    if missing:
        raise ValueError(f"start.name: missing {', '.join(missing)} (need panda_joint1..7)")
    q = np.array([seen[n] for n in ARM_JOINTS], dtype=float)
    bad = [n for n, v in zip(ARM_JOINTS, q) if not math.isfinite(v)]
    if bad:
        raise ValueError(f"start.position: {bad[0]} is not finite")
    return q


def start_to_msg(q: np.ndarray | None) -> JointState:
    """q (7,) [rad] (or None: empty = home) -> JointState."""
    msg = JointState()
    if q is not None:
        msg.name = list(ARM_JOINTS)
        msg.position = [float(v) for v in np.asarray(q, float).reshape(7)]
    return msg


def weights_from_msg(msg: CostWeights) -> Weights:
    """CostWeights -> Weights.  All zero = the PlannerParams values (Weights()); otherwise all
    three are taken as given (zero is then a legitimate weight).  Non-negative, finite."""
    vals = {"beta_e": msg.beta_e, "beta_c": msg.beta_c, "gamma_c": msg.gamma_c}
    for name, v in vals.items():
        if not math.isfinite(v) or v < 0:
            raise ValueError(f"weights.{name}: must be finite and non-negative, got {v!r}")
    if all(v == 0.0 for v in vals.values()):
        return Weights()
    return Weights(**{k: float(v) for k, v in vals.items()})


def weights_to_msg(weights: Weights | None, params: PlannerParams | None = None) -> CostWeights:
    """Weights -> CostWeights (None fields: ``params``' values, or all zero = defaults)."""
    if weights is None or all(getattr(weights, k) is None for k in ("beta_e", "beta_c", "gamma_c")):
        return CostWeights()
    params = params or PlannerParams()
    return CostWeights(**{k: float(getattr(params, k) if getattr(weights, k) is None else getattr(weights, k))
                          for k in ("beta_e", "beta_c", "gamma_c")})


# ----------------------------------------------------------------------------- request
@dataclass
class PlanProblem:
    """Everything BitePlanner.plan needs, from one PlanBite request.

    scene: Scene (food in its canonical frame, p_f, mouth, T_base_mouth, params);
    T_source_food (4, 4): the request food message's frame -> the canonical food frame
    (for expressing the output food poses in the message's frame); start_q (7,) or None;
    timeout [s] > 0 (the total budget) or None (the planner's budgets); food_source and
    mouth_source: "request" or the topic the part came from.
    """

    scene: Scene
    method: str
    weights: Weights
    seed: int
    timeout: float | None
    start_q: np.ndarray | None
    T_source_food: np.ndarray
    food_source: str = "request"
    mouth_source: str = "request"


@dataclass
class LatestFood:
    """A converted /food_geometry message (or the reason it could not be converted)."""

    food: FoodModel | None
    T_fork_food: np.ndarray | None
    error: str = ""

    @classmethod
    def from_msg(cls, msg: FoodGeometry) -> LatestFood:
        try:
            food, t = food_from_msg(msg)
        except ValueError as exc:
            return cls(None, None, str(exc))
        return cls(food, t)


def request_to_problem(req: PlanBite.Request, params: PlannerParams, default_method: str = "ce",
                       default_timeout: float = 0.0, latest_food: LatestFood | None = None,
                       latest_mouth: MouthState | None = None) -> PlanProblem:
    """Validate and convert a PlanBite request; ValueError naming the field when it is bad."""
    method = req.method or default_method
    if method not in METHODS:
        raise ValueError(f"method: unknown '{req.method}', expected one of {', '.join(METHODS)}")
    timeout = float(req.timeout)
    if not math.isfinite(timeout) or timeout < 0:
        raise ValueError(f"timeout: must be a finite number of seconds >= 0 (0 = default), got {timeout!r}")
    timeout = timeout or float(default_timeout) or None
    weights = weights_from_msg(req.weights)
    start_q = start_from_msg(req.start)

    food_empty, mouth_empty = food_is_empty(req.food), mouth_is_empty(req.mouth)
    missing = []
    if food_empty and latest_food is None:
        missing.append("food: the request has no mesh and no /food_geometry has been received")
    if mouth_empty and latest_mouth is None:
        missing.append("mouth: the request has width = height = 0 and no /mouth_state has been received")
    if missing:
        raise ValueError("; ".join(missing))
    if food_empty:
        if latest_food.food is None:
            raise ValueError(f"food (latest /food_geometry): {latest_food.error}")
        food, t_fork_food = latest_food.food, latest_food.T_fork_food
    else:
        food, t_fork_food = food_from_msg(req.food)
    if mouth_empty:
        try:
            mouth, t_base_mouth = mouth_from_msg(latest_mouth, params.mouth_depth, require_detected=True)
        except ValueError as exc:
            raise ValueError(f"mouth (latest /mouth_state): {exc}") from None
    else:
        mouth, t_base_mouth = mouth_from_msg(req.mouth, params.mouth_depth)
    scene = Scene(food, t_fork_food, mouth, t_base_mouth, params)
    return PlanProblem(scene, method, weights, int(req.seed), timeout, start_q, food.T_source_food.copy(),
                       "/food_geometry" if food_empty else "request",
                       "/mouth_state" if mouth_empty else "request")


def request_from_scene(scene: Scene, method: str = "", seed: int = 0, timeout: float = 0.0,
                       weights: Weights | None = None, start_q: np.ndarray | None = None) -> PlanBite.Request:
    """A PlanBite request for ``scene`` (its food mesh, p_f, mouth and mouth pose)."""
    req = PlanBite.Request()
    req.food = food_to_msg(scene.food, scene.T_fork_food)
    req.mouth = mouth_to_msg(scene.mouth, scene.T_base_mouth)
    req.start = start_to_msg(start_q)
    req.method = method
    req.weights = weights_to_msg(weights, scene.params)
    req.seed = int(seed)
    req.timeout = float(timeout)
    return req


# ----------------------------------------------------------------------------- plans
def _duration(t: float) -> Duration:
    sec = math.floor(t)
    nsec = int(round((t - sec) * 1e9))
    if nsec >= 1_000_000_000:
        sec, nsec = sec + 1, nsec - 1_000_000_000
    return Duration(sec=int(sec), nanosec=nsec)


FAST_MESSAGES = _fast_builders_work()
_pose_msgs = _pose_msgs_fast if FAST_MESSAGES else _pose_msgs_plain
_traj_points = _traj_points_fast if FAST_MESSAGES else _traj_points_plain
_bite_plan = _bite_plan_fast if FAST_MESSAGES else _bite_plan_plain


def timing_fields(timings: dict) -> tuple[float, float, float]:
    """(sampling, clustering, planning) [s] for BitePlan: planning is everything after the
    clustering (exact check of the medoids, goal costs, h-BiRRT, smoothing), so the three add
    up to the pipeline's total when ``timings`` has one."""
    sampling = float(timings.get("sampling", 0.0))
    clustering = float(timings.get("clustering", 0.0))
    if "total" in timings:
        planning = max(0.0, float(timings["total"]) - sampling - clustering)
    else:
        planning = float(timings.get("checking", 0.0)) + float(timings.get("planning", 0.0))
    return sampling, clustering, planning


def plans_to_msgs(plans: list[Plan], timings: dict | None = None, T_source_food: np.ndarray | None = None,
                  stamp=None) -> list[BitePlan]:
    """Plans -> BitePlans (one batched pose conversion for all of them).  ``T_source_food``
    (4, 4): food poses are reported for the frame the request's mesh was given in (see the
    module docstring); identity when None."""
    if not plans:
        return []
    t_food_src = None if T_source_food is None else invert_transform(np.asarray(T_source_food, float))
    mats, counts = [], []
    for plan in plans:
        food = np.asarray(plan.food_poses, float).reshape(-1, 4, 4)
        mats += [food if t_food_src is None else food @ t_food_src,
                 np.asarray(plan.fork_poses, float).reshape(-1, 4, 4)]
        counts += [len(mats[-2]), len(mats[-1])]
    pos, quat = matrix_to_pose(np.concatenate(mats))
    poses = _pose_msgs(pos.tolist(), quat.tolist())
    bounds = np.concatenate([[0], np.cumsum(counts)]).tolist()
    times_fields = timing_fields(timings or {})
    out = []
    for i, plan in enumerate(plans):
        joints = np.asarray(plan.joints, float).reshape(-1, 7)
        times = np.asarray(plan.times, float).reshape(-1)
        values = (float(plan.comfort_cost), float(plan.efficiency_cost), float(plan.distance_cost),
                  float(plan.total_cost), *times_fields)
        out.append(_bite_plan(plan.method, poses[bounds[2 * i]:bounds[2 * i + 1]],
                              poses[bounds[2 * i + 1]:bounds[2 * i + 2]],
                              _traj_points(joints.tolist(), times.tolist()), values, stamp))
    return out


def plan_to_msg(plan: Plan, timings: dict | None = None, T_source_food: np.ndarray | None = None,
                stamp=None) -> BitePlan:
    """Plan -> BitePlan (see :func:`plans_to_msgs`)."""
    return plans_to_msgs([plan], timings, T_source_food, stamp)[0]


def plan_from_msg(msg: BitePlan) -> Plan:
    """BitePlan -> Plan (path_cost is not carried by the message: set to nan)."""
    idx = {n: i for i, n in enumerate(msg.joint_trajectory.joint_names)}
    pts = msg.joint_trajectory.points
    if pts and all(n in idx for n in ARM_JOINTS):
        order = [idx[n] for n in ARM_JOINTS]
        joints = np.array([[p.positions[i] for i in order] for p in pts], dtype=float)
    else:
        joints = np.zeros((0, 7))
    times = np.array([p.time_from_start.sec + p.time_from_start.nanosec * 1e-9 for p in pts], dtype=float)
    return Plan(method=msg.method, food_poses=pose_msgs_to_matrices(msg.food_poses),
                fork_poses=pose_msgs_to_matrices(msg.fork_poses), joints=joints, times=times,
                comfort_cost=msg.comfort_cost, efficiency_cost=msg.efficiency_cost,
                distance_cost=msg.distance_cost, path_cost=math.nan, total_cost=msg.total_cost)


def result_to_response(result: PlanResult, T_source_food: np.ndarray | None = None, stamp=None,
                       response: PlanBite.Response | None = None) -> PlanBite.Response:
    """PlanResult -> PlanBite.Response (plan and alternatives on SUCCESS)."""
    resp = response if response is not None else PlanBite.Response()
    resp.status = STATUS_CODES.get(result.status, PlanBite.Response.PLANNING_FAILED)
    resp.message = result.message if result.status in STATUS_CODES else \
        f"{result.status}: {result.message}"
    plans = ([result.plan] if result.plan is not None else []) + list(result.alternatives)
    msgs = plans_to_msgs(plans, result.timings, T_source_food, stamp)
    if result.plan is not None:
        resp.plan, resp.alternatives = msgs[0], msgs[1:]
    else:
        resp.plan = BitePlan()
        resp.plan.sampling_time, resp.plan.clustering_time, resp.plan.planning_time = \
            timing_fields(result.timings)
        resp.alternatives = msgs
    return resp


def response_to_result(resp: PlanBite.Response) -> PlanResult:
    """PlanBite.Response -> PlanResult (for the CLI client and the tests)."""
    name = status_name(resp.status)
    ok = resp.status == PlanBite.Response.SUCCESS
    p = resp.plan
    timings = {"sampling": p.sampling_time, "clustering": p.clustering_time, "planning": p.planning_time,
               "total": p.sampling_time + p.clustering_time + p.planning_time}
    return PlanResult(name, resp.message, plan_from_msg(p) if ok else None,
                      [plan_from_msg(a) for a in resp.alternatives], timings)


# ----------------------------------------------------------------------------- markers
_GREEN = ColorRGBA(r=0.1, g=0.8, b=0.2, a=1.0)
_RED = ColorRGBA(r=0.9, g=0.15, b=0.1, a=1.0)


def _marker(ns: str, mid: int, kind: int, stamp, frame: str = BASE_FRAME) -> Marker:
    m = Marker()
    m.header.frame_id = frame
    if stamp is not None:
        m.header.stamp = stamp
    m.ns = ns
    m.id = mid
    m.type = kind
    m.action = Marker.ADD
    m.pose.orientation.w = 1.0
    return m


def _points(xyz: np.ndarray) -> list[Point]:
    return [Point(x=x, y=y, z=z) for x, y, z in np.asarray(xyz, float).reshape(-1, 3).tolist()]


def plan_markers(scene: Scene, result: PlanResult, stamp=None) -> MarkerArray:
    """RViz markers in ``base`` for a planning result.

    ns ``food_path`` (LINE_STRIP, green): the food centre along the chosen plan;
    ``fork_path`` (LINE_STRIP, blue): the fork tip along it; ``alternatives`` (LINE_STRIP,
    grey): the food centre along the other reached goals' paths; ``goal_medoids``
    (SPHERE_LIST): the k-medoids goals' food centres, green = passed the exact check, red =
    rejected; ``food_at_goal`` (TRIANGLE_LIST, orange): the food mesh at the plan's final pose;
    ``mouth`` (CYLINDER, translucent): the elliptical tube (width x height x depth) behind the
    face plane; ``mouth_opening`` (LINE_STRIP): the ellipse on the face plane; ``mouth_axis``
    (ARROW): mouth +z, the approach direction out of the mouth.  The first marker is a
    DELETEALL so that markers of an earlier plan disappear.
    """
    t_bm = np.asarray(scene.T_base_mouth, float)
    out = MarkerArray()
    clear = Marker()
    clear.action = Marker.DELETEALL
    clear.header.frame_id = BASE_FRAME
    out.markers.append(clear)

    def to_base(p_mouth):
        p = np.asarray(p_mouth, float).reshape(-1, 3)
        return p @ t_bm[:3, :3].T + t_bm[:3, 3]

    plan = result.plan
    if plan is not None and len(plan.food_poses):
        m = _marker("food_path", 0, Marker.LINE_STRIP, stamp)
        m.scale.x = 0.003
        m.color = _GREEN
        m.points = _points(to_base(np.asarray(plan.food_poses)[:, :3, 3]))
        out.markers.append(m)
        m = _marker("fork_path", 0, Marker.LINE_STRIP, stamp)
        m.scale.x = 0.002
        m.color = ColorRGBA(r=0.2, g=0.4, b=1.0, a=0.9)
        m.points = _points(np.asarray(plan.fork_poses)[:, :3, 3])
        out.markers.append(m)
        m = _marker("food_at_goal", 0, Marker.TRIANGLE_LIST, stamp)
        m.pose = matrix_to_pose_msg(t_bm @ np.asarray(plan.food_poses)[-1])
        m.scale.x = m.scale.y = m.scale.z = 1.0
        m.color = ColorRGBA(r=1.0, g=0.55, b=0.1, a=0.9)
        m.points = _points(scene.food.vertices[scene.food.faces].reshape(-1, 3))
        out.markers.append(m)
    for i, alt in enumerate(result.alternatives):
        if not len(alt.food_poses):
            continue
        m = _marker("alternatives", i, Marker.LINE_STRIP, stamp)
        m.scale.x = 0.0015
        m.color = ColorRGBA(r=0.6, g=0.6, b=0.6, a=0.6)
        m.points = _points(to_base(np.asarray(alt.food_poses)[:, :3, 3]))
        out.markers.append(m)
    goalset = result.goalset
    medoids = np.asarray(getattr(goalset, "medoids", np.zeros((0, 4, 4))), float) if goalset is not None \
        else np.zeros((0, 4, 4))
    if len(medoids):
        checks = list(getattr(goalset, "checks", []) or [])
        m = _marker("goal_medoids", 0, Marker.SPHERE_LIST, stamp)
        m.scale.x = m.scale.y = m.scale.z = 0.005
        m.color = _GREEN
        m.points = _points(to_base(medoids[:, :3, 3]))
        m.colors = [(_GREEN if (k >= len(checks) or getattr(checks[k], "ok", True)) else _RED)
                    for k in range(len(medoids))]
        out.markers.append(m)
    mouth = scene.mouth
    m = _marker("mouth", 0, Marker.CYLINDER, stamp)
    m.pose = matrix_to_pose_msg(t_bm @ make_transform(np.eye(3), [0.0, 0.0, -mouth.depth / 2.0]))
    m.scale.x, m.scale.y, m.scale.z = float(mouth.width), float(mouth.height), float(mouth.depth)
    m.color = ColorRGBA(r=0.95, g=0.5, b=0.55, a=0.35)
    out.markers.append(m)
    ang = np.linspace(0.0, 2.0 * math.pi, 49)
    ring = np.column_stack([mouth.width / 2 * np.cos(ang), mouth.height / 2 * np.sin(ang), np.zeros_like(ang)])
    m = _marker("mouth_opening", 0, Marker.LINE_STRIP, stamp)
    m.scale.x = 0.0015
    m.color = ColorRGBA(r=0.8, g=0.1, b=0.3, a=1.0)
    m.points = _points(to_base(ring))
    out.markers.append(m)
    m = _marker("mouth_axis", 0, Marker.ARROW, stamp)
    m.points = _points(to_base(np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.05]])))
    m.scale.x, m.scale.y, m.scale.z = 0.003, 0.006, 0.01
    m.color = ColorRGBA(r=0.8, g=0.1, b=0.3, a=1.0)
    out.markers.append(m)
    return out
