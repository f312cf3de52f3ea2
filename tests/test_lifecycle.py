"""An agent process stops within 2 s on SIGINT and SIGTERM, every time
(the zenoh-python exit-hang pitfall: sessions must always be closed)."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import pytest

from tests.conftest import REPO, agent_env

RUNS = 20


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_agent_stops_within_2s(zenoh_router, sig):
    for run in range(RUNS // 2):
        proc = subprocess.Popen(
            [sys.executable, "-m", "tests.helpers.bus_peer", "--mode", "client", "--connect", zenoh_router.endpoint,
             "--ident", f"l{run}"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO, env=agent_env(),
        )
        assert proc.stdout.readline().strip() == "ready"
        start = time.monotonic()
        proc.send_signal(sig)
        try:
            rc = proc.wait(timeout=2.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
            pytest.fail(f"run {run}: still running 2 s after {sig.name}")
        assert rc == 0, proc.stderr.read()
        assert time.monotonic() - start < 2.0
