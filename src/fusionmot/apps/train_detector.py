"""``fusionmot train-detector``: train the monocular detector (:mod:`fusionmot.camera.train`).

Renders (or reuses) the ``--sim-frames`` training frames with
:func:`fusionmot.sim.scenes.training_renders`, then trains on them and on any ``--kitti``
folder.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path
from typing import Any

from ..camera.detector import _PRECISIONS
from ..camera.train import TrainConfig, train
from ..config import from_dict, load_yaml
from ..sim.scenes import training_renders

__all__ = ["add_arguments", "config_from_args", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``fusionmot train-detector``."""
    d = TrainConfig()
    parser.add_argument("--out", required=True, help="output folder (checkpoints, report)")
    parser.add_argument("--config", help="YAML file with TrainConfig fields")
    parser.add_argument("--sim-frames", type=int, help=f"rendered frames (default {d.sim_frames})")
    parser.add_argument("--sim-seed", type=int, help=f"seed of the renders (default {d.sim_seed})")
    parser.add_argument("--cache", help=f"render cache folder (default {d.cache})")
    parser.add_argument(
        "--kitti", action="append", help="KITTI object-layout folder (image_2/, label_2/, calib/)"
    )
    parser.add_argument("--epochs", type=int, help=f"default {d.epochs}")
    parser.add_argument("--batch-size", type=int, help=f"default {d.batch_size}")
    parser.add_argument("--lr", type=float, help=f"default {d.lr}")
    parser.add_argument(
        "--crop-width", type=int, help=f"training crop width [px] (default {d.crop_width})"
    )
    parser.add_argument("--threads", type=int, help=f"torch threads (default {d.threads})")
    parser.add_argument("--precision", choices=tuple(_PRECISIONS),
                        help=f"backbone number type in training (default {d.precision})")
    parser.add_argument("--seed", type=int, help=f"default {d.seed}")
    parser.add_argument("--resume", action="store_true", help="continue from OUT/last.pt")
    parser.add_argument("--init", help="start from these weights (fine-tuning)")
    parser.add_argument("--max-steps", type=int, help="stop after this many steps (smoke runs)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def config_from_args(args: argparse.Namespace) -> TrainConfig:
    """Merge ``--config`` YAML and the command-line overrides into a :class:`TrainConfig`."""
    data: dict[str, Any] = load_yaml(args.config) if args.config else {}
    for key in ("sim_frames", "sim_seed", "cache", "epochs", "batch_size", "lr", "threads",
                "seed", "crop_width", "precision"):  # fmt: skip
        value = getattr(args, key)
        if value is not None:
            data[key] = value
    if args.kitti:
        data["kitti"] = tuple(args.kitti)
    return from_dict(TrainConfig, data)


def run(args: argparse.Namespace) -> int:
    """Entry point of ``fusionmot train-detector``."""
    cfg = config_from_args(args)
    command = getattr(args, "command_line", None) or "fusionmot train-detector " + " ".join(
        shlex.quote(a) for a in sys.argv[1:]
    )
    progress = not args.no_progress
    sim_root = (
        training_renders(cfg.cache, cfg.sim_frames, cfg.sim_seed, cfg.cache_scale, progress)
        if cfg.sim_frames
        else None
    )
    report = train(
        cfg, args.out, sim_root, resume=args.resume, progress=progress, command=command,
        max_steps=args.max_steps, init=args.init,
    )  # fmt: skip
    print(json.dumps(report, indent=2))
    print(f"weights: {Path(args.out) / 'best.pt'}")
    return 0
