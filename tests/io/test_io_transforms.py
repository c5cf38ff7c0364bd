"""Quaternions and the TF buffer, against scipy's rotations and hand-chained transforms."""

from __future__ import annotations

import math
from types import SimpleNamespace as NS

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fusionmot.geometry import make_transform
from fusionmot.io.transforms import (
    TfBuffer,
    matrix_to_quat,
    normalize_frame,
    quat_to_matrix,
    slerp,
    yaw_from_matrix,
)


def T_of(rotvec, t):
    return make_transform(Rotation.from_rotvec(rotvec).as_matrix(), t)


def tf_msg(items):
    """A TFMessage-like object of (parent, child, stamp, T)."""
    out = []
    for parent, child, stamp, T in items:
        x, y, z, w = Rotation.from_matrix(T[:3, :3]).as_quat()
        sec = int(stamp)
        out.append(NS(
            header=NS(frame_id=parent, stamp=NS(sec=sec, nanosec=round((stamp - sec) * 1e9))),
            child_frame_id=child,
            transform=NS(translation=NS(x=T[0, 3], y=T[1, 3], z=T[2, 3]),
                         rotation=NS(x=x, y=y, z=z, w=w))))
    return NS(transforms=out)


def test_quaternions_match_scipy():
    rng = np.random.default_rng(0)
    for q in rng.normal(size=(20, 4)):
        np.testing.assert_allclose(quat_to_matrix(q), Rotation.from_quat(q).as_matrix(),
                                   atol=1e-12)
        back = np.array(matrix_to_quat(quat_to_matrix(q)))
        qn = q / np.linalg.norm(q) * np.sign(q[3])
        np.testing.assert_allclose(back, qn, atol=1e-9)
    assert yaw_from_matrix(Rotation.from_euler("z", 2.5).as_matrix()) == pytest.approx(2.5)
    with pytest.raises(ValueError, match="non-zero quaternion"):
        quat_to_matrix((0, 0, 0, 0))


def test_slerp_midpoint():
    q0 = Rotation.from_euler("z", 0.2).as_quat()
    q1 = -Rotation.from_euler("z", 1.0).as_quat()  # the other sign: same rotation
    mid = slerp(q0, q1, 0.5)
    assert Rotation.from_quat(mid).as_euler("zyx")[0] == pytest.approx(0.6)


def test_chain_and_inverse_through_a_common_ancestor():
    T_base_top = T_of([0, 0, 0.1], [1.0, 0.0, 1.5])
    T_top_lidar = T_of([0.02, -0.03, 1.2], [0.2, 0.1, 0.3])
    T_base_cam = T_of([-1.2, 0.0, -1.5], [1.8, -0.2, 1.3])
    buf = TfBuffer.from_messages(static=[tf_msg([
        ("/base_link", "roof", 0.0, T_base_top), ("roof", "lidar", 0.0, T_top_lidar),
        ("base_link", "camera_optical", 0.0, T_base_cam)])])
    np.testing.assert_allclose(buf.lookup("base_link", "lidar"), T_base_top @ T_top_lidar,
                               atol=1e-12)
    np.testing.assert_allclose(buf.lookup("camera_optical", "lidar"),
                               np.linalg.inv(T_base_cam) @ T_base_top @ T_top_lidar, atol=1e-12)
    np.testing.assert_allclose(buf.lookup("roof", "base_link"), np.linalg.inv(T_base_top),
                               atol=1e-12)
    np.testing.assert_array_equal(buf.lookup("lidar", "/lidar"), np.eye(4))
    assert normalize_frame("/base_link") == "base_link"


def test_dynamic_transform_interpolated_and_bounded():
    buf = TfBuffer(max_extrapolation=0.05)
    buf.add_message(tf_msg([("base_link", "lidar", 0.0, np.eye(4))]), static=True)
    buf.add_message(tf_msg([("odom", "base_link", 10.0, T_of([0, 0, 0.2], [1, 2, 0]))]),
                    static=False)
    buf.add_message(tf_msg([("odom", "base_link", 11.0, T_of([0, 0, 0.6], [3, 0, 0]))]),
                    static=False)
    T = buf.lookup("odom", "lidar", 10.25)
    np.testing.assert_allclose(T[:3, 3], [1.5, 1.5, 0.0], atol=1e-9)
    assert yaw_from_matrix(T) == pytest.approx(0.3)
    np.testing.assert_allclose(buf.lookup("odom", "lidar", 11.04)[:3, 3], [3, 0, 0])
    np.testing.assert_allclose(buf.lookup("odom", "lidar")[:3, 3], [3, 0, 0])  # latest
    with pytest.raises(ValueError, match=r"'odom' to 'base_link' is not known at t = 11\.1"):
        buf.lookup("odom", "lidar", 11.1)
    with pytest.raises(ValueError, match="9.9"):
        buf.lookup("lidar", "odom", 9.9)


def test_out_of_order_samples_are_sorted():
    buf = TfBuffer()
    for t, x in ((2.0, 20.0), (0.0, 0.0), (1.0, 10.0)):
        buf.set_transform("odom", "base_link", make_transform(np.eye(3), [x, 0, 0]), t=t)
    assert buf.lookup("odom", "base_link", 1.5)[0, 3] == pytest.approx(15.0)


def test_missing_tf_names_both_frames():
    buf = TfBuffer()
    buf.set_transform("base_link", "lidar", np.eye(4), static=True)
    with pytest.raises(ValueError, match=r"no TF from 'camera' to 'base_link'.*'camera' is in no"):
        buf.lookup("base_link", "camera")
    buf.set_transform("map", "gps", np.eye(4), static=True)
    with pytest.raises(ValueError, match="different trees"):
        buf.lookup("base_link", "gps")


def test_tree_violations():
    buf = TfBuffer()
    buf.set_transform("base_link", "lidar", np.eye(4), static=True)
    with pytest.raises(ValueError, match="two parents"):
        buf.set_transform("roof", "lidar", np.eye(4), static=True)
    with pytest.raises(ValueError, match="both on /tf_static and on /tf"):
        buf.set_transform("base_link", "lidar", np.eye(4), static=False)
    with pytest.raises(ValueError, match="non-zero quaternion"):
        bad = tf_msg([("a", "b", 0.0, np.eye(4))])
        bad.transforms[0].transform.rotation = NS(x=0, y=0, z=0, w=0)
        buf.add_message(bad, static=True)


def test_static_republished_replaces():
    buf = TfBuffer()
    buf.set_transform("base_link", "lidar", make_transform(np.eye(3), [1, 0, 0]), static=True)
    buf.set_transform("base_link", "lidar", make_transform(np.eye(3), [2, 0, 0]), static=True)
    assert buf.lookup("base_link", "lidar", 123.0)[0, 3] == 2.0
    assert math.isclose(buf.lookup("lidar", "base_link")[0, 3], -2.0)
