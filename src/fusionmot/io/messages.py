"""Decoders of the non-array messages: CameraInfo, Odometry / TwistStamped, Detection3DArray.

Each is a pure function of the message (any object with the ROS attributes; ROS 1 and ROS 2
field spellings both work) and, where frames must be changed, of a :class:`TfBuffer`.
"""

from __future__ import annotations

import logging
import math
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..geometry import CameraCalib, invert_transform, make_transform
from ..types import CameraMeasurement, EgoMotion
from .transforms import (
    TfBuffer,
    normalize_frame,
    quat_to_matrix,
    stamp_seconds,
    transform_from_msg,
    yaw_from_matrix,
)

__all__ = [
    "CameraInfo",
    "OdometrySample",
    "decode_camera_info",
    "camera_calib",
    "decode_odometry",
    "decode_twist",
    "decode_detections",
    "map_class",
]

logger = logging.getLogger(__name__)


def _get(msg: Any, *names: str) -> Any:
    """The first attribute of ``msg`` among ``names`` (ROS 2 ``k`` / ROS 1 ``K``)."""
    for name in names:
        if hasattr(msg, name):
            return getattr(msg, name)
    raise AttributeError(f"message {type(msg).__name__} has none of the fields {names}")


# --------------------------------------------------------------------------------- CameraInfo


@dataclass(frozen=True)
class CameraInfo:
    """The content of a ``sensor_msgs/CameraInfo`` that fusionmot uses.

    Attributes
    ----------
    frame_id : str
        The camera's optical frame (x right, y down, z forward, REP 103).
    width, height : int
        Image size [px].
    distortion_model : str
        ``plumb_bob``, ``rational_polynomial``, ``equidistant`` or ``""``.
    D : ndarray, shape (n,)
        Distortion coefficients of the raw image.
    K : ndarray, shape (3, 3)
        Intrinsics of the raw image.
    R : ndarray, shape (3, 3)
        Rectification rotation (rectified frame from optical frame); identity for a
        monocular camera.
    P : ndarray, shape (3, 4)
        Projection of the rectified image.
    """

    frame_id: str
    width: int
    height: int
    distortion_model: str
    D: np.ndarray
    K: np.ndarray
    R: np.ndarray
    P: np.ndarray

    @property
    def distorted(self) -> bool:
        """True when a raw image needs remapping: non-zero ``D`` or ``R`` not identity."""
        return bool(np.any(self.D != 0) or not np.allclose(self.R, np.eye(3), atol=1e-9))

    def same_calibration(self, other: CameraInfo) -> bool:
        """Whether ``other`` describes the same camera (size, frame, D, K, R, P)."""
        return (self.frame_id == other.frame_id and self.width == other.width
                and self.height == other.height and self.D.shape == other.D.shape
                and all(np.array_equal(getattr(self, a), getattr(other, a))
                        for a in ("D", "K", "R", "P")))


def decode_camera_info(msg: Any, *, topic: str = "") -> CameraInfo:
    """Read a ``sensor_msgs/CameraInfo``.

    Raises
    ------
    ValueError
        If the size is not positive, a matrix is not finite, ``P`` is all zeros (an
        uncalibrated camera), or binning / a region of interest is set (not supported).
    """
    where = f"CameraInfo on topic {topic!r}" if topic else "CameraInfo"
    width, height = int(msg.width), int(msg.height)
    if width <= 0 or height <= 0:
        raise ValueError(f"{where} has image size {width}x{height}, expected positive sizes")
    D = np.array(_get(msg, "d", "D"), dtype=float).reshape(-1)
    K = np.array(_get(msg, "k", "K"), dtype=float).reshape(3, 3)
    R = np.array(_get(msg, "r", "R"), dtype=float).reshape(3, 3)
    P = np.array(_get(msg, "p", "P"), dtype=float).reshape(3, 4)
    for name, value in (("D", D), ("K", K), ("R", R), ("P", P)):
        if not np.isfinite(value).all():
            raise ValueError(f"{where}: {name} must be finite, got {value.tolist()}")
    if not np.any(P):
        raise ValueError(f"{where} has P = 0: the camera is not calibrated")
    if not np.any(R):
        R = np.eye(3)  # an unset R: the driver did not rectify, treat as identity
    bx, by = int(getattr(msg, "binning_x", 0)), int(getattr(msg, "binning_y", 0))
    roi = getattr(msg, "roi", None)
    has_roi = roi is not None and (int(roi.x_offset) or int(roi.y_offset)
                                   or int(roi.width) not in (0, width)
                                   or int(roi.height) not in (0, height))
    if bx > 1 or by > 1 or has_roi:
        raise ValueError(f"{where} sets binning ({bx}, {by}) or a region of interest: "
                         "not supported, publish full-resolution images")
    return CameraInfo(
        frame_id=normalize_frame(msg.header.frame_id), width=width, height=height,
        distortion_model=str(msg.distortion_model), D=D, K=K, R=R, P=P,
    )


