"""Tests for geometry/foods.py and geometry/mouth.py (food frame convention, validation)."""

import math

import numpy as np
import pytest
import trimesh
from bite_transfer_core.geometry.foods import (
    FOOD_TYPES,
    FoodModel,
    food_from_mesh,
    make_food,
    validate_mesh,
)
from bite_transfer_core.geometry.mouth import MouthModel
from bite_transfer_core.transforms import axis_angle_to_matrix


@pytest.mark.parametrize("food_type", FOOD_TYPES)
def test_builtin_foods_watertight_and_framed(food_type):
    food = make_food(food_type)
    assert food.mesh.is_watertight
    assert food.volume > 0
    assert len(food.vertices) <= 150
    # origin at the volume centroid
    assert np.allclose(food.mesh.center_mass, 0.0, atol=1e-9)
    # longest extent along z, second along x
    ext = food.extents
    assert ext[2] >= ext[0] - 1e-12 >= ext[1] - 2e-12
    # principal axes: inertia tensor diagonal in the food frame
    inertia = food.mesh.moment_inertia
    off = inertia - np.diag(np.diag(inertia))
    assert np.abs(off).max() <= 1e-8 * np.abs(inertia).max()


def test_carrot_dimensions_and_volume():
    food = make_food("carrot")
    assert np.allclose(food.extents, [0.018, 0.018, 0.06], atol=1e-9)
    # 16-gon prism: area = 8 r^2 sin(2 pi / 16)
    assert food.volume == pytest.approx(0.06 * 8 * 0.009 ** 2 * math.sin(2 * math.pi / 16), rel=1e-9)
    assert len(food.vertices) <= 100
    tapered = make_food("carrot", {"tip_radius": 0.004})
    # the tip (small radius) end is at +z
    top = tapered.vertices[tapered.vertices[:, 2] > tapered.vertices[:, 2].max() - 1e-9]
    assert np.hypot(top[:, 0], top[:, 1]).max() == pytest.approx(0.004, abs=1e-9)
    assert tapered.volume < food.volume


def test_other_food_dimensions():
    c = make_food("cantaloupe")
    assert np.allclose(np.sort(c.extents), [0.015, 0.02, 0.04], atol=1e-9)
    assert c.extents[2] == pytest.approx(0.04)
    assert c.volume == pytest.approx((0.04 + 0.025) / 2 * 0.02 * 0.015, rel=1e-9)
    cel = make_food("celery")
    assert cel.extents[2] == pytest.approx(0.06)
    assert cel.extents[0] == pytest.approx(0.018)
    assert cel.extents[1] == pytest.approx(0.009, abs=1e-4)
    s = make_food("strawberry")
    assert s.extents[2] == pytest.approx(0.035)
    assert s.extents[0] == pytest.approx(0.024, abs=1e-3)


def test_scale_is_applied_and_reframed():
    food = make_food("carrot", scale=(1.0, 1.0, 2.0))
    assert food.extents[2] == pytest.approx(0.12)
    # scaling x beyond the length moves the long axis back to z
    wide = make_food("carrot", scale=(5.0, 1.0, 1.0))
    assert wide.extents[2] == pytest.approx(0.09)
    assert wide.extents[0] == pytest.approx(0.06)
    assert np.allclose(wide.mesh.center_mass, 0, atol=1e-9)


def test_food_from_mesh_reframes_arbitrary_pose():
    box = trimesh.creation.box((0.01, 0.05, 0.02))
    r = axis_angle_to_matrix(np.array([1.0, 2.0, 3.0]), np.array(0.7))
    v = box.vertices @ r.T + np.array([0.1, -0.2, 0.3])
    food = food_from_mesh(v, box.faces, "perceived")
    assert food.food_type == "perceived"
    assert np.allclose(food.extents, [0.02, 0.01, 0.05], atol=1e-9)
    assert food.volume == pytest.approx(0.01 * 0.05 * 0.02, rel=1e-9)
    # T_source_food maps food-frame vertices back onto the source vertices
    back = food.vertices @ food.T_source_food[:3, :3].T + food.T_source_food[:3, 3]
    assert np.allclose(back, v, atol=1e-12)
    assert np.linalg.det(food.T_source_food[:3, :3]) == pytest.approx(1.0)


