"""One processor per sensor plus one tracker: raw points and images in, tracks out.

::

    from fusionmot import Tracker, TrackerConfig, EgoMotion
    from fusionmot.lidar import LidarProcessor, LidarConfig
    from fusionmot.camera import MonoDetector
    from fusionmot.pipeline import Pipeline

    pipe = Pipeline(LidarProcessor(LidarConfig()), MonoDetector.pretrained(), Tracker())
    tracks = pipe.step(t, EgoMotion(v, omega), points=points, image=image, calib=calib)

Either sensor may be missing in a frame (pass ``None``), and precomputed measurements can be
injected instead of raw data (``lidar=[...]`` / ``camera=[...]``), e.g. from the simulator's
detection-noise model or from a KITTI detection file. :meth:`Pipeline.measure` runs only the
sensor processing, so the same measurements can be fed to several trackers (as the demo does
for the camera-only, LiDAR-only and fused modes); such a pipeline needs no tracker
(``Pipeline(processor, detector)``). :class:`Measurements` records the seconds each sensor's
processing took.

With ``lidar_ground=True``, a frame that has both a scan and an image hands the camera the
ground the LiDAR measured: the processor's ground mask
(:meth:`fusionmot.lidar.LidarProcessor.ground_mask`) and
:class:`fusionmot.lidar.surface.GroundSurface` give ``ground(x, y) -> z``, passed as
``detect(image, calib, ground=...)``. A monocular detector reads depth from where an object
touches the road, so on a rise or dip this is what keeps its depth right (with the depth
refiner trained for a known ground, ``MonoDetector.pretrained(DetectorConfig(
refine_depth=True), ground_rows=True)``; ``docs/camera.md#ground_rows``). The scan and the
image must be of the same instant, both in the ego frame. It costs one
:class:`~fusionmot.lidar.surface.GroundSurface` per frame (``docs/results.md#ground-surface``);
the ground mask is the one ``process`` left in ``last_ground_mask``
(:class:`~fusionmot.lidar.LidarProcessor`), or a second ground removal (``ground_mask``) for a
processor that keeps none (:func:`lidar_ground_model`, which ``fusionmot demo`` uses too:
``demo.cnn_lidar_ground``).
"""

from __future__ import annotations

import inspect
import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from .geometry import CameraCalib
from .types import CameraMeasurement, EgoMotion, LidarMeasurement, Track

__all__ = [
    "CameraDetectorLike", "LidarProcessorLike", "Measurements", "Pipeline", "lidar_ground_model"
]

logger = logging.getLogger(__name__)


@runtime_checkable
class CameraDetectorLike(Protocol):
    """Anything that turns an image into 3D detections (e.g. ``MonoDetector``)."""

    def detect(self, image: np.ndarray, calib: CameraCalib) -> list[CameraMeasurement]: ...


@runtime_checkable
class LidarProcessorLike(Protocol):
    """Anything that turns a point cloud into clusters with ``to_measurement()``."""

    def process(self, points: np.ndarray) -> Sequence[Any]: ...


@dataclass
class Measurements:
    """The sensor-processing output of one frame.

    Attributes
    ----------
    lidar : list of LidarMeasurement
        Cluster centroids.
    camera : list of CameraMeasurement
        3D detections.
    clusters : list
        The LiDAR processor's cluster objects (for visualisation), empty when the LiDAR
        measurements were injected.
    ground : callable or None
        The ground model handed to the camera (``Pipeline(lidar_ground=True)``), else None.
    seconds : dict of str to float
        Wall-clock time [s] of the processing that ran: ``"lidar"`` (the LiDAR processor) and
        ``"camera"`` (the ground model, if any, and the detector); a sensor whose measurements
        were injected or missing has no entry.
    """

    lidar: list[LidarMeasurement] = field(default_factory=list)
    camera: list[CameraMeasurement] = field(default_factory=list)
    clusters: list[Any] = field(default_factory=list)
    ground: Any = None
    seconds: dict[str, float] = field(default_factory=dict)


