"""The calibration motion (calibration_sequence.py) run in-process against the fake hardware's
world (sim/world.py: the Panda, the fork with the default carrot, the F/T sensor with its bias and
noise): it converges, recovers the payload and the biases, returns to the start, and ends with a
zero twist however it ends.  Also the tip wrench of the compensated stream (tip_wrench.py) and the
node's parameter schema (ft_compensator_params.py) and its YAML."""

import math
import os

import numpy as np
import pytest
from bite_transfer_control import fake_hardware_params as fhp
from bite_transfer_control import ft_compensator_params as fp
from bite_transfer_control.calibration_sequence import (
    CalibrationSequence,
    Phase,
    SequenceConfig,
    Status,
    mean_rotation,
    plan,
    rotation_vector,
)
from bite_transfer_control.fake_arm import FakeArm, FakeArmParams
from bite_transfer_control.ft_compensation import FTCalibration
from bite_transfer_control.sim.world import SimWorld
from bite_transfer_control.tip_wrench import PoseHistory, tip_wrench
from bite_transfer_core.geometry.foods import make_food
from bite_transfer_core.parameters import check, defaults
from bite_transfer_core.transforms import axis_angle_to_matrix, rotation_angle

CONFIG = os.path.join(os.path.dirname(os.path.dirname(__file__)), "config", "ft_compensator.yaml")
DT = 0.001          # [s] physics step (the fake hardware's 1 kHz)
SAMPLE_EVERY = 2    # F/T at 500 Hz
POSE_EVERY = 10     # /ee_pose at 100 Hz
TICK_EVERY = 5      # the node's command timer at 200 Hz


@pytest.fixture(scope="module")
def world():
    v = defaults(fhp.SCHEMA)
    cfg = fhp.build(v, use_sim_time=False)
    t_fork_food = fhp.pose_matrix(v["food_position_on_fork"], v["food_orientation_on_fork"])
    w = SimWorld(cfg.world, make_food("carrot"), t_fork_food, cfg.person, q0=cfg.home, seed=3)
    yield w
    w.close()


def run(w, seq, t0=0.0, seconds=60.0, on_step=None):
    """Drive the world with the sequence's twists until it ends: (sim time, twists (K, 6))."""
    t, k, twist, twists = t0, 0, np.zeros(6), []
    while seq.outcome is None and t < t0 + seconds:
        t += DT
        k += 1
        out = w.step(twist, DT, t)
        if k % SAMPLE_EVERY == 0:
            seq.add_sample(t, out.force, out.torque)
        if k % POSE_EVERY == 0:
            seq.update_pose(t, w.T_base_fork.copy())
        if k % TICK_EVERY == 0:
            twist = seq.tick(t).twist
            twists.append(twist)
        if on_step is not None:
            on_step(t, seq)
    twists.append(seq.tick(t).twist)
    return t, np.array(twists)


# ----------------------------------------------------------------------------- the full run
@pytest.mark.parametrize("known_lever", [False, True])
def test_the_sequence_recovers_the_payload_of_the_fake_hardware(world, known_lever):
    world.reset()
    arm = world.arm
    mass, com = arm.payload_mass, arm.payload_com.copy()
    start = world.T_base_fork.copy()
    cfg = SequenceConfig(com=tuple(com) if known_lever else None)
    seq = CalibrationSequence(cfg, start, 0.0)
    assert seq.outcome is None and seq.phase is Phase.MOVING
    t, twists = run(world, seq)
    out = seq.outcome
    assert out.status is Status.SUCCEEDED, out.message
    cal = out.calibration
    assert cal.n_poses == 8 and out.forces.shape == (8, 3) and out.rotations.shape == (8, 3, 3)
    assert cal.mass == pytest.approx(mass, rel=0.01)                       # 0.65 g of 64.9 g
    np.testing.assert_allclose(cal.force_bias, arm.params.force_bias, atol=0.005)
    np.testing.assert_allclose(cal.torque_bias, arm.params.torque_bias, atol=2e-4)
    assert np.linalg.norm(cal.com - com) < (1e-9 if known_lever else 0.002)
    assert cal.residual_force < 0.005 and cal.residual_torque < 1e-4   # averaged noise: 0.02 N / sqrt(200)
    # the orientations visited: tilt from the start, and the fork back where it began
    assert np.allclose(rotation_angle(start[:3, :3], out.rotations), [0.0] + [0.6] * 7, atol=0.015)
    assert rotation_angle(world.T_base_fork[:3, :3], start[:3, :3]) < cfg.angle_tolerance
    assert np.linalg.norm(world.T_base_fork[:3, 3] - start[:3, 3]) < 0.005  # rotated about the tips
    # bounded rates, the last twist zero, done in reasonable time
    assert np.linalg.norm(twists[:, 3:], axis=1).max() <= cfg.max_angular_speed + 1e-9
    assert np.linalg.norm(twists[:, :3], axis=1).max() <= cfg.max_linear_speed + 1e-9
    assert not np.any(twists[-1]) and out.duration == pytest.approx(t) and t < 30.0
    step = seq.tick(t + 1.0)
    assert step.phase is Phase.DONE and not np.any(step.twist) and step.pose_index == 8


