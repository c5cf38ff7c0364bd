"""End to end on one core: one real KITTI frame through the CNN, the LiDAR stage and a tracker
step, against a 50 ms budget (20 Hz).

The frame is KITTI tracking sequence 0000, frame 0 of the shared data: the Velodyne scan
``velodyne/0000/000000.bin`` (123,397 points), the left colour image
``image_02/0000/000000.png`` (1242 x 375), the calibration ``calib/0000.txt`` and the ego
motion of ``oxts/0000.txt``'s first line (all read with :mod:`fusionmot.datasets.kitti`; the
points are put in the ego = IMU frame that the camera calibration also uses). It goes through
:class:`fusionmot.pipeline.Pipeline` as is: ``MonoDetector.pretrained`` (``--camera``, by
default the ONNX Runtime backend, torch when onnxruntime is missing), ``LidarProcessor()``
(default config) and ``Tracker(TrackerConfig(mode="fused"))``, fed the CNN's detections and
the clusters' measurements. Each stage is timed from outside by a thin wrapper around the
object the pipeline calls (``detect``, ``process``, ``step``); "glue" is the rest of
``Pipeline.step`` (the clusters' ``to_measurement`` and the lists).

The same frame is stepped ``--warmup`` times (numba compiles the LiDAR kernels on the first
call; the tracker confirms its tracks), then ``--repeats`` times, at 0.1 s intervals, so the
tracker step is the steady one: predict, the three association stages, updates. The shipped
CNN was trained on renders only, so on this real image its detections are many and mostly
wrong (the timing is what counts here; ``fusionmot eval-detector`` scores it).

One thread everywhere: the OpenMP/BLAS pools and numba (``NUMBA_NUM_THREADS=1``) are set
before anything is imported, ``torch.set_num_threads(1)``, ONNX Runtime one intra-op thread,
the process pinned to one CPU. Wall-clock ``time.perf_counter``; the table shows min and
median over the repeats and each stage's share of the budget; the load average is printed
before and after (the machine may be shared). Run::

    .venv/bin/python benchmarks/bench_pipeline.py --data ../shared/data
    .venv/bin/python benchmarks/bench_pipeline.py --camera torch --repeats 50
"""

from __future__ import annotations

import os

for _var in (
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
    "NUMEXPR_NUM_THREADS",
    "NUMBA_NUM_THREADS",
    "VECLIB_MAXIMUM_THREADS",
):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import importlib.util  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402
import torch  # noqa: E402

from fusionmot import Tracker, TrackerConfig  # noqa: E402
from fusionmot.camera import DetectorConfig, MonoDetector  # noqa: E402
from fusionmot.datasets.kitti import read_calib, read_image, read_oxts, read_velodyne  # noqa: E402
from fusionmot.lidar import LidarProcessor  # noqa: E402
from fusionmot.pipeline import Pipeline  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
DEFAULT_DATA = Path(os.environ.get("FUSIONMOT_SHARED_DATA", REPO.parent / "shared" / "data"))
BUDGET_MS = 50.0
CAMERAS = {
    "onnx": DetectorConfig(backend="onnx"),
    "torch": DetectorConfig(),
    "torch-bf16": DetectorConfig(precision="bfloat16"),
}


class _Clock:
    """Times the calls of one method of the object it wraps (the rest is passed through)."""

    def __init__(self, inner: Any, method: str) -> None:
        self._inner, self._method, self.times = inner, method, []

    def __getattr__(self, name: str) -> Any:
        target = getattr(self._inner, name)
        if name != self._method:
            return target

        def timed(*args: Any, **kwargs: Any) -> Any:
            t0 = time.perf_counter()
            out = target(*args, **kwargs)
            self.times.append(time.perf_counter() - t0)
            return out

        return timed


