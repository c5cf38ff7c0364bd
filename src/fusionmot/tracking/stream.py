"""Unsynchronised sensors: camera, LiDAR and odometry at their own rates, messages late and out of
order, fused by one tracker (:class:`StreamTracker`).

The paper assumes one timestamp per frame for every sensor; a real car does not trigger its
sensors together. :class:`StreamTracker` takes each message with its capture stamp and
composes the same pieces as :meth:`fusionmot.Tracker.step`:

* **Buffering and release.** Sensor frames are buffered and processed in stamp order. A frame
  stamped ``s`` is processed once the newest stamp seen on any stream (odometry included) is
  at least ``s + max_delay``: any frame older than ``s`` would then have arrived more than
  ``max_delay`` late. A frame older than the last processed one is dropped (counted in
  :attr:`StreamTracker.stats`, logged once per stream, never raised). LiDAR and camera frames
  whose stamps differ by at most ``sync_tolerance`` are processed together as one synchronous
  frame, exactly as :meth:`~fusionmot.Tracker.step` would.
* **Ego motion.** The odometry samples are integrated between any two stamps
  (:class:`.odometry.Odometry`), so every prediction gets the exact ego input whatever the
  sensor rates. Beyond the last sample the speeds are held, with a logged warning (counted).
* **Each sensor frame**: predict every track to its stamp, run that sensor's association
  stage (LiDAR-track or camera-track), update.
* **Groups across stamps.** In a synchronous frame a track seen by both sensors takes the
  LiDAR position and the camera heading (the paper's group): the camera's position, less
  precise and with errors correlated from frame to frame, is not used. Likewise here (fused
  mode): a camera detection of a track that a LiDAR frame updated at most ``group_window``
  earlier updates its heading only; a track the LiDAR has not seen that recently takes the
  camera's ``(x, y, psi)``. The other way round, a LiDAR frame alone gives no yaw-rate prior
  (``omega = 0``, applied in a frame without a camera heading) to the tracks a camera heading
  updated at most ``group_window`` earlier: a synchronous frame with that heading gives none.
* **Process noise counts time.** :meth:`~fusionmot.Tracker.step`'s ``Q`` holds the
  accelerations constant over a step of length ``T`` (discrete white noise), so a speed gains
  the variance ``sigma_a^2 T^2`` per step, ``sigma_a^2 T`` per second: the noise per second
  shrinks with the frame rate. The shipped noise values are tuned at 10 Hz; interleaved LiDAR
  and camera stamps give steps of a few tens of milliseconds, which would make every track
  stiffer than tuned. So each step's ``Q`` (object and ego-speed terms) is multiplied by
  ``noise_period / dt``: a speed and a yaw rate gain ``sigma^2 noise_period`` per second
  whatever the rates, and a step of exactly ``noise_period`` is :meth:`~fusionmot.Tracker.
  step`'s (``noise_period = 0``: the per-step ``Q`` unscaled).
* **Births** still come from camera-LiDAR pairs (fused mode). Besides the pairs of a
  synchronous frame, a frame of one sensor that arrives alone pairs its unmatched measurements
  with those left by the other sensor's latest frame, if that is at most ``pair_window`` older.
  The older measurement is moved into the ego frame of the newer stamp (odometry), and the
  pairing gate's radius grows by ``3 * init_sigma_v * dt`` of the detection's class: within
  ``dt`` an object born with speed ``~N(0, init_sigma_v^2)`` moves that far at three sigmas.
  The paper's stage-3 gate is the limit ``dt = 0``. Where the position comes from the older
  cluster, its covariance grows by ``(init_sigma_v * dt)^2`` on each axis.
* **M/N management counts time**, not sensor frames: the hit/miss history has one entry per
  management *cycle* of ``cycle`` seconds (default 0.1 s, the 10 Hz rate at which the shipped
  M/N values were tuned); a cycle is a hit if any sensor updated the track in it. Cycles are
  right-closed intervals ``(t0 + (k - 1) c, t0 + k c]`` from the first processed stamp ``t0``;
  one closes when a frame at its end is processed or a later frame arrives. Fed synchronous
  frames every ``cycle`` seconds this is exactly :meth:`~fusionmot.Tracker.step`'s rule.

Bad input
---------
``ValueError`` (nothing changes): a non-finite or non-numeric stamp or speed; a measurement
that :meth:`fusionmot.Tracker.step` would refuse (checked when it is added); processing that
needs ego motion before any odometry sample (unless ``assume_static_ego``). Counted drops
(:class:`StreamStats`, logged once per kind): a frame older than the last processed one or
a second frame of a sensor at a stamp it already has (``late``, ``duplicate``); a stamp more
than ``future_horizon`` past the newest seen (``future``); an odometry sample older than the
last processed frame or at a stamp already held (``odometry_dropped``). An empty frame (the
sensor saw nothing) is a valid frame: it predicts and counts misses.
"""

