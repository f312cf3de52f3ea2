"""The part under a grasp point, read from the depth map (refined method only).

The paper's picks say where the part is to within a grid cell; the depth
map says exactly where its surface is. Around the grasp pixel p̄ this module
finds, in a window a few gripper widths across:

- the table: the far depths of the window (a high percentile: the table is
  what most of a window around a hand-sized part shows);
- the *part mask*: pixels at least ``min_height_m`` nearer than the table;
- the *top surface*: the part pixels within ``band_m`` of the depth at the
  grasp point, connected to it (a mug's rim 8 mm above its handle, a
  kettle's lid below its arched handle are not the handle's surface).

What lies between the fingers is :mod:`~reasoner_agent.method.fingers`'.

Axes are in the image (x right, y down), pixels (u, v) with centres at
integer coordinates; depths in metres, 0/NaN holes ignored.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from reasoner_agent.method.depth import valid_mask

TABLE_PERCENTILE = 90.0  # of the window's depths: the table behind the part
ISOTROPY_RATIO = 1.8  # below this ratio of the patch's variances it has no axis (a round cap, a square top)
RUN_GAP_PX = 2  # a run across a part bridges holes this long


@dataclass(frozen=True, kw_only=True)
class SurfaceSettings:
    """Sizes in metres, turned into pixels at the point's depth."""

    window_m: float = 0.12  # half side of the window searched for the table
    axis_radius_m: float = 0.04  # the top surface within this of the point gives the axis
    min_height_m: float = 0.004  # a pixel this much nearer than the table is on a part
    band_m: float = 0.006  # the top surface: depths within this of the point's
    min_part_m: float = 0.0  # > 0: a part patch of less area than this side squared is a speck of noise, not a part


@dataclass(frozen=True, kw_only=True)
class Surface:
    """The masks around a point, in a window whose top-left pixel is ``origin``."""

    origin: tuple[int, int]
    depth: np.ndarray  # the window of the depth map
    part: np.ndarray  # bool: on a part
    top: np.ndarray  # bool: the top surface connected to the point
    point: tuple[float, float]  # the point the masks are about (on the part)
    moved: bool  # the pixel asked about showed no part: ``point`` is the nearest part pixel
    depth_m: float  # its depth
    table_m: float
    px_per_m: float  # at the point's depth


def _window(depth: np.ndarray, pixel, half: int) -> tuple[np.ndarray, tuple[int, int]]:
    h, w = depth.shape
    u, v = int(round(pixel[0])), int(round(pixel[1]))
    u0, v0 = max(u - half, 0), max(v - half, 0)
    return depth[v0:min(v + half + 1, h), u0:min(u + half + 1, w)], (u0, v0)


def window_half_px(*, focal_px: float, z_m: float, settings: SurfaceSettings, margin: float = 1.0) -> int:
    """Half the side of the square window (pixels) the masks are found in, for a surface at ``z_m``;
    ``margin`` > 1 for a caller whose depth estimate may differ from the one the masks use."""
    return max(int(margin * focal_px * settings.window_m / z_m), 4)


def part_mask(depth: np.ndarray, pixel, *, focal_px: float, settings: SurfaceSettings):
    """(window depth, origin, part mask, table depth) around ``pixel``; None without valid depth."""
    h, w = depth.shape
    u, v = min(max(int(round(pixel[0])), 0), w - 1), min(max(int(round(pixel[1])), 0), h - 1)
    ok = valid_mask(depth)
    if not ok.any():
        return None
    z_guess = float(depth[v, u]) if ok[v, u] else float(np.median(depth[ok]))
    win, origin = _window(depth, (u, v), window_half_px(focal_px=focal_px, z_m=z_guess, settings=settings))
    valid = valid_mask(win)
    if valid.sum() < 16:
        return None
    values = win[valid]
    k = int(TABLE_PERCENTILE / 100.0 * (values.size - 1))
    table = float(np.partition(values, k)[k])  # the percentile, without sorting the window
    with np.errstate(invalid="ignore"):
        part = valid & (win < table - settings.min_height_m)
    if settings.min_part_m > 0.0:
        part = _without_specks(part, min_area_px=(settings.min_part_m * focal_px / z_guess) ** 2)
    return win, origin, part, table


