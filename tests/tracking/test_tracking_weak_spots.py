"""Single-modality weak spots, in scenes built here (independent of the simulator): a car
crossing the ego's path seen by LiDAR alone, and a cyclist beside the ego seen by the camera
alone."""

from __future__ import annotations

import math

import numpy as np
import pytest
from tracking_scenario import surface_centroid

from fusionmot import CameraMeasurement, EgoMotion, LidarMeasurement, Tracker, TrackerConfig
from fusionmot.config import packaged_config


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_lidar_only_follows_a_car_crossing_the_ego_path(seed):
    """A car crossing 20 m ahead at 9 m/s, broadside, seen as face-hit centroids. Born from a
    cluster alone, its heading is unknown: a polar state at v = 0 can move only along its birth
    heading (0, across the car's path), so the track lost the car every few frames (6-10 id
    switches, heading 90 deg off, speed near 0)."""
    rng = np.random.default_rng(seed)
    tracker = Tracker(TrackerConfig.from_yaml(packaged_config("lidar_only")))
    ids, heading_err, speed = set(), [], []
    for k in range(60):
        t = 0.1 * k
        centre = np.array([20.0 - 5.0 * t, -20.0 + 9.0 * t])  # ego at 5 m/s
        z = surface_centroid(centre, math.pi / 2, 4.5, 1.8) + rng.normal(0, 0.05, 2)
        out = tracker.step(t, EgoMotion(5.0, 0.0), lidar=[LidarMeasurement(*z)])
        ids |= {trk.id for trk in out}
        if k >= 10 and out:
            heading_err.append(abs(_wrap(out[0].state[2] - math.pi / 2)))
            speed.append(out[0].state[3])
    assert len(ids) == 1
    assert len(speed) == 50  # confirmed in every frame after the first second
    assert np.degrees(np.median(heading_err)) < 3.0
    assert np.median(speed) == pytest.approx(9.0, abs=0.5)  # the surface centroid lags a bit


@pytest.mark.parametrize(("v_ego", "v_cyclist"), [(4.0, 4.0), (8.0, 4.0), (0.0, -4.0)])
def test_camera_only_confirms_a_cyclist_riding_beside_the_ego(v_ego, v_cyclist):
    """A cyclist 3 m to the ego's right at 4 m/s (alongside, being overtaken, oncoming),
    detected in 85 % of frames with scores uniform in 0.5-1.0, heading noise 12 deg and a
    position error of 4 % of the range along the ray (the report of a camera-only failure)."""
    rng = np.random.default_rng(0)
    tracker = Tracker(TrackerConfig.from_yaml(packaged_config("camera_only")))
    confirmed, frames = 0, 0
    for k in range(40):
        t = 0.1 * k
        x, y = 12.0 + (v_cyclist - v_ego) * t, -3.0
        if x < 3.0:
            break
        frames += 1
        dets = []
        if rng.random() < 0.85:
            r, b = math.hypot(x, y), math.atan2(y, x)
            e = rng.normal(0, 0.04 * r)
            psi = (0.0 if v_cyclist > 0 else math.pi) + rng.normal(0, math.radians(12))
            dets.append(CameraMeasurement(x + e * math.cos(b), y + e * math.sin(b),
                                          _wrap(psi), "cyclist", float(rng.uniform(0.5, 1.0))))
        out = tracker.step(t, EgoMotion(v_ego, 0.0), camera=dets)
        confirmed += bool(out)
        if out:
            assert np.hypot(out[0].state[0] - x, out[0].state[1] - y) < 1.0
    assert confirmed >= frames - 3
