"""The picture of a grasp, read at a glance (as in the paper's figures).

- the chosen cells as a red heat map (deeper red where more picks agree),
  each cell outlined thinly (rotated cells show the orientation refinement);
- the grasp pixel p̄ (blue dot) and its axis θ (blue line; the fingers
  close across it);
- the depth-refined pixel p* (green dot) with the clearance circle r(z*);
- one caption line: oracle, queries, early stop, angle, depth;
- a fallback guess (``GraspResult.guess``) says so in an orange band along
  the bottom, so that nobody takes it for a grasp the oracle saw.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from reasoner_agent.method.result import GraspResult

HEAT_RGB = np.array([230.0, 30.0, 30.0])
GRASP_RGB = (30, 110, 255)
REFINED_RGB = (40, 220, 60)
OUTLINE_RGB = (150, 20, 20)
GUESS_RGB = (255, 160, 0)
SHIFT = 4  # sub-pixel drawing: coordinates × 16
FONT = cv2.FONT_HERSHEY_SIMPLEX


def render_overlay(rgb: np.ndarray, result: GraspResult) -> np.ndarray:
    """A new (h, w, 3) uint8 RGB image: ``rgb`` with ``result`` drawn on it."""
    image = _heat(rgb, result)
    scale = max(rgb.shape[:2]) / 640.0
    for pick in result.picks:
        if not pick.skipped:
            cv2.polylines(image, [_fixed(pick.polygon)], True, OUTLINE_RGB, 1, cv2.LINE_AA, SHIFT)
    if result.ok:
        _draw_grasp(image, result, scale)
    _caption(image, result, scale)
    if result.guess:
        _guess_band(image, result.guess, scale)
    return image


def overlay_jpeg(rgb: np.ndarray, result: GraspResult, *, quality: int = 85) -> bytes:
    """The overlay as JPEG bytes (what the reasoner publishes on oracle/viz/{camera}/grasp)."""
    bgr = cv2.cvtColor(render_overlay(rgb, result), cv2.COLOR_RGB2BGR)
    ok, data = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise RuntimeError("JPEG encoding of the overlay failed")
    return data.tobytes()


def _fixed(points) -> np.ndarray:
    return np.round(np.asarray(points, dtype=np.float64) * (1 << SHIFT)).astype(np.int32).reshape(-1, 1, 2)


def _heat(rgb: np.ndarray, result: GraspResult) -> np.ndarray:
    counts = np.zeros(rgb.shape[:2], np.uint8)
    layer = np.zeros_like(counts)
    for pick in result.picks:
        if pick.skipped or not pick.polygon:
            continue
        layer[:] = 0
        cv2.fillConvexPoly(layer, _fixed(pick.polygon), 1, cv2.LINE_8, SHIFT)
        counts += layer
    image = rgb.astype(np.float32)
    if counts.any():
        alpha = np.where(counts > 0, 0.15 + 0.55 * counts / counts.max(), 0.0)[..., None]
        image = image * (1.0 - alpha) + HEAT_RGB * alpha
    return np.clip(image, 0, 255).astype(np.uint8)


def _draw_grasp(image: np.ndarray, result: GraspResult, scale: float) -> None:
    u, v = result.pixel
    half = max(0.08 * math.hypot(*result.image_size), _spread_along_axis(result))
    du, dv = half * math.cos(result.angle_rad), half * math.sin(result.angle_rad)
    thick = max(2, round(2 * scale))
    cv2.line(image, _pt(u - du, v - dv), _pt(u + du, v + dv), GRASP_RGB, thick, cv2.LINE_AA, SHIFT)
    refined = result.depth_m is not None
    ru, rv = result.refined_pixel
    if refined:
        cv2.line(image, _pt(u, v), _pt(ru, rv), (255, 255, 255), 1, cv2.LINE_AA, SHIFT)
        if result.clearance_px > 0.0:
            cv2.circle(image, _pt(ru, rv), round(result.clearance_px * (1 << SHIFT)), REFINED_RGB, thick,
                       cv2.LINE_AA, SHIFT)
    _dot(image, (u, v), GRASP_RGB, scale)  # dots last: nothing hides them
    if refined:
        _dot(image, (ru, rv), REFINED_RGB, scale)


def _spread_along_axis(result: GraspResult) -> float:
    # Half the extent of the picked cells' centres along θ: the axis spans the region.
    points = [np.mean(p.polygon, axis=0) for p in result.picks if not p.skipped and p.polygon]
    if len(points) < 2:
        return 0.0
    axis = np.array([math.cos(result.angle_rad), math.sin(result.angle_rad)])
    along = (np.asarray(points) - np.asarray(result.pixel)) @ axis
    return float(np.abs(along).max())


def _pt(u: float, v: float) -> tuple[int, int]:
    return round(u * (1 << SHIFT)), round(v * (1 << SHIFT))


def _dot(image: np.ndarray, at: tuple[float, float], colour, scale: float) -> None:
    radius = max(4.0, 5.0 * scale)
    cv2.circle(image, _pt(*at), round((radius + 1.5) * (1 << SHIFT)), (255, 255, 255), -1, cv2.LINE_AA, SHIFT)
    cv2.circle(image, _pt(*at), round(radius * (1 << SHIFT)), colour, -1, cv2.LINE_AA, SHIFT)


def _caption(image: np.ndarray, result: GraspResult, scale: float) -> None:
    if result.ok:
        parts = [f"{result.oracle}/{result.model}" if result.model else result.oracle, f"{result.queries} queries",
                 "stopped early" if result.stopped_early else "no early stop", f"theta {result.angle_deg:+.1f} deg"]
        if result.depth_m is not None:
            parts.append(f"z {result.depth_m:.3f} m")
        text, colour = "  |  ".join(parts), (255, 255, 255)
    else:
        text, colour = f"no grasp: {result.error}", (255, 90, 90)
    font_scale = 0.45 * max(scale, 0.6)
    (tw, th), base = cv2.getTextSize(text, FONT, font_scale, 1)
    pad = max(3, round(4 * scale))
    cv2.rectangle(image, (0, 0), (min(tw + 2 * pad, image.shape[1] - 1), th + base + 2 * pad), (0, 0, 0), -1)
    cv2.putText(image, text, (pad, th + pad), FONT, font_scale, colour, 1, cv2.LINE_AA)


def _guess_band(image: np.ndarray, why: str, scale: float) -> None:
    font_scale = 0.45 * max(scale, 0.6)
    text = f"GUESS, not seen: {why}"
    (tw, th), base = cv2.getTextSize(text, FONT, font_scale, 1)
    pad = max(3, round(4 * scale))
    top = image.shape[0] - th - base - 2 * pad
    cv2.rectangle(image, (0, top), (image.shape[1] - 1, image.shape[0] - 1), GUESS_RGB, -1)
    cv2.putText(image, text, (pad, top + th + pad), FONT, font_scale, (0, 0, 0), 1, cv2.LINE_AA)
