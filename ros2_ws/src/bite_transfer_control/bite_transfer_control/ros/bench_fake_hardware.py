"""Benchmark: the rates the fake_hardware node achieves in real time, its CPU share and memory.

    python -m bite_transfer_control.ros.bench_fake_hardware [--seconds 10] [--json out.json] [-- ROS_ARGS...]

Starts the node (``python -m bite_transfer_control.nodes.fake_hardware``, this shell's
ROS_DOMAIN_ID or a fresh one) with its defaults (1 kHz physics, F/T 500 Hz, joints 100 Hz,
camera 640x480 at 10 Hz), lets it warm up, then measures two phases of ``--seconds`` each:

* **no subscribers** (only /diagnostics): the rates as the node publishes them (its own
  ``RateMeter``: wall time of each message), the physics loop's lag and overruns;
* **a subscriber on every topic** (this process, reliable for the images as they are
  offered): the same publisher-side rates, and the arrival rates seen here.

Per stream it prints the median and the 1st percentile of the per-interval rates (1 / the
time between two consecutive messages) of /ft_sensor/raw, /joint_states and the camera,
and for the node (physics process + camera child) the CPU share [% of one core, averaged
over the phase] and the resident memory [MB].  Figures only; exit status 0 unless the node
fails.  The machine is shared: run it twice and compare within one run.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import threading
import time

import numpy as np
from bite_transfer_core.ros.main import try_shutdown

STREAMS = ("ft", "joint_states", "camera")


def _rates(times: list[float]) -> tuple[float, float, int]:
    d = np.diff(np.asarray(times))
    d = d[d > 0]
    if len(d) == 0:
        return float("nan"), float("nan"), len(times)
    r = 1.0 / d
    return float(np.median(r)), float(np.percentile(r, 1)), len(times)


def _cpu_and_rss(proc) -> tuple[float, float]:
    """(user + system CPU seconds, resident MB) of the process and its children."""
    total, rss = 0.0, 0.0
    for p in [proc, *proc.children(recursive=True)]:
        try:
            t = p.cpu_times()
            total += t.user + t.system
            rss += p.memory_info().rss / 1e6
        except Exception:  # noqa: BLE001 - a child that just ended
            pass
    return total, rss


class Listener:
    """Subscriptions in this process: arrival wall times per topic, and the node's diagnostics."""

    def __init__(self, node):
        self.node = node
        self.lock = threading.Lock()
        self.arrivals: dict[str, list[float]] = {}
        self.diagnostics: list[dict] = []
        self.subs = []

    def watch_diagnostics(self):
        from diagnostic_msgs.msg import DiagnosticArray

        def on_diag(msg):
            with self.lock:
                for st in msg.status:
                    if st.name == "fake_hardware":
                        self.diagnostics.append({kv.key: kv.value for kv in st.values})
        self.node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 10)

    def subscribe_all(self):
        from bite_transfer_msgs.msg import BiteEvent, FoodGeometry, MouthState
        from geometry_msgs.msg import PoseStamped, WrenchStamped
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
        from sensor_msgs.msg import CameraInfo, Image, JointState

        from bite_transfer_control.ros.camera_publisher import CAMERA_QOS

        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        for topic, typ, qos in (("/ft_sensor/raw", WrenchStamped, qos_profile_sensor_data),
                                ("/joint_states", JointState, qos_profile_sensor_data),
                                ("/ee_pose", PoseStamped, qos_profile_sensor_data),
                                ("/camera/color/image_raw", Image, CAMERA_QOS),
                                ("/camera/depth/image_raw", Image, CAMERA_QOS),
                                ("/camera/camera_info", CameraInfo, CAMERA_QOS),
                                ("/sim/mouth_state", MouthState, qos_profile_sensor_data),
                                ("/sim/food_geometry", FoodGeometry, latched),
                                ("/sim/bite", BiteEvent, 10)):
            def on_msg(_msg, topic=topic):
                t = time.monotonic()
                with self.lock:
                    self.arrivals.setdefault(topic, []).append(t)
            self.subs.append(self.node.create_subscription(typ, topic, on_msg, qos))

    def reset(self):
        with self.lock:
            self.arrivals = {k: [] for k in self.arrivals}
            self.diagnostics = []


