"""What the feeding demo watches on the live graph, and what it writes (summary.json, pictures).

:class:`DemoWatcher` is the demo's node: it records /ee_pose and /ft_sensor/compensated (polled,
core ros/polling.py: no callback per message), the fake hardware's ground truth (/sim/food_geometry,
/sim/bite), the perception outputs (/food_geometry, /mouth_state) and a camera frame when asked
(:meth:`grab_frame`, subscribed only for that moment: the images are 2 MB a frame).
:func:`summary` turns a Feed result and the recordings into the summary's dict; the pictures are
demo_pictures.py.  Units: m, s, N, m^3.
"""

from __future__ import annotations

import math
import threading
import time

import numpy as np
from bite_transfer_core.ros.cdr import decode_stamped6
from bite_transfer_core.ros.polling import PolledSubscription
from bite_transfer_core.ros.qos import IMAGES, LATCHED, best_effort
from bite_transfer_msgs.msg import BiteEvent, FoodGeometry, MouthState
from geometry_msgs.msg import PoseStamped, WrenchStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile
from sensor_msgs.msg import CameraInfo, Image

from bite_transfer_bringup.waiting import on_executor

HARD_LIMIT = 3.0  # [N] the follower's and the watchdog's max_force (their defaults)
DEAD_BAND = 0.25  # [N] the admittance's F_th (Eq. 19)


def pose_xyz_quat(pose) -> list[float]:
    p, o = pose.position, pose.orientation
    return [p.x, p.y, p.z, o.x, o.y, o.z, o.w]


class DemoWatcher:
    """The demo's node and its recordings; spins in its own thread (rclpy must be initialised)."""

    def __init__(self, rclpy_module):
        self.node = n = rclpy_module.create_node("feeding_demo")
        self.lock = threading.Lock()
        self.poses: list[tuple[float, list[float]]] = []  # (monotonic arrival, [x y z qx qy qz qw])
        self.forces: list[tuple[float, float, float, float]] = []  # (arrival, fx, fy, fz) base
        self.true_food: list[tuple[float, FoodGeometry]] = []
        self.bites: list[tuple[float, BiteEvent]] = []
        self.perceived: list[tuple[float, FoodGeometry]] = []
        self.mouths: list[tuple[float, MouthState]] = []
        self.stages: list[tuple[float, str, int, str]] = []  # (time, stage, bite index, detail)
        self._pose = PolledSubscription(n, PoseStamped, "/ee_pose", best_effort(200))
        # the newest camera frame and info (320x240 at 5 Hz: a callback per frame is cheap), reliable as
        # the camera offers them (core ros/qos.IMAGES): best effort lost every frame for 3 s at a time
        # under the demo's load, and the demo then wrote no overlay frame
        self._frame: dict = {}
        n.create_subscription(Image, "/camera/color/image_raw", self._keep("image"), IMAGES)
        n.create_subscription(CameraInfo, "/camera/camera_info", self._keep("info"), IMAGES)
        self._force = PolledSubscription(n, WrenchStamped, "/ft_sensor/compensated", best_effort(1000), raw=True)
        for topic, typ, log, qos in (("/sim/food_geometry", FoodGeometry, self.true_food, LATCHED),
                                     ("/sim/bite", BiteEvent, self.bites, QoSProfile(depth=10)),
                                     ("/food_geometry", FoodGeometry, self.perceived, LATCHED),
                                     ("/mouth_state", MouthState, self.mouths, best_effort(5))):
            n.create_subscription(typ, topic, self._appender(log), qos)
        n.create_timer(0.05, self._drain)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(n)
        self._thread = threading.Thread(target=self.executor.spin, daemon=True)
        self._thread.start()

    def _appender(self, log: list):
        def append(msg) -> None:
            with self.lock:
                log.append((time.monotonic(), msg))
                if len(log) > 2000:
                    del log[:1000]
        return append

    def _keep(self, key: str):
        def keep(msg) -> None:
            self._frame[key] = (time.monotonic(), msg)
        return keep

    def _drain(self) -> None:
        poses = [(t, pose_xyz_quat(m.pose)) for m, t in self._pose.take_timed()]
        forces = []
        for data, t in self._force.take_timed():
            try:
                forces.append((t, *decode_stamped6(data)[3][:3]))
            except ValueError:
                pass
        with self.lock:
            self.poses.extend(poses)
            self.forces.extend(forces)

    def on_executor(self, fn, timeout: float = 10.0):
        """fn() run on the executor's thread, its return value (waiting.on_executor: why)."""
        return on_executor(self.executor, fn, timeout)

    def stage(self, stage: str, index: int, detail: str) -> None:
        with self.lock:
            self.stages.append((time.monotonic(), stage, index, detail))

    def grab_frame(self, timeout: float = 3.0) -> dict | None:
        """The newest colour frame (arrived after this call), its camera info, and the newest mouth,
        perceived food and fork pose at that time."""
        t0 = time.monotonic()
        while time.monotonic() < t0 + timeout:
            image, info = self._frame.get("image"), self._frame.get("info")
            if image is not None and info is not None and image[0] >= t0:
                break
            time.sleep(0.02)
        else:
            return None
        got = {"image": image[1], "info": info[1]}
        img = got["image"]
        rgb = np.frombuffer(bytes(img.data), np.uint8).reshape(img.height, img.width, 3).copy()
        with self.lock:
            mouth = self.mouths[-1][1] if self.mouths else None
            food = self.perceived[-1][1] if self.perceived else None
            fork = self.poses[-1][1] if self.poses else None
        return {"rgb": rgb, "K": np.array(got["info"].k, float).reshape(3, 3), "mouth": mouth, "food": food,
                "fork": fork, "t": time.monotonic()}

    def window(self, log: list, t0: float, t1: float) -> list:
        with self.lock:
            return [x for x in log if t0 <= x[0] <= t1]

    def close(self) -> None:
        self.executor.shutdown()
        self._thread.join(timeout=5.0)  # (its last _drain must end before the subscriptions go: InvalidHandle)
        for sub in (self._pose, self._force):
            sub.destroy()
        self.node.destroy_node()


