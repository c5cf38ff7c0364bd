"""KITTI conventions and the object layout, on files written here: the P2 camera, alpha,
camera-frame labels and their ``label_2`` / ``calib`` files."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from fusionmot.datasets import kitti as K
from fusionmot.geometry import Box3D


def test_kitti_p2_calib_puts_the_ego_origin_under_the_camera_unless_told_otherwise() -> None:
    from fusionmot.sim.camera import kitti_p2_calib as sim_preset
    from fusionmot.sim.scenes import training_calib

    calib = K.kitti_p2_calib()
    assert (calib.width, calib.height) == (1242, 375)
    np.testing.assert_array_equal(calib.P, K.KITTI_P2)
    # the camera-rect origin in the ego frame, and its axes (x right = ego -y, z = ego x)
    np.testing.assert_allclose(calib.T_ego_cam[:3, 3], [0.0, 0.0, 1.65])
    np.testing.assert_allclose(calib.cam_to_ego(np.array([[1.0, 0.0, 0.0]])), [[0.0, -1.0, 1.65]])
    preset = sim_preset()  # the KITTI car: ego origin under the Velodyne, 0.27 m behind
    np.testing.assert_allclose(preset.T_ego_cam[:3, 3], [0.27, 0.0, 1.65])
    np.testing.assert_array_equal(preset.P, calib.P)
    np.testing.assert_array_equal(training_calib().T_cam_ego, calib.T_cam_ego)
    small = K.kitti_p2_calib(mount_height=1.2, width=600, height=200)
    assert (small.width, small.height) == (600, 200)
    np.testing.assert_allclose(small.T_ego_cam[:3, 3], [0.0, 0.0, 1.2])
    with pytest.raises(ValueError):
        K.KITTI_P2[0, 0] = 1.0  # the constant is read-only


def test_alpha_is_ry_minus_the_bearing_for_scalars_and_arrays() -> None:
    assert K.ry_to_alpha(0.3, 10.0, 10.0) == pytest.approx(0.3 - math.pi / 4)
    assert K.alpha_to_ry(-math.pi / 2, -5.0, 5.0) == pytest.approx(-3 * math.pi / 4)
    assert isinstance(K.ry_to_alpha(0.3, 1.0, 2.0), float)
    wrapped = 3.0 + math.atan2(10.0, 1.0) - 2 * math.pi  # 4.47 rad wraps to -1.81
    assert K.ry_to_alpha(3.0, -10.0, 1.0) == pytest.approx(wrapped)
    rng = np.random.default_rng(0)
    ry, x, z = rng.uniform(-math.pi, math.pi, 200), rng.normal(0, 20, 200), rng.uniform(1, 60, 200)
    alpha = K.ry_to_alpha(ry, x, z)
    assert alpha.shape == (200,) and np.all((alpha > -math.pi) & (alpha <= math.pi))
    np.testing.assert_allclose(np.exp(1j * alpha), np.exp(1j * (ry - np.arctan2(x, z))))
    for k in range(0, 200, 37):  # a scalar is the same angle as the array element
        assert K.ry_to_alpha(ry[k], x[k], z[k]) == pytest.approx(alpha[k], abs=1e-12)
        assert K.observation_angle(x[k], z[k], ry[k]) == K.ry_to_alpha(ry[k], x[k], z[k])
    back = K.alpha_to_ry(alpha, x, z)
    np.testing.assert_allclose(np.angle(np.exp(1j * (back - ry))), 0.0, atol=1e-12)
    lab = K.ObjectLabel("car", (x[0], 1.0, z[0]), (4.0, 1.7, 1.5), ry[0], (0, 0, 1, 1))
    assert lab.alpha == K.observation_angle(x[0], z[0], ry[0])


def test_label_files_round_trip_with_the_bottom_centre_and_dontcare(tmp_path: Path) -> None:
    calib = K.kitti_p2_calib()
    car = K.label_from_box("car", Box3D(20.0, 2.0, 0.75, 4.0, 1.8, 1.5, 0.4), calib, 0.1, 1)
    assert car is not None
    ignore = K.ObjectLabel("ignore", (1.0, 1.0, 30.0), (2.0, 2.0, 2.0), 0.0, (5, 6, 7, 8))
    path = tmp_path / "000000.txt"
    K.write_object_labels(path, [car, ignore])
    lines = path.read_text().splitlines()
    tok = lines[0].split()
    assert tok[0] == "Car" and lines[1].split()[0] == "DontCare"
    # h w l, then the *bottom* centre: camera y (down) plus half the height
    assert [float(t) for t in tok[8:11]] == pytest.approx([1.5, 1.8, 4.0])
    assert float(tok[12]) == pytest.approx(car.centre[1] + 0.75, abs=1e-4)
    assert float(tok[3]) == pytest.approx(car.alpha, abs=1e-5)
    back = K.read_object_labels(path)
    assert back[0].cls == "car" and back[0].occluded == 1
    np.testing.assert_allclose(back[0].centre, car.centre, atol=1e-4)
    np.testing.assert_allclose(back[0].dims, car.dims, atol=1e-4)
    assert back[0].ry == pytest.approx(car.ry, abs=1e-5)
    assert back[0].truncated == pytest.approx(0.1)
    box = K.box_from_label(back[0], calib)
    assert (box.x, box.y, box.z, box.psi) == pytest.approx((20.0, 2.0, 0.75, 0.4), abs=1e-3)
    assert back[1].cls == "ignore" and back[1].box2d == (5, 6, 7, 8)
    K.write_object_labels(tmp_path / "empty.txt", [])
    assert K.read_object_labels(tmp_path / "empty.txt") == []
    (tmp_path / "bad.txt").write_text("Car 0 0 0 1 2 3\n")
    with pytest.raises(ValueError, match="bad.txt:1: expected 15 or 16 columns"):
        K.read_object_labels(tmp_path / "bad.txt")
    with pytest.raises(ValueError, match="not found"):
        K.read_object_labels(tmp_path / "missing.txt")


def test_calib_files_round_trip_and_read_as_tracking_calibrations(tmp_path: Path) -> None:
    P = K.KITTI_P2 * np.array([[0.5], [0.5], [1.0]])
    K.write_object_calib(tmp_path / "c.txt", P)
    np.testing.assert_allclose(K.read_object_p2(tmp_path / "c.txt"), P, rtol=1e-12)
    full = K.read_calib(tmp_path / "c.txt")  # the object spelling of the keys
    np.testing.assert_allclose(full.P2, P, rtol=1e-12)
    np.testing.assert_allclose(full.R_rect, np.eye(3))
    np.testing.assert_allclose(full.P0[:, 3], 0.0)
    with pytest.raises(ValueError, match=r"finite \(3, 4\)"):
        K.write_object_calib(tmp_path / "x.txt", np.zeros((3, 3)))
    (tmp_path / "no_p2.txt").write_text("P0: 1 2 3\n")
    with pytest.raises(ValueError, match="no P2 line"):
        K.read_object_p2(tmp_path / "no_p2.txt")


def test_object_folder_reads_its_frames_and_refuses_other_layouts(tmp_path: Path) -> None:
    import cv2

    for sub in ("image_2", "label_2", "calib"):
        (tmp_path / sub).mkdir()
    with pytest.raises(ValueError, match="no labelled frames"):
        K.KittiObjectFolder(tmp_path)
    image = np.zeros((20, 30, 3), dtype=np.uint8)
    image[..., 0] = 200  # red in RGB
    cv2.imwrite(str(tmp_path / "image_2" / "000007.png"), image[..., ::-1])
    K.write_object_calib(tmp_path / "calib" / "000007.txt", K.KITTI_P2)
    lab = K.ObjectLabel("pedestrian", (1.0, 0.5, 9.0), (0.8, 0.6, 1.7), 0.2, (1, 2, 3, 4))
    K.write_object_labels(tmp_path / "label_2" / "000007.txt", [lab])
    folder = K.KittiObjectFolder(tmp_path)
    assert folder.names == ["000007"] and len(folder) == 1
    frame = folder[0]
    assert frame.name == "000007" and frame.image[0, 0].tolist() == [200, 0, 0]
    np.testing.assert_allclose(frame.P2, K.KITTI_P2)
    assert frame.labels[0].cls == "pedestrian"
    (tmp_path / "calib" / "000007.txt").unlink()
    (tmp_path / "calib").rmdir()
    with pytest.raises(ValueError, match="not in the KITTI object layout: missing calib/"):
        K.KittiObjectFolder(tmp_path)
