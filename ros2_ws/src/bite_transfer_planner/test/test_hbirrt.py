"""h-BiRRT planning (Algorithm 2): success, exact validity of every path, determinism, methods,
baselines, multi-bite, bad input."""

import re

import numpy as np
import pytest
from bite_transfer_planner.costs.comfort import ComfortCache
from bite_transfer_planner.costs.model import CostModel
from bite_transfer_planner.multibite import plan_bites
from bite_transfer_planner.params import PlannerParams
from bite_transfer_planner.pipeline import METHODS, BitePlanner, Status, Weights, evaluate_plan
from bite_transfer_planner.scene import PRESETS, Scene
from bite_transfer_planner.search.verify import verify_plan

# the calmer-arm defaults off (issue 14 item 3): the planner as it was before them
CALM_OFF = {"joint_travel_weight": 0.0, "goal_ik_pull": 0, "joint_shortcut_iterations": 0, "roll_limit": np.pi / 2}


@pytest.fixture(scope="module")
def planner():
    with BitePlanner() as p:
        yield p


@pytest.mark.parametrize("preset", PRESETS)
def test_ce_plans_pass_the_exact_check(planner, preset):
    scene = Scene.build("carrot", preset)
    r = planner.plan(scene, "ce", seed=1)
    assert r.status is Status.SUCCESS, r.message
    plans = [r.plan] + r.alternatives
    # goal trees that cannot beat the cheapest path found are dropped (rrt_goal_bound): the goals
    # reached and those dropped account for most of the 15
    assert len(plans) + len(r.stats["bounded"]) >= 5
    assert [p.total_cost for p in plans] == sorted(p.total_cost for p in plans)
    for p in plans:
        ok, why = verify_plan(scene, p)
        assert ok, why
        np.testing.assert_allclose(p.food_poses[0], scene.food_pose_at(planner.robot.home), atol=1e-9)
        assert np.all(np.diff(p.times) > 0)
    assert r.plan.total_cost == pytest.approx(r.plan.path_cost + 10 * r.plan.comfort_cost + r.plan.efficiency_cost)
    for key in ("sampling", "clustering", "planning", "total"):
        assert r.timings[key] >= 0.0
    scene.close()


@pytest.mark.parametrize("preset", PRESETS)
def test_the_goal_bound_drops_only_goals_that_cannot_win(planner, preset):
    # rrt_goal_bound drops an open goal tree once its lower bound d(p_0, p_G) + goal terms is above
    # the cheapest path found; the paper's search (off) grows every one.  Each dropped goal's bound
    # lies above the plan chosen, and above every path the full search found to that goal
    full = planner.plan(Scene.build("carrot", preset, params=PlannerParams(rrt_goal_bound=False)), "ce", seed=2)
    fast = planner.plan(Scene.build("carrot", preset), "ce", seed=2)
    assert full.status is fast.status is Status.SUCCESS
    assert full.stats["bounded"] == []
    cost = CostModel.for_method("ce", PlannerParams())
    start = fast.plan.food_poses[0]
    bound = {j: cost.distance(start, g.T_mouth_food) + cost.goal_terms(g) for j, g in enumerate(fast.goalset.goals)}
    reached = {p.goal_index for p in [fast.plan] + fast.alternatives}
    assert not reached & set(fast.stats["bounded"])
    for j in fast.stats["bounded"]:
        assert bound[j] > fast.plan.total_cost
    for p in [full.plan] + full.alternatives:  # the bound is one: no path to a goal costs less
        assert p.total_cost >= bound[p.goal_index] - 1e-9
    assert fast.stats["iterations"] < full.stats["iterations"] or not fast.stats["bounded"]


def test_the_goal_bound_plans_as_well_in_fewer_iterations(planner):
    totals, iterations = {False: [], True: []}, {False: 0, True: 0}
    for on in (False, True):
        for preset in PRESETS:
            for seed in (0, 1):
                scene = Scene.build("carrot", preset, params=PlannerParams(rrt_goal_bound=on))
                r = planner.plan(scene, "ce", seed=seed)
                assert r.status is Status.SUCCESS, r.message
                totals[on].append(r.plan.total_cost)
                iterations[on] += r.stats["iterations"]
    print(f"ce totals {np.mean(totals[False]):.4f} -> {np.mean(totals[True]):.4f}, iterations {iterations}")
    assert np.mean(totals[True]) <= 1.02 * np.mean(totals[False])
    assert iterations[True] < 0.9 * iterations[False]


