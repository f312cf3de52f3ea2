"""Counting and logging malformed samples without flooding the log."""

from __future__ import annotations

import logging
import threading
import time
from collections import Counter

LOG_INTERVAL_S = 10.0


class MalformedCounter:
    """Counts malformed samples per key; logs the first one of each key at
    once, then at most one summary line per key every ``interval_s``."""

    def __init__(self, log: logging.Logger, *, interval_s: float = LOG_INTERVAL_S) -> None:
        self._log = log
        self._interval_s = interval_s
        self._counts: Counter[str] = Counter()
        self._last_log: dict[str, float] = {}
        self._lock = threading.Lock()

    def record(self, key: str, error: Exception) -> None:
        now = time.monotonic()
        with self._lock:
            self._counts[key] += 1
            count = self._counts[key]
            last = self._last_log.get(key)
            due = last is None or now - last >= self._interval_s
            if due:
                self._last_log[key] = now
        if due:
            self._log.warning("dropped malformed sample on %s (%d so far): %s", key, count, error)

    def total(self) -> int:
        with self._lock:
            return sum(self._counts.values())

    def counts(self) -> dict[str, int]:
        with self._lock:
            return dict(self._counts)
