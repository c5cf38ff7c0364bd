"""The ground's height ``z(x, y)`` from LiDAR ground points, for the camera's depth refiner.

A monocular detector reads an object's depth mostly from the image row where it touches the
road, so on a rise or dip a flat-ground assumption puts it metres off (at 30 m, 0.3 m of rise
reads as 7 m of depth). The LiDAR has measured the road: :class:`GroundSurface` turns the
points that ground removal kept (:meth:`fusionmot.lidar.LidarProcessor.ground_mask`) into a
ground model for :meth:`fusionmot.camera.MonoDetector.detect` (``ground=``).

How
---
0. With ``obstacles`` (the scan's non-ground points), ground points within ``clearance`` of
   one in ``(x, y)`` are dropped first: the road under and right next to an object is hidden
   from the sensor, so ground points there are most often the object's own low points.
1. The ground points are binned into square cells of ``cell`` m; each cell with at least
   ``min_points`` points gives one node: the mean ``(x, y)`` of its points and a low quantile
   (``quantile``, default the 20th percentile) of their ``z``.
2. Nodes that stand more than ``max_rise`` above the plane fitted (least squares) to the
   other nodes within ``radius`` are dropped, twice over. Ground removal lets through some
   low points of cars (their sills and bumpers are within its height band); a cell-wise
   median would lift the surface under many cars by centimetres to decimetres, enough to
   move the camera's refined depth by metres (``docs/decisions.md#groundsurface``).
   Such points only ever lie *above* the road, so the low quantile and the one-sided test
   remove them. The price: on a grade the low quantile sits below the cell's mean point, by
   up to ``grade x cell / 2`` (4 cm on a 4 % grade with 2 m cells; about 2 cm with dense
   points, ``grade x cell x (0.5 - quantile)``).
3. Between nodes the height is linear on their Delaunay triangulation
   (:class:`scipy.interpolate.LinearNDInterpolator`). A ring scanner samples the road in
   rings several metres apart at range (an HDL-64E's at 35 m: about 5 m), so a grid of
   cells alone would leave the gaps between rings empty; the triangulation bridges them.
4. Outside the nodes' convex hull (beyond the farthest ring, behind occluders that hide
   the road's edge) the nearest node's height is used.

Nothing here depends on the LiDAR model or on the ground being flat or planar.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import LinearNDInterpolator
from scipy.spatial import QhullError, cKDTree

from .._validate import finite_array, positive_float, positive_int, prob_float

__all__ = ["GroundSurface"]


@dataclass(frozen=True)
class GroundSurface:
    """A ground model ``z = surface(x, y)`` [m] through nodes ``(x, y, z)`` in the ego frame.

    Build it with :meth:`from_points`; calling it with arrays ``x, y`` of one shape returns
    the heights in that shape (a :data:`fusionmot.camera.refine.GroundModel`).

    Attributes
    ----------
    nodes : ndarray, shape (M, 3)
        ``(x, y, z)`` of the nodes [m], M >= 1.
    """

    nodes: np.ndarray
    _linear: LinearNDInterpolator | None = field(init=False, repr=False, compare=False)
    _tree: cKDTree = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        nodes = finite_array("GroundSurface.nodes", self.nodes, (None, 3))
        if len(nodes) == 0:
            raise ValueError("GroundSurface.nodes is empty: no ground to interpolate")
        object.__setattr__(self, "nodes", nodes)
        linear = None
        if len(nodes) >= 3:
            try:
                linear = LinearNDInterpolator(nodes[:, :2], nodes[:, 2])
                # scipy computes the triangles' barycentric transforms on the first query
                # (about 5 ms for 1000 nodes); do it here, so that building costs it
                _ = linear.tri.transform
            except QhullError:  # all nodes on a line: no triangle, nearest only
                linear = None
        object.__setattr__(self, "_linear", linear)
        object.__setattr__(self, "_tree", cKDTree(nodes[:, :2]))

    @classmethod
    def from_points(
        cls,
        points: np.ndarray,
        cell: float = 2.0,
        min_points: int = 2,
        quantile: float = 0.2,
        radius: float = 5.0,
        max_rise: float = 0.04,
        obstacles: np.ndarray | None = None,
        clearance: float = 0.3,
    ) -> GroundSurface:
        """Nodes from ground points (see the module docstring).

        Parameters
        ----------
        points : ndarray, shape (N, 3) or (N, 4)
            Ground points ``(x, y, z[, intensity])`` in the ego frame [m]; rows with NaN or
            inf are refused.
        cell : float
            Side of the square cells [m].
        min_points : int
            Fewest points that make a cell a node.
        quantile : float
            Quantile in ``[0, 1]`` of a cell's heights that gives its node's height.
        radius : float
            Neighbourhood of the raised-node test [m].
        max_rise : float
            Largest height of a node above its neighbours' plane that is kept [m].
        obstacles : ndarray, shape (M, 2+), optional
            Non-ground points (ego frame; only ``x, y`` are used).
        clearance : float
            Ground points closer than this to an obstacle point in ``(x, y)`` are dropped [m].

        Raises
        ------
        ValueError
            If ``points`` is malformed or no cell has ``min_points`` points.
        """
        pts = np.asarray(points)
        if pts.ndim != 2 or pts.shape[1] not in (3, 4):
            raise ValueError(f"ground points must have shape (N, 3) or (N, 4), got {pts.shape}")
        xyz = finite_array("ground points", pts[:, :3], (None, 3))
        cell = positive_float("cell", cell)
        min_points = positive_int("min_points", min_points)
        quantile = prob_float("quantile", quantile)
        radius = positive_float("radius", radius)
        max_rise = positive_float("max_rise", max_rise)
        if obstacles is not None:
            obs = np.asarray(obstacles)
            if obs.ndim != 2 or obs.shape[1] < 2:
                raise ValueError(f"obstacles must have shape (M, 2+), got {obs.shape}")
            obs = finite_array("obstacles", obs[:, :2], (None, 2))
            clearance = positive_float("clearance", clearance)
            if len(obs) and len(xyz):
                xyz = xyz[~_near_obstacles(xyz[:, :2], obs, clearance)]
        ij = np.floor(xyz[:, :2] / cell).astype(np.int64)
        # one sort by (cell, z): each cell's points are contiguous and ordered by height
        order = np.lexsort((xyz[:, 2], ij[:, 1], ij[:, 0]))
        ij, xyz = ij[order], xyz[order]
        new = np.ones(len(ij), dtype=bool)
        new[1:] = np.any(ij[1:] != ij[:-1], axis=1)
        first = np.flatnonzero(new)
        count = np.diff(np.append(first, len(ij)))
        keep = count >= min_points
        if not keep.any():
            raise ValueError(
                f"no ground cell of {cell} m has {min_points} or more of the {len(xyz)} "
                "ground points: cannot model the ground"
            )
        mean_xy = np.add.reduceat(xyz[:, :2], first, axis=0)[keep] / count[keep, None]
        start, count = first[keep], count[keep]
        pos = quantile * (count - 1)  # linear interpolation between order statistics
        lo = np.floor(pos).astype(np.int64)
        hi = np.minimum(lo + 1, count - 1)
        z_lo, z_hi = xyz[start + lo, 2], xyz[start + hi, 2]
        nodes = np.column_stack([mean_xy, z_lo + (pos - lo) * (z_hi - z_lo)])
        return cls(nodes[_not_raised(nodes, radius, max_rise)])

    @classmethod
    def from_scan(
        cls, points: np.ndarray, ground_mask: np.ndarray, **options: float
    ) -> GroundSurface:
        """From a whole scan and its ground mask (e.g. :meth:`fusionmot.lidar.LidarProcessor.
        ground_mask`): the masked points are the ground, the other finite points its
        ``obstacles``; rows with NaN or inf are neither. ``options`` as for
        :meth:`from_points`.

        Raises
        ------
        ValueError
            If ``points`` is not (N, 3) or (N, 4), ``ground_mask`` not (N,), or as for
            :meth:`from_points`.
        """
        pts = np.asarray(points, dtype=float)
        if pts.ndim != 2 or pts.shape[1] not in (3, 4):
            raise ValueError(f"scan points must have shape (N, 3) or (N, 4), got {pts.shape}")
        mask = np.asarray(ground_mask)
        if mask.dtype != bool or mask.shape != (len(pts),):
            raise ValueError(
                f"ground_mask must be a bool array of shape ({len(pts)},), got {mask.dtype} "
                f"{mask.shape}"
            )
        finite = np.all(np.isfinite(pts[:, :3]), axis=1)
        return cls.from_points(pts[mask & finite], obstacles=pts[~mask & finite], **options)

    def __call__(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Ground height [m] at ego-frame points ``(x, y)`` (arrays of one shape)."""
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        if x.shape != y.shape:
            raise ValueError(f"x and y must have one shape, got {x.shape} and {y.shape}")
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
            raise ValueError("GroundSurface: query points x, y must be finite")
        q = np.column_stack([x.ravel(), y.ravel()])
        out = np.full(len(q), np.nan)
        if self._linear is not None:
            out = self._linear(q)
        miss = ~np.isfinite(out)
        if miss.any():
            _, k = self._tree.query(q[miss])
            out[miss] = self.nodes[k, 2]
        return out.reshape(x.shape)

    def __len__(self) -> int:
        return len(self.nodes)


