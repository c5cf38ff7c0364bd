"""KITTI readers, frames and box conversions, on the real shared files and on broken copies."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from fusionmot.datasets import kitti as K
from fusionmot.geometry import Box3D, wrap_angle

pytestmark = pytest.mark.shared_data

TRAIN = ["0000", "0002", "0003", "0004", "0005", "0007", "0009", "0011", "0017", "0020"]


@pytest.fixture(scope="module")
def kitti(shared_data: Path) -> Path:
    return shared_data / "kitti"


@pytest.fixture(scope="module")
def training(kitti: Path) -> Path:
    return kitti / "tracking" / "training"


@pytest.fixture(scope="module")
def calib0(training: Path) -> K.KittiCalib:
    return K.read_calib(training / "calib" / "0000.txt")


# ------------------------------------------------------------------ calibration and frames


def test_calib_shapes_and_composition(calib0: K.KittiCalib, training: Path) -> None:
    assert calib0.P2.shape == (3, 4) and calib0.R_rect.shape == (3, 3)
    assert calib0.Tr_velo_cam.shape == (3, 4) and calib0.Tr_imu_velo.shape == (3, 4)
    # The raw numbers, read independently from the text file.
    line = next(ln for ln in (training / "calib" / "0000.txt").read_text().splitlines()
                if ln.startswith("P2:"))
    np.testing.assert_allclose(calib0.P2.ravel(), [float(v) for v in line.split()[1:]])
    assert calib0.P2[0, 0] == pytest.approx(721.5377)
    # T_cam_velo = R_rect @ Tr_velo_cam (up to the SO(3) re-orthonormalisation, ~1e-6).
    expected = calib0.R_rect @ calib0.Tr_velo_cam
    np.testing.assert_allclose(calib0.T_cam_velo[:3], expected, atol=1e-5)
    np.testing.assert_allclose(calib0.T_velo_ego[:3], calib0.Tr_imu_velo, atol=1e-5)
    np.testing.assert_allclose(calib0.T_cam_ego, calib0.T_cam_velo @ calib0.T_velo_ego)
    for a, b in ((calib0.T_cam_ego, calib0.T_ego_cam), (calib0.T_velo_ego, calib0.T_ego_velo),
                 (calib0.T_cam_velo, calib0.T_velo_cam)):
        np.testing.assert_allclose(a @ b, np.eye(4), atol=1e-12)


def test_ego_frame_is_imu_with_documented_lever_arm(calib0: K.KittiCalib) -> None:
    # The Velodyne sits ~0.81 m ahead of, ~0.32 m right of and ~0.80 m above the IMU.
    velo_in_ego = calib0.T_ego_velo[:3, 3]
    np.testing.assert_allclose(velo_in_ego, [0.81, -0.32, 0.80], atol=0.03)
    # Camera axes: camera z (forward) is ego +x, camera x (right) is ego -y, camera y is -z.
    R = calib0.T_ego_cam[:3, :3]
    np.testing.assert_allclose(R @ [0, 0, 1], [1, 0, 0], atol=0.02)
    np.testing.assert_allclose(R @ [1, 0, 0], [0, -1, 0], atol=0.02)
    np.testing.assert_allclose(R @ [0, 1, 0], [0, 0, -1], atol=0.02)


def test_velodyne_ground_height_in_ego(calib0: K.KittiCalib, training: Path) -> None:
    pts = K.read_velodyne(training / "velodyne" / "0000" / "000000.bin")
    assert pts.shape == (123397, 4) and pts.dtype == np.float32
    ego = K.read_velodyne(training / "velodyne" / "0000" / "000000.bin", calib0)
    assert ego.shape == pts.shape
    np.testing.assert_array_equal(ego[:, 3], pts[:, 3])
    # Road points near the car: ~1.73 m below the Velodyne, hence ~0.93 m below the IMU.
    near = (np.abs(pts[:, 0] - 8) < 4) & (np.abs(pts[:, 1]) < 2)
    velo_ground = np.percentile(pts[near, 2], 10)
    ego_ground = np.percentile(ego[near, 2], 10)
    assert -1.9 < velo_ground < -1.6
    assert ego_ground == pytest.approx(velo_ground + 0.80, abs=0.05)


def test_camera_calib_projects_label_box_onto_its_2d_box(
    calib0: K.KittiCalib, training: Path
) -> None:
    cam = calib0.camera_calib()
    assert (cam.width, cam.height) == (1242, 375)
    labels = K.read_tracking_labels(training / "label_02" / "0000.txt")
    checked = 0
    for obj in labels:
        if obj.type != "Car" or obj.truncated > 0 or obj.occluded > 0:
            continue
        box2d = cam.box_to_image(obj.to_ego(calib0))
        assert box2d is not None
        # Labels' 2D boxes are the projections of the 3D boxes, clipped: a few px at most.
        np.testing.assert_allclose(box2d, obj.bbox, atol=4.0)
        checked += 1
    assert checked > 50


# ------------------------------------------------------------------ boxes


def test_known_box_converted_and_back(calib0: K.KittiCalib, training: Path) -> None:
    labels = K.read_tracking_labels(training / "label_02" / "0000.txt")
    van = next(o for o in labels if o.frame == 0 and o.track_id == 0)
    assert (van.type, van.h, van.w, van.l) == ("Van", 2.0, 1.823255, 4.433886)
    box = van.to_ego(calib0)
    # Camera (x=-4.55 right, z=13.41 forward) -> ego about 13.4 + 1.09 m ahead, 4.55 - 0.31 left.
    assert box.x == pytest.approx(14.5, abs=0.1)
    assert box.y == pytest.approx(4.24, abs=0.1)
    # ry = -2.115 faces the camera's -x/-z quadrant, i.e. mostly left/forward... in ego:
    # d_cam = (cos ry, 0, -sin ry) = (-0.52, 0, 0.85) -> ego (0.85, 0.52): psi ~ +0.55 rad.
    assert box.psi == pytest.approx(math.atan2(0.5188, 0.8549), abs=0.02)
    back = K.ego_box_to_kitti(box, calib0)
    np.testing.assert_allclose(back, (van.h, van.w, van.l, van.x, van.y, van.z, van.rotation_y),
                               atol=1e-9)


def test_box_contains_its_lidar_points(calib0: K.KittiCalib, training: Path) -> None:
    """A labelled box converted to ego holds the Velodyne returns of that object."""
    pts = K.read_velodyne(training / "velodyne" / "0000" / "000000.bin", calib0)[:, :3]
    labels = [o for o in K.read_tracking_labels(training / "label_02" / "0000.txt")
              if o.frame == 0 and not o.is_dontcare]
    van = next(o for o in labels if o.track_id == 0)
    box = van.to_ego(calib0)

    def count(psi: float) -> int:
        local = (pts[:, :2] - [box.x, box.y]) @ np.array(
            [[math.cos(psi), -math.sin(psi)], [math.sin(psi), math.cos(psi)]]
        )
        return int(np.sum((np.abs(local[:, 0]) < box.l / 2) & (np.abs(local[:, 1]) < box.w / 2)
                          & (np.abs(pts[:, 2] - box.z) < box.h / 2)))

    inside = count(box.psi)
    assert inside > 1000  # 1094 returns on the van
    # The same box turned by 90 degrees, or with the heading's sign flipped (the error a wrong
    # rotation_y -> psi relation makes; psi = 0.55 rad here), holds far fewer (170 and 207).
    assert count(box.psi + math.pi / 2) < 0.25 * inside
    assert count(-box.psi) < 0.25 * inside


@pytest.mark.parametrize("psi", np.linspace(-math.pi + 1e-3, math.pi, 13))
def test_ego_to_kitti_round_trip(calib0: K.KittiCalib, psi: float) -> None:
    box = Box3D(x=12.0, y=-3.5, z=-0.2, l=4.2, w=1.7, h=1.5, psi=float(psi))
    back = K.kitti_box_to_ego(*K.ego_box_to_kitti(box, calib0), calib=calib0)
    for name in ("x", "y", "z", "l", "w", "h"):
        assert getattr(back, name) == pytest.approx(getattr(box, name), abs=1e-9)
    assert abs(wrap_angle(back.psi - box.psi)) < 1e-9


# ------------------------------------------------------------------ labels, oxts, detections


def test_labels_real_file(training: Path) -> None:
    labels = K.read_tracking_labels(training / "label_02" / "0000.txt")
    assert len(labels) == 1089
    assert max(o.frame for o in labels) == 153
    assert {o.type for o in labels} >= {"Car", "Van", "Pedestrian", "DontCare"}
    assert all(o.track_id == -1 for o in labels if o.is_dontcare)
    assert all(o.score is None for o in labels)


def test_oxts_lengths_match_seqmaps(kitti: Path, training: Path) -> None:
    seqs = dict(K.read_seqmap(kitti / "seqmaps" / "all.seqmap"))
    assert len(seqs) == 21
    for seq, n in seqs.items():
        ego = K.read_oxts(training / "oxts" / f"{seq}.txt")
        assert len(ego) == n
    first = K.read_oxts(training / "oxts" / "0000.txt")[0]
    assert (first.v, first.vy, first.omega) == (3.5147680214713, 0.037625160413037,
                                                0.14563031426063)
    for seq in ("0012", "0016", "0017"):  # stationary sequences
        assert max(abs(e.v) for e in K.read_oxts(training / "oxts" / f"{seq}.txt")) < 0.2


def test_detections_real_files(kitti: Path) -> None:
    prcnn = K.read_detections(kitti / "detections" / "pointrcnn" / "Car" / "0000.txt")
    assert len(prcnn) == 1054 and {d.cls for d in prcnn} == {"car"}
    assert prcnn[0].score == pytest.approx(8.2981)
    assert max(d.score for d in prcnn) > 1.0  # PointRCNN scores are logits
    pv = K.read_detections(kitti / "detections" / "pvrcnn" / "Car" / "0000.txt")
    assert len(pv) == 1123
    assert all(-math.pi < d.rotation_y <= math.pi and -math.pi < d.alpha <= math.pi for d in pv)
    # The first PV-RCNN box is offset by -2 pi in the file (-8.3748 rad).
    assert pv[0].rotation_y == pytest.approx(-8.3748 + 2 * math.pi)
    ped = K.read_detections(kitti / "detections" / "pointrcnn" / "Pedestrian" / "0000.txt")
    assert {d.cls for d in ped} == {"pedestrian"}
    rrc = K.read_rrc2d(kitti / "detections" / "rrc2d" / "Car" / "0000.txt", "car")
    assert rrc[0].bbox == (296.021, 160.173, 452.297, 288.372) and rrc[0].score == 0.52923
    assert K.read_rrc2d(kitti / "detections" / "rrc2d" / "Pedestrian" / "0005.txt",
                        "pedestrian") == []  # an empty file is valid: no detections
    frames = K.group_by_frame(prcnn, 154)
    assert len(frames) == 154 and sum(map(len, frames)) == 1054


def test_image_reader_is_rgb(training: Path) -> None:
    from PIL import Image

    path = training / "image_02" / "0000" / "000000.png"
    img = K.read_image(path)
    assert img.shape == (375, 1242, 3) and img.dtype == np.uint8
    np.testing.assert_array_equal(img, np.asarray(Image.open(path).convert("RGB")))


def test_image_sizes_match_the_pngs(training: Path) -> None:
    for png in sorted((training / "image_02").glob("*/*.png")):
        h, w = K.read_image(png).shape[:2]
        assert K.image_size(png.parent.name) == (w, h)
    assert K.image_size("0016") == (1224, 370) and K.image_size("0003") == (1242, 375)


def test_seqmap_round_trip(kitti: Path, tmp_path: Path) -> None:
    seqs = K.read_seqmap(kitti / "seqmaps" / "train.seqmap")
    assert [s for s, _ in seqs] == TRAIN and dict(seqs)["0000"] == 154
    K.write_seqmap(tmp_path / "x.seqmap", seqs)
    assert K.read_seqmap(tmp_path / "x.seqmap") == seqs


def test_sigmoid() -> None:
    assert K.sigmoid(0.0) == 0.5
    assert K.sigmoid(16.0) == pytest.approx(1 / (1 + math.exp(-16)))
    assert K.sigmoid(-800.0) == 0.0 and K.sigmoid(800.0) == 1.0


# ------------------------------------------------------------------ malformed files


def _with_token(tokens: list[str], index: int, value: str, sep: str = " ") -> str:
    """A line of ``tokens`` joined by ``sep``, with the token at ``index`` replaced."""
    return sep.join([*tokens[:index], value, *tokens[index + 1:]])


def _copy_with(src: Path, dst: Path, line: int, new: str) -> Path:
    lines = src.read_text().splitlines()
    lines[line - 1] = new
    dst.write_text("\n".join(lines) + "\n")
    return dst


def test_malformed_label(training: Path, tmp_path: Path) -> None:
    src = training / "label_02" / "0000.txt"
    tok = src.read_text().splitlines()[2].split()
    bad = _copy_with(src, tmp_path / "bad.txt", 3, _with_token(tok, 7, "x1?"))
    with pytest.raises(ValueError, match=r"bad\.txt: line 3, column 8 \(y1\)"):
        K.read_tracking_labels(bad)
    short = _copy_with(src, tmp_path / "short.txt", 5, " ".join(tok[:12]))
    with pytest.raises(ValueError, match=r"short\.txt: line 5, column 13.*got 12"):
        K.read_tracking_labels(short)
    with pytest.raises(ValueError, match="does not exist"):
        K.read_tracking_labels(tmp_path / "missing.txt")
    trunc = _copy_with(src, tmp_path / "trunc5.txt", 3, _with_token(tok, 3, "5"))
    with pytest.raises(ValueError, match=r"trunc5\.txt: line 3, column 4 \(truncated\).*'5'"):
        K.read_tracking_labels(trunc)
    occl = _copy_with(src, tmp_path / "occl9.txt", 3, _with_token(tok, 4, "9"))
    with pytest.raises(ValueError, match=r"occl9\.txt: line 3, column 5 \(occluded\).*'9'"):
        K.read_tracking_labels(occl)


def test_all_shared_tracking_labels_are_within_kittis_ranges(training: Path) -> None:
    """The range checks accept every shared label file (10 sequences; DontCare is -1 -1)."""
    files = sorted((training / "label_02").glob("*.txt"))
    assert len(files) == 10  # the labelled sequences in ../shared (its README)
    objs = [o for f in files for o in K.read_tracking_labels(f)]
    assert {o.occluded for o in objs} == {-1, 0, 1, 2, 3}
    assert {o.truncated for o in objs} == {-1.0, 0.0, 1.0, 2.0}


def test_group_by_frame_refuses_a_negative_frame_count() -> None:
    with pytest.raises(ValueError, match=r"n_frames must be an int >= 0, got -3"):
        K.group_by_frame([], -3)


def test_malformed_calib(training: Path, tmp_path: Path) -> None:
    src = training / "calib" / "0000.txt"
    lines = src.read_text().splitlines()
    (tmp_path / "trunc.txt").write_text("\n".join(lines[:6]) + "\n")
    with pytest.raises(ValueError, match=r"missing \['Tr_imu_velo'\]"):
        K.read_calib(tmp_path / "trunc.txt")
    tok = lines[4].split()
    bad = _copy_with(src, tmp_path / "nan.txt", 5, _with_token(tok, 3, "nan"))
    with pytest.raises(ValueError, match=r"nan\.txt: line 5, column 4 \(R_rect\).*finite"):
        K.read_calib(bad)
    few = _copy_with(src, tmp_path / "few.txt", 3, " ".join(lines[2].split()[:10]))
    with pytest.raises(ValueError, match=r"few\.txt: line 3.*P2 needs 12 numbers, got 9"):
        K.read_calib(few)


def test_calib_refuses_a_matrix_that_is_not_a_rotation(training: Path, tmp_path: Path) -> None:
    """The SVD re-orthonormalisation used to turn an all-zero R_rect into the identity and a
    scaled Tr_velo_cam into a rotation, silently."""
    src = training / "calib" / "0000.txt"
    lines = src.read_text().splitlines()
    zero = _copy_with(src, tmp_path / "zero.txt", 5, "R_rect " + " ".join(["0"] * 9))
    with pytest.raises(ValueError,
                       match=r"zero\.txt.*KittiCalib\.R_rect must be a rigid transform"):
        K.read_calib(zero)
    name, *vals = lines[5].split()
    big = " ".join([name] + [f"{1000 * float(v):.9e}" for v in vals])
    scaled = _copy_with(src, tmp_path / "scaled.txt", 6, big)
    with pytest.raises(ValueError, match=r"KittiCalib\.Tr_velo_cam must be a rigid transform"):
        K.read_calib(scaled)


def test_malformed_oxts_and_detections(kitti: Path, training: Path, tmp_path: Path) -> None:
    src = training / "oxts" / "0000.txt"
    tok = src.read_text().splitlines()[9].split()
    bad = _copy_with(src, tmp_path / "oxts.txt", 10, _with_token(tok, 22, "abc"))
    with pytest.raises(ValueError, match=r"oxts\.txt: line 10, column 23 \(wu\)"):
        K.read_oxts(bad)
    # columns the reader does not use (here lat) are parsed too: never silently accepted
    lat = _copy_with(src, tmp_path / "lat.txt", 7, _with_token(tok, 0, "12.3.4"))
    with pytest.raises(ValueError, match=r"lat\.txt: line 7, column 1 \(lat\)"):
        K.read_oxts(lat)
    nsat = _copy_with(src, tmp_path / "nsat.txt", 3, _with_token(tok, 26, "inf"))
    with pytest.raises(ValueError, match=r"nsat\.txt: line 3, column 27 \(numsats\).*finite"):
        K.read_oxts(nsat)
    (tmp_path / "cut.txt").write_text(" ".join(tok[:20]))
    with pytest.raises(ValueError, match=r"cut\.txt: line 1, column 21.*need 30 columns, got 20"):
        K.read_oxts(tmp_path / "cut.txt")
    dsrc = kitti / "detections" / "pointrcnn" / "Car" / "0000.txt"
    dtok = dsrc.read_text().splitlines()[1].split(",")
    bad_type = _copy_with(dsrc, tmp_path / "type.txt", 2, _with_token(dtok, 1, "7", sep=","))
    with pytest.raises(ValueError, match=r"type\.txt: line 2, column 2 \(type\)"):
        K.read_detections(bad_type)
    neg = _copy_with(dsrc, tmp_path / "neg.txt", 4, _with_token(dtok, 8, "-1.0", sep=","))
    with pytest.raises(ValueError, match=r"neg\.txt: line 4, column 9 \(w\): must be > 0"):
        K.read_detections(neg)
    rsrc = kitti / "detections" / "rrc2d" / "Car" / "0000.txt"
    rbad = _copy_with(rsrc, tmp_path / "rrc.txt", 2, "1,2,3,4")
    with pytest.raises(ValueError, match=r"rrc\.txt: line 2, column 5.*need 6 columns"):
        K.read_rrc2d(rbad, "car")


@pytest.mark.parametrize(
    ("reader", "line"),
    [
        (K.read_tracking_labels, "-3 1 Car 0 0 0 1 2 3 4 1 1 1 1 1 1 0"),
        (K.read_detections, "-3,2,1,2,3,4,0.5,1,1,1,1,1,1,0,0"),
        (lambda p: K.read_rrc2d(p, "car"), "-3,1,2,3,4,0.5"),
    ],
    ids=["labels", "detections", "rrc2d"],
)
def test_negative_frame_rejected(reader, line: str, tmp_path: Path) -> None:
    (tmp_path / "f.txt").write_text("\n" + line + "\n")
    match = r"f\.txt: line 2, column 1 \(frame\): must be >= 0, got -3"
    with pytest.raises(ValueError, match=match):
        reader(tmp_path / "f.txt")


def test_binary_junk_and_out_of_range_frames(kitti: Path, tmp_path: Path) -> None:
    (tmp_path / "junk.txt").write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(ValueError, match=r"junk\.txt.*not UTF-8"):
        K.read_calib(tmp_path / "junk.txt")
    dets = K.read_detections(kitti / "detections" / "pointrcnn" / "Car" / "0000.txt")
    with pytest.raises(ValueError, match=r"^src\.txt: frame 100 outside .*\[0, 100\)"):
        K.group_by_frame(dets, 100, "src.txt")


def test_bad_image_and_scan(tmp_path: Path) -> None:
    (tmp_path / "x.png").write_bytes(b"not a png")
    with pytest.raises(ValueError, match="could not be decoded"):
        K.read_image(tmp_path / "x.png")
    (tmp_path / "x.bin").write_bytes(b"\0" * 10)
    with pytest.raises(ValueError, match="not a multiple of 16"):
        K.read_velodyne(tmp_path / "x.bin")


def test_results_writer_round_trip(calib0: K.KittiCalib, tmp_path: Path) -> None:
    box = Box3D(x=15.0, y=2.0, z=-0.1, l=4.0, w=1.7, h=1.5, psi=0.3)
    h, w, l, x, y, z, ry = K.ego_box_to_kitti(box, calib0)
    rows = [K.KittiResult(3, 7, "Car", (10.0, 20.0, 110.5, 80.25), h, w, l, x, y, z, ry, 0.9),
            K.KittiResult(1, 2, "Pedestrian", (1, 2, 3, 40), 1.7, 0.6, 0.8, 1, 1.6, 9, 0.1, 0.5)]
    assert K.write_tracking_results(tmp_path / "data" / "0000.txt", rows) == 2
    back = K.read_tracking_labels(tmp_path / "data" / "0000.txt")
    assert [(o.frame, o.track_id, o.type) for o in back] == [(1, 2, "Pedestrian"), (3, 7, "Car")]
    car = back[1]
    assert car.bbox == (10.0, 20.0, 110.5, 80.25) and car.score == 0.9
    assert car.alpha == pytest.approx(K.observation_angle(x, z, ry), abs=1e-6)
    again = car.to_ego(calib0)
    assert again.x == pytest.approx(15.0, abs=1e-5) and again.psi == pytest.approx(0.3, abs=1e-5)
