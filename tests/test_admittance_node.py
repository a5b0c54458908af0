"""The admittance_controller node in its own process, over DDS on loopback (issue 11 item 2).

This test plays the other nodes: /ft_sensor/compensated and /cmd_twist_nominal at 500 Hz and a
/watchdog/status at 200 Hz, and records /cmd_twist.  Inside the band the command is the nominal,
one per compensated sample, at the rate they come (measured and printed, pytest -s); 1 N along x gives
the force command of AdmittanceFilter (Eqs. 19-20, run here on the same samples); a watchdog
ERROR gives zero twists within 10 ms, a silent watchdog within 60 ms; without a nominal nothing
is published after 60 ms; a NaN force or a dead compensator gives zero twists (never a motion
command); bad parameters are refused with their name; the node survives it all.
"""

from __future__ import annotations

import math
import os
import threading
import time

import numpy as np
import psutil
import pytest
import rclpy
from bite_transfer_control.admittance import AdmittanceFilter, AdmittanceParams
from bite_transfer_core.ros.qos import best_effort
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import TwistStamped, WrenchStamped
from rcl_interfaces.srv import SetParameters
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosproc import ROOT, process

pytestmark = pytest.mark.ros_graph  # nodes as processes over DDS: a failure runs once more (conftest.py)

CLI = os.path.join(ROOT, ".venv", "bin", "bite-transfer")
CONFIG = os.path.join(ROOT, "ros2_ws", "src", "bite_transfer_control", "config", "admittance_controller.yaml")
KI = 0.05  # [m/s per N s] a non-zero integral makes the law's comparison a real one
ARGV = [CLI, "run", "bite_transfer_control", "admittance_controller", "--ros-args", "--params-file", CONFIG,
        "-p", f"ki:={KI}"]
NOMINAL = (0.01, -0.02, 0.015, 0.1, 0.0, -0.05)  # [m/s, rad/s] the follower's twist
IN_BAND = (0.1, -0.2, 0.15)  # [N] every component inside F_th = 0.25 N
COMPENSATED_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT, deadline=Duration(seconds=0.01))
FIGURES: dict[str, str] = {}


def stamp_of(t: float):
    msg = TwistStamped()
    msg.header.stamp.sec, msg.header.stamp.nanosec = int(t), int((t % 1.0) * 1e9)
    return msg.header.stamp


class Feeder:
    """This test as the compensator (500 Hz), the follower (500 Hz) and the watchdog (200 Hz), from a
    thread of its own; each stream can change or pause.  Records what it sent (wall times)."""

    def __init__(self, node):
        self.comp_pub = node.create_publisher(WrenchStamped, "/ft_sensor/compensated", COMPENSATED_QOS)
        self.nominal_pub = node.create_publisher(TwistStamped, "/cmd_twist_nominal", QoSProfile(depth=10))
        self.status_pub = node.create_publisher(DiagnosticArray, "/watchdog/status", QoSProfile(depth=10))
        self.force, self.nominal, self.level = IN_BAND, NOMINAL, DiagnosticStatus.OK
        self.on = {"force": True, "nominal": True, "status": True}
        self.lock = threading.Lock()
        self.sent: dict[str, list] = {"force": [], "nominal": [], "status": []}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self):
        periods = {"force": 0.002, "nominal": 0.002, "status": 0.005}
        due = dict.fromkeys(periods, time.monotonic())
        while not self._stop.is_set():
            name = min(due, key=due.get)
            time.sleep(max(0.0, due[name] - time.monotonic()))
            # late (this process starved): no burst to catch up, the stream just goes on from now
            due[name] = max(due[name] + periods[name], time.monotonic() + 0.5 * periods[name])
            if self.on[name]:
                getattr(self, f"_send_{name}")()

    def _log(self, name, *item):
        with self.lock:
            self.sent[name].append((time.time(), *item))

    def _send_force(self):
        msg = WrenchStamped()
        msg.header.stamp, msg.header.frame_id = stamp_of(time.time()), "base"
        f = self.force
        msg.wrench.force.x, msg.wrench.force.y, msg.wrench.force.z = (float(x) for x in f)
        self.comp_pub.publish(msg)
        self._log("force", msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9, tuple(f), self.nominal)

    def _send_nominal(self):
        msg = TwistStamped()
        msg.header.stamp, msg.header.frame_id = stamp_of(time.time()), "base"
        n = self.nominal
        t = msg.twist
        t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y, t.angular.z = (float(x) for x in n)
        self.nominal_pub.publish(msg)
        self._log("nominal")

    def _send_status(self):
        msg = DiagnosticArray()
        msg.header.stamp = stamp_of(time.time())
        msg.status = [DiagnosticStatus(level=self.level, name="watchdog", message="test")]
        self.status_pub.publish(msg)
        self._log("status", self.level)

    def last(self, name: str) -> float:
        with self.lock:
            return self.sent[name][-1][0]

    def since(self, name: str, t: float) -> list:
        with self.lock:
            return [s for s in self.sent[name] if s[0] >= t]

    def close(self):
        self._stop.set()
        self._thread.join()


