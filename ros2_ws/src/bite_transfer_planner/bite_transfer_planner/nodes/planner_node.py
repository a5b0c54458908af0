"""planner: the /plan_bite service (bite_transfer_msgs/srv/PlanBite) over BitePlanner.plan.

    bite-transfer run bite_transfer_planner planner [--ros-args --params-file config/planner.yaml]
    python -m bite_transfer_planner.nodes.planner_node --print-config   # the default parameters

Interfaces (ARCHITECTURE.md "Node graph"):

* serves ``/plan_bite``: the request becomes a planning problem (ros/request.py; a bad field
  -> INVALID_REQUEST naming it), the worker plans it (worker.PlanningWorker: one plan at a
  time, BUSY otherwise; TIMEOUT past the budgets), the result becomes the response
  (ros/conversions.result_to_response).  A request whose food has no mesh, or whose mouth has
  width = height = 0, uses the latest /food_geometry or /mouth_state (INVALID_REQUEST when
  there is none, or when that mouth is more than ``mouth_max_age`` s old: the face moves, and
  a bite planned for where it was is not safe).
* subscribes ``/food_geometry`` (reliable, transient local, depth 1: the perception result is
  latched) and ``/mouth_state`` (reliable, depth 1, volatile; no deadline is requested, so
  publishers with or without one are compatible).
* publishes ``/bite_plan`` (BitePlan, reliable, transient local, depth 1) and
  ``/bite_plan/markers`` (visualization_msgs/MarkerArray, transient local, depth 1;
  ros/markers.plan_markers) after answering a successful request.

Threads: a MultiThreadedExecutor; the service callback has a reentrant group of its own, so
that a second request is answered (BUSY) while one waits for its plan, and the parameter
services and subscriptions keep running meanwhile.  Planning happens on the worker's thread.
Parameters: node_params.SCHEMA (descriptors, validation and config/planner.yaml all come from
it); a change applies from the next request on.
"""

from __future__ import annotations

import os
import sys
import threading
import time
import traceback

import rclpy
import rclpy.exceptions
from bite_transfer_core.ros import parameters as ros_params
from bite_transfer_core.ros.main import try_shutdown
from bite_transfer_msgs.msg import BitePlan, FoodGeometry, MouthState
from bite_transfer_msgs.srv import PlanBite
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from visualization_msgs.msg import MarkerArray

from bite_transfer_planner.node_params import NODE_NAME, SCHEMA, NodeConfig, config_yaml, node_config
from bite_transfer_planner.pipeline import PlanResult, Status
from bite_transfer_planner.ros.conversions import mouth_is_empty, plan_to_msg, result_to_response
from bite_transfer_planner.ros.markers import plan_markers
from bite_transfer_planner.ros.request import LatestFood, PlanProblem, mouth_age_error, request_to_problem
from bite_transfer_planner.worker import PlanningTask, PlanningWorker

EXECUTOR_THREADS = 4


