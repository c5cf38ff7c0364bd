"""The data that flows between the sensor modules and the tracker.

All quantities are in the ego body frame (x forward, y left, z up), SI units and
radians. Measurements are immutable and validated on construction, so a bad value
is caught where it is made, never deep inside the filter.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum
from typing import Any

import numpy as np

from ._validate import finite_array, finite_float, positive_float, prob_float

__all__ = [
    "EgoMotion",
    "LidarMeasurement",
    "CameraMeasurement",
    "TrackStatus",
    "Track",
]


@dataclass(frozen=True)
class EgoMotion:
    """Speeds of the ego vehicle over ground, expressed in its own body frame.

    As input of :meth:`fusionmot.Tracker.step` they describe the motion over the interval since
    the previous frame: the displacement in the previous body axes divided by ``T_s`` as
    ``(v, vy)`` and the heading change divided by ``T_s`` as ``omega`` (what
    :attr:`fusionmot.sim.scenario.Frame.ego` holds). An instantaneous sample at the frame
    time is an approximation that is biased while the ego accelerates or turns in or out.

    Attributes
    ----------
    v : float
        Forward speed ``v_x^ego`` [m/s].
    omega : float
        Yaw rate ``omega^ego`` [rad/s], counter-clockwise positive.
    vy : float, optional
        Leftward speed ``v_y^ego`` [m/s] (side slip); 0 by default.
    """

    v: float
    omega: float
    vy: float = 0.0

    def __post_init__(self) -> None:
        for name in ("v", "omega", "vy"):
            object.__setattr__(self, name, finite_float(f"EgoMotion.{name}", getattr(self, name)))


def _optional_cov(name: str, value: object, dim: int) -> np.ndarray | None:
    if value is None:
        return None
    cov = finite_array(name, value, (dim, dim))
    if not np.allclose(cov, cov.T, atol=1e-12):
        raise ValueError(f"{name} must be symmetric, got {cov!r}")
    if np.any(np.linalg.eigvalsh(cov) <= 0):
        raise ValueError(f"{name} must be positive definite, got {cov!r}")
    cov.setflags(write=False)
    return cov


#: What a :class:`LidarMeasurement` position refers to.
LIDAR_REFERENCES = ("surface", "centre")


@dataclass(frozen=True)
class LidarMeasurement:
    """A LiDAR cluster centroid ``z_lidar = (x, y)``.

    Attributes
    ----------
    x, y : float
        Centroid position in the ego frame [m].
    covariance : ndarray, shape (2, 2), optional
        Per-measurement noise covariance [m^2]; when ``None`` the tracker uses the
        configured LiDAR ``R``.
    n_points : int, optional
        Number of points in the cluster (informational).
    points_xy : ndarray, shape (K, 2), optional
        The cluster's points in the ground plane [m], ego frame (read-only copy). With them
        the tracker places a known box on the faces the points show
        (:func:`fusionmot.tracking.measurement.anchored_surface_offset`) instead of predicting
        the centroid's offset from the heading alone.
    reference : {"surface", "centre"}
        What ``(x, y)`` is. ``"surface"`` (the default): the centroid of the points a LiDAR
        sees, which lie on the object's sensor-facing faces; the tracker moves it to the box
        centre (the visible-surface correction). ``"centre"``: already a box centre, e.g.
        from a LiDAR 3D detector; used as it is. ``"center"`` is accepted as ``"centre"``.
    """

    x: float
    y: float
    covariance: np.ndarray | None = field(default=None, compare=False)
    n_points: int | None = None
    points_xy: np.ndarray | None = field(default=None, compare=False, repr=False)
    reference: str = "surface"

    def __post_init__(self) -> None:
        for name in ("x", "y"):
            object.__setattr__(
                self, name, finite_float(f"LidarMeasurement.{name}", getattr(self, name))
            )
        object.__setattr__(
            self, "covariance", _optional_cov("LidarMeasurement.covariance", self.covariance, 2)
        )
        n = self.n_points
        if n is not None:
            if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
                raise ValueError(f"LidarMeasurement.n_points must be an int >= 0, got {n!r}")
            object.__setattr__(self, "n_points", int(n))
        if self.points_xy is not None:
            object.__setattr__(
                self, "points_xy", check_points_xy("LidarMeasurement.points_xy", self.points_xy)
            )
        ref = "centre" if self.reference == "center" else self.reference
        if ref not in LIDAR_REFERENCES:
            raise ValueError(
                f"LidarMeasurement.reference must be one of {LIDAR_REFERENCES}, "
                f"got {self.reference!r}"
            )
        object.__setattr__(self, "reference", ref)

    @property
    def position(self) -> np.ndarray:
        """``(x, y)`` as a (2,) array [m]."""
        return np.array([self.x, self.y])


def check_points_xy(name: str, value: object) -> np.ndarray:
    """``value`` as a read-only finite (K, 2) float array with ``K >= 1``, else ``ValueError``.

    The message names the first bad row rather than printing hundreds of points.
    """
    try:
        pts = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(
            f"{name} must be a numeric (K, 2) array, got {type(value).__name__}"
        ) from exc
    if pts.ndim != 2 or pts.shape[1] != 2 or pts.shape[0] == 0:
        raise ValueError(f"{name} must have shape (K, 2) with K >= 1, got {pts.shape}")
    bad = ~np.isfinite(pts).all(axis=1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(f"{name}[{i}] must be finite, got {tuple(pts[i])!r}")
    pts.setflags(write=False)
    return pts


def _other_scores(value: Any, cls: str) -> tuple[tuple[str, float], ...]:
    """Validate ``CameraMeasurement.other_scores`` as a tuple of ``(class, score)`` pairs."""
    name = "CameraMeasurement.other_scores"
    try:
        pairs = [(c, s) for c, s in value]
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be (class, score) pairs, got {value!r}") from exc
    out: list[tuple[str, float]] = []
    for i, (c, s) in enumerate(pairs):
        if not isinstance(c, str) or not c or c == cls or c in (o for o, _ in out):
            raise ValueError(
                f"{name}[{i}] class must be a non-empty str other than cls {cls!r} and not "
                f"repeated, got {c!r}"
            )
        out.append((c, prob_float(f"{name}[{i}] score", s)))
    return tuple(out)


@dataclass(frozen=True)
class CameraMeasurement:
    """A monocular 3D detection ``z_cam = (x, y, psi, class)``.

    Attributes
    ----------
    x, y : float
        Object centre in the ego frame [m].
    psi : float
        Object yaw, counter-clockwise from ego x [rad]. Any finite value is accepted;
        the tracker wraps it.
    cls : str
        Lower-case class name, one of the tracker config's classes (``"car"``, ...).
    score : float
        Detection confidence in [0, 1].
    dims : tuple of float, optional
        Box ``(l, w, h)`` [m].
    z : float, optional
        Height of the box centre in the ego frame [m].
    covariance : ndarray, shape (3, 3), optional
        Per-detection noise covariance of ``(x, y, psi)`` (e.g. from a detector with depth
        uncertainty); ``None`` means the tracker's configured camera ``R``.
    box2d : tuple of float, optional
        Image box ``(x1, y1, x2, y2)`` [px], kept for 2D outputs such as KITTI results.
    other_scores : tuple of (str, float)
        Scores of other classes the detector found at the same place, e.g.
        ``(("cyclist", 0.43),)`` for a pedestrian detection whose image position also peaked
        in the cyclist heatmap (:class:`fusionmot.camera.MonoDetector` keeps both detections,
        and each names the other here). The tracker counts them in a track's class vote. Each
        class at most once, none equal to ``cls``, scores in [0, 1].
    """

    x: float
    y: float
    psi: float
    cls: str
    score: float = 1.0
    dims: tuple[float, float, float] | None = None
    z: float | None = None
    covariance: np.ndarray | None = field(default=None, compare=False)
    box2d: tuple[float, float, float, float] | None = None
    other_scores: tuple[tuple[str, float], ...] = ()

    def __post_init__(self) -> None:
        for name in ("x", "y", "psi"):
            object.__setattr__(
                self, name, finite_float(f"CameraMeasurement.{name}", getattr(self, name))
            )
        if not isinstance(self.cls, str) or not self.cls:
            raise ValueError(f"CameraMeasurement.cls must be a non-empty str, got {self.cls!r}")
        object.__setattr__(self, "score", prob_float("CameraMeasurement.score", self.score))
        if self.dims is not None:
            dims = finite_array("CameraMeasurement.dims", self.dims, (3,))
            for value in dims:
                positive_float("CameraMeasurement.dims", value)
            object.__setattr__(self, "dims", tuple(float(d) for d in dims))
        if self.z is not None:
            object.__setattr__(self, "z", finite_float("CameraMeasurement.z", self.z))
        if self.box2d is not None:
            box = finite_array("CameraMeasurement.box2d", self.box2d, (4,))
            if box[2] < box[0] or box[3] < box[1]:
                raise ValueError(
                    "CameraMeasurement.box2d must be (x1, y1, x2, y2) with x1 <= x2 and "
                    f"y1 <= y2 [px], got {tuple(box.tolist())!r}"
                )
            object.__setattr__(self, "box2d", tuple(float(b) for b in box))
        object.__setattr__(
            self, "covariance", _optional_cov("CameraMeasurement.covariance", self.covariance, 3)
        )
        object.__setattr__(self, "other_scores", _other_scores(self.other_scores, self.cls))

    @property
    def position(self) -> np.ndarray:
        """``(x, y)`` as a (2,) array [m]."""
        return np.array([self.x, self.y])


class TrackStatus(str, Enum):
    """Life-cycle state of a track (section II-E of the paper)."""

    TENTATIVE = "tentative"
    CONFIRMED = "confirmed"
    DELETED = "deleted"


@dataclass(frozen=True, eq=False)
class Track:
    """A snapshot of one tracked object, as :class:`fusionmot.Tracker` returns it.

    The tracker keeps its own state; what it hands out is a frozen copy with read-only
    arrays, so nothing a caller does to it can reach the filter. The next step returns new
    snapshots.

    Attributes
    ----------
    id : int
        Unique, never reused within one tracker.
    cls : str
        Class name (from the camera detections).
    status : TrackStatus
        Tentative, confirmed or deleted.
    state : ndarray, shape (5,)
        ``(x, y, psi, v, omega)``: relative position [m] and heading [rad] in the ego frame,
        absolute speed [m/s] and yaw rate [rad/s] (read-only).
    covariance : ndarray, shape (5, 5)
        State covariance, in the units of ``state`` squared (read-only).
    age : int
        Frames since birth (0 on the birth frame).
    hits : int
        Frames with at least one associated measurement, birth included.
    history : list of bool
        Hit (True) or miss (False) per frame since birth, most recent last. The tracker keeps
        only the last :attr:`fusionmot.Tracker.history_length` frames (the longest M/N window
        of its classes), so memory does not grow with the track's life; ``age`` and ``hits``
        cover the whole life.
    dims : tuple of float, optional
        Smoothed ``(l, w, h)`` [m] from camera detections.
    z : float, optional
        Smoothed centre height [m].
    score : float
        Smoothed detection score in [0, 1].
    box2d : tuple of float, optional
        Image box of the last associated camera detection, if any.
    last_update : str
        Which measurement updated the track this frame: ``"lidar"``, ``"camera"``,
        ``"fused"``, ``"birth"`` or ``"none"``; ``"seen"`` after
        :meth:`fusionmot.Tracker.mark_seen` (a hit without a state update).
    camera_index : int, optional
        Index, in this frame's ``camera`` list, of the detection that updated (or started)
        the track this frame; ``None`` when no camera detection did.
    lidar_index : int, optional
        Index, in this frame's ``lidar`` list, of the cluster that updated (or started) the
        track this frame; ``None`` when no cluster did.
    class_votes : dict of str to float
        Sum of the scores of the camera detections associated so far, per class; ``cls`` is
        the class with the largest sum.
    flip_streak : int
        Consecutive camera headings that needed a front/back (pi) correction (the tracker
        flips the track itself after ``heading_flip_votes`` of them, or sooner while few
        headings support the track's own; see ``heading_agree``). Only headings whose std is
        at most the class's ``heading_vote_max_std`` count; vaguer ones leave it unchanged.
    heading_agree : int
        Camera headings (of such precision) that agreed with the track's heading (no pi
        correction), the birth detection's included if it was precise enough; reset to the run
        of flipped headings when the track is turned.
    """

    id: int
    cls: str
    state: np.ndarray
    covariance: np.ndarray
    status: TrackStatus = TrackStatus.TENTATIVE
    age: int = 0
    hits: int = 1
    history: list[bool] = field(default_factory=lambda: [True])
    dims: tuple[float, float, float] | None = None
    z: float | None = None
    score: float = 1.0
    box2d: tuple[float, float, float, float] | None = None
    last_update: str = "birth"
    camera_index: int | None = None
    lidar_index: int | None = None
    class_votes: dict[str, float] = field(default_factory=dict)
    flip_streak: int = 0
    heading_agree: int = 0

    @property
    def position(self) -> np.ndarray:
        """``(x, y)`` [m]."""
        return self.state[:2].copy()

    @property
    def is_confirmed(self) -> bool:
        """True once the track passed the M_c-of-N_c confirmation test."""
        return self.status is TrackStatus.CONFIRMED
