"""The fake hardware's camera (sim/camera.py, sim/face.py, sim/scene_render.py, sim/render.py): plain pytest, no rclpy.

The images are real TinyRenderer renders; the face is found by a real landmark model
(mediapipe 0.10.14's FaceMesh); the render process is a real spawned child.
"""

from __future__ import annotations

import colorsys
import os
import signal
import time

import cv2
import numpy as np
import pybullet as p
import pytest
from bite_transfer_control.sim.camera import CAMERA_FRAME, DEFAULT_CAMERA, CameraModel, look_at
from bite_transfer_control.sim.face import (
    PHOTO_CROP,
    PHOTO_MOUTH_PX,
    face_assets,
    face_scale,
    face_texture,
    load_photo,
)
from bite_transfer_control.sim.render import (
    LABEL_FOOD,
    LABEL_PERSON,
    RenderProcess,
    SceneRenderer,
    default_snapshot,
)
from bite_transfer_control.sim.state import FOOD_COLOURS
from bite_transfer_core.frames import DEFAULT_T_BASE_MOUTH
from bite_transfer_core.transforms import axis_angle_to_matrix

# mediapipe 0.10.14 calls protobuf 4.25's deprecated SymbolDatabase.GetPrototype on every process()
pytestmark = pytest.mark.filterwarnings("ignore:SymbolDatabase.GetPrototype:UserWarning")

INNER_LIPS = (13, 14)  # FaceMesh: upper and lower inner-lip midpoints


# --- fixtures -------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def renderer():
    with SceneRenderer(DEFAULT_CAMERA) as r:
        yield r


def _mediapipe():
    import mediapipe  # requirements-nodeps.txt: a missing landmark model fails these tests, never skips them

    return mediapipe


@pytest.fixture(scope="module")
def face_mesh():
    mp = _mediapipe()
    with mp.solutions.face_mesh.FaceMesh(static_image_mode=True, max_num_faces=1, refine_landmarks=False,
                                         min_detection_confidence=0.5) as fm:
        yield fm


@pytest.fixture(scope="module")
def face_detector():
    mp = _mediapipe()
    with mp.solutions.face_detection.FaceDetection(model_selection=0, min_detection_confidence=0.5) as fd:
        yield fd


# --- helpers --------------------------------------------------------------------------------
def _mouth_px(face_mesh, rgb: np.ndarray) -> np.ndarray | None:
    """(u, v) [px] of the inner-lip midpoint that FaceMesh finds in rgb (H, W, 3), or None."""
    res = face_mesh.process(np.ascontiguousarray(rgb))
    if not res.multi_face_landmarks:
        return None
    lm = res.multi_face_landmarks[0].landmark
    h, w = rgb.shape[:2]
    pts = np.array([[lm[i].x * w, lm[i].y * h] for i in INNER_LIPS])
    return pts.mean(axis=0) - 0.5  # normalised coordinates span the pixel edges: centres at integers


def _find_mouth(face_detector, face_mesh, rgb: np.ndarray) -> np.ndarray:
    """The mouth pixel (u, v) in a camera image: detect the face, crop a square around it (FaceMesh
    works at 128x128 on the whole frame otherwise), run FaceMesh on the crop.  The crop keeps some
    context (2.6 face widths): FaceMesh's landmarks on a tight crop of this yawed face sit 2-3 px
    off, on this one within 1.5 px."""
    det = face_detector.process(np.ascontiguousarray(rgb))
    assert det.detections, "the face detector found no face in the render"
    h, w = rgb.shape[:2]
    bb = det.detections[0].location_data.relative_bounding_box
    cx, cy = (bb.xmin + bb.width / 2) * w, (bb.ymin + bb.height / 2) * h
    half = 1.3 * max(bb.width * w, bb.height * h)
    x0, y0 = int(max(0, cx - half)), int(max(0, cy - half))
    x1, y1 = int(min(w, cx + half)), int(min(h, cy + half))
    uv = _mouth_px(face_mesh, rgb[y0:y1, x0:x1])
    assert uv is not None, f"FaceMesh found no landmarks in the face crop [{x0}:{x1}, {y0}:{y1}]"
    return uv + (x0, y0)


