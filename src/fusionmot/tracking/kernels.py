"""Compiled (numba) forms of the filter's two hot loops: the CTRV prediction and the Joseph
update with a row-selecting ``H``.

They compute exactly the equations of :func:`.motion.predict_terms` with :func:`.ekf.predict`,
and of :func:`.ekf.update` (tests check them against those, which are checked against
finite differences and filterpy), one track at a time with the 5x5 algebra written out. For
the few tracks of a KITTI frame this is where the tracker's time went: the vectorised numpy
forms spend most of it in the per-call overhead of ~60 small array operations. Compiled once
per installation (``cache=True``) and imported on first use (:func:`.ekf.compiled`);
without numba the tracker uses the numpy forms.

The same holds for three bookkeeping loops of a frame, which give the same numbers as their
numpy forms to the bit (integer arithmetic, or the same float operations in the same order;
tests compare them): the end of a management cycle (:func:`close_cycle_rows`), the
detections' votes and attributes (:func:`absorb_rows`) and the camera-track distances
(:func:`mahalanobis_pairs`). :func:`pose_pieces` is the stream's odometry integral
(:meth:`.odometry.Odometry.pose_change`): scalar ``math.cos`` / ``math.sin`` instead of
numpy's, so equal to round-off only. Every argument layout the tracker passes is compiled by
:func:`.ekf.warm_up`, so no frame pays a compile or a cache load.
"""

from __future__ import annotations

import math

import numpy as np

try:  # numba is an optional accelerator
    from numba import types as _nbt

    from .._jit import njit

    AVAILABLE = True

    def _pairs_signatures() -> list:
        # any layout (views of the state stacks); the tracks' X and P read-only (a frozen
        # TrackSet) or not: one compiled version each, not one per layout seen
        def arr(ndim: int, readonly: bool = False):  # noqa: ANN202
            return _nbt.Array(_nbt.float64, ndim, "A", readonly=readonly)

        return [arr(2)(arr(2), arr(2, ro), arr(3, ro), arr(3)) for ro in (False, True)]

    _PAIRS_SIGNATURES = _pairs_signatures()
except ImportError:  # pragma: no cover - exercised only without numba
    AVAILABLE = False
    _PAIRS_SIGNATURES = None

    def njit(**options):  # type: ignore[no-redef]
        return lambda f: f


__all__ = ["AVAILABLE", "predict_ctrv", "update_rows", "pose_pieces", "close_cycle_rows",
           "absorb_rows", "mahalanobis_pairs"]


@njit()
def _wrap(a: float) -> float:
    # the same as geometry.wrap_angle: pi - mod(pi - a, 2 pi), in (-pi, pi]
    return math.pi - np.mod(math.pi - a, 2.0 * math.pi)


