"""CameraInfo, Odometry / TwistStamped and Detection3DArray decoding (hand-worked numbers)."""

from __future__ import annotations

import math
from types import SimpleNamespace as NS

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fusionmot.geometry import CameraCalib, invert_transform, make_transform
from fusionmot.io.config import DEFAULT_CLASS_MAP
from fusionmot.io.messages import (
    camera_calib,
    decode_camera_info,
    decode_detections,
    decode_odometry,
    decode_twist,
)
from fusionmot.io.transforms import TfBuffer


def stamp(t):
    sec = int(t)
    return NS(sec=sec, nanosec=round((t - sec) * 1e9))


def header(t, frame):
    return NS(stamp=stamp(t), frame_id=frame)


def vec(v):
    return NS(x=float(v[0]), y=float(v[1]), z=float(v[2]))


def pose(T):
    x, y, z, w = Rotation.from_matrix(T[:3, :3]).as_quat()
    return NS(position=vec(T[:3, 3]), orientation=NS(x=x, y=y, z=z, w=w))


def rotz(a):
    return Rotation.from_euler("z", a).as_matrix()


# ------------------------------------------------------------------------ CameraInfo

def info_msg(P, *, ros1=False, D=(), R=None, frame="cam", w=640, h=480, binning=0):
    arrays = {"d": np.array(D, float), "k": np.asarray(P)[:, :3].reshape(-1),
              "r": (np.eye(3) if R is None else np.asarray(R)).reshape(-1),
              "p": np.asarray(P).reshape(-1)}
    if ros1:
        arrays = {k.upper(): v for k, v in arrays.items()}
    return NS(header=header(1.0, frame), width=w, height=h, distortion_model="plumb_bob",
              binning_x=binning, binning_y=0,
              roi=NS(x_offset=0, y_offset=0, width=0, height=0, do_rectify=False), **arrays)


@pytest.mark.parametrize("ros1", [False, True])
def test_camera_info_to_calib_matches_the_known_camera(ros1):
    calib = CameraCalib.from_fov(640, 480, 1.1, mount_height=1.4, mount_x=0.3)
    info = decode_camera_info(info_msg(calib.P, ros1=ros1, frame="/cam"), topic="/ci")
    assert info.frame_id == "cam" and not info.distorted
    out = camera_calib(info, invert_transform(calib.T_cam_ego))
    np.testing.assert_allclose(out.P, calib.P)
    np.testing.assert_allclose(out.T_cam_ego, calib.T_cam_ego, atol=1e-12)
    # a point 10 m ahead on the ground projects to the same pixel
    uv, _ = out.project(np.array([[10.0, 0.0, 0.0]]))
    uv0, _ = calib.project(np.array([[10.0, 0.0, 0.0]]))
    np.testing.assert_allclose(uv, uv0)


def test_rectified_frame_turned_by_R():
    calib = CameraCalib.from_fov(640, 480, 1.1)
    R = rotz(0.05)
    info = decode_camera_info(info_msg(calib.P, R=R, D=(0.1, 0, 0, 0, 0)))
    assert info.distorted
    out = camera_calib(info, invert_transform(calib.T_cam_ego))
    np.testing.assert_allclose(out.T_cam_ego, make_transform(R, np.zeros(3)) @ calib.T_cam_ego,
                               atol=1e-12)


def test_camera_info_errors():
    with pytest.raises(ValueError, match="'/ci' has P = 0: the camera is not calibrated"):
        decode_camera_info(info_msg(np.zeros((3, 4))), topic="/ci")
    P = CameraCalib.from_fov(640, 480, 1.1).P
    with pytest.raises(ValueError, match="binning"):
        decode_camera_info(info_msg(P, binning=2))
    with pytest.raises(ValueError, match="image size 0x480"):
        decode_camera_info(info_msg(P, w=0))


# ------------------------------------------------------------------------ odometry

def odom_msg(t, child, T_odom_child, lin, ang, frame="odom"):
    return NS(header=header(t, frame), child_frame_id=child,
              pose=NS(pose=pose(T_odom_child), covariance=np.zeros(36)),
              twist=NS(twist=NS(linear=vec(lin), angular=vec(ang)), covariance=np.zeros(36)))


