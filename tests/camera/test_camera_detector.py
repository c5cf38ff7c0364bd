"""MonoDetector: shipped weights, bad input, checkpoint errors, and a tiny overfit run."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from fusionmot.camera import CameraDetector, DetectorConfig, MonoDetector
from fusionmot.camera.detector import WEIGHTS_PATH, native_bfloat16
from fusionmot.camera.model import FEATURE_MODULES, ModelConfig, MonoNet
from fusionmot.camera.preprocess import (
    IMAGE_MEAN,
    IMAGE_STD,
    normalise,
    prepare_image,
    resize_to_focal,
)
from fusionmot.camera.targets import affine_projection, decode, mirror_output, ray_channels
from fusionmot.camera.train import TrainConfig, train
from fusionmot.datasets.kitti import KittiObjectFolder, box_from_label, kitti_p2_calib
from fusionmot.geometry import Box3D, CameraCalib
from fusionmot.sim.render import render_image
from fusionmot.sim.scenes import render_sample, training_renders
from fusionmot.sim.world import SceneObject, World
from fusionmot.types import CameraMeasurement


def _tiny_detector() -> MonoDetector:
    torch.manual_seed(0)
    model = MonoNet(ModelConfig((8, 8, 8, 8), 8, 8))
    means = {"car": (4.2, 1.8, 1.55), "pedestrian": (0.75, 0.6, 1.72), "cyclist": (1.7, 0.6, 1.7)}
    return MonoDetector(model, ("car", "pedestrian", "cyclist"), means, f_net=360.0)


def test_bad_images_raise_clear_value_errors() -> None:
    det = _tiny_detector()
    calib = kitti_p2_calib()
    good = np.zeros((375, 1242, 3), dtype=np.uint8)
    with pytest.raises(ValueError, match=r"shape \(H, W, 3\)"):
        det.detect(good[..., 0], calib)
    with pytest.raises(ValueError, match="dtype uint8"):
        det.detect(good.astype(np.float32), calib)
    with pytest.raises(ValueError, match="does not match calib"):
        det.detect(good[:300], calib)
    with pytest.raises(ValueError, match="numpy array"):
        det.detect([[1, 2, 3]], calib)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="CameraCalib"):
        det.detect(good, "P2")  # type: ignore[arg-type]
    assert isinstance(det, CameraDetector)
    assert isinstance(det.detect(good, calib), list)
    # fx = 0.01 px used to ask OpenCV for a 24 TB image ("Insufficient memory")
    P = calib.P.copy()
    P[0, 0] = P[1, 1] = 0.01
    tiny_f = CameraCalib(P=P, T_cam_ego=calib.T_cam_ego, width=1242, height=375)
    with pytest.raises(ValueError, match=r"focal length fx = P\[0,0\] = 0.01 px"):
        det.detect(good, tiny_f)


def test_detector_config_psi_std_must_be_a_mapping_of_the_models_classes() -> None:
    """psi_std=None crashed with AttributeError; a misspelt class fell back to 0.5 silently."""
    with pytest.raises(ValueError, match=r"DetectorConfig.psi_std must be a mapping"):
        DetectorConfig(psi_std=None)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"psi_std has classes \['truck'\] that the model"):
        MonoDetector.pretrained(DetectorConfig(psi_std={"car": 0.1, "truck": 0.1}))
    assert MonoDetector.pretrained(DetectorConfig(psi_std={"car": 0.1})).config.psi_std == {
        "car": 0.1
    }
    # a car-only model with the default config (which names all three built-in classes)
    car_only = MonoNet(ModelConfig((8, 8, 8, 8), 8, 8, num_classes=1))
    det = MonoDetector(car_only, ("car",), {"car": (4.2, 1.8, 1.55)}, f_net=360.0)
    assert det.classes == ("car",)


def test_inference_copy_folds_batchnorm_without_changing_outputs() -> None:
    torch.manual_seed(3)
    model = MonoNet(ModelConfig((8, 16, 16, 16), 8, 8))
    model.train()
    with torch.no_grad():  # non-trivial running statistics and affine parameters
        for _ in range(3):
            model(torch.randn(2, 3, 64, 128) * 2 + 0.5, torch.randn(2, 2, 16, 32))
        for mod in model.modules():
            if isinstance(mod, torch.nn.BatchNorm2d):
                mod.weight.uniform_(0.5, 1.5)
                mod.bias.uniform_(-0.3, 0.3)
    model.eval()
    fused = model.inference_copy()
    assert not any(isinstance(m, torch.nn.BatchNorm2d) for m in fused.modules())
    assert any(isinstance(m, torch.nn.BatchNorm2d) for m in model.modules())  # untouched
    x, rays = torch.randn(1, 3, 64, 128), torch.randn(1, 2, 16, 32)
    with torch.no_grad():
        want = model(x, rays)
        got = fused(x.contiguous(memory_format=torch.channels_last), rays)
    assert torch.allclose(got, want, rtol=1e-4, atol=1e-4), (got - want).abs().max()


def test_bfloat16_inference_copy_runs_the_features_in_bfloat16_and_the_head_in_float32() -> None:
    torch.manual_seed(4)
    model = MonoNet(ModelConfig((8, 16, 16, 16), 8, 8, separate_rot=True)).eval()
    children = {name for name, _ in model.named_children()}
    # every module is either a feature module or part of the head: none is left behind
    assert set(FEATURE_MODULES) | {"head", "out", "rot_head"} == children
    low = model.inference_copy(torch.bfloat16)
    for name, mod in low.named_children():
        want = torch.bfloat16 if name in FEATURE_MODULES else torch.float32
        assert {p.dtype for p in mod.parameters()} == {want}, name
    assert {p.dtype for p in model.parameters()} == {torch.float32}  # untouched
    x, rays = torch.randn(2, 3, 64, 128), torch.randn(2, 2, 16, 32)
    with torch.no_grad():
        want = model.inference_copy()(x.contiguous(memory_format=torch.channels_last), rays)
        got = low(x.contiguous(memory_format=torch.channels_last), rays)
    assert got.dtype == torch.float32
    err = float((got - want).abs().max() / want.abs().max())
    assert 0.0 < err < 0.03, err  # bfloat16 has 8 significant bits (0.4 %): not exact, close
    with pytest.raises(ValueError, match=r"dtype must be torch.float32 or torch.bfloat16, got "
                       r"torch.float16"):  # fmt: skip
        model.inference_copy(torch.float16)


def test_under_autocast_the_features_run_in_bfloat16_and_the_head_in_float32() -> None:
    """TrainConfig.precision = "bfloat16" trains under autocast: the head must stay float32
    (log-depth in bfloat16 steps by 1.6 % of the depth)."""
    torch.manual_seed(5)
    model = MonoNet(ModelConfig((8, 16, 16, 16), 8, 8, separate_rot=True)).train()
    seen: dict[str, torch.dtype] = {}
    for name in ("stem", "smooth2", "head", "out", "rot_head"):
        mod = getattr(model, name)
        mod.register_forward_hook(
            lambda m, args, out, name=name: seen.__setitem__(name, out.dtype)
        )
    x, rays = torch.randn(2, 3, 64, 128), torch.randn(2, 2, 16, 32)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        out = model(x, rays)
    assert seen == {"stem": torch.bfloat16, "smooth2": torch.bfloat16, "head": torch.float32,
                    "out": torch.float32, "rot_head": torch.float32}  # fmt: skip
    assert out.dtype == torch.float32
    out.square().mean().backward()  # gradients reach the bfloat16 part, in float32 weights
    assert model.stem[0].weight.grad is not None
    assert model.stem[0].weight.grad.dtype == torch.float32
    with pytest.raises(ValueError, match="precision must be 'float32' or 'bfloat16', got 'fp16'"):
        TrainConfig(precision="fp16")


def test_prepare_image_normalises_exactly_and_pads_channels_last() -> None:
    """Every value of every channel, against numpy's float32 (u - mean) / std, unresized and
    resized (normalised after the resize), with padding below and to the right."""
    values = np.arange(256, dtype=np.uint8)
    image = np.stack([values, values[::-1], np.roll(values, 77)], axis=-1)
    image = np.concatenate([image, image[:-6]])  # 506 px wide: padded to 512
    image = np.broadcast_to(image[None], (37, 506, 3)).copy()  # 37 rows: padded to 64

    def numpy_formula(img: np.ndarray) -> np.ndarray:
        return ((img.astype(np.float32) - IMAGE_MEAN) / IMAGE_STD).transpose(2, 0, 1)

    P = kitti_p2_calib().P
    chw, P_net = prepare_image(image, P, f_net=float(P[0, 0]))  # no resize
    assert chw.shape == (3, 64, 512) and chw.dtype == np.float32
    np.testing.assert_array_equal(chw[:, :37, :506], numpy_formula(image))
    assert not chw[:, 37:].any() and not chw[:, :, 506:].any()  # zero (= the mean) padding
    assert chw.transpose(1, 2, 0).flags.c_contiguous  # the layout the network reads
    np.testing.assert_array_equal(P_net, P)
    half, P_half = prepare_image(image, P, f_net=float(P[0, 0]) / 2)  # 253 x 18 after resizing
    small = cv2.resize(image, (253, 18), interpolation=cv2.INTER_AREA)
    assert half.shape == (3, 32, 256)
    np.testing.assert_array_equal(half[:, :18, :253], numpy_formula(small))
    assert not half[:, 18:].any() and not half[:, :, 253:].any()
    np.testing.assert_allclose(P_half[:2], P[:2] * np.array([[253 / 506], [18 / 37]]))


def test_normalise_is_numpys_formula_on_stacks_of_any_real_values() -> None:
    """The training canvases (augmented float images) and the refiner's crop stacks go
    through the same normalisation as the detector's input, bit for bit numpy's."""
    rng = np.random.default_rng(3)
    stack = rng.uniform(-40.0, 300.0, (2, 5, 7, 3)).astype(np.float32)
    got = normalise(stack)
    assert got.shape == stack.shape and got.dtype == np.float32
    np.testing.assert_array_equal(got, (stack - IMAGE_MEAN) / IMAGE_STD)
    crops = rng.integers(0, 256, (4, 6, 8, 3), dtype=np.uint8)
    np.testing.assert_array_equal(normalise(crops), (crops.astype(np.float32) - IMAGE_MEAN)
                                  / IMAGE_STD)  # fmt: skip
    np.testing.assert_array_equal(normalise(crops[:, :, ::-1]),  # a strided view
                                  normalise(np.ascontiguousarray(crops[:, :, ::-1])))
    with pytest.raises(ValueError, match=r"\(\.\.\., H, W, 3\)"):
        normalise(np.zeros((4, 4)))


def test_resize_to_focal_returns_the_actual_factors_and_refuses_absurd_focal_lengths() -> None:
    image = np.random.default_rng(0).integers(0, 256, (37, 506, 3), dtype=np.uint8)
    same, sx, sy = resize_to_focal(image, 720.0, 720.5)  # within 0.1 %: untouched
    assert same is image and (sx, sy) == (1.0, 1.0)
    half, sx, sy = resize_to_focal(image, 720.0, 360.0)
    assert half.shape == (18, 253, 3) and (sx, sy) == (253 / 506, 18 / 37)
    np.testing.assert_array_equal(half, cv2.resize(image, (253, 18), interpolation=cv2.INTER_AREA))
    big, sx, _ = resize_to_focal(image, 100.0, 150.0, cv2.INTER_NEAREST)
    assert big.shape == (56, 759, 3) and sx == 759 / 506
    np.testing.assert_array_equal(big, cv2.resize(image, (759, 56),
                                                  interpolation=cv2.INTER_NEAREST))  # fmt: skip
    with pytest.raises(ValueError, match="check the calibration's units"):
        resize_to_focal(image, 0.5, 360.0)


def test_native_bfloat16_agrees_with_the_cpu_flags() -> None:
    cpuinfo = Path("/proc/cpuinfo")
    if not cpuinfo.is_file():
        pytest.skip("no /proc/cpuinfo to compare with (not Linux)")
    flags = set()
    for line in cpuinfo.read_text().splitlines():
        if line.startswith("flags"):
            flags |= set(line.split(":", 1)[1].split())
    assert native_bfloat16() == bool(flags & {"amx_bf16", "amx_tile", "avx512_bf16"})


def test_missing_or_foreign_checkpoint_says_how_to_train(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="fusionmot train-detector"):
        MonoDetector.from_checkpoint(tmp_path / "nope.pt")
    foreign = tmp_path / "foreign.pt"
    torch.save({"hello": torch.zeros(1)}, foreign)
    with pytest.raises(ValueError, match="not a fusionmot detector checkpoint"):
        MonoDetector.from_checkpoint(foreign)
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="not a readable torch checkpoint"):
        MonoDetector.from_checkpoint(junk)
    with pytest.raises(ValueError, match="threshold"):
        DetectorConfig(threshold=1.5)


def _nearest_within_bounds(found: list[CameraMeasurement], cars: list[SceneObject]) -> list[int]:
    """Index in ``found`` of the detection nearest each car, asserting it lies within
    5 % of the range + 0.5 m and 20 deg (front/back included) of the car."""
    out = []
    for car in cars:
        b = car.box
        d = [math.hypot(m.x - b.x, m.y - b.y) for m in found]
        k = int(np.argmin(d))
        assert d[k] < 0.05 * b.x + 0.5, f"car at x={b.x}: nearest detection {d[k]:.2f} m away"
        err = abs(math.remainder(found[k].psi - b.psi, 2 * math.pi))
        assert err < math.radians(20), f"car at x={b.x}: heading off by {math.degrees(err)}"
        out.append(k)
    return out


#: The fixed frame's three cars: 12 m ahead facing away, 24 m facing the camera, 35 m away.
_FIXED_CARS = (
    SceneObject(1, "car", Box3D(12.0, 3.2, 0.78, 4.3, 1.8, 1.56, 0.05), (0.7, 0.1, 0.1), True),
    SceneObject(2, "car", Box3D(24.0, -3.5, 0.75, 4.0, 1.75, 1.5, math.pi), (0.1, 0.2, 0.6), True),
    SceneObject(3, "car", Box3D(35.0, 1.0, 0.76, 4.5, 1.85, 1.52, 0.3), (0.85, 0.85, 0.85), True),
)


def _three_cars_frame() -> tuple[np.ndarray, CameraCalib]:
    calib = kitti_p2_calib()
    return render_image(World(0.0, _FIXED_CARS), calib, rng=0), calib


@pytest.mark.skipif(not WEIGHTS_PATH.is_file(), reason="shipped weights not built yet")
def test_shipped_weights_detect_the_cars_in_a_fixed_frame() -> None:
    cars = list(_FIXED_CARS)
    image, calib = _three_cars_frame()
    det = MonoDetector.pretrained()
    meas = det.detect(image, calib)
    assert all(isinstance(m, CameraMeasurement) for m in meas)
    found = [m for m in meas if m.cls == "car"]
    # full heading, front/back included: the car at 24 m faces the camera, the others face
    # away (the weights flip about 11 % of car headings on held-out renders, none of these
    # three; errors measured 7, 1 and 7 deg)
    for car, k in zip(cars, _nearest_within_bounds(found, cars), strict=True):
        b = car.box
        np.testing.assert_allclose(found[k].dims, (b.l, b.w, b.h), rtol=0.2)
        assert np.all(np.linalg.eigvalsh(found[k].covariance) > 0)
    assert len(found) == 3, f"expected exactly the 3 cars, got {[(m.x, m.y) for m in found]}"
    # heading variance: the class floor plus the spread of each detection's regressed axis
    dec = det.detect_camera(image, calib)
    floor = det.config.psi_std["car"] ** 2
    by_score = sorted(meas, key=lambda m: -m.score)
    dec_order = np.argsort(-dec.score)
    for m, k in zip(by_score, dec_order, strict=True):
        assert m.covariance[2, 2] == pytest.approx(
            det.config.psi_std.get(m.cls, 0.5) ** 2 + dec.axis_sigma[k] ** 2
        )
    assert all(m.covariance[2, 2] >= floor for m in found)


@pytest.mark.skipif(not WEIGHTS_PATH.is_file(), reason="shipped weights not built yet")
def test_flip_test_maps_the_mirror_pass_back_and_finds_the_cars() -> None:
    """The mirror pass, mapped back by mirror_output and decoded through the image's P, gives
    the boxes that decoding it in the mirrored world and mirroring them back (x -> -x,
    ry -> pi - ry, as flip_label) gives; and the flip test finds the three cars. The frame is
    1242 px wide: 621 px at the network scale, padded to 640, so the mirrored pass has the
    padding on its left."""
    calib = kitti_p2_calib()
    cars = [
        SceneObject(1, "car", Box3D(12.0, 3.2, 0.78, 4.3, 1.8, 1.56, 0.05), (0.7, 0.1, 0.1), True),
        SceneObject(
            2, "car", Box3D(24.0, -3.5, 0.75, 4.0, 1.75, 1.5, math.pi), (0.1, 0.2, 0.6), True
        ),
        SceneObject(3, "car", Box3D(17.0, -6.5, 0.76, 4.4, 1.8, 1.5, 1.2), (0.2, 0.6, 0.2), True),
    ]
    frame = render_image(World(0.0, tuple(cars)), calib, rng=0)
    single_det = MonoDetector.pretrained()
    layout = single_det.model.layout
    chw, P_net = prepare_image(frame, calib.P, single_det.f_net)
    assert chw.shape[2] == 640  # padded: the case the symmetry does not hide
    P_mirror = affine_projection(P_net, flip_width=float(chw.shape[2]))
    rays = ray_channels(P_mirror, chw.shape[1] // 4, chw.shape[2] // 4)
    with torch.inference_mode():
        raw = single_det.model(torch.from_numpy(chw[:, :, ::-1].copy())[None],
                               torch.from_numpy(rays)[None])[0]  # fmt: skip
    dims = single_det._dim_array
    in_mirror = decode(raw, P_mirror, layout, dims, threshold=0.3)
    mapped = decode(mirror_output(raw, layout), P_net, layout, dims, threshold=0.3)
    assert len(mapped) == len(in_mirror) >= 3
    order_a, order_b = np.argsort(-in_mirror.score), np.argsort(-mapped.score)
    centre_back = in_mirror.centre[order_a] * np.array([-1.0, 1.0, 1.0])
    np.testing.assert_allclose(mapped.centre[order_b], centre_back, atol=1e-6)
    np.testing.assert_allclose(
        np.cos(mapped.ry[order_b] - (np.pi - in_mirror.ry[order_a])), 1.0, atol=1e-9
    )
    np.testing.assert_allclose(mapped.dims[order_b], in_mirror.dims[order_a], rtol=1e-9)
    with pytest.raises(ValueError, match="flip_test must be a bool"):
        DetectorConfig(flip_test="yes")  # type: ignore[arg-type]

    found = [m for m in MonoDetector.pretrained(DetectorConfig(flip_test=True)).detect(
        frame, calib) if m.cls == "car"]  # fmt: skip
    assert len(found) == 3
    _nearest_within_bounds(found, cars)


def test_flip_test_passes_the_content_width_of_the_resized_image(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """merge_flipped fades the mirror pass by the image's width before padding: 621 px for a
    1242 px KITTI frame at f_net = fx / 2, and the full 640 px for a 1280 px one."""
    import fusionmot.camera.detector as detector_module

    seen: list[float | None] = []
    real = detector_module.merge_flipped

    def spy(output, flipped, layout, content_width=None):  # type: ignore[no-untyped-def]
        seen.append(content_width)
        return real(output, flipped, layout, content_width)

    monkeypatch.setattr(detector_module, "merge_flipped", spy)
    det = _tiny_detector()
    det.config = DetectorConfig(flip_test=True)
    kitti = kitti_p2_calib()
    det.f_net = float(kitti.P[0, 0]) / 2
    wide = CameraCalib(P=kitti.P, T_cam_ego=kitti.T_cam_ego, width=1280, height=375)
    for calib in (kitti, wide):
        det.detect(np.zeros((calib.height, calib.width, 3), dtype=np.uint8), calib)
    assert seen == [621, 640]


@pytest.mark.skipif(not WEIGHTS_PATH.is_file(), reason="shipped weights not built yet")
def test_bfloat16_precision_finds_what_float32_finds(
    monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    """The shipped weights with a bfloat16 backbone: the same detections as float32 on the
    fixed frame to a few cm (measured 2-4 cm at 12-35 m, 0.001 rad), with and without the
    flip test; a replaced config rebuilds the network; a CPU without native bfloat16 gets a
    warning."""
    frame, calib = _three_cars_frame()
    for flip in (False, True):
        ref = MonoDetector.pretrained(DetectorConfig(flip_test=flip)).detect(frame, calib)
        low = MonoDetector.pretrained(DetectorConfig(flip_test=flip, precision="bfloat16"))
        got = low.detect(frame, calib)
        assert low._net.stem[0].weight.dtype == torch.bfloat16
        assert len(got) == len(ref) >= 3
        for m in ref:
            n = min(got, key=lambda g: math.hypot(g.x - m.x, g.y - m.y))
            assert (n.cls, n.dims == pytest.approx(m.dims, rel=0.02)) == (m.cls, True)
            assert math.hypot(n.x - m.x, n.y - m.y) < 0.1
            assert abs(math.remainder(n.psi - m.psi, 2 * math.pi)) < 0.01
            assert n.score == pytest.approx(m.score, abs=0.02)
    with pytest.raises(ValueError, match=r"precision must be one of \['bfloat16', 'float32'\], "
                       r"got 'float16'"):  # fmt: skip
        DetectorConfig(precision="float16")
    det = MonoDetector.pretrained()
    det.config = DetectorConfig(precision="bfloat16")
    det.detect(frame, calib)
    assert det._net.stem[0].weight.dtype == torch.bfloat16
    det.config = DetectorConfig()  # and back
    assert [(m.x, m.y, m.psi) for m in det.detect(frame, calib)] == [
        (m.x, m.y, m.psi) for m in MonoDetector.pretrained().detect(frame, calib)
    ]
    assert det._net.stem[0].weight.dtype == torch.float32
    monkeypatch.setattr("fusionmot.camera.detector.native_bfloat16", lambda: False)
    with caplog.at_level("WARNING", logger="fusionmot.camera.detector"):
        MonoDetector.pretrained(DetectorConfig(precision="bfloat16"))
    assert "no native bfloat16" in caplog.text


@pytest.mark.slow
def test_tiny_overfit_on_rendered_frames_then_resume(tmp_path: Path) -> None:
    """Training end to end (render cache, dataset, loss, checkpoint, detector) on 2 frames.

    ``lr`` was 5e-3 until a session on an AMD EPYC CPU, where 300 epochs left 2 of the 7 cars
    without a heatmap peak (final loss -3.60; it had passed on the Intel CPUs of earlier
    sessions: other kernels round differently, and the trajectory follows). With 8e-3 the
    same machine found all 7 (final loss -5.33).
    """
    cfg = TrainConfig(
        sim_frames=2, sim_seed=7, cache=str(tmp_path / "cache"), val_fraction=0.0,
        f_net=721.5377 / 4, cache_scale=0.25, crop_width=0, canvas_height=96, epochs=300,
        batch_size=2, lr=8e-3, flip=0.0, photometric=0.0, threads=1,
        model=ModelConfig((8, 16, 24, 24), 24, 16),
    )  # fmt: skip
    sim_root = training_renders(cfg.cache, cfg.sim_frames, cfg.sim_seed, cfg.cache_scale)
    rep_fp32 = train(cfg, tmp_path / "run", sim_root, progress=False)
    det = MonoDetector.from_checkpoint(tmp_path / "run" / "best.pt", DetectorConfig(threshold=0.2))
    folder = KittiObjectFolder(next((tmp_path / "cache").iterdir()))
    found = total = 0
    heading_err: list[float] = []
    for k in range(len(folder)):
        fr = folder[k]
        calib = CameraCalib(fr.P2, kitti_p2_calib().T_cam_ego, fr.image.shape[1], fr.image.shape[0])
        meas = det.detect(fr.image, calib)
        for lab in fr.labels:
            if lab.cls != "car" or lab.occluded > 1 or lab.truncated > 0.3:
                continue
            total += 1
            box = box_from_label(lab, calib)
            hits = [
                m for m in meas if m.cls == "car" and math.hypot(m.x - box.x, m.y - box.y) < 1.5
            ]
            if hits:
                found += 1
                heading_err.append(abs(math.remainder(hits[0].psi - box.psi, 2 * math.pi)))
    assert total >= 3
    assert found / total >= 0.8, f"overfit found {found}/{total} cars"
    # heading, front/back included (a flip is an error of ~180 deg)
    assert np.median(heading_err) < math.radians(20), np.degrees(heading_err)
    # resume continues from last.pt for one more epoch, here in bfloat16: its loss (one
    # batch per epoch, at the end of the cosine schedule) is the float32 epoch's, closely
    loss_fp32 = rep_fp32["train_loss"]["loss"]
    cfg2 = TrainConfig(**{**cfg.__dict__, "epochs": 301, "precision": "bfloat16"})
    rep = train(cfg2, tmp_path / "run", sim_root, resume=True, progress=False)
    assert rep["epoch"] == 301
    assert rep["train_loss"]["loss"] == pytest.approx(loss_fp32, abs=0.05 * abs(loss_fp32) + 0.02)


def test_detector_training_needs_its_renders_and_resumes_by_the_loops_rules(
    tmp_path: Path,
) -> None:
    """The detector's resume follows :func:`fusionmot.camera.fit.fit` as the refiner's does:
    a missing checkpoint and a changed config are refused, the step count and the epochs
    run on, and a tie of the validation score goes to the later epoch."""
    import dataclasses
    import json

    cfg = TrainConfig(
        sim_frames=2, sim_seed=7, cache=str(tmp_path / "cache"), val_fraction=0.0,
        f_net=721.5377 / 4, cache_scale=0.25, crop_width=0, canvas_height=96, epochs=2,
        batch_size=2, flip=0.0, photometric=0.0, model=ModelConfig((8, 8, 8, 8), 8, 8),
    )  # fmt: skip
    run = tmp_path / "run"
    with pytest.raises(ValueError, match="needs the folder of the rendered frames"):
        train(cfg, run, progress=False)
    root = training_renders(cfg.cache, cfg.sim_frames, cfg.sim_seed, cfg.cache_scale)
    with pytest.raises(FileNotFoundError, match="--resume: no checkpoint"):
        train(cfg, run, root, resume=True, progress=False)
    assert train(cfg, run, root, progress=False, max_steps=1)["epoch"] == 1
    with pytest.raises(ValueError, match=r"other values of \['lr'\]"):
        train(dataclasses.replace(cfg, lr=1e-4), run, root, resume=True, progress=False)
    rep = train(dataclasses.replace(cfg, epochs=3), run, root, resume=True, progress=False)
    assert rep["epoch"] == 3
    ck = torch.load(run / "last.pt", map_location="cpu", weights_only=True)
    assert ck["epoch"] == 2 and ck["step"] == 3  # one batch per epoch
    best = torch.load(run / "best.pt", map_location="cpu", weights_only=True)
    assert json.loads(best["validation"])["epoch"] == 3  # every score is 0: the last wins


def test_render_sample_labels_are_consistent() -> None:
    calib = kitti_p2_calib()
    image, labels, world = render_sample(calib, 3)
    assert image.shape == (375, 1242, 3)
    users = [o for o in world.objects if o.is_road_user]
    assert 0 < len(labels) <= len(users)
    for lab in labels:
        box = box_from_label(lab, calib)
        assert any(abs(box.x - o.box.x) < 1e-9 and abs(box.y - o.box.y) < 1e-9 for o in users)


def test_init_from_copies_matching_and_overlapping_output_channels(tmp_path: Path) -> None:
    from fusionmot.camera.detector import save_weights
    from fusionmot.camera.train import init_from

    torch.manual_seed(1)
    src = MonoNet(ModelConfig((8, 8, 8, 8), 8, 8))
    path = save_weights(tmp_path / "w.pt", src, {"classes": ["car"], "dim_means": {}, "f_net": 1})
    torch.manual_seed(2)
    dst = MonoNet(ModelConfig((8, 8, 8, 8), 8, 8, num_classes=4))  # one more output channel
    partial = init_from(dst, path)
    assert partial == ["out.weight", "out.bias"]
    torch.testing.assert_close(dst.stem[0].weight, src.stem[0].weight)
    n = src.layout.total
    torch.testing.assert_close(dst.out.weight[:n], src.out.weight)
    assert not torch.equal(dst.out.weight[n:], torch.zeros_like(dst.out.weight[n:]))
    with pytest.raises(FileNotFoundError, match="--init"):
        init_from(dst, tmp_path / "missing.pt")


def test_separate_rotation_branch_keeps_the_output_layout() -> None:
    torch.manual_seed(0)
    shared = MonoNet(ModelConfig((8, 8, 8, 8), 8, 8))
    split = MonoNet(ModelConfig((8, 8, 8, 8), 8, 8, separate_rot=True))
    x, r = torch.zeros(1, 3, 64, 96), torch.zeros(1, 2, 16, 24)
    a, b = shared.eval()(x, r), split.eval()(x, r)
    assert a.shape == b.shape == (1, shared.layout.total, 16, 24)
    # the branch's output bias initialises (sin, cos) of alpha and 2 alpha to (0, 1)
    torch.testing.assert_close(
        b[0, split.layout.rot, 0, 0], torch.tensor([0.0, 1.0]), atol=0.2, rtol=0
    )


def test_direction_loss_rewards_the_right_side_of_the_axis() -> None:
    # L_rot = |r2 - (sin, cos)(2a)|_1 + softplus(-4 r . (sin, cos)(a)): with the axis exact, the
    # loss is softplus(-4) ~ 0.018 for a direction output on the right side, softplus(4) ~ 4.02
    # on the wrong one (a flip), and softplus(0) = log 2 for no opinion (the zero vector).
    from fusionmot.camera.model import HeadLayout
    from fusionmot.camera.train import detection_loss

    lay = HeadLayout(3)
    a = 2.0
    batch = {
        "heatmap": torch.zeros(1, 3, 4, 4), "weight": torch.ones(1, 4, 4),
        "index": torch.tensor([[5]]), "mask": torch.ones(1, 1),
        "offset": torch.zeros(1, 1, 2), "log_depth": torch.zeros(1, 1),
        "log_dims": torch.zeros(1, 1, 3),
        "rot": torch.tensor([[[math.sin(a), math.cos(a)]]]),
        "rot2": torch.tensor([[[math.sin(2 * a), math.cos(2 * a)]]]),
    }  # fmt: skip

    def rot_loss(direction: float) -> float:
        out = torch.zeros(1, lay.total, 4, 4)
        out[0, lay.rot, 1, 1] = direction * batch["rot"][0, 0]
        out[0, lay.rot2, 1, 1] = batch["rot2"][0, 0]
        return detection_loss(out, batch, lay, {})[1]["rot"]

    assert rot_loss(1.0) == pytest.approx(math.log1p(math.exp(-4.0)), abs=1e-6)
    assert rot_loss(-1.0) == pytest.approx(math.log1p(math.exp(4.0)), abs=1e-5)
    assert rot_loss(0.0) == pytest.approx(math.log(2.0), abs=1e-6)


def test_crop_truncates_the_objects_it_cuts_like_the_image_border() -> None:
    from fusionmot.camera.train import _crop_label
    from fusionmot.datasets.kitti import ObjectLabel

    lab = ObjectLabel("car", (0.0, 1.0, 20.0), (4.0, 1.8, 1.5), 0.0, (100.0, 50.0, 200.0, 90.0),
                      truncated=0.2)
    half = _crop_label(lab, 150.0, 256.0)  # the crop keeps the right half of the box
    assert half.box2d == pytest.approx((0.0, 50.0, 50.0, 90.0))
    assert half.truncated == pytest.approx(1.0 - 0.8 * 0.5)
    inside = _crop_label(lab, 50.0, 256.0)
    assert inside.box2d == pytest.approx((50.0, 50.0, 150.0, 90.0))
    assert inside.truncated == pytest.approx(0.2)
    gone = _crop_label(lab, 300.0, 256.0)
    assert gone.truncated == pytest.approx(1.0)


def test_peaks_of_two_classes_at_one_cell_name_each_other() -> None:
    """The per-class peak search can find one object as a pedestrian and a cyclist at the same
    heatmap cell; both read that cell's regression (same uv), and each lists the other."""
    from fusionmot.camera.detector import co_located_scores
    from fusionmot.camera.targets import HeadLayout

    det = _tiny_detector()
    layout = HeadLayout(3)
    H, W = 48, 160
    out = torch.zeros(layout.total, H, W)
    out[layout.heatmap] = -10.0
    out[layout.log_depth.start] = math.log(20.0)
    out[1, 20, 80] = 0.0  # pedestrian 0.5
    out[2, 20, 80] = 1.0  # cyclist 0.73, same cell
    out[0, 30, 20] = 2.0  # a car elsewhere
    out[2, 30, 22] = 0.5  # a cyclist two cells from the car: another object
    P = np.array([[360.0, 0, 320, 0], [0, 360.0, 96, 0], [0, 0, 1, 0]])
    dec = decode(out, P, layout, det._dim_array, threshold=0.3)
    assert len(dec) == 4
    names = [det.classes[int(c)] for c in dec.cls]
    others = dict(zip(names, co_located_scores(dec, det.classes), strict=True))
    sig = 1 / (1 + math.exp(-1.0))
    assert others["pedestrian"] == (("cyclist", pytest.approx(sig)),)
    assert others["car"] == ()
    k_ped, k_cyc = names.index("pedestrian"), [i for i, n in enumerate(names) if n == "cyclist"]
    at_cell = [k for k in k_cyc if np.allclose(dec.uv[k], dec.uv[k_ped])]
    assert len(at_cell) == 1 and co_located_scores(dec, det.classes)[at_cell[0]] == (
        ("pedestrian", pytest.approx(0.5)),)
    other_cyc = [k for k in k_cyc if k != at_cell[0]][0]
    assert co_located_scores(dec, det.classes)[other_cyc] == ()
    # and the measurements carry them
    calib = kitti_p2_calib()
    meas = det.to_measurements(dec, calib)
    by_score = {round(m.score, 3): m for m in meas}
    assert by_score[0.5].cls == "pedestrian"
    assert by_score[0.5].other_scores == (("cyclist", pytest.approx(sig)),)
    assert by_score[round(sig, 3)].other_scores == (("pedestrian", pytest.approx(0.5)),)


