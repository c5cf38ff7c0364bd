"""Writing ROS 1 bags, ROS 2 bags (sqlite3 or mcap storage) and bare MCAP files.

:class:`BagWriter` turns fusionmot's data (point arrays, RGB images, :class:`CameraCalib`,
:class:`CameraMeasurement` lists, ego speeds and poses, sensor extrinsics) into the standard
ROS messages with rosbags' typestores and writers, for ``fusionmot sim-bag`` and for tests.
The same calls give the same decoded data in every format (the tests read them back).
"""

from __future__ import annotations

import math
import os
import shutil
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..geometry import CameraCalib
from ..types import CameraMeasurement
from ._atomic import AtomicPath
from ._deps import require
from .image import encode_compressed_image, encode_image
from .msgdefs import make_typestore
from .pointcloud import PointFieldSpec, pack_pointcloud2
from .reader import (
    CAMERA_INFO,
    COMPRESSED_IMAGE,
    DETECTION3D_ARRAY,
    IMAGE,
    ODOMETRY,
    POINTCLOUD2,
    TF_MESSAGE,
    TWIST_STAMPED,
)
from .transforms import matrix_to_quat

__all__ = ["BAG_FORMATS", "BagWriter"]

BAG_FORMATS = ("ros1", "ros2-sqlite3", "ros2-mcap", "mcap")
"""Formats :class:`BagWriter` writes: a ROS 1 ``.bag``, a ROS 2 bag folder with sqlite3 or
mcap storage, or a single ROS 2 ``.mcap`` file."""


def _split_time(t: float, what: str) -> tuple[int, int]:
    if not (isinstance(t, (int, float, np.floating, np.integer)) and math.isfinite(t) and t >= 0):
        raise ValueError(f"{what} must be a finite time >= 0 [s], got {t!r}")
    ns = int(round(float(t) * 1e9))
    return divmod(ns, 1_000_000_000)


