"""The perception nodes against the fake hardware: their accuracy and their speed (issue 12).

    python -m bite_transfer_bringup.perception_bench [--part tracker|food|all] [--out docs/results]

``tracker`` (fake_hardware + mouth_tracker, camera at 10 Hz): the landmark model's and the whole
tracker's time per frame (median, p95; from the node's /diagnostics, i.e. on the live frames in the
node's own process), the camera-to-/mouth_state latency (arrival here minus the frame's stamp; both on
this machine's clock), and the accuracy against /sim/mouth_state with the head still and moving.

``food`` (the control graph of bite_transfer_control with the camera, and food_perception with active
views through the trajectory follower): the four food types at two sizes each (/sim/set_food), one
/perceive_food each, against the ground truth (extents, centroid, main axis, volume) with the time
of each request; plus one passive request.  The graph runs under SCHED_FIFO as in the control tests;
with the camera rendering on the same two cores, the kernel's fair server lends the normal-policy
tasks (the render, the fit) up to 50 ms a second ahead of the real-time loops, so the F/T stream and
the watchdog's status had 50-107 ms gaps: the streams' timeouts are those of bite-transfer bringup's
graph here (config/feeding_graph.yaml: 0.2 s; the nodes' defaults are 0.05 s).

With ``--out`` it writes perception.json, perception.md and perception.png (the tables and the
errors per case).  Progress goes to stderr.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from contextlib import contextmanager

import numpy as np
from bite_transfer_core.ros.main import try_shutdown

from bite_transfer_bringup.graph import default_graph_path, parse_graph, stream_timeouts

FOOD_CASES = (("carrot", 1.0), ("carrot", 1.3), ("cantaloupe", 1.0), ("cantaloupe", 0.8), ("celery", 1.0),
              ("celery", 1.3), ("strawberry", 1.0), ("strawberry", 0.8))
BOUNDS = {"extents_mm": 3.0, "centroid_mm": 3.0, "axis_deg": 10.0, "volume_pct": 15.0}


def progress(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def _pose(p) -> np.ndarray:
    from bite_transfer_core.transforms import pose_to_matrix

    return pose_to_matrix(np.array([p.position.x, p.position.y, p.position.z]),
                          np.array([p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w]))


def food_errors(food, truth) -> dict:
    """The errors of a perceived FoodGeometry against the true one."""
    a, b = _pose(food.pose_on_fork), _pose(truth.pose_on_fork)
    ext = lambda m: np.sort([m.extents.x, m.extents.y, m.extents.z])  # noqa: E731
    return {"type": food.food_type, "true_type": truth.food_type,
            "extents_mm": float(np.max(np.abs(ext(food) - ext(truth))) * 1e3),
            "centroid_mm": float(np.linalg.norm(a[:3, 3] - b[:3, 3]) * 1e3),
            "axis_deg": math.degrees(math.acos(min(1.0, abs(float(a[:3, 2] @ b[:3, 2]))))),
            "volume_pct": float((food.volume / truth.volume - 1.0) * 100.0)}


def within_bounds(row: dict) -> bool:
    return (row.get("status") == 0 and row["type"] == row["true_type"]
            and all(abs(row[k]) <= v for k, v in BOUNDS.items()))


def run_food(client, perceive, set_food, cases=FOOD_CASES, num_views: int = 4, reruns: int = 0) -> list[dict]:
    """One active /perceive_food per case; rows of errors and times.  ``client`` is a control_graph
    GraphClient, ``perceive`` / ``set_food`` its service clients.  A case answered SENSOR_TIMEOUT (the
    host did not run the camera for a second: a loaded two-core machine) is asked again up to
    ``reruns`` times, counted in its row's ``reruns``."""
    from bite_transfer_control.ros.control_graph import pose_msg
    from bite_transfer_control.sim.scene_render import default_t_fork_food
    from bite_transfer_core.geometry.foods import make_food
    from bite_transfer_core.transforms import rotation_angle
    from bite_transfer_msgs.srv import PerceiveFood, SetFood

    rows = []
    for k, (food_type, scale) in enumerate(cases):
        req = SetFood.Request(food_type=food_type)
        req.scale.x = req.scale.y = req.scale.z = float(scale)
        req.pose_on_fork = pose_msg(default_t_fork_food(make_food(food_type, scale=[scale] * 3).extents))
        res = client.wait(set_food.call_async(req), 10.0)
        if res.status != SetFood.Response.SUCCESS:
            raise RuntimeError(f"/sim/set_food {food_type} x{scale}: {res.message}")
        for n in range(reruns + 1):
            client.reset_watchdog()
            before = _pose(client.latest("/ee_pose")[1].pose)
            t0 = time.monotonic()
            out = client.wait(perceive.call_async(PerceiveFood.Request(num_views=num_views)), 180.0)
            seconds = time.monotonic() - t0
            time.sleep(0.3)
            after = _pose(client.latest("/ee_pose")[1].pose)
            if out.status != PerceiveFood.Response.SENSOR_TIMEOUT or n == reruns:
                break
            progress(f"{food_type} x{scale:g}: {out.message}: asked again ({n + 1} of {reruns})")
        row = {"case": f"{food_type} x{scale:g}", "status": int(out.status), "message": out.message, "reruns": n,
               "seconds": round(seconds, 1),  # the fork back where the request found it:
               "returned_mm": float(np.linalg.norm(after[:3, 3] - before[:3, 3]) * 1e3),
               "returned_deg": math.degrees(rotation_angle(after[:3, :3], before[:3, :3]))}
        if out.status == PerceiveFood.Response.SUCCESS:
            row.update(food_errors(out.food, res.food))
        rows.append(row)
        progress(f"[{k + 1}/{len(cases)}] {row['case']}: {row['message']} ({row['seconds']} s)")
    return rows


