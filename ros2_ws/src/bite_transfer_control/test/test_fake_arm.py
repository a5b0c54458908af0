"""fake_arm.FakeArm.step: a joint at its limit is locked and the twist solved with the others."""

import numpy as np
import pytest
from bite_transfer_control.fake_arm import FakeArm
from bite_transfer_core.geometry.robot import PandaFork
from bite_transfer_core.transforms import rotation_angle

DT = 0.001


@pytest.fixture(scope="module")
def robot():
    with PandaFork() as r:
        yield r


def _follow(arm, twist, seconds):
    """(translation (3,) [m], rotation angle [rad]) of the fork_tip after following ``twist``."""
    start = arm.robot.fk(arm.q).copy()
    for _ in range(int(seconds / DT)):
        arm.step(twist, DT)
    end = arm.robot.fk(arm.q)
    return end[:3, 3] - start[:3, 3], float(rotation_angle(start[:3, :3], end[:3, :3]))


def _joint_driven_to_its_limit(robot, twist):
    """(joint index, q0 with that joint 1 mrad from the limit the twist drives it to)."""
    jac = robot.jacobian(robot.home)
    qd = jac.T @ np.linalg.solve(jac @ jac.T + 0.02 ** 2 * np.eye(6), twist)
    k = int(np.argmax(np.abs(qd)))
    q0 = np.array(robot.home, dtype=float)
    q0[k] = (robot.upper[k] if qd[k] > 0 else robot.lower[k]) - np.sign(qd[k]) * 1e-3
    return k, q0


@pytest.mark.parametrize("twist", [[0.02, 0.0, 0.0, 0.0, 0.0, 0.0], [0.0, 0.0, -0.02, 0.0, 0.0, 0.0],
                                   [0.0, 0.0, 0.0, 0.0, 0.0, 0.2]])
def test_a_joint_at_its_limit_is_locked_and_the_others_follow_the_twist(robot, twist):
    twist = np.array(twist)
    k, q0 = _joint_driven_to_its_limit(robot, twist)
    arm = FakeArm(robot, q0=q0)
    moved, turned = _follow(arm, twist, 0.5)
    want = twist[:3] * 0.5
    assert np.linalg.norm(moved - want) < 0.2 * max(np.linalg.norm(want), 0.01), (moved, want)  # 1 cm as commanded
    assert turned == pytest.approx(np.linalg.norm(twist[3:]) * 0.5, abs=0.02)   # 0.1 rad
    assert np.all(arm.q >= robot.lower - 1e-12) and np.all(arm.q <= robot.upper + 1e-12)


def test_the_self_motion_returns_to_home_while_the_fork_moves(robot):
    # a configuration moved along the self-motion away from home (the fork where home puts it): with
    # posture_gain the joints come back toward home while the fork goes 2 cm out and back, and the fork ends
    # where it started; without, the joints end where they were; a zero twist stands every joint still
    from bite_transfer_control.fake_arm import FakeArmParams

    q = robot.home.copy()
    for _ in range(40):  # 0.4 rad along the null space, re-projected as the Jacobian changes
        jq = robot.jacobian(q)
        n = (np.eye(7) - np.linalg.pinv(jq) @ jq) @ np.ones(7)
        q = q + 0.01 * n / np.linalg.norm(n)
    moved = float(np.abs(q - robot.home).sum())
    out = np.array([0.02, 0.0, 0.0, 0.0, 0.0, 0.0])
    for gain, expect_back in ((0.5, True), (0.0, False)):
        arm = FakeArm(robot, q0=q, params=FakeArmParams(posture_gain=gain))
        fork0 = robot.fk(arm.q).copy()
        _follow(arm, out, 1.0)
        _follow(arm, -out, 1.0)
        left = float(np.abs(arm.q - robot.home).sum())
        drift = float(np.linalg.norm(robot.fk(arm.q)[:3, 3] - fork0[:3, 3]))
        print(f"gain {gain}: |q - home|_1 {moved:.3f} -> {left:.3f} rad, fork {drift * 1e3:.2f} mm from its start")
        assert drift < 1e-3
        assert (left < 0.6 * moved) if expect_back else (left == pytest.approx(moved, abs=0.02))
        still = arm.q.copy()
        for _ in range(100):
            arm.step(np.zeros(6), DT)
        np.testing.assert_array_equal(arm.q, still)
