"""demo_record's per-bite fields of summary.json: the plan's arm motion and the food the planner got."""

import numpy as np
import pytest
from bite_transfer_bringup.demo_record import food_record, plan_motion
from bite_transfer_msgs.msg import BitePlan, FoodGeometry
from trajectory_msgs.msg import JointTrajectoryPoint


def test_plan_motion_is_the_joint_travel_and_the_widest_range():
    plan = BitePlan()
    qs = [[0.0] * 7, [0.1, -0.2, 0.0, 0.0, 0.3, 0.0, 0.0], [0.2, -0.1, 0.0, 0.0, -0.5, 0.0, 0.4]]
    plan.joint_trajectory.points = [JointTrajectoryPoint(positions=q) for q in qs]
    m = plan_motion(plan)
    assert m["start_joints"] == qs[0] and m["goal_joints"] == qs[-1]
    # |dq| summed: 0.1 + 0.2 + 0.3, then 0.1 + 0.1 + 0.8 + 0.4
    assert m["joint_travel"] == pytest.approx(2.0)
    assert m["largest_joint_range"] == pytest.approx(0.8)   # joint 5: 0.3 down to -0.5
    assert plan_motion(BitePlan())["joint_travel"] is None   # a plan without joints


def test_food_record_holds_the_pose_on_the_fork_and_the_size():
    food = FoodGeometry(volume=1.5e-5)
    food.extents.x, food.extents.y, food.extents.z = 0.018, 0.018, 0.06
    food.pose_on_fork.position.z = -0.006
    food.pose_on_fork.orientation.w = 1.0
    r = food_record(food)
    assert r["volume"] == 1.5e-5 and r["extents"] == [0.018, 0.018, 0.06]
    np.testing.assert_allclose(r["pose_on_fork"], [0.0, 0.0, -0.006, 0.0, 0.0, 0.0, 1.0])
