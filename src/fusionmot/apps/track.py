"""``fusionmot track``: track the road users of a recording (ROS 1 / ROS 2 bag, MCAP).

The recording is opened with :class:`fusionmot.io.Recording` and its sensor messages, in
capture-stamp order, feed one :class:`fusionmot.StreamTracker` through
:class:`fusionmot.apps.stream_run.StreamRun` (the loop ``fusionmot demo --async`` feeds the
simulator's messages through):

* ``sensor_msgs/PointCloud2`` (in the base frame through TF) ->
  :class:`fusionmot.lidar.LidarProcessor` (the config's ``lidar:`` section) -> one
  :class:`~fusionmot.LidarMeasurement` per cluster (centroid of the visible surface);
* camera: ``sensor_msgs/Image`` / ``CompressedImage`` -> :class:`fusionmot.camera.MonoDetector`
  with the CameraInfo calibration and the camera's TF pose, **or** the
  ``vision_msgs/Detection3DArray`` of an external detector, read as they are. When a recording
  has both, the detections are used unless ``--camera-topic`` names the images;
* ``nav_msgs/Odometry`` / ``geometry_msgs/TwistStamped`` -> ``add_ego``. Without odometry the
  command refuses to run: the tracker predicts in the moving ego frame and needs the ego's
  motion. ``--assume-static-ego`` takes the ego as standing still instead (right for a parked
  car; for a moving one every track then inherits the ego's motion, so its speeds are wrong).

Topics come from the config's ``recording:`` section (:class:`fusionmot.io.RecordingConfig`;
each input ``auto``-detected by type where unambiguous), overridden by ``--lidar-topic``,
``--camera-topic``, ``--detections-topic``, ``--odom-topic`` and ``--base-frame``. The tracker
is the ``tracker:`` section (packaged ``configs/default.yaml`` when no ``--config``), the stream
settings the ``stream:`` section (:class:`StreamSettings`; ``--max-delay`` overrides).

Output (in ``--out``), at every LiDAR stamp, or with ``--rate HZ`` at every multiple of
``1 / HZ``: the confirmed tracks predicted to the stamp ``t`` from every frame captured up to
``t``, once the newest stamp is ``max_delay`` past it (:class:`~fusionmot.apps.stream_run.
Output`):

* ``tracks.jsonl`` always (:class:`fusionmot.io.TracksJsonlWriter`; with ``x_odom``,
  ``y_odom`` when the odometry has a pose);
* ``tracks.mcap`` with ``--mcap`` (Foxglove: tracks, points, clusters, detections);
* ``run.rrd`` with ``--rerun`` (rerun: the same, and the images);
* ``summary.json``: messages per topic, drops, time per stage;
* with ``--truth FILE`` (a ``truth.jsonl``, written by ``fusionmot sim-bag``): the paper's
  Table II against the simulator's truth (:mod:`fusionmot.eval.stream`), in ``tables.md``
  and ``metrics.json``.

Each file is written under a temporary name and renamed when complete, so a failure leaves
no half-written output. The summary printed at the end gives the frames per topic, the dropped
messages (the tracker's :class:`~fusionmot.tracking.stream.StreamStats` and the recording's
counts) and the milliseconds per frame of each stage: decode (per message), LiDAR processing
(per scan), camera (per image or detection array), tracker (per processed sensor frame) and
output.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import math
import time
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .._validate import nonneg_float, positive_float
from ..config import from_dict, load_yaml, packaged_config
from .stream_run import Output, StreamRun, StreamSettings

__all__ = [
    "StreamSettings",
    "TrackSettings",
    "TrackResult",
    "add_arguments",
    "load_track_config",
    "run_track",
    "run",
]

logger = logging.getLogger(__name__)

#: Sections of a ``--config`` file that ``track`` reads.
SECTIONS = ("recording", "lidar", "tracker", "detector", "stream")
#: Sections of a scenario file (and kitti.yaml's), allowed and ignored: a scenario file can be
#: the config.
IGNORED_SECTIONS = ("scenario", "demo", "camera_noise", "timing", "kitti")


@dataclass(frozen=True)
class TrackSettings:
    """Everything a ``--config`` file gives ``track`` (sections as :data:`SECTIONS`)."""

    recording: Any
    lidar: Any
    tracker: Any
    detector: Any
    stream: StreamSettings
    source: str


@dataclass
class TrackResult:
    """What :func:`run_track` did.

    Attributes
    ----------
    out : Path
        The output folder.
    files : list of Path
        The files written.
    summary : dict
        ``summary.json``'s content.
    table2 : object or None
        The :class:`fusionmot.eval.state.StateEvalResult` with ``truth``.
    """

    out: Path
    files: list[Path] = field(default_factory=list)
    summary: dict[str, Any] = field(default_factory=dict)
    table2: Any = None


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``fusionmot track`` (the CLI's help formatter appends the defaults)."""
    parser.add_argument("--bag", required=True,
                        help="the recording: a ROS 1 .bag, a ROS 2 bag folder, a .db3 or .mcap")
    parser.add_argument("--config", default=None,
                        help="YAML with recording:, lidar:, tracker:, detector: and stream: "
                        "sections, or a packaged config's name (e.g. sim/urban); default: the "
                        "packaged configs/default.yaml")
    parser.add_argument("--lidar-topic", default=None,
                        help="PointCloud2 topic (else recording.lidar)")
    parser.add_argument("--camera-topic", default=None,
                        help="Image / CompressedImage topic: run the camera CNN on it")
    parser.add_argument("--detections-topic", default=None,
                        help="Detection3DArray topic of an external detector, used instead of "
                        "images")
    parser.add_argument("--odom-topic", default=None,
                        help="Odometry / TwistStamped topic (else recording.odom)")
    parser.add_argument("--base-frame", default=None,
                        help="the vehicle frame (x forward, y left, z up) the sensors are "
                        "placed in through TF (else recording.base_frame, base_link)")
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--mcap", action="store_true", help="also write tracks.mcap (Foxglove)")
    parser.add_argument("--rerun", action="store_true", help="also write run.rrd (rerun)")
    parser.add_argument("--rate", type=float, default=None,
                        help="output the tracks at this rate [Hz] (at multiples of 1/rate) "
                        "instead of at every LiDAR stamp")
    parser.add_argument("--assume-static-ego", action="store_true",
                        help="without odometry, take the ego as standing still (else no "
                        "odometry is an error)")
    parser.add_argument("--max-delay", type=float, default=None,
                        help="StreamTracker max_delay [s] (else stream.max_delay, 0.2)")
    parser.add_argument("--truth", default=None,
                        help="a truth.jsonl of fusionmot sim-bag: score the tracks against it "
                        "(Table II)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def load_track_config(path: str | Path | None) -> TrackSettings:
    """Read a ``track`` config: a YAML path, a packaged config's name, or None (default.yaml).

    Raises
    ------
    ValueError
        For a missing file, a top-level section that is neither in :data:`SECTIONS` nor a
        scenario's (:data:`IGNORED_SECTIONS`), or a bad key or value in a section.
    """
    from ..io import RecordingConfig
    from ..lidar import LidarConfig
    from ..tracking import TrackerConfig

    if path is None:
        file = packaged_config("default")
    else:
        file = Path(path)
        if not file.is_file() and file.suffix not in (".yaml", ".yml"):
            file = packaged_config(str(path))
    data = load_yaml(file)
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ValueError(f"config file {str(file)!r} must hold a mapping, got "
                         f"{type(data).__name__}")
    unknown = sorted(set(data) - set(SECTIONS) - set(IGNORED_SECTIONS))
    if unknown:
        raise ValueError(f"config file {str(file)!r}: unknown section(s) {unknown}; track reads "
                         f"{list(SECTIONS)} (and ignores a scenario's {list(IGNORED_SECTIONS)})")
    detector = data.get("detector")
    return TrackSettings(
        recording=RecordingConfig.from_mapping(data.get("recording")),
        lidar=from_dict(LidarConfig, data.get("lidar") or {}, "lidar"),
        tracker=TrackerConfig.from_mapping({"tracker": data.get("tracker") or {}}),
        detector=None if detector is None else dict(detector),
        stream=from_dict(StreamSettings, data.get("stream") or {}, "stream"),
        source=str(file),
    )


class _Poses:
    """Odometry poses ``(x, y, yaw)`` by stamp: interpolated between samples, carried on with
    the last sample's speeds after them (a CTRV arc)."""

    def __init__(self) -> None:
        self.t: list[float] = []
        self.pose: list[tuple[float, float, float]] = []
        self.speeds: list[tuple[float, float, float]] = []

    def add(self, t: float, pose: tuple[float, float, float] | None, v: float, omega: float,
            vy: float) -> None:
        if pose is None or (self.t and t <= self.t[-1]):
            return
        self.t.append(t)
        self.pose.append(tuple(float(p) for p in pose))  # type: ignore[arg-type]
        self.speeds.append((v, vy, omega))

    def at(self, t: float) -> tuple[float, float, float] | None:
        if not self.t or t < self.t[0]:
            return None
        i = int(np.searchsorted(self.t, t, side="right")) - 1
        x0, y0, a0 = self.pose[i]
        if i + 1 < len(self.t):
            t0, t1 = self.t[i], self.t[i + 1]
            x1, y1, a1 = self.pose[i + 1]
            f = (t - t0) / (t1 - t0)
            da = math.atan2(math.sin(a1 - a0), math.cos(a1 - a0))
            return (x0 + f * (x1 - x0), y0 + f * (y1 - y0),
                    math.atan2(math.sin(a0 + f * da), math.cos(a0 + f * da)))
        dt = t - self.t[i]
        v, vy, w = self.speeds[i]
        if abs(w * dt) < 1e-9:
            dx, dy = v * dt, vy * dt
        else:  # body-frame displacement of a constant-twist arc
            s, c = math.sin(w * dt), math.cos(w * dt)
            dx, dy = (v * s - vy * (1 - c)) / w, (v * (1 - c) + vy * s) / w
        ca, sa = math.cos(a0), math.sin(a0)
        a = a0 + w * dt
        return (x0 + ca * dx - sa * dy, y0 + sa * dx + ca * dy, math.atan2(math.sin(a),
                                                                         math.cos(a)))


def _recording_config(settings: TrackSettings, lidar_topic: str | None,
                      camera_topic: str | None, detections_topic: str | None,
                      odom_topic: str | None, base_frame: str | None) -> Any:
    import dataclasses

    cfg = settings.recording
    changes: dict[str, Any] = {}
    if lidar_topic is not None:
        changes["lidar"] = lidar_topic
    if odom_topic is not None:
        changes["odom"] = odom_topic
    if base_frame is not None:
        changes["base_frame"] = base_frame
    if camera_topic is not None and detections_topic is not None:
        raise ValueError("--camera-topic and --detections-topic are exclusive: the camera is "
                         "either the images (through the CNN) or an external detector's output")
    if camera_topic is not None:
        changes.update(camera=camera_topic, detections=None)
    if detections_topic is not None:
        changes.update(detections=detections_topic, camera=None)
    return dataclasses.replace(cfg, **changes) if changes else cfg


def _camera_input(rec: Any, mode: str) -> str | None:
    """``"detections"``, ``"camera"`` (images) or None, for the recording's resolved roles."""
    roles = rec.roles
    if roles.detections is not None and roles.camera is not None:
        logger.info("%s has images (%s) and detections (%s): using the detections (name the "
                    "images with --camera-topic to run the CNN on them)", rec.path,
                    roles.camera, roles.detections)
        return "detections"
    if roles.detections is not None:
        return "detections"
    if roles.camera is not None:
        return "camera"
    if mode in ("fused", "camera"):
        raise ValueError(
            f"recording {str(rec.path)!r} has no camera input (no sensor_msgs/Image, "
            "CompressedImage or vision_msgs/Detection3DArray topic, or recording.camera and "
            f"recording.detections are null), but tracker.mode is {mode!r}, which needs one; "
            "name it with --camera-topic / --detections-topic, or use tracker mode 'lidar'"
        )
    return None


def _write_json(path: Path, data: Mapping[str, Any]) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(data, indent=2, allow_nan=False) + "\n", encoding="utf-8")
    tmp.replace(path)