def test_odometry_in_base_frame():
    T = make_transform(rotz(0.4), [10.0, 3.0, 0.0])
    s = decode_odometry(odom_msg(5.5, "base_link", T, (6.0, 0.1, 0), (0, 0, -0.2)), topic="/o")
    assert (s.t, s.v, s.vy, s.omega) == (5.5, 6.0, 0.1, -0.2)
    assert s.pose == pytest.approx((10.0, 3.0, 0.4))
    assert s.frame_id == "odom"
    assert s.ego().v == 6.0


def test_odometry_of_an_offset_rotated_child_frame_moved_to_base():
    # IMU 1 m ahead, 0.5 m left, its x axis along the base's y axis. The base moves at 5 m/s
    # and turns at 0.2 rad/s: the IMU origin moves at v + w x p = (5 - 0.1, 0.2, 0) in base
    # axes, i.e. (0.2, -4.9, 0) in IMU axes.
    T_base_imu = make_transform(rotz(math.pi / 2), [1.0, 0.5, 0.0])
    tf = TfBuffer()
    tf.set_transform("base_link", "imu", T_base_imu, static=True)
    T_odom_base = make_transform(rotz(0.4), [10.0, 3.0, 0.0])
    msg = odom_msg(1.0, "imu", T_odom_base @ T_base_imu, (0.2, -4.9, 0.0), (0.0, 0.0, 0.2))
    s = decode_odometry(msg, tf=tf)
    assert s.v == pytest.approx(5.0) and s.vy == pytest.approx(0.0, abs=1e-12)
    assert s.omega == pytest.approx(0.2)
    assert s.pose == pytest.approx((10.0, 3.0, 0.4))
    with pytest.raises(ValueError, match="frame 'imu', not 'base_link', and no TF"):
        decode_odometry(msg, tf=None, topic="/odom")


def test_twist_only_odometry_and_twist_stamped():
    zero = NS(position=vec((0, 0, 0)), orientation=NS(x=0, y=0, z=0, w=0))
    msg = odom_msg(1.0, "", np.eye(4), (3.0, 0, 0), (0, 0, 0.1))
    msg.pose.pose = zero
    s = decode_odometry(msg)
    assert s.pose is None and s.v == 3.0
    tw = NS(header=header(2.0, ""), twist=NS(linear=vec((4, 0, 0)), angular=vec((0, 0, 0.3))))
    s = decode_twist(tw)
    assert (s.t, s.v, s.omega, s.pose) == (2.0, 4.0, 0.3, None)
    tw.twist.linear.x = float("nan")
    with pytest.raises(ValueError, match="'/tw': v must be finite"):
        decode_twist(tw, topic="/tw")


# ------------------------------------------------------------------------ detections

def det(T_frame_box, size, hyps, *, ros1=False, cov=None, frame=""):
    results = []
    for i, (cid, score) in enumerate(hyps):
        pc = NS(pose=pose(T_frame_box),
                covariance=(np.zeros(36) if cov is None or i else np.asarray(cov).reshape(-1)))
        if ros1:
            results.append(NS(id=cid, score=score, pose=pc))
        else:
            results.append(NS(hypothesis=NS(class_id=cid, score=score), pose=pc))
    return NS(header=header(3.0, frame), results=results,
              bbox=NS(center=pose(T_frame_box), size=vec(size)))


def array(frame, dets):
    return NS(header=header(3.0, frame), detections=dets)


CAM = CameraCalib.from_fov(640, 480, 1.1, mount_height=1.5, mount_x=1.0)


def cam_tf():
    tf = TfBuffer()
    tf.set_transform("base_link", "cam", CAM.T_ego_cam, static=True)
    return tf


def test_detection_in_the_camera_frame_moved_to_base():
    T_base_box = make_transform(rotz(0.5), [12.0, -2.0, 0.8])
    msg = array("cam", [det(CAM.T_cam_ego @ T_base_box, (4.2, 1.8, 1.5),
                            [("Car", 0.8), ("cyclist", 0.3), ("person", 0.1), ("Vehicle", 0.5)])])
    out, dropped = decode_detections(msg, tf=cam_tf(), class_map=DEFAULT_CLASS_MAP, topic="/d")
    assert not dropped
    (m,) = out
    assert (m.x, m.y, m.z) == pytest.approx((12.0, -2.0, 0.8))
    assert m.psi == pytest.approx(0.5)
    assert m.dims == pytest.approx((4.2, 1.8, 1.5))
    assert (m.cls, m.score) == ("car", 0.8)
    assert m.other_scores == (("cyclist", 0.3), ("pedestrian", 0.1))  # "vehicle" is car too


