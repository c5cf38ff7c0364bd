"""Simulated cameras: calibration presets and a fast monocular-detection noise model.

Presets
-------
:func:`kitti_p2_calib`
    KITTI's left colour camera as the KITTI car carries it: ``P2`` of the KITTI tracking
    calibration (1242 x 375, f = 721.5 px), camera 1.65 m above the ground and 0.27 m ahead
    of the Velodyne; the ego origin is on the ground under the Velodyne. (The detector's
    training renders put the ego origin under the camera instead:
    :func:`fusionmot.sim.scenes.training_calib`.)
:func:`zed2i_calib`
    A 120 deg horizontal-FOV pinhole like the paper's ZED 2i (1280 x 720, f = 369.5 px),
    mounted at the front of the roof of the paper's car (x = 1.0 m, z = 1.45 m).

The detection-noise model (:class:`CameraNoiseModel`)
-----------------------------------------------------
Emits :class:`~fusionmot.types.CameraMeasurement` directly from a
:class:`~fusionmot.sim.world.World`, without rendering, for tracker studies. What it models,
per class (all numbers in :class:`ClassNoise`, defaults in :data:`DEFAULT_CLASS_NOISE`):

* **Field of view and occlusion**: an object is a candidate when its box centre projects
  inside the image; its *visible fraction* is the share of sample points on the box that the
  camera centre sees unobstructed (ray casting against every other object). Detection
  probability is ``p_detect * clip((vis - min_visible) / (full_visible - min_visible), 0, 1)``
  times a range factor that falls linearly from 1 at ``range_full`` to 0 at ``range_max``.
* **Position error growing with range**, in the camera's ground-plane viewing direction:
  depth (along the ray) ``sigma_d = depth_std[0] + depth_std[1] r`` and lateral
  ``sigma_l = lateral_std[0] + lateral_std[1] r``. Monocular depth comes from the apparent
  size/ground contact and degrades roughly linearly with range (SMOKE/CenterNet-style
  detectors on KITTI: a few percent of range); the bearing is precise, so lateral errors are
  an order of magnitude smaller.
* **Temporal correlation**: errors are AR(1) per object, ``e_k = rho e_{k-1} +
  sqrt(1 - rho^2) n_k``, because a CNN makes nearly the same mistake on nearly the same image
  (the paper's introduction stresses this; a Kalman filter cannot average it away).
* **Heading** noise ``N(0, heading_std^2)`` (also AR(1)) and **heading flips** by pi with
  probability ``flip_prob`` (front/back confusion, common for pedestrians and cyclists).
* **Misses** (above), **false positives**: Poisson(``false_positive_rate``) ghosts per frame
  at random positions in the FOV, plus clutter (poles, vegetation) mistaken for a class with
  probability ``clutter_fp_prob`` per visible clutter object and frame.
* Box size noise (relative ``dims_std``), detection score (higher for near, visible
  objects), and the image box of the true 3D box.

Parked road users are detected like moving ones: a real detector sees parked cars.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from .._validate import nonneg_float, positive_float, prob_float
from ..classes import CLASS_NAMES
from ..datasets.kitti import KITTI_CAMERA_AHEAD_OF_VELODYNE, KITTI_CAMERA_HEIGHT, KITTI_P2
from ..datasets.kitti import kitti_p2_calib as _kitti_p2_calib
from ..geometry import Box3D, CameraCalib, wrap_angle
from ..types import CameraMeasurement
from .raycast import cast_rays
from .scenario import DEFAULT_DIMS
from .world import SceneObject, World

__all__ = [
    "KITTI_P2",
    "kitti_p2_calib",
    "zed2i_calib",
    "camera_preset",
    "CAMERA_PRESETS",
    "camera_centre",
    "ClassNoise",
    "CameraNoiseConfig",
    "DEFAULT_CLASS_NOISE",
    "CameraNoiseModel",
    "visible_fraction",
]


# ----------------------------------------------------------------------------- presets

def kitti_p2_calib(
    mount_height: float = KITTI_CAMERA_HEIGHT, mount_x: float = KITTI_CAMERA_AHEAD_OF_VELODYNE
) -> CameraCalib:
    """The ``kitti_p2`` preset: KITTI P2 (1242 x 375) on the KITTI car, a level camera-rect
    frame at ``(mount_x, 0, mount_height)``.

    The ego origin is on the ground under the Velodyne (which sits at 1.73 m); the
    rectified camera-0 frame is 1.65 m high and 0.27 m ahead
    (:func:`fusionmot.datasets.kitti.kitti_p2_calib` with ``mount_x =``
    :data:`~fusionmot.datasets.kitti.KITTI_CAMERA_AHEAD_OF_VELODYNE`). ``P2`` itself holds
    the 0.06 m offset of camera 2.
    """
    return _kitti_p2_calib(mount_height=mount_height, mount_x=mount_x)


def zed2i_calib(
    width: int = 1280, height: int = 720, hfov_deg: float = 120.0,
    mount_height: float = 1.45, mount_x: float = 1.0,
) -> CameraCalib:
    """A wide pinhole camera like the paper's ZED 2i (120 deg horizontal FOV)."""
    return CameraCalib.from_fov(
        width, height, np.radians(hfov_deg), mount_height=mount_height, mount_x=mount_x
    )


