"""Whether an arm is on the bus, for a client waiting on its answer: its liveliness token, forgiven a short
absence (a router restart, a link lost and back: every token goes with the session and comes back)."""

from __future__ import annotations

import threading
import time

import zenoh

from shared.clients.client import StepTimeout
from shared.session import AgentRuntime


class NoArm(StepTimeout):
    """No arm of that name is on the bus, or it left while we waited."""


class ArmPresence:
    """Whether the arm's liveliness token is on the bus, from a liveliness subscriber with history. A token
    that goes and comes back within ``grace_s`` (a router restart, a link lost and back: every token of the
    bus goes with the session) is the arm still there."""

    def __init__(self, rt: AgentRuntime, arm: str, *, grace_s: float) -> None:
        self.arm, self.key, self.grace_s = arm, rt.keys.alive("arm", arm), grace_s
        self._session = rt.session
        self._present = self._seen = self._back = False
        self._gone_s = 0.0  # monotonic time the token went
        self._cond = threading.Condition()
        rt.declare(rt.session.liveliness().declare_subscriber(self.key, self._on_token, history=True))

    def _on_token(self, sample: zenoh.Sample) -> None:
        with self._cond:
            present = sample.kind == zenoh.SampleKind.PUT
            self._back |= present and self._seen and not self._present
            self._present = present
            self._seen |= present
            self._gone_s = time.monotonic()
            self._cond.notify_all()

    def wait(self, timeout_s: float) -> None:
        """Return once the arm is there; raise NoArm after ``timeout_s``."""
        with self._cond:
            if not self._cond.wait_for(lambda: self._present, timeout_s):
                raise NoArm(f"no arm {self.arm!r} on the bus within {timeout_s:g} s (no liveliness token on "
                            f"{self.key}); start one with: oracle-grasp arm --arm {self.arm}")

    def came_back(self) -> bool:
        """True once after the token came back (a result put meanwhile may have been lost)."""
        with self._cond:
            back, self._back = self._back, False
            return back

    def check(self) -> None:
        """Raise NoArm if the arm left the bus and did not come back within the grace (a watchdog while
        waiting for its answer). While this session has lost its router the arm's absence says nothing:
        the grace starts again once it is back."""
        connected = self._connected()
        with self._cond:
            if self._present:
                return
            if not connected:
                self._gone_s = time.monotonic()
            elif time.monotonic() - self._gone_s > self.grace_s:
                raise NoArm(f"arm {self.arm!r} left the bus before answering and was not back within "
                            f"{self.grace_s:g} s (--arm-timeout)")

    def _connected(self) -> bool:
        info = self._session.info
        return bool(list(info.routers_zid()) or list(info.peers_zid()))
