"""Reading recordings: ROS 1 bags, ROS 2 bags (sqlite3 or mcap storage) and bare MCAP files.

Everything is opened with rosbags (pure Python, no ROS install): ``rosbags.highlevel.AnyReader``
opens ROS 1 ``.bag`` files, ROS 2 bag folders of either storage plugin, single ``.db3`` files
and bare ROS 2 ``.mcap`` files (an MCAP with the ``ros2`` profile, read with the message
definitions it carries), and rosbags' typestore deserialises every message. When the ``mcap``
package is installed, the messages of MCAP storage are read with it instead of rosbags' MCAP
reader (3x faster, same bytes).

Time
----
Messages are ordered and timed by their ``header.stamp``, the capture time the driver put in
the message, not by the bag's log time (when the recorder received it): a camera frame that
took 80 ms through its pipeline is placed where it was taken. Since bags are stored in log
order, :meth:`Recording.messages` buffers messages for ``reorder_window`` seconds of log time
to emit them in stamp order. A ``tf2_msgs/TFMessage`` has no header: each of its transforms
carries its own, and the message is placed at the earliest of them; any other message without
a header is placed at its log time. ``stamp_source: log`` uses the log time for every message,
for drivers that leave the stamp unset (a zero stamp in a bag logged after 1973 is an error that
says so). TF lookups always use the transforms' own stamps.

Frames
------
Every sensor is placed in the base frame (``base_frame``, default ``base_link``: fusionmot's ego
frame, x forward, y left, z up) through TF at the message's stamp: LiDAR points, camera poses
and detections arrive in the base frame. The camera frame of :class:`CameraCalib` (x right,
y down, z forward) is the ROS optical frame of REP 103, so CameraInfo's ``P`` is used as it is.
"""

from __future__ import annotations

import heapq
import itertools
import logging
from collections import Counter
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..geometry import CameraCalib
from ..types import CameraMeasurement
from ._deps import require
from .config import AUTO, RecordingConfig
from .image import decode_compressed_image, decode_image
from .messages import (
    CameraInfo,
    OdometrySample,
    camera_calib,
    decode_camera_info,
    decode_detections,
    decode_odometry,
    decode_twist,
)
from .msgdefs import make_typestore, type_closure
from .pointcloud import decode_pointcloud2
from .transforms import TfBuffer, normalize_frame, stamp_seconds

__all__ = [
    "POINTCLOUD2", "IMAGE", "COMPRESSED_IMAGE", "CAMERA_INFO", "DETECTION3D_ARRAY",
    "ODOMETRY", "TWIST_STAMPED", "TF_MESSAGE",
    "TopicInfo",
    "Message",
    "LidarScan",
    "CameraImage",
    "CameraDetections",
    "Roles",
    "Recording",
    "open_recording",
    "recording_format",
]

logger = logging.getLogger(__name__)

POINTCLOUD2 = "sensor_msgs/msg/PointCloud2"
IMAGE = "sensor_msgs/msg/Image"
COMPRESSED_IMAGE = "sensor_msgs/msg/CompressedImage"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
DETECTION3D_ARRAY = "vision_msgs/msg/Detection3DArray"
ODOMETRY = "nav_msgs/msg/Odometry"
TWIST_STAMPED = "geometry_msgs/msg/TwistStamped"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"

#: role -> accepted message types, in order of preference for auto-detection
ROLE_TYPES: dict[str, tuple[str, ...]] = {
    "lidar": (POINTCLOUD2,),
    "camera": (IMAGE, COMPRESSED_IMAGE),
    "camera_info": (CAMERA_INFO,),
    "detections": (DETECTION3D_ARRAY,),
    "odom": (ODOMETRY, TWIST_STAMPED),
}

_UNSET_STAMP_LOG_TIME = 1e8  # [s]: a zero header stamp in a bag logged after 1973 is unset


@dataclass(frozen=True)
class TopicInfo:
    """A topic of a recording: name, message type (``pkg/msg/Name``) and message count."""

    name: str
    msgtype: str
    count: int


@dataclass(frozen=True, eq=False)
class Message:
    """One deserialised message.

    Attributes
    ----------
    topic, msgtype : str
    t : float
        Stamp [s]: ``header.stamp`` (see the module docstring) or the log time.
    log_time : float
        When the recorder received it [s].
    msg : object
        The rosbags message object (ROS field names).
    """

    topic: str
    msgtype: str
    t: float
    log_time: float
    msg: Any