def run_track(
    bag: str | Path,
    out: str | Path,
    *,
    config: str | Path | TrackSettings | None = None,
    lidar_topic: str | None = None,
    camera_topic: str | None = None,
    detections_topic: str | None = None,
    odom_topic: str | None = None,
    base_frame: str | None = None,
    mcap: bool = False,
    rerun: bool = False,
    rate: float | None = None,
    assume_static_ego: bool = False,
    max_delay: float | None = None,
    truth: str | Path | None = None,
    progress: bool = False,
) -> TrackResult:
    """Track a recording and write the outputs (module docstring); parameters as the options.

    Raises
    ------
    ValueError
        For a bad option, config or recording (the message names the file, topic or frame),
        a recording without odometry (unless ``assume_static_ego``), or without the inputs the
        tracker mode needs.
    """
    from ..io import (
        CameraDetections,
        CameraImage,
        FoxgloveWriter,
        LidarScan,
        OdometrySample,
        Recording,
        RerunWriter,
        TracksJsonlWriter,
    )
    from ..lidar import LidarProcessor

    t_all = time.perf_counter()
    settings = config if isinstance(config, TrackSettings) else load_track_config(config)
    if rate is not None:
        rate = positive_float("--rate", rate)
        if truth is not None:
            raise ValueError("--truth scores the tracks at the LiDAR stamps (the truth's); it "
                             "cannot score --rate outputs: drop --rate")
    stream_cfg = settings.stream
    if max_delay is not None:
        import dataclasses

        stream_cfg = dataclasses.replace(stream_cfg, max_delay=nonneg_float("--max-delay",
                                                                            max_delay))
    rec_cfg = _recording_config(settings, lidar_topic, camera_topic, detections_topic,
                                odom_topic, base_frame)
    tracker_cfg = settings.tracker
    mode = tracker_cfg.mode
    out = Path(out)
    result = TrackResult(out)
    counts: Counter[str] = Counter()
    ms: dict[str, float] = Counter()
    n_stage: Counter[str] = Counter()
    outputs = 0

    with Recording(bag, rec_cfg) as rec:
        roles = rec.roles
        if mode in ("fused", "lidar"):
            if roles.lidar is None:
                raise ValueError(f"recording {str(rec.path)!r} has no LiDAR input (no "
                                 "sensor_msgs/PointCloud2 topic, or recording.lidar is null), "
                                 f"but tracker.mode {mode!r} needs one")
        cam_role = _camera_input(rec, mode)
        if roles.odom is None and not assume_static_ego:
            raise ValueError(
                f"recording {str(rec.path)!r} has no odometry (no nav_msgs/Odometry or "
                "geometry_msgs/TwistStamped topic, or recording.odom is null): the tracker "
                "predicts in the moving ego frame and needs the ego's speeds. Name the topic "
                "with --odom-topic, or pass --assume-static-ego if the ego stands still "
                "(on a moving ego every track would then carry the ego's motion)"
            )
        use = [r for r in ("lidar", cam_role, "odom") if r is not None and getattr(roles, r)]
        if mode == "camera":
            use = [r for r in use if r != "lidar"]
        if mode == "lidar":
            use = [r for r in use if r not in ("camera", "detections")]
        detector = None
        if "camera" in use:
            from ..camera import DetectorConfig, MonoDetector

            det_cfg = from_dict(DetectorConfig, settings.detector or {}, "detector")
            detector = MonoDetector.pretrained(det_cfg)
        processor = LidarProcessor(settings.lidar) if "lidar" in use else None
        calib = None
        if rerun and roles.camera_info is not None:
            with contextlib.suppress(ValueError):
                calib = rec.camera_calib()
        run = StreamRun(tracker_cfg, stream_cfg, rate=rate, assume_static_ego=assume_static_ego)
        st = run.tracker
        poses = _Poses()
        scans: dict[float, tuple[np.ndarray, list[Any]]] = {}
        cams: dict[float, tuple[list[Any], np.ndarray | None, Any]] = {}
        last_cam: tuple[list[Any], np.ndarray | None, Any] | None = None
        last_scan: tuple[np.ndarray, list[Any]] | None = None
        out.mkdir(parents=True, exist_ok=True)
        bar: Any = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=round(rec.duration, 2), unit="s", desc=f"track {rec.path.name}",
                       bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} s [{elapsed}<{remaining}]")
        with contextlib.ExitStack() as stack:
            jsonl = stack.enter_context(TracksJsonlWriter(out / "tracks.jsonl"))
            fox = (stack.enter_context(FoxgloveWriter(out / "tracks.mcap",
                                                      base_frame=rec_cfg.base_frame))
                   if mcap else None)
            rrd = stack.enter_context(RerunWriter(out / "run.rrd", calib=calib)) if rerun else None

            def emit(t: float, tracks: list[Any], scan: tuple[np.ndarray, list[Any]] | None
                     ) -> None:
                nonlocal outputs
                clock = time.perf_counter()
                pose = poses.at(t)
                jsonl.write(t, tracks, odom_pose=pose)
                cam = last_cam
                if fox is not None:
                    fox.write_frame(t, tracks, points=None if scan is None else scan[0],
                                    clusters=None if scan is None else scan[1],
                                    detections=None if cam is None else cam[0],
                                    odom_pose=pose)
                if rrd is not None:
                    rrd.write_frame(t, tracks, points=None if scan is None else scan[0],
                                    clusters=None if scan is None else scan[1],
                                    detections=None if cam is None else cam[0],
                                    image=None if cam is None else cam[1],
                                    calib=None if cam is None else cam[2])
                outputs += 1
                ms["output"] += time.perf_counter() - clock

            def handle(items: list[Any]) -> None:
                nonlocal last_cam, last_scan
                for item in items:
                    if isinstance(item, Output):
                        emit(item.t, item.tracks, last_scan)
                        continue
                    n_stage["tracker"] += 1
                    if "lidar" in item.sensors:
                        last_scan = scans.pop(item.t, None)
                    if "camera" in item.sensors:
                        last_cam = cams.pop(item.t, last_cam)
                done = st.time
                if done is not None:  # frames dropped as late are never processed
                    for d in (scans, cams):
                        for s in [s for s in d if s < done]:
                            del d[s]

            def track(call: Any, *args: Any) -> None:
                clock = time.perf_counter()
                items = call(*args)
                ms["tracker"] += time.perf_counter() - clock
                handle(items)

            first: float | None = None
            events = iter(rec.events(use))
            while True:
                clock = time.perf_counter()
                ev = next(events, None)
                if ev is None:
                    break
                role = ("lidar" if isinstance(ev, LidarScan) else "odom"
                        if isinstance(ev, OdometrySample) else cam_role or "camera")
                ms[f"decode:{role}"] += time.perf_counter() - clock
                n_stage[f"decode:{role}"] += 1
                counts[getattr(ev, "topic", None) or roles.odom or "odom"] += 1
                if first is None:
                    first = ev.t
                if bar is not None:
                    bar.n = min(max(ev.t - first, 0.0), bar.total)
                    bar.refresh()
                if isinstance(ev, OdometrySample):
                    poses.add(ev.t, ev.pose, ev.v, ev.omega, ev.vy)
                    track(run.add_ego, ev.t, ev.v, ev.omega, ev.vy)
                elif isinstance(ev, LidarScan):
                    clock = time.perf_counter()
                    clusters = processor.process(ev.points)
                    meas = [c.to_measurement() for c in clusters]
                    ms["lidar"] += time.perf_counter() - clock
                    n_stage["lidar"] += 1
                    if fox is not None or rrd is not None:
                        scans[ev.t] = (ev.points, meas)
                    track(run.add_lidar, ev.t, meas)
                elif isinstance(ev, CameraImage | CameraDetections):
                    clock = time.perf_counter()
                    if isinstance(ev, CameraImage):
                        if ev.calib is None:
                            raise ValueError(f"images on {ev.topic!r} but {str(rec.path)!r} has "
                                             "no CameraInfo for them (recording.camera_info): "
                                             "the CNN needs the camera's P")
                        dets = detector.detect(ev.image, ev.calib)
                        cams[ev.t] = (dets, ev.image, ev.calib)
                    else:
                        dets = list(ev.detections)
                        cams[ev.t] = (dets, None, None)
                    ms["camera"] += time.perf_counter() - clock
                    n_stage["camera"] += 1
                    track(run.add_camera, ev.t, dets)
            track(run.finish)
            if bar is not None:
                bar.n = bar.total
                bar.close()
        result.files = [out / "tracks.jsonl"] + ([out / "tracks.mcap"] if mcap else []) + (
            [out / "run.rrd"] if rerun else [])
        summary = _summary(rec, run, counts, ms, n_stage, outputs, use,
                           time.perf_counter() - t_all, settings.source)

    if truth is not None:
        from ..eval.state import table2_markdown, write_json
        from ..eval.stream import read_tracks_jsonl, read_truth_jsonl, score_stream

        header, stamps = read_truth_jsonl(truth)
        gate = float(header.get("match_gate", 2.0))
        res = score_stream(stamps, read_tracks_jsonl(out / "tracks.jsonl"), gate=gate)
        result.table2 = res
        write_json(out / "metrics.json", {"truth": str(truth), "gate": gate,
                                          "fused": res.to_dict()})
        title = (f"# fusionmot track: {Path(bag).name} against {Path(truth).name} "
                 f"(scenario {header.get('scenario', '?')}, seed {header.get('seed', '?')})\n\n")
        (out / "tables.md").write_text(title + "## Table II: state-estimation errors per "
                                       "agent\n\n" + table2_markdown(res), encoding="utf-8")
        result.files += [out / "metrics.json", out / "tables.md"]
    _write_json(out / "summary.json", summary)
    result.files.append(out / "summary.json")
    result.summary = summary
    return result


