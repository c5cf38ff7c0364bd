"""RecordingConfig from a YAML ``recording:`` section."""

from __future__ import annotations

import pytest

from fusionmot.io import RecordingConfig, load_recording_config


def test_yaml_section(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text(
        "tracker: {}\n"
        "recording:\n"
        "  lidar: /velodyne_points\n"
        "  camera: null\n"
        "  base_frame: ego\n"
        "  class_map: {Car: car, 1: pedestrian}\n"
        "  ignore_classes: [Traffic_Light]\n"
        "  reorder_window: 1\n"
    )
    cfg = load_recording_config(path)
    assert cfg.lidar == "/velodyne_points" and cfg.camera is None and cfg.odom == "auto"
    assert cfg.base_frame == "ego"
    assert cfg.class_map == {"car": "car", "1": "pedestrian"}
    assert cfg.ignore_classes == ("traffic_light",)
    assert cfg.reorder_window == 1.0 and isinstance(cfg.reorder_window, float)
    (tmp_path / "empty.yaml").write_text("tracker: {}\n")
    assert load_recording_config(tmp_path / "empty.yaml") == RecordingConfig()


def test_unknown_key_is_an_error():
    with pytest.raises(ValueError, match=r"recording: unknown key\(s\) \['lidar_topic'\]"):
        RecordingConfig.from_mapping({"lidar_topic": "/x"})


@pytest.mark.parametrize("kw, match", [
    ({"unknown_class": "skip"}, "unknown_class must be one of"),
    ({"late_messages": "ignore"}, "late_messages must be one of"),
    ({"stamp_source": "bag"}, "stamp_source must be one of"),
    ({"rectify": True}, "rectify must be one of"),
    ({"reorder_window": -1}, "reorder_window must be a number of seconds >= 0"),
    ({"lidar": ""}, "lidar must be a topic name"),
    ({"base_frame": ""}, "base_frame must be a non-empty str"),
    ({"class_map": {"Car": "Car"}}, "must be a lower-case fusionmot class"),
    ({"class_map": {"Car": "car", "car": "van"}}, "maps 'car' .* to both"),
    ({"class_map": {"car": "car"}, "ignore_classes": ("Car",)}, "both in class_map and"),
    ({"ignore_classes": "sign"}, "ignore_classes must be a list"),
])
def test_bad_values(kw, match):
    with pytest.raises(ValueError, match=match):
        RecordingConfig(**kw)
