"""Benchmarks of the whole planner (issue "Planner core II"); prints figures, asserts nothing.

    python -m bite_transfer_planner.bench.plan              # end-to-end timing + memory
    python -m bite_transfer_planner.bench.plan --success 200  # success rate + exact validity

End-to-end: sample N=150, cluster K=15, h-BiRRT to all reachable goals, pick; method ce,
16 x 16 rays; the four carrot presets x ``--seeds`` seeds with one warm BitePlanner (as the
planner node runs). Reports median / p95 and the share of each stage.
Memory: peak resident set of one ``bite-transfer plan`` process (getrusage of the child).
Success: random carrot presets and sizes; a trial succeeds when a plan comes back, and every
returned path (plan and alternatives) is re-checked with search/verify.verify_plan (python-fcl at
every waypoint and along every edge).
Peer (``--peer ompl``, issue 15): per preset and seed, our end-to-end plan (its time to the first
h-BiRRT connection, and its ce total at each ``--budgets`` time budget, sampling included) next to
OMPL on the same scene, start and checks, to our plan's goal (bench/peer_ompl.py: joint space,
and why): RRT-Connect's time to its first solution, and an optimising planner's (``--ompl-planner``)
ce total at the same budgets; medians, the ratio ours / peer, success rates, and how many of the
peer's paths pass verify_plan.  One run, one machine, side by side.
"""

from __future__ import annotations

import argparse
import math
import os
import resource
import subprocess
import sys
import time

import numpy as np
from tqdm import tqdm

from bite_transfer_planner.pipeline import BitePlanner, Status
from bite_transfer_planner.scene import PRESETS, Scene
from bite_transfer_planner.search.verify import verify_plan


def bench_end_to_end(seeds: int, method: str) -> None:
    times, stages = [], {"sampling": [], "clustering": [], "checking": [], "planning": []}
    failures = 0
    with BitePlanner() as planner:
        planner.plan(Scene.build("carrot", "vertical"), method, seed=999)  # warm-up (caches)
        jobs = [(p, s) for p in PRESETS for s in range(seeds)]
        for preset, seed in tqdm(jobs, desc="end-to-end plans", file=sys.stderr):
            scene = Scene.build("carrot", preset)
            t0 = time.perf_counter()
            r = planner.plan(scene, method, seed=seed)
            times.append(time.perf_counter() - t0)
            failures += r.status != Status.SUCCESS
            for k in stages:
                stages[k].append(r.timings.get(k, 0.0))
            scene.close()
    t = np.array(times)
    print(f"end-to-end plan ({method}, N=150, K=15, 16x16 rays), {len(t)} plans "
          f"(4 carrot presets x {seeds} seeds), {failures} without a plan:")
    print(f"  median {np.median(t) * 1e3:.0f} ms   p95 {np.percentile(t, 95) * 1e3:.0f} ms   "
          f"max {t.max() * 1e3:.0f} ms")
    total = sum(np.sum(v) for v in stages.values())
    for k, v in stages.items():
        print(f"  {k:10s} median {np.median(v) * 1e3:6.1f} ms   share {np.sum(v) / total:5.1%}")


