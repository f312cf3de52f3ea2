"""The bus client's mailboxes: waits take messages, the newest stays known."""

from __future__ import annotations

import pytest

from shared.clients.client import StepTimeout, _Mailbox


def test_wait_takes_messages_but_latest_survives():
    # A request's not_before comes from the latest SimState; a reset's wait
    # taking that state must not make the client forget it (it would ask for
    # "any frame since t=0" and get one of the previous scene).
    box = _Mailbox(lambda: None)
    for i in range(3):
        box.put("k", i)
    assert box.wait(lambda m: m == 2, 1.0, "two") == 2
    assert box.latest() == 2
    with pytest.raises(StepTimeout):
        box.wait(lambda m: True, 0.01, "anything")


def test_watchdog_runs_while_waiting():
    calls = []

    def watchdog():
        calls.append(1)
        raise RuntimeError("agent died")

    with pytest.raises(RuntimeError, match="agent died"):
        _Mailbox(watchdog).wait(lambda m: True, 5.0, "never")
    assert calls == [1]
