"""``fusionmot track`` on simulated recordings: ROS 1 and ROS 2 agree, outputs read back,
accuracy against the simulator's truth, and bad input named."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rosbags")

from fusionmot.apps.sim_bag import TOPICS, simulate_bag  # noqa: E402
from fusionmot.apps.track import load_track_config, run_track  # noqa: E402
from fusionmot.cli import main  # noqa: E402
from fusionmot.eval.stream import read_tracks_jsonl, read_truth_jsonl  # noqa: E402

FAST = "RS-M1x2-fast"
DURATION = 3.0


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    """The same simulated drive as a ROS 1 bag and a ROS 2 bag folder (mcap storage)."""
    root = tmp_path_factory.mktemp("track")
    ros1 = simulate_bag(root / "drive", ros1=True, duration=DURATION, seed=0, lidar_sensor=FAST)
    ros2 = simulate_bag(root / "drive2", duration=DURATION, seed=0, lidar_sensor=FAST)
    return ros1, ros2


@pytest.fixture(scope="module")
def tracked(bags, tmp_path_factory):
    root = tmp_path_factory.mktemp("tracked")
    out = {}
    for name, bag in zip(("ros1", "ros2"), bags, strict=True):
        out[name] = run_track(bag.path, root / name, config=bag.config, mcap=True, rerun=True,
                              truth=bag.truth)
    return out


def test_ros1_and_ros2_give_identical_tracks(bags, tracked) -> None:
    assert bags[0].format == "ros1" and bags[1].format == "ros2-mcap"
    a = (tracked["ros1"].out / "tracks.jsonl").read_text()
    b = (tracked["ros2"].out / "tracks.jsonl").read_text()
    assert a == b
    records = [json.loads(line) for line in a.splitlines()]
    assert len({r["id"] for r in records}) >= 2
    assert all("x_odom" in r and "y_odom" in r for r in records)
    s1, s2 = tracked["ros1"].summary, tracked["ros2"].summary
    assert s1["messages"] == s2["messages"] == {TOPICS["detections"]: 45, TOPICS["lidar"]: 31,
                                                TOPICS["odom"]: 151}
    assert s1["outputs"] == 31 and s1["processed"] == {"lidar": 31, "camera": 45}
    assert s1["dropped"] == {}
    assert set(s1["ms_per_frame"]) == {"decode:detections", "decode:lidar", "decode:odom",
                                       "lidar", "camera", "tracker", "output"}


def test_tracks_against_the_truth(bags, tracked) -> None:
    """Output at every LiDAR stamp; the tracks sit on the agents, in the ego and odom frames."""
    res = tracked["ros2"]
    header, truth = read_truth_jsonl(bags[1].truth)
    outputs = read_tracks_jsonl(res.out / "tracks.jsonl")
    assert set(outputs) <= {s.t for s in truth}
    car = res.table2.agents["car_1"]
    assert car.frames_matched >= 20
    assert car.stats["pos"].rmse < 0.3 and car.stats["v"].rmse < 1.0
    metrics = json.loads((res.out / "metrics.json").read_text())
    assert metrics["fused"]["agents"]["car_1"]["rmse"]["pos"] == pytest.approx(
        car.stats["pos"].rmse, abs=1e-6)
    assert "| car_1 |" in (res.out / "tables.md").read_text()
    # x_odom, y_odom: the odometry frame is the simulator's map (the ego starts at its origin)
    records = [json.loads(line) for line in (res.out / "tracks.jsonl").read_text().splitlines()]
    truth_map = {}
    for line in bags[1].truth.read_text().splitlines()[1:]:
        rec = json.loads(line)
        truth_map[round(rec["t"], 6)] = [(a["map_x"], a["map_y"]) for a in rec["agents"]]
    for r in records:
        near = min(math.hypot(r["x_odom"] - x, r["y_odom"] - y)
                   for x, y in truth_map[round(r["t"], 6)])
        ego_near = min(math.hypot(r["x"] - a.x, r["y"] - a.y)
                       for s in truth if abs(s.t - r["t"]) < 1e-6 for a in s.agents)
        assert near == pytest.approx(ego_near, abs=1e-3)  # the same distance in both frames


def read_mcap(path):
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    schemas = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
    counts = {c.topic: summary.statistics.channel_message_counts.get(c.id, 0)
              for c in summary.channels.values()}
    return schemas, counts


def test_tracks_mcap_and_rrd_read_back(tracked) -> None:
    res = tracked["ros2"]
    n = res.summary["outputs"]
    schemas, counts = read_mcap(res.out / "tracks.mcap")
    assert schemas == {
        "/fusionmot/tracks": "foxglove.SceneUpdate", "/fusionmot/points": "foxglove.PointCloud",
        "/fusionmot/clusters": "foxglove.SceneUpdate",
        "/fusionmot/cluster_points": "foxglove.PointCloud",
        "/fusionmot/detections": "foxglove.SceneUpdate", "/tf": "foxglove.FrameTransform"}
    # the first LiDAR frame (t = 0) comes before the first camera frame (t = 0.013 s)
    assert counts == {"/fusionmot/tracks": n, "/fusionmot/points": n, "/fusionmot/clusters": n,
                      "/fusionmot/cluster_points": n, "/fusionmot/detections": n - 1,
                      "/tf": n}
    rr = pytest.importorskip("rerun")
    rows: dict[str, int] = {}
    for chunk in rr.chunk.RrdReader(res.out / "run.rrd").stream():
        if not chunk.is_static:
            rows[chunk.entity_path] = rows.get(chunk.entity_path, 0) + chunk.num_rows
    assert rows["/world/tracks"] == n and rows["/world/points"] == n
    assert rows["/world/detections"] == n - 1


def test_rate_output(bags, tmp_path) -> None:
    res = run_track(bags[1].path, tmp_path / "rate", config=bags[1].config, rate=4.0)
    times = sorted(read_tracks_jsonl(tmp_path / "rate" / "tracks.jsonl"))
    assert times and all(abs(t * 4 - round(t * 4)) < 1e-9 for t in times)
    # every multiple of 0.25 s from the first stamp (0) to the last LiDAR frame (3.0 s)
    assert res.summary["outputs"] == 13
    with pytest.raises(ValueError, match="--rate"):
        run_track(bags[1].path, tmp_path / "r2", config=bags[1].config, rate=4.0,
                  truth=bags[1].truth)


def test_no_odometry_is_refused_unless_static_ego(bags, tmp_path) -> None:
    cfg = tmp_path / "noodom.yaml"
    text = Path(bags[1].config).read_text().replace("odom: /odom", "odom: null")
    cfg.write_text(text)
    with pytest.raises(ValueError, match="assume-static-ego"):
        run_track(bags[1].path, tmp_path / "a", config=cfg)
    assert not (tmp_path / "a").exists()
    res = run_track(bags[1].path, tmp_path / "b", config=cfg, assume_static_ego=True)
    assert res.summary["outputs"] == 31 and "odom" not in res.summary["inputs"]


def test_bad_input_is_named(bags, tmp_path, capsys) -> None:
    bag, cfg = str(bags[1].path), str(bags[1].config)
    out = str(tmp_path / "o")
    assert main(["track", "--bag", str(tmp_path / "none.mcap"), "--out", out]) == 2
    assert "none.mcap" in capsys.readouterr().err
    assert main(["track", "--bag", bag, "--config", cfg, "--lidar-topic", "/nope",
                 "--out", out]) == 2
    assert "'/nope'" in capsys.readouterr().err
    assert main(["track", "--bag", bag, "--config", cfg, "--lidar-topic", TOPICS["odom"],
                 "--out", out]) == 2
    assert "nav_msgs/msg/Odometry" in capsys.readouterr().err
    bad = tmp_path / "bad.yaml"
    bad.write_text("tracking: {}\n")
    assert main(["track", "--bag", bag, "--config", str(bad), "--out", out]) == 2
    assert "tracking" in capsys.readouterr().err
    bad.write_text("stream: {max_delay: -1}\n")
    assert main(["track", "--bag", bag, "--config", str(bad), "--out", out]) == 2
    assert "stream.max_delay" in capsys.readouterr().err
    # the ROS 1 bag's detections have integer class ids: without its class_map they are named
    assert main(["track", "--bag", str(bags[0].path), "--out", out, "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert TOPICS["detections"] in err and "class_map" in err
    assert main(["track", "--bag", bag, "--config", cfg, "--camera-topic", "/a",
                 "--detections-topic", "/b", "--out", out]) == 2
    assert "exclusive" in capsys.readouterr().err
    assert main(["track", "--bag", bag, "--config", cfg, "--base-frame", "chassis",
                 "--out", out]) == 2
    err = capsys.readouterr().err
    assert "chassis" in err and "lidar" in err
    assert not Path(out).exists() or not any(Path(out).iterdir())


def test_failure_leaves_no_output(bags, tmp_path, monkeypatch) -> None:
    from fusionmot.tracking import StreamTracker

    calls = {"n": 0}
    original = StreamTracker.add_lidar

    def flaky(self, t, meas):
        calls["n"] += 1
        if calls["n"] == 10:
            raise RuntimeError("tracker failed")
        return original(self, t, meas)

    monkeypatch.setattr(StreamTracker, "add_lidar", flaky)
    with pytest.raises(RuntimeError, match="tracker failed"):
        run_track(bags[1].path, tmp_path / "out", config=bags[1].config, mcap=True, rerun=True)
    assert list((tmp_path / "out").iterdir()) == []


def test_cli_summary(bags, tmp_path, capsys) -> None:
    assert main(["track", "--bag", str(bags[1].path), "--config", str(bags[1].config),
                 "--out", str(tmp_path / "c"), "--truth", str(bags[1].truth),
                 "--no-progress"]) == 0
    text = capsys.readouterr().out
    assert "messages per topic" in text and "ms per frame" in text and "| car_1 |" in text
    assert json.loads((tmp_path / "c" / "summary.json").read_text())["outputs"] == 31


@pytest.mark.slow
def test_images_through_the_cnn(tmp_path) -> None:
    pytest.importorskip("torch")
    bag = simulate_bag(tmp_path / "img.mcap", camera="images", duration=0.5, seed=2,
                       lidar_sensor=FAST)
    cfg = load_track_config(bag.config)
    assert cfg.recording.camera == TOPICS["image"] and cfg.recording.detections is None
    res = run_track(bag.path, tmp_path / "out", config=bag.config)
    assert res.summary["inputs"]["camera"] == TOPICS["image"]
    assert res.summary["processed"] == {"lidar": 6, "camera": 8}
    assert res.summary["ms_per_frame"]["camera"] > 1.0  # the CNN ran
    np.testing.assert_equal(res.summary["messages"][TOPICS["image"]], 8)


def test_bag_replay_equals_the_in_memory_stream(bags, tracked) -> None:
    """The recording changes nothing: the simulator's messages fed to a StreamTracker in
    arrival order (what ``fusionmot demo --async`` does) give the bag's Table II."""
    from fusionmot.config import from_dict, load_yaml
    from fusionmot.eval.stream import AgentState, StreamEvaluator, TruthStamp, visible_agents
    from fusionmot.lidar import LidarConfig, LidarProcessor
    from fusionmot.sim.camera import camera_preset
    from fusionmot.sim.scenario import Scenario, scenario_path
    from fusionmot.sim.timing import SensorStream, load_timing
    from fusionmot.tracking import StreamTracker, TrackerConfig

    data = load_yaml(scenario_path("urban"))
    scen = Scenario.from_mapping(data, seed=0)
    stream = SensorStream(scen, load_timing(data), seed=0, lidar=FAST,
                          camera=camera_preset("zed2i"), duration=DURATION)
    proc = LidarProcessor(from_dict(LidarConfig, data.get("lidar") or {}, "lidar"))
    st = StreamTracker(TrackerConfig.from_mapping({"tracker": data["tracker"]}))
    ev = StreamEvaluator()
    ranges = {"car": 50.0, "pedestrian": 40.0, "cyclist": 40.0}
    frames = []
    for m in stream:
        if m.sensor == "odometry":
            frames += st.add_ego(m.stamp, m.event.ego.v, m.event.ego.omega)
        elif m.sensor == "camera":
            frames += st.add_camera(m.stamp, m.detections)
        else:
            frames += st.add_lidar(m.stamp, [c.to_measurement()
                                             for c in proc.process(m.scan.points)])
            truth = m.event.frame.truth
            ev.add_truth(TruthStamp(m.stamp, tuple(AgentState.of(a) for a in truth),
                                    visible_agents(truth, m.lidar_points, m.camera_visible,
                                                   ranges)))
    frames += st.flush()
    for f in frames:
        if "lidar" in f.sensors:
            ev.add_output(f.t, f.tracks)
    mine, bag = ev.result(), tracked["ros2"].table2
    assert st.stats.late == {"lidar": 0, "camera": 0}
    for name, a in bag.agents.items():
        b = mine.agents[name]
        assert a.frames_matched == b.frames_matched and a.track_ids == b.track_ids
        for q in ("pos", "psi_deg", "v", "omega_deg"):
            assert b.stats[q].rmse == pytest.approx(a.stats[q].rmse, rel=1e-3, nan_ok=True)
