"""Pinhole rendering of a simulated :class:`~fusionmot.sim.world.World` (camera images).

The renderer is a small z-buffer rasteriser written with numpy and OpenCV:

1. **Rays.** For every pixel ``(u, v)`` the viewing ray in the ego frame is
   ``r(t) = C + t d`` with the camera centre ``C`` (from ``P`` and ``T_ego_cam``) and
   ``d = R_ego_cam K^-1 [u, v, 1]^T``. Because ``d`` is built from ``K^-1 [u, v, 1]``, its
   camera-frame z component is 1, so ``t`` *is* the camera depth of the hit point.
2. **Ground.** :class:`~fusionmot.sim.world.Ground` is piecewise linear,
   ``h(x, y) = a_i + g_i x + s y`` on segment ``i``. The ray meets segment ``i`` at
   ``t_i = (a_i + g_i C_x + s C_y - C_z) / (d_z - g_i d_x - s d_y)``; the ground depth is the
   smallest positive ``t_i`` whose hit lies inside its segment (exact, vectorised).
   The surface is shaded as a straight road along ego x (asphalt, edge lines, dashed centre
   line) between grass verges, with a texture fixed to the ground so that it moves with the
   world, and a contact shadow under every object.
3. **Objects.** Each object is drawn as a few boxes (its *parts*, e.g. car body, cabin,
   wheels, lights; pedestrian legs, shoes, torso, backpack, head, hair), defined per kind in
   :data:`PARTS` as fractions of the object's :class:`~fusionmot.geometry.Box3D`. Every
   camera-facing face is clipped against the near plane, filled with
   :func:`cv2.fillConvexPoly`, and z-tested per pixel against the exact depth of its plane,
   ``t = n.(p0 - C) / n.d``.
4. **Shading.** Lambertian faces under a sun plus ambient light, exponential distance fog,
   a vertical sky gradient, then seeded sensor effects (slight blur, Gaussian noise).

Only the sensor noise is random (``rng``); the scene's lighting is a
:class:`RenderConfig` field, so consecutive frames of one scenario do not flicker. The
camera detector's training generator (:mod:`fusionmot.sim.scenes`) samples random
:class:`Lighting` per frame.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

from .._validate import finite_float, nonneg_float, positive_float, prob_float
from ..geometry import Box3D, CameraCalib
from .camera import camera_centre
from .raycast import yaw_matrix
from .world import OBJECT_KINDS, World

__all__ = [
    "RENDER_VERSION",
    "Lighting",
    "RenderConfig",
    "Part",
    "PARTS",
    "Rendering",
    "render",
    "render_image",
]

RGB = tuple[float, float, float]

#: Bumped whenever the same scene renders differently (part lists, shading, noise), so that
#: caches of rendered training frames (:func:`fusionmot.sim.scenes.write_sim_dataset`, keyed
#: by it in :func:`fusionmot.sim.scenes.training_renders`) are not silently reused across
#: versions.
#: 2: lamps proud of the car body, pedestrian and cyclist front/back cues.
RENDER_VERSION = 2


def _check_rgb(name: str, value: RGB) -> None:
    if len(value) != 3:
        raise ValueError(f"{name} must be an (r, g, b) triple, got {value!r}")
    for c in value:
        prob_float(name, c)


@dataclass(frozen=True)
class Lighting:
    """Scene illumination.

    Attributes
    ----------
    sun_azimuth : float
        Direction the sunlight comes *from*, CCW from ego x [rad].
    sun_elevation : float
        Sun elevation above the horizon [rad], in (0, pi/2].
    ambient : float
        Ambient light fraction in [0, 1]; the sun contributes ``1 - ambient`` at normal incidence.
    brightness : float
        Global exposure multiplier (> 0).
    sky_top, sky_horizon : tuple of float
        Sky colours (RGB in [0, 1]) at the top of the image and at the horizon.
    fog_distance : float
        Distance [m] at which the fog blends 63 % of the way to ``sky_horizon``.
    """

    sun_azimuth: float = 2.3
    sun_elevation: float = 0.9
    ambient: float = 0.45
    brightness: float = 1.0
    sky_top: RGB = (0.42, 0.58, 0.85)
    sky_horizon: RGB = (0.78, 0.84, 0.90)
    fog_distance: float = 400.0

    def __post_init__(self) -> None:
        finite_float("Lighting.sun_azimuth", self.sun_azimuth)
        elev = finite_float("Lighting.sun_elevation", self.sun_elevation)
        if not 0.0 < elev <= np.pi / 2:
            raise ValueError(f"Lighting.sun_elevation must be in (0, pi/2], got {elev!r}")
        prob_float("Lighting.ambient", self.ambient)
        positive_float("Lighting.brightness", self.brightness)
        _check_rgb("Lighting.sky_top", self.sky_top)
        _check_rgb("Lighting.sky_horizon", self.sky_horizon)
        positive_float("Lighting.fog_distance", self.fog_distance)

    @property
    def sun_direction(self) -> np.ndarray:
        """Unit vector towards the sun in the ego frame, shape (3,)."""
        ce = np.cos(self.sun_elevation)
        return np.array(
            [
                ce * np.cos(self.sun_azimuth),
                ce * np.sin(self.sun_azimuth),
                np.sin(self.sun_elevation),
            ]
        )


@dataclass(frozen=True)
class RenderConfig:
    """How the world is drawn.

    Attributes
    ----------
    lighting : Lighting
        Sun, ambient, sky and fog.
    road_half_width : float
        Half width of the asphalt band centred on ego ``y = 0`` [m].
    road_color, grass_color, marking_color : tuple of float
        Surface colours (RGB in [0, 1]).
    lane_width : float
        Spacing of the dashed lane lines from the road centre [m]; 0 disables them.
    texture : float
        Amplitude of the ground texture in [0, 1].
    shadow : float
        Darkening of the contact shadow under objects in [0, 1] (0 = none).
    noise_sigma : float
        Standard deviation of the additive Gaussian sensor noise [grey levels of 255].
    blur_sigma : float
        Gaussian optical blur [px]; 0 disables it.
    """

    lighting: Lighting = field(default_factory=Lighting)
    road_half_width: float = 7.0
    road_color: RGB = (0.36, 0.36, 0.38)
    grass_color: RGB = (0.33, 0.45, 0.22)
    marking_color: RGB = (0.92, 0.92, 0.88)
    lane_width: float = 3.5
    texture: float = 0.08
    shadow: float = 0.55
    noise_sigma: float = 2.0
    blur_sigma: float = 0.6

    def __post_init__(self) -> None:
        positive_float("RenderConfig.road_half_width", self.road_half_width)
        for name in ("road_color", "grass_color", "marking_color"):
            _check_rgb(f"RenderConfig.{name}", getattr(self, name))
        nonneg_float("RenderConfig.lane_width", self.lane_width)
        prob_float("RenderConfig.texture", self.texture)
        prob_float("RenderConfig.shadow", self.shadow)
        nonneg_float("RenderConfig.noise_sigma", self.noise_sigma)
        nonneg_float("RenderConfig.blur_sigma", self.blur_sigma)


@dataclass(frozen=True)
class Part:
    """A box-shaped part of an object, as fractions of the object's box.

    Attributes
    ----------
    along : tuple of float
        ``(start, end)`` along the object's length, in [-0.5, 0.5] (front is +0.5); a part
        may stand slightly proud of the box (the car lamps reach +-0.51).
    across : tuple of float
        ``(start, end)`` across its width, in [-0.5, 0.5] (left is +0.5).
    up : tuple of float
        ``(start, end)`` of its height, in [0, 1] from the bottom.
    color : tuple of float, optional
        Fixed RGB colour of the part; ``None`` uses the object's colour times ``tint``.
    tint : float
        Multiplier on the object's colour when ``color`` is None.
    """

    along: tuple[float, float]
    across: tuple[float, float]
    up: tuple[float, float]
    color: RGB | None = None
    tint: float = 1.0

    def __post_init__(self) -> None:
        for name in ("along", "across", "up"):
            lo, hi = getattr(self, name)
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise ValueError(f"Part.{name} must be (start, end) with start < end, "
                                 f"got {getattr(self, name)}")  # fmt: skip


_GLASS = (0.12, 0.15, 0.20)
_TYRE = (0.06, 0.06, 0.06)
_HEAD = (0.95, 0.93, 0.80)
_TAIL = (0.80, 0.05, 0.05)
_SKIN = (0.80, 0.62, 0.50)
_TRUNK = (0.35, 0.25, 0.15)
_HAIR = (0.18, 0.12, 0.08)

#: Per-kind part lists. Road users carry front/back cues so that heading, not only its axis, is
#: observable in one image, as it is in a photograph: cars have the cabin set back, white head
#: lamps and red tail lamps; pedestrians have shoes pointing forward, a dark backpack and hair on
#: the back of the head (without them the body is front/back symmetric and a detector can only
#: guess: ``docs/camera.md#renderer-frontback-cues``); cyclists have the rider set back, a white
#: front lamp, a red rear reflector and hair on the back of the head. Clutter is drawn as plain
#: boxes (buildings with windows).
PARTS: Mapping[str, tuple[Part, ...]] = {
    "car": (
        Part((-0.5, 0.5), (-0.5, 0.5), (0.15, 0.52)),
        Part((-0.32, 0.18), (-0.44, 0.44), (0.52, 1.0), color=_GLASS),
        Part((-0.30, 0.16), (-0.46, 0.46), (0.92, 1.0)),  # roof
        # lamps stand 1 % of the length proud of the body: flush with it, they lost the depth
        # test to the body face and showed only as a one-pixel outline
        Part((0.47, 0.51), (0.28, 0.45), (0.36, 0.47), color=_HEAD),
        Part((0.47, 0.51), (-0.45, -0.28), (0.36, 0.47), color=_HEAD),
        Part((-0.51, -0.47), (0.28, 0.45), (0.36, 0.47), color=_TAIL),
        Part((-0.51, -0.47), (-0.45, -0.28), (0.36, 0.47), color=_TAIL),
        Part((0.22, 0.42), (0.38, 0.5), (0.0, 0.28), color=_TYRE),
        Part((0.22, 0.42), (-0.5, -0.38), (0.0, 0.28), color=_TYRE),
        Part((-0.42, -0.22), (0.38, 0.5), (0.0, 0.28), color=_TYRE),
        Part((-0.42, -0.22), (-0.5, -0.38), (0.0, 0.28), color=_TYRE),
    ),
    "pedestrian": (
        Part((-0.2, 0.2), (0.05, 0.4), (0.0, 0.47), tint=0.5),
        Part((-0.2, 0.2), (-0.4, -0.05), (0.0, 0.47), tint=0.5),
        Part((-0.05, 0.42), (0.07, 0.38), (0.0, 0.05), color=_TYRE),  # shoes point forward
        Part((-0.05, 0.42), (-0.38, -0.07), (0.0, 0.05), color=_TYRE),
        Part((-0.3, 0.3), (-0.5, 0.5), (0.47, 0.83)),
        Part((-0.5, -0.3), (-0.35, 0.35), (0.52, 0.8), tint=0.35),  # backpack
        Part((-0.22, 0.22), (-0.2, 0.2), (0.85, 1.0), color=_SKIN),
        Part((-0.23, 0.02), (-0.21, 0.21), (0.87, 1.0), color=_HAIR),  # back of the head
    ),
    "cyclist": (
        Part((0.22, 0.5), (-0.08, 0.08), (0.0, 0.40), color=_TYRE),
        Part((-0.5, -0.22), (-0.08, 0.08), (0.0, 0.40), color=_TYRE),
        Part((-0.25, 0.3), (-0.06, 0.06), (0.22, 0.42), tint=0.6),
        Part((-0.2, 0.08), (-0.45, 0.45), (0.45, 0.82)),
        Part((-0.15, 0.05), (-0.25, 0.25), (0.30, 0.50), tint=0.5),
        Part((-0.05, 0.15), (-0.18, 0.18), (0.85, 1.0), color=_SKIN),
        Part((-0.06, 0.05), (-0.19, 0.19), (0.87, 1.0), color=_HAIR),  # back of the head
        Part((0.44, 0.52), (-0.06, 0.06), (0.42, 0.5), color=_HEAD),  # front lamp
        Part((-0.52, -0.44), (-0.06, 0.06), (0.40, 0.46), color=_TAIL),  # rear reflector
    ),
    "wall": (Part((-0.5, 0.5), (-0.5, 0.5), (0.0, 1.0)),),
    "pole": (Part((-0.5, 0.5), (-0.5, 0.5), (0.0, 1.0)),),
    "vegetation": (
        Part((-0.12, 0.12), (-0.12, 0.12), (0.0, 0.4), color=_TRUNK),
        Part((-0.5, 0.5), (-0.5, 0.5), (0.3, 1.0)),
        Part((-0.35, 0.35), (-0.35, 0.35), (0.2, 0.3)),
    ),
    "building": (
        Part((-0.5, 0.5), (-0.5, 0.5), (0.0, 1.0)),
        Part((-0.505, 0.505), (-0.3, -0.1), (0.2, 0.9), color=_GLASS),
        Part((-0.505, 0.505), (0.1, 0.3), (0.2, 0.9), color=_GLASS),
        Part((-0.3, -0.1), (-0.505, 0.505), (0.2, 0.9), color=_GLASS),
        Part((0.1, 0.3), (-0.505, 0.505), (0.2, 0.9), color=_GLASS),
    ),
}
if set(PARTS) != set(OBJECT_KINDS):  # pragma: no cover - guards a config edit
    raise RuntimeError(f"PARTS must cover exactly {OBJECT_KINDS}")

# Unit cube faces: (corner indices CCW seen from outside, outward normal in box axes).
_FACES = (
    ((0, 1, 2, 3), (0.0, 0.0, -1.0)),
    ((4, 7, 6, 5), (0.0, 0.0, 1.0)),
    ((0, 3, 7, 4), (1.0, 0.0, 0.0)),
    ((1, 5, 6, 2), (-1.0, 0.0, 0.0)),
    ((0, 4, 5, 1), (0.0, 1.0, 0.0)),
    ((2, 6, 7, 3), (0.0, -1.0, 0.0)),
)


@dataclass(frozen=True)
class Rendering:
    """The outputs of :func:`render`.

    Attributes
    ----------
    image : ndarray, shape (H, W, 3), uint8
        RGB image.
    object_ids : ndarray, shape (H, W), int32
        Id of the :class:`~fusionmot.sim.world.SceneObject` seen at each pixel, 0 for the
        ground and -1 for the sky.
    depth : ndarray, shape (H, W), float32
        Camera depth (camera z) of the surface seen at each pixel [m]; ``inf`` for the sky.
    """

    image: np.ndarray
    object_ids: np.ndarray
    depth: np.ndarray

    def visible_pixels(self, object_id: int) -> int:
        """Number of pixels where the object with ``object_id`` is visible."""
        return int(np.count_nonzero(self.object_ids == object_id))


#: Per-pixel rays of the last few calibrations (a scene renders hundreds of frames through
#: one camera; building the rays of a 1242 x 375 image took a tenth of the frame's time).
_RAY_CACHE: dict[tuple[Any, ...], tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
_RAY_CACHE_SIZE = 4


def _camera_rays(calib: CameraCalib) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Camera centre (3,), per-pixel ray directions (H, W, 3) in the ego frame and their norms
    (H, W).

    ``d = R_ego_cam K^-1 [u, v, 1]``, so the ray parameter equals camera depth. The arrays are
    cached per calibration (its size, ``P`` and ``T_ego_cam``) and read-only.
    """
    key = (calib.width, calib.height, np.asarray(calib.P, dtype=float).tobytes(),
           np.asarray(calib.T_ego_cam, dtype=float).tobytes())  # fmt: skip
    hit = _RAY_CACHE.get(key)
    if hit is not None:
        return hit
    centre = camera_centre(calib)
    u = np.arange(calib.width, dtype=float) + 0.5
    v = np.arange(calib.height, dtype=float) + 0.5
    uu, vv = np.meshgrid(u, v)
    pix = np.stack([uu, vv, np.ones_like(uu)], axis=-1)
    M = calib.T_ego_cam[:3, :3] @ np.linalg.inv(calib.K)
    rays = (pix @ M.T).astype(np.float32)
    norm = np.sqrt(np.einsum("hwc,hwc->hw", rays, rays))
    for a in (centre, rays, norm):
        a.flags.writeable = False
    if len(_RAY_CACHE) >= _RAY_CACHE_SIZE:
        _RAY_CACHE.pop(next(iter(_RAY_CACHE)))
    _RAY_CACHE[key] = (centre, rays, norm)
    return centre, rays, norm


