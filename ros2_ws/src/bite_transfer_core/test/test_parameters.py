"""The parameter schema machinery: ranges with open ends, reasons, YAML, ROS descriptors."""

from __future__ import annotations

import array
import math

import pytest
import yaml
from bite_transfer_core.parameters import (
    NON_NEGATIVE,
    POSITIVE,
    ParamDef,
    Range,
    check,
    defaults,
    unique,
    yaml_text,
    yaml_value,
)
from bite_transfer_core.ros.parameters import INT64_MAX, descriptor, on_set_callback
from rcl_interfaces.msg import ParameterType


def test_ranges_with_open_and_closed_ends():
    p = Range(0.0, 1.0, "()")
    assert not p.contains(0.0) and p.contains(0.5) and not p.contains(1.0)
    assert str(p) == "(0, 1)"
    half = Range(0.0, math.pi / 2, "(]")
    assert half.contains(math.pi / 2) and not half.contains(0.0) and str(half) == "(0, 1.570796327]"
    assert str(POSITIVE) == "(0, inf)" and POSITIVE.contains(1e300) and not POSITIVE.contains(0.0)
    assert str(NON_NEGATIVE) == "[0, inf)" and NON_NEGATIVE.contains(0.0)
    assert Range(0.0, math.inf, "[]").hi_open  # an infinite end is open
    with pytest.raises(ValueError):
        Range(1.0, 0.0)
    with pytest.raises(ValueError):
        Range(0.0, 1.0, "[[")


PROBABILITY = ParamDef("threshold", "float", 0.8, "accept above this probability", range=Range(0.0, 1.0, "()"))
COUNT = ParamDef("count", "int", 5, "how many", range=Range(1, 100))
MODE = ParamDef("mode", "str", "fast", "how", choices=("fast", "exact"))
OFFSET = ParamDef("offset", "float_array", [0.0, 0.0, 0.1], "where", "m", range=Range(-1.0, 1.0), length=3)
FLAG = ParamDef("flag", "bool", True, "whether")
NAMES = ParamDef("names", "str_array", ["a"], "which",
                 validator=lambda v: None if len(set(v)) == len(v) else "names: must be distinct")
DEFS = (PROBABILITY, COUNT, MODE, OFFSET, FLAG, NAMES)


@pytest.mark.parametrize("defn, value, reason", [
    (PROBABILITY, 1.0, "threshold: must be in (0, 1), got 1.0"),
    (PROBABILITY, 0.0, "threshold: must be in (0, 1), got 0.0"),
    (PROBABILITY, math.nan, "threshold: must be finite, got nan"),
    (PROBABILITY, "0.5", "threshold: must be a number, got '0.5'"),
    (PROBABILITY, True, "threshold: must be a number, got True"),
    (COUNT, 0, "count: must be in [1, 100], got 0"),
    (COUNT, 2.0, "count: must be an integer, got 2.0"),
    (MODE, "slow", "mode: unknown 'slow', expected one of fast, exact"),
    (OFFSET, [0.0, 0.0], "offset: need 3 values, got 2: [0.0, 0.0]"),
    (OFFSET, [0.0, 2.0, 0.0], "offset[1]: must be in [-1, 1] m, got 2.0"),
    (OFFSET, [0.0, math.inf, 0.0], "offset: every value must be a finite number, got [0.0, inf, 0.0]"),
    (FLAG, 1, "flag: must be true or false, got 1"),
    (NAMES, ["a", "a"], "names: must be distinct"),
    (NAMES, ["a", 3], "names[1]: must be a string, got 3"),
])
def test_check_gives_the_reason(defn, value, reason):
    assert defn.check(value) == reason
    assert check(DEFS, defn.name, value) == reason


def test_valid_values_pass():
    assert PROBABILITY.check(0.5) is None and COUNT.check(100) is None and MODE.check("exact") is None
    assert OFFSET.check(array.array("d", [0.0, -1.0, 1.0])) is None  # rclpy hands arrays in this form
    assert check(DEFS, "nope", 1) == "nope: not a parameter of this node"


