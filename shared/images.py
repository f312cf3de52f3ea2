"""Image payloads to and from numpy arrays, for every agent.

Colour arrays are ``(H, W, 3)`` uint8 in RGB order. Depth arrays are
``(H, W)`` float32 metric z-depth in metres along the camera's optical
axis; ``0`` marks a pixel without a depth return (background, sensor hole).

Encodings (the ``Image.encoding`` names of :mod:`shared.messages`):

=====================  =======================================================
``rgb8``               raw RGB, 3 bytes per pixel
``bgr8`` / ``mono8``   raw, decoded to RGB (``mono8`` is replicated)
``jpeg`` / ``png``     compressed colour (``png`` may also be 8-bit grey)
``depth_f32_m``        raw float32 metres (little-endian), lossless
``depth_u16_mm``       raw uint16 millimetres, 1 mm steps up to 65.535 m
``png_depth_u16_mm``   16-bit PNG of the same millimetres, lossless over u16
=====================  =======================================================

Decoding a payload that does not match its own description (size, encoding,
undecodable bytes) raises :class:`~shared.errors.SchemaError` for the schema
``oracle.Image``, so an agent drops it like any other malformed sample.
Encoding a wrongly shaped array raises ``ValueError``.
"""

from __future__ import annotations

import cv2
import numpy as np

from shared.errors import SchemaError
from shared.messages import Image

RGB_ENCODINGS = ("rgb8", "png", "jpeg")
COLOUR_DECODINGS = ("rgb8", "bgr8", "mono8", "jpeg", "png")
DEPTH_ENCODINGS = ("depth_f32_m", "depth_u16_mm", "png_depth_u16_mm")
DEFAULT_JPEG_QUALITY = 90
# zlib level 1: at 640x480 it is several times faster than OpenCV's default 3
# for a few percent more bytes (bench/bench_camera.py).
DEFAULT_PNG_LEVEL = 1
MAX_DEPTH_U16_M = 65.535
_SCHEMA = "oracle.Image"


# --------------------------------------------------------------------------- encode


def encode_rgb(rgb: np.ndarray, encoding: str = "rgb8", *, jpeg_quality: int = DEFAULT_JPEG_QUALITY,
               png_level: int = DEFAULT_PNG_LEVEL) -> Image:
    """An ``(H, W, 3)`` uint8 RGB array as an :class:`Image` (``rgb8``, ``png`` or ``jpeg``)."""
    if encoding not in RGB_ENCODINGS:
        raise ValueError(f"RGB encoding {encoding!r}: expected one of {list(RGB_ENCODINGS)}")
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ValueError(f"RGB image: expected an (H, W, 3) uint8 array, got {rgb.shape} {rgb.dtype}")
    h, w = rgb.shape[:2]
    if encoding == "rgb8":
        return Image(encoding="rgb8", width=w, height=h, data=np.ascontiguousarray(rgb).tobytes())
    bgr = cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)
    if encoding == "jpeg":
        _check_range("jpeg_quality", jpeg_quality, 1, 100)
        data = _imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)])
    else:
        _check_range("png_level", png_level, 0, 9)
        data = _imencode(".png", bgr, [cv2.IMWRITE_PNG_COMPRESSION, int(png_level)])
    return Image(encoding=encoding, width=w, height=h, data=data)


def encode_depth(depth_m: np.ndarray, encoding: str = "depth_f32_m", *, png_level: int = DEFAULT_PNG_LEVEL) -> Image:
    """An ``(H, W)`` depth array in metres as an :class:`Image`.

    Non-finite and non-positive depths become 0 (no return). The millimetre
    encodings round to 1 mm and clip at 65.535 m.
    """
    if encoding not in DEPTH_ENCODINGS:
        raise ValueError(f"depth encoding {encoding!r}: expected one of {list(DEPTH_ENCODINGS)}")
    if depth_m.ndim != 2 or not np.issubdtype(depth_m.dtype, np.floating):
        raise ValueError(f"depth image: expected an (H, W) float array in metres, got {depth_m.shape} {depth_m.dtype}")
    h, w = depth_m.shape
    clean = valid_depth_m(depth_m)
    if encoding == "depth_f32_m":
        return Image(encoding=encoding, width=w, height=h, data=clean.astype("<f4").tobytes())
    mm = np.rint(np.minimum(clean, MAX_DEPTH_U16_M) * 1000.0).astype(np.uint16)
    if encoding == "depth_u16_mm":
        return Image(encoding=encoding, width=w, height=h, data=mm.astype("<u2").tobytes())
    _check_range("png_level", png_level, 0, 9)
    data = _imencode(".png", mm, [cv2.IMWRITE_PNG_COMPRESSION, int(png_level)])
    return Image(encoding=encoding, width=w, height=h, data=data)


# --------------------------------------------------------------------------- decode


