"""The ONNX Runtime backend of MonoDetector: the same detections as eager torch, the file
cache, and its errors.

Tolerances: ONNX Runtime's float32 convolutions sum in another order than torch's (blocked
NCHWc kernels), so the raw outputs differ by float32 rounding: measured at most 1.1e-5 on
outputs of magnitude up to about 10 (1e-6 relative), which moved the detections by at most
2.3e-5 m and their scores by 6e-7 on the real KITTI frames. The test allows 1e-3 m, 1e-4 rad
and 1e-4 in score, 40 times those differences and still about 100 times below the
detector's own errors (median 0.12 m at 0-10 m on the held-out renders); the classes and the
number of detections must be equal.
"""

from __future__ import annotations

import functools
import math
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from fusionmot.camera import DetectorConfig, MonoDetector
from fusionmot.camera.detector import WEIGHTS_PATH
from fusionmot.camera.model import MonoNet
from fusionmot.camera.preprocess import prepare_image
from fusionmot.camera.targets import ray_channels
from fusionmot.sim.scenes import render_sample, training_calib

ort = pytest.importorskip("onnxruntime", reason="the onnx extra (onnxruntime) is not installed")
pytest.importorskip("onnxscript", reason="the onnx extra (onnxscript, for the export) is missing")

from fusionmot.camera import onnx_backend  # noqa: E402

pytestmark = pytest.mark.skipif(not WEIGHTS_PATH.is_file(), reason="shipped weights not built")


