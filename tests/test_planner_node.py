"""The planner node in its own process, over DDS on loopback (issue #5).

/plan_bite for the four carrot presets (final food pose passes the exact 3D check), every bad
request answered INVALID_REQUEST naming the field (and the node serves the next one), ten
clients at once (SUCCESS or BUSY, none hangs), parameters answered and validated while it
plans, /bite_plan and the markers, the latest /food_geometry and /mouth_state, and the
``--service`` CLI client.  Small budgets (N = 60, K = 6) where Table II values are not needed.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
import subprocess
import sys
import time

import numpy as np
import pytest
import rclpy
from bite_transfer_core.geometry.mouth import MouthModel
from bite_transfer_core.transforms import Pose, axis_angle_to_matrix, make_transform
from bite_transfer_msgs.msg import BitePlan, FoodGeometry, MouthState
from bite_transfer_msgs.srv import PlanBite
from bite_transfer_planner.constraints import exact_check
from bite_transfer_planner.pipeline import Status
from bite_transfer_planner.ros import conversions as conv
from bite_transfer_planner.ros.request import request_from_scene
from bite_transfer_planner.scene import PRESETS, Scene
from geometry_msgs.msg import Point
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosproc import ROOT, process, ros_node
from visualization_msgs.msg import Marker, MarkerArray

pytestmark = pytest.mark.ros_graph  # nodes as processes over DDS: a failure runs once more (conftest.py)

CLI = os.path.join(ROOT, ".venv", "bin", "bite-transfer")
CONFIG = os.path.join(ROOT, "ros2_ws", "src", "bite_transfer_planner", "config", "planner.yaml")
SMALL = ["-p", "n_samples:=60", "-p", "n_clusters:=6"]
CALL_TIMEOUT = 30.0  # [s] per service call
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def planner_argv(*ros_args: str) -> list[str]:
    return [CLI, "run", "bite_transfer_planner", "planner", "--ros-args", "--params-file", CONFIG, *SMALL,
            *ros_args]


@pytest.fixture(scope="module")
def planner():
    with process(planner_argv()) as proc:
        yield proc


@pytest.fixture(scope="module")
def node():
    with ros_node("planner_node_test") as n:
        yield n


def wait_for(node, client, proc, timeout=20.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if client.wait_for_service(timeout_sec=0.2):
            return client
        assert proc.poll() is None, f"planner exited with {proc.returncode}:\n{proc.stdout.read()}"
    raise AssertionError(f"{client.srv_name} not available within {timeout} s")


@pytest.fixture(scope="module")
def plan_client(node, planner):
    return wait_for(node, node.create_client(PlanBite, "/plan_bite"), planner)


def call(node, client, request, timeout=CALL_TIMEOUT):
    future = client.call_async(request)
    rclpy.spin_until_future_complete(node, future, timeout_sec=timeout)
    assert future.done(), f"no answer from {client.srv_name} within {timeout} s"
    return future.result()


def final_pose_is_feasible(scene: Scene, plan: BitePlan) -> bool:
    t = conv.pose_msgs_to_matrices(plan.food_poses)[-1]
    return exact_check(scene.mouth, [(scene.food.vertices, scene.food.faces, t)])


def turn(axis, deg, t=(0.0, 0.0, 0.0)):
    return make_transform(axis_angle_to_matrix(np.asarray(axis, float), math.radians(deg)), t)


# ----------------------------------------------------------------------------- the service
@pytest.mark.parametrize("preset", PRESETS)
def test_carrot_presets_succeed_and_end_feasible(node, plan_client, preset):
    scene = Scene.build("carrot", preset)
    resp = call(node, plan_client, request_from_scene(scene, seed=1))
    assert Status(resp.status) is Status.SUCCESS, resp.message
    plan = resp.plan
    assert plan.method == "ce" and plan.header.frame_id == "base"
    n = len(plan.food_poses)
    assert n >= 2 and len(plan.fork_poses) == n and len(plan.joint_trajectory.points) == n
    assert list(plan.joint_trajectory.joint_names) == [f"panda_joint{i}" for i in range(1, 8)]
    times = [p.time_from_start.sec + 1e-9 * p.time_from_start.nanosec for p in plan.joint_trajectory.points]
    assert times[0] == 0.0 and all(b > a for a, b in zip(times, times[1:]))
    assert final_pose_is_feasible(scene, plan)
    # The fork poses are the food poses carried to the fork tip, in base.
    food, fork = conv.pose_msgs_to_matrices(plan.food_poses), conv.pose_msgs_to_matrices(plan.fork_poses)
    np.testing.assert_allclose(fork, scene.base_forktip(food), atol=1e-6)
    assert 0.0 <= plan.efficiency_cost <= 1.0 and plan.comfort_cost >= 0.0 and plan.distance_cost > 0.0
    assert plan.sampling_time > 0.0 and plan.planning_time > 0.0
    for alt in resp.alternatives:
        assert final_pose_is_feasible(scene, alt)
        assert alt.total_cost >= plan.total_cost


def _bad_cases():
    arm = [f"panda_joint{i}" for i in range(1, 8)]

    def nan_quat(r):
        r.food.pose_on_fork.orientation.x = math.nan

    def non_unit_quat(r):
        r.mouth.pose.orientation.w = 3.0

    def empty_mesh(r):
        r.food.mesh.triangles = []

    def open_mesh(r):
        r.food.mesh.triangles = list(r.food.mesh.triangles)[:-3]

    def mouth_dims(r):
        r.mouth.width = -0.02

    def method(r):
        r.method = "teleport"

    def joints(r):
        r.start.name = ["shoulder", *arm[1:]]
        r.start.position = [0.0] * 7

    def timeout(r):
        r.timeout = -1.0

    def limits(r):
        r.start.name = arm
        r.start.position = [0.0, -0.5, 0.0, 1.0, 0.0, 1.5, 0.0]  # joint 4 range is about [-3.07, -0.07]

    return [("food.pose_on_fork.orientation", nan_quat), ("mouth.pose.orientation", non_unit_quat),
            ("food.mesh: empty", empty_mesh), ("food.mesh: mesh is not watertight", open_mesh),
            ("mouth.width", mouth_dims), ("method", method), ("start.name", joints), ("timeout", timeout),
            ("start.position: panda_joint4", limits)]


def test_bad_requests_are_invalid_and_the_next_valid_one_succeeds(node, plan_client, planner):
    scene = Scene.build("carrot", "vertical")
    for field, mutate in _bad_cases():
        req = request_from_scene(scene, method="distance")
        mutate(req)
        t0 = time.monotonic()
        resp = call(node, plan_client, req)
        assert Status(resp.status) is Status.INVALID_REQUEST, (field, resp.message)
        assert resp.message.startswith(field), (field, resp.message)
        assert time.monotonic() - t0 < 2.0
        ok = call(node, plan_client, request_from_scene(scene, method="distance"))
        assert Status(ok.status) is Status.SUCCESS, (field, ok.message)
    assert planner.poll() is None


def test_budget_exhausted_is_timeout(node, plan_client):
    resp = call(node, plan_client, request_from_scene(Scene.build(), timeout=1e-3))
    assert Status(resp.status) is Status.TIMEOUT, resp.message


def test_ten_clients_at_once_get_success_or_busy(node, plan_client, planner):
    scene = Scene.build("carrot", "horizontal")
    clients = [wait_for(node, node.create_client(PlanBite, "/plan_bite"), planner) for _ in range(10)]
    t0 = time.monotonic()
    futures = [c.call_async(request_from_scene(scene, seed=i)) for i, c in enumerate(clients)]
    answered = {}
    deadline = t0 + CALL_TIMEOUT
    while len(answered) < len(futures) and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
        for i, f in enumerate(futures):
            if f.done() and i not in answered:
                answered[i] = (f.result(), time.monotonic() - t0)
    assert len(answered) == 10, f"{10 - len(answered)} calls got no answer within {CALL_TIMEOUT} s"
    statuses = [Status(r.status) for r, _ in answered.values()]
    assert set(statuses) <= {Status.SUCCESS, Status.BUSY}, \
        [(conv.status_name(r.status), r.message) for r, _ in answered.values()]
    assert Status.SUCCESS in statuses
    busy = [(r, dt) for r, dt in answered.values() if Status(r.status) is Status.BUSY]
    assert all("busy" in r.message for r, _ in busy)
    assert all(dt < 2.0 for _, dt in busy), "BUSY must come at once"
    for c in clients:
        node.destroy_client(c)
    assert planner.poll() is None
    assert Status(call(node, plan_client, request_from_scene(scene)).status) is Status.SUCCESS


def test_parameters_answer_and_validate_while_planning(node, plan_client, planner):
    set_client = wait_for(node, node.create_client(SetParameters, "/planner/set_parameters"), planner)
    get_client = wait_for(node, node.create_client(GetParameters, "/planner/get_parameters"), planner)
    got = call(node, get_client, GetParameters.Request(names=["n_samples", "beta_c", "default_method"]))
    assert [got.values[0].integer_value, got.values[1].double_value, got.values[2].string_value] == [60, 10.0, "ce"]

    def set_int(name, value):
        p = Parameter(name=name, value=ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=value))
        return call(node, set_client, SetParameters.Request(parameters=[p]), timeout=5.0).results[0]

    # Table II budgets for this plan, so that it surely takes longer than a parameter call.
    assert set_int("n_samples", 150).successful and set_int("n_clusters", 15).successful
    plan_future = plan_client.call_async(request_from_scene(Scene.build("carrot", "yaw"), seed=5))
    time.sleep(0.05)  # let the request reach the worker
    t0 = time.monotonic()
    bad = Parameter(name="n_clusters", value=ParameterValue(type=ParameterType.PARAMETER_INTEGER,
                                                            integer_value=1000))
    res = call(node, set_client, SetParameters.Request(parameters=[bad]), timeout=5.0).results[0]
    answered_in = time.monotonic() - t0
    assert not res.successful and res.reason.startswith("n_clusters: 1000 exceeds n_samples 150"), res.reason
    assert not plan_future.done(), "the plan finished before the parameter answer: nothing was shown"
    assert answered_in < 1.0
    wrong = Parameter(name="default_method", value=ParameterValue(type=ParameterType.PARAMETER_STRING,
                                                                  string_value="fast"))
    res = call(node, set_client, SetParameters.Request(parameters=[wrong]), timeout=5.0).results[0]
    assert not res.successful and "default_method: unknown 'fast'" in res.reason
    rclpy.spin_until_future_complete(node, plan_future, timeout_sec=CALL_TIMEOUT)
    assert plan_future.done() and Status(plan_future.result().status) is Status.SUCCESS
    assert int(re.search(r"of (\d+) goals", plan_future.result().message)[1]) > 6  # planned with K = 15
    assert set_int("n_clusters", 6).successful and set_int("n_samples", 60).successful

    good = Parameter(name="default_method", value=ParameterValue(type=ParameterType.PARAMETER_STRING,
                                                                 string_value="distance"))
    assert call(node, set_client, SetParameters.Request(parameters=[good]), timeout=5.0).results[0].successful
    resp = call(node, plan_client, request_from_scene(Scene.build()))  # method "" -> the new default
    assert Status(resp.status) is Status.SUCCESS and resp.plan.method == "distance"
    good.value.string_value = "ce"
    assert call(node, set_client, SetParameters.Request(parameters=[good]), timeout=5.0).results[0].successful
    node.destroy_client(set_client)
    node.destroy_client(get_client)


def test_bite_plan_and_markers_are_published(node, plan_client):
    plans, markers = [], []
    sub_plan = node.create_subscription(BitePlan, "/bite_plan", plans.append, LATCHED)
    sub_markers = node.create_subscription(MarkerArray, "/bite_plan/markers", markers.append, LATCHED)
    scene = Scene.build("carrot", "roll-pitch")
    resp = call(node, plan_client, request_from_scene(scene, seed=9))
    assert Status(resp.status) is Status.SUCCESS, resp.message
    t_end = scene.T_base_mouth @ conv.pose_msgs_to_matrices(resp.plan.food_poses)[-1]

    def ours(array):  # markers of this plan (the latched ones of an earlier plan may come first)
        path = [m for m in array.markers if m.ns == "food_path"]
        return bool(path) and np.allclose([path[0].points[-1].x, path[0].points[-1].y, path[0].points[-1].z],
                                          t_end[:3, 3], atol=1e-6)

    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline and not (
            any(p.total_cost == resp.plan.total_cost for p in plans) and any(ours(m) for m in markers)):
        rclpy.spin_once(node, timeout_sec=0.1)
    match = [p for p in plans if p.total_cost == resp.plan.total_cost]
    assert match, "the plan did not arrive on /bite_plan"
    assert len(match[-1].food_poses) == len(resp.plan.food_poses)
    mine = [m for m in markers if ours(m)]
    assert mine, "no markers for the plan on /bite_plan/markers"
    assert mine[-1].markers[0].action == Marker.DELETEALL
    by_ns = {m.ns: m for m in mine[-1].markers if m.ns}
    assert {"food_path", "fork_path", "goal_medoids", "mouth", "mouth_opening", "food_at_goal"} <= set(by_ns)
    assert all(m.header.frame_id == "base" for m in mine[-1].markers)
    assert len(by_ns["alternatives"].points) >= 2 if resp.alternatives else "alternatives" not in by_ns
    assert len(by_ns["goal_medoids"].points) == 6  # K
    node.destroy_subscription(sub_plan)
    node.destroy_subscription(sub_markers)


# ----------------------------------------------------------------------------- latest topics
def test_latest_food_and_mouth_are_used(node):
    ns = "/topic_test"
    remaps = ["-r", "__node:=planner_topics", "-r", f"/plan_bite:={ns}/plan_bite",
              "-r", f"/food_geometry:={ns}/food_geometry", "-r", f"/mouth_state:={ns}/mouth_state",
              "-r", f"/bite_plan:={ns}/bite_plan", "-r", f"/bite_plan/markers:={ns}/bite_plan/markers"]
    # (what this test adds to the module's node goes when it ends, however it ends: a failed try's mouth timer left
    # publishing made its rerun see a /mouth_state before any was published)
    with process(planner_argv(*remaps)) as proc, contextlib.ExitStack() as cleanup:
        client = wait_for(node, node.create_client(PlanBite, f"{ns}/plan_bite"), proc)
        cleanup.callback(node.destroy_client, client)
        empty = PlanBite.Request(food=FoodGeometry(), mouth=MouthState())
        resp = call(node, client, empty)
        assert Status(resp.status) is Status.INVALID_REQUEST
        assert "/food_geometry" in resp.message and "/mouth_state" in resp.message, resp.message

        scene = Scene.build("carrot", "horizontal")
        # The mouth somewhere else than the default pose: the node must use the published one.
        t_bm = make_transform(np.eye(3), [0.0, 0.04, -0.03]) @ scene.T_base_mouth @ turn([0, 1, 0], 10.0)
        mouth = MouthModel(0.06, 0.05, scene.params.mouth_depth)
        food_pub = node.create_publisher(FoodGeometry, f"{ns}/food_geometry", LATCHED)
        cleanup.callback(node.destroy_publisher, food_pub)
        food_pub.publish(conv.food_to_msg(scene.food, scene.T_fork_food))
        mouth_pub = node.create_publisher(MouthState, f"{ns}/mouth_state", QoSProfile(depth=1))
        cleanup.callback(node.destroy_publisher, mouth_pub)
        mouth_msg = conv.mouth_to_msg(mouth, t_bm)
        timer = node.create_timer(0.05, lambda: mouth_pub.publish(mouth_msg))
        cleanup.callback(node.destroy_timer, timer)
        deadline = time.monotonic() + 10.0
        while True:  # until the node has both messages
            resp = call(node, client, empty)
            if Status(resp.status) is not Status.INVALID_REQUEST or time.monotonic() > deadline:
                break
            rclpy.spin_once(node, timeout_sec=0.2)
        assert Status(resp.status) is Status.SUCCESS, resp.message
        fork = conv.pose_msgs_to_matrices(resp.plan.fork_poses)[-1]
        food_in_mouth = conv.pose_msgs_to_matrices(resp.plan.food_poses)[-1]
        used = Scene(scene.food, scene.T_fork_food, mouth, t_bm, scene.params)
        np.testing.assert_allclose(fork, used.base_forktip(food_in_mouth), atol=1e-6)
        assert final_pose_is_feasible(used, resp.plan)
        # A request that gives its own mouth but no food: food from the topic, mouth from the request.
        req = request_from_scene(scene)
        req.food = FoodGeometry()
        resp = call(node, client, req)
        assert Status(resp.status) is Status.SUCCESS, resp.message
        assert final_pose_is_feasible(scene, resp.plan)
        # A broken latched food is reported as such.
        broken = conv.food_to_msg(scene.food, scene.T_fork_food)
        broken.mesh.vertices[0] = Point(x=math.nan, y=0.0, z=0.0)
        food_pub.publish(broken)
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline:
            resp = call(node, client, empty)
            if Status(resp.status) is Status.INVALID_REQUEST:
                break
            rclpy.spin_once(node, timeout_sec=0.1)
        assert resp.message.startswith("food (latest /food_geometry): food.mesh.vertices"), resp.message
        # The mouth stream stops: once the latest /mouth_state is older than mouth_max_age
        # (1 s by default, unstamped: since receipt), a request without a mouth is refused...
        node.destroy_timer(timer)
        no_mouth = request_from_scene(scene)
        no_mouth.mouth = MouthState()
        time.sleep(1.3)
        resp = call(node, client, no_mouth)
        assert Status(resp.status) is Status.INVALID_REQUEST
        assert resp.message.startswith("mouth (latest /mouth_state): ") and "mouth_max_age 1 s" in resp.message, \
            resp.message
        # ... also when it keeps coming but its header.stamp is 3 s old ...
        old_msg = conv.mouth_to_msg(mouth, t_bm)
        old_msg.header.stamp = (node.get_clock().now() - rclpy.duration.Duration(seconds=3.0)).to_msg()
        timer = node.create_timer(0.05, lambda: mouth_pub.publish(old_msg))
        cleanup.callback(node.destroy_timer, timer)
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.1)
            resp = call(node, client, no_mouth)
            if "by its header.stamp" in resp.message:
                break
        assert Status(resp.status) is Status.INVALID_REQUEST and "old by its header.stamp" in resp.message, \
            resp.message
        # ... and a fresh one is used again.
        node.destroy_timer(timer)
        timer = node.create_timer(0.05, lambda: mouth_pub.publish(mouth_msg))
        cleanup.callback(node.destroy_timer, timer)
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.1)
            resp = call(node, client, no_mouth)
            if Status(resp.status) is not Status.INVALID_REQUEST:
                break
        assert Status(resp.status) is Status.SUCCESS, resp.message
        assert final_pose_is_feasible(used, resp.plan)
        node.destroy_timer(timer)
        node.destroy_publisher(food_pub)
        node.destroy_publisher(mouth_pub)
        node.destroy_client(client)
        assert proc.poll() is None


# ----------------------------------------------------------------------------- CLI client
def run_service_cli(*args, timeout=60):
    return subprocess.run([sys.executable, "-m", "bite_transfer_planner.cli.plan", "--service", *args],
                          capture_output=True, text=True, timeout=timeout)


def test_service_cli_prints_costs_and_writes_json(plan_client, tmp_path):
    out = tmp_path / "plan.json"
    res = run_service_cli("--food", "carrot", "--preset", "yaw", "--seed", "2", "--json", str(out))
    assert res.returncode == 0, res.stdout + res.stderr
    assert "carrot/yaw ce via /plan_bite: SUCCESS" in res.stdout and "J_C" in res.stdout
    data = json.loads(out.read_text())
    assert data["status"] == "SUCCESS" and data["service"] == "/plan_bite"
    for key in ("mouth", "food", "pose_on_fork", "plan", "alternatives", "timings", "message"):
        assert key in data, key
    plan = data["plan"]
    assert plan["method"] == "ce"
    for key in ("food_poses", "fork_poses", "joint_names", "joint_waypoints", "time_from_start", "comfort_cost",
                "efficiency_cost", "distance_cost", "total_cost"):
        assert key in plan, key
    assert len(plan["joint_waypoints"]) == len(plan["food_poses"]) and len(plan["joint_waypoints"][0]) == 7
    assert data["timings"]["round_trip"] >= data["timings"]["total"] > 0.0
    scene = Scene.build("carrot", "yaw")
    last = Pose.from_dict(plan["food_poses"][-1]).matrix()
    assert exact_check(scene.mouth, [(scene.food.vertices, scene.food.faces, last)])


def test_service_cli_without_a_node_fails_clearly():
    t0 = time.monotonic()
    res = run_service_cli("--service-name", "/nobody_serves_this", "--service-timeout", "2")
    assert res.returncode == 3
    assert "no planner node answers /nobody_serves_this within 2 s" in res.stderr
    assert time.monotonic() - t0 < 20.0


def test_bite_transfer_plan_service(plan_client, tmp_path):
    out = tmp_path / "plan.json"
    res = subprocess.run([CLI, "plan", "--service", "--preset", "horizontal", "--json", str(out)],
                         capture_output=True, text=True, timeout=90)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "carrot/horizontal ce via /plan_bite: SUCCESS" in res.stdout
    data = json.loads(out.read_text())
    assert data["status"] == "SUCCESS" and data["preset"] == "horizontal"
    res = subprocess.run([CLI, "plan", "--service", "--service-name", "/nobody_serves_this",
                          "--service-timeout", "1"], capture_output=True, text=True, timeout=60)
    assert res.returncode == 3 and "no planner node answers /nobody_serves_this within 1 s" in res.stderr


def test_node_is_still_alive(planner):
    assert planner.poll() is None
