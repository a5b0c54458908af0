"""Food perception on the fake hardware's renders (node-free): segmentation, point clouds, the views'
fusion and the fit, against the known scene (issue 12, points 1-3 and 5).

Every image is rendered by the fake hardware's own renderer (bite_transfer_control.sim, a test
dependency): the Panda with the fork at a joint vector reached by IK, the food at a known pose on the
tines in its natural colour, the person behind.  The accuracy bounds are the issue's: extents and
centroid within 3 mm, the main axis within 10 degrees, the volume within 15 %, for the four food
types at two sizes each.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from bite_transfer_control.sim.camera import DEFAULT_CAMERA as CAM
from bite_transfer_control.sim.scene_render import LABEL_FOOD, SceneRenderer, default_snapshot, default_t_fork_food
from bite_transfer_control.sim.state import FoodSnapshot
from bite_transfer_core.frames import HOME_Q
from bite_transfer_core.geometry.foods import make_food
from bite_transfer_perception.food_perception import (
    FoodPerception,
    PerceiveStatus,
    PerceptionConfig,
    view_poses,
)
from bite_transfer_perception.food_segmentation import (
    DEFAULT_FOOD_COLOURS,
    HsvRange,
    SegmentationWindow,
    food_colours_yaml,
    load_food_colours,
    parse_food_colours,
    segment_food_hsv,
)
from bite_transfer_perception.point_cloud import PoseHistory, backproject, fuse_views, view_cloud

CASES = [("carrot", 1.0), ("carrot", 1.3), ("cantaloupe", 1.0), ("cantaloupe", 0.8), ("celery", 1.0),
         ("celery", 1.3), ("strawberry", 1.0), ("strawberry", 0.8)]


@pytest.fixture(scope="module")
def renderer():
    with SceneRenderer(CAM) as r:
        yield r


def scene(renderer, food_type, scale=1.0, q=HOME_Q):
    """(snapshot, T_base_fork, T_fork_food, food) of a food on the fork at joints q."""
    food = make_food(food_type, scale=[scale] * 3)
    t_fork_food = default_t_fork_food(food.extents)
    t_base_fork = renderer.robot.fk(q)
    snap = default_snapshot(None, q=q, robot=renderer.robot)
    # the renderer rebuilds the food when its version changes
    version = CASES.index((food_type, scale)) if (food_type, scale) in CASES else 99
    snap = replace(snap, food=FoodSnapshot(food_type, food.vertices, food.faces, version),
                   T_base_food=t_base_fork @ t_fork_food)
    return snap, t_base_fork, t_fork_food, food


def config(**kw) -> PerceptionConfig:
    return PerceptionConfig(T_base_camera=CAM.T_base_camera, colours=DEFAULT_FOOD_COLOURS, **kw)


# --- segmentation ----------------------------------------------------------------------------
@pytest.mark.parametrize("food_type", ["carrot", "cantaloupe", "celery", "strawberry"])
def test_the_mask_is_the_food_and_names_it(renderer, food_type):
    snap, t_bf, _, _ = scene(renderer, food_type)
    rgb, depth, labels = renderer.render_labelled(snap)
    win = FoodPerception(config()).window(CAM.K, t_bf)
    seg = segment_food_hsv(rgb, depth, win, DEFAULT_FOOD_COLOURS)
    truth = labels == LABEL_FOOD
    assert seg.food_type == food_type
    assert np.count_nonzero(seg.mask & ~truth) == 0          # nothing else: not the face, not the fork
    assert np.count_nonzero(seg.mask & truth) >= 0.9 * np.count_nonzero(truth)


def test_the_depth_window_keeps_the_face_out(renderer):
    """The face is skin-coloured like a melon: with the window moved onto the face's depth, the same
    colours find the face; around the fork tip they do not."""
    snap, t_bf, _, _ = scene(renderer, "cantaloupe")
    rgb, depth, labels = renderer.render_labelled(snap)
    wide = {"skin": (HsvRange((0, 40, 60), (25, 110, 255)),)}
    win = FoodPerception(config()).window(CAM.K, t_bf)
    assert segment_food_hsv(rgb, depth, win, wide).pixels < 200
    face = SegmentationWindow(win.tip_px, 0.62, 0.03, 0.03, 400.0)
    assert segment_food_hsv(rgb, depth, face, wide).pixels > 5000


def test_colour_files_round_trip_and_bad_ones_are_named(tmp_path):
    assert parse_food_colours(__import__("yaml").safe_load(food_colours_yaml())) == DEFAULT_FOOD_COLOURS
    bad = tmp_path / "bad.yaml"
    bad.write_text("carrot:\n  - {lower: [8, 190, 40], upper: [200, 255, 255]}\n")
    with pytest.raises(ValueError, match=r"carrot\[0\]\.upper: H must be in \[0, 179\]"):
        load_food_colours(str(bad))
    with pytest.raises(ValueError, match="cannot read"):
        load_food_colours(str(tmp_path / "missing.yaml"))
    with pytest.raises(ValueError, match="exceeds upper"):
        HsvRange((10, 0, 0), (5, 255, 255))


# --- point clouds -----------------------------------------------------------------------------
def test_the_food_points_lie_on_the_food(renderer):
    """Back-projected with K, moved with the extrinsics and the fork's pose: on the true mesh."""
    import open3d as o3d

    snap, t_bf, t_ff, food = scene(renderer, "carrot")
    rgb, depth, labels = renderer.render_labelled(snap)
    pts = view_cloud(labels == LABEL_FOOD, depth, CAM.K, CAM.T_base_camera, t_bf)
    sc = o3d.t.geometry.RaycastingScene()
    verts = food.vertices @ t_ff[:3, :3].T + t_ff[:3, 3]
    sc.add_triangles(o3d.core.Tensor(verts.astype(np.float32)), o3d.core.Tensor(food.faces.astype(np.uint32)))
    d = sc.compute_distance(o3d.core.Tensor(pts.astype(np.float32))).numpy()
    assert len(pts) > 800 and np.percentile(d, 99) < 1e-3


