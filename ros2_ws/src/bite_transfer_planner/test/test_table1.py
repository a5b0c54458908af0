"""Table I (evaluation/table1.py, ``bite-transfer constraints compare``): projection and learned
sampling on real trials, the JSON contract, the markdown and the exit codes."""

from __future__ import annotations

import json

import pytest
from bite_transfer_planner.cli.common import standalone
from bite_transfer_planner.cli.constraints import ConstraintsVerb
from bite_transfer_planner.evaluation.table1 import PAPER_TABLE_I, SAMPLERS


def run(argv):
    return standalone(ConstraintsVerb(), argv, "bite-transfer constraints")


@pytest.fixture(scope="module")
def compared(tmp_path_factory):
    out = tmp_path_factory.mktemp("table1")
    rc = run(["compare", "--trials", "3", "--workers", "1", "--out", str(out), "--no-progress"])
    return rc, out


def test_compare_writes_the_contract(compared):
    rc, out = compared
    assert rc == 0
    res = json.loads((out / "table1.json").read_text())
    for s in SAMPLERS:
        entry = res[s]
        assert entry["sampling_ms"] > 0 and 0 <= entry["survivors"] <= 15
        assert 0 <= entry["comfort"] < 1 and 0 <= entry["efficiency"] <= 1
    assert res["paper_table_i"] == json.loads(json.dumps(PAPER_TABLE_I))
    recs = res["records"]
    assert sorted((r["trial"], r["sampler"]) for r in recs) == [(t, s) for t in range(3) for s in sorted(SAMPLERS)]
    for r in recs:
        assert r["status"] == "SUCCESS", r
        assert r["n_samples"] == 150 and r["n_candidates"] >= 150
        assert 0 <= r["exact_precision"] <= 1
        if r["sampler"] == "projection":   # the label is the projection check itself
            assert r["precision"] == 1.0 and r["label_balanced"] == 1.0
        else:
            assert 0.3 < r["precision"] <= 1.0 and 0.7 < r["label_balanced"] <= 1.0
    md = (out / "table1.md").read_text()
    assert "| exact-check survivors of K = 15, median |" in md and "5600 ± 3500" in md


def test_compare_bad_options_exit_2(tmp_path, capsys):
    assert run(["compare", "--trials", "0", "--out", str(tmp_path)]) == 2
    assert "trials: must be at least 1" in capsys.readouterr().err
    assert run(["compare", "--trials", "1", "--param", "nope=1", "--out", str(tmp_path)]) == 2
    assert "NAME a planner parameter" in capsys.readouterr().err
    assert not (tmp_path / "table1.json").exists()


def test_summary_pairs_the_costs():
    from bite_transfer_planner.evaluation.table1 import summarise

    def rec(trial, sampler, status, comfort):
        r = {k: None for k in ("sampling_ms", "survivors", "efficiency", "label_balanced", "label_pos",
                               "label_neg", "precision", "exact_precision", "n_candidates")}
        r.update(trial=trial, sampler=sampler, status=status, comfort=comfort, efficiency=comfort)
        return r

    recs = [rec(0, "projection", "SUCCESS", 0.1), rec(0, "learned", "SUCCESS", 0.3),
            rec(1, "projection", "SUCCESS", 0.5), rec(1, "learned", "NO_FEASIBLE_GOALS", None)]
    s = summarise(recs)
    assert s["n_paired"] == 1
    assert s["projection"]["comfort_mean"] == pytest.approx(0.1)  # trial 1 is not paired
    assert s["learned"]["comfort_mean"] == pytest.approx(0.3)
    assert s["learned"]["n_success"] == 1 and s["projection"]["n_success"] == 2
    assert s["learned"]["sampling_ms_median"] is None and s["learned"]["survivors"]["n"] == 0
