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


class MalformedCounter:
    """Counts malformed samples per key; logs the first one of each key at
    once, then at most one summary line per key every ``interval_s``."""

    def __init__(self, log: logging.Logger, *, interval_s: float = LOG_INTERVAL_S,
                 what: str = "malformed sample") -> None:
        self._log = log
        self._interval_s = interval_s
        self._what = what
        self._counts: Counter[str] = Counter()
        self._last_log: dict[str, float] = {}
        self._lock = threading.Lock()

    def record(self, key: str, error: Exception) -> None:
        now = time.monotonic()
        with self._lock:
            if key not in self._counts and len(self._counts) >= MAX_KEYS:
                key = OTHER_KEYS
            self._counts[key] += 1
            count = self._counts[key]
            last = self._last_log.get(key)
            due = last is None or now - last >= self._interval_s
            if due:
                self._last_log[key] = now
        if due:
            self._log.warning("dropped %s on %s (%d so far): %s", self._what, key, count, error)

    def total(self) -> int:
        with self._lock:
            return sum(self._counts.values())

    def counts(self) -> dict[str, int]:
        with self._lock:
            return dict(self._counts)


class ErrorLog:
    """Counts failures per kind (a command, a job); logs the first of each kind with its
    traceback at once, then at most one line per kind every ``interval_s``: a flood of
    bad commands costs a few log lines, not a disk."""

    def __init__(self, log: logging.Logger, *, interval_s: float = LOG_INTERVAL_S) -> None:
        self._log = log
        self._interval_s = interval_s
        self._counts: Counter[str] = Counter()
        self._last_log: dict[str, float] = {}
        self._lock = threading.Lock()

    def record(self, kind: str, message: str) -> None:
        """Call from an ``except`` block: ``message`` and the exception being handled."""
        now = time.monotonic()
        with self._lock:
            self._counts[kind] += 1
            count = self._counts[kind]
            last = self._last_log.get(kind)
            if last is not None and now - last < self._interval_s:
                return
            self._last_log[kind] = now
        if last is None:
            self._log.exception("%s", message)
        else:
            self._log.error("%s (%d %s failures so far)", message, count, kind, exc_info=False)

    def counts(self) -> dict[str, int]:
        with self._lock:
            return dict(self._counts)
