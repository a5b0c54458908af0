"""ft_compensator: the F/T sensor's gravity and bias compensation, and its calibration.

    bite-transfer run bite_transfer_control ft_compensator [--ros-args --params-file config/ft_compensator.yaml]
    python -m bite_transfer_control.nodes.ft_compensator --print-config   # the default parameters

In: /ft_sensor/raw (WrenchStamped, sensor frame), /ee_pose (PoseStamped, fork_tip in base), both
best effort.  Out: /ft_sensor/compensated (WrenchStamped in base: the external force [N] and the
torque about the fork tips [N m], stamped as the raw sample; one per raw sample paired with the
/ee_pose stamped nearest it, only while calibrated), /ft_compensator/status (DiagnosticArray,
1 Hz and on change: OK "calibrated" or WARN "uncalibrated: <reason>"), and /cmd_twist
(TwistStamped, base) while the /calibrate_ft action (CalibrateFT) runs.  Parameters:
ft_compensator_params.SCHEMA.  The models are calibration_sequence.py (the motion),
calibration_store.py (the file) and tip_wrench.py (the stream).

One executor thread: the goal's execute callback is a coroutine that awaits a future, the
command timer ticks the calibration state machine and completes the future, so the raw and pose
callbacks keep running.  Measured with the fake hardware on 2 cores: 30-37 % of a core while
streaming (a bare rclpy node with the two subscriptions: 21-25 %), 38-40 % while calibrating;
the MultiThreadedExecutor took 52-54 % and 78-80 %, with 415-459 instead of 473-500 compensated
wrenches a second.  (rclpy's EventsExecutor never answers the action's goals.)
"""

from __future__ import annotations

import math

import numpy as np
from bite_transfer_core.frames import BASE_FRAME
from bite_transfer_core.ros import parameters as ros_params
from bite_transfer_core.ros.cdr import decode_stamped6, encode_stamped6
from bite_transfer_core.ros.main import events_executor, run_node
from bite_transfer_core.ros.qos import LATCHED, best_effort, command
from bite_transfer_core.ros.time import to_seconds
from bite_transfer_core.transforms import quat_to_matrix
from bite_transfer_msgs.action import CalibrateFT
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, TwistStamped, Vector3, WrenchStamped
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.node import Node
from rclpy.task import Future

from bite_transfer_control import calibration_store as store
from bite_transfer_control import ft_compensator_params as fp
from bite_transfer_control.calibration_sequence import CalibrationSequence, Outcome, Status, plan
from bite_transfer_control.ros.fake_hardware_io import stamp_msg
from bite_transfer_control.tip_wrench import PoseHistory, tip_wrench

START_POSE_AGE = 0.2  # [s] a calibration starts from an /ee_pose at most this old ...
START_WAIT = 5.0      # [s] ... waited for this long at most (a node just started may not have one yet)
STATUS_PERIOD = 1.0   # [s]
COMPENSATED_DEADLINE = 0.01  # [s] offered on /ft_sensor/compensated (the raw stream's period x 5)


def _vec(v) -> Vector3:
    return Vector3(x=float(v[0]), y=float(v[1]), z=float(v[2]))


def _fmt(v) -> str:
    return "[" + ", ".join(f"{float(x):.5g}" for x in v) + "]"


class _Run:
    """The goal being executed: its handle, the motion's configuration, when it came, the state
    machine (once a fresh pose is there to start from), the future its coroutine awaits."""

    def __init__(self, goal_handle, config, now: float):
        self.goal_handle, self.config, self.t0 = goal_handle, config, now
        self.seq: CalibrationSequence | None = None
        self.done, self.index = Future(), -1

    def finish(self, outcome: Outcome) -> None:
        if not self.done.done():
            self.done.set_result(outcome)


