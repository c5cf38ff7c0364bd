"""``fusionmot.camera.evaluate``: the detector metrics on scripted detections with known answers;
the held-out frames of ``fusionmot eval-detector``."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fusionmot.apps.eval_detector import sim_frames
from fusionmot.camera.evaluate import EvalConfig, evaluate, greedy_match
from fusionmot.datasets.kitti import kitti_p2_calib, label_from_box
from fusionmot.geometry import Box3D, CameraCalib
from fusionmot.types import CameraMeasurement


def test_greedy_match_takes_detections_in_order_within_the_gate() -> None:
    gt = np.array([[10.0, 0.0], [20.0, 0.0]])
    det = np.array([[10.5, 0.0], [10.2, 0.0], [25.0, 0.0]])  # score order
    pairs, unmatched = greedy_match(det, gt, 2.0)
    # the first detection takes gt 0 although the second is nearer to it; gt 1 is 4.8 m off
    assert pairs == [(0, 0)] and unmatched == [1, 2]
    assert greedy_match(det, np.zeros((0, 2)), 2.0) == ([], [0, 1, 2])


def test_greedy_match_with_a_nan_gate_matches_nothing() -> None:
    """``dist > nan`` is False, which used to admit a match 500 m away."""
    pairs, unmatched = greedy_match(np.array([[0.0, 0.0]]), np.array([[500.0, 0.0]]), math.nan)
    assert pairs == [] and unmatched == [0]


@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf])
def test_eval_config_refuses_a_match_distance_that_is_not_finite_and_positive(bad: float) -> None:
    with pytest.raises(ValueError, match=r"EvalConfig.match_dist must be finite and > 0"):
        EvalConfig(match_dist=bad)


class _Scripted:
    """A ``CameraDetector`` that returns a fixed list per call."""

    def __init__(self, frames: list[list[CameraMeasurement]]) -> None:
        self._frames = iter(frames)

    def detect(self, image: np.ndarray, calib: CameraCalib) -> list[CameraMeasurement]:
        return next(self._frames)


def _meas(x: float, y: float, psi: float, cls: str, score: float) -> CameraMeasurement:
    return CameraMeasurement(x=x, y=y, psi=psi, cls=cls, score=score)


def test_evaluate_counts_recall_precision_flips_and_confusion() -> None:
    calib = kitti_p2_calib()
    image = np.zeros((calib.height, calib.width, 3), dtype=np.uint8)
    boxes = {
        "car_a": ("car", Box3D(10.0, 0.0, 0.8, 4.0, 1.8, 1.5, 0.0)),
        "car_b": ("car", Box3D(30.0, 3.0, 0.8, 4.0, 1.8, 1.5, 0.5)),
        "car_far": ("car", Box3D(35.0, -4.0, 0.8, 4.0, 1.8, 1.5, 0.0)),
        "ped": ("pedestrian", Box3D(8.0, 2.0, 0.9, 0.6, 0.6, 1.75, 1.0)),
    }
    labels = [label_from_box(c, b, calib) for c, b in boxes.values()]
    assert all(lab is not None for lab in labels)
    # occluded level 2: an ignore object, neither hit nor false positive
    hidden = label_from_box("car", Box3D(20.0, -2.0, 0.8, 4.0, 1.8, 1.5, 0.0), calib, occluded=2)
    dets = [
        _meas(10.3, 0.4, math.radians(4.0), "car", 0.9),          # car_a: 0.5 m off, 4 deg
        _meas(30.0, 3.0, 0.5 + math.pi, "car", 0.8),              # car_b: flipped heading
        _meas(8.0, 2.0, 1.0, "cyclist", 0.7),                     # ped as a cyclist
        _meas(20.5, -2.0, 0.0, "car", 0.6),                       # on the ignored car
        _meas(50.0, 10.0, 0.0, "car", 0.5),                       # a false positive
        _meas(35.0, -1.0, 0.0, "car", 0.4),                       # 3 m from car_far: a miss
    ]
    rep = evaluate(_Scripted([dets]), [(image, calib, [*labels, hidden])], EvalConfig(frames=1))

    assert rep["recall"]["car"]["n"] == 3 and rep["recall"]["car"]["recall"] == pytest.approx(2 / 3)
    assert rep["recall"]["pedestrian"]["recall"] == 0.0  # found, but as the wrong class
    # car detections: 2 right + 2 false positives (the 50 m one and the 3 m miss)
    assert rep["precision"]["car"]["precision"] == pytest.approx(2 / 4)
    assert rep["precision"]["car"]["false_positives"] == 2
    assert rep["precision"]["cyclist"]["precision"] == 0.0
    assert rep["confusion"]["pedestrian"]["cyclist"] == 1
    assert rep["confusion"]["car"] == {"car": 2, "pedestrian": 0, "cyclist": 0, "missed": 1}
    car = rep["heading"]["car"]
    assert car["n"] == 2 and car["flip_rate"] == pytest.approx(0.5)
    assert car["median_err_deg_no_flips"] == pytest.approx(4.0, abs=1e-6)
    near = rep["position"]["10-20"]
    assert near["n"] == 1 and near["median_err_m"] == pytest.approx(0.5, abs=1e-6)
    assert near["median_rel_err"] == pytest.approx(0.5 / 10.0, abs=1e-6)


def test_evaluate_splits_recall_by_the_ground_height_under_each_object() -> None:
    """Boxes standing 0.1, 0.3 and 0.8 m above or below the ego's ground plane."""
    calib = kitti_p2_calib()
    image = np.zeros((calib.height, calib.width, 3), dtype=np.uint8)
    h = 1.5
    boxes = [  # (ground height under the car, y); detected: the first two and the last
        (0.1, -6.0), (-0.3, -2.0), (0.3, 2.0), (0.8, 6.0), (-0.8, 10.0)
    ]
    labels = [label_from_box("car", Box3D(25.0, y, g + h / 2, 4.0, 1.8, h, 0.0), calib)
              for g, y in boxes]  # fmt: skip
    assert all(lab is not None for lab in labels)
    dets = [_meas(25.0, y, 0.0, "car", 0.9) for _, y in (boxes[0], boxes[1], boxes[4])]
    rep = evaluate(_Scripted([dets]), [(image, calib, labels)], EvalConfig(frames=1))
    car = rep["recall_by_ground"]["car"]
    assert list(car) == ["0-0.2", "0.2-0.5", "0.5-inf"]
    assert car["0-0.2"] == (1.0, 1)
    assert car["0.2-0.5"] == (pytest.approx(0.5), 2)
    assert car["0.5-inf"] == (pytest.approx(0.5), 2)
    assert rep["recall_by_ground"]["pedestrian"]["0-0.2"][1] == 0


