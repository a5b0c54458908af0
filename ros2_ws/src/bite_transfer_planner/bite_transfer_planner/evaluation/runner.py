"""Running (trial, regime) plans: one plan as a JSON-ready record of raw costs
(:func:`run_plan`), and many of them in a spawn-context process pool whose workers each hold
one BitePlanner (:func:`run_jobs`; Ctrl-C stops the pool and returns what finished).
"""

from __future__ import annotations

import math
import multiprocessing as mp
import os
import signal
import sys
import time

import numpy as np

from bite_transfer_planner.evaluation.stats import METRICS, MOTION_METRICS
from bite_transfer_planner.evaluation.trials import Regime, Trial, build_trial_scene


def run_plan(planner, trial: Trial, regime: Regime, params=None, timeout: float | None = None) -> dict:
    """Plan ``trial`` with ``regime``; a JSON-ready record of raw costs (None where it failed)."""
    from bite_transfer_planner.costs.comfort import ComfortCache
    from bite_transfer_planner.costs.model import Weights
    from bite_transfer_planner.evaluation.motion import MotionMeter
    from bite_transfer_planner.evaluation.path_comfort import path_comfort
    from bite_transfer_planner.pipeline import Status

    rec = {"trial": trial.index, "regime": regime.name, "method": regime.method, "status": "ERROR",
           "message": "", "plan_time": None, "comfort_path": None, "comfort_goal": None,
           "efficiency": None, "distance_cost": None, "total_cost": None, "n_waypoints": None,
           "comfort_length": None, "comfort_time": None, "comfort_samples": None,
           "goals": None, "reached": None, **{k: None for k in MOTION_METRICS}}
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


_PLANNER = None
WORKER_THREADS = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def _init_worker() -> None:
    global _PLANNER
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C
    from bite_transfer_planner.pipeline import BitePlanner

    _PLANNER = BitePlanner()


def _worker(item) -> dict:
    fn, job = item
    return fn(_PLANNER, *job)


def run_jobs(jobs: list, workers: int, desc: str = "plans", progress: bool = True,
             fn=run_plan, sort_key=None) -> tuple[list[dict], bool]:
    """Run jobs as ``fn(planner, *job)`` (default :func:`run_plan` of (trial, regime, params,
    timeout)); (records, interrupted).  ``workers`` <= 1 runs in this process; otherwise a spawn
    pool whose workers each hold one BitePlanner (``fn`` must be a module-level function).
    Records are sorted by ``sort_key`` (default: trial, then regime)."""
    from tqdm import tqdm

    records: list[dict] = []
    interrupted = False
    bar = tqdm(total=len(jobs), desc=desc, unit="plan", file=sys.stderr, disable=not progress,
               dynamic_ncols=True)
    try:
        if workers <= 1 or len(jobs) <= 1:
            from bite_transfer_planner.pipeline import BitePlanner

            with BitePlanner() as planner:
                try:
                    for job in jobs:
                        records.append(fn(planner, *job))
                        bar.update(1)
                except KeyboardInterrupt:
                    interrupted = True
        else:
            ctx = mp.get_context("spawn")
            # One BLAS/OpenMP thread per worker: the workers fill the cores, and idle BLAS threads
            # spinning beside another worker made the learned sampler's small matmuls 8x slower.
            saved = {k: os.environ.get(k) for k in WORKER_THREADS}
            os.environ.update(WORKER_THREADS)
            try:
                pool = ctx.Pool(min(workers, len(jobs)), initializer=_init_worker)
            finally:
                for k, v in saved.items():
                    if v is None:
                        os.environ.pop(k, None)
                    else:
                        os.environ[k] = v
            try:
                for rec in pool.imap_unordered(_worker, [(fn, job) for job in jobs], chunksize=1):
                    records.append(rec)
                    bar.update(1)
                pool.close()
            except KeyboardInterrupt:
                interrupted = True
                pool.terminate()
            except BaseException:
                pool.terminate()
                raise
            finally:
                pool.join()
    finally:
        bar.close()
    records.sort(key=sort_key or (lambda r: (r["trial"], r["regime"])))
    return records, interrupted

