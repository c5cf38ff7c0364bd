"""Image and CompressedImage decoding."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from fusionmot.io.image import (
    decode_compressed_image,
    decode_image,
    encode_compressed_image,
    encode_image,
)

RNG = np.random.default_rng(3)
RGB = RNG.integers(0, 256, size=(5, 7, 3), dtype=np.uint8)


def raw(encoding, pixels, pad=0, big_endian=False):
    """An Image-like message whose rows are ``pixels`` rows plus ``pad`` garbage bytes."""
    h = pixels.shape[0]
    rows = pixels.reshape(h, -1).view(np.uint8).reshape(h, -1)
    padded = np.concatenate([rows, np.full((h, pad), 0xAB, np.uint8)], axis=1)
    return SimpleNamespace(height=h, width=pixels.shape[1], encoding=encoding,
                           is_bigendian=big_endian, step=padded.shape[1],
                           data=padded.tobytes())


@pytest.mark.parametrize("pad", [0, 3])
def test_colour_encodings(pad):
    np.testing.assert_array_equal(decode_image(raw("rgb8", RGB, pad)), RGB)
    np.testing.assert_array_equal(decode_image(raw("bgr8", RGB[:, :, ::-1].copy(), pad)), RGB)
    alpha = np.full(RGB.shape[:2] + (1,), 200, np.uint8)
    rgba = np.concatenate([RGB, alpha], axis=2)
    np.testing.assert_array_equal(decode_image(raw("rgba8", rgba, pad)), RGB)
    bgra = np.concatenate([RGB[:, :, ::-1], alpha], axis=2)
    np.testing.assert_array_equal(decode_image(raw("bgra8", bgra, pad)), RGB)


def test_mono_encodings():
    grey = RGB[:, :, 0].copy()
    out = decode_image(raw("mono8", grey[:, :, None], pad=1))
    assert out.shape == (5, 7, 3) and out.flags.c_contiguous
    for c in range(3):
        np.testing.assert_array_equal(out[:, :, c], grey)
    deep = (grey.astype(np.uint16) << 8) | 0x7F
    for big in (False, True):
        px = deep.astype(">u2" if big else "<u2")[:, :, None]
        out = decode_image(raw("mono16", px, pad=2, big_endian=big))
        np.testing.assert_array_equal(out[:, :, 1], grey)


def test_unknown_encoding_names_topic_and_encoding():
    msg = raw("bayer_rggb8", RGB[:, :, :1])
    with pytest.raises(ValueError, match=r"'/cam/image_raw' has encoding 'bayer_rggb8'"):
        decode_image(msg, topic="/cam/image_raw")


def test_truncated_and_short_step():
    msg = raw("rgb8", RGB)
    msg.data = msg.data[:-2]
    with pytest.raises(ValueError, match="truncated"):
        decode_image(msg)
    msg = raw("rgb8", RGB)
    msg.step = 20
    with pytest.raises(ValueError, match="step 20 is shorter than a row of 21 bytes"):
        decode_image(msg)


def test_encode_image_round_trip():
    for enc in ("rgb8", "bgr8"):
        np.testing.assert_array_equal(decode_image(SimpleNamespace(**encode_image(RGB, enc))), RGB)
    grey = np.repeat(RGB[:, :, :1], 3, axis=2)
    np.testing.assert_array_equal(decode_image(SimpleNamespace(**encode_image(grey, "mono8"))),
                                  grey)


def test_compressed_png_is_lossless_and_jpeg_close():
    pytest.importorskip("cv2")
    png = SimpleNamespace(**encode_compressed_image(RGB, "png"))
    np.testing.assert_array_equal(decode_compressed_image(png), RGB)
    smooth = np.zeros((32, 48, 3), np.uint8)
    smooth[..., 0] = np.linspace(0, 255, 48)[None, :]
    smooth[..., 2] = 200
    jpg = SimpleNamespace(**encode_compressed_image(smooth, "jpeg", quality=98))
    assert bytes(jpg.data[:2]) == b"\xff\xd8"
    out = decode_compressed_image(jpg)
    assert out.shape == smooth.shape
    assert np.abs(out.astype(int) - smooth).mean() < 3  # channel order kept (not BGR)
    # image_transport's format strings
    jpg.format = "bgr8; jpeg compressed bgr8"
    assert decode_compressed_image(jpg).shape == smooth.shape


def test_compressed_errors():
    pytest.importorskip("cv2")
    bad = SimpleNamespace(format="jpeg", data=np.frombuffer(b"\xff\xd8not a jpeg", np.uint8))
    with pytest.raises(ValueError, match="'/cam/compressed'.*do not decode"):
        decode_compressed_image(bad, topic="/cam/compressed")
    depth = SimpleNamespace(format="16UC1; compressedDepth png", data=b"")
    with pytest.raises(ValueError, match="compressedDepth"):
        decode_compressed_image(depth)
    with pytest.raises(ValueError, match="'tiff'"):
        decode_compressed_image(SimpleNamespace(format="tiff", data=b"x"))


def test_rgb8_in_immutable_bytes_is_a_read_only_view_else_a_copy():
    msg = raw("rgb8", RGB)
    out = decode_image(msg)
    assert not out.flags.writeable and np.shares_memory(out, np.frombuffer(msg.data, np.uint8))
    msg.data = bytearray(msg.data)  # mutable: a copy
    out = decode_image(msg)
    assert out.flags.writeable and not np.shares_memory(out, np.frombuffer(msg.data, np.uint8))
    np.testing.assert_array_equal(out, RGB)