@contextmanager
def food_graph(log_dir: str):
    """The control graph with the camera (5 Hz) and food_perception (active), the F/T sensor
    calibrated; yields (GraphClient, /perceive_food client, /sim/set_food client, the node's Popen).
    This process runs at the harness's SCHED_FIFO priority inside (as test_control_graph.py)."""
    import rclpy
    from bite_transfer_control.ros.control_graph import ControlGraph, GraphClient, realtime_client
    from bite_transfer_core.realtime import set_normal
    from bite_transfer_msgs.srv import PerceiveFood, SetFood

    # the streams' timeouts of bite-transfer bringup's graph (the camera renders beside the 500 Hz loops)
    graph = ControlGraph(os.path.join(log_dir, "ft_calibration.json"), log_dir, camera=True,
                         extra={"fake_hardware": ["-p", "camera_rate:=5.0"]},
                         timeouts=stream_timeouts(parse_graph(default_graph_path())))
    realtime_client()
    rclpy.init()
    client = GraphClient(rclpy, "perception_bench")
    node = None
    try:
        graph.start()
        node = subprocess.Popen([sys.executable, "-m", "bite_transfer_perception.nodes.food_perception"],
                                stdout=open(os.path.join(log_dir, "food_perception.log"), "w"),
                                stderr=subprocess.STDOUT, start_new_session=True, preexec_fn=set_normal)
        progress(f"food: the control graph with the camera (logs in {log_dir}); calibrating the F/T sensor")
        client.wait_ready(90.0)
        cal = client.run_calibration()
        if cal.status != 0:
            raise RuntimeError(f"calibration failed: {cal.message}")
        perceive = client.node.create_client(PerceiveFood, "/perceive_food")
        set_food = client.node.create_client(SetFood, "/sim/set_food")
        if not perceive.wait_for_service(timeout_sec=30.0):
            raise RuntimeError("/perceive_food not available")
        yield client, perceive, set_food, node
    finally:
        client.close()
        graph.stop()
        if node is not None:
            node.send_signal(2)
            node.wait(10.0)
        try_shutdown()
        set_normal(all_threads=True)


def passive_request(client, perceive, num_views: int = 3) -> dict:
    """One passive /perceive_food (the node's ``active`` set false, then back): its time and answer."""
    from bite_transfer_control.ros.control_graph import parameter
    from bite_transfer_msgs.srv import PerceiveFood
    from rcl_interfaces.srv import SetParameters

    params = client.node.create_client(SetParameters, "/food_perception/set_parameters")

    def set_active(on: bool) -> None:
        if not params.wait_for_service(timeout_sec=10.0):
            raise RuntimeError("/food_perception/set_parameters not available")
        res = client.wait(params.call_async(SetParameters.Request(parameters=[parameter("active", on)])), 10.0)
        if not res.results[0].successful:
            raise RuntimeError(f"active:={on} refused: {res.results[0].reason}")

    set_active(False)
    try:
        t0 = time.monotonic()
        out = client.wait(perceive.call_async(PerceiveFood.Request(num_views=num_views)), 60.0)
        row = {"status": int(out.status), "message": out.message, "seconds": round(time.monotonic() - t0, 2)}
    finally:
        set_active(True)
    progress(f"passive /perceive_food ({num_views} frames): {row['message']} ({row['seconds']} s)")
    return row