def _phase(listener: Listener, ps_proc, seconds: float) -> dict:
    listener.reset()
    cpu0, _ = _cpu_and_rss(ps_proc)
    t0 = time.monotonic()
    time.sleep(seconds)
    cpu1, rss = _cpu_and_rss(ps_proc)
    wall = time.monotonic() - t0
    with listener.lock:
        diags = list(listener.diagnostics)
        arrivals = {k: list(v) for k, v in listener.arrivals.items()}
    out = {"cpu_percent": 100.0 * (cpu1 - cpu0) / wall, "rss_mb": rss, "published": {}, "received": {}}
    for s in STREAMS:
        med = [float(d[f"{s} rate median [Hz]"]) for d in diags if f"{s} rate median [Hz]" in d]
        p1 = [float(d[f"{s} rate p1 [Hz]"]) for d in diags if f"{s} rate p1 [Hz]" in d]
        out["published"][s] = (float(np.median(med)) if med else float("nan"), min(p1) if p1 else float("nan"))
    topics = {"ft": "/ft_sensor/raw", "joint_states": "/joint_states", "camera": "/camera/color/image_raw"}
    for s, topic in topics.items():
        if topic in arrivals:
            out["received"][s] = _rates(arrivals[topic])
    lags = [float(d.get("max lag [ms]", "nan")) for d in diags]
    out["max_lag_ms"] = max(lags) if lags else float("nan")
    out["overruns"] = int(diags[-1]["overruns"]) - int(diags[0]["overruns"]) if len(diags) > 1 else 0
    return out


def _print(name: str, r: dict) -> None:
    print(f"\n{name}: node CPU {r['cpu_percent']:.0f} % of one core (physics + camera processes), "
          f"RSS {r['rss_mb']:.0f} MB, loop lag max {r['max_lag_ms']:.1f} ms, {r['overruns']} overruns")
    print(f"  {'stream':<14}{'published median':>18}{'p1':>9}{'received median':>18}{'p1':>9}{'msgs':>7}")
    for s in STREAMS:
        pm, pp = r["published"].get(s, (float("nan"),) * 2)
        rm, rp, n = r["received"].get(s, (float("nan"), float("nan"), 0))
        print(f"  {s:<14}{pm:>15.1f} Hz{pp:>6.1f} Hz{rm:>15.1f} Hz{rp:>6.1f} Hz{n:>7}")


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    extra = []
    if "--" in argv:
        i = argv.index("--")
        argv, extra = argv[:i], argv[i + 1:]
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=10.0, help="length of each phase [s]")
    ap.add_argument("--warmup", type=float, default=5.0, help="wait this long after the node is up [s]")
    ap.add_argument("--json", help="also write the figures to this JSON file")
    args = ap.parse_args(argv)
    import psutil

    os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    cmd = [sys.executable, "-m", "bite_transfer_control.nodes.fake_hardware"]
    if extra:
        cmd += ["--ros-args", *extra]
    print(f"bench_fake_hardware: starting {' '.join(cmd)} (ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']})", flush=True)
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT, start_new_session=True)
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    rclpy.init()
    node = rclpy.create_node("bench_fake_hardware")
    listener = Listener(node)
    listener.watch_diagnostics()
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    spin = threading.Thread(target=executor.spin, daemon=True)
    spin.start()
    results = {}
    try:
        deadline = time.monotonic() + 60.0
        while not listener.diagnostics:
            if proc.poll() is not None or time.monotonic() > deadline:
                print("bench_fake_hardware: the node did not come up", file=sys.stderr)
                return 1
            time.sleep(0.2)
        print(f"bench_fake_hardware: node up; warming up {args.warmup:g} s", flush=True)
        time.sleep(args.warmup)
        ps_proc = psutil.Process(proc.pid)
        print(f"bench_fake_hardware: phase 1, no subscribers, {args.seconds:g} s ...", flush=True)
        results["no_subscribers"] = _phase(listener, ps_proc, args.seconds)
        listener.subscribe_all()
        time.sleep(2.0)  # discovery
        print(f"bench_fake_hardware: phase 2, a subscriber on every topic, {args.seconds:g} s ...", flush=True)
        results["all_subscribed"] = _phase(listener, ps_proc, args.seconds)
    finally:
        executor.shutdown()
        node.destroy_node()
        try_shutdown()
        proc.send_signal(2)
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
    print(f"\nfake_hardware in real time, {os.cpu_count()} cores; rates per interval (1 / gap between "
          "two messages), published = as the node sends them, received = arriving here")
    _print("no subscribers", results["no_subscribers"])
    _print("a subscriber on every topic", results["all_subscribed"])
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
