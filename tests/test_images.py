"""Image encodings: every one round-trips, lossless ones exactly, and bad payloads are refused."""

from __future__ import annotations

import numpy as np
import pytest

from shared import codec
from shared.errors import SchemaError
from shared.images import (DEPTH_ENCODINGS, RGB_ENCODINGS, decode_depth_m, decode_rgb, encode_depth, encode_rgb)
from shared.messages import Header, Image, Intrinsics, RgbdFrame

H, W = 48, 64


def _rgb() -> np.ndarray:
    # Smooth gradients plus one sharp square: what a rendered scene looks like to JPEG.
    v, u = np.mgrid[0:H, 0:W]
    rgb = np.stack([u * 4, v * 5, (u + v) * 2], axis=2).astype(np.uint8)
    rgb[10:20, 30:40] = (220, 20, 20)
    return rgb


def _depth() -> np.ndarray:
    v, u = np.mgrid[0:H, 0:W]
    depth = (0.5 + 0.001 * u + 0.0137 * v).astype(np.float32)
    depth[0, :5] = 0.0  # no return
    return depth


@pytest.mark.parametrize("encoding", RGB_ENCODINGS)
def test_rgb_round_trip(encoding):
    rgb = _rgb()
    image = encode_rgb(rgb, encoding, jpeg_quality=95)
    assert (image.encoding, image.width, image.height) == (encoding, W, H)
    back = decode_rgb(codec.decode(codec.encode(_frame_with(image)), RgbdFrame).rgb)  # through the wire codec
    assert back.shape == (H, W, 3) and back.dtype == np.uint8
    if encoding == "jpeg":
        assert np.abs(back.astype(int) - rgb).mean() < 3.0
        assert tuple(int(c) for c in back[15, 35]) == pytest.approx((220, 20, 20), abs=25)  # channel order kept
    else:
        np.testing.assert_array_equal(back, rgb)


@pytest.mark.parametrize("encoding", DEPTH_ENCODINGS)
def test_depth_round_trip(encoding):
    depth = _depth()
    back = decode_depth_m(encode_depth(depth, encoding))
    assert back.shape == (H, W) and back.dtype == np.float32
    if encoding == "depth_f32_m":
        np.testing.assert_array_equal(back, depth)
    else:
        np.testing.assert_allclose(back, depth, atol=0.0005 + 1e-6)  # 1 mm steps, rounded
    assert (back[0, :5] == 0).all()


def test_depth_invalid_values_become_zero_and_far_values_clip():
    depth = np.array([[np.nan, np.inf, -1.0, 70.0]], np.float32)
    assert decode_depth_m(encode_depth(depth, "depth_f32_m")).tolist() == [[0.0, 0.0, 0.0, 70.0]]
    mm = decode_depth_m(encode_depth(depth, "png_depth_u16_mm"))
    np.testing.assert_allclose(mm, [[0.0, 0.0, 0.0, 65.535]], atol=1e-6)


def test_bgr8_and_mono8_decode_to_rgb():
    rgb = _rgb()
    bgr = Image(encoding="bgr8", width=W, height=H, data=rgb[:, :, ::-1].tobytes())
    np.testing.assert_array_equal(decode_rgb(bgr), rgb)
    grey = Image(encoding="mono8", width=W, height=H, data=rgb[:, :, 0].tobytes())
    np.testing.assert_array_equal(decode_rgb(grey), np.repeat(rgb[:, :, :1], 3, axis=2))


def test_decode_refuses_garbage_wrong_size_and_wrong_kind():
    with pytest.raises(SchemaError, match="undecodable"):
        decode_rgb(Image(encoding="png", width=W, height=H, data=b"not a png"))
    small = encode_rgb(_rgb()[:10, :10], "png")
    with pytest.raises(SchemaError, match="64x48 png image, got 10x10"):
        decode_rgb(Image(encoding="png", width=W, height=H, data=small.data))
    with pytest.raises(SchemaError, match="colour encoding"):
        decode_rgb(encode_depth(_depth(), "depth_f32_m"))
    with pytest.raises(SchemaError, match="depth encoding"):
        decode_depth_m(encode_rgb(_rgb(), "rgb8"))
    colour_png = encode_rgb(_rgb(), "png")
    with pytest.raises(SchemaError, match="16-bit"):
        decode_depth_m(Image(encoding="png_depth_u16_mm", width=W, height=H, data=colour_png.data))


def test_encode_refuses_wrong_arrays_and_names():
    with pytest.raises(ValueError, match="uint8"):
        encode_rgb(_rgb().astype(np.float32), "png")
    with pytest.raises(ValueError, match="expected one of"):
        encode_rgb(_rgb(), "webp")
    with pytest.raises(ValueError, match="float array"):
        encode_depth(np.zeros((H, W), np.uint16), "depth_f32_m")
    with pytest.raises(ValueError, match="jpeg_quality"):
        encode_rgb(_rgb(), "jpeg", jpeg_quality=0)


def _frame_with(image: Image) -> RgbdFrame:
    return RgbdFrame(header=Header(), camera="c", rgb=image, intrinsics=Intrinsics(fx=1, fy=1, cx=0, cy=0))


@pytest.mark.parametrize("encoding", RGB_ENCODINGS + DEPTH_ENCODINGS)
def test_decoded_arrays_are_writable(encoding):
    if encoding in RGB_ENCODINGS:
        assert decode_rgb(encode_rgb(_rgb(), encoding)).flags.writeable
    else:
        assert decode_depth_m(encode_depth(_depth(), encoding)).flags.writeable
