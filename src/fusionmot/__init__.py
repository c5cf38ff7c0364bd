"""fusionmot: camera-LiDAR fusion multi-object tracking (Pieroni et al.).

The public API is small and stable::

    from fusionmot import Tracker, TrackerConfig, EgoMotion, LidarMeasurement, CameraMeasurement
    tracker = Tracker(TrackerConfig())
    tracks = tracker.step(t=0.1, ego=EgoMotion(v=8.0, omega=0.05), lidar=[...], camera=[...])

Sensor processing lives in :mod:`fusionmot.lidar` and :mod:`fusionmot.camera`, datasets in
:mod:`fusionmot.datasets`, the simulator in :mod:`fusionmot.sim` and metrics in
:mod:`fusionmot.eval`.
"""

from .tracking import StreamTracker, Tracker, TrackerConfig
from .types import CameraMeasurement, EgoMotion, LidarMeasurement, Track, TrackStatus

__all__ = [
    "Tracker",
    "StreamTracker",
    "TrackerConfig",
    "EgoMotion",
    "LidarMeasurement",
    "CameraMeasurement",
    "Track",
    "TrackStatus",
]

__version__ = "0.1.0"
