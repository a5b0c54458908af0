"""cProfile of the end-to-end ce plan (issue 15 item 2): the four carrot presets x SEEDS seeds with
one warm BitePlanner (as the planner node runs), after a warm-up plan; prints the wall time and the
top entries by internal and by cumulative time.

    python scripts/profile_plan.py [SEEDS]      # (env.sh sourced; default 3 seeds: 12 plans)
"""

import cProfile
import pstats
import sys
import time

from bite_transfer_planner.pipeline import BitePlanner
from bite_transfer_planner.scene import PRESETS, Scene


def main() -> None:
    seeds = int(sys.argv[1]) if len(sys.argv) > 1 else 3
    with BitePlanner() as planner:
        planner.plan(Scene.build("carrot", "vertical"), "ce", seed=999)
        jobs = [(p, s) for p in PRESETS for s in range(seeds)]
        prof = cProfile.Profile()
        t0 = time.perf_counter()
        prof.enable()
        for preset, seed in jobs:
            scene = Scene.build("carrot", preset)
            planner.plan(scene, "ce", seed=seed)
            scene.close()
        prof.disable()
        print(f"{len(jobs)} plans in {time.perf_counter() - t0:.2f} s (under cProfile)")
    stats = pstats.Stats(prof).sort_stats("tottime")
    stats.print_stats(30)
    stats.sort_stats("cumtime").print_stats(45)


if __name__ == "__main__":
    main()
