"""Vectorised ray casting against the simulated world: boxes, cylinders, ellipsoids, ground.

Used by the LiDAR model (:mod:`fusionmot.sim.lidar`) and by the camera noise model's
occlusion test (:mod:`fusionmot.sim.camera`). Rays are ``p(t) = o + t d`` in the ego frame with
unit directions ``d``, so ``t`` is the range [m].

Shapes
------
Every :class:`~fusionmot.sim.world.SceneObject` carries an oriented box. The ray caster can
treat that box as

* ``"box"``: the box itself (slab method, Kay & Kajiya 1986);
* ``"cylinder"``: the vertical elliptic cylinder inscribed in the box (semi-axes ``l/2``,
  ``w/2``, height ``h``), a better fit for poles and pedestrians;
* ``"ellipsoid"``: the inscribed ellipsoid (semi-axes ``l/2, w/2, h/2``), for vegetation.

All three are intersected in the object's local frame (origin at the box centre, axes along
``l, w, h``) after scaling to the unit shape, which keeps every test a closed-form quadratic
or slab comparison over whole ray arrays.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from ..geometry import Box3D
from .world import Ground, SceneObject

__all__ = [
    "SHAPES",
    "DEFAULT_SHAPES",
    "intersect_box",
    "intersect_cylinder",
    "intersect_ellipsoid",
    "intersect_shape",
    "intersect_ground",
    "cast_rays",
    "yaw_matrix",
]

SHAPES = ("box", "cylinder", "ellipsoid")

#: Shape used for each object kind unless a config overrides it.
DEFAULT_SHAPES: dict[str, str] = {
    "car": "box",
    "cyclist": "box",
    "pedestrian": "cylinder",
    "pole": "cylinder",
    "vegetation": "ellipsoid",
    "wall": "box",
    "building": "box",
}

_EPS = 1e-12


def yaw_matrix(psi: float) -> np.ndarray:
    """Rotation by ``psi`` [rad] counter-clockwise about ego z, shape (3, 3)."""
    c, s = np.cos(psi), np.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _to_local(box: Box3D, origins: np.ndarray, dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Express rays in the box frame (centre origin, x along ``l``, y along ``w``, z up)."""
    rot = yaw_matrix(box.psi).T
    o = (origins - np.array([box.x, box.y, box.z])) @ rot.T
    d = dirs @ rot.T
    return o, d


