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
import zenoh

from reasoner_agent.oracles.fakes.server import FakeLmmServer
from shared.clients.synthetic import SyntheticWorkcell, synthetic_frame
from shared.keys import Keys
from shared.messages import Grasp
from shared.pool_messages import GraspClaim
from shared.session import AgentRuntime
from tests.helpers.inbox import Inbox
from tests.helpers.pool import wait_members
from tests.helpers.processes import REPO, agent_env

KEYS = Keys()


def start_reasoner(endpoint: str, base_url: str, ident: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "reasoner_agent", "--mode", "client", "--connect", endpoint, "--ident", ident,
         "--oracle", "openai", "--base-url", base_url, "--model", "fake-vision", "--no-overlay"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=REPO, env=agent_env())


@contextmanager
def reasoner_processes(endpoint: str, base_url: str, idents: list[str]):
    """The reasoners, by ident; a test may replace one (a restart): the dict's processes are stopped."""
    procs: dict[str, subprocess.Popen] = {}
    try:
        for ident in idents:
            procs[ident] = start_reasoner(endpoint, base_url, ident)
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


class StreamingCamera(threading.Thread):
    """A camera at 5 Hz: a fresh synthetic frame every 0.2 s, so a reasoner that (re)joins has one to run on."""

    def __init__(self, rt, camera: str) -> None:
        super().__init__(daemon=True)
        self.rt, self.camera, self.stop = rt, camera, threading.Event()

    def run(self) -> None:
        seq = 0
        while not self.stop.is_set():
            seq += 1
            self.rt.put(KEYS.camera_rgbd(self.camera), synthetic_frame(self.camera, seq=seq, stamp_ns=time.time_ns()))
            self.stop.wait(0.2)  # the camera's rate, not synchronisation


def test_a_lone_reasoner_killed_mid_request_and_back_is_asked_again(client_settings, zenoh_router):
    """The only reasoner is SIGKILLed 0.1 s into the request and started again 2.6 s later: the requester asks
    it again when its token is back, and the grasp comes well within the budget."""
    with ExitStack() as stack:
        server = stack.enter_context(FakeLmmServer(delay_s=0.3))
        rt = stack.enter_context(AgentRuntime(role="cell", ident="fault-test", settings=client_settings,
                                              handle_signals=False))
        claims = Inbox(rt.session, KEYS.pool_claim("*"), GraspClaim)
        procs = stack.enter_context(reasoner_processes(zenoh_router.endpoint, server.base_url, ["ra"]))
        wait_members(rt.session, 1)
        camera = StreamingCamera(rt, "cellcam")
        camera.start()
        stack.callback(camera.stop.set)
        fault: dict[str, float] = {}

        def kill_and_restart() -> None:
            claims.wait_for(lambda k, c, _: c.request_id == "pick#1", timeout_s=60)
            camera.stop.wait(0.1)  # the fault's schedule: 0.1 s into the request
            procs["ra"].kill()
            procs["ra"].wait()
            camera.stop.wait(2.6)  # back 2.6 s later
            tokens = Inbox(rt.session, KEYS.pool_member("ra"), liveliness=True)
            procs["ra"] = start_reasoner(zenoh_router.endpoint, server.base_url, "ra")
            fault["restarted"] = time.monotonic()
            tokens.wait_for(lambda k, v, kind: kind == zenoh.SampleKind.PUT, timeout_s=60)
            fault["back"] = time.monotonic()
            tokens.close()

        killer = threading.Thread(target=kill_and_restart, daemon=True)
        killer.start()
        asked = time.monotonic()
        grasp = SyntheticWorkcell(rt, camera="cellcam").client.request_grasp(
            not_before_ns=time.time_ns(), timeout_s=60, request_id="pick#1")
        answered = time.monotonic()
        killer.join(10)
    assert grasp.status == "ok" and grasp.attempt >= 1, grasp
    print(f"\nlone reasoner killed 0.1 s into a request, back 2.6 s later: asked again (attempt {grasp.attempt}); "
          f"grasp {answered - fault['back']:.2f} s after its token was back ({answered - fault['restarted']:.2f} s after "
          f"the restart), {answered - asked:.2f} s after the request")
