"""Bags of every format written by BagWriter and read back through Recording."""

from __future__ import annotations

import os
import shutil
import struct

import numpy as np
import pytest

pytest.importorskip("rosbags")

from io_bags import CALIB, ROS1_CLASS_MAP, T_BASE_VELO, write_scene  # noqa: E402

from fusionmot.geometry import CameraCalib  # noqa: E402
from fusionmot.io import (  # noqa: E402
    BagWriter,
    CameraDetections,
    CameraImage,
    LidarScan,
    OdometrySample,
    Recording,
    RecordingConfig,
    recording_format,
)
from fusionmot.types import CameraMeasurement  # noqa: E402

FORMATS = {"ros1": "scene.bag", "ros2-sqlite3": "scene_db3", "ros2-mcap": "scene_mcap",
           "mcap": "scene.mcap"}


def config(fmt, **kw):
    if fmt == "ros1":
        kw.setdefault("class_map", ROS1_CLASS_MAP)
    return RecordingConfig(**kw)


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    root = tmp_path_factory.mktemp("bags")
    out = {}
    for fmt, name in FORMATS.items():
        out[fmt] = (root / name, write_scene(root / name, fmt))
    return out


def events_of(path, fmt, **kw):
    with Recording(path, config(fmt, **kw)) as rec:
        return list(rec.events()), dict(rec.stats)


def assert_same_detections(got, want):
    assert len(got) == len(want)
    for g, w in zip(got, want, strict=True):
        assert (g.cls, g.score, g.other_scores) == (w.cls, w.score, w.other_scores)
        assert (g.x, g.y, g.z, g.psi) == pytest.approx((w.x, w.y, w.z, w.psi), abs=1e-9)
        assert g.dims == pytest.approx(w.dims)
        if w.covariance is None:
            assert g.covariance is None
        else:
            np.testing.assert_allclose(g.covariance, w.covariance, atol=1e-12)


@pytest.mark.parametrize("fmt", list(FORMATS))
def test_round_trip(bags, fmt):
    path, scene = bags[fmt]
    assert recording_format(path) == fmt
    events, stats = events_of(path, fmt)
    stamps = [e.t for e in events]
    assert stamps == sorted(stamps)
    lidar = [e for e in events if isinstance(e, LidarScan)]
    cams = [e for e in events if isinstance(e, CameraImage)]
    dets = [e for e in events if isinstance(e, CameraDetections)]
    odom = [e for e in events if isinstance(e, OdometrySample)]
    assert (len(lidar), len(cams), len(dets), len(odom)) == (4, 4, 4, 20)
    for got, (t, pts) in zip(lidar, scene.lidar, strict=True):
        assert got.t == pytest.approx(t, abs=1e-6) and got.frame_id == "velodyne"
        assert got.points.dtype == np.float32 and got.n_dropped == 1
        np.testing.assert_allclose(got.points, pts, atol=1e-4)
        np.testing.assert_allclose(got.T_base_sensor, T_BASE_VELO, atol=1e-12)
    assert stats["nonfinite_points"] == scene.n_nan
    for got, (t, img) in zip(cams, scene.camera, strict=True):
        assert got.t == pytest.approx(t, abs=1e-6)
        np.testing.assert_array_equal(got.image, img)
        np.testing.assert_allclose(got.calib.P, CALIB.P)
        np.testing.assert_allclose(got.calib.T_cam_ego, CALIB.T_cam_ego, atol=1e-12)
    for got, (t, want) in zip(dets, scene.detections, strict=True):
        assert got.t == pytest.approx(t, abs=1e-6) and got.frame_id == "cam_optical"
        assert_same_detections(got.detections, want)
    for got, (t, (v, w, pose)) in zip(odom, scene.odom, strict=True):
        assert (got.t, got.v, got.omega) == pytest.approx((t, v, w), abs=1e-6)
        assert got.pose == pytest.approx(pose, abs=1e-9)