def _envelope(parts: tuple[Part, ...]) -> Part:
    """One part that holds all ``parts`` (an object's extent, lamps included)."""
    return Part(
        (min(p.along[0] for p in parts), max(p.along[1] for p in parts)),
        (min(p.across[0] for p in parts), max(p.across[1] for p in parts)),
        (min(p.up[0] for p in parts), max(p.up[1] for p in parts)),
    )


_ENVELOPES: Mapping[str, Part] = {kind: _envelope(parts) for kind, parts in PARTS.items()}

#: Near clipping plane of the rasteriser [m of camera depth].
_NEAR = 0.1


def _outside_view(calib: CameraCalib, corners: np.ndarray, near: float, margin: float = 2.0
                  ) -> bool:
    """Whether the convex hull of ego-frame ``corners`` (N, 3) draws no pixel.

    True when all corners lie behind the near plane, or all beyond one side of the image
    grown by ``margin`` px. Each test is a half-space of camera coordinates, so the hull
    (and every face of the object in it, clipped at ``near``) is outside too, and the
    rasteriser would have drawn nothing: culling changes no pixel. Like
    :func:`_clipped_pixels`, this takes the projective depth ``w = (P X)_3`` to be positive
    wherever the camera depth is at least ``near`` (``P``'s third row ``(0, 0, 1, t)`` with
    ``t > -near``; KITTI's ``t`` is 0.003 m).
    """
    cam = calib.ego_to_cam(corners)
    if np.all(cam[:, 2] < near):
        return True
    uvw = cam @ calib.K.T + calib.P[:, 3]
    u, v, w = uvw[:, 0], uvw[:, 1], uvw[:, 2]
    return bool(
        np.all(u < -margin * w) or np.all(u > (calib.width + margin) * w)
        or np.all(v < -margin * w) or np.all(v > (calib.height + margin) * w)
    )  # fmt: skip