def intersect_box(
    box: Box3D, origins: np.ndarray, dirs: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """First intersection of rays with an oriented box (slab method).

    For each local axis ``k`` the ray is inside the slab ``|o_k + t d_k| <= e_k`` for
    ``t`` in ``[(-e_k - o_k)/d_k, (e_k - o_k)/d_k]`` (ordered); the ray hits the box where
    ``t_near = max_k t_k,min <= t_far = min_k t_k,max`` and ``t_far > 0``.

    Parameters
    ----------
    box : Box3D
        The box, ego frame.
    origins : ndarray, shape (N, 3) or (3,)
        Ray origins [m].
    dirs : ndarray, shape (N, 3)
        Unit ray directions.

    Returns
    -------
    t : ndarray, shape (N,)
        Range to the entry point [m]; ``inf`` where the ray misses or starts inside.
    normal : ndarray, shape (N, 3)
        Outward unit surface normal at the hit, ego frame (zeros where missed).
    """
    o, d = _to_local(box, np.broadcast_to(origins, dirs.shape), dirs)
    half = np.array([box.l, box.w, box.h]) / 2.0
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / np.where(np.abs(d) < _EPS, _EPS, d)
    t1 = (-half - o) * inv
    t2 = (half - o) * inv
    tmin = np.minimum(t1, t2)
    tmax = np.maximum(t1, t2)
    axis = np.argmax(tmin, axis=1)
    t_near = np.take_along_axis(tmin, axis[:, None], axis=1)[:, 0]
    t_far = tmax.min(axis=1)
    hit = (t_near <= t_far) & (t_near > 0.0)
    t = np.where(hit, t_near, np.inf)
    n_local = np.zeros_like(d)
    rows = np.arange(len(d))
    n_local[rows, axis] = -np.sign(d[rows, axis])
    n_local[~hit] = 0.0
    return t, _normal_to_ego(box, n_local)


def _normal_to_ego(box: Box3D, n_local: np.ndarray) -> np.ndarray:
    n = n_local @ yaw_matrix(box.psi).T
    norm = np.linalg.norm(n, axis=1, keepdims=True)
    return np.divide(n, norm, out=np.zeros_like(n), where=norm > 0)


def _smallest_positive_root(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Smaller root of ``a t^2 + 2 b t + c = 0`` when it is > 0, else ``inf``."""
    disc = b * b - a * c
    ok = (disc >= 0.0) & (a > _EPS)
    sq = np.sqrt(np.where(ok, disc, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        t0 = (-b - sq) / np.where(ok, a, 1.0)
    return np.where(ok & (t0 > 0.0), t0, np.inf)


def intersect_cylinder(
    box: Box3D, origins: np.ndarray, dirs: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """First intersection with the vertical elliptic cylinder inscribed in ``box``.

    In local coordinates scaled by the semi-axes (``u = x/(l/2)``, ``v = y/(w/2)``) the side
    is ``u^2 + v^2 = 1`` for ``|z| <= h/2``; the caps are the planes ``z = +-h/2``.
    Same returns as :func:`intersect_box`.
    """
    o, d = _to_local(box, np.broadcast_to(origins, dirs.shape), dirs)
    ax, ay, hz = box.l / 2.0, box.w / 2.0, box.h / 2.0
    ou, ov, du, dv = o[:, 0] / ax, o[:, 1] / ay, d[:, 0] / ax, d[:, 1] / ay
    t_side = _smallest_positive_root(du * du + dv * dv, ou * du + ov * dv, ou**2 + ov**2 - 1.0)
    with np.errstate(invalid="ignore"):
        z_side = o[:, 2] + t_side * d[:, 2]
    t_side = np.where(np.isfinite(t_side) & (np.abs(z_side) <= hz), t_side, np.inf)
    # caps: z = +-h/2, inside the ellipse
    with np.errstate(divide="ignore", invalid="ignore"):
        dz = np.where(np.abs(d[:, 2]) < _EPS, _EPS, d[:, 2])
        t_cap = (np.where(d[:, 2] < 0, hz, -hz) - o[:, 2]) / dz
    pu = ou + t_cap * du
    pv = ov + t_cap * dv
    t_cap = np.where((t_cap > 0) & (pu**2 + pv**2 <= 1.0), t_cap, np.inf)
    use_cap = t_cap < t_side
    t = np.where(use_cap, t_cap, t_side)
    p = o + np.where(np.isfinite(t), t, 0.0)[:, None] * d
    n_local = np.column_stack([p[:, 0] / ax**2, p[:, 1] / ay**2, np.zeros(len(t))])
    n_local[use_cap] = np.column_stack(
        [np.zeros(use_cap.sum()), np.zeros(use_cap.sum()), -np.sign(d[use_cap, 2])]
    )
    n_local[~np.isfinite(t)] = 0.0
    return t, _normal_to_ego(box, n_local)


def intersect_ellipsoid(
    box: Box3D, origins: np.ndarray, dirs: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """First intersection with the ellipsoid inscribed in ``box`` (semi-axes l/2, w/2, h/2).

    Solves ``|S^-1 (o + t d)|^2 = 1`` with ``S = diag(l/2, w/2, h/2)`` in the local frame.
    Same returns as :func:`intersect_box`.
    """
    o, d = _to_local(box, np.broadcast_to(origins, dirs.shape), dirs)
    semi = np.array([box.l, box.w, box.h]) / 2.0
    os_, ds = o / semi, d / semi
    t = _smallest_positive_root(
        np.sum(ds * ds, axis=1), np.sum(os_ * ds, axis=1), np.sum(os_ * os_, axis=1) - 1.0
    )
    p = o + np.where(np.isfinite(t), t, 0.0)[:, None] * d
    n_local = p / semi**2
    n_local[~np.isfinite(t)] = 0.0
    return t, _normal_to_ego(box, n_local)


_INTERSECT = {
    "box": intersect_box,
    "cylinder": intersect_cylinder,
    "ellipsoid": intersect_ellipsoid,
}


def intersect_shape(
    shape: str, box: Box3D, origins: np.ndarray, dirs: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Dispatch to the intersection routine for ``shape`` (one of :data:`SHAPES`)."""
    try:
        fn = _INTERSECT[shape]
    except KeyError:
        raise ValueError(f"shape must be one of {SHAPES}, got {shape!r}") from None
    return fn(box, origins, dirs)


def ground_planes(ground: Ground) -> list[tuple[float, float, float, float]]:
    """The ground as planar pieces ``(lo, hi, a, g)``: ``z = a + g x + c y`` for ``lo <= x < hi``.

    ``c`` is ``ground.cross_slope``; ``a`` is fixed by continuity through
    :meth:`Ground.height`.
    """
    edges = [-np.inf, *ground.breaks, np.inf]
    pieces = []
    for grade, lo, hi in zip(ground.grades, edges[:-1], edges[1:], strict=True):
        if np.isfinite(lo) and np.isfinite(hi):
            xr = 0.5 * (lo + hi)
        elif np.isfinite(hi):
            xr = hi - 1.0
        elif np.isfinite(lo):
            xr = lo + 1.0
        else:
            xr = 0.0
        a = float(ground.height(xr, 0.0)) - grade * xr
        pieces.append((float(lo), float(hi), a, float(grade)))
    return pieces


def intersect_ground(
    ground: Ground, origins: np.ndarray, dirs: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """First crossing of rays with the piecewise-planar ground.

    On piece ``i`` the ground is ``z = a_i + g_i x + c y``; a ray meets that plane at
    ``t = (a_i + g_i o_x + c o_y - o_z) / (d_z - g_i d_x - c d_y)``, kept when ``t > 0`` and
    ``lo_i <= o_x + t d_x < hi_i``. The smallest kept ``t`` over pieces is the hit.

    Returns
    -------
    t : ndarray, shape (N,)
        Range [m], ``inf`` where the ray never meets the ground.
    normal : ndarray, shape (N, 3)
        Upward unit normal at the hit.
    """
    origins = np.broadcast_to(origins, dirs.shape)
    c = ground.cross_slope
    t_best = np.full(len(dirs), np.inf)
    normal = np.zeros_like(dirs)
    for lo, hi, a, g in ground_planes(ground):
        denom = dirs[:, 2] - g * dirs[:, 0] - c * dirs[:, 1]
        num = a + g * origins[:, 0] + c * origins[:, 1] - origins[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = num / np.where(np.abs(denom) < _EPS, _EPS, denom)
        x = origins[:, 0] + t * dirs[:, 0]
        ok = (t > 0.0) & (x >= lo) & (x < hi) & (t < t_best)
        t_best = np.where(ok, t, t_best)
        n = np.array([-g, -c, 1.0]) / np.sqrt(g * g + c * c + 1.0)
        normal[ok] = n
    return t_best, normal


def cast_rays(
    objects: list[SceneObject] | tuple[SceneObject, ...],
    ground: Ground | None,
    origins: np.ndarray,
    dirs: np.ndarray,
    shapes: Mapping[str, str] | None = None,
    max_range: float = np.inf,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cast every ray against every object (and the ground); no culling.

    Fine for a few thousand rays (occlusion tests); the LiDAR model culls by angle first.

    Returns
    -------
    t : ndarray, shape (N,)
        Range to the first hit [m], ``inf`` for no hit within ``max_range``.
    labels : ndarray of int, shape (N,)
        ``0`` for ground, the object's id for objects, ``-1`` for no hit.
    normals : ndarray, shape (N, 3)
        Surface normals at the hits.
    """
    dirs = np.asarray(dirs, dtype=float)
    origins = np.broadcast_to(np.asarray(origins, dtype=float), dirs.shape)
    shapes = {**DEFAULT_SHAPES, **(shapes or {})}
    t_best = np.full(len(dirs), np.inf)
    labels = np.full(len(dirs), -1, dtype=np.int64)
    normals = np.zeros_like(dirs)
    if ground is not None:
        t_g, n_g = intersect_ground(ground, origins, dirs)
        hit = t_g < max_range
        t_best[hit] = t_g[hit]
        labels[hit] = 0
        normals[hit] = n_g[hit]
    for obj in objects:
        t, n = intersect_shape(shapes[obj.kind], obj.box, origins, dirs)
        closer = t < np.minimum(t_best, max_range)
        t_best[closer] = t[closer]
        labels[closer] = obj.id
        normals[closer] = n[closer]
    t_best[t_best >= max_range] = np.inf
    return t_best, labels, normals
