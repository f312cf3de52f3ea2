"""Raw frames over TLS with congestion control DROP: Zenoh's default transmit queue next to the cell's.

    .venv/bin/python bench/bench_frames_tls.py [--frames 100] [--rate 10] [--load 2] [--rounds 2] [--frozen]

A camera session puts --frames payloads of a raw 640x480 frame's size (rgb8 + f32 depth, 2.15 MB) at
--rate Hz, with DROP and express like the camera agent, through a router over mutual TLS with the
PKI and access control of deploy/make-certs.sh, to a recorder session; a 100 Hz stream of small
DROP samples shares the camera's link, as sim states do. --load processes spin on the CPU meanwhile
(the renderer and the reasoner of a cell on the same cores; 0 for an idle machine). With --frozen a second
recorder, stopped with SIGSTOP, subscribes too: DROP must keep it from stalling the camera. Each round runs
both configurations, one after the other:

- zenoh: the generated configs as Zenoh reads them (2 batches queued per priority, fragments dropped
  after 50 ms in all);
- cell: the same files through shared.session.build_config (CELL_TX: 16 batches, 100 ms).

Prints per configuration: frames that reached the router and the recorder (delivered fraction),
delivered frames per second, and the camera's put time (mean, max).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import zenoh  # noqa: E402

from shared.clients.launcher import free_port  # noqa: E402
from shared.session import ZenohSettings, build_config  # noqa: E402

FRAME_BYTES = 640 * 480 * 3 + 640 * 480 * 4
KEY = "oracle/camera/bench/rgbd"
STATE_KEY = "oracle/sim/bench/state"
VARIANTS = ("zenoh", "cell")


def config(variant: str, path: Path, *, listen: str | None = None, connect: str | None = None) -> zenoh.Config:
    if variant == "cell":
        return build_config(ZenohSettings(config_file=str(path), listen=(listen,) if listen else (),
                                          connect=(connect,) if connect else ()))
    conf = zenoh.Config.from_file(str(path))
    for where, endpoint in (("listen", listen), ("connect", connect)):
        if endpoint:
            conf.insert_json5(f"{where}/endpoints", json.dumps([endpoint]))
    return conf


def serve(role: str, variant: str, pki: Path, endpoint: str) -> None:
    """A router or a recorder counting the frames it gets; prints 'ready', then the count on a line of stdin."""
    conf = config(variant, pki / "router.json5", listen=endpoint) if role == "router" else \
        config(variant, pki / "recorder.json5", connect=endpoint)
    count = [0]
    with zenoh.open(conf) as session:
        sub = session.declare_subscriber(KEY, lambda _sample: count.__setitem__(0, count[0] + 1))
        print("ready", flush=True)
        sys.stdin.readline()
        print(count[0], flush=True)
        sub.undeclare()


def spawn(role: str, variant: str, pki: Path, endpoint: str) -> subprocess.Popen:
    proc = subprocess.Popen([sys.executable, __file__, "--serve", role, variant, str(pki), endpoint],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    if proc.stdout.readline().strip() != "ready":
        raise SystemExit(f"the {role} did not start")
    return proc


def count_of(proc: subprocess.Popen) -> int:
    proc.stdin.write("\n")
    proc.stdin.flush()
    count = int(proc.stdout.readline())
    proc.stdin.close()
    proc.wait(10)
    return count


def states(session: zenoh.Session, stop: threading.Event) -> None:
    pub = session.declare_publisher(STATE_KEY, congestion_control=zenoh.CongestionControl.DROP)
    payload = os.urandom(600)
    while not stop.wait(0.01):
        pub.put(payload)
    pub.undeclare()


def measure(variant: str, pki: Path, *, frames: int, rate_hz: float, frozen: bool) -> dict[str, float]:
    endpoint = f"tls/127.0.0.1:{free_port()}"
    router = spawn("router", variant, pki, endpoint)
    reader = spawn("recorder", variant, pki, endpoint)
    stopped = spawn("recorder", variant, pki, endpoint) if frozen else None
    if stopped is not None:
        os.kill(stopped.pid, signal.SIGSTOP)
    payload = os.urandom(FRAME_BYTES)
    stop = threading.Event()
    with zenoh.open(config(variant, pki / "camera.json5", connect=endpoint)) as session:
        pub = session.declare_publisher(KEY, congestion_control=zenoh.CongestionControl.DROP, express=True)
        time.sleep(1.0)  # the reader's subscription reaches the camera (a bench, not a test: no witness to wait on)
        threading.Thread(target=states, args=(session, stop), daemon=True).start()
        put_s, start = [], time.monotonic()
        for i in range(frames):
            t = time.monotonic()
            pub.put(payload)
            put_s.append(time.monotonic() - t)
            time.sleep(max(0.0, start + (i + 1) / rate_hz - time.monotonic()))
        elapsed = time.monotonic() - start
        stop.set()
        time.sleep(1.0)  # the last frames in flight land
        pub.undeclare()
    if stopped is not None:
        stopped.kill()
        stopped.wait()
    delivered, at_router = count_of(reader), count_of(router)
    return {"router": at_router / frames, "delivered": delivered / frames, "rate": delivered / elapsed,
            "put_mean_ms": 1e3 * sum(put_s) / frames, "put_max_ms": 1e3 * max(put_s)}


def spinners(n: int) -> list[subprocess.Popen]:
    return [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(n)]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--frames", type=int, default=100)
    p.add_argument("--rate", type=float, default=10.0, help="frames per second (the camera's default: 10)")
    p.add_argument("--load", type=int, default=2, help="CPU spinners during the runs (default 2: both cores)")
    p.add_argument("--rounds", type=int, default=2)
    p.add_argument("--frozen", action="store_true", help="a second reader, stopped (SIGSTOP), subscribes too")
    p.add_argument("--serve", nargs=4, help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.serve:
        role, variant, pki, endpoint = args.serve
        return serve(role, variant, Path(pki), endpoint)
    with tempfile.TemporaryDirectory() as tmp:
        pki = Path(tmp) / "pki"
        subprocess.run(["bash", str(REPO / "deploy" / "make-certs.sh"), str(pki), "localhost", "127.0.0.1"],
                       check=True, capture_output=True)
        print(f"{args.frames} frames of {FRAME_BYTES / 1e6:.2f} MB at {args.rate:g} Hz, DROP, loopback mTLS + ACL, "
              f"{args.load} CPU spinners{', a frozen reader' if args.frozen else ''}", flush=True)
        print(f"{'round':>5} {'config':>6} {'at router':>9} {'delivered':>9} {'frames/s':>8} {'put mean':>9} {'put max':>8}")
        totals = {v: [] for v in VARIANTS}
        for rnd in range(1, args.rounds + 1):
            for variant in VARIANTS:
                load = spinners(args.load)
                try:
                    r = measure(variant, pki, frames=args.frames, rate_hz=args.rate, frozen=args.frozen)
                finally:
                    for proc in load:
                        proc.kill()
                        proc.wait()
                totals[variant].append(r["delivered"])
                print(f"{rnd:>5} {variant:>6} {r['router']:>9.0%} {r['delivered']:>9.0%} {r['rate']:>8.1f} "
                      f"{r['put_mean_ms']:>7.1f}ms {r['put_max_ms']:>6.0f}ms", flush=True)
        print("delivered, all rounds: " + ", ".join(f"{v} {sum(d) / len(d):.1%}" for v, d in totals.items()))


if __name__ == "__main__":
    main()
