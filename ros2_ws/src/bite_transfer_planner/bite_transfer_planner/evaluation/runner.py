"""Running (trial, regime) plans: one plan as a JSON-ready record of raw costs
(:func:`run_plan`), and many of them on an engine (engines.py: local processes or Ray tasks)
whose worker processes each hold one BitePlanner (:func:`run_jobs`; Ctrl-C stops it and returns
what finished).
"""

from __future__ import annotations

import math
import time

import numpy as np

from bite_transfer_planner.evaluation.stats import METRICS, MOTION_METRICS
from bite_transfer_planner.evaluation.trials import Regime, Trial, build_trial_scene

LOST_STATUS = "WORKER_LOST"  # a record's status when its job's worker died (or it raised) every attempt


def plan_record(trial: Trial, regime: Regime, status: str = "ERROR", message: str = "") -> dict:
    """The record of (trial, regime) before it is planned: every figure None."""
    return {"trial": trial.index, "regime": regime.name, "method": regime.method, "status": status,
            "message": message, "plan_time": None, "comfort_path": None, "comfort_goal": None,
            "efficiency": None, "distance_cost": None, "total_cost": None, "n_waypoints": None,
            "comfort_length": None, "comfort_time": None, "comfort_exposure": None, "comfort_samples": None,
            "goals": None, "reached": None, **{k: None for k in MOTION_METRICS}}


def lost_plan(job, lost) -> dict:
    """The record of a (trial, regime, ...) job that never came back (engines.Lost)."""
    return plan_record(job[0], job[1], LOST_STATUS, f"not planned: {lost.message} ({lost.attempts} attempts)")


def run_plan(planner, trial: Trial, regime: Regime, params=None, timeout: float | None = None) -> dict:
    """Plan ``trial`` with ``regime``; a JSON-ready record of raw costs (None where it failed)."""
    from bite_transfer_planner.costs.comfort import ComfortCache
    from bite_transfer_planner.costs.model import Weights
    from bite_transfer_planner.evaluation.motion import MotionMeter
    from bite_transfer_planner.evaluation.path_comfort import path_comfort
    from bite_transfer_planner.pipeline import Status

    rec = plan_record(trial, regime)
    t0 = time.perf_counter()
    scene = None
    try:
        scene = build_trial_scene(trial, params)
        scene.use_robot(planner.robot)
        weights = Weights(*regime.weights) if regime.weights is not None else None
        res = planner.plan(scene, regime.method, weights=weights, seed=trial.seed, timeout=timeout)
        rec.update(status=res.status.name, message=res.message, plan_time=time.perf_counter() - t0)
        rec["goals"] = res.stats.get("goals")
        rec["reached"] = res.stats.get("reached")
        if res.status == Status.SUCCESS and res.plan is not None:
            plan = res.plan
            cache = ComfortCache(scene)
            try:
                path = [cache.cost(t, q) for t, q in zip(plan.food_poses, plan.joints)]
                rec.update(path_comfort(plan, cache))
            finally:
                cache.close()
            rec.update(comfort_path=float(np.mean(path)), comfort_goal=float(plan.comfort_cost),
                       efficiency=float(plan.efficiency_cost), distance_cost=float(plan.distance_cost),
                       total_cost=float(plan.total_cost), n_waypoints=len(plan.joints))
            rec.update(MotionMeter(scene).measure(plan))
            if not all(math.isfinite(rec[k]) for k in METRICS):
                rec.update(status="ERROR", message="non-finite cost")
    except Exception as exc:  # a failed trial must not stop the evaluation
        rec.update(status="ERROR", message=f"{type(exc).__name__}: {exc}", plan_time=time.perf_counter() - t0)
    finally:
        if scene is not None:
            scene.close()
    return rec


def run_jobs(jobs: list, workers, desc: str = "plans", progress: bool = True,
             fn=run_plan, sort_key=None, lost=lost_plan) -> tuple[list[dict], bool]:
    """Run jobs as ``fn(planner, *job)`` (default :func:`run_plan` of (trial, regime, params,
    timeout)) on ``workers`` (an int: local processes; or an engines.Engine), each worker process
    holding one BitePlanner (``fn`` must be a module-level function); (records, interrupted).
    A job that never came back is ``lost(job, engines.Lost)`` (status LOST_STATUS), not dropped.
    Records are sorted by ``sort_key`` (default: trial, then regime)."""
    from bite_transfer_planner.engines import Engine, Lost, Progress, run
    from bite_transfer_planner.pipeline import BitePlanner

    engine = workers if isinstance(workers, Engine) else Engine("local", int(workers))
    state = Progress()
    records = []
    for i, out in run(fn, jobs, engine, setup=BitePlanner, desc=desc, unit="plan", progress=progress,
                      state=state):
        records.append(lost(jobs[i], out) if isinstance(out, Lost) else out)
    records.sort(key=sort_key or (lambda r: (r["trial"], r["regime"])))
    return records, state.interrupted


def engine_info(workers) -> dict:
    """The "timing" entries that say where the jobs ran."""
    from bite_transfer_planner.engines import Engine

    engine = workers if isinstance(workers, Engine) else Engine("local", int(workers))
    return {"workers": engine.workers, "engine": engine.name, "address": engine.address}
