"""Second-stage depth refinement of camera detections on full-resolution crops.

Why
---
The single-stage network (:mod:`fusionmot.camera.model`) sees a KITTI frame at half
resolution. At 35 m one pixel of ground contact there is about 2 m of depth, and most of its
far car misses are detections in the right direction but metres off in depth
(``docs/camera.md#refine_depth``). :class:`DepthRefiner` looks at each detection again, in the
image at its own resolution, and regresses a correction of the depth along the detection's
ray.

How
---
For a detection with projected centre ``(u, v)`` and depth ``z_p``, the image is resampled so
that the crop covers a fixed metric window (``RefineConfig.window``, width x height [m]) at depth
``z_p`` around the centre (:func:`crop_transform`). If ``z_p`` is right, the object has its
natural size in the crop; if ``z_p`` is too small, it looks smaller than it should. A fourth
input channel gives every crop row the height above the ground that the row would have at
depth ``z_p`` (from the calibration, ground at ego ``z = ground_z``): the row where the object
touches the ground then reads ``H (1 - z_p / z)`` for a level camera at height ``H``, so the
ground-contact cue is there at the image's resolution. :class:`RefineNet` returns a Laplacian
``(mu, log b)`` of ``log(z / z_p)``; the refined depth is ``z_p exp(mu)`` and its standard
deviation ``sqrt(2) b z`` (the Laplacian's, as for the first stage). The ray through
``(u, v)``, the class, score, size and heading are kept.

Training (:mod:`fusionmot.camera.train_refine`) needs no first-stage detections: each
ground-truth object gives crops at depth hypotheses ``z exp(-e)``, with ``e`` drawn from a
mixture of a narrow normal and a wide uniform (the first stage's errors), and a small jitter
of ``(u, v)``.
"""

from __future__ import annotations

import copy
import json
import logging
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch
from torch import nn

from .._validate import finite_float, positive_int
from ..geometry import CameraCalib
from .model import fold_batchnorm
from .preprocess import normalise
from .targets import Decoded, backproject, project_centre

logger = logging.getLogger(__name__)

#: A ground model: ``ground(x, y) -> z``, the ground height [m] at ego-frame points ``x, y``
#: (arrays of one shape, the result of that shape). A map's, the LiDAR's ground fit, or
#: :meth:`fusionmot.sim.world.Ground.height`.
GroundModel = Callable[[np.ndarray, np.ndarray], np.ndarray]

__all__ = [
    "GroundModel",
    "WINDOW",
    "CROP_SHAPE",
    "REFINER_PATH",
    "GROUND_REFINER_PATH",
    "crop_transform",
    "image_pyramid",
    "extract_crops",
    "crops_to_tensor",
    "RefineConfig",
    "RefineNet",
    "DepthRefiner",
    "refiner_payload",
    "save_refiner",
]

#: Default metric size ``(width, height)`` [m] that a crop covers at the hypothesised depth.
WINDOW = (6.0, 3.0)
#: Default crop size ``(height, width)`` [px].
CROP_SHAPE = (48, 96)
#: The shipped refiner weights.
REFINER_PATH = Path(__file__).resolve().parent / "weights" / "refine_sim.pt"
#: The refiner trained on row heights above each scene's true ground
#: (``RefineTrainConfig.true_ground_rows``), for a detector that is given the ground.
GROUND_REFINER_PATH = Path(__file__).resolve().parent / "weights" / "refine_ground_sim.pt"
REFINER_FORMAT = "fusionmot-refine-v1"
#: Clip of the predicted log Laplacian scale (as the first stage's decoder).
LOG_SCALE_RANGE = (-7.0, 3.0)
#: Largest correction of log-depth applied (a factor 0.61-1.65; training drew at most 0.3).
MAX_LOG_CORRECTION = 0.5