def test_deterministic_for_a_seed(planner):
    a = planner.plan(Scene.build("carrot", "yaw"), "ce", seed=4)
    b = planner.plan(Scene.build("carrot", "yaw"), "ce", seed=4)
    np.testing.assert_array_equal(a.plan.food_poses, b.plan.food_poses)
    assert a.plan.total_cost == b.plan.total_cost


def test_every_method_and_food_plans(planner):
    for method in METHODS:
        r = planner.plan(Scene.build("carrot", "vertical"), method, seed=0)
        assert r.status is Status.SUCCESS, (method, r.message)
        assert r.plan.method == method
    for food in ("cantaloupe", "celery", "strawberry"):
        scene = Scene.build(food, "horizontal")
        r = planner.plan(scene, "ce", seed=0)
        assert r.status is Status.SUCCESS, (food, r.message)
        assert verify_plan(scene, r.plan)[0]


def test_cost_models_follow_the_equations():
    p = PlannerParams()
    assert (CostModel.for_method("distance", p).beta_c, CostModel.for_method("distance", p).gamma_c) == (0, 0)
    eff = CostModel.for_method("efficiency", p)
    assert (eff.beta_e, eff.beta_c, eff.gamma_c) == (1.0, 0.0, 0.0)
    com = CostModel.for_method("comfort", p)
    assert (com.beta_e, com.beta_c, com.gamma_c) == (0.0, 10.0, 10.0)
    ce = CostModel.for_method("ce", p, Weights(2.0, 3.0, 4.0))
    assert (ce.beta_e, ce.beta_c, ce.gamma_c) == (2.0, 3.0, 4.0)
    zero = CostModel.for_method("ce", p, Weights(0.0, 0.0, 0.0))  # all zero = defaults
    assert (zero.beta_e, zero.beta_c, zero.gamma_c) == (1.0, 10.0, 10.0)
    with pytest.raises(ValueError, match="weights.beta_c"):
        CostModel.for_method("ce", p, Weights(1.0, -1.0, 1.0))


def test_joint_travel_weight_adds_to_the_weighted_methods_edges():
    t_a, t_b = np.eye(4), np.eye(4)
    t_b[:3, 3] = (0.02, 0.0, 0.0)
    q_a, q_b = np.zeros(7), np.array([0.1, -0.2, 0.0, 0.0, 0.05, 0.0, 0.0])
    calm = PlannerParams(joint_travel_weight=0.5)
    for method in ("ce", "efficiency"):
        plain = CostModel.for_method(method, PlannerParams(joint_travel_weight=0.0)).edge(None, t_a, q_a, t_b, q_b)
        weighted = CostModel.for_method(method, calm).edge(None, t_a, q_a, t_b, q_b)
        assert weighted - plain == pytest.approx(0.5 * 0.35)
    dist = CostModel.for_method("distance", calm)  # the baseline keeps Eq. 5
    assert dist.joint_weight == 0 and dist.edge(None, t_a, q_a, t_b, q_b) == pytest.approx(0.02)
    with pytest.raises(ValueError, match="joint_travel_weight"):
        PlannerParams(joint_travel_weight=-1.0)


def test_fixed_pose_costs_more_than_ce_under_the_ce_cost(planner):
    """The paper's baseline comparison on the vertical and yaw presets (mean over 3 seeds)."""
    for preset in ("vertical", "yaw"):
        totals = {"ce": [], "fixed": []}
        for seed in range(3):
            scene = Scene.build("carrot", preset)
            scene.use_robot(planner.robot)
            ce_model = CostModel.for_method("ce", scene.params)
            comfort = ComfortCache(scene)
            for method in totals:
                r = planner.plan(scene, method, seed=seed)
                assert r.status is Status.SUCCESS, (preset, method, r.message)
                totals[method].append(evaluate_plan(r.plan, ce_model, comfort))
            comfort.close()
            scene.close()
        assert np.mean(totals["fixed"]) > np.mean(totals["ce"]), (preset, totals)


