"""Births (section II-E): where new tracks come from, one function per mode.

* ``fused`` (the paper): a camera-LiDAR pair of stage 3 -- position from the cluster (moved
  to the box centre, anchored on its faces where it carries points), heading and class from
  the detection (:func:`fused_births`).
* ``camera``: an unmatched detection (:func:`camera_births`).
* ``lidar``: an unmatched cluster that is not a fragment inside some track's gate, with the
  default class and an unknown heading (:func:`lidar_births`).

The mode's function is chosen once (:data:`BIRTHS`). Every function returns
:class:`Birth` candidates; :func:`admit` then applies the exclusion radius
(``birth_exclusion_radius``: no track is started that close to an existing one or to an
earlier birth of the same frame), and :func:`new_tracks` turns the survivors into tracks.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..geometry import wrap_angle
from . import ekf
from .association import AssociationResult
from .attributes import absorb_detections
from .classtable import ClassTable
from .heading import axis_update
from .inputs import CameraBatch, LidarBatch
from .management import initial_status
from .measurement import (
    UNKNOWN_HEADING_STD,
    anchored_surface_fit,
    axis_nearest,
    cluster_axis,
    lidar_noise,
    surface_offset_moments,
)
from .motion import IPSI, STATE_DIM
from .trackset import UPDATE_KINDS, TrackSet

__all__ = [
    "Birth",
    "BirthContext",
    "BIRTHS",
    "fused_births",
    "camera_births",
    "lidar_births",
    "admit",
    "new_tracks",
]


@dataclass(frozen=True)
class Birth:
    """A candidate track.

    Attributes
    ----------
    state : ndarray, shape (5,)
    cov : ndarray, shape (5, 5)
    cls : int
        Class index.
    lidar_index, camera_index : int
        The measurements it comes from, -1 for none.
    heading_measured : bool
        Whether a sensor measured its heading (False for a LiDAR cluster alone: the track
        then starts with a Cartesian velocity, :mod:`.initiation`).
    """

    state: np.ndarray
    cov: np.ndarray
    cls: int
    lidar_index: int
    camera_index: int
    heading_measured: bool = True


@dataclass(frozen=True)
class BirthContext:
    """What the birth functions need besides the measurements.

    Attributes
    ----------
    table : ClassTable
    use_surface : bool
        Whether the visible-surface correction applies.
    origin : ndarray, shape (2,)
        LiDAR position in the ego frame [m].
    default_class : int
        Class of tracks born in ``lidar`` mode.
    """

    table: ClassTable
    use_surface: bool
    origin: np.ndarray
    default_class: int


def fused_births(
    lid: LidarBatch,
    cam: CameraBatch,
    assoc: AssociationResult,
    cam_offset: np.ndarray,
    cam_offset_cov: np.ndarray,
    ctx: BirthContext,
) -> list[Birth]:
    """Candidates from the camera-LiDAR pairs of stage 3 (``assoc.lidar_camera``).

    A pair starts a track when the detection's score reaches its class's ``birth_min_score``
    and the cluster is not too small for the class (``birth_min_extent``, :func:`too_small`).
    Position: the cluster's, minus the detection box's expected surface offset
    ``cam_offset`` (or anchored on the faces, see :mod:`.anchor`), with the LiDAR ``R`` plus
    the offset's covariance; heading: the camera's (:func:`birth_heading`); where the faces
    give an axis (``lidar_axis_sigma``), it is fused in.
    """
    table = ctx.table
    out: list[Birth] = []
    for i, w in assoc.lidar_camera:
        k = int(cam.cls[w])
        if cam.score[w] < table.birth_min_score[k] or too_small(lid, cam, i, w, table):
            continue
        R_pos = lid.cov[i] if lid.has_cov[i] else lidar_noise(table.lidar_sigma[[k]])[0]
        surface = bool(lid.surface[i])
        off = cam_offset[w] if surface else np.zeros(2)
        R_off = cam_offset_cov[w] if surface else np.zeros((2, 2))
        axis = None
        psi, var_psi = birth_heading(lid, cam, i, w, k, table)
        if (
            ctx.use_surface and surface and table.lidar_face_anchor[k]
            and table.lidar_surface_offset[k] > 0 and lid.points[i] is not None
        ):
            fit = anchored_surface_fit(
                [lid.points[i]], lid.pos[i][None], np.array([psi]),
                np.array([math.sqrt(var_psi)]), cam.dims[w, 0][None],
                cam.dims[w, 1][None], ctx.origin, cam_offset[w][None],
            )
            off = fit.offset[0]
            if table.lidar_axis_sigma[k] > 0 and np.isfinite(fit.axis[0]):
                axis = (fit.axis[:1], fit.axis_var[:1] + table.lidar_axis_sigma[k] ** 2)
        centre = lid.pos[i] - off
        state = np.array([centre[0], centre[1], psi, 0.0, 0.0])
        cov = birth_cov(R_pos + R_off, var_psi, k, table)
        if axis is not None:  # the camera heading and the faces' axis, fused
            X1, P1 = state[None], cov[None]
            axis_update(X1, P1, np.zeros(1, dtype=int), *axis)
            state, cov = X1[0], P1[0]
            state[IPSI] = wrap_angle(state[IPSI])
        out.append(Birth(state, cov, k, int(i), int(w)))
    return out


def camera_births(
    lid: LidarBatch,
    cam: CameraBatch,
    assoc: AssociationResult,
    cam_offset: np.ndarray,
    cam_offset_cov: np.ndarray,
    ctx: BirthContext,
) -> list[Birth]:
    """Candidates from the unmatched detections whose score reaches ``birth_min_score``:
    the detection's ``(x, y, psi)`` and its covariance."""
    table = ctx.table
    out: list[Birth] = []
    for w in assoc.unmatched_camera:
        k = int(cam.cls[w])
        if cam.score[w] < table.birth_min_score[k]:
            continue
        state = np.array([cam.pos[w, 0], cam.pos[w, 1], cam.psi[w], 0.0, 0.0])
        cov = birth_cov(cam.R[w, :2, :2], cam.R[w, 2, 2], k, table)
        cov[:2, 2] = cov[2, :2] = cam.R[w, :2, 2]
        out.append(Birth(state, cov, k, -1, int(w)))
    return out


