"""The trajectory follower: bounded speeds, constant speed along the path, the follow radius,
the goal tolerance, a mouth that moves during the bite, a real planner path, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from bite_transfer_control.follower import FollowerParams, TrajectoryFollower, densify, pose_distance
from bite_transfer_control.kinematic import integrate_twist, run_follower
from scipy.spatial.transform import Rotation


def pose(xyz, rotvec=(0.0, 0.0, 0.0)) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = Rotation.from_rotvec(rotvec).as_matrix()
    t[:3, 3] = xyz
    return t


MOUTH = pose([0.6, 0.0, 0.5], [0.0, np.pi / 2, 0.0])  # base -> mouth
# fork_tip waypoints relative to the mouth: 20 cm out, then into the mouth, turning 60 degrees
WAYPOINTS = np.stack([pose([0.05, 0.10, 0.20], [0.0, 0.0, 0.0]),
                      pose([0.02, 0.04, 0.12], [0.3, 0.0, 0.2]),
                      pose([0.0, 0.0, 0.05], [0.6, 0.2, 0.4]),
                      pose([0.0, 0.0, -0.01], [0.9, 0.3, 0.5])])


def simulate(follower, start, mouth_at, dt=0.01, t_max=30.0):
    run = run_follower(follower, start, mouth_at, dt, t_max)
    return list(run.forks), run.commands, run.times


def test_densify_keeps_the_waypoints_and_bounds_the_gaps():
    path = densify(WAYPOINTS, 0.005, 0.05)
    gaps = [pose_distance(a, b, 0.05) for a, b in zip(path[:-1], path[1:])]
    assert max(gaps) <= 0.005 + 1e-12
    for w in WAYPOINTS:  # every waypoint is on the densified path
        assert min(np.abs(p - w).max() for p in path) < 1e-12


def test_follows_with_bounded_then_constant_speed_and_stops_at_the_goal():
    params = FollowerParams(max_linear_speed=0.05, max_angular_speed=0.5)
    follower = TrajectoryFollower(WAYPOINTS, params)
    start = MOUTH @ WAYPOINTS[0]
    poses, cmds, times = simulate(follower, start, lambda t: MOUTH)
    assert cmds[-1].done and cmds[-1].progress == 1.0
    speeds = np.array([np.linalg.norm(c.twist[:3]) for c in cmds])
    rates = np.array([np.linalg.norm(c.twist[3:]) for c in cmds])
    assert speeds.max() <= 0.05 * (1 + 1e-9) and rates.max() <= 0.5 * (1 + 1e-9)
    # the fixed speed along the path: all but the final approach at v_max
    on_path = np.array([c.target < len(follower.path) - 1 for c in cmds[:-1]])
    assert np.median(speeds[:-1][on_path]) == pytest.approx(0.05, rel=1e-6)
    # time ~ the timing law's duration (path length / speed where it translates), plus the stop
    assert follower.duration >= follower.length / 0.05
    assert follower.duration - 0.02 <= times[-1] <= follower.duration + 2.0
    final = np.linalg.inv(MOUTH) @ poses[-1]
    assert np.linalg.norm(final[:3, 3] - WAYPOINTS[-1][:3, 3]) <= params.goal_tolerance
    # close to the path all along: within the follow radius plus one tick of motion
    path_pts = (MOUTH @ follower.path)[:, :3, 3]
    dev = [np.min(np.linalg.norm(path_pts - p[:3, 3], axis=1)) for p in poses]
    assert max(dev) <= params.follow_radius + 0.05 * 0.01 + 1e-9
    progress = np.array([c.progress for c in cmds])
    assert np.all(np.diff(progress) >= 0.0)  # it only moves forward
    assert cmds[0].distance_to_goal == pytest.approx(np.linalg.norm(WAYPOINTS[-1][:3, 3] - WAYPOINTS[0][:3, 3]))


def test_waypoints_move_with_the_mouth():
    follower = TrajectoryFollower(WAYPOINTS)
    moved = pose([0.02, -0.015, 0.01]) @ MOUTH  # the head moves 2.7 cm after 2 s

    def mouth_at(t):
        return MOUTH if t < 2.0 else moved

    poses, cmds, _ = simulate(follower, MOUTH @ WAYPOINTS[0], mouth_at)
    assert cmds[-1].done
    final = np.linalg.inv(moved) @ poses[-1]  # relative to where the mouth is now
    assert np.linalg.norm(final[:3, 3] - WAYPOINTS[-1][:3, 3]) <= FollowerParams().goal_tolerance
    rot = Rotation.from_matrix(final[:3, :3].T @ WAYPOINTS[-1][:3, :3]).magnitude()
    assert rot <= FollowerParams().goal_angle_tolerance
    speeds = [np.linalg.norm(c.twist[:3]) for c in cmds]
    assert max(speeds) <= FollowerParams().max_linear_speed * (1 + 1e-9)  # the jump does not speed it up


def test_follows_a_real_planner_path():
    from bite_transfer_planner.pipeline import BitePlanner
    from bite_transfer_planner.scene import Scene

    scene = Scene.build("carrot", "vertical")
    with BitePlanner() as planner:
        result = planner.plan(scene, "ce", seed=0)
    assert result.plan is not None, result.message
    t_mouth_fork = np.linalg.inv(scene.T_base_mouth) @ np.asarray(result.plan.fork_poses)
    follower = TrajectoryFollower(t_mouth_fork)
    poses, cmds, times = simulate(follower, scene.T_base_mouth @ t_mouth_fork[0], lambda t: scene.T_base_mouth,
                                  t_max=60.0)
    assert cmds[-1].done, f"not done after {times[-1]:.1f} s, {cmds[-1].distance_to_goal:.4f} m to go"
    final = np.linalg.inv(scene.T_base_mouth) @ poses[-1]
    assert np.linalg.norm(final[:3, 3] - t_mouth_fork[-1][:3, 3]) <= FollowerParams().goal_tolerance


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="waypoints"):
        TrajectoryFollower(np.zeros((0, 4, 4)))
    bad = WAYPOINTS.copy()
    bad[1, 0, 0] = np.nan
    with pytest.raises(ValueError, match="not finite"):
        TrajectoryFollower(bad)
    sheared = WAYPOINTS.copy()
    sheared[2, :3, :3] *= 1.1
    with pytest.raises(ValueError, match="not a rigid transform"):
        TrajectoryFollower(sheared)
    follower = TrajectoryFollower(WAYPOINTS)
    with pytest.raises(ValueError, match="T_base_mouth"):
        follower.step(MOUTH @ WAYPOINTS[0], np.full((4, 4), np.nan), 0.01)
    with pytest.raises(ValueError, match="dt"):
        follower.step(MOUTH @ WAYPOINTS[0], MOUTH, -0.01)
    with pytest.raises(ValueError, match="goal_tolerance"):
        FollowerParams(goal_tolerance=0.02, follow_radius=0.01)
    with pytest.raises(ValueError, match="max_linear_speed"):
        FollowerParams(max_linear_speed=0.0)


def test_integrate_twist_turns_about_the_fork_tip():
    start = pose([0.1, 0.2, 0.3])
    t = integrate_twist(start, [0.0, 0.0, 0.0, 0.0, 0.0, np.pi / 2], 1.0)
    np.testing.assert_allclose(t[:3, 3], [0.1, 0.2, 0.3])  # the origin stays put
    np.testing.assert_allclose(t[:3, :3], Rotation.from_rotvec([0, 0, np.pi / 2]).as_matrix(), atol=1e-12)
    t = integrate_twist(start, [0.01, 0.0, -0.02, 0.0, 0.0, 0.0], 2.0)
    np.testing.assert_allclose(t[:3, 3], [0.12, 0.2, 0.26])


def test_the_reference_waits_for_a_fork_that_is_held_back():
    """While the fork does not move (e.g. the admittance filter overrides the follower), the
    reference stops within the follow radius of it; once released, the fork completes."""
    follower = TrajectoryFollower(WAYPOINTS)
    t_fork = MOUTH @ WAYPOINTS[0]
    for _ in range(300):  # 3 s held at the start
        cmd = follower.step(t_fork, MOUTH, 0.01)
    ref_pos = (MOUTH @ follower.reference(follower.s)[0])[:3, 3]
    assert np.linalg.norm(ref_pos - t_fork[:3, 3]) <= FollowerParams().follow_radius + 0.05 * 0.01
    held_progress = cmd.progress
    assert 0.0 < held_progress < 0.2
    assert np.linalg.norm(cmd.twist[:3]) > 0.0  # it still asks to move on
    run = run_follower(follower, t_fork, lambda t: MOUTH)
    assert run.done and run.commands[0].progress == pytest.approx(held_progress, abs=0.01)


@pytest.mark.parametrize("settle", [1.0, 30.0])
def test_a_jittering_goal_settles(settle):
    """The mouth estimate jitters (0.5 mm and 1.5 degrees per axis, each tick, at random): the fork never gets
    within goal_tolerance and goal_angle_tolerance, but it stays within the follow radius: done after
    settle_time there (with a settle_time beyond the run, it is not done)."""
    rng = np.random.default_rng(0)
    params = FollowerParams(settle_time=settle, goal_tolerance=0.0005, goal_angle_tolerance=0.005)
    follower = TrajectoryFollower(WAYPOINTS, params)

    def mouth_at(_t):
        return MOUTH @ pose(rng.normal(0.0, 0.0005, 3), rng.normal(0.0, np.radians(1.5), 3))

    _, cmds, times = simulate(follower, MOUTH @ WAYPOINTS[0], mouth_at, t_max=follower.duration + 5.0)
    if settle < 5.0:
        assert cmds[-1].done and cmds[-1].distance_to_goal <= params.settle_radius
        assert follower.duration + settle - 0.05 <= times[-1] <= follower.duration + settle + 2.0
    else:
        assert not any(c.done for c in cmds)
