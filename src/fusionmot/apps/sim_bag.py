"""``fusionmot sim-bag``: a simulated drive written as a real recording (ROS 1 / ROS 2 bag, MCAP).

The scenario (a packaged ``configs/sim/<name>.yaml`` or a file) is simulated with the sensor
timing of its ``timing:`` section, or the packaged async preset (:mod:`fusionmot.sim.timing`:
LiDAR 10 Hz, camera 15 Hz, odometry 50 Hz, each message late by a random latency), and every
message is written with :class:`fusionmot.io.BagWriter`: ``header.stamp`` is the capture time,
the message's log time its arrival time, so the bag is in arrival order as a recorder would
have written it.

==========================  ===================================  ===========================
topic                       type                                 content
==========================  ===================================  ===========================
``/lidar/points``           sensor_msgs/PointCloud2              the simulated LiDAR's scan
                                                                 (x, y, z, intensity) in the
                                                                 ``lidar`` frame
``/camera/detections``      vision_msgs/Detection3DArray         the detection-noise model's
                                                                 detections, in the camera's
                                                                 optical frame (``--camera
                                                                 detections`` or ``both``)
``/camera/image_raw``       sensor_msgs/Image (rgb8)             rendered images (``--camera
                                                                 images`` or ``both``;
                                                                 ``.../compressed`` with
                                                                 ``--image-encoding jpeg``)
``/camera/camera_info``     sensor_msgs/CameraInfo               the pinhole model, with every
                                                                 camera frame
``/odom``                   nav_msgs/Odometry                    50 Hz: twist (v, omega) in
                                                                 ``base_link``, pose in ``odom``
``/tf_static``              tf2_msgs/TFMessage                   ``base_link`` -> ``lidar``,
                                                                 ``base_link`` ->
                                                                 ``camera_optical``
==========================  ===================================  ===========================

The camera is ``--camera-preset``: by default the scenario's ``demo.camera`` (the paper's
120-deg ``zed2i`` for the urban scene) for detections only, and ``kitti_p2`` (the geometry the
shipped CNN was trained at) when images are rendered. Rendering takes about 0.13 s per image
(a 20 s drive has 300), so the default is ``--camera detections``.

Beside the recording (``drive.mcap``, ``drive.bag`` or the ROS 2 folder ``drive``) it writes

* ``drive.truth.jsonl``: the true state of every agent at every LiDAR stamp, with its LiDAR
  returns, camera-visible fraction and whether it counts as visible
  (:mod:`fusionmot.eval.stream`, the scoring of ``fusionmot track --truth``);
* ``drive.track.yaml``: a config for ``fusionmot track --config`` that reads this recording
  (its topics; for ROS 1, the integer class ids of its detections) with the scenario's
  ``lidar:`` and ``tracker:`` sections.

Output format: ``--ros1`` or a ``.bag`` path: ROS 1; a ``.mcap`` path: a single ROS 2 MCAP
file; any other path: a ROS 2 bag folder (``--storage`` mcap or sqlite3).
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..config import available_scenarios, from_dict, load_yaml, to_dict

__all__ = [
    "TOPICS",
    "FRAMES",
    "ROS1_CLASS_IDS",
    "SimBagResult",
    "add_arguments",
    "bag_format",
    "sidecar_paths",
    "simulate_bag",
    "run",
]

logger = logging.getLogger(__name__)

#: Topic of each message kind.
TOPICS = {
    "lidar": "/lidar/points",
    "detections": "/camera/detections",
    "image": "/camera/image_raw",
    "compressed": "/camera/image_raw/compressed",
    "camera_info": "/camera/camera_info",
    "odom": "/odom",
    "tf_static": "/tf_static",
}

#: Frame ids.
FRAMES = {"base": "base_link", "lidar": "lidar", "camera": "camera_optical", "odom": "odom"}

#: ROS 1 ``vision_msgs`` has integer class ids: the ids written (and the sidecar's class_map).
ROS1_CLASS_IDS = {"car": 1, "pedestrian": 2, "cyclist": 3}

CAMERA_MODES = ("detections", "images", "both")
IMAGE_ENCODINGS = ("raw", "jpeg", "png")


@dataclass
class SimBagResult:
    """What :func:`simulate_bag` wrote.

    Attributes
    ----------
    path : Path
        The recording.
    format : str
        One of :data:`fusionmot.io.BAG_FORMATS`.
    truth, config : Path
        The sidecars (``.truth.jsonl``, ``.track.yaml``).
    counts : Counter
        Messages written per topic.
    duration : float
        Simulated time [s].
    seconds : dict of str to float
        Wall time per stage [s]: simulation (``lidar``, ``detections``, ``images``,
        ``visibility``, ``scenario``, see :attr:`fusionmot.sim.timing.SensorStream.seconds`),
        ``write`` (serialising and writing) and ``total``.
    """

    path: Path
    format: str
    truth: Path
    config: Path
    counts: Counter[str] = field(default_factory=Counter)
    duration: float = 0.0
    seconds: dict[str, float] = field(default_factory=dict)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``fusionmot sim-bag`` (the CLI's help formatter appends the defaults)."""
    parser.add_argument("--out", required=True,
                        help="output: a .bag (ROS 1), a .mcap (one ROS 2 MCAP file) or a folder "
                        "name (ROS 2 bag); the sidecars .truth.jsonl and .track.yaml go beside it")
    parser.add_argument("--ros1", action="store_true",
                        help="write a ROS 1 bag (.bag is appended to a path without a suffix)")
    parser.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap",
                        help="storage of a ROS 2 bag folder")
    parser.add_argument("--scenario", default="urban",
                        help="a packaged scenario (" + ", ".join(available_scenarios())
                        + ") or the path of a scenario YAML file")
    parser.add_argument("--seed", type=int, default=0,
                        help="seed of all sensor noise and latencies")
    parser.add_argument("--duration", type=float, default=None,
                        help="simulate only the first S seconds (the whole scenario by default)")
    parser.add_argument("--camera", choices=CAMERA_MODES, default="detections",
                        help="camera data: Detection3DArray from the detection-noise model "
                        "(fast), rendered images (slow, ~0.13 s each), or both")
    parser.add_argument("--camera-preset", default=None, choices=("kitti_p2", "zed2i"),
                        help="the camera (default: the scenario's demo.camera for detections, "
                        "kitti_p2 when images are rendered)")
    parser.add_argument("--image-encoding", choices=IMAGE_ENCODINGS, default="raw",
                        help="images as raw rgb8 sensor_msgs/Image or as CompressedImage")
    parser.add_argument("--lidar-sensor", default=None,
                        help="LiDAR preset (default: the scenario's demo.lidar_sensor)")
    parser.add_argument("--timing", default=None,
                        help="a YAML file with a timing: section (default: the scenario's, else "
                        "the packaged async preset)")
    parser.add_argument("--start-time", type=float, default=0.0,
                        help="bag time [s] of the scenario's t = 0 (e.g. 1.7e9 for epoch stamps)")
    parser.add_argument("--overwrite", action="store_true", help="replace existing outputs")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def bag_format(out: str | Path, ros1: bool = False, storage: str = "mcap") -> tuple[Path, str]:
    """The output path and :class:`~fusionmot.io.BagWriter` format for ``--out`` / ``--ros1``.

    Raises
    ------
    ValueError
        For ``--ros1`` with a suffix other than ``.bag``, a ``.db3`` path, or an unknown
        storage.
    """
    out = Path(out)
    suffix = out.suffix.lower()
    if storage not in ("mcap", "sqlite3"):
        raise ValueError(f"storage must be 'mcap' or 'sqlite3', got {storage!r}")
    if ros1:
        if suffix not in ("", ".bag"):
            raise ValueError(f"--ros1 writes a .bag file, but --out {str(out)!r} ends in "
                             f"{out.suffix!r}")
        return (out if suffix == ".bag" else out.with_name(out.name + ".bag")), "ros1"
    if suffix == ".bag":
        return out, "ros1"
    if suffix == ".mcap":
        return out, "mcap"
    if suffix == ".db3":
        raise ValueError(f"--out {str(out)!r}: a ROS 2 bag is a folder; give the folder's name "
                         "(without .db3) and --storage sqlite3")
    return out, f"ros2-{storage}"


