"""Benchmark: the control loops with the whole graph running (issue #11).

    python -m bite_transfer_control.ros.bench_control_graph [--seconds 10] [--camera] [--normal-priority]

Starts the control graph (ros/control_graph.py: fake_hardware, ft_compensator,
admittance_controller, watchdog, trajectory_follower, each under SCHED_FIFO where permitted; the
camera off unless ``--camera``), calibrates, then keeps bites running (a straight 8 cm path
toward the mouth and back out) for ``--seconds`` and prints, from the nodes' own /diagnostics
(1 s windows while bites run; a loop measured inside its process, so this client's own CPU and
scheduling do not enter the figures):

* the loop rates of the follower and the admittance controller: the median over the windows of
  each window's median and 1st percentile of the per-interval rates, and the worst window's
  1st percentile; and the rate of /cmd_twist as the fake hardware receives it;
* the latency from a raw wrench sample to the /cmd_twist it causes, as the fake hardware sees it:
  the admittance stamps each /cmd_twist with the stamp of the F/T sample it answers (the
  compensator keeps the raw stamp), so its age at arrival is that latency (median of the window
  medians, largest window p99);
* the oldest watchdog status the follower saw at a tick (its timeout is 50 ms);
* each node's CPU share [% of one core] and resident memory over the window, and this client's.

Figures only; exit status 0 unless the graph fails.  The machine is shared: compare within a run.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time

from bite_transfer_core.ros.main import try_shutdown

from bite_transfer_control.rates import SLOW_RATE


def _figures(reports: list[dict], key: str) -> list[float]:
    return [float(r[key]) for r in reports if key in r]


def _windows(diagnostics, t0: float, windows) -> dict[str, list[dict]]:
    """Each node's /diagnostics values (a dict per 1 s report) published while a bite ran."""
    from bite_transfer_core.ros.time import to_seconds

    offset = time.monotonic() - time.time()
    out: dict[str, list[dict]] = {}
    for _, msg in diagnostics:
        t = to_seconds(msg.header.stamp) + offset  # published at (the report covers the second before)
        if t < t0 or not any(a + 1.0 <= t <= b for a, b in windows):
            continue
        for st in msg.status:
            out.setdefault(st.name, []).append({kv.key: kv.value for kv in st.values})
    return out


def _line(label: str, reports: list[dict], prefix: str) -> str:
    med = _figures(reports, f"{prefix} rate median [Hz]")
    p1 = _figures(reports, f"{prefix} rate p1 [Hz]")
    if not med:
        return f"  {label}: no report"
    n = sum(_figures(reports, f"{prefix} intervals"))
    slow = sum(_figures(reports, f"{prefix} intervals under {SLOW_RATE:g} Hz"))
    return (f"  {label}: median {statistics.median(med):.0f} Hz, 1st percentile {statistics.median(p1):.0f} Hz "
            f"(median of {len(med)} windows of 1 s; worst window {min(p1):.0f} Hz); over all {n:.0f} intervals "
            f"{100 * slow / max(n, 1):.2f} % slower than {SLOW_RATE:g} Hz (at most 1 %: the 1st percentile is "
            f"{SLOW_RATE:g} Hz or more)")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--camera", action="store_true", help="render the camera too (10 Hz, 640x480)")
    ap.add_argument("--normal-priority", action="store_true",
                    help="run the nodes under the normal policy (the comparison for SCHED_FIFO)")
    args = ap.parse_args(argv)
    import psutil
    import rclpy

    from bite_transfer_control.ros.control_graph import ControlGraph, GraphClient, realtime_client

    os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    log_dir = tempfile.mkdtemp(prefix="bench_control_graph_")
    graph = ControlGraph(os.path.join(log_dir, "ft_calibration.json"), log_dir, camera=args.camera,
                         realtime=not args.normal_priority)
    if not args.normal_priority:
        realtime_client()
    rclpy.init()
    client = GraphClient(rclpy, "bench_control_graph")
    client.unwatch("/cmd_twist")  # the figures come from the nodes
    try:
        print(f"bench_control_graph: starting the graph (logs in {log_dir}) ...", flush=True)
        graph.start()
        client.wait_ready(90.0)
        print("bench_control_graph: calibrating ...", flush=True)
        cal = client.run_calibration()
        print(f"bench_control_graph: calibrated ({cal.message}); running bites for {args.seconds:g} s ...", flush=True)
        client.reset_watchdog()
        procs = {n: psutil.Process(p.pid) for n, p in graph.procs.items()}
        for p in procs.values():
            p.cpu_percent(None)
        client.watch("/diagnostics")
        me = psutil.Process()
        me.cpu_percent(None)
        t0 = time.monotonic()
        windows = []
        outcomes: dict[int, int] = {}
        while time.monotonic() - t0 < args.seconds:
            try:
                client.reset_watchdog(2.0)  # a spurious fault of the last bite must not end this one
            except RuntimeError as exc:
                print(f"bench_control_graph: {exc}", flush=True)
            plan, mouth = client.straight_plan(length=0.08)
            start = time.monotonic()
            handle = client.send_bite(plan, mouth, retract=0.08)
            res = client.wait(client.result_future(handle), 30.0).result
            windows.append((start, time.monotonic()))
            outcomes[res.status] = outcomes.get(res.status, 0) + 1
            print(f"bench_control_graph: bite {len(windows)}: status {res.status} ({res.message})", flush=True)
        wall = time.monotonic() - t0
        cpu = {n: p.cpu_percent(None) for n, p in procs.items()}
        client_cpu = me.cpu_percent(None)
        rss = {n: p.memory_info().rss / 1e6 for n, p in procs.items()}
        time.sleep(1.2)  # the reports of the last second
        reports = _windows(client.since("/diagnostics", t0), t0, windows)
        policies = {n: graph.policy(n) for n in procs}
    finally:
        client.close()
        graph.stop()
        try_shutdown()
    hw = reports.get("fake_hardware", [])
    print(f"\ncontrol graph, {os.cpu_count()} cores, camera {'on' if args.camera else 'off'}, {wall:.1f} s of bites")
    print(f"  scheduling: {', '.join(f'{n} {p}' for n, p in policies.items())}")
    print(f"  bites by ExecuteBite status (0 SUCCEEDED, 2 ABORTED_WATCHDOG, ...): {dict(sorted(outcomes.items()))}")
    print(_line("follower loop        ", reports.get("trajectory_follower", []), "control"))
    print(_line("admittance loop      ", reports.get("admittance_controller", []), "control"))
    print(_line("/cmd_twist at the arm", hw, "cmd_twist"))
    age_med, age_p99 = _figures(hw, "cmd_twist age median [ms]"), _figures(hw, "cmd_twist age p99 [ms]")
    if age_med:
        print(f"  raw F/T sample -> /cmd_twist at the arm: median {statistics.median(age_med):.1f} ms, "
              f"p99 {max(age_p99):.1f} ms (largest window)")
    wd = _figures(reports.get("trajectory_follower", []), "largest watchdog status age [ms]")
    if wd:
        print(f"  oldest watchdog status at a follower tick: {max(wd):.0f} ms "
              f"(median window {statistics.median(wd):.0f} ms)")
    print("  CPU [% of one core] and RSS [MB] per node:")
    for n in cpu:
        print(f"    {n:<22}{cpu[n]:>6.0f} %{rss[n]:>8.0f} MB")
    print(f"    {'total':<22}{sum(cpu.values()):>6.0f} %")
    print(f"    {'(this client)':<22}{client_cpu:>6.0f} %")
    return 0


if __name__ == "__main__":
    sys.exit(main())
