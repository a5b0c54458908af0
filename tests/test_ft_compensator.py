"""The ft_compensator node against the fake_hardware node, separate processes over DDS (issue #11).

/calibrate_ft moves the real (simulated) arm through its poses and recovers the payload (fork +
the food of /sim/food_geometry) and the sensor's bias; the calibration is saved, a restarted
node loads it and its /ft_sensor/compensated at rest is zero; a missing or corrupt file means
"uncalibrated" (status WARN, no compensated stream, the node alive); too few poses are refused
with INVALID; a second goal is rejected while one runs; a cancel stops the arm at once.
"""

from __future__ import annotations

import json
import time
from contextlib import contextmanager

import numpy as np
import pytest
from bite_transfer_core.ros.qos import best_effort
from bite_transfer_core.ros.time import to_seconds
from bite_transfer_core.transforms import rotation_angle
from bite_transfer_msgs.action import CalibrateFT
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import TwistStamped, WrenchStamped
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.action import ActionClient
from rclpy.qos import qos_profile_sensor_data
from rosproc import process
from test_fake_hardware import (
    CLI,
    FORCE_BIAS,
    FORK_COM,
    FORK_MASS,
    LATCHED,
    SENSOR_OFFSET,
    TORQUE_BIAS,
    Probe,
    fake_hardware_argv,
    food_of,
    pose_matrix,
    running,
)

pytestmark = pytest.mark.ros_graph  # nodes as processes over DDS: a failure runs once more (conftest.py)

STATUS = "/ft_compensator/status"
COMPENSATED = "/ft_sensor/compensated"


def compensator_argv(calibration_file, *ros_args: str) -> list[str]:
    return [CLI, "run", "bite_transfer_control", "ft_compensator", "--ros-args",
            "-p", f"calibration_file:={calibration_file}", *ros_args]


class CompensatorProbe(Probe):
    """The fake hardware's Probe, plus the compensator's outputs, /cmd_twist and the action client."""

    def __init__(self):
        super().__init__("ft_compensator_probe")
        for topic, typ, qos in ((COMPENSATED, WrenchStamped, qos_profile_sensor_data),
                                (STATUS, DiagnosticArray, LATCHED),
                                ("/cmd_twist", TwistStamped, best_effort(50))):
            self.logs[topic] = []
            self.node.create_subscription(typ, topic, self._recorder(topic), qos)
        self.action = ActionClient(self.node, CalibrateFT, "/calibrate_ft")

    def status_after(self, mark: int, timeout: float = 20.0) -> DiagnosticStatus:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            new = self.since(STATUS, mark)
            if new:
                return new[-1][1].status[0]
            time.sleep(0.02)
        raise AssertionError(f"no {STATUS} within {timeout} s")

    def wait(self, future, timeout: float):
        deadline = time.monotonic() + timeout
        while not future.done() and time.monotonic() < deadline:
            time.sleep(0.01)
        assert future.done(), f"no answer from /calibrate_ft within {timeout} s"
        return future.result()

    def send(self, num_poses: int = 0, feedback=None):
        assert self.action.wait_for_server(timeout_sec=20.0), "/calibrate_ft not available"
        return self.wait(self.action.send_goal_async(CalibrateFT.Goal(num_poses=num_poses),
                                                     feedback_callback=feedback), 10.0)


def values(status: DiagnosticStatus) -> dict:
    return {kv.key: kv.value for kv in status.values}


def forces(msgs) -> np.ndarray:
    return np.array([(m.wrench.force.x, m.wrench.force.y, m.wrench.force.z) for m in msgs])


@pytest.fixture(scope="module")
def sim():
    with running(fake_hardware_argv("-p", "camera_rate:=0.0"), CompensatorProbe, "/ft_sensor/raw", "/ee_pose") as probe:
        yield probe


@contextmanager
def compensator(sim, path, *ros_args):
    """A running compensator: (its process, its first status)."""
    m = sim.mark(STATUS)
    with process(compensator_argv(path, *ros_args)) as proc:
        yield proc, sim.status_after(m)


