"""Simulated LiDAR: ray casting of a :class:`~fusionmot.sim.world.World` into a labelled scan.

A sensor is one or more *units* (heads), each with a mount pose in the ego frame and a grid
of beams (elevation rings x azimuth columns). For every beam the first hit against the
ground and the scene objects is found (:mod:`fusionmot.sim.raycast`); range noise, dropout
and an intensity model are applied; the points of all units are merged in the ego frame,
as the paper's two gPTP-synchronised Robosense M1 units are merged before processing.

Speed comes from culling: the beams of a unit form a regular grid, so for each object only
the rows and columns inside its angular extent (seen from the unit) are intersected. The
ground is intersected by every beam in closed form.

Presets (:func:`lidar_preset`)
------------------------------
``HDL-64E``
    KITTI's Velodyne: 64 rings from +2.0 to -24.33 deg (upper block 32 lasers at 1/3 deg,
    lower block 32 at 1/2 deg, as in the HDL-64E S2 manual), 360 deg at 0.18 deg
    (2000 columns, 128 000 beams, about KITTI's ~120k points per sweep), mounted 1.73 m
    above the ground, range 120 m, range noise 2 cm (datasheet accuracy < 2 cm).
``HDL-64E-fast``
    The same with 0.36 deg horizontal resolution (1000 columns): half the beams, for speed.
``RS-M1x2``
    The paper's two Robosense M1 units: 120 x 25 deg each at 0.2 deg (600 x 126 beams),
    yawed +-30 deg (60 deg overlap) for the paper's 180 deg total, whose stated figures do not
    add up (``docs/decisions.md#rs-m1-field-of-view``); ``RS-M1x2-210`` is the 30 deg overlap
    reading. Mounted on the roof front at x = 1.0 m, z = 1.5 m; range 150 m
    (datasheet 200 m at 90 % reflectivity, 150 m at 10 %); noise 3 cm (datasheet +-5 cm,
    1 sigma taken as 3 cm).
``RS-M1x2-fast``
    As ``RS-M1x2`` at 0.4 deg in both axes (a quarter of the beams).

Not modelled: motion distortion within a sweep (all beams fire at the frame time), beam
divergence / mixed pixels, multiple returns, rain.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from .._validate import finite_float, nonneg_float, positive_float, prob_float
from ..geometry import Box3D
from .raycast import DEFAULT_SHAPES, SHAPES, intersect_ground, intersect_shape, yaw_matrix
from .world import OBJECT_KINDS, World

__all__ = [
    "LidarUnit",
    "LidarSensorConfig",
    "LidarScan",
    "LidarSimulator",
    "lidar_preset",
    "LIDAR_PRESETS",
    "simulate_scan",
    "label_clusters",
]

#: Diffuse reflectivity in [0, 1] per surface, used for the intensity channel.
DEFAULT_REFLECTIVITY: dict[str, float] = {
    "ground": 0.15,
    "car": 0.6,
    "pedestrian": 0.35,
    "cyclist": 0.45,
    "wall": 0.3,
    "pole": 0.5,
    "vegetation": 0.25,
    "building": 0.3,
}

#: Factor on length and width of the surface the beams hit, per kind (see
#: :class:`LidarSensorConfig`).
DEFAULT_FOOTPRINT_SCALE: dict[str, float] = {"pedestrian": 0.6}


@dataclass(frozen=True)
class LidarUnit:
    """One LiDAR head.

    Attributes
    ----------
    name : str
        Label for logs.
    mount : tuple of float
        ``(x, y, z)`` of the optical centre in the ego frame [m] (ego origin on the ground).
    yaw_deg, pitch_deg : float
        Mount yaw (CCW about z) and pitch (positive nose down) [deg].
    azimuth_deg : tuple of float
        ``(min, max)`` beam azimuths in the unit frame [deg], CCW from its x axis.
        ``(-180, 180)`` is a spinning sensor.
    azimuth_res_deg : float
        Horizontal step [deg].
    elevations_deg : tuple of float
        Ring elevations [deg] (positive up), any order. Mutually exclusive with
        ``elevation_deg`` + ``elevation_res_deg``.
    elevation_deg : tuple of float
        ``(min, max)`` vertical field of view [deg], used when ``elevations_deg`` is empty.
    elevation_res_deg : float
        Vertical step [deg] for ``elevation_deg``.
    min_range, max_range : float
        Returns outside ``[min_range, max_range]`` are discarded [m].
    range_noise : float
        Standard deviation of the Gaussian range noise [m].
    dropout : float
        Probability that a return is lost regardless of range.
    dropout_far : float
        Extra loss probability reached at ``max_range``; it grows as ``(r / max_range)^2``
        (received power falls with range).
    """

    name: str = "lidar"
    mount: tuple[float, float, float] = (0.0, 0.0, 1.73)
    yaw_deg: float = 0.0
    pitch_deg: float = 0.0
    azimuth_deg: tuple[float, float] = (-180.0, 180.0)
    azimuth_res_deg: float = 0.18
    elevations_deg: tuple[float, ...] = ()
    elevation_deg: tuple[float, float] = (-24.33, 2.0)
    elevation_res_deg: float = 0.42
    min_range: float = 1.0
    max_range: float = 120.0
    range_noise: float = 0.02
    dropout: float = 0.01
    dropout_far: float = 0.2

    def __post_init__(self) -> None:
        if len(self.mount) != 3:
            raise ValueError(f"LidarUnit.mount must be (x, y, z), got {self.mount!r}")
        for i, m in enumerate(self.mount):
            finite_float(f"LidarUnit.mount[{i}]", m)
        finite_float("LidarUnit.yaw_deg", self.yaw_deg)
        finite_float("LidarUnit.pitch_deg", self.pitch_deg)
        lo, hi = (finite_float("LidarUnit.azimuth_deg", a) for a in self.azimuth_deg)
        if not -180.0 <= lo < hi <= 180.0:
            raise ValueError(
                "LidarUnit.azimuth_deg must satisfy -180 <= min < max <= 180, "
                f"got {self.azimuth_deg}"
            )
        positive_float("LidarUnit.azimuth_res_deg", self.azimuth_res_deg)
        for e in self.elevations_deg:
            if not -90.0 < finite_float("LidarUnit.elevations_deg", e) < 90.0:
                raise ValueError(f"LidarUnit.elevations_deg must be in (-90, 90), got {e!r}")
        if not self.elevations_deg:
            elo, ehi = (finite_float("LidarUnit.elevation_deg", e) for e in self.elevation_deg)
            if not -90.0 < elo < ehi < 90.0:
                raise ValueError(
                    f"LidarUnit.elevation_deg must satisfy -90 < min < max < 90, "
                    f"got {self.elevation_deg}"
                )
            positive_float("LidarUnit.elevation_res_deg", self.elevation_res_deg)
        nonneg_float("LidarUnit.min_range", self.min_range)
        if positive_float("LidarUnit.max_range", self.max_range) <= self.min_range:
            raise ValueError(
                f"LidarUnit.max_range must exceed min_range={self.min_range}, got {self.max_range}"
            )
        nonneg_float("LidarUnit.range_noise", self.range_noise)
        prob_float("LidarUnit.dropout", self.dropout)
        prob_float("LidarUnit.dropout_far", self.dropout_far)

    def elevations(self) -> np.ndarray:
        """Ring elevations [rad], sorted ascending."""
        if self.elevations_deg:
            return np.sort(np.radians(np.asarray(self.elevations_deg, dtype=float)))
        lo, hi = self.elevation_deg
        n = int(round((hi - lo) / self.elevation_res_deg)) + 1
        return np.radians(np.linspace(lo, hi, n))

    def azimuths(self) -> np.ndarray:
        """Column azimuths in the unit frame [rad], sorted ascending."""
        lo, hi = self.azimuth_deg
        if hi - lo >= 360.0 - 1e-9:
            n = int(round(360.0 / self.azimuth_res_deg))
            return np.radians(lo + self.azimuth_res_deg * np.arange(n))
        n = int(round((hi - lo) / self.azimuth_res_deg)) + 1
        return np.radians(np.linspace(lo, hi, n))

    @property
    def n_beams(self) -> int:
        """Beams per sweep."""
        return len(self.elevations()) * len(self.azimuths())

    def rotation(self) -> np.ndarray:
        """``R_ego_unit`` (3, 3): yaw about z, then pitch (nose down positive) about y."""
        cp, sp = np.cos(np.radians(self.pitch_deg)), np.sin(np.radians(self.pitch_deg))
        pitch = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
        return yaw_matrix(np.radians(self.yaw_deg)) @ pitch


@dataclass(frozen=True)
class LidarSensorConfig:
    """A LiDAR made of one or more units whose points are merged in the ego frame.

    Attributes
    ----------
    name : str
        Preset name or label.
    units : tuple of LidarUnit
        The heads.
    shapes : mapping of str to str
        Shape used to intersect each object kind (see :mod:`fusionmot.sim.raycast`);
        missing kinds use :data:`~fusionmot.sim.raycast.DEFAULT_SHAPES`.
    footprint_scale : mapping of str to float
        Factor on a kind's box length and width for the surface the beams hit (height
        unchanged). A pedestrian's annotation box (KITTI mean 0.84 x 0.66 m) encloses swinging
        arms and legs; the body the beams mostly hit is narrower, so pedestrians default to
        0.6 (a 0.5 x 0.4 m elliptic cylinder). Missing kinds use 1.
    reflectivity : mapping of str to float
        Diffuse reflectivity per kind and for ``"ground"``; missing keys use the defaults.
    intensity_noise : float
        Standard deviation of the additive intensity noise.
    """

    name: str = "custom"
    units: tuple[LidarUnit, ...] = (LidarUnit(),)
    shapes: dict[str, str] = field(default_factory=dict)
    footprint_scale: dict[str, float] = field(default_factory=dict)
    reflectivity: dict[str, float] = field(default_factory=dict)
    intensity_noise: float = 0.02

    def __post_init__(self) -> None:
        if not self.units:
            raise ValueError("LidarSensorConfig.units must hold at least one LidarUnit")
        for kind, shape in self.shapes.items():
            if kind not in OBJECT_KINDS:
                raise ValueError(
                    f"LidarSensorConfig.shapes: unknown kind {kind!r}; kinds are {OBJECT_KINDS}"
                )
            if shape not in SHAPES:
                raise ValueError(
                    f"LidarSensorConfig.shapes[{kind!r}] must be one of {SHAPES}, got {shape!r}"
                )
        for kind, value in self.footprint_scale.items():
            if kind not in OBJECT_KINDS:
                raise ValueError(f"LidarSensorConfig.footprint_scale: unknown kind {kind!r}")
            if not 0.0 < positive_float(f"LidarSensorConfig.footprint_scale[{kind!r}]", value) <= 1:
                raise ValueError(
                    f"LidarSensorConfig.footprint_scale[{kind!r}] must be in (0, 1], got {value}"
                )
        for kind, value in self.reflectivity.items():
            if kind not in (*OBJECT_KINDS, "ground"):
                raise ValueError(f"LidarSensorConfig.reflectivity: unknown kind {kind!r}")
            prob_float(f"LidarSensorConfig.reflectivity[{kind!r}]", value)
        nonneg_float("LidarSensorConfig.intensity_noise", self.intensity_noise)

    @property
    def n_beams(self) -> int:
        """Beams per sweep over all units."""
        return sum(u.n_beams for u in self.units)


def _hdl64e_elevations() -> tuple[float, ...]:
    upper = np.linspace(2.0, -8.33, 32)
    lower = np.linspace(-8.83, -24.33, 32)
    return tuple(float(e) for e in np.concatenate([upper, lower]))


def _m1_pair(total_deg: float, res: float) -> tuple[LidarUnit, ...]:
    # Each unit spans 120 deg; yaw +-(total/2 - 60) puts the outer edges at +-total/2.
    yaw = total_deg / 2.0 - 60.0
    common = dict(
        azimuth_deg=(-60.0, 60.0),
        azimuth_res_deg=res,
        elevation_deg=(-12.5, 12.5),
        elevation_res_deg=res,
        min_range=0.5,
        max_range=150.0,
        range_noise=0.03,
        dropout=0.01,
        dropout_far=0.2,
    )
    return (
        LidarUnit(name="m1_left", mount=(1.0, 0.3, 1.5), yaw_deg=yaw, **common),
        LidarUnit(name="m1_right", mount=(1.0, -0.3, 1.5), yaw_deg=-yaw, **common),
    )


def _presets() -> dict[str, LidarSensorConfig]:
    hdl = LidarUnit(
        name="hdl64e",
        mount=(0.0, 0.0, 1.73),
        azimuth_deg=(-180.0, 180.0),
        azimuth_res_deg=0.18,
        elevations_deg=_hdl64e_elevations(),
        min_range=2.0,
        max_range=120.0,
        range_noise=0.02,
        dropout=0.01,
        dropout_far=0.3,
    )
    return {
        "HDL-64E": LidarSensorConfig(name="HDL-64E", units=(hdl,)),
        "HDL-64E-fast": LidarSensorConfig(
            name="HDL-64E-fast", units=(dataclasses.replace(hdl, azimuth_res_deg=0.36),)
        ),
        "RS-M1x2": LidarSensorConfig(name="RS-M1x2", units=_m1_pair(180.0, 0.2)),
        "RS-M1x2-210": LidarSensorConfig(name="RS-M1x2-210", units=_m1_pair(210.0, 0.2)),
        "RS-M1x2-fast": LidarSensorConfig(name="RS-M1x2-fast", units=_m1_pair(180.0, 0.4)),
    }


LIDAR_PRESETS: tuple[str, ...] = tuple(_presets())


def lidar_preset(name: str) -> LidarSensorConfig:
    """Return the sensor config called ``name`` (one of :data:`LIDAR_PRESETS`)."""
    presets = _presets()
    if name not in presets:
        raise ValueError(f"unknown LiDAR preset {name!r}; presets are {sorted(presets)}")
    return presets[name]


@dataclass(frozen=True)
class LidarScan:
    """One merged sweep.

    Attributes
    ----------
    t : float
        Time [s].
    points : ndarray, shape (N, 4), float32
        ``(x, y, z, intensity)`` in the ego frame [m, m, m, 0..1].
    labels : ndarray, shape (N,), int32
        ``0`` ground, ``> 0`` the :class:`~fusionmot.sim.world.SceneObject` id.
    unit : ndarray, shape (N,), int16
        Index of the unit that produced each point.
    """

    t: float
    points: np.ndarray
    labels: np.ndarray
    unit: np.ndarray

    def object_points(self, object_id: int) -> np.ndarray:
        """The ``(M, 4)`` points labelled ``object_id``."""
        return self.points[self.labels == object_id]

    def counts(self) -> dict[int, int]:
        """Number of points per label (ground included as 0)."""
        ids, n = np.unique(self.labels, return_counts=True)
        return {int(i): int(c) for i, c in zip(ids, n, strict=True)}


class _UnitGrid:
    """Precomputed beam grid of one unit: directions in the ego frame, angles in its frame."""

    def __init__(self, unit: LidarUnit) -> None:
        self.unit = unit
        self.el = unit.elevations()  # ascending
        self.az = unit.azimuths()  # ascending
        self.full_turn = unit.azimuth_deg[1] - unit.azimuth_deg[0] >= 360.0 - 1e-9
        ce, se = np.cos(self.el)[:, None], np.sin(self.el)[:, None]
        ca, sa = np.cos(self.az)[None, :], np.sin(self.az)[None, :]
        d_unit = np.stack(
            [np.broadcast_to(ce * ca, (len(self.el), len(self.az))),
             np.broadcast_to(ce * sa, (len(self.el), len(self.az))),
             np.broadcast_to(se, (len(self.el), len(self.az)))],
            axis=-1,
        ).reshape(-1, 3)
        self.R = unit.rotation()
        self.origin = np.asarray(unit.mount, dtype=float)
        self.dirs = d_unit @ self.R.T  # ego frame, (n_el * n_az, 3)
        self.n_el, self.n_az = len(self.el), len(self.az)

    def _cols_for(self, az_lo: float, az_hi: float) -> np.ndarray:
        """Column indices with azimuth in ``[az_lo, az_hi]`` (may wrap through +-pi)."""
        if az_hi - az_lo >= 2 * np.pi:
            return np.arange(self.n_az)
        lo = (az_lo + np.pi) % (2 * np.pi) - np.pi
        hi = lo + (az_hi - az_lo)
        if hi <= np.pi:
            i0, i1 = np.searchsorted(self.az, [lo, hi])
            return np.arange(i0, i1)
        i0 = np.searchsorted(self.az, lo)
        i1 = np.searchsorted(self.az, hi - 2 * np.pi)
        return np.concatenate([np.arange(i0, self.n_az), np.arange(0, i1)])

    def beams_for(self, box: Box3D, margin: float) -> np.ndarray | None:
        """Flat beam indices whose direction may hit ``box``; ``None`` means "test all".

        Azimuth bounds come from the footprint corners (exact for a convex prism seen from
        outside). Elevation bounds use the nearest and farthest horizontal distance to the
        footprint, because the steepest ray to a box edge can hit the middle of an edge
        rather than a corner. A pitched unit is not culled.
        """
        if self.unit.pitch_deg != 0.0:
            return None
        fp = box.footprint() - self.origin[:2]
        fp = fp @ self.R[:2, :2]  # unit frame (yaw only)
        r_corner = np.hypot(fp[:, 0], fp[:, 1])
        r_min = _dist_to_polygon(fp)
        if r_min <= 0.3:
            return None  # sensor inside or touching the footprint
        r_max = r_corner.max()
        centre = fp.mean(axis=0)
        az_c = np.arctan2(centre[1], centre[0])
        d_az = np.angle(np.exp(1j * (np.arctan2(fp[:, 1], fp[:, 0]) - az_c)))
        cols = self._cols_for(az_c + d_az.min() - margin, az_c + d_az.max() + margin)
        z_lo = box.z - box.h / 2.0 - self.origin[2]
        z_hi = box.z + box.h / 2.0 - self.origin[2]
        el_lo = np.arctan2(z_lo, r_min if z_lo < 0 else r_max)
        el_hi = np.arctan2(z_hi, r_min if z_hi > 0 else r_max)
        e0, e1 = np.searchsorted(self.el, [el_lo - margin, el_hi + margin])
        rows = np.arange(e0, e1)
        if len(cols) == 0 or len(rows) == 0:
            return np.empty(0, dtype=np.int64)
        return (rows[:, None] * self.n_az + cols[None, :]).ravel()


def _dist_to_polygon(poly: np.ndarray) -> float:
    """Distance from the origin to a convex polygon (0 when inside), ``poly`` (K, 2)."""
    a = poly
    b = np.roll(poly, -1, axis=0)
    ab = b - a
    s = np.clip(np.sum(-a * ab, axis=1) / np.maximum(np.sum(ab * ab, axis=1), 1e-12), 0.0, 1.0)
    closest = a + s[:, None] * ab
    d = float(np.min(np.hypot(closest[:, 0], closest[:, 1])))
    cross = ab[:, 0] * (-a[:, 1]) - ab[:, 1] * (-a[:, 0])
    if np.all(cross >= 0) or np.all(cross <= 0):
        return 0.0
    return d


class LidarSimulator:
    """Turns :class:`World` snapshots into :class:`LidarScan` sweeps.

    Parameters
    ----------
    config : LidarSensorConfig or str
        The sensor, or a preset name (:data:`LIDAR_PRESETS`).

    Examples
    --------
    >>> sim = LidarSimulator("HDL-64E-fast")
    >>> scan = sim.scan(world, rng=0)  # doctest: +SKIP
    """

    def __init__(self, config: LidarSensorConfig | str = "HDL-64E") -> None:
        if isinstance(config, str):
            config = lidar_preset(config)
        if not isinstance(config, LidarSensorConfig):
            raise ValueError(f"config must be a LidarSensorConfig or preset name, got {config!r}")
        self.config = config
        self.shapes: dict[str, str] = {**DEFAULT_SHAPES, **config.shapes}
        self.reflectivity: dict[str, float] = {**DEFAULT_REFLECTIVITY, **config.reflectivity}
        self.footprint_scale: dict[str, float] = {
            **DEFAULT_FOOTPRINT_SCALE, **config.footprint_scale
        }
        self._grids = [_UnitGrid(u) for u in config.units]

    def ranges(
        self, world: World, unit_index: int = 0
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Noise-free first-hit range, label and normal for every beam of one unit.

        Returns
        -------
        t : ndarray, shape (n_rings * n_columns,)
            Range [m] (``inf``: no hit within ``max_range``); row-major, rings ascending.
        labels : ndarray of int64
            ``0`` ground, object id, ``-1`` no hit.
        normals : ndarray, shape (n, 3)
            Unit surface normals (ego frame).
        """
        g = self._grids[unit_index]
        unit = g.unit
        if float(world.ground.height(g.origin[0], g.origin[1])) >= g.origin[2]:
            raise ValueError(
                f"LiDAR unit {unit.name!r} at {unit.mount} is not above the ground"
            )
        t_best, normals = intersect_ground(world.ground, g.origin, g.dirs)
        labels = np.where(np.isfinite(t_best), 0, -1).astype(np.int64)
        margin = np.radians(max(unit.azimuth_res_deg, 0.05))
        for obj in world.objects:
            box = obj.box
            scale = self.footprint_scale.get(obj.kind, 1.0)
            if scale != 1.0:
                box = dataclasses.replace(box, l=box.l * scale, w=box.w * scale)
            idx = g.beams_for(box, margin)
            if idx is None:
                idx = np.arange(len(g.dirs))
            if len(idx) == 0:
                continue
            t, n = intersect_shape(self.shapes[obj.kind], box, g.origin, g.dirs[idx])
            closer = t < t_best[idx]
            sel = idx[closer]
            t_best[sel] = t[closer]
            labels[sel] = obj.id
            normals[sel] = n[closer]
        far = t_best > unit.max_range
        t_best[far] = np.inf
        labels[far] = -1
        return t_best, labels, normals

    def scan(self, world: World, rng: np.random.Generator | int | None = None) -> LidarScan:
        """Simulate one sweep of ``world`` with noise, dropout and intensity.

        Range noise is ``N(0, range_noise^2)`` along the beam; a return is kept with
        probability ``(1 - dropout) (1 - dropout_far (r / max_range)^2)``. Intensity is
        ``rho |cos(incidence)|`` (Lambertian, ``rho`` the kind's reflectivity) plus
        ``N(0, intensity_noise^2)``, clipped to [0, 1].
        """
        rng = np.random.default_rng(rng)
        ids = [obj.id for obj in world.objects]
        if len(set(ids)) != len(ids) or any(i <= 0 for i in ids):
            raise ValueError(f"World.objects must have unique ids >= 1, got {sorted(ids)}")
        lut_ids = np.array([0, *sorted(obj.id for obj in world.objects)], dtype=np.int64)
        kind_of = {obj.id: obj.kind for obj in world.objects}
        rho_lut = np.array(
            [self.reflectivity["ground"]]
            + [self.reflectivity[kind_of[int(i)]] for i in lut_ids[1:]]
        )
        pts, labs, units = [], [], []
        for ui, g in enumerate(self._grids):
            unit = g.unit
            t, labels, normals = self.ranges(world, ui)
            hit = np.isfinite(t)
            idx = np.flatnonzero(hit)
            r = t[idx] + rng.normal(0.0, unit.range_noise, len(idx)) if unit.range_noise else t[idx]
            keep_p = (1.0 - unit.dropout) * (1.0 - unit.dropout_far * (r / unit.max_range) ** 2)
            keep = (rng.random(len(idx)) < keep_p) & (r >= unit.min_range) & (r <= unit.max_range)
            idx, r = idx[keep], r[keep]
            d = g.dirs[idx]
            xyz = g.origin + r[:, None] * d
            lab = labels[idx]
            rho = rho_lut[np.searchsorted(lut_ids, lab)]
            cos_inc = np.abs(np.sum(normals[idx] * d, axis=1))
            inten = rho * cos_inc
            if self.config.intensity_noise:
                inten = inten + rng.normal(0.0, self.config.intensity_noise, len(idx))
            pts.append(np.column_stack([xyz, np.clip(inten, 0.0, 1.0)]))
            labs.append(lab)
            units.append(np.full(len(idx), ui, dtype=np.int16))
        points = np.concatenate(pts).astype(np.float32) if pts else np.empty((0, 4), np.float32)
        return LidarScan(
            t=float(world.t),
            points=points,
            labels=np.concatenate(labs).astype(np.int32),
            unit=np.concatenate(units),
        )


