"""A secured router for tests: the PKI of deploy/make-certs.sh, the router it configures, and the check
that a denied sample never arrives (a denied put is dropped silently at the router)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from shared.keys import Keys
from tests.helpers.inbox import Inbox
from tests.helpers.processes import REPO

KEYS = Keys()
ROLES = ("camera", "reasoner", "arm", "operator", "recorder", "viewer")


def make_pki(out: Path, *names: str) -> Path:
    subprocess.run(["bash", str(REPO / "deploy" / "make-certs.sh"), str(out), *names], check=True,
                   capture_output=True, text=True, timeout=120)
    return out


def start_secured_router(pki: Path, endpoint: str, *, config: str = "router.json5") -> subprocess.Popen:
    router = subprocess.Popen([sys.executable, "-m", "shared.cli", "router", "--config", str(pki / config),
                               "--listen", endpoint], cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    line = router.stdout.readline()
    if not line.startswith("router ready"):
        router.kill()
        raise RuntimeError(f"the router did not start: {line!r} {router.stderr.read()}")
    return router


def only_allowed_arrive(inbox: Inbox, allowed, denied) -> list[bytes]:
    """Put the denied sample and then the allowed one until the allowed one arrives (routes propagate), then
    once more; returns every payload seen. A denied put is dropped silently, so order is the only witness."""
    seen: list[bytes] = []
    for attempt in range(100):
        denied(b"forged")
        allowed(b"real")
        try:
            seen.append(inbox.get(timeout_s=0.1)[1])
            break
        except Exception:  # queue.Empty: not routed yet
            continue
    else:
        raise AssertionError("the allowed sample never arrived")
    denied(b"forged")
    allowed(b"last")
    while seen[-1] != b"last":
        seen.append(inbox.get(timeout_s=5)[1])
    return seen
