"""The depth refiner: crop geometry against hand-computed maps, the refinement's arithmetic,
file and config errors, training, and the shipped weights on rendered frames."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from fusionmot.camera import DetectorConfig, MonoDetector
from fusionmot.camera.model import ModelConfig, MonoNet
from fusionmot.camera.refine import (
    CROP_SHAPE,
    MAX_LOG_CORRECTION,
    REFINER_PATH,
    WINDOW,
    DepthRefiner,
    RefineConfig,
    RefineNet,
    crop_transform,
    extract_crops,
    save_refiner,
)
from fusionmot.camera.targets import Decoded, project_centre
from fusionmot.camera.train_refine import RefineTrainConfig, make_samples, train_refiner
from fusionmot.classes import CLASS_NAMES as CLASSES
from fusionmot.datasets.kitti import kitti_p2_calib
from fusionmot.geometry import CameraCalib, make_transform
from fusionmot.sim.scenes import RenderedFrames, SceneGenConfig, render_sample

#: The default frame source: renders of the default scenes.
FRAMES = RenderedFrames()


def test_crop_transform_centres_the_window_and_spans_its_metric_size() -> None:
    P = kitti_p2_calib().P
    M = crop_transform(P, 600.3, 190.7, 30.0)
    h, w = CROP_SHAPE
    np.testing.assert_allclose(M @ [(w - 1) / 2, (h - 1) / 2, 1.0], [600.3, 190.7])
    # pixel centres 0 and w - 1 are w - 1 crop px apart; w crop px span f W / z image px
    assert (M @ [w, 0, 1.0] - M @ [0, 0, 1.0])[0] == pytest.approx(P[0, 0] * WINDOW[0] / 30.0)
    assert (M @ [0, h, 1.0] - M @ [0, 0, 1.0])[1] == pytest.approx(P[1, 1] * WINDOW[1] / 30.0)


def _ramp_image() -> np.ndarray:
    """Channel 0 = column / 2, channel 1 = row / 2 (exact under bilinear sampling and,
    away from the borders, under the pyramid's symmetric blur)."""
    v, u = np.mgrid[0:375, 0:500]
    img = np.zeros((375, 500, 3), dtype=np.uint8)
    img[..., 0] = u // 2
    img[..., 1] = v // 2
    return img


@pytest.mark.parametrize("z", [40.0, 12.0, 4.0])  # pyramid levels 0, 1 and 2
def test_crops_sample_the_image_where_the_transform_says(z: float) -> None:
    calib = CameraCalib(
        P=kitti_p2_calib().P, T_cam_ego=CameraCalib.level_extrinsics(1.65), width=500,
        height=375,
    )  # fmt: skip
    u, v = 251.3, 180.6
    crops, _ = extract_crops(_ramp_image(), calib, np.array([[u, v]]), np.array([z]))
    M = crop_transform(calib.P, u, v, z)
    h, w = CROP_SHAPE
    r, c = np.mgrid[0:h, 0:w]
    want_u = M[0, 0] * c + M[0, 2]
    want_v = M[1, 1] * r + M[1, 2]
    inside = (want_u > 20) & (want_u < 480) & (want_v > 20) & (want_v < 355)
    assert inside.sum() > 200
    # a ramp of u // 2 is u / 2 - 0.25 on average, plus uint8 rounding
    np.testing.assert_allclose(crops[0, ..., 0][inside], want_u[inside] / 2 - 0.25, atol=1.0)
    np.testing.assert_allclose(crops[0, ..., 1][inside], want_v[inside] / 2 - 0.25, atol=1.0)
    # zeros outside the image (a pyramid level's pixel spans 2^level image px)
    far = (want_u < -16) | (want_u > 516) | (want_v < -16) | (want_v > 391)
    assert far.any() == (z < 10) and (crops[0][far] == 0).all()


def test_extract_crops_refuses_bad_centres_and_depths() -> None:
    calib = kitti_p2_calib()
    image = np.zeros((375, 1242, 3), np.uint8)
    with pytest.raises(ValueError, match=r"uv must be \(N, 2\) and z \(N,\)"):
        extract_crops(image, calib, np.zeros((2, 3)), np.ones(2))
    for uv, z in (([[np.nan, 3.0]], [10.0]), ([[1.0, 3.0]], [0.0]), ([[1.0, 3.0]], [np.inf])):
        with pytest.raises(ValueError, match="z finite and > 0"):
            extract_crops(image, calib, np.array(uv), np.array(z))
    crops, heights = extract_crops(image, calib, np.zeros((0, 2)), np.zeros(0))
    assert crops.shape == (0, *CROP_SHAPE, 3) and heights.shape == (0, CROP_SHAPE[0])


@pytest.mark.parametrize("pitch", [0.0, 0.05])
def test_row_heights_are_zero_where_the_ground_at_that_depth_projects(pitch: float) -> None:
    # camera 1.65 m up, pitched down by `pitch` rad: hand-built extrinsics
    c, s = math.cos(pitch), math.sin(pitch)
    R_cam_ego = np.array([[0.0, -1.0, 0.0], [s, 0.0, -c], [c, 0.0, s]])
    T = make_transform(R_cam_ego, -R_cam_ego @ np.array([0.0, 0.0, 1.65]))
    calib = CameraCalib(P=kitti_p2_calib().P, T_cam_ego=T, width=1242, height=375)
    for x, y, up in [(25.0, 1.0, 0.0), (25.0, 1.0, 0.7), (9.0, -2.0, 0.0)]:
        centre = calib.ego_to_cam(np.array([[x, y, up]]))[0]
        uv = np.array(project_centre(calib.P, centre))
        crops, heights = extract_crops(
            np.zeros((375, 1242, 3), np.uint8), calib, uv[None], np.array([centre[2]])
        )
        M = crop_transform(calib.P, uv[0], uv[1], centre[2])
        row = (uv[1] - M[1, 2]) / M[1, 1]  # the centre's crop row: the point's own height
        assert np.interp(row, np.arange(CROP_SHAPE[0]), heights[0]) == pytest.approx(up, abs=0.02)
        assert np.all(np.diff(heights[0]) < 0)  # rows further down are lower


def test_row_heights_are_taken_above_a_given_ground() -> None:
    """A level camera: each crop row's point at camera depth z lies at ego x = z + t_x, so a
    ground ``0.3 + 0.04 x`` lowers every row's height by exactly that."""
    calib = kitti_p2_calib()
    image = np.zeros((375, 1242, 3), np.uint8)
    uv, z = np.array([[640.0, 190.0], [300.0, 200.0]]), np.array([22.0, 31.0])
    _, flat = extract_crops(image, calib, uv, z)
    _, zero = extract_crops(image, calib, uv, z, ground=lambda x, y: np.zeros_like(x))
    np.testing.assert_allclose(zero, flat, atol=1e-5)
    _, hill = extract_crops(image, calib, uv, z, ground=lambda x, y: 0.3 + 0.04 * x)
    x_rows = z + calib.T_ego_cam[0, 3]
    np.testing.assert_allclose(flat - hill, np.broadcast_to((0.3 + 0.04 * x_rows)[:, None],
                                                            flat.shape), atol=1e-4)  # fmt: skip


@pytest.mark.parametrize(
    ("ground", "match"),
    [
        (0.5, "ground must be a callable"),
        (lambda x, y: 0.0, r"ground\(x, y\) must return finite heights \[m\] of shape"),
        (lambda x, y: np.full_like(x, np.nan), "must return finite heights"),
        (lambda x, y: x[:, None] + y, "must return finite heights"),
        (lambda x: x, r"ground\(x, y\) failed"),
    ],
)
def test_a_bad_ground_model_is_refused_by_name(ground: object, match: str) -> None:
    calib = kitti_p2_calib()
    with pytest.raises(ValueError, match=match):
        extract_crops(np.zeros((375, 1242, 3), np.uint8), calib, np.array([[640.0, 190.0]]),
                      np.array([20.0]), ground=ground)  # type: ignore[arg-type]  # fmt: skip


@pytest.mark.skipif(not REFINER_PATH.is_file(), reason="shipped refiner weights not built yet")
def test_the_detector_hands_a_known_ground_to_the_refiner_only() -> None:
    calib = kitti_p2_calib()
    image, _, _ = render_sample(calib, np.random.default_rng([1000, 26]))
    refined = MonoDetector.pretrained(DetectorConfig(refine_depth=True))
    flat = refined.detect(image, calib)
    assert len(flat) >= 3
    same = refined.detect(image, calib, ground=lambda x, y: np.zeros_like(x))
    assert [(m.x, m.y) for m in same] == [(m.x, m.y) for m in flat]
    raised = refined.detect(image, calib, ground=lambda x, y: np.full_like(x, 0.5))
    assert max(abs(a.x - b.x) for a, b in zip(raised, flat, strict=True)) > 0.5
    single = MonoDetector.pretrained()  # no refiner step: the ground changes nothing
    assert [(m.x, m.y) for m in single.detect(image, calib, ground=lambda x, y: x * 0 + 0.5)] \
        == [(m.x, m.y) for m in single.detect(image, calib)]


def _decoded(centre: np.ndarray) -> Decoded:
    n = len(centre)
    return Decoded(
        cls=np.zeros(n, np.int64), score=np.full(n, 0.9), centre=centre,
        depth_sigma=np.full(n, 0.5), dims=np.tile([4.0, 1.8, 1.5], (n, 1)),
        alpha=np.zeros(n), ry=np.zeros(n), uv=np.zeros((n, 2)), axis_sigma=np.zeros(n),
        side_margin=np.ones(n),
    )  # fmt: skip


def _constant_refiner(mu: float, log_b: float) -> DepthRefiner:
    net = RefineNet()
    with torch.no_grad():
        net.fc[-1].bias.copy_(torch.tensor([mu, log_b]))
    return DepthRefiner(net, CLASSES)


def test_refine_moves_each_centre_along_its_ray_by_the_predicted_factor() -> None:
    calib = kitti_p2_calib()
    image = np.zeros((375, 1242, 3), np.uint8)
    centre = np.array([[2.0, 0.8, 20.0], [-5.0, 0.9, 35.0], [np.nan, 0.0, 10.0], [1.0, 0.5, -3.0]])
    dec = _decoded(centre.copy())
    out = _constant_refiner(math.log(1.1), math.log(0.02)).refine(dec, image, calib)
    np.testing.assert_array_equal(dec.centre, centre, strict=False)  # the input is not changed
    for k in (0, 1):
        assert out.centre[k, 2] == pytest.approx(1.1 * centre[k, 2])
        np.testing.assert_allclose(
            project_centre(calib.P, out.centre[k]), project_centre(calib.P, centre[k]), atol=1e-9
        )
        assert out.depth_sigma[k] == pytest.approx(math.sqrt(2) * 0.02 * out.centre[k, 2])
    # a non-finite centre and one behind the camera are left alone
    np.testing.assert_array_equal(out.centre[2:], centre[2:])
    np.testing.assert_array_equal(out.depth_sigma[2:], [0.5, 0.5])
    for f in ("cls", "score", "dims", "ry", "uv"):
        np.testing.assert_array_equal(getattr(out, f), getattr(dec, f))
    # a correction beyond MAX_LOG_CORRECTION is clipped; a non-finite one changes nothing
    far = _constant_refiner(3.0, 0.0).refine(_decoded(centre[:2].copy()), image, calib)
    np.testing.assert_allclose(far.centre[:, 2], centre[:2, 2] * math.exp(MAX_LOG_CORRECTION))
    broken = _constant_refiner(float("nan"), 0.0).refine(_decoded(centre[:2].copy()), image, calib)
    np.testing.assert_array_equal(broken.centre, centre[:2])
    np.testing.assert_array_equal(broken.depth_sigma, [0.5, 0.5])
    empty = _decoded(np.zeros((0, 3)))
    assert _constant_refiner(0.1, 0.0).refine(empty, image, calib) is empty


def test_a_refiner_with_another_crop_geometry_cuts_and_reads_its_own_crops(tmp_path: Path) -> None:
    cfg = RefineConfig(crop_shape=(32, 64), window=(8.0, 4.0))
    path = save_refiner(tmp_path / "r.pt", RefineNet(cfg), CLASSES, {})
    refiner = DepthRefiner.from_file(path)
    assert refiner.net.config == cfg
    calib = kitti_p2_calib()
    mu, b = refiner.predict(np.zeros((375, 1242, 3), np.uint8), calib, np.array([[600.0, 190.0]]),
                            np.array([20.0]), np.array([0]))  # fmt: skip
    assert mu.shape == b.shape == (1,)
    M = crop_transform(calib.P, 600.0, 190.0, 20.0, (32, 64), (8.0, 4.0))
    assert 64 * M[0, 0] == pytest.approx(calib.P[0, 0] * 8.0 / 20.0)
    for bad in ({"crop_shape": (30, 64)}, {"crop_shape": (32,)}, {"crop_shape": (32.5, 64)},
                {"window": (8.0, 0.0)}, {"channels": (8, 8)}):  # fmt: skip
        with pytest.raises(ValueError, match="RefineConfig"):
            RefineConfig(**bad)  # type: ignore[arg-type]
    # each field is named, with the value (int(2.5) used to pass as 2, int("x") to crash)
    for bad, field in (({"channels": (8, 2.5, 8)}, r"channels\[1\]"), ({"hidden": 0}, "hidden"),
                       ({"hidden": "64"}, "hidden"), ({"num_classes": True}, "num_classes")):
        with pytest.raises(ValueError, match=rf"RefineConfig.{field} must be an int >= 1"):
            RefineConfig(**bad)  # type: ignore[arg-type]


def test_inference_copy_matches_the_eval_network() -> None:
    torch.manual_seed(1)
    net = RefineNet()
    for p in net.parameters():
        p.data.normal_(0.0, 0.1)
    net.train()
    x = torch.randn(16, 4, *CROP_SHAPE)
    cls, logz = torch.randint(0, 3, (16,)), torch.full((16,), 3.2)
    net(x, cls, logz)  # move the BatchNorm statistics away from their start
    net.eval()
    with torch.no_grad():
        np.testing.assert_allclose(net.inference_copy()(x, cls, logz), net(x, cls, logz),
                                   rtol=1e-4, atol=1e-5)  # fmt: skip


def test_refiner_files_and_configs_fail_clearly(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="train-refiner"):
        DepthRefiner.from_file(tmp_path / "none.pt")
    (tmp_path / "junk.pt").write_bytes(b"not torch")
    with pytest.raises(ValueError, match="not a readable torch file"):
        DepthRefiner.from_file(tmp_path / "junk.pt")
    torch.save({"format": "something-else"}, tmp_path / "other.pt")
    with pytest.raises(ValueError, match="not a fusionmot depth refiner"):
        DepthRefiner.from_file(tmp_path / "other.pt")
    torch.save({"format": "fusionmot-refine-v1", "classes": list(CLASSES)}, tmp_path / "half.pt")
    with pytest.raises(ValueError, match="malformed depth refiner file"):
        DepthRefiner.from_file(tmp_path / "half.pt")
    net = RefineNet()
    path = save_refiner(tmp_path / "r.pt", net, CLASSES, {"note": "x"})
    loaded = DepthRefiner.from_file(path)
    assert loaded.classes == CLASSES and loaded.info["note"] == "x"
    with pytest.raises(ValueError, match="do not match"):
        DepthRefiner(net, ("car", "pedestrian"))
    with pytest.raises(ValueError, match="ground_z"):
        DepthRefiner(net, CLASSES, ground_z=float("nan"))

    means = {"car": (4.2, 1.8, 1.55), "pedestrian": (0.75, 0.6, 1.72), "cyclist": (1.7, 0.6, 1.7)}
    model = MonoNet(ModelConfig((8, 8, 8, 8), 8, 8))
    with pytest.raises(ValueError, match="refine_depth = True needs a depth refiner"):
        MonoDetector(model, CLASSES, means, 360.0, DetectorConfig(refine_depth=True))
    det = MonoDetector(model, CLASSES, means, 360.0)
    det.config = DetectorConfig(refine_depth=True)  # replaced after construction
    calib = kitti_p2_calib()
    with pytest.raises(ValueError, match="needs a depth refiner"):
        det.detect(np.zeros((375, 1242, 3), np.uint8), calib)
    swapped = DepthRefiner(RefineNet(), ("pedestrian", "car", "cyclist"))
    with pytest.raises(ValueError, match="differ from the detector's"):
        MonoDetector(model, CLASSES, means, 360.0, refiner=swapped)
    with pytest.raises(ValueError, match="refine_depth must be a bool"):
        DetectorConfig(refine_depth="yes")  # type: ignore[arg-type]


def test_training_samples_are_consistent_and_do_not_depend_on_workers() -> None:
    cfg = RefineTrainConfig(sim_frames=2, val_frames=1, hypotheses=2)
    one = make_samples(cfg, FRAMES, "train")
    two = make_samples(dataclasses.replace(cfg, workers=2), FRAMES, "train")
    for key, value in one.items():
        np.testing.assert_array_equal(value, two[key])
    n = len(one["cls"])
    assert n >= 4 and one["crops"].shape == (n, *CROP_SHAPE, 3)
    # the target is log(z / z_p) of the hypothesis the crop was cut at
    np.testing.assert_allclose(np.exp(one["log_zp"] + one["target"]), one["z"], rtol=1e-5)
    assert np.abs(one["target"]).max() <= cfg.wide_range + 1e-6
    val = make_samples(cfg, FRAMES, "val")
    assert not np.array_equal(val["z"][:4], one["z"][:4])  # another seed
    with pytest.raises(ValueError, match="split"):
        make_samples(cfg, FRAMES, "test")
    with pytest.raises(ValueError, match="depth_range"):
        RefineTrainConfig(depth_range=(5.0, 2.0))
    with pytest.raises(ValueError, match="hypotheses"):
        RefineTrainConfig(hypotheses=0)


def test_the_scene_generator_is_an_option_of_the_samples() -> None:
    """``scene: {hilly: 1}`` renders other frames, and the scene is part of the cache key."""
    from fusionmot.config import from_dict

    cfg = RefineTrainConfig(sim_frames=2, val_frames=1, hypotheses=1)
    hilly = from_dict(RefineTrainConfig, {"sim_frames": 2, "val_frames": 1, "hypotheses": 1,
                                          "scene": {"hilly": 1.0}})  # fmt: skip
    assert hilly.scene == {"hilly": 1.0}
    hills_frames = RenderedFrames.from_overrides(hilly.scene)
    assert hills_frames.scene == SceneGenConfig(hilly=1.0)
    assert '"hilly": 0.3' in cfg.sample_key("train", FRAMES.describe())
    assert '"hilly": 1.0' in hilly.sample_key("train", hills_frames.describe())
    flat, hills = make_samples(cfg, FRAMES, "train"), make_samples(hilly, hills_frames, "train")
    assert not (len(flat["z"]) == len(hills["z"]) and np.array_equal(flat["crops"], hills["crops"]))
    with pytest.raises(ValueError, match=r"RefineTrainConfig.scene: unknown key"):
        RenderedFrames.from_overrides({"hily": 1.0}, "RefineTrainConfig.scene")
    with pytest.raises(ValueError, match=r"RefineTrainConfig.scene must be a mapping"):
        RefineTrainConfig(scene=0.7)  # type: ignore[arg-type]


def test_true_ground_rows_change_only_the_row_heights_of_hilly_frames() -> None:
    frames = RenderedFrames(SceneGenConfig(hilly=1.0))
    cfg = RefineTrainConfig(sim_frames=3, val_frames=1, hypotheses=1, scene={"hilly": 1.0})
    true = dataclasses.replace(cfg, true_ground_rows=True)
    assert cfg.sample_key("train", frames.describe()) != true.sample_key("train",
                                                                         frames.describe())
    a, b = make_samples(cfg, frames, "train"), make_samples(true, frames, "train")
    np.testing.assert_array_equal(a["crops"], b["crops"])
    np.testing.assert_array_equal(a["target"], b["target"])
    assert np.abs(a["heights"] - b["heights"]).max() > 0.05  # the hills show in the rows
    with pytest.raises(ValueError, match="true_ground_rows must be true or false"):
        RefineTrainConfig(true_ground_rows=1)  # type: ignore[arg-type]


def test_training_writes_loadable_weights_and_resumes(tmp_path: Path) -> None:
    cfg = RefineTrainConfig(sim_frames=4, val_frames=2, epochs=2, batch_size=16, lr=1e-3)
    with pytest.raises(FileNotFoundError, match="--resume: no checkpoint"):
        train_refiner(cfg, tmp_path, FRAMES, resume=True, progress=False)
    rep = train_refiner(cfg, tmp_path, FRAMES, progress=False, command="test", max_steps=1)
    assert rep["epoch"] == 0 and (tmp_path / "best.pt").is_file()
    refiner = DepthRefiner.from_file(tmp_path / "best.pt")
    assert refiner.info["train_command"] == "test"
    with pytest.raises(ValueError, match=r"other values of \['lr'\]"):
        train_refiner(dataclasses.replace(cfg, lr=2e-3), tmp_path, FRAMES, resume=True,
                      progress=False)  # fmt: skip
    rep2 = train_refiner(dataclasses.replace(cfg, workers=2), tmp_path, FRAMES, resume=True,
                         progress=False)  # fmt: skip
    assert rep2["epoch"] == 1  # continued from the first epoch, with the cached samples
    assert rep2["samples"] == rep["samples"]
    assert DepthRefiner.from_file(tmp_path / "last.pt").classes == CLASSES
    ck = torch.load(tmp_path / "last.pt", map_location="cpu", weights_only=True)
    # the step count runs on over the resumed run: one step, then a whole epoch
    n_train = len(np.load(tmp_path / "samples_train.npz")["cls"])
    assert ck["step"] == 1 + n_train // cfg.batch_size
    assert ck["best"] == pytest.approx(min(rep["loss"], rep2["loss"]))


def test_resuming_a_checkpoint_written_before_a_config_field_existed(tmp_path: Path) -> None:
    """A field added later (here ``scene``) reads as its default in an older checkpoint."""
    import json

    cfg = RefineTrainConfig(sim_frames=2, val_frames=1, epochs=2, batch_size=8, hypotheses=1)
    train_refiner(cfg, tmp_path, FRAMES, progress=False, max_steps=1)
    ck = torch.load(tmp_path / "last.pt", map_location="cpu", weights_only=True)
    old = json.loads(ck["weights"]["train_config"])
    del old["scene"]
    ck["weights"]["train_config"] = json.dumps(old)
    torch.save(ck, tmp_path / "last.pt")
    assert train_refiner(cfg, tmp_path, FRAMES, resume=True, progress=False)["epoch"] == 1
    with pytest.raises(ValueError, match=r"other values of \['scene'\]"):
        train_refiner(dataclasses.replace(cfg, scene={"hilly": 0.9}), tmp_path,
                      RenderedFrames.from_overrides({"hilly": 0.9}), resume=True,
                      progress=False)  # fmt: skip


def test_the_cli_trains_and_records_its_own_command_line(tmp_path: Path) -> None:
    from fusionmot.cli import main

    (tmp_path / "c.yaml").write_text("batch_size: 16\nhypotheses: 2\n")
    argv = ["-v", "train-refiner", "--out", str(tmp_path / "r"), "--config",
            str(tmp_path / "c.yaml"), "--sim-frames", "3", "--val-frames", "1", "--epochs", "1",
            "--no-progress"]  # fmt: skip
    assert main(argv) == 0
    info = DepthRefiner.from_file(tmp_path / "r" / "best.pt").info
    assert info["train_command"] == "fusionmot " + " ".join(argv)
    assert '"batch_size": 16' in info["train_config"]
    (tmp_path / "bad.yaml").write_text("batch_size: 16\nnot_a_field: 1\n")
    assert main(["train-refiner", "--out", str(tmp_path / "x"), "--config",
                 str(tmp_path / "bad.yaml")]) != 0  # fmt: skip


@pytest.mark.skipif(not REFINER_PATH.is_file(), reason="shipped refiner weights not built yet")
def test_shipped_refiner_reduces_the_depth_error_of_far_objects() -> None:
    """On held-out renders, the first stage's depth of the cars 20-45 m away (matched by
    direction) against the refined depth."""
    calib = kitti_p2_calib()
    det = MonoDetector.pretrained()
    refiner = DepthRefiner.pretrained()
    before, after = [], []
    for i in range(12):
        image, labels, _ = render_sample(calib, np.random.default_rng([1000, i]))
        dec = det.detect_camera(image, calib)
        ref = refiner.refine(dec, image, calib)
        for lab in labels:
            z = lab.centre[2]
            if lab.cls != "car" or lab.occluded > 1 or not 20 <= z <= 45 or len(dec) == 0:
                continue
            bearing = np.arctan2(dec.centre[:, 0], dec.centre[:, 2])
            k = int(np.argmin(np.abs(bearing - math.atan2(lab.centre[0], z))))
            if abs(dec.centre[k, 2] - z) < 8:
                before.append(abs(dec.centre[k, 2] / z - 1))
                after.append(abs(ref.centre[k, 2] / z - 1))
    assert len(before) >= 15
    assert np.median(after) < 0.75 * np.median(before), (np.median(before), np.median(after))


@pytest.mark.skipif(not REFINER_PATH.is_file(), reason="shipped refiner weights not built yet")
def test_the_ground_refiner_places_cars_on_hills_better_given_the_ground(
    caplog: pytest.LogCaptureFixture,
) -> None:
    """Held-out hilly renders, cars 20-45 m away on ground >= 0.2 m off the ego's plane: the
    refiner trained on true-ground rows, given the true ground, against the default one on a
    flat ground (what a camera alone has)."""
    import logging

    calib = kitti_p2_calib()
    flat = MonoDetector.pretrained(DetectorConfig(refine_depth=True))
    grounded = MonoDetector.pretrained(DetectorConfig(refine_depth=True), ground_rows=True)
    assert grounded.refiner is not None and grounded.refiner.trained_on_ground
    assert flat.refiner is not None and not flat.refiner.trained_on_ground
    err_flat, err_ground = [], []
    for i in range(60):
        image, labels, world = render_sample(calib, np.random.default_rng([1000, i]))
        cars = [lab for lab in labels if lab.cls == "car" and lab.occluded <= 1
                and 20 <= lab.centre[2] <= 45]  # fmt: skip
        ego = [calib.cam_to_ego(np.array([lab.centre]))[0] for lab in cars]
        hill = [(lab, e) for lab, e in zip(cars, ego, strict=True)
                if abs(float(world.ground.height(e[0], e[1]))) >= 0.2]  # fmt: skip
        if not hill:
            continue
        a = flat.detect_camera(image, calib)
        b = grounded.detect_camera(image, calib, ground=world.ground.height)
        for lab, _ in hill:
            bearing = math.atan2(lab.centre[0], lab.centre[2])
            for dec, out in ((a, err_flat), (b, err_ground)):
                if len(dec):
                    k = int(np.argmin(np.abs(np.arctan2(dec.centre[:, 0], dec.centre[:, 2])
                                             - bearing)))  # fmt: skip
                    out.append(abs(dec.centre[k, 2] / lab.centre[2] - 1))
    assert len(err_flat) >= 8
    assert np.median(err_ground) < 0.5 * np.median(err_flat), (
        len(err_flat), np.median(err_flat), np.median(err_ground))
    with caplog.at_level(logging.WARNING, logger="fusionmot.camera.refine"):
        grounded.detect(image, calib)
        grounded.detect(image, calib)
    assert sum("trained on row heights above the true ground" in r.message
               for r in caplog.records) == 1  # fmt: skip
