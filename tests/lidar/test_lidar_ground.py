"""Ground removal on synthetic labelled scenes: flat, offset, sloped, kerb, 180-degree FOV."""

from __future__ import annotations

import numpy as np
import pytest
from lidar_scenes import OBJECTS, scene

from fusionmot.lidar import LidarConfig, LidarProcessor


def _scores(mask: np.ndarray, labels: np.ndarray, points: np.ndarray, base: np.ndarray):
    """Ground recall, and the fraction of object points > 0.4 m above their base wrongly
    called ground (an object's lowest ~0.3 m is within the 0.2 m threshold of a local plane
    that its own bottom rows may lift by a few cm)."""
    ground = labels == 0
    recall = mask[ground].mean()
    high = (~ground) & (points[:, 2] - base > 0.4)
    false_ground = mask[high].mean()
    return recall, false_ground


def _base(points: np.ndarray, height) -> np.ndarray:
    return np.zeros(len(points)) if height is None else height(points[:, 0], points[:, 1])


@pytest.mark.parametrize("z_offset", [-1.73, -0.93, 0.0, 2.0])
def test_flat_ground_at_any_height(z_offset: float) -> None:
    points, labels = scene(OBJECTS, z_offset=z_offset)
    mask = LidarProcessor().ground_mask(points)
    recall, false_ground = _scores(mask, labels, points, _base(points, None) + z_offset)
    assert recall > 0.99
    assert false_ground == 0.0


