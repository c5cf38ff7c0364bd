"""Lazy imports of the optional packages behind :mod:`fusionmot.io`.

``import fusionmot.io`` needs numpy only; each reader or writer imports its library when it
is used, so that a machine without, say, rerun can still read bags.
"""

from __future__ import annotations

import importlib
from types import ModuleType

__all__ = ["require"]

#: module -> (pip distribution, fusionmot extra that installs it)
_PACKAGES: dict[str, tuple[str, str]] = {
    "rosbags": ("rosbags", "ros"),
    "mcap": ("mcap", "ros"),
    "foxglove": ("foxglove-sdk", "viz"),
    "rerun": ("rerun-sdk", "viz"),
    "cv2": ("opencv-python-headless", "camera"),
}


def require(module: str, purpose: str) -> ModuleType:
    """Import ``module`` or raise an ``ImportError`` naming the extra that installs it.

    Parameters
    ----------
    module : str
        Top-level or dotted module name, e.g. ``"rosbags.highlevel"``.
    purpose : str
        What it is needed for, for the message (e.g. ``"reading ROS bags"``).
    """
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        top = module.split(".")[0]
        dist, extra = _PACKAGES.get(top, (top, "all"))
        raise ImportError(
            f"fusionmot.io needs the package {dist!r} for {purpose}: install it with "
            f"pip install 'fusionmot[{extra}]' (or pip install {dist})"
        ) from exc
