"""``fusionmot sim-bag``: the recording holds the simulated drive, stamped and logged as timed."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rosbags")

from fusionmot.apps.sim_bag import (  # noqa: E402
    FRAMES,
    ROS1_CLASS_IDS,
    TOPICS,
    bag_format,
    sidecar_paths,
    simulate_bag,
)
from fusionmot.apps.track import load_track_config  # noqa: E402
from fusionmot.cli import main  # noqa: E402
from fusionmot.eval.stream import read_truth_jsonl  # noqa: E402
from fusionmot.io import (  # noqa: E402
    CameraDetections,
    CameraImage,
    LidarScan,
    OdometrySample,
    Recording,
    RecordingConfig,
)
from fusionmot.sim.camera import camera_preset  # noqa: E402
from fusionmot.sim.scenario import Scenario  # noqa: E402
from fusionmot.sim.timing import DEFAULT_TIMING, SensorStream, schedule  # noqa: E402

FAST = "RS-M1x2-fast"


def test_output_format_and_sidecars() -> None:
    assert bag_format("a.mcap") == (Path("a.mcap"), "mcap")
    assert bag_format("a.bag") == (Path("a.bag"), "ros1")
    assert bag_format("a", ros1=True) == (Path("a.bag"), "ros1")
    assert bag_format("runs/a") == (Path("runs/a"), "ros2-mcap")
    assert bag_format("runs/a", storage="sqlite3") == (Path("runs/a"), "ros2-sqlite3")
    with pytest.raises(ValueError, match=r"\.bag"):
        bag_format("a.mcap", ros1=True)
    with pytest.raises(ValueError, match="folder"):
        bag_format("a.db3")
    assert sidecar_paths("d/a.mcap") == (Path("d/a.truth.jsonl"), Path("d/a.track.yaml"))
    assert sidecar_paths("d/a") == (Path("d/a.truth.jsonl"), Path("d/a.track.yaml"))


@pytest.fixture(scope="module")
def drive(tmp_path_factory):
    path = tmp_path_factory.mktemp("simbag") / "drive.mcap"
    res = simulate_bag(path, duration=1.0, seed=3, lidar_sensor=FAST)
    return res


def test_sim_bag_writes_the_drive_as_timed(drive) -> None:
    """Every message at its capture stamp, logged at its arrival, holding the simulator's data."""
    scen = Scenario.load("urban", seed=3)
    calib = camera_preset("zed2i")  # the urban scene's demo.camera
    stream = SensorStream(scen, DEFAULT_TIMING, seed=3, lidar=FAST, camera=calib, duration=1.0)
    msgs = {(m.sensor, round(m.stamp, 9)): m for m in stream}
    expected = schedule(DEFAULT_TIMING, 1.0, [3, 4])  # the latency stream of seed 3
    assert drive.counts == {TOPICS["lidar"]: 11, TOPICS["detections"]: 15,
                            TOPICS["camera_info"]: 15, TOPICS["odom"]: 51,
                            TOPICS["tf_static"]: 1}
    with Recording(drive.path) as rec:
        assert {t: i.msgtype for t, i in rec.topics.items()} == {
            TOPICS["lidar"]: "sensor_msgs/msg/PointCloud2",
            TOPICS["detections"]: "vision_msgs/msg/Detection3DArray",
            TOPICS["camera_info"]: "sensor_msgs/msg/CameraInfo",
            TOPICS["odom"]: "nav_msgs/msg/Odometry", TOPICS["tf_static"]: "tf2_msgs/msg/TFMessage"}
        np.testing.assert_allclose(rec.sensor_pose(FRAMES["camera"]), calib.T_ego_cam, atol=1e-9)
        np.testing.assert_allclose(rec.sensor_pose(FRAMES["lidar"])[:3, 3], [1.0, 0.0, 1.5])
        sensor_of = {TOPICS["lidar"]: "lidar", TOPICS["detections"]: "camera",
                     TOPICS["odom"]: "odometry"}
        logged = sorted((sensor_of[m.topic], round(m.t, 9), m.log_time) for m in
                        rec.messages(list(sensor_of)))
        want = sorted((s.sensor, round(s.stamp, 9), s.arrival) for s in expected)
        assert [x[:2] for x in logged] == [x[:2] for x in want]
        assert np.allclose([x[2] for x in logged], [x[2] for x in want], atol=1e-9)
        assert rec.camera_info().P == pytest.approx(calib.P)
        n = 0
        for ev in rec.events():
            m = msgs[({LidarScan: "lidar", CameraDetections: "camera",
                       OdometrySample: "odometry"}[type(ev)], round(ev.t, 9))]
            n += 1
            if isinstance(ev, LidarScan):  # back in the base frame, float32 rounding
                np.testing.assert_allclose(ev.points, m.scan.points, atol=2e-6)
            elif isinstance(ev, CameraDetections):
                assert [(d.cls, d.score) for d in ev.detections] == [
                    (d.cls, d.score) for d in m.detections]
                for d, e in zip(ev.detections, m.detections, strict=True):
                    assert (d.x, d.y, d.psi, d.z) == pytest.approx((e.x, e.y, e.psi, e.z),
                                                                   abs=1e-9)
                    assert d.dims == pytest.approx(e.dims)
            else:
                x, y, psi, v, w = scen.ego_state_at(ev.t)
                assert (ev.v, ev.omega, ev.vy) == pytest.approx((v, w, 0.0), abs=1e-12)
                assert ev.pose == pytest.approx((x, y, math.remainder(psi, 2 * math.pi)))
        assert n == 11 + 15 + 51