def simulate_scan(
    world: World,
    sensor: LidarSensorConfig | str | LidarSimulator = "HDL-64E",
    rng: np.random.Generator | int | None = None,
) -> LidarScan:
    """One-call convenience: ``LidarSimulator(sensor).scan(world, rng)``.

    Build a :class:`LidarSimulator` once and reuse it for sequences (the beam grid is
    precomputed there).
    """
    sim = sensor if isinstance(sensor, LidarSimulator) else LidarSimulator(sensor)
    return sim.scan(world, rng)


def reflectivity_table(overrides: Mapping[str, float] | None = None) -> dict[str, float]:
    """The reflectivity per kind used by default, with ``overrides`` applied."""
    return {**DEFAULT_REFLECTIVITY, **(overrides or {})}


def label_clusters(scan: LidarScan, min_points: int = 3) -> dict[int, np.ndarray]:
    """Perfect segmentation from the labels: object id -> its ``(M, 4)`` points.

    A reference for LiDAR processing (no ground-removal or clustering errors, but the same
    visible-surface bias of the centroid). Objects with fewer than ``min_points`` returns
    are dropped.
    """
    out: dict[int, np.ndarray] = {}
    obj = scan.labels > 0
    if not np.any(obj):
        return out
    labels = scan.labels[obj]
    pts = scan.points[obj]
    order = np.argsort(labels, kind="stable")
    labels, pts = labels[order], pts[order]
    ids, start, counts = np.unique(labels, return_index=True, return_counts=True)
    for i, s, n in zip(ids, start, counts, strict=True):
        if n >= min_points:
            out[int(i)] = pts[s : s + n]
    return out
