"""A router process and two client processes on loopback: pub/sub, a
queryable answered through the router, liveliness seen and lost, and
malformed samples dropped while good ones keep flowing."""

from __future__ import annotations

import os

import zenoh

from shared import codec
from shared.keys import Keys
from shared.messages import ArmCommand, Grasp, Header, PickResult
from tests.helpers.inbox import Inbox
from tests.helpers.processes import start_peer

KEYS = Keys()


def test_pubsub_query_liveliness_through_router(zenoh_router, client_session):
    alive = Inbox(client_session, KEYS.alive("testpeer", "*"), liveliness=True)
    results = Inbox(client_session, KEYS.arm_result("test"), PickResult)
    peer = start_peer(zenoh_router.endpoint, "p1")
    try:
        key, _, kind = alive.get()
        assert key == "oracle/alive/testpeer/p1" and kind == zenoh.SampleKind.PUT

        # Random bytes first: the peer counts and drops them, then still answers a good command.
        client_session.put(KEYS.arm_command("test"), os.urandom(300))
        client_session.put(KEYS.arm_command("test"), b"\x81\xa6schema\xa9oracle.No")
        cmd = ArmCommand(header=Header.now(), command="pick", request_id="r-42")
        # The peer's subscription may still be propagating through the router: repeat until answered.
        for _ in range(50):
            client_session.put(KEYS.arm_command("test"), codec.encode(cmd), encoding=codec.zenoh_encoding(cmd))
            try:
                _, result, _ = results.get(timeout_s=0.2)
                break
            except Exception:
                continue
        else:
            raise AssertionError("peer never answered")
        assert result.request_id == "r-42"
        assert result.reason == "malformed so far: 2"

        replies = list(client_session.get("oracle/grasp/**", timeout=5))
        grasps = [codec.decode(r.ok.payload.to_bytes(), Grasp) for r in replies if r.ok is not None]
        assert [g.header.seq for g in grasps] == [7]
        assert grasps[0].pixel == (320.0, 240.0)

        peer.kill()  # no goodbye: the router must notice the dead process
        key, _, kind = alive.get(timeout_s=15)
        assert key == "oracle/alive/testpeer/p1" and kind == zenoh.SampleKind.DELETE
    finally:
        peer.kill()
        peer.wait()
        alive.close()
        results.close()


def test_malformed_counter_logs_once_per_key_then_rate_limits(caplog):
    import logging

    from shared.malformed import MalformedCounter

    counter = MalformedCounter(logging.getLogger("t"), interval_s=3600)
    with caplog.at_level(logging.WARNING, logger="t"):
        for _ in range(50):
            counter.record("oracle/a", ValueError("bad"))
        counter.record("oracle/b", ValueError("bad"))
    assert counter.counts() == {"oracle/a": 50, "oracle/b": 1}
    assert [r.getMessage().split(" (")[0] for r in caplog.records] == [
        "dropped malformed sample on oracle/a", "dropped malformed sample on oracle/b"]


def test_clients_resume_quickly_after_a_router_restart():
    # The cell's retry settings (CELL_RETRY) cap the reconnect backoff at 250 ms;
    # Zenoh's default caps at 4 s. Declarations come back by themselves.
    import queue
    import time

    from shared.clients.launcher import free_port
    from shared.session import ZenohSettings, open_session
    from tests.helpers.processes import start_router

    port = free_port()
    router = start_router(port)
    settings = ZenohSettings(mode="client", connect=(f"tcp/127.0.0.1:{port}",))
    got: queue.Queue = queue.Queue()
    with open_session(settings) as sub_side, open_session(settings) as pub_side:
        sub = sub_side.declare_subscriber("oracle/test/restart", lambda s: got.put(s.payload.to_bytes()))

        def flowing(within_s: float) -> float:
            start = time.monotonic()
            while time.monotonic() - start < within_s:
                pub_side.put("oracle/test/restart", b"x")
                try:
                    got.get(timeout=0.05)
                    return time.monotonic() - start
                except queue.Empty:
                    continue
            raise AssertionError(f"nothing arrived within {within_s} s")

        flowing(5.0)
        router.stop()
        time.sleep(3.0)  # the outage itself (not a synchronisation): long enough for a default backoff to reach 4 s
        router = start_router(port)
        try:
            assert flowing(5.0) < 1.0
        finally:
            sub.undeclare()
            router.stop()


def test_an_invalid_prefix_is_a_config_error_naming_the_flag():
    import pytest

    from shared.errors import ConfigError
    from shared.session import ZenohSettings

    with pytest.raises(ConfigError, match=r"--prefix: invalid prefix 'lab/\*'"):
        ZenohSettings(prefix="lab/*")