def lidar_births(
    lid: LidarBatch,
    cam: CameraBatch,
    assoc: AssociationResult,
    cam_offset: np.ndarray,
    cam_offset_cov: np.ndarray,
    ctx: BirthContext,
) -> list[Birth]:
    """Candidates from the unmatched clusters that are not fragments (``extra_lidar``): the
    default class, heading 0 with std ``init_sigma_psi``; with the surface correction on, the
    offset averaged over all headings of the default box."""
    table, k = ctx.table, ctx.default_class
    extra = set(assoc.extra_lidar)
    out: list[Birth] = []
    for i in assoc.unmatched_lidar:
        if i in extra:
            continue
        R_pos = lid.cov[i] if lid.has_cov[i] else lidar_noise(table.lidar_sigma[[k]])[0]
        var_psi = table.init_sigma[k, 0] ** 2
        centre = lid.pos[i]
        if ctx.use_surface and lid.surface[i]:  # heading unknown: averaged over all headings
            L, W = table.default_dims[k, 0], table.default_dims[k, 1]
            off, R_off = surface_offset_moments(
                centre - ctx.origin, np.zeros(1), np.full(1, var_psi),
                np.full(1, L), np.full(1, W), table.lidar_surface_offset[[k]],
                table.lidar_surface_sigma[[k]],
            )
            centre, R_pos = centre - off[0], R_pos + R_off[0]
        state = np.array([centre[0], centre[1], 0.0, 0.0, 0.0])
        cov = birth_cov(R_pos, var_psi, k, table)
        out.append(Birth(state, cov, k, int(i), -1, heading_measured=False))
    return out


BirthFunction = Callable[
    [LidarBatch, CameraBatch, AssociationResult, np.ndarray, np.ndarray, BirthContext],
    list[Birth],
]
#: The birth function of each tracker mode.
BIRTHS: dict[str, BirthFunction] = {
    "fused": fused_births,
    "camera": camera_births,
    "lidar": lidar_births,
}


def too_small(lid: LidarBatch, cam: CameraBatch, i: int, w: int, table: ClassTable) -> bool:
    """Whether cluster ``i`` is too small for detection ``w`` to start a track
    (``birth_min_extent`` of the detection's class); never where it carries no points.

    Checked on the pairs stage 3 made, not inside it: making small clusters inadmissible
    there lets a far detection pair with another wrong cluster on its ray instead
    (``docs/decisions.md#birth_min_extent``).
    """
    frac, pts = table.birth_min_extent[int(cam.cls[w])], lid.points[i]
    if frac <= 0 or pts is None:
        return False
    extent = float(np.ptp(pts, axis=0).max())
    return extent < frac * float(min(cam.dims[w, 0], cam.dims[w, 1]))


def birth_heading(
    lid: LidarBatch, cam: CameraBatch, i: int, w: int, k: int, table: ClassTable
) -> tuple[float, float]:
    """Heading and its variance for a track born from cluster ``i`` and detection ``w``.

    The camera's, unless its std exceeds :data:`.measurement.UNKNOWN_HEADING_STD` and
    ``birth_axis_sigma`` of class ``k`` is on: then the cluster's long axis
    (:func:`.measurement.cluster_axis`), turned to the side of the camera's heading, with std
    ``birth_axis_sigma``.
    """
    psi, var = float(cam.psi[w]), float(cam.R[w, 2, 2])
    sigma = table.birth_axis_sigma[k]
    pts = lid.points[i]
    if sigma <= 0 or var <= UNKNOWN_HEADING_STD**2 or pts is None:
        return psi, var
    axis = cluster_axis(pts, float(cam.dims[w, 0]))
    if not math.isfinite(axis):
        return psi, var
    return float(wrap_angle(axis_nearest(axis, psi))), float(sigma) ** 2


