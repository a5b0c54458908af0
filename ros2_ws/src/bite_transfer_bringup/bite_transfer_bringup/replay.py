"""Rosbag replay regression: fixtures recorded from feeding runs, and their replay into fresh nodes.

    python -m bite_transfer_bringup.replay record [--out tests/data/replay] [--case carrot ...]
    python -m bite_transfer_bringup.replay check  [--data tests/data/replay] [--set node.param:=value ...]

``record`` runs, per case (a food), the feeding graph (bringup) with the camera at 320x240 and the
head still, calibrates the F/T sensor, then records one /feed goal (one bite, passive perception) with
``bag.Recorder`` (zstd MCAP): the sensor inputs (camera, F/T, joint states, ee pose) and the outputs
(/food_geometry, /mouth_state, /bite_plan) from the goal's start until the plan is out (the camera
makes 75 kB a frame even compressed: the bag stops there, so a fixture stays near 2 MB).  Beside the
bag, ``case.json``: the bag time of the /perceive_food request, the planner request's inputs that
are not sensor outputs (method, seed, start joints) and the stamp of the mouth the plan was made for.

``check`` (and tests/test_replay.py) replays a case's sensor topics with /clock (``Player(clock=)``)
into fresh food_perception, mouth_tracker and planner nodes under ``use_sim_time``, asks for the food
at the recorded time, then plans with what the fresh nodes made, and compares with the recorded
outputs (:data:`TOLERANCES`).  The plan: its comfort, efficiency and total costs within 5 %; or, when
the replay chose another goal whose total ties with the recorded one (within 1 %: a sub-mm change of
the replayed mouth may pick either), the recorded plan among the replay's alternatives (``plan_tie``).
``--set`` changes a node's parameter for the replay (e.g. ``planner.beta_c:=1.0``): what a deliberate
change does to the comparison.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import threading
import time
from dataclasses import dataclass, field

import numpy as np
from bite_transfer_core.ros.main import try_shutdown

from bite_transfer_bringup.waiting import on_executor, wait

CASES = {"carrot": {"food_type": "carrot"}, "cantaloupe": {"food_type": "cantaloupe"}}
SENSOR_TOPICS = ("/camera/color/image_raw", "/camera/depth/image_raw", "/camera/camera_info", "/ft_sensor/raw",
                 "/joint_states", "/ee_pose")
OUTPUT_TOPICS = ("/food_geometry", "/mouth_state", "/bite_plan")
REPLAYED_NODES = ("food_perception", "mouth_tracker", "planner")
# the fixture graph's settings (bringup --set style): a small camera (bag size) and what perception
# needs at that size; the same perception and planner settings for the replay
NODE_SETTINGS = {
    "food_perception": {"active": False, "passive_window": 1.5, "min_points": 80},  # (the graph's min_points)
    "mouth_tracker": {},
    "planner": {},
}
GRAPH_SETTINGS = {
    "fake_hardware": {"head_motion_amplitude": [0.0, 0.0, 0.0], "head_motion_period": 0.0},  # (320x240: the graph's)
    "feeding_coordinator": {"calibrate": "never", "max_bites": 1},
}
TOLERANCES = {"food_extents_mm": 2.0, "food_position_mm": 2.0, "food_volume_pct": 5.0, "mouth_position_mm": 3.0,
              "mouth_normal_deg": 2.0, "mouth_matched_fraction": 0.8, "plan_cost_pct": 5.0, "plan_cost_abs": 0.01,
              "plan_tie_pct": 1.0}


def progress(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def stamp_ns(stamp) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _merge(*dicts: dict) -> dict:
    out: dict = {}
    for d in dicts:
        for node, params in d.items():
            out.setdefault(node, {}).update(params)
    return out


class Spinner:
    """A node of this process spun in its own thread (rclpy initialised by the caller)."""

    def __init__(self, rclpy_module, name: str):
        from rclpy.executors import MultiThreadedExecutor

        self.node = rclpy_module.create_node(name)
        self.executor = MultiThreadedExecutor(num_threads=2)
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self.executor.spin, daemon=True)
        self._thread.start()

    def on_executor(self, fn):
        """fn() run on the executor's thread (waiting.on_executor)."""
        return on_executor(self.executor, fn)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()


