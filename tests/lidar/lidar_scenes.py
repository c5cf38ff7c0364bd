"""Synthetic labelled point clouds for the LiDAR tests, generated in code (a helper module,
imported by the tests as ``lidar_scenes``).

Every scene is a regular ground grid (height given by a function of x, y) plus box-shaped
objects sampled on their side faces and top. Labels: 0 = ground, k > 0 = object k. Being
independent of any sensor model, these scenes also check that the processing needs no ring
index or scan pattern.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

HeightFn = Callable[[np.ndarray, np.ndarray], np.ndarray]


def ground_grid(
    extent: float = 40.0,
    step: float = 0.3,
    height: HeightFn | None = None,
    x_min: float | None = None,
    rng: int = 0,
) -> np.ndarray:
    """Jittered grid of ground points over [-extent, extent]^2 (or x >= x_min)."""
    gen = np.random.default_rng(rng)
    xs = np.arange(-extent if x_min is None else x_min, extent, step)
    ys = np.arange(-extent, extent, step)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    x = gx.ravel() + gen.uniform(-0.3, 0.3, gx.size) * step
    y = gy.ravel() + gen.uniform(-0.3, 0.3, gy.size) * step
    z = np.zeros_like(x) if height is None else height(x, y)
    z = z + gen.normal(0.0, 0.01, x.size)
    return np.column_stack([x, y, z])


def box_points(
    cx: float,
    cy: float,
    z0: float,
    length: float,
    width: float,
    height: float,
    psi: float = 0.0,
    step: float = 0.1,
    faces: Sequence[str] = ("front", "back", "left", "right", "top"),
) -> np.ndarray:
    """Points on the chosen faces of a box standing on z = z0 (regular grid, spacing step)."""
    hl, hw = length / 2.0, width / 2.0
    us = np.arange(-hl, hl + 1e-9, step)
    vs = np.arange(-hw, hw + 1e-9, step)
    hs = np.arange(0.0, height + 1e-9, step)
    parts = []
    for face in faces:
        if face in ("front", "back"):
            u = hl if face == "front" else -hl
            g1, g2 = np.meshgrid(vs, hs, indexing="ij")
            parts.append(np.column_stack([np.full(g1.size, u), g1.ravel(), g2.ravel()]))
        elif face in ("left", "right"):
            v = hw if face == "left" else -hw
            g1, g2 = np.meshgrid(us, hs, indexing="ij")
            parts.append(np.column_stack([g1.ravel(), np.full(g1.size, v), g2.ravel()]))
        elif face == "top":
            g1, g2 = np.meshgrid(us, vs, indexing="ij")
            parts.append(np.column_stack([g1.ravel(), g2.ravel(), np.full(g1.size, height)]))
        else:
            raise ValueError(face)
    local = np.vstack(parts)
    c, s = np.cos(psi), np.sin(psi)
    x = cx + c * local[:, 0] - s * local[:, 1]
    y = cy + s * local[:, 0] + c * local[:, 1]
    return np.column_stack([x, y, z0 + local[:, 2]])


def scene(
    objects: Sequence[tuple[float, float, float, float, float, float]],
    height: HeightFn | None = None,
    extent: float = 40.0,
    x_min: float | None = None,
    z_offset: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Ground + objects ``(cx, cy, l, w, h, psi)`` standing on the ground; (points, labels)."""
    g = ground_grid(extent, height=height, x_min=x_min)
    pts = [g]
    labels = [np.zeros(len(g), dtype=np.int64)]
    for k, (cx, cy, length, width, h, psi) in enumerate(objects, start=1):
        z0 = 0.0 if height is None else float(height(np.array([cx]), np.array([cy]))[0])
        b = box_points(cx, cy, z0 + 0.05, length, width, h, psi)
        pts.append(b)
        labels.append(np.full(len(b), k, dtype=np.int64))
    points = np.vstack(pts)
    points[:, 2] += z_offset
    return points, np.concatenate(labels)


#: Five objects: two cars, a pedestrian, a cyclist-sized box and a van, well apart.
OBJECTS = [
    (10.0, 3.0, 4.5, 1.8, 1.5, 0.3),
    (-12.0, -6.0, 4.2, 1.7, 1.4, -1.0),
    (6.0, -8.0, 0.6, 0.6, 1.8, 0.0),
    (20.0, 12.0, 1.8, 0.6, 1.7, 1.2),
    (-4.0, 18.0, 5.5, 2.1, 2.4, 0.0),
]
