"""Waiting on bus traffic in tests without sleeps: samples land in a queue."""

from __future__ import annotations

import queue
import time
from typing import Any, Callable

import zenoh

from shared import codec


class Inbox:
    """Collects samples of a key expression; ``get`` waits for the next one."""

    def __init__(self, session: zenoh.Session, key: str, cls: type | None = None, *, liveliness: bool = False) -> None:
        self._q: queue.Queue[tuple[str, Any, Any]] = queue.Queue()
        self._cls = cls

        def on_sample(sample: zenoh.Sample) -> None:
            payload = sample.payload.to_bytes()
            value = codec.decode(payload, cls) if cls is not None and sample.kind == zenoh.SampleKind.PUT else payload
            self._q.put((str(sample.key_expr), value, sample.kind))

        if liveliness:
            self._sub = session.liveliness().declare_subscriber(key, on_sample, history=True)
        else:
            self._sub = session.declare_subscriber(key, on_sample)

    def get(self, timeout_s: float = 10.0) -> tuple[str, Any, Any]:
        """(key, decoded message or bytes, zenoh.SampleKind); raises TimeoutError when none came
        in ``timeout_s``, as :meth:`wait_for` does: one timeout exception for the Inbox."""
        try:
            return self._q.get(timeout=timeout_s)
        except queue.Empty:
            raise TimeoutError(f"no sample within {timeout_s} s") from None

    def wait_for(self, predicate: Callable[[str, Any, Any], bool], timeout_s: float = 10.0) -> tuple[str, Any, Any]:
        deadline = time.monotonic() + timeout_s
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError("no matching sample in time")
            try:
                item = self._q.get(timeout=left)
            except queue.Empty:
                raise TimeoutError("no matching sample in time") from None
            if predicate(*item):
                return item

    def close(self) -> None:
        self._sub.undeclare()