CAMERA_PRESETS = ("kitti_p2", "zed2i")


def camera_preset(name: str) -> CameraCalib:
    """Calibration by preset name (one of :data:`CAMERA_PRESETS`)."""
    if name == "kitti_p2":
        return kitti_p2_calib()
    if name == "zed2i":
        return zed2i_calib()
    raise ValueError(f"unknown camera preset {name!r}; presets are {CAMERA_PRESETS}")


def camera_centre(calib: CameraCalib) -> np.ndarray:
    """Optical centre in the ego frame, ``C = T_ego_cam (-K^-1 p_4)`` [m], shape (3,)."""
    c_cam = -np.linalg.solve(calib.K, calib.P[:, 3])
    return calib.cam_to_ego(c_cam[None, :])[0]


# ----------------------------------------------------------------------------- noise model


@dataclass(frozen=True)
class ClassNoise:
    """Noise of the simulated detector for one class (see the module docstring).

    Attributes
    ----------
    p_detect : float
        Detection probability of a fully visible object within ``range_full``.
    range_full, range_max : float
        Range [m] up to which ``p_detect`` holds, and where it has fallen to 0.
    depth_std, lateral_std : tuple of float
        ``(a, b)`` of ``sigma = a + b r`` [m, m/m] along and across the viewing ray.
    heading_std_deg : float
        Heading noise [deg].
    flip_prob : float
        Probability of a pi heading flip per detection.
    correlation : float
        AR(1) coefficient ``rho`` in [0, 1) of the per-object errors across frames.
    dims_std : float
        Relative noise of ``(l, w, h)``.
    """

    p_detect: float = 0.95
    range_full: float = 40.0
    range_max: float = 80.0
    depth_std: tuple[float, float] = (0.10, 0.025)
    lateral_std: tuple[float, float] = (0.05, 0.004)
    heading_std_deg: float = 4.0
    flip_prob: float = 0.01
    correlation: float = 0.7
    dims_std: float = 0.05

    def __post_init__(self) -> None:
        prob_float("ClassNoise.p_detect", self.p_detect)
        positive_float("ClassNoise.range_full", self.range_full)
        if positive_float("ClassNoise.range_max", self.range_max) <= self.range_full:
            raise ValueError(
                f"ClassNoise.range_max must exceed range_full={self.range_full}, "
                f"got {self.range_max}"
            )
        for name in ("depth_std", "lateral_std"):
            value = getattr(self, name)
            if len(value) != 2:
                raise ValueError(f"ClassNoise.{name} must be (a, b), got {value!r}")
            for v in value:
                nonneg_float(f"ClassNoise.{name}", v)
        nonneg_float("ClassNoise.heading_std_deg", self.heading_std_deg)
        prob_float("ClassNoise.flip_prob", self.flip_prob)
        if not 0.0 <= self.correlation < 1.0:
            raise ValueError(f"ClassNoise.correlation must be in [0, 1), got {self.correlation}")
        nonneg_float("ClassNoise.dims_std", self.dims_std)


#: Defaults per class. Cars: the best-detected class (many training examples, rigid box);
#: pedestrians: the worst orientation (thin, articulated, front/back ambiguity); cyclists
#: in between. Ranges reflect the apparent size in a 1280-px 120-deg image.
DEFAULT_CLASS_NOISE: dict[str, ClassNoise] = {
    "car": ClassNoise(
        p_detect=0.95, range_full=40.0, range_max=80.0, depth_std=(0.10, 0.025),
        lateral_std=(0.05, 0.004), heading_std_deg=4.0, flip_prob=0.01, correlation=0.7,
    ),
    "cyclist": ClassNoise(
        p_detect=0.9, range_full=30.0, range_max=60.0, depth_std=(0.10, 0.03),
        lateral_std=(0.05, 0.004), heading_std_deg=8.0, flip_prob=0.02, correlation=0.7,
    ),
    "pedestrian": ClassNoise(
        p_detect=0.88, range_full=25.0, range_max=50.0, depth_std=(0.08, 0.03),
        lateral_std=(0.04, 0.004), heading_std_deg=12.0, flip_prob=0.03, correlation=0.6,
    ),
}


