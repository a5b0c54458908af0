"""Parameter validation of the static_mouth node (the reasons it gives)."""

import math

from bite_transfer_perception.nodes.static_mouth import DEFAULT_ORIENTATION, _check


def test_defaults_are_valid():
    assert _check("orientation", DEFAULT_ORIENTATION) is None
    assert _check("width", 0.055) is None
    assert _check("rate", 30.0) is None


def test_reasons_name_the_problem():
    assert "unit quaternion" in _check("orientation", [0.0, 0.0, 0.0, 2.0])
    assert "4 finite" in _check("orientation", [0.0, math.nan, 0.0, 1.0])
    assert "width" in _check("width", -0.01)
    assert "height" in _check("height", 0.5)
    assert "rate" in _check("rate", 0.0)
    assert "position" in _check("position", [1.0, 2.0])
    assert "frame_id" in _check("frame_id", "")
