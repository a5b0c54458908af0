"""The admittance_controller parameter schema (admittance_params.py): its YAML, the configuration it
builds, and the values it refuses."""

import os

import pytest
from bite_transfer_control import admittance_params as ap
from bite_transfer_control.admittance import AdmittanceParams
from bite_transfer_core.parameters import check, defaults

CONFIG = os.path.join(os.path.dirname(os.path.dirname(__file__)), "config", "admittance_controller.yaml")


def test_the_config_file_is_the_schema():
    with open(CONFIG) as f:
        text = f.read()
    assert text == ap.config_yaml(), ("config/admittance_controller.yaml is stale: regenerate with "
                                      "python -m bite_transfer_control.nodes.admittance_controller --print-config")


def test_the_defaults_are_the_librarys_and_the_issues():
    cfg = ap.build(defaults(ap.SCHEMA))
    assert cfg.filter == AdmittanceParams()
    assert cfg.filter.force_threshold == 0.25  # the paper's F_th
    assert (cfg.nominal_timeout, cfg.watchdog_timeout, cfg.force_timeout) == (0.05, 0.05, 0.02)
    assert set(ap.FILTER_NAMES) == set(AdmittanceParams.__dataclass_fields__)


def test_every_parameter_has_a_description_and_a_range():
    for d in ap.SCHEMA:
        assert d.description and d.range is not None and d.type == "float", d.name


@pytest.mark.parametrize("name, value, words", [
    ("kp", -0.1, "kp: must be in [0, 1]"),
    ("ki", 11.0, "ki"),
    ("kd", float("nan"), "finite"),
    ("force_threshold", 6.0, "force_threshold"),
    ("max_speed", 0.0, "max_speed"),
    ("integral_limit", -1.0, "integral_limit"),
    ("derivative_tau", 2.0, "derivative_tau"),
    ("nominal_timeout", 0.0, "nominal_timeout"),
    ("watchdog_timeout", 1.5, "watchdog_timeout"),
    ("force_timeout", "soon", "force_timeout"),
    ("max_dt", 0.0, "max_dt"),
])
def test_bad_values_are_refused_with_their_name(name, value, words):
    reason = check(ap.SCHEMA, name, value)
    assert reason is not None and words in reason


def test_all_gains_zero_is_refused_by_the_configuration():
    values = defaults(ap.SCHEMA)
    values.update(kp=0.0, ki=0.0, kd=0.0)
    with pytest.raises(ValueError, match="at least one gain"):
        ap.build(values)
