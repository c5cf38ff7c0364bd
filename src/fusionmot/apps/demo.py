"""``fusionmot demo``: the whole pipeline on a simulated scenario, with the paper's tables.

For every frame of the scenario (a packaged ``configs/sim/<name>.yaml`` or a file):

1. the simulated LiDAR scan goes through :class:`fusionmot.lidar.LidarProcessor`;
2. the camera image is rendered and run through the CNN (:class:`fusionmot.camera.MonoDetector`),
   or, with ``--camera noise``, detections come from the detection-noise model;
3. the *same* measurements feed three trackers: ``fused``, ``camera`` and ``lidar`` mode;
4. each tracker's confirmed tracks are scored against the ground truth
   (:mod:`fusionmot.eval.state`).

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
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .._validate import bool_flag, positive_float, positive_int, prob_float
from ..classes import CLASS_NAMES
from ..config import available_scenarios, from_dict, load_yaml
from ..pipeline import lidar_ground_model

__all__ = ["DemoConfig", "DemoResult", "add_arguments", "run", "run_demo"]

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

    The same random streams as ``fusionmot demo --seed N`` (LiDAR ``[seed, 1]``, noise model
    ``[seed, 2]``, renderer ``[seed, 3]``), so :meth:`frames` yields exactly the measurements
    the demo's trackers get; ``benchmarks/tracker_replay.py`` caches them to compare tracker
    settings without re-simulating. Parameters as for :func:`run_demo`.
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
        self._processor = None
        if demo_cfg.cnn_lidar_ground and lidar_seg != "processor":
            raise ValueError(
                "demo.cnn_lidar_ground needs the LiDAR processor's ground mask: use "
                f"lidar_seg 'processor' (--lidar-seg processor), got {lidar_seg!r}"
            )
        if lidar_seg == "processor":
            from ..lidar import LidarConfig, LidarProcessor

            self._processor = LidarProcessor(from_dict(LidarConfig, data.get("lidar") or {},
                                                       "lidar"))
        self._detector, self.camera_mode = _make_camera_detector(
            camera, demo_cfg.cnn_flip_test, demo_cfg.cnn_refine_depth,
            demo_cfg.cnn_lidar_ground,
        )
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
        from ..sim.lidar import label_clusters
        from ..types import LidarMeasurement

        cfg = self.demo_config
        if self.camera_mode == "cnn":
            from ..sim.render import render_image
        n = len(self.scenario) if n is None else min(n, len(self.scenario))
        for k in range(n):
            f = self.scenario.frame(k)
            t0 = time.perf_counter()
            scan = self._lidar_sim.scan(f.world, rng=self._lidar_rng)
            t1 = time.perf_counter()
            if self._processor is not None:
                lidar = [c.to_measurement() for c in self._processor.process(scan.points)]
            else:
                lidar = [
                    LidarMeasurement(float(p[:, 0].mean()), float(p[:, 1].mean()),
                                     n_points=len(p), points_xy=p[:, :2])
                    for p in label_clusters(scan, 3).values()
                ]
            t2 = time.perf_counter()
            if self.camera_mode == "cnn":
                image = render_image(f.world, self.calib, rng=self._render_rng)
                ground = (lidar_ground_model(self._processor, scan.points)
                          if cfg.cnn_lidar_ground else None)  # MonoDetector: None is flat
                cam = _scale_covariance(self._detector.detect(image, self.calib, ground=ground),
                                        cfg.cnn_sigma_scale)
                vis_cam = self._noise.visibility(f.world)
            else:
                cam = self._noise.detect_world(f.world)
                vis_cam = self._noise.last_visibility
            t3 = time.perf_counter()
            counts = scan.counts()
            visible = {
                a.name
                for a in f.truth
                if np.hypot(a.x, a.y) <= cfg.max_range[a.cls]
                and (
                    counts.get(a.id, 0) >= cfg.min_lidar_points
                    or vis_cam.get(a.id, 0.0) >= cfg.min_camera_visible
                )
            }
            self.timings["lidar_sim"] += t1 - t0
            self.timings["lidar_proc"] += t2 - t1
            self.timings["camera"] += t3 - t2
            yield SensorFrame(f, scan, lidar, cam, visible)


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
    """Run the demo (see the module docstring) and write its report; returns the metrics."""
    from .. import Tracker
    from ..eval.state import (
        StateEvaluator,
        beats_paper,
        paper_comparison_markdown,
        table2_markdown,
        table3_markdown,
        tracking_markdown,
        write_json,
    )
    from ..viz import BevFrame, animate_bev, plot_bev_tracks, plot_errors

    if frames is not None and frames < 2:
        raise ValueError(f"frames must be >= 2, got {frames}")
    sensors = DemoSensors(scenario, seed, camera, lidar_sensor, lidar_seg, camera_preset)
    scen, demo_cfg, camera_mode = sensors.scenario, sensors.demo_config, sensors.camera_mode
    tracker_cfg = sensors.tracker_config

    trackers = {m: Tracker(tracker_cfg.replace(mode=m)) for m in MODES}
    evals = {m: StateEvaluator(gate=demo_cfg.match_gate) for m in MODES}
    n = len(scen) if frames is None else min(frames, len(scen))
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    track_map: dict[str, dict[int, list[tuple[int, float, float]]]] = {m: {} for m in MODES}
    bev: list[BevFrame] = []
    tracking = 0.0
    iterator: Any = sensors.frames(n)
    if progress:
        from tqdm import tqdm

        iterator = tqdm(iterator, total=n, unit="frame",
                        desc=f"demo {scen.config.name} ({camera_mode} camera)")
    for sf in iterator:
        f, scan, lidar, cam, k = sf.frame, sf.scan, sf.lidar, sf.camera, sf.frame.index
        t3 = time.perf_counter()
        ex, ey, epsi = f.ego_pose
        c, s = np.cos(epsi), np.sin(epsi)
        fused_tracks = []
        for m in MODES:
            tracks = trackers[m].step(f.t, f.ego, lidar=lidar, camera=cam)
            evals[m].add_frame(f.t, f.truth, tracks, sf.visible)
            for trk in tracks:
                x, y = float(trk.state[0]), float(trk.state[1])
                xm, ym = ex + c * x - s * y, ey + s * x + c * y
                track_map[m].setdefault(trk.id, []).append((k, xm, ym))
            if m == "fused":
                fused_tracks = [
                    (trk.id, *map(float, trk.state[:4]),
                     *(trk.dims[:2] if trk.dims else (1.0, 1.0)), trk.cls)
                    for trk in tracks
                ]
        tracking += time.perf_counter() - t3
        if gif and k % demo_cfg.gif_stride == 0:
            pts = scan.points[scan.labels != 0][:: demo_cfg.point_stride, :3]
            gnd = scan.points[scan.labels == 0][:: demo_cfg.point_stride * 8, :3]
            bev.append(
                BevFrame(
                    t=f.t,
                    points=np.vstack([gnd, pts]),
                    clusters=np.array([[z.x, z.y] for z in lidar]).reshape(-1, 2),
                    camera=[(z.x, z.y, z.psi, z.cls) for z in cam],
                    tracks=fused_tracks,
                    truth=[(a.name, a.x, a.y, a.psi, a.dims[0], a.dims[1]) for a in f.truth],
                )
            )
    timings = {**sensors.timings, "tracking": tracking}
    lidar_seg = sensors.lidar_seg

    results = {m: evals[m].result() for m in MODES}
    metrics = {
        "scenario": scen.config.name,
        "seed": int(seed),
        "camera": camera_mode,
        "camera_preset": demo_cfg.cnn_camera if camera_mode == "cnn" else demo_cfg.camera,
        "lidar_sensor": demo_cfg.lidar_sensor,
        "lidar_segmentation": lidar_seg,
        "frames": n,
        "modes": {m: results[m].to_dict() for m in MODES},
        "beats_paper_table2_rmse": beats_paper(results["fused"]),
    }
    write_json(out / "metrics.json", metrics)

    header = (
        f"# fusionmot demo: scenario `{scen.config.name}`, seed {seed}, camera `{camera_mode}`, "
        f"LiDAR `{demo_cfg.lidar_sensor}` ({lidar_seg}), {n} frames\n\n"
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

    ego = scen.ego_path()[:n, :2]
    truth_paths = {name: scen.agent_path(name)[:n, :2] for name in scen.agent_names}
    for m in MODES:
        plot_errors(results[m], out / f"errors_{m}.png", title=f"{scen.config.name}: {m} mode")
        paths = {}
        for tid, rows in track_map[m].items():
            arr = np.full((n, 2), np.nan)
            for k, x, y in rows:
                arr[k] = (x, y)
            paths[tid] = arr
        plot_bev_tracks(truth_paths, paths, out / f"bev_{m}.png", ego_path=ego,
                        static=scen.static_objects(),
                        title=f"{scen.config.name}, {m} mode: tracks (thin, by id) vs truth")
    if gif and bev:
        animate_bev(bev, out / "bev.gif", fps=demo_cfg.gif_fps,
                    title=f"{scen.config.name} fused")
    logger.info("timings [s]: %s", {k: round(v, 1) for k, v in timings.items()})
    return DemoResult(metrics=metrics, results=results, out=out, camera_mode=camera_mode,
                      timings=timings)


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