def _bilinear(img: np.ndarray, u: float, v: float) -> float:
    i, j = int(np.floor(v)), int(np.floor(u))
    a, b = v - i, u - j
    top = (1 - b) * img[i, j] + b * img[i, j + 1]
    bottom = (1 - b) * img[i + 1, j] + b * img[i + 1, j + 1]
    return float((1 - a) * top + a * bottom)


def _ray_mesh_depth(origins: np.ndarray, dirs: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Nearest hit distance t (N,) along rays origins (3,) + t dirs (N, 3) with triangles (F, 3, 3)
    (Moller-Trumbore); inf where a ray misses."""
    v0, e1, e2 = triangles[:, 0], triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0]
    pvec = np.cross(dirs[:, None, :], e2[None])                   # (N, F, 3)
    det = np.einsum("fk,nfk->nf", e1, pvec)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / det
        tvec = origins[None, :] - v0                              # (F, 3)
        u = np.einsum("fk,nfk->nf", tvec, pvec) * inv
        qvec = np.cross(tvec, e1)                                 # (F, 3)
        v = np.einsum("nk,fk->nf", dirs, qvec) * inv
        t = np.einsum("fk,fk->f", e2, qvec)[None] * inv
    ok = (np.abs(det) > 1e-15) & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0)
    return np.where(ok, t, np.inf).min(axis=1)


def _moved_mouth(shift_mouth, yaw_deg: float) -> np.ndarray:
    """DEFAULT_T_BASE_MOUTH moved by shift_mouth (3,) [m] (mouth axes) and turned about mouth +y."""
    t = np.eye(4)
    t[:3, :3] = axis_angle_to_matrix(np.array([0.0, 1.0, 0.0]), np.radians(yaw_deg))
    t[:3, 3] = shift_mouth
    return DEFAULT_T_BASE_MOUTH @ t


def _view_angle_deg(cam: CameraModel, t_base_mouth: np.ndarray) -> float:
    """Angle between the face's normal (mouth +z) and the direction to the camera [deg]."""
    to_cam = cam.T_base_camera[:3, 3] - t_base_mouth[:3, 3]
    c = to_cam @ t_base_mouth[:3, 2] / np.linalg.norm(to_cam)
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


# --- the camera model -------------------------------------------------------------------------
def test_camera_model_rejects_unphysical_values():
    good = dict(width=640, height=480, fx=615.0, fy=615.0, cx=319.5, cy=239.5, near=0.05, far=3.0,
                T_base_camera=np.eye(4))
    CameraModel(**good)
    bad = [
        ({"width": 0}, "width"), ({"height": 2.5}, "height"), ({"width": True}, "width"),
        ({"fx": 0.0}, "fx"), ({"fy": -1.0}, "fy"), ({"fx": float("nan")}, "fx"),
        ({"cx": 700.0}, "cx"), ({"cy": -3.0}, "cy"),
        ({"near": 0.0}, "near"), ({"far": 0.04}, "far"), ({"near": 1e-6, "far": 3.0}, "far / near"),
        ({"T_base_camera": np.eye(3)}, "T_base_camera"), ({"T_base_camera": np.diag([1.0, 1.0, -1.0, 1.0])},
                                                          "T_base_camera"),
    ]
    for change, field in bad:
        with pytest.raises(ValueError, match=field.replace("/", "\\/")):
            CameraModel(**{**good, **change})


def test_matrices_are_consistent_with_the_intrinsics():
    cam = DEFAULT_CAMERA
    assert cam.frame_id == CAMERA_FRAME == "camera_color_optical_frame"
    assert (cam.width, cam.height, cam.fx, cam.fy, cam.cx, cam.cy) == (640, 480, 615.0, 615.0, 319.5, 239.5)
    np.testing.assert_allclose(cam.K, [[615.0, 0, 319.5], [0, 615.0, 239.5], [0, 0, 1]])
    np.testing.assert_allclose(cam.P[:, :3], cam.K)
    np.testing.assert_allclose(cam.P[:, 3], 0.0)
    proj = cam.projection_matrix()
    assert len(proj) == 16 and proj[0] * cam.width / 2 == pytest.approx(cam.fx)
    assert proj[5] * cam.height / 2 == pytest.approx(cam.fy)
    # the view matrix (column-major) takes the camera position to the eye origin, the target to -z
    view = np.array(cam.view_matrix()).reshape(4, 4, order="F")
    np.testing.assert_allclose(view @ np.append(cam.T_base_camera[:3, 3], 1.0), [0, 0, 0, 1], atol=1e-12)
    target_eye = view @ np.array([0.55, 0.0, 0.56, 1.0])
    np.testing.assert_allclose(target_eye[:2], 0.0, atol=1e-12)
    assert target_eye[2] < 0
    # depth buffer: d = 0 -> near, d = 1 -> far, and the GL projection's own z inverts the formula
    np.testing.assert_allclose(cam.depth_from_buffer(np.zeros((480, 640)))[0, 0], cam.near, rtol=1e-6)
    np.testing.assert_allclose(cam.depth_from_buffer(np.ones(480 * 640))[0, 0], cam.far, rtol=1e-6)
    z = 0.6
    clip = cam.projection_matrix_gl() @ np.array([0.0, 0.0, -z, 1.0])
    d = 0.5 * (clip[2] / clip[3]) + 0.5
    assert cam.depth_from_buffer(np.full((480, 640), d))[0, 0] == pytest.approx(z, rel=1e-5)
    # project / deproject round trip, in base
    rng = np.random.default_rng(0)
    uv = rng.uniform((0, 0), (640, 480), (50, 2))
    depth = rng.uniform(0.3, 2.0, 50)
    pts = cam.to_base(cam.deproject(uv[:, 0], uv[:, 1], depth))
    np.testing.assert_allclose(cam.project(pts), uv, atol=1e-9)
    np.testing.assert_allclose(cam.to_camera(pts)[:, 2], depth, atol=1e-12)
    assert np.all(np.isnan(cam.project(cam.to_base(np.array([[0.0, 0.0, -1.0]])))))
    img = cam.deproject_image(np.full((480, 640), 0.5))
    np.testing.assert_allclose(img[10, 20], cam.deproject(20, 10, 0.5))
    # a quarter-size camera keeps the field of view
    small = cam.scaled(320, 240)
    assert (small.fx, small.cx, small.cy) == (307.5, 159.5, 119.5)


def test_look_at_gives_an_optical_frame():
    t = look_at((0.1, -0.3, 0.7), (0.5, 0.0, 0.5))
    r = t[:3, :3]
    np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-12)
    assert np.linalg.det(r) == pytest.approx(1.0)
    forward = np.array([0.4, 0.3, -0.2]) / np.linalg.norm([0.4, 0.3, -0.2])
    np.testing.assert_allclose(r[:, 2], forward, atol=1e-12)
    assert r[2, 0] == pytest.approx(0.0, abs=1e-12)  # +x (image right) is level: no roll
    assert r[2, 1] < 0                                 # +y (image down) points down
    with pytest.raises(ValueError, match="coincide"):
        look_at((0, 0, 1), (0, 0, 1))
    with pytest.raises(ValueError, match="parallel"):
        look_at((0, 0, 1), (0, 0, 0))


