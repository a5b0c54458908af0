"""The feeding coordinator and the demo on the whole graph (issue 13), as separate processes.

* ``bite-transfer demo`` (as ``make demo`` runs it) feeds a carrot: at least two
  bites, the food volume down by 80 % or more (the fake hardware's truth), the peak contact force
  under the hard limit, every stage reported, summary.json and the pictures written, and no
  process of the graph left afterwards.
* On one graph (bringup's Graph, passive perception): an invalid goal is INVALID with the field
  named; a part's failure (the food not found: food_perception's min_points out of reach) ends the
  goal ABORTED with that part's status and message and the arm still; a cancel during the transfer
  stops the arm and backs out (CANCELED, the fork back near where it started).
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time

import numpy as np
import psutil
import pytest
from rosproc import ROOT, host_stall

pytestmark = pytest.mark.ros_graph  # nodes as processes over DDS: a failure runs once more (conftest.py)

DOMAIN = 1 + (int(os.environ.get("ROS_DOMAIN_ID", "0")) + 60) % 101
ENV = {**os.environ, "ROS_DOMAIN_ID": str(DOMAIN), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
       "PYTHONUNBUFFERED": "1"}
STAGES = ("start", "calibrate", "perceive", "mouth", "plan", "execute", "bite", "back_out", "done")


def graph_pids() -> set[int]:
    """Processes running one of the workspace's node executables."""
    out = set()
    for p in psutil.process_iter(["pid", "cmdline"]):
        cmd = " ".join(p.info["cmdline"] or [])
        if "/lib/bite_transfer_" in cmd and p.info["pid"] != os.getpid():
            out.add(p.info["pid"])
    return out


@pytest.mark.feeding_demo
@pytest.mark.timeout(900)  # (the demo's own bound is 600 s; pytest's 300 s default cut a slow run short)
def test_demo_feeds_a_carrot_in_several_bites(tmp_path):
    before = graph_pids()
    out = tmp_path / "demo"
    t0 = time.monotonic()
    proc = subprocess.run([os.path.join(ROOT, ".venv", "bin", "bite-transfer"), "demo", "--out", str(out),
                           "--max-bites", "6"], env=ENV, capture_output=True, text=True, timeout=600)
    wall = time.monotonic() - t0
    print(proc.stdout[-4000:], proc.stderr[-2000:])
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    s = json.load(open(out / "summary.json"))
    print(f"demo: {wall:.0f} s, {s['bites_taken']} bites, truth {s['true_initial_volume'] * 1e6:.2f} -> "
          f"{s['true_remaining_volume'] * 1e6:.2f} cm^3, peak force {s['peak_force']:.2f} N")
    assert s["status"] == "SUCCEEDED"
    assert s["bites_taken"] >= 2
    assert s["true_remaining_volume"] <= 0.2 * s["true_initial_volume"]
    assert s["remaining_volume"] <= 0.2 * s["initial_volume"]
    assert 0.0 < s["peak_force"] < s["hard_limit"]
    seen = {st["stage"] for st in s["stages"]}
    assert set(STAGES) <= seen, f"stages not reported: {set(STAGES) - seen}"
    for b in s["bites"]:
        assert b["plan"]["waypoints"] >= 2 and b["planning_time"] > 0.0
        if b["outcome"] == "bitten":  # (an attempt the person did not bite leaves the food as it was)
            assert b["volume_after"] < b["volume_before"]
        assert all(v >= 0.0 for v in b["durations"].values())
        plan = b["plan"]  # the arm's part: start and goal joints, joint travel, the widest single-joint range
        assert len(plan["start_joints"]) == 7 and len(plan["goal_joints"]) == 7
        assert plan["joint_travel"] >= plan["largest_joint_range"] > 0.0
        assert b["food"]["volume"] == pytest.approx(b["volume_before"]) and len(b["food"]["pose_on_fork"]) == 7
    names = set(os.listdir(out))
    assert {"summary.json", "force.png", "bite_1.png", "bite_2.png"} <= names
    assert any(n.startswith("frame_") for n in names)
    assert all(os.path.getsize(out / n) > 10_000 for n in names if n.endswith(".png"))
    time.sleep(1.0)
    assert not (graph_pids() - before), f"processes left: {graph_pids() - before}"


