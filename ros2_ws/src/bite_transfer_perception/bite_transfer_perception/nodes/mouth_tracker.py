"""mouth_tracker: /mouth_state (MouthState, base) from the camera, with a real face-landmark model.

    bite-transfer run bite_transfer_perception mouth_tracker [--ros-args --params-file F.yaml]
    python -m bite_transfer_perception.nodes.mouth_tracker --print-config    # the parameters

In: /camera/color/image_raw, /camera/depth/image_raw, /camera/camera_info (paired by stamp,
ros/camera_sync.py).  Out: /mouth_state at the camera rate (one per frame, plus one per
overdue frame: a bridge), reliable, depth 5, offering a deadline of two camera periods (the watchdog asks
for one); /diagnostics at 1 Hz (frames, detections, bridged frames, the landmark model's and
the whole tracker's time per frame, the camera-to-/mouth_state latency, the reasons frames
were not detections).  The logic is mouth_tracking.py (mediapipe FaceMesh landmarks, the mouth
frame from landmarks and depth, a constant-velocity filter): a stale frame, no face, or a mouth
outside the depth range is ``detected = false`` with the last good estimate's pose and stamp
(the reason in the log when it changes); a single dropped frame is bridged by the filter.
"""

from __future__ import annotations

import math
import re
from collections import Counter

import numpy as np
from bite_transfer_core.frames import BASE_FRAME
from bite_transfer_core.geometry.fork import fork_mesh
from bite_transfer_core.ros import parameters as ros_params
from bite_transfer_core.ros.main import run_node
from bite_transfer_core.ros.messages import diagnostics_msg, pose_msg
from bite_transfer_core.ros.polling import PolledSubscription
from bite_transfer_core.ros.qos import LATCHED, best_effort
from bite_transfer_core.ros.time import split_seconds
from bite_transfer_core.transforms import pose_to_matrix
from bite_transfer_msgs.msg import FoodGeometry, MouthState
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

from bite_transfer_perception import mouth_tracker_params as mp
from bite_transfer_perception.mouth_tracking import MouthReport, MouthTracker
from bite_transfer_perception.ros.camera_sync import CameraSync, Frame


def _kind(reason: str | None) -> str | None:
    """A reason without its numbers (a log line when the kind changes, not the figures)."""
    return None if reason is None else re.sub(r"-?\d+(\.\d+)?", "#", reason)


def _ms(values: list[float], q: float) -> float:
    return round(float(np.percentile(values, q)) * 1e3, 1) if values else math.nan


