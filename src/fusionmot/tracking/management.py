"""Track life cycle (section II-E): M/N confirmation and deletion, and the per-frame
bookkeeping of hits, misses and attributes.

A track's ``history`` is one bool per frame since its birth (the birth frame is ``True``: the
birth measurement counts as its first hit), most recent last. The rules below read only its
first ``N_c`` or last ``N_e`` entries, so the tracker may drop older ones (it keeps
``max(N_c, N_e)`` over its classes).

* **Confirmation** (tentative tracks): confirmed as soon as at least ``M_c`` of its first
  ``N_c`` frames are hits; deleted as soon as that has become impossible (the misses among the
  first ``N_c`` frames exceed ``N_c - M_c``). So every tentative track is decided within
  ``N_c`` frames. The paper's "associated to at least M_c measurements in the following N_c time
  instants" leaves open whether the birth counts; here it does, so ``M_c = 1`` would confirm at
  birth and ``(M_c, N_c) = (3, 3)`` needs two hits right after the birth.
* **Deletion** (confirmed tracks): deleted when fewer than ``M_e`` of its last ``N_e`` frames
  are hits. A track younger than ``N_e`` frames is judged on its frames so far plus, for the
  missing ones, the benefit of the doubt (counted as hits), so a just-confirmed track is not
  deleted for being young.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..types import TrackStatus
from . import ekf
from .association import AssociationResult
from .attributes import absorb_detections
from .classtable import ClassTable
from .inputs import CameraBatch
from .motion import IOMEGA
from .trackset import CONFIRMED, DELETED, TENTATIVE, UPDATE_KINDS, TrackSet
from .updater import UpdateResult

__all__ = [
    "should_confirm",
    "confirmation_failed",
    "should_delete",
    "next_status",
    "initial_status",
    "next_status_codes",
    "absorb_frame",
    "close_cycle",
]


def should_confirm(history: Sequence[bool], m_c: int, n_c: int) -> bool:
    """True when at least ``m_c`` of the first ``n_c`` frames of ``history`` are hits."""
    return list(history[:n_c]).count(True) >= m_c


def confirmation_failed(history: Sequence[bool], m_c: int, n_c: int) -> bool:
    """True when ``m_c`` hits within the first ``n_c`` frames can no longer be reached."""
    misses = list(history[:n_c]).count(False)
    return misses > n_c - m_c


def should_delete(history: Sequence[bool], m_e: int, n_e: int) -> bool:
    """True when fewer than ``m_e`` of the last ``n_e`` frames are hits.

    Frames before the birth (``len(history) < n_e``) count as hits.
    """
    window = list(history[-n_e:])
    hits = window.count(True) + (n_e - len(window))
    return hits < m_e


def next_status(
    status: TrackStatus, history: Sequence[bool], m_c: int, n_c: int, m_e: int, n_e: int
) -> TrackStatus:
    """The status after this frame's hit/miss has been appended to ``history``.

    ========== ===================================== ===========
    status     condition                              result
    ========== ===================================== ===========
    tentative  ``should_confirm``                     confirmed
    tentative  ``confirmation_failed``                deleted
    tentative  otherwise                              tentative
    confirmed  ``should_delete``                      deleted
    confirmed  otherwise                              confirmed
    deleted    (any)                                  deleted
    ========== ===================================== ===========
    """
    if status is TrackStatus.TENTATIVE:
        if should_confirm(history, m_c, n_c):
            return TrackStatus.CONFIRMED
        if confirmation_failed(history, m_c, n_c):
            return TrackStatus.DELETED
        return TrackStatus.TENTATIVE
    if status is TrackStatus.CONFIRMED:
        return TrackStatus.DELETED if should_delete(history, m_e, n_e) else TrackStatus.CONFIRMED
    return TrackStatus.DELETED


# ---------------------------------------------------------------- vectorised over tracks
def initial_status(cls: np.ndarray, table: ClassTable) -> np.ndarray:
    """Status codes of tracks just born (history ``[True]``) with classes ``cls``:
    :data:`.trackset.CONFIRMED` where ``M_c = 1``, else tentative (a single hit can never
    fail a confirmation)."""
    return np.where(table.mn[cls, 0] <= 1, CONFIRMED, TENTATIVE)


def next_status_codes(
    status: np.ndarray, history: np.ndarray, age: np.ndarray, cls: np.ndarray,
    table: ClassTable,
) -> np.ndarray:
    """:func:`next_status` for every track at once.

    Parameters
    ----------
    status : ndarray of int, shape (N,)
        Status codes before this frame (:mod:`.trackset`).
    history : ndarray of bool, shape (N, H)
        Histories with this frame appended, right-aligned; ``min(age + 1, H)`` valid columns.
    age : ndarray of int, shape (N,)
        Ages after this frame.
    cls : ndarray of int, shape (N,)
    table : ClassTable

    Returns
    -------
    ndarray of int, shape (N,)
    """
    h = history.shape[1]
    m_c, n_c, m_e, n_e = table.mn[cls].T
    length = np.minimum(age + 1, h)
    # hits[j, c]: hits in the last c + 1 columns of row j (the valid ones are the last `length`)
    hits = np.cumsum(history[:, ::-1], axis=1)
    rows = np.arange(history.shape[0])
    # confirmation reads the first N_c frames (the oldest valid ones), deletion the last N_e
    # (frames before the birth count as hits)
    seen_first = np.minimum(n_c, length)
    older = length - seen_first  # valid frames after the first N_c
    newer = np.where(older > 0, hits[rows, np.maximum(older - 1, 0)], 0)
    hits_first = hits[rows, length - 1] - newer
    misses_first = seen_first - hits_first
    seen_last = np.minimum(n_e, length)
    hits_last = hits[rows, seen_last - 1] + n_e - seen_last
    out = np.full(status.shape, DELETED)
    tent = status == TENTATIVE
    out[tent & (misses_first <= n_c - m_c)] = TENTATIVE
    out[tent & (hits_first >= m_c)] = CONFIRMED
    out[(status == CONFIRMED) & (hits_last >= m_e)] = CONFIRMED
    return out


_LIDAR, _CAMERA = UPDATE_KINDS.index("lidar"), UPDATE_KINDS.index("camera")
assert UPDATE_KINDS.index("fused") == _LIDAR + _CAMERA and UPDATE_KINDS.index("none") == 0


def absorb_frame(
    tracks: TrackSet,
    upd: UpdateResult,
    sets: AssociationResult,
    cam: CameraBatch,
    table: ClassTable,
    smoothing: float,
    vote_class: bool,
) -> TrackSet:
    """The tracks after one frame's update: new states, this frame's measurements, the
    detections' attributes and class votes, and the hits of the open management cycle.

    A detection that changes a track's class (:mod:`.attributes`) brings that class's
    yaw-rate bound at once and its M/N rules at the next :func:`close_cycle`.

    Parameters
    ----------
    tracks : TrackSet
        The tracks as they were before the frame.
    upd : UpdateResult
        Their updated states, covariances and heading counters (:func:`.updater.update`).
    sets : AssociationResult
        This frame's association.
    cam : CameraBatch
        This frame's detections.
    table, smoothing, vote_class
        As for :func:`.attributes.absorb_detections`.
    """
    n = len(tracks)
    X = upd.X
    lidar_of = np.full(n, -1)
    camera_of = np.full(n, -1)
    for i, j in sets.lidar_track:
        lidar_of[j] = i
    for w, j in sets.camera_track:
        camera_of[j] = w
    for i, w, j in sets.groups:
        lidar_of[j] = i
        camera_of[j] = w
    has_l, has_c = lidar_of >= 0, camera_of >= 0
    last_update = has_l * _LIDAR + has_c * _CAMERA  # none 0, lidar 1, camera 2, fused 3
    cls, votes = tracks.cls.copy(), tracks.votes.copy()
    dims, height, score, box2d = (
        tracks.dims.copy(), tracks.z.copy(), tracks.score.copy(), tracks.box2d.copy()
    )
    rows = has_c.nonzero()[0]
    absorb_detections(
        rows, camera_of[rows], cls, votes, dims, height, score, box2d, cam, table, smoothing,
        vote_class,
    )
    changed = (cls != tracks.cls).nonzero()[0]
    if changed.size:  # the new class's yaw-rate bound applies from now on
        limit = table.max_yaw_rate[cls[changed]]
        X[changed, IOMEGA] = np.clip(X[changed, IOMEGA], -limit, limit)
    return tracks.replace(
        cls=cls, X=X, P=upd.P, dims=dims, z=height, score=score, box2d=box2d, votes=votes,
        flip_streak=upd.flip_streak, heading_agree=upd.heading_agree,
        heading_unknown=upd.heading_unknown, velocity=upd.velocity[0],
        velocity_cov=upd.velocity[1], velocity_cross=upd.velocity[2], last_update=last_update,
        lidar_index=lidar_of, camera_index=camera_of, cycle_hit=tracks.cycle_hit | has_l | has_c,
    )


def close_cycle(tracks: TrackSet, table: ClassTable) -> TrackSet:
    """End a management cycle: append its hit or miss to every track's history and apply the
    M/N rules (deleted tracks are kept, with status :data:`.trackset.DELETED`).

    A hit never deletes a confirmed track. Tracks born in the cycle (``fresh``) are left as
    they are: their birth is the cycle's hit. Every track starts the next cycle without a hit.
    """
    n = len(tracks)
    k = ekf.compiled()
    if k is not None:
        history, age, hits, status = k.close_cycle_rows(
            tracks.history, tracks.age, tracks.hits, tracks.status, tracks.cls,
            tracks.cycle_hit, tracks.fresh, table.mn,
        )
        return tracks.replace(
            status=status, age=age, hits=hits, history=history,
            cycle_hit=np.zeros(n, dtype=bool), fresh=np.zeros(n, dtype=bool),
        )
    counted = ~tracks.fresh
    hit = tracks.cycle_hit & counted
    shifted = np.concatenate([tracks.history[:, 1:], hit[:, None]], axis=1)
    history = np.where(counted[:, None], shifted, tracks.history)
    age = tracks.age + counted
    judged = counted & ~(hit & (tracks.status == CONFIRMED))
    status = np.where(
        judged, next_status_codes(tracks.status, history, age, tracks.cls, table), tracks.status
    )
    return tracks.replace(
        status=status, age=age, hits=tracks.hits + hit, history=history,
        cycle_hit=np.zeros(n, dtype=bool), fresh=np.zeros(n, dtype=bool),
    )
