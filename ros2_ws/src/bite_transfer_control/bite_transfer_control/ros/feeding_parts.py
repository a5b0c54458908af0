"""The graph as the feeding loop uses it (feeding.Parts), over the feeding_coordinator's node.

Clients of /calibrate_ft (CalibrateFT), /perceive_food (PerceiveFood), /plan_bite (PlanBite),
/execute_bite (ExecuteBite) and /watchdog/reset (Trigger); readers (polled, core ros/polling.py) of
/mouth_state, /joint_states, /ee_pose and /ft_sensor/compensated (CDR bytes, core ros/cdr.py, into
the loop's ForceMonitor at every step of a wait), and of the person's bite events.  Every request
is sent from a one-shot timer in the clients' own
callback group and waited for with a bound: rclpy's ActionClient records a goal's future after
sending it, so a goal sent from another thread can have its answer dropped (perception node, issue
12).  A failure is :class:`feeding.PartFailed` with the part's own status name and message.
"""

from __future__ import annotations

import threading
import time

import numpy as np
from bite_transfer_core.ros.cdr import decode_stamped6
from bite_transfer_core.ros.messages import pose_msg
from bite_transfer_core.ros.polling import PolledSubscription
from bite_transfer_core.ros.qos import best_effort
from bite_transfer_core.transforms import pose_to_matrix
from bite_transfer_msgs.action import CalibrateFT, ExecuteBite
from bite_transfer_msgs.msg import BiteEvent, BitePlan, MouthState
from bite_transfer_msgs.srv import PerceiveFood, PlanBite
from geometry_msgs.msg import PoseStamped, WrenchStamped
from rclpy.action import ActionClient
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.qos import QoSProfile
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from bite_transfer_control.feeding import Canceled, Food, ForceMonitor, PartFailed, back_out_path

WAIT_STEP = 0.02  # [s] how often a wait looks at the cancel flag
MAX_HOLD = 60.0   # [s] the follower's longest hold at the goal (ExecuteBite hold_duration)
HOLD_MARGIN = 2.0  # [s] the hold outlasts the bite's wait by this (the coordinator ends it first)
BACK_OUT_SETTLE = 0.2  # [s] a refused back-out waits this long for a fresh /ee_pose, then goes base-fixed


def status_name(interface, value: int) -> str:
    """The name of a status constant of a generated message class (e.g. PlanBite.Response)."""
    for name in dir(interface):
        if name.isupper() and not name.startswith("_") and getattr(interface, name) == value:
            return name
    return f"STATUS_{value}"


def matrix_of(pose) -> np.ndarray:
    p, o = pose.position, pose.orientation
    return pose_to_matrix(np.array([p.x, p.y, p.z]), np.array([o.x, o.y, o.z, o.w]))


