"""Masks as convex polygons, and the paper's aggregation of them.

Every mask B_j is a convex polygon in original image pixels (u, v), pixel
centres at integer coordinates (OpenCV's convention): a grid cell, or a cell
rotated back after orientation refinement, or the intersection of two masks.
Areas and intersections are exact (``cv2.intersectConvexConvex``).

Aggregation (paper, "Grasp position and orientation"): for every pair of the
selected masks with IoU > γ, their intersection joins the set; the centre of
every mask is taken; the centroid of the centres is the grasp pixel and the
principal axis of the centres (PCA) gives θ = atan2(v*_y, v*_x), reported in
[−π/2, π/2) with x right, y down.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from shared.projection import wrap_half_turn

# Below this spread (px²) the centres give no direction (e.g. every pick the same cell).
DEGENERATE_VARIANCE_PX2 = 1e-6
# Weighted aggregation: an intersection's weight against a pick's of the same area.
INTERSECTION_WEIGHT = 0.5


def as_polygon(points) -> np.ndarray:
    """(N, 2) float32 contiguous, the form cv2's polygon routines take."""
    return np.ascontiguousarray(np.asarray(points, dtype=np.float32).reshape(-1, 2))


def polygon_area(poly: np.ndarray) -> float:
    """Unsigned area (px²) by the shoelace formula."""
    x, y = poly[:, 0].astype(np.float64), poly[:, 1].astype(np.float64)
    return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def polygon_centre(poly: np.ndarray) -> np.ndarray:
    """Area centroid (u, v) of a simple polygon; vertex mean if it has no area."""
    p = poly.astype(np.float64)
    x, y = p[:, 0], p[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    a = cross.sum() / 2.0
    if abs(a) < 1e-9:
        return p.mean(axis=0)
    return np.array([((x + xn) * cross).sum(), ((y + yn) * cross).sum()]) / (6.0 * a)


def intersect(a: np.ndarray, b: np.ndarray) -> tuple[float, np.ndarray | None]:
    """Area and polygon of the intersection of two convex polygons (None if empty)."""
    area, poly = cv2.intersectConvexConvex(a, b)
    if poly is None or area <= 0.0:
        return 0.0, None
    return float(area), as_polygon(poly)


def iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two convex polygons."""
    inter, _ = intersect(a, b)
    union = polygon_area(a) + polygon_area(b) - inter
    return inter / union if union > 0.0 else 0.0


def clip_to_image(poly: np.ndarray, width: int, height: int) -> np.ndarray | None:
    """The part of ``poly`` inside the image, or None when it lies outside."""
    lo, hi_u, hi_v = -0.5, width - 0.5, height - 0.5
    if poly[:, 0].min() >= lo and poly[:, 1].min() >= lo and poly[:, 0].max() <= hi_u and poly[:, 1].max() <= hi_v:
        return poly
    frame = as_polygon([(lo, lo), (hi_u, lo), (hi_u, hi_v), (lo, hi_v)])
    _, inside = intersect(poly, frame)
    return inside


def principal_angle(points: np.ndarray, weights: np.ndarray | None = None) -> float | None:
    """θ = atan2(v*_y, v*_x) of the principal eigenvector of ``points`` (N, 2)
    (weighted by ``weights`` (N,) when given), wrapped to [−π/2, π/2); None
    when the points have no spread, or the same spread in every direction
    (then no axis stands out)."""
    if len(points) < 2:
        return None
    w = np.full(len(points), 1.0 / len(points)) if weights is None else weights / weights.sum()
    centred = points - w @ points
    cov = (centred * w[:, None]).T @ centred
    return _axis_of(cov)


def _axis_of(cov: np.ndarray) -> float | None:
    values, vectors = np.linalg.eigh(cov)
    # No spread, or the same spread every way (a square of centres): no axis to report.
    if values[-1] <= DEGENERATE_VARIANCE_PX2 or values[-1] - values[0] <= 1e-9 * values[-1]:
        return None
    vx, vy = vectors[:, -1]
    return wrap_half_turn(math.atan2(vy, vx))


def masks_axis(masks: list[np.ndarray]) -> float | None:
    """Principal axis of the union of masks' area (second moments, summed):
    the fallback direction when the centres coincide."""
    total = np.zeros((2, 2))
    weight, first = 0.0, np.zeros(2)
    moments = []
    for poly in masks:
        m = cv2.moments(poly)
        if m["m00"] <= 0.0:
            continue
        moments.append(m)
        weight += m["m00"]
        first += (m["m10"], m["m01"])
    if weight <= 0.0:
        return None
    mean = first / weight
    for m in moments:
        total += [[m["m20"], m["m11"]], [m["m11"], m["m02"]]]
    cov = total / weight - np.outer(mean, mean)
    return _axis_of(cov)


@dataclass(frozen=True, kw_only=True)
class Aggregate:
    """The grasp the masks say: ``pixel`` (u, v), ``angle_rad`` (None when
    neither centres nor masks give a direction; ``angle_source`` says which
    gave it), the centres of every mask, and the intersections added (s)."""

    pixel: tuple[float, float]
    angle_rad: float | None
    angle_source: str
    centres: np.ndarray
    intersections: tuple[np.ndarray, ...]


def aggregate(masks: list[np.ndarray], *, iou_threshold: float, weighted: bool = False) -> Aggregate:
    """The paper's aggregation of K selected masks into a grasp pixel and angle.

    Intersections are taken between pairs of the selected masks only (not
    with intersections already added). ``weighted`` (the refined method's
    ``cell_weights``) weighs every centre by its mask's precision, 1/area: a
    pick says "the part is somewhere in this cell", so a 134 mm first-round
    cell places the part far less exactly than a 20 mm cell of the crop, and
    the paper's plain mean lets the coarse cells pull the centroid and the
    PCA off the part. Intersections then count once, like the picks they
    come from (they repeat what their two masks say). Raises ValueError on no masks.
    """
    if not masks:
        raise ValueError("aggregate: no masks")
    areas = [polygon_area(m) for m in masks]
    added = []
    for i in range(len(masks)):
        for j in range(i + 1, len(masks)):
            inter, poly = intersect(masks[i], masks[j])
            union = areas[i] + areas[j] - inter
            if poly is not None and union > 0.0 and inter / union > iou_threshold:
                added.append(poly)
    centres = np.array([polygon_centre(m) for m in list(masks) + added])
    weights = None
    if weighted:
        areas += [polygon_area(p) for p in added]
        weights = 1.0 / np.maximum(np.asarray(areas), 1.0)
        weights[len(masks):] *= INTERSECTION_WEIGHT
    pixel = centres.mean(axis=0) if weights is None else weights @ centres / weights.sum()
    angle, source = principal_angle(centres, weights), "centres"
    if angle is None:
        angle, source = masks_axis(list(masks)), "masks"
    if angle is None:
        source = "none"
    return Aggregate(
        pixel=(float(pixel[0]), float(pixel[1])),
        angle_rad=angle,
        angle_source=source,
        centres=centres,
        intersections=tuple(added),
    )
