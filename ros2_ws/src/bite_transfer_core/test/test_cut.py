"""The bite cut (geometry/cut.py): what a bite takes and leaves, exactly."""

import numpy as np
import pytest
from bite_transfer_core.geometry.cut import bite, volume_inside
from bite_transfer_core.geometry.foods import make_food


def _along_mouth_axis(depth: float) -> np.ndarray:
    """T_mouth_food: the food's long axis (food z) along the mouth axis, its centroid ``depth``
    [m] outside the face plane (negative: inside the mouth)."""
    t = np.eye(4)
    t[2, 3] = depth
    return t


def test_a_centred_cut_takes_half_a_cylinder():
    carrot = make_food("carrot")  # a cylinder: the cut through the centroid halves it
    rest = bite(carrot, _along_mouth_axis(0.0))
    assert rest is not None
    assert rest.volume == pytest.approx(carrot.volume / 2.0, rel=0.01)
    assert volume_inside(carrot, _along_mouth_axis(0.0)) == pytest.approx(carrot.volume / 2.0, rel=0.01)


def test_taken_plus_left_is_the_whole_and_grows_with_depth():
    carrot = make_food("carrot")
    taken = [volume_inside(carrot, _along_mouth_axis(d)) for d in (0.02, 0.01, 0.0, -0.01)]
    assert np.all(np.diff(taken) > 0)
    for d in (0.02, -0.01):
        rest = bite(carrot, _along_mouth_axis(d))
        assert rest.volume + volume_inside(carrot, _along_mouth_axis(d)) == pytest.approx(carrot.volume, rel=1e-9)


def test_all_in_leaves_nothing_none_in_takes_nothing():
    carrot = make_food("carrot")
    assert bite(carrot, _along_mouth_axis(-0.05)) is None
    assert volume_inside(carrot, _along_mouth_axis(-0.05)) == pytest.approx(carrot.volume)
    assert volume_inside(carrot, _along_mouth_axis(0.05)) == pytest.approx(0.0, abs=1e-15)


def test_a_bad_pose_is_refused():
    with pytest.raises(ValueError, match="T_mouth_food"):
        bite(make_food("carrot"), np.full((4, 4), np.nan))