def test_multibite_eats_the_carrot(planner):
    scene = Scene.build("carrot", "horizontal")
    multi = plan_bites(planner, scene, "ce", seed=0, max_bites=5)
    assert multi.ok, multi.reason
    vols = [b.volume_before for b in multi.bites] + [multi.remaining_volume]
    assert vols[0] == pytest.approx(scene.food.volume)
    assert all(b < a for a, b in zip(vols, vols[1:]))  # every bite takes food
    assert multi.remaining_volume < 0.1 * scene.food.volume or len(multi.bites) == 5
    for b in multi.bites[1:]:
        assert b.food_before.mesh.is_watertight


def test_bad_requests_get_named_statuses(planner):
    scene = Scene.build("carrot", "vertical")
    assert planner.plan(scene, "teleport").status is Status.INVALID_REQUEST
    r = planner.plan(scene, "ce", timeout=-1.0)
    assert r.status is Status.INVALID_REQUEST and "timeout" in r.message
    r = planner.plan(scene, "ce", start_q=np.full(7, np.nan))
    assert r.status is Status.INVALID_REQUEST and "start" in r.message
    r = planner.plan(scene, "ce", start_q=np.array([0, 0, 0, 0.5, 0, 0, 0.0]))  # joint 4 must be < -0.07
    assert r.status is Status.INVALID_REQUEST and "panda_joint4" in r.message
    big = Scene.build("carrot", "horizontal", scale=(5, 5, 5))
    r = planner.plan(big, "ce")
    assert r.status is Status.NO_FEASIBLE_GOALS and "no feasible goal among" in r.message
    # a start with the food pushed into the face, 4 cm above the mouth
    scene.use_robot(planner.robot)
    into_face = scene.food_pose_at(planner.robot.home)
    into_face[:3, 3] = [0.0, 0.04, -0.01]
    res = scene.ik(into_face)
    assert res.success
    r = planner.plan(scene, "ce", start_q=res.q)
    assert r.status is Status.PLANNING_FAILED and "start pose in collision" in r.message
    tiny_budget = Scene.build("carrot", "vertical", params=PlannerParams(rrt_max_iterations=1))
    r = planner.plan(tiny_budget, "ce")
    assert r.status in (Status.PLANNING_FAILED, Status.SUCCESS)
    if r.status is Status.PLANNING_FAILED:
        assert "iteration budget" in r.message
    r = planner.plan(Scene.build("carrot", "vertical"), "ce", timeout=1e-4)
    assert r.status in (Status.TIMEOUT, Status.SUCCESS)
    # after all of these, a valid request still succeeds
    assert planner.plan(Scene.build("carrot", "vertical"), "ce").status is Status.SUCCESS


def test_the_joint_shortcut_calms_the_arm_and_keeps_the_goal_and_validity(planner):
    # joint_shortcut_iterations (20 by default, the other calmer-arm options off here): stretches of the
    # smoothed paths become straight joint-space motions when valid and at most (1 + tolerance) times as
    # costly; the goal (pose, joints) is the same
    travel = {}
    for n in (0, 20):
        params = PlannerParams(**{**CALM_OFF, "joint_shortcut_iterations": n})
        scene = Scene.build("carrot", "horizontal", params=params)
        r = planner.plan(scene, "ce", seed=3)
        assert r.status is Status.SUCCESS, r.message
        ok, why = verify_plan(scene, r.plan)
        assert ok, why
        travel[n] = (float(np.abs(np.diff(r.plan.joints, axis=0)).sum()), r)
        scene.close()
    plain, calm = travel[0][1].plan, travel[20][1].plan
    print(f"joint travel {travel[0][0]:.2f} -> {travel[20][0]:.2f} rad")
    assert travel[20][0] < travel[0][0] - 0.05
    if calm.goal_index == plain.goal_index:  # (the same goal chosen: its pose, joints and goal costs)
        np.testing.assert_allclose(calm.food_poses[-1], plain.food_poses[-1], atol=1e-9)
        np.testing.assert_allclose(calm.joints[-1], plain.joints[-1], atol=1e-9)
        assert (calm.comfort_cost, calm.efficiency_cost) == (plain.comfort_cost, plain.efficiency_cost)
        assert calm.path_cost <= 1.1 * plain.path_cost + 1e-9
    with pytest.raises(ValueError, match="joint_shortcut_tolerance"):
        PlannerParams(joint_shortcut_tolerance=-0.1)


