"""Point-cloud file I/O: KITTI ``.bin`` (numpy only) and ``.pcd`` / ``.ply`` (through open3d).

KITTI Velodyne scans are flat little-endian float32 records ``(x, y, z, reflectance)``,
16 bytes per point, in the Velodyne frame (x forward, y left, z up, origin at the sensor,
about 1.73 m above the road). Bring them into the ego frame with the KITTI calibration
(``fusionmot.datasets.kitti``) before clustering.

open3d is imported lazily inside the functions that need it, so ``import fusionmot.lidar``
works on machines without it. The project's ``lidar`` extra installs ``open3d-cpu``: the
same library as ``open3d`` without the CUDA/GUI build, a wheel about a quarter of the size,
which is all that file I/O, voxelisation, RANSAC and DBSCAN need.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["read_kitti_bin", "write_kitti_bin", "read_point_cloud", "write_point_cloud"]

_KITTI_RECORD_BYTES = 16  # 4 x float32


def read_kitti_bin(path: str | Path) -> np.ndarray:
    """Read a KITTI Velodyne ``.bin`` scan.

    Parameters
    ----------
    path : str or Path
        File of ``N`` records of four little-endian float32 ``(x, y, z, reflectance)``.

    Returns
    -------
    ndarray, shape (N, 4), float32
        Points in the sensor frame [m] with reflectance in the last column.

    Raises
    ------
    ValueError
        If the file does not exist, is not a regular file, or its size is not a
        multiple of 16 bytes (the message names the file and its size).
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"KITTI scan {str(path)!r} does not exist or is not a file")
    size = path.stat().st_size
    if size % _KITTI_RECORD_BYTES != 0:
        raise ValueError(
            f"KITTI scan {str(path)!r} has {size} bytes, not a multiple of "
            f"{_KITTI_RECORD_BYTES} (4 x float32 per point): truncated or not a KITTI .bin"
        )
    data = np.fromfile(path, dtype="<f4")
    return data.reshape(-1, 4).astype(np.float32, copy=False)


def write_kitti_bin(path: str | Path, points: np.ndarray) -> None:
    """Write an (N, 4) (or (N, 3), reflectance 0) array as a KITTI ``.bin`` file.

    Raises
    ------
    ValueError
        If ``points`` is not (N, 3) or (N, 4).
    """
    pts = np.asarray(points)
    if pts.ndim != 2 or pts.shape[1] not in (3, 4):
        raise ValueError(f"points must have shape (N, 3) or (N, 4), got {pts.shape}")
    if pts.shape[1] == 3:
        pts = np.hstack([pts, np.zeros((pts.shape[0], 1), dtype=pts.dtype)])
    np.ascontiguousarray(pts, dtype="<f4").tofile(Path(path))


def _open3d() -> Any:
    try:
        import open3d as o3d
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(
            "reading/writing .pcd/.ply needs open3d: pip install 'fusionmot[lidar]' "
            "(installs open3d-cpu)"
        ) from exc
    return o3d


def read_point_cloud(path: str | Path) -> np.ndarray:
    """Read a ``.pcd`` or ``.ply`` file with open3d.

    Returns
    -------
    ndarray, shape (N, 3), float64
        Point coordinates [m] (colours/normals are not returned).

    Raises
    ------
    ValueError
        If the file is missing, has an unsupported extension, holds fewer points than its
        header declares (open3d would fill the rest with uninitialised memory), or open3d
        cannot parse it.
    """
    path = Path(path)
    if path.suffix.lower() not in (".pcd", ".ply"):
        raise ValueError(f"point cloud {str(path)!r}: extension must be .pcd or .ply")
    if not path.is_file():
        raise ValueError(f"point cloud {str(path)!r} does not exist or is not a file")
    _check_complete(path)
    o3d = _open3d()
    pcd = o3d.io.read_point_cloud(str(path), format="auto")
    pts = np.asarray(pcd.points, dtype=np.float64)
    if pts.size == 0 and path.stat().st_size > 0 and not _declares_zero_points(path):
        raise ValueError(f"point cloud {str(path)!r} could not be parsed by open3d")
    return pts.reshape(-1, 3)


def _declares_zero_points(path: Path) -> bool:
    """True when the header of a .pcd/.ply says the file holds no points."""
    with path.open("rb") as fh:
        head = fh.read(2048).decode("ascii", errors="replace")
    for line in head.splitlines():
        parts = line.split()
        if len(parts) >= 2 and parts[0] == "POINTS" and parts[1] == "0":
            return True
        if len(parts) >= 3 and parts[:2] == ["element", "vertex"] and parts[2] == "0":
            return True
    return False


