"""The project CLI, ``bite-transfer`` (installed into .venv by ``make setup``).

Subcommands:
  run <package> <node> [args]   start a node (mirrors ``ros2 run``; see noderun.py)
  nodes [--all]                 list the workspace's nodes
  sample                        goal sampling + k-medoids + exact check + costs (goals.py)
  plan                          the whole pipeline: goals + h-BiRRT (planner.py); --bites: multi-bite;
                                --service: ask the running planner node instead
  evaluate                      the paper's Table III and the trade-off sweep (evaluate.py)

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
    from bite_transfer_planner.scene import Scene

    params = params_from_args(args)
    return Scene.build(args.food, args.preset, scale=tuple(args.scale), mouth_width=args.mouth_width,
                       mouth_height=args.mouth_height, params=params)


def scene_json(scene, args) -> dict:
    """The mouth and food fields shared by the sample and plan JSON files."""
    from bite_transfer_core.transforms import Pose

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
    from bite_transfer_core.transforms import Pose

    from bite_transfer_planner.goals.representatives import find_goals
    from bite_transfer_planner.viz.goals_png import render_goals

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


def plan_json(plan) -> dict:
    """A Plan as JSON: food poses (mouth frame), fork poses (base), joints, times, costs."""
    from bite_transfer_core.transforms import Pose

    return {
        "method": plan.method,
        "food_poses": [Pose.from_matrix(t).to_dict() for t in plan.food_poses],
        "fork_poses": [Pose.from_matrix(t).to_dict() for t in plan.fork_poses],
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
    """Status, message, the plan, alternatives' costs and timings of a PlanResult."""
    out = {"status": result.status, "message": result.message,
           "timings": {k: float(v) for k, v in result.timings.items()}, "stats": result.stats}
    if result.plan is not None:
        out["plan"] = plan_json(result.plan)
        out["alternatives"] = [{"comfort_cost": a.comfort_cost, "efficiency_cost": a.efficiency_cost,
                                "distance_cost": a.distance_cost, "total_cost": a.total_cost,
                                "food_poses": plan_json(a)["food_poses"]} for a in result.alternatives]
    return out


def _costs_line(plan) -> str:
    return (f"J_C {plan.comfort_cost:.3f}  J_E {plan.efficiency_cost:.3f}  distance {plan.distance_cost:.3f} m  "
            f"total {plan.total_cost:.3f}  ({len(plan.food_poses)} waypoints, {plan.times[-1]:.1f} s)")


def cmd_plan(args) -> int:
    from bite_transfer_planner.pipeline import METHODS, BitePlanner, Weights

    if args.method not in METHODS:
        raise ValueError(f"method: unknown '{args.method}', expected one of {', '.join(METHODS)}")
    scene = build_scene(args)
    if args.service:
        from bite_transfer_planner.ros.service_client import call_plan_service

        try:
            return int(call_plan_service(args, scene, args.method, args.seed))
        finally:
            scene.close()
    weights = Weights(args.beta_e, args.beta_c, args.gamma_c)
    out = scene_json(scene, args)
    with BitePlanner() as planner:
        if args.bites:
            from bite_transfer_planner.multibite import plan_bites

            multi = plan_bites(planner, scene, args.method, weights, args.seed, max_bites=args.max_bites)
            out["bites"] = []
            for b in multi.bites:
                entry = result_json(b.result)
                entry["volume_before"] = b.volume_before
                entry["volume_after"] = b.volume_after
                entry["mesh_left"] = None if b.food_after is None else {
                    "vertices": b.food_after.vertices.tolist(), "faces": b.food_after.faces.tolist(),
                    "pose_on_fork": _pose_dict(b.T_fork_food_after)}
                out["bites"].append(entry)
            out["status"] = "SUCCESS" if multi.ok else multi.bites[-1].result.status
            out["message"] = multi.reason
            for b in multi.bites:
                line = _costs_line(b.result.plan) if b.result.plan is not None else b.result.message
                print(f"bite {b.index + 1}: {b.result.status}  {line}  "
                      f"volume {b.volume_before * 1e6:.2f} -> {b.volume_after * 1e6:.2f} cm^3")
            print(multi.reason)
            ok = multi.ok
            if args.png and ok:
                from bite_transfer_planner.scene import Scene
                from bite_transfer_planner.viz.plan_png import render_bites

                scenes = [Scene(b.food_before, b.T_fork_food_before, scene.mouth, scene.T_base_mouth, scene.params)
                          for b in multi.bites]
                for s in scenes:
                    s.use_robot(planner.robot)
                titles = [f"bite {b.index + 1}: {b.volume_before * 1e6:.1f} -> {b.volume_after * 1e6:.1f} cm^3"
                          for b in multi.bites]
                render_bites(args.png, scenes, [b.result for b in multi.bites], titles=titles,
                             title=f"{args.food}/{args.preset}, method {args.method}: {multi.reason}")
        else:
            result = planner.plan(scene, args.method, weights, args.seed, args.timeout)
            out.update(result_json(result))
            ok = result.plan is not None
            if ok:
                ce_total = _total_under_ce(scene, result.plan)
                out["plan"]["total_cost_under_ce"] = ce_total
                print(f"{args.food}/{args.preset} {args.method}: {result.status}: {result.message}")
                print("  " + _costs_line(result.plan) + f"  [under the ce cost: {ce_total:.3f}]")
                print("  timings: " + ", ".join(f"{k} {v * 1e3:.0f} ms" for k, v in result.timings.items()))
                if args.png:
                    from bite_transfer_planner.viz.plan_png import render_plan

                    render_plan(args.png, scene, result, title=f"{args.food}/{args.preset}, method {args.method}")
            else:
                print(f"bite-transfer plan: {result.status}: {result.message}", file=sys.stderr)
        scene.close()
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)
    return 0 if ok else 1


