"""Comfort cost, Eq. 12-14 (costs/comfort.py)."""

import math

import numpy as np
import pybullet as p
import pytest
import trimesh
from bite_transfer_core.frames import DEFAULT_T_BASE_MOUTH
from bite_transfer_core.geometry.robot import PandaFork
from bite_transfer_core.transforms import axis_angle_to_matrix
from bite_transfer_planner.costs.comfort import ComfortEvaluator, ray_grid, spatial_cost
from bite_transfer_planner.params import PlannerParams
from bite_transfer_planner.viz.comfort_png import heatmap_png

PARAMS = PlannerParams()

# a mouth at the same place as the default one but facing AWAY from the robot (+z_mouth = +x
# base): its rays run from x = 0.6 m to x = 1.2 m, where the robot at home is not.
T_BASE_MOUTH_AWAY = np.array([
    [0.0, 0.0, 1.0, 0.60],
    [1.0, 0.0, 0.0, 0.00],
    [0.0, 1.0, 0.0, 0.50],
    [0.0, 0.0, 0.0, 1.00],
])

FOOD_FAR = np.eye(4)
FOOD_FAR[:3, 3] = (0.0, 0.0, -5.0)  # 5 m behind the face: outside every ray


def translation(x, y, z):
    t = np.eye(4)
    t[:3, 3] = (x, y, z)
    return t


@pytest.fixture(scope="module")
def robot():
    with PandaFork() as r:
        yield r


@pytest.fixture(scope="module")
def plate():
    """A 6 x 6 cm plate, 2 cm thick along z (food frame = centre)."""
    return trimesh.creation.box(extents=(0.06, 0.06, 0.02))


@pytest.fixture(scope="module")
def ev_away(robot, plate):
    with ComfortEvaluator(robot, plate.vertices, plate.faces, T_BASE_MOUTH_AWAY, PARAMS) as ev:
        yield ev


@pytest.fixture(scope="module")
def ev_default(robot, plate):
    with ComfortEvaluator(robot, plate.vertices, plate.faces, DEFAULT_T_BASE_MOUTH, PARAMS) as ev:
        yield ev


# --- Eq. 12 -------------------------------------------------------------------------------
def test_spatial_cost_known_values():
    pts = np.array([
        [0.0, 0.0, 0.1],     # on the axis
        [0.1, 0.0, 0.1],     # side: 1 - e^-1
        [-0.1, 0.0, 0.1],    # symmetric left/right
        [0.0, 0.1, 0.1],     # above: r_up = 1.5 -> 1 - e^-1.5
        [0.0, -0.1, 0.1],    # below: r_down = 1 -> 1 - e^-1
        [0.05, 0.05, 0.1],   # 1 - e^-(0.25 + 1.5 * 0.25)
        [0.1, 0.0, 0.2],     # twice as far: 1 - e^-0.25
        [0.01, 0.0, 0.0],    # z clamped to 5 mm: 1 - e^-4
        [0.0, 0.0, 0.0],     # 0 / z_min^2 = 0
    ])
    expected = [0.0, 1 - math.exp(-1), 1 - math.exp(-1), 1 - math.exp(-1.5), 1 - math.exp(-1),
                1 - math.exp(-0.625), 1 - math.exp(-0.25), 1 - math.exp(-4), 0.0]
    np.testing.assert_allclose(spatial_cost(pts, PARAMS), expected, rtol=1e-12, atol=1e-15)
    assert spatial_cost(np.array([0.0, 0.1, 0.1]), PARAMS) > spatial_cost(np.array([0.0, -0.1, 0.1]), PARAMS)


def test_spatial_cost_params_and_shapes():
    pts = np.random.default_rng(0).uniform(-0.2, 0.2, (2, 5, 3))
    c = spatial_cost(pts, PARAMS)
    assert c.shape == (2, 5)
    assert np.all((c >= 0) & (c <= 1))
    # alpha = 2 with r's = 1 on a side point: 1 - e^-2
    pa = PARAMS.with_(alpha=2.0, r_up=3.0)
    assert spatial_cost(np.array([0.1, 0.0, 0.1]), pa) == pytest.approx(1 - math.exp(-2))
    assert spatial_cost(np.array([0.0, 0.1, 0.1]), pa) == pytest.approx(1 - math.exp(-6))
    with pytest.raises(ValueError):
        spatial_cost(np.zeros((4, 2)), PARAMS)


