"""Euclidean clustering against scipy, gaps between touching objects, hull and L-shape fit."""

from __future__ import annotations

import numpy as np
import pytest
from lidar_scenes import box_points
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import ConvexHull, cKDTree

from fusionmot.lidar.cluster import convex_hull, dbscan_clusters, euclidean_clusters, fit_lshape


def _reference_partition(xyz: np.ndarray, tol: float) -> np.ndarray:
    """Exact Euclidean clustering: components of the 'distance <= tol' graph (scipy)."""
    pairs = cKDTree(xyz).query_pairs(tol, output_type="ndarray")
    n = len(xyz)
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    return connected_components(graph, directed=False)[1]


def _same_partition(a: np.ndarray, b: np.ndarray) -> bool:
    """True when the labelings define the same partition (ids may differ)."""
    pairs = np.unique(np.column_stack([a, b]), axis=0)
    return len(pairs) == len(np.unique(a)) == len(np.unique(b))


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("tol", [0.3, 0.5, 0.9])
def test_matches_scipy_exact_partition(seed: int, tol: float) -> None:
    rng = np.random.default_rng(seed)
    # clumps of varying density plus uniform clutter: many near-threshold pairs
    centres = rng.uniform(-20, 20, size=(40, 3)) * [1, 1, 0.1]
    clumps = [
        c + rng.normal(0, rng.uniform(0.1, 0.6), size=(rng.integers(5, 200), 3)) for c in centres
    ]
    xyz = np.vstack(clumps + [rng.uniform(-20, 20, size=(500, 3)) * [1, 1, 0.1]])
    labels, k, cells, cell_labels = euclidean_clusters(xyz, tol)
    ref = _reference_partition(xyz, tol)
    assert k == ref.max() + 1
    assert _same_partition(labels, ref)
    assert cells.shape[1] == 3 and cell_labels.shape == (len(cells),)


def test_empty_and_single_point() -> None:
    labels, k, _, _ = euclidean_clusters(np.zeros((0, 3)), 0.5)
    assert labels.shape == (0,) and k == 0
    labels, k, _, _ = euclidean_clusters(np.array([[1.0, 2.0, 3.0]]), 0.5)
    assert k == 1 and labels.tolist() == [0]


@pytest.mark.parametrize(("gap", "expected"), [(0.3, 1), (0.45, 1), (0.55, 2), (0.8, 2)])
def test_touching_boxes_split_exactly_at_the_tolerance(gap: float, expected: int) -> None:
    """Two 1 m cubes sampled every 5 cm, facing faces ``gap`` apart; tolerance 0.5 m."""
    a = box_points(0.0, 0.0, 0.0, 1.0, 1.0, 1.0, step=0.05)
    b = box_points(1.0 + gap, 0.0, 0.0, 1.0, 1.0, 1.0, step=0.05)
    labels, k, _, _ = euclidean_clusters(np.vstack([a, b]), 0.5)
    assert k == expected
    if expected == 2:
        assert len(np.unique(labels[: len(a)])) == 1 and labels[0] != labels[-1]


def test_dbscan_with_min_points_one_is_euclidean() -> None:
    pytest.importorskip("open3d")
    rng = np.random.default_rng(3)
    xyz = rng.uniform(-5, 5, size=(800, 3)) * [1, 1, 0.2]
    labels, _, _, _ = euclidean_clusters(xyz, 0.4)
    db, _ = dbscan_clusters(xyz, 0.4, 1)
    assert _same_partition(labels, db)
    # on voxel centroids every point still gets a label
    db_vox, n = dbscan_clusters(xyz, 0.4, 1, voxel_size=0.1)
    assert db_vox.shape == (800,) and n >= 1


def test_convex_hull_matches_scipy() -> None:
    rng = np.random.default_rng(4)
    xy = rng.normal(size=(300, 2))
    hull = convex_hull(xy)
    ref = xy[ConvexHull(xy).vertices]
    assert len(hull) == len(ref)
    assert {tuple(p) for p in np.round(hull, 12)} == {tuple(p) for p in np.round(ref, 12)}
    # counter-clockwise: positive shoelace area equal to scipy's volume (= area in 2D)
    x, y = hull[:, 0], hull[:, 1]
    area = 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
    assert area == pytest.approx(ConvexHull(xy).volume)


def test_convex_hull_degenerate() -> None:
    assert convex_hull(np.array([[1.0, 1.0], [1.0, 1.0]])).shape == (1, 2)
    line = convex_hull(np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]]))
    assert {tuple(p) for p in line} == {(0.0, 0.0), (2.0, 2.0)}


