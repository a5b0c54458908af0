"""transforms.py: conversions round-trip, validation names the field."""

import math

import numpy as np
import pytest
from bite_transfer_core.transforms import (
    Pose,
    axis_angle_to_matrix,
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
