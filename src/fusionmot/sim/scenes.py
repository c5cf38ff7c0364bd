"""Random scenes for the camera detector: layouts, renders, labels and datasets.

* :func:`random_world` draws a seeded random layout of road users and clutter in front of a
  camera (:class:`SceneGenConfig`); :func:`render_sample` renders it with random lighting
  (:func:`random_render_config`) and labels it from the :class:`~fusionmot.sim.world.World`
  (occlusion from the renderer's id buffer) as camera-frame
  :class:`~fusionmot.datasets.kitti.ObjectLabel` boxes.
* :func:`write_sim_dataset` caches rendered frames to a folder **in the KITTI object layout**
  (``image_2/``, ``label_2/``, ``calib/``), optionally downscaled (the calibration is scaled
  with the image), which :class:`~fusionmot.datasets.kitti.KittiObjectFolder` reads, so the
  real KITTI object benchmark trains through the same code; :func:`training_renders` keys
  such a cache by seed, scale and :data:`~fusionmot.sim.render.RENDER_VERSION`.
* :class:`RenderedFrames` renders frame ``i`` of seed ``s`` on demand (picklable, for
  worker processes), as the depth refiner's training reads frames.

Every frame is seeded by ``(seed, i)`` and rendered through :func:`training_calib`, the
geometry of the shipped detector's training and evaluation.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterator, Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from .._validate import nonneg_float, positive_float, prob_float
from ..classes import CLASS_NAMES, class_info
from ..config import from_dict
from ..datasets.kitti import (
    ObjectLabel,
    kitti_p2_calib,
    label_from_box,
    write_object_calib,
    write_object_labels,
)
from ..geometry import Box3D, CameraCalib, scale_calib, wrap_angle
from .render import RENDER_VERSION, Lighting, RenderConfig, render
from .world import Ground, SceneObject, World

__all__ = [
    "training_calib",
    "SceneGenConfig",
    "ClassGen",
    "random_world",
    "random_render_config",
    "render_sample",
    "write_sim_dataset",
    "training_renders",
    "RenderedFrames",
]

logger = logging.getLogger(__name__)


def training_calib() -> CameraCalib:
    """The camera of the training and evaluation renders: KITTI ``P2`` (1242 x 375), level,
    1.65 m above the ground, with the ego origin on the ground *under the camera*
    (:func:`fusionmot.datasets.kitti.kitti_p2_calib` with ``mount_x = 0``).

    The shipped detector was trained at this geometry and ``fusionmot eval-detector`` scores
    it there. It is not the simulator's ``kitti_p2`` scenario preset
    (:func:`fusionmot.sim.camera.kitti_p2_calib`), whose ego origin is 0.27 m behind the
    camera, under the Velodyne of the KITTI car: the random layouts are drawn in the ego
    frame, so the two give different scenes.
    """
    return kitti_p2_calib(mount_x=0.0)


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
    """The training scenes' road users; their mean sizes are the registry's ``render_dims``."""
    dims = {c: class_info(c).render_dims for c in CLASS_NAMES}
    return {
        "car": ClassGen((1, 7), (4.0, 60.0), dims["car"], (0.35, 0.1, 0.12), 0.6),
        "pedestrian": ClassGen((0, 5), (3.0, 35.0), dims["pedestrian"], (0.1, 0.07, 0.1), 0.3),
        "cyclist": ClassGen((0, 2), (3.0, 45.0), dims["cyclist"], (0.1, 0.06, 0.08), 0.7),
    }


@dataclass(frozen=True)
class SceneGenConfig:
    """Random scene layout for detector training (see :func:`random_world`).

    Attributes
    ----------
    classes : mapping of str to ClassGen
        Road-user classes (keys must be classes of :mod:`fusionmot.classes`).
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
            if name not in CLASS_NAMES:
                raise ValueError(
                    f"SceneGenConfig.classes: unknown class {name!r}, use {CLASS_NAMES}"
                )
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
# Datasets in the KITTI object layout
# --------------------------------------------------------------------------------------------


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

    Frames are rendered at ``calib``'s resolution (default :func:`training_calib`), then
    resized by ``scale`` (area interpolation) with labels and ``P2`` scaled to match. Frame
    ``i`` uses the seed ``(seed, i)``, so a partially written folder resumes where it stopped
    (existing frames are kept).

    Returns
    -------
    Path
        ``root``.
    """
    if n_frames < 1:
        raise ValueError(f"n_frames must be >= 1, got {n_frames}")
    calib = training_calib() if calib is None else calib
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
        image, labels, _ = render_sample(calib, np.random.default_rng([seed, i]), scene)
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
        write_object_calib(root / "calib" / f"{name}.txt", out_calib.P)
        write_object_labels(root / "label_2" / f"{name}.txt", labels)
    return root


def training_renders(
    cache: str | Path, n_frames: int, seed: int, scale: float = 1.0, progress: bool = False
) -> Path:
    """Render (or reuse) the detector's training frames under ``cache``.

    The frames go to the subfolder ``seed<seed>_s<scale>_r<RENDER_VERSION>`` of ``cache``
    (:func:`write_sim_dataset`, default scenes, :func:`training_calib`): the renderer version
    is part of the key, so frames of an older renderer are not reused.

    Returns
    -------
    Path
        The subfolder, in the KITTI object layout.
    """
    root = Path(cache) / f"seed{seed}_s{scale:g}_r{RENDER_VERSION}"
    logger.info("rendering / reusing %d frames in %s", n_frames, root)
    return write_sim_dataset(root, n_frames, seed, scale=scale, progress=progress)


@dataclass(frozen=True)
class RenderedFrames:
    """Random rendered scenes on demand: ``frames(seed, i)`` renders frame ``i`` of ``seed``.

    Picklable, so worker processes can render (``fusionmot train-refiner --workers``).

    Attributes
    ----------
    scene : SceneGenConfig
        The random scenes.
    calib : CameraCalib, optional
        The camera; default :func:`training_calib`.
    """

    scene: SceneGenConfig = field(default_factory=SceneGenConfig)
    calib: CameraCalib | None = None

    @classmethod
    def from_overrides(
        cls, scene: Mapping[str, Any], where: str = "scene", calib: CameraCalib | None = None
    ) -> RenderedFrames:
        """Frames of the :class:`SceneGenConfig` whose fields ``scene`` changes from the
        defaults (YAML-like, e.g. ``{"hilly": 0.7}``; an unknown field is refused, named by
        ``where``)."""
        return cls(from_dict(SceneGenConfig, dict(scene), where), calib)

    def __call__(
        self, seed: int, index: int
    ) -> tuple[np.ndarray, CameraCalib, list[ObjectLabel], object]:
        """``(image, calib, labels, ground)`` of frame ``index``, seeded by ``(seed, index)``;
        ``ground`` is the scene's :meth:`Ground.height <fusionmot.sim.world.Ground.height>`."""
        calib = training_calib() if self.calib is None else self.calib
        image, labels, world = render_sample(calib, np.random.default_rng([seed, index]),
                                             self.scene)  # fmt: skip
        return image, calib, labels, world.ground.height

    def describe(self) -> dict:
        """What the frames depend on besides the seeds (a JSON-able key for caches)."""
        key: dict = asdict(self.scene)
        if self.calib is not None:
            key = {"scene": key, "P": self.calib.P.tolist(),
                   "T_cam_ego": self.calib.T_cam_ego.tolist(),
                   "size": [self.calib.width, self.calib.height]}  # fmt: skip
        return key
