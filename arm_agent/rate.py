"""A fixed publishing schedule for state streams, ticked from the sim loop.

The sim loop ticks at its control rate (every 4 ms of sim time, paced to the
wall clock or faster); a stream such as ArmState at 60 Hz is due on a fixed
grid of wall times ``t0 + k / rate_hz``. A tick that comes after a due time
publishes and the next due time stays on the grid, so the lateness of one
tick is not added to every period (throttling by "time since the last
sample" would give 1 / ceil(period / tick): 50 Hz for 60 Hz at a 4-ms tick).
A tick that finds the stream behind by a few periods (a stall under load)
publishes on each of the next ticks until it is back on the grid; after a
stall longer than ``max_lag_s`` the grid restarts from now, so a long pause
ends in a short catch-up, never a flood.
"""

from __future__ import annotations

from shared.errors import ConfigError


class RateTimer:
    """``due(now_s)`` is True when the stream should publish at wall time ``now_s`` (s, any monotonic clock)."""

    def __init__(self, rate_hz: float, *, max_lag_s: float = 0.1) -> None:
        if max_lag_s < 0:
            raise ConfigError(f"max_lag_s: expected >= 0 s, got {max_lag_s}")
        self.max_lag_s = max_lag_s
        self._period = 0.0
        self._next: float | None = None
        self.rate_hz = rate_hz

    @property
    def rate_hz(self) -> float:
        return 1.0 / self._period

    @rate_hz.setter
    def rate_hz(self, rate_hz: float) -> None:
        if not rate_hz > 0:
            raise ConfigError(f"rate_hz: expected a positive rate, got {rate_hz}")
        period = 1.0 / rate_hz
        if self._next is not None and period < self._period:
            # Speeding up (idle -> moving) must not wait out the old, longer period.
            self._next -= self._period - period
        self._period = period

    def due(self, now_s: float) -> bool:
        if self._next is None:
            self._next = now_s + self._period
            return True
        if now_s < self._next:
            return False
        if now_s - self._next > self.max_lag_s:
            self._next = now_s + self._period
        else:
            self._next += self._period
        return True