def _ground_depth(world: World, centre: np.ndarray, rays: np.ndarray) -> np.ndarray:
    """Depth of the first ground hit per pixel (inf where the ray misses), shape (H, W)."""
    g = world.ground
    edges = [-np.inf, *g.breaks, np.inf]
    best = np.full(rays.shape[:2], np.inf)
    dx, dy, dz = rays[..., 0], rays[..., 1], rays[..., 2]
    for i, grade in enumerate(g.grades):
        lo, hi = edges[i], edges[i + 1]
        # intercept of segment i: h = a + grade * x + s * y
        x_ref = float(np.clip(0.0, lo, hi))
        a = float(g.height(x_ref, 0.0)) - grade * x_ref
        denom = dz - grade * dx - g.cross_slope * dy
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (a + grade * centre[0] + g.cross_slope * centre[1] - centre[2]) / denom
        x_hit = centre[0] + t * dx
        ok = (t > 1e-3) & (x_hit >= lo) & (x_hit < hi) & np.isfinite(t)
        best = np.where(ok & (t < best), t, best)
    return best


def _value_noise(x: np.ndarray, y: np.ndarray, scale: float) -> np.ndarray:
    """Deterministic hash noise in [-1, 1] attached to ground coordinates (cells of ``scale`` m)."""
    ix = np.floor(x / scale)
    iy = np.floor(y / scale)
    h = np.sin(ix * 12.9898 + iy * 78.233) * 43758.5453
    return 2.0 * (h - np.floor(h)) - 1.0


