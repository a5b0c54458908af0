"""Benchmark: the control loops with the whole graph running (issue #11).

    python -m bite_transfer_control.ros.bench_control_graph [--seconds 10] [--camera]

Starts the control graph (ros/control_graph.py: fake_hardware, ft_compensator,
admittance_controller, watchdog, trajectory_follower; the camera off unless ``--camera``),
calibrates, then keeps bites running (a straight 8 cm path toward the mouth and back out)
for ``--seconds`` and prints

* the loop rates (median and 1st percentile of the per-interval rates) of the follower
  (/cmd_twist_nominal) and the admittance controller (/cmd_twist), as received here, while a
  bite runs;
* the latency from a raw wrench sample to the /cmd_twist it causes (median, p99): the
  admittance stamps each /cmd_twist with the stamp of the F/T sample it answers (the
  compensator keeps the raw stamp), so the latency is its arrival here minus that stamp
  (one wall clock on one machine);
* each node's CPU share [% of one core] and resident memory over the window.

Figures only; exit status 0 unless the graph fails.  The machine is shared: compare within a run.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import threading
import time

import numpy as np


def _rates(times) -> tuple[float, float]:
    d = np.diff(np.asarray(times))
    d = d[d > 0]
    if len(d) == 0:
        return float("nan"), float("nan")
    r = 1.0 / d
    return float(np.median(r)), float(np.percentile(r, 1))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--camera", action="store_true", help="render the camera too (10 Hz, 640x480)")
    args = ap.parse_args(argv)
    import psutil
    import rclpy
    from bite_transfer_core.ros.time import to_seconds
    from geometry_msgs.msg import TwistStamped
    from rclpy.qos import QoSProfile

    from bite_transfer_control.ros.control_graph import ControlGraph, GraphClient

    os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    log_dir = tempfile.mkdtemp(prefix="bench_control_graph_")
    graph = ControlGraph(os.path.join(log_dir, "ft_calibration.json"), log_dir, camera=args.camera)
    rclpy.init()
    client = GraphClient(rclpy, "bench_control_graph")
    nominal: list[float] = []
    lock = threading.Lock()
    active = threading.Event()

    def on_nominal(_msg):
        if active.is_set():
            with lock:
                nominal.append(time.monotonic())
    client.node.create_subscription(TwistStamped, "/cmd_twist_nominal", on_nominal, QoSProfile(depth=50))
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
        t0 = time.monotonic()
        active.set()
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
        active.clear()
        wall = time.monotonic() - t0
        cpu = {n: p.cpu_percent(None) for n, p in procs.items()}
        rss = {n: p.memory_info().rss / 1e6 for n, p in procs.items()}
        cmd = [(t, m) for t, m in client.since("/cmd_twist", t0) if any(a <= t <= b for a, b in windows)]
        latency = np.array([t_arr - (to_seconds(m.header.stamp) - time.time() + time.monotonic())
                            for t_arr, m in cmd])
        # arrival (monotonic) minus the stamp moved to the monotonic clock (wall and monotonic both tick
        # at one rate; the offset is taken now, so a latency is stamp-to-arrival on one clock)
        with lock:
            nominal_times = list(nominal)
    finally:
        client.close()
        graph.stop()
        rclpy.try_shutdown()
    f_med, f_p1 = _rates(nominal_times)
    a_med, a_p1 = _rates([t for t, _ in cmd])
    print(f"\ncontrol graph, {os.cpu_count()} cores, camera {'on' if args.camera else 'off'}, {wall:.1f} s of bites")
    print(f"  bites by ExecuteBite status (0 SUCCEEDED, 2 ABORTED_WATCHDOG, ...): {dict(sorted(outcomes.items()))}")
    print(f"  follower loop (/cmd_twist_nominal): median {f_med:.0f} Hz, 1st percentile {f_p1:.0f} Hz")
    print(f"  admittance loop (/cmd_twist):       median {a_med:.0f} Hz, 1st percentile {a_p1:.0f} Hz")
    if len(latency):
        print(f"  raw F/T sample -> /cmd_twist: median {np.median(latency) * 1e3:.1f} ms, "
              f"p99 {np.percentile(latency, 99) * 1e3:.1f} ms ({len(latency)} commands)")
    print("  CPU [% of one core] and RSS [MB] per node:")
    for n in cpu:
        print(f"    {n:<22}{cpu[n]:>6.0f} %{rss[n]:>8.0f} MB")
    print(f"    {'total':<22}{sum(cpu.values()):>6.0f} %")
    return 0


if __name__ == "__main__":
    sys.exit(main())
