"""Tests for goals/learned.py: the Learned Constraints goal check (paper Section III-B, Appendix A)."""

import numpy as np
import pytest
import torch
from bite_transfer_planner.goals import learned
from bite_transfer_planner.goals import learned_training as training
from bite_transfer_planner.goals.representatives import find_goals
from bite_transfer_planner.goals.sampling import GoalDistribution, sample_feasible_goals
from bite_transfer_planner.params import PlannerParams
from bite_transfer_planner.scene import Scene

# Measured for the shipped model (format 2, 62 -> 64 -> 64 -> 1) on its 300k-sample holdout of
# unseen scenes: non-colliding 0.934, colliding 0.989, balanced 0.962 at 0.5; precision 0.809 at
# the planner's 0.8 (0.43-0.56 for the format-1 model).  Floors leave margin for the smaller
# holdout here (about 400 positives).
FLOOR_BALANCED = 0.88
FLOOR_POS = 0.82
FLOOR_NEG = 0.95
FLOOR_PRECISION_08 = 0.7


@pytest.fixture(scope="module")
def model():
    return learned.load()


@pytest.fixture(scope="module")
def holdout():
    return training.make_dataset(20_480, seed=2024, goals_per_scene=512)


def test_shipped_model_loads_small(model):
    assert learned.DEFAULT_MODEL_PATH.is_file()
    assert learned.DEFAULT_MODEL_PATH.stat().st_size < 1_000_000
    blob = torch.load(learned.DEFAULT_MODEL_PATH, map_location="cpu", weights_only=True)
    assert tuple(blob["feature_names"]) == learned.FEATURE_NAMES
    assert model.mean.shape == (learned.N_FEATURES,) and model.std.shape == (learned.N_FEATURES,)
    assert model.meta["n_train"] > 0


def test_holdout_accuracy_above_floor(model, holdout):
    assert 0.005 < holdout.positive_fraction < 0.2  # the label shift the weighting handles
    acc = training.accuracy(model.predict(holdout.X), holdout.y)
    assert acc["n_pos"] > 100
    assert acc["pos"] >= FLOOR_POS, acc
    assert acc["neg"] >= FLOOR_NEG, acc
    assert acc["balanced"] >= FLOOR_BALANCED, acc
    assert training.accuracy(model.predict(holdout.X, 0.8), holdout.y)["precision"] >= FLOOR_PRECISION_08


def test_dataset_labels_are_the_scene_check():
    data = training.make_dataset(300, seed=7, goals_per_scene=300)
    assert data.X.shape == (300, learned.N_FEATURES) and data.y.dtype == bool
    # rebuild the one scene and its goals from the same seed: features and labels match
    rng = np.random.default_rng(np.random.SeedSequence(7).spawn(1)[0])
    scene = training.random_scene(rng)
    goals = GoalDistribution.from_params(scene.params, scene.food.extents).sample(300, rng, scene.T_fork_food)
    np.testing.assert_allclose(data.X, learned.features(
        learned.scene_features(scene.mouth, scene.food, scene.T_fork_food), goals,
        learned.food_points(scene.food, scene.T_fork_food)), rtol=1e-6, atol=1e-7)
    np.testing.assert_array_equal(
        data.y, scene.goal_batch_check(scene.mouth, scene.food.vertices, scene.food.edges, goals))
    assert 0.045 <= data.X[0, 0] <= 0.065 and 0.035 <= data.X[0, 1] <= 0.055


def test_learned_check_signature_and_sampling(model):
    params = PlannerParams()
    scene = Scene.build("strawberry", "horizontal", params=params)
    check = learned.make_learned_check(scene, model=model)
    goals = GoalDistribution.from_params(params, scene.food.extents).sample(
        256, np.random.default_rng(0), scene.T_fork_food)
    ok = check(scene.mouth, scene.food.vertices, scene.food.edges, goals)
    assert ok.shape == (256,) and ok.dtype == bool
    p = check.probabilities(scene.mouth, goals)
    assert p.shape == (256,) and np.all((p >= 0) & (p <= 1))
    np.testing.assert_array_equal(ok, p > 0.5)
    res = sample_feasible_goals(scene.mouth, scene.food, scene.T_fork_food, params,
                                np.random.default_rng(1), check=check)
    assert res.reason == "ok" and res.n_goals == params.n_samples
    truth = scene.goal_batch_check(scene.mouth, scene.food.vertices, scene.food.edges, res.goals)
    assert truth.mean() > 0.2  # sample quality: far above the ~5 % base rate
    # the default constructor loads the shipped model
    assert learned.LearnedCheck().bind(scene)(scene.mouth, None, None, goals[:3]).shape == (3,)


