"""Sensor timing: each sensor at its own rate and phase, each message late by a random latency.

A real car does not trigger its LiDAR, camera and odometry together, and every message reaches
the computer some time after it was captured. :class:`TimingConfig` describes that per sensor
(``lidar``, ``camera``, ``odometry``):

* **stamps** (capture times) ``phase + k / rate`` for ``k = 0, 1, ...`` up to the duration;
* **latency** (arrival minus capture) drawn per message from a normal distribution
  ``N(mean, std^2)`` truncated below at ``min`` (seeded), independently per message, so a
  late message can arrive after the sensor's next one.

It is the ``timing:`` section of a scenario file (strict keys); without one,
:func:`load_timing` falls back to the packaged preset ``configs/async_timing.yaml``
(:data:`DEFAULT_TIMING`: LiDAR 10 Hz, 50 +- 20 ms; camera 15 Hz at a 13 ms phase, 100 +- 30 ms;
odometry 50 Hz, 5 +- 2 ms)::

    timing:
      lidar:    {rate: 10.0, phase: 0.0,   latency: {mean: 0.05,  std: 0.02,  min: 0.01}}
      camera:   {rate: 15.0, phase: 0.013, latency: {mean: 0.10,  std: 0.03,  min: 0.03}}
      odometry: {rate: 50.0, phase: 0.0,   latency: {mean: 0.005, std: 0.002, min: 0.001}}

Two layers turn a :class:`~fusionmot.sim.scenario.Scenario` and a timing into messages:

:func:`sensor_events`
    The messages in **arrival order** (``stamp + latency``; ties by stamp, then lidar, camera,
    odometry), each with its capture stamp, its sensor and what a sensor model needs: the
    scenario's :class:`~fusionmot.sim.scenario.Frame` at the stamp (world and truth) for
    LiDAR and camera, the ego's instantaneous speeds and map pose for odometry. No sensor
    noise; the truth at every LiDAR stamp is the LiDAR events' ``frame.truth``.
:class:`SensorStream`
    The same events with the simulated raw data: the LiDAR scan
    (:class:`~fusionmot.sim.lidar.LidarSimulator`), the detection-noise model's detections
    (:class:`~fusionmot.sim.camera.CameraNoiseModel`) and/or the rendered image, and for
    evaluation the LiDAR returns and camera-visible fraction of every agent at each LiDAR
    stamp. The data are computed in **stamp order** (a sensor's noise, e.g. the camera
    model's AR(1) errors, evolves from one capture to the next) and handed out in arrival
    order, with a look-ahead of one latency.

Seeds: every draw is seeded from ``seed``: latencies ``[seed, 4]`` (one independent stream per
sensor, so a shorter run's latencies are a prefix of a longer one's), LiDAR noise ``[seed, 1]``,
the detection-noise model ``[seed, 2]`` and the renderer ``[seed, 3]``, the streams
``fusionmot demo`` uses for the same seed.
"""

from __future__ import annotations

import heapq
import math
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .._validate import nonneg_float, positive_float
from ..config import from_dict, load_yaml, packaged_config
from ..geometry import CameraCalib
from ..types import CameraMeasurement, EgoMotion
from .lidar import LidarScan
from .scenario import Frame, Scenario

if TYPE_CHECKING:
    from .camera import CameraNoiseConfig

__all__ = [
    "SENSORS",
    "LatencyConfig",
    "SensorTiming",
    "TimingConfig",
    "DEFAULT_TIMING",
    "TIMING_PRESET",
    "load_timing",
    "Sample",
    "schedule",
    "SensorEvent",
    "sensor_events",
    "SensorMessage",
    "SensorStream",
]

#: The timed sensors, in the order that breaks ties between equal arrival times and stamps.
SENSORS = ("lidar", "camera", "odometry")

#: The packaged timing preset (a config name for :func:`fusionmot.config.packaged_config`).
TIMING_PRESET = "async_timing"

_STAMP_TOL = 1e-9  # [s]: a stamp this close past the duration is still in


