"""Find the principal object of an image, from its depth or from its colours.

Three foreground models, tried in this order:

- depth: the dominant plane (the table) is fitted robustly to the inverse
  depth, which is affine in (u, v) for any plane seen by a pinhole camera, so
  no intrinsics are needed and crops or rotations of a view keep the model
  exact; the object is what stands above it;
- texture: when the image border is textured (wood, cloth, a desk), the
  object is cut from it by colour mixtures and a graph cut
  (:mod:`~reasoner_agent.oracles.geometric.background`), unless the cut
  falls apart into pieces (a textured scene), when the colour model judges;
- colour: the background is learnt from the image borders (a smooth colour
  surface plus a few border colour clusters, so gradients and two-tone tables
  both fit; a colour on only a small share of the border is an object running
  off the frame, not background), and a pixel is foreground when it is far
  from both, thresholded by Otsu with hysteresis above the border's own spread.

The object is the largest connected component near the image centre. All of
it is deterministic (fixed seeds, fixed initialisations) and works at a
reduced resolution whose side is at most ``work_side_px``.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from reasoner_agent.method import sensor_depth
from reasoner_agent.oracles.geometric.background import separate_from_background, textured_border
from shared.errors import ConfigError

L_WEIGHT = 0.5  # lightness counts half: shadows and shading change L far more than hue
BORDER_CLUSTERS = 4
MIN_CLUSTER_SHARE = 0.12  # of the border, for a border colour to count as background


@dataclass(frozen=True, kw_only=True)
class SegmentationConfig:
    """How the object is told from its background, and its parts from each other."""

    work_side_px: int = 320  # analysis resolution (longest side); smaller images are not upscaled
    border_frac: float = 0.04  # width of the border strip that models the background, of the short side
    min_height_m: float = 0.006  # depth: least height above the table plane that counts as object
    plane_tolerance_m: float = 0.004  # depth: inlier distance of the table plane fit
    min_colour_distance: float = 10.0  # colour: least Lab distance from the background (ΔE)
    min_object_frac: float = 0.001  # smallest object, of the image area
    # Parts: a part thinner than thin_ratio × the body's thickness, holding at least
    # min_part_frac of the object and reaching out min_protrusion × the body's
    # half-thickness beyond it, is handle-like.
    thin_ratio: float = 0.7
    min_part_frac: float = 0.03
    min_protrusion: float = 0.5

    def __post_init__(self) -> None:
        checks = {
            "work_side_px": 64 <= self.work_side_px <= 2048,
            "border_frac": 0.005 <= self.border_frac <= 0.2,
            "min_height_m": 0.0 < self.min_height_m < 1.0,
            "plane_tolerance_m": 0.0 < self.plane_tolerance_m < 0.5,
            "min_colour_distance": 0.0 < self.min_colour_distance < 100.0,
            "min_object_frac": 0.0 < self.min_object_frac < 0.5,
            "thin_ratio": 0.2 <= self.thin_ratio <= 0.95,
            "min_part_frac": 0.0 < self.min_part_frac < 0.5,
            "min_protrusion": 0.0 <= self.min_protrusion <= 5.0,
        }
        bad = [name for name, ok in checks.items() if not ok]
        if bad:
            raise ConfigError(f"invalid geometric oracle option(s) {bad}: allowed work_side_px 64..2048, border_frac "
                              "0.005..0.2, min_height_m and plane_tolerance_m in metres (0, 1), "
                              "min_colour_distance ΔE in (0, 100), min_object_frac in (0, 0.5), "
                              "thin_ratio 0.2..0.95, min_part_frac in (0, 0.5), min_protrusion 0..5")


@dataclass(frozen=True, kw_only=True)
class Foreground:
    """The object mask at work resolution, with what told it apart."""

    mask: np.ndarray | None  # (h, w) bool; None when nothing stands out
    source: str  # "depth", "texture", "colour" or "none"
    height_m: float = 0.0  # depth source: the object's top above the table plane
    height: np.ndarray | None = None  # depth source: (h, w) metres above the plane, 0 off the object
    share: float = 1.0  # colour source: the object's share of all that stands out from the background


def work_scale(shape: tuple[int, ...], work_side_px: int) -> float:
    """Work pixels per image pixel (≤ 1)."""
    return min(1.0, work_side_px / max(shape[0], shape[1]))


def work_size(shape: tuple[int, ...], scale: float) -> tuple[int, int]:
    """(h, w) of an image of ``shape`` resized by ``scale`` (≤ 1)."""
    if scale >= 1.0:
        return int(shape[0]), int(shape[1])
    return max(1, round(shape[0] * scale)), max(1, round(shape[1] * scale))


def resize_to(image: np.ndarray, scale: float, *, nearest: bool = False) -> np.ndarray:
    if scale >= 1.0:
        return image
    h, w = work_size(image.shape, scale)
    return cv2.resize(image, (w, h), interpolation=cv2.INTER_NEAREST if nearest else cv2.INTER_AREA)


def find_object(rgb: np.ndarray, depth: np.ndarray | None, config: SegmentationConfig) -> Foreground:
    """The principal object of ``rgb`` (work resolution, uint8) and its ``depth``
    (same size, metres, 0/NaN = hole, or None)."""
    min_area = config.min_object_frac * rgb.shape[0] * rgb.shape[1]
    if depth is not None:
        # A real sensor's holes (beside edges, on dark parts) cut the object apart and its noise raises its
        # top: the plane and the mask are found on the depth median-filtered over its valid pixels.
        found = _depth_foreground(sensor_depth.filtered_map(depth), config)
        if found is not None:
            mask, height = found
            component = principal_component(mask, min_area=min_area)
            if component is not None:
                height = np.where(component, height, 0.0).astype(np.float32)
                return Foreground(mask=component, source="depth", height_m=float(height.max()), height=height)
    cut = separate_from_background(rgb, border_frac=config.border_frac) \
        if textured_border(rgb, border_frac=config.border_frac) else None
    if cut is not None:
        component = principal_component(cut, min_area=min_area)
        return Foreground(mask=component, source="texture" if component is not None else "none")
    standing_out = _colour_foreground(rgb, config)
    component = principal_component(standing_out, min_area=min_area)
    if component is None:
        return Foreground(mask=None, source="none")
    share = float((component & standing_out).sum() / max(int(standing_out.sum()), 1))
    return Foreground(mask=component, source="colour", share=share)


def _depth_foreground(depth: np.ndarray, config: SegmentationConfig) -> tuple[np.ndarray, np.ndarray] | None:
    """(mask above the table plane, height map in metres), or None without a dominant plane."""
    z = np.where(np.isfinite(depth) & (depth > 0), depth, 0.0).astype(np.float64)
    valid = z > 0
    if valid.sum() < 0.3 * z.size:
        return None
    h, w = z.shape
    vv, uu = np.mgrid[0:h, 0:w]
    coords = np.stack([uu / w, vv / h, np.ones_like(z)], axis=-1)
    plane = _fit_inverse_depth_plane(coords[valid], z[valid], config.plane_tolerance_m)
    if plane is None:
        return None
    inverse = _plane_inverse(plane, coords)
    z_plane = np.where(inverse > 1e-6, 1.0 / np.maximum(inverse, 1e-6), np.inf)
    height = np.where(valid, z_plane - z, 0.0)
    near_plane = valid & (np.abs(height) < config.plane_tolerance_m)
    sigma = 1.4826 * float(np.median(np.abs(height[near_plane]))) if near_plane.any() else 0.0
    mask = valid & (height > max(config.min_height_m, 4.0 * sigma))
    return mask, height


def _fit_inverse_depth_plane(coords: np.ndarray, z: np.ndarray, tolerance_m: float) -> np.ndarray | None:
    """RANSAC then least squares of 1/z = a·u + b·v + c; None when under 30 % of the points fit."""
    stride = max(1, z.size // 3000)
    sample, zs = coords[::stride], z[::stride]  # a fixed, even subsample: enough for three numbers
    rng = np.random.default_rng(0)  # fixed seed: the same image always gives the same plane
    triples = rng.integers(0, zs.size, size=(64, 3))
    A = sample[triples]  # (T, 3, 3)
    ok = np.abs(np.linalg.det(A)) > 1e-9
    if not ok.any():
        return None
    planes = np.linalg.solve(A[ok], (1.0 / zs[triples[ok]])[..., None])[..., 0]  # (T, 3)
    inliers = _plane_inliers(sample, zs, planes, tolerance_m)
    best = planes[int(np.argmax(inliers.sum(axis=1)))]
    for _ in range(2):  # refit on every inlier of the subsample, twice, to settle the plane
        fit = _plane_inliers(sample, zs, best[None], tolerance_m)[0]
        if fit.sum() < 0.3 * zs.size:
            return None
        best = _least_squares(sample[fit], 1.0 / zs[fit])
    return best


def _least_squares(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    # Normal equations: a few unknowns over thousands of rows; LAPACK's SVD path
    # spins up BLAS threads that cost more than the fit on a busy machine.
    A = A.astype(np.float64)
    gram = A.T @ A + 1e-9 * np.eye(A.shape[1])
    return np.linalg.solve(gram, A.T @ np.asarray(b, dtype=np.float64))


def _plane_inliers(coords: np.ndarray, z: np.ndarray, planes: np.ndarray, tolerance_m: float) -> np.ndarray:
    """(T, N): whether point n lies within ``tolerance_m`` (along its ray) of plane t."""
    inverse = _plane_inverse(planes[:, None, :], coords[None])
    # |z − 1/w| < tol  ⇔  |z·w − 1| < tol·w, for w > 0: no division over (T, N).
    return (inverse > 1e-6) & (np.abs(z[None] * inverse - 1.0) < tolerance_m * inverse)


def _plane_inverse(plane: np.ndarray, coords: np.ndarray) -> np.ndarray:
    # a·u + b·v + c, elementwise: a matrix product would start BLAS threads for three numbers.
    return plane[..., 0] * coords[..., 0] + plane[..., 1] * coords[..., 1] + plane[..., 2] * coords[..., 2]


def _colour_foreground(rgb: np.ndarray, config: SegmentationConfig) -> np.ndarray:
    lab = cv2.cvtColor(cv2.GaussianBlur(rgb, (5, 5), 0).astype(np.float32) / 255.0, cv2.COLOR_RGB2LAB)
    lab[..., 0] *= L_WEIGHT
    border = _border_mask(lab.shape[:2], config.border_frac)
    distance = np.minimum(_surface_distance(lab, border), _cluster_distance(lab, border))
    # The border's own spread sets the floor; its 75th percentile ignores an object
    # that runs off the frame over a part of the border.
    floor = max(config.min_colour_distance, 3.0 * float(np.percentile(distance[border], 75)))
    top = max(float(np.percentile(distance, 99.5)), floor + 1e-3)
    levels = np.clip(distance / top * 255.0, 0, 255).astype(np.uint8)
    otsu, _ = cv2.threshold(levels, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    weak = distance > floor
    strong = distance > max(floor, otsu / 255.0 * top)
    # Hysteresis: a weakly distinct pixel counts when it touches a clearly distinct region.
    n, labels = cv2.connectedComponents(weak.astype(np.uint8), connectivity=8)
    keep = np.zeros(n, bool)
    keep[np.unique(labels[strong])] = True
    keep[0] = False
    mask = keep[labels].astype(np.uint8)
    kernel = np.ones((3, 3), np.uint8)
    return cv2.morphologyEx(cv2.morphologyEx(mask, cv2.MORPH_OPEN, kernel), cv2.MORPH_CLOSE, kernel) > 0


def _border_mask(shape: tuple[int, int], frac: float) -> np.ndarray:
    b = max(2, round(frac * min(shape)))
    mask = np.zeros(shape, bool)
    mask[:b], mask[-b:], mask[:, :b], mask[:, -b:] = True, True, True, True
    return mask


def _surface_distance(lab: np.ndarray, border: np.ndarray) -> np.ndarray:
    """Distance to a quadratic colour surface fitted to the border (a lit, shaded table)."""
    h, w = border.shape
    x = (np.arange(w, dtype=np.float32) / w - 0.5)[None, :]
    y = (np.arange(h, dtype=np.float32) / h - 0.5)[:, None]
    rows, cols = np.nonzero(border)
    bx, by = x[0, cols], y[rows, 0]
    samples = np.stack([np.ones_like(bx), bx, by, bx * bx, bx * by, by * by], axis=1)
    targets = lab[border]
    keep = np.ones(len(samples), bool)
    for _ in range(2):  # the second fit drops border pixels the object covers
        coef = _least_squares(samples[keep], targets[keep])
        residual = np.linalg.norm(targets - samples @ coef, axis=1)
        keep = residual <= 2.5 * max(float(np.median(residual)), 1e-3)
    squared = np.zeros((h, w), np.float32)
    for k in range(3):  # the surface evaluated from a row and a column: no (h, w, 6) basis
        c = coef[:, k].astype(np.float32)
        surface = c[0] + c[1] * x + c[2] * y + c[3] * x * x + c[4] * (y * x) + c[5] * y * y
        squared += (lab[..., k] - surface) ** 2
    return np.sqrt(squared)


def _cluster_distance(lab: np.ndarray, border: np.ndarray) -> np.ndarray:
    """Distance to the nearest of a few border colours (a two-tone or textured background)."""
    points = lab[border].reshape(-1, 3)[::2]
    centres = [np.median(points, axis=0)]
    for _ in range(BORDER_CLUSTERS - 1):  # farthest-point initialisation: deterministic
        gap = np.min([((points - c) ** 2).sum(1) for c in centres], axis=0)
        centres.append(points[int(np.argmax(gap))])
    centres = np.array(centres)
    for _ in range(6):
        nearest = np.argmin(((points[:, None] - centres[None]) ** 2).sum(-1), axis=1)
        centres = np.array([points[nearest == k].mean(0) if (nearest == k).any() else centres[k]
                            for k in range(len(centres))])
    # A colour on a small share of the border is more likely an object running
    # off the frame than background: it does not count as background.
    share = np.bincount(nearest, minlength=len(centres)) / len(points)
    centres = centres[(share >= MIN_CLUSTER_SHARE) | (share == share.max())]
    channels = [np.ascontiguousarray(lab[..., k]) for k in range(3)]
    squared = np.full(lab.shape[:2], np.inf, np.float32)
    for c in centres.astype(np.float32):
        np.minimum(squared, _squared_distance(channels, c), out=squared)
    return np.sqrt(squared)


def _squared_distance(channels: list[np.ndarray], colour: np.ndarray) -> np.ndarray:
    # Channel by channel: numpy reduces a trailing axis of 3 slowly.
    total = (channels[0] - colour[0]) ** 2
    total += (channels[1] - colour[1]) ** 2
    total += (channels[2] - colour[2]) ** 2
    return total


def principal_component(mask: np.ndarray, *, min_area: float) -> np.ndarray | None:
    """The largest, most central connected component of ``mask`` (bool) that
    does not mostly run along the image border; None when none is big enough."""
    h, w = mask.shape
    n, labels, stats, centroids = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    best, best_score = None, 0.0
    for i in range(1, n):
        area = stats[i, cv2.CC_STAT_AREA]
        if area < min_area:
            continue
        offset = np.hypot((centroids[i, 0] - w / 2) / w, (centroids[i, 1] - h / 2) / h)
        x, y, bw, bh = stats[i, :4]
        touches = (x == 0) + (y == 0) + (x + bw == w) + (y + bh == h)
        score = area * np.exp(-((offset / 0.35) ** 2)) * (0.3**touches)
        if score > best_score:
            best, best_score = i, score
    if best is None:
        return None
    return _fill_small_holes(labels == best)


def _fill_small_holes(mask: np.ndarray) -> np.ndarray:
    # Speckle holes are noise; large ones (the loop of a mug's handle) are shape.
    holes = ~mask
    n, labels, stats, _ = cv2.connectedComponentsWithStats(holes.astype(np.uint8), connectivity=4)
    limit = max(4.0, 0.002 * mask.sum())
    small = np.zeros(n, bool)
    small[1:] = stats[1:, cv2.CC_STAT_AREA] <= limit
    h, w = mask.shape
    for i in np.nonzero(small)[0]:  # a hole that reaches the border is background, not a hole
        x, y, bw, bh = stats[i, :4]
        small[i] = x > 0 and y > 0 and x + bw < w and y + bh < h
    return mask | small[labels]
