"""``tracks.mcap``: tracks, point cloud, clusters and camera detections for the Foxglove app.

Written with the Foxglove SDK (``foxglove-sdk``: Foxglove's protobuf schemas and MCAP writer),
so the app opens the file as it is. Per output time:

========================  =======================  =============================================
topic                     schema                   content
========================  =======================  =============================================
``<prefix>/tracks``       ``foxglove.SceneUpdate``  a cube per confirmed track (class colour),
                                                   its id / class / speed as text and a velocity
                                                   arrow (1 s of travel)
``<prefix>/points``       ``foxglove.PointCloud``   the LiDAR points (x, y, z[, intensity])
``<prefix>/clusters``     ``foxglove.SceneUpdate``  a sphere at each cluster centroid
``<prefix>/cluster_points`` ``foxglove.PointCloud`` the clusters' ground-plane points with a
                                                   ``cluster`` field (colour by it)
``<prefix>/detections``   ``foxglove.SceneUpdate``  a wire box per camera detection
``/tf``                   ``foxglove.FrameTransform`` the base frame in the odometry frame,
                                                   when the ego pose is given
========================  =======================  =============================================

Everything is in the base (ego) frame; each SceneUpdate first deletes the previous frame's
entities.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..types import CameraMeasurement, LidarMeasurement, Track
from ._atomic import AtomicPath
from ._deps import require
from ._scene import box_edges, check_time, class_color, default_dims, track_box

__all__ = ["FoxgloveWriter"]


class FoxgloveWriter:
    """Write a Foxglove MCAP file frame by frame (see the module docstring).

    Parameters
    ----------
    path : str or Path
        The ``.mcap`` file; written under a temporary name and renamed by :meth:`close`.
    base_frame : str, optional
        Frame id of the ego frame in the file.
    odom_frame : str, optional
        Frame id of the odometry frame (parent of ``base_frame`` in the FrameTransforms).
    topic_prefix : str, optional
        Prefix of the topics.
    dims_by_class : mapping, optional
        Box size ``(l, w, h)`` [m] per class for tracks and detections without one; the
        tracker's defaults by default.
    """

    def __init__(self, path: str | Path, *, base_frame: str = "base_link",
                 odom_frame: str = "odom", topic_prefix: str = "/fusionmot",
                 dims_by_class: Mapping[str, Sequence[float]] | None = None) -> None:
        self._fg = require("foxglove", "writing Foxglove MCAP files")
        self._msgs = require("foxglove.messages", "writing Foxglove MCAP files")
        channels = require("foxglove.channels", "writing Foxglove MCAP files")
        self._atomic = AtomicPath(path)
        self.path = self._atomic.final
        self.base_frame, self.odom_frame = base_frame, odom_frame
        self.dims = dict(dims_by_class) if dims_by_class is not None else default_dims()
        self._ctx = self._fg.Context()
        self._writer = self._fg.open_mcap(str(self._atomic.tmp), context=self._ctx)
        p = topic_prefix.rstrip("/")
        self._tracks = channels.SceneUpdateChannel(f"{p}/tracks", context=self._ctx)
        self._points = channels.PointCloudChannel(f"{p}/points", context=self._ctx)
        self._clusters = channels.SceneUpdateChannel(f"{p}/clusters", context=self._ctx)
        self._cluster_points = channels.PointCloudChannel(f"{p}/cluster_points",
                                                          context=self._ctx)
        self._detections = channels.SceneUpdateChannel(f"{p}/detections", context=self._ctx)
        self._tf = channels.FrameTransformChannel("/tf", context=self._ctx)
        self._last: float | None = None
        self._closed = False
        self.n_frames = 0

    # ------------------------------------------------------------------ helpers

    def _stamp(self, t: float) -> Any:
        ns = int(round(t * 1e9))
        return self._msgs.Timestamp(ns // 1_000_000_000, ns % 1_000_000_000)

    def _pose(self, x: float, y: float, z: float, yaw: float) -> Any:
        m = self._msgs
        return m.Pose(position=m.Vector3(x=float(x), y=float(y), z=float(z)),
                      orientation=m.Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2),
                                               w=math.cos(yaw / 2)))

    def _color(self, cls: str, alpha: float) -> Any:
        r, g, b = class_color(cls)
        return self._msgs.Color(r=r, g=g, b=b, a=alpha)

    def _update(self, ts: Any, entities: list[Any]) -> Any:
        m = self._msgs
        return m.SceneUpdate(
            deletions=[m.SceneEntityDeletion(timestamp=ts, type=m.SceneEntityDeletionType.All)],
            entities=entities)

    def _cloud(self, ts: Any, xyz: np.ndarray, extra: np.ndarray | None, name: str) -> Any:
        m = self._msgs
        cols = [xyz.astype(np.float32)]
        names = ["x", "y", "z"]
        if extra is not None:
            cols.append(np.asarray(extra, dtype=np.float32).reshape(-1, 1))
            names.append(name)
        data = np.ascontiguousarray(np.hstack(cols), dtype=np.float32)
        fields = [m.PackedElementField(name=n, offset=4 * i,
                                       type=m.PackedElementFieldNumericType.Float32)
                  for i, n in enumerate(names)]
        return m.PointCloud(timestamp=ts, frame_id=self.base_frame, pose=self._pose(0, 0, 0, 0),
                            point_stride=4 * len(names), fields=fields, data=data.tobytes())

    # ------------------------------------------------------------------ frames

    def write_frame(
        self,
        t: float,
        tracks: Sequence[Track],
        *,
        points: np.ndarray | None = None,
        clusters: Sequence[LidarMeasurement] | None = None,
        detections: Sequence[CameraMeasurement] | None = None,
        odom_pose: Sequence[float] | None = None,
    ) -> None:
        """Write one output time.

        Parameters
        ----------
        t : float
            Output time [s] (not before the previous one); also the MCAP log time.
        tracks : sequence of Track
            The tracker's tracks; only confirmed ones are drawn.
        points : ndarray (N, 3) or (N, 4), optional
            LiDAR points in the base frame [m] (4th column: intensity).
        clusters : sequence of LidarMeasurement, optional
            LiDAR clusters (centroids; their ``points_xy`` when present).
        detections : sequence of CameraMeasurement, optional
            Camera detections in the base frame.
        odom_pose : (x, y, yaw), optional
            Ego pose in the odometry frame [m, m, rad]: written as a FrameTransform.
        """
        if self._closed:
            raise ValueError(f"FoxgloveWriter for {str(self.path)!r} is closed")
        t = check_time(f"Foxglove MCAP {str(self.path)!r}", t, self._last)
        self._last = t
        log_time = int(round(t * 1e9))
        ts = self._stamp(t)
        m = self._msgs
        ents = []
        for tr in tracks:
            if not tr.is_confirmed:
                continue
            center, (l, w, h), psi = track_box(tr, self.dims)
            v = float(tr.state[3])
            heading = psi if v >= 0 else psi + math.pi
            ents.append(m.SceneEntity(
                timestamp=ts, frame_id=self.base_frame, id=f"track/{tr.id}",
                cubes=[m.CubePrimitive(pose=self._pose(*center, psi),
                                       size=m.Vector3(x=l, y=w, z=h),
                                       color=self._color(tr.cls, 0.45))],
                arrows=[m.ArrowPrimitive(pose=self._pose(center[0], center[1], center[2], heading),
                                         shaft_length=max(abs(v), 0.05), shaft_diameter=0.08,
                                         head_length=0.4, head_diameter=0.25,
                                         color=self._color(tr.cls, 1.0))],
                texts=[m.TextPrimitive(pose=self._pose(center[0], center[1], center[2] + h / 2
                                                       + 0.5, 0.0),
                                       billboard=True, font_size=14.0, scale_invariant=True,
                                       color=m.Color(r=1.0, g=1.0, b=1.0, a=1.0),
                                       text=f"{tr.id} {tr.cls} {v:.1f} m/s")],
            ))
        self._tracks.log(self._update(ts, ents), log_time=log_time)
        if points is not None:
            pts = np.asarray(points)
            if pts.ndim != 2 or pts.shape[1] not in (3, 4):
                raise ValueError(f"points must have shape (N, 3) or (N, 4), got {pts.shape}")
            self._points.log(self._cloud(ts, pts[:, :3], pts[:, 3] if pts.shape[1] == 4 else None,
                                         "intensity"), log_time=log_time)
        if clusters is not None:
            cents, xyz, ids = [], [], []
            for i, c in enumerate(clusters):
                cents.append(m.SceneEntity(
                    timestamp=ts, frame_id=self.base_frame, id=f"cluster/{i}",
                    spheres=[m.SpherePrimitive(pose=self._pose(c.x, c.y, 0.0, 0.0),
                                               size=m.Vector3(x=0.4, y=0.4, z=0.4),
                                               color=m.Color(r=0.2, g=0.9, b=0.2, a=0.9))]))
                if c.points_xy is not None:
                    xyz.append(np.column_stack([c.points_xy, np.zeros(len(c.points_xy))]))
                    ids.append(np.full(len(c.points_xy), i, dtype=np.float32))
            self._clusters.log(self._update(ts, cents), log_time=log_time)
            if xyz:
                self._cluster_points.log(self._cloud(ts, np.vstack(xyz), np.concatenate(ids),
                                                     "cluster"), log_time=log_time)
        if detections is not None:
            dets = []
            for i, d in enumerate(detections):
                dims = d.dims or tuple(self.dims.get(d.cls, (1.0, 1.0, 1.0)))
                z = d.z if d.z is not None else dims[2] / 2
                edges = box_edges((d.x, d.y, z), dims, d.psi)
                dets.append(m.SceneEntity(
                    timestamp=ts, frame_id=self.base_frame, id=f"detection/{i}",
                    lines=[m.LinePrimitive(type=m.LinePrimitiveLineType.LineList,
                                           pose=self._pose(0, 0, 0, 0), thickness=0.05,
                                           points=[m.Point3(x=float(p[0]), y=float(p[1]),
                                                            z=float(p[2])) for p in edges],
                                           color=self._color(d.cls, 1.0))]))
            self._detections.log(self._update(ts, dets), log_time=log_time)
        if odom_pose is not None:
            x, y, yaw = (float(v) for v in odom_pose)
            self._tf.log(m.FrameTransform(
                timestamp=ts, parent_frame_id=self.odom_frame, child_frame_id=self.base_frame,
                translation=m.Vector3(x=x, y=y, z=0.0),
                rotation=m.Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))),
                log_time=log_time)
        self.n_frames += 1

    # ------------------------------------------------------------------ life cycle

    def close(self) -> Path:
        """Finish the file and rename it onto ``path``; returns ``path``."""
        if self._closed:
            return self.path
        self._closed = True
        try:
            self._writer.close()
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
            self._writer.close()
        finally:
            self._atomic.discard()

    def __enter__(self) -> FoxgloveWriter:
        return self

    def __exit__(self, exc_type: object, *exc: object) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()
