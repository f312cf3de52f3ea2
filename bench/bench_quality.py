"""Grasp accuracy of the paper's method and the refined one, in process.

    .venv/bin/python bench/bench_quality.py [--oracle annotation|geometric] [--seed 5000] [--scenes 1]
        [--objects mug,hammer] [--ablation] [--sensor ideal|realistic] [--scene plain|textured]

Renders seeded scenes of the cell's library (overhead camera, RGB-D), runs
``paper`` and ``refined`` (and, with ``--ablation``, refined without each
refinement in turn) on the same frames with the same oracle, and prints
position RMSE (mm, to the visible surface at the closest annotation's pixel,
the eval's metric) and orientation MAE (deg, symmetric parts left out),
mean ± std over objects, side by side. No arm, no bus: the quick loop for
tuning; ``oracle-grasp eval`` gives the figures with picks. Scene seeds are
``--seed + 100·k + object index`` (as eval's); tune on one base, report on
another.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench_oracles import render  # noqa: E402

from arm_agent.objects import object_names  # noqa: E402
from reasoner_agent.method.pipeline import predict_grasp  # noqa: E402
from reasoner_agent.oracles.geometric.annotation import AnnotationOracle  # noqa: E402
from reasoner_agent.oracles.geometric.oracle import GeometricOracle  # noqa: E402
from shared.clients.metrics import grasp_errors, mae, mean_std, rmse  # noqa: E402
from arm_agent.room import SCENES  # noqa: E402
from camera_agent.sensor import SENSORS  # noqa: E402
from shared.messages import REFINEMENTS, GraspOptions  # noqa: E402

ORACLES = {"annotation": AnnotationOracle, "geometric": GeometricOracle}


def variants(ablation: bool) -> dict[str, GraspOptions]:
    out = {"paper": GraspOptions(method="paper"), "refined": GraspOptions(method="refined")}
    if ablation:
        out.update({f"{m} w/o depth refinement": GraspOptions(method=m, depth_refinement=False)
                    for m in ("paper", "refined")})
        out.update({f"refined w/o {r}": GraspOptions(method="refined", refinements=[x for x in REFINEMENTS if x != r])
                    for r in REFINEMENTS})
    return out


def evaluate(scenes, oracle_name: str, options: GraspOptions) -> dict:
    per_object: dict[str, dict[str, list]] = {}
    refused = 0
    for name, (rgb, depth, frame, hint) in scenes:
        result = predict_grasp(rgb, oracle=ORACLES[oracle_name](), depth=depth, intrinsics=frame.intrinsics,
                               hint=hint, options=options)
        row = per_object.setdefault(name, {"pos": [], "ori": []})
        if not result.ok:
            refused += 1
            continue
        e = grasp_errors(pixel=result.pixel, angle_rad=result.angle_rad, p_camera=result.p_camera,
                         hint=hint, intrinsics=frame.intrinsics)
        row["pos"].append(e.pos_mm)
        row["ori"].append(e.ori_deg)
    pos = mean_std([rmse(r["pos"]) for r in per_object.values()])
    ori = mean_std([mae(r["ori"]) for r in per_object.values()])
    worst = sorted(((rmse(r["pos"]), n) for n, r in per_object.items() if r["pos"]), reverse=True)[:3]
    return {"pos": pos, "ori": ori, "refused": refused, "worst": worst}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--oracle", choices=sorted(ORACLES), default="annotation")
    p.add_argument("--seed", type=int, default=5000, help="base scene seed (default 5000: not eval's 0)")
    p.add_argument("--scenes", type=int, default=1, help="scenes per object (default 1)")
    p.add_argument("--objects", default="", help="comma-separated names (default: the whole library)")
    p.add_argument("--ablation", action="store_true",
                   help="also each method without depth refinement, and refined without each refinement")
    p.add_argument("--sensor", choices=SENSORS, default="ideal", help="the depth camera model (default ideal)")
    p.add_argument("--scene", choices=SCENES, default="plain", help="the table and lights (default plain)")
    args = p.parse_args(argv)
    library = object_names()
    names = [n.strip() for n in args.objects.split(",") if n.strip()] or library
    scenes = [(n, render(n, args.seed + 100 * k + library.index(n), room=args.scene, sensor=args.sensor))
              for k in range(args.scenes) for n in names]
    print(f"{len(scenes)} scenes, {args.oracle} oracle, {args.sensor} sensor, {args.scene} scene, seeds from {args.seed}")
    print(f"{'variant':34s} {'position RMSE (mm)':>20s} {'angle MAE (°)':>16s} {'no grasp':>9s}  worst (mm)")
    for label, options in variants(args.ablation).items():
        r = evaluate(scenes, args.oracle, options)
        worst = ", ".join(f"{n} {v:.0f}" for v, n in r["worst"])
        print(f"{label:34s} {str(r['pos']):>20s} {str(r['ori']):>16s} {r['refused']:>9d}  {worst}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
