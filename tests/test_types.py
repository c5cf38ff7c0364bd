"""The shared measurement / track dataclasses validate their inputs on construction."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fusionmot import CameraMeasurement, EgoMotion, LidarMeasurement, Track, TrackStatus


def test_ego_motion_defaults_and_checks():
    ego = EgoMotion(8, 0.1)
    assert (ego.v, ego.omega, ego.vy) == (8.0, 0.1, 0.0)
    for bad in (dict(v=math.nan, omega=0.0), dict(v=1.0, omega=math.inf), dict(v="1", omega=0)):
        with pytest.raises(ValueError, match="EgoMotion"):
            EgoMotion(**bad)


def test_lidar_measurement_checks():
    z = LidarMeasurement(1.0, 2.0, covariance=np.eye(2) * 0.01, n_points=12)
    np.testing.assert_array_equal(z.position, [1.0, 2.0])
    with pytest.raises(ValueError):
        z.covariance[0, 0] = 5.0  # read-only
    with pytest.raises(ValueError, match="LidarMeasurement.x"):
        LidarMeasurement(math.nan, 0.0)
    with pytest.raises(ValueError, match="symmetric"):
        LidarMeasurement(0.0, 0.0, covariance=np.array([[1.0, 0.2], [0.0, 1.0]]))
    with pytest.raises(ValueError, match="positive definite"):
        LidarMeasurement(0.0, 0.0, covariance=np.zeros((2, 2)))
    with pytest.raises(ValueError, match="shape"):
        LidarMeasurement(0.0, 0.0, covariance=np.eye(3))
    assert type(LidarMeasurement(0.0, 0.0, n_points=np.int64(7)).n_points) is int
    for bad in (-1, 2.5, "12", True):
        with pytest.raises(ValueError, match="LidarMeasurement.n_points"):
            LidarMeasurement(0.0, 0.0, n_points=bad)


def test_camera_measurement_checks():
    z = CameraMeasurement(10, 1, 4.0, "car", 0.5, dims=(4, 2, 1.5), z=0.8, box2d=(0, 0, 5, 5))
    assert z.dims == (4.0, 2.0, 1.5) and z.box2d == (0.0, 0.0, 5.0, 5.0)
    assert z.psi == 4.0  # any finite heading; the tracker wraps it
    with pytest.raises(ValueError, match="cls"):
        CameraMeasurement(1, 1, 0, "")
    with pytest.raises(ValueError, match="score"):
        CameraMeasurement(1, 1, 0, "car", score=1.5)
    with pytest.raises(ValueError, match="dims"):
        CameraMeasurement(1, 1, 0, "car", dims=(1, -1, 1))
    with pytest.raises(ValueError, match="psi"):
        CameraMeasurement(1, 1, math.inf, "car")
    with pytest.raises(ValueError, match="CameraMeasurement.z"):
        CameraMeasurement(1, 1, 0, "car", z=math.nan)
    with pytest.raises(ValueError, match="CameraMeasurement.box2d"):
        CameraMeasurement(1, 1, 0, "car", box2d=(0, 0, 5))
    with pytest.raises(ValueError, match="CameraMeasurement.box2d"):
        CameraMeasurement(1, 1, 0, "car", box2d=(0, 0, math.inf, 5))
    with pytest.raises(ValueError, match=r"box2d must be \(x1, y1, x2, y2\) with x1 <= x2"):
        CameraMeasurement(1, 1, 0, "car", box2d=(10, 0, 5, 5))  # corners swapped
    assert CameraMeasurement(1, 1, 0, "car", box2d=(5, 0, 5, 5)).box2d == (5.0, 0.0, 5.0, 5.0)
    with pytest.raises(ValueError, match="CameraMeasurement.covariance"):
        CameraMeasurement(1, 1, 0, "car", covariance=np.eye(2))
    with pytest.raises(ValueError, match="CameraMeasurement.cls"):
        CameraMeasurement(1, 1, 0, 3)  # type: ignore[arg-type]


def test_camera_measurement_other_scores():
    z = CameraMeasurement(1, 1, 0, "pedestrian", 0.4, other_scores=[["cyclist", 0.7]])
    assert z.other_scores == (("cyclist", 0.7),)  # a tuple of pairs: hashable, frozen
    assert CameraMeasurement(1, 1, 0, "car").other_scores == ()
    bad = [
        ((("pedestrian", 0.5),), r"other_scores\[0\] class must be .* other than cls"),
        ((("cyclist", 0.5), ("cyclist", 0.6)), r"other_scores\[1\] class .* not repeated"),
        ((("", 0.5),), r"other_scores\[0\] class must be a non-empty str"),
        ((("cyclist", 1.5),), r"other_scores\[0\] score must be in \[0, 1\]"),
        ((("cyclist", math.nan),), r"other_scores\[0\] score"),
        (("cyclist", 0.5), r"other_scores must be \(class, score\) pairs"),
        (5, r"other_scores must be \(class, score\) pairs"),
    ]
    for value, msg in bad:
        with pytest.raises(ValueError, match=msg):
            CameraMeasurement(1, 1, 0, "pedestrian", other_scores=value)


def test_track_defaults():
    trk = Track(id=3, cls="car", state=np.zeros(5), covariance=np.eye(5))
    assert trk.status is TrackStatus.TENTATIVE and not trk.is_confirmed
    assert trk.hits == 1 and trk.history == [True] and trk.age == 0
    assert trk.last_update == "birth" and trk.camera_index is None and trk.lidar_index is None
    assert trk.class_votes == {}
    other = Track(id=4, cls="car", state=np.zeros(5), covariance=np.eye(5))
    other.history.append(False)
    assert trk.history == [True]  # no shared mutable defaults
