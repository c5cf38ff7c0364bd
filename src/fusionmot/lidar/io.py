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
    ASCII files, data bytes (from the file size, without reading them) for binary ones. Files
    whose size cannot be known from the header (``binary_compressed`` PCD, PLY vertices with
    list properties) and headers this parser does not understand are left to open3d.
    """
    pcd = path.suffix.lower() == ".pcd"
    with path.open("rb") as fh:
        head = fh.read(_HEADER_BYTES)
        try:
            if pcd:  # the header ends with its "DATA <kind>" line
                start = head.index(b"\nDATA ") + 1
                nl = head.find(b"\n", start)
                data_at = nl + 1 if nl >= 0 else len(head)
            else:  # ... and a PLY header with its "end_header" line
                data_at = head.index(b"\n", head.index(b"end_header")) + 1
            header = head[:data_at].decode("ascii", errors="replace").splitlines()
            found = _pcd_layout(header) if pcd else _ply_layout(header)
        except (ValueError, IndexError, KeyError, StopIteration):
            return  # not a header we understand: open3d decides
        if found is None:
            return
        n, ascii_cols, record_bytes = found
        if ascii_cols:
            fh.seek(data_at)
            lines = fh.read().splitlines()
            if pcd:
                have = sum(1 for ln in lines if len(ln.split()) == ascii_cols)
            else:  # elements after the vertices follow them
                have = sum(1 for ln in lines[:n] if len(ln.split()) >= ascii_cols)
            unit = f"rows of {ascii_cols} numbers"
        else:
            have = (path.stat().st_size - data_at) // record_bytes
            unit = f"{record_bytes} bytes per {'point' if pcd else 'vertex'}"
    if have < n:
        raise ValueError(
            f"point cloud {str(path)!r}: the header declares {n} points but the file "
            f"holds data for {have} ({unit}): truncated or malformed"
        )


_HEADER_BYTES = 65536  # read for the header; real ones are a few hundred bytes


def _pcd_layout(header: list[str]) -> tuple[int, int, int] | None:
    """(declared points, numbers per ASCII row or 0, bytes per binary record) of a PCD
    header, or None if its data size cannot be known (``binary_compressed``)."""
    fields = {parts[0].upper(): parts[1:] for parts in map(str.split, header) if parts}
    n = int(fields["POINTS"][0])
    kind = fields["DATA"][0].lower()
    counts = [int(c) for c in fields.get("COUNT", ["1"] * len(fields["SIZE"]))]
    if kind == "ascii":
        return n, sum(counts), 0
    if kind == "binary":
        size = sum(int(b) * c for b, c in zip(fields["SIZE"], counts, strict=True))
        return (n, 0, size) if size > 0 else None  # SIZE 0: left to open3d
    return None


def _ply_layout(header: list[str]) -> tuple[int, int, int] | None:
    """(declared vertices, numbers per ASCII row or 0, bytes per binary vertex) of a PLY
    header, or None if unknown (no vertices first, or list properties)."""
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
    return (n, len(props), 0) if fmt == "ascii" else (n, 0, sum(props))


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