def test_calibration_recovers_the_payload_and_a_restart_loads_it(sim, tmp_path):
    sim.reset()
    path = tmp_path / "cal.json"
    food = sim.latest("/sim/food_geometry")
    _, t_fork_food = food_of(food)
    mass = FORK_MASS + food.mass
    com = (FORK_MASS * FORK_COM + food.mass * (t_fork_food[:3, 3] + [0.0, 0.0, SENSOR_OFFSET])) / mass
    with compensator(sim, path) as (proc, status):
        # a missing file: uncalibrated, and no compensated stream
        assert status.level == DiagnosticStatus.WARN and status.message.startswith("uncalibrated: ")
        assert "no calibration file" in status.message
        m = sim.mark(COMPENSATED)
        time.sleep(0.5)
        assert sim.since(COMPENSATED, m) == []
        # too few poses: INVALID before anything moves
        tip = sim.tip()
        res = sim.wait(sim.send(3).get_result_async(), 10.0).result
        assert res.status == CalibrateFT.Result.INVALID and "num_poses: 3 is too few" in res.message
        assert rotation_angle(sim.tip()[:3, :3], tip[:3, :3]) < 1e-6
        # the calibration, with a second goal rejected while it runs
        feedback = []
        t0 = time.monotonic()
        goal = sim.send(0, feedback=lambda msg: feedback.append(msg.feedback))
        assert goal.accepted
        time.sleep(0.5)
        assert not sim.send(0).accepted
        res = sim.wait(goal.get_result_async(), 60.0).result
        took = time.monotonic() - t0
        assert res.status == CalibrateFT.Result.SUCCEEDED, res.message
        got_com = np.array([res.center_of_mass.x, res.center_of_mass.y, res.center_of_mass.z])
        f_bias = np.array([res.force_bias.x, res.force_bias.y, res.force_bias.z])
        t_bias = np.array([res.torque_bias.x, res.torque_bias.y, res.torque_bias.z])
        print(f"\ncalibration in {took:.1f} s: mass {res.mass * 1000:.2f} g (truth {mass * 1000:.2f} g), com "
              f"{np.round(got_com * 1000, 2).tolist()} mm (truth {np.round(com * 1000, 2).tolist()}), force bias "
              f"{np.round(f_bias, 4).tolist()} N, torque bias {np.round(t_bias, 5).tolist()} N m, residual "
              f"{res.residual:.4f} N; {res.message}")
        assert res.mass == pytest.approx(mass, rel=0.05)
        assert np.all(np.abs(f_bias - FORCE_BIAS) < 0.02)
        assert np.all(np.abs(t_bias - TORQUE_BIAS) < 0.001)
        assert np.linalg.norm(got_com - com) < 0.005
        assert 0.0 < res.residual < 0.01
        assert [f.pose_index for f in feedback][-1] == 8 and {f.num_poses for f in feedback} == {8}
        assert rotation_angle(sim.tip()[:3, :3], tip[:3, :3]) < 0.02  # back where it started
        # the file, and the node switched to the new calibration
        saved = json.loads(path.read_text())
        assert saved["mass"] == pytest.approx(res.mass, rel=1e-12) and saved["n_poses"] == 8
        m = sim.mark(STATUS)
        status = sim.status_after(m, 2.0)
        assert status.level == DiagnosticStatus.OK and status.message == "calibrated"
        assert float(values(status)["mass"]) == pytest.approx(res.mass, rel=1e-5)
        time.sleep(0.3)
        comp = sim.collect(COMPENSATED, 1.0)
        assert len(comp) > 100 and {c.header.frame_id for c in comp} == {"base"}
        assert np.all(np.abs(forces(comp).mean(0)) < 0.05)
    # a restarted compensator loads the file
    with compensator(sim, path) as (proc, status):
        assert status.level == DiagnosticStatus.OK and status.message == "calibrated", status.message
        assert float(values(status)["mass"]) == pytest.approx(res.mass, rel=1e-5)
        assert values(status)["file"] == str(path)
        time.sleep(0.5)
        m_raw, m_comp, m_status = sim.mark("/ft_sensor/raw"), sim.mark(COMPENSATED), sim.mark(STATUS)
        time.sleep(3.2)
        raw, comp = sim.since("/ft_sensor/raw", m_raw), [msg for _, msg in sim.since(COMPENSATED, m_comp)]
        mean = forces(comp).mean(0)
        # the node's own counters between its first and last status here, by their stamps (this
        # probe may drop messages on a busy machine, and get two statuses close together)
        statuses = [msg for _, msg in sim.since(STATUS, m_status)]
        first, last = min(statuses, key=lambda m: to_seconds(m.header.stamp)), \
            max(statuses, key=lambda m: to_seconds(m.header.stamp))
        span = to_seconds(last.header.stamp) - to_seconds(first.header.stamp)
        d = {k: int(values(last.status[0])[k]) - int(values(first.status[0])[k])
             for k in ("raw", "compensated", "skipped_no_pose")}
        print(f"restarted: compensated mean at rest {np.round(mean, 4).tolist()} N over {len(comp)} samples "
              f"received ({len(raw)} raw received); the node's counters over {span:.2f} s: {d}")
        assert len(comp) > 100 and np.all(np.abs(mean) < 0.05)
        assert span >= 1.0, f"{len(statuses)} statuses in 3.2 s"
        assert d["raw"] >= 250 * span and d["compensated"] == d["raw"] - d["skipped_no_pose"]
        assert d["skipped_no_pose"] <= 0.05 * d["raw"]  # one compensated wrench per raw sample
        stamps = {to_seconds(msg.header.stamp) for _, msg in raw}
        assert sum(to_seconds(c.header.stamp) in stamps for c in comp) >= 0.5 * len(comp)  # stamped as the raw


