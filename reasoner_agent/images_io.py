"""Reading the inputs of ``oracle-grasp predict`` from files.

- RGB: PNG or JPEG (any format OpenCV reads), returned as (h, w, 3) uint8 RGB;
- depth: a 16-bit PNG in millimetres (0 = no reading) or a ``.npy`` float
  array in metres (0 or NaN = no reading), returned as (h, w) float32 metres;
- intrinsics: a JSON object with ``fx``, ``fy``, ``cx``, ``cy`` (pixels), or
  with ``K``, a 3×3 camera matrix.

Every failure raises :class:`InputError` with one line that names the file
and what was expected.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from shared.errors import ConfigError
from shared.messages import Intrinsics


class InputError(ConfigError):
    """An input file is missing, unreadable or not what it should be."""


def load_rgb(path: str | Path) -> np.ndarray:
    """(h, w, 3) uint8 RGB; grey images become three equal channels, alpha is dropped."""
    path = _existing(path, "RGB image")
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise InputError(f"RGB image {path} could not be decoded (expected a PNG or JPEG)")
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


def load_depth(path: str | Path) -> np.ndarray:
    """(h, w) float32 metres from a 16-bit PNG (mm) or a .npy array (m)."""
    path = _existing(path, "depth map")
    if path.suffix.lower() == ".npy":
        return _depth_npy(path)
    depth = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if depth is None:
        raise InputError(f"depth map {path} could not be decoded (expected a 16-bit PNG in mm or a .npy in m)")
    if depth.dtype != np.uint16 or depth.ndim != 2:
        raise InputError(f"depth map {path}: expected a single-channel 16-bit PNG in millimetres, "
                         f"got {depth.dtype} with {1 if depth.ndim == 2 else depth.shape[2]} channel(s)")
    return depth.astype(np.float32) / 1000.0


def _depth_npy(path: Path) -> np.ndarray:
    try:
        depth = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as exc:
        raise InputError(f"depth map {path} is not a readable .npy array: {exc}") from exc
    if depth.ndim == 3 and depth.shape[2] == 1:
        depth = depth[..., 0]
    if depth.ndim != 2 or not np.issubdtype(depth.dtype, np.floating):
        raise InputError(f"depth map {path}: expected a (h, w) float array in metres, got {depth.shape} {depth.dtype}")
    return depth.astype(np.float32, copy=False)


def load_intrinsics(path: str | Path) -> Intrinsics:
    """Pinhole intrinsics from JSON ``{"fx", "fy", "cx", "cy"}`` or ``{"K": 3×3}``."""
    path = _existing(path, "intrinsics file")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"intrinsics file {path} is not readable JSON: {exc}") from exc
    if isinstance(data, dict) and "K" in data and "fx" not in data:
        data = _from_matrix(data["K"], path)
    if not isinstance(data, dict) or not all(k in data for k in ("fx", "fy", "cx", "cy")):
        raise InputError(f"intrinsics file {path}: expected a JSON object with fx, fy, cx, cy (pixels) or K (3x3)")
    try:
        return Intrinsics(**{k: float(data[k]) for k in ("fx", "fy", "cx", "cy")})
    except (TypeError, ValueError) as exc:
        raise InputError(f"intrinsics file {path}: {exc}") from exc


def _from_matrix(matrix, path: Path) -> dict:
    try:
        k = np.asarray(matrix, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"intrinsics file {path}: K must be a 3x3 matrix of numbers") from exc
    if k.shape != (3, 3):
        raise InputError(f"intrinsics file {path}: K must be 3x3, got shape {k.shape}")
    return {"fx": k[0, 0], "fy": k[1, 1], "cx": k[0, 2], "cy": k[1, 2]}


def check_same_size(rgb: np.ndarray, depth: np.ndarray, *, rgb_path, depth_path) -> None:
    """Raise InputError unless the depth map has the RGB image's size."""
    if depth.shape != rgb.shape[:2]:
        raise InputError(f"depth map {depth_path} is {depth.shape[1]}x{depth.shape[0]} but RGB image {rgb_path} "
                         f"is {rgb.shape[1]}x{rgb.shape[0]}; they must be the same size")


def _existing(path: str | Path, what: str) -> Path:
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{what} {path} does not exist")
    return path
