"""Files a loaded MJCF names (meshes, textures, height fields), moved into its spec's assets.

The cell's model travels over the bus as one MJCF string plus its assets
(``SimModel``), so a remote renderer needs no files: every model read from a
file (a user's robot, an object) has its files read into ``spec.assets``
under keys of its own, and its ``meshdir``/``texturedir`` cleared.

Textures larger than ``max_texture_px`` on a side are scaled down on the way
in: scanned objects ship 4096-pixel maps (10 MB) that a 640×480 camera
cannot resolve, and the model is sent to every renderer.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import mujoco
import numpy as np

from shared.errors import ConfigError


def inline_files(spec: mujoco.MjSpec, path: Path, *, key_prefix: str, error: type[ConfigError] = ConfigError,
                 max_texture_px: int = 0) -> None:
    """Read every file ``spec`` names into ``spec.assets`` as ``{key_prefix}{kind}{i}_{name}``.

    ``path`` is the model file (paths are relative to its folder unless the spec
    says otherwise); ``max_texture_px`` > 0 scales larger PNG/JPEG textures down.
    Raises ``error`` naming the file that cannot be read.
    """
    base = Path(spec.modelfiledir or path.parent)
    dirs = {"mesh": spec.meshdir, "texture": spec.texturedir, "hfield": ""}
    assets = dict(spec.assets)
    for kind, elements in (("mesh", spec.meshes), ("texture", spec.textures), ("hfield", spec.hfields)):
        for i, element in enumerate(elements):
            if not element.file:
                continue
            source = base / dirs[kind] / element.file
            key = f"{key_prefix}{kind}{i}_{Path(element.file).name}"
            try:
                data = source.read_bytes()
            except OSError as exc:
                raise error(f"model {path}: cannot read {kind} file {source}: {exc}") from exc
            if kind == "texture" and max_texture_px > 0:
                data = shrink_image(data, max_px=max_texture_px, name=str(source), error=error)
            assets[key] = data
            element.file = key
    spec.meshdir = ""
    spec.texturedir = ""
    spec.assets = assets


def shrink_image(data: bytes, *, max_px: int, name: str, error: type[ConfigError] = ConfigError) -> bytes:
    """``data`` (an encoded image) with its longer side at most ``max_px``, re-encoded as PNG if scaled."""
    image = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise error(f"texture {name}: not a readable image")
    scale = max_px / max(image.shape[:2])
    if scale >= 1.0:
        return data
    small = cv2.resize(image, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    ok, encoded = cv2.imencode(".png", small)
    if not ok:
        raise error(f"texture {name}: cannot re-encode it")
    return encoded.tobytes()