def _one_measurement_reference(
    det: MonoDetector, dec: object, calib: CameraCalib, k: int
) -> tuple[float, ...] | None:
    """Detection ``k`` converted alone, step by step as the detector's docstring states
    (ego centre, heading, covariance, Box3D projected by CameraCalib.box_to_image)."""
    cfg = det.config
    centre = calib.cam_to_ego(dec.centre[k : k + 1])[0]
    origin = calib.T_ego_cam[:3, 3]
    if not np.all(np.isfinite(centre)) or math.hypot(*(centre[:2] - origin[:2])) > cfg.max_range:
        return None
    h = calib.T_ego_cam[:3, :3] @ np.array([math.cos(dec.ry[k]), 0.0, -math.sin(dec.ry[k])])
    psi = math.atan2(h[1], h[0])
    zc = dec.centre[k, 2]
    ray_len = np.linalg.norm(dec.centre[k]) / max(zc, 1e-6)  # the ray length per unit depth
    sigma_r = max(dec.depth_sigma[k], cfg.min_depth_std) * ray_len
    sigma_l = zc * cfg.pixel_std / det.f_net
    b = math.atan2(centre[1] - origin[1], centre[0] - origin[0])
    r, n = np.array([math.cos(b), math.sin(b)]), np.array([-math.sin(b), math.cos(b)])
    cov_xy = sigma_r**2 * np.outer(r, r) + sigma_l**2 * np.outer(n, n)
    name = det.classes[int(dec.cls[k])]
    var_psi = cfg.psi_std.get(name, 0.5) ** 2 + dec.axis_sigma[k] ** 2
    box = calib.box_to_image(Box3D(*centre, *dec.dims[k], psi))
    box_t = (math.nan,) * 4 if box is None else tuple(box)
    return (*centre, psi, *cov_xy.ravel(), var_psi, *dec.dims[k], min(dec.score[k], 1.0), *box_t)


