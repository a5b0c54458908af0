"""The watchdog node in its own process next to fake_hardware, over DDS on loopback (issue 11 item 4).

With fake_hardware running (no camera) the status is OK at 200 Hz; each F/T fault the fake
hardware injects (stream stopped, frozen, NaN), the e-stop service, a compensated force over the
hard limit, a transfer without a mouth and a NaN command make it ERROR with the matching code
within 100 ms; a reset is refused while the cause is there and succeeds once it is gone; the node
survives all of it.  The compensated wrench is published by this test (the compensator is not
needed).  The measured rate and latencies are printed (pytest -s).
"""

from __future__ import annotations

import math
import os
import threading
import time

import numpy as np
import pytest
import rclpy
from bite_transfer_control.ros.control_graph import PRIORITY
from bite_transfer_core.ros.qos import best_effort
from bite_transfer_core.ros.time import to_seconds
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.srv import SetParameters
from rclpy.duration import Duration
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosproc import process, realtime
from std_msgs.msg import Bool
from std_srvs.srv import Trigger
from test_fake_hardware import CLI, Probe, fake_hardware_argv

pytestmark = pytest.mark.ros_graph  # nodes as processes over DDS: a failure runs once more (conftest.py)

CONFIG = os.path.join(os.path.dirname(CLI), "..", "..", "ros2_ws", "src", "bite_transfer_control", "config",
                      "watchdog.yaml")
WATCHDOG_ARGV = [CLI, "run", "bite_transfer_control", "watchdog", "--ros-args", "--params-file", CONFIG]
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
COMPENSATED_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT, deadline=Duration(seconds=0.01))
OK, ERROR = DiagnosticStatus.OK, DiagnosticStatus.ERROR
LATENCY_LIMIT = 0.1  # [s] issue 11: each fault stops the arm within 100 ms
LATENCIES: dict[str, float] = {}
FIGURES: dict[str, str] = {}


class WatchdogProbe(Probe):
    """The fake hardware's Probe plus the watchdog's status, services, and the streams a test feeds it."""

    def __init__(self):
        super().__init__("watchdog_probe")
        n = self.node
        self.logs["/watchdog/status"] = []
        n.create_subscription(DiagnosticArray, "/watchdog/status", self._recorder("/watchdog/status"),
                              best_effort(50))
        self.estop_client = n.create_client(Trigger, "/watchdog/estop")
        self.wd_reset_client = n.create_client(Trigger, "/watchdog/reset")
        self.wd_params = n.create_client(SetParameters, "/watchdog/set_parameters")
        self.compensated_pub = n.create_publisher(WrenchStamped, "/ft_sensor/compensated", COMPENSATED_QOS)
        self.transfer_pub = n.create_publisher(Bool, "/transfer_active", LATCHED)

    def status(self, after: int, pred, timeout: float = 2.0):
        """(stamp [s]: when the watchdog published it, DiagnosticStatus) of the first /watchdog/status
        after mark ``after`` for which pred(status) holds."""
        deadline = time.monotonic() + timeout
        i = after
        while time.monotonic() < deadline:
            for _, msg in self.since("/watchdog/status", i):
                i += 1
                if pred(msg.status[0]):
                    return to_seconds(msg.header.stamp), msg.status[0]
            time.sleep(0.005)
        last = self.latest("/watchdog/status").status[0]
        raise AssertionError(f"no such /watchdog/status within {timeout} s; the last: level {last.level} "
                             f"{last.message!r}")

    def watchdog_reset(self) -> Trigger.Response:
        return self.call(self.wd_reset_client, Trigger.Request())

    def reset_once_clear(self, timeout: float = 1.0) -> Trigger.Response:
        """Reset until it succeeds (a stall of this shared machine may make a healthy stream look stale
        for a moment, which is a cause too) or ``timeout`` passes; the last answer."""
        deadline = time.monotonic() + timeout
        while not (res := self.watchdog_reset()).success and time.monotonic() < deadline:
            time.sleep(0.05)
        return res

    def set_watchdog(self, **values) -> list:
        req = SetParameters.Request(parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in values.items()])
        return self.call(self.wd_params, req).results


