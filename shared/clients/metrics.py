"""The paper's evaluation metrics (Experiments, "Evaluation metric").

- Position error against the *closest* annotation: metric (mm) with depth,
  normalised by the object's bounding-circle diameter (×10², NRMSE) on RGB.
- Orientation error: the absolute difference of two grasp axes, which are
  lines (θ and θ+π are the same grasp), so it lies in [0°, 90°].
Aggregates: RMSE / MAE per object over trials; totals as mean ± std over objects.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np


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