@dataclass(frozen=True)
class CameraNoiseConfig:
    """The simulated detector.

    Attributes
    ----------
    classes : mapping of str to ClassNoise
        Per-class noise; road-user kinds missing here are never detected.
    min_visible, full_visible : float
        Visible-fraction thresholds of the detection probability ramp.
    samples : int
        Sample points per axis on the box for the visibility test (``samples^2`` rays).
    false_positive_rate : float
        Mean number of ghost detections per frame (Poisson).
    false_positive_range : tuple of float
        Range interval [m] of the ghosts.
    clutter_fp_prob : float
        Probability per visible pole/vegetation object and frame of a false detection.
    clutter_fp_class : str
        Class reported for clutter false positives.
    report_covariance : bool
        Attach the model's own ``(x, y, psi)`` covariance to each detection (an oracle
        that real detectors do not give; off by default).
    """

    classes: dict[str, ClassNoise] = field(default_factory=lambda: dict(DEFAULT_CLASS_NOISE))
    min_visible: float = 0.15
    full_visible: float = 0.5
    samples: int = 4
    false_positive_rate: float = 0.1
    false_positive_range: tuple[float, float] = (5.0, 40.0)
    clutter_fp_prob: float = 0.01
    clutter_fp_class: str = "pedestrian"
    report_covariance: bool = False

    def __post_init__(self) -> None:
        if not self.classes:
            raise ValueError("CameraNoiseConfig.classes must not be empty")
        for cls in self.classes:
            if cls not in CLASS_NAMES:
                raise ValueError(f"CameraNoiseConfig.classes: unknown class {cls!r}")
        prob_float("CameraNoiseConfig.min_visible", self.min_visible)
        if not self.min_visible < prob_float("CameraNoiseConfig.full_visible", self.full_visible):
            raise ValueError(
                "CameraNoiseConfig.full_visible must exceed min_visible, "
                f"got {self.full_visible} <= {self.min_visible}"
            )
        if isinstance(self.samples, bool) or not isinstance(self.samples, int) or self.samples < 2:
            raise ValueError(f"CameraNoiseConfig.samples must be an int >= 2, got {self.samples!r}")
        nonneg_float("CameraNoiseConfig.false_positive_rate", self.false_positive_rate)
        lo, hi = self.false_positive_range
        if not 0.0 < lo < hi:
            raise ValueError(
                f"CameraNoiseConfig.false_positive_range must be 0 < min < max, got {(lo, hi)}"
            )
        prob_float("CameraNoiseConfig.clutter_fp_prob", self.clutter_fp_prob)
        if self.clutter_fp_class not in self.classes:
            raise ValueError(
                f"CameraNoiseConfig.clutter_fp_class {self.clutter_fp_class!r} is not in classes"
            )


def _sample_points(box: Box3D, n: int) -> np.ndarray:
    """``n*n`` points on the box's vertical mid-planes (a cross, shrunk by 10 %), ego frame."""
    s = np.linspace(-0.45, 0.45, n)
    a, b = np.meshgrid(s, s)
    a, b = a.ravel(), b.ravel()
    c, si = np.cos(box.psi), np.sin(box.psi)
    # half the samples on the length-height plane, half on the width-height plane
    along = np.concatenate([a * box.l, np.zeros_like(a)])
    across = np.concatenate([np.zeros_like(a), a * box.w])
    up = np.concatenate([b, b]) * box.h
    return np.column_stack(
        [box.x + c * along - si * across, box.y + si * along + c * across, box.z + up]
    )


