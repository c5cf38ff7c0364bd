"""``run.rrd``: a rerun recording of a tracking run, written to a file (no viewer spawned).

Entities, on the timeline ``time``:

=========================  ==============  ================================================
entity                     archetype       content
=========================  ==============  ================================================
``world/points``           ``Points3D``     LiDAR points in the base frame
``world/clusters``         ``Points3D``     the clusters' ground-plane points, a colour each
``world/tracks``           ``Boxes3D``      one box per confirmed track, labelled ``id class``
``world/tracks/velocity``  ``Arrows3D``     1 s of travel at the track's speed
``world/detections``       ``Boxes3D``      camera detections
``camera/image``           ``Image``        the camera image
``camera/image/tracks``    ``Boxes2D``      the track boxes projected through the CameraCalib
``speed/<id>``             ``Scalars``      each confirmed track's speed [m/s]
=========================  ==============  ================================================

Open it with ``rerun run.rrd``. Times from 1e8 s on (bag stamps since the epoch) go on a
timestamp timeline, smaller ones (simulations from 0 s) on a duration timeline.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..geometry import Box3D, CameraCalib
from ..types import CameraMeasurement, LidarMeasurement, Track
from ._atomic import AtomicPath
from ._deps import require
from ._scene import check_time, class_color, default_dims, track_box

__all__ = ["RerunWriter"]

_EPOCH_TIME = 1e8  # [s]


def _rgb8(cls: str) -> list[int]:
    return [int(round(255 * c)) for c in class_color(cls)]


_PALETTE = np.array([[31, 119, 180], [255, 127, 14], [44, 160, 44], [214, 39, 40],
                     [148, 103, 189], [140, 86, 75], [227, 119, 194], [127, 127, 127],
                     [188, 189, 34], [23, 190, 207]], dtype=np.uint8)


class RerunWriter:
    """Write a rerun ``.rrd`` file frame by frame (see the module docstring).

    Parameters
    ----------
    path : str or Path
        The ``.rrd`` file; written under a temporary name and renamed by :meth:`close`.
    application_id : str, optional
        rerun application id.
    calib : CameraCalib, optional
        Default camera model for projecting the track boxes onto the image.
    dims_by_class : mapping, optional
        Box size ``(l, w, h)`` [m] per class for tracks without one.
    """

    def __init__(self, path: str | Path, *, application_id: str = "fusionmot",
                 calib: CameraCalib | None = None,
                 dims_by_class: Mapping[str, Sequence[float]] | None = None) -> None:
        self._rr = require("rerun", "writing rerun .rrd files")
        self._atomic = AtomicPath(path)
        self.path = self._atomic.final
        self.calib = calib
        self.dims = dict(dims_by_class) if dims_by_class is not None else default_dims()
        self._rec = self._rr.RecordingStream(application_id)
        self._rec.set_log_time_enabled(False)  # wall-clock times would make files differ
        self._rec.set_log_tick_enabled(False)
        self._rec.save(str(self._atomic.tmp))
        self._last: float | None = None
        self._epoch: bool | None = None
        self._closed = False
        self.n_frames = 0

    def _set_time(self, t: float) -> None:
        if self._epoch is None:
            self._epoch = t >= _EPOCH_TIME
        if self._epoch:
            self._rec.set_time("time", timestamp=t)
        else:
            self._rec.set_time("time", duration=t)

    def write_frame(
        self,
        t: float,
        tracks: Sequence[Track],
        *,
        points: np.ndarray | None = None,
        clusters: Sequence[LidarMeasurement] | None = None,
        detections: Sequence[CameraMeasurement] | None = None,
        image: np.ndarray | None = None,
        calib: CameraCalib | None = None,
    ) -> None:
        """Write one output time (arguments as :meth:`FoxgloveWriter.write_frame`).

        Parameters
        ----------
        image : ndarray (H, W, 3) uint8, optional
            The camera image (RGB) of this time.
        calib : CameraCalib, optional
            Its camera model (else the writer's ``calib``); with it the confirmed tracks'
            boxes are drawn on the image.
        """
        rr = self._rr
        rec = self._rec
        if self._closed:
            raise ValueError(f"RerunWriter for {str(self.path)!r} is closed")
        t = check_time(f"rerun {str(self.path)!r}", t, self._last)
        self._last = t
        self._set_time(t)
        confirmed = [tr for tr in tracks if tr.is_confirmed]
        boxes = [track_box(tr, self.dims) for tr in confirmed]
        if confirmed:
            centers = [b[0] for b in boxes]
            rec.log("world/tracks", rr.Boxes3D(
                centers=centers,
                half_sizes=[[d / 2 for d in b[1]] for b in boxes],
                quaternions=[rr.Quaternion(xyzw=[0.0, 0.0, math.sin(b[2] / 2),
                                                 math.cos(b[2] / 2)]) for b in boxes],
                labels=[f"{tr.id} {tr.cls}" for tr in confirmed],
                colors=[_rgb8(tr.cls) for tr in confirmed]))
            rec.log("world/tracks/velocity", rr.Arrows3D(
                origins=centers,
                vectors=[[float(tr.state[3]) * math.cos(b[2]), float(tr.state[3]) * math.sin(b[2]),
                          0.0] for tr, b in zip(confirmed, boxes, strict=True)],
                colors=[_rgb8(tr.cls) for tr in confirmed]))
            for tr in confirmed:
                rec.log(f"speed/{tr.id}", rr.Scalars(float(tr.state[3])))
        else:  # a flat clear of each entity (recursive clears are deprecated in rerun 0.47)
            rec.log("world/tracks", rr.Clear(recursive=False))
            rec.log("world/tracks/velocity", rr.Clear(recursive=False))
        if points is not None:
            pts = np.asarray(points)
            if pts.ndim != 2 or pts.shape[1] not in (3, 4):
                raise ValueError(f"points must have shape (N, 3) or (N, 4), got {pts.shape}")
            rec.log("world/points", rr.Points3D(pts[:, :3], radii=0.03,
                                                colors=[200, 200, 200]))
        if clusters is not None:
            xyz, cols = [], []
            for i, c in enumerate(clusters):
                pxy = c.points_xy if c.points_xy is not None else np.array([[c.x, c.y]])
                xyz.append(np.column_stack([pxy, np.zeros(len(pxy))]))
                cols.append(np.repeat(_PALETTE[i % len(_PALETTE)][None], len(pxy), axis=0))
            if xyz:
                rec.log("world/clusters", rr.Points3D(np.vstack(xyz), colors=np.vstack(cols),
                                                      radii=0.06))
            else:
                rec.log("world/clusters", rr.Clear(recursive=False))
        if detections is not None:
            if detections:
                dims = [d.dims or tuple(self.dims.get(d.cls, (1.0, 1.0, 1.0)))
                        for d in detections]
                rec.log("world/detections", rr.Boxes3D(
                    centers=[[d.x, d.y, d.z if d.z is not None else dm[2] / 2]
                             for d, dm in zip(detections, dims, strict=True)],
                    half_sizes=[[v / 2 for v in dm] for dm in dims],
                    quaternions=[rr.Quaternion(xyzw=[0.0, 0.0, math.sin(d.psi / 2),
                                                     math.cos(d.psi / 2)]) for d in detections],
                    labels=[f"{d.cls} {d.score:.2f}" for d in detections],
                    colors=[_rgb8(d.cls) for d in detections]))
            else:
                rec.log("world/detections", rr.Clear(recursive=False))
        if image is not None:
            img = np.asarray(image)
            if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
                raise ValueError(f"image must be an (H, W, 3) uint8 array, got shape {img.shape} "
                                 f"dtype {img.dtype}")
            rec.log("camera/image", rr.Image(img))
            cam = calib if calib is not None else self.calib
            if cam is not None:
                rec.log("camera/image/tracks", self._boxes2d(cam, confirmed, boxes))
        self.n_frames += 1

    def _boxes2d(self, cam: CameraCalib, tracks: Sequence[Track],
                 boxes: Sequence[tuple[np.ndarray, tuple[float, float, float], float]]) -> Any:
        rr = self._rr
        arr, labels, colors = [], [], []
        for tr, (c, (l, w, h), psi) in zip(tracks, boxes, strict=True):
            xyxy = cam.box_to_image(Box3D(x=c[0], y=c[1], z=c[2], l=l, w=w, h=h, psi=psi))
            if xyxy is not None:
                arr.append(xyxy)
                labels.append(f"{tr.id} {tr.cls}")
                colors.append(_rgb8(tr.cls))
        if not arr:
            return rr.Clear(recursive=False)
        return rr.Boxes2D(array=np.array(arr), array_format=rr.Box2DFormat.XYXY, labels=labels,
                          colors=colors)

    # ------------------------------------------------------------------ life cycle

    def _finish(self) -> None:
        self._rec.flush()
        self._rec.disconnect()

    def close(self) -> Path:
        """Flush, close the file and rename it onto ``path``; returns ``path``."""
        if self._closed:
            return self.path
        self._closed = True
        try:
            self._finish()
        except BaseException:
            self._atomic.discard()
            raise
        return self._atomic.commit()

    def abort(self) -> None:
        """Stop and remove the partial file."""
        if self._closed:
            return
        self._closed = True
        try:
            self._finish()
        finally:
            self._atomic.discard()

    def __enter__(self) -> RerunWriter:
        return self

    def __exit__(self, exc_type: object, *exc: object) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()