def test_ros1_and_ros2_decode_identically(bags):
    decoded = {fmt: events_of(path, fmt)[0] for fmt, (path, _) in bags.items()}
    ref = decoded.pop("ros1")
    for fmt, events in decoded.items():
        assert [type(e) for e in events] == [type(e) for e in ref], fmt
        for a, b in zip(ref, events, strict=True):
            assert a.t == b.t
            if isinstance(a, LidarScan):
                np.testing.assert_array_equal(a.points, b.points)
            elif isinstance(a, CameraImage):
                np.testing.assert_array_equal(a.image, b.image)
                np.testing.assert_array_equal(a.calib.T_cam_ego, b.calib.T_cam_ego)
            elif isinstance(a, CameraDetections):
                assert a.detections == b.detections
            else:
                assert a == b


def test_topics_roles_and_duration(bags):
    path, _ = bags["ros2-mcap"]
    with Recording(path) as rec:
        assert {n: (t.msgtype, t.count) for n, t in rec.topics.items()} == {
            "/camera/camera_info": ("sensor_msgs/msg/CameraInfo", 4),
            "/camera/image_raw": ("sensor_msgs/msg/Image", 4),
            "/detections": ("vision_msgs/msg/Detection3DArray", 4),
            "/odom": ("nav_msgs/msg/Odometry", 20),
            "/tf_static": ("tf2_msgs/msg/TFMessage", 1),
            "/velodyne_points": ("sensor_msgs/msg/PointCloud2", 4),
        }
        assert rec.roles.lidar == "/velodyne_points"
        assert rec.roles.camera_info == "/camera/camera_info"
        assert rec.start_time == pytest.approx(1000.0)
        assert rec.duration == pytest.approx(0.33 + 0.15)  # last detection logged at +0.48 s
        assert "/velodyne_points" in rec.describe()
        np.testing.assert_allclose(rec.camera_calib().T_cam_ego, CALIB.T_cam_ego, atol=1e-12)
        assert len(rec.odometry()) == 20


def test_late_messages(bags):
    path, _ = bags["ros2-sqlite3"]
    with Recording(path, RecordingConfig(reorder_window=0.01)) as rec:
        with pytest.raises(ValueError, match=r"'/camera/image_raw' stamped 1000.030000 s arrived "
                                             r"at log time 1000.110000 s.*0.01 s late"):
            list(rec.events())
    with Recording(path, RecordingConfig(reorder_window=0.01, late_messages="drop")) as rec:
        events = list(rec.events())
        assert [e.t for e in events] == sorted(e.t for e in events)
        late = {k: v for k, v in rec.stats.items() if k.startswith("late:")}
        assert late == {"late:/camera/image_raw": 4, "late:/camera/camera_info": 4,
                        "late:/detections": 4}
        assert len(events) == 4 + 20  # LiDAR and odometry, on time


def test_log_time_order(bags):
    path, _ = bags["ros2-sqlite3"]
    with Recording(path, RecordingConfig(stamp_source="log")) as rec:
        events = list(rec.events(["lidar", "detections"]))
    assert [type(e).__name__ for e in events[:3]] == ["LidarScan", "LidarScan", "CameraDetections"]
    assert events[0].t == pytest.approx(1000.02)


def test_tf_message_placed_at_its_transforms_stamp(tmp_path):
    with BagWriter(tmp_path / "tf", "ros2-sqlite3") as bag:
        bag.write_tf(5.0, [("odom", "base_link", np.eye(4))], log_time=9.0)
        bag.write_odometry("/odom", 6.0, 1.0, 0.0, log_time=6.0)
    with Recording(tmp_path / "tf", RecordingConfig(reorder_window=5.0)) as rec:
        assert [(m.topic, m.t) for m in rec.messages(["/tf", "/odom"])] == [
            ("/tf", 5.0), ("/odom", 6.0)]
        assert rec.tf.lookup("odom", "base_link", 5.0)[0, 0] == 1.0


def test_auto_detection_ambiguous_and_explicit(tmp_path):
    with BagWriter(tmp_path / "two.mcap", "mcap") as bag:
        for topic in ("/lidar_front", "/lidar_rear"):
            bag.write_pointcloud(topic, 1.0, np.zeros((2, 4), np.float32), "base_link")
    with pytest.raises(ValueError, match=r"recording.lidar is 'auto'.*\['/lidar_front', "
                                         r"'/lidar_rear'\]"):
        Recording(tmp_path / "two.mcap")
    with Recording(tmp_path / "two.mcap", RecordingConfig(lidar="/lidar_rear")) as rec:
        (scan,) = rec.events()
        assert scan.topic == "/lidar_rear" and rec.roles.camera is None
        np.testing.assert_array_equal(scan.T_base_sensor, np.eye(4))
        with pytest.raises(ValueError, match="lacks odom"):
            rec.odometry()
        with pytest.raises(ValueError, match="lacks camera_info"):
            rec.camera_calib()


