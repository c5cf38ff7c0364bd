"""The viewer files of ``fusionmot demo --mcap / --rerun`` and ``fusionmot kitti --mcap /
--rerun``: ``tracks.mcap`` (Foxglove) and ``run.rrd`` (rerun), written with the
:mod:`fusionmot.io` writers (under a temporary name, renamed when complete).

Per output time: the confirmed tracks (class-coloured boxes with id, class and speed, a
velocity arrow), the LiDAR points and clusters where the command has them, the camera
detections, the camera image with the tracks' boxes projected onto it where there is one
(rerun), and the ego pose in the odometry frame (Foxglove ``/tf``). ``fusionmot track`` writes
the same files from a recording with the same writers.

KITTI (:func:`write_kitti_viewers`): one pair of files per sequence, ``OUT/SSSS/tracks.mcap``
and ``OUT/SSSS/run.rrd``, frame ``k`` at ``t = 0.1 k`` s; the tracks are those written to
``OUT/data/SSSS.txt`` that frame, in the ego (IMU/OXTS) frame; the detections are the
published 3D boxes the tracker got; no point cloud (the data has one scan in all); the
``image_02`` frames the data has, with the projected track boxes; the odometry pose is the
OXTS speeds integrated from the sequence's start (dead reckoning: KITTI's global pose is not
read).
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from ..geometry import CameraCalib
    from ..types import CameraMeasurement, EgoMotion, LidarMeasurement, Track
    from .kitti import KittiRunConfig, SequenceInput

__all__ = ["ViewerWriters", "integrate_poses", "kitti_frames", "write_kitti_viewers"]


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


def kitti_frames(
    seq: SequenceInput, tracker_cfg: Any, run_cfg: KittiRunConfig
) -> Iterator[tuple[int, list[Track], list[Any]]]:
    """``(frame, tracks, rows)`` of one sequence: the confirmed tracks written that frame and
    the rows written (:func:`fusionmot.apps.kitti.sequence_frames`, the command's own loop;
    with image-only tracks the rows' ids are output ids, not the tracks')."""
    from .kitti import sequence_frames

    for out in sequence_frames(seq, tracker_cfg, run_cfg):
        yield out.frame, out.written, out.rows


def write_kitti_viewers(
    data: str | Path,
    seqs: Sequence[tuple[str, int]],
    detector: str,
    tracker_cfg: Any,
    run_cfg: KittiRunConfig,
    out: str | Path,
    *,
    mcap: bool = False,
    rerun: bool = False,
    use_2d: bool = False,
) -> list[Path]:
    """Write ``OUT/SSSS/tracks.mcap`` and / or ``OUT/SSSS/run.rrd`` of every sequence (module
    docstring); returns the files written."""
    from ..datasets.kitti import KITTI_DT, read_image
    from .kitti import load_sequence

    data, out = Path(data), Path(out)
    files: list[Path] = []
    for name, n in seqs:
        seq = load_sequence(data, name, n, detector, run_cfg, use_2d)
        images = data / "tracking" / "training" / "image_02" / name
        poses = integrate_poses(seq.ego, KITTI_DT)
        folder = out / name
        folder.mkdir(parents=True, exist_ok=True)
        with contextlib.ExitStack() as stack:
            writers = ViewerWriters(stack, folder, mcap=mcap, rerun=rerun, calib=seq.camera)
            for frame, tracks, _ in kitti_frames(seq, tracker_cfg, run_cfg):
                png = images / f"{frame:06d}.png"
                writers.write(frame * KITTI_DT, tracks,
                              detections=seq.measurements[frame],
                              image=read_image(png) if rerun and png.is_file() else None,
                              calib=seq.camera, pose=poses[frame])
            files += writers.files
    return files
