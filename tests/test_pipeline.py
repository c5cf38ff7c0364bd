"""Pipeline wiring: raw data and injected measurements reach the tracker unchanged."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from fusionmot import CameraMeasurement, EgoMotion, LidarMeasurement, Tracker, TrackerConfig
from fusionmot.geometry import Box3D
from fusionmot.pipeline import Measurements, Pipeline
from fusionmot.sim.camera import zed2i_calib
from fusionmot.sim.lidar import LidarSimulator
from fusionmot.sim.world import SceneObject, World


@dataclass
class _Cluster:
    x: float
    y: float

    def to_measurement(self) -> LidarMeasurement:
        return LidarMeasurement(self.x, self.y)


class _Proc:
    def __init__(self) -> None:
        self.calls = 0

    def process(self, points: np.ndarray) -> list[_Cluster]:
        self.calls += 1
        return [_Cluster(float(points[:, 0].mean()), float(points[:, 1].mean()))]


class _Det:
    def detect(self, image: np.ndarray, calib: object) -> list[CameraMeasurement]:
        return [CameraMeasurement(10.2, 0.1, 0.0, "car", 0.9)]


class _RecordingTracker:
    def __init__(self) -> None:
        self.seen: list[tuple[float, list, list]] = []

    def step(self, t, ego, lidar=(), camera=()):
        self.seen.append((t, list(lidar), list(camera)))
        return []


def test_raw_inputs_are_processed_and_forwarded() -> None:
    rec = _RecordingTracker()
    pipe = Pipeline(_Proc(), _Det(), rec)
    pts = np.array([[10.0, 0.0, 0.5, 0.1], [10.4, 0.2, 0.7, 0.1]])
    pipe.step(0.0, EgoMotion(5.0, 0.0), points=pts, image=np.zeros((4, 4, 3), np.uint8),
              calib=zed2i_calib())
    t, lidar, camera = rec.seen[0]
    assert lidar == [LidarMeasurement(10.2, 0.1)]
    assert camera[0].cls == "car"
    assert pipe.last.clusters[0].x == pytest.approx(10.2)


def test_injected_measurements_and_missing_sensors() -> None:
    rec = _RecordingTracker()
    proc = _Proc()
    pipe = Pipeline(proc, None, rec)
    z = [LidarMeasurement(3.0, 1.0)]
    pipe.step(0.0, EgoMotion(0.0, 0.0), lidar=z)
    pipe.step(0.1, EgoMotion(0.0, 0.0))
    assert rec.seen[0][1] == z and rec.seen[1][1] == [] and proc.calls == 0
    m = pipe.measure(camera=[CameraMeasurement(1.0, 2.0, 0.0, "car")])
    assert isinstance(m, Measurements) and len(m.camera) == 1 and m.lidar == []


def test_bad_wiring_raises() -> None:
    pipe = Pipeline(None, None, _RecordingTracker())
    with pytest.raises(ValueError, match="lidar_processor"):
        pipe.step(0.0, EgoMotion(0.0, 0.0), points=np.zeros((3, 4)))
    with pytest.raises(ValueError, match="camera_detector"):
        pipe.step(0.0, EgoMotion(0.0, 0.0), image=np.zeros((4, 4, 3)))
    with pytest.raises(ValueError, match="CameraCalib"):
        Pipeline(None, _Det(), _RecordingTracker()).measure(image=np.zeros((4, 4, 3)))
    with pytest.raises(ValueError, match="either points"):
        Pipeline(_Proc(), None, _RecordingTracker()).measure(
            points=np.zeros((3, 4)), lidar=[LidarMeasurement(0.0, 0.0)]
        )
    with pytest.raises(ValueError, match="tracker"):
        Pipeline(None, None, object())
    with pytest.raises(ValueError, match="process"):
        Pipeline(object(), None, _RecordingTracker())


@pytest.mark.slow  # numba compiles the LiDAR processor on first use
def test_real_processor_and_tracker_on_a_simulated_car() -> None:
    lidar = pytest.importorskip("fusionmot.lidar")
    car = SceneObject(1, "car", Box3D(12.0, 2.0, 0.75, 4.0, 1.7, 1.5, 0.0), moving=True)
    sim = LidarSimulator("HDL-64E-fast")
    pipe = Pipeline(lidar.LidarProcessor(lidar.LidarConfig()), None,
                    Tracker(TrackerConfig(mode="lidar")))
    for k in range(4):
        t = 0.1 * k
        world = World(t, (SceneObject(1, "car", Box3D(12.0, 2.0, 0.75, 4.0, 1.7, 1.5, 0.0)),))
        tracks = pipe.step(t, EgoMotion(0.0, 0.0), points=sim.scan(world, rng=k).points)
    near = [z for z in pipe.last.lidar if abs(z.y - car.box.y) < 1.5 and abs(z.x - 11.0) < 2.0]
    assert near
    biggest = max(near, key=lambda z: z.n_points)
    # the centroid of the visible (rear, nearer) surface lies between the rear face and centre
    assert 9.9 < biggest.x < 12.0
    assert any(np.hypot(*(trk.position - biggest.position)) < 0.5 for trk in tracks)
