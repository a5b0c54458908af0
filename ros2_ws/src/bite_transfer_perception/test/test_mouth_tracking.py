"""The mouth tracker's library (face_landmarks, mouth_estimation, mouth_filter): plain pytest, no rclpy.

Real photographs (skimage's astronaut, matplotlib's Grace Hopper) against lip regions measured by
hand; synthetic planar depth with a known normal; the fake hardware's camera renders
(bite_transfer_control, a test-only dependency) against the true mouth frame.
"""

from __future__ import annotations

import statistics
import time

import cv2
import numpy as np
import pytest
import skimage.data
from bite_transfer_control.sim.camera import DEFAULT_CAMERA
from bite_transfer_control.sim.face import load_photo
from bite_transfer_control.sim.scene_render import SceneRenderer, default_snapshot
from bite_transfer_core.frames import DEFAULT_T_BASE_MOUTH
from bite_transfer_core.transforms import axis_angle_to_matrix
from bite_transfer_perception.face_landmarks import (
    INNER_LIP_RING,
    MOUTH_CORNERS,
    N_LANDMARKS,
    OUTER_LIP_RING,
    FaceLandmarker,
    FaceLandmarks,
)
from bite_transfer_perception.mouth_estimation import estimate_mouth, lip_depth, nearest_face, to_base
from bite_transfer_perception.mouth_filter import ConstantVelocityFilter
from bite_transfer_perception.mouth_tracking import MouthTracker, TrackerConfig

# mediapipe 0.10.14 calls protobuf 4.25's deprecated SymbolDatabase.GetPrototype on every process()
pytestmark = pytest.mark.filterwarnings("ignore:SymbolDatabase.GetPrototype:UserWarning")

MOUTH_W, MOUTH_H = 0.05, 0.04  # [m] the user's mouth size (passed through)

# --- hand-measured lips ------------------------------------------------------------------------------
# Measured by hand from the images (crops scaled 12-22x with a pixel grid, pixel centres at
# integers), not from a landmark model.  (u = column, v = row) [px].
# skimage.data.astronaut() (512x512, Eileen Collins, smiling, teeth showing):
ASTRO_CORNERS = ((203.0, 140.0), (244.0, 140.5))   # outer lip corners: image left, image right
ASTRO_LIP_TOP = (222.0, 136.5)                      # top of the upper lip at the middle
ASTRO_LIP_BOTTOM = (222.0, 153.5)                   # bottom of the lower lip at the middle
ASTRO_INNER_MID = (222.0, 144.5)                    # between the inner lip edges (v 141.5 and 147.5)
# matplotlib's grace_hopper.jpg (512x600, mouth closed, thin lips):
GRACE_CORNERS = ((229.0, 280.5), (305.0, 277.0))
GRACE_LIP_TOP = (268.0, 271.0)
GRACE_LIP_BOTTOM = (268.0, 288.5)
GRACE_INNER_MID = (268.0, 278.5)                    # the dark line where the lips meet


def _lip_polygon(corners, top, bottom) -> np.ndarray:
    return np.array([corners[0], top, corners[1], bottom], dtype=np.float32)


def _inside(poly: np.ndarray, uv) -> bool:
    return cv2.pointPolygonTest(poly.reshape(-1, 1, 2), (float(uv[0]), float(uv[1])), False) > 0


# --- fixtures -----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def static_landmarker():
    with FaceLandmarker(max_faces=3, static_image_mode=True) as fl:
        yield fl


@pytest.fixture(scope="module")
def renderer():
    with SceneRenderer(DEFAULT_CAMERA) as r:
        yield r


@pytest.fixture(scope="module")
def astronaut():
    return skimage.data.astronaut()


