"""What a LiDAR cluster measures of a track's box: surface offsets, their noise, face anchoring.

The paper's state is the box centre, but a cluster centroid lies on the faces the LiDAR sees,
up to ``l/2`` from that centre. Where the box is known (class and dims), this module gives

* the expected offset of a track's or a detection's centroid and its covariance
  (:func:`track_offsets`, :func:`camera_offsets`, from
  :func:`.measurement.surface_offset_moments`), used in the gate, the update and births;
* the ``R`` of every LiDAR-track pair (:class:`LidarTrackNoise`): the cluster's own
  covariance or the class's, plus the offset's;
* the box centres that clusters measure (:func:`lidar_centres`): the centroid minus the
  offset, or, where a cluster carries its points and the class is box-shaped
  (``lidar_face_anchor``), the box placed on the faces the points show, after gathering the
  cluster's fragments (unmatched clusters inside the track's box).

Measurements whose ``reference`` is ``"centre"`` (a LiDAR detector's box centres) get none of
this: no offset, no offset noise, no anchoring.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .classtable import ClassTable
from .inputs import CameraBatch, LidarBatch
from .measurement import anchored_surface_fit, surface_offset_moments
from .motion import IPSI

__all__ = [
    "FRAGMENT_MARGIN",
    "LidarTrackNoise",
    "LidarCentres",
    "track_dims",
    "track_offsets",
    "camera_offsets",
    "lidar_centres",
    "fragment_owners",
]

#: How far [m] outside a track's predicted box an unmatched cluster's centroid may lie and
#: still count as a fragment of it (prediction error plus LiDAR noise).
FRAGMENT_MARGIN = 0.5


def track_dims(dims: np.ndarray, cls: np.ndarray, table: ClassTable) -> np.ndarray:
    """(N, 3) box dims of tracks: their smoothed detection dims, else the class default."""
    missing = np.isnan(dims[:, 0])
    if not missing.any():
        return dims
    return np.where(missing[:, None], table.default_dims[cls], dims)


def track_offsets(
    X: np.ndarray, P: np.ndarray, cls: np.ndarray, dims: np.ndarray, table: ClassTable,
    origin: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Expected LiDAR-centroid offset (N, 2) of each track with box ``dims`` (N, 3), and its
    covariance (N, 2, 2); ``origin`` (2,) is where the LiDAR sits in the ego frame [m]."""
    return surface_offset_moments(
        X[:, :2] - origin, X[:, IPSI], P[:, IPSI, IPSI], dims[:, 0], dims[:, 1],
        table.lidar_surface_offset[cls], table.lidar_surface_sigma[cls],
    )


