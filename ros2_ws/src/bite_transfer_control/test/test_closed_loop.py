"""The control modules together on the fake arm (the planner's PyBullet Panda, no ROS):
F/T calibration against the simulated sensor, and a planned bite executed through the
follower, the admittance filter and the watchdog, with and without a mouth pushing back."""

from __future__ import annotations

import numpy as np
import pytest
from bite_transfer_control.admittance import AdmittanceFilter, AdmittanceParams
from bite_transfer_control.fake_arm import FakeArm, FakeArmParams, MouthWall
from bite_transfer_control.follower import FollowerParams, TrajectoryFollower
from bite_transfer_control.ft_compensation import calibrate
from bite_transfer_control.watchdog import Watchdog
from bite_transfer_core.geometry.robot import PandaFork
from bite_transfer_planner.pipeline import BitePlanner
from bite_transfer_planner.scene import Scene

DT = 0.01  # [s] control tick


@pytest.fixture(scope="module")
def robot():
    with PandaFork() as r:
        yield r


@pytest.fixture(scope="module")
def bite():
    scene = Scene.build("carrot", "vertical")
    with BitePlanner() as planner:
        result = planner.plan(scene, "ce", seed=0)
    assert result.plan is not None, result.message
    return scene, result.plan


def calibration_of(arm: FakeArm, n_poses: int = 12, samples: int = 20):
    rng = np.random.default_rng(1)
    forces, torques, rots = [], [], []
    for _ in range(n_poses):
        q = arm.robot.home + rng.uniform(-0.8, 0.8, 7) * np.array([0.2, 0.2, 0.2, 0.2, 1.0, 1.0, 1.0])
        q = np.clip(q, arm.robot.lower, arm.robot.upper)
        readings = [arm.ft_raw(q=q) for _ in range(samples)]
        forces.append(np.mean([f for f, _ in readings], axis=0))
        torques.append(np.mean([t for _, t in readings], axis=0))
        rots.append(arm.sensor_pose(q)[:3, :3])
    return calibrate(np.array(forces), np.array(torques), np.array(rots))


def test_calibration_recovers_the_simulated_payload(robot):
    arm = FakeArm(robot)
    cal = calibration_of(arm)
    p = arm.params
    assert abs(cal.mass - p.payload_mass) < 0.003  # [kg]
    assert np.linalg.norm(cal.com - p.payload_com) < 0.01  # [m]
    assert np.linalg.norm(cal.force_bias - p.force_bias) < 0.02  # [N]


def test_the_arm_follows_a_commanded_twist(robot):
    arm = FakeArm(robot)
    start = arm.fork_pose()
    for _ in range(100):  # 1 s at 2 cm/s along base +x and 0.2 rad/s about z
        arm.step([0.02, 0.0, 0.0, 0.0, 0.0, 0.2], DT)
    end = arm.fork_pose()
    np.testing.assert_allclose(end[:3, 3] - start[:3, 3], [0.02, 0.0, 0.0], atol=1e-3)
    turned = (end[:3, :3] @ start[:3, :3].T)
    assert np.degrees(np.arccos(np.clip((np.trace(turned) - 1) / 2, -1, 1))) == pytest.approx(np.degrees(0.2),
                                                                                              abs=0.5)
    with pytest.raises(ValueError, match="twist"):
        arm.step([np.nan] * 6, DT)


def execute(robot, scene, plan, wall_depth=None, admittance=True, t_max=20.0):
    """Run the bite; return (follower done, max |external force| [N], the watchdog's first
    stopping status or None, final fork pose relative to the mouth, the last follower command)."""
    arm = FakeArm(robot, q0=plan.joints[0])
    cal = calibration_of(arm)
    t_mouth_fork = np.linalg.inv(scene.T_base_mouth) @ np.asarray(plan.fork_poses)
    follower = TrajectoryFollower(t_mouth_fork)
    filt = AdmittanceFilter(AdmittanceParams(kp=0.05, force_threshold=0.25))
    wall = None if wall_depth is None else MouthWall(scene.T_base_mouth, z_wall=wall_depth)
    watchdog = Watchdog()
    watchdog.mouth_required = True
    max_force, stopped, cmd = 0.0, None, None
    for k in range(int(t_max / DT)):
        now = k * DT
        fork = arm.fork_pose()
        f_ext_true = np.zeros(3) if wall is None else wall.force(fork)
        max_force = max(max_force, float(np.linalg.norm(f_ext_true)))
        f_raw, t_raw = arm.ft_raw(f_ext_true)
        watchdog.on_ft(np.concatenate([f_raw, t_raw]), now)
        watchdog.on_mouth(True, now)
        f_sensor, _ = cal.compensate(f_raw, t_raw, arm.sensor_pose()[:3, :3])
        f_base = arm.sensor_pose()[:3, :3] @ f_sensor
        cmd = follower.step(fork, scene.T_base_mouth, DT)
        if cmd.done:
            break
        twist = filt.step(f_base, cmd.twist, DT)[0] if admittance else cmd.twist
        watchdog.on_cmd(twist, now)
        status = watchdog.check(now)
        if status.stop:
            stopped = stopped or status
            twist = np.zeros(6)
        arm.step(twist, DT)
    return cmd.done, max_force, stopped, np.linalg.inv(scene.T_base_mouth) @ arm.fork_pose(), cmd


def test_a_planned_bite_is_executed_to_the_goal(robot, bite):
    scene, plan = bite
    done, max_force, stopped, final, _ = execute(robot, scene, plan)
    goal = np.linalg.inv(scene.T_base_mouth) @ np.asarray(plan.fork_poses)[-1]
    assert done and not stopped and max_force == 0.0
    assert np.linalg.norm(final[:3, 3] - goal[:3, 3]) < 0.003


def test_a_mouth_pushing_back_is_yielded_to_within_the_band(robot, bite):
    scene, plan = bite
    goal = np.linalg.inv(scene.T_base_mouth) @ np.asarray(plan.fork_poses)[-1]
    wall = goal[2, 3] + 0.01  # the mouth closes 1 cm before the fork reaches its goal
    done, max_force, stopped, final, cmd = execute(robot, scene, plan, wall_depth=wall, t_max=12.0)
    assert not done and not stopped  # it waits at the lips, the watchdog has no reason to act
    # the band, one tick of motion at the follower's top speed into the wall's stiffness (0.15 N), and
    # the sensor's noise (3 sigma per axis): the filter sees the contact one reading late
    one_tick = MouthWall(scene.T_base_mouth).stiffness * FollowerParams().max_linear_speed * DT
    assert max_force < 0.25 + one_tick + 3 * FakeArmParams().force_noise
    assert final[2, 3] > wall - 0.002  # no deeper than the force allows
    assert cmd.distance_to_goal == pytest.approx(0.01, abs=0.003)


def test_without_the_filter_the_watchdog_stops_the_arm(robot, bite):
    scene, plan = bite
    goal = np.linalg.inv(scene.T_base_mouth) @ np.asarray(plan.fork_poses)[-1]
    done, max_force, stopped, final, _ = execute(robot, scene, plan, wall_depth=goal[2, 3] + 0.03,
                                                 admittance=False, t_max=12.0)
    assert stopped and not done
    # It trips on the raw sensor minus its tare: the 0.5 N m torque limit at the 0.16 m lever
    # (about 3.1 N at the tips) or the 5 N force limit, whichever first, give or take the
    # payload's weight turned with the fork; the follower alone would have pushed to 9 N.
    assert stopped.faults == ("FT_OVERLOAD",), stopped.message
    assert 2.0 < max_force < 5.0 + 2 * 0.06 * 9.81
