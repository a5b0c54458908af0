"""docker/Dockerfile installs the same Python pins as requirements.txt and requirements-nodeps.txt."""

import os
import re

from rosproc import ROOT


def _pins(text: str) -> dict[str, str]:
    return {m.group(1).lower(): m.group(2) for m in re.finditer(r"([A-Za-z0-9_.\-]+)==([0-9][^\s\\]*)", text)}


def test_dockerfile_pins_match_requirements():
    req = _pins(open(os.path.join(ROOT, "requirements.txt")).read())
    req.update(_pins(open(os.path.join(ROOT, "requirements-nodeps.txt")).read()))
    docker = _pins(open(os.path.join(ROOT, "docker", "Dockerfile")).read())
    assert len(docker) >= 12, docker
    mismatched = {k: (v, req.get(k)) for k, v in docker.items() if req.get(k) != v}
    assert not mismatched, f"Dockerfile pin differs from requirements.txt: {mismatched}"
    assert docker["torch"] == "2.13.0"
    assert docker["pybullet"] == req["pybullet"]
    assert docker["mediapipe"] == "0.10.14"
