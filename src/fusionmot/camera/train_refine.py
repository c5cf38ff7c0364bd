"""``fusionmot train-refiner``: train the depth refiner (:mod:`fusionmot.camera.refine`).

Data
----
Frames are rendered by :func:`~fusionmot.camera.data.render_sample` at KITTI ``P2`` geometry
(frame ``i`` of seed ``s`` from ``(s, i)``: with the default ``sim_seed`` 1, the detector's own
training scenes, here at full resolution). Each road user with occlusion level <=
``max_occlusion``, truncation <= ``max_truncation`` and camera depth in ``depth_range``
gives ``hypotheses`` crops (:func:`~fusionmot.camera.refine.extract_crops`), each at a depth
``z_p = z exp(-e)`` with ``e ~ N(0, narrow_std)`` (probability ``1 - wide_fraction``) or
``U(-wide_range, wide_range)``, and the projected centre jittered by ``N(0, uv_jitter)`` px:
the first stage's errors, so no first-stage detections are needed. The target is
``e = log(z / z_p)``. The hypotheses of frame ``i`` are drawn from ``(s, i, 1)``, so the samples
do not depend on ``workers``. Validation uses ``val_frames`` frames of ``val_seed``, a seed no
other training uses.

Samples are cached in ``OUT/samples_{train,val}.npz`` with the options that made them, and
reused when a later run (or ``--resume``) asks for the same.

Training
--------
The Laplacian negative log-likelihood ``|e - mu| / b + log b`` with AdamW and a one-cycle
schedule; each batch is mirrored (probability 1/2, the depth does not change) and gets a
random gain in ``[0.8, 1.2]`` and offset in ``[-15, 15]`` grey levels. ``OUT/last.pt`` is
written every epoch (with the optimiser and schedule, for ``--resume``), ``OUT/best.pt`` at
the lowest validation loss, and ``OUT/report.json`` at the end.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import shlex
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from .._validate import positive_float, positive_int, prob_float
from ..config import from_dict, load_yaml
from .data import CLASSES, SceneGenConfig, kitti_p2_calib, render_sample
from .refine import (
    LOG_SCALE_RANGE,
    RefineConfig,
    RefineNet,
    crops_to_tensor,
    extract_crops,
    image_pyramid,
    save_refiner,
)
from .targets import project_centre

__all__ = ["RefineTrainConfig", "make_samples", "train_refiner", "add_arguments", "run"]

logger = logging.getLogger(__name__)

_SAMPLE_KEYS = ("crops", "heights", "cls", "log_zp", "target", "z")


@dataclass(frozen=True)
class RefineTrainConfig:
    """Everything that defines a refiner training run (loadable from YAML with ``--config``).

    Attributes
    ----------
    sim_frames, sim_seed : int
        Rendered training frames and their seed.
    val_frames, val_seed : int
        Rendered validation frames and their seed.
    hypotheses : int
        Crops per object and frame.
    narrow_std, wide_fraction, wide_range : float
        The depth-error mixture ``e`` (see the module docstring) [log depth].
    uv_jitter : float
        Standard deviation of the centre jitter [px of the full-resolution image].
    max_occlusion : int
        Largest KITTI occlusion level trained on.
    max_truncation : float
    depth_range : (float, float)
        Camera depths trained on [m].
    epochs, batch_size : int
    lr, weight_decay : float
        Peak learning rate of the one-cycle schedule (10 % warm-up) and AdamW's decay.
    seed : int
        Seeds the weights' initialisation, the batch order and the augmentation.
    threads : int
        ``torch.set_num_threads``.
    workers : int
        Processes that render the frames.
    model : RefineConfig
    scene : SceneGenConfig
        The random scenes rendered for the crops, e.g. ``{hilly: 0.7}`` for more frames with
        grade changes (the first stage and the evaluation use the default, 0.3). Part of the
        samples' cache key, so caches made before the field existed are rendered again.
    true_ground_rows : bool
        Give the crops' row heights above each scene's true ground (as
        ``MonoDetector.detect(..., ground=)`` does at run time) instead of above a flat one.
        For a refiner that will be given the ground: the shipped ``refine_ground_sim.pt`` was
        trained with it, the default ``refine_sim.pt`` without.
    """

    sim_frames: int = 4800
    sim_seed: int = 1
    val_frames: int = 200
    val_seed: int = 7
    hypotheses: int = 3
    narrow_std: float = 0.04
    wide_fraction: float = 0.3
    wide_range: float = 0.3
    uv_jitter: float = 0.7
    max_occlusion: int = 2
    max_truncation: float = 0.5
    depth_range: tuple[float, float] = (3.0, 70.0)
    epochs: int = 10
    batch_size: int = 128
    lr: float = 2e-3
    weight_decay: float = 1e-4
    seed: int = 0
    threads: int = 1
    workers: int = 1
    model: RefineConfig = RefineConfig()
    scene: SceneGenConfig = SceneGenConfig()
    true_ground_rows: bool = False

    def __post_init__(self) -> None:
        for name in ("sim_frames", "val_frames", "hypotheses", "epochs", "batch_size",
                     "threads", "workers"):  # fmt: skip
            positive_int(f"RefineTrainConfig.{name}", getattr(self, name))
        if not isinstance(self.true_ground_rows, bool):
            raise ValueError(
                f"RefineTrainConfig.true_ground_rows must be true or false, "
                f"got {self.true_ground_rows!r}"
            )
        positive_float("RefineTrainConfig.narrow_std", self.narrow_std)
        prob_float("RefineTrainConfig.wide_fraction", self.wide_fraction)
        positive_float("RefineTrainConfig.wide_range", self.wide_range)
        positive_float("RefineTrainConfig.uv_jitter", self.uv_jitter)
        positive_float("RefineTrainConfig.lr", self.lr)
        prob_float("RefineTrainConfig.max_truncation", self.max_truncation)
        lo, hi = (float(v) for v in self.depth_range)
        if not (0.0 < lo < hi and math.isfinite(hi)):
            raise ValueError(
                f"RefineTrainConfig.depth_range must be (near, far) with 0 < near < far [m], "
                f"got {self.depth_range}"
            )
        if self.model.num_classes != len(CLASSES):
            raise ValueError(
                f"RefineTrainConfig.model.num_classes must be {len(CLASSES)} ({CLASSES})"
            )

    def sample_key(self, split: str) -> str:
        """What the ``split`` samples depend on (a cache made with other options is redone)."""
        fields = ("hypotheses", "narrow_std", "wide_fraction", "wide_range", "uv_jitter",
                  "max_occlusion", "max_truncation", "depth_range",
                  "true_ground_rows")  # fmt: skip
        key: dict[str, Any] = {f: getattr(self, f) for f in fields}
        key["crop_shape"], key["window"] = self.model.crop_shape, self.model.window
        train = split == "train"
        key["frames"] = self.sim_frames if train else self.val_frames
        key["seed"] = self.sim_seed if train else self.val_seed
        key["scene"] = asdict(self.scene)
        return json.dumps(key, sort_keys=True, default=list)


def _frame_samples(cfg: RefineTrainConfig, seed: int, i: int) -> dict[str, list[Any]]:
    calib = kitti_p2_calib()
    image, labels, world = render_sample(calib, np.random.default_rng([seed, i]), cfg.scene)
    ground = world.ground.height if cfg.true_ground_rows else None
    rng = np.random.default_rng([seed, i, 1])
    pyr = image_pyramid(image, 4)
    out: dict[str, list[Any]] = {k: [] for k in _SAMPLE_KEYS}
    lo, hi = cfg.depth_range
    for lab in labels:
        z = float(lab.centre[2])
        if (
            lab.cls not in CLASSES or lab.occluded > cfg.max_occlusion
            or lab.truncated > cfg.max_truncation or not lo <= z <= hi
        ):  # fmt: skip
            continue
        u, v = project_centre(calib.P, lab.centre)
        for _ in range(cfg.hypotheses):
            if rng.random() < cfg.wide_fraction:
                e = rng.uniform(-cfg.wide_range, cfg.wide_range)
            else:
                e = rng.normal(0.0, cfg.narrow_std)
            uv = np.array([[u, v]]) + rng.normal(0.0, cfg.uv_jitter, (1, 2))
            zp = z * math.exp(-e)
            crops, heights = extract_crops(image, calib, uv, np.array([zp]),
                                           shape=cfg.model.crop_shape,
                                           window=cfg.model.window, pyramid=pyr,
                                           ground=ground)  # fmt: skip
            for key, val in zip(
                _SAMPLE_KEYS,
                (crops[0], heights[0], CLASSES.index(lab.cls), math.log(zp), e, z),
                strict=True,
            ):
                out[key].append(val)
    return out


def _chunk(args: tuple[RefineTrainConfig, int, int, int]) -> dict[str, list[Any]]:
    cfg, seed, start, stop = args
    out: dict[str, list[Any]] = {k: [] for k in _SAMPLE_KEYS}
    for i in range(start, stop):
        for key, val in _frame_samples(cfg, seed, i).items():
            out[key].extend(val)
    return out


def make_samples(
    cfg: RefineTrainConfig, split: str = "train", progress: bool = False
) -> dict[str, np.ndarray]:
    """Render the ``split`` (``"train"`` or ``"val"``) frames and cut their crops.

    Returns
    -------
    dict of ndarray
        ``crops`` (N, h, w, 3) uint8, ``heights`` (N, h) float32 [m], ``cls`` (N,) int64,
        ``log_zp`` (N,) float32 (the hypothesis), ``target`` (N,) float32
        (``log(z / z_p)``), ``z`` (N,) float32 (the true depth [m]).
    """
    if split not in ("train", "val"):
        raise ValueError(f"split must be 'train' or 'val', got {split!r}")
    n, seed = (cfg.sim_frames, cfg.sim_seed) if split == "train" else (cfg.val_frames, cfg.val_seed)
    step = max(1, min(50, math.ceil(n / cfg.workers)))
    jobs = [(cfg, seed, a, min(a + step, n)) for a in range(0, n, step)]
    parts: list[dict[str, list[Any]]] = []
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=n, desc=f"render {split}", unit="frame")
    if cfg.workers > 1:
        with ProcessPoolExecutor(cfg.workers) as pool:
            for job, part in zip(jobs, pool.map(_chunk, jobs), strict=True):
                parts.append(part)
                if bar is not None:
                    bar.update(job[3] - job[2])
    else:
        for job in jobs:
            parts.append(_chunk(job))
            if bar is not None:
                bar.update(job[3] - job[2])
    if bar is not None:
        bar.close()
    dtypes = {"crops": np.uint8, "heights": np.float32, "cls": np.int64, "log_zp": np.float32,
              "target": np.float32, "z": np.float32}  # fmt: skip
    out = {}
    for key in _SAMPLE_KEYS:
        vals = [v for p in parts for v in p[key]]
        h, w = cfg.model.crop_shape
        shape = {"crops": (0, h, w, 3), "heights": (0, h)}.get(key, (0,))
        out[key] = np.asarray(vals, dtype=dtypes[key]) if vals else np.zeros(shape, dtypes[key])
    return out


def _cached_samples(
    cfg: RefineTrainConfig, out: Path, split: str, progress: bool
) -> dict[str, np.ndarray]:
    path = out / f"samples_{split}.npz"
    key = cfg.sample_key(split)
    if path.is_file():
        with np.load(path) as f:
            if str(f["key"]) == key:
                logger.info("reusing %s", path)
                return {k: f[k] for k in _SAMPLE_KEYS}
    samples = make_samples(cfg, split, progress)
    np.savez(path, key=np.array(key), **samples)
    return samples


def _augment(crops: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    n = len(crops)
    flip = rng.random(n) < 0.5
    crops = np.where(flip[:, None, None, None], crops[:, :, ::-1], crops)
    gain = rng.uniform(0.8, 1.2, (n, 1, 1, 1))
    offset = rng.uniform(-15.0, 15.0, (n, 1, 1, 1))
    return np.clip(crops * gain + offset, 0, 255).astype(np.uint8)


def _forward(net: RefineNet, s: dict[str, np.ndarray], idx: np.ndarray, crops: np.ndarray
             ) -> tuple[torch.Tensor, torch.Tensor]:  # fmt: skip
    x = crops_to_tensor(crops, s["heights"][idx])
    y = net(x, torch.from_numpy(s["cls"][idx]), torch.from_numpy(s["log_zp"][idx]))
    return y[:, 0], y[:, 1].clamp(*LOG_SCALE_RANGE)


def laplace_nll(target: torch.Tensor, mu: torch.Tensor, log_b: torch.Tensor) -> torch.Tensor:
    """Mean Laplacian negative log-likelihood ``|t - mu| / b + log b`` (constant dropped)."""
    return ((target - mu).abs() * torch.exp(-log_b) + log_b).mean()


def validate(net: RefineNet, s: dict[str, np.ndarray], batch: int = 512) -> dict[str, float]:
    """Validation report: the loss, and the log-depth errors before and after refinement."""
    net.eval()
    mus, lbs = [], []
    with torch.inference_mode():
        for a in range(0, len(s["cls"]), batch):
            idx = np.arange(a, min(a + batch, len(s["cls"])))
            mu, lb = _forward(net, s, idx, s["crops"][idx])
            mus.append(mu)
            lbs.append(lb)
    mu, lb = torch.cat(mus), torch.cat(lbs)
    t = torch.from_numpy(s["target"])
    err_after = (t - mu).abs().numpy()
    err_before = t.abs().numpy()
    return {
        "samples": len(t),
        "loss": float(laplace_nll(t, mu, lb)),
        "median_abs_log_error_before": float(np.median(err_before)),
        "median_abs_log_error_after": float(np.median(err_after)),
        "share_over_5pct_before": float(np.mean(err_before > 0.05)),
        "share_over_5pct_after": float(np.mean(err_after > 0.05)),
    }


def train_refiner(
    cfg: RefineTrainConfig,
    out: str | Path,
    resume: bool = False,
    progress: bool = True,
    command: str = "",
    max_steps: int | None = None,
) -> dict[str, Any]:
    """Train a :class:`~fusionmot.camera.refine.RefineNet`; returns the last validation report."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(cfg.threads)
    torch.manual_seed(cfg.seed)
    train_s = _cached_samples(cfg, out, "train", progress)
    val_s = _cached_samples(cfg, out, "val", progress)
    n = len(train_s["cls"])
    if n < cfg.batch_size:
        raise ValueError(f"only {n} training samples for batches of {cfg.batch_size}")
    net = RefineNet(cfg.model)
    opt = torch.optim.AdamW(net.parameters(), cfg.lr, weight_decay=cfg.weight_decay)
    per_epoch = n // cfg.batch_size
    sched = torch.optim.lr_scheduler.OneCycleLR(
        opt, cfg.lr, total_steps=cfg.epochs * per_epoch, pct_start=0.1
    )
    start, best = 0, math.inf
    config_json = json.dumps(asdict(cfg), default=list)
    if resume and (out / "last.pt").is_file():
        ck = torch.load(out / "last.pt", map_location="cpu", weights_only=True)
        before = json.loads(ck["weights"]["train_config"])
        # fields added since that checkpoint was written had their default then
        defaults = json.loads(json.dumps(asdict(RefineTrainConfig()), default=list))
        for name, value in defaults.items():
            before.setdefault(name, value)
        changed = sorted(  # workers do not change the samples, threads only the rounding
            k for k, v in json.loads(config_json).items()
            if before.get(k) != v and k not in ("threads", "workers")
        )  # fmt: skip
        if changed:
            raise ValueError(
                f"--resume: {out / 'last.pt'} was trained with other values of {changed}; "
                "resume with the same options, or train into a new --out"
            )
        net.load_state_dict(ck["weights"]["state_dict"])
        opt.load_state_dict(ck["optimizer"])
        sched.load_state_dict(ck["scheduler"])
        start, best = int(ck["epoch"]) + 1, float(ck["best"])
    meta = {"train_command": command, "train_config": config_json}
    report: dict[str, Any] = {}
    steps = 0
    for epoch in range(start, cfg.epochs):
        rng = np.random.default_rng([cfg.seed, epoch])
        perm = rng.permutation(n)
        net.train()
        t0, total = time.perf_counter(), 0.0
        batches = range(per_epoch)
        if progress:
            from tqdm import tqdm

            batches = tqdm(batches, desc=f"epoch {epoch + 1}/{cfg.epochs}", unit="batch")
        for b in batches:
            idx = np.sort(perm[b * cfg.batch_size : (b + 1) * cfg.batch_size])
            mu, lb = _forward(net, train_s, idx, _augment(train_s["crops"][idx], rng))
            loss = laplace_nll(torch.from_numpy(train_s["target"][idx]), mu, lb)
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            total += loss.item()
            steps += 1
            if progress:
                batches.set_postfix(loss=f"{total / (b + 1):.3f}")  # type: ignore[attr-defined]
            if max_steps is not None and steps >= max_steps:
                break
        report = validate(net, val_s)
        report.update(epoch=epoch, train_loss=total / max(1, b + 1),
                      seconds=time.perf_counter() - t0)  # fmt: skip
        logger.info("refiner epoch %d: %s", epoch, report)
        weights = {**meta, "validation": json.dumps(report)}
        path = save_refiner(out / "weights.tmp", net, CLASSES, weights)
        payload = torch.load(path, weights_only=True)
        state = {"weights": payload, "optimizer": opt.state_dict(),
                 "scheduler": sched.state_dict(), "epoch": epoch,
                 "best": min(best, report["loss"])}  # fmt: skip
        torch.save(state, out / "last.pt")
        if report["loss"] < best:
            best = report["loss"]
            path.replace(out / "best.pt")
        else:
            path.unlink()
        if max_steps is not None and steps >= max_steps:
            break
    (out / "report.json").write_text(json.dumps(report, indent=2))
    return report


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
    command = getattr(args, "command_line", None) or "fusionmot train-refiner " + " ".join(
        shlex.quote(a) for a in sys.argv[1:]
    )
    report = train_refiner(cfg, args.out, resume=args.resume, progress=not args.no_progress,
                           command=command, max_steps=args.max_steps)  # fmt: skip
    print(json.dumps(report, indent=2))
    print(f"weights: {Path(args.out) / 'best.pt'}")
    return 0