def decode_rgb(image: Image) -> np.ndarray:
    """The ``(H, W, 3)`` uint8 RGB array of a colour :class:`Image` (a writable array of its own).

    Raises SchemaError when the encoding is not a colour one or the bytes do
    not decode to the stated size.
    """
    enc = image.encoding
    if enc in ("rgb8", "bgr8", "mono8"):
        channels = 1 if enc == "mono8" else 3
        arr = np.frombuffer(image.data, np.uint8).reshape(image.height, image.width, channels)
        if enc == "bgr8":
            return cv2.cvtColor(arr, cv2.COLOR_BGR2RGB)
        return np.repeat(arr, 3, axis=2) if enc == "mono8" else arr.copy()  # writable, like every other path
    if enc not in ("jpeg", "png"):
        raise SchemaError(_SCHEMA, "encoding", f"a colour encoding {list(COLOUR_DECODINGS)}", repr(enc))
    arr = _imdecode(image, cv2.IMREAD_COLOR)
    return cv2.cvtColor(arr, cv2.COLOR_BGR2RGB)


def decode_depth_m(image: Image) -> np.ndarray:
    """The ``(H, W)`` float32 depth in metres of a depth :class:`Image` (0 = no return; a writable array).

    Raises SchemaError when the encoding is not a depth one or the bytes do
    not decode to the stated size and type.
    """
    enc = image.encoding
    if enc == "depth_f32_m":
        return np.frombuffer(image.data, "<f4").reshape(image.height, image.width).astype(np.float32)
    if enc == "depth_u16_mm":
        mm = np.frombuffer(image.data, "<u2").reshape(image.height, image.width)
    elif enc == "png_depth_u16_mm":
        mm = _imdecode(image, cv2.IMREAD_UNCHANGED)
        if mm.dtype != np.uint16 or mm.ndim != 2:
            raise SchemaError(_SCHEMA, "data", "a single-channel 16-bit PNG", f"{mm.dtype} with shape {mm.shape}")
    else:
        raise SchemaError(_SCHEMA, "encoding", f"a depth encoding {list(DEPTH_ENCODINGS)}", repr(enc))
    return depth_m_from_mm(mm)


# --------------------------------------------------------------------------- helpers


def valid_depth_m(depth_m: np.ndarray) -> np.ndarray:
    """``depth_m`` with every depth that is no reading (NaN, ±inf, ≤ 0) set to 0, in its own dtype."""
    return np.where(np.isfinite(depth_m) & (depth_m > 0), depth_m, 0.0)


def depth_m_from_mm(mm: np.ndarray) -> np.ndarray:
    """uint16 millimetres (0 = no reading) as float32 metres."""
    return mm.astype(np.float32) * np.float32(0.001)


def _imencode(ext: str, arr: np.ndarray, params: list[int]) -> bytes:
    ok, buf = cv2.imencode(ext, arr, params)
    if not ok:
        raise ValueError(f"OpenCV could not encode a {arr.shape} {arr.dtype} image as {ext}")
    return buf.tobytes()


_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
# JPEG start-of-frame markers (baseline, progressive, lossless, ...): they carry the size.
_JPEG_SOF = frozenset((0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD, 0xCE, 0xCF))


def compressed_size(data: bytes) -> tuple[int, int] | None:
    """(width, height) from a PNG's IHDR or a JPEG's start-of-frame, read without decoding; None if neither."""
    if data[:8] == _PNG_SIGNATURE and data[12:16] == b"IHDR" and len(data) >= 24:
        return int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
    if data[:2] != b"\xff\xd8":
        return None
    i = 2
    while i + 9 <= len(data):
        if data[i] != 0xFF:
            return None
        marker = data[i + 1]
        if marker == 0xFF:  # fill byte
            i += 1
            continue
        if marker in _JPEG_SOF:
            return int.from_bytes(data[i + 7:i + 9], "big"), int.from_bytes(data[i + 5:i + 7], "big")
        if marker == 0x01 or 0xD0 <= marker <= 0xD8:  # markers without a length
            i += 2
            continue
        i += 2 + int.from_bytes(data[i + 2:i + 4], "big")
    return None


def _imdecode(image: Image, flags: int) -> np.ndarray:
    # The size is checked before decoding: a 136 kB PNG that declares a huge image in its own header
    # once cost 800 MB per decode although the message said 640x480.
    size = compressed_size(image.data)
    if size != (image.width, image.height):
        got = "undecodable bytes (no PNG/JPEG header)" if size is None else f"{size[0]}x{size[1]} in its header"
        raise SchemaError(_SCHEMA, "data", f"a {image.width}x{image.height} {image.encoding} image", got)
    arr = cv2.imdecode(np.frombuffer(image.data, np.uint8), flags)
    if arr is None:
        raise SchemaError(_SCHEMA, "data", f"decodable {image.encoding} bytes", f"{len(image.data)} undecodable bytes")
    if arr.shape[:2] != (image.height, image.width):
        got = f"{arr.shape[1]}x{arr.shape[0]}"
        raise SchemaError(_SCHEMA, "data", f"a {image.width}x{image.height} {image.encoding} image", got)
    return arr


def _check_range(name: str, value: int, low: int, high: int) -> None:
    if not low <= int(value) <= high:
        raise ValueError(f"{name} {value}: expected an integer in {low}..{high}")
