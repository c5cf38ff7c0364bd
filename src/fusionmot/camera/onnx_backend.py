"""The detector network on ONNX Runtime: export, a file cache, inference.

``DetectorConfig(backend="onnx")`` runs :class:`~fusionmot.camera.model.MonoNet` through
ONNX Runtime's CPU execution provider instead of torch. The network is the float32
inference copy (:meth:`~fusionmot.camera.model.MonoNet.inference_copy`, BatchNorm folded)
exported with ``torch.onnx.export`` (the ``torch.export``-based exporter), with the image
taken channels-last, ``(B, H, W, 3)``, as :func:`~fusionmot.camera.preprocess.prepare_image`
lays it out, and the ray channels ``(B, 2, H / 4, W / 4)``; the output is the network's
``(B, total, H / 4, W / 4)``. Batch, height and width are dynamic (height and width
multiples of 32), so one file serves every camera and the flip test's batch of two.

Why a file cache: the export takes 4-10 s on one core (tracing the network with
``torch.export``), too long to repeat at every start, and nothing may be fetched from the
network at run time. :func:`cached_onnx` writes the file once per set of weights under
:func:`cache_dir` (named by :func:`model_key`, a hash of the weights, the model config, the
torch version and :data:`EXPORT_RECIPE`), so a new checkpoint, a new torch or a changed
recipe gets a new file and a stale one is never read. The file is written to a temporary
name and renamed, so two processes exporting at once do not see each other's half file.

Needs the ``onnx`` extra (``onnxruntime``, and ``onnx`` + ``onnxscript`` for the export).
"""

from __future__ import annotations

import hashlib
import logging
import os
import tempfile
import warnings
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from .model import STRIDE, MonoNet
from .preprocess import MAX_INPUT_SIDE

__all__ = [
    "EXPORT_RECIPE",
    "OnnxNet",
    "cache_dir",
    "cached_onnx",
    "export_onnx",
    "model_key",
    "onnx_network",
    "require_onnxruntime",
]

logger = logging.getLogger(__name__)

#: Version of the export recipe (input layout, names, exporter options): part of
#: :func:`model_key`, so a change here makes every cached file stale.
EXPORT_RECIPE = 1

_ENV_CACHE = "FUSIONMOT_CACHE_DIR"
_INSTALL = "pip install 'fusionmot[onnx]'"


def require_onnxruntime() -> Any:
    """Import ``onnxruntime``, or raise an ``ImportError`` that says how to install it."""
    try:
        import onnxruntime
    except ImportError as exc:
        raise ImportError(f"DetectorConfig(backend='onnx') needs onnxruntime: {_INSTALL}") from exc
    return onnxruntime


def cache_dir() -> Path:
    """Folder of the exported networks: ``$FUSIONMOT_CACHE_DIR/onnx`` if that variable is set,
    else ``$XDG_CACHE_HOME/fusionmot/onnx`` (``~/.cache/fusionmot/onnx``)."""
    root = os.environ.get(_ENV_CACHE)
    if root:
        return Path(root).expanduser() / "onnx"
    xdg = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(xdg).expanduser() / "fusionmot" / "onnx"


def model_key(model: MonoNet) -> str:
    """SHA-256 (hex) of what the exported file depends on: :data:`EXPORT_RECIPE`, the torch
    version, the model config and every tensor of the state dict (name, type, shape, bytes)."""
    h = hashlib.sha256()
    h.update(f"recipe={EXPORT_RECIPE};torch={torch.__version__};".encode())
    h.update(repr(sorted(asdict(model.config).items())).encode())
    for name, tensor in model.state_dict().items():
        t = tensor.detach().cpu().contiguous()
        h.update(f";{name}:{t.dtype}:{tuple(t.shape)}:".encode())
        h.update(t.reshape(-1).view(torch.uint8).numpy().tobytes())
    return h.hexdigest()


class _ChannelsLastInput(nn.Module):
    """``net`` fed a channels-last ``(B, H, W, 3)`` image (the layout ``prepare_image`` makes:
    no copy on the way in; ONNX Runtime reorders it for its convolutions in one pass)."""

    def __init__(self, net: MonoNet) -> None:
        super().__init__()
        self.net = net

    def forward(self, image: torch.Tensor, rays: torch.Tensor) -> torch.Tensor:
        return self.net(image.permute(0, 3, 1, 2), rays)