def _shade_ground(
    world: World, cfg: RenderConfig, centre: np.ndarray, rays: np.ndarray, depth: np.ndarray
) -> np.ndarray:
    """RGB in [0, 1] of the ground at every pixel where ``depth`` is finite, shape (H, W, 3).

    Pixels where the ground is not hit are 0: they end up sky or under an object, so their
    ground colour would never be seen (and is not computed).
    """
    hit = np.isfinite(depth)
    t = depth[hit]
    x = centre[0] + t * rays[..., 0][hit]
    y = centre[1] + t * rays[..., 1][hit]
    ay = np.abs(y)
    road = ay < cfg.road_half_width
    color = np.where(
        road[..., None],
        np.asarray(cfg.road_color, dtype=np.float32),
        np.asarray(cfg.grass_color, dtype=np.float32),
    )
    marking = road & (ay > cfg.road_half_width - 0.45) & (ay < cfg.road_half_width - 0.3)
    if cfg.lane_width > 0:
        k = np.round(y / cfg.lane_width)
        lane_line = (np.abs(y - k * cfg.lane_width) < 0.08) & (
            np.abs(k * cfg.lane_width) < cfg.road_half_width - 0.5
        )
        dashes = np.mod(x, 12.0) < 4.0
        marking |= road & lane_line & dashes
    color[marking] = np.asarray(cfg.marking_color, dtype=np.float32)
    tex = 0.6 * _value_noise(x, y, 0.25) + 0.4 * _value_noise(x, y, 1.7)
    amb = cfg.lighting.ambient
    sun = cfg.lighting.sun_direction
    g = world.ground
    if not g.breaks and g.cross_slope == 0.0 and g.grades[0] == 0.0:
        lam = np.float32(max(float(sun[2]), 0.0))  # flat ground: one normal
    else:
        lam = np.clip(g.normal(x, y) @ sun, 0.0, 1.0).astype(np.float32)
    gain = (1.0 + cfg.texture * tex) * (amb + (1.0 - amb) * lam)
    out = np.zeros((*depth.shape, 3), dtype=np.float32)
    out[hit] = color * gain[..., None].astype(np.float32)
    return out


