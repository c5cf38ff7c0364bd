"""Undistortion and rectification of raw camera images with OpenCV.

A ROS ``CameraInfo`` describes the raw image by ``K`` and ``D`` and the rectified one by
``R`` and ``P``; ``image_proc`` maps the first onto the second, and so does
:class:`Rectifier`, so that the pixels of the images handed to the detector follow ``P``, the
pinhole model of :class:`fusionmot.geometry.CameraCalib`.
"""

from __future__ import annotations

import numpy as np

from ._deps import require
from .messages import CameraInfo

__all__ = ["Rectifier"]

_PINHOLE_MODELS = ("plumb_bob", "rational_polynomial", "")


class Rectifier:
    """Remaps raw images of one camera to its rectified image (bilinear).

    Parameters
    ----------
    info : CameraInfo
        The camera's calibration. ``plumb_bob`` and ``rational_polynomial`` go through
        ``cv2.initUndistortRectifyMap``, ``equidistant`` through its ``cv2.fisheye``
        counterpart; the maps are built once.

    Raises
    ------
    ValueError
        For another distortion model.
    """

    def __init__(self, info: CameraInfo) -> None:
        cv2 = require("cv2", "rectifying camera images")
        self.info = info
        size = (info.width, info.height)
        model = info.distortion_model
        newK = info.P[:, :3]
        if model in _PINHOLE_MODELS:
            self.map1, self.map2 = cv2.initUndistortRectifyMap(
                info.K, info.D, info.R, newK, size, cv2.CV_16SC2)
        elif model == "equidistant":
            D = np.zeros(4) if info.D.size == 0 else info.D[:4]
            self.map1, self.map2 = cv2.fisheye.initUndistortRectifyMap(
                info.K, D, info.R, newK, size, cv2.CV_16SC2)
        else:
            raise ValueError(f"CameraInfo of frame {info.frame_id!r} has distortion_model "
                             f"{model!r}; fusionmot rectifies plumb_bob, rational_polynomial "
                             "and equidistant only")
        self._cv2 = cv2

    def __call__(self, image: np.ndarray) -> np.ndarray:
        """The rectified (H, W, 3) image of a raw (H, W, 3) one."""
        h, w = image.shape[:2]
        if (w, h) != (self.info.width, self.info.height):
            raise ValueError(f"image of {w}x{h} px does not match its CameraInfo's "
                             f"{self.info.width}x{self.info.height}")
        return self._cv2.remap(image, self.map1, self.map2, self._cv2.INTER_LINEAR)
