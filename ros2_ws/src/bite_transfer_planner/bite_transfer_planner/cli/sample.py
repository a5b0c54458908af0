"""``bite-transfer sample``: goal sampling (Algorithm 1), k-medoids, the exact check of the
medoids and their comfort/efficiency costs (goals/representatives.py), as JSON and PNG.

Exit codes: 0 some medoid passed the exact check, 1 none did (the reason on stderr; the JSON
still written, ``"status": "no_goals"``), 2 bad input.
"""

from __future__ import annotations

import argparse
import sys
import time

from bite_transfer_planner.cli import common


class SampleVerb:
    """The ``sample`` verb."""

    description = "sample, cluster and check goal poses (JSON/PNG)"

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        common.add_scene_arguments(parser)

    def main(self, args: argparse.Namespace) -> int:
        from bite_transfer_planner.goals.representatives import find_goals

        t0 = time.perf_counter()
        scene = common.build_scene(args)
        try:
            goalset = find_goals(scene, seed=args.seed)
            by_index = {g.sample_index: g for g in goalset.goals}
            medoids = []
            if goalset.clustering is not None:
                for idx, check in zip(goalset.clustering.medoid_indices, goalset.checks):
                    entry = {**common.pose_dict(goalset.sampling.goals[idx]),
                             "sample_index": int(idx), "exact_check": check.reason}
                    if int(idx) in by_index:
                        g = by_index[int(idx)]
                        entry.update(comfort_cost=g.comfort, efficiency_cost=g.efficiency,
                                     joint_positions=[float(v) for v in g.q])
                    medoids.append(entry)
            out = {
                **common.scene_json(scene, args),
                "status": "ok" if goalset.goals else "no_goals",
                "reason": goalset.reason,
                "n_candidates": int(goalset.sampling.n_candidates),
                "sampling_reason": goalset.sampling.reason,
                "goals": [common.pose_dict(t) for t in goalset.sampling.goals],
                "medoids": medoids,
                "timings": {**{k: float(v) for k, v in goalset.timings.items()},
                            "total": time.perf_counter() - t0},
            }
            if args.json:
                common.write_json(args.json, out)
            if args.png:
                common.use_file_backend()
                from bite_transfer_planner.viz.goals_png import render_goals

                render_goals(args.png, scene, goalset)
        finally:
            scene.close()
        print(f"{args.food}/{args.preset}: {goalset.sampling.n_goals} goals from "
              f"{goalset.sampling.n_candidates} candidates, {len(goalset.goals)} of "
              f"{len(goalset.checks)} medoids passed the exact check "
              f"(sampling {goalset.timings['sampling'] * 1e3:.0f} ms)")
        for m in medoids:
            if "comfort_cost" in m:
                print(f"  medoid {m['sample_index']:4d}: J_C {m['comfort_cost']:.3f}  "
                      f"J_E {m['efficiency_cost']:.3f}")
        if not goalset.goals:
            print(f"bite-transfer sample: {goalset.reason}", file=sys.stderr)
            return 1
        return 0


if __name__ == "__main__":
    sys.exit(common.standalone(SampleVerb(), None, "bite-transfer sample"))
