"""Benchmark: what the /plan_bite service adds on top of planning (issue #5: <= 10 ms median).

    python -m bite_transfer_planner.ros.bench_service [--requests 20] [--reference] [--preset vertical] [--n 150 --k 15]

Starts the planner node as a subprocess (``bite-transfer run bite_transfer_planner planner``, in
this shell's ROS_DOMAIN_ID) and, N times, sends the request (the carrot preset's Scene, same
seed) through the service and then plans the same problem in this process with
BitePlanner.plan (interleaved: both see the same machine load, one plans at a time).  Prints
the medians of

* round trip: call_async -> response, seen by the client [ms];
* node-reported planning: sampling + clustering + planning time of the response (the
  planner's whole pipeline, measured inside BitePlanner.plan) [ms];
* in-process: BitePlanner.plan wall time for the same scene and seed [ms];
* overhead = round trip - node-reported planning (request/response conversion, the worker
  hand-off, DDS on loopback, (de)serialisation on both ends) and round trip - in-process
  (paired per request; carries the run-to-run noise of the planning time itself).

One warm-up request is not counted.  Figures only; the exit status is 0 unless the node fails.

``--reference`` also measures the floor of this machine's rclpy + DDS for the same exchange:
a minimal PlanBite server (``--serve-reference``: the node's threading — a MultiThreadedExecutor,
a reentrant service callback waiting on a threading.Event set by a worker thread — but no
conversion or planning) answers the same request with the node's own warm-up response after
holding it for the node's median planning time, with the same interleaved in-process plans.
Its overhead is what any rclpy service with these messages costs here; the difference is what
the planner node adds.
"""

from __future__ import annotations

import argparse
import gc
import os
import statistics
import sys
import time

from bite_transfer_core.ros.main import try_shutdown

GOAL_MS = 10.0


