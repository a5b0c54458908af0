"""The feeding loop's helpers (node-free): the way out along the plan reversed, the force monitor,
the mouth axis, and the coordinator's parameter schema and YAML."""

from __future__ import annotations

import math
import os
from types import SimpleNamespace

import numpy as np
import pytest
from bite_transfer_control import feeding_coordinator_params as fcp
from bite_transfer_control.feeding import BiteOutcome, FeedStatus, ForceMonitor, Stage, back_out_path, mouth_axis
from bite_transfer_core.transforms import matrix_to_quat, pose_to_matrix, rotvec_to_matrix

CONFIG = os.path.join(os.path.dirname(__file__), "..", "config", "feeding_coordinator.yaml")


def pose(xyz, rotvec=(0.0, 0.0, 0.0)) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = rotvec_to_matrix(np.asarray(rotvec, float))
    t[:3, 3] = xyz
    return t


def test_back_out_path_reverses_the_plan_without_its_goal_and_starts_at_the_fork():
    plan = [pose([0.3, 0.0, 0.5]), pose([0.4, 0.0, 0.5]), pose([0.5, 0.0, 0.55])]
    mouth = pose([0.6, 0.0, 0.55], [0.0, -math.pi / 2, 0.0])
    fork_now = pose([0.505, 0.0, 0.55])  # the bite's pull moved it 5 mm in
    path = back_out_path(fork_now, plan, mouth, mouth)
    assert len(path) == 3
    np.testing.assert_allclose(path[0], fork_now, atol=1e-12)
    np.testing.assert_allclose(path[1], plan[1], atol=1e-12)
    np.testing.assert_allclose(path[2], plan[0], atol=1e-12)


def test_back_out_path_expresses_the_fork_for_the_mouth_the_plan_was_made_for():
    """The head moved 2 cm up since planning: the follower re-anchors the path to the mouth now, so the
    fork's pose now must be given relative to the plan's mouth (then it lands where the fork is)."""
    plan = [pose([0.3, 0.0, 0.5]), pose([0.5, 0.0, 0.55])]
    mouth_plan = pose([0.6, 0.0, 0.55], [0.0, -math.pi / 2, 0.0])
    mouth_now = mouth_plan.copy()
    mouth_now[2, 3] += 0.02
    fork_now = pose([0.5, 0.0, 0.57], [0.0, 0.1, 0.0])
    first = back_out_path(fork_now, plan, mouth_plan, mouth_now)[0]
    reanchored = mouth_now @ np.linalg.inv(mouth_plan) @ first  # what the follower aims at
    np.testing.assert_allclose(reanchored, fork_now, atol=1e-12)
    np.testing.assert_allclose(first[:3, 3], [0.5, 0.0, 0.55], atol=1e-12)


def test_back_out_path_of_a_fork_stopped_part_way_never_heads_for_the_mouth_first():
    # a stop during the transfer left the fork between the second and third waypoints, nearer the
    # third: the way out starts at the second (behind it), not at the one before the goal (ahead)
    plan = [pose([0.3, 0.0, 0.5]), pose([0.4, 0.0, 0.5]), pose([0.5, 0.0, 0.5]), pose([0.58, 0.0, 0.55])]
    mouth = pose([0.6, 0.0, 0.55], [0.0, -math.pi / 2, 0.0])
    fork_now = pose([0.47, 0.003, 0.5])
    path = back_out_path(fork_now, plan, mouth, mouth)
    assert [p[0, 3] for p in path] == pytest.approx([0.47, 0.4, 0.3])
    dist = [np.linalg.norm(p[:3, 3] - mouth[:3, 3]) for p in path]
    assert dist == sorted(dist)  # every step away from the mouth
    # stopped before the first waypoint: straight back to the start
    assert len(back_out_path(pose([0.32, 0.0, 0.5]), plan, mouth, mouth)) == 2


def test_back_out_path_needs_two_waypoints():
    with pytest.raises(ValueError, match="two waypoints"):
        back_out_path(np.eye(4), [np.eye(4)], np.eye(4), np.eye(4))


def test_force_monitor_peak_mean_contact_and_pull():
    m = ForceMonitor(contact_force=0.25)
    m.reset(pull_axis=np.array([0.0, 0.0, -2.0]))
    m.add(0.0, [0.0, 0.0, -5.0])  # not armed: only `latest`
    assert m.peak == 0.0 and m.latest == pytest.approx(5.0)
    m.armed = True
    for i, f in enumerate([[0.1, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 0.0, -2.0], [0.3, 0.4, 0.0], [math.nan, 0, 0]]):
        m.add(0.002 * (i + 1), f)
    assert m.peak == pytest.approx(2.0)
    assert m.mean == pytest.approx((1.0 + 2.0 + 0.5) / 3)
    assert m.pull == pytest.approx(2.0)  # along the axis (normalised): into the mouth
    assert m.contact_time == pytest.approx(0.006)
    m.reset()
    assert (m.peak, m.mean, m.pull, m.contact_time) == (0.0, 0.0, 0.0, 0.0)


def test_force_monitor_contact_time_skips_gaps():
    m = ForceMonitor()
    m.reset()
    m.armed = True
    m.add(0.0, [1.0, 0.0, 0.0])
    m.add(1.0, [1.0, 0.0, 0.0])  # a second without samples counts at most 50 ms
    assert m.contact_time == pytest.approx(0.05)


def test_mouth_axis_is_the_mouth_frames_z():
    r = rotvec_to_matrix(np.array([0.2, -1.3, 0.4]))
    q = matrix_to_quat(r)
    msg = SimpleNamespace(pose=SimpleNamespace(orientation=SimpleNamespace(x=q[0], y=q[1], z=q[2], w=q[3])))
    np.testing.assert_allclose(mouth_axis(msg), r[:, 2], atol=1e-12)
    t = pose_to_matrix(np.zeros(3), q)
    np.testing.assert_allclose(t[:3, 2], r[:, 2], atol=1e-12)


def test_enums_equal_the_interface_constants():
    from bite_transfer_msgs.action import Feed
    from bite_transfer_msgs.msg import BiteRecord

    for s in FeedStatus:
        assert getattr(Feed.Result, s.name) == s.value
    for o in BiteOutcome:
        assert getattr(BiteRecord, o.name) == o.value
    assert str(Stage.BACK_OUT) == "back_out"


def test_config_yaml_is_generated_from_the_schema():
    with open(CONFIG) as f:
        assert f.read() == fcp.config_yaml(), ("config/feeding_coordinator.yaml is stale: regenerate with "
                                               "python -m bite_transfer_control.nodes.feeding_coordinator "
                                               "--print-config")


def test_build_and_the_schema_bounds():
    from bite_transfer_core.parameters import check, defaults

    config, settings = fcp.build(defaults(fcp.SCHEMA))
    assert config.method == "ce" and config.calibrate == "once" and settings.pull_force == pytest.approx(0.8)
    assert check(fcp.SCHEMA, "method", "teleport") is not None
    assert check(fcp.SCHEMA, "max_bites", 0) is not None
    assert check(fcp.SCHEMA, "pull_force", -1.0) is not None
    assert check(fcp.SCHEMA, "bite_timeout", math.nan) is not None
