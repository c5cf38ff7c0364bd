"""A small known scene written to a bag in any format, with its ground truth."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from fusionmot.geometry import CameraCalib, make_transform, transform_points
from fusionmot.io import BagWriter
from fusionmot.types import CameraMeasurement

CALIB = CameraCalib.from_fov(64, 48, 1.2, mount_height=1.5, mount_x=1.2)
T_BASE_VELO = make_transform(Rotation.from_euler("zyx", [0.1, 0.02, -0.01]).as_matrix(),
                             [0.8, 0.05, 1.75])
CLASS_IDS = {"car": 0, "pedestrian": 1, "cyclist": 2}
ROS1_CLASS_MAP = {"0": "car", "1": "pedestrian", "2": "cyclist"}
LATENCY = {"lidar": 0.02, "camera": 0.08, "detections": 0.15, "odom": 0.005}


@dataclass
class Scene:
    """What was written: per topic, a list of (stamp, payload)."""

    lidar: list[tuple[float, np.ndarray]] = field(default_factory=list)  # base-frame points
    camera: list[tuple[float, np.ndarray]] = field(default_factory=list)
    detections: list[tuple[float, list[CameraMeasurement]]] = field(default_factory=list)
    odom: list[tuple[float, tuple[float, float, tuple[float, float, float]]]] = field(
        default_factory=list)
    n_nan: int = 0


def write_scene(path, fmt, *, n=4, t0=1000.0, latency=True, camera=True, detections=True,
                odom=True, tf=True, seed=0):
    """Write ``n`` frames of LiDAR (10 Hz), camera + CameraInfo, detections (in the camera's
    optical frame) and odometry (50 Hz), stamped from ``t0``, each logged its sensor latency
    later, and return the :class:`Scene`."""
    rng = np.random.default_rng(seed)
    scene = Scene()
    lat = LATENCY if latency else dict.fromkeys(LATENCY, 0.0)
    with BagWriter(path, fmt) as bag:
        if tf:
            bag.write_tf_static([("base_link", "velodyne", T_BASE_VELO),
                                 ("base_link", "cam_optical", CALIB.T_ego_cam)], t0)
        for i in range(n):
            t = t0 + 0.1 * i
            pts = rng.normal(scale=10.0, size=(30, 4)).astype(np.float32)
            pts[3, 1] = np.nan
            scene.n_nan += 1
            bag.write_pointcloud("/velodyne_points", t, pts, "velodyne", log_time=t + lat["lidar"])
            good = np.delete(pts, 3, axis=0)
            base = good.copy()
            base[:, :3] = transform_points(T_BASE_VELO, good)
            scene.lidar.append((t, base))
            tc = t + 0.03
            if camera:
                img = rng.integers(0, 256, (CALIB.height, CALIB.width, 3), dtype=np.uint8)
                bag.write_image("/camera/image_raw", tc, img, "cam_optical",
                                log_time=tc + lat["camera"])
                bag.write_camera_info("/camera/camera_info", tc, CALIB, "cam_optical",
                                      log_time=tc + lat["camera"])
                scene.camera.append((tc, img))
            if detections:
                dets = [CameraMeasurement(x=10.0 + i, y=-1.5, psi=0.2 * i, cls="car", score=0.9,
                                          dims=(4.2, 1.8, 1.5), z=0.75,
                                          other_scores=(("cyclist", 0.25),)),
                        CameraMeasurement(x=7.0, y=3.0 - 0.1 * i, psi=-1.0, cls="pedestrian",
                                          score=0.6, dims=(0.6, 0.7, 1.8), z=0.9,
                                          covariance=np.diag([0.3, 0.05, 0.2]))]
                bag.write_detections("/detections", tc, dets, "cam_optical",
                                     T_frame_base=CALIB.T_cam_ego, class_ids=CLASS_IDS,
                                     log_time=tc + lat["detections"])
                scene.detections.append((tc, dets))
            if odom:
                for k in range(5):
                    to = t + 0.02 * k
                    v, w = 5.0 + 0.1 * i, 0.05 * k
                    pose = (0.5 * i + 0.1 * k, 0.01 * k, 0.002 * (5 * i + k))
                    bag.write_odometry("/odom", to, v, w, pose=pose, log_time=to + lat["odom"])
                    scene.odom.append((to, (v, w, pose)))
    return scene
