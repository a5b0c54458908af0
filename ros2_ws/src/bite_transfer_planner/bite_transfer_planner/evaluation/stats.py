"""Statistics of the evaluation records: per-trial normalisation (:data:`NORMALISATION`),
per-regime summaries and the checks of Table III's ordering.
"""

from __future__ import annotations

import numpy as np

METRICS = ("comfort_path", "comfort_goal", "efficiency", "comfort_length", "comfort_time", "comfort_exposure")
COMFORT_METRICS = ("comfort_path", "comfort_length", "comfort_time", "comfort_exposure", "comfort_goal")
# how much the arm moves (evaluation.motion): raw only, summarised by median and max as well
MOTION_METRICS = ("joint_travel", "max_joint_excursion", "fork_path", "peak_link_speed_near_face")
METRIC_TITLES = {"comfort_path": "comfort (waypoint mean J_C)", "comfort_goal": "comfort (goal J_C)",
                 "efficiency": "efficiency (goal J_E)",
                 "comfort_length": "comfort (J_C along the motion, length-weighted)",
                 "comfort_time": "comfort (J_C along the motion, time-weighted)",
                 "comfort_exposure": "comfort exposure (J_C integrated over fork travel) [m]"}

NORMALISATION = (
    "Per trial, each metric (comfort_path = mean J_C over the plan's waypoints, comfort_length and "
    "comfort_time = J_C along the densified motion of the food, fork and robot, weighted by fork travel "
    "and by time (evaluation.path_comfort), comfort_exposure = that J_C integrated over fork travel (not divided "
    "by it), comfort_goal = J_C at the goal, efficiency = J_E at the goal) "
    "of each regime is divided by the largest value "
    "of that metric over the regimes evaluated for that trial in this run; values lie in [0, 1], "
    "1 = the worst regime on that trial. Only trials where every regime succeeded are used for the "
    "normalised mean +- std (std with ddof=0). Raw means are over each regime's successful plans.")


def describe(values, spread: bool = False) -> dict:
    """mean, std, n of the values that are not None; with ``spread`` also median and max."""
    v = np.asarray([x for x in values if x is not None], float)
    if v.size == 0:
        return {"mean": None, "std": None, "n": 0, **({"median": None, "max": None} if spread else {})}
    out = {"mean": float(v.mean()), "std": float(v.std()), "n": int(v.size)}
    if spread:
        out.update(median=float(np.median(v)), max=float(v.max()))
    return out


def normalise(records: list[dict], names: list[str]) -> dict:
    """{trial: {regime: {metric: normalised}}} over trials where every regime in ``names``
    succeeded (division by the per-trial maximum over the regimes; 0 when all are 0)."""
    by_trial: dict[int, dict[str, dict]] = {}
    for r in records:
        by_trial.setdefault(r["trial"], {})[r["regime"]] = r
    out = {}
    for t, regs in sorted(by_trial.items()):
        if not all(n in regs and regs[n]["status"] == "SUCCESS" for n in names):
            continue
        out[t] = {n: {} for n in names}
        for m in METRICS:
            if any(regs[n].get(m) is None for n in names):   # a measure these records do not have
                continue
            top = max(regs[n][m] for n in names)
            for n in names:
                out[t][n][m] = float(regs[n][m] / top) if top > 0 else 0.0
    return out


def summarise(records: list[dict], names: list[str], n_trials: int) -> dict:
    """Per regime: success counts, normalised and raw mean/std of every metric, plan time."""
    norm = normalise(records, names)
    summary = {"n_trials": n_trials, "n_complete": len(norm), "regimes": {}}
    for n in names:
        mine = [r for r in records if r["regime"] == n]
        ok = [r for r in mine if r["status"] == "SUCCESS"]
        statuses: dict[str, int] = {}
        for r in mine:
            statuses[r["status"]] = statuses.get(r["status"], 0) + 1
        summary["regimes"][n] = {
            "n_success": len(ok), "n_run": len(mine),
            "success_rate": len(ok) / len(mine) if mine else None,
            "statuses": statuses,
            "normalised": {m: describe([norm[t][n].get(m) for t in norm]) for m in METRICS},
            "raw": {m: describe([r.get(m) for r in ok]) for m in METRICS},
            "motion": {m: describe([r.get(m) for r in ok], spread=True) for m in MOTION_METRICS},
            "plan_time": describe([r["plan_time"] for r in mine]),
        }
    return summary


def paired_test(records: list[dict], a: str, b: str, metrics=COMFORT_METRICS + ("efficiency",)) -> dict:
    """Per metric, regime ``a`` against ``b`` on the trials where both succeeded: n, the median of
    the paired differences a - b (raw), how often a is lower, and the two-sided p-value of the
    Wilcoxon signed-rank test (scipy; None with fewer than 10 pairs or all differences 0)."""
    from scipy.stats import wilcoxon

    by = {}
    for r in records:
        if r["status"] == "SUCCESS" and r["regime"] in (a, b):
            by.setdefault(r["trial"], {})[r["regime"]] = r
    pairs = [v for v in by.values() if a in v and b in v]
    out = {}
    for m in metrics:
        d = np.array([p[a][m] - p[b][m] for p in pairs if p[a].get(m) is not None and p[b].get(m) is not None])
        p_value = None
        if d.size >= 10 and np.any(d != 0):
            p_value = float(wilcoxon(d).pvalue)
        out[m] = {"n": int(d.size), "median_difference": float(np.median(d)) if d.size else None,
                  "a_lower_fraction": float(np.mean(d < 0)) if d.size else None, "p_value": p_value}
    return {"a": a, "b": b, "metrics": out}


def shape_checks(summary: dict) -> dict:
    """Table III's ordering on the normalised means: distance worse than ce in comfort AND
    efficiency; high-comfort lowest comfort; high-efficiency lowest efficiency (each check for
    both comfort metrics; None where a regime is missing or had no complete trial)."""
    regs = summary["regimes"]

    def mean(n, m):
        return regs.get(n, {}).get("normalised", {}).get(m, {}).get("mean")

    def lowest(name, m):
        return all(mean(name, m) <= mean(n, m) for n in regs if n != "fixed" and mean(n, m) is not None)

    out = {}
    for c in COMFORT_METRICS:
        have = mean("distance", c) is not None and mean("ce", c) is not None
        if mean("ce", c) is None and mean("distance", c) is None and mean("high-comfort", c) is None:
            continue   # a measure these records do not have
        out[f"distance_worse_{c}"] = bool(mean("distance", c) > mean("ce", c)) if have else None
        out[f"high_comfort_lowest_{c}"] = None if mean("high-comfort", c) is None else lowest("high-comfort", c)
    e = "efficiency"
    out["distance_worse_efficiency"] = (None if mean("distance", e) is None or mean("ce", e) is None
                                        else bool(mean("distance", e) > mean("ce", e)))
    out["high_efficiency_lowest_efficiency"] = (None if mean("high-efficiency", e) is None
                                                else lowest("high-efficiency", e))
    return out