def _moved_mouth(shift_mouth, yaw_deg: float, pitch_deg: float = 0.0) -> np.ndarray:
    """DEFAULT_T_BASE_MOUTH moved by shift_mouth (3,) [m] (mouth axes), turned about mouth +y, then +x."""
    t = np.eye(4)
    t[:3, :3] = (axis_angle_to_matrix(np.array([0.0, 1.0, 0.0]), np.radians(yaw_deg))
                 @ axis_angle_to_matrix(np.array([1.0, 0.0, 0.0]), np.radians(pitch_deg)))
    t[:3, 3] = shift_mouth
    return DEFAULT_T_BASE_MOUTH @ t


def _view_angle_deg(t_base_mouth: np.ndarray) -> float:
    to_cam = DEFAULT_CAMERA.T_base_camera[:3, 3] - t_base_mouth[:3, 3]
    c = to_cam @ t_base_mouth[:3, 2] / np.linalg.norm(to_cam)
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip(a @ b / np.linalg.norm(a) / np.linalg.norm(b), -1.0, 1.0))))


def _errors(t_est: np.ndarray, t_true: np.ndarray) -> tuple[float, float, float]:
    """(position error [m], +z error [deg], +y error [deg])."""
    return (float(np.linalg.norm(t_est[:3, 3] - t_true[:3, 3])), _angle_deg(t_est[:3, 2], t_true[:3, 2]),
            _angle_deg(t_est[:3, 1], t_true[:3, 1]))


def _plane_depth(shape, K, normal, point) -> np.ndarray:
    """Depth image (H, W) float32 [m] of the plane through point (3,) with normal (3,) (camera frame)."""
    h, w = shape
    v, u = np.mgrid[0:h, 0:w].astype(float)
    rays = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], axis=-1)
    with np.errstate(divide="ignore"):
        z = (normal @ point) / (rays @ normal)
    z[z <= 0] = np.nan
    return z.astype(np.float32)


K_PHOTO = np.array([[500.0, 0.0, 255.5], [0.0, 500.0, 255.5], [0.0, 0.0, 1.0]])  # made up, for the 512x512 photo


# --- (a) the landmark indices ---------------------------------------------------------------------
def test_lip_rings_are_mediapipes_lip_contours():
    from mediapipe.python.solutions.face_mesh_connections import FACEMESH_LIPS

    edges = {frozenset(e) for e in FACEMESH_LIPS}
    for ring in (OUTER_LIP_RING, INNER_LIP_RING):
        ring_edges = {frozenset((ring[i], ring[(i + 1) % len(ring)])) for i in range(len(ring))}
        assert ring_edges <= edges, ring_edges - edges
    assert len(edges) == len(OUTER_LIP_RING) + len(INNER_LIP_RING)
    assert MOUTH_CORNERS[0] in OUTER_LIP_RING and MOUTH_CORNERS[1] in OUTER_LIP_RING


# --- (b) real photographs against hand-measured lips ----------------------------------------------------
@pytest.mark.parametrize("crop", [True, False], ids=["crop", "whole-frame"])
@pytest.mark.parametrize("photo", ["astronaut", "grace_hopper"])
def test_mouth_found_in_hand_measured_lips(photo, crop):
    if photo == "astronaut":
        img, corners, top, bottom, mid = (skimage.data.astronaut(), ASTRO_CORNERS, ASTRO_LIP_TOP, ASTRO_LIP_BOTTOM,
                                          ASTRO_INNER_MID)
    else:
        img, corners, top, bottom, mid = load_photo(), GRACE_CORNERS, GRACE_LIP_TOP, GRACE_LIP_BOTTOM, GRACE_INNER_MID
    with FaceLandmarker(max_faces=3, static_image_mode=True, crop=crop) as fl:
        faces = fl.detect(img)
    assert len(faces) == 1
    face = faces[0]
    assert face.points.shape == (N_LANDMARKS, 2) and face.z_rel.shape == (N_LANDMARKS,)
    assert face.image_size == (img.shape[1], img.shape[0])
    assert 0.5 <= face.score <= 1.0
    poly = _lip_polygon(corners, top, bottom)
    assert _inside(poly, face.mouth_px), f"mouth centre {face.mouth_px} outside the hand-measured lips"
    assert np.linalg.norm(face.mouth_px - mid) < 3.0
    for k, hand in zip(MOUTH_CORNERS, corners):
        err = np.linalg.norm(face.points[k] - hand)
        print(f"{photo} ({'crop' if crop else 'whole'}): corner {k} at {face.points[k].round(1)}, hand {hand}: "
              f"{err:.1f} px; mouth centre {face.mouth_px.round(1)}, hand {mid}")
        assert err < 5.0, f"mouth corner {k} {err:.1f} px from the hand-measured corner"