def test_ray_grid():
    gx, gy = ray_grid(PARAMS)
    n = PARAMS.ray_grid_n * PARAMS.ray_grid_m + PARAMS.ray_centre_n ** 2
    assert gx.shape == gy.shape == (n,)
    half = PARAMS.ray_grid_extent / 2
    assert gx.min() == pytest.approx(-half + half / PARAMS.ray_grid_n)
    assert gx.max() == pytest.approx(half - half / PARAMS.ray_grid_n)
    np.testing.assert_allclose(np.sort(gx), np.sort(-gx))
    assert len({(a, b) for a, b in zip(gx, gy)}) == n
    # the centre rays: the mouth axis itself and its 8 neighbours 1 mm away (along x and y)
    centre = np.stack([gx[-9:], gy[-9:]], axis=1)
    assert [0.0, 0.0] in centre.tolist() and np.abs(centre).max() == pytest.approx(0.001)
    # the paper's grid alone: no ray within half a cell (9.4 mm) of the axis
    gx0, gy0 = ray_grid(PARAMS.with_(ray_centre_n=0))
    assert gx0.size == PARAMS.ray_grid_n * PARAMS.ray_grid_m
    assert np.hypot(gx0, gy0).min() > 0.009
    with pytest.raises(ValueError, match="ray_centre_n"):
        PARAMS.with_(ray_centre_n=4)


def test_a_tine_on_the_mouth_axis_raises_comfort_cost(robot):
    """A 3 mm fork tine (a 3 x 3 x 40 mm box) on the mouth axis, 1-5 cm out of the mouth: with the
    centre rays J_C > 0 (the axis ray's J_C^s is 0 by Eq. 12, its 8 neighbours 1 mm off are not);
    with the paper's cell-centred 16 x 16 grid no ray hits it (J_C = 0)."""
    tine = trimesh.creation.box(extents=(0.003, 0.003, 0.04))
    at = translation(0.0, 0.0, 0.03)
    costs = {}
    for n in (0, 3):
        with ComfortEvaluator(robot, tine.vertices, tine.faces, T_BASE_MOUTH_AWAY,
                              PARAMS.with_(ray_centre_n=n)) as ev:
            pts, ids = ev.hits(at, robot.home)
            costs[n] = (ev.cost(at, robot.home), len(pts))
    assert costs[0] == (0.0, 0)
    assert costs[3][1] == 9 and costs[3][0] > 0.0, costs


# --- Eq. 13 -------------------------------------------------------------------------------
def test_no_hits_gives_zero_and_is_real(ev_away, ev_default, robot):
    # the robot at home and the food far away: nothing in the away-facing ray volume
    pts, ids = ev_away.hits(FOOD_FAR, robot.home)
    assert len(pts) == 0
    assert ev_away.cost(FOOD_FAR, robot.home) == 0.0
    # ... but it is a real ray cast: the same evaluator sees the food when it is put in front
    assert len(ev_away.hits(translation(0.0, 0.05, 0.2), robot.home)[0]) > 0
    assert ev_away.cost(translation(0.0, 0.05, 0.2), robot.home) > 0.0
    # ... and the same robot pose is seen by the robot-facing mouth
    pts, ids = ev_default.hits(FOOD_FAR, robot.home)
    names = {ev_default.body_names[i] for i in ids}
    assert len(pts) > 0 and "fork" in names
    assert ev_default.cost(FOOD_FAR, robot.home) > 0.0


def test_exact_value_for_a_plate(ev_away, robot):
    """A 6 x 6 cm plate 20 cm out, offset (3.25, 3.25) cm (clear of the centre rays): the rays inside
    its footprint hit its near face at z = 0.19 m; Eq. 13 averages Eq. 12 over all the rays."""
    gx, gy = ray_grid(PARAMS)
    inside = (gx > 0.0025) & (gx < 0.0625) & (gy > 0.0025) & (gy < 0.0625)
    assert inside.sum() == 9
    pts = np.stack([gx[inside], gy[inside], np.full(inside.sum(), 0.19)], axis=1)
    expected = spatial_cost(pts, PARAMS).sum() / gx.size
    got = ev_away.cost(translation(0.0325, 0.0325, 0.2), robot.home)
    assert got == pytest.approx(expected, rel=1e-5)
    hits, ids = ev_away.hits(translation(0.0325, 0.0325, 0.2), robot.home)
    np.testing.assert_allclose(np.sort(hits[:, 0]), np.sort(pts[:, 0]), atol=1e-9)
    np.testing.assert_allclose(hits[:, 2], 0.19, atol=1e-5)
    assert {ev_away.body_names[i] for i in ids} == {"food"}


