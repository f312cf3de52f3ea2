"""The grid schedule: which Γ_{u×v} each GRP query sees.

The paper draws u, v ∈ {3, …, 9} "without repetition, starting with coarse
grids and gradually refined". Here the first min(K, 7) grids take K distinct
column counts and K distinct row counts (a seeded draw from 3..9), each
sorted ascending and paired in order, so that both sides refine together and
no count repeats. Picks beyond those (K > 7, and the m picks of the
orientation refinement) carry the refinement on: they take the unused (u, v)
pairs from the fine end (most cells first, seeded order among equals), never
falling back to coarse grids after fine ones. Every pair appears once.
"""

from __future__ import annotations

import numpy as np

GRID_MIN = 3
GRID_MAX = 9
SIDES = tuple(range(GRID_MIN, GRID_MAX + 1))
MAX_GRIDS = len(SIDES) ** 2


def grid_schedule(
    *, iterations: int, extra: int = 0, seed: int = 0, explicit: list[tuple[int, int]] | tuple = ()
) -> list[tuple[int, int]]:
    """``iterations + extra`` distinct (columns, rows) grids, coarse to fine.

    ``explicit`` grids (a request's ``GraspOptions.grids``) come first, in
    their order, repeats dropped; the default schedule fills the rest.
    Raises ValueError when more grids are asked than the 49 pairs.
    """
    count = iterations + extra
    if count > MAX_GRIDS:
        raise ValueError(f"grid schedule: {count} grids asked, at most {MAX_GRIDS} distinct pairs exist")
    chosen = list(dict.fromkeys((int(c), int(r)) for c, r in explicit))
    rng = np.random.default_rng(seed)
    for grid in _first_block(min(iterations, len(SIDES)), rng) + _fine_first(rng):
        if len(chosen) >= count:
            break
        if grid not in chosen:
            chosen.append(grid)
    return chosen[:count]


def _first_block(k: int, rng: np.random.Generator) -> list[tuple[int, int]]:
    cols = sorted(int(x) for x in rng.choice(SIDES, size=k, replace=False))
    rows = sorted(int(x) for x in rng.choice(SIDES, size=k, replace=False))
    return list(zip(cols, rows))


def _fine_first(rng: np.random.Generator) -> list[tuple[int, int]]:
    pairs = [(c, r) for c in SIDES for r in SIDES]
    ties = rng.permutation(len(pairs))
    order = sorted(range(len(pairs)), key=lambda i: (-pairs[i][0] * pairs[i][1], int(ties[i])))
    return [pairs[i] for i in order]
