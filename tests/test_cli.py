"""The `bite-transfer` console command: nodes, run (like `ros2 run`), bad input."""

from __future__ import annotations

import os
import subprocess
import time

import rclpy
from bite_transfer_msgs.msg import MouthState
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosproc import ROOT, process

CLI = os.path.join(ROOT, ".venv", "bin", "bite-transfer")


def run_cli(*args, timeout=60):
    return subprocess.run([CLI, *args], capture_output=True, text=True, timeout=timeout)


def test_cli_is_installed_in_the_venv():
    assert os.access(CLI, os.X_OK)


def test_nodes_lists_workspace_nodes():
    out = run_cli("nodes")
    assert out.returncode == 0, out.stderr
    assert "bite_transfer_perception static_mouth" in out.stdout.splitlines()
    for pkg in ("bite_transfer_planner", "bite_transfer_control"):
        assert pkg in out.stdout


def test_run_unknown_package_or_node_lists_known_ones():
    out = run_cli("run", "no_such_package", "x")
    assert out.returncode == 2
    assert "unknown package 'no_such_package'" in out.stderr
    assert "bite_transfer_perception static_mouth" in out.stderr
    out = run_cli("run", "bite_transfer_perception", "no_such_node")
    assert out.returncode == 2
    assert "has no node 'no_such_node'" in out.stderr
    assert "bite_transfer_perception static_mouth" in out.stderr


def test_benchmarks_run_as_package_executables():
    for bench in ("bench_sampling", "bench_comfort", "bench_plan", "bench_service"):
        out = run_cli("run", "bite_transfer_planner", bench, "--help")
        assert out.returncode == 0, out.stderr
        assert "usage:" in out.stdout, out.stdout


def test_run_starts_a_node_with_ros_args():
    argv = [CLI, "run", "bite_transfer_perception", "static_mouth", "--ros-args",
            "-p", "width:=0.05", "-p", "rate:=20.0", "-r", "__node:=mouth_fixture"]
    with process(argv):
        rclpy.init()
        try:
            node = rclpy.create_node("cli_test")
            got = []
            node.create_subscription(MouthState, "/mouth_state", got.append,
                                     QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE))
            deadline = time.monotonic() + 20.0
            while not got and time.monotonic() < deadline:
                rclpy.spin_once(node, timeout_sec=0.1)
            assert got, "no /mouth_state from the node started by bite-transfer run"
            assert got[0].width == 0.05
            assert got[0].detected and got[0].header.frame_id == "base"
            deadline = time.monotonic() + 10.0
            names = []
            while "mouth_fixture" not in names and time.monotonic() < deadline:
                rclpy.spin_once(node, timeout_sec=0.1)
                names = node.get_node_names()
            assert "mouth_fixture" in names
            node.destroy_node()
        finally:
            rclpy.try_shutdown()


def test_node_refuses_invalid_parameter_and_exits_nonzero():
    out = run_cli("run", "bite_transfer_perception", "static_mouth", "--ros-args",
                  "-p", "orientation:=[0.0, 0.0, 0.0, 2.0]", timeout=30)
    assert out.returncode != 0
    assert "unit quaternion" in (out.stdout + out.stderr)
