"""The fake_hardware node in its own process, over DDS on loopback (issue #10).

The arm follows /cmd_twist and stops without it, and ignores NaN, stale and wrongly framed
commands; the raw F/T reading at rest is gravity + bias in the sensor frame at two
orientations; pushing the food into the lips gives a force that grows with the push; the
depth image deprojected with camera_info lies on the true food surface; a held bite takes the
part of the food inside the mouth; every fault parameter produces its fault and clearing it
restores the stream; under use_sim_time the node publishes /clock and runs faster than real
time when asked.  The test drives the arm like a controller would: a P loop on /ee_pose.
"""

from __future__ import annotations

import math
import os
import threading
import time
from contextlib import contextmanager

import numpy as np
import pytest
import rclpy
from bite_transfer_control.ros.camera_publisher import CAMERA_QOS
from bite_transfer_control.ros.control_graph import parameter
from bite_transfer_control.sim.loop import MAX_LAG
from bite_transfer_core.geometry.cut import volume_inside
from bite_transfer_core.geometry.foods import food_from_mesh
from bite_transfer_core.ros.time import to_seconds
from bite_transfer_core.transforms import invert_transform, pose_to_matrix, rotation_angle
from bite_transfer_msgs.msg import BiteEvent, FoodGeometry, MouthState
from bite_transfer_msgs.srv import SetFood, SetPerson
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, TwistStamped, WrenchStamped
from rcl_interfaces.srv import SetParameters
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rosgraph_msgs.msg import Clock
from rosproc import ROOT, process
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_msgs.msg import Header
from std_srvs.srv import Trigger

pytestmark = pytest.mark.ros_graph  # nodes as processes over DDS: a failure runs once more (conftest.py)

CLI = os.path.join(ROOT, ".venv", "bin", "bite-transfer")
CONFIG = os.path.join(ROOT, "ros2_ws", "src", "bite_transfer_control", "config", "fake_hardware.yaml")

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
GRAVITY = np.array([0.0, 0.0, -9.81])
SENSOR_OFFSET = 0.16  # [m] the sensor origin behind the fork tips along fork_tip -z (fake_arm.FakeArmParams)
FORK_MASS = 0.05      # [kg] config/fake_hardware.yaml fork_mass
FORK_COM = np.array([0.0, 0.004, 0.07])  # [m] in the sensor frame (sim/config.py WorldParams.fork_com)
FORCE_BIAS = np.array([0.35, -0.20, 0.55])
TORQUE_BIAS = np.array([0.012, -0.008, 0.004])
FORCE_NOISE, TORQUE_NOISE = 0.02, 0.0005


def fake_hardware_argv(*ros_args: str) -> list[str]:
    return [CLI, "run", "bite_transfer_control", "fake_hardware", "--ros-args", "--params-file", CONFIG, *ros_args]


