"""Training data for the monocular detector: random rendered scenes and the KITTI object layout.

Both sources end up in one representation, :class:`ObjectLabel` (KITTI camera-rect frame:
x right, y down, z forward), so the training code has a single path:

* :func:`random_world` draws a seeded random layout of road users and clutter in front of a
  camera; :func:`render_sample` renders it with random lighting and labels it from the
  :class:`~fusionmot.sim.world.World` (occlusion from the renderer's id buffer).
* :func:`write_sim_dataset` caches rendered frames to a folder **in the KITTI object
  layout** (``image_2/``, ``label_2/``, ``calib/``), optionally downscaled (the calibration is
  scaled with the image), and :class:`KittiObjectFolder` reads any folder in that layout,
  so the real KITTI object benchmark trains through the same code.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from .._validate import nonneg_float, positive_float, prob_float
from ..geometry import Box3D, CameraCalib, wrap_angle
from ..sim.camera import KITTI_P2
from ..sim.render import Lighting, RenderConfig, render
from ..sim.world import Ground, SceneObject, World

__all__ = [
    "KITTI_P2",
    "CLASSES",
    "kitti_p2_calib",
    "scale_calib",
    "ObjectLabel",
    "label_from_box",
    "box_from_label",
    "SceneGenConfig",
    "ClassGen",
    "random_world",
    "random_render_config",
    "render_sample",
    "write_sim_dataset",
    "write_kitti_labels",
    "read_kitti_labels",
    "read_kitti_p2",
    "KittiObjectFolder",
]

logger = logging.getLogger(__name__)

#: The detector's classes, in heatmap-channel order.
CLASSES: tuple[str, ...] = ("car", "pedestrian", "cyclist")

#: KITTI label type -> detector class; types not listed (Van, Truck, Tram, Misc,
#: Person_sitting, DontCare) become "ignore" regions.
KITTI_TYPES: Mapping[str, str] = {"Car": "car", "Pedestrian": "pedestrian", "Cyclist": "cyclist"}
_KITTI_NAME = {v: k for k, v in KITTI_TYPES.items()}


def kitti_p2_calib(mount_height: float = 1.65, width: int = 1242, height: int = 375) -> CameraCalib:
    """KITTI's left colour camera (``P2``) on a level mount ``mount_height`` m above the ground.

    The camera-rect frame sits at ego ``x = 0`` here, unlike
    :func:`fusionmot.sim.camera.kitti_p2_calib` (0.27 m ahead, the KITTI car's layout).
    """
    return CameraCalib(
        P=KITTI_P2, T_cam_ego=CameraCalib.level_extrinsics(mount_height), width=width, height=height
    )


# --------------------------------------------------------------------------------------------
# Labels in the camera frame
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ObjectLabel:
    """One object in the KITTI camera-rect frame (x right, y down, z forward).

    Attributes
    ----------
    cls : str
        One of :data:`CLASSES`, or ``"ignore"`` for a region the loss must not punish
        (KITTI DontCare / Van / ..., or a heavily occluded or truncated simulated object).
    centre : tuple of float
        Centre of the 3D box (not KITTI's bottom centre) [m].
    dims : tuple of float
        ``(l, w, h)`` [m].
    ry : float
        KITTI ``rotation_y``: yaw about the camera +y axis, 0 = heading along camera +x [rad].
    box2d : tuple of float
        ``(x1, y1, x2, y2)`` image box [px].
    truncated : float
        Fraction of the projected box outside the image, in [0, 1].
    occluded : int
        KITTI occlusion level: 0 fully visible, 1 partly, 2 largely occluded, 3 unknown.
    """

    cls: str
    centre: tuple[float, float, float]
    dims: tuple[float, float, float]
    ry: float
    box2d: tuple[float, float, float, float]
    truncated: float = 0.0
    occluded: int = 0

    @property
    def alpha(self) -> float:
        """Observation angle ``alpha = ry - atan2(x, z)``, wrapped to (-pi, pi] [rad]."""
        return float(wrap_angle(self.ry - math.atan2(self.centre[0], self.centre[2])))


def label_from_box(
    cls: str, box: Box3D, calib: CameraCalib, truncated: float = 0.0, occluded: int = 0
) -> ObjectLabel | None:
    """Express an ego-frame box as an :class:`ObjectLabel`; ``None`` if behind the camera.

    The heading vector ``(cos psi, sin psi, 0)`` is rotated into the camera frame, where
    ``rotation_y = atan2(-h_z, h_x)`` (KITTI: heading ``(cos ry, 0, -sin ry)``).
    """
    centre = calib.ego_to_cam(np.array([[box.x, box.y, box.z]]))[0]
    if centre[2] <= 0.1:
        return None
    heading = calib.T_cam_ego[:3, :3] @ np.array([math.cos(box.psi), math.sin(box.psi), 0.0])
    ry = math.atan2(-heading[2], heading[0])
    uv, depth = calib.project(box.corners())
    if np.any(depth <= 0.1):
        return None
    x1, y1 = uv.min(axis=0)
    x2, y2 = uv.max(axis=0)
    return ObjectLabel(
        cls=cls,
        centre=(float(centre[0]), float(centre[1]), float(centre[2])),
        dims=(box.l, box.w, box.h),
        ry=float(wrap_angle(ry)),
        box2d=(float(x1), float(y1), float(x2), float(y2)),
        truncated=truncated,
        occluded=occluded,
    )


def box_from_label(label: ObjectLabel, calib: CameraCalib) -> Box3D:
    """Inverse of :func:`label_from_box`: the ego-frame box of a camera-frame label."""
    c = calib.cam_to_ego(np.array([label.centre]))[0]
    h_cam = np.array([math.cos(label.ry), 0.0, -math.sin(label.ry)])
    h_ego = calib.T_ego_cam[:3, :3] @ h_cam
    l, w, h = label.dims
    return Box3D(float(c[0]), float(c[1]), float(c[2]), l, w, h, math.atan2(h_ego[1], h_ego[0]))


# --------------------------------------------------------------------------------------------
# Random scenes
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ClassGen:
    """How one road-user class is sampled.

    Attributes
    ----------
    count : tuple of int
        Inclusive ``(min, max)`` number per scene.
    range_x : tuple of float
        ``(min, max)`` forward distance [m].
    dims_mean, dims_std : tuple of float
        Normal ``(l, w, h)`` size distribution [m] (clipped to +-2 std).
    aligned : float
        Probability of heading along the road (0 or pi, +- ``yaw_jitter``) instead of uniform.
    yaw_jitter : float
        Std of the heading about the road direction [rad].
    """

    count: tuple[int, int]
    range_x: tuple[float, float]
    dims_mean: tuple[float, float, float]
    dims_std: tuple[float, float, float]
    aligned: float = 0.5
    yaw_jitter: float = 0.15

    def __post_init__(self) -> None:
        if not 0 <= self.count[0] <= self.count[1]:
            raise ValueError(f"ClassGen.count must be 0 <= min <= max, got {self.count}")
        if not 0.0 < self.range_x[0] < self.range_x[1]:
            raise ValueError(f"ClassGen.range_x must be 0 < min < max, got {self.range_x}")
        for d in self.dims_mean:
            positive_float("ClassGen.dims_mean", d)
        for d in self.dims_std:
            nonneg_float("ClassGen.dims_std", d)
        prob_float("ClassGen.aligned", self.aligned)
        nonneg_float("ClassGen.yaw_jitter", self.yaw_jitter)


def _default_classes() -> dict[str, ClassGen]:
    return {
        "car": ClassGen((1, 7), (4.0, 60.0), (4.2, 1.8, 1.55), (0.35, 0.1, 0.12), 0.6),
        "pedestrian": ClassGen((0, 5), (3.0, 35.0), (0.75, 0.6, 1.72), (0.1, 0.07, 0.1), 0.3),
        "cyclist": ClassGen((0, 2), (3.0, 45.0), (1.75, 0.6, 1.72), (0.1, 0.06, 0.08), 0.7),
    }


@dataclass(frozen=True)
class SceneGenConfig:
    """Random scene layout for detector training (see :func:`random_world`).

    Attributes
    ----------
    classes : mapping of str to ClassGen
        Road-user classes (keys must be detector classes).
    hfov_margin : float
        Road users are placed with bearing ``|atan2(y, x)| < hfov / 2 * hfov_margin``; values
        above 1 put some partly outside the image (truncated, hence ignored).
    clutter : tuple of int
        Inclusive ``(min, max)`` number of walls / poles / vegetation / buildings.
    hilly : float
        Probability that the ground has grade changes and a cross slope.
    max_grade : float
        Largest grade / cross slope magnitude [-] on a hilly ground.
    """

    classes: dict[str, ClassGen] = field(default_factory=_default_classes)
    hfov_margin: float = 1.1
    clutter: tuple[int, int] = (2, 10)
    hilly: float = 0.3
    max_grade: float = 0.04

    def __post_init__(self) -> None:
        for name in self.classes:
            if name not in CLASSES:
                raise ValueError(f"SceneGenConfig.classes: unknown class {name!r}, use {CLASSES}")
        positive_float("SceneGenConfig.hfov_margin", self.hfov_margin)
        if not 0 <= self.clutter[0] <= self.clutter[1]:
            raise ValueError(f"SceneGenConfig.clutter must be 0 <= min <= max, got {self.clutter}")
        prob_float("SceneGenConfig.hilly", self.hilly)
        nonneg_float("SceneGenConfig.max_grade", self.max_grade)


_CAR_COLOURS = np.array(
    [
        [0.9, 0.9, 0.9], [0.08, 0.08, 0.09], [0.55, 0.56, 0.58], [0.7, 0.08, 0.08],
        [0.1, 0.2, 0.55], [0.75, 0.75, 0.78], [0.2, 0.35, 0.2], [0.85, 0.65, 0.1],
    ]
)  # fmt: skip


def _random_ground(rng: np.random.Generator, cfg: SceneGenConfig) -> Ground:
    if rng.random() >= cfg.hilly:
        return Ground()
    n = int(rng.integers(1, 3))
    breaks = tuple(sorted(rng.uniform(5.0, 50.0, n).round(1)))
    if len(set(breaks)) < n:
        breaks = (breaks[0],)
    grades = tuple(rng.uniform(-cfg.max_grade, cfg.max_grade, len(breaks) + 1))
    return Ground(breaks=breaks, grades=(0.0, *grades[1:]), cross_slope=0.0)


def random_world(
    calib: CameraCalib,
    rng: np.random.Generator | int | None = None,
    config: SceneGenConfig | None = None,
) -> World:
    """Draw a random scene in front of ``calib``'s camera.

    Road users are placed without footprint overlap (bounding circles), on the ground
    (``z = ground(x, y) + h / 2``), inside a cone slightly wider than the field of view;
    clutter (walls, poles, vegetation, buildings) is kept off the road band ``|y| < 6 m``.

    Parameters
    ----------
    calib : CameraCalib
        The camera (its horizontal field of view bounds the placement).
    rng : numpy Generator, int or None
        Seed.
    config : SceneGenConfig, optional

    Returns
    -------
    World
        Objects get ids ``1..N``; road users have ``moving=True`` and a class name.
    """
    cfg = SceneGenConfig() if config is None else config
    rng = np.random.default_rng(rng)
    ground = _random_ground(rng, cfg)
    K = calib.K
    half_fov = math.atan2(calib.width / 2.0, K[0, 0]) * cfg.hfov_margin
    cam_x = float(calib.T_ego_cam[0, 3])
    placed: list[tuple[float, float, float]] = []  # (x, y, radius)
    objects: list[SceneObject] = []

    def free(x: float, y: float, r: float) -> bool:
        return all(math.hypot(x - px, y - py) > r + pr for px, py, pr in placed)

    for cls, gen in cfg.classes.items():
        for _ in range(int(rng.integers(gen.count[0], gen.count[1] + 1))):
            dims = np.asarray(gen.dims_mean) + np.clip(rng.normal(size=3), -2, 2) * gen.dims_std
            l, w, h = (float(max(d, 0.2)) for d in dims)
            r = 0.5 * math.hypot(l, w) + 0.2
            for _try in range(20):
                # uniform in range, then bearing
                x = float(rng.uniform(*gen.range_x))
                bearing = float(rng.uniform(-half_fov, half_fov))
                y = (x - cam_x) * math.tan(bearing)
                if free(x, y, r):
                    break
            else:
                continue
            if rng.random() < gen.aligned:
                psi = float(rng.choice([0.0, math.pi]) + rng.normal(0.0, gen.yaw_jitter))
            else:
                psi = float(rng.uniform(-math.pi, math.pi))
            z = float(ground.height(x, y)) + h / 2.0
            if cls == "car":
                colour = _CAR_COLOURS[rng.integers(len(_CAR_COLOURS))] * rng.uniform(0.85, 1.1)
            else:
                colour = rng.uniform(0.1, 0.9, 3)
            colour = tuple(float(c) for c in np.clip(colour, 0.0, 1.0))
            placed.append((x, y, r))
            oid = len(objects) + 1
            box = Box3D(x, y, z, l, w, h, float(wrap_angle(psi)))
            objects.append(SceneObject(oid, cls, box, colour, True, f"{cls}_{oid}"))

    for _ in range(int(rng.integers(cfg.clutter[0], cfg.clutter[1] + 1))):
        kind = str(rng.choice(["wall", "pole", "vegetation", "building"], p=[0.3, 0.3, 0.25, 0.15]))
        side = float(rng.choice([-1.0, 1.0]))
        x = float(rng.uniform(3.0, 80.0))
        if kind == "wall":
            l, w, h = float(rng.uniform(3, 25)), 0.3, float(rng.uniform(0.8, 3.0))
            y, psi = side * float(rng.uniform(7.0, 14.0)), float(rng.normal(0.0, 0.1))
        elif kind == "pole":
            l = w = float(rng.uniform(0.12, 0.35))
            h = float(rng.uniform(2.5, 8.0))
            y, psi = side * float(rng.uniform(6.5, 12.0)), 0.0
        elif kind == "vegetation":
            l = w = float(rng.uniform(1.0, 4.5))
            h = float(rng.uniform(1.0, 6.0))
            y, psi = side * float(rng.uniform(7.0 + l / 2, 18.0)), float(rng.uniform(0, np.pi))
        else:
            l, w = float(rng.uniform(8, 25)), float(rng.uniform(8, 20))
            h = float(rng.uniform(5, 20))
            y, psi = side * float(rng.uniform(12.0 + w / 2, 30.0)), float(rng.normal(0.0, 0.2))
        r = 0.5 * math.hypot(l, w)
        if kind != "wall" and not free(x, y, r):
            continue
        z = float(ground.height(x, y)) + h / 2.0
        grey = rng.uniform(0.35, 0.8)
        colour = (
            (0.1, float(rng.uniform(0.3, 0.5)), 0.1)
            if kind == "vegetation"
            else tuple(float(np.clip(grey + rng.normal(0, 0.05), 0, 1)) for _ in range(3))
        )
        placed.append((x, y, r))
        oid = len(objects) + 1
        objects.append(SceneObject(oid, kind, Box3D(x, y, z, l, w, h, psi), colour, False))
    return World(0.0, tuple(objects), ground)


def random_render_config(rng: np.random.Generator | int | None = None) -> RenderConfig:
    """A random lighting / surface / sensor configuration for training renders."""
    rng = np.random.default_rng(rng)
    tint = rng.uniform(-0.05, 0.05, 3)
    light = Lighting(
        sun_azimuth=float(rng.uniform(-np.pi, np.pi)),
        sun_elevation=float(rng.uniform(0.2, 1.4)),
        ambient=float(rng.uniform(0.3, 0.65)),
        brightness=float(rng.uniform(0.7, 1.25)),
        sky_top=tuple(float(c) for c in np.clip(np.array([0.42, 0.58, 0.85]) + tint, 0, 1)),
        sky_horizon=tuple(float(c) for c in np.clip(np.array([0.78, 0.84, 0.9]) + tint, 0, 1)),
        fog_distance=float(rng.uniform(150.0, 700.0)),
    )
    road = float(rng.uniform(0.25, 0.45))
    return RenderConfig(
        lighting=light,
        road_half_width=float(rng.uniform(5.0, 9.0)),
        road_color=(road, road, road + float(rng.uniform(0, 0.03))),
        grass_color=tuple(float(c) for c in rng.uniform([0.25, 0.35, 0.12], [0.45, 0.55, 0.3])),
        lane_width=float(rng.choice([0.0, 3.0, 3.5])),
        texture=float(rng.uniform(0.03, 0.15)),
        shadow=float(rng.uniform(0.3, 0.7)),
        noise_sigma=float(rng.uniform(1.0, 4.0)),
        blur_sigma=float(rng.uniform(0.3, 1.0)),
    )


def _visibility_labels(
    world: World, calib: CameraCalib, object_ids: np.ndarray
) -> list[tuple[SceneObject, ObjectLabel]]:
    """Labels of the road users with truncation and occlusion measured on the id buffer.

    ``visible = visible pixels / pixels of the projected box's convex hull`` (unoccluded
    objects do not fill their hull: about 0.8 for cars, 0.55 for pedestrians), then KITTI-like
    levels: occluded 0 if ``visible >= 0.5``, 1 if ``>= 0.3``, 2 if ``>= 0.1``, else 3.
    """
    out = []
    H, W = object_ids.shape
    counts = np.bincount(object_ids[object_ids > 0].ravel(), minlength=len(world.objects) + 2)
    for obj in world.objects:
        if not obj.is_road_user:
            continue
        uv, depth = calib.project(obj.box.corners())
        if np.any(depth <= 0.1):
            continue
        hull = cv2.convexHull(np.round(uv * 16).astype(np.int32))
        full_area = cv2.contourArea(hull.astype(np.float32) / 16.0)
        if full_area < 1.0:
            continue
        mask = np.zeros((H, W), dtype=np.uint8)
        cv2.fillConvexPoly(mask, hull, 1, shift=4)
        in_image = float(mask.sum())
        truncated = float(np.clip(1.0 - in_image / full_area, 0.0, 1.0))
        vis_count = counts[obj.id] if obj.id < len(counts) else 0
        visible = vis_count / max(in_image, 1.0)
        occluded = 0 if visible >= 0.5 else 1 if visible >= 0.3 else 2 if visible >= 0.1 else 3
        label = label_from_box(obj.kind, obj.box, calib, truncated, occluded)
        if label is not None:
            out.append((obj, label))
    return out


def render_sample(
    calib: CameraCalib,
    rng: np.random.Generator | int | None = None,
    scene: SceneGenConfig | None = None,
) -> tuple[np.ndarray, list[ObjectLabel], World]:
    """Render one random scene: ``(image (H, W, 3) uint8, labels, world)``.

    Every road user whose box is in front of the camera gets a label (with its measured
    truncation and occlusion), so the caller decides which ones to train or score on.
    """
    rng = np.random.default_rng(rng)
    world = random_world(calib, rng, scene)
    r = render(world, calib, rng=rng, config=random_render_config(rng))
    labels = [lab for _, lab in _visibility_labels(world, calib, r.object_ids)]
    return r.image, labels, world


# --------------------------------------------------------------------------------------------
# KITTI object layout
# --------------------------------------------------------------------------------------------


def write_kitti_labels(path: str | Path, labels: Sequence[ObjectLabel]) -> None:
    """Write labels as a KITTI object ``label_2`` file (location = *bottom* centre)."""
    lines = []
    for lab in labels:
        name = _KITTI_NAME.get(lab.cls, "DontCare")
        l, w, h = lab.dims
        x, y, z = lab.centre
        lines.append(
            f"{name} {lab.truncated:.3f} {lab.occluded:d} {lab.alpha:.5f} "
            + " ".join(f"{b:.2f}" for b in lab.box2d)
            + f" {h:.4f} {w:.4f} {l:.4f} {x:.4f} {y + h / 2:.4f} {z:.4f} {lab.ry:.5f}"
        )
    Path(path).write_text("\n".join(lines) + ("\n" if lines else ""))


def read_kitti_labels(path: str | Path) -> list[ObjectLabel]:
    """Read a KITTI object ``label_2`` file (15 or 16 columns per line).

    Types outside :data:`KITTI_TYPES` become ``"ignore"`` labels (DontCare regions and
    Van/Truck/... boxes that the loss must not punish).

    Raises
    ------
    ValueError
        If the file is missing or a line is malformed (names file and line).
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"KITTI label file not found: {path}")
    out = []
    for no, text in enumerate(path.read_text().splitlines(), start=1):
        tok = text.split()
        if not tok:
            continue
        if len(tok) not in (15, 16):
            raise ValueError(f"{path}:{no}: expected 15 or 16 columns, got {len(tok)}")
        try:
            vals = [float(t) for t in tok[1:15]]
        except ValueError as err:
            raise ValueError(f"{path}:{no}: non-numeric field ({err})") from None
        trunc, occ, _alpha, x1, y1, x2, y2, h, w, l, x, y, z, ry = vals
        cls = KITTI_TYPES.get(tok[0], "ignore")
        if cls == "ignore" or min(h, w, l) <= 0:
            cls, h, w, l, x, y, z, ry = "ignore", 1.0, 1.0, 1.0, 0.0, 0.0, 1.0, 0.0
        out.append(
            ObjectLabel(
                cls=cls,
                centre=(x, y - h / 2.0, z),
                dims=(l, w, h),
                ry=float(wrap_angle(ry)),
                box2d=(x1, y1, x2, y2),
                truncated=float(np.clip(trunc, 0.0, 1.0)),
                occluded=int(occ),
            )
        )
    return out


