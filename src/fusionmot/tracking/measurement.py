"""Measurement models of section II-D.2: row-selecting ``H`` and the sensors' noise ``R``.

* LiDAR-track pair: ``y = (x_lidar, y_lidar)``, ``H_lidar`` = rows (x, y) of the state.
* Camera-track pair: ``y = (x_cam, y_cam, psi_cam)``, ``H_cam`` = rows (x, y, psi).
* Camera-LiDAR-track group: ``y = (x_lidar, y_lidar, psi_cam)`` with ``H_cam``;
  ``R = blockdiag(R_lidar, sigma_psi_cam^2)``.

Monocular depth error grows with distance and lies along the line of sight, so the camera's
position covariance is built in polar form and rotated into the ego frame:

.. math::

    R_{xy} = B \\,\\mathrm{diag}(\\sigma_d(r)^2, \\sigma_l(r)^2)\\, B^T, \\quad
    \\sigma_d(r) = a_d + b_d r, \\quad \\sigma_l(r) = a_l + b_l r

where ``r = |(x, y)|`` and ``B`` rotates by the bearing ``atan2(y, x)`` (the camera is taken to
sit at the ego origin; its offset of a metre or two is small against the ranges involved).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..geometry import wrap_angle
from .motion import IPSI, IX, IY, STATE_DIM

__all__ = [
    "H_LIDAR",
    "H_CAMERA",
    "H_GROUP",
    "lidar_noise",
    "camera_noise",
    "group_noise",
    "resolve_heading_flip",
    "visible_surface_offset",
    "surface_offset_moments",
    "anchored_surface_offsets",
    "anchored_surface_offset",
    "AnchorFit",
    "anchored_surface_fit",
    "cluster_axis",
    "axis_nearest",
    "UNKNOWN_HEADING_STD",
]


def _rows(*rows: int) -> np.ndarray:
    H = np.zeros((len(rows), STATE_DIM))
    for i, r in enumerate(rows):
        H[i, r] = 1.0
    H.setflags(write=False)
    return H


#: (2, 5): LiDAR centroid ``(x, y)``.
H_LIDAR = _rows(IX, IY)
#: (3, 5): camera ``(x, y, psi)``.
H_CAMERA = _rows(IX, IY, IPSI)
#: (3, 5): camera-LiDAR group ``(x_lidar, y_lidar, psi_cam)``; equal to ``H_CAMERA``.
H_GROUP = H_CAMERA


def lidar_noise(sigma: np.ndarray) -> np.ndarray:
    """Isotropic LiDAR centroid covariance ``sigma^2 I_2``.

    Parameters
    ----------
    sigma : ndarray, shape (N,)
        Std along x and y [m].

    Returns
    -------
    ndarray, shape (N, 2, 2)
    """
    sigma = np.asarray(sigma, dtype=float)
    R = np.zeros((sigma.shape[0], 2, 2))
    R[:, 0, 0] = R[:, 1, 1] = sigma**2
    return R


def camera_noise(
    position: np.ndarray,
    depth: np.ndarray,
    lateral: np.ndarray,
    sigma_psi: np.ndarray,
) -> np.ndarray:
    """Range-dependent camera covariance of ``(x, y, psi)``.

    Parameters
    ----------
    position : ndarray, shape (N, 2)
        Where the detection is [m] (sets range and bearing).
    depth, lateral : ndarray, shape (N, 2)
        ``(a, b)`` of the line-of-sight and cross-line-of-sight stds ``a + b * range`` [m].
    sigma_psi : ndarray, shape (N,)
        Heading std [rad].

    Returns
    -------
    ndarray, shape (N, 3, 3)
    """
    position = np.asarray(position, dtype=float)
    rng = np.hypot(position[:, 0], position[:, 1])
    bearing = np.arctan2(position[:, 1], position[:, 0])
    sd = depth[:, 0] + depth[:, 1] * rng
    sl = lateral[:, 0] + lateral[:, 1] * rng
    c, s = np.cos(bearing), np.sin(bearing)
    R = np.zeros((position.shape[0], 3, 3))
    R[:, 0, 0] = c * c * sd**2 + s * s * sl**2
    R[:, 1, 1] = s * s * sd**2 + c * c * sl**2
    R[:, 0, 1] = R[:, 1, 0] = c * s * (sd**2 - sl**2)
    R[:, 2, 2] = np.asarray(sigma_psi, dtype=float) ** 2
    return R


def group_noise(R_lidar: np.ndarray, R_camera: np.ndarray) -> np.ndarray:
    """Covariance of ``(x_lidar, y_lidar, psi_cam)``: ``blockdiag(R_lidar, R_cam[psi, psi])``.

    The camera's position-heading cross terms are dropped: the position comes from the
    LiDAR, an independent sensor.

    Parameters
    ----------
    R_lidar : ndarray, shape (N, 2, 2)
    R_camera : ndarray, shape (N, 3, 3)

    Returns
    -------
    ndarray, shape (N, 3, 3)
    """
    R = np.zeros_like(R_camera)
    R[:, :2, :2] = R_lidar
    R[:, 2, 2] = R_camera[:, 2, 2]
    return R


def resolve_heading_flip(
    psi_meas: np.ndarray,
    psi_pred: np.ndarray,
    enabled: np.ndarray,
    threshold: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Undo front/back flips of camera headings before the update.

    Monocular detectors often confuse an object's front with its back (the box is almost
    symmetric), returning ``psi_true + pi``. Averaging such a measurement into the track would
    drag its heading through 90 degrees of nonsense. Where ``enabled``, a measurement whose
    wrapped innovation ``wrap(psi_meas - psi_pred)`` exceeds ``threshold`` in magnitude is
    replaced by ``psi_meas + pi`` (wrapped). With ``threshold = pi/2`` this picks whichever of
    the two readings is closer to the prediction.

    Parameters
    ----------
    psi_meas, psi_pred : ndarray, shape (N,)
        Measured and predicted headings [rad].
    enabled : ndarray of bool, shape (N,)
        Per-measurement switch (per class in the tracker config).
    threshold : ndarray, shape (N,)
        Flip threshold [rad] in (0, pi].

    Returns
    -------
    psi : ndarray, shape (N,)
        Headings to use, wrapped to (-pi, pi].
    flipped : ndarray of bool, shape (N,)
        Which ones were turned by pi.
    """
    psi_meas = np.asarray(psi_meas, dtype=float)
    nu = wrap_angle(psi_meas - np.asarray(psi_pred, dtype=float))
    flipped = np.asarray(enabled, dtype=bool) & (np.abs(nu) > np.asarray(threshold, dtype=float))
    psi = np.where(flipped, psi_meas + np.pi, psi_meas)
    return wrap_angle(psi), flipped