def bench_memory() -> None:
    cli = os.path.join(os.path.dirname(sys.executable), "bite-transfer")
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    subprocess.run([cli, "plan", "--preset", "vertical", "--method", "ce"], check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    print(f"peak resident memory of one `bite-transfer plan` process: {max(peak, before) / 1024:.0f} MB")


def bench_success(trials: int, method: str) -> None:
    rng = np.random.default_rng(2022)
    ok = valid = paths = 0
    reasons: dict[str, int] = {}
    with BitePlanner() as planner:
        for i in tqdm(range(trials), desc="random carrot trials", file=sys.stderr):
            preset = PRESETS[int(rng.integers(len(PRESETS)))]
            scale = tuple(rng.uniform(0.7, 1.3, 3))
            scale = (scale[0], scale[0], scale[2])  # round carrots: same x and y scale
            scene = Scene.build("carrot", preset, scale=scale)
            r = planner.plan(scene, method, seed=i)
            if r.status == Status.SUCCESS:
                ok += 1
                for p in [r.plan] + r.alternatives:
                    good, why = verify_plan(scene, p)
                    paths += 1
                    valid += good
                    if not good:
                        reasons[why] = reasons.get(why, 0) + 1
            else:
                reasons[r.status.name] = reasons.get(r.status.name, 0) + 1
            scene.close()
    print(f"success: {ok}/{trials} random carrot trials planned ({ok / trials:.1%}); "
          f"{valid}/{paths} returned paths pass the exact check at every waypoint and edge")
    for why, n in sorted(reasons.items(), key=lambda kv: -kv[1]):
        print(f"  {n:4d} x {why}")


def _median(values) -> float:
    v = np.array([x for x in values if np.isfinite(x)])
    return float(np.median(v)) if len(v) else math.nan


def _pair(ours: list, peer: list, scale: float = 1.0, fmt: str = ".3f") -> str:
    """'ours / peer (ratio)' of the medians (nan shown as '-'), with the success counts."""
    a, b = _median(ours) * scale, _median(peer) * scale
    show = (lambda x: "-" if not np.isfinite(x) else format(x, fmt))  # noqa: E731
    ratio = f"{a / b:.2f}" if np.isfinite(a) and np.isfinite(b) and b > 0 else "-"
    ok_a, ok_b = sum(np.isfinite(ours)), sum(np.isfinite(peer))
    return f"{show(a)} / {show(b)} ({ratio}) [{ok_a}/{len(ours)} vs {ok_b}/{len(peer)}]"


def bench_peer(seeds: int, ao: str, budgets: list[float]) -> None:
    from bite_transfer_planner.bench.peer_ompl import JointSpaceProblem, run_peer
    from bite_transfer_planner.costs.comfort import ComfortCache
    from bite_transfer_planner.costs.model import CostModel

    rows: dict[str, dict] = {}
    verified = paths = 0
    with BitePlanner() as planner:
        planner.plan(Scene.build("carrot", "vertical"), "ce", seed=999)  # warm-up (caches)
        jobs = [(p, s) for p in PRESETS for s in range(seeds)]
        for preset, seed in tqdm(jobs, desc="ours and OMPL, side by side", file=sys.stderr):
            row = rows.setdefault(preset, {"first": ([], []), "search": ([], []), **{b: ([], []) for b in budgets}})
            scene = Scene.build("carrot", preset)
            full = planner.plan(scene, "ce", seed=seed)
            if full.status != Status.SUCCESS:  # no goal for the peer: both count as failures
                for key in row:
                    row[key][0].append(math.nan)
                    row[key][1].append(math.nan)
                scene.close()
                continue
            row["first"][0].append(full.stats["first_solution"])
            row["search"][0].append(full.stats["first_solution_search"])
            for b in budgets:
                r = planner.plan(scene, "ce", seed=seed, timeout=b)
                row[b][0].append(r.plan.total_cost if r.status == Status.SUCCESS else math.nan)
            cost = CostModel.for_method("ce", scene.params)
            comfort = ComfortCache(scene)
            try:
                goal = full.goalset.goals[full.plan.goal_index]
                problem = JointSpaceProblem(scene, cost, comfort, full.plan.joints[0], full.plan.joints[-1],
                                            cost.goal_terms(goal))
                peer = run_peer(problem, budgets, ao)
            finally:
                comfort.close()
            row["first"][1].append(peer.first_solution)
            row["search"][1].append(peer.first_solution)
            for b in budgets:
                row[b][1].append(peer.costs[b])
            verified, paths = verified + peer.verified, paths + peer.paths
            scene.close()
    print(f"ours (h-BiRRT, ce, N=150, K=15; sampling included) vs OMPL 2.0.1 ({ao} and RRT-Connect, joint space, "
          f"to our plan's goal), {seeds} seed(s) per carrot preset; medians 'ours / peer (ours/peer)' "
          "[solved ours vs peer]:")
    for preset, row in rows.items():
        print(f"  {preset}:")
        print(f"    first solution [ms]   {_pair(row['first'][0], row['first'][1], 1e3, '.0f')}")
        print(f"      h-BiRRT alone [ms]  {_pair(row['search'][0], row['search'][1], 1e3, '.0f')}")
        for b in budgets:
            print(f"    ce total at {b:g} s      {_pair(*row[b])}")
    every = {key: ([x for r in rows.values() for x in r[key][0]], [x for r in rows.values() for x in r[key][1]])
             for key in ["first", "search", *budgets]}
    print("  all presets:")
    print(f"    first solution [ms]   {_pair(every['first'][0], every['first'][1], 1e3, '.0f')}")
    print(f"      h-BiRRT alone [ms]  {_pair(every['search'][0], every['search'][1], 1e3, '.0f')}")
    for b in budgets:
        print(f"    ce total at {b:g} s      {_pair(*every[b])}")
    print(f"  peer paths passing verify_plan (densified to 0.02 rad): {verified}/{paths}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=20, help="seeds per preset for the timing (default 20)")
    ap.add_argument("--method", default="ce")
    ap.add_argument("--success", type=int, default=0, metavar="TRIALS",
                    help="instead: success rate and exact validity over this many random trials")
    ap.add_argument("--peer", choices=("ompl",), help="instead: side by side with OMPL (see above)")
    ap.add_argument("--ompl-planner", default="bitstar", choices=("bitstar", "rrtstar"),
                    help="the optimising OMPL planner of --peer (default bitstar: RRT* found no path to the "
                         "single goal within 1 s in 4 of 4 trials)")
    ap.add_argument("--budgets", type=float, nargs="+", default=[0.25, 0.5, 1.0], metavar="S",
                    help="time budgets of --peer [s] (default 0.25 0.5 1)")
    args = ap.parse_args(argv)
    if args.peer:
        if args.seeds < 1 or not all(0 < b <= 60 for b in args.budgets):
            ap.error("--seeds must be >= 1 and every --budgets value in (0, 60] s")
        bench_peer(args.seeds, args.ompl_planner, args.budgets)
    elif args.success:
        bench_success(args.success, args.method)
    else:
        bench_end_to_end(args.seeds, args.method)
        bench_memory()
    return 0


if __name__ == "__main__":
    sys.exit(main())
