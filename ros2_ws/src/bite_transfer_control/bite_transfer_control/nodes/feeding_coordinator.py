"""feeding_coordinator: /feed (Feed) runs the multi-bite loop over the graph.

    bite-transfer run bite_transfer_control feeding_coordinator [--ros-args --params-file F.yaml]
    python -m bite_transfer_control.nodes.feeding_coordinator --print-config    # the parameters

A goal calibrates the F/T sensor (/calibrate_ft, once), perceives the food (/perceive_food),
reads the mouth (/mouth_state), plans (/plan_bite), executes (/execute_bite), waits for the bite
(the pull on the fork along the mouth axis, or a BiteEvent on ``bite_event_topic``), backs out along
the executed path reversed, re-perceives, and repeats until the food is gone or ``max_bites``
(feeding.py: the loop; ros/feeding_parts.py: the clients).  Feedback names the stage; a part's
failure ends the goal ABORTED with that part's status and message, the arm stopped; a cancel
stops the arm at once (the running /execute_bite goal is canceled) and backs out.  One goal at a
time: a second is answered INVALID.  The goal runs on its own thread (a MultiThreadedExecutor
with the clients and the readers in their own callback groups), so the node keeps answering.
"""

from __future__ import annotations

import math
import threading

from bite_transfer_core.ros import parameters as ros_params
from bite_transfer_core.ros.main import run_node
from bite_transfer_msgs.action import Feed
from bite_transfer_msgs.msg import BiteRecord
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node

from bite_transfer_control import feeding_coordinator_params as fcp
from bite_transfer_control.feeding import MAX_BITES, FeedingLoop, FeedResult, FeedStatus, Stage
from bite_transfer_control.ros.feeding_parts import GraphParts

MAX_WEIGHT = 1000.0  # a goal's cost weight at most (the planner's PlanBite bound, bite_transfer_planner ros/validation)


def record_msg(log) -> BiteRecord:
    """A feeding.BiteLog as a BiteRecord message."""
    d = log.durations
    m = BiteRecord(outcome=int(log.outcome), index=log.index, volume_before=float(log.volume_before),
                   volume_after=0.0 if math.isnan(log.volume_after) else float(log.volume_after),
                   planning_time=log.planning_time, peak_force=log.peak_force, mean_force=log.mean_force,
                   contact_time=log.contact_time)
    for name in ("plan", "food", "mouth"):
        if getattr(log, name) is not None:
            setattr(m, name, getattr(log, name))
    for stage in (Stage.PERCEIVE, Stage.PLAN, Stage.EXECUTE, Stage.BITE, Stage.BACK_OUT):
        name = "bite_duration" if stage == Stage.BITE else f"{stage.value}_duration"
        setattr(m, name, float(d.get(stage.value, 0.0)))
    return m


class FeedingCoordinator(Node):
    def __init__(self, **kwargs):
        super().__init__(fcp.NODE_NAME, **kwargs)
        values = ros_params.declare(self, fcp.SCHEMA)
        self.config, self.settings = fcp.build(values)
        self.add_on_set_parameters_callback(ros_params.on_set_callback(self, fcp.SCHEMA, fcp.build))
        self.add_post_set_parameters_callback(lambda _p: self._reload())
        self.parts = GraphParts(self, self.settings)
        self.calibrated = False
        self.left_at_person = None  # (plan, mouth) of a goal that stopped with the fork at the person
        self._busy = threading.Lock()
        self._server = ActionServer(self, Feed, "/feed", execute_callback=self._execute,
                                    goal_callback=lambda _g: GoalResponse.ACCEPT, cancel_callback=self._on_cancel,
                                    callback_group=MutuallyExclusiveCallbackGroup())

    def _reload(self) -> None:
        self.config, settings = fcp.build(ros_params.current_values(self, fcp.SCHEMA))
        self.parts.s = self.settings = settings

    def _on_cancel(self, _goal_handle) -> CancelResponse:
        """Stop the arm at once; the loop then backs out and ends the goal CANCELED."""
        self.parts.cancel_requested = True
        self.parts.stop_arm()
        self.get_logger().warning("/feed: cancel requested: the arm stops")
        return CancelResponse.ACCEPT

    def _invalid(self, goal) -> str:
        if goal.max_bites > MAX_BITES:
            return f"max_bites: at most {MAX_BITES} (0 = the default {self.config.max_bites}), got {goal.max_bites}"
        if goal.method and goal.method not in fcp.METHODS:
            return f"method: one of {', '.join(fcp.METHODS)} or '' (the node's), got '{goal.method}'"
        for name in ("beta_e", "beta_c", "gamma_c"):
            v = getattr(goal.weights, name)
            if not (math.isfinite(v) and 0.0 <= v <= MAX_WEIGHT):
                return f"weights.{name}: must be finite and in [0, {MAX_WEIGHT:g}] (all zero: the planner's), got {v!r}"
        return ""

    def _execute(self, goal_handle):
        goal = goal_handle.request
        problem = self._invalid(goal)
        if not problem and not self._busy.acquire(blocking=False):
            problem = "another /feed goal is running"
        if problem:
            goal_handle.abort()
            self.get_logger().warning(f"/feed: INVALID: {problem}")
            return Feed.Result(status=int(FeedStatus.INVALID), message=problem, stage="")
        try:
            self.parts.cancel_requested = False
            loop = FeedingLoop(self.parts, self.config, self._reporter(goal_handle), calibrated=self.calibrated,
                               left_at_person=self.left_at_person)
            try:
                w = goal.weights
                weights = (w.beta_e, w.beta_c, w.gamma_c)
                weights = None if weights == (0.0, 0.0, 0.0) else weights
                result = loop.run(int(goal.max_bites), goal.method, weights)
            except Exception as exc:  # a bug must not kill the node: the arm stopped, the goal ABORTED
                self.get_logger().error(f"/feed failed: {exc!r}")
                self.parts.stop_arm()
                result = FeedResult(FeedStatus.ABORTED, f"{loop.stage}: internal error: {exc!r}", loop.stage)
            self.calibrated = loop.calibrated
            self.left_at_person = loop.left_at_person()  # the next goal backs out along it first
        finally:
            self._busy.release()
        if result.status == FeedStatus.ABORTED:
            self.parts.stop_arm()
        text = f"/feed: {result.status.name}: {result.message}"
        if result.status == FeedStatus.SUCCEEDED:
            self.get_logger().info(text)
            goal_handle.succeed()
        elif result.status == FeedStatus.CANCELED:
            self.get_logger().warning(text)
            goal_handle.canceled()
        else:
            self.get_logger().error(text)
            goal_handle.abort()
        return Feed.Result(status=int(result.status), message=result.message, stage=str(result.stage),
                           bites=result.bites, initial_volume=float(result.initial_volume),
                           remaining_volume=float(result.remaining_volume),
                           records=[record_msg(r) for r in result.records])

    def _reporter(self, goal_handle):
        def report(stage: Stage, detail: str, index: int, remaining: float) -> None:
            self.get_logger().info(f"/feed: bite {index}: {stage}{': ' + detail if detail else ''}")
            goal_handle.publish_feedback(Feed.Feedback(bite_index=index, remaining_volume=float(remaining),
                                                       stage=str(stage), detail=detail,
                                                       force=float(self.parts.monitor.latest)))
        return report


def main(args=None) -> None:
    run_node(FeedingCoordinator, fcp.NODE_NAME, fcp.config_yaml, args,
             make_executor=lambda: MultiThreadedExecutor(num_threads=4))


if __name__ == "__main__":
    main()
