"""Tests for costs/efficiency.py (Eq. 9): exact clipped volume, J_E, bite()."""

import math

import numpy as np
import pytest
import trimesh
from bite_transfer_core.geometry.foods import FOOD_TYPES, make_food, to_manifold
from bite_transfer_core.transforms import axis_angle_to_matrix
from bite_transfer_planner.costs.efficiency import (
    bite,
    efficiency_cost,
    volume_outside,
)
from bite_transfer_planner.goals.sampling import GoalDistribution


def volume_outside_manifold(food_vertices, food_faces, T_mouth_food) -> float:
    """Reference V_f for one pose (4,4) with manifold3d's trim_by_plane."""
    t = np.asarray(T_mouth_food, dtype=float)
    man = to_manifold(food_vertices, food_faces).transform(t[:3, :4])
    return float(man.trim_by_plane((0.0, 0.0, 1.0), 0.0).volume())


def _pose(r=None, p=(0.0, 0.0, 0.0)):
    t = np.eye(4)
    t[:3, :3] = np.eye(3) if r is None else r
    t[:3, 3] = p
    return t


def test_half_inside_cylinder():
    carrot = make_food("carrot")  # cylinder, axis = food z, centroid at the origin
    half = _pose()  # axis along the mouth axis, half of the length at z < 0
    assert efficiency_cost(carrot, half) == pytest.approx(0.5 ** (1 / 3), abs=1e-3)
    assert efficiency_cost(carrot, half) == pytest.approx(0.5 ** (1 / 3), abs=1e-12)
    assert volume_outside(carrot.vertices, carrot.faces, half) == pytest.approx(carrot.volume / 2, rel=1e-12)
    # tilted or rolled about the mouth axis: still exactly half (symmetric about the centroid)
    tilt = _pose(axis_angle_to_matrix(np.array([1.0, 0.3, 0.0]), np.array(0.4)))
    assert volume_outside(carrot.vertices, carrot.faces, tilt) == pytest.approx(carrot.volume / 2, rel=1e-9)


def test_fully_outside_inside_and_quarter():
    carrot = make_food("carrot")
    out = _pose(p=(0, 0, 0.031))
    inside = _pose(p=(0, 0, -0.031))
    quarter = _pose(p=(0, 0, -0.015))  # 1.5 cm of 6 cm outside
    j = efficiency_cost(carrot, np.stack([out, inside, quarter]))
    assert j.shape == (3,)
    assert j[0] == pytest.approx(1.0, abs=1e-12)
    assert j[1] == pytest.approx(0.0, abs=1e-12)
    assert j[2] == pytest.approx(0.25 ** (1 / 3), abs=1e-9)
    # n = 1 gives the plain volume ratio
    assert efficiency_cost(carrot, quarter, n=1) == pytest.approx(0.25, abs=1e-9)
    # deeper -> lower cost (more food in the mouth)
    zs = np.linspace(0.04, -0.04, 17)
    js = efficiency_cost(carrot, np.stack([_pose(p=(0, 0, z)) for z in zs]))
    assert np.all(np.diff(js) <= 1e-12)


def test_cube_analytic():
    cube = trimesh.creation.box((0.02, 0.02, 0.02))
    # cube centre at z = 0.005: 1.5 cm of 2 cm outside
    v = volume_outside(cube.vertices, cube.faces, _pose(p=(0.003, -0.002, 0.005)))
    assert v == pytest.approx(0.02 * 0.02 * 0.015, rel=1e-12)
    # rotated 45 deg about x, centred on the plane: half
    r = axis_angle_to_matrix(np.array([1.0, 0.0, 0.0]), np.array(math.pi / 4))
    assert volume_outside(cube.vertices, cube.faces, _pose(r)) == pytest.approx(0.02 ** 3 / 2, rel=1e-12)
    # vertex exactly on the plane / face in the plane (degenerate crossings)
    assert volume_outside(cube.vertices, cube.faces, _pose(p=(0, 0, 0.01))) == pytest.approx(0.02 ** 3)
    assert volume_outside(cube.vertices, cube.faces, _pose(p=(0, 0, -0.01))) == pytest.approx(0.0, abs=1e-20)


@pytest.mark.parametrize("food_type", FOOD_TYPES)
def test_matches_manifold_trim_by_plane(food_type):
    food = make_food(food_type, {"tip_radius": 0.005} if food_type == "carrot" else None)
    dist = GoalDistribution(math.pi, (-0.03, -0.03, -0.03), (0.03, 0.03, 0.03))
    goals = dist.sample(100, np.random.default_rng(5), np.eye(4))
    ours = volume_outside(food.vertices, food.faces, goals)
    ref = np.array([volume_outside_manifold(food.vertices, food.faces, t) for t in goals])
    partial = (ref > 1e-3 * food.volume) & (ref < 0.999 * food.volume)
    assert partial.mean() > 0.3  # the cut passes through the food often
    assert np.max(np.abs(ours - ref)) / food.volume < 1e-6
    assert np.max(np.abs(ours[partial] - ref[partial]) / ref[partial]) < 1e-6


def test_bite_keeps_outside_part():
    carrot = make_food("carrot")
    t = _pose(axis_angle_to_matrix(np.array([0.0, 1.0, 0.0]), np.array(0.3)), (0.0, 0.0, -0.01))
    rest, t_old_new = bite(carrot, t, return_transform=True)
    expected = volume_outside(carrot.vertices, carrot.faces, t)
    assert rest.food_type == "carrot"
    assert rest.mesh.is_watertight
    assert rest.volume == pytest.approx(expected, rel=1e-6)
    assert np.allclose(rest.mesh.center_mass, 0.0, atol=1e-9)
    # the remaining piece, put back in the old food frame and then the mouth, is all at z >= 0
    pts = rest.vertices @ t_old_new[:3, :3].T + t_old_new[:3, 3]
    pts_m = pts @ t[:3, :3].T + t[:3, 3]
    assert pts_m[:, 2].min() >= -1e-9
    assert bite(carrot, _pose(p=(0, 0, -0.031))) is None
    whole = bite(carrot, _pose(p=(0, 0, 0.05)))
    assert whole.volume == pytest.approx(carrot.volume, rel=1e-9)
