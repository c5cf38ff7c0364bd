"""The compiled filter loops against the numpy forms they replace (which are checked against
finite differences and filterpy in test_tracking_motion.py / test_tracking_ekf.py)."""

from __future__ import annotations

import numpy as np
import pytest

from fusionmot.geometry import wrap_angle
from fusionmot.tracking import ekf, kernels
from fusionmot.tracking.motion import predict_terms

pytestmark = pytest.mark.skipif(not kernels.AVAILABLE, reason="numba is not installed")


def _stack(rng, n):
    X = np.column_stack([rng.uniform(-40, 40, (n, 2)), rng.uniform(-3, 3, n),
                         rng.uniform(-5, 15, n), rng.uniform(-0.5, 0.5, n)])
    A = rng.normal(size=(n, 5, 5))
    P = A @ np.swapaxes(A, 1, 2) + 0.1 * np.eye(5)
    return X, P


@pytest.mark.parametrize("su", [(0.0, 0.0, 0.0), (0.05, 0.05, 0.005)])
def test_predict_kernel_matches_the_numpy_prediction(su):
    rng = np.random.default_rng(0)
    X, P = _stack(rng, 12)
    sa, sy, lim = rng.uniform(0.5, 3, 12), rng.uniform(0.2, 2, 12), np.full(12, 0.4)
    fx, F, Q = predict_terms(X, 0.1, 8.0, 0.3, 0.2, sa, sy, su)
    want_X, want_P = ekf.predict(fx, P, F, Q)
    want_X[:, 2] = wrap_angle(want_X[:, 2])
    want_X[:, 4] = np.clip(want_X[:, 4], -lim, lim)
    got_X, got_P = kernels.predict_ctrv(X, P, 0.1, 8.0, 0.3, 0.2, sa, sy, np.array(su), lim)
    np.testing.assert_allclose(got_X, want_X, rtol=0, atol=1e-12)
    np.testing.assert_allclose(got_P, want_P, rtol=1e-12, atol=1e-12)
    assert (np.abs(got_X[:, 4]) <= 0.4).all()


@pytest.mark.parametrize(("rows", "angle"), [([0, 1], -1), ([0, 1, 2], 2), ([4], -1), ([2], 0)])
def test_update_kernel_matches_the_numpy_update(rows, angle):
    rng = np.random.default_rng(1)
    X, P = _stack(rng, 9)
    tj = np.array([0, 3, 4, 8])
    m = len(rows)
    z = X[tj][:, rows] + rng.normal(0, 0.5, (4, m))
    if angle >= 0:
        z[:, angle] += 2 * np.pi  # a wrapped residual must not see the 2 pi
    B = rng.normal(size=(4, m, m))
    R = B @ np.swapaxes(B, 1, 2) + 0.05 * np.eye(m)
    H = np.eye(5)[rows]
    residual = np.subtract if angle < 0 else ekf.angle_residual([angle])
    want_X, want_P = X.copy(), P.copy()
    want_X[tj], want_P[tj], _, _ = ekf.update(X[tj], P[tj], z, R, H, residual=residual)
    got_X, got_P = X.copy(), P.copy()
    kernels.update_rows(got_X, got_P, tj, z, R, np.array(rows), angle)
    np.testing.assert_allclose(got_X, want_X, rtol=0, atol=1e-10)
    np.testing.assert_allclose(got_P, want_P, rtol=1e-10, atol=1e-10)
    np.testing.assert_array_equal(np.delete(got_X, tj, 0), np.delete(X, tj, 0))  # others kept


def test_warm_up_compiles_the_signatures_a_tracker_uses():
    """After ``warm_up`` (which every Tracker runs as it is built), a tracker's frames add no
    new compiled signature: no frame pays a compile or a cache load."""
    from fusionmot import CameraMeasurement, EgoMotion, LidarMeasurement, Tracker
    from fusionmot.tracking import ekf

    ekf.warm_up()
    assert ekf.warm_up() == 0.0  # once per process
    before = {f: len(f.signatures) for f in (kernels.predict_ctrv, kernels.update_rows)}
    assert all(n > 0 for n in before.values())
    tracker = Tracker()
    for k in range(4):
        tracker.step(0.1 * k, ego=EgoMotion(v=5.0, omega=0.05),
                     lidar=[LidarMeasurement(x=10.0 + 0.3 * k, y=1.0)],
                     camera=[CameraMeasurement(x=10.2 + 0.3 * k, y=1.0, psi=0.1, cls="car")])
    assert tracker.tracks, "the scenario must exercise the update kernels"
    assert {f: len(f.signatures) for f in before} == before
