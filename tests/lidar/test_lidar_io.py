"""Tests for fusionmot.lidar.io: KITTI .bin and open3d .pcd/.ply round trips, malformed files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fusionmot.lidar.io import read_kitti_bin, read_point_cloud, write_kitti_bin, write_point_cloud


def test_kitti_bin_round_trip(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(257, 4)).astype(np.float32)
    path = tmp_path / "scan.bin"
    write_kitti_bin(path, pts)
    assert path.stat().st_size == 257 * 16
    out = read_kitti_bin(path)
    assert out.dtype == np.float32 and out.shape == (257, 4)
    np.testing.assert_array_equal(out, pts)


def test_kitti_bin_raw_layout(tmp_path: Path) -> None:
    # Independent of write_kitti_bin: bytes laid out by hand as little-endian float32.
    path = tmp_path / "raw.bin"
    path.write_bytes(np.array([1.0, 2.0, 3.0, 0.5, -1.0, -2.0, -3.0, 0.25], "<f4").tobytes())
    np.testing.assert_array_equal(read_kitti_bin(path), [[1, 2, 3, 0.5], [-1, -2, -3, 0.25]])


def test_kitti_bin_xyz_gets_zero_reflectance(tmp_path: Path) -> None:
    path = tmp_path / "xyz.bin"
    write_kitti_bin(path, np.ones((3, 3)))
    np.testing.assert_array_equal(read_kitti_bin(path)[:, 3], 0.0)


def test_kitti_bin_empty_file(tmp_path: Path) -> None:
    path = tmp_path / "empty.bin"
    path.write_bytes(b"")
    assert read_kitti_bin(path).shape == (0, 4)


def test_kitti_bin_truncated_names_file(tmp_path: Path) -> None:
    path = tmp_path / "bad.bin"
    path.write_bytes(b"\x00" * 17)
    with pytest.raises(ValueError, match=r"bad\.bin.*17 bytes"):
        read_kitti_bin(path)


def test_kitti_bin_missing_names_file(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"nope\.bin.*does not exist"):
        read_kitti_bin(tmp_path / "nope.bin")


def test_write_kitti_bin_bad_shape(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"\(5, 2\)"):
        write_kitti_bin(tmp_path / "x.bin", np.zeros((5, 2)))


def test_real_kitti_scan_size(shared_data: Path) -> None:
    pts = read_kitti_bin(shared_data / "kitti/tracking/training/velodyne/0000/000000.bin")
    assert pts.shape == (123397, 4)  # documented in shared/data/README.md
    assert np.isfinite(pts).all()


@pytest.mark.parametrize("suffix", [".pcd", ".ply"])
@pytest.mark.parametrize("binary", [True, False])
def test_pcd_ply_round_trip(tmp_path: Path, suffix: str, binary: bool) -> None:
    pytest.importorskip("open3d")
    rng = np.random.default_rng(1)
    pts = rng.uniform(-50, 50, size=(100, 3))
    path = tmp_path / f"cloud{suffix}"
    write_point_cloud(path, pts, binary=binary)
    out = read_point_cloud(path)
    assert out.shape == (100, 3)
    # open3d writes float32 for binary PCD/PLY; ascii keeps more digits.
    np.testing.assert_allclose(out, pts, atol=1e-4)


def test_read_point_cloud_bad_extension(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"\.xyz.*\.pcd or \.ply"):
        read_point_cloud(tmp_path / "a.xyz")


def test_read_point_cloud_missing(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="does not exist"):
        read_point_cloud(tmp_path / "a.pcd")


def test_read_point_cloud_garbage(tmp_path: Path) -> None:
    pytest.importorskip("open3d")
    path = tmp_path / "junk.pcd"
    path.write_bytes(b"this is not a point cloud\n" * 10)
    with pytest.raises(ValueError, match=r"junk\.pcd.*could not be parsed"):
        read_point_cloud(path)


_PCD_HEADER = (
    "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 3\nHEIGHT 1\n"
    "VIEWPOINT 0 0 0 1 0 0 0\nPOINTS 3\nDATA ascii\n"
)


def test_read_point_cloud_refuses_an_ascii_pcd_with_a_missing_row(tmp_path: Path) -> None:
    """open3d returns uninitialised memory (values like 6.9e-310) for the missing point."""
    pytest.importorskip("open3d")
    path = tmp_path / "short.pcd"
    path.write_text(_PCD_HEADER + "1 2 3\n4 5\n")
    with pytest.raises(ValueError, match=r"short\.pcd.*declares 3 points.*data for 1"):
        read_point_cloud(path)
    path.write_text(_PCD_HEADER + "1 2 3\n4 5 6\n7 8 9\n")
    np.testing.assert_array_equal(read_point_cloud(path), [[1, 2, 3], [4, 5, 6], [7, 8, 9]])


@pytest.mark.parametrize("suffix", [".pcd", ".ply"])
@pytest.mark.parametrize("binary", [True, False])
def test_read_point_cloud_refuses_a_truncated_file(
    tmp_path: Path, suffix: str, binary: bool
) -> None:
    pytest.importorskip("open3d")
    path = tmp_path / f"cloud{suffix}"
    write_point_cloud(path, np.random.default_rng(2).uniform(-9, 9, (100, 3)), binary=binary)
    raw = path.read_bytes()
    path.write_bytes(raw[:-30])  # the last point or two cut off
    with pytest.raises(ValueError, match=r"declares 100 points but the file holds data for 9\d"):
        read_point_cloud(path)


def test_io_and_config_import_without_heavy_dependencies() -> None:
    """``fusionmot.lidar.io`` / ``LidarConfig`` must not import open3d, numba or patchwork."""
    import subprocess
    import sys

    code = (
        "import sys, fusionmot.lidar.io; from fusionmot.lidar import LidarConfig; "
        "print(sorted(m for m in ('open3d', 'numba', 'pypatchworkpp') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
