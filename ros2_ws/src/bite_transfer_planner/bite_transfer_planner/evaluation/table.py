"""The paper's Table III in simulation: every regime on every trial (:func:`evaluate_table`,
results.json) and the table as Markdown (:func:`table_markdown`, table.md).
"""

from __future__ import annotations

import json
import time

from bite_transfer_planner.evaluation.motion import FACE_RADIUS
from bite_transfer_planner.evaluation.path_comfort import FORK_STEP, JOINT_STEP
from bite_transfer_planner.evaluation.runner import engine_info, run_jobs
from bite_transfer_planner.evaluation.stats import (
    COMFORT_METRICS,
    METRIC_TITLES,
    NORMALISATION,
    paired_test,
    shape_checks,
    summarise,
)
from bite_transfer_planner.evaluation.trials import REGIMES, Regime, Trial

# The paper's Table III (main_icra.tex, label tab:sim_quant): mean, std of the normalised
# "RRT Comfort Cost" and "RRT Efficiency Cost" over 500+ sim trajectories.  The paper does not
# say how it normalises; compare the ordering, not the values.
PAPER_TABLE_III = {
    "ce": {"comfort": (0.65, 0.25), "efficiency": (0.56, 0.20)},
    "high-comfort": {"comfort": (0.62, 0.15), "efficiency": (0.98, 0.13)},
    "high-efficiency": {"comfort": (0.97, 0.22), "efficiency": (0.43, 0.18)},
    "distance": {"comfort": (0.79, 0.21), "efficiency": (0.91, 0.15)},
}


def _pm(s: dict, digits: int = 2) -> str:
    if s is None or s.get("mean") is None:
        return "n/a"
    return f"{s['mean']:.{digits}f} ± {s['std']:.{digits}f}"


def _mm(s: dict | None, digits: int = 2, with_max: bool = True) -> str:
    if not s or s.get("median") is None:
        return "n/a"
    return f"{s['median']:.{digits}f}" + (f" ({s['max']:.{digits}f})" if with_max else "")


def _weights_text(reg: Regime) -> str:
    if reg.weights is None:
        return "-"
    return "(" + ", ".join(f"{w:g}" for w in reg.weights) + ")"


def _p(x) -> str:
    return "n/a" if x is None else (f"{x:.1e}" if x < 1e-3 else f"{x:.3f}")


def comfort_markdown(summary: dict, regimes: list[Regime], paired: dict | None = None) -> list[str]:
    """The section on the three comfort measures (raw J_C, mean ± std) and the paired test."""
    lines = ["", f"Comfort of the motion (raw J_C, successful plans): the waypoint mean, then J_C along the plan "
             f"densified to {FORK_STEP * 100:g} cm of fork travel and {JOINT_STEP:g} rad of joint motion (food, fork "
             "and every link; evaluation.path_comfort), weighted by fork travel and by time, integrated over fork "
             "travel (the exposure: a mean falls when travel is added where J_C is low, the exposure does not), "
             "and at the goal.", "",
             "| regime | " + " | ".join(METRIC_TITLES[m] for m in COMFORT_METRICS) + " |",
             "|---|" + "---|" * len(COMFORT_METRICS)]
    for reg in regimes:
        raw = summary["regimes"][reg.name]["raw"]
        lines.append(f"| {reg.label} | " + " | ".join(_pm(raw.get(m), 4) for m in COMFORT_METRICS) + " |")
    if paired and paired.get("metrics"):
        a, b = REGIMES[paired["a"]].label, REGIMES[paired["b"]].label
        lines += ["", f"Paired by trial, {a} minus {b} (raw; Wilcoxon signed-rank, two-sided):", "",
                  f"| metric | pairs | median difference | {a} lower | p |", "|---|---|---|---|---|"]
        for m, st in paired["metrics"].items():
            med = "n/a" if st["median_difference"] is None else f"{st['median_difference']:+.4f}"
            low = "n/a" if st["a_lower_fraction"] is None else f"{100 * st['a_lower_fraction']:.0f} %"
            lines.append(f"| {METRIC_TITLES.get(m, m)} | {st['n']} | {med} | {low} | {_p(st['p_value'])} |")
    return lines