def _possible_occluders(
    obj: SceneObject, objects: Sequence[SceneObject], origin: np.ndarray
) -> list[SceneObject]:
    """Objects whose bounding circle, seen from ``origin``, overlaps ``obj``'s and is nearer.

    A conservative cull: the angular half-width of an object at distance ``d`` with
    bounding radius ``rho`` is ``asin(min(1, rho / d))``.
    """
    def polar(o: SceneObject) -> tuple[float, float, float]:
        dx, dy = o.box.x - origin[0], o.box.y - origin[1]
        d = float(np.hypot(dx, dy))
        rho = 0.5 * float(np.hypot(o.box.l, o.box.w))
        half = np.pi if d <= rho else float(np.arcsin(rho / d))
        return float(np.arctan2(dy, dx)), d - rho, half

    az_t, near_t, half_t = polar(obj)
    far_t = near_t + obj.box.l + obj.box.w
    out = []
    for o in objects:
        if o.id == obj.id:
            continue
        az, near, half = polar(o)
        if near > far_t:
            continue
        if abs(float(wrap_angle(az - az_t))) <= half + half_t + 1e-3:
            out.append(o)
    return out


def visible_fraction(
    obj: SceneObject,
    world: World,
    origin: np.ndarray,
    samples: int = 4,
    shapes: Mapping[str, str] | None = None,
) -> float:
    """Share of sample points on ``obj`` seen from ``origin`` without an obstruction.

    A point counts as visible when the first hit along the ray from ``origin`` is ``obj``
    itself or lies beyond the point (the ground is included as an occluder for hills).
    """
    pts = _sample_points(obj.box, samples)
    d = pts - origin
    dist = np.linalg.norm(d, axis=1)
    d = d / dist[:, None]
    others = _possible_occluders(obj, world.objects, origin)
    t, labels, _ = cast_rays(others, world.ground, origin, d, shapes)
    return float(np.mean(t >= dist - 1e-6))


