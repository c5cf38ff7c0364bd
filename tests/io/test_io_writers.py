"""tracks.jsonl, Foxglove MCAP and rerun .rrd outputs, read back."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from fusionmot.geometry import Box3D, CameraCalib
from fusionmot.io import TracksJsonlWriter, track_records
from fusionmot.types import CameraMeasurement, LidarMeasurement, Track, TrackStatus


def track(id_, cls, state, status=TrackStatus.CONFIRMED, dims=None, z=None):
    cov = np.diag([0.1, 0.2, 0.03, 0.5, 0.01])
    cov[0, 1] = cov[1, 0] = 0.05
    return Track(id=id_, cls=cls, state=np.array(state, float), covariance=cov, status=status,
                 dims=dims, z=z)


CAR = track(3, "car", [10.0, 1.0, 0.2, 5.0, 0.1], dims=(4.0, 1.8, 1.5), z=0.8)
PED = track(7, "pedestrian", [6.0, -2.0, -1.0, -1.2, 0.0])
TENTATIVE = track(9, "cyclist", [20.0, 0.0, 0.0, 3.0, 0.0], status=TrackStatus.TENTATIVE)
TRACKS = [CAR, PED, TENTATIVE]
CALIB = CameraCalib.from_fov(320, 240, 1.4)
POINTS = np.random.default_rng(0).normal(size=(50, 4)).astype(np.float32)
CLUSTERS = [LidarMeasurement(x=10, y=1, points_xy=np.array([[9.5, 0.5], [10.5, 1.5]])),
            LidarMeasurement(x=6, y=-2)]
DETS = [CameraMeasurement(x=10.2, y=0.9, psi=0.25, cls="car", dims=(4.1, 1.7, 1.4)),
        CameraMeasurement(x=6.1, y=-2.1, psi=-1.0, cls="pedestrian")]


# ------------------------------------------------------------------------ tracks.jsonl

def test_jsonl_records_and_odometry_frame(tmp_path):
    path = tmp_path / "tracks.jsonl"
    with TracksJsonlWriter(path) as out:
        assert out.write(1.0, TRACKS) == 2
        assert out.write(1.1, TRACKS, odom_pose=(100.0, 50.0, math.pi / 2)) == 2
        assert out.write(1.2, []) == 0
    lines = [json.loads(s) for s in path.read_text().splitlines()]
    assert len(lines) == 4
    first = lines[0]
    assert set(first) == {"t", "id", "class", "status", "x", "y", "psi", "v", "omega",
                          "covariance"}
    assert (first["t"], first["id"], first["class"], first["status"]) == (1.0, 3, "car",
                                                                          "confirmed")
    assert (first["x"], first["y"], first["psi"], first["v"], first["omega"]) == (
        10.0, 1.0, 0.2, 5.0, 0.1)
    assert first["covariance"] == CAR.covariance.tolist()
    # ego at (100, 50) facing +y of the odometry frame: ego (10, 1) is (100 - 1, 50 + 10)
    odo = lines[2]
    assert (odo["x_odom"], odo["y_odom"]) == pytest.approx((99.0, 60.0))
    assert [rec["id"] for rec in lines] == [3, 7, 3, 7]


def test_jsonl_bad_input(tmp_path):
    with TracksJsonlWriter(tmp_path / "a.jsonl") as out:
        out.write(2.0, [CAR])
        with pytest.raises(ValueError, match="goes back in time"):
            out.write(1.0, [CAR])
        bad = track(1, "car", [np.nan, 0, 0, 0, 0])
        with pytest.raises(ValueError, match="track 1 at t = 2.0 s has a non-finite value"):
            out.write(2.0, [bad])
    assert len(track_records(0.0, TRACKS, confirmed_only=False)) == 3


def test_jsonl_failure_leaves_no_output_and_keeps_an_old_file(tmp_path):
    path = tmp_path / "tracks.jsonl"
    path.write_text("old\n")
    with pytest.raises(RuntimeError):
        with TracksJsonlWriter(path) as out:
            out.write(1.0, TRACKS)
            raise RuntimeError("tracker crashed")
    assert path.read_text() == "old\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["tracks.jsonl"]
    with pytest.raises(ValueError, match="output folder"):
        TracksJsonlWriter(tmp_path / "nope" / "tracks.jsonl")


# ------------------------------------------------------------------------ Foxglove

def read_mcap(path):
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        schemas = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
        counts = {c.topic: summary.statistics.channel_message_counts[c.id]
                  for c in summary.channels.values()}
        msgs = [(ch.topic, m.log_time, p) for _, ch, m, p in reader.iter_decoded_messages()]
    return schemas, counts, msgs


def test_foxglove_mcap(tmp_path):
    pytest.importorskip("foxglove")
    pytest.importorskip("mcap_protobuf")
    from fusionmot.io import FoxgloveWriter

    path = tmp_path / "tracks.mcap"
    with FoxgloveWriter(path) as out:
        out.write_frame(1.0, TRACKS, points=POINTS, clusters=CLUSTERS, detections=DETS,
                        odom_pose=(5.0, 1.0, 0.3))
        out.write_frame(1.5, [PED], points=POINTS[:, :3])
    schemas, counts, msgs = read_mcap(path)
    assert schemas == {
        "/fusionmot/tracks": "foxglove.SceneUpdate", "/fusionmot/points": "foxglove.PointCloud",
        "/fusionmot/clusters": "foxglove.SceneUpdate",
        "/fusionmot/cluster_points": "foxglove.PointCloud",
        "/fusionmot/detections": "foxglove.SceneUpdate", "/tf": "foxglove.FrameTransform"}
    assert counts == {"/fusionmot/tracks": 2, "/fusionmot/points": 2, "/fusionmot/clusters": 1,
                      "/fusionmot/cluster_points": 1, "/fusionmot/detections": 1, "/tf": 1}
    tracks = [(t, p) for topic, t, p in msgs if topic == "/fusionmot/tracks"]
    assert [t for t, _ in tracks] == [1_000_000_000, 1_500_000_000]
    first = tracks[0][1]
    assert [e.id for e in first.entities] == ["track/3", "track/7"]  # confirmed only
    cube = first.entities[0].cubes[0]
    assert (cube.pose.position.x, cube.pose.position.y, cube.pose.position.z) == pytest.approx(
        (10.0, 1.0, 0.8))
    assert 2 * math.atan2(cube.pose.orientation.z, cube.pose.orientation.w) == pytest.approx(0.2)
    assert (cube.size.x, cube.size.y, cube.size.z) == pytest.approx((4.0, 1.8, 1.5))
    assert first.entities[0].texts[0].text.startswith("3 car")
    assert first.entities[0].arrows[0].shaft_length == pytest.approx(5.0)
    ped_arrow = first.entities[1].arrows[0]  # reversing: the arrow points backwards
    assert 2 * math.atan2(ped_arrow.pose.orientation.z, ped_arrow.pose.orientation.w) == \
        pytest.approx(-1.0 + math.pi)
    assert first.entities[1].cubes[0].size.z == pytest.approx(1.75)  # the class default height
    assert first.deletions[0].type == 1  # ALL: each frame replaces the previous one
    (cloud,) = [p for topic, t, p in msgs if topic == "/fusionmot/points" and t == 1_000_000_000]
    data = np.frombuffer(cloud.data, dtype=np.float32).reshape(-1, 4)
    np.testing.assert_array_equal(data, POINTS)
    (cpts,) = [p for topic, _, p in msgs if topic == "/fusionmot/cluster_points"]
    assert np.frombuffer(cpts.data, np.float32).reshape(-1, 4)[:, 3].tolist() == [0.0, 0.0]
    (tf,) = [p for topic, _, p in msgs if topic == "/tf"]
    assert (tf.parent_frame_id, tf.child_frame_id, tf.translation.x) == ("odom", "base_link",
                                                                         5.0)
    (dets,) = [p for topic, _, p in msgs if topic == "/fusionmot/detections"]
    assert len(dets.entities) == 2 and len(dets.entities[0].lines[0].points) == 24


def test_foxglove_failure_leaves_no_output(tmp_path):
    pytest.importorskip("foxglove")
    from fusionmot.io import FoxgloveWriter

    with pytest.raises(RuntimeError):
        with FoxgloveWriter(tmp_path / "tracks.mcap") as out:
            out.write_frame(1.0, TRACKS)
            raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------------------ rerun

def read_rrd(path):
    import rerun as rr

    rows: dict[str, int] = {}
    batches: dict[str, list] = {}
    for chunk in rr.chunk.RrdReader(path).stream():
        if chunk.is_static:
            continue
        rows[chunk.entity_path] = rows.get(chunk.entity_path, 0) + chunk.num_rows
        batches.setdefault(chunk.entity_path, []).append(chunk.to_record_batch())
    return rows, batches


def column(batches, name):
    """The values of a component column over an entity's chunks (a Clear chunk has none)."""
    return [v for b in batches if name in b.schema.names for v in b.column(name).to_pylist()]


