"""Tests of the pinhole renderer (fusionmot.sim.render)."""

from __future__ import annotations

import numpy as np
import pytest

from fusionmot.geometry import Box3D, CameraCalib
from fusionmot.sim.render import RenderConfig, render, render_image
from fusionmot.sim.world import Ground, SceneObject, World

F, CX, CY = 500.0, 320.0, 120.0
H_CAM = 1.65


@pytest.fixture()
def calib() -> CameraCalib:
    P = np.array([[F, 0, CX, 0], [0, F, CY, 0], [0, 0, 1, 0]])
    return CameraCalib(P=P, T_cam_ego=CameraCalib.level_extrinsics(H_CAM), width=640, height=240)


def _car(oid: int, x: float, y: float, psi: float = 0.0) -> SceneObject:
    return SceneObject(oid, "car", Box3D(x, y, 0.75, 4.0, 1.8, 1.5, psi), (0.8, 0.1, 0.1), True)


def test_render_shape_dtype_and_seeded_noise(calib: CameraCalib) -> None:
    world = World(0.0, (_car(1, 15.0, 0.0),))
    a = render_image(world, calib, rng=3)
    b = render_image(world, calib, rng=3)
    c = render_image(world, calib, rng=4)
    assert a.shape == (240, 640, 3) and a.dtype == np.uint8
    np.testing.assert_array_equal(a, b)
    assert np.any(a != c)


def test_flat_ground_depth_matches_pinhole_formula(calib: CameraCalib) -> None:
    # level camera at height h over flat ground: depth of pixel row v is f h / (v - cy)
    r = render(World(0.0, ()), calib, rng=0, config=RenderConfig(noise_sigma=0.0))
    for v in (130, 160, 239):
        expected = F * H_CAM / (v + 0.5 - CY)
        np.testing.assert_allclose(r.depth[v, 100], expected, rtol=1e-5)
        assert r.object_ids[v, 100] == 0
    assert np.isinf(r.depth[50, 100]) and r.object_ids[50, 100] == -1


def test_object_at_its_projection_with_correct_depth(calib: CameraCalib) -> None:
    car = _car(7, 20.0, 0.0)
    r = render(World(0.0, (car,)), calib, rng=0)
    uv, depth = calib.project(np.array([[20.0, 0.0, 0.75]]))
    u, v = np.round(uv[0] - 0.5).astype(int)
    assert r.object_ids[v, u] == 7
    # the centre ray passes over the body (top 0.78 m) and hits the cabin's rear face, set back
    # 0.32 l from the centre: depth 20 - 0.32 * 4 = 18.72 m
    np.testing.assert_allclose(r.depth[v, u], 18.72, atol=0.01)
    # projected box and rendered silhouette agree to a pixel or two
    x1, y1, x2, y2 = calib.box_to_image(car.box)
    rows, cols = np.nonzero(r.object_ids == 7)
    assert abs(cols.min() - x1) <= 2 and abs(cols.max() - x2) <= 2
    assert abs(rows.max() - y2) <= 2


def test_near_object_occludes_far_one(calib: CameraCalib) -> None:
    near, far = _car(1, 10.0, 0.0), _car(2, 25.0, 0.0)
    r = render(World(0.0, (far, near)), calib, rng=0)
    alone = render(World(0.0, (far,)), calib, rng=0)
    assert alone.visible_pixels(2) > 500
    assert r.visible_pixels(2) < 0.3 * alone.visible_pixels(2)  # its roof peeks over
    assert r.visible_pixels(1) > alone.visible_pixels(2)


def test_hill_hides_object_behind_crest(calib: CameraCalib) -> None:
    # ground rises 3 m over 20-30 m, then is flat: a car at 60 m sits behind the crest
    ground = Ground(breaks=(20.0, 30.0), grades=(0.0, 0.3, 0.0))
    car = SceneObject(1, "car", Box3D(60.0, 0.0, 3.75, 4.0, 1.8, 1.5, 0.0), (0.8, 0.1, 0.1), True)
    r = render(World(0.0, (car,), ground), calib, rng=0)
    flat = render(World(0.0, (_car(1, 60.0, 0.0),)), calib, rng=0)
    assert flat.visible_pixels(1) > 50
    assert r.visible_pixels(1) < flat.visible_pixels(1)