def camera_calib(info: CameraInfo, T_base_optical: np.ndarray) -> CameraCalib:
    """The :class:`CameraCalib` of a (rectified) camera image.

    fusionmot's camera frame (x right, y down, z forward) is the ROS optical frame of REP 103,
    so no axis change is needed; the rectified image's frame is the optical frame turned by
    ``R``: ``T_cam_ego = [R 0; 0 1] @ inv(T_base_optical)``, with ``P`` as the projection.

    Parameters
    ----------
    info : CameraInfo
        The calibration.
    T_base_optical : ndarray, shape (4, 4)
        Pose of the optical frame (``info.frame_id``) in the base frame, from TF.
    """
    T_rect_optical = make_transform(info.R, np.zeros(3))
    T_cam_ego = T_rect_optical @ invert_transform(np.asarray(T_base_optical, dtype=float))
    return CameraCalib(P=info.P, T_cam_ego=T_cam_ego, width=info.width, height=info.height)


# ---------------------------------------------------------------------------------- odometry


@dataclass(frozen=True)
class OdometrySample:
    """Ego speeds (and pose) of the base frame at one time.

    Attributes
    ----------
    t : float
        Stamp [s].
    v : float
        Forward speed of the base frame's origin [m/s].
    omega : float
        Yaw rate [rad/s], counter-clockwise positive.
    vy : float
        Leftward speed [m/s].
    pose : tuple of float or None
        Planar pose ``(x, y, yaw)`` [m, m, rad] of the base frame in the odometry frame
        ``frame_id``, when the message has one.
    frame_id : str
        The odometry (world-fixed) frame, e.g. ``odom``; ``""`` for a TwistStamped.
    """

    t: float
    v: float
    omega: float
    vy: float = 0.0
    pose: tuple[float, float, float] | None = None
    frame_id: str = ""

    def ego(self) -> EgoMotion:
        """As the tracker's :class:`fusionmot.EgoMotion`."""
        return EgoMotion(v=self.v, omega=self.omega, vy=self.vy)


def _vec(v: Any) -> np.ndarray:
    return np.array([float(v.x), float(v.y), float(v.z)])


def _twist_in_base(lin: np.ndarray, ang: np.ndarray, frame: str, base_frame: str,
                   tf: TfBuffer | None, t: float, where: str) -> tuple[np.ndarray, np.ndarray]:
    """Move a twist given in ``frame`` (a frame rigidly fixed to the vehicle) to the base frame.

    ``omega_base = R omega``, and the velocity of the base origin is that of the frame's origin
    plus ``omega x (0 - p)``, with ``(R, p)`` the pose of ``frame`` in the base frame.
    """
    if frame == base_frame:
        return lin, ang
    if tf is None:
        raise ValueError(f"{where} is in frame {frame!r}, not {base_frame!r}, and no TF is "
                         "given to move it")
    T = tf.lookup(base_frame, frame, t)
    R, p = T[:3, :3], T[:3, 3]
    ang_b = R @ ang
    return R @ lin + np.cross(ang_b, -p), ang_b


def _finite_sample(where: str, **values: float) -> None:
    for name, value in values.items():
        if not math.isfinite(value):
            raise ValueError(f"{where}: {name} must be finite, got {value!r}")


