"""What the fingers close on, read from the depth map (refined method's
``gripper_width`` rule).

The hand comes down over the grasp point, fingers open, to the height the
cell's pick rule gives for the top of the part (:mod:`shared.hand`), and
closes across the grasp axis. What it closes on is the surface nearer than
its fingertips (at most BAND_M below the top) along the closing line, in one piece with the grasp point
(holes up to RUN_GAP_PX bridged): not the whole object. A bowl's floor lies
below the fingertips of a grasp on its rim, so the rim is a wall of a few
centimetres; a plate's floor is above them, so the whole plate is between
the fingers (the inner finger would land on it). The pads are a strip
across the closing line: the lines through its edges count too (a chord
near a plate's edge is short, the pad's inner edge is not).

The top of that piece is where the arm reckons the grasp height from, so
it is the grasp's depth: a point on the inner slope of a rim would send the
fingertips onto the floor. Depths stand in for heights: the camera looks
down on the table.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from reasoner_agent.method.surface import Surface, run_along
from shared.hand import FINGER_PAD_WIDTH_M, fingertip_height

# Under a tall part the fingertips go 46 mm below its top, but the pads (22 mm,
# about the TCP) hold what lies within ~30 mm of it; a body that only widens
# further down fits the open hand there (80 mm, the rule's limit leaves 8 mm).
# The arm's rule is the shallower one on low parts: a bowl's, a plate's floor.
BAND_M = 0.03
_MAX_PASSES = 4  # a higher top lifts the fingertips, which can shorten the piece: a few passes settle it


@dataclass(frozen=True, kw_only=True)
class Closure:
    """The piece the fingers close on: ``width_m`` between the first contacts,
    ``top_m`` its nearest depth (the grasp's depth), ``tips_m`` the depth the
    fingertips reach."""

    width_m: float
    top_m: float
    tips_m: float


def closure(surface: Surface, at, angle_rad: float) -> Closure:
    """What the fingers close on when they close across ``angle_rad`` (the grasp axis) at ``at``."""
    direction = angle_rad + math.pi / 2
    half_pad = FINGER_PAD_WIDTH_M / 2 * surface.px_per_m
    lines = [(at[0] + s * math.cos(angle_rad), at[1] + s * math.sin(angle_rad)) for s in (0.0, -half_pad, half_pad)]
    z_at = _depth_on_line(surface, at, direction, 0.0, 0.0) or surface.depth_m
    top = z_at
    for passes_left in reversed(range(_MAX_PASSES)):
        tips = max(min(_fingertips(surface, top), top + BAND_M), z_at)  # the point itself is always closed on
        with np.errstate(invalid="ignore"):
            near = surface.part & (surface.depth <= tips)
        # The pads' edges count where they are over the piece (not past a handle's end).
        runs = [(p, run_along(near, surface.origin, p, direction)) for p in lines if p is lines[0] or _on(near, surface, p)]
        new_top = min([top] + [t for p, (lo, hi) in runs if (t := _depth_on_line(surface, p, direction, lo, hi))])
        # A top so high that the fingertips would stop above the point (a kettle's
        # handle arched over the lid the point is on) is not where this grasp closes.
        # The last pass keeps its top: width, top and tips are always of one measurement.
        if new_top == top or _fingertips(surface, new_top) < z_at or passes_left == 0:
            break
        top = new_top
    width = max(hi - lo + 1.0 for _, (lo, hi) in runs)
    return Closure(width_m=width / surface.px_per_m, top_m=top, tips_m=tips)


def _on(mask: np.ndarray, surface: Surface, p) -> bool:
    u, v = int(round(p[0])) - surface.origin[0], int(round(p[1])) - surface.origin[1]
    return 0 <= v < mask.shape[0] and 0 <= u < mask.shape[1] and bool(mask[v, u])


def _fingertips(surface: Surface, top_m: float) -> float:
    """The fingertips' depth for a grasp on a surface at depth ``top_m`` (the arm's rule)."""
    return surface.table_m - fingertip_height(surface.table_m - top_m)


def _depth_on_line(surface: Surface, at, direction_rad: float, lo: float, hi: float) -> float | None:
    """The nearest part depth on the closing line from ``lo`` to ``hi`` pixels about ``at``; None on no part."""
    t = np.arange(math.floor(lo), math.ceil(hi) + 1, dtype=np.float64)
    u = np.rint(at[0] + t * math.cos(direction_rad)).astype(np.int64) - surface.origin[0]
    v = np.rint(at[1] + t * math.sin(direction_rad)).astype(np.int64) - surface.origin[1]
    h, w = surface.part.shape
    inside = (u >= 0) & (u < w) & (v >= 0) & (v < h)
    on = surface.part[v[inside], u[inside]]
    values = surface.depth[v[inside], u[inside]][on]
    return float(values.min()) if values.size else None