def food_part() -> dict:
    log_dir = tempfile.mkdtemp(prefix="perception_bench_")
    with food_graph(log_dir) as (client, perceive, set_food, _node):
        rows = run_food(client, perceive, set_food)
        return {"rows": rows, "passive": passive_request(client, perceive), "log_dir": log_dir}


def frame_times(node, spin, frames: int) -> dict:
    """The landmark model's and the whole tracker's time per frame [ms] on ``frames`` live camera
    frames, run here (mouth_tracking.MouthTracker, as the node runs it), the node not running."""
    from bite_transfer_perception.camera_extrinsics import DEFAULT_ORIENTATION, DEFAULT_POSITION, t_base_camera
    from bite_transfer_perception.mouth_tracking import MouthTracker, TrackerConfig
    from bite_transfer_perception.ros.camera_sync import CameraSync

    tracker = MouthTracker(TrackerConfig(T_base_camera=t_base_camera(
        {"camera_position": DEFAULT_POSITION, "camera_orientation": DEFAULT_ORIENTATION})))
    times = {"landmarks": [], "total": [], "detected": 0, "arrival": []}

    def on_frame(frame) -> None:
        times["arrival"].append((time.time() - frame.stamp) * 1e3)  # the fake camera's render and transport
        rep = tracker.process(frame.stamp, frame.rgb, frame.depth, frame.K, frame.stamp)
        times["detected"] += rep.detected
        for key in ("landmarks", "total"):
            if key in rep.timings:
                times[key].append(rep.timings[key] * 1e3)

    camera = CameraSync(node, on_frame=on_frame)
    deadline = time.monotonic() + frames / 5.0 + 60.0
    while len(times["total"]) < frames and time.monotonic() < deadline:
        spin(0.1)
    camera.destroy()
    tracker.close()
    arrival = times["arrival"]
    out = {"frames": len(times["total"]), "detected": times["detected"],
           "camera_ms_median": float(np.median(arrival)), "camera_ms_p95": float(np.percentile(arrival, 95))}
    for key in ("landmarks", "total"):
        v = times[key][1:]  # (the first frame builds the model's graph)
        out[f"{key}_ms_median"], out[f"{key}_ms_p95"] = float(np.median(v)), float(np.percentile(v, 95))
    progress(f"tracker, in process on {out['frames']} live frames: landmark model {out['landmarks_ms_median']:.1f} "
             f"/ {out['landmarks_ms_p95']:.1f} ms, whole tracker {out['total_ms_median']:.1f} / "
             f"{out['total_ms_p95']:.1f} ms (median / p95)")
    return out


