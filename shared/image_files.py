"""RGB, depth and camera intrinsics read from files: one reader for every
command that takes images from disk (the camera's files source, ``predict``).

- RGB: PNG or JPEG (any format OpenCV decodes), returned as (h, w, 3) uint8
  RGB; grey images become three equal channels, alpha is dropped;
- depth: a 16-bit single-channel PNG in millimetres, or a ``.npy`` float
  array in metres, (h, w) or (h, w, 1); returned as (h, w) float32 metres
  with 0 for "no reading" (0, NaN, ±inf and negative values in the file);
- camera JSON: ``{"fx", "fy", "cx", "cy"}`` in pixels (pixel centres at
  integer coordinates), or ``{"K": 3×3}``; optionally ``"T_world_camera":
  {"p": [x, y, z], "q_wxyz": [w, x, y, z]}`` (MuJoCo camera frame: +y up,
  looking along −z).

Every failure raises :class:`ImageFileError` with one line that starts with
what the file should be and its path, and says what was expected.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np

from shared.errors import ConfigError
from shared.images import depth_m_from_mm, valid_depth_m
from shared.messages import Intrinsics, Pose

INTRINSICS_KEYS = ("fx", "fy", "cx", "cy")


class ImageFileError(ConfigError):
    """An input file is missing, unreadable or not what it should be; the message names it."""


def load_rgb(path: str | Path) -> np.ndarray:
    """(h, w, 3) uint8 RGB from a PNG or JPEG; raises ImageFileError."""
    path = _existing(path, "RGB image")
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise ImageFileError(f"RGB image {path}: unreadable (expected a PNG or JPEG)")
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


def load_depth(path: str | Path) -> np.ndarray:
    """(h, w) float32 metres (0 = no reading) from a 16-bit PNG (mm) or a .npy (m); raises ImageFileError."""
    path = _existing(path, "depth map")
    if path.suffix.lower() == ".npy":
        return _depth_npy(path)
    mm = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if mm is None:
        raise ImageFileError(f"depth map {path}: unreadable (expected a 16-bit PNG in mm or a .npy in m)")
    if mm.dtype != np.uint16 or mm.ndim != 2:
        channels = 1 if mm.ndim == 2 else mm.shape[2]
        raise ImageFileError(f"depth map {path}: expected a single-channel 16-bit PNG in millimetres, "
                             f"got {mm.dtype} with {channels} channel(s)")
    return depth_m_from_mm(mm)


def _depth_npy(path: Path) -> np.ndarray:
    try:
        depth = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError) as exc:
        raise ImageFileError(f"depth map {path}: unreadable .npy array ({exc})") from exc
    if depth.ndim == 3 and depth.shape[2] == 1:
        depth = depth[..., 0]
    if depth.ndim != 2 or not np.issubdtype(depth.dtype, np.floating):
        raise ImageFileError(f"depth map {path}: expected an (h, w) float array in metres, "
                             f"got {depth.shape} {depth.dtype}")
    return valid_depth_m(depth).astype(np.float32)


def load_camera(path: str | Path) -> tuple[Intrinsics, Pose | None]:
    """Intrinsics and, when the file has one, ``T_world_camera``; raises ImageFileError."""
    path = _existing(path, "intrinsics file")
    try:
        spec = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ImageFileError(f"intrinsics file {path}: unreadable JSON ({exc})") from exc
    if not isinstance(spec, dict):
        raise ImageFileError(f"intrinsics file {path}: expected a JSON object, got {type(spec).__name__}")
    values = _from_matrix(spec["K"], path) if "K" in spec and "fx" not in spec else spec
    missing = [k for k in INTRINSICS_KEYS if k not in values]
    if missing:
        raise ImageFileError(f"intrinsics file {path}: missing {', '.join(missing)}; expected a JSON object "
                             'with "fx", "fy", "cx", "cy" (pixels) or "K" (3x3)')
    return _intrinsics(values, path), _pose(spec.get("T_world_camera"), path)


def load_intrinsics(path: str | Path) -> Intrinsics:
    """The intrinsics of a camera JSON (see :func:`load_camera`); raises ImageFileError."""
    return load_camera(path)[0]


def check_same_size(rgb: np.ndarray, depth: np.ndarray, *, rgb_path, depth_path) -> None:
    """Raise ImageFileError unless the depth map has the RGB image's size."""
    if depth.shape != rgb.shape[:2]:
        raise ImageFileError(f"{depth_path}: depth is {depth.shape[1]}x{depth.shape[0]} but {rgb_path} "
                             f"is {rgb.shape[1]}x{rgb.shape[0]}; they must be the same size")


def _intrinsics(values: dict, path: Path) -> Intrinsics:
    try:
        fx, fy, cx, cy = (float(values[k]) for k in INTRINSICS_KEYS)
    except (TypeError, ValueError) as exc:
        raise ImageFileError(f"intrinsics file {path}: fx, fy, cx, cy must be numbers ({exc})") from exc
    if not (all(math.isfinite(x) for x in (fx, fy, cx, cy)) and fx > 0 and fy > 0):
        raise ImageFileError(f"intrinsics file {path}: expected positive focal lengths fx, fy and a finite "
                             f"principal point cx, cy (pixels), got fx={fx:g}, fy={fy:g}, cx={cx:g}, cy={cy:g}")
    return Intrinsics(fx=fx, fy=fy, cx=cx, cy=cy)


def _from_matrix(matrix, path: Path) -> dict:
    try:
        k = np.asarray(matrix, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ImageFileError(f"intrinsics file {path}: K must be a 3x3 matrix of numbers") from exc
    if k.shape != (3, 3):
        raise ImageFileError(f"intrinsics file {path}: K must be 3x3, got shape {k.shape}")
    return {"fx": k[0, 0], "fy": k[1, 1], "cx": k[0, 2], "cy": k[1, 2]}


def _pose(spec, path: Path) -> Pose | None:
    if spec is None:
        return None
    try:
        p, q = tuple(map(float, spec["p"])), tuple(map(float, spec["q_wxyz"]))
        if len(p) != 3 or len(q) != 4:
            raise ValueError(f"p has {len(p)} values, q_wxyz {len(q)}")
        return Pose(p=p, q_wxyz=q)
    except (KeyError, TypeError, ValueError) as exc:
        raise ImageFileError(f'intrinsics file {path}: "T_world_camera" must be {{"p": [x, y, z], '
                             f'"q_wxyz": [w, x, y, z]}} ({type(exc).__name__}: {exc})') from exc


def _existing(path: str | Path, what: str) -> Path:
    path = Path(path)
    if not path.is_file():
        raise ImageFileError(f"{what} {path}: does not exist" + (" (it is a folder)" if path.is_dir() else ""))
    return path