def _summary(rec: Any, run: StreamRun, counts: Counter[str], ms: Mapping[str, float],
             n_stage: Counter[str], outputs: int, use: list[str], seconds: float,
             config: str) -> dict[str, Any]:
    stats = run.tracker.stats
    dropped: dict[str, Any] = {
        f"tracker:{kind}:{sensor}": n
        for kind in ("late", "duplicate", "future", "ignored")
        for sensor, n in getattr(stats, kind).items() if n
    }
    if stats.odometry_dropped:
        dropped["tracker:odometry"] = stats.odometry_dropped
    if run.missed_outputs:
        dropped["outputs:missed"] = run.missed_outputs
    dropped.update({f"recording:{k}": int(v) for k, v in sorted(rec.stats.items()) if v})
    per_frame = {k: 1e3 * v / n_stage[k] for k, v in ms.items()
                 if k != "output" and n_stage[k]}
    if outputs:
        per_frame["output"] = 1e3 * ms.get("output", 0.0) / outputs
    return {
        "recording": str(rec.path), "format": rec.format, "config": config,
        "inputs": {r: getattr(rec.roles, r) for r in use},
        "messages": dict(sorted(counts.items())),
        "processed": dict(stats.processed), "synchronous": stats.synchronous,
        "cross_births": stats.cross_births, "ego_extrapolated": stats.ego_extrapolated,
        "outputs": outputs,
        "dropped": dropped,
        "ms_per_frame": {k: round(v, 3) for k, v in sorted(per_frame.items())},
        "frames_per_stage": dict(sorted(n_stage.items())),
        "seconds": round(seconds, 3),
    }


