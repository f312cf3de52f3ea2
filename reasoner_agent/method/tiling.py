"""Γ_{u×v}: the labelled grid an LMM sees.

Vision models read drawn grids poorly when they must count rows and columns,
so the number of every cell is written inside it: white digits with a black
outline (legible on any background), lines thin and semi-transparent (a
light and a dark line side by side, half blended, so they show on white and
on black without hiding the object). The layer of a (size, grid) is drawn
once and cached (line positions, label masks); drawing a view is then a
copy, a few line blends and two masked copies.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import cv2
import numpy as np

from reasoner_agent.method.views import grid_lines

FONT = cv2.FONT_HERSHEY_SIMPLEX
LABEL_CACHE_SIZE = 64


@dataclass(frozen=True)
class GridLayer:
    """A (size, grid)'s drawing: line positions and label masks (h, w) uint8."""

    light: np.ndarray  # columns of the light vertical lines
    dark: np.ndarray
    light_rows: np.ndarray
    dark_rows: np.ndarray
    outline: np.ndarray  # 255 where the black outline goes
    text: np.ndarray  # 255 where the white digits go


@functools.lru_cache(maxsize=LABEL_CACHE_SIZE)
def grid_layer(width: int, height: int, cols: int, rows: int) -> GridLayer:
    """The drawing of a ``cols`` × ``rows`` grid on a ``width`` × ``height`` view."""
    xs = [int(round(x + 0.5)) for x in grid_lines(width, cols)[1:-1]]
    ys = [int(round(y + 0.5)) for y in grid_lines(height, rows)[1:-1]]
    text = np.zeros((height, width), np.uint8)
    cell_w, cell_h = width / cols, height / rows
    scale = float(np.clip(min(cell_w, cell_h) / 60.0, 0.35, 1.6))
    thickness = 1 if scale < 0.7 else 2
    for cell in range(cols * rows):
        label = str(cell)
        (tw, th), _ = cv2.getTextSize(label, FONT, scale, thickness)
        row, col = divmod(cell, cols)
        org = (int((col + 0.5) * cell_w - tw / 2), int((row + 0.5) * cell_h + th / 2))
        cv2.putText(text, label, org, FONT, scale, 255, thickness, cv2.LINE_AA)
    text = np.where(text > 127, 255, 0).astype(np.uint8)
    # The outline is the text grown by a disc (putText's thickness does not grow every font).
    radius = 2 if scale < 0.7 else 3
    disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))
    return GridLayer(light=np.array([max(x - 1, 0) for x in xs], dtype=np.intp),
                     dark=np.array([min(x, width - 1) for x in xs], dtype=np.intp),
                     light_rows=np.array([max(y - 1, 0) for y in ys], dtype=np.intp),
                     dark_rows=np.array([min(y, height - 1) for y in ys], dtype=np.intp),
                     outline=cv2.dilate(text, disc), text=text)


def draw_grid(raw: np.ndarray, cols: int, rows: int) -> np.ndarray:
    """A copy of ``raw`` (h, w, 3) uint8 with the labelled ``cols`` × ``rows`` grid."""
    height, width = raw.shape[:2]
    layer = grid_layer(width, height, cols, rows)
    image = np.array(raw, dtype=np.uint8, order="C", copy=True)
    image[:, layer.light] = (image[:, layer.light] >> 1) + 128
    image[:, layer.dark] >>= 1
    image[layer.light_rows] = (image[layer.light_rows] >> 1) + 128
    image[layer.dark_rows] >>= 1
    cv2.copyTo(_constant(height, width, 0), layer.outline, image)
    cv2.copyTo(_constant(height, width, 255), layer.text, image)
    return image


@functools.lru_cache(maxsize=8)
def _constant(height: int, width: int, value: int) -> np.ndarray:
    image = np.full((height, width, 3), value, np.uint8)
    image.flags.writeable = False
    return image
