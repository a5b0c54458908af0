"""Tests for sampling.py: D_g, Algorithm 1 (projection check), the exact fcl check."""

import math
import time

import numpy as np
import pytest
import trimesh
from bite_transfer_core.geometry.foods import make_food
from bite_transfer_core.geometry.mouth import MouthModel
from bite_transfer_core.transforms import Pose, validate_transforms
from bite_transfer_planner.constraints import (
    combine_bodies,
    exact_check,
    exact_check_batch,
    fork_poses,
    projection_check,
    projection_counts,
)
from bite_transfer_planner.goals.sampling import GoalDistribution, sample_feasible_goals
from bite_transfer_planner.params import PlannerParams

PARAMS = PlannerParams()
MOUTH = MouthModel.from_params(PARAMS)



def projection_report(mouth, food_vertices, food_edges, T_mouth_food, attached=None,
                      margin: float = 0.0) -> list[str]:
    """Test helper: per-pose human-readable reasons ("ok" or the violation counts), length B."""
    v, e = combine_bodies(food_vertices, food_edges, attached)
    bad_v, bad_c = projection_counts(mouth, v, e, T_mouth_food, margin)
    out = []
    for nv, nc in zip(bad_v.tolist(), bad_c.tolist(), strict=True):
        if nv == 0 and nc == 0:
            out.append("ok")
        else:
            out.append(f"{nv} vertices inside the face/behind the cavity, "
                       f"{nc} face-plane crossings outside the mouth ellipse")
    return out


def make_exact_sampling_check(food, attached_meshes=()):
    """Test helper: a ``check`` for :func:`sample_feasible_goals` that runs the exact 3D test instead of
    the projection (slow; for validation).  food: FoodModel; attached_meshes: rigid bodies
    in the food frame as [(verts (W,3), faces (F',3))].  The vertices/edges the sampler
    passes are ignored; each body is checked with its own faces at T_mouth_food."""
    bodies = [(food.vertices, food.faces)] + [(np.asarray(v, float), np.asarray(f, np.int64))
                                              for v, f in attached_meshes]

    def check(mouth, vertices, edges, T_mouth_food):
        ok = None
        for v, f in bodies:
            r = exact_check_batch(mouth, v, f, T_mouth_food)
            ok = r if ok is None else ok & r
        return ok

    return check


def _pose(r=None, p=(0.0, 0.0, 0.0)):
    t = np.eye(4)
    t[:3, :3] = np.eye(3) if r is None else r
    t[:3, 3] = p
    return t


R_Z_TO_X = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])  # food z -> x


def _vertical_fork_food():
    return _pose(p=(0.0, 0.0, 0.02))


def _horizontal_fork_food():
    return _pose(R_Z_TO_X, (0.0, 0.0, -0.01))


def test_aligned_carrot_accepted_perpendicular_rejected():
    carrot = make_food("carrot")  # 6 cm long, mouth 5.5 cm wide
    aligned = _pose()  # long axis along the mouth axis, half of it in the mouth
    perpendicular = _pose(R_Z_TO_X)  # long axis along mouth x
    ok = projection_check(MOUTH, carrot.vertices, carrot.edges, np.stack([aligned, perpendicular]))
    assert ok.tolist() == [True, False]
    exact = exact_check_batch(MOUTH, carrot.vertices, carrot.faces, np.stack([aligned, perpendicular]))
    assert exact.tolist() == [True, False]
    # perpendicular but fully in front of the face: free
    assert projection_check(MOUTH, carrot.vertices, carrot.edges, _pose(R_Z_TO_X, (0, 0, 0.0095)))[0]
    # aligned but too deep (tip behind the back wall at z = -0.06)
    assert not projection_check(MOUTH, carrot.vertices, carrot.edges, _pose(p=(0, 0, -0.035)))[0]
    # aligned, shifted sideways so the side wall cuts the face plane
    assert not projection_check(MOUTH, carrot.vertices, carrot.edges, _pose(p=(0.02, 0, 0)))[0]
    bad_v, bad_c = projection_counts(MOUTH, carrot.vertices, carrot.edges, perpendicular[None])
    assert bad_v[0] > 0 and bad_c[0] > 0
    rep = projection_report(MOUTH, carrot.vertices, carrot.edges, np.stack([aligned, perpendicular]))
    assert rep[0] == "ok" and "outside the mouth ellipse" in rep[1]


