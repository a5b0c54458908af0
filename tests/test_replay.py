"""Rosbag replay regression (issue 13): the fixtures of tests/data/replay, recorded from feeding runs
(``python -m bite_transfer_bringup.replay record``), replayed into fresh food_perception,
mouth_tracker and planner nodes (bringup's Graph, ``use_sim_time`` on the bag's /clock); what they
publish must match what was recorded within ``replay.TOLERANCES``: the food type, extents, pose on
the fork and volume, every recorded mouth (by its frame's stamp), and the plan's costs, with the same
statuses.  ``REPLAY_SET="planner.beta_c:=1.0"`` (bringup --set syntax, several separated by spaces)
changes a node's parameter for the replay: the test must then fail (the closing note of issue 13
shows it for a cost weight and a colour range).
"""

from __future__ import annotations

import json
import os

import pytest
from rosproc import ROOT

pytestmark = pytest.mark.ros_graph  # nodes as processes over DDS: a failure runs once more (conftest.py)

DATA = os.path.join(ROOT, "tests", "data", "replay")
CASES = sorted(d for d in os.listdir(DATA) if os.path.isfile(os.path.join(DATA, d, "case.json"))) \
    if os.path.isdir(DATA) else []


def test_the_fixtures_are_there_and_small():
    from bite_transfer_bringup.bag.bagfile import open_bag
    from bite_transfer_bringup.replay import CASES as KNOWN
    from bite_transfer_bringup.replay import OUTPUT_TOPICS, SENSOR_TOPICS

    assert CASES == sorted(KNOWN), f"fixtures {CASES}, expected {sorted(KNOWN)}: regenerate them"
    total = 0
    for name in CASES:
        info = open_bag(os.path.join(DATA, name, "bag"))
        counts = {t.name: t.count for t in info.topics}
        for topic in SENSOR_TOPICS + OUTPUT_TOPICS:
            assert counts.get(topic, 0) > 0, f"{name}: no {topic} in the bag"
        assert info.compression == "zstd"
        case = json.load(open(os.path.join(DATA, name, "case.json")))
        assert info.start_ns < case["perceive_time_ns"] < info.end_ns
        total += sum(os.path.getsize(os.path.join(dp, f)) for dp, _, fs in os.walk(os.path.join(DATA, name))
                     for f in fs)
    assert total < 8e6, f"the fixtures take {total / 1e6:.1f} MB"


@pytest.mark.control_graph
@pytest.mark.parametrize("case", CASES)
def test_replay_matches_the_recording(case, tmp_path, monkeypatch):
    from bite_transfer_bringup.graph import parse_sets
    from bite_transfer_bringup.replay import replay_case

    monkeypatch.setenv("ROS_DOMAIN_ID", str(1 + (int(os.environ.get("ROS_DOMAIN_ID", "0")) + 70) % 101))
    extra = parse_sets(os.environ.get("REPLAY_SET", "").split())
    out = replay_case(os.path.join(DATA, case), str(tmp_path), extra)
    print(json.dumps(out.__dict__, indent=1, default=str))
    assert out.food_status == 0, out.food_message
    assert out.plan_status == 0, out.plan_message
    assert not out.failures, out.failures
