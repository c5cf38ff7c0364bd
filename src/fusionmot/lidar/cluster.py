"""Euclidean clustering of non-ground points, footprints and L-shape box fits.

Default method (``cluster_method="euclidean"``): exact Euclidean cluster extraction (Rusu
2009, the paper's reference [14]; PCL's ``EuclideanClusterExtraction``): clusters are the
connected components of the graph that links every two points at most ``tolerance`` apart.
It is the same partition as DBSCAN with ``min_points = 1`` (tested against scipy's
``cKDTree.query_pairs`` + ``connected_components``), computed much faster, numba-compiled and
single-threaded, on a grid (the idea of grid-based DBSCAN, Gunawan 2013):

1. Points are binned into cubic cells of edge ``tolerance / sqrt(3)``, so all points of a cell
   are within ``tolerance`` of each other: a cell is one node of a union-find. The cells are
   sorted by (block of 8 x 8 columns, column, height) with one O(M) radix sort of a per-point
   key, no comparison sort.
2. Two cells can hold linked points only if their index offsets are at most 2 on every axis
   (and not a ``(2, 2, 2)`` corner). Each such pair of occupied cells is examined once, column
   by column, and the cells are joined as soon as one point pair within ``tolerance`` is found.
   Most pairs are decided without looking at points: cells already in one component are
   skipped, and so are cells whose point bounding boxes are farther apart than the
   tolerance; cells whose boxes' farthest corners are within it are joined at once.

Baseline: open3d ``cluster_dbscan`` with ``eps = tolerance`` (optionally after a voxel
downsampling), whose ``min_points > 1`` also drops isolated points as noise.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import njit
from ._scratch import Scratch

#: Above this many grid blocks (a cloud spread over kilometres) :func:`euclidean_clusters`
#: falls back to scipy rather than allocate a huge block table.
MAX_GRID_BLOCKS = 4_000_000

__all__ = [
    "euclidean_clusters",
    "clusters_in_box",
    "group_by_label",
    "group_clusters",
    "dbscan_clusters",
    "convex_hull",
    "fit_lshape",
    "cluster_statistics",
]


@njit(nogil=True, fastmath=False, inline="always")
def _find(parent, i):
    """Root of ``i`` in the union-find forest ``parent`` (path halving)."""
    while parent[i] != i:
        parent[i] = parent[parent[i]]
        i = parent[i]
    return i


@njit(nogil=True, fastmath=False)
def _radix_argsort_into(keys, max_key, order, skey, order2, skey2):
    """:func:`radix_argsort` into caller-provided int64 buffers of ``keys``' length.

    ``skey2`` may be ``keys`` itself (read only before the first pass).

    Returns ``(order, sorted_keys)``: two of the four buffers (which ones depends on the
    number of passes).
    """
    m = keys.shape[0]
    nbits = 1
    while nbits < 63 and (max_key >> nbits) > 0:
        nbits += 1
    passes = (nbits + 10) // 11
    bits = (nbits + passes - 1) // passes
    n_buckets = 1 << bits
    mask = n_buckets - 1
    pos = np.empty(n_buckets, np.int64)
    for i in range(m):
        order[i] = i
        skey[i] = keys[i]
    for p in range(passes):
        shift = p * bits
        pos[:] = 0
        for i in range(m):
            pos[(skey[i] >> shift) & mask] += 1
        total = 0
        for b in range(n_buckets):  # exclusive prefix sum: first slot of every bucket
            c = pos[b]
            pos[b] = total
            total += c
        for i in range(m):
            k = skey[i]
            d = (k >> shift) & mask
            q = pos[d]
            pos[d] = q + 1
            order2[q] = order[i]
            skey2[q] = k
        order, order2 = order2, order
        skey, skey2 = skey2, skey
    return order, skey


@njit(nogil=True, fastmath=False)
def radix_argsort(keys, max_key):
    """Stable argsort of non-negative int64 ``keys`` (all ``<= max_key``) by LSD radix sort.

    ``ceil(bits / 11)`` counting-sort passes of at most 2048 buckets each (one pass for up to
    2048 distinct values): O(M) where ``np.argsort`` is O(M log M) and not stable.

    Returns
    -------
    order : ndarray of int64, shape (M,)
        ``keys[order]`` is sorted; equal keys keep their input order.
    sorted_keys : ndarray of int64, shape (M,)
        ``keys[order]``.
    """
    m = keys.shape[0]
    order, skey = _radix_argsort_into(
        keys,
        max_key,
        np.empty(m, np.int64),
        np.empty(m, np.int64),
        np.empty(m, np.int64),
        np.empty(m, np.int64),
    )
    return order.copy(), skey.copy()


@njit(nogil=True, fastmath=True)
def _grid_cells(pts, cell, x0, y0, z0, nvy, nvz, iwork, fwork):
    """Sort points into the cells of a grid (edge ``cell``, low corner ``(x0, y0, z0)``).

    Cells are ordered by (block of 8 x 8 columns, column in the block, ``iz``): the cells of
    one ``(ix, iy)`` column are consecutive with ``iz`` increasing, and neighbouring columns
    are close in memory. One radix sort of a per-point key, no comparison sort. ``iwork``
    (int64, >= 5 M + 1) and ``fwork`` (float64, >= 3 M) are scratch; ``perm``, ``vstart``
    and ``px, py, pz`` are views of them. (fastmath, as in the kernel this was split from:
    the cell of a point on a cell face may differ from exact arithmetic, which changes no
    partition, only ``voxel_centroid`` positions, so it is kept as it was.)

    Returns
    -------
    perm : (M,) int64
        Point indices, grouped by cell; cell ``v`` holds ``perm[vstart[v]:vstart[v + 1]]``.
    vstart : (V + 1,) int64
    vix, viy, viz : (V,) int64
        Grid indices of every occupied cell.
    px, py, pz : (M,) float64
        Coordinates of ``pts[perm]``.
    box : (V, 6) float64
        Bounding box ``(x_min, x_max, y_min, y_max, z_min, z_max)`` of each cell's points.
    """
    m = pts.shape[0]
    ncy = nvy // 8 + 1
    key = iwork[:m]
    max_key = 0
    for i in range(m):
        ix = int((pts[i, 0] - x0) / cell)
        iy = int((pts[i, 1] - y0) / cell)
        iz = int((pts[i, 2] - z0) / cell)
        col = ((ix >> 3) * ncy + (iy >> 3)) * 64 + ((ix & 7) << 3) + (iy & 7)
        key[i] = col * nvz + iz
        max_key = max(max_key, key[i])
    perm, skey = _radix_argsort_into(
        key, max_key, iwork[m : 2 * m], iwork[2 * m : 3 * m], iwork[3 * m : 4 * m], key
    )
    vstart = iwork[4 * m : 5 * m + 1]
    nv = 0
    for j in range(m):
        if j == 0 or skey[j] != skey[j - 1]:
            vstart[nv] = j
            nv += 1
    vstart[nv] = m
    vstart = vstart[: nv + 1]
    px = fwork[:m]
    py = fwork[m : 2 * m]
    pz = fwork[2 * m : 3 * m]
    box = np.empty((nv, 6))
    vix = np.empty(nv, np.int64)
    viy = np.empty(nv, np.int64)
    viz = np.empty(nv, np.int64)
    for v in range(nv):
        k = skey[vstart[v]]
        col = k // nvz
        viz[v] = k - col * nvz
        blk = col >> 6
        vix[v] = (blk // ncy) * 8 + ((col >> 3) & 7)
        viy[v] = (blk % ncy) * 8 + (col & 7)
        x_lo = np.inf
        x_hi = -np.inf
        y_lo = np.inf
        y_hi = -np.inf
        z_lo = np.inf
        z_hi = -np.inf
        for j in range(vstart[v], vstart[v + 1]):
            p = perm[j]
            x = np.float64(pts[p, 0])
            y = np.float64(pts[p, 1])
            z = np.float64(pts[p, 2])
            px[j] = x
            py[j] = y
            pz[j] = z
            x_lo = min(x_lo, x)
            x_hi = max(x_hi, x)
            y_lo = min(y_lo, y)
            y_hi = max(y_hi, y)
            z_lo = min(z_lo, z)
            z_hi = max(z_hi, z)
        box[v, 0] = x_lo
        box[v, 1] = x_hi
        box[v, 2] = y_lo
        box[v, 3] = y_hi
        box[v, 4] = z_lo
        box[v, 5] = z_hi
    return perm, vstart, vix, viy, viz, px, py, pz, box


#: Column offsets ``(dx, dy)`` examined from every column: itself, then the 12 "forward"
#: neighbours within 2 cells (each unordered pair of columns is visited once).
_FORWARD_COLUMNS = (
    (0, 0),
    (0, 1),
    (0, 2),
    (1, -2),
    (1, -1),
    (1, 0),
    (1, 1),
    (1, 2),
    (2, -2),
    (2, -1),
    (2, 0),
    (2, 1),
    (2, 2),
)


@njit(nogil=True, fastmath=True)
def _union_cells(vstart, vix, viy, viz, px, py, pz, box, nvx, nvy, tol):
    """Union-find over the occupied cells: the connected components of the linking graph.

    Cells (from :func:`_grid_cells`, edge ``tol / sqrt(3)``, so all points of a cell are
    within ``tol`` of each other) are the nodes; two cells are joined when some pair of their
    points is at most ``tol`` apart. Such cells are at most 2 apart on every axis (and not at
    a ``(2, 2, 2)`` corner). Work goes column by column, first the pairs inside every column,
    then each column's cells with those of its 12 forward neighbour columns, two runs sorted
    by ``iz`` walked together. A pair is skipped when the cells are already in one component
    or when their point boxes are farther apart than ``tol``; it is joined at once when the
    boxes' farthest corners are within ``tol``; otherwise the points are compared, skipping
    the points of one cell farther than ``tol`` from the other's box. Two columns that are
    each one component after the first phase (most columns hold a few cells) are compared by
    their roots once, and their first linked pair ends the column pair. The box tests use a
    relative margin of 1e-9 on ``tol^2`` in the conservative direction, so the partition is
    exactly that of testing every pair.

    Returns
    -------
    parent : (V,) int64
        Union-find forest; the root of a component is its lowest cell index.
    """
    nv = vstart.shape[0] - 1
    tol2 = tol * tol
    lo2 = tol2 * (1.0 - 1e-9)
    hi2 = tol2 * (1.0 + 1e-9)
    # First cell of every occupied (ix, iy) column: a table of 8 x 8-column blocks, dense
    # only for the occupied blocks (small and cache friendly; one dense table over the whole
    # grid would cost a page fault per touched page). The shifts by 3 and masks with 7 are
    # // 8 and % 8.
    ncy = nvy // 8 + 1
    btab = np.full((nvx // 8 + 1) * ncy, -1, np.int64)
    nblocks = 0
    for v in range(nv):
        b = (vix[v] >> 3) * ncy + (viy[v] >> 3)
        if btab[b] < 0:
            btab[b] = nblocks
            nblocks += 1
    first = np.full((nblocks, 64), -1, np.int64)
    for v in range(nv):
        if v == 0 or vix[v] != vix[v - 1] or viy[v] != viy[v - 1]:
            ix = vix[v]
            iy = viy[v]
            first[btab[(ix >> 3) * ncy + (iy >> 3)], ((ix & 7) << 3) + (iy & 7)] = v

    # end[v]: one past the last cell of v's column
    end = np.empty(nv, np.int64)
    c1 = nv
    for v in range(nv - 1, -1, -1):
        if v + 1 < nv and (vix[v + 1] != vix[v] or viy[v + 1] != viy[v]):
            c1 = v + 1
        end[v] = c1
    parent = np.arange(nv)
    # whole[c0]: every cell of the column starting at cell c0 is in one component (known
    # after phase 0; unions only merge components, so it stays true)
    whole = np.zeros(nv, np.bool_)
    for phase in range(2):
        # phase 0: the cell pairs inside every column; phase 1: the pairs across columns.
        c0 = 0
        while c0 < nv:
            # this column's cells are c0 .. c1 - 1
            ix = vix[c0]
            iy = viy[c0]
            c1 = end[c0]
            for t in range(phase, 1 if phase == 0 else len(_FORWARD_COLUMNS)):
                dx, dy = _FORWARD_COLUMNS[t]
                jx = ix + dx
                jy = iy + dy
                if jx >= nvx or jy < 0 or jy >= nvy:
                    continue
                cb = btab[(jx >> 3) * ncy + (jy >> 3)]
                if cb < 0:
                    continue
                w0 = first[cb, ((jx & 7) << 3) + (jy & 7)]
                if w0 < 0:
                    continue
                w1 = end[w0]  # the neighbour column's cells are w0 .. w1 - 1
                corner_xy = dx == 2 and (dy == 2 or dy == -2)
                # Two columns that are each one component need one linked pair at most:
                # their roots are found once, and the first link ends the column pair.
                by_column = phase == 1 and whole[c0] and whole[w0]
                if by_column:
                    ra = _find(parent, c0)
                    rb = _find(parent, w0)
                    if ra == rb:
                        continue
                done = False
                lo = w0
                for v in range(c0, c1):
                    izv = viz[v]
                    while lo < w1 and viz[lo] < izv - 2:
                        lo += 1
                    w = lo if phase == 1 else max(lo, v + 1)  # same column: each pair once
                    if not by_column:
                        ra = -1  # root of v, found at the first candidate w
                    while w < w1:
                        dz = viz[w] - izv
                        if dz > 2:
                            break
                        if corner_xy and (dz == 2 or dz == -2):
                            w += 1
                            continue
                        if not by_column:
                            if ra < 0:
                                ra = _find(parent, v)
                            rb = _find(parent, w)
                            if ra == rb:
                                w += 1
                                continue
                        # -- link test of cells v and w (written out here: a helper function
                        # taking the arrays costs numba reference counting on every call)
                        linked = False
                        gx = max(max(box[w, 0] - box[v, 1], box[v, 0] - box[w, 1]), 0.0)
                        gy = max(max(box[w, 2] - box[v, 3], box[v, 2] - box[w, 3]), 0.0)
                        gz = max(max(box[w, 4] - box[v, 5], box[v, 4] - box[w, 5]), 0.0)
                        if gx * gx + gy * gy + gz * gz <= hi2:
                            fx = max(box[w, 1] - box[v, 0], box[v, 1] - box[w, 0])
                            fy = max(box[w, 3] - box[v, 2], box[v, 3] - box[w, 2])
                            fz = max(box[w, 5] - box[v, 4], box[v, 5] - box[w, 4])
                            linked = fx * fx + fy * fy + fz * fz <= lo2
                            i = vstart[v]
                            while not linked and i < vstart[v + 1]:
                                ex = max(max(box[w, 0] - px[i], 0.0), px[i] - box[w, 1])
                                ey = max(max(box[w, 2] - py[i], 0.0), py[i] - box[w, 3])
                                ez = max(max(box[w, 4] - pz[i], 0.0), pz[i] - box[w, 5])
                                if ex * ex + ey * ey + ez * ez <= hi2:
                                    for j in range(vstart[w], vstart[w + 1]):
                                        ddx = px[j] - px[i]
                                        ddy = py[j] - py[i]
                                        ddz = pz[j] - pz[i]
                                        if ddx * ddx + ddy * ddy + ddz * ddz <= tol2:
                                            linked = True
                                            break
                                i += 1
                        if linked:  # the lower root becomes the root of both
                            if ra < rb:
                                parent[rb] = ra
                            else:
                                parent[ra] = rb
                                ra = rb
                            if by_column:
                                done = True
                                break
                        w += 1
                    if done:
                        break
            if phase == 0:
                r = _find(parent, c0)
                one = True
                for v in range(c0 + 1, c1):
                    if _find(parent, v) != r:
                        one = False
                        break
                whole[c0] = one
            c0 = c1
    return parent


@njit(nogil=True, fastmath=True)
def _grid_euclidean(pts, tol, lo, hi, iwork, fwork):
    """Exact Euclidean clustering on a grid of cells with diagonal ``tol``; see module docs.

    ``lo, hi`` (3,) are the points' bounding box (the grid starts at ``lo``); ``iwork``
    (int64, >= 5 M + 1) and ``fwork`` (float64, >= 3 M) are scratch. Returns (labels (M,)
    int64 in [0, K), K, cell_centroids (V, 3), cell_labels (V,)).
    """
    m = pts.shape[0]
    if m == 0:
        return np.zeros(0, np.int64), 0, np.zeros((0, 3)), np.zeros(0, np.int64)
    cell = tol / math.sqrt(3.0) * (1.0 - 1e-9)
    xmin, ymin, zmin = lo[0], lo[1], lo[2]
    xmax, ymax, zmax = hi[0], hi[1], hi[2]
    nvx = int((xmax - xmin) / cell) + 1
    nvy = int((ymax - ymin) / cell) + 1
    nvz = int((zmax - zmin) / cell) + 1
    perm, vstart, vix, viy, viz, px, py, pz, box = _grid_cells(
        pts, cell, xmin, ymin, zmin, nvy, nvz, iwork, fwork
    )
    parent = _union_cells(vstart, vix, viy, viz, px, py, pz, box, nvx, nvy, tol)

    # Compact component ids (in order of first cell), per-point labels, cell centroids.
    nv = vstart.shape[0] - 1
    vlabel = np.empty(nv, np.int64)
    remap = np.full(nv, -1, np.int64)
    k = 0
    for v in range(nv):
        r = _find(parent, v)
        if remap[r] < 0:
            remap[r] = k
            k += 1
        vlabel[v] = remap[r]
    labels = np.empty(m, np.int64)
    vc = np.zeros((nv, 3))
    for v in range(nv):
        for j in range(vstart[v], vstart[v + 1]):
            labels[perm[j]] = vlabel[v]
            vc[v, 0] += px[j]
            vc[v, 1] += py[j]
            vc[v, 2] += pz[j]
        cnt = vstart[v + 1] - vstart[v]
        vc[v, 0] /= cnt
        vc[v, 1] /= cnt
        vc[v, 2] /= cnt
    return labels, k, vc, vlabel


@njit(nogil=True, fastmath=False)
def _finite_box(pts):
    """(all finite, lower corner (3,), upper corner (3,)) of an (M, 3) array, in one pass."""
    lo = np.full(3, np.inf)
    hi = np.full(3, -np.inf)
    acc = 0.0
    for i in range(pts.shape[0]):
        for j in range(3):
            v = pts[i, j]
            acc += v - v  # 0 if finite, NaN otherwise (no fastmath here)
            lo[j] = min(lo[j], v)
            hi[j] = max(hi[j], v)
    return acc == 0.0, lo, hi


def euclidean_clusters(
    xyz: np.ndarray, tolerance: float, scratch: Scratch | None = None
) -> tuple[np.ndarray, int, np.ndarray, np.ndarray]:
    """Exact Euclidean clustering (module docstring): connected components of the graph
    linking every two points closer than ``tolerance``.

    Parameters
    ----------
    xyz : ndarray, shape (M, 3)
        Finite points [m].
    tolerance : float
        Linking distance [m] (``<=`` links).
    scratch : Scratch, optional
        Where to take the temporary arrays from (reused between calls); fresh ones if None.

    Returns
    -------
    labels : ndarray of int64, shape (M,)
        Cluster id in ``[0, K)`` of every point (no noise label; filter by size afterwards).
    n_clusters : int
        ``K``.
    cell_centroids : ndarray, shape (V, 3)
        Centroid of the points of each occupied grid cell (edge ``tolerance / sqrt(3)``).
    cell_labels : ndarray of int64, shape (V,)
        Cluster id of each cell.

    Raises
    ------
    ValueError
        If ``xyz`` is not a finite (M, 3) array or ``tolerance`` is not > 0.

    Notes
    -----
    The grid's block table has one entry per 8 x 8 cell columns of the points' bounding box
    (~5000 for an 80 m region of interest). A cloud spread over kilometres would make it
    huge, so above ``MAX_GRID_BLOCKS`` (or for a height span so large that the cells' sort key
    would overflow an int64) the same partition is computed with scipy
    (``cKDTree.query_pairs`` + ``connected_components``; slower, no cell centroids).
    """
    pts = np.ascontiguousarray(xyz, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"xyz must have shape (M, 3), got {pts.shape}")
    if not (np.isfinite(tolerance) and tolerance > 0):
        raise ValueError(f"tolerance must be > 0, got {tolerance!r}")
    finite, lo, hi = _finite_box(pts)
    if not finite:
        raise ValueError("xyz must be finite (drop NaN/inf rows first)")
    return clusters_in_box(pts, float(tolerance), lo, hi, scratch)


def clusters_in_box(
    pts: np.ndarray, tolerance: float, lo: np.ndarray, hi: np.ndarray, scratch: Scratch | None
) -> tuple[np.ndarray, int, np.ndarray, np.ndarray]:
    """:func:`euclidean_clusters` without the input checks, for callers that already have
    the bounding box ``lo, hi`` (3,) of their finite, C-contiguous float64 (M, 3) points."""
    if pts.shape[0] == 0:
        return np.zeros(0, np.int64), 0, np.zeros((0, 3)), np.zeros(0, np.int64)
    span_x, span_y, span_z = (float(hi[j] - lo[j]) for j in range(3))
    cell = tolerance / math.sqrt(3.0)
    blocks = (math.floor(span_x / (8.0 * cell)) + 2.0) * (math.floor(span_y / (8.0 * cell)) + 2.0)
    # the cell sort key is (block * 64 + column) * n_z + iz: it must fit an int64
    if blocks > MAX_GRID_BLOCKS or blocks * 64.0 * (span_z / cell + 2.0) > 2.0**62:
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import connected_components
        from scipy.spatial import cKDTree

        pairs = cKDTree(pts).query_pairs(tolerance, output_type="ndarray")
        n = pts.shape[0]
        graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
        k, labels = connected_components(graph, directed=False)
        return labels.astype(np.int64), int(k), np.zeros((0, 3)), np.zeros(0, np.int64)
    m = pts.shape[0]
    if scratch is None:
        scratch = Scratch()
    labels, k, vc, vlabel = _grid_euclidean(
        pts,
        tolerance,
        lo,
        hi,
        scratch.get("cluster_int", 5 * m + 1, np.int64),
        scratch.get("cluster_float", 3 * m, np.float64),
    )
    return labels, int(k), vc, vlabel


def dbscan_clusters(
    xyz: np.ndarray, eps: float, min_points: int, voxel_size: float = 0.0
) -> tuple[np.ndarray, int]:
    """open3d ``cluster_dbscan`` (baseline), optionally on voxel centroids.

    Returns ``labels`` (M,) with -1 for DBSCAN noise, and the number of clusters. With
    ``voxel_size > 0`` the points are replaced by their voxel centroids (computed here with
    numpy so every point keeps its voxel) before DBSCAN and get their voxel's label.
    """
    import open3d as o3d

    pts = np.ascontiguousarray(xyz, dtype=np.float64)
    if pts.shape[0] == 0:
        return np.zeros(0, np.int64), 0
    inverse = None
    if voxel_size > 0:
        keys = np.floor((pts - pts.min(axis=0)) / voxel_size).astype(np.int64)
        _, inverse, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
        inverse = inverse.reshape(-1)
        sums = np.zeros((counts.shape[0], 3))
        np.add.at(sums, inverse, pts)
        pts = sums / counts[:, None]
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    labels = np.asarray(pcd.cluster_dbscan(eps=eps, min_points=min_points), dtype=np.int64)
    if inverse is not None:
        labels = labels[inverse]
    n = int(labels.max()) + 1 if labels.size else 0
    return labels, n


@njit(nogil=True, fastmath=False)
def group_by_label(labels, k):
    """Stable O(M + K) grouping of labels in ``[-1, K)`` (-1 = unclustered, sorted last).

    Returns ``(order, start)``: the points of cluster ``c`` are ``order[start[c]:start[c+1]]``.
    (A separate function from :func:`fusionmot.lidar.ground._counting_sort` on purpose: numba
    0.68 mis-boxes the arrays returned to Python by a cached function that other cached
    functions also call.)
    """
    counts = np.zeros(k + 2, np.int64)
    for lab in labels:
        counts[(lab if lab >= 0 else k) + 1] += 1
    for c in range(k + 1):
        counts[c + 1] += counts[c]
    start = counts[: k + 2].copy()
    pos = counts[: k + 1].copy()
    order = np.empty(labels.shape[0], np.int64)
    for i in range(labels.shape[0]):
        c = labels[i] if labels[i] >= 0 else k
        order[pos[c]] = i
        pos[c] += 1
    return order, start


@njit(nogil=True, fastmath=False)
def _cluster_stats(pts, labels, k, vc, vlabel, aux, aux_rows):
    """Per-cluster count, point sums, z range, xy bounding box, cell-centroid sums, max aux.

    Point ``i``'s aux value is ``aux[aux_rows[i]]``, or ``aux[i]`` when ``aux_rows`` is
    empty. Sums run in point order (no fastmath), so they are reproducible.
    """
    cnt = np.zeros(k, np.int64)
    amax = np.full(k, -np.inf)
    s = np.zeros((k, 3))
    zlo = np.full(k, np.inf)
    zhi = np.full(k, -np.inf)
    bb = np.empty((k, 4))
    for c in range(k):
        bb[c, 0] = np.inf
        bb[c, 1] = -np.inf
        bb[c, 2] = np.inf
        bb[c, 3] = -np.inf
    indirect = aux_rows.shape[0] > 0
    for i in range(pts.shape[0]):
        c = labels[i]
        if c < 0:
            continue
        cnt[c] += 1
        for j in range(3):
            s[c, j] += pts[i, j]
        zlo[c] = min(zlo[c], pts[i, 2])
        zhi[c] = max(zhi[c], pts[i, 2])
        bb[c, 0] = min(bb[c, 0], pts[i, 0])
        bb[c, 1] = max(bb[c, 1], pts[i, 0])
        bb[c, 2] = min(bb[c, 2], pts[i, 1])
        bb[c, 3] = max(bb[c, 3], pts[i, 1])
        amax[c] = max(amax[c], aux[aux_rows[i]] if indirect else aux[i])
    vs = np.zeros((k, 2))
    vn = np.zeros(k, np.int64)
    for v in range(vc.shape[0]):
        c = vlabel[v]
        if c < 0:
            continue
        vs[c, 0] += vc[v, 0]
        vs[c, 1] += vc[v, 1]
        vn[c] += 1
    return cnt, s, zlo, zhi, bb, vs, vn, amax


@njit(nogil=True, fastmath=False)
def group_clusters(pts, labels, keep, rows):
    """The points of the clusters ``keep``, grouped by cluster (one stable counting sort).

    Parameters
    ----------
    pts : (M, 3) float64
        Labelled points [m].
    labels : (M,) int64
        Cluster id of every point (< 0: none).
    keep : (J,) int64
        Cluster ids to gather, in output order.
    rows : (M,) int64
        A row number carried along with every point.

    Returns
    -------
    points : (P, 3) float64
        The points of the kept clusters; cluster ``keep[j]`` holds
        ``points[start[j]:start[j + 1]]``, in input order.
    point_rows : (P,) int64
        ``rows`` of those points.
    start : (J + 1,) int64
    """
    k = 0
    for c in keep:
        k = max(k, c + 1)
    for c in labels:
        k = max(k, c + 1)
    slot = np.full(k, -1, np.int64)
    for j in range(keep.shape[0]):
        slot[keep[j]] = j
    start = np.zeros(keep.shape[0] + 1, np.int64)
    for c in labels:
        if c >= 0 and slot[c] >= 0:
            start[slot[c] + 1] += 1
    for j in range(keep.shape[0]):
        start[j + 1] += start[j]
    pos = start[:-1].copy()
    out = np.empty((start[-1], 3))
    out_rows = np.empty(start[-1], np.int64)
    for i in range(pts.shape[0]):
        c = labels[i]
        if c < 0 or slot[c] < 0:
            continue
        q = pos[slot[c]]
        pos[slot[c]] = q + 1
        out[q, 0] = pts[i, 0]
        out[q, 1] = pts[i, 1]
        out[q, 2] = pts[i, 2]
        out_rows[q] = rows[i]
    return out, out_rows, start


def cluster_statistics(
    xyz: np.ndarray,
    labels: np.ndarray,
    n_clusters: int,
    cell_centroids: np.ndarray | None = None,
    cell_labels: np.ndarray | None = None,
    aux: np.ndarray | None = None,
    aux_rows: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """Per-cluster statistics of labelled points (label < 0 = unclustered).

    Returns a dict of arrays indexed by cluster id: ``count`` (K,), ``mean`` (K, 3),
    ``z_min``, ``z_max`` (K,), ``bbox`` (K, 4) as ``(x_min, x_max, y_min, y_max)``,
    ``cell_mean`` (K, 2), the mean of the cluster's cell centroids (the point mean's xy when
    no cells are given), and ``aux_max`` (K,), the per-cluster maximum of ``aux`` (e.g. the
    height above ground; -inf when not given). With ``aux_rows`` (M,), point ``i``'s value is
    ``aux[aux_rows[i]]`` (``aux`` then covers a larger cloud), else ``aux[i]``.
    """
    pts = np.ascontiguousarray(xyz, dtype=np.float64)
    if cell_centroids is None or cell_labels is None:
        cell_centroids = np.zeros((0, 3))
        cell_labels = np.zeros(0, np.int64)
    if aux is None:
        aux = np.full(pts.shape[0], -np.inf)
        aux_rows = None
    cnt, s, zlo, zhi, bb, vs, vn, amax = _cluster_stats(
        pts,
        np.asarray(labels, np.int64),
        int(n_clusters),
        np.ascontiguousarray(cell_centroids, np.float64),
        np.asarray(cell_labels, np.int64),
        np.ascontiguousarray(aux, np.float64),
        np.zeros(0, np.int64) if aux_rows is None else np.asarray(aux_rows, np.int64),
    )
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = s / cnt[:, None]
        vmean = np.where(vn[:, None] > 0, vs / np.maximum(vn, 1)[:, None], mean[:, :2])
    return {
        "count": cnt,
        "mean": mean,
        "z_min": zlo,
        "z_max": zhi,
        "bbox": bb,
        "cell_mean": vmean,
        "aux_max": amax,
    }


def convex_hull(xy: np.ndarray) -> np.ndarray:
    """2D convex hull by Andrew's monotone chain.

    Parameters
    ----------
    xy : ndarray, shape (K, 2)

    Returns
    -------
    ndarray, shape (H, 2)
        Hull vertices counter-clockwise, no repeated first vertex. Degenerate inputs (fewer
        than 3 distinct points, or collinear points) return the distinct extreme points.
    """
    pts = np.unique(np.asarray(xy, dtype=np.float64).reshape(-1, 2), axis=0)  # sorted x, y
    if pts.shape[0] < 3:
        return pts

    def half(seq: np.ndarray) -> list[np.ndarray]:
        chain: list[np.ndarray] = []
        for p in seq:
            while len(chain) >= 2:
                o, a = chain[-2], chain[-1]
                if (a[0] - o[0]) * (p[1] - o[1]) - (a[1] - o[1]) * (p[0] - o[0]) > 0:
                    break
                chain.pop()
            chain.append(p)
        return chain

    lower = half(pts)
    upper = half(pts[::-1])
    hull = np.array(lower[:-1] + upper[:-1])
    return hull


@njit(nogil=True, fastmath=True, inline="always")
def _extents(x, y, c, s, stride):
    """(lo1, hi1, lo2, hi2): ranges of every ``stride``-th point projected on ``e1 = (c, s)``
    and ``e2 = (-s, c)``."""
    lo1 = np.inf
    hi1 = -np.inf
    lo2 = np.inf
    hi2 = -np.inf
    for i in range(0, x.shape[0], stride):
        c1 = x[i] * c + y[i] * s
        c2 = -x[i] * s + y[i] * c
        lo1 = min(lo1, c1)
        hi1 = max(hi1, c1)
        lo2 = min(lo2, c2)
        hi2 = max(hi2, c2)
    return lo1, hi1, lo2, hi2


@njit(nogil=True, fastmath=True)
def _lshape(x, y, step, d0, max_points):
    """Numba core of :func:`fit_lshape`: best heading in radians and the rectangle."""
    n = x.shape[0]
    stride = max(1, n // max_points)
    n_angles = int(math.ceil(0.5 * math.pi / step - 1e-9))
    best = -1.0
    best_t = 0.0
    for a in range(n_angles):
        t = a * step
        c = math.cos(t)
        s = math.sin(t)
        lo1, hi1, lo2, hi2 = _extents(x, y, c, s, stride)
        score = 0.0
        for i in range(0, n, stride):
            c1 = x[i] * c + y[i] * s
            c2 = -x[i] * s + y[i] * c
            d1 = min(hi1 - c1, c1 - lo1)
            d2 = min(hi2 - c2, c2 - lo2)
            score += 1.0 / max(min(d1, d2), d0)
        if score > best:
            best = score
            best_t = t
    # rectangle of every point at the chosen heading
    c = math.cos(best_t)
    s = math.sin(best_t)
    lo1, hi1, lo2, hi2 = _extents(x, y, c, s, 1)
    m1 = 0.5 * (lo1 + hi1)
    m2 = 0.5 * (lo2 + hi2)
    return m1 * c - m2 * s, m1 * s + m2 * c, hi1 - lo1, hi2 - lo2, best_t


def fit_lshape(
    xy: np.ndarray, step_deg: float = 1.0, d0: float = 0.01, max_points: int = 512
) -> tuple[float, float, float, float, float]:
    """Search-based rectangle (L-shape) fit with the closeness criterion.

    After Zhang et al., "Efficient L-shape fitting for vehicle detection using laser
    scanners" (IV 2017): for each heading ``theta`` in ``[0, 90)`` degrees (step
    ``step_deg``) the points are projected on ``e1 = (cos, sin)`` and ``e2 = (-sin, cos)``;
    each point's distance to the nearer of the two closest rectangle edges is
    ``d = min(d1, d2)`` with ``d_k = min(max c_k - c_k, c_k - min c_k)``, and the score is
    ``sum 1 / max(d, d0)``. The best heading's bounding rectangle (of all the points) is
    returned. Clusters of more than ``max_points`` points are scored on an even subsample.

    Parameters
    ----------
    xy : ndarray, shape (K, 2)
        Footprint points [m], ``K >= 1``.
    step_deg : float
        Heading search step [deg].
    d0 : float
        Floor of the edge distance [m], so points exactly on an edge do not dominate.
    max_points : int
        Largest number of points used to score the headings.

    Returns
    -------
    (cx, cy, length, width, psi) : tuple of float
        Rectangle centre [m], its sides with ``length >= width`` [m], and the heading of the
        long side in ``(-pi/2, pi/2]`` [rad] (a rectangle has no front).
    """
    pts = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    if pts.shape[0] == 0:
        raise ValueError("fit_lshape needs at least one point, got shape (0, 2)")
    cx, cy, ext1, ext2, psi = _lshape(
        np.ascontiguousarray(pts[:, 0]),
        np.ascontiguousarray(pts[:, 1]),
        math.radians(step_deg),
        d0,
        int(max_points),
    )
    if ext2 > ext1:
        ext1, ext2 = ext2, ext1
        psi += 0.5 * math.pi
    if psi > 0.5 * math.pi:
        psi -= math.pi
    return float(cx), float(cy), float(ext1), float(ext2), float(psi)
