"""``bite-transfer plan``: the whole planner (goals + h-BiRRT, pipeline.py) on one scene, as
JSON and PNG; ``--bites``: multi-bite re-planning (multibite.py, Appendix E); ``--service``:
the same request sent to a running planner node instead (ros/service_client.py).

With ``--service`` the request is built from the same Scene as the in-process plan (food mesh
and pose on the fork from ``--food/--preset/--scale``, the mouth from
``--mouth-width/--mouth-height`` at the default mouth pose).  The node's parameters (N, K,
budgets, ...) apply: ``--n/--k`` cannot travel in the request and are ignored with a warning;
``--bites`` runs in-process only.  The JSON is the in-process one, with ``"service"`` added;
its timings are the node's sampling, clustering and planning plus the round trip, and
``path_cost`` is null (the message does not carry it).

Exit codes: 0 a plan (SUCCESS; with --bites: at least one bite planned), 1 no plan (the
status and reason on stderr), 2 bad input (the message names the field; --bites with
--service), 3 no planner node answered (--service).
"""

from __future__ import annotations

import argparse
import sys

from bite_transfer_planner.cli import common

EXIT_NO_SERVICE = 3


def add_service_arguments(parser: argparse.ArgumentParser) -> None:
    """--service, --service-timeout [s], --service-name."""
    parser.add_argument("--service", action="store_true",
                        help="send the request to a running planner node (/plan_bite) instead of "
                             "planning in this process")
    parser.add_argument("--service-timeout", type=float, default=60.0, metavar="S",
                        help="[s] give up when no answer arrives within this time (default 60)")
    parser.add_argument("--service-name", default="/plan_bite", help="the PlanBite service (default /plan_bite)")


class PlanVerb:
    """The ``plan`` verb."""

    description = "plan a bite (goals + h-BiRRT) and write JSON/PNG"

    def add_arguments(self, parser: argparse.ArgumentParser) -> None:
        common.add_scene_arguments(parser)
        parser.add_argument("--method", default="ce", help="ce, comfort, efficiency, distance or fixed")
        parser.add_argument("--beta-e", type=float, default=None, help="goal efficiency weight (Table II: 1)")
        parser.add_argument("--beta-c", type=float, default=None, help="goal comfort weight (Table II: 10)")
        parser.add_argument("--gamma-c", type=float, default=None, help="edge comfort weight (Table II: 10)")
        parser.add_argument("--timeout", type=float, default=None,
                            help="[s] planning budget (default: rrt_timeout)")
        parser.add_argument("--bites", action="store_true", help="multi-bite: plan, bite, re-plan (Appendix E)")
        parser.add_argument("--max-bites", type=int, default=None, help="bite limit for --bites (default 5)")
        add_service_arguments(parser)

    def main(self, args: argparse.Namespace) -> int:
        from bite_transfer_planner.costs.model import Weights
        from bite_transfer_planner.pipeline import METHODS

        if args.method not in METHODS:
            raise ValueError(f"method: unknown '{args.method}', expected one of {', '.join(METHODS)}")
        scene = common.build_scene(args)
        try:
            weights = Weights(args.beta_e, args.beta_c, args.gamma_c)
            if args.service:
                return plan_service(args, scene, weights)
            if args.bites:
                return plan_bites(args, scene, weights)
            return plan_one(args, scene, weights)
        finally:
            scene.close()


def plan_one(args, scene, weights) -> int:
    """One bite in this process; prints the status, costs and timings; writes --json/--png."""
    from bite_transfer_planner.pipeline import BitePlanner

    out = common.scene_json(scene, args)
    with BitePlanner() as planner:
        result = planner.plan(scene, args.method, weights, args.seed, args.timeout)
        out.update(common.result_json(result))
        ok = result.plan is not None
        if ok:
            ce_total = total_under_ce(scene, result.plan)
            out["plan"]["total_cost_under_ce"] = ce_total
            print(f"{args.food}/{args.preset} {args.method}: {result.status.name}: {result.message}")
            print("  " + common.costs_line(result.plan) + f"  [under the ce cost: {ce_total:.3f}]")
            print("  timings: " + ", ".join(f"{k} {v * 1e3:.0f} ms" for k, v in result.timings.items()))
            if args.png:
                common.use_file_backend()
                from bite_transfer_planner.viz.plan_png import render_plan

                render_plan(args.png, scene, result, title=f"{args.food}/{args.preset}, method {args.method}")
        else:
            print(f"bite-transfer plan: {result.status.name}: {result.message}", file=sys.stderr)
    if args.json:
        common.write_json(args.json, out)
    return 0 if ok else 1


