"""food_perception: /perceive_food (PerceiveFood) estimates the food on the fork from RGB-D views
and publishes /food_geometry (FoodGeometry, transient local).

    bite-transfer run bite_transfer_perception food_perception [--ros-args --params-file F.yaml]
    python -m bite_transfer_perception.nodes.food_perception --print-config    # the parameters
    python -m bite_transfer_perception.nodes.food_perception --print-colours   # config/food_colours.yaml

In: /camera/color/image_raw, /camera/depth/image_raw, /camera/camera_info (paired by stamp,
ros/camera_sync.py), /ee_pose (the fork_tip in base, kept for 5 s to find the fork's pose at
each frame's stamp).  With ``active`` (the default) a request turns the fork about its tines
through the views by sending /execute_bite goals (ExecuteBite, ``base_frame``: the path fixed in
base, no mouth needed) to the trajectory follower, takes one frame per view once the fork has
settled, and turns it back; with ``active:=false`` it fuses the frames that arrive within
``passive_window``.  The algorithms are food_perception.py (segmentation, clouds, the fit).
Every failure is a status with a message (INVALID_REQUEST, NO_FOOD_DETECTED, SENSOR_TIMEOUT,
FAILED), never an exception.  The request runs on its own callback group while the sensors'
callbacks run on another (a MultiThreadedExecutor), so waiting never blocks the streams.
"""

from __future__ import annotations

import sys
import threading
import time

import numpy as np
from bite_transfer_core.frames import BASE_FRAMES
from bite_transfer_core.ros import parameters as ros_params
from bite_transfer_core.ros.main import print_config, run_node
from bite_transfer_core.ros.messages import fill_food_geometry, pose_msg
from bite_transfer_core.ros.qos import LATCHED, best_effort
from bite_transfer_core.ros.time import to_seconds
from bite_transfer_core.transforms import pose_to_matrix
from bite_transfer_msgs.action import ExecuteBite
from bite_transfer_msgs.msg import FoodGeometry
from bite_transfer_msgs.srv import PerceiveFood
from geometry_msgs.msg import PoseStamped
from rclpy.action import ActionClient
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node

from bite_transfer_perception import food_perception_params as fp
from bite_transfer_perception.food_perception import MAX_VIEWS, FoodPerception, PerceiveStatus, face_plane, view_poses
from bite_transfer_perception.food_segmentation import food_colours_yaml
from bite_transfer_perception.point_cloud import PoseHistory
from bite_transfer_perception.ros.camera_sync import CameraSync

SERVER_WAIT = 2.0  # [s] for the follower's action server to answer
POSE_TIMEOUT = 0.5  # [s] an older /ee_pose is no fork pose


class PerceptionError(Exception):
    """A request that ends early: its status and message."""

    def __init__(self, status: PerceiveStatus, message: str):
        super().__init__(message)
        self.status = status


