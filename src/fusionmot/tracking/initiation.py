"""Tracks born without a heading: a constant-velocity filter in Cartesian velocity until their
velocity shows which way they go.

The paper's polar state ``(psi, v)`` cannot hold an unknown direction: at ``v = 0`` the
position moves, and its covariance grows, only along ``psi``. An object born from a LiDAR
cluster alone (no sensor measured its heading) that moves across its birth heading then
leaves its gate after a frame or two, and its track never learns the motion (a car
crossing the ego's path at 9 m/s: speed near 0, heading 90 degrees off, a new track every
few frames). Such a track (``TrackSet.heading_unknown``) is filtered instead with the
Cartesian velocity ``u = v (cos psi, sin psi)`` [m/s] (absolute, in the ego frame), born
``u ~ N(0, init_sigma_v^2 I)``:

* **predict** over ``dt`` with the ego's motion ``(d, theta)`` (translation in the old axes,
  turn): ``p' = A (p + u dt - d)``, ``u' = A u`` with ``A = R(-theta)``, and white
  acceleration noise ``sigma_accel`` on both axes;
* **update** with a measured position ``z = p + r``: the linear Kalman update of ``(p, u)``;
* its polar mirror ``psi = atan2(u_y, u_x)``, ``v = |u|`` (covariance through the Jacobian)
  is what the track reports and what the gates see;
* once ``u`` differs from zero by more than :data:`VELOCITY_SIGNIFICANCE` (squared
  Mahalanobis, 2 dof), or a precise camera heading arrives, the mirror becomes the track's
  polar state and the paper's CTRV EKF takes over.
"""

from __future__ import annotations

import math

import numpy as np

from ..types import EgoMotion
from . import ekf
from .motion import IOMEGA, IPSI, IV, STATE_DIM

__all__ = ["VELOCITY_SIGNIFICANCE", "predict_unknown", "update_unknown", "polar_mirror"]

#: A Cartesian velocity this far from zero (squared Mahalanobis, 2 dof, 99 %) fixes the
#: track's heading.
VELOCITY_SIGNIFICANCE = 9.21


def predict_unknown(
    X: np.ndarray,
    P: np.ndarray,
    rows: np.ndarray,
    u: np.ndarray,
    Cuu: np.ndarray,
    Cpu: np.ndarray,
    dt: float,
    ego: EgoMotion,
    sigma_accel: np.ndarray,
    sigma_psi: np.ndarray,
) -> None:
    """Constant-velocity prediction of the heading-unknown tracks ``rows`` (in place).

    Parameters
    ----------
    X, P : ndarray, shapes (N, 5), (N, 5, 5)
        The tracks *before* the prediction; rows ``rows`` are overwritten with the predicted
        position and the polar mirror (:func:`polar_mirror`); other rows are not touched.
    rows : ndarray of int, shape (K,)
    u, Cuu, Cpu : ndarray, shapes (N, 2), (N, 2, 2), (N, 2, 2)
        Cartesian velocities [m/s], their covariances and their cross-covariances with the
        position (changed in place at ``rows``).
    dt : float
        Interval [s].
    ego : EgoMotion
        The ego's motion over it.
    sigma_accel : ndarray, shape (K,)
        Acceleration noise std of each track's class [m/s^2].
    sigma_psi : ndarray, shape (K,)
        Heading std [rad] reported while the velocity is too small to give one.
    """
    if rows.size == 0:
        return
    th = ego.omega * dt
    c, s = math.cos(th), math.sin(th)
    A = np.array([[c, s], [-s, c]])
    d = np.array([ego.v * dt, ego.vy * dt])
    p, uk = X[rows, :2], u[rows]
    Ppp, Cp, Cu = P[rows, :2, :2], Cpu[rows], Cuu[rows]
    q = (sigma_accel**2)[:, None, None] * np.eye(2)[None]
    X[rows, :2] = (p + uk * dt - d) @ A.T
    u[rows] = uk @ A.T
    Ppp = A @ (Ppp + dt * (Cp + np.swapaxes(Cp, 1, 2)) + dt * dt * Cu) @ A.T + q * dt**4 / 4
    Cpu[rows] = A @ (Cp + dt * Cu) @ A.T + q * dt**3 / 2
    Cuu[rows] = ekf.symmetrize(A @ Cu @ A.T + q * dt * dt)
    P[rows, :2, :2] = ekf.symmetrize(Ppp)
    polar_mirror(X, P, rows, u, Cuu, Cpu, sigma_psi)


