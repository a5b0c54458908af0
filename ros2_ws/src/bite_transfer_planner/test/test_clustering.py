"""Pose metric and k-medoids clustering (Appendix A)."""

import numpy as np
import pytest
from bite_transfer_core.metric import pairwise_pose_distance, pose_distance
from bite_transfer_core.transforms import axis_angle_to_matrix, make_transform
from bite_transfer_planner.goals.clustering import cluster_goals


def random_poses(n, seed=0, spread=0.02):
    rng = np.random.default_rng(seed)
    return make_transform(axis_angle_to_matrix(rng.normal(size=(n, 3)), rng.uniform(0, 1.0, n)),
                          rng.normal(size=(n, 3)) * spread)


def test_pose_metric_values():
    a = np.eye(4)
    b = make_transform(axis_angle_to_matrix(np.array([0.0, 1.0, 0.0]), 0.5), np.array([0.03, 0.04, 0.0]))
    assert pose_distance(a, b, 0.1) == pytest.approx(0.05 + 0.1 * 0.5)
    assert pose_distance(a, a, 0.1) == pytest.approx(0.0, abs=1e-6)


def test_pairwise_matches_pointwise_and_is_a_metric():
    t = random_poses(40)
    d = pairwise_pose_distance(t, 0.05)
    assert d.shape == (40, 40)
    np.testing.assert_allclose(d, d.T, atol=1e-12)
    np.testing.assert_allclose(np.diag(d), 0.0, atol=1e-6)
    np.testing.assert_allclose(d[3, 7], pose_distance(t[3], t[7], 0.05), rtol=1e-9)
    # triangle inequality on all triples
    assert np.all(d[:, None, :] <= d[:, :, None] + d[None, :, :].transpose(0, 2, 1) + 1e-9)


def test_kmedoids_finds_separated_clusters():
    centres = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.1, 0.0]])
    rng = np.random.default_rng(3)
    pts = np.concatenate([c + rng.normal(scale=0.002, size=(30, 3)) for c in centres])
    t = make_transform(np.broadcast_to(np.eye(3), (90, 3, 3)), pts)
    res = cluster_goals(t, 3, 0.05, seed=0)
    assert len(res.medoid_indices) == 3
    # one medoid per cluster, every member labelled with its own cluster
    assert sorted(res.medoid_indices // 30) == [0, 1, 2]
    for k in range(3):
        assert len(set(res.labels[k * 30:(k + 1) * 30])) == 1


def test_clustering_is_deterministic_and_handles_small_sets():
    t = random_poses(150, seed=5)
    a = cluster_goals(t, 15, 0.05, seed=2)
    b = cluster_goals(t, 15, 0.05, seed=2)
    np.testing.assert_array_equal(a.medoid_indices, b.medoid_indices)
    assert len(a.medoid_indices) == 15 and a.loss > 0
    small = cluster_goals(t[:4], 15, 0.05)
    np.testing.assert_array_equal(small.medoid_indices, np.arange(4))
    with pytest.raises(ValueError, match="goals"):
        cluster_goals(np.zeros((0, 4, 4)), 3, 0.05)