@njit()
def predict_ctrv(
    X: np.ndarray,
    P: np.ndarray,
    dt: float,
    v_e: float,
    vy_e: float,
    w_e: float,
    sigma_accel: np.ndarray,
    sigma_yaw: np.ndarray,
    su: np.ndarray,
    max_yaw: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Predicted ``(X, P)`` of N tracks: ``f(x)``, ``F P F^T + Q`` (symmetrised), the heading
    wrapped and the yaw rate bounded by ``max_yaw`` (N,).

    Parameters as :func:`.motion.predict_terms` (``su`` the three ego-speed error stds).
    """
    n = X.shape[0]
    Xo = np.empty((n, 5))
    Po = np.empty((n, 5, 5))
    c, s = math.cos(w_e * dt), math.sin(w_e * dt)
    half = 0.5 * dt * dt
    use_u = su[0] > 0 or su[1] > 0 or su[2] > 0
    ncol = 5 if use_u else 2
    F = np.zeros((5, 5))
    G = np.zeros((5, 5))
    FP = np.empty((5, 5))
    for i in range(n):
        psi, v = X[i, 2], X[i, 3]
        cp, sp = math.cos(psi), math.sin(psi)
        f1 = X[i, 0] + dt * v * cp - dt * v_e
        f2 = X[i, 1] + dt * v * sp - dt * vy_e
        Xo[i, 0] = c * f1 + s * f2
        Xo[i, 1] = -s * f1 + c * f2
        Xo[i, 2] = psi + dt * (X[i, 4] - w_e)
        Xo[i, 3] = v
        Xo[i, 4] = X[i, 4]
        d1, d2 = -dt * v * sp, dt * v * cp
        F[0, 0] = c
        F[1, 1] = c
        F[0, 1] = s
        F[1, 0] = -s
        F[0, 2] = c * d1 + s * d2
        F[1, 2] = -s * d1 + c * d2
        F[0, 3] = dt * (c * cp + s * sp)
        F[1, 3] = dt * (-s * cp + c * sp)
        F[2, 2] = 1.0
        F[3, 3] = 1.0
        F[4, 4] = 1.0
        F[2, 4] = dt
        ch, sh = cp * c + sp * s, sp * c - cp * s
        sa, sy = sigma_accel[i], sigma_yaw[i]
        G[0, 0] = half * ch * sa
        G[1, 0] = half * sh * sa
        G[3, 0] = dt * sa
        G[2, 1] = half * sy
        G[4, 1] = dt * sy
        if use_u:
            G[0, 2] = -c * dt * su[0]
            G[1, 2] = s * dt * su[0]
            G[0, 3] = -s * dt * su[1]
            G[1, 3] = -c * dt * su[1]
            G[0, 4] = dt * (-s * f1 + c * f2) * su[2]
            G[1, 4] = dt * (-c * f1 - s * f2) * su[2]
            G[2, 4] = -dt * su[2]
        for a in range(5):
            for b in range(5):
                acc = 0.0
                for k in range(5):
                    acc += F[a, k] * P[i, k, b]
                FP[a, b] = acc
        for a in range(5):
            for b in range(5):
                acc = 0.0
                for k in range(5):
                    acc += FP[a, k] * F[b, k]
                q = 0.0
                for k in range(ncol):
                    q += G[a, k] * G[b, k]
                Po[i, a, b] = acc + q
        for a in range(5):
            for b in range(a + 1, 5):
                m = 0.5 * (Po[i, a, b] + Po[i, b, a])
                Po[i, a, b] = m
                Po[i, b, a] = m
        Xo[i, 2] = _wrap(Xo[i, 2])
        lim = max_yaw[i]
        if Xo[i, 4] > lim:
            Xo[i, 4] = lim
        elif Xo[i, 4] < -lim:
            Xo[i, 4] = -lim
    return Xo, Po


@njit()
def update_rows(
    X: np.ndarray,
    P: np.ndarray,
    tracks: np.ndarray,
    z: np.ndarray,
    R: np.ndarray,
    sel: np.ndarray,
    angle: int,
) -> None:
    """Joseph-form Kalman update, in place, of the tracks ``tracks`` (K,) with measurements
    ``z`` (K, m) of the state rows ``sel`` (m,) and noise ``R`` (K, m, m); ``angle`` is the
    measurement row whose residual is wrapped (-1 for none).

    ``nu = z - x[sel]``, ``S = P[sel, sel] + R``, ``K = P[:, sel] S^-1``, ``x += K nu``,
    ``P = (I - K H) P (I - K H)^T + K R K^T``, symmetrised (:func:`.ekf.update`).
    """
    m = sel.shape[0]
    S = np.empty((m, m))
    PHt = np.empty((5, m))
    A = np.empty((5, 5))
    AP = np.empty((5, 5))
    nu = np.empty(m)
    for k in range(tracks.shape[0]):
        j = tracks[k]
        for a in range(m):
            nu[a] = z[k, a] - X[j, sel[a]]
            for b in range(m):
                S[a, b] = P[j, sel[a], sel[b]] + R[k, a, b]
        if angle >= 0:
            nu[angle] = _wrap(nu[angle])
        for a in range(m):
            for b in range(a + 1, m):
                t = 0.5 * (S[a, b] + S[b, a])
                S[a, b] = t
                S[b, a] = t
        finite = True
        for a in range(m):
            for b in range(m):
                if not math.isfinite(S[a, b]):
                    finite = False
        if not finite:  # an overflowed prediction: leave it non-finite for the caller's check
            X[j, 0] = math.nan
            continue
        for a in range(5):
            for b in range(m):
                PHt[a, b] = P[j, a, sel[b]]
        # K^T = S^-1 (H P): solve S K^T = PHt^T
        Kt = np.linalg.solve(S, PHt.T.copy())
        for a in range(5):
            acc = 0.0
            for b in range(m):
                acc += Kt[b, a] * nu[b]
            X[j, a] += acc
        for a in range(5):
            for b in range(5):
                A[a, b] = 1.0 if a == b else 0.0
            for b in range(m):
                A[a, sel[b]] -= Kt[b, a]
        for a in range(5):
            for b in range(5):
                acc = 0.0
                for c in range(5):
                    acc += A[a, c] * P[j, c, b]
                AP[a, b] = acc
        for a in range(5):
            for b in range(a, 5):
                acc = 0.0
                for c in range(5):
                    acc += AP[a, c] * A[b, c]
                kr = 0.0
                for c in range(m):
                    for d in range(m):
                        kr += Kt[c, a] * R[k, c, d] * Kt[d, b]
                P[j, a, b] = acc + kr
                P[j, b, a] = acc + kr


@njit()
def close_cycle_rows(
    history: np.ndarray,
    age: np.ndarray,
    hits: np.ndarray,
    status: np.ndarray,
    cls: np.ndarray,
    cycle_hit: np.ndarray,
    fresh: np.ndarray,
    mn: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """New ``(history, age, hits, status)`` of N tracks at the end of a management cycle:
    :func:`.management.close_cycle` with :func:`.management.next_status_codes`, one track at a
    time (integer arithmetic only, so the same numbers).

    Status codes as :mod:`.trackset` (0 tentative, 1 confirmed, 2 deleted); ``mn`` (K, 4) the
    classes' ``(M_c, N_c, M_e, N_e)``.
    """
    n, h = history.shape
    hist_o = history.copy()
    age_o = age.copy()
    hits_o = hits.copy()
    status_o = status.copy()
    run = np.empty(h, dtype=np.int64)
    for j in range(n):
        if fresh[j]:
            continue
        hit = cycle_hit[j]
        for c in range(h - 1):
            hist_o[j, c] = history[j, c + 1]
        hist_o[j, h - 1] = hit
        a = age[j] + 1
        age_o[j] = a
        if hit:
            hits_o[j] = hits[j] + 1
        s = status[j]
        if hit and s == 1:
            continue
        k = cls[j]
        m_c, n_c, m_e, n_e = mn[k, 0], mn[k, 1], mn[k, 2], mn[k, 3]
        length = min(a + 1, h)
        acc = 0
        for c in range(h):  # run[c]: hits in the last c + 1 columns
            if hist_o[j, h - 1 - c]:
                acc += 1
            run[c] = acc
        seen_first = min(n_c, length)
        older = length - seen_first
        newer = run[older - 1] if older > 0 else 0
        hits_first = run[length - 1] - newer
        misses_first = seen_first - hits_first
        seen_last = min(n_e, length)
        hits_last = run[(seen_last - 1) % h] + n_e - seen_last
        out = 2
        if s == 0:
            if misses_first <= n_c - m_c:
                out = 0
            if hits_first >= m_c:
                out = 1
        elif s == 1 and hits_last >= m_e:
            out = 1
        status_o[j] = out
    return hist_o, age_o, hits_o, status_o


@njit()
def absorb_rows(
    rows: np.ndarray,
    det_cls: np.ndarray,
    det_score: np.ndarray,
    det_has_dims: np.ndarray,
    det_dims: np.ndarray,
    det_height: np.ndarray,
    det_box2d: np.ndarray,
    extra_rows: np.ndarray,
    extra_cls: np.ndarray,
    extra_votes: np.ndarray,
    cls: np.ndarray,
    votes: np.ndarray,
    dims: np.ndarray,
    height: np.ndarray,
    score: np.ndarray,
    box2d: np.ndarray,
    min_score: np.ndarray,
    min_vote: float,
    a: float,
    first: bool,
    vote_class: bool,
) -> None:
    """:func:`.attributes.absorb_detections` on tracks ``rows`` (K,), in place, one track at a
    time: the detection of each (its class, score, dims, height, box; NaN where missing)
    votes, then the ``extra`` votes (its ``other_scores``, in order), then the class may
    switch and the attributes are smoothed with weight ``a`` (``first``: taken as they are).
    The same arithmetic as the numpy form, in the same order."""
    nk = votes.shape[1]
    for i in range(rows.shape[0]):
        s = det_score[i]
        if first or s >= min_score[det_cls[i]]:
            votes[rows[i], det_cls[i]] += max(s, min_vote)
    for e in range(extra_rows.shape[0]):
        votes[extra_rows[e], extra_cls[e]] += extra_votes[e]
    b = 1 - a
    for i in range(rows.shape[0]):
        r = rows[i]
        if vote_class:
            best = 0
            for c in range(1, nk):
                if votes[r, c] > votes[r, best]:
                    best = c
            if votes[r, best] > votes[r, cls[r]]:
                cls[r] = best
        s = det_score[i]
        score[r] = s if first else b * score[r] + a * s
        if det_has_dims[i]:
            keep = first or math.isnan(dims[r, 0])
            for c in range(3):
                d = det_dims[i, c]
                dims[r, c] = d if keep else b * dims[r, c] + a * d
        h = det_height[i]
        if not math.isnan(h):
            height[r] = h if (first or math.isnan(height[r])) else b * height[r] + a * h
        if not math.isnan(det_box2d[i, 0]):
            for c in range(4):
                box2d[r, c] = det_box2d[i, c]


@njit(signature_or_function=_PAIRS_SIGNATURES)
def mahalanobis_pairs(
    z: np.ndarray, mean: np.ndarray, S: np.ndarray, S_meas: np.ndarray
) -> np.ndarray:
    """(M, N) squared Mahalanobis distances of :func:`.association.mahalanobis_sq` with a
    per-track ``S`` (N, 2, 2) plus a per-measurement ``S_meas`` (M, 2, 2), pair by pair with
    the same arithmetic in the same order. Compiled for arrays of any layout, ``mean`` and
    ``S`` read-only or both writable; ``z`` and ``S_meas`` writable."""
    m, n = z.shape[0], mean.shape[0]
    out = np.empty((m, n))
    for i in range(m):
        am, dm = S_meas[i, 0, 0], S_meas[i, 1, 1]
        bm = 0.5 * (S_meas[i, 0, 1] + S_meas[i, 1, 0])
        for j in range(n):
            nx = z[i, 0] - mean[j, 0]
            ny = z[i, 1] - mean[j, 1]
            a = S[j, 0, 0] + am
            d = S[j, 1, 1] + dm
            b = 0.5 * (S[j, 0, 1] + S[j, 1, 0]) + bm
            out[i, j] = (d * nx * nx - 2.0 * b * nx * ny + a * ny * ny) / (a * d - b * b)
    return out


@njit()
def pose_pieces(
    knots: np.ndarray, vals: np.ndarray, nodes: np.ndarray, weights: np.ndarray
) -> tuple[float, float, float]:
    """The ego's displacement ``(x, y)`` [m] and heading change [rad] over the pieces between
    ``knots`` (K,) [s], with the speeds ``vals`` (K, 3) ``(v, vy, omega)`` at them linear in
    between: :meth:`.odometry.Odometry.pose_change`'s integral (heading exact, position by
    Gauss-Legendre ``nodes`` / ``weights`` on [0, 1]), one piece at a time."""
    x = 0.0
    y = 0.0
    theta0 = 0.0
    for p in range(knots.shape[0] - 1):
        h = knots[p + 1] - knots[p]
        w0 = vals[p, 2]
        dw = vals[p + 1, 2] - w0
        dvx = vals[p + 1, 0] - vals[p, 0]
        dvy = vals[p + 1, 1] - vals[p, 1]
        for q in range(nodes.shape[0]):
            tau = h * nodes[q]
            th = theta0 + w0 * tau + 0.5 * (dw / h) * tau * tau
            v = vals[p, 0] + nodes[q] * dvx
            vy = vals[p, 1] + nodes[q] * dvy
            c, s = math.cos(th), math.sin(th)
            x += h * weights[q] * (v * c - vy * s)
            y += h * weights[q] * (v * s + vy * c)
        theta0 += 0.5 * (w0 + vals[p + 1, 2]) * h
    return x, y, theta0
