"""Training the monocular detector on renders and/or KITTI object data (``fusionmot
train-detector``, :mod:`fusionmot.apps.train_detector`).

Data
----
Folders in the KITTI object layout (``image_2/``, ``label_2/``, ``calib/``;
:class:`~fusionmot.datasets.kitti.KittiObjectFolder`):

* the ``sim_frames`` rendered frames (``sim_root``, made by
  :func:`fusionmot.sim.scenes.training_renders` at KITTI ``P2`` geometry, resized by
  ``cache_scale``; a later run with the same seed reuses them);
* ``kitti`` folders, e.g. ``KITTI/object/training``. ``Car``, ``Pedestrian`` and ``Cyclist``
  are trained; ``DontCare``, ``Van``, ... become ignore regions.

Every frame is resized so the focal length equals ``f_net``; training uses seeded
augmentation: horizontal flip (with the mirrored labels and ``P``, see
:func:`~fusionmot.camera.targets.affine_projection`), a random horizontal crop (the ray
channels keep the absolute geometry, so crops are free), brightness / contrast / colour /
gamma jitter, blur and sensor noise.

Loss (``L = L_heat + w_off L_off + w_z L_z + w_dim L_dim + w_rot L_rot``)
-------------------------------------------------------------------------
* ``L_heat``: CenterNet's penalty-reduced focal loss (``alpha = 2``, ``beta = 4``), normalised
  by the number of objects, zero weight in ignore regions;
* ``L_off``, ``L_dim``: L1 at the object cells;
* ``L_rot = |r2 - (sin, cos)(2 alpha)|_1 + softplus(-4 r . (sin, cos)(alpha))``: an L1 on the
  axis output ``r2`` and a logistic loss on the direction output ``r``, whose only job is to
  pick the side of the axis (see :mod:`fusionmot.camera.model`). The decoder keeps ``alpha_0``
  or ``alpha_0 + pi`` by the sign of ``r . (sin, cos)(alpha_0)``, so what matters is the sign
  of that dot product with a margin, which a logistic loss trains directly. An L1 on ``r``
  (the first version) is a regression to a two-peaked target where front and back look alike;
  its optimum there is the zero vector, and it learnt the side only weakly
  (``docs/camera.md#side-loss``);
* ``L_z = 5 |log z - mu| + sqrt(2) |log z - mu|' e^(-s) + s``: an L1 on log-depth for the depth
  output ``mu`` plus the Laplacian negative log-likelihood for the predicted log scale ``s``,
  where ``'`` marks a stopped gradient (the NLL trains the uncertainty only; its ``e^(-s)``
  factor would otherwise swamp every other gradient once ``s`` is small).

Checkpoints (:func:`fusionmot.camera.fit.fit`): ``OUT/last.pt`` every epoch (model,
optimiser, scheduler, epoch; ``resume`` continues from it), ``OUT/best.pt`` (weights only,
the small file to ship) at the best validation score, and ``OUT/report.json`` / the log with
the validation report.
"""

from __future__ import annotations

import json
import logging
import math
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch
from torch.nn import functional as F

from .._validate import positive_float, prob_float
from ..classes import CLASS_NAMES, class_info
from ..datasets.kitti import KittiObjectFolder, ObjectLabel
from ..geometry import CameraCalib, wrap_angle
from .detector import (
    _PRECISIONS,
    DetectorConfig,
    MonoDetector,
    native_bfloat16,
    weights_payload,
)
from .evaluate import greedy_match
from .fit import fit
from .model import STRIDE, ModelConfig, MonoNet
from .preprocess import normalise, resize_to_focal
from .targets import Targets, affine_projection, encode, flip_label, ray_channels

__all__ = [
    "TrainConfig",
    "DetectionDataset",
    "detection_loss",
    "validate",
    "init_from",
    "train",
    "RESUMABLE_FIELDS",
]

logger = logging.getLogger(__name__)

#: :class:`TrainConfig` fields that ``resume`` lets change: the thread count, the number
#: type, and the number of epochs (the warm-up + cosine schedule is a function of the
#: current ``epochs``, so a finished run can be extended).
RESUMABLE_FIELDS = ("threads", "precision", "epochs")


def _default_dim_means() -> dict[str, tuple[float, float, float]]:
    """The registry's ``render_dims``: the mean size of the rendered training road users."""
    return {c: class_info(c).render_dims for c in CLASS_NAMES}