def _near_obstacles(
    xy: np.ndarray, obstacles: np.ndarray, clearance: float, max_cells: int = 1 << 22
) -> np.ndarray:
    """Mask of the points ``xy`` (N, 2) that have an obstacle point (M, 2) closer than
    ``clearance`` [m]: the same answer as one KD-tree query per point, in less time.

    Most ground points are far from every obstacle. A raster of square cells of side
    ``s >= clearance`` over the points' extent marks the cells holding an obstacle and their
    eight neighbours; an obstacle closer than ``clearance <= s`` to a point lies in the
    point's cell or a neighbour, so the points outside the marked cells are clear, and only
    the others go to the KD-tree (about half the time of a query of every point on KITTI
    scans: ``docs/results.md#ground-surface``). ``s`` grows beyond ``clearance`` only to keep
    the raster under ``max_cells`` cells.
    """
    xy = np.ascontiguousarray(xy.T).T  # column-wise reductions on an (N, 2) view are slow
    lo = np.array([xy[:, 0].min(), xy[:, 1].min()])
    hi = np.array([xy[:, 0].max(), xy[:, 1].max()])
    side = max(clearance, float(np.sqrt(np.prod(hi - lo + 2 * clearance) / max_cells)))
    lo = lo - side  # points lie in cells >= 1: their neighbours -1 stay in the raster
    inside = np.all((obstacles >= lo) & (obstacles <= hi + side), axis=1)
    obs = obstacles[inside]
    near = np.zeros(len(xy), dtype=bool)
    if len(obs) == 0:
        return near
    shape = np.floor((hi - lo) / side).astype(np.int64) + 3
    occupied = np.zeros(shape, dtype=bool)
    cells = np.floor((obs - lo) / side).astype(np.int64)
    occupied[cells[:, 0], cells[:, 1]] = True
    grown = occupied.copy()
    grown[1:] |= occupied[:-1]
    grown[:-1] |= occupied[1:]
    marked = grown.copy()
    marked[:, 1:] |= grown[:, :-1]
    marked[:, :-1] |= grown[:, 1:]
    cells = np.floor((xy - lo) / side).astype(np.int64)
    candidates = np.flatnonzero(marked[cells[:, 0], cells[:, 1]])
    tree = cKDTree(obs, balanced_tree=False, compact_nodes=False)
    dist = tree.query(xy[candidates], distance_upper_bound=clearance)[0]
    near[candidates[np.isfinite(dist)]] = True
    return near