def test_validate_mesh_errors():
    box = trimesh.creation.box((0.01, 0.01, 0.01))
    with pytest.raises(ValueError, match="mesh: empty"):
        validate_mesh(np.zeros((0, 3)), np.zeros((0, 3), int), "mesh")
    with pytest.raises(ValueError, match=r"mesh\.vertices: expected shape"):
        validate_mesh(np.zeros((4, 2)), box.faces, "mesh")
    bad = box.vertices.copy()
    bad[0, 0] = np.nan
    with pytest.raises(ValueError, match=r"food\.vertices: contains NaN"):
        validate_mesh(bad, box.faces, "food")
    with pytest.raises(ValueError, match=r"mesh\.faces: index out of range"):
        validate_mesh(box.vertices, box.faces + 5, "mesh")
    with pytest.raises(ValueError, match="mesh: mesh is not watertight"):
        validate_mesh(box.vertices, box.faces[:-1], "mesh")
    with pytest.raises(ValueError, match="volume must be positive"):
        validate_mesh(box.vertices, box.faces[:, ::-1], "mesh")
    with pytest.raises(ValueError, match="mesh: mesh is not watertight"):
        food_from_mesh(box.vertices, box.faces[:-2])
    with pytest.raises(ValueError, match="custom.mesh"):
        FoodModel("custom", box.vertices, box.faces[:-1])


def test_make_food_errors():
    with pytest.raises(ValueError, match="food_type: unknown food type 'pizza'"):
        make_food("pizza")
    with pytest.raises(ValueError, match=r"size\.length: must be positive"):
        make_food("carrot", {"length": 0.0})
    with pytest.raises(ValueError, match=r"size\.radius: must be positive"):
        make_food("carrot", {"radius": -0.01})
    with pytest.raises(ValueError, match=r"size\.height: must be positive"):
        make_food("cantaloupe", {"height": float("nan")})
    with pytest.raises(ValueError, match=r"size\.wall"):
        make_food("celery", {"wall": 0.02})
    with pytest.raises(ValueError, match=r"size\.colour: unknown size key"):
        make_food("strawberry", {"colour": 1.0})
    with pytest.raises(ValueError, match="scale: must be positive"):
        make_food("carrot", scale=(1.0, 0.0, 1.0))
    with pytest.raises(ValueError, match="scale: expected 3 values"):
        make_food("carrot", scale=(1.0, 1.0))


def test_mouth_model():
    m = MouthModel(0.055, 0.045, 0.06)
    assert (m.width, m.height, m.depth) == (0.055, 0.045, 0.06)
    assert m.inside_ellipse(np.array([0.027, 0.0]))
    assert not m.inside_ellipse(np.array([0.028, 0.0]))
    assert m.inside_ellipse(np.array([0.0, 0.022]))
    assert not m.inside_ellipse(np.array([0.0, 0.023]))
    assert not m.inside_ellipse(np.array([0.027, 0.0]), margin=0.001)
    pts = np.array([[0, 0, -0.01], [0, 0, 0.01], [0, 0, -0.07], [0.03, 0, -0.01]])
    assert m.inside_cavity(pts).tolist() == [True, False, False, False]
    assert m.colliding_points(pts).tolist() == [False, False, True, True]
    obs = m.obstacle_mesh()
    assert obs.is_watertight
    expected = 0.5 * 0.5 * 0.3 - math.pi * 0.0275 * 0.0225 * 0.06
    assert obs.volume == pytest.approx(expected, rel=1e-6)
    assert np.allclose(obs.bounds, [[-0.25, -0.25, -0.3], [0.25, 0.25, 0.0]])
    tube = m.tube_mesh()
    assert tube.vertices[:, 2].min() == pytest.approx(-0.06)
    for name, kwargs in [("width", dict(width=0.0, height=0.04, depth=0.05)),
                         ("height", dict(width=0.05, height=float("nan"), depth=0.05)),
                         ("depth", dict(width=0.05, height=0.04, depth=-1.0))]:
        with pytest.raises(ValueError, match=f"mouth.{name}: must be positive"):
            MouthModel(**kwargs)
