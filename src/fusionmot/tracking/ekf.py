"""Extended Kalman filter predict / update as pure, filterpy-style functions.

The functions work on one state (``x`` shape (n,), ``P`` shape (n, n)) or on a batch of
independent tracks (``x`` shape (N, n), ``P`` shape (N, n, n)); batch inputs are updated in one
vectorised call, which is what makes :class:`fusionmot.Tracker` fast. They never modify their
inputs.

The measurement model is linear (``H`` selects rows of the state, section II-D.2 of the
paper), so the only "extended" part is the prediction through the nonlinear ``f``. Angles need
care: the residual ``z - H x`` of a heading row must be wrapped to (-pi, pi], otherwise a track
at ``psi = 3.1`` measured at ``psi = -3.1`` would be pulled the long way round. :func:`update`
takes a ``residual`` hook for that, like filterpy's ``residual_z``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from ..geometry import wrap_angle

__all__ = [
    "predict", "update", "update_tracks", "warm_up", "joseph_covariance", "angle_residual",
    "symmetrize",
]

Residual = Callable[[np.ndarray, np.ndarray], np.ndarray]


def symmetrize(P: np.ndarray) -> np.ndarray:
    """Return ``(P + P^T) / 2`` over the last two axes."""
    return 0.5 * (P + np.swapaxes(P, -1, -2))


def angle_residual(angle_rows: Sequence[int]) -> Residual:
    """Build a residual ``a - b`` that wraps the given rows to (-pi, pi].

    Parameters
    ----------
    angle_rows : sequence of int
        Indices (in measurement space) of the angular components.

    Returns
    -------
    callable
        ``residual(a, b)`` working on (m,) or (N, m) arrays.
    """
    rows = list(angle_rows)

    def residual(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        y = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
        if rows:
            y = np.array(y, copy=True)
            y[..., rows] = wrap_angle(y[..., rows])
        return y

    return residual


_ROWS_CACHE: dict[tuple[tuple[int, ...], bytes], np.ndarray | None] = {}


def _selected_rows(H: np.ndarray) -> np.ndarray | None:
    """The state indices ``H`` selects, if it is a row selector (one 1 per row), else None."""
    if H.ndim != 2:
        return None
    key = (H.shape, H.tobytes())
    if key not in _ROWS_CACHE:
        rows = np.argmax(H, axis=1)
        selector = np.array_equal(H, np.eye(H.shape[1])[rows])
        if len(_ROWS_CACHE) > 64:
            _ROWS_CACHE.clear()
        _ROWS_CACHE[key] = rows if selector else None
    return _ROWS_CACHE[key]


def predict(
    fx: np.ndarray, P: np.ndarray, F: np.ndarray, Q: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """EKF prediction.

    .. math::  x^- = f(x), \\qquad P^- = F P F^T + Q

    Parameters
    ----------
    fx : ndarray, shape (n,) or (N, n)
        The propagated mean ``f(x)`` (computed by the motion model).
    P : ndarray, shape (n, n) or (N, n, n)
        Prior covariance.
    F : ndarray, shape (n, n) or (N, n, n)
        Jacobian of ``f`` at the prior mean.
    Q : ndarray, shape (n, n) or (N, n, n)
        Process noise.

    Returns
    -------
    x, P : ndarray
        Predicted mean (a copy of ``fx``) and symmetric covariance.
    """
    P_pred = F @ P @ np.swapaxes(F, -1, -2) + Q
    return np.array(fx, dtype=float, copy=True), symmetrize(P_pred)


def joseph_covariance(P: np.ndarray, K: np.ndarray, H: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Joseph-form posterior covariance ``(I - K H) P (I - K H)^T + K R K^T`` (symmetrised).

    Valid for any gain ``K`` and positive semi-definite by construction, unlike the short form
    ``(I - K H) P``, which loses symmetry and definiteness to round-off over long runs.
    """
    n = P.shape[-1]
    A = np.eye(n) - K @ H
    return symmetrize(A @ P @ np.swapaxes(A, -1, -2) + K @ R @ np.swapaxes(K, -1, -2))