def faults(status) -> set[str]:
    kv = {k.key: k.value for k in status.values}
    return set(filter(None, kv["faults"].split(",")))


def is_error_with(code: str):
    return lambda s: s.level == ERROR and code in faults(s)


class Compensated:
    """A /ft_sensor/compensated stream at 500 Hz (frame base) from a thread of its own; ``force`` may change."""

    def __init__(self, pub, force=(0.0, 0.0, 0.0), rate: float = 500.0):
        self.pub, self.force, self.period = pub, force, 1.0 / rate
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self):
        next_t = time.monotonic()
        while not self._stop.is_set():
            msg = WrenchStamped()
            t = time.time()
            msg.header.stamp.sec, msg.header.stamp.nanosec = int(t), int((t % 1.0) * 1e9)
            msg.header.frame_id = "base"
            msg.wrench.force.x, msg.wrench.force.y, msg.wrench.force.z = (float(x) for x in self.force)
            self.pub.publish(msg)
            next_t += self.period
            time.sleep(max(0.0, next_t - time.monotonic()))

    def stop(self):
        self._stop.set()
        self._thread.join()


@pytest.fixture(scope="module")
def graph():
    rclpy.init()
    # under SCHED_FIFO as in the control graph (its PRIORITY): under the normal policy, next to this
    # test's own 500 Hz streams, the F/T stream stalled 54 ms once in a full run and the status went FT_STALE
    with process(realtime(fake_hardware_argv("-p", "camera_rate:=0.0"), PRIORITY["fake_hardware"])) as hw, \
            process(realtime(WATCHDOG_ARGV, PRIORITY["watchdog"])) as wd:
        probe = WatchdogProbe()
        try:
            probe.status(0, lambda s: s.level == OK, timeout=40.0)
            yield probe, hw, wd
            for name, proc in (("fake_hardware", hw), ("watchdog", wd)):
                assert proc.poll() is None, f"{name} died:\n{proc.stdout.read()}"
        finally:
            probe.close()
            rclpy.try_shutdown()
    print("\nwatchdog: " + "".join(f"\n  {k}: {v}" for k, v in FIGURES.items()))
    if LATENCIES:
        print("  fault -> the first ERROR status published [ms]: "
              + ", ".join(f"{k} {1e3 * v:.1f}" for k, v in LATENCIES.items()))


@pytest.fixture
def wd(graph):
    """The probe, with the watchdog OK before and after the test."""
    probe, _, _ = graph
    res = probe.reset_once_clear()
    assert res.success, res.message
    probe.status(probe.mark("/watchdog/status"), lambda s: s.level == OK)
    yield probe
    probe.transfer_pub.publish(Bool(data=False))
    res = probe.reset_once_clear(3.0)
    assert res.success, res.message


def stale_free_window(wd, seconds: float = 2.0) -> list:
    """The statuses of a ``seconds`` window; a window with an FT_STALE is measured once more (counted in
    FIGURES): on this shared 2-core VM the whole machine now and then stalls for about 50 ms, past the
    50 ms F/T limit, which is the watchdog doing its job on a stream that really paused."""
    for attempt in range(2):
        if attempt:
            res = wd.reset_once_clear()
            assert res.success, res.message
            wd.status(wd.mark("/watchdog/status"), lambda s: s.level == OK)
        m = wd.mark("/watchdog/status")
        time.sleep(seconds)
        log = wd.since("/watchdog/status", m)
        stale = [msg for _, msg in log if msg.status and msg.status[0].message.startswith("FT_STALE")]
        if not stale:
            return log
        FIGURES["windows measured again after an FT_STALE"] = f"{attempt + 1} ({stale[0].status[0].message})"
    return log