def export_onnx(model: MonoNet, path: str | Path) -> Path:
    """Export ``model``'s float32 inference copy to an ONNX file (module docstring).

    Parameters
    ----------
    model : MonoNet
        The network (its BatchNorm is folded in a copy; ``model`` is not changed).
    path : str or Path
        Output file; its folder is created. Written to a temporary name, then renamed.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    ImportError
        If ``onnx`` or ``onnxscript`` (the exporter's dependencies) is missing.
    """
    for module in ("onnx", "onnxscript"):
        try:
            __import__(module)
        except ImportError as exc:
            raise ImportError(f"exporting the detector to ONNX needs {module}: {_INSTALL}") from exc
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    net = model.inference_copy(torch.float32).to(memory_format=torch.contiguous_format)
    wrapper = _ChannelsLastInput(net).eval()
    # batch 2 in the example: torch.export specialises dimensions of size 1
    side = MAX_INPUT_SIDE // 32
    batch = torch.export.Dim("batch", min=1, max=64)
    rows = torch.export.Dim("rows", min=1, max=side)
    cols = torch.export.Dim("cols", min=1, max=side)
    q = 32 // STRIDE
    example = (torch.zeros(2, 64, 96, 3), torch.zeros(2, 2, 64 // STRIDE, 96 // STRIDE))
    shapes = ({0: batch, 1: 32 * rows, 2: 32 * cols}, {0: batch, 2: q * rows, 3: q * cols})
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    os.close(fd)
    onnx_logger = logging.getLogger("torch.onnx")
    level = onnx_logger.level
    try:
        # the exporter logs and warns about things that do not concern this network
        # (torchvision operators it skips, renamed dynamic axes)
        onnx_logger.setLevel(logging.ERROR)
        with warnings.catch_warnings(), torch.no_grad():
            warnings.simplefilter("ignore")
            program = torch.onnx.export(
                wrapper, example, input_names=["image", "rays"], output_names=["out"],
                dynamic_shapes=shapes, dynamo=True, optimize=True, verbose=False,
            )  # fmt: skip
            program.save(tmp)
        os.chmod(tmp, 0o644)  # mkstemp makes it private; the cache may be shared
        os.replace(tmp, path)
    finally:
        onnx_logger.setLevel(level)
        if os.path.exists(tmp):
            os.remove(tmp)
    return path


def cached_onnx(model: MonoNet, directory: str | Path | None = None) -> Path:
    """The ONNX file of ``model`` in ``directory`` (default :func:`cache_dir`), exported by
    :func:`export_onnx` if it is not there yet."""
    folder = cache_dir() if directory is None else Path(directory)
    path = folder / f"mononet-{model_key(model)[:24]}.onnx"
    if path.is_file():
        return path
    logger.info("exporting the detector network to %s (once per set of weights)", path)
    try:
        return export_onnx(model, path)
    except OSError as err:
        if directory is not None:
            raise
        # a read-only home: export for this process only
        fallback = Path(tempfile.mkdtemp(prefix="fusionmot-onnx-")) / path.name
        logger.warning(
            "cannot write the ONNX cache %s (%s; set %s to a writable folder): exporting to %s",
            folder, err, _ENV_CACHE, fallback,
        )  # fmt: skip
        return export_onnx(model, fallback)


class OnnxNet:
    """An ONNX Runtime session of an exported network (:func:`export_onnx`).

    Parameters
    ----------
    path : str or Path
        The ONNX file.
    threads : int
        Intra-op threads of the session (one: no thread pool); inter-op parallelism is off.
    """

    def __init__(self, path: str | Path, threads: int = 1) -> None:
        ort = require_onnxruntime()
        if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
            raise ValueError(f"threads must be a positive int, got {threads!r}")
        options = ort.SessionOptions()
        options.intra_op_num_threads = threads
        options.inter_op_num_threads = 1
        options.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        options.log_severity_level = 3  # errors only
        self.path = Path(path)
        self.threads = threads
        self.session = ort.InferenceSession(
            str(self.path), options, providers=["CPUExecutionProvider"]
        )

    def __call__(self, image: np.ndarray, rays: np.ndarray) -> torch.Tensor:
        """Raw outputs ``(B, total, H / 4, W / 4)`` for a normalised channels-last image
        ``(B, H, W, 3)`` and its ray channels ``(B, 2, H / 4, W / 4)`` (float32)."""
        feeds = {
            "image": np.ascontiguousarray(image, dtype=np.float32),
            "rays": np.ascontiguousarray(rays, dtype=np.float32),
        }
        return torch.from_numpy(self.session.run(None, feeds)[0])


def onnx_network(model: MonoNet, threads: int, directory: str | Path | None = None) -> OnnxNet:
    """:class:`OnnxNet` of ``model``'s cached file (:func:`cached_onnx`); a cached file that
    ONNX Runtime cannot load (truncated, say) is exported again, once."""
    require_onnxruntime()
    path = cached_onnx(model, directory)
    try:
        return OnnxNet(path, threads)
    except Exception as err:  # onnxruntime raises its own types for unreadable files
        logger.warning("cached ONNX network %s is unreadable (%s): exporting it again", path, err)
        export_onnx(model, path)
        return OnnxNet(path, threads)