@pytest.fixture(scope="module")
def shipped_onnx(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The shipped network exported once (MonoDetector.export_onnx) for the whole module."""
    path = tmp_path_factory.mktemp("export") / "mono.onnx"
    assert MonoDetector.pretrained().export_onnx(path) == path
    return path


@pytest.fixture()
def cache(shipped_onnx: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A fresh cache folder (FUSIONMOT_CACHE_DIR) holding the shipped network's file under
    the name cached_onnx looks for."""
    monkeypatch.setenv("FUSIONMOT_CACHE_DIR", str(tmp_path / "cache"))
    folder = onnx_backend.cache_dir()
    assert folder == tmp_path / "cache" / "onnx"
    folder.mkdir(parents=True)
    key = onnx_backend.model_key(MonoDetector.pretrained().model)
    shutil.copy(shipped_onnx, folder / f"mononet-{key[:24]}.onnx")
    return folder


@functools.lru_cache(maxsize=1)
def _frames() -> list[tuple[np.ndarray, object]]:
    calib = training_calib()
    return [(render_sample(calib, np.random.default_rng([77, i]))[0], calib) for i in range(3)]


@pytest.mark.parametrize("flip", [False, True])
def test_onnx_backend_detects_what_eager_torch_detects(cache: Path, flip: bool) -> None:
    ref_det = MonoDetector.pretrained(DetectorConfig(flip_test=flip))
    det = MonoDetector.pretrained(DetectorConfig(flip_test=flip, backend="onnx"))
    assert isinstance(det._net, onnx_backend.OnnxNet)
    n_total = 0
    for image, calib in _frames():
        ref, got = ref_det.detect(image, calib), det.detect(image, calib)
        assert len(got) == len(ref)
        n_total += len(ref)
        for a, b in zip(ref, got, strict=True):  # decode orders by score; ties are not met
            assert b.cls == a.cls
            assert math.hypot(b.x - a.x, b.y - a.y) < 1e-3
            assert abs(b.z - a.z) < 1e-3
            assert abs(math.remainder(b.psi - a.psi, 2 * math.pi)) < 1e-4
            assert b.score == pytest.approx(a.score, abs=1e-4)
            np.testing.assert_allclose(b.dims, a.dims, rtol=1e-4)
            np.testing.assert_allclose(b.covariance, a.covariance, rtol=1e-3, atol=1e-8)
    assert n_total >= 10  # the renders hold objects: the comparison is not vacuous


def test_exported_file_runs_other_input_sizes_and_batches(shipped_onnx: Path) -> None:
    """One file for every camera: a 416 x 128 input (not the export's example) in a batch
    of two gives torch's raw outputs to float32 rounding."""
    det = MonoDetector.pretrained()
    calib = training_calib()
    image = render_sample(calib, np.random.default_rng([77, 0]))[0]
    chw, P = prepare_image(image, calib.P, float(calib.P[0, 0]) / 3)
    assert chw.shape[1:] == (128, 416)
    hwc = chw.transpose(1, 2, 0)
    batch = np.stack([hwc, hwc[:, ::-1]])
    rays = np.stack([ray_channels(P, 32, 104)] * 2)
    got = onnx_backend.OnnxNet(shipped_onnx, threads=1)(batch, rays)
    with torch.inference_mode():
        ref = det._net(torch.from_numpy(batch.copy()).permute(0, 3, 1, 2), torch.from_numpy(rays))
    assert got.shape == ref.shape == (2, det.model.layout.total, 32, 104)
    np.testing.assert_allclose(got.numpy(), ref.numpy(), atol=2e-4, rtol=1e-4)


def test_cache_is_found_again_and_keyed_by_the_weights(
    cache: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    calls: list[Path] = []
    real_export = onnx_backend.export_onnx

    def counting_export(model: MonoNet, path: str | Path) -> Path:
        calls.append(Path(path))
        return real_export(model, path)

    monkeypatch.setattr(onnx_backend, "export_onnx", counting_export)
    det = MonoDetector.pretrained(DetectorConfig(backend="onnx"))
    assert calls == []  # found in the cache
    assert det._net.path.parent == cache
    # a replaced config switches the network (and back)
    det.config = DetectorConfig()
    image, calib = _frames()[0]
    det.detect(image, calib)
    assert isinstance(det._net, MonoNet)
    det.config = DetectorConfig(backend="onnx")
    det.detect(image, calib)
    assert isinstance(det._net, onnx_backend.OnnxNet) and calls == []
    # the key is the same for the same weights and follows every one of them
    model = MonoDetector.pretrained().model
    key = onnx_backend.model_key(model)
    assert key == onnx_backend.model_key(MonoDetector.pretrained().model)
    with torch.no_grad():
        model.out.bias[0] += 1e-6
    assert onnx_backend.model_key(model) != key


def test_an_unreadable_cached_file_is_exported_again(
    cache: Path, shipped_onnx: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    (path,) = cache.glob("mononet-*.onnx")
    path.write_bytes(b"not an onnx file")
    calls: list[Path] = []

    def fake_export(model: MonoNet, out: str | Path) -> Path:  # the real one takes seconds
        calls.append(Path(out))
        shutil.copy(shipped_onnx, out)
        return Path(out)

    monkeypatch.setattr(onnx_backend, "export_onnx", fake_export)
    det = MonoDetector.pretrained(DetectorConfig(backend="onnx"))
    assert calls == [path]
    assert det.detect(*_frames()[0])  # and it runs
    # a missing file is exported into the cache
    path.unlink()
    MonoDetector.pretrained(DetectorConfig(backend="onnx"))
    assert calls == [path, path] and path.is_file()


def test_backend_config_errors_and_missing_onnxruntime(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    with pytest.raises(ValueError, match=r"backend must be one of \['torch', 'onnx'\], got 'trt'"):
        DetectorConfig(backend="trt")
    with pytest.raises(ValueError, match="'onnx' runs the network in float32 only"):
        DetectorConfig(backend="onnx", precision="bfloat16")
    with pytest.raises(ValueError, match="threads must be a positive int"):
        onnx_backend.OnnxNet("unused.onnx", threads=0)
    monkeypatch.setitem(sys.modules, "onnxruntime", None)  # as if not installed
    with pytest.raises(ImportError, match=r"needs onnxruntime: pip install 'fusionmot\[onnx\]'"):
        MonoDetector.pretrained(DetectorConfig(backend="onnx"))
    # the default backend does not need it
    assert MonoDetector.pretrained().config.backend == "torch"
