"""What a track keeps of its camera detections besides the state: class votes and smoothed
box attributes.

Each associated detection votes for its class, and for each class of its ``other_scores``,
with its score, where that reaches the class's ``birth_min_score`` (at the birth the
detection's own class always votes). A track's class is the one with the most votes; it
changes only when another class strictly exceeds the current one. ``dims``, ``z`` and
``score`` are smoothed exponentially with weight ``attribute_smoothing`` for the new
detection; ``box2d`` is the last detection's.
"""

from __future__ import annotations

import numpy as np

from . import ekf
from .classtable import ClassTable
from .inputs import CameraBatch

__all__ = ["absorb_detections", "MIN_VOTE"]

#: Smallest vote a detection casts (a zero score still counts as a vote).
MIN_VOTE = 1e-6


def absorb_detections(
    rows: np.ndarray,
    dets: np.ndarray,
    cls: np.ndarray,
    votes: np.ndarray,
    dims: np.ndarray,
    height: np.ndarray,
    score: np.ndarray,
    box2d: np.ndarray,
    cam: CameraBatch,
    table: ClassTable,
    smoothing: float,
    vote_class: bool,
    first: bool = False,
) -> None:
    """Fold detections ``dets`` into tracks ``rows`` (each track at most once), in place.

    Parameters
    ----------
    rows, dets : ndarray of int, shape (K,)
        Track rows and the detection (index into ``cam``) each one got.
    cls, votes, dims, height, score, box2d : ndarray
        The tracks' class indices (N,), votes (N, K_cls), dims (N, 3), centre heights (N,),
        scores (N,) and image boxes (N, 4); NaN marks a missing dims / height / box.
    cam : CameraBatch
    table : ClassTable
    smoothing : float
        Weight of the new detection in (0, 1].
    vote_class : bool
        Whether the votes may change the class (not in ``lidar`` mode, where no camera
        class exists).
    first : bool
        The birth detection: its class always votes and its attributes are taken as they are.
    """
    if rows.size == 0:
        return
    a = 1.0 if first else smoothing
    k = ekf.compiled()
    if k is not None:
        extra = _other_votes(rows, dets, cam, table)
        k.absorb_rows(
            rows, cam.cls[dets], cam.score[dets], cam.has_dims[dets], cam.dims[dets],
            cam.height[dets], cam.box2d[dets], *extra, cls, votes, dims, height, score, box2d,
            table.birth_min_score, MIN_VOTE, a, first, vote_class,
        )
        return
    k = cam.cls[dets]
    s = cam.score[dets]
    own = first | (s >= table.birth_min_score[k])
    votes[rows[own], k[own]] += np.maximum(s[own], MIN_VOTE)
    others = cam.has_other[dets]
    for r, w in zip(rows[others].tolist(), dets[others].tolist(), strict=True):
        for c, sc in cam.meas[w].other_scores:
            kc = table.index[c]
            if sc >= table.birth_min_score[kc]:
                votes[r, kc] += max(sc, MIN_VOTE)
    if vote_class:
        v = votes[rows]
        best = v.argmax(axis=1)
        switch = v[np.arange(rows.size), best] > v[np.arange(rows.size), cls[rows]]
        cls[rows[switch]] = best[switch]
    score[rows] = s if first else (1 - a) * score[rows] + a * s
    given = cam.has_dims[dets]
    if given.any():
        r, d = rows[given], cam.dims[dets[given]]
        old = dims[r]
        dims[r] = d if first else np.where(np.isnan(old[:, :1]), d, (1 - a) * old + a * d)
    given = ~np.isnan(cam.height[dets])
    if given.any():
        r, h = rows[given], cam.height[dets[given]]
        old = height[r]
        height[r] = h if first else np.where(np.isnan(old), h, (1 - a) * old + a * h)
    given = ~np.isnan(cam.box2d[dets, 0])
    if given.any():
        box2d[rows[given]] = cam.box2d[dets[given]]


_NO_VOTES = (np.zeros(0, dtype=np.intp), np.zeros(0, dtype=np.intp), np.zeros(0))


def _other_votes(
    rows: np.ndarray, dets: np.ndarray, cam: CameraBatch, table: ClassTable
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The votes of the detections' ``other_scores`` (track rows, classes, votes), in the
    order :func:`absorb_detections` adds them."""
    others = cam.has_other[dets]
    if not others.any():
        return _NO_VOTES
    r_out, k_out, v_out = [], [], []
    for r, w in zip(rows[others].tolist(), dets[others].tolist(), strict=True):
        for c, sc in cam.meas[w].other_scores:
            kc = table.index[c]
            if sc >= table.birth_min_score[kc]:
                r_out.append(r)
                k_out.append(kc)
                v_out.append(max(sc, MIN_VOTE))
    if not r_out:
        return _NO_VOTES
    return (np.array(r_out, dtype=np.intp), np.array(k_out, dtype=np.intp),
            np.array(v_out, dtype=float))
