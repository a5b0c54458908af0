"""The mouth tracker's per-frame logic (mouth_tracking.MouthTracker, node-free) on the fake hardware's
renders, and the two perception nodes' parameter schemas (the reasons they give, their config files).

What a consumer is told (issue 12, point 7): a good frame is a detection stamped with the frame; a
stale frame, no face, or a mouth outside the depth range is ``detected = false`` carrying the last
good estimate's pose and stamp; one dropped frame is bridged by the filter's prediction, a longer
silence is left silent (the QoS deadline tells it).
"""

from __future__ import annotations

import math
import os

import numpy as np
import pytest
from bite_transfer_control.sim.camera import DEFAULT_CAMERA as CAM
from bite_transfer_control.sim.scene_render import SceneRenderer, default_snapshot
from bite_transfer_core.frames import DEFAULT_T_BASE_MOUTH
from bite_transfer_core.parameters import check, defaults
from bite_transfer_perception import food_perception_params as fpp
from bite_transfer_perception import mouth_tracker_params as mtp
from bite_transfer_perception.mouth_tracking import MouthTracker, TrackerConfig

pytestmark = pytest.mark.filterwarnings("ignore:SymbolDatabase.GetPrototype:UserWarning")
CONFIG_DIR = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "config")
PERIOD = 0.1  # [s] the camera at 10 Hz


@pytest.fixture(scope="module")
def frames():
    """Renders of the default scene with the head moving 1 cm per frame along mouth +x, and the truth."""
    out = []
    with SceneRenderer(CAM) as r:
        for k in range(6):
            t = DEFAULT_T_BASE_MOUTH.copy()
            t[:3, 3] += DEFAULT_T_BASE_MOUTH[:3, 0] * 0.01 * k
            rgb, depth = r.render(default_snapshot("carrot", T_base_mouth=t, robot=r.robot))
            out.append((rgb, depth, t))
    return out


@pytest.fixture
def tracker():
    t = MouthTracker(TrackerConfig(T_base_camera=CAM.T_base_camera, mouth_width=0.05, mouth_height=0.04))
    yield t
    t.close()


def test_good_frames_are_detections_within_a_centimetre(tracker, frames):
    for k, (rgb, depth, truth) in enumerate(frames):
        rep = tracker.process(10.0 + k * PERIOD, rgb, depth, CAM.K, now=10.05 + k * PERIOD)
        assert rep.detected, rep.reason
        assert rep.stamp == pytest.approx(10.0 + k * PERIOD)
        assert np.linalg.norm(rep.T_base_mouth[:3, 3] - truth[:3, 3]) < 0.01
        assert math.degrees(math.acos(min(1.0, rep.T_base_mouth[:3, 2] @ truth[:3, 2]))) < 10.0
        assert (rep.width, rep.height) == (0.05, 0.04)
        assert set(rep.timings) == {"landmarks", "total"}


def test_a_stale_frame_is_not_detected_and_keeps_the_last_stamp(tracker, frames):
    rgb, depth, _ = frames[0]
    good = tracker.process(10.0, rgb, depth, CAM.K, now=10.05)
    stale = tracker.process(10.1, rgb, depth, CAM.K, now=11.0)
    assert good.detected and not stale.detected
    assert "stale frame: stamped 0.90 s ago" in stale.reason
    assert stale.stamp == good.stamp
    np.testing.assert_allclose(stale.T_base_mouth, good.T_base_mouth)


def test_with_an_occlusion_bridge_a_stale_frame_is_bridged(frames):
    rgb, depth, _ = frames[0]
    t = MouthTracker(TrackerConfig(T_base_camera=CAM.T_base_camera, occlusion_bridge=2.0, camera_rate=5.0))
    try:
        good = t.process(10.0, rgb, depth, CAM.K, now=10.05)
        stale = t.process(10.2, rgb, depth, CAM.K, now=11.5)
        assert good.detected and stale.detected and stale.bridged
        assert "stale frame: stamped 1.30 s ago" in stale.reason and stale.stamp == pytest.approx(10.2)
        np.testing.assert_allclose(stale.T_base_mouth[:3, 3], good.T_base_mouth[:3, 3], atol=1e-3)
        late = t.process(12.5, rgb, depth, CAM.K, now=14.0)   # 2.5 s after the last good one: lost
        assert not late.detected and "stale frame" in late.reason
    finally:
        t.close()


def test_no_face_and_a_mouth_out_of_range_are_not_detected(frames):
    rgb, depth, _ = frames[0]
    near = MouthTracker(TrackerConfig(T_base_camera=CAM.T_base_camera, depth_range=(0.2, 0.4)))
    try:
        rep = near.process(1.0, rgb, depth, CAM.K, now=1.0)
        assert not rep.detected and "outside the depth range" in rep.reason
        assert rep.T_base_mouth is None and math.isnan(rep.stamp)  # no good estimate yet
        blank = near.process(1.1, np.full_like(rgb, 200), depth, CAM.K, now=1.1)
        assert not blank.detected and blank.reason == "no face in the image"
    finally:
        near.close()


