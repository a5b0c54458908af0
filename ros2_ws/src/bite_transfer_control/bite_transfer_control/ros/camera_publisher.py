"""The fake hardware's camera: a child process that renders the scene and publishes the images,
like the RealSense driver is a process of its own.

Why a process: TinyRenderer holds the GIL for 7-30 ms a frame, and rclpy's publish of a
reliable 1 MB image holds it while Fast DDS blocks on a slow reader (up to its 100 ms
max_blocking_time); in the physics process either stalls the 1 kHz loop (measured: 150 ms
lags, overruns).  So the physics thread only sends a snapshot down a pipe
(:meth:`CameraProcess.offer`, never blocking: a frame is skipped while the previous one is
still being rendered), and the child (:func:`camera_main`, a node named
``fake_hardware_camera``) renders it (``sim.scene_render.SceneRenderer``) and publishes
/camera/color/image_raw (rgb8), /camera/depth/image_raw (32FC1 [m], registered: the same
camera) and /camera/camera_info with the physics' stamp.  The child is started with the
"spawn" method (never fork an rclpy process), ignores Ctrl-C (the parent ends it by closing
the pipe) and is restarted when it dies.
"""

from __future__ import annotations

import array
import multiprocessing as mp
import signal
import threading
import time
import traceback

import numpy as np
from bite_transfer_core.ros.main import try_shutdown
from bite_transfer_core.ros.qos import IMAGES

from bite_transfer_control.rates import RateMeter

CAMERA_NODE_NAME = "fake_hardware_camera"
# Images are reliable, depth 2 (core ros/qos.IMAGES, the RealSense driver's default); subscribe alike.
CAMERA_QOS = IMAGES


def camera_info_msg(camera, stamp):
    """sensor_msgs/CameraInfo of the (undistorted) render: K, P from the intrinsics, R identity."""
    from sensor_msgs.msg import CameraInfo

    msg = CameraInfo()
    msg.header.stamp = stamp
    msg.header.frame_id = camera.frame_id
    msg.width, msg.height = int(camera.width), int(camera.height)
    msg.distortion_model = "plumb_bob"
    msg.d = [0.0] * 5
    msg.k = [float(x) for x in np.asarray(camera.K).reshape(-1)]
    msg.r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    msg.p = [float(x) for x in np.asarray(camera.P).reshape(-1)]
    return msg


