"""What the depth step makes of a real sensor's depth: the depth each method chooses against the truth.

    .venv/bin/python bench/bench_sensor_depth.py [--seed 5000] [--objects mug,hammer] [--scene plain|textured]

For each library object (one seeded scene, the annotation oracle's picks,
the realistic sensor), prints side by side the depth the grasp is placed at
minus the true depth at the grasp pixel (the perfect render of the same
frame), and how far the depth step moved the pixel:

- ``w/o GR``: the depth read at the picks' pixel (no depth refinement);
- ``paper``: the paper's depth refinement (the least depth over the
  clearance circles);
- ``refined``: the refined method's placement, with and without its
  ``depth_filter`` switch.

Then mean and mean absolute of the differences over objects. A negative
difference is a depth in front of the surface (towards the camera).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench_oracles import render  # noqa: E402

from arm_agent.objects import object_names  # noqa: E402
from arm_agent.room import SCENES  # noqa: E402
from reasoner_agent.method.pipeline import predict_grasp  # noqa: E402
from reasoner_agent.oracles.geometric.annotation import AnnotationOracle  # noqa: E402
from shared.messages import REFINEMENTS, GraspOptions  # noqa: E402

VARIANTS = {
    "w/o GR": GraspOptions(method="paper", depth_refinement=False),
    "paper": GraspOptions(method="paper"),
    "refined w/o depth_filter": GraspOptions(method="refined", refinements=[r for r in REFINEMENTS
                                                                            if r != "depth_filter"]),
    "refined": GraspOptions(method="refined"),
}


def depth_error(rgb, depth, truth, frame, hint, options: GraspOptions) -> tuple[float, float] | None:
    """(chosen depth − true depth at the chosen pixel in mm, pixels moved), None without a grasp."""
    result = predict_grasp(rgb, oracle=AnnotationOracle(), depth=depth, intrinsics=frame.intrinsics, hint=hint,
                           options=options)
    if not result.ok or result.depth_m is None:
        return None
    u, v = (int(round(c)) for c in result.refined_pixel)
    return 1000.0 * (result.depth_m - float(truth[v, u])), math.dist(result.refined_pixel, result.pixel)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seed", type=int, default=5000, help="base scene seed (default 5000: not eval's 0)")
    p.add_argument("--objects", default="", help="comma-separated names (default: the whole library)")
    p.add_argument("--scene", choices=SCENES, default="plain", help="the table and lights (default plain)")
    args = p.parse_args(argv)
    library = object_names()
    names = [n.strip() for n in args.objects.split(",") if n.strip()] or library
    print(f"realistic sensor, {args.scene} scene, seeds {args.seed} + object index; chosen − true depth (mm) "
          f"/ pixels moved")
    print(f"{'object':16s}" + "".join(f"{label:>28s}" for label in VARIANTS))
    errors: dict[str, list[float]] = {label: [] for label in VARIANTS}
    for name in names:
        seed = args.seed + library.index(name)
        rgb, depth, frame, hint = render(name, seed, room=args.scene, sensor="realistic")
        truth = render(name, seed, room=args.scene)[1]
        cells = []
        for label, options in VARIANTS.items():
            found = depth_error(rgb, depth, truth, frame, hint, options)
            cells.append("no grasp" if found is None else f"{found[0]:+7.1f} / {found[1]:4.1f} px")
            if found is not None:
                errors[label].append(found[0])
        print(f"{name:16s}" + "".join(f"{c:>28s}" for c in cells), flush=True)
    print(f"{'mean':16s}" + "".join(f"{np.mean(e):+19.1f} mm" + " " * 6 for e in errors.values()))
    print(f"{'mean |·|':16s}" + "".join(f"{np.mean(np.abs(e)):19.1f} mm" + " " * 6 for e in errors.values()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