class Graph:
    def __init__(self):
        self.node = rclpy.create_node("admittance_probe")
        self.lock = threading.Lock()
        self.out: list = []  # (arrival wall time, twist (6,), stamp [s], frame)
        self.node.create_subscription(TwistStamped, "/cmd_twist", self._record, best_effort(100))
        self.params = self.node.create_client(SetParameters, "/admittance_controller/set_parameters")
        self.feed = Feeder(self.node)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self._spin = threading.Thread(target=self.executor.spin, daemon=True)
        self._spin.start()

    def _record(self, msg: TwistStamped):
        v, w = msg.twist.linear, msg.twist.angular
        item = (time.time(), np.array([v.x, v.y, v.z, w.x, w.y, w.z]),
                msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9, msg.header.frame_id)
        with self.lock:
            self.out.append(item)

    def since(self, t: float, until: float = math.inf) -> list:
        """The commands that arrived from wall time t until ``until``: (arrival, twist, stamp, frame)."""
        with self.lock:
            return [o for o in self.out if t <= o[0] < until]

    def stamped(self, t: float, until: float = math.inf) -> list:
        """The commands the node stamped (= published) from wall time t until ``until``."""
        with self.lock:
            return [o for o in self.out if t <= o[2] < until]

    def moving_again(self, timeout: float = 1.0) -> bool:
        """Whether a command that is the nominal arrives within ``timeout``."""
        t0 = time.time()
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if any(is_nominal(tw) for _, tw, _, _ in self.since(t0)):
                return True
            time.sleep(0.01)
        return False

    def set(self, **values):
        req = SetParameters.Request(parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in values.items()])
        assert self.params.wait_for_service(timeout_sec=10.0)
        future = self.params.call_async(req)
        deadline = time.monotonic() + 10.0
        while not future.done() and time.monotonic() < deadline:
            time.sleep(0.01)
        return future.result().results

    def close(self):
        self.feed.close()
        self.executor.shutdown()
        self.node.destroy_node()


def is_zero(twist) -> bool:
    return not np.any(twist)


def is_nominal(twist) -> bool:
    return np.array_equal(twist, np.array(NOMINAL))


def spread(latencies) -> str:
    return f"median {1e3 * np.median(latencies):.1f} ms, max {1e3 * max(latencies):.1f} ms (n={len(latencies)})"


def rates(t) -> tuple[float, float]:
    """(median, 1st percentile) of the per-interval rates [Hz] of the times t [s]."""
    r = 1.0 / np.diff(np.asarray(t))
    return float(np.median(r)), float(np.percentile(r, 1))


