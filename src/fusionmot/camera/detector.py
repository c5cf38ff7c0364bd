"""`MonoDetector`: image + calibration in, ego-frame :class:`CameraMeasurement` out.

Pipeline of :meth:`MonoDetector.detect`:

1. **Focal normalisation.** The image is resized by ``s = f_net / f_x`` so the network always
   sees the focal length it was trained at (``f_net``, stored with the weights): depth learned
   from apparent size and image row then transfers to other cameras. ``P`` is scaled with it
   and the image is zero-padded (bottom/right) to a multiple of 32.
2. **Network** (:class:`~fusionmot.camera.model.MonoNet`) and **decoding**
   (:func:`~fusionmot.camera.targets.decode`) give camera-frame centres, sizes, ``ry`` and a
   depth standard deviation ``sigma_z``.
3. **Ego frame.** Centres go through ``T_ego_cam``; the heading vector ``(cos ry, 0, -sin ry)``
   is rotated into the ego frame and ``psi = atan2(h_y, h_x)``.
4. **Covariance** of ``(x, y, psi)``: along the viewing ray ``sigma_z`` (scaled by the ray
   length), across it ``sigma_lat = z sigma_px / f_net``, so in the ego ground plane
   ``Sigma_xy = sigma_r^2 r r^T + sigma_lat^2 n n^T`` (``r`` the unit bearing, ``n`` its normal),
   and ``sigma_psi^2 = psi_std[class]^2 + axis_sigma^2``: a per-class floor plus the spread
   of the detection's regressed heading axis (its length shrinks where the network hedges;
   see :class:`~fusionmot.camera.targets.Decoded`).

With ``DetectorConfig.refine_depth``, a second stage (:class:`~fusionmot.camera.refine.
DepthRefiner`) corrects each detection's depth from a crop of the image at its own resolution
between steps 2 and 3.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np
import torch

from .._validate import bool_flag, positive_float, prob_float
from ..classes import CLASS_NAMES
from ..geometry import CameraCalib
from ..types import CameraMeasurement
from .model import ModelConfig, MonoNet
from .preprocess import IMAGE_MEAN, IMAGE_STD, MAX_INPUT_SIDE, prepare_image
from .refine import DepthRefiner, GroundModel
from .targets import STRIDE, Decoded, affine_projection, decode, merge_flipped, ray_channels

__all__ = [
    "CameraDetector",
    "DetectorConfig",
    "MonoDetector",
    "WEIGHTS_PATH",
    "IMAGE_MEAN",
    "IMAGE_STD",
    "MAX_INPUT_SIDE",
    "native_bfloat16",
    "prepare_image",
    "save_weights",
    "weights_payload",
]

logger = logging.getLogger(__name__)

#: The weights shipped with the package (how they were made: ``docs/camera.md#the-model-card``).
WEIGHTS_PATH = Path(__file__).resolve().parent / "weights" / "mono_sim.pt"
WEIGHTS_FORMAT = "fusionmot-mono-v1"

_HOW_TO_TRAIN = (
    "train one with `fusionmot train-detector --out runs/mono` (rendered scenes; add "
    "`--kitti /path/to/kitti/object/training` for real images), then load "
    "`runs/mono/best.pt` with MonoDetector.from_checkpoint()"
)


@runtime_checkable
class CameraDetector(Protocol):
    """Anything that turns a camera frame into ego-frame camera measurements.

    :class:`MonoDetector` is one; a wrapper around KITTI detection files or another network
    is another. ``image`` is (H, W, 3) uint8 RGB matching ``calib``'s size.
    """

    def detect(self, image: np.ndarray, calib: CameraCalib) -> list[CameraMeasurement]:
        """Detect road users; positions, heading and covariance in the ego frame."""
        ...


_FALLBACK_PSI_STD = 0.5
"""Heading std [rad] of a class that ``DetectorConfig.psi_std`` leaves out."""


#: ``DetectorConfig.precision`` (and ``TrainConfig.precision``, the CLIs' ``--precision``) ->
#: the torch type of the network's backbone and neck.
_PRECISIONS = {"float32": torch.float32, "bfloat16": torch.bfloat16}

#: ``DetectorConfig.backend``: what runs the network.
BACKENDS = ("torch", "onnx")


def native_bfloat16() -> bool:
    """Whether this CPU has native bfloat16 arithmetic (AMX or AVX512-BF16).

    Asks torch (``torch.cpu._is_amx_tile_supported`` / ``_is_avx512_bf16_supported``,
    private functions: ``False`` wherever they are missing or fail). oneDNN also runs
    bfloat16 on plain AVX512 and on AVX2, but emulated, several times slower than float32
    (``docs/camera.md#native_bfloat16``); :class:`MonoDetector` warns then.
    """
    try:
        return bool(torch.cpu._is_amx_tile_supported() or torch.cpu._is_avx512_bf16_supported())
    except (AttributeError, RuntimeError):
        return False


def _default_psi_std() -> dict[str, float]:
    return {"car": 0.08, "pedestrian": 0.6, "cyclist": 0.25}


@dataclass(frozen=True)
class DetectorConfig:
    """Decoding and output options of :class:`MonoDetector`.

    Attributes
    ----------
    threshold : float
        Minimum heatmap score of a detection, in [0, 1].
    top_k : int
        Maximum number of heatmap peaks decoded per image.
    max_range : float
        Detections farther than this (ego-plane distance) are dropped [m].
    pixel_std : float
        Standard deviation of the centre's image position in network-input pixels, for the
        lateral part of the covariance.
    min_depth_std : float
        Floor on the depth standard deviation [m].
    psi_std : mapping of str to float
        Heading standard deviation per class of a confident detection [rad]; each
        detection's heading variance is ``psi_std^2 + axis_sigma^2``, where ``axis_sigma``
        is the spread of its regressed heading axis (see
        :class:`~fusionmot.camera.targets.Decoded`). A class left out gets 0.5 rad; a name
        that is neither a class of the model nor a built-in class is refused by
        :class:`MonoDetector`.
    flip_test : bool
        Also run the network on the mirror image and average the two outputs
        (:func:`~fusionmot.camera.targets.merge_flipped`; one batch of two; the mirror pass
        fades out near the image's right edge, where it sees the padding). Off by default: it
        costs about 1.7 times the inference time for a lower heading error
        (``docs/camera.md#flip_test``).
    precision : {"float32", "bfloat16"}
        Number type of the network's backbone and neck (:meth:`~fusionmot.camera.model.
        MonoNet.inference_copy`; the head and the decoding stay float32). ``"bfloat16"``
        is for CPUs with native bfloat16 (AMX or AVX512-BF16, see :func:`native_bfloat16`),
        where it is faster with about the same accuracy (``docs/camera.md#precision``). Off by
        default: float32 is what every published figure was measured with and what the demo's
        calibration assumes; bfloat16 detections differ from it by centimetres, and without
        native support bfloat16 is slower than float32 (a warning is logged).
    backend : {"torch", "onnx"}
        What runs the network (pre-processing, decoding and the depth refiner are the same
        code for both). ``"torch"``: torch, eager (the inference copy, :meth:`~fusionmot.
        camera.model.MonoNet.inference_copy`). ``"onnx"``: ONNX Runtime's CPU provider on
        the same float32 network exported once per set of weights into a file cache
        (:mod:`fusionmot.camera.onnx_backend`; needs the ``onnx`` extra, float32 only),
        with as many intra-op threads as ``torch.get_num_threads()`` when the detector
        builds it. Faster on one core, outputs equal to torch's to about 1e-5
        (``docs/camera.md#backends-torch-or-onnx-runtime``). Torch stays the default: it
        needs no extra package, and it is what every published figure was measured with.
    refine_depth : bool
        Correct each detection's depth with the second stage, :class:`~fusionmot.camera.
        refine.DepthRefiner`, which looks at a crop of the image at its own resolution (the
        first stage sees a KITTI frame at half resolution); the ray, class, size and heading
        are kept, and the depth standard deviation becomes the refiner's. Needs a refiner
        (:meth:`MonoDetector.pretrained` loads the shipped one). It about halves the
        position error and raises car recall, at about 0.7 ms per detection
        (``docs/camera.md#refine_depth``). Off by default: every earlier figure was measured
        without it, and the demo's fused tracker did worse with it
        (``docs/decisions.md#cnn_refine_depth``).
    """

    threshold: float = 0.3
    top_k: int = 50
    max_range: float = 80.0
    pixel_std: float = 1.0
    min_depth_std: float = 0.1
    psi_std: dict[str, float] = field(default_factory=_default_psi_std)
    flip_test: bool = False
    precision: str = "float32"
    refine_depth: bool = False
    backend: str = "torch"

    def __post_init__(self) -> None:
        prob_float("DetectorConfig.threshold", self.threshold)
        bool_flag("DetectorConfig.flip_test", self.flip_test)
        bool_flag("DetectorConfig.refine_depth", self.refine_depth)
        if not isinstance(self.precision, str) or self.precision not in _PRECISIONS:
            raise ValueError(
                f"DetectorConfig.precision must be one of {sorted(_PRECISIONS)}, "
                f"got {self.precision!r}"
            )
        if not isinstance(self.backend, str) or self.backend not in BACKENDS:
            raise ValueError(
                f"DetectorConfig.backend must be one of {list(BACKENDS)}, got {self.backend!r}"
            )
        if self.backend == "onnx" and self.precision != "float32":
            raise ValueError(
                "DetectorConfig.backend = 'onnx' runs the network in float32 only, got "
                f"precision = {self.precision!r}"
            )
        if isinstance(self.top_k, bool) or not isinstance(self.top_k, int) or self.top_k < 1:
            raise ValueError(f"DetectorConfig.top_k must be a positive int, got {self.top_k!r}")
        positive_float("DetectorConfig.max_range", self.max_range)
        positive_float("DetectorConfig.pixel_std", self.pixel_std)
        positive_float("DetectorConfig.min_depth_std", self.min_depth_std)
        if not isinstance(self.psi_std, Mapping):
            raise ValueError(
                f"DetectorConfig.psi_std must be a mapping class -> std [rad], got {self.psi_std!r}"
            )
        for name, value in self.psi_std.items():
            positive_float(f"DetectorConfig.psi_std[{name!r}]", value)


def weights_payload(model: MonoNet, meta: Mapping[str, Any]) -> dict[str, Any]:
    """The content of a detector weights file: format, model config, a copy of the state and
    ``meta`` (``classes``, ``dim_means``, ``f_net``, what trained it)."""
    return {
        "format": WEIGHTS_FORMAT,
        "model_config": asdict(model.config),
        "state_dict": {k: v.detach().clone() for k, v in model.state_dict().items()},
        **dict(meta),
    }


def save_weights(path: str | Path, model: MonoNet, meta: Mapping[str, Any]) -> Path:
    """Write a small, self-describing weights file (:func:`weights_payload`)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save(weights_payload(model, meta), path)
    return path


def co_located_scores(
    dec: Decoded, classes: Sequence[str]
) -> list[tuple[tuple[str, float], ...]]:
    """For each detection, the best score of every other class peaking at the same place.

    The peak search runs per class (CenterNet's 3x3 max-pooling of each heatmap), so one
    object can come out as, say, a cyclist and a pedestrian at the same heatmap cell. The two
    read the same cell's regression, so they have the same image position ``uv``: they are
    one object that the network could not classify, not two. Each detection keeps its own
    class and score, and lists the others in
    :attr:`~fusionmot.types.CameraMeasurement.other_scores`, so a track that takes either
    one hears both classes. With the shipped CNN, nearly all such twins are far pedestrian /
    cyclist pairs (``docs/camera.md#co_located_scores``).

    Parameters
    ----------
    dec : Decoded
        Detections of one image.
    classes : sequence of str
        Class names in heatmap-channel order.

    Returns
    -------
    list of tuple of (str, float)
        Per detection, ``(class, score)`` of the other classes at its ``uv`` (to 1e-3 px).
    """
    out: list[tuple[tuple[str, float], ...]] = []
    if len(dec) == 0:
        return out
    key = np.round(np.asarray(dec.uv, dtype=float), 3)
    cls = np.asarray(dec.cls)
    twins = np.all(key[:, None] == key[None], axis=2) & (cls[:, None] != cls[None])  # (N, N)
    for k in range(len(dec)):
        best: dict[str, float] = {}
        if not twins[k].any():
            out.append(())
            continue
        for j in np.flatnonzero(twins[k]):
            name = classes[int(dec.cls[j])]
            best[name] = max(best.get(name, 0.0), float(np.clip(dec.score[j], 0.0, 1.0)))
        out.append(tuple(best.items()))
    return out


class MonoDetector:
    """The monocular 3D detector.

    Parameters
    ----------
    model : MonoNet
        The network (put in eval mode here). Detection runs a copy made here with its
        BatchNorm folded in (:meth:`MonoNet.inference_copy`, faster,
        ``docs/camera.md#inference_copy``), or that copy exported to ONNX Runtime
        (``DetectorConfig.backend = "onnx"``), so later changes of ``model`` are not seen:
        build a new detector.
    classes : sequence of str
        Class names in heatmap-channel order.
    dim_means : mapping of str to (l, w, h)
        Class mean sizes the network's size residuals refer to [m].
    f_net : float
        Focal length the network was trained at [px].
    config : DetectorConfig, optional

    Examples
    --------
    >>> detector = MonoDetector.pretrained()                     # doctest: +SKIP
    >>> measurements = detector.detect(image, calib)             # doctest: +SKIP
    """

    def __init__(
        self,
        model: MonoNet,
        classes: tuple[str, ...] | list[str],
        dim_means: Mapping[str, tuple[float, float, float]],
        f_net: float,
        config: DetectorConfig | None = None,
        info: Mapping[str, Any] | None = None,
        refiner: DepthRefiner | None = None,
    ) -> None:
        self.model = model.eval()
        self.classes = tuple(classes)
        if len(self.classes) != model.layout.num_classes:
            raise ValueError(
                f"classes {self.classes} do not match the model's {model.layout.num_classes} "
                "heatmap channels"
            )
        missing = [c for c in self.classes if c not in dim_means]
        if missing:
            raise ValueError(f"dim_means is missing classes {missing}")
        self.dim_means = {c: tuple(float(v) for v in dim_means[c]) for c in self.classes}
        self._dim_array = np.array([self.dim_means[c] for c in self.classes])
        self.f_net = positive_float("f_net", f_net)
        self.config = DetectorConfig() if config is None else config
        if not isinstance(self.config, DetectorConfig):
            raise ValueError(f"config must be a DetectorConfig, got {self.config!r}")
        # a misspelt class silently fell back to the default std; the built-in classes may be
        # absent from a model (the default config names all three)
        unknown = sorted(set(self.config.psi_std) - set(self.classes) - set(CLASS_NAMES))
        if unknown:
            raise ValueError(
                f"DetectorConfig.psi_std has classes {unknown} that the model does not detect "
                f"({self.classes})"
            )
        self.info = dict(info or {})
        if refiner is not None and tuple(refiner.classes) != self.classes:
            raise ValueError(
                f"the depth refiner's classes {tuple(refiner.classes)} differ from the "
                f"detector's {self.classes}"
            )
        self.refiner = refiner
        self._check_refiner()
        self._build_net()

    def _check_refiner(self) -> None:
        if self.config.refine_depth and self.refiner is None:
            raise ValueError(
                "DetectorConfig.refine_depth = True needs a depth refiner: pass "
                "refiner=DepthRefiner.from_file(path) (MonoDetector.pretrained() loads the "
                "shipped one)"
            )

    def _build_net(self) -> None:
        """The network that ``forward`` runs: the inference copy of ``self.model`` at
        ``self.config.precision``, or its ONNX Runtime session (``config.backend``)."""
        precision, backend = self.config.precision, self.config.backend
        if backend == "onnx":
            from .onnx_backend import onnx_network

            self._net: Any = onnx_network(self.model, torch.get_num_threads())
        else:
            self._net = self.model.inference_copy(_PRECISIONS[precision])
        self._net_precision = precision
        self._net_backend = backend
        if precision == "bfloat16" and not native_bfloat16():
            logger.warning(
                "DetectorConfig.precision = 'bfloat16', but this CPU has no native bfloat16 "
                "(AMX or AVX512-BF16): the network will run slower than with 'float32'"
            )

    # ---------------------------------------------------------------- loading

    @classmethod
    def from_checkpoint(
        cls,
        path: str | Path,
        config: DetectorConfig | None = None,
        refiner: DepthRefiner | None = None,
    ) -> MonoDetector:
        """Load a weights file written by ``fusionmot train-detector`` (``best.pt``/``last.pt``).

        Raises
        ------
        FileNotFoundError
            If ``path`` does not exist; the message says how to train a model.
        ValueError
            If the file is not a fusionmot detector checkpoint.
        """
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"detector checkpoint not found: {path}; {_HOW_TO_TRAIN}")
        try:
            payload = torch.load(path, map_location="cpu", weights_only=True)
        except Exception as err:  # torch raises several types for corrupt files
            raise ValueError(f"{path} is not a readable torch checkpoint: {err}") from err
        if isinstance(payload, dict) and "weights" in payload and "format" not in payload:
            payload = payload["weights"]  # a training checkpoint (last.pt) embeds the weights
        if not isinstance(payload, dict) or payload.get("format") != WEIGHTS_FORMAT:
            raise ValueError(f"{path} is not a fusionmot detector checkpoint ({WEIGHTS_FORMAT})")
        mc = payload["model_config"]
        model = MonoNet(
            ModelConfig(
                channels=tuple(mc["channels"]),
                neck=int(mc["neck"]),
                head=int(mc["head"]),
                num_classes=int(mc["num_classes"]),
                separate_rot=bool(mc.get("separate_rot", False)),
            )
        )
        model.load_state_dict(payload["state_dict"])
        info = {k: v for k, v in payload.items() if k not in ("state_dict", "model_config")}
        return cls(
            model,
            classes=tuple(payload["classes"]),
            dim_means={k: tuple(v) for k, v in payload["dim_means"].items()},
            f_net=float(payload["f_net"]),
            config=config,
            info=info,
            refiner=refiner,
        )

    @classmethod
    def pretrained(
        cls, config: DetectorConfig | None = None, ground_rows: bool = False
    ) -> MonoDetector:
        """The weights shipped with the package (trained on rendered scenes only), with the
        shipped depth refiner (:meth:`DepthRefiner.pretrained
        <fusionmot.camera.refine.DepthRefiner.pretrained>`; ``ground_rows=True``: the one
        trained for a known ground, to be used with ``detect(..., ground=)``)."""
        if not WEIGHTS_PATH.is_file():
            raise FileNotFoundError(
                f"the shipped detector weights are missing ({WEIGHTS_PATH}); reinstall "
                f"fusionmot or {_HOW_TO_TRAIN}"
            )
        return cls.from_checkpoint(WEIGHTS_PATH, config, DepthRefiner.pretrained(ground_rows))

    def export_onnx(self, path: str | Path) -> Path:
        """Write this detector's network as an ONNX file (float32, BatchNorm folded; inputs
        ``image`` ``(B, H, W, 3)`` normalised channels-last and ``rays`` ``(B, 2, H / 4, W /
        4)``, output ``out``; see :mod:`fusionmot.camera.onnx_backend`), for ONNX Runtime or
        another ONNX engine. ``backend="onnx"`` does this itself, into its cache.

        Raises
        ------
        ImportError
            If ``onnx`` or ``onnxscript`` is missing (the ``onnx`` extra).
        """
        from .onnx_backend import export_onnx

        return export_onnx(self.model, path)

    # ---------------------------------------------------------------- inference

    @staticmethod
    def _check(image: np.ndarray, calib: CameraCalib) -> None:
        if not isinstance(calib, CameraCalib):
            raise ValueError(f"calib must be a CameraCalib, got {type(calib).__name__}")
        if not isinstance(image, np.ndarray):
            raise ValueError(f"image must be a numpy array, got {type(image).__name__}")
        if image.ndim != 3 or image.shape[2] != 3:
            raise ValueError(f"image must have shape (H, W, 3) (RGB), got {image.shape}")
        if image.dtype != np.uint8:
            raise ValueError(f"image must have dtype uint8, got {image.dtype}")
        if image.shape[:2] != (calib.height, calib.width):
            raise ValueError(
                f"image shape {image.shape[:2]} does not match calib (height, width) = "
                f"({calib.height}, {calib.width})"
            )

    def forward(self, image: np.ndarray, P: np.ndarray) -> tuple[torch.Tensor, np.ndarray]:
        """Raw network output ``(total, H/4, W/4)`` for an RGB image and the network-input ``P``
        (with ``config.flip_test``, merged with the mirror image's by :func:`merge_flipped`)."""
        chw, P_net = prepare_image(image, P, self.f_net)
        h, w = chw.shape[1] // STRIDE, chw.shape[2] // STRIDE
        rays = ray_channels(P_net, h, w)
        hwc = chw.transpose(1, 2, 0)  # channels last, as the network reads it
        batch, ray_batch = hwc[None], rays[None]
        if self.config.flip_test:
            # the mirrored padded input, seen through the mirrored world's projection
            P_flip = affine_projection(P_net, flip_width=float(chw.shape[2]))
            batch = np.stack([hwc, hwc[:, ::-1]])
            ray_batch = np.stack([rays, ray_channels(P_flip, h, w)])
        cfg = self.config
        if (self._net_precision, self._net_backend) != (cfg.precision, cfg.backend):
            self._build_net()  # the config was replaced
        with torch.inference_mode():
            if self._net_backend == "onnx":
                out = self._net(batch, ray_batch)
            else:
                image_t = torch.from_numpy(np.ascontiguousarray(batch)).permute(0, 3, 1, 2)
                out = self._net(image_t, torch.from_numpy(ray_batch))
            if len(out) == 1:
                return out[0], P_net
            # the content's width: prepare_image scaled P's first row with it
            content = round(image.shape[1] * float(P_net[0, 0]) / float(P[0, 0]))
            merged = merge_flipped(out[0], out[1], self.model.layout, content)
        return merged, P_net

    def detect_camera(
        self, image: np.ndarray, calib: CameraCalib, ground: GroundModel | None = None
    ) -> Decoded:
        """Detections in the camera frame (see :class:`~fusionmot.camera.targets.Decoded`);
        ``ground`` as for :meth:`detect`."""
        self._check(image, calib)
        self._check_refiner()  # the config may have been replaced
        out, P_net = self.forward(image, calib.P)
        cfg = self.config
        dec = decode(out, P_net, self.model.layout, self._dim_array, cfg.threshold, cfg.top_k)
        if cfg.refine_depth and self.refiner is not None:  # _check_refiner: not None
            dec = self.refiner.refine(dec, image, calib, ground=ground)
        return dec

    def detect(
        self, image: np.ndarray, calib: CameraCalib, ground: GroundModel | None = None
    ) -> list[CameraMeasurement]:
        """Detect cars, pedestrians and cyclists in an (H, W, 3) uint8 RGB image.

        Parameters
        ----------
        image : ndarray, shape (H, W, 3), uint8
        calib : CameraCalib
        ground : callable, optional
            ``ground(x, y) -> z``: the ground's height [m] at ego-frame points, if known (a
            map, or the LiDAR's: :class:`fusionmot.lidar.surface.GroundSurface`). Only the
            depth refiner uses it (``DetectorConfig.refine_depth``), in place of a flat
            ground: on a rise or dip the flat ground misplaces the row where an object
            touches the road, and with it the depth
            (:func:`fusionmot.camera.refine.extract_crops`).

        Returns
        -------
        list of CameraMeasurement
            Ego-frame ``x, y, psi``, lower-case class, score, ``dims = (l, w, h)``, centre
            height ``z``, image ``box2d`` and a 3x3 ``(x, y, psi)`` covariance.

        Raises
        ------
        ValueError
            If ``image`` is not (H, W, 3) uint8 of ``calib``'s size.
        """
        dec = self.detect_camera(image, calib, ground)
        return self.to_measurements(dec, calib)

    def to_measurements(self, dec: Decoded, calib: CameraCalib) -> list[CameraMeasurement]:
        """Convert camera-frame detections to ego-frame measurements (steps 3 and 4).

        The geometry is done for all detections at once (one projection of all the boxes'
        corners): per detection only the :class:`~fusionmot.types.CameraMeasurement` is made.
        """
        cfg = self.config
        out: list[CameraMeasurement] = []
        if len(dec) == 0:
            return out
        R = calib.T_ego_cam[:3, :3]
        centres = calib.cam_to_ego(dec.centre)
        cam_origin = calib.T_ego_cam[:3, 3]
        dx, dy = centres[:, 0] - cam_origin[0], centres[:, 1] - cam_origin[1]
        with np.errstate(invalid="ignore"):  # non-finite centres are dropped just below
            too_far = np.hypot(dx, dy) > cfg.max_range
        kept = np.flatnonzero(~too_far & np.all(np.isfinite(centres), axis=1))
        if len(kept) == 0:
            return out
        others = co_located_scores(dec, self.classes)
        centres, dx, dy = centres[kept], dx[kept], dy[kept]
        # heading: the camera-frame vector (cos ry, 0, -sin ry) rotated into the ego frame
        ry = dec.ry[kept]
        h_ego = np.cos(ry)[:, None] * R[:, 0] - np.sin(ry)[:, None] * R[:, 2]
        psi = np.arctan2(h_ego[:, 1], h_ego[:, 0])
        # covariance: along the ray (depth) and across it (pixel noise)
        centre_cam = dec.centre[kept]
        zc = centre_cam[:, 2]
        ray_len = np.linalg.norm(centre_cam, axis=1) / np.maximum(zc, 1e-6)
        sigma_r = np.maximum(dec.depth_sigma[kept], cfg.min_depth_std) * ray_len
        sigma_l = zc * cfg.pixel_std / self.f_net
        bearing = np.arctan2(dy, dx)
        r = np.stack([np.cos(bearing), np.sin(bearing)], axis=1)
        n = np.stack([-r[:, 1], r[:, 0]], axis=1)
        names = [self.classes[int(c)] for c in dec.cls[kept]]
        psi_floor = np.array([cfg.psi_std.get(name, _FALLBACK_PSI_STD) for name in names])
        cov = np.zeros((len(kept), 3, 3))
        cov[:, :2, :2] = (sigma_r**2)[:, None, None] * (r[:, :, None] * r[:, None, :]) + (
            sigma_l**2
        )[:, None, None] * (n[:, :, None] * n[:, None, :])
        cov[:, 2, 2] = psi_floor**2 + dec.axis_sigma[kept] ** 2
        dims = dec.dims[kept]
        boxes = _image_boxes(calib, centres, dims, psi)
        scores = np.clip(dec.score[kept], 0.0, 1.0)
        for i, k in enumerate(kept):
            x, y, z = (float(v) for v in centres[i])
            b2 = boxes[i]
            out.append(
                CameraMeasurement(
                    x=x,
                    y=y,
                    psi=float(psi[i]),
                    cls=names[i],
                    score=float(scores[i]),
                    dims=(float(dims[i, 0]), float(dims[i, 1]), float(dims[i, 2])),
                    z=z,
                    covariance=cov[i].copy(),
                    box2d=None if b2 is None else tuple(float(b) for b in b2),
                    other_scores=others[k],
                )
            )
        return out


#: Corners of a unit footprint, counter-clockwise from front-left (as ``Box3D.footprint``).
_FOOTPRINT = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])


def _image_boxes(
    calib: CameraCalib, centres: np.ndarray, dims: np.ndarray, psi: np.ndarray,
    min_depth: float = 0.1,
) -> list[np.ndarray | None]:
    """:meth:`CameraCalib.box_to_image <fusionmot.geometry.CameraCalib.box_to_image>` of N
    ego-frame boxes (centres ``(N, 3)``, ``(l, w, h)`` ``(N, 3)``, yaw ``(N,)``) with one
    projection of all their corners: ``(x1, y1, x2, y2)`` [px] each, or None (behind the
    camera or outside the image)."""
    half = _FOOTPRINT[None] * (0.5 * dims[:, None, :2])  # (N, 4, 2)
    c, s = np.cos(psi)[:, None], np.sin(psi)[:, None]
    fx = half[..., 0] * c - half[..., 1] * s + centres[:, 0:1]
    fy = half[..., 0] * s + half[..., 1] * c + centres[:, 1:2]
    half_h = 0.5 * dims[:, 2:3]
    z = np.concatenate(
        [np.repeat(centres[:, 2:3] - half_h, 4, 1), np.repeat(centres[:, 2:3] + half_h, 4, 1)],
        axis=1,
    )
    corners = np.stack([np.tile(fx, 2), np.tile(fy, 2), z], axis=-1)  # (N, 8, 3)
    uv, depth = calib.project(corners.reshape(-1, 3))
    uv, depth = uv.reshape(-1, 8, 2), depth.reshape(-1, 8)
    hi = np.array([calib.width - 1, calib.height - 1], dtype=float)
    lo_xy = np.clip(uv.min(axis=1), 0, hi)
    hi_xy = np.clip(uv.max(axis=1), 0, hi)
    valid = (
        np.all(depth >= min_depth, axis=1)
        & (hi_xy[:, 0] - lo_xy[:, 0] >= 1.0)
        & (hi_xy[:, 1] - lo_xy[:, 1] >= 1.0)
    )
    return [
        np.concatenate([lo_xy[i], hi_xy[i]]) if valid[i] else None for i in range(len(psi))
    ]
