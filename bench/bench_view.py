"""Live view benchmark: what ``oracle-grasp view`` and its viewers cost the cell.

    .venv/bin/python bench/bench_view.py [--seconds 6] [--rate 30] [--size 640x480]

Needs the test extras (``pip install -e '.[test]'``: the viewer is the
protocol client of the tests). A camera publisher (rgb8 + float depth frames,
congestion control DROP, as the camera agent) and another subscriber of the
frames (the reasoner's place) run in this process on loopback; the view runs
as its own process (``oracle-grasp view --max-image-rate 0``), each viewer in
a process of its own. Five runs, printed side by side:

1. baseline: no view;
2. baseline: a second plain subscriber of the frames in its own process (what
   any extra subscriber costs the publisher);
3. the view with no viewer;
4. the view with one viewer reading everything;
5. the view with that viewer and one that never reads (frozen).

Per run: the camera's achieved rate, what the other subscriber received
(rate, frames lost, median latency from the frame's ``wall_ns``), what the
fast viewer received (rate of the rgb topic), the view's CPU and that of the
viewers' (or the plain subscriber's) processes (shares of one core). The targets: the camera and the subscriber keep the baseline's figures
in every run.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import numpy as np  # noqa: E402
import zenoh  # noqa: E402

from shared import codec  # noqa: E402
from shared.clients.launcher import free_port  # noqa: E402
from shared.keys import Keys  # noqa: E402
from shared.messages import Header, Image, Intrinsics, Pose, RgbdFrame  # noqa: E402
from shared.session import ZenohSettings, open_session  # noqa: E402
from tests.helpers.foxglove_client import FoxgloveClient  # noqa: E402

KEY = Keys().camera_rgbd("overhead")
RGB_TOPIC = f"/{KEY}/rgb"
CLOCK_TICKS = os.sysconf("SC_CLK_TCK")


def frames(width: int, height: int, count: int = 4) -> list[tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(0)
    return [(rng.integers(0, 256, (height, width, 3), dtype=np.uint8),
             rng.uniform(0.4, 1.2, (height, width)).astype(np.float32)) for _ in range(count)]


def camera(session: zenoh.Session, *, rate_hz: float, seconds: float, size: tuple[int, int]) -> list[float]:
    """Put frames at ``rate_hz`` for ``seconds``; returns the put times (monotonic)."""
    pub = session.declare_publisher(KEY, congestion_control=zenoh.CongestionControl.DROP)
    width, height = size
    images = frames(width, height)
    intrinsics = Intrinsics(fx=579.4, fy=579.4, cx=width / 2, cy=height / 2)
    times: list[float] = []
    start = time.monotonic()
    for i in range(int(rate_hz * seconds)):
        delay = start + i / rate_hz - time.monotonic()
        if delay > 0:
            time.sleep(delay)  # the camera's clock
        rgb, depth = images[i % len(images)]
        frame = RgbdFrame(header=Header.now(seq=i, stamp_ns=i * int(1e9 / rate_hz)), camera="overhead",
                          intrinsics=intrinsics, T_world_camera=Pose(),
                          rgb=Image(encoding="rgb8", width=width, height=height, data=rgb.tobytes()),
                          depth=Image(encoding="depth_f32_m", width=width, height=height, data=depth.tobytes()))
        pub.put(codec.encode(frame), encoding=codec.zenoh_encoding(frame))
        times.append(time.monotonic())
    pub.undeclare()
    return times


def rate(times: list[float]) -> float:
    return (len(times) - 1) / (times[-1] - times[0]) if len(times) > 1 else 0.0


def cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLOCK_TICKS


def start(argv: list[str], ready: str) -> tuple[subprocess.Popen, str]:
    """A child process; returns once it printed its ``ready`` line (and that line)."""
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.Popen([sys.executable, *argv], cwd=REPO, env=env, stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True)
    line = proc.stdout.readline()
    if not line.startswith(ready):
        proc.kill()
        raise SystemExit(f"{argv[1:3]} did not start: {line!r}")
    return proc, line


def start_view(endpoint: str) -> tuple[subprocess.Popen, str]:
    proc, line = start(["-m", "shared.cli", "view", "--port", "0", "--connect", endpoint, "-q",
                        "--max-image-rate", "0"], "view ready")
    return proc, line.split()[-1]


def viewer_main(url: str, frozen: bool) -> int:
    """``--viewer URL``: subscribe, print ``ready``, on a line from stdin print the rgb rate seen since."""
    with FoxgloveClient(url, topics=None if frozen else {RGB_TOPIC}, read_delay_s=3600.0 if frozen else 0.0,
                        decode=False) as c:
        c.wait_for(lambda s: RGB_TOPIC in s.channels)
        print("ready", flush=True)
        sys.stdin.readline()
        t0 = time.monotonic()
        sys.stdin.readline()
        arrived = [r.arrived_s for r in c.state.messages.get(RGB_TOPIC, []) if r.arrived_s >= t0]
        print(f"{rate(arrived):.3f}", flush=True)
    return 0


def plain_subscriber_main(endpoint: str) -> int:
    """``--subscriber ENDPOINT``: a plain subscriber of the frames, until stdin closes."""
    with open_session(ZenohSettings(connect=(endpoint,))) as session:
        session.declare_subscriber(KEY, lambda sample: sample.payload.to_bytes())
        print("ready", flush=True)
        sys.stdin.read()
    return 0


def run(name: str, args, endpoint: str, cell: zenoh.Session, *, view: bool, viewers: int, frozen: bool,
        plain: bool = False) -> dict:
    got: list[tuple[float, int]] = []

    def on_frame(sample: zenoh.Sample) -> None:  # the reasoner's place: the frame's wall_ns tells its latency
        arrived, now_ns = time.monotonic(), time.time_ns()
        got.append((arrived, now_ns - codec.decode(sample.payload.to_bytes(), RgbdFrame).header.wall_ns))

    children: list[subprocess.Popen] = []
    proc = None
    with open_session(ZenohSettings(connect=(endpoint,))) as other:
        sub = other.declare_subscriber(KEY, on_frame)
        if plain:
            children.append(start([__file__, "--subscriber", endpoint], "ready")[0])
        if view:
            proc, url = start_view(endpoint)
            camera(cell, rate_hz=args.rate, seconds=1.0, size=args.size)  # the view advertises the topics
            for kind in ["fast"] * viewers + ["frozen"] * frozen:
                children.append(start([__file__, "--viewer", url] + (["--frozen"] if kind == "frozen" else []),
                                      "ready")[0])
        for child in children:
            child.stdin.write("go\n")
            child.stdin.flush()
        got.clear()
        cpu0 = cpu_s(proc.pid) if proc else 0.0
        others0 = sum(cpu_s(child.pid) for child in children)
        t0 = time.monotonic()
        puts = camera(cell, rate_hz=args.rate, seconds=args.seconds, size=args.size)
        elapsed = time.monotonic() - t0
        cpu = (cpu_s(proc.pid) - cpu0) / elapsed if proc else 0.0
        others = (sum(cpu_s(child.pid) for child in children) - others0) / elapsed
        rates = []
        for child in children:
            out, _ = child.communicate("stop\n", timeout=20)
            rates.append(float(out.strip() or 0.0))
        sub.undeclare()
    if proc:
        proc.terminate()
        proc.wait(10)
    latencies = [lat / 1e6 for _, lat in got]
    return {"run": name, "camera_hz": rate(puts), "sub_hz": rate([t for t, _ in got]), "lost": len(puts) - len(got),
            "latency_ms": statistics.median(latencies) if latencies else float("nan"),
            "viewer_hz": rates[0] if view and viewers else 0.0, "view_cpu": cpu, "others_cpu": others}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--viewer", metavar="URL", help=argparse.SUPPRESS)  # a child: one viewer
    p.add_argument("--frozen", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--subscriber", metavar="ENDPOINT", help=argparse.SUPPRESS)  # a child: a plain subscriber
    p.add_argument("--seconds", type=float, default=6.0)
    p.add_argument("--rate", type=float, default=30.0)
    p.add_argument("--size", type=lambda s: tuple(int(v) for v in s.split("x")), default=(640, 480))
    args = p.parse_args()
    if args.viewer:
        return viewer_main(args.viewer, args.frozen)
    if args.subscriber:
        return plain_subscriber_main(args.subscriber)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    rows = []
    with open_session(ZenohSettings(listen=(endpoint,))) as cell:
        runs = (("baseline: no view", False, 0, False, False), ("baseline: 2nd plain sub", False, 0, False, True),
                ("view, no viewer", True, 0, False, False), ("view + 1 viewer", True, 1, False, False),
                ("view + 1 viewer + 1 frozen", True, 1, True, False))
        for name, view, viewers, frozen, plain in runs:
            rows.append(run(name, args, endpoint, cell, view=view, viewers=viewers, frozen=frozen, plain=plain))
            print(f"  {name}: done", file=sys.stderr)
    width, height = args.size
    print(f"\n{width}x{height} rgb8 + depth_f32_m at {args.rate:.0f} Hz for {args.seconds:.0f} s, loopback")
    print(f"{'run':<28} {'camera Hz':>9} {'other sub Hz':>12} {'lost':>5} {'latency ms':>10} {'viewer Hz':>9} "
          f"{'view CPU':>8} {'viewers/sub CPU':>15}")
    for r in rows:
        print(f"{r['run']:<28} {r['camera_hz']:>9.1f} {r['sub_hz']:>12.1f} {r['lost']:>5d} {r['latency_ms']:>10.2f} "
              f"{r['viewer_hz']:>9.1f} {100 * r['view_cpu']:>7.0f}% {100 * r['others_cpu']:>14.0f}%")
    return 0


if __name__ == "__main__":
    sys.exit(main())