def plan_bites(args, scene, weights) -> int:
    """Bite after bite (--bites); one JSON entry per bite with the mesh that is left."""
    from bite_transfer_planner.multibite import plan_bites as plan_multi
    from bite_transfer_planner.pipeline import BitePlanner, Status

    out = common.scene_json(scene, args)
    with BitePlanner() as planner:
        multi = plan_multi(planner, scene, args.method, weights, args.seed, max_bites=args.max_bites)
        out["bites"] = []
        for b in multi.bites:
            entry = common.result_json(b.result)
            entry["volume_before"] = b.volume_before
            entry["volume_after"] = b.volume_after
            entry["mesh_left"] = None if b.food_after is None else {
                "vertices": b.food_after.vertices.tolist(), "faces": b.food_after.faces.tolist(),
                "pose_on_fork": common.pose_dict(b.T_fork_food_after)}
            out["bites"].append(entry)
        out["status"] = Status.SUCCESS.name if multi.ok else multi.bites[-1].result.status.name
        out["message"] = multi.reason
        for b in multi.bites:
            line = common.costs_line(b.result.plan) if b.result.plan is not None else b.result.message
            print(f"bite {b.index + 1}: {b.result.status.name}  {line}  "
                  f"volume {b.volume_before * 1e6:.2f} -> {b.volume_after * 1e6:.2f} cm^3")
        print(multi.reason)
        if args.png and multi.ok:
            common.use_file_backend()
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
    if args.json:
        common.write_json(args.json, out)
    return 0 if multi.ok else 1


def plan_service(args, scene, weights) -> int:
    """--service: the request for ``scene`` sent to the running node; prints the status and
    costs, writes --json/--png; the exit code (3: no node answered)."""
    from bite_transfer_planner.pipeline import Status
    from bite_transfer_planner.ros.service_client import ServiceUnavailable, plan_via_service

    if args.bites:
        print("bite-transfer plan --service: --bites runs in-process only (the service plans one bite)",
              file=sys.stderr)
        return 2
    if args.n is not None or args.k is not None:
        print("bite-transfer plan --service: --n/--k are ignored: N and K are the planner node's "
              "parameters n_samples and n_clusters", file=sys.stderr)
    service = args.service_name
    try:
        result = plan_via_service(scene, args.method, args.seed, weights, float(args.timeout or 0.0),
                                  service, float(args.service_timeout))
    except ServiceUnavailable as exc:
        print(f"bite-transfer plan --service: {exc}", file=sys.stderr)
        return EXIT_NO_SERVICE
    label = f"{scene.food.food_type}/{args.preset}"
    t = result.timings
    if result.plan is not None:
        p = result.plan
        print(f"{label} {p.method} via {service}: {result.status.name}: {result.message}")
        print(f"  J_C {p.comfort_cost:.3f}  J_E {p.efficiency_cost:.3f}  distance {p.distance_cost:.3f} m  "
              f"total {p.total_cost:.3f}  ({len(p.food_poses)} waypoints, {p.times[-1]:.1f} s), "
              f"{len(result.alternatives)} alternatives")
        print(f"  timings: sampling {t['sampling'] * 1e3:.0f} ms, clustering {t['clustering'] * 1e3:.0f} ms, "
              f"planning {t['planning'] * 1e3:.0f} ms, round trip {t['round_trip'] * 1e3:.0f} ms")
    else:
        print(f"bite-transfer plan --service: {result.status.name}: {result.message}", file=sys.stderr)
    if args.json:
        out = {**common.scene_json(scene, args), **common.result_json(result), "service": service}
        if "plan" in out:
            out["plan"]["path_cost"] = None
        common.write_json(args.json, out)
    if args.png and result.plan is not None:
        common.use_file_backend()
        from bite_transfer_planner.viz.plan_png import render_plan

        render_plan(args.png, scene, result, title=f"{label}, method {result.plan.method} (via {service})")
    return 0 if result.status == Status.SUCCESS else 1


def total_under_ce(scene, plan) -> float:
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


if __name__ == "__main__":
    sys.exit(common.standalone(PlanVerb(), None, "bite-transfer plan"))