def test_crossing_points_matter():
    # a thin rod whose only vertices are inside the cavity and far outside in front of the face:
    # the vertex test alone passes, the edge crossing at z = 0 lies outside the ellipse.
    a, b = np.array([0.0, 0.02, -0.002]), np.array([0.0, 0.12, 0.05])
    d = b - a
    rod = trimesh.creation.box((0.002, 0.002, float(np.linalg.norm(d))))
    th = -math.atan2(d[1], d[2])
    r = np.array([[1.0, 0, 0], [0, math.cos(th), -math.sin(th)], [0, math.sin(th), math.cos(th)]])
    assert np.allclose(r[:, 2], d / np.linalg.norm(d))
    t = _pose(r, (a + b) / 2)
    pts = rod.vertices @ t[:3, :3].T + t[:3, 3]
    assert np.sum(pts[:, 2] < 0) == 4
    assert np.all(MOUTH.inside_cavity(pts[pts[:, 2] < 0]))  # every submerged vertex is fine
    assert not projection_check(MOUTH, rod.vertices, rod.faces, t)[0]
    assert not exact_check(MOUTH, [(rod.vertices, rod.faces, t)])


def test_distribution_cap_roll_and_offsets():
    dist = GoalDistribution.from_params(PARAMS, make_food("carrot").extents)
    w = 0.5 * 0.06 / 2
    assert np.allclose(dist.offset_min, np.array(PARAMS.offset_min) - w)
    assert np.allclose(dist.offset_max, np.array(PARAMS.offset_max) + w)
    assert np.allclose(GoalDistribution.from_params(PARAMS).offset_min, PARAMS.offset_min)
    rng = np.random.default_rng(3)
    r = dist.sample_fork_rotations(20000, rng)
    assert np.allclose(np.einsum("nij,nkj->nik", r, r), np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(r), 1.0)
    axis = r[:, :, 2]  # fork +z in the mouth frame
    cos_t = -axis[:, 2]
    alpha = PARAMS.cap_half_angle
    assert cos_t.min() >= math.cos(alpha) - 1e-12
    # uniform on the cap: cos(theta) uniform on [cos(alpha), 1]
    assert cos_t.mean() == pytest.approx((1 + math.cos(alpha)) / 2, abs=0.005)
    assert np.mean(cos_t < (1 + math.cos(alpha)) / 2) == pytest.approx(0.5, abs=0.02)
    # azimuth uniform: mean tilt direction ~ 0
    assert np.abs(axis[:, :2].mean(axis=0)).max() < 0.01
    # free roll: fork x direction spans all angles (mean of the projected x axis ~ 0)
    assert np.abs(r[:, :, 0].mean(axis=0)).max() < 0.02
    t_ff = _horizontal_fork_food()
    goals = dist.sample(1000, np.random.default_rng(4), t_ff)
    pos = goals[:, :3, 3]
    assert np.all(pos >= dist.offset_min) and np.all(pos <= dist.offset_max)
    # food orientation = R_fork @ R_fork_food: the fork pose recovered lies in the cap
    t_mf = fork_poses(goals, t_ff)
    assert np.all(-t_mf[:, 2, 2] >= math.cos(alpha) - 1e-9)
    assert np.allclose(t_mf @ t_ff, goals)


def test_sampler_collects_n_goals_all_feasible_and_deterministic():
    carrot = make_food("carrot")
    for t_ff in (_vertical_fork_food(), _horizontal_fork_food()):
        res = sample_feasible_goals(MOUTH, carrot, t_ff, PARAMS, np.random.default_rng(7))
        assert res.reason == "ok"
        assert res.goals.shape == (150, 4, 4)
        assert res.n_batches >= 1 and res.n_candidates == res.n_batches * PARAMS.batch_size
        assert 0 < res.accepted_fraction <= 1
        assert np.all(projection_check(MOUTH, carrot.vertices, carrot.edges, res.goals))
        assert np.all(exact_check_batch(MOUTH, carrot.vertices, carrot.faces, res.goals))
        again = sample_feasible_goals(MOUTH, carrot, t_ff, PARAMS, np.random.default_rng(7))
        assert np.array_equal(res.goals, again.goals)
        other = sample_feasible_goals(MOUTH, carrot, t_ff, PARAMS, np.random.default_rng(8))
        assert not np.array_equal(res.goals, other.goals)


