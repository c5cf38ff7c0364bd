"""Image pre-processing shared by the detector, its training and the depth refiner.

* :func:`normalise`: per-channel RGB normalisation of every network input (the detector's
  image, the training canvases, the refiner's crops);
* :func:`resize_to_focal`: resize an image so that its focal length becomes the one the
  network was trained at (``f_net``), so depth learned from apparent size and image row
  transfers to other cameras;
* :func:`prepare_image`: the detector's whole input path (resize, normalise, pad).

A leaf module: it imports no other module of :mod:`fusionmot.camera`.
"""

from __future__ import annotations

import cv2
import numpy as np

__all__ = [
    "IMAGE_MEAN",
    "IMAGE_STD",
    "MAX_INPUT_SIDE",
    "normalise",
    "resize_to_focal",
    "prepare_image",
]

#: Per-channel RGB mean of the network input normalisation [grey levels].
IMAGE_MEAN = np.array([0.485, 0.456, 0.406], dtype=np.float32) * 255.0
#: Per-channel RGB standard deviation of the network input normalisation [grey levels].
IMAGE_STD = np.array([0.229, 0.224, 0.225], dtype=np.float32) * 255.0
# the same as OpenCV scalars (a fourth channel is ignored on 3-channel images)
_MEAN4 = (*(float(m) for m in IMAGE_MEAN), 0.0)
_STD4 = (*(float(v) for v in IMAGE_STD), 1.0)

MAX_INPUT_SIDE = 8192
"""Largest side [px] of the resized network input (KITTI P2 at the shipped f_net: 621)."""


def normalise(image: np.ndarray) -> np.ndarray:
    """``(image - IMAGE_MEAN) / IMAGE_STD`` per RGB channel, as float32.

    Parameters
    ----------
    image : ndarray, shape (..., H, W, 3)
        RGB, any real dtype (uint8 images, float32 augmented ones), one image or a stack.

    Returns
    -------
    ndarray, float32, the shape of ``image``
        Each of OpenCV's two per-channel scalar operations rounds its result to float32, as
        numpy's float32 operations do, so this equals numpy's ``(image - IMAGE_MEAN) /
        IMAGE_STD`` bit for bit, in a fraction of the time (``docs/camera.md#prepare_image``).
    """
    x = np.ascontiguousarray(image, dtype=np.float32)
    if x.ndim < 3 or x.shape[-1] != 3:
        raise ValueError(f"image must have shape (..., H, W, 3) (RGB), got {x.shape}")
    flat = x.reshape(-1, x.shape[-2], 3)  # OpenCV takes one 3-channel matrix
    return cv2.divide(cv2.subtract(flat, _MEAN4), _STD4).reshape(x.shape)


def resize_to_focal(
    image: np.ndarray, fx: float, f_net: float, upscale: int = cv2.INTER_LINEAR
) -> tuple[np.ndarray, float, float]:
    """Resize ``image`` by ``s = f_net / fx``, so that its focal length becomes ``f_net``.

    Nothing is done within 0.1 % of ``s = 1``. The size is rounded to whole pixels, so the
    actual factors ``(s_x, s_y) = (W' / W, H' / H)`` are returned for the caller to scale its
    projection with. Shrinking uses area interpolation; enlarging ``upscale``.

    Parameters
    ----------
    image : ndarray, shape (H, W, C)
    fx : float
        The image's focal length [px], ``P[0, 0]``.
    f_net : float
        The network's focal length [px].
    upscale : int
        OpenCV interpolation flag for ``s > 1``.

    Returns
    -------
    image : ndarray, shape (H', W', C)
        ``image`` itself when not resized.
    s_x, s_y : float
        ``W' / W`` and ``H' / H`` (1.0 when not resized).

    Raises
    ------
    ValueError
        If the resized image would exceed :data:`MAX_INPUT_SIDE` px on a side (a focal length
        far too small, e.g. in the wrong units).
    """
    scale = f_net / float(fx)
    H, W = image.shape[:2]
    if not max(H, W) * scale <= MAX_INPUT_SIDE:
        raise ValueError(
            f"the focal length fx = P[0,0] = {float(fx)!r} px would resize the {W}x{H} "
            f"image by f_net / fx = {scale:.3g} to more than {MAX_INPUT_SIDE} px a side: "
            "check the calibration's units (pixels) and the image size"
        )
    if abs(scale - 1.0) <= 1e-3:
        return image, 1.0, 1.0
    size = (max(1, round(W * scale)), max(1, round(H * scale)))
    interp = cv2.INTER_AREA if scale < 1 else upscale
    return cv2.resize(image, size, interpolation=interp), size[0] / W, size[1] / H


def prepare_image(
    image: np.ndarray, P: np.ndarray, f_net: float, multiple: int = 32
) -> tuple[np.ndarray, np.ndarray]:
    """The detector's input: resized to the network focal length, normalised and padded.

    Returns
    -------
    chw : ndarray, shape (3, H', W'), float32
        Normalised image, zero (= mean) padded bottom/right to multiples of ``multiple``: a
        transposed view of a C-contiguous ``(H', W', 3)`` buffer, the channels-last layout
        the detector's network reads.
    P_net : ndarray, shape (3, 4)
        Projection of the network input (``P`` with rows 0 and 1 scaled by the resize
        factors of :func:`resize_to_focal`).

    Raises
    ------
    ValueError
        As :func:`resize_to_focal`.
    """
    image, sx, sy = resize_to_focal(image, float(P[0, 0]), f_net)
    P_net = np.asarray(P, dtype=float).copy()
    P_net[0] *= sx
    P_net[1] *= sy
    h, w = image.shape[:2]
    Hp, Wp = -(-h // multiple) * multiple, -(-w // multiple) * multiple
    out = np.zeros((Hp, Wp, 3), dtype=np.float32)
    out[:h, :w] = normalise(image)
    return out.transpose(2, 0, 1), P_net