def test_to_measurements_equals_the_per_detection_conversion() -> None:
    """The vectorised conversion against each detection converted alone: one beyond
    max_range and one with a non-finite centre are dropped, one behind the camera and one
    outside the image get no box2d, the rest keep their class, twins and order."""
    from fusionmot.camera.targets import Decoded

    det = _tiny_detector()
    calib = kitti_p2_calib()
    # camera-frame centres: ahead, far (> 80 m), behind, NaN, far left (outside the image)
    centre = np.array([[2.0, 0.8, 15.0], [-1.0, 0.9, 95.0], [0.5, 0.8, -4.0],
                       [np.nan, 0.8, 10.0], [-60.0, 0.8, 12.0], [-3.0, 1.0, 30.0],
                       [-3.0, 1.0, 30.0]])  # fmt: skip
    n = len(centre)
    rng = np.random.default_rng(3)
    uv = rng.uniform(0, 600, (n, 2))
    uv[6] = uv[5]  # a pedestrian/cyclist pair at one cell
    dec = Decoded(
        cls=np.array([0, 0, 1, 2, 0, 1, 2]), score=np.array([0.9, 0.8, 0.7, 0.6, 0.5, 0.45, 0.4]),
        centre=centre, depth_sigma=rng.uniform(0.05, 2.0, n), dims=rng.uniform(0.5, 4.5, (n, 3)),
        alpha=np.zeros(n), ry=rng.uniform(-math.pi, math.pi, n), uv=uv,
        axis_sigma=rng.uniform(0.0, 0.3, n), side_margin=np.ones(n),
    )  # fmt: skip
    meas = det.to_measurements(dec, calib)
    kept = [k for k in range(n) if _one_measurement_reference(det, dec, calib, k) is not None]
    assert kept == [0, 2, 4, 5, 6]
    assert len(meas) == len(kept)
    for m, k in zip(meas, kept, strict=True):
        ref = _one_measurement_reference(det, dec, calib, k)
        box = (math.nan,) * 4 if m.box2d is None else m.box2d
        got = (m.x, m.y, m.z, m.psi, *m.covariance[:2, :2].ravel(), m.covariance[2, 2], *m.dims,
               m.score, *box)  # fmt: skip
        np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-12)
        assert m.cls == det.classes[int(dec.cls[k])]
        assert m.covariance[0, 2] == m.covariance[1, 2] == 0.0
    assert meas[1].box2d is None and meas[2].box2d is None  # behind, and far outside
    assert meas[0].box2d is not None and meas[3].box2d is not None
    assert meas[3].other_scores == (("cyclist", 0.4),)
    assert meas[4].other_scores == (("pedestrian", 0.45),)
    assert det.to_measurements(dec, calib)[0].covariance is not meas[0].covariance
