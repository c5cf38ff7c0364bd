"""A small, seeded ground-truth scenario for the tracker tests (not the project simulator).

The ego drives and turns while a car (turning), a cyclist and a pedestrian move. Every motion is
integrated finely (20 sub-steps per frame) in a world frame with time-varying speed and yaw
rate, so the tracker's Euler-discretised model does not match the truth exactly. Ground truth
is then expressed in the ego frame at each frame time. Sensors:

* LiDAR: centroid = true centre + N(0, sigma_lidar^2 I), or with ``lidar_surface=True`` the
  mean of 40 ray hits spread uniformly in angle over the box footprint's visible outline (a
  LiDAR sees faces, not centres) plus that noise; detection probability ``p_lidar``;
  sometimes a second fragment cluster (over-clustering) ~1 m along the object; Poisson
  clutter.
* Camera: position noise along / across the line of sight growing with range, heading noise,
  occasional front/back flips (psi + pi), detection probability ``p_camera``; Poisson false
  alarms with random classes and low scores.
* An occlusion: the car is missed by both sensors for a few frames.
* Ego speeds are reported with small Gaussian errors.

The noise stds default to the tracker's built-in class defaults, so the tracker's model is
right about the noise but not about the motion.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from fusionmot import CameraMeasurement, EgoMotion, LidarMeasurement, TrackerConfig

DT = 0.1
SUBSTEPS = 20


@dataclass
class Agent:
    name: str
    cls: str
    pose: np.ndarray  # world (x, y, psi)
    speed: Callable[[float], float]  # t -> v [m/s]
    yaw_rate: Callable[[float], float]  # t -> omega [rad/s]
    length: float


@dataclass
class Frame:
    t: float
    ego: EgoMotion
    lidar: list[LidarMeasurement]
    camera: list[CameraMeasurement]
    truth: dict[str, np.ndarray]  # name -> (x, y, psi, v, omega) in the ego frame
    lidar_err: dict[str, np.ndarray] = field(default_factory=dict)  # raw position errors
    camera_err: dict[str, np.ndarray] = field(default_factory=dict)  # (dx, dy, dpsi) no flips


def _ramp(t: float, t0: float, t1: float, value: float, width: float = 1.0) -> float:
    """0 before t0, ``value`` between t0 + width and t1, smooth linear ramps in between."""
    up = np.clip((t - t0) / width, 0.0, 1.0)
    down = np.clip((t1 - t) / width, 0.0, 1.0)
    return float(value * min(up, down))


def _wrap(a):
    return np.pi - np.mod(np.pi - a, 2.0 * np.pi)


WIDTHS = {"car": 1.8, "cyclist": 0.6, "pedestrian": 0.6}


def surface_centroid(centre: np.ndarray, psi: float, length: float, width: float) -> np.ndarray:
    """Mean of ray hits (sensor at the origin, uniform in angle) on a box footprint."""
    c, s = np.cos(psi), np.sin(psi)
    half = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]]) * [length / 2, width / 2]
    corners = centre + half @ np.array([[c, s], [-s, c]])
    bearings = np.arctan2(corners[:, 1], corners[:, 0])
    ref = np.arctan2(centre[1], centre[0])
    rel = _wrap(bearings - ref)
    rays = ref + np.linspace(rel.min(), rel.max(), 42)[1:-1]
    d = np.stack([np.cos(rays), np.sin(rays)], axis=1)  # (K, 2)
    best = np.full(len(rays), np.inf)
    for a, b in zip(corners, np.roll(corners, -1, axis=0), strict=True):
        e = b - a
        # solve t d = a + u e  for t >= 0, 0 <= u <= 1
        det = d[:, 0] * (-e[1]) - d[:, 1] * (-e[0])
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (a[0] * (-e[1]) - a[1] * (-e[0])) / det
            u = (d[:, 0] * a[1] - d[:, 1] * a[0]) / det
        ok = (np.abs(det) > 1e-12) & (t > 0) & (u >= 0) & (u <= 1)
        best = np.where(ok & (t < best), t, best)
    hits = d[np.isfinite(best)] * best[np.isfinite(best), None]
    return hits.mean(axis=0)


def default_agents() -> list[Agent]:
    return [
        Agent(
            "car",
            "car",
            np.array([22.0, 3.5, 0.0]),
            lambda t: 7.0 + 1.0 * np.sin(0.3 * t),
            lambda t: _ramp(t, 4.0, 8.0, 0.30),
            4.5,
        ),
        Agent(
            "cyclist",
            "cyclist",
            np.array([12.0, -4.0, 0.1]),
            lambda t: 4.5,
            lambda t: _ramp(t, 2.0, 5.0, 0.15) - _ramp(t, 7.0, 9.0, 0.2),
            1.8,
        ),
        Agent(
            "pedestrian",
            "pedestrian",
            np.array([30.0, 7.0, -0.3]),
            lambda t: 1.4,
            lambda t: _ramp(t, 3.0, 4.5, -0.6, 0.5) + _ramp(t, 6.0, 7.5, 0.8, 0.5),
            0.6,
        ),
    ]


def generate(
    seed: int = 0,
    duration: float = 10.0,
    p_lidar: float = 0.9,
    p_camera: float = 0.85,
    p_flip: float = 0.05,
    p_fragment: float = 0.1,
    clutter_lidar: float = 1.0,
    clutter_camera: float = 0.3,
    occlusion: tuple[float, float] = (5.0, 5.35),
    ego_noise: tuple[float, float] = (0.05, 0.005),
    lidar_surface: bool = False,
    config: TrackerConfig | None = None,
) -> list[Frame]:
    """Generate the frames (first frame at t = 0)."""
    rng = np.random.default_rng(seed)
    cfg = config or TrackerConfig()
    agents = default_agents()
    ego = np.array([0.0, 0.0, 0.0])

    def ego_speed(t):
        return 5.0

    def ego_yaw_rate(t):
        return _ramp(t, 2.5, 6.0, 0.2)

    frames: list[Frame] = []
    n_frames = int(round(duration / DT)) + 1
    h = DT / SUBSTEPS
    t = 0.0
    for k in range(n_frames):
        if k > 0:
            psi_e0, x_e0 = ego[2], ego[:2].copy()
            for s in range(SUBSTEPS):
                ts = t + (s + 0.5) * h
                for a in agents:
                    v, w = a.speed(ts), a.yaw_rate(ts)
                    a.pose += h * np.array([v * np.cos(a.pose[2]), v * np.sin(a.pose[2]), w])
                v, w = ego_speed(ts), ego_yaw_rate(ts)
                ego += h * np.array([v * np.cos(ego[2]), v * np.sin(ego[2]), w])
            t = k * DT
            # ego speeds over the interval as an odometer would report them (body frame)
            d = ego[:2] - x_e0
            c0, s0 = np.cos(psi_e0), np.sin(psi_e0)
            vx = (c0 * d[0] + s0 * d[1]) / DT
            vy = (-s0 * d[0] + c0 * d[1]) / DT
            omega = (ego[2] - psi_e0) / DT
            ego_meas = EgoMotion(
                v=vx + rng.normal(0, ego_noise[0]),
                omega=omega + rng.normal(0, ego_noise[1]),
                vy=vy,
            )
        else:
            ego_meas = EgoMotion(v=ego_speed(0.0), omega=ego_yaw_rate(0.0))
        c, s = np.cos(ego[2]), np.sin(ego[2])
        truth: dict[str, np.ndarray] = {}
        lidar: list[LidarMeasurement] = []
        camera: list[CameraMeasurement] = []
        lerr: dict[str, np.ndarray] = {}
        cerr: dict[str, np.ndarray] = {}
        for a in agents:
            d = a.pose[:2] - ego[:2]
            rel = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]])
            psi_rel = _wrap(a.pose[2] - ego[2])
            truth[a.name] = np.array([rel[0], rel[1], psi_rel, a.speed(t), a.yaw_rate(t)])
            if occlusion[0] <= t <= occlusion[1] and a.name == "car":
                continue
            p = cfg.per_class[a.cls]
            if rng.random() < p_lidar:
                e = rng.normal(0, p.lidar_sigma, 2)
                if lidar_surface:
                    e = e + surface_centroid(rel, psi_rel, a.length, WIDTHS[a.cls]) - rel
                lidar.append(LidarMeasurement(*(rel + e)))
                lerr[a.name] = e
                if rng.random() < p_fragment:
                    off = 0.5 * a.length * np.array([np.cos(psi_rel), np.sin(psi_rel)])
                    lidar.append(LidarMeasurement(*(rel + off + rng.normal(0, 0.1, 2))))
            if rng.random() < p_camera:
                r = float(np.hypot(*rel))
                b = np.arctan2(rel[1], rel[0])
                sd = p.camera_sigma_depth[0] + p.camera_sigma_depth[1] * r
                sl = p.camera_sigma_lateral[0] + p.camera_sigma_lateral[1] * r
                ed, el = rng.normal(0, sd), rng.normal(0, sl)
                e = np.array([np.cos(b) * ed - np.sin(b) * el, np.sin(b) * ed + np.cos(b) * el])
                epsi = rng.normal(0, p.camera_sigma_psi)
                psi_m = psi_rel + epsi + (np.pi if rng.random() < p_flip else 0.0)
                camera.append(
                    CameraMeasurement(
                        *(rel + e),
                        float(_wrap(psi_m)),
                        a.cls,
                        float(rng.uniform(0.6, 1.0)),
                        dims=(a.length, WIDTHS[a.cls], 1.6),
                        box2d=(float(k), 0.0, float(k) + 10.0, 10.0),
                    )
                )
                cerr[a.name] = np.array([e[0], e[1], epsi])
        for _ in range(rng.poisson(clutter_lidar)):
            lidar.append(LidarMeasurement(rng.uniform(0, 60), rng.uniform(-25, 25)))
        for _ in range(rng.poisson(clutter_camera)):
            camera.append(
                CameraMeasurement(
                    rng.uniform(0, 60),
                    rng.uniform(-25, 25),
                    rng.uniform(-np.pi, np.pi),
                    str(rng.choice(cfg.classes)),
                    float(rng.uniform(0.3, 0.6)),
                )
            )
        order = rng.permutation(len(lidar))
        lidar = [lidar[i] for i in order]
        order = rng.permutation(len(camera))
        camera = [camera[i] for i in order]
        frames.append(Frame(t, ego_meas, lidar, camera, truth, lerr, cerr))
    return frames