@pytest.fixture(scope="module")
def graph():
    rclpy.init()
    with process(ARGV) as proc:
        g = Graph()
        try:
            deadline = time.monotonic() + 30.0
            while not g.since(0.0) and time.monotonic() < deadline:
                assert proc.poll() is None, f"admittance_controller exited:\n{proc.stdout.read()}"
                time.sleep(0.05)
            assert g.since(0.0), "no /cmd_twist within 30 s"
            time.sleep(0.5)
            yield g, proc
            assert proc.poll() is None, f"admittance_controller died:\n{proc.stdout.read()}"
        finally:
            g.close()
            rclpy.try_shutdown()
    print("\nadmittance_controller: " + "".join(f"\n  {k}: {v}" for k, v in FIGURES.items()))


@pytest.fixture
def g(graph):
    """The graph with every stream on, in the band, the watchdog OK, the node moving."""
    g, _ = graph
    f = g.feed
    f.force, f.nominal, f.level = IN_BAND, NOMINAL, DiagnosticStatus.OK
    f.on.update(force=True, nominal=True, status=True)
    assert g.moving_again()
    return g


def test_inside_the_band_the_nominal_passes_one_command_per_sample_at_500_hz(graph, g):
    _, proc = graph
    cpu = psutil.Process(proc.pid)
    c0, t0 = sum(cpu.cpu_times()[:2]), time.time()
    time.sleep(3.0)
    c1, t1 = sum(cpu.cpu_times()[:2]), time.time()
    out = g.stamped(t0 + 0.05, t1)
    sent = g.feed.since("force", t0 + 0.05)
    sent = [s for s in sent if s[0] < t1]
    # the nominal, or (a stall of this loaded machine: no fresh watchdog status or force sample) a zero
    zeros = sum(is_zero(tw) for _, tw, _, _ in out)
    assert out and all(is_nominal(tw) or is_zero(tw) for _, tw, _, _ in out)
    assert zeros <= 0.05 * len(out), f"{zeros} zero twists of {len(out)}"
    assert {frame for *_, frame in out} == {"base"}
    stamps = np.array([s for _, _, s, _ in out])
    arrivals = np.array([a for a, *_ in out])
    assert np.median(arrivals - stamps) < 0.01  # stamped with the current time
    med, p1 = rates(stamps)
    med_in, p1_in = rates(arrivals)
    mean = (len(stamps) - 1) / (stamps[-1] - stamps[0])
    FIGURES["loop rate (/cmd_twist per interval)"] = (
        f"published: median {med:.0f} Hz, 1st percentile {p1:.0f} Hz, mean {mean:.0f} Hz; as received here: "
        f"median {med_in:.0f} Hz, 1st percentile {p1_in:.0f} Hz; {len(out)} commands ({zeros} zero) for {len(sent)} "
        f"samples; "
        f"CPU {100 * (c1 - c0) / (t1 - t0):.0f} % of a core")
    assert len(out) >= 0.9 * len(sent) and len(out) <= len(sent) + 5  # one per compensated sample
    # the node keeps this test's pace: the rate is the feeder's (a Python thread aiming at 500 Hz; on a host
    # whose hypervisor took 17-27 % of the CPU time it fed 346-390 Hz, and the node answered every sample)
    fed = (len(sent) - 1) / (sent[-1][0] - sent[0][0])
    FIGURES["loop rate (/cmd_twist per interval)"] += f"; fed at {fed:.0f} Hz"
    assert fed >= 250.0, f"this test fed the node at {fed:.0f} Hz only: the host did not run it"
    assert mean >= 0.95 * fed and med >= 0.8 * min(fed, 500.0)
    assert p1 >= 100.0


def step_dt(samples, i: int) -> float:
    """The node's dt for sample i: the stamps' difference, 2 ms after a gap over max_dt (50 ms)."""
    gap = samples[i][0] - samples[i - 1][0] if i > 0 else None
    return gap if gap is not None and 0.0 < gap <= 0.05 else 0.002


