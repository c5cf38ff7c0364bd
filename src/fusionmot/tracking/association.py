"""Gated global-nearest-neighbour association and the paper's three stages (section II-C).

Distances
---------
LiDAR-track and camera-track pairs are scored with the squared Mahalanobis distance

.. math::  d_{ij} = \\nu_{ij}^T S_{ij}^{-1} \\nu_{ij}, \\qquad
           \\nu_{ij} = z_i - H x_j, \\quad S_{ij} = H P_j H^T + R_i

The paper writes ``nu^T S nu``, which is dimensionally wrong (m^4 instead of unitless) and
backwards: it would make a pair look *farther* the *more uncertain* the track is, so an
uncertain (e.g. just-born or coasting) track would lose every measurement. With ``S^{-1}``, ``d``
is chi-square distributed with ``dim(z)`` degrees of freedom for a correct pair, which is what
makes a chi-square gate meaningful. The camera-LiDAR distance is the plain squared Euclidean
distance between the two positions, as in the paper (no track covariance exists yet).

Assignment
----------
Each stage solves a rectangular assignment with
:func:`scipy.optimize.linear_sum_assignment`. Gated pairs (cost above the gate, or not finite)
are replaced by a large finite cost ``BIG`` larger than the sum of any set of admissible
costs, so the solver (which raises on infeasible matrices with ``inf``) always runs; it then
maximises the number of admissible pairs first and minimises their total cost second, and every
pair using ``BIG`` is dropped afterwards. Rows or columns with no admissible entry are removed
before solving. Hence a gated pair is never returned, no row or column is used twice, and an
all-gated or empty matrix simply returns no pairs.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linear_sum_assignment

__all__ = [
    "gated_assignment",
    "mahalanobis_sq",
    "squared_euclidean",
    "AssociationResult",
    "TrackStages",
    "track_stages",
    "pair_stage",
    "three_stage_association",
]


_NO_INDEX = np.zeros(0, dtype=np.intp)
_NO_INDEX.flags.writeable = False


def _empty_pairs() -> tuple[np.ndarray, np.ndarray]:
    return np.zeros(0, dtype=int), np.zeros(0, dtype=int)


def gated_assignment(
    cost: np.ndarray, gate: float | np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Minimum-cost assignment of rows to columns, never using a pair whose cost exceeds the gate.

    Parameters
    ----------
    cost : ndarray, shape (n, m)
        Pair costs; ``nan`` / ``inf`` mean "not allowed".
    gate : float or ndarray broadcastable to (n, m)
        A pair is admissible iff ``cost <= gate``.

    Returns
    -------
    rows, cols : ndarray of int, shape (k,)
        Matched pairs ``(rows[i], cols[i])``, sorted by row, ``k <= min(n, m)``.
    """
    cost = np.asarray(cost, dtype=float)
    if cost.ndim != 2:
        raise ValueError(f"cost must be a 2-D matrix, got shape {cost.shape}")
    if cost.size == 0:
        return _empty_pairs()
    # False for nan (comparisons do not warn); inf only passes an inf gate, caught here:
    valid = (cost <= gate) & np.isfinite(cost)
    row_ok = valid.any(axis=1)
    col_ok = valid.any(axis=0)
    if not row_ok.any():
        return _empty_pairs()
    row_idx = row_ok.nonzero()[0]
    col_idx = col_ok.nonzero()[0]
    if row_idx.size < cost.shape[0] or col_idx.size < cost.shape[1]:
        sub = (row_idx[:, None], col_idx)  # np.ix_, without its per-call overhead
        valid = valid[sub]
        cost = cost[sub]
    # BIG exceeds the total of any min(n, m) admissible costs (all >= 0 after the shift)
    adm = np.where(valid, cost, 0.0)
    if adm.min() < 0.0:  # some admissible cost is negative: shift them all
        low = float(np.where(valid, cost, np.inf).min())
        cost = cost - low
        adm = np.where(valid, cost, 0.0)
    big = 2.0 * min(valid.shape) * float(adm.max()) + 1.0
    adm = np.where(valid, adm, big)
    r, c = linear_sum_assignment(adm)
    keep = valid[r, c]
    return row_idx[r[keep]], col_idx[c[keep]]


