"""Two real processes talk bite_transfer_msgs over DDS on loopback: a topic, a service, an action."""

from __future__ import annotations

import os
import select
import time

import pytest
import rclpy
from bite_transfer_msgs.action import ExecuteBite
from bite_transfer_msgs.msg import BitePlan, FoodGeometry
from bite_transfer_msgs.srv import PlanBite
from geometry_msgs.msg import Pose
from rclpy.action import ActionClient
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosproc import process, python_script, ros_node

pytestmark = pytest.mark.ros_graph  # nodes as processes over DDS: a failure runs once more (conftest.py)

PEER = os.path.join(os.path.dirname(__file__), "peers", "interface_peer.py")


def wait_line(proc, text: str, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        ready, _, _ = select.select([proc.stdout], [], [], 0.2)
        if ready:
            line = proc.stdout.readline()
            if text in line:
                return
        assert proc.poll() is None, f"peer exited with {proc.returncode}"
    raise AssertionError(f"peer did not print {text!r} within {timeout} s")


def spin_until(node, future, timeout: float):
    rclpy.spin_until_future_complete(node, future, timeout_sec=timeout)
    assert future.done(), "no answer within the timeout"
    return future.result()


@pytest.fixture
def peer():
    with process(python_script(PEER)) as proc:
        wait_line(proc, "READY", timeout=20.0)
        yield proc


@pytest.fixture
def node():
    with ros_node("multiprocess_test_client") as n:
        yield n


def test_peer_is_another_process(peer):
    assert peer.pid != os.getpid()


def test_topic_service_action_across_processes(peer, node):
    # Topic (transient local: arrives although published before we subscribed).
    got = []
    qos = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                     reliability=ReliabilityPolicy.RELIABLE)
    node.create_subscription(FoodGeometry, "/peer/food_geometry", got.append, qos)
    deadline = time.monotonic() + 10.0
    while not got and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.1)
    assert got, "no FoodGeometry from the peer"
    assert got[0].food_type == "carrot"
    assert got[0].volume == pytest.approx(1.5e-5)
    assert got[0].extents.z == pytest.approx(0.06)

    # Service: the answer depends on the request.
    client = node.create_client(PlanBite, "/peer/plan_bite")
    assert client.wait_for_service(timeout_sec=10.0), "PlanBite service not available"
    req = PlanBite.Request(method="comfort", seed=7)
    req.food = got[0]
    res = spin_until(node, client.call_async(req), 10.0)
    assert res.status == PlanBite.Response.SUCCESS
    assert res.plan.method == "comfort"
    assert res.plan.food_poses[-1].position.z == pytest.approx(-0.07)
    assert res.plan.efficiency_cost == pytest.approx(0.15)
    bad = spin_until(node, client.call_async(PlanBite.Request(method="teleport")), 10.0)
    assert bad.status == PlanBite.Response.INVALID_REQUEST
    assert "method" in bad.message

    # Action: feedback stream and result.
    action = ActionClient(node, ExecuteBite, "/peer/execute_bite")
    assert action.wait_for_server(timeout_sec=10.0), "ExecuteBite server not available"
    feedback = []
    goal = ExecuteBite.Goal(plan=BitePlan(food_poses=[Pose(), Pose(), Pose()]))
    handle = spin_until(node, action.send_goal_async(goal, feedback_callback=feedback.append), 10.0)
    assert handle.accepted
    result = spin_until(node, handle.get_result_async(), 10.0).result
    assert result.status == ExecuteBite.Result.SUCCEEDED
    assert result.message == "followed 3 waypoints"
    # Feedback is best effort in timing but comes over the same reliable DDS link.
    for _ in range(10):
        rclpy.spin_once(node, timeout_sec=0.05)
    assert feedback and feedback[-1].feedback.progress <= 1.0
    empty = spin_until(node, action.send_goal_async(ExecuteBite.Goal()), 10.0)
    empty_result = spin_until(node, empty.get_result_async(), 10.0).result
    assert empty_result.status == ExecuteBite.Result.INVALID
    action.destroy()