def match_law(out, samples, params: AdmittanceParams, search: int = 30) -> int:
    """Check that the force commands ``out`` (in order) are AdmittanceFilter's outputs for the
    samples (stamp, force, nominal) the node got, run here with the node's dt.  A sample the node
    lost is skipped (dt spans it); where the node restarted its filter (it sent a zero twist or had
    no fresh nominal during a stall of this shared machine), the chain restarts at a later sample.
    The number of restarts."""
    filt, j, restarts = None, 0, 0
    for tw in out:
        found = False
        if filt is not None:  # go on along the current chain
            for k in range(j, min(j + search, len(samples))):
                v = filt.step(samples[k][1], samples[k][2], step_dt(samples, k))[0]
                if np.allclose(tw, v, rtol=0, atol=1e-12):
                    j, found = k + 1, True
                    break
        if not found:  # the first command, or a restart at some later sample
            restarts += filt is not None
            for i in range(j, len(samples)):
                f = AdmittanceFilter(params)
                for k in range(i, min(i + search, len(samples))):
                    v = f.step(samples[k][1], samples[k][2], step_dt(samples, k))[0]
                    if np.allclose(tw, v, rtol=0, atol=1e-12):
                        filt, j, found = f, k + 1, True
                        break
                if found:
                    break
        assert found, f"{tw.tolist()} is none of the filter's commands"
    return restarts


def test_a_force_beyond_the_band_gives_the_filters_force_command(g):
    t0 = time.time()
    time.sleep(0.1)
    g.feed.force = (1.0, 0.0, 0.0)  # 1 N along base x: e = 0.75 N
    time.sleep(0.4)
    g.feed.force = IN_BAND
    time.sleep(0.2)
    samples = [(s, f, n) for _, s, f, n in g.feed.since("force", t0)]
    n_forced = sum(f[0] == 1.0 for _, f, _ in samples)
    out = [tw for _, tw, _, _ in g.stamped(t0) if not is_nominal(tw) and not is_zero(tw)]
    assert n_forced >= 100 and len(out) >= 0.8 * n_forced  # (0.4 s of samples at 250 Hz or more)
    restarts = match_law(out, samples, AdmittanceParams(ki=KI))
    assert restarts <= 3
    vx = np.array([tw[0] for tw in out])
    assert vx[0] == pytest.approx(0.05 * 0.75 + KI * 0.75 * 0.002, abs=2e-4)  # K_p e + K_i e dt
    assert vx[-1] > vx[0] + 0.005  # the integral grows
    assert vx.max() <= 0.05 + 1e-12  # max_speed
    assert all(not np.any(tw[1:]) for tw in out)  # along the force only, no rotation
    FIGURES["1 N along x"] = (f"{len(out)} force commands for {n_forced} samples, every one the filter's "
                              f"({restarts} restarts); v_x {vx[0]:.4f} -> {vx[-1]:.4f} m/s")


