"""The fake_hardware parameter schema (fake_hardware_params.py): its YAML, its configuration, and
the values it refuses."""

import os

import numpy as np
import pytest
from bite_transfer_control import fake_hardware_params as fp
from bite_transfer_control.sim.camera import DEFAULT_CAMERA
from bite_transfer_core.frames import DEFAULT_T_BASE_MOUTH
from bite_transfer_core.parameters import check, defaults

CONFIG = os.path.join(os.path.dirname(os.path.dirname(__file__)), "config", "fake_hardware.yaml")


def test_the_config_file_is_the_schema():
    with open(CONFIG) as f:
        text = f.read()
    assert text == fp.config_yaml(), ("config/fake_hardware.yaml is stale: regenerate with "
                                      "python -m bite_transfer_control.nodes.fake_hardware --print-config")


def test_the_defaults_build_the_default_scene():
    cfg = fp.build(defaults(fp.SCHEMA), use_sim_time=False)
    assert cfg.rates.physics == 1000.0 and cfg.rates.ft >= 500.0 and cfg.rates.state >= 100.0
    assert cfg.rates.camera >= 10.0
    assert np.allclose(cfg.person.T_base_mouth, DEFAULT_T_BASE_MOUTH, atol=1e-9)
    assert np.allclose(cfg.camera.T_base_camera, DEFAULT_CAMERA.T_base_camera, atol=1e-6)
    assert np.allclose(cfg.camera.K, DEFAULT_CAMERA.K)
    assert cfg.faults == fp.faults(defaults(fp.SCHEMA))
    assert not any((cfg.faults.ft_stop, cfg.faults.ft_freeze, cfg.faults.ft_nan, cfg.faults.ft_spike,
                    cfg.faults.ft_delay, cfg.faults.camera_drop)) and not any(cfg.faults.head_jerk)


@pytest.mark.parametrize("name, value, words", [
    ("ft_rate", 0.5, "ft_rate"),
    ("max_linear_speed", 0.0, "max_linear_speed"),
    ("mouth_width", 0.3, "mouth_width"),
    ("mouth_orientation", [0.0, 0.0, 0.0, 2.0], "unit quaternion"),
    ("food_type", "pizza", "food_type"),
    ("food_position_on_fork", [0.0, 0.0, 0.2], "within 0.05 m"),
    ("fault_camera_drop", 1.5, "fault_camera_drop"),
    ("fault_head_jerk", [0.0, 0.5, 0.0], "fault_head_jerk"),
    ("force_noise", float("nan"), "finite"),
])
def test_bad_values_are_refused_with_their_name(name, value, words):
    reason = check(fp.SCHEMA, name, value)
    assert reason is not None and words in reason


@pytest.mark.parametrize("changes, words", [
    ({"mouth_rate": 30.0}, "must divide physics_rate"),
    ({"ft_rate": 2000.0}, "above physics_rate"),
    ({"real_time_factor": 2.0}, "use_sim_time"),
])
def test_constraints_between_parameters(changes, words):
    values = defaults(fp.SCHEMA)
    values.update(changes)
    with pytest.raises(ValueError, match=words):
        fp.build(values, use_sim_time=False)


def test_faster_than_real_time_with_sim_time():
    values = defaults(fp.SCHEMA)
    values["real_time_factor"] = 0.0
    assert fp.build(values, use_sim_time=True).rates.real_time_factor == 0.0
