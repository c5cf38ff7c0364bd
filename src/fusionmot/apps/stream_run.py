"""Timed sensor frames -> :class:`fusionmot.StreamTracker` -> the tracks at output stamps.

The one loop between measured sensor messages and a stream tracker, shared by
``fusionmot track`` (a recording, read in stamp order) and ``fusionmot demo --async`` (the
simulator's messages in arrival order, three trackers: fused, camera, LiDAR). A
:class:`StreamRun` takes each message as it comes (:meth:`~StreamRun.add_ego`,
:meth:`~StreamRun.add_lidar`, :meth:`~StreamRun.add_camera`) and returns, in time order, the
sensor frames it processed (:class:`fusionmot.tracking.StreamFrame`) and the outputs that
became due (:class:`Output`): the confirmed tracks at an output stamp ``s``, from every frame
captured up to ``s``, predicted to ``s``. Output stamps are the LiDAR stamps (the truth of a
simulated drive is at those), or with ``rate`` the multiples of ``1 / rate``.

Why the loop releases the frames itself: a StreamTracker processes a frame once the newest
stamp seen is ``max_delay`` past it, inside the call that made it so, possibly several frames
in one call. An output at ``s`` must come after every frame up to ``s`` and before any later
one, which the tracker's own release cannot give (a camera-only tracker processes no frame at
a LiDAR stamp at all). So :class:`StreamRun` applies the tracker's release rule itself: it
buffers the frames and the output stamps together in stamp order and, once the newest stamp
is ``max_delay`` past the earliest, hands the tracker that frame (with any frame within
``sync_tolerance``: a synchronous pair) and flushes it, or reads the tracks at that output
stamp. The tracker is built with a hold longer than any run, so it never releases a frame on
its own; what it processes, and when, is what it would process fed the same messages with
``max_delay`` (tested), and its :attr:`~fusionmot.tracking.StreamTracker.stats` count the
same: frames of the sensor a single-modality mode does not use are handed to it as they
arrive (it counts them ``ignored``), duplicates with their original (it counts them), and
``late`` frames (not newer than the last processed one) and ``future`` messages (more than
``future_horizon`` past the newest stamp) are dropped and counted here.

A bad measurement raises its ``ValueError`` when its frame is handed to the tracker, i.e.
from the call that released it, not from the call that added it.
"""

from __future__ import annotations

import heapq
import itertools
import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from .._validate import finite_float, nonneg_float, positive_float

if TYPE_CHECKING:
    from ..tracking import StreamFrame, StreamTracker, TrackerConfig
    from ..types import CameraMeasurement, LidarMeasurement, Track

__all__ = ["StreamSettings", "Output", "StreamRun", "stream_tracker"]

logger = logging.getLogger(__name__)

#: The tracker's own ``max_delay`` [s]: longer than any recording, so it releases nothing.
_HOLD = 1e12
#: Tolerance [s] of a ``rate`` output at the last processed stamp (``fusionmot track``'s).
_RATE_TOL = 1e-9


@dataclass(frozen=True)
class StreamSettings:
    """The ``stream:`` section: the :class:`fusionmot.StreamTracker` settings (see there).

    Attributes
    ----------
    max_delay : float
        How late [s] a frame may be and still be used: frames are processed, and outputs
        made, this much behind the newest stamp seen.
    pair_window, cycle, noise_period, group_window, sync_tolerance, future_horizon, \
max_odometry_gap : float
        As :class:`fusionmot.StreamTracker` [s].
    """

    max_delay: float = 0.2
    pair_window: float = 0.1
    cycle: float = 0.1
    noise_period: float = 0.1
    group_window: float = 0.1
    sync_tolerance: float = 1e-6
    future_horizon: float = 10.0
    max_odometry_gap: float = 0.5

    def __post_init__(self) -> None:
        for name in ("max_delay", "pair_window", "noise_period", "group_window",
                     "sync_tolerance"):
            nonneg_float(f"stream.{name}", getattr(self, name))
        for name in ("cycle", "future_horizon", "max_odometry_gap"):
            positive_float(f"stream.{name}", getattr(self, name))


def stream_tracker(
    config: TrackerConfig | None = None,
    settings: StreamSettings | None = None,
    assume_static_ego: bool = False,
    max_delay: float | None = None,
) -> StreamTracker:
    """A :class:`fusionmot.StreamTracker` with ``settings`` (its ``max_delay`` unless
    ``max_delay`` is given)."""
    from ..tracking import StreamTracker

    s = StreamSettings() if settings is None else settings
    return StreamTracker(config, max_delay=s.max_delay if max_delay is None else max_delay,
                         pair_window=s.pair_window, cycle=s.cycle,
                         noise_period=s.noise_period, group_window=s.group_window,
                         sync_tolerance=s.sync_tolerance, future_horizon=s.future_horizon,
                         max_odometry_gap=s.max_odometry_gap,
                         assume_static_ego=assume_static_ego)