class FoodPerceptionNode(Node):
    def __init__(self, **kwargs):
        super().__init__(fp.NODE_NAME, **kwargs)
        values = ros_params.declare(self, fp.SCHEMA)
        self.config, self.settings = fp.build(values)
        self._prior = None  # (FoodModel, T_fork_food) of the last food perceived: a bite cuts it
        self.add_on_set_parameters_callback(ros_params.on_set_callback(self, fp.SCHEMA, fp.build))
        self.add_post_set_parameters_callback(lambda _p: self._reload())
        sensors = ReentrantCallbackGroup()
        tol = self.settings.pose_tolerance
        self._poses = PoseHistory(horizon=5.0, max_gap=2.0 * tol, max_extrapolation=tol)
        self._pose_lock = threading.Lock()
        self.camera = CameraSync(self, callback_group=sensors)
        self.create_subscription(PoseStamped, "/ee_pose", self._on_pose, best_effort(10), callback_group=sensors)
        self._pub = self.create_publisher(FoodGeometry, "/food_geometry", LATCHED)
        # its own mutually exclusive group, and goals are sent from a callback of that group (_send):
        # sent from the service's thread, a goal's response was once handled before rclpy's ActionClient
        # had recorded the request ("Ignoring unexpected goal response") and the turn was never heard of
        self._follower_group = MutuallyExclusiveCallbackGroup()
        self._follower = ActionClient(self, ExecuteBite, "/execute_bite", callback_group=self._follower_group)
        self.create_service(PerceiveFood, "/perceive_food", self._on_perceive,
                            callback_group=MutuallyExclusiveCallbackGroup())

    def _reload(self) -> None:
        self.config, self.settings = fp.build(ros_params.current_values(self, fp.SCHEMA))

    def _on_pose(self, msg: PoseStamped) -> None:
        if msg.header.frame_id not in BASE_FRAMES:
            return
        p, o = msg.pose.position, msg.pose.orientation
        q = np.array([o.x, o.y, o.z, o.w])
        n = float(np.linalg.norm(q))
        if not 0.9 < n < 1.1:
            return
        with self._pose_lock:
            self._poses.add(to_seconds(msg.header.stamp), pose_to_matrix(np.array([p.x, p.y, p.z]), q / n))

    def _pose_at(self, stamp: float) -> np.ndarray | None:
        with self._pose_lock:
            return self._poses.at(stamp)

    # --- the request ------------------------------------------------------------------
    def _on_perceive(self, request, response):
        t0 = time.monotonic()
        try:
            fit, message = self._perceive(request)
            response.status, response.message = int(PerceiveStatus.SUCCESS), message
            fill_food_geometry(response.food, fit.model, fit.T_fork_food, self.get_clock().now().to_msg(),
                               mass=fit.mass)
            self._pub.publish(response.food)
        except PerceptionError as exc:
            response.status, response.message = int(exc.status), str(exc)
        except Exception as exc:  # a bug must not kill the node: report it as FAILED
            self.get_logger().error(f"/perceive_food failed: {exc!r}")
            response.status, response.message = int(PerceiveStatus.FAILED), f"internal error: {exc!r}"
        text = (f"/perceive_food: {PerceiveStatus(response.status).name} in {time.monotonic() - t0:.1f} s: "
                f"{response.message}")
        if response.status == PerceiveStatus.SUCCESS:  # (an rclpy logger call site keeps one severity)
            self.get_logger().info(text)
        else:
            self.get_logger().warning(text)
        return response

    def _perceive(self, request):
        n = int(request.num_views) or self.settings.num_views
        if not 1 <= n <= MAX_VIEWS:
            raise PerceptionError(PerceiveStatus.INVALID_REQUEST, f"num_views: must be in [0, {MAX_VIEWS}] "
                                  f"(0 = the default {self.settings.num_views}), got {request.num_views}")
        config, s = self.config, self.settings
        bite_plane = self._bite_plane(request.bite_mouth)
        latest = self.camera.wait_newer(-1.0, s.frame_timeout)
        if latest is not None and time.monotonic() - latest.arrival > s.frame_timeout:
            # an old frame: wait the timeout for a newer one (a node at a lower priority than the loops may
            # not have run its camera callbacks for a second; the demo's first request was refused in 0.0 s)
            latest = self.camera.wait_newer(latest.stamp, s.frame_timeout)
        if latest is None or time.monotonic() - latest.arrival > s.frame_timeout:
            raise PerceptionError(PerceiveStatus.SENSOR_TIMEOUT, f"no camera frame (colour, depth and camera_info "
                                  f"of one stamp) in {s.frame_timeout:g} s")
        end = time.monotonic() + s.frame_timeout  # (a node just started may not have heard /ee_pose yet)
        while self._pose_age() > POSE_TIMEOUT and time.monotonic() < end:
            time.sleep(0.02)
        perception = FoodPerception(config, self._prior if s.cut_prior else None, bite_plane)
        if s.active:
            self._active_views(perception, n)
        else:
            self._passive_views(perception, n, latest.stamp)
        outcome = perception.result()
        if outcome.status != PerceiveStatus.SUCCESS:
            raise PerceptionError(outcome.status, outcome.message)
        self._prior = (outcome.fit.model, outcome.fit.T_fork_food)  # what the next bite cuts
        return outcome.fit, outcome.message

    @staticmethod
    def _bite_plane(msg: PoseStamped):
        """The face plane at the last bite (fork_tip), None without one; INVALID_REQUEST for a bad one."""
        if not msg.header.frame_id:
            return None
        if msg.header.frame_id != "fork_tip":
            raise PerceptionError(PerceiveStatus.INVALID_REQUEST, f"bite_mouth.header.frame_id: must be 'fork_tip' "
                                  f"or '' (none), got '{msg.header.frame_id}'")
        p, o = msg.pose.position, msg.pose.orientation
        q = np.array([o.x, o.y, o.z, o.w], dtype=float)
        if not np.all(np.isfinite(q)) or not abs(np.linalg.norm(q) - 1.0) < 1e-3:
            raise PerceptionError(PerceiveStatus.INVALID_REQUEST, "bite_mouth.pose: need a unit quaternion")
        try:
            return face_plane(pose_to_matrix(np.array([p.x, p.y, p.z], dtype=float), q))
        except ValueError as exc:
            raise PerceptionError(PerceiveStatus.INVALID_REQUEST, str(exc)) from exc

    def _view(self, perception: FoodPerception, after: float, timeout: float):
        """Add the first frame stamped after ``after`` [s] whose fork pose is known (a frame older than
        every pose heard, as the first frames of a node just started, is passed over)."""
        end = time.monotonic() + timeout
        while True:
            frame = self.camera.wait_newer(after, max(0.0, end - time.monotonic()))
            if frame is None:
                raise PerceptionError(PerceiveStatus.SENSOR_TIMEOUT, f"no camera frame for {timeout:g} s")
            fork = self._pose_at(frame.stamp)
            wait = time.monotonic() + POSE_TIMEOUT  # the poses after the frame's stamp may still be on their way
            while fork is None and self._poses.newest < frame.stamp and time.monotonic() < wait:
                time.sleep(0.01)
                fork = self._pose_at(frame.stamp)
            if fork is not None or frame.stamp >= self._poses.oldest or time.monotonic() >= end:
                break
            after = frame.stamp
        if fork is None:
            raise PerceptionError(PerceiveStatus.SENSOR_TIMEOUT, f"no /ee_pose within "
                                  f"{self.settings.pose_tolerance:g} s of the frame stamped {frame.stamp:.3f} s")
        try:
            perception.add_view(frame.rgb, frame.depth, frame.K, fork)
        except ValueError as exc:
            raise PerceptionError(PerceiveStatus.FAILED, f"a view could not be used: {exc}") from None
        return frame

    def _passive_views(self, perception: FoodPerception, n: int, after: float) -> None:
        end = time.monotonic() + self.settings.passive_window
        while len(perception.views) < n and time.monotonic() < end:
            try:
                after = self._view(perception, after, max(0.01, end - time.monotonic())).stamp
            except PerceptionError:
                if not perception.views:
                    raise
                break

    def _active_views(self, perception: FoodPerception, n: int) -> None:
        s = self.settings
        start = self._fork_now()
        if not self._follower.wait_for_server(timeout_sec=SERVER_WAIT):
            raise PerceptionError(PerceiveStatus.FAILED, "no /execute_bite server (the trajectory follower) to turn "
                                  "the fork; run it, or set active:=false")
        moved = False
        try:
            for target in view_poses(start, n, s.view_span):
                moved = True
                self._move(self._fork_now(), target)
                time.sleep(s.settle_time)
                self._view(perception, self.get_clock().now().nanoseconds * 1e-9, s.frame_timeout)
        finally:
            if moved:  # back to where the request found the fork, from wherever it is now
                try:
                    self._move(self._fork_now(), start)
                except PerceptionError as exc:
                    self.get_logger().error(f"/perceive_food: the fork could not turn back: {exc}")

    def _pose_age(self) -> float:
        with self._pose_lock:
            newest = self._poses.newest
        return self.get_clock().now().nanoseconds * 1e-9 - newest

    def _fork_now(self) -> np.ndarray:
        with self._pose_lock:
            fork = self._poses.at(self._poses.newest)
        age = self._pose_age()
        if fork is None or age > POSE_TIMEOUT:
            what = "no /ee_pose" if fork is None else f"the latest /ee_pose is {age:.1f} s old"
            raise PerceptionError(PerceiveStatus.SENSOR_TIMEOUT, f"{what}: the fork's pose is unknown")
        return fork

    def _send(self, goal, on_goal):
        """Send ``goal`` from a one-shot timer in the action client's callback group; the timer."""
        def fire():
            timer.cancel()
            self._follower.send_goal_async(goal).add_done_callback(on_goal)
        # (created stopped, started once named: fire() may run on the executor's thread at once)
        timer = self.create_timer(0.0, fire, callback_group=self._follower_group, autostart=False)
        timer.reset()
        return timer

    def _move(self, here: np.ndarray, target: np.ndarray) -> None:
        """Turn the fork from ``here`` to ``target`` (base) through the follower; PerceptionError if it fails."""
        goal = ExecuteBite.Goal(base_frame=True, max_angular_speed=self.settings.view_angular_speed)
        goal.plan.header.frame_id = "base"
        goal.plan.method = "perception_view"
        goal.plan.fork_poses = [pose_msg(here), pose_msg(target)]
        done = threading.Event()
        box = {}

        def on_result(fut):
            box["result"] = fut.result()
            done.set()

        def on_goal(fut):
            handle = fut.result()
            if handle is None or not handle.accepted:
                box["rejected"] = True
                done.set()
                return
            handle.get_result_async().add_done_callback(on_result)

        timer = self._send(goal, on_goal)
        finished = done.wait(self.settings.move_timeout)
        self.destroy_timer(timer)
        if not finished:
            raise PerceptionError(PerceiveStatus.FAILED,
                                  f"the fork's turn did not end in {self.settings.move_timeout:g} s")
        if box.get("rejected"):
            raise PerceptionError(PerceiveStatus.FAILED, "the trajectory follower refused the turn (busy)")
        result = box["result"].result
        if result.status != ExecuteBite.Result.SUCCEEDED:
            raise PerceptionError(PerceiveStatus.FAILED, f"the fork's turn failed (ExecuteBite status "
                                  f"{result.status}): {result.message}")


def main(args=None) -> None:
    argv = sys.argv[1:] if args is None else list(args)
    if argv[:1] == ["--print-colours"]:
        print_config(food_colours_yaml())
        return
    run_node(FoodPerceptionNode, fp.NODE_NAME, fp.config_yaml, args,
             make_executor=lambda: MultiThreadedExecutor(num_threads=3))


if __name__ == "__main__":
    main()
