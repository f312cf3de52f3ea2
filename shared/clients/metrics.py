"""The paper's evaluation metrics (Experiments, "Evaluation metric").

- Position error against the *closest* annotation: metric (mm) with depth,
  normalised by the object's bounding-circle diameter (×10², NRMSE) on RGB.
- Orientation error: the absolute difference of two grasp axes, which are
  lines (θ and θ+π are the same grasp), so it lies in [0°, 90°].
Aggregates: RMSE / MAE per object over trials; totals as mean ± std over objects.

The reference of a grasp is what the paper's annotators had: they clicked a
pixel and the depth image gave its point, on the surface the camera sees.
So the metric position of an annotation is its pixel at the depth of that
visible surface (not its 3-D centre inside the part, 9–40 mm deeper); the
closest annotation is chosen once per grasp (in 3-D when the grasp has a
point, else in the image) and serves position and angle alike; a
rotationally symmetric part has no axis to compare with.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from shared.annotations import SceneHint
from shared.messages import Intrinsics
from shared.projection import pixel_to_camera


def axis_error_deg(a_rad: float, b_rad: float) -> float:
    """Angle between two undirected axes, in degrees, in [0, 90]."""
    d = abs((a_rad - b_rad) % math.pi)
    return math.degrees(min(d, math.pi - d))


def closest(point: Sequence[float], candidates: Sequence[Sequence[float]]) -> tuple[int, float]:
    """Index of and distance to the candidate closest to ``point``."""
    if not candidates:
        raise ValueError("no annotations to compare with")
    d = np.linalg.norm(np.asarray(candidates, float) - np.asarray(point, float), axis=1)
    i = int(np.argmin(d))
    return i, float(d[i])


@dataclass(frozen=True, kw_only=True)
class GraspErrors:
    """One grasp against its closest annotation (``index`` in the hint):
    ``pos_mm`` to the visible surface point at the annotated pixel,
    ``pos_centre_mm`` to the annotation's 3-D centre (the former metric),
    ``nrmse_x100`` pixel distance over the object's image diameter ×10²,
    ``ori_deg`` between the axes (None for a symmetric part). None: not measured."""

    index: int
    pos_mm: float | None
    pos_centre_mm: float | None
    nrmse_x100: float | None
    ori_deg: float | None


def grasp_errors(*, pixel: Sequence[float], angle_rad: float, p_camera: Sequence[float] | None,
                 hint: SceneHint, intrinsics: Intrinsics) -> GraspErrors:
    """The errors of a grasp (image ``pixel`` before depth refinement, axis
    ``angle_rad``, point ``p_camera`` in the OpenCV camera frame or None)
    against ``hint``'s annotations. Raises ValueError when there are none."""
    anns = hint.annotations
    if not anns:
        raise ValueError("no annotations to compare with")
    surface = [pixel_to_camera(a.u, a.v, a.surface_depth_m or a.depth_m, intrinsics) for a in anns]
    if p_camera is not None:
        i, pos = closest(p_camera, surface)
        pos_mm = 1000.0 * pos
        centre_mm = 1000.0 * float(np.linalg.norm(np.asarray(p_camera) - pixel_to_camera(
            anns[i].u, anns[i].v, anns[i].depth_m, intrinsics)))
    else:
        i, _ = closest(pixel, [(a.u, a.v) for a in anns])
        pos_mm = centre_mm = None
    a = anns[i]
    d_px = math.hypot(pixel[0] - a.u, pixel[1] - a.v)
    return GraspErrors(index=i, pos_mm=pos_mm, pos_centre_mm=centre_mm,
                       nrmse_x100=100.0 * d_px / hint.object_diameter_px if hint.object_diameter_px else None,
                       ori_deg=None if a.symmetric else axis_error_deg(angle_rad, a.angle_rad))


def json_safe(value):
    """``value`` with every non-finite float (NaN, ±inf) as None: valid JSON (RFC 8259 has no NaN)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, np.generic):
        return json_safe(value.item())
    return value


def _finite(values: Sequence[float | None]) -> np.ndarray:
    """The values that are numbers: a trial without a measure (None, NaN) counts in no aggregate."""
    return np.asarray([x for x in values if x is not None and np.isfinite(x)], float)


def rmse(errors: Sequence[float]) -> float:
    e = _finite(errors)
    return float(np.sqrt(np.mean(e**2))) if e.size else float("nan")


def mae(errors: Sequence[float]) -> float:
    e = _finite(errors)
    return float(np.mean(np.abs(e))) if e.size else float("nan")


@dataclass(frozen=True)
class MeanStd:
    mean: float
    std: float
    n: int

    def __str__(self) -> str:
        return "–" if self.n == 0 else f"{self.mean:.1f} ± {self.std:.1f}"


def mean_std(values: Sequence[float]) -> MeanStd:
    v = _finite(values)
    if v.size == 0:
        return MeanStd(float("nan"), float("nan"), 0)
    return MeanStd(float(v.mean()), float(v.std()), int(v.size))
