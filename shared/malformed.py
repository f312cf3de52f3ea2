"""Counting and logging malformed samples and failed jobs without flooding the log."""

from __future__ import annotations

import logging
import threading
import time
from collections import Counter

LOG_INTERVAL_S = 10.0
# Keys counted one by one; past this many (a flood of invented names) the rest share one count.
MAX_KEYS = 256
OTHER_KEYS = "(other keys)"


class Throttle:
    """Counts events per key and says when one is due for a log line: the first of each key at once,
    then at most one every ``interval_s``. Past ``max_keys`` keys (a flood of invented names) the
    rest share one count, so memory stays bounded."""

    def __init__(self, *, interval_s: float = LOG_INTERVAL_S, max_keys: int = MAX_KEYS) -> None:
        self._interval_s = interval_s
        self._max_keys = max_keys
        self._counts: Counter = Counter()
        self._last_log: dict = {}
        self._lock = threading.Lock()

    def hit(self, key) -> tuple[object, int, bool]:
        """Count one event: (the key it was counted under, its count so far, whether to log it now)."""
        now = time.monotonic()
        with self._lock:
            if key not in self._counts and len(self._counts) >= self._max_keys:
                key = OTHER_KEYS
            self._counts[key] += 1
            last = self._last_log.get(key)
            due = last is None or now - last >= self._interval_s
            if due:
                self._last_log[key] = now
            return key, self._counts[key], due

    def counts(self) -> dict:
        with self._lock:
            return dict(self._counts)


class MalformedCounter:
    """Counts malformed samples per key; logs the first one of each key at
    once, then at most one summary line per key every ``interval_s``."""

    def __init__(self, log: logging.Logger, *, interval_s: float = LOG_INTERVAL_S,
                 what: str = "malformed sample") -> None:
        self._log = log
        self._what = what
        self._throttle = Throttle(interval_s=interval_s)

    def record(self, key: str, error: Exception) -> None:
        key, count, due = self._throttle.hit(key)
        if due:
            self._log.warning("dropped %s on %s (%d so far): %s", self._what, key, count, error)

    def total(self) -> int:
        return sum(self._throttle.counts().values())

    def counts(self) -> dict[str, int]:
        return self._throttle.counts()


class ErrorLog:
    """Counts failures per kind (a command, a job); logs the first of each kind with its
    traceback at once, then at most one line per kind every ``interval_s``: a flood of
    bad commands costs a few log lines, not a disk."""

    def __init__(self, log: logging.Logger, *, interval_s: float = LOG_INTERVAL_S) -> None:
        self._log = log
        self._throttle = Throttle(interval_s=interval_s)

    def record(self, kind: str, message: str) -> None:
        """Call from an ``except`` block: ``message`` and the exception being handled."""
        kind, count, due = self._throttle.hit(kind)
        if not due:
            return
        if count == 1:
            self._log.exception("%s", message)
        else:
            self._log.error("%s (%d %s failures so far)", message, count, kind, exc_info=False)

    def counts(self) -> dict[str, int]:
        return self._throttle.counts()