def sidecar_paths(path: str | Path) -> tuple[Path, Path]:
    """``(truth.jsonl, track.yaml)`` beside a recording: ``drive.mcap`` / ``drive.bag`` /
    the folder ``drive`` -> ``drive.truth.jsonl``, ``drive.track.yaml``."""
    path = Path(path)
    stem = path.stem if path.suffix.lower() in (".bag", ".mcap") else path.name
    return path.with_name(f"{stem}.truth.jsonl"), path.with_name(f"{stem}.track.yaml")


def _bag_time(t: float) -> float:
    """``t`` [s] as it reads back from a ROS time (whole nanoseconds, ``sec + 1e-9 nsec``)."""
    sec, nsec = divmod(int(round(t * 1e9)), 1_000_000_000)
    return float(sec) + 1e-9 * float(nsec)


def _scenario_sections(scenario: str | Path) -> tuple[Path, dict[str, Any]]:
    from ..sim.scenario import scenario_path

    path = scenario_path(scenario)
    data = load_yaml(path)
    if not isinstance(data, dict):
        raise ValueError(f"scenario file {str(path)!r} must hold a mapping")
    return path, data


def _write_text(path: Path, text: str, overwrite: bool) -> None:
    if path.exists() and not overwrite:
        raise ValueError(f"output {str(path)!r} exists already (pass --overwrite)")
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(path)


