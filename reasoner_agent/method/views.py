"""Views of the image a GRP sees: the full frame, a crop, a rotation.

A view is one affine map from original pixels to view pixels,
p_view = s·R(−α)·(p − c) + (W_v − 1, H_v − 1)/2, with pixel centres at integer
coordinates (the convention of ``cv2.warpAffine``): a region of the original
centred at c, turned by −α (to align a tilted part with the grid) and scaled
by s. Grid cells are cut in view pixels and their corners mapped back
through the inverse, so every cell is a polygon in the original image.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True, kw_only=True)
class Region:
    """An axis-aligned rectangle of the original image: centre (u, v), size (px)."""

    cu: float
    cv: float
    width: float
    height: float

    @classmethod
    def full(cls, width: int, height: int) -> "Region":
        return cls(cu=(width - 1) / 2.0, cv=(height - 1) / 2.0, width=float(width), height=float(height))

    @property
    def diagonal(self) -> float:
        return math.hypot(self.width, self.height)

    def corners(self) -> np.ndarray:
        hw, hh = self.width / 2.0, self.height / 2.0
        return np.array([(self.cu - hw, self.cv - hh), (self.cu + hw, self.cv - hh),
                         (self.cu + hw, self.cv + hh), (self.cu - hw, self.cv + hh)])


@dataclass(frozen=True, kw_only=True)
class ViewSpec:
    """``view_from_original`` (2, 3) and the view's size in pixels."""

    view_from_original: np.ndarray
    width: int
    height: int
    angle_rad: float = 0.0

    @property
    def original_from_view(self) -> np.ndarray:
        return cv2.invertAffineTransform(self.view_from_original)

    @property
    def is_identity(self) -> bool:
        return bool(np.array_equal(self.view_from_original, np.array([[1.0, 0, 0], [0, 1.0, 0]])))


def identity_view(width: int, height: int) -> ViewSpec:
    """The full original image as it is."""
    return ViewSpec(view_from_original=np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]), width=width, height=height)


def make_view(region: Region, *, angle_rad: float = 0.0, target_side: float, max_zoom: float) -> ViewSpec:
    """A view of ``region`` turned by −``angle_rad``; the view holds the whole
    turned region, its longer side scaled to ``target_side`` (at most ×max_zoom)."""
    c, s_ = math.cos(angle_rad), math.sin(angle_rad)
    rot = np.array([[c, s_], [-s_, c]])  # R(−α): (cos α, sin α) ↦ (1, 0)
    turned_w = abs(region.width * c) + abs(region.height * s_)
    turned_h = abs(region.width * s_) + abs(region.height * c)
    scale = min(max_zoom, target_side / max(turned_w, turned_h))
    # Rounded up so the view holds the whole region.
    width = max(1, math.ceil(turned_w * scale - 1e-6))
    height = max(1, math.ceil(turned_h * scale - 1e-6))
    linear = scale * rot
    offset = np.array([(width - 1) / 2.0, (height - 1) / 2.0]) - linear @ np.array([region.cu, region.cv])
    return ViewSpec(view_from_original=np.hstack([linear, offset[:, None]]), width=width, height=height,
                    angle_rad=angle_rad)


def warp(image: np.ndarray, spec: ViewSpec, *, nearest: bool = False) -> np.ndarray:
    """The view's pixels; outside the original is 0 (black, or a depth hole)."""
    if spec.is_identity and image.shape[:2] == (spec.height, spec.width):
        return image
    flags = cv2.INTER_NEAREST if nearest else cv2.INTER_LINEAR
    return cv2.warpAffine(image, spec.view_from_original, (spec.width, spec.height), flags=flags,
                          borderMode=cv2.BORDER_CONSTANT, borderValue=0)


def grid_lines(length: int, count: int) -> np.ndarray:
    """Cell boundaries along one side of a view: count + 1 values from −0.5 to length − 0.5."""
    return -0.5 + np.arange(count + 1) * (length / count)


def cells_in_original(spec: ViewSpec, cols: int, rows: int) -> np.ndarray:
    """(cols·rows, 4, 2) corners of every cell in original pixels, row-major
    (cell = row·cols + col, 0 top-left), corners clockwise on screen from top-left."""
    xs, ys = grid_lines(spec.width, cols), grid_lines(spec.height, rows)
    x0, y0 = np.meshgrid(xs[:-1], ys[:-1])
    x1, y1 = np.meshgrid(xs[1:], ys[1:])
    corners = np.stack([np.stack([x0, y0], -1), np.stack([x1, y0], -1),
                        np.stack([x1, y1], -1), np.stack([x0, y1], -1)], axis=2).reshape(-1, 4, 2)
    back = spec.original_from_view
    return corners @ back[:, :2].T + back[:, 2]