@dataclass(frozen=True)
class Output:
    """The confirmed tracks at one output stamp.

    Attributes
    ----------
    t : float
        The output stamp [s].
    tracks : list of Track
        Confirmed tracks in the ego frame at ``t``, predicted to ``t`` from the last frame
        processed (at or before ``t``).
    """

    t: float
    tracks: list[Track]


#: Order of buffered items of one stamp: frames before the output at that stamp.
_FRAME, _OUTPUT = 0, 1


class StreamRun:
    """Feeds one :class:`fusionmot.StreamTracker` and reads its tracks at output stamps
    (module docstring).

    Parameters
    ----------
    config : TrackerConfig, optional
        The tracker (its ``mode`` says which sensors it uses).
    settings : StreamSettings, optional
        Release delay and the tracker's stream settings (defaults: :class:`StreamSettings`).
    rate : float, optional
        Output at the multiples of ``1 / rate`` [Hz] from the first stamp on, instead of at
        the LiDAR stamps.
    assume_static_ego : bool
        As :class:`fusionmot.StreamTracker`.

    Attributes
    ----------
    tracker : StreamTracker
        The tracker (its ``stats`` count what it received, processed and dropped).
    missed_outputs : int
        LiDAR output stamps that could not be served (the tracker had processed a later
        frame when the LiDAR frame arrived).

    Examples
    --------
    >>> from fusionmot import CameraMeasurement, TrackerConfig
    >>> run = StreamRun(TrackerConfig(mode="camera"), StreamSettings(max_delay=0.1))
    >>> out = []
    >>> for k in range(6):
    ...     t = 0.05 * k
    ...     out += run.add_ego(t, v=5.0, omega=0.0)
    ...     out += run.add_camera(t + 0.01, [CameraMeasurement(20.0, 0.0, 0.0, "car", 0.9)])
    ...     if k % 2 == 0:  # a camera-only tracker ignores the scan, but outputs at its stamp
    ...         out += run.add_lidar(t, [])
    >>> out += run.finish()
    >>> [round(o.t, 2) for o in out if isinstance(o, Output)]
    [0.0, 0.1, 0.2]
    >>> run.tracker.stats.processed, run.tracker.stats.ignored
    ({'lidar': 0, 'camera': 6}, {'lidar': 3, 'camera': 0})
    """

    def __init__(
        self,
        config: TrackerConfig | None = None,
        settings: StreamSettings | None = None,
        *,
        rate: float | None = None,
        assume_static_ego: bool = False,
    ) -> None:
        self.settings = StreamSettings() if settings is None else settings
        if not isinstance(self.settings, StreamSettings):
            raise ValueError(f"settings must be a StreamSettings, got {self.settings!r}")
        self.rate = None if rate is None else positive_float("rate", rate)
        self.tracker = stream_tracker(config, self.settings, assume_static_ego, max_delay=_HOLD)
        self.max_delay = self.settings.max_delay
        self.missed_outputs = 0
        self._heap: list[tuple[float, int, int, str, Any]] = []
        self._seq = itertools.count()
        self._newest: float | None = None
        self._next_rate: float | None = None  # the next rate output stamp
        self._last_output: float | None = None
        self._warned: set[str] = set()

    # ------------------------------------------------------------------ input
    @property
    def mode(self) -> str:
        """The tracker's mode (``fused``, ``camera`` or ``lidar``)."""
        return self.tracker.config.mode

    def add_ego(self, t: float, v: float, omega: float,
                vy: float = 0.0) -> list[StreamFrame | Output]:
        """An odometry sample (as :meth:`fusionmot.StreamTracker.add_ego`); returns what it
        released, in time order."""
        t = finite_float("odometry stamp", t)
        self._start(t)
        if self._future("ego", t):
            return []
        held = self.tracker.add_ego(t, v, omega, vy)
        assert not held, "the held tracker released frames on its own"
        self._seen(t)
        return self._release()

    def add_lidar(self, t: float,
                  measurements: Sequence[LidarMeasurement]) -> list[StreamFrame | Output]:
        """One LiDAR scan's measurements at capture stamp ``t`` [s]; with ``rate`` unset, also
        an output stamp. Returns what it released, in time order."""
        return self._add("lidar", t, measurements)

    def add_camera(self, t: float,
                   measurements: Sequence[CameraMeasurement]) -> list[StreamFrame | Output]:
        """One image's detections at capture stamp ``t`` [s]; returns what it released."""
        return self._add("camera", t, measurements)

    def finish(self) -> list[StreamFrame | Output]:
        """Process everything buffered (the end of the messages) and make the outputs due up
        to the last processed frame."""
        return self._release(force=True)

    # ------------------------------------------------------------------ buffering
    def _start(self, t: float) -> None:
        if self.rate is not None and self._next_rate is None:
            self._next_rate = math.ceil(t * self.rate - 1e-9) / self.rate

    def _seen(self, t: float) -> None:
        self._newest = t if self._newest is None else max(self._newest, t)

    def _future(self, stream: str, t: float) -> bool:
        horizon = self.settings.future_horizon
        if self._newest is None or t <= self._newest + horizon:
            return False
        stats = self.tracker.stats
        stats.received[stream] += 1
        stats.future[stream] += 1
        self._warn_once(f"future-{stream}", f"{stream} message at t={t!r} dropped: more than "
                        f"future_horizon={horizon} s past the newest stamp seen "
                        f"({self._newest!r})")
        return True

    def _add(self, sensor: str, t: float, measurements: Sequence[Any]) -> list[Any]:
        t = finite_float(f"{sensor} stamp", t)
        self._start(t)
        if self._future(sensor, t):
            return []
        if self.rate is None and sensor == "lidar":
            self._request(t)
        if (self.mode, sensor) in (("camera", "lidar"), ("lidar", "camera")):
            held = getattr(self.tracker, f"add_{sensor}")(t, measurements)  # counts it
            assert not held, "the held tracker released frames on its own"
            return self._release()
        done = self.tracker.time
        if done is not None and t <= done:
            stats = self.tracker.stats
            stats.received[sensor] += 1
            stats.late[sensor] += 1
            self._warn_once(f"late-{sensor}", f"{sensor} frame at t={t!r} dropped: not newer "
                            f"than the last processed frame (t={done!r}); raise max_delay "
                            f"(now {self.max_delay} s) if such delays are normal")
            return self._release()
        heapq.heappush(self._heap, (t, _FRAME, next(self._seq), sensor, measurements))
        self._seen(t)
        return self._release()

    def _request(self, t: float) -> None:
        """Output at ``t`` (a LiDAR stamp), if the tracker has not passed it."""
        done = self.tracker.time
        if done is not None and t < done:
            self.missed_outputs += 1
            self._warn_once("missed", f"no output at the LiDAR stamp t={t!r}: the tracker had "
                            f"processed a frame at t={done!r} when it arrived")
            return
        heapq.heappush(self._heap, (t, _OUTPUT, next(self._seq), "output", None))

    def _due(self, t: float) -> bool:
        # the tracker's rule, the same float expression: processed once newest - t >= delay
        return self._newest is not None and not self._newest - t < self.max_delay

    def _release(self, force: bool = False) -> list[Any]:
        out: list[Any] = []
        tol = self.settings.sync_tolerance
        while True:
            r = self._next_rate
            if self._heap and (r is None or self._heap[0][0] <= r + tol):
                t = self._heap[0][0]
                if not (force or self._due(t)):
                    break
                stamps = []
                while self._heap and self._heap[0][0] - t <= tol:  # the tracker's grouping
                    s, kind, _, sensor, meas = heapq.heappop(self._heap)
                    if kind == _OUTPUT:
                        stamps.append(s)
                        continue
                    held = getattr(self.tracker, f"add_{sensor}")(s, meas)
                    assert not held, "the held tracker released frames on its own"
                out += self.tracker.flush()
                for s in stamps:
                    out += self._output(s)
                continue
            if r is None:
                break
            if force and not self._heap:  # the end: rate outputs up to the last frame
                last = self.tracker.time
                if last is None or r > last + _RATE_TOL:
                    break
            elif not (force or self._due(r)):
                break
            out += self._output(r)
            self._next_rate = (round(r * self.rate) + 1) / self.rate
        return out

    def _output(self, t: float) -> list[Output]:
        if self._last_output is not None and abs(t - self._last_output) <= \
                self.settings.sync_tolerance:
            return []  # a second LiDAR frame at a stamp already output
        done = self.tracker.time
        self._last_output = t
        return [Output(t, self.tracker.tracks(t if done is None else max(t, done)))]

    def _warn_once(self, key: str, message: str) -> None:
        if key in self._warned:
            logger.debug(message)
            return
        self._warned.add(key)
        logger.warning(message)