def test_config_topic_errors(bags):
    path, _ = bags["ros1"]
    with pytest.raises(ValueError, match=r"recording.lidar: topic '/points' is not in .*"
                                         r"/velodyne_points \(sensor_msgs/msg/PointCloud2\)"):
        Recording(path, config("ros1", lidar="/points"))
    with pytest.raises(ValueError, match=r"recording.camera: topic '/odom' has type "
                                         r"'nav_msgs/msg/Odometry'"):
        Recording(path, config("ros1", camera="/odom"))
    with Recording(path, config("ros1", camera=None, detections=None)) as rec:
        assert rec.roles.camera is None and rec.roles.camera_info == "/camera/camera_info"
        with pytest.raises(ValueError, match="lacks camera.*switched off by the config"):
            rec.require("camera")
        with pytest.raises(ValueError, match="topic '/nope' is not in"):
            list(rec.messages(["/nope"]))


def test_missing_tf_for_the_sensor_frame(tmp_path):
    write_scene(tmp_path / "notf", "ros2-mcap", n=1, tf=False, camera=False, detections=False)
    with Recording(tmp_path / "notf") as rec:
        with pytest.raises(ValueError, match="no TF from 'velodyne' to 'base_link'"):
            list(rec.events())


def test_unknown_detection_class(bags):
    path, _ = bags["ros2-mcap"]
    cfg = RecordingConfig(class_map={"pedestrian": "pedestrian", "cyclist": "cyclist"})
    with Recording(path, cfg) as rec:
        with pytest.raises(ValueError, match="'/detections': detection 0 has class 'car'"):
            list(rec.events(["detections"]))
    cfg = RecordingConfig(class_map={"pedestrian": "pedestrian", "cyclist": "cyclist"},
                          unknown_class="drop")
    with Recording(path, cfg) as rec:
        events = list(rec.events(["detections"]))
        assert [len(e.detections) for e in events] == [1, 1, 1, 1]
        assert events[0].dropped == {"unknown:car": 1}
        assert rec.stats["detections_dropped:unknown:car"] == 4


def truncate(src, dst, fraction):
    if src.is_dir():
        shutil.copytree(src, dst)
        (f,) = [p for p in dst.iterdir() if p.suffix in (".db3", ".mcap")]
    else:
        shutil.copy(src, dst)
        f = dst
    os.truncate(f, int(f.stat().st_size * fraction))


@pytest.mark.parametrize("fmt", list(FORMATS))
@pytest.mark.parametrize("fraction", [0.0, 0.5, 0.97])
def test_truncated_recording_is_a_clear_error(bags, tmp_path, fmt, fraction):
    src, _ = bags[fmt]
    dst = tmp_path / src.name
    truncate(src, dst, fraction)
    with pytest.raises(ValueError, match=rf"cannot read recording '{dst}'"):
        with Recording(dst, config(fmt)) as rec:
            list(rec.events())