def visible_surface_offset(
    position: np.ndarray, psi: np.ndarray, length: np.ndarray, width: np.ndarray
) -> np.ndarray:
    """Expected offset from a box's centre to the centroid of its LiDAR points.

    A LiDAR sees only the faces turned towards it, so a cluster centroid is not the box centre
    (the paper's state) but lies on the visible surface: on the rear face of a car seen from
    behind, about ``l / 2`` from its centre. With the sensor at the ego origin and uniform
    angular sampling, each visible face contributes points in proportion to the angle it
    subtends, i.e. to its width projected across the line of sight. With ``alpha`` the
    direction of the sensor seen from the centre, in the box frame
    (``alpha = atan2(-y, -x) - psi``), ``c = cos(alpha)``, ``s = sin(alpha)``:

    .. math::

        o_{box} = \\frac{w|c| \\,(\\tfrac{l}{2}\\mathrm{sgn}\\,c,\\ 0)
                   + l|s| \\,(0,\\ \\tfrac{w}{2}\\mathrm{sgn}\\,s)}{w|c| + l|s|}, \\qquad
        o = R(\\psi)\\, o_{box}

    (the centroid of each face is its midpoint). ``o`` is continuous in ``psi`` and always
    points roughly towards the sensor.

    Parameters
    ----------
    position : ndarray, shape (N, 2)
        Box centres in the ego frame [m].
    psi : ndarray, shape (N,) or (N, K)
        Box headings [rad] (K candidate headings per box allowed).
    length, width : ndarray, shape (N,)
        Box footprint [m].

    Returns
    -------
    ndarray, shape (N, 2) or (N, K, 2)
        Offsets in the ego frame [m].
    """
    position = np.asarray(position, dtype=float)
    psi = np.asarray(psi, dtype=float)
    shape = (-1,) + (1,) * (psi.ndim - 1)
    px, py = position[:, 0], position[:, 1]
    r = np.maximum(np.hypot(px, py), 1e-9)
    cb, sb = (-px / r).reshape(shape), (-py / r).reshape(shape)  # direction to the sensor
    L = np.asarray(length, dtype=float).reshape(shape)
    W = np.asarray(width, dtype=float).reshape(shape)
    cp, sp = np.cos(psi), np.sin(psi)
    c = cb * cp + sb * sp  # cos(alpha), alpha = bearing - psi
    s = sb * cp - cb * sp  # sin(alpha)
    # w|c| (l/2) sgn c = (l w / 2) c, and likewise for the side face
    k = 0.5 * L * W / np.maximum(W * np.abs(c) + L * np.abs(s), 1e-12)
    ox, oy = k * c, k * s
    return np.stack([cp * ox - sp * oy, sp * ox + cp * oy], axis=-1)


