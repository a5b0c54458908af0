"""The perception nodes in their own processes against the fake hardware, over DDS (issue 12).

mouth_tracker: /mouth_state at the camera rate within 1 cm and 10 degrees of /sim/mouth_state, also
while the head moves; a face turned away is ``detected = false`` with the last good stamp; dropped
camera frames are bridged; a subscriber that asks for the watchdog's deadline is served.

food_perception (passive: the fork where it is): /perceive_food against /sim/food_geometry, the
latched /food_geometry, and every refusal with its named status (INVALID_REQUEST, NO_FOOD_DETECTED,
SENSOR_TIMEOUT, FAILED without the trajectory follower).  The active views, through the follower,
are tests/test_perception_graph.py.
"""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest
import rclpy
from bite_transfer_control.ros.control_graph import parameter, pose_msg
from bite_transfer_core.frames import DEFAULT_T_BASE_MOUTH
from bite_transfer_core.ros.time import to_seconds
from bite_transfer_core.transforms import axis_angle_to_matrix, pose_to_matrix
from bite_transfer_msgs.msg import FoodGeometry, MouthState
from bite_transfer_msgs.srv import PerceiveFood, SetPerson
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.srv import SetParameters
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rosproc import process

pytestmark = pytest.mark.ros_graph  # nodes as processes over DDS: a failure runs once more (conftest.py)

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
# as the watchdog subscribes: best effort is compatible with the tracker's reliable writer, and the
# 0.5 s deadline it asks for is longer than the two camera periods the tracker offers
# a node just started answers at once, before its camera subscriptions have matched the camera's
# writers (1-3 s here under load): the food_perception tests give it the time to hear a first frame
JUST_STARTED = ("-p", "frame_timeout:=6.0")
MOUTH_QOS = QoSProfile(depth=50, reliability=ReliabilityPolicy.BEST_EFFORT, deadline=Duration(seconds=0.5))


def node_argv(package: str, name: str, *ros_args: str) -> list[str]:
    import sys

    return [sys.executable, "-m", f"{package}.nodes.{name}", *(["--ros-args", *ros_args] if ros_args else [])]


def pose_of(p) -> np.ndarray:
    return pose_to_matrix(np.array([p.position.x, p.position.y, p.position.z]),
                          np.array([p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w]))


