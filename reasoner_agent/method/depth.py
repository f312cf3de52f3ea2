"""Depth-based grasp refinement (paper, "Grasp Position Refinement").

With z_p the depth at the grasp pixel p̄, w samples z_j = (j/w)·z_p are
taken along the ray through p̄; S_j is the circle about p̄ of radius
r(z_j) = f·r_ee / z_j, the gripper's clearance seen at depth z_j. The
refined pixel is the pixel of least depth over the circles, and its depth
is z*. Circles are nested (r falls as j grows), so the plain minimum over
them is the minimum of S_1 (``literal`` mode); ``layered`` mode (default)
lets S_j count only depths of its own layer (z_{j−1}, z_j], so that a
surface is considered where the gripper, descending along the ray, would
meet it: the handle of a kettle next to p̄, not a taller object far away.

Depth maps are metres, float; 0, NaN and ±inf are holes. Pixels (u, v) have
their centres at integer coordinates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from shared.messages import Intrinsics
from shared.projection import pixel_to_camera


@dataclass(frozen=True, kw_only=True)
class DepthRefinement:
    """``pixel`` refined (u, v); ``depth_m`` z* (0 when the depth has no
    valid value near p̄); ``z_p_m`` the depth at p̄ before refinement;
    ``clearance_px`` r(z*); ``note`` says what happened when not refined."""

    pixel: tuple[float, float]
    depth_m: float
    z_p_m: float
    clearance_px: float
    refined: bool
    note: str = ""


def valid_mask(depth: np.ndarray) -> np.ndarray:
    return np.isfinite(depth) & (depth > 0.0)


def depth_at(depth: np.ndarray, pixel: tuple[float, float], *, search_px: int) -> float | None:
    """Depth at ``pixel``; in a hole, the median of the valid depths within
    ``search_px``; None when there are none."""
    h, w = depth.shape
    u, v = _index(pixel, w, h)
    z = float(depth[v, u])
    if math.isfinite(z) and z > 0.0:
        return z
    box, (u0, v0) = _box(depth, (u, v), search_px)
    yy, xx = np.ogrid[v0:v0 + box.shape[0], u0:u0 + box.shape[1]]
    near = ((xx - u) ** 2 + (yy - v) ** 2 <= search_px**2) & valid_mask(box)
    return float(np.median(box[near])) if near.any() else None


def refine(depth: np.ndarray, pixel: tuple[float, float], *, focal_px: float, r_ee_m: float, samples: int,
           mode: str = "layered", tie_m: float = 0.002, search_px: int = 12) -> DepthRefinement:
    """Refine ``pixel`` on ``depth`` (metres); never raises on holes."""
    z_p = depth_at(depth, pixel, search_px=search_px)
    if z_p is None:
        return DepthRefinement(pixel=pixel, depth_m=0.0, z_p_m=0.0, clearance_px=0.0, refined=False,
                               note=f"no valid depth within {search_px} px of the grasp pixel")
    r_max = focal_px * r_ee_m * samples / z_p  # r(z_1), the largest circle
    found = _closest_in_circles(depth, pixel, z_p=z_p, r_max=r_max, samples=samples, layered=mode == "layered",
                                tie_m=tie_m)
    if found is None:
        return DepthRefinement(pixel=pixel, depth_m=z_p, z_p_m=z_p, clearance_px=focal_px * r_ee_m / z_p,
                               refined=False, note="no depth inside the clearance circles")
    at, z_star = found
    return DepthRefinement(pixel=at, depth_m=z_star, z_p_m=z_p, clearance_px=focal_px * r_ee_m / z_star,
                           refined=True)


def _closest_in_circles(depth, pixel, *, z_p, r_max, samples, layered, tie_m):
    """(pixel, depth) of least depth over the circles S_j, ties to the nearest; None if none."""
    box, (u0, v0) = _box(depth, _index(pixel, depth.shape[1], depth.shape[0]), int(math.ceil(r_max)) + 1)
    with np.errstate(invalid="ignore"):
        ok = valid_mask(box)
        if layered:  # only depths in front of z_p lie in a layer (z_{j-1}, z_j]
            ok &= box <= z_p * (1.0 + 1e-6)
    rows, cols = np.nonzero(ok)
    z = box[rows, cols].astype(np.float64)
    d2 = (cols + (u0 - pixel[0])) ** 2 + (rows + (v0 - pixel[1])) ** 2
    if layered:
        layer = np.maximum(np.ceil(z * samples / z_p - 1e-9), 1.0)  # j of each depth
        keep = (layer <= samples) & (d2 * layer**2 <= r_max**2)  # dist <= r(z_j) = r_max / j
    else:
        keep = d2 <= r_max**2
    if not keep.any():
        return None
    z, d2, rows, cols = z[keep], d2[keep], rows[keep], cols[keep]
    ties = z <= z.min() + tie_m
    best = int(np.argmin(np.where(ties, d2, np.inf)))
    return (float(u0 + cols[best]), float(v0 + rows[best])), float(z[best])


def deproject(pixel: tuple[float, float], depth_m: float, intrinsics: Intrinsics) -> tuple[float, float, float]:
    """p_camera (m) of a pixel at z-depth ``depth_m``: OpenCV camera frame, x right, y down, z forward."""
    x, y, z = pixel_to_camera(pixel[0], pixel[1], depth_m, intrinsics)
    return (float(x), float(y), float(z))


def _index(pixel: tuple[float, float], width: int, height: int) -> tuple[int, int]:
    u = min(max(int(round(pixel[0])), 0), width - 1)
    v = min(max(int(round(pixel[1])), 0), height - 1)
    return u, v


def _box(depth: np.ndarray, centre: tuple[int, int], radius: int) -> tuple[np.ndarray, tuple[int, int]]:
    u, v = centre
    h, w = depth.shape
    u0, v0 = max(u - radius, 0), max(v - radius, 0)
    return depth[v0:min(v + radius + 1, h), u0:min(u + radius + 1, w)], (u0, v0)
