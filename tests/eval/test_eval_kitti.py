"""KITTI evaluation through TrackEval on hand-built cases whose metrics are worked out by hand."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from fusionmot.datasets.kitti import KittiResult, read_tracking_labels, write_tracking_results
from fusionmot.eval.kitti import _numpy_compat, evaluate_kitti, format_table, write_metrics

N_FRAMES = 20
W = 100.0  # box width [px]


def _gt_rows(seq_frames: int = N_FRAMES) -> list[KittiResult]:
    """Two cars and a pedestrian visible in every frame, boxes 100 px wide, well apart."""
    rows = []
    for f in range(seq_frames):
        rows.append(KittiResult(f, 0, "Car", (100.0, 150.0, 100.0 + W, 250.0),
                                1.5, 1.6, 4.0, -3, 1.6, 15, 0.0, 1.0))
        rows.append(KittiResult(f, 1, "Car", (600.0, 150.0, 600.0 + W, 250.0),
                                1.5, 1.6, 4.0, 3, 1.6, 15, 0.0, 1.0))
        rows.append(KittiResult(f, 2, "Pedestrian", (900.0, 120.0, 950.0, 260.0),
                                1.7, 0.6, 0.8, 6, 1.6, 12, 0.0, 1.0))
    return rows


def _write(folder: Path, rows: list[KittiResult], dontcare: bool = False) -> Path:
    """Write rows as a result file, or as a 17-column label file when ``dontcare`` is set."""
    path = folder / "0000.txt"
    write_tracking_results(path, rows)
    if dontcare:  # labels: drop the score column and add a DontCare region per frame
        lines = [" ".join(ln.split()[:17]) for ln in path.read_text().splitlines()]
        lines += [f"{f} -1 DontCare -1 -1 -10 1000 10 1100 60 -1 -1 -1 -1000 -1000 -1000 -10"
                  for f in range(N_FRAMES)]
        path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture()
def gt_dir(tmp_path: Path) -> Path:
    labels = tmp_path / "label_02"
    labels.mkdir()
    _write(labels, _gt_rows(), dontcare=True)
    assert len(read_tracking_labels(labels / "0000.txt")) == 4 * N_FRAMES
    return labels


def _evaluate(tmp_path: Path, gt_dir: Path, rows: list[KittiResult]) -> dict:
    res = tmp_path / "tracker"
    _write(res / "data", rows)
    return evaluate_kitti(res, gt_dir, [("0000", N_FRAMES)])


def test_ground_truth_against_itself_scores_100(tmp_path: Path, gt_dir: Path) -> None:
    table = _evaluate(tmp_path, gt_dir, _gt_rows())
    for cls in ("car", "pedestrian"):
        for key in ("HOTA", "DetA", "AssA", "LocA", "MOTA", "IDF1"):
            assert table[cls][key] == pytest.approx(100.0, abs=1e-6), (cls, key)
        assert table[cls]["IDSW"] == 0 and table[cls]["FP"] == 0 and table[cls]["FN"] == 0
    assert table["car"]["GT_IDs"] == 2 and table["pedestrian"]["GT_IDs"] == 1


def test_id_swap_halves_association_exactly(tmp_path: Path, gt_dir: Path) -> None:
    """Ids of the two cars swap at frame 10.

    Each car is matched to two predicted ids for 10 frames each, and each predicted id to two
    GT ids: TPA = 10, FNA = 10, FPA = 10 for every TP, so AssA = 1/3, DetA = 1,
    HOTA = sqrt(1/3) = 57.735 %; both GT tracks switch once: IDSW = 2, MOTA = 1 - 2/40 = 95 %.
    """
    rows = []
    for r in _gt_rows():
        if r.type == "Car" and r.frame >= 10:
            r = KittiResult(**{**r.__dict__, "track_id": 1 - r.track_id})
        rows.append(r)
    car = _evaluate(tmp_path, gt_dir, rows)["car"]
    assert car["DetA"] == pytest.approx(100.0, abs=1e-6)
    assert car["AssA"] == pytest.approx(100.0 / 3.0, abs=1e-6)
    assert car["HOTA"] == pytest.approx(100.0 * np.sqrt(1.0 / 3.0), abs=1e-6)
    assert car["IDSW"] == 2
    assert car["MOTA"] == pytest.approx(95.0, abs=1e-6)


@pytest.mark.parametrize("shift", [10.0, 20.0, 40.0])
def test_shifted_boxes_lose_localisation(tmp_path: Path, gt_dir: Path, shift: float) -> None:
    """Cars shifted sideways by ``d`` px have IoU (W - d) / (W + d) with their GT.

    HOTA's thresholds are alpha = 0.05, 0.10, ..., 0.95; a TP exists only for alpha <= IoU, where
    DetA = AssA = 1, and DetA = 0 above: HOTA = #{alpha <= IoU} / 19.
    """
    rows = []
    for r in _gt_rows():
        if r.type == "Car":
            x1, y1, x2, y2 = r.bbox
            r = KittiResult(**{**r.__dict__, "bbox": (x1 + shift, y1, x2 + shift, y2)})
        rows.append(r)
    table = _evaluate(tmp_path, gt_dir, rows)
    iou = (W - shift) / (W + shift)
    alphas = np.arange(0.05, 0.99, 0.05)
    expected = 100.0 * np.sum(alphas <= iou + 1e-12) / len(alphas)
    assert table["car"]["HOTA"] == pytest.approx(expected, abs=1e-6)
    assert table["car"]["HOTA"] < 100.0
    assert table["pedestrian"]["HOTA"] == pytest.approx(100.0, abs=1e-6)  # untouched class
    # MOTA uses IoU >= 0.5: all matched for shifts with IoU >= 0.5, none otherwise.
    assert table["car"]["MOTA"] == pytest.approx(100.0 if iou >= 0.5 else -100.0, abs=1e-6)


def test_missed_frames_lower_detection_only(tmp_path: Path, gt_dir: Path) -> None:
    """Dropping car 0 in 5 of 20 frames: DetA = 35 / 40, association unchanged but for the gap."""
    rows = [r for r in _gt_rows() if not (r.type == "Car" and r.track_id == 0 and r.frame < 5)]
    car = _evaluate(tmp_path, gt_dir, rows)["car"]
    assert car["DetA"] == pytest.approx(100.0 * 35 / 40, abs=1e-6)
    assert car["FN"] == 5 and car["FP"] == 0 and car["IDSW"] == 0
    # Car 0: TPA = 15, FNA = 5 -> 0.75 on its 15 TPs; car 1: 1.0 on 20. AssA = (11.25+20)/35.
    assert car["AssA"] == pytest.approx(100.0 * (15 * 0.75 + 20) / 35, abs=1e-6)


def test_dontcare_and_small_false_positives_are_ignored(tmp_path: Path, gt_dir: Path) -> None:
    extra = [KittiResult(f, 9, "Car", (1010.0, 15.0, 1090.0, 55.0), 1, 1, 1, 0, 0, 9, 0, 1)
             for f in range(N_FRAMES)]  # inside the DontCare region
    tiny = [KittiResult(f, 8, "Car", (300.0, 300.0, 340.0, 320.0), 1, 1, 1, 0, 0, 9, 0, 1)
            for f in range(N_FRAMES)]  # 20 px tall: below the 25 px minimum
    assert _evaluate(tmp_path, gt_dir, _gt_rows() + extra + tiny)["car"]["HOTA"] == \
        pytest.approx(100.0, abs=1e-6)
    far = [KittiResult(f, 7, "Car", (300.0, 200.0, 400.0, 300.0), 1, 1, 1, 0, 0, 9, 0, 1)
           for f in range(N_FRAMES)]  # a real false positive track: DetA = 40 / 60
    car = _evaluate(tmp_path, gt_dir, _gt_rows() + far)["car"]
    assert car["FP"] == N_FRAMES
    assert car["DetA"] == pytest.approx(100.0 * 40 / 60, abs=1e-6)


def test_errors(tmp_path: Path, gt_dir: Path) -> None:
    with pytest.raises(ValueError, match="result file .*0000.txt.* does not exist"):
        evaluate_kitti(tmp_path / "nothing", gt_dir, [("0000", N_FRAMES)])
    with pytest.raises(ValueError, match="classes must be"):
        evaluate_kitti(tmp_path, gt_dir, [("0000", N_FRAMES)], classes=["cyclist"])
    with pytest.raises(ValueError, match="seqs is empty"):
        evaluate_kitti(tmp_path, gt_dir, [])
    _write(tmp_path / "res" / "data", _gt_rows(seq_frames=N_FRAMES + 3))
    with pytest.raises(ValueError, match="TrackEval rejected.*invalid timesteps"):
        evaluate_kitti(tmp_path / "res", gt_dir, [("0000", N_FRAMES)])


def test_table_and_json(tmp_path: Path) -> None:
    table = {"car": {"HOTA": 76.784, "IDSW": 12}, "pedestrian": {"HOTA": 44.7, "IDSW": 3}}
    md = format_table(table, keys=("HOTA", "IDSW"))
    assert md.splitlines() == ["| class | HOTA | IDSW |", "|---|---|---|",
                               "| Car | 76.78 | 12 |", "| Pedestrian | 44.70 | 3 |"]
    write_metrics(tmp_path / "m.json", table, detector="pointrcnn")
    assert json.loads((tmp_path / "m.json").read_text()) == {"metrics": table,
                                                             "detector": "pointrcnn"}


def test_numpy_compat_is_temporary() -> None:
    had = "float" in np.__dict__
    with _numpy_compat():
        assert np.float is float  # noqa: NPY001
    assert ("float" in np.__dict__) == had


@pytest.mark.shared_data
def test_real_labels_against_themselves(shared_data: Path, tmp_path: Path) -> None:
    labels = shared_data / "kitti" / "tracking" / "training" / "label_02"
    objs = [o for o in read_tracking_labels(labels / "0000.txt")
            if o.type in ("Car", "Pedestrian")]
    rows = [KittiResult(o.frame, o.track_id, o.type, o.bbox, o.h, o.w, o.l, o.x, o.y, o.z,
                        o.rotation_y, 1.0) for o in objs]
    write_tracking_results(tmp_path / "data" / "0000.txt", rows)
    table = evaluate_kitti(tmp_path, labels, [("0000", 154)])
    assert table["car"]["HOTA"] == pytest.approx(100.0, abs=1e-6)
    assert table["pedestrian"]["HOTA"] == pytest.approx(100.0, abs=1e-6)
    assert table["car"]["LocA"] > 99.999
