"""web_app: the page for the person being fed and their caregiver (issue 16).

    bite-transfer run bite_transfer_bringup web_app [--ros-args -p port:=8080 -p host:=127.0.0.1 -p token:=T]
    python -m bite_transfer_bringup.nodes.web_app --print-config   # the default parameters

Serves one page (web/server.py: Starlette on uvicorn, default http://127.0.0.1:8080/) that shows,
live, the camera with the detected mouth and food drawn on it, the feed's stage, bites and food
left (any /feed goal's feedback, /feed/_action/feedback), the last plan's costs (/bite_plan), the
compensated force of the last 10 s with the dead band and the hard limit, and the watchdog's
state with its reason.  The page may only: start a feed (method, bites, the comfort/efficiency
preference: web/commands.py), take one bite, stop (/watchdog/estop, then cancel the feed) and
reset after a fault (/watchdog/reset).  Parameters: web_app_params.SCHEMA.
"""

from __future__ import annotations

import math
import threading
import time

import cv2
import numpy as np
from bite_transfer_core.ros import parameters as ros_params
from bite_transfer_core.ros.cdr import decode_stamped6
from bite_transfer_core.ros.main import run_node
from bite_transfer_core.ros.polling import PolledSubscription
from bite_transfer_core.ros.qos import IMAGES, LATCHED, best_effort
from bite_transfer_core.transforms import pose_to_matrix
from bite_transfer_msgs.action import Feed
from bite_transfer_msgs.msg import BitePlan, FoodGeometry, MouthState
from bite_transfer_msgs.srv import SetFood
from bite_transfer_perception.camera_extrinsics import t_base_camera
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped, TwistStamped, WrenchStamped
from rclpy.action import ActionClient
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, Image
from std_srvs.srv import Trigger

from bite_transfer_bringup import web_app_params as wp
from bite_transfer_bringup.web.commands import Command
from bite_transfer_bringup.web.server import ServerConfig, WebServer
from bite_transfer_bringup.web.state import PageState, food_overlay, mouth_overlay

LEVELS = {DiagnosticStatus.OK: "OK", DiagnosticStatus.WARN: "WARN", DiagnosticStatus.ERROR: "FAULT",
          DiagnosticStatus.STALE: "STALE"}
FORCE_PLOT_RATE = 50.0  # [Hz] force samples kept for the plot
BASE_FRAMES = ("base", "panda_link0")


def matrix(pose) -> np.ndarray:
    p, o = pose.position, pose.orientation
    return pose_to_matrix([p.x, p.y, p.z], [o.x, o.y, o.z, o.w])


def wait_future(future, timeout: float):
    """The future's result within ``timeout`` s, or None (the executor completes it in its thread)."""
    done = threading.Event()
    future.add_done_callback(lambda _f: done.set())
    return future.result() if done.wait(timeout) else None