from __future__ import annotations

import dataclasses
import heapq
import itertools
import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from .._validate import finite_float, nonneg_float, positive_float
from ..types import CameraMeasurement, EgoMotion, LidarMeasurement, Track
from .association import TrackStages
from .births import Birth, admit, fused_births
from .config import TrackerConfig
from .gating import lidar_camera_stage
from .inputs import (
    CameraBatch,
    LidarBatch,
    camera_batch,
    empty_camera,
    empty_lidar,
    lidar_batch,
)
from .management import close_cycle
from .odometry import Odometry, Pose2D
from .tracker import FrameReport, Tracker, no_pair_message
from .trackset import CONFIRMED, DELETED, TrackSet
from .updater import predict

__all__ = ["StreamTracker", "StreamStats", "StreamFrame"]

logger = logging.getLogger(__name__)

SENSORS = ("lidar", "camera")
#: Stamps within this fraction of a cycle of a cycle's end count as at its end.
_CYCLE_TOL = 1e-3
#: Gate growth in standard deviations of the birth speed (see the module docstring).
_GATE_SIGMAS = 3.0


@dataclass
class StreamStats:
    """Counts of what a :class:`StreamTracker` received, processed and dropped.

    Attributes
    ----------
    received : dict of str to int
        Messages added per stream (``lidar``, ``camera``, ``ego``).
    processed : dict of str to int
        Sensor frames processed per sensor (a synchronous pair counts for both).
    synchronous : int
        Frames processed as a LiDAR and camera pair of one stamp.
    empty : dict of str to int
        Processed frames without any measurement, per sensor.
    late, duplicate, future : dict of str to int
        Frames dropped per sensor: older than the last processed frame; a second frame at a
        stamp already buffered; too far in the future.
    ignored : dict of str to int
        Frames of the sensor a single-modality mode does not use.
    odometry_dropped : int
        Odometry samples dropped (older than the last processed frame, or a repeated stamp).
    ego_extrapolated : int
        Frames whose ego motion extended past the odometry samples (speeds held).
    odometry_gaps : int
        Frames whose ego motion spanned a gap between samples longer than ``max_odometry_gap``.
    cross_births : int
        Tracks born from a camera-LiDAR pair of different stamps.
    cycles : int
        Management cycles closed.
    """

    received: dict[str, int] = field(default_factory=lambda: dict.fromkeys(
        ("lidar", "camera", "ego"), 0))
    processed: dict[str, int] = field(default_factory=lambda: dict.fromkeys(SENSORS, 0))
    synchronous: int = 0
    empty: dict[str, int] = field(default_factory=lambda: dict.fromkeys(SENSORS, 0))
    late: dict[str, int] = field(default_factory=lambda: dict.fromkeys(SENSORS, 0))
    duplicate: dict[str, int] = field(default_factory=lambda: dict.fromkeys(SENSORS, 0))
    future: dict[str, int] = field(default_factory=lambda: dict.fromkeys(
        ("lidar", "camera", "ego"), 0))
    ignored: dict[str, int] = field(default_factory=lambda: dict.fromkeys(SENSORS, 0))
    odometry_dropped: int = 0
    ego_extrapolated: int = 0
    odometry_gaps: int = 0
    cross_births: int = 0
    cycles: int = 0


