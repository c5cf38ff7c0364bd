"""The LiDAR processing module of the paper (section II-B): point cloud -> cluster centroids.

``LidarProcessor(LidarConfig()).process(points)`` runs

1. input checks: an (N, 3) or (N, 4) array in the ego frame (x forward, y left, z up);
   rows with NaN/inf coordinates are dropped and counted in
   :attr:`LidarProcessor.last_stats` (a non-finite intensity alone reads as 0);
2. ground removal (:mod:`fusionmot.lidar.ground`), which also gives every point its height
   above the local ground;
3. a region of interest: horizontal range in ``[min_range, max_range]`` and height above
   ground below ``max_height_above_ground``;
4. Euclidean clustering (:mod:`fusionmot.lidar.cluster`);
5. cluster filters (point count, vertical extent, top height above ground, footprint size:
   the paper's "outliers are removed"),

and returns one :class:`Cluster` per object candidate, whose :meth:`Cluster.to_measurement`
is the paper's ``z_lidar = (x, y)``.

The paper takes the centroid of the cluster's points. That centroid is biased toward the
sensor (only the near faces of an object are seen): the ``position`` option also offers the
mean of the occupied grid-cell centroids and the centre of an L-shape box fit; the
benchmark ``benchmarks/lidar_accuracy.py`` measures which is closer to the true box centre.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from .._jit import njit
from ..geometry import Box3D
from ..types import LidarMeasurement
from ._scratch import Scratch
from .cluster import (
    cluster_statistics,
    clusters_in_box,
    convex_hull,
    dbscan_clusters,
    fit_lshape,
    group_clusters,
)
from .config import LidarConfig
from .ground import GridGround, GroundResult, PatchworkGround, make_ground, split_columns

__all__ = ["Cluster", "LidarProcessor", "as_point_array"]

log = logging.getLogger(__name__)


@njit(nogil=True, fastmath=False, inline="always")
def _row_finite(arr, i):
    """True when the coordinates (first three columns) of row ``i`` are finite."""
    # x - x is 0 for a finite x and NaN for NaN/inf (no fastmath here, so it stays)
    acc = 0.0
    for j in range(3):
        v = np.float64(arr[i, j])
        acc += v - v
    return acc == 0.0


@njit(nogil=True, fastmath=False, inline="always")
def _take_xyz(arr, rows):
    """float64 (len(rows), 3): the first three columns of the given rows."""
    out = np.empty((rows.shape[0], 3))
    for q in range(rows.shape[0]):
        for j in range(3):
            out[q, j] = arr[rows[q], j]
    return out


@njit(nogil=True, fastmath=False)
def _finite_rows(arr):
    """(xyz float64 (M, 3) of the rows with finite coordinates, their row indices)."""
    n = arr.shape[0]
    rows = np.empty(n, np.int64)
    m = 0
    for i in range(n):
        if _row_finite(arr, i):
            rows[m] = i
            m += 1
    return _take_xyz(arr, rows[:m]), rows[:m]


@njit(nogil=True, fastmath=False)
def _candidates(x, y, z, ground, height, max_height, r_min2, r_max2, idx, sub, lo, hi):
    """Non-ground points inside the region of interest; returns their number ``m``.

    ``x, y, z`` (N,) are the coordinates (``x^2 + y^2`` in their own precision). Writes the
    rows into ``idx[:m]``, the coordinates (float64) into ``sub[:m]`` (scratch of shapes
    (N,) and (N, 3)) and their bounding box into ``lo, hi`` (3,).
    """
    lo[:] = np.inf
    hi[:] = -np.inf
    m = 0
    for i in range(x.shape[0]):
        if ground[i] or height[i] >= max_height:
            continue
        r2 = x[i] * x[i] + y[i] * y[i]
        if r2 < r_min2 or r2 > r_max2:
            continue
        idx[m] = i
        sub[m, 0] = x[i]
        sub[m, 1] = y[i]
        sub[m, 2] = z[i]
        for j in range(3):
            lo[j] = min(lo[j], sub[m, j])
            hi[j] = max(hi[j], sub[m, j])
        m += 1
    return m


@dataclass(frozen=True, eq=False)
class Cluster:
    """One cluster of non-ground points.

    Attributes
    ----------
    x, y : float
        Position reported to the tracker [m], ego frame: the point centroid, the cell-
        centroid mean or the box-fit centre, as ``LidarConfig.position`` says.
    n_points : int
        Number of points.
    z_min, z_max : float
        Lowest / highest point [m].
    centroid : ndarray, shape (3,)
        Mean of the points [m].
    height_above_ground : float
        Highest point's height above the local ground plane [m].
    points : ndarray, shape (n_points, 3)
        The points [m] (read-only).
    indices : ndarray of int64, shape (n_points,)
        Row of each point in the array given to :meth:`LidarProcessor.process`.
    """

    x: float
    y: float
    n_points: int
    z_min: float
    z_max: float
    centroid: np.ndarray = field(repr=False)
    height_above_ground: float = field(repr=False)
    points: np.ndarray = field(repr=False)
    indices: np.ndarray = field(repr=False)
    box_fit_step_deg: float = field(default=1.0, repr=False)

    @classmethod
    def _from_fields(
        cls,
        x: float,
        y: float,
        n_points: int,
        z_min: float,
        z_max: float,
        centroid: np.ndarray,
        height_above_ground: float,
        points: np.ndarray,
        indices: np.ndarray,
        box_fit_step_deg: float,
    ) -> Cluster:
        """A Cluster built without the frozen dataclass ``__init__`` (which pays one
        ``object.__setattr__`` per field: most of the Python cost of a scan's clusters)."""
        obj = object.__new__(cls)
        obj.__dict__.update(
            x=x,
            y=y,
            n_points=n_points,
            z_min=z_min,
            z_max=z_max,
            centroid=centroid,
            height_above_ground=height_above_ground,
            points=points,
            indices=indices,
            box_fit_step_deg=box_fit_step_deg,
        )
        return obj

    @cached_property
    def footprint(self) -> np.ndarray:
        """Convex hull of the points' ``(x, y)``, counter-clockwise, shape (H, 2) [m]."""
        return convex_hull(self.points[:, :2])

    @cached_property
    def box(self) -> Box3D:
        """L-shape (closeness-criterion) rectangle fit of the footprint, as a Box3D.

        ``z`` is the middle of ``[z_min, z_max]``, ``h`` the vertical extent; ``psi`` is the
        long side's direction in ``(-pi/2, pi/2]`` (no front/back). Sides shorter than 1 cm
        (a single point, a flat wall) are set to 1 cm.
        """
        cx, cy, length, width, psi = fit_lshape(self.points[:, :2], self.box_fit_step_deg)
        return Box3D(
            x=cx,
            y=cy,
            z=0.5 * (self.z_min + self.z_max),
            l=max(length, 0.01),
            w=max(width, 0.01),
            h=max(self.z_max - self.z_min, 0.01),
            psi=psi,
        )

    def to_measurement(self, covariance: np.ndarray | None = None) -> LidarMeasurement:
        """The paper's ``z_lidar = (x, y)``, with an optional (2, 2) covariance [m^2].

        The points' ``(x, y)`` go along (``points_xy``) so that the tracker can anchor the
        box of a known object on the faces they show.
        """
        return LidarMeasurement(
            x=self.x, y=self.y, covariance=covariance, n_points=self.n_points,
            points_xy=self.points[:, :2],
        )


def as_point_array(points: object, name: str = "points") -> np.ndarray:
    """Check a point cloud: an (N, 3) or (N, 4) real array; returns it as a float array.

    Empty inputs of shape (0,), (0, 3) or (0, 4) give an empty (0, 3)/(0, 4) array.

    Raises
    ------
    ValueError
        If the shape is not (N, 3) or (N, 4) or the values are not real numbers.
    """
    try:
        arr = np.asarray(points)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be an (N, 3) or (N, 4) array, got {points!r}") from exc
    if arr.ndim == 1 and arr.size == 0:
        arr = arr.reshape(0, 3)
    if arr.ndim != 2 or arr.shape[1] not in (3, 4):
        got = f"{arr.shape}" if isinstance(points, np.ndarray) else (
            f"{arr.shape} from a {type(points).__name__} {points!r:.60}"
        )
        raise ValueError(f"{name} must have shape (N, 3) or (N, 4), got {got}")
    if arr.dtype.kind not in "fiu" or arr.dtype == np.bool_:
        raise ValueError(f"{name} must hold real numbers, got dtype {arr.dtype}")
    return arr


class LidarProcessor:
    """Ground removal + Euclidean clustering of one LiDAR scan (paper section II-B).

    Parameters
    ----------
    config : LidarConfig, optional
        Defaults to ``LidarConfig()``.

    Attributes
    ----------
    last_stats : dict
        Counts and stage timings of the last call: ``n_input``, ``n_nonfinite`` (rows
        dropped for NaN/inf), ``n_ground``, ``n_candidates`` (non-ground points in the ROI),
        ``n_raw_clusters``, ``n_clusters``, ``t_ground_ms``, ``t_cluster_ms``,
        ``t_filter_ms``, ``t_total_ms``.
    last_ground_mask : ndarray of bool, shape (N,)
        The ground mask of the last :meth:`process` call's input rows (as
        :meth:`ground_mask` returns it: False on NaN/inf rows), so that a caller who needs both
        need not segment the scan twice (``Pipeline(lidar_ground=True)``).

    Notes
    -----
    The numba kernels are compiled on first use and cached on disk (see
    :mod:`fusionmot._jit` for where), so only the first process on a machine pays the
    compile. Temporary arrays (about 120 bytes per input point with the grid ground) are kept
    between calls, one set per calling thread.

    Examples
    --------
    >>> proc = LidarProcessor(LidarConfig())
    >>> clusters = proc.process(points)                       # doctest: +SKIP
    >>> measurements = [c.to_measurement() for c in clusters]  # doctest: +SKIP
    """

    def __init__(self, config: LidarConfig | None = None) -> None:
        self.config = config if config is not None else LidarConfig()
        if not isinstance(self.config, LidarConfig):
            raise ValueError(f"config must be a LidarConfig, got {type(self.config).__name__}")
        self.ground = make_ground(self.config)
        self.last_stats: dict[str, float] = {}
        self.last_ground_mask = np.zeros(0, dtype=bool)
        self._warned_nonfinite = False
        self._scratch = Scratch()

    # ------------------------------------------------------------------ helpers
    def _finite(
        self, points: object
    ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None, tuple[np.ndarray, ...]]:
        """(cloud, intensity (M,) or None, kept row indices or None if all rows are kept,
        the cloud's coordinate columns ``(x, y, z)``).

        ``cloud`` is a C-contiguous float32/float64 (M, >=3) array of the rows with finite
        coordinates; on the common path (all of them finite) it is the input itself, not a
        copy, with any intensity column as given (the numba kernels read float32 KITTI scans
        directly, saving a conversion per scan). ``x, y, z`` are (M,) contiguous copies of
        its first three columns (scratch, valid until the next call), which the kernels
        read faster than the strided rows.
        """
        arr = as_point_array(points)
        if arr.dtype not in (np.float32, np.float64):
            arr = arr.astype(np.float64)
        arr = np.ascontiguousarray(arr)
        n = arr.shape[0]
        scratch = self._scratch
        cols = tuple(scratch.get(name, n, arr.dtype) for name in ("x", "y", "z"))
        if split_columns(arr, *cols):
            xyz = arr
            kept = None
            n_bad = 0
        else:
            xyz, kept = _finite_rows(arr)
            n_bad = int(n - kept.shape[0])
            m = kept.shape[0]
            cols = tuple(scratch.get(name, m, np.float64) for name in ("x", "y", "z"))
            split_columns(xyz, *cols)
        self.last_stats["n_input"] = int(n)
        self.last_stats["n_nonfinite"] = n_bad
        rows = None
        if n_bad:
            msg = "dropped %d of %d points with NaN/inf coordinates"
            if not self._warned_nonfinite:
                log.warning(msg + " (further drops are logged at DEBUG)", n_bad, n)
                self._warned_nonfinite = True
            else:
                log.debug(msg, n_bad, n)
            rows = kept
        intensity = None  # only Patchwork++ uses it
        if arr.shape[1] == 4 and isinstance(self.ground, PatchworkGround):
            intensity = (arr[:, 3] if rows is None else arr[rows, 3]).astype(np.float64)
            intensity[~np.isfinite(intensity)] = 0.0  # the coordinates are what matter
        return xyz, intensity, rows, cols

    def _segment(
        self, xyz: np.ndarray, intensity: np.ndarray | None, cols: tuple[np.ndarray, ...]
    ) -> GroundResult:
        if xyz.shape[0] == 0:
            return GroundResult(np.zeros(0, dtype=bool), np.zeros(0))
        if isinstance(self.ground, GridGround):
            return self.ground.segment_columns(*cols)
        xyz64 = np.ascontiguousarray(xyz[:, :3], dtype=np.float64)
        if isinstance(self.ground, PatchworkGround):
            return self.ground(xyz64, intensity)
        return self.ground(xyz64)

    # ------------------------------------------------------------------ public API
    def ground_mask(self, points: object) -> np.ndarray:
        """Boolean ground mask of an (N, 3)/(N, 4) cloud; rows with NaN/inf are False.

        Raises
        ------
        ValueError
            If ``points`` is not (N, 3) or (N, 4).
        """
        xyz, intensity, rows, cols = self._finite(points)
        result = self._segment(xyz, intensity, cols)
        if rows is None:
            return result.mask
        mask = np.zeros(self.last_stats["n_input"], dtype=bool)
        mask[rows] = result.mask
        return mask

    def process(self, points: object) -> list[Cluster]:
        """Cluster one scan.

        Parameters
        ----------
        points : array_like, shape (N, 3) or (N, 4)
            ``x, y, z`` [m] in the ego frame, optionally a 4th column (intensity), which
            only the Patchwork++ backend uses.

        Returns
        -------
        list of Cluster
            Sorted by horizontal range of ``(x, y)``, nearest first. Empty for an empty
            cloud.

        Raises
        ------
        ValueError
            If ``points`` is not an (N, 3) or (N, 4) real array.
        """
        c = self.config
        t0 = time.perf_counter()
        self.last_stats = {}
        xyz, intensity, rows, cols = self._finite(points)
        stats = self.last_stats
        ground = self._segment(xyz, intensity, cols)
        if rows is None:
            self.last_ground_mask = ground.mask
        else:
            self.last_ground_mask = np.zeros(int(stats["n_input"]), dtype=bool)
            self.last_ground_mask[rows] = ground.mask
        t1 = time.perf_counter()

        n = xyz.shape[0]
        scratch = self._scratch
        lo = np.empty(3)  # the candidates' bounding box
        hi = np.empty(3)
        n_cand = _candidates(
            *cols,
            ground.mask,
            ground.height,
            c.max_height_above_ground,
            c.min_range**2,
            c.max_range**2,
            scratch.get("cand_idx", n, np.int64),
            scratch.get("cand_xyz", 3 * n, np.float64).reshape(n, 3),
            lo,
            hi,
        )
        cand_idx = scratch.get("cand_idx", n, np.int64)[:n_cand]
        sub = scratch.get("cand_xyz", 3 * n, np.float64).reshape(n, 3)[:n_cand]
        if c.cluster_method == "euclidean":
            labels, k, cells, cell_labels = clusters_in_box(
                sub, c.cluster_tolerance, lo, hi, scratch
            )
        else:
            labels, k = dbscan_clusters(
                sub, c.cluster_tolerance, c.dbscan_min_points, c.dbscan_voxel_size
            )
            cells, cell_labels = None, None
        t2 = time.perf_counter()

        st = cluster_statistics(sub, labels, k, cells, cell_labels, ground.height, cand_idx)
        bb = st["bbox"]
        extent = np.hypot(bb[:, 1] - bb[:, 0], bb[:, 3] - bb[:, 2])
        good = (
            (st["count"] >= c.min_cluster_points)
            & (st["count"] <= c.max_cluster_points)
            & (st["z_max"] - st["z_min"] >= c.min_cluster_height)
            & (st["aux_max"] <= c.max_cluster_height)
            & (extent <= c.max_cluster_extent)
        )
        keep = np.flatnonzero(good)
        clusters: list[Cluster] = []
        if keep.size:
            # The kept clusters' points and input rows, grouped by cluster with one O(M)
            # counting sort; each cluster's points and rows are read-only slices of them.
            row_of = cand_idx if rows is None else rows[cand_idx]
            grouped, grouped_rows, start = group_clusters(
                sub, np.asarray(labels, np.int64), keep, row_of
            )
            grouped.setflags(write=False)
            grouped_rows.setflags(write=False)
            pos = st["cell_mean"] if c.position == "voxel_centroid" else st["mean"][:, :2]
            bounds = start.tolist()
            xs = pos[keep, 0].tolist()
            ys = pos[keep, 1].tolist()
            counts = st["count"][keep].tolist()
            zlo = st["z_min"][keep].tolist()
            zhi = st["z_max"][keep].tolist()
            top = st["aux_max"][keep].tolist()
            means = list(st["mean"][keep])  # row views
            step = c.box_fit_step_deg
            for j in range(keep.size):
                a0, a1 = bounds[j], bounds[j + 1]
                clusters.append(
                    Cluster._from_fields(
                        xs[j],
                        ys[j],
                        counts[j],
                        zlo[j],
                        zhi[j],
                        means[j],
                        top[j],
                        grouped[a0:a1],
                        grouped_rows[a0:a1],
                        step,
                    )
                )
            if c.position == "box":
                for cl in clusters:
                    box = cl.box
                    object.__setattr__(cl, "x", box.x)
                    object.__setattr__(cl, "y", box.y)
            clusters.sort(key=lambda q: q.x * q.x + q.y * q.y)
        t3 = time.perf_counter()
        stats.update(
            n_ground=int(np.count_nonzero(ground.mask)),
            n_candidates=int(n_cand),
            n_raw_clusters=int(k),
            n_clusters=len(clusters),
            t_ground_ms=(t1 - t0) * 1e3,
            t_cluster_ms=(t2 - t1) * 1e3,
            t_filter_ms=(t3 - t2) * 1e3,
            t_total_ms=(t3 - t0) * 1e3,
        )
        return clusters
