"""planner: the /plan_bite service (bite_transfer_msgs/srv/PlanBite) over BitePlanner.plan.

    bite-transfer run bite_transfer_planner planner [--ros-args --params-file config/planner.yaml]

Interfaces (ARCHITECTURE.md "Node graph"):

* serves ``/plan_bite``: request -> library types (ros_conversions.request_to_problem; a bad
  field -> INVALID_REQUEST naming it), plan (planner.BitePlanner.plan: Algorithms 1-2), answer
  with the plan and the alternatives.  A request whose food has no mesh, or whose mouth has
  width = height = 0, uses the latest /food_geometry or /mouth_state (INVALID_REQUEST when
  there is none, or when that mouth is more than ``mouth_max_age`` s old: the face moves, and
  a bite planned for where it was is not safe).
* subscribes ``/food_geometry`` (reliable, transient local, depth 1: the perception result is
  latched) and ``/mouth_state`` (reliable, depth 1, volatile; no deadline is requested, so
  publishers with or without one are compatible).
* publishes ``/bite_plan`` (BitePlan, reliable, transient local, depth 1) and
  ``/bite_plan/markers`` (visualization_msgs/MarkerArray, transient local, depth 1; see
  ros_conversions.plan_markers) right after answering a successful request.

Threads: the node spins on a MultiThreadedExecutor (EXECUTOR_THREADS).  The service callback
(its own reentrant callback group, so that a second request can run beside a waiting one)
validates and converts the request, claims the single planning slot, hands the job to the
worker thread and waits on a threading.Event for at most ``(timeout or rrt_timeout) +
sampling_timeout + RESPONSE_MARGIN`` s; when woken it builds the response messages itself
(the thread that sends them).  A request that arrives while the slot is taken is answered
BUSY at once (no queue); an invalid one is answered INVALID_REQUEST even then.  The worker
thread owns the BitePlanner (its pybullet client is not thread-safe, so it is created, used
and closed only there); a publisher thread publishes and logs each finished plan
AFTER_ANSWER_PAUSE s after its answer, so the worker can take the next request at once.
Parameter services, subscriptions (their own mutually exclusive group) and further requests
run on the other executor threads meanwhile.  Python's default GIL switch interval is kept:
a parameter get takes a median 4.5 ms during a plan (4.0 ms with a 0.5 ms interval, which
made planning about 3 % slower).  If the wait runs out the caller gets TIMEOUT;
the slot stays taken (BUSY) until the worker is really done, and that late plan is not
published.  Every exception around planning becomes PLANNING_FAILED with its message: the
node never dies on a request.

Parameters (``PARAMETERS``): every PlannerParams field a user sets for planning (Table II,
the comfort shape and ray grid, D_g bounds, sampler budgets, mouth depth, pose metric,
h-BiRRT budgets and trajectory timing), plus ``default_method``, ``default_timeout`` [s]
(0: the planner's own budgets) and ``mouth_max_age`` [s] (0: no limit).  Each has a
ParameterDescriptor with its description, unit and range (double arrays and booleans: no
range); a change is validated by building a PlannerParams from the result (its ValueError
is the reason given back) and applies from the next request on.  The mouth's width and
height always come from the MouthState, the multi-bite fields belong to the feeding
coordinator (NOT_PARAMETERS).  PlannerParams fields added later get a parameter
automatically (description from their comment in params.py).
Defaults: ``config/planner.yaml`` (generated: ``--print-config``; a test keeps it in step).
"""

from __future__ import annotations

import gc
import math
import queue
import sys
import threading
import time
import traceback
from dataclasses import dataclass, field, fields

import numpy as np
import rclpy
import rclpy.exceptions
from bite_transfer_msgs.msg import BitePlan, FoodGeometry, MouthState
from bite_transfer_msgs.srv import PlanBite
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from visualization_msgs.msg import MarkerArray

from bite_transfer_planner.params import PlannerParams
from bite_transfer_planner.pipeline import METHODS, PlanResult, Status
from bite_transfer_planner.ros import conversions as conv

NODE_NAME = "planner"
# [s] the service waits (timeout or rrt_timeout) + sampling_timeout + this for the worker
RESPONSE_MARGIN = 5.0
AFTER_ANSWER_PAUSE = 0.02  # [s] the publisher thread waits this long after an answer, before publishing
EXECUTOR_THREADS = 4

