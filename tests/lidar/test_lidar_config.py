"""LidarConfig validation and YAML loading."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from fusionmot.config import from_dict, to_dict
from fusionmot.lidar import LidarConfig


def test_defaults_round_trip_through_dict() -> None:
    cfg = LidarConfig()
    assert from_dict(LidarConfig, to_dict(cfg)) == cfg


def test_repo_yaml_section_loads(repo_root: Path) -> None:
    """The shipped ``lidar:`` section of configs/default.yaml loads strictly and holds the
    documented defaults."""
    path = repo_root / "configs" / "default.yaml"
    cfg = LidarConfig.from_yaml(path)
    raw = yaml.safe_load(path.read_text())["lidar"]
    assert cfg == from_dict(LidarConfig, raw)
    assert cfg == LidarConfig()


def test_from_yaml_missing_section(tmp_path: Path) -> None:
    path = tmp_path / "x.yaml"
    path.write_text("tracker: {}\n")
    with pytest.raises(ValueError, match="no top-level 'lidar:'"):
        LidarConfig.from_yaml(path)


def test_unknown_key_is_an_error() -> None:
    with pytest.raises(ValueError, match="cluster_tol"):
        from_dict(LidarConfig, {"cluster_tol": 0.5})


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"ground_method": "plane"}, "ground_method"),
        ({"cluster_method": "kmeans"}, "cluster_method"),
        ({"position": "middle"}, "position"),
        ({"cluster_tolerance": 0.0}, "cluster_tolerance"),
        ({"cluster_tolerance": float("nan")}, "cluster_tolerance"),
        ({"min_range": 90.0}, "min_range"),
        ({"max_tilt_deg": 95.0}, "max_tilt_deg"),
        ({"min_cluster_points": 0}, "min_cluster_points"),
        ({"min_cluster_points": 2.5}, "min_cluster_points"),
        ({"max_cluster_points": 3, "min_cluster_points": 5}, "max_cluster_points"),
        ({"zone_rings": (1, 2)}, "zone_rings"),
        ({"zone_radii": (0.0, 10.0, 5.0, 40.0, 80.0)}, "zone_radii"),
        ({"zone_sectors": (16, 0, 8, 8)}, "zone_sectors"),
        ({"ground_threshold": -0.1}, "ground_threshold"),
        ({"box_fit_step_deg": 50.0}, "box_fit_step_deg"),
        # too large: these hung, ran out of memory or overflowed inside numba
        ({"box_fit_step_deg": 1e-9}, r"box_fit_step_deg must be in \[0.01, 45\]"),
        ({"plane_iterations": 10**9}, r"plane_iterations must be in \[1, 100\]"),
        ({"min_bin_points": 10**30}, r"min_bin_points must be in \[3, 100000000\]"),
        ({"zone_sectors": (16, 36, 72, 10**8)}, r"zone_rings x zone_sectors give 400000928"),
        ({"zone_sectors": (16, 36, 72, 2**63)}, r"ground bins, more than 1000000"),
        ({"seed": 2**40}, r"seed must be in \[0, 2147483647\]"),
    ],
)
def test_bad_values_name_the_field(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        LidarConfig(**kwargs)


def test_numpy_integers_are_accepted_and_stored_as_int() -> None:
    cfg = LidarConfig(seed=np.int64(3), zone_sectors=tuple(np.array([16, 36, 72, 72])))
    assert type(cfg.seed) is int and cfg.seed == 3
    assert all(type(v) is int for v in cfg.zone_sectors)
