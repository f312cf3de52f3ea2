"""Object files written for tests: a textured block as an OBJ (with its .mtl and PNG), and as an
MJCF in the LIBERO layout (a body named ``object``, a visual mesh with a texture, a collision box)
with a grasp annotation file beside it."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

HALF = (0.025, 0.02, 0.02)  # the block's half-sizes (m), centred on the file's origin
ORANGE_BGR, GREEN_BGR = (0, 120, 255), (40, 200, 40)


def write_texture(path: Path) -> None:
    """A 64x64 orange and green checker: colours the plain table never shows."""
    tile = (np.indices((64, 64)).sum(axis=0) // 16) % 2
    image = np.where(tile[..., None] == 0, ORANGE_BGR, GREEN_BGR).astype(np.uint8)
    cv2.imwrite(str(path), image)


def write_block_obj(path: Path, *, texture: str | None = None) -> Path:
    """A box of :data:`HALF` with texture coordinates; ``texture`` adds an .mtl naming it (``map_Kd``)."""
    hx, hy, hz = HALF
    lines = [f"mtllib {path.stem}.mtl", "usemtl block"] if texture else []
    lines += ["vt 0 0", "vt 1 0", "vt 1 1", "vt 0 1"]
    n = 0
    for axis in range(3):
        for sign in (-1.0, 1.0):
            u, v = [a for a in range(3) if a != axis]
            corners = [(-1, -1), (1, -1), (1, 1), (-1, 1)]
            if sign < 0:
                corners = corners[::-1]
            for cu, cv in corners:
                p = [0.0, 0.0, 0.0]
                p[axis], p[u], p[v] = sign * HALF[axis], cu * HALF[u], cv * HALF[v]
                if axis == 1:  # keep faces wound outwards: y's neighbours (x, z) are a left-handed pair
                    p[u], p[v] = cv * HALF[u], cu * HALF[v]
                lines.append(f"v {p[0]:.4f} {p[1]:.4f} {p[2]:.4f}")
            lines.append(f"f {n + 1}/1 {n + 2}/2 {n + 3}/3 {n + 4}/4")
            n += 4
    path.write_text("\n".join(lines) + "\n")
    if texture:
        path.with_suffix(".mtl").write_text(f"newmtl block\nKd 1 1 1\nmap_Kd {texture}\n")
    return path


def write_block_mjcf(folder: Path, *, annotate: bool = True) -> Path:
    """``folder/block.xml`` (LIBERO's layout, the suites' stiff contact) with its files; returns its path."""
    (folder / "visual").mkdir(parents=True, exist_ok=True)
    write_texture(folder / "block.png")
    write_block_obj(folder / "visual" / "block_vis.obj")
    hx, hy, hz = HALF
    xml = f"""<mujoco model="block">
  <asset>
    <texture file="block.png" name="tex-block" type="2d"/>
    <material name="block" texture="tex-block" reflectance="0.5"/>
    <mesh file="visual/block_vis.obj" name="block_vis"/>
  </asset>
  <worldbody>
    <body>
      <body name="object" pos="0 -0.1 0">
        <geom type="mesh" mesh="block_vis" material="block" contype="0" conaffinity="0" group="1" density="100"/>
        <geom type="box" size="{hx} {hy} {hz}" group="0" density="100" solref="0.001 1" rgba="0.8 0.8 0.8 0.3"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""
    path = folder / "block.xml"
    path.write_text(xml)
    if annotate:
        (folder / "block.grasps.json").write_text(json.dumps({
            "description": "a textured wooden block", "grasps": [
                {"label": "body", "center": [0.0, 0.0, 0.0], "axis": [1.0, 0.0, 0.0], "width_m": 2 * hy}]}))
    return path


def write_block_mesh(folder: Path) -> Path:
    """``folder/block.obj`` with its .mtl and texture; no annotations."""
    folder.mkdir(parents=True, exist_ok=True)
    write_texture(folder / "block.png")
    return write_block_obj(folder / "block.obj", texture="block.png")