def update(
    x: np.ndarray,
    P: np.ndarray,
    z: np.ndarray,
    R: np.ndarray,
    H: np.ndarray,
    residual: Residual = np.subtract,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Kalman measurement update with a linear ``H``, in Joseph form.

    .. math::

        \\nu = r(z, H x), \\quad S = H P H^T + R, \\quad K = P H^T S^{-1}, \\\\
        x^+ = x + K \\nu, \\quad P^+ = (I - K H) P (I - K H)^T + K R K^T

    where ``r`` is the residual function (plain subtraction, or :func:`angle_residual` for
    heading rows). ``S^{-1}`` is never formed: ``K`` comes from solving ``S K^T = H P``.

    Parameters
    ----------
    x : ndarray, shape (n,) or (N, n)
        Predicted mean(s).
    P : ndarray, shape (n, n) or (N, n, n)
        Predicted covariance(s).
    z : ndarray, shape (m,) or (N, m)
        Measurement(s).
    R : ndarray, shape (m, m) or (N, m, m)
        Measurement noise covariance(s).
    H : ndarray, shape (m, n)
        Measurement matrix (shared by the batch).
    residual : callable, optional
        ``residual(z, H x) -> nu``.

    Returns
    -------
    x, P : ndarray
        Posterior mean and covariance.
    nu, S : ndarray
        Innovation (m,)/(N, m) and its covariance (m, m)/(N, m, m).
    """
    x = np.asarray(x, dtype=float)
    P = np.asarray(P, dtype=float)
    H = np.asarray(H, dtype=float)
    rows = _selected_rows(H)
    if rows is not None:  # H picks state rows: index instead of multiplying by zeros
        nu = residual(np.asarray(z, dtype=float), x[..., rows])
        PHt = P[..., rows]
        S = symmetrize(PHt[..., rows, :] + R)
    else:
        nu = residual(np.asarray(z, dtype=float), x @ H.T)
        PHt = P @ H.T
        S = symmetrize(H @ PHt + R)
    # K^T = S^{-1} (H P)  (S and P symmetric)
    Kt = np.linalg.solve(S, np.swapaxes(PHt, -1, -2))
    K = np.swapaxes(Kt, -1, -2)
    x_post = x + (K @ nu[..., None])[..., 0]
    P_post = joseph_covariance(P, K, H, R)
    return x_post, P_post, nu, S


def update_tracks(
    X: np.ndarray, P: np.ndarray, tj: np.ndarray, z: np.ndarray, R: np.ndarray,
    rows: np.ndarray, angle: int,
) -> None:
    """:func:`update` of the tracks ``tj`` (K,) of the stacks ``X``, ``P``, in place, with
    measurements ``z`` (K, m) of the state rows ``rows`` (m,) and noise ``R`` (K, m, m);
    ``angle`` is the measurement row holding a heading (wrapped residual), -1 for none.
    Compiled (:func:`.kernels.update_rows`) where numba is installed."""
    if tj.size == 0:
        return
    k = compiled()
    if k is not None:
        k.update_rows(X, P, tj, np.ascontiguousarray(z, dtype=float),
                            np.ascontiguousarray(R, dtype=float), rows, angle)  # fmt: skip
        return
    residual = np.subtract if angle < 0 else angle_residual([angle])
    H = np.eye(P.shape[-1])[rows]
    X[tj], P[tj], _, _ = update(X[tj], P[tj], z, R, H, residual=residual)


_COMPILED: list = []


def compiled():  # noqa: ANN201 - the kernels module, or None
    """The compiled kernels (:mod:`.kernels`), or None where numba is not installed.

    Imported on first use, so that ``import fusionmot`` stays free of numba's import time."""
    if not _COMPILED:
        try:
            from . import kernels
        except ImportError:  # pragma: no cover
            kernels = None  # type: ignore[assignment]
        _COMPILED.append(kernels if kernels is not None and kernels.AVAILABLE else None)
    return _COMPILED[0]


_WARM: list[float] = []


def warm_up() -> float:
    """Load the compiled kernels now and run each once; returns the seconds it took (0.0 after
    the first call in a process, and where numba is not installed).

    The first use of the kernels imports numba and loads them from its on-disk cache (a few
    hundred milliseconds; a first compile on a new machine takes seconds).
    :class:`~fusionmot.Tracker` calls this as it is built, so that no frame pays it: a real-time
    loop must not stall on its first update."""
    if _WARM:
        return 0.0
    import time

    t0 = time.perf_counter()
    k = compiled()
    if k is not None:
        # each argument layout the tracker passes is its own compiled version, loaded on its
        # first call: read-only (frozen) and writable states; contiguous track indices and
        # a column of an (K, 2) index array (strided)
        one = np.ones(1)
        for writeable in (False, True):
            X, P = np.zeros((1, 5)), np.eye(5)[None].copy()
            X.flags.writeable = P.flags.writeable = writeable
            X, P = k.predict_ctrv(X, P, 0.1, 0.0, 0.0, 0.0, one, one, np.ones(3), one)
        for tj in (np.zeros(1, dtype=np.intp), np.zeros((2, 2), dtype=np.intp).T[0]):
            for rows, angle in ((np.array([0, 1]), -1), (np.array([0, 1, 2]), 2),
                                (np.array([2]), 0), (np.array([4]), -1)):
                m = rows.size
                k.update_rows(X, P, tj, np.zeros((tj.size, m)),
                              np.repeat(np.eye(m)[None], tj.size, axis=0), rows, angle)
        i, f = np.zeros(1, dtype=np.int64), np.zeros(1)
        for first in (False, True):
            k.absorb_rows(i, i, f, np.ones(1, dtype=bool), np.ones((1, 3)), f, np.ones((1, 4)),
                          i, i, f, i.copy(), np.ones((1, 2)), np.ones((1, 3)), f.copy(), f.copy(),
                          np.ones((1, 4)), f, 1e-6, 0.5, first, True)
        k.close_cycle_rows(np.ones((1, 3), dtype=bool), i, i, i, i, np.ones(1, dtype=bool),
                           np.zeros(1, dtype=bool), np.ones((1, 4), dtype=np.int64))
        k.pose_pieces(np.array([0.0, 0.1]), np.zeros((2, 3)), np.full(5, 0.5), np.full(5, 0.2))
    _WARM.append(time.perf_counter() - t0)
    return _WARM[0]
