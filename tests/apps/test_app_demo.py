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
