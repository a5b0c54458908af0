"""`bite-transfer sample` and `bite-transfer plan`: JSON contents, pictures, exit codes."""

from __future__ import annotations

import json
import os
import subprocess

import matplotlib.image as mpimg
import numpy as np
import pytest
from rosproc import ROOT

CLI = os.path.join(ROOT, ".venv", "bin", "bite-transfer")


def run(*args, timeout=180):
    return subprocess.run([CLI, *args], capture_output=True, text=True, timeout=timeout)


def _is_pose(d):
    return len(d["position"]) == 3 and len(d["quaternion"]) == 4 and \
        abs(np.linalg.norm(d["quaternion"]) - 1.0) < 1e-6


def _looks_like_a_picture(path):
    img = mpimg.imread(path)
    assert img.shape[0] > 200 and img.shape[1] > 400
    assert img[..., :3].std() > 0.05  # not blank


def test_sample_writes_the_documented_json_and_png(tmp_path):
    out = run("sample", "--food", "carrot", "--preset", "vertical", "--n", "150", "--k", "15", "--seed", "0",
              "--json", str(tmp_path / "s.json"), "--png", str(tmp_path / "s.png"))
    assert out.returncode == 0, out.stderr
    data = json.loads((tmp_path / "s.json").read_text())
    assert set(data["mouth"]) == {"width", "height", "depth"}
    assert len(data["food"]["vertices"]) > 8 and len(data["food"]["faces"]) > 8
    assert _is_pose(data["pose_on_fork"])
    assert len(data["goals"]) == 150 and all(_is_pose(g) for g in data["goals"])
    assert len(data["medoids"]) == 15
    scored = [m for m in data["medoids"] if "comfort_cost" in m]
    assert len(scored) >= 10
    assert all(0 <= m["comfort_cost"] <= 1 and 0 <= m["efficiency_cost"] <= 1 for m in scored)
    assert data["n_candidates"] >= 150
    assert data["timings"]["sampling"] > 0
    _looks_like_a_picture(tmp_path / "s.png")


def test_sample_options_and_bad_input(tmp_path):
    out = run("sample", "--food", "strawberry", "--scale", "1.2", "1.2", "0.9", "--mouth-width", "0.06",
              "--mouth-height", "0.05", "--json", str(tmp_path / "s.json"))
    assert out.returncode == 0, out.stderr
    data = json.loads((tmp_path / "s.json").read_text())
    assert data["mouth"]["width"] == 0.06 and data["food_type"] == "strawberry"
    bad = run("sample", "--food", "banana")
    assert bad.returncode == 2 and "food_type: unknown 'banana'" in bad.stderr
    bad = run("sample", "--mouth-width", "-0.01")
    assert bad.returncode == 2 and "width" in bad.stderr
    big = run("sample", "--scale", "6", "6", "6", "--json", str(tmp_path / "big.json"))
    assert big.returncode == 1 and "no feasible goal" in big.stderr
    assert json.loads((tmp_path / "big.json").read_text())["status"] == "no_goals"


@pytest.mark.parametrize("method", ["ce", "fixed"])
def test_plan_writes_json_and_png(tmp_path, method):
    out = run("plan", "--food", "carrot", "--preset", "vertical", "--method", method, "--seed", "0",
              "--json", str(tmp_path / "p.json"), "--png", str(tmp_path / "p.png"))
    assert out.returncode == 0, out.stderr
    data = json.loads((tmp_path / "p.json").read_text())
    assert data["status"] == "SUCCESS"
    plan = data["plan"]
    assert plan["method"] == method
    n = len(plan["food_poses"])
    assert n >= 2 and len(plan["fork_poses"]) == n and len(plan["joint_waypoints"]) == n
    assert all(len(q) == 7 for q in plan["joint_waypoints"])
    for key in ("comfort_cost", "efficiency_cost", "distance_cost", "total_cost"):
        assert np.isfinite(plan[key])
    for key in ("sampling", "clustering", "planning"):
        assert data["timings"][key] >= 0
    assert set(data["mouth"]) == {"width", "height", "depth"} and "vertices" in data["food"]
    assert "J_C" in out.stdout and "total" in out.stdout
    _looks_like_a_picture(tmp_path / "p.png")


def test_plan_bites_reports_each_bite(tmp_path):
    out = run("plan", "--preset", "horizontal", "--bites", "--json", str(tmp_path / "b.json"))
    assert out.returncode == 0, out.stderr
    data = json.loads((tmp_path / "b.json").read_text())
    bites = data["bites"]
    assert 1 <= len(bites) <= 5
    vols = [b["volume_before"] for b in bites]
    assert all(b["volume_after"] < b["volume_before"] for b in bites if b["status"] == "SUCCESS")
    assert vols == sorted(vols, reverse=True)
    for b in bites[:-1]:
        assert b["mesh_left"] is not None and len(b["mesh_left"]["faces"]) > 4


def test_plan_without_a_plan_exits_nonzero():
    out = run("plan", "--preset", "horizontal", "--scale", "5", "5", "5")
    assert out.returncode == 1 and "NO_FEASIBLE_GOALS" in out.stderr
    out = run("plan", "--method", "teleport")
    assert out.returncode == 2 and "method: unknown 'teleport'" in out.stderr
