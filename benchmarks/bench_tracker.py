"""Time ``Tracker.step`` for 10, 50 and 200 simultaneous objects, against a per-track loop.

Run::

    .venv/bin/python benchmarks/bench_tracker.py            # default: 200 timed frames
    .venv/bin/python benchmarks/bench_tracker.py --frames 50 --repeats 3
    .venv/bin/python benchmarks/bench_tracker.py --sizes 10 50 --points   # + face anchoring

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
import platform
import time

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


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=200, help="timed frames per run")
    parser.add_argument("--repeats", type=int, default=3, help="runs; the best is reported")
    parser.add_argument("--sizes", type=int, nargs="+", default=[10, 50, 200])
    parser.add_argument("--points", action="store_true",
                        help="also time Tracker with cluster points (face anchoring)")
    args = parser.parse_args()
    warmup = 5
    config = TrackerConfig()
    print(
        f"fusionmot Tracker.step benchmark  ({platform.processor() or platform.machine()}, "
        f"python {platform.python_version()}, numpy {np.__version__})"
    )
    print(
        f"timed frames {args.frames}, best of {args.repeats}; baseline = per-track filterpy "
        "EKF + Python-loop costs"
    )
    print("ms per step: mean wall clock, best of repeats [process CPU time] {median step}")
    print(f"{'objects':>8} {'tracks':>7} {'Tracker':>27} {'baseline':>30} "
          f"{'speed-up wall (CPU)':>20}" + (f" {'Tracker + points':>27} {'cost':>6}"
                                             if args.points else ""))
    for n in args.sizes:
        frames = make_frames(n, warmup + args.frames)
        probe = Tracker(config)
        for fr in frames[:warmup]:
            probe.step(*fr)
        n_conf = sum(trk.is_confirmed for trk in probe.tracks)
        ours, ours_cpu, ours_med = time_runner(lambda: Tracker(config), frames, warmup,
                                               args.repeats)
        base, base_cpu, base_med = time_runner(lambda: PerTrackLoop(config), frames, warmup,
                                               args.repeats)
        row = (
            f"{n:>8} {n_conf:>7} {ours * 1e3:>8.3f} [{ours_cpu * 1e3:>7.3f}] "
            f"{{{ours_med * 1e3:>7.3f}}} {base * 1e3:>9.3f} [{base_cpu * 1e3:>8.3f}] "
            f"{{{base_med * 1e3:>8.3f}}} {base / ours:>11.1f}x ({base_cpu / ours_cpu:>5.1f}x)"
        )
        if args.points:
            with_pts = make_frames(n, warmup + args.frames, points=True)
            pts, pts_cpu, pts_med = time_runner(lambda: Tracker(config), with_pts, warmup,
                                                args.repeats)
            row += (f" {pts * 1e3:>8.3f} [{pts_cpu * 1e3:>7.3f}] {{{pts_med * 1e3:>7.3f}}}"
                    f" {pts / ours:>5.1f}x")
        print(row)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