_PLY_TYPE_BYTES = {
    "char": 1, "int8": 1, "uchar": 1, "uint8": 1, "short": 2, "int16": 2, "ushort": 2,
    "uint16": 2, "int": 4, "int32": 4, "uint": 4, "uint32": 4, "float": 4, "float32": 4,
    "double": 8, "float64": 8,
}


def _check_complete(path: Path) -> None:
    """Raise ValueError when a .pcd/.ply holds less data than its header declares.

    open3d reads a truncated file without complaint and returns uninitialised memory for the
    missing points, so the declared count is checked here first: complete data rows for
    ASCII files, data bytes for binary ones. Files whose size cannot be known from the header
    (``binary_compressed`` PCD, PLY vertices with list properties) and headers this parser
    does not understand are left to open3d.
    """
    raw = path.read_bytes()
    head, _, _ = raw[:65536].partition(b"\nDATA " if path.suffix.lower() == ".pcd"
                                       else b"end_header")
    header = head.decode("ascii", errors="replace").splitlines()
    try:
        if path.suffix.lower() == ".pcd":
            found = _pcd_data(raw, header)
        else:
            found = _ply_data(raw, header)
    except (ValueError, IndexError, KeyError, StopIteration, ZeroDivisionError):
        return  # not a header we understand (e.g. SIZE 0): open3d decides
    if found is not None and found[1] < found[0]:
        raise ValueError(
            f"point cloud {str(path)!r}: the header declares {found[0]} points but the file "
            f"holds data for {found[1]} ({found[2]}): truncated or malformed"
        )


def _pcd_data(raw: bytes, header: list[str]) -> tuple[int, int, str] | None:
    """(declared points, complete points in the data, unit) of a PCD; None if unknown."""
    fields: dict[str, list[str]] = {ln.split()[0].upper(): ln.split()[1:]
                                    for ln in header if ln.split()}
    n = int(fields["POINTS"][0])
    start = raw.index(b"\nDATA ") + 1
    line_end = raw.index(b"\n", start) if b"\n" in raw[start:] else len(raw)
    kind = raw[start:line_end].split()[1].decode("ascii").lower()
    body = raw[line_end + 1:]
    counts = [int(c) for c in fields.get("COUNT", ["1"] * len(fields["SIZE"]))]
    if kind == "ascii":
        ncol = sum(counts)
        rows = sum(1 for ln in body.splitlines() if len(ln.split()) == ncol)
        return n, rows, f"rows of {ncol} numbers"
    if kind == "binary":
        size = sum(int(b) * c for b, c in zip(fields["SIZE"], counts, strict=True))
        return n, len(body) // size, f"{size} bytes per point"
    return None


def _ply_data(raw: bytes, header: list[str]) -> tuple[int, int, str] | None:
    """(declared vertices, complete vertices in the data, unit) of a PLY; None if unknown."""
    fmt = next(ln.split()[1] for ln in header if ln.startswith("format"))
    elements = [ln.split() for ln in header if ln.startswith(("element", "property"))]
    if not elements or elements[0][:2] != ["element", "vertex"]:
        return None  # no vertices, or another element precedes them
    n = int(elements[0][2])
    props = []
    for parts in elements[1:]:
        if parts[0] == "element":
            break
        if parts[1] == "list":
            return None  # variable-size records
        props.append(_PLY_TYPE_BYTES[parts[1]])
    if not props:
        return None
    body = raw[raw.index(b"end_header") + len(b"end_header"):]
    body = body[body.index(b"\n") + 1:]
    if fmt == "ascii":
        rows = sum(1 for ln in body.splitlines()[:n] if len(ln.split()) >= len(props))
        return n, rows, f"rows of {len(props)} numbers"
    size = sum(props)
    return n, len(body) // size, f"{size} bytes per vertex"


def write_point_cloud(path: str | Path, points: np.ndarray, *, binary: bool = True) -> None:
    """Write (N, >=3) points to a ``.pcd`` or ``.ply`` file with open3d (xyz only).

    Raises
    ------
    ValueError
        If the extension is not .pcd/.ply, ``points`` is not (N, >=3), or writing fails.
    """
    path = Path(path)
    if path.suffix.lower() not in (".pcd", ".ply"):
        raise ValueError(f"point cloud {str(path)!r}: extension must be .pcd or .ply")
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] < 3:
        raise ValueError(f"points must have shape (N, >=3), got {pts.shape}")
    o3d = _open3d()
    pcd = o3d.geometry.PointCloud()
    pcd.points = o3d.utility.Vector3dVector(np.ascontiguousarray(pts[:, :3]))
    ok = o3d.io.write_point_cloud(str(path), pcd, write_ascii=not binary)
    if not ok:
        raise ValueError(f"open3d failed to write point cloud {str(path)!r}")