def mahalanobis_sq(
    z: np.ndarray, mean: np.ndarray, S: np.ndarray, S_meas: np.ndarray | None = None
) -> np.ndarray:
    """Pairwise squared Mahalanobis distances ``(z_i - m_j)^T S_ij^{-1} (z_i - m_j)`` in 2-D.

    Uses the closed-form inverse of a symmetric 2x2 matrix ``[[a, b], [b, d]]``:
    ``d^2 = (d nu_x^2 - 2 b nu_x nu_y + a nu_y^2) / (a d - b^2)``.

    Parameters
    ----------
    z : ndarray, shape (M, 2)
        Measured positions.
    mean : ndarray, shape (N, 2)
        Predicted positions ``H x_j``.
    S : ndarray, shape (M, N, 2, 2) or (N, 2, 2)
        Innovation covariances (per pair, or per track), symmetric positive definite.
    S_meas : ndarray, shape (M, 2, 2), optional
        Per-measurement term added to ``S``: ``S_ij = S_j + S_meas_i`` (e.g. a track's
        ``H P H^T`` plus each detection's own ``R``), without building the (M, N, 2, 2) stack.

    Returns
    -------
    ndarray, shape (M, N)
    """
    z = np.asarray(z, dtype=float).reshape(-1, 2)
    mean = np.asarray(mean, dtype=float).reshape(-1, 2)
    S = np.asarray(S, dtype=float)
    nx = z[:, None, 0] - mean[None, :, 0]
    ny = z[:, None, 1] - mean[None, :, 1]
    a, d = S[..., 0, 0], S[..., 1, 1]
    b = 0.5 * (S[..., 0, 1] + S[..., 1, 0])
    if S_meas is not None:
        S_meas = np.asarray(S_meas, dtype=float)
        a = a + S_meas[:, None, 0, 0]
        d = d + S_meas[:, None, 1, 1]
        b = b + 0.5 * (S_meas[:, None, 0, 1] + S_meas[:, None, 1, 0])
    return (d * nx * nx - 2.0 * b * nx * ny + a * ny * ny) / (a * d - b * b)


