"""Bus samples handed from Zenoh's threads to one worker without ever blocking them.

Streams (frames, arm and sim states) keep only the newest sample of each key:
a worker that falls behind skips to the latest instead of queueing, so it
costs the bus nothing and shows what is current. Events (grasps and their
overlays, plans, results, commands, models) queue, up to ``event_depth`` per
key, oldest dropped first: each one is worth showing, and they come a few a
second.
"""

from __future__ import annotations

import itertools
import threading
from collections import Counter, deque
from dataclasses import dataclass

from shared import codec
from shared.messages import ArmState, RgbdFrame, SimState

STREAM_SCHEMAS = frozenset({RgbdFrame.SCHEMA, ArmState.SCHEMA, SimState.SCHEMA})


@dataclass(frozen=True, kw_only=True)
class BusSample:
    key: str
    encoding: str
    payload: bytes
    receive_time_ns: int
    seq: int  # arrival order across keys


def is_stream(encoding: str) -> bool:
    """Frames and states: only the newest matters. Anything else (an overlay
    JPEG, one per grasp, included) is an event."""
    parsed = codec.parse_encoding(encoding)
    return parsed is not None and parsed[0] in STREAM_SCHEMAS


class Mailbox:
    """``put`` from any thread (never blocks for long), ``take`` from the worker."""

    def __init__(self, *, event_depth: int = 64) -> None:
        if event_depth < 1:
            raise ValueError(f"event_depth {event_depth}: expected >= 1")
        self._event_depth = event_depth
        self._pending: dict[str, deque[BusSample]] = {}
        self._stream: dict[str, bool] = {}
        self._cond = threading.Condition()
        self._seq = itertools.count()
        self.received: Counter = Counter()  # key → samples put
        self.superseded: Counter = Counter()  # key → stream samples replaced before the worker took them
        self.overflowed: Counter = Counter()  # key → events dropped past event_depth

    def put(self, key: str, encoding: str, payload: bytes, receive_time_ns: int) -> None:
        with self._cond:
            stream = self._stream.get(key)
            if stream is None:
                stream = self._stream[key] = is_stream(encoding)
            box = self._pending.get(key)
            if box is None:
                box = self._pending[key] = deque(maxlen=1 if stream else self._event_depth)
            if len(box) == box.maxlen:
                (self.superseded if stream else self.overflowed)[key] += 1
            box.append(BusSample(key=key, encoding=encoding, payload=payload, receive_time_ns=receive_time_ns,
                                 seq=next(self._seq)))
            self.received[key] += 1
            self._cond.notify()

    def take(self, *, timeout_s: float) -> list[BusSample]:
        """Everything pending, in arrival order; [] after ``timeout_s`` with nothing."""
        with self._cond:
            if not any(self._pending.values()):
                self._cond.wait(timeout_s)
            taken = [sample for box in self._pending.values() for sample in box]
            for box in self._pending.values():
                box.clear()
        return sorted(taken, key=lambda sample: sample.seq)

    def wake(self) -> None:
        """End a waiting ``take`` now (on stop)."""
        with self._cond:
            self._cond.notify_all()