@dataclass(frozen=True)
class TrainConfig:
    """Everything that defines a training run (loadable from YAML with ``--config``).

    Attributes
    ----------
    sim_frames : int
        Rendered frames (0 for none).
    sim_seed : int
        Seed of the rendered set (frame ``i`` uses ``(sim_seed, i)``).
    cache : str
        Folder for the rendered frames (in a subfolder ``seed<sim_seed>_s<cache_scale>_r<v>``,
        ``v`` = :data:`fusionmot.sim.render.RENDER_VERSION`; see
        :func:`fusionmot.sim.scenes.training_renders`).
    cache_scale : float
        Renders are made at KITTI resolution and stored resized by this factor (>= the network
        scale ``f_net / 721.5``; the loader resizes them to ``f_net``).
    kitti : tuple of str
        Extra KITTI-object-layout folders.
    val_fraction : float
        Fraction of the frames held out for validation (the last ones of each source).
    f_net : float
        Network focal length [px]; KITTI's 721.5 px / 2 (a 621 x 188 input for KITTI, padded to
        640 x 192). At a third of KITTI's, one pixel of a car's ground contact at 30-40 m is
        about 3 m of depth, too coarse (``docs/camera.md#f_net``).
    crop_width : int
        Training crop width [network px] (multiple of 32); 0 trains on whole images. Wide
        enough for a near car seen side-on (a 4.5 m car at 8 m is 200 px); 384 px beat 256 px
        at about the same CPU time (``docs/camera.md#crop_width``).
    canvas_height : int
        Height the network input is padded (or cropped) to during training (multiple of 32).
    epochs, batch_size : int
    lr, weight_decay : float
        AdamW with a cosine schedule and a 1-epoch linear warm-up.
    flip : float
        Horizontal-flip probability.
    photometric : float
        Strength of the colour / noise augmentation in [0, 1].
    loss_weights : mapping of str to float
        ``offset``, ``depth``, ``dims``, ``rot``.
    dim_means : mapping of str to (l, w, h)
        Class mean sizes [m], the anchors of the size residuals (stored in the weights);
        default the registry's ``render_dims`` (:mod:`fusionmot.classes`).
    model : ModelConfig
    seed : int
    threads : int
        ``torch.set_num_threads`` for the run. 1 by default: on a shared or oversubscribed
        machine two OpenMP threads are several times slower per step than one (busy-waiting
        barriers), on an idle one they gain little at these small tensor sizes
        (``docs/camera.md#threads``).
    precision : {"float32", "bfloat16"}
        ``"bfloat16"`` runs the backbone and neck under ``torch.autocast`` in bfloat16; the
        head, the loss and the weights stay float32 (see :meth:`MonoNet.forward
        <fusionmot.camera.model.MonoNet.forward>`). For CPUs with native bfloat16 (AMX or
        AVX512-BF16; :func:`fusionmot.camera.detector.native_bfloat16`); elsewhere it is
        slower than float32 (a warning is logged). With native bfloat16 an epoch runs about
        1.5 times faster and ends at float32's loss (``docs/camera.md#training-precision``).
    """

    sim_frames: int = 2400
    sim_seed: int = 1
    cache: str = "runs/sim_cache"
    cache_scale: float = 0.5
    kitti: tuple[str, ...] = ()
    val_fraction: float = 0.05
    f_net: float = 721.5377 / 2
    crop_width: int = 384
    canvas_height: int = 192
    epochs: int = 12
    batch_size: int = 8
    lr: float = 2e-3
    weight_decay: float = 1e-4
    flip: float = 0.5
    photometric: float = 0.5
    loss_weights: dict[str, float] = field(
        default_factory=lambda: {"offset": 1.0, "depth": 1.0, "dims": 1.0, "rot": 1.0}
    )
    dim_means: dict[str, tuple[float, float, float]] = field(default_factory=_default_dim_means)
    model: ModelConfig = field(default_factory=ModelConfig)
    seed: int = 0
    threads: int = 1
    precision: str = "float32"

    def __post_init__(self) -> None:
        if self.precision not in _PRECISIONS:
            raise ValueError(
                f"TrainConfig.precision must be 'float32' or 'bfloat16', got {self.precision!r}"
            )
        ints = ("sim_frames", "epochs", "batch_size", "threads", "crop_width", "canvas_height")
        for name in ints:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise ValueError(f"TrainConfig.{name} must be a non-negative int, got {value!r}")
        for name in ("epochs", "batch_size", "threads", "canvas_height"):
            if getattr(self, name) < 1:
                raise ValueError(f"TrainConfig.{name} must be >= 1, got {getattr(self, name)}")
        for name in ("crop_width", "canvas_height"):
            if getattr(self, name) % 32:
                raise ValueError(f"TrainConfig.{name} must be a multiple of 32")
        if self.sim_frames == 0 and not self.kitti:
            raise ValueError("TrainConfig: no data (sim_frames = 0 and no kitti folders)")
        if not 0.0 <= self.val_fraction < 1.0:
            raise ValueError(f"TrainConfig.val_fraction must be in [0, 1), got {self.val_fraction}")
        positive_float("TrainConfig.f_net", self.f_net)
        positive_float("TrainConfig.cache_scale", self.cache_scale)
        positive_float("TrainConfig.lr", self.lr)
        prob_float("TrainConfig.flip", self.flip)
        prob_float("TrainConfig.photometric", self.photometric)
        unknown = set(self.loss_weights) - {"offset", "depth", "dims", "rot"}
        if unknown:
            raise ValueError(f"TrainConfig.loss_weights: unknown terms {sorted(unknown)}")
        missing = [c for c in CLASS_NAMES if c not in self.dim_means]
        if missing:
            raise ValueError(f"TrainConfig.dim_means is missing {missing}")


