"""The mouth pose's constant-velocity filter (bite_transfer_perception.mouth_filter): plain pytest, no rclpy."""

from __future__ import annotations

import math

import numpy as np
import pytest
from bite_transfer_core.frames import DEFAULT_T_BASE_MOUTH
from bite_transfer_core.transforms import axis_angle_to_matrix, rotation_angle
from bite_transfer_perception.mouth_filter import ConstantVelocityFilter

RATE = 10.0  # [Hz] the tracker's camera rate in these tests
DT = 1.0 / RATE


def _pose(p, yaw: float = 0.0) -> np.ndarray:
    """DEFAULT_T_BASE_MOUTH moved to p (3,) [m] in base and turned by yaw [rad] about base z."""
    t = DEFAULT_T_BASE_MOUTH.copy()
    t[:3, :3] = axis_angle_to_matrix(np.array([0.0, 0.0, 1.0]), yaw) @ t[:3, :3]
    t[:3, 3] = p
    return t


V = np.array([0.0, 0.05, -0.02])   # [m/s] the head's constant velocity
W = math.radians(10.0)             # [rad/s] its constant yaw rate


def _truth(t: float) -> np.ndarray:
    return _pose(DEFAULT_T_BASE_MOUTH[:3, 3] + V * t, W * t)


def test_constant_velocity_is_tracked_without_lag():
    f = ConstantVelocityFilter()
    errs, angs = [], []
    for k in range(40):
        t = k * DT
        out = f.update(t, _truth(t))
        errs.append(np.linalg.norm(out[:3, 3] - _truth(t)[:3, 3]))
        angs.append(rotation_angle(out[:3, :3], _truth(t)[:3, :3]))
    assert f.last_event == "update"
    # from the second measurement on, the velocity is known: no lag (a lagging smoother would sit
    # alpha-dependent v dt / alpha = 5 mm behind)
    assert max(errs[2:]) < 1e-6
    assert max(angs[2:]) < 1e-6
    v, w = f.velocity
    np.testing.assert_allclose(v, V, atol=1e-6)
    np.testing.assert_allclose(w, [0.0, 0.0, W], atol=1e-6)


def test_noise_is_reduced():
    rng = np.random.default_rng(1)
    sigma = 2e-3  # [m] landmark noise, ~3 px at 0.6 m
    sigma_ang = math.radians(2.0)
    f = ConstantVelocityFilter()
    raw, smooth, raw_a, smooth_a = [], [], [], []
    for k in range(400):
        t = k * DT
        truth = _truth(t)
        meas = truth.copy()
        meas[:3, 3] += rng.normal(0.0, sigma, 3)
        axis = rng.normal(size=3)
        meas[:3, :3] = axis_angle_to_matrix(axis, rng.normal(0.0, sigma_ang)) @ truth[:3, :3]
        out = f.update(t, meas)
        if k >= 20:  # past the start-up
            raw.append(meas[:3, 3] - truth[:3, 3])
            smooth.append(out[:3, 3] - truth[:3, 3])
            raw_a.append(rotation_angle(meas[:3, :3], truth[:3, :3]))
            smooth_a.append(rotation_angle(out[:3, :3], truth[:3, :3]))
    assert f.resets == 0
    ratio = np.std(smooth) / np.std(raw)
    # alpha-beta theory for (0.5, 0.15): sqrt(0.575 / 1.425) = 0.64
    assert 0.5 < ratio < 0.75, f"position noise ratio {ratio:.2f}"
    ratio_a = np.sqrt(np.mean(np.square(smooth_a))) / np.sqrt(np.mean(np.square(raw_a)))
    assert ratio_a < 0.8, f"orientation noise ratio {ratio_a:.2f}"
    assert np.abs(np.mean(smooth, axis=0)).max() < 0.5e-3  # no bias: no lag at constant velocity