class PlannerNode(Node):
    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        self._config: NodeConfig = node_config(ros_params.declare(self, SCHEMA))  # ValueError: the reason
        self.add_on_set_parameters_callback(ros_params.on_set_callback(self, SCHEMA, node_config))
        self.add_post_set_parameters_callback(self._reconfigure)

        self._latest_lock = threading.Lock()
        self._latest_food: LatestFood | None = None
        self._latest_mouth: MouthState | None = None
        self._mouth_received = 0.0  # [s] time.monotonic() when _latest_mouth arrived

        latched = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        reliable = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)
        self._plan_pub = self.create_publisher(BitePlan, "/bite_plan", latched)
        self._marker_pub = self.create_publisher(MarkerArray, "/bite_plan/markers", latched)
        topics = MutuallyExclusiveCallbackGroup()
        self.create_subscription(FoodGeometry, "/food_geometry", self._on_food, latched, callback_group=topics)
        self.create_subscription(MouthState, "/mouth_state", self._on_mouth, reliable, callback_group=topics)

        self._worker = PlanningWorker(clock=lambda: self.get_clock().now().to_msg(), log=self.get_logger())
        self._service = self.create_service(PlanBite, "/plan_bite", self._on_plan_bite,
                                            callback_group=ReentrantCallbackGroup())
        c = self._config
        self.get_logger().info(
            f"serving {self._service.srv_name}: N={c.params.n_samples} K={c.params.n_clusters}, default method "
            f"{c.default_method}, default timeout {c.default_timeout:g} s"
            + (" (planner budgets)" if not c.default_timeout else ""))

    @property
    def config(self) -> NodeConfig:
        """What the next request is planned with (replaced whole on a parameter change)."""
        return self._config

    def _reconfigure(self, _params) -> None:
        # After a change the on-set callback accepted: rebuild the whole configuration.
        self._config = node_config(ros_params.current_values(self, SCHEMA))

    # --- topics -------------------------------------------------------------------------
    def _on_food(self, msg: FoodGeometry) -> None:
        # A bad message is kept with its reason: the next request without a food is told why.
        try:
            latest = LatestFood.from_msg(msg)
        except Exception as exc:  # the subscription boundary: a bug is logged, the node keeps running
            self.get_logger().error(f"/food_geometry failed: {exc}\n{traceback.format_exc()}")
            latest = LatestFood(None, None, f"{type(exc).__name__}: {exc}")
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
        try:
            return self._serve(request, response)
        except Exception as exc:  # the service boundary: a bug is answered, the node keeps serving
            self.get_logger().error(f"/plan_bite failed: {exc}\n{traceback.format_exc()}")
            return PlanBite.Response(status=int(Status.PLANNING_FAILED), message=f"{type(exc).__name__}: {exc}")

    def _serve(self, request: PlanBite.Request, response: PlanBite.Response) -> PlanBite.Response:
        t0 = time.perf_counter()
        try:
            problem = self._problem(request, self._config)
        except ValueError as exc:
            self.get_logger().warning(f"invalid request: {exc}")
            response.status, response.message = int(Status.INVALID_REQUEST), str(exc)
            return response
        t1 = time.perf_counter()
        task = PlanningTask(problem.scene, problem.method, problem.weights, problem.seed, problem.timeout,
                            problem.start_q, publish=lambda result, stamp: self._publish(problem, result, stamp),
                            label=f"{problem.food_source} food, {problem.mouth_source} mouth")
        answer = self._worker.submit(task)
        t2 = time.perf_counter()
        if answer.result.status is Status.INVALID_REQUEST:
            self.get_logger().warning(f"invalid request: {answer.result.message}")
        response = result_to_response(answer.result, problem.T_source_food, answer.stamp, response)
        planning = answer.result.timings.get("total", 0.0)
        self.get_logger().debug(
            f"service overhead [ms]: request {1e3 * (t1 - t0):.2f}, worker hand-off and wake "
            f"{1e3 * (t2 - t1 - planning):.2f}, response {1e3 * (time.perf_counter() - t2):.2f}")
        return response

    def _problem(self, request: PlanBite.Request, config: NodeConfig) -> PlanProblem:
        """The request as a planning problem; ValueError naming the field when it is bad."""
        with self._latest_lock:
            food, mouth, received = self._latest_food, self._latest_mouth, self._mouth_received
        if mouth is not None and mouth_is_empty(request.mouth):
            stale = mouth_age_error(mouth.header.stamp, self.get_clock().now().nanoseconds, received,
                                    time.monotonic(), config.mouth_max_age)
            if stale:
                raise ValueError(stale)
        return request_to_problem(request, config.params, config.default_method, config.default_timeout,
                                  food, mouth)

    def _publish(self, problem: PlanProblem, result: PlanResult, stamp) -> None:
        """/bite_plan and its markers (on the worker's publisher thread, after the answer)."""
        self._plan_pub.publish(plan_to_msg(result.plan, result.timings, problem.T_source_food, stamp))
        self._marker_pub.publish(plan_markers(problem.scene, result, stamp))

    def shutdown(self) -> None:
        """Stop the worker; a caller still waiting gets PLANNING_FAILED 'shutting down'."""
        self._worker.shutdown()


def main(args=None) -> None:
    argv = sys.argv[1:] if args is None else list(args)
    if argv[:1] == ["--print-config"]:
        sys.stdout.write(config_yaml())
        sys.stdout.flush()
        # pybullet's import banner waits in the C library's stdout buffer until exit: keep it
        # out of the YAML (the output is meant to be redirected into config/planner.yaml).
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return
    rclpy.init(args=args)
    node = None
    executor = None
    try:
        try:
            node = PlannerNode()
        except (ValueError, rclpy.exceptions.InvalidParameterValueException,
                rclpy.exceptions.InvalidParameterTypeException) as exc:
            print(f"{NODE_NAME}: invalid parameter: {exc}", file=sys.stderr, flush=True)
            raise SystemExit(2) from None
        executor = MultiThreadedExecutor(num_threads=EXECUTOR_THREADS)
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.shutdown()
        if executor is not None:
            executor.shutdown(timeout_sec=2.0)
        if node is not None:
            node.destroy_node()
        try_shutdown()


if __name__ == "__main__":
    main()
