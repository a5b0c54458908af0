"""The planner node's parameter schema (node_params): coverage of PlannerParams, real ranges,
validation reasons, descriptors and config/planner.yaml."""

from __future__ import annotations

import math
import os
from dataclasses import fields

import pybullet as p
import pytest
import yaml
from bite_transfer_core.parameters import Range, defaults, find
from bite_transfer_core.ros.parameters import descriptor
from bite_transfer_planner import node_params as npar
from bite_transfer_planner.params import PlannerParams
from bite_transfer_planner.pipeline import METHODS
from bite_transfer_planner.ros import validation

CONFIG = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "config", "planner.yaml")


def test_every_planner_field_is_a_parameter_or_listed_as_not_one():
    names = [d.name for d in npar.SCHEMA]
    assert len(names) == len(set(names))
    for f in fields(PlannerParams):
        assert (f.name in names) != (f.name in npar.NOT_PARAMETERS), f.name
    for table_ii in ("n_samples", "n_clusters", "efficiency_root", "alpha", "r_up", "r_down", "r_side",
                     "beta_e", "beta_c", "gamma_c"):
        assert table_ii in names
    assert names[-3:] == ["default_method", "default_timeout", "mouth_max_age"]


def test_defaults_are_table_ii_and_valid():
    values = defaults(npar.SCHEMA)
    config = npar.node_config(values)
    assert config == npar.NodeConfig(PlannerParams(), "ce", 0.0, 1.0)
    p = config.params
    assert (p.n_samples, p.n_clusters, p.efficiency_root, p.alpha, p.r_up, p.r_down, p.r_side) == \
        (150, 15, 3.0, 1.0, 1.5, 1.0, 1.0)
    assert (p.beta_e, p.beta_c, p.gamma_c) == (1.0, 10.0, 10.0)
    for d in npar.PLANNER_PARAMETERS:  # types follow the dataclass
        default = getattr(PlannerParams(), d.name)
        assert d.default == (list(default) if isinstance(default, tuple) else default), d.name


@pytest.mark.parametrize("name, valid", [
    ("learned_threshold", Range(0.0, 1.0, "()")),  # a probability
    ("cap_half_angle", Range(0.0, math.pi / 2, "(]")),
    ("min_inside_fraction", Range(0.0, 1.0, "[)")),
    ("rrt_quality_floor", Range(0.0, 1.0, "(]")),
    ("alpha", Range(0.0, math.inf, "()")),
    ("beta_c", Range(0.0, validation.MAX_WEIGHT, "[]")),  # the same bound as a request's weights
    ("rrt_timeout", Range(0.0, validation.MAX_TIMEOUT, "(]")),  # ... and its timeout
    ("default_timeout", Range(0.0, validation.MAX_TIMEOUT, "[]")),
    ("mouth_max_age", Range(0.0, math.inf, "[)")),
    ("n_samples", Range(1, 10_000, "[]")),
    ("shortcut_iterations", Range(0, 100_000, "[]")),
])
def test_ranges_are_the_real_ones(name, valid):
    assert find(npar.SCHEMA, name).range == valid


def test_choices():
    assert find(npar.SCHEMA, "default_method").choices == METHODS
    assert find(npar.SCHEMA, "sampler").choices == ("projection", "learned")


def test_max_rays_is_what_one_pybullet_ray_batch_returns():
    client = p.connect(p.DIRECT)
    try:
        n = npar.MAX_RAYS
        assert len(p.rayTestBatch([[0, 0, 0]] * n, [[0, 0, 1]] * n, physicsClientId=client)) == n
        assert len(p.rayTestBatch([[0, 0, 0]] * (n + 1), [[0, 0, 1]] * (n + 1), physicsClientId=client)) == n
    finally:
        p.disconnect(client)


@pytest.mark.parametrize("name, value, reason", [
    ("n_clusters", 1000, "n_clusters: 1000 exceeds n_samples 150"),
    ("alpha", 0.0, "alpha: must be in (0, inf), got 0.0"),
    ("learned_threshold", 1.0, "learned_threshold: must be in (0, 1), got 1.0"),
    ("cap_half_angle", 2.0, "cap_half_angle: must be in (0, 1.570796327] rad, got 2.0"),
    ("offset_min", [0.1, 0.0, 0.0], "offset_min/offset_max"),
    ("offset_max", [0.1, 0.0], "offset_max: need 3 values, got 2"),
    ("min_inside_fraction", 1.0, "min_inside_fraction: must be in [0, 1), got 1.0"),
    ("rrt_quality_floor", 0.0, "rrt_quality_floor: must be in (0, 1], got 0.0"),
    ("sampling_timeout", math.inf, "sampling_timeout: must be finite, got inf"),
    ("ray_grid_n", 200, "ray_grid_n * ray_grid_m: at most 16383 rays (one pybullet ray batch), got 200 x 100"),
    ("sampler", "mlp", "sampler: unknown 'mlp', expected one of projection, learned"),
    ("default_method", "fast", "default_method: unknown 'fast', expected one of ce, comfort, efficiency, "
                               "distance, fixed"),
    ("default_timeout", -1.0, "default_timeout: must be in [0, 300] s, got -1.0"),
    ("mouth_max_age", math.nan, "mouth_max_age: must be finite, got nan"),
])
def test_values_are_validated_with_a_reason(name, value, reason):
    values = defaults(npar.SCHEMA)
    values[name] = value
    if name == "ray_grid_n":
        values["ray_grid_m"] = 100
    with pytest.raises(ValueError) as err:
        npar.node_config(values)
    assert str(err.value).startswith(reason), str(err.value)


def test_descriptors_have_descriptions_ranges_and_units():
    for d in npar.SCHEMA:
        desc = descriptor(d)
        assert len(desc.description) > 10 and desc.description.startswith(d.description), d.name
        if d.unit:
            assert f"[{d.unit}]" in desc.description, d.name
        if d.type in ("int", "float"):
            assert d.range is not None, f"{d.name} has no range"
            (r,) = desc.integer_range or desc.floating_point_range
            assert r.from_value <= d.default <= r.to_value, d.name
            assert bool(desc.integer_range) == (d.type == "int"), d.name
    threshold = descriptor(find(npar.SCHEMA, "learned_threshold"))
    assert "in (0, 1)" in threshold.description and threshold.additional_constraints == "in (0, 1)"
    assert descriptor(find(npar.SCHEMA, "n_clusters")).additional_constraints == "in [1, 10000]; at most n_samples"


def test_config_file_is_the_generated_defaults():
    with open(CONFIG) as f:
        text = f.read()
    assert text == npar.config_yaml(), ("config/planner.yaml is stale: regenerate with "
                                        "python -m bite_transfer_planner.nodes.planner_node --print-config")
    assert yaml.safe_load(text)["planner"]["ros__parameters"] == defaults(npar.SCHEMA)
