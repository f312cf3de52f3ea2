"""The geometric oracle on real photographs, against our hand annotations.

    .venv/bin/python bench/bench_photos.py [--photos coffee,stuff] [--draw DIR] [--scanned SEEDS]

Runs the ``paper`` and ``refined`` methods, RGB only, on each photograph of
``tests/data/photos.json`` (scikit-image's and the ``opencv-doc`` package's
examples; photos whose package is missing are listed and left out) and
prints, side by side: the error from the grasp to the nearest annotated
grasp point in pixels and over the image diagonal (NRMSE), the axis error
where that part has an axis, and the "no object" verdict against the
annotation. ``--draw DIR`` writes each photo with its annotations and both
grasps (paper blue, refined red) for checking by eye. ``--scanned N`` adds
the same on renders of the scanned library (``pip install -e '.[objects]'``)
on the textured table (wood or cloth, lighting from the seed), seeds 0..N−1,
RGB only: the error to the nearest projected annotation.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
os.environ.setdefault("MUJOCO_GL", "egl")  # the scanned renders: MuJoCo on the CPU, no display

import cv2  # noqa: E402

from arm_agent.objects import scanned  # noqa: E402
from reasoner_agent.method.pipeline import predict_grasp  # noqa: E402
from reasoner_agent.oracles.geometric.oracle import GeometricOracle  # noqa: E402
from shared.messages import GraspOptions  # noqa: E402
from tests.helpers.photos import draw, load, missing, photos, render_scanned, score  # noqa: E402

METHODS = ("paper", "refined")
COLOURS = {"paper": (40, 90, 255), "refined": (255, 40, 40)}


def cell(photo, result) -> str:
    """One method's figures on one photo, as a table cell."""
    if not photo.has_object:
        return "no object ✓" if result.status == "no_object" else f"**grasp** ✗ ({result.pixel[0]:.0f}, {result.pixel[1]:.0f})"
    if not result.ok:
        return f"**{result.status}** ✗"
    s = score(photo, result.pixel, result.angle_deg)
    axis = "" if s.axis_error_deg is None else f", axis {s.axis_error_deg:.0f}°"
    mark = "✓" if s.inside else "✗"
    return f"{s.error_px:.0f} px, {s.nrmse:.3f} ({s.label}{axis}) {mark}"


def scanned_table(seeds: int) -> None:
    """Per scanned object: the median error over ``seeds`` scenes (px, over the diagonal), paper and refined."""
    print(f"\n| scanned object (textured table, {seeds} seeds) | " + " | ".join(METHODS) + " |")
    print("|---|" + "---|" * len(METHODS))
    for name in scanned.names():
        errors: dict[str, list[float]] = {m: [] for m in METHODS}
        misses = {m: 0 for m in METHODS}
        for seed in range(seeds):
            rgb, annotations = render_scanned(name, seed)
            for m in METHODS:
                r = predict_grasp(rgb, oracle=GeometricOracle(), options=GraspOptions(method=m))
                if not r.ok or not annotations:
                    misses[m] += 1
                    continue
                errors[m].append(min(math.hypot(a.u - r.pixel[0], a.v - r.pixel[1]) for a in annotations))
        diagonal = math.hypot(*rgb.shape[:2])
        cells = [f"{statistics.median(e):.0f} px, {statistics.median(e) / diagonal:.3f}" if e else "–"
                 for e in errors.values()]
        cells = [c + (f" ({misses[m]} no grasp)" if misses[m] else "") for c, m in zip(cells, METHODS)]
        print(f"| `{name}` | " + " | ".join(cells) + " |", flush=True)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--photos", default="", help="comma-separated names (default: all annotated photos)")
    p.add_argument("--draw", type=Path, default=None, metavar="DIR", help="write the annotated photos here")
    p.add_argument("--scanned", type=int, default=0, metavar="SEEDS",
                   help="also the scanned library's renders on the textured table, this many seeds each")
    args = p.parse_args(argv)
    chosen = {n.strip() for n in args.photos.split(",") if n.strip()}
    todo = [ph for ph in photos() if not chosen or ph.name in chosen]
    for ph in todo:
        if missing(ph):
            print(f"left out {ph.name}: {missing(ph)}", file=sys.stderr)
    todo = [ph for ph in todo if not missing(ph)]
    if args.draw:
        args.draw.mkdir(parents=True, exist_ok=True)
    if todo:
        print("| photo | source | " + " | ".join(METHODS) + " |")
        print("|---|---|" + "---|" * len(METHODS))
    for ph in todo:
        rgb = load(ph)
        results = {m: predict_grasp(rgb, oracle=GeometricOracle(), options=GraspOptions(method=m)) for m in METHODS}
        print(f"| `{ph.name}` ({ph.size[0]}×{ph.size[1]}) | {ph.source} | "
              + " | ".join(cell(ph, results[m]) for m in METHODS) + " |", flush=True)
        if args.draw:
            picture = draw(ph, rgb)
            for m, r in results.items():
                if r.ok:
                    cv2.circle(picture, (round(r.pixel[0]), round(r.pixel[1])), 6, COLOURS[m], 2, cv2.LINE_AA)
            cv2.imwrite(str(args.draw / f"{ph.name.replace(' ', '_')}.png"), cv2.cvtColor(picture, cv2.COLOR_RGB2BGR))
    if args.scanned:
        scanned_table(args.scanned)
    return 0


if __name__ == "__main__":
    sys.exit(main())
