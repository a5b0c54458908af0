"""food_fit: primitive fits to synthetic partial RGB-D clouds of the four foods on the fork.

Clouds: make_food's mesh posed across the fork at a known T_fork_food, ray-cast (open3d) from
cameras 0.5 m away at several azimuths about fork z, 30 deg elevation, a pixel grid of ~0.9 mm
at the food, 0.5 mm depth noise along the ray, the points in a thin slab around the tines dropped.
"""

from __future__ import annotations

import math

import numpy as np
import open3d as o3d
import pytest
from bite_transfer_core.geometry.foods import DEFAULT_SIZES, make_food
from bite_transfer_perception.food_fit import _SPECS, FoodFit, construction_to_food, fit_food, oriented_box
from bite_transfer_perception.synthetic_scans import ACROSS, VIEWS4, cameras, posed_food, scan

ACROSS_FLIPPED = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # food y = fork +z

CASES = {  # id: (food_type, make_food size)
    "carrot-default": ("carrot", None),
    "carrot-long-cone": ("carrot", {"length": 0.075, "radius": 0.0075, "tip_radius": 0.0055}),
    "cantaloupe-default": ("cantaloupe", None),
    "cantaloupe-box-1.3x": ("cantaloupe", {"bottom_width": 0.052, "top_width": 0.052, "height": 0.026,
                                           "thickness": 0.0195}),
    "celery-default": ("celery", None),
    "celery-0.75x": ("celery", {"length": 0.045, "outer_radius": 0.00675, "wall": 0.00225}),
    "strawberry-default": ("strawberry", None),
    "strawberry-0.75x": ("strawberry", {"length": 0.02625, "max_radius": 0.009}),
}


def errors(fit: FoodFit, model, t_true) -> dict:
    """Extent [m], centroid [m], axis [deg] and relative volume errors of a fit."""
    return {
        "extents": float(np.abs(np.sort(fit.extents) - np.sort(model.extents)).max()),
        "centroid": float(np.linalg.norm(fit.T_fork_food[:3, 3] - t_true[:3, 3])),
        "axis": math.degrees(math.acos(min(1.0, abs(float(fit.T_fork_food[:3, 2] @ t_true[:3, 2]))))),
        "volume": abs(fit.volume / model.volume - 1.0),
    }


def scan_case(case, views, rot=ACROSS, seed=0):
    food_type, size = CASES[case]
    model, t = posed_food(food_type, size, rot, seed)
    pts = scan(model.vertices @ t[:3, :3].T + t[:3, 3], model.faces, views, seed)
    return model, t, pts




@pytest.fixture(scope="module")
def fits():
    out = {}
    for seed, case in enumerate(CASES):
        model, t, pts = scan_case(case, VIEWS4, seed=seed)
        out[case] = (model, t, pts, fit_food(pts, VIEWS4))
    return out


@pytest.mark.parametrize("case", list(CASES))
def test_multi_view_fit(fits, case):
    model, t, pts, fit = fits[case]
    err = errors(fit, model, t)
    print(f"{case}: {len(pts)} pts -> {fit.food_type}, scores {fit.scores}, errors {err}")
    assert fit.food_type == CASES[case][0]
    assert fit.primitive == {"carrot": "cylinder", "cantaloupe": "box", "celery": "half_tube",
                             "strawberry": "teardrop"}[fit.food_type]
    assert err["extents"] < 0.003
    assert err["centroid"] < 0.003
    assert err["axis"] < 10.0
    assert err["volume"] < 0.15
    assert fit.rms < 0.001
    assert fit.mass == pytest.approx(1000.0 * fit.volume)
    assert fit.n_points == len(pts)


@pytest.mark.parametrize("case", list(CASES))
def test_posed_model_lies_on_the_cloud(fits, case):
    """make_food(type, size) posed by T_fork_food passes through the data (the frame convention)."""
    _, _, pts, fit = fits[case]
    v = fit.model.vertices @ fit.T_fork_food[:3, :3].T + fit.T_fork_food[:3, 3]
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(v.astype(np.float32)), o3d.core.Tensor(fit.model.faces.astype(np.uint32)))
    d = scene.compute_distance(o3d.core.Tensor(pts.astype(np.float32))).numpy()
    assert np.median(d) < 0.0006 and np.percentile(d, 95) < 0.0015
    assert fit.rms == pytest.approx(float(np.sqrt(np.mean(d**2))), rel=0.35)


def test_restricted_food_types(fits):
    _, _, pts, _ = fits["carrot-default"]
    fit = fit_food(pts, VIEWS4, food_types="carrot")
    assert fit.food_type == "carrot" and set(fit.scores) == {"cylinder"}
    fit = fit_food(pts, VIEWS4, food_types=("celery", "strawberry"))
    assert fit.food_type in ("celery", "strawberry")
    assert fit.rms > 0.0008  # a wrong primitive fits visibly worse than the carrot (~0.5 mm)


def test_construction_frame_matches_make_food():
    """make_food's vertices, taken to the construction frame, lie on the analytic surfaces."""
    params = {"carrot-default": [60, 9, 9], "carrot-long-cone": [75, 7.5, 5.5],
              "cantaloupe-default": [40, 0.625, 20, 15], "cantaloupe-box-1.3x": [52, 1.0, 26, 19.5],
              "celery-default": [60, 9, 1 / 3],
              "celery-0.75x": [45, 6.75, 1 / 3], "strawberry-default": [35, 12], "strawberry-0.75x": [26.25, 9]}
    for case, (food_type, size) in CASES.items():
        model = make_food(food_type, size)
        size = {**DEFAULT_SIZES[food_type], **(size or {})}
        t = construction_to_food(food_type, size)
        v = (model.vertices @ t[:3, :3].T + t[:3, 3]) * 1e3  # [mm] in the construction frame
        d = _SPECS[food_type][0](v[None], np.array([params[case]], float))[0]
        assert np.abs(d).max() < 1e-6, case