def test_default_camera_sees_the_face_and_the_food(renderer):
    cam = DEFAULT_CAMERA
    mouth = DEFAULT_T_BASE_MOUTH[:3, 3]
    dist = np.linalg.norm(cam.to_camera(mouth))
    assert 0.5 <= dist <= 0.7
    assert _view_angle_deg(cam, DEFAULT_T_BASE_MOUTH) < 40.0
    snap = default_snapshot("carrot", robot=renderer.robot)
    for point in (mouth, snap.T_base_food[:3, 3], renderer.robot.fk(snap.q)[:3, 3]):
        u, v = cam.project(point)
        assert 20 < u < cam.width - 20 and 20 < v < cam.height - 20


# --- (b) project() against the rendered image ----------------------------------------------------
@pytest.mark.parametrize("intrinsics", [None, (600.0, 580.0, 300.3, 260.7)], ids=["default", "off-centre"])
def test_project_matches_the_rendered_image(renderer, intrinsics):
    """Small spheres at known points: their image centroids lie where project() puts their centres."""
    cam = DEFAULT_CAMERA
    r = renderer
    if intrinsics is not None:
        fx, fy, cx, cy = intrinsics
        cam = CameraModel(640, 480, fx, fy, cx, cy, cam.near, cam.far, cam.T_base_camera)
        r = SceneRenderer(cam)
    try:
        snap = default_snapshot(None, robot=r.robot)
        _, depth0 = r.render(snap)
        # five spheres, near the edges and the corners, where the scene shows background
        pix = np.array([[60.0, 300.0], [580.0, 70.0], [70.0, 430.0], [590.0, 430.0], [520.0, 250.0]])
        ranges = np.array([0.45, 0.55, 0.65, 0.5, 0.6])
        for (u, v), z in zip(pix.astype(int), ranges):
            assert depth0[v - 10:v + 11, u - 10:u + 11].min() > z + 0.05, "a sphere would be hidden"
        centres = cam.to_base(cam.deproject(pix[:, 0], pix[:, 1], ranges))
        radius = 0.005
        vis = p.createVisualShape(p.GEOM_SPHERE, radius=radius, physicsClientId=r.client)
        bodies = [p.createMultiBody(0.0, -1, vis, c.tolist(), physicsClientId=r.client) for c in centres]
        try:
            _, depth1 = r.render(snap)
        finally:
            for b in bodies:
                p.removeBody(b, physicsClientId=r.client)
        changed = depth1 < depth0 - 1e-3
        vv, uu = np.nonzero(changed)
        expected = cam.project(centres)
        nearest = np.argmin(np.linalg.norm(np.stack([uu, vv], 1)[:, None] - expected[None], axis=2), axis=1)
        for k in range(len(centres)):
            sel = nearest == k
            assert sel.sum() > 30, f"sphere {k} not in the image"
            centroid = np.array([uu[sel].mean(), vv[sel].mean()])
            assert np.linalg.norm(centroid - expected[k]) < 0.5, (k, centroid, expected[k])
            # the nearest depth is the sphere's front: centre depth minus the radius
            front = depth1[vv[sel], uu[sel]].min()
            assert front == pytest.approx(ranges[k] - radius, abs=1e-3)
    finally:
        if r is not renderer:
            r.close()