def _without_specks(part: np.ndarray, *, min_area_px: float) -> np.ndarray:
    """``part`` less its 8-connected patches smaller than ``min_area_px``."""
    count, labels, stats, _ = cv2.connectedComponentsWithStats(part.astype(np.uint8), connectivity=8)
    keep = stats[:, cv2.CC_STAT_AREA] >= min_area_px
    keep[0] = False  # the background label
    return keep[labels] if count > 1 else part


def surface_at(depth: np.ndarray, pixel, *, focal_px: float, settings: SurfaceSettings) -> Surface | None:
    """The masks about ``pixel``, or about the nearest part pixel when it is off
    the part; None when the window shows no part at all (or no depth)."""
    found = part_mask(depth, pixel, focal_px=focal_px, settings=settings)
    if found is None:
        return None
    win, (u0, v0), part, table = found
    if not part.any():
        return None
    iu, iv = int(round(pixel[0])) - u0, int(round(pixel[1])) - v0
    moved = not part[iv, iu]
    if moved:  # the nearest part pixel
        rows, cols = np.nonzero(part)
        k = int(np.argmin((cols - iu) ** 2 + (rows - iv) ** 2))
        iu, iv = int(cols[k]), int(rows[k])
    z = float(win[iv, iu])
    with np.errstate(invalid="ignore"):
        band = part & (np.abs(win - z) <= settings.band_m)
    _, labels = cv2.connectedComponents(band.astype(np.uint8), connectivity=8)
    top = labels == labels[iv, iu]
    return Surface(origin=(u0, v0), depth=win, part=part, top=top, point=(float(u0 + iu), float(v0 + iv)),
                   moved=moved, depth_m=z, table_m=table, px_per_m=focal_px / z)


def top_axis(surface: Surface, *, radius_m: float) -> float | None:
    """The principal axis (rad, [−π/2, π/2)) of the top surface within
    ``radius_m`` of the point; None when it is about as wide as long."""
    r = int(radius_m * surface.px_per_m) + 1
    cu, cv = int(round(surface.point[0])) - surface.origin[0], int(round(surface.point[1])) - surface.origin[1]
    v0, u0 = max(cv - r, 0), max(cu - r, 0)
    rows, cols = np.nonzero(surface.top[v0:cv + r + 1, u0:cu + r + 1])
    du = (cols + u0 - cu).astype(np.float64)
    dv = (rows + v0 - cv).astype(np.float64)
    near = du**2 + dv**2 <= r * r
    if near.sum() < 8:
        return None
    du, dv = du[near] - du[near].mean(), dv[near] - dv[near].mean()
    cov = np.array([[du @ du, du @ dv], [du @ dv, dv @ dv]])
    values, vectors = np.linalg.eigh(cov)
    if values[1] < ISOTROPY_RATIO * max(values[0], 1e-9):
        return None
    vx, vy = vectors[:, 1]
    angle = (math.atan2(vy, vx) + math.pi / 2) % math.pi - math.pi / 2
    return -math.pi / 2 if angle >= math.pi / 2 else angle


def run_along(mask: np.ndarray, origin: tuple[int, int], point, angle_rad: float) -> tuple[float, float]:
    """(t_lo, t_hi) in pixels: the stretch of ``mask`` through ``point`` along
    direction ``angle_rad`` (t_lo ≤ 0 ≤ t_hi), holes up to RUN_GAP_PX bridged."""
    h, w = mask.shape
    t = np.arange(1, h + w, dtype=np.float64)
    ends = []
    for d in (-t, t):  # the samples one pixel apart on either side of the point
        u = np.rint(point[0] + d * math.cos(angle_rad)).astype(np.int64) - origin[0]
        v = np.rint(point[1] + d * math.sin(angle_rad)).astype(np.int64) - origin[1]
        inside = (u >= 0) & (u < w) & (v >= 0) & (v < h)
        n = int(np.argmin(inside)) if not inside.all() else len(t)  # samples up to the window's edge
        hits = mask[v[:n], u[:n]]
        # The run ends before the first stretch of more than RUN_GAP_PX misses.
        misses = np.convolve(~hits, np.ones(RUN_GAP_PX + 1, int), "valid") == RUN_GAP_PX + 1
        stop = int(np.argmax(misses)) if misses.any() else n
        on = np.flatnonzero(hits[:stop])
        ends.append(float(d[on[-1]]) if on.size else 0.0)
    return ends[0], ends[1]
