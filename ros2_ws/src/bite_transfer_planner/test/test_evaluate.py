"""Tests for evaluation/ and `bite-transfer evaluate` (cli/evaluate.py): Table III, the Fig. 3
left sweep, fixed vs ce: trial generation, normalisation, a tiny parallel run, the sweep PNG.
Table III's shape needs hundreds of trials and is not asserted here (see evaluation/__init__.py
for the command that checks it)."""

import json
import math

import numpy as np
import pytest
from bite_transfer_core.geometry.foods import FOOD_TYPES
from bite_transfer_planner.cli import evaluate as evaluate_cli
from bite_transfer_planner.evaluation import fixed_vs_ce, stats, sweep, trials
from bite_transfer_planner.scene import PRESETS


def _finite_numbers(obj):
    """Every float/int in a JSON structure (bools excluded)."""
    if isinstance(obj, dict):
        for v in obj.values():
            yield from _finite_numbers(v)
    elif isinstance(obj, list):
        for v in obj:
            yield from _finite_numbers(v)
    elif isinstance(obj, (int, float)) and not isinstance(obj, bool):
        yield obj


def _inside(vertices, faces, point, direction=(0.3141, 0.2718, 0.9127)) -> bool:
    """Point in a closed triangle mesh by ray-crossing parity (Moller-Trumbore, numpy)."""
    tri = vertices[faces]
    d = np.asarray(direction, float) / np.linalg.norm(direction)
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    h = np.cross(d, e2)
    a = np.einsum("ij,ij->i", e1, h)
    ok = np.abs(a) > 1e-14
    f = np.where(ok, 1.0 / np.where(ok, a, 1.0), 0.0)
    s = point - tri[:, 0]
    u = f * np.einsum("ij,ij->i", s, h)
    q = np.cross(s, e1)
    v = f * (q @ d)
    t = f * np.einsum("ij,ij->i", e2, q)
    hits = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0)
    return bool(hits.sum() % 2 == 1)


# ----------------------------------------------------------------------------- trials
def test_trials_reproducible_and_in_range():
    a = trials.make_trials(12, seed=3)
    assert a == trials.make_trials(12, seed=3)
    assert a != trials.make_trials(12, seed=4)
    assert a[:5] == trials.make_trials(5, seed=3)  # a prefix does not depend on n
    lo, hi = trials.SCALE_RANGE
    for i, t in enumerate(a):
        assert t.index == i
        assert t.food_type in FOOD_TYPES and t.preset in PRESETS
        assert all(lo <= s <= hi for s in t.scale)
        assert abs(t.extra_deg[2]) <= trials.MAX_EXTRA_DEG
        assert all(abs(x) <= trials.MAX_EXTRA_DEG / 2 for x in t.extra_deg[:2])
    assert len({t.seed for t in a}) == len(a)
    assert len({t.food_type for t in trials.make_trials(40, seed=0)}) == len(FOOD_TYPES)
    with pytest.raises(ValueError, match="trials"):
        trials.make_trials(-1)


def test_trial_scene_keeps_food_on_the_tines():
    for t in trials.make_trials(8, seed=1):
        scene = trials.build_trial_scene(t)
        try:
            tip_in_food = scene.T_food_fork[:3, 3]  # the tine tips (fork_tip origin) in the food frame
            assert _inside(scene.food.vertices, scene.food.faces, tip_in_food), t
            r = trials.extra_rotation(t.extra_deg)
            np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
        finally:
            scene.close()


# ----------------------------------------------------------------------------- statistics
def _rec(trial, regime, c, g, e, status="SUCCESS"):
    return {"trial": trial, "regime": regime, "status": status, "comfort_path": c, "comfort_goal": g,
            "efficiency": e, "plan_time": 1.0}