def test_projection_agrees_with_exact_fcl_check():
    """Algorithm 1's projection vs the 3D fcl check on 2,000 poses per food from a distribution
    wider than D_g (cap 90 deg, larger offsets) so that both outcomes are common."""
    wide = GoalDistribution(math.radians(90), (-0.025, -0.025, -0.08), (0.025, 0.025, 0.05))
    rng = np.random.default_rng(11)
    for food_type, t_ff in [("carrot", _vertical_fork_food()), ("carrot", _horizontal_fork_food()),
                            ("strawberry", _pose(p=(0, 0, 0.01))), ("celery", _horizontal_fork_food()),
                            ("cantaloupe", _pose(R_Z_TO_X, (0, 0, -0.005)))]:
        food = make_food(food_type)
        goals = wide.sample(2000, rng, t_ff)
        proj = projection_check(MOUTH, food.vertices, food.edges, goals)
        exact = exact_check_batch(MOUTH, food.vertices, food.faces, goals)
        agreement = float(np.mean(proj == exact))
        share = float(np.mean(exact))
        print(f"{food_type}: agreement {agreement:.4f}, collision-free share {share:.3f}")
        assert agreement >= 0.99
        assert 0.1 <= share <= 0.9


def test_attached_fork_body_is_checked():
    carrot = make_food("carrot")
    # a "hand" box, 8 cm wide (wider than the mouth), rigidly attached behind the carrot, in the food frame
    hand = trimesh.creation.box((0.08, 0.03, 0.02))
    hand_far = hand.vertices + np.array([0.0, 0.0, -0.05])
    hand_close = hand.vertices + np.array([0.0, 0.0, -0.03])
    flip = np.diag([1.0, -1.0, -1.0])  # food +z points into the mouth
    deep = _pose(flip, (0.0, 0.0, -0.025))  # carrot spans mouth z in [-0.055, 0.005]
    assert projection_check(MOUTH, carrot.vertices, carrot.edges, deep)[0]
    # far hand spans mouth z in [0.015, 0.035]: free; close hand spans [-0.005, 0.015]: hits the face
    assert projection_check(MOUTH, carrot.vertices, carrot.edges, deep, attached=[(hand_far, hand.faces)])[0]
    assert not projection_check(MOUTH, carrot.vertices, carrot.edges, deep,
                                attached=[(hand_close, hand.faces)])[0]
    assert exact_check(MOUTH, [(carrot.vertices, carrot.faces, deep), (hand_far, hand.faces, deep)])
    assert not exact_check(MOUTH, [(carrot.vertices, carrot.faces, deep), (hand_close, hand.faces, deep)])
    shallow = _pose(flip, (0.0, 0.0, -0.01))
    check = make_exact_sampling_check(carrot, [(hand_close, hand.faces)])
    assert check(MOUTH, None, None, np.stack([shallow, deep])).tolist() == [True, False]
    res = sample_feasible_goals(MOUTH, carrot, _vertical_fork_food(), PARAMS, np.random.default_rng(1),
                                attached=[(hand_close, hand.faces)])
    assert res.reason == "ok"
    assert np.all(exact_check_batch(MOUTH, hand_close, hand.faces, res.goals))


def test_exact_check_catches_buried_body():
    cube = trimesh.creation.box((0.01, 0.01, 0.01))
    inside_face = _pose(p=(0.1, 0.0, -0.05))  # fully inside the face slab, touches no surface
    in_mouth = _pose(p=(0.0, 0.0, -0.02))
    in_front = _pose(p=(0.1, 0.0, 0.02))
    assert not exact_check(MOUTH, [(cube.vertices, cube.faces, inside_face)])
    assert exact_check(MOUTH, [(cube.vertices, cube.faces, in_mouth)])
    assert exact_check(MOUTH, [(cube.vertices, cube.faces, in_front)])
    ok = exact_check_batch(MOUTH, cube.vertices, cube.faces, np.stack([inside_face, in_mouth, in_front]))
    assert ok.tolist() == [False, True, True]


def test_too_big_food_returns_zero_goals_promptly():
    huge = make_food("carrot", scale=(6.0, 6.0, 6.0))  # 10.8 cm diameter, 36 cm long
    params = PARAMS.with_(max_candidates=20_000)
    t0 = time.perf_counter()
    res = sample_feasible_goals(MOUTH, huge, _vertical_fork_food(), params, np.random.default_rng(0))
    assert time.perf_counter() - t0 < 2.0
    assert res.goals.shape == (0, 4, 4)
    assert res.reason == "candidate budget exhausted"
    assert res.n_candidates == 20_000
    assert res.accepted_fraction == 0.0
    res = sample_feasible_goals(MOUTH, huge, _vertical_fork_food(), PARAMS.with_(sampling_timeout=0.05),
                                np.random.default_rng(0))
    assert res.reason == "timeout" and res.n_goals == 0 and res.elapsed < 1.0


