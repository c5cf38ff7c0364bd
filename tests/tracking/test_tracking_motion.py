"""Motion model: f(x) against the paper's equations, Jacobians against finite differences, Q."""

from __future__ import annotations

import numpy as np
import pytest

from fusionmot.tracking.motion import (
    ctrv_ego_f,
    ctrv_ego_input_jacobian,
    ctrv_ego_jacobian,
    ego_input_noise,
    process_noise,
)


def _fd_jacobian(fun, x0: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    """Central finite differences of fun: R^n -> R^m at x0."""
    cols = []
    for k in range(x0.size):
        e = np.zeros_like(x0)
        e[k] = eps
        cols.append((fun(x0 + e) - fun(x0 - e)) / (2 * eps))
    return np.stack(cols, axis=-1)


def _random_cases(n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    for k in range(n):
        x = np.array(
            [
                rng.uniform(-60, 60),
                rng.uniform(-30, 30),
                rng.uniform(-np.pi, np.pi),
                rng.uniform(-5, 25),
                # cover omega ~ 0 exactly, tiny, moderate and very large
                [0.0, 1e-9, rng.uniform(-1, 1), rng.uniform(-8, 8)][k % 4],
            ]
        )
        dt = rng.uniform(0.01, 0.5)
        u = (rng.uniform(-2, 30), rng.uniform(-1, 1), [0.0, 1e-10, rng.uniform(-1, 1), 6.0][k % 4])
        yield x, dt, u


def test_f_matches_paper_equations_by_hand():
    # x=10, y=2, psi=pi/2, v=3, omega=0.2; dt=0.1; ego vx=5, vy=0.5, omega=0.3
    x = np.array([10.0, 2.0, np.pi / 2, 3.0, 0.2])
    f1 = 10.0 + 0.1 * 3.0 * 0.0 - 0.1 * 5.0  # 9.5
    f2 = 2.0 + 0.1 * 3.0 * 1.0 - 0.1 * 0.5  # 2.25
    c, s = np.cos(0.03), np.sin(0.03)
    expected = [f1 * c + f2 * s, -f1 * s + f2 * c, np.pi / 2 + 0.1 * (0.2 - 0.3), 3.0, 0.2]
    np.testing.assert_allclose(ctrv_ego_f(x, 0.1, 5.0, 0.5, 0.3), expected, atol=1e-12)


def test_static_object_seen_from_turning_ego_stays_static_in_world():
    # An object at rest in the world: its ego-frame position rotates/translates with the ego.
    x = np.array([10.0, 0.0, 0.0, 0.0, 0.0])
    out = ctrv_ego_f(x, 1.0, 0.0, 0.0, np.pi / 2)  # ego turns left 90 deg in place
    np.testing.assert_allclose(out[:2], [0.0, -10.0], atol=1e-12)  # object now on the right
    np.testing.assert_allclose(out[2], -np.pi / 2)


def test_batch_equals_single():
    cases = list(_random_cases(8))
    X = np.stack([c[0] for c in cases])
    dt, u = cases[0][1], cases[0][2]
    batch = ctrv_ego_f(X, dt, *u)
    Fb = ctrv_ego_jacobian(X, dt, *u)
    for k in range(len(X)):
        np.testing.assert_allclose(batch[k], ctrv_ego_f(X[k], dt, *u), rtol=0, atol=1e-12)
        np.testing.assert_allclose(Fb[k], ctrv_ego_jacobian(X[k], dt, *u), rtol=0, atol=1e-12)


@pytest.mark.parametrize("case", list(_random_cases(40)))
def test_state_jacobian_vs_finite_differences(case):
    x, dt, u = case
    F = ctrv_ego_jacobian(x, dt, *u)
    F_fd = _fd_jacobian(lambda s: ctrv_ego_f(s, dt, *u), x)
    np.testing.assert_allclose(F, F_fd, rtol=1e-6, atol=1e-7)
    assert np.linalg.det(F) == pytest.approx(1.0, abs=1e-9)


@pytest.mark.parametrize("case", list(_random_cases(40, seed=1)))
def test_input_jacobian_vs_finite_differences(case):
    x, dt, u = case
    G = ctrv_ego_input_jacobian(x, dt, *u)
    G_fd = _fd_jacobian(lambda uu: ctrv_ego_f(x, dt, *uu), np.array(u, dtype=float))
    np.testing.assert_allclose(G, G_fd, rtol=1e-6, atol=1e-7)


def test_process_noise_by_hand():
    x = np.array([5.0, 1.0, np.pi / 3, 4.0, 0.1])
    dt, sa, sy, we = 0.1, 2.0, 0.5, 0.4
    h = dt * dt / 2
    heading = np.pi / 3 - we * dt
    g_a = np.array([h * np.cos(heading), h * np.sin(heading), 0, dt, 0])
    g_y = np.array([0, 0, h, 0, dt])
    expected = sa**2 * np.outer(g_a, g_a) + sy**2 * np.outer(g_y, g_y)
    Q = process_noise(x, dt, sa, sy, we)
    np.testing.assert_allclose(Q, expected, atol=1e-15)
    np.testing.assert_allclose(Q, Q.T)
    eig = np.linalg.eigvalsh(Q)
    assert eig.min() > -1e-15 and np.sum(eig > 1e-12) == 2  # PSD, rank 2


def test_process_noise_matches_monte_carlo_of_its_noise_model():
    """Sample piecewise-constant accelerations, integrate them, compare the spread with Q."""
    rng = np.random.default_rng(3)
    x = np.array([8.0, -2.0, 0.7, 6.0, 0.3])
    dt, sa, sy, we = 0.1, 1.5, 0.8, 0.2
    n = 200_000
    a = rng.normal(0, sa, n)
    al = rng.normal(0, sy, n)
    # object moves along psi, plus 0.5 a dt^2 along psi; then the ego-frame rotation
    disp = 0.5 * a * dt * dt
    f1 = x[0] + dt * x[3] * np.cos(x[2]) + disp * np.cos(x[2])
    f2 = x[1] + dt * x[3] * np.sin(x[2]) + disp * np.sin(x[2])
    c, s = np.cos(we * dt), np.sin(we * dt)
    samples = np.column_stack(
        [
            c * f1 + s * f2,
            -s * f1 + c * f2,
            x[2] + dt * (x[4] - we) + 0.5 * al * dt * dt,
            x[3] + a * dt,
            x[4] + al * dt,
        ]
    )
    Q = process_noise(x, dt, sa, sy, we)
    C = np.cov(samples.T)
    scale = np.sqrt(np.outer(np.diag(Q), np.diag(Q)))
    assert np.all(np.abs(C - Q) <= 0.02 * scale)  # 2 % of the std product, entry by entry


def test_per_track_sigmas_broadcast():
    X = np.zeros((3, 5))
    Q = process_noise(X, 0.1, np.array([1.0, 2.0, 3.0]), np.array([0.1, 0.2, 0.3]))
    assert Q.shape == (3, 5, 5)
    assert Q[2, 3, 3] == pytest.approx((3.0 * 0.1) ** 2)
    assert Q[1, 4, 4] == pytest.approx((0.2 * 0.1) ** 2)


def test_ego_input_noise_is_G_sigma_G():
    x = np.array([20.0, 5.0, 0.2, 3.0, 0.0])
    dt, u = 0.1, (10.0, 0.2, 0.1)
    G = ctrv_ego_input_jacobian(x, dt, *u)
    Sigma = np.diag([0.1**2, 0.05**2, 0.01**2])
    np.testing.assert_allclose(ego_input_noise(x, dt, *u, 0.1, 0.05, 0.01), G @ Sigma @ G.T)
    # a yaw-rate error moves a far object sideways more than a near one
    far = ego_input_noise(np.array([40.0, 0, 0, 0, 0]), dt, *u, 0, 0, 0.01)
    near = ego_input_noise(np.array([5.0, 0, 0, 0, 0]), dt, *u, 0, 0, 0.01)
    assert far[1, 1] > 10 * near[1, 1]


@pytest.mark.parametrize("sigma_u", [(0.0, 0.0, 0.0), (0.1, 0.05, 0.01)])
def test_predict_terms_equals_the_separate_functions(sigma_u):
    from fusionmot.tracking.motion import predict_terms

    cases = list(_random_cases(12, seed=5))
    X = np.stack([c[0] for c in cases])
    dt, u = 0.1, (7.0, 0.3, 0.2)
    sa, sy = np.linspace(0.5, 3.0, len(X)), np.linspace(0.1, 2.0, len(X))
    fx, F, Q = predict_terms(X, dt, *u, sa, sy, sigma_u)
    np.testing.assert_allclose(fx, ctrv_ego_f(X, dt, *u), rtol=0, atol=1e-12)
    np.testing.assert_allclose(F, ctrv_ego_jacobian(X, dt, *u), rtol=0, atol=1e-12)
    Q_ref = process_noise(X, dt, sa, sy, u[2]) + ego_input_noise(X, dt, *u, *sigma_u)
    np.testing.assert_allclose(Q, Q_ref, rtol=1e-12, atol=1e-15)