def _median_ms(xs) -> float:
    return 1e3 * statistics.median(xs)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--requests", type=int, default=20)
    ap.add_argument("--food", default="carrot")
    ap.add_argument("--preset", default="vertical")
    ap.add_argument("--method", default="ce")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--n", type=int, default=None, help="node parameter n_samples (default: Table II)")
    ap.add_argument("--k", type=int, default=None, help="node parameter n_clusters (default: Table II)")
    ap.add_argument("--node-log", default=None,
                    help="write the node's output (debug level: per-request overhead stages) to this file")
    ap.add_argument("--reference", action="store_true",
                    help="also measure a minimal server with the same messages (the rclpy + DDS floor)")
    ap.add_argument("--serve-reference", default=None, metavar="RESPONSE_FILE", help=argparse.SUPPRESS)
    ap.add_argument("--hold", type=float, default=0.5, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.serve_reference:
        return serve_reference(args.serve_reference, args.hold)

    import subprocess
    import tempfile

    from rclpy.serialization import serialize_message

    from bite_transfer_planner.params import PlannerParams
    from bite_transfer_planner.ros.request import request_from_scene
    from bite_transfer_planner.scene import Scene

    table_ii = PlannerParams()
    params = PlannerParams(n_samples=table_ii.n_samples if args.n is None else args.n,
                           n_clusters=table_ii.n_clusters if args.k is None else args.k)
    scene = Scene.build(args.food, args.preset, params=params)
    request = request_from_scene(scene, method=args.method, seed=args.seed)

    root = os.environ.get("BITE_TRANSFER_ROOT", "")
    cli = os.path.join(root, ".venv", "bin", "bite-transfer") if root else "bite-transfer"
    changes = {"n_samples": params.n_samples, "n_clusters": params.n_clusters}
    ros_args = [a for k, v in changes.items() for a in ("-p", f"{k}:={v}")]
    if args.node_log:
        ros_args += ["--log-level", "planner:=debug"]
    log = open(args.node_log, "w") if args.node_log else subprocess.DEVNULL  # noqa: SIM115
    node_cmd = [cli, "run", "bite_transfer_planner", "planner", "--ros-args", *ros_args]
    run = _measure(node_cmd, log, request, params, args.method, args.requests, "the planner node")
    if run is None:
        return 1
    round_trips, node_totals, in_process, convert, respond, resp = run
    n_alt, n_wp = len(resp.alternatives), len(resp.plan.food_poses)

    overhead = [rt - tot for rt, tot in zip(round_trips, node_totals)]
    paired = [rt - t for rt, t in zip(round_trips, in_process)]
    med_rt, med_node, med_in = _median_ms(round_trips), _median_ms(node_totals), _median_ms(in_process)
    med_over = _median_ms(overhead)
    print(f"bench_service: {args.food}/{args.preset}, method {args.method}, N={params.n_samples} "
          f"K={params.n_clusters}, {args.requests} requests (+1 warm-up), plan with {n_wp} waypoints and "
          f"{n_alt} alternatives ({len(serialize_message(resp))} B response, {len(serialize_message(request))} B "
          f"request), ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID', '0')}")
    print(f"  round trip (service)            median {med_rt:8.1f} ms  (min {1e3 * min(round_trips):.1f}, "
          f"max {1e3 * max(round_trips):.1f})")
    print(f"  planning reported by the node   median {med_node:8.1f} ms")
    print(f"  in-process BitePlanner.plan     median {med_in:8.1f} ms")
    print(f"  overhead: round trip - node's planning time   median {med_over:6.2f} ms  "
          f"(min {1e3 * min(overhead):.2f}, max {1e3 * max(overhead):.2f})")
    print(f"  overhead: round trip - in-process (paired)    median {_median_ms(paired):6.2f} ms  "
          f"(plan-time noise: in-process min {1e3 * min(in_process):.1f}, max {1e3 * max(in_process):.1f} ms)")
    print(f"  of which request -> library {_median_ms(convert):.2f} ms, result -> response "
          f"{_median_ms(respond):.2f} ms (in-process measurement)")
    if args.reference:
        with tempfile.NamedTemporaryFile(suffix=".cdr") as f:
            f.write(serialize_message(resp))
            f.flush()
            ref_cmd = [sys.executable, "-m", "bite_transfer_planner.ros.bench_service", "--serve-reference", f.name,
                       "--hold", f"{statistics.median(node_totals):.4f}"]
            ref = _measure(ref_cmd, subprocess.DEVNULL, request, params, args.method, args.requests,
                           "the reference server")
        if ref is None:
            return 1
        ref_over = [rt - tot for rt, tot in zip(ref[0], ref[1])]
        med_ref = _median_ms(ref_over)
        print(f"  reference: minimal rclpy server, same request and response, no conversion or planning: "
              f"overhead median {med_ref:6.2f} ms (min {1e3 * min(ref_over):.2f}, max {1e3 * max(ref_over):.2f})")
        print(f"  so the planner node adds {med_over - med_ref:.2f} ms to this machine's rclpy + DDS floor")
    print(f"  goal <= {GOAL_MS:g} ms median overhead: {'met' if med_over <= GOAL_MS else 'NOT met'}")
    return 0


def _measure(server_cmd, log, request, params, method, n_requests, what):
    """Start ``server_cmd``; warm up, then ``n_requests`` times: call /plan_bite, then plan the
    same request in this process.  (round trips, server-reported planning times, in-process
    plan times, request conversions, response conversions [s], the warm-up response), or None
    when the server fails."""
    import subprocess

    import rclpy
    from bite_transfer_msgs.srv import PlanBite
    from rclpy.executors import SingleThreadedExecutor

    from bite_transfer_planner.pipeline import BitePlanner, Status
    from bite_transfer_planner.ros import conversions as conv
    from bite_transfer_planner.ros.request import request_to_problem

    proc = subprocess.Popen(server_cmd, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    context = rclpy.Context()
    rclpy.init(args=[], context=context)
    round_trips, node_totals, in_process, convert, respond = [], [], [], [], []
    try:
        # A plain client: no parameter services or rosout of its own in its wait set.
        node = rclpy.create_node(f"bench_service_{os.getpid()}", context=context, start_parameter_services=False,
                                 enable_rosout=False)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        client = node.create_client(PlanBite, "/plan_bite")
        if not client.wait_for_service(timeout_sec=30.0):
            print(f"bench_service: {what} did not come up within 30 s", file=sys.stderr)
            return None

        def call():
            t0 = time.perf_counter()
            future = client.call_async(request)
            executor.spin_until_future_complete(future, timeout_sec=120.0)
            t1 = time.perf_counter()
            if not future.done():
                raise RuntimeError(f"{what}: no answer within 120 s")
            return future.result(), t1 - t0

        def plan_here(planner):
            t0 = time.perf_counter()
            prob = request_to_problem(request, params, method)
            t1 = time.perf_counter()
            result = planner.plan(prob.scene, prob.method, prob.weights, prob.seed, prob.timeout, prob.start_q)
            t2 = time.perf_counter()
            conv.result_to_response(result, prob.T_source_food)
            t3 = time.perf_counter()
            prob.scene.close()
            return t1 - t0, t2 - t1, t3 - t2

        with BitePlanner() as planner:
            warm, _ = call()  # warm-up (first DDS exchange, the node's first plan)
            plan_here(planner)
            # What is loaded now lives for the whole run: keep it out of the collector's scans
            # (a full collection while a response is decoded would be counted as overhead).
            gc.collect()
            gc.freeze()
            if Status(warm.status) is not Status.SUCCESS:
                print(f"bench_service: {what}: warm-up request: {conv.status_name(warm.status)}: {warm.message}",
                      file=sys.stderr)
                return None
            # Interleaved, so that both see the same machine load; one process plans at a time.
            for i in range(n_requests):
                resp, rt = call()
                p = resp.plan
                round_trips.append(rt)
                node_totals.append(p.sampling_time + p.clustering_time + p.planning_time)
                c, t, r = plan_here(planner)
                convert.append(c)
                in_process.append(t)
                respond.append(r)
                print(f"\r  {what}: {i + 1}/{n_requests} requests", end="", file=sys.stderr, flush=True)
            print(file=sys.stderr)
        gc.unfreeze()
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
    finally:
        try_shutdown(context)
        try:
            os.killpg(proc.pid, 2)
            proc.wait(timeout=5.0)
        except (ProcessLookupError, subprocess.TimeoutExpired):
            proc.kill()
    return round_trips, node_totals, in_process, convert, respond, warm


def serve_reference(response_file: str, hold: float) -> int:
    """The minimal server of ``--reference``: the planner node's threading around a stored answer."""
    import queue
    import threading

    import rclpy
    from bite_transfer_msgs.srv import PlanBite
    from rclpy.callback_groups import ReentrantCallbackGroup
    from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
    from rclpy.serialization import deserialize_message

    with open(response_file, "rb") as f:
        answer = deserialize_message(f.read(), PlanBite.Response)
    jobs: queue.Queue = queue.Queue()

    def worker():
        while True:
            done, held = jobs.get()
            t0 = time.perf_counter()
            time.sleep(hold)  # stands for BitePlanner.plan; reported as the planning time, as the node does
            held.append(time.perf_counter() - t0)
            done.set()

    def on_request(request, response):
        done, held = threading.Event(), []
        jobs.put((done, held))
        done.wait()
        answer.plan.sampling_time = answer.plan.clustering_time = 0.0
        answer.plan.planning_time = held[0]
        return answer

    rclpy.init()
    node = rclpy.create_node("bench_service_reference")
    node.create_service(PlanBite, "/plan_bite", on_request, callback_group=ReentrantCallbackGroup())
    threading.Thread(target=worker, daemon=True).start()
    executor = MultiThreadedExecutor(num_threads=4)
    executor.add_node(node)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
