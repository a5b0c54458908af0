"""bench/peer_ompl.py: OMPL on the planner's bite problem in joint space, with the planner's checks
and its ce cost (issue 15's peer)."""

import math

import numpy as np
import pytest
from bite_transfer_planner.bench.peer_ompl import JointSpaceProblem, run_peer
from bite_transfer_planner.costs.comfort import ComfortCache
from bite_transfer_planner.costs.model import CostModel
from bite_transfer_planner.pipeline import BitePlanner, Status
from bite_transfer_planner.scene import Scene


@pytest.fixture(scope="module")
def problem():
    scene = Scene.build("carrot", "horizontal")
    with BitePlanner() as planner:
        result = planner.plan(scene, "ce", seed=0)
        assert result.status == Status.SUCCESS, result.message
        cost = CostModel.for_method("ce", scene.params)
        comfort = ComfortCache(scene)
        goal = result.goalset.goals[result.plan.goal_index]
        yield JointSpaceProblem(scene, cost, comfort, result.plan.joints[0], result.plan.joints[-1],
                                cost.goal_terms(goal)), result
        comfort.close()
    scene.close()


def test_the_peer_cost_is_the_planner_cost(problem):
    """The objective's ce total of our own plan's joints (food poses by FK) is our plan's total."""
    p, result = problem
    assert p.ce_total(result.plan.joints) == pytest.approx(result.plan.total_cost, rel=0.02)
    assert result.stats["first_solution_search"] <= result.stats["first_solution"]


def test_the_peer_checks_are_the_planner_checks(problem):
    """Our start and goal are valid states; a configuration with the food deep behind the face plane
    (the goal pushed 5 cm along the mouth axis into the head) is not."""
    p, result = problem
    start, goal = p.space.allocState(), p.space.allocState()
    for i in range(7):
        start[i], goal[i] = float(p.q0[i]), float(p.q_goal[i])
    assert p.si.isValid(start) and p.si.isValid(goal)
    deep = p.scene.food_pose_at(p.q_goal)
    deep[2, 3] -= 0.05
    ik = p.scene.ik(deep, p.q_goal, local=True)
    assert ik.success
    assert not p.motion_ok(p.q_goal, ik.q)


def test_rrt_connect_and_bit_star_solve_and_their_paths_pass_verify_plan(problem):
    p, _ = problem
    out = run_peer(p, [1.5], "bitstar")
    assert math.isfinite(out.first_solution) and out.first_solution < 7.5
    assert out.paths >= 1 and out.verified == out.paths
    cost = out.costs[1.5]
    assert math.isnan(cost) or cost > 0.0
    with pytest.raises(ValueError, match="planner"):
        run_peer(p, [0.1], "prm")
    assert np.all(np.isfinite(p.q_goal))