class MouthTrackerNode(Node):
    def __init__(self, **kwargs):
        super().__init__(mp.NODE_NAME, **kwargs)
        values = ros_params.declare(self, mp.SCHEMA)
        config = mp.build(values)
        self.add_on_set_parameters_callback(ros_params.on_set_callback(self, mp.SCHEMA, mp.build))
        self.add_post_set_parameters_callback(lambda _p: self._reload())
        self.tracker = MouthTracker(config)
        period = 1.0 / config.camera_rate
        qos = QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE, deadline=Duration(seconds=2.0 * period))
        self._pub = self.create_publisher(MouthState, "/mouth_state", qos)
        self._diag = self.create_publisher(DiagnosticArray, "/diagnostics", QoSProfile(depth=10))
        self._reason = None          # the last reason logged ("" = detected)
        self._stats = Counter()
        self._times: dict[str, list[float]] = {"landmarks": [], "total": [], "latency": []}
        # the fork and the food, for fork_hold: /ee_pose polled at each frame, the food's vertices in fork_tip
        self._fork_pts = np.asarray(fork_mesh().vertices, float)
        self._food_pts = np.zeros((0, 3))
        self._ee = PolledSubscription(self, PoseStamped, "/ee_pose", best_effort(1))
        self._T_fork = None
        self.create_subscription(FoodGeometry, "/food_geometry", self._on_food, LATCHED)
        self.camera = CameraSync(self, on_frame=self._on_frame)
        self.create_timer(period / 2.0, self._check_overdue)
        self.create_timer(1.0, self._diagnostics)

    def _reload(self) -> None:
        config = mp.build(ros_params.current_values(self, mp.SCHEMA))
        self.tracker.config = config
        self.tracker.filter.alpha, self.tracker.filter.beta = config.alpha, config.beta

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_food(self, msg: FoodGeometry) -> None:
        v = np.array([[p.x, p.y, p.z] for p in msg.mesh.vertices], float).reshape(-1, 3)
        p, o = msg.pose_on_fork.position, msg.pose_on_fork.orientation
        q = np.array([o.x, o.y, o.z, o.w])
        if len(v) and np.all(np.isfinite(v)) and abs(np.linalg.norm(q) - 1.0) < 1e-3:
            T = pose_to_matrix(np.array([p.x, p.y, p.z]), q)
            self._food_pts = v[:: max(1, len(v) // 200)] @ T[:3, :3].T + T[:3, 3]

    def _occluders(self) -> np.ndarray | None:
        """The fork's and the food's points in base now (None without a fork pose)."""
        taken = self._ee.take_all()
        if taken:
            p, o = taken[-1].pose.position, taken[-1].pose.orientation
            q = np.array([o.x, o.y, o.z, o.w])
            if np.all(np.isfinite(q)) and abs(np.linalg.norm(q) - 1.0) < 1e-3:
                self._T_fork = pose_to_matrix(np.array([p.x, p.y, p.z]), q)
        if self._T_fork is None:
            return None
        pts = np.vstack([self._fork_pts, self._food_pts])
        return pts @ self._T_fork[:3, :3].T + self._T_fork[:3, 3]

    def _on_frame(self, frame: Frame) -> None:
        try:
            occluders = self._occluders() if self.tracker.config.fork_hold > 0.0 else None
            report = self.tracker.process(frame.stamp, frame.rgb, frame.depth, frame.K, self._now(), occluders)
        except ValueError as exc:  # a malformed frame (intrinsics, sizes): report, go on
            self._stats["rejected frames"] += 1
            report = self.tracker.lost(f"frame refused: {exc}")
        except Exception as exc:  # the landmark model failing on a frame must not end the node
            self.get_logger().error(f"mouth tracking failed on a frame: {exc!r}")
            report = self.tracker.lost(f"tracking failed: {exc!r}")
        self._stats["frames"] += 1
        for key, value in report.timings.items():
            self._times[key].append(value)
        self._publish(report)

    def _check_overdue(self) -> None:
        if self.tracker.overdue(self._now()):
            report = self.tracker.missed(self._now())
            if report is None:
                self._stats["camera silences"] += 1
                self.get_logger().warning("no camera frame for 2.5 periods: /mouth_state waits for the camera")
            else:
                self._stats["bridged frames"] += 1
                self._publish(report)

    def _publish(self, report: MouthReport) -> None:
        msg = MouthState()
        if math.isfinite(report.stamp):
            msg.header.stamp.sec, msg.header.stamp.nanosec = split_seconds(report.stamp)
        msg.header.frame_id = BASE_FRAME
        msg.detected = bool(report.detected)
        msg.pose = pose_msg(report.T_base_mouth if report.T_base_mouth is not None else np.eye(4))
        msg.width, msg.height = float(report.width), float(report.height)
        msg.is_open, msg.confidence = bool(report.is_open), float(report.confidence)
        self._pub.publish(msg)
        if report.detected:
            self._stats["detected"] += 1
            if not report.bridged:
                self._times["latency"].append(self._now() - report.stamp)
        else:
            self._stats[f"not detected: {_kind(report.reason)}"] += 1
        reason = "" if report.detected else report.reason  # a bridge is counted, not logged
        if _kind(reason) != _kind(self._reason):
            if reason:
                self.get_logger().warning(f"mouth not detected: {reason}")
            elif self._reason is not None:
                self.get_logger().info("mouth detected again")
            self._reason = reason

    def _diagnostics(self) -> None:
        t = self._times
        values = {**dict(self._stats),
                  "landmark model median [ms]": _ms(t["landmarks"], 50),
                  "landmark model p95 [ms]": _ms(t["landmarks"], 95),
                  "tracker median [ms]": _ms(t["total"], 50), "tracker p95 [ms]": _ms(t["total"], 95),
                  "camera to /mouth_state median [ms]": _ms(t["latency"], 50),
                  "camera to /mouth_state p95 [ms]": _ms(t["latency"], 95),
                  "frames dropped by the camera sync": sum(self.camera.rejected.values())}
        self._stats.clear()
        for v in t.values():
            v.clear()
        self._diag.publish(diagnostics_msg(mp.NODE_NAME, self.get_clock().now().to_msg(), values))

    def destroy_node(self):
        self.tracker.close()
        return super().destroy_node()


def main(args=None) -> None:
    run_node(MouthTrackerNode, mp.NODE_NAME, mp.config_yaml, args)


if __name__ == "__main__":
    main()
