"""fake_hardware under use_sim_time (issue #10): it publishes /clock, stamps everything on it, and
with real_time_factor 0 runs as fast as it can (faster than real time here)."""

from __future__ import annotations

import time

import pytest
import rclpy
from bite_transfer_core.ros.time import to_seconds
from rosproc import process
from test_fake_hardware import Probe, fake_hardware_argv

pytestmark = pytest.mark.ros_graph  # nodes as processes over DDS: a failure runs once more (conftest.py)


def test_use_sim_time_publishes_the_clock_and_runs_faster_than_real_time():
    # 250 Hz physics with every stream at most that fast: a step's work (about 0.5 ms of Python at the
    # default 1 kHz with F/T every other step) is then 4 ms of sim time, so "as fast as it can" is
    # well faster than real time on a slow or loaded host too (at the defaults a fresh clone here ran
    # 0.98x with the other tests' graphs just stopped)
    argv = fake_hardware_argv("-p", "use_sim_time:=true", "-p", "real_time_factor:=0.0", "-p", "camera_rate:=0.0",
                              "-p", "physics_rate:=250.0", "-p", "ft_rate:=250.0", "-p", "clock_rate:=250.0",
                              "-p", "state_rate:=50.0")
    with process(argv) as proc:
        rclpy.init()
        probe = Probe("sim_time_probe")
        try:
            deadline = time.monotonic() + 30.0
            while not probe.logs["/clock"] and time.monotonic() < deadline:
                assert proc.poll() is None, f"fake_hardware exited:\n{proc.stdout.read()}"
                time.sleep(0.05)
            t0, wall0 = to_seconds(probe.latest("/clock").clock), time.monotonic()
            time.sleep(2.0)
            t1, wall1 = to_seconds(probe.latest("/clock").clock), time.monotonic()
            assert (t1 - t0) / (wall1 - wall0) > 1.2  # as fast as possible: faster than real time here
            ft = probe.latest("/ft_sensor/raw")
            assert abs(to_seconds(ft.header.stamp) - t1) < 1.0  # stamps on the sim clock
        finally:
            probe.close()
            rclpy.try_shutdown()
