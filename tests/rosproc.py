"""Helpers for multi-process ROS tests: start processes, always clean them up."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from contextlib import contextmanager

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _normal_policy(argv: list[str]) -> list[str]:
    """``argv`` under the normal policy, whatever this test process runs under: the control
    graph's tests run the harness under SCHED_FIFO, and a planner started from there must not
    inherit it (its seconds of planning would take a core from the real-time graph).  Through
    ``chrt`` rather than a preexec_fn, which makes subprocess fork the whole (big, real-time)
    test process instead of using vfork."""
    if os.sched_getscheduler(0) == os.SCHED_OTHER or argv[:2] == ["chrt", "-f"]:
        return list(argv)
    return ["chrt", "--other", "0", *argv]


def realtime(argv: list[str], priority: int) -> list[str]:
    """``argv`` under SCHED_FIFO ``priority`` (``chrt -f``) where this process may set it (root or
    CAP_SYS_NICE), as the control graph's nodes run (bite_transfer_control ros/control_graph.py);
    unchanged otherwise.  Under the normal policy, a node next to a busy test process on two cores
    saw its 500 Hz input stall for 50 ms now and then."""
    policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))  # a probe: this process, then back
    except (PermissionError, OSError):
        return list(argv)
    os.sched_setscheduler(0, policy, param)
    return ["chrt", "-f", str(priority), *argv]


@contextmanager
def process(argv: list[str], env: dict | None = None, startup: float = 0.0):
    """Run ``argv`` in its own process group; on exit, SIGINT, then SIGKILL the group.

    Yields the Popen (stdout and stderr merged, text mode). The process is cleaned up
    even when the body raises (a failing assertion).
    """
    full_env = dict(os.environ)
    full_env.update(env or {})
    full_env["PYTHONUNBUFFERED"] = "1"
    proc = subprocess.Popen(_normal_policy(argv), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env=full_env, start_new_session=True)
    try:
        if startup:
            time.sleep(startup)
        yield proc
    finally:
        stop(proc)


def stop(proc: subprocess.Popen, timeout: float = 5.0) -> str:
    """Stop ``proc`` and its group; return what it printed."""
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, signal.SIGINT)
            proc.wait(timeout=timeout)
        except (subprocess.TimeoutExpired, ProcessLookupError):
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            proc.wait(timeout=timeout)
    out = proc.stdout.read() if proc.stdout else ""
    if proc.stdout:
        proc.stdout.close()
    return out


@contextmanager
def ros_node(name: str):
    """rclpy initialised with one node for the test process; shut down however the body ends."""
    import rclpy

    rclpy.init()
    node = rclpy.create_node(name)
    try:
        yield node
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def python_script(path: str, *args: str) -> list[str]:
    return [sys.executable, path, *args]


# What a bite's message says when the host, not the code under test, stopped it: a real-time stream
# (the F/T sensor, the watchdog's status, the compensated force, the mouth) went silent past its limit
# because the machine did not run the graph for that long (a shared 2-core CI host; a VM's steal).
# ("no mouth for": /mouth_state silent, which the tracker's per-frame message rules out but for a stall;
# a face the tracker does not find is "the mouth is not detected", and is not a stall.)
HOST_STALLS = ("FT_STALE", "no watchdog status for", "no compensated force for", "MOUTH_STALE", "no mouth for",
               "SENSOR_TIMEOUT")  # (the perception's: no camera frame, or no /ee_pose near a frame's stamp)


def host_stall(message: str) -> bool:
    """Whether a bite's ``message`` names a stream's silence (HOST_STALLS): a test that judges
    something else may run it once more, saying so."""
    return any(s in message for s in HOST_STALLS)
