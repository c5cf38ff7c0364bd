"""``fusionmot demo --async``: the same pipeline as ``fusionmot sim-bag`` + ``fusionmot track``,
reported next to the synchronous run; ``--mcap`` / ``--rerun`` outputs."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from fusionmot.apps.demo import DemoSensors, run_demo
from fusionmot.cli import main
from fusionmot.eval.state import QUANTITIES
from fusionmot.sim.scenario import scenario_path

FAST = "RS-M1x2-fast"


def read_mcap(path: Path) -> tuple[dict[str, str], dict[str, int]]:
    """Schema name and message count per topic of an MCAP file."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    schemas = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
    counts = {c.topic: summary.statistics.channel_message_counts.get(c.id, 0)
              for c in summary.channels.values()}
    return schemas, counts


def rrd_rows(path: Path) -> dict[str, int]:
    """Rows per entity of the non-static chunks of a rerun file."""
    rr = pytest.importorskip("rerun")
    rows: dict[str, int] = {}
    for chunk in rr.chunk.RrdReader(path).stream():
        if not chunk.is_static:
            rows[chunk.entity_path] = rows.get(chunk.entity_path, 0) + chunk.num_rows
    return rows


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory):
    """A 3 s ``demo --async --camera noise`` through the CLI, with --mcap and --rerun."""
    out = tmp_path_factory.mktemp("demo_async") / "demo"
    argv = ["demo", "--async", "--camera", "noise", "--seed", "0", "--frames", "31",
            "--lidar-sensor", FAST, "--out", str(out), "--no-gif", "--no-progress", "--mcap",
            "--rerun"]
    return out, argv


@pytest.mark.slow
def test_demo_async_is_sim_bag_and_track(demo_run, tmp_path, capsys) -> None:
    """Table II of ``demo --async --camera noise`` equals that of ``sim-bag`` (detections) and
    ``track --truth`` on the same seed, cell by cell."""
    pytest.importorskip("rosbags")
    from fusionmot.apps.sim_bag import simulate_bag
    from fusionmot.apps.track import run_track

    out, argv = demo_run
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "Table II (fused, async" in printed and "fused async" in printed
    assert "fused position RMSE sync -> async" in printed
    metrics = json.loads((out / "metrics.json").read_text())
    demo = metrics["async"]["modes"]["fused"]["agents"]
    bag = simulate_bag(tmp_path / "drive.mcap", duration=3.0, seed=0, lidar_sensor=FAST)
    track = run_track(bag.path, tmp_path / "track", config=bag.config, truth=bag.truth)
    ref = json.loads((tmp_path / "track" / "metrics.json").read_text())["fused"]["agents"]
    assert set(demo) == set(ref)
    matched = 0
    for name, a in ref.items():
        b = demo[name]
        assert (a["frames_matched"], a["track_ids"]) == (b["frames_matched"], b["track_ids"])
        matched += a["frames_matched"]
        for block in ("rmse", "mae", "maae"):
            for q in QUANTITIES:
                x, y = a[block][q], b[block][q]
                assert (x is None) == (y is None), (name, block, q)
                if x is not None:
                    assert y == pytest.approx(x, rel=0.05, abs=1e-6), (name, block, q)
    assert matched >= 40  # car_1, car_2 and pedestrian_3 are tracked in these 3 s
    stats = metrics["async"]["stats"]["fused"]
    assert stats["processed"] == track.summary["processed"] == {"lidar": 31, "camera": 45}
    assert stats["cross_births"] == track.summary["cross_births"] > 0


@pytest.mark.slow
def test_demo_async_report_and_viewer_files(demo_run) -> None:
    out, argv = demo_run
    if not (out / "metrics.json").is_file():
        assert main(argv) == 0
    m = json.loads((out / "metrics.json").read_text())
    a = m["async"]
    assert set(m["modes"]) == set(a["modes"]) == {"fused", "camera", "lidar"}
    assert a["timing"]["camera"]["rate"] == 15.0 and a["stream"]["max_delay"] == 0.2
    assert a["stamps"] == 31 and a["missed_outputs"] == {"fused": 0, "camera": 0, "lidar": 0}
    assert a["stats"]["camera"]["ignored"] == {"lidar": 31, "camera": 0}
    comp = a["comparison"]
    sync_pos = m["modes"]["fused"]["summary"]["rmse"]["pos"]
    assert comp["fused_pos_rmse"]["sync"]["pooled"] == pytest.approx(sync_pos, abs=1e-6)
    assert comp["fused_pos_rmse_ratio"]["pooled"] == pytest.approx(
        a["modes"]["fused"]["summary"]["rmse"]["pos"] / sync_pos, rel=1e-4)
    assert set(comp["async_fused_beats"]) == {"camera", "lidar"}
    # LiDAR-only: the same scans at the same stamps, so the same figures as synchronous
    for q in QUANTITIES:
        assert a["modes"]["lidar"]["summary"]["rmse"][q] == pytest.approx(
            m["modes"]["lidar"]["summary"]["rmse"][q], rel=1e-6)
    md = (out / "tables.md").read_text()
    assert "# Asynchronous run" in md and "| fused sync | fused async |" in md
    assert (out / "errors_async_fused.png").stat().st_size > 0
    # the viewers' files: one frame per LiDAR stamp, sync and async
    for name in ("tracks.mcap", "tracks_async.mcap"):
        schemas, counts = read_mcap(out / name)
        assert schemas == {
            "/fusionmot/tracks": "foxglove.SceneUpdate",
            "/fusionmot/points": "foxglove.PointCloud",
            "/fusionmot/clusters": "foxglove.SceneUpdate",
            "/fusionmot/cluster_points": "foxglove.PointCloud",
            "/fusionmot/detections": "foxglove.SceneUpdate", "/tf": "foxglove.FrameTransform"}
        n_det = 31 if name == "tracks.mcap" else 30  # async: no camera frame before t = 0
        assert counts == {"/fusionmot/tracks": 31, "/fusionmot/points": 31,
                          "/fusionmot/clusters": 31, "/fusionmot/cluster_points": 31,
                          "/fusionmot/detections": n_det, "/tf": 31}, name
    for name in ("run.rrd", "run_async.rrd"):
        rows = rrd_rows(out / name)
        assert rows["/world/points"] == 31 and rows["/world/tracks"] == 31, name
        assert rows["/world/clusters"] == 31


