"""Public API of the tracker: imports, the contract fields, config loading."""

from __future__ import annotations

import numpy as np
import pytest

from fusionmot import CameraMeasurement, EgoMotion, LidarMeasurement, Track, Tracker, TrackerConfig
from fusionmot.config import CONFIG_DIR
from fusionmot.types import TrackStatus


def _frame(tracker: Tracker, t: float, x: float) -> list[Track]:
    return tracker.step(
        t,
        EgoMotion(v=8.0, omega=0.0),
        # dead ahead, the LiDAR centroid lies on the rear face, l/2 = 2.25 m before the centre
        lidar=[LidarMeasurement(x - 2.25, 0.0)],
        camera=[CameraMeasurement(x + 0.1, 0.1, 0.05, "car", 0.9, box2d=(1, 2, 3, 4))],
    )


def test_single_object_confirms_and_converges():
    tracker = Tracker(TrackerConfig())
    out = []
    for k in range(30):
        t = 0.1 * k
        out = _frame(tracker, t, 20.0 + (5.0 - 8.0) * t)
    assert len(out) == 1
    trk = out[0]
    assert trk.id == 1 and trk.cls == "car" and trk.status is TrackStatus.CONFIRMED
    assert trk.state.shape == (5,) and trk.covariance.shape == (5, 5)
    # object moves at 5 m/s along ego x while the ego drives 8 m/s
    assert trk.state[3] == pytest.approx(5.0, abs=0.1)
    assert trk.last_update == "fused"
    assert trk.camera_index == 0 and trk.lidar_index == 0
    assert trk.box2d == (1.0, 2.0, 3.0, 4.0)
    assert trk.age == 29 and trk.hits == 30 and all(trk.history)


def test_first_frame_gives_tentative_birth_only():
    tracker = Tracker()
    assert _frame(tracker, 0.0, 10.0) == []
    assert len(tracker.tracks) == 1
    trk = tracker.tracks[0]
    assert trk.status is TrackStatus.TENTATIVE and trk.last_update == "birth"
    assert _frame(tracker, 0.1, 9.7)[0].id == trk.id
    tracker.reset()
    assert tracker.tracks == [] and tracker.time is None
    _frame(tracker, 0.0, 10.0)
    assert tracker.tracks[0].id == 1


def test_include_tentative():
    tracker = Tracker()
    assert len(_frame(tracker, 0.0, 10.0)) == 0
    tracker.reset()
    out = tracker.step(
        0.0,
        EgoMotion(0.0, 0.0),
        lidar=[LidarMeasurement(5.0, 0.0)],
        camera=[CameraMeasurement(5.0, 0.0, 0.0, "pedestrian")],
        include_tentative=True,
    )
    assert [trk.cls for trk in out] == ["pedestrian"]


def test_default_yaml_equals_builtin_defaults():
    assert TrackerConfig.from_yaml(CONFIG_DIR / "default.yaml") == TrackerConfig()
    assert TrackerConfig.from_yaml(CONFIG_DIR / "camera_only.yaml").mode == "camera"
    assert TrackerConfig.from_yaml(CONFIG_DIR / "lidar_only.yaml").mode == "lidar"


def test_yaml_other_sections_ignored_and_partial_per_class(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text(
        "lidar: {anything: 1}\ncamera: {x: 2}\n"
        "tracker:\n  mode: lidar\n  per_class:\n    pedestrian: {sigma_accel: 0.7}\n"
    )
    cfg = TrackerConfig.from_yaml(path)
    assert cfg.mode == "lidar"
    assert cfg.per_class["pedestrian"].sigma_accel == 0.7
    # the rest of the pedestrian entry keeps the pedestrian defaults, not the generic ones
    default_ped = TrackerConfig().per_class["pedestrian"]
    assert cfg.per_class["pedestrian"].lidar_sigma == default_ped.lidar_sigma
    flat = tmp_path / "flat.yaml"
    flat.write_text("mode: camera\n")
    assert TrackerConfig.from_yaml(flat).mode == "camera"


def test_config_round_trip():
    cfg = TrackerConfig(mode="camera", ego_sigma_v=0.0)
    assert TrackerConfig.from_mapping(cfg.to_mapping()) == cfg


def test_state_is_a_copy_not_shared():
    tracker = Tracker()
    _frame(tracker, 0.0, 10.0)
    trk = tracker.tracks[0]
    before = trk.state.copy()
    _frame(tracker, 0.1, 9.7)
    assert not np.shares_memory(before, trk.state)


def test_history_is_bounded_by_the_longest_mn_window():
    cfg = TrackerConfig()
    tracker = Tracker(cfg)
    windows = [max(p.confirm_window, p.delete_window) for p in cfg.per_class.values()]
    assert tracker.history_length == max(windows) == 10
    for k in range(40):
        t = 0.1 * k
        _frame(tracker, t, 20.0 + (5.0 - 8.0) * t)
    (trk,) = tracker.tracks
    assert trk.age == 39 and trk.hits == 40
    assert trk.history == [True] * tracker.history_length
    # misses after the bound still delete by the last-N_e rule (M_e=2 of N_e=10 for cars)
    p = cfg.params("car")
    for k in range(40, 40 + p.delete_window - p.delete_hits):
        tracker.step(0.1 * k, EgoMotion(v=8.0, omega=0.0))
        (trk,) = tracker.tracks
        assert len(trk.history) == tracker.history_length
        assert trk.status is TrackStatus.CONFIRMED
    tracker.step(0.1 * (40 + p.delete_window - p.delete_hits), EgoMotion(v=8.0, omega=0.0))
    assert tracker.tracks == [] and tracker.last_report.deleted == [trk.id]
