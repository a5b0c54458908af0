"""Simulation evaluation: the paper's Table III and the trade-off sweep of Fig. 3 (left)
(Appendix D "Simulation Experiments").

    bite-transfer evaluate --trials 500 --out DIR            # Table III -> DIR/table.md, results.json
    bite-transfer evaluate --trials 0 --sweep --out DIR      # Fig. 3 left -> DIR/sweep.json, sweep.png
    python -m bite_transfer_planner.evaluate ...             # the same, standalone

Trials (:func:`make_trials`, a seeded numpy Generator, reproducible from ``--seed``): the food
type uniform over ``FOOD_TYPES``; per-axis scale uniform in ``SCALE_RANGE`` (default sizes of
geometry/foods.py times the scale); the pose on the fork is a preset from ``PRESETS`` (uniform)
composed with an extra rotation about the tine tips (the fork_tip origin): yaw about the tines
uniform in +-``MAX_EXTRA_DEG`` and tilts about fork x and y uniform in +-``MAX_EXTRA_DEG``/2;
then the food is moved along the tines so that the tips are inside it, 3 mm short of its far
side (:func:`skewer`; the presets alone can leave the tips outside a non-uniformly scaled food).  Every
trial has its own planner seed; all regimes of a trial share it (so they share the goal set).

Regimes (:data:`REGIMES`; weights (beta_E, beta_C, gamma_C), Eqs. 11-15):

==================  ==========  =================  =========================================
name                method      weights            Table III column
==================  ==========  =================  =========================================
ce                  ce          (1, 10, 10)        beta_C-, gamma_C-, beta_E- (Table II)
high-comfort        ce          (0.1, 50, 50)      beta_C up, gamma_C up, beta_E down
high-efficiency     ce          (10, 1, 1)         beta_C down, gamma_C down, beta_E up
distance            distance    (none)             Dist-Only
fixed (optional)    fixed       (none)             not in Table III (the user study's baseline)
==================  ==========  =================  =========================================

Reported costs per successful plan: comfort_path = mean J_C (Eq. 13) over the plan's
waypoints (the trajectory's comfort, evaluated with a ComfortCache of the trial's scene),
comfort_goal = J_C at the goal, efficiency = J_E (Eq. 9) at the goal.

Normalisation (:data:`NORMALISATION`): per trial, each metric of each regime is divided by the
largest value of that metric over the regimes evaluated in the same run for that trial, so
every normalised value lies in [0, 1] (1 = the worst regime on that trial) and trials with
different foods weigh the same.  Only trials on which every regime succeeded enter the
normalised statistics; raw means are over each regime's own successful plans.  Note that the
normalised numbers therefore depend on which regimes were run together (``--regimes``).
The sweep normalises the same way over all its weight settings (grid, Table II, distance).

Parallelism: a spawn-context multiprocessing pool; each worker process builds one BitePlanner
(one pybullet client) in its initializer and reuses it for all its plans; one job is one
(trial, regime) plan.  Progress is a tqdm bar on stderr.  Ctrl-C stops the pool, writes what
finished (marked ``"interrupted": true``) and exits with 130.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import multiprocessing as mp
import os
import signal
import sys
import time
from dataclasses import dataclass

import numpy as np
from bite_transfer_core.geometry.foods import FOOD_TYPES

SCALE_RANGE = (0.7, 1.3)  # per-axis scale of the food, uniform
MAX_EXTRA_DEG = 20.0      # [deg] extra rotation on the fork: yaw +-20 about the tines, tilts +-10
TABLE_II = (1.0, 10.0, 10.0)  # (beta_E, beta_C, gamma_C), Table II

METRICS = ("comfort_path", "comfort_goal", "efficiency")
METRIC_TITLES = {"comfort_path": "comfort (path mean J_C)", "comfort_goal": "comfort (goal J_C)",
                 "efficiency": "efficiency (goal J_E)"}

NORMALISATION = (
    "Per trial, each metric (comfort_path = mean J_C over the plan's waypoints, comfort_goal = "
    "J_C at the goal, efficiency = J_E at the goal) of each regime is divided by the largest value "
    "of that metric over the regimes evaluated for that trial in this run; values lie in [0, 1], "
    "1 = the worst regime on that trial. Only trials where every regime succeeded are used for the "
    "normalised mean +- std (std with ddof=0). Raw means are over each regime's successful plans.")

# The paper's Table III (main_icra.tex, label tab:sim_quant): mean, std of the normalised
# "RRT Comfort Cost" and "RRT Efficiency Cost" over 500+ sim trajectories.  The paper does not
# say how it normalises; compare the ordering, not the values.
PAPER_TABLE_III = {
    "ce": {"comfort": (0.65, 0.25), "efficiency": (0.56, 0.20)},
    "high-comfort": {"comfort": (0.62, 0.15), "efficiency": (0.98, 0.13)},
    "high-efficiency": {"comfort": (0.97, 0.22), "efficiency": (0.43, 0.18)},
    "distance": {"comfort": (0.79, 0.21), "efficiency": (0.91, 0.15)},
}


@dataclass(frozen=True)
class Regime:
    """A planner configuration: ``method`` and weights (beta_E, beta_C, gamma_C) or None."""

    name: str
    method: str
    weights: tuple | None
    label: str

    def to_dict(self) -> dict:
        return {"name": self.name, "method": self.method, "label": self.label,
                "weights": None if self.weights is None else dict(zip(("beta_e", "beta_c", "gamma_c"),
                                                                       self.weights))}


REGIMES = {
    "ce": Regime("ce", "ce", TABLE_II, "comfort+efficiency (Table II)"),
    "high-comfort": Regime("high-comfort", "ce", (0.1, 50.0, 50.0), "high comfort"),
    "high-efficiency": Regime("high-efficiency", "ce", (10.0, 1.0, 1.0), "high efficiency"),
    "distance": Regime("distance", "distance", None, "distance only"),
    "fixed": Regime("fixed", "fixed", None, "fixed pose"),
}
DEFAULT_REGIMES = ("ce", "high-comfort", "high-efficiency", "distance")


# ----------------------------------------------------------------------------- trials
@dataclass(frozen=True)
class Trial:
    """One random scene: food type, per-axis scale, preset, extra rotation about the tine tips
    as Euler angles (yaw about fork z, tilts about fork x and y) [deg], planner seed."""

    index: int
    food_type: str
    scale: tuple
    preset: str
    extra_deg: tuple  # (about fork x, about fork y, about fork z) [deg]
    seed: int

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def make_trials(n: int, seed: int = 0, scale_range=SCALE_RANGE, max_extra_deg: float = MAX_EXTRA_DEG) -> list[Trial]:
    """``n`` random trials, reproducible from ``seed`` (the first k trials do not depend on n)."""
    from bite_transfer_planner.scene import PRESETS

    if n < 0:
        raise ValueError(f"trials: must be non-negative, got {n}")
    rng = np.random.default_rng(seed)
    trials = []
    for i in range(n):
        food = FOOD_TYPES[int(rng.integers(len(FOOD_TYPES)))]
        scale = tuple(float(s) for s in rng.uniform(*scale_range, size=3))
        preset = PRESETS[int(rng.integers(len(PRESETS)))]
        tilt = rng.uniform(-0.5, 0.5, size=2) * max_extra_deg
        yaw = rng.uniform(-1.0, 1.0) * max_extra_deg
        extra = (float(tilt[0]), float(tilt[1]), float(yaw))
        trials.append(Trial(i, food, scale, preset, extra, int(rng.integers(2**31 - 1))))
    return trials


def extra_rotation(extra_deg) -> np.ndarray:
    """(3, 3) rotation Rz(yaw) @ Ry(tilt_y) @ Rx(tilt_x) in the fork_tip frame."""
    from bite_transfer_core.transforms import axis_angle_to_matrix

    ax, ay, az = (math.radians(a) for a in extra_deg)
    rx = axis_angle_to_matrix(np.array([1.0, 0.0, 0.0]), ax)
    ry = axis_angle_to_matrix(np.array([0.0, 1.0, 0.0]), ay)
    rz = axis_angle_to_matrix(np.array([0.0, 0.0, 1.0]), az)
    return rz @ ry @ rx


def line_mesh_hits(vertices: np.ndarray, faces: np.ndarray, origin, direction) -> np.ndarray:
    """Sorted parameters t of the crossings of the line origin + t * direction with the triangle
    mesh (vertices (V, 3), faces (F, 3)); Moller-Trumbore over all triangles (numpy)."""
    tri = np.asarray(vertices, float)[np.asarray(faces)]
    d = np.asarray(direction, float)
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    h = np.cross(d, e2)
    a = np.einsum("ij,ij->i", e1, h)
    ok = np.abs(a) > 1e-14
    f = np.where(ok, 1.0 / np.where(ok, a, 1.0), 0.0)
    s = np.asarray(origin, float) - tri[:, 0]
    u = f * np.einsum("ij,ij->i", s, h)
    q = np.cross(s, e1)
    v = f * (q @ d)
    t = f * np.einsum("ij,ij->i", e2, q)
    hit = ok & (u >= -1e-12) & (v >= -1e-12) & (u + v <= 1 + 1e-12)
    return np.unique(np.round(t[hit], 12))


SKEWER_MARGIN = 0.003  # [m] the tine tips stop this far short of the food's far side (as the presets)


def skewer(food, T_fork_food: np.ndarray, margin: float = SKEWER_MARGIN) -> np.ndarray:
    """T_fork_food moved along the tines (fork z) so that the tine tips (the fork_tip origin)
    lie inside the food, ``margin`` short of where the tine line leaves it (or at the middle of
    the pierced stretch when that is shorter than 2 margins).  Needed after scaling and extra
    rotations: the presets set the depth from one extent only."""
    t = np.array(T_fork_food, float)
    r = t[:3, :3]
    tip = r.T @ (-t[:3, 3])  # the tips in the food frame
    axis = r.T[:, 2]         # the tine direction (fork +z) in the food frame
    hits = line_mesh_hits(food.vertices, food.faces, tip, axis)
    if len(hits) < 2:
        return t
    pairs = [(hits[i], hits[i + 1]) for i in range(0, len(hits) - 1, 2)]  # inside stretches
    enter, leave = min(pairs, key=lambda p: 0.0 if p[0] <= 0.0 <= p[1] else min(abs(p[0]), abs(p[1])))
    target = leave - margin if leave - enter > 2 * margin else 0.5 * (enter + leave)
    t[2, 3] -= target  # the food moved by -target along fork z: the tips at tip + target * axis
    return t


def build_trial_scene(trial: Trial, params=None):
    """The trial's Scene: the preset pose on the fork rotated about the tine tips (the fork_tip
    origin) by the trial's extra rotation, then moved along the tines (:func:`skewer`) so the
    tips are inside the food."""
    from bite_transfer_planner.scene import Scene

    base = Scene.build(trial.food_type, trial.preset, scale=tuple(trial.scale), params=params)
    t = np.eye(4)
    t[:3, :3] = extra_rotation(trial.extra_deg)
    return dataclasses.replace(base, T_fork_food=skewer(base.food, t @ base.T_fork_food))


# ----------------------------------------------------------------------------- one plan
def run_plan(planner, trial: Trial, regime: Regime, params=None, timeout: float | None = None) -> dict:
    """Plan ``trial`` with ``regime``; a JSON-ready record of raw costs (None where it failed)."""
    from bite_transfer_planner.costs.comfort import ComfortCache
    from bite_transfer_planner.pipeline import Status, Weights

    rec = {"trial": trial.index, "regime": regime.name, "method": regime.method, "status": "ERROR",
           "message": "", "plan_time": None, "comfort_path": None, "comfort_goal": None,
           "efficiency": None, "distance_cost": None, "total_cost": None, "n_waypoints": None,
           "goals": None, "reached": None}
    t0 = time.perf_counter()
    scene = None
    try:
        scene = build_trial_scene(trial, params)
        scene.use_robot(planner.robot)
        weights = Weights(*regime.weights) if regime.weights is not None else None
        res = planner.plan(scene, regime.method, weights=weights, seed=trial.seed, timeout=timeout)
        rec.update(status=res.status, message=res.message, plan_time=time.perf_counter() - t0)
        rec["goals"] = res.stats.get("goals")
        rec["reached"] = res.stats.get("reached")
        if res.status == Status.SUCCESS and res.plan is not None:
            plan = res.plan
            cache = ComfortCache(scene)
            try:
                path = [cache.cost(t, q) for t, q in zip(plan.food_poses, plan.joints)]
            finally:
                cache.close()
            rec.update(comfort_path=float(np.mean(path)), comfort_goal=float(plan.comfort_cost),
                       efficiency=float(plan.efficiency_cost), distance_cost=float(plan.distance_cost),
                       total_cost=float(plan.total_cost), n_waypoints=len(plan.joints))
            if not all(math.isfinite(rec[k]) for k in METRICS):
                rec.update(status="ERROR", message="non-finite cost")
    except Exception as exc:  # a failed trial must not stop the evaluation
        rec.update(status="ERROR", message=f"{type(exc).__name__}: {exc}", plan_time=time.perf_counter() - t0)
    finally:
        if scene is not None:
            scene.close()
    return rec


# ----------------------------------------------------------------------------- workers
_PLANNER = None


def _init_worker() -> None:
    global _PLANNER
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C
    from bite_transfer_planner.pipeline import BitePlanner

    _PLANNER = BitePlanner()


def _worker(job) -> dict:
    trial, regime, params, timeout = job
    return run_plan(_PLANNER, trial, regime, params, timeout)


def run_jobs(jobs: list, workers: int, desc: str = "plans", progress: bool = True) -> tuple[list[dict], bool]:
    """Run (trial, regime, params, timeout) jobs; (records, interrupted).  ``workers`` <= 1 runs
    in this process; otherwise a spawn pool whose workers each hold one BitePlanner."""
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
                    for trial, regime, params, timeout in jobs:
                        records.append(run_plan(planner, trial, regime, params, timeout))
                        bar.update(1)
                except KeyboardInterrupt:
                    interrupted = True
        else:
            ctx = mp.get_context("spawn")
            pool = ctx.Pool(min(workers, len(jobs)), initializer=_init_worker)
            try:
                for rec in pool.imap_unordered(_worker, jobs, chunksize=1):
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
    records.sort(key=lambda r: (r["trial"], r["regime"]))
    return records, interrupted


# ----------------------------------------------------------------------------- statistics
def _stats(values) -> dict:
    v = np.asarray([x for x in values if x is not None], float)
    if v.size == 0:
        return {"mean": None, "std": None, "n": 0}
    return {"mean": float(v.mean()), "std": float(v.std()), "n": int(v.size)}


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
            "normalised": {m: _stats([norm[t][n][m] for t in norm]) for m in METRICS},
            "raw": {m: _stats([r[m] for r in ok]) for m in METRICS},
            "plan_time": _stats([r["plan_time"] for r in mine]),
        }
    return summary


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
    for c in ("comfort_path", "comfort_goal"):
        have = mean("distance", c) is not None and mean("ce", c) is not None
        out[f"distance_worse_{c}"] = bool(mean("distance", c) > mean("ce", c)) if have else None
        out[f"high_comfort_lowest_{c}"] = None if mean("high-comfort", c) is None else lowest("high-comfort", c)
    e = "efficiency"
    out["distance_worse_efficiency"] = (None if mean("distance", e) is None or mean("ce", e) is None
                                        else bool(mean("distance", e) > mean("ce", e)))
    out["high_efficiency_lowest_efficiency"] = (None if mean("high-efficiency", e) is None
                                                else lowest("high-efficiency", e))
    return out


# ----------------------------------------------------------------------------- output
def _pm(s: dict, digits: int = 2) -> str:
    if s is None or s.get("mean") is None:
        return "n/a"
    return f"{s['mean']:.{digits}f} ± {s['std']:.{digits}f}"


def _weights_text(reg: Regime) -> str:
    if reg.weights is None:
        return "-"
    return "(" + ", ".join(f"{w:g}" for w in reg.weights) + ")"


def table_markdown(summary: dict, regimes: list[Regime], checks: dict | None = None) -> str:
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
    lines += ["", "Paper, Table III (normalisation not stated in the paper):", "",
              "| regime | comfort | efficiency |", "|---|---|---|"]
    for name, vals in PAPER_TABLE_III.items():
        c, e = vals["comfort"], vals["efficiency"]
        lines.append(f"| {REGIMES[name].label} | {c[0]:.2f} ± {c[1]:.2f} | {e[0]:.2f} ± {e[1]:.2f} |")
    if checks:
        lines += ["", "Table III's shape (on the normalised means):", ""]
        lines += [f"- {k}: {v}" for k, v in checks.items()]
    return "\n".join(lines) + "\n"


def _write_json(path: str, obj) -> None:
    with open(path, "w") as f:
        json.dump(obj, f, indent=1, allow_nan=False)


# ----------------------------------------------------------------------------- Table III
def evaluate_table(trials: list[Trial], regimes: list[Regime], workers: int, params=None,
                   timeout: float | None = None, progress: bool = True) -> dict:
    """Run every regime on every trial; the results.json content (records, summary, ...)."""
    t0 = time.perf_counter()
    jobs = [(t, r, params, timeout) for t in trials for r in regimes]
    records, interrupted = run_jobs(jobs, workers, "Table III", progress)
    wall = time.perf_counter() - t0
    names = [r.name for r in regimes]
    summary = summarise(records, names, len(trials))
    done = len({r["trial"] for r in records})
    return {"normalisation": NORMALISATION, "regimes": [r.to_dict() for r in regimes],
            "trials": [t.to_dict() for t in trials], "records": records, "summary": summary,
            "shape_checks": shape_checks(summary), "paper_table_iii": PAPER_TABLE_III,
            "interrupted": interrupted,
            "timing": {"wall_s": wall, "plans": len(records), "plans_per_s": len(records) / wall if wall else None,
                       "trials_per_s": done / wall if wall else None, "workers": workers}}


# ----------------------------------------------------------------------------- sweep (Fig. 3 left)
def parse_grid(text: str) -> tuple[int, int]:
    """'NCxNE' (or 'N' for NxN): NC comfort weights (beta_C = gamma_C) x NE efficiency weights."""
    parts = str(text).lower().split("x")
    try:
        vals = [int(p) for p in parts]
    except ValueError:
        raise ValueError(f"sweep-grid: expected NCxNE or N, got {text!r}") from None
    if len(vals) == 1:
        vals = vals * 2
    if len(vals) != 2 or min(vals) < 1:
        raise ValueError(f"sweep-grid: expected NCxNE or N with positive sizes, got {text!r}")
    return vals[0], vals[1]


def sweep_regimes(n_comfort: int, n_efficiency: int) -> list[Regime]:
    """beta_C = gamma_C log-spaced in [1, 100] (Table II's 10 when one value), beta_E log-spaced in
    [0.1, 10] (Table II's 1 when one value); plus Table II (if not on the grid) and distance only."""
    bc = [TABLE_II[1]] if n_comfort == 1 else np.geomspace(1.0, 100.0, n_comfort)
    be = [TABLE_II[0]] if n_efficiency == 1 else np.geomspace(0.1, 10.0, n_efficiency)
    out = []
    for c in bc:
        for e in be:
            w = (float(round(e, 6)), float(round(c, 6)), float(round(c, 6)))
            out.append(Regime(f"w_{w[0]:g}_{w[1]:g}", "ce", w, f"β_E={w[0]:g}, β_C=γ_C={w[1]:g}"))
    if not any(r.weights == TABLE_II for r in out):
        out.append(Regime("w_table2", "ce", TABLE_II, "Table II"))
    out.append(REGIMES["distance"])
    return out


def evaluate_sweep(trials: list[Trial], n_comfort: int, n_efficiency: int, workers: int, params=None,
                   timeout: float | None = None, progress: bool = True) -> dict:
    """The trade-off over a grid of weights: per weight setting the normalised means (sweep.json)."""
    regimes = sweep_regimes(n_comfort, n_efficiency)
    t0 = time.perf_counter()
    jobs = [(t, r, params, timeout) for t in trials for r in regimes]
    records, interrupted = run_jobs(jobs, workers, "sweep", progress)
    wall = time.perf_counter() - t0
    summary = summarise(records, [r.name for r in regimes], len(trials))
    points = []
    for r in regimes:
        s = summary["regimes"][r.name]
        points.append({**r.to_dict(), "table_ii": r.weights == TABLE_II,
                       "ratio": None if r.weights is None else r.weights[1] / r.weights[0],
                       "n_success": s["n_success"],
                       **{f"{m}_norm": s["normalised"][m]["mean"] for m in METRICS},
                       **{f"{m}_norm_std": s["normalised"][m]["std"] for m in METRICS},
                       **{f"{m}_raw": s["raw"][m]["mean"] for m in METRICS}})
    return {"normalisation": NORMALISATION.replace("the regimes", "the sweep's weight settings"),
            "grid": {"n_comfort": n_comfort, "n_efficiency": n_efficiency}, "points": points,
            "trials": [t.to_dict() for t in trials], "records": records, "summary": summary,
            "interrupted": interrupted,
            "timing": {"wall_s": wall, "plans": len(records), "plans_per_s": len(records) / wall if wall else None}}


def plot_sweep(sweep: dict, path: str, comfort_metric: str = "comfort_path") -> None:
    """Fig. 3 (left): mean normalised comfort vs efficiency per weight setting; teal = high
    beta_C/beta_E, orange = low; Table II green; distance only a black cross."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import LinearSegmentedColormap, LogNorm

    cmap = LinearSegmentedColormap.from_list("orange_teal", ["#f28e2b", "#76b7b2", "#1b7f7a"])
    pts = [p for p in sweep["points"] if p[f"{comfort_metric}_norm"] is not None]
    grid = [p for p in pts if p["weights"] is not None]
    fig, ax = plt.subplots(figsize=(5.2, 4.2), dpi=120)
    if grid:
        ratios = np.array([p["ratio"] for p in grid])
        lo, hi = float(ratios.min()), float(ratios.max())
        norm = LogNorm(vmin=lo / 1.01, vmax=hi * 1.01) if hi > lo else LogNorm(vmin=lo / 2, vmax=lo * 2)
        sc = ax.scatter([p[f"{comfort_metric}_norm"] for p in grid], [p["efficiency_norm"] for p in grid],
                        c=ratios, cmap=cmap, norm=norm, s=60, edgecolors="k", linewidths=0.4, zorder=3)
        fig.colorbar(sc, ax=ax, label="β_C / β_E (comfort : efficiency)")
        for p in grid:
            if p["table_ii"]:
                ax.scatter([p[f"{comfort_metric}_norm"]], [p["efficiency_norm"]], s=160, facecolors="none",
                           edgecolors="#2ca02c", linewidths=2.5, zorder=4, label="Table II weights")
                ax.scatter([p[f"{comfort_metric}_norm"]], [p["efficiency_norm"]], s=60, c="#2ca02c", zorder=5)
    for p in pts:
        if p["weights"] is None:
            ax.scatter([p[f"{comfort_metric}_norm"]], [p["efficiency_norm"]], marker="X", s=90, c="k",
                       zorder=4, label="distance only")
    ax.set_xlabel(f"mean normalised {METRIC_TITLES[comfort_metric]}")
    ax.set_ylabel("mean normalised efficiency cost (goal J_E)")
    n = sweep["summary"]["n_complete"]
    ax.set_title(f"Comfort / efficiency trade-off ({n} trials)")
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


# ----------------------------------------------------------------------------- fixed vs ce
def fixed_vs_ce(presets=("vertical", "yaw"), seeds=(0, 1, 2), food_type: str = "carrot", planner=None,
                params=None, timeout: float | None = None) -> dict:
    """{method: {preset: mean total cost}} for methods "ce" and "fixed", both evaluated with the
    comfort+efficiency cost model at Table II weights (hbirrt.evaluate_plan); NaN where no seed
    succeeded.  Runs in this process (one BitePlanner, created here unless given)."""
    from bite_transfer_planner.costs.comfort import ComfortCache
    from bite_transfer_planner.costs.model import CostModel
    from bite_transfer_planner.pipeline import BitePlanner, Status, Weights, evaluate_plan
    from bite_transfer_planner.scene import Scene

    own = planner is None
    planner = planner or BitePlanner()
    out: dict[str, dict[str, float]] = {"ce": {}, "fixed": {}}
    try:
        for preset in presets:
            costs: dict[str, list[float]] = {"ce": [], "fixed": []}
            for seed in seeds:
                scene = Scene.build(food_type, preset, params=params)
                try:
                    scene.use_robot(planner.robot)
                    model = CostModel.for_method("ce", scene.params, Weights(*TABLE_II))
                    for method in ("ce", "fixed"):
                        res = planner.plan(scene, method, weights=Weights(*TABLE_II), seed=int(seed),
                                           timeout=timeout)
                        if res.status != Status.SUCCESS or res.plan is None:
                            continue
                        cache = ComfortCache(scene)
                        try:
                            costs[method].append(float(evaluate_plan(res.plan, model, cache)))
                        finally:
                            cache.close()
                finally:
                    scene.close()
            for method, vals in costs.items():
                out[method][preset] = float(np.mean(vals)) if vals else float("nan")
    finally:
        if own:
            planner.close()
    return out


# ----------------------------------------------------------------------------- CLI
def add_arguments(p: argparse.ArgumentParser) -> None:
    """The ``bite-transfer evaluate`` options."""
    p.add_argument("--trials", type=int, default=500, help="random trials for Table III (0: skip the table)")
    p.add_argument("--out", default="eval_out", help="output folder (table.md, results.json, sweep.*)")
    p.add_argument("--seed", type=int, default=0, help="seed of the trial generator")
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="parallel worker processes")
    p.add_argument("--regimes", default=",".join(DEFAULT_REGIMES),
                   help=f"comma-separated regimes for the table: {', '.join(REGIMES)}")
    p.add_argument("--timeout", type=float, default=None, help="[s] planning budget per plan (default rrt_timeout)")
    p.add_argument("--sweep", action="store_true", help="also run the weight sweep (Fig. 3 left)")
    p.add_argument("--sweep-grid", default="3x3",
                   help="NCxNE: NC values of beta_C = gamma_C in [1, 100] x NE of beta_E in [0.1, 10]")
    p.add_argument("--sweep-trials", type=int, default=10, help="random trials for the sweep")
    p.add_argument("--fixed-vs-ce", action="store_true",
                   help="also compare fixed pose and ce on the vertical and yaw carrot (fixed_vs_ce.json)")
    p.add_argument("--fixed-seeds", type=int, default=3, help="seeds per preset for --fixed-vs-ce")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def main_from_args(args) -> int:
    """Run what ``args`` asks; 0 on success, 1 if nothing succeeded, 130 if interrupted."""
    names = [n.strip() for n in str(args.regimes).split(",") if n.strip()]
    unknown = [n for n in names if n not in REGIMES]
    if unknown or not names:
        raise ValueError(f"regimes: unknown {unknown or names!r}, expected some of {', '.join(REGIMES)}")
    if args.workers < 1:
        raise ValueError(f"workers: must be at least 1, got {args.workers}")
    if args.trials < 0 or args.sweep_trials < 0:
        raise ValueError("trials/sweep-trials: must be non-negative")
    if args.timeout is not None and not (math.isfinite(args.timeout) and args.timeout > 0):
        raise ValueError(f"timeout: must be positive, got {args.timeout}")
    grid = parse_grid(args.sweep_grid)
    regimes = [REGIMES[n] for n in names]
    os.makedirs(args.out, exist_ok=True)
    progress = not args.no_progress
    params_text = {k: v for k, v in vars(args).items() if k != "func" and isinstance(v, (int, float, str, bool))}
    params_text.update(scale_range=list(SCALE_RANGE), max_extra_deg=MAX_EXTRA_DEG)
    status = 0
    interrupted = False
    if args.trials > 0:
        res = evaluate_table(make_trials(args.trials, args.seed), regimes, args.workers, timeout=args.timeout,
                             progress=progress)
        res["parameters"] = params_text
        md = table_markdown(res["summary"], regimes, res["shape_checks"])
        with open(os.path.join(args.out, "table.md"), "w") as f:
            f.write(md)
        _write_json(os.path.join(args.out, "results.json"), res)
        print(md)
        tm = res["timing"]
        print(f"{tm['plans']} plans in {tm['wall_s']:.1f} s with {args.workers} workers "
              f"({tm['plans_per_s']:.2f} plans/s, {tm['trials_per_s']:.3f} trials/s); "
              f"wrote {args.out}/table.md and results.json")
        interrupted |= res["interrupted"]
        if res["summary"]["n_complete"] == 0:
            print("bite-transfer evaluate: no trial had every regime succeed", file=sys.stderr)
            status = 1
    if args.sweep and not interrupted and args.sweep_trials > 0:
        sw = evaluate_sweep(make_trials(args.sweep_trials, args.seed), *grid, args.workers, timeout=args.timeout,
                            progress=progress)
        sw["parameters"] = params_text
        _write_json(os.path.join(args.out, "sweep.json"), sw)
        plot_sweep(sw, os.path.join(args.out, "sweep.png"))
        print(f"sweep: {len(sw['points'])} weight settings x {args.sweep_trials} trials "
              f"({sw['summary']['n_complete']} complete) in {sw['timing']['wall_s']:.1f} s; "
              f"wrote {args.out}/sweep.json and sweep.png")
        for pt in sw["points"]:
            c, e = pt["comfort_path_norm"], pt["efficiency_norm"]
            print(f"  {pt['label']:28s} comfort {c if c is None else round(c, 3)}  "
                  f"efficiency {e if e is None else round(e, 3)}  ({pt['n_success']} ok)")
        interrupted |= sw["interrupted"]
        if sw["summary"]["n_complete"] == 0:
            status = 1
    if args.fixed_vs_ce and not interrupted:
        try:
            fx = fixed_vs_ce(seeds=tuple(range(args.fixed_seeds)), timeout=args.timeout)
        except KeyboardInterrupt:
            interrupted = True
        else:
            _write_json(os.path.join(args.out, "fixed_vs_ce.json"),
                        {k: {p: (v if math.isfinite(v) else None) for p, v in d.items()} for k, d in fx.items()})
            print("fixed vs ce (total cost under the ce model, Table II weights):")
            for preset in fx["ce"]:
                print(f"  {preset:10s} ce {fx['ce'][preset]:.3f}  fixed {fx['fixed'][preset]:.3f}")
    if interrupted:
        print("bite-transfer evaluate: interrupted; partial results written", file=sys.stderr)
        return 130
    return status


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m bite_transfer_planner.evaluate", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    add_arguments(p)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(main_from_args(args))
    except ValueError as exc:
        print(f"evaluate: invalid input: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    # Call through the package module so that the pool's workers pickle its functions by name.
    from bite_transfer_planner.evaluation import table as _evaluate

    sys.exit(_evaluate.main())
