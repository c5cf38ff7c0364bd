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
from .ekf import update_tracks
from .heading import axis_update, flip_votes, normalise_reverse
from .initiation import predict_unknown, update_unknown
from .inputs import CameraBatch, LidarBatch
from .measurement import UNKNOWN_HEADING_STD, group_noise
from .motion import IOMEGA, IPSI, IX, IY, predict_terms
from .trackset import TrackSet

__all__ = ["predict", "update", "bound_yaw_rate", "UpdateResult"]

#: Measured state rows: LiDAR (x, y); camera and groups (x, y, psi); the yaw-rate prior.
_XY, _XY_PSI, _OMEGA = np.array([IX, IY]), np.array([IX, IY, IPSI]), np.array([IOMEGA])
_PSI = np.array([IPSI])  # a camera heading alone (``heading_only``)


Velocity = tuple[np.ndarray, np.ndarray, np.ndarray]
"""Cartesian velocities of heading-unknown tracks: ``(u, Cov(u), Cov(p, u))``, shapes (N, 2),
(N, 2, 2), (N, 2, 2) (:mod:`.initiation`)."""


def predict(
    X: np.ndarray,
    P: np.ndarray,
    cls: np.ndarray,
    dt: float,
    ego: EgoMotion,
    table: ClassTable,
    config: TrackerConfig,
    heading_unknown: np.ndarray | None = None,
    velocity: Velocity | None = None,
    noise_scale: float = 1.0,
) -> tuple[np.ndarray, np.ndarray, Velocity | None]:
    """All tracks predicted over ``dt`` [s] with the ego's motion ``ego`` over that interval.

    ``x^- = f(x, u)``, ``P^- = F P F^T + Q`` (:func:`.motion.predict_terms`; ``Q`` from the
    class's acceleration noise plus the ego-speed noise of ``config``). Tracks whose heading is
    still unknown (``heading_unknown``, (N,) bool) are predicted with their Cartesian
    ``velocity`` instead (:func:`.initiation.predict_unknown`). ``noise_scale`` multiplies
    every process-noise standard deviation (``Q`` times its square; :class:`.StreamTracker`
    scales ``Q`` with the step's length). Returns new arrays.
    """
    su = (config.ego_sigma_v, config.ego_sigma_vy, config.ego_sigma_omega)
    sigma_accel, sigma_yaw = table.sigma_accel, table.sigma_yaw_accel
    if noise_scale != 1.0:
        su = tuple(s * noise_scale for s in su)
        sigma_accel, sigma_yaw = sigma_accel * noise_scale, sigma_yaw * noise_scale
    k = ekf.compiled()
    if k is not None:
        Xp, Pp = k.predict_ctrv(
            X, P, dt, ego.v, ego.vy, ego.omega, sigma_accel[cls],
            sigma_yaw[cls], np.array(su), table.max_yaw_rate[cls],
        )
    else:
        fx, F, Q = predict_terms(
            X, dt, ego.v, ego.vy, ego.omega, sigma_accel[cls], sigma_yaw[cls], su,
        )
        Xp, Pp = ekf.predict(fx, P, F, Q)
        Xp[:, IPSI] = wrap_angle(Xp[:, IPSI])
        bound_yaw_rate(Xp, cls, table)
    if heading_unknown is not None and velocity is not None and heading_unknown.any():
        rows = heading_unknown.nonzero()[0]
        velocity = tuple(a.copy() for a in velocity)  # type: ignore[assignment]
        Xp[rows, :4] = X[rows, :4]  # predicted from the Cartesian state instead
        Pp[rows, :2, :2] = P[rows, :2, :2]
        predict_unknown(Xp, Pp, rows, *velocity, dt, ego, sigma_accel[cls[rows]],
                        table.init_sigma_psi[cls[rows]])  # fmt: skip
        Xp[rows, IPSI] = wrap_angle(Xp[rows, IPSI])
        bound_yaw_rate(Xp, cls, table)
    return Xp, Pp, velocity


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
    heading_unknown : ndarray of bool, shape (N,)
        Tracks whose heading is still unknown after this frame.
    velocity : tuple of ndarray
        The Cartesian velocities of those tracks (:mod:`.initiation`).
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
    heading_unknown: np.ndarray
    velocity: Velocity
    flipped: int
    anchored: int


