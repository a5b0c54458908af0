"""evaluation/path_comfort.py: J_C along the densified motion of a real plan (issue 14, item 1)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from bite_transfer_planner.costs.comfort import ComfortCache
from bite_transfer_planner.evaluation.path_comfort import FORK_STEP, JOINT_STEP, densify, path_comfort
from bite_transfer_planner.pipeline import BitePlanner, Status
from bite_transfer_planner.scene import Scene


@pytest.fixture(scope="module")
def planned():
    planner = BitePlanner()
    scene = Scene.build("carrot", "vertical")
    res = planner.plan(scene, "ce", seed=0)
    assert res.status == Status.SUCCESS
    cache = ComfortCache(scene)
    yield scene, res.plan, cache
    cache.close()
    scene.close()
    planner.close()


def test_densify_keeps_the_waypoints_and_the_steps(planned):
    scene, plan, _ = planned
    poses, q, fork, times = densify(plan)
    assert len(poses) == len(q) == len(fork) == len(times) > len(plan.joints)
    assert np.all(np.linalg.norm(np.diff(fork, axis=0), axis=1) <= FORK_STEP + 1e-9)
    assert np.all(np.abs(np.diff(q, axis=0)).max(axis=1) <= JOINT_STEP + 1e-9)
    assert np.all(np.diff(times) >= 0) and times[-1] == pytest.approx(plan.times[-1])
    for t, qq in zip(plan.food_poses, plan.joints):   # every waypoint is one of the samples
        k = int(np.argmin(np.abs(q - qq).sum(axis=1)))
        np.testing.assert_allclose(q[k], qq, atol=1e-12)
        np.testing.assert_allclose(poses[k], t, atol=1e-9)
    # the interpolated fork follows the food: food pose (mouth) and fork position (base) agree
    mid = len(poses) // 2
    np.testing.assert_allclose(scene.base_forktip(poses[mid:mid + 1])[0][:3, 3], fork[mid], atol=2e-3)
    with pytest.raises(ValueError, match="fork_step"):
        densify(plan, fork_step=0.0)


def test_path_comfort_is_a_mean_along_the_motion(planned):
    _, plan, cache = planned
    out = path_comfort(plan, cache)
    poses, q, _, _ = densify(plan)
    j = np.array([cache.cost(t, qq) for t, qq in zip(poses, q)])
    assert out["comfort_samples"] == len(j)
    for k in ("comfort_length", "comfort_time"):
        assert j.min() <= out[k] <= j.max()
    # finer sampling changes the integral little; a coarse one (waypoints only) is another number
    fine = path_comfort(plan, cache, fork_step=FORK_STEP / 2, joint_step=JOINT_STEP / 2)
    assert fine["comfort_length"] == pytest.approx(out["comfort_length"], rel=0.05)
    # a plan that stays put: both means are J_C there
    still = dataclasses.replace(plan, food_poses=plan.food_poses[-1:], fork_poses=plan.fork_poses[-1:],
                                joints=plan.joints[-1:], times=plan.times[:1])
    one = path_comfort(still, cache)
    assert one["comfort_length"] == one["comfort_time"] == pytest.approx(cache.cost(plan.food_poses[-1],
                                                                                    plan.joints[-1]))
    assert one["comfort_exposure"] == 0.0


def test_the_exposure_is_j_c_integrated_over_fork_travel(planned):
    # comfort_exposure = the length-weighted mean times the fork's path length: a detour where J_C is low lowers
    # the mean but adds to the exposure
    _, plan, cache = planned
    out = path_comfort(plan, cache)
    _, _, fork, _ = densify(plan)
    length = float(np.linalg.norm(np.diff(fork, axis=0), axis=1).sum())
    assert out["comfort_exposure"] == pytest.approx(out["comfort_length"] * length, rel=1e-12)
    assert 0.0 < out["comfort_exposure"] < length


def test_the_depth_profile_splits_the_same_motion_by_depth(tmp_path):
    # bench.comfort_depth: every densified piece of an evaluate trial's plan in the bin of its fork_tip depth;
    # over the pieces the travel is the fork path and the travel-weighted J_C is path_comfort's comfort_length
    from bite_transfer_planner.bench.comfort_depth import DEPTH_BINS, profile, table
    from bite_transfer_planner.evaluation.trials import REGIMES, build_trial_scene, make_trials

    trial = make_trials(1, 0)[0]
    with BitePlanner() as planner:
        rec = profile(planner, trial, REGIMES["ce"], None)
        assert rec["status"] == "SUCCESS"
        scene = build_trial_scene(trial)
        scene.use_robot(planner.robot)
        res = planner.plan(scene, "ce", seed=trial.seed)
        cache = ComfortCache(scene)
        want = path_comfort(res.plan, cache)
        cache.close()
        scene.close()
    assert float(rec["j"] @ rec["ds"] / rec["ds"].sum()) == pytest.approx(want["comfort_length"], rel=1e-9)
    assert float(rec["j"] @ rec["ds"]) == pytest.approx(want["comfort_exposure"], rel=1e-9)
    assert DEPTH_BINS[0] <= rec["z"].min() and rec["z"].max() < DEPTH_BINS[-1]
    lines = table([rec], ["ce"], 1)
    travel = [float(x) for x in lines[3].strip("|").split("|")[1:]]
    assert sum(travel) == pytest.approx(rec["ds"].sum(), abs=0.001 * len(travel))  # (printed to 1 mm)
    assert f"length-weighted) {want['comfort_length']:.4f}" in lines[-1]
    from bite_transfer_planner.bench.comfort_depth import depth_png

    png = tmp_path / "depth.png"
    depth_png(str(png), [rec], ["ce"])
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
