"""Scene renders of plans (viz/plan_png.py): real plans to PNG, degenerate plans, multi-bite rows."""

import dataclasses
import time

import matplotlib.image as mpimg
import numpy as np
import pytest
from bite_transfer_planner.params import PlannerParams
from bite_transfer_planner.pipeline import BitePlanner, PlanResult, Status
from bite_transfer_planner.scene import Scene
from bite_transfer_planner.viz import plan_png as render

PARAMS = PlannerParams(n_samples=60, n_clusters=8)


@pytest.fixture(scope="module")
def planner():
    with BitePlanner() as bp:
        yield bp


@pytest.fixture(scope="module")
def planned(planner):
    scene = Scene.build("carrot", "vertical", params=PARAMS)
    result = planner.plan(scene, "ce", seed=0)
    assert result.status is Status.SUCCESS, result.message
    return scene, result


def expected_shape(rows=1, dpi=90):
    w, h = render.ROW_SIZE
    return round(h * rows * dpi), round(w * dpi)


def assert_picture(path, shape):
    img = mpimg.imread(str(path))
    assert img.shape[:2] == shape
    rgb = img[..., :3]
    assert rgb.std() > 0.05, "blank picture"
    q = (rgb.reshape(-1, 3) * 255).astype(np.int64)
    colours = np.unique(q[:, 0] << 16 | q[:, 1] << 8 | q[:, 2])
    assert len(colours) > 200, f"only {len(colours)} colours"
    # the food colour (orange) and the comfort field's red and green are in the picture
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    assert np.any((r > 0.85) & (g > 0.4) & (g < 0.65) & (b < 0.3)), "no food (orange) pixels"
    assert np.any((g > r + 0.15) & (g > b + 0.1)), "no green (comfort field) pixels"
    return img


def test_render_plan_png(planned, tmp_path):
    scene, result = planned
    path = tmp_path / "plan.png"
    t0 = time.perf_counter()
    render.render_plan(str(path), scene, result, title="carrot vertical ce")
    elapsed = time.perf_counter() - t0
    assert path.exists()
    assert_picture(path, expected_shape())
    assert elapsed < 6.0, f"render took {elapsed:.1f} s"


def test_render_plan_without_alternatives_differs(planned, tmp_path):
    scene, result = planned
    assert result.alternatives, "the test scene must give alternatives to draw"
    a, b = tmp_path / "alt.png", tmp_path / "noalt.png"
    render.render_plan(str(a), scene, result, alternatives=True, dpi=50)
    render.render_plan(str(b), scene, result, alternatives=False, dpi=50)
    assert not np.array_equal(mpimg.imread(str(a)), mpimg.imread(str(b)))


def test_render_single_waypoint_plan(planned, tmp_path):
    scene, result = planned
    p = result.plan
    one = dataclasses.replace(p, food_poses=p.food_poses[-1:], fork_poses=p.fork_poses[-1:],
                              joints=p.joints[-1:], times=p.times[-1:])
    path = tmp_path / "one.png"
    render.render_plan(str(path), scene, one, dpi=60)  # a bare Plan: no alternatives
    assert_picture(path, expected_shape(dpi=60))


def test_render_without_plan(planned, tmp_path):
    scene, _ = planned
    failed = PlanResult(Status.NO_FEASIBLE_GOALS, "no goal passed the checks")
    for k, what in enumerate((failed, None)):
        path = tmp_path / f"none{k}.png"
        render.render_plan(str(path), scene, what, dpi=50)
        assert_picture(path, expected_shape(dpi=50))


def test_render_bites_rows(planned, planner, tmp_path):
    scene, result = planned
    scene2 = Scene.build("strawberry", "vertical", params=PARAMS)
    second = planner.plan(scene2, "distance", seed=1)
    path = tmp_path / "bites.png"
    render.render_bites(str(path), [scene, scene2], [result, second], dpi=40)
    assert_picture(path, expected_shape(rows=2, dpi=40))
    with pytest.raises(ValueError, match="scenes but"):
        render.render_bites(str(path), [scene], [result, second])
