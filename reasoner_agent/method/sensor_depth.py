"""A real sensor's depth map made fit for the refined method's depth steps (its ``depth_filter`` switch).

An active stereo camera's depth has noise that grows with the square of
the distance (a few millimetres at a metre), holes where the matcher gives
up (beside depth edges, on dark and shiny surfaces) and no value at all in
them (0). The paper's depth refinement takes the single least depth over
its clearance circles: over a few thousand noisy pixels that minimum lies
three to four noise widths in front of the surface, at a pixel the noise
chose. The part mask of :mod:`~reasoner_agent.method.surface` (pixels a few
millimetres above the table) sees the same noise as parts.

:func:`filtered` replaces every pixel of the region the depth steps read by
the median of the valid depths (0, NaN and ±inf are holes) in the
``(2·radius_px + 1)²`` square about it: the noise shrinks by about the
square root of the valid count (49 pixels: to a fifth), a step edge stays
where it is (the median sides with the majority), and a hole with enough
measured neighbours takes their depth. A pixel with fewer than
``min_valid`` measured neighbours stays a hole. The median would also round
off the rims of parts thinner than the square (a mug's handle), which costs
on a depth map without noise: where the noise (:func:`noise_m`) is under a
millimetre (a perfect render; a sensor's 1 mm steps alone are
0.3 mm), the measured pixels keep their values and only holes are filled,
and a quiet map without holes is not touched at all.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from reasoner_agent.method.depth import valid_mask


def filtered(depth: np.ndarray, pixel: tuple[float, float], *, half_px: int, radius_px: int = 3,
             min_valid: int = 6, quiet_m: float = 0.001) -> np.ndarray:
    """``depth`` (metres) whose square of half side ``half_px`` about
    ``pixel`` is median-filtered over valid pixels (0 where fewer than
    ``min_valid`` of a pixel's neighbours are valid); the rest is as given.
    When the square's noise is under ``quiet_m``, its measured pixels keep
    their values and only its holes are filled (no holes: ``depth`` itself)."""
    h, w = depth.shape
    u = min(max(int(round(pixel[0])), 0), w - 1)
    v = min(max(int(round(pixel[1])), 0), h - 1)
    box = (max(u - half_px, 0), min(u + half_px + 1, w), max(v - half_px, 0), min(v + half_px + 1, h))
    return _filtered_box(depth, box, radius_px=radius_px, min_valid=min_valid, quiet_m=quiet_m)


def filtered_map(depth: np.ndarray, *, radius_px: int = 3, min_valid: int = 6, quiet_m: float = 0.001) -> np.ndarray:
    """The whole of ``depth`` filtered as :func:`filtered` filters a square."""
    h, w = depth.shape
    return _filtered_box(depth, (0, w, 0, h), radius_px=radius_px, min_valid=min_valid, quiet_m=quiet_m)


def _filtered_box(depth: np.ndarray, box: tuple[int, int, int, int], *, radius_px: int, min_valid: int,
                  quiet_m: float) -> np.ndarray:
    u0, u1, v0, v1 = box
    raw = np.asarray(depth[v0:v1, u0:u1], dtype=np.float32)
    ok = valid_mask(raw)
    quiet = noise_m(raw, ok) < quiet_m
    if quiet and ok.all():
        return depth
    # A quiet map keeps what it measured: only its holes need a median (a few percent of the square's pixels,
    # where sorting every pixel's neighbours cost ~25 ms a grasp).
    median = median_valid(depth, box, radius_px=radius_px, min_valid=min_valid, at=~ok if quiet else None)
    out = np.array(depth, dtype=np.float32, copy=True)
    out[v0:v1, u0:u1] = np.where(ok, raw, median) if quiet else median
    return out


def noise_m(depth: np.ndarray, valid: np.ndarray) -> float:
    """The depth noise's standard deviation (m), from second differences of
    three measured pixels in a row: they cancel a sloping surface, and for
    independent noise of σ they spread σ·√6; their median absolute value
    (× 1.4826) ignores the few that straddle an edge. 0 when none."""
    both = valid[:, 2:] & valid[:, 1:-1] & valid[:, :-2]
    if not both.any():
        return 0.0
    second = (depth[:, 2:] - 2.0 * depth[:, 1:-1] + depth[:, :-2])[both]
    return 1.4826 * float(np.median(np.abs(second))) / math.sqrt(6.0)


def median_valid(depth: np.ndarray, box: tuple[int, int, int, int], *, radius_px: int, min_valid: int,
                 at: np.ndarray | None = None) -> np.ndarray:
    """The median of the valid depths about each pixel of ``box`` (u0, u1, v0, v1), 0 where too few are valid;
    with ``at`` (a mask of the box's shape), about those pixels only (0 elsewhere)."""
    u0, u1, v0, v1 = box
    h, w = depth.shape
    r = radius_px
    # The box grown by r on each side, the image's outside counted as holes.
    grown = np.full((v1 - v0 + 2 * r, u1 - u0 + 2 * r), np.nan, np.float32)
    gu0, gv0 = max(u0 - r, 0), max(v0 - r, 0)
    src = depth[gv0:min(v1 + r, h), gu0:min(u1 + r, w)]
    grown[gv0 - (v0 - r):gv0 - (v0 - r) + src.shape[0], gu0 - (u0 - r):gu0 - (u0 - r) + src.shape[1]] = \
        np.where(valid_mask(src), src, np.nan)
    windows = sliding_window_view(grown, (2 * r + 1, 2 * r + 1))
    if at is None:
        return _medians(windows.reshape(v1 - v0, u1 - u0, -1), min_valid)
    out = np.zeros((v1 - v0, u1 - u0), np.float32)
    out[at] = _medians(windows[at].reshape(int(np.count_nonzero(at)), -1), min_valid)
    return out


def _medians(windows: np.ndarray, min_valid: int) -> np.ndarray:
    """The median of each window's valid depths along its last axis (NaN = a hole), 0 where too few."""
    ordered = np.sort(windows, axis=-1)  # NaN (holes) sort last
    count = np.count_nonzero(~np.isnan(ordered), axis=-1)
    middle = np.take_along_axis(ordered, np.maximum((count - 1) // 2, 0)[..., None], axis=-1)[..., 0]
    return np.where(count >= min_valid, middle, 0.0).astype(np.float32)