def test_bad_definitions_are_refused():
    with pytest.raises(ValueError, match="invalid default"):
        ParamDef("p", "float", 1.5, "x", range=Range(0.0, 1.0))
    with pytest.raises(ValueError, match="type must be one of"):
        ParamDef("p", "double", 1.0, "x")
    with pytest.raises(ValueError, match="range needs"):
        ParamDef("p", "str", "a", "x", range=Range(0.0, 1.0))
    with pytest.raises(ValueError, match="non-empty default"):
        ParamDef("p", "str_array", [], "x")
    with pytest.raises(ValueError, match="defined twice"):
        unique((COUNT, COUNT))


def test_yaml_values_load_back_with_their_type():
    for v in (1e-05, 2.5e20, 0.1, 1.0, -3.0, 1.3089969389957472):
        text = yaml_value(v, "float")
        assert isinstance(yaml.safe_load(text), float) and yaml.safe_load(text) == v, text
    assert yaml_value(1e-05, "float") == "1.0e-05"
    for s in ("ce", "true", "1.0", "", "a b", "null"):
        assert yaml.safe_load(yaml_value(s, "str")) == s, s


def test_yaml_text_is_the_defaults_with_a_comment_each():
    text = yaml_text(DEFS, "demo", "first line\nsecond line")
    assert text.startswith("# first line\n# second line\ndemo:\n  ros__parameters:\n")
    assert yaml.safe_load(text) == {"demo": {"ros__parameters": defaults(DEFS)}}
    assert "    # accept above this probability; in (0, 1)\n    threshold: 0.8\n" in text
    assert "    # where [m]; every value in [-1, 1]; 3 values\n    offset: [0.0, 0.0, 0.1]\n" in text


def test_descriptors_carry_type_range_and_the_open_ends():
    d = descriptor(PROBABILITY)
    assert d.type == ParameterType.PARAMETER_DOUBLE and d.description == "accept above this probability; in (0, 1)"
    (r,) = d.floating_point_range
    assert (r.from_value, r.to_value, r.step) == (0.0, 1.0, 0.0)
    assert d.additional_constraints == "in (0, 1)"  # the closed ROS range does not say it
    d = descriptor(COUNT)
    (r,) = d.integer_range
    assert (r.from_value, r.to_value, r.step) == (1, 100, 1) and d.additional_constraints == ""
    d = descriptor(ParamDef("n", "int", 1, "x", range=Range(0, math.inf, "()")))
    assert (d.integer_range[0].from_value, d.integer_range[0].to_value) == (1, INT64_MAX)
    d = descriptor(MODE)
    assert d.type == ParameterType.PARAMETER_STRING and d.additional_constraints == "one of fast, exact"
    d = descriptor(ParamDef("r", "float", 30.0, "rate", "Hz", range=Range(0.1, 1000.0), read_only=True))
    assert d.read_only and d.description == "rate [Hz]; in [0.1, 1000]; read-only (set at start)"
    d = descriptor(OFFSET)
    assert d.type == ParameterType.PARAMETER_DOUBLE_ARRAY and not d.floating_point_range


def test_on_set_callback_checks_each_value_then_the_combination():
    class Value:
        def __init__(self, name, value):
            self.name, self.value = name, value

    class Node:  # what the callback reads: get_parameter(name).value
        values = defaults(DEFS)

        def get_parameter(self, name):
            return Value(name, self.values[name])

    def combine(values):
        if values["mode"] == "exact" and values["count"] > 10:
            raise ValueError("count: at most 10 in exact mode")

    cb = on_set_callback(Node(), DEFS, combine)
    assert cb([Value("count", 50)]).successful
    res = cb([Value("threshold", 1.0)])
    assert not res.successful and res.reason == "threshold: must be in (0, 1), got 1.0"
    res = cb([Value("mode", "exact"), Value("count", 50)])
    assert not res.successful and res.reason == "count: at most 10 in exact mode"
    assert cb([Value("use_sim_time", True)]).successful  # not ours: rclpy's business
