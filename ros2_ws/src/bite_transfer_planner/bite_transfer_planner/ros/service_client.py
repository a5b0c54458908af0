"""``bite-transfer plan --service``: send the plan request to a running planner node.

What ``ros2 service call /plan_bite bite_transfer_msgs/srv/PlanBite ...`` would do, with the
request built from the same Scene as the in-process ``plan`` (food mesh and pose on the fork
from ``--food/--preset/--scale``, the mouth from ``--mouth-width/--mouth-height`` at the default
mouth pose).  The node's parameters (N, K, budgets, ...) apply: ``--n/--k`` cannot travel in
the request and are ignored with a warning.

Waits with bounded timeouts: at most ``min(DISCOVERY_TIMEOUT, --service-timeout)`` s for the
service to appear and ``--service-timeout`` s in all for the answer.  Exit codes: 0 SUCCESS,
1 any other status, 3 no node answers (with "no planner node answers /plan_bite within N s",
or "... went away before answering" when the node disappears while we wait).

Also runnable on its own (the same options as ``bite-transfer plan --service``):

    python -m bite_transfer_planner.ros.service_client --food carrot --preset yaw --json plan.json
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

EXIT_NO_SERVICE = 3
DISCOVERY_TIMEOUT = 10.0  # [s] at most this long for the service to appear
GONE_GRACE = 1.0  # [s] the server may be missing this long while we wait for its answer


class ServiceUnavailable(RuntimeError):
    """No server for the service appeared, or none answered, within the timeout."""


def add_service_arguments(parser: argparse.ArgumentParser) -> None:
    """--service, --service-timeout [s], --service-name for ``bite-transfer plan``."""
    parser.add_argument("--service", action="store_true",
                        help="send the request to a running planner node (/plan_bite) instead of "
                             "planning in this process")
    parser.add_argument("--service-timeout", type=float, default=60.0, metavar="S",
                        help="[s] give up when no answer arrives within this time (default 60)")
    parser.add_argument("--service-name", default="/plan_bite", help="the PlanBite service (default /plan_bite)")


def send_request(request, service_name: str = "/plan_bite", timeout: float = 60.0,
                 discovery_timeout: float = DISCOVERY_TIMEOUT):
    """Send one PlanBite request; return (response, round trip [s] from sending to receiving).

    Uses its own rclpy context (initialised and shut down here), so it works whether or not
    the caller has rclpy initialised.  Raises ServiceUnavailable when no server appears within
    min(discovery_timeout, timeout) s or no answer arrives within ``timeout`` s.
    """
    import rclpy
    from bite_transfer_msgs.srv import PlanBite
    from rclpy.executors import SingleThreadedExecutor

    context = rclpy.Context()
    rclpy.init(args=[], context=context)
    try:
        node = rclpy.create_node(f"bite_transfer_cli_{os.getpid()}", context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        try:
            client = node.create_client(PlanBite, service_name)
            t_start = time.monotonic()
            wait = min(discovery_timeout, timeout)
            if not client.wait_for_service(timeout_sec=wait):
                raise ServiceUnavailable(f"no planner node answers {service_name} within {wait:g} s "
                                         "(start one: bite-transfer run bite_transfer_planner planner)")
            t0 = time.perf_counter()
            future = client.call_async(request)
            deadline = t_start + timeout
            gone_since = None
            while not future.done():
                now = time.monotonic()
                if now >= deadline:
                    client.remove_pending_request(future)
                    raise ServiceUnavailable(f"no planner node answers {service_name} within {timeout:g} s "
                                             "(the service exists but sent no answer)")
                executor.spin_until_future_complete(future, timeout_sec=min(0.25, deadline - now))
                if future.done():
                    break
                if client.service_is_ready():
                    gone_since = None
                elif gone_since is None:
                    gone_since = time.monotonic()
                elif time.monotonic() - gone_since > GONE_GRACE:
                    client.remove_pending_request(future)
                    raise ServiceUnavailable(f"the planner node serving {service_name} went away before "
                                             "answering")
            t1 = time.perf_counter()
            return future.result(), t1 - t0
        finally:
            executor.shutdown(timeout_sec=1.0)
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


def call_plan_service(args, scene, method: str, seed: int) -> int:
    """``bite-transfer plan --service``: request a plan for ``scene`` from the running node.

    args: the CLI's namespace (--json, --png, --service-name, --service-timeout; optional
    --timeout [s], --beta-e/--beta-c/--gamma-c, --n/--k, --bites).  Prints the status and
    costs; writes the JSON of the in-process ``plan`` (cli.scene_json + cli.result_json; the
    timings are the node's sampling, clustering and planning plus the round trip, and
    ``path_cost`` is null: the message does not carry it); returns the exit code.
    """
    from bite_transfer_planner.cli import plan as cli
    from bite_transfer_planner.pipeline import Weights
    from bite_transfer_planner.ros.conversions import request_from_scene, response_to_result

    if getattr(args, "bites", False):
        print("bite-transfer plan --service: --bites runs in-process only (the service plans one bite)",
              file=sys.stderr)
        return 2
    if getattr(args, "n", None) is not None or getattr(args, "k", None) is not None:
        print("bite-transfer plan --service: --n/--k are ignored: N and K are the planner node's "
              "parameters n_samples and n_clusters", file=sys.stderr)
    service = getattr(args, "service_name", "/plan_bite")
    timeout = float(getattr(args, "service_timeout", 60.0))
    plan_timeout = float(getattr(args, "timeout", None) or 0.0)
    weights = Weights(getattr(args, "beta_e", None), getattr(args, "beta_c", None), getattr(args, "gamma_c", None))
    request = request_from_scene(scene, method=method or "", seed=seed, timeout=plan_timeout, weights=weights)
    try:
        response, round_trip = send_request(request, service, timeout)
    except ServiceUnavailable as exc:
        print(f"bite-transfer plan --service: {exc}", file=sys.stderr)
        return EXIT_NO_SERVICE
    result = response_to_result(response)
    result.timings["round_trip"] = round_trip
    label = f"{scene.food.food_type}/{getattr(args, 'preset', '?')}"
    t = result.timings
    if result.plan is not None:
        p = result.plan
        print(f"{label} {p.method} via {service}: {result.status}: {result.message}")
        print(f"  J_C {p.comfort_cost:.3f}  J_E {p.efficiency_cost:.3f}  distance {p.distance_cost:.3f} m  "
              f"total {p.total_cost:.3f}  ({len(p.food_poses)} waypoints, {p.times[-1]:.1f} s), "
              f"{len(result.alternatives)} alternatives")
        print(f"  timings: sampling {t['sampling'] * 1e3:.0f} ms, clustering {t['clustering'] * 1e3:.0f} ms, "
              f"planning {t['planning'] * 1e3:.0f} ms, round trip {round_trip * 1e3:.0f} ms")
    else:
        print(f"bite-transfer plan --service: {result.status}: {result.message}", file=sys.stderr)
    if getattr(args, "json", None):
        out = {**cli.scene_json(scene, args), **cli.result_json(result), "service": service}
        if "plan" in out:
            out["plan"]["path_cost"] = None
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)
    if getattr(args, "png", None) and result.plan is not None:
        from bite_transfer_planner.viz.plan_png import render_plan

        render_plan(args.png, scene, result, title=f"{label}, method {result.plan.method} (via {service})")
    return 0 if result.status == "SUCCESS" else 1


def build_parser() -> argparse.ArgumentParser:
    from bite_transfer_planner.cli import plan as cli
    from bite_transfer_planner.pipeline import METHODS

    p = argparse.ArgumentParser(prog="python -m bite_transfer_planner.ros.service_client",
                                description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    cli.add_scene_arguments(p)
    p.add_argument("--method", default="ce", help=f"one of {', '.join(METHODS)}")
    p.add_argument("--beta-e", type=float, default=None, help="goal efficiency weight (default: the node's)")
    p.add_argument("--beta-c", type=float, default=None, help="goal comfort weight (default: the node's)")
    p.add_argument("--gamma-c", type=float, default=None, help="edge comfort weight (default: the node's)")
    p.add_argument("--timeout", type=float, default=None, help="[s] planning budget (default: the node's)")
    add_service_arguments(p)
    return p


def main(argv: list[str] | None = None) -> int:
    from bite_transfer_planner.cli import plan as cli

    args = build_parser().parse_args(argv)
    try:
        scene = cli.build_scene(args)
    except ValueError as exc:
        print(f"bite-transfer plan --service: invalid input: {exc}", file=sys.stderr)
        return 2
    return call_plan_service(args, scene, args.method, args.seed)


if __name__ == "__main__":
    sys.exit(main())
