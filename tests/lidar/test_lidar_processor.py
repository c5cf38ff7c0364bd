"""LidarProcessor end to end: known objects, slope, bad input, measurements, real scan."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest
from lidar_scenes import OBJECTS, scene

from fusionmot.lidar import Cluster, LidarConfig, LidarProcessor
from fusionmot.lidar.io import read_kitti_bin
from fusionmot.types import LidarMeasurement


def _match(clusters: list[Cluster], labels: np.ndarray) -> dict[int, list[Cluster]]:
    """Object id -> clusters whose points are all from that object (purity 1 required)."""
    out: dict[int, list[Cluster]] = {}
    for c in clusters:
        ids = np.unique(labels[c.indices])
        assert len(ids) == 1, f"impure cluster: objects {ids}"
        out.setdefault(int(ids[0]), []).append(c)
    return out


@pytest.mark.parametrize("height", [None, "slope"])
@pytest.mark.parametrize("z_offset", [-1.73, 0.0])
def test_known_objects_one_cluster_each(height: str | None, z_offset: float) -> None:
    fn = (lambda x, y: 0.1 * x + 0.03 * y) if height == "slope" else None
    points, labels = scene(OBJECTS, height=fn, z_offset=z_offset)
    clusters = LidarProcessor().process(points)
    assert len(clusters) == len(OBJECTS)
    matched = _match(clusters, labels)
    assert sorted(matched) == list(range(1, len(OBJECTS) + 1))
    for k, (cx, cy, *_rest) in enumerate(OBJECTS, start=1):
        (c,) = matched[k]
        # all faces sampled evenly: the centroid is near the box centre
        assert np.hypot(c.x - cx, c.y - cy) < 0.3
        assert c.n_points == len(c.points) == len(c.indices)
        assert c.z_min <= c.centroid[2] <= c.z_max
        np.testing.assert_allclose(points[c.indices, :3], c.points)


def test_clusters_sorted_by_range_and_measurement() -> None:
    points, _ = scene(OBJECTS)
    clusters = LidarProcessor().process(points)
    ranges = [np.hypot(c.x, c.y) for c in clusters]
    assert ranges == sorted(ranges)
    m = clusters[0].to_measurement()
    assert isinstance(m, LidarMeasurement)
    assert (m.x, m.y, m.n_points) == (clusters[0].x, clusters[0].y, clusters[0].n_points)
    np.testing.assert_array_equal(m.points_xy, clusters[0].points[:, :2])  # for face anchoring
    cov = np.diag([0.04, 0.09])
    np.testing.assert_array_equal(clusters[0].to_measurement(cov).covariance, cov)
    hull = clusters[0].footprint
    assert hull.ndim == 2 and hull.shape[1] == 2 and len(hull) >= 3


def test_box_position_beats_centroid_on_one_visible_l() -> None:
    """Only the two sensor-facing sides of a car are seen: the point centroid is pulled
    toward the sensor, the L-shape box centre is not."""
    car = (15.0, 4.0, 4.5, 1.8, 1.5, 0.2)
    pts, labels = scene([car])
    from lidar_scenes import box_points

    visible = box_points(car[0], car[1], 0.05, *car[2:5], psi=car[5], faces=("back", "right"))
    keep = labels == 0
    points = np.vstack([pts[keep], visible])
    err = {}
    for position in ("centroid", "voxel_centroid", "box"):
        (c,) = LidarProcessor(LidarConfig(position=position)).process(points)
        err[position] = np.hypot(c.x - car[0], c.y - car[1])
    assert err["box"] < 0.15
    assert err["box"] < err["centroid"]
    assert err["centroid"] > 0.5


def test_filters_drop_small_tall_and_huge_clusters() -> None:
    objects = [
        (8.0, 0.0, 0.3, 0.3, 0.1, 0.0),  # 10 cm high: below min_cluster_height
        (8.0, 8.0, 1.0, 1.0, 6.0, 0.0),  # 6 m tall but cut at 3 m above ground... kept
        (-10.0, 0.0, 20.0, 0.3, 2.0, 0.0),  # a 20 m wall: over max_cluster_extent
        (12.0, -6.0, 1.0, 1.0, 1.5, 0.0),  # a normal object
    ]
    points, labels = scene(objects)
    clusters = LidarProcessor(LidarConfig(max_cluster_height=2.5)).process(points)
    ids = sorted(_match(clusters, labels))
    assert ids == [4]
    clusters = LidarProcessor(LidarConfig()).process(points)
    assert sorted(_match(clusters, labels)) == [2, 4]


def test_range_of_interest() -> None:
    points, labels = scene(OBJECTS)
    clusters = LidarProcessor(LidarConfig(max_range=15.0)).process(points)
    near = [k for k, o in enumerate(OBJECTS, 1) if np.hypot(o[0], o[1]) < 14.0]
    assert sorted(_match(clusters, labels)) == near


@pytest.mark.parametrize("empty", [np.zeros((0, 3)), np.zeros((0, 4), np.float32), [], ()])
def test_empty_cloud_gives_no_clusters(empty: object) -> None:
    proc = LidarProcessor()
    assert proc.process(empty) == []
    assert proc.last_stats["n_input"] == 0
    assert proc.ground_mask(empty).shape == (0,)


@pytest.mark.parametrize("shape", [(10, 2), (10, 5), (10,), (2, 5, 3)])
def test_wrong_shape_names_the_shape(shape: tuple[int, ...]) -> None:
    with pytest.raises(ValueError, match=re_shape(shape)):
        LidarProcessor().process(np.zeros(shape))
    with pytest.raises(ValueError, match=re_shape(shape)):
        LidarProcessor().ground_mask(np.zeros(shape))


@pytest.mark.parametrize(("bad", "kind"), [(None, "NoneType"), ("abc", "str"), (3.0, "float")])
def test_not_an_array_names_the_type(bad: object, kind: str) -> None:
    with pytest.raises(ValueError, match=rf"points must have shape .*got \(\) from a {kind}"):
        LidarProcessor().process(bad)


def re_shape(shape: tuple[int, ...]) -> str:
    return "shape .*" + str(shape).replace("(", r"\(").replace(")", r"\)")


@pytest.mark.parametrize("bad", [np.array([["a", "b", "c"]]), np.ones((3, 3), dtype=bool)])
def test_non_numeric_is_a_value_error(bad: np.ndarray) -> None:
    with pytest.raises(ValueError, match="real numbers"):
        LidarProcessor().process(bad)


def test_bad_config_type() -> None:
    with pytest.raises(ValueError, match="LidarConfig"):
        LidarProcessor({"cluster_tolerance": 0.5})  # type: ignore[arg-type]


def test_nonfinite_points_dropped_counted_logged(caplog: pytest.LogCaptureFixture) -> None:
    points, labels = scene(OBJECTS)
    points4 = np.column_stack([points, np.ones(len(points))]).astype(np.float32)
    clean = LidarProcessor().process(points4)
    dirty = points4.copy()
    rng = np.random.default_rng(0)
    bad_rows = rng.choice(len(points), 40, replace=False)
    dirty[bad_rows[:20], 0] = np.nan
    dirty[bad_rows[20:40], 2] = np.inf
    bad_intensity = rng.choice(np.flatnonzero(labels > 0), 10, replace=False)
    dirty[bad_intensity, 3] = -np.inf  # intensity only: the point itself is good
    proc = LidarProcessor()
    with caplog.at_level(logging.WARNING, logger="fusionmot.lidar.processor"):
        out = proc.process(dirty)
    assert proc.last_stats["n_nonfinite"] == 40
    assert "dropped 40" in caplog.text
    assert len(out) == len(clean)
    kept = np.concatenate([c.indices for c in out])
    for c in out:  # indices refer to rows of the array given, never to a dropped row
        assert not np.isin(c.indices, bad_rows).any()
        np.testing.assert_allclose(dirty[c.indices, :3], c.points, rtol=1e-6)
    # the rows with a bad intensity only are clustered as in the clean cloud
    in_clean = np.concatenate([c.indices for c in clean])
    should = np.intersect1d(np.setdiff1d(bad_intensity, bad_rows), in_clean)
    assert should.size and np.isin(should, kept).all()
    # process keeps the ground mask of the rows it was given, as ground_mask computes it
    assert proc.last_ground_mask.shape == (len(dirty),)
    assert not proc.last_ground_mask[bad_rows].any()
    np.testing.assert_array_equal(proc.last_ground_mask, LidarProcessor().ground_mask(dirty))
    assert proc.last_ground_mask.sum() > len(dirty) // 2


def test_all_nonfinite() -> None:
    proc = LidarProcessor()
    assert proc.process(np.full((5, 3), np.nan)) == []
    assert proc.last_stats["n_nonfinite"] == 5


def test_integer_input_accepted() -> None:
    pts = np.array([[10, 0, 0], [10, 0, 1], [10, 0, 2]] * 5)
    assert isinstance(LidarProcessor().process(pts), list)


@pytest.mark.parametrize(
    ("ground", "cluster"),
    [("grid", "dbscan"), ("patchworkpp", "euclidean"), ("ransac", "euclidean")],
)
def test_backends_find_the_objects(ground: str, cluster: str) -> None:
    pytest.importorskip("open3d")
    if ground == "patchworkpp":
        pytest.importorskip("pypatchworkpp")
    points, labels = scene(OBJECTS, z_offset=-1.73)
    cfg = LidarConfig(ground_method=ground, cluster_method=cluster, dbscan_min_points=1)
    clusters = LidarProcessor(cfg).process(points)
    matched = _match(clusters, labels)
    assert sorted(matched) == list(range(1, len(OBJECTS) + 1))


def test_real_kitti_scan_sane(shared_data: Path) -> None:
    pts = read_kitti_bin(shared_data / "kitti/tracking/training/velodyne/0000/000000.bin")
    proc = LidarProcessor()
    clusters = proc.process(pts)
    stats = proc.last_stats
    # an urban KITTI scan: most points are road, tens to a few hundred object clusters
    assert 0.45 < stats["n_ground"] / stats["n_input"] < 0.8
    assert 30 <= len(clusters) <= 400
    assert all(c.n_points >= proc.config.min_cluster_points for c in clusters)
    # velodyne frame: the road is ~1.73 m below the sensor; the big clusters (cars, walls)
    # stand on it, their lowest ~0.2 m being taken as ground
    z_min = np.array([c.z_min for c in clusters if c.n_points >= 100])
    assert len(z_min) >= 10
    assert np.median(z_min) == pytest.approx(-1.5, abs=0.2)
