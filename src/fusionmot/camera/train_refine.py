"""Training the depth refiner (:mod:`fusionmot.camera.refine`; ``fusionmot train-refiner``,
:mod:`fusionmot.apps.train_refiner`).

Data
----
Labelled frames come from a :class:`FrameSource`: frame ``i`` of seed ``s`` is
``frames(s, i)``; ``train-refiner`` renders them
(:class:`fusionmot.sim.scenes.RenderedFrames` at KITTI ``P2`` geometry; with the default
``sim_seed`` 1, the detector's own training scenes, here at full resolution). Each road user
with occlusion level <= ``max_occlusion``, truncation <= ``max_truncation`` and camera depth
in ``depth_range`` gives ``hypotheses`` crops (:func:`~fusionmot.camera.refine.extract_crops`),
each at a depth ``z_p = z exp(-e)`` with ``e ~ N(0, narrow_std)`` (probability
``1 - wide_fraction``) or ``U(-wide_range, wide_range)``, and the projected centre jittered by
``N(0, uv_jitter)`` px: the first stage's errors, so no first-stage detections are needed. The
target is ``e = log(z / z_p)``. The hypotheses of frame ``i`` are drawn from ``(s, i, 1)``, so
the samples do not depend on ``workers``. Validation uses ``val_frames`` frames of
``val_seed``, a seed no other training uses.

Samples are cached in ``OUT/samples_{train,val}.npz`` with the options (and the frame
source's description) that made them, and reused when a later run (or ``resume``) asks for
the same.

Training
--------
The Laplacian negative log-likelihood ``|e - mu| / b + log b`` with AdamW and a one-cycle
schedule; each batch is mirrored (probability 1/2, the depth does not change) and gets a
random gain in ``[0.8, 1.2]`` and offset in ``[-15, 15]`` grey levels. The loop is
:func:`fusionmot.camera.fit.fit`: ``OUT/last.pt`` every epoch (with the optimiser and
schedule, for ``resume``), ``OUT/best.pt`` at the lowest validation loss, and
``OUT/report.json``.
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Iterator, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import torch

from .._validate import positive_float, positive_int, prob_float
from ..classes import CLASS_NAMES
from ..datasets.kitti import ObjectLabel
from ..geometry import CameraCalib
from .fit import EpochStats, fit
from .refine import (
    LOG_SCALE_RANGE,
    GroundModel,
    RefineConfig,
    RefineNet,
    crops_to_tensor,
    extract_crops,
    image_pyramid,
    refiner_payload,
)
from .targets import project_centre

__all__ = [
    "FrameSource",
    "RefineTrainConfig",
    "frame_samples",
    "make_samples",
    "laplace_nll",
    "validate",
    "train_refiner",
    "RESUMABLE_FIELDS",
]

#: :class:`RefineTrainConfig` fields that ``resume`` lets change: thread and worker counts
#: (the samples do not depend on them). The one-cycle schedule fixes its length when it is
#: made, so ``epochs`` cannot change.
RESUMABLE_FIELDS = ("threads", "workers")


class FrameSource(Protocol):
    """Labelled frames by seed and index, e.g. :class:`fusionmot.sim.scenes.RenderedFrames`.

    Picklable when ``RefineTrainConfig.workers > 1`` (the frames are made in worker
    processes).
    """

    def __call__(
        self, seed: int, index: int
    ) -> tuple[np.ndarray, CameraCalib, Sequence[ObjectLabel], GroundModel | None]:
        """``(image (H, W, 3) uint8, calib, camera-frame labels, ground)`` of frame ``index``
        of ``seed``; ``ground`` is the scene's ground model (``None`` if unknown)."""
        ...

    def describe(self) -> Mapping[str, Any]:
        """What the frames depend on besides the seeds (JSON-able; part of the sample cache
        key)."""
        ...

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
    scene : mapping
        Fields of :class:`fusionmot.sim.scenes.SceneGenConfig` that the rendered scenes
        change from its defaults, e.g. ``{hilly: 0.7}`` for more frames with grade changes
        (the first stage and the evaluation use the default, 0.3). Read by whoever makes
        the :class:`FrameSource` (``train-refiner``: :class:`~fusionmot.sim.scenes.
        RenderedFrames`), which checks them; the source's description is part of the
        samples' cache key.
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
    scene: dict[str, Any] = field(default_factory=dict)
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
        if self.model.num_classes != len(CLASS_NAMES):
            raise ValueError(
                f"RefineTrainConfig.model.num_classes must be {len(CLASS_NAMES)} ({CLASS_NAMES})"
            )
        if not isinstance(self.scene, Mapping):
            raise ValueError(
                f"RefineTrainConfig.scene must be a mapping of SceneGenConfig fields, "
                f"got {self.scene!r}"
            )

    def sample_key(self, split: str, frames: Mapping[str, Any]) -> str:
        """What the ``split`` samples depend on, ``frames`` being the frame source's
        description (a cache made with other options is redone)."""
        fields = ("hypotheses", "narrow_std", "wide_fraction", "wide_range", "uv_jitter",
                  "max_occlusion", "max_truncation", "depth_range",
                  "true_ground_rows")  # fmt: skip
        key: dict[str, Any] = {f: getattr(self, f) for f in fields}
        key["crop_shape"], key["window"] = self.model.crop_shape, self.model.window
        train = split == "train"
        key["frames"] = self.sim_frames if train else self.val_frames
        key["seed"] = self.sim_seed if train else self.val_seed
        key["scene"] = dict(frames)
        return json.dumps(key, sort_keys=True, default=list)


