"""trajectory_follower: the /execute_bite action (ExecuteBite) follows a BitePlan at bounded speed,
re-anchored to the latest /mouth_state (visual servoing), and stops the arm at once on cancel, a
watchdog FAULT or silence, a lost mouth, or a force over the hard limit.

    bite-transfer run bite_transfer_control trajectory_follower [--ros-args --params-file F.yaml]
    python -m bite_transfer_control.nodes.trajectory_follower --print-config

In: /ft_sensor/compensated (each sample clocks the loop), and /ee_pose, /mouth_state,
/watchdog/status, taken from the readers' histories at each tick (core ros/polling.py; the pose's
and the mouth's freshness by their arrival, the watchdog's by its stamp on this node's clock).
Out: /cmd_twist_nominal
(TwistStamped, fork_tip twist in base, one per compensated F/T sample (500 Hz; at most ``rate``)
while a bite runs, and at 100 Hz from a timer when that stream is silent; the admittance controller
turns it into /cmd_twist), /transfer_active (std_msgs/Bool, latched: the watchdog then watches
the mouth), /diagnostics (the loop's achieved rate).  The logic is bite_execution.py; this node
converts messages.  The action runs as a coroutine on the one executor thread: the control
timer ends it by completing a future, so nothing blocks the subscriptions.
"""

from __future__ import annotations

import math
import time

import numpy as np
from bite_transfer_core.frames import BASE_FRAMES
from bite_transfer_core.ros import parameters as ros_params
from bite_transfer_core.ros.cdr import decode_stamped6, encode_stamped6
from bite_transfer_core.ros.main import events_executor, run_node
from bite_transfer_core.ros.messages import diagnostics_msg
from bite_transfer_core.ros.polling import PolledSubscription
from bite_transfer_core.ros.qos import LATCHED, best_effort, command
from bite_transfer_core.ros.time import to_seconds
from bite_transfer_msgs.action import ExecuteBite
from bite_transfer_msgs.msg import MouthState
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped, TwistStamped, WrenchStamped
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.node import Node
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from rclpy.task import Future
from std_msgs.msg import Bool

from bite_transfer_control import trajectory_follower_params as tp
from bite_transfer_control.bite_execution import BiteExecution, Outcome, check_plan, pose_matrices
from bite_transfer_control.rates import RateMeter

SUPERVISION_PERIOD = 0.01  # [s] tick at least this often while a bite runs (the F/T stream silent)
POLL_DEPTH = 20  # messages of a polled stream kept between two ticks


