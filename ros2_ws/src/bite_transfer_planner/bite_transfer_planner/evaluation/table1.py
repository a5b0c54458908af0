"""Table I: Learned Constraints against Projection sampling (Appendix A, Table I).

``bite-transfer constraints compare --trials 100 --out DIR`` (cli/constraints.py) runs, on the
evaluation's random trials (trials.py), the comfort+efficiency planner (Table II weights) once
with each sampler (``params.sampler``: "projection", Algorithm 1, and "learned", the MLP of
goals/learned.py) and records per (trial, sampler):

* ``sampling_ms``: Algorithm 1's loop until N goals (``params.n_samples``) were accepted;
* ``survivors``: cluster representatives that pass the exact check (of K = ``n_clusters``);
* ``comfort``, ``efficiency``: the raw J_C and J_E of the h-BiRRT plan (Eqs. 13 and 9);
* the check's accuracy on ``n_label`` fresh draws of the planner's D_g against the projection
  label (C0-C2; balanced, on feasible and on infeasible goals), the precision of the accepted
  goals against that label, and ``exact_precision``: the fraction of ``n_exact`` accepted goals
  that pass the exact check (IK, then C0/C1 with fcl), the nearest analogue of the paper's
  "constraint accuracy" (its Projection scores 82 % there, so its label was not the projection).

The projection check is its own label, so its label accuracy and precision are 1 by definition
(measured all the same).  The paper's Table I is in :data:`PAPER_TABLE_I`; its costs are
normalised (over which set is not stated), ours are raw.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from bite_transfer_planner.evaluation.runner import LOST_STATUS, engine_info, run_jobs
from bite_transfer_planner.evaluation.stats import describe
from bite_transfer_planner.evaluation.trials import TABLE_II, Trial, build_trial_scene

SAMPLERS = ("projection", "learned")
# Table I of the paper: (mean, std); sampling in s, accuracy in %, costs normalised.
PAPER_TABLE_I = {
    "learned": {"sampling_s": (0.015, 0.032), "accuracy_pct": (74.0, 13.0), "comfort": (0.63, 0.26),
                "efficiency": (0.56, 0.21)},
    "projection": {"sampling_s": (5.6, 3.5), "accuracy_pct": (82.0, 11.0), "comfort": (0.61, 0.26),
                   "efficiency": (0.54, 0.24)},
}
N_LABEL = 2048   # fresh D_g draws per trial for the label accuracy
N_EXACT = 20     # accepted goals per trial given the exact check


def compare_record(trial: Trial, sampler: str, status: str = "ERROR", message: str = "") -> dict:
    """The record of (trial, sampler) before it is planned: every figure None."""
    return {"trial": trial.index, "food_type": trial.food_type, "sampler": sampler, "status": status,
            "message": message, "sampling_ms": None, "n_candidates": None, "n_samples": None, "survivors": None,
            "clusters": None, "comfort": None, "efficiency": None, "total_cost": None, "plan_time": None,
            "label_pos": None, "label_neg": None, "label_balanced": None, "label_feasible_fraction": None,
            "precision": None, "exact_precision": None}


def lost_compare(job, lost) -> dict:
    """The record of a (trial, sampler, ...) job that never came back (engines.Lost)."""
    return compare_record(job[0], job[1], LOST_STATUS, f"not run: {lost.message} ({lost.attempts} attempts)")


def compare_trial(planner, trial: Trial, sampler: str, params=None, n_label: int = N_LABEL,
                  n_exact: int = N_EXACT) -> dict:
    """One (trial, sampler) record of Table I (see the module docstring); None where it failed."""
    from bite_transfer_planner.costs.model import Weights
    from bite_transfer_planner.goals.learned import make_learned_check
    from bite_transfer_planner.goals.learned_training import accuracy
    from bite_transfer_planner.goals.representatives import goal_distribution
    from bite_transfer_planner.params import PlannerParams

    params = dataclasses.replace(params or PlannerParams(), sampler=sampler)
    rec = compare_record(trial, sampler)
    scene = None
    t0 = time.perf_counter()
    try:
        scene = build_trial_scene(trial, params)
        scene.use_robot(planner.robot)
        res = planner.plan(scene, "ce", weights=Weights(*TABLE_II), seed=trial.seed)
        rec.update(status=res.status.name, message=res.message, plan_time=time.perf_counter() - t0)
        gs = res.goalset
        if gs is not None:
            rec.update(sampling_ms=1e3 * gs.timings["sampling"], n_candidates=gs.sampling.n_candidates,
                       n_samples=gs.sampling.n_goals, survivors=len(gs.goals),
                       clusters=0 if gs.clustering is None else len(gs.clustering.medoid_indices))
        if res.plan is not None:
            rec.update(comfort=float(res.plan.comfort_cost), efficiency=float(res.plan.efficiency_cost),
                       total_cost=float(res.plan.total_cost))
        q0 = scene.robot.home.copy()
        rng = np.random.default_rng(10_000 + trial.seed)
        label = scene.goal_batch_check
        draws = goal_distribution(scene, q0).sample(n_label, rng, scene.T_fork_food)
        truth = label(scene.mouth, scene.food.vertices, scene.food.edges, draws)
        check = label if sampler == "projection" else make_learned_check(scene, params.learned_threshold)
        acc = accuracy(check(scene.mouth, scene.food.vertices, scene.food.edges, draws), truth)
        rec.update(label_pos=acc["pos"], label_neg=acc["neg"], label_balanced=acc["balanced"],
                   label_feasible_fraction=float(truth.mean()))
        if gs is not None and gs.sampling.n_goals:
            goals = gs.sampling.goals
            rec["precision"] = float(label(scene.mouth, scene.food.vertices, scene.food.edges, goals).mean())
            pick = rng.choice(len(goals), min(n_exact, len(goals)), replace=False)
            rec["exact_precision"] = float(np.mean([scene.exact_goal_check(goals[i], q0).ok for i in pick]))
        rec = {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in rec.items()}
    except Exception as exc:  # a failed trial must not stop the comparison
        rec.update(status="ERROR", message=f"{type(exc).__name__}: {exc}", plan_time=time.perf_counter() - t0)
    finally:
        if scene is not None:
            scene.close()
    return rec


FIELDS = ("sampling_ms", "survivors", "comfort", "efficiency", "label_balanced", "label_pos", "label_neg",
          "precision", "exact_precision", "n_candidates")


def summarise(records: list[dict]) -> dict:
    """Per sampler: statistics of every field, over the trials where both samplers planned
    (``paired``) for the costs, and over all trials for the rest; the table1.json summary."""
    ok = {s: {r["trial"] for r in records if r["sampler"] == s and r["status"] == "SUCCESS"} for s in SAMPLERS}
    both = ok["projection"] & ok["learned"]
    out = {"n_paired": len(both)}
    for s in SAMPLERS:
        mine = [r for r in records if r["sampler"] == s]
        paired = [r for r in mine if r["trial"] in both]
        st = {f: describe([r[f] for r in mine], spread=True) for f in FIELDS}
        st["comfort"] = describe([r["comfort"] for r in paired], spread=True)
        st["efficiency"] = describe([r["efficiency"] for r in paired], spread=True)
        st["n_trials"] = len(mine)
        st["n_success"] = len(ok[s])
        # the table1.json contract: medians of time and survivors, means of the raw costs
        st.update(sampling_ms_median=st["sampling_ms"]["median"], survivors_median=st["survivors"]["median"],
                  comfort_mean=st["comfort"]["mean"], efficiency_mean=st["efficiency"]["mean"])
        out[s] = st
    return out


def table1(trials: list[Trial], workers, params=None, progress: bool = True) -> dict:
    """Both samplers on every trial; the table1.json content.
    ``workers``: local processes (an int) or an engines.Engine."""
    t0 = time.perf_counter()
    jobs = [(t, s, params) for t in trials for s in SAMPLERS]
    records, interrupted = run_jobs(jobs, workers, "Table I", progress, fn=compare_trial,
                                    sort_key=lambda r: (r["trial"], r["sampler"]), lost=lost_compare)
    summary = summarise(records)
    res = {"summary": summary, "records": records, "paper_table_i": PAPER_TABLE_I, "interrupted": interrupted,
           "timing": {"wall_s": time.perf_counter() - t0, "plans": len(records), **engine_info(workers)}}
    for s in SAMPLERS:   # the contract keys, at the top of each sampler's entry
        st = summary[s]
        res[s] = {"sampling_ms": st["sampling_ms_median"], "survivors": st["survivors_median"],
                  "comfort": st["comfort_mean"], "efficiency": st["efficiency_mean"]}
    return res


def _f(x, digits=3, scale=1.0) -> str:
    return "–" if x is None else f"{x * scale:.{digits}f}"


def _pm(st: dict, digits=3, scale=1.0) -> str:
    return "–" if st["mean"] is None else f"{_f(st['mean'], digits, scale)} ± {_f(st['std'], digits, scale)}"


def table1_markdown(res: dict, n_clusters: int, n_samples: int) -> str:
    """The side-by-side table (ours and the paper's) as markdown."""
    s, p = res["summary"], PAPER_TABLE_I
    pj, lc = s["projection"], s["learned"]

    def row(name, ours_l, ours_p, paper_l="", paper_p=""):
        return f"| {name} | {ours_l} | {ours_p} | {paper_l} | {paper_p} |"

    def med(st, digits=1):
        return "–" if st["median"] is None else f"{st['median']:.{digits}f} (mean {st['mean']:.{digits}f})"

    lines = [
        f"Table I: Learned Constraints vs. Projection sampling, {s['learned']['n_trials']} random trials "
        f"(comfort+efficiency, Table II weights; {n_samples} goals, K = {n_clusters}). Ours: raw costs; "
        f"costs over the {s['n_paired']} trials where both planned. Paper: 100 trajectories, normalised costs.",
        "",
        "| | Learned (ours) | Projection (ours) | Learned (paper) | Projection (paper) |",
        "|---|---|---|---|---|",
        row(f"sampling per {n_samples} goals [ms], median", med(lc["sampling_ms"]), med(pj["sampling_ms"]),
            f"{p['learned']['sampling_s'][0] * 1e3:.0f} ± {p['learned']['sampling_s'][1] * 1e3:.0f} (mean)",
            f"{p['projection']['sampling_s'][0] * 1e3:.0f} ± {p['projection']['sampling_s'][1] * 1e3:.0f} (mean)"),
        row("candidates drawn, median", med(lc["n_candidates"], 0), med(pj["n_candidates"], 0)),
        row("label accuracy, balanced [%]", _pm(lc["label_balanced"], 1, 100), _pm(pj["label_balanced"], 1, 100)),
        row("label accuracy on feasible goals [%]", _pm(lc["label_pos"], 1, 100), _pm(pj["label_pos"], 1, 100)),
        row("label accuracy on infeasible goals [%]", _pm(lc["label_neg"], 1, 100), _pm(pj["label_neg"], 1, 100)),
        row("precision of accepted goals (label) [%]", _pm(lc["precision"], 1, 100), _pm(pj["precision"], 1, 100)),
        row("accepted goals passing the exact check [%]", _pm(lc["exact_precision"], 1, 100),
            _pm(pj["exact_precision"], 1, 100),
            f"{p['learned']['accuracy_pct'][0]:.0f} ± {p['learned']['accuracy_pct'][1]:.0f} (constraint acc.)",
            f"{p['projection']['accuracy_pct'][0]:.0f} ± {p['projection']['accuracy_pct'][1]:.0f}"),
        row(f"exact-check survivors of K = {n_clusters}, median", med(lc["survivors"]), med(pj["survivors"])),
        row("h-BiRRT comfort J_C", _pm(lc["comfort"]), _pm(pj["comfort"]),
            f"{p['learned']['comfort'][0]} ± {p['learned']['comfort'][1]} (norm.)",
            f"{p['projection']['comfort'][0]} ± {p['projection']['comfort'][1]} (norm.)"),
        row("h-BiRRT efficiency J_E", _pm(lc["efficiency"]), _pm(pj["efficiency"]),
            f"{p['learned']['efficiency'][0]} ± {p['learned']['efficiency'][1]} (norm.)",
            f"{p['projection']['efficiency'][0]} ± {p['projection']['efficiency'][1]} (norm.)"),
        row("plans that succeeded", f"{lc['n_success']} / {lc['n_trials']}", f"{pj['n_success']} / {pj['n_trials']}"),
        "",
        "Label: the projection cascade C0-C2 (Algorithm 1 with the C2 inside fraction), the ground truth the model "
        "is trained on; the projection check is its own label, so its accuracy and precision are 1 by definition. "
        "Exact check: IK reachability, then C0/C1 with python-fcl (the paper's 'constraint accuracy' is most "
        "likely against such a 3D check, since its Projection scores 82 %).",
    ]
    return "\n".join(lines) + "\n"
