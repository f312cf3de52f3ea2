"""Agent processes stop within 2 s on SIGINT and SIGTERM, every time
(the zenoh-python exit-hang pitfall: sessions must always be closed)."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import pytest

from shared.keys import Keys
from tests.helpers.processes import REPO, agent_env

RUNS = 20
STOP_WITHIN_S = 2.0
# Real agents, each with its callback subscribers, queryables and tokens declared.
AGENTS = {
    "reasoner": (["reasoner", "--oracle", "geometric"], "reasoner"),
    "arm": (["arm", "--realtime", "0", "--unsigned"], "arm"),
    "camera": (["camera", "--source", "mujoco", "--world", "cell", "--camera", "overhead"], "camera"),
    "record": (["record", "-o", "{tmp}/run{run}.mcap"], "recorder"),
    "router": (["router", "--listen", "{free}"], "router"),
}


def stop_and_time(proc: subprocess.Popen, sig: signal.Signals) -> float:
    start = time.monotonic()
    proc.send_signal(sig)
    try:
        rc = proc.wait(timeout=STOP_WITHIN_S)
    except subprocess.TimeoutExpired:
        # SIGABRT makes faulthandler (on in lifecycle_env) print every thread's stack: the failure says where it hung.
        proc.send_signal(signal.SIGABRT)
        _, err = proc.communicate(timeout=10)
        pytest.fail(f"still running {STOP_WITHIN_S} s after {sig.name}; its threads:\n{err}")
    assert rc in (0, 130), proc.stderr.read() if proc.stderr else rc
    return time.monotonic() - start


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_test_agent_stops_within_2s_every_time(zenoh_router, sig):
    for run in range(RUNS // 2):
        proc = subprocess.Popen(
            [sys.executable, "-m", "tests.helpers.bus_peer", "--mode", "client", "--connect", zenoh_router.endpoint,
             "--ident", f"l{run}"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO, env=lifecycle_env(),
        )
        assert proc.stdout.readline().strip() == "ready"
        assert stop_and_time(proc, sig) < STOP_WITHIN_S


def lifecycle_env() -> dict[str, str]:
    return {**agent_env(), "PYTHONFAULTHANDLER": "1"}


def alive(session, key: str) -> bool:
    return any(r.ok is not None for r in session.liveliness().get(key, timeout=1.0))


def run_agent_cycles(name: str, runs: int, zenoh_router, client_session, tmp_path) -> None:
    argv, role = AGENTS[name]
    from shared.clients.launcher import free_port

    for run in range(runs):
        args = [a.format(tmp=tmp_path, run=run, free=f"tcp/127.0.0.1:{free_port()}") for a in argv]
        if name != "router":
            args[1:1] = ["--mode", "client", "--connect", zenoh_router.endpoint]
        key = Keys().alive(role, "*")
        deadline = time.monotonic() + 30
        # The previous run's token must be gone first, or it would pass for this
        # run's and the signal would land while the new process is still starting.
        while name != "router" and alive(client_session, key):
            assert time.monotonic() < deadline, f"the previous {name}'s token never went away"
        proc = subprocess.Popen([sys.executable, "-m", "shared.cli", *args], cwd=REPO, env=lifecycle_env(),
                                stdout=subprocess.PIPE if name == "router" else subprocess.DEVNULL,
                                stderr=subprocess.PIPE, text=True)
        if name != "router":
            while not alive(client_session, key):
                assert proc.poll() is None, proc.stderr.read()
                assert time.monotonic() < deadline, f"{name} never came up"
        else:  # a second router is not reachable from our session: it says when it listens
            line = proc.stdout.readline()
            assert line.startswith("router ready"), (line, proc.stderr.read() if proc.poll() is not None else "")
        sig = signal.SIGINT if run % 2 == 0 else signal.SIGTERM
        assert stop_and_time(proc, sig) < STOP_WITHIN_S


@pytest.mark.parametrize("name", sorted(AGENTS))
def test_real_agent_stops_on_sigint_and_sigterm(name, zenoh_router, client_session, tmp_path):
    run_agent_cycles(name, 2, zenoh_router, client_session, tmp_path)


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(AGENTS))
def test_real_agent_stops_within_2s_20_times(name, zenoh_router, client_session, tmp_path):
    run_agent_cycles(name, RUNS, zenoh_router, client_session, tmp_path)