def test_object_behind_camera_is_clipped_not_crashing(calib: CameraCalib) -> None:
    straddling = SceneObject(1, "wall", Box3D(0.0, -4.0, 1.0, 30.0, 0.3, 2.0, 0.0), (0.5, 0.5, 0.5))
    r = render(World(0.0, (straddling, _car(2, -10.0, 0.0))), calib, rng=0)
    assert r.visible_pixels(1) > 0
    assert r.visible_pixels(2) == 0


def test_bad_inputs(calib: CameraCalib) -> None:
    with pytest.raises(ValueError, match="world"):
        render_image("not a world", calib)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="calib"):
        render_image(World(0.0, ()), None)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="noise_sigma"):
        RenderConfig(noise_sigma=-1.0)


def _colour_pixels(
    img: np.ndarray, rgb: tuple[float, float, float], tol: float = 40.0, min_bright: float = 60.0
) -> int:
    """Pixels whose chromaticity is within ``tol`` (per channel, 0-255) of a part colour's."""
    target = np.asarray(rgb) / max(rgb)  # compare chromaticity: shading scales all channels
    px = img.reshape(-1, 3).astype(float)
    bright = px.max(axis=1)
    ok = bright > min_bright
    chroma = px[ok] / bright[ok, None]
    return int(np.sum(np.all(np.abs(chroma - target) * 255 < tol, axis=1)))


@pytest.mark.parametrize("kind", ["car", "pedestrian", "cyclist"])
def test_front_and_back_of_road_users_look_different(calib: CameraCalib, kind: str) -> None:
    # heading must be observable in one image: seen from behind (psi = 0, facing away) a car
    # or a cyclist shows red tail lamps and a pedestrian the dark back of the head and a
    # backpack; seen from the front (psi = pi), they do not. (The lamps were once flush with
    # the body and lost the depth test, leaving front and back alike.)
    dims = {"car": (4.2, 1.8, 1.5), "pedestrian": (0.75, 0.6, 1.72), "cyclist": (1.75, 0.6, 1.72)}
    l, w, h = dims[kind]
    cfg = RenderConfig(noise_sigma=0.0)

    def view(psi: float) -> np.ndarray:
        obj = SceneObject(1, kind, Box3D(8.0, 0.0, h / 2, l, w, h, psi), (0.6, 0.6, 0.6), True)
        return render(World(0.0, (obj,)), calib, rng=0, config=cfg).image

    back, front = view(0.0), view(np.pi)
    if kind == "pedestrian":
        hair = (0.18, 0.12, 0.08)
        n_back, n_front = (_colour_pixels(im, hair, min_bright=10.0) for im in (back, front))
        assert n_back > 2 * n_front + 20
    else:
        # whole lamp faces at 8 m: two 19 x 10 px car lamps (flush lamps gave a 101 px
        # outline), one 4 x 6 px bicycle reflector
        red = (0.80, 0.05, 0.05)
        assert _colour_pixels(back, red) > {"car": 250, "cyclist": 20}[kind]
        assert _colour_pixels(front, red) < 0.2 * _colour_pixels(back, red)