def test_no_face_gives_an_empty_list(static_landmarker):
    assert static_landmarker.detect(np.zeros((480, 640, 3), np.uint8)) == []
    rng = np.random.default_rng(0)
    assert static_landmarker.detect(rng.integers(0, 256, (480, 640, 3), dtype=np.uint8)) == []
    with FaceLandmarker(crop=False) as fl:
        assert fl.detect(np.full((240, 320, 3), 128, np.uint8)) == []
    with pytest.raises(ValueError, match="rgb"):
        static_landmarker.detect(np.zeros((480, 640), np.uint8))
    with pytest.raises(ValueError, match="uint8"):
        static_landmarker.detect(np.zeros((480, 640, 3), np.float32))
    with pytest.raises(ValueError, match="max_faces"):
        FaceLandmarker(max_faces=0)


# --- (c) synthetic planar depth: the normal and the position --------------------------------------
def test_planar_depth_gives_the_plane_normal_and_a_point_on_it(static_landmarker, astronaut):
    face = static_landmarker.detect(astronaut)[0]
    # a plane 0.6 m away at the mouth's ray, facing the camera but turned 25 deg about an oblique axis
    ray = np.array([(face.mouth_px[0] - 255.5) / 500.0, (face.mouth_px[1] - 255.5) / 500.0, 1.0])
    point = 0.6 * ray
    normal = axis_angle_to_matrix(np.array([0.3, 1.0, 0.2]), np.radians(25.0)) @ np.array([0.0, 0.0, -1.0])
    depth = _plane_depth(astronaut.shape[:2], K_PHOTO, normal, point)
    est = estimate_mouth(face, depth, K_PHOTO, mouth_width=MOUTH_W, mouth_height=MOUTH_H)
    assert est.ok, est.reason
    assert _angle_deg(est.R[:, 2], normal) < 1.0
    assert abs(normal @ (est.position - point)) < 1e-4          # on the plane
    np.testing.assert_allclose(est.position, point, atol=1e-4)   # at the mouth pixel
    np.testing.assert_allclose(est.R.T @ est.R, np.eye(3), atol=1e-9)
    assert np.linalg.det(est.R) == pytest.approx(1.0)
    assert est.R[1, 1] < -0.8                                    # +y is up in the image (camera -y)
    assert est.width == MOUTH_W and est.height == MOUTH_H
    assert est.distance == pytest.approx(np.linalg.norm(point), abs=1e-4)
    assert est.confidence > 0.8
    # robust: one cheek and the forehead read the background (3 m), another patch has no depth
    spoiled = depth.copy()
    spoiled[90:140, 150:195] = 3.0
    spoiled[55:80, 200:250] = 3.0
    spoiled[95:125, 250:300] = np.nan
    est2 = estimate_mouth(face, spoiled, K_PHOTO, mouth_width=MOUTH_W, mouth_height=MOUTH_H)
    assert est2.ok, est2.reason
    assert est2.plane_inliers < est.plane_inliers
    assert _angle_deg(est2.R[:, 2], normal) < 1.0
    np.testing.assert_allclose(est2.position, point, atol=1e-4)
    assert est2.confidence < est.confidence