def crop_transform(
    P: np.ndarray,
    u: float,
    v: float,
    z: float,
    shape: tuple[int, int] = CROP_SHAPE,
    window: tuple[float, float] = WINDOW,
) -> np.ndarray:
    """Affine map ``(2, 3)`` from crop pixels to image pixels for a window at depth ``z``.

    Crop pixel ``(c, r)`` (pixel centres at integers, as :func:`cv2.warpAffine` samples) maps
    to image pixel ``M @ (c, r, 1)``. The crop's centre ``((w - 1) / 2, (h - 1) / 2)`` maps to
    ``(u, v)``, and the crop spans ``f_x W_x / z`` by ``f_y W_y / z`` image pixels, where
    ``(W_x, W_y)`` is ``window`` [m] and ``shape`` is ``(h, w)`` [px].
    """
    h, w = shape
    sx = float(P[0, 0]) * window[0] / z / w  # image px per crop px
    sy = float(P[1, 1]) * window[1] / z / h
    return np.array(
        [[sx, 0.0, u - sx * (w - 1) / 2.0], [0.0, sy, v - sy * (h - 1) / 2.0]], dtype=np.float64
    )


def image_pyramid(image: np.ndarray, levels: int = 3) -> list[np.ndarray]:
    """``[image, pyrDown(image), ...]``: ``levels`` halvings at most (none of an image whose
    smaller side is under 16 px)."""
    out = [image]
    for _ in range(levels):
        if min(out[-1].shape[:2]) < 16:
            break
        out.append(cv2.pyrDown(out[-1]))
    return out


def _halvings(scale: float) -> int:
    """Pyramid levels to go down so that ``scale`` image px per crop px becomes <= 2."""
    return max(0, math.ceil(math.log2(scale / 2.0))) if scale > 2.0 else 0