def decode_odometry(msg: Any, *, base_frame: str = "base_link", tf: TfBuffer | None = None,
                    topic: str = "", t: float | None = None) -> OdometrySample:
    """Decode a ``nav_msgs/Odometry`` into the base frame's speeds and planar pose.

    The twist is in ``child_frame_id`` (REP 105) and the pose is that of ``child_frame_id`` in
    ``header.frame_id``. When the child frame is not ``base_frame`` (e.g. an IMU or GNSS
    antenna frame) both are moved to the base frame through the (static) TF between the two
    frames, as a rigid body; an empty ``child_frame_id`` is taken as the base frame. A pose
    with a zero quaternion (twist-only odometry) gives ``pose=None``.

    Parameters
    ----------
    t : float, optional
        Stamp to use [s]; by default ``header.stamp``.
    """
    where = f"Odometry on topic {topic!r}" if topic else "Odometry"
    stamp = stamp_seconds(msg.header.stamp) if t is None else float(t)
    child = normalize_frame(msg.child_frame_id) or base_frame
    tw = msg.twist.twist
    q = msg.pose.pose.orientation
    qx, qy, qz, qw = float(q.x), float(q.y), float(q.z), float(q.w)
    has_pose = qx * qx + qy * qy + qz * qz + qw * qw > 1e-12
    if child == base_frame:  # the common case, in plain floats (odometry comes at 50-100 Hz)
        v, vy, omega = float(tw.linear.x), float(tw.linear.y), float(tw.angular.z)
        pose = None
        if has_pose:
            p = msg.pose.pose.position
            # heading of the rotated x axis, atan2(R10, R00), for a quaternion of any norm
            yaw = math.atan2(2.0 * (qw * qz + qx * qy), qw * qw + qx * qx - qy * qy - qz * qz)
            pose = (float(p.x), float(p.y), yaw)
            _finite_sample(where, x=pose[0], y=pose[1], yaw=yaw)
    else:
        lin, ang = _twist_in_base(_vec(tw.linear), _vec(tw.angular), child, base_frame, tf,
                                  stamp, where)
        v, vy, omega = float(lin[0]), float(lin[1]), float(ang[2])
        pose = None
        if has_pose:
            assert tf is not None  # _twist_in_base refused a foreign child frame without TF
            T_odom_base = (transform_from_msg(msg.pose.pose, f"{where} pose")
                           @ tf.lookup(child, base_frame, stamp))
            pose = (float(T_odom_base[0, 3]), float(T_odom_base[1, 3]),
                    yaw_from_matrix(T_odom_base))
    _finite_sample(where, v=v, omega=omega, vy=vy)
    return OdometrySample(t=stamp, v=v, omega=omega, vy=vy, pose=pose,
                          frame_id=normalize_frame(msg.header.frame_id))


def decode_twist(msg: Any, *, base_frame: str = "base_link", tf: TfBuffer | None = None,
                 topic: str = "", t: float | None = None) -> OdometrySample:
    """Decode a ``geometry_msgs/TwistStamped`` (twist in ``header.frame_id``; empty means the
    base frame) into the base frame's speeds, as :func:`decode_odometry` does."""
    where = f"TwistStamped on topic {topic!r}" if topic else "TwistStamped"
    stamp = stamp_seconds(msg.header.stamp) if t is None else float(t)
    frame = normalize_frame(msg.header.frame_id) or base_frame
    lin, ang = _twist_in_base(_vec(msg.twist.linear), _vec(msg.twist.angular), frame,
                              base_frame, tf, stamp, where)
    out = OdometrySample(t=stamp, v=float(lin[0]), omega=float(ang[2]), vy=float(lin[1]))
    _finite_sample(where, v=out.v, omega=out.omega, vy=out.vy)
    return out


# -------------------------------------------------------------------------------- detections


def map_class(class_id: str, class_map: Mapping[str, str], ignore: Sequence[str]) -> str | None:
    """The fusionmot class of a detector class id (case-insensitive), ``""`` when it is in
    ``ignore``, ``None`` when it is unknown."""
    key = str(class_id).strip().lower()
    if key in class_map:
        return class_map[key]
    if key in ignore:
        return ""
    return None


def _hypotheses(det: Any) -> list[tuple[str, float, Any]]:
    """``(class_id, score, pose_with_covariance)`` of a Detection3D's results.

    ROS 2 ``vision_msgs`` (>= 3) nests them as ``results[i].hypothesis.class_id / score``;
    ROS 1 ``vision_msgs`` has ``results[i].id`` (int64) and ``results[i].score``.
    """
    out = []
    for r in det.results:
        hyp = getattr(r, "hypothesis", None)
        if hyp is not None:
            out.append((str(hyp.class_id), float(hyp.score), getattr(r, "pose", None)))
        else:
            out.append((str(r.id), float(r.score), getattr(r, "pose", None)))
    return out


def _box_axes(R: np.ndarray, size: Sequence[float]) -> tuple[float, tuple[float, float, float]]:
    """Yaw and ``(l, w, h)`` of a box of (full) ``size`` along its own axes, turned by ``R``
    into the base frame.

    The box axis closest to the base z axis is its height; of the other two the first in
    x, y, z order is its length, whose heading in the ground plane is the yaw.
    """
    k = int(np.argmax(np.abs(R[2, :])))
    i, j = (a for a in range(3) if a != k)
    yaw = math.atan2(R[1, i], R[0, i])
    return yaw, (float(size[i]), float(size[j]), float(size[k]))


