"""The project CLI, ``bite-transfer`` (installed into .venv by ``make setup``).

Subcommands:
  run <package> <node> [args]   start a node (mirrors ``ros2 run``; see noderun.py)
  nodes [--all]                 list the workspace's nodes
  sample                        goal sampling + k-medoids + exact check + costs (goals.py)

Exit codes: 0 success, 1 no result (e.g. zero feasible goals, with the reason on stderr),
2 bad input (a ValueError naming the field) or an unknown package/node.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from bite_transfer_planner import noderun


def add_scene_arguments(p: argparse.ArgumentParser) -> None:
    """Options shared by `sample` and `plan`: the food, its pose on the fork, the mouth."""
    from bite_transfer_planner.geometry.foods import FOOD_TYPES
    from bite_transfer_planner.scene import PRESETS

    p.add_argument("--food", default="carrot", help=f"food type: {', '.join(FOOD_TYPES)}")
    p.add_argument("--preset", default="vertical", help=f"pose on the fork: {', '.join(PRESETS)}")
    p.add_argument("--scale", nargs=3, type=float, default=(1.0, 1.0, 1.0), metavar=("SX", "SY", "SZ"),
                   help="per-axis scale of the food in its own frame")
    p.add_argument("--mouth-width", type=float, default=None, help="open-mouth width d_m [m]")
    p.add_argument("--mouth-height", type=float, default=None, help="open-mouth height d_m [m]")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--n", type=int, default=None, help="N, feasible goals to sample (Table II: 150)")
    p.add_argument("--k", type=int, default=None, help="K, k-medoids clusters (Table II: 15)")
    p.add_argument("--json", default=None, help="write the result as JSON to this file")
    p.add_argument("--png", default=None, help="write a picture of the result to this file")


def build_scene(args):
    from bite_transfer_planner.params import PlannerParams
    from bite_transfer_planner.scene import Scene

    changes = {}
    if args.n is not None:
        changes["n_samples"] = args.n
    if args.k is not None:
        changes["n_clusters"] = args.k
    params = PlannerParams(**changes)
    return Scene.build(args.food, args.preset, scale=tuple(args.scale), mouth_width=args.mouth_width,
                       mouth_height=args.mouth_height, params=params)


def scene_json(scene, args) -> dict:
    """The mouth and food fields shared by the sample and plan JSON files."""
    from bite_transfer_planner.transforms import Pose

    return {
        "food_type": scene.food.food_type,
        "preset": args.preset,
        "scale": list(args.scale),
        "seed": args.seed,
        "mouth": {"width": scene.mouth.width, "height": scene.mouth.height, "depth": scene.mouth.depth},
        "food": {"vertices": scene.food.vertices.tolist(), "faces": scene.food.faces.tolist(),
                 "volume": float(scene.food.volume), "extents": scene.food.extents.tolist()},
        "pose_on_fork": Pose.from_matrix(scene.T_fork_food).to_dict(),
    }


def cmd_sample(args) -> int:
    from bite_transfer_planner.goals import find_goals
    from bite_transfer_planner.transforms import Pose
    from bite_transfer_planner.viz import render_goals

    t0 = time.perf_counter()
    scene = build_scene(args)
    try:
        goalset = find_goals(scene, seed=args.seed)
        by_index = {g.sample_index: g for g in goalset.goals}
        medoids = []
        if goalset.clustering is not None:
            for idx, check in zip(goalset.clustering.medoid_indices, goalset.checks):
                entry = {**Pose.from_matrix(goalset.sampling.goals[idx]).to_dict(),
                         "sample_index": int(idx), "exact_check": check.reason}
                if int(idx) in by_index:
                    g = by_index[int(idx)]
                    entry.update(comfort_cost=g.comfort, efficiency_cost=g.efficiency,
                                 joint_positions=[float(v) for v in g.q])
                medoids.append(entry)
        out = {
            **scene_json(scene, args),
            "status": "ok" if goalset.goals else "no_goals",
            "reason": goalset.reason,
            "n_candidates": int(goalset.sampling.n_candidates),
            "sampling_reason": goalset.sampling.reason,
            "goals": [Pose.from_matrix(t).to_dict() for t in goalset.sampling.goals],
            "medoids": medoids,
            "timings": {**{k: float(v) for k, v in goalset.timings.items()},
                        "total": time.perf_counter() - t0},
        }
        if args.json:
            with open(args.json, "w") as f:
                json.dump(out, f, indent=1)
        if args.png:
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


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="bite-transfer", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    noderun.add_subcommands(sub)
    p = sub.add_parser("sample", help="sample, cluster and check goal poses (JSON/PNG)")
    add_scene_arguments(p)
    p.set_defaults(func=cmd_sample)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    # `run` passes everything after <package> <node> through untouched (e.g. --ros-args ...).
    if len(argv) >= 3 and argv[0] == "run":
        args = argparse.Namespace(package=argv[1], executable=argv[2], argv=argv[3:], func=noderun.cmd_run)
    else:
        args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ValueError as exc:
        print(f"bite-transfer {args.command if hasattr(args, 'command') else ''}: invalid input: {exc}",
              file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
