"""bite_transfer_msgs <-> planner library types (no Node here; used by the planner node, the
``--service`` CLI client, the benchmark and the tests).

Every bad field raises ValueError whose message starts with the field's path in the request
("food.mesh: ...", "mouth.pose.orientation: ...", "start.name: ..."); the checks and their
physical bounds live in ``validation.py``.  Requests become a planning problem in
``request.py``; RViz markers are in ``markers.py``.

Frames (ARCHITECTURE.md "Frames and units"):

* ``FoodGeometry.mesh`` is given in the message's food frame ("source" frame);
  :func:`~bite_transfer_core.geometry.foods.food_from_mesh` re-expresses it in the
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
"""

from __future__ import annotations

import math
import threading
from collections import OrderedDict

import numpy as np
from bite_transfer_core.frames import ARM_JOINT_NAMES, BASE_FRAMES
from bite_transfer_core.geometry.foods import FoodModel, food_from_mesh
from bite_transfer_core.geometry.mouth import MouthModel
from bite_transfer_core.ros import messages
from bite_transfer_core.ros.time import to_seconds
from bite_transfer_core.transforms import invert_transform, matrix_to_pose, pose_to_matrix
from bite_transfer_msgs.msg import BitePlan, CostWeights, FoodGeometry, MouthState
from bite_transfer_msgs.srv import PlanBite
from geometry_msgs.msg import Pose
from sensor_msgs.msg import JointState
from shape_msgs.msg import Mesh

from bite_transfer_planner.costs.model import WEIGHT_NAMES, Weights
from bite_transfer_planner.params import PlannerParams
from bite_transfer_planner.pipeline import Plan, PlanResult, Status
from bite_transfer_planner.ros import builders, validation

MAX_FOOD_OFFSET = validation.MAX_FOOD_OFFSET
MAX_MOUTH_DISTANCE = validation.MAX_MOUTH_DISTANCE


def status_name(code: int) -> str:
    """PlanBite status code -> its constant's name ("SUCCESS", ...; "UNKNOWN(n)" otherwise)."""
    try:
        return Status(int(code)).name
    except ValueError:
        return f"UNKNOWN({int(code)})"


# ----------------------------------------------------------------------------- poses
def pose_msg_to_matrix(pose: Pose, field_name: str, max_distance: float = math.inf) -> np.ndarray:
    """geometry_msgs/Pose -> (4, 4); ValueError naming ``field_name``.position/.orientation for
    NaN/inf, a position farther than ``max_distance`` [m] or a quaternion whose norm differs from
    1 by more than 1e-3."""
    o = pose.orientation
    p, q = validation.check_pose([pose.position.x, pose.position.y, pose.position.z], [o.x, o.y, o.z, o.w],
                                 field_name, max_distance)
    return pose_to_matrix(p, q)


def matrices_to_pose_msgs(t: np.ndarray) -> list[Pose]:
    """(L, 4, 4) or (4, 4) transforms -> list of geometry_msgs/Pose (quaternions x, y, z, w)."""
    t = np.asarray(t, float)
    if t.ndim == 2:
        t = t[None]
    if len(t) == 0:
        return []
    pos, quat = matrix_to_pose(t)
    return builders.pose_msgs(pos.tolist(), quat.tolist())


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
    return messages.mesh_msg(vertices, faces)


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
    validation.check_mesh_size(v, f, f"{prefix}.mesh")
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
    t_fork_src = pose_msg_to_matrix(msg.pose_on_fork, f"{prefix}.pose_on_fork", MAX_FOOD_OFFSET)
    return food, t_fork_src @ food.T_source_food


def food_to_msg(food: FoodModel, T_fork_food: np.ndarray, stamp=None) -> FoodGeometry:
    """FoodModel (mesh in its food frame) and p_f = T_fork_food (4, 4) -> FoodGeometry."""
    return messages.fill_food_geometry(FoodGeometry(), food, T_fork_food, stamp)


# ----------------------------------------------------------------------------- mouth
def mouth_is_empty(msg: MouthState) -> bool:
    """A request mouth with width == height == 0 means "use the latest /mouth_state"."""
    return msg.width == 0.0 and msg.height == 0.0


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
    t = pose_msg_to_matrix(msg.pose, f"{prefix}.pose", MAX_MOUTH_DISTANCE)
    validation.check_mouth_size(msg.width, msg.height, prefix)
    try:
        mouth = MouthModel(msg.width, msg.height, depth)
    except ValueError as exc:
        text = str(exc)
        raise ValueError(f"{prefix}.{text[len('mouth.'):]}" if text.startswith("mouth.") else text) from None
    return mouth, t


def mouth_to_msg(mouth: MouthModel, T_base_mouth: np.ndarray, stamp=None) -> MouthState:
    """MouthModel and T_base_mouth (4, 4) -> an open, detected MouthState in base."""
    return messages.fill_mouth_state(MouthState(), mouth, T_base_mouth, stamp)