def decode_detections(
    msg: Any,
    *,
    tf: TfBuffer | None,
    base_frame: str = "base_link",
    class_map: Mapping[str, str],
    ignore_classes: Sequence[str] = (),
    unknown_class: str = "error",
    topic: str = "",
    t: float | None = None,
    use_covariance: bool = True,
) -> tuple[list[CameraMeasurement], Counter[str]]:
    """Decode a ``vision_msgs/Detection3DArray`` into camera measurements in the base frame.

    Each detection's best hypothesis (highest score) gives ``cls`` and ``score``; the others,
    mapped, give ``other_scores`` (the best score per fusionmot class, the winning class
    excluded; ignored or unknown classes left out). ``bbox.center`` (in the detection's
    ``header.frame_id``, else the array's) is moved into ``base_frame`` through TF: its
    position gives ``x, y, z`` and its orientation the yaw and the order of ``bbox.size`` into
    ``dims = (l, w, h)`` (see :func:`_box_axes`; a zero size gives ``dims=None``). A non-zero
    6x6 covariance of the best hypothesis' pose, rotated into the base frame, gives the
    ``(x, y, psi)`` covariance when ``use_covariance``.

    Parameters
    ----------
    class_map : mapping of str to str
        Lower-case detector class ids -> fusionmot classes.
    ignore_classes : sequence of str
        Lower-case class ids dropped without error.
    unknown_class : {"error", "drop"}
        What a best hypothesis of another class does.

    Returns
    -------
    detections : list of CameraMeasurement
    dropped : Counter
        Dropped detections per reason: ``"ignored:<class>"``, ``"unknown:<class>"``,
        ``"no_hypothesis"``.

    Raises
    ------
    ValueError
        For an unknown class when ``unknown_class == "error"`` (naming topic and class), TF
        missing for the detection frame, or a value the measurement refuses (a score outside
        [0, 1], a non-finite position).
    """
    where = f"Detection3DArray on topic {topic!r}" if topic else "Detection3DArray"
    stamp = stamp_seconds(msg.header.stamp) if t is None else float(t)
    array_frame = normalize_frame(msg.header.frame_id)
    dropped: Counter[str] = Counter()
    out: list[CameraMeasurement] = []
    transforms: dict[str, np.ndarray] = {}
    for n, det in enumerate(msg.detections):
        hyps = _hypotheses(det)
        if not hyps:
            dropped["no_hypothesis"] += 1
            continue
        mapped = [(cid, s, pose, map_class(cid, class_map, ignore_classes))
                  for cid, s, pose in hyps]
        best = max(range(len(mapped)), key=lambda i: mapped[i][1])
        cid, score, pose_cov, cls = mapped[best]
        if cls is None:
            if unknown_class == "error":
                known = sorted(class_map)
                raise ValueError(
                    f"{where}: detection {n} has class {cid!r}, which is neither in "
                    f"recording.class_map (keys {known}) nor in recording.ignore_classes; add "
                    "it to one of them, or set recording.unknown_class: drop"
                )
            dropped[f"unknown:{cid}"] += 1
            continue
        if cls == "":
            dropped[f"ignored:{cid}"] += 1
            continue
        others: dict[str, float] = {}
        for i, (_, s, _, c) in enumerate(mapped):
            if i != best and c and c != cls:
                others[c] = max(others.get(c, 0.0), s)
        frame = normalize_frame(getattr(getattr(det, "header", None), "frame_id", "")) \
            or array_frame or base_frame
        if frame not in transforms:
            if frame == base_frame:
                transforms[frame] = np.eye(4)
            elif tf is None:
                raise ValueError(f"{where} is in frame {frame!r}, not {base_frame!r}, and no TF "
                                 "is given to move it")
            else:
                transforms[frame] = tf.lookup(base_frame, frame, stamp)
        R_T, t_T = transforms[frame][:3, :3], transforms[frame][:3, 3]
        center = det.bbox.center
        pos, q = center.position, center.orientation
        R_box = quat_to_matrix((q.x, q.y, q.z, q.w), f"{where} detection {n} bbox.center")
        xyz = R_T @ np.array([float(pos.x), float(pos.y), float(pos.z)]) + t_T
        size = det.bbox.size
        yaw, lwh = _box_axes(R_T @ R_box, (float(size.x), float(size.y), float(size.z)))
        cov = None
        if use_covariance and pose_cov is not None:
            c6 = np.array(pose_cov.covariance, dtype=float).reshape(6, 6)
            if np.any(c6):
                B = np.zeros((6, 6))
                B[:3, :3] = B[3:, 3:] = R_T
                c6 = B @ c6 @ B.T
                cov = c6[np.ix_([0, 1, 5], [0, 1, 5])]
                cov = 0.5 * (cov + cov.T)
        try:
            out.append(CameraMeasurement(
                x=float(xyz[0]), y=float(xyz[1]), psi=yaw, cls=cls,
                score=score, dims=lwh if all(d > 0 for d in lwh) else None,
                z=float(xyz[2]), covariance=cov,
                other_scores=tuple(sorted(others.items())),
            ))
        except ValueError as exc:
            raise ValueError(f"{where}: detection {n} (class {cid!r}): {exc}") from exc
    return out, dropped