def extract_crops(
    image: np.ndarray,
    calib: CameraCalib,
    uv: np.ndarray,
    z: np.ndarray,
    ground_z: float = 0.0,
    shape: tuple[int, int] = CROP_SHAPE,
    window: tuple[float, float] = WINDOW,
    pyramid: Sequence[np.ndarray] | None = None,
    ground: GroundModel | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Crops of ``image`` around detections, and the height above the ground of their rows.

    Parameters
    ----------
    image : ndarray, shape (H, W, 3), uint8
        The image ``calib`` describes.
    calib : CameraCalib
    uv : ndarray, shape (N, 2)
        Projected centres in ``image`` pixels.
    z : ndarray, shape (N,)
        Hypothesised camera depths [m], > 0.
    ground_z : float
        Height of the (flat) ground in the ego frame [m].
    shape : (int, int)
        Crop ``(height, width)`` [px].
    window : (float, float)
        Metric ``(width, height)`` [m] a crop covers at its depth (:func:`crop_transform`).
    pyramid : sequence of ndarray, optional
        :func:`image_pyramid` of ``image``, if the caller has it.
    ground : GroundModel, optional
        The ground's height under each row's point, instead of the flat ``ground_z``. On a
        rise or dip the flat ground puts the row where a car touches the road at the wrong
        depth, and the refiner, which reads depth mostly from that row, with it
        (``docs/camera.md#ground``); a known ground (a map, the LiDAR's ground fit) removes
        that error.

    Returns
    -------
    crops : ndarray, shape (N, h, w, 3), uint8
        Each resampled (bilinear) from the Gaussian-pyramid level that keeps the scale at
        2 image px per crop px or less, so that shrinking does not alias. Zeros outside the
        image.
    heights : ndarray, shape (N, h), float32
        Height above the ground [m] of the point at camera depth ``z`` on the ray through
        each crop row (at the crop's centre column).
    """
    h, w = shape
    P = calib.P
    uv = np.asarray(uv, dtype=float)
    z = np.asarray(z, dtype=float)
    n = len(z)
    if z.shape != (n,) or uv.shape != (n, 2):
        raise ValueError(f"uv must be (N, 2) and z (N,), got {uv.shape} and {z.shape}")
    if not (np.all(np.isfinite(uv)) and np.all(np.isfinite(z)) and np.all(z > 0)):
        raise ValueError(f"uv must be finite and z finite and > 0 [m], got uv {uv}, z {z}")
    if ground is not None and not callable(ground):
        raise ValueError(f"ground must be a callable ground(x, y) -> z, got {ground!r}")
    crops = np.zeros((n, h, w, 3), dtype=np.uint8)
    heights = np.zeros((n, h), dtype=np.float32)
    if n == 0:
        return crops, heights
    if pyramid is None:  # as many halvings as the nearest detection needs
        worst = max(float(P[0, 0]) * window[0] / w, float(P[1, 1]) * window[1] / h) / z.min()
        pyramid = image_pyramid(image, min(6, _halvings(worst)))
    pyr = list(pyramid)
    rows = np.arange(h, dtype=np.float64)
    up = calib.T_ego_cam[2, :3]  # ego z of a camera-frame point: up @ X + t_z
    for k in range(n):
        M = crop_transform(P, float(uv[k, 0]), float(uv[k, 1]), float(z[k]), shape, window)
        scale = max(M[0, 0], M[1, 1])
        level = min(_halvings(scale), len(pyr) - 1)
        # cv2.pyrDown centres its output pixel i on input pixel 2 i: level-l pixel i sits
        # at level-0 coordinate 2^l i
        Ml = M / 2.0**level
        crops[k] = cv2.warpAffine(
            pyr[level], Ml, (w, h), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
            borderMode=cv2.BORDER_CONSTANT,
        )  # fmt: skip
        v_rows = M[1, 1] * rows + M[1, 2]
        pts = backproject(P, np.full(h, float(uv[k, 0])), v_rows, np.full(h, float(z[k])))
        if ground is None:
            heights[k] = (pts @ up + calib.T_ego_cam[2, 3] - ground_z).astype(np.float32)
        else:
            ego = calib.cam_to_ego(pts)
            heights[k] = (ego[:, 2] - _ground_heights(ground, ego[:, 0], ego[:, 1])).astype(
                np.float32
            )
    return crops, heights


def _ground_heights(ground: GroundModel, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``ground(x, y)``, checked: finite heights [m] of ``x``'s shape."""
    try:
        out = np.asarray(ground(x, y), dtype=float)
    except (TypeError, ValueError) as err:
        raise ValueError(f"ground(x, y) failed on ego-frame points: {err!r}") from err
    if out.shape != x.shape or not np.all(np.isfinite(out)):
        raise ValueError(
            f"ground(x, y) must return finite heights [m] of shape {x.shape}, got shape "
            f"{out.shape} with values {out.ravel()[:4]}"
        )
    return out


def crops_to_tensor(crops: np.ndarray, heights: np.ndarray) -> torch.Tensor:
    """Network input ``(N, 4, h, w)`` float32 (channels-last in memory): normalised RGB and the
    row heights / 2 m."""
    n, h, w, _ = crops.shape
    x = np.empty((n, h, w, 4), dtype=np.float32)
    x[..., :3] = normalise(crops)
    x[..., 3] = (heights / 2.0)[:, :, None]
    return torch.from_numpy(x).permute(0, 3, 1, 2)


def _conv(cin: int, cout: int, stride: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(cin, cout, 3, stride, 1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True)
    )


@dataclass(frozen=True)
class RefineConfig:
    """Width of :class:`RefineNet`.

    Attributes
    ----------
    channels : tuple of int
        ``(C1, C2, C3)`` at strides 2, 4 and 8 (the last is used twice, down to stride 8).
    hidden : int
        Width of the fully connected layer.
    num_classes : int
    crop_shape : (int, int)
        Crop ``(height, width)`` [px], each a multiple of 8.
    window : (float, float)
        Metric ``(width, height)`` [m] a crop covers at the hypothesised depth.
    """

    channels: tuple[int, int, int] = (16, 32, 64)
    hidden: int = 128
    num_classes: int = 3
    crop_shape: tuple[int, int] = CROP_SHAPE
    window: tuple[float, float] = WINDOW

    def __post_init__(self) -> None:
        if len(self.channels) != 3:
            raise ValueError(f"RefineConfig.channels must be 3 positive ints, got {self.channels}")
        for i, c in enumerate(self.channels):
            positive_int(f"RefineConfig.channels[{i}]", c)
        positive_int("RefineConfig.hidden", self.hidden)
        positive_int("RefineConfig.num_classes", self.num_classes)
        if len(self.crop_shape) != 2 or any(
            isinstance(n, bool) or not isinstance(n, int) or n < 8 or n % 8
            for n in self.crop_shape
        ):
            raise ValueError(
                f"RefineConfig.crop_shape must be (h, w), ints that are multiples of 8, "
                f"got {self.crop_shape}"
            )
        if len(self.window) != 2 or not all(math.isfinite(m) and m > 0 for m in self.window):
            raise ValueError(f"RefineConfig.window must be 2 sizes > 0 [m], got {self.window}")


class RefineNet(nn.Module):
    """Crops ``(N, 4, h, w)``, class ids and ``log z_p`` -> ``(N, 2)``: ``(mu, log b)``.

    ``mu`` is the predicted ``log(z / z_p)`` and ``b`` its Laplacian scale. Five 3x3
    convolutions (strides 2, 1, 2, 1, 2), a 1x1 reduction to 16 channels, then the flattened
    features (which keep *where* in the crop things are: the row is the depth cue) with the
    class one-hot and ``log z_p`` through two fully connected layers. The last layer starts at
    zero: no correction, ``b = 1``.
    """

    def __init__(self, config: RefineConfig | None = None) -> None:
        super().__init__()
        cfg = RefineConfig() if config is None else config
        self.config = cfg
        c1, c2, c3 = cfg.channels
        self.features = nn.Sequential(
            _conv(4, c1, 2),
            _conv(c1, c2, 1),
            _conv(c2, c3, 2),
            _conv(c3, c3, 1),
            _conv(c3, c3, 2),
            nn.Conv2d(c3, 16, 1),
            nn.ReLU(inplace=True),
        )
        h, w = cfg.crop_shape
        flat = 16 * (h // 8) * (w // 8)
        self.fc = nn.Sequential(
            nn.Linear(flat + cfg.num_classes + 1, cfg.hidden),
            nn.ReLU(inplace=True),
            nn.Linear(cfg.hidden, 2),
        )
        nn.init.zeros_(self.fc[-1].weight)
        nn.init.zeros_(self.fc[-1].bias)

    def forward(self, x: torch.Tensor, cls: torch.Tensor, log_z: torch.Tensor) -> torch.Tensor:
        f = self.features(x).flatten(1)
        onehot = nn.functional.one_hot(cls.long(), self.config.num_classes).to(f.dtype)
        log_z = ((log_z - 3.0) / 0.5).to(f.dtype)[:, None]
        return self.fc(torch.cat([f, onehot, log_z], 1))

    def inference_copy(self) -> RefineNet:
        """An eval-mode copy with each BatchNorm folded into its convolution."""
        net = copy.deepcopy(self).eval()
        fold_batchnorm(net)
        return net


def refiner_payload(
    net: RefineNet, classes: Sequence[str], meta: Mapping[str, Any]
) -> dict[str, Any]:
    """The content of a refiner weights file: format, config, classes, a copy of the state
    and ``meta`` (what trained it)."""
    return {
        "format": REFINER_FORMAT,
        "refine_config": asdict(net.config),
        "classes": list(classes),
        "state_dict": {k: v.detach().clone() for k, v in net.state_dict().items()},
        **dict(meta),
    }


def save_refiner(
    path: str | Path, net: RefineNet, classes: Sequence[str], meta: Mapping[str, Any]
) -> Path:
    """Write a self-describing refiner weights file (:func:`refiner_payload`)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save(refiner_payload(net, classes, meta), path)
    return path


class DepthRefiner:
    """Refines the depth of :class:`~fusionmot.camera.targets.Decoded` detections.

    Parameters
    ----------
    net : RefineNet
        Put in eval mode; a BatchNorm-folded copy runs (later changes of ``net`` are not
        seen).
    classes : sequence of str
        Class names in the order of the network's class ids (the detector's).
    ground_z : float
        Height of the flat ground in the ego frame [m] (0 for :mod:`fusionmot.sim`).
    info : mapping, optional
        What the weights file says about itself (training command, validation).
    """

    def __init__(
        self,
        net: RefineNet,
        classes: Sequence[str],
        ground_z: float = 0.0,
        info: dict[str, Any] | None = None,
    ) -> None:
        if not isinstance(net, RefineNet):
            raise ValueError(f"net must be a RefineNet, got {type(net).__name__}")
        self.classes = tuple(classes)
        if len(self.classes) != net.config.num_classes:
            raise ValueError(
                f"classes {self.classes} do not match the refiner's {net.config.num_classes}"
            )
        self.net = net.eval()
        # crops_to_tensor's output is channels-last in memory already
        self._net = net.inference_copy().to(memory_format=torch.channels_last)
        self.ground_z = finite_float("ground_z", ground_z)
        self.info = dict(info or {})
        self._warned_flat = False
        try:
            recorded = json.loads(self.info.get("train_config", "{}"))
        except (TypeError, ValueError):
            recorded = {}
        self._trained_on_ground = isinstance(recorded, dict) and bool(
            recorded.get("true_ground_rows")
        )

    @classmethod
    def from_file(cls, path: str | Path, ground_z: float = 0.0) -> DepthRefiner:
        """Load a file written by :func:`save_refiner` (``fusionmot train-refiner``).

        Raises
        ------
        FileNotFoundError
            If ``path`` does not exist (the message says how to train one).
        ValueError
            If it is not a refiner weights file.
        """
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(
                f"depth refiner weights not found: {path}; train them with "
                "`fusionmot train-refiner --out runs/refine` and load runs/refine/best.pt"
            )
        try:
            payload = torch.load(path, map_location="cpu", weights_only=True)
        except Exception as err:  # torch raises several types for corrupt files
            raise ValueError(f"{path} is not a readable torch file: {err}") from err
        if isinstance(payload, dict) and "weights" in payload and "format" not in payload:
            payload = payload["weights"]  # a training checkpoint embeds the weights
        if not isinstance(payload, dict) or payload.get("format") != REFINER_FORMAT:
            raise ValueError(f"{path} is not a fusionmot depth refiner file ({REFINER_FORMAT})")
        try:
            rc = payload["refine_config"]
            net = RefineNet(
                RefineConfig(
                    channels=tuple(int(c) for c in rc["channels"]),  # type: ignore[arg-type]
                    hidden=int(rc["hidden"]),
                    num_classes=int(rc["num_classes"]),
                    crop_shape=tuple(int(n) for n in rc["crop_shape"]),  # type: ignore[arg-type]
                    window=tuple(float(m) for m in rc["window"]),  # type: ignore[arg-type]
                )
            )
            net.load_state_dict(payload["state_dict"])
            classes = tuple(payload["classes"])
        except (KeyError, TypeError, ValueError, RuntimeError) as err:
            raise ValueError(f"{path}: malformed depth refiner file ({err!r})") from err
        info = {k: v for k, v in payload.items() if k not in ("state_dict", "refine_config")}
        return cls(net, classes, ground_z, info)

    @classmethod
    def pretrained(cls, ground_rows: bool = False) -> DepthRefiner:
        """The weights shipped with the package (trained on rendered scenes only).

        ``ground_rows=True`` loads the refiner trained on row heights above each scene's
        true ground, for use with a known ground (``MonoDetector.detect(..., ground=)``),
        where it beats the default refiner. Without a ground it is far worse on a rise or dip,
        and warns when called without one (``docs/camera.md#ground_rows``).
        """
        return cls.from_file(GROUND_REFINER_PATH if ground_rows else REFINER_PATH)

    @property
    def trained_on_ground(self) -> bool:
        """Whether these weights were trained on true-ground row heights (they then expect
        ``ground=``), as their recorded ``train_config`` says."""
        return self._trained_on_ground

    def predict(
        self,
        image: np.ndarray,
        calib: CameraCalib,
        uv: np.ndarray,
        z: np.ndarray,
        cls: np.ndarray,
        pyramid: Sequence[np.ndarray] | None = None,
        ground: GroundModel | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(mu, b)``, each ``(N,)``: Laplacian of ``log(z_true / z)`` for each detection.

        ``uv`` ``(N, 2)`` are the projected centres in ``image`` pixels, ``z`` ``(N,)`` the
        camera depths [m] and ``cls`` ``(N,)`` the class ids; ``ground`` as for
        :func:`extract_crops` (default: flat, at ``ground_z``).
        """
        rc = self.net.config
        crops, heights = extract_crops(
            image, calib, uv, z, self.ground_z, rc.crop_shape, rc.window, pyramid, ground
        )
        with torch.inference_mode():
            out = self._net(
                crops_to_tensor(crops, heights),
                torch.from_numpy(np.asarray(cls, dtype=np.int64)),
                torch.from_numpy(np.log(np.asarray(z, dtype=np.float32))),
            ).double().numpy()
        return out[:, 0], np.exp(np.clip(out[:, 1], *LOG_SCALE_RANGE))

    def refine(
        self,
        dec: Decoded,
        image: np.ndarray,
        calib: CameraCalib,
        ground: GroundModel | None = None,
    ) -> Decoded:
        """A copy of ``dec`` with refined depths (``centre`` moved along its ray) and
        ``depth_sigma`` (``sqrt(2) b z``).

        ``ground`` is the ground's height under the crops (see :func:`extract_crops`); the
        default is a flat ground at ``ground_z``. The shipped refiner was trained on flat
        row heights, also in its hilly training scenes, and still gains from a true ground
        (``docs/camera.md#ground``).

        ``dec`` is in the camera frame of ``calib`` (as :meth:`MonoDetector.detect_camera`
        returns it); ``image`` is the image it was detected in. Detections behind the camera
        or with a non-finite centre are left as they are, and so is a detection whose
        prediction is not finite. A correction is clipped to ``|mu| <=``
        :data:`MAX_LOG_CORRECTION`.
        """
        if len(dec) == 0:
            return dec
        if ground is None and self.trained_on_ground and not self._warned_flat:
            self._warned_flat = True
            logger.warning(
                "this depth refiner was trained on row heights above the true ground "
                "(true_ground_rows); without ground= it reads a flat ground, and its depths "
                "on a rise or dip are far off"
            )
        centre = np.array(dec.centre, dtype=float)
        ok = np.all(np.isfinite(centre), axis=1) & (centre[:, 2] > 0.1)
        if not ok.any():
            return dec
        uv = np.array([project_centre(calib.P, c) for c in centre[ok]])
        z = centre[ok, 2]
        mu, b = self.predict(image, calib, uv, z, dec.cls[ok], ground=ground)
        good = np.isfinite(mu) & np.isfinite(b)
        z_new = z * np.exp(np.clip(np.where(good, mu, 0.0), -MAX_LOG_CORRECTION,
                                   MAX_LOG_CORRECTION))  # fmt: skip
        idx = np.flatnonzero(ok)[good]
        centre[idx] = backproject(calib.P, uv[good, 0], uv[good, 1], z_new[good])
        sigma = np.array(dec.depth_sigma, dtype=float)
        sigma[idx] = math.sqrt(2.0) * b[good] * z_new[good]
        return replace(dec, centre=centre, depth_sigma=sigma)
