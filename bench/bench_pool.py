"""The reasoner pool: grasps per minute and grasp latency with 1, 2 and 4 reasoners serving 8 cells.

Each reasoner is its own process with its own scripted LMM server (a GPU
stand-in: ``--delay`` s per query, at most ``--server-concurrency`` queries at
once, like a GPU's batch), and takes ``--capacity`` requests at a time. The
cells are lightweight requesters in this process (``shared.clients.synthetic``:
a synthetic camera that puts one 320x240 RGB-D frame per pick, and a grasp
requester that asks again when its reasoner goes), each asking back to back.
Everything meets through one router on loopback.

Prints, in one run: the single-cell latency (1 cell, 1 reasoner: the
baseline), then per pool size the grasps per minute (completed in the
measured window; cells / mean latency, Little's law, beside it) beside ideal
linear scaling
(the 1-reasoner figure times the pool size), p50/p95 latency beside the
single-cell one, how the claims spread over the reasoners, failed grasps and
requests that got more than one grasp. With ``--capacity 2`` 4 reasoners have
room for all 8 cells (the latency target); with ``--capacity 1
--server-concurrency 3`` every pool size is saturated (the scaling target).
Targets:
>= 0.9 x linear at 4 reasoners; p95 <= 1.2 x single-cell while the pool has
room for every cell (reasoners x capacity >= cells).

    .venv/bin/python bench/bench_pool.py [--cells 8] [--pools 1,2,4] [--duration 40] [--delay 0.93]
        [--capacity 2] [--server-concurrency 6]
"""

from __future__ import annotations

import argparse
import collections
import statistics
import subprocess
import sys
import threading
import time
from contextlib import ExitStack
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from shared.clients.launcher import AgentSpec, ProcessGroup  # noqa: E402
from shared.clients.client import StepTimeout  # noqa: E402
from shared.clients.synthetic import SyntheticWorkcell  # noqa: E402
from shared.keys import Keys  # noqa: E402
from shared.messages import Grasp  # noqa: E402
from shared.pool_messages import GraspClaim  # noqa: E402
from shared.session import AgentRuntime  # noqa: E402

LINEAR_TARGET, P95_TARGET = 0.9, 1.2