def stage_windows(stages: list[tuple[float, str, int, str]], end: float) -> list[tuple[int, str, float, float]]:
    """(bite index, stage, start, end) of every stage entered, from the recorded feedback."""
    out = []
    for i, (t, stage, index, _) in enumerate(stages):
        t_next = stages[i + 1][0] if i + 1 < len(stages) else end
        if out and out[-1][1] == stage and out[-1][0] == index:
            out[-1] = (index, stage, out[-1][2], t_next)
        else:
            out.append((index, stage, t, t_next))
    return out


def plan_costs(plan) -> dict:
    return {"comfort": plan.comfort_cost, "efficiency": plan.efficiency_cost, "distance": plan.distance_cost,
            "total": plan.total_cost, "sampling_time": plan.sampling_time, "clustering_time": plan.clustering_time,
            "search_time": plan.planning_time}


def plan_motion(plan) -> dict:
    """The arm's part of a plan: its start and goal joints [rad], the joint travel (sum of |dq| over
    the 7 joints) [rad] and the largest range of one joint over the path [rad] (None without joints)."""
    q = np.array([list(p.positions) for p in plan.joint_trajectory.points], dtype=float).reshape(-1, 7)
    if not len(q):
        return {"start_joints": None, "goal_joints": None, "joint_travel": None, "largest_joint_range": None}
    return {"start_joints": q[0].round(4).tolist(), "goal_joints": q[-1].round(4).tolist(),
            "joint_travel": float(np.abs(np.diff(q, axis=0)).sum()),
            "largest_joint_range": float((q.max(axis=0) - q.min(axis=0)).max())}


def food_record(food) -> dict:
    """The perceived food the planner got: its pose on the fork (x y z qx qy qz qw) [m], extents [m],
    volume [m^3]."""
    e = food.extents
    return {"pose_on_fork": pose_xyz_quat(food.pose_on_fork), "extents": [e.x, e.y, e.z], "volume": food.volume}


def summary(result, watcher: DemoWatcher, t_start: float, t_end: float, options: dict) -> dict:
    """The summary.json dict of one Feed goal."""
    with watcher.lock:
        true_food = list(watcher.true_food)
        bites = list(watcher.bites)
    true_initial = bites[0][1].volume_initial if bites else (true_food[-1][1].volume if true_food else math.nan)
    true_left = bites[-1][1].volume_left if bites else true_initial
    records = []
    for r in result.records:
        records.append({
            "index": r.index, "outcome": "bitten" if r.outcome == 0 else "no_bite",
            "volume_before": r.volume_before, "volume_after": r.volume_after,
            "true_volume_taken": bites[r.index - 1][1].volume_taken if r.index - 1 < len(bites) else None,
            "true_volume_left": bites[r.index - 1][1].volume_left if r.index - 1 < len(bites) else None,
            "plan": {"method": r.plan.method, "waypoints": len(r.plan.fork_poses), **plan_costs(r.plan),
                     **plan_motion(r.plan)},
            "food": food_record(r.food),
            "planning_time": r.planning_time, "peak_force": r.peak_force, "mean_force": r.mean_force,
            "contact_time": r.contact_time,
            "durations": {"perceive": r.perceive_duration, "plan": r.plan_duration, "execute": r.execute_duration,
                          "bite": r.bite_duration, "back_out": r.back_out_duration},
        })
    stages = [{"t": t - t_start, "stage": s, "bite": i, "detail": d} for t, s, i, d in watcher.stages]
    return {
        "status": ["SUCCEEDED", "ABORTED", "CANCELED", "INVALID"][result.status], "message": result.message,
        "final_stage": result.stage, "wall_time": t_end - t_start, "options": options,
        "initial_volume": result.initial_volume, "remaining_volume": result.remaining_volume,
        "true_initial_volume": true_initial, "true_remaining_volume": true_left,
        "bites_taken": result.bites, "bites": records,
        "peak_force": max((r.peak_force for r in result.records), default=0.0), "hard_limit": HARD_LIMIT,
        "dead_band": DEAD_BAND, "stages": stages,
    }
