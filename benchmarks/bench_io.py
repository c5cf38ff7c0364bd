"""Speed of fusionmot.io on one core: PointCloud2 decoding and reading whole bags.

(a) ``decode_pointcloud2`` on a real KITTI HDL-64E scan (~124k points, ``lidar/kitti_odometry_00``
    of the shared data) in three layouts: the plain ``x y z intensity`` float32 one (16-byte
    points), a padded Velodyne-driver-like one (32-byte points: ``x y z`` float32, a hole,
    ``intensity`` float32 at 16, ``ring`` uint16, ``time`` float32) and a big-endian copy of the
    plain one; against a naive per-point ``struct.unpack_from`` loop with the same NaN filter,
    measured in the same run. Target: at most 2 ms per cloud.
(b) Reading and decoding a whole generated recording with :meth:`Recording.events` (LiDAR
    10 Hz from the KITTI scans, a 1242x375 camera at 10 Hz with CameraInfo, five 3D detections
    per frame, odometry at 100 Hz, TF), in every bag format, against the recording's duration.
    The camera is written as raw ``rgb8`` images (and once as JPEG). Opening (rosbags reads the
    index and compiles its deserialisers, the TF pass, the first CameraInfo) is timed apart from
    iterating the events. Target: at least 20x faster than real time.

Thread pools are limited to one thread and the process is pinned to one CPU before numpy is
imported. Each timing is the minimum over ``--repeats`` runs (min-of-N filters out the other
users of a shared machine). Run::

    .venv/bin/python benchmarks/bench_io.py --data ../shared/data      # ~3 min
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
             "NUMEXPR_NUM_THREADS", "VECLIB_MAXIMUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import math  # noqa: E402
import shutil  # noqa: E402
import struct  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402
from types import SimpleNamespace  # noqa: E402

import numpy as np  # noqa: E402

from fusionmot.geometry import CameraCalib, make_transform  # noqa: E402
from fusionmot.io import (  # noqa: E402
    BAG_FORMATS,
    BagWriter,
    PointFieldSpec,
    Recording,
    RecordingConfig,
    decode_pointcloud2,
    pack_pointcloud2,
)
from fusionmot.io.pointcloud import FLOAT32, UINT16  # noqa: E402
from fusionmot.lidar.io import read_kitti_bin  # noqa: E402
from fusionmot.types import CameraMeasurement  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
DEFAULT_DATA = Path(os.environ.get("FUSIONMOT_SHARED_DATA", REPO.parent / "shared" / "data"))

PADDED = [PointFieldSpec("x", 0, FLOAT32), PointFieldSpec("y", 4, FLOAT32),
          PointFieldSpec("z", 8, FLOAT32), PointFieldSpec("intensity", 16, FLOAT32),
          PointFieldSpec("ring", 20, UINT16), PointFieldSpec("time", 24, FLOAT32)]


def naive_decode(msg: SimpleNamespace) -> np.ndarray:
    """The baseline: one ``struct.unpack_from`` per point, NaN points skipped."""
    offsets = {f.name: f.offset for f in msg.fields}
    order = ">" if msg.is_bigendian else "<"
    fmt = [struct.Struct(order + "f") for _ in range(4)]
    offs = [offsets[n] for n in ("x", "y", "z", "intensity")]
    data = bytes(msg.data)
    out = []
    for r in range(msg.height):
        for c in range(msg.width):
            base = r * msg.row_step + c * msg.point_step
            p = [s.unpack_from(data, base + o)[0] for s, o in zip(fmt, offs, strict=True)]
            if all(math.isfinite(v) for v in p):
                out.append(p)
    return np.array(out, dtype=np.float32)


def best_of(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def bench_decode(scan: np.ndarray, repeats: int, naive_repeats: int) -> list[tuple]:
    extra = np.column_stack([scan, np.zeros(len(scan)), np.zeros(len(scan))])
    layouts = {
        "plain x y z i (16 B)": SimpleNamespace(**pack_pointcloud2(scan)),
        "padded Velodyne (32 B)": SimpleNamespace(**pack_pointcloud2(
            extra, fields=PADDED, point_step=32)),
        "big-endian (16 B)": SimpleNamespace(**pack_pointcloud2(scan, big_endian=True)),
    }
    rows = []
    for name, msg in layouts.items():
        ours, _ = decode_pointcloud2(msg)
        ref = naive_decode(msg)
        if not np.array_equal(ours, ref):
            raise SystemExit(f"{name}: fusionmot and the naive loop disagree")
        t_ours = best_of(lambda m=msg: decode_pointcloud2(m), repeats)
        t_naive = best_of(lambda m=msg: naive_decode(m), naive_repeats)
        rows.append((name, len(ours), t_ours * 1e3, t_naive * 1e3, t_naive / t_ours))
    return rows


def write_recording(path: Path, fmt: str, scans: list[np.ndarray], image: np.ndarray,
                    seconds: float, jpeg: bool) -> float:
    """A recording of ``seconds`` of data; returns its duration (first to last stamp) [s]."""
    calib = CameraCalib.from_fov(image.shape[1], image.shape[0], 1.4, mount_x=1.5)
    T_base_velo = make_transform(np.eye(3), [0.8, 0.0, 1.73])
    t0 = 1.7e9
    n = int(round(seconds * 10))
    with BagWriter(path, fmt) as bag:
        bag.write_tf_static([("base_link", "velodyne", T_base_velo),
                             ("base_link", "camera", calib.T_ego_cam)], t0)
        for i in range(n):
            t = t0 + 0.1 * i
            bag.write_pointcloud("/velodyne_points", t, scans[i % len(scans)], "velodyne",
                                 log_time=t + 0.03)
            if jpeg:
                bag.write_compressed_image("/camera/image_raw/compressed", t + 0.02, image,
                                           "camera", fmt="jpeg", quality=90, log_time=t + 0.07)
            else:
                bag.write_image("/camera/image_raw", t + 0.02, image, "camera",
                                log_time=t + 0.07)
            bag.write_camera_info("/camera/camera_info", t + 0.02, calib, "camera",
                                  log_time=t + 0.07)
            dets = [CameraMeasurement(x=8.0 + 4 * k, y=k - 2.0, psi=0.1 * k, cls="car",
                                      score=0.8, dims=(4.2, 1.8, 1.5), z=0.75) for k in range(5)]
            bag.write_detections("/detections", t + 0.02, dets, "base_link", class_ids={"car": 0},
                                 log_time=t + 0.12)
            for k in range(10):
                bag.write_odometry("/odom", t + 0.01 * k, 8.0, 0.02, pose=(0.8 * i, 0.0, 0.0))
    return (n - 1) * 0.1 + 0.09


def read_all(path: Path) -> tuple[int, float, float, float, float]:
    """Events read; wall and CPU seconds to open (topics, types, TF, calibration); wall and CPU
    seconds to iterate the events."""
    w0, c0 = time.perf_counter(), time.process_time()
    with Recording(path, RecordingConfig(class_map={"car": "car", "0": "car"})) as rec:
        rec.tf  # noqa: B018 - built here by the first events() anyway
        rec.camera_info()
        w1, c1 = time.perf_counter(), time.process_time()
        n = sum(1 for _ in rec.events())
        w2, c2 = time.perf_counter(), time.process_time()
    return n, w1 - w0, c1 - c0, w2 - w1, c2 - c1


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA, help="the shared data folder")
    ap.add_argument("--repeats", type=int, default=30, help="runs per decode timing")
    ap.add_argument("--naive-repeats", type=int, default=2, help="runs of the naive loop")
    ap.add_argument("--bag-repeats", type=int, default=3, help="runs per whole-bag timing")
    ap.add_argument("--seconds", type=float, default=10.0, help="length of the generated bags")
    ap.add_argument("--cpu", type=int, default=None, help="CPU to pin to (default: the first "
                                                           "allowed)")
    args = ap.parse_args(argv)
    cpus = sorted(os.sched_getaffinity(0))
    cpu = cpus[0] if args.cpu is None else args.cpu
    os.sched_setaffinity(0, {cpu})
    scan_dir = args.data / "lidar" / "kitti_odometry_00"
    scans = [read_kitti_bin(p) for p in sorted(scan_dir.glob("*.bin"))]
    if not scans:
        print(f"no KITTI scans in {scan_dir} (set --data)", file=sys.stderr)
        return 2
    png = args.data / "kitti" / "tracking" / "training" / "image_02" / "0000" / "000000.png"
    import cv2

    bgr = cv2.imread(str(png))
    image = (np.ascontiguousarray(bgr[:, :, ::-1]) if bgr is not None
             else np.random.default_rng(0).integers(0, 256, (375, 1242, 3), dtype=np.uint8))

    print(f"pinned to CPU {cpu}; min over runs; scan {scan_dir / '000000.bin'}")
    print()
    print("PointCloud2 decoding (one cloud)")
    print("| layout | points | fusionmot [ms] | naive struct loop [ms] | ratio |")
    print("|---|---|---|---|---|")
    for name, n, ours, naive, ratio in bench_decode(scans[0], args.repeats, args.naive_repeats):
        print(f"| {name} | {n} | {ours:.3f} | {naive:.0f} | {ratio:.0f}x |")
    print()
    print(f"Reading + decoding a whole recording ({args.seconds:g} s: LiDAR 10 Hz ~124k points, "
          f"camera {image.shape[1]}x{image.shape[0]} 10 Hz, 5 detections 10 Hz, odometry "
          "100 Hz); open = AnyReader, topics, TF, CameraInfo; events = Recording.events()")
    print("| format | camera | size [MB] | events | open wall / CPU [s] | events wall / CPU [s] "
          "| duration [s] | x real time, wall | x real time, CPU | x real time, CPU, events |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    cases = [(fmt, False) for fmt in BAG_FORMATS] + [("ros2-mcap", True)]
    with tempfile.TemporaryDirectory() as tmp:
        for fmt, jpeg in cases:
            path = Path(tmp) / (f"r_{fmt}_{int(jpeg)}" + {"ros1": ".bag",
                                                          "mcap": ".mcap"}.get(fmt, ""))
            duration = write_recording(path, fmt, scans, image, args.seconds, jpeg)
            size = (sum(f.stat().st_size for f in path.iterdir()) if path.is_dir()
                    else path.stat().st_size) / 1e6
            runs = [read_all(path) for _ in range(args.bag_repeats)]
            n = runs[0][0]
            ow, oc, ew, ec = (min(r[i] for r in runs) for i in range(1, 5))
            wall = min(r[1] + r[3] for r in runs)
            cpu = min(r[2] + r[4] for r in runs)
            print(f"| {fmt} | {'jpeg' if jpeg else 'rgb8'} | {size:.0f} | {n} | {ow:.2f} / "
                  f"{oc:.2f} | {ew:.2f} / {ec:.2f} | {duration:.2f} | {duration / wall:.0f}x | "
                  f"{duration / cpu:.0f}x | {duration / ec:.0f}x |")
            shutil.rmtree(path) if path.is_dir() else path.unlink()
    print()
    print("CPU = time.process_time of this (single-threaded, pinned) process, which leaves out "
          "the time other processes held the core.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
