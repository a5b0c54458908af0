"""The planner node's threading and request handling, in-process with the real planner.

The service callback is called directly from threads (as the MultiThreadedExecutor does).
"""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest
import rclpy
from bite_transfer_msgs.srv import PlanBite
from bite_transfer_planner.nodes import planner_node as pn
from bite_transfer_planner.ros import conversions as conv
from bite_transfer_planner.scene import Scene
from rclpy.parameter import Parameter

OK, BUSY, FAILED, INVALID = (PlanBite.Response.SUCCESS, PlanBite.Response.BUSY,
                              PlanBite.Response.PLANNING_FAILED, PlanBite.Response.INVALID_REQUEST)


@pytest.fixture
def node():
    context = rclpy.Context()
    rclpy.init(args=[], context=context)
    n = pn.PlannerNode(context=context)
    try:
        yield n
    finally:
        n.shutdown()
        n.destroy_node()
        rclpy.try_shutdown(context=context)


def wait_until_planning(node, timeout=10.0):
    deadline = time.monotonic() + timeout
    while node._job is None and time.monotonic() < deadline:
        time.sleep(0.005)
    assert node._job is not None, "the worker never started planning"


@pytest.fixture(scope="module")
def request_msg():
    return conv.request_from_scene(Scene.build("carrot", "vertical"), method="distance", seed=4)


def call(node, req):
    return node._on_plan_bite(req, PlanBite.Response())


def call_in_thread(node, req):
    out = {}
    t = threading.Thread(target=lambda: out.setdefault("r", call(node, req)))
    t.start()
    return t, out


def test_success(node, request_msg):
    resp = call(node, request_msg)
    assert resp.status == OK, resp.message
    assert len(resp.plan.food_poses) >= 2 and resp.plan.method == "distance"


def test_second_request_while_planning_is_busy_at_once(node, request_msg):
    t, out = call_in_thread(node, request_msg)
    wait_until_planning(node)
    t0 = time.monotonic()
    busy = call(node, request_msg)
    assert busy.status == BUSY and "busy" in busy.message and time.monotonic() - t0 < 0.5
    # An invalid request is still answered INVALID_REQUEST (validation comes first).
    bad = conv.request_from_scene(Scene.build(), method="teleport")
    assert call(node, bad).status == INVALID
    t.join(30.0)
    assert out["r"].status == OK
    assert call(node, request_msg).status == OK  # the slot is free again


def test_start_outside_the_joint_limits_is_invalid(node):
    q = np.zeros(7)
    q[3] = 2.5
    resp = call(node, conv.request_from_scene(Scene.build(), start_q=q))
    assert resp.status == INVALID and resp.message.startswith("start.position: panda_joint4 = 2.500 rad")


def test_parameters_are_validated_with_a_reason(node):
    res = node.set_parameters([Parameter("n_clusters", value=500)])[0]
    assert not res.successful and res.reason == "n_clusters: 500 exceeds n_samples 150"
    res = node.set_parameters([Parameter("offset_min", value=[0.0, 0.0])])[0]
    assert not res.successful and res.reason.startswith("offset_min/offset_max")
    res = node.set_parameters([Parameter("alpha", value=-1.0)])[0]
    assert not res.successful  # outside the descriptor's range: rclpy's own reason
    assert node.set_parameters([Parameter("r_up", value=2.0)])[0].successful
    assert node.params.r_up == 2.0
    res = node.set_parameters([Parameter("default_method", value="fast")])[0]
    assert not res.successful and "default_method" in res.reason
    for spec in pn.PARAMETERS:
        d = node.describe_parameter(spec.name)
        assert d.description == spec.description


def test_shutdown_releases_a_waiting_caller(node, request_msg):
    t, out = call_in_thread(node, request_msg)
    wait_until_planning(node)
    node.shutdown()
    t.join(5.0)
    assert not t.is_alive() and out["r"].status == FAILED and "shutting down" in out["r"].message


def test_bad_latest_food_is_reported(node, request_msg):
    broken = conv.food_to_msg(Scene.build().food, np.eye(4))
    broken.mesh.triangles = list(broken.mesh.triangles)[:-1]
    node._on_food(broken)
    req = PlanBite.Request()
    req.mouth = request_msg.mouth
    resp = call(node, req)
    assert resp.status == INVALID
    assert resp.message == "food (latest /food_geometry): food.mesh: mesh is not watertight"
