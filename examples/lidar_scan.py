"""Process one real KITTI scan into LiDAR measurements and (optionally) draw it.

The paper's Figure "Output example of the LiDAR processing module", for KITTI tracking
sequence 0000 frame 0: ground points grey, each cluster a colour, cluster positions as black
crosses, the frame-0 labelled boxes in red. Run from any directory; the KITTI folder comes
from ``--data`` or the ``FUSIONMOT_KITTI_DATA`` environment variable (as for ``fusionmot kitti``)::

    python examples/lidar_scan.py --data /path/to/kitti             # prints the clusters
    python examples/lidar_scan.py --plot lidar_scan.png             # + a bird's-eye view PNG
    python examples/lidar_scan.py --bin some.bin                    # any .bin (Velodyne frame)
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from fusionmot.apps.kitti import KITTI_DATA_ENV, kitti_data_dir
from fusionmot.lidar import LidarConfig, LidarProcessor
from fusionmot.lidar.io import read_kitti_bin


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--bin", type=Path, default=None,
                    help="a KITTI .bin (default: DATA's sequence 0000, frame 0, with its labels)")
    ap.add_argument("--data", default=None,
                    help=f"KITTI folder with tracking/training (default: ${KITTI_DATA_ENV})")
    ap.add_argument("--config", type=Path, default=None, help="YAML with a lidar: section")
    ap.add_argument("--plot", type=Path, default=None, help="write a bird's-eye-view PNG here")
    ap.add_argument("--range", type=float, default=40.0, help="plot half-width [m]")
    args = ap.parse_args()

    cfg = LidarConfig.from_yaml(args.config) if args.config else LidarConfig()
    boxes = []
    if args.bin is None:
        # the default scan comes with calibration and labels: work in the ego (IMU) frame
        from fusionmot.datasets.kitti import read_calib, read_tracking_labels, read_velodyne

        try:
            seq = kitti_data_dir(args.data) / "tracking" / "training"
        except ValueError as exc:
            ap.error(f"{exc}, or give a scan with --bin")
        calib = read_calib(seq / "calib" / "0000.txt")
        points = read_velodyne(seq / "velodyne" / "0000" / "000000.bin", calib)
        labels = read_tracking_labels(seq / "label_02" / "0000.txt")
        boxes = [(o.type, o.to_ego(calib)) for o in labels if o.frame == 0 and not o.is_dontcare]
    else:
        points = read_kitti_bin(args.bin)  # Velodyne frame (the method does not mind)

    proc = LidarProcessor(cfg)
    clusters = proc.process(points)
    s = proc.last_stats
    print(
        f"{s['n_input']} points, {s['n_ground']} ground, {s['n_candidates']} clustered, "
        f"{len(clusters)} clusters in {s['t_total_ms']:.1f} ms"
    )
    print("   x [m]    y [m]  points  z_min  z_max")
    for c in clusters[:25]:
        print(f"{c.x:8.2f} {c.y:8.2f} {c.n_points:7d} {c.z_min:6.2f} {c.z_max:6.2f}")
    if len(clusters) > 25:
        print(f"... {len(clusters) - 25} more")
    measurements = [c.to_measurement() for c in clusters]  # what the tracker receives
    print(f"first measurement: {measurements[0] if measurements else None}")

    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        ground = proc.ground_mask(points)
        fig, ax = plt.subplots(figsize=(8, 8))
        g = points[ground]
        ax.scatter(g[:, 0], g[:, 1], s=0.2, c="0.8", linewidths=0)
        rng = np.random.default_rng(0)
        for c in clusters:
            ax.scatter(c.points[:, 0], c.points[:, 1], s=0.5, color=rng.uniform(0.1, 0.9, 3))
        xy = np.array([[c.x, c.y] for c in clusters]).reshape(-1, 2)
        ax.scatter(xy[:, 0], xy[:, 1], marker="x", c="k", s=20, label="cluster positions")
        for kind, b in boxes:
            fp = np.vstack([b.footprint(), b.footprint()[:1]])
            ax.plot(fp[:, 0], fp[:, 1], "r-", lw=1.2)
            ax.text(b.x, b.y + 1.2, kind, color="r", fontsize=7, ha="center")
        r = args.range
        ax.set(
            xlim=(-r, r),
            ylim=(-r, r),
            aspect="equal",
            xlabel="x [m] (forward)",
            ylabel="y [m] (left)",
            title="LiDAR processing: ground (grey), clusters, labels (red)",
        )
        ax.legend(loc="upper right")
        fig.savefig(args.plot, dpi=150, bbox_inches="tight")
        print(f"wrote {args.plot}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