def update_unknown(
    X: np.ndarray,
    P: np.ndarray,
    rows: np.ndarray,
    z: np.ndarray,
    R: np.ndarray,
    u: np.ndarray,
    Cuu: np.ndarray,
    Cpu: np.ndarray,
    sigma_psi: np.ndarray,
) -> np.ndarray:
    """Kalman update of heading-unknown tracks ``rows`` with measured positions ``z`` (K, 2)
    and covariances ``R`` (K, 2, 2) (in place); returns which rows now show a heading
    (their velocity passed :data:`VELOCITY_SIGNIFICANCE`)."""
    if rows.size == 0:
        return np.zeros(0, dtype=bool)
    Ppp, Cp, Cu = P[rows, :2, :2], Cpu[rows], Cuu[rows]
    Si = np.linalg.inv(ekf.symmetrize(Ppp + R))
    nu = (z - X[rows, :2])[:, :, None]
    CpT = np.swapaxes(Cp, 1, 2)
    X[rows, :2] += (Ppp @ Si @ nu)[:, :, 0]
    u[rows] += (CpT @ Si @ nu)[:, :, 0]
    P[rows, :2, :2] = ekf.symmetrize(Ppp - Ppp @ Si @ Ppp)
    Cpu[rows] = Cp - Ppp @ Si @ Cp
    Cuu[rows] = ekf.symmetrize(Cu - CpT @ Si @ Cp)
    uk = u[rows]
    score = np.einsum("ki,kij,kj->k", uk, np.linalg.inv(Cuu[rows]), uk)
    polar_mirror(X, P, rows, u, Cuu, Cpu, sigma_psi)
    return score > VELOCITY_SIGNIFICANCE


def polar_mirror(
    X: np.ndarray,
    P: np.ndarray,
    rows: np.ndarray,
    u: np.ndarray,
    Cuu: np.ndarray,
    Cpu: np.ndarray,
    sigma_psi: np.ndarray,
) -> None:
    """Write ``psi = atan2(u_y, u_x)``, ``v = |u|`` and their covariance into ``X``, ``P`` at
    ``rows`` (in place), through the Jacobian ``J = d(psi, v) / du``; where ``|u|`` is below
    its own std, the direction of ``u`` is noise: ``psi`` is left as it was and reported
    unknown (std ``sigma_psi``), uncorrelated. The yaw rate keeps its variance and is
    decorrelated."""
    uk = u[rows]
    v = np.hypot(uk[:, 0], uk[:, 1])
    shown = v**2 > 0.5 * np.trace(Cuu[rows], axis1=1, axis2=2)
    X[rows[shown], IPSI] = np.arctan2(uk[shown, 1], uk[shown, 0])
    X[rows, IV] = v
    for k, j in enumerate(rows.tolist()):
        Pj = np.zeros((STATE_DIM, STATE_DIM))
        Pj[:2, :2] = P[j, :2, :2]
        Pj[IOMEGA, IOMEGA] = P[j, IOMEGA, IOMEGA]
        Cu = Cuu[j]
        if shown[k]:
            ux, uy, vk = uk[k, 0], uk[k, 1], v[k]
            J = np.array([[-uy / vk**2, ux / vk**2], [ux / vk, uy / vk]])
            Pj[:2, 2:4] = Cpu[j] @ J.T
            Pj[2:4, :2] = Pj[:2, 2:4].T
            Pj[2:4, 2:4] = J @ Cu @ J.T
        else:
            Pj[IPSI, IPSI] = sigma_psi[k] ** 2
            Pj[IV, IV] = np.trace(Cu) / 2
        P[j] = ekf.symmetrize(Pj)
