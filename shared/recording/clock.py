"""Playback time: recording time mapped to the wall clock at a rate, with pause."""

from __future__ import annotations

import threading
import time
from typing import Callable

# Longest single wait: bounds how late a stop or a pause is noticed.
MAX_WAIT_S = 0.05


class PlaybackClock:
    """Recording time ``log_ns`` is due at ``origin_wall + (log_ns - origin_log) / rate``.
    Pausing freezes recording time; resuming shifts the origin by the pause."""

    def __init__(self, *, rate: float, paused: bool = False, clock: Callable[[], float] = time.monotonic) -> None:
        if rate <= 0:
            raise ValueError(f"rate {rate}: expected > 0")
        self.rate = rate
        self._clock = clock
        self._cond = threading.Condition()
        self._origin_log_ns = 0
        self._origin_wall = clock()
        self._paused_at: float | None = self._origin_wall if paused else None

    def anchor(self, log_ns: int) -> None:
        """Recording time ``log_ns`` is now (or when resumed, if paused)."""
        with self._cond:
            now = self._clock()
            self._origin_log_ns = log_ns
            self._origin_wall = now
            if self._paused_at is not None:
                self._paused_at = now

    @property
    def paused(self) -> bool:
        return self._paused_at is not None

    def position_ns(self) -> int:
        """The recording time being played now."""
        with self._cond:
            now = self._paused_at if self._paused_at is not None else self._clock()
            return self._origin_log_ns + int((now - self._origin_wall) * self.rate * 1e9)

    def toggle(self) -> bool:
        """Pause or resume; returns True when now paused."""
        with self._cond:
            now = self._clock()
            if self._paused_at is None:
                self._paused_at = now
            else:
                self._origin_wall += now - self._paused_at
                self._paused_at = None
            self._cond.notify_all()
            return self._paused_at is not None

    def wait_until(self, log_ns: int, stop: threading.Event, *, timeout_s: float | None = None) -> bool:
        """Block until ``log_ns`` is due (True); False when ``stop`` was set
        or ``timeout_s`` passed first."""
        deadline = None if timeout_s is None else self._clock() + timeout_s
        with self._cond:
            while not stop.is_set() and (deadline is None or self._clock() < deadline):
                if self._paused_at is not None:
                    self._cond.wait(MAX_WAIT_S)
                    continue
                due = self._origin_wall + (log_ns - self._origin_log_ns) / self.rate / 1e9
                delay = due - self._clock()
                if delay <= 0:
                    return True
                self._cond.wait(min(delay, MAX_WAIT_S))
            return False
