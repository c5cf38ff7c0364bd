"""A short end-to-end ``fusionmot demo`` run (noise camera, few frames)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from fusionmot.apps.demo import DemoConfig, run_demo
from fusionmot.cli import main


@pytest.mark.slow
def test_short_demo_writes_the_report(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "demo"
    rc = main(["demo", "--camera", "noise", "--frames", "12", "--out", str(out),
               "--lidar-sensor", "RS-M1x2-fast", "--no-progress"])
    assert rc == 0
    printed = capsys.readouterr().out
    assert "Table II" in printed and "Table III" in printed
    for name in ("tables.md", "metrics.json", "bev.gif", "errors_fused.png", "bev_lidar.png"):
        assert (out / name).stat().st_size > 0, name
    m = json.loads((out / "metrics.json").read_text())
    assert m["scenario"] == "urban" and m["seed"] == 0 and m["camera"] == "noise"
    assert set(m["modes"]) == {"fused", "camera", "lidar"}
    agents = m["modes"]["fused"]["agents"]
    assert set(agents) == {"car_1", "car_2", "car_3", "cyclist_1", "pedestrian_1",
                           "pedestrian_2", "pedestrian_3"}
    a = agents["car_1"]
    assert a["class"] == "car"
    for block in ("rmse", "mae", "maae"):
        assert set(a[block]) == {"pos", "psi_deg", "v", "omega_deg"}
    assert isinstance(a["id_switches"], int)
    assert a["coverage"] is None or 0.0 <= a["coverage"] <= 1.0


@pytest.mark.slow
def test_demo_is_deterministic(tmp_path: Path) -> None:
    kw = dict(camera="noise", frames=8, lidar_sensor="RS-M1x2-fast", gif=False, progress=False)
    a = run_demo(out=tmp_path / "a", **kw).metrics
    b = run_demo(out=tmp_path / "b", **kw).metrics
    assert a == b


def test_demo_config_and_arguments_are_validated(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="lidar_sensor"):
        DemoConfig(lidar_sensor="VLP-1")
    with pytest.raises(ValueError, match="camera"):
        run_demo(camera="thermal", out=tmp_path)
    with pytest.raises(ValueError, match="unknown scenario"):
        run_demo(scenario="mars", out=tmp_path)
    bad = tmp_path / "bad.yaml"
    bad.write_text("scenario: {name: x}\nweather: {rain: 1}\n")
    with pytest.raises(ValueError, match="weather"):
        run_demo(scenario=bad, out=tmp_path)
    with pytest.raises(ValueError, match="unknown class 'truck'"):
        DemoConfig(cnn_sigma_scale={"truck": (1.0, 1.0)})
    with pytest.raises(ValueError, match="demo.cnn_flip_test must be a bool, got 'yes'"):
        DemoConfig(cnn_flip_test="yes")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="demo.cnn_refine_depth must be a bool, got 1"):
        DemoConfig(cnn_refine_depth=1)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="demo.cnn_lidar_ground must be a bool, got 'yes'"):
        DemoConfig(cnn_refine_depth=True, cnn_lidar_ground="yes")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="demo.cnn_lidar_ground needs demo.cnn_refine_depth"):
        DemoConfig(cnn_lidar_ground=True)


def test_cnn_flip_test_and_refine_depth_reach_the_detector() -> None:
    pytest.importorskip("torch")
    from fusionmot.apps.demo import _make_camera_detector
    from fusionmot.camera.detector import WEIGHTS_PATH

    if not WEIGHTS_PATH.is_file():
        pytest.skip("shipped detector weights not built")

    for flip, refine in ((False, False), (True, False), (False, True)):
        det, kind = _make_camera_detector("cnn", flip, refine)
        assert kind == "cnn" and det.config.flip_test is flip
        assert det.config.refine_depth is refine and det.refiner is not None
    assert _make_camera_detector("noise", True) == (None, "noise")
    det, _ = _make_camera_detector("cnn", False, True, ground_rows=True)
    assert det.refiner.trained_on_ground and det.config.refine_depth


def _slope_with_lidar_ground(tmp_path: Path) -> Path:
    from fusionmot.sim.scenario import scenario_path

    path = tmp_path / "slope_lidar_ground.yaml"
    path.write_text(scenario_path("slope").read_text()
                    + "demo:\n  cnn_refine_depth: true\n  cnn_lidar_ground: true\n")
    return path


def test_cnn_lidar_ground_hands_the_detector_the_scanned_slope(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """With ``demo.cnn_lidar_ground`` the CNN gets each frame's LiDAR ground: on the slope
    scenario (flat to x = 20 m, then a 6 % grade and a 2 % cross slope) it is the map's
    ground in the ego frame, not the flat plane."""
    import numpy as np

    import fusionmot.apps.demo as demo

    grounds: list = []

    class Recorder:
        def detect(self, image, calib, ground=None):  # noqa: ANN001, ANN202
            grounds.append(ground)
            return []

    monkeypatch.setattr(demo, "_make_camera_detector", lambda *a, **k: (Recorder(), "cnn"))
    sensors = demo.DemoSensors(_slope_with_lidar_ground(tmp_path), camera="cnn",
                               lidar_sensor="RS-M1x2-fast")
    frames = list(sensors.frames(2))
    assert len(grounds) == 2 and all(g is not None for g in grounds)
    x, y = np.array([10.0, 30.0, 40.0, 40.0]), np.array([0.0, 0.0, -2.0, 3.0])
    for ground, sf in zip(grounds, frames, strict=True):
        truth = sf.frame.world.ground.height(x, y)
        assert truth[2] > 1.0  # the grade: 1.2 m above the ego's plane at 40 m
        np.testing.assert_allclose(ground(x, y), truth, atol=0.05)
    with pytest.raises(ValueError, match="cnn_lidar_ground needs the LiDAR processor"):
        demo.DemoSensors(_slope_with_lidar_ground(tmp_path), camera="cnn", lidar_seg="labels")


def test_cnn_sigma_scale_is_applied_per_class() -> None:
    import numpy as np

    from fusionmot.apps.demo import _scale_covariance
    from fusionmot.types import CameraMeasurement

    C = np.array([[0.5, 0.1, 0.0], [0.1, 0.2, 0.0], [0.0, 0.0, 0.04]])
    car = CameraMeasurement(10.0, 1.0, 0.0, "car", 0.9, covariance=C)
    ped = CameraMeasurement(8.0, -1.0, 0.0, "pedestrian", 0.9, covariance=C)
    out = _scale_covariance([car, ped], {"car": (2.0, 3.0)})
    # position std x2 (variances x4, cross terms too), heading std x3 (variance x9)
    expected = C * np.array([[4.0, 4.0, 6.0], [4.0, 4.0, 6.0], [6.0, 6.0, 9.0]])
    np.testing.assert_allclose(out[0].covariance, expected)
    np.testing.assert_array_equal(out[1].covariance, C)  # class not listed: unchanged


@pytest.mark.slow
def test_replayed_sensor_frames_reproduce_the_demo(tmp_path: Path) -> None:
    """``DemoSensors`` yields exactly the demo's measurements: replaying them through a fused
    tracker gives the demo's fused metrics (what ``benchmarks/tracker_replay.py`` relies on)."""
    from fusionmot import Tracker
    from fusionmot.apps.demo import DemoSensors
    from fusionmot.eval.state import StateEvaluator

    res = run_demo(camera="noise", frames=15, lidar_sensor="RS-M1x2-fast", gif=False,
                   progress=False, out=tmp_path / "demo")
    sensors = DemoSensors(camera="noise", lidar_sensor="RS-M1x2-fast")
    tracker = Tracker(sensors.tracker_config)
    ev = StateEvaluator(gate=sensors.demo_config.match_gate)
    for sf in sensors.frames(15):
        ev.add_frame(sf.frame.t, sf.frame.truth,
                     tracker.step(sf.frame.t, sf.frame.ego, lidar=sf.lidar, camera=sf.camera),
                     sf.visible)
    assert ev.result().to_dict() == res.results["fused"].to_dict()
    assert set(sensors.timings) == {"lidar_sim", "lidar_proc", "camera"}


