"""A snapshot of the simulated world in the ego frame, shared by the sensor models.

The scenario (:mod:`fusionmot.sim.scenario`) produces one :class:`World` per frame; the
LiDAR ray caster (:mod:`fusionmot.sim.lidar`) and the image renderer
(:mod:`fusionmot.sim.render`) consume it. Everything is in the ego frame (x forward,
y left, z up) at that frame's time.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..classes import CLASS_NAMES
from ..geometry import Box3D

__all__ = ["SceneObject", "Ground", "World", "OBJECT_KINDS"]

#: What a scene object is. Agents carry a class the detector should report; clutter does not.
OBJECT_KINDS = (*CLASS_NAMES, "wall", "pole", "vegetation", "building")


@dataclass(frozen=True)
class SceneObject:
    """One object in the world.

    Attributes
    ----------
    id : int
        Unique id within the scenario (>= 1; 0 is reserved for the ground in labels,
        -1 for "no object").
    kind : str
        One of :data:`OBJECT_KINDS`. ``car``, ``pedestrian`` and ``cyclist`` are road users
        a detector should find (moving or parked); the others are clutter.
    box : Box3D
        Oriented box in the ego frame; ``box.z`` is the centre height.
    color : tuple of float
        RGB in [0, 1], for rendering.
    moving : bool
        Whether it is a (possibly momentarily stopped) agent with ground truth to score.
    name : str
        Human-readable agent name used in reports, e.g. ``"car_1"``.
    """

    id: int
    kind: str
    box: Box3D
    color: tuple[float, float, float] = (0.5, 0.5, 0.5)
    moving: bool = False
    name: str = ""

    def __post_init__(self) -> None:
        if self.kind not in OBJECT_KINDS:
            raise ValueError(f"SceneObject.kind must be one of {OBJECT_KINDS}, got {self.kind!r}")

    @property
    def is_road_user(self) -> bool:
        """True for the classes a detector should report."""
        return self.kind in CLASS_NAMES


@dataclass(frozen=True)
class Ground:
    """Ground surface height in the ego frame: piecewise-constant grade along x plus cross slope.

    ``height(x, y) = z0 + cross_slope * y + integral_0^x grade(s) ds`` with
    ``grade(s) = grades[i]`` for ``breaks[i] <= s < breaks[i+1]`` (``breaks[0] = -inf``).
    A flat road is the default.

    Attributes
    ----------
    z0 : float
        Height of the ground under the ego origin [m] (usually 0).
    breaks : tuple of float
        Increasing x positions [m] where the grade changes (``len(grades) - 1`` values).
    grades : tuple of float
        Slopes dz/dx [-] of each segment.
    cross_slope : float
        Slope dz/dy [-].
    """

    z0: float = 0.0
    breaks: tuple[float, ...] = ()
    grades: tuple[float, ...] = (0.0,)
    cross_slope: float = 0.0

    def __post_init__(self) -> None:
        if len(self.grades) != len(self.breaks) + 1:
            raise ValueError(
                f"Ground.grades must have len(breaks) + 1 = {len(self.breaks) + 1} values, "
                f"got {len(self.grades)}"
            )
        if any(b2 <= b1 for b1, b2 in zip(self.breaks, self.breaks[1:], strict=False)):
            raise ValueError(f"Ground.breaks must be increasing, got {self.breaks}")

    def height(self, x: np.ndarray | float, y: np.ndarray | float) -> np.ndarray:
        """Ground height [m] at ego-frame ``(x, y)`` (broadcasting)."""
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        z = np.full(np.broadcast(x, y).shape, self.z0) + self.cross_slope * y
        edges = [-np.inf, *self.breaks, np.inf]
        for grade, lo, hi in zip(self.grades, edges[:-1], edges[1:], strict=True):
            # part of the signed interval [0, x] that lies in segment [lo, hi)
            z = z + grade * (np.clip(x, lo, hi) - np.clip(0.0, lo, hi))
        return z

    def normal(self, x: np.ndarray | float, y: np.ndarray | float) -> np.ndarray:
        """Unit upward normal(s), shape ``(..., 3)``."""
        x = np.asarray(x, dtype=float)
        idx = np.searchsorted(np.asarray(self.breaks, dtype=float), x, side="right")
        grade = np.asarray(self.grades, dtype=float)[idx]
        n = np.stack(
            [-grade, np.full_like(grade, -self.cross_slope), np.ones_like(grade)], axis=-1
        )
        return n / np.linalg.norm(n, axis=-1, keepdims=True)


@dataclass(frozen=True)
class World:
    """Everything a sensor sees at one instant, in the ego frame.

    Attributes
    ----------
    t : float
        Time [s].
    objects : sequence of SceneObject
        Agents and clutter.
    ground : Ground
        The road surface.
    """

    t: float
    objects: Sequence[SceneObject] = field(default_factory=tuple)
    ground: Ground = field(default_factory=Ground)
