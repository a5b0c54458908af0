"""The planner node in-process, through its public interfaces only: the /plan_bite service,
the /food_geometry topic and rclpy's parameter API.  The planning machine behind it is tested
on its own in test_worker.py; the node in its own process in tests/test_planner_node.py.
Names are remapped under /logic_test so that no other planner in the domain answers."""

from __future__ import annotations

import re
import threading
import time

import numpy as np
import pytest
import rclpy
from bite_transfer_core.parameters import defaults
from bite_transfer_core.ros.parameters import descriptor
from bite_transfer_msgs.msg import FoodGeometry
from bite_transfer_msgs.srv import PlanBite
from bite_transfer_planner.node_params import SCHEMA
from bite_transfer_planner.nodes.planner_node import PlannerNode
from bite_transfer_planner.pipeline import Status
from bite_transfer_planner.ros import conversions as conv
from bite_transfer_planner.ros.request import request_from_scene
from bite_transfer_planner.scene import Scene
from rclpy.executors import MultiThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

NS = "/logic_test"
REMAPS = [a for name in ("/plan_bite", "/food_geometry", "/mouth_state", "/bite_plan", "/bite_plan/markers")
          for a in ("-r", f"{name}:={NS}{name}")]
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
CALL_TIMEOUT = 30.0


class Running:
    """The planner node and a client node spinning on a MultiThreadedExecutor in a thread."""

    def __init__(self):
        self.context = rclpy.Context()
        rclpy.init(args=[], context=self.context)
        self.node = PlannerNode(context=self.context, cli_args=["--ros-args", *REMAPS, "-p", "n_samples:=60",
                                                                 "-p", "n_clusters:=6"])
        self.client_node = rclpy.create_node("logic_test_client", context=self.context)
        self.client = self.client_node.create_client(PlanBite, f"{NS}/plan_bite")
        self.executor = MultiThreadedExecutor(num_threads=4, context=self.context)
        self.executor.add_node(self.node)
        self.executor.add_node(self.client_node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()
        assert self.client.wait_for_service(timeout_sec=20.0), "the planner's service did not come up"

    def call(self, request) -> PlanBite.Response:
        resp = self.client.call(request, timeout_sec=CALL_TIMEOUT)
        assert resp is not None, f"no answer within {CALL_TIMEOUT} s"
        return resp

    def close(self):
        self.node.shutdown()
        self.executor.shutdown(timeout_sec=2.0)
        self.thread.join(5.0)
        self.node.destroy_node()
        self.client_node.destroy_node()
        rclpy.try_shutdown(context=self.context)


@pytest.fixture(scope="module")
def running():
    r = Running()
    try:
        yield r
    finally:
        r.close()


@pytest.fixture(scope="module")
def request_msg():
    return request_from_scene(Scene.build("carrot", "vertical"), method="distance", seed=4)


def test_success(running, request_msg):
    resp = running.call(request_msg)
    assert resp.status == Status.SUCCESS, resp.message
    assert len(resp.plan.food_poses) >= 2 and resp.plan.method == "distance"
    assert resp.plan.header.frame_id == "base" and resp.plan.header.stamp.sec > 0


def test_second_request_while_planning_is_busy_at_once(running, request_msg):
    assert running.node.set_parameters([Parameter("n_samples", value=150), Parameter("n_clusters", value=15)])[0] \
        .successful  # Table II budgets: the first plan surely outlasts the second call
    try:
        first = running.client.call_async(request_from_scene(Scene.build("carrot", "yaw"), seed=5))
        time.sleep(0.1)
        t0 = time.monotonic()
        busy = running.call(request_msg)
        assert busy.status == Status.BUSY and busy.message.startswith("busy"), busy.message
        assert time.monotonic() - t0 < 1.0
        # An invalid request is still answered INVALID_REQUEST (validation comes first).
        bad = request_from_scene(Scene.build(), method="teleport")
        assert running.call(bad).status == Status.INVALID_REQUEST
        deadline = time.monotonic() + CALL_TIMEOUT
        while not first.done() and time.monotonic() < deadline:
            time.sleep(0.01)
        assert first.done() and first.result().status == Status.SUCCESS, first.result()
        assert int(re.search(r"of (\d+) goals", first.result().message)[1]) > 6  # planned with K = 15
    finally:
        assert running.node.set_parameters([Parameter("n_clusters", value=6), Parameter("n_samples", value=60)])[0] \
            .successful
    assert running.call(request_msg).status == Status.SUCCESS  # the slot is free again


def test_start_outside_the_joint_limits_is_invalid(running):
    q = np.zeros(7)
    q[3] = 2.5
    resp = running.call(request_from_scene(Scene.build(), start_q=q))
    assert resp.status == Status.INVALID_REQUEST
    assert resp.message.startswith("start.position: panda_joint4 = 2.500 rad"), resp.message


def test_parameters_are_validated_with_a_reason(running):
    node = running.node
    res = node.set_parameters([Parameter("n_clusters", value=500)])[0]
    assert not res.successful and res.reason == "n_clusters: 500 exceeds n_samples 60"
    res = node.set_parameters([Parameter("offset_min", value=[0.0, 0.0])])[0]
    assert not res.successful and res.reason.startswith("offset_min: need 3 values")
    res = node.set_parameters([Parameter("alpha", value=-1.0)])[0]
    assert not res.successful  # outside the descriptor's closed range: rclpy's own reason
    res = node.set_parameters([Parameter("alpha", value=0.0)])[0]
    assert not res.successful and res.reason == "alpha: must be in (0, inf), got 0.0"  # the open end
    res = node.set_parameters([Parameter("default_method", value="fast")])[0]
    assert not res.successful and res.reason.startswith("default_method: unknown 'fast'")
    assert node.set_parameters([Parameter("r_up", value=2.0)])[0].successful
    assert node.config.params.r_up == 2.0
    assert node.set_parameters([Parameter("r_up", value=1.5)])[0].successful
    assert node.config.params.r_up == 1.5
    for d in SCHEMA:
        got = node.describe_parameter(d.name)
        assert got.description == descriptor(d).description and got.read_only == d.read_only, d.name
    values = {d.name: node.get_parameter(d.name).value for d in SCHEMA}
    assert values == {**defaults(SCHEMA), "n_samples": 60, "n_clusters": 6}


def test_bad_latest_food_is_reported(running, request_msg):
    pub = running.client_node.create_publisher(FoodGeometry, f"{NS}/food_geometry", LATCHED)
    broken = conv.food_to_msg(Scene.build().food, np.eye(4))
    broken.mesh.triangles = list(broken.mesh.triangles)[:-1]
    pub.publish(broken)
    req = PlanBite.Request()
    req.mouth = request_msg.mouth
    deadline = time.monotonic() + 10.0
    while True:
        resp = running.call(req)
        if "no /food_geometry has been received" not in resp.message:
            break
        assert time.monotonic() < deadline, resp.message
        time.sleep(0.05)
    assert resp.status == Status.INVALID_REQUEST
    assert resp.message == "food (latest /food_geometry): food.mesh: mesh is not watertight"
    running.client_node.destroy_publisher(pub)