# --- (a) depth -> centroid ------------------------------------------------------------------
def test_depth_deprojects_the_food_onto_its_mesh(renderer):
    cam = DEFAULT_CAMERA
    snap = default_snapshot("carrot", robot=renderer.robot)
    _, depth, labels = renderer.render_labelled(snap)
    vv, uu = np.nonzero(labels == LABEL_FOOD)
    assert len(uu) > 300
    pts_cam = cam.deproject(uu, vv, depth[vv, uu])
    pts = cam.to_base(pts_cam)
    # truth: the same pixels' rays cast on the true food mesh in base
    t_food = snap.T_base_food
    tris = (snap.food.vertices @ t_food[:3, :3].T + t_food[:3, 3])[snap.food.faces]
    rays = cam.deproject(uu, vv, np.ones(len(uu)))
    dirs = rays @ cam.T_base_camera[:3, :3].T
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    t_hit = _ray_mesh_depth(cam.T_base_camera[:3, 3], dirs, tris)
    hit = np.isfinite(t_hit)
    assert hit.mean() > 0.97
    truth = cam.T_base_camera[:3, 3] + t_hit[hit, None] * dirs[hit]
    err = np.linalg.norm(pts[hit] - truth, axis=1)
    assert np.median(err) < 1e-3 and np.percentile(err, 95) < 2e-3
    centroid_err = np.linalg.norm(pts.mean(axis=0) - truth.mean(axis=0))
    assert centroid_err < 5e-3
    assert centroid_err < 1e-3  # what it is here: 0.1-0.3 mm
    # and the visible surface lies on the camera's side of the food, within its size of the centroid
    assert np.linalg.norm(pts.mean(axis=0) - t_food[:3, 3]) < 0.6 * np.linalg.norm(snap.food.vertices, axis=1).max()