class Probe:
    """A test node that records every fake_hardware stream (arrival wall time, message) and
    spins in a thread of its own."""

    def __init__(self, name: str = "fake_hardware_probe"):
        self.node = rclpy.create_node(name)
        self.lock = threading.Lock()
        self.logs: dict[str, list] = {}
        n = self.node
        for topic, typ, qos in (("/ft_sensor/raw", WrenchStamped, qos_profile_sensor_data),
                                ("/ee_pose", PoseStamped, qos_profile_sensor_data),
                                ("/joint_states", JointState, qos_profile_sensor_data),
                                ("/camera/color/image_raw", Image, CAMERA_QOS),
                                ("/camera/depth/image_raw", Image, CAMERA_QOS),
                                ("/camera/camera_info", CameraInfo, CAMERA_QOS),
                                ("/sim/mouth_state", MouthState, qos_profile_sensor_data),
                                ("/sim/food_geometry", FoodGeometry, LATCHED),
                                ("/sim/bite", BiteEvent, QoSProfile(depth=20)),
                                ("/sim/arm_stopped", Header, QoSProfile(depth=20)),
                                ("/diagnostics", DiagnosticArray, QoSProfile(depth=10)),
                                ("/clock", Clock, QoSProfile(depth=10))):
            self.logs[topic] = []
            n.create_subscription(typ, topic, self._recorder(topic), qos)
        self.twist_pub = n.create_publisher(TwistStamped, "/cmd_twist", QoSProfile(depth=10))
        self.set_params = n.create_client(SetParameters, "/fake_hardware/set_parameters")
        self.reset_client = n.create_client(Trigger, "/sim/reset")
        self.food_client = n.create_client(SetFood, "/sim/set_food")
        self.person_client = n.create_client(SetPerson, "/sim/set_person")
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(n)
        self._spin = threading.Thread(target=self.executor.spin, daemon=True)
        self._spin.start()

    def _recorder(self, topic):
        def record(msg):
            with self.lock:
                self.logs[topic].append((time.time(), msg))
        return record

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()

    # --- reading ----------------------------------------------------------------------------
    def mark(self, topic: str) -> int:
        with self.lock:
            return len(self.logs[topic])

    def since(self, topic: str, mark: int) -> list:
        with self.lock:
            return list(self.logs[topic][mark:])

    def latest(self, topic: str, timeout: float = 10.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self.lock:
                if self.logs[topic]:
                    return self.logs[topic][-1][1]
            time.sleep(0.01)
        raise AssertionError(f"nothing on {topic} within {timeout} s")

    def collect(self, topic: str, seconds: float) -> list:
        m = self.mark(topic)
        time.sleep(seconds)
        return [msg for _, msg in self.since(topic, m)]

    def tip(self) -> np.ndarray:
        return pose_matrix(self.latest("/ee_pose").pose)

    def counters(self) -> dict:
        msg = self.latest("/diagnostics")
        return {kv.key: kv.value for kv in msg.status[0].values}

    # --- acting -----------------------------------------------------------------------------
    def twist(self, v, w=(0.0, 0.0, 0.0), stamp: float | None = None, frame: str = "base"):
        msg = TwistStamped()
        t = time.time() if stamp is None else stamp
        msg.header.stamp.sec, msg.header.stamp.nanosec = int(t), int((t % 1.0) * 1e9)
        msg.header.frame_id = frame
        msg.twist.linear.x, msg.twist.linear.y, msg.twist.linear.z = (float(x) for x in v)
        msg.twist.angular.x, msg.twist.angular.y, msg.twist.angular.z = (float(x) for x in w)
        self.twist_pub.publish(msg)

    def hold_twist(self, v, w=(0.0, 0.0, 0.0), seconds: float = 1.0, rate: float = 100.0, **kw) -> tuple[float, float]:
        """Publish a constant twist for ``seconds``; (stamp of the first, stamp of the last) [s].
        ``self.longest_gap`` [s]: the longest time between two of them (this process starved)."""
        first = last = None
        self.longest_gap = 0.0
        end = time.time() + seconds
        while time.time() < end:
            now = time.time()
            self.longest_gap = max(self.longest_gap, now - last) if last is not None else 0.0
            last = now
            first = first or last
            self.twist(v, w, stamp=last, **kw)
            time.sleep(1.0 / rate)
        return first, last

    def move_to(self, goal, timeout: float = 15.0, tol: float = 0.0005, speed: float = 0.05) -> np.ndarray:
        """P control of the fork tip position to ``goal`` (3,) [m, base]; the final tip position."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            err = np.asarray(goal) - self.tip()[:3, 3]
            if np.linalg.norm(err) < tol:
                break
            v = 10.0 * err  # a stiff loop: a slow creep would count as still (and the person bites)
            n = np.linalg.norm(v)
            self.twist(v if n < speed else v / n * speed)
            time.sleep(0.01)
        time.sleep(0.2)  # no more commands: the arm stops
        return self.tip()[:3, 3]

    def call(self, client, request, timeout: float = 10.0):
        assert client.wait_for_service(timeout_sec=timeout), f"{client.srv_name} not available"
        future = client.call_async(request)
        deadline = time.monotonic() + timeout
        while not future.done() and time.monotonic() < deadline:
            time.sleep(0.01)
        assert future.done(), f"no answer from {client.srv_name} within {timeout} s"
        return future.result()

    def set(self, **values) -> list:
        params = [parameter(name, value) for name, value in values.items()]
        return self.call(self.set_params, SetParameters.Request(parameters=params)).results

    def reset(self):
        res = self.call(self.reset_client, Trigger.Request())
        assert res.success, res.message
        time.sleep(0.2)


def pose_matrix(pose) -> np.ndarray:
    p, o = pose.position, pose.orientation
    return pose_to_matrix(np.array([p.x, p.y, p.z]), np.array([o.x, o.y, o.z, o.w]))


def wrench(msgs) -> tuple[np.ndarray, np.ndarray]:
    f = np.array([[m.wrench.force.x, m.wrench.force.y, m.wrench.force.z] for m in msgs])
    t = np.array([[m.wrench.torque.x, m.wrench.torque.y, m.wrench.torque.z] for m in msgs])
    return f, t


def food_of(msg: FoodGeometry):
    """(FoodModel, T_fork_food) of a FoodGeometry (the mesh is in its own food frame)."""
    v = np.array([(p.x, p.y, p.z) for p in msg.mesh.vertices])
    f = np.array([t.vertex_indices for t in msg.mesh.triangles], dtype=np.int64)
    food = food_from_mesh(v, f, msg.food_type)
    return food, pose_matrix(msg.pose_on_fork) @ food.T_source_food


@contextmanager
def running(argv: list[str], make_probe, first_topic: str, also: str):
    """fake_hardware started with ``argv``, rclpy up and a probe (``make_probe()``) once
    ``first_topic`` flows and ``also`` has a message; everything shut down afterwards."""
    with process(argv) as proc:
        rclpy.init()
        probe = make_probe()
        try:
            deadline = time.monotonic() + 60.0
            while not probe.logs[first_topic] and time.monotonic() < deadline:
                assert proc.poll() is None, f"fake_hardware exited:\n{proc.stdout.read()}"
                time.sleep(0.1)
            probe.latest(also, timeout=1.0)
            yield probe
        finally:
            probe.close()
            rclpy.try_shutdown()


@pytest.fixture(scope="module")
def sim():
    with running(fake_hardware_argv(), Probe, "/camera/depth/image_raw", "/camera/depth/image_raw") as probe:
        yield probe


# ----------------------------------------------------------------------------- arm
def fresh_counters(sim) -> dict:
    """The fake hardware's counters from a /diagnostics message sent after this call (1 Hz)."""
    m = sim.mark("/diagnostics")
    deadline = time.monotonic() + 5.0
    while len(sim.since("/diagnostics", m)) < 2 and time.monotonic() < deadline:
        time.sleep(0.05)
    return sim.counters()


def motion_of(poses, nominal: float):
    """The motion in a /ee_pose log [(stamp, xyz)]: (xyz, speed over the clean intervals, time the
    physics lost, the last moving stamp).  An interval between two samples is
    ``nominal`` (the state period) or a few of them (best-effort messages lost).  One longer than
    MAX_LAG + nominal / 2 may hold a re-anchor of the physics clock (MAX_LAG 50 ms: the loop fell
    behind real time and skipped that time, the stamps jump ahead of the motion) or many lost
    messages (the probe starved); the time it did not move at the clean intervals' speed was lost
    to the simulation."""
    stamps = np.array([s for s, _ in poses])
    xyz = np.array([p for _, p in poses])
    dt, dx = np.diff(stamps), np.linalg.norm(np.diff(xyz, axis=0), axis=1)
    moving = np.flatnonzero(dx > 1e-6)
    a, b = moving[0], moving[-1] + 1  # the moving intervals [a, b)
    dt, dx = dt[a:b], dx[a:b]
    clean = dt < MAX_LAG + nominal / 2
    speed = dx[clean].sum() / dt[clean].sum()
    lost = float(np.clip(dt[~clean] - dx[~clean] / speed, 0.0, None).sum())
    return xyz, speed, lost, stamps[b]


def test_a_constant_twist_moves_the_tip_and_it_stops_without_commands(sim):
    # The arm stops command_timeout (0.1 s) after the last accepted command and drops a command
    # that reaches it later than that: a stream with a gap that long on the test's side, or a
    # command dropped as stale on the arm's (either process starved: a CI run on a loaded machine
    # measured 15.3 mm instead of 20), measures the machine, not the arm.  It is done again.
    # The physics falling behind real time is not a fault: it skips the lost time (its stamps
    # jump ahead) and the arm moves that much less, which the judgement below accounts for (a CI
    # run measured 12.7 mm in one second of stamps); a run that lost more than 0.3 s is done again.
    nominal = 0.01  # fake_hardware.yaml state_rate 100 Hz
    for _ in range(3):
        sim.reset()
        stale = int(fresh_counters(sim)["commands dropped (stale)"])
        start = sim.tip()[:3, 3]
        m, m_stop = sim.mark("/ee_pose"), sim.mark("/sim/arm_stopped")
        first, last = sim.hold_twist([0.02, 0.0, 0.0], seconds=1.0)
        time.sleep(0.4)
        dropped = int(fresh_counters(sim)["commands dropped (stale)"]) - stale
        poses = [(to_seconds(msg.header.stamp), pose_matrix(msg.pose)[:3, 3]) for _, msg in sim.since("/ee_pose", m)]
        xyz, speed, lost, ended = motion_of(poses, nominal)
        # the arm's command timeout ran out before the stream ended: in the physics' steps, no
        # command came for 0.1 s (its executor thread starved while the loop caught up)
        paused = sum(to_seconds(h.stamp) < last for _, h in sim.since("/sim/arm_stopped", m_stop))
        if sim.longest_gap < 0.08 and dropped == 0 and lost < 0.3 and not paused:
            break
    assert sim.longest_gap < 0.08 and dropped == 0 and lost < 0.3 and not paused, \
        (f"3 disturbed runs (the last: a {sim.longest_gap:.3f} s gap in the commands, {dropped} dropped "
         f"as stale, {lost:.3f} s lost by the physics, {paused} stops mid-stream)")
    # the velocity, over the intervals the physics stepped in real time
    assert speed == pytest.approx(0.02, rel=0.05)
    assert abs(xyz[-1][1] - start[1]) < 0.001 and abs(xyz[-1][2] - start[2]) < 0.001  # along x only
    # the arm is still within 0.15 s of the last command (command_timeout 0.1 s)
    assert ended - last < 0.15
    # it moved for the whole stream (1 s: its first command to command_timeout after its last)
    # less the time the physics lost
    moved = np.linalg.norm(xyz[-1] - start)
    assert moved == pytest.approx(0.02 * (last - first + 0.1 - lost), abs=0.0025)


@pytest.mark.parametrize("kind", ["nan", "stale", "future", "frame"])
def test_bad_commands_are_dropped_and_counted(sim, kind):
    sim.reset()
    key = {"nan": "commands dropped (not finite)", "stale": "commands dropped (stale)",
           "future": "commands dropped (stale)", "frame": "commands dropped (frame)"}[kind]
    time.sleep(1.1)
    before = int(sim.counters()[key])
    start = sim.tip()
    for _ in range(30):
        now = time.time()
        if kind == "nan":
            sim.twist([math.nan, 0.02, 0.0])
        elif kind == "stale":
            sim.twist([0.05, 0.0, 0.0], stamp=now - 0.5)
        elif kind == "future":
            sim.twist([0.05, 0.0, 0.0], stamp=now + 0.5)
        else:
            sim.twist([0.05, 0.0, 0.0], frame="fork_tip")
        time.sleep(0.01)
    time.sleep(1.2)
    end = sim.tip()
    assert np.linalg.norm(end[:3, 3] - start[:3, 3]) < 1e-5
    assert rotation_angle(end[:3, :3], start[:3, :3]) < 1e-5
    assert int(sim.counters()[key]) - before >= 25


# ----------------------------------------------------------------------------- F/T
def expected_wrench(tip: np.ndarray, food_msg: FoodGeometry) -> tuple[np.ndarray, np.ndarray]:
    """Gravity of fork + food at their centre of mass, plus the bias, in the sensor frame."""
    food, t_fork_food = food_of(food_msg)
    r = tip[:3, :3]  # the sensor's axes are the fork_tip's
    u = r.T @ GRAVITY
    com_food = t_fork_food[:3, 3] + np.array([0.0, 0.0, SENSOR_OFFSET])
    m_food = food_msg.mass
    mass = FORK_MASS + m_food
    com = (FORK_MASS * FORK_COM + m_food * com_food) / mass
    return mass * u + FORCE_BIAS, np.cross(com, mass * u) + TORQUE_BIAS


def test_the_raw_wrench_at_rest_is_gravity_plus_bias_at_two_orientations(sim):
    sim.reset()
    food_msg = sim.latest("/sim/food_geometry")
    assert food_msg.mass == pytest.approx(1000.0 * food_msg.volume, rel=1e-9)
    tips = []
    for turn in (None, [0.0, 0.6, 0.0]):
        if turn is not None:
            sim.hold_twist([0.0, 0.0, 0.0], turn, seconds=0.8)
            time.sleep(0.3)
        tip = sim.tip()
        msgs = sim.collect("/ft_sensor/raw", 1.0)
        assert len(msgs) > 250  # of 500 (a loaded test process misses some: best effort)
        assert {m.header.frame_id for m in msgs} == {"ft_sensor"}
        f, t = wrench(msgs)
        f_exp, t_exp = expected_wrench(tip, food_msg)
        n = len(msgs)
        for got, want, sigma in ((f.mean(0), f_exp, FORCE_NOISE), (t.mean(0), t_exp, TORQUE_NOISE)):
            assert np.all(np.abs(got - want) < 3 * sigma)             # the bound
            assert np.all(np.abs(got - want) < 5 * sigma / math.sqrt(n))  # and the standard error's
        assert f.std(0) == pytest.approx([FORCE_NOISE] * 3, rel=0.2)
        tips.append(tip)
    assert rotation_angle(tips[0][:3, :3], tips[1][:3, :3]) > 0.4  # two different orientations


def test_pushing_the_food_into_the_lips_gives_a_force_that_grows(sim):
    sim.reset()
    assert all(r.successful for r in sim.set(bite_dwell=10.0))  # no bite during this test
    mouth = pose_matrix(sim.latest("/sim/mouth_state").pose)
    axis, centre = mouth[:3, 2], mouth[:3, 3]  # out of the mouth; its centre on the face plane
    try:
        def force_at(depth: float) -> float:
            goal = centre + axis * depth
            for _ in range(3):  # (under load the probe's twists may come too late and be dropped: move again)
                tip = sim.move_to(goal)
                if np.linalg.norm(tip - goal) < 0.001:
                    break
            reached.append(round(float((tip - centre) @ axis) * 1e3, 2))  # [mm] out of the face plane
            f, _ = wrench(sim.collect("/ft_sensor/raw", 0.3))
            return float(np.linalg.norm(f.mean(0) - free))

        reached = []
        sim.move_to(centre + axis * 0.04)
        free = wrench(sim.collect("/ft_sensor/raw", 0.3))[0].mean(0)
        depth = 0.04
        while force_at(depth) < 0.2:  # [N] the first touch: the vertical carrot meets the upper lip
            depth -= 0.002
            assert depth > -0.02, "no contact"
        forces = [force_at(depth - push) for push in (0.0, 0.002, 0.004, 0.006)]
        assert np.all(np.diff(forces) > 0.3), (forces, reached[-4:])  # about 400 N/m x 2 mm more each time
        assert forces[-1] > 1.5
        assert int(sim.counters()["contact steps (lips)"]) > 0
    finally:
        sim.set(bite_dwell=0.5)
        sim.move_to(centre + axis * 0.05)


# ----------------------------------------------------------------------------- camera
def first_hits(origin: np.ndarray, dirs: np.ndarray, tris: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nearest hit of each ray origin + s dirs[i] on triangles (F, 3, 3) (Moller-Trumbore):
    (hit points (H, 3), indices of the rays that hit (H,))."""
    e1, e2 = tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]
    pvec = np.cross(dirs[:, None, :], e2[None])                      # (R, F, 3)
    det = np.einsum("rfk,fk->rf", pvec, e1)
    ok = np.abs(det) > 1e-12
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    tvec = origin - tris[:, 0]                                         # (F, 3)
    bu = np.einsum("rfk,fk->rf", pvec, tvec) * inv
    qvec = np.cross(tvec, e1)                                          # (F, 3)
    bv = np.einsum("rk,fk->rf", dirs, qvec) * inv
    s = np.einsum("fk,fk->f", e2, qvec)[None] * inv
    valid = ok & (bu >= 0) & (bv >= 0) & (bu + bv <= 1) & (s > 0)
    s = np.where(valid, s, np.inf).min(axis=1)
    hit = np.isfinite(s)
    return origin + dirs[hit] * s[hit, None], np.nonzero(hit)[0]


def test_depth_and_camera_info_put_the_food_where_it_is(sim):
    sim.reset()
    time.sleep(0.3)
    food_msg = sim.latest("/sim/food_geometry")
    m = sim.mark("/camera/depth/image_raw")
    time.sleep(1.0)
    depth_log = sim.since("/camera/depth/image_raw", m)
    assert depth_log
    colors = {to_seconds(msg.header.stamp): msg for _, msg in sim.logs["/camera/color/image_raw"][-40:]}
    # registered colour and depth share their stamps (a loaded test process may still miss a frame)
    matched = [msg for _, msg in depth_log if to_seconds(msg.header.stamp) in colors]
    assert len(matched) >= len(depth_log) // 2
    depth_msg = matched[-1]
    stamp = to_seconds(depth_msg.header.stamp)
    color_msg = colors[stamp]
    info = sim.latest("/camera/camera_info")
    poses = {round(to_seconds(msg.header.stamp), 3): msg for _, msg in sim.logs["/ee_pose"][-200:]}
    tip = pose_matrix(poses[min(poses, key=lambda s: abs(s - stamp))].pose)
    h, w = depth_msg.height, depth_msg.width
    assert (info.width, info.height) == (w, h) and color_msg.encoding == "rgb8" and depth_msg.encoding == "32FC1"
    depth = np.frombuffer(bytes(depth_msg.data), dtype="<f4").reshape(h, w)
    rgb = np.frombuffer(bytes(color_msg.data), dtype=np.uint8).reshape(h, w, 3)
    import cv2
    import yaml

    k = np.array(info.k).reshape(3, 3)
    # the camera pose is a parameter (config/fake_hardware.yaml)
    params = yaml.safe_load(open(CONFIG))["fake_hardware"]["ros__parameters"]
    t_base_cam = pose_to_matrix(np.array(params["camera_position"]), np.array(params["camera_orientation"]))
    # the truth: rays from the camera through every pixel onto the true food mesh
    food, t_fork_food = food_of(food_msg)
    t_base_food = tip @ t_fork_food
    tris = (food.vertices @ t_base_food[:3, :3].T + t_base_food[:3, 3])[food.faces]
    v, u = np.mgrid[0:h, 0:w].reshape(2, -1)
    dirs = np.column_stack([(u - k[0, 2]) / k[0, 0], (v - k[1, 2]) / k[1, 1], np.ones(len(u))])
    centre = t_base_cam[:3, :3].T @ (t_base_food[:3, 3] - t_base_cam[:3, 3])  # the food in the camera frame
    near = np.linalg.norm(np.cross(dirs / np.linalg.norm(dirs, axis=1, keepdims=True), centre), axis=1)
    pick = near < 0.05  # rays within 5 cm of the food's centre
    hits, idx = first_hits(t_base_cam[:3, 3], dirs[pick] @ t_base_cam[:3, :3].T, tris)
    u, v = u[pick][idx], v[pick][idx]
    # the food has its colour where it is seen (the fork's tines may hide a few pixels)
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)[v, u].astype(int)
    orange = (np.abs(hsv[:, 0] - 13) <= 2) & (hsv[:, 1] > 200)
    assert len(u) > 500 and orange.mean() > 0.8
    z = depth[v, u][orange]
    pts_cam = np.column_stack([(u[orange] - k[0, 2]) * z / k[0, 0], (v[orange] - k[1, 2]) * z / k[1, 1], z])
    pts = pts_cam @ t_base_cam[:3, :3].T + t_base_cam[:3, 3]
    assert np.linalg.norm(pts.mean(0) - hits[orange].mean(0)) < 0.005
    assert np.median(np.linalg.norm(pts - hits[orange], axis=1)) < 0.003


# ----------------------------------------------------------------------------- the person
def test_holding_the_food_in_the_mouth_gives_one_bite_of_the_part_inside(sim):
    sim.reset()
    req = SetFood.Request(food_type="strawberry")
    req.pose_on_fork.position.z = -0.009
    req.pose_on_fork.orientation.x, req.pose_on_fork.orientation.w = -math.sqrt(0.5), math.sqrt(0.5)
    res = sim.call(sim.food_client, req)
    assert res.status == SetFood.Response.SUCCESS, res.message
    time.sleep(0.3)
    before = sim.latest("/sim/food_geometry")
    assert before.food_type == "strawberry"
    mouth_msg = sim.latest("/sim/mouth_state")
    mouth = pose_matrix(mouth_msg.pose)
    m_bite = sim.mark("/sim/bite")
    m_food = sim.mark("/sim/food_geometry")
    sim.move_to(mouth[:3, 3] + mouth[:3, 2] * 0.04)
    sim.move_to(mouth[:3, 3] - mouth[:3, 2] * 0.012, speed=0.02)
    tip = sim.tip()
    food, t_fork_food = food_of(before)
    inside = volume_inside(food, invert_transform(mouth) @ tip @ t_fork_food)
    assert inside > 0.2 * food.volume
    time.sleep(2.0)  # dwell 0.5 s, then the bite; then still: no second one
    bites = [msg for _, msg in sim.since("/sim/bite", m_bite)]
    assert len(bites) == 1
    b = bites[0]
    assert b.index == 1 and b.food_type == "strawberry"
    assert b.volume_taken == pytest.approx(inside, rel=0.05)
    after = [msg for _, msg in sim.since("/sim/food_geometry", m_food)][-1]
    assert before.volume - after.volume == pytest.approx(inside, rel=0.05)
    assert after.volume == pytest.approx(b.volume_left, rel=1e-9)
    assert b.volume_initial == pytest.approx(before.volume, rel=1e-9)
    sim.move_to(mouth[:3, 3] + mouth[:3, 2] * 0.05)
    sim.reset()  # the food whole again: the strawberry, the last food set
    whole = sim.latest("/sim/food_geometry")
    assert whole.food_type == "strawberry" and whole.volume == pytest.approx(before.volume, rel=1e-9)


def test_bad_requests_are_refused_with_a_reason(sim):
    res = sim.call(sim.food_client, SetFood.Request(food_type="pizza"))
    assert res.status == SetFood.Response.INVALID_REQUEST and "food_type" in res.message
    req = SetFood.Request(food_type="carrot")
    req.pose_on_fork.position.z = 0.3
    req.pose_on_fork.orientation.w = 1.0
    res = sim.call(sim.food_client, req)
    assert res.status == SetFood.Response.INVALID_REQUEST and "food_position_on_fork" in res.message
    req = SetPerson.Request(width=0.5, height=0.04, depth=0.05)
    req.mouth_pose.orientation.w = 1.0
    res = sim.call(sim.person_client, req)
    assert res.status == SetPerson.Response.INVALID_REQUEST and "mouth_width" in res.message
    results = sim.set(max_linear_speed=-1.0)
    assert not results[0].successful and "max_linear_speed" in results[0].reason
    results = sim.set(physics_rate=2000.0)
    assert not results[0].successful  # read-only
    assert sim.collect("/ft_sensor/raw", 0.2)  # still publishing


def test_set_person_moves_the_mouth(sim):
    req = SetPerson.Request(width=0.05, height=0.04, depth=0.05)
    req.mouth_pose.position.x, req.mouth_pose.position.z = 0.62, 0.48
    q = [0.5, -0.5, -0.5, 0.5]
    o = req.mouth_pose.orientation
    o.x, o.y, o.z, o.w = q
    req.motion_amplitude.y, req.motion_period = 0.02, 2.0
    try:
        res = sim.call(sim.person_client, req)
        assert res.status == SetPerson.Response.SUCCESS, res.message
        # three periods: a host stall across one trough (the hypervisor took 19 % in a fresh clone, and one
        # 2.2 s window ended at -16 mm) still leaves the others
        ys = [m.pose.position.y for m in sim.collect("/sim/mouth_state", 6.2)]
        assert max(ys) == pytest.approx(0.02, abs=0.002) and min(ys) == pytest.approx(-0.02, abs=0.002)
        msg = sim.latest("/sim/mouth_state")
        assert msg.width == pytest.approx(0.05) and msg.pose.position.x == pytest.approx(0.62)
    finally:
        req = SetPerson.Request(width=0.055, height=0.045, depth=0.06)
        req.mouth_pose.position.x, req.mouth_pose.position.z = 0.60, 0.50
        o = req.mouth_pose.orientation
        o.x, o.y, o.z, o.w = q
        assert sim.call(sim.person_client, req).status == SetPerson.Response.SUCCESS


# ----------------------------------------------------------------------------- faults
def _ft_values(msgs):
    f, _ = wrench(msgs)
    return f


@pytest.mark.parametrize("fault", ["ft_stop", "ft_freeze", "ft_spike", "ft_nan", "ft_delay", "camera_drop",
                                   "head_jerk", "mouth_hidden"])
def test_each_fault_produces_its_fault_and_clearing_restores(sim, fault):
    name = f"fault_{fault}"
    on = {"ft_stop": True, "ft_freeze": True, "ft_spike": 20.0, "ft_nan": True, "ft_delay": 0.25,
          "camera_drop": 1.0, "head_jerk": [0.0, 0.03, 0.0], "mouth_hidden": True}[fault]
    off = {"ft_stop": False, "ft_freeze": False, "ft_spike": 0.0, "ft_nan": False, "ft_delay": 0.0,
           "camera_drop": 0.0, "head_jerk": [0.0, 0.0, 0.0], "mouth_hidden": False}[fault]
    topic = {"camera_drop": "/camera/color/image_raw", "head_jerk": "/sim/mouth_state",
             "mouth_hidden": "/sim/mouth_state"}.get(fault, "/ft_sensor/raw")
    normal = sim.collect(topic, 0.5)
    assert normal
    m_before = sim.mark(topic)  # the one-shot spike may be over by the time set() returns
    assert sim.set(**{name: on})[0].successful
    t_on = time.time()  # (the fault is in force from here on: the physics applied it before set() returned)
    try:
        m = m_before if fault == "ft_spike" else sim.mark(topic)
        time.sleep(0.6)
        faulty = sim.since(topic, m)
    finally:
        assert sim.set(**{name: off})[0].successful
    time.sleep(0.4)
    m = sim.mark(topic)
    time.sleep(0.6)
    restored = sim.since(topic, m)
    msgs = [msg for _, msg in faulty]
    base = _ft_values(normal).mean(0) if topic == "/ft_sensor/raw" else None
    if fault in ("ft_stop", "camera_drop"):
        assert len(faulty) <= 2  # at most what was in flight
        assert len(restored) >= (150 if fault == "ft_stop" else 3)  # of 300 and 6 in 0.6 s
    elif fault == "ft_freeze":
        # (readings published before the freeze can still arrive after the mark on a loaded host: a fresh clone
        # saw 0.055 N of change in one; their stamps are before the fault was set, the frozen ones' after it)
        msgs = [msg for msg in msgs if to_seconds(msg.header.stamp) >= t_on]
        f = _ft_values(msgs)
        assert len(msgs) > 120 and np.ptp(f, axis=0).max() == 0.0
        assert len({to_seconds(m.header.stamp) for m in msgs}) == len(msgs)  # stamps go on
        assert np.ptp(_ft_values([m for _, m in restored]), axis=0).max() > 0.0
    elif fault == "ft_spike":
        dz = _ft_values(msgs)[:, 2] - base[2]
        spiked = np.abs(dz + 20.0) < 1.0  # 20 N along sensor -z
        # 0.02 s at 500 Hz is 10 messages; a loaded test process may miss some (best effort)
        assert 1 <= spiked.sum() <= 11
        stamps = np.array([to_seconds(m.header.stamp) for m in msgs])[spiked]
        assert np.ptp(stamps) <= 0.02 + 1e-6  # one spike of the given duration
        assert np.abs(_ft_values([m for _, m in restored])[:, 2] - base[2]).max() < 0.5
    elif fault == "ft_nan":
        assert len(msgs) > 120 and np.all(np.isnan(_ft_values(msgs)))
        assert np.all(np.isfinite(_ft_values([m for _, m in restored])))
    elif fault == "ft_delay":
        lag = np.array([t - to_seconds(m.header.stamp) for t, m in faulty])
        assert np.median(lag) == pytest.approx(0.25, abs=0.05)
        lag = np.array([t - to_seconds(m.header.stamp) for t, m in restored])
        assert np.median(lag) < 0.05
    elif fault == "mouth_hidden":
        assert len(msgs) > 20 and not any(m.detected for m in msgs[3:])
        assert all(m.detected for _, m in restored)
    elif fault == "head_jerk":
        y0 = np.mean([m.pose.position.y for m in normal])
        assert np.mean([m.pose.position.y for m in msgs[5:]]) - y0 == pytest.approx(0.03, abs=1e-6)
        assert np.mean([m.pose.position.y for _, m in restored]) == pytest.approx(y0, abs=1e-6)