def test_bad_inputs():
    carrot = make_food("carrot")
    bad = _vertical_fork_food()
    bad[0, 3] = np.nan
    with pytest.raises(ValueError, match="T_fork_food: not finite"):
        sample_feasible_goals(MOUTH, carrot, bad, PARAMS, np.random.default_rng(0))
    skew = np.eye(4)
    skew[0, 1] = 0.3
    with pytest.raises(ValueError, match="T_fork_food: not a rigid transform: rotation part is not a proper rotation"):
        sample_feasible_goals(MOUTH, carrot, skew, PARAMS, np.random.default_rng(0))
    with pytest.raises(ValueError, match="goal: expected shape"):
        validate_transforms(np.eye(3), "goal")
    with pytest.raises(ValueError, match=r"quaternion: not a unit quaternion"):
        Pose([0, 0, 0.02], [0, 0, 0, 2.0])
    with pytest.raises(ValueError, match=r"quaternion: contains NaN"):
        Pose([0, 0, 0.02], [0, 0, np.nan, 1.0])
    with pytest.raises(ValueError, match=r"position: contains NaN"):
        Pose([np.nan, 0, 0.02], [0, 0, 0, 1.0])
    assert np.allclose(Pose([0, 0, 0.02], [0, 0, 0, 1.0]).matrix(), _vertical_fork_food())
    with pytest.raises(ValueError, match="cap_half_angle"):
        GoalDistribution(0.0, (0, 0, 0), (0, 0, 0))
    with pytest.raises(ValueError, match="offset_min/offset_max"):
        GoalDistribution(1.0, (0, 0, 1), (0, 0, 0))
    with pytest.raises(ValueError, match=r"attached\[0\]\.vertices"):
        projection_check(MOUTH, carrot.vertices, carrot.edges, np.eye(4), attached=[(np.full((3, 3), np.nan),
                                                                                     [[0, 1, 2]])])


def test_roll_limit_keeps_the_roll_near_the_references():
    """roll_limit with a reference (the start's fork): each sample's roll lies within the limit of the
    roll nearest the reference's for its fork axis, so with a narrow cap the rotation from the
    reference is at most the limit (plus the cap); without a reference, or at pi, the roll is free."""
    from bite_transfer_core.transforms import rotation_angle

    ref_roll = 0.7
    c, s = math.cos(ref_roll), math.sin(ref_roll)
    reference = np.diag([1.0, -1.0, -1.0]) @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    narrow = PARAMS.with_(cap_half_angle=1e-3)
    rng = np.random.default_rng(5)
    limited = GoalDistribution.from_params(narrow.with_(roll_limit=0.3), reference=reference)
    r = limited.sample_fork_rotations(5000, rng)
    ang = np.array([rotation_angle(reference, x) for x in r])
    assert ang.max() <= 0.3 + 2e-3 and ang.max() > 0.25  # up to the limit, not beyond
    free = GoalDistribution.from_params(narrow.with_(roll_limit=math.pi), reference=reference).sample_fork_rotations(
        5000, rng)
    assert max(rotation_angle(reference, x) for x in free) > 3.0  # pi: the paper's free roll
    no_ref = GoalDistribution.from_params(narrow.with_(roll_limit=0.3)).sample_fork_rotations(5000, rng)
    assert max(rotation_angle(reference, x) for x in no_ref) > 3.0
    # with the full cap, the fork axes still cover the cap uniformly
    r = GoalDistribution.from_params(PARAMS.with_(roll_limit=0.3), reference=reference).sample_fork_rotations(
        20000, rng)
    cos_t = -r[:, 2, 2]
    assert cos_t.mean() == pytest.approx((1 + math.cos(PARAMS.cap_half_angle)) / 2, abs=0.005)
    for bad in (0.0, -1.0, 4.0, math.nan):
        with pytest.raises(ValueError, match="roll_limit"):
            GoalDistribution(PARAMS.cap_half_angle, PARAMS.offset_min, PARAMS.offset_max, bad, reference)
    with pytest.raises(ValueError, match="roll_limit"):
        PARAMS.with_(roll_limit=4.0)
