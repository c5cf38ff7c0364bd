"""The multi-object tracker: predict, associate, update, manage (Fig. 1 of the paper).

:meth:`Tracker.step` runs one frame:

1. **Validate** every input (see *Bad input* below) before touching any state.
2. **Predict** all tracks with the ego-frame CTRV model over ``T_s = t - t_prev`` (the first
   call only starts the clock).
3. **Associate** with the three gated stages of :mod:`.association` (only the stage of the
   active sensor in single-modality modes).
4. **Update** each matched track once, with the measurement vector of its set (LiDAR
   ``(x, y)``, camera ``(x, y, psi)``, or group ``(x_lidar, y_lidar, psi_cam)``); camera headings
   are flip-corrected first (:func:`.measurement.resolve_heading_flip`).
5. **Manage**: start tentative tracks (fused: camera-LiDAR pairs; camera / lidar mode: that
   sensor's unmatched measurements), apply the M/N rules, drop deleted tracks.

Two additions to the paper, both per-class settings that can be switched off:

* *LiDAR visible-surface correction* (``lidar_surface_offset``): a cluster centroid lies on the
  faces the LiDAR sees, up to ``l/2`` from the box centre the state describes. Where the box is
  known (track or detection class and dims, so not in ``lidar`` mode) the expected offset
  (:func:`.measurement.surface_offset_moments`) is subtracted from the centroid, in the gate,
  the update and for births, and its uncertainty is added to ``R``. Where the cluster also
  carries its points (``LidarMeasurement.points_xy``) and the class is box-shaped
  (``lidar_face_anchor``), the update and the birth instead place the box on the faces the
  points show (:func:`.measurement.anchored_surface_offsets`; the update first gathers the
  unmatched fragments that lie inside the track's box): the heading-based offset is biased
  short by a few tenths of a metre for a car seen square-on, the commonest view.
* *Birth exclusion* (``birth_exclusion_radius``): no track is started within that distance of
  an existing one, so an over-segmented object or a duplicate detection does not become a
  second track (the paper ignores extra clusters only when a track takes one of them).

Options beyond the paper, off by default unless said: ``class_mismatch_cost`` adds a cost to
camera-track pairs of different classes (a soft class-aware association);
``lidar_axis_sigma`` turns the faces' direction that the anchoring finds into a heading
measurement (modulo pi), at birth and in every anchored update; ``birth_axis_sigma`` (on for
cyclists) gives a track born from a detection whose heading the camera does not know the
cluster's long axis as heading; ``birth_min_extent`` refuses births from clusters too small
for the detection's class; ``camera_max_distance`` caps the plain distance of camera-track
pairs, which the Mahalanobis gate alone leaves unbounded for a detection with a huge
covariance.

All tracks are processed as stacked arrays, so the cost per frame is a handful of vectorised
numpy calls plus three small assignment problems.

Bad input
---------
Each of these raises ``ValueError`` naming the field and the value, and leaves the tracker
exactly as it was (the frame is rejected as a whole, nothing is half-applied): ``t`` not a
finite number or not increasing; ``ego`` not an :class:`EgoMotion` or not finite; ``lidar`` /
``camera`` not sequences of :class:`LidarMeasurement` / :class:`CameraMeasurement`; a
measurement with a non-finite value (``z`` and ``box2d`` included) or a covariance of the wrong
shape, non-finite, asymmetric or not positive definite; a measurement position farther than
:data:`MAX_POSITION` (100 km) from the ego along x or y (finite, but no sensor sees it, and its
range-dependent ``R`` or the ego-turn terms of ``Q`` would overflow to inf, leaving a track that
breaks every later frame); a camera class not in the config; a ``t`` / ``ego`` so extreme that the
prediction overflows (the frame is rejected after the predict, before anything is committed);
a returned track whose attribute the caller rebound to something the tracker cannot read back
(an unknown class, a NaN or misshapen state or covariance, a status that is not a
:class:`TrackStatus`, ...; also refused by :meth:`Tracker.mark_seen`; every frame is refused
until the attribute is restored or :meth:`Tracker.reset` is called).
**Rule for one bad measurement in a frame: the whole frame is rejected** (the caller may drop it
and call again with the same ``t``), so no track state can ever become NaN. The measurement
dataclasses already refuse non-finite values when built; the tracker checks again because
arrays can be mutated and objects can be built around their checks.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.stats import chi2

from .._validate import finite_float
from ..geometry import wrap_angle
from ..types import (
    CameraMeasurement,
    EgoMotion,
    LidarMeasurement,
    Track,
    TrackStatus,
    check_points_xy,
)
from . import ekf
from .association import (
    AssociationResult,
    mahalanobis_sq,
    squared_euclidean,
    three_stage_association,
)
from .config import TrackerConfig
from .management import next_status
from .measurement import (
    H_CAMERA,
    H_GROUP,
    H_LIDAR,
    UNKNOWN_HEADING_STD,
    anchored_surface_fit,
    axis_nearest,
    camera_noise,
    cluster_axis,
    group_noise,
    lidar_noise,
    resolve_heading_flip,
    surface_offset_moments,
)
from .motion import (
    IOMEGA,
    IPSI,
    IV,
    STATE_DIM,
    predict_terms,
)

__all__ = ["Tracker", "FrameReport", "MAX_POSITION"]

logger = logging.getLogger(__name__)

#: Largest accepted ``|x|`` or ``|y|`` of a measurement [m]. Far beyond any sensor's range; it
#: only keeps the range-dependent camera ``R`` and the ``Q`` terms (which grow with position)
#: finite, so an absurd but finite value is a ValueError instead of a track that overflows.
MAX_POSITION = 1.0e5

_RESIDUAL_PSI = ekf.angle_residual([2])
#: How far [m] outside a track's predicted box an unmatched cluster's centroid may lie and
#: still count as a fragment of it (prediction error plus LiDAR noise).
_FRAGMENT_MARGIN = 0.5
H_OMEGA = np.eye(STATE_DIM)[[IOMEGA]]  # (1, 5): the yaw-rate pseudo-measurement
H_PSI = np.eye(STATE_DIM)[[IPSI]]  # (1, 5): the LiDAR faces' axis as a heading measurement
_RESIDUAL_AXIS = ekf.angle_residual([0])
#: Innovation gate (squared, 1 dof; 99.7 %) of the LiDAR axis heading: a worse one is skipped.
_AXIS_GATE = 9.0


@dataclass
class _LidarFrame:
    pos: np.ndarray  # (M, 2)
    cov: np.ndarray  # (M, 2, 2), valid where has_cov
    has_cov: np.ndarray  # (M,) bool
    points: list[np.ndarray | None]  # (K, 2) cluster points, where given


@dataclass
class _CameraFrame:
    meas: Sequence[CameraMeasurement]
    pos: np.ndarray  # (W, 2)
    psi: np.ndarray  # (W,)
    cls: np.ndarray  # (W,) int class index
    score: np.ndarray  # (W,)
    R: np.ndarray  # (W, 3, 3)
    dims: np.ndarray  # (W, 3): detection dims, else the class default


class _LidarTrackNoise:
    """``R`` of LiDAR cluster ``i`` against track ``j``, without building an (M, N) stack.

    ``R_ij`` is the cluster's own covariance when it has one, else the track class's, plus the
    track's visible-surface offset covariance.
    """

    def __init__(self, lid: _LidarFrame, R_class: np.ndarray, R_offset: np.ndarray) -> None:
        self.lid = lid
        self.R_track = R_class + R_offset  # (N, 2, 2)
        self.R_offset = R_offset

    def innovation_cov(self, P_pos: np.ndarray) -> np.ndarray:
        """``S_ij = P_j + R_ij``: shape (N, 2, 2) if no cluster has its own covariance."""
        S = P_pos + self.R_track
        has = self.lid.has_cov
        if not has.any():
            return S
        S = np.broadcast_to(S, (has.shape[0],) + S.shape).copy()
        S[has] = (P_pos + self.R_offset)[None] + self.lid.cov[has][:, None]
        return S

    def pairs(self, li: np.ndarray, tj: np.ndarray) -> np.ndarray:
        """``R`` for the pairs ``(li[k], tj[k])``, shape (K, 2, 2)."""
        R = self.R_track[tj]
        has = self.lid.has_cov[li]
        if has.any():
            R[has] = self.lid.cov[li[has]] + self.R_offset[tj[has]]
        return R


@dataclass
class FrameReport:
    """What happened in the last :meth:`Tracker.step` (for logging and debugging).

    Attributes
    ----------
    t : float
        Frame time [s].
    dt : float
        ``T_s`` used for the prediction [s] (0 on the first frame).
    association : AssociationResult
        The four sets, in indices of this frame's measurement lists and of ``track_ids``.
    births : list of int
        Ids of tracks started this frame.
    deleted : list of int
        Ids of tracks deleted this frame.
    flipped : int
        Number of camera headings turned by pi (flip handling). A heading used as measured
        because the track itself was turned (``heading_flip_votes``) is not counted.
    track_ids : list of int
        Ids of the tracks alive at the start of the frame, in the order the association's
        track indices refer to.
    anchored : int
        Number of LiDAR updates whose box was anchored on the cluster's faces
        (``lidar_face_anchor``); the others used the heading-based offset.
    """

    t: float
    dt: float
    association: AssociationResult
    births: list[int]
    deleted: list[int]
    flipped: int
    track_ids: list[int]
    anchored: int = 0


class Tracker:
    """Camera-LiDAR fusion tracker (Pieroni et al.), ego-frame CTRV EKF per track.

    Parameters
    ----------
    config : TrackerConfig, optional
        Settings; ``TrackerConfig()`` by default.

    Examples
    --------
    >>> from fusionmot import Tracker, EgoMotion, LidarMeasurement, CameraMeasurement
    >>> tracker = Tracker()
    >>> tracks = tracker.step(0.0, EgoMotion(v=8.0, omega=0.0),
    ...                       lidar=[LidarMeasurement(12.0, -1.5)],
    ...                       camera=[CameraMeasurement(12.3, -1.4, 0.1, "car", 0.9)])
    >>> len(tracker.tracks), len(tracks)   # one tentative track, none confirmed yet
    (1, 0)
    """

    def __init__(self, config: TrackerConfig | None = None) -> None:
        if config is None:
            config = TrackerConfig()
        if not isinstance(config, TrackerConfig):
            raise ValueError(f"config must be a TrackerConfig, got {type(config).__name__}")
        self.config = config
        self._class_index = {c: k for k, c in enumerate(config.classes)}
        params = [config.params(c) for c in config.classes]

        def arr(name: str) -> np.ndarray:
            return np.array([getattr(p, name) for p in params], dtype=float)

        self._sigma_accel = arr("sigma_accel")
        self._sigma_yaw_accel = arr("sigma_yaw_accel")
        self._lidar_sigma = arr("lidar_sigma")
        self._cam_depth = np.array([p.camera_sigma_depth for p in params], dtype=float)
        self._cam_lateral = np.array([p.camera_sigma_lateral for p in params], dtype=float)
        self._cam_sigma_psi = arr("camera_sigma_psi")
        self._lidar_gate = chi2.ppf(arr("lidar_gate_prob"), df=2)
        self._camera_gate = arr("camera_gate")
        self._camera_max_distance = arr("camera_max_distance")
        self._camera_lidar_gate = arr("camera_lidar_gate")
        self._init_sigma = np.stack(
            [arr("init_sigma_psi"), arr("init_sigma_v"), arr("init_sigma_omega")], axis=1
        )
        self._birth_min_score = arr("birth_min_score")
        self._birth_exclusion = arr("birth_exclusion_radius")
        self._flip_enabled = np.array([p.heading_flip for p in params], dtype=bool)
        self._flip_threshold = arr("heading_flip_threshold")
        self._flip_votes = np.array([p.heading_flip_votes for p in params], dtype=int)
        self._vote_max_var = arr("heading_vote_max_std") ** 2
        self._mn = [
            (p.confirm_hits, p.confirm_window, p.delete_hits, p.delete_window) for p in params
        ]
        # the M/N rules read at most the first N_c (tentative) or last N_e frames of a history,
        # over every class a track may switch to: keep only that many
        self._history_length = max(max(n_c, n_e) for _, n_c, _, n_e in self._mn)
        self._default_dims = np.array([p.default_dims for p in params], dtype=float)
        self._default_dims_tuples = [tuple(p.default_dims) for p in params]
        self._surface_scale = arr("lidar_surface_offset")
        self._surface_sigma = arr("lidar_surface_sigma")
        self._face_anchor = np.array([p.lidar_face_anchor for p in params], dtype=bool)
        self._axis_sigma = arr("lidar_axis_sigma")
        self._birth_axis_sigma = arr("birth_axis_sigma")
        self._birth_min_extent = arr("birth_min_extent")
        self._max_yaw_rate = arr("max_yaw_rate")
        self._yaw_prior_sigma = arr("yaw_rate_prior_sigma")
        # the correction needs the object's box, which only the camera's class gives
        self._use_surface = (
            config.mode != "lidar" or config.lidar_mode_surface_correction
        ) and bool(np.any(self._surface_scale > 0))
        self._lidar_origin = np.array(config.lidar_origin, dtype=float)
        self.reset()

    # ------------------------------------------------------------------ public API
    def reset(self) -> None:
        """Forget all tracks and the clock; ids start again from 1."""
        self._tracks: list[Track] = []
        self._next_id = 1
        self._t: float | None = None
        self.last_report: FrameReport | None = None
        # tracks alive before the last step, with their status then (for mark_seen)
        self._before: dict[int, tuple[Track, TrackStatus]] = {}

    @property
    def tracks(self) -> list[Track]:
        """All live tracks (tentative and confirmed), in birth order."""
        return list(self._tracks)

    @property
    def history_length(self) -> int:
        """How many frames of hit/miss a :attr:`Track.history` keeps (most recent last).

        The longest M/N window of any configured class, ``max(N_c, N_e)``: a tentative track
        is decided within its first ``N_c`` frames and a confirmed one is judged on its last
        ``N_e``, so older entries are never read and are dropped (``age`` and ``hits`` still
        count the whole life of the track).
        """
        return self._history_length

    @property
    def time(self) -> float | None:
        """Time of the last processed frame [s], ``None`` before the first."""
        return self._t

    def step(
        self,
        t: float,
        ego: EgoMotion,
        lidar: Sequence[LidarMeasurement] = (),
        camera: Sequence[CameraMeasurement] = (),
        *,
        include_tentative: bool = False,
    ) -> list[Track]:
        """Process one frame of measurements taken at time ``t``.

        Parameters
        ----------
        t : float
            Measurement time [s], strictly increasing from call to call.
        ego : EgoMotion
            Ego speeds over the interval since the previous frame.
        lidar : sequence of LidarMeasurement
            Cluster centroids (ignored in ``camera`` mode).
        camera : sequence of CameraMeasurement
            3D detections (ignored in ``lidar`` mode).
        include_tentative : bool, optional
            Also return tentative tracks.

        Returns
        -------
        list of Track
            Confirmed tracks (plus tentative ones if asked), in birth order. Their
            ``last_update``, ``camera_index`` and ``lidar_index`` describe this frame.

        Raises
        ------
        ValueError
            On any bad input (see the module docstring); the tracker is then unchanged.
        """
        t, dt = self._check_time(t)
        ego = _check_ego(ego)
        mode = self.config.mode
        lid = self._lidar_frame(lidar if mode != "camera" else (), "lidar")
        cam = self._camera_frame(camera if mode != "lidar" else (), "camera")
        if mode == "camera":
            _check_sequence(lidar, LidarMeasurement, "lidar")
        if mode == "lidar":
            _check_sequence(camera, CameraMeasurement, "camera")

        n = len(self._tracks)
        X, P, tcls = self._stack_tracks()
        # per-track run of flipped camera headings and count of agreeing ones, updated by
        # _flip, written back by _manage
        self._streak = np.array([trk.flip_streak for trk in self._tracks], dtype=int)
        self._agree = np.array([trk.heading_agree for trk in self._tracks], dtype=int)

        # numpy's overflow warnings are silenced: the finiteness check below rejects such a frame
        with np.errstate(over="ignore", invalid="ignore"):
            if n and dt > 0.0:
                X, P = self._predict(X, P, tcls, dt, ego)
            # visible-surface offsets of the tracks' LiDAR centroids, folded into R
            dims = self._track_dims(tcls)  # (N, 3): the offsets and the anchoring share them
            off_t, R_off_t = self._track_offsets(X, P, tcls, dims)
            R_lt = _LidarTrackNoise(lid, lidar_noise(self._lidar_sigma[tcls]), R_off_t)
            # camera boxes' expected LiDAR offsets: computed only for detections left for stage 3
            off_c, R_off_c = np.zeros((len(cam.psi), 2)), np.zeros((len(cam.psi), 2, 2))
            assoc = self._associate(X, P, tcls, lid, cam, R_lt, off_t, (off_c, R_off_c))
            X, P, flipped, anchored = self._update(
                X, P, tcls, lid, cam, R_lt, off_t, dims, assoc
            )
        if not (np.all(np.isfinite(X)) and np.all(np.isfinite(P))):
            # Measurements are bounded by the checks above, so only an extreme (finite) t or ego
            # speed can overflow the prediction; refuse to corrupt the state.
            raise ValueError(
                f"frame rejected: the track states overflow when predicted over dt={dt!r} s "
                f"(t={t!r}) with ego={ego!r}; t or ego is out of any physical range"
            )

        # ---- commit: from here on the tracker state changes
        self._before = {trk.id: (trk, trk.status) for trk in self._tracks}
        track_ids = [trk.id for trk in self._tracks]
        births, deleted = self._manage(X, P, lid, cam, assoc, off_c, R_off_c)
        self._t = t
        self.last_report = FrameReport(
            t, dt, assoc, births, deleted, flipped, track_ids, anchored
        )
        if births or deleted:
            logger.debug("t=%.3f births %s deleted %s", t, births, deleted)
        return [
            trk
            for trk in self._tracks
            if trk.status is TrackStatus.CONFIRMED or include_tentative
        ]

    def mark_seen(self, ids: Iterable[int]) -> list[Track]:
        """Count this frame as a hit for tracks seen by a sensor the tracker does not fuse.

        Call right after :meth:`step`, e.g. when a 2D image detector confirmed tracks that got
        no 3D measurement. For each such track this frame's miss becomes a hit (``history[-1]``
        and ``hits``) and its status is re-evaluated by the M/N rules from the status it had
        before this frame, so a track that :meth:`step` has just deleted for the miss comes
        back. Its state and covariance are untouched; ``last_update`` becomes ``"seen"``.
        Tracks that already had a hit this frame are left as they are.

        Parameters
        ----------
        ids : iterable of int
            Ids of tracks alive before this frame (or born in it).

        Returns
        -------
        list of Track
            The tracks whose miss was turned into a hit.

        Raises
        ------
        ValueError
            For an id that is not such a track (nothing is changed then).
        """
        wanted = list(ids)
        alive_now = {trk.id: trk for trk in self._tracks}
        for tid in wanted:
            if isinstance(tid, bool) or not isinstance(tid, (int, np.integer)):
                raise ValueError(f"mark_seen ids must be ints, got {tid!r}")
            if int(tid) not in self._before and int(tid) not in alive_now:
                raise ValueError(f"mark_seen: no track with id {tid!r} in the last frame")
            if int(tid) in self._before:
                trk = self._before[int(tid)][0]
                _check_track(trk, self._class_index)
                _check_track_finite(trk)
        changed: list[Track] = []
        for tid in dict.fromkeys(int(t) for t in wanted):
            if tid not in self._before:
                continue  # born this frame: already a hit
            trk, status_before = self._before[tid]
            if trk.history[-1]:
                continue
            trk.history[-1] = True
            trk.hits += 1
            trk.last_update = "seen"
            m_c, n_c, m_e, n_e = self._mn[self._class_index[trk.cls]]
            trk.status = next_status(status_before, trk.history, m_c, n_c, m_e, n_e)
            if trk.status is not TrackStatus.DELETED and tid not in alive_now:
                self._tracks.append(trk)
                alive_now[tid] = trk
                if self.last_report is not None and tid in self.last_report.deleted:
                    self.last_report.deleted.remove(tid)
            changed.append(trk)
        self._tracks.sort(key=lambda trk: trk.id)
        return changed

    # ------------------------------------------------------------------ validation
    def _stack_tracks(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(X, P, class index)`` of the live tracks, stacked, after checking the attributes
        the tracker reads back from them.

        The tracks handed out are the tracker's own objects; their arrays are read-only, but a
        caller can still rebind an attribute. Such a track would crash deep inside numpy or
        half-way through the commit (leaving the tracker half-updated), or pass a NaN state
        to the filter, so it is refused here, before anything changes, with the track and the
        attribute named.
        """
        for trk in self._tracks:
            _check_track(trk, self._class_index)
        if not self._tracks:
            return np.zeros((0, STATE_DIM)), np.zeros((0, STATE_DIM, STATE_DIM)), np.zeros(0, int)
        X = np.array([trk.state for trk in self._tracks], dtype=float)
        P = np.array([trk.covariance for trk in self._tracks], dtype=float)
        finite = np.isfinite(X).all(axis=1) & np.isfinite(P).all(axis=(1, 2))
        if not finite.all():
            _check_track_finite(self._tracks[int(np.argmin(finite))])
        tcls = np.array([self._class_index[trk.cls] for trk in self._tracks], dtype=int)
        return X, P, tcls

    def _check_time(self, t: object) -> tuple[float, float]:
        if isinstance(t, bool) or not isinstance(t, (int, float, np.integer, np.floating)):
            raise ValueError(f"t must be a real number [s], got {t!r} ({type(t).__name__})")
        t = finite_float("t", t)  # also refuses an int beyond the float range
        if self._t is None:
            return t, 0.0
        if t <= self._t:
            raise ValueError(f"t must be increasing: got t={t!r} after t={self._t!r}")
        return t, t - self._t

    def _lidar_frame(self, lidar: object, name: str) -> _LidarFrame:
        items = _check_sequence(lidar, LidarMeasurement, name)
        m = len(items)
        pos = np.array([(z.x, z.y) for z in items], dtype=float).reshape(m, 2)
        bad = ~np.isfinite(pos).all(axis=1)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ValueError(f"{name}[{i}] has a non-finite position {tuple(pos[i])!r}")
        _check_position_range(name, pos)
        has_cov = np.array([z.covariance is not None for z in items], dtype=bool)
        cov = np.zeros((m, 2, 2))
        for i in np.flatnonzero(has_cov):
            cov[i] = _check_cov(f"{name}[{i}].covariance", items[i].covariance, 2)
        points = [
            None if z.points_xy is None else _check_points(f"{name}[{i}].points_xy", z.points_xy)
            for i, z in enumerate(items)
        ]
        return _LidarFrame(pos, cov, has_cov, points)

    def _camera_frame(self, camera: object, name: str) -> _CameraFrame:
        items = _check_sequence(camera, CameraMeasurement, name)
        w = len(items)
        vals = np.array([(z.x, z.y, z.psi, z.score) for z in items], dtype=float).reshape(w, 4)
        bad = ~np.isfinite(vals).all(axis=1)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ValueError(
                f"{name}[{i}] has a non-finite value in (x, y, psi, score) {tuple(vals[i])!r}"
            )
        _check_position_range(name, vals[:, :2])
        out_of_range = (vals[:, 3] < 0.0) | (vals[:, 3] > 1.0)
        if out_of_range.any():
            i = int(np.flatnonzero(out_of_range)[0])
            raise ValueError(f"{name}[{i}].score must be in [0, 1], got {vals[i, 3]!r}")
        cls = np.empty(w, dtype=int)
        for i, z in enumerate(items):
            k = self._class_index.get(z.cls) if isinstance(z.cls, str) else None
            if k is None:
                raise ValueError(
                    f"{name}[{i}].cls {z.cls!r} is not a configured class {self.config.classes}"
                )
            cls[i] = k
            for c, _ in z.other_scores:
                if c not in self._class_index:
                    raise ValueError(
                        f"{name}[{i}].other_scores class {c!r} is not a configured class "
                        f"{self.config.classes}"
                    )
        pos = vals[:, :2]
        R = camera_noise(
            pos, self._cam_depth[cls], self._cam_lateral[cls], self._cam_sigma_psi[cls]
        )
        dims = self._default_dims[cls]
        given = [i for i, z in enumerate(items) if z.dims is not None]
        if given:
            try:
                d = np.array([items[i].dims for i in given], dtype=float)
            except (TypeError, ValueError):
                d = np.full((len(given), 0), np.nan)
            ok = (d.shape == (len(given), 3)) and np.isfinite(d).all(axis=1) & (d > 0).all(axis=1)
            if not np.all(ok):
                i = given[int(np.flatnonzero(~np.broadcast_to(ok, len(given)))[0])]
                raise ValueError(
                    f"{name}[{i}].dims must be 3 positive numbers, got {items[i].dims!r}"
                )
            dims[given] = d
        for i, z in enumerate(items):
            if z.covariance is not None:
                R[i] = _check_cov(f"{name}[{i}].covariance", z.covariance, 3)
            if z.z is not None and not _is_finite_number(z.z):
                raise ValueError(f"{name}[{i}].z must be a finite number, got {z.z!r}")
            if z.box2d is not None:
                _check_box2d(f"{name}[{i}].box2d", z.box2d)
        return _CameraFrame(items, pos, wrap_angle(vals[:, 2]), cls, vals[:, 3], R, dims)

    # ------------------------------------------------------------------ filter steps
    def _predict(
        self, X: np.ndarray, P: np.ndarray, tcls: np.ndarray, dt: float, ego: EgoMotion
    ) -> tuple[np.ndarray, np.ndarray]:
        cfg = self.config
        fx, F, Q = predict_terms(
            X, dt, ego.v, ego.vy, ego.omega,
            self._sigma_accel[tcls], self._sigma_yaw_accel[tcls],
            (cfg.ego_sigma_v, cfg.ego_sigma_vy, cfg.ego_sigma_omega),
        )
        X, P = ekf.predict(fx, P, F, Q)
        X[:, IPSI] = wrap_angle(X[:, IPSI])
        self._bound_yaw_rate(X, tcls)
        return X, P

    def _bound_yaw_rate(self, X: np.ndarray, tcls: np.ndarray) -> None:
        """Project ``omega`` into ``[-max_yaw_rate, max_yaw_rate]`` of each track's class."""
        limit = self._max_yaw_rate[tcls]
        np.clip(X[:, IOMEGA], -limit, limit, out=X[:, IOMEGA])

    def _track_offsets(
        self, X: np.ndarray, P: np.ndarray, tcls: np.ndarray, dims: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Expected LiDAR-centroid offset (N, 2) of each track, with box ``dims`` (N, 3), and
        its covariance (N, 2, 2)."""
        n = X.shape[0]
        if not self._use_surface or n == 0:
            return np.zeros((n, 2)), np.zeros((n, 2, 2))
        return surface_offset_moments(
            X[:, :2] - self._lidar_origin, X[:, IPSI], P[:, IPSI, IPSI], dims[:, 0], dims[:, 1],
            self._surface_scale[tcls], self._surface_sigma[tcls],
        )

    def _track_dims(self, tcls: np.ndarray) -> np.ndarray:
        """(N, 3) box dims of the tracks: their smoothed detection dims, else the class default."""
        defaults = self._default_dims_tuples
        return np.array(
            [trk.dims or defaults[k] for trk, k in zip(self._tracks, tcls.tolist(), strict=True)],
            dtype=float,
        ).reshape(-1, 3)

    def _lidar_centres(
        self,
        X: np.ndarray,
        P: np.ndarray,
        tcls: np.ndarray,
        lid: _LidarFrame,
        li: np.ndarray,
        tj: np.ndarray,
        off_t: np.ndarray,
        dims: np.ndarray,
        free: set[int],
    ) -> tuple[np.ndarray, int, tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """Box centres measured by LiDAR ``li`` for tracks ``tj``, how many were anchored, and
        the faces' axis headings ``(rows of tj, axis, variance)`` where ``lidar_axis_sigma``
        is on (variance = fit variance + ``lidar_axis_sigma^2``).

        By default the centroid minus the track's heading-based offset ``off_t``. For classes
        with ``lidar_face_anchor`` whose clusters carry points, the track's box is placed on
        the faces the points show (:func:`.measurement.anchored_surface_offsets`), after
        gathering the track's *fragments*: the clusters in ``free`` (left unmatched this
        frame) whose centroid lies inside the track's predicted box grown by
        ``_FRAGMENT_MARGIN`` (the nearest such box, if several). A sparse LiDAR splits a car
        into pieces (rear face, cabin, a few columns of side), the association picks one of
        them, and the faces are only right on their union. Gathered fragments are removed
        from ``free``.

        Only the update uses the anchored centre: the gate, and ``R`` here too, keep the
        heading-based offset and its covariance, which is conservative (in the urban scene
        the cars' tracked position RMSE fell by a factor of 1.8 to 5 with the anchoring).
        """
        z = lid.pos[li] - off_t[tj]
        no_axis = (np.empty(0, dtype=int), np.empty(0), np.empty(0))
        anchor = self._face_anchor[tcls[tj]] & (self._surface_scale[tcls[tj]] > 0)
        rows = [k for k in np.flatnonzero(anchor) if lid.points[li[k]] is not None]
        if not self._use_surface or not rows:
            return z, 0, no_axis
        dims = dims[tj[rows]]
        xs = X[tj[rows]]
        owner = self._fragment_owners(xs, dims, lid, free)
        parts, centroids = [], np.empty((len(rows), 2))
        for r, k in enumerate(rows):
            frags = [i for i, o in owner.items() if o == r]
            if frags:
                pts = np.concatenate([lid.points[i] for i in (li[k], *frags)])
                centroids[r] = pts.mean(axis=0)
            else:
                pts, centroids[r] = lid.points[li[k]], lid.pos[li[k]]
            parts.append(pts)
        free.difference_update(owner)
        fit = anchored_surface_fit(
            parts, centroids, xs[:, IPSI], np.sqrt(np.maximum(P[tj[rows], IPSI, IPSI], 0.0)),
            dims[:, 0], dims[:, 1], self._lidar_origin, centroids - z[rows],
        )
        z[rows] = centroids - fit.offset
        floor = self._axis_sigma[tcls[tj[rows]]]
        use = np.flatnonzero(np.isfinite(fit.axis) & (floor > 0))
        axis = (np.asarray(rows, dtype=int)[use], fit.axis[use],
                fit.axis_var[use] + floor[use] ** 2)
        return z, int(fit.anchored.sum()), axis

    @staticmethod
    def _axis_update(
        X: np.ndarray, P: np.ndarray, tj: np.ndarray, axis: np.ndarray, var: np.ndarray
    ) -> None:
        """Heading update of tracks ``tj`` with the LiDAR faces' axis (in place).

        The axis fixes the heading modulo pi only, so the measurement is the one of
        ``axis, axis + pi`` nearer the track's heading: it never turns a track round (the
        camera's flip handling does that). Innovations beyond :data:`_AXIS_GATE` are skipped
        (a cluster that is not the box it is taken for). A sequential scalar update after the
        position update, equivalent to stacking it with independent noise.
        """
        if tj.size == 0:
            return
        psi = X[tj, IPSI]
        z = axis_nearest(axis, psi)
        nu = wrap_angle(z - psi)
        ok = nu**2 <= _AXIS_GATE * (P[tj, IPSI, IPSI] + var)
        if not ok.any():
            return
        j = tj[ok]
        X[j], P[j], _, _ = ekf.update(
            X[j], P[j], z[ok, None], var[ok, None, None], H_PSI, residual=_RESIDUAL_AXIS
        )

    @staticmethod
    def _fragment_owners(
        xs: np.ndarray, dims: np.ndarray, lid: _LidarFrame, free: set[int]
    ) -> dict[int, int]:
        """Map each cluster in ``free`` (with points) whose centroid lies in the box of one of
        the states ``xs`` (grown by ``_FRAGMENT_MARGIN``) to the row of the nearest such box."""
        cand = np.array(sorted(i for i in free if lid.points[i] is not None), dtype=int)
        if cand.size == 0:
            return {}
        c, s = np.cos(xs[:, IPSI])[:, None], np.sin(xs[:, IPSI])[:, None]
        dx = lid.pos[cand, 0][None, :] - xs[:, 0:1]  # (R, C)
        dy = lid.pos[cand, 1][None, :] - xs[:, 1:2]
        u, v = c * dx + s * dy, c * dy - s * dx
        inside = (np.abs(u) <= 0.5 * dims[:, 0:1] + _FRAGMENT_MARGIN) & (
            np.abs(v) <= 0.5 * dims[:, 1:2] + _FRAGMENT_MARGIN
        )
        dist = np.where(inside, np.hypot(dx, dy), np.inf)
        best = dist.argmin(axis=0)
        return {
            int(i): int(r)
            for i, r, ok in zip(cand.tolist(), best.tolist(), inside.any(axis=0).tolist(),
                                strict=True)
            if ok
        }

    def _camera_offsets(
        self, cam: _CameraFrame, idx: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Expected LiDAR-centroid offset (K, 2) of camera boxes ``idx``, and its covariance."""
        k = idx.shape[0]
        if not self._use_surface or k == 0:
            return np.zeros((k, 2)), np.zeros((k, 2, 2))
        cls = cam.cls[idx]
        return surface_offset_moments(
            cam.pos[idx] - self._lidar_origin, cam.psi[idx], cam.R[idx, 2, 2],
            cam.dims[idx, 0], cam.dims[idx, 1], self._surface_scale[cls], self._surface_sigma[cls],
        )

    def _associate(
        self,
        X: np.ndarray,
        P: np.ndarray,
        tcls: np.ndarray,
        lid: _LidarFrame,
        cam: _CameraFrame,
        R_lt: _LidarTrackNoise,
        off_t: np.ndarray,
        cam_offsets: tuple[np.ndarray, np.ndarray],
    ) -> AssociationResult:
        pos, Ppos = X[:, :2], P[:, :2, :2]
        m, w, n = lid.pos.shape[0], cam.pos.shape[0], X.shape[0]
        d_lt = np.zeros((m, n))
        d_ct = np.zeros((w, n))
        if n and m:
            d_lt = mahalanobis_sq(lid.pos, pos + off_t, R_lt.innovation_cov(Ppos))
        gate_ct = self._camera_gate[cam.cls][:, None]
        if n and w:
            d_ct = mahalanobis_sq(cam.pos, pos, Ppos, cam.R[:, :2, :2])
            cap = self._camera_max_distance[cam.cls][:, None]  # (w, 1), 0 = no cap
            if np.any(cap > 0):
                dist = np.linalg.norm(cam.pos[:, None, :] - pos[None, :, :], axis=-1)
                d_ct = np.where((cap > 0) & (dist > cap), np.inf, d_ct)
            if self.config.class_aware_association:
                d_ct = np.where(cam.cls[:, None] == tcls[None, :], d_ct, np.inf)
            elif self.config.class_mismatch_cost > 0:
                # a cost, not a gate: cost and gate move together, so admissibility stays
                # d_ct <= gate while a same-class detection wins a contest
                extra = np.where(cam.cls[:, None] == tcls[None, :], 0.0,
                                 self.config.class_mismatch_cost)
                d_ct, gate_ct = d_ct + extra, gate_ct + extra
        off_c, R_off_c = cam_offsets

        def d_lc(rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
            off_c[cols], R_off_c[cols] = self._camera_offsets(cam, cols)
            return squared_euclidean(lid.pos[rows], cam.pos[cols] + off_c[cols])

        result = three_stage_association(
            d_lt,
            self._lidar_gate[tcls][None, :],
            d_ct,
            gate_ct,
            d_lc,
            self._camera_lidar_gate[cam.cls][None, :],
        )
        return result

    def _update(
        self,
        X: np.ndarray,
        P: np.ndarray,
        tcls: np.ndarray,
        lid: _LidarFrame,
        cam: _CameraFrame,
        R_lt: _LidarTrackNoise,
        off_t: np.ndarray,
        dims: np.ndarray,
        assoc: AssociationResult,
    ) -> tuple[np.ndarray, np.ndarray, int, int]:
        X, P = X.copy(), P.copy()
        flipped_total = 0
        anchored = 0
        streak = self._streak
        free = set(assoc.unmatched_lidar)  # clusters a track may gather as fragments
        if assoc.lidar_track:
            li, tj = np.array(assoc.lidar_track, dtype=int).T
            z, n_anchored, (ka, axis, var) = self._lidar_centres(
                X, P, tcls, lid, li, tj, off_t, dims, free
            )
            anchored += n_anchored
            X[tj], P[tj], _, _ = ekf.update(X[tj], P[tj], z, R_lt.pairs(li, tj), H_LIDAR)
            self._axis_update(X, P, tj[ka], axis, var)
        if assoc.camera_track:
            cw, tj = np.array(assoc.camera_track, dtype=int).T
            psi, flipped = self._flip(cam.psi[cw], cam.R[cw, 2, 2], X, P, tj, tcls[tj], streak)
            flipped_total += int(flipped.sum())
            z = np.column_stack([cam.pos[cw], psi])
            X[tj], P[tj], _, _ = ekf.update(
                X[tj], P[tj], z, cam.R[cw], H_CAMERA, residual=_RESIDUAL_PSI
            )
        if assoc.groups:
            li, cw, tj = np.array(assoc.groups, dtype=int).T
            psi, flipped = self._flip(cam.psi[cw], cam.R[cw, 2, 2], X, P, tj, tcls[tj], streak)
            flipped_total += int(flipped.sum())
            z_xy, n_anchored, (ka, axis, var) = self._lidar_centres(
                X, P, tcls, lid, li, tj, off_t, dims, free
            )
            anchored += n_anchored
            z = np.column_stack([z_xy, psi])
            R = group_noise(R_lt.pairs(li, tj), cam.R[cw])
            X[tj], P[tj], _, _ = ekf.update(X[tj], P[tj], z, R, H_GROUP, residual=_RESIDUAL_PSI)
            self._axis_update(X, P, tj[ka], axis, var)
        if len(X) and np.any(self._yaw_prior_sigma > 0):
            # tracks without a camera heading this frame: weak prior omega = 0
            no_heading = np.ones(len(X), dtype=bool)
            no_heading[[j for _, j in assoc.camera_track]] = False
            no_heading[[j for _, _, j in assoc.groups]] = False
            sig = self._yaw_prior_sigma[tcls]
            tj = np.flatnonzero(no_heading & (sig > 0))
            if tj.size:
                X[tj], P[tj], _, _ = ekf.update(
                    X[tj], P[tj], np.zeros((tj.size, 1)), (sig[tj] ** 2)[:, None, None], H_OMEGA
                )
        if len(X):
            X[:, IPSI] = wrap_angle(X[:, IPSI])
            self._normalise_reverse(X, P)
            self._bound_yaw_rate(X, tcls)
        return X, P, flipped_total, anchored

    def _flip(
        self,
        psi_meas: np.ndarray,
        var_meas: np.ndarray,
        X: np.ndarray,
        P: np.ndarray,
        tj: np.ndarray,
        cls_j: np.ndarray,
        streak: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Flip-correct camera headings for tracks ``tj``; after a run of flips, flip the track.

        The track is turned when ``run``, its count of consecutive flipped headings, reaches
        ``min(heading_flip_votes, agree + 1)``, where ``agree`` counts the precise camera
        headings that supported the track's own (its birth detection's included if it was
        precise; see below). With a detector that flips
        each heading independently with probability ``p``, a track born from one heading that
        is then contradicted twice was born flipped with odds ``(1 - p) / p`` (32 to 1 at
        ``p = 3 %``), so waiting for ``heading_flip_votes`` contradictions would only keep a
        wrong heading longer; a track backed by many headings still needs the full run. (In
        the urban scene a pedestrian standing still 43 m away was born from a flipped
        detection and, seen by the camera only every few frames, kept the wrong heading for
        13 frames under the plain run rule.) Only headings with variance ``var_meas`` [rad^2]
        at most ``heading_vote_max_std**2`` vote; the others leave ``run`` and ``agree`` as
        they are.

        Updates ``X``, ``P`` (tracks turned by pi), ``streak`` and ``self._agree`` in place;
        returns the headings to use and which of them were turned.
        """
        psi, flipped = resolve_heading_flip(
            psi_meas, X[tj, IPSI], self._flip_enabled[cls_j], self._flip_threshold[cls_j]
        )
        votes = self._flip_votes[cls_j]
        vote = var_meas <= self._vote_max_var[cls_j]
        run = np.where(vote, np.where(flipped, streak[tj] + 1, 0), streak[tj])
        agree = self._agree[tj] + (vote & ~flipped)
        turn = vote & flipped & (votes > 0) & (run >= np.minimum(votes, agree + 1))
        if turn.any():
            self._turn_around(X, P, tj[turn])
            psi[turn] = wrap_angle(psi_meas[turn])
            flipped[turn] = False
            agree[turn] = run[turn]
            run[turn] = 0
        streak[tj] = run
        self._agree[tj] = agree
        return psi, flipped

    @staticmethod
    def _turn_around(X: np.ndarray, P: np.ndarray, idx: np.ndarray) -> None:
        """Replace ``(psi, v)`` by the equivalent ``(psi + pi, -v)`` for tracks ``idx``.

        The map ``J = diag(1, 1, 1, -1, 1)`` (plus a constant on psi) gives ``P' = J P J``.
        """
        X[idx, IPSI] = wrap_angle(X[idx, IPSI] + np.pi)
        X[idx, IV] = -X[idx, IV]
        sign = np.ones(STATE_DIM)
        sign[IV] = -1.0
        P[idx] = P[idx] * sign[:, None] * sign[None, :]

    def _normalise_reverse(self, X: np.ndarray, P: np.ndarray) -> None:
        """Turn tracks (:meth:`_turn_around`) whose speed is below ``-reverse_speed_threshold``.

        Runs after :meth:`_flip` in every update, so a vote-turn of a track that is clearly
        moving (its ``-v`` beyond the threshold) is undone here: the state is then the same as
        if the flipped heading had been used without the turn (the update is equivariant under
        ``J``); only ``FrameReport.flipped`` does not count that frame. The votes therefore
        matter for slow tracks only, whose speed cannot tell front from back.
        """
        rev = np.flatnonzero(X[:, IV] < -self.config.reverse_speed_threshold)
        if rev.size:
            self._turn_around(X, P, rev)

    # ------------------------------------------------------------------ management
    def _manage(
        self,
        X: np.ndarray,
        P: np.ndarray,
        lid: _LidarFrame,
        cam: _CameraFrame,
        assoc: AssociationResult,
        off_c: np.ndarray,
        R_off_c: np.ndarray,
    ) -> tuple[list[int], list[int]]:
        lidar_of: dict[int, int] = {}
        cam_of: dict[int, int] = {}
        for i, j in assoc.lidar_track:
            lidar_of[j] = i
        for w, j in assoc.camera_track:
            cam_of[j] = w
        for i, w, j in assoc.groups:
            lidar_of[j] = i
            cam_of[j] = w

        survivors: list[Track] = []
        deleted: list[int] = []
        for j, trk in enumerate(self._tracks):
            trk.state = X[j]  # rows of this frame's fresh arrays: no track shares memory
            trk.covariance = P[j]
            i, w = lidar_of.get(j), cam_of.get(j)
            hit = i is not None or w is not None
            trk.age += 1
            trk.history.append(hit)
            if len(trk.history) > self._history_length:
                del trk.history[: -self._history_length]
            trk.hits += int(hit)
            trk.lidar_index = i
            trk.camera_index = w
            trk.flip_streak = int(self._streak[j])
            trk.heading_agree = int(self._agree[j])
            if i is not None and w is not None:
                trk.last_update = "fused"
            elif i is not None:
                trk.last_update = "lidar"
            elif w is not None:
                trk.last_update = "camera"
            else:
                trk.last_update = "none"
            if w is not None:
                cls_before = trk.cls
                self._absorb_camera(trk, cam.meas[w], first=False)
                if trk.cls != cls_before:  # the new class's yaw-rate bound applies from now on
                    limit = self._max_yaw_rate[self._class_index[trk.cls]]
                    trk.state[IOMEGA] = np.clip(trk.state[IOMEGA], -limit, limit)
            if not (hit and trk.status is TrackStatus.CONFIRMED):  # a hit never deletes
                m_c, n_c, m_e, n_e = self._mn[self._class_index[trk.cls]]
                trk.status = next_status(trk.status, trk.history, m_c, n_c, m_e, n_e)
            if trk.status is TrackStatus.DELETED:
                deleted.append(trk.id)
            else:
                survivors.append(trk)

        births: list[int] = []
        taken = X[:, :2]  # positions of the tracks alive at the start of the frame
        for state, cov, cls, i, w in self._birth_candidates(lid, cam, assoc, off_c, R_off_c):
            k = self._class_index[cls]
            radius = self._birth_exclusion[k]
            if radius > 0.0 and len(taken):
                if np.min(np.hypot(*(taken - state[:2]).T)) < radius:
                    continue
            taken = np.vstack([taken, state[:2]])
            trk = Track(
                id=self._next_id,
                cls=cls,
                state=state,
                covariance=cov,
                last_update="birth",
                lidar_index=i,
                camera_index=w,
            )
            if w is not None:
                self._absorb_camera(trk, cam.meas[w], first=True)
                # the birth heading counts as a vote for itself if it was precise enough
                trk.heading_agree = int(cam.R[w, 2, 2] <= self._vote_max_var[k])
            self._next_id += 1
            m_c, n_c, m_e, n_e = self._mn[self._class_index[cls]]
            trk.status = next_status(TrackStatus.TENTATIVE, trk.history, m_c, n_c, m_e, n_e)
            survivors.append(trk)
            births.append(trk.id)
        for trk in survivors:  # handed out read-only: a caller's write cannot poison a filter
            trk.state.setflags(write=False)
            trk.covariance.setflags(write=False)
        self._tracks = survivors
        return births, deleted

    def _birth_candidates(
        self,
        lid: _LidarFrame,
        cam: _CameraFrame,
        assoc: AssociationResult,
        off_c: np.ndarray,
        R_off_c: np.ndarray,
    ) -> list[tuple[np.ndarray, np.ndarray, str, int | None, int | None]]:
        cfg = self.config
        out: list[tuple[np.ndarray, np.ndarray, str, int | None, int | None]] = []
        classes = cfg.classes
        if cfg.mode == "fused":
            for i, w in assoc.lidar_camera:
                k = int(cam.cls[w])
                if cam.score[w] < self._birth_min_score[k] or self._too_small(lid, cam, i, w):
                    continue
                R_pos = lid.cov[i] if lid.has_cov[i] else lidar_noise(self._lidar_sigma[[k]])[0]
                off = off_c[w]
                axis = None
                psi, var_psi = self._birth_heading(lid, cam, i, w, k)
                if (
                    self._use_surface and self._face_anchor[k] and self._surface_scale[k] > 0
                    and lid.points[i] is not None
                ):
                    fit = anchored_surface_fit(
                        [lid.points[i]], lid.pos[i][None], np.array([psi]),
                        np.array([math.sqrt(var_psi)]), cam.dims[w, 0][None],
                        cam.dims[w, 1][None], self._lidar_origin, off_c[w][None],
                    )
                    off = fit.offset[0]
                    if self._axis_sigma[k] > 0 and np.isfinite(fit.axis[0]):
                        axis = (fit.axis[:1], fit.axis_var[:1] + self._axis_sigma[k] ** 2)
                centre = lid.pos[i] - off
                state = np.array([centre[0], centre[1], psi, 0.0, 0.0])
                cov = self._birth_cov(R_pos + R_off_c[w], var_psi, k)
                if axis is not None:  # the camera heading and the faces' axis, fused
                    X1, P1 = state[None], cov[None]
                    self._axis_update(X1, P1, np.zeros(1, dtype=int), *axis)
                    state, cov = X1[0], P1[0]
                    state[IPSI] = wrap_angle(state[IPSI])
                out.append((state, cov, classes[k], i, w))
        elif cfg.mode == "camera":
            for w in assoc.unmatched_camera:
                k = int(cam.cls[w])
                if cam.score[w] < self._birth_min_score[k]:
                    continue
                state = np.array([cam.pos[w, 0], cam.pos[w, 1], cam.psi[w], 0.0, 0.0])
                cov = self._birth_cov(cam.R[w, :2, :2], cam.R[w, 2, 2], k)
                cov[:2, 2] = cov[2, :2] = cam.R[w, :2, 2]
                out.append((state, cov, classes[k], None, w))
        else:  # lidar
            k = self._class_index[cfg.default_class]
            extra = set(assoc.extra_lidar)
            for i in assoc.unmatched_lidar:
                if i in extra:
                    continue
                R_pos = lid.cov[i] if lid.has_cov[i] else lidar_noise(self._lidar_sigma[[k]])[0]
                var_psi = self._init_sigma[k, 0] ** 2
                centre = lid.pos[i]
                if self._use_surface:  # heading unknown: offset averaged over all headings
                    L, W = self._default_dims[k, 0], self._default_dims[k, 1]
                    off, R_off = surface_offset_moments(
                        centre - self._lidar_origin, np.zeros(1), np.full(1, var_psi),
                        np.full(1, L), np.full(1, W), self._surface_scale[[k]],
                        self._surface_sigma[[k]],
                    )
                    centre, R_pos = centre - off[0], R_pos + R_off[0]
                state = np.array([centre[0], centre[1], 0.0, 0.0, 0.0])
                cov = self._birth_cov(R_pos, var_psi, k)
                out.append((state, cov, classes[k], i, None))
        return out

    def _too_small(self, lid: _LidarFrame, cam: _CameraFrame, i: int, w: int) -> bool:
        """Whether cluster ``i`` is too small for detection ``w`` to start a track
        (``birth_min_extent`` of the detection's class); never where it carries no points.

        Checked on the pairs the camera-LiDAR stage made, not inside that stage: making the
        small clusters inadmissible there lets a far detection pair with another wrong
        cluster on its ray instead (urban scene, CNN with the stage-6 weights, 10 seeds: 41
        Table II misses, against 30 this way and 33 without the check).
        """
        frac, pts = self._birth_min_extent[int(cam.cls[w])], lid.points[i]
        if frac <= 0 or pts is None:
            return False
        extent = float(np.ptp(pts, axis=0).max())
        return extent < frac * float(min(cam.dims[w, 0], cam.dims[w, 1]))

    def _birth_heading(
        self, lid: _LidarFrame, cam: _CameraFrame, i: int, w: int, k: int
    ) -> tuple[float, float]:
        """Heading and its variance for a track born from cluster ``i`` and detection ``w``.

        The camera's, unless its std exceeds the unknown-heading limit (0.6 rad) and
        ``birth_axis_sigma`` of class ``k`` is on: then the cluster's long axis
        (:func:`.measurement.cluster_axis`), turned to the side of the camera's heading, with
        std ``birth_axis_sigma``.
        """
        psi, var = float(cam.psi[w]), float(cam.R[w, 2, 2])
        sigma = self._birth_axis_sigma[k]
        pts = lid.points[i]
        if sigma <= 0 or var <= UNKNOWN_HEADING_STD**2 or pts is None:
            return psi, var
        axis = cluster_axis(pts, float(cam.dims[w, 0]))
        if not math.isfinite(axis):
            return psi, var
        # the end the camera points to
        return float(wrap_angle(axis_nearest(axis, psi))), float(sigma) ** 2

    def _birth_cov(self, R_pos: np.ndarray, var_psi: float, k: int) -> np.ndarray:
        cov = np.zeros((STATE_DIM, STATE_DIM))
        cov[:2, :2] = R_pos
        cov[2, 2] = var_psi
        cov[3, 3] = self._init_sigma[k, 1] ** 2
        cov[4, 4] = self._init_sigma[k, 2] ** 2
        return ekf.symmetrize(cov)

    def _absorb_camera(self, trk: Track, z: CameraMeasurement, first: bool) -> None:
        """Keep the detection's class votes, smoothed dims / z / score and its 2D box.

        The detection votes for its class and for each class of its ``other_scores``, with
        the score, where that reaches the class's ``birth_min_score`` (its own class always
        at the birth). ``cls`` is the class with the most votes.
        """
        a = 1.0 if first else self.config.attribute_smoothing
        votes = trk.class_votes
        for c, score in ((z.cls, z.score), *z.other_scores):
            if (first and c == z.cls) or score >= self._birth_min_score[self._class_index[c]]:
                votes[c] = votes.get(c, 0.0) + max(score, 1e-6)
        if self.config.mode != "lidar" and votes:
            best = max(votes, key=votes.__getitem__)
            if votes[best] > votes.get(trk.cls, 0.0):
                trk.cls = best
        trk.score = z.score if first else (1 - a) * trk.score + a * z.score
        if z.dims is not None:
            if trk.dims is None or first:
                trk.dims = z.dims
            else:
                trk.dims = tuple(  # type: ignore[assignment]
                    (1 - a) * d + a * e for d, e in zip(trk.dims, z.dims, strict=True)
                )
        if z.z is not None:
            trk.z = z.z if trk.z is None or first else (1 - a) * trk.z + a * z.z
        if z.box2d is not None:
            trk.box2d = z.box2d


# ---------------------------------------------------------------------- helpers
def _refuse_track(trk: Track, name: str, want: str) -> None:
    raise ValueError(
        f"track {trk.id!r}: {name} = {getattr(trk, name)!r} is not {want}; the tracks returned "
        "by step() belong to the tracker and are read back on the next step: copy one "
        "(dataclasses.replace, or copy its arrays) to change it"
    )


_STATE_SHAPE, _COV_SHAPE = (STATE_DIM,), (STATE_DIM, STATE_DIM)


def _check_track(trk: Track, class_index: dict[str, int]) -> None:
    """Refuse a track whose attributes the tracker cannot read back (finiteness of the state
    and covariance is checked on the stacked arrays, see :meth:`Tracker._stack_tracks`).

    Plain tests, for speed (about a microsecond a track): ``type(x) is int`` first, and
    chained comparisons, which are False for NaN and raise TypeError for a non-number."""
    state, cov = trk.state, trk.covariance
    if not (isinstance(state, np.ndarray) and state.shape == _STATE_SHAPE):
        _refuse_track(trk, "state", f"an array of shape {_STATE_SHAPE}")
    if not (isinstance(cov, np.ndarray) and cov.shape == _COV_SHAPE):
        _refuse_track(trk, "covariance", f"an array of shape {_COV_SHAPE}")
    if not isinstance(trk.cls, str) or trk.cls not in class_index:
        _refuse_track(trk, "cls", f"one of the configured classes {sorted(class_index)}")
    if type(trk.status) is not TrackStatus:
        _refuse_track(trk, "status", "a TrackStatus")
    if type(trk.history) is not list or not trk.history:
        _refuse_track(trk, "history", "a non-empty list of bool")
    if type(trk.class_votes) is not dict:
        _refuse_track(trk, "class_votes", "a dict of class name to score sum")
    for name in ("age", "hits", "flip_streak", "heading_agree"):
        value = getattr(trk, name)
        if type(value) is not int and not isinstance(value, np.integer) or value < 0:
            _refuse_track(trk, name, "an int >= 0")
    dims, z, score = trk.dims, trk.z, trk.score
    if dims is not None and not (
        type(dims) is tuple and len(dims) == 3 and _positive(dims[0]) and _positive(dims[1])
        and _positive(dims[2])
    ):  # fmt: skip
        _refuse_track(trk, "dims", "None or three positive finite numbers (l, w, h) [m]")
    if z is not None and not (type(z) is float and -math.inf < z < math.inf
                              or _is_finite_number(z)):  # fmt: skip
        _refuse_track(trk, "z", "None or a finite number [m]")
    if not (type(score) is float and 0.0 <= score <= 1.0
            or _is_finite_number(score) and 0.0 <= score <= 1.0):  # fmt: skip
        _refuse_track(trk, "score", "a number in [0, 1]")


def _check_track_finite(trk: Track) -> None:
    """Refuse a track (of the shapes :func:`_check_track` checks) with a non-finite state or
    covariance."""
    for name in ("state", "covariance"):
        if not np.isfinite(getattr(trk, name)).all():
            _refuse_track(trk, name, "finite")


def _positive(d: object) -> bool:
    """``d`` is a finite number > 0 (float first: what the tracker stores)."""
    return type(d) is float and 0.0 < d < math.inf or _is_finite_number(d) and d > 0


def _check_ego(ego: object) -> EgoMotion:
    if not isinstance(ego, EgoMotion):
        raise ValueError(f"ego must be an EgoMotion, got {ego!r} ({type(ego).__name__})")
    for name in ("v", "omega", "vy"):
        value = getattr(ego, name)
        if not isinstance(value, (int, float, np.integer, np.floating)) or not math.isfinite(
            value
        ):
            raise ValueError(f"ego.{name} must be a finite number, got {value!r}")
    return ego


def _is_finite_number(value: object) -> bool:
    return (
        isinstance(value, (int, float, np.integer, np.floating))
        and not isinstance(value, bool)
        and math.isfinite(value)
    )


def _check_position_range(name: str, pos: np.ndarray) -> None:
    """ValueError naming the first measurement with ``|x|`` or ``|y|`` above MAX_POSITION."""
    far = (np.abs(pos) > MAX_POSITION).any(axis=1)
    if far.any():
        i = int(np.flatnonzero(far)[0])
        raise ValueError(
            f"{name}[{i}] position {tuple(pos[i].tolist())!r} is farther than "
            f"MAX_POSITION={MAX_POSITION:g} m from the ego"
        )


def _check_box2d(name: str, box: object) -> None:
    try:
        arr = np.asarray(box, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be 4 finite numbers (x1, y1, x2, y2), got {box!r}") from None
    if arr.shape != (4,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be 4 finite numbers (x1, y1, x2, y2), got {box!r}")


def _check_points(name: str, value: object) -> np.ndarray:
    """A measurement's ``points_xy`` again (without a copy when it is still a valid array)."""
    if (
        isinstance(value, np.ndarray) and value.dtype == np.float64 and value.ndim == 2
        and value.shape[1] == 2 and value.shape[0] > 0 and np.isfinite(value).all()
    ):
        return value
    return check_points_xy(name, value)


def _check_sequence(items: object, kind: type, name: str) -> Sequence:
    if isinstance(items, (str, bytes)) or isinstance(items, kind) or not isinstance(
        items, (Sequence, np.ndarray)
    ):
        raise ValueError(
            f"{name} must be a sequence of {kind.__name__}, got {type(items).__name__}"
        )
    for i, z in enumerate(items):
        if not isinstance(z, kind):
            raise ValueError(
                f"{name}[{i}] must be a {kind.__name__}, got {z!r} ({type(z).__name__})"
            )
    return items  # type: ignore[return-value]


def _check_cov(name: str, cov: object, dim: int) -> np.ndarray:
    arr = np.asarray(cov, dtype=float) if isinstance(cov, np.ndarray) else None
    if arr is None:
        try:
            arr = np.asarray(cov, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"{name} must be a ({dim}, {dim}) array, got {cov!r}") from None
    if arr.shape != (dim, dim):
        raise ValueError(f"{name} must have shape ({dim}, {dim}), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr!r}")
    if not np.allclose(arr, arr.T, atol=1e-12):
        raise ValueError(f"{name} must be symmetric, got {arr!r}")
    if dim == 2:
        # |b| < sqrt(a) sqrt(d): the determinant test without its under/overflow (1e-200 I)
        a, d = arr[0, 0], arr[1, 1]
        pd = a > 0 and d > 0 and abs(arr[0, 1]) < math.sqrt(a) * math.sqrt(d)
    else:
        pd = bool(np.all(np.linalg.eigvalsh(arr) > 0))
    if not pd:
        raise ValueError(f"{name} must be positive definite, got {arr!r}")
    return arr