def birth_cov(R_pos: np.ndarray, var_psi: float, k: int, table: ClassTable) -> np.ndarray:
    """(5, 5) birth covariance: ``R_pos`` (2, 2), ``var_psi``, and the class's initial
    speed and yaw-rate variances."""
    cov = np.zeros((STATE_DIM, STATE_DIM))
    cov[:2, :2] = R_pos
    cov[2, 2] = var_psi
    cov[3, 3] = table.init_sigma[k, 1] ** 2
    cov[4, 4] = table.init_sigma[k, 2] ** 2
    return ekf.symmetrize(cov)


def admit(candidates: list[Birth], taken: np.ndarray, table: ClassTable) -> list[Birth]:
    """The candidates farther than their class's ``birth_exclusion_radius`` from every
    position in ``taken`` (M, 2) and from every earlier admitted candidate."""
    out: list[Birth] = []
    for b in candidates:
        radius = table.birth_exclusion_radius[b.cls]
        if radius > 0.0 and len(taken):
            if np.min(np.hypot(*(taken - b.state[:2]).T)) < radius:
                continue
        taken = np.vstack([taken, b.state[:2]])
        out.append(b)
    return out


def new_tracks(
    births: list[Birth],
    first_id: int,
    cam: CameraBatch,
    table: ClassTable,
    smoothing: float,
    vote_class: bool,
    fresh: bool = False,
) -> TrackSet:
    """Tentative tracks (ids from ``first_id``) from admitted births; a birth's detection
    gives the first class votes and attributes, and its heading counts as an agreeing vote if
    it was precise enough (``heading_vote_max_std``). ``fresh``: born inside a management
    cycle that is still open (the birth is that cycle's hit)."""
    n = len(births)
    if n == 0:
        return _no_tracks(table.history_length, len(table.names))
    cls = np.array([b.cls for b in births], dtype=int)
    w = np.array([b.camera_index for b in births], dtype=int)
    agree = np.zeros(n, dtype=int)
    votes = np.zeros((n, len(table.names)))
    dims = np.full((n, 3), np.nan)
    height = np.full(n, np.nan)
    score = np.ones(n)
    box2d = np.full((n, 4), np.nan)
    rows = (w >= 0).nonzero()[0]
    if rows.size:
        agree[rows] = cam.R[w[rows], 2, 2] <= table.vote_max_var[cls[rows]]
        absorb_detections(
            rows, w[rows], cls, votes, dims, height, score, box2d, cam, table, smoothing,
            vote_class, first=True,
        )
    history = np.zeros((n, table.history_length), dtype=bool)
    history[:, -1] = True
    return TrackSet(
        ids=np.arange(first_id, first_id + n),
        cls=cls,
        X=np.array([b.state for b in births], dtype=float),
        P=np.array([b.cov for b in births], dtype=float),
        status=initial_status(cls, table),
        age=np.zeros(n, dtype=int),
        hits=np.ones(n, dtype=int),
        history=history,
        dims=dims,
        z=height,
        score=score,
        box2d=box2d,
        votes=votes,
        flip_streak=np.zeros(n, dtype=int),
        heading_agree=agree,
        heading_unknown=np.array([not b.heading_measured for b in births], dtype=bool),
        velocity=np.zeros((n, 2)),
        velocity_cov=(table.init_sigma_v[cls] ** 2)[:, None, None] * np.eye(2)[None],
        velocity_cross=np.zeros((n, 2, 2)),
        last_update=np.full(n, UPDATE_KINDS.index("birth")),
        lidar_index=np.array([b.lidar_index for b in births], dtype=int),
        camera_index=w,
        cycle_hit=np.zeros(n, dtype=bool),
        fresh=np.full(n, fresh),
    )


_NO_TRACKS: dict[tuple[int, int], TrackSet] = {}


def _no_tracks(history_length: int, n_classes: int) -> TrackSet:
    """One shared empty :class:`TrackSet` per shape, its arrays read-only (most frames start no
    track, and building the 24 empty arrays each time was a measurable part of a step)."""
    key = (history_length, n_classes)
    if key not in _NO_TRACKS:
        tracks = TrackSet.empty(history_length, n_classes)
        for a in tracks.__dict__.values():
            a.flags.writeable = False
        _NO_TRACKS[key] = tracks
    return _NO_TRACKS[key]