def _track_config(data: dict[str, Any], fmt: str, camera_topic: str | None,
                  detections: bool, description: str) -> str:
    import yaml

    recording: dict[str, Any] = {
        "lidar": TOPICS["lidar"],
        "camera": None if detections else camera_topic,
        "camera_info": TOPICS["camera_info"],
        "detections": TOPICS["detections"] if detections else None,
        "odom": TOPICS["odom"],
        "base_frame": FRAMES["base"],
    }
    if fmt == "ros1" and detections:
        recording["class_map"] = {str(i): c for c, i in ROS1_CLASS_IDS.items()}
    doc = {"recording": recording, "lidar": data.get("lidar") or {},
           "tracker": data.get("tracker") or {}}
    head = (f"# fusionmot track config for {description}, written by fusionmot sim-bag.\n"
            "# recording: the bag's topics; lidar: and tracker: are the scenario's sections.\n")
    if camera_topic is not None and detections:
        head += (f"# To run the CNN on the images instead: camera: {camera_topic}, "
                 "detections: null.\n")
    return head + yaml.safe_dump(doc, sort_keys=False, default_flow_style=None)


def simulate_bag(
    out: str | Path,
    *,
    ros1: bool = False,
    storage: str = "mcap",
    scenario: str | Path = "urban",
    seed: int = 0,
    duration: float | None = None,
    camera: str = "detections",
    camera_preset: str | None = None,
    image_encoding: str = "raw",
    lidar_sensor: str | None = None,
    timing: str | Path | None = None,
    start_time: float = 0.0,
    overwrite: bool = False,
    progress: bool = False,
) -> SimBagResult:
    """Simulate a drive and write it as a recording with its sidecars (module docstring).

    Parameters as the command's options; returns what was written.
    """
    from ..eval.stream import AgentState, TruthStamp, visible_agents, write_truth_jsonl
    from ..io import BagWriter
    from ..sim.camera import CameraNoiseConfig
    from ..sim.camera import camera_preset as preset_calib
    from ..sim.scenario import Scenario
    from ..sim.timing import SensorStream, load_timing
    from .demo import DemoConfig

    t_start = time.perf_counter()
    if camera not in CAMERA_MODES:
        raise ValueError(f"camera must be one of {CAMERA_MODES}, got {camera!r}")
    if image_encoding not in IMAGE_ENCODINGS:
        raise ValueError(f"image_encoding must be one of {IMAGE_ENCODINGS}, got "
                         f"{image_encoding!r}")
    if not (isinstance(start_time, (int, float)) and math.isfinite(start_time)
            and start_time >= 0):
        raise ValueError(f"start_time must be a finite time >= 0 [s], got {start_time!r}")
    path, fmt = bag_format(out, ros1, storage)
    truth_path, config_path = sidecar_paths(path)
    for p in (truth_path, config_path):
        if p.exists() and not overwrite:
            raise ValueError(f"output {str(p)!r} exists already (pass --overwrite)")
    scen_file, data = _scenario_sections(scenario)
    scen = Scenario.from_mapping(data, seed=seed)
    demo = from_dict(DemoConfig, data.get("demo") or {}, "demo")
    noise = from_dict(CameraNoiseConfig, data.get("camera_noise") or {}, "camera_noise")
    if timing is None:
        timing_cfg = load_timing(data)
    else:
        given = load_yaml(timing)
        if not isinstance(given, dict) or not isinstance(given.get("timing"), dict):
            raise ValueError(f"--timing file {str(timing)!r} has no timing: section")
        timing_cfg = load_timing(given)
    images = camera in ("images", "both")
    detections = camera in ("detections", "both")
    preset = camera_preset or ("kitti_p2" if images else demo.camera)
    calib = preset_calib(preset)
    lidar_name = lidar_sensor or demo.lidar_sensor
    stream = SensorStream(scen, timing_cfg, seed=seed, lidar=lidar_name, camera=calib,
                          camera_noise=noise, detections=detections, images=images,
                          visibility=True, duration=duration)
    mounts = np.array([u.mount for u in stream.lidar.config.units], dtype=float)
    T_base_lidar = np.eye(4)
    T_base_lidar[:3, 3] = mounts.mean(axis=0)
    t0 = float(start_time)
    class_ids = ROS1_CLASS_IDS if fmt == "ros1" else None
    image_topic = TOPICS["image"] if image_encoding == "raw" else TOPICS["compressed"]

    result = SimBagResult(path, fmt, truth_path, config_path, duration=stream.duration)
    truth: list[TruthStamp] = []
    extra: dict[float, dict[str, dict[str, Any]]] = {}
    seconds: Counter[str] = Counter()
    iterator: Any = stream.messages()
    if progress:
        from tqdm import tqdm

        iterator = tqdm(iterator, total=len(stream), unit="msg",
                        desc=f"sim-bag {scen.config.name} -> {path.name}")
    with BagWriter(path, fmt, overwrite=overwrite) as bag:
        bag.write_tf_static([(FRAMES["base"], FRAMES["lidar"], T_base_lidar),
                             (FRAMES["base"], FRAMES["camera"], calib.T_ego_cam)], t0)
        result.counts[TOPICS["tf_static"]] += 1
        for msg in iterator:
            got = time.perf_counter()
            stamp, log_time = t0 + msg.stamp, t0 + msg.arrival
            ev = msg.event
            if msg.sensor == "odometry":
                bag.write_odometry(TOPICS["odom"], stamp, ev.ego.v, ev.ego.omega,
                                   vy=ev.ego.vy, pose=ev.pose, frame_id=FRAMES["odom"],
                                   child_frame_id=FRAMES["base"], log_time=log_time)
                result.counts[TOPICS["odom"]] += 1
            elif msg.sensor == "lidar":
                pts = msg.scan.points.astype(np.float64)
                pts[:, :3] -= T_base_lidar[:3, 3]
                bag.write_pointcloud(TOPICS["lidar"], stamp, pts.astype(np.float32),
                                     FRAMES["lidar"], log_time=log_time)
                result.counts[TOPICS["lidar"]] += 1
                frame = ev.frame
                visible = visible_agents(frame.truth, msg.lidar_points, msg.camera_visible,
                                         demo.max_range, demo.min_lidar_points,
                                         demo.min_camera_visible)
                t_bag = _bag_time(stamp)  # as a reader decodes header.stamp
                truth.append(TruthStamp(t_bag, tuple(AgentState.of(a) for a in frame.truth),
                                        visible))
                extra[t_bag] = {a.name: {"map_x": a.map_x, "map_y": a.map_y,
                                         "map_psi": a.map_psi,
                                         "lidar_points": msg.lidar_points.get(a.name, 0),
                                         "camera_visible": round(
                                             msg.camera_visible.get(a.name, 0.0), 6)}
                                for a in frame.truth}
            else:
                bag.write_camera_info(TOPICS["camera_info"], stamp, calib, FRAMES["camera"],
                                      log_time=log_time)
                result.counts[TOPICS["camera_info"]] += 1
                if msg.detections is not None:
                    bag.write_detections(TOPICS["detections"], stamp, msg.detections,
                                         FRAMES["camera"], T_frame_base=calib.T_cam_ego,
                                         class_ids=class_ids, log_time=log_time)
                    result.counts[TOPICS["detections"]] += 1
                if msg.image is not None:
                    if image_encoding == "raw":
                        bag.write_image(image_topic, stamp, msg.image, FRAMES["camera"],
                                        log_time=log_time)
                    else:
                        bag.write_compressed_image(image_topic, stamp, msg.image,
                                                   FRAMES["camera"], fmt=image_encoding,
                                                   log_time=log_time)
                    result.counts[image_topic] += 1
            seconds["write"] += time.perf_counter() - got
    header = {
        "scenario": scen.config.name, "scenario_file": str(scen_file), "seed": int(seed),
        "duration": stream.duration, "start_time": t0, "recording": str(path),
        "format": fmt, "lidar_sensor": lidar_name, "camera_preset": preset,
        "camera": camera, "timing": to_dict(timing_cfg),
        "visibility": {"max_range": dict(demo.max_range),
                       "min_lidar_points": demo.min_lidar_points,
                       "min_camera_visible": demo.min_camera_visible},
        "match_gate": demo.match_gate,
    }
    write_truth_jsonl(truth_path, truth, header, extra)
    description = f"{path.name} ({scen.config.name}, seed {seed})"
    _write_text(config_path, _track_config(data, fmt, image_topic if images else None,
                                           detections, description), overwrite=True)
    seconds.update(stream.seconds)
    seconds["total"] = time.perf_counter() - t_start
    result.seconds = {k: float(v) for k, v in seconds.items()}
    return result


def run(args: argparse.Namespace) -> int:
    """Entry point of ``fusionmot sim-bag``."""
    res = simulate_bag(
        args.out, ros1=args.ros1, storage=args.storage, scenario=args.scenario, seed=args.seed,
        duration=args.duration, camera=args.camera, camera_preset=args.camera_preset,
        image_encoding=args.image_encoding, lidar_sensor=args.lidar_sensor, timing=args.timing,
        start_time=args.start_time, overwrite=args.overwrite, progress=not args.no_progress,
    )
    width = max(len(t) for t in res.counts)
    print(f"wrote {res.path} ({res.format}, {res.duration:g} s simulated):")
    for topic, n in sorted(res.counts.items()):
        print(f"  {topic:<{width}}  {n:>6}")
    print(f"truth: {res.truth}\ntrack config: {res.config}")
    print(f"stages [s]: {json.dumps({k: round(v, 1) for k, v in res.seconds.items()})}")
    print(f"next: fusionmot track --bag {res.path} --config {res.config} --out runs/track "
          f"--truth {res.truth}")
    return 0


__all__ += ["CAMERA_MODES", "IMAGE_ENCODINGS"]