@pytest.mark.parametrize(
    "bad", [(0.5, 0.2), (0.2, 0.2), (0.0,), (math.inf,), (math.nan,), 0.2, ("a",)]
)
def test_eval_config_refuses_ground_bins_that_are_not_increasing_and_positive(
    bad: tuple[float, ...],
) -> None:
    with pytest.raises(ValueError, match=r"EvalConfig.ground_bins"):
        EvalConfig(ground_bins=bad)


def test_a_frame_with_a_ground_model_hands_it_to_the_detector() -> None:
    calib = kitti_p2_calib()
    image = np.zeros((calib.height, calib.width, 3), dtype=np.uint8)
    seen: list[object] = []

    class _Recording:
        def detect(self, image: np.ndarray, calib: CameraCalib, ground: object = None
                   ) -> list[CameraMeasurement]:
            seen.append(ground)
            return []

    def ground(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        return np.zeros_like(x)

    rep = evaluate(_Recording(), [(image, calib, []), (image, calib, [], ground)],
                   EvalConfig(frames=2))  # fmt: skip
    assert seen == [None, ground] and rep["frames"] == 2


def test_frames_can_carry_the_ground_a_simulated_lidar_measures() -> None:
    from fusionmot.lidar.surface import GroundSurface

    frames = list(sim_frames(2, 1000, lidar_ground="HDL-64E-fast"))
    assert all(len(f) == 4 and isinstance(f[3], GroundSurface) for f in frames)
    truth = list(sim_frames(2, 1000, known_ground=True))
    x, y = np.array([10.0, 25.0]), np.array([0.0, 2.0])
    for got, want in zip(frames, truth, strict=True):
        np.testing.assert_array_equal(got[0], want[0])  # the same scene and render
        np.testing.assert_allclose(got[3](x, y), want[3](x, y), atol=0.05)
    with pytest.raises(ValueError, match="exclude each other"):
        next(iter(sim_frames(1, 1000, known_ground=True, lidar_ground="HDL-64E")))


def test_eval_detector_refuses_a_lidar_ground_without_the_refiner() -> None:
    from fusionmot.cli import main

    assert main(["eval-detector", "--frames", "1", "--lidar-ground"]) != 0
