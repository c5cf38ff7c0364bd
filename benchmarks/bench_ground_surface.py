"""Cost of the LiDAR ground surface for the camera (:class:`fusionmot.lidar.surface.GroundSurface`).

On the real KITTI HDL-64E scans that ``bench_lidar.py`` uses, one core: the processor's ground
mask (:meth:`fusionmot.lidar.LidarProcessor.ground_mask`, not timed here; see
``bench_lidar.py``) splits each scan, then

(a) ``surface``: :meth:`GroundSurface.from_points` with the non-ground points as obstacles
    (clearance, cells, raised-node test, triangulation);
(b) ``query``: the surface at 4800 points (the crop rows of 100 refiner crops, 48 rows each);
(c) ``griddata``: the baseline, :class:`scipy.interpolate.LinearNDInterpolator` built on every
    ground point (no cells, no outlier handling) and queried at the same points.

Thread pools are limited to one thread and the process pinned to one CPU. The table shows the
median over scans of the per-scan minimum over ``--repeats`` runs (wall clock), and the ratio of
the baseline's build + query time to the surface's. Run::

    .venv/bin/python benchmarks/bench_ground_surface.py
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from scipy.interpolate import LinearNDInterpolator  # noqa: E402

from fusionmot.lidar import LidarProcessor  # noqa: E402
from fusionmot.lidar.io import read_kitti_bin  # noqa: E402
from fusionmot.lidar.surface import GroundSurface  # noqa: E402

HERE = Path(__file__).resolve().parent
REPO = HERE.parent


def _min_ms(fn, repeats: int) -> float:
    fn()
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return 1e3 * best


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=REPO.parent / "shared" / "data")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    sys.path.insert(0, str(HERE))
    from bench_lidar import scan_paths  # the same 7 scans

    proc = LidarProcessor()
    rng = np.random.default_rng(0)
    q = np.column_stack([rng.uniform(5.0, 45.0, 4800), rng.uniform(-10.0, 10.0, 4800)])
    rows: dict[str, list[float]] = {"surface": [], "query": [], "griddata": []}
    nodes, n_ground = [], []
    for path in scan_paths(args.data):
        pts = read_kitti_bin(path)
        mask = proc.ground_mask(pts)  # KITTI .bin rows are finite
        ground, obstacles = pts[mask, :3].astype(float), pts[~mask, :3].astype(float)
        surface = GroundSurface.from_points(ground, obstacles=obstacles)
        nodes.append(len(surface))
        n_ground.append(len(ground))
        rows["surface"].append(_min_ms(
            lambda g=ground, o=obstacles: GroundSurface.from_points(g, obstacles=o), args.repeats))
        rows["query"].append(_min_ms(lambda s=surface: s(q[:, 0], q[:, 1]), args.repeats))
        rows["griddata"].append(_min_ms(
            lambda g=ground: LinearNDInterpolator(g[:, :2], g[:, 2])(q), max(1, args.repeats // 2)))
    med = {k: float(np.median(v)) for k, v in rows.items()}
    print(f"{len(nodes)} KITTI scans, {int(np.median(n_ground))} ground points and "
          f"{int(np.median(nodes))} surface nodes per scan (medians); one core, min of "
          f"{args.repeats} runs, median over scans")
    print(f"{'stage':<12}{'ms':>9}")
    for k, v in med.items():
        print(f"{k:<12}{v:>9.1f}")
    ours = med["surface"] + med["query"]
    print(f"surface + query {ours:.1f} ms, griddata baseline {med['griddata']:.1f} ms: "
          f"x{med['griddata'] / ours:.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
