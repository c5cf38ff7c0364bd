"""The compiled filter loops against the numpy forms they replace (which are checked against
finite differences and filterpy in test_tracking_motion.py / test_tracking_ekf.py)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fusionmot.geometry import wrap_angle
from fusionmot.tracking import ekf, kernels, management
from fusionmot.tracking.classtable import ClassTable
from fusionmot.tracking.config import ClassParams, TrackerConfig
from fusionmot.tracking.management import next_status
from fusionmot.tracking.motion import predict_terms
from fusionmot.tracking.trackset import STATUSES, TrackSet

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
    compiled = (kernels.predict_ctrv, kernels.update_rows, kernels.close_cycle_rows)
    before = {f: len(f.signatures) for f in compiled}
    assert all(n > 0 for n in before.values())
    tracker = Tracker()
    for k in range(4):
        tracker.step(0.1 * k, ego=EgoMotion(v=5.0, omega=0.05),
                     lidar=[LidarMeasurement(x=10.0 + 0.3 * k, y=1.0)],
                     camera=[CameraMeasurement(x=10.2 + 0.3 * k, y=1.0, psi=0.1, cls="car")])
    assert tracker.tracks, "the scenario must exercise the update kernels"
    # camera mode (as fusionmot kitti runs it): camera-track pairs only
    tracker = Tracker(TrackerConfig(mode="camera"))
    for k in range(4):
        tracker.step(0.1 * k, ego=EgoMotion(v=5.0, omega=0.05),
                     camera=[CameraMeasurement(x=10.2 + 0.3 * k, y=1.0, psi=0.1, cls="car"),
                             CameraMeasurement(x=20.0, y=-3.0 + 0.2 * k, psi=0.0, cls="car")])
    assert len(tracker.tracks) == 2
    assert {f: len(f.signatures) for f in before} == before


@settings(max_examples=100, deadline=None)
@given(data=st.data(), mn=st.lists(st.tuples(st.integers(1, 4), st.integers(0, 3),
                                              st.integers(1, 5), st.integers(0, 6)),
                                    min_size=2, max_size=2))
def test_close_cycle_kernel_matches_the_reference_rules(data, mn):
    """close_cycle (compiled) against next_status on lists, track by track, and against the
    numpy form it replaces: fresh tracks untouched, a hit appended (confirmed tracks with a
    hit kept as they are), ages and hits counted."""
    per_class = {c: ClassParams(confirm_hits=m_c, confirm_window=m_c + x_c, delete_hits=m_e,
                                delete_window=m_e + x_e)
                 for c, (m_c, x_c, m_e, x_e) in zip(("car", "pedestrian"), mn, strict=True)}
    table = ClassTable(TrackerConfig(classes=("car", "pedestrian"), per_class=per_class))
    h = table.history_length
    n = data.draw(st.integers(1, 8))
    tracks = TrackSet.empty(h, 2)
    rows, want = [], []
    for _ in range(n):
        age = data.draw(st.integers(0, 3 * h))
        full = [True] + data.draw(st.lists(st.booleans(), min_size=age, max_size=age))
        cls = data.draw(st.integers(0, 1))
        status = data.draw(st.sampled_from([0, 1, 2]))
        hit, fresh = data.draw(st.booleans()), data.draw(st.booleans())
        hits = sum(full)
        row = np.zeros(h, dtype=bool)
        row[h - min(len(full), h):] = full[-h:]
        rows.append((cls, status, age, hits, row, hit, fresh))
        if fresh:
            want.append((status, age, hits, full[-h:]))
            continue
        kept = (full + [hit])[-h:]
        m_c, n_c, m_e, n_e = table.mn[cls]
        new = status if (hit and status == 1) else STATUSES.index(
            next_status(STATUSES[status], kept, m_c, n_c, m_e, n_e))
        want.append((new, age + 1, hits + hit, kept))
    cls, status, age, hits, history, hit, fresh = (np.array(c) for c in zip(*rows, strict=True))
    tracks = tracks.replace(ids=np.arange(n), cls=cls, status=status, age=age, hits=hits,
                            history=history, cycle_hit=hit, fresh=fresh)
    got = management.close_cycle(tracks, table)
    for j, (w_status, w_age, w_hits, w_hist) in enumerate(want):
        valid = min(w_age + 1, h)
        assert (got.status[j], got.age[j], got.hits[j]) == (w_status, w_age, w_hits)
        assert got.history[j, h - valid:].tolist() == w_hist[-valid:]
    assert not got.cycle_hit.any() and not got.fresh.any()
    ekf._COMPILED.insert(0, None)  # the numpy form
    try:
        ref = management.close_cycle(tracks, table)
    finally:
        ekf._COMPILED.pop(0)
    for name in ("status", "age", "hits", "history", "cycle_hit", "fresh"):
        np.testing.assert_array_equal(getattr(got, name), getattr(ref, name))
        assert getattr(got, name).dtype == getattr(ref, name).dtype


@pytest.mark.parametrize("first", [False, True])
def test_absorb_kernel_matches_the_numpy_form(first):
    """absorb_detections (compiled) bit for bit against the numpy form: own and other_scores
    votes below and above birth_min_score, class switches, missing dims / z / box2d on either
    side, the smoothing."""
    from fusionmot import CameraMeasurement
    from fusionmot.tracking.attributes import absorb_detections
    from fusionmot.tracking.inputs import camera_batch

    cfg = TrackerConfig(classes=("car", "pedestrian", "cyclist"))
    table = ClassTable(cfg)
    rng = np.random.default_rng(3)
    dets = []
    for w in range(7):
        cls = ("car", "pedestrian", "cyclist")[w % 3]
        other = "car" if cls == "cyclist" else "cyclist"
        others = ((other, float(rng.uniform())),) if w % 2 else ()
        dets.append(CameraMeasurement(
            x=float(rng.uniform(5, 40)), y=float(rng.uniform(-5, 5)), psi=0.1, cls=cls,
            score=float(rng.uniform(0, 1)),
            dims=None if w == 3 else tuple(rng.uniform(0.5, 4, 3)),
            z=None if w == 4 else float(rng.uniform(-1, 1)),
            box2d=None if w == 5 else (10.0, 20.0, 30.0 + w, 40.0), other_scores=others))
    cam = camera_batch(dets, table)
    n = 9
    state = dict(cls=rng.integers(0, 3, n), votes=rng.uniform(0, 2, (n, 3)),
                 dims=rng.uniform(0.5, 4, (n, 3)), height=rng.uniform(-1, 1, n),
                 score=rng.uniform(0, 1, n), box2d=rng.uniform(0, 100, (n, 4)))
    state["dims"][[1, 6]] = np.nan
    state["height"][[2, 6]] = np.nan
    state["votes"][4] = 0.0
    rows, which = np.array([0, 1, 2, 4, 6, 7, 8]), np.array([6, 0, 1, 2, 3, 4, 5])
    got = {k: v.copy() for k, v in state.items()}
    absorb_detections(rows, which, *got.values(), cam, table, 0.3, True, first)
    want = {k: v.copy() for k, v in state.items()}
    ekf._COMPILED.insert(0, None)  # the numpy form
    try:
        absorb_detections(rows, which, *want.values(), cam, table, 0.3, True, first)
    finally:
        ekf._COMPILED.pop(0)
    for k in state:
        np.testing.assert_array_equal(got[k], want[k], err_msg=k)
    assert not np.array_equal(got["votes"], state["votes"])
    assert not np.array_equal(got["cls"], state["cls"]) or first


@pytest.mark.parametrize("readonly", [False, True])
def test_mahalanobis_kernel_matches_the_numpy_distances(readonly):
    """The camera-track distances (compiled) bit for bit against mahalanobis_sq on the same
    views (a frozen track stack included), and against the explicit inverse."""
    from fusionmot.tracking.association import mahalanobis_sq

    rng = np.random.default_rng(5)
    X, P = _stack(rng, 6)
    X.flags.writeable = P.flags.writeable = not readonly
    z = rng.uniform(-40, 40, (4, 3))[:, :2]  # a strided view, as CameraBatch.pos
    B = rng.normal(size=(4, 3, 3))
    R = B @ np.swapaxes(B, 1, 2) + 0.1 * np.eye(3)
    got = kernels.mahalanobis_pairs(z, X[:, :2], P[:, :2, :2], R[:, :2, :2])
    want = mahalanobis_sq(z, X[:, :2], P[:, :2, :2], R[:, :2, :2])
    np.testing.assert_array_equal(got, want)
    nu = z[:, None, :] - X[None, :, :2]
    S = P[None, :, :2, :2] + R[:, None, :2, :2]
    direct = np.einsum("mni,mnij,mnj->mn", nu, np.linalg.inv(S), nu)
    np.testing.assert_allclose(got, direct, rtol=1e-10)


def test_pose_pieces_kernel_matches_the_numpy_integral():
    """The compiled odometry integral against its numpy form, on random sample sets (one to
    six pieces, turning and sliding): the same quadrature, so equal to round-off."""
    from fusionmot.tracking.odometry import _GL_NODES, _GL_WEIGHTS, _pose_pieces

    rng = np.random.default_rng(3)
    for _ in range(300):
        k = int(rng.integers(2, 8))
        knots = np.sort(rng.uniform(0.0, 0.3, k))
        knots[1:] = np.maximum(knots[1:], knots[:-1] + 1e-3)
        vals = np.column_stack([rng.uniform(-5, 30, k), rng.uniform(-1, 1, k),
                                rng.uniform(-1, 1, k)])
        got = kernels.pose_pieces(knots, vals, _GL_NODES, _GL_WEIGHTS)
        np.testing.assert_allclose(got, _pose_pieces(knots, vals), rtol=1e-12, atol=1e-12)