def test_one_dropped_frame_is_bridged():
    f = ConstantVelocityFilter()
    for k in range(10):
        f.update(k * DT, _truth(k * DT))
    t_missing = 10 * DT
    pred = f.predict(t_missing)
    assert pred is not None
    err = np.linalg.norm(pred[:3, 3] - _truth(t_missing)[:3, 3])
    assert err < 1e-3, f"prediction {err * 1e3:.2f} mm off"  # 5 cm/s: the frame moved 5 mm
    assert rotation_angle(pred[:3, :3], _truth(t_missing)[:3, :3]) < math.radians(0.1)
    # and the next real frame continues smoothly
    out = f.update(11 * DT, _truth(11 * DT))
    assert f.last_event == "update"
    assert np.linalg.norm(out[:3, 3] - _truth(11 * DT)[:3, 3]) < 1e-3


def test_noisy_dropped_frame_is_bridged_within_a_millimetre():
    rng = np.random.default_rng(2)
    f = ConstantVelocityFilter()
    errs = []
    for trial in range(20):
        f.reset()
        base = trial * 10.0
        for k in range(15):
            t = base + k * DT
            meas = _truth(t)
            meas[:3, 3] += rng.normal(0.0, 0.5e-3, 3)   # 0.5 mm: the rendered-face tracker's noise
            f.update(t, meas)
        t_missing = base + 15 * DT
        errs.append(np.linalg.norm(f.predict(t_missing)[:3, 3] - _truth(t_missing)[:3, 3]))
    assert np.median(errs) < 1e-3, f"median bridge error {np.median(errs) * 1e3:.2f} mm"


def test_a_jump_resets():
    f = ConstantVelocityFilter()
    for k in range(10):
        f.update(k * DT, _truth(k * DT))
    far = _truth(10 * DT)
    far[:3, 3] += (0.0, 0.10, 0.0)  # 10 cm: another face
    out = f.update(10 * DT, far)
    assert f.last_event.startswith("reset: jump of 100 mm")
    assert f.resets == 1
    np.testing.assert_allclose(out, far)
    np.testing.assert_allclose(f.velocity[0], 0.0)
    # a turn beyond jump_angle resets too
    turned = _pose(far[:3, 3], W * 11 * DT + math.radians(45.0))
    f.update(11 * DT, turned)
    assert f.last_event.startswith("reset: jump") and f.resets == 2


def test_a_long_gap_resets_and_prediction_expires():
    f = ConstantVelocityFilter(max_gap=0.5, max_age=0.25)
    assert f.predict(0.0) is None  # nothing yet
    for k in range(5):
        f.update(k * DT, _truth(k * DT))
    t_last = 4 * DT
    assert f.predict(t_last + 0.2) is not None
    assert f.predict(t_last + 0.26) is None  # older than max_age
    f.update(t_last + 0.6, _truth(t_last + 0.6))
    assert f.last_event.startswith("reset: 0.600 s since the last measurement")
    np.testing.assert_allclose(f.velocity[0], 0.0)


def test_out_of_order_and_repeated_stamps_are_ignored():
    f = ConstantVelocityFilter()
    for k in range(5):
        f.update(k * DT, _truth(k * DT))
    before = f.pose
    out = f.update(4 * DT, _pose((1.0, 1.0, 1.0)))
    assert f.last_event.startswith("ignored: repeated stamp")
    np.testing.assert_allclose(out, before)
    out = f.update(2 * DT, _pose((1.0, 1.0, 1.0)))
    assert f.last_event.startswith("ignored: stamp 0.200000 s is not after the last one (0.400000 s)")
    np.testing.assert_allclose(out, before)
    assert f.stamp == pytest.approx(4 * DT)


def test_bad_input_is_rejected():
    with pytest.raises(ValueError, match="alpha"):
        ConstantVelocityFilter(alpha=0.0)
    with pytest.raises(ValueError, match="beta"):
        ConstantVelocityFilter(alpha=1.0, beta=2.5)
    with pytest.raises(ValueError, match="max_age"):
        ConstantVelocityFilter(max_age=-1.0)
    with pytest.raises(ValueError, match="max_gap"):
        ConstantVelocityFilter(max_gap=float("nan"))
    f = ConstantVelocityFilter()
    with pytest.raises(ValueError, match="T"):
        f.update(0.0, np.eye(3))
    with pytest.raises(ValueError, match="orthonormal"):
        f.update(0.0, np.diag([1.0, 1.0, -1.0, 1.0]))
    with pytest.raises(ValueError, match="t"):
        f.update(float("nan"), np.eye(4))
    assert not f.initialized