@pytest.fixture(scope="module")
def feeding_graph(tmp_path_factory):
    """The feeding graph (passive perception, the head still), this process's node and a /feed client
    (on a domain of its own: this process's rclpy and the graph's nodes read it from the environment)."""
    saved = os.environ.get("ROS_DOMAIN_ID")
    os.environ["ROS_DOMAIN_ID"] = str(1 + DOMAIN % 101)
    import rclpy
    from bite_transfer_bringup.demo_record import DemoWatcher
    from bite_transfer_bringup.supervisor import Graph
    from bite_transfer_msgs.action import Feed
    from rclpy.action import ActionClient

    overrides = {"fake_hardware": {"head_motion_amplitude": [0.0, 0.0, 0.0], "head_motion_period": 0.0},
                 "food_perception": {"active": False, "passive_window": 1.5}}
    from bite_transfer_bringup.supervisor import ReadyTimeout

    def new_graph():
        return Graph(None, exclude=["web_app"], overrides=overrides,
                     log_dir=str(tmp_path_factory.mktemp("feeding_logs")))  # (they end with this process)
    graph = new_graph()
    rclpy.init()
    watcher = None
    try:
        graph.start()
        try:
            graph.wait_ready()
        except ReadyTimeout as exc:  # once more, said: a fresh clone's run had ft_compensator running but
            print(f"\nfeeding graph: {exc}; the graph once more")  # never in the ROS graph for 180 s
            graph.stop()
            graph = new_graph()
            graph.start()
            graph.wait_ready()
        watcher = DemoWatcher(rclpy)
        client = ActionClient(watcher.node, Feed, "/feed")
        assert client.wait_for_server(timeout_sec=30.0)
        time.sleep(1.0)
        yield graph, watcher, client
    finally:
        if watcher is not None:
            watcher.close()
        rclpy.try_shutdown()
        graph.stop()
        if saved is None:
            os.environ.pop("ROS_DOMAIN_ID", None)
        else:
            os.environ["ROS_DOMAIN_ID"] = saved


def _run_goal(watcher, client, goal, on_stage=None, timeout: float = 300.0):
    from bite_transfer_bringup.waiting import wait

    stages = []

    def feedback(msg) -> None:
        stages.append((time.monotonic(), msg.feedback.stage))
    handle = wait(watcher.on_executor(lambda: client.send_goal_async(goal, feedback_callback=feedback)), 30.0, "goal")
    assert handle.accepted
    result = watcher.on_executor(handle.get_result_async)
    end = time.monotonic() + timeout
    while not result.done():
        assert time.monotonic() < end, f"no result within {timeout} s (stages {stages})"
        if on_stage is not None and on_stage(stages, handle):
            on_stage = None
        time.sleep(0.02)
    return result.result().result, stages


def _set(node, target: str, **values):
    from bite_transfer_bringup.waiting import wait
    from bite_transfer_control.ros.control_graph import parameter
    from rcl_interfaces.srv import SetParameters

    cli = node.create_client(SetParameters, f"/{target}/set_parameters")
    assert cli.wait_for_service(timeout_sec=10.0)
    res = wait(cli.call_async(SetParameters.Request(parameters=[parameter(k, v) for k, v in values.items()])),
               10.0, "set_parameters")
    assert all(r.successful for r in res.results), [r.reason for r in res.results]


def _int_parameter(name: str, value: int):
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue

    return Parameter(name=name, value=ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=value))