def _clip_near(poly: np.ndarray, near: float) -> np.ndarray:
    """Clip a convex polygon (N, 3) in camera coordinates against the plane ``z = near``."""
    out = []
    n = len(poly)
    for i in range(n):
        a, b = poly[i], poly[(i + 1) % n]
        a_in, b_in = a[2] >= near, b[2] >= near
        if a_in:
            out.append(a)
        if a_in != b_in:
            s = (near - a[2]) / (b[2] - a[2])
            out.append(a + s * (b - a))
    return np.array(out).reshape(-1, 3)


def _clipped_pixels(calib: CameraCalib, poly: np.ndarray, near: float) -> np.ndarray | None:
    """Pixels (K, 2) of a convex camera-frame polygon (N, 3) clipped at ``z = near``.

    ``None`` when fewer than 3 vertices are left in front of the plane.
    """
    poly = _clip_near(poly, near)
    if len(poly) < 3:
        return None
    uvw = poly @ calib.K.T + calib.P[:, 3]
    return uvw[:, :2] / uvw[:, 2:3]


def _part_box(box: Box3D, part: Part) -> tuple[np.ndarray, np.ndarray]:
    """Corners (8, 3) of a part in the ego frame and its (3, 3) axes (columns: fwd, left, up)."""
    axes = yaw_matrix(box.psi)
    lo = np.array([part.along[0] * box.l, part.across[0] * box.w, part.up[0] * box.h])
    hi = np.array([part.along[1] * box.l, part.across[1] * box.w, part.up[1] * box.h])
    # same corner order as Box3D.corners(): bottom (+,+), (-,+), (-,-), (+,-), then top
    sel = np.array([[1, 1, 0], [0, 1, 0], [0, 0, 0], [1, 0, 0]])
    local = np.vstack([np.where(sel, hi, lo), np.where(sel, hi, lo)])
    local[4:, 2] = hi[2]
    local[:4, 2] = lo[2]
    base = np.array([box.x, box.y, box.z - box.h / 2.0])
    return local @ axes.T + base, axes