def test_the_compensated_wrench_is_the_external_one_at_the_tips(world):
    """Calibrated from the run, a new orientation and a push on the tips: tip_wrench gives the push."""
    world.reset()
    seq = CalibrationSequence(SequenceConfig(num_poses=6, tilt=0.5), world.T_base_fork.copy(), 0.0)
    run(world, seq)
    cal = seq.outcome.calibration
    arm = FakeArm(world.robot, q0=world.arm.q + 0.2, params=world.arm.params)
    arm.set_payload(world.arm.payload_mass, world.arm.payload_com)
    r = arm.fork_pose()[:3, :3]
    push, twist_about_tips = np.array([0.3, -0.5, 1.2]), np.array([0.01, 0.0, -0.02])
    f, t = arm.ft_true(push, external_torque=twist_about_tips)
    f_tip, t_tip = tip_wrench(cal, f, t, r, arm.params.sensor_offset)
    np.testing.assert_allclose(f_tip, push, atol=0.01)
    np.testing.assert_allclose(t_tip, twist_about_tips, atol=0.002)
    # at rest nothing, and the same as FTCalibration.compensate rotated to base (with the lever)
    f0, t0 = arm.ft_true()
    f_rest, t_rest = tip_wrench(cal, f0, t0, r, 0.16)
    assert np.linalg.norm(f_rest) < 0.01 and np.linalg.norm(t_rest) < 5e-4
    fc, tc = cal.compensate(f, t, r)
    np.testing.assert_allclose(f_tip, r @ fc, atol=1e-12)
    np.testing.assert_allclose(t_tip, r @ (tc - np.cross([0.0, 0.0, 0.16], fc)), atol=1e-12)


def test_the_exact_model_gives_the_exact_tip_wrench(world):
    arm = FakeArm(world.robot, params=FakeArmParams(force_noise=0.0, torque_noise=0.0))
    p = arm.params
    cal = FTCalibration(arm.payload_mass, arm.payload_com, np.array(p.force_bias), np.array(p.torque_bias),
                        0.0, 0.0, 8)
    for dq in (0.0, 0.3, -0.4):
        q = arm.q + dq
        push = np.array([dq, 1.0, -0.5])
        f, t = arm.ft_true(push, q=q)
        f_tip, t_tip = tip_wrench(cal, f, t, arm.fork_pose(q)[:3, :3], p.sensor_offset)
        np.testing.assert_allclose(f_tip, push, atol=1e-12)
        np.testing.assert_allclose(t_tip, 0.0, atol=1e-12)


# ----------------------------------------------------------------------------- refusals, aborts
@pytest.mark.parametrize("n, tilt, words", [
    (3, 0.6, "num_poses: 3 is too few"),
    (5, 0.6, "at least 6"),
    (65, 0.6, "too many"),
    (8, 0.1, "degenerate pose set"),
    (8, 0.0, "tilt"),
    (8, math.nan, "tilt"),
])
def test_a_bad_pose_set_is_refused_before_moving(world, n, tilt, words):
    world.reset()
    seq = CalibrationSequence(SequenceConfig(num_poses=n, tilt=tilt), world.T_base_fork.copy(), 5.0)
    assert seq.outcome is not None and seq.outcome.status is Status.INVALID
    assert words in seq.outcome.message
    step = seq.tick(5.1)
    assert not np.any(step.twist) and step.pose_index == 0