@pytest.mark.control_graph
def test_invalid_goal_and_a_failing_part(feeding_graph):
    from bite_transfer_bringup.waiting import wait
    from bite_transfer_msgs.action import Feed
    from rcl_interfaces.srv import SetParameters

    graph, watcher, client = feeding_graph
    res, _ = _run_goal(watcher, client, Feed.Goal(max_bites=99))
    assert res.status == Feed.Result.INVALID and "max_bites" in res.message
    res, _ = _run_goal(watcher, client, Feed.Goal(method="teleport"))
    assert res.status == Feed.Result.INVALID and "method" in res.message
    bad = Feed.Goal()
    bad.weights.beta_c = math.inf
    res, _ = _run_goal(watcher, client, bad)
    assert res.status == Feed.Result.INVALID and "weights.beta_c" in res.message, res.message
    # the food perception cannot find the food: its status and message end the goal
    cli = watcher.node.create_client(SetParameters, "/food_perception/set_parameters")
    assert cli.wait_for_service(timeout_sec=10.0)
    for value in (100000, 80):
        r = wait(cli.call_async(SetParameters.Request(parameters=[_int_parameter("min_points", value)])), 10.0, "set")
        assert r.results[0].successful, r.results[0].reason
        if value == 100000:
            res, stages = _run_goal(watcher, client, Feed.Goal(max_bites=1))
            print(res.message)
            assert res.status == Feed.Result.ABORTED
            assert res.stage == "perceive" and "NO_FOOD_DETECTED" in res.message, res.message
            assert res.bites == 0 and [s for _, s in stages][-1] == "perceive"
    # the planner cannot reach a goal (one h-BiRRT iteration): tried again with another seed, then the
    # goal ends with the planner's status, the arm not moved
    planner = watcher.node.create_client(SetParameters, "/planner/set_parameters")
    assert planner.wait_for_service(timeout_sec=10.0)
    for value in (1, graph_default("planner", "rrt_max_iterations")):
        r = wait(planner.call_async(SetParameters.Request(parameters=[_int_parameter("rrt_max_iterations", value)])),
                 10.0, "set")
        assert r.results[0].successful, r.results[0].reason
        for attempt in range(3 if value == 1 else 0):  # counted reruns of a goal a stalled stream ended first
            res, stages = _run_goal(watcher, client, Feed.Goal(max_bites=1))
            if res.stage == "plan" or not host_stall(res.message) or attempt == 2:
                break
            print(f"failing part: the host stalled the graph before the plan ({res.message}); run {attempt + 2} of 3")
    print(res.message, [s for _, s in stages])
    assert res.status == Feed.Result.ABORTED and res.stage == "plan", res.message
    assert "PLANNING_FAILED" in res.message
    assert [s for _, s in stages].count("plan") == 2 and "execute" not in [s for _, s in stages]
    assert all(graph.alive().values())


def graph_default(node: str, name: str):
    """A node's parameter default (its schema), as the feeding graph leaves it."""
    from bite_transfer_core.parameters import defaults
    from bite_transfer_planner.node_params import SCHEMA

    assert node == "planner"
    return defaults(SCHEMA)[name]


@pytest.mark.control_graph
def test_cancel_during_the_transfer_stops_and_backs_out(feeding_graph):
    from bite_transfer_bringup.waiting import wait
    from bite_transfer_msgs.action import Feed

    graph, watcher, client = feeding_graph
    canceled = {}

    def cancel_in_transfer(stages, handle) -> bool:
        # the cancel once the fork has come 2 cm along the transfer (a loaded host started the motion
        # more than 1 s after the stage began: a cancel at 1 s found the fork still at its start), or
        # 15 s into the stage (the test then fails on the distance)
        if len(stages) < 2 or stages[-1][1] != "execute":
            return False
        with watcher.lock:
            # the fork before the transfer: at the plan's feedback (it stands still from there to the
            # transfer; in a CI run the execute feedback came with the fork 34 mm on its way already)
            before = next((p for t, p in reversed(watcher.poses) if t < stages[-2][0]), None)
            if before is None:
                return False
            start, fork = np.array(before[:3]), np.array(watcher.poses[-1][1][:3])
        if np.linalg.norm(fork - start) < 0.02 and time.monotonic() - stages[-1][0] < 15.0:
            return False
        canceled["fork"], canceled["start"] = fork, start
        canceled["t"] = time.monotonic()
        # (the answer's latency is not what is tested: a fresh-clone run on a loaded machine had
        # none within 10 s although the coordinator had logged the cancel and backed out)
        wait(watcher.on_executor(handle.cancel_goal_async), 30.0, "cancel")
        return True
    for attempt in range(3):  # counted reruns of a transfer a stalled stream stopped before the cancel did
        canceled.clear()
        res, stages = _run_goal(watcher, client, Feed.Goal(max_bites=1), on_stage=cancel_in_transfer)
        print(res.message, [s for _, s in stages])
        if not host_stall(res.message) or attempt == 2:
            break
        print(f"cancel: the host stalled the graph before the cancel took ({res.message}); run {attempt + 2} of 3")
    assert canceled, f"the transfer never started: {res.message}"
    assert res.status == Feed.Result.CANCELED and "backed out" in res.message, res.message
    assert "back_out" in [s for t, s in stages if t >= canceled["t"]]
    with watcher.lock:
        end = np.array(watcher.poses[-1][1][:3])
    moved = np.linalg.norm(canceled["fork"] - canceled["start"])
    back = np.linalg.norm(end - canceled["start"])
    print(f"cancel: the fork {moved * 1e3:.0f} mm into the transfer, {back * 1e3:.0f} mm from its start after")
    assert moved > 0.01
    assert np.linalg.norm(end - canceled["start"]) < 0.03
    assert all(graph.alive().values())
    assert math.isfinite(res.remaining_volume)


if __name__ == "__main__":
    sys.exit(pytest.main([__file__, "-v", "-s"]))