def test_sim_bag_sidecars(drive) -> None:
    header, stamps = read_truth_jsonl(drive.truth)
    assert header["scenario"] == "urban" and header["seed"] == 3
    assert header["lidar_sensor"] == FAST and header["match_gate"] == 2.0
    scen = Scenario.load("urban", seed=3)
    assert [s.t for s in stamps] == pytest.approx([k / 10 for k in range(11)])
    for s in stamps:
        ref = scen.frame_at(s.t).truth
        assert [a.name for a in s.agents] == [a.name for a in ref]
        np.testing.assert_allclose([a.state for a in s.agents], [a.state for a in ref],
                                   atol=1e-12)
    assert "car_1" in stamps[0].visible  # 16 m ahead, in full view
    assert "pedestrian_2" not in stamps[0].visible  # 58 m to the side, behind buildings
    cfg = load_track_config(drive.config)
    assert (cfg.recording.lidar, cfg.recording.detections, cfg.recording.camera) == (
        TOPICS["lidar"], TOPICS["detections"], None)
    assert cfg.tracker.lidar_origin == (1.0, 0.0)  # the urban scene's tracker section


def test_sim_bag_images_and_ros1_class_ids(tmp_path) -> None:
    from fusionmot.sim.render import render_image

    res = simulate_bag(tmp_path / "cam", ros1=True, camera="both", duration=0.15, seed=1,
                       lidar_sensor=FAST)
    assert res.path == tmp_path / "cam.bag" and res.format == "ros1"
    assert res.counts[TOPICS["image"]] == 3 and res.counts[TOPICS["detections"]] == 3
    scen = Scenario.load("urban", seed=1)
    calib = camera_preset("kitti_p2")  # images: the CNN's geometry
    rng = np.random.default_rng([1, 3])
    cfg = load_track_config(res.config)
    assert cfg.recording.class_map == {str(i): c for c, i in ROS1_CLASS_IDS.items()}
    # the sidecar reads the detections; here the images as well
    with Recording(res.path, dataclasses.replace(cfg.recording, camera="auto")) as rec:
        images = [ev for ev in rec.events(["camera"]) if isinstance(ev, CameraImage)]
        dets = [ev for ev in rec.events(["detections"]) if isinstance(ev, CameraDetections)]
    assert [round(ev.t, 6) for ev in images] == [0.013, 0.079667, 0.146333]
    for ev in images:
        np.testing.assert_array_equal(ev.image, render_image(scen.frame_at(ev.t).world, calib,
                                                             rng=rng))
        assert ev.calib.P == pytest.approx(calib.P)
        np.testing.assert_allclose(ev.calib.T_cam_ego, calib.T_cam_ego, atol=1e-9)
    assert {d.cls for ev in dets for d in ev.detections} <= {"car", "pedestrian", "cyclist"}
    assert sum(len(ev.detections) for ev in dets) > 0