def _scenario_with(tmp_path: Path, extra: str, scene: str = "urban") -> Path:
    path = tmp_path / f"{scene}_more.yaml"
    path.write_text(scenario_path(scene).read_text() + extra)
    return path


@pytest.mark.slow
def test_a_timing_section_runs_the_scenario_asynchronously(tmp_path) -> None:
    path = _scenario_with(tmp_path, "timing:\n  lidar: {rate: 5.0}\n  camera: {rate: 5.0, "
                          "phase: 0.1}\nstream: {max_delay: 0.15}\n")
    res = run_demo(scenario=path, camera="noise", frames=11, lidar_sensor=FAST, gif=False,
                   progress=False, out=tmp_path / "out")
    a = res.metrics["async"]
    assert a["timing"]["lidar"]["rate"] == 5.0 and a["stream"]["max_delay"] == 0.15
    assert a["stamps"] == 6  # 0, 0.2, ..., 1.0 s
    assert a["stats"]["fused"]["processed"] == {"lidar": 6, "camera": 5}
    assert res.async_run.stats["fused"].synchronous == 0
    assert math.isfinite(res.async_run.results["fused"].agents["car_1"].stats["pos"].rmse)


def test_async_options_are_checked(tmp_path, monkeypatch) -> None:
    import fusionmot.apps.demo as demo

    bad = _scenario_with(tmp_path, "timing:\n  lidar: {rate: -1.0}\n")
    with pytest.raises(ValueError, match="rate"):
        run_demo(scenario=bad, camera="noise", frames=3, out=tmp_path / "a")
    no_section = tmp_path / "t.yaml"
    no_section.write_text("lidar: {rate: 5.0}\n")
    with pytest.raises(ValueError, match="no timing: section"):
        run_demo(camera="noise", frames=3, timing=no_section, out=tmp_path / "b")
    bad.write_text("scenario: {name: x}\nstreams: {}\n")
    with pytest.raises(ValueError, match="streams"):
        run_demo(scenario=bad, out=tmp_path / "c")

    class Recorder:
        def detect(self, image, calib, ground=None):  # noqa: ANN001, ANN202
            return []

    monkeypatch.setattr(demo, "_make_camera_detector", lambda *a, **k: (Recorder(), "cnn"))
    ground = _scenario_with(tmp_path, "demo:\n  cnn_refine_depth: true\n  cnn_lidar_ground: "
                            "true\n", scene="slope")
    with pytest.raises(ValueError, match="cnn_lidar_ground .* same instant"):
        run_demo(scenario=ground, asynchronous=True, frames=3, out=tmp_path / "d")
    with pytest.raises(ValueError, match="same instant"):
        next(DemoSensors(ground, lidar_sensor=FAST).stream(None, 3))


@pytest.mark.slow
def test_rerun_file_holds_the_rendered_images(tmp_path, monkeypatch) -> None:
    """CNN camera (a stand-in detector that finds nothing): ``run.rrd`` has the image the
    detector saw at every frame, ``run_async.rrd`` the latest image before each output."""
    import fusionmot.apps.demo as demo

    seen = []

    class Recorder:
        def detect(self, image, calib, ground=None):  # noqa: ANN001, ANN202
            seen.append(image.shape)
            return []

    monkeypatch.setattr(demo, "_make_camera_detector", lambda *a, **k: (Recorder(), "cnn"))
    res = run_demo(camera="cnn", frames=5, lidar_sensor=FAST, asynchronous=True, rerun=True,
                   gif=False, progress=False, out=tmp_path / "out")
    assert res.files == [tmp_path / "out" / "run.rrd", tmp_path / "out" / "run_async.rrd"]
    assert len(seen) == 5 + 6  # 5 frames; camera stamps 0.013 + k / 15 <= 0.4 s, k = 0..5
    sync, asyn = rrd_rows(res.files[0]), rrd_rows(res.files[1])
    assert sync["/camera/image"] == 5 and sync["/camera/image/tracks"] == 5
    assert asyn["/camera/image"] == 4  # outputs at 0.1 ... 0.4 s follow a camera frame
    assert sync["/world/tracks"] == asyn["/world/tracks"] == 5