def test_one_dropped_frame_is_bridged_then_silence(tracker, frames):
    for k in range(3):
        rgb, depth, _ = frames[k]
        tracker.process(k * PERIOD, rgb, depth, CAM.K, now=k * PERIOD + 0.02)
    now = 2 * PERIOD + 0.02
    assert not tracker.overdue(now + 1.4 * PERIOD)
    assert tracker.overdue(now + 1.6 * PERIOD)
    bridge = tracker.missed(now + 1.6 * PERIOD)
    assert bridge.detected and bridge.bridged and bridge.stamp == pytest.approx(3 * PERIOD)
    truth = frames[3][2]
    assert np.linalg.norm(bridge.T_base_mouth[:3, 3] - truth[:3, 3]) < 0.01  # the prediction of the moving head
    assert not tracker.overdue(now + 2.0 * PERIOD) and tracker.overdue(now + 2.7 * PERIOD)
    assert tracker.missed(now + 2.7 * PERIOD) is None  # a second missing frame: nothing, until a frame comes
    assert not tracker.overdue(now + 10.0)
    rgb, depth, _ = frames[4]
    assert tracker.process(4 * PERIOD, rgb, depth, CAM.K, now=4 * PERIOD + 0.02).detected


def test_tracker_config_bounds():
    with pytest.raises(ValueError, match="mouth_width"):
        TrackerConfig(T_base_camera=np.eye(4), mouth_width=0.5)
    with pytest.raises(ValueError, match="depth_range"):
        TrackerConfig(T_base_camera=np.eye(4), depth_range=(1.0, 0.5))
    with pytest.raises(ValueError, match="T_base_camera"):
        TrackerConfig(T_base_camera=np.full((4, 4), np.nan))


# --- the nodes' parameter schemas ------------------------------------------------------------
@pytest.mark.parametrize("schema", [fpp.SCHEMA, mtp.SCHEMA], ids=["food_perception", "mouth_tracker"])
def test_defaults_are_valid(schema):
    for name, value in defaults(schema).items():
        assert check(schema, name, value) is None, name


@pytest.mark.parametrize("schema, name, value, reason", [
    (mtp.SCHEMA, "camera_orientation", [0.0, 0.0, 0.0, 2.0], "camera_orientation: must be a unit quaternion"),
    (mtp.SCHEMA, "mouth_width", 0.0, "mouth_width: must be in (0, 0.2] m"),
    (mtp.SCHEMA, "open_ratio", 1.0, "open_ratio: must be in (0, 1)"),
    (mtp.SCHEMA, "camera_rate", 500.0, "camera_rate: must be in [0.5, 120] Hz"),
    (fpp.SCHEMA, "camera_position", [9.0, 0.0, 0.0], "camera_position[0]: must be in [-5, 5] m"),
    (fpp.SCHEMA, "num_views", 13, "num_views: must be in [1, 12]"),
    (fpp.SCHEMA, "view_angular_speed", 2.0, "view_angular_speed: must be in [0.05, 1] rad/s"),
    (fpp.SCHEMA, "food_density", 50.0, "food_density: must be in [100, 3000] kg/m^3"),
])
def test_reasons_name_the_problem(schema, name, value, reason):
    assert check(schema, name, value).startswith(reason)


def test_constraints_between_parameters_are_refused_by_build(tmp_path):
    values = defaults(mtp.SCHEMA)
    with pytest.raises(ValueError, match="max_depth: must be greater than min_depth"):
        mtp.build({**values, "min_depth": 1.0, "max_depth": 0.5})
    with pytest.raises(ValueError, match="cannot read"):
        fpp.build({**defaults(fpp.SCHEMA), "food_colours_file": str(tmp_path / "none.yaml")})


@pytest.mark.parametrize("module, name", [(fpp, "food_perception"), (mtp, "mouth_tracker")])
def test_config_files_are_the_generated_defaults(module, name):
    with open(os.path.join(CONFIG_DIR, f"{name}.yaml")) as f:
        assert f.read() == module.config_yaml(), (f"config/{name}.yaml is stale: regenerate with python -m "
                                                  f"bite_transfer_perception.nodes.{name} --print-config")


def test_the_colour_file_is_the_generated_defaults():
    from bite_transfer_perception.food_segmentation import food_colours_yaml

    with open(os.path.join(CONFIG_DIR, "food_colours.yaml")) as f:
        assert f.read() == food_colours_yaml()
