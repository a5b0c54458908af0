"""The F/T calibration file (calibration_store.py): round trip, atomic replacement, and every
kind of bad file read as "uncalibrated" with a reason, never an exception."""

import json
import math
import os

import numpy as np
import pytest
from bite_transfer_control import calibration_store as store
from bite_transfer_control.ft_compensation import FTCalibration

CAL = FTCalibration(0.0649, np.array([0.0, 0.0031, 0.0893]), np.array([0.35, -0.20, 0.55]),
                    np.array([0.012, -0.008, 0.004]), 0.0012, 3.1e-5, 8)


def good() -> dict:
    return store.to_dict(CAL, created=1.7e9)


def write(path, d) -> str:
    with open(path, "w") as f:
        f.write(d if isinstance(d, str) else json.dumps(d))
    return str(path)


def test_a_saved_calibration_loads_back_exactly(tmp_path):
    path = tmp_path / "sub" / "ft_calibration.json"  # the folder is made
    store.save(str(path), CAL, created=1.7e9)
    cal, reason = store.load(str(path))
    assert cal is not None, reason
    assert reason.startswith(f"loaded {path}")
    assert cal.mass == CAL.mass and cal.n_poses == 8
    for name in ("com", "force_bias", "torque_bias"):
        np.testing.assert_array_equal(getattr(cal, name), getattr(CAL, name))
    assert (cal.residual_force, cal.residual_torque) == (CAL.residual_force, CAL.residual_torque)
    d = json.loads(path.read_text())
    assert d["format"] == store.FORMAT and d["version"] == store.VERSION
    assert d["created"] == 1.7e9 and d["created_iso"] == "2023-11-14T22:13:20Z"
    stored, _ = store.load_stored(str(path))
    assert stored.created == 1.7e9


def test_the_home_folder_is_expanded(tmp_path, monkeypatch):
    monkeypatch.setenv("HOME", str(tmp_path))
    store.save("~/.ros/bite_transfer/ft_calibration.json", CAL)
    assert (tmp_path / ".ros" / "bite_transfer" / "ft_calibration.json").is_file()
    cal, _ = store.load("~/.ros/bite_transfer/ft_calibration.json")
    assert cal is not None and cal.mass == CAL.mass


def test_saving_replaces_the_file_whole_and_leaves_no_temporary_file(tmp_path):
    path = str(tmp_path / "cal.json")
    store.save(path, CAL)
    heavier = FTCalibration(0.1, CAL.com, CAL.force_bias, CAL.torque_bias, 0.001, 1e-5, 12)
    store.save(path, heavier)
    cal, _ = store.load(path)
    assert cal.mass == 0.1 and cal.n_poses == 12
    assert os.listdir(tmp_path) == ["cal.json"]


def test_a_failed_save_keeps_the_old_file(tmp_path):
    path = str(tmp_path / "cal.json")
    store.save(path, CAL)
    absurd = FTCalibration(5.0, CAL.com, CAL.force_bias, CAL.torque_bias, 0.001, 1e-5, 8)
    with pytest.raises(ValueError, match="mass"):
        store.save(path, absurd)
    (tmp_path / "file").write_text("x")
    with pytest.raises(OSError):
        store.save(str(tmp_path / "file" / "cal.json"), CAL)  # a file where the folder should be
    cal, _ = store.load(path)
    assert cal.mass == CAL.mass
    assert sorted(os.listdir(tmp_path)) == ["cal.json", "file"]


def _edit(**changes) -> dict:
    d = good()
    for k, v in changes.items():
        if v is None:
            d.pop(k)
        else:
            d[k] = v
    return d


@pytest.mark.parametrize("content, words", [
    ("", "not valid JSON"),
    ("{\"mass\": 0.06", "not valid JSON"),
    ("[1, 2, 3]", "not a JSON object"),
    (_edit(format="something/else"), "not an F/T calibration"),
    (_edit(version=2), "version 2"),
    (_edit(mass=None), "mass"),
    (_edit(mass="0.06"), "mass: expected a number"),
    (_edit(mass=True), "mass: expected a number"),
    (_edit(com=[0.0, 0.1]), "com: expected 3 numbers"),
    (_edit(force_bias=[0.0, "a", 0.0]), "force_bias: expected 3 numbers"),
    (_edit(n_poses=8.5), "n_poses"),
    (_edit(n_poses=2), "n_poses 2"),
    (_edit(created=None), "created"),
    (_edit(mass=2.5), "mass 2.5 kg is outside [0, 2] kg"),
    (_edit(mass=-0.01), "outside [0, 2] kg"),
    (_edit(com=[0.0, 0.4, 0.4]), "centre of mass"),
    (_edit(force_bias=[0.0, 0.0, 60.0]), "force bias"),
    (_edit(torque_bias=[-6.0, 0.0, 0.0]), "torque bias"),
    (_edit(residual_force=-1.0), "negative residual"),
    (json.dumps(good()).replace("0.0649", "NaN"), "NaN"),
    (json.dumps(good()).replace("0.35", "Infinity"), "NaN or infinite"),
    (json.dumps(good()).replace("1700000000.0", "NaN"), "created"),
])
def test_a_bad_file_means_uncalibrated_with_a_reason(tmp_path, content, words):
    path = write(tmp_path / "cal.json", content)
    cal, reason = store.load(path)
    assert cal is None
    assert words in reason and path in reason


def test_a_missing_or_unreadable_file_means_uncalibrated(tmp_path):
    cal, reason = store.load(str(tmp_path / "nothing.json"))
    assert cal is None and "no calibration file" in reason
    os.mkdir(tmp_path / "dir.json")
    cal, reason = store.load(str(tmp_path / "dir.json"))
    assert cal is None and "unreadable" in reason
    (tmp_path / "binary.json").write_bytes(b"\xff\xfe\x00garbage")
    cal, reason = store.load(str(tmp_path / "binary.json"))
    assert cal is None and "unreadable" in reason
    (tmp_path / "huge.json").write_text(" " * (store.MAX_FILE_SIZE + 1))
    cal, reason = store.load(str(tmp_path / "huge.json"))
    assert cal is None and "too large" in reason


def test_the_limits_are_the_documented_ones():
    assert (store.MAX_MASS, store.MAX_COM, store.MAX_FORCE_BIAS, store.MAX_TORQUE_BIAS) == (2.0, 0.5, 50.0, 5.0)
    edge = FTCalibration(2.0, np.array([0.5, 0.0, 0.0]), np.array([50.0, -50.0, 0.0]), np.array([5.0, 0.0, -5.0]),
                         0.0, 0.0, 3)
    assert store.check(edge) is None
    assert store.check(FTCalibration(math.nan, CAL.com, CAL.force_bias, CAL.torque_bias, 0.0, 0.0, 8)) is not None