# --- recording ------------------------------------------------------------------------------------
def record_case(name: str, out_dir: str, log_root: str) -> dict:
    """Record one case's bag and case.json into ``out_dir``/``name``; the case dict."""
    import rclpy
    from bite_transfer_msgs.action import CalibrateFT, Feed
    from rclpy.action import ActionClient

    from bite_transfer_bringup.bag.recorder import Recorder
    from bite_transfer_bringup.supervisor import Graph

    case_dir = os.path.join(out_dir, name)
    os.makedirs(case_dir, exist_ok=True)
    bag_dir = os.path.join(case_dir, "bag")
    overrides = _merge(GRAPH_SETTINGS, NODE_SETTINGS, {"fake_hardware": CASES[name]})
    graph = Graph(None, exclude=["web_app"], overrides=overrides, log_dir=os.path.join(log_root, name),
                  kill_with_parent=False)
    rclpy.init()
    spin = None
    try:
        graph.start()
        progress(f"[{name}] graph up (logs {graph.log_dir})")
        graph.wait_ready()
        spin = Spinner(rclpy, "replay_fixture")
        node = spin.node
        cal, feed = ActionClient(node, CalibrateFT, "/calibrate_ft"), ActionClient(node, Feed, "/feed")
        for c in (cal, feed):
            if not c.wait_for_server(timeout_sec=30.0):
                raise RuntimeError(f"no {c._action_name} server")
        time.sleep(1.0)
        progress(f"[{name}] calibrating the F/T sensor")
        h = wait(spin.on_executor(lambda: cal.send_goal_async(CalibrateFT.Goal())), 10.0, "/calibrate_ft")
        res = wait(spin.on_executor(h.get_result_async), 120.0, "/calibrate_ft").result
        if res.status != 0:
            raise RuntimeError(f"calibration failed: {res.message}")
        recorder = Recorder(node, bag_dir, list(SENSOR_TOPICS + OUTPUT_TOPICS), compress="zstd", wait_s=10.0)
        recorder.start()
        time.sleep(1.0)  # the tracker's filter and the frame pairing settle in the bag
        marks: dict[str, int] = {}

        def on_feedback(msg) -> None:
            marks.setdefault(msg.feedback.stage, time.time_ns())
        progress(f"[{name}] recording one /feed goal")
        handle = wait(spin.on_executor(lambda: feed.send_goal_async(Feed.Goal(max_bites=1),
                                                                      feedback_callback=on_feedback)), 10.0, "/feed")
        result_future = spin.on_executor(handle.get_result_async)
        end = time.monotonic() + 120.0
        while "execute" not in marks and not result_future.done() and time.monotonic() < end:
            time.sleep(0.05)
        time.sleep(0.5)
        counts = recorder.stop()
        progress(f"[{name}] bag closed: {counts}; waiting for the goal to end")
        result = wait(result_future, 180.0, "the /feed result").result
        if not result.records or "perceive" not in marks:
            raise RuntimeError(f"the /feed goal planned no bite: {result.message}")
        rec = result.records[0]
        points = rec.plan.joint_trajectory.points
        case = {"name": name, "food": CASES[name], "feed_status": int(result.status), "feed_message": result.message,
                "perceive_time_ns": marks["perceive"], "plan_mouth_stamp_ns": stamp_ns(rec.mouth.header.stamp),
                "method": rec.plan.method, "seed": 1, "start": {"name": list(rec.plan.joint_trajectory.joint_names),
                                                             "position": list(points[0].positions) if points else []},
                "settings": overrides, "counts": counts}
        with open(os.path.join(case_dir, "case.json"), "w") as f:
            json.dump(case, f, indent=2)
        return case
    finally:
        if spin is not None:
            spin.close()
        try_shutdown()
        graph.stop()


# --- replay -----------------------------------------------------------------------------------------
@dataclass
class ReplayOutcome:
    case: str
    food_status: int = -1
    food_message: str = ""
    food_errors: dict = field(default_factory=dict)
    mouth: dict = field(default_factory=dict)
    plan_status: int = -1
    plan_message: str = ""
    plan_costs: dict = field(default_factory=dict)
    recorded_costs: dict = field(default_factory=dict)
    plan_tie: bool = False  # the replay chose another goal of the same total cost; the recorded plan is an alternative
    failures: list = field(default_factory=list)


def _pose(p) -> np.ndarray:
    from bite_transfer_core.transforms import pose_to_matrix

    return pose_to_matrix(np.array([p.position.x, p.position.y, p.position.z]),
                          np.array([p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w]))


def recorded_outputs(bag_dir: str) -> dict[str, list]:
    from bite_transfer_bringup.bag.bagfile import read_messages

    out: dict[str, list] = {t: [] for t in OUTPUT_TOPICS}
    for m in read_messages(bag_dir, list(OUTPUT_TOPICS)):
        out[m.topic].append((m.timestamp_ns, m.msg))
    return out


def costs_of(plan) -> dict:
    return {"comfort": plan.comfort_cost, "efficiency": plan.efficiency_cost, "total": plan.total_cost}