def test_normalise_divides_by_the_per_trial_maximum():
    recs = [_rec(0, "a", 0.02, 0.05, 0.5), _rec(0, "b", 0.04, 0.10, 1.0),
            _rec(1, "a", 0.0, 0.0, 0.0), _rec(1, "b", 0.0, 0.0, 0.0),
            _rec(2, "a", 0.03, 0.03, 0.3), _rec(2, "b", None, None, None, status="TIMEOUT")]
    norm = stats.normalise(recs, ["a", "b"])
    assert sorted(norm) == [0, 1]  # trial 2: "b" failed
    assert norm[0]["a"] == pytest.approx({"comfort_path": 0.5, "comfort_goal": 0.5, "efficiency": 0.5})
    assert norm[0]["b"] == pytest.approx({"comfort_path": 1.0, "comfort_goal": 1.0, "efficiency": 1.0})
    assert norm[1]["a"]["efficiency"] == 0.0  # all zero stays zero
    s = stats.summarise(recs, ["a", "b"], 3)
    assert s["n_complete"] == 2
    assert s["regimes"]["a"]["n_success"] == 3 and s["regimes"]["b"]["n_success"] == 2
    assert s["regimes"]["b"]["statuses"] == {"SUCCESS": 2, "TIMEOUT": 1}
    assert s["regimes"]["a"]["normalised"]["efficiency"]["mean"] == pytest.approx(0.25)
    assert s["regimes"]["a"]["raw"]["efficiency"]["mean"] == pytest.approx(0.8 / 3)


def test_shape_checks_and_grid():
    def reg(c, e):
        return {"normalised": {"comfort_path": {"mean": c}, "comfort_goal": {"mean": c},
                               "efficiency": {"mean": e}}}

    summary = {"regimes": {"ce": reg(0.6, 0.5), "high-comfort": reg(0.5, 0.9),
                           "high-efficiency": reg(0.9, 0.4), "distance": reg(0.8, 0.9)}}
    assert all(stats.shape_checks(summary).values())
    summary["regimes"]["distance"] = reg(0.55, 0.9)
    assert stats.shape_checks(summary)["distance_worse_comfort_path"] is False
    assert sweep.parse_grid("3x2") == (3, 2) and sweep.parse_grid("4") == (4, 4)
    with pytest.raises(ValueError, match="sweep-grid"):
        sweep.parse_grid("0x2")
    regs = sweep.sweep_regimes(3, 3)
    assert sum(r.weights == trials.TABLE_II for r in regs) == 1  # Table II is on the 3x3 grid
    assert regs[-1].method == "distance" and len(regs) == 10
    assert [r.weights for r in sweep.sweep_regimes(2, 1)][:2] == [(1.0, 1.0, 1.0), (1.0, 100.0, 100.0)]


# ----------------------------------------------------------------------------- runs
@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("eval")
    rc = evaluate_cli.main(["--trials", "4", "--workers", "2", "--regimes", "ce,distance", "--out", str(out),
                        "--seed", "0", "--no-progress"])
    return rc, out