def test_joint_range_limit_bounds_every_joints_sweep(planner):
    # evaluate trial 8 (seed 0, a celery stick): its default ce plan turns joint 7 by 1.96 rad
    from bite_transfer_planner.evaluation.trials import TABLE_II, build_trial_scene, make_trials

    trial = make_trials(9, 0)[8]
    ranges = {}
    for limit in (0.0, 1.5):
        # the limit alone (the other calmer-arm options off, the roll as before them)
        scene = build_trial_scene(trial, PlannerParams(joint_range_limit=limit, **CALM_OFF))
        r = planner.plan(scene, "ce", Weights(*TABLE_II), seed=trial.seed)
        assert r.status is Status.SUCCESS, r.message
        ranges[limit] = [float(np.ptp(p.joints, axis=0).max()) for p in [r.plan] + r.alternatives]
        if limit:
            for p in [r.plan] + r.alternatives:
                ok, why = verify_plan(scene, p)
                assert ok, why
            assert r.stats["too_far"] and "joint_range_limit" in r.message
            # the message names the joint the nearest goal beyond the limit would turn, and how far
            m = re.search(r"the nearest needs (panda_joint\d) to turn ([\d.]+) rad", r.message)
            assert m and float(m.group(2)) > 1.5, r.message
        scene.close()
    print("largest joint range per plan:", ranges)
    assert ranges[0.0][0] > 1.5
    assert max(ranges[1.5]) <= 1.5 + 1e-9
    with pytest.raises(ValueError, match="joint_range_limit"):
        PlannerParams(joint_range_limit=-1.0)


def test_joint_bound_is_the_straight_line_joint_term():
    # with joint_travel_weight the search's goal bound and heuristic add weight * |q_G - q|_1: no path
    # between two configurations has less joint travel
    q_a, q_b = np.zeros(7), np.array([0.1, -0.2, 0.0, 0.0, 0.05, 0.0, 0.3])
    assert CostModel.for_method("ce", PlannerParams(joint_travel_weight=0.0)).joint_bound(q_a, q_b) == 0.0
    for baseline in ("distance", "fixed"):  # the baselines plan as in the paper
        model = CostModel.for_method("distance" if baseline == "fixed" else baseline, PlannerParams())
        assert model.joint_bound(q_a, q_b) == 0.0 and model.range_limit == 0.0 and not model.weighted
    assert CostModel.for_method("ce", PlannerParams()).range_limit == 1.5
    ce = CostModel.for_method("ce", PlannerParams(joint_travel_weight=0.5))
    assert ce.joint_bound(q_a, q_b) == pytest.approx(0.5 * 0.65)
    np.testing.assert_allclose(ce.joint_bound(np.stack([q_a, q_b]), q_b), [0.5 * 0.65, 0.0])
    path = np.linspace(q_a, q_b, 5) + np.array([0, 0.05, 0, 0, 0, 0, 0]) * np.sin(np.linspace(0, np.pi, 5))[:, None]
    travel_cost = sum(ce.edge(None, np.eye(4), path[i], np.eye(4), path[i + 1]) for i in range(4))
    assert travel_cost >= ce.joint_bound(q_a, q_b) - 1e-12


