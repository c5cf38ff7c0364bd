"""PointCloud2 decoding against clouds packed point by point with ``struct``."""

from __future__ import annotations

import struct
from types import SimpleNamespace

import numpy as np
import pytest

from fusionmot.io.pointcloud import (
    FLOAT32,
    FLOAT64,
    INT8,
    INT16,
    INT32,
    UINT8,
    UINT16,
    UINT32,
    PointFieldSpec,
    decode_pointcloud2,
    pack_pointcloud2,
)

_STRUCT = {INT8: "b", UINT8: "B", INT16: "h", UINT16: "H", INT32: "i", UINT32: "I",
           FLOAT32: "f", FLOAT64: "d"}


def struct_cloud(rows, fields, point_step, *, height=1, row_padding=0, big_endian=False,
                 is_dense=True):
    """A PointCloud2-like object built one value at a time with struct (the reference)."""
    order = ">" if big_endian else "<"
    width = len(rows) // height
    row_step = width * point_step + row_padding
    buf = bytearray(height * row_step)
    for n, values in enumerate(rows):
        r, c = divmod(n, width)
        base = r * row_step + c * point_step
        for f, v in zip(fields, values, strict=True):
            struct.pack_into(order + _STRUCT[f.datatype], buf, base + f.offset, v)
    return SimpleNamespace(height=height, width=width, fields=list(fields),
                           is_bigendian=big_endian, point_step=point_step, row_step=row_step,
                           data=bytes(buf), is_dense=is_dense)


XYZI = [PointFieldSpec("x", 0, FLOAT32), PointFieldSpec("y", 4, FLOAT32),
        PointFieldSpec("z", 8, FLOAT32), PointFieldSpec("intensity", 12, FLOAT32)]


def test_plain_float32_cloud_matches_struct_reference():
    rows = [(1.5, -2.25, 0.125, 7.0), (3.0, 4.0, -1.0, 0.5)]
    pts, dropped = decode_pointcloud2(struct_cloud(rows, XYZI, 16))
    assert dropped == 0
    assert pts.dtype == np.float32 and pts.shape == (2, 4)
    np.testing.assert_array_equal(pts, np.array(rows, dtype=np.float32))


@pytest.mark.parametrize("big_endian", [False, True])
def test_any_field_order_datatype_padding_and_row_padding(big_endian):
    # intensity first as uint16, z as float64, x as int16, y as int32, a padding hole, 3 rows
    fields = [PointFieldSpec("intensity", 0, UINT16), PointFieldSpec("rgb", 2, UINT8),
              PointFieldSpec("z", 4, FLOAT64), PointFieldSpec("x", 13, INT16),
              PointFieldSpec("y", 16, INT32)]
    rng = np.random.default_rng(1)
    rows = [(int(rng.integers(0, 60000)), 7, float(rng.normal()), int(rng.integers(-3000, 3000)),
             int(rng.integers(-10**6, 10**6))) for _ in range(6)]
    msg = struct_cloud(rows, fields, point_step=24, height=3, row_padding=5,
                       big_endian=big_endian)
    pts, dropped = decode_pointcloud2(msg)
    expected = np.array([(x, y, z, i) for i, _, z, x, y in rows], dtype=np.float32)
    assert dropped == 0
    np.testing.assert_array_equal(pts, expected)


@pytest.mark.parametrize("dtype", [INT8, UINT8, INT16, UINT16, INT32, UINT32, FLOAT32, FLOAT64])
def test_every_datatype(dtype):
    size = struct.calcsize(_STRUCT[dtype])
    fields = [PointFieldSpec(n, i * size, dtype) for i, n in enumerate("xyz")]
    rows = [(1, 2, 3), (100, 0, 5)]
    pts, _ = decode_pointcloud2(struct_cloud(rows, fields, 3 * size))
    assert pts.shape == (2, 3)  # no intensity field
    np.testing.assert_array_equal(pts, np.array(rows, dtype=np.float32))


def test_nan_points_dropped_and_counted_and_dense_flag_warns(caplog):
    nan, inf = float("nan"), float("inf")
    rows = [(1, 2, 3, 4), (nan, 0, 0, 1), (5, 6, 7, 8), (0, inf, 0, 1), (1, 1, 1, nan)]
    pts, dropped = decode_pointcloud2(struct_cloud(rows, XYZI, 16, is_dense=False))
    assert dropped == 3
    np.testing.assert_array_equal(pts, np.array([rows[0], rows[2]], dtype=np.float32))
    assert not caplog.records
    _, dropped = decode_pointcloud2(struct_cloud(rows, XYZI, 16, is_dense=True), topic="/pts")
    assert dropped == 3
    assert "is_dense" in caplog.text and "/pts" in caplog.text