def camera_main(conn, camera, priority: int = 0) -> None:
    """The child: a node that renders every snapshot it is sent and publishes the images; under the
    normal policy, or SCHED_FIFO ``priority`` (a camera driver's thread, below the physics and the
    control loops, so that the frames the mouth tracker needs come on time on a loaded machine)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's; the pipe's end ends us
    from bite_transfer_core.realtime import guard_runaway, set_fifo, set_normal

    set_normal()  # a 25 ms render must not preempt the physics or a real-time control loop
    if priority:
        set_fifo(priority)
    import rclpy
    from bite_transfer_core.ros.time import split_seconds
    from builtin_interfaces.msg import Time
    from rclpy.signals import SignalHandlerOptions
    from sensor_msgs.msg import CameraInfo, Image

    from bite_transfer_control.sim.scene_render import SceneRenderer

    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node(CAMERA_NODE_NAME)
    renderer = None
    try:
        color_pub = node.create_publisher(Image, "/camera/color/image_raw", CAMERA_QOS)
        depth_pub = node.create_publisher(Image, "/camera/depth/image_raw", CAMERA_QOS)
        info_pub = node.create_publisher(CameraInfo, "/camera/camera_info", CAMERA_QOS)
        renderer = SceneRenderer(camera)
        h, w = camera.height, camera.width
        conn.send(("ready", None))
        guard_runaway(report=node.get_logger().error)  # (the renderer loaded: a spin from here on)
        while True:
            try:
                item = conn.recv()
            except (EOFError, OSError):
                return  # the parent is gone
            if item is None:
                return
            stamp, snapshot = item
            try:
                t0 = time.perf_counter()
                rgb, depth = renderer.render(snapshot)
                t1 = time.perf_counter()
                sec, nsec = split_seconds(stamp)
                st = Time(sec=sec, nanosec=nsec)
                color = Image(height=h, width=w, encoding="rgb8", is_bigendian=0, step=3 * w)
                color.header.stamp, color.header.frame_id = st, camera.frame_id
                color.data = array.array("B", np.ascontiguousarray(rgb, dtype=np.uint8).tobytes())
                dimg = Image(height=h, width=w, encoding="32FC1", is_bigendian=0, step=4 * w)
                dimg.header.stamp, dimg.header.frame_id = st, camera.frame_id
                dimg.data = array.array("B", np.ascontiguousarray(depth, dtype="<f4").tobytes())
                color_pub.publish(color)
                depth_pub.publish(dimg)
                info_pub.publish(camera_info_msg(camera, st))
                conn.send(("done", (t1 - t0, time.perf_counter() - t1)))
            except Exception:  # report, keep serving
                conn.send(("error", traceback.format_exc(limit=3)))
    finally:
        if renderer is not None:
            renderer.close()
        node.destroy_node()
        try_shutdown()


class CameraProcess:
    """The parent's handle on the camera child; implements what the physics loop needs."""

    def __init__(self, camera, on_error=print, startup_timeout: float = 60.0, priority: int = 0):
        self.camera = camera
        self.priority = int(priority)
        self._on_error = on_error
        self._startup_timeout = startup_timeout
        self._ctx = mp.get_context("spawn")
        self._lock = threading.Lock()
        self._busy = False
        self._closing = False
        self._food_version = None
        self.rendered = self.skipped = self.failed = self.restarts = 0
        self.render_time = self.publish_time = 0.0  # [s] of the last frame, in the child
        self._proc = self._conn = None
        self._reader = None
        self.rates_seen = RateMeter()

    def start(self) -> None:
        parent, child = self._ctx.Pipe()
        self._proc = self._ctx.Process(target=camera_main, args=(child, self.camera, self.priority),
                                       name="fake_hardware_camera",
                                       daemon=True)
        self._proc.start()
        child.close()
        self._conn = parent
        if not parent.poll(self._startup_timeout):
            raise RuntimeError(f"camera: the render process did not start within {self._startup_timeout:g} s")
        kind, _ = parent.recv()
        if kind != "ready":
            raise RuntimeError("camera: the render process failed to start")
        self._food_version = None
        self._busy = False
        self._reader = threading.Thread(target=self._read, args=(parent,), name="fake_hardware_camera_acks",
                                        daemon=True)
        self._reader.start()

    def ready(self) -> bool:
        return not self._busy

    def offer(self, stamp: float, snapshot) -> bool:
        """Send a frame to render (from the physics thread); False (skipped) while busy."""
        with self._lock:
            if self._busy or self._conn is None:
                self.skipped += 1
                return False
            self._busy = True
        try:
            self._conn.send((stamp, snapshot))
        except (OSError, ValueError) as exc:
            self._on_error(f"camera: cannot send a frame ({exc})")
            return False
        return True

    def _read(self, conn) -> None:
        while True:
            try:
                kind, value = conn.recv()
            except (EOFError, OSError):
                break
            if kind == "done":
                self.rendered += 1
                self.rates_seen.tick("camera")
                self.render_time, self.publish_time = value
            else:
                self.failed += 1
                self._on_error(f"camera: render failed: {value}")
            self._busy = False
        if not self._closing:  # the child died: start another
            self.failed += 1
            self.restarts += 1
            self._on_error(f"camera: the render process died (exit code {self._proc.exitcode}); restarting it")
            try:
                self.start()
            except RuntimeError as exc:
                self._on_error(str(exc))

    def stats(self) -> dict:
        return {**self.rates_seen.report(), "camera frames rendered": self.rendered,
                "camera frames skipped (busy)": self.skipped,
                "camera failures": self.failed, "camera restarts": self.restarts,
                "camera render time [ms]": round(self.render_time * 1e3, 1),
                "camera publish time [ms]": round(self.publish_time * 1e3, 1)}

    def request_stop(self) -> None:
        self._closing = True

    def stop(self, timeout: float = 5.0) -> None:
        self._closing = True
        if self._conn is not None:
            try:
                self._conn.send(None)
            except (OSError, ValueError):
                pass
        if self._proc is not None:
            self._proc.join(timeout)
            if self._proc.is_alive():
                self._proc.kill()
                self._proc.join(timeout)
        if self._conn is not None:
            self._conn.close()
            self._conn = None
