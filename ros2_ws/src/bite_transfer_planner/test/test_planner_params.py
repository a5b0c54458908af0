"""The planner node's parameter table: descriptors, validation reasons, config/planner.yaml."""

from __future__ import annotations

import math
import os
from dataclasses import fields

import pytest
import yaml
from bite_transfer_planner.nodes import planner_node as pn
from bite_transfer_planner.params import PlannerParams
from rcl_interfaces.msg import ParameterDescriptor

CONFIG = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "config", "planner.yaml")


def test_every_planner_field_is_a_parameter_or_listed_as_not_one():
    names = {s.name for s in pn.PARAMETERS}
    for f in fields(PlannerParams):
        assert (f.name in names) != (f.name in pn.NOT_PARAMETERS), f.name
    assert len(names) == len(pn.PARAMETERS)
    for table_ii in ("n_samples", "n_clusters", "efficiency_root", "alpha", "r_up", "r_down", "r_side",
                     "beta_e", "beta_c", "gamma_c"):
        assert table_ii in names


def test_descriptors_have_descriptions_and_ranges():
    for spec in pn.PARAMETERS:
        d = pn.descriptor(spec)
        assert isinstance(d, ParameterDescriptor) and len(d.description) > 10, spec.name
        if isinstance(spec.default, (int, float)) and not isinstance(spec.default, bool):
            rng = d.integer_range or d.floating_point_range
            assert rng, f"{spec.name} has no range"
            assert rng[0].from_value <= spec.default <= rng[0].to_value, spec.name
            assert bool(d.integer_range) == isinstance(spec.default, int), spec.name


def test_defaults_are_table_ii_and_valid():
    values = {s.name: s.default for s in pn.PARAMETERS}
    p = pn.params_from_values(values)
    assert p == PlannerParams()
    assert (p.n_samples, p.n_clusters, p.efficiency_root, p.alpha, p.r_up, p.r_down, p.r_side) == \
        (150, 15, 3.0, 1.0, 1.5, 1.0, 1.0)
    assert (p.beta_e, p.beta_c, p.gamma_c) == (1.0, 10.0, 10.0)
    for name in pn.NODE_ONLY:
        assert pn.check_node_value(name, values[name]) is None


@pytest.mark.parametrize("name, value, reason", [
    ("n_clusters", 1000, "n_clusters: 1000 exceeds n_samples"),
    ("alpha", 0.0, "alpha: must be positive"),
    ("cap_half_angle", 2.0, "cap_half_angle: must be in (0, pi/2]"),
    ("offset_min", [0.1, 0.0, 0.0], "offset_min/offset_max"),
    ("offset_max", [0.1, 0.0], "offset_min/offset_max"),
    ("min_inside_fraction", 1.0, "min_inside_fraction: must be below 1"),
    ("sampling_timeout", math.inf, "sampling_timeout: must be finite"),
])
def test_changes_are_validated_with_a_reason(name, value, reason):
    values = {s.name: s.default for s in pn.PARAMETERS}
    values[name] = value
    with pytest.raises(ValueError) as err:
        pn.params_from_values(values)
    assert str(err.value).startswith(reason)


def test_node_only_values():
    assert "default_method: unknown 'fast'" in pn.check_node_value("default_method", "fast")
    assert "default_timeout" in pn.check_node_value("default_timeout", -1.0)
    assert pn.check_node_value("default_timeout", 0.0) is None


def test_config_file_is_the_defaults():
    with open(CONFIG) as f:
        text = f.read()
    assert text == pn.default_config_yaml(), ("config/planner.yaml is stale: regenerate with "
                                              "python -m bite_transfer_planner.nodes.planner_node --print-config")
    data = yaml.safe_load(text)["planner"]["ros__parameters"]
    assert data == {s.name: s.default for s in pn.PARAMETERS}
