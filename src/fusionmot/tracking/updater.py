"""The filter steps on all tracks at once: predict with the ego-frame CTRV model, then update
each associated track with the measurement vector of its set (section II-D of the paper).

* LiDAR-track pairs: ``(x, y)`` of the cluster's box centre (:func:`.anchor.lidar_centres`).
* Camera-track pairs: ``(x, y, psi)``, the heading flip-corrected (:func:`.heading.flip_votes`).
* Groups: ``(x_lidar, y_lidar, psi_cam)`` with ``R = blockdiag(R_lidar, sigma_psi^2)``.
* Tracks without a camera heading this frame: the weak pseudo-measurement ``omega = 0``
  (``yaw_rate_prior_sigma``), so an unobserved yaw rate decays instead of random-walking.

Afterwards headings are wrapped, tracks moving backwards are turned round and yaw rates are
bounded by the class's ``max_yaw_rate``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry import wrap_angle
from ..types import EgoMotion
from . import ekf
from .anchor import LidarTrackNoise, lidar_centres
from .association import AssociationResult
from .classtable import ClassTable
from .config import TrackerConfig
from .heading import axis_update, flip_votes, normalise_reverse
from .inputs import CameraBatch, LidarBatch
from .measurement import H_CAMERA, H_GROUP, H_LIDAR, group_noise
from .motion import IOMEGA, IPSI, STATE_DIM, predict_terms

__all__ = ["predict", "update", "bound_yaw_rate", "UpdateResult"]

_RESIDUAL_PSI = ekf.angle_residual([2])
H_OMEGA = np.eye(STATE_DIM)[[IOMEGA]]  # (1, 5): the yaw-rate pseudo-measurement


def predict(
    X: np.ndarray,
    P: np.ndarray,
    cls: np.ndarray,
    dt: float,
    ego: EgoMotion,
    table: ClassTable,
    config: TrackerConfig,
) -> tuple[np.ndarray, np.ndarray]:
    """All tracks predicted over ``dt`` [s] with the ego's motion ``ego`` over that interval.

    ``x^- = f(x, u)``, ``P^- = F P F^T + Q`` (:func:`.motion.predict_terms`; ``Q`` from the
    class's acceleration noise plus the ego-speed noise of ``config``). Returns new arrays.
    """
    fx, F, Q = predict_terms(
        X, dt, ego.v, ego.vy, ego.omega,
        table.sigma_accel[cls], table.sigma_yaw_accel[cls],
        (config.ego_sigma_v, config.ego_sigma_vy, config.ego_sigma_omega),
    )
    X, P = ekf.predict(fx, P, F, Q)
    X[:, IPSI] = wrap_angle(X[:, IPSI])
    bound_yaw_rate(X, cls, table)
    return X, P


def bound_yaw_rate(X: np.ndarray, cls: np.ndarray, table: ClassTable) -> None:
    """Project ``omega`` into ``[-max_yaw_rate, max_yaw_rate]`` of each track's class (in
    place)."""
    limit = table.max_yaw_rate[cls]
    np.clip(X[:, IOMEGA], -limit, limit, out=X[:, IOMEGA])


@dataclass(frozen=True)
class UpdateResult:
    """The tracks after :func:`update`.

    Attributes
    ----------
    X, P : ndarray, shapes (N, 5), (N, 5, 5)
    flip_streak, heading_agree : ndarray of int, shape (N,)
        The heading-vote counters after this frame.
    flipped : int
        Camera headings turned by pi (a heading used as measured because the track itself
        was turned is not counted).
    anchored : int
        LiDAR updates whose box was anchored on the cluster's faces.
    """

    X: np.ndarray
    P: np.ndarray
    flip_streak: np.ndarray
    heading_agree: np.ndarray
    flipped: int
    anchored: int


def update(
    X: np.ndarray,
    P: np.ndarray,
    cls: np.ndarray,
    dims: np.ndarray,
    flip_streak: np.ndarray,
    heading_agree: np.ndarray,
    lid: LidarBatch,
    cam: CameraBatch,
    noise: LidarTrackNoise,
    off_t: np.ndarray,
    assoc: AssociationResult,
    table: ClassTable,
    config: TrackerConfig,
    use_surface: bool,
) -> UpdateResult:
    """Update every associated track once with the measurement of its set.

    Parameters
    ----------
    X, P, cls, dims : ndarray
        The predicted tracks, their classes and box dims ((N, 3)).
    flip_streak, heading_agree : ndarray of int, shape (N,)
        Heading-vote counters before this frame.
    lid, cam : LidarBatch, CameraBatch
        This frame's measurements.
    noise : LidarTrackNoise
        ``R`` of the LiDAR-track pairs.
    off_t : ndarray, shape (N, 2)
        The tracks' expected surface offsets.
    assoc : AssociationResult
        The four sets.
    table, config, use_surface
        Settings; ``use_surface`` is whether the visible-surface correction applies.

    Returns
    -------
    UpdateResult
        New arrays; the inputs are not changed.
    """
    X, P = X.copy(), P.copy()
    streak, agree = flip_streak.copy(), heading_agree.copy()
    origin = np.asarray(config.lidar_origin, dtype=float)
    flipped_total = 0
    anchored = 0
    free = frozenset(assoc.unmatched_lidar)  # clusters a track may gather as fragments
    if assoc.lidar_track:
        li, tj = np.array(assoc.lidar_track, dtype=int).T
        c = lidar_centres(X, P, cls, dims, lid, li, tj, off_t, free, table, origin, use_surface)
        free -= c.gathered
        anchored += c.anchored
        X[tj], P[tj], _, _ = ekf.update(X[tj], P[tj], c.z, noise.pairs(li, tj), H_LIDAR)
        axis_update(X, P, tj[c.axis_rows], c.axis, c.axis_var)
    if assoc.camera_track:
        cw, tj = np.array(assoc.camera_track, dtype=int).T
        psi, flipped = flip_votes(
            cam.psi[cw], cam.R[cw, 2, 2], X, P, tj, cls[tj], streak, agree, table
        )
        flipped_total += int(flipped.sum())
        z = np.column_stack([cam.pos[cw], psi])
        X[tj], P[tj], _, _ = ekf.update(
            X[tj], P[tj], z, cam.R[cw], H_CAMERA, residual=_RESIDUAL_PSI
        )
    if assoc.groups:
        li, cw, tj = np.array(assoc.groups, dtype=int).T
        psi, flipped = flip_votes(
            cam.psi[cw], cam.R[cw, 2, 2], X, P, tj, cls[tj], streak, agree, table
        )
        flipped_total += int(flipped.sum())
        c = lidar_centres(X, P, cls, dims, lid, li, tj, off_t, free, table, origin, use_surface)
        anchored += c.anchored
        z = np.column_stack([c.z, psi])
        R = group_noise(noise.pairs(li, tj), cam.R[cw])
        X[tj], P[tj], _, _ = ekf.update(X[tj], P[tj], z, R, H_GROUP, residual=_RESIDUAL_PSI)
        axis_update(X, P, tj[c.axis_rows], c.axis, c.axis_var)
    n = len(X)
    if n and np.any(table.yaw_rate_prior_sigma > 0):
        no_heading = np.ones(n, dtype=bool)
        no_heading[[j for _, j in assoc.camera_track]] = False
        no_heading[[j for _, _, j in assoc.groups]] = False
        sig = table.yaw_rate_prior_sigma[cls]
        tj = np.flatnonzero(no_heading & (sig > 0))
        if tj.size:
            X[tj], P[tj], _, _ = ekf.update(
                X[tj], P[tj], np.zeros((tj.size, 1)), (sig[tj] ** 2)[:, None, None], H_OMEGA
            )
    if n:
        X[:, IPSI] = wrap_angle(X[:, IPSI])
        normalise_reverse(X, P, config.reverse_speed_threshold)
        bound_yaw_rate(X, cls, table)
    return UpdateResult(X, P, streak, agree, flipped_total, anchored)