def replay_case(case_dir: str, log_root: str, extra: dict | None = None) -> ReplayOutcome:
    """Replay one case into fresh nodes and compare (the outcome's ``failures`` name what differs)."""
    import rclpy
    from bite_transfer_msgs.msg import MouthState
    from bite_transfer_msgs.srv import PerceiveFood, PlanBite
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    from bite_transfer_bringup.bag.player import Player
    from bite_transfer_bringup.supervisor import Graph

    with open(os.path.join(case_dir, "case.json")) as f:
        case = json.load(f)
    bag_dir = os.path.join(case_dir, "bag")
    out = ReplayOutcome(case["name"])
    recorded = recorded_outputs(bag_dir)
    sim = {n: {"use_sim_time": True} for n in REPLAYED_NODES}
    overrides = _merge(NODE_SETTINGS, sim, extra or {})
    graph = Graph(None, only=REPLAYED_NODES, overrides=overrides, log_dir=os.path.join(log_root, case["name"]),
                  kill_with_parent=False)
    rclpy.init()
    spin = None
    try:
        graph.start()
        graph.wait_ready()
        spin = Spinner(rclpy, "replay_check")
        node = spin.node
        mouths: dict[int, object] = {}
        node.create_subscription(MouthState, "/mouth_state", lambda m: mouths.setdefault(stamp_ns(m.header.stamp), m),
                                 QoSProfile(depth=50, reliability=ReliabilityPolicy.BEST_EFFORT))
        perceive = node.create_client(PerceiveFood, "/perceive_food")
        plan = node.create_client(PlanBite, "/plan_bite")
        for c in (perceive, plan):
            if not c.wait_for_service(timeout_sec=30.0):
                raise RuntimeError(f"no {c.srv_name}")
        # the player's publishers on a node no executor spins: close() destroys them, and destroyed
        # under the spinning executor they raced its wait set (InvalidHandle in its thread, which
        # ended: the /plan_bite answer was never taken, a CI run of test_replay[cantaloupe])
        player_node = rclpy.create_node("replay_player")
        player = Player(player_node, bag_dir, topics=list(SENSOR_TOPICS), clock=100.0, discovery_timeout=5.0)
        thread = threading.Thread(target=player.play, daemon=True)
        progress(f"[{case['name']}] replaying {player.info.duration_s:.1f} s of sensor data")
        thread.start()
        while player.bag_time_ns() < case["perceive_time_ns"] and thread.is_alive():
            time.sleep(0.005)
        food_res = wait(perceive.call_async(PerceiveFood.Request()), 60.0, "/perceive_food")
        thread.join(120.0)
        player.close()
        player_node.destroy_node()
        time.sleep(0.5)
        out.food_status, out.food_message = food_res.status, food_res.message
        _compare_food(out, food_res, recorded["/food_geometry"])
        mouth = _compare_mouths(out, mouths, recorded["/mouth_state"], case["plan_mouth_stamp_ns"])
        if food_res.status == 0 and mouth is not None:
            req = PlanBite.Request(food=food_res.food, mouth=mouth, method=case["method"], seed=case["seed"],
                                   start=JointState(name=case["start"]["name"], position=case["start"]["position"]))
            res = wait(plan.call_async(req), 120.0, "/plan_bite")
            out.plan_status, out.plan_message = res.status, res.message
            _compare_plan(out, res, recorded["/bite_plan"])
        return out
    finally:
        if spin is not None:
            spin.close()
        try_shutdown()
        graph.stop()


def _compare_food(out: ReplayOutcome, res, recorded: list) -> None:
    t = TOLERANCES
    if not recorded:
        out.failures.append("the bag holds no /food_geometry")
        return
    want = recorded[-1][1]
    if res.status != 0:
        out.failures.append(f"/perceive_food: status {res.status} ({res.message}), recorded SUCCESS")
        return
    got = res.food
    ext = lambda m: np.sort([m.extents.x, m.extents.y, m.extents.z])  # noqa: E731
    e = {"type": f"{got.food_type} vs {want.food_type}",
         "extents_mm": float(np.max(np.abs(ext(got) - ext(want))) * 1e3),
         "position_mm": float(np.linalg.norm(_pose(got.pose_on_fork)[:3, 3] - _pose(want.pose_on_fork)[:3, 3]) * 1e3),
         "volume_pct": float(abs(got.volume - want.volume) / want.volume * 100.0)}
    out.food_errors = e
    if got.food_type != want.food_type:
        out.failures.append(f"food type {got.food_type}, recorded {want.food_type}")
    for key, tol in (("extents_mm", t["food_extents_mm"]), ("position_mm", t["food_position_mm"]),
                     ("volume_pct", t["food_volume_pct"])):
        if not e[key] <= tol:
            out.failures.append(f"food {key} {e[key]:.2f} > {tol:g}")


