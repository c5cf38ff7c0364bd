"""Time ``Tracker.step`` and ``StreamTracker`` for 10, 50 and 200 objects, and the tracker of
``fusionmot kitti``, each against the previous implementation and a per-track filterpy loop.

Run::

    .venv/bin/python benchmarks/bench_tracker.py            # synthetic table + KITTI table
    .venv/bin/python benchmarks/bench_tracker.py --frames 50 --repeats 3 --no-kitti
    .venv/bin/python benchmarks/bench_tracker.py --sizes 10 50 --points   # + face anchoring

The previous implementation is the package at the commit ``--baseline`` (default ``d2ab29e``,
the last before the tracker was split into modules and made faster), exported with
``git archive`` into a temporary folder and run in a subprocess on the same frames; without
git or that commit its columns are left out. The KITTI table times what ``fusionmot kitti
--detector pointrcnn --split train`` prints (tracker time only, Car and Pedestrian together),
best of ``--kitti-repeats`` runs of each implementation. Needs the shared KITTI data
(``--data``, default ``../shared/data/kitti`` next to the repository).

StreamTracker rows: the same frames given as separate LiDAR, camera and odometry messages at
the frame stamps (``sync``: one synchronous frame per stamp, the same work as ``Tracker.step``),
or with the camera 50 ms after the LiDAR (``async``: two sensor frames per stamp); the cost is
per processed sensor frame. Their "x step" is the median over repeats of a paired ratio: a
``Tracker`` and a ``StreamTracker`` fed the same frames in turn, one frame each, timed by
thread CPU time, so that both see the same moments of a shared machine (``time_stream``).

Scene: ``n`` objects on a grid in front of a turning ego, each seen every frame by one LiDAR
cluster and one camera detection (plus 5 % clutter), so each step runs prediction, the three
association stages and ``n`` fused updates. The tracks are confirmed during a warm-up, then
``--frames`` steps are timed; the best of ``--repeats`` runs is reported (the machine is
shared, so the minimum is the least noisy estimate).

Baseline, measured in the same run on the same frames: the same algorithm written the obvious
way, one track at a time -- a ``filterpy.kalman.ExtendedKalmanFilter`` per track for predict and
update, Python double loops for the gated Mahalanobis cost matrices, and the same
``linear_sum_assignment`` calls. It skips track management and validation, so the ratio
understates the speed-up.

``--points``: every LiDAR measurement also carries its cluster's points (200 on the box's
visible faces), so ``Tracker`` anchors each car's box on them (``lidar_face_anchor``); an extra
column times that against plain ``Tracker`` on the same frames without points, the cost of the
anchoring.
"""

from __future__ import annotations

import argparse
import io
import json
import os
import platform
import re
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter
from scipy.optimize import linear_sum_assignment

from fusionmot import CameraMeasurement, EgoMotion, LidarMeasurement, Tracker, TrackerConfig
from fusionmot.tracking import ekf
from fusionmot.tracking.measurement import visible_surface_offset
from fusionmot.tracking.motion import ctrv_ego_f, ctrv_ego_jacobian, process_noise

DT = 0.1


def face_points(
    pos: np.ndarray, heading: float, rng: np.random.Generator, n: int = 200
) -> np.ndarray:
    """(K, 2) points on the faces of a 4.5 x 1.8 m box that a sensor at the origin sees."""
    half = np.array([2.25, 0.9])
    s = rng.uniform(-1.0, 1.0, n)
    face = rng.integers(0, 4, n)  # +x, -x, +y, -y faces in the box frame
    local = np.where(
        (face < 2)[:, None],
        np.column_stack([np.where(face == 0, 1.0, -1.0) * half[0], s * half[1]]),
        np.column_stack([s * half[0], np.where(face == 2, 1.0, -1.0) * half[1]]),
    )
    normal = np.zeros((n, 2))
    normal[face == 0, 0], normal[face == 1, 0] = 1.0, -1.0
    normal[face == 2, 1], normal[face == 3, 1] = 1.0, -1.0
    c, sn = np.cos(heading), np.sin(heading)
    rot = np.array([[c, -sn], [sn, c]])
    world, n_world = local @ rot.T + pos, normal @ rot.T
    seen = np.einsum("ij,ij->i", n_world, -world) > 0.0  # the face looks towards the sensor
    return world[seen] + rng.normal(0.0, 0.02, (int(seen.sum()), 2))