class WebApp(Node):
    def __init__(self, **kwargs):
        super().__init__(wp.NODE_NAME, **kwargs)
        v = ros_params.declare(self, wp.SCHEMA)  # ValueError: the reason
        self.add_on_set_parameters_callback(ros_params.on_set_callback(self, wp.SCHEMA))
        self.state = PageState(v["dead_band"], v["hard_limit"], v["force_window"])
        self._latest: dict = {}
        self._goal = None  # the handle of the feed this node started
        self._lock = threading.Lock()
        self._last_force = self._last_frame = -math.inf
        for topic, typ, qos in (("/camera/camera_info", CameraInfo, IMAGES),
                                ("/mouth_state", MouthState, best_effort(5)),
                                ("/food_geometry", FoodGeometry, LATCHED)):
            self.create_subscription(typ, topic, self._keep(topic), qos)
        # (reliable as the camera offers it, core ros/qos.IMAGES: a best-effort reader got no frame at all here,
        # the 230 kB frames being fragments on the wire)
        self.create_subscription(Image, "/camera/color/image_raw", self._on_image, IMAGES)
        self.create_subscription(DiagnosticArray, "/watchdog/status", self._on_watchdog, best_effort(5))
        self.create_subscription(BitePlan, "/bite_plan", self._on_plan, LATCHED)
        self.create_subscription(Feed.Impl.FeedbackMessage, "/feed/_action/feedback", self._on_feedback, 10)
        # (only the latest pose and twist are shown: a history of one, so a 20 Hz drain takes one message, not the
        # 25 of a 500 Hz stream: with 50, the pose's deserialisation was the node's largest holder of the GIL that
        # the server's thread needs to read a STOP)
        self._pose = PolledSubscription(self, PoseStamped, "/ee_pose", best_effort(1))
        self._force = PolledSubscription(self, WrenchStamped, "/ft_sensor/compensated", best_effort(1000), raw=True)
        self._twist = PolledSubscription(self, TwistStamped, "/cmd_twist", best_effort(1), raw=True)
        self.create_timer(0.05, self._drain)
        self._feed = ActionClient(self, Feed, "/feed")
        self._estop = self.create_client(Trigger, "/watchdog/estop")
        self._reset = self.create_client(Trigger, "/watchdog/reset")
        self._set_food = self.create_client(SetFood, v["food_service"]) if v["food_service"] else None
        self.create_timer(1.0, self._check_food_service)
        cfg = ServerConfig(v["host"], v["port"], v["token"], v["stop_on_disconnect"], v["update_rate"],
                           v["camera_rate"], v["server_priority"], v["disconnect_timeout"])
        self.server = WebServer(self.state, self, cfg, log=self.get_logger().warning)
        self.port = port = self.server.start()  # ValueError: the address is taken or not this machine's
        if not wp.loopback(v["host"]) and not v["token"]:
            self.get_logger().warning(f"serving on {v['host']} beyond loopback WITHOUT a token: anyone who reaches "
                                      "this address can start and stop the arm; set the token parameter")
        self.get_logger().info(f"the page: http://{v['host']}:{port}/{'?token=...' if v['token'] else ''}")

    # ---- the graph -> PageState
    def _keep(self, topic: str):
        def keep(msg) -> None:
            self._latest[topic] = (time.monotonic(), msg)
        return keep

    def _on_image(self, msg: Image) -> None:
        v = ros_params.current_values(self, wp.SCHEMA)
        now = time.monotonic()
        if not self.state.viewers or now - self._last_frame < 1.0 / v["camera_rate"]:
            return  # (no page open, or a frame sent not long ago: no JPEG to make)
        self._last_frame = now
        if msg.encoding not in ("rgb8", "bgr8") or msg.width * msg.height * 3 != len(msg.data):
            return
        img = np.frombuffer(bytes(msg.data), np.uint8).reshape(msg.height, msg.width, 3)
        ok, jpeg = cv2.imencode(".jpg", img[:, :, ::-1] if msg.encoding == "rgb8" else img,
                                [cv2.IMWRITE_JPEG_QUALITY, int(v["jpeg_quality"])])
        if ok:
            self.state.set_frame(jpeg.tobytes(), msg.width, msg.height, self._overlay(v), time.monotonic())

    def _overlay(self, v: dict) -> dict:
        """The mouth and the food on the image, where they are known (K from /camera/camera_info)."""
        now, out = time.monotonic(), {"mouth": None, "food": None}
        info = self._latest.get("/camera/camera_info")
        if info is None:
            return out
        K, T_bc = np.array(info[1].k, float).reshape(3, 3), t_base_camera(v)
        mouth = self._latest.get("/mouth_state")
        if mouth and now - mouth[0] < 1.0 and mouth[1].detected and mouth[1].header.frame_id in BASE_FRAMES:
            out["mouth"] = mouth_overlay(matrix(mouth[1].pose), mouth[1].width, mouth[1].height, K, T_bc)
        food, fork = self._latest.get("/food_geometry"), self._latest.get("/ee_pose")
        if food and fork and food[1].mesh.vertices:
            pts = np.array([[p.x, p.y, p.z] for p in food[1].mesh.vertices], float)
            T = matrix(fork[1].pose) @ matrix(food[1].pose_on_fork)
            out["food"] = food_overlay(pts @ T[:3, :3].T + T[:3, 3], K, T_bc)
        return out

    def _drain(self) -> None:
        poses = self._pose.take_all()
        if poses:
            self._latest["/ee_pose"] = (time.monotonic(), poses[-1])
        for data, t in self._force.take_timed():
            if t - self._last_force >= 1.0 / FORCE_PLOT_RATE:
                try:
                    self.state.add_force(t, float(np.linalg.norm(decode_stamped6(data)[3][:3])))
                    self._last_force = t
                except ValueError:
                    pass
        twists = self._twist.take_timed()
        if twists:
            try:
                self.state.set_twist(float(np.linalg.norm(decode_stamped6(twists[-1][0])[3][:3])), twists[-1][1])
            except ValueError:
                pass

    def _food_ready(self) -> bool:
        return self._set_food is not None and self._set_food.service_is_ready()

    def _check_food_service(self) -> None:
        self.state.set_food_choice(self._food_ready())

    def _on_watchdog(self, msg: DiagnosticArray) -> None:
        for st in msg.status:
            if st.name == "watchdog":
                self.state.set_watchdog(LEVELS.get(st.level, "UNKNOWN"), st.message.replace("\n", "; "),
                                        time.monotonic())

    def _on_plan(self, msg: BitePlan) -> None:
        self.state.set_plan(msg.method, msg.comfort_cost, msg.efficiency_cost, msg.distance_cost, msg.total_cost,
                            msg.planning_time)

    def _on_feedback(self, msg) -> None:
        fb = msg.feedback
        self.state.set_feedback(fb.stage, fb.detail, fb.bite_index, fb.remaining_volume, bytes(msg.goal_id.uuid))

    # ---- the page's commands (called from the server's worker threads)
    def on_command(self, cmd: Command) -> tuple[bool, str]:
        try:
            if cmd.type == "stop":
                return self.finish_stop(self.send_stop())
            if cmd.type == "reset":
                return self._call(self._reset, "/watchdog/reset", 3.0)
            return self._start(cmd)
        except Exception as exc:  # a command must never take the node down
            self.get_logger().error(f"{cmd.type} failed: {exc!r}")
            return False, f"{cmd.type}: internal error: {exc}"

    def send_stop(self) -> tuple:
        """The e-stop request and the feed's cancel, sent at once on the caller's thread (the server
        calls it in its event loop as the command comes: a worker thread took 150 ms to start on two
        loaded cores); what :meth:`finish_stop` waits on.  Never blocks."""
        t_in = time.time()
        if not self._estop.service_is_ready():
            return None, t_in
        future = self._estop.call_async(Trigger.Request())
        with self._lock:
            goal = self._goal
        if goal is not None:
            goal.cancel_goal_async()
        return future, t_in

    def finish_stop(self, sent: tuple) -> tuple[bool, str]:
        """The watchdog's answer to :meth:`send_stop`'s request (within 1 s): (ok, message)."""
        future, t_in = sent
        if future is None:
            return False, "stop: the watchdog's /watchdog/estop is not available: use the hardware e-stop"
        res = wait_future(future, 1.0)
        # (the command's arrival on the wall clock and the answer's delay: a slow stop is then placed
        # between the page, this node and the watchdog from the logs)
        self.get_logger().warning(f"STOP from the page: {res.message if res else 'no answer within 1 s'} (sent at "
                                  f"{t_in:.3f}, answered after {(time.time() - t_in) * 1e3:.0f} ms)")
        return (True, f"stopped: {res.message}") if res is not None else (False, "stop: no answer within 1 s")

    def _call(self, client, name: str, timeout: float) -> tuple[bool, str]:
        if not client.service_is_ready():
            return False, f"{name} is not available"
        res = wait_future(client.call_async(Trigger.Request()), timeout)
        return (False, f"{name}: no answer within {timeout:g} s") if res is None else (bool(res.success), res.message)

    def _start(self, cmd: Command) -> tuple[bool, str]:
        if self.state.snapshot()["feed"]["active"]:
            return False, "a feed is running: stop it first"
        if cmd.food and not self._food_ready():
            return False, ("food: no food service (food_service parameter): on a real arm, put the food on the "
                           "fork and start with \"the food on the fork\"")
        if not self._feed.server_is_ready():
            return False, "the feeding coordinator's /feed is not available"
        food = ""
        if cmd.food:
            ok, food = self._put_food(cmd.food)
            if not ok:
                return False, food
        goal = Feed.Goal(max_bites=cmd.max_bites, method=cmd.method)
        goal.weights.beta_e, goal.weights.beta_c, goal.weights.gamma_c = cmd.weights
        handle = wait_future(self._feed.send_goal_async(goal), 5.0)
        if handle is None or not handle.accepted:
            return False, "the feed was not accepted"
        with self._lock:
            self._goal = handle
        self.state.start_feed()
        handle.get_result_async().add_done_callback(lambda f, h=handle: self._on_result(f, bytes(h.goal_id.uuid)))
        w = ", ".join(f"{x:.3g}" for x in cmd.weights)
        return True, f"feeding{' ' + food if food else ''}: {cmd.max_bites} bite(s), method {cmd.method}, " \
                     f"weights ({w})"

    def _put_food(self, food_type: str) -> tuple[bool, str]:
        """A whole ``food_type`` on the fork at its usual pose (fake_hardware's food_service): (ok, what)."""
        from bite_transfer_control.sim.scene_render import default_t_fork_food
        from bite_transfer_core.geometry.foods import make_food
        from bite_transfer_core.ros.messages import pose_msg

        req = SetFood.Request(food_type=food_type)
        req.pose_on_fork = pose_msg(default_t_fork_food(make_food(food_type).extents))
        res = wait_future(self._set_food.call_async(req), 5.0)
        if res is None:
            return False, "food: no answer from the food service within 5 s"
        if res.status != SetFood.Response.SUCCESS:
            return False, f"food: {res.message}"
        return True, res.message

    def _on_result(self, future, goal: bytes) -> None:
        r = future.result().result
        names = {Feed.Result.SUCCEEDED: "SUCCEEDED", Feed.Result.ABORTED: "ABORTED", Feed.Result.CANCELED: "CANCELED",
                 Feed.Result.INVALID: "INVALID"}
        with self._lock:
            self._goal = None
        self.state.set_result(names.get(r.status, str(r.status)), r.message, r.bites, r.remaining_volume,
                              r.initial_volume, goal)

    def destroy_node(self) -> None:
        self.server.stop()
        super().destroy_node()


def main(args=None) -> None:
    # (one executor thread: the page's commands wait for their futures in the server's threads, and
    # rclpy's MultiThreadedExecutor holds the GIL so much that the server's thread then starves)
    run_node(WebApp, wp.NODE_NAME, wp.config_yaml, args)


if __name__ == "__main__":
    main()