def test_tracker_replay_overrides_and_seeds() -> None:
    import importlib.util

    path = Path(__file__).resolve().parents[2] / "benchmarks" / "tracker_replay.py"
    spec = importlib.util.spec_from_file_location("tracker_replay", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert mod.parse_seeds("0-2,5") == [0, 1, 2, 5]
    base = {"lidar_origin": [1.0, 0.0], "per_class": {"car": {"confirm_hits": 3}}}
    out = mod.apply_overrides(base, "per_class.car.lidar_axis_sigma=0.02, class_mismatch_cost=7")
    assert out == {"lidar_origin": [1.0, 0.0], "class_mismatch_cost": 7,
                   "per_class": {"car": {"confirm_hits": 3, "lidar_axis_sigma": 0.02}}}
    assert base["per_class"]["car"] == {"confirm_hits": 3}  # the input is not modified
    with pytest.raises(ValueError, match="not key=value"):
        mod.apply_overrides(base, "class_mismatch_cost")
    with pytest.raises(ValueError, match="is not a mapping"):
        mod.apply_overrides(base, "lidar_origin.x=1")


def test_bev_labels_skip_short_tracks_and_crowded_places() -> None:
    """``plot_bev_tracks`` writes an id once per track: not for short tracks, not within
    ``label_spacing`` of a longer-lived track's label, and at the last position in view."""
    import numpy as np

    from fusionmot.viz import _label_positions

    nan = np.full((30, 2), np.nan)
    long_a = nan.copy()
    long_a[:25] = np.column_stack([np.arange(25.0), np.zeros(25)])  # ends at (24, 0)
    long_b = nan.copy()
    long_b[:22] = np.column_stack([np.arange(22.0) + 4.0, np.ones(22)])  # ends at (25, 1)
    short = nan.copy()
    short[:5] = [[50.0, 50.0]] * 5
    far = nan.copy()
    far[:21] = np.column_stack([np.arange(21.0), np.full(21, 40.0)])  # ends at (20, 40)
    paths = {1: long_a, 2: long_b, 3: short, 4: far}
    placed = dict(_label_positions(paths, min_frames=20, spacing=8.0))
    assert sorted(placed) == [1, 4]  # 2 is 1.4 m from 1's label, 3 lived 5 frames
    np.testing.assert_array_equal(placed[1], [24.0, 0.0])
    assert sorted(dict(_label_positions(paths, min_frames=20, spacing=1.0))) == [1, 2, 4]
    assert sorted(dict(_label_positions(paths, min_frames=5, spacing=1.0))) == [1, 2, 3, 4]
    view = (np.array([-1.0, -1.0]), np.array([10.0, 45.0]))  # x <= 10: last in view
    placed = dict(_label_positions(paths, min_frames=20, spacing=8.0, view=view))
    np.testing.assert_array_equal(placed[1], [10.0, 0.0])
    np.testing.assert_array_equal(placed[4], [10.0, 40.0])


def test_bev_gif_has_its_docstring_and_a_legend(tmp_path: Path) -> None:
    import imageio.v2 as imageio
    import numpy as np

    from fusionmot.viz import BevFrame, animate_bev

    assert animate_bev.__doc__.startswith("Write an animated GIF")
    frame = BevFrame(t=0.0, points=np.zeros((0, 3)), clusters=np.zeros((0, 2)),
                     tracks=[(1, 20.0, 0.0, 0.0, 5.0, 4.0, 1.8, "car")])
    path = animate_bev([frame], tmp_path / "a.gif", size_px=400)
    image = np.asarray(imageio.mimread(path)[0])[..., :3]
    assert image.shape[:2] == (450, 400)  # 50 px of legend below the view
    legend = image[-40:]
    assert (legend.min(axis=-1) < 100).mean() > 0.01  # dark text and marks in the legend rows