def test_fast_inference_is_the_network(model):
    scene = Scene.build("celery", "vertical")
    check = learned.make_learned_check(scene, model=model)
    goals = GoalDistribution.from_params(scene.params, scene.food.extents).sample(
        500, np.random.default_rng(3), scene.T_fork_food)
    np.testing.assert_allclose(check.logits(scene.mouth, goals), model.logits(check._features(scene.mouth, goals)),
                               rtol=1e-4, atol=1e-4)
    # the points of P: the food's box corners and the fork's points, in the mouth frame
    pts = learned.food_points(scene.food, scene.T_fork_food)
    g = learned.goal_features(goals[:2], pts)
    tip = goals[0] @ np.linalg.inv(scene.T_fork_food) @ np.array([0.0, 0.0, -0.06, 1.0])
    np.testing.assert_allclose(g[0, 9 + 3 * 9:9 + 3 * 10], tip[:3], atol=1e-12)
    assert np.all(g[:, 9:9 + 24].reshape(2, 8, 3).min(axis=1) < g[:, :3])


def test_sampling_by_parts_is_the_same_as_by_poses(model):
    """The fast path of sample_feasible_goals (the learned check judges fork orientations and
    offsets before they are composed) gives the same predictions, candidates and goals."""
    from bite_transfer_planner.goals.sampling import compose_goals

    scene = Scene.build("carrot", "roll-pitch")
    check = learned.make_learned_check(scene, threshold=0.8, model=model)
    dist = GoalDistribution.from_params(scene.params, scene.food.extents)
    r_fork, offsets = dist.sample_parts(2000, np.random.default_rng(9))
    poses = compose_goals(r_fork, offsets, scene.T_fork_food)
    np.testing.assert_array_equal(poses, dist.sample(2000, np.random.default_rng(9), scene.T_fork_food))
    fast = check.check_parts(scene.mouth, r_fork, offsets)
    logits = check.logits(scene.mouth, poses)
    near = np.abs(logits - check._logit_threshold) < 1e-4    # float32 rounding may flip these alone
    assert 20 < fast.sum() < 1900 and near.sum() < 5
    np.testing.assert_array_equal(fast[~near], (logits > check._logit_threshold)[~near])
    with pytest.raises(ValueError, match="check_parts"):
        check.check_parts(scene.mouth, r_fork[:3], offsets[:2])

    class PosesOnly:   # the same check without the fast path
        def __call__(self, mouth, vertices, edges, T):
            return check(mouth, vertices, edges, T)

    params = scene.params.with_(batch_size=scene.params.learned_batch_size)
    a = sample_feasible_goals(scene.mouth, scene.food, scene.T_fork_food, params,
                              np.random.default_rng(4), check=check)
    b = sample_feasible_goals(scene.mouth, scene.food, scene.T_fork_food, params,
                              np.random.default_rng(4), check=PosesOnly())
    assert a.reason == b.reason == "ok" and a.n_candidates == b.n_candidates
    np.testing.assert_allclose(a.goals, b.goals, atol=1e-12)


def test_recheck_falls_back_on_the_next_member():
    from bite_transfer_planner.goals.representatives import recheck_representatives

    scene = Scene.build("strawberry", "horizontal")
    goals = GoalDistribution.from_params(scene.params, scene.food.extents).sample(
        400, np.random.default_rng(5), scene.T_fork_food)
    ok = scene.goal_batch_check(scene.mouth, scene.food.vertices, scene.food.edges, goals)
    bad, good = np.flatnonzero(~ok), np.flatnonzero(ok)
    assert bad.size >= 3 and good.size >= 2
    orders = [np.array([bad[0], bad[1], good[0]]), np.array([good[1], bad[2]]), np.array([bad[2]])]
    idx, passed = recheck_representatives(scene, goals, orders, tries=4)
    assert idx.tolist() == [good[0], good[1], bad[2]] and passed.tolist() == [True, True, False]
    idx, passed = recheck_representatives(scene, goals, orders, tries=2)   # good[0] is third
    assert idx.tolist() == [bad[0], good[1], bad[2]] and passed.tolist() == [False, True, False]