def test_sim_bag_cli(tmp_path, capsys) -> None:
    out = tmp_path / "x.mcap"
    assert main(["sim-bag", "--out", str(out), "--ros1"]) == 2
    assert ".bag" in capsys.readouterr().err
    assert main(["sim-bag", "--out", str(out), "--scenario", "nowhere"]) == 2
    assert "packaged scenarios" in capsys.readouterr().err
    assert main(["sim-bag", "--out", str(out), "--duration", "0.2", "--lidar-sensor", FAST,
                 "--no-progress"]) == 0
    text = capsys.readouterr().out
    assert "/lidar/points" in text and "fusionmot track --bag" in text
    assert main(["sim-bag", "--out", str(out), "--duration", "0.2", "--no-progress"]) == 2
    assert "exists already" in capsys.readouterr().err
    assert main(["sim-bag", "--out", str(tmp_path / "y.mcap"), "--duration", "30"]) == 2
    assert "duration" in capsys.readouterr().err


def test_sim_bag_failure_leaves_nothing(tmp_path, monkeypatch) -> None:
    calls = {"n": 0}
    original = SensorStream._simulate

    def flaky(self, *args):
        calls["n"] += 1
        if calls["n"] > 20:
            raise RuntimeError("simulator failed")
        return original(self, *args)

    monkeypatch.setattr(SensorStream, "_simulate", flaky)
    with pytest.raises(RuntimeError, match="simulator failed"):
        simulate_bag(tmp_path / "drive.mcap", duration=1.0, lidar_sensor=FAST)
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(RuntimeError):
        simulate_bag(tmp_path / "drive", duration=1.0, lidar_sensor=FAST)  # a ROS 2 folder
    assert list(tmp_path.iterdir()) == []


def test_recording_config_of_the_sidecar_is_strict(drive) -> None:
    text = Path(drive.config).read_text()
    assert "recording:" in text and "tracker:" in text
    assert isinstance(load_track_config(drive.config).recording, RecordingConfig)


def test_sim_bag_timing_file(tmp_path) -> None:
    timing = tmp_path / "timing.yaml"
    timing.write_text("timing:\n  lidar: {rate: 5.0}\n  camera: {rate: 5.0, phase: 0.05}\n"
                      "  odometry: {rate: 10.0, latency: {mean: 0.01}}\n")
    res = simulate_bag(tmp_path / "t.mcap", duration=0.4, lidar_sensor=FAST, timing=timing)
    assert (res.counts[TOPICS["lidar"]], res.counts[TOPICS["detections"]],
            res.counts[TOPICS["odom"]]) == (3, 2, 5)
    with Recording(res.path) as rec:
        lags = {m.topic: round(m.log_time - m.t, 9)
                for m in rec.messages([TOPICS["lidar"], TOPICS["detections"], TOPICS["odom"]])}
    assert lags == {TOPICS["lidar"]: 0.0, TOPICS["detections"]: 0.0, TOPICS["odom"]: 0.01}
    timing.write_text("lidar: {rate: 5.0}\n")
    with pytest.raises(ValueError, match="no timing: section"):
        simulate_bag(tmp_path / "u.mcap", duration=0.4, timing=timing)


def test_sim_bag_epoch_stamps_and_jpeg(tmp_path) -> None:
    res = simulate_bag(tmp_path / "e.mcap", duration=0.1, lidar_sensor=FAST, camera="images",
                       image_encoding="jpeg", start_time=1.7e9)
    assert res.counts[TOPICS["compressed"]] == 2
    _, stamps = read_truth_jsonl(res.truth)
    assert [s.t for s in stamps] == pytest.approx([1.7e9, 1.7e9 + 0.1], abs=1e-6)
    with Recording(res.path) as rec:
        images = [ev for ev in rec.events(["camera"])]
        lidar = [ev.t for ev in rec.events(["lidar"])]
    assert lidar == [s.t for s in stamps]  # the truth at the stamps the reader gives
    assert [ev.t - 1.7e9 for ev in images] == pytest.approx([0.013, 0.013 + 1 / 15], abs=1e-6)
    assert images[0].image.shape == (375, 1242, 3)