def test_open_mouth_ratio(static_landmarker, astronaut):
    face = static_landmarker.detect(astronaut)[0]
    depth = np.full(astronaut.shape[:2], 0.6, np.float32)
    # her smile shows the teeth: the inner-lip gap is ~0.15 of the corner width (measured by hand:
    # inner edges 6 px apart, corners 41 px apart)
    est = estimate_mouth(face, depth, K_PHOTO, mouth_width=MOUTH_W, mouth_height=MOUTH_H)
    ratio = est.lip_gap / est.mouth_corner_width
    assert 0.10 < ratio < 0.20, ratio
    assert est.lip_gap == pytest.approx(0.6 * 6.5 / 500.0, rel=0.3)  # ~6.5 px at 0.6 m, f = 500 px
    assert estimate_mouth(face, depth, K_PHOTO, mouth_width=MOUTH_W, mouth_height=MOUTH_H, open_ratio=0.05).is_open
    assert not estimate_mouth(face, depth, K_PHOTO, mouth_width=MOUTH_W, mouth_height=MOUTH_H,
                              open_ratio=0.3).is_open


def test_normal_failures_are_results_with_a_reason(static_landmarker, astronaut):
    face = static_landmarker.detect(astronaut)[0]
    far = np.full(astronaut.shape[:2], 2.3, np.float32)
    est = estimate_mouth(face, far, K_PHOTO, mouth_width=MOUTH_W, mouth_height=MOUTH_H)
    assert not est.ok
    assert est.reason == "mouth at 2.30 m outside the depth range [0.2, 1.5] m"
    assert np.all(np.isnan(est.position)) and est.confidence == 0.0
    holes = np.full(astronaut.shape[:2], 0.6, np.float32)
    lips = face.points[list(OUTER_LIP_RING)]
    u0, v0 = np.floor(lips.min(axis=0)).astype(int) - 3
    u1, v1 = np.ceil(lips.max(axis=0)).astype(int) + 3
    holes[v0:v1, u0:u1] = np.nan
    est = estimate_mouth(face, holes, K_PHOTO, mouth_width=MOUTH_W, mouth_height=MOUTH_H)
    assert not est.ok and est.reason == "no valid depth at the lips"
    holes[v0:v1, u0:u1] = 0.0  # a RealSense's "no reading"
    assert estimate_mouth(face, holes, K_PHOTO, mouth_width=MOUTH_W, mouth_height=MOUTH_H).reason == \
        "no valid depth at the lips"
    with pytest.raises(ValueError, match="not ok"):
        to_base(est, np.eye(4))
    # only the lips have depth: no face plane
    only_lips = np.full(astronaut.shape[:2], np.nan, np.float32)
    only_lips[v0:v1, u0:u1] = 0.6
    est = estimate_mouth(face, only_lips, K_PHOTO, mouth_width=MOUTH_W, mouth_height=MOUTH_H)
    assert not est.ok and est.reason.startswith("too few face landmarks with valid depth")


def test_bad_input_raises_value_error_naming_the_field(static_landmarker, astronaut):
    face = static_landmarker.detect(astronaut)[0]
    depth = np.full(astronaut.shape[:2], 0.6, np.float32)
    kw = dict(mouth_width=MOUTH_W, mouth_height=MOUTH_H)
    bad_k = [K_PHOTO[:2], np.where(np.eye(3) == 1, np.nan, K_PHOTO), np.diag([0.0, 500.0, 1.0]),
             np.diag([500.0, -1.0, 1.0]), np.array([[500.0, 0, 255.5], [0, 500.0, 255.5], [0, 0, 2.0]])]
    for k in bad_k:
        with pytest.raises(ValueError, match="K"):
            estimate_mouth(face, depth, k, **kw)
    with pytest.raises(ValueError, match="depth: shape"):
        estimate_mouth(face, np.full((480, 640), 0.6, np.float32), K_PHOTO, **kw)
    with pytest.raises(ValueError, match="depth"):
        estimate_mouth(face, (depth * 1000).astype(np.uint16), K_PHOTO, **kw)
    with pytest.raises(ValueError, match="mouth_width"):
        estimate_mouth(face, depth, K_PHOTO, mouth_width=0.0, mouth_height=MOUTH_H)
    with pytest.raises(ValueError, match="depth_range"):
        estimate_mouth(face, depth, K_PHOTO, **kw, depth_range=(1.0, 0.5))
    with pytest.raises(ValueError, match="face"):
        estimate_mouth("face", depth, K_PHOTO, **kw)
    with pytest.raises(ValueError, match="K"):
        nearest_face([face], depth, np.zeros((3, 3)))
    est = estimate_mouth(face, depth, K_PHOTO, **kw)
    with pytest.raises(ValueError, match="T_base_camera"):
        to_base(est, np.diag([1.0, 1.0, -1.0, 1.0]))
    with pytest.raises(ValueError, match="points"):
        FaceLandmarks(points=np.zeros((68, 2)), z_rel=np.zeros(68), score=1.0, image_size=(640, 480))


