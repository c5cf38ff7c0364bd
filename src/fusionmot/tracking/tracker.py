"""The multi-object tracker: predict, associate, update, manage (Fig. 1 of the paper).

:meth:`Tracker.step` runs one frame; each line is one role of the package:

1. **check** every input (:mod:`.inputs`) before any state changes;
2. **predict** all tracks with the ego-frame CTRV model over ``T_s = t - t_prev``
   (:mod:`.updater`; the first call only starts the clock);
3. **associate** with the three gated stages (:mod:`.gating`, :mod:`.association`; only the
   stage of the active sensor in single-modality modes);
4. **update** each matched track once with the measurement vector of its set
   (:mod:`.updater`; camera headings flip-corrected by :mod:`.heading`, LiDAR centroids moved
   to the box centre by :mod:`.anchor`);
5. **manage**: hits and misses, class votes and M/N status (:mod:`.management`,
   :mod:`.attributes`), then births from the mode's source (:mod:`.births`).

The tracker's state is a :class:`.trackset.TrackSet` (one array per attribute); what it
returns are frozen :class:`~fusionmot.types.Track` snapshots. Where the code departs from
the paper, and why, is in ``docs/decisions.md``.

Bad input
---------
Every check of :mod:`.inputs` raises ``ValueError`` naming the field and the value, and
leaves the tracker exactly as it was: **one bad measurement rejects the whole frame** (the
caller may drop it and call again with the same ``t``), so no track state can become NaN. A
``t`` or ``ego`` so extreme that the prediction overflows is refused the same way (after the
predict, before anything is committed).
"""

from __future__ import annotations

import logging
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from ..types import CameraMeasurement, EgoMotion, LidarMeasurement, Track
from . import ekf
from .anchor import LidarTrackNoise, track_dims, track_offsets
from .association import AssociationResult
from .births import BIRTHS, Birth, BirthContext, admit, new_tracks
from .classtable import ClassTable
from .config import TrackerConfig
from .gating import associate
from .inputs import (
    MAX_POSITION,
    CameraBatch,
    LidarBatch,
    camera_batch,
    check_ego,
    check_sequence,
    check_time,
    empty_camera,
    empty_lidar,
    lidar_batch,
)
from .management import absorb_frame, close_cycle, next_status_codes
from .measurement import lidar_noise
from .trackset import CONFIRMED, DELETED, UPDATE_KINDS, TrackSet
from .updater import predict, update

__all__ = ["Tracker", "FrameReport", "MAX_POSITION"]

