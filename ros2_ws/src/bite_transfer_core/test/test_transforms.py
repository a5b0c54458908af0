"""transforms.py: conversions round-trip, validation names the field."""

import math

import numpy as np
import pytest
from bite_transfer_core.metric import pose_distance
from bite_transfer_core.transforms import (
    Pose,
    axis_angle_to_matrix,
    interpolate_pose,
    interpolate_poses,
    invert_transform,
    make_transform,
    matrix_to_quat,
    quat_slerp,
    quat_to_matrix,
    rotation_angle,
    transform_points,
    validate_quaternion,
)


def test_quaternion_matrix_roundtrip_batch():
    rng = np.random.default_rng(1)
    q = rng.normal(size=(500, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    r = quat_to_matrix(q)
    np.testing.assert_allclose(r @ np.swapaxes(r, 1, 2), np.broadcast_to(np.eye(3), r.shape), atol=1e-12)
    q2 = matrix_to_quat(r)
    # same rotation (q and -q are equal rotations)
    np.testing.assert_allclose(np.abs(np.sum(q * q2, axis=1)), 1.0, atol=1e-9)


def test_axis_angle_and_rotation_angle():
    r = axis_angle_to_matrix(np.array([0.0, 0.0, 1.0]), math.pi / 2)
    np.testing.assert_allclose(r @ [1.0, 0, 0], [0, 1.0, 0], atol=1e-12)
    assert rotation_angle(np.eye(3), r) == pytest.approx(math.pi / 2)


def test_invert_and_transform_points():
    t = make_transform(axis_angle_to_matrix(np.array([1.0, 2.0, 3.0]), 0.7), np.array([0.1, -0.2, 0.3]))
    np.testing.assert_allclose(t @ invert_transform(t), np.eye(4), atol=1e-12)
    p = np.array([[0.01, 0.02, 0.03]])
    np.testing.assert_allclose(transform_points(invert_transform(t), transform_points(t, p)), p, atol=1e-12)


def test_slerp_midpoint():
    q0 = np.array([0.0, 0.0, 0.0, 1.0])
    q1 = matrix_to_quat(axis_angle_to_matrix(np.array([0.0, 0.0, 1.0]), 1.0))
    mid = quat_slerp(q0, q1, 0.5)
    assert rotation_angle(quat_to_matrix(q0), quat_to_matrix(mid)) == pytest.approx(0.5)


def _random_poses(rng, n):
    return make_transform(axis_angle_to_matrix(rng.normal(size=(n, 3)), rng.uniform(0.0, math.pi, n)),
                          rng.normal(size=(n, 3)) * 0.1)


def test_the_single_pair_fast_paths_agree_with_the_batch_forms():
    # the planner's hot paths (one pose pair in plain floats) against the vectorised forms
    rng = np.random.default_rng(3)
    a, b = _random_poses(rng, 200), _random_poses(rng, 200)
    a[:5, :3, :3] = b[:5, :3, :3]  # same rotation: slerp's small-angle branch
    batch = pose_distance(a, b, 0.05)
    single = np.array([pose_distance(x, y, 0.05) for x, y in zip(a, b)])
    np.testing.assert_allclose(single, batch, atol=1e-12)
    qa, qb = matrix_to_quat(a[:, :3, :3]), matrix_to_quat(b[:, :3, :3])
    s = rng.uniform(size=200)
    np.testing.assert_allclose(np.array([quat_slerp(x, y, f) for x, y, f in zip(qa, qb, s)]),
                               quat_slerp(qa, qb, s), atol=1e-12)
    for x, y in zip(a[:20], b[:20]):
        f = np.linspace(0.0, 1.0, 7)
        got = interpolate_poses(x, y, f)
        want = quat_slerp(np.broadcast_to(matrix_to_quat(x[:3, :3]), (7, 4)),
                          np.broadcast_to(matrix_to_quat(y[:3, :3]), (7, 4)), f)
        np.testing.assert_allclose(got[:, :3, :3], quat_to_matrix(want), atol=1e-12)
        np.testing.assert_allclose(got[:, :3, 3], x[:3, 3] + f[:, None] * (y[:3, 3] - x[:3, 3]), atol=1e-15)
        np.testing.assert_allclose(got[[0, -1]], [x, y], atol=1e-12)
        np.testing.assert_allclose(got[:, 3], np.broadcast_to([0.0, 0.0, 0.0, 1.0], (7, 4)))
        for k, fk in enumerate(f):
            np.testing.assert_allclose(interpolate_pose(x, y, float(fk)), got[k], atol=1e-12)


def test_bad_quaternions_and_poses_name_the_field():
    with pytest.raises(ValueError, match="quaternion.*NaN"):
        validate_quaternion([0.0, math.nan, 0.0, 1.0])
    with pytest.raises(ValueError, match="not a unit quaternion"):
        validate_quaternion([0.0, 0.0, 0.0, 2.0])
    with pytest.raises(ValueError, match="pose_on_fork.quaternion"):
        Pose.from_dict({"position": [0, 0, 0], "quaternion": [0, 0, 0, 3]}, "pose_on_fork")
    with pytest.raises(ValueError, match="goal: missing key 'position'"):
        Pose.from_dict({"quaternion": [0, 0, 0, 1]}, "goal")
    p = Pose.from_dict({"position": [0.1, 0, 0], "quaternion": [0, 0, 0, 1]})
    assert Pose.from_dict(p.to_dict()).to_dict() == p.to_dict()
