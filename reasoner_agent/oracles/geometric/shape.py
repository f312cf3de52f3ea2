"""The shape of the principal object: its thick body, a handle-like part, and
where a hand would take it.

The body is the opening of the object mask by a disc of ``thin_ratio`` × R,
where R is the radius of the largest disc inside the object: what the
opening removes is thinner than the body. A removed piece that holds enough
of the object, touches the body and reaches well beyond it is handle-like
(the handle of a mug or a pan, the shaft of a hammer); the most elongated one
wins. The grasp region is then a heat map over the image (work resolution):
on the handle, peaked at its middle and away from the body; with depth, a
thin bar standing over the body (a kettle's arched handle) comes first; without a handle,
on the body's interior around its centroid, the most stable place to hold.
The grasp region also has an axis (:class:`~reasoner_agent.oracles.geometric.along_part.PartAxis`):
through the heat's centre, along the principal axis of the handle, or of the
whole object when there is none, as long as that part is. A part joined to the
body along its own long side (a cap or a knob that the opening cut across)
is no bar to wrap the fingers round: it is taken along the way it reaches
out of the body, as a hand takes a cap.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import cv2
import numpy as np

from reasoner_agent.oracles.geometric.along_part import PartAxis
from reasoner_agent.oracles.geometric.segmentation import SegmentationConfig, find_object, resize_to, work_scale

MIN_BODY_RADIUS_PX = 2.0  # below this (work pixels) an object is too small to have parts
# A handle over the top: a bar among the points within TOP_BAND (of the height, at least
# TOP_BAND_M) of the object's top, on an object at least MIN_TOP_HANDLE_HEIGHT_M tall,
# where that top band is under MAX_TOP_FRACTION of the object.
MIN_TOP_HANDLE_HEIGHT_M = 0.04
TOP_BAND = 0.15
TOP_BAND_M = 0.01
MAX_TOP_FRACTION = 0.4
MIN_OVER_BODY = 0.7  # of the bar's pixels over the thick body
MIN_RISE = 0.25  # of the object's height, between the bar's top and the body's median height
# A part touching the body over more than this fraction of its own length is joined along its side.
MAX_SIDE_CONTACT = 0.6


@dataclass(frozen=True, kw_only=True)
class Part:
    """A handle-like part, in work pixels: (x, y) centroid, width across it,
    length along it, and how far it reaches beyond the body. ``over_top``:
    a bar standing above the body (a kettle's or a basket's handle), seen in depth."""

    mask: np.ndarray
    centroid: tuple[float, float]
    width_px: float
    length_px: float
    protrusion_px: float
    over_top: bool = False


@dataclass(frozen=True, kw_only=True)
class ObjectShape:
    """What the geometric oracle knows of one image. Lengths and points are in
    work pixels (``scale`` work pixels per image pixel); ``heat`` (work size,
    float32) sums to 1, or is all zero when no object was found."""

    scale: float
    heat: np.ndarray
    source: str = "none"  # "depth", "colour" or "none"
    mask: np.ndarray | None = None
    handle: Part | None = None
    centroid: tuple[float, float] = (0.0, 0.0)
    length_px: float = 0.0
    width_px: float = 0.0
    axis_rad: float = 0.0  # principal axis (x right, y down)
    box_fill: float = 0.0  # area / its minimum-area rectangle
    round_fill: float = 0.0  # area / its minimum enclosing circle
    image_frac: float = 0.0
    share: float = 1.0  # colour source: of all that stands out from the background, the object's share
    colour_rgb: tuple[int, int, int] = (0, 0, 0)
    height_m: float = 0.0  # top above the table (depth only)
    part: PartAxis | None = None  # the grasp region's axis, work pixels

    @property
    def found(self) -> bool:
        return self.mask is not None


def analyse(rgb: np.ndarray, depth: np.ndarray | None, config: SegmentationConfig) -> ObjectShape:
    """The object of ``rgb`` ((h, w, 3) uint8) with its ``depth`` ((h, w) metres or None)."""
    scale = work_scale(rgb.shape, config.work_side_px)
    small = resize_to(np.ascontiguousarray(rgb), scale)
    small_depth = None
    if depth is not None and depth.shape[:2] == rgb.shape[:2]:
        small_depth = resize_to(np.asarray(depth, dtype=np.float32), scale, nearest=True)
    found = find_object(small, small_depth, config)
    if found.mask is None:
        return ObjectShape(scale=scale, heat=np.zeros(small.shape[:2], np.float32))
    mask = found.mask
    dt = cv2.distanceTransform(mask.astype(np.uint8), cv2.DIST_L2, 5)
    body = _body(mask, dt, config)
    handle, to_body = None, np.full_like(dt, np.inf)
    if body is not None:
        to_body = cv2.distanceTransform((~body).astype(np.uint8), cv2.DIST_L2, 5)
        # A handle over the body is what a hand takes first; else one reaching out of it.
        handle = _top_handle(mask, found.height, body, config) if found.height is not None else None
        if handle is not None:
            to_body = np.full_like(dt, np.inf)  # the bar lies over the body: no stretch next to it to avoid
        else:
            handle = _handle(mask, body, to_body, config, radius=float(dt.max()))
    heat = _handle_heat(handle, to_body) if handle is not None else _body_heat(mask, dt)
    heat = heat / max(float(heat.sum()), 1e-12)
    return ObjectShape(scale=scale, heat=heat.astype(np.float32), source=found.source, mask=mask,
                       handle=handle, height_m=found.height_m, part=_grasp_axis(heat, mask, handle, to_body),
                       colour_rgb=tuple(int(c) for c in np.median(small[mask], axis=0)),
                       image_frac=float(mask.mean()), share=found.share, **_outline(mask))


def _body(mask: np.ndarray, dt: np.ndarray, config: SegmentationConfig) -> np.ndarray | None:
    """The thick body: the opening of ``mask`` by a disc of thin_ratio × its largest inscribed radius."""
    radius = float(dt.max())
    if radius < MIN_BODY_RADIUS_PX:
        return None
    opening = config.thin_ratio * radius
    core = (dt > opening).astype(np.uint8)
    # Dilating the eroded core by the same disc: an exact opening from two distance transforms.
    return (cv2.distanceTransform(1 - core, cv2.DIST_L2, 5) <= opening) & mask


def _handle(mask: np.ndarray, body: np.ndarray, to_body: np.ndarray, config: SegmentationConfig, *,
            radius: float) -> Part | None:
    """The most handle-like thin part that reaches out of the body, or None."""
    thin = cv2.morphologyEx((mask & ~body).astype(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    n, labels, stats, centroids = cv2.connectedComponentsWithStats(thin, connectivity=8)
    best, best_score = None, 0.0
    for i in range(1, n):
        part = _part(labels, i, stats[i], centroids[i], to_body)
        if part is None or stats[i, cv2.CC_STAT_AREA] < config.min_part_frac * mask.sum():
            continue
        if part.protrusion_px < config.min_protrusion * radius:
            continue  # a rounded-off corner, not something that reaches out
        score = stats[i, cv2.CC_STAT_AREA] * min(part.length_px / part.width_px, 4.0)
        if score > best_score:
            best, best_score = part, score
    return best


def _top_handle(mask: np.ndarray, height: np.ndarray, body: np.ndarray, config: SegmentationConfig) -> Part | None:
    """A thin bar among the object's highest points (within the top band) that stands
    over its body, or None."""
    top = float(height.max())
    if top < MIN_TOP_HANDLE_HEIGHT_M:
        return None  # a flat object has nothing to reach over
    region = (mask & (height >= top - max(TOP_BAND_M, TOP_BAND * top))).astype(np.uint8)
    if region.sum() > MAX_TOP_FRACTION * mask.sum():
        return None  # the top is a face (a box, a lid), not a bar
    n, labels, stats, centroids = cv2.connectedComponentsWithStats(region, connectivity=8)
    inside = np.zeros_like(body, dtype=np.float32)
    best, best_area = None, 0.0
    for i in range(1, n):
        area = float(stats[i, cv2.CC_STAT_AREA])
        if area < config.min_part_frac * mask.sum() or area <= best_area:
            continue
        part = _part(labels, i, stats[i], centroids[i], inside)
        if part.length_px >= 3.0 * part.width_px and _stands_over(part.mask, body, height, top):
            best, best_area = dataclasses.replace(part, over_top=True), area
    return best


def _stands_over(bar: np.ndarray, body: np.ndarray, height: np.ndarray, top: float) -> bool:
    """Whether ``bar`` lies over the body (the raised end of a pan's handle does not)
    and stands well above the rest of it (the top face of a hammer's head does not)."""
    rest = body & ~bar
    if float(body[bar].mean()) < MIN_OVER_BODY or rest.sum() < bar.sum():
        return False
    return float(np.median(height[rest])) <= top - max(2 * TOP_BAND_M, MIN_RISE * top)


def _part(labels: np.ndarray, i: int, stat: np.ndarray, centroid: np.ndarray, to_body: np.ndarray) -> Part | None:
    """Part ``i`` of ``labels`` measured; None when it does not touch the body."""
    comp = labels == i
    reach = to_body[comp]
    if reach.min() > 2.0:
        return None
    x, y, w, h = stat[:4]
    window = np.pad(comp[y : y + h, x : x + w], 1).astype(np.uint8)
    inner = cv2.distanceTransform(window, cv2.DIST_L2, 5)[window > 0]
    # A strip of width W has inner distances spread evenly over 1..W/2: W ≈ 4·mean − 2.
    width = max(1.0, 4.0 * float(inner.mean()) - 2.0)
    area = float(comp.sum())
    return Part(mask=comp, centroid=(float(centroid[0]), float(centroid[1])), width_px=width,
                length_px=max(width, area / width), protrusion_px=float(reach.max()))


def _gaussian(shape: tuple[int, int], centre: tuple[float, float], sigma: float) -> np.ndarray:
    ys = np.arange(shape[0], dtype=np.float32)[:, None] - centre[1]
    xs = np.arange(shape[1], dtype=np.float32)[None, :] - centre[0]
    return np.exp(-(xs**2 + ys**2) / (2.0 * sigma**2))


def _handle_heat(handle: Part, to_body: np.ndarray) -> np.ndarray:
    # Peaked at the handle's middle; the stretch next to the body is a poor grasp
    # (the fingers would hit the body), so it is weighted down.
    sigma = max(handle.length_px / 4.0, handle.width_px, 1.0)
    away = np.clip(to_body / max(handle.width_px, 1.0), 0.2, 1.0)
    return handle.mask * _gaussian(handle.mask.shape, handle.centroid, sigma) * away


def _body_heat(mask: np.ndarray, dt: np.ndarray) -> np.ndarray:
    # Deep inside the body and near its centroid: the most stable place to hold.
    ys, xs = np.nonzero(mask)
    sigma = max(0.3 * np.sqrt(mask.sum()), 1.0)
    interior = np.sqrt(dt / max(float(dt.max()), 1e-6))
    return mask * _gaussian(mask.shape, (float(xs.mean()), float(ys.mean())), sigma) * interior


def _grasp_axis(heat: np.ndarray, mask: np.ndarray, handle: Part | None, to_body: np.ndarray) -> PartAxis | None:
    """The grasp region's axis: through the heat's centre (where picks gather), along the
    region's principal axis (a handle joined along its side: the way it reaches out), as
    long as the region is along it; None for a region of no extent."""
    ys, xs = np.nonzero(handle.mask if handle is not None else mask)
    if len(xs) < 2:
        return None
    points = np.stack([xs, ys], axis=1).astype(np.float64)
    centred = points - points.mean(axis=0)
    eigval, eigvec = np.linalg.eigh(np.cov(centred.T))
    direction = eigvec[:, 1]
    # The pixels next to the body trace the joint: about as long as the part when joined along its side.
    contact = float((to_body[handle.mask] <= 1.5).sum()) if handle is not None else 0.0
    if handle is not None and contact > MAX_SIDE_CONTACT * np.sqrt(12.0 * max(float(eigval[1]), 0.0)):
        body_ys, body_xs = np.nonzero(mask)
        reach = points.mean(axis=0) - (body_xs.mean(), body_ys.mean())
        if np.linalg.norm(reach) > 0.0:
            direction = reach / np.linalg.norm(reach)
    hy, hx = np.mgrid[0 : heat.shape[0], 0 : heat.shape[1]]
    total = max(float(heat.sum()), 1e-12)
    centre = (float((hx * heat).sum() / total), float((hy * heat).sum() / total))
    # A uniform bar of length L has variance L²/12 along it.
    spread = float(np.mean((centred @ direction) ** 2))
    return PartAxis(centre=centre, direction=(float(direction[0]), float(direction[1])),
                    length=float(np.sqrt(12.0 * spread)))


def _outline(mask: np.ndarray) -> dict:
    """Centroid, principal axis and extent, and how box-like and round the mask is."""
    ys, xs = np.nonzero(mask)
    points = np.stack([xs, ys], axis=1).astype(np.float32)
    centre = points.mean(axis=0)
    eigval, eigvec = np.linalg.eigh(np.cov((points - centre).T) + 1e-9 * np.eye(2))
    major = eigvec[:, 1]
    angle = float((np.arctan2(major[1], major[0]) + np.pi / 2) % np.pi - np.pi / 2)
    (_, _), (rw, rh), _ = cv2.minAreaRect(points)
    _, radius = cv2.minEnclosingCircle(points)
    area = float(len(points))
    return {
        "centroid": (float(centre[0]), float(centre[1])),
        # A uniform bar of length L has variance L²/12 along it.
        "length_px": float(np.sqrt(12.0 * eigval[1])),
        "width_px": float(np.sqrt(12.0 * eigval[0])),
        "axis_rad": angle,
        "box_fill": min(1.0, area / max((rw + 1) * (rh + 1), 1.0)),
        "round_fill": min(1.0, area / max(np.pi * (radius + 0.5) ** 2, 1.0)),
    }
