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


def test_a_pipeline_without_a_tracker_only_measures_and_times_each_sensor() -> None:
    pipe = Pipeline(_Proc(), _Det())
    pts = np.array([[10.0, 0.0, 0.5, 0.1], [10.4, 0.2, 0.7, 0.1]])
    m = pipe.measure(pts, np.zeros((4, 4, 3), np.uint8), zed2i_calib())
    assert m.lidar == [LidarMeasurement(10.2, 0.1)] and m.camera[0].cls == "car"
    assert set(m.seconds) == {"lidar", "camera"} and all(s >= 0 for s in m.seconds.values())
    # injected measurements ran no processing, so they have no time
    injected = pipe.measure(lidar=[LidarMeasurement(1.0, 0.0)],
                            camera=[CameraMeasurement(1.0, 2.0, 0.0, "car")])
    assert injected.seconds == {}
    assert pipe.measure(pts).seconds.keys() == {"lidar"}
    with pytest.raises(ValueError, match="no tracker"):
        pipe.step(0.0, EgoMotion(0.0, 0.0), points=pts)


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


class _GroundProc(_Proc):
    """Ground is every point whose fourth column is 0 (NaN rows are left out, as by
    LidarProcessor)."""

    def process(self, points: np.ndarray) -> list[_Cluster]:
        return super().process(points[np.all(np.isfinite(points), axis=1)])

    def ground_mask(self, points: np.ndarray) -> np.ndarray:
        return np.asarray(points)[:, 3] == 0.0


class _GroundDet:
    def __init__(self) -> None:
        self.grounds: list[object] = []

    def detect(self, image: np.ndarray, calib: object, ground: object = None) -> list:
        self.grounds.append(ground)
        return []


def _sloped_scan() -> np.ndarray:
    """A road rising 5 % along x (points every 0.5 m) and two points of an object."""
    x, y = np.meshgrid(np.arange(2.0, 40.0, 0.5), np.arange(-6.0, 6.0, 0.5))
    road = np.column_stack([x.ravel(), y.ravel(), 0.05 * x.ravel(), np.zeros(x.size)])
    car = np.array([[20.0, 0.0, 2.0, 0.5], [20.5, 0.5, 2.2, 0.5]])
    return np.vstack([road, car])


def test_the_lidar_ground_reaches_the_camera_only_when_asked() -> None:
    from fusionmot.lidar.surface import GroundSurface

    pts = _sloped_scan()
    pts[0, :3] = np.nan  # a bad row is neither ground nor obstacle
    det = _GroundDet()
    pipe = Pipeline(_GroundProc(), det, _RecordingTracker(), lidar_ground=True)
    image = np.zeros((4, 4, 3), np.uint8)
    pipe.step(0.0, EgoMotion(0.0, 0.0), points=pts, image=image, calib=zed2i_calib())
    ground = det.grounds[-1]
    assert isinstance(ground, GroundSurface) and pipe.last.ground is ground
    x = np.array([10.0, 30.0])
    # within the low quantile's bias on a grade (GroundSurface: up to 5 % x 2 m / 2 = 5 cm)
    np.testing.assert_allclose(ground(x, np.array([0.0, 3.0])), 0.05 * x, atol=0.05)
    pipe.step(0.1, EgoMotion(0.0, 0.0), image=image, calib=zed2i_calib())  # no scan: no ground
    assert det.grounds[-1] is None and pipe.last.ground is None
    plain = Pipeline(_GroundProc(), det, _RecordingTracker())
    plain.step(0.2, EgoMotion(0.0, 0.0), points=pts, image=image, calib=zed2i_calib())
    assert det.grounds[-1] is None


def test_the_pipeline_reuses_the_mask_that_process_left() -> None:
    """A processor that keeps ``last_ground_mask`` is not asked for a second ground removal."""

    class _Keeping(_GroundProc):
        def __init__(self) -> None:
            super().__init__()
            self.mask_calls = 0

        def process(self, points: np.ndarray) -> list[_Cluster]:
            self.last_ground_mask = super().ground_mask(points)
            return super().process(points)

        def ground_mask(self, points: np.ndarray) -> np.ndarray:
            self.mask_calls += 1
            return super().ground_mask(points)

    proc, det = _Keeping(), _GroundDet()
    pipe = Pipeline(proc, det, _RecordingTracker(), lidar_ground=True)
    pipe.step(0.0, EgoMotion(0.0, 0.0), points=_sloped_scan(), image=np.zeros((4, 4, 3), np.uint8),
              calib=zed2i_calib())  # fmt: skip
    assert proc.mask_calls == 0 and det.grounds[-1] is not None


def test_a_scan_without_ground_falls_back_to_no_ground(caplog: pytest.LogCaptureFixture) -> None:
    det = _GroundDet()
    pipe = Pipeline(_GroundProc(), det, _RecordingTracker(), lidar_ground=True)
    walls = np.array([[10.0, 0.0, 1.0, 0.2], [10.0, 1.0, 2.0, 0.2]])
    with caplog.at_level("WARNING", logger="fusionmot.pipeline"):
        pipe.step(0.0, EgoMotion(0.0, 0.0), points=walls, image=np.zeros((4, 4, 3), np.uint8),
                  calib=zed2i_calib())  # fmt: skip
    assert det.grounds == [None]
    assert "no LiDAR ground" in caplog.text


def test_lidar_ground_needs_a_ground_mask_and_a_detector_that_takes_it() -> None:
    with pytest.raises(ValueError, match="ground_mask"):
        Pipeline(_Proc(), _GroundDet(), _RecordingTracker(), lidar_ground=True)
    with pytest.raises(ValueError, match="takes ground="):
        Pipeline(_GroundProc(), _Det(), _RecordingTracker(), lidar_ground=True)
    with pytest.raises(ValueError, match="lidar_ground must be True or False"):
        Pipeline(_GroundProc(), _GroundDet(), _RecordingTracker(), lidar_ground=1)  # type: ignore[arg-type]


@pytest.mark.slow  # renders a frame, scans it and runs the shipped detector and refiners
def test_the_lidar_ground_places_the_camera_s_cars_on_a_hill() -> None:
    """``examples/camera_lidar_ground.py``: three cars 22-38 m ahead on a 4 % rise that starts
    at 10 m (0.5-1.1 m above the ego's plane). Camera-only (default refiner, flat ground)
    against the pipeline that hands the refiner trained for a known ground the LiDAR's ground
    of the same instant."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "examples" / "camera_lidar_ground.py"
    spec = importlib.util.spec_from_file_location("camera_lidar_ground", path)
    assert spec is not None and spec.loader is not None
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    _, errors = example.hill_errors()
    assert max(errors["LiDAR ground"]) < 0.75, errors
    assert sum(errors["LiDAR ground"]) < 0.5 * sum(errors["camera only"]), errors
