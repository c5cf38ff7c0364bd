"""Heading handling: front/back flips of camera headings, turning a track round, the LiDAR axis.

A track born without a usable heading gets one from its velocity (:mod:`.initiation`). A
monocular detector confuses front and back now and then
(:func:`.measurement.resolve_heading_flip` corrects single flips). When a run of camera
headings all needed the correction, the *track* is the one that is wrong: it is turned by
pi (:func:`flip_votes`).
A track moving backwards faster than ``reverse_speed_threshold`` is turned too
(:func:`normalise_reverse`), so ``psi`` is always the direction of travel. The faces' axis that
LiDAR anchoring finds is a heading measurement modulo pi (:func:`axis_update`).

The functions change the arrays they are given in place; the tracker gives them the copies
it builds for the frame.
"""

from __future__ import annotations

import numpy as np

from ..geometry import wrap_angle
from . import ekf
from .classtable import ClassTable
from .measurement import axis_nearest, resolve_heading_flip
from .motion import IPSI, IV, STATE_DIM

__all__ = ["AXIS_GATE", "flip_votes", "turn_around", "normalise_reverse", "axis_update"]

#: Innovation gate (squared, 1 dof; 99.7 %) of the LiDAR axis heading: a worse one is skipped.
AXIS_GATE = 9.0
_PSI = np.array([IPSI])  # the faces' axis measures the heading row
_REVERSE = np.ones(STATE_DIM)
_REVERSE[IV] = -1.0


def flip_votes(
    psi_meas: np.ndarray,
    var_meas: np.ndarray,
    X: np.ndarray,
    P: np.ndarray,
    tj: np.ndarray,
    cls_j: np.ndarray,
    streak: np.ndarray,
    agree: np.ndarray,
    table: ClassTable,
) -> tuple[np.ndarray, np.ndarray]:
    """Flip-correct the camera headings of tracks ``tj``; after a run of flips, turn the track.

    A track is turned when ``run``, its count of consecutive flipped headings, reaches
    ``min(heading_flip_votes, agree + 1)``, where ``agree`` counts the precise camera headings
    that supported the track's own. A track born from one heading and then contradicted
    twice was most likely born flipped, so waiting for the full run would only keep a wrong
    heading longer; a track backed by many headings still needs the full run. Only headings
    with variance ``var_meas`` at most ``heading_vote_max_std**2`` vote; the others leave
    ``run`` and ``agree`` as they are (``docs/decisions.md#heading_flip_votes``).

    Parameters
    ----------
    psi_meas, var_meas : ndarray, shape (K,)
        Camera headings [rad] and their variances [rad^2].
    X, P : ndarray, shapes (N, 5), (N, 5, 5)
        All tracks; tracks turned by pi are changed in place.
    tj : ndarray of int, shape (K,)
        The track of each heading.
    cls_j : ndarray of int, shape (K,)
        Their classes.
    streak, agree : ndarray of int, shape (N,)
        The tracks' runs of flipped headings and counts of agreeing ones (changed in place).
    table : ClassTable

    Returns
    -------
    psi : ndarray, shape (K,)
        Headings to use in the update.
    flipped : ndarray of bool, shape (K,)
        Which of them were turned by pi.
    """
    psi, flipped = resolve_heading_flip(
        psi_meas, X[tj, IPSI], table.heading_flip[cls_j], table.heading_flip_threshold[cls_j]
    )
    votes = table.heading_flip_votes[cls_j]
    vote = var_meas <= table.vote_max_var[cls_j]
    run = np.where(vote, np.where(flipped, streak[tj] + 1, 0), streak[tj])
    agreeing = agree[tj] + (vote & ~flipped)
    turn = vote & flipped & (votes > 0) & (run >= np.minimum(votes, agreeing + 1))
    if turn.any():
        turn_around(X, P, tj[turn])
        psi[turn] = wrap_angle(psi_meas[turn])
        flipped[turn] = False
        agreeing[turn] = run[turn]
        run[turn] = 0
    streak[tj] = run
    agree[tj] = agreeing
    return psi, flipped


def turn_around(X: np.ndarray, P: np.ndarray, idx: np.ndarray) -> None:
    """Replace ``(psi, v)`` by the equivalent ``(psi + pi, -v)`` for tracks ``idx`` (in place).

    The map ``J = diag(1, 1, 1, -1, 1)`` (plus a constant on psi) gives ``P' = J P J``.
    """
    X[idx, IPSI] = wrap_angle(X[idx, IPSI] + np.pi)
    X[idx, IV] = -X[idx, IV]
    P[idx] = P[idx] * _REVERSE[:, None] * _REVERSE[None, :]


def normalise_reverse(X: np.ndarray, P: np.ndarray, threshold: float) -> None:
    """Turn the tracks whose speed is below ``-threshold`` [m/s] (in place).

    Runs after :func:`flip_votes` in every update, so a vote-turn of a track that is clearly
    moving is undone here; the state is then the same as if the flipped heading had been
    used without the turn (the update is equivariant under ``J``). The votes therefore
    matter for slow tracks only, whose speed cannot tell front from back.
    """
    rev = (X[:, IV] < -threshold).nonzero()[0]
    if rev.size:
        turn_around(X, P, rev)


def axis_update(
    X: np.ndarray, P: np.ndarray, tj: np.ndarray, axis: np.ndarray, var: np.ndarray
) -> None:
    """Heading update of tracks ``tj`` with the LiDAR faces' axis (in place).

    The axis fixes the heading modulo pi only, so the measurement is the one of
    ``axis, axis + pi`` nearer the track's heading: it never turns a track round (the
    camera's flip handling does that). Innovations beyond :data:`AXIS_GATE` are skipped (a
    cluster that is not the box it is taken for). A sequential scalar update after the
    position update, equivalent to stacking it with independent noise.

    Parameters
    ----------
    X, P : ndarray, shapes (N, 5), (N, 5, 5)
    tj : ndarray of int, shape (A,)
    axis, var : ndarray, shape (A,)
        Axis directions [rad] and their variances [rad^2].
    """
    if tj.size == 0:
        return
    psi = X[tj, IPSI]
    z = axis_nearest(axis, psi)
    nu = wrap_angle(z - psi)
    ok = nu**2 <= AXIS_GATE * (P[tj, IPSI, IPSI] + var)
    if not ok.any():
        return
    ekf.update_tracks(X, P, tj[ok], z[ok, None], var[ok, None, None], _PSI, 0)