def make_frames(n: int, n_frames: int, seed: int = 0, points: bool = False) -> list[tuple]:
    """Frames of (t, ego, lidar, camera) for n objects moving on a grid (``points``: LiDAR
    measurements carry their cluster's points)."""
    rng = np.random.default_rng(seed)
    side = int(np.ceil(np.sqrt(n)))
    gx, gy = np.meshgrid(np.arange(side) * 8.0 + 10.0, (np.arange(side) - side / 2) * 6.0)
    pos = np.column_stack([gx.ravel(), gy.ravel()])[:n].astype(float)
    heading = rng.uniform(-0.3, 0.3, n)
    speed = rng.uniform(0.0, 3.0, n)
    frames = []
    for k in range(n_frames):
        t = k * DT
        pos = pos + DT * speed[:, None] * np.column_stack([np.cos(heading), np.sin(heading)])
        # LiDAR centroids on the visible faces of 4.5 x 1.8 m boxes, as the tracker expects
        if points:
            clusters = [face_points(p, h, rng) for p, h in zip(pos, heading, strict=True)]
            lidar = [LidarMeasurement(*c.mean(axis=0), points_xy=c) for c in clusters]
        else:
            surface = pos + visible_surface_offset(pos, heading, np.full(n, 4.5), np.full(n, 1.8))
            lidar = [LidarMeasurement(*(p + rng.normal(0, 0.1, 2))) for p in surface]
        camera = [
            CameraMeasurement(
                *(p + rng.normal(0, 0.3, 2)), float(h + rng.normal(0, 0.05)), "car", 0.9
            )
            for p, h in zip(pos, heading, strict=True)
        ]
        lidar += [LidarMeasurement(*rng.uniform([0, -30], [60, 30])) for _ in range(n // 20)]
        frames.append((t, EgoMotion(v=0.0, omega=0.0), lidar, camera))
    return frames


class PerTrackLoop:
    """Baseline: the same predict / three-stage association / update, one track at a time."""

    def __init__(self, config: TrackerConfig) -> None:
        self.p = config.per_class["car"]
        self.filters: list[ExtendedKalmanFilter] = []
        self.t: float | None = None
        self.residual = ekf.angle_residual([2])
        from scipy.stats import chi2

        self.lidar_gate = chi2.ppf(self.p.lidar_gate_prob, 2)

    def step(self, t, ego, lidar, camera) -> None:
        dt = 0.0 if self.t is None else t - self.t
        self.t = t
        p = self.p
        R_l = np.eye(2) * p.lidar_sigma**2
        for f in self.filters:
            if dt > 0:
                u = (dt, ego.v, ego.vy, ego.omega)
                f.F = ctrv_ego_jacobian(f.x, *u)
                f.Q = process_noise(f.x, dt, p.sigma_accel, p.sigma_yaw_accel, ego.omega)
                f.x_new = ctrv_ego_f(f.x, *u)
                f.P = f.F @ f.P @ f.F.T + f.Q
                f.x = f.x_new
        zl = [np.array([z.x, z.y]) for z in lidar]
        zc = [np.array([z.x, z.y, z.psi]) for z in camera]
        R_c = [self._cam_R(z) for z in zc]

        def cost(zs, Rs, gate):
            c = np.full((len(zs), len(self.filters)), 1e9)
            for i, z in enumerate(zs):
                for j, f in enumerate(self.filters):
                    S = f.P[:2, :2] + Rs[i][:2, :2]
                    nu = z[:2] - f.x[:2]
                    d = nu @ np.linalg.inv(S) @ nu
                    if d <= gate:
                        c[i, j] = d
            r, k = linear_sum_assignment(c) if c.size else ([], [])
            return {j: i for i, j in zip(r, k, strict=True) if c[i, j] < 1e9}

        lid_of = cost(zl, [R_l] * len(zl), self.lidar_gate)
        cam_of = cost(zc, R_c, p.camera_gate)
        for j, f in enumerate(self.filters):
            i, w = lid_of.get(j), cam_of.get(j)
            if i is not None and w is not None:
                z = np.r_[zl[i], zc[w][2]]
                R = np.diag([p.lidar_sigma**2, p.lidar_sigma**2, R_c[w][2, 2]])
            elif i is not None:
                z, R = zl[i], R_l
            elif w is not None:
                z, R = zc[w], R_c[w]
            else:
                continue
            m = len(z)
            H = np.eye(5)[:m]
            f.dim_z = m
            res = self.residual if m == 3 else np.subtract
            f.update(z, lambda x, H=H: H, lambda x, H=H: H @ x, R=R, residual=res)
        used_l, used_c = set(lid_of.values()), set(cam_of.values())
        free_l = [i for i in range(len(zl)) if i not in used_l]
        free_c = [w for w in range(len(zc)) if w not in used_c]
        if free_l and free_c:
            c = np.full((len(free_l), len(free_c)), 1e9)
            for a, i in enumerate(free_l):
                for b, w in enumerate(free_c):
                    d = float(np.sum((zl[i] - zc[w][:2]) ** 2))
                    if d <= p.camera_lidar_gate:
                        c[a, b] = d
            for a, b in zip(*linear_sum_assignment(c), strict=True):
                if c[a, b] < 1e9:
                    f = ExtendedKalmanFilter(dim_x=5, dim_z=3)
                    f.x = np.r_[zl[free_l[a]], zc[free_c[b]][2], 0.0, 0.0]
                    f.P = np.diag([0.02, 0.02, 0.01, 36.0, 0.25])
                    self.filters.append(f)

    def _cam_R(self, z: np.ndarray) -> np.ndarray:
        p = self.p
        r = float(np.hypot(z[0], z[1]))
        b = np.arctan2(z[1], z[0])
        sd = p.camera_sigma_depth[0] + p.camera_sigma_depth[1] * r
        sl = p.camera_sigma_lateral[0] + p.camera_sigma_lateral[1] * r
        B = np.array([[np.cos(b), -np.sin(b)], [np.sin(b), np.cos(b)]])
        R = np.zeros((3, 3))
        R[:2, :2] = B @ np.diag([sd**2, sl**2]) @ B.T
        R[2, 2] = p.camera_sigma_psi**2
        return R


def time_runner(
    make, frames, warmup: int, repeats: int
) -> tuple[float, float, float]:
    """Seconds per step after the warm-up: best-of-repeats mean wall clock and process CPU
    time, and the median single step (wall) over all repeats.

    On a shared machine the wall clock includes time the process waited for a core; the CPU
    time of the process does not, so it estimates the cost "on one core"; the median single
    step is the least disturbed by other processes.
    """
    best_wall, best_cpu, steps = np.inf, np.inf, []
    for _ in range(repeats):
        runner = make()
        for fr in frames[:warmup]:
            runner.step(*fr)
        start, start_cpu = time.perf_counter(), time.process_time()
        for fr in frames[warmup:]:
            t0 = time.perf_counter()
            runner.step(*fr)
            steps.append(time.perf_counter() - t0)
        n = len(frames) - warmup
        best_wall = min(best_wall, (time.perf_counter() - start) / n)
        best_cpu = min(best_cpu, (time.process_time() - start_cpu) / n)
    return best_wall, best_cpu, float(np.median(steps))


class StreamRunner:
    """Feeds a frame to a ``StreamTracker`` as odometry, LiDAR and camera messages; ``step``
    returns how many sensor frames that processed (``async_s``: camera delay [s])."""

    def __init__(self, config: TrackerConfig, async_s: float = 0.0) -> None:
        from fusionmot import StreamTracker  # not in the previous implementation

        self.st = StreamTracker(config, max_delay=0.05)  # a stamp is processed at the next
        self.async_s = async_s
        self.processed = 0

    def step(self, t, ego, lidar, camera) -> None:
        st = self.st
        done = st.add_ego(t, ego.v, ego.omega) + st.add_lidar(t, lidar)
        if self.async_s:
            done += st.add_ego(t + self.async_s, ego.v, ego.omega)
        done += st.add_camera(t + self.async_s, camera)
        self.processed += len(done)


def time_stream(config, frames, warmup, async_s) -> tuple[float, float]:
    """Thread CPU seconds per step of a ``Tracker`` and per processed sensor frame of a
    ``StreamTracker``, fed the same frames in turn, one frame each (paired: both see the same
    moments of a shared machine, whose speed drifts within seconds)."""
    tracker, runner = Tracker(config), StreamRunner(config, async_s)
    for fr in frames[:warmup]:
        tracker.step(*fr)
        runner.step(*fr)
    before, t_step, t_stream = runner.processed, 0.0, 0.0
    for fr in frames[warmup:]:
        t0 = time.thread_time()
        tracker.step(*fr)
        t1 = time.thread_time()
        runner.step(*fr)
        t_step += t1 - t0
        t_stream += time.thread_time() - t1
    n = len(frames) - warmup
    return t_step / n, t_stream / max(runner.processed - before, 1)


def baseline_tree(ref: str) -> Path | None:
    """The package (src/ and configs/) at git commit ``ref``, exported into a temporary folder;
    None where git or the commit is not available."""
    root = Path(__file__).resolve().parents[1]
    try:
        out = subprocess.run(["git", "-C", str(root), "archive", ref, "src/fusionmot", "configs"],
                             capture_output=True, check=True).stdout  # fmt: skip
    except (OSError, subprocess.CalledProcessError):
        return None
    tree = Path(tempfile.mkdtemp(prefix="fusionmot-baseline-"))
    with tarfile.open(fileobj=io.BytesIO(out)) as tar:
        tar.extractall(tree, filter="data")
    return tree


def run_baseline(tree: Path, args: list[str]) -> str:
    """Run this script (``args``) with the package of ``tree`` in a subprocess; its stdout."""
    env = dict(os.environ, PYTHONPATH=str(tree / "src"))
    return subprocess.run([sys.executable, __file__, *args], env=env, capture_output=True,
                          text=True, check=True, cwd=tree).stdout  # fmt: skip


def kitti_fps(data: str, pythonpath: Path | None, repeats: int) -> float | None:
    """Best tracker FPS that ``fusionmot kitti --detector pointrcnn --split train`` prints."""
    env = dict(os.environ)
    if pythonpath is not None:
        env["PYTHONPATH"] = str(pythonpath / "src")
    best = None
    for _ in range(repeats):
        with tempfile.TemporaryDirectory() as out:
            res = subprocess.run(
                [sys.executable, "-m", "fusionmot.cli", "kitti", "--data", data, "--detector",
                 "pointrcnn", "--split", "train", "--out", out, "--no-progress"],
                env=env, capture_output=True, text=True, cwd=pythonpath or Path.cwd(),
            )  # fmt: skip
        m = re.search(r"= ([0-9.]+) FPS", res.stdout + res.stderr)
        if m is None:
            print(f"  (kitti run failed: {(res.stdout + res.stderr)[-300:]!r})")
            return None
        best = max(best or 0.0, float(m.group(1)))
    return best


def worker(args: argparse.Namespace) -> int:
    """``--worker``: the Tracker column only, as JSON, for the baseline subprocess."""
    config = TrackerConfig()
    out = {}
    for n in args.sizes:
        frames = make_frames(n, 5 + args.frames)
        wall, cpu, med = time_runner(lambda: Tracker(config), frames, 5, args.repeats)
        out[n] = cpu
    print(json.dumps(out))
    return 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=200, help="timed frames per run")
    parser.add_argument("--repeats", type=int, default=3, help="runs; the best is reported")
    parser.add_argument("--sizes", type=int, nargs="+", default=[10, 50, 200])
    parser.add_argument("--points", action="store_true",
                        help="also time Tracker with cluster points (face anchoring)")
    parser.add_argument("--baseline", default="d2ab29e",
                        help="git commit of the previous implementation")
    parser.add_argument("--no-kitti", dest="kitti", action="store_false",
                        help="skip the KITTI table")
    parser.add_argument("--kitti-repeats", type=int, default=3)
    parser.add_argument("--data", default=str(Path(__file__).resolve().parents[2] / "shared"
                                              / "data" / "kitti"))  # fmt: skip
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        return worker(args)
    warmup = 5
    config = TrackerConfig()
    tree = baseline_tree(args.baseline)
    print(
        f"fusionmot tracker benchmark  ({platform.processor() or platform.machine()}, "
        f"python {platform.python_version()}, numpy {np.__version__}, one process)"
    )
    print(f"timed frames {args.frames}, best of {args.repeats}; previous implementation = "
          f"{args.baseline if tree else 'not available'}; loop = per-track filterpy EKF + "
          "Python-loop costs")  # fmt: skip
    prev: dict[str, float] = {}
    if tree is not None:
        prev = json.loads(run_baseline(tree, ["--worker", "--frames", str(args.frames),
                                              "--repeats", str(args.repeats), "--sizes",
                                              *map(str, args.sizes)]))  # fmt: skip
    print("ms per step, process CPU time (best of repeats); stream: per processed sensor frame")
    print(f"{'objects':>8} {'tracks':>7} {'Tracker':>9} {'previous':>9} {'x prev':>7} "
          f"{'loop':>9} {'x loop':>7} {'stream':>9} {'x step':>7} {'async':>9} {'x step':>7}"
          + (f" {'+points':>9} {'cost':>6}" if args.points else ""))
    for n in args.sizes:
        frames = make_frames(n, warmup + args.frames)
        probe = Tracker(config)
        for fr in frames[:warmup]:
            probe.step(*fr)
        n_conf = sum(trk.is_confirmed for trk in probe.tracks)
        ours, sync, asyn, r_sync, r_asyn = np.inf, np.inf, np.inf, [], []
        for _ in range(args.repeats):
            ours = min(ours, time_runner(lambda: Tracker(config), frames, warmup, 1)[1])
            step_s, stream_s = time_stream(config, frames, warmup, 0.0)
            sync, r_sync = min(sync, stream_s), [*r_sync, stream_s / step_s]
            step_s, stream_s = time_stream(config, frames, warmup, 0.05)
            asyn, r_asyn = min(asyn, stream_s), [*r_asyn, stream_s / step_s]
        _, loop, _ = time_runner(lambda: PerTrackLoop(config), frames, warmup, args.repeats)
        p = prev.get(str(n))
        prev_cols = (f"{p * 1e3:>9.3f} {p / ours:>6.2f}x" if p else f"{'-':>9} {'-':>7}")
        row = (f"{n:>8} {n_conf:>7} {ours * 1e3:>9.3f} {prev_cols} {loop * 1e3:>9.3f} "
               f"{loop / ours:>6.1f}x {sync * 1e3:>9.3f} {np.median(r_sync):>6.2f}x "
               f"{asyn * 1e3:>9.3f} {np.median(r_asyn):>6.2f}x")  # fmt: skip
        if args.points:
            with_pts = make_frames(n, warmup + args.frames, points=True)
            _, pts, _ = time_runner(lambda: Tracker(config), with_pts, warmup, args.repeats)
            row += f" {pts * 1e3:>9.3f} {pts / ours:>5.1f}x"
        print(row)
    if args.kitti:
        if not Path(args.data).is_dir():
            print(f"KITTI table skipped: no data at {args.data} (--data)")
            return 0
        print(f"\nfusionmot kitti --detector pointrcnn --split train: tracker FPS (Car + "
              f"Pedestrian, tracker time only), best of {args.kitti_repeats}")  # fmt: skip
        ours_fps = kitti_fps(args.data, None, args.kitti_repeats)
        prev_fps = kitti_fps(args.data, tree, args.kitti_repeats) if tree else None
        print(f"{'this code':>12} {ours_fps or float('nan'):>9.0f} FPS")
        if prev_fps:
            print(f"{'previous':>12} {prev_fps:>9.0f} FPS   ratio {ours_fps / prev_fps:.2f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