# --- (d) several faces ----------------------------------------------------------------------------
def test_nearest_of_two_faces(static_landmarker, astronaut):
    head = cv2.resize(astronaut[0:300, 80:380], (250, 250), interpolation=cv2.INTER_AREA)
    canvas = np.full((480, 640, 3), 200, np.uint8)
    depth = np.full((480, 640), 2.0, np.float32)  # the wall
    for x0, z in ((40, 0.9), (350, 0.55)):       # left head 0.9 m, right head 0.55 m away
        canvas[115:365, x0:x0 + 250] = head
        depth[115:365, x0:x0 + 250] = z
    faces = static_landmarker.detect(canvas)
    assert len(faces) == 2
    k = DEFAULT_CAMERA.K
    i = nearest_face(faces, depth, k)
    assert faces[i].mouth_px[0] > 350 and lip_depth(faces[i], depth) == pytest.approx(0.55)
    assert lip_depth(faces[1 - i], depth) == pytest.approx(0.9)
    # swap the depths: the other face is nearer
    swapped = np.where(depth == 0.9, 0.55, np.where(depth == 0.55, 0.9, depth)).astype(np.float32)
    assert faces[nearest_face(faces, swapped, k)].mouth_px[0] < 320
    assert nearest_face(faces, np.full_like(depth, np.nan), k) is None
    assert nearest_face([], depth, k) is None
    # tracking mode keeps both faces' windows: the detector runs once, FaceMesh tracks each face
    with FaceLandmarker(max_faces=3, static_image_mode=False) as fl:
        for _ in range(4):
            tracked = fl.detect(canvas)
            assert len(tracked) == 2
            assert sorted(f.mouth_px[0] for f in tracked) == pytest.approx(sorted(f.mouth_px[0] for f in faces),
                                                                           abs=2.0)
        assert fl.detector_runs == 1 and len(fl.tracked_windows) == 2
    with FaceLandmarker(max_faces=1, static_image_mode=True) as fl:
        assert len(fl.detect(canvas)) == 1  # max_faces caps the list


# --- (e) the fake hardware's camera ---------------------------------------------------------------
POSES = [((0.0, 0.0, 0.0), 0.0, 0.0), ((-0.02, 0.03, 0.0), 10.0, 0.0), ((0.03, -0.03, 0.03), -5.0, 0.0),
         ((0.02, 0.0, 0.0), 20.0, 0.0), ((0.0, 0.02, -0.02), -5.0, 8.0), ((0.0, 0.0, 0.02), 0.0, -10.0)]


@pytest.mark.parametrize("shift, yaw, pitch", POSES,
                         ids=["default", "up-turned", "down-away", "yaw20", "yaw-5-nod", "tilt-back"])
