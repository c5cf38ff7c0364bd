"""Costs and gates of one frame's three association stages (section II-C of the paper).

* LiDAR-track: squared Mahalanobis distance of the cluster to the track's expected centroid
  (its predicted centre plus the surface offset), ``S = P + R`` (:class:`.anchor.LidarTrackNoise`),
  gated at the chi-square quantile ``lidar_gate_prob`` of the track's class.
* Camera-track: squared Mahalanobis distance of ``(x, y)``, ``S = P + R_cam``, gated at
  ``camera_gate`` of the detection's class; optionally capped in plain distance
  (``camera_max_distance``) and class-aware (``class_aware_association`` /
  ``class_mismatch_cost``).
* Tracks whose heading is still unknown (:attr:`.trackset.TrackSet.heading_unknown`) yield to
  the others: their pairs cost :data:`UNKNOWN_HEADING_PENALTY` more in stages 1 and 2 (cost
  and gate together, so what is admissible does not change). Such a track cannot yet say
  where its object goes, so its gate is wide (its velocity is isotropic); without the
  penalty a track born from a fragment of an object takes the object's measurements from
  the object's own track, whose gate is tight because its prediction is good.
* Camera-LiDAR (measurements no track took): squared Euclidean distance between the cluster
  and the detection's expected centroid (its box centre plus the surface offset), gated at
  ``camera_lidar_gate`` of the detection's class.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import ekf
from .anchor import LidarTrackNoise, camera_offsets
from .association import (
    AssociationResult,
    TrackStages,
    mahalanobis_sq,
    pair_stage,
    squared_euclidean,
    track_stages,
)
from .classtable import ClassTable
from .config import TrackerConfig
from .inputs import CameraBatch, LidarBatch

#: Added to the stage-1 and stage-2 costs (and gates) of heading-unknown tracks: more than
#: any admissible cost, so that they only take measurements no other track can.
UNKNOWN_HEADING_PENALTY = 1000.0

__all__ = [
    "UNKNOWN_HEADING_PENALTY",
    "FrameAssociation",
    "associate",
    "lidar_track_costs",
    "camera_track_costs",
    "lidar_camera_stage",
]


@dataclass(frozen=True)
class FrameAssociation:
    """The four sets of one frame and the camera boxes' expected LiDAR offsets.

    Attributes
    ----------
    sets : AssociationResult
    camera_offset : ndarray, shape (W, 2)
        Expected offset of each detection's LiDAR centroid from its box centre [m]; zero
        except for the detections left for stage 3 (the only ones a birth can use).
    camera_offset_cov : ndarray, shape (W, 2, 2)
        Its covariance [m^2].
    """

    sets: AssociationResult
    camera_offset: np.ndarray
    camera_offset_cov: np.ndarray


def lidar_track_costs(
    lid: LidarBatch, X: np.ndarray, P: np.ndarray, off_t: np.ndarray | None,
    noise: LidarTrackNoise | None,
) -> np.ndarray:
    """(M, N) squared Mahalanobis distances of the clusters to the tracks' expected centroids
    (box-centre clusters, ``reference="centre"``, to the centres themselves)."""
    m, n = len(lid), X.shape[0]
    if not (m and n):
        return np.zeros((m, n))
    pos, S = X[:, :2], noise.innovation_cov(P[:, :2, :2])
    d = mahalanobis_sq(lid.pos, pos + off_t, S)
    centre = ~lid.surface
    if centre.any():
        d[centre] = mahalanobis_sq(lid.pos[centre], pos, S[centre] if S.ndim == 4 else S)
    return d


def camera_track_costs(
    cam: CameraBatch, X: np.ndarray, P: np.ndarray, cls: np.ndarray, table: ClassTable,
    config: TrackerConfig,
) -> tuple[np.ndarray, np.ndarray]:
    """(W, N) camera-track costs and their (W, 1) or (W, N) gates."""
    w, n = len(cam), X.shape[0]
    gate = table.camera_gate[cam.cls][:, None]
    if not (w and n):
        return np.zeros((w, n)), gate
    pos, Ppos = X[:, :2], P[:, :2, :2]
    k = ekf.compiled()
    if k is not None and X.flags.writeable == P.flags.writeable and cam.pos.flags.writeable \
            and cam.R.flags.writeable:
        d = k.mahalanobis_pairs(cam.pos, pos, Ppos, cam.R[:, :2, :2])
    else:
        d = mahalanobis_sq(cam.pos, pos, Ppos, cam.R[:, :2, :2])
    cap = table.camera_max_distance[cam.cls][:, None]  # (w, 1), 0 = no cap
    if table.any_camera_max_distance and np.any(cap > 0):
        dist = np.linalg.norm(cam.pos[:, None, :] - pos[None, :, :], axis=-1)
        d = np.where((cap > 0) & (dist > cap), np.inf, d)
    if config.class_aware_association:
        d = np.where(cam.cls[:, None] == cls[None, :], d, np.inf)
    elif config.class_mismatch_cost > 0:
        # a cost, not a gate: cost and gate move together, so admissibility stays
        # d <= gate while a same-class detection wins a contest
        extra = np.where(cam.cls[:, None] == cls[None, :], 0.0, config.class_mismatch_cost)
        d, gate = d + extra, gate + extra
    return d, gate


def lidar_camera_stage(
    stages: TrackStages,
    lid: LidarBatch,
    cam: CameraBatch,
    table: ClassTable,
    origin: np.ndarray,
    use_surface: bool,
    gate_growth: np.ndarray | None = None,
) -> FrameAssociation:
    """Stage 3 on the measurements no track took, and the four sets.

    ``gate_growth`` (W,) [m], optional, widens the gate's radius per detection:
    ``d^2 <= (sqrt(camera_lidar_gate) + growth)^2`` (for a cluster and a detection taken at
    different times, see :mod:`.stream`); the paper's gate is ``growth = 0``.
    """
    rows, cols = stages.free_lidar, stages.free_camera
    off_c, R_off_c = np.zeros((len(cam), 2)), np.zeros((len(cam), 2, 2))
    if not (rows.size and cols.size):
        return FrameAssociation(pair_stage(stages, np.zeros((0, 0)), 0.0), off_c, R_off_c)
    if use_surface:
        off_c[cols], R_off_c[cols] = camera_offsets(cam, cols, table, origin)
    d = squared_euclidean(lid.pos[rows], cam.pos[cols] + off_c[cols])
    centre = ~lid.surface[rows]
    if centre.any():  # box-centre clusters against the detections' centres
        d[centre] = squared_euclidean(lid.pos[rows[centre]], cam.pos[cols])
    gate = table.camera_lidar_gate[cam.cls[cols]][None, :]
    if gate_growth is not None:
        gate = (np.sqrt(gate) + gate_growth[cols][None, :]) ** 2
    return FrameAssociation(pair_stage(stages, d, gate), off_c, R_off_c)


def associate(
    lid: LidarBatch,
    cam: CameraBatch,
    X: np.ndarray,
    P: np.ndarray,
    cls: np.ndarray,
    off_t: np.ndarray | None,
    noise: LidarTrackNoise | None,
    table: ClassTable,
    config: TrackerConfig,
    use_surface: bool,
    heading_unknown: np.ndarray | None = None,
) -> FrameAssociation:
    """All three stages for one frame of predicted tracks ``X, P`` of classes ``cls``
    (``heading_unknown`` (N,) bool: the tracks that yield, see the module docstring)."""
    d_lt = lidar_track_costs(lid, X, P, off_t, noise)
    d_ct, gate_ct = camera_track_costs(cam, X, P, cls, table, config)
    gate_lt = table.lidar_gate[cls][None, :]
    if heading_unknown is not None and heading_unknown.any():
        extra = np.where(heading_unknown, UNKNOWN_HEADING_PENALTY, 0.0)[None, :]
        d_lt, gate_lt = d_lt + extra, gate_lt + extra
        d_ct, gate_ct = d_ct + extra, gate_ct + extra
    stages = track_stages(d_lt, gate_lt, d_ct, gate_ct)
    origin = np.asarray(config.lidar_origin, dtype=float)
    return lidar_camera_stage(stages, lid, cam, table, origin, use_surface)
