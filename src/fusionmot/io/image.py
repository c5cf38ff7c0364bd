"""``sensor_msgs/Image`` and ``sensor_msgs/CompressedImage`` to and from (H, W, 3) uint8 RGB.

Raw images are viewed in place through their ``step`` (row padding allowed) and converted
with numpy; compressed ones (JPEG, PNG) are decoded by OpenCV (``cv2.imdecode``), imported
only when a compressed image is met. Like :mod:`fusionmot.io.pointcloud`, the functions take
any object with the message's attributes.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ._deps import require

__all__ = [
    "RAW_ENCODINGS",
    "decode_image",
    "decode_compressed_image",
    "encode_image",
    "encode_compressed_image",
]

#: encoding -> (channels, bytes per channel)
_LAYOUT: dict[str, tuple[int, int]] = {
    "rgb8": (3, 1), "bgr8": (3, 1), "rgba8": (4, 1), "bgra8": (4, 1),
    "mono8": (1, 1), "mono16": (1, 2),
}
RAW_ENCODINGS: tuple[str, ...] = tuple(_LAYOUT)
"""The raw ``sensor_msgs/Image`` encodings :func:`decode_image` reads."""


def _where(kind: str, topic: str) -> str:
    return f"{kind} on topic {topic!r}" if topic else kind


def decode_image(msg: Any, *, topic: str = "") -> np.ndarray:
    """Decode a raw ``sensor_msgs/Image`` into an RGB array.

    Parameters
    ----------
    msg : Image-like
        ``height``, ``width``, ``encoding``, ``is_bigendian``, ``step`` [bytes per row] and
        ``data``.
    topic : str, optional
        Topic name, for error messages.

    Returns
    -------
    ndarray, shape (H, W, 3), uint8
        RGB, C-contiguous. An unpadded ``rgb8`` image in an immutable buffer (``bytes`` or a
        read-only array, as rosbags gives) is returned as a read-only view of it, without a
        copy; every other image is a new array. ``mono8`` is repeated into the 3 channels;
        ``mono16`` keeps its 8 high bits (``value >> 8``); alpha is dropped.

    Raises
    ------
    ValueError
        For an encoding not in :data:`RAW_ENCODINGS` (the message names topic and encoding),
        a ``step`` shorter than a row, or ``data`` shorter than ``step * height``.
    """
    where = _where("Image", topic)
    encoding = str(msg.encoding)
    layout = _LAYOUT.get(encoding)
    if layout is None:
        raise ValueError(
            f"{where} has encoding {encoding!r}, which fusionmot cannot read; expected one of "
            f"{list(RAW_ENCODINGS)} (or a sensor_msgs/CompressedImage in jpeg or png)"
        )
    channels, depth = layout
    height, width, step = int(msg.height), int(msg.width), int(msg.step)
    if height <= 0 or width <= 0:
        raise ValueError(f"{where} has size {width}x{height} px, expected a non-empty image")
    row = width * channels * depth
    if step < row:
        raise ValueError(f"{where}: step {step} is shorter than a row of {row} bytes "
                         f"({width} px of {encoding})")
    data = msg.data
    size = data.nbytes if isinstance(data, np.ndarray) else len(data)
    need = step * (height - 1) + row
    if size < need:
        raise ValueError(f"{where} is truncated: data has {size} bytes, {width}x{height} "
                         f"{encoding} with step {step} needs {need}")
    if depth == 2:
        order = ">" if bool(msg.is_bigendian) else "<"
        mono = np.ndarray((height, width), dtype=order + "u2", buffer=data, strides=(step, 2))
        grey = (mono >> 8).astype(np.uint8)
        return np.repeat(grey[:, :, None], 3, axis=2)
    view = np.ndarray((height, width, channels), dtype=np.uint8, buffer=data,
                      strides=(step, channels, 1))
    if encoding == "rgb8" and step == row and _immutable(data):
        view.setflags(write=False)
        return view  # no copy: the bytes cannot change under it
    if encoding == "mono8":
        return np.repeat(view, 3, axis=2)
    if encoding.startswith("rgb"):
        return view[:, :, :3].copy()
    return view[:, :, 2::-1].copy()  # bgr8 / bgra8


def _immutable(data: Any) -> bool:
    """Whether ``data`` is ``bytes`` or read-only views (arrays, memoryviews) of ``bytes``."""
    base = data
    while isinstance(base, (np.ndarray, memoryview)):
        if isinstance(base, np.ndarray) and base.flags.writeable:
            return False
        if isinstance(base, memoryview) and not base.readonly:
            return False
        base = base.base if isinstance(base, np.ndarray) else base.obj
    return isinstance(base, bytes)


def decode_compressed_image(msg: Any, *, topic: str = "") -> np.ndarray:
    """Decode a ``sensor_msgs/CompressedImage`` (JPEG or PNG) into an RGB array.

    Parameters
    ----------
    msg : CompressedImage-like
        ``format`` (e.g. ``"jpeg"``, ``"png"`` or image_transport's ``"bgr8; jpeg compressed
        bgr8"``) and ``data``.
    topic : str, optional
        Topic name, for error messages.

    Returns
    -------
    ndarray, shape (H, W, 3), uint8
        RGB (grey images repeated into 3 channels).

    Raises
    ------
    ValueError
        If the format is neither JPEG nor PNG (``compressedDepth`` included), or the bytes do
        not decode.
    ImportError
        If OpenCV is not installed (the ``camera`` extra).
    """
    where = _where("CompressedImage", topic)
    fmt = str(msg.format)
    low = fmt.lower()
    if "compresseddepth" in low or not any(c in low for c in ("jpeg", "jpg", "png")):
        raise ValueError(f"{where} has format {fmt!r}, which fusionmot cannot read; "
                         "expected jpeg or png")
    cv2 = require("cv2", "decoding compressed images")
    buf = np.frombuffer(msg.data, dtype=np.uint8)
    bgr = cv2.imdecode(buf, cv2.IMREAD_COLOR) if buf.size else None
    if bgr is None:
        raise ValueError(f"{where}: {buf.size} bytes of format {fmt!r} do not decode as an "
                         "image (corrupt or truncated)")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def encode_image(image: np.ndarray, encoding: str = "rgb8") -> dict[str, Any]:
    """Lay an (H, W, 3) uint8 RGB array out as the fields of a raw ``sensor_msgs/Image``.

    Parameters
    ----------
    image : ndarray, shape (H, W, 3), uint8
        RGB.
    encoding : {"rgb8", "bgr8", "mono8"}
        Encoding to write (``mono8`` keeps the first channel, for grey inputs).

    Returns
    -------
    dict
        ``height``, ``width``, ``encoding``, ``is_bigendian``, ``step`` and ``data``.
    """
    img = _check_rgb(image)
    if encoding == "rgb8":
        out = img
    elif encoding == "bgr8":
        out = img[:, :, ::-1]
    elif encoding == "mono8":
        out = img[:, :, :1]
    else:
        raise ValueError(f"encoding must be 'rgb8', 'bgr8' or 'mono8', got {encoding!r}")
    out = np.ascontiguousarray(out)
    h, w, c = out.shape
    return {"height": h, "width": w, "encoding": encoding, "is_bigendian": False,
            "step": w * c, "data": out.reshape(-1)}


def encode_compressed_image(image: np.ndarray, fmt: str = "jpeg",
                            quality: int = 95) -> dict[str, Any]:
    """Compress an (H, W, 3) uint8 RGB array into the fields of a ``sensor_msgs/CompressedImage``.

    Returns
    -------
    dict
        ``format`` (``"jpeg"`` or ``"png"``) and ``data`` (uint8 array).
    """
    img = _check_rgb(image)
    if fmt not in ("jpeg", "png"):
        raise ValueError(f"fmt must be 'jpeg' or 'png', got {fmt!r}")
    cv2 = require("cv2", "compressing images")
    params = [cv2.IMWRITE_JPEG_QUALITY, int(quality)] if fmt == "jpeg" else []
    ok, buf = cv2.imencode(".jpg" if fmt == "jpeg" else ".png", img[:, :, ::-1], params)
    if not ok:
        raise ValueError(f"OpenCV could not encode a {img.shape} image as {fmt}")
    return {"format": fmt, "data": np.asarray(buf, dtype=np.uint8).reshape(-1)}


def _check_rgb(image: Any) -> np.ndarray:
    img = np.asarray(image)
    if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8 or img.size == 0:
        raise ValueError(f"image must be a non-empty (H, W, 3) uint8 RGB array, got "
                         f"shape {img.shape} dtype {img.dtype}")
    return img