@dataclass(frozen=True, eq=False)
class LidarScan:
    """A decoded LiDAR scan, moved into the base frame.

    Attributes
    ----------
    t : float
        Capture stamp [s].
    topic, frame_id : str
        Topic and the sensor frame of the message.
    points : ndarray, shape (N, 4) or (N, 3), float32
        ``(x, y, z[, intensity])`` in the base frame [m] (x forward, y left, z up), the
        non-finite points dropped.
    T_base_sensor : ndarray, shape (4, 4)
        The sensor's pose in the base frame used for ``points``.
    n_dropped : int
        Points dropped as non-finite.
    """

    t: float
    topic: str
    frame_id: str
    points: np.ndarray
    T_base_sensor: np.ndarray
    n_dropped: int = 0


@dataclass(frozen=True, eq=False)
class CameraImage:
    """A decoded camera image.

    Attributes
    ----------
    t : float
        Capture stamp [s].
    topic, frame_id : str
    image : ndarray, shape (H, W, 3), uint8
        RGB; rectified when the camera's ``D`` / ``R`` asked for it (see
        :attr:`RecordingConfig.rectify`), so that it follows ``calib.P``. May be read-only (an
        unpadded ``rgb8`` image is a view of the message's bytes): copy it to draw on it.
    calib : CameraCalib or None
        The pinhole model and its pose in the base frame; ``None`` when the recording has no
        CameraInfo for the camera.
    """

    t: float
    topic: str
    frame_id: str
    image: np.ndarray
    calib: CameraCalib | None


@dataclass(frozen=True, eq=False)
class CameraDetections:
    """The detections of an external 3D detector (``vision_msgs/Detection3DArray``).

    Attributes
    ----------
    t : float
        Stamp [s] of the array (that of the image they came from).
    topic, frame_id : str
    detections : tuple of CameraMeasurement
        In the base frame.
    dropped : dict of str to int
        Detections dropped per reason (ignored or unknown classes, no hypothesis).
    """

    t: float
    topic: str
    frame_id: str
    detections: tuple[CameraMeasurement, ...]
    dropped: dict[str, int] = field(default_factory=dict)


@dataclass(frozen=True)
class Roles:
    """The topic of each input of a recording after auto-detection (``None``: absent)."""

    lidar: str | None = None
    camera: str | None = None
    camera_info: str | None = None
    detections: str | None = None
    odom: str | None = None

    def items(self) -> Iterator[tuple[str, str]]:
        """``(role, topic)`` of the present inputs."""
        for name in ("lidar", "camera", "camera_info", "detections", "odom"):
            topic = getattr(self, name)
            if topic is not None:
                yield name, topic


def recording_format(path: str | Path) -> str:
    """The format of a recording: ``"ros1"``, ``"ros2-sqlite3"``, ``"ros2-mcap"`` or ``"mcap"``.

    Raises
    ------
    ValueError
        If the path does not exist or is none of these (named in the message).
    """
    path = Path(path)
    if not path.exists():
        raise ValueError(f"recording {str(path)!r} does not exist")
    if path.is_dir():
        meta = path / "metadata.yaml"
        if not meta.is_file():
            raise ValueError(f"recording {str(path)!r} is a folder without metadata.yaml: not a "
                             "ROS 2 bag")
        text = meta.read_text(errors="replace")
        for plugin in ("sqlite3", "mcap"):
            if f"storage_identifier: {plugin}" in text:
                return f"ros2-{plugin}"
        raise ValueError(f"ROS 2 bag {str(path)!r}: metadata.yaml names no storage_identifier "
                         "sqlite3 or mcap")
    suffix = path.suffix.lower()
    if suffix == ".bag":
        return "ros1"
    if suffix == ".mcap":
        return "mcap"
    if suffix == ".db3":
        return "ros2-sqlite3"
    raise ValueError(f"recording {str(path)!r} is not a ROS 1 .bag, a ROS 2 bag folder, a .db3 or "
                     "an .mcap file")


