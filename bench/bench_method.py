"""The method's own time per grasp, oracle waits excluded, at 640×480.

A scripted oracle answers at once (it aims every pick at a point on a
tilted part), so what is timed is ORACLE-Grasp itself: views (warps and
labelled grids), aggregation, orientation refinement, depth refinement.
``method`` = total − oracle_wait, per grasp; printed beside the 30 ms target,
for both schedules, with and without depth, for the paper's method and the
refined one (whose target is also ≤ 1.2 × the paper's, measured in the same run).

    .venv/bin/python bench/bench_method.py [--runs 50]
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from reasoner_agent.method.config import MethodConfig  # noqa: E402
from reasoner_agent.method.pipeline import predict_grasp  # noqa: E402
from reasoner_agent.method.tiling import grid_layer  # noqa: E402
from reasoner_agent.oracles.fakes.scripted import ScriptedOracle  # noqa: E402
from shared.messages import Intrinsics  # noqa: E402

TARGET_MS = 30.0
RATIO_TARGET = 1.2  # the refined method's time over the paper's
K = Intrinsics(fx=600.0, fy=600.0, cx=319.5, cy=239.5)


def scene() -> tuple[np.ndarray, np.ndarray, ScriptedOracle]:
    rng = np.random.default_rng(0)
    rgb = rng.integers(60, 140, (480, 640, 3), dtype=np.uint8)
    depth = np.full((480, 640), 0.8, np.float32)
    depth[200:280, 220:420] = 0.72
    depth[rng.random((480, 640)) < 0.02] = 0.0  # sensor holes
    t = math.radians(25.0)
    offsets = (-120, 120, 0, -60, 60, 30, -90, 90, -30, 10, -10, 45)
    points = [(320 + s * math.cos(t), 240 + s * math.sin(t)) for s in offsets]
    return rgb, depth, ScriptedOracle.aiming_at(points)


def measure(runs: int, *, schedule: str, with_depth: bool, method: str = "paper") -> dict[str, float]:
    rgb, depth, oracle = scene()
    config = MethodConfig(schedule=schedule, method=method)
    kwargs = dict(depth=depth, intrinsics=K) if with_depth else {}
    predict_grasp(rgb, oracle=oracle, config=config, **kwargs)  # warm: label layers cached
    samples = {"method": [], "views": [], "aggregate": [], "refine": [], "queries": [], "cpu": []}
    for _ in range(runs):
        cpu0 = time.process_time()
        result = predict_grasp(rgb, oracle=oracle, config=config, **kwargs)
        # CPU time of the process (every thread): the scripted oracle answers at once, so this is the
        # method's own work, and unlike wall time it holds still on a machine other jobs load.
        samples["cpu"].append((time.process_time() - cpu0) * 1000.0)
        for key in ("method", "views", "aggregate", "refine"):
            samples[key].append(result.timings_s[key] * 1000.0)
        samples["queries"].append(result.queries)
    return {key: statistics.median(values) for key, values in samples.items()}


def cold_ms() -> float:
    rgb, depth, oracle = scene()
    grid_layer.cache_clear()
    start = time.perf_counter()
    result = predict_grasp(rgb, oracle=oracle, depth=depth, intrinsics=K)
    return (time.perf_counter() - start - result.timings_s["oracle_wait"]) * 1000.0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=50)
    args = parser.parse_args(argv)
    print(f"ORACLE-Grasp method time per grasp at 640x480, oracle waits excluded (median of {args.runs})")
    print(f"cold first grasp (grid labels not yet cached): {cold_ms():7.2f} ms")
    print(f"{'case':<38}{'method ms':>10}{'CPU ms':>8}{'target ms':>10}{'views':>8}{'aggr':>8}{'refine':>8}"
          f"{'picks':>7}{'/ paper (wall, CPU)':>21}")
    for schedule in ("concurrent", "sequential"):
        for with_depth in (True, False):
            paper = None
            for method in ("paper", "refined"):
                m = measure(args.runs, schedule=schedule, with_depth=with_depth, method=method)
                paper = paper or m
                ratio = (f"{m['method'] / paper['method']:>14.2f}x, {m['cpu'] / paper['cpu']:.2f}x"
                         if method == "refined" else "")
                name = f"{method}, {schedule}, {'RGB-D' if with_depth else 'RGB only'}"
                print(f"{name:<38}{m['method']:>10.2f}{m['cpu']:>8.2f}{TARGET_MS:>10.1f}{m['views']:>8.2f}"
                      f"{m['aggregate']:>8.2f}{m['refine']:>8.2f}{m['queries']:>7.0f}{ratio}")
    print(f"targets: refined <= {TARGET_MS:.0f} ms and <= {RATIO_TARGET}x the paper's, same run")
    return 0


if __name__ == "__main__":
    sys.exit(main())