# --- (d) the food's colour -------------------------------------------------------------------
@pytest.mark.parametrize("food_type", ["carrot", "celery", "strawberry", "cantaloupe"])
def test_food_pixels_have_the_food_colour(renderer, food_type):
    snap = default_snapshot(food_type, robot=renderer.robot, version=hash(food_type) % 1000)
    rgb, _, labels = renderer.render_labelled(snap)
    food = labels == LABEL_FOOD
    assert food.sum() > 150
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV_FULL)[food].astype(float)  # hue 0-255 for 0-360 deg
    hue = hsv[:, 0] * 360.0 / 256.0
    mean_hue = np.degrees(np.angle(np.mean(np.exp(1j * np.radians(hue)))))
    r, g, b = FOOD_COLOURS[food_type][:3]
    h_true, s_true, _ = colorsys.rgb_to_hsv(r, g, b)
    dh = (mean_hue - 360.0 * h_true + 180.0) % 360.0 - 180.0
    assert abs(dh) < 6.0, (food_type, mean_hue, 360 * h_true)
    assert np.median(hsv[:, 1]) / 255.0 == pytest.approx(s_true, abs=0.08)  # shading keeps the saturation
    assert np.percentile(rgb[food].max(axis=1), 99) < 255  # no channel saturates


# --- the face --------------------------------------------------------------------------------
def test_photo_mouth_pixel_re_measured(face_mesh):
    photo = load_photo()
    uv = _mouth_px(face_mesh, photo)
    assert np.linalg.norm(uv - PHOTO_MOUTH_PX) < 1.0
    # the texture (crop, faded edges) still shows the mouth there (within 2 mm on the face)
    tex = face_texture(photo)
    x0, y0 = PHOTO_CROP[:2]
    uv_tex = _mouth_px(face_mesh, tex) + (x0, y0)
    assert np.linalg.norm(uv_tex - PHOTO_MOUTH_PX) * face_scale() < 2e-3


def test_face_obj_puts_the_photo_mouth_at_the_origin():
    obj_path, png_path = face_assets()
    tex = cv2.imread(png_path)
    x0, y0, x1, y1 = PHOTO_CROP
    assert tex.shape[:2] == (y1 - y0, x1 - x0)
    v, vt = [], []
    for line in open(obj_path):
        if line.startswith("v "):
            v.append([float(x) for x in line.split()[1:]])
        elif line.startswith("vt "):
            vt.append([float(x) for x in line.split()[1:]])
    v, vt = np.array(v), np.array(vt)
    assert len(v) == len(vt) and np.all(v[:, 2] == 0.0)
    k = np.argmin(np.linalg.norm(v, axis=1))
    assert np.linalg.norm(v[k]) == 0.0  # a grid vertex at the mouth
    col = vt[k, 0] * (x1 - x0) - 0.5 + x0  # texel centre coordinates in the full photo
    row = (1.0 - vt[k, 1]) * (y1 - y0) - 0.5 + y0
    np.testing.assert_allclose([col, row], PHOTO_MOUTH_PX, atol=1e-4)
    width = v[:, 0].max() - v[:, 0].min()
    assert width == pytest.approx(0.16)