class Probe:
    """The test's node: records /mouth_state, /sim/mouth_state, /food_geometry, /sim/food_geometry and
    /diagnostics with arrival times; calls services; spins in its own thread."""

    def __init__(self):
        self.node = rclpy.create_node("perception_probe")
        self.lock = threading.Lock()
        self.logs: dict[str, list] = {}
        for topic, typ, qos in (("/mouth_state", MouthState, MOUTH_QOS),
                                ("/sim/mouth_state", MouthState, qos_profile_sensor_data),
                                ("/food_geometry", FoodGeometry, LATCHED),
                                ("/sim/food_geometry", FoodGeometry, LATCHED),
                                ("/diagnostics", DiagnosticArray, qos_profile_sensor_data)):
            self.logs[topic] = []
            self.node.create_subscription(typ, topic, self._recorder(topic), qos)
        self.person = self.node.create_client(SetPerson, "/sim/set_person")
        self.hw_params = self.node.create_client(SetParameters, "/fake_hardware/set_parameters")
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        threading.Thread(target=self.executor.spin, daemon=True).start()

    def _recorder(self, topic):
        def record(msg):
            with self.lock:
                self.logs[topic].append((time.time(), msg))
        return record

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()

    def collect(self, topic: str, seconds: float) -> list:
        with self.lock:
            mark = len(self.logs[topic])
        time.sleep(seconds)
        with self.lock:
            return list(self.logs[topic][mark:])

    def wait_for(self, topic: str, pred=lambda m: True, timeout: float = 60.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self.lock:
                hits = [m for _, m in self.logs[topic] if pred(m)]
            if hits:
                return hits[-1]
            time.sleep(0.05)
        raise AssertionError(f"nothing on {topic} within {timeout} s")

    def call(self, client, request, timeout: float = 60.0):
        assert client.wait_for_service(timeout_sec=30.0), f"{client.srv_name} not available"
        fut = client.call_async(request)
        deadline = time.monotonic() + timeout
        while not fut.done() and time.monotonic() < deadline:
            time.sleep(0.01)
        assert fut.done(), f"{client.srv_name}: no answer within {timeout} s"
        return fut.result()

    def set_hw(self, **values):
        res = self.call(self.hw_params, SetParameters.Request(parameters=[parameter(k, v) for k, v in values.items()]))
        assert all(r.successful for r in res.results), [r.reason for r in res.results]

    def set_person(self, t_base_mouth, amplitude=(0.0, 0.0, 0.0), period=0.0):
        req = SetPerson.Request(mouth_pose=pose_msg(t_base_mouth), width=0.05, height=0.04, depth=0.03,
                                motion_period=float(period))
        req.motion_amplitude.x, req.motion_amplitude.y, req.motion_amplitude.z = (float(a) for a in amplitude)
        res = self.call(self.person, req)
        assert res.status == SetPerson.Response.SUCCESS, res.message

    def tracker_diagnostics(self, seconds: float = 2.5) -> dict:
        out: dict = {}
        for _, m in self.collect("/diagnostics", seconds):
            for st in m.status:
                if st.name == "mouth_tracker":
                    for kv in st.values:
                        try:
                            out[kv.key] = out.get(kv.key, 0.0) + float(kv.value)
                        except ValueError:
                            pass
        return out


@pytest.fixture(scope="module")
def probe():
    rclpy.init()
    p = Probe()
    try:
        yield p
    finally:
        p.close()
        rclpy.try_shutdown()


@pytest.fixture(scope="module")
def hardware(probe):
    with process(node_argv("bite_transfer_control", "fake_hardware")) as hw:
        probe.wait_for("/sim/food_geometry")
        yield hw


# --- mouth_tracker -----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def tracker(probe, hardware):
    with process(node_argv("bite_transfer_perception", "mouth_tracker")) as proc:
        probe.wait_for("/mouth_state", lambda m: m.detected, timeout=90.0)
        yield proc
        assert proc.poll() is None, "mouth_tracker died"


def errors(pairs) -> tuple[np.ndarray, np.ndarray]:
    """Position [m] and normal [deg] errors of (estimate, truth) message pairs."""
    pos, ang = [], []
    for est, truth in pairs:
        a, b = pose_of(est.pose), pose_of(truth.pose)
        pos.append(np.linalg.norm(a[:3, 3] - b[:3, 3]))
        ang.append(math.degrees(math.acos(min(1.0, float(a[:3, 2] @ b[:3, 2])))))
    return np.array(pos), np.array(ang)


def matched(probe, seconds: float) -> list:
    """(/mouth_state, the /sim/mouth_state nearest its stamp) for every detection in ``seconds``."""
    with probe.lock:
        m0, s0 = len(probe.logs["/mouth_state"]), len(probe.logs["/sim/mouth_state"])
    time.sleep(seconds)
    with probe.lock:
        est = [m for _, m in probe.logs["/mouth_state"][m0:]]
        sim = [m for _, m in probe.logs["/sim/mouth_state"][max(0, s0 - 100):]]
    t_sim = np.array([to_seconds(m.header.stamp) for m in sim])
    out = [(e, sim[int(np.argmin(np.abs(t_sim - to_seconds(e.header.stamp))))]) for e in est if e.detected]
    return est, out


def test_the_mouth_is_tracked_within_a_centimetre(probe, tracker):
    est, pairs = matched(probe, 4.0)
    assert len(est) >= 28, f"{len(est)} /mouth_state in 4 s (camera at 10 Hz)"
    assert len(pairs) >= 0.9 * len(est)
    pos, ang = errors(pairs)
    assert pos.max() < 0.01 and ang.max() < 10.0, f"position up to {pos.max() * 1e3:.1f} mm, normal {ang.max():.1f} deg"
    m = pairs[-1][0]
    assert m.header.frame_id == "base" and (m.width, m.height) == (0.05, 0.04) and 0.0 < m.confidence <= 1.0


def test_the_mouth_is_tracked_while_the_head_moves(probe, tracker):
    probe.set_person(DEFAULT_T_BASE_MOUTH, amplitude=(0.0, 0.03, 0.02), period=4.0)
    try:
        # the motion is A sin(2 pi t / T) of the sim clock: setting it moves the head by up to 3.6 cm at
        # once, a jump the filter takes about a second to absorb; the head's motion is measured after it
        time.sleep(2.0)
        est, pairs = matched(probe, 6.0)
    finally:
        probe.set_person(DEFAULT_T_BASE_MOUTH)
    assert len(pairs) >= 0.85 * len(est) and len(pairs) >= 40
    travel = np.ptp([pose_of(t.pose)[:3, 3] for _, t in pairs], axis=0)
    assert np.linalg.norm(travel) > 0.03  # the head did move
    pos, ang = errors(pairs)
    assert pos.max() < 0.01 and ang.max() < 10.0, f"position up to {pos.max() * 1e3:.1f} mm, normal {ang.max():.1f} deg"


def test_a_face_turned_away_is_not_detected_and_keeps_the_last_stamp(probe, tracker):
    good = probe.wait_for("/mouth_state", lambda m: m.detected)
    away = DEFAULT_T_BASE_MOUTH.copy()
    away[:3, :3] = DEFAULT_T_BASE_MOUTH[:3, :3] @ axis_angle_to_matrix(np.array([0.0, 1.0, 0.0]), math.radians(150))
    probe.set_person(away)
    try:
        lost = [m for _, m in probe.collect("/mouth_state", 2.0)]
    finally:
        probe.set_person(DEFAULT_T_BASE_MOUTH)
    hidden = [m for m in lost if not m.detected]
    assert len(hidden) >= 10, "the tracker keeps publishing at the camera rate"
    last = to_seconds(hidden[-1].header.stamp)
    assert last <= to_seconds(hidden[0].header.stamp) + 0.5 and last >= to_seconds(good.header.stamp)
    assert all(to_seconds(m.header.stamp) == last for m in hidden[len(hidden) // 2:])  # the last good stamp
    probe.wait_for("/mouth_state", lambda m: m.detected and to_seconds(m.header.stamp) > last + 0.5, timeout=10.0)


def test_dropped_camera_frames_are_bridged(probe, tracker):
    probe.set_hw(fault_camera_drop=0.3)
    try:
        diag = probe.tracker_diagnostics(4.5)
        est = [m for _, m in probe.collect("/mouth_state", 2.0)]
    finally:
        probe.set_hw(fault_camera_drop=0.0)
    assert diag.get("bridged frames", 0) >= 2, diag
    assert sum(m.detected for m in est) >= 0.7 * len(est)


# --- food_perception (passive) and its refusals -------------------------------------------------------
def perceive(probe, service: str, num_views: int = 3, timeout: float = 60.0):
    client = probe.node.create_client(PerceiveFood, service)
    try:
        return probe.call(client, PerceiveFood.Request(num_views=num_views), timeout)
    finally:
        probe.node.destroy_client(client)


@pytest.fixture(scope="module")
def food_node(probe, hardware):
    argv = node_argv("bite_transfer_perception", "food_perception", "-p", "active:=false", *JUST_STARTED)
    with process(argv) as proc:
        yield proc
        assert proc.poll() is None, "food_perception died"


def test_passive_views_give_the_food_on_the_fork(probe, food_node):
    truth = probe.wait_for("/sim/food_geometry")
    res = perceive(probe, "/perceive_food", 3)
    assert res.status == PerceiveFood.Response.SUCCESS, res.message
    food = res.food
    assert food.food_type == truth.food_type == "carrot"
    a, b = pose_of(food.pose_on_fork), pose_of(truth.pose_on_fork)
    assert np.linalg.norm(a[:3, 3] - b[:3, 3]) < 0.003
    assert math.degrees(math.acos(min(1.0, abs(float(a[:3, 2] @ b[:3, 2]))))) < 10.0
    ext = lambda m: np.sort([m.extents.x, m.extents.y, m.extents.z])  # noqa: E731
    np.testing.assert_allclose(ext(food), ext(truth), atol=0.003)
    assert food.volume == pytest.approx(truth.volume, rel=0.15) and food.mass == pytest.approx(1000 * food.volume)
    assert food.header.frame_id == "fork_tip" and len(food.mesh.triangles) > 20
    latched = probe.wait_for("/food_geometry", lambda m: m.volume == food.volume, timeout=5.0)
    assert latched.food_type == "carrot"


def test_a_bad_request_is_invalid(probe, food_node):
    res = perceive(probe, "/perceive_food", 13)
    assert res.status == PerceiveFood.Response.INVALID_REQUEST and "num_views: must be in [0, 12]" in res.message
    client = probe.node.create_client(PerceiveFood, "/perceive_food")
    try:
        for frame, xyz, quat, words in [("base", (0.0, 0.0, 0.02), (0.0, 0.0, 0.0, 1.0), "must be 'fork_tip'"),
                                        ("fork_tip", (0.0, 0.0, 0.02), (0.0, 0.0, 0.0, math.nan), "unit quaternion"),
                                        ("fork_tip", (0.0, 0.0, 3.0), (0.0, 0.0, 0.0, 1.0), "at most 0.2 m")]:
            req = PerceiveFood.Request(num_views=1)
            req.bite_mouth.header.frame_id = frame
            p, o = req.bite_mouth.pose.position, req.bite_mouth.pose.orientation
            p.x, p.y, p.z = xyz
            o.x, o.y, o.z, o.w = quat
            res = probe.call(client, req, 30.0)
            assert res.status == PerceiveFood.Response.INVALID_REQUEST and words in res.message, res.message
    finally:
        probe.node.destroy_client(client)
    assert food_node.poll() is None


def test_no_food_colour_is_no_food_detected(probe, hardware, tmp_path):
    colours = tmp_path / "blue.yaml"
    colours.write_text("blueberry:\n  - {lower: [100, 150, 40], upper: [130, 255, 255]}\n")
    with process(node_argv("bite_transfer_perception", "food_perception", "-r", "__node:=food_perception_blue",
                           "-r", "/perceive_food:=/perceive_food_blue", "-p", "active:=false",
                           "-p", f"food_colours_file:={colours}", *JUST_STARTED)) as proc:
        res = perceive(probe, "/perceive_food_blue", 2)
        assert proc.poll() is None
    assert res.status == PerceiveFood.Response.NO_FOOD_DETECTED, res.message
    assert "no pixel of any food colour near the fork tip" in res.message


def test_no_camera_is_a_sensor_timeout(probe, hardware):
    with process(node_argv("bite_transfer_perception", "food_perception", "-r", "__node:=food_perception_blind",
                           "-r", "/perceive_food:=/perceive_food_blind", "-r", "/camera/color/image_raw:=/no/color",
                           "-p", "frame_timeout:=0.5")) as proc:
        res = perceive(probe, "/perceive_food_blind", 2)
        assert proc.poll() is None
    assert res.status == PerceiveFood.Response.SENSOR_TIMEOUT and "no camera frame" in res.message


def test_active_views_without_the_follower_fail_with_the_reason(probe, hardware):
    with process(node_argv("bite_transfer_perception", "food_perception", "-r", "__node:=food_perception_active",
                           "-r", "/perceive_food:=/perceive_food_active", *JUST_STARTED)) as proc:
        res = perceive(probe, "/perceive_food_active", 2)
        assert proc.poll() is None
    assert res.status == PerceiveFood.Response.FAILED and "no /execute_bite server" in res.message
