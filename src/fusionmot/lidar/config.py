"""Configuration of the LiDAR processing chain (section II-B of the paper).

One frozen dataclass, :class:`LidarConfig`, validated on construction and loaded from the
``lidar:`` section of a YAML file (``LidarConfig.from_yaml(path)`` or
``fusionmot.config.from_dict(LidarConfig, yaml["lidar"])``; unknown keys are an error).

The paper gives no parameter values for its ground removal or Euclidean clustering; the
defaults below were tuned on the KITTI HDL-64E scans in ``shared/data`` and on simulated
scenes, preferring over-clustering to under-clustering as the paper's association step
asks (one physical object split into two clusters is tolerated by association; two
objects merged into one is not).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .._validate import finite_float, nonneg_float, positive_float

__all__ = ["LidarConfig", "GROUND_METHODS", "CLUSTER_METHODS", "POSITION_METHODS"]

#: ``"grid"``: this package's concentric-zone local-plane method (default);
#: ``"patchworkpp"``: Patchwork++ (``pypatchworkpp``); ``"ransac"``: one global open3d plane.
GROUND_METHODS = ("grid", "patchworkpp", "ransac")
#: ``"euclidean"``: this package's exact grid-accelerated Euclidean clustering (default);
#: ``"dbscan"``: open3d ``cluster_dbscan`` (baseline).
CLUSTER_METHODS = ("euclidean", "dbscan")
#: How :attr:`Cluster.x`/``y`` (the measurement handed to the tracker) are computed:
#: ``"centroid"``: mean of the cluster's points (the paper); ``"voxel_centroid"``: mean of the
#: centroids of its occupied clustering-grid cells (edge ``cluster_tolerance / sqrt(3)``), less
#: biased toward densely sampled surfaces; ``"box"``: centre of the L-shape box fit.
POSITION_METHODS = ("centroid", "voxel_centroid", "box")


def _int(name: str, value: Any, minimum: int, maximum: int) -> int:
    """``value`` as a Python int in ``[minimum, maximum]`` (numpy integers accepted)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"LidarConfig.{name} must be an int, got {value!r}")
    if not minimum <= value <= maximum:
        raise ValueError(
            f"LidarConfig.{name} must be in [{minimum}, {maximum}], got {value!r}"
        )
    return int(value)


_MAX_COUNT = 10**8  # point counts: far above any scan (HDL-64E: ~1.2e5 points)
_MAX_ZONE_BINS = 10**6  # rings x sectors over all zones (default 1008)


def _choice(name: str, value: Any, choices: tuple[str, ...]) -> None:
    if value not in choices:
        raise ValueError(f"LidarConfig.{name} must be one of {choices}, got {value!r}")