def test_no_goal_within_the_joint_range_limit_plans_without_it(planner):
    # a start from which no goal is within the limit (in a demo, the arm between bites; here a 0.3 rad
    # limit from home): the limit, a preference, is dropped for this plan and the message says so
    scene = Scene.build("carrot", "horizontal", params=PlannerParams(joint_range_limit=0.3))
    r = planner.plan(scene, "ce", seed=0)
    assert r.status is Status.SUCCESS, r.message
    assert r.stats["range_relaxed"] and "planned without the limit" in r.message, r.message
    ok, why = verify_plan(scene, r.plan)
    assert ok, why
    scene.close()
    scene = Scene.build("carrot", "horizontal")  # at 1.5 rad the limit holds from home
    r = planner.plan(scene, "ce", seed=0)
    assert r.status is Status.SUCCESS and not r.stats["range_relaxed"], r.message
    assert float(np.ptp(r.plan.joints, axis=0).max()) <= 1.5 + 1e-9
    scene.close()


def test_calm_slack_takes_the_free_plan_when_it_is_far_cheaper(planner):
    # the demo's carrot after two bites (the piece perceived 1.6 cm off the fork's axis): from home its
    # efficient goals need the wrist to roll past roll_limit; with calm_slack the planner also plans
    # without the calmer arm's limits and takes that plan, saying so
    from bite_transfer_core.geometry.foods import make_food
    from bite_transfer_core.geometry.mouth import MouthModel
    from bite_transfer_core.transforms import pose_to_matrix

    t_ff = pose_to_matrix(np.array([0.0, -0.016, -0.007]), np.array([-0.541, -0.531, -0.455, 0.467]))
    results = {}
    for slack in (0.0, 0.3):
        params = PlannerParams(calm_slack=slack)
        scene = Scene(make_food("carrot", scale=(21 / 18, 1.0, 0.6)), t_ff,
                      MouthModel(params.mouth_width, params.mouth_height, params.mouth_depth), params=params)
        results[slack] = r = planner.plan(scene, "ce", seed=1)
        assert r.status is Status.SUCCESS, r.message
        ok, why = verify_plan(scene, r.plan)
        assert ok, why
        scene.close()
    calm, free = results[0.0], results[0.3]
    assert "calm_relaxed" not in calm.stats and free.stats["calm_relaxed"], free.message
    assert "without the calmer arm's limits" in free.message
    assert free.plan.total_cost + 0.3 < calm.plan.total_cost
    assert free.plan.efficiency_cost < calm.plan.efficiency_cost - 0.3
    with pytest.raises(ValueError, match="calm_slack"):
        PlannerParams(calm_slack=-0.1)


def test_the_comfort_refinement_lowers_j_c_along_the_motion_and_keeps_the_goal(planner):
    # refine_iterations (0 by default, the paper; 400 here, the setting of docs/results): the chosen plan's inner
    # waypoints move to lower g with the edge comfort weighed refine_comfort_gain times; the start, the goal and
    # its costs stay, every edge stays valid, the joint travel grows by at most refine_joint_growth, and J_C
    # along the densified motion (evaluation.path_comfort) falls
    from bite_transfer_planner.evaluation.path_comfort import path_comfort
    from bite_transfer_planner.evaluation.trials import TABLE_II, build_trial_scene, make_trials

    growth = PlannerParams().refine_joint_growth
    assert 0 < growth <= 0.1
    for trial in make_trials(5, 0)[::2]:  # evaluate trials 0, 2 and 4
        out = {}
        for n in (0, 400):
            scene = build_trial_scene(trial, PlannerParams(refine_iterations=n))
            r = planner.plan(scene, "ce", Weights(*TABLE_II), seed=trial.seed)
            assert r.status is Status.SUCCESS, r.message
            ok, why = verify_plan(scene, r.plan)
            assert ok, why
            cache = ComfortCache(scene)
            out[n] = (r.plan, path_comfort(r.plan, cache)["comfort_length"])
            cache.close()
            scene.close()
        (plain, j0), (refined, j1) = out[0], out[400]
        travel = [float(np.abs(np.diff(p.joints, axis=0)).sum()) for p in (plain, refined)]
        print(f"trial {trial.index}: J_C along the motion {j0:.4f} -> {j1:.4f}, {len(plain.joints)} -> "
              f"{len(refined.joints)} waypoints, joint travel {travel[0]:.2f} -> {travel[1]:.2f} rad")
        assert refined.goal_index == plain.goal_index
        np.testing.assert_allclose(refined.food_poses[[0, -1]], plain.food_poses[[0, -1]], atol=1e-12)
        np.testing.assert_allclose(refined.joints[[0, -1]], plain.joints[[0, -1]], atol=1e-12)
        assert (refined.comfort_cost, refined.efficiency_cost) == (plain.comfort_cost, plain.efficiency_cost)
        assert j1 < j0 - 0.001
        assert travel[1] <= travel[0] * (1 + growth) + 1e-9
        assert float(np.ptp(refined.joints, axis=0).max()) <= PlannerParams().joint_range_limit + 1e-9
    with pytest.raises(ValueError, match="refine_comfort_gain"):
        PlannerParams(refine_comfort_gain=-1.0)
    with pytest.raises(ValueError, match="refine_joint_growth"):
        PlannerParams(refine_joint_growth=-0.1)