class BagWriter:
    """Write timed sensor messages to a bag or MCAP file.

    The output is written under a temporary name beside ``path`` and renamed onto it by
    :meth:`close` (a failure inside the ``with`` block leaves nothing at ``path``).

    Parameters
    ----------
    path : str or Path
        Output: a ``.bag`` file (``ros1``), a folder (``ros2-sqlite3``, ``ros2-mcap``) or an
        ``.mcap`` file (``mcap``).
    format : str
        One of :data:`BAG_FORMATS`.
    overwrite : bool, optional
        Replace an existing ``path``; by default that is a ``ValueError``.
    ros2_distro : str, optional
        Message definitions of ROS 2 outputs (rosbags' stores).

    Examples
    --------
    >>> with BagWriter("sim.bag", "ros1") as bag:                      # doctest: +SKIP
    ...     bag.write_tf_static([("base_link", "velodyne", T_base_velo)])
    ...     bag.write_pointcloud("/velodyne_points", 0.1, points, "velodyne")
    """

    def __init__(self, path: str | Path, format: str, *, overwrite: bool = False,
                 ros2_distro: str = "humble") -> None:
        if format not in BAG_FORMATS:
            raise ValueError(f"format must be one of {list(BAG_FORMATS)}, got {format!r}")
        self.format = format
        self.ros_version = 1 if format == "ros1" else 2
        self._atomic = AtomicPath(path, overwrite=overwrite)
        self.path = self._atomic.final
        self.typestore = make_typestore(self.ros_version, ros2_distro)
        self._types = self.typestore.types
        self._serialize = (self.typestore.serialize_ros1 if self.ros_version == 1
                           else self.typestore.serialize_cdr)
        self._connections: dict[str, Any] = {}
        self._stage: Path | None = None
        if self.ros_version == 1:
            rosbag1 = require("rosbags.rosbag1", "writing ROS 1 bags")
            self._writer = rosbag1.Writer(self._atomic.tmp)
        else:
            rosbag2 = require("rosbags.rosbag2", "writing ROS 2 bags")
            plugin = (rosbag2.StoragePlugin.SQLITE3 if format == "ros2-sqlite3"
                      else rosbag2.StoragePlugin.MCAP)
            # rosbags names the storage file after the bag folder: write the bag under its
            # final name inside a hidden staging folder, so that the files inside are named
            # as if written in place.
            self._stage = self._atomic.tmp.with_name(self._atomic.tmp.name + ".stage")
            self._stage.mkdir()
            name = self.path.stem if format == "mcap" else self.path.name
            self._writer = rosbag2.Writer(self._stage / name, version=9, storage_plugin=plugin)
        self._writer.open()
        self._closed = False

    # ------------------------------------------------------------------ life cycle

    def close(self) -> Path:
        """Finish the file and move it onto ``path``; returns ``path``."""
        if self._closed:
            return self.path
        self._closed = True
        try:
            self._writer.close()
            if self._stage is not None:
                bag = self._stage / (self.path.stem if self.format == "mcap" else self.path.name)
                if self.format == "mcap":
                    files = sorted(bag.glob("*.mcap"))
                    if len(files) != 1:
                        raise ValueError(f"expected one .mcap file in {str(bag)!r}, found "
                                         f"{[f.name for f in files]}")
                    bag = files[0]
                os.replace(bag, self._atomic.tmp)
                shutil.rmtree(self._stage, ignore_errors=True)
        except BaseException:
            self._discard()
            raise
        return self._atomic.commit()

    def abort(self) -> None:
        """Stop writing and remove the partial output (``path`` is left untouched)."""
        if self._closed:
            return
        self._closed = True
        try:
            self._writer.close()
        except Exception:  # noqa: BLE001 - the partial file is removed anyway
            pass
        self._discard()

    def _discard(self) -> None:
        if self._stage is not None:
            shutil.rmtree(self._stage, ignore_errors=True)
        self._atomic.discard()

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, exc_type: object, *exc: object) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()

    # ------------------------------------------------------------------ low level

    def _connection(self, topic: str, msgtype: str) -> Any:
        conn = self._connections.get(topic)
        if conn is None:
            if self.ros_version == 1:
                conn = self._writer.add_connection(
                    topic, msgtype, typestore=self.typestore,
                    latching=1 if topic.endswith("tf_static") else None)
            else:
                conn = self._writer.add_connection(topic, msgtype, typestore=self.typestore,
                                                   offered_qos_profiles=self._qos(topic))
            self._connections[topic] = conn
        elif conn.msgtype != msgtype:
            raise ValueError(f"topic {topic!r} was written with type {conn.msgtype!r}, not "
                             f"{msgtype!r}")
        return conn

    def _qos(self, topic: str) -> list[Any]:
        if not topic.endswith("tf_static"):
            return []
        from rosbags.interfaces import (
            Qos,
            QosDurability,
            QosHistory,
            QosLiveliness,
            QosReliability,
            QosTime,
        )

        zero = QosTime(0, 0)
        return [Qos(QosHistory.KEEP_LAST, 1, QosReliability.RELIABLE,
                    QosDurability.TRANSIENT_LOCAL, zero, zero, QosLiveliness.AUTOMATIC, zero,
                    False)]

    def write_message(self, topic: str, msgtype: str, msg: Any, log_time: float) -> None:
        """Serialise and write a typestore message object at ``log_time`` [s]."""
        if self._closed:
            raise ValueError(f"BagWriter for {str(self.path)!r} is closed")
        sec, nsec = _split_time(log_time, f"log time on {topic!r}")
        conn = self._connection(topic, msgtype)
        self._writer.write(conn, sec * 1_000_000_000 + nsec, self._serialize(msg, msgtype))

    def _time(self, t: float, what: str = "stamp") -> Any:
        sec, nsec = _split_time(t, what)
        return self._types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec)

    def _header(self, t: float, frame_id: str) -> Any:
        Header = self._types["std_msgs/msg/Header"]
        if self.ros_version == 1:
            return Header(seq=0, stamp=self._time(t), frame_id=frame_id)
        return Header(stamp=self._time(t), frame_id=frame_id)

    def _vector3(self, v: Sequence[float]) -> Any:
        return self._types["geometry_msgs/msg/Vector3"](x=float(v[0]), y=float(v[1]),
                                                         z=float(v[2]))

    def _quaternion(self, q: Sequence[float]) -> Any:
        return self._types["geometry_msgs/msg/Quaternion"](
            x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3]))

    def _pose(self, T: np.ndarray) -> Any:
        Point = self._types["geometry_msgs/msg/Point"]
        p = T[:3, 3]
        return self._types["geometry_msgs/msg/Pose"](
            position=Point(x=float(p[0]), y=float(p[1]), z=float(p[2])),
            orientation=self._quaternion(matrix_to_quat(T[:3, :3])))

    # ------------------------------------------------------------------ sensors

    def write_pointcloud(self, topic: str, t: float, points: np.ndarray, frame_id: str, *,
                         log_time: float | None = None,
                         fields: Sequence[PointFieldSpec] | None = None,
                         point_step: int | None = None, height: int = 1,
                         row_padding: int = 0, big_endian: bool = False) -> None:
        """Write an (N, 3) or (N, 4) array ``(x, y, z[, intensity])`` [m] in ``frame_id`` as a
        ``sensor_msgs/PointCloud2`` stamped ``t`` [s] (layout options: see
        :func:`fusionmot.io.pack_pointcloud2`)."""
        pts = np.asarray(points)
        if pts.ndim != 2 or pts.shape[1] not in (3, 4) or pts.dtype.kind not in "fiu":
            raise ValueError(f"points on {topic!r} must be a numeric (N, 3) or (N, 4) array, "
                             f"got shape {pts.shape} dtype {pts.dtype}")
        packed = pack_pointcloud2(pts, fields=fields, point_step=point_step, height=height,
                                  row_padding=row_padding, big_endian=big_endian)
        PointField = self._types["sensor_msgs/msg/PointField"]
        msg = self._types[POINTCLOUD2](
            header=self._header(t, frame_id), height=packed["height"], width=packed["width"],
            fields=[PointField(name=f.name, offset=f.offset, datatype=f.datatype, count=f.count)
                    for f in packed["fields"]],
            is_bigendian=packed["is_bigendian"], point_step=packed["point_step"],
            row_step=packed["row_step"], data=packed["data"], is_dense=packed["is_dense"])
        self.write_message(topic, POINTCLOUD2, msg, t if log_time is None else log_time)

    def write_image(self, topic: str, t: float, image: np.ndarray, frame_id: str, *,
                    encoding: str = "rgb8", log_time: float | None = None) -> None:
        """Write an (H, W, 3) uint8 RGB image as a raw ``sensor_msgs/Image`` (``rgb8``,
        ``bgr8`` or ``mono8``)."""
        enc = encode_image(image, encoding)
        msg = self._types[IMAGE](header=self._header(t, frame_id), **enc)
        self.write_message(topic, IMAGE, msg, t if log_time is None else log_time)

    def write_compressed_image(self, topic: str, t: float, image: np.ndarray, frame_id: str, *,
                               fmt: str = "jpeg", quality: int = 95,
                               log_time: float | None = None) -> None:
        """Write an (H, W, 3) uint8 RGB image as a ``sensor_msgs/CompressedImage`` (jpeg or
        png, through OpenCV)."""
        enc = encode_compressed_image(image, fmt, quality)
        msg = self._types[COMPRESSED_IMAGE](header=self._header(t, frame_id), **enc)
        self.write_message(topic, COMPRESSED_IMAGE, msg, t if log_time is None else log_time)

    def write_camera_info(self, topic: str, t: float, calib: CameraCalib, frame_id: str, *,
                          D: Sequence[float] = (), K: np.ndarray | None = None,
                          distortion_model: str = "plumb_bob",
                          log_time: float | None = None) -> None:
        """Write a ``sensor_msgs/CameraInfo`` of a pinhole camera.

        ``P`` is ``calib.P``, ``R`` the identity, ``K`` the left 3x3 of ``P`` unless given,
        and ``D`` empty (a rectified camera) unless given. The camera's pose is not part of
        CameraInfo: write it with :meth:`write_tf_static` (``calib.T_ego_cam`` from the base
        frame to ``frame_id``, the optical frame).
        """
        P = np.asarray(calib.P, dtype=float)
        Kmat = P[:, :3] if K is None else np.asarray(K, dtype=float).reshape(3, 3)
        roi = self._types["sensor_msgs/msg/RegionOfInterest"](
            x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
        arrays = {"d": np.asarray(D, dtype=float).reshape(-1),
                  "k": Kmat.reshape(-1).copy(), "r": np.eye(3).reshape(-1),
                  "p": P.reshape(-1).copy()}
        if self.ros_version == 1:
            arrays = {k.upper(): v for k, v in arrays.items()}
        msg = self._types[CAMERA_INFO](
            header=self._header(t, frame_id), height=int(calib.height), width=int(calib.width),
            distortion_model=distortion_model, binning_x=0, binning_y=0, roi=roi, **arrays)
        self.write_message(topic, CAMERA_INFO, msg, t if log_time is None else log_time)

    def write_detections(self, topic: str, t: float, detections: Sequence[CameraMeasurement],
                         frame_id: str = "base_link", *, T_frame_base: np.ndarray | None = None,
                         class_ids: Mapping[str, int] | None = None,
                         log_time: float | None = None) -> None:
        """Write camera measurements (base frame) as a ``vision_msgs/Detection3DArray``.

        Each detection gets one hypothesis for ``cls`` and one per ``other_scores`` entry, its
        box centre at ``(x, y, z)`` (``z`` 0 when unknown) turned by ``psi`` about z, its size
        ``dims`` (zeros when unknown) and, when it has one, its ``(x, y, psi)`` covariance in
        the 6x6 pose covariance.

        Parameters
        ----------
        frame_id : str
            Frame the boxes are written in; with ``T_frame_base`` (4, 4) the boxes are moved
            from the base frame into it, else they are written as they are (``frame_id`` is
            then the base frame).
        class_ids : mapping of str to int, optional
            ROS 1 only (its ``vision_msgs`` has integer class ids): the id of each class.
        """
        T = np.eye(4) if T_frame_base is None else np.asarray(T_frame_base, dtype=float)
        Hyp = self._types.get("vision_msgs/msg/ObjectHypothesis")
        HypPose = self._types["vision_msgs/msg/ObjectHypothesisWithPose"]
        PoseCov = self._types["geometry_msgs/msg/PoseWithCovariance"]
        Box = self._types["vision_msgs/msg/BoundingBox3D"]
        Det = self._types["vision_msgs/msg/Detection3D"]
        header = self._header(t, frame_id)
        out = []
        for m in detections:
            c, s = math.cos(m.psi), math.sin(m.psi)
            T_base_box = np.array([[c, -s, 0, m.x], [s, c, 0, m.y],
                                   [0, 0, 1, 0.0 if m.z is None else m.z], [0, 0, 0, 1.0]])
            pose = self._pose(T @ T_base_box)
            cov = np.zeros((6, 6))
            if m.covariance is not None:
                idx = np.ix_([0, 1, 5], [0, 1, 5])
                cov[idx] = m.covariance
                B = np.zeros((6, 6))
                B[:3, :3] = B[3:, 3:] = T[:3, :3]
                cov = B @ cov @ B.T
            results = []
            for i, (cls, score) in enumerate(((m.cls, m.score), *m.other_scores)):
                pc = PoseCov(pose=pose, covariance=(cov if i == 0 else np.zeros((6, 6)))
                             .reshape(-1).copy())
                if self.ros_version == 2:
                    results.append(HypPose(hypothesis=Hyp(class_id=cls, score=float(score)),
                                           pose=pc))
                else:
                    if class_ids is None or cls not in class_ids:
                        raise ValueError(f"ROS 1 vision_msgs has integer class ids: class_ids "
                                         f"must give one for {cls!r}, got {class_ids!r}")
                    results.append(HypPose(id=int(class_ids[cls]), score=float(score), pose=pc))
            box = Box(center=pose, size=self._vector3(m.dims or (0.0, 0.0, 0.0)))
            if self.ros_version == 2:
                out.append(Det(header=header, results=results, bbox=box, id=""))
            else:
                out.append(Det(header=header, results=results, bbox=box,
                               source_cloud=self._empty_cloud(t, frame_id)))
        msg = self._types[DETECTION3D_ARRAY](header=header, detections=out)
        self.write_message(topic, DETECTION3D_ARRAY, msg, t if log_time is None else log_time)

    def _empty_cloud(self, t: float, frame_id: str) -> Any:
        return self._types[POINTCLOUD2](
            header=self._header(t, frame_id), height=0, width=0, fields=[], is_bigendian=False,
            point_step=0, row_step=0, data=np.zeros(0, dtype=np.uint8), is_dense=True)

    def write_odometry(self, topic: str, t: float, v: float, omega: float, *, vy: float = 0.0,
                       pose: tuple[float, float, float] | None = None, frame_id: str = "odom",
                       child_frame_id: str = "base_link",
                       log_time: float | None = None) -> None:
        """Write a ``nav_msgs/Odometry``: twist ``(v, vy, 0; 0, 0, omega)`` [m/s, rad/s] in
        ``child_frame_id``, pose ``(x, y, yaw)`` [m, rad] in ``frame_id`` (a zero quaternion,
        i.e. no pose, when ``pose`` is None)."""
        Point = self._types["geometry_msgs/msg/Point"]
        if pose is None:
            pose_msg = self._types["geometry_msgs/msg/Pose"](
                position=Point(x=0.0, y=0.0, z=0.0), orientation=self._quaternion((0, 0, 0, 0)))
        else:
            x, y, yaw = (float(p) for p in pose)
            pose_msg = self._types["geometry_msgs/msg/Pose"](
                position=Point(x=x, y=y, z=0.0),
                orientation=self._quaternion((0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))))
        twist = self._types["geometry_msgs/msg/Twist"](
            linear=self._vector3((v, vy, 0.0)), angular=self._vector3((0.0, 0.0, omega)))
        msg = self._types[ODOMETRY](
            header=self._header(t, frame_id), child_frame_id=child_frame_id,
            pose=self._types["geometry_msgs/msg/PoseWithCovariance"](
                pose=pose_msg, covariance=np.zeros(36)),
            twist=self._types["geometry_msgs/msg/TwistWithCovariance"](
                twist=twist, covariance=np.zeros(36)))
        self.write_message(topic, ODOMETRY, msg, t if log_time is None else log_time)

    def write_twist(self, topic: str, t: float, v: float, omega: float, *, vy: float = 0.0,
                    frame_id: str = "base_link", log_time: float | None = None) -> None:
        """Write a ``geometry_msgs/TwistStamped`` in ``frame_id``."""
        twist = self._types["geometry_msgs/msg/Twist"](
            linear=self._vector3((v, vy, 0.0)), angular=self._vector3((0.0, 0.0, omega)))
        msg = self._types[TWIST_STAMPED](header=self._header(t, frame_id), twist=twist)
        self.write_message(topic, TWIST_STAMPED, msg, t if log_time is None else log_time)

    def _tf_message(self, t: float, transforms: Sequence[tuple[str, str, np.ndarray]]) -> Any:
        Stamped = self._types["geometry_msgs/msg/TransformStamped"]
        Transform = self._types["geometry_msgs/msg/Transform"]
        items = []
        for parent, child, T in transforms:
            T = np.asarray(T, dtype=float)
            if T.shape != (4, 4) or not np.isfinite(T).all():
                raise ValueError(f"transform {parent!r} -> {child!r} must be a finite (4, 4) "
                                 f"array, got shape {T.shape}")
            items.append(Stamped(
                header=self._header(t, parent), child_frame_id=child,
                transform=Transform(translation=self._vector3(T[:3, 3]),
                                    rotation=self._quaternion(matrix_to_quat(T[:3, :3])))))
        return self._types[TF_MESSAGE](transforms=items)

    def write_tf_static(self, transforms: Sequence[tuple[str, str, np.ndarray]], t: float,
                        *, topic: str = "/tf_static", log_time: float | None = None) -> None:
        """Write the fixed extrinsics: ``(parent, child, T_parent_child)`` triples, e.g.
        ``("base_link", "velodyne", T_base_velo)`` (for a camera, ``calib.T_ego_cam``)."""
        self.write_message(topic, TF_MESSAGE, self._tf_message(t, transforms),
                           t if log_time is None else log_time)

    def write_tf(self, t: float, transforms: Sequence[tuple[str, str, np.ndarray]], *,
                 topic: str = "/tf", log_time: float | None = None) -> None:
        """Write time-varying transforms (e.g. ``("odom", "base_link", T_odom_base)``)."""
        self.write_message(topic, TF_MESSAGE, self._tf_message(t, transforms),
                           t if log_time is None else log_time)