@dataclass(frozen=True)
class LatencyConfig:
    """Latency of a sensor's messages: ``N(mean, std^2)`` truncated below at ``min`` [s].

    Attributes
    ----------
    mean, std : float
        Mean and standard deviation [s] of the untruncated normal.
    min : float
        Smallest latency [s] (no message arrives before it was captured plus this).
    """

    mean: float = 0.0
    std: float = 0.0
    min: float = 0.0

    def __post_init__(self) -> None:
        nonneg_float("LatencyConfig.mean", self.mean)
        nonneg_float("LatencyConfig.std", self.std)
        nonneg_float("LatencyConfig.min", self.min)
        if self.min > self.mean:
            raise ValueError(
                f"LatencyConfig.min must be <= mean = {self.mean} s, got {self.min}"
            )

    def sample(self, n: int, rng: np.random.Generator | int | None = None) -> np.ndarray:
        """``n`` latencies [s], shape (n,), from the truncated normal (``mean`` if ``std = 0``)."""
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
            raise ValueError(f"n must be an int >= 0, got {n!r}")
        if self.std == 0.0:
            return np.full(int(n), float(self.mean))
        from scipy.stats import truncnorm

        a = (self.min - self.mean) / self.std
        return np.asarray(truncnorm.rvs(a, np.inf, loc=self.mean, scale=self.std, size=int(n),
                                        random_state=np.random.default_rng(rng)), dtype=float)


@dataclass(frozen=True)
class SensorTiming:
    """When one sensor captures and how late its messages arrive.

    Attributes
    ----------
    rate : float
        Capture rate [Hz].
    phase : float
        First capture stamp [s], in ``[0, 1 / rate)``.
    latency : LatencyConfig
        Arrival minus capture time.
    """

    rate: float
    phase: float = 0.0
    latency: LatencyConfig = field(default_factory=LatencyConfig)

    def __post_init__(self) -> None:
        positive_float("SensorTiming.rate", self.rate)
        if not 0.0 <= nonneg_float("SensorTiming.phase", self.phase) < 1.0 / self.rate:
            raise ValueError(
                f"SensorTiming.phase must be in [0, 1/rate = {1.0 / self.rate}) s, "
                f"got {self.phase}"
            )
        if not isinstance(self.latency, LatencyConfig):
            raise ValueError(
                f"SensorTiming.latency must be a LatencyConfig, got {self.latency!r}"
            )

    def stamps(self, duration: float) -> np.ndarray:
        """Capture stamps ``phase + k / rate`` [s] in ``[0, duration]``, shape (n,)."""
        nonneg_float("duration", duration)
        n = int(math.floor((duration - self.phase) * self.rate + _STAMP_TOL * self.rate)) + 1
        return self.phase + np.arange(max(n, 0)) / self.rate


def _default_sensor(name: str) -> SensorTiming:
    return {
        "lidar": SensorTiming(10.0, 0.0, LatencyConfig(0.05, 0.02, 0.01)),
        "camera": SensorTiming(15.0, 0.013, LatencyConfig(0.10, 0.03, 0.03)),
        "odometry": SensorTiming(50.0, 0.0, LatencyConfig(0.005, 0.002, 0.001)),
    }[name]