def tracker_part(seconds: float = 10.0, frames: int = 100) -> dict:
    """fake_hardware, then mouth_tracker, in their own processes; this process measures."""
    import rclpy
    from bite_transfer_control.ros.control_graph import pose_msg
    from bite_transfer_core.frames import DEFAULT_T_BASE_MOUTH
    from bite_transfer_core.ros.time import to_seconds
    from bite_transfer_msgs.msg import MouthState
    from bite_transfer_msgs.srv import SetPerson
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.qos import qos_profile_sensor_data

    def start(pkg: str, name: str) -> subprocess.Popen:
        return subprocess.Popen([sys.executable, "-m", f"{pkg}.nodes.{name}"], stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL, start_new_session=True)

    procs = [start("bite_transfer_control", "fake_hardware")]
    rclpy.init()
    node = rclpy.create_node("perception_bench_tracker")
    logs = {"est": [], "sim": [], "diag": []}
    node.create_subscription(MouthState, "/mouth_state", lambda m: logs["est"].append((time.time(), m)), 50)
    node.create_subscription(MouthState, "/sim/mouth_state", lambda m: logs["sim"].append(m),
                             qos_profile_sensor_data)
    def on_diagnostics(m) -> None:
        logs["diag"].extend({kv.key: kv.value for kv in s.values} for s in m.status if s.name == "mouth_tracker")
    node.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics, qos_profile_sensor_data)
    person = node.create_client(SetPerson, "/sim/set_person")

    def spin(t: float) -> None:
        end = time.monotonic() + t
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)

    def measure(label: str, t: float) -> dict:
        n0, d0 = len(logs["est"]), len(logs["diag"])
        spin(t)
        est = logs["est"][n0:]
        sim_t = np.array([to_seconds(m.header.stamp) for m in logs["sim"]])
        pos, ang, lat = [], [], []
        for arrival, m in est:
            if not m.detected:
                continue
            s = logs["sim"][int(np.argmin(np.abs(sim_t - to_seconds(m.header.stamp))))]
            a, b = _pose(m.pose), _pose(s.pose)
            pos.append(np.linalg.norm(a[:3, 3] - b[:3, 3]) * 1e3)
            ang.append(math.degrees(math.acos(min(1.0, float(a[:3, 2] @ b[:3, 2])))))
            lat.append((arrival - to_seconds(m.header.stamp)) * 1e3)
        diag = logs["diag"][d0:]
        pick = lambda key: [float(d[key]) for d in diag if key in d and d[key] != "nan"]  # noqa: E731
        row = {"case": label, "messages": len(est), "detected": len(pos),
               "position_mm_median": float(np.median(pos)) if pos else math.nan,
               "position_mm_max": float(np.max(pos)) if pos else math.nan,
               "normal_deg_max": float(np.max(ang)) if ang else math.nan,
               "latency_ms_median": float(np.median(lat)) if lat else math.nan,
               "latency_ms_p95": float(np.percentile(lat, 95)) if lat else math.nan,
               "landmark_ms_median": float(np.median(pick("landmark model median [ms]") or [math.nan])),
               "landmark_ms_p95": float(np.max(pick("landmark model p95 [ms]") or [math.nan])),
               "tracker_ms_median": float(np.median(pick("tracker median [ms]") or [math.nan])),
               "tracker_ms_p95": float(np.max(pick("tracker p95 [ms]") or [math.nan]))}
        progress(f"tracker, {label}: {row['detected']}/{row['messages']} detected, position median "
                 f"{row['position_mm_median']:.1f} mm (max {row['position_mm_max']:.1f}), latency median "
                 f"{row['latency_ms_median']:.0f} ms")
        return row

    try:
        progress("tracker: fake_hardware starting; the tracker's time per frame in this process first")
        per_frame = frame_times(node, spin, frames)
        procs.append(start("bite_transfer_perception", "mouth_tracker"))
        deadline = time.monotonic() + 90.0
        while not any(m.detected for _, m in logs["est"]) and time.monotonic() < deadline:
            spin(0.5)
        rows = [measure("head still", seconds)]
        req = SetPerson.Request(mouth_pose=pose_msg(DEFAULT_T_BASE_MOUTH), width=0.05, height=0.04, depth=0.03,
                                motion_period=4.0)
        req.motion_amplitude.y, req.motion_amplitude.z = 0.03, 0.02
        fut = person.call_async(req)
        rclpy.spin_until_future_complete(node, fut, timeout_sec=10.0)
        spin(2.0)  # (the motion is of the sim clock: setting it jumps the head; measured once it moves smoothly)
        rows.append(measure("head moving (3 cm, 2 cm, 4 s period)", seconds))
        return {"rows": rows, "per_frame": per_frame}
    finally:
        for p in procs:
            p.send_signal(2)
        for p in procs:
            p.wait(10.0)
        node.destroy_node()
        try_shutdown()


