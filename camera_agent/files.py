"""RGB-D frames from files on disk.

Pairing convention, in one folder:

- ``NAME.png`` / ``NAME.jpg`` / ``NAME.jpeg``: the colour image (8-bit, RGB
  or grey);
- ``NAME_depth.png``: 16-bit single-channel PNG of depth in millimetres
  (0 = no return), or ``NAME_depth.npy``: an (H, W) float array in metres;
- ``NAME_intrinsics.json`` if present, else ``intrinsics.json`` in the folder:
  ``{"fx": .., "fy": .., "cx": .., "cy": ..}`` in pixels (pixel centres at
  integer coordinates), optionally ``"T_world_camera": {"p": [x, y, z],
  "q_wxyz": [w, x, y, z]}`` (MuJoCo camera frame: +y up, looking along −z).

The source is a folder (every colour image in it, sorted by name) or one
colour file. Every pair is read and checked when the source opens, so a bad
file is reported before anything is published; errors name the file. The
files themselves are read by :mod:`shared.image_files`, as ``predict`` reads them.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from camera_agent.errors import SourceError
from shared import image_files
from shared.messages import Intrinsics, Pose

COLOUR_SUFFIXES = (".png", ".jpg", ".jpeg")
DEPTH_TAG = "_depth"
INTRINSICS_FILE = "intrinsics.json"


@dataclass(frozen=True, kw_only=True)
class FileFrame:
    """One pair read from disk: ``rgb`` (H, W, 3) uint8, ``depth_m`` (H, W) float32."""

    name: str
    rgb: np.ndarray
    depth_m: np.ndarray
    intrinsics: Intrinsics
    T_world_camera: Pose


def load_frames(path: str | Path) -> list[FileFrame]:
    """Every pair of a folder, or the one pair of a colour file; raises SourceError."""
    path = Path(path)
    if path.is_dir():
        colour = sorted(p for p in path.iterdir() if _is_colour(p))
        if not colour:
            raise SourceError(f"{path}: no colour images ({', '.join(COLOUR_SUFFIXES)}) besides *{DEPTH_TAG}.* files")
        return [load_pair(p) for p in colour]
    if path.is_file():
        if not _is_colour(path):
            raise SourceError(f"{path}: expected a colour image NAME{'|'.join(COLOUR_SUFFIXES)} or a folder")
        return [load_pair(path)]
    raise SourceError(f"{path}: no such file or folder")


def load_pair(colour_path: Path) -> FileFrame:
    """The colour image, its depth and its intrinsics; raises SourceError naming the file at fault."""
    try:
        rgb = image_files.load_rgb(colour_path)
        depth_path = find_depth(colour_path)
        depth = image_files.load_depth(depth_path)
        image_files.check_same_size(rgb, depth, rgb_path=colour_path.name, depth_path=depth_path)
        intrinsics, pose = image_files.load_camera(find_intrinsics(colour_path))
    except image_files.ImageFileError as exc:
        raise SourceError(str(exc)) from exc
    return FileFrame(name=colour_path.stem, rgb=rgb, depth_m=depth, intrinsics=intrinsics,
                     T_world_camera=pose or Pose())


def find_depth(colour_path: Path) -> Path:
    stem = colour_path.with_name(colour_path.stem + DEPTH_TAG)
    candidates = [stem.with_suffix(".png"), stem.with_suffix(".npy")]
    found = [p for p in candidates if p.is_file()]
    if not found:
        raise SourceError(f"{colour_path}: no depth image; expected {candidates[0].name} (16-bit mm) "
                          f"or {candidates[1].name} (float metres) beside it")
    return found[0]


def find_intrinsics(colour_path: Path) -> Path:
    own = colour_path.with_name(colour_path.stem + "_intrinsics.json")
    shared = colour_path.with_name(INTRINSICS_FILE)
    for candidate in (own, shared):
        if candidate.is_file():
            return candidate
    raise SourceError(f"{colour_path}: no intrinsics; expected {own.name} or {shared.name} beside it "
                      '({"fx": .., "fy": .., "cx": .., "cy": ..})')


def write_pair(folder: Path, name: str, rgb: np.ndarray, depth_m: np.ndarray, *, depth_format: str = "png",
               colour_format: str = "png") -> Path:
    """Write one pair in this convention (depth ``png`` in mm or ``npy`` in m); returns the colour path."""
    folder.mkdir(parents=True, exist_ok=True)
    colour = folder / f"{name}.{colour_format}"
    if not cv2.imwrite(str(colour), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)):
        raise SourceError(f"{colour}: could not write")
    depth_path = folder / f"{name}{DEPTH_TAG}.{depth_format}"
    if depth_format == "npy":
        np.save(depth_path, depth_m.astype(np.float32))
    else:
        mm = np.rint(np.clip(np.nan_to_num(depth_m), 0, 65.535) * 1000).astype(np.uint16)
        if not cv2.imwrite(str(depth_path), mm):
            raise SourceError(f"{depth_path}: could not write")
    return colour


def write_intrinsics(path: Path, intrinsics: Intrinsics, pose: Pose | None = None) -> Path:
    """Write an intrinsics JSON (``intrinsics.json`` or ``NAME_intrinsics.json``) in this convention."""
    spec: dict = {"fx": intrinsics.fx, "fy": intrinsics.fy, "cx": intrinsics.cx, "cy": intrinsics.cy}
    if pose is not None:
        spec["T_world_camera"] = {"p": list(pose.p), "q_wxyz": list(pose.q_wxyz)}
    path.write_text(json.dumps(spec, indent=2))
    return path


def _is_colour(path: Path) -> bool:
    return path.suffix.lower() in COLOUR_SUFFIXES and not path.stem.endswith(DEPTH_TAG) and path.is_file()
