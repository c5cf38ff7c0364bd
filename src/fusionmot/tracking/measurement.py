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

from .motion import IPSI, IX, IY, STATE_DIM

__all__ = [
    "H_LIDAR",
    "H_CAMERA",
    "H_GROUP",
    "lidar_noise",
    "camera_noise",
    "group_noise",
    "resolve_heading_flip",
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
    R = np.zeros((R_lidar.shape[0], 3, 3))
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
    nu = np.pi - np.mod(np.pi - (psi_meas - np.asarray(psi_pred, dtype=float)), 2.0 * np.pi)
    flipped = np.asarray(enabled, dtype=bool) & (np.abs(nu) > np.asarray(threshold, dtype=float))
    psi = np.where(flipped, psi_meas + np.pi, psi_meas)
    return np.pi - np.mod(np.pi - psi, 2.0 * np.pi), flipped
