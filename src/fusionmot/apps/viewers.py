"""The viewer files of ``fusionmot demo --mcap / --rerun`` and ``fusionmot kitti --mcap /
--rerun``: ``tracks.mcap`` (Foxglove) and ``run.rrd`` (rerun), written with the
:mod:`fusionmot.io` writers (under a temporary name, renamed when complete).

Per output time: the confirmed tracks (class-coloured boxes with id, class and speed, a
velocity arrow), the LiDAR points and clusters where the command has them, the camera
detections, the camera image with the tracks' boxes projected onto it where there is one
(rerun), and the ego pose in the odometry frame (Foxglove ``/tf``). ``fusionmot track`` writes
the same files from a recording with the same writers.

KITTI (:func:`fusionmot.apps.kitti.write_kitti_viewers`, with :func:`integrate_poses`; it lives
there so that this module does not import the KITTI app): one pair of files per sequence,
``OUT/SSSS/tracks.mcap`` and ``OUT/SSSS/run.rrd``, frame ``k`` at ``t = 0.1 k`` s; the tracks
are the 3D tracks written to ``OUT/data/SSSS.txt`` that frame, in the ego (IMU/OXTS) frame; the
detections are the published 3D boxes the tracker got; no point cloud (the data has one scan in
all); the ``image_02`` frames the data has, with the projected track boxes; the odometry pose is
the OXTS speeds integrated from the sequence's start (dead reckoning: KITTI's global pose is not
read).
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from ..geometry import CameraCalib
    from ..types import CameraMeasurement, EgoMotion, LidarMeasurement, Track

__all__ = ["ViewerWriters", "integrate_poses"]


class ViewerWriters:
    """``tracks<suffix>.mcap`` and ``run<suffix>.rrd`` in ``out``, as asked, written frame by
    frame (:meth:`write`); both are closed (or, on an error, removed) with ``stack``.

    Parameters
    ----------
    stack : contextlib.ExitStack
        Owns the writers.
    out : Path
        Output folder.
    suffix : str
        Appended to the file names (``_async``).
    mcap, rerun : bool
        Which files to write.
    calib : CameraCalib, optional
        The camera model the rerun file projects the track boxes with.
    point_stride : int
        Write every this many LiDAR points.
    """

    def __init__(self, stack: contextlib.ExitStack, out: Path, suffix: str = "", *,
                 mcap: bool = False, rerun: bool = False, calib: CameraCalib | None = None,
                 point_stride: int = 1) -> None:
        from ..io import FoxgloveWriter, RerunWriter

        self.stride = int(point_stride)
        self.files = ([out / f"tracks{suffix}.mcap"] if mcap else []) + (
            [out / f"run{suffix}.rrd"] if rerun else [])
        self.fox = stack.enter_context(FoxgloveWriter(out / f"tracks{suffix}.mcap")) \
            if mcap else None
        self.rrd = stack.enter_context(RerunWriter(out / f"run{suffix}.rrd", calib=calib)) \
            if rerun else None

    def __bool__(self) -> bool:
        return self.fox is not None or self.rrd is not None

    def write(
        self,
        t: float,
        tracks: Sequence[Track],
        *,
        points: np.ndarray | None = None,
        clusters: Sequence[LidarMeasurement] | None = None,
        detections: Sequence[CameraMeasurement] | None = None,
        image: np.ndarray | None = None,
        calib: CameraCalib | None = None,
        pose: Sequence[float] | None = None,
    ) -> None:
        """One output time [s]: arguments as :meth:`fusionmot.io.FoxgloveWriter.write_frame`
        and :meth:`fusionmot.io.RerunWriter.write_frame` (``pose``: the ego's odometry pose
        ``(x, y, yaw)``)."""
        if points is not None and self.stride > 1:
            points = points[:: self.stride]
        if self.fox is not None:
            self.fox.write_frame(t, tracks, points=points, clusters=clusters,
                                 detections=detections, odom_pose=pose)
        if self.rrd is not None:
            self.rrd.write_frame(t, tracks, points=points, clusters=clusters,
                                 detections=detections, image=image,
                                 calib=calib if image is not None else None)


# --------------------------------------------------------------------------------------------
# KITTI
# --------------------------------------------------------------------------------------------


def integrate_poses(ego: Sequence[EgoMotion], dt: float) -> list[tuple[float, float, float]]:
    """Dead-reckoned ego poses ``(x, y, yaw)`` [m, m, rad] at every frame, the first at the
    origin: each frame's motion over the interval before it (``v``, ``vy`` in the previous
    body axes, ``omega``) times ``dt`` [s], composed."""
    x = y = yaw = 0.0
    out = [(0.0, 0.0, 0.0)]
    for e in ego[1:]:
        c, s = math.cos(yaw), math.sin(yaw)
        x += (c * e.v - s * e.vy) * dt
        y += (s * e.v + c * e.vy) * dt
        yaw = math.remainder(yaw + e.omega * dt, 2 * math.pi)
        out.append((x, y, yaw))
    return out