@dataclass(frozen=True)
class StreamFrame:
    """One processed sensor frame.

    Attributes
    ----------
    t : float
        Its stamp [s].
    sensors : tuple of str
        ``("lidar",)``, ``("camera",)`` or ``("lidar", "camera")``.
    tracks : list of Track
        The confirmed tracks right after it, in the ego frame at ``t``.
    report : FrameReport
        What it did (births, deletions, the association of its measurements).
    """

    t: float
    sensors: tuple[str, ...]
    tracks: list[Track]
    report: FrameReport


@dataclass(frozen=True)
class _CrossPairs:
    """Birth candidates across stamps, the camera batch their ``camera_index`` refers to, and
    the leftovers (of sensor ``other``) they came from."""

    births: list[Birth]
    camera: CameraBatch
    other: str
    leftovers: _Leftovers | None


@dataclass
class _Leftovers:
    """The unmatched measurements of a sensor's latest frame, waiting for a partner."""

    t: float
    batch: LidarBatch | CameraBatch
    free: np.ndarray  # bool, (M,): not yet used for a birth


class StreamTracker:
    """Fuses unsynchronised camera, LiDAR and odometry streams (see the module docstring).

    Parameters
    ----------
    config : TrackerConfig, optional
        Tracker settings (``TrackerConfig()`` by default).
    max_delay : float
        How late [s] a message may arrive, relative to the newest stamp seen, and still be
        used; frames are processed that much behind the newest stamp.
    pair_window : float
        Largest stamp difference [s] of a camera-LiDAR pair that may start a track (default
        0.1, about one LiDAR period).
    cycle : float
        Length [s] of the management cycles the M/N rules count.
    noise_period : float
        Step length [s] at which the process noise is :meth:`fusionmot.Tracker.step`'s; a
        step ``dt`` uses ``Q * noise_period / dt`` (module docstring). 0: unscaled.
    group_window : float
        A camera detection of a track updated by a LiDAR frame at most this long before [s]
        gives its heading only (module docstring; default 0.1, one LiDAR period). 0: only
        in a synchronous frame.
    sync_tolerance : float
        LiDAR and camera frames this close [s] are one synchronous frame.
    future_horizon : float
        A stamp more than this [s] past the newest seen is dropped as bad.
    max_odometry_gap : float
        Gaps between odometry samples longer than this [s] are warned about.
    assume_static_ego : bool
        Without any odometry sample, take the ego as standing still instead of refusing.

    Examples
    --------
    >>> from fusionmot import StreamTracker, LidarMeasurement, CameraMeasurement
    >>> st = StreamTracker(max_delay=0.1)
    >>> st.add_ego(0.0, v=0.0, omega=0.0)
    []
    >>> st.add_lidar(0.0, [LidarMeasurement(10.0, 1.0)])
    []
    >>> st.add_camera(0.03, [CameraMeasurement(10.0, 1.0, 0.0, "car", 0.9)])
    []
    >>> [f.sensors for f in st.add_ego(0.2, v=0.0, omega=0.0)]
    [('lidar',), ('camera',)]
    >>> st.stats.cross_births
    1
    """

    def __init__(
        self,
        config: TrackerConfig | None = None,
        *,
        max_delay: float = 0.2,
        pair_window: float = 0.1,
        cycle: float = 0.1,
        noise_period: float = 0.1,
        group_window: float = 0.1,
        sync_tolerance: float = 1e-6,
        future_horizon: float = 10.0,
        max_odometry_gap: float = 0.5,
        assume_static_ego: bool = False,
    ) -> None:
        self._core = Tracker(config)
        self.config = self._core.config
        self.max_delay = nonneg_float("max_delay", max_delay)
        self.pair_window = nonneg_float("pair_window", pair_window)
        self.cycle = positive_float("cycle", cycle)
        self.noise_period = nonneg_float("noise_period", noise_period)
        self.group_window = nonneg_float("group_window", group_window)
        self.sync_tolerance = nonneg_float("sync_tolerance", sync_tolerance)
        self.future_horizon = positive_float("future_horizon", future_horizon)
        self.max_odometry_gap = positive_float("max_odometry_gap", max_odometry_gap)
        self.assume_static_ego = bool(assume_static_ego)
        self.reset()

    # ------------------------------------------------------------------ public API
    def reset(self) -> None:
        """Forget all tracks, buffers, odometry and counts."""
        self._core.reset()
        table = self._core.table
        self._tracks = TrackSet.empty(table.history_length, len(table.names))
        self._t: float | None = None
        self._newest: float | None = None
        self._queue: list[tuple[float, int, str, LidarBatch | CameraBatch]] = []
        self._seq = itertools.count()
        self._odometry = Odometry(self.max_odometry_gap)
        self._t0: float | None = None  # stamp the cycles count from
        self._open = 0  # index of the open cycle
        self._leftovers: dict[str, _Leftovers | None] = dict.fromkeys(SENSORS)
        self._lidar_seen: dict[int, float] = {}  # track id -> stamp of its last LiDAR update
        self._camera_seen: dict[int, float] = {}  # track id -> stamp of its last camera heading
        self._warned: set[str] = set()
        self._pair_attempts = 0
        self._pairs_made = 0
        self.stats = StreamStats()

    @property
    def time(self) -> float | None:
        """Stamp of the last processed frame [s], ``None`` before the first."""
        return self._t

    @property
    def pending(self) -> int:
        """Sensor frames buffered, not yet processed."""
        return len(self._queue)

    def add_ego(self, t: float, v: float, omega: float, vy: float = 0.0) -> list[StreamFrame]:
        """Add an odometry sample: instantaneous speeds at stamp ``t`` [s].

        Parameters
        ----------
        t : float
            Stamp [s].
        v, omega, vy : float
            Forward speed [m/s], yaw rate [rad/s] (counter-clockwise) and leftward speed
            [m/s], in the ego's body frame.

        Returns
        -------
        list of StreamFrame
            The sensor frames this sample released, processed.
        """
        t = _stamp(t)
        for name, value in (("v", v), ("omega", omega), ("vy", vy)):
            finite_float(f"add_ego {name}", value)
        self.stats.received["ego"] += 1
        if self._too_far_ahead("ego", t):
            return []
        if (self._t is not None and t < self._t) or not self._odometry.add(t, v, omega, vy):
            self.stats.odometry_dropped += 1
            self._warn_once("odometry", f"odometry sample at t={t!r} dropped: older than the "
                            f"last processed frame ({self._t!r}) or a repeated stamp")
            return []
        self._seen(t)
        return self._release()

    def add_lidar(self, t: float, measurements: Sequence[LidarMeasurement]) -> list[StreamFrame]:
        """Add one LiDAR scan's measurements, stamped at capture time ``t`` [s]; returns the
        frames this released, processed. ValueError for a bad measurement (see
        :meth:`fusionmot.Tracker.step`)."""
        t = _stamp(t)
        batch = lidar_batch(measurements, "lidar")
        return self._add("lidar", t, batch)

    def add_camera(
        self, t: float, measurements: Sequence[CameraMeasurement]
    ) -> list[StreamFrame]:
        """Add one image's detections, stamped at capture time ``t`` [s]; returns the frames
        this released, processed. ValueError for a bad detection."""
        t = _stamp(t)
        batch = camera_batch(measurements, self._core.table, "camera")
        return self._add("camera", t, batch)

    def flush(self) -> list[StreamFrame]:
        """Process every buffered frame now (the end of a recording)."""
        return self._release(force=True)

    def tracks(self, t: float | None = None, include_tentative: bool = False) -> list[Track]:
        """The confirmed tracks predicted to ``t`` [s] (default: the last processed stamp), in
        the ego frame at ``t``, with the odometry up to ``t``. Changes nothing.

        Raises ValueError for ``t`` before the last processed frame.
        """
        tracks, names = self._tracks, self._core.table.names
        rows = list(range(len(tracks))) if include_tentative else (
            tracks.status == CONFIRMED
        ).nonzero()[0].tolist()
        if t is None or self._t is None:
            return tracks.snapshots(rows, names)
        t = _stamp(t)
        if t < self._t:
            raise ValueError(
                f"tracks(t={t!r}): t is before the last processed frame ({self._t!r}); "
                "the tracker cannot predict backwards"
            )
        if t == self._t or not rows:
            return tracks.snapshots(rows, names)
        tracks = tracks.select(np.asarray(rows, dtype=int))
        tracks = self._predict(tracks, t - self._t, self._ego(self._t, t, count=False)).freeze()
        return tracks.snapshots(list(range(len(tracks))), names)

    # ------------------------------------------------------------------ buffering
    def _add(self, sensor: str, t: float, batch: LidarBatch | CameraBatch) -> list[StreamFrame]:
        self.stats.received[sensor] += 1
        mode = self.config.mode
        if (mode == "camera" and sensor == "lidar") or (mode == "lidar" and sensor == "camera"):
            self.stats.ignored[sensor] += 1
            return []
        if self._too_far_ahead(sensor, t):
            return []
        if self._t is not None and t <= self._t:
            self.stats.late[sensor] += 1
            self._warn_once(f"late-{sensor}", f"{sensor} frame at t={t!r} dropped: not newer "
                            f"than the last processed frame (t={self._t!r}); raise max_delay "
                            f"(now {self.max_delay} s) if such delays are normal")
            return []
        if any(s == sensor and abs(q - t) <= self.sync_tolerance for q, _, s, _ in self._queue):
            self.stats.duplicate[sensor] += 1
            self._warn_once(f"dup-{sensor}", f"second {sensor} frame at t={t!r} dropped")
            return []
        heapq.heappush(self._queue, (t, next(self._seq), sensor, batch))
        self._seen(t)
        return self._release()

    def _too_far_ahead(self, stream: str, t: float) -> bool:
        if self._newest is not None and t > self._newest + self.future_horizon:
            self.stats.future[stream] += 1
            self._warn_once(f"future-{stream}", f"{stream} message at t={t!r} dropped: more "
                            f"than future_horizon={self.future_horizon} s past the newest "
                            f"stamp seen ({self._newest!r})")
            return True
        return False

    def _seen(self, t: float) -> None:
        self._newest = t if self._newest is None else max(self._newest, t)

    def _release(self, force: bool = False) -> list[StreamFrame]:
        out: list[StreamFrame] = []
        while self._queue:
            t = self._queue[0][0]
            if not force and self._newest - t < self.max_delay:
                break
            if self._t is not None and not (len(self._odometry) or self.assume_static_ego):
                self._ego(self._t, t)  # raises (no odometry) before anything is popped
            frame: dict[str, LidarBatch | CameraBatch] = {}
            while self._queue and self._queue[0][0] - t <= self.sync_tolerance:
                _, _, sensor, batch = heapq.heappop(self._queue)
                frame[sensor] = batch
            out.append(self._process(t, frame))
        return out

    # ------------------------------------------------------------------ one frame
    def _process(self, s: float, frame: dict[str, LidarBatch | CameraBatch]) -> StreamFrame:
        core, table = self._core, self._core.table
        lid = frame.get("lidar", empty_lidar())
        cam = frame.get("camera", empty_camera())
        sensors = tuple(k for k in SENSORS if k in frame)
        for k in sensors:
            self.stats.processed[k] += 1
            self.stats.empty[k] += len(frame[k]) == 0
        self.stats.synchronous += len(sensors) == 2
        deleted: list[int] = []
        tracks = self._close_cycles_before(s, deleted)
        dt = 0.0 if self._t is None else s - self._t
        ego = self._ego(self._t, s) if dt > 0 else EgoMotion(0.0, 0.0)
        before = tracks
        # predicted here with the step's noise (module docstring), so advance() does not
        out = core.advance(self._predict(tracks, dt, ego), lid, cam, 0.0, ego, s,
                           self._grouped(s, sensors, tracks, "camera", self._lidar_seen),
                           self._grouped(s, sensors, tracks, "lidar", self._camera_seen))
        self._saw(s, tracks, out.association)
        if self.config.mode == "fused" and len(sensors) == 1:
            cross = self._cross_pairs(s, sensors[0], frame[sensors[0]], out.association)
            births, batch = admit(cross.births, out.after.X[:, :2], table), cross.camera
            if births:
                self._use(cross, births)
        else:
            births, batch = admit(core.birth_candidates(lid, cam, out), out.after.X[:, :2],
                                  table), cam  # fmt: skip
            if self.config.mode == "fused":
                sets = out.association
                n_pairs = len(sets.lidar_camera)
                self._watch_pairs(len(sets.unmatched_lidar) + n_pairs,
                                  len(sets.unmatched_camera) + n_pairs, n_pairs)  # fmt: skip
        born = core.born(births, batch, fresh=True)
        self._keep_leftovers(s, sensors, lid, cam, out.association)
        tracks = out.after.concat(born)
        if self._t0 is None:
            self._t0 = s
        if self._at_cycle_end(s):
            tracks = self._close(tracks, deleted)
        for i in deleted:
            self._lidar_seen.pop(i, None)
            self._camera_seen.pop(i, None)
        self._tracks = tracks.freeze()
        self._t = s
        self._odometry.forget_before(s - self.pair_window)  # leftovers may need them
        report = FrameReport(s, dt, out.association, born.ids.tolist(), deleted, out.flipped,
                             before.ids.tolist(), out.anchored)  # fmt: skip
        return StreamFrame(s, sensors, self.tracks(), report)

    def _predict(self, tracks: TrackSet, dt: float, ego: EgoMotion) -> TrackSet:
        """``tracks`` predicted over ``dt`` [s] with ``Q * noise_period / dt`` (module
        docstring). Raises ValueError if the states overflow (an extreme ``dt`` or ``ego``)."""
        if not len(tracks) or dt <= 0.0:
            return tracks
        scale = math.sqrt(self.noise_period / dt) if self.noise_period > 0.0 else 1.0
        with np.errstate(over="ignore", invalid="ignore"):
            X, P, vel = predict(tracks.X, tracks.P, tracks.cls, dt, ego, self._core.table,
                                self.config, tracks.heading_unknown,
                                (tracks.velocity, tracks.velocity_cov, tracks.velocity_cross),
                                noise_scale=scale)  # fmt: skip
        if not (np.isfinite(X).all() and np.isfinite(P).all()):
            raise ValueError(
                f"frame rejected: the track states overflow when predicted over dt={dt!r} s "
                f"with ego={ego!r}; the stamps or the odometry are out of any physical range"
            )
        return tracks.replace(X=X, P=P, velocity=vel[0], velocity_cov=vel[1],
                              velocity_cross=vel[2])  # fmt: skip

    def _grouped(
        self, s: float, sensors: tuple[str, ...], tracks: TrackSet, alone: str,
        seen: dict[int, float],
    ) -> np.ndarray | None:
        """(N,) bool for a frame of sensor ``alone`` only at ``s``: the tracks that ``seen``
        (the other sensor's last updates) shows updated at most ``group_window`` before, as
        if in one frame with it (module docstring); None for none. A camera frame: they take
        the camera heading only; a LiDAR frame: they get no yaw-rate prior."""
        if sensors != (alone,) or self.config.mode != "fused" or not self.group_window:
            return None
        limit = s - self.group_window * (1.0 + _CYCLE_TOL)
        return np.array([seen.get(i, -math.inf) >= limit for i in tracks.ids.tolist()], bool)

    def _saw(self, s: float, tracks: TrackSet, assoc) -> None:
        """Remember which tracks this frame's LiDAR measurements and camera headings
        updated."""
        ids = tracks.ids
        for i in ids[[j for _, j in assoc.lidar_track] + [j for _, _, j in assoc.groups]].tolist():
            self._lidar_seen[i] = s
        for i in ids[[j for _, j in assoc.camera_track] + [j for _, _, j in assoc.groups]].tolist():
            self._camera_seen[i] = s

    def _ego(self, t0: float | None, t1: float, count: bool = True) -> EgoMotion:
        """The ego's motion over ``[t0, t1]`` from the odometry (warned where extrapolated)."""
        if t0 is None or t1 <= t0:
            return EgoMotion(0.0, 0.0)
        if not len(self._odometry):
            if self.assume_static_ego:
                return EgoMotion(0.0, 0.0)
            raise ValueError(
                f"no odometry to predict the tracks from t={t0!r} to t={t1!r}: call add_ego() "
                "with the ego's speeds, or build the StreamTracker with assume_static_ego=True"
            )
        ego, quality = self._odometry.motion(t0, t1)
        if count and quality.extrapolated > 0:
            self.stats.ego_extrapolated += 1
            self._warn_once("extrapolated", f"odometry ends before t={t1!r}: the ego's last "
                            f"speeds are held for {quality.extrapolated:.3f} s")
        if count and quality.longest_gap > self.max_odometry_gap:
            self.stats.odometry_gaps += 1
            self._warn_once("gap", f"odometry gap of {quality.longest_gap:.3f} s (more than "
                            f"max_odometry_gap={self.max_odometry_gap}) before t={t1!r}: the "
                            "speeds are interpolated across it")
        return ego

    # ------------------------------------------------------------------ M/N cycles
    def _cycle_index(self, s: float) -> int:
        return math.ceil((s - self._t0) / self.cycle - _CYCLE_TOL)

    def _at_cycle_end(self, s: float) -> bool:
        end = self._t0 + self._open * self.cycle
        return abs(s - end) <= _CYCLE_TOL * self.cycle

    def _close_cycles_before(self, s: float, deleted: list[int]) -> TrackSet:
        tracks = self._tracks
        if self._t0 is None:
            return tracks
        k = self._cycle_index(s)
        while self._open < k:  # the first one may hold hits, the others are misses
            tracks = self._close(tracks, deleted)
        return tracks

    def _close(self, tracks: TrackSet, deleted: list[int]) -> TrackSet:
        tracks = close_cycle(tracks, self._core.table)
        gone = tracks.status == DELETED
        deleted.extend(tracks.ids[gone].tolist())
        self._open += 1
        self.stats.cycles += 1
        return tracks.select(~gone) if gone.any() else tracks

    # ------------------------------------------------------------------ births across stamps
    def _cross_pairs(
        self, s: float, sensor: str, batch: LidarBatch | CameraBatch, assoc
    ) -> _CrossPairs:
        """Birth candidates from this single-sensor frame's unmatched measurements and the other
        sensor's latest leftovers (see the module docstring)."""
        other = "camera" if sensor == "lidar" else "lidar"
        left = self._leftovers[other]
        free_now = np.array(
            assoc.unmatched_lidar if sensor == "lidar" else assoc.unmatched_camera, dtype=int
        )
        camera = batch if sensor == "camera" else empty_camera()
        if left is None or s - left.t > self.pair_window or not left.free.any():
            return _CrossPairs([], camera, other, None)
        dt = s - left.t
        pose = self._odometry.pose_change(left.t, s)[0] if len(self._odometry) else (
            Pose2D(0.0, 0.0, 0.0)
        )
        table = self._core.table
        if sensor == "lidar":
            lid, cam = batch, _moved_camera(left.batch, pose)
            free_l, free_c = free_now, left.free.nonzero()[0]
        else:
            lid, cam = _moved_lidar(left.batch, pose), batch
            free_l, free_c = left.free.nonzero()[0], free_now
        if not (free_l.size and free_c.size):
            return _CrossPairs([], cam, other, left)
        growth = _GATE_SIGMAS * table.init_sigma_v[cam.cls] * dt
        stages = TrackStages(np.zeros(0, int), np.zeros(0, int), free_l, free_c, [])
        pairs = lidar_camera_stage(stages, lid, cam, table, self._core.lidar_origin,
                                   self._core.use_surface, growth)  # fmt: skip
        self._watch_pairs(free_l.size, free_c.size, len(pairs.sets.lidar_camera))
        births = fused_births(lid, cam, pairs.sets, pairs.camera_offset,
                              pairs.camera_offset_cov, self._core.birth_context)  # fmt: skip
        if sensor == "camera":  # the position is the older cluster's: the object moved since
            births = [dataclasses.replace(b, cov=b.cov + _position_var(
                (table.init_sigma_v[b.cls] * dt) ** 2)) for b in births]  # fmt: skip
        return _CrossPairs(births, cam, other, left)

    def _use(self, cross: _CrossPairs, births: list[Birth]) -> None:
        """Mark the leftovers that admitted cross births used: they start no second track."""
        for b in births:
            cross.leftovers.free[b.camera_index if cross.other == "camera" else b.lidar_index] = (
                False
            )
        self.stats.cross_births += len(births)

    def _keep_leftovers(
        self, s: float, sensors: tuple[str, ...], lid: LidarBatch, cam: CameraBatch, assoc
    ) -> None:
        """This frame's unmatched measurements wait for a partner from the other sensor."""
        if self.config.mode != "fused":
            return
        if "lidar" in sensors:
            free = np.zeros(len(lid), dtype=bool)
            free[assoc.unmatched_lidar] = True
            free[assoc.extra_lidar] = False  # fragments of tracked objects
            self._leftovers["lidar"] = _Leftovers(s, lid, free)
        if "camera" in sensors:
            free = np.zeros(len(cam), dtype=bool)
            free[assoc.unmatched_camera] = True
            self._leftovers["camera"] = _Leftovers(s, cam, free)

    def _watch_pairs(self, n_lidar: int, n_camera: int, n_pairs: int) -> None:
        """Watch for the silent failure of fused mode: measurements of both sensors, frame after
        frame, and never a pair that passes the gate."""
        if not (n_lidar and n_camera):
            return
        self._pair_attempts += 1
        self._pairs_made += n_pairs
        limit = self.config.pair_warning_frames
        if limit and self._pairs_made == 0 and self._pair_attempts >= limit:
            self._warn_once("no-pairs", no_pair_message(self._pair_attempts))

    def _warn_once(self, key: str, message: str) -> None:
        if key in self._warned:
            logger.debug(message)
            return
        self._warned.add(key)
        logger.warning(message)


