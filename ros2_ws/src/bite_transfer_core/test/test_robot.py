"""PandaFork FK/IK and the fork / hand geometry (geometry/robot.py, geometry/fork.py)."""

import numpy as np
import pybullet as p
import pytest
from bite_transfer_core.frames import DEFAULT_T_BASE_MOUTH
from bite_transfer_core.geometry.fork import (
    FORK_TIP_OFFSET,
    T_HAND_FORKTIP,
    TINE_LENGTH,
    fork_mesh,
    hand_mesh_in_forktip,
)
from bite_transfer_core.geometry.robot import (
    LINK_NAMES,
    IKResult,
    PandaFork,
)
from bite_transfer_core.transforms import axis_angle_to_matrix, rotation_angle


@pytest.fixture(scope="module")
def robot():
    with PandaFork() as r:
        yield r


def mouth_goal(tilt_deg=0.0, yaw_deg=0.0, roll_deg=0.0, depth=0.01):
    """T_base_forktip with the fork pointing into the mouth (fork +z = -z_mouth = base +x),
    tilted about base -y (positive: pointing up), yawed about base z, rolled about the fork
    axis; tips ``depth`` in front of the mouth centre."""
    r0 = np.column_stack([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])
    r = (axis_angle_to_matrix(np.array([0.0, 0.0, 1.0]), np.radians(yaw_deg))
         @ axis_angle_to_matrix(np.array([0.0, -1.0, 0.0]), np.radians(tilt_deg))
         @ r0 @ axis_angle_to_matrix(np.array([0.0, 0.0, 1.0]), np.radians(roll_deg)))
    t = np.eye(4)
    t[:3, :3] = r
    t[:3, 3] = DEFAULT_T_BASE_MOUTH[:3, 3] - depth * r[:, 2]
    return t


def test_mouth_frame_is_right_handed_and_faces_robot():
    r = DEFAULT_T_BASE_MOUTH[:3, :3]
    np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-12)
    assert np.linalg.det(r) == pytest.approx(1.0)
    np.testing.assert_allclose(r[:, 1], [0, 0, 1])   # y_mouth up
    np.testing.assert_allclose(r[:, 2], [-1, 0, 0])  # z_mouth toward the robot
    np.testing.assert_allclose(np.cross(r[:, 1], r[:, 2]), r[:, 0])


def test_joint_names_limits_home(robot):
    assert robot.joint_names == tuple(f"panda_joint{i}" for i in range(1, 8))
    assert robot.lower.shape == robot.upper.shape == (7,)
    assert np.all(robot.lower < robot.upper)
    assert robot.lower[3] == pytest.approx(-3.1416) and robot.upper[5] == pytest.approx(3.8223)
    assert np.all(robot.home > robot.lower) and np.all(robot.home < robot.upper)
    t = robot.fk(robot.home)
    to_mouth = DEFAULT_T_BASE_MOUTH[:3, 3] - t[:3, 3]
    assert 0.1 < np.linalg.norm(to_mouth) < 0.3
    cos = t[:3, 2] @ to_mouth / np.linalg.norm(to_mouth)
    assert cos > np.cos(np.radians(15))  # the fork points at the mouth


def test_fk_consistency(robot):
    q = robot.home + np.array([0.2, -0.1, 0.3, 0.2, -0.4, 0.1, 0.5])
    links = robot.fk_links(q)
    assert set(links) == set(LINK_NAMES) == set(robot.link_meshes())
    np.testing.assert_allclose(links["panda_hand"] @ T_HAND_FORKTIP, robot.fk(q), atol=1e-6)
    np.testing.assert_allclose(links["panda_link0"], np.eye(4), atol=1e-12)
    np.testing.assert_allclose(links["panda_link1"][:3, 3], [0, 0, 0.333], atol=1e-6)
    # fast path = matrix path
    pos, quat = robot.fk_links_poses(q)
    arr = robot.fk_links_array(q)
    from bite_transfer_core.transforms import quat_to_matrix
    np.testing.assert_allclose(arr[:, :3, 3], pos, atol=1e-9)
    np.testing.assert_allclose(arr[:, :3, :3], quat_to_matrix(quat), atol=1e-6)
    # fingers at the grasp width, symmetric about the hand's y = 0 plane
    h_inv = np.linalg.inv(links["panda_hand"])
    left, right = h_inv @ links["panda_leftfinger"], h_inv @ links["panda_rightfinger"]
    assert left[1, 3] == pytest.approx(-right[1, 3], abs=1e-6) and left[1, 3] > 0
    np.testing.assert_allclose(right[:3, :3], np.diag([-1, -1, 1]), atol=1e-6)


