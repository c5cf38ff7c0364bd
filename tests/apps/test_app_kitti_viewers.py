"""``fusionmot kitti --mcap --rerun``: per-sequence viewer files of the tracks it wrote."""

from __future__ import annotations

import math
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from fusionmot.apps.viewers import integrate_poses
from fusionmot.cli import main
from fusionmot.types import EgoMotion


def test_dead_reckoning_of_the_oxts_speeds() -> None:
    """A quarter turn in 20 steps of 0.1 s, each 0.5 m along the heading at its start (the
    motion over the interval, in the previous body axes), then 0.2 m sideways."""
    n, dpsi = 20, math.pi / 2 / 20
    ego = [EgoMotion(0.0, 0.0)] + [EgoMotion(5.0, dpsi / 0.1)] * n + [
        EgoMotion(0.0, 0.0, vy=2.0)]
    poses = integrate_poses(ego, 0.1)
    assert poses[0] == (0.0, 0.0, 0.0) and len(poses) == n + 2
    headings = dpsi * np.arange(n)
    x, y, yaw = poses[n]
    assert yaw == pytest.approx(math.pi / 2, abs=1e-12)
    assert (x, y) == pytest.approx((0.5 * np.cos(headings).sum(), 0.5 * np.sin(headings).sum()),
                                   abs=1e-12)
    x2, y2, _ = poses[n + 1]  # 0.2 m to the left of a heading of +90 deg: towards -x
    assert (x2 - x, y2 - y) == pytest.approx((-0.2, 0.0), abs=1e-12)


@pytest.mark.shared_data
def test_kitti_viewer_files_hold_the_written_tracks(shared_data: Path, tmp_path: Path,
                                                   capsys) -> None:
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    from fusionmot.apps import kitti as app
    from fusionmot.datasets.kitti import read_tracking_labels, write_tracking_results

    kitti = shared_data / "kitti"
    seqmap = tmp_path / "one.seqmap"
    seqmap.write_text("0000 empty 000000 000154\n")
    out = tmp_path / "run"
    assert main(["kitti", "--data", str(kitti), "--split", str(seqmap), "--out", str(out),
                 "--mcap", "--rerun", "--no-progress"]) == 0
    assert "wrote 2 viewer files" in capsys.readouterr().out
    # the viewer's tracker is the command's: the same rows, byte for byte
    tracker_cfg, run_cfg = app.load_config()
    seq = app.load_sequence(kitti, "0000", 154, "pointrcnn", run_cfg)
    rows = [r for frame in app.sequence_frames(seq, tracker_cfg, run_cfg) for r in frame.rows]
    write_tracking_results(tmp_path / "again.txt", rows)
    assert (tmp_path / "again.txt").read_bytes() == (out / "data" / "0000.txt").read_bytes()
    per_frame = Counter(r.frame for r in read_tracking_labels(out / "data" / "0000.txt"))

    entities: dict[str, list[int]] = {}
    with open(out / "0000" / "tracks.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, channel, message, proto in reader.iter_decoded_messages():
            n = len(proto.entities) if hasattr(proto, "entities") else 1
            entities.setdefault(channel.topic, []).append(n)
            if channel.topic == "/fusionmot/tracks":
                assert message.log_time == round(1e8 * (len(entities[channel.topic]) - 1))
    assert set(entities) == {"/fusionmot/tracks", "/fusionmot/detections", "/tf"}
    assert len(entities["/tf"]) == 154
    assert entities["/fusionmot/tracks"] == [per_frame.get(k, 0) for k in range(154)]
    assert entities["/fusionmot/detections"] == [len(m) for m in seq.measurements]
    assert sum(entities["/fusionmot/tracks"]) > 500

    rr = pytest.importorskip("rerun")
    rows_per_entity: Counter[str] = Counter()
    for chunk in rr.chunk.RrdReader(out / "0000" / "run.rrd").stream():
        if not chunk.is_static:
            rows_per_entity[chunk.entity_path] += chunk.num_rows
    assert rows_per_entity["/world/tracks"] == 154
    assert rows_per_entity["/world/detections"] == 154
    assert rows_per_entity["/camera/image"] == 1  # the data has frame 0 of sequence 0000
    assert rows_per_entity["/camera/image/tracks"] == 1
    assert "/world/points" not in rows_per_entity
    np.testing.assert_equal(sorted(p.name for p in (out / "0000").iterdir()),
                            ["run.rrd", "tracks.mcap"])