class GraphParts:
    """feeding.Parts on ``node`` with the node's Settings ``s``."""

    def __init__(self, node, settings):
        self.node, self.s = node, settings
        self.clients = MutuallyExclusiveCallbackGroup()
        sensors = ReentrantCallbackGroup()
        self.calibrate_client = ActionClient(node, CalibrateFT, "/calibrate_ft", callback_group=self.clients)
        self.execute_client = ActionClient(node, ExecuteBite, "/execute_bite", callback_group=self.clients)
        self.perceive_client = node.create_client(PerceiveFood, "/perceive_food", callback_group=self.clients)
        self.plan_client = node.create_client(PlanBite, "/plan_bite", callback_group=self.clients)
        self.reset_client = node.create_client(Trigger, "/watchdog/reset", callback_group=self.clients)
        # polled (core ros/polling.py): no Python callback per message of the 100 Hz streams while
        # the node waits (with callbacks the idle node took a fifth of a core from the graph)
        self._latest: dict[str, tuple[float, object]] = {}
        self._detected_mouth = None  # the last /mouth_state that said detected (any age)
        self._readers = {topic: PolledSubscription(node, typ, topic, best_effort(1)) for topic, typ in
                         (("/mouth_state", MouthState), ("/joint_states", JointState), ("/ee_pose", PoseStamped))}
        self._bites: list[float] = []  # arrival times of the person's bite events
        if settings.bite_event_topic:
            node.create_subscription(BiteEvent, settings.bite_event_topic,
                                     lambda _m: self._bites.append(time.monotonic()), QoSProfile(depth=10),
                                     callback_group=sensors)
        self.monitor = ForceMonitor(settings.contact_force)
        # drained by the loop's waits (every WAIT_STEP), not by a timer of its own
        self._force = PolledSubscription(node, WrenchStamped, "/ft_sensor/compensated", best_effort(100), raw=True)
        self.cancel_requested = False
        self._active = None  # the running ExecuteBite goal's handle
        self._holding = None  # (handle, {"f": its result future}, the timer's (timer, box, event)) while held
        self._at_goal = threading.Event()
        self._transfer_start = 0.0  # [s, monotonic] the last transfer's start

    # --- the readers --------------------------------------------------------------------
    def latest(self, topic: str, max_age: float):
        """The newest message of ``topic`` that arrived within ``max_age`` [s], or None."""
        taken = self._readers[topic].take_timed()
        if taken:
            msg, arrival = taken[-1]
            self._latest[topic] = (arrival, msg)
            if topic == "/mouth_state":
                self._detected_mouth = next((m for m, _ in reversed(taken) if m.detected), self._detected_mouth)
        got = self._latest.get(topic)
        return got[1] if got is not None and time.monotonic() - got[0] <= max_age else None

    def drain_force(self) -> None:
        """Feed the compensated wrenches that came since the last call to the ForceMonitor."""
        for data, arrival in self._force.take_timed():
            try:
                _, _, _, values = decode_stamped6(data)
            except ValueError:
                continue
            self.monitor.add(arrival, values[:3])

    # --- sending and waiting ------------------------------------------------------------
    def _on_group(self, fn):
        """fn() run from a one-shot timer of the clients' group; an Event and a box with its future."""
        box, done = {}, threading.Event()

        def fire() -> None:
            timer.cancel()
            future = fn()
            box["future"] = future
            future.add_done_callback(lambda _f: done.set())
        # (created stopped and started once named: a started one fired on the executor's thread before
        # create_timer returned, and fire() found no ``timer``: a NameError that ended the node's spin, seen
        # once in a calibration that then waited its 180 s)
        timer = self.node.create_timer(0.0, fire, callback_group=self.clients, autostart=False)
        timer.reset()
        return timer, box, done

    def _wait(self, fn, timeout: float, what: str, cancelable: bool = True):
        """The result of the future fn() returns; PartFailed("TIMEOUT") after ``timeout`` [s]; Canceled on
        a cancel (when ``cancelable``)."""
        timer, box, done = self._on_group(fn)
        try:
            end = time.monotonic() + timeout
            while not done.wait(WAIT_STEP):
                self.drain_force()
                if cancelable and self.cancel_requested:
                    raise Canceled()
                if time.monotonic() > end:
                    raise PartFailed("TIMEOUT", f"{what}: no answer within {timeout:g} s")
            return box["future"].result()
        finally:
            self.node.destroy_timer(timer)

    def _server(self, client, what: str) -> None:
        ready = client.wait_for_server if isinstance(client, ActionClient) else client.wait_for_service
        if not ready(timeout_sec=self.s.server_timeout):
            raise PartFailed("NO_SERVER", f"no {what} within {self.s.server_timeout:g} s")

    def _goal(self, client, goal, timeout: float, what: str, track: bool = False, until=None):
        """Send an action goal and wait for its result (the result message).  ``until``: a
        threading.Event the goal's feedback sets (e.g. "holding at the goal"): then return None
        once it is set, the goal left running (tracked) for ``_release``."""
        self._server(client, what)
        feedback = None if until is None else self._on_feedback
        handle = self._wait(lambda: client.send_goal_async(goal, feedback_callback=feedback), self.s.server_timeout,
                            what, cancelable=False)
        if handle is None or not handle.accepted:
            raise PartFailed("REJECTED", f"{what} refused the goal (busy?)")
        if track:
            self._active = handle
        kept = False
        try:
            if until is None:
                return self._wait(handle.get_result_async, timeout, what, cancelable=False).result
            box = {}
            self._holding = (handle, box, self._on_group(lambda: box.setdefault("f", handle.get_result_async())))
            end = time.monotonic() + timeout
            while not until.wait(WAIT_STEP):
                self.drain_force()
                if "f" in box and box["f"].done():
                    self.node.destroy_timer(self._holding[2][0])
                    self._holding = None
                    return box["f"].result().result
                if time.monotonic() > end:
                    raise PartFailed("TIMEOUT", f"{what}: not at the goal within {timeout:g} s")
            kept = True
            return None
        except PartFailed:
            self.stop_arm()
            raise
        finally:
            if not kept:
                self._active = None

    def _on_feedback(self, msg) -> None:
        if msg.feedback.holding:
            self._at_goal.set()

    def _held_result(self):
        """The held goal's result message once it ended, else None."""
        if self._holding is None:
            return None
        _, box, _ = self._holding
        f = box.get("f")
        return f.result().result if f is not None and f.done() else None

    def _release(self) -> None:
        """End the hold at the goal (cancel it) and wait for its result; PartFailed when it had ended
        with a failure (e.g. ABORTED_FORCE: the person pushed on the fork)."""
        if self._holding is None:
            return
        handle, box, (timer, _, _) = self._holding
        try:
            res = self._held_result()
            if res is None:
                self._on_group(handle.cancel_goal_async)
                end = time.monotonic() + self.s.server_timeout
                while (res := self._held_result()) is None:
                    if time.monotonic() > end:
                        raise PartFailed("TIMEOUT", f"/execute_bite: the hold did not end within "
                                                    f"{self.s.server_timeout:g} s of its cancel")
                    self.drain_force()
                    time.sleep(WAIT_STEP)
            if res.status not in (ExecuteBite.Result.SUCCEEDED, ExecuteBite.Result.CANCELED):
                raise PartFailed(status_name(ExecuteBite.Result, res.status), f"at the goal: {res.message}")
        finally:
            self.node.destroy_timer(timer)
            self._holding, self._active = None, None

    def stop_arm(self) -> None:
        """Cancel the running /execute_bite goal, if any (the follower stops the arm at once)."""
        handle = self._active
        if handle is not None:
            self._on_group(handle.cancel_goal_async)

    # --- feeding.Parts --------------------------------------------------------------------
    def canceled(self) -> bool:
        return self.cancel_requested

    def force_monitor(self) -> ForceMonitor:
        return self.monitor

    def reset_watchdog(self) -> None:
        self._server(self.reset_client, "/watchdog/reset (watchdog)")
        res = self._wait(lambda: self.reset_client.call_async(Trigger.Request()), self.s.server_timeout,
                         "/watchdog/reset (watchdog)")
        if not res.success:
            raise PartFailed("WATCHDOG_FAULT", res.message)
        time.sleep(0.1)  # (the follower hears the cleared status at the watchdog's next publish)

    def calibrate(self) -> str:
        res = self._goal(self.calibrate_client, CalibrateFT.Goal(num_poses=self.s.calibration_poses),
                         self.s.calibrate_timeout, "/calibrate_ft (ft_compensator)")
        if res.status != CalibrateFT.Result.SUCCEEDED:
            raise PartFailed(status_name(CalibrateFT.Result, res.status), res.message)
        return f"payload {res.mass * 1e3:.1f} g, residual {res.residual:.3f} N"

    def perceive(self, bite_mouth: PoseStamped | None = None) -> Food | None:
        self._server(self.perceive_client, "/perceive_food (food_perception)")
        req = PerceiveFood.Request(num_views=self.s.perception_views)
        if bite_mouth is not None:
            req.bite_mouth = bite_mouth
        res = self._wait(lambda: self.perceive_client.call_async(req), self.s.perceive_timeout,
                         "/perceive_food (food_perception)")
        if res.status == PerceiveFood.Response.NO_FOOD_DETECTED:
            return None
        if res.status != PerceiveFood.Response.SUCCESS:
            raise PartFailed(status_name(PerceiveFood.Response, res.status), res.message)
        return Food(res.food, float(res.food.volume))

    def mouth(self):
        end = time.monotonic() + self.s.mouth_timeout
        while time.monotonic() < end:
            if self.cancel_requested:
                raise Canceled()
            m = self.latest("/mouth_state", self.s.mouth_max_age)
            if m is not None and m.detected:
                return m
            time.sleep(WAIT_STEP)
        raise PartFailed("MOUTH_NOT_DETECTED", f"no detected mouth on /mouth_state younger than "
                         f"{self.s.mouth_max_age:g} s within {self.s.mouth_timeout:g} s")

    def plan(self, food: Food, mouth, seed: int, method: str, weights=None):
        start = self.latest("/joint_states", 1.0)
        if start is None:
            raise PartFailed("NO_JOINT_STATES", "no /joint_states within 1 s: the arm's configuration is unknown")
        self._server(self.plan_client, "/plan_bite (planner)")
        req = PlanBite.Request(food=food.msg, mouth=mouth, start=start, method=method, seed=seed,
                               timeout=self.s.plan_timeout)
        if weights is not None:
            req.weights.beta_e, req.weights.beta_c, req.weights.gamma_c = (float(w) for w in weights)
        res = self._wait(lambda: self.plan_client.call_async(req), self.s.plan_timeout + 10.0, "/plan_bite (planner)")
        if res.status != PlanBite.Response.SUCCESS:
            raise PartFailed(status_name(PlanBite.Response, res.status), res.message)
        return res.plan

    def _follow(self, plan: BitePlan, mouth, base_frame: bool, what: str, hold: float = 0.0) -> None:
        goal = ExecuteBite.Goal(plan=plan, mouth=mouth, base_frame=base_frame, hold_duration=hold,
                                max_linear_speed=self.s.max_linear_speed)
        self._at_goal.clear()
        res = self._goal(self.execute_client, goal, self.s.execute_timeout, what, track=True,
                         until=self._at_goal if hold > 0 else None)
        if res is None:  # holding at the goal
            return
        if res.status == ExecuteBite.Result.CANCELED and self.cancel_requested:
            raise Canceled()
        if res.status != ExecuteBite.Result.SUCCEEDED:
            raise PartFailed(status_name(ExecuteBite.Result, res.status), res.message)

    def execute(self, plan, mouth) -> None:
        self._transfer_start = time.monotonic()  # (the person may bite before the goal's result is in)
        # held at the goal (relative to the mouth) through the bite's wait, released by back_out
        hold = min(MAX_HOLD, self.s.bite_timeout + self.s.after_bite + HOLD_MARGIN) if self.s.hold_at_goal else 0.0
        self._follow(plan, mouth, False, "/execute_bite (trajectory_follower)", hold=hold)

    def wait_bite(self, mouth, timeout: float) -> bool:
        t0 = time.monotonic()
        since = self._transfer_start  # a bite event since the transfer began counts
        while time.monotonic() - t0 < timeout:
            if self.cancel_requested:
                raise Canceled()
            self.drain_force()
            self.latest("/mouth_state", 0.0)  # (keeps the last detected mouth: bite_mouth)
            if self.monitor.pull > self.s.pull_force or any(t >= since for t in self._bites):
                return True
            res = self._held_result()
            if res is not None and res.status not in (ExecuteBite.Result.SUCCEEDED, ExecuteBite.Result.CANCELED):
                self._release()  # raises PartFailed with the follower's status
            time.sleep(WAIT_STEP)
        return False

    def bite_mouth(self, mouth) -> PoseStamped | None:
        """The mouth frame at the bite in fork_tip: the last detected mouth (the plan's ``mouth`` when
        none came since; the food in the mouth hides it) relative to the fork now; None without a fork pose."""
        fork = self.latest("/ee_pose", 0.5)
        if fork is None:
            return None
        self.latest("/mouth_state", 0.0)
        seen = self._detected_mouth if self._detected_mouth is not None else mouth
        out = PoseStamped()
        out.header.frame_id = "fork_tip"
        out.pose = pose_msg(np.linalg.inv(matrix_of(fork.pose)) @ matrix_of(seen.pose))
        return out

    def back_out(self, plan, mouth) -> None:
        """Out along the plan reversed, relative to the mouth (base-fixed when the mouth is lost)."""
        self._release()  # the hold at the goal ends first
        fork = self.latest("/ee_pose", 0.5)
        if fork is None:
            raise PartFailed("NO_EE_POSE", "no /ee_pose within 0.5 s: the fork's pose is unknown")
        now = self.latest("/mouth_state", self.s.mouth_max_age)
        tracked = now is not None and now.detected
        poses = [matrix_of(p) for p in plan.fork_poses]
        T_plan = matrix_of(mouth.pose)
        path = back_out_path(matrix_of(fork.pose), poses, T_plan, matrix_of(now.pose) if tracked else T_plan)
        out = BitePlan(header=plan.header, method="back_out", fork_poses=[pose_msg(t) for t in path])
        self.cancel_requested = False  # (a cancel's back-out must not cancel itself)
        try:
            self._follow(out, mouth, not tracked, "/execute_bite (trajectory_follower, back-out)")
        except PartFailed as exc:
            if exc.status != "INVALID":
                raise
            # The follower found the path's start off the fork (seen once: 39 mm, 30 ms after the
            # hold at the goal ended; the mouth estimate, with the food hiding the lips, or the fork
            # still moving).  Leaving the fork in the mouth is the worst outcome: back out
            # base-fixed from a fresh reading of where the fork is.
            time.sleep(BACK_OUT_SETTLE)
            fork = self.latest("/ee_pose", BACK_OUT_SETTLE)
            if fork is None:
                raise
            path = back_out_path(matrix_of(fork.pose), poses, T_plan, T_plan)
            out = BitePlan(header=plan.header, method="back_out", fork_poses=[pose_msg(t) for t in path])
            self._follow(out, mouth, True, "/execute_bite (trajectory_follower, back-out in base)")