def test_backproject_refuses_bad_intrinsics_and_sizes():
    depth = np.full((4, 6), 0.5, np.float32)
    mask = np.ones((4, 6), bool)
    assert backproject(mask, depth, [[500, 0, 3], [0, 500, 2], [0, 0, 1]]).shape == (24, 3)
    with pytest.raises(ValueError, match="camera_info.k: the focal lengths must be > 0 px"):
        backproject(mask, depth, np.zeros((3, 3)))
    with pytest.raises(ValueError, match="camera_info.k: every entry must be finite"):
        backproject(mask, depth, [[np.nan, 0, 3], [0, 500, 2], [0, 0, 1]])
    with pytest.raises(ValueError, match="mask: shape"):
        backproject(mask[:2], depth, [[500, 0, 3], [0, 500, 2], [0, 0, 1]])


def test_fusion_removes_flying_points():
    rng = np.random.default_rng(0)
    surface = rng.uniform(-0.01, 0.01, (2000, 3)) * [1, 1, 0.05]
    flying = rng.uniform(-0.05, 0.05, (20, 3)) + [0, 0, 0.06]
    fused = fuse_views([surface, flying], voxel=0.0)
    assert fused.raw_points == 2020 and fused.outliers >= 20
    assert np.all(np.abs(fused.points[:, 2]) < 0.005)
    with pytest.raises(ValueError, match="NaN"):
        fuse_views([np.full((5, 3), np.nan)])


def test_pose_history_interpolates_and_refuses_gaps():
    h = PoseHistory(max_gap=0.1, max_extrapolation=0.02)
    a, b = np.eye(4), np.eye(4)
    b[:3, 3] = (0.01, 0.0, 0.0)
    assert h.add(1.0, a) and h.add(1.05, b) and not h.add(1.04, a) and not h.add(1.06, np.full((4, 4), np.nan))
    np.testing.assert_allclose(h.at(1.025)[:3, 3], (0.005, 0, 0), atol=1e-9)
    assert h.at(1.06) is not None and h.at(1.2) is None and h.at(0.9) is None
    h.add(1.5, b)
    np.testing.assert_allclose(h.at(1.3), b)  # 0.45 s without a pose, but the fork stood still
    c = b.copy()
    c[:3, 3] = (0.02, 0.0, 0.0)
    h.add(2.0, c)
    assert h.at(1.8) is None  # 0.5 s without a pose while the fork moved 1 cm: unknown


