"""A secured router for tests: the PKI of deploy/make-certs.sh, the router it configures, and the check
that a denied sample never arrives (a denied put is dropped silently at the router)."""

from __future__ import annotations

import re
import subprocess
import sys
import threading
import time
from pathlib import Path

from shared.keys import Keys
from tests.helpers.inbox import Inbox
from tests.helpers.processes import REPO, stop_process

KEYS = Keys()
ROLES = ("camera", "reasoner", "arm", "operator", "recorder", "viewer")


def make_pki(out: Path, *names: str) -> Path:
    subprocess.run(["bash", str(REPO / "deploy" / "make-certs.sh"), str(out), *names], check=True,
                   capture_output=True, text=True, timeout=120)
    return out


class LogLines:
    """A process's log (its stderr), drained by a thread so the process never blocks on a full pipe, and
    searchable: :meth:`wait_for` waits for a line matching a pattern."""

    def __init__(self, stream) -> None:
        self.lines: list[str] = []
        self._cond = threading.Condition()
        threading.Thread(target=self._drain, args=(stream,), daemon=True).start()

    def _drain(self, stream) -> None:
        for line in stream:
            with self._cond:
                self.lines.append(line.rstrip("\n"))
                self._cond.notify_all()

    def matching(self, pattern: str) -> list[str]:
        with self._cond:
            return [line for line in self.lines if re.search(pattern, line)]

    def wait_for(self, pattern: str, *, timeout_s: float = 10.0) -> str:
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while not (found := [line for line in self.lines if re.search(pattern, line)]):
                if not self._cond.wait(deadline - time.monotonic()) and time.monotonic() >= deadline:
                    raise AssertionError(f"no log line matches {pattern!r}; the log:\n" + "\n".join(self.lines))
            return found[0]


def start_secured_router(pki: Path, endpoint: str, *flags: str, config: str = "router.json5") -> subprocess.Popen:
    """The router of ``pki/config`` on ``endpoint`` (more ``flags`` of ``oracle-grasp router``); its log is
    ``router.log`` (a :class:`LogLines`)."""
    router = subprocess.Popen([sys.executable, "-m", "shared.cli", "router", "--config", str(pki / config),
                               "--listen", endpoint, *flags], cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    line = router.stdout.readline()
    if not line.startswith("router ready"):
        router.kill()
        raise RuntimeError(f"the router did not start: {line!r} {router.stderr.read()}")
    router.log = LogLines(router.stderr)
    return router


def stop_secured_router(router: subprocess.Popen) -> None:
    """Stop a router of :func:`start_secured_router`; its stderr is ``router.log``'s alone to read."""
    stop_process(router, timeout_s=10, read_output=False)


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