def test_fk_ik_round_trip_random(robot):
    rng = np.random.default_rng(7)
    for _ in range(8):
        q = np.clip(robot.home + rng.normal(0, 0.3, 7), robot.lower, robot.upper)
        t = robot.fk(q)
        res = robot.ik(t)
        assert isinstance(res, IKResult)
        assert res.success, res
        pe, re = robot.pose_error(res.q, t)
        assert pe < 1e-3 and re < 1e-2
        assert res.pos_err == pytest.approx(pe, abs=1e-9) and res.rot_err == pytest.approx(re, abs=1e-6)
        assert np.all(res.q >= robot.lower) and np.all(res.q <= robot.upper)


@pytest.mark.parametrize("tilt,yaw,roll", [
    (0, 0, 0), (0, 30, 0), (0, -30, 90), (-30, 0, 0), (-40, 20, 180),
    (35, 0, 0), (40, 0, 90), (20, -20, 0), (0, 0, 180), (-20, 0, -90),
])
def test_mouth_goals_reachable(robot, tilt, yaw, roll):
    """Fork poses pointing into the mouth (within the 45 deg cone about base +x) are reachable."""
    t = mouth_goal(tilt, yaw, roll)
    assert t[:3, 2] @ np.array([1.0, 0, 0]) >= np.cos(np.radians(45)) - 1e-9
    res = robot.ik(t)
    assert res.success, res
    t_q = robot.fk(res.q)
    assert np.linalg.norm(t_q[:3, 3] - t[:3, 3]) < 1e-3
    assert rotation_angle(t_q[:3, :3], t[:3, :3]) < 1e-2


def test_pull_toward_moves_along_the_self_motion_and_keeps_the_fork(robot):
    # a mouth goal solved from a far seed, then pulled toward home: the fork stays, the joints come closer
    t = mouth_goal(20, -20, 90)
    res = robot.ik(t, robot._restart_bank[5])
    assert res.success, res
    pulled = robot.pull_toward(t, res, robot.home, iterations=30)
    before, after = np.abs(res.q - robot.home).sum(), np.abs(pulled.q - robot.home).sum()
    print(f"|q - home|_1: {before:.3f} -> {after:.3f} rad")
    assert pulled.success and after < before - 0.05
    pe, re = robot.pose_error(pulled.q, t)
    assert pe < 1e-3 and re < 1e-2
    assert np.all(pulled.q >= robot.lower) and np.all(pulled.q <= robot.upper)
    unreached = IKResult(res.q, False, 0.1, 0.1)
    assert robot.pull_toward(t, unreached, robot.home) is unreached


def test_unreachable_poses_fail(robot):
    far = mouth_goal()
    far[:3, 3] = (2.0, 0.0, 0.5)
    res = robot.ik(far)
    assert not res.success and res.pos_err > 0.5
    # inside the quick reach bound, so the full solver runs and must still refuse
    t = np.eye(4)
    t[:3, :3] = np.column_stack([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])
    t[:3, 3] = (1.1, 0.0, 0.333)
    res = robot.ik(t)
    assert not res.success and res.pos_err > 1e-3
    assert robot.pose_error(res.q, t)[0] == pytest.approx(res.pos_err, abs=1e-9)


def test_ik_rejects_bad_input(robot):
    with pytest.raises(ValueError):
        robot.ik(np.eye(3))
    with pytest.raises(ValueError):
        robot.fk(np.zeros(6))


