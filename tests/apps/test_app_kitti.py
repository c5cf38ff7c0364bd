"""``fusionmot kitti`` end to end on two real sequences, plus its config and output helpers."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from fusionmot.apps import kitti as app
from fusionmot.cli import main
from fusionmot.config import from_dict
from fusionmot.datasets.kitti import read_calib, read_seqmap, read_tracking_labels
from fusionmot.types import Track, TrackStatus


@pytest.fixture(scope="module")
def kitti(shared_data: Path) -> Path:
    return shared_data / "kitti"


@pytest.mark.shared_data
def test_cli_two_sequences_end_to_end(kitti: Path, tmp_path: Path, capsys) -> None:
    seqmap = tmp_path / "two.seqmap"
    seqmap.write_text("0000 empty 000000 000154\n0017 empty 000000 000145\n")
    out = tmp_path / "run"
    rc = main(["kitti", "--data", str(kitti), "--detector", "pointrcnn", "--split", str(seqmap),
               "--out", str(out), "--no-progress"])
    assert rc == 0
    printed = capsys.readouterr().out
    assert "FPS" in printed and "| Car |" in printed and "| Pedestrian |" in printed
    for seq, n in (("0000", 154), ("0017", 145)):
        rows = read_tracking_labels(out / "data" / f"{seq}.txt")  # 18-column result format
        assert rows and all(0 <= r.frame < n and r.score is not None for r in rows)
        assert {r.type for r in rows} <= {"Car", "Pedestrian"}
        # At most one row per (frame, id).
        assert len({(r.frame, r.track_id) for r in rows}) == len(rows)
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["evaluated_sequences"] == ["0000", "0017"]
    assert metrics["frames"] == 299 and metrics["tracker_fps"] > 0
    car, ped = metrics["metrics"]["car"], metrics["metrics"]["pedestrian"]
    # Sequence 0000 has 9 evaluated cars, tracked well by PointRCNN; 0017 has 9 pedestrians.
    # Measured 76.05 / 60.55 (deterministic; 57.70 before the cyclist suppression); the margin
    # leaves room for tuning, not for a regression of the kind a broken frame conversion or
    # association would cause.
    assert 72.0 < car["HOTA"] <= 100.0
    assert 52.0 < ped["HOTA"] <= 100.0
    assert car["IDSW"] <= 5
    assert (out / "metrics.md").read_text().startswith("| class | HOTA |")


@pytest.mark.slow  # two runs, one of them spawning two worker processes
@pytest.mark.shared_data
def test_workers_give_the_same_files_and_metrics(kitti: Path, tmp_path: Path, capsys) -> None:
    """``--workers 2`` tracks the sequences in two processes: the same result files, byte for
    byte, and the same metrics; the tracker time is still the time inside the tracker."""
    seqmap = tmp_path / "two.seqmap"
    seqmap.write_text("0000 empty 000000 000154\n0017 empty 000000 000145\n")
    metrics = {}
    for workers in (1, 2):
        out = tmp_path / f"w{workers}"
        assert main(["kitti", "--data", str(kitti), "--split", str(seqmap), "--out", str(out),
                     "--workers", str(workers), "--no-progress"]) == 0
        metrics[workers] = json.loads((out / "metrics.json").read_text())
    assert "summed over 2 workers" in capsys.readouterr().out
    for seq in ("0000", "0017"):
        one = (tmp_path / "w1" / "data" / f"{seq}.txt").read_bytes()
        assert one and one == (tmp_path / "w2" / "data" / f"{seq}.txt").read_bytes()
    assert metrics[1]["metrics"] == metrics[2]["metrics"]
    assert metrics[1]["rows"] == metrics[2]["rows"] and metrics[2]["workers"] == 2
    assert 0 < metrics[2]["tracker_seconds"] and metrics[2]["tracker_fps"] > 0
    with pytest.raises(ValueError, match="--workers must be an integer >= 1, got 0"):
        app.track_split(kitti, [("0000", 154)], "pointrcnn", *app.load_config(),
                        tmp_path / "w0", workers=0)


def test_one_tracker_tracks_all_classes_class_aware() -> None:
    tracker_cfg, _ = app.load_config()
    cfg = app.kitti_tracker_config(tracker_cfg, ("car", "pedestrian"), {"pedestrian": 0.5})
    assert cfg.class_aware_association and cfg.classes == ("car", "pedestrian")
    assert cfg.params("pedestrian").birth_min_score == 0.5
    assert cfg.params("car") == tracker_cfg.params("car")
    cars = app.kitti_tracker_config(tracker_cfg.replace(default_class="pedestrian"), ("car",))
    assert cars.classes == ("car",) and cars.default_class == "car"
    # A detection only updates a track of its own class: a pedestrian detected 1 m from a
    # car track starts its own track (class-agnostic, it updates the car's, which the votes
    # then turn into a pedestrian: one track).
    from fusionmot import CameraMeasurement, EgoMotion, Tracker

    def run(config):  # noqa: ANN001, ANN202
        tracker = Tracker(config)
        car = CameraMeasurement(10.0, 0.0, 0.0, "car", 0.99, dims=(4.0, 1.7, 1.5))
        ped = CameraMeasurement(11.0, 0.0, 0.0, "pedestrian", 0.99, dims=(0.8, 0.6, 1.7))
        tracker.step(0.0, EgoMotion(0.0, 0.0), camera=[car])
        tracker.step(0.1, EgoMotion(0.0, 0.0), camera=[ped])
        return sorted((t.cls, t.last_update) for t in tracker.step(0.2, EgoMotion(0.0, 0.0),
                                                                   camera=[ped]))

    assert run(cfg) == [("car", "none"), ("pedestrian", "camera")]
    assert run(cfg.replace(class_aware_association=False)) == [("pedestrian", "camera")]


@pytest.mark.shared_data
def test_cli_unlabelled_split_skips_evaluation(kitti: Path, tmp_path: Path, capsys) -> None:
    seqmap = tmp_path / "val1.seqmap"
    seqmap.write_text("0001 empty 000000 000447\n")
    out = tmp_path / "val"
    assert main(["kitti", "--data", str(kitti), "--detector", "pvrcnn", "--split", str(seqmap),
                 "--out", str(out), "--no-progress"]) == 0
    assert "evaluation skipped" in capsys.readouterr().out
    assert (out / "data" / "0001.txt").stat().st_size > 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["metrics"] == {} and metrics["evaluation"].startswith("skipped")


def test_split_names(kitti: Path, tmp_path: Path) -> None:
    seqs, name = app.resolve_split(kitti, "val")
    assert name == "val" and len(seqs) == 11 and seqs[0] == ("0001", 447)
    assert len(app.resolve_split(kitti, "all")[0]) == 21
    with pytest.raises(ValueError, match="--split must be one of"):
        app.resolve_split(kitti, "nope")


def test_config_loads_and_validates(tmp_path: Path) -> None:
    tracker_cfg, run_cfg = app.load_config()
    assert tracker_cfg.mode == "camera"
    assert set(run_cfg.detectors) == {"pointrcnn", "pvrcnn"}
    with pytest.raises(ValueError, match="unknown key"):
        from_dict(app.KittiRunConfig, {"bogus": 1})
    with pytest.raises(ValueError, match="box2d must be one of"):
        from_dict(app.KittiRunConfig, {"box2d": "nope"})
    with pytest.raises(ValueError, match="no value for class"):
        from_dict(app.KittiRunConfig, {"detectors": {"pointrcnn": {"min_score": {"car": 1}}}})
    with pytest.raises(ValueError, match="unknown detector"):
        from_dict(app.KittiRunConfig, {"detectors": {"yolo": {"min_score": {}}}})
    with pytest.raises(ValueError, match="blend_weight"):
        from_dict(app.KittiRunConfig, {"blend_weight": 1.5})
    with pytest.raises(ValueError, match="output_min_score.car"):
        from_dict(app.DetectorSettings, {"output_min_score": {"car": 2.0}})
    with pytest.raises(ValueError, match="box2d_width_scale.car"):
        from_dict(app.DetectorSettings, {"box2d_width_scale": {"car": 0.0}})
    with pytest.raises(ValueError, match="min_iou"):
        from_dict(app.KittiRunConfig, {"rrc2d": {"min_iou": 0.0}})
    bad = tmp_path / "bad.yaml"
    bad.write_text("tracker: {}\nlidar: {}\n")
    with pytest.raises(ValueError, match=r"unknown section\(s\) \['lidar'\]"):
        app.load_config(bad)


def test_match_2d_hungarian() -> None:
    tracks = np.array([[0, 0, 10, 10], [20, 0, 30, 10], [100, 100, 110, 110]], float)
    dets = np.array([[21, 0, 31, 10], [1, 0, 11, 10], [50, 50, 60, 60]], float)
    # IoU 9/11 = 0.818 for both true pairs; the third track and detection do not overlap.
    assert sorted(app.match_2d(tracks, dets, 0.5)) == [(0, 1), (1, 0)]
    assert app.match_2d(tracks, dets, 0.9) == []
    assert app.match_2d(tracks[:0], dets, 0.5) == []


def _track(track_id: int, x: float, updated: bool, box2d=None) -> Track:
    history = [True, True] + ([] if updated else [False])
    return Track(id=track_id, cls="car", state=np.array([x, 0.0, 0.0, 5.0, 0.0]),
                 covariance=np.eye(5), status=TrackStatus.CONFIRMED, history=history,
                 dims=(4.0, 1.7, 1.5), z=-0.2, score=0.9, box2d=box2d,
                 last_update="camera" if updated else "none")


@pytest.mark.shared_data
def test_tracks_to_rows(kitti: Path) -> None:
    calib = read_calib(kitti / "tracking" / "training" / "calib" / "0000.txt")
    seq = app.SequenceInput("0000", 3, calib, calib.camera_calib(), [], [], None)
    cfg = from_dict(app.KittiRunConfig, {"box2d": "detection"})
    tracks = [_track(1, 15.0, True, box2d=(1.0, 2.0, 3.0, 40.0)), _track(2, 25.0, False),
              _track(3, -10.0, True)]  # the third is behind the camera
    rows = app.tracks_to_rows(0, tracks, seq, cfg)
    assert [r.track_id for r in rows] == [1]  # coasting track 2 is not written at max_age 0
    assert rows[0].bbox == (1.0, 2.0, 3.0, 40.0) and rows[0].type == "Car"
    assert rows[0].z == pytest.approx(15.0 - 1.09, abs=0.1)  # 15 m ahead of the IMU, in cam z
    aged = from_dict(app.KittiRunConfig, {"output_max_age": 1, "box2d": "projection"})
    rows = app.tracks_to_rows(0, tracks, seq, aged)
    assert [r.track_id for r in rows] == [1, 2]
    projected = calib.camera_calib().box_to_image(app.track_box(tracks[0], aged))
    np.testing.assert_allclose(rows[0].bbox, projected)
    blend = from_dict(app.KittiRunConfig, {"box2d": "blend", "blend_weight": 0.25})
    rows = app.tracks_to_rows(0, tracks, seq, blend)
    np.testing.assert_allclose(rows[0].bbox, 0.25 * np.array([1.0, 2.0, 3.0, 40.0])
                               + 0.75 * projected)
    # A per-detector width scale narrows the written box about its centre.
    narrow = app.SequenceInput("0000", 3, calib, calib.camera_calib(), [], [], None,
                               {"car": 0.5})
    rows = app.tracks_to_rows(0, tracks, narrow, cfg)
    assert rows[0].bbox == (1.5, 2.0, 2.5, 40.0)
    # Tracks whose smoothed score is below the detector's output threshold are not written.
    strict = app.SequenceInput("0000", 3, calib, calib.camera_calib(), [], [], None, {}, {},
                               {"car": 0.95})
    assert app.tracks_to_rows(0, tracks, strict, cfg) == []
    # RRC fusion: a coasting track confirmed by an overlapping 2D box is written with that box.
    box = calib.camera_calib().box_to_image(app.track_box(tracks[1], cfg))
    det = app.Detection2D(frame=0, cls="car", bbox=tuple(box + [2, 1, 2, 1]), score=0.9)
    with_2d = app.SequenceInput("0000", 3, calib, calib.camera_calib(), [], [], [[det]])
    rows = app.tracks_to_rows(0, tracks, with_2d, cfg)
    assert [r.track_id for r in rows] == [1, 2] and rows[1].bbox == det.bbox


@pytest.mark.shared_data
def test_load_sequence_filters_and_converts(kitti: Path) -> None:
    _, cfg = app.load_config()
    n = dict(read_seqmap(kitti / "seqmaps" / "train.seqmap"))["0000"]
    seq = app.load_sequence(kitti, "0000", n, "pointrcnn", cfg)
    assert len(seq.ego) == n == len(seq.measurements)
    ms = [m for frame in seq.measurements for m in frame]
    assert ms and all(0.0 <= m.score <= 1.0 and m.dims is not None for m in ms)
    assert {m.cls for m in ms} == {"car", "pedestrian"}
    with pytest.raises(ValueError, match="seqmap says 10"):
        app.load_sequence(kitti, "0000", 10, "pointrcnn", cfg)
    with pytest.raises(ValueError, match="detector must be one of"):
        app.load_sequence(kitti, "0000", n, "yolo", cfg)


@pytest.mark.shared_data
def test_rrc2d_stream_adds_confirmed_rows(kitti: Path) -> None:
    """With the RRC stream, coasting tracks confirmed in the image are written (and, with
    keep_alive, reported to the tracker), so there are at least as many rows."""
    import dataclasses

    tracker_cfg, cfg = app.load_config()
    cfg = dataclasses.replace(cfg, rrc2d=dataclasses.replace(cfg.rrc2d, keep_alive=True))
    plain = app.track_sequence(app.load_sequence(kitti, "0000", 154, "pointrcnn", cfg),
                               tracker_cfg, cfg)
    seq2d = app.load_sequence(kitti, "0000", 154, "pointrcnn", cfg, use_2d=True)
    assert seq2d.detections2d is not None and sum(map(len, seq2d.detections2d)) > 100
    fused = app.track_sequence(seq2d, tracker_cfg, cfg)
    assert len(fused.rows) > len(plain.rows)
    assert plain.step_seconds > 0 and fused.n_frames == 154


def test_cli_bad_input_is_a_clean_error(tmp_path: Path, capsys) -> None:
    assert main(["kitti", "--data", str(tmp_path), "--split", "train", "--out",
                 str(tmp_path / "o"), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("fusionmot kitti: error:") and "train.seqmap" in err


@pytest.mark.shared_data
def test_the_example_writes_what_the_command_writes(
    kitti: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys
) -> None:
    """``examples/kitti_sequence.py`` spells out the loop of ``fusionmot kitti``: on one
    sequence it writes the same file, byte for byte."""
    import runpy

    seqmap = tmp_path / "one.seqmap"
    seqmap.write_text("0003 empty 000000 000144\n")
    assert main(["kitti", "--data", str(kitti), "--split", str(seqmap), "--out",
                 str(tmp_path / "cli"), "--no-progress"]) == 0
    example = Path(__file__).resolve().parents[2] / "examples" / "kitti_sequence.py"
    monkeypatch.setattr("sys.argv", [str(example), "--data", str(kitti), "--seq", "0003",
                                     "--out", str(tmp_path / "example")])
    runpy.run_path(str(example), run_name="__main__")
    assert "| Car |" in capsys.readouterr().out
    written = (tmp_path / "example" / "data" / "0003.txt").read_bytes()
    assert written and written == (tmp_path / "cli" / "data" / "0003.txt").read_bytes()