def test_rerun_rrd(tmp_path):
    pytest.importorskip("rerun")
    from fusionmot.io import RerunWriter

    img = np.zeros((CALIB.height, CALIB.width, 3), np.uint8)
    path = tmp_path / "run.rrd"
    with RerunWriter(path, calib=CALIB) as out:
        for k in range(3):
            out.write_frame(2.0 + 0.1 * k, TRACKS, points=POINTS, clusters=CLUSTERS,
                            detections=DETS, image=img)
        out.write_frame(2.3, [], points=POINTS)
    rows, batches = read_rrd(path)
    assert rows == {"/world/tracks": 4, "/world/tracks/velocity": 4, "/speed/3": 3,
                    "/speed/7": 3, "/world/points": 4, "/world/clusters": 3,
                    "/world/detections": 3, "/camera/image": 3, "/camera/image/tracks": 3}
    centers = column(batches["/world/tracks"], "Boxes3D:centers")
    np.testing.assert_allclose(centers[0], [[10.0, 1.0, 0.8], [6.0, -2.0, 0.875]], rtol=1e-6)
    assert column(batches["/world/tracks"], "Boxes3D:labels")[0] == ["3 car", "7 pedestrian"]
    assert column(batches["/speed/3"], "Scalars:scalars") == [[5.0]] * 3
    times = column(batches["/speed/7"], "time")
    assert [t.total_seconds() for t in times] == pytest.approx([2.0, 2.1, 2.2])
    boxes = column(batches["/camera/image/tracks"], "Boxes2D:centers")[0]
    expected = CALIB.box_to_image(Box3D(x=10.0, y=1.0, z=0.8, l=4.0, w=1.8, h=1.5, psi=0.2))
    np.testing.assert_allclose(boxes[0], [(expected[0] + expected[2]) / 2,
                                          (expected[1] + expected[3]) / 2], atol=1e-3)
    assert len(column(batches["/world/clusters"], "Points3D:positions")[0]) == 3


def test_rerun_failure_leaves_no_output(tmp_path):
    pytest.importorskip("rerun")
    from fusionmot.io import RerunWriter

    with pytest.raises(RuntimeError):
        with RerunWriter(tmp_path / "run.rrd") as out:
            out.write_frame(1.0, TRACKS, points=POINTS)
            raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []


def test_rerun_epoch_times_go_on_a_timestamp_timeline(tmp_path):
    pytest.importorskip("rerun")
    from fusionmot.io import RerunWriter

    with RerunWriter(tmp_path / "run.rrd") as out:
        out.write_frame(1.7e9, [CAR])
        out.write_frame(1.7e9 + 0.5, [CAR])
        with pytest.raises(ValueError, match="goes back in time"):
            out.write_frame(1.7e9, [CAR])
    _, batches = read_rrd(tmp_path / "run.rrd")
    times = column(batches["/speed/3"], "time")
    assert [t.timestamp() for t in times] == pytest.approx([1.7e9, 1.7e9 + 0.5])