def test_culling_objects_out_of_view_changes_no_pixel(calib: CameraCalib) -> None:
    """Objects behind the camera, beside the image and straddling its edges: the same image,
    ids and depth with and without :func:`_outside_view`'s culling."""
    from unittest import mock

    from fusionmot.sim import render as render_mod

    objs = (
        _car(1, 15.0, 0.0), _car(2, -10.0, 0.0),          # ahead / behind
        _car(3, 12.0, 20.0), _car(4, 12.0, -20.0),        # beside the 65 deg field of view
        _car(5, 12.0, 7.6, 0.4), _car(6, 30.0, -19.0),    # straddling the left / right edge
        _car(7, 0.5, 1.0),                                # round the camera, partly behind
        SceneObject(8, "wall", Box3D(25.0, 0.0, 14.0, 1.0, 30.0, 28.0, 0.0), (0.5, 0.5, 0.5),
                    False),                               # over the top edge
    )  # fmt: skip
    world = World(0.0, objs, Ground(breaks=(8.0,), grades=(0.0, 0.03)))
    culled = [o.id for o in objs
              if render_mod._outside_view(calib, render_mod._part_box(
                  o.box, render_mod._ENVELOPES[o.kind])[0], render_mod._NEAR)]  # fmt: skip
    assert culled == [2, 3, 4]
    a = render(world, calib, rng=5)
    with mock.patch.object(render_mod, "_outside_view", lambda *args, **kw: False):
        b = render(world, calib, rng=5)
    for name in ("image", "object_ids", "depth"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert {5, 6, 7, 8} <= set(np.unique(a.object_ids).tolist())  # the straddlers are drawn


def test_camera_rays_are_cached_per_calibration_and_read_only(calib: CameraCalib) -> None:
    from fusionmot.sim import render as render_mod

    centre, rays, norm = render_mod._camera_rays(calib)
    assert render_mod._camera_rays(calib)[1] is rays
    assert not rays.flags.writeable and not norm.flags.writeable
    # pixel (u, v) centre ray: K^-1 [u + 0.5, v + 0.5, 1] in the camera frame
    d_cam = np.array([(10.5 - CX) / F, (20.5 - CY) / F, 1.0])
    np.testing.assert_allclose(rays[20, 10], calib.T_ego_cam[:3, :3] @ d_cam, rtol=1e-6)
    np.testing.assert_allclose(norm[20, 10], np.linalg.norm(d_cam), rtol=1e-6)
    np.testing.assert_allclose(centre, [0.0, 0.0, H_CAM], atol=1e-12)
    other = CameraCalib(P=calib.P, T_cam_ego=CameraCalib.level_extrinsics(1.2), width=640,
                        height=240)  # fmt: skip
    assert render_mod._camera_rays(other)[0][2] == pytest.approx(1.2)


def test_culled_objects_would_have_drawn_no_pixel_through_kitti_p2() -> None:
    """Random cars around a KITTI P2 camera (whose ``P`` has a translation column): every one
    :func:`_outside_view` culls draws nothing when rasterised part by part anyway, and the
    culled ones never reach the rasteriser in :func:`render`."""
    from unittest import mock

    from fusionmot.sim import render as render_mod
    from fusionmot.sim.camera import kitti_p2_calib

    calib = kitti_p2_calib()
    assert np.any(calib.P[:, 3] != 0)
    rng = np.random.default_rng(7)
    cfg = RenderConfig()
    centre, rays, _ = render_mod._camera_rays(calib)
    culled_ids, kept = [], 0
    objs = []
    for oid in range(1, 301):
        box = Box3D(float(rng.uniform(-8, 40)), float(rng.uniform(-40, 40)), 0.75, 4.0, 1.8, 1.5,
                    float(rng.uniform(-np.pi, np.pi)))  # fmt: skip
        objs.append(SceneObject(oid, "car", box, (0.5, 0.5, 0.5), True))
        corners, _ = render_mod._part_box(box, render_mod._ENVELOPES["car"])
        if not render_mod._outside_view(calib, corners, render_mod._NEAR):
            kept += 1
            continue
        culled_ids.append(oid)
        zbuf = np.full((calib.height, calib.width), np.inf)
        ids = np.full(zbuf.shape, -1, dtype=np.int32)
        colour = np.zeros((*zbuf.shape, 3), dtype=np.float32)
        for part in render_mod.PARTS["car"]:
            pc, axes = render_mod._part_box(box, part)
            render_mod._raster_object(pc, axes, np.ones(3), oid, calib, centre, rays, cfg, zbuf,
                                      ids, colour)  # fmt: skip
        assert np.all(ids == -1), f"culled car {oid} at {box} draws pixels"
    assert len(culled_ids) > 100 and kept > 50
    drawn: set[int] = set()
    real = render_mod._raster_object

    def spy(*args: object, **kw: object) -> None:
        drawn.add(int(args[3]))  # type: ignore[call-overload]
        real(*args, **kw)  # type: ignore[arg-type]

    with mock.patch.object(render_mod, "_raster_object", spy):
        render(World(0.0, tuple(objs[:60])), calib, rng=0)
    assert drawn and not drawn & set(culled_ids)
