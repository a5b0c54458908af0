"""The mouth tracker's per-frame logic (paper Appendix C, facial keypoint tracking), node-free.

:class:`MouthTracker` turns each RGB-D frame into a :class:`MouthReport`: the face landmarks
(``face_landmarks.FaceLandmarker``, mediapipe's FaceMesh), the nearest face when there are
several, the mouth frame from the landmarks and the depth (``mouth_estimation``), moved into
``base`` with the camera's extrinsics and smoothed by a constant-velocity filter
(``mouth_filter``).  What the consumers (follower, watchdog, planner) are told:

* a good frame: ``detected``, the smoothed pose, stamped with the frame's stamp;
* a frame that is stale (stamped more than ``frame_timeout`` before now), has no face, or puts the
  mouth outside the depth range: ``detected = false`` with the reason, and the last good
  estimate's pose and stamp, so that a consumer can tell its age;
* a camera frame that did not come (:meth:`missed`, called when a frame is overdue, 1.5 periods
  after the last arrived): the first is bridged with the filter's prediction at the frame's
  expected stamp (``bridged``; the filter itself only ever takes measurements); after that,
  nothing: a silent camera is told by the silence (the offered QoS deadline, the consumers'
  timeouts), not by "not detected", which a consumer must take as "the person turned away";
* with ``occlusion_bridge`` > 0, a stale frame (not measured), or a frame in which the face or the
  mouth is not found (the fork and
  the food in front of the face from the camera's side, near the mouth) within that time of the
  last good estimate is bridged by the filter's prediction at its stamp, held where it is after the
  filter's horizon of two camera periods (``bridged``, confidence halved, the reason kept); after
  that, ``detected = false``.  0 (the default): never;
* with ``fork_hold`` > 0 and the fork's and the food's points given (``occluders``, base), a frame in
  which some of them lie in front of the mouth (within ``occlusion_depth`` nearer the camera than
  it) and inside its image region (the mouth ellipse grown by ``occlusion_margin``) is not measured:
  the landmarks and the depth there are the fork's.  The estimate is held (the filter's prediction,
  held after two periods; ``bridged``) for up to ``fork_hold`` after the last good one;
* with ``max_innovation`` > 0, a measurement farther than that from the filter's (held) prediction
  (the fork hiding part of the face shifts the landmarks by centimetres) is not taken: it counts as
  a frame without the mouth (above).  Once the bridge has run out, the next measurement is taken
  as it is (a head that really moved is found again, after ``detected = false``).

Units: m, s, rad, px.  Poses (4, 4) in base.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import cv2
import numpy as np
from bite_transfer_core.transforms import validate_transforms

from bite_transfer_perception.face_landmarks import FaceLandmarker
from bite_transfer_perception.mouth_estimation import estimate_mouth, nearest_face, to_base
from bite_transfer_perception.mouth_filter import ConstantVelocityFilter

MAX_MOUTH_AXIS = 0.2  # [m] an open mouth's ellipse axis is well below this


@dataclass(frozen=True)
class TrackerConfig:
    """T_base_camera (4, 4); mouth_width, mouth_height [m]: the user's open mouth (d_m); depth_range
    (near, far) [m] of an accepted mouth; open_ratio: lip gap / mouth width of an open mouth;
    frame_timeout [s]: an older frame is stale; camera_rate [Hz]: the expected frame rate (a frame
    is overdue after 1.5 periods); max_faces; filter gains alpha, beta."""

    T_base_camera: np.ndarray
    mouth_width: float = 0.05
    mouth_height: float = 0.04
    depth_range: tuple[float, float] = (0.2, 1.5)
    open_ratio: float = 0.15
    frame_timeout: float = 0.5
    camera_rate: float = 10.0
    max_faces: int = 3
    # the filter's gains (alpha-beta, per frame): a head accelerating at a (a 3.6 cm, 4 s sway: 0.09
    # m/s^2) lags by a T^2 (1 - alpha) / beta, 3 mm at (0.5, 0.15) and 0.7 mm here; landmark noise
    # (1-2 mm) passes at about 0.8 of its size
    alpha: float = 0.7
    beta: float = 0.4
    occlusion_bridge: float = 0.0  # [s] a face or mouth not found this soon after a good one is predicted
    max_innovation: float = 0.0    # [m] a measurement this far from the prediction is not taken (0: any is)
    fork_hold: float = 0.0         # [s] the mouth held this long at most while the fork is in front of it (0: off)
    occlusion_margin: float = 0.03  # [m] the mouth's region grown by this for the fork check
    occlusion_depth: float = 0.15  # [m] fork points at most this much nearer the camera than the mouth count

    def __post_init__(self):
        validate_transforms(np.asarray(self.T_base_camera, dtype=float), "T_base_camera")
        for name in ("mouth_width", "mouth_height"):
            v = getattr(self, name)
            if not (math.isfinite(v) and 0.0 < v <= MAX_MOUTH_AXIS):
                raise ValueError(f"{name}: must be in (0, {MAX_MOUTH_AXIS}] m, got {v!r}")
        near, far = self.depth_range
        if not (math.isfinite(near) and math.isfinite(far) and 0.0 < near < far):
            raise ValueError(f"depth_range: need 0 < near < far [m], got {self.depth_range}")
        for name in ("frame_timeout", "camera_rate"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"{name}: must be > 0, got {v!r}")
        for name in ("occlusion_bridge", "max_innovation", "fork_hold", "occlusion_margin", "occlusion_depth"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"{name}: must be >= 0, got {v!r}")


@dataclass(frozen=True)
class MouthReport:
    """One /mouth_state: detected, T_base_mouth (4, 4) (the last good one when not detected; None
    before the first), stamp [s] (the frame's; the last good estimate's when not detected; NaN
    before the first), is_open, confidence [0, 1], the user's width and height [m], reason ("" when
    detected), bridged (a prediction across a dropped frame), and the timings [s] of this frame."""

    detected: bool
    T_base_mouth: np.ndarray | None
    stamp: float
    is_open: bool
    confidence: float
    width: float
    height: float
    reason: str = ""
    bridged: bool = False
    timings: dict = field(default_factory=dict)


class MouthTracker:
    """See the module docstring.  ``landmarker``: a FaceLandmarker (default: one in tracking mode)."""

    def __init__(self, config: TrackerConfig, landmarker: FaceLandmarker | None = None):
        self.config = config
        self.landmarker = landmarker or FaceLandmarker(max_faces=config.max_faces, static_image_mode=False)
        self.filter = ConstantVelocityFilter(alpha=config.alpha, beta=config.beta,
                                             max_gap=3.0 / config.camera_rate, max_age=2.0 / config.camera_rate)
        self._good: tuple[float, np.ndarray, bool, float] | None = None  # (stamp, T, is_open, confidence)
        self._last_out = -math.inf     # stamp of the last report for a frame (processed or bridged)
        self._due = math.inf           # [now's clock] when the next frame is overdue
        self._bridged = False          # a prediction already stood in for a missing frame

    def close(self) -> None:
        self.landmarker.close()

    def lost(self, reason: str, timings: dict | None = None) -> MouthReport:
        c = self.config
        if self._good is None:
            return MouthReport(False, None, math.nan, False, 0.0, c.mouth_width, c.mouth_height, reason,
                               timings=timings or {})
        stamp, t, is_open, _ = self._good
        return MouthReport(False, t, stamp, is_open, 0.0, c.mouth_width, c.mouth_height, reason, timings=timings or {})

    def _held(self, stamp: float, limit: float | None = None) -> np.ndarray | None:
        """The filter's prediction at ``stamp``, held after its horizon (2 periods), within the larger of
        that horizon and ``occlusion_bridge`` (or ``limit``) of the last good estimate; None farther on."""
        c = self.config
        horizon = 2.0 / c.camera_rate
        limit = c.occlusion_bridge if limit is None else limit
        if self._good is None or not 0.0 <= stamp - self._good[0] <= max(horizon, limit):
            return None
        # (just inside the horizon: the filter predicts nothing past it, to the last bit of a float)
        return self.filter.predict(min(stamp, self._good[0] + 0.95 * horizon))

    def _fork_in_front(self, occluders: np.ndarray, K: np.ndarray) -> bool:
        """Some of ``occluders`` (N, 3) [m, base] in front of the last good mouth in the image."""
        c = self.config
        T_cam_base = np.linalg.inv(np.asarray(c.T_base_camera, float))
        T_m = self._good[1]
        a = np.linspace(0.0, 2.0 * np.pi, 24, endpoint=False)
        ring = np.stack([(c.mouth_width / 2 + c.occlusion_margin) * np.cos(a),
                         (c.mouth_height / 2 + c.occlusion_margin) * np.sin(a), np.zeros_like(a)], axis=1)
        ring_c = (T_cam_base @ T_m @ np.c_[ring, np.ones(len(ring))].T).T[:, :3]
        pts_c = (T_cam_base @ np.c_[occluders, np.ones(len(occluders))].T).T[:, :3]
        mouth_z = float(np.mean(ring_c[:, 2]))
        near = pts_c[(pts_c[:, 2] > 1e-3) & (pts_c[:, 2] < mouth_z) & (pts_c[:, 2] > mouth_z - c.occlusion_depth)]
        if not len(near) or np.any(ring_c[:, 2] <= 1e-3):
            return False
        poly = (K @ ring_c.T).T
        poly = (poly[:, :2] / poly[:, 2:3]).astype(np.float32)
        uv = (K @ near.T).T
        uv = uv[:, :2] / uv[:, 2:3]
        return any(cv2.pointPolygonTest(poly, (float(u), float(v)), False) >= 0 for u, v in uv)

    def _not_found(self, stamp: float, reason: str, timings: dict, limit: float | None = None) -> MouthReport:
        """A frame without a usable face: bridged within ``occlusion_bridge`` (or ``limit``) [s] of the last
        good one, else lost."""
        c = self.config
        limit = c.occlusion_bridge if limit is None else limit
        if self._good is not None and 0.0 <= stamp - self._good[0] <= limit:
            predicted = self._held(stamp, limit)
            if predicted is not None:
                _, _, is_open, conf = self._good
                return MouthReport(True, predicted, stamp, is_open, 0.5 * conf, c.mouth_width, c.mouth_height,
                                   f"bridged ({stamp - self._good[0]:.2f} s since the last good frame): {reason}",
                                   bridged=True, timings=timings)
        return self.lost(reason, timings)

    def process(self, stamp: float, rgb, depth, K, now: float, occluders: np.ndarray | None = None) -> MouthReport:
        """The report of one frame stamped ``stamp`` [s], processed at ``now`` [s, the same clock];
        ``occluders`` (N, 3) [m, base]: the fork's and the food's points at the frame (see fork_hold)."""
        c = self.config
        t0 = time.perf_counter()
        self._last_out = max(self._last_out, stamp)
        self._due = now + 1.5 / c.camera_rate
        self._bridged = False
        if now - stamp > c.frame_timeout:
            # (not measured; within occlusion_bridge of the last good estimate bridged like a hidden face: a
            # frame late under load says nothing about the person, and the demo's watchdog faulted on one)
            return self._not_found(stamp, f"stale frame: stamped {now - stamp:.2f} s ago (limit {c.frame_timeout:g} s)",
                                   {})
        if (c.fork_hold > 0.0 and occluders is not None and len(occluders) and self._good is not None
                and self._fork_in_front(np.asarray(occluders, float), np.asarray(K, float))):
            return self._not_found(stamp, "held: the fork is in front of the mouth", {}, limit=c.fork_hold)
        faces = self.landmarker.detect(rgb)
        t1 = time.perf_counter()
        timings = {"landmarks": t1 - t0}
        if not faces:
            timings["total"] = time.perf_counter() - t0
            return self._not_found(stamp, "no face in the image", timings)
        k = nearest_face(faces, depth, K) if len(faces) > 1 else 0
        if k is None:
            timings["total"] = time.perf_counter() - t0
            return self._not_found(stamp, f"{len(faces)} faces, none with a valid depth at the lips", timings)
        est = estimate_mouth(faces[k], depth, K, mouth_width=c.mouth_width, mouth_height=c.mouth_height,
                             depth_range=c.depth_range, open_ratio=c.open_ratio)
        if not est.ok:
            timings["total"] = time.perf_counter() - t0
            return self._not_found(stamp, est.reason, timings)
        measured = to_base(est, c.T_base_camera)
        if c.max_innovation > 0.0:
            predicted = self._held(stamp)
            off = math.inf if predicted is None else float(np.linalg.norm(measured[:3, 3] - predicted[:3, 3]))
            if predicted is not None and off > c.max_innovation:
                timings["total"] = time.perf_counter() - t0
                return self._not_found(stamp, f"the mouth measured {off * 1e3:.0f} mm from its prediction (gate "
                                       f"{c.max_innovation * 1e3:.0f} mm): the face partly hidden?", timings)
        t = self.filter.update(stamp, measured)
        timings["total"] = time.perf_counter() - t0
        self._good = (stamp, t, est.is_open, float(est.confidence))
        return MouthReport(True, t, stamp, est.is_open, float(est.confidence), c.mouth_width, c.mouth_height,
                           timings=timings)

    def overdue(self, now: float) -> bool:
        """No frame came for 1.5 camera periods (by arrival: a frame's stamp lags its arrival by the
        render and the transport, 0.1-0.2 s here)."""
        return now > self._due

    def missed(self, now: float) -> MouthReport | None:
        """The report for an overdue frame: the first is bridged by the filter's prediction at the
        expected stamp; None for the next ones (until a frame comes)."""
        c = self.config
        expected = self._last_out + 1.0 / c.camera_rate
        if not self._bridged and self._good is not None:
            predicted = self.filter.predict(expected)
            if predicted is not None:
                self._bridged = True
                self._last_out = expected
                self._due = now + 1.0 / c.camera_rate  # the next overdue check: one period on
                _, _, is_open, conf = self._good
                return MouthReport(True, predicted, expected, is_open, 0.5 * conf, c.mouth_width, c.mouth_height,
                                   "bridged one dropped camera frame", bridged=True)
        self._bridged = True  # one bridge per silence
        self._due = math.inf
        return None