def test_fork_mesh_in_forktip_frame():
    m = fork_mesh()
    assert m.is_watertight
    lo, hi = m.bounds
    assert hi[2] == pytest.approx(0.0, abs=1e-9)          # tine tips at the origin
    assert 0.15 <= -lo[2] <= 0.20                          # overall length
    assert m.volume > 0
    # the tips: 4 separate tines near z = 0
    tips = m.vertices[m.vertices[:, 2] > -1e-9]
    xs = np.unique(np.round(tips[:, 0], 4))
    gaps = np.diff(xs)
    assert np.sum(gaps > 0.003) == 3                       # 4 clusters of tip vertices
    # the tine region is narrow in y, the handle (z < -0.1) is the widest part
    handle = m.vertices[m.vertices[:, 2] < -0.1]
    assert np.ptp(handle[:, 0]) > np.ptp(tips[:, 0]) * 0.5
    assert np.all(m.vertices[:, 2] <= 1e-9)
    # the tines are ~3 cm long: the mesh is no wider than the tine row down to z = -TINE_LENGTH
    tine_zone = m.vertices[m.vertices[:, 2] > -TINE_LENGTH + 0.002]
    assert np.abs(tine_zone[:, 0]).max() <= np.abs(tips[:, 0]).max() + 1e-9
    assert np.ptp(tine_zone[:, 1]) < 0.003


def test_hand_mesh_behind_fork_and_holding_handle():
    hand = hand_mesh_in_forktip()
    fork = fork_mesh()
    lo, hi = hand.bounds
    assert hi[2] < -0.10                                    # well behind the tines
    # the hand mesh starts 26 mm behind the flange
    assert lo[2] == pytest.approx(-FORK_TIP_OFFSET - 0.026, abs=2e-3)
    # the fingers overlap the handle's z range and straddle it in y
    assert hi[2] > fork.bounds[0][2]
    near_handle = hand.vertices[(hand.vertices[:, 2] > -0.13) & (np.abs(hand.vertices[:, 0]) < 0.008)]
    assert len(near_handle) > 0
    assert np.all(np.abs(near_handle[:, 1]) >= fork.bounds[1][1] - 1e-3)
    visual = hand_mesh_in_forktip("visual")
    np.testing.assert_allclose(visual.bounds, hand.bounds, atol=3e-3)


def test_meshes_placed_by_fk(robot):
    q = robot.home
    t = robot.fk(q)
    fork_world = fork_mesh().apply_transform(t)
    tip_dir = fork_world.vertices @ t[:3, 2]
    assert tip_dir.max() == pytest.approx(t[:3, 3] @ t[:3, 2], abs=1e-9)
    # the hand mesh from link_meshes + fk_links equals hand_mesh_in_forktip placed at fk
    links = robot.fk_links(q)
    hand_a = robot.link_meshes()["panda_hand"].apply_transform(links["panda_hand"])
    hand_b = hand_mesh_in_forktip().apply_transform(t)
    assert np.all(hand_b.bounds[0] <= hand_a.bounds[0] + 1e-6)
    assert np.all(hand_b.bounds[1] >= hand_a.bounds[1] - 1e-6)


def test_close_disconnects():
    r = PandaFork()
    cid = r.client
    assert p.getConnectionInfo(physicsClientId=cid)["isConnected"] == 1
    r.close()
    assert p.getConnectionInfo(physicsClientId=cid)["isConnected"] == 0
    r.close()  # idempotent


def test_jacobian_matches_finite_differences_of_fk(robot):
    rng = np.random.default_rng(3)
    for q in [robot.home, *rng.uniform(robot.lower * 0.8, robot.upper * 0.8, (3, 7))]:
        jac = robot.jacobian(q)
        num = np.empty((6, 7))
        for j in range(7):
            dq = np.zeros(7)
            dq[j] = 1e-4  # pybullet's FK is about float32-precise: a smaller step is noise
            tp, tm = robot.fk(q + dq), robot.fk(q - dq)
            num[:3, j] = (tp[:3, 3] - tm[:3, 3]) / 2e-4
            d = tp[:3, :3] @ tm[:3, :3].T  # a small rotation: its axis-angle vector from the skew part
            num[3:, j] = np.array([d[2, 1] - d[1, 2], d[0, 2] - d[2, 0], d[1, 0] - d[0, 1]]) / 2 / 2e-4
        assert np.max(np.abs(jac - num)) < 2e-3
