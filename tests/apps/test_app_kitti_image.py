"""``fusionmot kitti``: class suppression of the 3D detector and image-only tracks of the RRC
2D detector (:class:`fusionmot.apps.kitti.ImageTracks`)."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from fusionmot.apps import kitti as app
from fusionmot.datasets.kitti import Detection2D, KittiDetection, KittiResult
from fusionmot.geometry import CameraCalib

FX, CX, CY = 700.0, 600.0, 180.0
# ego x forward, y left, z up -> camera x right, y down, z forward
T_CAM_EGO = np.array([[0, -1, 0, 0], [0, 0, -1, 0], [1, 0, 0, 0], [0, 0, 0, 1]], float)
CAMERA = CameraCalib(P=np.array([[FX, 0, CX, 0], [0, FX, CY, 0], [0, 0, 1, 0]], float),
                     T_cam_ego=T_CAM_EGO, width=1242, height=375)


def _u_after_turn(u: float, dtheta: float, depth: float = 20.0) -> float:
    """Pixel column of the point seen at column ``u`` (at ``depth`` m) after the ego turns
    CCW by ``dtheta``: back-project, rotate the point by -dtheta about the ego's z axis (the
    world stays, the ego turns), project with P."""
    p_cam = np.array([(u - CX) / FX * depth, 1.0, depth])  # any height: u ignores it
    p_ego = np.linalg.inv(T_CAM_EGO) @ np.append(p_cam, 1.0)
    c, s = math.cos(-dtheta), math.sin(-dtheta)
    q = np.array([c * p_ego[0] - s * p_ego[1], s * p_ego[0] + c * p_ego[1], p_ego[2], 1.0])
    uvw = CAMERA.P @ (T_CAM_EGO @ q)
    return float(uvw[0] / uvw[2])


def test_yaw_warp_is_the_pinhole_projection_of_the_turned_point() -> None:
    box = np.array([[110.0, 150.0, 210.0, 250.0], [900.0, 160.0, 1000.0, 200.0]])
    for dtheta in (0.2, -0.05, 0.0):
        got = app.yaw_warp(box, dtheta, CAMERA)
        want = box.copy()
        for i in range(2):
            want[i, 0] = _u_after_turn(box[i, 0], dtheta)
            want[i, 2] = _u_after_turn(box[i, 2], dtheta)
        np.testing.assert_allclose(got, want, atol=1e-9)
    # a left turn moves everything right (by fx * dtheta at the centre column: 14 px)
    np.testing.assert_allclose(app.yaw_warp(np.array([CX, 0, CX, 1]), 0.02, CAMERA)[[0, 2]],
                               CX + FX * math.tan(0.02), atol=1e-9)
    assert app.yaw_warp(box, 0.2, CAMERA)[0, 0] == pytest.approx(
        CX - FX * math.tan(math.atan((CX - 110.0) / FX) - 0.2))  # 295.15 px
    with pytest.raises(ValueError, match="dtheta must be finite"):
        app.yaw_warp(box, float("nan"), CAMERA)
    with pytest.raises(ValueError, match=r"shape \(\.\.\., 4\)"):
        app.yaw_warp(np.zeros(3), 0.1, CAMERA)


def _det(cls: str, bbox: tuple[float, float, float, float], score: float) -> KittiDetection:
    return KittiDetection(0, cls, bbox, score, 1.7, 0.6, 0.8, 0.0, 1.6, 10.0, 0.0, 0.0)


def test_suppressed_by_a_stronger_overlapping_detection_of_another_class() -> None:
    ped = _det("pedestrian", (100.0, 100.0, 150.0, 200.0), 2.0)
    # 45 x 100 px shared of a 55 x 100 px union: IoU 0.818
    strong = _det("cyclist", (105.0, 100.0, 155.0, 200.0), 3.0)
    weak = _det("cyclist", (105.0, 100.0, 155.0, 200.0), 1.0)
    far = _det("cyclist", (300.0, 100.0, 350.0, 200.0), 5.0)
    assert app._suppressed(ped, [strong], 0.5)
    assert app._suppressed(ped, [far, weak, strong], 0.8)
    assert not app._suppressed(ped, [strong], 0.85)  # 0.818 < 0.85
    assert not app._suppressed(ped, [weak], 0.5)  # the pedestrian is the more confident
    assert not app._suppressed(ped, [far], 0.5)
    assert not app._suppressed(ped, [], 0.5)


def test_new_settings_are_validated() -> None:
    with pytest.raises(ValueError, match="suppressed_by: unknown class 'bus'"):
        app.DetectorSettings(suppressed_by={"pedestrian": ("bus",)})
    with pytest.raises(ValueError, match="suppressed_by.pedestrian lists the class itself"):
        app.DetectorSettings(suppressed_by={"pedestrian": ("pedestrian",)})
    with pytest.raises(ValueError, match=r"suppress_iou must be in \(0, 1\], got 0.0"):
        app.DetectorSettings(suppress_iou=0.0)
    with pytest.raises(ValueError, match="image_max_age must be an int >= 1, got 0"):
        app.Rrc2dSettings(image_max_age=0)
    with pytest.raises(ValueError, match="image_max_age must be an int >= 1, got True"):
        app.Rrc2dSettings(image_max_age=True)
    with pytest.raises(ValueError, match=r"image_min_iou must be in \(0, 1\], got 1.5"):
        app.Rrc2dSettings(image_min_iou=1.5)
    with pytest.raises(ValueError, match="image_classes: unknown class 'truck'"):
        app.Rrc2dSettings(image_classes=("truck",))
    with pytest.raises(ValueError, match=r"image_min_score.car must be in \[0, 1\], got 1.5"):
        app.Rrc2dSettings(image_min_score={"car": 1.5})
    images = app.ImageTracks(app.Rrc2dSettings(image_classes=("car",)), CAMERA)
    images.step(3, [], [])
    with pytest.raises(ValueError, match="frame must be an int > 3"):
        images.step(3, [], [])
    with pytest.raises(ValueError, match="heading must be finite"):
        images.step(4, [], [], heading=float("inf"))


def _row(frame: int, tid: int, bbox: tuple[float, ...], ktype: str = "Car") -> KittiResult:
    return KittiResult(frame, tid, ktype, tuple(bbox), 1.5, 1.6, 3.9, 2.0, 1.6, 25.0, 0.1, 0.9)


def _box(cls: str, bbox: tuple[float, ...], score: float) -> Detection2D:
    return Detection2D(0, cls, tuple(bbox), score)


def test_image_only_track_is_born_continued_and_handed_to_a_3d_track() -> None:
    settings = app.Rrc2dSettings(image_classes=("car",), image_min_score={"car": 0.6},
                                 image_min_iou=0.3, image_max_age=3)
    images = app.ImageTracks(settings, CAMERA)
    # frame 0: a confident free car box starts image-only track 1; a weak one (0.55 < 0.6)
    # and a pedestrian box (not an image class) start nothing
    out = images.step(0, [], [_box("car", (100, 150, 200, 250), 0.9),
                              _box("car", (800, 150, 850, 200), 0.55),
                              _box("pedestrian", (400, 100, 430, 200), 0.99)])
    assert len(out) == 1
    r = out[0]
    assert (r.track_id, r.type, r.bbox, r.score) == (1, "Car", (100, 150, 200, 250), 0.9)
    assert (r.h, r.w, r.l, r.x, r.y, r.z, r.rotation_y) == (-1, -1, -1, -1000, -1000, -1000,
                                                             -10)
    # frame 1: the box moved 10 px right (IoU 90 / 110 with the prediction): continued
    out = images.step(1, [], [_box("car", (110, 150, 210, 250), 0.8)])
    assert [(r.track_id, r.bbox, r.x) for r in out] == [(1, (110, 150, 210, 250), -1000)]
    # frame 2: the ego turned 0.2 rad left, so the car is now about 190 px further right (no
    # overlap with where it was); a new 3D track (tracker id 7) is written there, and a
    # pedestrian 3D track (id 8) passes through with a new output id
    moved = (_u_after_turn(110, 0.2) + 10, 150, _u_after_turn(210, 0.2) + 10, 250)
    assert moved[0] == pytest.approx(305.15, abs=0.01)  # 600 - 700 tan(atan(0.7) - 0.2) + 10
    out = images.step(2, [_row(2, 7, moved), _row(2, 8, (500, 100, 530, 200), "Pedestrian")],
                      [], heading=0.2, alive={7, 8})
    assert [(r.track_id, r.type, r.x) for r in out] == [(1, "Car", 2.0), (2, "Pedestrian", 2.0)]
    # frame 3: both keep their ids; a new car far away gets a new one
    out = images.step(3, [_row(3, 7, moved), _row(3, 8, (500, 100, 530, 200), "Pedestrian"),
                          _row(3, 9, (1000, 150, 1100, 250))], [], heading=0.2,
                      alive={7, 8, 9})
    assert sorted((r.track_id, r.type) for r in out) == [(1, "Car"), (2, "Pedestrian"),
                                                         (3, "Car")]
    # frame 4: track 7 is not written (coasting) but an RRC box is where it was: output id 1
    # goes on with the RRC box and the track's last 3D fields
    box = (moved[0] + 2, 150, moved[2] + 2, 250)
    out = images.step(4, [_row(4, 9, (1000, 150, 1100, 250))], [_box("car", box, 0.7)],
                      heading=0.2, alive={7, 9})
    by_id = {r.track_id: r for r in out}
    assert sorted(by_id) == [1, 3]
    assert by_id[1].bbox == pytest.approx(box) and by_id[1].score == 0.7
    assert (by_id[1].x, by_id[1].z, by_id[1].frame) == (2.0, 25.0, 4)


def test_output_identity_expires_after_image_max_age() -> None:
    settings = app.Rrc2dSettings(image_classes=("car",), image_min_score={"car": 0.6},
                                 image_min_iou=0.3, image_max_age=3)
    box = (100.0, 150.0, 200.0, 250.0)
    for gap, same in ((3, True), (4, False)):
        images = app.ImageTracks(settings, CAMERA)
        assert [r.track_id for r in images.step(0, [], [_box("car", box, 0.9)])] == [1]
        # an ended 3D track or an image-only one: a 3D track written `gap` frames later
        out = images.step(gap, [_row(gap, 5, box)], [], alive={5})
        assert [r.track_id for r in out] == ([1] if same else [2])
    # a free box that a written row explains (IoU >= min_iou) is not a second object
    images = app.ImageTracks(settings, CAMERA)
    out = images.step(0, [_row(0, 5, box)], [_box("car", (102, 150, 202, 250), 0.9)],
                      alive={5})
    assert [r.track_id for r in out] == [1]


@pytest.mark.shared_data
def test_kitti_sequence_image_rows_only_with_the_2d_stream(shared_data: Path) -> None:
    """On sequence 0000: the default config suppresses the pedestrian boxes PointRCNN also
    reports, stronger, as cyclists (209 -> 102 boxes); image-only rows need ``--use-2d``."""
    kitti = shared_data / "kitti"
    tracker_cfg, run_cfg = app.load_config()
    assert run_cfg.rrc2d.image_classes  # the default: image-only tracks with --use-2d
    plain = dataclasses.replace(run_cfg.detectors["pointrcnn"], suppressed_by={})
    unsuppressed = app.load_sequence(kitti, "0000", 154, "pointrcnn", dataclasses.replace(
        run_cfg, detectors={**run_cfg.detectors, "pointrcnn": plain}))
    seq = app.load_sequence(kitti, "0000", 154, "pointrcnn", run_cfg)
    n_ped = [sum(m.cls == "pedestrian" for m in f) for f in seq.measurements]
    n_all = [sum(m.cls == "pedestrian" for m in f) for f in unsuppressed.measurements]
    assert all(a <= b for a, b in zip(n_ped, n_all, strict=True))
    assert (sum(n_ped), sum(n_all)) == (102, 209)
    rows = app.track_sequence(seq, tracker_cfg, run_cfg).rows
    assert rows and all(r.x > -999 for r in rows)
    seq2d = app.load_sequence(kitti, "0000", 154, "pointrcnn", run_cfg, use_2d=True)
    rows2d = app.track_sequence(seq2d, tracker_cfg, run_cfg).rows
    image_only = [r for r in rows2d if r.x == -1000.0]
    assert image_only and {r.type for r in image_only} <= {"Car", "Pedestrian"}
    assert len({(r.frame, r.track_id) for r in rows2d}) == len(rows2d)