_DEFAULTS = PlannerParams()


@dataclass(frozen=True)
class ParamSpec:
    """One node parameter: name, description (with unit), inclusive range (None: no range)."""

    name: str
    description: str
    low: float | None = None
    high: float | None = None

    @property
    def default(self):
        if self.name == "default_method":
            return "ce"
        if self.name == "default_timeout":
            return 0.0
        if self.name == "mouth_max_age":
            return 1.0
        v = getattr(_DEFAULTS, self.name)
        return [float(x) for x in v] if isinstance(v, tuple) else v


PARAMETERS: tuple[ParamSpec, ...] = (
    # Table II (Appendix B)
    ParamSpec("n_samples", "N: feasible goal samples collected before clustering (Table II: 150)", 1, 100_000),
    ParamSpec("n_clusters", "K: k-medoids clusters = goal trees, at most n_samples (Table II: 15)", 1, 10_000),
    ParamSpec("efficiency_root", "n in J_E = (V_f / V_i)^(1/n), Eq. 9 (Table II: 3)", 0.0, 100.0),
    ParamSpec("alpha", "comfort steepness alpha, Eq. 12 (Table II: 1)", 0.0, 100.0),
    ParamSpec("r_up", "comfort Sigma entry above the mouth (mouth y > 0), Eq. 12 (Table II: 1.5)", 0.0, 100.0),
    ParamSpec("r_down", "comfort Sigma entry below the mouth (mouth y < 0), Eq. 12 (Table II: 1)", 0.0, 100.0),
    ParamSpec("r_side", "comfort Sigma entry for lateral offsets (mouth x), Eq. 12 (Table II: 1)", 0.0, 100.0),
    ParamSpec("beta_e", "beta_E, goal efficiency weight, Eqs. 11/15 (Table II: 1) [1]", 0.0, 1000.0),
    ParamSpec("beta_c", "beta_C, goal comfort weight, Eqs. 13/15 (Table II: 10) [1]", 0.0, 1000.0),
    ParamSpec("gamma_c", "gamma_C, edge comfort weight, Eqs. 12/14 (Table II: 10) [1]", 0.0, 1000.0),
    # comfort ray grid (Eq. 13)
    ParamSpec("ray_grid_n", "comfort rays along mouth x (N of the N x M grid)", 1, 512),
    ParamSpec("ray_grid_m", "comfort rays along mouth y (M of the N x M grid)", 1, 512),
    ParamSpec("ray_grid_extent", "side of the square ray grid on the face plane [m]", 0.0, 2.0),
    ParamSpec("ray_z_max", "rays go from the face plane to z_max along the mouth axis [m]", 0.0, 5.0),
    ParamSpec("comfort_z_min", "z is clamped to this in Eq. 12 (the cost is 0/0 at z = 0) [m]", 0.0, 0.5),
    # goal distribution D_g
    ParamSpec("cap_half_angle", "D_g: fork axis within this cone about the into-mouth axis, (0, pi/2] [rad]",
              0.0, math.pi / 2),
    ParamSpec("offset_min", "D_g: lower corner of the food-centre offset box in the mouth frame, x y z [m]"),
    ParamSpec("offset_max", "D_g: upper corner of the food-centre offset box in the mouth frame, x y z [m]"),
    ParamSpec("min_inside_fraction", "C2: fraction of the food volume past the face plane at a goal, [0, 1)",
              0.0, 1.0),
    ParamSpec("widen_with_bbox", "widen the D_g offset box by the food's bounding box (Appendix A)"),
    ParamSpec("widen_fraction", "fraction of the food half-extent added on each side of the offset box",
              0.0, 10.0),
    ParamSpec("efficient_representatives", "methods that weigh efficiency take each cluster's most efficient "
              "member as its goal instead of the medoid (goals.cluster_representatives)"),
    # sampler budgets
    ParamSpec("batch_size", "B: poses per projection batch (Algorithm 1)", 1, 1_000_000),
    ParamSpec("max_candidates", "candidate budget of the sampler", 1, 1_000_000_000),
    ParamSpec("sampling_timeout", "time budget of the goal sampler [s]", 0.0, 600.0),
    # mouth model and pose metric
    ParamSpec("mouth_depth", "depth of the elliptical mouth tube behind the face plane [m]", 0.0, 0.3),
    ParamSpec("rotation_weight", "weight of the rotation angle in the pose metric [m/rad]", 0.0, 10.0),
    # h-BiRRT (Algorithm 2, Appendix B) and trajectory timing
    ParamSpec("rrt_step", "h-BiRRT extension step between tree nodes [m, pose metric]", 0.0, 1.0),
    ParamSpec("rrt_knn", "k nearest nodes among which the quality m_q (Eq. 16) picks", 1, 1000),
    ParamSpec("rrt_quality_floor", "lowest selection weight of a tree node (keeps exploring)", 0.0, 1.0),
    ParamSpec("rrt_max_iterations", "h-BiRRT iteration budget over all goal trees", 1, 10_000_000),
    ParamSpec("rrt_timeout", "h-BiRRT time budget when a request gives no timeout "
              "(sampling and clustering excluded) [s]", 0.0, 3600.0),
    ParamSpec("rrt_connect_steps", "greedy connect: at most this many steps per attempt", 1, 100_000),
    ParamSpec("rrt_sample_margin", "random samples in the start-goals box grown by this [m]", 0.0, 1.0),
    ParamSpec("edge_resolution", "collision checks along an edge every [m, pose metric]", 0.0, 0.5),
    ParamSpec("max_joint_step", "IK continuity: largest joint change on one edge [rad]", 0.0, 6.3),
    ParamSpec("rrt_goal_attempts", "iterations spent on one goal tree before it counts as unreachable",
              1, 10_000_000),
    ParamSpec("link_check_step", "joint interpolation step of the link (C1) check [rad]", 0.0, 6.3),
    ParamSpec("shortcut_iterations", "shortcut smoothing attempts per path", 0, 100_000),
    ParamSpec("smooth_best", "smooth the cheapest this many paths (the rest are alternatives)", 0, 10_000),
    ParamSpec("max_linear_speed", "trajectory timing: fork_tip speed bound [m/s]", 0.0, 5.0),
    ParamSpec("max_angular_speed", "trajectory timing: fork_tip rotation speed bound [rad/s]", 0.0, 10.0),
    ParamSpec("max_joint_speed", "trajectory timing: joint speed bound [rad/s]", 0.0, 10.0),
    # node
    ParamSpec("default_method", f"method when a request leaves it empty: {', '.join(METHODS)}"),
    ParamSpec("default_timeout", "total planning budget when a request leaves its timeout 0; 0 = the "
              "planner's own budgets (sampling_timeout, then rrt_timeout for the h-BiRRT) [s]", 0.0, 3600.0),
    ParamSpec("mouth_max_age", "a request without a mouth is refused when the latest /mouth_state is older "
              "than this (by its header.stamp, or since receipt when unstamped); 0 = no limit [s]", 0.0, 3600.0),
)
NODE_ONLY = ("default_method", "default_timeout", "mouth_max_age")
# PlannerParams fields that are not node parameters, and why (see the module docstring).
NOT_PARAMETERS = ("mouth_width", "mouth_height", "min_remaining_fraction", "max_bites", "extra")


