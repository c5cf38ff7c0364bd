"""Ray-cast geometry of the simulated LiDAR against hand-computed hits."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from fusionmot.geometry import Box3D
from fusionmot.sim.lidar import LidarSensorConfig, LidarSimulator, LidarUnit, lidar_preset
from fusionmot.sim.raycast import cast_rays, intersect_ground
from fusionmot.sim.world import Ground, SceneObject, World


def _unit(**kw) -> LidarUnit:
    base = dict(
        name="test",
        mount=(0.0, 0.0, 1.0),
        azimuth_deg=(-1.0, 1.0),
        azimuth_res_deg=1.0,
        elevations_deg=(0.0,),
        min_range=0.1,
        max_range=100.0,
        range_noise=0.0,
        dropout=0.0,
        dropout_far=0.0,
    )
    base.update(kw)
    return LidarUnit(**base)


def _sim(**kw) -> LidarSimulator:
    return LidarSimulator(LidarSensorConfig(units=(_unit(**kw),), intensity_noise=0.0))


def _central_hit(sim: LidarSimulator, world: World) -> tuple[float, int]:
    t, labels, _ = sim.ranges(world)
    # azimuths -1, 0, +1 deg -> the middle beam is straight ahead
    return float(t[1]), int(labels[1])


def test_box_front_face_range() -> None:
    # box centred 10 m ahead, 2 m long: front face at x = 9, beam at the sensor height
    world = World(0.0, (SceneObject(1, "car", Box3D(10.0, 0.0, 1.0, 2.0, 2.0, 2.0, 0.0)),))
    t, lab = _central_hit(_sim(), world)
    assert t == pytest.approx(9.0, abs=1e-9)
    assert lab == 1


def test_rotated_box_corner_range() -> None:
    # 2 x 2 square turned 45 deg: its nearest corner lies sqrt(2) in front of the centre
    world = World(0.0, (SceneObject(1, "car", Box3D(10.0, 0.0, 1.0, 2.0, 2.0, 2.0, math.pi / 4)),))
    t, _ = _central_hit(_sim(), world)
    assert t == pytest.approx(10.0 - math.sqrt(2.0), abs=1e-9)


def test_cylinder_and_ellipsoid_ranges() -> None:
    pole = World(0.0, (SceneObject(1, "pole", Box3D(10.0, 0.0, 1.0, 1.0, 1.0, 4.0, 0.3)),))
    assert _central_hit(_sim(), pole)[0] == pytest.approx(9.5, abs=1e-9)
    # ellipsoid with semi-axes 1.5 (x), 1 (y), 1 (z) centred on the beam
    bush = World(0.0, (SceneObject(1, "vegetation", Box3D(10.0, 0.0, 1.0, 3.0, 2.0, 2.0, 0.0)),))
    assert _central_hit(_sim(), bush)[0] == pytest.approx(8.5, abs=1e-9)
    # the side beam at 1 deg: ray (cos a, sin a) meets the ellipse x'^2/1.5^2 + y^2 = 1
    t, _, _ = _sim().ranges(bush)
    a = math.radians(1.0)
    # (t c - 10)^2 / 2.25 + (t s)^2 = 1  ->  quadratic in t
    qa = math.cos(a) ** 2 / 2.25 + math.sin(a) ** 2
    qb, qc = -20 * math.cos(a) / 2.25, 100 / 2.25 - 1
    expect = (-qb - math.sqrt(qb * qb - 4 * qa * qc)) / (2 * qa)
    assert t[2] == pytest.approx(expect, abs=1e-9)


def test_flat_and_sloped_ground_ranges() -> None:
    el = -10.0
    sim = _sim(mount=(0.0, 0.0, 1.73), elevations_deg=(el,))
    t, lab = _central_hit(sim, World(0.0))
    assert lab == 0
    assert t == pytest.approx(1.73 / math.sin(math.radians(-el)), abs=1e-9)
    # uphill grade 0.1 from x = 0: z_ray = 1.73 - x tan(10) = 0.1 x
    grade = 0.1
    t, lab = _central_hit(sim, World(0.0, ground=Ground(breaks=(), grades=(grade,))))
    x = 1.73 / (math.tan(math.radians(-el)) + grade)
    assert t == pytest.approx(x / math.cos(math.radians(-el)), abs=1e-9)
    # grade change at x = 5: flat until 5, then 0.2 uphill
    ground = Ground(breaks=(5.0,), grades=(0.0, 0.2))
    t, _ = _central_hit(sim, World(0.0, ground=ground))
    x = (1.73 + 0.2 * 5.0) / (math.tan(math.radians(-el)) + 0.2)
    assert x > 5.0
    assert t == pytest.approx(x / math.cos(math.radians(-el)), abs=1e-9)


def test_ground_cross_slope_hit_lies_on_surface() -> None:
    ground = Ground(breaks=(-5.0, 8.0), grades=(0.05, -0.03, 0.08), cross_slope=0.02)
    rng = np.random.default_rng(3)
    d = rng.normal(size=(500, 3))
    d[:, 2] = -np.abs(d[:, 2])
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    o = np.array([0.0, 0.0, 1.8])
    t, n = intersect_ground(ground, o, d)
    ok = np.isfinite(t)
    assert ok.mean() > 0.9
    p = o + t[ok, None] * d[ok]
    np.testing.assert_allclose(p[:, 2], ground.height(p[:, 0], p[:, 1]), atol=1e-9)
    assert np.all(n[ok, 2] > 0.99)


def test_occlusion_hides_the_far_object() -> None:
    near = SceneObject(1, "car", Box3D(10.0, 0.0, 1.0, 2.0, 2.0, 2.0, 0.0))
    far = SceneObject(2, "car", Box3D(20.0, 0.0, 1.0, 2.0, 2.0, 2.0, 0.0))
    t, labels, _ = _sim().ranges(World(0.0, (far, near)))
    assert list(labels) == [1, 1, 1]
    assert t[1] == pytest.approx(9.0)


@pytest.mark.slow
def test_culled_scan_equals_brute_force() -> None:
    rng = np.random.default_rng(7)
    kinds = ["car", "pedestrian", "cyclist", "pole", "vegetation", "wall"]
    objs = []
    for i in range(30):
        x, y = rng.uniform(-30, 30, 2)
        if math.hypot(x, y) < 3:
            continue
        l, w, h = rng.uniform(0.3, 5.0), rng.uniform(0.3, 2.5), rng.uniform(0.5, 3.0)
        box = Box3D(x, y, h / 2, l, w, h, rng.uniform(-3, 3))
        objs.append(SceneObject(i + 1, kinds[i % len(kinds)], box))
    # one object right next to the sensor (exercises the no-culling path)
    objs.append(SceneObject(99, "car", Box3D(1.5, 0.0, 0.75, 4.0, 1.8, 1.5, 0.2)))
    world = World(0.0, tuple(objs), Ground(breaks=(4.0,), grades=(0.0, 0.04), cross_slope=0.01))
    fast = lidar_preset("HDL-64E-fast")
    sim = LidarSimulator(dataclasses.replace(fast, footprint_scale={"pedestrian": 1.0}))
    t, labels, _ = sim.ranges(world)
    grid = sim._grids[0]
    t_ref, lab_ref, _ = cast_rays(objs, world.ground, grid.origin, grid.dirs, max_range=120.0)
    np.testing.assert_array_equal(labels, lab_ref)
    fin = np.isfinite(t_ref)
    np.testing.assert_allclose(t[fin], t_ref[fin], atol=1e-9)
    assert set(np.unique(labels)) >= {0, 99}


def test_labelled_points_lie_on_their_object() -> None:
    box = Box3D(12.0, 3.0, 0.75, 4.5, 1.8, 1.5, 0.4)
    world = World(0.0, (SceneObject(5, "car", box),))
    cfg = lidar_preset("HDL-64E")
    unit = cfg.units[0]
    noiseless = LidarSensorConfig(
        units=(dataclasses.replace(unit, range_noise=0.0, dropout=0.0, dropout_far=0.0),)
    )
    scan = LidarSimulator(noiseless).scan(world, rng=0)
    pts = scan.object_points(5)[:, :3]
    assert len(pts) > 100
    local = (pts[:, :2] - [box.x, box.y]) @ np.array(
        [[math.cos(box.psi), -math.sin(box.psi)], [math.sin(box.psi), math.cos(box.psi)]]
    )
    assert np.all(np.abs(local[:, 0]) <= box.l / 2 + 1e-6)
    assert np.all(np.abs(local[:, 1]) <= box.w / 2 + 1e-6)
    # only the faces seen from the sensor: the centroid is biased towards the sensor
    assert np.hypot(*pts[:, :2].mean(axis=0)) < np.hypot(box.x, box.y) - 0.3
    assert scan.points.dtype == np.float32 and scan.points.shape[1] == 4
    assert np.all((scan.points[:, 3] >= 0) & (scan.points[:, 3] <= 1))


def test_scan_is_seeded_and_noisy() -> None:
    world = World(0.0, (SceneObject(1, "car", Box3D(10.0, 2.0, 0.75, 4.5, 1.8, 1.5, 0.0)),))
    sim = LidarSimulator("HDL-64E-fast")
    a, b, c = sim.scan(world, rng=1), sim.scan(world, rng=1), sim.scan(world, rng=2)
    np.testing.assert_array_equal(a.points, b.points)
    np.testing.assert_array_equal(a.labels, b.labels)
    assert a.points.shape != c.points.shape or not np.array_equal(a.points, c.points)
    # dropout: about 1 % plus the range term; close ground is nearly all kept
    kept = len(a.points) / np.isfinite(sim.ranges(world)[0]).sum()
    assert 0.9 < kept < 0.995


def test_m1_pair_covers_180_degrees() -> None:
    cfg = lidar_preset("RS-M1x2-fast")
    assert len(cfg.units) == 2
    ring = [
        SceneObject(i + 1, "wall", Box3D(20 * math.cos(a), 20 * math.sin(a), 2.0, 0.5, 4.0, 4.0, a))
        for i, a in enumerate(np.radians(np.arange(-180, 180, 10)))
    ]
    scan = LidarSimulator(cfg).scan(World(0.0, tuple(ring)), rng=0)
    obj = scan.points[scan.labels > 0]
    az = np.degrees(np.arctan2(obj[:, 1] - 0.0, obj[:, 0] - 1.0))
    assert az.max() > 80 and az.min() < -80
    assert np.all(np.abs(az) < 95)
    assert lidar_preset("HDL-64E").n_beams == 64 * 2000


def test_bad_configs_raise() -> None:
    with pytest.raises(ValueError, match="azimuth_deg"):
        LidarUnit(azimuth_deg=(10.0, -10.0))
    with pytest.raises(ValueError, match="max_range"):
        LidarUnit(min_range=5.0, max_range=2.0)
    with pytest.raises(ValueError, match="preset"):
        lidar_preset("VLP-999")
    with pytest.raises(ValueError, match="above the ground"):
        _sim(mount=(0.0, 0.0, -1.0)).ranges(World(0.0))


def test_pedestrian_body_is_narrower_than_its_box() -> None:
    box = Box3D(10.0, 0.0, 0.9, 0.8, 0.6, 1.8, 0.0)
    world = World(0.0, (SceneObject(1, "pedestrian", box),))
    # default footprint scale 0.6: the elliptic cylinder's semi-axis along x is 0.24 m
    assert _central_hit(_sim(), world)[0] == pytest.approx(10.0 - 0.24, abs=1e-9)
    full = LidarSimulator(
        LidarSensorConfig(units=(_unit(),), footprint_scale={"pedestrian": 1.0})
    )
    assert _central_hit(full, world)[0] == pytest.approx(9.6, abs=1e-9)
