"""Recordings in, results out: ROS 1 / ROS 2 bags and MCAP files, tracks.jsonl, Foxglove, rerun.

Reading (``rosbags``, the ``ros`` extra; ``mcap`` makes MCAP storage 3x faster to read). A
:class:`Recording` opens a ROS 1 ``.bag``, a ROS 2 bag folder (sqlite3 or mcap storage), a
``.db3`` or a bare ``.mcap``; :meth:`Recording.events` yields the decoded sensor data in
capture-time (``header.stamp``) order::

    from fusionmot.io import (CameraDetections, CameraImage, LidarScan, OdometrySample,
                              Recording, load_recording_config)

    cfg = load_recording_config("run.yaml")          # its recording: section (or RecordingConfig())
    with Recording("drive.bag", cfg) as rec:
        print(rec.describe())                        # topics, types, counts, chosen inputs
        rec.require("lidar", "odom")                 # a ValueError naming what is missing
        calib = rec.camera_calib()                   # CameraCalib: P from CameraInfo, pose from TF
        for ev in rec.events():
            if isinstance(ev, OdometrySample):       # ev.t, ev.ego(), ev.pose (x, y, yaw)
                ...
            elif isinstance(ev, LidarScan):          # ev.points (N, 4) float32 in the base frame
                ...
            elif isinstance(ev, CameraImage):        # ev.image (H, W, 3) RGB, rectified; ev.calib
                ...
            elif isinstance(ev, CameraDetections):   # ev.detections: CameraMeasurement, base frame
                ...

Writing: :class:`TracksJsonlWriter` (no extra package), :class:`FoxgloveWriter` (``foxglove-sdk``)
and :class:`RerunWriter` (``rerun-sdk``) take the tracker's :class:`fusionmot.Track` list per
output time; each writes under a temporary name beside its path and renames it when closed, so a
failure leaves no half-written file::

    with (TracksJsonlWriter(out / "tracks.jsonl") as jsonl,
          FoxgloveWriter(out / "tracks.mcap", base_frame=cfg.base_frame) as fox,
          RerunWriter(out / "run.rrd", calib=calib) as rrd):
        jsonl.write(t, tracks, odom_pose=pose)
        fox.write_frame(t, tracks, points=scan.points, clusters=clusters, detections=dets,
                        odom_pose=pose)
        rrd.write_frame(t, tracks, points=scan.points, clusters=clusters, detections=dets,
                        image=image, calib=calib)

:class:`BagWriter` writes bags and MCAP files from fusionmot data (``fusionmot sim-bag``,
tests)::

    with BagWriter("sim.mcap", "mcap") as bag:       # or "ros1", "ros2-sqlite3", "ros2-mcap"
        bag.write_tf_static([("base_link", "velodyne", T_ego_lidar),
                             ("base_link", "camera", calib.T_ego_cam)], t0)
        bag.write_pointcloud("/velodyne_points", t, points, "velodyne")
        bag.write_image("/camera/image_raw", t, image, "camera")
        bag.write_camera_info("/camera/camera_info", t, calib, "camera")
        bag.write_odometry("/odom", t, v, omega, pose=(x, y, yaw))

The decoders (:func:`decode_pointcloud2`, :func:`decode_image`, :func:`decode_detections`, ...)
are pure functions of message-like objects and need none of these packages.
"""

from .bagwriter import BAG_FORMATS, BagWriter
from .config import AUTO, DEFAULT_CLASS_MAP, RecordingConfig, load_recording_config
from .foxglove_mcap import FoxgloveWriter
from .image import (
    RAW_ENCODINGS,
    decode_compressed_image,
    decode_image,
    encode_compressed_image,
    encode_image,
)
from .jsonl import TracksJsonlWriter, track_records
from .messages import (
    CameraInfo,
    OdometrySample,
    camera_calib,
    decode_camera_info,
    decode_detections,
    decode_odometry,
    decode_twist,
    map_class,
)
from .pointcloud import PointFieldSpec, decode_pointcloud2, pack_pointcloud2, transform_cloud
from .reader import (
    CameraDetections,
    CameraImage,
    LidarScan,
    Message,
    Recording,
    Roles,
    TopicInfo,
    open_recording,
    recording_format,
)
from .rerun_rrd import RerunWriter
from .transforms import TfBuffer, quat_to_matrix, stamp_seconds, yaw_from_matrix

__all__ = [
    "AUTO", "BAG_FORMATS", "DEFAULT_CLASS_MAP", "RAW_ENCODINGS",
    "BagWriter", "CameraDetections", "CameraImage", "CameraInfo", "FoxgloveWriter", "LidarScan",
    "Message", "OdometrySample", "PointFieldSpec", "Recording", "RecordingConfig", "RerunWriter",
    "Roles", "TfBuffer", "TopicInfo", "TracksJsonlWriter",
    "camera_calib", "decode_camera_info", "decode_compressed_image", "decode_detections",
    "decode_image", "decode_odometry", "decode_pointcloud2", "decode_twist",
    "encode_compressed_image", "encode_image", "load_recording_config", "map_class",
    "open_recording", "pack_pointcloud2", "quat_to_matrix", "recording_format", "stamp_seconds",
    "track_records", "transform_cloud", "yaw_from_matrix",
]