def _field_comments() -> dict[str, str]:
    """{field: its trailing comment in params.py} (descriptions for fields without a spec)."""
    import inspect
    import re

    from bite_transfer_planner import params as params_module

    try:
        src = inspect.getsource(params_module)
    except (OSError, TypeError):
        return {}
    return {m.group(1): m.group(2).strip()
            for m in re.finditer(r"^    (\w+): [^=\n]+=[^#\n]*#\s*(.+)$", src, re.M)}


def _automatic_specs(explicit: tuple[ParamSpec, ...]) -> tuple[ParamSpec, ...]:
    """Specs for PlannerParams fields added to the library after this table was written: the
    description is the field's comment in params.py, the range a wide one (PlannerParams'
    own validation gives the precise reason)."""
    known = {s.name for s in explicit} | set(NOT_PARAMETERS)
    comments = _field_comments()
    out = []
    for f in fields(PlannerParams):
        if f.name in known:
            continue
        v = getattr(_DEFAULTS, f.name)
        text = comments.get(f.name, f.name.replace("_", " "))
        if isinstance(v, (bool, tuple, str)):
            out.append(ParamSpec(f.name, text))
        elif isinstance(v, int):
            out.append(ParamSpec(f.name, text, 0, 2**31 - 1))
        elif isinstance(v, float):
            out.append(ParamSpec(f.name, text, -1e9 if v < 0 else 0.0, 1e9))
    return tuple(out)