def _position_var(var: float) -> np.ndarray:
    """(5, 5) with ``var`` on the x and y diagonal."""
    out = np.zeros((5, 5))
    out[0, 0] = out[1, 1] = var
    return out


def _stamp(t: object) -> float:
    if isinstance(t, bool) or not isinstance(t, (int, float, np.integer, np.floating)):
        raise ValueError(f"stamp must be a real number [s], got {t!r} ({type(t).__name__})")
    return finite_float("stamp", t)


def _moved_lidar(b: LidarBatch, pose: Pose2D) -> LidarBatch:
    """A LiDAR batch moved into the ego frame at the end of ``pose``."""
    rot = pose.rotation_to_end()
    cov = rot @ b.cov @ rot.T if len(b) else b.cov
    points = [None if p is None else pose.to_end_frame(p) for p in b.points]
    return LidarBatch(pose.to_end_frame(b.pos), cov, b.has_cov, points, b.surface)


def _moved_camera(b: CameraBatch, pose: Pose2D) -> CameraBatch:
    """A camera batch moved into the ego frame at the end of ``pose``."""
    J = np.eye(3)
    J[:2, :2] = pose.rotation_to_end()
    R = J @ b.R @ J.T if len(b) else b.R
    psi = np.arctan2(np.sin(b.psi - pose.theta), np.cos(b.psi - pose.theta))
    return CameraBatch(b.meas, pose.to_end_frame(b.pos), psi, b.cls, b.score, R, b.dims,
                       b.has_dims, b.height, b.box2d, b.has_other)  # fmt: skip