@pytest.mark.parametrize("psi", [0.0, 0.4, -1.1, 1.5])
def test_lshape_recovers_visible_rectangle(psi: float) -> None:
    """Two visible sides of a 4.5 x 1.8 m car footprint (an L), with 2 cm noise."""
    rng = np.random.default_rng(5)
    length, width = 4.5, 1.8
    u = np.linspace(-length / 2, length / 2, 60)
    v = np.linspace(-width / 2, width / 2, 25)
    local = np.vstack(
        [
            np.column_stack([u, np.full_like(u, -width / 2)]),
            np.column_stack([np.full_like(v, -length / 2), v]),
        ]
    )
    local += rng.normal(0, 0.02, local.shape)
    c, s = np.cos(psi), np.sin(psi)
    xy = local @ np.array([[c, s], [-s, c]]) + [12.0, -3.0]
    cx, cy, l_fit, w_fit, psi_fit = fit_lshape(xy, step_deg=0.5)
    assert cx == pytest.approx(12.0, abs=0.1) and cy == pytest.approx(-3.0, abs=0.1)
    assert l_fit == pytest.approx(length, abs=0.1) and w_fit == pytest.approx(width, abs=0.1)
    dpsi = (psi_fit - psi + np.pi / 2) % np.pi - np.pi / 2  # rectangle heading is mod pi
    assert abs(dpsi) < np.radians(2.0)


def test_lshape_needs_points() -> None:
    with pytest.raises(ValueError, match=r"\(0, 2\)"):
        fit_lshape(np.zeros((0, 2)))


def test_far_apart_points_use_the_scipy_fallback() -> None:
    """Points kilometres apart: same exact partition, no huge grid allocation."""
    rng = np.random.default_rng(6)
    near = rng.normal(0, 0.2, size=(50, 3))
    far = rng.normal(0, 0.2, size=(50, 3)) + [5000.0, -7000.0, 0.0]
    xyz = np.vstack([near, far])
    labels, k, cells, _ = euclidean_clusters(xyz, 0.5)
    assert _same_partition(labels, _reference_partition(xyz, 0.5))
    assert len(cells) == 0  # the fallback reports no cells


def test_huge_height_span_uses_the_scipy_fallback() -> None:
    """A cloud spanning 1e17 m in z: the cells' sort key would overflow an int64."""
    rng = np.random.default_rng(7)
    xyz = np.vstack([rng.normal(0, 0.2, size=(40, 3)), [[0.0, 0.0, 1e17], [0.1, 0.0, 1e17]]])
    labels, k, cells, _ = euclidean_clusters(xyz, 0.5)
    assert _same_partition(labels, _reference_partition(xyz, 0.5))
    assert len(cells) == 0


@pytest.mark.parametrize("seed", [0, 1])
def test_dense_cells_and_exact_tolerance_pairs(seed: int) -> None:
    """Dense clumps (cells joined on their bounding boxes alone) and point pairs exactly
    ``tol`` apart (linked) or just over it (not linked), against scipy."""
    rng = np.random.default_rng(seed)
    tol = 0.5
    dense = [c + rng.uniform(-0.3, 0.3, size=(400, 3)) for c in rng.uniform(-10, 10, (6, 3))]
    # chains of points spaced exactly tol (0.5 is exact in binary) or a hair more
    base = np.array([20.0, 0.0, 0.0])
    chain_in = base + np.outer(np.arange(6), [tol, 0.0, 0.0])
    chain_out = base + [0.0, 5.0, 0.0] + np.outer(np.arange(6), [tol * (1 + 1e-12), 0.0, 0.0])
    xyz = np.vstack(dense + [chain_in, chain_out])
    labels, k, _, _ = euclidean_clusters(xyz, tol)
    ref = _reference_partition(xyz, tol)
    assert k == ref.max() + 1
    assert _same_partition(labels, ref)
    n_in = len(np.unique(labels[-12:-6]))
    n_out = len(np.unique(labels[-6:]))
    assert (n_in, n_out) == (1, 6)


def test_radix_argsort_is_a_stable_argsort() -> None:
    from fusionmot.lidar.cluster import radix_argsort

    rng = np.random.default_rng(8)
    for high in (1, 7, 2**11, 2**30, 2**62):
        keys = rng.integers(0, high, size=5000, endpoint=True).astype(np.int64)
        order, sorted_keys = radix_argsort(keys, int(keys.max()))
        np.testing.assert_array_equal(order, np.argsort(keys, kind="stable"))
        np.testing.assert_array_equal(sorted_keys, keys[order])
    order, sorted_keys = radix_argsort(np.zeros(0, np.int64), 0)
    assert order.shape == sorted_keys.shape == (0,)


@pytest.mark.parametrize(
    ("xyz", "tol", "match"),
    [
        (np.zeros((4, 2)), 0.5, r"\(M, 3\)"),
        (np.array([[0.0, 0.0, np.nan]]), 0.5, "finite"),
        (np.zeros((4, 3)), 0.0, "tolerance"),
    ],
)
def test_euclidean_bad_input(xyz: np.ndarray, tol: float, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        euclidean_clusters(xyz, tol)
