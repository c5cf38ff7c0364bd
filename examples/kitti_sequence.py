"""Track one KITTI sequence from published PointRCNN detections, one step at a time.

This is what ``fusionmot kitti`` does for each sequence (``fusionmot.apps.kitti.track_sequence``),
with the frame loop written out so you can change any step: read the calibration, the ego speeds
and the detections (each 3D box a ``CameraMeasurement`` in the ego (IMU) frame), step one tracker
over all classes, turn its tracks into KITTI result rows, write and evaluate them. It calls the
same library functions with the same packaged ``configs/kitti.yaml``, so its table equals that of
``fusionmot kitti --split SEQMAP`` on a seqmap holding this sequence alone (without ``--use-2d``).
Run from any directory, naming the KITTI folder (tracking/training, detections and seqmaps) with
``--data`` or the ``FUSIONMOT_KITTI_DATA`` environment variable, as for ``fusionmot kitti``::

    python examples/kitti_sequence.py --data /path/to/kitti --seq 0000
"""

from __future__ import annotations

import argparse
from pathlib import Path

from fusionmot import Tracker
from fusionmot.apps.kitti import (
    KITTI_DATA_ENV,
    kitti_data_dir,
    kitti_tracker_config,
    load_config,
    load_sequence,
    tracks_to_rows,
)
from fusionmot.datasets.kitti import KITTI_DT, KittiResult, read_seqmap, write_tracking_results
from fusionmot.eval.kitti import evaluate_kitti, format_table


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", help=f"KITTI folder (default: ${KITTI_DATA_ENV})")
    parser.add_argument("--seq", default="0000", help="sequence (default: 0000)")
    parser.add_argument("--out", default="runs/example_kitti",
                        help="output folder (default: runs/example_kitti)")
    args = parser.parse_args()
    try:
        data = kitti_data_dir(args.data)
    except ValueError as exc:
        parser.error(str(exc))
    n_frames = dict(read_seqmap(data / "seqmaps" / "all.seqmap")).get(args.seq)
    if n_frames is None:
        parser.error(f"sequence {args.seq!r} is not in {data / 'seqmaps' / 'all.seqmap'}")

    tracker_cfg, run_cfg = load_config()  # the packaged configs/kitti.yaml
    # calib (camera-rect <-> velodyne <-> ego), EgoMotion(v=vf, vy=vl, omega=wu) per frame and,
    # per frame, the detections above kitti.detectors.pointrcnn.min_score as CameraMeasurements
    seq = load_sequence(data, args.seq, n_frames, "pointrcnn", run_cfg)
    # one tracker for Car and Pedestrian; a detection only updates a track of its own class
    tracker = Tracker(kitti_tracker_config(tracker_cfg, run_cfg.classes, seq.birth_min_score))
    rows: list[KittiResult] = []
    for frame in range(seq.n_frames):
        tracks = tracker.step(frame * KITTI_DT, ego=seq.ego[frame], lidar=[],
                              camera=seq.measurements[frame])
        # confirmed tracks updated this frame, with a score above kitti...output_min_score:
        # their 3D box in camera coordinates and a 2D box (kitti.box2d: blend of the
        # detection's box and the track's projected box, pedestrians narrowed)
        rows += tracks_to_rows(frame, tracks, seq, run_cfg)

    out = Path(args.out)
    write_tracking_results(out / "data" / f"{args.seq}.txt", rows)
    print(f"wrote {len(rows)} rows to {out / 'data' / f'{args.seq}.txt'}")
    labels = data / "tracking" / "training" / "label_02"
    if (labels / f"{args.seq}.txt").is_file():
        print(format_table(evaluate_kitti(out, labels, [(args.seq, n_frames)]),
                           keys=("HOTA", "DetA", "AssA", "LocA", "MOTA", "IDSW")))


if __name__ == "__main__":
    main()
