"""Track one KITTI sequence from published PointRCNN detections, the long way round.

This is what ``fusionmot kitti`` does for every sequence, written out so you can change any
step: read the calibration and the ego speeds, turn each 3D detection into a
``CameraMeasurement`` in the ego (IMU) frame, step a tracker per class, and write KITTI result
rows. Run from any directory, naming the KITTI folder (tracking/training and detections)
with ``--data`` or the ``FUSIONMOT_KITTI_DATA`` environment variable, as for ``fusionmot kitti``::

    python examples/kitti_sequence.py --data /path/to/kitti --seq 0000

and evaluate what it wrote with ``fusionmot.eval.kitti.evaluate_kitti``.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from fusionmot import CameraMeasurement, Tracker
from fusionmot.apps.kitti import KITTI_DATA_ENV, kitti_data_dir, load_config
from fusionmot.datasets.kitti import (
    KITTI_DT,
    KittiResult,
    ego_box_to_kitti,
    group_by_frame,
    read_calib,
    read_detections,
    read_oxts,
    sigmoid,
    write_tracking_results,
)
from fusionmot.eval.kitti import evaluate_kitti, format_table
from fusionmot.geometry import Box3D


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

    seq, out = args.seq, Path(args.out)
    root = data / "tracking" / "training"
    calib = read_calib(root / "calib" / f"{seq}.txt")  # camera-rect <-> velodyne <-> ego (IMU)
    camera = calib.camera_calib()  # P2 and T_cam_ego, for projecting boxes into image_02
    ego = read_oxts(root / "oxts" / f"{seq}.txt")  # EgoMotion(v=vf, vy=vl, omega=wu) per frame
    n_frames = len(ego)

    tracker_cfg, run_cfg = load_config()  # the packaged configs/kitti.yaml
    settings = run_cfg.detectors["pointrcnn"]
    rows: list[KittiResult] = []
    for cls in ("car", "pedestrian"):
        # One tracker per class, so a detection only ever updates a track of its own class.
        params = dataclasses.replace(
            tracker_cfg.params(cls), birth_min_score=settings.birth_min_score.get(cls, 0.95)
        )
        tracker = Tracker(tracker_cfg.replace(classes=(cls,), default_class=cls,
                                              per_class={cls: params}))
        dets = read_detections(data / "detections" / "pointrcnn" / cls.capitalize() / f"{seq}.txt")
        dets = [d for d in dets if d.score >= settings.min_score[cls]]
        for frame, frame_dets in enumerate(group_by_frame(dets, n_frames)):
            measurements = []
            for d in frame_dets:
                box = d.to_ego(calib)  # Box3D in the ego frame: centre, (l, w, h), psi
                measurements.append(CameraMeasurement(
                    x=box.x, y=box.y, psi=box.psi, cls=cls, score=sigmoid(d.score),
                    dims=(box.l, box.w, box.h), z=box.z, box2d=d.bbox))
            tracks = tracker.step(frame * KITTI_DT, ego=ego[frame], camera=measurements)
            for trk in tracks:
                if trk.last_update == "none":
                    continue  # write only tracks a detection updated this frame
                l, w, h = trk.dims
                box = Box3D(x=trk.state[0], y=trk.state[1], z=trk.z, l=l, w=w, h=h,
                            psi=trk.state[2])
                box2d = camera.box_to_image(box)  # the track's own box, projected and clipped
                if box2d is None:
                    continue
                h, w, l, x, y, z, ry = ego_box_to_kitti(box, calib)
                track_id = trk.id + (0 if cls == "car" else 1_000_000)
                rows.append(KittiResult(frame, track_id, cls.capitalize(), tuple(box2d),
                                        h, w, l, x, y, z, ry, trk.score))
    write_tracking_results(out / "data" / f"{seq}.txt", rows)
    print(f"wrote {len(rows)} rows to {out / 'data' / f'{seq}.txt'}")
    labels = root / "label_02"
    if (labels / f"{seq}.txt").is_file():
        print(format_table(evaluate_kitti(out, labels, [(seq, n_frames)]),
                           keys=("HOTA", "DetA", "AssA", "LocA", "MOTA", "IDSW")))


if __name__ == "__main__":
    main()