def _total_under_ce(scene, plan) -> float:
    """The plan's total cost under the comfort+efficiency model with Table II weights (Eq. 14-15),
    so that plans of different methods compare on one scale."""
    from bite_transfer_planner.costs.comfort import ComfortCache
    from bite_transfer_planner.costs.model import CostModel
    from bite_transfer_planner.pipeline import evaluate_plan

    comfort = ComfortCache(scene)
    try:
        return float(evaluate_plan(plan, CostModel.for_method("ce", scene.params), comfort))
    finally:
        comfort.close()


def _pose_dict(t) -> dict:
    from bite_transfer_core.transforms import Pose

    return Pose.from_matrix(t).to_dict()


def cmd_evaluate(args) -> int:
    from bite_transfer_planner.evaluation import table as evaluate

    return int(evaluate.main_from_args(args))


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="bite-transfer", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    noderun.add_subcommands(sub)
    p = sub.add_parser("sample", help="sample, cluster and check goal poses (JSON/PNG)")
    add_scene_arguments(p)
    p.set_defaults(func=cmd_sample)
    p = sub.add_parser("plan", help="plan a bite (goals + h-BiRRT) and write JSON/PNG")
    add_scene_arguments(p)
    p.add_argument("--method", default="ce", help="ce, comfort, efficiency, distance or fixed")
    p.add_argument("--beta-e", type=float, default=None, help="goal efficiency weight (Table II: 1)")
    p.add_argument("--beta-c", type=float, default=None, help="goal comfort weight (Table II: 10)")
    p.add_argument("--gamma-c", type=float, default=None, help="edge comfort weight (Table II: 10)")
    p.add_argument("--timeout", type=float, default=None, help="[s] planning budget (default: rrt_timeout)")
    p.add_argument("--bites", action="store_true", help="multi-bite: plan, bite, re-plan (Appendix E)")
    p.add_argument("--max-bites", type=int, default=None, help="bite limit for --bites (default 5)")
    try:
        from bite_transfer_planner.ros.service_client import add_service_arguments

        add_service_arguments(p)
    except ImportError:  # the planner node's client is optional for in-process planning
        p.set_defaults(service=False)
    p.set_defaults(func=cmd_plan)
    p = sub.add_parser("evaluate", help="simulation tables: Table III and the trade-off sweep")
    try:
        from bite_transfer_planner.evaluation import table as evaluate

        evaluate.add_arguments(p)
    except ImportError:
        pass
    p.set_defaults(func=cmd_evaluate)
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
