"""The ground surface from LiDAR ground points (:mod:`fusionmot.lidar.surface`)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fusionmot.lidar.surface import GroundSurface, _near_obstacles
from fusionmot.sim.world import Ground

HILL = Ground(breaks=(12.0, 30.0), grades=(0.0, 0.04, -0.02))


def _rings(ground: Ground, ranges: np.ndarray, n_az: int = 720) -> np.ndarray:
    """Points of a ring scanner on ``ground``: one ring per range, over 360 deg."""
    az = np.linspace(-math.pi, math.pi, n_az, endpoint=False)
    r, a = np.meshgrid(ranges, az)
    x, y = r * np.cos(a), r * np.sin(a)
    return np.column_stack([x.ravel(), y.ravel(), ground.height(x, y).ravel()])


def test_the_surface_bridges_the_gaps_between_sparse_rings() -> None:
    """Rings 5 m apart beyond 20 m (an HDL-64E's at range): between rings the surface is the
    triangulated ground, within the chord error of a grade change (< 0.1 m here)."""
    ranges = np.concatenate([np.arange(3.0, 20.0, 1.0), np.arange(20.0, 61.0, 5.0)])
    surface = GroundSurface.from_points(_rings(HILL, ranges))
    x = np.linspace(4.0, 55.0, 200)
    y = np.linspace(-8.0, 8.0, 200)
    err = np.abs(surface(x, y) - HILL.height(x, y))
    assert err.max() < 0.1, err.max()
    assert np.median(err) < 0.02


def test_a_cell_s_median_ignores_a_few_stray_points() -> None:
    """Nine ground points and two of a car's body in one cell: the node is on the ground."""
    rng = np.random.default_rng(0)
    ground = rng.uniform(0.0, 2.0, (9, 2))
    pts = np.column_stack([ground, np.full(9, 0.3)])
    stray = np.array([[0.5, 0.5, 1.2], [1.5, 1.5, 1.4]])
    s = GroundSurface.from_points(np.vstack([pts, stray]), cell=2.0)
    assert len(s) == 1
    np.testing.assert_allclose(s.nodes[0, 2], 0.3)
    np.testing.assert_allclose(s(np.array([[-30.0, 40.0]]), np.array([[0.0, 5.0]])), 0.3)


def test_cells_that_only_see_a_car_s_sills_are_dropped() -> None:
    """A car's low body points (0.15-0.35 m up) that ground removal kept, over a 4 x 2 m
    footprint on a 3 % grade: their cells' nodes stand above the plane of the road around
    them and are dropped, so the surface under the car is the road's (it is not with the
    test switched off)."""
    ground = Ground(breaks=(5.0,), grades=(0.0, 0.03))
    road = _rings(ground, np.arange(3.0, 40.0, 0.5), n_az=1440)
    road = road[np.abs(road[:, 1]) < 12.0]
    rng = np.random.default_rng(1)
    xy = rng.uniform([24.0, 0.0], [28.0, 2.0], (400, 2))  # four 2 m cells, only sills
    sills = np.column_stack([xy, ground.height(xy[:, 0], xy[:, 1]) + rng.uniform(0.15, 0.35, 400)])
    under = (road[:, 0] >= 24.0) & (road[:, 0] < 28.0) & (road[:, 1] >= 0.0) & (road[:, 1] < 2.0)
    points = np.vstack([road[~under], sills])  # the car hides the road under it
    x, y = np.array([25.0, 26.0, 27.0]), np.array([0.5, 1.0, 1.5])
    truth = ground.height(x, y)
    filtered = GroundSurface.from_points(points)
    # the 20th percentile of a cell on a 3 % grade lies ~2 cm below its mean point's height
    np.testing.assert_allclose(filtered(x, y), truth, atol=0.03)
    raw = GroundSurface.from_points(points, max_rise=10.0)
    assert np.all(raw(x, y) - truth > 0.1)
    # the car's body (non-ground points) stands over its sills: with it as obstacles the
    # sills go before any node is made, and the raised-node test is not needed
    body = np.column_stack([xy + rng.normal(0.0, 0.05, xy.shape), sills[:, 2] + 0.6])
    cleared = GroundSurface.from_points(points, max_rise=10.0, obstacles=body)
    np.testing.assert_allclose(cleared(x, y), truth, atol=0.03)


@pytest.mark.parametrize("max_cells", [1 << 22, 50])
def test_the_obstacle_clearance_matches_a_brute_force_distance_check(max_cells: int) -> None:
    # clustered obstacles (cars) among spread ground points, some far outside the ground's
    # extent; max_cells=50 forces raster cells much larger than the clearance
    rng = np.random.default_rng(3)
    ground = rng.uniform([-40.0, -30.0], [60.0, 30.0], size=(4000, 2))
    centres = rng.uniform([-40.0, -30.0], [60.0, 30.0], size=(25, 2))
    obstacles = np.vstack([
        (centres[:, None, :] + rng.normal(0.0, 1.0, (25, 40, 2))).reshape(-1, 2),
        [[500.0, 0.0], [-500.0, -500.0]],
    ])
    clearance = 0.8
    dist = np.sqrt(((ground[:, None, :] - obstacles[None, :, :]) ** 2).sum(-1)).min(axis=1)
    want = dist < clearance
    assert 0.02 < want.mean() < 0.5  # both answers occur
    got = _near_obstacles(ground, obstacles, clearance, max_cells=max_cells)
    np.testing.assert_array_equal(got, want)
    assert not _near_obstacles(ground, obstacles[-2:], clearance).any()
    # no ground points at all, obstacles or not: the error says so (not numpy's)
    for obs in (None, obstacles):
        with pytest.raises(ValueError, match="of the 0 ground points: cannot model the ground"):
            GroundSurface.from_points(np.zeros((0, 3)), obstacles=obs)


def test_from_scan_splits_a_scan_by_its_mask_and_skips_bad_rows() -> None:
    road = _rings(Ground(), np.arange(3.0, 20.0, 0.5), n_az=720)
    sills = np.array([[10.0, 0.0, 0.2], [10.1, 0.1, 0.25], [10.2, 0.0, 0.22]])
    body = sills + [0.0, 0.0, 0.8]
    bad = np.array([[np.nan, 0.0, 0.0], [5.0, np.inf, 0.0]])
    scan = np.vstack([road, sills, body, bad])
    mask = np.concatenate([np.ones(len(road) + 3, bool), np.zeros(3, bool), [True, False]])
    got = GroundSurface.from_scan(scan, mask)
    want = GroundSurface.from_points(np.vstack([road, sills]), obstacles=body)
    np.testing.assert_array_equal(got.nodes, want.nodes)
    with pytest.raises(ValueError, match=r"ground_mask must be a bool array of shape"):
        GroundSurface.from_scan(scan, mask[:-1])
    with pytest.raises(ValueError, match=r"ground_mask must be a bool array of shape"):
        GroundSurface.from_scan(scan, mask.astype(int))
    with pytest.raises(ValueError, match=r"scan points must have shape"):
        GroundSurface.from_scan(scan[:, :2], mask)


def test_outside_the_nodes_the_nearest_node_holds() -> None:
    pts = np.array([[x, y, z] for x, y, z in
                    [(1, 1, 0.0), (1, 9, 0.0), (9, 1, 1.0), (9, 9, 1.0)]
                    for _ in range(2)], dtype=float)  # fmt: skip
    s = GroundSurface.from_points(pts, cell=2.0)
    np.testing.assert_allclose(s(np.array([5.0, 100.0, -50.0]), np.array([5.0, 1.0, 9.0])),
                               [0.5, 1.0, 0.0])  # fmt: skip
    # nodes on one line give no triangle: nearest only, no error
    line = GroundSurface(np.array([[0.0, 0.0, 0.0], [5.0, 0.0, 0.5], [10.0, 0.0, 1.0]]))
    np.testing.assert_allclose(line(np.array([4.0, 9.0]), np.array([3.0, -1.0])), [0.5, 1.0])


def test_bad_ground_points_and_queries_are_refused_by_name() -> None:
    good = _rings(Ground(), np.arange(3.0, 10.0))
    with pytest.raises(ValueError, match=r"shape \(N, 3\) or \(N, 4\)"):
        GroundSurface.from_points(good[:, :2])
    bad = good.copy()
    bad[5, 2] = np.nan
    with pytest.raises(ValueError, match="ground points must be finite"):
        GroundSurface.from_points(bad)
    with pytest.raises(ValueError, match="no ground cell"):
        GroundSurface.from_points(np.zeros((0, 3)))
    with pytest.raises(ValueError, match="no ground cell"):
        GroundSurface.from_points(np.array([[0.0, 0.0, 0.0], [50.0, 0.0, 0.0]]))
    with pytest.raises(ValueError, match="cell must be > 0"):
        GroundSurface.from_points(good, cell=0.0)
    with pytest.raises(ValueError, match="min_points"):
        GroundSurface.from_points(good, min_points=0)
    with pytest.raises(ValueError, match="quantile"):
        GroundSurface.from_points(good, quantile=1.5)
    with pytest.raises(ValueError, match="max_rise must be finite"):
        GroundSurface.from_points(good, max_rise=math.nan)
    with pytest.raises(ValueError, match=r"obstacles must have shape \(M, 2\+\)"):
        GroundSurface.from_points(good, obstacles=np.zeros(3))
    with pytest.raises(ValueError, match="obstacles must be finite"):
        GroundSurface.from_points(good, obstacles=np.array([[np.inf, 0.0]]))
    with pytest.raises(ValueError, match="no ground cell"):  # every ground point cleared
        GroundSurface.from_points(good, obstacles=good, clearance=5.0)
    with pytest.raises(ValueError, match="GroundSurface.nodes is empty"):
        GroundSurface(np.zeros((0, 3)))
    s = GroundSurface.from_points(good)
    with pytest.raises(ValueError, match="one shape"):
        s(np.zeros(3), np.zeros(2))
    with pytest.raises(ValueError, match="must be finite"):
        s(np.array([np.nan]), np.array([0.0]))


def test_a_simulated_scan_gives_the_scene_s_ground_on_a_hill() -> None:
    """HDL-64E scan of a hilly world, the processor's ground removal, then the surface: the
    true ground within 5 cm at 10-40 m ahead."""
    from fusionmot.lidar import LidarProcessor
    from fusionmot.sim.lidar import LidarSimulator
    from fusionmot.sim.world import Box3D, SceneObject, World

    box = Box3D(25.0, 1.5, float(HILL.height(25.0, 1.5)) + 0.8, 4.2, 1.8, 1.6, 0.2)
    car = SceneObject(1, "car", box, (0.6, 0.1, 0.1), True, "car")
    world = World(0.0, (car,), HILL)
    points = LidarSimulator("HDL-64E-fast").scan(world, rng=1).points
    mask = LidarProcessor().ground_mask(points)
    surface = GroundSurface.from_points(points[mask], obstacles=points[~mask])
    x = np.array([10.0, 20.0, 25.0, 30.0, 40.0])
    y = np.array([0.0, -3.0, 1.5, 2.0, 0.0])
    np.testing.assert_allclose(surface(x, y), HILL.height(x, y), atol=0.05)
