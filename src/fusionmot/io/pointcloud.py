"""``sensor_msgs/PointCloud2`` to and from (N, 3) / (N, 4) float32 arrays, vectorised.

The decoder reads the fields ``x``, ``y``, ``z`` and (optionally) ``intensity`` by name,
whatever their order, numeric type (``INT8`` .. ``FLOAT64``), padding (``point_step`` larger
than the fields, ``row_step`` larger than ``width * point_step``) and byte order
(``is_bigendian``), through one numpy structured dtype with explicit offsets laid over the
message's bytes with the cloud's strides: no per-point Python loop and no copy before the
final float32 cast.

Both functions work on any object with the PointCloud2 attributes (a rosbags message, a
ROS message, :class:`types.SimpleNamespace`), so they need no ROS library.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

__all__ = [
    "INT8", "UINT8", "INT16", "UINT16", "INT32", "UINT32", "FLOAT32", "FLOAT64",
    "PointFieldSpec",
    "decode_pointcloud2",
    "pack_pointcloud2",
    "transform_cloud",
]

logger = logging.getLogger(__name__)

# sensor_msgs/PointField datatype constants
INT8, UINT8, INT16, UINT16, INT32, UINT32, FLOAT32, FLOAT64 = range(1, 9)

_DTYPE_CODES: dict[int, str] = {
    INT8: "i1", UINT8: "u1", INT16: "i2", UINT16: "u2",
    INT32: "i4", UINT32: "u4", FLOAT32: "f4", FLOAT64: "f8",
}


class PointFieldSpec(NamedTuple):
    """One ``sensor_msgs/PointField``: name, byte offset in a point, datatype, count."""

    name: str
    offset: int
    datatype: int
    count: int = 1


def _where(topic: str) -> str:
    return f"PointCloud2 on topic {topic!r}" if topic else "PointCloud2"


def _int_attr(msg: Any, name: str, where: str) -> int:
    value = getattr(msg, name, None)
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
        raise ValueError(f"{where}: {name} must be an int >= 0, got {value!r}")
    return int(value)


def _field_dtype(field: Any, point_step: int, where: str) -> tuple[str, int]:
    code = _DTYPE_CODES.get(int(field.datatype))
    if code is None:
        raise ValueError(
            f"{where}: field {field.name!r} has datatype {field.datatype!r}, expected one of "
            f"1..8 (INT8, UINT8, INT16, UINT16, INT32, UINT32, FLOAT32, FLOAT64)"
        )
    offset = int(field.offset)
    size = int(code[1])
    if offset < 0 or offset + size > point_step:
        raise ValueError(
            f"{where}: field {field.name!r} at offset {offset} with {size} bytes does not fit "
            f"in point_step {point_step}"
        )
    if int(getattr(field, "count", 1)) < 1:
        raise ValueError(f"{where}: field {field.name!r} has count {field.count!r}, expected >= 1")
    return code, offset


def decode_pointcloud2(
    msg: Any, *, topic: str = "", intensity_field: str | None = "intensity",
    transform: np.ndarray | None = None,
) -> tuple[np.ndarray, int]:
    """Decode a ``sensor_msgs/PointCloud2`` into a float32 point array.

    Parameters
    ----------
    msg : PointCloud2-like
        An object with ``height``, ``width``, ``fields`` (each with ``name``, ``offset``,
        ``datatype``, ``count``), ``is_bigendian``, ``point_step``, ``row_step``, ``data``
        (bytes or a uint8 array) and ``is_dense``.
    topic : str, optional
        Topic name, for error messages.
    intensity_field : str or None, optional
        Name of the field returned as the 4th column when the cloud has it; ``None`` never
        returns one.
    transform : ndarray, shape (4, 4), optional
        ``T_target_sensor``: return the points moved into the target frame (e.g. the base
        frame), in the same pass over the data as the decoding where the layout allows.

    Returns
    -------
    points : ndarray, shape (N, 4) or (N, 3), float32
        ``(x, y, z, intensity)`` in the cloud's ``header.frame_id`` (or the target frame of
        ``transform``) [m], or ``(x, y, z)``
        when the cloud has no intensity field. Organised clouds (``height > 1``) come
        row-major. Points with a NaN or inf in any returned column are dropped.
    n_dropped : int
        Number of points dropped as not finite.

    Raises
    ------
    ValueError
        If a field ``x``, ``y`` or ``z`` is missing, a field has an unknown datatype or does not
        fit in ``point_step``, ``row_step < width * point_step``, or ``data`` is shorter than
        the layout needs (a truncated message).

    Notes
    -----
    ``is_dense`` says that the cloud holds no invalid points. Every cloud is still scanned
    (about 0.06 ms for 120k points), since a NaN that reached the clustering would be worse
    than a wrong flag; a dense cloud that does hold non-finite points logs a warning.
    """
    where = _where(topic)
    height = _int_attr(msg, "height", where)
    width = _int_attr(msg, "width", where)
    point_step = _int_attr(msg, "point_step", where)
    row_step = _int_attr(msg, "row_step", where)
    fields: dict[str, Any] = {}
    for f in msg.fields:
        fields.setdefault(str(f.name), f)  # the first of repeated names wins, as in PCL
    missing = [n for n in ("x", "y", "z") if n not in fields]
    if missing:
        raise ValueError(
            f"{where} has no field {', '.join(repr(m) for m in missing)}; its fields are "
            f"{sorted(fields)}: x, y and z are needed"
        )
    names = ["x", "y", "z"]
    if intensity_field is not None and intensity_field in fields:
        names.append(intensity_field)
    k = len(names)
    n = height * width
    if n == 0:
        return np.empty((0, k), dtype=np.float32), 0
    order = ">" if bool(msg.is_bigendian) else "<"
    codes, offsets = zip(*(_field_dtype(fields[nm], point_step, where) for nm in names),
                         strict=True)
    if row_step < width * point_step:
        raise ValueError(
            f"{where}: row_step {row_step} is smaller than width * point_step = "
            f"{width} * {point_step}"
        )
    data = msg.data
    size = data.nbytes if isinstance(data, np.ndarray) else len(data)
    need = (height - 1) * row_step + width * point_step
    if size < need:
        raise ValueError(
            f"{where} is truncated: data has {size} bytes, its layout (height {height}, width "
            f"{width}, point_step {point_step}, row_step {row_step}) needs {need}"
        )
    out = np.empty((n, k), dtype=np.float32)
    if (order == "<" and all(c == "f4" for c in codes) and offsets == tuple(range(0, 4 * k, 4))
            and point_step == 4 * k and row_step == width * point_step):
        src = np.frombuffer(data, dtype="<f4", count=n * k).reshape(n, k)
        if transform is None:
            out[:] = src
        else:  # one pass from the message's bytes to moved points
            _transform_into(out, src, transform)
            transform = None
    else:
        dtype = np.dtype({
            "names": names,
            "formats": [order + c for c in codes],
            "offsets": list(offsets),
            "itemsize": point_step,
        })
        cloud = np.ndarray((height, width), dtype=dtype, buffer=data,
                           strides=(row_step, point_step))
        grid = out.reshape(height, width, k)
        for i, name in enumerate(names):
            grid[:, :, i] = cloud[name]
    if transform is not None:
        _transform_into(out, out, transform)
    if all(c[0] != "f" for c in codes):
        return out, 0
    if np.isfinite(out).all():  # one flat pass; a per-row reduction over axis 1 is 20x slower
        return out, 0
    finite = np.isfinite(out[:, 0])
    for i in range(1, k):
        finite &= np.isfinite(out[:, i])
    n_bad = n - int(np.count_nonzero(finite))
    if n_bad:
        if bool(getattr(msg, "is_dense", False)):
            logger.warning("%s says is_dense but holds %d non-finite points of %d; dropped",
                           where, n_bad, n)
        out = out[finite]
    return out, n_bad


def pack_pointcloud2(
    points: np.ndarray,
    *,
    fields: Sequence[PointFieldSpec] | None = None,
    point_step: int | None = None,
    height: int = 1,
    row_padding: int = 0,
    big_endian: bool = False,
) -> dict[str, Any]:
    """Lay an (N, K) array out as the fields of a ``sensor_msgs/PointCloud2``.

    The inverse of :func:`decode_pointcloud2`, used by the bag writer and, with unusual
    layouts, by the tests and benchmarks.

    Parameters
    ----------
    points : ndarray, shape (N, K)
        Column ``i`` is written to ``fields[i]`` (cast to its datatype; integer fields
        truncate).
    fields : sequence of PointFieldSpec, optional
        Layout; by default ``x, y, z, intensity`` as FLOAT32 at offsets 0, 4, 8, 12 (only the
        first K are used).
    point_step : int, optional
        Bytes per point; by default the end of the last field. Larger values pad.
    height : int, optional
        Rows of an organised cloud; ``N`` must be a multiple of it.
    row_padding : int, optional
        Extra bytes at the end of each row (``row_step = width * point_step + row_padding``).
    big_endian : bool, optional
        Byte order of the data.

    Returns
    -------
    dict
        ``height``, ``width``, ``fields`` (list of PointFieldSpec), ``is_bigendian``,
        ``point_step``, ``row_step``, ``data`` (uint8 array) and ``is_dense`` (False when a
        value is not finite).
    """
    pts = np.asarray(points)
    if pts.ndim != 2:
        raise ValueError(f"points must have shape (N, K), got {pts.shape}")
    n, k = pts.shape
    if fields is None:
        fields = [PointFieldSpec(nm, 4 * i, FLOAT32) for i, nm in
                  enumerate(("x", "y", "z", "intensity")[:k])]
    fields = [PointFieldSpec(*f) for f in fields]
    if len(fields) != k:
        raise ValueError(f"points has {k} columns but {len(fields)} fields were given")
    ends = [f.offset + int(_DTYPE_CODES[f.datatype][1]) for f in fields]
    step = max(ends) if point_step is None else int(point_step)
    if step < max(ends):
        raise ValueError(f"point_step {step} is smaller than the fields' extent {max(ends)}")
    if height < 1 or n % height:
        raise ValueError(f"{n} points cannot form {height} rows")
    width = n // height
    row_step = width * step + int(row_padding)
    order = ">" if big_endian else "<"
    dtype = np.dtype({
        "names": [f.name for f in fields],
        "formats": [order + _DTYPE_CODES[f.datatype] for f in fields],
        "offsets": [f.offset for f in fields],
        "itemsize": step,
    })
    data = np.zeros(height * row_step, dtype=np.uint8)
    cloud = np.ndarray((height, width), dtype=dtype, buffer=data, strides=(row_step, step))
    grid = pts.reshape(height, width, k)
    for i, f in enumerate(fields):
        cloud[f.name] = grid[:, :, i]
    dense = bool(np.isfinite(pts).all()) if pts.dtype.kind == "f" else True
    return {
        "height": height, "width": width, "fields": fields, "is_bigendian": bool(big_endian),
        "point_step": step, "row_step": row_step, "data": data, "is_dense": dense,
    }


_CHUNK = 16384  # points per block: (3, 3) @ (3, 16384) stays under OpenBLAS' threading threshold


def _transform_into(dst: np.ndarray, src: np.ndarray, T: np.ndarray) -> None:
    """``dst[:, :3] = R src[:, :3] + t`` and the other columns copied, block by block (``dst``
    may be ``src``)."""
    T = np.asarray(T, dtype=float)
    if T.shape != (4, 4) or not np.isfinite(T).all():
        raise ValueError(f"transform must be a finite (4, 4) array, got shape {T.shape}")
    R = T[:3, :3].astype(dst.dtype)
    t = T[:3, 3].astype(dst.dtype)[:, None]
    for i in range(0, len(src), _CHUNK):
        block = src[i:i + _CHUNK]
        xyz = R @ block.T[:3]
        xyz += t
        out = dst[i:i + _CHUNK]
        out[:, :3] = xyz.T
        if dst is not src and src.shape[1] > 3:
            out[:, 3:] = block[:, 3:]


def transform_cloud(points: np.ndarray, T: np.ndarray) -> np.ndarray:
    """Move the ``x, y, z`` columns of a float (N, 3+) cloud by the 4x4 ``T``, in place.

    Works block by block: 16k points, an L2-sized block whose ``(3, 3) @ (3, 16k)`` product
    OpenBLAS keeps on one thread (one product over the whole cloud costs 4x more CPU when
    OpenBLAS spreads it over busy cores). Extra columns (intensity) are left as they are.

    Returns
    -------
    ndarray
        ``points`` itself.
    """
    _transform_into(points, points, T)
    return points
