"""The watchdog parameter schema (watchdog_params.py): its YAML, the limits it builds, and the values
it refuses."""

import os

import pytest
from bite_transfer_control import watchdog_params as wp
from bite_transfer_control.watchdog import WatchdogParams
from bite_transfer_core.parameters import check, defaults

CONFIG = os.path.join(os.path.dirname(os.path.dirname(__file__)), "config", "watchdog.yaml")


def test_the_config_file_is_the_schema():
    with open(CONFIG) as f:
        text = f.read()
    assert text == wp.config_yaml(), ("config/watchdog.yaml is stale: regenerate with "
                                      "python -m bite_transfer_control.nodes.watchdog --print-config")


def test_the_defaults_are_the_librarys_and_the_issues():
    values = defaults(wp.SCHEMA)
    assert wp.build(values) == WatchdogParams()
    assert values["rate"] == 200.0 and values["max_force"] == 3.0 and values["ft_timeout"] == 0.05
    assert set(wp.LIMIT_NAMES) == set(WatchdogParams.__dataclass_fields__)


def test_every_parameter_has_a_description_a_unit_or_range_and_the_rate_is_read_only():
    for d in wp.SCHEMA:
        assert d.description and d.range is not None, d.name
    assert [d.name for d in wp.SCHEMA if d.read_only] == ["rate"]


@pytest.mark.parametrize("name, value, words", [
    ("rate", 50.0, "rate: must be in [100, 1000]"),
    ("max_force", 0.0, "max_force"),
    ("max_force", float("inf"), "finite"),
    ("max_torque", -0.1, "max_torque"),
    ("warn_fraction", 1.0, "warn_fraction"),
    ("ft_timeout", 0.001, "ft_timeout"),
    ("mouth_timeout", 0.0, "mouth_timeout"),
    ("max_linear_speed", 2.0, "max_linear_speed"),
    ("max_angular_speed", "fast", "max_angular_speed"),
    ("cmd_timeout", float("nan"), "finite"),
])
def test_bad_values_are_refused_with_their_name(name, value, words):
    reason = check(wp.SCHEMA, name, value)
    assert reason is not None and words in reason