def table_markdown(summary: dict, regimes: list[Regime], checks: dict | None = None,
                   paired: dict | None = None) -> str:
    """Table III as Markdown: rows = regimes; normalised mean ± std, raw mean ± std, successes."""
    lines = [f"# Table III (simulation): {summary['n_complete']} of {summary['n_trials']} trials with every "
             "regime successful", "",
             f"Normalisation: {NORMALISATION}", "",
             "| regime | weights (β_E, β_C, γ_C) | success | comfort, path (norm.) | comfort, goal (norm.) "
             "| efficiency (norm.) | comfort, path (raw J_C) | comfort, goal (raw J_C) | efficiency (raw J_E) "
             "| plan time [s] |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for reg in regimes:
        s = summary["regimes"][reg.name]
        nrm, raw = s["normalised"], s["raw"]
        lines.append(f"| {reg.label} | {_weights_text(reg)} | {s['n_success']}/{s['n_run']} | "
                     f"{_pm(nrm['comfort_path'])} | {_pm(nrm['comfort_goal'])} | {_pm(nrm['efficiency'])} | "
                     f"{_pm(raw['comfort_path'], 3)} | {_pm(raw['comfort_goal'], 3)} | "
                     f"{_pm(raw['efficiency'], 3)} | {_pm(s['plan_time'])} |")
    lines += comfort_markdown(summary, regimes, paired)
    lines += ["", "How much the arm moves (evaluation.motion; successful plans): joint travel = sum of |dq| over the "
              "7 joints, excursion = the largest range of one joint, link speed = the fastest robot surface point "
              f"within {FACE_RADIUS:g} m of the mouth.", "",
              "| regime | joint travel, median (max) [rad] | largest joint excursion, median (max) [rad] "
              "| fork path, median [m] | peak link speed near the face, median (max) [m/s] |",
              "|---|---|---|---|---|"]
    for reg in regimes:
        mo = summary["regimes"][reg.name].get("motion", {})
        lines.append(f"| {reg.label} | {_mm(mo.get('joint_travel'))} | {_mm(mo.get('max_joint_excursion'))} | "
                     f"{_mm(mo.get('fork_path'), with_max=False)} | {_mm(mo.get('peak_link_speed_near_face'), 3)} |")
    lines += ["", "Paper, Table III (normalisation not stated in the paper):", "",
              "| regime | comfort | efficiency |", "|---|---|---|"]
    for name, vals in PAPER_TABLE_III.items():
        c, e = vals["comfort"], vals["efficiency"]
        lines.append(f"| {REGIMES[name].label} | {c[0]:.2f} ± {c[1]:.2f} | {e[0]:.2f} ± {e[1]:.2f} |")
    if checks:
        lines += ["", "Table III's shape (on the normalised means):", ""]
        lines += [f"- {k}: {v}" for k, v in checks.items()]
    return "\n".join(lines) + "\n"


def write_json(path: str, obj) -> None:
    """``obj`` as indented JSON; NaN or infinity is an error (write None instead)."""
    with open(path, "w") as f:
        json.dump(obj, f, indent=1, allow_nan=False)


def evaluate_table(trials: list[Trial], regimes: list[Regime], workers, params=None,
                   timeout: float | None = None, progress: bool = True) -> dict:
    """Run every regime on every trial; the results.json content (records, summary, ...).
    ``workers``: local processes (an int) or an engines.Engine."""
    t0 = time.perf_counter()
    jobs = [(t, r, params, timeout) for t in trials for r in regimes]
    records, interrupted = run_jobs(jobs, workers, "Table III", progress)
    wall = time.perf_counter() - t0
    names = [r.name for r in regimes]
    summary = summarise(records, names, len(trials))
    paired = paired_test(records, "ce", "distance") if {"ce", "distance"} <= set(names) else None
    done = len({r["trial"] for r in records})
    return {"normalisation": NORMALISATION, "regimes": [r.to_dict() for r in regimes],
            "trials": [t.to_dict() for t in trials], "records": records, "summary": summary,
            "shape_checks": shape_checks(summary), "paper_table_iii": PAPER_TABLE_III, "paired": paired,
            "interrupted": interrupted,
            "timing": {"wall_s": wall, "plans": len(records), "plans_per_s": len(records) / wall if wall else None,
                       "trials_per_s": done / wall if wall else None, **engine_info(workers)}}