def test_status_is_ok_at_200_hz_in_the_spec_format(wd):
    log = stale_free_window(wd)
    t = np.array([to_seconds(msg.header.stamp) for _, msg in log])  # when the watchdog published
    rate = 1.0 / np.diff(t)
    mean = (len(t) - 1) / (t[-1] - t[0])
    arrivals = np.array([a for a, _ in log])
    seen = 1.0 / np.diff(arrivals)
    FIGURES["/watchdog/status rate"] = (
        f"published: mean {mean:.1f} Hz, per interval median {np.median(rate):.1f} Hz, 1st percentile "
        f"{np.percentile(rate, 1):.1f} Hz; as received here: median {np.median(seen):.1f} Hz, 1st percentile "
        f"{np.percentile(seen, 1):.1f} Hz")
    assert mean >= 150.0 and np.median(rate) >= 150.0  # 200 Hz nominal; the issue asks >= 100 Hz
    statuses = [msg.status for _, msg in log]
    assert all(len(s) == 1 and s[0].name == "watchdog" for s in statuses)
    levels = [s[0].level for s in statuses]
    assert all(level == OK for level in levels), [s[0].message for s in statuses if s[0].level != OK][:1]
    kv = {k.key: k.value for k in statuses[-1][0].values}
    assert kv["faults"] == "" and float(kv["ft_age"]) < 0.02 and kv["force_source"] == "raw-tare"
    assert float(kv["force"]) < 0.2  # the raw reading at rest is its tare, give or take the noise


def onset(log, fault: str) -> float:
    """When the fault began in /ft_sensor/raw (the stamp, the fake hardware's wall clock): the last
    message before the stop, the first repeat of the frozen values, the first NaN."""
    values = [(to_seconds(m.header.stamp), (m.wrench.force.x, m.wrench.force.y, m.wrench.force.z)) for _, m in log]
    if fault == "fault_ft_stop":
        return values[-1][0]  # read while the stream is still stopped
    if fault == "fault_ft_freeze":
        return next(b[0] for a, b in zip(values, values[1:]) if a[1] == b[1])
    return next(t for t, f in values if math.isnan(f[0]))


@pytest.mark.parametrize("fault, code", [("fault_ft_stop", "FT_STALE"), ("fault_ft_freeze", "FT_FROZEN"),
                                         ("fault_ft_nan", "FT_INVALID")])
def test_each_ft_fault_is_an_error_within_100_ms_and_reset_waits_for_its_end(wd, fault, code):
    m = wd.mark("/watchdog/status")
    m_raw = max(0, wd.mark("/ft_sensor/raw") - 5)  # a few before: a stop may leave none after the mark
    assert wd.set(**{fault: True})[0].successful
    acknowledged = time.time()
    try:
        t, st = wd.status(m, is_error_with(code))
        time.sleep(0.05)  # this process may see the watchdog's ERROR before the raw message that caused it
        began = onset(wd.since("/ft_sensor/raw", m_raw), fault)
        LATENCIES[fault] = t - acknowledged
        LATENCIES[fault + " (from its onset)"] = t - began
        assert t - acknowledged < LATENCY_LIMIT, f"{fault}: {1e3 * (t - acknowledged):.1f} ms"
        assert code in faults(st) and faults(st) <= {code, "FT_STALE"}, st.message  # (a stall: also stale)
        time.sleep(0.1)
        res = wd.watchdog_reset()
        assert not res.success and code in res.message
    finally:
        assert wd.set(**{fault: False})[0].successful
    time.sleep(0.2)  # the stream is healthy again: the fault stays latched
    st = wd.latest("/watchdog/status").status[0]
    assert st.level == ERROR and code in faults(st) and "latched" in st.message
    res = wd.reset_once_clear()
    assert res.success, res.message
    wd.status(wd.mark("/watchdog/status"), lambda s: s.level == OK)


def test_the_estop_service_latches_until_reset(wd):
    m = wd.mark("/watchdog/status")
    called = time.time()
    res = wd.call(wd.estop_client, Trigger.Request())
    assert res.success
    t, st = wd.status(m, is_error_with("ESTOP"))
    LATENCIES["estop"] = t - called
    assert t - called < LATENCY_LIMIT
    time.sleep(0.2)
    assert wd.latest("/watchdog/status").status[0].level == ERROR  # latched
    res = wd.reset_once_clear()
    assert res.success, res.message  # the e-stop is its only cause