def _compare_mouths(out: ReplayOutcome, mouths: dict, recorded: list, plan_stamp: int):
    t = TOLERANCES
    rec = {stamp_ns(m.header.stamp): m for _, m in recorded if m.detected}
    matched = [(rec[s], mouths[s]) for s in rec if s in mouths]
    dp = [float(np.linalg.norm(_pose(a.pose)[:3, 3] - _pose(b.pose)[:3, 3]) * 1e3) for a, b in matched]
    dn = [math.degrees(math.acos(np.clip(_pose(a.pose)[:3, 2] @ _pose(b.pose)[:3, 2], -1.0, 1.0)))
          for a, b in matched]
    same_detected = sum(a.detected == b.detected for a, b in matched)
    out.mouth = {"recorded_detected": len(rec), "matched": len(matched), "same_detected": same_detected,
                 "position_mm_max": max(dp, default=math.nan), "position_mm_median": float(np.median(dp)) if dp
                 else math.nan, "normal_deg_max": max(dn, default=math.nan)}
    if len(matched) < t["mouth_matched_fraction"] * max(1, len(rec)):
        out.failures.append(f"mouth: {len(matched)} of {len(rec)} recorded detections came again")
    if dp and not max(dp) <= t["mouth_position_mm"]:
        out.failures.append(f"mouth position {max(dp):.2f} mm > {t['mouth_position_mm']:g}")
    if dn and not max(dn) <= t["mouth_normal_deg"]:
        out.failures.append(f"mouth normal {max(dn):.2f} deg > {t['mouth_normal_deg']:g}")
    if same_detected != len(matched):
        out.failures.append(f"mouth: {len(matched) - same_detected} frames with another detected flag")
    mouth = mouths.get(plan_stamp)
    if mouth is None:
        out.failures.append("the mouth the recorded plan was made for did not come again")
    return mouth


def _compare_plan(out: ReplayOutcome, res, recorded: list) -> None:
    t = TOLERANCES
    if res.status != 0:
        out.failures.append(f"/plan_bite: status {res.status} ({res.message}), recorded SUCCESS")
        return
    if not recorded:
        out.failures.append("the bag holds no /bite_plan")
        return
    out.plan_costs, out.recorded_costs = costs_of(res.plan), costs_of(recorded[-1][1])

    def off(costs: dict) -> list[str]:
        return [f"plan {key} cost {costs[key]:.4f}, recorded {want:.4f}" for key, want in out.recorded_costs.items()
                if not abs(costs[key] - want) <= max(t["plan_cost_abs"], t["plan_cost_pct"] / 100.0 * abs(want))]

    failures = off(out.plan_costs)
    # two goals that tie on the planner's objective (the total within plan_tie_pct): a sub-mm change
    # of the replayed mouth may pick either; it is the same answer when the recorded plan is one of
    # the replay's alternatives (every cost within the tolerance)
    tie = abs(out.plan_costs["total"] - out.recorded_costs["total"]) <= t["plan_tie_pct"] / 100.0 * abs(
        out.recorded_costs["total"])
    if failures and tie and any(not off(costs_of(a)) for a in res.alternatives):
        out.plan_tie = True
        failures = []
    out.failures += failures


def main(argv: list[str] | None = None) -> int:
    from bite_transfer_bringup.graph import parse_sets

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    rec = sub.add_parser("record", help="record the fixtures")
    rec.add_argument("--out", default="tests/data/replay")
    rec.add_argument("--case", nargs="*", default=list(CASES), choices=list(CASES))
    chk = sub.add_parser("check", help="replay the fixtures and compare")
    chk.add_argument("--data", default="tests/data/replay")
    chk.add_argument("--case", nargs="*", default=list(CASES), choices=list(CASES))
    chk.add_argument("--set", action="append", default=[], metavar="NODE.PARAM:=VALUE")
    args = ap.parse_args(argv)
    logs = os.path.join(os.environ.get("TMPDIR", "/tmp"), f"bite_transfer_replay_{os.getpid()}")
    if args.cmd == "record":
        for name in args.case:
            case = record_case(name, args.out, logs)
            progress(f"[{name}] {case['counts']}")
        return 0
    failed = 0
    for name in args.case:
        o = replay_case(os.path.join(args.data, name), logs, parse_sets(args.set))
        print(json.dumps(o.__dict__, indent=1, default=str))
        failed += bool(o.failures)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
