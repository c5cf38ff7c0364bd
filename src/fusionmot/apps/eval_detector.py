"""``fusionmot eval-detector``: score a camera detector on held-out rendered frames.

The frames (:func:`sim_frames`) are renders of random scenes
(:func:`fusionmot.sim.scenes.render_sample` at :func:`fusionmot.sim.scenes.training_calib`),
frame ``i`` seeded by ``(seed, i)``; the protocol is :func:`fusionmot.camera.evaluate.evaluate`.
``--real DIR`` also runs the detector on real images
(:func:`fusionmot.camera.evaluate.describe_real`).
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from ..camera.detector import _PRECISIONS, WEIGHTS_PATH, DetectorConfig, MonoDetector
from ..camera.evaluate import EvalConfig, describe_real, evaluate, format_report
from ..camera.refine import DepthRefiner
from ..geometry import CameraCalib
from ..sim.scenes import render_sample, training_calib

__all__ = ["sim_frames", "add_arguments", "run"]


def sim_frames(
    n: int,
    seed: int,
    calib: CameraCalib | None = None,
    known_ground: bool = False,
    lidar_ground: str | None = None,
) -> Iterable[tuple[Any, ...]]:
    """Held-out rendered frames ``(image, calib, labels)`` (frame ``i`` seeded by ``(seed, i)``).

    With ``known_ground``, each frame also carries its scene's true ground model
    (:meth:`fusionmot.sim.world.Ground.height`), as a map would give it: what the detector
    gains when the ground is known. With ``lidar_ground`` (a LiDAR preset of
    :mod:`fusionmot.sim.lidar`, e.g. ``"HDL-64E"``, KITTI's), it carries the ground that
    LiDAR measures instead: the scene is scanned (noise seeded by ``(seed, i, 2)``), ground
    removal (:meth:`fusionmot.lidar.LidarProcessor.ground_mask`, default config) splits
    ground from the rest, and :class:`fusionmot.lidar.surface.GroundSurface` interpolates the
    ground points (the rest as its ``obstacles``).
    """
    if known_ground and lidar_ground is not None:
        raise ValueError("sim_frames: known_ground and lidar_ground exclude each other")
    calib = training_calib() if calib is None else calib
    scanner = processor = None
    if lidar_ground is not None:
        from ..lidar import LidarProcessor
        from ..lidar.surface import GroundSurface
        from ..sim.lidar import LidarSimulator

        scanner, processor = LidarSimulator(lidar_ground), LidarProcessor()
    for i in range(n):
        image, labels, world = render_sample(calib, np.random.default_rng([seed, i]))
        frame = (image, calib, labels)
        if known_ground:
            yield (*frame, world.ground.height)
        elif scanner is not None and processor is not None:
            points = scanner.scan(world, rng=[seed, i, 2]).points
            yield (*frame, GroundSurface.from_scan(points, processor.ground_mask(points)))
        else:
            yield frame


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``fusionmot eval-detector``."""
    d = EvalConfig()
    parser.add_argument("--weights", help="checkpoint (default: the shipped weights)")
    parser.add_argument("--frames", type=int, default=d.frames, help="held-out rendered frames")
    parser.add_argument("--seed", type=int, default=d.seed, help="seed of the held-out frames")
    parser.add_argument("--match-dist", type=float, default=d.match_dist, help="BEV gate [m]")
    parser.add_argument(
        "--threshold", type=float, default=DetectorConfig().threshold, help="score threshold"
    )
    parser.add_argument("--flip-test", action="store_true",
                        help="average each image's output with its mirror image's (slower)")
    parser.add_argument("--refine-depth", action="store_true",
                        help="correct depths with the second stage (DetectorConfig.refine_depth)")
    parser.add_argument("--refiner", help="depth refiner weights (default: the shipped ones)")
    parser.add_argument("--known-ground", action="store_true",
                        help="give the refiner each frame's true ground, as a map or the LiDAR "
                             "would (needs --refine-depth); not a camera-only figure")
    parser.add_argument("--lidar-ground", nargs="?", const="HDL-64E", metavar="PRESET",
                        help="give the refiner the ground that a simulated LiDAR (default "
                             "HDL-64E, KITTI's) measures in each scene (needs --refine-depth)")
    parser.add_argument("--precision", choices=tuple(_PRECISIONS), default="float32",
                        help="number type of the network's backbone (DetectorConfig.precision)")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    parser.add_argument("--json", help="write the report as JSON here")
    parser.add_argument("--real", help="also run on real images under this folder and list them")


def run(args: argparse.Namespace) -> int:
    """Entry point of ``fusionmot eval-detector``."""
    import torch

    if args.threads < 1:
        raise ValueError(f"--threads must be >= 1, got {args.threads}")
    if args.known_ground and not args.refine_depth:
        raise ValueError("--known-ground needs --refine-depth: only the depth refiner uses it")
    if args.lidar_ground and not args.refine_depth:
        raise ValueError("--lidar-ground needs --refine-depth: only the depth refiner uses it")
    if args.lidar_ground and args.known_ground:
        raise ValueError("--lidar-ground and --known-ground exclude each other")
    torch.set_num_threads(args.threads)
    dcfg = DetectorConfig(
        threshold=args.threshold, flip_test=args.flip_test, precision=args.precision,
        refine_depth=args.refine_depth,
    )  # fmt: skip
    if args.weights or args.refiner:
        refiner = (
            DepthRefiner.from_file(args.refiner) if args.refiner else DepthRefiner.pretrained()
        )
        det = MonoDetector.from_checkpoint(args.weights or WEIGHTS_PATH, dcfg, refiner)
    else:
        det = MonoDetector.pretrained(dcfg)
    cfg = EvalConfig(frames=args.frames, seed=args.seed, match_dist=args.match_dist)
    frames = sim_frames(cfg.frames, cfg.seed, known_ground=args.known_ground,
                        lidar_ground=args.lidar_ground)  # fmt: skip
    try:
        from tqdm import tqdm

        frames = tqdm(frames, total=cfg.frames, desc="eval", unit="frame")
    except ImportError:  # pragma: no cover
        pass
    rep = evaluate(det, frames, cfg)
    rep["detector"] = {"weights": args.weights or "shipped", "threshold": dcfg.threshold,
                       "flip_test": dcfg.flip_test, "precision": dcfg.precision,
                       "refine_depth": dcfg.refine_depth,
                       "refiner": (args.refiner or "shipped") if dcfg.refine_depth else None,
                       "known_ground": bool(args.known_ground),
                       "lidar_ground": args.lidar_ground,
                       }  # fmt: skip
    print(format_report(rep))
    if args.real:
        real = describe_real(det, args.real)
        rep["real_images"] = real
        print(f"real images under {args.real}:")
        for r in real:
            cls = ", ".join(f"{m['cls']}({m['score']:.2f})" for m in r["detections"]) or "-"
            gt = (
                f"; {r['found_right_class_2m']}/{r['labelled']} labelled objects found"
                if "labelled" in r
                else "; no labels"
            )
            print(f"  {r['image']}: {r['n']} detections{gt}: {cls}")
    if args.json:
        Path(args.json).write_text(json.dumps(rep, indent=2))
    return 0
