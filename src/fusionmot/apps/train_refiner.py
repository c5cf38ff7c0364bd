"""``fusionmot train-refiner``: train the detector's depth refiner
(:mod:`fusionmot.camera.train_refine`) on rendered frames
(:class:`fusionmot.sim.scenes.RenderedFrames`, with the config's ``scene`` fields)."""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path
from typing import Any

from ..camera.train_refine import RefineTrainConfig, train_refiner
from ..config import from_dict, load_yaml
from ..sim.scenes import RenderedFrames

__all__ = ["add_arguments", "config_from_args", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``fusionmot train-refiner``."""
    d = RefineTrainConfig()
    parser.add_argument("--out", required=True, help="output folder (samples, checkpoints)")
    parser.add_argument("--config", help="YAML file with RefineTrainConfig fields")
    parser.add_argument("--sim-frames", type=int, help=f"training frames ({d.sim_frames})")
    parser.add_argument("--val-frames", type=int, help=f"validation frames ({d.val_frames})")
    parser.add_argument("--epochs", type=int, help=f"default {d.epochs}")
    parser.add_argument("--lr", type=float, help=f"default {d.lr}")
    parser.add_argument("--threads", type=int, help=f"torch threads (default {d.threads})")
    parser.add_argument("--workers", type=int, help=f"render processes (default {d.workers})")
    parser.add_argument("--seed", type=int, help=f"default {d.seed}")
    parser.add_argument("--resume", action="store_true", help="continue from OUT/last.pt")
    parser.add_argument("--max-steps", type=int, help="stop after this many steps (smoke runs)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def config_from_args(args: argparse.Namespace) -> RefineTrainConfig:
    """Merge ``--config`` YAML and the command-line overrides into a config."""
    data: dict[str, Any] = load_yaml(args.config) if args.config else {}
    for key in ("sim_frames", "val_frames", "epochs", "lr", "threads", "workers", "seed"):
        value = getattr(args, key)
        if value is not None:
            data[key] = value
    return from_dict(RefineTrainConfig, data)


def run(args: argparse.Namespace) -> int:
    """Entry point of ``fusionmot train-refiner``."""
    cfg = config_from_args(args)
    frames = RenderedFrames.from_overrides(cfg.scene, "RefineTrainConfig.scene")
    command = getattr(args, "command_line", None) or "fusionmot train-refiner " + " ".join(
        shlex.quote(a) for a in sys.argv[1:]
    )
    report = train_refiner(cfg, args.out, frames, resume=args.resume,
                           progress=not args.no_progress, command=command,
                           max_steps=args.max_steps)  # fmt: skip
    print(json.dumps(report, indent=2))
    print(f"weights: {Path(args.out) / 'best.pt'}")
    return 0