class TrajectoryFollowerNode(Node):
    def __init__(self, **kwargs):
        super().__init__(tp.NODE_NAME, **kwargs)
        values = ros_params.declare(self, tp.SCHEMA)
        self.params, self.limits = tp.build(values)
        self.add_on_set_parameters_callback(ros_params.on_set_callback(self, tp.SCHEMA, tp.build))
        self.add_post_set_parameters_callback(lambda _p: self._reload())
        self.rate = values["rate"]
        self._fork = self._mouth = None  # (T (4, 4), monotonic time)
        self._mouth_seen = -math.inf     # last detected mouth [monotonic s]
        self._mouth_hidden = False       # the latest /mouth_state said "not detected"
        self._mouth_jump = 0.0           # [m] largest mouth step between messages since the last tick
        self._stale_pending = False      # a tick found a stream stale once (see _stale)
        self._watchdog = (False, -math.inf, "")  # (fault, monotonic time, its message)
        self._force = (math.nan, -math.inf)
        self._active = None  # (goal_handle, BiteExecution, Future)
        self._last_tick = None
        self._last_feedback, self._fb_hold, self._watching = 0.0, False, False
        self._max_watchdog_age = 0.0  # [s] the oldest watchdog status a tick saw since the last diagnostics
        self.loop_rate = RateMeter()
        self._poses = PolledSubscription(self, PoseStamped, "/ee_pose", best_effort(POLL_DEPTH))
        self._mouths = PolledSubscription(self, MouthState, "/mouth_state", best_effort(POLL_DEPTH))
        self._statuses = PolledSubscription(self, DiagnosticArray, "/watchdog/status", best_effort(POLL_DEPTH))
        self.create_subscription(WrenchStamped, "/ft_sensor/compensated", self._on_force, qos_profile_sensor_data,
                                 raw=True)
        self.nominal_pub = self.create_publisher(TwistStamped, "/cmd_twist_nominal", command())
        self.active_pub = self.create_publisher(Bool, "/transfer_active", LATCHED)
        self.diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", QoSProfile(depth=10))
        self.active_pub.publish(Bool(data=False))
        self._server = ActionServer(self, ExecuteBite, "/execute_bite", self._execute,
                                    goal_callback=self._on_goal, cancel_callback=lambda _g: CancelResponse.ACCEPT)
        # the loop is clocked by the sensor: a tick per compensated F/T sample (at most ``rate``),
        # and a supervision timer that ticks when the stream is silent, so the checks still run
        self.create_timer(SUPERVISION_PERIOD, self._supervise)
        self.create_timer(1.0, self._diagnostics)

    def _reload(self) -> None:
        self.params, self.limits = tp.build(ros_params.current_values(self, tp.SCHEMA))

    # --- inputs -------------------------------------------------------------------------
    def _drain(self) -> None:
        """Take the poses, mouths and watchdog statuses that came since the last tick."""
        poses = self._poses.take_timed()
        if poses:
            self._on_pose(*poses[-1])
        for msg, arrival in self._mouths.take_timed():
            self._on_mouth(msg, arrival)
        statuses = self._statuses.take_all()
        if statuses:
            self._on_watchdog(statuses[-1])

    def _on_pose(self, msg: PoseStamped, arrival: float) -> None:
        if msg.header.frame_id in BASE_FRAMES:
            self._fork = (pose_matrices([msg.pose])[0], arrival)

    def _on_mouth(self, msg: MouthState, arrival: float) -> None:
        t = pose_matrices([msg.pose])[0]
        if not msg.detected:
            self._mouth_hidden = True
        elif msg.header.frame_id in BASE_FRAMES and np.all(np.isfinite(t)):
            now = arrival
            if self._mouth is not None:
                self._mouth_jump = max(self._mouth_jump, float(np.linalg.norm(t[:3, 3] - self._mouth[0][:3, 3])))
            self._mouth, self._mouth_seen, self._mouth_hidden = (t, now), now, False

    def _on_watchdog(self, msg: DiagnosticArray) -> None:
        """The latest status; its time is its stamp moved to the monotonic clock (age on this node's clock)."""
        age = self.get_clock().now().nanoseconds * 1e-9 - to_seconds(msg.header.stamp)
        for st in msg.status:
            if st.name == "watchdog":
                self._watchdog = (st.level == DiagnosticStatus.ERROR, time.monotonic() - age,
                                  st.message.replace("\n", "; "))

    def _on_force(self, data: bytes) -> None:
        """A compensated sample's bytes (core ros/cdr.py: no message objects at 500 Hz)."""
        now = time.monotonic()
        try:
            fx, fy, fz = decode_stamped6(data)[3][:3]
        except ValueError:
            fx = fy = fz = math.nan  # an unreadable force is no force: the limit check stops the bite
        self._force = (math.sqrt(fx * fx + fy * fy + fz * fz), now)
        if self._active is not None and (self._last_tick is None or now - self._last_tick >= 0.8 / self.rate):
            self._tick()

    def _supervise(self) -> None:
        if self._active is not None and (self._last_tick is None or
                                         time.monotonic() - self._last_tick >= SUPERVISION_PERIOD):
            self._tick()

    def _stale(self, now: float, mouth_needed: bool = True) -> bool:
        """A stream older than its timeout, judged twice: rclpy runs the callbacks found ready in one
        wait as a batch, so after a long callback (or a stall) a tick can run before messages
        already waiting were taken.  The first stale verdict only skips the tick; the next tick
        (2-10 ms later, after a new wait took those messages) decides."""
        lim = self.limits
        stale = (now - self._watchdog[1] > lim.watchdog_timeout or now - self._force[1] > lim.force_timeout
                 or (mouth_needed and now - self._mouth_seen > lim.mouth_timeout))
        if stale and not self._stale_pending:
            self._stale_pending = True
            return True
        self._stale_pending = False
        return False

    # --- the action ---------------------------------------------------------------------
    def _on_goal(self, _request) -> GoalResponse:
        return GoalResponse.REJECT if self._active is not None else GoalResponse.ACCEPT

    def _prepare(self, goal) -> BiteExecution:
        """The execution of a goal; ValueError with the reason to refuse it."""
        self._drain()
        now = time.monotonic()
        if self._fork is None or now - self._fork[1] > tp_value(self, "pose_timeout"):
            raise ValueError("no fresh /ee_pose: the fork's pose is unknown")
        if goal.base_frame:  # a move away from the person: the path is fixed in base, no mouth needed
            if goal.retract_distance != 0.0:
                raise ValueError("retract_distance: must be 0 with base_frame (there is no mouth axis)")
            t_mouth = np.eye(4)
        elif goal.mouth.width > 0:
            if goal.mouth.header.frame_id not in BASE_FRAMES:
                raise ValueError(f"mouth.header.frame_id: '{goal.mouth.header.frame_id}' is not base")
            t_mouth = pose_matrices([goal.mouth.pose])[0]
        elif self._mouth is not None:
            t_mouth = self._mouth[0]
        else:
            raise ValueError("mouth: none in the goal and no detected /mouth_state")
        params = self.params
        for name, v, bound in (("max_linear_speed", goal.max_linear_speed, params.max_linear_speed),
                               ("max_angular_speed", goal.max_angular_speed, params.max_angular_speed)):
            if not (math.isfinite(v) and 0.0 <= v <= bound):
                raise ValueError(f"{name}: must be in [0, {bound:g}] (0 = the default), got {v!r}")
        changes = {k: v for k, v in (("max_linear_speed", goal.max_linear_speed),
                                     ("max_angular_speed", goal.max_angular_speed)) if v > 0}
        if changes:
            params = type(params)(**{**params.__dict__, **changes})
        poses = pose_matrices(goal.plan.fork_poses)
        if len(poses) == 0:
            if goal.retract_distance <= 0:
                raise ValueError("plan.fork_poses: no waypoints (and no retract_distance)")
            return BiteExecution(np.zeros((0, 4, 4)), params, self.limits, goal.retract_distance)
        t_mouth_fork = check_plan(poses, t_mouth, self._fork[0], self.limits)
        return BiteExecution(t_mouth_fork, params, self.limits, goal.retract_distance, base_frame=goal.base_frame,
                             hold_duration=goal.hold_duration)

    async def _execute(self, goal_handle):
        result = ExecuteBite.Result()
        try:
            execution = self._prepare(goal_handle.request)
        except ValueError as exc:
            result.status, result.message = int(Outcome.INVALID), str(exc)
            self.get_logger().warning(f"/execute_bite refused: {exc}")
            goal_handle.abort()
            return result
        done = Future()
        self._mouth_jump, self._fb_hold = 0.0, False
        self._active = (goal_handle, execution, done)
        self._last_tick = None
        self._watching = execution.mouth_watched
        self.active_pub.publish(Bool(data=self._watching))  # the watchdog watches the mouth in a transfer
        outcome, message = await done
        result.status, result.message = int(outcome), message
        result.final_distance = float(execution.final_distance)
        if outcome == Outcome.SUCCEEDED:
            goal_handle.succeed()
        elif outcome == Outcome.CANCELED:
            goal_handle.canceled()
        else:
            goal_handle.abort()
        self.get_logger().info(f"/execute_bite: {outcome.name}: {message}")
        return result

    # --- the control loop ---------------------------------------------------------------
    def _tick(self) -> None:
        if self._active is None:
            return
        goal_handle, execution, done = self._active
        self._drain()
        now = time.monotonic()
        watch = execution.mouth_watched  # in the final approach and the hold the food hides the mouth
        if watch != self._watching:
            self._watching = watch
            self.active_pub.publish(Bool(data=watch))  # the watchdog watches the mouth in a transfer
        if self._stale(now, watch):
            return
        dt = 1.0 / self.rate if self._last_tick is None else min(max(now - self._last_tick, 1e-4), 0.05)
        self._last_tick = now
        self.loop_rate.tick("control")
        fork = self._fork[0] if self._fork is not None else None
        mouth = self._mouth[0] if self._mouth is not None else None
        if execution.base_frame:
            mouth, hidden, self._mouth_seen, self._mouth_jump = np.eye(4), False, now, 0.0
        else:
            hidden = self._mouth_hidden
        if fork is None or mouth is None:
            tick = execution._end(Outcome.MOUTH_LOST if mouth is None else Outcome.ABORTED_WATCHDOG,
                                  "no mouth" if mouth is None else "no fork pose")
        else:
            lost_for = math.inf if hidden else now - self._mouth_seen
            jump, self._mouth_jump = self._mouth_jump, 0.0
            self._max_watchdog_age = max(self._max_watchdog_age, now - self._watchdog[1])
            fault = (self._watchdog[2] or True) if self._watchdog[0] else False  # (its message names the cause)
            tick = execution.tick(fork, mouth, dt, mouth_lost_for=lost_for, mouth_jump=jump,
                                  watchdog_fault=fault, watchdog_age=now - self._watchdog[1],
                                  force=self._force[0], force_age=now - self._force[1],
                                  cancel=goal_handle.is_cancel_requested)
        self._publish(tick.twist)
        if tick.outcome is not None:
            self._active, self._watching = None, False
            self.active_pub.publish(Bool(data=False))
            done.set_result((tick.outcome, tick.message))
        elif (tick.phase == "hold") != self._fb_hold or \
                now - self._last_feedback >= 1.0 / tp_value(self, "feedback_rate"):  # (the hold's start at once)
            self._last_feedback, self._fb_hold = now, tick.phase == "hold"
            f = self._force[0]
            goal_handle.publish_feedback(ExecuteBite.Feedback(progress=float(tick.progress),
                                                              distance_to_goal=float(tick.distance_to_goal),
                                                              force=float(f) if math.isfinite(f) else 0.0,
                                                              holding=tick.phase == "hold"))

    def _publish(self, twist) -> None:
        sec, nsec = self.get_clock().now().seconds_nanoseconds()
        self.nominal_pub.publish(encode_stamped6(sec, nsec, "base", [float(x) for x in twist]))

    def _diagnostics(self) -> None:
        if self._active is None:
            self._drain()
        now = time.monotonic()
        age, self._max_watchdog_age = self._max_watchdog_age, 0.0
        values = {"active": self._active is not None, **self.loop_rate.report(),
                  "largest watchdog status age [ms]": round(age * 1e3, 1),
                  # the inputs' ages now (a node just started: what it has matched yet)
                  "ee_pose age [ms]": round((now - (self._fork[1] if self._fork else -math.inf)) * 1e3, 1),
                  "watchdog status age [ms]": round((now - self._watchdog[1]) * 1e3, 1),
                  "force age [ms]": round((now - self._force[1]) * 1e3, 1)}
        self.diag_pub.publish(diagnostics_msg(tp.NODE_NAME, self.get_clock().now().to_msg(), values))


def tp_value(node: Node, name: str):
    return node.get_parameter(name).value


def main(args=None) -> None:
    run_node(TrajectoryFollowerNode, tp.NODE_NAME, tp.config_yaml, args, make_executor=events_executor)


if __name__ == "__main__":
    main()