def test_rendered_mouth_pose(renderer, static_landmarker, shift, yaw, pitch):
    cam = DEFAULT_CAMERA
    truth = _moved_mouth(shift, yaw, pitch)
    angle = _view_angle_deg(truth)
    assert angle < 45.0
    rgb, depth = renderer.render(default_snapshot("carrot", T_base_mouth=truth, robot=renderer.robot))
    faces = static_landmarker.detect(rgb)
    assert len(faces) == 1
    est = estimate_mouth(faces[0], depth, cam.K, mouth_width=MOUTH_W, mouth_height=MOUTH_H)
    assert est.ok, est.reason
    dp, dz, dy = _errors(to_base(est, cam.T_base_camera), truth)
    print(f"render {shift} yaw {yaw} pitch {pitch} (seen {angle:.0f} deg off-axis): position {dp * 1e3:.1f} mm, "
          f"normal {dz:.2f} deg, up {dy:.1f} deg, confidence {est.confidence:.2f}")
    assert dp < 0.01 and dz < 10.0 and dy < 15.0
    assert not est.is_open   # the photo's mouth is closed
    assert est.confidence > 0.5
    assert est.distance == pytest.approx(np.linalg.norm(cam.to_camera(truth[:3, 3])), abs=0.01)


def test_tracking_a_moving_head_with_the_filter(renderer):
    cam = DEFAULT_CAMERA
    rate = 10.0
    filt = ConstantVelocityFilter()
    det_ms, est_ms, raw_err, filt_err = [], [], [], []
    with FaceLandmarker(max_faces=1, static_image_mode=False) as fl:
        for k in range(12):
            t = k / rate
            truth = _moved_mouth((0.01 * k - 0.05, 0.004 * k, 0.0), -5.0 + 1.5 * k)  # 1 cm steps, turning
            rgb, depth = renderer.render(default_snapshot("carrot", T_base_mouth=truth, robot=renderer.robot))
            if k == 8:  # a dropped frame: bridge it with the filter's prediction
                pred = filt.predict(t)
                assert pred is not None
                dp, dz, dy = _errors(pred, truth)
                print(f"bridged frame {k}: position {dp * 1e3:.1f} mm, normal {dz:.2f} deg, up {dy:.1f} deg")
                assert dp < 0.01 and dz < 10.0 and dy < 15.0
                continue
            t0 = time.perf_counter()
            faces = fl.detect(rgb)
            t1 = time.perf_counter()
            assert len(faces) == 1, f"frame {k}: {len(faces)} faces"
            est = estimate_mouth(faces[0], depth, cam.K, mouth_width=MOUTH_W, mouth_height=MOUTH_H)
            t2 = time.perf_counter()
            det_ms.append(1e3 * (t1 - t0))
            est_ms.append(1e3 * (t2 - t1))
            assert est.ok, est.reason
            t_base_mouth = to_base(est, cam.T_base_camera)
            smoothed = filt.update(t, t_base_mouth)
            assert filt.last_event in ("start", "update"), filt.last_event
            for errs, pose in ((raw_err, t_base_mouth), (filt_err, smoothed)):
                dp, dz, dy = _errors(pose, truth)
                errs.append(dp)
                assert dp < 0.01 and dz < 10.0 and dy < 15.0, f"frame {k}: {dp * 1e3:.1f} mm {dz:.1f} {dy:.1f} deg"
        assert len(fl.tracked_windows) == 1
        # tracking: the detector ran on the first frame and when the head left its window, not every frame
        print(f"moving head: the face detector ran on {fl.detector_runs} of 11 frames")
        assert 1 <= fl.detector_runs <= 5
    print(f"moving head: position error raw median {1e3 * np.median(raw_err):.1f} mm (max {1e3 * max(raw_err):.1f}),"
          f" filtered median {1e3 * np.median(filt_err):.1f} mm (max {1e3 * max(filt_err):.1f})")
    print(f"640x480 per frame, tracking mode: FaceLandmarker.detect median {statistics.median(det_ms):.1f} ms "
          f"(first {det_ms[0]:.1f} ms), estimate_mouth median {statistics.median(est_ms):.2f} ms")


