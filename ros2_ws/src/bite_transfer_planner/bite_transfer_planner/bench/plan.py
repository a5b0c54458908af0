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
"""

from __future__ import annotations

import argparse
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


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=20, help="seeds per preset for the timing (default 20)")
    ap.add_argument("--method", default="ce")
    ap.add_argument("--success", type=int, default=0, metavar="TRIALS",
                    help="instead: success rate and exact validity over this many random trials")
    args = ap.parse_args(argv)
    if args.success:
        bench_success(args.success, args.method)
    else:
        bench_end_to_end(args.seeds, args.method)
        bench_memory()
    return 0


if __name__ == "__main__":
    sys.exit(main())
