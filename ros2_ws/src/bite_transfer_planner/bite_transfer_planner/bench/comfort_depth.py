"""Where along the motion J_C comes from: J_C and fork travel by the fork_tip's depth in front of the mouth.

Run:  python -m bite_transfer_planner.bench.comfort_depth [--trials 60] [--regimes ce,distance]
                                                           [--param NAME=VALUE ...] [--workers 2] [--png PATH]

Each evaluate trial (evaluation.trials, seed 0) is planned with each regime; the plan is densified as
evaluation.path_comfort does (1 cm of fork travel, 0.05 rad of joint motion) and every piece between two samples
goes to the bin of its fork_tip depth z (mouth frame, out of the mouth).  Per regime and bin it prints J_C (the
travel-weighted mean), the fork travel per trial [m] and the fork_tip's mean offset from the mouth axis [m]; then
per regime the means of the length-weighted J_C and the exposure (J_C integrated over fork travel) and the
paired comparison of the first regime against the last (Wilcoxon).  Issue 14 item 2: on equal depth ce and
distance only see about the same J_C; ce ends deeper (its goals are the efficient ones) and travels more near
the face.  No rclpy.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

DEPTH_BINS = (-0.03, -0.01, 0.0, 0.01, 0.02, 0.03, 0.04, 0.05, 0.06, 0.08, 0.10, 0.20)  # [m] fork_tip z


def profile(planner, trial, regime, params) -> dict:
    """J_C, fork_tip depth z, axis offset r and travel ds of each densified piece of the regime's plan (None
    values when it failed)."""
    from bite_transfer_planner.costs.comfort import ComfortCache
    from bite_transfer_planner.costs.model import Weights
    from bite_transfer_planner.evaluation.path_comfort import samples
    from bite_transfer_planner.evaluation.trials import build_trial_scene

    scene = build_trial_scene(trial, params)
    try:
        scene.use_robot(planner.robot)
        res = planner.plan(scene, regime.method, weights=Weights(*regime.weights) if regime.weights else None,
                           seed=trial.seed)
        out = {"trial": trial.index, "regime": regime.name, "status": res.status.name}
        if res.plan is None:
            return out
        cache = ComfortCache(scene)
        try:
            j, fork, _ = samples(res.plan, cache)
        finally:
            cache.close()
        m = fork @ scene.T_mouth_base[:3, :3].T + scene.T_mouth_base[:3, 3]
        mid = 0.5 * (m[1:] + m[:-1])
        out.update(j=0.5 * (j[1:] + j[:-1]), z=mid[:, 2], r=np.linalg.norm(mid[:, :2], axis=1),
                   ds=np.linalg.norm(np.diff(fork, axis=0), axis=1), goal_z=float(m[-1, 2]))
        return out
    finally:
        scene.close()


def _fmt(v: float | None) -> str:
    return "-" if v is None else f"{v:.3f}"


def binned(records: list[dict], name: str) -> tuple[dict, list, list, list]:
    """({trial: record} of the regime's plans, then per depth bin: J_C (travel-weighted), fork travel per trial
    [m] and the offset from the axis [m]; None where no plan passes the bin)."""
    edges = np.array(DEPTH_BINS)
    recs = {r["trial"]: r for r in records if r["regime"] == name and "j" in r}
    jc, travel, off = [], [], []
    for a, b in zip(edges[:-1], edges[1:]):
        sel = [(r["j"][k], r["ds"][k], r["r"][k]) for r in recs.values() for k in [(r["z"] >= a) & (r["z"] < b)]]
        ds = np.concatenate([s[1] for s in sel]) if sel else np.zeros(0)
        w = float(ds.sum())
        jc.append(float(np.concatenate([s[0] for s in sel]) @ ds / w) if w > 0 else None)
        off.append(float(np.concatenate([s[2] for s in sel]) @ ds / w) if w > 0 else None)
        travel.append(w / max(len(recs), 1))
    return recs, jc, travel, off


def table(records: list[dict], names: list[str], n_trials: int) -> list[str]:
    """The printed lines (module docstring)."""
    from scipy.stats import wilcoxon

    edges = np.array(DEPTH_BINS)
    head = "| regime | " + " | ".join(f"z {a * 100:+.0f}..{b * 100:+.0f} cm" for a, b in zip(edges[:-1], edges[1:]))
    lines = [head + " |", "|---|" + "---|" * (len(edges) - 1)]
    per = {}
    for name in names:
        recs, jc, travel, off = binned(records, name)
        per[name] = recs
        lines.append(f"| {name}: J_C | " + " | ".join(_fmt(v) for v in jc) + " |")
        lines.append(f"| {name}: fork travel per trial [m] | " + " | ".join(_fmt(v) for v in travel) + " |")
        lines.append(f"| {name}: offset from the axis [m] | " + " | ".join(_fmt(v) for v in off) + " |")
    lines.append("")
    summary = {}
    for name, recs in per.items():
        mean = {t: float(r["j"] @ r["ds"] / r["ds"].sum()) for t, r in recs.items() if r["ds"].sum() > 0}
        exposure = {t: float(r["j"] @ r["ds"]) for t, r in recs.items()}
        summary[name] = mean, exposure
        lines.append(f"{name}: {len(recs)}/{n_trials} plans; J_C along the motion (length-weighted) "
                     f"{np.mean(list(mean.values())):.4f}, exposure {np.mean(list(exposure.values())):.5f} m, "
                     f"fork path {np.mean([r['ds'].sum() for r in recs.values()]):.3f} m, goal depth "
                     f"{np.mean([r['goal_z'] for r in recs.values()]) * 100:+.1f} cm")
    if len(names) >= 2:
        a, b = names[0], names[-1]
        for k, title in ((0, "length-weighted J_C"), (1, "exposure")):
            common = sorted(set(summary[a][k]) & set(summary[b][k]))
            d = np.array([summary[a][k][t] - summary[b][k][t] for t in common])
            if d.size and np.any(d):
                lines.append(f"{a} minus {b}, {title}: {len(d)} pairs, median {np.median(d):+.5f}, {a} lower on "
                             f"{np.mean(d < 0) * 100:.0f} %, Wilcoxon p {wilcoxon(d).pvalue:.2g}")
    return lines


def depth_png(path: str, records: list[dict], names: list[str], title: str = "") -> None:
    """A PNG of :func:`binned` per regime, one column per depth bin: J_C (top) and the fork travel per trial
    (bottom)."""
    import matplotlib.pyplot as plt

    edges = np.array(DEPTH_BINS) * 100.0
    x = np.arange(len(edges) - 1)
    labels = [f"{a:+.0f}..{b:+.0f}" for a, b in zip(edges[:-1], edges[1:])]
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(9, 6.5), sharex=True)
    w = 0.8 / max(len(names), 1)
    for i, name in enumerate(names):
        _, jc, travel, _ = binned(records, name)
        ok = [k for k, v in enumerate(jc) if v is not None]
        top.plot(x[ok], [jc[k] for k in ok], "o-", label=name)
        bottom.bar(x - 0.4 + w * (i + 0.5), np.array(travel) * 100.0, width=w, label=name)
    top.set_ylabel("J_C (travel-weighted)")
    top.set_title(title or "J_C and fork travel by the fork tip's depth in front of the mouth")
    top.grid(alpha=0.3)
    top.legend()
    bottom.set_ylabel("fork travel per trial [cm]")
    bottom.set_xlabel("fork tip depth z in front of the face plane [cm]")
    bottom.set_xticks(x, labels)
    bottom.grid(alpha=0.3, axis="y")
    bottom.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    from bite_transfer_planner.evaluation.runner import run_jobs
    from bite_transfer_planner.evaluation.trials import REGIMES, make_trials
    from bite_transfer_planner.params import parse_overrides

    ap = argparse.ArgumentParser(prog="python -m bite_transfer_planner.bench.comfort_depth", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--trials", type=int, default=60)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--regimes", default="ce,distance")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--param", action="append", default=[], metavar="NAME=VALUE")
    ap.add_argument("--png", default="", help="also write the profile as a PNG here")
    args = ap.parse_args(argv)
    names = [n.strip() for n in args.regimes.split(",") if n.strip()]
    unknown = [n for n in names if n not in REGIMES]
    if unknown or not names or not 1 <= args.trials <= 10_000 or not 1 <= args.workers <= 64:
        print(f"comfort_depth: need known regimes ({', '.join(REGIMES)}), 1-10000 trials and 1-64 workers",
              file=sys.stderr)
        return 2
    try:
        params = parse_overrides(args.param)
    except ValueError as exc:
        print(f"comfort_depth: {exc}", file=sys.stderr)
        return 2
    jobs = [(t, REGIMES[n], params) for t in make_trials(args.trials, args.seed) for n in names]
    records, _ = run_jobs(jobs, args.workers, desc="plans", fn=profile,
                          lost=lambda job, lost: {"trial": job[0].index, "regime": job[1].name, "status": "LOST"})
    print("\n".join(table(records, names, args.trials)))
    if args.png:
        import matplotlib

        matplotlib.use("Agg")
        depth_png(args.png, records, names, f"{args.trials} evaluate trials " + " ".join(args.param))
        print(f"wrote {args.png}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
