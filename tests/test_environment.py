"""The project environment: Jazzy rclpy from .venv, DDS discovery limited to localhost."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from importlib.metadata import version

import rclpy
from rosproc import ROOT, process

VENV = os.path.join(ROOT, ".venv")
# 239.255.0.1, the DDS SPDP multicast group, as /proc/net/igmp prints it (little endian hex).
SPDP_GROUP_HEX = "0100FFEF"


def test_rclpy_is_the_jazzy_wheel_from_the_venv():
    assert version("ros-rclpy").startswith("7.1."), version("ros-rclpy")
    assert os.path.realpath(rclpy.__file__).startswith(os.path.realpath(VENV))
    assert os.path.realpath(sys.prefix) == os.path.realpath(VENV)
    for pkg in ("ros-std-msgs", "ros-geometry-msgs", "ros-sensor-msgs", "ros-shape-msgs",
                "ros-trajectory-msgs", "ros-visualization-msgs", "ros-diagnostic-msgs", "ros-std-srvs"):
        assert version(pkg) == "5.3.6", pkg


def test_env_script_exports_localhost_discovery_and_workspace():
    out = subprocess.run(
        ["bash", "-c", f"env -i HOME=$HOME PATH=/usr/bin:/bin bash -c 'source {ROOT}/env.sh && "
         "echo $ROS_AUTOMATIC_DISCOVERY_RANGE && which python && "
         "python -c \"import bite_transfer_msgs.msg, rclpy; print(rclpy.__file__)\"'"],
        capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.split()
    assert lines[0] == "LOCALHOST"
    assert lines[1] == os.path.join(VENV, "bin", "python")
    assert lines[2].startswith(VENV)


def _joins_spdp_multicast(discovery_range: str) -> bool:
    """Start a node with ``discovery_range``; does it join the DDS multicast group on a non-lo link?"""
    code = ("import rclpy, time; rclpy.init(); n = rclpy.create_node('probe'); print('UP', flush=True); "
            "time.sleep(30)")
    with process([sys.executable, "-c", code], env={"ROS_AUTOMATIC_DISCOVERY_RANGE": discovery_range}) as p:
        assert p.stdout.readline().strip() == "UP"
        time.sleep(0.5)
        device = None
        joined = False
        with open("/proc/net/igmp") as f:
            for line in f:
                if not line.startswith("\t"):
                    parts = line.split()
                    device = parts[1] if len(parts) > 1 and parts[0].isdigit() else device
                elif SPDP_GROUP_HEX in line and device != "lo":
                    joined = True
        return joined


def test_discovery_is_limited_to_localhost():
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    domain = int(os.environ["ROS_DOMAIN_ID"])
    assert 0 <= domain <= 101
    # With LOCALHOST a participant does not join the SPDP multicast group on the LAN link.
    assert not _joins_spdp_multicast("LOCALHOST")
    # Control: the same probe with SUBNET does, so the check can fail (when a LAN link exists).
    has_lan = any(name != "lo" for name in os.listdir("/sys/class/net")
                  if open(f"/sys/class/net/{name}/operstate").read().strip() == "up")
    if has_lan:
        assert _joins_spdp_multicast("SUBNET")


def test_cv2_comes_from_exactly_one_opencv_wheel():
    """mediapipe's declared dependencies would add opencv-contrib-python beside opencv-python-headless:
    two wheels writing one cv2/ folder (the last install wins, file by file).  requirements-nodeps.txt
    installs it without them; this checks what the environment imports after the install."""
    import importlib.metadata as md

    import cv2
    import mediapipe

    opencv = sorted({d.metadata["Name"].lower() for d in md.distributions()
                     if (d.metadata["Name"] or "").lower().startswith("opencv")})
    assert opencv == ["opencv-python-headless"], opencv
    files = {str(f) for f in md.distribution("opencv-python-headless").files or ()}
    assert "cv2/__init__.py" in files
    assert os.path.realpath(cv2.__file__).startswith(os.path.realpath(VENV))
    assert cv2.__version__ == version("opencv-python-headless").rsplit(".", 1)[0]
    assert version("mediapipe") == "0.10.14" and hasattr(mediapipe.solutions, "face_mesh")