def test_per_frame_times_static(renderer, static_landmarker):
    rgb, depth = renderer.render(default_snapshot("carrot", robot=renderer.robot))
    det, est = [], []
    for _ in range(5):
        t0 = time.perf_counter()
        faces = static_landmarker.detect(rgb)
        t1 = time.perf_counter()
        estimate_mouth(faces[0], depth, DEFAULT_CAMERA.K, mouth_width=MOUTH_W, mouth_height=MOUTH_H)
        t2 = time.perf_counter()
        det.append(1e3 * (t1 - t0))
        est.append(1e3 * (t2 - t1))
    print(f"640x480 static mode: FaceLandmarker.detect median {statistics.median(det):.1f} ms, "
          f"estimate_mouth median {statistics.median(est):.2f} ms")
    assert len(faces) == 1


@pytest.mark.parametrize("bridge", [0.0, 0.25])
def test_occlusion_bridge(renderer, bridge):
    """A frame without a face (the fork in front of it) soon after good ones: with occlusion_bridge the
    filter's prediction stands in (bridged, half the confidence, the reason kept); later, or with 0,
    ``detected`` is false."""
    cam = DEFAULT_CAMERA
    tracker = MouthTracker(TrackerConfig(T_base_camera=cam.T_base_camera, camera_rate=10.0,
                                         occlusion_bridge=bridge))
    try:
        rgb, depth = renderer.render(default_snapshot("carrot", robot=renderer.robot))
        for k in range(3):
            good = tracker.process(0.1 * k, rgb, depth, cam.K, now=0.1 * k + 0.05)
            assert good.detected and not good.bridged, good.reason
        blank = np.zeros_like(rgb)
        first = tracker.process(0.3, blank, depth, cam.K, now=0.35)
        if bridge:
            assert first.detected and first.bridged and "no face" in first.reason
            assert first.confidence == pytest.approx(0.5 * good.confidence)
            dp, _, _ = _errors(first.T_base_mouth, good.T_base_mouth)
            assert dp < 0.002  # a still head: the prediction stays where it was
        else:
            assert not first.detected and first.reason == "no face in the image"
        late = tracker.process(0.2 + bridge + 0.1, blank, depth, cam.K, now=0.2 + bridge + 0.15)
        assert not late.detected and late.stamp == pytest.approx(0.2)  # the last good estimate's stamp
    finally:
        tracker.close()


@pytest.mark.parametrize("gate", [0.0, 0.012])
def test_innovation_gate(renderer, gate):
    """A measurement 3 cm off the prediction (what the fork hiding part of the face did to the estimate)
    is not taken with max_innovation: the held prediction is reported (bridged); without it, it is."""
    cam = DEFAULT_CAMERA
    tracker = MouthTracker(TrackerConfig(T_base_camera=cam.T_base_camera, camera_rate=10.0, occlusion_bridge=1.0,
                                         max_innovation=gate))
    try:
        rgb, depth = renderer.render(default_snapshot("carrot", robot=renderer.robot))
        for k in range(3):
            good = tracker.process(0.1 * k, rgb, depth, cam.K, now=0.1 * k + 0.05)
            assert good.detected and not good.bridged, good.reason
        moved = _moved_mouth((0.03, 0.0, 0.0), 0.0)
        rgb2, depth2 = renderer.render(default_snapshot("carrot", T_base_mouth=moved, robot=renderer.robot))
        rep = tracker.process(0.3, rgb2, depth2, cam.K, now=0.35)
        assert rep.detected
        shift = float(np.linalg.norm(rep.T_base_mouth[:3, 3] - good.T_base_mouth[:3, 3]))
        if gate:
            assert rep.bridged and "from its prediction" in rep.reason and shift < 0.003, (rep.reason, shift)
        else:
            assert not rep.bridged and shift > 0.015, shift
    finally:
        tracker.close()


