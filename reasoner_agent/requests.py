"""The grasp requests waiting for the reasoner's worker, in arrival order.

Requests arrive on a Zenoh thread and are served one at a time on the
worker thread (never in a Zenoh callback). The queue is bounded: beyond
``max_pending`` a request is refused, and the refusal too is answered by
the worker, after the job in progress. Each request's deadline is turned
into this machine's wall clock when it arrives (:func:`local_deadline_ns`).
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

from shared.messages import GraspRequest

# Refusals held for the worker to answer; beyond this many (a flood) the oldest go unanswered
# (each refusal is logged and counted when it comes).
MAX_REFUSED = 1024


@dataclass
class Pending:
    request: GraspRequest
    received_s: float  # monotonic
    deadline_ns: int = 0  # wall clock here; 0 = none


def local_deadline_ns(request: GraspRequest, *, received_wall_ns: int) -> int:
    """The request's deadline on this machine's wall clock: the budget it was
    given (deadline minus its header's wall time) counted from its arrival.
    A replayed request (old wall times) so gets the budget it had live, and
    the requester's clock need not agree with this one. 0 = none."""
    if not request.deadline_wall_ns:
        return 0
    if request.header.wall_ns <= 0:
        return request.deadline_wall_ns  # no time of making: the deadline as it stands
    return received_wall_ns + (request.deadline_wall_ns - request.header.wall_ns)


class RequestQueue:
    """Thread-safe: :meth:`offer` from Zenoh threads, the rest from the worker.
    :meth:`notify` wakes a worker waiting in :meth:`next` for other work
    (a new frame in continuous mode, a stop)."""

    def __init__(self, *, max_pending: int, log: logging.Logger) -> None:
        self.max_pending = max_pending
        self.log = log
        self.dropped = 0  # requests refused for a full queue
        self._pending: deque[Pending] = deque()
        self._refused: deque[GraspRequest] = deque(maxlen=MAX_REFUSED)
        self._cond = threading.Condition()

    def offer(self, key: str, request: GraspRequest, *, received_wall_ns: int | None = None) -> None:
        """Queue ``request`` (received on ``key`` at ``received_wall_ns``, default now), or hold it as refused
        when the queue is full."""
        with self._cond:
            if len(self._pending) >= self.max_pending:
                self.dropped += 1
                self.log.warning("reasoner: %d requests pending; refusing %r from %s",
                                 len(self._pending), request.request_id, key)
                self._refused.append(request)
            else:
                self._pending.append(Pending(request=request, received_s=time.monotonic(),
                                             deadline_ns=local_deadline_ns(
                    request, received_wall_ns=received_wall_ns or time.time_ns())))
            self._cond.notify_all()

    def __len__(self) -> int:
        with self._cond:
            return len(self._pending)

    def notify(self) -> None:
        with self._cond:
            self._cond.notify_all()

    def has_refused(self) -> bool:
        with self._cond:
            return bool(self._refused)

    def pop_refused(self) -> GraspRequest | None:
        """The oldest refused request not answered yet (None: none)."""
        with self._cond:
            return self._refused.popleft() if self._refused else None

    def next(self, *, other_work: Callable[[], bool], timeout_s: float) -> Pending | None:
        """The oldest pending request, waiting up to ``timeout_s`` for one; None
        at once when refusals wait to be answered or ``other_work()`` is true."""
        with self._cond:
            self._cond.wait_for(lambda: self._pending or self._refused or other_work(), timeout=timeout_s)
            if self._refused or not self._pending:
                return None
            return self._pending.popleft()
