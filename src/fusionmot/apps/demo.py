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
``bev_<mode>.png`` and ``bev.gif``.

Visibility (which frames are scored, and coverage, fragmentation, time to confirm): an agent is
*visible* in a frame when it is within ``demo.max_range`` of the ego (per class, as in the
nuScenes tracking benchmark) and has at least ``demo.min_lidar_points`` LiDAR returns or a
camera visible fraction of at least ``demo.min_camera_visible`` (inside the image).
"""

from __future__ import annotations

import argparse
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

if TYPE_CHECKING:
    from ..eval.state import StateEvalResult
    from ..tracking import Tracker, TrackerConfig
    from ..types import Track
    from ..viz import BevFrame

__all__ = [
    "DemoConfig", "DemoResult", "DemoSensors", "SensorFrame", "TrackedFrame", "add_arguments",
    "bev_frame", "demo_metrics", "evaluate_modes", "mode_trackers", "plot_modes", "run",
    "run_demo", "step_trackers", "track_paths", "write_report",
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
        ``benchmarks/cnn_sigma_calibration.py``; see ``configs/sim/urban.yaml``.
    cnn_flip_test : bool
        Run the CNN with ``DetectorConfig(flip_test=True)`` (the image and its mirror image,
        outputs averaged). ``cnn_sigma_scale`` must be measured with the same setting.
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
        camera-only mode then uses the LiDAR's ground too. Off in both shipped scenes: on
        the slope scene it helped the camera-only mode and hurt the fused one (README, the
        demo section).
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
    parser.add_argument("--no-gif", action="store_true", help="skip the animated GIF")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def _load_sections(path: Path) -> dict[str, Any]:
    data = load_yaml(path)
    if not isinstance(data, dict):
        raise ValueError(f"scenario file {str(path)!r} must hold a mapping")
    known = {"scenario", "demo", "tracker", "lidar", "camera_noise"}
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
    """

    frame: Any
    scan: Any
    lidar: list[Any]
    camera: list[Any]
    visible: set[str]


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
            lidar, camera = self._measure(f, scan)
            yield SensorFrame(f, scan, lidar, camera, self._visible(f, scan))

    def _measure(self, frame: Any, scan: Any) -> tuple[list[Any], list[Any]]:
        """The frame's LiDAR and camera measurements, through :attr:`pipeline`."""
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
        return meas.lidar, meas.camera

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


def demo_metrics(
    sensors: DemoSensors, n: int, results: Mapping[str, StateEvalResult]
) -> dict[str, Any]:
    """The content of ``metrics.json``: the run's settings and every mode's results."""
    from ..eval.state import beats_paper

    cfg, camera_mode = sensors.demo_config, sensors.camera_mode
    return {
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


def write_report(
    out: Path, metrics: Mapping[str, Any], results: Mapping[str, StateEvalResult]
) -> None:
    """Write ``metrics.json`` and ``tables.md`` (Tables II and III, continuity) into ``out``."""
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
    (out / "tables.md").write_text(md, encoding="utf-8")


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
) -> DemoResult:
    """Run the demo (see the module docstring) and write its report; returns the metrics.

    Simulate and measure (:class:`DemoSensors`), track every mode (:func:`step_trackers`),
    evaluate (:func:`evaluate_modes`), write the report (:func:`write_report`), plot
    (:func:`plot_modes`) and animate the fused mode (:func:`fusionmot.viz.animate_bev`).
    """
    from ..viz import animate_bev

    if frames is not None and frames < 2:
        raise ValueError(f"frames must be >= 2, got {frames}")
    sensors = DemoSensors(scenario, seed, camera, lidar_sensor, lidar_seg, camera_preset)
    scen, demo_cfg = sensors.scenario, sensors.demo_config
    n = len(scen) if frames is None else min(frames, len(scen))
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)

    trackers = mode_trackers(sensors.tracker_config)
    log: list[TrackedFrame] = []
    bev: list[BevFrame] = []
    tracking = 0.0
    for sf in _progress(sensors.frames(n), n, f"demo {scen.config.name} "
                        f"({sensors.camera_mode} camera)", progress):
        t0 = time.perf_counter()
        tracks = step_trackers(trackers, sf)
        tracking += time.perf_counter() - t0
        log.append(TrackedFrame(sf.frame, sf.visible, tracks))
        if gif and sf.frame.index % demo_cfg.gif_stride == 0:
            bev.append(bev_frame(sf, tracks["fused"], demo_cfg))

    results = evaluate_modes(log, demo_cfg.match_gate)
    metrics = demo_metrics(sensors, n, results)
    write_report(out, metrics, results)
    plot_modes(out, scen, log, results)
    if bev:
        animate_bev(bev, out / "bev.gif", fps=demo_cfg.gif_fps,
                    title=f"{scen.config.name} fused")
    timings = {**sensors.timings, "tracking": tracking}
    logger.info("timings [s]: %s", {k: round(v, 1) for k, v in timings.items()})
    return DemoResult(metrics=metrics, results=results, out=out,
                      camera_mode=sensors.camera_mode, timings=timings)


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
    )
    print(f"\nTable II (fused, camera = {res.camera_mode}): state-estimation errors per agent\n")
    print(table2_markdown(res.results["fused"]))
    print("Fused RMSE vs the paper's Table II\n")
    print(paper_comparison_markdown(res.results["fused"]))
    print("Table III: errors per mode (pooled over agents)\n")
    print(table3_markdown(res.results))
    t = {k: round(v, 1) for k, v in res.timings.items()}
    print(f"report: {res.out}/ (tables.md, metrics.json, *.png, bev.gif); "
          f"{time.perf_counter() - t0:.0f} s total, stages [s] {t}")
    return 0