def test_box_axes_when_the_box_is_aligned_with_the_optical_frame():
    # identity orientation in the optical frame: box x = right (base -y), box y = down
    # (vertical, so the height), box z = forward (base x)
    T_cam_box = make_transform(np.eye(3), CAM.ego_to_cam(np.array([[9.0, 1.0, 0.7]]))[0])
    msg = array("cam", [det(T_cam_box, (1.9, 1.6, 4.5), [("car", 0.9)])])
    (m,), _ = decode_detections(msg, tf=cam_tf(), class_map=DEFAULT_CLASS_MAP)
    assert m.psi == pytest.approx(-math.pi / 2)
    assert m.dims == pytest.approx((1.9, 4.5, 1.6))
    assert (m.x, m.y, m.z) == pytest.approx((9.0, 1.0, 0.7))


def test_detection_covariance_rotated_into_base():
    cov = np.diag([0.04, 1.0, 0.25, 0.3, 0.01, 0.2])  # optical x, y, z, rot x, y, z
    T_base_box = make_transform(np.eye(3), [10.0, 0.0, 0.5])
    msg = array("cam", [det(CAM.T_cam_ego @ T_base_box, (4, 2, 1.5), [("car", 0.9)], cov=cov)])
    (m,), _ = decode_detections(msg, tf=cam_tf(), class_map=DEFAULT_CLASS_MAP)
    # base x = optical z, base y = -optical x, yaw = -(rotation about optical y)
    np.testing.assert_allclose(m.covariance, np.diag([0.25, 0.04, 0.01]), atol=1e-12)
    (m,), _ = decode_detections(msg, tf=cam_tf(), class_map=DEFAULT_CLASS_MAP,
                                use_covariance=False)
    assert m.covariance is None


def test_ros1_layout_with_integer_ids_in_base_frame():
    T = make_transform(rotz(-0.3), [5.0, 1.0, 0.9])
    msg = array("base_link", [det(T, (0.6, 0.6, 1.7), [(1, 0.7), (2, 0.2)], ros1=True)])
    (m,), _ = decode_detections(msg, tf=None, class_map={"1": "pedestrian", "2": "cyclist"})
    assert (m.cls, m.score, m.other_scores) == ("pedestrian", 0.7, (("cyclist", 0.2),))
    assert (m.x, m.y, m.psi) == pytest.approx((5.0, 1.0, -0.3))


def test_unknown_ignored_and_empty_classes():
    T = make_transform(np.eye(3), [5.0, 1.0, 0.9])
    msg = array("base_link", [det(T, (1, 1, 1), [("truck", 0.9), ("car", 0.2)]),
                              det(T, (1, 1, 1), [("traffic_light", 0.99)]),
                              det(T, (1, 1, 1), []),
                              det(T, (0, 0, 0), [("car", 0.6)])])
    with pytest.raises(ValueError, match=r"'/dets'.*detection 0 has class 'truck'"):
        decode_detections(msg, tf=None, class_map=DEFAULT_CLASS_MAP, topic="/dets")
    out, dropped = decode_detections(msg, tf=None, class_map=DEFAULT_CLASS_MAP,
                                     ignore_classes=("traffic_light",), unknown_class="drop")
    assert dropped == {"unknown:truck": 1, "ignored:traffic_light": 1, "no_hypothesis": 1}
    (m,) = out
    assert m.cls == "car" and m.dims is None  # a zero size is no size


def test_detection_errors_name_topic():
    T = make_transform(np.eye(3), [5.0, 1.0, 0.9])
    msg = array("lidar_top", [det(T, (1, 1, 1), [("car", 0.9)])])
    with pytest.raises(ValueError, match="no TF from 'lidar_top' to 'base_link'"):
        decode_detections(msg, tf=TfBuffer(), class_map=DEFAULT_CLASS_MAP)
    msg = array("base_link", [det(T, (1, 1, 1), [("car", 1.5)])])
    with pytest.raises(ValueError, match=r"'/d': detection 0 \(class 'car'\).*score"):
        decode_detections(msg, tf=None, class_map=DEFAULT_CLASS_MAP, topic="/d")