def test_half_tube_seen_from_its_convex_side():
    """Opening away from the cameras: the data lie on a cylinder too (rms 0.38 vs 0.35 mm, the
    half-annulus end caps); the completeness term (the underside a cylinder would have shown
    the cameras) separates them clearly (missing 0.24 vs 0.0)."""
    model, t, pts = scan_case("celery-default", VIEWS4, rot=ACROSS_FLIPPED, seed=3)
    fit = fit_food(pts, VIEWS4)
    err = errors(fit, model, t)
    print("celery, opening away:", fit.food_type, {k: (c.rms, c.missing) for k, c in fit.candidates.items()}, err)
    assert fit.food_type == "celery"
    assert err["extents"] < 0.003 and err["centroid"] < 0.003 and err["axis"] < 10.0
    assert fit.candidates["cylinder"].missing > fit.candidates["half_tube"].missing + 0.05
    assert fit_food(pts, food_types="celery").candidates["half_tube"].missing is None


@pytest.mark.parametrize("case", ["carrot-default", "cantaloupe-default", "celery-default", "strawberry-default"])
def test_single_view(case):
    """One camera: the far side is missing; the type and the long axis still hold, sizes loosely
    (measured: extents <= 0.7 mm, centroid <= 0.3 mm, volume <= 7.5 %)."""
    views = cameras([20.0])
    model, t, pts = scan_case(case, views, seed=7)
    fit = fit_food(pts, views)
    err = errors(fit, model, t)
    print(f"single view {case}: {len(pts)} pts -> {fit.food_type}, errors {err}")
    assert fit.food_type == CASES[case][0]
    assert err["axis"] < 10.0
    assert err["extents"] < 0.004
    assert err["centroid"] < 0.004
    assert err["volume"] < 0.25


def test_oriented_box_orders_the_axes():
    model, t, pts = scan_case("cantaloupe-default", VIEWS4)
    box = oriented_box(pts)
    assert box.extents[2] >= box.extents[0] >= box.extents[1]
    r = box.T_frame_box[:3, :3]
    assert np.allclose(r.T @ r, np.eye(3), atol=1e-9) and np.linalg.det(r) > 0.999
    assert abs(r[:, 2] @ t[:3, 2]) > math.cos(math.radians(10.0))
    assert box.volume == pytest.approx(float(np.prod(box.extents)))


GOOD = np.random.default_rng(0).normal(0.0, 0.01, (200, 3))


@pytest.mark.parametrize("kwargs, field", [
    ({"points": GOOD[:10]}, "points: need at least 50 points, got 10"),
    ({"points": np.vstack([GOOD, [[np.nan, 0.0, 0.0]]])}, "points: contains NaN"),
    ({"points": GOOD[:, :2]}, "points: expected shape (N, 3), got (200, 2)"),
    ({"points": GOOD * 50.0}, "points: cloud is"),
    ({"points": [[0, 0, "a"]] * 60}, "points: cannot convert"),
    ({"points": GOOD, "view_points": [[0.0, 0.0]]}, "view_points: expected shape (N, 3)"),
    ({"points": GOOD, "view_points": [[0.0, np.inf, 0.5]]}, "view_points: contains NaN"),
    ({"points": GOOD, "food_types": ("apple",)}, "food_types: unknown food type 'apple'"),
    ({"points": GOOD, "food_types": ()}, "food_types: at least one"),
    ({"points": GOOD, "density": -1.0}, "density: must be positive"),
], ids=["10-points", "nan", "shape-N2", "1m-cloud", "not-numbers", "view-shape", "view-inf", "unknown-type",
        "no-types", "density"])
def test_bad_input(kwargs, field):
    with pytest.raises(ValueError) as exc:
        fit_food(**kwargs)
    assert str(exc.value).startswith(field)


def test_unphysical_sizes_raise():
    """A 0.2 m wide flat cloud: every primitive needs a dimension beyond 150 mm."""
    rng = np.random.default_rng(1)
    pts = np.column_stack([rng.uniform(-0.1, 0.1, 800), rng.uniform(-0.1, 0.1, 800), rng.normal(0, 1e-4, 800)])
    pts = pts[np.linalg.norm(pts[:, :2], axis=1) < 0.12]
    with pytest.raises(ValueError, match=r"^fit: no primitive gives a physical result .*outside \[2, 150\] mm"):
        fit_food(pts)


def test_a_degenerate_open3d_box_falls_back_and_the_fit_holds():
    """A real fused cloud of a celery piece (four rendered views, 0.2 mm registration jitter) on which
    open3d's minimal oriented box comes out with zero extents ("Invalid oriented bounding box"): the
    fit then started from nonsense and chose a melon.  The box falls back to open3d's PCA box."""
    import os

    data = np.load(os.path.join(os.path.dirname(os.path.abspath(__file__)), "data", "celery_degenerate_obb.npz"))
    pts = data["points"].astype(float)
    raw = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts)).get_minimal_oriented_bounding_box(robust=True)
    assert np.allclose(np.asarray(raw.extent), 0.0)  # the open3d behaviour this guards against
    box = oriented_box(pts)
    np.testing.assert_allclose(box.extents, [0.0177, 0.0090, 0.0606], atol=3e-3)  # (a PCA box: not minimal)
    fit = fit_food(pts, view_points=data["views"].astype(float))
    assert fit.food_type == "celery"
    np.testing.assert_allclose(np.sort(fit.extents), np.sort(make_food("celery").extents), atol=1e-3)
