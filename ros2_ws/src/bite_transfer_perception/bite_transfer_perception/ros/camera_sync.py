"""RGB-D frames from the camera topics, for the perception nodes (no message_filters wheel here).

:class:`CameraSync` subscribes to /camera/color/image_raw (rgb8 or bgr8), /camera/depth/image_raw
(32FC1 [m] or 16UC1 [mm], registered to colour) and /camera/camera_info with the images' QoS
(core ros/qos.IMAGES), pairs colour and depth by equal stamps (a registered RGB-D driver stamps
both alike) with the latest camera_info, and turns them into a :class:`Frame` of numpy arrays.
A malformed message (a wrong encoding, a size that does not match its data, an uncalibrated
camera_info) is counted and reported once per reason, never raised.  ``wait_newer`` lets a
service thread wait for a frame stamped after a given time.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from bite_transfer_core.ros.qos import IMAGES
from bite_transfer_core.ros.time import to_seconds
from sensor_msgs.msg import CameraInfo, Image

from bite_transfer_perception.intrinsics import check_intrinsics

MAX_SIDE = 8192   # [px]
PENDING = 4       # unpaired images kept per stream


@dataclass(frozen=True)
class Frame:
    """One registered RGB-D frame: stamp [s] (the images' header), rgb (H, W, 3) uint8, depth
    (H, W) float32 [m] (NaN where unknown), K (3, 3) [px], frame_id, arrival [monotonic s]."""

    stamp: float
    rgb: np.ndarray
    depth: np.ndarray
    K: np.ndarray
    frame_id: str
    arrival: float


def image_array(msg: Image) -> np.ndarray:
    """sensor_msgs/Image -> (H, W, 3) uint8 RGB or (H, W) float32 depth [m]; ValueError with the reason."""
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    if not (1 <= h <= MAX_SIDE and 1 <= w <= MAX_SIDE):
        raise ValueError(f"image: {w}x{h} px is not a camera image")
    enc = msg.encoding
    channels, dtype = {"rgb8": (3, np.uint8), "bgr8": (3, np.uint8), "32FC1": (1, np.float32),
                       "16UC1": (1, np.uint16)}.get(enc, (0, None))
    if dtype is None:
        raise ValueError(f"image: encoding {enc!r} is not rgb8, bgr8, 32FC1 or 16UC1")
    row = w * channels * np.dtype(dtype).itemsize
    if step < row or len(msg.data) < step * h:
        raise ValueError(f"image: {len(msg.data)} bytes with step {step} cannot hold {w}x{h} {enc}")
    buf = np.frombuffer(msg.data, dtype=np.uint8, count=step * h).reshape(h, step)[:, :row]
    be = ">" if msg.is_bigendian else "<"
    arr = np.ascontiguousarray(buf).view(np.dtype(dtype).newbyteorder(be) if channels == 1 else dtype)
    if enc == "rgb8":
        return arr.reshape(h, w, 3)
    if enc == "bgr8":
        return np.ascontiguousarray(arr.reshape(h, w, 3)[:, :, ::-1])
    depth = arr.reshape(h, w).astype(np.float32)
    if enc == "16UC1":
        depth *= 0.001  # [mm] -> [m]; 0 = unknown
    depth[depth <= 0.0] = np.nan
    return depth


class CameraSync:
    """The camera topics of ``node`` paired into frames (see the module docstring).

    ``on_frame(frame)`` (optional) is called from the subscription's callback for every frame."""

    def __init__(self, node, callback_group=None, on_frame: Callable[[Frame], None] | None = None,
                 prefix: str = "/camera"):
        self._node = node
        self._on_frame = on_frame
        self._cond = threading.Condition()
        self._colour: dict[int, Image] = {}
        self._depth: dict[int, Image] = {}
        self._info: CameraInfo | None = None
        self.latest: Frame | None = None
        self.frames = 0
        self.rejected: dict[str, int] = {}
        self._subs = [node.create_subscription(cls, topic, cb, IMAGES, callback_group=callback_group)
                      for topic, cls, cb in ((f"{prefix}/color/image_raw", Image, self._on_colour),
                                             (f"{prefix}/depth/image_raw", Image, self._on_depth),
                                             (f"{prefix}/camera_info", CameraInfo, self._on_info))]

    def destroy(self) -> None:
        """Stop listening (the subscriptions are destroyed)."""
        for sub in self._subs:
            self._node.destroy_subscription(sub)
        self._subs = []

    @staticmethod
    def _key(msg) -> int:
        return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)

    def _reject(self, reason: str) -> None:
        first = reason not in self.rejected
        self.rejected[reason] = self.rejected.get(reason, 0) + 1
        if first:
            self._node.get_logger().warning(f"camera frame dropped: {reason}")

    def _on_info(self, msg: CameraInfo) -> None:
        self._info = msg

    def _on_colour(self, msg: Image) -> None:
        self._store(self._colour, self._depth, msg, colour=True)

    def _on_depth(self, msg: Image) -> None:
        self._store(self._depth, self._colour, msg, colour=False)

    def _store(self, mine: dict, other: dict, msg: Image, colour: bool) -> None:
        key = self._key(msg)
        with self._cond:
            partner = other.pop(key, None)
            if partner is None:
                mine[key] = msg
                while len(mine) > PENDING:
                    mine.pop(min(mine))
                return
            for d in (mine, other):  # older unpaired images will never pair now
                for k in [k for k in d if k < key]:
                    del d[k]
        self._make(msg if colour else partner, partner if colour else msg)

    def _make(self, colour: Image, depth: Image) -> None:
        info = self._info
        if info is None:
            self._reject("no /camera/camera_info yet")
            return
        try:
            rgb, d = image_array(colour), image_array(depth)
            if rgb.ndim != 3 or d.ndim != 2:
                raise ValueError("colour must be rgb8/bgr8 and depth 32FC1/16UC1")
            if rgb.shape[:2] != d.shape:
                raise ValueError(f"depth {d.shape[1]}x{d.shape[0]} is not registered to colour "
                                 f"{rgb.shape[1]}x{rgb.shape[0]}")
            if (int(info.width), int(info.height)) != (rgb.shape[1], rgb.shape[0]):
                raise ValueError(f"camera_info is {info.width}x{info.height}, the images {rgb.shape[1]}x{rgb.shape[0]}")
            k = check_intrinsics(np.asarray(info.k, dtype=float), "camera_info.k")
        except ValueError as exc:
            self._reject(str(exc))
            return
        frame = Frame(to_seconds(colour.header.stamp), rgb, d, k, colour.header.frame_id, time.monotonic())
        with self._cond:
            self.latest = frame
            self.frames += 1
            self._cond.notify_all()
        if self._on_frame is not None:
            self._on_frame(frame)

    def wait_newer(self, stamp: float, timeout: float) -> Frame | None:
        """The first frame stamped after ``stamp`` [s], waiting at most ``timeout`` [s]; None if none came."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while self.latest is None or self.latest.stamp <= stamp:
                left = deadline - time.monotonic()
                if left <= 0 or not self._cond.wait(left):
                    return None
            return self.latest
