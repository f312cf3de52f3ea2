"""Where on a grasp part a pick lands, the way an LMM that sees the part picks.

Asked for "the cell to grasp", a model that sees a handle picks one of the
cells the handle runs through, and not always the same one: over the picks
of a run its cells spread along the handle. That spread is what the method's
PCA reads the grasp axis from (paper: "the variance along the object's
principal axis significantly outweighs the transverse variance"). An oracle
that always took the cell with the most of the part would put every centre
on one spot, and the axis would come from the grid alone.

So the embedded oracles choose among the cells that hold a fair share of the
part (at least ``MIN_SHARE`` of what the best cell holds) the one whose
centre lies nearest the part's axis line and, along it, nearest an aim
point. Aim points step along the axis with the pick's number: the middle,
then either end of the middle ``SPREAD`` of the part, over and over, so
every three consecutive picks (a round of the paper's m = 3) are centred
on the part. All of it depends on the view alone: deterministic and
independent of the order picks are asked in.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MIN_SHARE = 0.1  # of the best cell's share of the part, for a cell to count as showing it
SPREAD = 0.8  # aim points span this fraction of the part's length
ALONG_WEIGHT = 0.02  # weight of a centre's distance from the aim point along the axis, against its distance across
AIMS = (0.0, 1.0, -1.0)  # aim points in half-spreads, by pick number


@dataclass(frozen=True, kw_only=True)
class PartAxis:
    """A grasp part as a segment: its ``centre`` (x, y), unit ``direction`` and
    ``length``, in the pixels the cells are given in."""

    centre: tuple[float, float]
    direction: tuple[float, float]
    length: float

    def mapped(self, affine: np.ndarray) -> "PartAxis":
        """The same part seen through the 2×3 ``affine`` map (a crop, a turn, a resize)."""
        a = np.asarray(affine, dtype=np.float64)
        centre = a[:, :2] @ np.asarray(self.centre) + a[:, 2]
        along = a[:, :2] @ np.asarray(self.direction)
        stretch = float(np.linalg.norm(along))
        if stretch <= 0.0:
            return PartAxis(centre=(float(centre[0]), float(centre[1])), direction=self.direction, length=0.0)
        return PartAxis(centre=(float(centre[0]), float(centre[1])),
                        direction=(float(along[0] / stretch), float(along[1] / stretch)), length=self.length * stretch)


def aim_offset(index: int, length: float) -> float:
    """How far along the part (from its centre, signed) pick ``index`` aims."""
    return AIMS[index % len(AIMS)] * SPREAD * length / 2.0


def choose_cell(centres: np.ndarray, shares: np.ndarray, part: PartAxis | None, *, index: int,
                along_weight: float = ALONG_WEIGHT) -> int | None:
    """The cell pick ``index`` takes: among the cells whose ``shares`` of the part
    reach MIN_SHARE of the best, the one whose centre (``centres`` (n, 2)) lies
    nearest the part's axis and its aim point; the best-share cell when there is
    no ``part`` axis; None when no cell holds any of the part. ``along_weight``
    1 takes the candidate nearest the aim point itself."""
    shares = np.asarray(shares, dtype=np.float64)
    best = float(shares.max()) if shares.size else 0.0
    if best <= 0.0:
        return None
    if part is None or part.length <= 0.0:
        return int(np.argmax(shares))  # the first of equal shares: deterministic
    candidates = np.flatnonzero(shares >= MIN_SHARE * best)
    offset = np.asarray(centres, dtype=np.float64)[candidates] - np.asarray(part.centre)
    direction = np.asarray(part.direction)
    along = offset @ direction
    across = offset @ np.array([-direction[1], direction[0]])
    cost = across**2 + along_weight * (along - aim_offset(index, part.length)) ** 2
    return int(candidates[int(np.argmin(cost))])