# ----------------------------------------------------------------------------- joints, weights
def start_from_msg(msg: JointState) -> np.ndarray | None:
    """JointState -> q (7,) [rad] in panda_joint1..7 order, or None when empty (home);
    see :func:`validation.check_start`."""
    return validation.check_start(list(msg.name), list(msg.position))


def start_to_msg(q: np.ndarray | None) -> JointState:
    """q (7,) [rad] (or None: empty = home) -> JointState."""
    msg = JointState()
    if q is not None:
        msg.name = list(ARM_JOINT_NAMES)
        msg.position = [float(v) for v in np.asarray(q, float).reshape(7)]
    return msg


def weights_from_msg(msg: CostWeights) -> Weights:
    """CostWeights -> Weights.  All zero = the PlannerParams values (Weights()); otherwise all
    three are taken as given (zero is then a legitimate weight).  Non-negative, finite."""
    vals = validation.check_weights({name: getattr(msg, name) for name in WEIGHT_NAMES})
    weights = Weights(**{k: float(v) for k, v in vals.items()})
    return Weights() if weights.is_default() else weights


def weights_to_msg(weights: Weights | None, params: PlannerParams | None = None) -> CostWeights:
    """Weights -> CostWeights (None fields: ``params``' values, or all zero = defaults)."""
    if weights is None or all(getattr(weights, k) is None for k in WEIGHT_NAMES):
        return CostWeights()
    params = params or PlannerParams()
    return CostWeights(**{k: float(getattr(params, k) if getattr(weights, k) is None else getattr(weights, k))
                          for k in WEIGHT_NAMES})


# ----------------------------------------------------------------------------- plans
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
    poses = builders.pose_msgs(pos.tolist(), quat.tolist())
    bounds = np.concatenate([[0], np.cumsum(counts)]).tolist()
    times_fields = timing_fields(timings or {})
    out = []
    for i, plan in enumerate(plans):
        joints = np.asarray(plan.joints, float).reshape(-1, 7)
        times = np.asarray(plan.times, float).reshape(-1)
        values = (float(plan.comfort_cost), float(plan.efficiency_cost), float(plan.distance_cost),
                  float(plan.total_cost), *times_fields)
        out.append(builders.bite_plan(plan.method, poses[bounds[2 * i]:bounds[2 * i + 1]],
                              poses[bounds[2 * i + 1]:bounds[2 * i + 2]],
                              builders.traj_points(joints.tolist(), times.tolist()), values, stamp))
    return out


def plan_to_msg(plan: Plan, timings: dict | None = None, T_source_food: np.ndarray | None = None,
                stamp=None) -> BitePlan:
    """Plan -> BitePlan (see :func:`plans_to_msgs`)."""
    return plans_to_msgs([plan], timings, T_source_food, stamp)[0]


def plan_from_msg(msg: BitePlan) -> Plan:
    """BitePlan -> Plan (path_cost is not carried by the message: set to nan)."""
    idx = {n: i for i, n in enumerate(msg.joint_trajectory.joint_names)}
    pts = msg.joint_trajectory.points
    if pts and all(n in idx for n in ARM_JOINT_NAMES):
        order = [idx[n] for n in ARM_JOINT_NAMES]
        joints = np.array([[p.positions[i] for i in order] for p in pts], dtype=float)
    else:
        joints = np.zeros((0, 7))
    times = np.array([to_seconds(p.time_from_start) for p in pts], dtype=float)
    return Plan(method=msg.method, food_poses=pose_msgs_to_matrices(msg.food_poses),
                fork_poses=pose_msgs_to_matrices(msg.fork_poses), joints=joints, times=times,
                comfort_cost=msg.comfort_cost, efficiency_cost=msg.efficiency_cost,
                distance_cost=msg.distance_cost, path_cost=math.nan, total_cost=msg.total_cost)


def result_to_response(result: PlanResult, T_source_food: np.ndarray | None = None, stamp=None,
                       response: PlanBite.Response | None = None) -> PlanBite.Response:
    """PlanResult -> PlanBite.Response (plan and alternatives on SUCCESS)."""
    resp = response if response is not None else PlanBite.Response()
    resp.status = int(Status(result.status))
    resp.message = result.message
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
    try:
        status = Status(int(resp.status))
    except ValueError:
        status = Status.PLANNING_FAILED
    ok = status is Status.SUCCESS
    p = resp.plan
    timings = {"sampling": p.sampling_time, "clustering": p.clustering_time, "planning": p.planning_time,
               "total": p.sampling_time + p.clustering_time + p.planning_time}
    return PlanResult(status, resp.message, plan_from_msg(p) if ok else None,
                      [plan_from_msg(a) for a in resp.alternatives], timings)
