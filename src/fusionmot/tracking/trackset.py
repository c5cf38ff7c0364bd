"""The tracker's own state of all its tracks, one array per attribute (row ``j`` = track ``j``).

A :class:`TrackSet` is immutable: every tracking step builds a new one from the previous, so
a function's inputs are never changed behind its back, and a :class:`~fusionmot.types.Track`
handed to a caller (:meth:`TrackSet.snapshot`) is a frozen copy that cannot reach the filter.
Tracks are kept in birth order (increasing ids).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..types import Track, TrackStatus
from .motion import STATE_DIM

__all__ = ["TrackSet", "TENTATIVE", "CONFIRMED", "DELETED", "UPDATE_KINDS", "STATUSES"]

#: Status codes of :attr:`TrackSet.status`.
TENTATIVE, CONFIRMED, DELETED = 0, 1, 2
STATUSES = (TrackStatus.TENTATIVE, TrackStatus.CONFIRMED, TrackStatus.DELETED)
#: Codes of :attr:`TrackSet.last_update` (index into this tuple).
UPDATE_KINDS = ("none", "lidar", "camera", "fused", "birth", "seen")


#: The columns :meth:`TrackSet.snapshots` turns into Python values.
_SNAPSHOT_COLUMNS = (
    "ids", "cls", "status", "age", "hits", "dims", "z", "score", "box2d", "votes",
    "flip_streak", "heading_agree", "last_update", "lidar_index", "camera_index",
)


@dataclass(frozen=True)
class TrackSet:
    """N tracks as arrays; every attribute has N rows.

    Attributes
    ----------
    ids : ndarray of int, shape (N,)
    cls : ndarray of int, shape (N,)
        Class indices (:class:`~fusionmot.tracking.classtable.ClassTable` order).
    X : ndarray, shape (N, 5)
        States ``(x, y, psi, v, omega)``.
    P : ndarray, shape (N, 5, 5)
        State covariances.
    status : ndarray of int, shape (N,)
        :data:`TENTATIVE`, :data:`CONFIRMED` or :data:`DELETED`.
    age, hits : ndarray of int, shape (N,)
        Frames since birth; frames with a hit (birth included).
    history : ndarray of bool, shape (N, H)
        The last ``H`` hits/misses, most recent in the last column; only the last
        ``min(age + 1, H)`` columns of a row are valid.
    dims : ndarray, shape (N, 3)
        Smoothed ``(l, w, h)`` [m] from detections; NaN rows where none was given yet.
    z : ndarray, shape (N,)
        Smoothed centre height [m]; NaN where none was given.
    score : ndarray, shape (N,)
        Smoothed detection score.
    box2d : ndarray, shape (N, 4)
        Last detection's image box; NaN rows where none.
    votes : ndarray, shape (N, K)
        Class votes: sum of the scores of the detections that voted for each class.
    flip_streak, heading_agree : ndarray of int, shape (N,)
        Heading-vote counters (:mod:`.heading`).
    heading_unknown : ndarray of bool, shape (N,)
        Born without a usable heading and not yet moved enough to show one: filtered with a
        Cartesian velocity (:mod:`.initiation`) instead of ``(psi, v)``.
    velocity, velocity_cov, velocity_cross : ndarray, shapes (N, 2), (N, 2, 2), (N, 2, 2)
        That Cartesian velocity [m/s] (ego frame, over ground), its covariance and its
        cross-covariance with the position; meaningful where ``heading_unknown``.
    last_update : ndarray of int, shape (N,)
        Index into :data:`UPDATE_KINDS`.
    lidar_index, camera_index : ndarray of int, shape (N,)
        This frame's measurement that updated or started the track, -1 for none.
    cycle_hit : ndarray of bool, shape (N,)
        Whether the track had a hit in the management cycle still open (a
        :class:`~fusionmot.tracking.Tracker` closes one every step; a
        :class:`~fusionmot.tracking.stream.StreamTracker` every ``cycle`` seconds).
    fresh : ndarray of bool, shape (N,)
        Born in the open cycle: its birth already counts as that cycle's hit.
    """

    ids: np.ndarray
    cls: np.ndarray
    X: np.ndarray
    P: np.ndarray
    status: np.ndarray
    age: np.ndarray
    hits: np.ndarray
    history: np.ndarray
    dims: np.ndarray
    z: np.ndarray
    score: np.ndarray
    box2d: np.ndarray
    votes: np.ndarray
    flip_streak: np.ndarray
    heading_agree: np.ndarray
    heading_unknown: np.ndarray
    velocity: np.ndarray
    velocity_cov: np.ndarray
    velocity_cross: np.ndarray
    last_update: np.ndarray
    lidar_index: np.ndarray
    camera_index: np.ndarray
    cycle_hit: np.ndarray
    fresh: np.ndarray

    @classmethod
    def empty(cls, history_length: int, n_classes: int) -> TrackSet:
        """No tracks, with room for ``history_length`` frames and ``n_classes`` votes."""
        i = np.zeros(0, dtype=int)
        return cls(
            ids=i, cls=i, X=np.zeros((0, STATE_DIM)), P=np.zeros((0, STATE_DIM, STATE_DIM)),
            status=i, age=i, hits=i, history=np.zeros((0, history_length), dtype=bool),
            dims=np.zeros((0, 3)), z=np.zeros(0), score=np.zeros(0), box2d=np.zeros((0, 4)),
            votes=np.zeros((0, n_classes)), flip_streak=i, heading_agree=i,
            heading_unknown=np.zeros(0, dtype=bool), velocity=np.zeros((0, 2)),
            velocity_cov=np.zeros((0, 2, 2)), velocity_cross=np.zeros((0, 2, 2)),
            last_update=i,
            lidar_index=i, camera_index=i, cycle_hit=np.zeros(0, dtype=bool),
            fresh=np.zeros(0, dtype=bool),
        )

    def __len__(self) -> int:
        return self.ids.shape[0]

    def replace(self, **columns: np.ndarray) -> TrackSet:
        """A copy with some columns replaced (no validation: the tracker's own arrays)."""
        out = object.__new__(TrackSet)
        out.__dict__.update(self.__dict__)
        out.__dict__.update(columns)
        return out

    def select(self, rows: np.ndarray) -> TrackSet:
        """The tracks at ``rows`` (a bool mask or indices), in that order."""
        out = object.__new__(TrackSet)
        out.__dict__.update({k: v[rows] for k, v in self.__dict__.items()})
        return out

    def concat(self, other: TrackSet) -> TrackSet:
        """These tracks followed by ``other``'s."""
        if len(other) == 0:
            return self
        if len(self) == 0:
            return other
        out = object.__new__(TrackSet)
        theirs = other.__dict__
        out.__dict__.update(
            {k: np.concatenate([v, theirs[k]]) for k, v in self.__dict__.items()}
        )
        return out

    def freeze(self) -> TrackSet:
        """Make the state and covariance read-only (the snapshots share their rows) and return
        self; every other column is copied into a snapshot."""
        self.X.flags.writeable = False
        self.P.flags.writeable = False
        return self

    def snapshot(self, j: int, names: tuple[str, ...]) -> Track:
        """Track ``j`` as a frozen :class:`~fusionmot.types.Track` (``names``: class names)."""
        return self.snapshots([j], names)[0]

    def snapshots(self, rows: list[int], names: tuple[str, ...]) -> list[Track]:
        """Tracks ``rows`` as frozen :class:`~fusionmot.types.Track` objects.

        Built without ``Track.__init__``: the values are the tracker's own, already checked,
        and the frozen dataclass's per-field ``setattr`` was a tenth of a KITTI step; the
        columns are turned into Python values once for all rows.
        """
        if not rows:
            return []
        h = self.history.shape[1]
        columns = self.__dict__
        if len(rows) != len(self):  # only the columns a snapshot reads
            idx = np.asarray(rows, dtype=int)
            cols = {k: columns[k][idx].tolist() for k in _SNAPSHOT_COLUMNS}
            history = self.history[idx].tolist()
        else:
            cols = {k: columns[k].tolist() for k in _SNAPSHOT_COLUMNS}
            history = self.history.tolist()
        out = []
        for r, j in enumerate(rows):
            age = cols["age"][r]
            dims, box, z = cols["dims"][r], cols["box2d"][r], cols["z"][r]
            cam, lid = cols["camera_index"][r], cols["lidar_index"][r]
            trk = object.__new__(Track)
            trk.__dict__.update(
                id=cols["ids"][r],
                cls=names[cols["cls"][r]],
                state=self.X[j],
                covariance=self.P[j],
                status=STATUSES[cols["status"][r]],
                age=age,
                hits=cols["hits"][r],
                history=history[r][h - min(age + 1, h):],
                dims=None if dims[0] != dims[0] else tuple(dims),
                z=None if z != z else z,
                score=cols["score"][r],
                box2d=None if box[0] != box[0] else tuple(box),
                last_update=UPDATE_KINDS[cols["last_update"][r]],
                camera_index=None if cam < 0 else cam,
                lidar_index=None if lid < 0 else lid,
                class_votes={names[k]: v for k, v in enumerate(cols["votes"][r]) if v},
                flip_streak=cols["flip_streak"][r],
                heading_agree=cols["heading_agree"][r],
            )
            out.append(trk)
        return out