def _load() -> str:
    one, five, _ = os.getloadavg()
    return f"load average {one:.2f} (1 min), {five:.2f} (5 min) on {os.cpu_count()} CPUs"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA, help="the shared data folder")
    default_camera = "onnx" if importlib.util.find_spec("onnxruntime") else "torch"
    ap.add_argument("--camera", choices=tuple(CAMERAS), default=default_camera,
                    help=f"detector backend (default here: {default_camera})")  # fmt: skip
    ap.add_argument("--warmup", type=int, default=5, help="untimed steps first")
    ap.add_argument("--repeats", type=int, default=30, help="timed steps")
    ap.add_argument("--json", help="write the table as JSON here")
    args = ap.parse_args()
    if args.warmup < 1 or args.repeats < 1:
        sys.exit("--warmup and --repeats must be >= 1")
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    torch.set_num_threads(1)
    load_before = _load()

    root = args.data / "kitti" / "tracking" / "training"
    paths = {
        "image": root / "image_02" / "0000" / "000000.png",
        "scan": root / "velodyne" / "0000" / "000000.bin",
        "calib": root / "calib" / "0000.txt",
        "oxts": root / "oxts" / "0000.txt",
    }
    missing = [str(p) for p in paths.values() if not p.is_file()]
    if missing:
        sys.exit(f"KITTI files not found (use --data): {missing}")
    kitti_calib = read_calib(paths["calib"])
    image = read_image(paths["image"])
    calib = kitti_calib.camera_calib(image.shape[1], image.shape[0])
    points = read_velodyne(paths["scan"], kitti_calib)  # ego (IMU) frame, as the camera's
    ego = read_oxts(paths["oxts"])[0]

    t0 = time.perf_counter()
    detector = _Clock(MonoDetector.pretrained(CAMERAS[args.camera]), "detect")
    t_build = time.perf_counter() - t0
    lidar = _Clock(LidarProcessor(), "process")
    tracker = _Clock(Tracker(TrackerConfig(mode="fused")), "step")
    pipe = Pipeline(lidar, detector, tracker)  # type: ignore[arg-type]

    totals: list[float] = []
    first_ms = 0.0
    for k in range(args.warmup + args.repeats):
        t0 = time.perf_counter()
        tracks = pipe.step(0.1 * k, ego, points=points, image=image, calib=calib)
        dt = time.perf_counter() - t0
        if k == 0:
            first_ms = 1e3 * dt
        if k >= args.warmup:
            totals.append(dt)
    n = args.repeats
    stage_times = {
        f"camera CNN ({args.camera})": detector.times[-n:],
        "LiDAR stage": lidar.times[-n:],
        "tracker step (fused)": tracker.times[-n:],
    }
    glue = [tot - sum(s[i] for s in stage_times.values()) for i, tot in enumerate(totals)]
    stage_times["glue"] = glue
    stage_times["total (Pipeline.step)"] = totals

    print(f"KITTI 0000/000000: {len(points)} points, image {image.shape[1]}x{image.shape[0]}; "
          f"{len(pipe.last.camera)} camera detections, {len(pipe.last.lidar)} LiDAR clusters, "
          f"{len(tracks)} confirmed tracks at the last step")  # fmt: skip
    print(f"torch {torch.__version__}, {torch.get_num_threads()} thread, numba 1 thread, pinned "
          f"to 1 CPU; detector built in {t_build:.1f} s; first step (numba compiling) "
          f"{first_ms:.0f} ms; {args.warmup} warm-up + {n} timed steps")  # fmt: skip
    print(f"before: {load_before}; after: {_load()}")
    print(f"{'stage':<28}{'min ms':>9}{'median ms':>11}{'% of 50 ms (median)':>22}")
    rows = []
    for name, times in stage_times.items():
        lo, med = 1e3 * min(times), 1e3 * float(np.median(times))
        print(f"{name:<28}{lo:>9.1f}{med:>11.1f}{100 * med / BUDGET_MS:>21.0f}%")
        rows.append({"stage": name, "min_ms": lo, "median_ms": med})
    med_total = 1e3 * float(np.median(totals))
    verdict = "within" if med_total <= BUDGET_MS else "over"
    print(f"median total {med_total:.1f} ms: {verdict} the {BUDGET_MS:.0f} ms budget (20 Hz)")
    if args.json:
        with open(args.json, "w") as fh:
            out = {"camera": args.camera, "rows": rows, "budget_ms": BUDGET_MS,
                   "load_before": load_before, "load_after": _load()}  # fmt: skip
            json.dump(out, fh, indent=2)


if __name__ == "__main__":
    main()