def frame_samples(
    cfg: RefineTrainConfig,
    image: np.ndarray,
    calib: CameraCalib,
    labels: Sequence[ObjectLabel],
    rng: np.random.Generator,
    ground: GroundModel | None = None,
) -> dict[str, list[Any]]:
    """The crops of one labelled frame (see the module docstring), as lists per sample key.

    ``ground`` gives the row heights when ``cfg.true_ground_rows`` (otherwise a flat ground).
    """
    ground = ground if cfg.true_ground_rows else None
    pyr = image_pyramid(image, 4)
    out: dict[str, list[Any]] = {k: [] for k in _SAMPLE_KEYS}
    lo, hi = cfg.depth_range
    for lab in labels:
        z = float(lab.centre[2])
        if (
            lab.cls not in CLASS_NAMES or lab.occluded > cfg.max_occlusion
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
                (crops[0], heights[0], CLASS_NAMES.index(lab.cls), math.log(zp), e, z),
                strict=True,
            ):
                out[key].append(val)
    return out


def _chunk(args: tuple[RefineTrainConfig, FrameSource, int, int, int]) -> dict[str, list[Any]]:
    cfg, frames, seed, start, stop = args
    out: dict[str, list[Any]] = {k: [] for k in _SAMPLE_KEYS}
    for i in range(start, stop):
        image, calib, labels, ground = frames(seed, i)
        rng = np.random.default_rng([seed, i, 1])
        for key, val in frame_samples(cfg, image, calib, labels, rng, ground).items():
            out[key].extend(val)
    return out


