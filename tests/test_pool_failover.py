"""Failover in the pool with real reasoner processes: one is SIGKILLed while it serves a request."""

from __future__ import annotations

import collections
import os
import signal
import subprocess
import sys
import threading
import time
from contextlib import ExitStack, contextmanager

import pytest

from reasoner_agent.oracles.fakes.server import FakeLmmServer
from shared.clients.synthetic import SyntheticWorkcell
from shared.keys import Keys
from shared.messages import Grasp
from shared.pool_messages import GraspClaim
from shared.session import AgentRuntime
from tests.helpers.inbox import Inbox
from tests.helpers.pool import wait_members
from tests.helpers.processes import REPO, agent_env

KEYS = Keys()


@contextmanager
def reasoner_processes(endpoint: str, base_url: str, idents: list[str]):
    procs: dict[str, subprocess.Popen] = {}
    try:
        for ident in idents:
            procs[ident] = subprocess.Popen(
                [sys.executable, "-m", "reasoner_agent", "--mode", "client", "--connect", endpoint, "--ident", ident,
                 "--oracle", "openai", "--base-url", base_url, "--model", "fake-vision", "--no-overlay"],
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=REPO, env=agent_env())
        yield procs
    finally:
        for proc in procs.values():
            if proc.poll() is None:
                proc.terminate()
        for proc in procs.values():
            try:
                proc.wait(15)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def kill_claimant_during(cell: SyntheticWorkcell, claims: Inbox, procs: dict, picks: int, kill_at: int):
    """Ask ``picks`` times in a row; SIGKILL the reasoner that claims pick ``kill_at`` (1-based).
    Returns (answers, seconds from the kill to the survivor's claim)."""
    answers, failover = [], []

    def killer() -> None:
        _, claim, _ = claims.wait_for(lambda k, c, _: c.request_id.endswith(f"#{kill_at}"), timeout_s=120)
        os.kill(procs[claim.reasoner].pid, signal.SIGKILL)
        killed = time.monotonic()
        _, again, _ = claims.wait_for(lambda k, c, _: c.request_id == claim.request_id and c.attempt > 0,
                                      timeout_s=60)
        failover.append((claim.reasoner, again.reasoner, time.monotonic() - killed))

    thread = threading.Thread(target=killer, daemon=True)
    thread.start()
    for i in range(1, picks + 1):
        answers.append(cell.ask(timeout_s=60, request_id=f"pick#{i}"))
    thread.join(60)
    return answers, failover


def run_fault(client_settings, zenoh_router, *, picks: int, kill_at: int):
    with ExitStack() as stack:
        server = stack.enter_context(FakeLmmServer(delay_s=0.3))
        rt = stack.enter_context(AgentRuntime(role="cell", ident="fault-test", settings=client_settings,
                                              handle_signals=False))
        grasps = Inbox(rt.session, KEYS.grasp("*"), Grasp)
        claims = Inbox(rt.session, KEYS.pool_claim("*"), GraspClaim)
        procs = stack.enter_context(reasoner_processes(zenoh_router.endpoint, server.base_url, ["ra", "rb"]))
        wait_members(rt.session, 2)
        cell = SyntheticWorkcell(rt, camera="cellcam")
        answers, failover = kill_claimant_during(cell, claims, procs, picks, kill_at)
        counts = collections.Counter()
        with pytest.raises(TimeoutError):  # every grasp on the bus, a second one for a request included
            grasps.wait_for(lambda k, g, _: counts.update([g.request_id]) and False, timeout_s=1.0)
    return answers, failover, counts


def test_a_killed_reasoner_s_request_is_served_by_the_other(client_settings, zenoh_router):
    answers, failover, counts = run_fault(client_settings, zenoh_router, picks=2, kill_at=1)
    assert [a.grasp.status for a in answers] == ["ok", "ok"]
    assert answers[0].grasp.attempt == 1 and answers[1].grasp.attempt == 0
    (dead, survivor, seconds), = failover
    assert dead != survivor and seconds < 2.0
    assert counts == {"pick#1": 1, "pick#2": 1}  # one grasp per request, none lost


@pytest.mark.slow
def test_twenty_picks_with_a_reasoner_killed_midway(client_settings, zenoh_router):
    answers, failover, counts = run_fault(client_settings, zenoh_router, picks=20, kill_at=6)
    assert all(a.grasp.status == "ok" for a in answers) and len(answers) == 20
    assert counts == {f"pick#{i}": 1 for i in range(1, 21)}
    (dead, survivor, seconds), = failover
    assert dead != survivor and seconds < 2.0
    print(f"failover: {seconds * 1000:.0f} ms from the kill of {dead} to the claim by {survivor}")