def markdown(results: dict) -> str:
    lines = ["# Perception against the fake hardware (issue 12)", "",
             "Written by `python -m bite_transfer_bringup.perception_bench --out docs/results` on the 2-core "
             "development machine.", ""]
    if "tracker" in results:
        lines += ["## Mouth tracking (mediapipe FaceMesh, camera 640x480 at 10 Hz)", "",
                  "| case | detected | position median / max [mm] | normal max [deg] | camera to /mouth_state "
                  "median / p95 [ms] | landmark model median / p95 [ms] | whole tracker median / p95 [ms] |",
                  "|---|---|---|---|---|---|---|"]
        pf = results["tracker"]["per_frame"]
        head = [f"Per frame, on {pf['frames']} live 640x480 frames run in the benchmark's process (the node "
                f"stopped; {pf['detected']} detections): landmark model (mediapipe FaceMesh with its face detector) "
                f"{pf['landmarks_ms_median']:.1f} ms median, {pf['landmarks_ms_p95']:.1f} ms p95; the whole tracker "
                f"(landmarks, nearest face, mouth frame from depth, filter) {pf['total_ms_median']:.1f} ms median, "
                f"{pf['total_ms_p95']:.1f} ms p95 (target: at most 30 ms).  Of the camera-to-/mouth_state latency "
                f"below, the fake camera itself (stamp at the physics snapshot to the frame's arrival: the render "
                f"in its own process and the 2 MB of images over DDS) takes {pf['camera_ms_median']:.0f} ms median, "
                f"{pf['camera_ms_p95']:.0f} ms p95.", "",
                "The node, against /sim/mouth_state (its own per-second timing figures: the median of the "
                "per-second medians and the largest per-second p95):", ""]
        lines[-2:-2] = head
        for r in results["tracker"]["rows"]:
            lines.append(f"| {r['case']} | {r['detected']}/{r['messages']} | {r['position_mm_median']:.1f} / "
                         f"{r['position_mm_max']:.1f} | {r['normal_deg_max']:.2f} | {r['latency_ms_median']:.0f} / "
                         f"{r['latency_ms_p95']:.0f} | {r['landmark_ms_median']:.1f} / {r['landmark_ms_p95']:.1f} | "
                         f"{r['tracker_ms_median']:.1f} / {r['tracker_ms_p95']:.1f} |")
        lines.append("")
    if "food" in results:
        lines += ["## Food perception (4 active views through the trajectory follower)", "",
                  f"Bounds: extents {BOUNDS['extents_mm']:g} mm, centroid {BOUNDS['centroid_mm']:g} mm, axis "
                  f"{BOUNDS['axis_deg']:g} deg, volume {BOUNDS['volume_pct']:g} %.", "",
                  "| case | found | extents [mm] | centroid [mm] | axis [deg] | volume [%] | /perceive_food [s] | ok |",
                  "|---|---|---|---|---|---|---|---|"]
        for r in results["food"]["rows"]:
            if r["status"] != 0:
                lines.append(f"| {r['case']} | status {r['status']}: {r['message']} | | | | | {r['seconds']} | no |")
                continue
            lines.append(f"| {r['case']} | {r['type']} | {r['extents_mm']:.2f} | {r['centroid_mm']:.2f} | "
                         f"{r['axis_deg']:.2f} | {r['volume_pct']:+.1f} | {r['seconds']} | "
                         f"{'yes' if within_bounds(r) else 'NO'} |")
        p = results["food"].get("passive")
        if p:
            lines += ["", f"One passive /perceive_food (`active:=false`, the last food, 3 frames at the camera's "
                      f"5 Hz): {p['seconds']} s, status {p['status']}: {p['message']}."]
    return "\n".join(lines) + "\n"


def picture(results: dict, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [r for r in results.get("food", {}).get("rows", []) if r["status"] == 0]
    fig, axes = plt.subplots(1, 4, figsize=(16, 3.8))
    for ax, key, unit in zip(axes, ("extents_mm", "centroid_mm", "axis_deg", "volume_pct"), ("mm", "mm", "deg", "%")):
        ax.bar(range(len(rows)), [abs(r[key]) for r in rows], color="tab:blue")
        ax.axhline(BOUNDS[key], color="tab:red", ls="--", label="bound")
        ax.set_xticks(range(len(rows)), [r["case"] for r in rows], rotation=60, fontsize=8)
        ax.set_title(f"|{key.rsplit('_', 1)[0]} error| [{unit}]")
        ax.set_yscale("symlog", linthresh=0.1)
        ax.legend(fontsize=8)
    fig.suptitle("food perception against /sim/food_geometry: 4 active views per case")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--part", choices=("tracker", "food", "all"), default="all")
    ap.add_argument("--seconds", type=float, default=10.0, help="tracker: seconds per case")
    ap.add_argument("--out", default="", help="folder for perception.{json,md,png}")
    args = ap.parse_args(argv)
    results = {}
    if args.part in ("tracker", "all"):
        results["tracker"] = tracker_part(args.seconds)
    if args.part in ("food", "all"):
        results["food"] = food_part()
    text = markdown(results)
    print(text)
    if args.out:
        os.makedirs(args.out, exist_ok=True)
        with open(os.path.join(args.out, "perception.json"), "w") as fh:
            json.dump(results, fh, indent=1)
        with open(os.path.join(args.out, "perception.md"), "w") as fh:
            fh.write(text)
        if "food" in results:
            picture(results, os.path.join(args.out, "perception.png"))
    ok = all(within_bounds(r) for r in results.get("food", {}).get("rows", []))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