def make_samples(
    cfg: RefineTrainConfig, frames: FrameSource, split: str = "train", progress: bool = False
) -> dict[str, np.ndarray]:
    """Make the ``split`` (``"train"`` or ``"val"``) frames and cut their crops.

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
    jobs = [(cfg, frames, seed, a, min(a + step, n)) for a in range(0, n, step)]
    parts: list[dict[str, list[Any]]] = []
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=n, desc=f"frames {split}", unit="frame")
    if cfg.workers > 1:
        with ProcessPoolExecutor(cfg.workers) as pool:
            for job, part in zip(jobs, pool.map(_chunk, jobs), strict=True):
                parts.append(part)
                if bar is not None:
                    bar.update(job[4] - job[3])
    else:
        for job in jobs:
            parts.append(_chunk(job))
            if bar is not None:
                bar.update(job[4] - job[3])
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
    cfg: RefineTrainConfig, frames: FrameSource, out: Path, split: str, progress: bool
) -> dict[str, np.ndarray]:
    path = out / f"samples_{split}.npz"
    key = cfg.sample_key(split, frames.describe())
    if path.is_file():
        with np.load(path) as f:
            if str(f["key"]) == key:
                logger.info("reusing %s", path)
                return {k: f[k] for k in _SAMPLE_KEYS}
    samples = make_samples(cfg, frames, split, progress)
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
    frames: FrameSource,
    resume: bool = False,
    progress: bool = True,
    command: str = "",
    max_steps: int | None = None,
) -> dict[str, Any]:
    """Train a :class:`~fusionmot.camera.refine.RefineNet`; returns the last validation report.

    Parameters
    ----------
    cfg : RefineTrainConfig
    out : path
        Receives the samples, ``last.pt``, ``best.pt`` and ``report.json``.
    frames : FrameSource
        The labelled frames (``fusionmot.sim.scenes.RenderedFrames`` for renders).
    resume : bool
        Continue from ``out/last.pt``: the same config, except :data:`RESUMABLE_FIELDS`
        (see :func:`fusionmot.camera.fit.fit`).
    progress : bool
        Show progress bars.
    command : str
        The command line, recorded in the weights.
    max_steps : int, optional
        Stop after this many optimiser steps in total (for tests / smoke runs).

    Raises
    ------
    ValueError
        If there are fewer training samples than a batch, or on resuming with another config.
    FileNotFoundError
        ``resume`` without ``out/last.pt``.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(cfg.threads)
    torch.manual_seed(cfg.seed)
    train_s = _cached_samples(cfg, frames, out, "train", progress)
    val_s = _cached_samples(cfg, frames, out, "val", progress)
    n = len(train_s["cls"])
    if n < cfg.batch_size:
        raise ValueError(f"only {n} training samples for batches of {cfg.batch_size}")
    net = RefineNet(cfg.model)
    opt = torch.optim.AdamW(net.parameters(), cfg.lr, weight_decay=cfg.weight_decay)
    per_epoch = n // cfg.batch_size
    sched = torch.optim.lr_scheduler.OneCycleLR(
        opt, cfg.lr, total_steps=cfg.epochs * per_epoch, pct_start=0.1
    )
    config_json = json.dumps(asdict(cfg), default=list)
    meta = {"train_command": command, "train_config": config_json}

    def batches(epoch: int) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        rng = np.random.default_rng([cfg.seed, epoch])
        perm = rng.permutation(n)
        for b in range(per_epoch):
            idx = np.sort(perm[b * cfg.batch_size : (b + 1) * cfg.batch_size])
            yield idx, _augment(train_s["crops"][idx], rng)

    def loss(batch: tuple[np.ndarray, np.ndarray]) -> tuple[torch.Tensor, dict[str, float]]:
        idx, crops = batch
        mu, lb = _forward(net, train_s, idx, crops)
        return laplace_nll(torch.from_numpy(train_s["target"][idx]), mu, lb), {}

    def validation(stats: EpochStats) -> dict[str, Any]:
        report: dict[str, Any] = validate(net, val_s)
        report.update(epoch=stats.epoch, train_loss=stats.mean_loss, seconds=stats.seconds)
        return report

    return fit(
        net, opt, sched, batches, loss, validation,
        payload=lambda report: refiner_payload(
            net, CLASS_NAMES, {**meta, "validation": json.dumps(report)}
        ),
        out_dir=out, epochs=cfg.epochs, steps_per_epoch=per_epoch,
        score=lambda report: report["loss"], higher_is_better=False,
        config_json=config_json,
        defaults_json=json.dumps(asdict(RefineTrainConfig()), default=list),
        ignore_on_resume=RESUMABLE_FIELDS, resume=resume, max_steps=max_steps,
        progress=progress, name="refiner",
    )  # fmt: skip