# --- views, fusion and fit: the accuracy of issue 12, point 5 ------------------------------------
@pytest.mark.parametrize("food_type, scale", CASES, ids=[f"{t}-{s:g}" for t, s in CASES])
def test_four_views_give_the_food_within_the_bounds(renderer, food_type, scale):
    perception = FoodPerception(config())
    q = np.array(HOME_Q)
    start = renderer.robot.fk(q)
    for target in view_poses(start, 4, math.radians(120.0)):
        ik = renderer.robot.ik(target, q_seed=q)
        assert ik.success
        q = ik.q
        snap, t_bf, t_ff, food = scene(renderer, food_type, scale, q)
        rgb, depth = renderer.render(snap)
        assert len(perception.add_view(rgb, depth, CAM.K, t_bf).points) > 300
    out = perception.result()
    assert out.status == PerceiveStatus.SUCCESS, out.message
    fit = out.fit
    assert fit.food_type == food_type
    np.testing.assert_allclose(np.sort(fit.extents), np.sort(food.extents), atol=3e-3)
    assert np.linalg.norm(fit.T_fork_food[:3, 3] - t_ff[:3, 3]) < 3e-3
    axis = math.degrees(math.acos(min(1.0, abs(float(fit.T_fork_food[:3, 2] @ t_ff[:3, 2])))))
    assert axis < 10.0
    assert fit.volume == pytest.approx(food.volume, rel=0.15)
    assert fit.mass == pytest.approx(1000.0 * fit.volume)
    assert fit.model.mesh.is_watertight


def test_no_food_in_view_is_no_food_detected(renderer):
    snap, t_bf, _, _ = scene(renderer, "carrot")
    rgb, depth = renderer.render(snap)
    blue = {"blueberry": (HsvRange((100, 150, 40), (130, 255, 255)),)}
    perception = FoodPerception(PerceptionConfig(T_base_camera=CAM.T_base_camera, colours=blue))
    view = perception.add_view(rgb, depth, CAM.K, t_bf)
    assert view.pixels == 0 and "no pixel of any food colour" in view.reason
    out = perception.result()
    assert out.status == PerceiveStatus.NO_FOOD_DETECTED and "no food in 1 view" in out.message
    assert FoodPerception(config()).result().status == PerceiveStatus.FAILED


def test_too_few_points_is_no_food_detected(renderer):
    snap, t_bf, _, _ = scene(renderer, "strawberry", 0.8)
    rgb, depth = renderer.render(snap)
    perception = FoodPerception(config(min_points=5000))
    perception.add_view(rgb, depth, CAM.K, t_bf)
    out = perception.result()
    assert out.status == PerceiveStatus.NO_FOOD_DETECTED and "need 5000" in out.message


def test_bad_frames_and_requests_are_refused_with_the_field():
    perception = FoodPerception(config())
    rgb = np.zeros((48, 64, 3), np.uint8)
    with pytest.raises(ValueError, match="depth: shape"):
        perception.add_view(rgb, np.zeros((10, 10), np.float32), CAM.K, np.eye(4))
    with pytest.raises(ValueError, match=r"rgb: need an \(H, W, 3\) uint8"):
        perception.add_view(rgb.astype(float), np.zeros((48, 64), np.float32), CAM.K, np.eye(4))
    with pytest.raises(ValueError, match="behind or at the camera"):
        perception.window(CAM.K, CAM.T_base_camera)
    with pytest.raises(ValueError, match="num_views: must be in"):
        view_poses(np.eye(4), 13, 1.0)
    with pytest.raises(ValueError, match="min_points"):
        config(min_points=3)