def _raster_object(
    corners: np.ndarray,
    axes: np.ndarray,
    rgb: np.ndarray,
    obj_id: int,
    calib: CameraCalib,
    centre: np.ndarray,
    rays: np.ndarray,
    cfg: RenderConfig,
    zbuf: np.ndarray,
    ids: np.ndarray,
    colour: np.ndarray,
    near: float = _NEAR,
) -> None:
    """Z-buffer the camera-facing faces of one part box into ``zbuf``/``ids``/``colour``."""
    H, W = zbuf.shape
    cam = calib.ego_to_cam(corners)
    sun = cfg.lighting.sun_direction
    amb = cfg.lighting.ambient
    for idx, n_local in _FACES:
        normal = axes @ np.array(n_local)
        p0 = corners[idx[0]]
        if float(normal @ (p0 - centre)) >= 0.0:  # back face
            continue
        uv = _clipped_pixels(calib, cam[list(idx)], near)
        if uv is None:
            continue
        lo = np.floor(uv.min(axis=0)).astype(int)
        hi = np.ceil(uv.max(axis=0)).astype(int) + 1
        x0, y0 = max(lo[0], 0), max(lo[1], 0)
        x1, y1 = min(hi[0], W), min(hi[1], H)
        if x1 <= x0 or y1 <= y0:
            continue
        mask = np.zeros((y1 - y0, x1 - x0), dtype=np.uint8)
        pts = np.round((uv - [x0 - 0.5, y0 - 0.5]) * 16.0).astype(np.int32)
        cv2.fillConvexPoly(mask, pts, 1, lineType=cv2.LINE_8, shift=4)
        sel = mask.astype(bool)
        if not sel.any():
            continue
        d = rays[y0:y1, x0:x1][sel]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = float(normal @ (p0 - centre)) / (d @ normal)
        t = np.where(np.isfinite(t) & (t > 0), t, np.inf)
        zb = zbuf[y0:y1, x0:x1]
        win = t < zb[sel]
        if not win.any():
            continue
        rows, cols = np.nonzero(sel)
        rows, cols = rows[win] + y0, cols[win] + x0
        zbuf[rows, cols] = t[win]
        ids[rows, cols] = obj_id
        lam = max(float(normal @ sun), 0.0)
        colour[rows, cols] = rgb * (amb + (1.0 - amb) * lam)


