"""Track life cycle (section II-E): M/N confirmation and deletion as pure functions.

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

from ..types import TrackStatus

__all__ = ["should_confirm", "confirmation_failed", "should_delete", "next_status"]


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