@dataclass(frozen=True)
class TimingConfig:
    """Per-sensor timing (the ``timing:`` section of a scenario; module docstring).

    The defaults are the packaged async preset: LiDAR 10 Hz with 50 +- 20 ms latency, camera
    15 Hz at a 13 ms phase with 100 +- 30 ms, odometry 50 Hz with 5 +- 2 ms.
    """

    lidar: SensorTiming = field(default_factory=lambda: _default_sensor("lidar"))
    camera: SensorTiming = field(default_factory=lambda: _default_sensor("camera"))
    odometry: SensorTiming = field(default_factory=lambda: _default_sensor("odometry"))

    def __post_init__(self) -> None:
        for name in SENSORS:
            if not isinstance(getattr(self, name), SensorTiming):
                raise ValueError(
                    f"TimingConfig.{name} must be a SensorTiming, got {getattr(self, name)!r}"
                )

    def sensor(self, name: str) -> SensorTiming:
        """The timing of sensor ``name`` (one of :data:`SENSORS`)."""
        if name not in SENSORS:
            raise ValueError(f"sensor must be one of {SENSORS}, got {name!r}")
        return getattr(self, name)

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any] | None) -> TimingConfig:
        """Build from a ``timing:`` mapping (a sensor left out keeps its default; unknown keys
        are a ValueError)."""
        if data is None:
            return cls()
        if not isinstance(data, Mapping):
            raise ValueError(f"timing must be a mapping, got {data!r}")
        return from_dict(cls, dict(data), "timing")

    @classmethod
    def synchronous(cls, rate: float = 10.0, odometry_rate: float = 50.0) -> TimingConfig:
        """LiDAR and camera together at ``rate`` [Hz], odometry at ``odometry_rate``, no
        latency: the synchronous case, for comparisons with :meth:`fusionmot.Tracker.step`."""
        return cls(SensorTiming(rate), SensorTiming(rate), SensorTiming(odometry_rate))


#: The packaged preset as a config (what :func:`load_timing` gives without a ``timing:``).
DEFAULT_TIMING = TimingConfig()


def load_timing(
    source: str | Path | Mapping[str, Any] | TimingConfig | None = None,
) -> TimingConfig:
    """The timing of a scenario: its ``timing:`` section, else the packaged async preset.

    Parameters
    ----------
    source : str, Path, mapping, TimingConfig or None
        A scenario name or YAML file (see :func:`fusionmot.sim.scenario.scenario_path`) or
        any YAML file with a ``timing:`` section; a mapping holding a ``timing:`` section (a
        loaded file); a TimingConfig (returned as is); ``None``: the preset
        (``configs/async_timing.yaml``).
    """
    if isinstance(source, TimingConfig):
        return source
    if source is None:
        data: Any = load_yaml(packaged_config(TIMING_PRESET))
    elif isinstance(source, Mapping):
        data = source
    else:
        from .scenario import scenario_path

        data = load_yaml(scenario_path(source))
    if not isinstance(data, Mapping):
        raise ValueError(f"timing source {source!r} must hold a mapping")
    if data.get("timing") is None:
        if source is None:
            raise ValueError(f"the packaged {TIMING_PRESET}.yaml has no timing: section")
        return load_timing(None)
    return TimingConfig.from_mapping(data["timing"])


# ----------------------------------------------------------------------------- schedule


@dataclass(frozen=True)
class Sample:
    """One message of one sensor: when it was captured and when it arrives.

    Attributes
    ----------
    sensor : str
        ``lidar``, ``camera`` or ``odometry``.
    index : int
        Its number among the sensor's messages (stamp order), from 0.
    stamp : float
        Capture time [s] (what ``header.stamp`` holds).
    latency : float
        Arrival minus capture time [s].
    """

    sensor: str
    index: int
    stamp: float
    latency: float

    @property
    def arrival(self) -> float:
        """Arrival time [s] (a bag's log time)."""
        return self.stamp + self.latency

    def key(self) -> tuple[float, float, int, int]:
        """Sort key of the arrival order: arrival, stamp, sensor (:data:`SENSORS`), index."""
        return (self.arrival, self.stamp, SENSORS.index(self.sensor), self.index)


def _sensors(sensors: tuple[str, ...] | list[str]) -> tuple[str, ...]:
    out = tuple(sensors)
    for s in out:
        if s not in SENSORS:
            raise ValueError(f"sensors must be among {SENSORS}, got {s!r}")
    return out