# --------------------------------------------------------------------------------------------
# Dataset
# --------------------------------------------------------------------------------------------


def _photometric(img: np.ndarray, rng: np.random.Generator, strength: float) -> np.ndarray:
    """Seeded colour jitter, gamma, blur and noise on an RGB float32 image in [0, 255]."""
    if strength <= 0:
        return img
    s = strength
    img = img * rng.uniform(1 - 0.4 * s, 1 + 0.4 * s)  # brightness
    mean = img.mean()
    img = (img - mean) * rng.uniform(1 - 0.4 * s, 1 + 0.4 * s) + mean  # contrast
    grey = img.mean(axis=2, keepdims=True)
    img = (img - grey) * rng.uniform(1 - 0.5 * s, 1 + 0.5 * s) + grey  # saturation
    img = img * rng.uniform(1 - 0.1 * s, 1 + 0.1 * s, 3).astype(np.float32)  # white balance
    img = np.clip(img, 0, 255)
    gamma = rng.uniform(1 - 0.3 * s, 1 + 0.3 * s)
    img = 255.0 * (img / 255.0) ** gamma
    if rng.random() < 0.3 * s:
        img = cv2.GaussianBlur(img, (0, 0), float(rng.uniform(0.3, 1.0)))
    img = img + rng.normal(0.0, rng.uniform(0, 6 * s), img.shape).astype(np.float32)
    return np.clip(img, 0, 255).astype(np.float32)


@dataclass
class Sample:
    """One prepared training sample."""

    image: np.ndarray  # (3, H, W) float32, normalised
    rays: np.ndarray  # (2, H/4, W/4) float32
    targets: Targets
    P: np.ndarray
    labels: list[ObjectLabel]