def test_the_comfort_refinement_keeps_joint_range_limit_where_splitting_the_path_would_break_it(planner):
    # evaluate trial 390: splitting the smoothed path into refine_step edges solves IK for new waypoints, and
    # there joint 7 turned 1.63 rad, past joint_range_limit (1.5), which the refinement did not check (its moves
    # are checked); now the path as given is refined instead
    from bite_transfer_planner.evaluation.trials import TABLE_II, build_trial_scene, make_trials

    trial = make_trials(391, 0)[390]
    params = PlannerParams(refine_iterations=200, refine_window=6, refine_joint_growth=10.0)
    scene = build_trial_scene(trial, params)
    try:
        r = planner.plan(scene, "ce", Weights(*TABLE_II), seed=trial.seed)
        assert r.status is Status.SUCCESS, r.message
        ok, why = verify_plan(scene, r.plan)
        assert ok, why
        assert float(np.ptp(r.plan.joints, axis=0).max()) <= params.joint_range_limit + 1e-9
    finally:
        scene.close()


def test_a_straight_final_approach_along_the_mouth_axis_is_planned_and_kept(planner):
    # approach_distance (0 by default, the paper): the weighted methods' goal trees start with the straight
    # motion out of the mouth along its axis; the plan ends with it (the goal's orientation, the same x and y,
    # approach_step apart in z), smoothing and the comfort refinement keep it, and every edge is valid.  The
    # baselines plan as in the paper.
    from bite_transfer_planner.evaluation.trials import TABLE_II, build_trial_scene, make_trials

    params = PlannerParams(approach_distance=0.06, refine_iterations=50)
    straight = 0
    for trial in make_trials(3, 0)[::2]:
        scene = build_trial_scene(trial, params)
        r = planner.plan(scene, "ce", Weights(*TABLE_II), seed=trial.seed)
        assert r.status is Status.SUCCESS, r.message
        ok, why = verify_plan(scene, r.plan)
        assert ok, why
        assert r.stats["approached"], "no goal had a straight approach"
        if r.plan.goal_index in r.stats["approached"]:
            straight += 1
            tail = r.plan.food_poses[-4:]  # 0.06 m in 3 edges of 0.02 m, the goal last
            goal = tail[-1]
            for i, t in enumerate(tail[::-1]):
                np.testing.assert_allclose(t[:3, :3], goal[:3, :3], atol=1e-9)
                np.testing.assert_allclose(t[:2, 3], goal[:2, 3], atol=1e-9)
                assert t[2, 3] - goal[2, 3] == pytest.approx(0.02 * i, abs=1e-9)
            assert r.plan.food_poses[-5][:3, 3] != pytest.approx(tail[0][:3, 3], abs=1e-6)  # it grew from there
        scene.close()
        plain = build_trial_scene(trial)
        staged = build_trial_scene(trial, params)
        a = planner.plan(plain, "distance", seed=trial.seed)
        b = planner.plan(staged, "distance", seed=trial.seed)
        np.testing.assert_array_equal(a.plan.food_poses, b.plan.food_poses)
        plain.close()
        staged.close()
    assert straight >= 1
    for bad in ({"approach_distance": -0.01}, {"approach_step": 0.0}, {"approach_distance": 0.5},
                {"approach_step": 0.2}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            PlannerParams(**bad)
