"""EKF functions: against filterpy, angle residuals, heading flips, long-run SPD."""

from __future__ import annotations

import numpy as np
import pytest
from filterpy.kalman import ExtendedKalmanFilter

from fusionmot.tracking import ekf
from fusionmot.tracking.measurement import (
    H_CAMERA,
    H_LIDAR,
    camera_noise,
    resolve_heading_flip,
)
from fusionmot.tracking.motion import ctrv_ego_f, ctrv_ego_jacobian, process_noise

RESID = ekf.angle_residual([2])


def _wrap(a):
    return np.pi - np.mod(np.pi - a, 2 * np.pi)


def test_same_as_filterpy_ekf_over_a_sequence():
    rng = np.random.default_rng(7)
    x0 = np.array([15.0, -3.0, 3.0, 6.0, 0.2])  # heading near pi: residual wrap matters
    P0 = np.diag([0.3, 0.3, 0.2, 4.0, 0.3])
    dt, u = 0.1, (7.0, 0.1, 0.05)

    fp = ExtendedKalmanFilter(dim_x=5, dim_z=3)
    fp.x, fp.P = x0.copy(), P0.copy()
    x, P = x0.copy(), P0.copy()
    R_l = np.diag([0.02, 0.03])
    R_c = np.diag([0.2, 0.1, 0.01])

    for k in range(60):
        F = ctrv_ego_jacobian(x, dt, *u)
        Q = process_noise(x, dt, 1.5, 0.6, u[2])
        x, P = ekf.predict(ctrv_ego_f(x, dt, *u), P, F, Q)
        fp.F, fp.Q = F, Q
        fp.predict_x = lambda _u=0: setattr(fp, "x", ctrv_ego_f(fp.x, dt, *u))
        fp.predict()
        if k % 3 == 0:  # LiDAR (x, y)
            z = x[:2] + rng.normal(0, 0.15, 2)
            x, P, _, _ = ekf.update(x, P, z, R_l, H_LIDAR)
            fp.dim_z = 2
            fp.update(z, lambda s: np.asarray(H_LIDAR), lambda s: H_LIDAR @ s, R=R_l)
        else:  # camera (x, y, psi), heading measured across the +-pi seam
            z = np.r_[x[:2] + rng.normal(0, 0.3, 2), _wrap(x[2] + rng.normal(0, 0.1))]
            x, P, _, _ = ekf.update(x, P, z, R_c, H_CAMERA, residual=RESID)
            fp.update(
                z, lambda s: np.asarray(H_CAMERA), lambda s: H_CAMERA @ s, R=R_c, residual=RESID
            )
        np.testing.assert_allclose(x, fp.x, rtol=0, atol=1e-9)
        np.testing.assert_allclose(P, fp.P, rtol=0, atol=1e-9)


def test_batch_update_equals_single_updates():
    rng = np.random.default_rng(1)
    n = 6
    X = rng.normal(size=(n, 5))
    A = rng.normal(size=(n, 5, 5))
    P = A @ A.transpose(0, 2, 1) + np.eye(5)
    Z = rng.normal(size=(n, 3))
    R = camera_noise(rng.uniform(5, 40, (n, 2)), np.tile([0.1, 0.03], (n, 1)),
                     np.tile([0.05, 0.01], (n, 1)), np.full(n, 0.1))
    Xb, Pb, nub, Sb = ekf.update(X, P, Z, R, H_CAMERA, residual=RESID)
    for k in range(n):
        x, p, nu, S = ekf.update(X[k], P[k], Z[k], R[k], H_CAMERA, residual=RESID)
        np.testing.assert_allclose(Xb[k], x, atol=1e-12)
        np.testing.assert_allclose(Pb[k], p, atol=1e-12)
        np.testing.assert_allclose(nub[k], nu, atol=1e-12)
        np.testing.assert_allclose(Sb[k], S, atol=1e-12)


def test_joseph_equals_short_form_for_optimal_gain():
    P = np.diag([1.0, 2.0, 0.5, 3.0, 0.2])
    R = np.diag([0.1, 0.2])
    S = H_LIDAR @ P @ H_LIDAR.T + R
    K = P @ H_LIDAR.T @ np.linalg.inv(S)
    short = (np.eye(5) - K @ H_LIDAR) @ P
    np.testing.assert_allclose(ekf.joseph_covariance(P, K, H_LIDAR, R), short, atol=1e-12)


