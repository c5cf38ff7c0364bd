"""Geometry helpers against hand-computed values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fusionmot.geometry import (
    Box3D,
    CameraCalib,
    invert_transform,
    make_transform,
    rot2d,
    transform_points,
    wrap_angle,
)


@pytest.mark.parametrize(
    ("angle", "expected"),
    [(0.0, 0.0), (np.pi, np.pi), (-np.pi, np.pi), (3 * np.pi, np.pi), (1.5 * np.pi, -0.5 * np.pi),
     (-1.5 * np.pi, 0.5 * np.pi), (2 * np.pi + 0.1, 0.1), (-0.1, -0.1)],
)
def test_wrap_angle_half_open_interval(angle: float, expected: float) -> None:
    assert wrap_angle(angle) == pytest.approx(expected, abs=1e-12)


def test_wrap_angle_vectorised_stays_in_range() -> None:
    a = np.linspace(-20, 20, 1001)
    w = wrap_angle(a)
    assert np.all(w > -np.pi) and np.all(w <= np.pi)
    assert np.allclose(np.cos(w), np.cos(a)) and np.allclose(np.sin(w), np.sin(a))


def test_rigid_transform_inverse_round_trip() -> None:
    rng = np.random.default_rng(0)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.linalg.det(q))
    T = make_transform(q, [1.0, -2.0, 0.5])
    pts = rng.normal(size=(10, 3))
    back = transform_points(invert_transform(T), transform_points(T, pts))
    assert np.allclose(back, pts, atol=1e-12)
    assert np.allclose(invert_transform(T) @ T, np.eye(4), atol=1e-12)


def test_box_corners_hand_computed() -> None:
    box = Box3D(x=10.0, y=2.0, z=0.75, l=4.0, w=2.0, h=1.5, psi=np.pi / 2)
    fp = box.footprint()
    # Heading along +y: front-left corner is at (x - w/2, y + l/2).
    assert np.allclose(fp[0], [9.0, 4.0])
    assert np.allclose(fp.mean(axis=0), [10.0, 2.0])
    c = box.corners()
    assert c.shape == (8, 3)
    assert np.allclose(c[:4, 2], 0.0) and np.allclose(c[4:, 2], 1.5)
    assert np.allclose(rot2d(np.pi / 2) @ [1.0, 0.0], [0.0, 1.0])


def test_box_rejects_bad_values() -> None:
    with pytest.raises(ValueError, match="Box3D.l"):
        Box3D(0, 0, 0, -1.0, 1, 1, 0)
    with pytest.raises(ValueError, match="Box3D.psi"):
        Box3D(0, 0, 0, 1, 1, 1, float("nan"))


def test_level_camera_projects_forward_point_to_principal_point() -> None:
    cam = CameraCalib.from_fov(1000, 500, np.deg2rad(90.0), mount_height=1.5)
    f = 500.0  # (width / 2) / tan(45 deg)
    uv, depth = cam.project(np.array([[10.0, 0.0, 1.5], [10.0, 2.0, 0.5]]))
    assert np.allclose(uv[0], [500.0, 250.0]) and depth[0] == pytest.approx(10.0)
    # 2 m to the left -> u decreases by f * 2 / 10; 1 m down -> v increases by f * 1 / 10.
    assert np.allclose(uv[1], [500.0 - f * 0.2, 250.0 + f * 0.1])
    assert np.allclose(cam.cam_to_ego(cam.ego_to_cam(np.eye(3))), np.eye(3))


def test_box_to_image_clips_and_rejects_boxes_behind() -> None:
    cam = CameraCalib.from_fov(1000, 500, np.deg2rad(90.0), mount_height=1.5)
    box = cam.box_to_image(Box3D(10.0, 0.0, 0.75, 4.0, 2.0, 1.5, 0.0))
    assert box is not None and np.all(box[:2] >= 0) and box[2] <= 999 and box[3] <= 499
    # near face at depth 8 m, 2 m wide -> 0.5 * f * 2 / 8 = 62.5 px either side of the centre.
    assert box[0] == pytest.approx(500.0 - 62.5) and box[2] == pytest.approx(500.0 + 62.5)
    assert cam.box_to_image(Box3D(-10.0, 0.0, 0.75, 4.0, 2.0, 1.5, 0.0)) is None


def test_camera_calib_validates() -> None:
    with pytest.raises(ValueError, match="CameraCalib.P"):
        CameraCalib(P=np.eye(3), T_cam_ego=np.eye(4), width=10, height=10)
    P = np.array([[100.0, 0, 5, 0], [0, 100.0, 5, 0], [0, 0, 1, 0]])
    with pytest.raises(ValueError, match="CameraCalib.width"):
        CameraCalib(P=P, T_cam_ego=np.eye(4), width=0, height=10)
    with pytest.raises(ValueError, match="hfov"):
        CameraCalib.from_fov(10, 10, 4.0)


@pytest.mark.parametrize("fx, fy", [(0.0, 100.0), (-80.0, -80.0), (100.0, 0.0)])
def test_camera_calib_refuses_a_focal_length_that_is_not_positive(fx: float, fy: float) -> None:
    """A zero focal length crashed the detector (ZeroDivisionError); a negative one gave no
    detections and no error."""
    P = np.array([[fx, 0, 5, 0], [0, fy, 5, 0], [0, 0, 1, 0]])
    with pytest.raises(ValueError, match=r"CameraCalib.P must have positive focal.*fx="):
        CameraCalib(P=P, T_cam_ego=np.eye(4), width=10, height=10)


@pytest.mark.parametrize("T", [
    np.zeros((4, 4)),
    np.diag([2.0, 2.0, 2.0, 1.0]),  # scaled: the rigid inverse would be off by 4x
    np.diag([1.0, 1.0, -1.0, 1.0]),  # a reflection
    np.array([[1.0, 0.5, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]),  # shear
    np.vstack([np.eye(4)[:3], [0.0, 0.0, 1.0, 1.0]]),  # not homogeneous
])
def test_camera_calib_refuses_an_extrinsic_that_is_not_rigid(T: np.ndarray) -> None:
    P = np.array([[100.0, 0, 5, 0], [0, 100.0, 5, 0], [0, 0, 1, 0]])
    with pytest.raises(ValueError, match=r"CameraCalib.T_cam_ego must be a rigid transform"):
        CameraCalib(P=P, T_cam_ego=T, width=10, height=10)


@pytest.mark.parametrize("decimals", [7, 3])
def test_camera_calib_accepts_an_extrinsic_rounded_like_a_calibration_file(decimals: int) -> None:
    """KITTI prints its rotations to ~1e-7; a hand-written config may give three decimals
    (a 5 deg pitch as 0.996 / 0.087). The rotation is made exact, so the inverse is exact."""
    P = np.array([[100.0, 0, 5, 0], [0, 100.0, 5, 0], [0, 0, 1, 0]])
    pitch = math.radians(5.0)
    Ry = np.array([[math.cos(pitch), 0, math.sin(pitch)], [0, 1, 0],
                   [-math.sin(pitch), 0, math.cos(pitch)]])
    T = CameraCalib.level_extrinsics(1.65, 0.0)
    T[:3, :3] = np.round(Ry @ T[:3, :3], decimals)
    cam = CameraCalib(P=P, T_cam_ego=T, width=10, height=10)
    np.testing.assert_allclose(cam.T_ego_cam @ cam.T_cam_ego, np.eye(4), atol=1e-12)
    np.testing.assert_allclose(cam.T_cam_ego, T, atol=10.0 ** -decimals)