def run(args: argparse.Namespace) -> int:
    """Entry point of ``fusionmot track``."""
    res = run_track(
        args.bag, args.out, config=args.config, lidar_topic=args.lidar_topic,
        camera_topic=args.camera_topic, detections_topic=args.detections_topic,
        odom_topic=args.odom_topic, base_frame=args.base_frame, mcap=args.mcap,
        rerun=args.rerun, rate=args.rate, assume_static_ego=args.assume_static_ego,
        max_delay=args.max_delay, truth=args.truth, progress=not args.no_progress,
    )
    s = res.summary
    print(f"\n{s['recording']} ({s['format']}): {s['outputs']} outputs in {s['seconds']:.1f} s")
    print("messages per topic:")
    for topic, n in s["messages"].items():
        print(f"  {topic:<32} {n:>7}")
    print(f"processed frames: {s['processed']} ({s['synchronous']} synchronous, "
          f"{s['cross_births']} births across stamps)")
    print("dropped: " + (", ".join(f"{k} {v}" for k, v in s["dropped"].items()) or "none"))
    print("ms per frame: " + ", ".join(f"{k} {v:.2f}" for k, v in s["ms_per_frame"].items()))
    if res.table2 is not None:
        from ..eval.state import table2_markdown

        print("\nTable II: state-estimation errors per agent\n")
        print(table2_markdown(res.table2))
    print("wrote: " + ", ".join(str(p) for p in res.files))
    return 0