def test_the_targets_are_the_start_composed_with_the_calibration_orientations(world):
    start = world.T_base_fork[:3, :3]
    targets, reason = plan(start, 8, 0.6)
    assert reason == "" and targets.shape == (8, 3, 3)
    np.testing.assert_allclose(targets[0], start, atol=1e-12)
    np.testing.assert_allclose(rotation_angle(start, targets[1:]), 0.6, atol=1e-9)
    # about axes in the fork's own x-y plane: the fork's z axis tilts by exactly the tilt
    np.testing.assert_allclose(np.arccos(np.clip(targets[1:, :, 2] @ start[:, 2], -1, 1)), 0.6, atol=1e-9)
    assert plan(np.eye(3), 8, 0.3)[0] is not None  # the fork pointing straight up: still 3D


def test_cancel_stops_at_once(world):
    world.reset()
    seq = CalibrationSequence(SequenceConfig(), world.T_base_fork.copy(), 0.0)

    def cancel_mid_move(t, s):
        if s.outcome is None and t >= 3.0:
            s.cancel(t)

    t, twists = run(world, seq, on_step=cancel_mid_move)
    assert seq.outcome.status is Status.CANCELED and "canceled after" in seq.outcome.message
    assert t == pytest.approx(3.0, abs=2 * DT) and not np.any(twists[-1])
    assert np.linalg.norm(twists[-2]) > 0  # it was moving the tick before


def test_a_nan_reading_aborts_with_a_zero_twist(world):
    world.reset()
    seq = CalibrationSequence(SequenceConfig(), world.T_base_fork.copy(), 0.0)

    def nan_at_2s(t, s):
        if abs(t - 2.0) < DT / 2:
            s.add_sample(t, [math.nan, 0.0, 0.0], [0.0, 0.0, 0.0])

    t, twists = run(world, seq, on_step=nan_at_2s)
    assert seq.outcome.status is Status.ABORTED and "NaN" in seq.outcome.message
    assert t == pytest.approx(2.0, abs=2 * DT) and not np.any(twists[-1])


def test_an_arm_that_does_not_move_times_out(world):
    """The poses come but the arm ignores the commands: the pose timeout ends it."""
    world.reset()
    start = world.T_base_fork.copy()
    seq = CalibrationSequence(SequenceConfig(pose_timeout=1.5), start, 0.0)
    t = 0.0
    while seq.outcome is None and t < 10.0:
        t += 0.01
        seq.update_pose(t, start)
        seq.add_sample(t, [0.0, 0.0, 0.6], [0.0, 0.0, 0.0])
        step = seq.tick(t)
    assert seq.outcome.status is Status.ABORTED
    assert "pose 2 of 8 not reached within 1.5 s" in seq.outcome.message  # the first is the start itself
    assert t == pytest.approx(1.5 + 0.6, abs=0.05)  # pose 1: settle 0.2 + averaging 0.4; pose 2: 1.5 s
    assert not np.any(step.twist)


def test_no_samples_in_the_window_aborts(world):
    start = world.T_base_fork.copy()
    seq = CalibrationSequence(SequenceConfig(), start, 0.0)
    t = 0.0
    while seq.outcome is None and t < 5.0:
        t += 0.01
        seq.update_pose(t, start)
        seq.tick(t)
    assert seq.outcome.status is Status.ABORTED and "0 raw F/T samples" in seq.outcome.message
    assert t == pytest.approx(0.2 + 0.4 + 0.2, abs=0.05)  # settle, window, grace