def test_tiny_evaluate_writes_table_and_json(tiny_run, capsys):
    rc, out = tiny_run
    assert rc == 0
    md = (out / "table.md").read_text()
    assert "Normalisation" in md and "comfort+efficiency (Table II)" in md and "distance only" in md
    assert "0.65 ± 0.25" in md  # the paper's Table III next to ours
    res = json.loads((out / "results.json").read_text())
    for key in ("normalisation", "regimes", "trials", "records", "summary", "shape_checks", "parameters",
                "timing", "paper_table_iii"):
        assert key in res, key
    assert res["normalisation"] == stats.NORMALISATION
    assert len(res["trials"]) == 4 and len(res["records"]) == 8
    assert res["parameters"]["trials"] == 4 and res["parameters"]["regimes"] == "ce,distance"
    assert all(math.isfinite(x) for x in _finite_numbers(res))
    summ = res["summary"]
    assert summ["n_trials"] == 4 and summ["n_complete"] >= 1
    for name in ("ce", "distance"):
        s = summ["regimes"][name]
        assert s["n_run"] == 4 and 0 <= s["n_success"] <= 4
        for m in stats.METRICS:
            st = s["normalised"][m]
            assert 0.0 <= st["mean"] <= 1.0 and st["std"] >= 0.0 and st["n"] == summ["n_complete"]
    for rec in res["records"]:
        if rec["status"] == "SUCCESS":
            assert 0.0 <= rec["comfort_path"] <= 1.0 and 0.0 <= rec["comfort_goal"] <= 1.0
            assert 0.0 <= rec["efficiency"] <= 1.0 and rec["n_waypoints"] >= 2
            # how much the arm moves: the largest joint range is at most the travel, both positive
            assert 0.0 < rec["max_joint_excursion"] <= rec["joint_travel"] < 30.0
            assert 0.05 < rec["fork_path"] < 1.0 and 0.0 <= rec["peak_link_speed_near_face"] < 1.0
    for name in ("ce", "distance"):
        mo = summ["regimes"][name]["motion"]["joint_travel"]
        assert mo["n"] >= 1 and mo["median"] <= mo["max"]
    assert "joint travel, median (max) [rad]" in md
    # per trial, the worse regime is exactly 1 on every metric with a positive maximum
    norm = stats.normalise(res["records"], ["ce", "distance"])
    for per in norm.values():
        for m in stats.METRICS:
            vals = [per["ce"][m], per["distance"][m]]
            assert all(0.0 <= v <= 1.0 for v in vals)
            assert max(vals) in (0.0, 1.0)


def test_sweep_writes_png(tmp_path):
    rc = evaluate_cli.main(["--trials", "0", "--sweep", "--sweep-grid", "2x1", "--sweep-trials", "2", "--workers", "2",
                        "--out", str(tmp_path), "--no-progress"])
    assert rc == 0
    png = tmp_path / "sweep.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    sw = json.loads((tmp_path / "sweep.json").read_text())
    assert len(sw["points"]) == 4  # 2 grid points + Table II + distance only
    assert sum(p["table_ii"] for p in sw["points"]) == 1
    assert len(sw["records"]) == 8
    assert all(math.isfinite(x) for x in _finite_numbers(sw))


def test_fixed_vs_ce_returns_finite_costs():
    res = fixed_vs_ce.fixed_vs_ce(presets=("vertical",), seeds=(0,))
    assert set(res) == {"ce", "fixed"}
    assert math.isfinite(res["ce"]["vertical"]) and math.isfinite(res["fixed"]["vertical"])
    assert res["ce"]["vertical"] > 0 and res["fixed"]["vertical"] > 0


def test_param_overrides_a_planner_parameter(tmp_path, capsys):
    """--param NAME=VALUE: the paper's free roll is one option away, and it changes the plans; a bad
    name or value exits 2 naming it."""
    runs = {}
    for tag, extra in (("default", []), ("paper", ["--param", "roll_limit=3.141592653589793"])):
        out = tmp_path / tag
        assert evaluate_cli.main(["--trials", "2", "--workers", "1", "--regimes", "ce", "--out", str(out),
                                  "--no-progress", *extra]) == 0
        runs[tag] = json.loads((out / "results.json").read_text())
    assert runs["paper"]["parameters"]["param"] == ["roll_limit=3.141592653589793"]
    assert [r["total_cost"] for r in runs["default"]["records"]] != [r["total_cost"] for r in runs["paper"]["records"]]
    capsys.readouterr()
    for bad, word in (("nope=1", "nope=1"), ("roll_limit=big", "roll_limit"), ("roll_limit=9", "roll_limit")):
        assert evaluate_cli.main(["--trials", "1", "--param", bad, "--out", str(tmp_path / "bad")]) == 2
        assert word in capsys.readouterr().err


def test_bad_arguments_are_rejected(tmp_path, capsys):
    assert evaluate_cli.main(["--trials", "1", "--regimes", "nope", "--out", str(tmp_path)]) == 2
    assert "regimes" in capsys.readouterr().err
    assert evaluate_cli.main(["--trials", "1", "--workers", "0", "--out", str(tmp_path)]) == 2