@pytest.mark.parametrize(
    ("a", "b", "expected"),
    [
        (np.pi - 0.1, -np.pi + 0.1, -0.2),  # across the seam: the short way
        (-np.pi + 0.1, np.pi - 0.1, 0.2),
        (0.3, -0.2, 0.5),
        (np.pi, -np.pi, 0.0),
        (3 * np.pi, 0.0, np.pi),  # half-open interval: +pi, never -pi
        (0.0, np.pi, np.pi),
    ],
)
def test_angle_residual_wraps(a, b, expected):
    r = ekf.angle_residual([0])(np.array([a]), np.array([b]))
    assert r[0] == pytest.approx(expected, abs=1e-12)
    assert -np.pi < r[0] <= np.pi


def test_heading_update_across_pi_goes_the_short_way():
    x = np.array([10.0, 0.0, np.pi - 0.05, 5.0, 0.0])
    P = np.diag([0.1, 0.1, 0.1, 1.0, 0.1])
    z = np.array([10.0, 0.0, -np.pi + 0.05])  # 0.1 rad away across the seam
    R = np.diag([0.1, 0.1, 0.1])
    x_post, _, nu, _ = ekf.update(x, P, z, R, H_CAMERA, residual=RESID)
    assert nu[2] == pytest.approx(0.1)
    assert abs(_wrap(x_post[2] - np.pi)) == pytest.approx(0.0, abs=1e-12)  # halfway = pi
    # without wrapping the update would swing the heading through zero
    x_bad, _, _, _ = ekf.update(x, P, z, R, H_CAMERA)
    assert abs(x_bad[2]) < 0.2


def test_heading_flip_resolution():
    pred = np.array([0.1, 0.1, 3.0, 3.0, -3.0])
    meas = np.array([0.1 + np.pi, 0.4, -0.2, 3.0 - np.pi + 0.1, 0.1])
    enabled = np.array([True, True, True, True, False])
    psi, flipped = resolve_heading_flip(meas, pred, enabled, np.full(5, np.pi / 2))
    np.testing.assert_array_equal(flipped, [True, False, True, True, False])
    np.testing.assert_allclose(psi[:4], _wrap(np.array([0.1, 0.4, np.pi - 0.2, 3.1])), atol=1e-12)
    assert psi[4] == pytest.approx(0.1)  # switched off: untouched
    assert np.all((psi > -np.pi) & (psi <= np.pi))


def test_long_run_keeps_covariance_spd():
    """10 000 predict/update cycles with tiny and huge noise: P stays symmetric and PD."""
    rng = np.random.default_rng(5)
    x = np.array([20.0, 3.0, 0.5, 8.0, 0.1])
    P = np.diag([1.0, 1.0, 1.0, 10.0, 1.0])
    u = (8.0, 0.0, 0.05)
    for k in range(10_000):
        dt = 0.1 if k % 50 else 2.0
        x, P = ekf.predict(
            ctrv_ego_f(x, dt, *u), P, ctrv_ego_jacobian(x, dt, *u), process_noise(x, dt, 2.0, 0.5)
        )
        x[2] = _wrap(x[2])
        scale = 1e-4 if k % 7 else 1e2
        if k % 2:
            R = np.diag([scale, scale])
            x, P, _, _ = ekf.update(x, P, x[:2] + rng.normal(0, 0.1, 2), R, H_LIDAR)
        else:
            R = np.diag([scale, scale, 1e-6])
            z = np.r_[x[:2] + rng.normal(0, 0.1, 2), x[2]]
            x, P, _, _ = ekf.update(x, P, z, R, H_CAMERA, residual=RESID)
        x[:2] = np.clip(x[:2], -1e3, 1e3)
        np.testing.assert_array_equal(P, P.T)
        assert np.linalg.eigvalsh(P).min() > 0, k
    assert np.all(np.isfinite(x))


def test_update_with_a_general_H_matches_the_row_selector_path():
    """A non-selector H (rotated position) goes through the matrix path; compare with filterpy."""
    from filterpy.kalman import update as fp_update

    rng = np.random.default_rng(3)
    x = rng.normal(size=5)
    A = rng.normal(size=(5, 5))
    P = A @ A.T + np.eye(5)
    c, s = np.cos(0.3), np.sin(0.3)
    H = np.array([[c, s, 0, 0, 0], [-s, c, 0, 0, 0]])
    R = np.diag([0.1, 0.2])
    z = rng.normal(size=2)
    x1, P1, _, _ = ekf.update(x, P, z, R, H)
    x2, P2, *_ = fp_update(x, P, z, R, H)
    np.testing.assert_allclose(x1, x2, atol=1e-10)
    np.testing.assert_allclose(P1, P2, atol=1e-10)
    # a selector H through both paths
    Hs = np.eye(5)[[0, 1]]
    x3, P3, *_ = fp_update(x, P, z, R, Hs)
    x4, P4, _, _ = ekf.update(x, P, z, R, Hs)
    np.testing.assert_allclose(x4, x3, atol=1e-10)
    np.testing.assert_allclose(P4, P3, atol=1e-10)