def read_kitti_p2(path: str | Path) -> np.ndarray:
    """Read the ``P2`` (3, 4) matrix from a KITTI object or tracking calibration file."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"KITTI calibration file not found: {path}")
    for text in path.read_text().splitlines():
        tok = text.split()
        if tok and tok[0].rstrip(":") == "P2":
            if len(tok) != 13:
                raise ValueError(f"{path}: P2 needs 12 numbers, got {len(tok) - 1}")
            return np.array([float(t) for t in tok[1:]]).reshape(3, 4)
    raise ValueError(f"{path}: no P2 line")


def _write_calib(path: Path, P2: np.ndarray) -> None:
    P0 = P2.copy()
    P0[:, 3] = 0.0
    row = " ".join(f"{v:.12e}" for v in P2.ravel())
    eye = " ".join(f"{v:.12e}" for v in np.eye(3).ravel())
    tr = " ".join(f"{v:.12e}" for v in np.hstack([np.eye(3), np.zeros((3, 1))]).ravel())
    p0 = " ".join(f"{v:.12e}" for v in P0.ravel())
    path.write_text(
        f"P0: {p0}\nP1: {p0}\nP2: {row}\nP3: {row}\nR0_rect: {eye}\n"
        f"Tr_velo_to_cam: {tr}\nTr_imu_to_velo: {tr}\n"
    )


def scale_calib(calib: CameraCalib, scale: float) -> CameraCalib:
    """The calibration of the same camera after resizing its image by ``scale``.

    Pixel coordinates of the resized image are ``u' = s u`` (OpenCV's area/linear resize maps
    pixel centres as ``u' + 0.5 = s (u + 0.5)``; the half-pixel term is below the label
    precision and ignored), so the first two rows of ``P`` are multiplied by ``s``.
    """
    positive_float("scale", scale)
    P = calib.P.copy()
    P[:2] *= scale
    return CameraCalib(
        P=P,
        T_cam_ego=calib.T_cam_ego,
        width=max(1, round(calib.width * scale)),
        height=max(1, round(calib.height * scale)),
    )


def write_sim_dataset(
    root: str | Path,
    n_frames: int,
    seed: int,
    calib: CameraCalib | None = None,
    scale: float = 1.0,
    scene: SceneGenConfig | None = None,
    progress: bool = False,
) -> Path:
    """Render ``n_frames`` random scenes into ``root`` in the KITTI object layout.

    Frames are rendered at ``calib``'s resolution, then resized by ``scale`` (area
    interpolation) with labels and ``P2`` scaled to match. Frame ``i`` uses the seed
    ``(seed, i)``, so a partially written folder resumes where it stopped (existing frames
    are kept).

    Returns
    -------
    Path
        ``root``.
    """
    if n_frames < 1:
        raise ValueError(f"n_frames must be >= 1, got {n_frames}")
    calib = kitti_p2_calib() if calib is None else calib
    root = Path(root)
    for sub in ("image_2", "label_2", "calib"):
        (root / sub).mkdir(parents=True, exist_ok=True)
    out_calib = scale_calib(calib, scale) if scale != 1.0 else calib
    frames: Iterator[int] = iter(range(n_frames))
    if progress:
        from tqdm import tqdm

        frames = iter(tqdm(range(n_frames), desc="render", unit="frame"))
    for i in frames:
        name = f"{i:06d}"
        if (root / "label_2" / f"{name}.txt").is_file() and (
            root / "image_2" / f"{name}.png"
        ).is_file():
            continue
        image, labels, _ = render_sample(calib, np.random.default_rng([seed, i]))
        if scale != 1.0:
            image = cv2.resize(
                image, (out_calib.width, out_calib.height), interpolation=cv2.INTER_AREA
            )
            labels = [
                ObjectLabel(
                    lab.cls, lab.centre, lab.dims, lab.ry,
                    tuple(float(b * scale) for b in lab.box2d),  # type: ignore[arg-type]
                    lab.truncated, lab.occluded,
                )
                for lab in labels
            ]  # fmt: skip
        cv2.imwrite(str(root / "image_2" / f"{name}.png"), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
        _write_calib(root / "calib" / f"{name}.txt", out_calib.P)
        write_kitti_labels(root / "label_2" / f"{name}.txt", labels)
    return root


@dataclass(frozen=True)
class KittiFrame:
    """One frame of a KITTI-layout folder: RGB image, ``P2`` and labels."""

    name: str
    image: np.ndarray
    P2: np.ndarray
    labels: list[ObjectLabel]


class KittiObjectFolder:
    """A folder in the KITTI object layout: ``image_2/*.png``, ``label_2/*.txt``, ``calib/*.txt``.

    Works for the real KITTI object benchmark (``training/``) and for folders written by
    :func:`write_sim_dataset`.

    Parameters
    ----------
    root : path
        The folder that holds ``image_2``, ``label_2`` and ``calib``.
    names : sequence of str, optional
        Frame names (file stems) to use, e.g. a train/val split; default all labelled frames.
    """

    def __init__(self, root: str | Path, names: Sequence[str] | None = None) -> None:
        self.root = Path(root)
        for sub in ("image_2", "label_2", "calib"):
            if not (self.root / sub).is_dir():
                raise ValueError(
                    f"{self.root} is not in the KITTI object layout: missing {sub}/ "
                    "(expected image_2/, label_2/, calib/)"
                )
        if names is None:
            names = sorted(p.stem for p in (self.root / "label_2").glob("*.txt"))
        self.names = list(names)
        if not self.names:
            raise ValueError(f"no labelled frames in {self.root / 'label_2'}")

    def __len__(self) -> int:
        return len(self.names)

    def __getitem__(self, index: int) -> KittiFrame:
        name = self.names[index]
        img_path = self.root / "image_2" / f"{name}.png"
        bgr = cv2.imread(str(img_path), cv2.IMREAD_COLOR)
        if bgr is None:
            raise ValueError(f"cannot read image {img_path}")
        return KittiFrame(
            name=name,
            image=cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB),
            P2=read_kitti_p2(self.root / "calib" / f"{name}.txt"),
            labels=read_kitti_labels(self.root / "label_2" / f"{name}.txt"),
        )
