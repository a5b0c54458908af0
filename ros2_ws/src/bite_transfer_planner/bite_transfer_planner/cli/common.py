"""What the planner's verbs share: the scene options of ``sample`` and ``plan``, the scene
they describe, and the JSON of scenes, plans and results (README "The bite-transfer CLI").

Poses in the JSON are ``{"position": [x, y, z], "quaternion": [x, y, z, w]}`` (food poses in
the mouth frame, fork poses in base); statuses are the PlanBite constants' names ("SUCCESS").
"""

from __future__ import annotations

import argparse
import sys


def add_scene_arguments(p: argparse.ArgumentParser) -> None:
    """Options shared by `sample` and `plan`: the food, its pose on the fork, the mouth."""
    from bite_transfer_core.geometry.foods import FOOD_TYPES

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


def add_engine_arguments(p: argparse.ArgumentParser, workers_default: int) -> None:
    """--engine, --address and --workers: where the jobs run (engines.py)."""
    p.add_argument("--workers", type=int, default=workers_default,
                   help="parallel worker processes (local), or the CPUs of the Ray instance started here")
    p.add_argument("--engine", default="local", choices=("local", "ray"),
                   help="local processes (default), or Ray tasks (a task whose worker died runs again; "
                        "README 'Scale-out on Ray')")
    p.add_argument("--address", default=None,
                   help="with --engine ray: an existing Ray cluster ('auto', HOST:PORT, ray://HOST:10001); "
                        "default: a local instance on 127.0.0.1")
    p.add_argument("--retries", type=int, default=1,
                   help="with --engine ray: runs again of a job whose worker died or which raised; a job "
                        "that fails every time is reported (status WORKER_LOST), not dropped")


def engine_from_args(args):
    """The engines.Engine of --engine/--workers/--address (ValueError naming the option)."""
    from bite_transfer_planner.engines import Engine

    if args.address is not None and args.engine != "ray":
        raise ValueError("address: needs --engine ray")
    if args.workers < 1:
        raise ValueError(f"workers: must be at least 1, got {args.workers}")
    return Engine(args.engine, args.workers, args.address, args.retries)


def params_from_args(args):
    """PlannerParams with the CLI's --n and --k (None = Table II)."""
    from bite_transfer_planner.params import PlannerParams

    changes = {}
    if getattr(args, "n", None) is not None:
        changes["n_samples"] = args.n
    if getattr(args, "k", None) is not None:
        changes["n_clusters"] = args.k
    return PlannerParams(**changes)


def build_scene(args):
    """The Scene of --food/--preset/--scale/--mouth-width/--mouth-height/--n/--k (ValueError
    naming the field on bad input)."""
    from bite_transfer_planner.scene import Scene

    params = params_from_args(args)
    return Scene.build(args.food, args.preset, scale=tuple(args.scale), mouth_width=args.mouth_width,
                       mouth_height=args.mouth_height, params=params)


def pose_dict(t) -> dict:
    """(4, 4) transform -> {"position": [...], "quaternion": [x, y, z, w]}."""
    from bite_transfer_core.transforms import Pose

    return Pose.from_matrix(t).to_dict()


def scene_json(scene, args) -> dict:
    """The mouth and food fields shared by the sample and plan JSON files."""
    return {
        "food_type": scene.food.food_type,
        "preset": args.preset,
        "scale": list(args.scale),
        "seed": args.seed,
        "mouth": {"width": scene.mouth.width, "height": scene.mouth.height, "depth": scene.mouth.depth},
        "food": {"vertices": scene.food.vertices.tolist(), "faces": scene.food.faces.tolist(),
                 "volume": float(scene.food.volume), "extents": scene.food.extents.tolist()},
        "pose_on_fork": pose_dict(scene.T_fork_food),
    }


def plan_json(plan) -> dict:
    """A Plan as JSON: food poses (mouth frame), fork poses (base), joints, times, costs."""
    from bite_transfer_core.frames import ARM_JOINT_NAMES

    return {
        "method": plan.method,
        "food_poses": [pose_dict(t) for t in plan.food_poses],
        "fork_poses": [pose_dict(t) for t in plan.fork_poses],
        "joint_names": list(ARM_JOINT_NAMES),
        "joint_waypoints": plan.joints.tolist(),
        "time_from_start": plan.times.tolist(),
        "comfort_cost": plan.comfort_cost,
        "efficiency_cost": plan.efficiency_cost,
        "distance_cost": plan.distance_cost,
        "path_cost": plan.path_cost,
        "total_cost": plan.total_cost,
    }


def result_json(result) -> dict:
    """Status (its name), message, the plan, alternatives' costs and timings of a PlanResult."""
    out = {"status": result.status.name, "message": result.message,
           "timings": {k: float(v) for k, v in result.timings.items()}, "stats": result.stats}
    if result.plan is not None:
        out["plan"] = plan_json(result.plan)
        out["alternatives"] = [{"comfort_cost": a.comfort_cost, "efficiency_cost": a.efficiency_cost,
                                "distance_cost": a.distance_cost, "total_cost": a.total_cost,
                                "food_poses": [pose_dict(t) for t in a.food_poses]} for a in result.alternatives]
    return out


def write_json(path: str, obj) -> None:
    import json

    with open(path, "w") as f:
        json.dump(obj, f, indent=1)


def costs_line(plan) -> str:
    """The plan's costs, waypoints and duration on one line."""
    return (f"J_C {plan.comfort_cost:.3f}  J_E {plan.efficiency_cost:.3f}  distance {plan.distance_cost:.3f} m  "
            f"total {plan.total_cost:.3f}  ({len(plan.food_poses)} waypoints, {plan.times[-1]:.1f} s)")


def use_file_backend() -> None:
    """Matplotlib's Agg backend (PNG files, no display): called by a verb before it first
    imports the renderers (viz/), which leave the backend to the program."""
    import matplotlib

    matplotlib.use("Agg")


def standalone(verb, argv: list[str] | None, prog: str) -> int:
    """Run ``verb`` as its own program (``python -m bite_transfer_planner.cli.<verb>``), with the
    exit codes of ``bite-transfer <verb>`` (a ValueError: "invalid input" on stderr, 2)."""
    parser = argparse.ArgumentParser(prog=prog, description=verb.description)
    verb.add_arguments(parser)
    args = parser.parse_args(argv)
    try:
        return int(verb.main(args) or 0)
    except ValueError as exc:
        print(f"{prog}: invalid input: {exc}", file=sys.stderr)
        return 2