def camera_offsets(
    cam: CameraBatch, idx: np.ndarray, table: ClassTable, origin: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Expected LiDAR-centroid offset (K, 2) of the camera boxes ``idx``, and its covariance."""
    k = idx.shape[0]
    if k == 0:
        return np.zeros((0, 2)), np.zeros((0, 2, 2))
    cls = cam.cls[idx]
    return surface_offset_moments(
        cam.pos[idx] - origin, cam.psi[idx], cam.R[idx, 2, 2], cam.dims[idx, 0],
        cam.dims[idx, 1], table.lidar_surface_offset[cls], table.lidar_surface_sigma[cls],
    )


class LidarTrackNoise:
    """``R`` of LiDAR cluster ``i`` against track ``j``, without building an (M, N) stack.

    ``R_ij`` is the cluster's own covariance when it has one, else the track class's
    ``lidar_sigma^2 I``, plus the track's surface-offset covariance where the cluster is a
    surface centroid.

    Parameters
    ----------
    lid : LidarBatch
    R_class : ndarray, shape (N, 2, 2)
        The tracks' class LiDAR noise.
    R_offset : ndarray, shape (N, 2, 2)
        The tracks' surface-offset covariance (zeros where no correction applies).
    """

    def __init__(self, lid: LidarBatch, R_class: np.ndarray, R_offset: np.ndarray) -> None:
        self.lid = lid
        self.R_class = R_class
        self.R_track = R_class + R_offset  # (N, 2, 2)
        self.R_offset = R_offset
        self._centre = ~lid.surface

    def innovation_cov(self, P_pos: np.ndarray) -> np.ndarray:
        """``S_ij = P_j + R_ij``: shape (N, 2, 2) when it does not depend on the cluster,
        else (M, N, 2, 2)."""
        S = P_pos + self.R_track
        has, centre = self.lid.has_cov, self._centre
        if not (has.any() or centre.any()):
            return S
        S = np.broadcast_to(S, (has.shape[0],) + S.shape).copy()
        if centre.any():
            S[centre & ~has] = P_pos + self.R_class
        own = has & ~centre
        if own.any():
            S[own] = (P_pos + self.R_offset)[None] + self.lid.cov[own][:, None]
        own = has & centre
        if own.any():
            S[own] = P_pos[None] + self.lid.cov[own][:, None]
        return S

    def pairs(self, li: np.ndarray, tj: np.ndarray) -> np.ndarray:
        """``R`` for the pairs ``(li[k], tj[k])``, shape (K, 2, 2)."""
        R = self.R_track[tj]
        has, centre = self.lid.has_cov[li], self._centre[li]
        if centre.any():
            R[centre] = self.R_class[tj[centre]]
        own = has & ~centre
        if own.any():
            R[own] = self.lid.cov[li[own]] + self.R_offset[tj[own]]
        own = has & centre
        if own.any():
            R[own] = self.lid.cov[li[own]]
        return R


@dataclass(frozen=True)
class LidarCentres:
    """Box centres that LiDAR clusters measure for their tracks (:func:`lidar_centres`).

    Attributes
    ----------
    z : ndarray, shape (K, 2)
        Measured box centre of pair ``k`` [m].
    anchored : int
        How many of them were anchored on the cluster's faces.
    axis_rows : ndarray of int, shape (A,)
        Pairs (indices into ``K``) whose faces also give a heading axis.
    axis, axis_var : ndarray, shape (A,)
        That axis [rad] and its variance (fit variance + ``lidar_axis_sigma^2``) [rad^2].
    gathered : frozenset of int
        Unmatched clusters gathered as fragments (no longer free for other tracks to gather;
        births still see them, as unmatched clusters).
    """

    z: np.ndarray
    anchored: int
    axis_rows: np.ndarray
    axis: np.ndarray
    axis_var: np.ndarray
    gathered: frozenset[int]


def lidar_centres(
    X: np.ndarray,
    P: np.ndarray,
    cls: np.ndarray,
    dims: np.ndarray,
    lid: LidarBatch,
    li: np.ndarray,
    tj: np.ndarray,
    off_t: np.ndarray,
    free: frozenset[int],
    table: ClassTable,
    origin: np.ndarray,
    use_surface: bool,
) -> LidarCentres:
    """Box centres measured by clusters ``li`` for tracks ``tj``.

    By default the centroid minus the track's heading-based offset ``off_t`` (surface
    centroids only). For classes with ``lidar_face_anchor`` whose clusters carry points, the
    track's box is placed on the faces the points show
    (:func:`.measurement.anchored_surface_fit`), after gathering the track's *fragments*:
    the clusters in ``free`` (unmatched this frame) whose centroid lies inside the track's
    predicted box grown by :data:`FRAGMENT_MARGIN` (the nearest such box, if several). A
    sparse LiDAR splits a car into pieces (rear face, cabin, a few columns of side) and the
    association picks one of them; the faces are only right on their union.

    Only the update uses the anchored centre: the gate and ``R`` keep the heading-based
    offset and its covariance, which is conservative (``docs/decisions.md#lidar_face_anchor``).

    Parameters
    ----------
    X, P, cls, dims : ndarray, shapes (N, 5), (N, 5, 5), (N,), (N, 3)
        All tracks (predicted) and their box dims.
    lid : LidarBatch
    li, tj : ndarray of int, shape (K,)
        The pairs.
    off_t : ndarray, shape (N, 2)
        The tracks' heading-based offsets.
    free : frozenset of int
        Clusters a track may gather as fragments.
    table : ClassTable
    origin : ndarray, shape (2,)
        LiDAR position in the ego frame [m].
    use_surface : bool
        Whether the surface correction is on at all (else the centroids are returned as
        they are, as when the mode has no box).
    """
    surface = lid.surface[li]
    if surface.all():
        z = lid.pos[li] - off_t[tj]
    else:  # box centres ("centre" reference) are used as they are
        z = lid.pos[li] - off_t[tj] * surface[:, None]
    no_axis = LidarCentres(
        z, 0, np.empty(0, dtype=int), np.empty(0), np.empty(0), frozenset()
    )
    if not use_surface:
        return no_axis
    anchor = table.lidar_face_anchor[cls[tj]] & (table.lidar_surface_offset[cls[tj]] > 0)
    anchor &= surface
    rows = [k for k in anchor.nonzero()[0] if lid.points[li[k]] is not None]
    if not rows:
        return no_axis
    dims = dims[tj[rows]]
    xs = X[tj[rows]]
    owner = fragment_owners(xs, dims, lid, free)
    parts, centroids = [], np.empty((len(rows), 2))
    for r, k in enumerate(rows):
        frags = [i for i, o in owner.items() if o == r]
        if frags:
            pts = np.concatenate([lid.points[i] for i in (li[k], *frags)])
            centroids[r] = pts.mean(axis=0)
        else:
            pts, centroids[r] = lid.points[li[k]], lid.pos[li[k]]
        parts.append(pts)
    fit = anchored_surface_fit(
        parts, centroids, xs[:, IPSI], np.sqrt(np.maximum(P[tj[rows], IPSI, IPSI], 0.0)),
        dims[:, 0], dims[:, 1], origin, centroids - z[rows],
    )
    z[rows] = centroids - fit.offset
    floor = table.lidar_axis_sigma[cls[tj[rows]]]
    use = (np.isfinite(fit.axis) & (floor > 0)).nonzero()[0]
    return LidarCentres(
        z, int(fit.anchored.sum()), np.asarray(rows, dtype=int)[use], fit.axis[use],
        fit.axis_var[use] + floor[use] ** 2, frozenset(owner),
    )


def fragment_owners(
    xs: np.ndarray, dims: np.ndarray, lid: LidarBatch, free: frozenset[int]
) -> dict[int, int]:
    """Map each surface cluster in ``free`` (with points) whose centroid lies in the box of one
    of the states ``xs`` (R, 5) with ``dims`` (R, 3), grown by :data:`FRAGMENT_MARGIN`, to the
    row of the nearest such box."""
    cand = np.array(
        sorted(i for i in free if lid.points[i] is not None and lid.surface[i]), dtype=int
    )
    if cand.size == 0:
        return {}
    c, s = np.cos(xs[:, IPSI])[:, None], np.sin(xs[:, IPSI])[:, None]
    dx = lid.pos[cand, 0][None, :] - xs[:, 0:1]  # (R, C)
    dy = lid.pos[cand, 1][None, :] - xs[:, 1:2]
    u, v = c * dx + s * dy, c * dy - s * dx
    inside = (np.abs(u) <= 0.5 * dims[:, 0:1] + FRAGMENT_MARGIN) & (
        np.abs(v) <= 0.5 * dims[:, 1:2] + FRAGMENT_MARGIN
    )
    dist = np.where(inside, np.hypot(dx, dy), np.inf)
    best = dist.argmin(axis=0)
    return {
        int(i): int(r)
        for i, r, ok in zip(cand.tolist(), best.tolist(), inside.any(axis=0).tolist(),
                            strict=True)
        if ok
    }
