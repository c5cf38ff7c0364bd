"""``fusionmot demo``: the whole pipeline on a simulated scenario, with the paper's tables.

For every frame of the scenario (a packaged ``configs/sim/<name>.yaml`` or a file):

1. the simulated LiDAR scan goes through :class:`fusionmot.lidar.LidarProcessor`;
2. the camera image is rendered and run through the CNN (:class:`fusionmot.camera.MonoDetector`),
   or, with ``--camera noise``, detections come from the detection-noise model;
3. the *same* measurements feed three trackers: ``fused``, ``camera`` and ``lidar`` mode;
4. each tracker's confirmed tracks are scored against the ground truth
   (:mod:`fusionmot.eval.state`).

In code: :class:`DemoSensors` simulates and measures (steps 1-2, through one
:class:`fusionmot.pipeline.Pipeline`), :func:`step_trackers` tracks (3) into a list of
:class:`TrackedFrame`, :func:`evaluate_modes` scores (4), and :func:`write_report`,
:func:`plot_modes` and :func:`fusionmot.viz.animate_bev` write the outputs; :func:`run_demo`
chains them.

It prints Table II (fused, per agent) next to the paper's values and Table III (per mode), and
writes into ``--out``: ``tables.md``, ``metrics.json``, ``errors_<mode>.png``,
``bev_<mode>.png`` and ``bev.gif``; with ``--mcap`` / ``--rerun`` also ``tracks.mcap`` /
``run.rrd`` of the fused mode (:mod:`fusionmot.apps.viewers`).

Asynchronous sensors (``--async``, ``--timing FILE``, or a scenario with a ``timing:``
section): the same drive is run a second time with every sensor at its own rate and phase and
every message late by a random latency (:mod:`fusionmot.sim.timing`; the scenario's
``timing:`` section, else the packaged ``configs/async_timing.yaml``), all draws from the same
seed. :meth:`DemoSensors.stream` yields the messages in arrival order, the LiDAR scans through
the same LiDAR processor, the camera images (rendered at the camera stamps) through the same
CNN, or the detection-noise model's detections; :func:`track_stream` feeds them to one
:class:`fusionmot.StreamTracker` per mode through :class:`fusionmot.apps.stream_run.StreamRun`
(the loop ``fusionmot track`` runs a recording through; the ``stream:`` section sets it) and
scores each mode at the LiDAR stamps (:mod:`fusionmot.eval.stream`). With ``--camera noise``
this is what ``fusionmot sim-bag`` + ``fusionmot track --truth`` compute on the same seed. The
async tables are printed and written next to the synchronous ones (``async`` in
``metrics.json``, ``errors_async_<mode>.png``, ``tracks_async.mcap``, ``run_async.rrd``).

Visibility (which frames are scored, and coverage, fragmentation, time to confirm): an agent is
*visible* in a frame when it is within ``demo.max_range`` of the ego (per class, as in the
nuScenes tracking benchmark) and has at least ``demo.min_lidar_points`` LiDAR returns or a
camera visible fraction of at least ``demo.min_camera_visible`` (inside the image).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import logging
import time
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .._validate import bool_flag, positive_float, positive_int, prob_float
from ..classes import CLASS_NAMES
from ..config import available_scenarios, from_dict, load_yaml
from .viewers import ViewerWriters

if TYPE_CHECKING:
    from ..eval.state import StateEvalResult
    from ..sim.timing import TimingConfig
    from ..tracking import Tracker, TrackerConfig
    from ..types import Track
    from ..viz import BevFrame

__all__ = [
    "AsyncRun", "DemoConfig", "DemoResult", "DemoSensors", "SensorFrame", "StreamInput",
    "TrackedFrame", "add_arguments", "async_metrics", "bev_frame", "demo_metrics",
    "demo_timing", "evaluate_modes", "feed_stream", "mode_trackers",
    "paper_comparison_pair_markdown", "plot_modes", "position_rmse", "run", "run_demo",
    "side_by_side", "step_trackers", "stream_runs", "sync_async_comparison", "track_paths",
    "track_stream", "write_report",
]

logger = logging.getLogger(__name__)

MODES = ("fused", "camera", "lidar")


@dataclass(frozen=True)
class DemoConfig:
    """The ``demo:`` section of a scenario file.

    Attributes
    ----------
    lidar_sensor : str
        LiDAR preset (:data:`fusionmot.sim.lidar.LIDAR_PRESETS`).
    camera : str
        Camera preset for the detection-noise model (:data:`fusionmot.sim.camera.CAMERA_PRESETS`);
        ``zed2i`` is the paper's 120-deg camera.
    cnn_camera : str
        Camera preset for rendered images and the CNN. The shipped weights are trained at KITTI
        P2 geometry (f = 721.5 px, 1.65 m), so ``kitti_p2`` by default.
    cnn_sigma_scale : mapping of str to (float, float)
        Per class, ``(position, heading)`` factors on the standard deviations of the CNN's own
        per-detection covariance (a calibration of the detector's uncertainty; a class not
        listed keeps the covariance as the network reports it). Measured by
        ``benchmarks/cnn_sigma_calibration.py`` (``docs/decisions.md#cnn_sigma_scale``).
    cnn_flip_test : bool
        Run the CNN with ``DetectorConfig(flip_test=True)`` (the image and its mirror image,
        outputs averaged). ``cnn_sigma_scale`` must be measured with the same setting. Off in
        the shipped scenes (``docs/decisions.md#cnn_flip_test``).
    cnn_refine_depth : bool
        Run the CNN with ``DetectorConfig(refine_depth=True)`` (the second-stage depth
        refiner, :class:`fusionmot.camera.refine.DepthRefiner`). ``cnn_sigma_scale`` must be
        measured with the same setting.
    cnn_lidar_ground : bool
        Give the refiner the ground the LiDAR measured in each frame
        (:func:`fusionmot.pipeline.lidar_ground_model`: the LiDAR processor's ground mask and
        :class:`~fusionmot.lidar.surface.GroundSurface`), and load the refiner trained for a
        known ground (``refine_ground_sim.pt``). Needs ``cnn_refine_depth`` and the LiDAR
        processor (``--lidar-seg processor``, the default). Not a camera-only figure: the
        camera-only mode then uses the LiDAR's ground too. Off in both shipped scenes
        (``docs/decisions.md#cnn_lidar_ground``).
    match_gate : float
        Track-truth matching gate [m].
    min_lidar_points, min_camera_visible : int, float
        Visibility definition (module docstring).
    max_range : mapping of str to float
        Evaluation radius per class [m]: the nuScenes tracking benchmark's class ranges
        (car 50 m, pedestrian and bicycle 40 m).
    gif_stride : int
        Every how many frames the GIF shows [frames].
    gif_fps : float
        GIF frame rate.
    point_stride : int
        Every how many LiDAR points the GIF draws.
    """

    lidar_sensor: str = "RS-M1x2"
    camera: str = "zed2i"
    cnn_camera: str = "kitti_p2"
    cnn_sigma_scale: dict[str, tuple[float, float]] = field(default_factory=dict)
    cnn_flip_test: bool = False
    cnn_refine_depth: bool = False
    cnn_lidar_ground: bool = False
    match_gate: float = 2.0
    min_lidar_points: int = 10
    min_camera_visible: float = 0.3
    max_range: dict[str, float] = field(
        default_factory=lambda: {"car": 50.0, "pedestrian": 40.0, "cyclist": 40.0}
    )
    gif_stride: int = 2
    gif_fps: float = 5.0
    point_stride: int = 4

    def __post_init__(self) -> None:
        from ..sim.camera import CAMERA_PRESETS
        from ..sim.lidar import LIDAR_PRESETS

        if self.lidar_sensor not in LIDAR_PRESETS:
            raise ValueError(
                f"demo.lidar_sensor must be one of {LIDAR_PRESETS}, got {self.lidar_sensor!r}"
            )
        for name in ("camera", "cnn_camera"):
            if getattr(self, name) not in CAMERA_PRESETS:
                raise ValueError(
                    f"demo.{name} must be one of {CAMERA_PRESETS}, got {getattr(self, name)!r}"
                )
        positive_float("demo.match_gate", self.match_gate)
        bool_flag("demo.cnn_flip_test", self.cnn_flip_test)
        bool_flag("demo.cnn_refine_depth", self.cnn_refine_depth)
        bool_flag("demo.cnn_lidar_ground", self.cnn_lidar_ground)
        if self.cnn_lidar_ground and not self.cnn_refine_depth:
            raise ValueError(
                "demo.cnn_lidar_ground needs demo.cnn_refine_depth: true (only the depth "
                "refiner uses the ground)"
            )
        for cls, pair in self.cnn_sigma_scale.items():
            if cls not in self.max_range:
                raise ValueError(f"demo.cnn_sigma_scale: unknown class {cls!r}")
            if len(pair) != 2:
                raise ValueError(
                    f"demo.cnn_sigma_scale[{cls!r}] must be (position, heading), got {pair!r}"
                )
            for k in pair:
                positive_float(f"demo.cnn_sigma_scale[{cls!r}]", k)
        for name in ("min_lidar_points", "gif_stride", "point_stride"):
            positive_int(f"demo.{name}", getattr(self, name))
        prob_float("demo.min_camera_visible", self.min_camera_visible)
        for cls in CLASS_NAMES:
            if cls not in self.max_range:
                raise ValueError(f"demo.max_range must give a range for {cls!r}")
        for cls, r in self.max_range.items():
            positive_float(f"demo.max_range[{cls!r}]", r)
        positive_float("demo.gif_fps", self.gif_fps)


@dataclass
class DemoResult:
    """What :func:`run_demo` produced."""

    metrics: dict[str, Any]
    results: dict[str, Any]
    out: Path
    camera_mode: str
    timings: dict[str, float] = field(default_factory=dict)
    async_run: AsyncRun | None = None
    files: list[Path] = field(default_factory=list)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``fusionmot demo`` (the CLI's help formatter appends the defaults)."""
    parser.add_argument("--scenario", default="urban",
                        help="a packaged scenario (" + ", ".join(available_scenarios())
                        + ") or the path of a scenario YAML file")
    parser.add_argument("--seed", type=int, default=0, help="seed of all sensor noise")
    parser.add_argument("--camera", choices=("cnn", "noise"), default="cnn",
                        help="camera detections from the CNN on rendered images (cnn) or "
                        "from the detection-noise model (noise)")
    parser.add_argument("--out", default="runs/demo", help="report folder")
    parser.add_argument("--frames", type=int, default=None,
                        help="only the first N frames (quick runs); all when not given")
    parser.add_argument("--lidar-sensor", default=None,
                        help="override the scenario's LiDAR preset (e.g. RS-M1x2-fast)")
    parser.add_argument("--camera-preset", default=None, choices=("kitti_p2", "zed2i"),
                        help="override the scenario's camera preset (both camera modes)")
    parser.add_argument("--lidar-seg", choices=("processor", "labels"), default="processor",
                        help="LiDAR measurements from fusionmot.lidar (processor) or from the "
                        "simulator's labels (labels: perfect segmentation, same centroid bias)")
    parser.add_argument("--async", dest="asynchronous", action="store_true",
                        help="also run the drive with the sensors at their own rates and "
                        "latencies (StreamTracker, messages in arrival order) and report it "
                        "next to the synchronous run; on by itself for a scenario with a "
                        "timing: section")
    parser.add_argument("--timing", default=None,
                        help="a YAML file with a timing: section for --async (implies it; "
                        "default: the scenario's, else the packaged configs/async_timing.yaml)")
    parser.add_argument("--mcap", action="store_true",
                        help="also write tracks.mcap (Foxglove) of the fused mode "
                        "(tracks_async.mcap for --async)")
    parser.add_argument("--rerun", action="store_true",
                        help="also write run.rrd (rerun) of the fused mode (run_async.rrd)")
    parser.add_argument("--no-gif", action="store_true", help="skip the animated GIF")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def _load_sections(path: Path) -> dict[str, Any]:
    data = load_yaml(path)
    if not isinstance(data, dict):
        raise ValueError(f"scenario file {str(path)!r} must hold a mapping")
    known = {"scenario", "demo", "tracker", "lidar", "camera_noise", "timing", "stream"}
    unknown = sorted(set(data) - known)
    if unknown:
        raise ValueError(f"{path}: unknown top-level section(s) {unknown}; known: {sorted(known)}")
    return data


def _make_camera_detector(
    kind: str, flip_test: bool = False, refine_depth: bool = False, ground_rows: bool = False
) -> tuple[Any, str]:
    """The CNN detector, or ``None`` and ``"noise"`` with a logged reason when unavailable."""
    if kind == "noise":
        return None, "noise"
    try:
        from ..camera import DetectorConfig, MonoDetector

        config = DetectorConfig(flip_test=flip_test, refine_depth=refine_depth)
        return MonoDetector.pretrained(config, ground_rows=ground_rows), "cnn"
    except (ImportError, FileNotFoundError, ValueError, RuntimeError, OSError) as exc:
        logger.warning(
            "camera CNN unavailable (%s); falling back to the detection-noise model "
            "(--camera noise)", exc
        )
        return None, "noise"


def _scale_covariance(dets: Any, scale: Mapping[str, tuple[float, float]]) -> list[Any]:
    """Scale the (x, y) and psi standard deviations of detections' own covariances, per class."""
    out = []
    for d in dets:
        k = scale.get(d.cls)
        if k is not None and d.covariance is not None:
            S = np.diag([k[0], k[0], k[1]])
            d = dataclasses.replace(d, covariance=S @ d.covariance @ S)
        out.append(d)
    return out


class ScaledCovarianceDetector:
    """A camera detector whose detections' covariances are rescaled per class.

    Wraps ``detector`` (anything with ``detect(image, calib, ground=None)``) and applies
    ``demo.cnn_sigma_scale`` (:func:`_scale_covariance`) to what it returns: the calibration of
    the CNN's own uncertainty measured by ``benchmarks/cnn_sigma_calibration.py``.
    """

    def __init__(self, detector: Any, scale: Mapping[str, tuple[float, float]]) -> None:
        self.detector = detector
        self.scale = dict(scale)

    def detect(self, image: np.ndarray, calib: Any, ground: Any = None) -> list[Any]:
        """The wrapped detector's detections, covariances scaled."""
        return _scale_covariance(self.detector.detect(image, calib, ground=ground), self.scale)


def label_measurements(scan: Any, min_points: int = 3) -> list[Any]:
    """LiDAR measurements from the simulator's labels (``--lidar-seg labels``): one per object
    with at least ``min_points`` returns, its centroid [m] and its points; perfect segmentation
    with the same visible-surface bias as the processor's clusters."""
    from ..sim.lidar import label_clusters
    from ..types import LidarMeasurement

    return [
        LidarMeasurement(float(p[:, 0].mean()), float(p[:, 1].mean()),
                         n_points=len(p), points_xy=p[:, :2])
        for p in label_clusters(scan, min_points).values()
    ]


@dataclass
class SensorFrame:
    """One frame of the demo's simulated sensors, as the trackers see it.

    Attributes
    ----------
    frame : fusionmot.sim.scenario.Frame
        The scenario frame (time, ego motion, truth, world).
    scan : fusionmot.sim.lidar.LidarScan
        The raw scan (points and labels), for the animation.
    lidar : list of LidarMeasurement
        Clusters of the LiDAR front end.
    camera : list of CameraMeasurement
        Detections (the CNN's with ``demo.cnn_sigma_scale`` applied, or the noise model's).
    visible : set of str
        Names of the agents scored in this frame (module docstring).
    image : ndarray (H, W, 3) uint8 or None
        The rendered image the CNN saw (CNN camera only).
    """

    frame: Any
    scan: Any
    lidar: list[Any]
    camera: list[Any]
    visible: set[str]
    image: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class StreamInput:
    """One sensor message of the asynchronous run (``--async``), measured.

    Attributes
    ----------
    sensor : str
        ``lidar``, ``camera`` or ``odometry``.
    t, arrival : float
        Capture stamp and arrival time [s].
    ego : EgoMotion
        The ego's instantaneous speeds at ``t`` (what an odometry message holds).
    pose : tuple of float
        The ego's map pose ``(x, y, psi)`` at ``t`` [m, m, rad].
    lidar : list of LidarMeasurement or None
        LiDAR: the clusters' measurements.
    camera : list of CameraMeasurement or None
        Camera: the detections (CNN, ``demo.cnn_sigma_scale`` applied, or the noise model's).
    scan : fusionmot.sim.lidar.LidarScan or None
        LiDAR: the raw scan.
    image : ndarray or None
        Camera: the rendered image (CNN camera).
    truth : fusionmot.eval.stream.TruthStamp or None
        LiDAR: the truth at ``t`` and the agents scored there.
    """

    sensor: str
    t: float
    arrival: float
    ego: Any
    pose: tuple[float, float, float]
    lidar: list[Any] | None = None
    camera: list[Any] | None = None
    scan: Any = None
    image: np.ndarray | None = None
    truth: Any = None


class DemoSensors:
    """The demo's scenario and simulated sensors for one seed.

    The scan and the image (or the noise model's detections) of each frame go through one
    :class:`fusionmot.pipeline.Pipeline` (the LiDAR processor, the CNN, and with
    ``demo.cnn_lidar_ground`` the LiDAR's ground for the CNN); ``--lidar-seg labels`` and the
    noise model inject their measurements into it instead. The same random streams as
    ``fusionmot demo --seed N`` (LiDAR ``[seed, 1]``, noise model ``[seed, 2]``, renderer
    ``[seed, 3]``), so :meth:`frames` yields exactly the measurements the demo's trackers get;
    ``benchmarks/tracker_replay.py`` caches them to compare tracker settings without
    re-simulating. Parameters as for :func:`run_demo`.
    """

    def __init__(
        self,
        scenario: str | Path = "urban",
        seed: int = 0,
        camera: str = "cnn",
        lidar_sensor: str | None = None,
        lidar_seg: str = "processor",
        camera_preset: str | None = None,
    ) -> None:
        from .. import TrackerConfig
        from ..pipeline import Pipeline
        from ..sim.camera import CameraNoiseConfig, CameraNoiseModel
        from ..sim.camera import camera_preset as preset_calib
        from ..sim.lidar import LidarSimulator
        from ..sim.scenario import Scenario, scenario_path

        if camera not in ("cnn", "noise"):
            raise ValueError(f"camera must be 'cnn' or 'noise', got {camera!r}")
        if lidar_seg not in ("processor", "labels"):
            raise ValueError(f"lidar_seg must be 'processor' or 'labels', got {lidar_seg!r}")
        data = _load_sections(scenario_path(scenario))
        self.data = data
        self.seed = seed
        self.lidar_seg = lidar_seg
        self.scenario = Scenario.from_mapping(data, seed=seed)
        demo_cfg = from_dict(DemoConfig, data.get("demo") or {}, "demo")
        if lidar_sensor is not None:
            demo_cfg = dataclasses.replace(demo_cfg, lidar_sensor=lidar_sensor)
        if camera_preset is not None:
            demo_cfg = dataclasses.replace(demo_cfg, camera=camera_preset,
                                           cnn_camera=camera_preset)
        self.demo_config = demo_cfg
        noise_cfg = from_dict(CameraNoiseConfig, data.get("camera_noise") or {}, "camera_noise")
        self.noise_config = noise_cfg
        self.tracker_config = TrackerConfig.from_mapping({"tracker": data.get("tracker") or {}})
        self._lidar_sim = LidarSimulator(demo_cfg.lidar_sensor)
        if demo_cfg.cnn_lidar_ground and lidar_seg != "processor":
            raise ValueError(
                "demo.cnn_lidar_ground needs the LiDAR processor's ground mask: use "
                f"lidar_seg 'processor' (--lidar-seg processor), got {lidar_seg!r}"
            )
        processor = None
        if lidar_seg == "processor":
            from ..lidar import LidarConfig, LidarProcessor

            processor = LidarProcessor(from_dict(LidarConfig, data.get("lidar") or {}, "lidar"))
        detector, self.camera_mode = _make_camera_detector(
            camera, demo_cfg.cnn_flip_test, demo_cfg.cnn_refine_depth,
            demo_cfg.cnn_lidar_ground,
        )
        if detector is not None:
            detector = ScaledCovarianceDetector(detector, demo_cfg.cnn_sigma_scale)
        self.pipeline = Pipeline(processor, detector,
                                 lidar_ground=demo_cfg.cnn_lidar_ground and detector is not None)
        self.calib = preset_calib(
            demo_cfg.cnn_camera if self.camera_mode == "cnn" else demo_cfg.camera
        )
        # the noise model is also the visibility oracle in CNN mode (its own rng)
        self._noise = CameraNoiseModel(self.calib, noise_cfg,
                                       rng=np.random.default_rng([seed, 2]))
        self._lidar_rng = np.random.default_rng([seed, 1])
        self._render_rng = np.random.default_rng([seed, 3])
        self.timings = {"lidar_sim": 0.0, "lidar_proc": 0.0, "camera": 0.0}
        self.stream_timings = {"scenario": 0.0, "lidar_sim": 0.0, "lidar_proc": 0.0,
                               "camera": 0.0}

    def __len__(self) -> int:
        return len(self.scenario)

    def frames(self, n: int | None = None) -> Iterator[SensorFrame]:
        """Simulate and process the first ``n`` frames (all by default), in order; once."""
        n = len(self.scenario) if n is None else min(n, len(self.scenario))
        for k in range(n):
            f = self.scenario.frame(k)
            t0 = time.perf_counter()
            scan = self._lidar_sim.scan(f.world, rng=self._lidar_rng)
            self.timings["lidar_sim"] += time.perf_counter() - t0
            lidar, camera, image = self._measure(f, scan)
            yield SensorFrame(f, scan, lidar, camera, self._visible(f, scan), image)

    def _measure(self, frame: Any, scan: Any) -> tuple[list[Any], list[Any], Any]:
        """The frame's LiDAR and camera measurements, through :attr:`pipeline`, and the
        rendered image (CNN camera)."""
        t0 = time.perf_counter()
        lidar = label_measurements(scan) if self.lidar_seg == "labels" else None
        t_labels = time.perf_counter() - t0
        image = camera = None
        t0 = time.perf_counter()
        if self.camera_mode == "cnn":
            from ..sim.render import render_image

            image = render_image(frame.world, self.calib, rng=self._render_rng)
        else:
            camera = self._noise.detect_world(frame.world)
        t_camera = time.perf_counter() - t0
        meas = self.pipeline.measure(
            None if lidar is not None else scan.points, image,
            self.calib if image is not None else None, lidar=lidar, camera=camera,
        )
        self.timings["lidar_proc"] += t_labels + meas.seconds.get("lidar", 0.0)
        self.timings["camera"] += t_camera + meas.seconds.get("camera", 0.0)
        return meas.lidar, meas.camera, image

    def stream(self, timing: TimingConfig, n: int | None = None) -> Iterator[StreamInput]:
        """The drive's sensor messages with ``timing`` (:class:`fusionmot.sim.timing.
        SensorStream`, the random streams of the seed), in arrival order, measured through
        :attr:`pipeline` as :meth:`frames` measures; ``n`` LiDAR periods' worth of the
        scenario's frames (all by default). Once per call; :attr:`stream_timings` adds up
        the seconds per stage.

        Raises
        ------
        ValueError
            With ``demo.cnn_lidar_ground``: it needs a scan and an image of one instant.
        """
        from ..eval.stream import AgentState, TruthStamp, visible_agents
        from ..sim.timing import SensorStream

        cfg = self.demo_config
        if cfg.cnn_lidar_ground and self.camera_mode == "cnn":
            raise ValueError(
                "demo.cnn_lidar_ground needs a LiDAR scan and an image of the same instant; "
                "the asynchronous run (--async) has none: set it false for --async"
            )
        duration = None
        if n is not None:
            duration = min((n - 1) / self.scenario.config.rate, self.scenario.config.duration)
        stream = SensorStream(self.scenario, timing, seed=self.seed, lidar=self._lidar_sim,
                              camera=self.calib, camera_noise=self.noise_config,
                              detections=self.camera_mode == "noise",
                              images=self.camera_mode == "cnn", visibility=True,
                              duration=duration)
        spent = self.stream_timings
        for msg in stream:
            ev = msg.event
            if msg.sensor == "odometry":
                yield StreamInput("odometry", msg.stamp, msg.arrival, ev.ego, ev.pose)
                continue
            t0 = time.perf_counter()
            if msg.sensor == "lidar":
                scan = msg.scan
                if self.lidar_seg == "labels":
                    lidar = label_measurements(scan)
                else:
                    lidar = self.pipeline.measure(scan.points).lidar
                spent["lidar_proc"] += time.perf_counter() - t0
                truth = ev.frame.truth
                visible = visible_agents(truth, msg.lidar_points, msg.camera_visible,
                                         cfg.max_range, cfg.min_lidar_points,
                                         cfg.min_camera_visible)
                yield StreamInput("lidar", msg.stamp, msg.arrival, ev.ego, ev.pose,
                                  lidar=lidar, scan=scan,
                                  truth=TruthStamp(msg.stamp, tuple(AgentState.of(a)
                                                                    for a in truth), visible))
                continue
            if self.camera_mode == "cnn":
                camera = self.pipeline.measure(image=msg.image, calib=self.calib).camera
            else:
                camera = list(msg.detections or [])
            spent["camera"] += time.perf_counter() - t0
            yield StreamInput("camera", msg.stamp, msg.arrival, ev.ego, ev.pose, camera=camera,
                              image=msg.image)
        for stage, key in (("lidar", "lidar_sim"), ("images", "camera"),
                           ("detections", "camera"), ("visibility", "camera"),
                           ("scenario", "scenario")):
            spent[key] += stream.seconds[stage]

    def _visible(self, frame: Any, scan: Any) -> set[str]:
        """The agents scored in ``frame`` (module docstring)."""
        cfg = self.demo_config
        t0 = time.perf_counter()
        if self.camera_mode == "cnn":
            vis_cam = self._noise.visibility(frame.world)
        else:  # the noise model's detections of this frame came with it
            vis_cam = self._noise.last_visibility
        self.timings["camera"] += time.perf_counter() - t0
        counts = scan.counts()
        return {
            a.name
            for a in frame.truth
            if np.hypot(a.x, a.y) <= cfg.max_range[a.cls]
            and (
                counts.get(a.id, 0) >= cfg.min_lidar_points
                or vis_cam.get(a.id, 0.0) >= cfg.min_camera_visible
            )
        }


# --------------------------------------------------------------------------------------------
# Tracking, evaluation and the report: each step a function of the previous one's output
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TrackedFrame:
    """One frame after tracking: the scenario frame, the agents scored in it, and each
    mode's confirmed tracks (frozen snapshots)."""

    frame: Any
    visible: set[str]
    tracks: dict[str, list[Track]]


def mode_trackers(config: TrackerConfig, modes: Sequence[str] = MODES) -> dict[str, Tracker]:
    """One fresh :class:`fusionmot.Tracker` per mode, each with ``config`` in that mode."""
    from .. import Tracker

    return {m: Tracker(config.replace(mode=m)) for m in modes}


def step_trackers(trackers: Mapping[str, Tracker], sf: SensorFrame) -> dict[str, list[Track]]:
    """Feed one frame's measurements to every tracker; each mode's confirmed tracks."""
    f = sf.frame
    return {m: tr.step(f.t, f.ego, lidar=sf.lidar, camera=sf.camera)
            for m, tr in trackers.items()}


def bev_frame(sf: SensorFrame, tracks: Sequence[Track], cfg: DemoConfig) -> BevFrame:
    """The GIF's view of one frame: thinned scan (ground thinned 8x more), cluster centres,
    camera detections, ``tracks`` and the truth, all in the ego frame."""
    from ..viz import BevFrame

    scan = sf.scan
    pts = scan.points[scan.labels != 0][:: cfg.point_stride, :3]
    gnd = scan.points[scan.labels == 0][:: cfg.point_stride * 8, :3]
    return BevFrame(
        t=sf.frame.t,
        points=np.vstack([gnd, pts]),
        clusters=np.array([[z.x, z.y] for z in sf.lidar]).reshape(-1, 2),
        camera=[(z.x, z.y, z.psi, z.cls) for z in sf.camera],
        tracks=[(trk.id, *map(float, trk.state[:4]),
                 *(trk.dims[:2] if trk.dims else (1.0, 1.0)), trk.cls) for trk in tracks],
        truth=[(a.name, a.x, a.y, a.psi, a.dims[0], a.dims[1]) for a in sf.frame.truth],
    )


def evaluate_modes(log: Sequence[TrackedFrame], gate: float) -> dict[str, StateEvalResult]:
    """Score each mode's tracks against the truth (:class:`fusionmot.eval.state.StateEvaluator`,
    matching gate ``gate`` [m]); the modes of the first frame."""
    from ..eval.state import StateEvaluator

    modes = list(log[0].tracks) if log else []
    evals = {m: StateEvaluator(gate=gate) for m in modes}
    for tf in log:
        for m, ev in evals.items():
            ev.add_frame(tf.frame.t, tf.frame.truth, tf.tracks[m], tf.visible)
    return {m: ev.result() for m, ev in evals.items()}


# --------------------------------------------------------------------------------------------
# The asynchronous run (--async): the same sensors, timed, through StreamTracker
# --------------------------------------------------------------------------------------------


@dataclass
class AsyncRun:
    """What the asynchronous run (:func:`track_stream`) produced.

    Attributes
    ----------
    timing : TimingConfig
        The sensors' rates, phases and latencies.
    settings : StreamSettings
        The stream trackers' settings.
    results : dict of str to StateEvalResult
        Per mode, the errors at the LiDAR stamps (:mod:`fusionmot.eval.stream`).
    stats : dict of str to StreamStats
        Per mode, what its tracker received, processed and dropped.
    missed_outputs : dict of str to int
        Per mode, LiDAR stamps without an output (the LiDAR frame came too late).
    stamps : int
        LiDAR stamps scored.
    timings : dict of str to float
        Seconds per stage (simulation, measurement, tracking).
    """

    timing: Any
    settings: Any
    results: dict[str, StateEvalResult]
    stats: dict[str, Any]
    missed_outputs: dict[str, int]
    stamps: int
    timings: dict[str, float] = field(default_factory=dict)


def stream_runs(config: TrackerConfig, settings: Any = None,
                modes: Sequence[str] = MODES) -> dict[str, Any]:
    """One :class:`fusionmot.apps.stream_run.StreamRun` per mode, each with ``config`` in
    that mode and ``settings`` (:class:`~fusionmot.apps.stream_run.StreamSettings`)."""
    from .stream_run import StreamRun

    return {m: StreamRun(config.replace(mode=m), settings) for m in modes}


def feed_stream(runs: Mapping[str, Any], inp: StreamInput) -> dict[str, list[Any]]:
    """Feed one message to every run; per mode, what it released (frames and outputs)."""
    if inp.sensor == "odometry":
        return {m: r.add_ego(inp.t, inp.ego.v, inp.ego.omega, inp.ego.vy)
                for m, r in runs.items()}
    if inp.sensor == "lidar":
        return {m: r.add_lidar(inp.t, inp.lidar) for m, r in runs.items()}
    return {m: r.add_camera(inp.t, inp.camera) for m, r in runs.items()}


def track_stream(
    sensors: DemoSensors,
    timing: Any,
    settings: Any = None,
    n: int | None = None,
    progress: bool = False,
    on_release: Any = None,
) -> AsyncRun:
    """The asynchronous run: the drive's messages with ``timing``, in arrival order
    (:meth:`DemoSensors.stream`), into one stream tracker per mode (:func:`stream_runs`,
    :func:`feed_stream`), each scored at the LiDAR stamps (:func:`fusionmot.eval.stream.
    score_stream`, gate ``demo.match_gate``). ``on_release(inp, released)``, if given, sees
    every message with what each mode released after it (``inp`` None at the end)."""
    from ..eval.stream import score_stream
    from .stream_run import Output, StreamSettings

    settings = StreamSettings() if settings is None else settings
    runs = stream_runs(sensors.tracker_config, settings)
    outputs: dict[str, list[tuple[float, list[Track]]]] = {m: [] for m in runs}
    truth = []
    tracking = 0.0
    bar: Any = None
    if progress:
        from tqdm import tqdm

        total = len(sensors.scenario) if n is None else min(n, len(sensors.scenario))
        bar = tqdm(total=total, unit="scan", desc=f"demo --async {sensors.scenario.config.name} "
                   f"({sensors.camera_mode} camera)")
    for inp in sensors.stream(timing, n):
        t0 = time.perf_counter()
        released = feed_stream(runs, inp)
        tracking += time.perf_counter() - t0
        if inp.truth is not None:
            truth.append(inp.truth)
            if bar is not None:
                bar.update(1)
        for m, items in released.items():
            outputs[m] += [(o.t, o.tracks) for o in items if isinstance(o, Output)]
        if on_release is not None:
            on_release(inp, released)
    t0 = time.perf_counter()
    released = {m: r.finish() for m, r in runs.items()}
    tracking += time.perf_counter() - t0
    for m, items in released.items():
        outputs[m] += [(o.t, o.tracks) for o in items if isinstance(o, Output)]
    if on_release is not None:
        on_release(None, released)
    if bar is not None:
        bar.close()
    gate = sensors.demo_config.match_gate
    results = {m: score_stream(truth, outputs[m], gate=gate) for m in runs}
    return AsyncRun(timing, settings, results, {m: r.tracker.stats for m, r in runs.items()},
                    {m: r.missed_outputs for m, r in runs.items()}, len(truth),
                    {**sensors.stream_timings, "tracking": tracking})


def position_rmse(result: StateEvalResult) -> dict[str, float | None]:
    """A run's position RMSE [m]: ``mean`` over the agents of each agent's RMSE (Table II)
    and ``pooled`` over all matched frames (Table III)."""
    per_agent = [a.stats["pos"].rmse for a in result.agents.values()
                 if np.isfinite(a.stats["pos"].rmse)]
    pooled = result.pooled["pos"].rmse
    return {"mean": float(np.mean(per_agent)) if per_agent else None,
            "pooled": float(pooled) if np.isfinite(pooled) else None}


def sync_async_comparison(sync: Mapping[str, StateEvalResult],
                          asyn: Mapping[str, StateEvalResult]) -> dict[str, Any]:
    """The async run against the synchronous one: the fused position RMSE of both (mean over
    agents and pooled) and the ratio async / sync, and whether the async fused mode has the
    lowest pooled RMSE of every quantity."""
    from ..eval.state import QUANTITIES

    a, b = position_rmse(sync["fused"]), position_rmse(asyn["fused"])
    out: dict[str, Any] = {"fused_pos_rmse": {"sync": a, "async": b}}
    out["fused_pos_rmse_ratio"] = {k: (b[k] / a[k] if a[k] and b[k] is not None else None)
                                   for k in a}
    out["async_fused_beats"] = {
        m: {q: bool(asyn["fused"].pooled[q].rmse < asyn[m].pooled[q].rmse) for q in QUANTITIES}
        for m in asyn if m != "fused"
    }
    return out


def async_metrics(run: AsyncRun, sync: Mapping[str, StateEvalResult]) -> dict[str, Any]:
    """The ``async`` entry of ``metrics.json``."""
    from ..config import to_dict
    from ..eval.state import beats_paper

    return {
        "timing": to_dict(run.timing),
        "stream": to_dict(run.settings),
        "stamps": run.stamps,
        "modes": {m: r.to_dict() for m, r in run.results.items()},
        "beats_paper_table2_rmse": beats_paper(run.results["fused"]),
        "stats": {m: dataclasses.asdict(st) for m, st in run.stats.items()},
        "missed_outputs": dict(run.missed_outputs),
        "comparison": sync_async_comparison(sync, run.results),
    }


def paper_comparison_pair_markdown(sync: StateEvalResult, asyn: StateEvalResult) -> str:
    """The fused RMSE of both runs next to the paper's Table II, a pass mark for each run:
    cells ``sync / async / paper``."""
    from ..eval.state import PAPER_TABLE_II, QUANTITIES

    labels = {"pos": "pos [m]", "psi_deg": "psi [deg]", "v": "v [m/s]",
              "omega_deg": "omega [deg/s]"}

    def cell(x: float, ref: float | None) -> str:
        if not np.isfinite(x):
            return "- (no match)"
        return f"{x:.3f}" if ref is None else f"{x:.3f} {'ok' if x < ref else 'WORSE'}"

    lines = ["| agent | " + " | ".join(f"RMSE {labels[q]} sync / async / paper"
                                       for q in QUANTITIES) + " |",
             "|---" * (1 + len(QUANTITIES)) + "|"]
    for name, a in sync.agents.items():
        ref = PAPER_TABLE_II.get(name)
        b = asyn.agents.get(name)
        cells = []
        for q in QUANTITIES:
            r = None if ref is None else ref["rmse"][q]
            x = a.stats[q].rmse
            y = b.stats[q].rmse if b is not None else float("nan")
            cells.append(f"{cell(x, r)} / {cell(y, r)} / " + ("-" if r is None else f"{r:g}"))
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def side_by_side(sync: Mapping[str, StateEvalResult],
                 asyn: Mapping[str, StateEvalResult]) -> dict[str, StateEvalResult]:
    """Both runs' modes, interleaved (``fused sync``, ``fused async``, ...), for Table III."""
    out: dict[str, StateEvalResult] = {}
    for m in sync:
        out[f"{m} sync"] = sync[m]
        if m in asyn:
            out[f"{m} async"] = asyn[m]
    return out


def position_summary(comparison: Mapping[str, Any]) -> str:
    """One line: the fused position RMSE of both runs and the change."""
    a, b = comparison["fused_pos_rmse"]["sync"], comparison["fused_pos_rmse"]["async"]
    ratio = comparison["fused_pos_rmse_ratio"]
    parts = []
    for k, label in (("mean", "mean over agents"), ("pooled", "pooled")):
        if a[k] is None or b[k] is None:
            parts.append(f"{label}: -")
            continue
        parts.append(f"{label} {a[k]:.4f} -> {b[k]:.4f} m ({100 * (ratio[k] - 1):+.1f} %)")
    return "fused position RMSE sync -> async: " + "; ".join(parts) + "\n"


def demo_metrics(
    sensors: DemoSensors, n: int, results: Mapping[str, StateEvalResult],
    asynchronous: AsyncRun | None = None,
) -> dict[str, Any]:
    """The content of ``metrics.json``: the run's settings and every mode's results (and,
    with ``asynchronous``, the async run's under ``async``)."""
    from ..eval.state import beats_paper

    cfg, camera_mode = sensors.demo_config, sensors.camera_mode
    out = {
        "scenario": sensors.scenario.config.name,
        "seed": int(sensors.seed),
        "camera": camera_mode,
        "camera_preset": cfg.cnn_camera if camera_mode == "cnn" else cfg.camera,
        "lidar_sensor": cfg.lidar_sensor,
        "lidar_segmentation": sensors.lidar_seg,
        "frames": n,
        "modes": {m: r.to_dict() for m, r in results.items()},
        "beats_paper_table2_rmse": beats_paper(results["fused"]),
    }
    if asynchronous is not None:
        out["async"] = async_metrics(asynchronous, results)
    return out


def write_report(
    out: Path, metrics: Mapping[str, Any], results: Mapping[str, StateEvalResult],
    async_results: Mapping[str, StateEvalResult] | None = None,
) -> None:
    """Write ``metrics.json`` and ``tables.md`` (Tables II and III, continuity) into ``out``;
    with ``async_results`` also the async run's, next to the synchronous ones."""
    from ..eval.state import (
        paper_comparison_markdown,
        table2_markdown,
        table3_markdown,
        tracking_markdown,
        write_json,
    )

    write_json(out / "metrics.json", metrics)
    m = metrics
    header = (
        f"# fusionmot demo: scenario `{m['scenario']}`, seed {m['seed']}, camera `{m['camera']}`, "
        f"LiDAR `{m['lidar_sensor']}` ({m['lidar_segmentation']}), {m['frames']} frames\n\n"
    )
    md = (
        header
        + "## Table II (fused): state-estimation errors per agent\n\n"
        + table2_markdown(results["fused"])
        + "\n## Fused RMSE vs the paper's Table II\n\n"
        + paper_comparison_markdown(results["fused"])
        + "\n## Table III: errors per mode (pooled over agents)\n\n"
        + table3_markdown(results)
        + "\n## Track continuity per agent (coverage / id switches / fragmentations / "
        "time to confirm)\n\n"
        + tracking_markdown(results)
    )
    if async_results is not None:
        md += async_markdown(metrics, results, async_results)
    (out / "tables.md").write_text(md, encoding="utf-8")


def async_markdown(metrics: Mapping[str, Any], results: Mapping[str, StateEvalResult],
                   async_results: Mapping[str, StateEvalResult]) -> str:
    """The async run's sections of ``tables.md``."""
    from ..eval.state import table2_markdown, table3_markdown, tracking_markdown

    a = metrics["async"]
    timing = ", ".join(
        f"{k} {v['rate']:g} Hz (phase {1e3 * v['phase']:g} ms, latency "
        f"{1e3 * v['latency']['mean']:g} +- {1e3 * v['latency']['std']:g} ms)"
        for k, v in a["timing"].items())
    stats = a["stats"]["fused"]
    return (
        "\n# Asynchronous run (StreamTracker, sensors at their own rates, messages in arrival "
        f"order)\n\nTiming: {timing}; max_delay {a['stream']['max_delay']:g} s; "
        f"{a['stamps']} LiDAR stamps scored. Fused tracker: {stats['processed']} frames "
        f"processed, {stats['cross_births']} births across stamps, late drops "
        f"{stats['late']}.\n\n"
        + "## Table II (fused, async): state-estimation errors per agent\n\n"
        + table2_markdown(async_results["fused"])
        + "\n## Fused RMSE, sync / async, vs the paper's Table II\n\n"
        + paper_comparison_pair_markdown(results["fused"], async_results["fused"])
        + "\n" + position_summary(a["comparison"])
        + "\n## Table III: errors per mode (pooled over agents), sync and async\n\n"
        + table3_markdown(side_by_side(results, async_results))
        + "\n## Track continuity per agent, async\n\n"
        + tracking_markdown(async_results)
    )


def track_paths(log: Sequence[TrackedFrame], mode: str) -> dict[int, np.ndarray]:
    """Map-frame (x, y) [m] of each of ``mode``'s tracks, shape (len(log), 2), NaN where the
    track was not reported (track positions moved out of the ego frame by its pose)."""
    paths: dict[int, np.ndarray] = {}
    for tf in log:
        ex, ey, epsi = tf.frame.ego_pose
        c, s = np.cos(epsi), np.sin(epsi)
        for trk in tf.tracks[mode]:
            x, y = float(trk.state[0]), float(trk.state[1])
            row = paths.setdefault(trk.id, np.full((len(log), 2), np.nan))
            row[tf.frame.index] = (ex + c * x - s * y, ey + s * x + c * y)
    return paths


def plot_modes(
    out: Path, scenario: Any, log: Sequence[TrackedFrame],
    results: Mapping[str, StateEvalResult],
) -> None:
    """Write ``errors_<mode>.png`` (errors over time) and ``bev_<mode>.png`` (map view of the
    tracks against the truth) for every mode."""
    from ..viz import plot_bev_tracks, plot_errors

    n, name = len(log), scenario.config.name
    ego = scenario.ego_path()[:n, :2]
    truth = {a: scenario.agent_path(a)[:n, :2] for a in scenario.agent_names}
    for m, result in results.items():
        plot_errors(result, out / f"errors_{m}.png", title=f"{name}: {m} mode")
        plot_bev_tracks(truth, track_paths(log, m), out / f"bev_{m}.png", ego_path=ego,
                        static=scenario.static_objects(),
                        title=f"{name}, {m} mode: tracks (thin, by id) vs truth")


def demo_timing(sensors: DemoSensors, timing: str | Path | None = None) -> Any:
    """The async run's sensor timing: the ``timing:`` section of the file ``timing``, else
    the scenario's, else the packaged preset (:func:`fusionmot.sim.timing.load_timing`)."""
    from ..sim.timing import load_timing

    if timing is None:
        return load_timing(sensors.data)
    given = load_yaml(timing)
    if not isinstance(given, dict) or not isinstance(given.get("timing"), dict):
        raise ValueError(f"--timing file {str(timing)!r} has no timing: section")
    return load_timing(given)


def run_demo(
    scenario: str | Path = "urban",
    seed: int = 0,
    camera: str = "cnn",
    out: str | Path = "runs/demo",
    frames: int | None = None,
    lidar_sensor: str | None = None,
    lidar_seg: str = "processor",
    camera_preset: str | None = None,
    gif: bool = True,
    progress: bool = True,
    asynchronous: bool = False,
    timing: str | Path | None = None,
    mcap: bool = False,
    rerun: bool = False,
) -> DemoResult:
    """Run the demo (see the module docstring) and write its report; returns the metrics.

    Simulate and measure (:class:`DemoSensors`), track every mode (:func:`step_trackers`),
    evaluate (:func:`evaluate_modes`), write the report (:func:`write_report`), plot
    (:func:`plot_modes`) and animate the fused mode (:func:`fusionmot.viz.animate_bev`).

    With ``asynchronous`` (or a ``timing`` file, or a scenario with a ``timing:`` section)
    the same drive is also run with the sensors at their own rates (:func:`track_stream`)
    and reported next to the synchronous run. ``mcap`` / ``rerun`` write ``tracks.mcap`` /
    ``run.rrd`` of the fused mode (and ``tracks_async.mcap`` / ``run_async.rrd``).
    """
    from ..viz import animate_bev, plot_errors

    if frames is not None and frames < 2:
        raise ValueError(f"frames must be >= 2, got {frames}")
    sensors = DemoSensors(scenario, seed, camera, lidar_sensor, lidar_seg, camera_preset)
    scen, demo_cfg = sensors.scenario, sensors.demo_config
    asynchronous = bool(asynchronous or timing is not None or sensors.data.get("timing"))
    timing_cfg = demo_timing(sensors, timing) if asynchronous else None
    settings = None
    if asynchronous:
        from .stream_run import StreamSettings

        settings = from_dict(StreamSettings, sensors.data.get("stream") or {}, "stream")
        if demo_cfg.cnn_lidar_ground and sensors.camera_mode == "cnn":
            raise ValueError(
                "demo.cnn_lidar_ground needs a LiDAR scan and an image of the same instant; "
                "the asynchronous run (--async) has none: set it false for --async"
            )
    n = len(scen) if frames is None else min(frames, len(scen))
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)

    trackers = mode_trackers(sensors.tracker_config)
    log: list[TrackedFrame] = []
    bev: list[BevFrame] = []
    tracking = 0.0
    files: list[Path] = []
    with contextlib.ExitStack() as stack:
        writers = ViewerWriters(stack, out, mcap=mcap, rerun=rerun, calib=sensors.calib,
                                point_stride=demo_cfg.point_stride)
        files += writers.files
        for sf in _progress(sensors.frames(n), n, f"demo {scen.config.name} "
                            f"({sensors.camera_mode} camera)", progress):
            t0 = time.perf_counter()
            tracks = step_trackers(trackers, sf)
            tracking += time.perf_counter() - t0
            log.append(TrackedFrame(sf.frame, sf.visible, tracks))
            if gif and sf.frame.index % demo_cfg.gif_stride == 0:
                bev.append(bev_frame(sf, tracks["fused"], demo_cfg))
            if writers:
                writers.write(sf.frame.t, tracks["fused"], points=sf.scan.points,
                              clusters=sf.lidar, detections=sf.camera, image=sf.image,
                              calib=sensors.calib, pose=sf.frame.ego_pose)

    async_run = None
    if asynchronous:
        with contextlib.ExitStack() as stack:
            writers = ViewerWriters(stack, out, "_async", mcap=mcap, rerun=rerun,
                                    calib=sensors.calib, point_stride=demo_cfg.point_stride)
            files += writers.files
            async_run = track_stream(sensors, timing_cfg, settings, n, progress,
                                     on_release=_async_writer(writers, sensors.calib)
                                     if writers else None)

    results = evaluate_modes(log, demo_cfg.match_gate)
    metrics = demo_metrics(sensors, n, results, async_run)
    write_report(out, metrics, results, None if async_run is None else async_run.results)
    plot_modes(out, scen, log, results)
    if async_run is not None:
        for m, result in async_run.results.items():
            plot_errors(result, out / f"errors_async_{m}.png",
                        title=f"{scen.config.name}: {m} mode, async")
    if bev:
        animate_bev(bev, out / "bev.gif", fps=demo_cfg.gif_fps,
                    title=f"{scen.config.name} fused")
    timings = {**sensors.timings, "tracking": tracking}
    if async_run is not None:
        timings.update({f"async_{k}": v for k, v in async_run.timings.items()})
    logger.info("timings [s]: %s", {k: round(v, 1) for k, v in timings.items()})
    return DemoResult(metrics=metrics, results=results, out=out,
                      camera_mode=sensors.camera_mode, timings=timings,
                      async_run=async_run, files=files)


def _async_writer(writers: ViewerWriters, calib: Any) -> Any:
    """``on_release`` of :func:`track_stream` that writes the fused outputs with the scan at
    their stamp and the latest camera frame processed before them."""
    from .stream_run import Output

    scans: dict[float, StreamInput] = {}
    state: dict[str, StreamInput | None] = {"camera": None}
    cams: dict[float, StreamInput] = {}

    def on_release(inp: StreamInput | None, released: Mapping[str, list[Any]]) -> None:
        if inp is not None and inp.sensor == "lidar":
            scans[inp.t] = inp
        elif inp is not None and inp.sensor == "camera":
            cams[inp.t] = inp
        for item in released.get("fused", []):
            if not isinstance(item, Output):
                if "camera" in item.sensors:
                    state["camera"] = cams.pop(item.t, state["camera"])
                continue
            scan = scans.pop(item.t, None)
            cam = state["camera"]
            writers.write(item.t, item.tracks,
                          points=None if scan is None else scan.scan.points,
                          clusters=None if scan is None else scan.lidar,
                          detections=None if cam is None else cam.camera,
                          image=None if cam is None else cam.image, calib=calib,
                          pose=None if scan is None else scan.pose)
            for d in (scans, cams):
                for t in [t for t in d if t < item.t]:
                    del d[t]

    return on_release


def _progress(frames: Iterator[SensorFrame], n: int, desc: str, show: bool) -> Iterator[Any]:
    """``frames`` behind a tqdm bar of ``n`` frames when ``show``."""
    if not show:
        return frames
    from tqdm import tqdm

    return iter(tqdm(frames, total=n, unit="frame", desc=desc))


def run(args: argparse.Namespace) -> int:
    """Entry point of ``fusionmot demo``."""
    from ..eval.state import paper_comparison_markdown, table2_markdown, table3_markdown

    t0 = time.perf_counter()
    res = run_demo(
        scenario=args.scenario,
        seed=args.seed,
        camera=args.camera,
        out=args.out,
        frames=args.frames,
        lidar_sensor=args.lidar_sensor,
        lidar_seg=args.lidar_seg,
        camera_preset=args.camera_preset,
        gif=not args.no_gif,
        progress=not args.no_progress,
        asynchronous=args.asynchronous,
        timing=args.timing,
        mcap=args.mcap,
        rerun=args.rerun,
    )
    print(f"\nTable II (fused, camera = {res.camera_mode}): state-estimation errors per agent\n")
    print(table2_markdown(res.results["fused"]))
    a = res.async_run
    if a is None:
        print("Fused RMSE vs the paper's Table II\n")
        print(paper_comparison_markdown(res.results["fused"]))
        print("Table III: errors per mode (pooled over agents)\n")
        print(table3_markdown(res.results))
    else:
        st = a.stats["fused"]
        print(f"Table II (fused, async, camera = {res.camera_mode}): {a.stamps} LiDAR stamps, "
              f"{st.processed} frames processed, {st.cross_births} births across stamps\n")
        print(table2_markdown(a.results["fused"]))
        print("Fused RMSE, sync / async, vs the paper's Table II\n")
        print(paper_comparison_pair_markdown(res.results["fused"], a.results["fused"]))
        print(position_summary(res.metrics["async"]["comparison"]))
        print("Table III: errors per mode (pooled over agents), sync and async\n")
        print(table3_markdown(side_by_side(res.results, a.results)))
    t = {k: round(v, 1) for k, v in res.timings.items()}
    extra = "".join(f", {p.name}" for p in res.files)
    print(f"report: {res.out}/ (tables.md, metrics.json, *.png, bev.gif{extra}); "
          f"{time.perf_counter() - t0:.0f} s total, stages [s] {t}")
    return 0
