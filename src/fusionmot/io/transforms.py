"""Quaternions, ROS transforms and a TF buffer (``/tf_static`` + ``/tf``).

ROS quaternions are ``(x, y, z, w)``. A ``geometry_msgs/TransformStamped`` with
``header.frame_id = parent`` and ``child_frame_id = child`` is the pose of the child frame in
the parent frame, i.e. ``T_parent_child`` in the ``T_<to>_<from>`` naming of
:mod:`fusionmot.geometry` (``p_parent = T_parent_child @ p_child``).

Frame ids are compared without a leading ``/`` (ROS 1's ``/base_link`` is ``base_link``), as
tf2 does.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..geometry import invert_transform, make_transform

__all__ = [
    "normalize_frame",
    "stamp_seconds",
    "quat_to_matrix",
    "matrix_to_quat",
    "yaw_from_matrix",
    "slerp",
    "transform_from_msg",
    "TfBuffer",
]


def normalize_frame(frame_id: str) -> str:
    """A frame id without leading slashes and spaces (``"/velodyne"`` -> ``"velodyne"``)."""
    return str(frame_id).strip().lstrip("/")


def stamp_seconds(stamp: Any) -> float:
    """A ``builtin_interfaces/Time`` (``sec``, ``nanosec``) as float seconds."""
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def quat_to_matrix(q: Any, where: str = "quaternion") -> np.ndarray:
    """Rotation matrix (3, 3) of a quaternion ``(x, y, z, w)`` (normalised first).

    Raises
    ------
    ValueError
        If the quaternion is not finite or its norm is below 1e-6 (an unset ``(0, 0, 0, 0)``).
    """
    x, y, z, w = (float(v) for v in q)
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if not math.isfinite(norm) or norm < 1e-6:
        raise ValueError(f"{where} must be a finite, non-zero quaternion (x, y, z, w), got "
                         f"{(x, y, z, w)!r}")
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def matrix_to_quat(R: np.ndarray) -> tuple[float, float, float, float]:
    """Quaternion ``(x, y, z, w)`` with ``w >= 0`` of a rotation matrix (3, 3)."""
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_matrix(np.asarray(R, dtype=float)[:3, :3]).as_quat()
    if w < 0:
        x, y, z, w = -x, -y, -z, -w
    return float(x), float(y), float(z), float(w)


def yaw_from_matrix(R: np.ndarray) -> float:
    """Heading [rad] of the rotated x axis in the x-y plane: ``atan2(R[1, 0], R[0, 0])``."""
    return math.atan2(float(R[1, 0]), float(R[0, 0]))


def slerp(q0: np.ndarray, q1: np.ndarray, alpha: float) -> np.ndarray:
    """Spherical linear interpolation of unit quaternions ``(x, y, z, w)``, ``alpha`` in [0, 1]."""
    q0 = np.asarray(q0, dtype=float)
    q1 = np.asarray(q1, dtype=float)
    dot = float(q0 @ q1)
    if dot < 0.0:  # the shorter arc
        q1, dot = -q1, -dot
    if dot > 0.9995:
        q = q0 + alpha * (q1 - q0)
        return q / np.linalg.norm(q)
    theta = math.acos(min(dot, 1.0))
    s = math.sin(theta)
    return (math.sin((1 - alpha) * theta) * q0 + math.sin(alpha * theta) * q1) / s


def _vec(v: Any) -> np.ndarray:
    return np.array([float(v.x), float(v.y), float(v.z)])


def _quat(q: Any) -> np.ndarray:
    return np.array([float(q.x), float(q.y), float(q.z), float(q.w)])


def transform_from_msg(transform: Any, where: str = "transform") -> np.ndarray:
    """4x4 ``T`` of a ``geometry_msgs/Transform`` (``translation``, ``rotation``) or ``Pose``
    (``position``, ``orientation``)."""
    if hasattr(transform, "translation"):
        t, q = transform.translation, transform.rotation
    else:
        t, q = transform.position, transform.orientation
    trans = _vec(t)
    if not np.isfinite(trans).all():
        raise ValueError(f"{where} translation must be finite, got {trans.tolist()}")
    return make_transform(quat_to_matrix(_quat(q), f"{where} rotation"), trans)


@dataclass
class _Edge:
    """The transform of ``child`` in ``parent``: static, or samples over time."""

    parent: str
    static: bool
    stamps: list[float] = field(default_factory=list)
    translations: list[np.ndarray] = field(default_factory=list)
    quats: list[np.ndarray] = field(default_factory=list)
    sorted: bool = True

    def add(self, t: float, translation: np.ndarray, q: np.ndarray) -> None:
        if self.static:  # a re-published static transform replaces the old one
            self.stamps, self.translations, self.quats = [t], [translation], [q]
            return
        if self.stamps and t < self.stamps[-1]:
            self.sorted = False
        self.stamps.append(t)
        self.translations.append(translation)
        self.quats.append(q)

    def _sort(self) -> None:
        order = sorted(range(len(self.stamps)), key=self.stamps.__getitem__)
        self.stamps = [self.stamps[i] for i in order]
        self.translations = [self.translations[i] for i in order]
        self.quats = [self.quats[i] for i in order]
        self.sorted = True

    def at(self, t: float | None, child: str, tolerance: float) -> np.ndarray:
        if self.static or t is None:
            if not self.sorted:
                self._sort()
            return make_transform(quat_to_matrix(self.quats[-1]), self.translations[-1])
        if not self.sorted:
            self._sort()
        first, last = self.stamps[0], self.stamps[-1]
        if t < first - tolerance or t > last + tolerance:
            raise ValueError(
                f"TF from {self.parent!r} to {child!r} is not known at t = {t:.6f} s: /tf has "
                f"it from {first:.6f} to {last:.6f} s ({len(self.stamps)} samples) and "
                f"max_extrapolation is {tolerance} s"
            )
        i = bisect.bisect_left(self.stamps, t)
        if i <= 0:
            return make_transform(quat_to_matrix(self.quats[0]), self.translations[0])
        if i >= len(self.stamps):
            return make_transform(quat_to_matrix(self.quats[-1]), self.translations[-1])
        t0, t1 = self.stamps[i - 1], self.stamps[i]
        alpha = 0.0 if t1 <= t0 else (t - t0) / (t1 - t0)
        trans = (1 - alpha) * self.translations[i - 1] + alpha * self.translations[i]
        q = slerp(self.quats[i - 1], self.quats[i], alpha)
        return make_transform(quat_to_matrix(q), trans)


class TfBuffer:
    """Transforms between frames from ``/tf_static`` and ``/tf``, chained through parents.

    Static transforms hold at all times. A time-varying (``/tf``) transform is interpolated at
    the query time, linearly in translation and by slerp in rotation, between the samples
    before and after it; outside the span of its samples it holds the first or last sample
    for at most ``max_extrapolation`` seconds, and past that a query is an error (so that a
    sensor frame is never placed with a stale transform silently).

    Parameters
    ----------
    max_extrapolation : float, optional
        Seconds a time-varying transform may be held before its first or after its last
        sample [s].
    """

    def __init__(self, max_extrapolation: float = 0.1) -> None:
        if not (math.isfinite(max_extrapolation) and max_extrapolation >= 0):
            raise ValueError(f"max_extrapolation must be >= 0 s, got {max_extrapolation!r}")
        self.max_extrapolation = float(max_extrapolation)
        self._edges: dict[str, _Edge] = {}
        self._static_cache: dict[tuple[str, str], np.ndarray] = {}

    @property
    def frames(self) -> set[str]:
        """Every frame named by a transform (parents and children)."""
        return set(self._edges) | {e.parent for e in self._edges.values()}

    def set_transform(self, parent: str, child: str, T_parent_child: np.ndarray,
                      t: float = 0.0, static: bool = False) -> None:
        """Add the pose ``T_parent_child`` (4, 4) of ``child`` in ``parent`` at time ``t`` [s].

        Raises
        ------
        ValueError
            If ``child`` already has another parent (TF is a tree), or is published both as
            static and as time-varying, or ``parent == child``.
        """
        T = np.asarray(T_parent_child, dtype=float)
        if T.shape != (4, 4) or not np.isfinite(T).all():
            raise ValueError(f"T_parent_child from {parent!r} to {child!r} must be a finite "
                             f"(4, 4) array, got shape {T.shape}")
        self._add(parent, child, t, T[:3, 3].copy(), np.array(matrix_to_quat(T)), static)

    def _add(self, parent: str, child: str, t: float, translation: np.ndarray, q: np.ndarray,
             static: bool) -> None:
        parent, child = normalize_frame(parent), normalize_frame(child)
        self._static_cache.clear()
        if not parent or not child or parent == child:
            raise ValueError(f"a transform needs two different, non-empty frames, got parent "
                             f"{parent!r} and child {child!r}")
        edge = self._edges.get(child)
        if edge is None:
            edge = self._edges[child] = _Edge(parent=parent, static=static)
        elif edge.parent != parent:
            raise ValueError(f"frame {child!r} has two parents in TF, {edge.parent!r} and "
                             f"{parent!r}: TF must be a tree")
        elif edge.static != static:
            raise ValueError(f"the transform from {parent!r} to {child!r} is published both on "
                             "/tf_static and on /tf")
        if not math.isfinite(t):
            raise ValueError(f"the stamp of the transform from {parent!r} to {child!r} must be "
                             f"finite, got {t!r}")
        edge.add(float(t), translation, q)

    def add_message(self, msg: Any, static: bool, where: str = "TFMessage") -> None:
        """Add every transform of a ``tf2_msgs/TFMessage``; each uses its own header stamp."""
        for i, tr in enumerate(msg.transforms):
            name = f"{where}.transforms[{i}] ({tr.header.frame_id!r} -> {tr.child_frame_id!r})"
            trans = _vec(tr.transform.translation)
            if not np.isfinite(trans).all():
                raise ValueError(f"{name} translation must be finite, got {trans.tolist()}")
            q = _quat(tr.transform.rotation)
            norm = float(np.linalg.norm(q))
            if not (math.isfinite(norm) and norm > 1e-6):
                raise ValueError(f"{name} rotation must be a finite, non-zero quaternion, got "
                                 f"{q.tolist()}")
            self._add(tr.header.frame_id, tr.child_frame_id, stamp_seconds(tr.header.stamp),
                      trans, q / norm, static)

    def _chain(self, frame: str) -> list[str]:
        chain = [frame]
        seen = {frame}
        while chain[-1] in self._edges:
            parent = self._edges[chain[-1]].parent
            if parent in seen:
                raise ValueError(f"TF has a loop through {parent!r}: {chain + [parent]}")
            chain.append(parent)
            seen.add(parent)
        return chain

    def _to_ancestor(self, chain: list[str], ancestor: str, t: float | None) -> np.ndarray:
        T = np.eye(4)
        for node in chain:
            if node == ancestor:
                return T
            T = self._edges[node].at(t, node, self.max_extrapolation) @ T
        return T

    def lookup(self, target: str, source: str, t: float | None = None) -> np.ndarray:
        """Transform ``T_target_source`` (4, 4) at time ``t`` [s] (``None``: the latest).

        Raises
        ------
        ValueError
            If no chain of transforms links the two frames (the message names both and the
            frames TF knows), or a time-varying link is not known at ``t``.
        """
        target, source = normalize_frame(target), normalize_frame(source)
        if target == source:
            return np.eye(4)
        cached = self._static_cache.get((target, source))
        if cached is not None:
            return cached.copy()
        known = self.frames
        for name in (source, target):
            if name not in known:
                raise ValueError(
                    f"no TF from {source!r} to {target!r}: frame {name!r} is in no /tf or "
                    f"/tf_static transform (TF knows {sorted(known) or 'no frames'})"
                )
        up_source, up_target = self._chain(source), self._chain(target)
        in_source = set(up_source)
        common = next((f for f in up_target if f in in_source), None)
        if common is None:
            raise ValueError(
                f"no TF from {source!r} to {target!r}: they are in different trees (rooted at "
                f"{up_source[-1]!r} and {up_target[-1]!r})"
            )
        T_common_source = self._to_ancestor(up_source, common, t)
        T_common_target = self._to_ancestor(up_target, common, t)
        T = invert_transform(T_common_target) @ T_common_source
        links = up_source[:up_source.index(common)] + up_target[:up_target.index(common)]
        if all(self._edges[f].static for f in links):  # a sensor's extrinsics: cache them
            self._static_cache[(target, source)] = T.copy()
        return T

    def can_transform(self, target: str, source: str, t: float | None = None) -> bool:
        """Whether :meth:`lookup` would succeed."""
        try:
            self.lookup(target, source, t)
        except ValueError:
            return False
        return True

    @classmethod
    def from_messages(cls, static: Iterable[Any] = (), dynamic: Iterable[Any] = (),
                      max_extrapolation: float = 0.1) -> TfBuffer:
        """Build a buffer from ``/tf_static`` and ``/tf`` TFMessages."""
        buf = cls(max_extrapolation)
        for msg in static:
            buf.add_message(msg, static=True)
        for msg in dynamic:
            buf.add_message(msg, static=False)
        return buf
