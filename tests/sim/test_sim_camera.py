"""Camera presets and the detection-noise model: FOV, occlusion, error growth, flips, ghosts."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from fusionmot.geometry import Box3D
from fusionmot.sim.camera import (
    CameraNoiseConfig,
    CameraNoiseModel,
    ClassNoise,
    camera_centre,
    kitti_p2_calib,
    visible_fraction,
    zed2i_calib,
)
from fusionmot.sim.world import SceneObject, World

CAR = (4.0, 1.7, 1.5)


def _car(i: int, x: float, y: float, psi: float = 0.0) -> SceneObject:
    return SceneObject(i, "car", Box3D(x, y, 0.75, *CAR, psi), moving=True, name=f"car_{i}")


def _quiet(**kw) -> CameraNoiseConfig:
    car = ClassNoise(p_detect=1.0, range_full=60.0, range_max=80.0, correlation=0.0,
                     flip_prob=0.0, **kw)
    return CameraNoiseConfig(classes={"car": car}, false_positive_rate=0.0, clutter_fp_prob=0.0,
                             clutter_fp_class="car")


def test_presets() -> None:
    k = kitti_p2_calib()
    assert (k.width, k.height) == (1242, 375)
    assert k.K[0, 0] == pytest.approx(721.5377)
    # P2 holds camera 2's 6 cm offset to the left and a 2.7 mm offset along the axis
    np.testing.assert_allclose(camera_centre(k), [0.27 - 0.00275, 0.0598, 1.6496], atol=2e-4)
    z = zed2i_calib()
    # 120 deg horizontal FOV: f = (W / 2) / tan(60 deg)
    assert z.K[0, 0] == pytest.approx(640.0 / math.tan(math.radians(60.0)))
    uv, depth = z.project(np.array([[11.0, 0.0, 1.45]]))
    np.testing.assert_allclose(uv[0], [640.0, 360.0])
    assert depth[0] == pytest.approx(10.0)


def test_field_of_view_and_behind() -> None:
    model = CameraNoiseModel(zed2i_calib(), _quiet(), rng=0)
    world = World(0.0, (_car(1, 15.0, 0.0), _car(2, -15.0, 0.0), _car(3, 5.0, 20.0)))
    dets = model.detect_world(world)
    assert len(dets) == 1  # only the car ahead; one behind, one at 76 deg off-axis
    assert dets[0].cls == "car"
    assert abs(dets[0].x - 15.0) < 1.5


def test_occluded_car_is_never_detected() -> None:
    wall = SceneObject(9, "wall", Box3D(10.0, 0.0, 1.5, 0.3, 8.0, 3.0, 0.0))
    hidden = _car(1, 20.0, 0.0)
    world = World(0.0, (wall, hidden))
    origin = camera_centre(zed2i_calib())
    assert visible_fraction(hidden, world, origin) == 0.0
    half = SceneObject(8, "wall", Box3D(10.0, 2.0, 1.5, 0.3, 4.0, 3.0, 0.0))  # covers y > 0
    vis = visible_fraction(hidden, World(0.0, (half, hidden)), origin)
    assert 0.2 < vis < 0.8
    model = CameraNoiseModel(zed2i_calib(), _quiet(), rng=0)
    assert all(not model.detect_world(world) for _ in range(20))


def test_depth_error_grows_with_range_and_lateral_is_small() -> None:
    calib = zed2i_calib()
    cx = camera_centre(calib)[0]
    stats = {}
    for r in (10.0, 40.0):
        model = CameraNoiseModel(calib, _quiet(), rng=1)
        world = World(0.0, (_car(1, cx + r, 0.0),))
        e = np.array([[d.x - (cx + r), d.y] for _ in range(600) for d in model.detect_world(world)])
        stats[r] = e.std(axis=0)
    car = _quiet().classes["car"]
    for r in (10.0, 40.0):
        sd = car.depth_std[0] + car.depth_std[1] * r
        sl = car.lateral_std[0] + car.lateral_std[1] * r
        assert stats[r][0] == pytest.approx(sd, rel=0.12)
        assert stats[r][1] == pytest.approx(sl, rel=0.12)
    assert stats[40.0][0] > 2.5 * stats[10.0][0]


def test_correlated_errors_and_determinism() -> None:
    calib = zed2i_calib()
    world = World(0.0, (_car(1, 20.0, 1.0),))
    cfg = _quiet()
    car = dataclasses.replace(cfg.classes["car"], correlation=0.9)
    cfg = dataclasses.replace(cfg, classes={"car": car})
    a = [d.x for _ in range(300) for d in CameraNoiseModel(calib, cfg, rng=3).detect_world(world)]
    m1, m2 = CameraNoiseModel(calib, cfg, rng=3), CameraNoiseModel(calib, cfg, rng=3)
    xs1 = np.array([m1.detect_world(world)[0].x for _ in range(400)])
    xs2 = np.array([m2.detect_world(world)[0].x for _ in range(400)])
    np.testing.assert_array_equal(xs1, xs2)
    e = xs1 - xs1.mean()
    lag1 = float(np.dot(e[1:], e[:-1]) / np.dot(e, e))
    assert lag1 == pytest.approx(0.9, abs=0.06)
    assert len(a) == 300


def test_heading_flips_misses_and_ghosts() -> None:
    calib = zed2i_calib()
    world = World(0.0, (_car(1, 15.0, 0.0, psi=0.3),))
    cfg = _quiet(heading_std_deg=1.0)
    flip = dataclasses.replace(cfg.classes["car"], flip_prob=0.5)
    model = CameraNoiseModel(calib, dataclasses.replace(cfg, classes={"car": flip}), rng=4)
    err = np.array([abs(math.remainder(model.detect_world(world)[0].psi - 0.3, 2 * math.pi))
                    for _ in range(400)])
    assert np.mean(err > math.pi / 2) == pytest.approx(0.5, abs=0.08)
    half = dataclasses.replace(cfg.classes["car"], p_detect=0.5)
    model = CameraNoiseModel(calib, dataclasses.replace(cfg, classes={"car": half}), rng=5)
    assert np.mean([len(model.detect_world(world)) for _ in range(400)]) == pytest.approx(
        0.5, abs=0.08
    )
    ghosts = dataclasses.replace(cfg, false_positive_rate=2.0)
    model = CameraNoiseModel(calib, ghosts, rng=6)
    counts = [len(model.detect_world(World(0.0))) for _ in range(300)]
    assert np.mean(counts) == pytest.approx(2.0, abs=0.25)


def test_bad_config_raises() -> None:
    with pytest.raises(ValueError, match="range_max"):
        ClassNoise(range_full=50.0, range_max=40.0)
    with pytest.raises(ValueError, match="correlation"):
        ClassNoise(correlation=1.0)
    with pytest.raises(ValueError, match="unknown class"):
        CameraNoiseConfig(classes={"truck": ClassNoise()})
    with pytest.raises(ValueError, match="World"):
        CameraNoiseModel(zed2i_calib()).detect(np.zeros((4, 4, 3)), zed2i_calib())
