"""Recordings in, results out: ROS 1 / ROS 2 bags and MCAP files, tracks.jsonl, Foxglove, rerun.

Reading (needs ``rosbags``, the ``ros`` extra)::

    from fusionmot.io import Recording, RecordingConfig, LidarScan, CameraImage, OdometrySample
    with Recording("drive.bag", RecordingConfig(base_frame="base_link")) as rec:
        print(rec.describe())                        # topics, types, counts, chosen inputs
        for event in rec.events():                   # stamp (capture-time) order
            if isinstance(event, LidarScan): ...     # event.points (N, 4), base frame

Writing: :class:`TracksJsonlWriter` (no extra package), :class:`FoxgloveWriter` (``foxglove-sdk``)
and :class:`RerunWriter` (``rerun-sdk``), all written under a temporary name and renamed when
closed; :class:`BagWriter` writes bags and MCAP files from fusionmot data.

The decoders (:func:`decode_pointcloud2`, :func:`decode_image`, ...) are pure functions of
message-like objects and need none of these packages.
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
