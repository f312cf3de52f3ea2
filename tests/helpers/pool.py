"""Waiting on the reasoner pool in tests, on its liveliness tokens (no sleeps)."""

from __future__ import annotations

import time

from shared.keys import Keys
from tests.helpers.inbox import Inbox


def wait_members(session, count: int, *, timeout_s: float = 60.0, keys: Keys | None = None) -> None:
    """Until ``count`` reasoners' pool tokens are up (processes start slowly on a loaded machine)."""
    tokens = Inbox(session, (keys or Keys()).pool_member("*"), liveliness=True)
    deadline, seen = time.monotonic() + timeout_s, set()
    while len(seen) < count:
        seen.add(tokens.get(timeout_s=max(0.01, deadline - time.monotonic()))[0])
    tokens.close()