def test_a_corrupt_file_means_uncalibrated_and_no_stream(sim, tmp_path):
    path = tmp_path / "cal.json"
    path.write_text('{"format": "bite_transfer/ft_calibration", "version": 1, "mass": ')
    with compensator(sim, path) as (proc, status):
        assert status.level == DiagnosticStatus.WARN and status.message.startswith("uncalibrated: ")
        assert "not valid JSON" in status.message
        m = sim.mark(COMPENSATED)
        time.sleep(1.2)
        assert sim.since(COMPENSATED, m) == []
        assert proc.poll() is None
        m = sim.mark(STATUS)
        assert sim.status_after(m, 2.0).level == DiagnosticStatus.WARN  # and it goes on reporting it
        # bad parameters are refused with the reason, a good one taken
        client = sim.node.create_client(SetParameters, "/ft_compensator/set_parameters")
        for name, value, words in (("tilt", 0.0, "tilt"), ("pose_lookup_tolerance", 1.0, "pose_history"),
                                   ("num_poses", 5, "num_poses"), ("num_poses", 10, None)):
            pv = ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=value) if isinstance(value, int) \
                else ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value)
            res = sim.call(client, SetParameters.Request(parameters=[Parameter(name=name, value=pv)])).results[0]
            assert res.successful if words is None else (not res.successful and words in res.reason), res.reason
        assert proc.poll() is None


def test_a_cancelled_calibration_stops_the_arm_at_once(sim, tmp_path):
    sim.reset()
    try:
        with compensator(sim, tmp_path / "cal.json") as (proc, _):
            tip = sim.tip()
            goal = sim.send(0)
            assert goal.accepted
            deadline = time.monotonic() + 15.0
            while rotation_angle(sim.tip()[:3, :3], tip[:3, :3]) < 0.05:  # moving toward the second pose
                assert time.monotonic() < deadline, "the arm did not move"
                time.sleep(0.02)
            m_pose = sim.mark("/ee_pose")
            time.sleep(0.3)
            m_twist = sim.mark("/cmd_twist")
            t_cancel = time.time()
            sim.wait(goal.cancel_goal_async(), 5.0)
            res = sim.wait(goal.get_result_async(), 5.0).result
            assert res.status == CalibrateFT.Result.CANCELED, res.message
            time.sleep(0.8)
            twists = sim.since("/cmd_twist", m_twist)
            zero = [t for t, msg in twists if not any((msg.twist.linear.x, msg.twist.linear.y, msg.twist.linear.z,
                                                       msg.twist.angular.x, msg.twist.angular.y, msg.twist.angular.z))]
            assert zero and zero[0] - t_cancel < 0.1
            poses = [(to_seconds(msg.header.stamp), pose_matrix(msg.pose)) for _, msg in sim.since("/ee_pose", m_pose)]
            before = [p for s, p in poses if s < t_cancel]
            assert before and rotation_angle(before[0][:3, :3], before[-1][:3, :3]) > 1e-3  # it was turning
            still = [p for s, p in poses if s > t_cancel + 0.2]
            assert len(still) > 10
            turned = rotation_angle(still[0][:3, :3], still[-1][:3, :3])
            print(f"\ncancel: first zero twist {1000 * (zero[0] - t_cancel):.1f} ms after the request; "
                  f"{turned:.2e} rad turned from 0.2 s on")
            assert turned < 1e-4
            assert proc.poll() is None
    finally:
        sim.reset()