def _rosbags_errors() -> tuple[type[BaseException], ...]:
    """Exceptions rosbags (and what it stands on) raises for unreadable files."""
    import sqlite3
    import struct

    from rosbags.highlevel import AnyReaderError
    from rosbags.rosbag1 import ReaderError as Reader1Error
    from rosbags.rosbag2 import ReaderError as Reader2Error
    from rosbags.serde import SerdeError
    from rosbags.typesys import TypesysError

    errors: list[type[BaseException]] = [
        AnyReaderError, Reader1Error, Reader2Error, SerdeError, TypesysError, sqlite3.Error,
        struct.error, EOFError, KeyError, IndexError, AssertionError, UnicodeDecodeError, OSError]
    try:  # rosbags >= 0.10 reads sqlite3 bags through apsw
        import apsw

        errors.append(apsw.Error)
    except ImportError:  # pragma: no cover - older rosbags use the standard sqlite3
        pass
    try:
        from mcap.exceptions import McapError

        errors.append(McapError)
    except ImportError:
        pass
    return tuple(errors)


class Recording:
    """An open recording: topics, time-ordered messages, TF, calibration, odometry, sensor events.

    Parameters
    ----------
    path : str or Path
        A ROS 1 ``.bag``, a ROS 2 bag folder (sqlite3 or mcap storage), a ``.db3`` or a bare
        ``.mcap`` file.
    config : RecordingConfig, optional
        Topic selection and options; defaults to auto-detection of every input.

    Raises
    ------
    ValueError
        If the file is missing, of an unknown format, truncated or corrupt (the message names
        the file), or the config names a topic that is not in it, or auto-detection is
        ambiguous.
    ImportError
        Without rosbags (the ``ros`` extra).

    Examples
    --------
    >>> with Recording("drive.bag", RecordingConfig(lidar="/velodyne_points")) as rec:
    ...     for event in rec.events():                                    # doctest: +SKIP
    ...         ...
    """

    def __init__(self, path: str | Path, config: RecordingConfig | None = None) -> None:
        highlevel = require("rosbags.highlevel", "reading ROS bags and MCAP files")
        self.path = Path(path)
        self.config = config if config is not None else RecordingConfig()
        self.format = recording_format(self.path)
        self.ros_version = 1 if self.format == "ros1" else 2
        self.stats: Counter[str] = Counter()
        self._errors = _rosbags_errors()
        fallback = make_typestore(self.ros_version, self.config.ros2_distro)
        try:
            self._reader = highlevel.AnyReader([self.path], default_typestore=fallback)
            self._reader.open()
        except self._errors as exc:
            raise ValueError(f"cannot read recording {str(self.path)!r} ({self.format}): "
                             f"{type(exc).__name__}: {exc}") from exc
        self._open = True
        store = self._reader.typestore
        absent = {c.msgtype for c in self._reader.connections if c.msgtype not in store.fielddefs}
        if absent:  # a bag with definitions for some types only
            needed = type_closure(fallback.fielddefs, absent)
            store.register({k: v for k, v in needed.items() if k not in store.fielddefs})
        self._deserialize = (store.deserialize_ros1 if self.ros_version == 1
                             else store.deserialize_cdr)
        self.topics: dict[str, TopicInfo] = {
            name: TopicInfo(name, info.msgtype or "", int(info.msgcount))
            for name, info in sorted(self._reader.topics.items())
        }
        self.roles = self._resolve_roles()
        self._mcap_files = self._mcap_paths()
        self._tf: TfBuffer | None = None
        self._camera_info: CameraInfo | None = None

    # ------------------------------------------------------------------ life cycle

    def close(self) -> None:
        """Close the file (idempotent)."""
        if self._open:
            self._open = False
            self._reader.close()

    def __enter__(self) -> Recording:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"Recording({str(self.path)!r}, format={self.format!r}, roles={self.roles})"

    # ------------------------------------------------------------------ topics

    @property
    def start_time(self) -> float:
        """Log time of the first message [s]."""
        return self._reader.start_time * 1e-9

    @property
    def end_time(self) -> float:
        """Log time of the last message [s]."""
        return (self._reader.end_time - 1) * 1e-9 if self._reader.message_count else 0.0

    @property
    def duration(self) -> float:
        """Log-time span of the recording [s]."""
        return max(self.end_time - self.start_time, 0.0)

    def topics_of_type(self, *msgtypes: str) -> list[str]:
        """Topics whose type is one of ``msgtypes`` (``pkg/msg/Name``), sorted."""
        return [t.name for t in self.topics.values() if t.msgtype in msgtypes]

    def describe(self) -> str:
        """A table of the topics (name, type, count) and the resolved roles."""
        width = max([len(t) for t in self.topics] + [5])
        lines = [f"{str(self.path)} ({self.format}, {self.duration:.2f} s)"]
        lines += [f"  {t.name:<{width}}  {t.msgtype:<40}  {t.count:>7}"
                  for t in self.topics.values()]
        lines += [f"  {role}: {topic}" for role, topic in self.roles.items()]
        return "\n".join(lines)

    def _check_topic(self, role: str, topic: str) -> str:
        if topic not in self.topics:
            listing = ", ".join(f"{t.name} ({t.msgtype})" for t in self.topics.values())
            raise ValueError(f"recording.{role}: topic {topic!r} is not in {str(self.path)!r}; "
                             f"its topics are: {listing or 'none'}")
        msgtype = self.topics[topic].msgtype
        if msgtype not in ROLE_TYPES[role]:
            raise ValueError(f"recording.{role}: topic {topic!r} has type {msgtype!r}, expected "
                             f"{' or '.join(ROLE_TYPES[role])}")
        return topic

    def _auto(self, role: str, prefer: str | None = None) -> str | None:
        for msgtype in ROLE_TYPES[role]:
            candidates = self.topics_of_type(msgtype)
            if prefer is not None and prefer in candidates:
                return prefer
            if len(candidates) == 1:
                return candidates[0]
            if len(candidates) > 1:
                raise ValueError(
                    f"recording.{role} is 'auto' but {str(self.path)!r} has {len(candidates)} "
                    f"topics of type {msgtype}: {candidates}; set recording.{role} to one of "
                    "them (or null)"
                )
        return None

    def _resolve_roles(self) -> Roles:
        cfg = self.config
        chosen: dict[str, str | None] = {}
        for role in ("lidar", "camera", "detections", "odom"):
            topic = cfg.topic(role)
            chosen[role] = (self._auto(role) if topic == AUTO
                            else None if topic is None else self._check_topic(role, topic))
        info = cfg.camera_info
        if info == AUTO:
            sibling = None
            if chosen["camera"] is not None:
                ns = chosen["camera"].removesuffix("/compressed").rsplit("/", 1)[0]
                sibling = f"{ns}/camera_info"
            chosen["camera_info"] = self._auto("camera_info", prefer=sibling)
        else:
            chosen["camera_info"] = None if info is None else self._check_topic("camera_info",
                                                                                info)
        return Roles(**chosen)

    def require(self, *roles: str) -> None:
        """Raise a ``ValueError`` naming each of ``roles`` that the recording lacks.

        E.g. ``rec.require("lidar", "odom")`` before tracking with ego motion.
        """
        absent = [r for r in roles if getattr(self.roles, r) is None]
        if absent:
            hints = "; ".join(
                f"{r}: no topic of type {' or '.join(ROLE_TYPES[r])}"
                + (" (switched off by the config)" if self.config.topic(r) is None else "")
                for r in absent)
            raise ValueError(f"recording {str(self.path)!r} lacks {', '.join(absent)} ({hints}); "
                             f"set recording.<role> to a topic of: {list(self.topics)}")

    # ------------------------------------------------------------------ messages

    def _stamp(self, topic: str, msgtype: str, msg: Any, log_t: float) -> float:
        if self.config.stamp_source == "log":
            return log_t
        if msgtype == TF_MESSAGE:
            stamps = [stamp_seconds(tr.header.stamp) for tr in msg.transforms]
            return min(stamps) if stamps else log_t
        header = getattr(msg, "header", None)
        if header is None:
            return log_t
        stamp = header.stamp
        if stamp.sec == 0 and stamp.nanosec == 0 and log_t > _UNSET_STAMP_LOG_TIME:
            raise ValueError(f"topic {topic!r} has header.stamp = 0 (unset) at log time "
                             f"{log_t:.3f} s; set recording.stamp_source: log to use log times")
        return stamp_seconds(stamp)

    def _mcap_paths(self) -> list[Path] | None:
        """The MCAP storage files, when the ``mcap`` package can read them (see :meth:`_raw`)."""
        if self.format not in ("mcap", "ros2-mcap"):
            return None
        try:
            import mcap.reader  # noqa: F401
            from rosbags.rosbag2.storage_mcap import McapReader

            storage = self._reader.readers[0].storage
            if isinstance(storage, McapReader):
                return [Path(storage.path)]
            if storage.metadata.compression_mode == "message":
                return None  # rosbags decompresses each message
            if storage.storages and all(isinstance(x, McapReader) for x in storage.storages):
                return [Path(x.path) for x in storage.storages]
        except (ImportError, AttributeError):  # another rosbags layout: read through rosbags
            return None
        return None

    def _mcap_messages(self, conns: Sequence[Any]) -> Iterator[tuple[Any, int, bytes]]:
        """``(connection, log time [ns], raw bytes)`` of MCAP storage, read with the ``mcap``
        package (3x faster than rosbags' MCAP reader), in log-time order across the files."""
        from mcap.reader import make_reader

        by_topic = {c.topic: c for c in conns}

        def one(path: Path) -> Iterator[tuple[int, str, bytes]]:
            with path.open("rb") as fh:
                for _, channel, message in make_reader(fh).iter_messages(
                        topics=list(by_topic), log_time_order=True):
                    yield message.log_time, channel.topic, message.data

        streams = [one(p) for p in self._mcap_files or ()]
        merged = streams[0] if len(streams) == 1 else heapq.merge(*streams, key=lambda m: m[0])
        for log_ns, topic, data in merged:
            yield by_topic[topic], log_ns, data

    def _raw(self, topics: Sequence[str]) -> Iterator[Message]:
        conns = [c for c in self._reader.connections if c.topic in set(topics)]
        if not conns:
            return
        source = (self._mcap_messages(conns) if self._mcap_files
                  else self._reader.messages(connections=conns))
        seen: Counter[str] = Counter()
        try:
            for conn, log_ns, raw in source:
                # a memoryview: rosbags' CDR reader slices its input, which copies bytes (1 ms
                # for a 2 MB cloud) and is free on a memoryview; arrays then view the raw bytes
                msg = self._deserialize(memoryview(raw), conn.msgtype)
                log_t = log_ns * 1e-9
                seen[conn.topic] += 1
                yield Message(conn.topic, conn.msgtype,
                              self._stamp(conn.topic, conn.msgtype, msg, log_t), log_t, msg)
        except self._errors as exc:
            raise ValueError(f"cannot read recording {str(self.path)!r} ({self.format}): "
                             f"{type(exc).__name__}: {exc} (truncated or corrupt?)") from exc
        # a damaged chunk can end a chunk's messages early without an error from the reader
        short = {t: (seen[t], self.topics[t].count) for t in {c.topic for c in conns}
                 if seen[t] < self.topics[t].count}
        if short:
            detail = ", ".join(f"{t}: {n} of {m}" for t, (n, m) in sorted(short.items()))
            raise ValueError(f"recording {str(self.path)!r} ({self.format}) is corrupt: its index "
                             f"lists more messages than could be read ({detail})")

    def messages(self, topics: Iterable[str]) -> Iterator[Message]:
        """The messages of ``topics``, deserialised, in stamp order.

        Messages are held for ``reorder_window`` seconds of log time to be sorted by stamp
        (ties keep log order). One whose stamp is earlier than a message already yielded
        (it arrived more than the window late) is an error, or a counted drop
        (``stats["late:<topic>"]``) with ``late_messages: drop``.

        Raises
        ------
        ValueError
            For a topic not in the recording, a late message (see above), an unset stamp, or
            an unreadable file.
        """
        topics = list(dict.fromkeys(topics))
        for t in topics:
            if t not in self.topics:
                raise ValueError(f"topic {t!r} is not in {str(self.path)!r}; its topics are "
                                 f"{list(self.topics)}")
        if not self._open:
            raise ValueError(f"recording {str(self.path)!r} is closed")
        if self.config.stamp_source == "log":
            yield from self._raw(topics)
            return
        window = self.config.reorder_window
        heap: list[tuple[float, int, Message]] = []
        counter = itertools.count()
        last: Message | None = None
        for m in self._raw(topics):
            if last is not None and m.t < last.t:
                if self.config.late_messages == "error":
                    raise ValueError(
                        f"message on {m.topic!r} stamped {m.t:.6f} s arrived at log time "
                        f"{m.log_time:.6f} s, after a message stamped {last.t:.6f} s on "
                        f"{last.topic!r} was emitted: more than recording.reorder_window = "
                        f"{window} s late; raise reorder_window or set late_messages: drop"
                    )
                self.stats[f"late:{m.topic}"] += 1
                logger.warning("dropped a message on %s stamped %.6f s: later than the reorder "
                               "window", m.topic, m.t)
                continue
            heapq.heappush(heap, (m.t, next(counter), m))
            while heap and heap[0][0] <= m.log_time - window:
                last = heapq.heappop(heap)[2]
                yield last
        while heap:
            yield heapq.heappop(heap)[2]

    # ------------------------------------------------------------------ TF, calibration, odometry

    @property
    def tf(self) -> TfBuffer:
        """TF of the whole recording (``/tf_static`` and ``/tf``, read in one pass, cached)."""
        if self._tf is None:
            buf = TfBuffer(self.config.tf_max_extrapolation)
            names = [t for t in (self.config.tf_static, self.config.tf) if t in self.topics]
            for name in names:
                if self.topics[name].msgtype != TF_MESSAGE:
                    raise ValueError(f"TF topic {name!r} has type {self.topics[name].msgtype!r}, "
                                     f"expected {TF_MESSAGE}")
            for m in self._raw(names):
                buf.add_message(m.msg, static=m.topic == self.config.tf_static,
                                where=f"TFMessage on {m.topic!r}")
            self._tf = buf
        return self._tf

    def sensor_pose(self, frame_id: str, t: float | None = None) -> np.ndarray:
        """``T_base_sensor`` (4, 4) of a sensor frame at ``t`` [s] (``None``: latest).

        Raises
        ------
        ValueError
            If TF has no path from ``frame_id`` to the base frame (naming both).
        """
        frame = normalize_frame(frame_id) or self.config.base_frame
        return self.tf.lookup(self.config.base_frame, frame, t)

    def camera_info(self) -> CameraInfo:
        """The first CameraInfo of the camera_info topic (the calibration is taken as fixed).

        Raises
        ------
        ValueError
            If the recording has no camera_info topic or it holds no message.
        """
        if self._camera_info is None:
            self.require("camera_info")
            topic = self.roles.camera_info
            assert topic is not None
            first = next(iter(self._raw([topic])), None)
            if first is None:
                raise ValueError(f"camera_info topic {topic!r} of {str(self.path)!r} has no "
                                 "message")
            self._camera_info = decode_camera_info(first.msg, topic=topic)
        return self._camera_info

    def camera_calib(self, t: float | None = None) -> CameraCalib:
        """The camera's :class:`CameraCalib`: ``P`` from CameraInfo, the pose from TF at ``t``.

        Raises
        ------
        ValueError
            Without camera info, or without TF from its ``frame_id`` to the base frame.
        """
        info = self.camera_info()
        return camera_calib(info, self.sensor_pose(info.frame_id, t))

    def odometry(self) -> list[OdometrySample]:
        """Every odometry sample, in stamp order, in the base frame.

        Raises
        ------
        ValueError
            If the recording has no odometry topic (``recording.odom``).
        """
        self.require("odom")
        topic = self.roles.odom
        assert topic is not None
        return [self._decode_odom(m) for m in self.messages([topic])]

    def _decode_odom(self, m: Message) -> OdometrySample:
        decode = decode_odometry if m.msgtype == ODOMETRY else decode_twist
        tf = self.tf if self._needs_tf_for_odom(m) else None
        return decode(m.msg, base_frame=self.config.base_frame, tf=tf, topic=m.topic, t=m.t)

    def _needs_tf_for_odom(self, m: Message) -> bool:
        frame = m.msg.child_frame_id if m.msgtype == ODOMETRY else m.msg.header.frame_id
        frame = normalize_frame(frame)
        return bool(frame) and frame != self.config.base_frame

    # ------------------------------------------------------------------ sensor events

    def events(
        self, roles: Sequence[str] | None = None
    ) -> Iterator[LidarScan | CameraImage | CameraDetections | OdometrySample]:
        """Decoded sensor data of the recording, in stamp order.

        Yields :class:`LidarScan` (points in the base frame), :class:`CameraImage` (RGB,
        rectified, with its calibration), :class:`CameraDetections` (in the base frame) and
        :class:`fusionmot.io.OdometrySample` (base-frame speeds), one per message of the
        resolved topics (:attr:`roles`), or of the ``roles`` named.

        Raises
        ------
        ValueError
            From the decoders (unknown image encoding, a cloud without x/y/z, an unknown
            detection class, ...), for missing TF, a calibration that changes during the
            recording, or an unreadable file.
        """
        wanted = list(roles) if roles is not None else [
            r for r, _ in self.roles.items() if r != "camera_info"]
        topic_role: dict[str, str] = {}
        for role in wanted:
            if role not in ROLE_TYPES:
                raise ValueError(f"roles must be among {list(ROLE_TYPES)}, got {role!r}")
            self.require(role)
            topic_role[getattr(self.roles, role)] = role
        info = calib = rectifier = None
        calib_pose: np.ndarray | None = None
        if "camera" in wanted and self.roles.camera_info is not None:
            info = self.camera_info()
            topic_role.setdefault(self.roles.camera_info, "camera_info")
            rectifier = self._rectifier(info, self.roles.camera or "")
        cfg = self.config
        for m in self.messages(list(topic_role)):
            role = topic_role[m.topic]
            if role == "lidar":
                yield self._lidar(m)
            elif role == "camera":
                image = (decode_image(m.msg, topic=m.topic) if m.msgtype == IMAGE
                         else decode_compressed_image(m.msg, topic=m.topic))
                if info is not None:
                    h, w = image.shape[:2]
                    if (w, h) != (info.width, info.height):
                        raise ValueError(f"image on {m.topic!r} at t = {m.t:.6f} s is {w}x{h} "
                                         f"px, its CameraInfo says {info.width}x{info.height}")
                    if rectifier is not None:
                        image = rectifier(image)
                    pose = self.sensor_pose(info.frame_id, m.t)
                    if calib is None or calib_pose is None or not np.array_equal(pose, calib_pose):
                        calib, calib_pose = camera_calib(info, pose), pose
                yield CameraImage(m.t, m.topic, normalize_frame(m.msg.header.frame_id), image,
                                  calib)
            elif role == "camera_info":
                again = decode_camera_info(m.msg, topic=m.topic)
                if info is not None and not again.same_calibration(info):
                    raise ValueError(f"CameraInfo on {m.topic!r} changes at t = {m.t:.6f} s; a "
                                     "calibration that changes during a recording is not "
                                     "supported")
            elif role == "detections":
                dets, dropped = decode_detections(
                    m.msg, tf=self.tf, base_frame=cfg.base_frame, class_map=cfg.class_map,
                    ignore_classes=cfg.ignore_classes, unknown_class=cfg.unknown_class,
                    topic=m.topic, t=m.t)
                for reason, n in dropped.items():
                    self.stats[f"detections_dropped:{reason}"] += n
                yield CameraDetections(m.t, m.topic, normalize_frame(m.msg.header.frame_id),
                                       tuple(dets), dict(dropped))
            else:
                yield self._decode_odom(m)

    def _lidar(self, m: Message) -> LidarScan:
        frame = normalize_frame(m.msg.header.frame_id)
        T = self.sensor_pose(frame, m.t)
        points, n_bad = decode_pointcloud2(
            m.msg, topic=m.topic, intensity_field=self.config.intensity_field,
            transform=None if np.array_equal(T, np.eye(4)) else T)
        self.stats["nonfinite_points"] += n_bad
        return LidarScan(m.t, m.topic, frame, points, T, n_bad)

    def _rectifier(self, info: CameraInfo, topic: str) -> Any:
        """A :class:`Rectifier` when the camera's images need one (see ``config.rectify``)."""
        if not info.distorted or self.config.rectify == "never":
            return None
        last = topic.removesuffix("/compressed").rsplit("/", 1)[-1]
        if self.config.rectify == "auto" and "rect" in last:
            return None  # image_rect, image_rect_color: rectified by image_proc
        from .rectify import Rectifier

        return Rectifier(info)


def open_recording(path: str | Path, config: RecordingConfig | None = None) -> Recording:
    """Open a recording (see :class:`Recording`); use it as a context manager."""
    return Recording(path, config)