def update(
    tracks: TrackSet,
    X: np.ndarray,
    P: np.ndarray,
    dims: np.ndarray,
    lid: LidarBatch,
    cam: CameraBatch,
    noise: LidarTrackNoise | None,
    off_t: np.ndarray | None,
    assoc: AssociationResult,
    velocity: Velocity,
    table: ClassTable,
    config: TrackerConfig,
    use_surface: bool,
    heading_only: np.ndarray | None = None,
    heading_recent: np.ndarray | None = None,
) -> UpdateResult:
    """Update every associated track once with the measurement of its set.

    A track whose heading is still unknown (``tracks.heading_unknown``, born from a LiDAR
    cluster alone) and whose measurement brings no precise heading (LiDAR alone, or a camera
    heading std above :data:`.measurement.UNKNOWN_HEADING_STD`) takes only the position, into
    its Cartesian velocity filter (:func:`.initiation.update_unknown`), which ends the
    unknown state once the velocity shows; a precise camera heading is used as usual and
    ends it too.

    Parameters
    ----------
    tracks : TrackSet
        The tracks before the frame (their classes, heading counters and flags).
    X, P : ndarray, shapes (N, 5), (N, 5, 5)
        Their predicted states and covariances.
    dims : ndarray, shape (N, 3)
        Their box dims.
    lid, cam : LidarBatch, CameraBatch
        This frame's measurements.
    noise : LidarTrackNoise or None
        ``R`` of the LiDAR-track pairs (None: the frame has no LiDAR measurement).
    off_t : ndarray, shape (N, 2), or None
        The tracks' expected surface offsets (None likewise).
    assoc : AssociationResult
        The four sets.
    velocity : tuple of ndarray
        The predicted Cartesian velocities of heading-unknown tracks (:func:`predict`).
    table, config, use_surface
        Settings; ``use_surface`` is whether the visible-surface correction applies.
    heading_only : ndarray of bool, shape (N,), optional
        Tracks whose camera-track pair takes only the camera heading, as a group does (the
        stream's groups across stamps, :mod:`.stream`).
    heading_recent : ndarray of bool, shape (N,), optional
        Tracks that had a camera heading shortly before (the stream's groups across stamps):
        like the tracks with one this frame, they get no yaw-rate prior.

    Returns
    -------
    UpdateResult
        New arrays; the inputs are not changed.
    """
    cls = tracks.cls
    X, P = X.copy(), P.copy()
    streak, agree = tracks.flip_streak.copy(), tracks.heading_agree.copy()
    unknown = tracks.heading_unknown.copy()
    any_unknown = bool(unknown.any())
    if any_unknown:  # only the heading-unknown tracks' update changes them
        velocity = tuple(a.copy() for a in velocity)  # type: ignore[assignment]
    flipped_total = 0
    anchored = 0
    if assoc.lidar_track or assoc.groups:
        origin = np.asarray(config.lidar_origin, dtype=float)
        free = frozenset(assoc.unmatched_lidar)  # clusters a track may gather as fragments
    if assoc.lidar_track:
        li, tj = np.array(assoc.lidar_track, dtype=int).T
        c = lidar_centres(X, P, cls, dims, lid, li, tj, off_t, free, table, origin, use_surface)
        free -= c.gathered
        anchored += c.anchored
        R = noise.pairs(li, tj)
        new = unknown[tj]
        if new.any():
            _initiate(X, P, tj[new], c.z[new], R[new], cls, table, unknown, velocity)
        old = ~new
        update_tracks(X, P, tj[old], c.z[old], R[old], _XY, -1)
        axis_update(X, P, tj[c.axis_rows], c.axis, c.axis_var)
    cam_tj = None
    if assoc.camera_track:
        cw, tj = np.array(assoc.camera_track, dtype=int).T
        cam_tj = tj
        var_psi = cam.R[cw, 2, 2]
        alone = None if heading_only is None else heading_only[tj]
        if any_unknown:
            new = unknown[tj] & (var_psi > UNKNOWN_HEADING_STD**2)
            unknown[tj[~new]] = False  # a precise heading fixes it
            if new.any():
                # a heading-only detection has neither a position nor a precise heading to use
                init = new if alone is None else new & ~alone
                _initiate(X, P, tj[init], cam.pos[cw[init]], cam.R[cw[init], :2, :2], cls, table,
                          unknown, velocity)  # fmt: skip
                cw, tj, var_psi = cw[~new], tj[~new], var_psi[~new]
                alone = None if alone is None else alone[~new]
        psi, flipped = flip_votes(cam.psi[cw], var_psi, X, P, tj, cls[tj], streak, agree, table)
        flipped_total += int(flipped.sum())
        z = np.empty((tj.size, 3))
        z[:, :2] = cam.pos[cw]
        z[:, 2] = psi
        if alone is None or not alone.any():
            update_tracks(X, P, tj, z, cam.R[cw], _XY_PSI, 2)
        else:
            both = ~alone
            update_tracks(X, P, tj[both], z[both], cam.R[cw[both]], _XY_PSI, 2)
            update_tracks(X, P, tj[alone], psi[alone, None], cam.R[cw[alone], 2:, 2:], _PSI, 0)
    if assoc.groups:
        li, cw, tj = np.array(assoc.groups, dtype=int).T
        new = unknown[tj] & (cam.R[cw, 2, 2] > UNKNOWN_HEADING_STD**2)
        unknown[tj[~new]] = False  # a precise heading fixes it
        old = (~new).nonzero()[0]
        psi, flipped = flip_votes(
            cam.psi[cw[old]], cam.R[cw[old], 2, 2], X, P, tj[old], cls[tj[old]], streak, agree,
            table,
        )
        flipped_total += int(flipped.sum())
        c = lidar_centres(X, P, cls, dims, lid, li, tj, off_t, free, table, origin, use_surface)
        anchored += c.anchored
        R_l = noise.pairs(li, tj)
        if new.any():
            _initiate(X, P, tj[new], c.z[new], R_l[new], cls, table, unknown, velocity)
        z = np.column_stack([c.z[old], psi])
        R = group_noise(R_l[old], cam.R[cw[old]])
        update_tracks(X, P, tj[old], z, R, _XY_PSI, 2)
        axis_update(X, P, tj[c.axis_rows], c.axis, c.axis_var)
    n = len(X)
    if n and table.any_yaw_rate_prior:
        no_heading = np.ones(n, dtype=bool) if heading_recent is None else ~heading_recent
        if cam_tj is not None:
            no_heading[cam_tj] = False
        if assoc.groups:
            no_heading[[j for _, _, j in assoc.groups]] = False
        sig = table.yaw_rate_prior_sigma[cls]
        tj = (no_heading & (sig > 0)).nonzero()[0]
        if tj.size:
            update_tracks(X, P, tj, np.zeros((tj.size, 1)), (sig[tj] ** 2)[:, None, None],
                          _OMEGA, -1)  # fmt: skip
    if n:
        X[:, IPSI] = wrap_angle(X[:, IPSI])
        normalise_reverse(X, P, config.reverse_speed_threshold)
        bound_yaw_rate(X, cls, table)
    return UpdateResult(X, P, streak, agree, unknown, velocity, flipped_total, anchored)


def _initiate(
    X: np.ndarray, P: np.ndarray, rows: np.ndarray, z: np.ndarray, R: np.ndarray,
    cls: np.ndarray, table: ClassTable, unknown: np.ndarray, velocity: Velocity,
) -> None:
    """:func:`.initiation.update_unknown` on ``rows`` (in place), clearing their ``unknown``
    flag where the velocity now shows a heading."""
    fixed = update_unknown(X, P, rows, z, R, *velocity, table.init_sigma_psi[cls[rows]])
    unknown[rows[fixed]] = False
