"""Arm benchmark: planning time per whole pick, and the sim's real-time factor.

Planning = the grasp checks, IK for the four key poses and every Ruckig
segment of the pick (open … observe), for ground-truth grasps on every
library object over several seeded scenes; printed as median and p95 next
to the 20 ms target. Then picks run as fast as the CPU allows (``--realtime
0``), once bare and once publishing SimState and ArmState on a real Zenoh
session (a second session subscribes, so every sample is delivered), and
the real-time factor (sim seconds per wall second) is printed for both.

    .venv/bin/python bench/bench_arm.py [--seeds 3] [--picks 8]
"""

from __future__ import annotations

import argparse
import socket
import sys
import threading
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from arm_agent.agent import ArmAgent, ArmConfig  # noqa: E402
from arm_agent.cell import Cell, CellConfig  # noqa: E402
from arm_agent.limits import FRANKA_HOME_Q  # noqa: E402
from arm_agent.objects import object_names  # noqa: E402
from arm_agent.safety import Expectation, vet  # noqa: E402
from arm_agent.truth import annotated_grasp  # noqa: E402
from shared.session import AgentRuntime, ZenohSettings, open_session  # noqa: E402

PLAN_TARGET_MS = 20.0
EXPECT = Expectation(request_id="bench", not_before_ns=0)


def ready(cell: Cell):
    cell.run(cell.plan_observe())
    ann = cell.world.annotations_world()[0]
    return annotated_grasp(cell.world.model, cell.world.data, center_world=np.array(ann.center),
                           axis_world=np.array(ann.axis), request_id="bench")


def bench_planning(seeds: int) -> dict[str, np.ndarray]:
    totals, iks, ruckig = [], [], []
    for name in object_names():
        for seed in range(seeds):
            cell = Cell(CellConfig(seed=seed, object_name=name, realtime=0))
            grasp = ready(cell)
            t0 = time.perf_counter()
            point = vet(grasp, expect=EXPECT, workspace=cell.workspace, arrived_wall_ns=time.time_ns())
            plan = cell.plan_pick(point)
            totals.append(time.perf_counter() - t0)
            iks.append(plan.ik_s)
            ruckig.append(plan.plan_s)
    return {k: np.array(v) * 1000 for k, v in (("total", totals), ("ik", iks), ("ruckig", ruckig))}


def run_picks(n: int, on_tick_factory) -> tuple[float, float, int]:
    """(sim s, wall s, successes) over n picks on seeded scenes."""
    sim_s = wall_s = 0.0
    ok = 0
    names = object_names()
    for i in range(n):
        cell = Cell(CellConfig(seed=i, object_name=names[i % len(names)], realtime=0))
        grasp = ready(cell)
        point = vet(grasp, expect=EXPECT, workspace=cell.workspace, arrived_wall_ns=time.time_ns())
        plan = cell.plan_pick(point)
        t_sim, t_wall = cell.sim.time_s, time.perf_counter()
        out = cell.run_pick(plan, on_tick=on_tick_factory(cell))
        wall_s += time.perf_counter() - t_wall
        sim_s += cell.sim.time_s - t_sim
        ok += out.success
    return sim_s, wall_s, ok


def bench_realtime(picks: int) -> tuple[tuple[float, float, int], tuple[float, float, int], int]:
    bare = run_picks(picks, lambda _cell: None)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    listener = ZenohSettings(mode="peer", listen=(endpoint,))
    received = [0]
    lock = threading.Lock()

    def count(_sample) -> None:
        with lock:
            received[0] += 1

    with open_session(listener) as sink:
        sub = sink.declare_subscriber("oracle/**", count)
        settings = ZenohSettings(mode="peer", connect=(endpoint,))
        with AgentRuntime(role="arm", ident="bench", settings=settings, handle_signals=False) as rt:
            agent = ArmAgent(rt, ArmConfig(cell=CellConfig(realtime=0)))

            def factory(cell: Cell):
                agent.cell = cell
                return lambda _segment: agent.publish_state("picking")

            published = run_picks(picks, factory)
        sub.undeclare()
    return bare, published, received[0]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def bench_paced() -> tuple[float, float]:
    """(sim s, wall s) of a there-and-back move at --realtime 1."""
    cell = Cell(CellConfig(realtime=1.0))
    start = cell.sim.q()
    plan = cell.planner.builder(start, 0.08).move("out", np.array(FRANKA_HOME_Q)).move("back", start).build()
    t_sim, t_wall = cell.sim.time_s, time.perf_counter()
    cell.run(plan)
    return cell.sim.time_s - t_sim, time.perf_counter() - t_wall


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=3, help="seeded scenes per object for planning (default 3)")
    parser.add_argument("--picks", type=int, default=8, help="picks for the real-time factor (default 8)")
    args = parser.parse_args(argv)

    t = bench_planning(args.seeds)
    n = len(t["total"])
    print(f"planning per whole pick ({n} picks: {len(object_names())} objects x {args.seeds} seeds)")
    print(f"  {'':10s} {'median':>9s} {'p95':>9s} {'max':>9s}   target")
    for key in ("total", "ik", "ruckig"):
        med, p95, top = np.median(t[key]), np.percentile(t[key], 95), t[key].max()
        target = f"<= {PLAN_TARGET_MS:.0f} ms" if key == "total" else ""
        print(f"  {key:10s} {med:7.2f}ms {p95:7.2f}ms {top:7.2f}ms   {target}")
    verdict = "meets" if np.percentile(t["total"], 95) <= PLAN_TARGET_MS else "MISSES"
    print(f"  p95 {verdict} the {PLAN_TARGET_MS:.0f} ms target")

    bare, published, received = bench_realtime(args.picks)
    print(f"\nreal-time factor, --realtime 0 ({args.picks} picks, sim s / wall s)")
    for label, (sim_s, wall_s, ok) in (("bare sim", bare), ("publishing state", published)):
        print(f"  {label:18s} {sim_s / wall_s:7.1f}x   ({sim_s:.1f} sim s in {wall_s:.2f} wall s, {ok}/{args.picks} lifted)")
    sim_s, wall_s = bench_paced()
    print(f"  {'--realtime 1':18s} {sim_s / wall_s:7.3f}x   ({sim_s:.2f} sim s in {wall_s:.2f} wall s; target 1.000x)")
    print(f"  samples delivered to a subscriber while publishing: {received} "
          f"({received / published[1]:.0f}/s wall)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
