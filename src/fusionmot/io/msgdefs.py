"""Message definitions and rosbags typestores for reading and writing bags.

rosbags ships the standard ROS 1 (noetic) and ROS 2 message sets but not ``vision_msgs`` (nor,
for ROS 1, ``tf2_msgs``); this module registers its 3D detection messages from their ``.msg``
text, in both layouts:

* ROS 2 (``vision_msgs`` >= 3, humble and later): ``results[i].hypothesis.class_id`` (string)
  and ``.score``, ``Detection3D.id`` (string);
* ROS 1 (``vision_msgs`` noetic): ``results[i].id`` (int64) and ``results[i].score``, and
  ``Detection3D.source_cloud`` (a PointCloud2).

A bag that carries its own definitions (ROS 1 bags and MCAP files always do, ROS 2 sqlite3
bags from rosbag2 >= iron do) is read with those; these serve bags without them and the writer.
"""

from __future__ import annotations

import functools
from collections.abc import Iterable
from typing import Any

from ._deps import require

__all__ = ["VISION_MSGS_ROS2", "VISION_MSGS_ROS1", "make_typestore", "type_closure"]

VISION_MSGS_ROS2: dict[str, str] = {
    "vision_msgs/msg/ObjectHypothesis": "string class_id\nfloat64 score\n",
    "vision_msgs/msg/ObjectHypothesisWithPose": (
        "vision_msgs/ObjectHypothesis hypothesis\ngeometry_msgs/PoseWithCovariance pose\n"
    ),
    "vision_msgs/msg/BoundingBox3D": "geometry_msgs/Pose center\ngeometry_msgs/Vector3 size\n",
    "vision_msgs/msg/Detection3D": (
        "std_msgs/Header header\nvision_msgs/ObjectHypothesisWithPose[] results\n"
        "vision_msgs/BoundingBox3D bbox\nstring id\n"
    ),
    "vision_msgs/msg/Detection3DArray": (
        "std_msgs/Header header\nvision_msgs/Detection3D[] detections\n"
    ),
}
"""``vision_msgs`` (ROS 2, >= 3.0) 3D detection definitions, ``.msg`` text by type name."""

VISION_MSGS_ROS1: dict[str, str] = {
    # not vision_msgs, but missing from rosbags' noetic store as well
    "tf2_msgs/msg/TFMessage": "geometry_msgs/TransformStamped[] transforms\n",
    "vision_msgs/msg/ObjectHypothesisWithPose": (
        "int64 id\nfloat64 score\ngeometry_msgs/PoseWithCovariance pose\n"
    ),
    "vision_msgs/msg/BoundingBox3D": "geometry_msgs/Pose center\ngeometry_msgs/Vector3 size\n",
    "vision_msgs/msg/Detection3D": (
        "std_msgs/Header header\nvision_msgs/ObjectHypothesisWithPose[] results\n"
        "vision_msgs/BoundingBox3D bbox\nsensor_msgs/PointCloud2 source_cloud\n"
    ),
    "vision_msgs/msg/Detection3DArray": (
        "std_msgs/Header header\nvision_msgs/Detection3D[] detections\n"
    ),
}
"""``vision_msgs`` (ROS 1 noetic) 3D detection definitions, and ``tf2_msgs/TFMessage``."""


@functools.lru_cache(maxsize=8)
def make_typestore(ros_version: int, distro: str = "humble") -> Any:
    """A rosbags typestore with the standard messages and ``vision_msgs`` (cached: do not
    register more types in it).

    Parameters
    ----------
    ros_version : {1, 2}
        ROS 1 (noetic) or ROS 2 message layouts.
    distro : str, optional
        ROS 2 distribution of rosbags' stores (``humble``, ``jazzy``, ...).

    Raises
    ------
    ValueError
        For an unknown ROS version or distribution.
    """
    typesys = require("rosbags.typesys", "reading and writing ROS bags")
    if ros_version == 1:
        store = typesys.get_typestore(typesys.Stores.ROS1_NOETIC)
        texts = VISION_MSGS_ROS1
    elif ros_version == 2:
        name = f"ROS2_{distro.strip().upper()}"
        if name not in typesys.Stores.__members__:
            known = [m[5:].lower() for m in typesys.Stores.__members__ if m.startswith("ROS2_")]
            raise ValueError(f"ros2_distro must be one of {known}, got {distro!r}")
        store = typesys.get_typestore(typesys.Stores[name])
        texts = VISION_MSGS_ROS2
    else:
        raise ValueError(f"ros_version must be 1 or 2, got {ros_version!r}")
    types: dict[str, Any] = {}
    for name, text in texts.items():
        types.update(typesys.get_types_from_msg(text, name))
    store.register(types)
    return store


def type_closure(fielddefs: dict[str, Any], names: Iterable[str]) -> dict[str, Any]:
    """The definitions of ``names`` and of every type they contain, from ``fielddefs`` (a
    typestore's), to register just those in another typestore."""
    out: dict[str, Any] = {}
    todo = [n for n in names if n in fielddefs]

    def walk(node: Any) -> None:
        if isinstance(node, str):
            if node in fielddefs and node not in out:
                todo.append(node)
        elif isinstance(node, (tuple, list)):
            for item in node:
                walk(item)

    while todo:
        name = todo.pop()
        if name in out:
            continue
        out[name] = fielddefs[name]
        walk(fielddefs[name][1])
    return out