# --- (c) a real landmark model finds the mouth ---------------------------------------------------
@pytest.mark.parametrize("shift, yaw", [((0.0, 0.0, 0.0), 0.0), ((-0.02, 0.03, 0.0), 10.0),
                                        ((0.03, -0.03, 0.03), -5.0)], ids=["default", "up-turned", "down-away"])
def test_face_landmarks_find_the_mouth(renderer, face_detector, face_mesh, shift, yaw):
    cam = DEFAULT_CAMERA
    t_base_mouth = _moved_mouth(shift, yaw)
    angle = _view_angle_deg(cam, t_base_mouth)
    assert angle < 45.0
    snap = default_snapshot("carrot", T_base_mouth=t_base_mouth, robot=renderer.robot)
    rgb, depth, labels = renderer.render_labelled(snap)
    u, v = _find_mouth(face_detector, face_mesh, rgb)
    assert labels[int(round(v)), int(round(u))] == LABEL_PERSON
    z = _bilinear(depth, u, v)
    found = cam.to_base(cam.deproject(u, v, z))
    err = np.linalg.norm(found - t_base_mouth[:3, 3])
    assert err < 5e-3, f"mouth {1e3 * err:.1f} mm from the mouth frame origin (face seen {angle:.0f} deg off-axis)"
    # and project() of the mouth origin is where the landmark model saw it (landmark noise ~1-3 px)
    assert np.linalg.norm(cam.project(t_base_mouth[:3, 3]) - (u, v)) < 5.0


# --- (e) the render process ------------------------------------------------------------------
def test_render_process_matches_in_process_and_recovers(renderer):
    snaps = [default_snapshot("carrot", robot=renderer.robot, version=1),
             default_snapshot("strawberry", robot=renderer.robot, version=2,
                              T_base_mouth=_moved_mouth((0.01, 0.02, 0.0), 5.0)),
             default_snapshot(None, robot=renderer.robot)]
    expected = [renderer.render(s) for s in snaps]
    with RenderProcess(DEFAULT_CAMERA) as rp:
        for snap, (rgb, depth) in zip(snaps + snaps[:1], expected + expected[:1]):
            rgb_c, depth_c = rp.render(snap, timeout=10.0)
            assert rgb_c.dtype == np.uint8 and rgb_c.shape == (480, 640, 3)
            assert depth_c.dtype == np.float32 and depth_c.shape == (480, 640)
            assert np.array_equal(rgb_c, rgb) and np.array_equal(depth_c, depth)
        assert 0.0 < rp.last_render_s < 1.0

        # too slow: a clear TimeoutError; the late image is dropped and the next call is right
        with pytest.raises(TimeoutError, match="no reply"):
            rp.render(snaps[1], timeout=1e-4)
        rgb_c, depth_c = rp.render(snaps[0], timeout=10.0)
        assert np.array_equal(rgb_c, expected[0][0]) and np.array_equal(depth_c, expected[0][1])

        # killed: a clear RuntimeError at once, not a hang; restart() brings it back
        os.kill(rp.pid, signal.SIGKILL)
        t0 = time.monotonic()
        with pytest.raises(RuntimeError, match="died"):
            rp.render(snaps[0], timeout=10.0)
        assert time.monotonic() - t0 < 2.0
        assert not rp.is_alive()
        rp.restart()
        assert np.array_equal(rp.render(snaps[1], timeout=10.0)[0], expected[1][0])

        # closed, then started again
        rp.close()
        with pytest.raises(RuntimeError, match="not running"):
            rp.render(snaps[0])
        rp.start()
        assert np.array_equal(rp.render(snaps[2], timeout=10.0)[1], expected[2][1])
    assert rp.pid is None