def start_server(stack: ExitStack, *, delay_s: float, concurrency: int) -> str:
    """A scripted LMM server process; its base URL."""
    proc = subprocess.Popen([sys.executable, "-m", "reasoner_agent.oracles.fakes.server", "--port", "0",
                             "--delay", str(delay_s), "--concurrency", str(concurrency)],
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    stack.callback(lambda: (proc.terminate(), proc.wait(10)))
    line = proc.stdout.readline()  # "fake LMM server on http://127.0.0.1:PORT/v1 (...)"
    if " on " not in line:
        raise RuntimeError(f"the fake LMM server did not start: {line!r}")
    return line.split(" on ", 1)[1].split()[0]


def reasoner_spec(i: int, base_url: str, capacity: int) -> AgentSpec:
    return AgentSpec(name=f"gpu{i}", role="reasoner", argv=[
        "reasoner", "--ident", f"gpu{i}", "--oracle", "openai", "--base-url", base_url, "--model", "fake-vision",
        "--capacity", str(capacity), "--no-overlay"])


def wait_members(rt: AgentRuntime, count: int, timeout_s: float = 60.0) -> None:
    deadline = time.monotonic() + timeout_s
    while len(list(rt.session.liveliness().get(rt.keys.pool_member("*"), timeout=2.0))) < count:
        if time.monotonic() > deadline:
            raise RuntimeError(f"fewer than {count} reasoners joined the pool in {timeout_s:.0f} s")
        time.sleep(0.2)  # polling process start-up; nothing to wait on


def drive(cells: list[SyntheticWorkcell], *, duration_s: float, warmup: int) -> tuple[list[float], float, int]:
    """Every cell asks back to back, ``warmup`` grasps first, then (all at once) for ``duration_s``. Returns
    (latencies after the warm-up, grasps per minute counted in the window, failed grasps)."""
    stop, lock, warm = threading.Event(), threading.Lock(), threading.Barrier(len(cells) + 1)
    latencies: list[float] = []
    finished: list[float] = []
    failed = [0]

    def run(cell: SyntheticWorkcell) -> None:
        try:
            for _ in range(warmup):
                cell.ask(timeout_s=120)
        except StepTimeout:
            warm.abort()  # the run is void: say so instead of waiting for ever
            raise
        warm.wait()  # all together: the measured phase opens with a burst
        while not stop.is_set():
            answer = cell.ask(timeout_s=120)
            with lock:
                latencies.append(answer.latency_s)
                finished.append(time.monotonic())
                failed[0] += answer.grasp.status != "ok"

    threads = [threading.Thread(target=run, args=(c,), daemon=True) for c in cells]
    for t in threads:
        t.start()
    warm.wait()
    opened = time.monotonic()
    stop.wait(duration_s)
    closed = time.monotonic()
    stop.set()
    for t in threads:
        t.join(180)
    counted = sum(opened <= t <= closed for t in finished)
    return latencies, 60.0 * counted / (closed - opened), failed[0]


def run_setting(args, *, reasoners: int, cells: int, duration_s: float, log_dir: Path) -> dict:
    with ExitStack() as stack:
        urls = [start_server(stack, delay_s=args.delay, concurrency=args.server_concurrency) for _ in range(reasoners)]
        group = stack.enter_context(ProcessGroup(specs=[reasoner_spec(i, u, args.capacity) for i, u in enumerate(urls)],
                                        log_dir=log_dir / f"pool-{reasoners}x{cells}"))
        rt = stack.enter_context(AgentRuntime(role="bench", settings=group.settings, handle_signals=False))
        wait_members(rt, reasoners)
        claims: collections.Counter = collections.Counter()
        rt.subscribe(Keys().pool_claim("*"), GraspClaim, lambda _k, c: claims.update([c.reasoner]))
        grasps: collections.Counter = collections.Counter()
        rt.subscribe(Keys().grasp("*"), Grasp, lambda _k, g: grasps.update([g.request_id]))
        synthetic = [SyntheticWorkcell(rt, camera=f"cam{i}") for i in range(cells)]
        latencies, counted, failed = drive(synthetic, duration_s=duration_s, warmup=1)
    # The rate is the grasps completed in the window. Beside it, cells / mean latency (Little's law: each cell
    # always has one request out), which the burst that opens the window biases upwards where requests queue.
    return {"reasoners": reasoners, "cells": cells, "grasps": len(latencies), "failed": failed,
            "per_min": counted, "little_per_min": 60.0 * cells / statistics.fmean(latencies), "p50": statistics.median(latencies),
            "p95": _p95(latencies), "claims": dict(sorted(claims.items())),
            "duplicates": sum(n > 1 for n in grasps.values())}


def _p95(xs: list[float]) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, round(0.95 * (len(xs) - 1)))]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--cells", type=int, default=8)
    p.add_argument("--pools", default="1,2,4", help="pool sizes to run (reasoners)")
    p.add_argument("--duration", type=float, default=40.0, help="seconds measured per pool size")
    p.add_argument("--delay", type=float, default=0.93, help="LMM seconds per query (the paper's 0.93)")
    p.add_argument("--capacity", type=int, default=2, help="requests each reasoner serves at once")
    p.add_argument("--server-concurrency", type=int, default=6,
                   help="queries each LMM server runs at once (its batch); more wait")
    p.add_argument("--log-dir", type=Path, default=Path("out/bench-pool"))
    args = p.parse_args(argv)
    pools = [int(x) for x in args.pools.split(",")]
    print(f"LMM {args.delay} s per query, {args.server_concurrency} at once per server; reasoner capacity "
          f"{args.capacity}; {args.cells} synthetic cells asking back to back", flush=True)
    single = run_setting(args, reasoners=1, cells=1, duration_s=min(args.duration, 20.0), log_dir=args.log_dir)
    print(f"single cell, 1 reasoner: p50 {single['p50']:.2f} s, p95 {single['p95']:.2f} s "
          f"({single['grasps']} grasps)", flush=True)
    rows = []
    print(f"{'reasoners':>9} {'grasps/min':>10} {'little':>8} {'linear':>8} {'ratio':>6} {'p50 s':>6} {'p95 s':>6} "
          f"{'p95/single':>10}  claims per reasoner, failed, duplicates", flush=True)
    for n in pools:
        r = run_setting(args, reasoners=n, cells=args.cells, duration_s=args.duration, log_dir=args.log_dir)
        base = rows[0]["per_min"] / rows[0]["reasoners"] if rows else r["per_min"] / n
        r["linear"] = base * n
        rows.append(r)
        print(f"{n:>9} {r['per_min']:>10.1f} {r['little_per_min']:>8.1f} {r['linear']:>8.1f} {r['per_min'] / r['linear']:>6.2f} "
              f"{r['p50']:>6.2f} {r['p95']:>6.2f} {r['p95'] / single['p50']:>10.2f}  {r['claims']}, "
              f"{r['failed']}, {r['duplicates']}", flush=True)
    last = rows[-1]
    room = last["reasoners"] * args.capacity >= args.cells
    print(f"at {last['reasoners']} reasoners: {last['per_min'] / last['linear']:.2f} x linear (target >= "
          f"{LINEAR_TARGET}); p95 {last['p95'] / single['p50']:.2f} x the single-cell latency"
          f"{' (the pool has room for every cell)' if room else ''} (target <= {P95_TARGET})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
