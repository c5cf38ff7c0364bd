"""Speed of the LiDAR pipeline on real KITTI HDL-64E scans, against two baselines, on one core.

Pipelines (same scans, same run, same core):

(a) ``fusionmot``: :class:`fusionmot.lidar.LidarProcessor` with the default config: polar-grid
    local-plane ground removal + exact grid Euclidean clustering + cluster filters (numba).
(b) ``patchwork++ + o3d voxel + DBSCAN``: Patchwork++ ground (``pypatchworkpp``), the same ROI,
    open3d ``voxel_down_sample`` (``--voxel``) then open3d ``cluster_dbscan``.
(c) ``o3d RANSAC + o3d DBSCAN``: open3d ``segment_plane`` ground, the same ROI, open3d
    ``cluster_dbscan`` on every remaining point (the "open3d DBSCAN" of the issue's 10x target).

DBSCAN uses ``eps = cluster_tolerance`` (0.5 m) and ``min_points = 3``. Before numpy, numba and
open3d are imported, every thread pool is limited to one thread (OMP/OpenBLAS/MKL/numba env
vars, ``NUMBA_NUM_THREADS=1``) and the process is pinned to one CPU with
``os.sched_setaffinity``, so all numbers are single-core.

Timings are wall-clock (``time.perf_counter``); each scan is run ``--repeats`` times (the
slow DBSCAN baselines ``--repeats-slow`` times), scan by scan for all pipelines (so that they
are timed within seconds of each other), and the table shows, per stage, the median over
scans of the per-scan minimum (min-of-N filters out the other users of a shared machine) and
the median over all runs; "thread CPU" is ``time.thread_time`` (the CPU time of this thread,
which excludes time spent descheduled by other processes, though not their cache pressure). The
ratios to ours are of the min-of-N wall time and of the min-of-N thread CPU time.

A second table times the start of a fresh process (pinned the same way) that imports
fusionmot, builds a ``LidarProcessor`` and calls ``process`` on one scan: with an empty numba
cache (``NUMBA_CACHE_DIR`` set to a new temporary directory: every kernel is compiled) and
again with that cache filled by the first process (the kernels are loaded; what is left is
numba's own start-up). ``--no-first-call`` skips it.

Run::

    .venv/bin/python benchmarks/bench_lidar.py            # ~1-2 min (+ a cold compile)
    .venv/bin/python benchmarks/bench_lidar.py --json out.json

The data folder is ``--data``, else ``$FUSIONMOT_SHARED_DATA``, else ``<repo>/../shared/data``.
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
import json  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from fusionmot.lidar import LidarConfig, LidarProcessor  # noqa: E402
from fusionmot.lidar.ground import PatchworkGround, RansacGround  # noqa: E402
from fusionmot.lidar.io import read_kitti_bin  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
DEFAULT_DATA = Path(os.environ.get("FUSIONMOT_SHARED_DATA", REPO.parent / "shared" / "data"))

#: Run in a fresh process by :func:`first_call`: import, one process() call, a second call.
_FIRST_CALL_SCRIPT = """
import os, sys, time, json
os.sched_setaffinity(0, {int(sys.argv[2])})
t0 = time.perf_counter()
from fusionmot.lidar import LidarProcessor
from fusionmot.lidar.io import read_kitti_bin
pts = read_kitti_bin(sys.argv[1])
t1 = time.perf_counter()
proc = LidarProcessor()
proc.process(pts)
t2 = time.perf_counter()
proc.process(pts)
t3 = time.perf_counter()
print(json.dumps({"import": (t1 - t0) * 1e3, "first": (t2 - t1) * 1e3, "second": (t3 - t2) * 1e3}))
"""


def first_call(scan: Path, cpu: int, cache_dir: str) -> dict[str, float]:
    """Import + first ``process`` call [ms] of a fresh, pinned process with this numba cache."""
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    out = subprocess.run(
        [sys.executable, "-c", _FIRST_CALL_SCRIPT, str(scan), str(cpu)],
        env=env,
        check=True,
        capture_output=True,
        text=True,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def scan_paths(data: Path) -> list[Path]:
    paths = sorted((data / "lidar" / "kitti_odometry_00").glob("*.bin"))
    paths.append(data / "kitti" / "tracking" / "training" / "velodyne" / "0000" / "000000.bin")
    missing = [p for p in paths if not p.is_file()]
    if missing or len(paths) < 2:
        sys.exit(f"scans not found under {data}: {missing or 'lidar/kitti_odometry_00/*.bin'}")
    return paths


def roi(xyz: np.ndarray, ground: np.ndarray, height: np.ndarray, cfg: LidarConfig) -> np.ndarray:
    r2 = xyz[:, 0] ** 2 + xyz[:, 1] ** 2
    keep = (
        ~ground
        & (height < cfg.max_height_above_ground)
        & (r2 >= cfg.min_range**2)
        & (r2 <= cfg.max_range**2)
    )
    return np.ascontiguousarray(xyz[keep])


def run_ours(proc: LidarProcessor, pts: np.ndarray) -> dict[str, float]:
    c0 = time.thread_time()
    t0 = time.perf_counter()
    clusters = proc.process(pts)
    total = (time.perf_counter() - t0) * 1e3
    cpu = (time.thread_time() - c0) * 1e3
    s = proc.last_stats
    return {
        "ground": s["t_ground_ms"],
        "cluster": s["t_cluster_ms"] + s["t_filter_ms"],
        "total": total,
        "cpu": cpu,
        "n_clusters": len(clusters),
        "n_ground": s["n_ground"],
    }


def run_baseline(ground, pts: np.ndarray, cfg: LidarConfig, voxel: float) -> dict[str, float]:
    import open3d as o3d

    c0 = time.thread_time()
    t0 = time.perf_counter()
    xyz = np.ascontiguousarray(pts[:, :3], dtype=np.float64)
    if isinstance(ground, PatchworkGround):
        g = ground(xyz, pts[:, 3].astype(np.float64))
    else:
        g = ground(xyz)
    t1 = time.perf_counter()
    sub = roi(xyz, g.mask, g.height, cfg)
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(sub))
    if voxel > 0:
        pcd = pcd.voxel_down_sample(voxel)
    labels = np.asarray(pcd.cluster_dbscan(eps=cfg.cluster_tolerance, min_points=3))
    counts = np.bincount(labels[labels >= 0]) if labels.size else np.zeros(0, int)
    n_clusters = int(np.count_nonzero(counts >= cfg.min_cluster_points))
    t2 = time.perf_counter()
    cpu = (time.thread_time() - c0) * 1e3
    return {
        "ground": (t1 - t0) * 1e3,
        "cluster": (t2 - t1) * 1e3,
        "total": (t2 - t0) * 1e3,
        "cpu": cpu,
        "n_clusters": n_clusters,
        "n_ground": int(g.mask.sum()),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA, help="shared data folder")
    ap.add_argument("--repeats", type=int, default=15, help="runs per scan, fast pipelines")
    ap.add_argument("--repeats-slow", type=int, default=2, help="runs per scan, DBSCAN on all")
    ap.add_argument("--voxel", type=float, default=0.15, help="voxel size of pipeline (b) [m]")
    ap.add_argument("--cpu", type=int, default=None, help="CPU to pin to (default: last one)")
    ap.add_argument("--json", type=Path, default=None, help="also write the results here")
    ap.add_argument(
        "--no-first-call", action="store_true", help="skip the fresh-process first-call timing"
    )
    args = ap.parse_args(argv)

    cpus = sorted(os.sched_getaffinity(0))
    cpu = cpus[-1] if args.cpu is None else args.cpu
    os.sched_setaffinity(0, {cpu})
    try:
        import numba

        numba.set_num_threads(1)
    except (ImportError, ValueError):  # pragma: no cover
        pass

    cfg = LidarConfig()
    # the scans are in the Velodyne frame, 1.73 m above the road (KITTI setup): give
    # Patchwork++ the true height rather than re-estimating (and re-initialising) per scan
    pw_cfg = LidarConfig(patchwork_sensor_height=1.73)
    paths = scan_paths(args.data)
    scans = [read_kitti_bin(p) for p in paths]
    proc = LidarProcessor(cfg)
    patchwork = PatchworkGround(pw_cfg)
    ransac = RansacGround(cfg)
    pipelines = {
        "fusionmot (grid ground + exact Euclidean)": (
            lambda pts: run_ours(proc, pts),
            args.repeats,
        ),
        f"patchwork++ + o3d voxel {args.voxel:g} + DBSCAN": (
            lambda pts: run_baseline(patchwork, pts, cfg, args.voxel),
            args.repeats,
        ),
        "o3d RANSAC + o3d DBSCAN": (
            lambda pts: run_baseline(ransac, pts, cfg, 0.0),
            args.repeats_slow,
        ),
    }
    for fn, _ in pipelines.values():  # warm-up: numba compile/cache load, open3d init
        fn(scans[-1])

    print(
        f"# {len(scans)} KITTI HDL-64E scans, {np.mean([len(s) for s in scans]):.0f} points "
        f"on average; pinned to CPU {cpu} of {len(cpus)}, 1 thread everywhere"
    )
    # Scan by scan, every pipeline's repeats on that scan, so that all pipelines are timed
    # within seconds of each other (a busy spell of the shared machine hits them alike).
    runs_of: dict[str, list[list[dict[str, float]]]] = {name: [] for name in pipelines}
    for pts in scans:
        for name, (fn, repeats) in pipelines.items():
            runs_of[name].append([fn(pts) for _ in range(repeats)])
    results: dict[str, dict] = {}
    for name, (_, repeats) in pipelines.items():
        per_scan = runs_of[name]
        res: dict[str, float] = {}
        for stage in ("ground", "cluster", "total", "cpu"):
            mins = [min(r[stage] for r in runs) for runs in per_scan]
            alls = [r[stage] for runs in per_scan for r in runs]
            res[f"{stage}_min"] = float(np.median(mins))
            res[f"{stage}_median"] = float(np.median(alls))
        res["n_clusters"] = float(np.median([runs[0]["n_clusters"] for runs in per_scan]))
        res["ground_frac"] = float(
            np.median(
                [runs[0]["n_ground"] / len(p) for runs, p in zip(per_scan, scans, strict=True)]
            )
        )
        res["repeats"] = repeats
        results[name] = res

    base = next(iter(results.values()))
    print()
    print(
        "| pipeline | ground ms | cluster ms | total ms (min-of-N) | total ms (median) "
        "| thread CPU ms (min) | total / ours | thread CPU / ours | clusters | ground frac |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for name, r in results.items():
        print(
            f"| {name} | {r['ground_min']:.1f} | {r['cluster_min']:.1f} | {r['total_min']:.1f} "
            f"| {r['total_median']:.1f} | {r['cpu_min']:.1f} "
            f"| {r['total_min'] / base['total_min']:.1f}x "
            f"| {r['cpu_min'] / base['cpu_min']:.1f}x "
            f"| {r['n_clusters']:.0f} | {r['ground_frac']:.2f} |"
        )
    names = list(results)
    ours, pw, o3d_ = (results[n] for n in names)
    print()
    print(
        f"clustering stage: o3d DBSCAN / ours = "
        f"{o3d_['cluster_min'] / ours['cluster_min']:.0f}x; "
        f"voxel+DBSCAN / ours = {pw['cluster_min'] / ours['cluster_min']:.1f}x"
    )
    print(f"ground stage: Patchwork++ / ours = {pw['ground_min'] / ours['ground_min']:.1f}x")
    print(
        "Stage 'ground' includes input checks; 'cluster' includes the ROI selection, "
        "clustering and (ours) cluster statistics, filters and Cluster objects."
    )
    starts: dict[str, dict[str, float]] = {}
    if not args.no_first_call:
        with tempfile.TemporaryDirectory(prefix="fusionmot-numba-") as cache_dir:
            starts["cold cache"] = first_call(paths[-1], cpu, cache_dir)
            starts["warm cache"] = first_call(paths[-1], cpu, cache_dir)
        print()
        print(
            "| fusionmot in a fresh process | import + read scan ms | first process() ms "
            "| second process() ms |"
        )
        print("|---|---|---|---|")
        for name, r in starts.items():
            print(f"| {name} | {r['import']:.0f} | {r['first']:.0f} | {r['second']:.1f} |")
        print(
            "Cold: NUMBA_CACHE_DIR is an empty temporary directory, every kernel is compiled; "
            "warm: the same directory, filled by the cold run."
        )
    if args.json:
        args.json.write_text(
            json.dumps({"cpu": cpu, "results": results, "first_call": starts}, indent=2)
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
