"""The static_mouth node's parameter schema (the reasons it gives, config/static_mouth.yaml)
and the node's parameter handling through rclpy's public API."""

from __future__ import annotations

import math
import os

import pytest
import rclpy
from bite_transfer_core.parameters import check, defaults
from bite_transfer_perception.nodes.static_mouth import StaticMouthPublisher
from bite_transfer_perception.static_mouth_params import DEFAULT_ORIENTATION, SCHEMA, config_yaml
from rclpy.parameter import Parameter

CONFIG = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "config", "static_mouth.yaml")


def test_defaults_are_valid():
    assert check(SCHEMA, "orientation", DEFAULT_ORIENTATION) is None
    for name, value in defaults(SCHEMA).items():
        assert check(SCHEMA, name, value) is None, name


@pytest.mark.parametrize("name, value, reason", [
    ("orientation", [0.0, 0.0, 0.0, 2.0], "orientation: must be a unit quaternion (x, y, z, w), norm is 2.0000"),
    ("orientation", [0.0, math.nan, 0.0, 1.0], "orientation: every value must be a finite number"),
    ("orientation", [0.0, 0.0, 1.0], "orientation: need 4 values, got 3"),
    ("width", -0.01, "width: must be in (0, 0.2] m, got -0.01"),
    ("height", 0.5, "height: must be in (0, 0.2] m, got 0.5"),
    ("rate", 0.0, "rate: must be in [0.1, 1000] Hz, got 0.0"),
    ("position", [1.0, 2.0], "position: need 3 values, got 2"),
    ("frame_id", "", "frame_id: must not be empty"),
])
def test_reasons_name_the_problem(name, value, reason):
    assert check(SCHEMA, name, value).startswith(reason)


def test_config_file_is_the_generated_defaults():
    with open(CONFIG) as f:
        text = f.read()
    assert text == config_yaml(), ("config/static_mouth.yaml is stale: regenerate with "
                                   "python -m bite_transfer_perception.nodes.static_mouth --print-config")


@pytest.fixture
def node():
    context = rclpy.Context()
    rclpy.init(args=[], context=context)
    n = StaticMouthPublisher(context=context)
    try:
        yield n
    finally:
        n.destroy_node()
        rclpy.try_shutdown(context=context)


def test_node_validates_changes_with_the_schema_reason(node):
    res = node.set_parameters([Parameter("orientation", value=[0.0, 0.0, 0.0, 2.0])])[0]
    assert not res.successful and "unit quaternion" in res.reason
    res = node.set_parameters([Parameter("width", value=0.0)])[0]  # inside the closed ROS range [0, 0.2]
    assert not res.successful and res.reason == "width: must be in (0, 0.2] m, got 0.0"
    assert node.set_parameters([Parameter("width", value=0.05)])[0].successful
    assert node.get_parameter("width").value == 0.05
    assert not node.set_parameters([Parameter("rate", value=10.0)])[0].successful  # read-only
    d = node.describe_parameter("width")
    assert d.description == "open-mouth ellipse full axis along mouth x [m]; in (0, 0.2]"
    assert d.floating_point_range[0].to_value == 0.2


def test_node_refuses_an_invalid_start_value():
    context = rclpy.Context()
    rclpy.init(args=[], context=context)
    try:
        with pytest.raises(ValueError, match="frame_id: must not be empty"):
            StaticMouthPublisher(context=context, parameter_overrides=[Parameter("frame_id", value="")])
    finally:
        rclpy.try_shutdown(context=context)
