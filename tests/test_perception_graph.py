"""food_perception's active views through the trajectory follower, against the fake hardware (issue 12,
points 4 and 5): the control graph with the camera, the F/T sensor calibrated, and for each of the four
food types at two sizes (/sim/set_food) one /perceive_food that turns the fork about its tines through
four views (ExecuteBite goals with ``base_frame``) and back.  Each must give the right type with its
extents and centroid within 3 mm, its main axis within 10 degrees and its volume within 15 % of
/sim/food_geometry, and the fork must be back where it started.

The graph runs under SCHED_FIFO as in test_control_graph.py, with the camera at 5 Hz and the
watchdog's F/T timeout and the follower's watchdog timeout at 0.12 s (bite_transfer_bringup
perception_bench.py says why: with the camera rendering on the same two cores, the kernel's fair
server preempts the real-time loops for up to 50 ms at a time).
"""

from __future__ import annotations

import pytest
from bite_transfer_bringup.perception_bench import food_errors, food_graph, run_food, within_bounds

pytestmark = [pytest.mark.control_graph, pytest.mark.ros_graph]


@pytest.fixture(scope="module")
def graph(tmp_path_factory):
    with food_graph(str(tmp_path_factory.mktemp("perception_graph"))) as handles:
        yield handles


# The camera renders under the normal policy beside the SCHED_FIFO control graph, with a 1 s frame timeout:
# on two cores 2 of 8 cases a run found no frame for 1 s and one of them again when asked once more
# (fresh clone of 722dce0); `make test-perception` and `make test-realtime` run it
@pytest.mark.realtime
def test_active_views_give_every_food_within_the_bounds(graph):
    client, perceive, set_food, node = graph
    rows = run_food(client, perceive, set_food, reruns=1)  # (a case with no camera frame for 1 s: once more, counted)
    print("perception graph:", [(r["case"], r["reruns"]) for r in rows if r["reruns"]])
    failed = [r for r in rows if not within_bounds(r)]
    assert not failed, "\n".join(f"{r['case']}: {r}" for r in failed)
    # each request turns the fork back where it found it (the follower's goal tolerances: 2 mm, 0.02 rad)
    assert max(r["returned_mm"] for r in rows) < 3.0 and max(r["returned_deg"] for r in rows) < 2.0, rows
    assert node.poll() is None


def test_errors_are_measured_against_the_truth():
    """food_errors compares sorted extents, the centroid, the sign-free main axis and the volume."""
    from bite_transfer_msgs.msg import FoodGeometry

    a, b = FoodGeometry(food_type="carrot"), FoodGeometry(food_type="carrot")
    for m, ext, z in ((a, (0.018, 0.018, 0.06), 0.0), (b, (0.06, 0.018, 0.0185), 0.002)):
        m.extents.x, m.extents.y, m.extents.z = ext
        m.pose_on_fork.position.z = z
        m.volume = 1.5e-5 if m is a else 1.4e-5
    b.pose_on_fork.orientation.x, b.pose_on_fork.orientation.w = 1.0, 0.0  # turned by pi: the same axis
    err = food_errors(a, b)
    assert err["extents_mm"] == pytest.approx(0.5) and err["centroid_mm"] == pytest.approx(2.0)
    assert err["axis_deg"] == pytest.approx(0.0, abs=1e-6) and err["volume_pct"] == pytest.approx(100 / 14)
    assert within_bounds({**err, "status": 0}) and not within_bounds({**err, "status": 0, "centroid_mm": 3.5})
