"""Arm benchmark: planning time per whole pick, and the sim's real-time factor.

Planning = the grasp checks, IK for the four key poses and every Ruckig
segment of the pick (open … observe), for ground-truth grasps on every
library object over several seeded scenes; printed as median and p95 next
to the 20 ms target. Then picks run as fast as the CPU allows (``--realtime
0``), once bare (the baseline) and once publishing SimState and ArmState on
a real Zenoh session (a second session subscribes and counts what it
receives), then a move runs at ``--realtime 1`` publishing the same: the
real-time factor (sim seconds per wall second) and the delivered rates of
both streams are printed side by side with their targets.

    .venv/bin/python bench/bench_arm.py [--seeds 3] [--picks 8] [--rounds 3]
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from arm_agent.agent import ArmConfig  # noqa: E402
from arm_agent.limits import FRANKA_HOME_Q  # noqa: E402
from arm_agent.objects import object_names  # noqa: E402
from arm_agent.outbox import ArmOutbox  # noqa: E402
from arm_agent.safety import Expectation, vet  # noqa: E402
from arm_agent.truth import annotated_grasp  # noqa: E402
from arm_agent.workcell import Workcell, WorkcellConfig  # noqa: E402
from shared.clients.launcher import free_port  # noqa: E402
from shared.messages import ArmMode  # noqa: E402
from shared.session import AgentRuntime, ZenohSettings, open_session  # noqa: E402

PLAN_TARGET_MS = 20.0
SIM_TARGET_HZ = 30.0
ARM_TARGET_HZ = 50.0
EXPECT = Expectation(request_id="bench", not_before_ns=0)


def ready(workcell: Workcell):
    workcell.run(workcell.plan_observe())
    ann = workcell.world.annotations_world()[0]
    return annotated_grasp(workcell.world.model, workcell.world.data, center_world=np.array(ann.center),
                           axis_world=np.array(ann.axis), request_id="bench")


def bench_planning(seeds: int) -> dict[str, np.ndarray]:
    totals, iks, ruckig = [], [], []
    for name in object_names():
        for seed in range(seeds):
            workcell = Workcell(WorkcellConfig(seed=seed, object_name=name, realtime=0))
            grasp = ready(workcell)
            t0 = time.perf_counter()
            point = vet(grasp, expect=EXPECT, workspace=workcell.workspace, arrived_wall_ns=time.time_ns())
            plan = workcell.plan_pick(point)
            totals.append(time.perf_counter() - t0)
            iks.append(plan.ik_s)
            ruckig.append(plan.plan_s)
    return {k: np.array(v) * 1000 for k, v in (("total", totals), ("ik", iks), ("ruckig", ruckig))}


@dataclass(frozen=True, kw_only=True)
class Run:
    sim_s: float
    wall_s: float
    lifted: str = ""  # "k/n" for picks
    rates_hz: dict[str, float] | None = None  # delivered SimState/ArmState rates, when publishing


def run_picks(n: int, on_tick_factory) -> Run:
    """Sim and wall time of n picks on seeded scenes, and how many lifted their object."""
    sim_s = wall_s = 0.0
    ok = 0
    names = object_names()
    for i in range(n):
        workcell = Workcell(WorkcellConfig(seed=i, object_name=names[i % len(names)], realtime=0))
        grasp = ready(workcell)
        point = vet(grasp, expect=EXPECT, workspace=workcell.workspace, arrived_wall_ns=time.time_ns())
        plan = workcell.plan_pick(point)
        t_sim, t_wall = workcell.sim.time_s, time.perf_counter()
        out = workcell.run_pick(plan, on_tick=on_tick_factory(workcell))
        wall_s += time.perf_counter() - t_wall
        sim_s += workcell.sim.time_s - t_sim
        ok += out.success
    return Run(sim_s=sim_s, wall_s=wall_s, lifted=f"{ok}/{n}")


class StreamCounter:
    """Counts SimState and ArmState samples a second session receives, with their wall times."""

    def __init__(self, session) -> None:
        self.wall_ns: dict[str, list[int]] = {"sim": [], "arm": []}
        self._lock = threading.Lock()
        self._sub = session.declare_subscriber("oracle/**", self._on_sample)

    def _on_sample(self, sample) -> None:
        key = str(sample.key_expr)
        kind = "sim" if key.startswith("oracle/sim/") else "arm" if key.startswith("oracle/arm/") else ""
        if kind:
            with self._lock:
                self.wall_ns[kind].append(time.time_ns())

    def reset(self) -> None:
        with self._lock:
            self.wall_ns = {"sim": [], "arm": []}

    def rates_hz(self) -> dict[str, float]:
        with self._lock:
            return {k: (len(v) - 1) / ((v[-1] - v[0]) / 1e9) if len(v) > 2 else 0.0 for k, v in self.wall_ns.items()}

    def close(self) -> None:
        self._sub.undeclare()


def bench_realtime(picks: int, rounds: int) -> dict[str, Run]:
    """Bare picks and the same picks publishing state (alternated, the fastest
    round of each: the machine's other load hits both alike), then a paced
    move publishing state."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    bare, published = [], []
    with open_session(ZenohSettings(mode="peer", listen=(endpoint,))) as sink:
        counter = StreamCounter(sink)
        settings = ZenohSettings(mode="peer", connect=(endpoint,))
        with AgentRuntime(role="arm", ident="bench", settings=settings, handle_signals=False) as rt:
            config = ArmConfig(workcell=WorkcellConfig(realtime=0))

            def factory(workcell: Workcell):
                outbox = ArmOutbox(rt, workcell=workcell, world=config.world, arm=config.arm,
                                   sim_rate_hz=config.sim_rate_hz, arm_rate_hz=config.arm_rate_hz,
                                   idle_arm_rate_hz=config.idle_arm_rate_hz)
                return lambda _segment: outbox.state(ArmMode.PICKING)

            for _ in range(rounds):
                bare.append(run_picks(picks, lambda _workcell: None))
                counter.reset()
                published.append(replace(run_picks(picks, factory), rates_hz=counter.rates_hz()))
            counter.reset()
            paced = replace(bench_paced(factory), rates_hz=counter.rates_hz())
        counter.close()
    return {"bare": _fastest(bare), "published": _fastest(published), "paced": paced}


def _fastest(runs: list[Run]) -> Run:
    return max(runs, key=lambda r: r.sim_s / r.wall_s)


def bench_paced(on_tick_factory) -> Run:
    """A there-and-back move at --realtime 1, publishing state."""
    workcell = Workcell(WorkcellConfig(realtime=1.0))
    start = workcell.sim.q()
    plan = workcell.planner.builder(start, 0.08).move("out", np.array(FRANKA_HOME_Q)).move("back", start).build()
    t_sim, t_wall = workcell.sim.time_s, time.perf_counter()
    workcell.run(plan, on_tick=on_tick_factory(workcell))
    return Run(sim_s=workcell.sim.time_s - t_sim, wall_s=time.perf_counter() - t_wall)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=3, help="seeded scenes per object for planning (default 3)")
    parser.add_argument("--picks", type=int, default=8, help="picks for the real-time factor (default 8)")
    parser.add_argument("--rounds", type=int, default=3, help="alternated bare/publishing rounds, best kept (default 3)")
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

    runs = bench_realtime(args.picks, args.rounds)
    print(f"\nreal-time factor, sim s / wall s ({args.picks} picks at --realtime 0, best of {args.rounds} rounds; "
          "a 2-s move at --realtime 1)")
    print(f"  {'':28s} {'RTF':>8s}   {'SimState':>9s} {'ArmState':>9s}")
    rows = (("bare sim (baseline)", runs["bare"]), ("--realtime 0, publishing", runs["published"]),
            ("--realtime 1, publishing", runs["paced"]))
    for label, run in rows:
        r = run.rates_hz
        streams = f"{r['sim']:7.1f}Hz {r['arm']:7.1f}Hz" if r else f"{'-':>9s} {'-':>9s}"
        lifted = f"   {run.lifted} lifted" if run.lifted else ""
        print(f"  {label:28s} {run.sim_s / run.wall_s:7.2f}x   {streams}   "
              f"({run.sim_s:.1f} sim s in {run.wall_s:.2f} wall s){lifted}")
    print(f"  targets: SimState >= {SIM_TARGET_HZ:.0f} Hz, ArmState >= {ARM_TARGET_HZ:.0f} Hz while moving, "
          "RTF 1.00x at --realtime 1")
    return 0


if __name__ == "__main__":
    sys.exit(main())
