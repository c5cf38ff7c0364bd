"""``RecordingConfig``: which topics of a recording feed fusionmot, and how to read them.

Loaded from the ``recording:`` section of a YAML config with :func:`fusionmot.config.from_dict`
(unknown keys are errors)::

    recording:
      lidar: /velodyne_points         # "auto" (the default): the one PointCloud2 topic
      camera: /camera/image_raw       # Image or CompressedImage; null: no camera
      camera_info: auto               # auto: <camera namespace>/camera_info, else the only one
      detections: null                # vision_msgs/Detection3DArray of an external detector
      odom: /odom                     # nav_msgs/Odometry or geometry_msgs/TwistStamped
      base_frame: base_link
      class_map: {Car: car, Pedestrian: pedestrian, Cyclist: cyclist}
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..config import from_dict, load_yaml

__all__ = ["AUTO", "DEFAULT_CLASS_MAP", "RecordingConfig", "load_recording_config"]

AUTO = "auto"
"""Topic value that asks for auto-detection by message type."""

DEFAULT_CLASS_MAP: dict[str, str] = {
    "car": "car",
    "vehicle": "car",
    "pedestrian": "pedestrian",
    "person": "pedestrian",
    "cyclist": "cyclist",
}
"""Detector class names (compared case-insensitively) -> fusionmot classes, by default."""

_ROLES = ("lidar", "camera", "camera_info", "detections", "odom")
_CHOICES = {
    "unknown_class": ("error", "drop"),
    "stamp_source": ("header", "log"),
    "late_messages": ("error", "drop"),
    "rectify": ("auto", "always", "never"),
}


def _default_class_map() -> dict[str, str]:
    return dict(DEFAULT_CLASS_MAP)


@dataclass(frozen=True)
class RecordingConfig:
    """Topic selection and decoding options of a ROS bag / MCAP recording.

    Attributes
    ----------
    lidar, camera, camera_info, detections, odom : str or None
        Topic of each input. ``"auto"`` picks the one topic of the matching type
        (``sensor_msgs/PointCloud2``; ``sensor_msgs/Image`` or ``CompressedImage``;
        ``sensor_msgs/CameraInfo``, preferring the camera's sibling ``<ns>/camera_info``;
        ``vision_msgs/Detection3DArray``; ``nav_msgs/Odometry``, else
        ``geometry_msgs/TwistStamped``): none means the input is absent, several are an error
        that lists them. ``None`` (YAML ``null``) switches the input off.
    tf, tf_static : str
        TF topics.
    base_frame : str
        The vehicle frame that fusionmot's ego frame is (x forward, y left, z up, REP 103):
        every sensor is placed relative to it through TF.
    class_map : dict of str to str
        Detector class ids -> fusionmot classes, keys compared case-insensitively; ROS 1
        ``vision_msgs`` ids are integers, written as their decimal string (``"1": car``).
    ignore_classes : tuple of str
        Detector classes dropped without error (counted), e.g. ``("traffic_light",)``.
    unknown_class : {"error", "drop"}
        A detection whose class is neither mapped nor ignored: a ``ValueError`` (default) or
        a counted drop.
    stamp_source : {"header", "log"}
        Order and time the messages by ``header.stamp`` (capture time, the default) or by
        the bag's log (receive) time, for drivers that leave the header stamp unset.
    reorder_window : float
        How far [s] a message's stamp may lag behind the log time of messages already read
        (sensor latency differences); messages are buffered this long to be put in stamp
        order.
    late_messages : {"error", "drop"}
        A message whose stamp lags more than ``reorder_window`` behind one already yielded:
        a ``ValueError`` (default) or a logged, counted drop.
    tf_max_extrapolation : float
        Seconds a ``/tf`` transform may be held before its first / after its last sample.
    rectify : {"auto", "always", "never"}
        Undistort raw images with the CameraInfo's ``K``, ``D``, ``R`` and ``P`` (OpenCV
        remap, as ``image_proc`` does) before detection, so that their pixels follow ``P``.
        ``auto`` does it when ``D`` is not zero (or ``R`` not identity) unless the image
        topic's name says ``rect`` (``image_rect``, ``image_rect_color``); ``always`` does it
        whenever ``D`` or ``R`` ask for it; ``never`` takes the images as rectified already.
    intensity_field : str or None
        PointCloud2 field returned as the 4th point column when present.
    ros2_distro : str
        Message definitions assumed for ROS 2 bags that carry none (rosbags' stores, e.g.
        ``humble``, ``jazzy``).
    """

    lidar: str | None = AUTO
    camera: str | None = AUTO
    camera_info: str | None = AUTO
    detections: str | None = AUTO
    odom: str | None = AUTO
    tf: str = "/tf"
    tf_static: str = "/tf_static"
    base_frame: str = "base_link"
    class_map: dict[str, str] = field(default_factory=_default_class_map)
    ignore_classes: tuple[str, ...] = ()
    unknown_class: str = "error"
    stamp_source: str = "header"
    reorder_window: float = 0.5
    late_messages: str = "error"
    tf_max_extrapolation: float = 0.1
    rectify: str = "auto"
    intensity_field: str | None = "intensity"
    ros2_distro: str = "humble"

    def __post_init__(self) -> None:
        w = "RecordingConfig"
        for name in _ROLES:
            value = getattr(self, name)
            if value is not None and (not isinstance(value, str) or not value.strip()):
                raise ValueError(f"{w}.{name} must be a topic name, 'auto' or null, got "
                                 f"{value!r}")
        for name in ("tf", "tf_static", "base_frame", "ros2_distro"):
            value = getattr(self, name)
            if not isinstance(value, str) or not value.strip():
                raise ValueError(f"{w}.{name} must be a non-empty str, got {value!r}")
        for name, choices in _CHOICES.items():
            if getattr(self, name) not in choices:
                raise ValueError(f"{w}.{name} must be one of {list(choices)}, got "
                                 f"{getattr(self, name)!r}")
        for name in ("reorder_window", "tf_max_extrapolation"):
            value = getattr(self, name)
            if (isinstance(value, bool) or not isinstance(value, (int, float))
                    or not math.isfinite(value) or value < 0):
                raise ValueError(f"{w}.{name} must be a number of seconds >= 0, got {value!r}")
            object.__setattr__(self, name, float(value))
        if not isinstance(self.class_map, dict):
            raise ValueError(f"{w}.class_map must be a mapping, got {self.class_map!r}")
        cmap: dict[str, str] = {}
        for key, value in self.class_map.items():
            if isinstance(key, bool) or not isinstance(key, (str, int)) or str(key).strip() == "":
                raise ValueError(f"{w}.class_map key must be a class id (str or int), got "
                                 f"{key!r}")
            if not isinstance(value, str) or not value or value != value.strip().lower():
                raise ValueError(f"{w}.class_map[{key!r}] must be a lower-case fusionmot "
                                 f"class name, got {value!r}")
            norm = str(key).strip().lower()
            if cmap.get(norm, value) != value:
                raise ValueError(f"{w}.class_map maps {norm!r} (case-insensitively) to both "
                                 f"{cmap[norm]!r} and {value!r}")
            cmap[norm] = value
        object.__setattr__(self, "class_map", cmap)
        if isinstance(self.ignore_classes, str) or not isinstance(
                self.ignore_classes, (tuple, list)):
            raise ValueError(f"{w}.ignore_classes must be a list of class ids, got "
                             f"{self.ignore_classes!r}")
        ignore = tuple(str(c).strip().lower() for c in self.ignore_classes)
        clash = sorted(set(ignore) & set(cmap))
        if clash:
            raise ValueError(f"{w}: classes {clash} are both in class_map and ignore_classes")
        object.__setattr__(self, "ignore_classes", ignore)
        if self.intensity_field is not None and (
                not isinstance(self.intensity_field, str) or not self.intensity_field):
            raise ValueError(f"{w}.intensity_field must be a field name or null, got "
                             f"{self.intensity_field!r}")

    def topic(self, role: str) -> str | None:
        """The configured topic of ``role`` (one of lidar, camera, camera_info, detections,
        odom): a name, ``"auto"`` or ``None``."""
        if role not in _ROLES:
            raise ValueError(f"role must be one of {list(_ROLES)}, got {role!r}")
        return getattr(self, role)

    @classmethod
    def from_mapping(cls, data: dict[str, Any] | None) -> RecordingConfig:
        """Build from a ``recording:`` mapping (unknown keys are a ``ValueError``)."""
        return from_dict(cls, data, "recording")


def load_recording_config(path: str | Path) -> RecordingConfig:
    """Read the ``recording:`` section of a YAML file (defaults when it has none)."""
    data = load_yaml(path)
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ValueError(f"config file {str(path)!r} must hold a mapping, got "
                         f"{type(data).__name__}")
    return RecordingConfig.from_mapping(data.get("recording"))