PARAMETERS = (tuple(s for s in PARAMETERS if s.name not in NODE_ONLY) + _automatic_specs(PARAMETERS)
              + tuple(s for s in PARAMETERS if s.name in NODE_ONLY))
PLANNER_FIELDS = tuple(s.name for s in PARAMETERS if s.name not in NODE_ONLY)

def descriptor(spec: ParamSpec) -> ParameterDescriptor:
    """The ParameterDescriptor of a parameter (description + range for scalars)."""
    d = ParameterDescriptor(description=spec.description)
    if spec.low is not None:
        if isinstance(spec.default, int) and not isinstance(spec.default, bool):
            d.integer_range = [IntegerRange(from_value=int(spec.low), to_value=int(spec.high), step=1)]
        else:
            d.floating_point_range = [FloatingPointRange(from_value=float(spec.low),
                                                         to_value=float(spec.high), step=0.0)]
    return d


def params_from_values(values: dict) -> PlannerParams:
    """PlannerParams from node parameter values {name: value}; ValueError with the reason."""
    changes = {}
    for name in PLANNER_FIELDS:
        if name not in values:
            continue
        v = values[name]
        if name in ("offset_min", "offset_max"):
            v = tuple(float(x) for x in v)
        changes[name] = v
    return PlannerParams(**changes)


def check_node_value(name: str, value) -> str | None:
    """Reason why a node-only parameter value is invalid, or None."""
    if name == "default_method" and value not in METHODS:
        return f"default_method: unknown '{value}', expected one of {', '.join(METHODS)}"
    if name == "default_timeout" and not (math.isfinite(value) and value >= 0):
        return f"default_timeout: must be a number of seconds >= 0 (0 = the planner's budgets), got {value!r}"
    if name == "mouth_max_age" and not (math.isfinite(value) and value >= 0):
        return f"mouth_max_age: must be a number of seconds >= 0 (0 = no limit), got {value!r}"
    return None


CONFIG_HEADER = """\
# Parameters of the planner node (bite_transfer_planner/nodes/planner_node.py): the defaults.
#   bite-transfer run bite_transfer_planner planner --ros-args --params-file config/planner.yaml
# Units: m, rad, s. Every value is validated on start and on change (PlannerParams).
# Generated from planner_node.PARAMETERS (a test checks it matches); regenerate with
#   python -m bite_transfer_planner.nodes.planner_node --print-config > config/planner.yaml
"""


def _yaml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_yaml_value(x) for x in v) + "]"
    if isinstance(v, float):
        return repr(v)
    return str(v)


def default_config_yaml() -> str:
    """config/planner.yaml: every parameter with its default and its description."""
    lines = [CONFIG_HEADER.rstrip("\n"), f"{NODE_NAME}:", "  ros__parameters:"]
    for spec in PARAMETERS:
        lines.append(f"    {spec.name}: {_yaml_value(spec.default)}  # {spec.description}")
    return "\n".join(lines) + "\n"


@dataclass(frozen=True)
class _Answer:
    """A finished plan, for the service callback to convert (ros_conversions.result_to_response)."""

    result: PlanResult
    T_source_food: np.ndarray
    stamp: object  # builtin_interfaces/Time


@dataclass
class _Job:
    problem: conv.PlanProblem
    started: float
    done: threading.Event
    lock: threading.Lock
    response: PlanBite.Response | _Answer | None = None
    abandoned: bool = False
    marks: dict = field(default_factory=dict)  # perf_counter() at each stage (debug log)