def test_intensity_field_option():
    rows = [(1, 2, 3, 4)]
    msg = struct_cloud(rows, XYZI, 16)
    assert decode_pointcloud2(msg, intensity_field=None)[0].shape == (1, 3)
    assert decode_pointcloud2(msg, intensity_field="reflectivity")[0].shape == (1, 3)


def test_empty_cloud():
    msg = struct_cloud([], XYZI, 16)
    pts, dropped = decode_pointcloud2(msg)
    assert pts.shape == (0, 4) and dropped == 0


def test_pack_is_the_inverse_of_decode_for_odd_layouts():
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(40, 4)).astype(np.float32)
    fields = [PointFieldSpec("intensity", 0, FLOAT32), PointFieldSpec("z", 4, FLOAT64),
              PointFieldSpec("x", 12, FLOAT32), PointFieldSpec("y", 20, FLOAT32)]
    packed = pack_pointcloud2(pts[:, [3, 2, 0, 1]], fields=fields, point_step=32, height=4,
                              row_padding=3, big_endian=True)
    ref = struct_cloud([tuple(r) for r in pts[:, [3, 2, 0, 1]].astype(float)], fields, 32,
                       height=4, row_padding=3, big_endian=True)
    assert bytes(packed["data"]) == ref.data
    out, _ = decode_pointcloud2(SimpleNamespace(**packed))
    np.testing.assert_array_equal(out, pts)


def test_missing_xyz_names_topic_and_fields():
    fields = [PointFieldSpec("x", 0, FLOAT32), PointFieldSpec("y", 4, FLOAT32)]
    with pytest.raises(ValueError, match=r"'/velodyne'.*no field 'z'.*\['x', 'y'\]"):
        decode_pointcloud2(struct_cloud([(1, 2)], fields, 8), topic="/velodyne")


def test_truncated_data_is_an_error():
    msg = struct_cloud([(1, 2, 3, 4)] * 10, XYZI, 16)
    msg.data = msg.data[:-1]
    with pytest.raises(ValueError, match="truncated: data has 159 bytes.*needs 160"):
        decode_pointcloud2(msg, topic="/p")


def test_bad_layouts_are_errors():
    msg = struct_cloud([(1, 2, 3, 4)] * 2, XYZI, 16)
    msg.fields = XYZI[:3] + [PointFieldSpec("intensity", 14, FLOAT32)]
    with pytest.raises(ValueError, match="'intensity' at offset 14 with 4 bytes does not fit"):
        decode_pointcloud2(msg)
    msg.fields = XYZI[:2] + [PointFieldSpec("z", 8, 9)]
    with pytest.raises(ValueError, match="'z' has datatype 9"):
        decode_pointcloud2(msg)
    msg.fields = XYZI
    msg.row_step = 16
    with pytest.raises(ValueError, match="row_step 16 is smaller than width"):
        decode_pointcloud2(msg)


def test_decoded_points_do_not_alias_the_message_buffer():
    msg = struct_cloud([(1, 2, 3, 4)], XYZI, 16)
    msg.data = bytearray(msg.data)
    pts, _ = decode_pointcloud2(msg)
    msg.data[:4] = struct.pack("<f", 99.0)
    assert pts[0, 0] == 1.0


@pytest.mark.parametrize("big_endian, step", [(False, None), (True, None), (False, 24)])
def test_transform_matches_geometry_transform_points(big_endian, step):
    from scipy.spatial.transform import Rotation

    from fusionmot.geometry import make_transform, transform_points
    from fusionmot.io.pointcloud import transform_cloud

    rng = np.random.default_rng(2)
    pts = rng.normal(scale=20, size=(40000, 4)).astype(np.float32)  # more than one block
    pts[5, 2] = np.nan
    T = make_transform(Rotation.from_euler("zyx", [0.3, -0.05, 0.02]).as_matrix(), [1, -2, 1.7])
    msg = SimpleNamespace(**pack_pointcloud2(pts, big_endian=big_endian, point_step=step))
    out, dropped = decode_pointcloud2(msg, transform=T)
    good = np.delete(pts, 5, axis=0)
    assert dropped == 1
    np.testing.assert_allclose(out[:, :3], transform_points(T, good), atol=2e-5)
    np.testing.assert_array_equal(out[:, 3], good[:, 3])
    copy = good.copy()
    assert transform_cloud(copy, T) is copy
    np.testing.assert_allclose(copy, out, atol=1e-6)
    with pytest.raises(ValueError, match="transform must be a finite"):
        decode_pointcloud2(msg, transform=np.eye(3))
