"""Ground removal: a concentric-zone polar grid of local planes, plus two baselines.

The default method (``ground_method="grid"``) is this package's own; it follows the idea of
Patchwork / Patchwork++ (Lim et al. 2021; Lee et al. 2022, the kind of method the paper's
reference [13] describes) but is written from scratch, numba-compiled and single-threaded
(a few milliseconds for a 124k-point HDL-64E scan, several times less than Patchwork++;
``benchmarks/bench_lidar.py`` measures both):

1. **Binning.** Each point goes to a bin of a polar grid of concentric zones
   (``zone_radii``); zone ``k`` has ``zone_rings[k]`` rings and ``zone_sectors[k]`` azimuth
   sectors, so bins stay a few metres wide at every range. No ring index or scan pattern is
   used, so a 360-degree spinning HDL-64E and 120-degree solid-state units are treated alike
   (empty sectors are simply empty).
2. **Local plane fit.** In each bin with at least ``min_bin_points`` points, the mean of the
   ``lpr_points`` lowest heights is the *lowest point representative* ``z_lpr``; the points
   with ``z < z_lpr + seed_height`` seed a plane ``z = z0 + a x + b y``, fitted by least
   squares with a ridge ``plane_ridge * m * (a^2 + b^2)`` on the slopes (vertical residuals
   are what matter for ground, and the ridge keeps a bin spanned by one scan line level
   rather than arbitrarily tilted, which plain least squares or PCA would do). Its unit
   normal ``n`` (``n_z > 0``) and offset ``d`` give the signed height ``n . p + d``. The
   plane is refit ``plane_iterations`` times on the points with
   ``|n . p + d| < ground_threshold / 2`` (tighter than the classification threshold, so the
   bottom rows of an object standing in the bin do not lift the plane); dense bins are refit
   on an even subsample of at most ``FIT_POINTS`` points. A plane supported by fewer than
   ``min_plane_support`` of the bin's points is a fit to stray returns below the road
   (multipath mirror points under a cyclist or car, seen on KITTI): they are excluded and
   the plane refit.
3. **Consistency walk.** Rings are visited from the inside out. A bin keeps its own plane
   only if it is upright (``n_z >= cos(max_tilt)``) and its height at the bin centre ``c``
   is within ``[-2 tol, +tol]`` of the inner neighbour's final plane extrapolated to ``c``,
   with ``tol = max_step + max_grade_change * |c - c_inner|``; otherwise (a bin whose lowest
   points are a car roof, a wall, or too few points) it inherits the inner neighbour's plane.
   The innermost ring is compared with a consensus plane of the upright bins within
   ``reference_radius``: each bin proposes its own plane and a level plane at its height, the
   proposal that most bins agree with (within ``max_step``) is refit by least squares on
   them. So a vehicle on a grade starts on the grade, and a car parked right beside the
   sensor (whose bins are the nearest and may hold no ground at all) cannot tilt it.
   Extrapolating the neighbour's plane carries the road grade outwards, so slopes and crowned
   roads are followed while objects are not mistaken for ground. Nothing assumes the ground is at
   ``z = 0`` or at a known sensor height.
4. **Classification.** Every point gets its signed height ``h = n . p + d`` above its bin's
   final plane; ground is ``h < ground_threshold`` (points below the plane, e.g. multipath
   returns, count as ground).

Baselines: Patchwork++ (``pypatchworkpp``, imported lazily) and one global open3d RANSAC
plane, which fails on slopes and is there to show it.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from .._jit import njit
from ._scratch import Scratch
from .config import LidarConfig

__all__ = [
    "GroundResult",
    "PolarGrid",
    "GridGround",
    "PatchworkGround",
    "RansacGround",
    "make_ground",
]

log = logging.getLogger(__name__)

TWO_PI = 2.0 * math.pi
#: Largest number of points a local plane refit uses (dense bins are subsampled evenly).
FIT_POINTS = 256


@dataclass(frozen=True)
class GroundResult:
    """Output of a ground segmenter.

    Attributes
    ----------
    mask : ndarray of bool, shape (N,)
        True for ground points.
    height : ndarray of float64, shape (N,)
        Signed height of each point above the local ground model [m] (the local plane for
        ``grid``, the global plane for ``ransac``, the estimated sensor-height plane for
        ``patchworkpp``). Used to drop canopies above ``max_height_above_ground``.
    """

    mask: np.ndarray
    height: np.ndarray


@dataclass(frozen=True)
class PolarGrid:
    """Ring/sector tables of the concentric-zone polar grid (built from a LidarConfig).

    Attributes
    ----------
    zone_radii : ndarray, shape (Z+1,)
    zone_ring_start : ndarray of int64, shape (Z,)
        Global index of each zone's first ring.
    zone_ring_width : ndarray, shape (Z,)
    ring_r0, ring_r1 : ndarray, shape (R,)
        Inner/outer radius of each ring [m].
    ring_nsec : ndarray of int64, shape (R,)
    ring_offset : ndarray of int64, shape (R,)
        Bin index of each ring's first sector; bins are numbered ring-major.
    n_bins : int
    """

    zone_radii: np.ndarray
    zone_ring_start: np.ndarray
    zone_ring_width: np.ndarray
    ring_r0: np.ndarray
    ring_r1: np.ndarray
    ring_nsec: np.ndarray
    ring_offset: np.ndarray
    n_bins: int

    @classmethod
    def from_config(cls, cfg: LidarConfig) -> PolarGrid:
        radii = np.asarray(cfg.zone_radii, dtype=np.float64)
        rings = np.asarray(cfg.zone_rings, dtype=np.int64)
        secs = np.asarray(cfg.zone_sectors, dtype=np.int64)
        widths = np.diff(radii) / rings
        r0, r1, nsec = [], [], []
        for k in range(len(rings)):
            for j in range(rings[k]):
                r0.append(radii[k] + j * widths[k])
                r1.append(radii[k] + (j + 1) * widths[k])
                nsec.append(secs[k])
        nsec_arr = np.asarray(nsec, dtype=np.int64)
        offset = np.concatenate([[0], np.cumsum(nsec_arr)[:-1]]).astype(np.int64)
        return cls(
            zone_radii=radii,
            zone_ring_start=np.concatenate([[0], np.cumsum(rings)[:-1]]).astype(np.int64),
            zone_ring_width=widths,
            ring_r0=np.asarray(r0),
            ring_r1=np.asarray(r1),
            ring_nsec=nsec_arr,
            ring_offset=offset,
            n_bins=int(nsec_arr.sum()),
        )


# --------------------------------------------------------------------------------------
# numba kernels
# --------------------------------------------------------------------------------------


@njit(nogil=True, fastmath=True, inline="always")
def fast_atan2(y, x):
    """atan2 to about 1e-5 rad (odd minimax polynomial on [0, 1]); enough for binning.

    Branch-free (so that loops calling it vectorise); ``fast_atan2(0, 0) = 0``.
    """
    ax = abs(x)
    ay = abs(y)
    mx = max(ax, ay)
    t = min(ax, ay) / (mx if mx > 0.0 else 1.0)
    t2 = t * t
    r = t * (0.9998660 + t2 * (-0.3302995 + t2 * (0.1801410 + t2 * (-0.0851330 + t2 * 0.0208351))))
    if ay > ax:
        r = 0.5 * math.pi - r
    if x < 0.0:
        r = math.pi - r
    if y < 0.0:
        r = -r
    return r


@njit(nogil=True, fastmath=False)
def split_columns(pts, x, y, z):
    """Copy the first three columns of ``pts`` (N, >=3) into ``x, y, z`` (N,), same dtype.

    Later passes then read contiguous arrays, which vectorise (strided rows of a (N, 4) scan
    do not). Returns True when every coordinate is finite (``v - v`` is 0 for a finite ``v``
    and NaN otherwise; no fastmath here).
    """
    acc = 0.0
    for i in range(pts.shape[0]):
        a = pts[i, 0]
        b = pts[i, 1]
        c = pts[i, 2]
        x[i] = a
        y[i] = b
        z[i] = c
        acc += np.float64((a - a) + (b - b) + (c - c))
    return acc == 0.0


@njit(nogil=True, fastmath=False)
def _rings(r, zone_radii, zone_ring_start, zone_ring_width, n_rings, ring):
    """Ring of every radius ``r`` (N,) [m], already clamped into the grid, into ``ring`` (N,).

    Zone by zone from the inside out, for the radii at or beyond the zone's inner edge, so
    the last zone written is the radius's zone (the edges increase). No fastmath: it would
    turn the division by the zone's ring width into a multiplication by its reciprocal,
    which moves radii lying exactly on a ring edge to the ring below.
    """
    n_zones = zone_radii.shape[0] - 1
    for k in range(n_zones):
        edge = zone_radii[k]
        width = zone_ring_width[k]
        first = zone_ring_start[k]
        last = zone_ring_start[k + 1] - 1 if k < n_zones - 1 else n_rings - 1
        for i in range(r.shape[0]):
            if r[i] >= edge:
                ring[i] = min(first + int((r[i] - edge) / width), last)


@njit(nogil=True, fastmath=True)
def _bin_points(
    x,
    y,
    zone_radii,
    zone_ring_start,
    zone_ring_width,
    ring_nsec,
    ring_offset,
    n_bins,
    r_clamped,
    azimuth,
    ring,
    bins,
):
    """Polar-grid bin of every point, and where each bin starts in bin order.

    Parameters
    ----------
    x, y : (N,) float32 or float64
        Coordinates [m]; the radius is computed in their own precision.
    r_clamped, azimuth : (N,) float64
        Scratch: the radius clamped into the grid [m] and the azimuth + pi [rad].
    ring : (N,) int32
        Scratch: the ring of every point.
    bins : (N,) int32
        Output: ``bins[i]`` is the bin of point ``i``; the radius is clamped into the grid,
        so every point has a bin.

    Returns
    -------
    start : (n_bins + 1,) int64
        Bin ``b`` holds ``start[b + 1] - start[b]`` points.

    Notes
    -----
    One simple loop per step, so that most vectorise: radius and azimuth; the ring
    (:func:`_rings`); the sector; the bin counts.
    """
    n = x.shape[0]
    n_zones = zone_radii.shape[0] - 1
    r_min = zone_radii[0]
    r_max = zone_radii[n_zones]
    for i in range(n):
        r = np.float64(math.sqrt(x[i] * x[i] + y[i] * y[i]))
        r_clamped[i] = r_min if r < r_min else (r_max - 1e-9 if r >= r_max else r)
        azimuth[i] = fast_atan2(y[i], x[i]) + math.pi
    _rings(r_clamped, zone_radii, zone_ring_start, zone_ring_width, ring_nsec.shape[0], ring)
    for i in range(n):
        g = ring[i]
        ns = ring_nsec[g]
        s = min(int(azimuth[i] * ns / (2.0 * math.pi)), ns - 1)
        bins[i] = ring_offset[g] + s
    start = np.zeros(n_bins + 1, np.int64)
    for i in range(n):
        start[bins[i] + 1] += 1
    for b in range(n_bins):
        start[b + 1] += start[b]
    return start


@njit(nogil=True, fastmath=False)
def _scatter_by_bin(x, y, z, bins, start, xs, ys, zs):
    """Copy the coordinates into bin order (a stable counting sort, read sequentially).

    ``xs[start[b]:start[b + 1]]`` (and ``ys``, ``zs``; float64 scratch of length N) are
    then the points of bin ``b``, in input order.
    """
    pos = start[:-1].copy()
    for i in range(x.shape[0]):
        b = bins[i]
        q = pos[b]
        pos[b] = q + 1
        xs[q] = x[i]
        ys[q] = y[i]
        zs[q] = z[i]


#: "No limit" for the band / height cap of :func:`_fit_plane` (finite: under fastmath the
#: compiler may assume that no value is infinite).
_NO_LIMIT = 1e300


@njit(nogil=True, fastmath=True)
def _fit_plane(xs, ys, zs, excl, plane, band, zcap, ridge, thr):
    """Ridge least-squares plane ``z = mz + a (x - mx) + b (y - my)`` through selected points.

    ``xs, ys, zs, excl`` are one bin's points (or an even subsample of them) and exclusion
    flags, shape (m,). The points not excluded are selected by ``plane = (nx, ny, nz, d)``,
    ``band`` and ``zcap``: those with ``|n . p + d| < band`` and ``z <= zcap`` (seeds:
    ``band = _NO_LIMIT`` and ``zcap`` the seed height; refits: ``zcap = _NO_LIMIT``). The fit
    minimises ``sum (z_j - mz - a dx_j - b dy_j)^2 + ridge * m * (a^2 + b^2)`` over the ``m``
    selected points (``dx = x - mean x``): the ridge term pulls the slope towards horizontal
    when the points barely span the bin (one scan line at long range lies almost on a curve,
    where a plain fit, or PCA, would pick an arbitrary tilt). One pass of sums, taken relative
    to the first point (well conditioned far from the origin), written without branches so
    that it vectorises. Also counts the points within ``thr`` of the *selecting* plane (its
    support). Returns ``(nx, ny, nz, d, ok, support)``.
    """
    pnx, pny, pnz, pd = plane
    ox = xs[0]
    oy = ys[0]
    oz = zs[0]
    m = 0
    support = 0
    sx = 0.0
    sy = 0.0
    sz = 0.0
    sxx = 0.0
    sxy = 0.0
    syy = 0.0
    sxz = 0.0
    syz = 0.0
    for j in range(xs.shape[0]):
        x = xs[j]
        y = ys[j]
        z = zs[j]
        use = not excl[j]
        dist = pnx * x + pny * y + pnz * z + pd
        support += use & (abs(dist) < thr)
        sel = use & (dist < band) & (dist > -band) & (z <= zcap)
        w = 1.0 if sel else 0.0
        dx = w * (x - ox)
        dy = w * (y - oy)
        dz = w * (z - oz)
        sx += dx
        sy += dy
        sz += dz
        sxx += dx * dx
        sxy += dx * dy
        syy += dy * dy
        sxz += dx * dz
        syz += dy * dz
        m += sel
    if m < 3:
        return 0.0, 0.0, 1.0, 0.0, False, support
    mx = sx / m
    my = sy / m
    mz = sz / m
    cxx = sxx - m * mx * mx
    cxy = sxy - m * mx * my
    cyy = syy - m * my * my
    cxz = sxz - m * mx * mz
    cyz = syz - m * my * mz
    lam = ridge * m
    a11 = cxx + lam
    a22 = cyy + lam
    det = a11 * a22 - cxy * cxy
    if det <= 0.0:
        return 0.0, 0.0, 1.0, -(mz + oz), True, support
    a = (a22 * cxz - cxy * cyz) / det
    b = (a11 * cyz - cxy * cxz) / det
    inv = 1.0 / math.sqrt(1.0 + a * a + b * b)
    nx = -a * inv
    ny = -b * inv
    nz = inv
    d = -(nx * (mx + ox) + ny * (my + oy) + nz * (mz + oz))
    return nx, ny, nz, d, True, support



@njit(nogil=True, fastmath=True)
def _ls_plane(x, y, h, keep, ridge):
    """Ridge least-squares ``h = a x + b y + c`` over the kept entries; (a, b, c, count)."""
    k = 0
    sx = 0.0
    sy = 0.0
    sh = 0.0
    for j in range(h.shape[0]):
        if keep[j]:
            sx += x[j]
            sy += y[j]
            sh += h[j]
            k += 1
    if k == 0:
        return 0.0, 0.0, 0.0, 0
    mx = sx / k
    my = sy / k
    mh = sh / k
    cxx = 0.0
    cxy = 0.0
    cyy = 0.0
    cxh = 0.0
    cyh = 0.0
    for j in range(h.shape[0]):
        if keep[j]:
            dx = x[j] - mx
            dy = y[j] - my
            dh = h[j] - mh
            cxx += dx * dx
            cxy += dx * dy
            cyy += dy * dy
            cxh += dx * dh
            cyh += dy * dh
    a11 = cxx + ridge * k
    a22 = cyy + ridge * k
    det = a11 * a22 - cxy * cxy
    a = 0.0
    b = 0.0
    if det > 0.0:
        a = (a22 * cxh - cxy * cyh) / det
        b = (a11 * cyh - cxy * cxh) / det
    return a, b, mh - a * mx - b * my, k


@njit(nogil=True, fastmath=True)
def _reference_plane(x, y, h, sa, sb, max_step, ridge):
    """Consensus plane ``h = a x + b y + c`` through the centre heights of bins.

    ``(x, y, h)`` are bin centres and their local planes' heights there, ``(sa, sb)`` the
    local planes' slopes. Every bin proposes two candidates, its own plane and a level plane
    at its height; the candidate with the most bins within ``max_step`` wins (ties: the
    lower one, since objects stand above the road), then a least-squares refit on its
    inliers, trimmed once more at ``max_step``. Deterministic, and robust both to bins on
    objects and to their leverage (a car beside the vehicle, whose bins are the nearest).
    Returns ``(a, b, c)``; ``(0, 0, median h)`` for fewer than 3 bins.
    """
    m = h.shape[0]
    if m < 3:  # the median of at most two heights (np.median would cost seconds of compile)
        return 0.0, 0.0, (0.0 if m == 0 else (h[0] if m == 1 else (h[0] + h[1]) / 2))
    best_n = -1
    best_c0 = np.inf
    ba = 0.0
    bb = 0.0
    bc = 0.0
    for i in range(2 * m):
        j = i // 2
        ca = sa[j] if i % 2 == 0 else 0.0
        cb = sb[j] if i % 2 == 0 else 0.0
        cc = h[j] - ca * x[j] - cb * y[j]
        n_in = 0
        for q in range(m):
            if abs(h[q] - (ca * x[q] + cb * y[q] + cc)) <= max_step:
                n_in += 1
        if n_in > best_n or (n_in == best_n and cc < best_c0):
            best_n = n_in
            best_c0 = cc
            ba = ca
            bb = cb
            bc = cc
    keep = np.empty(m, dtype=np.bool_)
    for _ in range(2):
        for q in range(m):
            keep[q] = abs(h[q] - (ba * x[q] + bb * y[q] + bc)) <= max_step
        a, b, c, k = _ls_plane(x, y, h, keep, ridge)
        if k < 3:
            break
        ba, bb, bc = a, b, c
    return ba, bb, bc


@njit(nogil=True, fastmath=True)
def _bin_plane(
    xs,
    ys,
    zs,
    excl,
    low,
    sub,
    sub_excl,
    lpr_points,
    seed_height,
    refit,
    threshold,
    iterations,
    ridge,
    min_support,
):
    """Local plane of one bin's points ``xs, ys, zs`` (m,) (see the module docstring, step 2).

    A plane that fewer than ``min_support`` of the bin's points support (within
    ``threshold``) lies on a few stray returns below the road (multipath "mirror" points
    under a vehicle or cyclist): those points and everything under the plane are excluded
    and the fit is redone, at most twice. ``excl`` (m,) bool must be all False on entry and is
    all False again on return; ``low`` (>= lpr_points), ``sub`` (3, >= 2 FIT_POINTS) and
    ``sub_excl`` (>= 2 FIT_POINTS) are scratch. Returns ``(nx, ny, nz, d, ok)``.
    """
    m = xs.shape[0]
    # Dense near-range bins are refitted on an even subsample (every ``stride``-th point, at
    # most 2 FIT_POINTS of them); the lowest-point search, the seed fit and the
    # classification always use every point.
    stride = max(1, m // FIT_POINTS)
    n_sub = (m + stride - 1) // stride
    nx, ny, nz, d, ok = 0.0, 0.0, 1.0, 0.0, False
    excluded = False
    for _attempt in range(3):
        # lowest point representative: mean of the k lowest heights (insertion selection)
        k = lpr_points
        nlow = 0
        for j in range(m):
            if excl[j]:
                continue
            z = zs[j]
            if nlow < k:
                q = nlow
                nlow += 1
            elif z < low[k - 1]:
                q = k - 1
            else:
                continue
            while q > 0 and low[q - 1] > z:
                low[q] = low[q - 1]
                q -= 1
            low[q] = z
        if nlow < 3:
            break
        lpr = 0.0
        for j in range(nlow):
            lpr += low[j]
        lpr /= nlow
        zseed = max(lpr + seed_height, low[2])
        nx, ny, nz, d, ok, _ = _fit_plane(
            xs, ys, zs, excl, (0.0, 0.0, 1.0, 0.0), _NO_LIMIT, zseed, ridge, 0.0
        )
        if not ok:
            break
        if stride == 1:
            fx, fy, fz, fe = xs, ys, zs, excl
        else:
            for q in range(n_sub):
                sub[0, q] = xs[q * stride]
                sub[1, q] = ys[q * stride]
                sub[2, q] = zs[q * stride]
                sub_excl[q] = excl[q * stride]
            fx, fy, fz, fe = sub[0, :n_sub], sub[1, :n_sub], sub[2, :n_sub], sub_excl[:n_sub]
        support = 0
        for it in range(iterations + 1):
            # the last pass only counts the support of the final plane
            band = refit if it < iterations else 0.0
            nx2, ny2, nz2, d2, ok2, support = _fit_plane(
                fx, fy, fz, fe, (nx, ny, nz, d), band, _NO_LIMIT, ridge, threshold
            )
            if it == iterations or not ok2:
                break
            nx, ny, nz, d = nx2, ny2, nz2, d2
        if support * stride >= min_support * m:
            ok = True
            break
        for j in range(m):
            if nx * xs[j] + ny * ys[j] + nz * zs[j] + d < threshold:
                excl[j] = True
        excluded = True
    if excluded:
        excl[:] = False
    return nx, ny, nz, d, ok


@njit(nogil=True, fastmath=True)
def _grid_ground(
    x,
    y,
    z,
    zone_radii,
    zone_ring_start,
    zone_ring_width,
    ring_r0,
    ring_r1,
    ring_nsec,
    ring_offset,
    n_bins,
    lpr_points,
    seed_height,
    threshold,
    iterations,
    min_bin_points,
    cos_tilt,
    max_step,
    grade,
    reference_radius,
    ridge,
    min_support,
    bins,
    xs,
    ys,
    zs,
    excl,
    r_clamped,
    azimuth,
    ring,
):
    """Signed height of every point above its bin's final local plane; see module docs.

    ``x, y, z`` are (N,) float32/float64 coordinates; ``bins`` (int32), ``xs, ys, zs``,
    ``r_clamped``, ``azimuth`` (float64), ``excl`` (bool) and ``ring`` (int32) are scratch
    of length N (see :mod:`fusionmot.lidar._scratch`).

    Returns (height (N,) float64, ground mask (N,) bool, planes (n_bins, 4), own (n_bins,)
    bool: bin kept its own plane).
    """
    n = x.shape[0]
    start = _bin_points(
        x,
        y,
        zone_radii,
        zone_ring_start,
        zone_ring_width,
        ring_nsec,
        ring_offset,
        n_bins,
        r_clamped,
        azimuth,
        ring,
        bins,
    )
    _scatter_by_bin(x, y, z, bins, start, xs, ys, zs)
    excl[:] = False
    low = np.empty(max(lpr_points, 3))
    sub = np.empty((3, 2 * FIT_POINTS))
    sub_excl = np.zeros(2 * FIT_POINTS, dtype=np.bool_)
    refit = 0.5 * threshold  # tighter than the classification threshold: object bottoms
    # inside a bin would otherwise lift the plane

    # Pass 1: independent local plane per bin.
    fit = np.zeros((n_bins, 4))
    fitted = np.zeros(n_bins, dtype=np.bool_)
    for b in range(n_bins):
        a0 = start[b]
        a1 = start[b + 1]
        if a1 - a0 < min_bin_points:
            continue
        nx, ny, nz, d, ok = _bin_plane(
            xs[a0:a1],
            ys[a0:a1],
            zs[a0:a1],
            excl[a0:a1],
            low,
            sub,
            sub_excl,
            lpr_points,
            seed_height,
            refit,
            threshold,
            iterations,
            ridge,
            min_support,
        )
        if ok:
            fit[b, 0] = nx
            fit[b, 1] = ny
            fit[b, 2] = nz
            fit[b, 3] = d
            fitted[b] = True

    # Bin centres.
    n_rings = ring_nsec.shape[0]
    cx = np.empty(n_bins)
    cy = np.empty(n_bins)
    cr = np.empty(n_bins)
    for g in range(n_rings):
        rc = 0.5 * (ring_r0[g] + ring_r1[g])
        ns = ring_nsec[g]
        for s in range(ns):
            a = (s + 0.5) * 2.0 * math.pi / ns - math.pi
            cx[ring_offset[g] + s] = rc * math.cos(a)
            cy[ring_offset[g] + s] = rc * math.sin(a)
            cr[ring_offset[g] + s] = rc

    # Reference plane for the innermost ring: the consensus plane of the upright bins within
    # reference_radius (most of them are road near the vehicle). A plane, not a level height,
    # so that a vehicle on a grade starts the walk on the grade.
    hs = np.empty(n_bins)
    hx = np.empty(n_bins)
    hy = np.empty(n_bins)
    ha = np.empty(n_bins)
    hb = np.empty(n_bins)
    nh = 0
    for pass_ in range(2):  # near bins first; all bins if none is near
        if nh > 0:
            break
        for b in range(n_bins):
            if fitted[b] and fit[b, 2] >= cos_tilt and (pass_ == 1 or cr[b] <= reference_radius):
                hs[nh] = -(fit[b, 0] * cx[b] + fit[b, 1] * cy[b] + fit[b, 3]) / fit[b, 2]
                hx[nh] = cx[b]
                hy[nh] = cy[b]
                ha[nh] = -fit[b, 0] / fit[b, 2]
                hb[nh] = -fit[b, 1] / fit[b, 2]
                nh += 1
    ga, gb, gc = _reference_plane(hx[:nh], hy[:nh], hs[:nh], ha[:nh], hb[:nh], max_step, ridge)
    if nh == 0:
        gc = np.min(z) if n > 0 else 0.0
    inv = 1.0 / math.sqrt(1.0 + ga * ga + gb * gb)
    ref_plane = (-ga * inv, -gb * inv, inv, -gc * inv)

    # Pass 2: consistency walk, inside out.
    planes = np.zeros((n_bins, 4))
    own = np.zeros(n_bins, dtype=np.bool_)
    for g in range(n_rings):
        ns = ring_nsec[g]
        for s in range(ns):
            b = ring_offset[g] + s
            if g == 0:
                rnx, rny, rnz, rd = ref_plane
                dist_c = ring_r1[0] - ring_r0[0]
            else:
                a = (s + 0.5) * 2.0 * math.pi / ns
                si = int(a * ring_nsec[g - 1] / (2.0 * math.pi))
                if si >= ring_nsec[g - 1]:
                    si = ring_nsec[g - 1] - 1
                ib = ring_offset[g - 1] + si
                rnx = planes[ib, 0]
                rny = planes[ib, 1]
                rnz = planes[ib, 2]
                rd = planes[ib, 3]
                dist_c = math.sqrt((cx[b] - cx[ib]) ** 2 + (cy[b] - cy[ib]) ** 2)
            keep = False
            if fitted[b] and fit[b, 2] >= cos_tilt:
                h_ref = -(rnx * cx[b] + rny * cy[b] + rd) / rnz
                h_fit = -(fit[b, 0] * cx[b] + fit[b, 1] * cy[b] + fit[b, 3]) / fit[b, 2]
                tol = max_step + grade * dist_c
                dh = h_fit - h_ref
                keep = -2.0 * tol <= dh <= tol
            if keep:
                for c in range(4):
                    planes[b, c] = fit[b, c]
                own[b] = True
            else:
                planes[b, 0] = rnx
                planes[b, 1] = rny
                planes[b, 2] = rnz
                planes[b, 3] = rd

    # Pass 3: signed height of every point above its bin's plane, and the ground mask.
    height = np.empty(n)
    mask = np.empty(n, dtype=np.bool_)
    for i in range(n):
        b = bins[i]
        h = planes[b, 0] * x[i] + planes[b, 1] * y[i] + planes[b, 2] * z[i] + planes[b, 3]
        height[i] = h
        mask[i] = h < threshold
    return height, mask, planes, own


# --------------------------------------------------------------------------------------
# segmenters
# --------------------------------------------------------------------------------------


class GridGround:
    """This package's concentric-zone local-plane ground segmenter (see module docstring).

    Parameters
    ----------
    config : LidarConfig

    Notes
    -----
    The kernels' temporary arrays (about 60 bytes per point) are kept between calls, one set
    per calling thread, so that a scan does not pay page faults on fresh memory.
    """

    def __init__(self, config: LidarConfig) -> None:
        self.config = config
        self.grid = PolarGrid.from_config(config)
        #: (n_bins, 4) final planes ``(nx, ny, nz, d)`` of the last call, for inspection.
        self.last_planes: np.ndarray | None = None
        #: (n_bins,) bool, bins that kept their own fitted plane in the last call.
        self.last_own: np.ndarray | None = None
        self._scratch = Scratch()

    def __call__(self, xyz: np.ndarray) -> GroundResult:
        """Segment finite (N, >=3) points (float32 or float64; extra columns are ignored).

        Returns the ground mask and the signed heights above the local planes.
        """
        pts = np.asarray(xyz)
        if pts.dtype not in (np.float32, np.float64):
            pts = pts.astype(np.float64)
        pts = np.ascontiguousarray(pts)
        n = pts.shape[0]
        scratch = self._scratch
        x = scratch.get("x", n, pts.dtype)
        y = scratch.get("y", n, pts.dtype)
        z = scratch.get("z", n, pts.dtype)
        split_columns(pts, x, y, z)
        return self.segment_columns(x, y, z)

    def segment_columns(self, x: np.ndarray, y: np.ndarray, z: np.ndarray) -> GroundResult:
        """:meth:`__call__` for points given as three (N,) C-contiguous coordinate arrays.

        ``x, y, z`` must be finite and share one dtype, float32 or float64 (the results are
        those of the (N, 3) array of the same dtype).
        """
        c = self.config
        g = self.grid
        n = x.shape[0]
        scratch = self._scratch
        height, mask, planes, own = _grid_ground(
            x,
            y,
            z,
            g.zone_radii,
            g.zone_ring_start,
            g.zone_ring_width,
            g.ring_r0,
            g.ring_r1,
            g.ring_nsec,
            g.ring_offset,
            g.n_bins,
            c.lpr_points,
            c.seed_height,
            c.ground_threshold,
            c.plane_iterations,
            c.min_bin_points,
            math.cos(c.max_tilt_rad),
            c.max_step,
            c.max_grade_change,
            c.reference_radius,
            c.plane_ridge,
            c.min_plane_support,
            scratch.get("bins", n, np.int32),
            scratch.get("xs", n, np.float64),
            scratch.get("ys", n, np.float64),
            scratch.get("zs", n, np.float64),
            scratch.get("excl", n, np.bool_),
            scratch.get("r_clamped", n, np.float64),
            scratch.get("azimuth", n, np.float64),
            scratch.get("ring", n, np.int32),
        )
        self.last_planes = planes
        self.last_own = own
        return GroundResult(mask=mask, height=height)


def estimate_sensor_height(xyz: np.ndarray) -> float:
    """Height of the origin above the ground: minus the median of the lowest returns.

    Takes the points at 3-15 m horizontal range, the lowest 10 % of them per 10-degree
    sector, and returns ``-median(z)``. Used only to parameterise Patchwork++, which assumes
    a flat ground at ``z = -sensor_height`` near the origin.
    """
    r = np.hypot(xyz[:, 0], xyz[:, 1])
    near = xyz[(r > 3.0) & (r < 15.0)]
    if near.shape[0] < 10:
        near = xyz
    if near.shape[0] == 0:
        return 0.0
    sector = ((np.arctan2(near[:, 1], near[:, 0]) + np.pi) / np.radians(10.0)).astype(int)
    lows = []
    for s in np.unique(sector):
        z = near[sector == s, 2]
        lows.append(z[z <= np.quantile(z, 0.1)])
    return float(-np.median(np.concatenate(lows)))


class PatchworkGround:
    """Patchwork++ (``pypatchworkpp``) as a ground segmenter (baseline / optional backend).

    Patchwork++ works in the sensor frame with a flat ground near ``z = -sensor_height`` and is
    tuned for ``sensor_height = 1.723`` m (KITTI). The points are shifted vertically so that
    the ground under the origin sits at ``z = -1.723``: with ``h`` the height of the ego-frame
    origin above the ground (``config.patchwork_sensor_height``, or per scan
    :func:`estimate_sensor_height` when ``None``), ``z' = z + h - 1.723``. Its
    ``min_range``/``max_range`` follow the config. Heights are reported above the flat plane
    ``z = -h`` (Patchwork++ does not expose its per-bin planes).
    """

    #: Patchwork++'s default sensor height [m], for which its thresholds are tuned.
    NOMINAL_HEIGHT = 1.723

    def __init__(self, config: LidarConfig) -> None:
        try:
            import pypatchworkpp
        except ImportError as exc:  # pragma: no cover - environment dependent
            raise ImportError(
                "ground_method='patchworkpp' needs pypatchworkpp: pip install "
                "'fusionmot[patchwork]'"
            ) from exc
        self.config = config
        params = pypatchworkpp.Parameters()
        params.verbose = False
        params.sensor_height = self.NOMINAL_HEIGHT
        params.min_range = max(config.min_range, 0.5)
        params.max_range = config.max_range
        self._pw = pypatchworkpp.patchworkpp(params)

    def __call__(self, xyz: np.ndarray, intensity: np.ndarray | None = None) -> GroundResult:
        n = xyz.shape[0]
        if n == 0:
            return GroundResult(np.zeros(0, dtype=bool), np.zeros(0))
        h = self.config.patchwork_sensor_height
        if h is None:
            h = estimate_sensor_height(xyz)
        cloud = np.empty((n, 4))
        cloud[:, :3] = xyz
        cloud[:, 2] += h - self.NOMINAL_HEIGHT
        cloud[:, 3] = 0.0 if intensity is None else intensity
        self._pw.estimateGround(cloud)
        mask = np.zeros(n, dtype=bool)
        mask[np.asarray(self._pw.getGroundIndices(), dtype=np.int64)] = True
        return GroundResult(mask=mask, height=xyz[:, 2] + h)


class RansacGround:
    """One global plane by open3d RANSAC ``segment_plane`` (baseline; fails on slopes)."""

    def __init__(self, config: LidarConfig) -> None:
        try:
            import open3d as o3d
        except ImportError as exc:  # pragma: no cover - environment dependent
            raise ImportError(
                "ground_method='ransac' needs open3d: pip install 'fusionmot[lidar]'"
            ) from exc
        self.config = config
        self._o3d = o3d

    def __call__(self, xyz: np.ndarray) -> GroundResult:
        n = xyz.shape[0]
        if n < 3:
            return GroundResult(np.zeros(n, dtype=bool), np.full(n, np.inf))
        o3d = self._o3d
        o3d.utility.random.seed(self.config.seed)
        pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.ascontiguousarray(xyz)))
        plane, _ = pcd.segment_plane(
            distance_threshold=self.config.ransac_distance,
            ransac_n=3,
            num_iterations=self.config.ransac_iterations,
        )
        a, b, c, d = plane
        norm = math.sqrt(a * a + b * b + c * c)
        if not (norm > 0 and abs(c) / norm >= math.cos(self.config.max_tilt_rad)):
            # no plane (all points identical or collinear: open3d returns zeros, which gave NaN
            # heights) or one steeper than max_tilt_deg (a wall): no ground in this scan
            return GroundResult(np.zeros(n, dtype=bool), np.full(n, np.inf))
        sign = 1.0 if c >= 0 else -1.0
        height = sign * (xyz @ np.array([a, b, c]) + d) / norm
        return GroundResult(mask=np.abs(height) < self.config.ransac_distance, height=height)


def make_ground(config: LidarConfig) -> GridGround | PatchworkGround | RansacGround:
    """The ground segmenter named by ``config.ground_method``."""
    makers = {"grid": GridGround, "patchworkpp": PatchworkGround, "ransac": RansacGround}
    return makers[config.ground_method](config)
