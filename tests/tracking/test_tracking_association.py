"""Gated assignment and the three association stages, on hand-computed cases and properties."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from fusionmot.tracking.association import (
    gated_assignment,
    mahalanobis_sq,
    squared_euclidean,
    three_stage_association,
)

INF = np.inf


def _pairs(rows, cols):
    return sorted(zip(rows.tolist(), cols.tolist(), strict=True))


def test_hand_computed_3x3():
    # Every permutation by hand:
    cost = np.array([[1.0, 2.0, 8.0], [2.0, 9.0, 3.0], [8.0, 3.0, 9.0]])
    # permutations: (0,1,2)->1+9+9=19, (0,2,1)->1+3+3=7, (1,0,2)->2+2+9=13,
    # (1,2,0)->2+3+8=13, (2,0,1)->8+2+3=13, (2,1,0)->8+9+8=25  => optimum (0,0),(1,2),(2,1)
    assert _pairs(*gated_assignment(cost, 100.0)) == [(0, 0), (1, 2), (2, 1)]


def test_gate_changes_the_answer_and_drops_gated_pairs():
    cost = np.array([[1.0, 2.0, 8.0], [2.0, 9.0, 3.0], [8.0, 3.0, 9.0]])
    # gate 2.5: admissible (0,0),(0,1),(1,0). Max cardinality: (0,1),(1,0), cost 4
    assert _pairs(*gated_assignment(cost, 2.5)) == [(0, 1), (1, 0)]
    # gate 1.5: only (0,0)
    assert _pairs(*gated_assignment(cost, 1.5)) == [(0, 0)]


def test_per_column_gate():
    cost = np.array([[1.0, 1.0], [5.0, 5.0]])
    rows, cols = gated_assignment(cost, np.array([[6.0, 0.5]]))  # column 1 gate 0.5
    assert _pairs(rows, cols) == [(0, 0)]


def test_all_gated_and_empty_do_not_raise():
    cost = np.full((3, 4), 10.0)
    assert _pairs(*gated_assignment(cost, 1.0)) == []
    assert _pairs(*gated_assignment(np.full((2, 2), INF), 1.0)) == []
    assert _pairs(*gated_assignment(np.full((2, 2), np.nan), 1.0)) == []
    assert _pairs(*gated_assignment(np.zeros((0, 3)), 1.0)) == []
    assert _pairs(*gated_assignment(np.zeros((3, 0)), 1.0)) == []


def test_infeasible_with_inf_entries_still_solves_the_rest():
    # scipy raises "cost matrix is infeasible" for this matrix; we must not.
    cost = np.array([[INF, INF, 1.0], [INF, INF, 2.0], [3.0, INF, INF]])
    assert _pairs(*gated_assignment(cost, 10.0)) == [(0, 2), (2, 0)]


def test_more_clusters_than_tracks_one_cluster_per_track():
    # 2 tracks at x=0 and x=10; 5 clusters, three of them fragments of track 0
    tracks = np.array([[0.0, 0.0], [10.0, 0.0]])
    clusters = np.array([[0.1, 0.0], [0.4, 0.2], [-0.3, 0.1], [10.2, 0.0], [30.0, 0.0]])
    S = np.broadcast_to(np.eye(2) * 0.25, (5, 2, 2, 2))
    d = mahalanobis_sq(clusters, tracks, S)
    rows, cols = gated_assignment(d, 9.21)
    assert _pairs(rows, cols) == [(0, 0), (3, 1)]  # nearest fragment wins


def test_mahalanobis_uses_inverse_covariance():
    z = np.array([[2.0, 0.0]])
    m = np.array([[0.0, 0.0]])
    S = np.array([[[4.0, 0.0], [0.0, 1.0]]])  # std 2 along x
    assert mahalanobis_sq(z, m, S)[0, 0] == pytest.approx(1.0)  # (2/2)^2, not 2*4*2=16
    S_corr = np.array([[[2.0, 1.0], [1.0, 2.0]]])
    nu = np.array([1.0, -1.0])
    expected = nu @ np.linalg.inv(S_corr[0]) @ nu
    assert mahalanobis_sq(nu[None], m, S_corr)[0, 0] == pytest.approx(expected)


def test_squared_euclidean():
    d = squared_euclidean(np.array([[0.0, 0.0], [1.0, 1.0]]), np.array([[3.0, 4.0]]))
    np.testing.assert_allclose(d, [[25.0], [13.0]])


def test_three_stages_produce_the_four_sets():
    # tracks 0,1,2,3; lidar 0->t0, 1->t1, 2 new ; camera 0->t0, 1->t2, 2 new, 3 far alone
    d_lt = np.array(
        [
            [0.5, 50, 50, 50],
            [50, 0.3, 50, 50],
            [50, 50, 50, 50],
        ]
    )
    d_ct = np.array(
        [
            [0.2, 50, 50, 50],
            [50, 50, 1.0, 50],
            [50, 50, 50, 50],
            [50, 50, 50, 50],
        ]
    )
    d_lc = np.array(
        [
            [0.0, 9, 9, 99],
            [9, 9, 9, 99],
            [9, 9, 0.4, 99],
        ]
    )
    res = three_stage_association(d_lt, 9.0, d_ct, 9.0, d_lc, np.array([[1.0, 1.0, 1.0, 1.0]]))
    assert res.groups == [(0, 0, 0)]
    assert res.lidar_track == [(1, 1)]
    assert res.camera_track == [(1, 2)]
    assert res.unmatched_tracks == [3]
    assert res.lidar_camera == [(2, 2)]
    assert res.unmatched_lidar == []
    assert res.unmatched_camera == [3]


def test_stage_three_uses_only_leftovers():
    # lidar 0 is taken by the track; camera 0 must not pair with it in stage 3
    d_lt = np.array([[0.1]])
    d_ct = np.array([[99.0]])
    d_lc = np.array([[0.0]])
    res = three_stage_association(d_lt, 9.0, d_ct, 9.0, d_lc, 1.0)
    assert res.lidar_track == [(0, 0)] and res.lidar_camera == []
    assert res.unmatched_camera == [0]


def test_extra_lidar_marks_overclustering_fragments():
    d_lt = np.array([[0.1], [2.0], [80.0]])
    res = three_stage_association(d_lt, 9.0, np.zeros((0, 1)), 9.0, np.zeros((3, 0)), 1.0)
    assert res.lidar_track == [(0, 0)]
    assert res.unmatched_lidar == [1, 2]
    assert res.extra_lidar == [1]


def test_three_stage_no_tracks_no_measurements():
    res = three_stage_association(np.zeros((0, 0)), 9, np.zeros((0, 0)), 9, np.zeros((0, 0)), 1)
    assert res.groups == res.lidar_camera == res.unmatched_tracks == []


def test_inconsistent_shapes_raise():
    with pytest.raises(ValueError, match="inconsistent"):
        three_stage_association(np.zeros((2, 3)), 9, np.zeros((1, 2)), 9, np.zeros((2, 1)), 1)


_costs = st.integers(0, 7).flatmap(
    lambda n: st.integers(0, 7).flatmap(
        lambda m: arrays(
            np.float64,
            (n, m),
            elements=st.one_of(
                st.floats(0, 20, allow_nan=False), st.just(np.inf), st.just(np.nan)
            ),
        )
    )
)


@settings(max_examples=300, deadline=None)
@given(cost=_costs, gate=st.floats(0.0, 25.0))
def test_property_gated_never_matched_and_no_reuse(cost, gate):
    rows, cols = gated_assignment(cost, gate)
    assert len(set(rows.tolist())) == len(rows)
    assert len(set(cols.tolist())) == len(cols)
    for r, c in zip(rows, cols, strict=True):
        assert np.isfinite(cost[r, c]) and cost[r, c] <= gate
    # maximal: no admissible pair with both ends free is left over
    free_r = set(range(cost.shape[0])) - set(rows.tolist())
    free_c = set(range(cost.shape[1])) - set(cols.tolist())
    for r in free_r:
        for c in free_c:
            assert not (np.isfinite(cost[r, c]) and cost[r, c] <= gate)


@settings(max_examples=200, deadline=None)
@given(cost=_costs, gate=st.floats(0.5, 25.0))
def test_property_optimal_among_max_cardinality(cost, gate):
    """Brute force on small matrices: same number of pairs, and no cheaper set of that size."""
    from itertools import permutations

    n, m = cost.shape
    if n == 0 or m == 0 or max(n, m) > 5:
        return
    ok = np.isfinite(cost) & (cost <= gate)
    best = (0, 0.0)
    small, large = (n, m) if n <= m else (m, n)
    for perm in permutations(range(large), small):
        pairs = [(i, p) if n <= m else (p, i) for i, p in enumerate(perm)]
        sel = [(r, c) for r, c in pairs if ok[r, c]]
        cand = (len(sel), -sum(cost[r, c] for r, c in sel))
        best = max(best, cand)
    rows, cols = gated_assignment(cost, gate)
    assert len(rows) == best[0]
    assert cost[rows, cols].sum() == pytest.approx(-best[1], abs=1e-9)


@settings(max_examples=200, deadline=None)
@given(
    n_l=st.integers(0, 6),
    n_c=st.integers(0, 6),
    n_t=st.integers(0, 6),
    seed=st.integers(0, 2**31 - 1),
)
def test_property_three_stage_partitions(n_l, n_c, n_t, seed):
    rng = np.random.default_rng(seed)
    d_lt = rng.uniform(0, 20, (n_l, n_t))
    d_ct = rng.uniform(0, 20, (n_c, n_t))
    d_lc = rng.uniform(0, 4, (n_l, n_c))
    g_ct = rng.uniform(0, 15, (n_c, 1))
    g_lc = rng.uniform(0, 2, (1, n_c))
    res = three_stage_association(d_lt, 9.21, d_ct, g_ct, d_lc, g_lc)
    lidar_used = [i for i, _ in res.lidar_track] + [i for i, _, _ in res.groups]
    lidar_used += [i for i, _ in res.lidar_camera] + res.unmatched_lidar
    cam_used = [w for w, _ in res.camera_track] + [w for _, w, _ in res.groups]
    cam_used += [w for _, w in res.lidar_camera] + res.unmatched_camera
    tracks = [j for _, j in res.lidar_track] + [j for _, j in res.camera_track]
    tracks += [j for _, _, j in res.groups] + res.unmatched_tracks
    assert sorted(lidar_used) == list(range(n_l))  # each measurement in exactly one set
    assert sorted(cam_used) == list(range(n_c))
    assert sorted(tracks) == list(range(n_t))  # each track at most one lidar, one camera
    for i, j in res.lidar_track:
        assert d_lt[i, j] <= 9.21
    for w, j in res.camera_track:
        assert d_ct[w, j] <= g_ct[w, 0]
    for i, w, j in res.groups:
        assert d_lt[i, j] <= 9.21 and d_ct[w, j] <= g_ct[w, 0]
    for i, w in res.lidar_camera:
        assert d_lc[i, w] <= g_lc[0, w]


def test_lidar_camera_distances_may_be_computed_lazily():
    rng = np.random.default_rng(4)
    d_lt, d_ct = rng.uniform(0, 20, (5, 3)), rng.uniform(0, 20, (4, 3))
    d_lc = rng.uniform(0, 3, (5, 4))
    asked = []

    def lazy(rows, cols):
        asked.append((rows.tolist(), cols.tolist()))
        return d_lc[np.ix_(rows, cols)]

    eager = three_stage_association(d_lt, 9.21, d_ct, 9.21, d_lc, 1.5)
    lazy_res = three_stage_association(d_lt, 9.21, d_ct, 9.21, lazy, 1.5)
    assert eager == lazy_res
    assert len(asked) == 1  # once, for the leftovers only
    used_l = {i for i, _ in eager.lidar_track} | {i for i, _, _ in eager.groups}
    assert not set(asked[0][0]) & used_l
