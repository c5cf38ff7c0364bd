"""LidarProcessor on the real KITTI scans gives the same ground and clusters as pinned values.

The pinned values (``kitti_lidar_reference.json`` next to this file) were computed with the
code of main at commit d2ab29e, before the numba kernels were rewritten for speed (issue 24):
per scan and ``position`` option, the ground mask (count and a SHA-256 of the packed mask), the
partition into clusters (SHA-256 of every cluster's sorted row indices, in the returned order),
every cluster's point count and ``(x, y)`` for the default config, and sums of ``(x, y)`` for the
other position options. Speed work must not change any of them.

The clustering is also checked against an independent reference on one real scan (scipy's
``cKDTree.query_pairs`` + ``connected_components`` on the same candidate points).

Regenerate (only when a change of results is intended, and say so in the commit)::

    FUSIONMOT_SHARED_DATA=/path/to/shared/data .venv/bin/python \\
        tests/lidar/test_lidar_kitti_regression.py --write
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import numpy as np
import pytest

REFERENCE = Path(__file__).with_name("kitti_lidar_reference.json")
POSITIONS = ("centroid", "voxel_centroid", "box")
#: Positions are sums of the same float64 values; only the summation order may change.
POSITION_ATOL = 1e-9  # [m]


def kitti_scans(data: Path) -> list[Path]:
    """The seven real HDL-64E scans of the benchmark, as paths under ``data``."""
    paths = sorted((data / "lidar" / "kitti_odometry_00").glob("*.bin"))
    paths.append(data / "kitti" / "tracking" / "training" / "velodyne" / "0000" / "000000.bin")
    return paths


def scan_key(path: Path) -> str:
    return "/".join(path.parts[-3:])


def _sha(*arrays: np.ndarray) -> str:
    h = hashlib.sha256()
    for a in arrays:
        h.update(np.int64(a.size).tobytes())
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()[:24]


def summarise(processor: object, points: np.ndarray) -> dict:
    """What the pinned values hold for one scan (see the module docstring)."""
    clusters = processor.process(points)  # type: ignore[attr-defined]
    stats = processor.last_stats  # type: ignore[attr-defined]
    mask = np.asarray(processor.last_ground_mask, dtype=bool)  # type: ignore[attr-defined]
    xy = np.array([[c.x, c.y] for c in clusters], dtype=np.float64).reshape(-1, 2)
    return {
        "n_input": int(stats["n_input"]),
        "n_ground": int(mask.sum()),
        "ground_sha": _sha(np.packbits(mask)),
        "n_candidates": int(stats["n_candidates"]),
        "n_raw_clusters": int(stats["n_raw_clusters"]),
        "n_clusters": len(clusters),
        "partition_sha": _sha(*[np.sort(np.asarray(c.indices, np.int64)) for c in clusters]),
        "n_points": [int(c.n_points) for c in clusters],
        "xy": xy.round(6).tolist(),
        "xy_sums": [float(xy[:, 0].sum()), float(xy[:, 1].sum()), float((xy**2).sum())],
    }


def compute_reference(data: Path) -> dict:
    from fusionmot.lidar import LidarConfig, LidarProcessor
    from fusionmot.lidar.io import read_kitti_bin

    out: dict[str, dict] = {}
    for position in POSITIONS:
        proc = LidarProcessor(LidarConfig(position=position))
        for path in kitti_scans(data):
            s = summarise(proc, read_kitti_bin(path))
            if position != "centroid":  # keep the file small: sums only
                del s["n_points"], s["xy"]
            out[f"{position}:{scan_key(path)}"] = s
    return out


@pytest.fixture(scope="module")
def reference() -> dict:
    return json.loads(REFERENCE.read_text())


@pytest.fixture(scope="module")
def scans(shared_data: Path) -> dict[str, np.ndarray]:
    from fusionmot.lidar.io import read_kitti_bin

    paths = kitti_scans(shared_data)
    missing = [str(p) for p in paths if not p.is_file()]
    if missing:
        pytest.skip(f"KITTI scans missing under {shared_data}: {missing}")
    return {scan_key(p): read_kitti_bin(p) for p in paths}


@pytest.mark.shared_data
@pytest.mark.parametrize("position", POSITIONS)
def test_same_ground_and_clusters_as_pinned(
    position: str, scans: dict[str, np.ndarray], reference: dict
) -> None:
    from fusionmot.lidar import LidarConfig, LidarProcessor

    proc = LidarProcessor(LidarConfig(position=position))
    for key, points in scans.items():
        want = reference[f"{position}:{key}"]
        got = summarise(proc, points)
        for field in (
            "n_input",
            "n_ground",
            "ground_sha",
            "n_candidates",
            "n_raw_clusters",
            "n_clusters",
        ):
            assert got[field] == want[field], f"{key} ({position}): {field}"
        if position == "centroid":
            assert got["n_points"] == want["n_points"], key
            np.testing.assert_allclose(got["xy"], want["xy"], rtol=0, atol=1e-6, err_msg=key)
        np.testing.assert_allclose(
            got["xy_sums"], want["xy_sums"], rtol=1e-12, atol=POSITION_ATOL, err_msg=key
        )
        assert got["partition_sha"] == want["partition_sha"], f"{key} ({position}): clusters"


@pytest.mark.shared_data
@pytest.mark.slow
def test_real_scan_clusters_match_scipy(scans: dict[str, np.ndarray]) -> None:
    """The exact Euclidean partition of a real scan's candidate points, against scipy."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    from fusionmot.lidar import LidarProcessor
    from fusionmot.lidar.cluster import euclidean_clusters

    points = scans["velodyne/0000/000000.bin"]
    proc = LidarProcessor()
    cfg = proc.config
    clusters = proc.process(points)
    xyz = points[:, :3].astype(np.float64)
    r2 = xyz[:, 0] ** 2 + xyz[:, 1] ** 2
    height = proc.ground(points).height
    cand = np.flatnonzero(
        ~proc.last_ground_mask
        & (height < cfg.max_height_above_ground)
        & (r2 >= cfg.min_range**2)
        & (r2 <= cfg.max_range**2)
    )
    assert cand.size == proc.last_stats["n_candidates"]
    sub = xyz[cand]
    pairs = cKDTree(sub).query_pairs(cfg.cluster_tolerance, output_type="ndarray")
    n = len(sub)
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    k_ref, ref = connected_components(graph, directed=False)
    labels, k, _, _ = euclidean_clusters(sub, cfg.cluster_tolerance)
    assert k == k_ref == proc.last_stats["n_raw_clusters"]
    assert len(np.unique(np.column_stack([labels, ref]), axis=0)) == k  # same partition
    # every returned cluster is one whole scipy component
    comp_of_row = np.full(len(points), -1)
    comp_of_row[cand] = ref
    sizes = np.bincount(ref)
    for c in clusters:
        comp = np.unique(comp_of_row[c.indices])
        assert comp.size == 1 and sizes[comp[0]] == c.n_points


if __name__ == "__main__":  # regenerate the pinned values (see the module docstring)
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
    from conftest import SHARED_DATA

    if "--write" not in sys.argv:
        sys.exit("pass --write to overwrite " + str(REFERENCE))
    ref = compute_reference(SHARED_DATA)
    body = ",\n".join(f"{json.dumps(k)}: {json.dumps(v)}" for k, v in ref.items())
    REFERENCE.write_text("{\n" + body + "\n}\n")
    print(f"wrote {len(ref)} entries to {REFERENCE}")
