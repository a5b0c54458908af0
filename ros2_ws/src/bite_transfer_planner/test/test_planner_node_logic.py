"""The planner node's threading and failure handling, in-process with a stand-in planner.

The service callback is called directly from threads (as the MultiThreadedExecutor does);
the stand-in BitePlanner lets each test decide how long a plan takes and how it ends.
"""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest
import rclpy
from bite_transfer_msgs.srv import PlanBite
from bite_transfer_planner import ros_conversions as conv
from bite_transfer_planner.nodes import planner_node as pn
from bite_transfer_planner.planner import Plan, PlanResult
from bite_transfer_planner.scene import Scene
from rclpy.parameter import Parameter

OK, BUSY, TIMEOUT, FAILED, INVALID = (PlanBite.Response.SUCCESS, PlanBite.Response.BUSY, PlanBite.Response.TIMEOUT,
                                      PlanBite.Response.PLANNING_FAILED, PlanBite.Response.INVALID_REQUEST)


class FakeRobot:
    lower = np.full(7, -2.0)
    upper = np.full(7, 2.0)


class FakePlanner:
    """plan() waits for ``release`` (or ``delay`` s), then returns ``outcome`` (or raises it)."""

    def __init__(self):
        self.robot = FakeRobot()
        self.delay = 0.0
        self.release: threading.Event | None = None
        self.outcome = "SUCCESS"
        self.calls = []
        self.started = threading.Event()
        self.closed = False

    def plan(self, scene, method, weights, seed, timeout, start_q):
        self.calls.append((method, seed, timeout, None if start_q is None else start_q.copy()))
        self.started.set()
        if self.release is not None:
            self.release.wait(10.0)
        time.sleep(self.delay)
        if isinstance(self.outcome, Exception):
            raise self.outcome
        if self.outcome != "SUCCESS":
            return PlanResult(self.outcome, "why not", timings={"sampling": 0.01, "total": 0.02})
        poses = np.tile(np.eye(4), (3, 1, 1))
        poses[:, 2, 3] = [0.1, 0.05, -0.01]
        plan = Plan(method, poses, scene.base_forktip(poses), np.zeros((3, 7)), np.arange(3.0), 0.1, 0.9, 0.2,
                    0.3, 1.0)
        return PlanResult("SUCCESS", "ok", plan, [], {"sampling": 0.01, "clustering": 0.0, "total": 0.02})

    def close(self):
        self.closed = True


@pytest.fixture
def fake():
    return FakePlanner()


@pytest.fixture
def node(fake, monkeypatch):
    monkeypatch.setattr(pn.PlannerNode, "_make_planner", lambda self: fake)
    monkeypatch.setattr(pn, "RESPONSE_MARGIN", 0.3)
    context = rclpy.Context()
    rclpy.init(args=[], context=context)
    n = pn.PlannerNode(context=context, parameter_overrides=[
        Parameter("sampling_timeout", value=0.1), Parameter("rrt_timeout", value=0.1)])
    try:
        yield n
    finally:
        n.shutdown()
        n.destroy_node()
        rclpy.try_shutdown(context=context)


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


def test_success_and_arguments(node, fake, request_msg):
    resp = call(node, request_msg)
    assert resp.status == OK and len(resp.plan.food_poses) == 3
    assert fake.calls == [("distance", 4, None, None)]
    req = conv.request_from_scene(Scene.build(), timeout=2.5, start_q=np.zeros(7))
    assert call(node, req).status == OK
    method, _, timeout, q = fake.calls[-1]
    assert (method, timeout) == ("ce", 2.5) and np.array_equal(q, np.zeros(7))


def test_second_request_while_planning_is_busy_at_once(node, fake, request_msg):
    fake.release = threading.Event()
    t, out = call_in_thread(node, request_msg)
    assert fake.started.wait(5.0)
    t0 = time.monotonic()
    busy = call(node, request_msg)
    assert busy.status == BUSY and "busy" in busy.message and time.monotonic() - t0 < 0.5
    # An invalid request is still answered INVALID_REQUEST (validation comes first).
    bad = conv.request_from_scene(Scene.build(), method="teleport")
    assert call(node, bad).status == INVALID
    fake.release.set()
    t.join(5.0)
    assert out["r"].status == OK
    assert call(node, request_msg).status == OK  # the slot is free again


def test_overrun_answers_timeout_stays_busy_and_is_not_published(node, fake, request_msg):
    published = []
    node._plan_pub.publish = published.append
    fake.release = threading.Event()
    t0 = time.monotonic()
    resp = call(node, request_msg)  # waits rrt_timeout 0.1 + sampling 0.1 + margin 0.3
    assert resp.status == TIMEOUT and "stays busy" in resp.message
    assert 0.4 < time.monotonic() - t0 < 3.0
    assert call(node, request_msg).status == BUSY  # the worker is still at it
    fake.release.set()
    deadline = time.monotonic() + 5.0
    while node._job is not None and time.monotonic() < deadline:
        time.sleep(0.01)
    time.sleep(0.05)
    assert published == []  # the caller was told TIMEOUT: the late plan is not announced
    fake.release = None
    assert call(node, request_msg).status == OK
    deadline = time.monotonic() + 2.0
    while not published and time.monotonic() < deadline:
        time.sleep(0.01)
    assert len(published) == 1


@pytest.mark.parametrize("outcome, status", [
    (RuntimeError("pybullet exploded"), FAILED), (ImportError("no hbirrt"), FAILED),
    ("NO_FEASIBLE_GOALS", PlanBite.Response.NO_FEASIBLE_GOALS), ("TIMEOUT", TIMEOUT),
    ("INVALID_REQUEST", INVALID)])
def test_failures_are_answered_and_the_node_keeps_serving(node, fake, request_msg, outcome, status):
    fake.outcome = outcome
    resp = call(node, request_msg)
    assert resp.status == status
    if isinstance(outcome, Exception):
        assert str(outcome) in resp.message and type(outcome).__name__ in resp.message
    fake.outcome = "SUCCESS"
    assert call(node, request_msg).status == OK


def test_start_outside_the_joint_limits_is_invalid(node, fake):
    q = np.zeros(7)
    q[3] = 2.5
    resp = call(node, conv.request_from_scene(Scene.build(), start_q=q))
    assert resp.status == INVALID and resp.message.startswith("start.position: panda_joint4 = 2.500 rad")
    assert fake.calls == []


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


def test_shutdown_releases_a_waiting_caller(node, fake, request_msg):
    fake.release = threading.Event()
    t, out = call_in_thread(node, request_msg)
    assert fake.started.wait(5.0)
    node.shutdown()
    t.join(2.0)
    assert not t.is_alive() and out["r"].status == FAILED and "shutting down" in out["r"].message
    fake.release.set()


def test_bad_latest_food_is_reported(node, request_msg):
    broken = conv.food_to_msg(Scene.build().food, np.eye(4))
    broken.mesh.triangles = list(broken.mesh.triangles)[:-1]
    node._on_food(broken)
    req = PlanBite.Request()
    req.mouth = request_msg.mouth
    resp = call(node, req)
    assert resp.status == INVALID
    assert resp.message == "food (latest /food_geometry): food.mesh: mesh is not watertight"