class Pipeline:
    """Wire a LiDAR processor and a camera detector to a tracker.

    Parameters
    ----------
    lidar_processor : LidarProcessorLike or None
        ``process(points) -> clusters``; each cluster has ``to_measurement()``.
    camera_detector : CameraDetectorLike or None
        ``detect(image, calib) -> list[CameraMeasurement]``.
    tracker : fusionmot.Tracker or None
        Anything with ``step(t, ego, lidar=..., camera=...) -> list[Track]``; None for a
        pipeline that only measures (:meth:`measure`; :meth:`step` then raises).
    lidar_ground : bool
        Give the camera detector the LiDAR's ground (module docstring). Needs a processor
        with ``ground_mask(points)`` and a detector whose ``detect`` takes ``ground=``.
    """

    def __init__(
        self,
        lidar_processor: LidarProcessorLike | None,
        camera_detector: CameraDetectorLike | None,
        tracker: Any = None,
        lidar_ground: bool = False,
    ) -> None:
        if lidar_processor is not None and not callable(getattr(lidar_processor, "process", None)):
            raise ValueError(
                f"lidar_processor must have process(points), got {type(lidar_processor).__name__}"
            )
        if camera_detector is not None and not callable(getattr(camera_detector, "detect", None)):
            raise ValueError(
                "camera_detector must have detect(image, calib), "
                f"got {type(camera_detector).__name__}"
            )
        if tracker is not None and not callable(getattr(tracker, "step", None)):
            raise ValueError(f"tracker must have step(t, ego, ...), got {type(tracker).__name__}")
        if not isinstance(lidar_ground, bool):
            raise ValueError(f"lidar_ground must be True or False, got {lidar_ground!r}")
        if lidar_ground:
            if not callable(getattr(lidar_processor, "ground_mask", None)):
                raise ValueError(
                    "lidar_ground=True needs a lidar_processor with ground_mask(points), got "
                    f"{type(lidar_processor).__name__}"
                )
            detect = getattr(camera_detector, "detect", None)
            try:
                params = inspect.signature(detect).parameters if callable(detect) else {}
            except (TypeError, ValueError):  # a callable without a signature
                params = {}
            if "ground" not in params:
                raise ValueError(
                    "lidar_ground=True needs a camera_detector whose detect() takes ground= "
                    f"(e.g. MonoDetector), got {type(camera_detector).__name__}"
                )
        self.lidar_ground = lidar_ground
        self.lidar_processor = lidar_processor
        self.camera_detector = camera_detector
        self.tracker = tracker
        self.last: Measurements = Measurements()

    def measure(
        self,
        points: np.ndarray | None = None,
        image: np.ndarray | None = None,
        calib: CameraCalib | None = None,
        *,
        lidar: Sequence[LidarMeasurement] | None = None,
        camera: Sequence[CameraMeasurement] | None = None,
    ) -> Measurements:
        """Run the sensor processing only.

        Raw data and injected measurements are exclusive per sensor. An image needs its
        ``calib``.
        """
        out = Measurements()
        if points is not None and lidar is not None:
            raise ValueError("pass either points or lidar measurements, not both")
        if image is not None and camera is not None:
            raise ValueError("pass either an image or camera measurements, not both")
        if points is not None:
            if self.lidar_processor is None:
                raise ValueError("points given but the pipeline has no lidar_processor")
            t0 = time.perf_counter()
            clusters = list(self.lidar_processor.process(points))
            out.clusters = clusters
            out.lidar = [c.to_measurement() for c in clusters]
            out.seconds["lidar"] = time.perf_counter() - t0
        elif lidar is not None:
            out.lidar = list(lidar)
        if image is not None:
            if self.camera_detector is None:
                raise ValueError("image given but the pipeline has no camera_detector")
            if not isinstance(calib, CameraCalib):
                raise ValueError(f"an image needs its CameraCalib, got calib={calib!r}")
            t0 = time.perf_counter()
            if self.lidar_ground and points is not None:
                out.ground = lidar_ground_model(self.lidar_processor, points)
            if out.ground is None:
                out.camera = list(self.camera_detector.detect(image, calib))
            else:
                detect = self.camera_detector.detect
                out.camera = list(detect(image, calib, ground=out.ground))  # type: ignore[call-arg]
            out.seconds["camera"] = time.perf_counter() - t0
        elif camera is not None:
            out.camera = list(camera)
        return out

    def step(
        self,
        t: float,
        ego: EgoMotion,
        points: np.ndarray | None = None,
        image: np.ndarray | None = None,
        calib: CameraCalib | None = None,
        *,
        lidar: Sequence[LidarMeasurement] | None = None,
        camera: Sequence[CameraMeasurement] | None = None,
    ) -> list[Track]:
        """Process one frame and return the tracker's confirmed tracks.

        The measurements used are kept in :attr:`last`.

        Raises
        ------
        ValueError
            If the pipeline has no tracker.
        """
        if self.tracker is None:
            raise ValueError("this Pipeline has no tracker: pass one, or call measure() only")
        meas = self.measure(points, image, calib, lidar=lidar, camera=camera)
        tracks = self.tracker.step(t, ego, lidar=meas.lidar, camera=meas.camera)
        self.last = meas
        return tracks


def lidar_ground_model(lidar_processor: Any, points: np.ndarray) -> Any:
    """The ground the LiDAR measured in ``points``, for the camera: a
    :class:`~fusionmot.lidar.surface.GroundSurface`, or None (logged) if the scan has no ground.

    The ground mask is the one ``lidar_processor.process(points)`` left in
    ``last_ground_mask`` if it matches ``points``, else ``lidar_processor.ground_mask(points)``
    (a second ground removal).
    """
    from .lidar.surface import GroundSurface

    mask = getattr(lidar_processor, "last_ground_mask", None)
    fresh = isinstance(mask, np.ndarray) and mask.dtype == bool and mask.shape == (len(points),)
    if not fresh:
        mask = lidar_processor.ground_mask(points)
    try:
        return GroundSurface.from_scan(points, mask)
    except ValueError as err:
        logger.warning("no LiDAR ground for the camera this frame (%s): flat ground", err)
        return None
