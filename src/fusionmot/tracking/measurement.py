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
_UNKNOWN_HEADING_STD = 0.6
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
    std, and objects are seen straight from behind all the time. When the heading std exceeds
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
    unknown = sigma > _UNKNOWN_HEADING_STD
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