def test_not_a_recording(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        Recording(tmp_path / "missing.bag")
    (tmp_path / "x.txt").write_text("hello")
    with pytest.raises(ValueError, match="not a ROS 1 .bag"):
        Recording(tmp_path / "x.txt")
    (tmp_path / "folder").mkdir()
    with pytest.raises(ValueError, match="without metadata.yaml"):
        Recording(tmp_path / "folder")
    (tmp_path / "junk.mcap").write_bytes(b"\x89MCAP0\r\n" + b"\0" * 100)
    with pytest.raises(ValueError, match="cannot read recording"):
        Recording(tmp_path / "junk.mcap")


def test_unset_header_stamp(tmp_path):
    with BagWriter(tmp_path / "zero.bag", "ros1") as bag:
        bag.write_odometry("/odom", 0.0, 1.0, 0.0, log_time=1.7e9)
        bag.write_odometry("/odom", 0.0, 2.0, 0.0, log_time=1.7e9 + 0.1)
    with Recording(tmp_path / "zero.bag") as rec:
        with pytest.raises(ValueError, match="'/odom' has header.stamp = 0.*stamp_source: log"):
            rec.odometry()
    with Recording(tmp_path / "zero.bag", RecordingConfig(stamp_source="log")) as rec:
        assert [s.t for s in rec.odometry()] == pytest.approx([1.7e9, 1.7e9 + 0.1])


def test_compressed_images_and_twist_odometry_in_an_imu_frame(tmp_path):
    pytest.importorskip("cv2")
    rng = np.random.default_rng(5)
    img = rng.integers(0, 256, (CALIB.height, CALIB.width, 3), dtype=np.uint8)
    T_base_imu = np.eye(4)
    T_base_imu[:3, 3] = (0.0, 1.0, 0.0)  # 1 m to the left
    with BagWriter(tmp_path / "c", "ros2-mcap") as bag:
        bag.write_tf_static([("base_link", "imu", T_base_imu)], 1.0)
        bag.write_compressed_image("/cam/image/compressed", 1.0, img, "base_link", fmt="png")
        # the base moves at 2 m/s and turns left at 0.5 rad/s: the IMU, 1 m to the left on the
        # inside of the turn, moves at 2 - 0.5 * 1 m/s
        bag.write_twist("/imu/twist", 1.0, 1.5, 0.5, frame_id="imu")
    with Recording(tmp_path / "c") as rec:
        cam, tw = rec.events()
        np.testing.assert_array_equal(cam.image, img)
        assert cam.calib is None
        assert (tw.v, tw.omega, tw.vy) == pytest.approx((2.0, 0.5, 0.0))


def test_distorted_camera_is_rectified(tmp_path):
    cv2 = pytest.importorskip("cv2")
    calib = CameraCalib.from_fov(96, 64, 1.3)
    img = np.zeros((64, 96, 3), np.uint8)
    img[::8] = 255
    img[:, ::8] = 128
    D = (-0.25, 0.07, 0.001, -0.002, 0.0)
    for topic in ("/cam/image_raw", "/cam/image_rect"):
        path = tmp_path / topic.replace("/", "_")
        with BagWriter(path, "ros2-sqlite3") as bag:
            bag.write_tf_static([("base_link", "cam", calib.T_ego_cam)], 1.0)
            bag.write_image(topic, 1.0, img, "cam")
            bag.write_camera_info("/cam/camera_info", 1.0, calib, "cam", D=D)
        with Recording(path) as rec:
            (ev,) = rec.events()
        K = calib.P[:, :3]
        ref = cv2.remap(img, *cv2.initUndistortRectifyMap(K, np.array(D), None, K, (96, 64),
                                                          cv2.CV_32FC1), cv2.INTER_LINEAR)
        if topic.endswith("raw"):
            assert np.abs(ev.image.astype(int) - ref).mean() < 2.0
            assert np.abs(ev.image.astype(int) - img).mean() > 10.0
        else:  # image_rect: rectified already
            np.testing.assert_array_equal(ev.image, img)
        with Recording(path, RecordingConfig(rectify="never")) as rec:
            (ev,) = rec.events()
            np.testing.assert_array_equal(ev.image, img)


def test_calibration_change_is_refused(tmp_path):
    with BagWriter(tmp_path / "cc.bag", "ros1") as bag:
        bag.write_tf_static([("base_link", "cam", CALIB.T_ego_cam)], 1.0)
        for i, hfov in enumerate((1.2, 1.0)):
            c = CameraCalib.from_fov(CALIB.width, CALIB.height, hfov)
            bag.write_camera_info("/camera_info", 1.0 + i, c, "cam")
            bag.write_image("/image", 1.0 + i, np.zeros((CALIB.height, CALIB.width, 3), np.uint8),
                            "cam")
    with Recording(tmp_path / "cc.bag") as rec:
        with pytest.raises(ValueError, match="CameraInfo on '/camera_info' changes"):
            list(rec.events())


def test_image_size_must_match_camera_info(tmp_path):
    with BagWriter(tmp_path / "sz.mcap", "mcap") as bag:
        bag.write_tf_static([("base_link", "cam", CALIB.T_ego_cam)], 1.0)
        bag.write_camera_info("/camera_info", 1.0, CALIB, "cam")
        bag.write_image("/image", 1.0, np.zeros((10, 10, 3), np.uint8), "cam")
    with Recording(tmp_path / "sz.mcap") as rec:
        with pytest.raises(ValueError, match="is 10x10 px, its CameraInfo says 64x48"):
            list(rec.events())


@pytest.mark.parametrize("strip", ["all", "vision_msgs"])
def test_bag_without_message_definitions_uses_the_fallback_store(bags, tmp_path, strip):
    # strip the definitions a rosbags ROS 2 sqlite3 bag stores (older rosbag2 bags lack them)
    import sqlite3

    src, scene = bags["ros2-sqlite3"]
    dst = tmp_path / src.name
    shutil.copytree(src, dst)
    (db,) = dst.glob("*.db3")
    con = sqlite3.connect(db)
    where = "" if strip == "all" else " where topic_type like 'vision_msgs/%'"
    assert con.execute("delete from message_definitions" + where).rowcount >= 1
    con.commit()
    con.close()
    with Recording(dst) as rec:
        kept = {c.msgtype for c in rec._reader.connections if c.msgdef.data}
        assert "vision_msgs/msg/Detection3DArray" not in kept
        assert bool(kept) == (strip != "all")
        dets = [e for e in rec.events() if isinstance(e, CameraDetections)]
    assert_same_detections(dets[0].detections, scene.detections[0][1])


def test_bag_writer_refuses_existing_and_leaves_nothing_on_failure(tmp_path):
    (tmp_path / "x.bag").write_bytes(b"old")
    with pytest.raises(ValueError, match="exists already"):
        BagWriter(tmp_path / "x.bag", "ros1")
    for fmt, name in FORMATS.items():
        with pytest.raises(RuntimeError):
            with BagWriter(tmp_path / name, fmt) as bag:
                bag.write_odometry("/odom", 1.0, 1.0, 0.0)
                raise RuntimeError("boom")
        assert not (tmp_path / name).exists()
    with pytest.raises(ValueError, match="class_ids must give one for 'car'"):
        with BagWriter(tmp_path / "y.bag", "ros1") as bag:
            bag.write_detections("/d", 1.0, [CameraMeasurement(x=1, y=2, psi=0, cls="car")])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.bag"]
    with BagWriter(tmp_path / "x.bag", "ros1", overwrite=True) as bag:
        bag.write_odometry("/odom", 1.0, 1.0, 0.0)
    with Recording(tmp_path / "x.bag") as rec:
        assert rec.topics["/odom"].count == 1


@pytest.mark.parametrize("fmt", ["ros2-mcap", "mcap"])
def test_mcap_package_path_reads_what_rosbags_reads(bags, fmt):
    pytest.importorskip("mcap")
    path, _ = bags[fmt]
    out = []
    for fast in (True, False):
        with Recording(path) as rec:
            assert bool(rec._mcap_files) is True
            if not fast:
                rec._mcap_files = None  # rosbags' own MCAP reader
            out.append([(m.topic, m.log_time, m.t) for m in rec.messages(list(rec.topics))])
    assert out[0] == out[1] and len(out[0]) == 37


@pytest.mark.parametrize("rosbags_reader", [False, True])
def test_damaged_mcap_chunk_is_an_error_not_a_short_read(tmp_path, rosbags_reader):
    # small messages only, so that the damage hits record headers rather than pixel data (the
    # payload itself has no checksum to catch that)
    src = tmp_path / "odom.mcap"
    with BagWriter(src, "mcap") as bag:
        for i in range(200):
            bag.write_odometry("/odom", 1.0 + 0.01 * i, 1.0, 0.0, pose=(0.01 * i, 0.0, 0.0))
    data = bytearray(src.read_bytes())
    # the message record of message 100: opcode (1 B), length (8 B), channel (2 B), sequence
    # (4 B), then its log time; overwrite its length
    log_ns = struct.pack("<Q", round((1.0 + 0.01 * 100) * 1e9))
    record = data.index(log_ns) - 15
    assert data[record] == 0x05
    data[record + 1:record + 9] = struct.pack("<Q", 3)
    dst = tmp_path / "damaged.mcap"
    dst.write_bytes(bytes(data))
    with Recording(dst) as rec:
        if rosbags_reader:
            rec._mcap_files = None
        with pytest.raises(ValueError, match=r"'.*damaged.mcap' \(mcap\)"):
            rec.odometry()