def _not_raised(
    nodes: np.ndarray, radius: float, max_rise: float, passes: int = 2, min_neighbours: int = 4
) -> np.ndarray:
    """Mask of the nodes kept by the raised-node test (see :class:`GroundSurface`).

    For each node, the plane ``z = a dx + b dy + c`` through its kept neighbours within
    ``radius`` (coordinates relative to the node, a small ridge on ``a, b``) predicts its
    height ``c``; a node more than ``max_rise`` above it is dropped. Nodes with fewer than
    ``min_neighbours`` kept neighbours are kept.
    """
    n = len(nodes)
    keep = np.ones(n, dtype=bool)
    if n < min_neighbours + 1:
        return keep
    lists = cKDTree(nodes[:, :2]).query_ball_point(nodes[:, :2], radius)
    lens = np.fromiter((len(nb) for nb in lists), dtype=np.int64, count=n)
    i = np.repeat(np.arange(n), lens)
    j = np.fromiter((k for nb in lists for k in nb), dtype=np.int64, count=int(lens.sum()))
    dx, dy = nodes[j, 0] - nodes[i, 0], nodes[j, 1] - nodes[i, 1]
    terms = (dx * dx, dx * dy, dx, dy * dy, dy, np.ones_like(dx))
    zj = nodes[j, 2]
    for _ in range(passes):
        w = ((i != j) & keep[j]).astype(float)
        sxx, sxy, sx, syy, sy, s1 = (np.bincount(i, weights=w * t, minlength=n) for t in terms)
        rhs = np.stack(
            [np.bincount(i, weights=w * t * zj, minlength=n) for t in (dx, dy, terms[5])], axis=1
        )
        A = np.empty((n, 3, 3))
        A[:, 0] = np.stack([sxx + 1e-3, sxy, sx], axis=1)
        A[:, 1] = np.stack([sxy, syy + 1e-3, sy], axis=1)
        A[:, 2] = np.stack([sx, sy, s1 + 1e-9], axis=1)
        c = np.linalg.solve(A, rhs[:, :, None])[:, 2, 0]
        raised = (s1 >= min_neighbours) & (nodes[:, 2] - c > max_rise)
        if not (raised & keep).any():
            break
        keep &= ~raised
    return keep