def test_without_fresh_poses_the_twist_is_zero():
    seq = CalibrationSequence(SequenceConfig(), np.eye(4), 0.0)
    away = np.eye(4)
    away[:3, :3] = axis_angle_to_matrix([1.0, 0.0, 0.0], 0.3)  # the fork turned away from the first target
    seq.update_pose(0.01, away)
    assert np.linalg.norm(seq.tick(0.05).twist[3:]) == pytest.approx(0.5)  # back at max_angular_speed
    assert not np.any(seq.tick(0.2).twist)  # the only pose is 0.19 s old
    seq.update_pose(0.2, away)
    assert np.any(seq.tick(0.21).twist)


# ----------------------------------------------------------------------------- helpers
def test_rotation_vector_is_the_log_map():
    rng = np.random.default_rng(1)
    for angle in (0.0, 1e-9, 0.3, 2.0, math.pi - 1e-6, math.pi):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        r = axis_angle_to_matrix(axis, angle)
        v = rotation_vector(r)
        assert np.linalg.norm(v) == pytest.approx(angle, abs=1e-6)
        if angle > 1e-6:
            np.testing.assert_allclose(axis_angle_to_matrix(v, np.linalg.norm(v)), r, atol=1e-6)
    rs = np.array([axis_angle_to_matrix([0.0, 0.0, 1.0], a) for a in (0.09, 0.1, 0.11)])
    assert rotation_angle(mean_rotation(rs), rs[1]) < 1e-4


def test_the_pose_history_gives_the_nearest_pose_within_the_tolerance():
    h = PoseHistory(horizon=0.5)
    for k in range(100):  # 1 s at 100 Hz; the last 0.5 s kept
        h.add(k * 0.01, np.eye(3) * (k + 1))
    assert h.nearest(0.903, 0.03)[0, 0] == 91
    assert h.nearest(0.906, 0.03)[0, 0] == 92
    assert h.nearest(1.01, 0.03)[0, 0] == 100
    assert h.nearest(1.05, 0.03) is None and h.nearest(0.2, 0.03) is None  # too new, too old
    h.add(0.985, np.eye(3) * -1)  # out of order
    assert h.nearest(0.986, 0.002)[0, 0] == -1
    h.add(1.0, np.full((3, 3), math.nan))  # not kept
    assert len(h) <= 70 and h.latest_stamp() == pytest.approx(0.99)


# ----------------------------------------------------------------------------- the schema
def test_the_config_file_is_the_schema():
    with open(CONFIG) as f:
        text = f.read()
    assert text == fp.config_yaml(), ("config/ft_compensator.yaml is stale: regenerate with "
                                      "python -m bite_transfer_control.nodes.ft_compensator --print-config")


def test_the_defaults_build_the_configuration(tmp_path, monkeypatch):
    monkeypatch.setenv("HOME", str(tmp_path))
    cfg = fp.build(defaults(fp.SCHEMA))
    assert cfg.calibration_file == str(tmp_path / ".ros" / "bite_transfer" / "ft_calibration.json")
    assert cfg.sensor_offset == 0.16 and cfg.command_rate >= 100.0
    assert cfg.sequence == SequenceConfig()  # the schema's defaults are the library's
    v = defaults(fp.SCHEMA)
    v["estimate_com"] = False
    assert fp.sequence_config(v, num_poses=12) == SequenceConfig(num_poses=12, com=(0.0, 0.003, 0.089))


@pytest.mark.parametrize("name, value, words", [
    ("num_poses", 5, "num_poses"),
    ("tilt", 0.0, "tilt"),
    ("max_angular_speed", 3.0, "max_angular_speed"),
    ("averaging_window", 0.0, "averaging_window"),
    ("known_com", [0.0, 0.0], "known_com"),
    ("known_com", [0.0, 0.0, 0.9], "known_com"),
    ("pose_lookup_tolerance", math.nan, "finite"),
])
def test_bad_values_are_refused_with_their_name(name, value, words):
    reason = check(fp.SCHEMA, name, value)
    assert reason is not None and words in reason


def test_constraints_between_parameters():
    v = defaults(fp.SCHEMA)
    v["pose_lookup_tolerance"] = 1.0
    with pytest.raises(ValueError, match="pose_history"):
        fp.build(v)
    v = defaults(fp.SCHEMA)
    v["calibration_file"] = " "
    with pytest.raises(ValueError, match="calibration_file"):
        fp.build(v)