class CameraNoiseModel:
    """A seeded, stateful simulated monocular 3D detector (see the module docstring).

    Parameters
    ----------
    calib : CameraCalib
        The camera.
    config : CameraNoiseConfig, optional
        Noise parameters.
    rng : numpy Generator, int or None
        Seed of all random draws.

    Notes
    -----
    State (the AR(1) errors per object id) carries from one :meth:`detect_world` call to
    the next; call :meth:`reset` between sequences.
    """

    def __init__(
        self,
        calib: CameraCalib,
        config: CameraNoiseConfig | None = None,
        rng: np.random.Generator | int | None = None,
    ) -> None:
        if not isinstance(calib, CameraCalib):
            raise ValueError(f"calib must be a CameraCalib, got {type(calib).__name__}")
        self.calib = calib
        self.config = config or CameraNoiseConfig()
        self.rng = np.random.default_rng(rng)
        self.origin = camera_centre(calib)
        self._state: dict[int, np.ndarray] = {}
        self.last_visibility: dict[int, float] = {}

    def reset(self) -> None:
        """Forget the correlated error states."""
        self._state.clear()

    # -- helpers
    def _in_image(self, p: np.ndarray) -> bool:
        uv, depth = self.calib.project(p[None, :])
        u, v = uv[0]
        return bool(
            depth[0] > 0.5 and 0.0 <= u < self.calib.width and 0.0 <= v < self.calib.height
        )

    def _ar1(self, key: int, rho: float) -> np.ndarray:
        n = self.rng.normal(size=3)
        prev = self._state.get(key)
        e = n if prev is None else rho * prev + np.sqrt(1.0 - rho * rho) * n
        self._state[key] = e
        return e

    def visibility(self, world: World) -> dict[int, float]:
        """Visible fraction of every road user whose centre is in the image (0 otherwise)."""
        out: dict[int, float] = {}
        for obj in world.objects:
            if not obj.is_road_user:
                continue
            centre = np.array([obj.box.x, obj.box.y, obj.box.z])
            if not self._in_image(centre):
                out[obj.id] = 0.0
                continue
            out[obj.id] = visible_fraction(obj, world, self.origin, self.config.samples)
        return out

    def _measure(
        self, box: Box3D, cls: str, noise: ClassNoise, key: int, vis: float
    ) -> CameraMeasurement:
        rel = np.array([box.x, box.y]) - self.origin[:2]
        r = float(np.hypot(*rel))
        bearing = np.arctan2(rel[1], rel[0])
        e = self._ar1(key, noise.correlation)
        sd = noise.depth_std[0] + noise.depth_std[1] * r
        sl = noise.lateral_std[0] + noise.lateral_std[1] * r
        sh = np.radians(noise.heading_std_deg)
        u = np.array([np.cos(bearing), np.sin(bearing)])
        n = np.array([-u[1], u[0]])
        xy = np.array([box.x, box.y]) + e[0] * sd * u + e[1] * sl * n
        psi = box.psi + e[2] * sh
        if self.rng.random() < noise.flip_prob:
            psi += np.pi
        dims = np.array([box.l, box.w, box.h]) * np.exp(
            self.rng.normal(0.0, noise.dims_std, 3)
        )
        score = float(np.clip(0.95 - 0.4 * r / noise.range_max - 0.3 * (1.0 - vis)
                              + self.rng.normal(0.0, 0.03), 0.05, 1.0))
        cov = None
        if self.config.report_covariance:
            J = np.column_stack([u * sd, n * sl])
            cov = np.zeros((3, 3))
            cov[:2, :2] = J @ J.T
            cov[2, 2] = sh * sh
        b2 = self.calib.box_to_image(box)
        return CameraMeasurement(
            x=float(xy[0]), y=float(xy[1]), psi=float(wrap_angle(psi)), cls=cls, score=score,
            dims=tuple(float(d) for d in dims), z=float(box.z), covariance=cov,
            box2d=None if b2 is None else tuple(float(v) for v in b2),
        )

    # -- public
    def detect_world(self, world: World) -> list[CameraMeasurement]:
        """Simulated detections of ``world`` (misses, ghosts and errors included)."""
        if not isinstance(world, World):
            raise ValueError(f"world must be a World, got {type(world).__name__}")
        cfg = self.config
        vis = self.visibility(world)
        self.last_visibility = vis
        out: list[CameraMeasurement] = []
        for obj in world.objects:
            if obj.is_road_user and obj.kind in cfg.classes:
                v = vis.get(obj.id, 0.0)
                noise = cfg.classes[obj.kind]
                r = float(np.hypot(obj.box.x - self.origin[0], obj.box.y - self.origin[1]))
                f_vis = np.clip((v - cfg.min_visible) / (cfg.full_visible - cfg.min_visible), 0, 1)
                f_rng = np.clip(
                    (noise.range_max - r) / (noise.range_max - noise.range_full), 0.0, 1.0
                )
                if self.rng.random() < noise.p_detect * f_vis * f_rng:
                    out.append(self._measure(obj.box, obj.kind, noise, obj.id, v))
            elif obj.kind in ("pole", "vegetation") and cfg.clutter_fp_prob > 0:
                centre = np.array([obj.box.x, obj.box.y, obj.box.z])
                if self._in_image(centre) and self.rng.random() < cfg.clutter_fp_prob:
                    cls = cfg.clutter_fp_class
                    noise = cfg.classes[cls]
                    box = Box3D(obj.box.x, obj.box.y, obj.box.z, 0.6, 0.6, 1.7,
                                float(self.rng.uniform(-np.pi, np.pi)))
                    out.append(self._measure(box, cls, noise, -obj.id, 0.5))
        for _ in range(self.rng.poisson(cfg.false_positive_rate)):
            ghost = self._ghost(world)
            if ghost is not None:
                out.append(ghost)
        return out

    def _ghost(self, world: World) -> CameraMeasurement | None:
        cfg = self.config
        lo, hi = cfg.false_positive_range
        cls = list(cfg.classes)[int(self.rng.integers(len(cfg.classes)))]
        half = np.arctan2(self.calib.width / 2.0, self.calib.K[0, 0])
        yaw = np.arctan2(self.calib.T_ego_cam[1, 2], self.calib.T_ego_cam[0, 2])
        for _ in range(10):
            r = self.rng.uniform(lo, hi)
            a = self.rng.uniform(-half, half) * 0.9
            x, y = self.origin[:2] + r * np.array([np.cos(a + yaw), np.sin(a + yaw)])
            z = float(world.ground.height(x, y))
            if self._in_image(np.array([x, y, z + 0.8])):
                l, w, h = DEFAULT_DIMS[cls]
                box = Box3D(float(x), float(y), z + h / 2, l, w, h,
                            float(self.rng.uniform(-np.pi, np.pi)))
                m = self._measure(box, cls, cfg.classes[cls], -10**9, 0.3)
                self._state.pop(-10**9, None)
                return dataclasses.replace(m, score=min(m.score, 0.5))
        return None

    def detect(self, image: object, calib: CameraCalib) -> list[CameraMeasurement]:
        """Not available: the noise model needs the :class:`World`, not an image.

        Use :meth:`detect_world`; the pipeline accepts its output directly.
        """
        raise ValueError(
            "CameraNoiseModel works on a World: call detect_world(world) and pass the result "
            "to Pipeline.step(camera=...)"
        )