logger = logging.getLogger(__name__)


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
        Camera headings turned by pi (flip handling). A heading used as measured because the
        track itself was turned (``heading_flip_votes``) is not counted.
    track_ids : list of int
        Ids of the tracks alive at the start of the frame, in the order the association's
        track indices refer to.
    anchored : int
        LiDAR updates whose box was anchored on the cluster's faces (``lidar_face_anchor``).
    """

    t: float
    dt: float
    association: AssociationResult
    births: list[int]
    deleted: list[int]
    flipped: int
    track_ids: list[int]
    anchored: int = 0


def no_pair_message(frames: int) -> str:
    """The warning of a fused tracker whose camera-LiDAR pairs never pass the gate."""
    return (
        f"fused mode: in {frames} frames with both camera and LiDAR measurements, no "
        "camera-LiDAR pair passed the gate (camera_lidar_gate), so no track can be born; check "
        "that both sensors are in the ego frame (extrinsics), that LiDAR box centres are "
        "marked reference='centre', and the stamps"
    )


@dataclass
class _PairWatch:
    """Counts for the fused-mode warning of :meth:`Tracker._watch_pairs`."""

    both: int = 0
    lidar_only: int = 0
    camera_only: int = 0
    pairs: int = 0
    warned: bool = False


@dataclass(frozen=True)
class _LastFrame:
    """The last frame's outcome, kept for :meth:`Tracker.mark_seen`: every track of the frame
    (the deleted ones included), the status each old one had before it, and how many rows
    are old (the rest were born in it)."""

    tracks: TrackSet
    status_before: np.ndarray
    n_old: int
    report: FrameReport = field(compare=False)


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
        ekf.warm_up()  # the compiled kernels' one-off load, here rather than in a frame
        self.table = ClassTable(config)
        # the surface correction needs the object's box, which only the camera's class gives
        self.use_surface = (
            config.mode != "lidar" or config.lidar_mode_surface_correction
        ) and bool(np.any(self.table.lidar_surface_offset > 0))
        self.lidar_origin = np.array(config.lidar_origin, dtype=float)
        self._births = BIRTHS[config.mode]
        self.birth_context = BirthContext(
            self.table, self.use_surface, self.lidar_origin,
            self.table.index[config.default_class],
        )
        self.reset()

    # ------------------------------------------------------------------ public API
    def reset(self) -> None:
        """Forget all tracks and the clock; ids start again from 1."""
        self._tracks = TrackSet.empty(self.table.history_length, len(self.table.names))
        self._next_id = 1
        self._t: float | None = None
        self._last: _LastFrame | None = None
        self._pairs = _PairWatch()

    @property
    def tracks(self) -> list[Track]:
        """All live tracks (tentative and confirmed), in birth order."""
        return self._snapshots(include_tentative=True)

    @property
    def last_report(self) -> FrameReport | None:
        """What the last :meth:`step` did, ``None`` before the first."""
        return None if self._last is None else self._last.report

    @property
    def history_length(self) -> int:
        """How many frames of hit/miss a :attr:`Track.history` keeps (most recent last): the
        longest M/N window of any configured class, ``max(N_c, N_e)``; older entries are never
        read (``age`` and ``hits`` still count the whole life of the track)."""
        return self.table.history_length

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
            Cluster centroids or box centres (ignored in ``camera`` mode).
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
        t, dt = check_time(t, self._t)
        ego = check_ego(ego)
        lid, cam = self.measurements(lidar, camera)
        before = self._tracks
        frame = self.advance(before, lid, cam, dt, ego, t)
        after = close_cycle(frame.after, self.table)
        births = admit(self.birth_candidates(lid, cam, frame), after.X[:, :2], self.table)
        born = self.born(births, cam)
        self._watch_pairs(lid, cam, frame.association)
        deleted = after.ids[after.status == DELETED].tolist()
        report = FrameReport(
            t, dt, frame.association, born.ids.tolist(), deleted, frame.flipped,
            before.ids.tolist(), frame.anchored,
        )
        self._commit(t, after, born, before.status, report)
        return self._snapshots(include_tentative)

    def birth_candidates(
        self, lid: LidarBatch, cam: CameraBatch, frame: FrameOutcome
    ) -> list[Birth]:
        """The mode's birth candidates of one frame (:data:`.births.BIRTHS`)."""
        return self._births(lid, cam, frame.association, frame.camera_offset,
                            frame.camera_offset_cov, self.birth_context)  # fmt: skip

    def born(self, births: list[Birth], cam: CameraBatch, fresh: bool = False) -> TrackSet:
        """New tracks from admitted births, with the next free ids (:func:`.births.new_tracks`)."""
        born = new_tracks(
            births, self._next_id, cam, self.table, self.config.attribute_smoothing,
            self.config.mode != "lidar", fresh,
        )
        self._next_id += len(born)
        return born

    def measurements(
        self, lidar: object, camera: object
    ) -> tuple[LidarBatch, CameraBatch]:
        """Validate and stack one frame's measurements (the ignored sensor of a
        single-modality mode is only checked to be a sequence of its type)."""
        mode = self.config.mode
        if mode == "camera":
            check_sequence(lidar, LidarMeasurement, "lidar")
            return empty_lidar(), camera_batch(camera, self.table, "camera")
        lid = lidar_batch(lidar, "lidar")
        if mode == "lidar":
            check_sequence(camera, CameraMeasurement, "camera")
            return lid, empty_camera()
        return lid, camera_batch(camera, self.table, "camera")

    def advance(
        self,
        tracks: TrackSet,
        lid: LidarBatch,
        cam: CameraBatch,
        dt: float,
        ego: EgoMotion,
        t: float,
        heading_only: np.ndarray | None = None,
        heading_recent: np.ndarray | None = None,
    ) -> FrameOutcome:
        """Predict ``tracks`` over ``dt``, associate and update them with one frame, and fold
        in the detections: a step without the M/N rules, the births and the commit (no state
        of the tracker changes). ``heading_only`` ((N,) bool): tracks that take only the
        heading of their camera detection, ``heading_recent`` ((N,) bool): tracks that get no
        yaw-rate prior (:func:`.updater.update`).

        Raises ValueError if the states overflow (an extreme ``dt`` or ``ego``).
        """
        table, config, cls = self.table, self.config, tracks.cls
        with np.errstate(over="ignore", invalid="ignore"):
            X, P = tracks.X, tracks.P
            velocity = (tracks.velocity, tracks.velocity_cov, tracks.velocity_cross)
            if len(tracks) and dt > 0.0:
                X, P, velocity = predict(X, P, cls, dt, ego, table, config,
                                         tracks.heading_unknown, velocity)  # fmt: skip
            dims = track_dims(tracks.dims, cls, table)
            off_t, noise = None, None  # what LiDAR clusters measure: none this frame
            if len(lid) and len(tracks):
                if self.use_surface:
                    off_t, R_off_t = track_offsets(X, P, cls, dims, table, self.lidar_origin)
                else:
                    off_t, R_off_t = np.zeros((len(tracks), 2)), np.zeros((len(tracks), 2, 2))
                noise = LidarTrackNoise(lid, lidar_noise(table.lidar_sigma[cls]), R_off_t)
            frame = associate(lid, cam, X, P, cls, off_t, noise, table, config, self.use_surface,
                              tracks.heading_unknown)  # fmt: skip
            upd = update(
                tracks, X, P, dims, lid, cam, noise, off_t, frame.sets, velocity, table, config,
                self.use_surface, heading_only, heading_recent,
            )
        if not (np.isfinite(upd.X).all() and np.isfinite(upd.P).all()):
            # measurements are bounded by the checks, so only an extreme (finite) t or ego can
            # overflow the prediction; refuse to corrupt the state
            raise ValueError(
                f"frame rejected: the track states overflow when predicted over dt={dt!r} s "
                f"(t={t!r}) with ego={ego!r}; t or ego is out of any physical range"
            )
        after = absorb_frame(
            tracks, upd, frame.sets, cam, table, config.attribute_smoothing,
            config.mode != "lidar",
        )
        return FrameOutcome(
            after, frame.sets, frame.camera_offset, frame.camera_offset_cov, upd.flipped,
            upd.anchored,
        )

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
            Snapshots of the tracks whose miss was turned into a hit.

        Raises
        ------
        ValueError
            For an id that is not such a track (nothing is changed then).
        """
        wanted = list(ids)
        last = self._last
        known = {} if last is None else {int(i): j for j, i in enumerate(last.tracks.ids)}
        for tid in wanted:
            if isinstance(tid, bool) or not isinstance(tid, (int, np.integer)):
                raise ValueError(f"mark_seen ids must be ints, got {tid!r}")
            if int(tid) not in known:
                raise ValueError(f"mark_seen: no track with id {tid!r} in the last frame")
        if last is None:
            return []
        full = last.tracks
        rows = np.array(
            [j for j in (known[int(t)] for t in dict.fromkeys(wanted))
             if j < last.n_old and not full.history[j, -1]],
            dtype=int,
        )
        if rows.size == 0:
            return []
        history, hits = full.history.copy(), full.hits.copy()
        last_update, status = full.last_update.copy(), full.status.copy()
        history[rows, -1] = True
        hits[rows] += 1
        last_update[rows] = UPDATE_KINDS.index("seen")
        status[rows] = next_status_codes(
            last.status_before[rows], history[rows], full.age[rows], full.cls[rows], self.table
        )
        full = full.replace(history=history, hits=hits, last_update=last_update, status=status)
        revived = set(full.ids[rows[status[rows] != DELETED]].tolist())
        report = last.report
        report.deleted = [i for i in report.deleted if i not in revived]
        self._last = _LastFrame(full.freeze(), last.status_before, last.n_old, report)
        self._tracks = full.select(full.status != DELETED).freeze()
        return full.snapshots(rows.tolist(), self.table.names)

    # ------------------------------------------------------------------ internals
    def _commit(
        self, t: float, after: TrackSet, born: TrackSet, status_before: np.ndarray,
        report: FrameReport,
    ) -> None:
        """Make the frame's outcome the tracker's state."""
        full = after.concat(born).freeze()
        self._last = _LastFrame(full, status_before, len(after), report)
        gone = full.status == DELETED
        self._tracks = full.select(~gone).freeze() if gone.any() else full
        self._t = t
        if report.births or report.deleted:
            logger.debug("t=%.3f births %s deleted %s", t, report.births, report.deleted)

    def _watch_pairs(self, lid: LidarBatch, cam: CameraBatch, sets: AssociationResult) -> None:
        """Warn once when fused mode cannot start tracks: step() calls never hold both
        sensors, or their camera-LiDAR pairs never pass the gate."""
        limit = self.config.pair_warning_frames
        w = self._pairs
        if self.config.mode != "fused" or not limit or w.warned or w.pairs:
            return
        w.pairs += len(sets.lidar_camera)
        free_l = len(sets.unmatched_lidar) + len(sets.lidar_camera)
        free_c = len(sets.unmatched_camera) + len(sets.lidar_camera)
        w.both += bool(free_l and free_c)
        w.lidar_only += bool(len(lid) and not len(cam))
        w.camera_only += bool(len(cam) and not len(lid))
        if w.pairs:
            return
        if w.both >= limit:
            w.warned = True
            logger.warning(no_pair_message(w.both))
        elif not w.both and w.lidar_only and w.camera_only and (
            w.lidar_only + w.camera_only >= limit
        ):
            w.warned = True
            logger.warning(
                "fused mode: %d step() calls had LiDAR measurements only or camera "
                "measurements only, never both: a track is born from a camera-LiDAR pair of one "
                "step, so none can be; give step() both sensors' measurements of one instant, or "
                "use fusionmot.StreamTracker for unsynchronised sensors",
                w.lidar_only + w.camera_only,
            )

    def _snapshots(self, include_tentative: bool) -> list[Track]:
        tracks, names = self._tracks, self.table.names
        rows = list(range(len(tracks))) if include_tentative else (
            tracks.status == CONFIRMED
        ).nonzero()[0].tolist()
        return tracks.snapshots(rows, names)


@dataclass(frozen=True)
class FrameOutcome:
    """One frame of :meth:`Tracker.advance`: the tracks after it and how it went.

    Attributes
    ----------
    after : TrackSet
        Every track alive before the frame, updated, its hits recorded in the open
        management cycle (:func:`.management.close_cycle` has not run).
    association : AssociationResult
    camera_offset, camera_offset_cov : ndarray, shapes (W, 2), (W, 2, 2)
        The detections' expected LiDAR offsets (for fused births).
    flipped, anchored : int
        As in :class:`FrameReport`.
    """

    after: TrackSet
    association: AssociationResult
    camera_offset: np.ndarray
    camera_offset_cov: np.ndarray
    flipped: int
    anchored: int
