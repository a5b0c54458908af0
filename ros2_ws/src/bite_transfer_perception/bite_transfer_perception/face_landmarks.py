"""Facial landmarks for the mouth tracker: mediapipe's FaceMesh behind a small, typed wrapper.

What.  ``FaceLandmarker.detect(rgb)`` returns every face it finds in an RGB image as
``FaceLandmarks``: the 468 FaceMesh landmarks in full-frame pixel coordinates, mediapipe's
relative depth of each and a score.  ``mouth_estimation`` turns them, with the registered depth
image, into the mouth frame (paper Appendix C, facial keypoint tracking: the mouth pose that the
bite-transfer controller servos to comes from facial keypoints on the RGB-D stream).

Why mediapipe (0.10.14, the legacy ``solutions.face_mesh`` graph) and not dlib.  The usual
alternative is dlib's HOG detector with the 68-point shape predictor (dlib-bin +
face_recognition_models).  FaceMesh gives 468 landmarks with a full inner-lip contour (dlib's
68 points have 8 inner-lip points), runs in a few ms a frame on a CPU (on the fake hardware's
640x480 renders, 2 shared cores: ~5-8 ms a frame tracking, ~13 ms detecting: FaceDetection and
FaceMesh on a crop), tracks between frames (it skips the detector while the previous frame's
landmarks still frame the face) and copes with the ~37 deg off-axis view of the default camera
(mouth within 0.3-3.4 mm of the truth on those renders, test_mouth_tracking.py).  dlib was
measured once, outside the project's environment (dlib-bin 20.0.1, face_recognition_models'
68-point predictor), on the default camera's render: its HOG detector found the face and its
inner-lip midpoint lay 1.5 px from the true mouth pixel, but detector + predictor took 34 ms a
frame (128 ms with one upsampling; 29 ms on the astronaut photo), against 6-9 ms for FaceMesh
tracking on the same two cores: over the tracker's 30 ms budget on its own, with no tracking.
``refine_landmarks`` stays False: with the refined (attention) lips the mouth's median error on
nine rendered head poses was 2.5 mm against 1.5 mm without.

Cropping.  FaceMesh's own face detector looks at a 128x128 downscale of the whole frame and
then runs its landmark model on the face's region.  With ``crop=True`` a ``FaceDetection`` (the
same short-range model) finds the faces on the full frame and FaceMesh runs on a square window
of ``CROP_CONTEXT`` = 2.6 face widths around each (FaceMesh's landmarks on a tight crop of a
yawed face sit 2-3 px off; with this context within 1.5 px, test_sim_camera.py).  Measured on
nine renders of the fake hardware's camera (face ~130 px wide at 0.6 m): the mouth's median
error 1.5 mm with the crop, 1.8 mm on the whole frame (worst 3.4 mm against 5.1 mm); it also
gives each face its own tracking state.  Both modes find faces down to about 75 px wide in a
640x480 frame (not 63 px: the detector's 128x128 input), i.e. to ~1 m from the default camera.

Tracking. Each window has its own FaceMesh (one face each), so that in tracking mode
(``static_image_mode=False``) its tracking state stays valid: the window is kept, frame after
frame, while the face stays near its middle at about its first size; when it drifts
(``RECROP_SHIFT``, ``RECROP_SCALE``) or FaceMesh loses it, the window is dropped and the face is
detected again on that same frame. The detector also runs every ``redetect_interval`` frames
while fewer than ``max_faces`` faces are tracked, for newcomers.

Coordinates: pixel (u = column, v = row) with pixel centres at integers (OpenCV, as
``CameraModel``); mediapipe's normalised coordinates span the pixel edges, so
u = x W - 0.5, v = y H - 0.5.

Units: px.  No rclpy.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

N_LANDMARKS = 468  # FaceMesh without refine_landmarks (refine adds 10 iris points: not needed)

# --- landmark indices (mediapipe's canonical face mesh) ----------------------------------------
UPPER_INNER_LIP = 13   # middle of the upper lip's inner edge
LOWER_INNER_LIP = 14   # middle of the lower lip's inner edge
MOUTH_CORNERS = (61, 291)  # the person's right (image left when facing the camera), left
# the inner-lip ring in order (78 and 308: the inner corners), upper edge then lower edge
INNER_LIP_RING = (78, 191, 80, 81, 82, 13, 312, 311, 310, 415, 308, 324, 318, 402, 317, 14, 87, 178, 88, 95)
# the outer lip ring in order (61, 291: the corners; 0 top, 17 bottom of the lips)
OUTER_LIP_RING = (61, 185, 40, 39, 37, 0, 267, 269, 270, 409, 291, 375, 321, 405, 314, 17, 84, 181, 91, 146)
# pairs (upper, lower) across the inner lips' middle: their mean distance is the lip gap
INNER_LIP_PAIRS = ((82, 87), (13, 14), (312, 317))
FOREHEAD = 10
CHIN = 152
NOSE_BRIDGE = 168
EYE_OUTER_CORNERS = (33, 263)  # person's right, left
EYE_INNER_CORNERS = (133, 362)
# Landmarks on the front of the face that lie near one plane (no nose tip, no jaw contour: the
# contour is on the side of the head and hides at large yaw).  In symmetric pairs, so that a
# curved face's plane is not biased toward one side.  The mouth frame's z is their plane's normal.
FACE_PLANE_LANDMARKS = (
    10, 151, 9, NOSE_BRIDGE,          # forehead, mid forehead, between the brows, nose bridge
    CHIN, 175, 199,                   # chin
    0, 17,                            # lips' top and bottom (outer)
    *EYE_OUTER_CORNERS, *EYE_INNER_CORNERS,
    107, 336,                         # inner ends of the brows
    50, 280, 205, 425, 123, 352,      # cheeks
    *MOUTH_CORNERS,
)

CROP_CONTEXT = 2.6    # crop window side / face width (the detector's box)
RECROP_SHIFT = 0.35   # re-detect when the face's centre moves this many face widths from the window's
RECROP_SCALE = 1.3    # ... or its size changes by more than this factor (either way)
DEFAULT_REDETECT_INTERVAL = 10  # frames: look for new faces while fewer than max_faces are tracked
_MATCH_IOU = 0.3      # a detection overlapping a tracked face this much is that face


@dataclass(frozen=True, eq=False)
class FaceLandmarks:
    """One face's landmarks in one image.

    points: (468, 2) float [px] (u, v), full-frame coordinates, pixel centres at integers.
    z_rel: (468,) float, mediapipe's relative depth times the window's width (about px; smaller =
        nearer the camera; not metric).
    score: the face detector's confidence in [0, 1] of the detection that started this face's
        window (FaceMesh's legacy graph reports no per-face score; 1.0 with ``crop=False``).
    image_size: (W, H) [px] of the image the landmarks came from.
    crop: (x0, y0, x1, y1) [px] the window FaceMesh ran on (columns [x0, x1), rows [y0, y1)).
    """

    points: np.ndarray
    z_rel: np.ndarray
    score: float
    image_size: tuple[int, int]
    crop: tuple[int, int, int, int] = field(default=(0, 0, 0, 0))

    def __post_init__(self):
        pts = np.array(self.points, dtype=float)
        if pts.shape != (N_LANDMARKS, 2):
            raise ValueError(f"FaceLandmarks.points: need shape ({N_LANDMARKS}, 2), got {pts.shape}")
        z = np.array(self.z_rel, dtype=float)
        if z.shape != (N_LANDMARKS,):
            raise ValueError(f"FaceLandmarks.z_rel: need shape ({N_LANDMARKS},), got {z.shape}")
        w, h = (int(v) for v in self.image_size)
        if w < 1 or h < 1:
            raise ValueError(f"FaceLandmarks.image_size: need (W, H) >= 1 px, got {self.image_size}")
        if not np.isfinite(self.score):
            raise ValueError(f"FaceLandmarks.score: need a finite number, got {self.score}")
        pts.setflags(write=False)
        z.setflags(write=False)
        object.__setattr__(self, "points", pts)
        object.__setattr__(self, "z_rel", z)
        object.__setattr__(self, "score", float(self.score))
        object.__setattr__(self, "image_size", (w, h))
        object.__setattr__(self, "crop", tuple(int(v) for v in self.crop))

    @property
    def mouth_px(self) -> np.ndarray:
        """(2,) [px] the mouth centre: the midpoint of the inner-lip landmarks 13 and 14."""
        return 0.5 * (self.points[UPPER_INNER_LIP] + self.points[LOWER_INNER_LIP])

    def box(self) -> np.ndarray:
        """(4,) [px] the landmarks' bounding box (u0, v0, u1, v1)."""
        return np.concatenate([self.points.min(axis=0), self.points.max(axis=0)])


def _mediapipe():
    import mediapipe  # installed with --no-deps (requirements-nodeps.txt) beside opencv-python-headless

    return mediapipe


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two boxes (u0, v0, u1, v1)."""
    iw = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    ih = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = iw * ih
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union if union > 0 else 0.0


@dataclass
class _Track:
    """One face's crop window and its own FaceMesh (the tracking state lives in the graph)."""

    mesh: object
    window: tuple[int, int, int, int]   # (x0, y0, x1, y1) clipped to the image
    centre: np.ndarray                  # (2,) [px] the face's centre when the window was made
    size: float                         # [px] the face's landmark box size (max side) then, 0 until known
    score: float


class FaceLandmarker:
    """Faces and their 468 FaceMesh landmarks in RGB images (see the module docstring).

    max_faces: the most faces returned (>= 1).  static_image_mode: True treats every image on its
    own (detector every call); False tracks between calls (consecutive frames of one camera).
    min_detection_confidence, min_tracking_confidence: in [0, 1], passed to mediapipe.
    crop: detect faces with FaceDetection and run FaceMesh on a window around each (needed for
    faces under ~1/3 of the frame); False runs one FaceMesh on the whole frame.
    redetect_interval: frames between detector runs that look for new faces while fewer than
    max_faces are tracked (tracking mode with crop=True).
    """

    def __init__(self, max_faces: int = 3, static_image_mode: bool = False, min_detection_confidence: float = 0.5,
                 min_tracking_confidence: float = 0.5, crop: bool = True,
                 redetect_interval: int = DEFAULT_REDETECT_INTERVAL):
        if isinstance(max_faces, bool) or not isinstance(max_faces, (int, np.integer)) or max_faces < 1:
            raise ValueError(f"FaceLandmarker.max_faces: need an integer >= 1, got {max_faces!r}")
        for name, v in (("min_detection_confidence", min_detection_confidence),
                        ("min_tracking_confidence", min_tracking_confidence)):
            if not (isinstance(v, (int, float)) and 0.0 <= float(v) <= 1.0):
                raise ValueError(f"FaceLandmarker.{name}: need a number in [0, 1], got {v!r}")
        if isinstance(redetect_interval, bool) or not isinstance(redetect_interval, (int, np.integer)) \
                or redetect_interval < 1:
            raise ValueError(f"FaceLandmarker.redetect_interval: need an integer >= 1, got {redetect_interval!r}")
        self.max_faces = int(max_faces)
        self.static_image_mode = bool(static_image_mode)
        self.min_detection_confidence = float(min_detection_confidence)
        self.min_tracking_confidence = float(min_tracking_confidence)
        self.crop = bool(crop)
        self.redetect_interval = int(redetect_interval)
        mp = _mediapipe()
        self._mp = mp
        self._tracks: list[_Track] = []
        self._spare: list[object] = []   # FaceMesh graphs of dropped tracks, reset, for reuse
        self._frames = 0
        self.detector_runs = 0   # FaceDetection calls so far (crop=True): tracking keeps this low
        self._closed = False
        self._detector = None
        self._full_mesh = None
        if self.crop:
            self._detector = mp.solutions.face_detection.FaceDetection(
                model_selection=0, min_detection_confidence=self.min_detection_confidence)
        else:
            self._full_mesh = self._new_mesh(self.max_faces)

    # --- life cycle ---------------------------------------------------------------------------
    def _new_mesh(self, n: int):
        return self._mp.solutions.face_mesh.FaceMesh(
            static_image_mode=self.static_image_mode, max_num_faces=n, refine_landmarks=False,
            min_detection_confidence=self.min_detection_confidence,
            min_tracking_confidence=self.min_tracking_confidence)

    def close(self) -> None:
        """Release the mediapipe graphs (idempotent)."""
        if self._closed:
            return
        self._closed = True
        graphs = [t.mesh for t in self._tracks] + self._spare + [self._detector, self._full_mesh]
        self._tracks, self._spare = [], []
        for g in graphs:
            if g is not None:
                g.close()

    def __enter__(self) -> FaceLandmarker:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def reset(self) -> None:
        """Forget every tracked face (the next call detects afresh)."""
        for t in self._tracks:
            self._release_mesh(t.mesh)
        self._tracks = []
        if self._full_mesh is not None:
            self._full_mesh.reset()

    @property
    def tracked_windows(self) -> list[tuple[int, int, int, int]]:
        """The crop windows (x0, y0, x1, y1) [px] kept for the next frame (tracking mode)."""
        return [t.window for t in self._tracks]

    def _take_mesh(self):
        return self._spare.pop() if self._spare else self._new_mesh(1)

    def _release_mesh(self, mesh) -> None:
        mesh.reset()
        self._spare.append(mesh)

    # --- detection ----------------------------------------------------------------------------
    @staticmethod
    def _check_image(rgb) -> np.ndarray:
        img = np.asarray(rgb)
        if img.ndim != 3 or img.shape[2] != 3 or img.shape[0] < 1 or img.shape[1] < 1:
            raise ValueError(f"FaceLandmarker.detect: rgb must be an (H, W, 3) image, got shape {img.shape}")
        if img.dtype != np.uint8:
            raise ValueError(f"FaceLandmarker.detect: rgb must be uint8, got {img.dtype}")
        return np.ascontiguousarray(img)

    def detect(self, rgb) -> list[FaceLandmarks]:
        """Every face (at most ``max_faces``) in ``rgb`` (H, W, 3) uint8 RGB; [] when there is none.

        In tracking mode the calls must be consecutive frames of one camera."""
        if self._closed:
            raise ValueError("FaceLandmarker.detect: the landmarker is closed")
        img = self._check_image(rgb)
        h, w = img.shape[:2]
        self._frames += 1
        if not self.crop:
            return self._run_mesh(self._full_mesh, img, (0, 0, w, h), 1.0, (w, h))
        if self.static_image_mode:
            for t in self._tracks:
                self._release_mesh(t.mesh)
            self._tracks = []
        faces: list[FaceLandmarks] = []
        kept: list[_Track] = []
        for t in self._tracks:   # tracked windows first: FaceMesh may skip its detector there
            found = self._track_face(t, img)
            if found is None:
                self._release_mesh(t.mesh)
            else:
                kept.append(t)
                faces.append(found)
        lost = len(kept) < len(self._tracks)
        self._tracks = kept
        if len(kept) < self.max_faces and (self.static_image_mode or lost or not kept
                                           or self._frames % self.redetect_interval == 0):
            faces.extend(self._detect_new(img, [f.box() for f in faces], self.max_faces - len(kept)))
        return faces

    def _run_mesh(self, mesh, img: np.ndarray, window, score: float, size) -> list[FaceLandmarks]:
        x0, y0, x1, y1 = window
        sub = np.ascontiguousarray(img[y0:y1, x0:x1])
        res = mesh.process(sub)
        if not res.multi_face_landmarks:
            return []
        cw, ch = x1 - x0, y1 - y0
        out = []
        for lm in res.multi_face_landmarks:
            arr = np.array([(p.x, p.y, p.z) for p in lm.landmark[:N_LANDMARKS]], dtype=float)
            pts = arr[:, :2] * (cw, ch) - 0.5 + (x0, y0)
            out.append(FaceLandmarks(points=pts, z_rel=arr[:, 2] * cw, score=score, image_size=size, crop=window))
        return out

    def _track_face(self, t: _Track, img: np.ndarray) -> FaceLandmarks | None:
        """FaceMesh on a kept window; None when the face is lost or has drifted from the window."""
        h, w = img.shape[:2]
        found = self._run_mesh(t.mesh, img, t.window, t.score, (w, h))
        if not found:
            return None
        face = found[0]
        if self.static_image_mode:
            return face
        box = face.box()
        size = float(max(box[2] - box[0], box[3] - box[1]))
        centre = 0.5 * (box[:2] + box[2:])
        if t.size == 0.0:   # first frame of this window: remember the face's landmark box
            t.size, t.centre = size, centre
            return face
        if (np.max(np.abs(centre - t.centre)) > RECROP_SHIFT * t.size
                or not 1.0 / RECROP_SCALE <= size / t.size <= RECROP_SCALE):
            return None
        return face

    def _detect_new(self, img: np.ndarray, taken: list[np.ndarray], room: int) -> list[FaceLandmarks]:
        """Run the detector; open a window (and run FaceMesh) for each new face, up to ``room``."""
        h, w = img.shape[:2]
        det = self._detector.process(img)
        self.detector_runs += 1
        if not det.detections or room <= 0:
            return []
        boxes = []
        for d in det.detections:
            bb = d.location_data.relative_bounding_box
            box = np.array([bb.xmin * w, bb.ymin * h, (bb.xmin + bb.width) * w, (bb.ymin + bb.height) * h])
            if box[2] - box[0] < 2.0 or box[3] - box[1] < 2.0:
                continue
            boxes.append((float(d.score[0]) if d.score else 0.0, box))
        boxes.sort(key=lambda sb: -sb[0])
        out: list[FaceLandmarks] = []
        for score, box in boxes:
            if len(out) >= room:
                break
            if any(_iou(box, b) > _MATCH_IOU for b in taken):
                continue
            cx, cy = 0.5 * (box[0] + box[2]), 0.5 * (box[1] + box[3])
            half = 0.5 * CROP_CONTEXT * max(box[2] - box[0], box[3] - box[1])
            window = (int(max(0, np.floor(cx - half))), int(max(0, np.floor(cy - half))),
                      int(min(w, np.ceil(cx + half))), int(min(h, np.ceil(cy + half))))
            if window[2] - window[0] < 8 or window[3] - window[1] < 8:
                continue
            t = _Track(mesh=self._take_mesh(), window=window, centre=np.array([cx, cy]), size=0.0, score=score)
            face = self._track_face(t, img)
            if face is None:
                self._release_mesh(t.mesh)
                continue
            taken.append(face.box())
            out.append(face)
            if self.static_image_mode:
                self._release_mesh(t.mesh)
            else:
                self._tracks.append(t)
        return out
