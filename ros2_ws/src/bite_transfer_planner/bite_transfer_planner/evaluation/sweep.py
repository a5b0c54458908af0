"""The comfort / efficiency trade-off of Fig. 3 (left): a grid of weights, each planned on
every trial and normalised over all the sweep's settings (:func:`evaluate_sweep`, sweep.json),
and its plot (:func:`plot_sweep`, sweep.png).
"""

from __future__ import annotations

import time

import numpy as np

from bite_transfer_planner.evaluation.runner import run_jobs
from bite_transfer_planner.evaluation.stats import METRIC_TITLES, METRICS, NORMALISATION, summarise
from bite_transfer_planner.evaluation.trials import REGIMES, TABLE_II, Regime, Trial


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


def evaluate_sweep(trials: list[Trial], n_comfort: int, n_efficiency: int, workers, params=None,
                   timeout: float | None = None, progress: bool = True) -> dict:
    """The trade-off over a grid of weights: per weight setting the normalised means (sweep.json).
    ``workers``: local processes (an int) or an engines.Engine."""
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
    beta_C/beta_E, orange = low; Table II green; distance only a black cross.  The program
    chooses the matplotlib backend (``bite-transfer evaluate``: Agg)."""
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