@dataclass(frozen=True)
class LidarConfig:
    """Parameters of ground removal, clustering and cluster filtering.

    Distances in metres, angles in degrees (configuration only; radians inside).

    Attributes
    ----------
    ground_method : str
        One of :data:`GROUND_METHODS`.
    cluster_method : str
        One of :data:`CLUSTER_METHODS`.
    position : str
        One of :data:`POSITION_METHODS`.
    min_range, max_range : float
        Horizontal range ``sqrt(x^2 + y^2)`` of the points kept for clustering [m]; points
        closer than ``min_range`` (the ego vehicle itself) or beyond ``max_range`` are dropped.
    zone_radii : tuple of float
        Edges of the concentric zones of the polar ground grid [m], increasing; zone ``k``
        spans ``[zone_radii[k], zone_radii[k+1])``. Points outside are classified with the
        innermost / outermost ring.
    zone_rings, zone_sectors : tuple of int
        Number of rings and of azimuth sectors in each zone (``len(zone_radii) - 1`` each).
        Bins are about 2-5 m wide, so that a local plane is a good model of the road.
    lpr_points : int
        Number of lowest points averaged into the bin's "lowest point representative".
    seed_height : float
        Points less than this above the lowest point representative seed the plane fit [m].
    ground_threshold : float
        A point is ground when its signed distance above the local plane is below this [m]
        (points below the plane are ground too: multipath returns, kerb gutters).
    plane_iterations : int
        Refits of the local plane on its own inliers.
    min_bin_points : int
        Bins with fewer points inherit the plane of their inner neighbour.
    max_tilt_deg : float
        A local plane whose normal is tilted more than this from vertical is rejected
        (it lies on a wall or a vehicle side) and the inner neighbour's plane is used [deg].
    max_step : float
        Largest height jump [m] between a bin's plane and its inner neighbour's plane
        extrapolated to the bin centre, on top of ``max_grade_change * distance``; larger
        jumps mean the bin's lowest points lie on an object (a car roof, a hedge), so the
        bin inherits the neighbour's plane. This is what makes the method robust on slopes
        (the neighbour's slope is extrapolated) without being fooled by objects.
    max_grade_change : float
        Allowed change of road grade between neighbouring bins (rise over run).
    reference_radius : float
        The innermost ring is checked against the consensus plane of the upright local
        planes of the bins within this horizontal range [m] (robust to bins on objects;
        follows the grade under the vehicle).
    plane_ridge : float
        Ridge weight of the local plane fit [m^2]: the fit minimises
        ``sum (z - z_plane)^2 + plane_ridge * m * (a^2 + b^2)`` over slopes ``a, b``, so a bin
        spanned by a single scan line gets a nearly horizontal plane instead of a random tilt.
    min_plane_support : float
        A local plane must have at least this fraction of its bin's points within
        ``ground_threshold``; otherwise its seeds were stray returns below the road
        (multipath), which are excluded before a refit.
    max_height_above_ground : float
        Non-ground points higher than this above their local ground plane (tree canopies,
        bridges, sign gantries) are dropped before clustering [m].
    cluster_tolerance : float
        Euclidean clustering distance [m]: two points closer than this are in the same
        cluster (exactly, no approximation). 0.5 m links neighbouring scan lines of an
        HDL-64E (0.4 deg apart, 0.35 m at 50 m) and of a Robosense M1 (0.2 deg) on the same
        object out to ~70 m, while keeping pedestrians a body-width apart separate.
    min_cluster_points, max_cluster_points : int
        Clusters with fewer / more points are dropped (outliers / buildings).
    min_cluster_height : float
        Clusters whose vertical extent ``z_max - z_min`` is below this are dropped [m].
    max_cluster_height : float
        Clusters whose top is more than this above their local ground are dropped [m].
    max_cluster_extent : float
        Clusters whose footprint bounding-box diagonal exceeds this are dropped (walls,
        building fronts, long fences) [m].
    box_fit_step_deg : float
        Angular step of the L-shape (rectangle) fit search over ``[0, 90)`` degrees.
    dbscan_min_points : int
        ``min_points`` of open3d DBSCAN (``cluster_method="dbscan"``); ``eps`` is
        ``cluster_tolerance``.
    dbscan_voxel_size : float
        Voxel size of the downsampling before DBSCAN; 0 runs DBSCAN on every point [m].
    ransac_distance : float
        Inlier distance of open3d RANSAC ``segment_plane`` [m].
    ransac_iterations : int
        Iterations of open3d RANSAC.
    patchwork_sensor_height : float or None
        Height of the ego-frame origin above the ground, for Patchwork++, which assumes a
        flat ground at ``z = -1.723`` m near the origin; points are shifted accordingly [m].
        ``None`` estimates it per scan as minus the median of the lowest points at 3-15 m.
    seed : int
        Seed of the random choices of the baselines (open3d RANSAC).
    """

    ground_method: str = "grid"
    cluster_method: str = "euclidean"
    position: str = "centroid"
    min_range: float = 2.0
    max_range: float = 80.0
    zone_radii: tuple[float, ...] = (0.0, 8.0, 24.0, 48.0, 80.0)
    zone_rings: tuple[int, ...] = (4, 8, 8, 4)
    zone_sectors: tuple[int, ...] = (16, 36, 72, 72)
    lpr_points: int = 10
    seed_height: float = 0.25
    ground_threshold: float = 0.15
    plane_iterations: int = 3
    min_bin_points: int = 8
    max_tilt_deg: float = 20.0
    max_step: float = 0.3
    max_grade_change: float = 0.1
    reference_radius: float = 20.0
    plane_ridge: float = 0.05
    min_plane_support: float = 0.03
    max_height_above_ground: float = 3.0
    cluster_tolerance: float = 0.5
    min_cluster_points: int = 5
    max_cluster_points: int = 30000
    min_cluster_height: float = 0.2
    max_cluster_height: float = 4.0
    max_cluster_extent: float = 15.0
    box_fit_step_deg: float = 1.0
    dbscan_min_points: int = 3
    dbscan_voxel_size: float = 0.0
    ransac_distance: float = 0.2
    ransac_iterations: int = 200
    patchwork_sensor_height: float | None = None
    seed: int = 0

    def __post_init__(self) -> None:
        _choice("ground_method", self.ground_method, GROUND_METHODS)
        _choice("cluster_method", self.cluster_method, CLUSTER_METHODS)
        _choice("position", self.position, POSITION_METHODS)
        floats_pos = (
            "max_range",
            "seed_height",
            "ground_threshold",
            "max_height_above_ground",
            "reference_radius",
            "cluster_tolerance",
            "max_cluster_height",
            "max_cluster_extent",
            "box_fit_step_deg",
            "ransac_distance",
        )
        floats_nonneg = (
            "min_range",
            "max_step",
            "max_grade_change",
            "min_cluster_height",
            "dbscan_voxel_size",
            "plane_ridge",
        )
        for name in floats_pos:
            object.__setattr__(
                self, name, positive_float(f"LidarConfig.{name}", getattr(self, name))
            )
        for name in floats_nonneg:
            object.__setattr__(self, name, nonneg_float(f"LidarConfig.{name}", getattr(self, name)))
        support = finite_float("LidarConfig.min_plane_support", self.min_plane_support)
        if not 0.0 <= support < 1.0:
            raise ValueError(f"LidarConfig.min_plane_support must be in [0, 1), got {support!r}")
        object.__setattr__(self, "min_plane_support", support)
        tilt = finite_float("LidarConfig.max_tilt_deg", self.max_tilt_deg)
        if not 0.0 < tilt < 90.0:
            raise ValueError(f"LidarConfig.max_tilt_deg must be in (0, 90), got {tilt!r}")
        object.__setattr__(self, "max_tilt_deg", tilt)
        if self.min_range >= self.max_range:
            raise ValueError(
                f"LidarConfig.min_range ({self.min_range}) must be < max_range ({self.max_range})"
            )
        # upper bounds: a huge value used to hang (plane_iterations 1e9), run out of memory or
        # overflow inside numba instead of being refused here
        for name, minimum, maximum in (
            ("lpr_points", 1, _MAX_COUNT),
            ("plane_iterations", 1, 100),
            ("min_bin_points", 3, _MAX_COUNT),
            ("min_cluster_points", 1, _MAX_COUNT),
            ("max_cluster_points", 1, _MAX_COUNT),
            ("dbscan_min_points", 1, _MAX_COUNT),
            ("ransac_iterations", 1, 10**6),
            ("seed", 0, 2**31 - 1),
        ):
            object.__setattr__(self, name, _int(name, getattr(self, name), minimum, maximum))
        if self.max_cluster_points < self.min_cluster_points:
            raise ValueError(
                f"LidarConfig.max_cluster_points ({self.max_cluster_points}) must be >= "
                f"min_cluster_points ({self.min_cluster_points})"
            )
        if not 0.01 <= self.box_fit_step_deg <= 45.0:
            raise ValueError(
                f"LidarConfig.box_fit_step_deg must be in [0.01, 45], got {self.box_fit_step_deg!r}"
            )
        if self.patchwork_sensor_height is not None:
            object.__setattr__(
                self,
                "patchwork_sensor_height",
                finite_float("LidarConfig.patchwork_sensor_height", self.patchwork_sensor_height),
            )
        self._validate_zones()

    def _validate_zones(self) -> None:
        radii = tuple(float(finite_float("LidarConfig.zone_radii", r)) for r in self.zone_radii)
        if len(radii) < 2:
            raise ValueError(f"LidarConfig.zone_radii needs >= 2 edges, got {self.zone_radii!r}")
        if radii[0] < 0 or any(b <= a for a, b in zip(radii[:-1], radii[1:], strict=True)):
            raise ValueError(
                f"LidarConfig.zone_radii must be >= 0 and strictly increasing, got {radii!r}"
            )
        n_zones = len(radii) - 1
        for name in ("zone_rings", "zone_sectors"):
            values = tuple(getattr(self, name))
            if len(values) != n_zones:
                raise ValueError(
                    f"LidarConfig.{name} must have {n_zones} entries (one per zone of "
                    f"zone_radii), got {values!r}"
                )
            for v in values:
                if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer)) or v < 1:
                    raise ValueError(
                        f"LidarConfig.{name} entries must be ints >= 1, got {values!r}"
                    )
            object.__setattr__(self, name, tuple(int(v) for v in values))
        bins = sum(r * c for r, c in zip(self.zone_rings, self.zone_sectors, strict=True))
        if bins > _MAX_ZONE_BINS:
            raise ValueError(
                f"LidarConfig.zone_rings x zone_sectors give {bins} ground bins, more than "
                f"{_MAX_ZONE_BINS}: zone_rings {self.zone_rings!r}, zone_sectors "
                f"{self.zone_sectors!r}"
            )
        object.__setattr__(self, "zone_radii", radii)

    @property
    def max_tilt_rad(self) -> float:
        """``max_tilt_deg`` in radians."""
        return math.radians(self.max_tilt_deg)

    @classmethod
    def from_yaml(cls, path: str | Path) -> LidarConfig:
        """Load the ``lidar:`` section of a YAML file (strict: unknown keys are an error).

        Raises
        ------
        ValueError
            If the file is missing, not YAML, has no ``lidar:`` mapping or holds bad values.
        """
        from ..config import from_dict, load_yaml

        data = load_yaml(path)
        if not isinstance(data, dict) or "lidar" not in data:
            raise ValueError(f"config file {str(path)!r} has no top-level 'lidar:' section")
        return from_dict(cls, data["lidar"], "lidar")