class PlannerNode(Node):
    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        for spec in PARAMETERS:
            self.declare_parameter(spec.name, spec.default, descriptor(spec))
        values = {s.name: self.get_parameter(s.name).value for s in PARAMETERS}
        for name in NODE_ONLY:
            reason = check_node_value(name, values[name])
            if reason:
                raise ValueError(reason)
        self._params = params_from_values(values)  # raises ValueError with the reason
        self._default_method = values["default_method"]
        self._default_timeout = float(values["default_timeout"])
        self._mouth_max_age = float(values["mouth_max_age"])
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self._latest_lock = threading.Lock()
        self._latest_food: conv.LatestFood | None = None
        self._latest_mouth: MouthState | None = None
        self._mouth_received = 0.0  # [s] time.monotonic() when _latest_mouth arrived
        self._slot_lock = threading.Lock()
        self._job: _Job | None = None
        self._jobs: queue.Queue = queue.Queue()
        self._stopping = threading.Event()

        latched = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        reliable = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)
        self._plan_pub = self.create_publisher(BitePlan, "/bite_plan", latched)
        self._marker_pub = self.create_publisher(MarkerArray, "/bite_plan/markers", latched)
        topics = MutuallyExclusiveCallbackGroup()
        self.create_subscription(FoodGeometry, "/food_geometry", self._on_food, latched, callback_group=topics)
        self.create_subscription(MouthState, "/mouth_state", self._on_mouth, reliable, callback_group=topics)

        self._worker = threading.Thread(target=self._worker_loop, name="planner-worker", daemon=True)
        self._published: queue.Queue = queue.Queue()
        self._publisher = threading.Thread(target=self._publisher_loop, name="planner-publisher", daemon=True)
        self._publisher.start()
        self._worker.start()
        self._service = self.create_service(PlanBite, "/plan_bite", self._on_plan_bite,
                                            callback_group=ReentrantCallbackGroup())
        self.get_logger().info(
            f"serving {self._service.srv_name}: N={self._params.n_samples} K={self._params.n_clusters}, "
            f"default method {self._default_method}, default timeout "
            f"{self._default_timeout:g} s" + (" (planner budgets)" if not self._default_timeout else ""))

    # --- parameters ---------------------------------------------------------------------
    def _on_set_parameters(self, params) -> SetParametersResult:
        values = {s.name: self.get_parameter(s.name).value for s in PARAMETERS}
        for p in params:
            values[p.name] = p.value
            reason = check_node_value(p.name, p.value) if p.name in NODE_ONLY else None
            if reason:
                return SetParametersResult(successful=False, reason=reason)
        try:
            new = params_from_values(values)
        except Exception as exc:  # PlannerParams' ValueError names the field; anything else: say what
            reason = str(exc) if isinstance(exc, ValueError) else f"{type(exc).__name__}: {exc}"
            return SetParametersResult(successful=False, reason=reason)
        # Takes effect for the next request; a plan in progress keeps its own PlannerParams.
        self._params = new
        self._default_method = values["default_method"]
        self._default_timeout = float(values["default_timeout"])
        self._mouth_max_age = float(values["mouth_max_age"])
        return SetParametersResult(successful=True)

    @property
    def params(self) -> PlannerParams:
        return self._params

    # --- topics -------------------------------------------------------------------------
    def _on_food(self, msg: FoodGeometry) -> None:
        try:
            latest = conv.LatestFood.from_msg(msg)
        except Exception as exc:  # never die on a message
            latest = conv.LatestFood(None, None, f"{type(exc).__name__}: {exc}")
        if latest.error:
            self.get_logger().warning(f"/food_geometry: unusable ({latest.error})")
        with self._latest_lock:
            self._latest_food = latest

    def _on_mouth(self, msg: MouthState) -> None:
        with self._latest_lock:
            self._latest_mouth = msg
            self._mouth_received = time.monotonic()

    # --- service ------------------------------------------------------------------------
    def _on_plan_bite(self, request: PlanBite.Request, response: PlanBite.Response) -> PlanBite.Response:
        t_received = time.perf_counter()
        try:
            with self._latest_lock:
                latest_food, latest_mouth = self._latest_food, self._latest_mouth
                received = self._mouth_received
            if latest_mouth is not None and conv.mouth_is_empty(request.mouth):
                stale = conv.mouth_age_error(latest_mouth.header.stamp, self.get_clock().now().nanoseconds,
                                             received, time.monotonic(), self._mouth_max_age)
                if stale:
                    raise ValueError(stale)
            problem = conv.request_to_problem(request, self._params, self._default_method,
                                              self._default_timeout, latest_food, latest_mouth)
        except ValueError as exc:
            response.status = PlanBite.Response.INVALID_REQUEST
            response.message = str(exc)
            self.get_logger().warning(f"invalid request: {exc}")
            return response
        except Exception as exc:  # never die on a request
            response.status = PlanBite.Response.PLANNING_FAILED
            response.message = f"could not convert the request: {type(exc).__name__}: {exc}"
            self.get_logger().error(f"{response.message}\n{traceback.format_exc()}")
            return response

        with self._slot_lock:
            if self._job is not None or self._stopping.is_set():
                response.status = PlanBite.Response.BUSY
                response.message = ("node shutting down" if self._stopping.is_set() else
                                    f"busy: planning another request for {time.monotonic() - self._job.started:.1f} s; "
                                    "retry later")
                return response
            job = _Job(problem, time.monotonic(), threading.Event(), threading.Lock())
            job.marks["received"] = t_received
            self._job = job
        job.marks["queued"] = time.perf_counter()
        self._jobs.put(job)
        params = problem.scene.params
        wait = (problem.timeout or params.rrt_timeout) + params.sampling_timeout + RESPONSE_MARGIN
        if not job.done.wait(wait):
            with job.lock:
                if job.response is None:
                    job.abandoned = True
            if job.abandoned:
                response.status = PlanBite.Response.TIMEOUT
                response.message = (f"no result within {wait:.1f} s (planning budget + sampling budget + "
                                    f"margin); the planner stays busy until it finishes")
                self.get_logger().warning(response.message)
                return response
        m = job.marks
        m["woken"] = time.perf_counter()
        answer = job.response
        if isinstance(answer, _Answer):
            # The messages are built here, by the thread that sends them, right before rclpy
            # serialises them (not by the worker: they would go cold on its core meanwhile).
            try:
                answer = conv.result_to_response(answer.result, answer.T_source_food, answer.stamp, response)
            except Exception as exc:  # never die on a result
                answer = self._failed(f"could not convert the plan: {type(exc).__name__}: {exc}")
                self.get_logger().error(f"{answer.message}\n{traceback.format_exc()}")
            m["response"] = time.perf_counter()
            self.get_logger().debug(
                f"service overhead [ms]: convert {1e3 * (m['queued'] - m['received']):.2f}, hand-off "
                f"{1e3 * (m['start'] - m['queued']):.2f}, wake {1e3 * (m['woken'] - m['planned']):.2f}, "
                f"response {1e3 * (m['response'] - m['woken']):.2f} (received at {m['received']:.6f}, "
                f"answered at {m['response']:.6f} [perf_counter s])")
        return answer

    # --- worker -------------------------------------------------------------------------
    def _worker_loop(self) -> None:
        planner = self._make_planner()
        try:
            while not self._stopping.is_set():
                job = self._jobs.get()
                if job is None:
                    break
                job.marks["start"] = time.perf_counter()
                after = None
                try:
                    if planner is None:
                        planner = self._make_planner()
                    if planner is None:
                        resp = self._failed("could not create the planner (see the node's log)")
                    else:
                        resp, after = self._run(planner, job)
                except Exception as exc:  # never die: answer and keep serving
                    self.get_logger().error(f"planning failed: {exc}\n{traceback.format_exc()}")
                    resp = self._failed(f"{type(exc).__name__}: {exc}")
                self._finish(job, resp)
                if after is not None:
                    self._published.put(after)
        finally:
            if planner is not None:
                planner.close()

    def _publisher_loop(self) -> None:
        """Publish and log finished plans, in order, off the worker (it takes the next job at once)."""
        while True:
            after = self._published.get()
            if after is None:
                break
            # Answer first: leave the GIL to the service thread sending the response.
            time.sleep(AFTER_ANSWER_PAUSE)
            try:
                after()
            except Exception as exc:
                self.get_logger().error(f"publishing the plan failed: {exc}\n{traceback.format_exc()}")

    def _make_planner(self):
        from bite_transfer_planner.pipeline import BitePlanner

        try:
            t0 = time.perf_counter()
            planner = BitePlanner()
            self.get_logger().info(f"planner ready ({time.perf_counter() - t0:.2f} s to load the robot)")
            gc.freeze()  # the robot model lives as long as the node (see main)
            return planner
        except Exception as exc:
            self.get_logger().error(f"could not create the BitePlanner: {exc}\n{traceback.format_exc()}")
            return None

    @staticmethod
    def _failed(message: str) -> PlanBite.Response:
        return PlanBite.Response(status=PlanBite.Response.PLANNING_FAILED, message=message)

    def _run(self, planner, job: _Job):
        """Plan ``job``; return (the answer: a response, or the _Answer the service callback
        turns into one; what to do once it is answered: publish and log)."""
        prob = job.problem
        if prob.start_q is not None:
            lo, hi = planner.robot.lower, planner.robot.upper
            out = np.flatnonzero((prob.start_q < lo) | (prob.start_q > hi))
            if out.size:
                k = int(out[0])
                return PlanBite.Response(
                    status=PlanBite.Response.INVALID_REQUEST,
                    message=f"start.position: {conv.ARM_JOINTS[k]} = {prob.start_q[k]:.3f} rad outside its "
                            f"limits [{lo[k]:.3f}, {hi[k]:.3f}]"), None
        try:
            result = planner.plan(prob.scene, prob.method, prob.weights, prob.seed, prob.timeout, prob.start_q)
        finally:
            prob.scene.close()
        job.marks["planned"] = time.perf_counter()
        if not isinstance(result, PlanResult):
            raise TypeError(f"BitePlanner.plan returned {type(result).__name__}, not a PlanResult")
        if result.status == Status.SUCCESS and result.plan is None:
            result = PlanResult(Status.PLANNING_FAILED, "planner reported Status.SUCCESS without a plan", timings=result.timings)
        stamp = self.get_clock().now().to_msg()
        answer = _Answer(result, prob.T_source_food, stamp)

        def after():
            log = self.get_logger()
            total = result.timings.get("total", float("nan"))
            if result.status == Status.SUCCESS:
                log.info(f"{prob.method}: SUCCESS in {total:.2f} s, J_C {result.plan.comfort_cost:.3f} "
                         f"J_E {result.plan.efficiency_cost:.3f} total {result.plan.total_cost:.3f}, "
                         f"{len(result.alternatives)} alternatives ({prob.food_source} food, "
                         f"{prob.mouth_source} mouth)")
            else:
                log.warning(f"{prob.method}: {result.status} after {total:.2f} s: {result.message}")
            with job.lock:
                publish = not job.abandoned and result.status == Status.SUCCESS
            if publish:
                self._plan_pub.publish(conv.plan_to_msg(result.plan, result.timings, prob.T_source_food, stamp))
                self._marker_pub.publish(conv.plan_markers(prob.scene, result, stamp))

        return answer, after

    def _finish(self, job: _Job, resp) -> None:
        with job.lock:
            job.response = resp
        with self._slot_lock:
            if self._job is job:
                self._job = None
        job.done.set()

    def shutdown(self) -> None:
        """Stop the worker; a caller still waiting gets PLANNING_FAILED 'shutting down'."""
        self._stopping.set()
        with self._slot_lock:
            job = self._job
        if job is not None and not job.done.is_set():
            with job.lock:
                if job.response is None:
                    job.response = self._failed("planner node shutting down")
            job.done.set()
        self._jobs.put(None)
        self._worker.join(timeout=2.0)
        self._published.put(None)
        self._publisher.join(timeout=2.0)


def main(args=None) -> None:
    argv = sys.argv[1:] if args is None else list(args)
    if argv[:1] == ["--print-config"]:
        print(default_config_yaml(), end="")
        return
    rclpy.init(args=args)
    node = None
    executor = None
    try:
        node = PlannerNode()
        executor = MultiThreadedExecutor(num_threads=EXECUTOR_THREADS)
        executor.add_node(node)
        # Everything loaded so far (rclpy, numpy, pybullet, the robot) lives for the whole run:
        # keep it out of the garbage collector's scans, so that a collection while a request
        # is converted does not walk the whole heap.
        gc.collect()
        gc.freeze()
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, rclpy.exceptions.InvalidParameterValueException,
            rclpy.exceptions.InvalidParameterTypeException) as exc:
        print(f"planner: invalid parameter: {exc}", file=sys.stderr, flush=True)
        raise SystemExit(2) from None
    finally:
        if node is not None:
            node.shutdown()
        if executor is not None:
            executor.shutdown(timeout_sec=2.0)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