class FTCompensator(Node):
    def __init__(self, **kwargs):
        super().__init__(fp.NODE_NAME, **kwargs)
        values = ros_params.declare(self, fp.SCHEMA)  # ValueError: the reason
        self.config = cfg = fp.build(values)
        self.add_on_set_parameters_callback(ros_params.on_set_callback(self, fp.SCHEMA, fp.build))
        self.add_post_set_parameters_callback(  # the motion's parameters are read at each goal
            lambda _: setattr(self, "tolerance", float(self.get_parameter("pose_lookup_tolerance").value)))
        self.tolerance = cfg.pose_lookup_tolerance
        self.history = PoseHistory(cfg.pose_history)
        self.counts = {"raw": 0, "compensated": 0, "skipped_no_pose": 0, "bad_poses": 0, "undecodable": 0}
        self.latest_pose: tuple[float, np.ndarray] | None = None
        self.calibration, self.reason = store.load(cfg.calibration_file)
        if self.calibration is None:
            self.get_logger().warning(f"uncalibrated: {self.reason}; no /ft_sensor/compensated until /calibrate_ft")
        else:
            c = self.calibration
            self.get_logger().info(f"calibrated: {self.reason}: mass {c.mass * 1000:.2f} g, force bias "
                                   f"{_fmt(c.force_bias)} N")
        self.run: _Run | None = None
        self.busy = False
        self.comp_pub = self.create_publisher(WrenchStamped, "/ft_sensor/compensated",
                                              best_effort(10, COMPENSATED_DEADLINE))
        self.status_pub = self.create_publisher(DiagnosticArray, "/ft_compensator/status", LATCHED)
        self.twist_pub = self.create_publisher(TwistStamped, "/cmd_twist", command())
        self.create_subscription(WrenchStamped, "/ft_sensor/raw", self._on_raw, best_effort(10), raw=True)
        self.create_subscription(PoseStamped, "/ee_pose", self._on_pose, best_effort(10))
        self.action = ActionServer(self, CalibrateFT, "/calibrate_ft", execute_callback=self._execute,
                                   goal_callback=self._on_goal, cancel_callback=self._on_cancel)
        self.command_timer = self.create_timer(1.0 / cfg.command_rate, self._on_command_tick)
        self.command_timer.cancel()
        self.create_timer(STATUS_PERIOD, self.publish_status)
        self.publish_status()

    # --- the stream -----------------------------------------------------------------------
    def _on_raw(self, data: bytes) -> None:
        """A raw sample's bytes (core ros/cdr.py: no message objects at 500 Hz)."""
        self.counts["raw"] += 1
        run, cal = self.run, self.calibration
        if cal is None and (run is None or run.seq is None):
            return
        try:
            sec, nsec, _, w = decode_stamped6(data)
        except ValueError:
            self.counts["undecodable"] += 1
            return
        force, torque = np.array(w[:3]), np.array(w[3:])
        stamp = sec + nsec * 1e-9
        if run is not None and run.seq is not None:
            run.seq.add_sample(stamp, force, torque)
        if cal is None:
            return
        rot = self.history.nearest(stamp, self.tolerance)
        if rot is None:
            self.counts["skipped_no_pose"] += 1
            return
        f, t = tip_wrench(cal, force, torque, rot, self.config.sensor_offset)  # NaN in, NaN out
        self.comp_pub.publish(encode_stamped6(sec, nsec, BASE_FRAME, (*f.tolist(), *t.tolist())))
        self.counts["compensated"] += 1

    def _on_pose(self, msg: PoseStamped) -> None:
        p, q = msg.pose.position, msg.pose.orientation
        quat = (q.x, q.y, q.z, q.w)
        norm = math.sqrt(sum(x * x for x in quat))
        if not (math.isfinite(norm) and abs(norm - 1.0) < 0.1 and all(map(math.isfinite, (p.x, p.y, p.z)))):
            self.counts["bad_poses"] += 1
            return
        t = np.eye(4)
        t[:3, :3] = quat_to_matrix(np.array(quat))
        t[:3, 3] = (p.x, p.y, p.z)
        stamp = to_seconds(msg.header.stamp)
        self.history.add(stamp, t[:3, :3])
        self.latest_pose = (stamp, t)
        if self.run is not None and self.run.seq is not None:
            self.run.seq.update_pose(stamp, t)

    # --- the action -----------------------------------------------------------------------
    def _on_goal(self, request) -> GoalResponse:
        if self.busy:
            self.get_logger().warning("/calibrate_ft: a calibration is running; the new goal is rejected")
            return GoalResponse.REJECT
        self.busy = True
        return GoalResponse.ACCEPT

    def _on_cancel(self, goal_handle) -> CancelResponse:
        run = self.run
        if run is not None and run.goal_handle.goal_id == goal_handle.goal_id:
            if run.seq is None:
                run.finish(Outcome(Status.CANCELED, "canceled before it started"))
            else:
                run.seq.cancel(self.now(), "canceled")
            self.publish_twist(np.zeros(6))  # stop at once; the timer completes the goal
        return CancelResponse.ACCEPT

    async def _execute(self, goal_handle):
        try:
            outcome = await self._calibrate(goal_handle)
        except Exception as exc:  # noqa: BLE001 - a bad goal never kills the node
            self.get_logger().error(f"/calibrate_ft: {exc!r}")
            outcome = Outcome(Status.ABORTED, f"internal error: {exc}")
        finally:
            self.run, self.busy = None, False
            self.command_timer.cancel()
            self.publish_status()
        result = self._result(outcome)
        {Status.SUCCEEDED: goal_handle.succeed, Status.CANCELED: goal_handle.canceled}.get(
            outcome.status, goal_handle.abort)()
        self.get_logger().info(f"/calibrate_ft {outcome.status.name}: {result.message}")
        return result

    async def _calibrate(self, goal_handle) -> Outcome:
        seq_cfg = fp.sequence_config(ros_params.current_values(self, fp.SCHEMA), goal_handle.request.num_poses)
        if plan(np.eye(3), seq_cfg.num_poses, seq_cfg.tilt)[0] is None:  # a bad set: INVALID before any wait
            return Outcome(Status.INVALID, plan(np.eye(3), seq_cfg.num_poses, seq_cfg.tilt)[1])
        self.run = run = _Run(goal_handle, seq_cfg, self.now())
        self.command_timer.reset()  # the timer starts the sequence from a fresh pose, then ticks it
        outcome = await run.done
        if outcome.status is Status.SUCCEEDED:
            outcome = self._adopt(outcome)
        return outcome

    def _start(self, run: _Run, now: float) -> bool:
        """Start the motion from a fresh pose (False: none yet); an invalid set ends the goal."""
        if self.latest_pose is None or now - self.latest_pose[0] > START_POSE_AGE:
            if now - run.t0 > START_WAIT:
                age = "none" if self.latest_pose is None else f"the latest {now - self.latest_pose[0]:.2f} s old"
                run.finish(Outcome(Status.ABORTED, f"no fresh /ee_pose to start from within {START_WAIT:g} s "
                                   f"({age})"))
            return False
        run.seq = seq = CalibrationSequence(run.config, self.latest_pose[1], now)
        if seq.outcome is not None:
            run.finish(seq.outcome)
            return False
        c = run.config
        self.get_logger().info(f"/calibrate_ft: {seq.num_poses} poses, tilt {c.tilt:g} rad, "
                               f"{'estimating the centre of mass' if c.com is None else 'known lever'}")
        self.publish_status()
        return True

    def _on_command_tick(self) -> None:
        run = self.run
        if run is None or run.done.done():
            self.command_timer.cancel()
            return
        now = self.now()
        if run.seq is None and not self._start(run, now):
            return
        step = run.seq.tick(now)
        self.publish_twist(step.twist)
        if step.pose_index != run.index:
            run.index = step.pose_index
            run.goal_handle.publish_feedback(CalibrateFT.Feedback(
                pose_index=step.pose_index, num_poses=step.num_poses, residual=float(step.residual)))
        if run.seq.outcome is not None:
            self.command_timer.cancel()
            run.finish(run.seq.outcome)

    def _adopt(self, outcome: Outcome) -> Outcome:
        """Save the new calibration and switch to it."""
        path = self.config.calibration_file
        message = outcome.message
        try:
            store.save(path, outcome.calibration)
            message += f"; saved to {path}"
            self.reason = f"calibrated now, saved to {path}"
        except (OSError, ValueError) as exc:
            message += f"; NOT saved ({exc}): it holds until this node stops"
            self.reason = f"calibrated now, not saved: {exc}"
            self.get_logger().error(f"calibration not saved to {path}: {exc}")
        self.calibration = outcome.calibration
        self.publish_status()
        return Outcome(outcome.status, message, outcome.calibration, outcome.duration)

    def _result(self, outcome: Outcome) -> CalibrateFT.Result:
        r = CalibrateFT.Result(status=int(outcome.status), message=outcome.message)
        c = outcome.calibration
        if c is not None:
            r.mass, r.residual = float(c.mass), float(c.residual_force)
            r.center_of_mass, r.force_bias, r.torque_bias = _vec(c.com), _vec(c.force_bias), _vec(c.torque_bias)
        return r

    # --- out ------------------------------------------------------------------------------
    def now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def publish_twist(self, twist) -> None:
        msg = TwistStamped()
        msg.header.stamp = stamp_msg(self.now())
        msg.header.frame_id = BASE_FRAME
        msg.twist.linear = _vec(twist[:3])
        msg.twist.angular = _vec(twist[3:])
        self.twist_pub.publish(msg)

    def publish_status(self) -> None:
        st = DiagnosticStatus(name=fp.NODE_NAME, hardware_id="ft_sensor")
        c = self.calibration
        values = {"file": self.config.calibration_file, "calibrating": str(self.run is not None).lower()}
        if c is None:
            st.level, st.message = DiagnosticStatus.WARN, f"uncalibrated: {self.reason}"
        else:
            st.level, st.message = DiagnosticStatus.OK, "calibrated"
            values.update({"mass": f"{c.mass:.6g}", "com": _fmt(c.com), "force_bias": _fmt(c.force_bias),
                           "torque_bias": _fmt(c.torque_bias), "residual": f"{c.residual_force:.4g}",
                           "residual_torque": f"{c.residual_torque:.4g}", "n_poses": str(c.n_poses),
                           "source": self.reason})
        values.update({k: str(v) for k, v in self.counts.items()})
        st.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        msg = DiagnosticArray(status=[st])
        msg.header.stamp = stamp_msg(self.now())
        self.status_pub.publish(msg)

    def destroy_node(self) -> None:
        if self.run is not None:
            self.publish_twist(np.zeros(6))
        self.action.destroy()
        super().destroy_node()


def main(args=None) -> None:
    run_node(FTCompensator, fp.NODE_NAME, fp.config_yaml, args, make_executor=events_executor)


if __name__ == "__main__":
    main()
