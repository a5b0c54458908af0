"""The constraint dataset generator's time and peak memory (issue 15, item 5: at most 4 GB for 1M
samples on the local engine).

    python -m bite_transfer_planner.bench.dataset [--samples 1000000] [--goals-per-scene 512] [--workers 1 2]

For each worker count the generator runs in a child process (learned_training.make_dataset with
half the samples drawn near the boundary, as ``constraints train`` does) while this process samples
the resident memory of that child and all its workers every 0.1 s; it prints the wall time and
the peak of the sum.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time

CHILD = """
import sys, time
from bite_transfer_planner.engines import Engine
from bite_transfer_planner.goals.learned_training import make_dataset
if __name__ == "__main__":
    n, per, w = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
    t = time.perf_counter()
    d = make_dataset(n, 0, per, boundary_fraction=0.5, engine=Engine("local", w))
    print(f"{len(d)} samples from {d.meta['n_scenes']} scenes in {time.perf_counter() - t:.1f} s; "
          f"features {d.X.nbytes / 1e6:.0f} MB", flush=True)
"""


def measure(samples: int, per_scene: int, workers: int) -> tuple[str, float, float]:
    """(the child's line, wall [s], peak RSS of the tree [MB])."""
    import psutil

    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-c", CHILD, str(samples), str(per_scene), str(workers)],
                            stdout=subprocess.PIPE, text=True)
    root = psutil.Process(proc.pid)
    peak = 0
    while proc.poll() is None:
        try:
            peak = max(peak, sum(p.memory_info().rss for p in [root, *root.children(recursive=True)]))
        except psutil.Error:
            pass
        time.sleep(0.1)
    out = proc.stdout.read().strip()
    if proc.returncode != 0:
        raise RuntimeError(f"the generator exited {proc.returncode}")
    return out, time.perf_counter() - t0, peak / 1e6


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--samples", type=int, default=1_000_000)
    p.add_argument("--goals-per-scene", type=int, default=512)
    p.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    args = p.parse_args(argv)
    if args.samples < 1 or args.goals_per_scene < 1 or min(args.workers) < 1:
        print("bench.dataset: --samples, --goals-per-scene and --workers must be positive", file=sys.stderr)
        return 2
    print(f"dataset generator: {args.samples} samples, {args.goals_per_scene} per scene, local engine")
    for w in args.workers:
        line, wall, peak = measure(args.samples, args.goals_per_scene, w)
        print(f"  {w} worker{'s' if w > 1 else ''}: {line}; peak RSS {peak:.0f} MB (this process's child and its "
              f"workers), {wall:.1f} s wall", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
