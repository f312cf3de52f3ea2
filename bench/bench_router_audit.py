"""What the router's access log costs: small messages through the secured router with it on and off.

    .venv/bin/python bench/bench_router_audit.py [--seconds 4] [--rounds 2]

With access control on, Zenoh writes one line per decision (allowed ones too) when its access-control
target is at TRACE, which the router's access log needs (shared.router_audit). Here the arm's identity
floods 200-byte puts on a sim state key as fast as it can, through `oracle-grasp router` over mutual TLS
with the PKI and ACL of deploy/make-certs.sh, to a recorder; printed per run: puts offered and samples
delivered per second, and the router's CPU seconds, with the access log on (the default) and off
(`--no-access-log`), side by side. The cell's own traffic is ~10^3 messages per second.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from shared.clients.launcher import free_port  # noqa: E402
from shared.session import ZenohSettings, open_session  # noqa: E402

KEY = "oracle/sim/bench/state"
PAYLOAD = b"x" * 200


def router_cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def measure(pki: Path, *, access_log: bool, seconds: float) -> dict[str, float]:
    endpoint = f"tls/127.0.0.1:{free_port()}"
    flags = [] if access_log else ["--no-access-log"]
    router = subprocess.Popen([sys.executable, "-m", "shared.cli", "router", "--config", str(pki / "router.json5"),
                               "--listen", endpoint, *flags], cwd=REPO, stdout=subprocess.PIPE,
                              stderr=subprocess.DEVNULL, text=True)
    try:
        if not router.stdout.readline().startswith("router ready"):
            raise SystemExit("the router did not start")

        def session(role: str):
            return open_session(ZenohSettings(connect=(endpoint,), config_file=str(pki / f"{role}.json5")))

        with session("arm") as arm, session("recorder") as recorder:
            got, first = [0], threading.Event()

            def on_sample(_sample) -> None:
                got[0] += 1
                first.set()

            sub = recorder.declare_subscriber(KEY, on_sample)
            pub = arm.declare_publisher(KEY)
            while not first.is_set():  # until the route is up
                pub.put(PAYLOAD)
                first.wait(0.05)
            cpu0, got[0], sent, start = router_cpu_s(router.pid), 0, 0, time.monotonic()
            while time.monotonic() - start < seconds:
                for _ in range(100):
                    pub.put(PAYLOAD)
                sent += 100
            elapsed = time.monotonic() - start
            delivered = got[0]
            cpu = router_cpu_s(router.pid) - cpu0
            pub.undeclare()
            sub.undeclare()
    finally:
        router.terminate()
        router.wait(10)
    return {"offered": sent / elapsed, "delivered": delivered / elapsed, "cpu_s": cpu}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seconds", type=float, default=4.0)
    p.add_argument("--rounds", type=int, default=2)
    args = p.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        pki = Path(tmp) / "pki"
        subprocess.run(["bash", str(REPO / "deploy" / "make-certs.sh"), str(pki), "localhost", "127.0.0.1"],
                       check=True, capture_output=True)
        print(f"200-byte puts for {args.seconds:g} s, arm -> router (mTLS + ACL) -> recorder")
        print(f"{'round':>5} {'access log':>10} {'offered/s':>10} {'delivered/s':>11} {'router cpu':>10}")
        for rnd in range(1, args.rounds + 1):
            for on in (True, False):
                r = measure(pki, access_log=on, seconds=args.seconds)
                print(f"{rnd:>5} {'on' if on else 'off':>10} {r['offered']:>10.0f} {r['delivered']:>11.0f} "
                      f"{r['cpu_s']:>9.1f}s", flush=True)


if __name__ == "__main__":
    main()
