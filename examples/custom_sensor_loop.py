"""Feed your own sensors into the tracker: the smallest complete loop.

Run (from any directory; the config is the one shipped in the package, the same as the
repository's ``configs/default.yaml``)::

    python examples/custom_sensor_loop.py

Replace ``read_sensors`` with your LiDAR clustering and camera detector. Everything is in the
ego body frame (x forward, y left, z up, psi counter-clockwise from x), SI units, radians.
Here a fake scene is generated: a car ahead driving at 6 m/s while the ego drives at 8 m/s and
turns gently, and a pedestrian crossing, seen by a noisy LiDAR (cluster centroids) and a noisy
camera (3D detections), at 10 Hz.
"""

from __future__ import annotations

import numpy as np

from fusionmot import CameraMeasurement, EgoMotion, LidarMeasurement, Tracker, TrackerConfig
from fusionmot.config import packaged_config
from fusionmot.tracking.measurement import visible_surface_offset


def read_sensors(k: int, rng: np.random.Generator, world: dict) -> tuple:
    """One frame of fake sensor data: (t, ego speeds, LiDAR clusters, camera detections)."""
    dt = 0.1
    ego_v, ego_w = 8.0, 0.05
    # move the objects in the ego frame (what a real sensor would observe)
    for obj in world.values():
        x, y, psi, v = obj["state"]
        x, y = x + dt * (v * np.cos(psi) - ego_v), y + dt * v * np.sin(psi)
        c, s = np.cos(ego_w * dt), np.sin(ego_w * dt)
        obj["state"] = [c * x + s * y, -s * x + c * y, psi - ego_w * dt, v]
    lidar, camera = [], []
    for obj in world.values():
        x, y, psi, _ = obj["state"]
        l, w, h = obj["dims"]
        # a LiDAR sees the faces turned towards it, not the box centre
        face = visible_surface_offset(np.array([[x, y]]), np.array([psi]), np.array([l]),
                                      np.array([w]))[0]
        if rng.random() < 0.9:
            lidar.append(LidarMeasurement(*(np.array([x, y]) + face + rng.normal(0, 0.1, 2))))
        if rng.random() < 0.9:
            r = np.hypot(x, y)
            camera.append(
                CameraMeasurement(
                    x=x + rng.normal(0, 0.1 + 0.03 * r),
                    y=y + rng.normal(0, 0.05 + 0.005 * r),
                    psi=psi + rng.normal(0, 0.05),
                    cls=obj["cls"],
                    score=0.9,
                    dims=(l, w, h),
                )
            )
    lidar.append(LidarMeasurement(*rng.uniform([0, -20], [50, 20])))  # a clutter cluster
    return k * dt, EgoMotion(v=ego_v, omega=ego_w), lidar, camera


def main() -> int:
    rng = np.random.default_rng(0)
    world = {
        "car": {"state": [20.0, 0.0, 0.0, 6.0], "cls": "car", "dims": (4.5, 1.8, 1.5)},
        "pedestrian": {"state": [15.0, 8.0, -np.pi / 2, 1.3], "cls": "pedestrian",
                       "dims": (0.6, 0.6, 1.75)},
    }
    tracker = Tracker(TrackerConfig.from_yaml(packaged_config("default.yaml")))
    for k in range(60):
        t, ego, lidar, camera = read_sensors(k, rng, world)
        tracks = tracker.step(t, ego, lidar=lidar, camera=camera)
        if k % 10 == 9:
            print(f"t = {t:4.1f} s")
            for trk in tracks:  # confirmed tracks; tracker.tracks has the tentative ones too
                x, y, psi, v, omega = trk.state
                sx, sy = np.sqrt(np.diag(trk.covariance))[:2]
                print(
                    f"  id {trk.id} {trk.cls:10s} x={x:6.2f}+-{sx:.2f} y={y:6.2f}+-{sy:.2f} m "
                    f"psi={np.degrees(psi):6.1f} deg v={v:4.2f} m/s "
                    f"omega={np.degrees(omega):5.1f} deg/s  updated by {trk.last_update}"
                )
            for name, obj in world.items():
                x, y, psi, v = obj["state"]
                print(f"  truth {name:10s} x={x:6.2f} y={y:6.2f} psi={np.degrees(psi):6.1f} "
                      f"v={v:4.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