def test_learned_sampling_filters_false_positives(model):
    scene = Scene.build("strawberry", "horizontal", params=PlannerParams(n_samples=60, n_clusters=6))
    try:
        gs = find_goals(scene, seed=0, check=learned.make_learned_check(scene, model=model))
        assert gs.sampling.n_goals == 60
        assert len(gs.checks) == 6
        for g in gs.goals:
            assert scene.goal_batch_check(scene.mouth, scene.food.vertices, scene.food.edges,
                                          g.T_mouth_food[None])[0]
    finally:
        scene.close()


def test_train_and_evaluate_commands_end_to_end(tmp_path, capsys):
    from bite_transfer_planner.cli.common import standalone
    from bite_transfer_planner.cli.constraints import ConstraintsVerb

    out = tmp_path / "m.pt"
    assert standalone(ConstraintsVerb(), ["train", "--samples", "3000", "--goals-per-scene", "300", "--epochs", "2",
                                          "--hidden", "16", "--out", str(out)], "constraints") == 0
    text = capsys.readouterr().out
    assert "50 % drawn near feasible goals" in text and "threshold  precision" in text
    m = learned.load(out)
    assert m.meta["n_train"] == 3000 and m.meta["data"]["boundary_fraction"] == 0.5
    assert standalone(ConstraintsVerb(), ["evaluate", "--model", str(out), "--samples", "1000",
                                          "--goals-per-scene", "500", "--scenes", "2"], "constraints") == 0
    assert "learned check:" in capsys.readouterr().out
    assert standalone(ConstraintsVerb(), ["train", "--samples", "300", "--holdout", "1.5", "--out", str(out)],
                      "constraints") == 2


def test_boundary_samples_sit_near_the_constraint_boundary():
    plain = training.make_dataset(4096, seed=11, goals_per_scene=512)
    near = training.make_dataset(4096, seed=11, goals_per_scene=512, boundary_fraction=0.5)
    assert near.meta["boundary_fraction"] == 0.5
    # half of each scene's samples are perturbed feasible draws: many more positives
    assert near.positive_fraction > 5 * plain.positive_fraction
    with pytest.raises(ValueError, match="boundary_fraction"):
        training.make_dataset(100, boundary_fraction=1.0)


def test_tiny_training_lowers_loss(tmp_path):
    data = training.make_dataset(800, seed=3, goals_per_scene=100)
    assert data.y.any() and not data.y.all()
    m, hist = training.train(data, epochs=1, batch_size=32, hidden=16, lr=3e-3)
    assert len(hist) == 2
    assert hist[-1]["train_loss"] < hist[0]["train_loss"]
    path = learned.save(m, tmp_path / "tiny.pt")
    m2 = learned.load(path)
    np.testing.assert_allclose(m2.logits(data.X[:50]), m.logits(data.X[:50]), rtol=1e-5, atol=1e-6)


def test_bad_inputs_raise(model):
    scene = Scene.build("carrot", "yaw")
    check = learned.make_learned_check(scene, model=model)
    with pytest.raises(ValueError, match="T_mouth_food"):
        check(scene.mouth, None, None, np.eye(4))  # (4, 4), not (B, 4, 4)
    with pytest.raises(ValueError, match="T_mouth_food"):
        check(scene.mouth, None, None, np.zeros((5, 3, 3)))
    with pytest.raises(ValueError, match="T_mouth_food"):
        check(scene.mouth, None, None, np.full((2, 4, 4), np.nan))
    with pytest.raises(ValueError, match="X"):
        model.logits(np.zeros((4, learned.N_FEATURES - 1)))
    with pytest.raises(ValueError, match="threshold"):
        learned.make_learned_check(scene, threshold=1.5, model=model)
    with pytest.raises(ValueError, match="not bound"):
        learned.LearnedCheck(model=model)(scene.mouth, None, None, np.eye(4)[None])
    with pytest.raises(ValueError, match="n"):
        training.make_dataset(0)
    data = training.make_dataset(64, seed=1, goals_per_scene=64)
    with pytest.raises(ValueError, match="data.y"):
        training.train(training.Dataset(data.X, data.y[:10], data.groups), epochs=1)
    with pytest.raises(ValueError, match="data.X"):
        training.train(training.Dataset(data.X[:, :5], data.y, data.groups), epochs=1)
