"""scene.py and goals.py: presets, frames, the sampler's cascade, the exact goal check, costs."""

import math

import numpy as np
import pytest
from bite_transfer_core.transforms import axis_angle_to_matrix, make_transform
from bite_transfer_planner.constraints import projection_check
from bite_transfer_planner.costs.comfort import ComfortCache
from bite_transfer_planner.costs.efficiency import volume_outside
from bite_transfer_planner.goals.representatives import find_goals
from bite_transfer_planner.goals.sampling import GoalDistribution
from bite_transfer_planner.params import PlannerParams
from bite_transfer_planner.scene import PRESETS, Scene, pose_on_fork_preset


@pytest.fixture(scope="module")
def scenes():
    out = {p: Scene.build("carrot", p) for p in PRESETS}
    yield out
    for s in out.values():
        s.close()


def test_presets_put_the_long_axis_where_the_paper_says(scenes):
    food = scenes["vertical"].food
    axes = {p: pose_on_fork_preset(p, food)[:3, 2] for p in PRESETS}  # food z in fork frame
    np.testing.assert_allclose(np.abs(axes["vertical"]), [0, 1, 0], atol=1e-12)   # up-down, across tines
    np.testing.assert_allclose(np.abs(axes["horizontal"]), [1, 0, 0], atol=1e-12)  # left-right
    assert abs(axes["yaw"][1]) < 1e-12 and abs(abs(axes["yaw"][0]) - math.sqrt(0.5)) < 1e-12
    assert 0.2 < abs(axes["roll-pitch"][2]) < 0.9  # pitched out of the fork's plane
    with pytest.raises(ValueError, match="preset: unknown 'diagonal'"):
        pose_on_fork_preset("diagonal", food)


def test_frames_round_trip_through_the_robot(scenes):
    s = scenes["vertical"]
    q = s.robot.home
    t_food = s.food_pose_at(q)
    np.testing.assert_allclose(s.base_forktip(t_food), s.robot.fk(q), atol=1e-9)
    res = s.ik(t_food, q)
    assert res.success and res.pos_err < 1e-3


def test_goal_cascade_equals_full_projection_and_c2(scenes):
    for preset, s in scenes.items():
        dist = GoalDistribution.from_params(s.params, s.food.extents)
        t = dist.sample(3000, np.random.default_rng(7), s.T_fork_food)
        full = projection_check(s.mouth, s.food.vertices, s.food.edges, t, attached=s.attached,
                                margin=s.params.clearance)
        full &= volume_outside(s.food.vertices, s.food.faces, t) <= (1 - s.params.min_inside_fraction) * s.food.volume
        fast = s.goal_batch_check(s.mouth, s.food.vertices, s.food.edges, t)
        np.testing.assert_array_equal(fast, full, err_msg=preset)
        assert fast.sum() > 5, preset


def test_the_edge_check_equals_the_full_projection_without_c2(scenes):
    # motion_batch_check (the bodies near the face in one projection) against the checks one by one,
    # on goal samples pulled out along the mouth axis by up to 15 cm (in the face, at it, in front)
    rng = np.random.default_rng(11)
    for preset, s in scenes.items():
        dist = GoalDistribution.from_params(s.params, s.food.extents)
        t = dist.sample(3000, rng, s.T_fork_food)
        t[:, 2, 3] += rng.uniform(-0.02, 0.15, len(t))
        full = projection_check(s.mouth, s.food.vertices, s.food.edges, t, attached=s.attached,
                                margin=s.params.clearance)
        for rows in (slice(None), slice(0, 7), slice(100, 101)):
            got = s.motion_batch_check(t[rows])
            np.testing.assert_array_equal(got, full[rows], err_msg=preset)
            np.testing.assert_array_equal(got, s.goal_batch_check(s.mouth, s.food.vertices, s.food.edges, t[rows],
                                                                  require_inside=False), err_msg=preset)
        assert 0.05 < full.mean() < 0.95, (preset, full.mean())


def test_exact_goal_check_rejects_unreachable_and_colliding(scenes):
    s = scenes["horizontal"]
    far = make_transform(np.eye(3), [0.0, 0.0, 1.5])  # 1.5 m in front of the face: out of reach
    chk = s.exact_goal_check(far)
    assert not chk.ok and chk.reason.startswith("unreachable")
    # the carrot (long axis along fork x) pushed flat against the face: food/fork/hand collide
    flat = make_transform(axis_angle_to_matrix(np.array([0.0, 1.0, 0.0]), math.pi / 2), [0.0, 0.05, -0.01])
    res = s.ik(flat)
    chk = s.exact_state_check(flat, res.q)
    assert not chk.ok and "collision" in chk.reason


def test_find_goals_is_deterministic_with_costs_in_range(scenes):
    s = scenes["vertical"]
    comfort = ComfortCache(s)
    try:
        a = find_goals(s, seed=3, comfort=comfort)
        b = find_goals(s, seed=3, comfort=comfort)
    finally:
        comfort.close()
    assert a.sampling.n_goals == s.params.n_samples == 150
    assert len(a.checks) == s.params.n_clusters == 15
    np.testing.assert_array_equal(a.clustering.medoid_indices, b.clustering.medoid_indices)
    assert [g.comfort for g in a.goals] == [g.comfort for g in b.goals]
    assert len(a.goals) >= 10
    for g in a.goals:
        assert 0.0 <= g.comfort <= 1.0
        assert 0.0 <= g.efficiency <= (1 - s.params.min_inside_fraction) ** (1 / 3) + 1e-9
        assert s.exact_state_check(g.T_mouth_food, g.q).ok


def test_too_big_food_gives_zero_goals_with_a_reason():
    params = PlannerParams(sampling_timeout=1.0, max_candidates=20_000)
    s = Scene.build("carrot", "horizontal", scale=(6.0, 6.0, 6.0), params=params)
    try:
        g = find_goals(s, seed=0)
    finally:
        s.close()
    assert g.goals == [] and g.sampling.n_goals == 0
    assert "no feasible goal among" in g.reason and g.sampling.n_candidates <= 20_000