def squared_euclidean(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pairwise ``|a_i - b_j|^2``; shapes (M, 2), (W, 2) -> (M, W)."""
    a = np.asarray(a, dtype=float).reshape(-1, 2)
    b = np.asarray(b, dtype=float).reshape(-1, 2)
    dx = a[:, None, 0] - b[None, :, 0]
    dy = a[:, None, 1] - b[None, :, 1]
    return dx * dx + dy * dy


def _pairs(rows: np.ndarray, cols: np.ndarray) -> list[tuple[int, int]]:
    return [(int(r), int(c)) for r, c in zip(rows, cols, strict=True)]


@dataclass
class AssociationResult:
    """The four sets of section II-C, plus what was left over.

    Attributes
    ----------
    lidar_track : list of (i, j)
        LiDAR measurement ``i`` updates track ``j``; no camera measurement for ``j``.
    camera_track : list of (w, j)
        Camera measurement ``w`` updates track ``j``; no LiDAR measurement for ``j``.
    groups : list of (i, w, j)
        LiDAR ``i`` and camera ``w`` both belong to track ``j``.
    lidar_camera : list of (i, w)
        LiDAR ``i`` and camera ``w`` pair up with no track (birth candidates in fused mode).
    unmatched_lidar, unmatched_camera, unmatched_tracks : list of int
        Indices in no set above.
    extra_lidar : list of int
        The subset of ``unmatched_lidar`` inside some track's gate that lost to another
        cluster: over-clustering fragments, ignored (never used for births in LiDAR-only mode).
    """

    lidar_track: list[tuple[int, int]] = field(default_factory=list)
    camera_track: list[tuple[int, int]] = field(default_factory=list)
    groups: list[tuple[int, int, int]] = field(default_factory=list)
    lidar_camera: list[tuple[int, int]] = field(default_factory=list)
    unmatched_lidar: list[int] = field(default_factory=list)
    unmatched_camera: list[int] = field(default_factory=list)
    unmatched_tracks: list[int] = field(default_factory=list)
    extra_lidar: list[int] = field(default_factory=list)


@dataclass(frozen=True)
class TrackStages:
    """Stages 1 and 2 done (:func:`track_stages`): the tracks' sets and what is left for stage 3.

    Attributes
    ----------
    lidar_of, camera_of : ndarray of int, shape (N,)
        The cluster / detection each track got, -1 for none.
    free_lidar, free_camera : ndarray of int
        Measurements no track took, in increasing order.
    extra_lidar : list of int
        Free clusters inside some track's gate (over-clustering fragments).
    """

    lidar_of: np.ndarray
    camera_of: np.ndarray
    free_lidar: np.ndarray
    free_camera: np.ndarray
    extra_lidar: list[int]


def track_stages(
    d_lidar_track: np.ndarray,
    gate_lidar_track: float | np.ndarray,
    d_camera_track: np.ndarray,
    gate_camera_track: float | np.ndarray,
) -> TrackStages:
    """Stages 1 (LiDAR-track) and 2 (camera-track): two independent gated assignments.

    Parameters
    ----------
    d_lidar_track : ndarray, shape (M, N)
    gate_lidar_track : float or ndarray broadcastable to (M, N)
    d_camera_track : ndarray, shape (W, N)
    gate_camera_track : float or ndarray broadcastable to (W, N)
    """
    d_lt = np.asarray(d_lidar_track, dtype=float)
    d_ct = np.asarray(d_camera_track, dtype=float)
    n_lidar, n_tracks = d_lt.shape
    n_cam = d_ct.shape[0]
    if d_ct.shape[1] != n_tracks:
        raise ValueError(
            f"inconsistent distance matrices: lidar-track {d_lt.shape}, camera-track {d_ct.shape}"
        )
    lidar_of = np.full(n_tracks, -1)
    if n_lidar:
        li, lj = gated_assignment(d_lt, gate_lidar_track)
        lidar_of[lj] = li
        used_l = np.zeros(n_lidar, dtype=bool)
        used_l[li] = True
        free_lidar = (~used_l).nonzero()[0]
    else:  # no clusters (camera mode, or a camera-only frame)
        free_lidar = _NO_INDEX
    cw, cj = gated_assignment(d_ct, gate_camera_track)
    camera_of = np.full(n_tracks, -1)
    camera_of[cj] = cw
    used_c = np.zeros(n_cam, dtype=bool)
    used_c[cw] = True
    extra: list[int] = []
    if free_lidar.size and n_tracks:
        in_gate = (d_lt[free_lidar] <= np.broadcast_to(gate_lidar_track, d_lt.shape)[
            free_lidar]).any(axis=1)
        extra = free_lidar[in_gate].tolist()
    return TrackStages(lidar_of, camera_of, free_lidar, (~used_c).nonzero()[0], extra)


def pair_stage(
    stages: TrackStages, d_lidar_camera: np.ndarray, gate_lidar_camera: float | np.ndarray
) -> AssociationResult:
    """Stage 3 (camera-LiDAR, among the measurements no track took) and the four sets.

    Parameters
    ----------
    stages : TrackStages
    d_lidar_camera : ndarray, shape (len(free_lidar), len(free_camera))
        Distances between the free clusters and the free detections.
    gate_lidar_camera : float or ndarray broadcastable to that shape
    """
    out = AssociationResult()
    # one pass over the (few) tracks in Python: cheaper than a mask and an index per set
    for j, (i, w) in enumerate(
        zip(stages.lidar_of.tolist(), stages.camera_of.tolist(), strict=True)
    ):
        if i >= 0:
            if w >= 0:
                out.groups.append((i, w, j))
            else:
                out.lidar_track.append((i, j))
        elif w >= 0:
            out.camera_track.append((w, j))
        else:
            out.unmatched_tracks.append(j)
    free_lidar, free_cam = stages.free_lidar, stages.free_camera
    if free_lidar.size and free_cam.size:
        r, c = gated_assignment(d_lidar_camera, gate_lidar_camera)
        out.lidar_camera = _pairs(free_lidar[r], free_cam[c])
        paired_l = np.zeros(free_lidar.size, dtype=bool)
        paired_c = np.zeros(free_cam.size, dtype=bool)
        paired_l[r] = True
        paired_c[c] = True
        out.unmatched_lidar = free_lidar[~paired_l].tolist()
        out.unmatched_camera = free_cam[~paired_c].tolist()
    else:
        out.unmatched_lidar = free_lidar.tolist()
        out.unmatched_camera = free_cam.tolist()
    if stages.extra_lidar:
        extra = set(stages.extra_lidar)
        out.extra_lidar = [i for i in out.unmatched_lidar if i in extra]
    return out


def three_stage_association(
    d_lidar_track: np.ndarray,
    gate_lidar_track: float | np.ndarray,
    d_camera_track: np.ndarray,
    gate_camera_track: float | np.ndarray,
    d_lidar_camera: np.ndarray | Callable[[np.ndarray, np.ndarray], np.ndarray],
    gate_lidar_camera: float | np.ndarray,
) -> AssociationResult:
    """The paper's three association stages on precomputed distance matrices.

    1. LiDAR-track: ``d_lidar_track`` (M, N) against ``gate_lidar_track`` (broadcastable).
    2. Camera-track: ``d_camera_track`` (W, N) against ``gate_camera_track`` (e.g. (W, 1) for a
       gate chosen by each detection's class). Stages 1 and 2 see all tracks and all
       measurements of their sensor, independently (:func:`track_stages`).
    3. Camera-LiDAR: among measurements unused by stages 1 and 2, ``d_lidar_camera`` (M, W)
       against ``gate_lidar_camera`` (e.g. (1, W)) (:func:`pair_stage`).

    A track matched in both stages 1 and 2 forms a group. Each track gets at most one LiDAR
    cluster (the assignment is one-to-one).

    Parameters
    ----------
    d_lidar_track, d_camera_track, d_lidar_camera : ndarray
        Distance matrices with shapes (M, N), (W, N), (M, W); any of M, W, N may be 0.
        ``d_lidar_camera`` may instead be a function ``(lidar_idx, camera_idx) -> (m, w)``
        matrix, called only for the measurements left after stages 1 and 2.
    gate_lidar_track, gate_camera_track, gate_lidar_camera : float or ndarray
        Gates broadcastable to the matching matrix.

    Returns
    -------
    AssociationResult
    """
    d_lt = np.asarray(d_lidar_track, dtype=float)
    n_lidar = d_lt.shape[0]
    n_cam = np.shape(d_camera_track)[0]
    if not callable(d_lidar_camera):
        d_lc = np.asarray(d_lidar_camera, dtype=float)
        if d_lc.shape != (n_lidar, n_cam):
            raise ValueError(
                "inconsistent distance matrices: lidar-track "
                f"{d_lt.shape}, camera-track {np.shape(d_camera_track)}, lidar-camera {d_lc.shape}"
            )
    stages = track_stages(d_lt, gate_lidar_track, d_camera_track, gate_camera_track)
    rows, cols = stages.free_lidar, stages.free_camera
    if not (rows.size and cols.size):
        return pair_stage(stages, np.zeros((rows.size, cols.size)), 0.0)
    sub = d_lidar_camera(rows, cols) if callable(d_lidar_camera) else d_lc[np.ix_(rows, cols)]
    gate = np.broadcast_to(np.asarray(gate_lidar_camera, dtype=float), (n_lidar, n_cam))
    return pair_stage(stages, np.asarray(sub, dtype=float), gate[np.ix_(rows, cols)])