#: Gauss-Hermite nodes / weights for E[g(psi)], psi ~ N(mu, sigma^2), 3 points.
_GH_NODES = np.array([-np.sqrt(3.0), 0.0, np.sqrt(3.0)])
_GH_WEIGHTS = np.array([1.0 / 6.0, 2.0 / 3.0, 1.0 / 6.0])
#: Beyond this heading std [rad] the heading counts as unknown: average over the circle.
UNKNOWN_HEADING_STD = 0.6
_RING = np.linspace(-np.pi, np.pi, 16, endpoint=False)


def surface_offset_moments(
    position: np.ndarray,
    psi: np.ndarray,
    var_psi: np.ndarray,
    length: np.ndarray,
    width: np.ndarray,
    scale: np.ndarray,
    model_sigma: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Offset to subtract from a LiDAR centroid, and its covariance, under heading uncertainty.

    ``o(psi)`` of :func:`visible_surface_offset`, times the per-class ``scale`` (0 disables,
    1 = points on the box faces, about 2/pi for round objects). The offset used is
    ``o(psi_hat)`` at the estimated heading; its covariance is the spread of ``o`` about that
    value over ``psi ~ N(psi_hat, var_psi)`` (3-point Gauss-Hermite quadrature), plus a
    shape-model error ``(model_sigma * |o|)^2 I`` (clusters are partial, occluded, not
    uniformly sampled). Using the quadrature *mean* instead would be biased: ``o`` has a kink
    where a face turns edge-on (seen straight from behind, a 10-degree turn already shows
    the long side), so averaging shrinks the rear-face offset by ~10 % for a typical heading
    std, and objects are seen straight from behind all the time
    (``docs/decisions.md#lidar_surface_offset``). When the heading std exceeds
    0.6 rad (heading essentially unknown) the mean and spread over the whole circle are used.

    The tracker subtracts the mean from a LiDAR centroid and adds the covariance to its ``R``;
    that keeps ``H`` a row selector (the heading is not updated from the box shape, which
    would trust this approximate model too much).

    Returns
    -------
    mean : ndarray, shape (N, 2)
    cov : ndarray, shape (N, 2, 2)
    """
    position = np.asarray(position, dtype=float).reshape(-1, 2)
    n = position.shape[0]
    psi = np.asarray(psi, dtype=float).reshape(n)
    sigma = np.sqrt(np.maximum(np.asarray(var_psi, dtype=float).reshape(n), 0.0))
    length = np.asarray(length, dtype=float).reshape(n)
    width = np.asarray(width, dtype=float).reshape(n)
    scale = np.asarray(scale, dtype=float).reshape(n)
    mean = np.zeros((n, 2))
    cov = np.zeros((n, 2, 2))
    unknown = sigma > UNKNOWN_HEADING_STD
    ring = np.broadcast_to(_RING, (n, _RING.size))
    for rows, heads, weights in (
        (~unknown, psi[:, None] + sigma[:, None] * _GH_NODES, _GH_WEIGHTS),
        (unknown, ring, np.full(_RING.size, 1.0 / _RING.size)),
    ):
        is_ring = heads is ring
        if rows.all():  # the common case: no indexing copies
            off = visible_surface_offset(position, heads, length, width)
            off *= scale[:, None, None]
        elif rows.any():
            off = visible_surface_offset(position[rows], heads[rows], length[rows], width[rows])
            off *= scale[rows, None, None]
        else:
            continue
        if is_ring:
            m_ = weights @ off  # heading unknown: the mean over the circle
        else:
            m_ = off[:, 1, :]  # the middle node is psi_hat itself
        dev = off - m_[:, None, :]
        mean[rows] = m_
        spread = (dev * weights[:, None]).swapaxes(1, 2) @ dev
        cov[rows] = 0.5 * (spread + spread.swapaxes(1, 2))
    model = (np.asarray(model_sigma, dtype=float).reshape(n) * np.hypot(mean[:, 0], mean[:, 1]))
    cov[:, 0, 0] += model**2
    cov[:, 1, 1] += model**2
    return mean, cov



#: Points within this distance [m] of a face's extreme belong to the face (LiDAR range noise
#: plus the curvature of real bodies).
_FACE_TOL = 0.15
#: A face counts as seen when at least ``_FACE_MIN_POINTS`` points span this fraction of it.
_FACE_MIN_SPAN = 0.4
_FACE_MIN_POINTS = 3
#: A face whose points span more than the box's width plus this [m] cannot be its end face.
_FACE_SPAN_MARGIN = 0.3
#: Seen faces may lengthen the box (a camera's short estimate) up to this factor; longer spans
#: mean the cluster is more than this object (merged with a neighbour): not anchored.
_SPAN_MAX_RATIO = 1.6
#: Coarse search of the box direction: ``_ANCHOR_STEPS`` directions evenly over
#: ``psi +- clip(3 sigma_psi, 5 deg, 45 deg)``, scored on at most ``_ANCHOR_MAX_POINTS`` points.
#: Beyond a heading std of ``_ANCHOR_MAX_HEADING_STD`` (as in :func:`surface_offset_moments`)
#: the heading cannot even say which side is the long one.
_ANCHOR_STEPS = 9
_ANCHOR_MIN_HALF = np.radians(5.0)
_ANCHOR_MAX_POINTS = 32
_ANCHOR_MAX_HEADING_STD = UNKNOWN_HEADING_STD
#: Larger clusters are thinned (evenly, in their stored order) to this many points first.
_FACE_MAX_POINTS = 512
_ROT90 = np.array([[0.0, -1.0], [1.0, 0.0]])


def _pad(parts: list[np.ndarray], cap: int) -> tuple[np.ndarray, np.ndarray]:
    """Thin each (K_i, 2) array to at most ``cap`` rows (evenly) and stack them, zero-padded:
    (P, K, 2) values and a (P, K) mask of the real rows."""
    thinned = [p[:: -(-p.shape[0] // cap)] for p in parts]
    k = max(p.shape[0] for p in thinned)
    out = np.zeros((len(parts), k, 2))
    valid = np.zeros((len(parts), k), dtype=bool)
    for i, p in enumerate(thinned):
        out[i, : p.shape[0]] = p
        valid[i, : p.shape[0]] = True
    return out, valid


def _masked_extremes(x: np.ndarray, valid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Max and min of ``x`` over ``valid`` along the last axis (keepdims)."""
    hi = np.where(valid, x, -np.inf).max(axis=-1, keepdims=True)
    lo = np.where(valid, x, np.inf).min(axis=-1, keepdims=True)
    return hi, lo


def _coarse_direction(pts: np.ndarray, valid: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Per row of ``theta`` (P, T), the direction whose rectangle fits the points best.

    Variance criterion of Zhang et al.: each point goes to the nearer of the rectangle's
    edges, and the direction with the least spread of the points about their edges wins.
    """
    c, s = np.cos(theta)[:, :, None], np.sin(theta)[:, :, None]  # (P, T, 1)
    x, y = pts[:, None, :, 0], pts[:, None, :, 1]  # (P, 1, K)
    m = valid[:, None, :]
    spread = []
    for proj in (c * x + s * y, c * y - s * x):  # edges across / along theta
        hi, lo = _masked_extremes(proj, m)
        spread.append(np.minimum(hi - proj, proj - lo))
    d1, d2 = spread
    on1 = (d1 < d2) & m
    on2 = ~(d1 < d2) & m
    var = np.zeros(theta.shape)
    for d, on in ((d1, on1), (d2, on2)):
        n = on.sum(axis=-1)
        s1 = np.where(on, d, 0.0).sum(axis=-1)
        s2 = np.where(on, d * d, 0.0).sum(axis=-1)
        safe = np.maximum(n, 1)
        var += np.where(n > 1, s2 / safe - (s1 / safe) ** 2, 0.0)
    return np.take_along_axis(theta, var.argmin(axis=1)[:, None], axis=1)[:, 0]


def _faces(
    uv: np.ndarray, valid: np.ndarray, to_sensor: np.ndarray, dims: np.ndarray, tol: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """End (0) and side (1) faces of each row: ``band`` (P, K, 2) points of the face,
    ``seen`` (P, 2), ``sign`` (P, 2) (+1 where the face is on the positive side) and ``span``
    (P, 2), the extent of its points along it [m]."""
    sign = np.where(to_sensor >= 0.0, 1.0, -1.0)  # (P, 2)
    along = sign[:, None, :] * uv  # (P, K, 2): larger = nearer the sensor
    top = np.where(valid[..., None], along, -np.inf).max(axis=1, keepdims=True)
    band = valid[..., None] & (along >= top - tol[:, None, :])
    other = uv[..., ::-1]  # the coordinate along each face
    hi = np.where(band, other, -np.inf).max(axis=1)
    lo = np.where(band, other, np.inf).min(axis=1)
    span = np.where(band.any(axis=1), hi - lo, 0.0)
    seen = (band.sum(axis=1) >= _FACE_MIN_POINTS) & (span >= _FACE_MIN_SPAN * dims[:, ::-1])
    return band, seen, sign, span


def _to_box_frame(pts: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """(P, K, 2) coordinates of ``pts`` (P, K, 2) along and across each row's ``theta``."""
    c, s = np.cos(theta)[:, None], np.sin(theta)[:, None]
    x, y = pts[..., 0], pts[..., 1]
    return np.stack([c * x + s * y, c * y - s * x], axis=-1)


def _masked_median(x: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Median over axis 1 of ``x`` (P, K, 2) where ``mask``; NaN where nothing is masked."""
    srt = np.sort(np.where(mask, x, np.inf), axis=1)
    n = mask.sum(axis=1)  # (P, 2)
    lo = np.take_along_axis(srt, np.maximum((n - 1) // 2, 0)[:, None, :], axis=1)[:, 0]
    hi = np.take_along_axis(srt, np.maximum(n // 2, 0)[:, None, :], axis=1)[:, 0]
    return np.where(n > 0, 0.5 * (lo + hi), np.nan)


def axis_nearest(axis: np.ndarray | float, psi: np.ndarray | float) -> np.ndarray | float:
    """The direction ``axis + k pi`` (integer ``k``) nearest the heading ``psi`` [rad].

    A box axis fixes a heading modulo pi only; this picks the end ``psi`` points to. Not
    wrapped: within pi/2 of ``psi`` itself.
    """
    return axis + np.pi * np.round((psi - axis) / np.pi)


def anchored_surface_offsets(
    points: list[np.ndarray],
    centroids: np.ndarray,
    psi: np.ndarray,
    sigma_psi: np.ndarray,
    length: np.ndarray,
    width: np.ndarray,
    sensor: np.ndarray,
    fallback: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Centroid-to-centre offsets of clusters, with each box anchored on the faces it shows.

    :func:`visible_surface_offset` predicts the offset from the heading alone, and it has a
    kink where a face turns edge-on: a car seen straight from behind shows its rear face only
    (offset ``l / 2``), but a heading estimate 3 degrees off already "shows" the long side and
    shrinks the offset by about 11 %. Heading estimates are always a few degrees off, so the
    offset comes out short exactly in the commonest view, the car ahead in the same lane
    (``docs/decisions.md#lidar_face_anchor``). The cluster itself shows which faces are seen,
    so the box of the track's dims is placed on its points instead:

    1. **Direction.** The box direction is searched near ``psi`` (``_ANCHOR_STEPS``
       directions over ``+-clip(3 sigma_psi, 5 deg, 45 deg)``) with the variance criterion
       of Zhang et al. ("Efficient L-shape fitting for vehicle detection using laser
       scanners", IV 2017): each point goes to the nearer of the rectangle's edges, and the
       direction with the least spread of the points about their edges wins. It is then
       refined by total least squares over the seen faces' points (the end face's normal and
       the side face's direction are the same axis). The faces' direction thus comes from
       the points; the heading only says near which direction to look and which side is the
       long one (a front/back flip does not matter). It is not used as a heading measurement.
    2. **Faces.** Along each axis the face turned towards the sensor is the points' extreme
       on the sensor side, and the points within ``_FACE_TOL`` of it are its points. It counts
       as *seen* when at least ``_FACE_MIN_POINTS`` of them span ``_FACE_MIN_SPAN`` of the face
       (``w`` for the end face, ``l`` for the side). An end face whose points span more than
       ``w + _FACE_SPAN_MARGIN`` is a side, so the axes are turned by 90 degrees (a camera
       heading off by that much, e.g. a car seen broadside, is common at range).
    3. **Centre.** Along an axis whose face is seen, the centre lies half the box's extent
       behind the median of the face's points; the extent is the given dim or, if longer,
       the other face's span (the points lie on the box, so a camera's short length estimate
       is corrected wherever the side is seen). Along an axis whose face is not seen it
       takes the centroid's coordinate: the points then all lie on the other face, whose
       midpoint is the centre along this axis.

    Anchoring on the near faces also survives occlusion of the far end (a car half hidden by
    a building corner), which moves the centroid but not the faces. The heading-based
    ``fallback`` is kept where no face is seen (a handful of points), where ``sigma_psi``
    exceeds ``_ANCHOR_MAX_HEADING_STD``, or where the points are not one box of these dims: a
    seen face longer than ``_SPAN_MAX_RATIO`` times the box (a cluster merged with a
    neighbour), or an anchored centre more than ``max(l, w) / 2`` from the fallback's.
    Clusters are thinned to ``_FACE_MAX_POINTS`` points first; all rows are processed as padded
    arrays, so the cost is a few dozen numpy calls per frame.

    Parameters
    ----------
    points : list of P ndarrays, shape (K_i, 2)
        Each cluster's points in the ground plane [m], ``K_i >= 1``.
    centroids : ndarray, shape (P, 2)
        The measured positions (the points' centroids) [m].
    psi, sigma_psi : ndarray, shape (P,)
        Box headings and their std [rad].
    length, width : ndarray, shape (P,)
        Box footprints [m].
    sensor : ndarray, shape (2,)
        Position of the LiDAR [m], same frame.
    fallback : ndarray, shape (P, 2)
        Offsets to use where the points cannot anchor the box.

    Returns
    -------
    offset : ndarray, shape (P, 2)
        ``centroid - anchored centre`` [m] (``fallback`` where not anchored).
    anchored : ndarray of bool, shape (P,)
        Where the points anchored the box.
    """
    fit = anchored_surface_fit(points, centroids, psi, sigma_psi, length, width, sensor,
                               fallback)
    return fit.offset, fit.anchored


@dataclass(frozen=True)
class AnchorFit:
    """Result of :func:`anchored_surface_fit` for P clusters.

    Attributes
    ----------
    offset : ndarray, shape (P, 2)
        ``centroid - anchored centre`` [m] (the fallback where not anchored).
    anchored : ndarray of bool, shape (P,)
        Where the points anchored the box.
    axis : ndarray, shape (P,)
        Direction of the box's long axis that the seen faces give [rad], the one of the two
        (``axis``, ``axis + pi``) nearer the given heading; NaN where not anchored, where
        the seen faces hold fewer than ``2 * _FACE_MIN_POINTS`` points for the fit, or where
        the axes were turned by 90 degrees (the heading was far off, see step 2).
    axis_var : ndarray, shape (P,)
        Variance of ``axis`` from the total-least-squares fit [rad^2]: the points' spread
        across the faces per degree of freedom over their second moment along them (NaN
        where ``axis`` is). A model-error floor is the caller's to add.
    """

    offset: np.ndarray
    anchored: np.ndarray
    axis: np.ndarray
    axis_var: np.ndarray


def anchored_surface_fit(
    points: list[np.ndarray],
    centroids: np.ndarray,
    psi: np.ndarray,
    sigma_psi: np.ndarray,
    length: np.ndarray,
    width: np.ndarray,
    sensor: np.ndarray,
    fallback: np.ndarray,
) -> AnchorFit:
    """:func:`anchored_surface_offsets`, plus the faces' axis direction and its variance.

    Same parameters; see :class:`AnchorFit` for the outputs. The axis is the refined
    direction of step 1, which the faces determine to a fraction of a degree when a long
    face is seen (an RS-M1 sees a 4.7 m side at 40 m with ~30 points): a heading measurement
    the camera cannot match at range. Used by the tracker where ``lidar_axis_sigma > 0``.

    Where the heading is vague (std above ``_AXIS_CHECK_MIN_STD``, 8.3 deg), a fit whose
    direction lies more than 25 deg (modulo pi) from the cluster's own long axis, where it
    shows one (:func:`cluster_axis`), is rejected: offset and axis fall back as for a cluster
    that does not anchor. From a heading 40-50 deg off, the search window around it can miss
    the true direction, and the refinement then fits a wrong one to a degree or two. The
    check is not applied to every fit: the L-shaped cluster of a partly hidden car can have a
    long axis 27-40 deg off the box's (``docs/decisions.md#faces-fit-long-axis-check``).
    """
    fallback = np.array(fallback, dtype=float).reshape(-1, 2)
    n = fallback.shape[0]
    cen = np.asarray(centroids, dtype=float).reshape(n, 2)
    psi = np.asarray(psi, dtype=float).reshape(n)
    sigma = np.asarray(sigma_psi, dtype=float).reshape(n)
    dims = np.column_stack([np.asarray(length, dtype=float).reshape(n),
                            np.asarray(width, dtype=float).reshape(n)])
    sizes = np.array([p.shape[0] for p in points], dtype=int).reshape(n)
    rows = ((sigma <= _ANCHOR_MAX_HEADING_STD) & (sizes >= _FACE_MIN_POINTS)).nonzero()[0]
    anchored = np.zeros(n, dtype=bool)
    axis, axis_var = np.full(n, np.nan), np.full(n, np.nan)
    if rows.size == 0:
        return AnchorFit(fallback, anchored, axis, axis_var)
    rel = [np.asarray(points[i], dtype=float) - cen[i] for i in rows]  # centroid at the origin
    pts, valid = _pad(rel, _FACE_MAX_POINTS)
    sub, sub_valid = _pad(rel, _ANCHOR_MAX_POINTS)
    psi_r, dims_r = psi[rows], dims[rows]
    half = np.clip(3.0 * sigma[rows], _ANCHOR_MIN_HALF, 0.25 * np.pi)
    grid = np.linspace(-1.0, 1.0, _ANCHOR_STEPS)
    theta = _coarse_direction(sub, sub_valid, psi_r[:, None] + half[:, None] * grid)
    sensor_rel = (np.asarray(sensor, dtype=float) - cen[rows])[:, None, :]  # (R, 1, 2)
    # refine by total least squares over the seen faces, in bands wide enough for the coarse
    # step's error (half a step of tilt over the face's extent)
    slack = np.sin(half / (_ANCHOR_STEPS - 1))[:, None] * dims_r[:, ::-1]
    uv = _to_box_frame(pts, theta)
    band, seen, _, _ = _faces(uv, valid, _to_box_frame(sensor_rel, theta)[:, 0], dims_r,
                              _FACE_TOL + slack)
    scatter = np.zeros((rows.size, 2, 2))
    n_fit = np.zeros(rows.size)
    for k in (0, 1):
        w = (band[..., k] & seen[:, k, None]).astype(float)  # (R, K)
        n_fit += w.sum(axis=1)
        cnt = np.maximum(w.sum(axis=1), 1.0)[:, None]
        d = pts - ((w[..., None] * pts).sum(axis=1) / cnt)[:, None, :]
        s_k = (w[..., None, None] * d[..., :, None] * d[..., None, :]).sum(axis=1)
        # the end face's normal is the axis; the side face's direction is: rotate it onto it
        scatter += s_k if k == 0 else _ROT90 @ s_k @ _ROT90.T
    lam, vec = np.linalg.eigh(scatter)
    normal = vec[:, :, 0]  # least spread across the faces
    # TLS direction variance: residual variance across the faces (one centre per face and
    # the direction fitted) over the points' second moment along them
    fit_var = lam[:, 0] / np.maximum(n_fit - 3.0, 1.0) / np.maximum(lam[:, 1], 1e-12)
    refined = np.arctan2(normal[:, 1], normal[:, 0])
    refined = axis_nearest(refined, psi_r)
    was_refined = seen.any(axis=1) & (n_fit >= 2 * _FACE_MIN_POINTS)
    theta = np.where(seen.any(axis=1), refined, theta)
    tight = np.full((rows.size, 2), _FACE_TOL)
    uv = _to_box_frame(pts, theta)
    band, seen, sign, span = _faces(uv, valid, _to_box_frame(sensor_rel, theta)[:, 0], dims_r,
                                    tight)
    # an "end face" longer than the box is wide is a side: the heading was off by about 90 deg
    too_long = seen & (span > dims_r[:, ::-1] + _FACE_SPAN_MARGIN)
    swap = too_long[:, 0] & ~too_long[:, 1]
    if swap.any():
        theta = theta + np.where(swap, 0.5 * np.pi, 0.0)
        uv = _to_box_frame(pts, theta)
        band, seen, sign, span = _faces(uv, valid, _to_box_frame(sensor_rel, theta)[:, 0],
                                        dims_r, tight)
    # the points lie on the box: a seen face at least as long as their extent along it
    seen_span = np.where(seen, span, 0.0)[:, ::-1]  # (side span, end span) ~ (l, w)
    one_box = np.all(seen_span <= _SPAN_MAX_RATIO * dims_r, axis=1)
    given = dims_r
    dims_r = np.maximum(dims_r, seen_span)
    med = _masked_median(sign[:, None, :] * uv, band)  # (R, 2)
    centre = np.where(seen, sign * (np.nan_to_num(med) - 0.5 * dims_r), 0.0)  # (u, v)
    c, s = np.cos(theta), np.sin(theta)  # back to the ego frame: u e_along + v e_across
    offset = -np.column_stack([c * centre[:, 0] - s * centre[:, 1],
                               s * centre[:, 0] + c * centre[:, 1]])
    ok = seen.any(axis=1) & one_box & (
        np.hypot(*(offset - fallback[rows]).T) <= 0.5 * given.max(axis=1)
    )
    # a cluster with a clear long axis of its own (a side seen broadside) bounds the box's
    # direction: the coarse search only looks within 3 sigma of the heading, and from a heading
    # 40 deg off it can settle on a wrong direction that the refinement then fits to 2 deg
    vague = (sigma[rows] > _AXIS_CHECK_MIN_STD).nonzero()[0]  # only these are checked
    if vague.size:
        long_axis = _long_axes(pts[vague], valid[vague], given[vague, 0])
        off_axis = np.abs(np.mod(theta[vague] - long_axis + 0.5 * np.pi, np.pi) - 0.5 * np.pi)
        ok[vague] &= ~(np.isfinite(long_axis) & (off_axis > _AXIS_MAX_DISAGREE))
    out = fallback.copy()
    out[rows[ok]] = offset[ok]
    anchored[rows[ok]] = True
    axis_ok = ok & ~swap & was_refined
    axis[rows[axis_ok]] = theta[axis_ok]
    axis_var[rows[axis_ok]] = fit_var[axis_ok]
    return AnchorFit(out, anchored, axis, axis_var)


#: :func:`cluster_axis`: the spread along the principal axis must be at least this many times
#: the spread across it (standard deviations), and the points must extend along it over at
#: least ``_AXIS_MIN_EXTENT`` of the box length.
_AXIS_MIN_STD_RATIO = 2.0
_AXIS_MIN_EXTENT = 0.6
#: :func:`anchored_surface_fit` rejects a box direction farther than this from the cluster's
#: long axis (:func:`cluster_axis`) [rad], where the heading's std exceeds
#: ``_AXIS_CHECK_MIN_STD``. The long axis of an L-shaped cluster (a side and an end face)
#: leans 20 deg off the box's, and 27-40 deg when only part of the side is seen; below that
#: std the search window (3 std either side) is narrower than this tolerance, so the check
#: could only reject fits that agree with a confident heading.
_AXIS_MAX_DISAGREE = math.radians(25.0)
_AXIS_CHECK_MIN_STD = _AXIS_MAX_DISAGREE / 3.0


def _long_axes(pts: np.ndarray, valid: np.ndarray, length: np.ndarray) -> np.ndarray:
    """:func:`cluster_axis` of each row of padded points ``pts`` (P, K, 2), ``valid`` (P, K),
    with box lengths ``length`` (P,): (P,) directions in (-pi/2, pi/2] [rad] or NaN."""
    n = valid.sum(axis=1)
    w = valid[..., None].astype(float)
    mean = (w * pts).sum(axis=1) / np.maximum(n, 1)[:, None]
    d = (pts - mean[:, None, :]) * w
    lam, vec = np.linalg.eigh(np.einsum("pki,pkj->pij", d, d) / np.maximum(n, 1)[:, None, None])
    major = vec[..., 1]  # (P, 2)
    proj = np.einsum("pki,pi->pk", d, major)
    hi, lo = _masked_extremes(proj, valid)
    extent = (hi - lo)[:, 0]
    ok = ((n >= 2 * _FACE_MIN_POINTS) & (lam[:, 1] >= _AXIS_MIN_STD_RATIO**2 * lam[:, 0])
          & (extent >= _AXIS_MIN_EXTENT * np.asarray(length, dtype=float)))
    axis = np.arctan2(major[:, 1], major[:, 0])  # fold (-pi, pi] into (-pi/2, pi/2]
    axis = np.where(axis <= -np.pi / 2, axis + np.pi, np.where(axis > np.pi / 2, axis - np.pi,
                                                                 axis))
    return np.where(ok, axis, np.nan)


def cluster_axis(points: np.ndarray, length: float) -> float:
    """Direction of a cluster's long axis [rad], modulo pi, or NaN if it shows none.

    The principal axis of the ground-plane points (the eigenvector of their scatter with the
    largest eigenvalue), accepted only where the cluster is elongated (standard deviations
    along / across at least ``_AXIS_MIN_STD_RATIO``) and long (extent along the axis at least
    ``_AXIS_MIN_EXTENT * length``). The second test rejects the clusters whose long axis is
    *not* the box's: a car seen end-on shows only its rear face, a line across its axis.

    It is a coarse estimate, for when no other heading is known: the principal axis of an
    L-shaped cluster (a side and an end face) leans towards the box's diagonal by up to about
    20 deg. :func:`anchored_surface_fit` refines it on the faces.

    Parameters
    ----------
    points : ndarray, shape (K, 2)
        Cluster points (x, y) [m], any frame.
    length : float
        Expected box length [m].

    Returns
    -------
    float
        Axis direction in ``(-pi/2, pi/2]`` [rad] in the points' frame, or NaN.
    """
    pts = np.asarray(points, dtype=float).reshape(1, -1, 2)
    if pts.shape[1] == 0:
        return math.nan
    valid = np.ones(pts.shape[:2], dtype=bool)
    return float(_long_axes(pts, valid, np.array([length], dtype=float))[0])


def anchored_surface_offset(
    points: np.ndarray,
    centroid: np.ndarray,
    psi: float,
    sigma_psi: float,
    length: float,
    width: float,
    sensor: np.ndarray,
    fallback: np.ndarray,
) -> tuple[np.ndarray, bool]:
    """:func:`anchored_surface_offsets` for one cluster: ``(offset (2,), anchored)``."""
    off, ok = anchored_surface_offsets(
        [np.asarray(points, dtype=float).reshape(-1, 2)], np.reshape(centroid, (1, 2)),
        np.array([psi]), np.array([sigma_psi]), np.array([length]), np.array([width]),
        sensor, np.reshape(fallback, (1, 2)),
    )
    return off[0], bool(ok[0])