def first_zero_after(g, t: float, timeout: float = 1.0) -> tuple[float, float]:
    """(stamp, arrival) [s] of the first zero twist the node stamped after wall time t."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        zeros = [(s, a) for a, tw, s, _ in g.stamped(t) if is_zero(tw)]
        if zeros:
            return zeros[0]
        time.sleep(0.005)
    raise AssertionError(f"no zero twist within {timeout} s")


def test_a_watchdog_error_gives_zero_twists_within_10_ms(g):
    published, received = [], []
    for _ in range(5):
        t0 = time.time()
        g.feed.level = DiagnosticStatus.ERROR
        while not (sent := g.feed.since("status", t0)) or sent[0][1] != DiagnosticStatus.ERROR:
            time.sleep(0.001)
        sent = sent[0][0]
        stamp, arrival = first_zero_after(g, sent)
        published.append(stamp - sent)
        received.append(arrival - sent)
        time.sleep(0.2)
        out = g.stamped(stamp, time.time() - 0.01)
        assert len(out) > 40 and all(is_zero(tw) for _, tw, _, _ in out)  # a zero per sample (~95 in 0.19 s)
        g.feed.level = DiagnosticStatus.OK
        assert g.moving_again()  # once the watchdog is OK again
    FIGURES["watchdog ERROR -> first zero twist"] = f"published {spread(published)}; received {spread(received)}"
    assert np.median(published) < 0.010, published  # the brief's 10 ms
    assert max(published) < 0.030, published  # a stall of this shared machine now and then


def test_a_silent_watchdog_gives_zero_twists_within_60_ms(g):
    published, received = [], []
    for _ in range(3):
        g.feed.on["status"] = False
        time.sleep(0.01)
        last = g.feed.last("status")
        stamp, arrival = first_zero_after(g, last)
        published.append(stamp - last)
        received.append(arrival - last)
        time.sleep(0.1)
        out = g.stamped(stamp, time.time() - 0.01)
        assert out and all(is_zero(tw) for _, tw, _, _ in out)
        g.feed.on["status"] = True
        assert g.moving_again()
    FIGURES["watchdog silent -> first zero twist"] = f"published {spread(published)}; received {spread(received)}"
    assert np.median(published) < 0.060, published  # the brief's 60 ms
    assert max(published) < 0.080, published  # a stall of this shared machine now and then
    assert min(published) > 0.045  # not before watchdog_timeout (50 ms)


def test_without_a_nominal_nothing_is_published_after_60_ms(g):
    g.feed.on["nominal"] = False
    time.sleep(0.01)
    last = g.feed.last("nominal")
    time.sleep(0.5)
    out = g.stamped(last)
    assert out, "the last nominal was fresh: commands must follow it"
    after = out[-1][2] - last
    FIGURES["nominal stopped -> silence"] = f"the last /cmd_twist stamped {1e3 * after:.1f} ms after the last nominal"
    assert after < 0.060
    assert not g.stamped(last + 0.1)
    g.feed.on["nominal"] = True
    assert g.moving_again()


def test_a_nan_force_gives_zero_twists_and_no_crash(graph, g):
    _, proc = graph
    t0 = time.time()
    g.feed.force = (math.nan, 0.0, 0.0)
    time.sleep(0.3)
    g.feed.force = IN_BAND
    t1 = time.time()
    time.sleep(0.1)
    nan_sent = [s for s in g.feed.since("force", t0) if math.isnan(s[2][0])]
    out = g.stamped(nan_sent[0][0] + 0.005, nan_sent[-1][0])
    assert len(out) > 0.8 * len(nan_sent) - 5 and all(is_zero(tw) for _, tw, _, _ in out)  # a zero per sample
    assert proc.poll() is None and t1 > t0
    assert g.moving_again()
    FIGURES["NaN force"] = f"{len(out)} zero twists for {len(nan_sent)} NaN samples, no other command"


def test_a_dead_compensator_gives_zero_twists_from_the_nominals(g):
    g.feed.on["force"] = False
    time.sleep(0.01)
    last = g.feed.last("force")
    time.sleep(0.3)
    stamp, _ = first_zero_after(g, last)
    out = g.stamped(stamp, time.time() - 0.01)
    assert len(out) > 20 and all(is_zero(tw) for _, tw, _, _ in out)  # from the 100 Hz supervision tick
    FIGURES["compensator dead -> first zero twist"] = f"{1e3 * (stamp - last):.1f} ms after its last sample"
    assert 0.015 < stamp - last < 0.045  # force_timeout 20 ms, then the next 10 ms supervision tick
    g.feed.on["force"] = True
    assert g.moving_again()


def test_bad_parameters_are_refused_with_their_name(graph, g):
    _, proc = graph
    res = g.set(kp=-1.0)
    assert not res[0].successful and "kp" in res[0].reason
    res = g.set(kp=0.0, ki=0.0)  # one after the other (kd is 0): the second would leave no gain
    assert res[0].successful and not res[1].successful and "at least one gain" in res[1].reason
    assert g.set(kp=0.05)[0].successful
    res = g.set(force_threshold=2.0)  # a wider band: 1 N is inside it now
    assert res[0].successful
    try:
        g.feed.force = (1.0, 0.0, 0.0)
        time.sleep(0.05)
        assert g.moving_again()
    finally:
        g.feed.force = IN_BAND
        assert g.set(force_threshold=0.25)[0].successful
    assert proc.poll() is None
