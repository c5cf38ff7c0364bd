"""Ego-frame CTRV motion model of the paper (section II-D.1): f(x), its Jacobians and Q.

The state of one track is ``x = (x, y, psi, v, omega)``: the object's position [m] and
heading [rad] relative to the ego body frame (x forward, y left, psi CCW from ego x), and its
*absolute* (over-ground) speed [m/s] and yaw rate [rad/s]. The ego's own speeds
``u = (v_x^ego, v_y^ego, omega^ego)`` [m/s, m/s, rad/s] are inputs of the model.

Every function here is pure and vectorised: ``x`` may be one state of shape (5,) or a batch of
shape (N, 5); the outputs gain the same leading axis. ``dt`` is the sampling time ``T_s`` [s].
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "STATE_DIM",
    "IX",
    "IY",
    "IPSI",
    "IV",
    "IOMEGA",
    "ctrv_ego_f",
    "ctrv_ego_jacobian",
    "ctrv_ego_input_jacobian",
    "process_noise",
    "ego_input_noise",
    "predict_terms",
]

STATE_DIM = 5
IX, IY, IPSI, IV, IOMEGA = range(STATE_DIM)


def _as_states(x: np.ndarray) -> tuple[np.ndarray, bool]:
    x = np.asarray(x, dtype=float)
    single = x.ndim == 1
    return np.atleast_2d(x), single


def ctrv_ego_f(
    x: np.ndarray, dt: float, v_ego: float, vy_ego: float, omega_ego: float
) -> np.ndarray:
    r"""Propagate states through the paper's ego-frame CTRV model.

    .. math::

        f_1 &= x + T_s v \cos\psi - T_s v_x^{ego}, \qquad
        f_2 = y + T_s v \sin\psi - T_s v_y^{ego} \\
        f(\mathbf{x}) &= \begin{pmatrix}
            f_1 \cos(\omega^{ego} T_s) + f_2 \sin(\omega^{ego} T_s) \\
           -f_1 \sin(\omega^{ego} T_s) + f_2 \cos(\omega^{ego} T_s) \\
            \psi + T_s (\omega - \omega^{ego}) \\ v \\ \omega \end{pmatrix}

    i.e. the object moves (Euler step along its heading) in the old ego frame, the ego
    translates by ``T_s (v_x^ego, v_y^ego)`` and then rotates by ``omega^ego T_s``, which
    rotates every relative position by ``-omega^ego T_s``. The heading is *not* wrapped here
    (the filter wraps innovations; callers may wrap the state, see
    :func:`fusionmot.geometry.wrap_angle`).

    Parameters
    ----------
    x : ndarray, shape (5,) or (N, 5)
        States ``(x, y, psi, v, omega)``.
    dt : float
        Sampling time ``T_s`` [s].
    v_ego, vy_ego, omega_ego : float
        Ego forward speed [m/s], leftward speed [m/s] and yaw rate [rad/s].

    Returns
    -------
    ndarray, same shape as ``x``
    """
    X, single = _as_states(x)
    psi, v, w = X[:, IPSI], X[:, IV], X[:, IOMEGA]
    f1 = X[:, IX] + dt * v * np.cos(psi) - dt * v_ego
    f2 = X[:, IY] + dt * v * np.sin(psi) - dt * vy_ego
    c, s = np.cos(omega_ego * dt), np.sin(omega_ego * dt)
    out = np.empty_like(X)
    out[:, IX] = c * f1 + s * f2
    out[:, IY] = -s * f1 + c * f2
    out[:, IPSI] = psi + dt * (w - omega_ego)
    out[:, IV] = v
    out[:, IOMEGA] = w
    return out[0] if single else out


def ctrv_ego_jacobian(
    x: np.ndarray, dt: float, v_ego: float, vy_ego: float, omega_ego: float
) -> np.ndarray:
    r"""Analytic Jacobian ``F = df/dx`` of :func:`ctrv_ego_f`.

    With ``c = cos(omega^ego T_s)``, ``s = sin(omega^ego T_s)`` and the rotation
    ``R = [[c, s], [-s, c]]``, the position rows are ``R`` times the Jacobian of
    ``(f_1, f_2)``:

    .. math::

        \frac{\partial(f_1, f_2)}{\partial(x, y, \psi, v, \omega)} =
        \begin{pmatrix} 1 & 0 & -T_s v \sin\psi & T_s\cos\psi & 0 \\
                        0 & 1 &  T_s v \cos\psi & T_s\sin\psi & 0 \end{pmatrix}

    and the remaining rows are ``(0, 0, 1, 0, T_s)``, ``e_v`` and ``e_omega``. The ego speeds
    enter only through ``c`` and ``s`` (the model is linear in them); ``F`` has determinant 1.

    Returns
    -------
    ndarray, shape (5, 5) or (N, 5, 5)
    """
    X, single = _as_states(x)
    n = X.shape[0]
    psi, v = X[:, IPSI], X[:, IV]
    cp, sp = np.cos(psi), np.sin(psi)
    c, s = np.cos(omega_ego * dt), np.sin(omega_ego * dt)
    d1_dpsi, d1_dv = -dt * v * sp, dt * cp
    d2_dpsi, d2_dv = dt * v * cp, dt * sp
    F = np.zeros((n, STATE_DIM, STATE_DIM))
    F[:, IX, IX] = c
    F[:, IX, IY] = s
    F[:, IX, IPSI] = c * d1_dpsi + s * d2_dpsi
    F[:, IX, IV] = c * d1_dv + s * d2_dv
    F[:, IY, IX] = -s
    F[:, IY, IY] = c
    F[:, IY, IPSI] = -s * d1_dpsi + c * d2_dpsi
    F[:, IY, IV] = -s * d1_dv + c * d2_dv
    F[:, IPSI, IPSI] = 1.0
    F[:, IPSI, IOMEGA] = dt
    F[:, IV, IV] = 1.0
    F[:, IOMEGA, IOMEGA] = 1.0
    return F[0] if single else F


def ctrv_ego_input_jacobian(
    x: np.ndarray, dt: float, v_ego: float, vy_ego: float, omega_ego: float
) -> np.ndarray:
    r"""Jacobian ``G = df/du`` of :func:`ctrv_ego_f` w.r.t. ``u = (v_x^ego, v_y^ego, omega^ego)``.

    .. math::

        G = \begin{pmatrix}
            -c T_s & -s T_s & T_s(-s f_1 + c f_2) \\
             s T_s & -c T_s & T_s(-c f_1 - s f_2) \\
             0 & 0 & -T_s \\ 0 & 0 & 0 \\ 0 & 0 & 0 \end{pmatrix}

    Returns
    -------
    ndarray, shape (5, 3) or (N, 5, 3)
    """
    X, single = _as_states(x)
    n = X.shape[0]
    psi, v = X[:, IPSI], X[:, IV]
    f1 = X[:, IX] + dt * v * np.cos(psi) - dt * v_ego
    f2 = X[:, IY] + dt * v * np.sin(psi) - dt * vy_ego
    c, s = np.cos(omega_ego * dt), np.sin(omega_ego * dt)
    G = np.zeros((n, STATE_DIM, 3))
    G[:, IX, 0] = -c * dt
    G[:, IX, 1] = -s * dt
    G[:, IX, 2] = dt * (-s * f1 + c * f2)
    G[:, IY, 0] = s * dt
    G[:, IY, 1] = -c * dt
    G[:, IY, 2] = dt * (-c * f1 - s * f2)
    G[:, IPSI, 2] = -dt
    return G[0] if single else G


def process_noise(
    x: np.ndarray,
    dt: float,
    sigma_accel: float | np.ndarray,
    sigma_yaw_accel: float | np.ndarray,
    omega_ego: float = 0.0,
) -> np.ndarray:
    r"""Process noise ``Q`` from white object acceleration and yaw acceleration.

    Derivation (the paper gives no ``Q``). Over one interval the object's longitudinal
    acceleration ``a ~ N(0, sigma_a^2)`` and yaw acceleration ``alpha ~ N(0, sigma_alpha^2)``
    are held constant (the "discrete white noise acceleration" model). Integrating them adds

    * ``(T^2/2) a`` along the heading to the position, ``T a`` to ``v``;
    * ``(T^2/2) alpha`` to ``psi``, ``T alpha`` to ``omega``

    (the position effect of ``alpha`` is O(T^3) and neglected, consistent with the Euler
    step of ``f``). The position displacement happens in the old ego frame and is then
    rotated into the new one by ``R(-omega^ego T)`` exactly like ``f_1, f_2``. So with

    .. math::

        \Gamma = \begin{pmatrix}
            \tfrac{T^2}{2}\cos(\psi - \omega^{ego}T) & 0 \\
            \tfrac{T^2}{2}\sin(\psi - \omega^{ego}T) & 0 \\
            0 & \tfrac{T^2}{2} \\ T & 0 \\ 0 & T \end{pmatrix}, \qquad
        Q = \Gamma \,\mathrm{diag}(\sigma_a^2, \sigma_\alpha^2)\, \Gamma^T .

    ``Q`` has rank 2: it is positive semi-definite, and ``F P F^T + Q`` stays positive
    definite because ``F`` is invertible.

    Parameters
    ----------
    x : ndarray, shape (5,) or (N, 5)
        States *before* prediction (``psi`` sets the direction of the acceleration).
    dt : float
        Sampling time [s].
    sigma_accel : float or ndarray, shape (N,)
        Standard deviation of the longitudinal acceleration [m/s^2] (per track allowed).
    sigma_yaw_accel : float or ndarray, shape (N,)
        Standard deviation of the yaw acceleration [rad/s^2].
    omega_ego : float, optional
        Ego yaw rate [rad/s] (rotates the position block).

    Returns
    -------
    ndarray, shape (5, 5) or (N, 5, 5)
    """
    X, single = _as_states(x)
    n = X.shape[0]
    sa = np.broadcast_to(np.asarray(sigma_accel, dtype=float), (n,))
    sy = np.broadcast_to(np.asarray(sigma_yaw_accel, dtype=float), (n,))
    heading = X[:, IPSI] - omega_ego * dt
    half = 0.5 * dt * dt
    gamma = np.zeros((n, STATE_DIM, 2))
    gamma[:, IX, 0] = half * np.cos(heading)
    gamma[:, IY, 0] = half * np.sin(heading)
    gamma[:, IV, 0] = dt
    gamma[:, IPSI, 1] = half
    gamma[:, IOMEGA, 1] = dt
    gamma[:, :, 0] *= sa[:, None]
    gamma[:, :, 1] *= sy[:, None]
    Q = gamma @ np.swapaxes(gamma, 1, 2)
    return Q[0] if single else Q


def ego_input_noise(
    x: np.ndarray,
    dt: float,
    v_ego: float,
    vy_ego: float,
    omega_ego: float,
    sigma_v_ego: float,
    sigma_vy_ego: float,
    sigma_omega_ego: float,
) -> np.ndarray:
    r"""Extra process noise from errors in the measured ego speeds.

    First-order propagation of ``u ~ N(u_meas, Sigma_u)``,
    ``Sigma_u = diag(sigma_v^2, sigma_vy^2, sigma_omega^2)``, through the model:
    ``Q_ego = G Sigma_u G^T`` with ``G`` from :func:`ctrv_ego_input_jacobian`. The same ego
    error is shared by every track (a common-mode error); each track's filter only sees its
    own marginal, which is what a per-track EKF can represent.

    Returns
    -------
    ndarray, shape (5, 5) or (N, 5, 5)
    """
    G = ctrv_ego_input_jacobian(x, dt, v_ego, vy_ego, omega_ego)
    sig = np.array([sigma_v_ego, sigma_vy_ego, sigma_omega_ego], dtype=float) ** 2
    return (G * sig) @ np.swapaxes(G, -1, -2)


def predict_terms(
    x: np.ndarray,
    dt: float,
    v_ego: float,
    vy_ego: float,
    omega_ego: float,
    sigma_accel: np.ndarray,
    sigma_yaw_accel: np.ndarray,
    sigma_u: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``f(x)``, ``F`` and the total ``Q`` for a batch in one pass (the tracker's hot path).

    Exactly :func:`ctrv_ego_f`, :func:`ctrv_ego_jacobian` and
    ``process_noise(...) + ego_input_noise(...)`` (tested against them), sharing the
    trigonometry and forming ``Q = [Gamma | G] diag(sigma^2) [Gamma | G]^T`` with one product.

    Parameters
    ----------
    x : ndarray, shape (N, 5)
    dt, v_ego, vy_ego, omega_ego : float
        As in :func:`ctrv_ego_f`.
    sigma_accel, sigma_yaw_accel : ndarray, shape (N,)
        Per-track acceleration and yaw-acceleration stds.
    sigma_u : (float, float, float)
        Ego-speed error stds ``(v, vy, omega)``; zeros skip that term.

    Returns
    -------
    fx : ndarray, shape (N, 5)
    F : ndarray, shape (N, 5, 5)
    Q : ndarray, shape (N, 5, 5)
    """
    X = np.asarray(x, dtype=float)
    n = X.shape[0]
    psi, v = X[:, IPSI], X[:, IV]
    cp, sp = np.cos(psi), np.sin(psi)
    c, s = np.cos(omega_ego * dt), np.sin(omega_ego * dt)
    f1 = X[:, IX] + dt * v * cp - dt * v_ego
    f2 = X[:, IY] + dt * v * sp - dt * vy_ego
    fx = np.empty_like(X)
    fx[:, IX] = c * f1 + s * f2
    fx[:, IY] = -s * f1 + c * f2
    fx[:, IPSI] = psi + dt * (X[:, IOMEGA] - omega_ego)
    fx[:, IV] = v
    fx[:, IOMEGA] = X[:, IOMEGA]

    F = np.zeros((n, STATE_DIM, STATE_DIM))
    d1_dpsi, d2_dpsi = -dt * v * sp, dt * v * cp
    F[:, IX, IX] = F[:, IY, IY] = c
    F[:, IX, IY] = s
    F[:, IY, IX] = -s
    F[:, IX, IPSI] = c * d1_dpsi + s * d2_dpsi
    F[:, IY, IPSI] = -s * d1_dpsi + c * d2_dpsi
    F[:, IX, IV] = dt * (c * cp + s * sp)
    F[:, IY, IV] = dt * (-s * cp + c * sp)
    F[:, IPSI, IPSI] = F[:, IV, IV] = F[:, IOMEGA, IOMEGA] = 1.0
    F[:, IPSI, IOMEGA] = dt

    half = 0.5 * dt * dt
    su = np.asarray(sigma_u, dtype=float)
    use_u = bool(np.any(su > 0))
    cols = 5 if use_u else 2
    gamma = np.zeros((n, STATE_DIM, cols))
    # (cos, sin)(psi - omega_ego dt) without more trigonometry
    ch, sh = cp * c + sp * s, sp * c - cp * s
    sa = np.asarray(sigma_accel, dtype=float)
    sy = np.asarray(sigma_yaw_accel, dtype=float)
    gamma[:, IX, 0] = half * ch * sa
    gamma[:, IY, 0] = half * sh * sa
    gamma[:, IV, 0] = dt * sa
    gamma[:, IPSI, 1] = half * sy
    gamma[:, IOMEGA, 1] = dt * sy
    if use_u:
        gamma[:, IX, 2] = -c * dt * su[0]
        gamma[:, IY, 2] = s * dt * su[0]
        gamma[:, IX, 3] = -s * dt * su[1]
        gamma[:, IY, 3] = -c * dt * su[1]
        gamma[:, IX, 4] = dt * (-s * f1 + c * f2) * su[2]
        gamma[:, IY, 4] = dt * (-c * f1 - s * f2) * su[2]
        gamma[:, IPSI, 4] = -dt * su[2]
    Q = gamma @ np.swapaxes(gamma, 1, 2)
    return fx, F, Q