def test_fork_hold(renderer):
    """Fork points in front of the mouth (between it and the camera): the frame is not measured, the
    estimate is held (bridged) for fork_hold; points away from the mouth do not count."""
    cam = DEFAULT_CAMERA
    tracker = MouthTracker(TrackerConfig(T_base_camera=cam.T_base_camera, camera_rate=10.0, fork_hold=2.0))
    try:
        rgb, depth = renderer.render(default_snapshot("carrot", robot=renderer.robot))
        for k in range(3):
            good = tracker.process(0.1 * k, rgb, depth, cam.K, now=0.1 * k + 0.05)
            assert good.detected and not good.bridged, good.reason
        mouth = good.T_base_mouth[:3, 3]
        to_cam = cam.T_base_camera[:3, 3] - mouth
        in_front = mouth + 0.06 * to_cam / np.linalg.norm(to_cam) + np.random.default_rng(0).normal(0, 0.003, (50, 3))
        blank = np.zeros_like(rgb)
        held = tracker.process(0.3, blank, depth, cam.K, now=0.35, occluders=in_front)
        assert held.detected and held.bridged and "fork is in front" in held.reason
        late = tracker.process(2.5, blank, depth, cam.K, now=2.55, occluders=in_front)
        assert not late.detected  # beyond fork_hold
        far = tracker.process(0.4, blank, depth, cam.K, now=0.45, occluders=in_front + np.array([0.0, 0.0, 0.25]))
        assert not far.detected and far.reason == "no face in the image"
    finally:
        tracker.close()


# Arm joint angles [rad] from planned carrot bites (ce, seeds 2-10, 1 cm steps) where the fork, the
# food or the arm hides part of the face from the fake camera (320x240, the feeding graph's).
OCCLUDED_Q = [
    [-1.082, -0.793, 1.456, -2.479, 1.387, 3.774, 0.394],   # the hand over the lips
    [0.756, -1.086, -0.848, -2.753, -0.264, 3.232, -2.103],  # the arm over the chin
    [-0.027, -0.627, 0.002, -2.173, 0.037, 2.223, -0.684],   # the carrot over the chin (vertical)
    [-0.051, -0.561, 0.014, -2.19, 0.072, 2.285, -0.544],
    [-0.053, -0.535, 0.02, -2.167, 0.079, 2.287, -0.519],
    [0.044, -0.496, -0.007, -2.134, -0.145, 2.258, -1.127],  # the carrot over half the lips and the chin
    [0.048, -0.459, -0.009, -2.091, -0.141, 2.243, -1.131],
]


def test_partly_hidden_face_gives_the_mouth_or_says_hidden(static_landmarker):
    """The fork, the food or the arm in front of the face: each estimate is within 10 mm of the true
    mouth (the face plane's consensus fit ignores the occluder's depths, the lip offset only counts
    the lips) or refused as "mouth hidden" (most lip landmarks read something in front of the face);
    never a mouth centimetres off, as a least-squares plane and the lips' median depth gave."""
    cam = DEFAULT_CAMERA.scaled(320, 240)
    truth = DEFAULT_T_BASE_MOUTH
    found, hidden = [], 0
    with SceneRenderer(cam) as r:
        for q in OCCLUDED_Q:
            rgb, depth = r.render(default_snapshot("carrot", q=q, robot=r.robot))
            faces = static_landmarker.detect(rgb)
            assert len(faces) == 1
            est = estimate_mouth(faces[0], depth, cam.K, mouth_width=MOUTH_W, mouth_height=MOUTH_H)
            if not est.ok:
                assert est.reason.startswith("mouth hidden"), est.reason
                hidden += 1
                continue
            dp, dz, _ = _errors(to_base(est, cam.T_base_camera), truth)
            found.append(dp)
            assert dp < 0.01 and dz < 10.0, f"q {q}: {dp * 1e3:.1f} mm, normal {dz:.1f} deg"
    print(f"partly hidden face: {len(found)} estimates (max {1e3 * max(found):.1f} mm), {hidden} refused as hidden")
    assert len(found) >= 4