def test_a_compensated_force_over_the_hard_limit_is_an_overload(wd):
    stream = Compensated(wd.compensated_pub, (0.3, 0.0, 0.4))
    try:
        m = wd.mark("/watchdog/status")
        _, st = wd.status(m, lambda s: {k.key: k.value for k in s.values}.get("force_source") == "compensated")
        assert st.level == OK and float({k.key: k.value for k in st.values}["force"]) == pytest.approx(0.5, abs=1e-3)
        m = wd.mark("/watchdog/status")
        changed = time.time()
        stream.force = (3.0, 0.0, -4.0)  # 5 N at the fork tips
        t, st = wd.status(m, is_error_with("FT_OVERLOAD"))
        LATENCIES["compensated 5 N"] = t - changed
        assert t - changed < LATENCY_LIMIT and "FT_OVERLOAD" in faults(st)
        assert "force 5.00 N (limit 3)" in st.message
        res = wd.watchdog_reset()
        assert not res.success and "FT_OVERLOAD" in res.message  # still pushing
        stream.force = (0.1, 0.0, 0.0)
        time.sleep(0.1)
        res = wd.reset_once_clear()
        assert res.success, res.message
    finally:
        stream.stop()
    time.sleep(0.1)  # no compensated wrench: back to the raw reading against its tare, still OK
    st = wd.latest("/watchdog/status").status[0]
    assert st.level == OK and {k.key: k.value for k in st.values}["force_source"] == "raw-tare"


def test_a_transfer_without_a_mouth_is_mouth_stale(wd):
    m = wd.mark("/watchdog/status")
    started = time.time()
    wd.transfer_pub.publish(Bool(data=True))
    t, st = wd.status(m, is_error_with("MOUTH_STALE"))
    LATENCIES["transfer without mouth"] = t - started
    assert t - started < LATENCY_LIMIT and "no /mouth_state" in st.message
    res = wd.watchdog_reset()
    assert not res.success and "MOUTH_STALE" in res.message
    wd.transfer_pub.publish(Bool(data=False))
    time.sleep(0.1)
    res = wd.reset_once_clear()
    assert res.success, res.message


def test_a_nan_or_too_fast_command_is_an_error(wd):
    m = wd.mark("/watchdog/status")
    sent = time.time()
    wd.twist([math.nan, 0.0, 0.0])  # the fake hardware drops it; the watchdog must see it
    t, st = wd.status(m, is_error_with("CMD_INVALID"))
    LATENCIES["NaN command"] = t - sent
    assert t - sent < LATENCY_LIMIT
    res = wd.watchdog_reset()
    assert not res.success and "CMD_INVALID" in res.message  # the command is current for cmd_timeout (0.5 s)
    time.sleep(0.6)
    assert wd.reset_once_clear().success
    m = wd.mark("/watchdog/status")
    wd.twist([0.3, 0.0, 0.0], stamp=time.time() - 1.0)  # stale for the arm (dropped), too fast for the watchdog
    _, st = wd.status(m, is_error_with("CMD_OVERSPEED"))
    assert "0.300 m/s" in st.message


def test_bad_parameters_are_refused_with_their_name_and_limits_change_at_run_time(wd):
    res = wd.set_watchdog(max_force=-1.0)
    assert not res[0].successful and "max_force" in res[0].reason
    res = wd.set_watchdog(rate=50.0)
    assert not res[0].successful  # read-only
    stream = Compensated(wd.compensated_pub, (1.0, 0.0, 0.0))
    try:
        assert wd.set_watchdog(max_force=0.8)[0].successful
        _, st = wd.status(wd.mark("/watchdog/status"), is_error_with("FT_OVERLOAD"))
        assert "limit 0.8" in st.message
    finally:
        stream.stop()
        assert wd.set_watchdog(max_force=3.0)[0].successful
    time.sleep(0.1)


def test_both_nodes_are_alive_and_ok_after_everything(graph):
    probe, hw, wd_proc = graph
    assert hw.poll() is None and wd_proc.poll() is None
    res = probe.reset_once_clear()
    assert res.success, res.message
    st = probe.status(probe.mark("/watchdog/status"), lambda s: s.level == OK)[1]
    assert faults(st) == set()
