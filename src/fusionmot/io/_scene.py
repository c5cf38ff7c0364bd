"""What the Foxglove and rerun writers draw: class colours, track boxes, odometry poses."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ..types import Track

__all__ = ["CLASS_COLORS", "class_color", "default_dims", "track_box", "to_odom", "check_time",
           "box_edges"]

#: RGB in [0, 1], matplotlib's tab10 colours as in :mod:`fusionmot.viz`
CLASS_COLORS: dict[str, tuple[float, float, float]] = {
    "car": (0.839, 0.153, 0.157),         # tab:red
    "pedestrian": (0.122, 0.467, 0.706),  # tab:blue
    "cyclist": (1.0, 0.498, 0.055),       # tab:orange
}
_OTHER = (0.580, 0.404, 0.741)            # tab:purple


def class_color(cls: str) -> tuple[float, float, float]:
    """RGB [0, 1] of a class (purple for classes without a colour)."""
    return CLASS_COLORS.get(cls, _OTHER)


def default_dims() -> dict[str, tuple[float, float, float]]:
    """``(l, w, h)`` [m] per class of the default tracker config, for boxes of unknown size."""
    from ..tracking import TrackerConfig

    return {name: p.default_dims for name, p in TrackerConfig().per_class.items()}


def track_box(track: Track, dims_by_class: Mapping[str, Sequence[float]]
              ) -> tuple[np.ndarray, tuple[float, float, float], float]:
    """Centre ``(x, y, z)`` [m], ``(l, w, h)`` [m] and yaw [rad] of a track's box.

    The size is the track's smoothed ``dims``, else the class default (1 m cube when the class
    has none); the centre height is the track's ``z``, else half the height (a box on the
    ground at ego z = 0).
    """
    dims = track.dims or tuple(dims_by_class.get(track.cls, (1.0, 1.0, 1.0)))
    l, w, h = (float(d) for d in dims)
    z = float(track.z) if track.z is not None else h / 2
    x, y, psi = (float(v) for v in track.state[:3])
    return np.array([x, y, z]), (l, w, h), psi


def to_odom(pose: Sequence[float], x: float, y: float) -> tuple[float, float]:
    """Ego-frame point ``(x, y)`` [m] in the odometry frame, given the ego pose
    ``(x_e, y_e, yaw_e)`` [m, m, rad] in it."""
    xe, ye, yaw = (float(p) for p in pose)
    c, s = math.cos(yaw), math.sin(yaw)
    return xe + c * x - s * y, ye + s * x + c * y


def check_time(where: str, t: Any, last: float | None) -> float:
    """``t`` as a finite float >= 0 not before ``last``, else ``ValueError``."""
    if isinstance(t, bool) or not isinstance(t, (int, float, np.integer, np.floating)):
        raise ValueError(f"{where}: t must be a number of seconds, got {t!r}")
    t = float(t)
    if not math.isfinite(t) or t < 0:
        raise ValueError(f"{where}: t must be finite and >= 0 [s], got {t!r}")
    if last is not None and t < last:
        raise ValueError(f"{where}: t = {t!r} s goes back in time (previous {last!r} s)")
    return t


_EDGES = [(0, 1), (1, 2), (2, 3), (3, 0), (4, 5), (5, 6), (6, 7), (7, 4),
          (0, 4), (1, 5), (2, 6), (3, 7)]


def box_edges(center: Sequence[float], dims: Sequence[float], psi: float) -> np.ndarray:
    """The 12 edges of a box as (24, 3) points, two per edge (a line list)."""
    from ..geometry import Box3D

    b = Box3D(x=center[0], y=center[1], z=center[2], l=dims[0], w=dims[1], h=dims[2], psi=psi)
    corners = b.corners()
    return np.array([corners[i] for edge in _EDGES for i in edge])