class DetectionDataset(torch.utils.data.Dataset):
    """Frames of KITTI-layout folders as network inputs and targets.

    Parameters
    ----------
    folders : list of (KittiObjectFolder, list of int)
        Frame indices to use from each folder.
    config : TrainConfig
    train : bool
        Augment (seeded by ``(seed, epoch, index)``) and crop; otherwise whole frames.
    """

    def __init__(
        self,
        folders: list[tuple[KittiObjectFolder, list[int]]],
        config: TrainConfig,
        train: bool,
    ) -> None:
        self.items = [(f, i) for f, idx in folders for i in idx]
        self.cfg = config
        self.train = train
        self.epoch = 0

    def __len__(self) -> int:
        return len(self.items)

    def __getitem__(self, index: int) -> Sample:
        folder, i = self.items[index]
        frame = folder[i]
        cfg = self.cfg
        rng = np.random.default_rng([cfg.seed, self.epoch, index])
        P = frame.P2
        labels = frame.labels
        img, sx, sy = resize_to_focal(frame.image, float(P[0, 0]), cfg.f_net, cv2.INTER_AREA)
        if img is not frame.image:  # resized: one factor for both axes (sx ~ sy)
            labels = [replace(lab, box2d=tuple(b * sx for b in lab.box2d)) for lab in labels]
            P = affine_projection(P, scale=sx)
        H, W = img.shape[:2]
        img = img.astype(np.float32)
        if self.train:
            if rng.random() < cfg.flip:
                img = img[:, ::-1]
                P = affine_projection(P, flip_width=W)
                labels = [flip_label(lab, W) for lab in labels]
            x0 = 0
            if cfg.crop_width and W > cfg.crop_width:
                x0 = int(rng.integers(0, W - cfg.crop_width + 1))
                img = img[:, x0 : x0 + cfg.crop_width]
                P = affine_projection(P, crop_x=x0)
                labels = [_crop_label(lab, x0, cfg.crop_width) for lab in labels]
            img = _photometric(np.ascontiguousarray(img), rng, cfg.photometric)
        h, w = img.shape[:2]
        Hc = cfg.canvas_height
        Wc = -(-w // 32) * 32
        canvas = np.zeros((3, Hc, Wc), dtype=np.float32)
        hh = min(h, Hc)
        canvas[:, :hh, :w] = normalise(img[:hh]).transpose(2, 0, 1)
        out_shape = (Hc // STRIDE, Wc // STRIDE)
        targets = encode(labels, P, out_shape, CLASS_NAMES, cfg.dim_means)
        rays = ray_channels(P, *out_shape)
        return Sample(canvas, rays, targets, P, labels)


def _crop_label(lab: ObjectLabel, x0: float, width: float) -> ObjectLabel:
    """The label of an object in a crop ``[x0, x0 + width)`` of the image.

    The crop is a smaller image, so an object the crop cuts is truncated like one the image
    border cuts: its visible fraction is the image's times the crop's, ``1 - t = (1 - t_img)
    (1 - t_crop)`` with ``t_crop`` the fraction of the 2D box width outside the crop, and
    :func:`~fusionmot.camera.targets.encode` ignores it above ``max_truncation``. (Trained as
    a positive, a car whose front the crop cut off teaches a heading it cannot see, so near
    cars seen side-on get flipped; ``docs/camera.md#crop-truncation``.)
    """
    x1, y1, x2, y2 = lab.box2d
    w = max(x2 - x1, 1e-6)
    cut = (max(0.0, x0 - x1) + max(0.0, x2 - (x0 + width))) / w
    trunc = 1.0 - (1.0 - lab.truncated) * (1.0 - min(cut, 1.0))
    box = (max(x1 - x0, 0.0), y1, min(x2 - x0, float(width)), y2)
    return replace(lab, box2d=box, truncated=float(trunc))


def collate(samples: list[Sample]) -> dict[str, torch.Tensor]:
    """Stack samples (all of one canvas size) into a batch of tensors."""
    out = {
        "image": torch.from_numpy(np.stack([s.image for s in samples])),
        "rays": torch.from_numpy(np.stack([s.rays for s in samples])),
    }
    for name in ("heatmap", "weight", "index", "mask", "cls", "offset", "log_depth", "log_dims",
                 "rot", "rot2"):  # fmt: skip
        out[name] = torch.from_numpy(np.stack([getattr(s.targets, name) for s in samples]))
    return out


# --------------------------------------------------------------------------------------------
# Loss
# --------------------------------------------------------------------------------------------


def focal_loss(logits: torch.Tensor, gt: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
    """CenterNet focal loss: ``-sum[(1-p)^2 log p | y=1] - sum[(1-y)^4 p^2 log(1-p) | y<1] / N``."""
    log_p = F.logsigmoid(logits)
    log_1p = F.logsigmoid(-logits)
    p = torch.sigmoid(logits)
    pos = (gt >= 1.0).float()
    neg_w = (1.0 - gt).pow(4) * (1.0 - pos) * weight[:, None]
    pos_loss = (pos * (1 - p).pow(2) * log_p).sum()
    neg_loss = (neg_w * p.pow(2) * log_1p).sum()
    return -(pos_loss + neg_loss) / pos.sum().clamp(min=1.0)


def detection_loss(
    out: torch.Tensor, batch: dict[str, torch.Tensor], layout, weights: dict[str, float]
) -> tuple[torch.Tensor, dict[str, float]]:
    """Total loss and its parts (see the module docstring)."""
    B, T = out.shape[:2]
    heat = focal_loss(out[:, layout.heatmap], batch["heatmap"], batch["weight"])
    feat = out.flatten(2).gather(2, batch["index"][:, None, :].expand(B, T, -1))  # (B, T, M)
    feat = feat.transpose(1, 2)  # (B, M, T)
    m = batch["mask"][..., None]
    n = m.sum().clamp(min=1.0)
    off = (F.l1_loss(feat[..., layout.offset], batch["offset"], reduction="none") * m).sum() / n
    mu = feat[..., layout.log_depth][..., 0]
    s = feat[..., layout.log_scale][..., 0].clamp(-6.0, 3.0)
    err = (mu - batch["log_depth"]).abs()
    # the scale head sees the NLL, the depth head a plain L1: letting the NLL's e^(-s) factor
    # reach mu made its gradient ~e^6 times the others, starving the heatmap
    # (docs/camera.md#depth-loss)
    nll = math.sqrt(2.0) * err.detach() * torch.exp(-s) + s
    depth = ((5.0 * err + nll) * m[..., 0]).sum() / n
    dims = (F.l1_loss(feat[..., layout.dims], batch["log_dims"], reduction="none") * m).sum() / n
    side = (feat[..., layout.rot] * batch["rot"]).sum(-1)  # r . (sin, cos)(alpha)
    rot = (F.softplus(-4.0 * side) * m[..., 0]).sum() / n
    rot = rot + (F.l1_loss(feat[..., layout.rot2], batch["rot2"], reduction="none") * m).sum() / n
    total = (
        heat
        + weights.get("offset", 1.0) * off
        + weights.get("depth", 1.0) * depth
        + weights.get("dims", 1.0) * dims
        + weights.get("rot", 1.0) * rot
    )
    parts = {
        name: float(value.detach())
        for name, value in (
            ("heat", heat), ("off", off), ("depth", depth), ("dims", dims), ("rot", rot)
        )
    }  # fmt: skip
    return total, parts


# --------------------------------------------------------------------------------------------
# Validation
# --------------------------------------------------------------------------------------------


def validate(
    detector: MonoDetector, folders: list[tuple[KittiObjectFolder, list[int]]]
) -> dict[str, Any]:
    """Camera-frame validation: per-class recall / precision, depth and heading error.

    Ground truth: labels of a known class, occlusion <= 1, truncation <= 0.3, centre depth in
    [1, 60] m. A detection matches the nearest unmatched ground truth of the same class within
    ``max(1 m, 0.05 z)`` in the camera x-z plane (greedy by score); detections near other labels
    are ignored rather than counted as false positives. Heading: the yaw error of matched
    detections; errors over 90 deg count as front/back flips (``flip_rate``), the others give
    ``median_heading_err_deg``.
    """
    stats = {c: {"tp": 0, "fn": 0, "fp": 0, "rel_depth": [], "yaw": []} for c in CLASS_NAMES}
    for folder, idx in folders:
        for i in idx:
            frame = folder[i]
            H, W = frame.image.shape[:2]
            calib = CameraCalib(frame.P2, np.eye(4), W, H)
            dec = detector.detect_camera(frame.image, calib)
            for c_i, c in enumerate(CLASS_NAMES):
                gts = [
                    lab for lab in frame.labels
                    if lab.cls == c and lab.occluded <= 1 and lab.truncated <= 0.3
                    and 1.0 <= lab.centre[2] <= 60.0
                ]  # fmt: skip
                others = [lab for lab in frame.labels if lab not in gts]
                sel = np.flatnonzero(dec.cls == c_i)
                sel = sel[np.argsort(-dec.score[sel])]  # by score
                det_xz, det_ry = dec.centre[sel][:, [0, 2]], dec.ry[sel]
                gt_xz = np.array([[g.centre[0], g.centre[2]] for g in gts]).reshape(-1, 2)
                gate = np.maximum(1.0, 0.05 * gt_xz[:, 1]) if len(gts) else np.zeros(0)
                pairs, unmatched = greedy_match(det_xz, gt_xz, gate)
                for d, g in pairs:
                    z_gt = gt_xz[g, 1]
                    stats[c]["rel_depth"].append(abs(det_xz[d, 1] - z_gt) / z_gt)
                    stats[c]["yaw"].append(abs(float(wrap_angle(det_ry[d] - gts[g].ry))))
                stats[c]["tp"] += len(pairs)
                stats[c]["fn"] += len(gts) - len(pairs)
                oth = np.array([[o.centre[0], o.centre[2]] for o in others]).reshape(-1, 2)
                for d in unmatched:
                    p = det_xz[d]
                    near_other = len(oth) and np.min(np.hypot(*(oth - p).T)) < 2.0
                    stats[c]["fp"] += 0 if near_other else 1
    report: dict[str, Any] = {}
    for c, st in stats.items():
        n_gt = st["tp"] + st["fn"]
        n_det = st["tp"] + st["fp"]
        report[c] = {
            "gt": n_gt,
            "recall": st["tp"] / n_gt if n_gt else float("nan"),
            "precision": st["tp"] / n_det if n_det else float("nan"),
            "median_rel_depth_err": float(np.median(st["rel_depth"])) if st["rel_depth"] else None,
        }
        yaw = np.asarray(st["yaw"])
        flips = yaw > math.pi / 2
        report[c]["flip_rate"] = float(flips.mean()) if len(yaw) else None
        report[c]["median_heading_err_deg"] = (
            float(np.degrees(np.median(yaw[~flips]))) if (~flips).any() else None
        )
    car = report["car"]
    rec = 0.0 if math.isnan(car["recall"]) else car["recall"]
    prec = 0.0 if math.isnan(car["precision"]) else car["precision"]
    report["score"] = 2 * rec * prec / max(rec + prec, 1e-9)
    return report


# --------------------------------------------------------------------------------------------
# Training loop
# --------------------------------------------------------------------------------------------


def _split(n: int, val_fraction: float) -> tuple[list[int], list[int]]:
    n_val = int(round(n * val_fraction))
    if n > 1 and val_fraction > 0:
        n_val = max(n_val, 1)
    return list(range(n - n_val)), list(range(n - n_val, n))


def _detector(model: MonoNet, cfg: TrainConfig) -> MonoDetector:
    return MonoDetector(
        model, CLASS_NAMES, cfg.dim_means, cfg.f_net, DetectorConfig(threshold=0.3)
    )


def _meta(cfg: TrainConfig, command: str, report: dict[str, Any] | None) -> dict[str, Any]:
    return {
        "classes": list(CLASS_NAMES),
        "dim_means": {k: list(v) for k, v in cfg.dim_means.items()},
        "f_net": float(cfg.f_net),
        "train_command": command,
        "train_config": json.dumps(asdict(cfg)),
        "validation": json.dumps(report) if report is not None else "",
    }


def init_from(model: MonoNet, path: str | Path) -> list[str]:
    """Initialise ``model`` from a weights file or training checkpoint (fine-tuning).

    Tensors of equal shape are copied; a tensor whose leading (output-channel) dimension
    differs, e.g. the output layer after a head was added, gets its overlapping channels
    copied and keeps its initial values elsewhere.

    Returns
    -------
    list of str
        Names of the tensors copied only partly.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"--init: no weights file at {path}")
    payload = torch.load(path, map_location="cpu", weights_only=True)
    if "weights" in payload and "state_dict" not in payload:
        payload = payload["weights"]
    src = payload["state_dict"]
    own = model.state_dict()
    partial = []
    for name, tensor in own.items():
        if name not in src:
            continue
        other = src[name]
        if other.shape == tensor.shape:
            tensor.copy_(other)
        elif other.shape[1:] == tensor.shape[1:]:
            k = min(other.shape[0], tensor.shape[0])
            tensor[:k].copy_(other[:k])
            partial.append(name)
    model.load_state_dict(own)
    return partial


def train(
    cfg: TrainConfig,
    out_dir: str | Path,
    sim_root: str | Path | None = None,
    resume: bool = False,
    progress: bool = True,
    command: str = "",
    max_steps: int | None = None,
    init: str | Path | None = None,
) -> dict[str, Any]:
    """Train a detector; returns the final validation report.

    Parameters
    ----------
    cfg : TrainConfig
    out_dir : path
        Receives ``last.pt``, ``best.pt`` and ``report.json``.
    sim_root : path, optional
        The folder of the ``cfg.sim_frames`` rendered frames, in the KITTI object layout
        (:func:`fusionmot.sim.scenes.training_renders` makes it); needed when
        ``cfg.sim_frames > 0``, whose first ``sim_frames`` frames are used.
    resume : bool
        Continue from ``out_dir/last.pt``: the same config, except :data:`RESUMABLE_FIELDS`
        (see :func:`fusionmot.camera.fit.fit`).
    progress : bool
        Show a tqdm bar with the running loss.
    command : str
        The command line, recorded in the weights.
    max_steps : int, optional
        Stop after this many optimiser steps in total (for tests / smoke runs).
    init : path, optional
        Start from these weights (see :func:`init_from`) instead of a random initialisation
        (ignored with ``resume``).

    Raises
    ------
    ValueError
        If ``cfg.sim_frames > 0`` without ``sim_root``, if no frame is left for training, or
        on resuming with another config.
    FileNotFoundError
        ``resume`` without ``out_dir/last.pt``.
    """
    torch.set_num_threads(cfg.threads)
    torch.manual_seed(cfg.seed)

    folders: list[tuple[KittiObjectFolder, list[int], list[int]]] = []
    if cfg.sim_frames:
        if sim_root is None:
            raise ValueError(
                f"TrainConfig.sim_frames = {cfg.sim_frames} needs the folder of the rendered "
                "frames: pass sim_root=fusionmot.sim.scenes.training_renders(cfg.cache, "
                "cfg.sim_frames, cfg.sim_seed, cfg.cache_scale)"
            )
        f = KittiObjectFolder(sim_root, [f"{i:06d}" for i in range(cfg.sim_frames)])
        folders.append((f, *_split(len(f), cfg.val_fraction)))
    for path in cfg.kitti:
        f = KittiObjectFolder(path)
        folders.append((f, *_split(len(f), cfg.val_fraction)))
    train_set = DetectionDataset([(f, tr) for f, tr, _ in folders], cfg, train=True)
    val_folders = [(f, va) for f, _, va in folders if va]
    if len(train_set) == 0:
        raise ValueError("no training frames after the validation split")

    model = MonoNet(cfg.model)
    if init is not None and not resume:
        partial = init_from(model, init)
        logger.info("initialised from %s (partly copied: %s)", init, partial or "none")
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    steps_per_epoch = max(1, len(train_set) // cfg.batch_size)
    total_steps = steps_per_epoch * cfg.epochs

    def lr_at(step: int) -> float:
        warm = steps_per_epoch
        if step < warm:
            return (step + 1) / warm
        return 0.5 * (1 + math.cos(math.pi * (step - warm) / max(1, total_steps - warm)))

    sched = torch.optim.lr_scheduler.LambdaLR(opt, lr_at)
    low_precision = cfg.precision == "bfloat16"
    if low_precision and not native_bfloat16():
        logger.warning(
            "TrainConfig.precision = 'bfloat16', but this CPU has no native bfloat16 (AMX or "
            "AVX512-BF16): training will run slower than with 'float32'"
        )

    def batches(epoch: int) -> torch.utils.data.DataLoader:
        train_set.epoch = epoch
        gen = torch.Generator().manual_seed(cfg.seed * 1000 + epoch)
        return torch.utils.data.DataLoader(
            train_set, batch_size=cfg.batch_size, shuffle=True, drop_last=True,
            collate_fn=collate, generator=gen, num_workers=0,
        )  # fmt: skip

    def loss(batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict[str, float]]:
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=low_precision):
            out = model(batch["image"], batch["rays"])  # the head runs in float32
        return detection_loss(out, batch, model.layout, cfg.loss_weights)

    def validation(stats: Any) -> dict[str, Any]:
        report = validate(_detector(model, cfg), val_folders) if val_folders else {"score": 0.0}
        report["epoch"] = stats.epoch + 1
        report["train_loss"] = dict(stats.running)
        return report

    config_json = json.dumps(asdict(cfg))
    return fit(
        model, opt, sched, batches, loss, validation,
        payload=lambda report: weights_payload(model, _meta(cfg, command, report)),
        out_dir=out_dir, epochs=cfg.epochs, steps_per_epoch=steps_per_epoch,
        score=lambda report: report["score"], higher_is_better=True,
        config_json=config_json, defaults_json=json.dumps(asdict(TrainConfig())),
        ignore_on_resume=RESUMABLE_FIELDS, resume=resume, max_steps=max_steps,
        clip_grad_norm=10.0, progress=progress, name="detector",
    )  # fmt: skip