def schedule(
    timing: TimingConfig,
    duration: float,
    rng: np.random.Generator | int | None = None,
    sensors: tuple[str, ...] | list[str] = SENSORS,
) -> list[Sample]:
    """Every message of a ``duration`` [s] run, sorted by arrival (:meth:`Sample.key`).

    The latencies of each sensor come from their own random stream (drawn from ``rng``
    in the order of :data:`SENSORS`, whichever ``sensors`` are asked for), so a shorter
    run's latencies are a prefix of a longer one's.
    """
    positive_float("duration", duration)
    sensors = _sensors(sensors)
    base = np.random.default_rng(rng)
    seeds = base.integers(0, 2**63 - 1, size=len(SENSORS))
    out: list[Sample] = []
    for name, seed in zip(SENSORS, seeds, strict=True):
        if name not in sensors:
            continue
        cfg = timing.sensor(name)
        stamps = cfg.stamps(duration)
        lat_rng = np.random.default_rng(int(seed))
        # drawn in blocks of 1024 so that a prefix does not depend on the run's length
        blocks = -(-len(stamps) // 1024)
        lat = np.concatenate([cfg.latency.sample(1024, lat_rng) for _ in range(blocks)] or
                             [np.zeros(0)])[: len(stamps)]
        out.extend(Sample(name, i, float(t), float(d))
                   for i, (t, d) in enumerate(zip(stamps, lat, strict=True)))
    out.sort(key=Sample.key)
    return out


# ----------------------------------------------------------------------------- events


@dataclass(frozen=True, eq=False)
class SensorEvent:
    """One sensor message of a simulated drive, before any sensor noise.

    Attributes
    ----------
    sample : Sample
        Sensor, index, capture stamp and latency.
    frame : Frame or None
        LiDAR and camera: the scenario at the stamp (``frame.world`` for the sensor model,
        ``frame.truth`` for evaluation; ``frame.ego`` covers the interval since the sensor's
        previous stamp). ``None`` for odometry.
    ego : EgoMotion
        The ego's instantaneous speeds at the stamp (an odometry sample's twist).
    pose : tuple of float
        The ego's map pose ``(x, y, psi)`` at the stamp [m, m, rad] (an odometry pose).
    """

    sample: Sample
    frame: Frame | None
    ego: EgoMotion
    pose: tuple[float, float, float]

    @property
    def sensor(self) -> str:
        return self.sample.sensor

    @property
    def stamp(self) -> float:
        return self.sample.stamp

    @property
    def arrival(self) -> float:
        return self.sample.arrival


def _duration(scenario: Scenario, duration: float | None) -> float:
    end = scenario.config.duration
    if duration is None:
        return end
    duration = positive_float("duration", duration)
    if duration > end + _STAMP_TOL:
        raise ValueError(f"duration must be <= the scenario's duration {end} s, got {duration}")
    return min(duration, end)


def _event(scenario: Scenario, timing: TimingConfig, s: Sample) -> SensorEvent:
    state = scenario.ego_state_at(s.stamp)
    ego = EgoMotion(v=float(state[3]), omega=float(state[4]))
    pose = scenario.ego_pose_at(s.stamp)
    frame = None
    if s.sensor != "odometry":
        since = max(s.stamp - 1.0 / timing.sensor(s.sensor).rate, 0.0)
        frame = scenario.frame_at(s.stamp, since=since)
    return SensorEvent(s, frame, ego, pose)


def sensor_events(
    scenario: Scenario,
    timing: TimingConfig | None = None,
    rng: np.random.Generator | int | None = None,
    *,
    duration: float | None = None,
    sensors: tuple[str, ...] | list[str] = SENSORS,
) -> Iterator[SensorEvent]:
    """The messages of a simulated drive in arrival order (module docstring).

    Parameters
    ----------
    scenario : Scenario
        The world and its truth.
    timing : TimingConfig, optional
        Defaults to :data:`DEFAULT_TIMING`.
    rng : numpy Generator, int or None
        Seed of the latencies.
    duration : float, optional
        Only the first ``duration`` seconds (all of the scenario by default).
    sensors : sequence of str
        The sensors wanted (all by default).

    Yields
    ------
    SensorEvent
        Built lazily; the frames are exact at their stamps (:meth:`Scenario.frame_at`).
    """
    timing = DEFAULT_TIMING if timing is None else timing
    for s in schedule(timing, _duration(scenario, duration), rng, sensors):
        yield _event(scenario, timing, s)


# ----------------------------------------------------------------------------- sensor data


@dataclass(frozen=True, eq=False)
class SensorMessage:
    """A :class:`SensorEvent` with its simulated sensor data.

    Attributes
    ----------
    event : SensorEvent
        Stamp, latency, frame, ego speeds and pose.
    scan : fusionmot.sim.lidar.LidarScan or None
        LiDAR: the labelled scan of the world at the stamp, points in the ego frame.
    detections : list of CameraMeasurement or None
        Camera: the detection-noise model's detections (ego frame), when asked for.
    image : ndarray (H, W, 3) uint8 or None
        Camera: the rendered RGB image, when asked for.
    lidar_points : dict of str to int
        LiDAR: the returns on each agent (by name) in this scan.
    camera_visible : dict of str to float
        LiDAR: each agent's visible fraction from the camera at the LiDAR stamp (0 when its
        centre is outside the image); camera: the same at the camera stamp.
    """

    event: SensorEvent
    scan: LidarScan | None = None
    detections: list[CameraMeasurement] | None = None
    image: np.ndarray | None = None
    lidar_points: dict[str, int] = field(default_factory=dict)
    camera_visible: dict[str, float] = field(default_factory=dict)

    @property
    def sensor(self) -> str:
        return self.event.sample.sensor

    @property
    def stamp(self) -> float:
        return self.event.sample.stamp

    @property
    def arrival(self) -> float:
        return self.event.sample.arrival


class SensorStream:
    """A simulated drive's raw sensor messages, in arrival order (module docstring).

    Parameters
    ----------
    scenario : Scenario
        The world.
    timing : TimingConfig, optional
        Defaults to :data:`DEFAULT_TIMING`.
    seed : int
        Seed of every draw (module docstring).
    lidar : str or LidarSensorConfig or LidarSimulator
        The LiDAR (a preset of :data:`fusionmot.sim.lidar.LIDAR_PRESETS`).
    camera : str or CameraCalib
        The camera (a preset of :data:`fusionmot.sim.camera.CAMERA_PRESETS`).
    camera_noise : CameraNoiseConfig, optional
        The detection-noise model's settings.
    detections, images : bool
        Which camera data to simulate: the noise model's detections, rendered images.
    visibility : bool
        Compute :attr:`SensorMessage.camera_visible` at LiDAR stamps (evaluation).
    duration : float, optional
        Only the first ``duration`` seconds.

    Attributes
    ----------
    schedule : list of Sample
        Every message, in arrival order.
    seconds : dict of str to float
        Wall time [s] spent per stage by :meth:`messages`: ``scenario`` (frames), ``lidar``
        (ray casting), ``visibility`` (camera visibility at LiDAR stamps), ``detections``
        (noise model), ``images`` (rendering).

    Examples
    --------
    >>> stream = SensorStream(Scenario.load("urban"), seed=0, duration=2.0)  # doctest: +SKIP
    >>> for msg in stream:                                                  # doctest: +SKIP
    ...     if msg.sensor == "lidar":
    ...         tracker.add_lidar(msg.stamp, measure(msg.scan.points))
    """

    def __init__(
        self,
        scenario: Scenario,
        timing: TimingConfig | None = None,
        *,
        seed: int = 0,
        lidar: Any = "RS-M1x2",
        camera: str | CameraCalib = "zed2i",
        camera_noise: CameraNoiseConfig | None = None,
        detections: bool = True,
        images: bool = False,
        visibility: bool = True,
        duration: float | None = None,
    ) -> None:
        from .camera import CameraNoiseModel, camera_preset
        from .lidar import LidarSimulator

        if not isinstance(scenario, Scenario):
            raise ValueError(f"scenario must be a Scenario, got {type(scenario).__name__}")
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
            raise ValueError(f"seed must be an int, got {seed!r}")
        self.scenario = scenario
        self.timing = DEFAULT_TIMING if timing is None else timing
        if not isinstance(self.timing, TimingConfig):
            raise ValueError(f"timing must be a TimingConfig, got {self.timing!r}")
        self.seed = int(seed)
        self.duration = _duration(scenario, duration)
        self.lidar = lidar if isinstance(lidar, LidarSimulator) else LidarSimulator(lidar)
        self.calib = camera_preset(camera) if isinstance(camera, str) else camera
        if not isinstance(self.calib, CameraCalib):
            raise ValueError(f"camera must be a preset name or a CameraCalib, got {camera!r}")
        self.detections = bool(detections)
        self.images = bool(images)
        self.visibility = bool(visibility)
        self._make_noise = lambda rng: CameraNoiseModel(self.calib, camera_noise, rng=rng)
        self.schedule = schedule(self.timing, self.duration, [self.seed, 4])
        self.seconds: dict[str, float] = dict.fromkeys(
            ("scenario", "lidar", "visibility", "detections", "images"), 0.0)

    def __len__(self) -> int:
        return len(self.schedule)

    def __iter__(self) -> Iterator[SensorMessage]:
        return self.messages()

    def messages(self) -> Iterator[SensorMessage]:
        """Simulate the drive (again, from the same seeds) and yield its messages."""
        lidar_rng = np.random.default_rng([self.seed, 1])
        noise = self._make_noise(np.random.default_rng([self.seed, 2]))
        oracle = self._make_noise(None)  # visibility only: draws nothing
        render_rng = np.random.default_rng([self.seed, 3])
        by_stamp = sorted(self.schedule, key=lambda s: (s.stamp, SENSORS.index(s.sensor),
                                                        s.index))
        heap: list[tuple[tuple[float, float, int, int], SensorMessage]] = []
        for i, s in enumerate(by_stamp):
            msg = self._simulate(s, lidar_rng, noise, oracle, render_rng)
            heapq.heappush(heap, (s.key(), msg))
            upcoming = by_stamp[i + 1].stamp if i + 1 < len(by_stamp) else math.inf
            while heap and heap[0][0][0] < upcoming:  # nothing later can arrive before it
                yield heapq.heappop(heap)[1]
        while heap:
            yield heapq.heappop(heap)[1]

    def _tick(self, stage: str, since: float) -> float:
        now = time.perf_counter()
        self.seconds[stage] += now - since
        return now

    def _simulate(self, s: Sample, lidar_rng: np.random.Generator, noise: Any, oracle: Any,
                  render_rng: np.random.Generator) -> SensorMessage:
        clock = time.perf_counter()
        event = _event(self.scenario, self.timing, s)
        clock = self._tick("scenario", clock)
        frame = event.frame
        if s.sensor == "odometry" or frame is None:
            return SensorMessage(event)
        names = {a.id: a.name for a in frame.truth}
        if s.sensor == "lidar":
            scan = self.lidar.scan(frame.world, rng=lidar_rng)
            clock = self._tick("lidar", clock)
            counts = scan.counts()
            points = {name: int(counts.get(i, 0)) for i, name in names.items()}
            vis = oracle.visibility(frame.world) if self.visibility else {}
            self._tick("visibility", clock)
            return SensorMessage(event, scan=scan, lidar_points=points,
                                 camera_visible={n: float(vis.get(i, 0.0))
                                                 for i, n in names.items()} if vis else {})
        dets = image = None
        vis = {}
        if self.detections:
            dets = noise.detect_world(frame.world)
            vis = noise.last_visibility
            clock = self._tick("detections", clock)
        if self.images:
            from .render import render_image

            image = render_image(frame.world, self.calib, rng=render_rng)
            self._tick("images", clock)
        return SensorMessage(event, detections=dets, image=image,
                             camera_visible={n: float(vis.get(i, 0.0)) for i, n in names.items()}
                             if vis else {})