def test_above_costs_more_than_below(ev_away, robot):
    for z in (0.1, 0.2, 0.4):
        above = ev_away.cost(translation(0.0, 0.06, z), robot.home)
        below = ev_away.cost(translation(0.0, -0.06, z), robot.home)
        assert above > below > 0.0
    # left/right symmetric
    left = ev_away.cost(translation(-0.06, 0.0, 0.2), robot.home)
    right = ev_away.cost(translation(0.06, 0.0, 0.2), robot.home)
    assert left == pytest.approx(right, rel=1e-6)


def test_cost_falls_along_the_axis(ev_away, robot):
    costs = [ev_away.cost(translation(0.02, 0.05, z), robot.home) for z in (0.05, 0.1, 0.2, 0.3, 0.5)]
    assert all(c > 0 for c in costs)
    assert all(a > b for a, b in zip(costs, costs[1:])), costs


def test_robot_near_face_costs_more(ev_default, robot):
    """The same fork tip at the mouth: the arm coming down from above the face costs more
    than the arm coming up from below (the personal-space cone is skewed down)."""
    def goal(tilt_deg):
        r0 = np.column_stack([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])
        r = axis_angle_to_matrix(np.array([0.0, -1.0, 0.0]), np.radians(tilt_deg)) @ r0
        t = np.eye(4)
        t[:3, :3] = r
        t[:3, 3] = DEFAULT_T_BASE_MOUTH[:3, 3] - 0.01 * r[:, 2]
        return t
    from_above = robot.ik(goal(-40.0))   # fork pointing down into the mouth: hand above
    from_below = robot.ik(goal(40.0))    # fork pointing up: hand below
    assert from_above.success and from_below.success
    c_above = ev_default.cost(FOOD_FAR, from_above.q)
    c_below = ev_default.cost(FOOD_FAR, from_below.q)
    assert c_above > c_below > 0.0


def test_rays_ignore_face_and_urdf(robot, plate):
    """A face body at the mouth (default collision group) and the URDF robot are never hit;
    the URDF robot is back at its pose after a cast."""
    half = [0.3, 0.3, 0.05]
    shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=robot.client)
    # box from z_mouth = -0.08 to +0.02 (sticking out of the face plane), in base coordinates
    centre = DEFAULT_T_BASE_MOUTH[:3, :3] @ np.array([0, 0, -0.03]) + DEFAULT_T_BASE_MOUTH[:3, 3]
    face = p.createMultiBody(0, shape, basePosition=centre.tolist(), physicsClientId=robot.client)
    try:
        base_before = p.getBasePositionAndOrientation(robot.body, physicsClientId=robot.client)
        fk_before = robot.fk(robot.home)
        with ComfortEvaluator(robot, plate.vertices, plate.faces, DEFAULT_T_BASE_MOUTH, PARAMS) as ev:
            _, ids = ev.hits(FOOD_FAR, robot.home)
            assert face not in set(ids.tolist()) and robot.body not in set(ids.tolist())
            assert set(ids.tolist()) <= set(ev.body_names)
        base_after = p.getBasePositionAndOrientation(robot.body, physicsClientId=robot.client)
        np.testing.assert_allclose(base_after[0], base_before[0], atol=1e-12)
        np.testing.assert_allclose(robot.fk(robot.home), fk_before, atol=1e-9)
    finally:
        p.removeBody(face, physicsClientId=robot.client)


# --- Eq. 14 -------------------------------------------------------------------------------
def test_edge_cost_is_cost_at_midpoint(ev_away, robot):
    t_a = translation(0.0, 0.06, 0.1)
    t_b = translation(0.0, 0.06, 0.3)
    t_b[:3, :3] = axis_angle_to_matrix(np.array([0.0, 0.0, 1.0]), np.radians(90))
    t_mid = translation(0.0, 0.06, 0.2)
    t_mid[:3, :3] = axis_angle_to_matrix(np.array([0.0, 0.0, 1.0]), np.radians(45))
    q_a, q_b = robot.home, robot.home
    assert ev_away.edge_cost(t_a, q_a, t_b, q_b) == pytest.approx(ev_away.cost(t_mid, robot.home), rel=1e-9)
    assert ev_away.edge_cost(t_a, q_a, t_a, q_a) == pytest.approx(ev_away.cost(t_a, q_a), rel=1e-12)


def test_heatmap_png(tmp_path, ev_default, robot):
    import matplotlib.image as mpimg

    pts, _ = ev_default.hits(FOOD_FAR, robot.home)
    out = tmp_path / "comfort.png"
    heatmap_png(out, PARAMS, hits=pts, title="home")
    img = mpimg.imread(out)
    assert img.ndim == 3 and img.shape[0] > 200 and img.shape[1] > 400
    heatmap_png(tmp_path / "empty.png", PARAMS)
    assert (tmp_path / "empty.png").stat().st_size > 1000