def _slope(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    # 8 % grade along x that steepens to 14 % beyond 15 m, plus a 3 % cross slope
    return 0.08 * x + 0.06 * np.clip(x - 15.0, 0.0, None) + 0.03 * y


def test_slope_grid_follows_ransac_fails() -> None:
    points, labels = scene(OBJECTS, height=_slope)
    base = _base(points, _slope)
    recall, false_ground = _scores(LidarProcessor().ground_mask(points), labels, points, base)
    assert recall > 0.97
    assert false_ground < 0.01
    # A single global plane cannot follow the change of grade: lots of ground is missed.
    pytest.importorskip("open3d")
    ransac = LidarProcessor(LidarConfig(ground_method="ransac")).ground_mask(points)
    r_recall, r_false = _scores(ransac, labels, points, base)
    assert r_recall < 0.85 or r_false > 0.05


def _kerb(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    return np.where(np.abs(y) > 6.0, 0.15, 0.0)  # 15 cm pavements either side of the road


def test_kerb_is_ground() -> None:
    points, labels = scene(OBJECTS, height=_kerb)
    recall, false_ground = _scores(
        LidarProcessor().ground_mask(points), labels, points, _base(points, _kerb)
    )
    assert recall > 0.99
    assert false_ground == 0.0


def test_half_field_of_view_solid_state() -> None:
    """Only x > 0 (a 180-degree pair of solid-state units): rear sectors are simply empty."""
    front = [o for o in OBJECTS if o[0] > 2]
    points, labels = scene(front, height=_slope, x_min=0.5)
    recall, false_ground = _scores(
        LidarProcessor().ground_mask(points), labels, points, _base(points, _slope)
    )
    assert recall > 0.97
    assert false_ground < 0.01


def test_object_covering_a_whole_bin_is_not_ground() -> None:
    """A large truck hides the ground of its bins: their lowest points are the truck.

    Bins holding only truck points whose bottom is within ``max_step`` of the neighbours'
    ground keep a plane on the truck's bottom rows, so up to bottom + threshold (0.05 + 0.3
    here) may be ground; nothing higher is, because the consistency walk rejects planes
    that jump more than ``max_step`` above the inner neighbour.
    """
    truck = [(14.0, 0.0, 10.0, 3.0, 3.0, 0.0)]
    points, labels = scene(truck)
    # remove the ground under and behind the truck (occluded), as a real sensor would see it
    occluded = (
        (labels == 0)
        & (points[:, 0] > 8.5)
        & (points[:, 0] < 25)
        & (np.abs(points[:, 1]) < 2.0 * points[:, 0] / 9.0)
    )
    points, labels = points[~occluded], labels[~occluded]
    mask = LidarProcessor().ground_mask(points)
    truck = labels == 1
    assert not mask[truck & (points[:, 2] > 0.6)].any()
    assert mask[truck & (points[:, 2] > 0.4)].mean() < 0.05


def test_patchwork_backend_on_flat_scene() -> None:
    pytest.importorskip("pypatchworkpp")
    points, labels = scene(OBJECTS, z_offset=-1.73)
    mask = LidarProcessor(LidarConfig(ground_method="patchworkpp")).ground_mask(points)
    recall, false_ground = _scores(mask, labels, points, np.full(len(points), -1.73))
    assert recall > 0.9
    assert false_ground < 0.05


def test_ground_mask_nan_rows_are_false_and_counted() -> None:
    points, _ = scene(OBJECTS)
    points[[0, 5, 7], 1] = np.nan
    points[9, 2] = np.inf
    proc = LidarProcessor()
    mask = proc.ground_mask(points)
    assert mask.shape == (len(points),)
    assert not mask[[0, 5, 7, 9]].any()
    assert proc.last_stats["n_nonfinite"] == 4
    assert mask.sum() > 0.9 * len(points) * 0.9


def test_multipath_points_below_the_road_are_ignored() -> None:
    """A few stray returns 0.6 m below the road under a cyclist (seen on KITTI 0000/0) must
    not pull the local plane down (then the road around would stand 0.6 m 'above ground')."""
    cyclist = [(7.0, -2.0, 1.8, 0.6, 1.7, 0.0)]
    points, labels = scene(cyclist, z_offset=-0.93)
    rng = np.random.default_rng(1)
    mirror = np.column_stack(
        [rng.uniform(6.4, 7.6, 20), rng.uniform(-2.2, -1.8, 20), np.full(20, -1.53)]
    )
    points = np.vstack([points, mirror])
    labels = np.concatenate([labels, np.full(20, -1)])
    mask = LidarProcessor().ground_mask(points)
    assert mask[labels == 0].mean() > 0.99
    assert not mask[(labels == 1) & (points[:, 2] > -0.93 + 0.4)].any()


def test_simulated_sloped_road() -> None:
    """The simulator's sloped scenario (6 % then 10 % grade, 2 % camber), ray-cast HDL-64E."""
    sim_lidar = pytest.importorskip("fusionmot.sim.lidar")
    scenario = pytest.importorskip("fusionmot.sim.scenario")
    scen = scenario.Scenario.load("slope", seed=0)
    sim = sim_lidar.LidarSimulator("HDL-64E-fast")
    for k in (0, len(scen) - 1):
        scan = sim.scan(scen.frame(k).world, rng=k)
        mask = LidarProcessor().ground_mask(scan.points)
        truth = scan.labels == 0
        precision = (mask & truth).sum() / mask.sum()
        recall = (mask & truth).sum() / truth.sum()
        assert precision > 0.95 and recall > 0.97, (k, precision, recall)


def test_car_beside_sensor_with_no_ground_in_view() -> None:
    """A roof-mounted front sensor (180 deg) sees no ground closer than 7 m; a parked car
    beside it fills the nearest bins with car points only, and only its upper body (hood,
    roof, upper sides above 0.7 m) is in view. The consensus reference plane must come from
    the road further out, so the car is not taken for ground (with a reference from the
    nearest bins only, ``reference_radius=5.5``, it would be)."""
    car = [(4.0, -2.8, 3.9, 1.6, 1.6, 0.0)]
    points, labels = scene(car, x_min=0.5)
    r = np.hypot(points[:, 0], points[:, 1])
    keep = ((labels != 0) & (points[:, 2] > 0.7)) | ((labels == 0) & (r > 7.0))
    points, labels = points[keep], labels[keep]
    mask = LidarProcessor().ground_mask(points)
    assert mask[labels == 0].mean() > 0.99
    assert not mask[labels == 1].any()
    near_only = LidarProcessor(LidarConfig(reference_radius=5.5)).ground_mask(points)
    assert near_only[labels == 1].mean() > 0.05  # the failure the consensus plane prevents


def test_ransac_without_a_ground_plane_finds_no_ground_and_no_nan() -> None:
    """open3d returns the plane (0, 0, 0, 0) for identical points, which gave NaN heights; a
    wall is steeper than max_tilt_deg and is not ground either."""
    pytest.importorskip("open3d")
    from fusionmot.lidar.ground import RansacGround

    ground = RansacGround(LidarConfig(ground_method="ransac"))
    same = ground(np.full((50, 3), [10.0, 2.0, -1.7]))
    assert not same.mask.any() and not np.isnan(same.height).any()
    rng = np.random.default_rng(0)
    wall = np.column_stack([np.full(400, 8.0), rng.uniform(-5, 5, 400), rng.uniform(-1.7, 2, 400)])
    res = ground(wall)
    assert not res.mask.any() and not np.isnan(res.height).any()
    flat = np.column_stack([rng.uniform(3, 30, 400), rng.uniform(-5, 5, 400), np.full(400, -1.7)])
    res = ground(np.vstack([flat, wall]))  # the road is found; the wall is not ground
    assert res.mask[:400].all() and not res.mask[400:][wall[:, 2] > -1.4].any()
    np.testing.assert_allclose(res.height[:400], 0.0, atol=0.05)  # RANSAC: 3 sampled points


# The polar-grid binning of main d2ab29e, kept as the reference for the rewritten one (the
# ground planes, and so the ground mask, depend on every point's bin).
def _reference_bins():
    import math

    import numba as nb

    @nb.njit(fastmath=True, inline="always")
    def fast_atan2(y, x):
        ax = abs(x)
        ay = abs(y)
        mx = max(ax, ay)
        if mx == 0.0:
            return 0.0
        t = min(ax, ay) / mx
        t2 = t * t
        r = t * (
            0.9998660 + t2 * (-0.3302995 + t2 * (0.1801410 + t2 * (-0.0851330 + t2 * 0.0208351)))
        )
        if ay > ax:
            r = 0.5 * math.pi - r
        if x < 0.0:
            r = math.pi - r
        if y < 0.0:
            r = -r
        return r

    @nb.njit(fastmath=True)
    def bin_index(x, y, zone_radii, zone_ring_start, zone_ring_width, ring_nsec, ring_offset):
        n = x.shape[0]
        n_zones = zone_radii.shape[0] - 1
        out = np.empty(n, dtype=np.int64)
        r_min = zone_radii[0]
        r_max = zone_radii[n_zones]
        for i in range(n):
            r = math.sqrt(x[i] * x[i] + y[i] * y[i])
            if r < r_min:
                r = r_min
            elif r >= r_max:
                r = r_max - 1e-9
            z = 0
            while z < n_zones - 1 and r >= zone_radii[z + 1]:
                z += 1
            ring = int((r - zone_radii[z]) / zone_ring_width[z])
            g = zone_ring_start[z] + ring
            if z < n_zones - 1 and g >= zone_ring_start[z + 1]:
                g = zone_ring_start[z + 1] - 1
            elif g >= ring_nsec.shape[0]:
                g = ring_nsec.shape[0] - 1
            ns = ring_nsec[g]
            a = fast_atan2(y[i], x[i]) + math.pi
            s = int(a * ns / (2.0 * math.pi))
            if s >= ns:
                s = ns - 1
            out[i] = ring_offset[g] + s
        return out

    return bin_index


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize(
    "cfg",
    [
        LidarConfig(),
        LidarConfig(
            zone_radii=(1.5, 10.0, 33.3, 90.0), zone_rings=(3, 7, 5), zone_sectors=(9, 40, 61)
        ),
    ],
)
def test_binning_matches_the_original(dtype: type, cfg: LidarConfig) -> None:
    """Random points, points on ring and zone edges and sector boundaries, the origin, points
    beyond the grid: the same bin as the original implementation."""
    from fusionmot.lidar.ground import PolarGrid, _bin_points

    g = PolarGrid.from_config(cfg)
    rng = np.random.default_rng(11)
    r = np.concatenate(
        [
            rng.uniform(0.0, 100.0, 20000),
            np.repeat(np.concatenate([g.ring_r0, g.ring_r1]), 8),  # ring and zone edges
            [0.0, 0.0, 1e-30, 79.999999, 80.0, 80.000001, 500.0],
        ]
    )
    a = rng.uniform(-np.pi, np.pi, r.size)
    a[: g.ring_nsec.size * 8] = np.repeat(np.linspace(-np.pi, np.pi, 8), g.ring_nsec.size)
    x = (r * np.cos(a)).astype(dtype)
    y = (r * np.sin(a)).astype(dtype)
    x[-7:-5] = [0.0, -0.0]
    y[-7:-5] = [-0.0, 0.0]
    n = x.size
    bins = np.empty(n, np.int32)
    start = _bin_points(
        x,
        y,
        g.zone_radii,
        g.zone_ring_start,
        g.zone_ring_width,
        g.ring_nsec,
        g.ring_offset,
        g.n_bins,
        np.empty(n),
        np.empty(n),
        np.empty(n, np.int32),
        bins,
    )
    ref = _reference_bins()(
        x, y, g.zone_radii, g.zone_ring_start, g.zone_ring_width, g.ring_nsec, g.ring_offset
    )
    np.testing.assert_array_equal(bins, ref)
    np.testing.assert_array_equal(np.diff(start), np.bincount(ref, minlength=g.n_bins))