def render(
    world: World,
    calib: CameraCalib,
    rng: np.random.Generator | int | None = None,
    config: RenderConfig | None = None,
) -> Rendering:
    """Render ``world`` through ``calib`` and return the image with id and depth buffers.

    Parameters
    ----------
    world : World
        Objects and ground in the ego frame.
    calib : CameraCalib
        Intrinsics ``P`` (any 3x4 with zero-skew ``K``), extrinsics and image size.
    rng : numpy Generator, int or None
        Seeds the sensor noise (the only random part).
    config : RenderConfig, optional
        Lighting, surfaces and sensor effects; defaults to :class:`RenderConfig()`.

    Returns
    -------
    Rendering
        ``image`` (H, W, 3) uint8 RGB, ``object_ids`` (H, W) int32, ``depth`` (H, W) float32.
    """
    if not isinstance(world, World):
        raise ValueError(f"world must be a fusionmot.sim.world.World, got {type(world).__name__}")
    if not isinstance(calib, CameraCalib):
        raise ValueError(f"calib must be a CameraCalib, got {type(calib).__name__}")
    cfg = RenderConfig() if config is None else config
    rng = np.random.default_rng(rng)
    light = cfg.lighting
    centre, rays, ray_norm = _camera_rays(calib)
    H, W = calib.height, calib.width

    zbuf = _ground_depth(world, centre, rays)
    ids = np.where(np.isfinite(zbuf), 0, -1).astype(np.int32)
    colour = _shade_ground(world, cfg, centre, rays, zbuf)

    # contact shadows: darken the ground inside each road user's (slightly grown) footprint
    if cfg.shadow > 0 and world.objects:
        shadow = np.zeros((H, W), dtype=np.uint8)
        for obj in world.objects:
            fp = obj.box.footprint()
            grown = (fp - [obj.box.x, obj.box.y]) * 1.12 + [obj.box.x, obj.box.y]
            zg = world.ground.height(grown[:, 0], grown[:, 1])
            cam = calib.ego_to_cam(np.column_stack([grown, zg]))
            uv = _clipped_pixels(calib, cam, 0.1)
            if uv is None:
                continue
            uv = np.clip(uv, -1e5, 1e5)
            cv2.fillConvexPoly(shadow, np.round(uv * 16).astype(np.int32), 1, shift=4)
        colour[shadow.astype(bool)] *= 1.0 - cfg.shadow

    # objects: far to near is not needed with a z-buffer, but keeps early rejection effective
    order = sorted(
        world.objects, key=lambda o: -float(np.hypot(o.box.x - centre[0], o.box.y - centre[1]))
    )
    for obj in order:
        corners, _ = _part_box(obj.box, _ENVELOPES[obj.kind])
        if _outside_view(calib, corners, _NEAR):
            continue
        base = np.asarray(obj.color, dtype=float).reshape(3)
        for part in PARTS[obj.kind]:
            rgb = np.asarray(part.color, dtype=float) if part.color else base * part.tint
            corners, axes = _part_box(obj.box, part)
            _raster_object(corners, axes, rgb, obj.id, calib, centre, rays, cfg, zbuf, ids, colour)

    # sky gradient where nothing was hit, fog elsewhere
    sky = ids == -1
    horizon = np.asarray(light.sky_horizon, dtype=np.float32)
    dist = np.where(sky, 0.0, zbuf * ray_norm).astype(np.float32)
    fog = (1.0 - np.exp(-dist / np.float32(light.fog_distance)))[..., None]
    colour = colour.astype(np.float32)
    colour += (horizon - colour) * fog
    if sky.any():
        elev = np.clip(rays[..., 2][sky] / ray_norm[sky], 0.0, 1.0)
        s = np.sqrt(np.clip(elev / 0.5, 0.0, 1.0))[:, None]
        colour[sky] = (1 - s) * horizon + s * np.asarray(light.sky_top, dtype=np.float32)

    img = colour * np.float32(255.0 * light.brightness)
    if cfg.blur_sigma > 0:
        img = cv2.GaussianBlur(img, (0, 0), cfg.blur_sigma)
    if cfg.noise_sigma > 0:
        img = img + rng.normal(0.0, cfg.noise_sigma, img.shape).astype(np.float32)
    image = np.clip(img + 0.5, 0, 255).astype(np.uint8)
    depth = np.where(sky, np.inf, zbuf).astype(np.float32)
    return Rendering(image=image, object_ids=ids, depth=depth)


def render_image(
    world: World,
    calib: CameraCalib,
    rng: np.random.Generator | int | None = None,
    config: RenderConfig | None = None,
) -> np.ndarray:
    """Render ``world`` as seen by ``calib``: an (H, W, 3) uint8 RGB image.

    See :func:`render` (which also returns the object-id and depth buffers) for the method.
    """
    return render(world, calib, rng=rng, config=config).image
